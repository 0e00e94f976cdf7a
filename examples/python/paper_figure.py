"""The paper's Figure 4 from Python: the tracking, estimation and synchronisation errors of
the paper's scenario (Section 6: D0 = D1 = 1, A = 2, A0 = A1 = 3) over t in [0, 10], with
the theorems' bounds overlaid, on log axes.

    python examples/python/paper_figure.py [--out DIR] [--t-end T]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pdesync  # noqa: E402
import pdesync.plot  # noqa: E402

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("--out", type=Path, default=Path("out/python"))
p.add_argument("--t-end", type=float, default=10.0)
a = p.parse_args()

run = pdesync.run(A=2.0, A0=3.0, A1=3.0, t_end=a.t_end, backend="cpu")
fig = pdesync.plot.trace(run)
fig.suptitle("Paper scenario, N = 5, M = 100, dt = 1e-3 (D0 = D1 = 1, A = 2, A0 = A1 = 3)")
a.out.mkdir(parents=True, exist_ok=True)
fig.savefig(a.out / "paper_figure.png", dpi=120)
s = run.summary
print(f"sup over [t_settle, T]: track {s['settled_sup']['track_max']:.4e}, est {s['settled_sup']['est_max']:.4e}, "
      f"sync {s['settled_sup']['sync']:.4e}; theorem violations: "
      f"{[s['theorems'][k]['violations'] for k in '1234']}")
print(f"wrote {a.out / 'paper_figure.png'}")
