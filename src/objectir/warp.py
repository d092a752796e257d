"""Per-quad homography warping between two meshes.

Each quad of the ``source`` mesh maps onto the same quad of the ``target`` mesh by its
own homography (``kornia.geometry.transform.get_perspective_transform``). The output
image lives on ``target.size``; each output pixel is assigned to the target quad that
contains its centre, its position is mapped back to the source image through that
quad's ``src_H_tgt``, and the input is sampled there bilinearly.

Convention:
    - images ``(B, C, H, W)`` floating, any range (they are only interpolated);
    - meshes: see :class:`objectir.Mesh`; pixel ``(i, j)`` has centre ``(j + 0.5, i + 0.5)``;
    - ``dst_H_src`` maps source points to destination points.
"""

from __future__ import annotations

from typing import Literal, overload

import torch
import torch.nn.functional as F
from kornia.geometry.transform import get_perspective_transform
from torch import Tensor, nn

from ._checks import ShapeError, check_finite, check_shape, check_tensor
from .mesh import Mesh

__all__ = [
    "Warper",
    "assign_pixels",
    "locate_points",
    "map_boxes",
    "map_points",
    "quad_homographies",
    "warp_image",
]

# Upper bound on candidate (quad, pixel) pairs per chunk when rasterising a deformed mesh.
_RASTER_CHUNK = 8_000_000


def _check_pair(source: Mesh, target: Mesh) -> None:
    if not isinstance(source, Mesh) or not isinstance(target, Mesh):
        raise TypeError(
            "source and target must be objectir.Mesh, "
            f"got {type(source).__name__} and {type(target).__name__}"
        )
    if source.grid != target.grid:
        raise ShapeError(
            f"source and target must have the same grid, got {source.grid} and {target.grid}; "
            "build both with the same grid=(U, V)"
        )
    if source.batch_size != target.batch_size and 1 not in (source.batch_size, target.batch_size):
        raise ShapeError(
            f"source and target batch sizes differ ({source.batch_size} vs {target.batch_size}); "
            "they must match or one must be 1"
        )


def _broadcast(source: Mesh, target: Mesh, batch: int = 1) -> tuple[Mesh, Mesh, int]:
    b = max(source.batch_size, target.batch_size, batch)
    return source.expand(b), target.expand(b), b


def quad_homographies(source: Mesh, target: Mesh) -> Tensor:
    """``(B, U, V, 3, 3)`` homographies ``target_H_source``, one per quad.

    Each maps the four corners of a ``source`` quad exactly onto the same quad of
    ``target``. Swap the arguments for the inverse direction. Differentiable with
    respect to both meshes.

    Example:
        >>> s, t = Mesh.rigid(8, 8, grid=(2, 2)), Mesh.rigid(8, 4, grid=(2, 2))
        >>> quad_homographies(s, t)[0, 0, 0].diagonal().tolist()
        [0.5, 1.0, 1.0]
    """
    _check_pair(source, target)
    source, target, b = _broadcast(source, target)
    u, v = source.grid
    sq = source.quads().reshape(-1, 4, 2)
    tq = target.quads().reshape(-1, 4, 2)
    dtype = torch.promote_types(sq.dtype, torch.float32)
    h = get_perspective_transform(sq.to(dtype), tq.to(dtype))
    return h.reshape(b, u, v, 3, 3)


def _apply_h(h: Tensor, x: Tensor, y: Tensor, dim: int = -1) -> tuple[Tensor, Tensor]:
    """Apply row-major homographies (9 entries along ``dim`` of ``h``) to points ``x, y`` (broadcast)."""
    e = h.unbind(dim)
    den = e[6] * x + e[7] * y + e[8]
    px = (e[0] * x + e[1] * y + e[2]) / den
    py = (e[3] * x + e[4] * y + e[5]) / den
    return px, py


def _inside_quads(px: Tensor, py: Tensor, quads: Tensor) -> Tensor:
    """Crossing-number test: points ``(...)`` against quads ``(..., 4, 2)`` (broadcast).

    Exact for simple polygons, convex or not, with the half-open rule so that a point
    on an edge shared by two quads belongs to exactly one of them.
    """
    shape = torch.broadcast_shapes(px.shape, py.shape, quads.shape[:-2])
    inside = torch.zeros(shape, dtype=torch.bool, device=px.device)
    for k in range(4):
        a = quads[..., k, :]
        b = quads[..., (k + 1) % 4, :]
        ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
        cond = (ay > py) != (by > py)
        dy = torch.where(by == ay, torch.ones_like(by), by - ay)
        x_int = ax + (py - ay) * (bx - ax) / dy
        inside ^= cond & (px < x_int)
    return inside


