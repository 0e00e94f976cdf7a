"""pdesync from Python: batches, traced runs, sweeps, exact gains and theorem constants of the
networked reaction-diffusion system (N agents with Dirichlet boundary disturbances, disturbance
observers and a shared reference, coupled over a directed cycle), as NumPy arrays and pandas
frames.

Keywords are named as the command line's flags (``lam`` for λ) and default as the CLI does;
``alpha``, ``lam``, ``l`` and ``agents`` default to the scenario's (the paper's: 1, 5, 1 and 5).
Results of the same inputs are bit-identical to the CLI's.

pandas and matplotlib are optional: without pandas, ``to_pandas()``, ``Run.trace`` and
``Sweep.table()`` raise ImportError and ``to_dict()`` / ``Run.trace_dict`` / ``Sweep.table_dict()``
give dicts of NumPy arrays; ``pdesync.plot`` needs matplotlib.

Errors: bad input raises :class:`InputError` (a ``ValueError``) with the CLI's message and,
where the message is about one parameter, its name in ``key`` (``"dt"``, ``"gains"``,
``"amplitudes.A"``; otherwise None); a missing file ``FileNotFoundError``; a state that became non-finite ``FloatingPointError``; Ctrl-C
``KeyboardInterrupt`` within about a second (a sweep is left resumable); anything else
``RuntimeError``. The computation runs without the GIL.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np


def _quiet_wayland_probe() -> None:
    # As the CLI's main: looking for GPU adapters loads the Vulkan drivers, and Mesa's probe
    # for a Wayland display prints "error: XDG_RUNTIME_DIR is invalid or not set" twice when
    # the variable is unset (batch jobs, containers, CI); pointing it at the temporary
    # directory silences the probe. A valid value is left alone.
    d = os.environ.get("XDG_RUNTIME_DIR")
    if not d or not os.path.isdir(d):
        import tempfile

        os.environ["XDG_RUNTIME_DIR"] = tempfile.gettempdir()


_quiet_wayland_probe()

from . import _core  # noqa: E402
from ._core import InputError, __version__  # noqa: E402

__all__ = [
    "InputError",
    "BatchResult",
    "Run",
    "Sweep",
    "simulate_batch",
    "run",
    "merge",
    "gains",
    "constants",
    "bench",
    "adapters",
    "read_table",
    "__version__",
]

SIGMA_POINTS: int = _core.SIGMA_POINTS
PHASE_FAMILIES = ("r", "q", "f", "d0", "d1")
NOISE_FAMILIES = ("d0", "d1", "f")


def _model(scenario, agents, alpha, lam, l, grid, dt, t_end, t_settle, allow_unproven):
    return dict(
        scenario=str(scenario),
        agents=None if agents is None else int(agents),
        alpha=None if alpha is None else float(alpha),
        lam=None if lam is None else float(lam),
        l=None if l is None else float(l),
        grid=int(grid),
        dt=float(dt),
        t_end=float(t_end),
        t_settle=None if t_settle is None else float(t_settle),
        allow_unproven=bool(allow_unproven),
    )


def _check(theorems, sigma_points, sigma, tol, check_from_step):
    return dict(
        theorems=bool(theorems),
        sigma_points=int(sigma_points),
        sigma=None if sigma is None else [float(s) for s in sigma],
        tol=None if tol is None else float(tol),
        check_from_step=None if check_from_step is None else int(check_from_step),
    )


def _backend(precision, backend, adapter, gpu_kernel):
    return dict(
        precision=str(precision),
        backend=str(backend),
        adapter=adapter,
        gpu_kernel=str(gpu_kernel),
    )


def _per_instance(name: str, value: Any, b: int) -> np.ndarray:
    """A scalar or a (B,) array as a contiguous (B,) float64 array."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        return np.full(b, float(a))
    if a.shape != (b,):
        raise InputError(f"{name} must be a scalar or an array of shape ({b},), got {a.shape}")
    return np.ascontiguousarray(a)


def _families(name: str, value: Optional[Mapping[str, Any]], families, b: int) -> np.ndarray:
    out = np.zeros((len(families), b))
    if value is None:
        return out
    if not isinstance(value, Mapping):
        raise InputError(f"{name} must be a dict with keys among {', '.join(families)}")
    unknown = sorted(set(value) - set(families))
    if unknown:
        raise InputError(f"{name}: unknown key(s) {', '.join(map(str, unknown))} (known: {', '.join(families)})")
    for k, fam in enumerate(families):
        if fam in value:
            out[k] = _per_instance(f"{name}['{fam}']", value[fam], b)
    return out


