"""Type stubs of the extension module (the public API is in ``pdesync``)."""

from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str
SIGMA_POINTS: int

class InputError(ValueError): ...

def simulate_batch(
    gains: npt.NDArray[np.float64],
    amplitudes: npt.NDArray[np.float64],
    phases: npt.NDArray[np.float64],
    noise: npt.NDArray[np.float64],
    model: Dict[str, Any],
    check: Dict[str, Any],
    backend: Dict[str, Any],
    seed: int,
    noise_hold: Optional[float],
    threads: Optional[int],
) -> Tuple[List[str], npt.NDArray[np.float64], Dict[str, Any]]: ...

class RunResult:
    @property
    def trace_columns(self) -> List[str]: ...
    def trace_array(self) -> npt.NDArray[np.float64]: ...
    @property
    def summary_json(self) -> str: ...
    @property
    def manifest_json(self) -> str: ...
    @property
    def trace_csv(self) -> bytes: ...
    def save(self, dir: str, plot: bool = True) -> List[str]: ...

def run(
    gains: Optional[List[float]],
    amplitudes: List[float],
    noise: List[float],
    model: Dict[str, Any],
    check: Dict[str, Any],
    backend: Dict[str, Any],
    seed: int,
    noise_hold: Optional[float],
    sample_every: float,
    inputs_csv: Optional[str],
    inputs_origin: Optional[str],
    threads: Optional[int],
) -> RunResult: ...

class SweepCore:
    def __init__(
        self,
        text: str,
        is_json: bool,
        origin: str,
        out: str,
        sets: List[str],
        shard: Optional[str],
        jsonl: bool,
        parquet: bool,
        adapter: Optional[str],
    ) -> None: ...
    def plan_json(self) -> str: ...
    def spec_json(self) -> str: ...
    @property
    def out(self) -> str: ...
    @property
    def columns(self) -> List[str]: ...
    def run(
        self,
        resume: bool,
        on_event: Optional[Callable[[str, Any], None]] = None,
        threads: Optional[int] = None,
    ) -> Dict[str, Any]: ...

def merge(dir: str, jsonl: bool = False, parquet: bool = False) -> str: ...
def gains(
    gains: Optional[List[float]],
    scenario: str,
    agents: Optional[int],
    alpha: Optional[float],
    lam: Optional[float],
    l: Optional[float],
    grid: int,
    dt: float,
    horizon: Optional[float],
    certify: bool,
    backend: str,
    precision: str,
    allow_unproven: bool,
    threads: Optional[int],
) -> str: ...
def constants(gains: List[float], l: float = 1.0, alpha: float = 1.0, allow_unproven: bool = False) -> str: ...
def adapters() -> str: ...
def bench(
    gains: Optional[List[float]],
    amplitudes: List[float],
    noise: List[float],
    model: Dict[str, Any],
    check: Dict[str, Any],
    backend: Dict[str, Any],
    seed: int,
    noise_hold: Optional[float],
    batch: int,
    repeat: int,
    random_phases: bool,
    random_amplitudes: bool,
    threads: Optional[int],
) -> str: ...
