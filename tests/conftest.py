"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest
import torch

#: The devices a device-following test runs on: the CPU always, CUDA where there is one.
DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")),
]


@pytest.fixture(params=DEVICES)
def device(request: pytest.FixtureRequest) -> str:
    """Each of :data:`DEVICES` in turn (CUDA skipped where it is missing)."""
    param: str = request.param
    return param
