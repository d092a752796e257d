"""Comparison methods for evaluation: scaling (SCL), centre cropping (CR), seam carving (SC, LQR).

Every method returns a :class:`BaselineResult`: the output image and a coordinate map from the
input to the output (:class:`AffineMap` or :class:`PixelMap`), so object boxes can be mapped and
scored exactly, as objectir's own meshes are (Object-IR, Sec. 3.3 and 4.3).

Seam carving (Avidan and Shamir, 2007) runs through the established ``seam-carving`` package
(PyPI, MIT licence), an optional dependency: ``pip install objectir[peers]``. The algorithm is
patented in some countries; objectir never depends on it by default, ships no implementation of it,
and uses it only as an evaluation baseline (see ``docs/evaluation.md``). :func:`liquid_rescale` runs
seam carving as users meet it, through liblqr, the C library behind ImageMagick's
``-liquid-rescale`` and GIMP's Liquid Rescale (LGPL-3.0, loaded with ``ctypes`` when installed:
``apt-get install liblqr-1-0`` or ``brew install liblqr``; nothing of it ships with objectir).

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

import ctypes
import ctypes.util
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ._checks import ShapeError, check_choice
from ._convert import from_tensor, to_tensor
from .methods import Method, register_baseline
from .retarget import target_size

__all__ = [
    "SEAM_BACKENDS",
    "AffineMap",
    "BaselineResult",
    "PixelMap",
    "crop",
    "liquid_rescale",
    "lqr_available",
    "scale",
    "seam_carve",
]

#: Seam-carving backends :func:`seam_carve` accepts: ``"seam-carving"`` (the PyPI package) and
#: ``"lqr"`` (liblqr, as :func:`liquid_rescale`). ``"auto"`` means ``"seam-carving"``: the two
#: implementations give different outputs, so one never silently stands in for the other.
SEAM_BACKENDS = ("auto", "seam-carving", "lqr")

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
        method: ``"scale"``, ``"crop"``, ``"seam_carve"`` or ``"lqr"``.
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
    (a box maps to the bounding box of its surviving pixels). ``backend="lqr"`` runs
    :func:`liquid_rescale` instead (liblqr, with ``order`` as its resize order). Seam carving is
    patented in some countries: it is an evaluation baseline only, never a default of objectir.

    Convention:
        ``size = (h', w')`` or ``ratio``; the map is a :class:`PixelMap`. An enlargement inserts
        pixels (each the mean of its left and right neighbours); inserted pixels belong to no input
        pixel, and a box's mapped box spans the inserted pixels between its own.

    Args:
        image: as :func:`scale` (uint8 inputs are carved as uint8, as the package does; float
            inputs as float32 in [0, 1]; RGBA: seams are chosen on RGB, alpha is carried along).
        size: ``(h', w')`` output size (or give ``ratio``).
        ratio: target width / source width, or ``(height_ratio, width_ratio)``.
        backend: ``"seam-carving"`` (the PyPI package; ``"auto"`` means it) or ``"lqr"`` (liblqr
            with ImageMagick's defaults, as :func:`liquid_rescale`; backward energy only, and it
            enlarges in steps of at most 2x, so ``step_ratio`` must stay at its default).
        energy: ``"backward"`` (the gradient magnitude, the original paper) or ``"forward"``.
        order: ``"width-first"`` or ``"height-first"`` when both sides change.
        step_ratio: the largest enlargement per insertion pass, as the package's ``step_ratio``.

    Returns:
        A :class:`BaselineResult` with a :class:`PixelMap`.

    Raises:
        ImportError: ``seam-carving`` is not installed (``pip install objectir[peers]``), or liblqr
            for ``backend="lqr"`` (``apt-get install liblqr-1-0``).
        ValueError: a bad size, ratio, backend, energy, order or step ratio.

    Example:
        >>> img = (np.random.default_rng(0).random((20, 30, 3)) * 255).astype(np.uint8)
        >>> res = seam_carve(img, ratio=0.5)  # doctest: +SKIP
        >>> res.image.shape, res.mapper.map_boxes([[0, 0, 30, 20]]).tolist()  # doctest: +SKIP
        ((20, 15, 3), [[0.0, 0.0, 15.0, 20.0]])
    """
    check_choice(backend, SEAM_BACKENDS, "backend")
    check_choice(energy, ("backward", "forward"), "energy")
    check_choice(order, ("width-first", "height-first"), "order")
    if not (isinstance(step_ratio, (int, float)) and 0 < step_ratio <= 1):
        raise ValueError(f"step_ratio must be a number in (0, 1], got {step_ratio!r}")
    if backend == "lqr":
        if energy != "backward":
            raise ValueError(f"backend 'lqr' has backward energy only, got energy={energy!r}")
        if step_ratio != 0.5:
            raise ValueError(
                f"backend 'lqr' enlarges in liblqr's own steps (at most 2x), got step_ratio={step_ratio!r}; "
                "leave step_ratio at its default"
            )
        return _liquid_rescale(image, size, ratio, 1, 0.0, order, "seam_carve")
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


