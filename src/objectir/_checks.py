"""Input validation shared by every public function.

Errors subclass the built-ins so callers catch bad input with one ``except ValueError``
(or ``TypeError`` for wrong types). Messages name the argument, the expectation, what
arrived, and the fix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "ShapeError",
    "all_finite",
    "as_box_array",
    "as_boxes",
    "check_box_batch",
    "check_choice",
    "check_finite",
    "check_grid",
    "check_image",
    "check_positive",
    "check_shape",
    "check_size",
    "check_tensor",
]


class ShapeError(ValueError):
    """An argument has the wrong shape (a ``ValueError``)."""


def check_tensor(x: Any, name: str) -> Tensor:
    """Raise ``TypeError`` unless ``x`` is a ``torch.Tensor``; return it."""
    if not isinstance(x, Tensor):
        raise TypeError(
            f"{name} must be a torch.Tensor, got {type(x).__name__}; convert it with torch.as_tensor({name})"
        )
    return x


def check_shape(x: Tensor, name: str, pattern: Sequence[int | str | None], fix: str = "") -> None:
    """Check ``x.shape`` against ``pattern`` (ints must match, str/None are free).

    Example:
        >>> check_shape(torch.zeros(2, 3), "boxes", (None, 4))
        Traceback (most recent call last):
        ...
        objectir._checks.ShapeError: boxes must have shape (N, 4), got (2, 3)
    """
    ok = x.ndim == len(pattern) and all(
        not isinstance(p, int) or p == s for p, s in zip(pattern, x.shape, strict=True)
    )
    if not ok:
        want = ", ".join("N" if p is None else str(p) for p in pattern)
        msg = f"{name} must have shape ({want}), got {tuple(x.shape)}"
        if fix:
            msg += f"; {fix}"
        raise ShapeError(msg)


def all_finite(x: Tensor) -> bool:
    """Whether every element of the floating tensor ``x`` is finite (True for other dtypes).

    A sum first: any NaN or inf makes it non-finite, and it takes one pass without a boolean copy
    (``torch.isfinite(x).all()`` is over 10x slower on an image). Only a sum that is not finite
    (NaN, inf, or an overflow of finite values) is settled by the exact test.
    """
    if not x.is_floating_point() or x.numel() == 0:
        return True
    x = x.detach()
    return bool(torch.isfinite(x.sum())) or bool(torch.isfinite(x).all())


def check_finite(x: Tensor, name: str) -> None:
    """Raise ``ValueError`` if ``x`` holds NaN or inf."""
    if not all_finite(x):
        raise ValueError(f"{name} contains NaN or inf; replace them (torch.nan_to_num) or fix their source")


def check_positive(value: Any, name: str) -> float:
    """Return ``value`` as a float after checking it is a finite number > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def check_size(size: Any, name: str = "size") -> tuple[int, int]:
    """Return ``size`` as ``(h, w)`` ints >= 1, or raise with a clear message."""
    if isinstance(size, Tensor):
        size = size.tolist()
    if not isinstance(size, Sequence) or isinstance(size, str) or len(size) != 2:
        raise ValueError(f"{name} must be a pair (h, w) of positive ints, got {size!r}")
    out = []
    for s in size:
        if isinstance(s, bool) or not float(s).is_integer() or int(s) < 1:
            raise ValueError(f"{name} must be a pair (h, w) of ints >= 1, got {tuple(size)!r}")
        out.append(int(s))
    return out[0], out[1]


def check_grid(grid: Any, name: str = "grid") -> tuple[int, int]:
    """Return ``grid`` as ``(U, V)`` (rows, columns of quads), ints >= 1."""
    if isinstance(grid, int) and not isinstance(grid, bool):
        grid = (grid, grid)
    return check_size(grid, name)


def check_choice(value: Any, choices: Sequence[str], name: str) -> str:
    """``value`` if it is one of ``choices``, else ``ValueError`` naming them.

    Example:
        >>> check_choice("mean", ("mean", "sum"), "reduction")
        'mean'
    """
    if not isinstance(value, str) or value not in choices:
        want = ", ".join(repr(c) for c in choices)
        raise ValueError(f"{name} must be one of {want}, got {value!r}")
    return value


