"""matplotlib figures with the content of pdesync's PNGs: a run's errors over time with the
theorem bounds (+ tol) overlaid, on log axes (``trace``), and a batch's or sweep's settled
tracking error against the input measure D with the theorem line C̃·D (``gain_curve``).
Needs matplotlib."""

from __future__ import annotations

import warnings
from typing import Any, Mapping, Optional

import numpy as np

try:
    import matplotlib.pyplot as plt
except ImportError as e:  # pragma: no cover - exercised where matplotlib is absent
    raise ImportError("pdesync.plot needs matplotlib: pip install matplotlib") from e


def _columns(obj: Any) -> Mapping[str, np.ndarray]:
    """A Run, a BatchResult, a DataFrame or a dict of arrays as a dict of arrays."""
    if hasattr(obj, "trace_dict"):
        return obj.trace_dict
    if hasattr(obj, "to_dict") and hasattr(obj, "columns") and not hasattr(obj, "array"):
        return {str(c): np.asarray(obj[c], dtype=float) for c in obj.columns}
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    return {k: np.asarray(v, dtype=float) for k, v in obj.items()}


def _agents(cols: Mapping[str, np.ndarray], prefix: str):
    i = 1
    while f"{prefix}_{i}" in cols:
        yield i, cols[f"{prefix}_{i}"]
        i += 1


def _positive(y: np.ndarray) -> np.ndarray:
    """Values for a log axis: zeros and NaN are not drawn."""
    y = np.asarray(y, dtype=float)
    return np.where(y > 0, y, np.nan)


def trace(result: Any, ax=None):
    """A run's tracking, estimation and synchronisation errors over time (one line per
    agent), with Theorems 1-3's bounds + tol (the largest over agents, dashed) where the check
    ran. Log y axis. ``result``: a :class:`pdesync.Run`, its ``trace`` frame or ``trace_dict``.
    Returns the figure; with ``ax`` (an array of three axes) draws into it."""
    cols = _columns(result)
    t = cols["t"]
    if ax is None:
        fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True, constrained_layout=True)
    else:
        axes = np.asarray(ax).ravel()
        fig = axes[0].figure
    tol = cols.get("tol", np.zeros_like(t))
    panels = [
        ("track", "t2_bound", "tracking ‖u_i − u_ref‖", "Theorem 2"),
        ("est", "t1_bound", "estimation |q_i − q̂_i(0)|", "Theorem 1"),
    ]
    # legends beside the axes, never over the data
    outside = dict(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    for a, (prefix, bound, title, theorem) in zip(axes, panels):
        for i, y in _agents(cols, prefix):
            a.plot(t, _positive(y), lw=1.2, label=f"agent {i}")
        bounds = [b for _, b in _agents(cols, bound)]
        if bounds:
            with warnings.catch_warnings():
                # before the check starts every bound is NaN (not drawn)
                warnings.simplefilter("ignore", RuntimeWarning)
                upper = np.nanmax(np.vstack(bounds), axis=0) + tol
            a.plot(t, _positive(upper), "k--", lw=1.0, label=f"{theorem} bound + tol (max over agents)")
        a.set_yscale("log")
        a.set_title(title)
        a.set_ylabel(title.split(" ", 1)[1] + " (log scale)")
        a.legend(**outside)
        a.grid(True, which="both", alpha=0.3)
    a = axes[2]
    a.plot(t, _positive(cols["sync"]), lw=1.2, label="sync = max_j (max_i u_i − min_i u_i)")
    a.plot(t, _positive(cols["J"]), lw=1.2, label="J = max_i (‖u_i‖ + ‖u_ref‖ + ‖v_i‖ + ‖q̂_i‖)")
    if "t3_bound" in cols:
        a.plot(t, _positive(cols["t3_bound"] + tol), "k--", lw=1.0, label="Theorem 3 bound + tol")
    a.set_yscale("log")
    a.set_title("synchronisation and closed loop")
    a.set_ylabel("sync, J (log scale)")
    a.set_xlabel("t")
    a.legend(**outside)
    a.grid(True, which="both", alpha=0.3)
    return fig


def gain_curve(table: Any, ax=None):
    """Each instance's settled tracking error sup_[t_settle,T] max_i ‖u_i − u_ref‖ against the
    input measure D = (2/λ) F + D0 + D1/l, with the theorem line C̃·D for the median and the 95th
    percentile of max_i C̃_i (as ``plots/track_vs_D.png``). ``table``: a BatchResult, a sweep's
    ``table()`` or a dict of arrays. Returns the figure."""
    cols = _columns(table)
    d = np.asarray(cols["D_measure"], dtype=float)
    track = np.asarray(cols["track_max_settled"], dtype=float)
    cts = [c for _, c in _agents(cols, "C_tilde")]
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 5.5), constrained_layout=True)
    else:
        fig = ax.figure
    ok = np.isfinite(d) & np.isfinite(track)
    ax.scatter(d[ok], track[ok], s=6, alpha=0.5, label="instances")
    dmax = float(np.max(d[ok])) if ok.any() else 1.0
    if cts:
        ct = np.nanmax(np.vstack(cts), axis=0)
        ct = np.sort(ct[np.isfinite(ct)])
        if ct.size:
            # theorem lines in the reference class: dark and dashed, never a data colour
            for (name, p), style in zip((("median", 0.5), ("95th percentile", 0.95)), ("--", ":")):
                c = ct[int(round((ct.size - 1) * p))]
                ax.plot([0, dmax], [0, c * dmax], style, color="black", lw=1.3,
                        label=f"Theorem 2: C̃·D, {name} of max_i C̃_i = {c:.4g}")
    ax.set_xlabel("D = (2/λ) max ‖f_i‖ + max ‖d0_i‖ + (1/l) max ‖d1_i‖")
    ax.set_ylabel("sup_[t_settle,T] max_i ‖u_i − u_ref‖")
    ax.set_title("Theorem 2: settled tracking error against the input measure D")
    ax.legend(fontsize="small", loc="upper left")
    ax.grid(True, alpha=0.3)
    return fig