# ----------------------------------------------------------------------------- liblqr (liquid rescale)

_LQR_INSTALL = "apt-get install liblqr-1-0 on Debian/Ubuntu, brew install liblqr on macOS"
#: Library files tried, in order, after ``ctypes.util.find_library("lqr-1")``.
_LQR_FILES = (
    "liblqr-1.so.0",
    "liblqr-1.0.dylib",
    "liblqr-1.dylib",
    "/opt/homebrew/lib/liblqr-1.0.dylib",
    "/usr/local/lib/liblqr-1.0.dylib",
    "liblqr-1-0.dll",
)
_lqr_lib: Any = None  # the bound library, once loaded

# liblqr 0.4 enums (lqr_base.h): LqrRetVal, LqrColDepth, LqrImageType, LqrResizeOrder
_LQR_OK = 1
_LQR_COLDEPTH = {np.dtype(np.uint8): 0, np.dtype(np.float32): 2, np.dtype(np.float64): 3}
_LQR_CUSTOM_IMAGE = 7
_LQR_ORDER = {"width-first": 0, "height-first": 1}

_c_void_p, _c_int = ctypes.c_void_p, ctypes.c_int
_LQR_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "lqr_carver_new_ext": (_c_void_p, [_c_void_p, _c_int, _c_int, _c_int, _c_int]),
    "lqr_carver_destroy": (None, [_c_void_p]),
    "lqr_carver_init": (_c_int, [_c_void_p, _c_int, ctypes.c_float]),
    "lqr_carver_set_preserve_input_image": (None, [_c_void_p]),
    "lqr_carver_set_image_type": (_c_int, [_c_void_p, _c_int]),
    "lqr_carver_set_resize_order": (None, [_c_void_p, _c_int]),
    "lqr_carver_attach": (_c_int, [_c_void_p, _c_void_p]),
    "lqr_carver_resize": (_c_int, [_c_void_p, _c_int, _c_int]),
    "lqr_carver_scan_reset": (None, [_c_void_p]),
    "lqr_carver_scan_by_row": (_c_int, [_c_void_p]),
    "lqr_carver_scan_line_ext": (_c_int, [_c_void_p, ctypes.POINTER(_c_int), ctypes.POINTER(_c_void_p)]),
    "lqr_carver_get_width": (_c_int, [_c_void_p]),
    "lqr_carver_get_height": (_c_int, [_c_void_p]),
}


def _open_lqr() -> ctypes.CDLL:
    """Open liblqr: the system's ``lqr-1``, then the usual file names; ImportError when absent."""
    found = ctypes.util.find_library("lqr-1")
    for name in ([found] if found else []) + list(_LQR_FILES):
        try:
            return ctypes.CDLL(name)
        except OSError:
            continue
    raise ImportError(
        "liquid_rescale needs the C library liblqr (the engine of ImageMagick's -liquid-rescale), "
        f"which was not found: {_LQR_INSTALL}"
    )


def _lqr_library() -> Any:
    """liblqr with the signatures :func:`liquid_rescale` calls, loaded once."""
    global _lqr_lib
    if _lqr_lib is None:
        lib = _open_lqr()
        missing = [n for n in _LQR_SIGNATURES if not hasattr(lib, n)]
        if missing:
            raise ImportError(
                f"the liblqr found ({lib._name}) lacks {', '.join(missing)}; install liblqr 0.4 or newer: "
                f"{_LQR_INSTALL}"
            )
        for name, (restype, argtypes) in _LQR_SIGNATURES.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = restype, argtypes
        _lqr_lib = lib
    return _lqr_lib