_CHANNELS = (1, 3, 4)


def check_image(
    image: Any,
    name: str = "image",
    *,
    channels: Sequence[int] | None = None,
    unbatched: bool = False,
    fix: str = "",
) -> Tensor:
    """Return ``image`` after checking it is a floating ``(B, C, H, W)`` tensor.

    Args:
        image: the argument to check.
        name: its name in the messages.
        channels: the allowed channel counts (``None``: any); ``(1, 3, 4)`` is grey, RGB, RGBA.
        unbatched: also accept one image ``(C, H, W)`` (returned as it arrived).
        fix: how to make a non-floating image floating (default ``{name}.float() / 255``).

    Raises:
        TypeError: not a tensor, or not floating. ShapeError: wrong number of axes or channels.

    Example:
        >>> check_image(torch.zeros(1, 3, 8, 8), channels=(1, 3, 4)).shape
        torch.Size([1, 3, 8, 8])
    """
    img = check_tensor(image, name)
    if unbatched:
        if img.ndim not in (3, 4):
            raise ShapeError(
                f"{name} must have shape (C, H, W) or (B, C, H, W), got {tuple(img.shape)}; "
                "pass one image or a batch of images"
            )
    else:
        check_shape(img, name, ("B", "C", "H", "W"), f"add a batch axis with {name}[None]")
    if not img.is_floating_point():
        fix = fix or f"{name}.float() / 255"
        raise TypeError(f"{name} must be a floating tensor in [0, 1], got {img.dtype}; use {fix}")
    c = img.shape[-3]
    if channels is not None and c not in channels:
        kinds = f"{tuple(channels)} channels"
        if tuple(channels) == _CHANNELS:
            kinds = "1, 3 or 4 channels (grey, RGB, RGBA)"
        raise ShapeError(
            f"{name} must have {kinds}, got {c} in shape {tuple(img.shape)}; channels come first: (C, H, W)"
        )
    return img


def check_box_batch(obj: Any, name: str, batch: int | None = None) -> Tensor:
    """Return ``obj`` after checking it is a padded floating ``(B, N, 4)`` box tensor.

    ``batch``, when given, is the number of images the boxes must match.
    """
    boxes = check_tensor(obj, name)
    check_shape(
        boxes,
        name,
        ("B", "N", 4),
        f"pass a padded (B, N, 4) [x1, y1, x2, y2] tensor; add a batch axis with {name}[None]",
    )
    if not boxes.is_floating_point():
        raise TypeError(f"{name} must be a floating tensor, got {boxes.dtype}; use {name}.float()")
    if batch is not None and boxes.shape[0] != batch:
        raise ShapeError(f"{name} has batch {boxes.shape[0]}, expected {batch} (one row of boxes per image)")
    return boxes


