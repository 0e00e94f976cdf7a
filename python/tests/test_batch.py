"""pdesync.simulate_batch: the rows of a CLI sweep for the same instances, bit for bit."""

import threading
import time

import numpy as np
import pytest

import pdesync
from conftest import run_cli

N = 5


def same(a, b):
    """Equal bits, NaN equal to NaN."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def test_simulate_batch_rows_equal_a_cli_sweep(cli, spec_file, tmp_path):
    out = tmp_path / "sweep"
    run_cli(cli, "sweep", str(spec_file), "--out", str(out), "--no-plot", "--quiet")
    table = pdesync.read_table(out / "instances.csv")
    gains = np.column_stack([table[f"k_{i}"] for i in range(1, N + 1)])
    res = pdesync.simulate_batch(
        gains,
        D0=table["D0"], D1=table["D1"], A=table["A"], A0=table["A0"], A1=table["A1"],
        phases={f: table[f"phase_{f}"] for f in ("r", "q", "f", "d0", "d1")},
        noise={f: table[f"noise_{f}"] for f in ("d0", "d1", "f")},
        grid=24, dt=1e-3, t_end=0.3, seed=11, noise_hold=0.002, backend="cpu",
        precision="f32",  # a sweep's default
    )
    assert res.columns == list(table)
    assert len(res) == 30
    for name in res.columns:
        assert same(res[name], table[name]), name
    # attributes are views of one array, no copy
    assert res.track_max_settled.base is res.array or res.track_max_settled.base is res.array.base
    assert not res.track_max_settled.flags.writeable
    pd = pytest.importorskip("pandas")
    frame = res.to_pandas()
    assert list(frame.columns) == res.columns
    assert frame["instance"].dtype == np.int64


def test_scalars_broadcast_and_f32_runs():
    g = np.full((3, N), 0.5)
    a = pdesync.simulate_batch(g, A=[0.0, 1.0, 2.0], t_end=0.1, grid=20, backend="cpu")
    assert list(a.A) == [0.0, 1.0, 2.0]
    assert a.f_sup[0] == 0.0 and a.f_sup[2] > a.f_sup[1] > 0
    b = pdesync.simulate_batch(g, A=1.0, t_end=0.1, grid=20, precision="f32", backend="cpu")
    assert b.info["precision"] == "f32" and b.info["backend"] == "cpu"
    assert np.all(np.isfinite(b.track_max_sup))
    off = pdesync.simulate_batch(g, t_end=0.1, grid=20, theorems=False, backend="cpu")
    assert np.all(np.isnan(off.t1_worst_ratio))


def test_the_gil_is_released_and_two_batches_run_at_once():
    # about half a second each on one thread (64 instances, M = 100, 5000 steps, f64)
    g = np.full((64, N), 0.5)
    spans = {}

    def batch(name):
        start = time.perf_counter()
        pdesync.simulate_batch(g, A=2.0, t_end=5.0, threads=1, backend="cpu")
        spans[name] = (start, time.perf_counter())

    workers = [threading.Thread(target=batch, args=(k,)) for k in ("a", "b")]
    ticks = 0
    for w in workers:
        w.start()
    # this thread keeps running Python while both batches compute: the GIL is free
    while any(w.is_alive() for w in workers):
        ticks += 1
        time.sleep(0.001)
    for w in workers:
        w.join()
    assert ticks > 10
    (a0, a1), (b0, b1) = spans["a"], spans["b"]
    assert a0 < b1 and b0 < a1, "the two batches ran one after the other"


def test_keyboard_interrupt_stops_a_batch(sigint_raises):
    import _thread

    # 10^6 steps of 64 instances: minutes of work, stopped by Ctrl-C (here interrupt_main)
    g = np.full((64, N), 0.5)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        pdesync.simulate_batch(g, A=2.0, t_end=1000.0, grid=40, backend="cpu")
    timer.join()
    # the module still works afterwards
    assert len(pdesync.simulate_batch(g[:2], t_end=0.01, grid=10, backend="cpu")) == 2