def lqr_available() -> str | None:
    """``None`` when :func:`liquid_rescale` can run here, otherwise the one-line reason and the fix.

    Example:
        >>> reason = lqr_available()
        >>> reason is None or "apt-get install liblqr-1-0" in reason
        True
    """
    try:
        _lqr_library()
    except ImportError as err:
        return str(err)
    return None


def _lqr_call(ret: int, what: str) -> None:
    if ret != _LQR_OK:
        reason = "out of memory" if ret == 2 else "an error"
        raise RuntimeError(f"liblqr's {what} failed ({reason}, LqrRetVal {ret})")


def _lqr_read(lib: Any, carver: int, size: tuple[int, int], channels: int, dtype: Any) -> np.ndarray:
    """The carver's current image as an ``(h', w', channels)`` array, read a line at a time."""
    by_row = bool(lib.lqr_carver_scan_by_row(carver))  # False: the carver is transposed, lines are columns
    lines, length = size if by_row else size[::-1]
    out = np.empty((lines, length, channels), dtype)
    n, ptr = ctypes.c_int(), ctypes.c_void_p(0)
    lib.lqr_carver_scan_reset(carver)
    for _ in range(lines):
        if not lib.lqr_carver_scan_line_ext(carver, ctypes.byref(n), ctypes.byref(ptr)) or not (
            0 <= n.value < lines
        ):
            raise RuntimeError(f"liblqr's scan ended early or out of range (line {n.value} of {lines})")
        ctypes.memmove(out[n.value].ctypes.data, ptr, out[n.value].nbytes)
    return out if by_row else out.transpose(1, 0, 2)


def _lqr_carve(
    src: np.ndarray, size: tuple[int, int], delta_x: int, rigidity: float, order: str
) -> tuple[np.ndarray, np.ndarray]:
    """Liquid-rescale ``src`` ``(H, W, C)`` (uint8, float32 or float64) to ``size`` as ImageMagick
    does (``lqr_carver_new_ext``, ``lqr_carver_init(delta_x, rigidity)``, ``lqr_carver_resize``),
    carrying an attached float64 ``(x, y)`` index image through the same seams; returns the output
    ``(h', w', C)`` in ``src``'s dtype and, per output pixel, the ``(x, y)`` it came from (not whole
    numbers for pixels that seams inserted)."""
    lib = _lqr_library()
    h, w, c = src.shape
    img = np.ascontiguousarray(src)
    ys, xs = np.mgrid[0:h, 0:w]
    index = np.ascontiguousarray(np.stack([xs, ys], axis=-1), dtype=np.float64)
    carver = lib.lqr_carver_new_ext(img.ctypes.data, w, h, c, _LQR_COLDEPTH[img.dtype])
    aux = lib.lqr_carver_new_ext(index.ctypes.data, w, h, 2, _LQR_COLDEPTH[index.dtype])
    attached = False
    try:
        if not carver or not aux:
            raise MemoryError(f"liblqr could not allocate carvers for a {h} x {w} image")
        # the buffers stay numpy's: liblqr must not free them (it frees the copies it makes)
        lib.lqr_carver_set_preserve_input_image(carver)
        lib.lqr_carver_set_preserve_input_image(aux)
        _lqr_call(lib.lqr_carver_set_image_type(aux, _LQR_CUSTOM_IMAGE), "lqr_carver_set_image_type")
        _lqr_call(lib.lqr_carver_init(carver, delta_x, rigidity), "lqr_carver_init")
        _lqr_call(lib.lqr_carver_attach(carver, aux), "lqr_carver_attach")
        attached = True
        lib.lqr_carver_set_resize_order(carver, _LQR_ORDER[order])
        _lqr_call(lib.lqr_carver_resize(carver, size[1], size[0]), "lqr_carver_resize")
        got = (lib.lqr_carver_get_height(carver), lib.lqr_carver_get_width(carver))
        if got != tuple(size):
            raise RuntimeError(f"liblqr resized to {got} instead of {tuple(size)}")
        out = _lqr_read(lib, carver, size, c, img.dtype)
        came_from = _lqr_read(lib, aux, size, 2, np.float64)
    finally:
        if carver:
            lib.lqr_carver_destroy(carver)  # destroys the attached carver too
        if aux and not attached:
            lib.lqr_carver_destroy(aux)
    return out, came_from


