"""simulate_batch from Python against `pdesync bench` with the same batch, interleaved.

B alike instances of the paper's scenario (A = 2, A0 = A1 = 3, M = 100, dt = 1e-3, 200 steps),
check on, CPU backend. Each round runs `pdesync bench --repeat 1 --json` (its wall_s: the
library's simulate call, after a warm-up) and then `pdesync.simulate_batch` timed around the
whole Python call (argument conversion, the run, the table handed back as NumPy arrays), in
alternating order. Prints JSON: best and all walls per side and their ratio.

    python scripts/python_vs_cli_bench.py --pdesync target/release/pdesync [--rounds 6] [--precision f32]
"""

import argparse
import json
import subprocess
import time

import numpy as np

import pdesync

p = argparse.ArgumentParser()
p.add_argument("--pdesync", required=True)
p.add_argument("--rounds", type=int, default=6)
p.add_argument("--batch", type=int, default=4096)
p.add_argument("--precision", default="f32")
a = p.parse_args()

t_end = 0.2  # 200 steps of dt = 1e-3
common = dict(A=2.0, A0=3.0, A1=3.0, grid=100, dt=1e-3, t_end=t_end, precision=a.precision, backend="cpu")


def cli():
    out = subprocess.run(
        [a.pdesync, "bench", "--batch", str(a.batch), "--t-end", str(t_end), "--precision", a.precision,
         "--A", "2", "--A0", "3", "--A1", "3", "--backend", "cpu", "--repeat", "1", "--json"],
        capture_output=True, text=True, check=True)
    return json.loads(out.stdout)["wall_s"]


# the scenario's gains, as the CLI's default
sc_gains = pdesync.run(t_end=0.002, grid=10, backend="cpu").manifest["parameters"]["gains"]
gains = np.tile(sc_gains, (a.batch, 1))
pdesync.simulate_batch(gains[: max(1, a.batch // 10)], **common)  # warm-up, as bench's


def python():
    t0 = time.perf_counter()
    res = pdesync.simulate_batch(gains, **common)
    wall = time.perf_counter() - t0
    assert len(res) == a.batch
    return wall, res.info["wall_s"]


walls = {"cli": [], "python": [], "python_inner": []}
for r in range(a.rounds):
    order = ("cli", "python") if r % 2 == 0 else ("python", "cli")
    for side in order:
        if side == "cli":
            walls["cli"].append(cli())
        else:
            w, inner = python()
            walls["python"].append(w)
            walls["python_inner"].append(inner)
best = {k: min(v) for k, v in walls.items()}
node_updates = a.batch * 16 * 100 * 200
print(json.dumps({
    "batch": a.batch, "precision": a.precision, "steps": 200, "rounds": a.rounds,
    "best_wall_s": best, "walls": walls,
    "node_updates_per_s": {k: node_updates / v for k, v in best.items()},
    "python_over_cli": best["python"] / best["cli"],
}, indent=1))
