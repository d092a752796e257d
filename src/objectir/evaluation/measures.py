"""Per-output measures: the paper's distortion error, retention, and what people see."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from ..metrics import _vanished, distortion_error, scale_retention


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


# ----------------------------------------------------------------------------- what people see

#: The perceptual measures :func:`perceptual_measures` returns (per output; averaged per method).
PERCEPTUAL_FIELDS = ("stretch", "stretch_max", "bending", "lost_content", "object_scale")

PointMap = Callable[[np.ndarray], np.ndarray]


def mesh_point_map(source: Any, target: Any) -> PointMap:
    """The forward map of a mesh warp: ``(N, 2)`` input points to output points (NaN: outside).

    Example:
        >>> from objectir import Mesh
        >>> f = mesh_point_map(Mesh.rigid(10, 20, grid=(2, 2)), Mesh.rigid(10, 10, grid=(2, 2)))
        >>> f(np.array([[4.0, 3.0], [30.0, 3.0]])).tolist()
        [[2.0, 3.0], [nan, nan]]
    """
    from ..warp import map_points

    src, tgt = source.to(torch.float64)[0], target.to(torch.float64)[0]

    def fn(points: np.ndarray) -> np.ndarray:
        pts = torch.as_tensor(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        out, valid = map_points(pts, src, tgt, return_valid=True)
        arr: np.ndarray = out.detach().cpu().numpy().reshape(-1, 2).copy()
        arr[~valid.cpu().numpy().reshape(-1)] = np.nan
        return arr

    return fn


def point_map_of(output: Any) -> PointMap | None:
    """The forward point map of a :class:`~objectir.evaluation.MethodOutput` (``None``: unknown).

    objectir's outputs map through their meshes, baselines through their exact coordinate maps.
    """
    extra = getattr(output, "extra", {}) or {}
    if "source_mesh" in extra and "target_mesh" in extra:
        return mesh_point_map(extra["source_mesh"], extra["target_mesh"])
    mapper = extra.get("mapper")
    if mapper is not None:
        return lambda p: np.asarray(mapper.map_points(np.asarray(p, dtype=np.float64)), dtype=np.float64)
    return None


def _cross_axis(pair: tuple[float, float]) -> int:
    """0 (x) or 1 (y): the axis that changes less than the other (height, for a width change)."""
    rh, rw = pair
    return 1 if abs(math.log(rw)) >= abs(math.log(rh)) else 0


def _lattice(in_size: tuple[int, int], n: tuple[int, int]) -> np.ndarray:
    """``(ny + 1, nx + 1, 2)`` points spanning the pixel centres of an ``in_size`` image."""
    h, w = in_size
    ny, nx = n
    xs = 0.5 + np.arange(nx + 1) * (w - 1) / nx
    ys = 0.5 + np.arange(ny + 1) * (h - 1) / ny
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], -1)


def cross_axis_stretch(
    fmap: PointMap, in_size: tuple[int, int], pair: tuple[float, float], cells: int = 48
) -> tuple[float, float]:
    """Stretch along the axis that should keep its scale: ``(mean, worst)`` of ``|log(s / r)|``.

    For a width change the local vertical scale ``s = h_out / h_in`` of every cell of a
    ``cells x cells`` lattice on the input is compared with the height ratio ``r`` (1: rows
    keep their height); for a height change the horizontal scale with the width ratio; for a
    two-axis change, the axis whose ratio is closer to 1, relative to plain scaling. The mean is
    weighted by each cell's area in the output; cells with a lost corner are left out. Plain
    scaling, cropping and seam carving score 0.

    Returns:
        ``(mean, worst)``, NaN when no cell survives.

    Example:
        >>> squash = lambda p: p * np.array([0.5, 2.0])  # half the width, twice the height
        >>> [round(v, 4) for v in cross_axis_stretch(squash, (40, 60), (1.0, 0.5))]
        [0.6931, 0.6931]
    """
    p = _lattice(in_size, (cells, cells))
    q = fmap(p.reshape(-1, 2)).reshape(p.shape)
    axis = _cross_axis(pair)
    r = pair[0] if axis == 1 else pair[1]
    if axis == 1:  # vertical edges of each cell: rows i -> i + 1 at columns j and j + 1
        d_in = p[1:, :, 1] - p[:-1, :, 1]
        d_out = q[1:, :, 1] - q[:-1, :, 1]
        s = 0.5 * (d_out[:, :-1] + d_out[:, 1:]) / d_in[:, :-1]
    else:
        d_in = p[:, 1:, 0] - p[:, :-1, 0]
        d_out = q[:, 1:, 0] - q[:, :-1, 0]
        s = 0.5 * (d_out[:-1] + d_out[1:]) / d_in[:-1]
    a, b, c, d = q[:-1, :-1], q[:-1, 1:], q[1:, 1:], q[1:, :-1]  # the output quad of each cell
    area = 0.5 * np.abs(
        (a[..., 0] * b[..., 1] - b[..., 0] * a[..., 1])
        + (b[..., 0] * c[..., 1] - c[..., 0] * b[..., 1])
        + (c[..., 0] * d[..., 1] - d[..., 0] * c[..., 1])
        + (d[..., 0] * a[..., 1] - a[..., 0] * d[..., 1])
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.abs(np.log(np.maximum(s, 1e-6) / r))
    good = np.isfinite(err) & np.isfinite(area) & (area > 0)
    if not good.any():
        return math.nan, math.nan
    return float(np.average(err[good], weights=area[good])), float(err[good].max())


def line_bending(
    fmap: PointMap, in_size: tuple[int, int], pair: tuple[float, float], lines: int = 16, samples: int = 128
) -> float:
    """Mean deviation from straight, in output pixels, of input grid lines mapped to the output.

    Horizontal lines for a width change, vertical lines for a height change, both for a
    two-axis change: each mapped line is fitted by a straight line (least squares) and the
    mean absolute residual is averaged over lines. Lost points are left out.

    Example:
        >>> round(line_bending(lambda p: p * 0.5, (40, 60), (1.0, 0.5)), 9)
        0.0
    """
    h, w = in_size
    rh, rw = pair
    devs = []
    for axis in (0, 1):  # 0: horizontal lines (bent in y), 1: vertical lines (bent in x)
        if (axis == 0 and rw == 1.0) or (axis == 1 and rh == 1.0):
            continue
        n_across, n_along = (h, w) if axis == 0 else (w, h)
        across = (np.arange(lines) + 0.5) * n_across / lines
        along = 0.5 + np.arange(samples) * (n_along - 1) / (samples - 1)
        fixed = np.repeat(across, samples)
        moving = np.tile(along, lines)
        pts = np.stack([moving, fixed] if axis == 0 else [fixed, moving], 1)
        mapped = fmap(pts).reshape(lines, samples, 2)  # every line mapped in one call
        for q in mapped:
            q = q[np.isfinite(q).all(1)]
            if q.shape[0] < 3:
                continue
            t, y = (q[:, 0], q[:, 1]) if axis == 0 else (q[:, 1], q[:, 0])
            coef = np.polyfit(t, y, 1)
            devs.append(float(np.abs(y - np.polyval(coef, t)).mean()))
    return float(np.mean(devs)) if devs else 0.0


def lost_content(
    fmap: PointMap, in_size: tuple[int, int], out_size: tuple[int, int], samples: int = 128
) -> float:
    """Fraction of the input's area that no output pixel comes from (crops and seams remove some).

    Measured on a ``samples x samples`` lattice of input points: a point is lost when it maps
    nowhere (NaN) or outside the output rectangle.

    Example:
        >>> crop = lambda p: np.where(p[:, :1] < 30, p, np.nan)  # the right half is cut off
        >>> round(lost_content(crop, (40, 60), (40, 30)), 2)
        0.5
    """
    p = _lattice(in_size, (samples - 1, samples - 1)).reshape(-1, 2)
    q = fmap(p)
    h2, w2 = out_size
    tol = 1e-6 * max(h2, w2)
    with np.errstate(invalid="ignore"):
        inside = (
            np.isfinite(q).all(1)
            & (q[:, 0] >= -tol)
            & (q[:, 0] <= w2 + tol)
            & (q[:, 1] >= -tol)
            & (q[:, 1] <= h2 + tol)
        )
    return float(1.0 - inside.mean())


def object_scale(boxes_in: np.ndarray, boxes_out: np.ndarray) -> list[float]:
    """Linear scale ``sqrt(area_out / area_in)`` of each object (0 for a vanished one).

    Example:
        >>> object_scale(np.array([[0.0, 0.0, 10.0, 10.0]]), np.array([[0.0, 0.0, 5.0, 10.0]]))
        [0.7071067811865476]
    """
    bi = np.asarray(boxes_in, dtype=np.float64).reshape(-1, 4)
    bo = np.asarray(boxes_out, dtype=np.float64).reshape(-1, 4)
    a_in = (bi[:, 2] - bi[:, 0]) * (bi[:, 3] - bi[:, 1])
    with np.errstate(invalid="ignore"):
        a_out = np.clip(bo[:, 2] - bo[:, 0], 0, None) * np.clip(bo[:, 3] - bo[:, 1], 0, None)
        s = np.sqrt(np.where(np.isfinite(a_out), a_out, 0.0) / a_in)
    return [float(v) for v in s]


def perceptual_measures(
    fmap: PointMap | None,
    in_size: tuple[int, int],
    out_size: tuple[int, int],
    pair: tuple[float, float],
    boxes_in: np.ndarray | None = None,
    boxes_out: np.ndarray | None = None,
) -> dict[str, Any]:
    """Every measure of :data:`PERCEPTUAL_FIELDS` for one output (NaN where ``fmap`` is unknown).

    ``object_scale`` is the per-object list (from the mapped boxes, which published results
    also have); the others are numbers.
    """
    res: dict[str, Any] = {k: math.nan for k in PERCEPTUAL_FIELDS}
    if boxes_in is not None and boxes_out is not None and np.asarray(boxes_in).size:
        res["object_scale"] = object_scale(boxes_in, boxes_out)
    else:
        res["object_scale"] = []
    if fmap is None:
        return res
    res["stretch"], res["stretch_max"] = cross_axis_stretch(fmap, in_size, pair)
    res["bending"] = line_bending(fmap, in_size, pair)
    res["lost_content"] = lost_content(fmap, in_size, out_size)
    return res
