"""The examples run and write what they promise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def test_retarget_photo_example(tmp_path: Path) -> None:
    """examples/retarget_photo.py writes a two-row figure and refuses to overwrite it."""
    out = tmp_path / "fig.png"
    cmd = [
        sys.executable,
        str(ROOT / "examples" / "retarget_photo.py"),
        "-o",
        str(out),
        "--boxes",
        "100,50,300,250",
    ]
    done = subprocess.run(
        cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    assert done.returncode == 0, done.stderr
    w, h = Image.open(out).size
    # rows: 0.5x (451 + 451 * 0.5 * 2 + gaps) and 1.5x (451 + 676 * 2 + gaps); two rows of 300 px + gap
    assert h == 2 * 300 + 8 and w > 451 + 2 * 676
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode != 0 and "--force" in again.stderr


def test_sdist_ships_examples_and_benchmarks() -> None:
    """The sdist includes examples/ and benchmarks/, so this file's tests also run from an sdist."""
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    include = config["tool"]["hatch"]["build"]["targets"]["sdist"]["include"]
    assert {"examples", "benchmarks", "tests", "src/objectir"} <= set(include)
