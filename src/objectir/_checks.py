"""Input validation shared by every public function.

Errors subclass the built-ins so callers catch bad input with one ``except ValueError``
(or ``TypeError`` for wrong types). Messages name the argument, the expectation, what
arrived, and the fix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

__all__ = [
    "ShapeError",
    "check_choice",
    "check_finite",
    "check_grid",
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


def check_finite(x: Tensor, name: str) -> None:
    """Raise ``ValueError`` if ``x`` holds NaN or inf."""
    if x.is_floating_point() and not bool(torch.isfinite(x).all()):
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