def _lqr_where(came_from: np.ndarray, in_size: tuple[int, int]) -> np.ndarray:
    """``where[i, j]``: the output pixel of input pixel ``(i, j)`` from the carried index image.

    A seam removes pixels and inserts new ones: each inserted pixel is the mean of two neighbours
    in the carving direction, so its carried ``(x, y)`` is not a whole number (a seam at the image's
    first column or row duplicates its pixel exactly, to its left or above it). The original copy
    of a pixel is the one carrying its whole-number ``(x, y)`` that lies furthest right, then lowest.
    """
    h, w = in_size
    sx, sy = came_from[..., 0], came_from[..., 1]
    orig = (sx == np.floor(sx)) & (sy == np.floor(sy))
    oy, ox = np.nonzero(orig)
    ix, iy = sx[orig].astype(np.int64), sy[orig].astype(np.int64)
    flat = iy * w + ix
    by_position = np.lexsort((oy, ox))[::-1]  # rightmost column first, then lowest row
    _, first = np.unique(flat[by_position], return_index=True)
    pick = by_position[first]
    where = np.full((h, w, 2), -1, dtype=np.int32)
    where[iy[pick], ix[pick]] = np.stack([ox[pick], oy[pick]], axis=1)
    return where


def _liquid_rescale(
    image: Any, size: Any, ratio: Any, delta_x: Any, rigidity: Any, order: str, method: str
) -> BaselineResult:
    if isinstance(delta_x, bool) or not isinstance(delta_x, (int, np.integer)) or delta_x < 0:
        raise ValueError(
            f"delta_x must be a whole number >= 0 (the largest sideways step of a seam), got {delta_x!r}"
        )
    if (
        isinstance(rigidity, bool)
        or not isinstance(rigidity, (int, float, np.integer, np.floating))
        or not 0 <= rigidity < math.inf
    ):
        raise ValueError(f"rigidity must be a finite number >= 0, got {rigidity!r}")
    t0 = time.perf_counter()
    tensor, spec, (h, w), (h2, w2) = _prepare(image, size, ratio)
    if min(h2, w2) < 2:  # (the image itself is at least 2 x 2, to_tensor checks)
        raise ValueError(
            f"liquid_rescale needs an output of at least 2 pixels on each side, got {(h2, w2)}: liblqr "
            "crashes on one-pixel lines; use scale for such sizes"
        )
    _lqr_library()  # a missing library fails here, before any work
    chw = tensor[0].detach().cpu()
    as_uint8 = (
        np.dtype(spec.dtype) == np.uint8
        if not isinstance(spec.dtype, torch.dtype)
        else spec.dtype == torch.uint8
    )
    if as_uint8:  # 8-bit carving, as ImageMagick 6 (Debian's and Ubuntu's convert) and GIMP do
        src = (chw * 255).round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0).numpy()
    else:  # 32-bit float carving, as ImageMagick 7 does
        src = chw.to(torch.float32).permute(1, 2, 0).numpy()
    out, came_from = _lqr_carve(np.ascontiguousarray(src), (h2, w2), int(delta_x), float(rigidity), order)
    out_tensor = torch.from_numpy(out).permute(2, 0, 1)[None]
    out_tensor = out_tensor.to(torch.float32) / 255 if as_uint8 else out_tensor.clamp(0, 1)
    if tensor.dtype == torch.float64:
        out_tensor = out_tensor.double()
    where = _lqr_where(came_from, (h, w))
    seconds = time.perf_counter() - t0
    info = {"seconds": seconds, "backend": "lqr", "order": order, "delta_x": int(delta_x)}
    info["rigidity"] = float(rigidity)
    mapper = PixelMap(where, (h2, w2))
    return BaselineResult(from_tensor(out_tensor, spec), out_tensor, mapper, (h2, w2), method, info)


