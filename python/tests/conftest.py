"""Fixtures of the Python suite: the pdesync binary the bindings are compared with (PDESYNC_CLI,
set by tests/python.rs; else target/release/pdesync of this checkout)."""

import os
import signal
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# a small sweep of the paper's scenario: every distribution kind, random phases, the random
# term and random gains; the backend pinned to the CPU (the tests compare with "the CPU")
SPEC = """
scenario = "paper"
instances = 30
chunk = 8
seed = 11
grid = 24
dt = 1e-3
t_end = 0.3
random_phases = true
backend = "cpu"

[amplitudes]
D1 = { dist = "uniform", low = 0, high = 5 }
A = { dist = "log_uniform", low = 0.1, high = 4 }
A0 = { dist = "choice", values = [0, 3, 5] }

[gains]
shared = { dist = "uniform", low = 0.05, high = 0.95 }

[noise]
hold = 0.002
d0 = { dist = "uniform", low = 0, high = 2 }
d1 = { dist = "fixed", value = 1 }
f = { dist = "log_uniform", low = 0.1, high = 1 }
"""


@pytest.fixture(scope="session")
def cli() -> str:
    path = os.environ.get("PDESYNC_CLI") or str(REPO / "target" / "release" / "pdesync")
    if not Path(path).is_file():
        pytest.skip(f"no pdesync binary at {path} (cargo build --release, or set PDESYNC_CLI)")
    return path


def run_cli(cli: str, *args: str) -> subprocess.CompletedProcess:
    out = subprocess.run([cli, *args], capture_output=True, text=True)
    assert out.returncode == 0, f"pdesync {' '.join(args)}: {out.stderr}"
    return out


@pytest.fixture
def spec_file(tmp_path: Path) -> Path:
    p = tmp_path / "small.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture
def sigint_raises():
    """SIGINT raising KeyboardInterrupt, as in an interactive session, for the Ctrl-C tests
    (`_thread.interrupt_main` stands for the key): a process started with SIGINT ignored (by
    `nohup`, or as a background job of a script) keeps it ignored, Python then installs no
    handler, and interrupt_main does nothing."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)
