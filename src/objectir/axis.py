"""Axis-aligned retargeting: per-column (and per-row) scales that keep the other axis intact.

A width change moves only the vertical grid lines of the mesh: every row keeps its height, every
horizontal line stays straight, and each column of the input gets its own horizontal scale. A
column's scale is chosen by a small quadratic programme (Panozzo et al., "Robust image retargeting
via axis-aligned deformation", 2012, in one dimension): columns that hold objects, faces or
strong image structure resist change, plain columns give way, and neighbouring columns change
smoothly. A bounded crop of unimportant margins is one more operator (as in Rubinstein et al.'s
multi-operator retargeting, 2009): it is taken when cutting a margin costs less than squeezing
what lies between. A height change is the same on rows. A two-axis change is plain scaling by the
factor both axes share and the same on the other axis for the rest (:func:`shared_scale`).

The result is a pair of :class:`~objectir.mesh.Mesh` (the source mesh on the kept window of the
input, the target mesh on the output rectangle), warped quad by quad as every objectir method.

Convention:
    Sizes are ``(h, w)``; boxes ``[x1, y1, x2, y2]`` pixels; images ``(1, C, H, W)`` float in
    [0, 1]. For one axis, ``scales[j]`` is output length / input length of input cell ``j``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .mesh import Mesh

__all__ = [
    "BANDED",
    "AxisConfig",
    "area_prefilter",
    "axis_importance",
    "axis_resample",
    "axis_scales",
    "banded_resample",
    "banded_scales",
    "shared_scale",
    "solve_axis_mesh",
    "straight_lines",
]


@dataclass(frozen=True)
class AxisConfig:
    """Options of the axis-aligned solver.

    The defaults are the rated default method. The options ``bands`` (with ``smooth_floor``,
    ``shear``, ``shear_weight``), ``texture``, ``per_term``, ``rank``, ``straight`` (with
    ``straight_length``), ``crop_edge``, ``face_margin`` (with ``face_margin_weight``),
    ``stretch_bound_by_resistance``, ``crop_contrast``, ``face_crop`` and ``zoom`` (with
    ``zoom_cost``) are variants that were rated blind against the default and not adopted
    (``docs/benchmarks.md``); they stay, off, so that every study in ``benchmarks/results`` can be
    remade (``objectir study make --axis``).

    Attributes:
        cells: input cells along each changed axis (columns for a width change).
        lines: cells across the kept axis (only drawn: they stay rigid).
        box_weight: resistance of a cell fully covered by an object box (per box; boxes add up).
        face_weight: resistance of a cell covered by a face box (label ``"face"``).
        structure: weight of the image structure (edge energy) of a cell.
        floor: resistance every cell has (so plain regions change smoothly, not to nothing).
        smooth: weight of the difference of neighbouring cells' scales.
        min_scale: smallest scale of a cell when reducing (0.3: at most about 3x squeezed; a
            column squeezed much more shows as a smeared vertical streak, so what does not fit
            is cropped or spread over more columns instead).
        max_scale: largest scale of a cell when enlarging (4: plain columns take up to 4 times
            their width so that subjects keep theirs; with 2.5, the default before 2026-12-15,
            subjects widened more, and blind raters preferred 4 in 0.60 of their judgements).
        crop: largest fraction of the axis that may be cropped (both ends together) when
            reducing; 0 disables the crop operator (0.2 since 2026-12-15, 0.35 before:
            ``docs/benchmarks.md``).
        crop_cost: cost of cropping a cell, relative to squeezing it to nothing (1, the
            default: a margin is cut when that costs less than squeezing what lies between;
            2 crops only margins much plainer).
        saliency: weight of the saliency map (:func:`objectir.detect.saliency_map`) of a cell.
        contrast: exponent on the resistances (relative to the largest) before the floor is
            added: above 1, plain cells give way before anything else does, as seams do.
        bands: above 1, a one-axis change gives each of ``bands`` strips across the axis its
            own cell scales (:func:`banded_scales`): a plain stretch of sky above an object can
            give way where the object cannot. 0 or 1: whole columns (rows).
        texture: resample stretched cells seam-like (:func:`banded_resample`), with or without
            ``bands`` (one-axis changes).
        per_term: apply ``contrast`` to each map's statistic (in [0, 1]) before weighting it,
            instead of to the sum relative to its maximum: textured cells keep their weight
            whatever the saliency elsewhere.
        rank: above 0, replace the map-based resistance of each cell by its rank among the
            photo's cells (0 for the plainest, 1 for the busiest) to this power, times the sum
            of the map weights; boxes and faces are added afterwards. Adapts to the photo's
            contrast as seam carving's choice of the lowest-energy seams does.
        smooth_floor: with ``bands``, the smoothness weight of a knot is
            ``smooth * (smooth_floor + (1 - smooth_floor) * r)``, ``r`` the larger resistance
            beside it over the largest: a change of scale in plain sky is not seen.
        shear: weight of the offset of a knot between the two lines of a strip (``bands``).
        shear_weight: extra shear weight per unit of the strip's resistance beside the knot.
        crop_edge: above 0, a crop that cuts through something costs ``crop_edge`` times the
            smaller resistance of the two cells beside the cut (an object or structure on both
            sides), and the crop search follows its path to the end, keeping the best cut: the
            crop stops before a subject at the margin or takes it whole.
        straight: above 0, long straight slanted lines of the image (a cable, a roof's edge, a
            clock's hand; :func:`straight_lines`) stay straight: the neighbouring cells a line
            crosses get an extra smoothness weight of ``straight`` times the largest
            resistance per unit of the line's extent along the axis (over the axis length), so
            they take nearly one scale. Horizontal and vertical lines stay straight anyway.
        straight_length: the shortest line ``straight`` keeps, as a fraction of the image's
            shorter side.
        face_margin: a face protects this fraction of its width (height, for a height change)
            more on each side along the axis: the ears and hair beside a face box, which would
            otherwise take the stretch or squeeze the face is spared.
        face_margin_weight: the resistance of that margin: ``None`` gives it the face's own
            (``face_weight``: the face box is widened), a number a band of that weight beside
            the face, which keeps ``face_weight`` (``box_weight``, 4: the ears resist like an
            object, and the face stays the most protected).
        enlarge_face_margin: when enlarging (and ``face_margin`` is 0), a band of this fraction
            of a face's width on each side of it resists like an object box (``box_weight``):
            the ears, hair and shoulders beside a protected face are not stretched to
            ``max_scale``, and the face stays the most protected. 0 turns it off (1 since
            2026-12-15, 0.3 before: ``docs/benchmarks.md``).
        stretch_bound_by_resistance: when enlarging, each cell's bound falls from ``max_scale``
            (a plain cell) to the ratio itself (the busiest), by its resistance before
            ``contrast``: textured cells (sand, foliage, a trunk) are not smeared to the bound.
        crop_contrast: the exponent of the resistances in the cost of a cropped cell (``None``:
            ``contrast``, as for squeezing); 1 charges a crop by the resistance before
            sharpening, so a margin with some structure (a sign, a hand) costs more to cut.
        face_crop: above ``crop``, the crop bound of an image with a face box (a face the output
            cannot hold gets room from cropping its surroundings instead of being squeezed).
        zoom: above 1, when one axis is enlarged the whole image may also be scaled up by up to
            this factor (both axes alike) and the other axis cropped back to its size (rows cut
            at the top and bottom for a wider output): the enlarged axis then needs less
            stretch. The zoom and the window are chosen by energy: the stretch energy of the
            enlarged axis at the smaller ratio plus ``zoom_cost`` times the resistance of the
            cut cells; a face is never cut. 1 turns it off.
        zoom_cost: the cost of a cut cell of the kept axis (relative to its resistance) in the
            choice of the zoom.
        top_fraction: a cell's statistic of each map is the mean of its strongest rows (columns
            for a height change), this fraction of them: small, a small object (a kite, a
            person far away) counts as much as one that fills the column.
        shared_scale: a two-axis change is plain scaling by the factor both axes share, and
            the axis method only for the rest: when both axes shrink (grow), the whole image is
            scaled by the larger (smaller) ratio and only the other axis is retargeted, by the
            ratio of the two (``(0.75, 0.5)``: scaled to 0.75, then the width retargeted by
            2/3). ``False``: each axis is retargeted by its own ratio (the default until
            2026-12-15; it squeezed and cropped rows where plain scaling would do).

    :data:`BANDED` is the banded variant that was rated blind (``docs/benchmarks.md``).
    """

    cells: int = 64
    lines: int = 8
    box_weight: float = 4.0
    face_weight: float = 12.0
    structure: float = 2.0
    floor: float = 0.01
    smooth: float = 2.0
    min_scale: float = 0.3
    max_scale: float = 4.0
    crop: float = 0.2
    crop_cost: float = 1.0
    saliency: float = 5.0
    contrast: float = 4.0
    bands: int = 0
    texture: bool = False
    per_term: bool = False
    rank: float = 0.0
    smooth_floor: float = 0.02
    shear: float = 0.1
    shear_weight: float = 1.0
    top_fraction: float = 0.08
    straight: float = 0.0
    straight_length: float = 0.2
    crop_edge: float = 0.0
    face_margin: float = 0.0
    face_margin_weight: float | None = None
    enlarge_face_margin: float = 1.0
    stretch_bound_by_resistance: bool = False
    crop_contrast: float | None = None
    face_crop: float = 0.0
    zoom: float = 1.0
    zoom_cost: float = 1.0
    shared_scale: bool = True

    def __post_init__(self) -> None:
        # name -> (test of a number, what it must be, whether None means "as the default")
        checks: dict[str, tuple[Callable[[float], bool], str, bool]] = {
            "zoom": (lambda x: x >= 1, "a scale >= 1 (1: off)", False),
            "zoom_cost": (lambda x: x >= 0, "a weight >= 0", False),
            "face_crop": (lambda x: 0 <= x < 1, "a fraction in [0, 1) of the axis (0: as crop)", False),
            "enlarge_face_margin": (lambda x: x >= 0, "a fraction >= 0 of a face's width (0: off)", False),
            "crop_contrast": (lambda x: x > 0, "an exponent > 0 or None (contrast's)", True),
            "face_margin_weight": (lambda x: x >= 0, "a weight >= 0 or None (the face's)", True),
            "face_margin": (lambda x: x >= 0, "a fraction >= 0 of a face's width (0: off)", False),
            "crop_edge": (lambda x: x >= 0, "a weight >= 0 (0: off)", False),
            "straight": (lambda x: x >= 0, "a weight >= 0 (0: off)", False),
            "straight_length": (lambda x: x > 0, "> 0 (a fraction of the shorter side)", False),
            "top_fraction": (lambda x: 0 < x <= 1, "a fraction in (0, 1] of a cell's rows (columns)", False),
        }
        for name, (ok, what, none_ok) in checks.items():
            value = getattr(self, name)
            if value is None and none_ok:
                continue
            if not (isinstance(value, (int, float)) and ok(value)):
                raise ValueError(f"{name} must be {what}, got {value!r}")


BANDED = AxisConfig(
    max_scale=2.5,
    enlarge_face_margin=0.0,
    bands=8,
    per_term=True,
    contrast=1.0,
    rank=3.0,
    min_scale=0.05,
    crop=0.15,
    crop_cost=2.0,
    top_fraction=0.25,
)
"""The banded axis method (per-strip column scales, rank importance) as rated in the studies of
``docs/benchmarks.md``: ``Retargeter(axis=BANDED)``, with the squeeze, crop and statistic of the
earlier defaults it was rated with. Not the default: it did not beat the default on
held-out photos."""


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
    bands: int = 0,
) -> np.ndarray:
    """Resistance to change of each input cell along ``axis`` (1: columns, 0: rows).

    A cell's resistance is ``floor + structure * e + box_weight * sum(box coverage)`` with
    ``e`` the mean of the strongest ``cfg.top_fraction`` of the rows (columns) of the edge
    energy across the cell (a column that holds a thin structure anywhere is as important as
    the structure), box coverage the
    fraction of the cell's extent inside each box's extent along the axis (a box protects the
    whole cell whatever its height), faces weighted ``face_weight`` instead. An importance map
    in [0, 1] adds ``box_weight`` times the same statistic of it, the saliency map ``saliency``
    times its own.

    Args:
        image: ``(1, C, H, W)`` image.
        boxes: ``(N, 4)`` boxes in its pixels.
        axis: 1 for columns (a width change), 0 for rows.
        cfg: weights.
        labels: one label per box (``"face"`` gets ``face_weight``).
        importance: optional ``(1, 1, H, W)`` map in [0, 1] (weighted ``box_weight``).
        saliency: optional ``(1, 1, h, w)`` saliency map in [0, 1] of any size (weighted
            ``cfg.saliency``).
        bands: above 1, the resistance of each cell within each of ``bands`` equal strips
            across the axis (horizontal strips for columns): the strongest rows are taken
            within the strip, and a box counts by the fraction of the strip it covers.

    Returns:
        ``(cfg.cells,)`` float64 resistances, or ``(bands, cfg.cells)`` with ``bands > 1``
        (sharpened with one common maximum).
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
    nb = max(1, bands)
    across = h if axis == 1 else w
    strips = np.linspace(0.0, float(across), nb + 1)
    rows = np.round(strips).astype(np.int64)
    res = np.zeros((nb, n), dtype=np.float64)
    lo = np.minimum(np.floor(edges[:-1]).astype(np.int64), along - 1)
    hi = np.maximum(lo + 1, np.ceil(edges[1:]).astype(np.int64))
    span = int((hi - lo).max())
    # the pixel columns (rows) of each cell, the last one repeated to a common length
    idx = torch.as_tensor(np.minimum(lo[:, None] + np.arange(span)[None], hi[:, None] - 1))
    for weight, m in maps:
        prof = m if axis == 1 else m.T  # (across, along)
        band = prof[:, idx].amax(-1)  # (across, cells): the strongest pixel across each cell
        for s in range(nb):
            part = band[rows[s] : max(rows[s + 1], rows[s] + 1)]
            k = max(1, int(part.shape[0] * cfg.top_fraction))
            top = part.topk(k, dim=0).values.mean(0).to(torch.float64).numpy()
            res[s] += weight * (top**cfg.contrast if cfg.per_term else top)
    if cfg.rank > 0 and res.size > 1 and float(res.max() - res.min()) > 1e-9:
        # adapt to the photo: a cell's resistance from its rank among the photo's cells (the
        # plainest 0, the busiest the sum of the map weights; equal cells share the lowest rank)
        total = sum(wt for wt, _ in maps)
        below = np.searchsorted(np.sort(res.reshape(-1)), res, "left")
        res = total * (below / (res.size - 1)) ** cfg.rank
    bx = boxes.detach().to(torch.float64).cpu().numpy().reshape(-1, 4)
    width = np.diff(edges)

    def overlap(lo: float, hi: float) -> np.ndarray:  # of each cell with [lo, hi] along the axis
        return np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0, None)

    for i, box in enumerate(bx):
        lo, hi = (box[0], box[2]) if axis == 1 else (box[1], box[3])
        across_cover = None  # the fraction of each strip the box covers (bands only)
        if nb > 1:
            a, b = (box[1], box[3]) if axis == 1 else (box[0], box[2])
            across_cover = (
                np.clip(np.minimum(strips[1:], b) - np.maximum(strips[:-1], a), 0, None) / np.diff(strips)
            )[:, None]
        face = labels is not None and i < len(labels) and labels[i] == "face"
        if face and cfg.face_margin > 0:  # the whole head: ears and hair beside the face
            grow = cfg.face_margin * (hi - lo)
            wide = max(0.0, lo - grow), min(float(along), hi + grow)
            if cfg.face_margin_weight is None:
                lo, hi = wide
            else:  # a band of its own weight beside the face, which keeps its own
                band = (overlap(*wide) - overlap(lo, hi)) / width
                res += cfg.face_margin_weight * (band if across_cover is None else band[None] * across_cover)
        cover = overlap(lo, hi) / width
        if across_cover is not None:
            cover = cover[None] * across_cover
        res += (cfg.face_weight if face else cfg.box_weight) * cover
    if cfg.contrast != 1.0 and res.max() > 0 and not cfg.per_term:  # sharpen: plain cells give way first
        top = res.max()
        res = top * (res / top) ** cfg.contrast
    res = cfg.floor + res
    return res if bands > 1 else res[0]