def _rigid_index(x: Tensor, y: Tensor, mesh: Mesh) -> tuple[Tensor, Tensor]:
    h, w = mesh.size
    u, v = mesh.grid
    # y * u / h, not y * (u / h): for a pixel centre on a grid line the product is exact and
    # the quotient an exact integer, so ties go to the lower/right quad as in the raster test
    row = torch.floor(y * u / h).long().clamp_(0, u - 1)
    col = torch.floor(x * v / w).long().clamp_(0, v - 1)
    return row, col


def _pixel_quads(mesh: Mesh) -> tuple[Tensor, Tensor]:
    """Quad row of each pixel row ``(h,)`` and quad column of each pixel column ``(w,)`` of a
    rigid mesh (pixel centres, ties to the lower/right quad as everywhere else)."""
    h, w = mesh.size
    ys = torch.arange(h, device=mesh.device, dtype=torch.float64) + 0.5
    xs = torch.arange(w, device=mesh.device, dtype=torch.float64) + 0.5
    row, _ = _rigid_index(xs[:1].expand(h), ys, mesh)
    _, col = _rigid_index(xs, ys[:1].expand(w), mesh)
    return row, col


def locate_points(points: Tensor, mesh: Mesh) -> Tensor:
    """Index ``i * V + j`` of the quad of ``mesh`` containing each point, ``-1`` if none.

    For a rigid mesh the index follows from the position (points on the image border
    belong to the border quads, points outside the image get ``-1``); otherwise every
    quad is tested.

    Args:
        points: ``(B, N, 2)`` ``(x, y)`` pixels.
        mesh: mesh with batch ``B`` or 1.

    Returns:
        ``(B, N)`` long.
    """
    b = max(points.shape[0], mesh.batch_size)
    mesh = mesh.expand(b)
    points = points.expand(b, -1, -1)
    u, v = mesh.grid
    x, y = points[..., 0].detach(), points[..., 1].detach()
    if mesh.is_rigid():
        row, col = _rigid_index(x, y, mesh)
        h, w = mesh.size
        tol = 1e-4 * max(h, w)  # points on the border (box edges at x = w) belong to it
        inside = (x >= -tol) & (x <= w + tol) & (y >= -tol) & (y <= h + tol)
        return torch.where(inside, row * v + col, -1)
    quads = mesh.quads().detach().reshape(b, 1, u * v, 4, 2)
    inside = _inside_quads(x[..., None], y[..., None], quads)  # (B, N, K)
    k = torch.arange(u * v, device=points.device)
    idx = torch.where(inside, k, -1).amax(dim=-1)
    return idx


def assign_pixels(mesh: Mesh, *, method: str = "auto") -> Tensor:
    """Quad index ``i * V + j`` containing each pixel centre of ``mesh``'s image, ``-1`` if none.

    Exact, and no pixel is tested against all quads:

    - a rigid mesh is indexed arithmetically;
    - ``"strips"``: when every vertical grid line is a y-monotone polyline, every
      horizontal one x-monotone, and the product of their largest slopes is below 1
      (then each vertical line crosses each horizontal line exactly once, at their
      shared vertex), the quads are exactly the intersections of the strips between
      consecutive grid lines, so a pixel's column (row) is found by a binary search
      of its position among the vertical (horizontal) lines at its height (abscissa);
    - ``"raster"`` (the fallback for any other mesh): each quad tests only the pixels
      of its own bounding box (crossing-number test, the half-open rule resolving
      shared edges).

    Args:
        mesh: the mesh whose image's pixels are assigned.
        method: ``"auto"`` (strips where they are exact, else raster), ``"strips"``
            (raises ``ValueError`` where not exact) or ``"raster"``.

    Returns:
        ``(B, h, w)`` long.

    Example:
        >>> assign_pixels(Mesh.rigid(4, 4, grid=(2, 2)))[0].tolist()
        [[0, 0, 1, 1], [0, 0, 1, 1], [2, 2, 3, 3], [2, 2, 3, 3]]
    """
    if method not in ("auto", "strips", "raster"):
        raise ValueError(f"method must be 'auto', 'strips' or 'raster', got {method!r}")
    v = mesh.grid[1]
    b = mesh.batch_size
    if method == "auto" and mesh.is_rigid():
        row, col = _pixel_quads(mesh)
        return (row[:, None] * v + col[None, :]).unsqueeze(0).expand(b, -1, -1).contiguous()
    if method != "raster":
        out = _assign_strips(mesh)
        if out is not None:
            return out.long()
        if method == "strips":
            raise ValueError(
                "mesh grid lines are not monotone enough for exact strip assignment; use method='raster'"
            )
    return _assign_raster(mesh)


