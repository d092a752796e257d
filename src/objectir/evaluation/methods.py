"""The methods the harness runs, and :func:`run_method` (one method on one image, boxes mapped)."""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch


def _objectir_names() -> tuple[str, ...]:
    """The registered objectir methods the harness runs (those with a ``+det`` variant)."""
    from ..methods import get_method, method_names

    return tuple(m for m in method_names() if get_method(m).detect_label is not None)


def label(method: str) -> str:
    """The report label of a method key (``NAME``, ``NAME+det`` or a baseline), from the registry.

    Example:
        >>> label("solver+det"), label("crop")
        ('Object-IR solver, detected boxes', 'CR (centre crop)')
    """
    from ..methods import baseline_names, get_baseline, get_method

    if method in baseline_names():
        return get_baseline(method).label
    if method.endswith("+det"):
        found = get_method(method[: -len("+det")]).detect_label
        if found is None:
            raise ValueError(f"method {method!r} has no +det variant")
        return found
    return get_method(method).label


@dataclass
class MethodOutput:
    """What one method made of one image.

    Attributes:
        image: the output, ``(h', w', 3)`` uint8.
        boxes: ``(N, 4)`` float64: the annotated boxes mapped into the output (NaN rows or zero
            width: vanished).
        size: ``(h', w')``.
        seconds: wall clock of the method call.
        extra: ``source_mesh``/``target_mesh``/``used_boxes`` (objectir), ``mapper`` (baselines).
    """

    image: np.ndarray
    boxes: np.ndarray
    size: tuple[int, int]
    seconds: float
    extra: dict[str, Any] = field(default_factory=dict)


@functools.cache
def _probe(method: str) -> str | None:
    """``None`` if ``retarget(method=method)`` runs here (e.g. its weights exist), else why not."""
    from ..retarget import retarget

    img = np.zeros((32, 48, 3), np.uint8)
    try:
        retarget(img, 0.5, boxes=[[8, 8, 24, 24]], method=method, detector=None)
    except Exception as err:
        return f"retarget(method={method!r}) cannot run here: {type(err).__name__}: {err}"
    return None


def available_methods() -> dict[str, str | None]:
    """Every method key, mapped to ``None`` when it can run here or to the reason it cannot.

    Example:
        >>> available_methods()["scale"] is None
        True
    """
    from ..methods import baseline_names, get_baseline, get_method

    out: dict[str, str | None] = {}
    for m in _objectir_names():
        spec = get_method(m)
        # a learned method needs its weights: a probe run says whether it runs here
        why = spec.available() if spec.available is not None else _probe(m) if spec.learned else None
        out[m] = why
        out[m + "+det"] = why
    for m in baseline_names():
        check = get_baseline(m).available
        out[m] = None if check is None else check()
    return out


def _ratio_pair(ratio: float | tuple[float, float]) -> tuple[float, float]:
    if isinstance(ratio, tuple):
        return float(ratio[0]), float(ratio[1])
    return 1.0, float(ratio)


def run_method(
    method: str, image: np.ndarray, ratio: float | tuple[float, float], boxes: np.ndarray
) -> MethodOutput:
    """Run one method on one image and map the annotated ``boxes`` into its output.

    Args:
        method: a key of :func:`available_methods`.
        image: ``(H, W, 3)`` uint8.
        ratio: width ratio, or ``(height_ratio, width_ratio)``.
        boxes: ``(N, 4)`` annotated boxes (given to the method unless it detects its own).

    Returns:
        A :class:`MethodOutput`.

    Example:
        >>> img = np.zeros((40, 60, 3), np.uint8)
        >>> out = run_method("scale", img, 0.5, np.array([[10.0, 10.0, 30.0, 20.0]]))
        >>> out.size, out.boxes.tolist()
        ((40, 30), [[5.0, 10.0, 15.0, 20.0]])
    """
    pair = _ratio_pair(ratio)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    from ..methods import baseline_names, get_baseline

    if method in baseline_names():
        fn = get_baseline(method).run
        assert fn is not None  # registered baselines have a function
        t0 = time.perf_counter()
        res = fn(image, ratio=pair)
        seconds = time.perf_counter() - t0
        mapped = np.asarray(res.mapper.map_boxes(boxes), dtype=np.float64).reshape(-1, 4)
        return MethodOutput(res.image, mapped, res.size, seconds, {"mapper": res.mapper})
    detect = method.endswith("+det")
    base = method[: -len("+det")] if detect else method
    if base not in _objectir_names():
        raise ValueError(f"method must be one of {', '.join(available_methods())}, got {method!r}")
    from ..retarget import retarget
    from ..warp import map_boxes

    t0 = time.perf_counter()
    res = retarget(
        image,
        pair,
        boxes=None if detect else boxes,
        method=base,
        detector="default" if detect else None,
        return_result=True,
    )
    seconds = time.perf_counter() - t0
    if boxes.shape[0]:
        mapped_t = map_boxes(torch.as_tensor(boxes, dtype=torch.float64), res.source_mesh, res.target_mesh)
        mapped = mapped_t.detach().cpu().numpy().reshape(-1, 4)
        # a method that crops leaves parts of boxes outside the output: clip (zero width: vanished)
        h2, w2 = res.size
        mapped = np.clip(mapped, 0.0, np.array([w2, h2, w2, h2], dtype=np.float64))
    else:
        mapped = boxes.copy()
    extra = {"source_mesh": res.source_mesh, "target_mesh": res.target_mesh, "used_boxes": res.boxes[0]}
    return MethodOutput(res.image, mapped, tuple(res.size), seconds, extra)


# ----------------------------------------------------------------------------- scoring


def _warm_up(methods: Iterable[str], pairs: Sequence[tuple[float, float]]) -> None:
    """One untimed run per method on a small image (imports, JIT caches, allocator)."""
    img = (np.random.default_rng(0).random((48, 72, 3)) * 255).astype(np.uint8)
    boxes = np.array([[20.0, 12.0, 44.0, 40.0]])
    for m in methods:
        for p in {(p[0] < 1 or p[1] < 1): p for p in pairs}.values():
            with contextlib.suppress(Exception):  # failures are recorded in the real run
                run_method(m, img, p, boxes)


# ----------------------------------------------------------------------------- command line