def liquid_rescale(
    image: Any,
    ratio: float | Sequence[float] | None = None,
    *,
    size: Sequence[int] | None = None,
    delta_x: int = 1,
    rigidity: float = 0.0,
) -> BaselineResult:
    """Seam carving as users run it: liblqr, ImageMagick's ``-liquid-rescale``, with an exact map.

    Calls liblqr (the C library behind ImageMagick's ``-liquid-rescale`` and GIMP's Liquid
    Rescale) through ``ctypes`` the way ImageMagick does: liblqr's default gradient energy,
    ``lqr_carver_init(delta_x, rigidity)`` with ImageMagick's defaults, width then height,
    enlargement by seam insertion in steps of at most 2x. For a uint8 image,
    ``liquid_rescale(img, 0.5)`` equals ``convert in.png -liquid-rescale 50%x100% out.png``
    pixel for pixel (ImageMagick 6, which carves 8-bit pixels; tested). An index image is attached
    to the carver, so every pixel is followed through the same seams exactly.

    Convention:
        ``ratio`` (target width / source width, or ``(height_ratio, width_ratio)``) or
        ``size = (h', w')``; the map is a :class:`PixelMap`. A reduction removes pixels (``-1``).
        An enlargement inserts, before each seam pixel, the mean of it and its left (upper)
        neighbour, and copies the pixel itself after it; each input pixel maps to that original
        copy. So an inserted pixel lies between the two pixels it was made from, and a box's
        mapped box spans exactly the pixels inserted between its own (all input pixels are kept).

    Args:
        image: as :func:`scale` (uint8 inputs are carved as 8-bit pixels, as ImageMagick 6 and
            GIMP do; float inputs as float32 in [0, 1], as ImageMagick 7 does; RGBA: liblqr weighs
            the energy by alpha and carries alpha along).
        ratio: target width / source width, or ``(height_ratio, width_ratio)``.
        size: ``(h', w')`` output size (or give ``ratio``).
        delta_x: the largest sideways step of a seam between rows (liblqr's ``delta_x``;
            ImageMagick's default 1; 0 gives straight seams).
        rigidity: the penalty on slanted seams (liblqr's ``rigidity``; ImageMagick's default 0).

    Returns:
        A :class:`BaselineResult` with a :class:`PixelMap`, ``method="lqr"``.

    Raises:
        ImportError: liblqr is not installed (``apt-get install liblqr-1-0``, ``brew install liblqr``);
            :func:`lqr_available` says so without raising.
        ValueError: neither or both of ``ratio`` and ``size``, a bad size, ratio, ``delta_x`` or
            ``rigidity``; an output with a side under 2 pixels (liblqr crashes on those;
            ImageMagick itself switches to plain resizing for outputs of 2 pixels or fewer).
        TypeError, ShapeError: an unsupported image.

    Example:
        >>> img = (np.random.default_rng(0).random((20, 30, 3)) * 255).astype(np.uint8)
        >>> res = liquid_rescale(img, 0.5)  # doctest: +SKIP
        >>> res.image.shape, res.mapper.map_boxes([[0, 0, 30, 20]]).tolist()  # doctest: +SKIP
        ((20, 15, 3), [[0.0, 0.0, 15.0, 20.0]])
    """
    return _liquid_rescale(image, size, ratio, delta_x, rigidity, "width-first", "lqr")


# ----------------------------------------------------------------------------- registration
def _seam_carving_available() -> str | None:
    try:
        _seam_carving_module()
    except ImportError as err:
        return str(err)
    return None


register_baseline(Method("scale", "SCL (scaling)", "plain scaling", run=scale, uses_boxes=False))
register_baseline(Method("crop", "CR (centre crop)", "centre crop, then scaling", run=crop, uses_boxes=False))
register_baseline(
    Method(
        "sc",
        "SC (seam carving, seam-carving package)",
        "seam carving (the seam-carving package)",
        run=seam_carve,
        uses_boxes=False,
        available=_seam_carving_available,
    )
)
register_baseline(
    Method(
        "lqr",
        "SC (seam carving, liblqr as in ImageMagick/GIMP)",
        "seam carving by liblqr",
        run=liquid_rescale,
        uses_boxes=False,
        available=lqr_available,
    )
)