def _line_positions(knots: Tensor, values: Tensor, at: Tensor) -> Tensor:
    """Piecewise-linear ``values(knots)`` evaluated ``at`` points, constant beyond the ends.

    ``knots, values (N, K)`` with increasing knots; ``at (M,)`` -> ``(N, M)``.
    """
    n, k = knots.shape
    q = at.expand(n, -1).contiguous()
    i = (torch.searchsorted(knots.contiguous(), q, right=True) - 1).clamp_(0, k - 2)
    k0 = knots.gather(1, i)
    k1 = knots.gather(1, i + 1)
    v0 = values.gather(1, i)
    v1 = values.gather(1, i + 1)
    t = ((q - k0) / (k1 - k0)).clamp_(0, 1)
    return v0 + t * (v1 - v0)


def _assign_strips(mesh: Mesh) -> Tensor | None:
    h, w = mesh.size
    u, v = mesh.grid
    b = mesh.batch_size
    verts = mesh.vertices.detach().double()
    x, y = verts[..., 0], verts[..., 1]  # (B, U+1, V+1)
    dyv = y[:, 1:] - y[:, :-1]  # vertical edges go down
    dxh = x[:, :, 1:] - x[:, :, :-1]  # horizontal edges go right
    if not (bool((dyv > 0).all()) and bool((dxh > 0).all())):
        return None
    slope_v = ((x[:, 1:] - x[:, :-1]).abs() / dyv).amax()
    slope_h = ((y[:, :, 1:] - y[:, :, :-1]).abs() / dxh).amax()
    if float(slope_v * slope_h) >= 1.0:
        return None
    dev = verts.device
    ys = torch.arange(h, device=dev, dtype=torch.float64) + 0.5
    xs = torch.arange(w, device=dev, dtype=torch.float64) + 0.5
    # x of each vertical line at each pixel row: (B, V+1, h) -> (B, h, V+1)
    xv = _line_positions(y.transpose(1, 2).reshape(-1, u + 1), x.transpose(1, 2).reshape(-1, u + 1), ys)
    xv = xv.view(b, v + 1, h).transpose(1, 2).contiguous()
    # y of each horizontal line at each pixel column: (B, U+1, w) -> (B, w, U+1)
    yh = _line_positions(x.reshape(-1, v + 1), y.reshape(-1, v + 1), xs)
    yh = yh.view(b, u + 1, w).transpose(1, 2).contiguous()
    if not (bool((xv.diff(dim=-1) > 0).all()) and bool((yh.diff(dim=-1) > 0).all())):
        return None
    # a pixel's column = number of vertical lines at or left of its centre, minus one: each line
    # starts counting at the first pixel column whose centre is at or right of it
    # (c + 0.5 >= x  <=>  c >= ceil(x - 0.5)), so a scatter and a running sum count them all
    col = _count_from(torch.ceil(xv - 0.5).clamp_(0, w).long(), w)  # (B, h, w)
    row = _count_from(torch.ceil(yh - 0.5).clamp_(0, h).long(), h).transpose(1, 2)  # (B, h, w)
    if _covers_image(mesh):  # boundary on the image border: every pixel is inside
        return row * v + col
    ok = (col >= 0) & (col < v) & (row >= 0) & (row < u)
    return torch.where(ok, row * v + col, -1)


def _covers_image(mesh: Mesh) -> bool:
    """Whether every boundary vertex lies exactly on its side of the image rectangle."""
    h, w = mesh.size
    x, y = mesh.vertices[..., 0], mesh.vertices[..., 1]
    return bool(
        (x[:, :, 0] == 0).all()
        and (x[:, :, -1] == w).all()
        and (y[:, 0, :] == 0).all()
        and (y[:, -1, :] == h).all()
    )


def _count_from(starts: Tensor, n: int) -> Tensor:
    """``out[..., i] = #{k: starts[..., k] <= i} - 1`` for ``i < n``, as int32."""
    cnt = torch.zeros((*starts.shape[:-1], n + 1), dtype=torch.int32, device=starts.device)
    cnt.scatter_add_(-1, starts, torch.ones_like(starts, dtype=torch.int32))
    out = cnt.cumsum(-1, dtype=torch.int32)[..., :n]
    return out.sub_(1)