def _pandas():
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - exercised where pandas is absent
        raise ImportError(
            "pandas is not installed: use to_dict() for a dict of NumPy arrays, or pip install pandas"
        ) from e
    return pd


_INTEGER_COLUMNS = ("instance",)


def _frame(columns: Dict[str, np.ndarray]):
    pd = _pandas()
    data = {}
    for name, values in columns.items():
        if (name in _INTEGER_COLUMNS or name.endswith("_violations")) and np.all(np.isfinite(values)):
            data[name] = values.astype(np.int64)
        else:
            data[name] = values
    return pd.DataFrame(data)


class BatchResult:
    """One row per instance with the columns of a sweep's table (``instances.csv``): the
    instance's parameters, the sups over [0, T] (``*_sup``) and over [t_settle, T]
    (``*_settled``), the values at T (``*_final``), per-agent settled errors, the input sups,
    the theorem constants C̃_i and the theorem check (``t{k}_worst_ratio`` ...).

    Each column is an attribute (``res.track_max_settled``) or an item (``res["C_tilde_1"]``):
    a read-only view into one contiguous array, no copy.
    """

    def __init__(self, columns: List[str], data: np.ndarray, info: Dict[str, Any]):
        data.setflags(write=False)
        self._names = list(columns)
        self._data = data
        self._index = {c: j for j, c in enumerate(columns)}
        #: where it ran: backend, adapter, precision, isa, lanes, threads, wall_s, notice
        self.info = info

    @property
    def columns(self) -> List[str]:
        return list(self._names)

    @property
    def array(self) -> np.ndarray:
        """All values as a (columns, instances) array (each column contiguous)."""
        return self._data

    def __len__(self) -> int:
        return self._data.shape[1]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self._data[self._index[name]]
        except KeyError:
            raise KeyError(f"no column '{name}' (columns: {', '.join(self._names)})") from None

    def __getattr__(self, name: str) -> np.ndarray:
        index = self.__dict__.get("_index")
        if index is not None and name in index:
            return self._data[index[name]]
        raise AttributeError(name)

    def __dir__(self):
        return list(super().__dir__()) + self._names

    def to_dict(self) -> Dict[str, np.ndarray]:
        return {c: self._data[j] for j, c in enumerate(self._names)}

    def to_pandas(self):
        """The sweep table's columns as a DataFrame (``instance`` and violation counts as int64)."""
        return _frame(self.to_dict())

    def __repr__(self) -> str:
        return f"<pdesync.BatchResult: {len(self)} instances, {len(self._names)} columns, {self.info.get('backend')} {self.info.get('precision')}>"


def simulate_batch(
    gains,
    D0=1.0,
    D1=1.0,
    A=0.0,
    A0=0.0,
    A1=0.0,
    phases: Optional[Mapping[str, Any]] = None,
    noise: Optional[Mapping[str, Any]] = None,
    agents: Optional[int] = None,
    alpha: Optional[float] = None,
    lam: Optional[float] = None,
    l: Optional[float] = None,
    grid: int = 100,
    dt: float = 1e-3,
    t_end: float = 10.0,
    t_settle: Optional[float] = None,
    precision: str = "f64",
    backend: str = "auto",
    theorems: bool = True,
    threads: Optional[int] = None,
    *,
    seed: int = 0,
    noise_hold: Optional[float] = None,
    sigma_points: int = SIGMA_POINTS,
    sigma: Optional[Sequence[float]] = None,
    tol: Optional[float] = None,
    check_from_step: Optional[int] = None,
    allow_unproven: bool = False,
    scenario: str = "paper",
    adapter: Optional[str] = None,
    gpu_kernel: str = "auto",
) -> BatchResult:
    """Simulates B instances at once, one per row of ``gains`` (a (B, N) array); the amplitudes
    are scalars or (B,) arrays, ``phases`` a dict over r, q, f, d0, d1 and ``noise`` over d0, d1,
    f of scalars or (B,) arrays. Instance b draws its noise as a sweep's instance b with the
    same ``seed``. Returns a :class:`BatchResult`."""
    g = np.ascontiguousarray(np.asarray(gains, dtype=np.float64))
    if g.ndim == 1:
        g = g[None, :]
    if g.ndim != 2:
        raise InputError(f"gains must be a (B, N) array, got shape {g.shape}")
    b = g.shape[0]
    amps = np.stack([_per_instance(n, v, b) for n, v in zip(("D0", "D1", "A", "A0", "A1"), (D0, D1, A, A0, A1))]) if b else np.zeros((5, 0))
    ph = _families("phases", phases, PHASE_FAMILIES, b)
    nz = _families("noise", noise, NOISE_FAMILIES, b)
    columns, data, info = _core.simulate_batch(
        g,
        amps,
        ph,
        nz,
        _model(scenario, agents, alpha, lam, l, grid, dt, t_end, t_settle, allow_unproven),
        _check(theorems, sigma_points, sigma, tol, check_from_step),
        _backend(precision, backend, adapter, gpu_kernel),
        int(seed),
        noise_hold,
        threads,
    )
    return BatchResult(columns, data, info)