def _block_solve(q: np.ndarray, free: np.ndarray, groups: int, rhs: np.ndarray) -> np.ndarray:
    """``q[free][:, free]^{-1} rhs`` for ``q`` block tridiagonal in ``groups`` equal groups.

    Block LU (the Thomas algorithm on blocks): ``groups`` solves of one group's size instead of
    one of the whole size. ``rhs`` is ``(free.sum(), k)``.
    """
    n = q.shape[0] // groups
    idx = [np.flatnonzero(free[g * n : (g + 1) * n]) + g * n for g in range(groups)]
    cut = np.cumsum([0] + [len(ix) for ix in idx])
    ys = [rhs[cut[g] : cut[g + 1]].copy() for g in range(groups)]
    cs: list[np.ndarray] = []
    es: list[np.ndarray] = []
    for g in range(groups):
        c = q[np.ix_(idx[g], idx[g])]
        if g > 0 and len(idx[g - 1]) and len(idx[g]):
            e = es[g - 1]  # (prev, this) coupling
            ce = np.linalg.solve(cs[g - 1], np.hstack([e, ys[g - 1]]))
            c = c - e.T @ ce[:, : e.shape[1]]
            ys[g] = ys[g] - e.T @ ce[:, e.shape[1] :]
        cs.append(c)
        es.append(q[np.ix_(idx[g], idx[g + 1])] if g + 1 < groups else np.zeros((len(idx[g]), 0)))
    xs: list[np.ndarray] = [np.zeros((0, rhs.shape[1]))] * groups
    for g in range(groups - 1, -1, -1):
        if not len(idx[g]):
            continue
        y = ys[g] if g + 1 == groups or not len(idx[g + 1]) else ys[g] - es[g] @ xs[g + 1]
        xs[g] = np.linalg.solve(cs[g], y)
    return np.concatenate(xs, 0)


