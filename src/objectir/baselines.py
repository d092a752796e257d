"""Comparison methods for evaluation: plain scaling (SCL), centre cropping (CR), seam carving (SC).

Every method returns a :class:`BaselineResult`: the output image and a coordinate map from the
input to the output (:class:`AffineMap` or :class:`PixelMap`), so object boxes can be mapped and
scored exactly, as objectir's own meshes are (Object-IR, Sec. 3.3 and 4.3).

Seam carving (Avidan and Shamir, 2007) runs through the established ``seam-carving`` package
(PyPI, MIT licence), an optional dependency: ``pip install objectir[peers]``. The algorithm is
patented in some countries; objectir never depends on it by default, ships no implementation of it,
and uses it only as an evaluation baseline (see ``docs/evaluation.md``).

Convention:
    - ``size`` is ``(h', w')``; ``ratio`` is target width / source width (height kept), or a pair
      ``(height_ratio, width_ratio)``, as in :func:`objectir.retarget`;
    - points are ``(x, y)`` pixels and boxes ``[x1, y1, x2, y2]`` pixels (``x2``, ``y2`` exclusive
      edges), origin top-left; pixel ``(i, j)`` covers ``[j, j + 1) x [i, i + 1)``;
    - images as in :func:`objectir.retarget`: numpy ``(H, W[, C])`` uint8 or float in [0, 1], PIL,
      or torch ``(C, H, W)`` / ``(1, C, H, W)``; the output comes back in the input's type, dtype
      and layout (``BaselineResult.image``) and as a ``(1, C, h', w')`` float tensor
      (``BaselineResult.tensor``);
    - a mapped box that vanished from the output has zero width or height (a crop clips it to the
      border) or is a NaN row (seam carving removed every one of its pixels); both are read as
      vanished by :func:`objectir.distortion_error` and :func:`objectir.scale_retention`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ._checks import ShapeError
from ._convert import from_tensor, to_tensor
from .retarget import target_size

__all__ = [
    "SEAM_BACKENDS",
    "AffineMap",
    "BaselineResult",
    "PixelMap",
    "crop",
    "scale",
    "seam_carve",
]

#: Seam-carving backends :func:`seam_carve` accepts (``"auto"`` picks the first installed one).
SEAM_BACKENDS = ("auto", "seam-carving")

_PEERS_HINT = "pip install objectir[peers]"


# ----------------------------------------------------------------------------- coordinate maps


def _as_points(x: Any, last: int, name: str) -> tuple[np.ndarray, Tensor | None]:
    """``x`` as a float64 ``(N, last)`` array, and the tensor it came from (to give results back)."""
    like = x if isinstance(x, Tensor) else None
    if isinstance(x, Tensor):
        arr = x.detach().to("cpu", torch.float64).numpy()
    else:
        try:
            arr = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(
                f"{name} must be an (N, {last}) array of numbers, got {type(x).__name__}"
            ) from None
    if arr.size == 0:
        arr = arr.reshape(0, last)
    if arr.ndim == 1 and arr.shape[0] == last:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != last:
        what = "(x, y) points" if last == 2 else "[x1, y1, x2, y2] boxes"
        raise ShapeError(f"{name} must have shape (N, {last}) {what}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf; map finite coordinates only")
    return arr, like


def _give_back(arr: np.ndarray, like: Tensor | None) -> Any:
    if like is None:
        return arr
    dt = like.dtype if like.is_floating_point() else torch.float64
    return torch.as_tensor(arr, dtype=dt, device=like.device)


class _Map:
    """Shared surface of the coordinate maps: ``__call__`` dispatches on the last axis."""

    in_size: tuple[int, int]
    out_size: tuple[int, int]

    def map_points(self, points: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def map_boxes(self, boxes: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, coords: Any) -> Any:
        """Map ``(N, 2)`` points or ``(N, 4)`` boxes (by the size of the last axis)."""
        shape = tuple(coords.shape) if hasattr(coords, "shape") else np.shape(coords)
        if len(shape) >= 1 and shape[-1] == 2:
            return self.map_points(coords)
        if len(shape) >= 1 and shape[-1] == 4:
            return self.map_boxes(coords)
        raise ShapeError(f"coords must have shape (N, 2) points or (N, 4) boxes, got {shape}")


class AffineMap(_Map):
    """``x' = sx * x + tx``, ``y' = sy * y + ty``: the map of a scaling or a crop-and-scale.

    Convention:
        input ``(x, y)`` pixels of an ``in_size`` image to output pixels of an ``out_size`` image.
        Points outside the output become NaN; boxes are clipped to ``[0, w'] x [0, h']``, so a box
        cut out entirely has zero width or height (it vanished).

    Args:
        in_size: ``(h, w)`` of the input.
        out_size: ``(h', w')`` of the output.
        scale: ``(sx, sy)``.
        offset: ``(tx, ty)`` in output pixels.

    Example:
        >>> m = AffineMap((10, 20), (10, 10), scale=(1.0, 1.0), offset=(-5.0, 0.0))  # a centre crop
        >>> m.map_boxes([[0, 0, 4, 4], [3, 2, 9, 8]]).tolist()
        [[0.0, 0.0, 0.0, 4.0], [0.0, 2.0, 4.0, 8.0]]
    """

    def __init__(
        self,
        in_size: tuple[int, int],
        out_size: tuple[int, int],
        *,
        scale: tuple[float, float],
        offset: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.in_size = (int(in_size[0]), int(in_size[1]))
        self.out_size = (int(out_size[0]), int(out_size[1]))
        self.scale = (float(scale[0]), float(scale[1]))
        self.offset = (float(offset[0]), float(offset[1]))

    def __repr__(self) -> str:
        return (
            f"AffineMap(in_size={self.in_size}, out_size={self.out_size}, scale={self.scale}, "
            f"offset={self.offset})"
        )

    def map_points(self, points: Any) -> Any:
        """Map ``(N, 2)`` ``(x, y)`` points; points that leave the output are NaN."""
        p, like = _as_points(points, 2, "points")
        (sx, sy), (tx, ty) = self.scale, self.offset
        out = np.stack([p[:, 0] * sx + tx, p[:, 1] * sy + ty], axis=1)
        h2, w2 = self.out_size
        outside = (out[:, 0] < 0) | (out[:, 0] > w2) | (out[:, 1] < 0) | (out[:, 1] > h2)
        out[outside] = np.nan
        return _give_back(out, like)

    def map_boxes(self, boxes: Any) -> Any:
        """Map ``(N, 4)`` boxes, clipped to the output (a box cut out has zero width or height)."""
        b, like = _as_points(boxes, 4, "boxes")
        (sx, sy), (tx, ty) = self.scale, self.offset
        out = b * np.array([sx, sy, sx, sy]) + np.array([tx, ty, tx, ty])
        h2, w2 = self.out_size
        out = np.clip(out, 0.0, np.array([w2, h2, w2, h2], dtype=np.float64))
        return _give_back(out, like)


class PixelMap(_Map):
    """An exact per-pixel map: where each input pixel landed in the output, or nowhere.

    Convention:
        ``where[i, j] = (x', y')`` is the output pixel (column, row) of input pixel ``(i, j)``, or
        ``(-1, -1)`` when it was removed. A point maps with its pixel (keeping its offset inside the
        pixel), or to NaN when that pixel was removed. A box maps to the bounding box of the output
        pixels of its surviving pixels (those whose centres lie inside it, at least the pixel that
        holds its centre), ``[min x', min y', max x' + 1, max y' + 1]``; a box with no surviving
        pixel vanished and maps to a NaN row.

    Args:
        where: ``(H, W, 2)`` integer array.
        out_size: ``(h', w')`` of the output.

    Example:
        >>> where = np.array([[[0, 0], [-1, -1], [1, 0]]])  # 1 x 3 image, middle column removed
        >>> m = PixelMap(where, (1, 2))
        >>> m.map_boxes([[0, 0, 3, 1], [1, 0, 2, 1]]).tolist()
        [[0.0, 0.0, 2.0, 1.0], [nan, nan, nan, nan]]
        >>> m.map_points([[2.25, 0.5]]).tolist()
        [[1.25, 0.5]]
    """

    def __init__(self, where: np.ndarray, out_size: tuple[int, int]) -> None:
        where = np.asarray(where)
        if where.ndim != 3 or where.shape[2] != 2 or not np.issubdtype(where.dtype, np.integer):
            raise ShapeError(f"where must be an (H, W, 2) integer array, got {where.shape} {where.dtype}")
        self.where = where
        self.in_size = (int(where.shape[0]), int(where.shape[1]))
        self.out_size = (int(out_size[0]), int(out_size[1]))

    def __repr__(self) -> str:
        return f"PixelMap(in_size={self.in_size}, out_size={self.out_size})"

    @property
    def kept(self) -> np.ndarray:
        """``(H, W)`` bool: which input pixels survive in the output."""
        return self.where[..., 0] >= 0

    def map_points(self, points: Any) -> Any:
        """Map ``(N, 2)`` ``(x, y)`` points through their pixels; removed pixels give NaN."""
        p, like = _as_points(points, 2, "points")
        h, w = self.in_size
        col = np.clip(np.floor(p[:, 0]).astype(np.int64), 0, w - 1)
        row = np.clip(np.floor(p[:, 1]).astype(np.int64), 0, h - 1)
        dst = self.where[row, col].astype(np.float64)
        out = dst + (p - np.stack([col, row], axis=1))
        out[dst[:, 0] < 0] = np.nan
        return _give_back(out, like)

    def map_boxes(self, boxes: Any) -> Any:
        """Map ``(N, 4)`` boxes to the bounding boxes of their surviving pixels (NaN: vanished)."""
        b, like = _as_points(boxes, 4, "boxes")
        h, w = self.in_size
        out = np.full((b.shape[0], 4), np.nan)
        for k, (x1, y1, x2, y2) in enumerate(b):
            c0, r0 = math.ceil(x1 - 0.5), math.ceil(y1 - 0.5)
            c1, r1 = max(math.ceil(x2 - 0.5), c0 + 1), max(math.ceil(y2 - 0.5), r0 + 1)
            c0, c1 = min(max(c0, 0), w - 1), min(max(c1, 1), w)
            r0, r1 = min(max(r0, 0), h - 1), min(max(r1, 1), h)
            block = self.where[r0:r1, c0:c1].reshape(-1, 2)
            block = block[block[:, 0] >= 0]
            if block.shape[0]:
                lo, hi = block.min(axis=0), block.max(axis=0) + 1
                out[k] = [lo[0], lo[1], hi[0], hi[1]]
        return _give_back(out, like)


# ----------------------------------------------------------------------------- results


@dataclass
class BaselineResult:
    """The output of a baseline and where the input went.

    Attributes:
        image: the output in the caller's type, dtype and layout.
        tensor: the output as a ``(1, C, h', w')`` float tensor in [0, 1].
        mapper: input -> output coordinate map (``mapper(points)`` for ``(N, 2)``,
            ``mapper(boxes)`` for ``(N, 4)``, or ``mapper.map_points`` / ``mapper.map_boxes``).
        size: ``(h', w')``.
        method: ``"scale"``, ``"crop"`` or ``"seam_carve"``.
        info: ``seconds`` (wall clock of the method itself) and method details.
    """

    image: Any
    tensor: Tensor
    mapper: AffineMap | PixelMap
    size: tuple[int, int]
    method: str
    info: dict[str, Any] = field(default_factory=dict)

    def map_boxes(self, boxes: Any) -> Any:
        """Shorthand for ``self.mapper.map_boxes(boxes)``."""
        return self.mapper.map_boxes(boxes)


def _prepare(image: Any, size: Any, ratio: Any) -> tuple[Tensor, Any, tuple[int, int], tuple[int, int]]:
    tensor, spec = to_tensor(image, name="image")
    if tensor.shape[0] != 1:
        raise ShapeError(
            f"image must hold one image, got a batch of {tensor.shape[0]}; call once per image (image[i])"
        )
    h, w = int(tensor.shape[-2]), int(tensor.shape[-1])
    return tensor, spec, (h, w), target_size((h, w), ratio, size)


def _resize(t: Tensor, size: tuple[int, int]) -> Tensor:
    if tuple(t.shape[-2:]) == tuple(size):
        return t.clone()
    return F.interpolate(t, size=size, mode="bilinear", align_corners=False, antialias=True).clamp(0, 1)


# ----------------------------------------------------------------------------- SCL and CR


def scale(
    image: Any, size: Sequence[int] | None = None, *, ratio: float | Sequence[float] | None = None
) -> BaselineResult:
    """Plain scaling (SCL): resize the whole image to ``size``, bilinear with antialiasing.

    Convention:
        ``size = (h', w')`` or ``ratio`` (target width / source width, or ``(height, width)``);
        the map is ``x' = x * w' / w``, ``y' = y * h' / h`` (pixel edges to pixel edges, the
        ``align_corners=False`` convention), so scaling the width alone by ``r`` changes every
        box's aspect ratio by exactly ``w' / w``.

    Args:
        image: numpy ``(H, W[, C])`` uint8 or float in [0, 1], PIL, or torch ``(C, H, W)`` /
            ``(1, C, H, W)``.
        size: ``(h', w')`` output size (or give ``ratio``).
        ratio: target width / source width, or ``(height_ratio, width_ratio)``.

    Returns:
        A :class:`BaselineResult` with an :class:`AffineMap`.

    Raises:
        ValueError: neither or both of ``size`` and ``ratio``, a bad size or ratio.
        TypeError, ShapeError: an unsupported image.

    Example:
        >>> res = scale(np.zeros((40, 60, 3), np.uint8), (40, 30))
        >>> res.image.shape, res.mapper.map_boxes([[10, 10, 30, 20]]).tolist()
        ((40, 30, 3), [[5.0, 10.0, 15.0, 20.0]])
    """
    t0 = time.perf_counter()
    tensor, spec, (h, w), (h2, w2) = _prepare(image, size, ratio)
    out = _resize(tensor, (h2, w2))
    seconds = time.perf_counter() - t0
    mapper = AffineMap((h, w), (h2, w2), scale=(w2 / w, h2 / h))
    return BaselineResult(from_tensor(out, spec), out, mapper, (h2, w2), "scale", {"seconds": seconds})


def crop(
    image: Any, size: Sequence[int] | None = None, *, ratio: float | Sequence[float] | None = None
) -> BaselineResult:
    """Centre cropping (CR): cut the centred window of the target aspect ratio, then scale it.

    For a width reduction (``h' == h``, ``w' < w``) this is a pure crop of the ``w'`` central
    columns, no resampling. For an enlargement the rows are cropped to the target aspect ratio
    (``round(w * h' / w')`` central rows) and the window is scaled up to ``size``. In general the
    window keeps the full width or the full height, whichever the target aspect ratio allows.

    Convention:
        the window starts at ``((w - cw) // 2, (h - ch) // 2)``; the map is
        ``x' = (x - x0) * w' / cw``, ``y' = (y - y0) * h' / ch``; boxes are clipped to the output,
        so an object cut out has zero width (it vanished) and one cut in part keeps its visible part.

    Args:
        image: as :func:`scale`.
        size: ``(h', w')`` output size (or give ``ratio``).
        ratio: target width / source width, or ``(height_ratio, width_ratio)``.

    Returns:
        A :class:`BaselineResult` with an :class:`AffineMap`; ``info["window"]`` is the crop
        ``[x0, y0, x0 + cw, y0 + ch]`` in input pixels.

    Example:
        >>> res = crop(np.zeros((40, 60, 3), np.uint8), ratio=0.5)
        >>> res.info["window"], res.mapper.map_boxes([[0, 0, 10, 10], [20, 5, 40, 25]]).tolist()
        ([15, 0, 45, 40], [[0.0, 0.0, 0.0, 10.0], [5.0, 5.0, 25.0, 25.0]])
        >>> crop(np.zeros((40, 60, 3), np.uint8), ratio=1.5).info["window"]  # rows cropped, then scaled
        [0, 6, 60, 33]
    """
    t0 = time.perf_counter()
    tensor, spec, (h, w), (h2, w2) = _prepare(image, size, ratio)
    if w2 * h <= w * h2:  # target is narrower (or equal): keep the height, crop columns
        ch, cw = h, min(w, max(1, round(h * w2 / h2)))
    else:  # target is wider: keep the width, crop rows
        ch, cw = min(h, max(1, round(w * h2 / w2))), w
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    out = _resize(tensor[..., y0 : y0 + ch, x0 : x0 + cw], (h2, w2))
    seconds = time.perf_counter() - t0
    sx, sy = w2 / cw, h2 / ch
    mapper = AffineMap((h, w), (h2, w2), scale=(sx, sy), offset=(-x0 * sx, -y0 * sy))
    info = {"seconds": seconds, "window": [x0, y0, x0 + cw, y0 + ch]}
    return BaselineResult(from_tensor(out, spec), out, mapper, (h2, w2), "crop", info)


# ----------------------------------------------------------------------------- seam carving


def _seam_carving_module() -> Any:
    """The ``seam_carving.carve`` module with the functions :func:`seam_carve` builds on."""
    try:
        from seam_carving import carve as sc_carve
    except ImportError as err:
        raise ImportError(
            "seam_carve needs the optional package seam-carving (an evaluation baseline; seam carving "
            f"is patented in some countries): {_PEERS_HINT}"
        ) from err
    missing = [n for n in ("_get_seams", "_rgb2gray", "_insert_seams") if not hasattr(sc_carve, n)]
    if missing:
        raise ImportError(
            f"the installed seam-carving package lacks {', '.join(missing)}, which seam_carve needs to track "
            "the seams exactly; install a version objectir is tested with: pip install 'seam-carving>=1.1,<2'"
        )
    return sc_carve


def _carve_width(
    sc: Any, src: np.ndarray, width: int, energy: str, step_ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Carve ``src`` ``(H, W, C)`` to ``width`` columns exactly as ``seam_carving.resize`` does,
    also returning ``col[i, j]``: the output column of input pixel ``(i, j)``, or -1 if removed."""
    h, w, c = src.shape

    def gray_of(img: np.ndarray) -> np.ndarray:
        return img[..., 0] if c == 1 else sc._rgb2gray(img[..., :3])

    cols = np.broadcast_to(np.arange(w, dtype=np.int64), (h, w))
    if width <= w:
        if width == w:
            return src, cols.copy()
        keep = ~sc._get_seams(gray_of(src), w - width, energy, None)
        dst = src[keep].reshape(h, width, c)
        col = np.where(keep, np.cumsum(keep, axis=1) - 1, -1)
        return dst, col
    dst, col, delta = src, cols.copy(), width - w
    while delta > 0:
        step = min(max(1, round(step_ratio * dst.shape[1])), delta)
        seams = sc._get_seams(gray_of(dst), step, energy, None)
        dst = sc._insert_seams(dst, seams, step)
        # a seam at column c inserts one pixel just before c: c moves right by the seams at <= c
        moved = np.arange(seams.shape[1]) + np.cumsum(seams, axis=1)
        col = np.take_along_axis(moved, col, axis=1)
        delta -= step
    return dst, col


def seam_carve(
    image: Any,
    size: Sequence[int] | None = None,
    *,
    ratio: float | Sequence[float] | None = None,
    backend: str = "auto",
    energy: str = "backward",
    order: str = "width-first",
    step_ratio: float = 0.5,
) -> BaselineResult:
    """Seam carving (SC, Avidan and Shamir 2007) with an exact map of every pixel.

    Runs the PyPI package ``seam-carving`` (optional: ``pip install objectir[peers]``): its energy
    and minimum-seam functions pick the seams and its seam insertion enlarges, and this function
    keeps the book of which input pixel lands where, so the output equals
    ``seam_carving.resize(image, (w', h'), energy_mode=energy, order=order)`` and boxes map exactly
    (a box maps to the bounding box of its surviving pixels). Seam carving is patented in some
    countries: it is an evaluation baseline only, never a default of objectir.

    Convention:
        ``size = (h', w')`` or ``ratio``; the map is a :class:`PixelMap`. An enlargement inserts
        pixels (each the mean of its left and right neighbours); inserted pixels belong to no input
        pixel, and a box's mapped box spans the inserted pixels between its own.

    Args:
        image: as :func:`scale` (uint8 inputs are carved as uint8, as the package does; float
            inputs as float32 in [0, 1]; RGBA: seams are chosen on RGB, alpha is carried along).
        size: ``(h', w')`` output size (or give ``ratio``).
        ratio: target width / source width, or ``(height_ratio, width_ratio)``.
        backend: ``"auto"`` or ``"seam-carving"`` (the only backend so far).
        energy: ``"backward"`` (the gradient magnitude, the original paper) or ``"forward"``.
        order: ``"width-first"`` or ``"height-first"`` when both sides change.
        step_ratio: the largest enlargement per insertion pass, as the package's ``step_ratio``.

    Returns:
        A :class:`BaselineResult` with a :class:`PixelMap`.

    Raises:
        ImportError: ``seam-carving`` is not installed (``pip install objectir[peers]``).
        ValueError: a bad size, ratio, backend, energy, order or step ratio.

    Example:
        >>> img = (np.random.default_rng(0).random((20, 30, 3)) * 255).astype(np.uint8)
        >>> res = seam_carve(img, ratio=0.5)  # doctest: +SKIP
        >>> res.image.shape, res.mapper.map_boxes([[0, 0, 30, 20]]).tolist()  # doctest: +SKIP
        ((20, 15, 3), [[0.0, 0.0, 15.0, 20.0]])
    """
    if backend not in SEAM_BACKENDS:
        raise ValueError(f"backend must be one of {SEAM_BACKENDS}, got {backend!r}")
    if energy not in ("backward", "forward"):
        raise ValueError(f"energy must be 'backward' or 'forward', got {energy!r}")
    if order not in ("width-first", "height-first"):
        raise ValueError(f"order must be 'width-first' or 'height-first', got {order!r}")
    if not (isinstance(step_ratio, (int, float)) and 0 < step_ratio <= 1):
        raise ValueError(f"step_ratio must be a number in (0, 1], got {step_ratio!r}")
    t0 = time.perf_counter()
    tensor, spec, (h, w), (h2, w2) = _prepare(image, size, ratio)
    sc = _seam_carving_module()
    chw = tensor[0].detach().cpu()
    as_uint8 = (
        np.dtype(spec.dtype) == np.uint8
        if not isinstance(spec.dtype, torch.dtype)
        else spec.dtype == torch.uint8
    )
    if as_uint8:
        src = (chw * 255).round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0).numpy()
    else:
        src = chw.to(torch.float32).permute(1, 2, 0).numpy()
    src = np.ascontiguousarray(src)

    # where[i, j] = (x', y'), composed over the two passes; each pass works on columns
    rows = np.broadcast_to(np.arange(h, dtype=np.int64)[:, None], (h, w))
    cols = np.broadcast_to(np.arange(w, dtype=np.int64), (h, w))
    if order == "width-first":
        mid, col = _carve_width(sc, src, w2, energy, step_ratio)
        out_t, row_t = _carve_width(sc, np.ascontiguousarray(mid.transpose(1, 0, 2)), h2, energy, step_ratio)
        out = out_t.transpose(1, 0, 2)
        row_mid = row_t.T  # (h, w2): output row of intermediate pixel (i, j')
        ok = col >= 0
        y = np.full((h, w), -1, dtype=np.int64)
        y[ok] = row_mid[rows[ok], col[ok]]
        x = np.where(y >= 0, col, -1)
    else:
        mid_t, row_t = _carve_width(sc, np.ascontiguousarray(src.transpose(1, 0, 2)), h2, energy, step_ratio)
        row = row_t.T  # (h, w): intermediate (= output) row of input pixel
        mid = mid_t.transpose(1, 0, 2)  # (h2, w, c)
        out, col_mid = _carve_width(sc, np.ascontiguousarray(mid), w2, energy, step_ratio)
        ok = row >= 0
        x = np.full((h, w), -1, dtype=np.int64)
        x[ok] = col_mid[row[ok], cols[ok]]
        y = np.where(x >= 0, row, -1)
    where = np.stack([x, y], axis=-1).astype(np.int32)
    arr = np.ascontiguousarray(out)
    out_tensor = torch.from_numpy(arr).permute(2, 0, 1)[None]
    out_tensor = out_tensor.to(torch.float32) / 255 if as_uint8 else out_tensor.to(torch.float32).clamp(0, 1)
    seconds = time.perf_counter() - t0
    if tensor.dtype == torch.float64:
        out_tensor = out_tensor.double()
    info = {"seconds": seconds, "backend": "seam-carving", "energy": energy, "order": order}
    mapper = PixelMap(where, (h2, w2))
    return BaselineResult(from_tensor(out_tensor, spec), out_tensor, mapper, (h2, w2), "seam_carve", info)
