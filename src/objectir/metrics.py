"""Retargeting quality metrics on object boxes (paper Sec. 3.3).

:func:`distortion_error` is the paper's distortion error ``E(I, J)``: how much the aspect ratio
of each object's box changed. :func:`scale_retention` complements it: how much of each object's
expected area survived, so that a method cannot score well by shrinking objects away.

Both work on the boxes of any method's output: for a mesh method, map the input boxes with
:func:`objectir.map_boxes` (as the paper does, Sec. 4.3); for any other, detect and match.

Convention:
    - boxes ``[x1, y1, x2, y2]`` in continuous pixel coordinates (``x2``, ``y2`` exclusive edges),
      width ``x2 - x1``, height ``y2 - y1``; ``boxes_in`` on the input image, ``boxes_out`` on the
      output, row ``i`` of both the same object;
    - accepted as a torch tensor, a numpy array or a sequence of 4-sequences, shape ``(N, 4)``;
      in ``boxes_out`` a row that is ``None``, holds a NaN, or has width or height ``<= 0`` is an
      object that vanished from the output;
    - the results are plain Python floats (``reduction="mean"`` / ``"sum"``) or a float64 numpy
      array (``"none"``); nothing here is differentiable (use :mod:`objectir.losses` to train).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._checks import ShapeError, as_box_array, check_choice, check_positive

__all__ = ["distortion_error", "scale_retention"]

_REDUCTIONS = ("mean", "sum", "none")


def _pair(boxes_in: Any, boxes_out: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked input boxes, output boxes and the ``(N,)`` mask of vanished objects."""
    bi = as_box_array(boxes_in, "boxes_in", allow_missing=False)
    bo = as_box_array(boxes_out, "boxes_out", allow_missing=True)
    if np.isnan(bi).any():
        raise ValueError("boxes_in contains NaN; every input object needs a finite box")
    w, h = bi[:, 2] - bi[:, 0], bi[:, 3] - bi[:, 1]
    if ((w <= 0) | (h <= 0)).any():
        bad = np.nonzero((w <= 0) | (h <= 0))[0].tolist()
        raise ValueError(f"boxes_in rows {bad} have width or height <= 0; drop degenerate input boxes")
    if bo.shape[0] != bi.shape[0]:
        raise ShapeError(
            f"boxes_out must have one row per input box ({bi.shape[0]}), got {bo.shape[0]}; "
            "mark a vanished object with a None row instead of dropping it"
        )
    return bi, bo, _vanished(bo)


def _vanished(boxes_out: np.ndarray) -> np.ndarray:
    """The ``(N,)`` mask of objects that vanished from the output: the one rule of the metrics.

    An output box vanished when its row holds a NaN (a ``None`` row) or its width or height is not
    ``> 0``.

    Example:
        >>> _vanished(np.array([[0.0, 0.0, 4.0, 4.0], [2.0, 0.0, 2.0, 4.0], [np.nan] * 4]))
        array([False,  True,  True])
    """
    with np.errstate(invalid="ignore"):
        wo, ho = boxes_out[:, 2] - boxes_out[:, 0], boxes_out[:, 3] - boxes_out[:, 1]
        gone: np.ndarray = np.isnan(boxes_out).any(axis=1) | ~(wo > 0) | ~(ho > 0)
    return gone


def _reduce(values: np.ndarray, reduction: str) -> float | np.ndarray:
    if reduction == "none":
        return values
    if reduction == "sum":
        return float(values.sum())
    return float(values.mean()) if values.size else math.nan