def _bound_loop(
    n: int,
    lo: float,
    hi: float | np.ndarray,
    solve: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    gradient: Callable[[np.ndarray, np.ndarray], np.ndarray],
    start: np.ndarray | None = None,
) -> np.ndarray:
    """The active-set iteration shared by :func:`_active_set` and :func:`_tridiagonal_active_set`.

    ``solve(fixed, val)`` gives the equality-constrained optimum with the ``fixed`` variables at
    ``val`` and its multipliers; ``gradient(c, lam)`` the Lagrangian's gradient. Every violated
    bound is fixed at once, then the bounds whose multipliers have the wrong sign are released,
    until neither happens. ``start``: a nearby solution whose bounds are tried first.
    """
    fixed = np.zeros(n, dtype=bool)
    val = np.zeros(n)
    lo_a, hi_a = np.broadcast_to(lo, (n,)), np.broadcast_to(hi, (n,))  # a number or one per variable
    if start is not None and start.shape == (n,):
        at_lo, at_hi = start <= lo_a + 1e-12, start >= hi_a - 1e-12
        if not (at_lo | at_hi).all():
            fixed = at_lo | at_hi
            val[at_lo], val[at_hi] = lo_a[at_lo], hi_a[at_hi]
    c = np.zeros(n)
    for _ in range(4 * n):
        if fixed.all():
            break
        c, lam = solve(fixed, val)
        low, high = ~fixed & (c < lo_a - 1e-12), ~fixed & (c > hi_a + 1e-12)
        if low.any() or high.any():  # fix every violated bound at once
            fixed |= low | high
            val[low], val[high] = lo_a[low], hi_a[high]
            continue
        mult = gradient(c, lam)  # >= 0 at a lower bound, <= 0 at an upper bound when optimal
        bad = fixed & (((val == lo_a) & (mult < -1e-9)) | ((val == hi_a) & (mult > 1e-9)))
        if not bad.any():
            break
        fixed &= ~bad
    return np.clip(c, lo, hi)


