"""A Monte Carlo study in one call: random gain vectors and amplitudes, one simulate_batch,
and how tight Theorem 2's bound was for each instance (observed / (bound + tol), 1 = tight).

    python examples/python/monte_carlo.py [--out DIR] [--instances B] [--t-end T] [--grid M]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pdesync  # noqa: E402
import pdesync.plot  # noqa: E402

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("--out", type=Path, default=Path("out/python"))
p.add_argument("--instances", type=int, default=10_000)
p.add_argument("--t-end", type=float, default=10.0)
p.add_argument("--grid", type=int, default=100)
p.add_argument("--seed", type=int, default=1)
a = p.parse_args()

rng = np.random.default_rng(a.seed)
b = a.instances
res = pdesync.simulate_batch(
    rng.uniform(0.05, 0.95, size=(b, 5)),
    D1=rng.uniform(0, 5, b),
    A=rng.uniform(0, 4, b),
    A0=rng.uniform(0, 3, b),
    A1=rng.uniform(0, 3, b),
    phases={f: rng.uniform(0, 2 * np.pi, b) for f in ("r", "q", "f", "d0", "d1")},
    grid=a.grid,
    t_end=a.t_end,
    backend="cpu",
)
tight = res.t2_worst_ratio_with_tol
print(f"{b} instances in {res.info['wall_s']:.2f} s on {res.info['backend']} ({res.info['threads']} threads); "
      f"Theorem 2: violations {int(res.t2_violations.sum())}, tightness median {np.median(tight):.3g}, max {tight.max():.3g}")

fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
pdesync.plot.gain_curve(res, ax=left)
bins = np.logspace(np.log10(max(tight.min(), 1e-6)), 0, 40)
right.hist(tight, bins=bins, color="C0")
right.set_xscale("log")
right.axvline(1.0, color="k", ls="--", label="1 = bound + tol reached (a violation beyond)")
right.set_xlabel("Theorem 2 tightness: sup_t observed / (bound + tol)")
right.set_ylabel("instances")
right.set_xlim(right=max(1.05, float(tight.max()) * 1.05))
right.set_title(f"Bound tightness over {b} random instances ({int((tight > 0.9).sum())} above 0.9)")
right.legend()
a.out.mkdir(parents=True, exist_ok=True)
fig.savefig(a.out / "monte_carlo.png", dpi=120)
print(f"wrote {a.out / 'monte_carlo.png'}")