def _inputs_csv(inputs) -> Optional[str]:
    """A dict of arrays or a DataFrame with the CSV's column names as CSV text (shortest
    round-trip decimals, so the numbers are the same bits)."""
    if inputs is None:
        return None
    if hasattr(inputs, "to_dict") and hasattr(inputs, "columns"):
        cols = {str(c): np.asarray(inputs[c], dtype=np.float64) for c in inputs.columns}
    elif isinstance(inputs, Mapping):
        cols = {str(k): np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in inputs.items()}
    else:
        raise InputError("inputs must be a dict of arrays or a DataFrame (columns as inputs.csv's)")
    if not cols:
        raise InputError("inputs: no columns")
    lengths = {len(v) for v in cols.values()}
    if len(lengths) != 1:
        raise InputError(f"inputs: columns of different lengths {sorted(lengths)}")
    names = list(cols)
    lines = [",".join(names)]
    for row in zip(*(cols[n] for n in names)):
        lines.append(",".join("" if np.isnan(x) else repr(float(x)) for x in row))
    return "\n".join(lines) + "\n"


class Run:
    """One traced instance: ``trace`` (trace.csv's columns, bound columns included),
    ``summary`` (summary.json), ``manifest`` (manifest.json); ``save(dir)`` writes what
    ``pdesync run --out dir`` writes."""

    def __init__(self, core):
        self._core = core
        self.summary: Dict[str, Any] = json.loads(core.summary_json)
        self.manifest: Dict[str, Any] = json.loads(core.manifest_json)
        self._trace = core.trace_array()
        self._trace.setflags(write=False)
        self.trace_columns: List[str] = list(core.trace_columns)

    @property
    def trace_dict(self) -> Dict[str, np.ndarray]:
        """The trace as a dict of NumPy arrays (views, no copy)."""
        return {c: self._trace[:, j] for j, c in enumerate(self.trace_columns)}

    @property
    def trace(self):
        """The trace as a DataFrame (needs pandas; else use ``trace_dict``)."""
        return _pandas().DataFrame(self.trace_dict)

    @property
    def trace_csv(self) -> bytes:
        """trace.csv's bytes, as the CLI writes them."""
        return self._core.trace_csv

    def save(self, dir: Union[str, os.PathLike], plot: bool = True) -> List[str]:
        return self._core.save(os.fspath(dir), plot)

    def __repr__(self) -> str:
        return f"<pdesync.Run: {len(self._trace)} samples, {len(self.trace_columns)} columns>"


def run(
    gains: Optional[Sequence[float]] = None,
    D0: float = 1.0,
    D1: float = 1.0,
    A: float = 0.0,
    A0: float = 0.0,
    A1: float = 0.0,
    noise: Optional[Mapping[str, float]] = None,
    agents: Optional[int] = None,
    alpha: Optional[float] = None,
    lam: Optional[float] = None,
    l: Optional[float] = None,
    grid: int = 100,
    dt: float = 1e-3,
    t_end: float = 10.0,
    t_settle: Optional[float] = None,
    precision: str = "f64",
    backend: str = "auto",
    theorems: bool = True,
    threads: Optional[int] = None,
    *,
    inputs=None,
    sample_every: float = 0.01,
    seed: int = 0,
    noise_hold: Optional[float] = None,
    sigma_points: int = SIGMA_POINTS,
    sigma: Optional[Sequence[float]] = None,
    tol: Optional[float] = None,
    check_from_step: Optional[int] = None,
    allow_unproven: bool = False,
    scenario: str = "paper",
    adapter: Optional[str] = None,
    gpu_kernel: str = "auto",
) -> Run:
    """One instance (the scenario's gains unless ``gains``), traced every ``sample_every``, as
    ``pdesync run``; ``inputs`` are tabulated d0_i, d1_i, f_i (uniform) or f_i_j (node j)
    columns as a dict of arrays or a DataFrame (one row per step plus one, or a ``t`` column of
    hold start times)."""
    nz = dict(noise or {})
    unknown = sorted(set(nz) - set(NOISE_FAMILIES))
    if unknown:
        raise InputError(f"noise: unknown key(s) {', '.join(unknown)} (known: d0, d1, f)")
    core = _core.run(
        None if gains is None else [float(k) for k in gains],
        [float(D0), float(D1), float(A), float(A0), float(A1)],
        [float(nz.get(f, 0.0)) for f in NOISE_FAMILIES],
        _model(scenario, agents, alpha, lam, l, grid, dt, t_end, t_settle, allow_unproven),
        _check(theorems, sigma_points, sigma, tol, check_from_step),
        _backend(precision, backend, adapter, gpu_kernel),
        int(seed),
        noise_hold,
        float(sample_every),
        _inputs_csv(inputs),
        None if inputs is None else "inputs (from Python)",
        threads,
    )
    return Run(core)