def as_boxes(
    boxes: Any, in_size: tuple[int, int], name: str = "boxes", *, keep_graph: bool = False
) -> Tensor:
    """Validate one image's boxes: ``(N, 4)`` finite, ``x2 > x1``, ``y2 > y1``, inside the image.

    Convention:
        boxes ``[x1, y1, x2, y2]`` pixels of an image of size ``in_size = (h, w)``.

    Args:
        boxes: ``(N, 4)`` tensor, array or list of boxes (a single box ``(4,)`` is one row).
        in_size: ``(h, w)`` of the image the boxes live on.
        name: the argument's name in the messages.
        keep_graph: keep the autograd graph of a tensor that requires grad (checked on a
            detached copy).

    Returns:
        A float64 CPU ``(N, 4)`` tensor.

    Raises:
        TypeError: not array-like. ShapeError: not ``(N, 4)``. ValueError: NaN, inf, empty or
        reversed boxes, or boxes outside the image.

    Example:
        >>> as_boxes([1, 2, 5, 6], (8, 8))
        tensor([[1., 2., 5., 6.]], dtype=torch.float64)
    """
    if keep_graph and isinstance(boxes, Tensor) and boxes.requires_grad:
        checked = as_boxes(boxes, in_size, name)
        return boxes.to(device="cpu", dtype=torch.float64).reshape(checked.shape)
    if isinstance(boxes, Tensor):
        t = boxes.detach().to(torch.float64).cpu()
    else:
        try:
            t = torch.as_tensor(np.asarray(boxes, dtype=np.float64))
        except (TypeError, ValueError):
            raise TypeError(
                f"{name} must be an (N, 4) array of [x1, y1, x2, y2], got {type(boxes).__name__}"
            ) from None
    if t.numel() == 0:
        return t.reshape(0, 4)
    if t.ndim == 1 and t.shape[0] == 4:
        t = t[None]
    if t.ndim != 2 or t.shape[1] != 4:
        raise ShapeError(f"{name} must have shape (N, 4) [x1, y1, x2, y2], got {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name} contains NaN or inf")
    h, w = in_size
    bad = (t[:, 2] <= t[:, 0]) | (t[:, 3] <= t[:, 1])
    if bool(bad.any()):
        k = int(bad.nonzero()[0])
        raise ValueError(f"{name}[{k}] = {t[k].tolist()} needs x2 > x1 and y2 > y1 ([x1, y1, x2, y2] pixels)")
    tol = 1e-6 * max(h, w)
    out = (t[:, 0] < -tol) | (t[:, 1] < -tol) | (t[:, 2] > w + tol) | (t[:, 3] > h + tol)
    if bool(out.any()):
        k = int(out.nonzero()[0])
        raise ValueError(
            f"{name}[{k}] = {t[k].tolist()} lies outside the {w}x{h} image (x in [0, {w}], y in [0, {h}]); "
            "clip it to the image"
        )
    return t


def as_box_array(boxes: Any, name: str, *, allow_missing: bool) -> np.ndarray:
    """``boxes`` as a float64 ``(N, 4)`` array; ``None`` rows become NaN where ``allow_missing``."""
    fix = f"pass {name} as an (N, 4) array of [x1, y1, x2, y2] rows"
    if isinstance(boxes, torch.Tensor):
        arr = boxes.detach().to("cpu", torch.float64).numpy()
    elif isinstance(boxes, np.ndarray) and boxes.dtype != object:
        if not (np.issubdtype(boxes.dtype, np.number) or boxes.dtype == np.bool_):
            raise TypeError(f"{name} must hold numbers, got dtype {boxes.dtype}; {fix}")
        arr = boxes.astype(np.float64)
    elif isinstance(boxes, (Sequence, np.ndarray)) and not isinstance(boxes, (str, bytes)):
        rows = []
        for k, row in enumerate(boxes.tolist() if isinstance(boxes, np.ndarray) else boxes):
            if row is None:
                if not allow_missing:
                    raise ValueError(
                        f"{name}[{k}] is None; every input object needs a box (only boxes_out may mark "
                        "vanished objects with None)"
                    )
                rows.append([math.nan] * 4)
                continue
            if isinstance(row, torch.Tensor):
                row = row.tolist()
            if not isinstance(row, (Sequence, np.ndarray)) or isinstance(row, (str, bytes)) or len(row) != 4:
                raise ShapeError(f"{name}[{k}] must be a box [x1, y1, x2, y2], got {row!r}; {fix}")
            try:
                rows.append([float(x) for x in row])
            except (TypeError, ValueError):
                raise TypeError(f"{name}[{k}] must hold 4 numbers, got {row!r}") from None
        arr = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    else:
        raise TypeError(
            f"{name} must be a tensor, a numpy array or a list of boxes, got {type(boxes).__name__}"
        )
    if arr.size == 0:
        arr = arr.reshape(0, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ShapeError(
            f"{name} must have shape (N, 4), got {arr.shape}; {fix} "
            "(one image at a time; a single box is [box])"
        )
    if np.isinf(arr).any():
        raise ValueError(f"{name} contains inf; clip the boxes to the image")
    return arr