def _assign_raster(mesh: Mesh) -> Tensor:
    h, w = mesh.size
    u, v = mesh.grid
    b = mesh.batch_size
    dev = mesh.device
    quads = mesh.quads().detach().reshape(b, u * v, 4, 2)
    qx, qy = quads[..., 0], quads[..., 1]
    # pixel index ranges whose centres can fall inside each quad's bounding box
    c0 = torch.ceil(qx.amin(-1) - 0.5).clamp(0, w - 1).long()
    c1 = torch.floor(qx.amax(-1) - 0.5).clamp(-1, w - 1).long()
    r0 = torch.ceil(qy.amin(-1) - 0.5).clamp(0, h - 1).long()
    r1 = torch.floor(qy.amax(-1) - 0.5).clamp(-1, h - 1).long()
    out = torch.full((b * h * w,), -1, dtype=torch.long, device=dev)
    wm = int((c1 - c0 + 1).max().clamp(min=1))
    hm = int((r1 - r0 + 1).max().clamp(min=1))
    k_all = torch.arange(u * v, device=dev)
    b_all = torch.arange(b, device=dev)
    # chunk over quads to bound memory on very large images
    per_quad = b * hm * wm
    step = max(1, _RASTER_CHUNK // max(per_quad, 1))
    ox = torch.arange(wm, device=dev)
    oy = torch.arange(hm, device=dev)
    for k0 in range(0, u * v, step):
        ks = slice(k0, min(k0 + step, u * v))
        cx = c0[:, ks, None, None] + ox  # (B, k, 1, wm)
        cy = r0[:, ks, None, None] + oy[:, None]  # (B, k, hm, 1)
        valid = (cx <= c1[:, ks, None, None]) & (cy <= r1[:, ks, None, None])
        px = cx.to(quads.dtype) + 0.5
        py = cy.to(quads.dtype) + 0.5
        inside = _inside_quads(px, py, quads[:, ks, None, None]) & valid
        bi, ki, yi, xi = inside.nonzero(as_tuple=True)
        lin = (b_all[bi] * h + cy[bi, ki, yi, 0]) * w + cx[bi, ki, 0, xi]
        out[lin] = k_all[ks][ki]
    return out.view(b, h, w)


@overload
def warp_image(
    image: Tensor,
    source: Mesh,
    target: Mesh,
    *,
    mode: str = ...,
    padding_mode: str = ...,
    return_mask: Literal[False] = ...,
) -> Tensor: ...
@overload
def warp_image(
    image: Tensor,
    source: Mesh,
    target: Mesh,
    *,
    mode: str = ...,
    padding_mode: str = ...,
    return_mask: Literal[True],
) -> tuple[Tensor, Tensor]: ...
@overload
def warp_image(
    image: Tensor,
    source: Mesh,
    target: Mesh,
    *,
    mode: str = ...,
    padding_mode: str = ...,
    return_mask: bool,
) -> Tensor | tuple[Tensor, Tensor]: ...
def warp_image(
    image: Tensor,
    source: Mesh,
    target: Mesh,
    *,
    mode: str = "bilinear",
    padding_mode: str = "border",
    return_mask: bool = False,
) -> Tensor | tuple[Tensor, Tensor]:
    """Warp ``image`` from the ``source`` mesh onto the ``target`` mesh, quad by quad.

    Both situations of Object-IR are handled: a rigid target with a deformed source
    (enlargement; each output pixel's quad follows from its position) and a deformed
    target with a rigid source (reduction; output pixels are assigned to the deformed
    quad that contains them by rasterisation), and any pair in general. Pixels covered
    by no target quad are zero and ``False`` in the mask.

    Convention:
        ``image`` ``(B, C, H, W)`` lives on ``source.size == (H, W)``; the output has size
        ``target.size``. Differentiable with respect to the image and both meshes (the
        pixel-to-quad assignment itself is piecewise constant).

    Args:
        image: ``(B, C, H, W)`` floating tensor.
        source: mesh on the input image, batch ``B`` or 1.
        target: mesh on the output image, same grid, batch ``B`` or 1.
        mode: ``"bilinear"`` or ``"nearest"`` (``F.grid_sample``'s).
        padding_mode: ``F.grid_sample``'s, for sample points that land outside the input.
        return_mask: also return the ``(B, 1, h', w')`` bool validity mask.

    Returns:
        ``(B, C, h', w')`` with ``(h', w') = target.size`` (and the mask).

    Raises:
        ShapeError: wrong image shape, mismatched grids or batches, or an image whose
            size differs from ``source.size``.

    Example:
        >>> img = torch.rand(1, 3, 32, 48)
        >>> warp_image(img, Mesh.rigid(32, 48, grid=(4, 4)), Mesh.rigid(32, 24, grid=(4, 4))).shape
        torch.Size([1, 3, 32, 24])
    """
    check_tensor(image, "image")
    check_shape(image, "image", ("B", "C", "H", "W"), "add a batch axis with image[None]")
    if not image.is_floating_point():
        raise TypeError(f"image must be a floating tensor, got {image.dtype}; use objectir.to_tensor(image)")
    _check_pair(source, target)
    if tuple(image.shape[-2:]) != source.size:
        raise ShapeError(
            f"image has size {tuple(image.shape[-2:])} but source mesh lives on {source.size}; "
            f"rescale the mesh with source.scale_to{tuple(image.shape[-2:])}"
        )
    if source.batch_size not in (1, image.shape[0]) or target.batch_size not in (1, image.shape[0]):
        raise ShapeError(
            f"image batch {image.shape[0]} does not match mesh batches "
            f"{source.batch_size}, {target.batch_size}"
        )
    source, target, b = _broadcast(source, target, image.shape[0])
    source, target = source.to(image.dtype), target.to(image.dtype)
    h2, w2 = target.size
    dev, dt = image.device, image.dtype
    grid, mask = _sampling_grid(source, target)
    out = F.grid_sample(image, grid, mode=mode, padding_mode=padding_mode, align_corners=False)
    if mask is not None:
        out = out * mask.unsqueeze(1).to(dt)
    if return_mask:
        m = mask if mask is not None else torch.ones(b, h2, w2, dtype=torch.bool, device=dev)
        return out, m.unsqueeze(1)
    return out


def _sampling_grid(source: Mesh, target: Mesh) -> tuple[Tensor, Tensor | None]:
    """The ``F.grid_sample`` grid ``(B, h', w', 2)`` of the warp and its validity mask
    (``None`` when the target covers every pixel: rigid, or boundary on the image border)."""
    (h, w), (u, v), b = source.size, target.grid, target.batch_size
    dt = target.dtype
    # src_H_tgt per quad, with the source's pixel -> grid_sample normalisation folded in
    norm = torch.tensor(
        [[2.0 / w, 0.0, -1.0], [0.0, 2.0 / h, -1.0], [0.0, 0.0, 1.0]], device=target.device, dtype=dt
    )
    if _axis_aligned(source) and _axis_aligned(target) and _covers_image(target):
        return _grid_axis_aligned(source, target), None
    hq = (norm @ quad_homographies(target, source).to(dt)).reshape(b, u, v, 9)
    if target.is_rigid():
        return _grid_rigid_target(hq, target), None
    idx = _assign_strips(target)  # (B, h2, w2) int32, or None where strips are not exact
    if idx is None:
        idx = assign_pixels(target, method="raster")
    covered = _covers_image(target)
    grid = _grid_per_pixel(hq.reshape(b * u * v, 9), idx, target.size, covered=covered)
    return grid, None if covered else idx >= 0


def _axis_aligned(mesh: Mesh) -> bool:
    """Whether every vertical grid line is vertical and every horizontal one horizontal."""
    v = mesh.vertices.detach()
    return bool((v[:, :, :, 0] == v[:, :1, :, 0]).all() and (v[:, :, :, 1] == v[:, :, :1, 1]).all())


def _axis_map(knots_t: Tensor, knots_s: Tensor, at: Tensor) -> Tensor:
    """Piecewise-linear map of ``at`` through ``knots_t -> knots_s`` (both ``(B, K+1)``)."""
    b, k1 = knots_t.shape
    q = at.expand(b, -1).contiguous()
    j = (torch.searchsorted(knots_t.detach().contiguous(), q, right=True) - 1).clamp(0, k1 - 2)
    t0, t1 = knots_t.gather(1, j), knots_t.gather(1, j + 1)
    s0, s1 = knots_s.gather(1, j), knots_s.gather(1, j + 1)
    return s0 + (q - t0) * (s1 - s0) / (t1 - t0)


def _grid_axis_aligned(source: Mesh, target: Mesh) -> Tensor:
    """Sampling grid of a warp between axis-aligned meshes: separable, one 1-D map per axis.

    Between axis-aligned quads the per-quad homography is an axis scaling, so each output
    column maps to one input column and each row to one row (exact, and differentiable in the
    vertices). Returns ``(B, h', w', 2)``.
    """
    (h, w), (h2, w2) = source.size, target.size
    sv, tv = source.vertices, target.vertices
    dev, dt = tv.device, tv.dtype
    xs = torch.arange(w2, device=dev, dtype=dt)[None] + 0.5
    ys = torch.arange(h2, device=dev, dtype=dt)[None] + 0.5
    gx = _axis_map(tv[:, 0, :, 0], sv[:, 0, :, 0], xs) * (2.0 / w) - 1  # (B, w')
    gy = _axis_map(tv[:, :, 0, 1], sv[:, :, 0, 1], ys) * (2.0 / h) - 1  # (B, h')
    b = gx.shape[0]
    return torch.stack([gx[:, None, :].expand(b, h2, w2), gy[:, :, None].expand(b, h2, w2)], -1)


def _grid_rigid_target(hq: Tensor, target: Mesh) -> Tensor:
    """Sampling grid for a rigid target: each quad row is a contiguous band of output rows,
    so the band's homographies are gathered once per column (``w'`` entries, not ``h' w'``)
    and broadcast down the band.

    ``hq``: ``(B, U, V, 9)`` normalised ``src_H_tgt``. Returns ``(B, h', w', 2)``.
    """
    b, u, v, _ = hq.shape
    h2, w2 = target.size
    dev, dt = hq.device, hq.dtype
    ys = torch.arange(h2, device=dev, dtype=dt) + 0.5
    xs = torch.arange(w2, device=dev, dtype=dt) + 0.5
    row, col = _pixel_quads(target)
    bounds = torch.searchsorted(row, torch.arange(u + 1, device=dev)).tolist()
    per_col = hq.view(b, u, v, 3, 3)[:, :, col]  # (B, U, w', 3, 3): rows (a, b, c) per column
    x = xs.view(1, w2, 1)
    grid = torch.empty(b, h2, w2, 2, device=dev, dtype=dt)
    for i in range(u):
        r0, r1 = bounds[i], bounds[i + 1]
        if r1 <= r0:
            continue
        hb = per_col[:, i]  # (B, w', 3, 3)
        ax_c = (hb[..., 0] * x + hb[..., 2]).unsqueeze(1)  # (B, 1, w', 3): a x + c per column
        y = ys[r0:r1].view(1, -1, 1, 1)
        num = torch.addcmul(ax_c, hb[..., 1].unsqueeze(1), y)  # (B, rows, w', 3) homogeneous
        grid[:, r0:r1] = num[..., :2] / num[..., 2:]
    return grid


def _grid_per_pixel(table: Tensor, idx: Tensor, size: tuple[int, int], *, covered: bool = False) -> Tensor:
    """Sampling grid from per-pixel quad indices ``idx (B, h', w')`` into ``table (B*K, 9)``.

    Each homography row ``(a, b, c)`` is evaluated as ``a x + (b y + c)``: the ``y`` terms are
    tabulated per quad and pixel row next to the ``x`` coefficients, so each pixel gathers one
    row of six numbers and finishes its three homogeneous coordinates with one multiply-add.
    ``covered``: every index is valid (no ``-1``), which skips a clamp.
    """
    b = idx.shape[0]
    h2, w2 = size
    k = table.shape[0] // b
    dev, dt = table.device, table.dtype
    ys = torch.arange(h2, device=dev, dtype=dt) + 0.5
    hv = table.view(b * k, 1, 3, 3)
    row_terms = hv[..., 1] * ys.view(1, h2, 1) + hv[..., 2]  # (B*K, h', 3)
    x_coefs = hv[..., 0].expand(-1, h2, -1)  # (B*K, h', 3)
    rows = torch.cat([x_coefs, row_terms], -1).reshape(b * k * h2, 6)
    lookup = (idx if covered else idx.clamp(min=0)).to(torch.int32) * h2
    lookup += torch.arange(h2, device=dev, dtype=torch.int32).view(1, h2, 1)
    if b > 1:
        lookup += (torch.arange(b, device=dev, dtype=torch.int32) * (k * h2)).view(b, 1, 1)
    e = F.embedding(lookup, rows)  # (B, h', w', 6)
    x = (torch.arange(w2, device=dev, dtype=dt) + 0.5).view(1, 1, w2, 1)
    num = torch.addcmul(e[..., 3:], e[..., :3], x)  # (B, h', w', 3) homogeneous source coordinates
    return num[..., :2] / num[..., 2:]


def _points_batch(points: Tensor, name: str) -> tuple[Tensor, bool]:
    check_tensor(points, name)
    if points.ndim == 2:
        points, squeeze = points[None], True
    else:
        squeeze = False
    check_shape(points, name, ("B", "N", 2), "pass (N, 2) or (B, N, 2) (x, y) pixels")
    check_finite(points, name)
    return points, squeeze


@overload
def map_points(
    points: Tensor, source: Mesh, target: Mesh, *, return_valid: Literal[False] = ...
) -> Tensor: ...
@overload
def map_points(
    points: Tensor, source: Mesh, target: Mesh, *, return_valid: Literal[True]
) -> tuple[Tensor, Tensor]: ...
@overload
def map_points(
    points: Tensor, source: Mesh, target: Mesh, *, return_valid: bool
) -> Tensor | tuple[Tensor, Tensor]: ...
def map_points(
    points: Tensor, source: Mesh, target: Mesh, *, return_valid: bool = False
) -> Tensor | tuple[Tensor, Tensor]:
    """Map ``(x, y)`` points from the source image to the target image.

    Each point is mapped by the homography of the source quad that contains it. Points
    covered by no source quad are extrapolated with the quad whose centre is nearest and
    reported ``False`` in the optional validity output.

    Args:
        points: ``(N, 2)`` or ``(B, N, 2)`` ``(x, y)`` pixels of ``source``'s image.
        source: mesh on the source image.
        target: mesh on the target image (same grid).
        return_valid: also return the ``(B, N)`` (or ``(N,)``) bool mask of located points.

    Returns:
        Points of the same shape in the target image's pixels (``(B, N, 2)`` for ``(N, 2)``
        points when the meshes have batch ``B > 1``).

    Example:
        >>> s, t = Mesh.rigid(10, 10, grid=(2, 2)), Mesh.rigid(10, 5, grid=(2, 2))
        >>> map_points(torch.tensor([[4.0, 3.0]]), s, t).tolist()
        [[2.0, 3.0]]
    """
    pts, squeeze = _points_batch(points, "points")
    _check_pair(source, target)
    source, target, b = _broadcast(source, target, pts.shape[0])
    pts = pts.expand(b, -1, -1)
    dt = torch.promote_types(pts.dtype, source.dtype)
    pts = pts.to(dt)
    u, v = source.grid
    idx = locate_points(pts, source)
    valid = idx >= 0
    if not bool(valid.all()):
        centres = source.quads().detach().mean(dim=-2).reshape(b, 1, u * v, 2)
        nearest = (pts.detach()[:, :, None] - centres).square().sum(-1).argmin(-1)
        idx = torch.where(valid, idx, nearest)
    tgt_H_src = quad_homographies(source.to(dt), target.to(dt)).reshape(b, u * v, 9)
    hmat = torch.gather(tgt_H_src, 1, idx.unsqueeze(-1).expand(-1, -1, 9))
    px, py = _apply_h(hmat, pts[..., 0], pts[..., 1])
    out = torch.stack([px, py], dim=-1)
    if squeeze and b == 1:
        out, valid = out[0], valid[0]
    return (out, valid) if return_valid else out


def _box_boundary(boxes: Tensor, samples: int, source: Mesh) -> Tensor:
    """``(B, N, P, 2)`` points along each box's boundary: ``samples`` per side, plus the
    crossings of each side with the grid lines of ``source`` when it is rigid (where a
    mapped side can bend), so the mapped bounding box is exact for rigid sources.

    Each crossing is taken ``1e-3`` px on either side of the grid line: the homographies of
    two adjacent quads agree at their shared vertices but can slide apart along the
    edge between them, so the mapped side can jump there and both ends of the jump count."""
    x1, y1, x2, y2 = boxes.unbind(-1)
    t = torch.linspace(0, 1, samples + 1, device=boxes.device, dtype=boxes.dtype)
    if source.is_rigid():
        (h, w), (u, v) = source.size, source.grid
        gx = torch.arange(1, v, device=boxes.device, dtype=boxes.dtype) * (w / v)
        gy = torch.arange(1, u, device=boxes.device, dtype=boxes.dtype) * (h / u)
        gx = torch.cat([gx - 1e-3, gx + 1e-3])
        gy = torch.cat([gy - 1e-3, gy + 1e-3])
        # parameters of the crossings, clamped (crossings outside the side collapse onto a corner)
        tx = ((gx - x1[..., None]) / (x2 - x1).clamp(min=1e-9)[..., None]).clamp(0, 1)
        ty = ((gy - y1[..., None]) / (y2 - y1).clamp(min=1e-9)[..., None]).clamp(0, 1)
    else:
        tx = ty = boxes.new_zeros((*boxes.shape[:-1], 0))
    tt = t.expand((*boxes.shape[:-1], -1))
    txa = torch.cat([tt, tx], -1)
    tya = torch.cat([tt, ty], -1)
    xs = x1[..., None] + txa * (x2 - x1)[..., None]
    ys = y1[..., None] + tya * (y2 - y1)[..., None]
    top = torch.stack([xs, y1[..., None].expand_as(xs)], -1)
    bottom = torch.stack([xs, y2[..., None].expand_as(xs)], -1)
    left = torch.stack([x1[..., None].expand_as(ys), ys], -1)
    right = torch.stack([x2[..., None].expand_as(ys), ys], -1)
    return torch.cat([top, bottom, left, right], dim=-2)


def map_boxes(boxes: Tensor, source: Mesh, target: Mesh, *, samples: int = 32, clip: bool = True) -> Tensor:
    """Map ``[x1, y1, x2, y2]`` boxes to the bounding box of their mapped boundary.

    The boundary is sampled densely (``samples`` points per side, plus the crossings with
    a rigid source's grid lines, which makes the result exact for rigid sources since a
    homography maps segments to segments), mapped with :func:`map_points`, and
    enclosed. Differentiable with respect to both meshes.

    Args:
        boxes: ``(N, 4)`` or ``(B, N, 4)`` pixels of the source image.
        source: mesh on the source image.
        target: mesh on the target image.
        samples: points per box side.
        clip: clip the result to the target image ``[0, w'] x [0, h']``; a box mapped
            entirely outside then has zero width or height (it vanished).

    Returns:
        Boxes of the same shape in the target image's pixels (``(B, N, 4)`` for ``(N, 4)``
        boxes when the meshes have batch ``B > 1``).

    Example:
        >>> s, t = Mesh.rigid(10, 10, grid=(2, 2)), Mesh.rigid(10, 5, grid=(2, 2))
        >>> map_boxes(torch.tensor([[2.0, 2.0, 6.0, 8.0]]), s, t).tolist()
        [[1.0, 2.0, 3.0, 8.0]]
    """
    check_tensor(boxes, "boxes")
    squeeze = boxes.ndim == 2
    bx = boxes[None] if squeeze else boxes
    check_shape(bx, "boxes", ("B", "N", 4), "pass (N, 4) or (B, N, 4) [x1, y1, x2, y2] boxes")
    check_finite(bx, "boxes")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    b, n = bx.shape[0], bx.shape[1]
    if n == 0:
        return boxes.clone()
    dt = torch.promote_types(bx.dtype, torch.float32)
    pts = _box_boundary(bx.to(dt), samples, source)  # (B, N, P, 2)
    p = pts.shape[2]
    mapped = map_points(pts.reshape(b, n * p, 2), source, target).reshape(-1, n, p, 2)
    lo = mapped.amin(dim=2)
    hi = mapped.amax(dim=2)
    out = torch.cat([lo, hi], dim=-1)
    if clip:
        h2, w2 = target.size
        lim = out.new_tensor([w2, h2, w2, h2])
        out = torch.minimum(out.clamp(min=0), lim)
    return out[0] if squeeze and out.shape[0] == 1 else out


class Warper(nn.Module):
    """Module form of :func:`warp_image`, with :meth:`map_points` and :meth:`map_boxes`.

    Args:
        mode: interpolation, ``"bilinear"`` or ``"nearest"``.
        padding_mode: ``F.grid_sample``'s padding for samples outside the input.

    Example:
        >>> img = torch.rand(1, 3, 32, 48)
        >>> Warper()(img, Mesh.rigid(32, 48, grid=(4, 4)), Mesh.rigid(32, 24, grid=(4, 4))).shape
        torch.Size([1, 3, 32, 24])
    """

    def __init__(self, mode: str = "bilinear", padding_mode: str = "border") -> None:
        super().__init__()
        if mode not in ("bilinear", "nearest"):
            raise ValueError(f"mode must be 'bilinear' or 'nearest', got {mode!r}")
        if padding_mode not in ("zeros", "border", "reflection"):
            raise ValueError(f"padding_mode must be 'zeros', 'border' or 'reflection', got {padding_mode!r}")
        self.mode = mode
        self.padding_mode = padding_mode

    @overload
    def forward(
        self, image: Tensor, source: Mesh, target: Mesh, return_mask: Literal[False] = ...
    ) -> Tensor: ...
    @overload
    def forward(
        self, image: Tensor, source: Mesh, target: Mesh, return_mask: Literal[True]
    ) -> tuple[Tensor, Tensor]: ...
    @overload
    def forward(
        self, image: Tensor, source: Mesh, target: Mesh, return_mask: bool
    ) -> Tensor | tuple[Tensor, Tensor]: ...
    def forward(
        self, image: Tensor, source: Mesh, target: Mesh, return_mask: bool = False
    ) -> Tensor | tuple[Tensor, Tensor]:
        return warp_image(
            image, source, target, mode=self.mode, padding_mode=self.padding_mode, return_mask=return_mask
        )

    def map_points(self, points: Tensor, source: Mesh, target: Mesh) -> Tensor:
        """See :func:`map_points`."""
        return map_points(points, source, target)

    def map_boxes(self, boxes: Tensor, source: Mesh, target: Mesh, samples: int = 32) -> Tensor:
        """See :func:`map_boxes`."""
        return map_boxes(boxes, source, target, samples=samples)

    def extra_repr(self) -> str:
        return f"mode={self.mode!r}, padding_mode={self.padding_mode!r}"
