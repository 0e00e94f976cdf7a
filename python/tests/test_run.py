"""pdesync.run: DESIGN.md's reference values, and the CLI's files bit for bit."""

import json
import math

import numpy as np
import pytest

import pdesync
from conftest import run_cli


def test_run_reproduces_the_design_reference_values():
    # DESIGN.md §4 (M = 100, D0 = D1 = 1, A = A0 = A1 = 0): the errors are printed to 3
    # significant digits, so known to 5e-7, plus 1e-7 for the scheme (tests/paper_reference.rs);
    # J carries backward Euler's O(dt) error, about 1.5e-3 at dt = 1e-3
    r = pdesync.run(grid=100, dt=1e-3, t_end=10.0, sample_every=0.5, backend="cpu")
    tr = r.trace_dict
    at = lambda t: int(np.flatnonzero(np.abs(tr["t"] - t) < 1e-9)[0])
    k10, k5 = at(10.0), at(5.0)
    for name, want in [("est_max", 4.94e-4), ("track_max", 4.94e-4), ("sync", 4.18e-4)]:
        assert abs(tr[name][k10] - want) <= 6e-7, (name, tr[name][k10])
    assert abs(tr["J"][k10] - 5.51844) <= 1.5e-3
    assert abs(tr["J"][k5] - 4.90850) <= 1.5e-3
    # the summary holds what the trace shows at T, and no theorem is violated
    assert r.summary["final"]["sync"] == tr["sync"][k10]
    for k in "1234":
        assert r.summary["theorems"][k]["violations"] == 0


def test_run_equals_the_cli_bit_for_bit(cli, tmp_path):
    args = dict(A=2.0, A0=3.0, A1=3.0, grid=40, t_end=1.0, sample_every=0.05)
    out = tmp_path / "cli"
    run_cli(cli, "run", "--A", "2", "--A0", "3", "--A1", "3", "--grid", "40", "--t-end", "1",
            "--sample-every", "0.05", "--backend", "cpu", "--no-plot", "--quiet", "--out", str(out))
    r = pdesync.run(backend="cpu", **args)
    cli_csv = (out / "trace.csv").read_bytes()
    assert r.trace_csv == cli_csv
    # the numbers of the frame are the CSV's, parsed exactly
    parsed = pdesync.read_table(out / "trace.csv")
    assert list(parsed) == r.trace_columns
    for name, col in r.trace_dict.items():
        np.testing.assert_array_equal(col, parsed[name], err_msg=name)
    assert "t2_bound_1" in r.trace_columns and "tol" in r.trace_columns
    assert r.summary == json.loads((out / "summary.json").read_text())
    # save() writes the CLI's files (the manifest differs only in its time stamps)
    saved = tmp_path / "py"
    files = r.save(saved, plot=False)
    assert files == ["trace.csv", "summary.json", "manifest.json"]
    assert (saved / "trace.csv").read_bytes() == cli_csv
    assert (saved / "summary.json").read_bytes() == (out / "summary.json").read_bytes()
    m_cli = json.loads((out / "manifest.json").read_text())
    m_py = json.loads((saved / "manifest.json").read_text())
    for m in (m_cli, m_py):
        m.pop("created_unix_s")
        m.pop("timings")
    assert m_py == m_cli


def test_trace_frame_and_tabulated_inputs():
    pd = pytest.importorskip("pandas")
    steps = 200
    t = np.arange(steps + 1) * 1e-3
    inputs = {f"d0_{i}": 0.5 * np.sin(20 * t + i) for i in range(1, 6)}
    a = pdesync.run(t_end=0.2, grid=20, backend="cpu", inputs=inputs)
    b = pdesync.run(t_end=0.2, grid=20, backend="cpu", inputs=pd.DataFrame(inputs))
    plain = pdesync.run(t_end=0.2, grid=20, backend="cpu")
    frame = a.trace
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == a.trace_columns
    assert a.trace_csv == b.trace_csv
    assert a.trace_csv != plain.trace_csv
    assert a.summary["input_sups"]["d0"][0] > 0.49
    assert a.manifest["parameters"]["inputs"] == "inputs (from Python)"
    with pytest.raises(pdesync.InputError, match="inputs"):
        pdesync.run(t_end=0.2, grid=20, inputs={"d0_1": np.zeros(7)})