def _active_set(q: np.ndarray, g: np.ndarray, groups: int, b: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``min 1/2 c'qc + g'c`` s.t. each of ``groups`` consecutive equal groups of ``c`` sums to
    its ``b``, ``lo <= c <= hi``; ``q`` symmetric positive definite, block tridiagonal in the groups.

    An active-set method (:func:`_bound_loop`; the problems are small and strictly convex). Each
    step eliminates the sums through their Schur complement.
    """
    n = q.shape[0]
    size = n // groups
    member = np.repeat(np.arange(groups), size)

    def solve(fixed: np.ndarray, val: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        free = ~fixed
        gf = member[free]
        live = np.bincount(gf, minlength=groups) > 0  # a group with every member fixed
        ones = (gf[:, None] == np.flatnonzero(live)[None]).astype(np.float64)  # (nf, live)
        r = -(g + q @ np.where(fixed, val, 0.0))[free]  # a product, not a copy of q's fixed columns
        rest = (b - np.bincount(member[fixed], weights=val[fixed], minlength=groups))[live]
        yz = _block_solve(q, free, groups, np.hstack([r[:, None], ones]))
        y, z = yz[:, 0], yz[:, 1:]
        lam_live = np.linalg.solve(ones.T @ z, ones.T @ y - rest)
        c = val.copy()
        c[free] = y - z @ lam_live
        lam = np.zeros(groups)
        lam[live] = lam_live
        return c, lam

    return _bound_loop(n, lo, hi, solve, lambda c, lam: q @ c + g + lam[member])


def _tridiagonal_active_set(
    diag: np.ndarray,
    off: np.ndarray,
    g: np.ndarray,
    total: float,
    lo: float,
    hi: float | np.ndarray,
    start: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`_active_set` for one group and a tridiagonal ``q`` (``diag``, ``off`` its diagonal
    and first off-diagonal): a reduced tridiagonal matrix is still tridiagonal (dropping a
    variable decouples its neighbours), so each step is two banded solves of O(n). ``start``: a
    nearby solution whose bounds are tried first (the crop search's previous step)."""
    from scipy.linalg import solveh_banded  # type: ignore[import-untyped]

    n = diag.shape[0]

    def qmul(x: np.ndarray) -> np.ndarray:
        y: np.ndarray = diag * x
        y[:-1] += off * x[1:]
        y[1:] += off * x[:-1]
        return y

    def solve(fixed: np.ndarray, val: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        free = np.flatnonzero(~fixed)
        r = -(g + qmul(np.where(fixed, val, 0.0)))[free]
        ab = np.zeros((2, free.size))
        ab[1] = diag[free]
        nxt = free[1:] == free[:-1] + 1  # neighbours that are both free stay coupled
        ab[0, 1:] = np.where(nxt, off[np.minimum(free[:-1], n - 2)], 0.0)
        rhs = np.stack([r, np.ones(free.size)], 1)
        # scipy's banded solver needs two unknowns: one is a division
        yz = rhs / diag[free][:, None] if free.size == 1 else solveh_banded(ab, rhs, check_finite=False)
        y, z = yz[:, 0], yz[:, 1]
        lam = (y.sum() - (total - val[fixed].sum())) / z.sum()
        c = val.copy()
        c[free] = y - z * lam
        return c, np.array([lam])

    return _bound_loop(n, lo, hi, solve, lambda c, lam: qmul(c) + g + lam[0], start)


def _qp(
    m: np.ndarray,
    total: float,
    lo: float,
    hi: float | np.ndarray,
    smooth: float | np.ndarray,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """``min sum m (c - 1)^2 + sum smooth (c[j+1] - c[j])^2`` s.t. ``sum c = total``, ``lo <= c <= hi``
    (``smooth`` a number or one weight per pair of neighbours; ``start`` a nearby solution)."""
    n = m.shape[0]
    total = float(min(max(total, lo * n), float(np.sum(np.broadcast_to(hi, (n,))))))
    wk = np.broadcast_to(np.asarray(smooth, dtype=np.float64), (max(n - 1, 0),)).astype(np.float64)
    diag = 2.0 * np.asarray(m, dtype=np.float64)
    if n > 1:
        diag[:-1] += 2.0 * wk
        diag[1:] += 2.0 * wk
    c = _tridiagonal_active_set(diag, -2.0 * wk, -2.0 * m, total, lo, hi, start)  # -2m: (c - 1)^2
    energy = float(np.sum(m * (c - 1) ** 2) + np.sum(wk * np.diff(c) ** 2))
    return c, energy


def _unsharpened(resistance: np.ndarray, cfg: AxisConfig, power: float) -> tuple[np.ndarray, float]:
    """``(rel ** power, top)``: each cell's resistance relative to the largest (``top``) before
    :func:`axis_importance`'s ``contrast`` exponent (floor removed), to the given power (the
    inverse of the sharpening for ``power=1``); zeros where every cell is at the floor."""
    r0 = np.clip(resistance - cfg.floor, 0, None)
    top = float(r0.max())
    if top <= 0:
        return np.zeros_like(r0), top
    return (r0 / top) ** (power / max(cfg.contrast, 1e-9)), top


def axis_scales(
    resistance: np.ndarray, ratio: float, cfg: AxisConfig, smooth: np.ndarray | None = None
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
        smooth: optional ``(N - 1,)`` smoothness weight of each pair of neighbouring cells
            (default ``cfg.smooth`` for every pair).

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
    wk = np.full(max(n - 1, 0), cfg.smooth) if smooth is None else np.asarray(smooth, dtype=np.float64)
    if wk.shape != (max(n - 1, 0),):
        raise ValueError(
            f"smooth must hold one weight per pair of neighbouring cells ({n - 1}), got shape {wk.shape}"
        )
    if ratio >= 1:
        hi: float | np.ndarray = max(cfg.max_scale, ratio)
        if cfg.stretch_bound_by_resistance and n > 0:
            # a cell's bound falls from max_scale (plain) to the ratio itself (the busiest), by its
            # resistance before the contrast exponent: textured cells are not smeared to the bound
            rel = _unsharpened(resistance, cfg, 1.0)[0]
            hi = np.maximum(ratio, 1.0 + (max(cfg.max_scale, ratio) - 1.0) * (1.0 - rel))
        c, e = _qp(resistance, total, 1.0, hi, wk)
        return c, (0, 0), e
    lo = min(cfg.min_scale, ratio)
    cres = resistance  # what cropping a cell costs
    if cfg.crop_contrast is not None and cfg.crop_contrast != cfg.contrast and n > 0:
        # the cost of losing a cell from its resistance with the crop's own exponent (1: the
        # resistance before sharpening: a moderately busy margin costs more than to squeeze)
        rel, top = _unsharpened(resistance, cfg, cfg.crop_contrast)
        if top > 0:
            cres = top * rel + cfg.floor

    def solve(a: int, b: int, near: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        keep = resistance[a : n - b]
        c, e = _qp(keep, total, lo, 1.0, wk[a : max(a, n - b - 1)], near)
        cut = float(cres[:a].sum() + cres[n - b :].sum()) * cfg.crop_cost
        if cfg.crop_edge > 0:  # a cut through something (important on both sides of it) costs more
            if a > 0:
                cut += cfg.crop_edge * float(min(resistance[a - 1], resistance[a]))
            if b > 0:
                cut += cfg.crop_edge * float(min(resistance[n - b - 1], resistance[n - b]))
        return c, e + cut

    a = b = 0
    best_c, best_e = solve(0, 0)
    best_ab = (0, 0)
    cur_c, cur_e = best_c, best_e
    max_cut = math.floor(cfg.crop * n + 1e-9)
    while a + b < max_cut and (n - a - b - 1) >= total:
        # the previous solution without the cut cell starts each trial (same optimum, fewer steps)
        options = [((a + 1, b), cur_c[1:]), ((a, b + 1), cur_c[:-1])]
        trials = [(solve(*o, near), o) for o, near in options]
        (c, e), o = min(trials, key=lambda t: t[0][1])
        if cfg.crop_edge <= 0 and e >= cur_e - 1e-12:
            break  # as always without edge costs: stop at the first step that does not help
        cur_c, cur_e, (a, b) = c, e, o
        if e < best_e - 1e-12:  # with edge costs, go on past an object and keep the best cut seen
            best_c, best_e, best_ab = c, e, o
    return best_c, best_ab, best_e


def banded_scales(strips: np.ndarray, ratio: float, cfg: AxisConfig, aspect: float = 1.0) -> np.ndarray:
    """Scales of each cell on each of the ``B + 1`` lines that bound ``B`` strips.

    Each line across the axis (a horizontal line for a width change) gets its own cell scales,
    summing to ``ratio`` times the cell count; inside a strip the map is interpolated between
    its two lines, so the lines stay straight and only the grid lines along the axis bend.
    ``min sum_l sum_j m_lj (c_lj - 1)^2 + smooth sum (c_l,j+1 - c_lj)^2 + shear sum k_lj d_lj^2``
    where ``m`` is the larger resistance of the two strips beside a line, ``d_lj`` the offset
    between the ``j``-th knot on line ``l`` and on line ``l + 1`` (in input cells), weighted
    ``cfg.shear * aspect^2`` (a knot offset of one cell over the strip's height) plus
    ``cfg.shear_weight`` times the strip's resistance beside the knot: objects are not sheared.

    Args:
        strips: ``(B, N)`` resistances per strip (:func:`axis_importance` with ``bands``).
        ratio: output length / input length along the axis.
        cfg: options.
        aspect: a cell's length along the axis over a strip's length across it.

    Returns:
        ``(B + 1, N)`` scales.

    Example:
        >>> r = np.ones((2, 4)); r[0, :2] = r[1, 2:] = 10.0  # the object moves across the strips
        >>> c = banded_scales(r, 0.75, AxisConfig(smooth=0.0, shear=0.0, shear_weight=0.0))
        >>> bool(c[0, 0] > c[0, 3]) and bool(c[2, 3] > c[2, 0]), np.allclose(c.sum(1), 3.0)
        (True, True)
    """
    nb, n = strips.shape
    nl = nb + 1
    m = np.empty((nl, n))
    m[0], m[-1] = strips[0], strips[-1]
    m[1:-1] = np.maximum(strips[:-1], strips[1:])
    lo, hi = (min(cfg.min_scale, ratio), 1.0) if ratio < 1 else (1.0, max(cfg.max_scale, ratio))
    total = float(min(max(ratio * n, lo * n), hi * n))
    mm = m.reshape(-1)
    q = np.diag(2.0 * mm)
    if n > 1 and cfg.smooth > 0:
        d = np.diff(np.eye(n), axis=0)
        # a change of scale is visible where there is structure: weight it by the resistance
        rel = np.maximum(m[:, :-1], m[:, 1:]) / m.max()
        for ln in range(nl):
            wk = cfg.smooth * (cfg.smooth_floor + (1 - cfg.smooth_floor) * rel[ln])
            i = slice(ln * n, (ln + 1) * n)
            q[i, i] += 2.0 * d.T @ (wk[:, None] * d)
    if n > 1 and (cfg.shear > 0 or cfg.shear_weight > 0):
        cum = np.tril(np.ones((n - 1, n)), 0)  # knot j + 1 = sum of cells 0..j
        for s in range(nb):
            wk = cfg.shear * aspect**2 + cfg.shear_weight * np.maximum(strips[s, :-1], strips[s, 1:])
            blk = 2.0 * cum.T @ (wk[:, None] * cum)
            i, j = slice(s * n, (s + 1) * n), slice((s + 1) * n, (s + 2) * n)
            q[i, i] += blk
            q[j, j] += blk
            q[i, j] -= blk
            q[j, i] -= blk
    c = _active_set(q, -2.0 * mm, nl, np.full(nl, total), lo, hi)
    return c.reshape(nl, n)


def straight_lines(image: Tensor, min_length: float = 0.2) -> np.ndarray:
    """Long straight segments of ``image``: ``(K, 4)`` ``[x1, y1, x2, y2]`` in its pixels.

    Canny edges of the luminance (``sigma=1.5``), then the probabilistic Hough transform
    (scikit-image, a fixed seed: deterministic), segments at least ``min_length`` times the
    image's shorter side.
    """
    from skimage.feature import canny
    from skimage.transform import probabilistic_hough_line

    img = image[0].detach().to(torch.float32).cpu()
    gray = img.mean(0) if img.shape[0] != 3 else 0.299 * img[0] + 0.587 * img[1] + 0.114 * img[2]
    g = gray.numpy().astype(np.float64)
    if min(g.shape) < 8 or float(g.max() - g.min()) < 1e-6:
        return np.zeros((0, 4))
    edges = canny(g, sigma=1.5)  # type: ignore[no-untyped-call]
    length = max(4, int(min_length * min(g.shape)))
    found = probabilistic_hough_line(  # type: ignore[no-untyped-call]
        edges, threshold=20, line_length=length, line_gap=2, rng=0
    )
    return np.array([[x1, y1, x2, y2] for (x1, y1), (x2, y2) in found], dtype=np.float64).reshape(-1, 4)


def _straight_weights(segments: np.ndarray, axis: int, along: float, n: int, weight: float) -> np.ndarray:
    """``(n - 1,)`` extra smoothness of each pair of neighbouring cells that slanted segments cross."""
    extra = np.zeros(max(n - 1, 0))
    if segments.size == 0 or n < 2:
        return extra
    knots = np.linspace(0.0, along, n + 1)[1:-1]
    a, b = (segments[:, 0], segments[:, 2]) if axis == 1 else (segments[:, 1], segments[:, 3])
    da, db = (
        np.abs(b - a),
        np.abs((segments[:, 3] - segments[:, 1]) if axis == 1 else (segments[:, 2] - segments[:, 0])),
    )
    slanted = (da > 2 * along / n) & (db > 0.2 * da)  # spans two cells or more, not along the axis
    for lo, hi, ext in zip(np.minimum(a, b)[slanted], np.maximum(a, b)[slanted], da[slanted], strict=True):
        extra[(knots > lo) & (knots < hi)] += weight * ext / along
    return extra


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


def shared_scale(height_ratio: float, width_ratio: float) -> float:
    """The plain-scaling factor that both axes of a change share (``AxisConfig.shared_scale``).

    The larger ratio when both axes shrink, the smaller when both grow, 1 otherwise (one axis
    kept, or one shrinking and one growing): what is left for retargeting is then one axis only,
    by the ratio of the two, and always in the same direction as the change.

    Example:
        >>> shared_scale(0.75, 0.5), shared_scale(1.5, 2.0), shared_scale(1.0, 0.5), shared_scale(0.8, 1.2)
        (0.75, 1.5, 1.0, 1.0)
    """
    if height_ratio <= 1 and width_ratio <= 1:
        return max(height_ratio, width_ratio)
    if height_ratio >= 1 and width_ratio >= 1:
        return min(height_ratio, width_ratio)
    return 1.0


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
        axis and ``cfg.lines`` across a kept one (or one only scaled: ``cfg.shared_scale``); the
        source mesh covers the kept window of the input (the whole input unless margins were
        cropped). ``info`` holds ``crop`` (``(left, right, top, bottom)`` input pixels cut),
        ``scales_x`` / ``scales_y`` (output length / input length of each kept cell of a
        retargeted axis) and, for a two-axis change, ``shared_scale``.

    Example:
        >>> img = torch.rand(1, 3, 32, 48)
        >>> src, tgt, info = solve_axis_mesh(img, torch.tensor([[8.0, 8.0, 24.0, 24.0]]), (32, 24))
        >>> tgt.size, bool(tgt.folded().any()), torch.allclose(src.vertices[..., 1], tgt.vertices[..., 1])
        ((32, 24), False, True)
    """
    cfg = cfg or AxisConfig()
    if cfg.face_crop > cfg.crop and labels is not None and "face" in labels[: boxes.shape[0]]:
        cfg = dataclasses.replace(cfg, crop=cfg.face_crop)
    h, w = image.shape[-2:]
    h2, w2 = out_size
    info: dict[str, object] = {}
    crop = [0.0, 0.0, 0.0, 0.0]
    if cfg.bands > 1 and ((h == h2) != (w == w2)):
        return _banded_mesh(image, boxes, out_size, cfg, labels, importance, saliency)
    axes = {}
    segments = None
    zoomed = None  # (kept axis, window start, window end) when zoom took effect
    shared = shared_scale(h2 / h, w2 / w) if cfg.shared_scale else 1.0
    for axis, (n_in, n_out) in ((1, (w, w2)), (0, (h, h2))):
        rel = (n_out / n_in) / shared  # the change left after plain scaling by the shared factor
        # kept, or only scaled (what is left is under an output pixel: the sizes' rounding)
        if n_in == n_out or (shared != 1.0 and abs(rel - 1.0) * n_out < 1.0):
            axes[axis] = (
                torch.linspace(0, n_in, cfg.lines + 1, dtype=torch.float64),
                torch.linspace(0, n_out, cfg.lines + 1, dtype=torch.float64),
            )
            continue
        acfg = cfg
        if rel > 1 and cfg.enlarge_face_margin > 0 and cfg.face_margin == 0:
            acfg = dataclasses.replace(
                cfg, face_margin=cfg.enlarge_face_margin, face_margin_weight=cfg.box_weight
            )
        res = axis_importance(
            image, boxes, axis, acfg, labels=labels, importance=importance, saliency=saliency
        )
        smooth = None
        if cfg.straight > 0:
            if segments is None:
                segments = straight_lines(image, cfg.straight_length)
            smooth = cfg.smooth + _straight_weights(segments, axis, n_in, cfg.cells, cfg.straight * res.max())
            info["straight_lines"] = int(segments.shape[0])
        kept = 1 - axis
        if cfg.zoom > 1 and n_out > n_in and (h, w)[kept] == (h2, w2)[kept]:
            # enlarging one axis: scale the whole image up a little and crop the other axis back
            scales, (za, zb) = _zoom(
                image, boxes, axis, res, n_out / n_in, cfg, smooth, labels, importance, saliency
            )
            n_kept = (h, w)[kept]
            kcell = n_kept / cfg.cells
            zoomed = (kept, za * kcell, n_kept - zb * kcell)
            info["zoom"] = cfg.cells / (cfg.cells - za - zb)
            ca = cb = 0
        else:
            scales, (ca, cb), _ = axis_scales(res, rel, cfg, smooth)
        cell = n_in / cfg.cells
        start, end = ca * cell, n_in - cb * cell
        # the kept cells were solved in units of an input cell; rescale to the kept window
        axes[axis] = _lines(start, end, scales, n_out, cfg.cells)
        crop[2 * (1 - axis)], crop[2 * (1 - axis) + 1] = start, n_in - end
        info[f"scales_{'x' if axis == 1 else 'y'}"] = (scales * shared).tolist()
    if shared != 1.0:
        info["shared_scale"] = shared
    if zoomed is not None:
        kept, start, end = zoomed
        n_kept = (h, w)[kept]
        axes[kept] = (
            torch.linspace(start, end, cfg.lines + 1, dtype=torch.float64),
            torch.linspace(0, n_kept, cfg.lines + 1, dtype=torch.float64),
        )
        crop[2 * (1 - kept)], crop[2 * (1 - kept) + 1] = start, n_kept - end
    (sx, dx), (sy, dy) = axes[1], axes[0]
    src = torch.stack(torch.meshgrid(sx, sy, indexing="xy"), -1)[None]
    dst = torch.stack(torch.meshgrid(dx, dy, indexing="xy"), -1)[None]
    dt = image.dtype if image.dtype in (torch.float32, torch.float64) else torch.float32
    info["crop"] = crop
    return Mesh(src.to(dt), (h, w)), Mesh(dst.to(dt), (h2, w2)), info


def _zoom(
    image: Tensor,
    boxes: Tensor,
    axis: int,
    res: np.ndarray,
    ratio: float,
    cfg: AxisConfig,
    smooth: np.ndarray | None,
    labels: list[str] | None,
    importance: Tensor | None,
    saliency: Tensor | None,
) -> tuple[np.ndarray, tuple[int, int]]:
    """The zoom of an enlargement along ``axis`` (``cfg.zoom``): the cell scales of the enlarged
    axis and the cells ``(start, end)`` cut from the ends of the other one.

    A cut of ``k`` of the other axis's ``N`` cells zooms the image by ``z = N / (N - k)``; the
    enlarged axis is then solved at ``ratio / z`` (its bound ``max_scale`` still holds for the
    output) and the cut is charged ``zoom_cost`` times the resistance of the cut cells (the best
    window of the ``k + 1``). Windows that cut a face (or the quarter of its height beyond it,
    hair and chin) are not taken. The least total energy wins; ``k = 0`` is no zoom.
    """
    kept = 1 - axis
    n = cfg.cells
    n_kept = float(image.shape[-1] if kept == 1 else image.shape[-2])
    rk = axis_importance(image, boxes, kept, cfg, labels=labels, importance=importance, saliency=saliency)
    csum = np.concatenate([[0.0], np.cumsum(rk)])
    spans = []
    bx = boxes.detach().to(torch.float64).cpu().numpy().reshape(-1, 4)
    for i, box in enumerate(bx):
        if labels is not None and i < len(labels) and labels[i] == "face":
            lo, hi = (box[0], box[2]) if kept == 1 else (box[1], box[3])
            grow = 0.25 * (hi - lo)
            spans.append((max(0.0, lo - grow), min(n_kept, hi + grow)))
    cell = n_kept / n
    kmax = math.floor(n * (1.0 - 1.0 / min(cfg.zoom, ratio)) + 1e-9)
    best: tuple[float, np.ndarray, tuple[int, int]] | None = None
    for k in range(kmax + 1):
        cuts = [  # equal cuts: the most central window
            (round(float(csum[a] + csum[n] - csum[n - k + a]), 9), abs(2 * a - k), a)
            for a in range(k + 1)
            if all(a * cell <= lo + 1e-9 and hi <= (n - k + a) * cell + 1e-9 for lo, hi in spans)
        ]
        if not cuts:
            break  # a smaller window holds the faces no better
        cut, _, a = min(cuts)
        z = n / (n - k)
        zcfg = dataclasses.replace(cfg, max_scale=max(cfg.max_scale / z, ratio / z))
        scales, _, e = axis_scales(res, ratio / z, zcfg, smooth)
        total = e + cfg.zoom_cost * cut
        if best is None or total < best[0] - 1e-12:
            best = (total, scales, (a, k - a))
    assert best is not None  # k = 0 cuts nothing and always fits
    return best[1], best[2]


def _banded_mesh(
    image: Tensor,
    boxes: Tensor,
    out_size: tuple[int, int],
    cfg: AxisConfig,
    labels: list[str] | None,
    importance: Tensor | None,
    saliency: Tensor | None,
) -> tuple[Mesh, Mesh, dict[str, object]]:
    """:func:`solve_axis_mesh` for a one-axis change with ``cfg.bands`` strips across it."""
    h, w = image.shape[-2:]
    h2, w2 = out_size
    axis = 1 if w != w2 else 0
    n_in, n_out, across = (w, w2, h) if axis == 1 else (h, h2, w)
    kw = {"labels": labels, "importance": importance, "saliency": saliency}
    # the crop is decided on whole columns (a margin is cut over the full height)
    res = axis_importance(image, boxes, axis, cfg, **kw)
    _, (ca, cb), _ = axis_scales(res, n_out / n_in, cfg)
    strips = axis_importance(image, boxes, axis, cfg, bands=cfg.bands, **kw)[:, ca : cfg.cells - cb]
    kept = strips.shape[1]
    cell = n_in / cfg.cells
    start, end = ca * cell, n_in - cb * cell
    scales = banded_scales(strips, n_out / n_in * cfg.cells / kept, cfg, aspect=cell / (across / cfg.bands))
    # one set of input knots for every line (the widest mean output cells split, as in _lines)
    src, _ = _lines(start, end, scales.mean(0), n_out, cfg.cells)
    base = np.linspace(start, end, kept + 1)
    dst = []
    for sc in scales:
        d = np.concatenate([[0.0], np.cumsum(sc)])
        d = d * (n_out / d[-1])
        d[0], d[-1] = 0.0, float(n_out)
        dst.append(torch.as_tensor(np.interp(src.numpy(), base, d)))
    knots_t = torch.stack(dst)  # (lines, cells + 1)
    knots_s = src[None].expand_as(knots_t)
    lines = torch.linspace(0, across, cfg.bands + 1, dtype=torch.float64)[:, None].expand_as(knots_t)
    if axis == 1:  # vertices (rows = lines, cols = knots)
        sv, tv = torch.stack([knots_s, lines], -1), torch.stack([knots_t, lines], -1)
    else:  # vertices (rows = knots, cols = lines)
        sv, tv = torch.stack([lines.T, knots_s.T], -1), torch.stack([lines.T, knots_t.T], -1)
    crop = [0.0, 0.0, 0.0, 0.0]
    crop[2 * (1 - axis)], crop[2 * (1 - axis) + 1] = start, n_in - end
    info: dict[str, object] = {
        "crop": crop,
        f"scales_{'x' if axis == 1 else 'y'}": scales.tolist(),
        "bands": cfg.bands,
    }
    dt = image.dtype if image.dtype in (torch.float32, torch.float64) else torch.float32
    return Mesh(sv[None].to(dt), (h, w)), Mesh(tv[None].to(dt), (h2, w2)), info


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
    columns several times (up to ``1 / AxisConfig.min_scale``) and others not at all, so strongly
    squeezed columns would alias into streaks.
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
    sv, tv = source.expand(b).vertices, target.expand(b).vertices
    out = _box_average(image, sv[:, 0, :, 0], tv[:, 0, :, 0], -1)
    return _box_average(out, sv[:, :, 0, 1], tv[:, :, 0, 1], -2)


def _footprints(e: Tensor, n_in: int, centre: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """The input interval ``[lo, hi]`` each output pixel averages: ``e`` (``(..., m + 1)``) holds the
    input position of every output pixel edge; the interval is at least one pixel wide (linear
    interpolation where the warp stretches), centred on the pixel's centre or on ``centre``."""
    if centre is None:
        centre = 0.5 * (e[..., 1:] + e[..., :-1])
    foot = (e[..., 1:] - e[..., :-1]).clamp(min=1.0)
    lo = (centre - foot / 2).clamp(0, n_in)
    return lo, torch.maximum((centre + foot / 2).clamp(0, n_in), lo + 1e-6)


def _read_cumsum(x: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Mean of ``x`` (``(B, C, rows, n)``, piecewise constant along the last axis) over each
    interval ``[lo, hi]`` (input pixels, ``hi > lo``): ``(B, m)`` for every row alike, or
    ``(B, rows, m)`` per row. Returns ``(B, C, rows, m)``."""
    b, _, rows, n = x.shape
    m = lo.shape[-1]
    if lo.dim() == 2:
        lo, hi = lo[:, None].expand(b, rows, m), hi[:, None].expand(b, rows, m)
    csum = F.pad(x.cumsum(-1), (1, 0))  # (B, C, rows, n + 1), piecewise linear between knots
    gx = torch.cat([lo, hi], -1).to(x.dtype) * (2.0 / n) - 1.0
    gy = torch.linspace(-1.0, 1.0, rows, device=x.device, dtype=x.dtype) if rows > 1 else x.new_zeros(1)
    grid = torch.stack([gx, gy[None, :, None].expand(b, rows, 2 * m)], -1)
    at = F.grid_sample(csum, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return (at[..., m:] - at[..., :m]) / (hi - lo).to(x.dtype)[:, None]


def axis_resample(image: Tensor, source: Mesh, target: Mesh) -> Tensor:
    """The warp between axis-aligned meshes with area filtering, one axis at a time.

    Each output pixel is the mean of the input over its footprint along each axis (the input
    interval its pixel maps from, at least one pixel wide): box filtering where the warp reduces
    (a column squeezed 3 times averages 3 input columns instead of aliasing), linear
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
    sv, tv = source.expand(b).vertices, target.expand(b).vertices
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
        lo, hi = _footprints(e, n_in)
        x = out if dim == -1 else out.transpose(-1, -2)
        res = _read_cumsum(x, lo, hi)
        out = res if dim == -1 else res.transpose(-1, -2)
    return out.contiguous()


def _is_banded(source: Mesh, target: Mesh) -> int:
    """1 (0) when both meshes are banded for a width (height) change: every line across the axis
    is straight and stays where it is, and the input knots are the same on every line; else -1."""
    if source.grid != target.grid:
        return -1
    sv, tv = source.vertices.detach(), target.vertices.detach()
    for axis, (kept_in, kept_out) in (
        (1, (source.size[0], target.size[0])),
        (0, (source.size[1], target.size[1])),
    ):
        if kept_in != kept_out:
            continue
        s, t = (sv, tv) if axis == 1 else (sv.transpose(1, 2).flip(-1), tv.transpose(1, 2).flip(-1))
        if (
            bool((s[..., 1] == s[:, :, :1, 1]).all())
            and bool((t[..., 1] == s[..., 1]).all())
            and bool((s[..., 0] == s[:, :1, :, 0]).all())
        ):
            return axis
    return -1


def _edge_coherence(x: Tensor, span: int = 9) -> Tensor:
    """``(B, rows, n)``: how much of a long vertical edge borders each pixel: the horizontal
    luminance step to each neighbour, averaged over ``span`` rows with its sign (texture averages
    out, a post or a wall's edge stays), the larger of the two sides, in units of intensity."""
    gray = x.mean(1) if x.shape[1] != 3 else 0.299 * x[:, 0] + 0.587 * x[:, 1] + 0.114 * x[:, 2]
    b, rows, n = gray.shape
    step = (gray[..., 1:] - gray[..., :-1]).transpose(1, 2).reshape(-1, 1, rows)  # (B (n-1), 1, rows)
    avg = F.avg_pool1d(step, span, 1, span // 2, count_include_pad=False).reshape(b, n - 1, rows)
    a = avg.transpose(1, 2).abs()  # (B, rows, n - 1): the edge between pixels p and p + 1
    return torch.maximum(F.pad(a, (1, 0)), F.pad(a, (0, 1)))


def _seam_like(centre: Tensor, foot: Tensor, yc: Tensor, coherence: Tensor | None = None) -> Tensor:
    """Where the warp stretches, move each sample to a pixel centre of a lattice whose phase drifts
    smoothly from row to row: stretched texture duplicates whole input pixels along wavy paths
    (as seam insertion does) instead of being interpolated into horizontal smears.

    ``centre``: ``(rows, m)`` input positions of the output pixels, ``foot``: their footprints
    (input pixels per output pixel), ``yc``: ``(rows,)`` row centres. The phase is a fixed sum of
    four sines (deterministic), changing by at most half a pixel from one row to the next; a
    sample moves fully at a stretch of 2 or more, not at all at 1.
    """
    phase = torch.zeros_like(yc)
    for wavelength, offset in ((23.0, 0.3), (37.0, 1.9), (61.0, 4.1), (97.0, 2.6)):
        phase = phase + wavelength / (16 * math.pi) * torch.sin(yc * (2 * math.pi / wavelength) + offset)
    phase = (phase - torch.floor(phase))[:, None]  # in [0, 1)
    snapped = torch.floor(centre - 0.5 + phase) + 0.5
    w = ((1.0 - foot) / 0.5).clamp(0.0, 1.0)
    if coherence is not None:  # long straight edges are interpolated: duplicated pixels would jag them
        n = coherence.shape[-1]
        j = (centre.detach() - 0.5).floor().long().clamp(0, n - 2)
        edge = coherence.gather(-1, j).maximum(coherence.gather(-1, j + 1))
        w = w * (1.0 - edge / _EDGE).clamp(0.0, 1.0)
    return centre + w * (snapped - centre).detach()


_EDGE = 0.06  # a coherent intensity step above which stretched pixels are interpolated


def banded_resample(image: Tensor, source: Mesh, target: Mesh, *, texture: bool = False) -> Tensor:
    """The warp of a banded axis mesh (:func:`banded_scales`) with area filtering per row.

    For a width change every horizontal grid line stays where it is; on each output row the
    output knots are interpolated between the two lines around it, and each output pixel is the
    mean of its input row over its footprint (at least one pixel wide: box filtering where the
    row is squeezed, linear interpolation where it is stretched). A height change is the same on
    columns. Differentiable in the image and in the vertices.

    Args:
        image: ``(B, C, H, W)`` input.
        source: banded source mesh (the same input knots on every line; batch 1 or ``B``).
        target: banded target mesh of the same grid, changing one axis only.
        texture: where the warp stretches, sample whole input pixels along wavy, seam-like
            paths instead of interpolating (stretched texture stays sharp instead of smearing;
            a sample moves by less than a pixel). Not differentiable in that displacement.

    Returns:
        ``(B, C, h', w')``.

    Example:
        >>> img = torch.zeros(1, 1, 2, 8); img[..., ::2] = 1.0
        >>> out = banded_resample(img, Mesh.rigid(2, 8, grid=(1, 2)), Mesh.rigid(2, 4, grid=(1, 2)))
        >>> out.shape, out.flatten().tolist()[:4]
        (torch.Size([1, 1, 2, 4]), [0.5, 0.5, 0.5, 0.5])
    """
    from .warp import _axis_map

    axis = _is_banded(source, target)
    if axis < 0:
        raise ValueError(
            "banded_resample needs banded meshes that change one axis (objectir.axis.banded_scales)"
        )
    b = image.shape[0]
    sv, tv = source.expand(b).vertices, target.expand(b).vertices
    x = image
    if axis == 0:  # columns become rows
        x, sv, tv = x.transpose(-1, -2), sv.transpose(1, 2).flip(-1), tv.transpose(1, 2).flip(-1)
    rows, n_in = x.shape[-2:]
    n_out = target.size[1] if axis == 1 else target.size[0]
    dt = x.dtype
    lines = sv[0, :, 0, 1].to(dt)  # (L,) the y of each line
    yc = torch.arange(rows, device=x.device, dtype=dt) + 0.5
    li = (torch.searchsorted(lines.detach().contiguous(), yc, right=True) - 1).clamp(0, lines.shape[0] - 2)
    t = ((yc - lines[li]) / (lines[li + 1] - lines[li]))[:, None]
    edges = torch.arange(n_out + 1, device=x.device, dtype=dt)[None]
    outs = []
    for i in range(b):
        kt = tv[i, li, :, 0].to(dt) * (1 - t) + tv[i, li + 1, :, 0].to(dt) * t  # (rows, K + 1)
        ks = sv[i, li, :, 0].to(dt)
        e = _axis_map(kt, ks, edges)  # (rows, n_out + 1) input position of each output edge
        centre = None
        if texture:
            coh = _edge_coherence(x[i : i + 1].detach())[0]
            mid = 0.5 * (e[:, 1:] + e[:, :-1])
            centre = _seam_like(mid, e[:, 1:] - e[:, :-1], yc, coh).clamp(0.5, n_in - 0.5)
        lo, hi = _footprints(e, n_in, centre)
        outs.append(_read_cumsum(x[i : i + 1], lo[None], hi[None])[0])
    out = torch.stack(outs)
    if axis == 0:
        out = out.transpose(-1, -2)
    return out.contiguous()
