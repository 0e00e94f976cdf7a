"""examples/python/*.py run (at small sizes) and write their PNGs."""

import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

pytest.importorskip("matplotlib")

EXAMPLES = {
    "paper_figure.py": ["--t-end", "1"],
    "gain_study.py": ["--points", "3", "--grid", "16", "--dt", "0.004"],
    "monte_carlo.py": ["--instances", "200", "--t-end", "0.5", "--grid", "30"],
}


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_example_writes_its_png(name, tmp_path):
    script = REPO / "examples" / "python" / name
    out = subprocess.run(
        [sys.executable, str(script), "--out", str(tmp_path), *EXAMPLES[name]],
        capture_output=True, text=True, timeout=600,
    )
    assert out.returncode == 0, out.stderr
    png = tmp_path / (Path(name).stem + ".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000
