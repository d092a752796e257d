"""Golden outputs: sha256 checksums of :func:`objectir.retarget` on the bundled sample photo.

These pin the exact uint8 output of the per-image solver and the shipped network so that a
refactor that should change nothing provably changes nothing. They are computed on one torch
thread (the reductions' order, and so the last bits, can depend on the thread count). The
axis method (what ``"auto"`` runs) is deliberately not pinned here: its parameters are still
being tuned (see ``docs/retargeting.md``). When a change is *meant* to alter an output, update
the checksum in the same commit and say so in the CHANGELOG.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import objectir

SAMPLE = Path(objectir.__file__).parent / "data" / "sample.jpg"
BOXES = [[120.0, 40.0, 330.0, 290.0]]  # the cat, input pixels of the 451 x 300 sample

GOLDEN = {
    ("solver", 0.5): ((300, 226, 3), "8814eca5bc7acf969ea182138c43d44f2bccdab84d3b738fbf73cc37eac8871e"),
    ("solver", 1.5): ((300, 676, 3), "0c02e6169e8a6d034ee25cd5dd71f68b84fb0a28db95637b47c11f20193a8a93"),
    ("net", 0.5): ((300, 226, 3), "dea253df10d8e0b3259443e7de2da6a35e5f38e72784246e2f97940e660aca7a"),
    ("net", 1.5): ((300, 676, 3), "de117df2e1786cc314ba35f83e8ae2d86b373b1f062d8c62543cd41f50526d2f"),
}


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@pytest.fixture(scope="module")
def sample() -> np.ndarray:
    with Image.open(SAMPLE) as im:
        return np.asarray(im.convert("RGB"))


@pytest.mark.slow
@pytest.mark.parametrize(("method", "ratio"), sorted(GOLDEN))
def test_golden_checksum(sample: np.ndarray, method: str, ratio: float) -> None:
    """retarget(sample, ratio, fixed boxes, detector=None) reproduces its pinned uint8 bytes."""
    shape, digest = GOLDEN[(method, ratio)]
    before = torch.get_num_threads()
    with _one_thread():
        out = objectir.retarget(sample, ratio, boxes=BOXES, method=method, detector=None)
    assert torch.get_num_threads() == before
    assert out.dtype == np.uint8
    assert out.shape == shape
    assert hashlib.sha256(np.ascontiguousarray(out).tobytes()).hexdigest() == digest


def test_one_thread_restores() -> None:
    """The one-thread block runs on one torch thread and gives back the caller's count."""
    before = torch.get_num_threads()
    with _one_thread():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
