"""gains, constants, bench and adapters against the CLI's JSON."""

import json

import numpy as np

import pdesync
from conftest import run_cli


def lists(value):
    """NumPy arrays back as lists, to compare with the CLI's JSON."""
    if isinstance(value, dict):
        return {k: lists(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list):
        return [lists(v) for v in value]
    return value


def test_gains_equal_gains_json(cli, tmp_path):
    k = "0.6,0.7,0.8,0.9,0.5"
    run_cli(cli, "gains", "--gains", k, "--grid", "20", "--dt", "0.002", "--out", str(tmp_path))
    want = json.loads((tmp_path / "gains.json").read_text())
    got = pdesync.gains(gains=[0.6, 0.7, 0.8, 0.9, 0.5], grid=20, dt=0.002)
    assert isinstance(got["tracking"]["gamma"], np.ndarray)
    got, want = lists(got), dict(want)
    for d in (got, want):
        d.pop("wall_s")
    assert got == want


def test_constants_equal_the_cli(cli):
    out = run_cli(cli, "constants", "--gains", "0.5,0.6,0.7", "--l", "1.5", "--json")
    want = json.loads(out.stdout)
    got = pdesync.constants([0.5, 0.6, 0.7], l=1.5)
    assert got["H_tilde"].shape == (3, 3)
    assert lists(got) == want


def test_bench_and_adapters():
    b = pdesync.bench(batch=32, t_end=0.05, repeat=2, grid=20, backend="cpu", precision="f64")
    assert b["backend"] == "cpu" and b["batch"] == 32 and len(b["wall_s_all"]) == 2
    assert b["node_updates"] == 32 * 16 * 20 * 50
    assert b["node_updates_per_s"] > 0
    assert isinstance(pdesync.adapters(), list)