def read_table(path: Union[str, os.PathLike]) -> Dict[str, np.ndarray]:
    """A table that pdesync wrote (instances.csv, trace.csv) as a dict of float64 arrays,
    exactly (empty fields are NaN)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [[float(x) if x != "" else np.nan for x in r] for r in reader]
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(header))
    return {h: np.ascontiguousarray(data[:, j]) for j, h in enumerate(header)}


def _tqdm_progress():
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    bar = tqdm(total=0, unit="instances", desc="pdesync sweep")

    def on(kind, value):
        if kind == "progress":
            done, total = value
            if bar.total != total:
                bar.total = total
                bar.refresh()
            bar.update(done - bar.n)
        else:
            bar.write(f"{kind}: {value}")

    return on, bar


class Sweep:
    """A Monte Carlo sweep over a run directory, as ``pdesync sweep``: ``spec`` is the path of
    a TOML spec or a dict with the same keys; ``out`` the run directory (default
    ``out/SPEC_NAME`` for a file; required for a dict); ``set`` a list of ``"key=value"``
    overrides as ``--set``."""

    def __init__(
        self,
        spec: Union[str, os.PathLike, Mapping[str, Any]],
        out: Optional[Union[str, os.PathLike]] = None,
        *,
        set: Optional[Sequence[str]] = None,
        shard: Optional[str] = None,
        jsonl: bool = False,
        parquet: bool = False,
        adapter: Optional[str] = None,
    ):
        if isinstance(spec, Mapping):
            text, is_json, origin = json.dumps(spec), True, "<dict>"
            if out is None:
                raise InputError("Sweep(dict, out=...): a spec given as a dict needs a run directory")
        else:
            path = Path(spec)
            if not path.is_file():
                raise FileNotFoundError(f"sweep spec '{path}' does not exist")
            text, is_json, origin = path.read_text(), False, str(path)
            if out is None:
                out = Path("out") / path.stem
        self._args = (text, is_json, origin, os.fspath(out), list(set or []))
        self._formats = (bool(jsonl), bool(parquet), adapter)
        self._shard = shard
        self._core = self._make(shard)

    def _make(self, shard):
        text, is_json, origin, out, sets = self._args
        jsonl, parquet, adapter = self._formats
        return _core.SweepCore(text, is_json, origin, out, sets, shard, jsonl, parquet, adapter)

    @property
    def out(self) -> Path:
        return Path(self._core.out)

    @property
    def spec(self) -> Dict[str, Any]:
        """The validated spec (defaults filled in)."""
        return json.loads(self._core.spec_json())

    @property
    def columns(self) -> List[str]:
        return list(self._core.columns)

    def plan(self) -> Dict[str, Any]:
        """What ``--dry-run`` prints: instances, chunks, this shard's share, chunks already
        finished in ``out``, memory per chunk, the first instances. Writes nothing."""
        return json.loads(self._core.plan_json())

    def run(
        self,
        resume: bool = False,
        progress: bool = True,
        shard: Optional[str] = None,
        on_event: Optional[Callable[[str, Any], None]] = None,
        threads: Optional[int] = None,
    ) -> Dict[str, Any]:
        """Runs (``resume``: continues) the sweep. Progress: ``on_event(kind, value)`` when
        given (kind "progress" with (done, total), or "notice", "warning", "rerun" with a
        message), else a tqdm bar when ``progress`` and tqdm is installed. Returns the outcome
        (chunks run, resumed, rerun, backend, timings, and the summary unless a shard)."""
        core = self._core if shard is None or shard == self._shard else self._make(shard)
        bar = None
        if on_event is None and progress:
            made = _tqdm_progress()
            if made is not None:
                on_event, bar = made
        try:
            out = core.run(bool(resume), on_event, threads)
        finally:
            if bar is not None:
                bar.close()
        if out.get("summary") is not None:
            out["summary"] = json.loads(out["summary"])
        return out

    def table_dict(self) -> Dict[str, np.ndarray]:
        """instances.csv as a dict of float64 arrays (exact)."""
        path = self.out / "instances.csv"
        if not path.exists():
            raise FileNotFoundError(f"'{self.out}' holds no instances.csv (not a finished sweep)")
        return read_table(path)

    def table(self):
        """instances.csv as a DataFrame (needs pandas; else ``table_dict()``)."""
        return _frame(self.table_dict())

    def summary(self) -> Dict[str, Any]:
        path = self.out / "summary.json"
        if not path.exists():
            raise FileNotFoundError(f"'{self.out}' holds no summary.json (not a finished sweep)")
        return json.loads(path.read_text())


def merge(dir: Union[str, os.PathLike], jsonl: bool = False, parquet: bool = False) -> Dict[str, Any]:
    """Assembles a sharded sweep in ``dir`` (``pdesync merge``); returns its summary."""
    return json.loads(_core.merge(os.fspath(dir), jsonl, parquet))


def _arrays(value):
    """Lists of numbers (and of such lists) as NumPy arrays, recursively through dicts."""
    if isinstance(value, dict):
        return {k: _arrays(v) for k, v in value.items()}
    if isinstance(value, list):
        if value and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            return np.asarray(value, dtype=np.float64)
        if value and all(isinstance(x, list) for x in value):
            try:
                return np.asarray(value, dtype=np.float64)
            except (ValueError, TypeError):
                pass
        return [_arrays(v) for v in value]
    return value


def gains(
    gains: Optional[Sequence[float]] = None,
    grid: int = 100,
    dt: float = 1e-3,
    horizon: Optional[float] = None,
    certify: bool = False,
    *,
    agents: Optional[int] = None,
    alpha: Optional[float] = None,
    lam: Optional[float] = None,
    l: Optional[float] = None,
    backend: str = "cpu",
    precision: str = "f64",
    allow_unproven: bool = False,
    scenario: str = "paper",
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """The exact worst-case ISS gains of the discretised loop (``pdesync gains``): a dict with
    the keys of gains.json, its lists as NumPy arrays."""
    text = _core.gains(
        None if gains is None else [float(k) for k in gains],
        scenario, agents, alpha, lam, l, int(grid), float(dt), horizon, bool(certify),
        backend, precision, bool(allow_unproven), threads,
    )
    return _arrays(json.loads(text))


def constants(gains: Sequence[float], l: float = 1.0, alpha: float = 1.0, allow_unproven: bool = False) -> Dict[str, Any]:
    """The constants of Theorems 2-3 (``pdesync constants --json``): calN, M, C, C_tilde, H,
    H_tilde and the well-posedness determinant, as NumPy arrays."""
    return _arrays(json.loads(_core.constants([float(k) for k in gains], float(l), float(alpha), bool(allow_unproven))))


def bench(
    batch: int = 4096,
    t_end: float = 1.0,
    precision: str = "f32",
    repeat: int = 3,
    gains: Optional[Sequence[float]] = None,
    D0: float = 1.0,
    D1: float = 1.0,
    A: float = 0.0,
    A0: float = 0.0,
    A1: float = 0.0,
    noise: Optional[Mapping[str, float]] = None,
    agents: Optional[int] = None,
    alpha: Optional[float] = None,
    lam: Optional[float] = None,
    l: Optional[float] = None,
    grid: int = 100,
    dt: float = 1e-3,
    backend: str = "auto",
    theorems: bool = True,
    threads: Optional[int] = None,
    *,
    random_phases: bool = False,
    random_amplitudes: bool = False,
    seed: int = 0,
    noise_hold: Optional[float] = None,
    scenario: str = "paper",
    adapter: Optional[str] = None,
    gpu_kernel: str = "auto",
) -> Dict[str, Any]:
    """Throughput of ``batch`` alike instances, as ``pdesync bench --json`` (the keys CPU and
    GPU runs share; the GPU's kernel-only timing is the CLI's)."""
    nz = dict(noise or {})
    text = _core.bench(
        None if gains is None else [float(k) for k in gains],
        [float(D0), float(D1), float(A), float(A0), float(A1)],
        [float(nz.get(f, 0.0)) for f in NOISE_FAMILIES],
        _model(scenario, agents, alpha, lam, l, grid, dt, t_end, None, False),
        _check(theorems, SIGMA_POINTS, None, None, None),
        _backend(precision, backend, adapter, gpu_kernel),
        int(seed), noise_hold, int(batch), int(repeat), bool(random_phases), bool(random_amplitudes), threads,
    )
    return json.loads(text)


def adapters() -> List[Dict[str, Any]]:
    """The GPU adapters wgpu sees, best first (``pdesync adapters --json``)."""
    return json.loads(_core.adapters())
