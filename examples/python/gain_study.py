"""Exact worst-case tracking gains along a common gain k (k_i = k for every agent) against the
theorem's constant C̃ (Theorem 2): how conservative is the theorem, as k approaches l?

    python examples/python/gain_study.py [--out DIR] [--points P] [--grid M]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pdesync  # noqa: E402

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("--out", type=Path, default=Path("out/python"))
p.add_argument("--points", type=int, default=12)
p.add_argument("--grid", type=int, default=40)
p.add_argument("--dt", type=float, default=2e-3)
a = p.parse_args()

ks = np.linspace(0.1, 0.9, a.points)
gamma, c_tilde = [], []
for k in ks:
    g = pdesync.gains(gains=[k] * 5, grid=a.grid, dt=a.dt)
    gamma.append(g["tracking"]["gamma"].max())
    c_tilde.append(g["tracking"]["C_tilde"].max())
gamma, c_tilde = np.array(gamma), np.array(c_tilde)

fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 7), sharex=True, constrained_layout=True)
top.semilogy(ks, c_tilde, "o-", label="theorem constant max_i C̃_i")
top.semilogy(ks, gamma, "s-", label="exact worst-case gain max_i γ_i")
top.set_ylabel("gain per unit D")
top.set_title(f"Tracking gain along k_i = k (N = 5, l = 1, M = {a.grid}, dt = {a.dt})")
top.legend()
top.grid(True, which="both", alpha=0.3)
bottom.plot(ks, c_tilde / gamma, "o-", color="C2")
bottom.set_ylabel("C̃ / γ (conservatism)")
bottom.set_xlabel("common gain k")
bottom.grid(True, alpha=0.3)
a.out.mkdir(parents=True, exist_ok=True)
fig.savefig(a.out / "gain_study.png", dpi=120)
for k, gm, ct in zip(ks, gamma, c_tilde):
    print(f"k = {k:.3f}: gamma = {gm:.4f}, C~ = {ct:.4f}, C~/gamma = {ct / gm:.2f}")
print(f"wrote {a.out / 'gain_study.png'}")
