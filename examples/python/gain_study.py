"""Exact worst-case tracking gains along a common gain k (k_i = k for every agent), per disturbance
family (f, d0, d1), against the theorem's constant C̃ (Theorem 2): how conservative is the theorem
for each family, as k approaches l?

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
# per family, the exact gain per unit of its share of D = (2/λ) F + D0 + D1/l (Theorem 2):
# (λ/2) G[f], G[d0], l G[d1]; γ is their maximum, the d0 feed-through at x = 0 (1 for every k)
families = {"f": [], "d0": [], "d1": []}
c_tilde = []
for k in ks:
    g = pdesync.gains(gains=[k] * 5, grid=a.grid, dt=a.dt)
    lam, l = g["parameters"]["system"]["lambda"], g["parameters"]["system"]["l"]
    G = g["tracking"]["G"]
    families["f"].append((lam / 2 * G["f"]).max())
    families["d0"].append(G["d0"].max())
    families["d1"].append((l * G["d1"]).max())
    c_tilde.append(g["tracking"]["C_tilde"].max())
c_tilde = np.array(c_tilde)

fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True, constrained_layout=True)
top.semilogy(ks, c_tilde, "k--o", label="Theorem 2 constant max_i C̃_i")
names = {"f": "(λ/2)·G[f]", "d0": "G[d0]", "d1": "l·G[d1]"}
for fam, marker in zip(families, "s^v"):
    top.semilogy(ks, families[fam], marker + "-", label=f"exact gain max_i {names[fam]}")
    bottom.semilogy(ks, c_tilde / np.array(families[fam]), marker + "-", label=f"C̃ / {names[fam]}")
top.set_ylabel("gain per unit of the family's share of D")
top.set_title(f"Tracking gains along k_i = k (N = 5, l = {l:g}, λ = {lam:g}, M = {a.grid}, dt = {a.dt})")
top.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
top.grid(True, which="both", alpha=0.3)
bottom.set_ylabel("C̃ / exact gain (conservatism)")
bottom.set_xlabel("common gain k")
bottom.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
bottom.grid(True, which="both", alpha=0.3)
a.out.mkdir(parents=True, exist_ok=True)
fig.savefig(a.out / "gain_study.png", dpi=120)
for j, k in enumerate(ks):
    per = ", ".join(f"C~/{names[f]} = {c_tilde[j] / families[f][j]:.3g}" for f in families)
    print(f"k = {k:.3f}: C~ = {c_tilde[j]:.4f}; {per}")
print(f"wrote {a.out / 'gain_study.png'}")