def distortion_error(boxes_in: Any, boxes_out: Any, *, reduction: str = "mean") -> float | np.ndarray:
    """The paper's distortion error ``E(I, J)`` (Sec. 3.3): relative change of each box's aspect ratio.

    ``E = 1/N sum_i |ar(O^I_i) - ar(O^J_i)| / ar(O^I_i)`` with ``ar = w / h``. An object that
    vanished from the output (its ``boxes_out`` row is ``None``, holds a NaN, or has ``w <= 0`` or
    ``h <= 0``) counts ``ar(O^J_i) = 0``, i.e. an error of 1, as the paper prescribes. Uniform
    scaling gives 0; scaling the width alone by ``r`` gives ``|1 - r|`` per object. Lower is better.

    Convention:
        boxes ``[x1, y1, x2, y2]`` pixels, ``(N, 4)``, row ``i`` of both the same object.

    Args:
        boxes_in: ``(N, 4)`` object boxes in the input image (tensor, array or list of 4-lists);
            every one needs ``w > 0`` and ``h > 0``.
        boxes_out: ``(N, 4)`` the same objects' boxes in the output; ``None`` rows (in a list) or
            NaN rows mark vanished objects.
        reduction: ``"mean"`` (the paper's ``E``; ``float('nan')`` when ``N = 0``, since there is no
            object to score), ``"sum"`` (0.0 when ``N = 0``) or ``"none"`` (the ``(N,)`` per-object
            errors as a float64 numpy array).

    Returns:
        A float, or a ``(N,)`` float64 array for ``reduction="none"``.

    Raises:
        ShapeError: boxes not ``(N, 4)``, or different numbers of rows.
        TypeError: unsupported types.
        ValueError: NaN, inf or degenerate input boxes, inf output boxes, bad ``reduction``.

    Example:
        >>> boxes_in = [[0, 0, 10, 20], [5, 5, 15, 10]]
        >>> distortion_error(boxes_in, [[0, 0, 5, 20], [2.5, 5, 7.5, 10]])  # width halved
        0.5
        >>> distortion_error(boxes_in, [[0, 0, 5, 10], None], reduction="none").tolist()
        [0.0, 1.0]
    """
    reduction = check_choice(reduction, _REDUCTIONS, "reduction")
    bi, bo, vanished = _pair(boxes_in, boxes_out)
    ar_in = (bi[:, 2] - bi[:, 0]) / (bi[:, 3] - bi[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ar_out = np.where(vanished, 0.0, (bo[:, 2] - bo[:, 0]) / (bo[:, 3] - bo[:, 1]))
    return _reduce(np.abs(ar_in - ar_out) / ar_in, reduction)


def scale_retention(
    boxes_in: Any, boxes_out: Any, scale: float, *, reduction: str = "mean"
) -> float | np.ndarray:
    """Mean over objects of output box area / (``scale^2`` x input box area); a vanished object counts 0.

    With ``scale`` the uniform scale the objects should follow (the paper's adaptive
    ``s = sqrt(W(J) H(J) / (W(I) H(I)))``, e.g. ``sqrt(ratio)`` for width-only retargeting), 1
    means an object kept its expected area, below 1 that it shrank. Read it next to
    :func:`distortion_error`: a method that keeps aspect ratios by shrinking objects away scores a
    low distortion error but a low retention.

    Convention:
        boxes ``[x1, y1, x2, y2]`` pixels, ``(N, 4)``, row ``i`` of both the same object.

    Args:
        boxes_in: ``(N, 4)`` object boxes in the input image.
        boxes_out: ``(N, 4)`` the same objects in the output (``None`` / NaN / empty rows vanished).
        scale: the expected uniform scale ``s > 0``.
        reduction: ``"mean"`` (``float('nan')`` when ``N = 0``), ``"sum"`` or ``"none"`` (``(N,)`` array).

    Returns:
        A float, or a ``(N,)`` float64 array for ``reduction="none"``.

    Raises:
        ShapeError: boxes not ``(N, 4)``, or different numbers of rows.
        TypeError: unsupported types, ``scale`` not a number.
        ValueError: bad boxes (as :func:`distortion_error`), ``scale <= 0``, bad ``reduction``.

    Example:
        >>> scale_retention([[0, 0, 10, 10]], [[0, 0, 5, 5]], scale=0.5)
        1.0
        >>> boxes_in, boxes_out = [[0, 0, 10, 10], [0, 0, 4, 4]], [[0, 0, 5, 10], None]
        >>> scale_retention(boxes_in, boxes_out, scale=0.5, reduction="none").tolist()
        [2.0, 0.0]
    """
    reduction = check_choice(reduction, _REDUCTIONS, "reduction")
    s = check_positive(scale, "scale")
    bi, bo, vanished = _pair(boxes_in, boxes_out)
    area_in = (bi[:, 2] - bi[:, 0]) * (bi[:, 3] - bi[:, 1])
    with np.errstate(invalid="ignore"):
        area_out = np.where(vanished, 0.0, (bo[:, 2] - bo[:, 0]) * (bo[:, 3] - bo[:, 1]))
    return _reduce(area_out / (s * s * area_in), reduction)
