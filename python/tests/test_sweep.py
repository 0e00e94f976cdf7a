"""pdesync.Sweep and merge: the CLI's tables from a TOML path and from a dict, shards, and
resume after a KeyboardInterrupt raised from another thread."""

import _thread
import threading

import pytest

import pdesync
from conftest import SPEC, run_cli

try:
    import tomllib
except ImportError:  # Python < 3.11
    tomllib = pytest.importorskip("tomli")


def cli_sweep(cli, spec_file, out, *extra):
    run_cli(cli, "sweep", str(spec_file), "--out", str(out), "--no-plot", "--quiet", *extra)
    return (out / "instances.csv").read_bytes()


def test_sweep_from_a_path_and_from_a_dict_give_the_cli_table(cli, spec_file, tmp_path):
    want = cli_sweep(cli, spec_file, tmp_path / "cli")
    s = pdesync.Sweep(spec_file, out=tmp_path / "path")
    plan = s.plan()
    assert (plan["instances"], plan["chunks"], plan["chunks_already_finished"]) == (30, 4, 0)
    seen = []
    outcome = s.run(on_event=lambda kind, value: seen.append((kind, value)))
    assert (outcome["chunks"], outcome["chunks_run"]) == (4, 4)
    assert outcome["summary"]["instances"] == 30
    assert ("progress", (30, 30)) in seen
    assert (tmp_path / "path" / "instances.csv").read_bytes() == want
    assert s.summary() == outcome["summary"]
    d = pdesync.Sweep(tomllib.loads(SPEC), out=tmp_path / "dict")
    d.run(progress=False)
    assert (tmp_path / "dict" / "instances.csv").read_bytes() == want
    table = d.table_dict()
    assert list(table) == d.columns and len(table["instance"]) == 30
    pd = pytest.importorskip("pandas")
    frame = d.table()
    assert frame.shape == (30, len(d.columns))
    # overrides as --set
    small = pdesync.Sweep(spec_file, out=tmp_path / "set", set=["instances=9"])
    assert small.plan()["instances"] == 9


def test_shards_merge_to_the_cli_table(cli, spec_file, tmp_path):
    want = cli_sweep(cli, spec_file, tmp_path / "cli")
    out = tmp_path / "sharded"
    for i in range(2):
        o = pdesync.Sweep(spec_file, out=out).run(shard=f"{i}/2", progress=False)
        assert o["summary"] is None
    summary = pdesync.merge(out)
    assert summary["instances"] == 30
    assert (out / "instances.csv").read_bytes() == want


def test_resume_after_keyboard_interrupt_equals_a_clean_run(
    cli, spec_file, tmp_path, sigint_raises
):
    # 12 chunks of about 0.1 s each (8 instances, M = 100, 5000 steps), so that the interrupt,
    # sent after the first chunk, lands mid-run
    sets = ["instances=96", "chunk=8", "grid=100", "t_end=5.0"]
    clean = tmp_path / "clean"
    run_cli(cli, "sweep", str(spec_file), "--out", str(clean), "--no-plot", "--quiet",
            *[a for s in sets for a in ("--set", s)])
    out = tmp_path / "cut"
    s = pdesync.Sweep(spec_file, out=out, set=sets)
    fired = threading.Event()

    def on_event(kind, value):
        if kind == "progress" and value[0] >= 8 and not fired.is_set():
            fired.set()
            threading.Thread(target=_thread.interrupt_main).start()

    with pytest.raises(KeyboardInterrupt):
        s.run(on_event=on_event)
    assert not (out / "instances.csv").exists()
    plan = s.plan()
    assert 1 <= plan["chunks_already_finished"] < 12
    o = s.run(resume=True, progress=False)
    assert o["chunks_resumed"] == plan["chunks_already_finished"]
    assert o["chunks_run"] + o["chunks_resumed"] == 12
    assert (out / "instances.csv").read_bytes() == (clean / "instances.csv").read_bytes()
    assert (out / "summary.json").read_bytes() == (clean / "summary.json").read_bytes()


def test_a_structure_sweep_from_a_dict_gives_the_cli_table_with_cells(cli, tmp_path):
    spec = tomllib.loads(SPEC)
    spec["structure"] = {
        "grid": {"dist": "choice", "values": [16, 24]},
        "lambda": {"dist": "choice", "values": [3, 5]},
    }
    spec["instances"] = 6
    spec["chunk"] = 4
    # a key varied by [structure] has no top-level value
    with pytest.raises(pdesync.InputError, match="structure.grid: 'grid' is also given at the top level"):
        pdesync.Sweep(spec, out=tmp_path / "refused")
    del spec["grid"]
    s = pdesync.Sweep(spec, out=tmp_path / "py")
    plan = s.plan()
    assert (plan["instances"], plan["chunks"], len(plan["cells"])) == (24, 8, 4)
    assert [c["parameters"]["grid"] for c in plan["cells"]] == [16, 16, 24, 24]
    outcome = s.run(progress=False)
    cells = outcome["summary"]["cells"]
    assert [c["instances"] for c in cells] == [6] * 4
    assert [c["parameters"]["lambda"] for c in cells] == [3, 5, 3, 5]
    table = s.table_dict()
    assert s.columns[:9] == ["instance", "cell", "agents", "alpha", "lambda", "l", "grid", "dt", "t_end"]
    assert list(table["cell"]) == [c for c in range(4) for _ in range(6)]
    # the CLI with the same spec as a file: the same table, byte for byte
    text = SPEC.replace("instances = 30", "instances = 6").replace("chunk = 8", "chunk = 4")
    text = text.replace("grid = 24\n", "")
    text += '[structure]\ngrid = { dist = "choice", values = [16, 24] }\n'
    text += 'lambda = { dist = "choice", values = [3, 5] }\n'
    spec_file = tmp_path / "structure.toml"
    spec_file.write_text(text)
    assert tomllib.loads(text) == spec
    want = cli_sweep(cli, spec_file, tmp_path / "cli")
    assert (tmp_path / "py" / "instances.csv").read_bytes() == want
