"""Per-output measures: the paper's distortion error, retention, and what people see."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..metrics import distortion_error, scale_retention


def _vanished(boxes_out: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        w, h = boxes_out[:, 2] - boxes_out[:, 0], boxes_out[:, 3] - boxes_out[:, 1]
        gone: np.ndarray = np.isnan(boxes_out).any(axis=1) | ~(w > 0) | ~(h > 0)
        return gone


def _score(
    boxes_in: np.ndarray, boxes_out: Any, in_size: tuple[int, int], out_size: tuple[int, int] | None
) -> dict[str, Any]:
    bo = np.array([[math.nan] * 4 if b is None else list(b) for b in boxes_out], dtype=np.float64).reshape(
        -1, 4
    )
    errors = np.asarray(distortion_error(boxes_in, bo, reduction="none"), dtype=np.float64)
    if out_size is not None:
        s = math.sqrt(out_size[0] * out_size[1] / (in_size[0] * in_size[1]))
        retention = np.asarray(scale_retention(boxes_in, bo, s, reduction="none"), dtype=np.float64).tolist()
    else:
        retention = [math.nan] * len(errors)
    return {
        "errors": errors.tolist(),
        "retention": retention,
        "lost": int(_vanished(bo).sum()),
        "boxes_out": [None if np.isnan(b).any() else [round(float(v), 3) for v in b] for b in bo],
    }
