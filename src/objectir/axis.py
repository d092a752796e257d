"""Axis-aligned retargeting: per-column (and per-row) scales that keep the other axis intact.

A width change moves only the vertical grid lines of the mesh: every row keeps its height, every
horizontal line stays straight, and each column of the input gets its own horizontal scale. A
column's scale is chosen by a small quadratic programme (Panozzo et al., "Robust image retargeting
via axis-aligned deformation", 2012, in one dimension): columns that hold objects, faces or
strong image structure resist change, plain columns give way, and neighbouring columns change
smoothly. A bounded crop of unimportant margins is one more operator (as in Rubinstein et al.'s
multi-operator retargeting, 2009): it is taken when cutting a margin costs less than squeezing
what lies between. A height change is the same on rows; a two-axis change solves both.

The result is a pair of :class:`~objectir.mesh.Mesh` (the source mesh on the kept window of the
input, the target mesh on the output rectangle), warped quad by quad as every objectir method.

Convention:
    Sizes are ``(h, w)``; boxes ``[x1, y1, x2, y2]`` pixels; images ``(1, C, H, W)`` float in
    [0, 1]. For one axis, ``scales[j]`` is output length / input length of input cell ``j``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .mesh import Mesh

__all__ = [
    "AxisConfig",
    "area_prefilter",
    "axis_importance",
    "axis_resample",
    "axis_scales",
    "solve_axis_mesh",
]


@dataclass(frozen=True)
class AxisConfig:
    """Options of the axis-aligned solver.

    Attributes:
        cells: input cells along each changed axis (columns for a width change).
        lines: cells across the kept axis (only drawn: they stay rigid).
        box_weight: resistance of a cell fully covered by an object box (per box; boxes add up).
        face_weight: resistance of a cell covered by a face box (label ``"face"``).
        structure: weight of the image structure (edge energy) of a cell.
        floor: resistance every cell has (so plain regions change smoothly, not to nothing).
        smooth: weight of the difference of neighbouring cells' scales.
        min_scale: smallest scale of a cell when reducing (0.05: at most 20x squeezed).
        max_scale: largest scale of a cell when enlarging.
        crop: largest fraction of the axis that may be cropped (both ends together) when
            reducing; 0 disables the crop operator.
        crop_cost: cost of cropping a cell, relative to squeezing it to nothing (1): 2 crops only
            margins much plainer than what lies between.
        saliency: weight of the saliency map (:func:`objectir.detect.saliency_map`) of a cell.
        contrast: exponent on the resistances (relative to the largest) before the floor is
            added: above 1, plain cells give way before anything else does, as seams do.
    """

    cells: int = 64
    lines: int = 8
    box_weight: float = 4.0
    face_weight: float = 12.0
    structure: float = 2.0
    floor: float = 0.01
    smooth: float = 2.0
    min_scale: float = 0.05
    max_scale: float = 2.5
    crop: float = 0.15
    crop_cost: float = 2.0
    saliency: float = 5.0
    contrast: float = 4.0


def _energy(image: Tensor) -> Tensor:
    """``(H, W)`` edge energy in [0, 1]: Sobel gradient magnitude of the luminance, normalised."""
    img = image[0].to(torch.float32)
    gray = (
        img.mean(0, keepdim=True)[None]
        if img.shape[0] != 3
        else (0.299 * img[0] + 0.587 * img[1] + 0.114 * img[2])[None, None]
    )
    kx = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]], dtype=gray.dtype) / 8
    k = torch.stack([kx, kx.T])[:, None]
    g = F.conv2d(F.pad(gray, (1, 1, 1, 1), mode="replicate"), k)
    mag = g.square().sum(1).sqrt()[0]
    top = torch.quantile(mag.flatten()[:: max(1, mag.numel() // 20000)], 0.98).clamp(min=1e-6)
    return (mag / top).clamp(max=1.0)


def axis_importance(
    image: Tensor,
    boxes: Tensor,
    axis: int,
    cfg: AxisConfig,
    *,
    labels: list[str] | None = None,
    importance: Tensor | None = None,
    saliency: Tensor | None = None,
) -> np.ndarray:
    """Resistance to change of each input cell along ``axis`` (1: columns, 0: rows).

    A cell's resistance is ``floor + structure * e + box_weight * sum(box coverage)`` with
    ``e`` the mean of the strongest quarter of the edge energy across the cell (a column that
    holds a thin structure anywhere is as important as the structure), box coverage the
    fraction of the cell's extent inside each box's extent along the axis (a box protects the
    whole cell whatever its height), faces weighted ``face_weight`` instead. An importance map
    in [0, 1] adds ``box_weight`` times its strongest quarter.

    Args:
        image: ``(1, C, H, W)`` image.
        boxes: ``(N, 4)`` boxes in its pixels.
        axis: 1 for columns (a width change), 0 for rows.
        cfg: weights.
        labels: one label per box (``"face"`` gets ``face_weight``).
        importance: optional ``(1, 1, H, W)`` map in [0, 1] (weighted ``box_weight``).
        saliency: optional ``(1, 1, h, w)`` saliency map in [0, 1] of any size (weighted
            ``cfg.saliency``).

    Returns:
        ``(cfg.cells,)`` float64 resistances.
    """
    h, w = image.shape[-2:]
    n = cfg.cells
    along = w if axis == 1 else h
    edges = np.linspace(0.0, float(along), n + 1)
    energy = _energy(image)
    maps = [(cfg.structure, energy)]
    for weight, extra in ((cfg.box_weight, importance), (cfg.saliency, saliency)):
        if extra is not None and weight > 0:
            if tuple(extra.shape[-2:]) != (h, w):
                extra = F.interpolate(extra.to(torch.float32), (h, w), mode="bilinear", align_corners=False)
            maps.append((weight, extra[0, 0].to(torch.float32)))
    res = np.zeros(n, dtype=np.float64)
    lo = np.minimum(np.floor(edges[:-1]).astype(np.int64), along - 1)
    hi = np.maximum(lo + 1, np.ceil(edges[1:]).astype(np.int64))
    span = int((hi - lo).max())
    # the pixel columns (rows) of each cell, the last one repeated to a common length
    idx = torch.as_tensor(np.minimum(lo[:, None] + np.arange(span)[None], hi[:, None] - 1))
    for weight, m in maps:
        prof = m if axis == 1 else m.T  # (across, along)
        band = prof[:, idx].amax(-1)  # (across, cells): the strongest pixel across each cell
        k = max(1, band.shape[0] // 4)
        top = band.topk(k, dim=0).values.mean(0)
        res += weight * top.to(torch.float64).numpy()
    bx = boxes.detach().to(torch.float64).cpu().numpy().reshape(-1, 4)
    for i, box in enumerate(bx):
        lo, hi = (box[0], box[2]) if axis == 1 else (box[1], box[3])
        cover = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0, None) / np.diff(edges)
        face = labels is not None and i < len(labels) and labels[i] == "face"
        res += (cfg.face_weight if face else cfg.box_weight) * cover
    if cfg.contrast != 1.0 and res.max() > 0:  # sharpen: plain cells give way first
        top = res.max()
        res = top * (res / top) ** cfg.contrast
    return cfg.floor + res


def _qp(m: np.ndarray, total: float, lo: float, hi: float, smooth: float) -> tuple[np.ndarray, float]:
    """``min sum m (c - 1)^2 + smooth sum (c[j+1] - c[j])^2`` s.t. ``sum c = total``, ``lo <= c <= hi``.

    An active-set method on the KKT system (the problem is tiny and strictly convex).
    """
    n = m.shape[0]
    total = float(min(max(total, lo * n), hi * n))
    q = np.diag(2.0 * m)
    if n > 1 and smooth > 0:
        d = np.diff(np.eye(n), axis=0)
        q = q + 2.0 * smooth * d.T @ d
    g = -2.0 * m  # linear term of (c - 1)^2
    fixed = np.zeros(n, dtype=bool)
    val = np.zeros(n)
    c = np.full(n, total / n)
    for _ in range(4 * n):
        free = ~fixed
        nf = int(free.sum())
        if nf == 0:
            break
        kkt = np.zeros((nf + 1, nf + 1))
        kkt[:nf, :nf] = q[np.ix_(free, free)]
        kkt[:nf, nf] = 1.0
        kkt[nf, :nf] = 1.0
        rhs = np.concatenate([-g[free] - q[np.ix_(free, fixed)] @ val[fixed], [total - val[fixed].sum()]])
        sol = np.linalg.solve(kkt, rhs)
        c = val.copy()
        c[free] = sol[:nf]
        lam = sol[nf]
        low, high = free & (c < lo - 1e-12), free & (c > hi + 1e-12)
        if low.any() or high.any():  # fix every violated bound at once
            fixed |= low | high
            val[low], val[high] = lo, hi
            continue
        # release the bounds whose multipliers have the wrong sign
        grad = q @ c + g
        mult = grad + lam  # >= 0 at a lower bound, <= 0 at an upper bound when optimal
        bad = fixed & (((val == lo) & (mult < -1e-9)) | ((val == hi) & (mult > 1e-9)))
        if not bad.any():
            break
        fixed &= ~bad
    c = np.clip(c, lo, hi)
    energy = float(np.sum(m * (c - 1) ** 2) + smooth * np.sum(np.diff(c) ** 2))
    return c, energy


def axis_scales(
    resistance: np.ndarray, ratio: float, cfg: AxisConfig
) -> tuple[np.ndarray, tuple[int, int], float]:
    """Scales of each cell for a change of ``ratio`` along the axis, and the cells cropped.

    Reduction (``ratio < 1``) keeps scales in ``[min_scale, 1]`` and may crop up to ``cfg.crop``
    of the cells from the two ends (greedily, one cell at a time, while the total energy drops:
    a cropped cell costs ``crop_cost * resistance``); enlargement keeps scales in
    ``[1, max_scale]``.

    Args:
        resistance: ``(N,)`` per-cell resistance (:func:`axis_importance`).
        ratio: output length / input length.
        cfg: options.

    Returns:
        ``(scales, (cropped_start, cropped_end), energy)``: ``scales`` has one entry per kept
        cell (``N - cropped_start - cropped_end``), in units where the input cell is 1 and
        the kept cells sum to ``ratio * N``.

    Example:
        >>> s, crop, _ = axis_scales(np.array([1.0, 1.0, 10.0, 10.0]), 0.75, AxisConfig(crop=0.0, smooth=0.0))
        >>> np.round(s, 3).tolist(), crop
        ([0.545, 0.545, 0.955, 0.955], (0, 0))
    """
    n = resistance.shape[0]
    total = ratio * n
    if ratio >= 1:
        c, e = _qp(resistance, total, 1.0, max(cfg.max_scale, ratio), cfg.smooth)
        return c, (0, 0), e
    lo = min(cfg.min_scale, ratio)

    def solve(a: int, b: int) -> tuple[np.ndarray, float]:
        keep = resistance[a : n - b]
        c, e = _qp(keep, total, lo, 1.0, cfg.smooth)
        cut = float(resistance[:a].sum() + resistance[n - b :].sum()) * cfg.crop_cost
        return c, e + cut

    a = b = 0
    best_c, best_e = solve(0, 0)
    max_cut = math.floor(cfg.crop * n + 1e-9)
    while a + b < max_cut and (n - a - b - 1) >= total:
        options = [(a + 1, b), (a, b + 1)]
        trials = [(solve(*o), o) for o in options]
        (c, e), o = min(trials, key=lambda t: t[0][1])
        if e >= best_e - 1e-12:
            break
        best_c, best_e, (a, b) = c, e, o
    return best_c, (a, b), best_e


def _lines(start: float, end: float, scales: np.ndarray, out_len: float, cells: int) -> tuple[Tensor, Tensor]:
    """Vertex coordinates of the input cells on ``[start, end]`` and of their output cells.

    When a crop left fewer than ``cells`` cells, the widest output cells are split in two (the
    map is linear across a cell, so it is unchanged): every mesh of a batch keeps ``cells``.
    """
    n = scales.shape[0]
    src = np.linspace(start, end, n + 1)
    dst = np.concatenate([[0.0], np.cumsum(np.asarray(scales, dtype=np.float64))])
    dst = dst * (out_len / dst[-1])
    while src.shape[0] < cells + 1:
        j = int(np.argmax(np.diff(dst)))
        src = np.insert(src, j + 1, 0.5 * (src[j] + src[j + 1]))
        dst = np.insert(dst, j + 1, 0.5 * (dst[j] + dst[j + 1]))
    dst[0], dst[-1] = 0.0, float(out_len)
    return torch.as_tensor(src), torch.as_tensor(dst)


def solve_axis_mesh(
    image: Tensor,
    boxes: Tensor,
    out_size: tuple[int, int],
    cfg: AxisConfig | None = None,
    *,
    labels: list[str] | None = None,
    importance: Tensor | None = None,
    saliency: Tensor | None = None,
) -> tuple[Mesh, Mesh, dict[str, object]]:
    """Source and target meshes of an axis-aligned retargeting of one image.

    Args:
        image: ``(1, C, h, w)`` image (any resolution; the meshes live on it and on ``out_size``).
        boxes: ``(N, 4)`` object boxes in its pixels.
        out_size: ``(h', w')``.
        cfg: options.
        labels: one label per box (``"face"`` boxes are protected more).
        importance: optional ``(1, 1, h, w)`` map in [0, 1].
        saliency: optional ``(1, 1, h_s, w_s)`` saliency map in [0, 1] (any size).

    Returns:
        ``(source, target, info)``: batch-1 meshes with ``cfg.cells`` cells along each changed
        axis and ``cfg.lines`` across a kept one; the source mesh covers the kept window of the
        input (the whole input unless margins were cropped). ``info`` holds ``crop``
        (``(left, right, top, bottom)`` input pixels cut) and ``scales`` per axis.

    Example:
        >>> img = torch.rand(1, 3, 32, 48)
        >>> src, tgt, info = solve_axis_mesh(img, torch.tensor([[8.0, 8.0, 24.0, 24.0]]), (32, 24))
        >>> tgt.size, bool(tgt.folded().any()), torch.allclose(src.vertices[..., 1], tgt.vertices[..., 1])
        ((32, 24), False, True)
    """
    cfg = cfg or AxisConfig()
    h, w = image.shape[-2:]
    h2, w2 = out_size
    info: dict[str, object] = {}
    crop = [0.0, 0.0, 0.0, 0.0]
    axes = {}
    for axis, (n_in, n_out) in ((1, (w, w2)), (0, (h, h2))):
        if n_in == n_out:
            axes[axis] = (torch.linspace(0, n_in, cfg.lines + 1, dtype=torch.float64),) * 2
            continue
        res = axis_importance(
            image, boxes, axis, cfg, labels=labels, importance=importance, saliency=saliency
        )
        scales, (ca, cb), _ = axis_scales(res, n_out / n_in, cfg)
        cell = n_in / cfg.cells
        start, end = ca * cell, n_in - cb * cell
        # the kept cells were solved in units of an input cell; rescale to the kept window
        axes[axis] = _lines(start, end, scales, n_out, cfg.cells)
        crop[2 * (1 - axis)], crop[2 * (1 - axis) + 1] = start, n_in - end
        info[f"scales_{'x' if axis == 1 else 'y'}"] = scales.tolist()
    (sx, dx), (sy, dy) = axes[1], axes[0]
    src = torch.stack(torch.meshgrid(sx, sy, indexing="xy"), -1)[None]
    dst = torch.stack(torch.meshgrid(dx, dy, indexing="xy"), -1)[None]
    dt = image.dtype if image.dtype in (torch.float32, torch.float64) else torch.float32
    info["crop"] = crop
    return Mesh(src.to(dt), (h, w)), Mesh(dst.to(dt), (h2, w2)), info


def _box_average(image: Tensor, knots_src: Tensor, knots_dst: Tensor, dim: int) -> Tensor:
    """Average each pixel over its footprint ``1 / scale`` along ``dim`` (-1: x, -2: y)."""
    from .warp import _axis_map

    n = image.shape[dim]
    edges = torch.arange(n + 1, device=image.device, dtype=torch.float64)[None]
    out_edges = _axis_map(knots_src.to(torch.float64), knots_dst.to(torch.float64), edges)
    foot = (1.0 / out_edges.diff(dim=1).clamp(min=1e-6)).clamp(min=1.0)  # input pixels per output pixel
    if bool((foot <= 1.0 + 1e-9).all()):
        return image
    centre = edges[:, :-1] + 0.5
    lo = (centre - foot / 2).clamp(0, n)
    hi = (centre + foot / 2).clamp(0, n)
    x = image if dim == -1 else image.transpose(-1, -2)  # the filtered axis last: (B, C, rows, n)
    avg = _read_cumsum(x, lo, hi)
    return avg if dim == -1 else avg.transpose(-1, -2)


def area_prefilter(image: Tensor, source: Mesh, target: Mesh) -> Tensor:
    """Prefilter ``image`` for an axis-aligned warp: each column (row) is averaged over its own
    footprint, the number of input pixels that land in one output pixel there.

    A global prefilter uses one scale for the whole image; an axis-aligned warp squeezes some
    columns 20 times and others not at all, so strongly squeezed columns would alias into streaks.
    Box (area) averaging with a per-column width, computed from a cumulative sum (constant cost per
    pixel whatever the width); columns that are not reduced are left unchanged.

    Args:
        image: ``(B, C, H, W)`` input.
        source: axis-aligned mesh on the input (batch 1 or ``B``).
        target: axis-aligned mesh on the output.

    Returns:
        The prefiltered ``(B, C, H, W)`` image.

    Example:
        >>> img = torch.zeros(1, 1, 1, 8); img[..., ::2] = 1.0
        >>> src, tgt = Mesh.rigid(1, 8, grid=(1, 2)), Mesh.rigid(1, 4, grid=(1, 2))
        >>> area_prefilter(img, src, tgt).flatten().tolist()[1:-1]
        [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    """
    b = image.shape[0]
    sv = source.vertices.expand(b, -1, -1, -1) if source.batch_size == 1 else source.vertices
    tv = target.vertices.expand(b, -1, -1, -1) if target.batch_size == 1 else target.vertices
    out = _box_average(image, sv[:, 0, :, 0], tv[:, 0, :, 0], -1)
    return _box_average(out, sv[:, :, 0, 1], tv[:, :, 0, 1], -2)


def _read_cumsum(x: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Mean of ``x`` (``(B, C, rows, n)``, piecewise constant along the last axis) over each
    interval ``[lo, hi]`` (``(B, m)`` input pixels, ``hi > lo``): ``(B, C, rows, m)``."""
    b, _, rows, n = x.shape
    m = lo.shape[1]
    csum = F.pad(x.cumsum(-1), (1, 0))  # (B, C, rows, n + 1), piecewise linear between knots
    gx = torch.cat([lo, hi], 1).to(x.dtype) * (2.0 / n) - 1.0
    gy = torch.linspace(-1.0, 1.0, rows, device=x.device, dtype=x.dtype) if rows > 1 else x.new_zeros(1)
    grid = torch.stack([gx[:, None, :].expand(b, rows, 2 * m), gy[None, :, None].expand(b, rows, 2 * m)], -1)
    at = F.grid_sample(csum, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return (at[..., m:] - at[..., :m]) / (hi - lo).to(x.dtype)[:, None, None, :]


def axis_resample(image: Tensor, source: Mesh, target: Mesh) -> Tensor:
    """The warp between axis-aligned meshes with area filtering, one axis at a time.

    Each output pixel is the mean of the input over its footprint along each axis (the input
    interval its pixel maps from, at least one pixel wide): box filtering where the warp reduces
    (a column squeezed 20 times averages 20 input columns instead of aliasing), linear
    interpolation where it enlarges. The geometry is that of the per-quad homographies of
    :class:`~objectir.warp.Warper` (for axis-aligned quads they are axis scalings); only the
    filtering differs. Differentiable in the image and in the vertices.

    Args:
        image: ``(B, C, H, W)`` input.
        source: axis-aligned mesh on the input (batch 1 or ``B``).
        target: axis-aligned mesh on the output, of the same grid.

    Returns:
        ``(B, C, h', w')``.

    Example:
        >>> img = torch.zeros(1, 1, 2, 8); img[..., ::2] = 1.0
        >>> out = axis_resample(img, Mesh.rigid(2, 8, grid=(1, 2)), Mesh.rigid(2, 4, grid=(1, 2)))
        >>> out.shape, out.flatten().tolist()[:4]
        (torch.Size([1, 1, 2, 4]), [0.5, 0.5, 0.5, 0.5])
    """
    from .warp import _axis_map

    b = image.shape[0]
    sv = source.vertices.expand(b, -1, -1, -1) if source.batch_size == 1 else source.vertices
    tv = target.vertices.expand(b, -1, -1, -1) if target.batch_size == 1 else target.vertices
    out = image
    h2, w2 = target.size
    for dim, ks, kd, n_out in (
        (-1, sv[:, 0, :, 0], tv[:, 0, :, 0], w2),
        (-2, sv[:, :, 0, 1], tv[:, :, 0, 1], h2),
    ):
        n_in = out.shape[dim]
        if n_in == n_out and torch.equal(ks, kd):
            continue
        ks, kd = ks.to(out.dtype), kd.to(out.dtype)
        edges = torch.arange(n_out + 1, device=out.device, dtype=out.dtype)[None]
        e = _axis_map(kd, ks, edges)  # (B, n_out + 1): input position of each output pixel edge
        centre = 0.5 * (e[:, 1:] + e[:, :-1])
        foot = (e[:, 1:] - e[:, :-1]).clamp(min=1.0)
        lo = (centre - foot / 2).clamp(0, n_in)
        hi = torch.maximum((centre + foot / 2).clamp(0, n_in), lo + 1e-6)
        x = out if dim == -1 else out.transpose(-1, -2)
        res = _read_cumsum(x, lo, hi)
        out = res if dim == -1 else res.transpose(-1, -2)
    return out.contiguous()
