"""The training objective of Object-IR (paper Sec. 3.2): object, geometric and boundary losses.

``L_total = lambda_o * l_o + lambda_g * l_g + lambda_b * l_b`` (Eq. 1), with

- :func:`object_loss` ``l_o`` (Eq. 2): each object of the output, zero-padded, should equal the
  input object uniformly rescaled;
- :func:`geometric_loss` ``l_g`` (Eq. 3-4): mesh edges inside objects should follow one uniform
  scale ``s``, with the edge weights ``beta`` of Eq. 5 from :func:`edge_weights`;
- :func:`boundary_loss` ``l_b`` (Eq. 6-7): the deformed output mesh should stay a rectangle.

Each has a module face (:class:`ObjectLoss`, :class:`GeometricLoss`, :class:`BoundaryLoss`) that
stores the options and calls the function, and :class:`ObjectIRLoss` combines the three.

Beside the paper's losses, :func:`axis_loss` (:class:`AxisLoss`) is the objective that blind
raters preferred and ``retarget()``'s default follows: the axis that changes less keeps its scale
(rows keep their height in a width change) and grid lines stay straight. :func:`fold_loss`
(:class:`FoldLoss`) penalises folded or flattened quads. The paper needs none (its network's
smooth output rarely folds, and the retargeter repairs folds afterwards), but a mesh optimised
directly, vertex by vertex, can fold: add ``lambda_f * fold_loss(mesh_out)`` to the objective
when you optimise meshes yourself (the per-image solver uses a barrier of the same form
internally).

Convention:
    - images ``(B, C, H, W)`` floating in [0, 1]; an image of size ``(h, w)`` spans
      ``[0, w] x [0, h]`` and pixel ``(i, j)`` has centre ``(j + 0.5, i + 0.5)``;
    - boxes ``[x1, y1, x2, y2]`` in those continuous pixel coordinates, batched as a padded
      ``(B, N, 4)`` tensor with a ``(B, N)`` bool mask ``valid`` (``None``: all valid). Padded
      entries are ignored whatever they hold (NaN included); ``N`` may be 0 and images may hold
      different numbers of valid boxes;
    - meshes: :class:`objectir.Mesh`, vertices ``(B, U+1, V+1, 2)`` ``(x, y)`` pixels of the image
      the mesh lives on. ``mesh_in`` is the rigid mesh ``M_I`` of the input image, ``mesh_out`` the
      deformed mesh ``M_f`` predicted on the output (target) image;
    - every loss is differentiable with respect to the mesh vertices (and the images);
    - the losses are written for reduction (the output is the input warped from the rigid
      ``mesh_in`` onto the deformed ``mesh_out``). For enlargement the paper trains nothing new:
      the network's reduction mesh is applied inversely (see ``docs/conventions.md``), so the same
      objective is evaluated on that reduction pair.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ._checks import (
    ShapeError,
    check_box_batch,
    check_choice,
    check_finite,
    check_image,
    check_positive,
    check_shape,
    check_tensor,
)
from .mesh import Mesh, signed_quad_areas
from .warp import map_boxes, warp_image

__all__ = [
    "AxisLoss",
    "BoundaryLoss",
    "FoldLoss",
    "GeometricLoss",
    "ObjectIRLoss",
    "ObjectLoss",
    "axis_loss",
    "boundary_loss",
    "edge_weights",
    "fold_loss",
    "geometric_loss",
    "object_loss",
]

# Smoothing of the Euclidean norm in geometric_loss, in squared pixels: ||d|| is computed as
# |d|^2 / sqrt(|d|^2 + eps): exactly 0 at d = 0, smooth there, and |d| to within about 3e-6 px elsewhere.
_NORM_EPS = 1e-10
# Floor on output box widths and heights in object_loss (pixels), so a vanished box gives no NaN.
_MIN_EXTENT = 1e-6
_BETA_MODES = ("fraction", "midpoint", "all")
_MESH_REDUCTIONS = ("sum", "mean", "none")
_OBJECT_REDUCTIONS = ("mean", "sum", "none")


# ---------------------------------------------------------------------------- input checks
def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int >= {minimum}, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value}")
    return value


def _check_mesh_pair(mesh_in: Any, mesh_out: Any) -> None:
    """Both are meshes (:func:`_check_mesh`) on the same grid."""
    _check_mesh(mesh_in, "mesh_in")
    _check_mesh(mesh_out, "mesh_out")
    if mesh_in.grid != mesh_out.grid:
        raise ShapeError(
            f"mesh_in and mesh_out must have the same grid, got {mesh_in.grid} and {mesh_out.grid}; "
            "build both with the same grid=(U, V)"
        )


def _check_mesh(mesh: Any, name: str) -> Mesh:
    if not isinstance(mesh, Mesh):
        raise TypeError(
            f"{name} must be an objectir.Mesh, got {type(mesh).__name__}; build one with Mesh.rigid"
        )
    return mesh


def _check_valid(obj: Any, boxes: Tensor, name: str = "valid") -> Tensor:
    if obj is None:
        return torch.ones(boxes.shape[:2], dtype=torch.bool, device=boxes.device)
    valid = check_tensor(obj, name)
    if valid.dtype != torch.bool:
        raise TypeError(f"{name} must be a bool tensor, got {valid.dtype}; use {name}.bool()")
    if tuple(valid.shape) != tuple(boxes.shape[:2]):
        raise ShapeError(
            f"{name} must have shape (B, N) = {tuple(boxes.shape[:2])} to match the boxes, "
            f"got {tuple(valid.shape)}"
        )
    return valid.to(boxes.device)


def _sanitize(boxes: Tensor, valid: Tensor) -> Tensor:
    """Replace padded entries by the unit box ``[0, 0, 1, 1]`` so they cannot produce NaN."""
    dummy = boxes.new_tensor([0.0, 0.0, 1.0, 1.0])
    return torch.where(valid[..., None], boxes, dummy)


# ---------------------------------------------------------------------------- object loss
def _sample(image: Tensor, xs: Tensor, ys: Tensor) -> Tensor:
    """Bilinear samples of ``image (B, C, H, W)`` on per-object grids -> ``(B, C, N, S, S)``.

    ``xs (B, N, S)`` and ``ys (B, N, S)`` are pixel coordinates; sample ``[.., n, a, b]`` is at
    ``(xs[n, b], ys[n, a])``. Outside the image the border pixel is repeated.
    """
    b, c, h, w = image.shape
    n, s = xs.shape[1], xs.shape[2]
    gx = (xs * (2.0 / w) - 1.0)[:, :, None, :].expand(b, n, s, s)
    gy = (ys * (2.0 / h) - 1.0)[:, :, :, None].expand(b, n, s, s)
    grid = torch.stack([gx, gy], dim=-1).reshape(b, n * s, s, 2)
    out = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out.view(b, c, n, s, s)


def object_loss(
    input_image: Tensor,
    output_image: Tensor,
    boxes_in: Tensor,
    boxes_out: Tensor,
    valid: Tensor | None = None,
    *,
    samples: int = 32,
    reduction: str = "mean",
) -> Tensor:
    """Object loss ``l_o`` (Eq. 2): MSE between ``D(O^I_i)`` and ``P(O^J_i)``, averaged over objects.

    ``D`` downsamples the input object by a uniform scale and ``P`` zero-pads the output object so
    that both have one size. The paper leaves the scale and the common size open; we chose, for
    object ``i`` with input box size ``(w, h)`` and output box size ``(w', h')``:

    - the area-matching uniform scale ``s_i = sqrt(w' h' / (w h))``;
    - ``D(O^I_i)``: the input box resampled to ``(s_i h, s_i w)`` output pixels; ``P(O^J_i)``: the
      output box crop ``(h', w')``; both top-left aligned on a canvas of
      ``(max(s_i h, h'), max(s_i w, w'))`` output pixels and zero outside their own extent;
    - the canvas is read at a fixed ``samples x samples`` grid of points ``c`` (cell centres,
      ``c_x = (k + 0.5) / samples * canvas_w``), bilinearly (``F.grid_sample``,
      ``align_corners=False``, border padding) from the input image at ``(x1 + c_x / s_i,
      y1 + c_y / s_i)`` and from the output image at ``(x1' + c_x, y1' + c_y)``;
    - the MSE is the mean over channels and canvas points.

    So the loss is zero when the output object is exactly the input object uniformly scaled (by
    any factor) and placed at the output box, and positive when it is squashed, stretched or
    sheared. The extents are hard masks; the gradient reaches ``output_image`` through the samples
    and ``boxes_out`` through the sample positions (box corner, canvas size and ``s_i``). A valid
    object whose output box has (near) zero width or height has nothing left to compare and
    contributes about 0; :func:`geometric_loss` is what penalises vanishing.

    Convention:
        ``boxes_in`` are pixels of ``input_image``, ``boxes_out`` pixels of ``output_image``
        (normally ``map_boxes(boxes_in, mesh_in, mesh_out)``); row ``n`` of both is the same object.

    Args:
        input_image: ``(B, C, H, W)`` the input image ``I``.
        output_image: ``(B, C, H', W')`` the retargeted image ``J``.
        boxes_in: ``(B, N, 4)`` object boxes in ``I``; valid ones need ``x2 > x1`` and ``y2 > y1``.
        boxes_out: ``(B, N, 4)`` the same objects' boxes in ``J``.
        valid: ``(B, N)`` bool, which rows are real objects (``None``: all).
        samples: canvas points per axis (``samples ** 2`` per object).
        reduction: ``"mean"`` (Eq. 2: per image the mean over its valid objects, 0 for an image
            without any, then the mean over the batch), ``"sum"`` (per image the sum over objects,
            then the batch mean) or ``"none"`` (the ``(B, N)`` per-object MSE, 0 at padded rows).

    Returns:
        A scalar tensor, or ``(B, N)`` for ``reduction="none"``.

    Raises:
        ShapeError: wrong shapes, or batch / channel / box counts that do not match.
        TypeError: non-tensor or non-floating inputs, ``valid`` not bool.
        ValueError: non-finite valid boxes, degenerate valid input boxes, bad ``samples`` or
            ``reduction``.

    Example:
        >>> img = torch.rand(1, 3, 16, 16)
        >>> box = torch.tensor([[[2.0, 2.0, 10.0, 12.0]]])
        >>> object_loss(img, img, box, box).item()
        0.0
        >>> squash = torch.nn.functional.interpolate(img, size=(16, 8), mode="bilinear")
        >>> bool(object_loss(img, squash, box, box * torch.tensor([0.5, 1, 0.5, 1])) > 0)
        True
    """
    check_image(input_image, "input_image")
    check_image(output_image, "output_image")
    b, c = input_image.shape[:2]
    if tuple(output_image.shape[:2]) != (b, c):
        raise ShapeError(
            f"output_image must have the batch and channels of input_image {(b, c)}, "
            f"got {tuple(output_image.shape[:2])}"
        )
    check_box_batch(boxes_in, "boxes_in", b)
    check_box_batch(boxes_out, "boxes_out", b)
    if boxes_out.shape[1] != boxes_in.shape[1]:
        raise ShapeError(
            f"boxes_out must hold one box per box of boxes_in ({boxes_in.shape[1]}), "
            f"got {boxes_out.shape[1]}; "
            "map them with objectir.map_boxes(boxes_in, mesh_in, mesh_out)"
        )
    valid = _check_valid(valid, boxes_in)
    samples = _check_int(samples, "samples", 1)
    reduction = check_choice(reduction, _OBJECT_REDUCTIONS, "reduction")

    dt = torch.promote_types(input_image.dtype, output_image.dtype)
    n = boxes_in.shape[1]
    if n == 0:
        per = output_image.new_zeros((b, 0), dtype=dt)
        return per if reduction == "none" else per.sum()
    bi = _sanitize(boxes_in.to(dt), valid)
    bo = _sanitize(boxes_out.to(dt), valid)
    check_finite(bi, "boxes_in")
    check_finite(bo, "boxes_out")
    w = bi[..., 2] - bi[..., 0]
    h = bi[..., 3] - bi[..., 1]
    if bool(((w <= 0) | (h <= 0)).any()):
        raise ValueError(
            "boxes_in must have x2 > x1 and y2 > y1 for every valid box; drop degenerate boxes or mark them "
            "False in valid"
        )
    wo = (bo[..., 2] - bo[..., 0]).clamp(min=_MIN_EXTENT)
    ho = (bo[..., 3] - bo[..., 1]).clamp(min=_MIN_EXTENT)
    s = torch.sqrt(wo * ho / (w * h))  # (B, N) uniform scale of D
    dw, dh = s * w, s * h  # extent of D(O^I) in output pixels
    cw, ch = torch.maximum(dw, wo), torch.maximum(dh, ho)  # canvas
    t = (torch.arange(samples, device=bi.device, dtype=dt) + 0.5) / samples
    cx = cw[..., None] * t  # (B, N, S)
    cy = ch[..., None] * t
    d = _sample(input_image.to(dt), bi[..., 0:1] + cx / s[..., None], bi[..., 1:2] + cy / s[..., None])
    p = _sample(output_image.to(dt), bo[..., 0:1] + cx, bo[..., 1:2] + cy)
    d_in = (cy < dh[..., None])[..., :, None] & (cx < dw[..., None])[..., None, :]  # (B, N, S, S)
    p_in = (cy < ho[..., None])[..., :, None] & (cx < wo[..., None])[..., None, :]
    diff = d * d_in[:, None].to(dt) - p * p_in[:, None].to(dt)
    per = diff.square().mean(dim=(1, 3, 4)) * valid.to(dt)  # (B, N)
    if reduction == "none":
        return per
    total = per.sum(dim=1)
    if reduction == "mean":
        total = total / valid.sum(dim=1).clamp(min=1).to(dt)
    return total.mean()


# ---------------------------------------------------------------------------- edge weights
def _edge_points(mesh: Mesh, t: Tensor) -> tuple[Tensor, Tensor]:
    """Points at parameters ``t (T,)`` along every edge: ``(B, U+1, V, T, 2)`` and ``(B, U, V+1, T, 2)``."""
    v = mesh.vertices
    tt = t[:, None]
    pu = v[:, :, :-1, None] + tt * mesh.horizontal_edges()[..., None, :]
    pv = v[:, :-1, :, None] + tt * mesh.vertical_edges()[..., None, :]
    return pu, pv


def _in_boxes(points: Tensor, boxes: Tensor) -> Tensor:
    """``(B, ..., N)``: whether ``points (B, ..., 2)`` lie in each closed box of ``boxes (B, N, 4)``."""
    b = points.shape[0]
    shape = points.shape[:-1]
    p = points.reshape(b, -1, 1, 2)
    x, y = p[..., 0], p[..., 1]
    x1, y1, x2, y2 = (boxes[:, None, :, k] for k in range(4))
    inside = (x >= x1) & (x <= x2) & (y >= y1) & (y <= y2)
    return inside.reshape(*shape, boxes.shape[1])


def _in_union(points: Tensor, boxes: Tensor, valid: Tensor) -> Tensor:
    """Whether ``points (B, ..., 2)`` lie in the union of the closed valid ``boxes (B, N, 4)``."""
    b = points.shape[0]
    inside = _in_boxes(points, boxes).reshape(b, -1, boxes.shape[1]) & valid[:, None, :]
    return inside.any(dim=-1).reshape(points.shape[:-1])


def _sample_map(importance: Tensor, points: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinear samples of ``importance (B, 1, H, W)`` at ``points (B, ..., 2)`` (pixels of ``size``)."""
    h, w = size
    b = points.shape[0]
    grid = points.reshape(b, -1, 1, 2) / points.new_tensor([w, h]) * 2 - 1
    out = F.grid_sample(importance, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out.reshape(points.shape[:-1])


def edge_weights(
    boxes: Tensor | None,
    valid: Tensor | None,
    mesh_in: Mesh,
    *,
    mode: str = "fraction",
    samples: int = 8,
    importance: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Edge weights ``beta_u, beta_v`` of Eq. 5 on the input mesh: how much each edge lies in objects.

    Eq. 5 sets ``beta = 1`` for an edge of ``M_I`` inside the union of the object boxes, 0 else.
    Boxes are closed rectangles ``[x1, x2] x [y1, y2]`` (an edge on a box side is inside). Modes:

    - ``"all"`` (paper-strict): 1 iff all ``samples`` points evenly spaced along the edge, both
      end points included, lie in the union (exact for the union of boxes when ``samples`` is
      large enough that no gap falls between two points);
    - ``"midpoint"``: 1 iff the edge's midpoint lies in the union (``samples`` is unused);
    - ``"fraction"`` (default, our choice): the fraction of ``samples`` points at the centres of
      ``samples`` equal pieces of the edge that lie in the union, i.e. about the fraction of the
      edge's length inside objects. This soft ``beta`` lets objects smaller than a cell (which
      contain no whole edge, so ``"all"`` ignores them) still weigh, in proportion to how much
      of the edges crossing them they cover. An object that no grid line crosses still gets no
      weight in any mode.

    ``importance``, an optional soft ``(B, 1, H', W')`` map in [0, 1] over the input image (any
    resolution; it is sampled in the image's normalised coordinates), gives each edge the mean
    importance at the ``samples`` piece centres along it; with boxes as well, ``beta`` is the
    elementwise maximum of both. ``beta`` is differentiable with respect to ``importance`` only.

    Convention:
        ``mesh_in`` is the (normally rigid) mesh ``M_I`` on the input image; ``boxes`` are pixels of
        that image. Horizontal edge ``[b, i, j]`` joins vertices ``[i, j]`` and ``[i, j+1]``,
        vertical edge ``[b, i, j]`` joins ``[i, j]`` and ``[i+1, j]`` (as ``Mesh.horizontal_edges``).

    Args:
        boxes: ``(B, N, 4)`` object boxes, or ``None`` to use ``importance`` alone.
        valid: ``(B, N)`` bool mask of real boxes (``None``: all).
        mesh_in: the input mesh, batch ``B`` or 1.
        mode: ``"fraction"``, ``"midpoint"`` or ``"all"``.
        samples: points per edge (``>= 2`` for ``"all"``).
        importance: optional ``(B, 1, H', W')`` (or batch 1) map in [0, 1].

    Returns:
        ``(beta_u, beta_v)``: ``(B, U+1, V)`` and ``(B, U, V+1)`` in [0, 1], in the mesh's dtype.

    Raises:
        ShapeError: wrong shapes or batches.
        TypeError: wrong types.
        ValueError: neither boxes nor importance, non-finite valid boxes, importance outside
            [0, 1], bad ``mode`` or ``samples``.

    Example:
        >>> mesh = Mesh.rigid(8, 8, grid=(2, 2))
        >>> bu, bv = edge_weights(torch.tensor([[[0.0, 0.0, 2.0, 4.0]]]), None, mesh)
        >>> bu[0].tolist()
        [[0.5, 0.0], [0.5, 0.0], [0.0, 0.0]]
        >>> edge_weights(torch.tensor([[[0.0, 0.0, 4.0, 4.0]]]), None, mesh, mode="all")[1][0].tolist()
        [[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]]
    """
    _check_mesh(mesh_in, "mesh_in")
    mode = check_choice(mode, _BETA_MODES, "mode")
    samples = _check_int(samples, "samples", 2 if mode == "all" else 1)
    if boxes is None and importance is None:
        raise ValueError(
            "edge_weights needs boxes or importance; pass boxes of shape (B, 0, 4) for no objects"
        )
    dt, dev = mesh_in.dtype, mesh_in.device
    batches = [mesh_in.batch_size]
    if boxes is not None:
        check_box_batch(boxes, "boxes")
        valid_t = _check_valid(valid, boxes)
        batches.append(boxes.shape[0])
    elif valid is not None:
        raise ValueError("valid was given without boxes; pass the boxes it refers to or valid=None")
    if importance is not None:
        check_image(importance, "importance")
        if importance.shape[1] != 1:
            raise ShapeError(
                f"importance must have shape (B, 1, H, W), got {tuple(importance.shape)}; keep one channel"
            )
        check_finite(importance, "importance")
        if bool((importance < 0).any() | (importance > 1).any()):
            raise ValueError("importance must lie in [0, 1]; normalise it (e.g. divide by its maximum)")
        batches.append(importance.shape[0])
    b = max(batches)
    if any(n not in (1, b) for n in batches):
        raise ShapeError(f"mesh_in, boxes and importance have batches {batches}; they must match or be 1")
    mesh = mesh_in.expand(b) if mesh_in.batch_size != b else mesh_in
    u, v = mesh.grid

    centres = (torch.arange(samples, device=dev, dtype=dt) + 0.5) / samples
    beta_u = mesh.vertices.new_zeros(b, u + 1, v)
    beta_v = mesh.vertices.new_zeros(b, u, v + 1)
    if boxes is not None and boxes.shape[1] > 0:
        bx = _sanitize(boxes.to(device=dev, dtype=dt), valid_t.to(dev)).expand(b, -1, -1)
        check_finite(bx, "boxes")
        vt = valid_t.to(dev).expand(b, -1)
        if mode == "all":
            t = torch.linspace(0, 1, samples, device=dev, dtype=dt)
        elif mode == "midpoint":
            t = torch.full((1,), 0.5, device=dev, dtype=dt)
        else:
            t = centres
        pu, pv = _edge_points(mesh.detach(), t)
        iu, iv = _in_union(pu, bx, vt), _in_union(pv, bx, vt)
        if mode == "all":
            beta_u, beta_v = iu.all(dim=-1).to(dt), iv.all(dim=-1).to(dt)
        else:
            beta_u, beta_v = iu.to(dt).mean(dim=-1), iv.to(dt).mean(dim=-1)
    if importance is not None:
        imp = importance.to(device=dev, dtype=dt).expand(b, -1, -1, -1)
        pu, pv = _edge_points(mesh.detach(), centres)
        beta_u = torch.maximum(beta_u, _sample_map(imp, pu, mesh.size).mean(dim=-1))
        beta_v = torch.maximum(beta_v, _sample_map(imp, pv, mesh.size).mean(dim=-1))
    return beta_u, beta_v


# ---------------------------------------------------------------------------- geometric loss
def _smooth_norm(d: Tensor) -> Tensor:
    """``|d|^2 / sqrt(|d|^2 + eps)`` over the last axis: exactly 0 at 0, smooth everywhere."""
    sq = d.square().sum(dim=-1)
    return sq / (sq + _NORM_EPS).sqrt()


def _scale_tensor(
    scale: float | Tensor | None, mesh_in: Mesh, mesh_out: Mesh, b: int, dt: torch.dtype
) -> Tensor:
    dev = mesh_out.device
    if scale is None:
        (h, w), (h2, w2) = mesh_in.size, mesh_out.size
        return torch.full((b,), ((w2 * h2) / (w * h)) ** 0.5, device=dev, dtype=dt)
    if isinstance(scale, Tensor):
        if scale.ndim > 1 or (scale.ndim == 1 and scale.shape[0] not in (1, b)):
            raise ShapeError(
                f"scale must be a float, a 0-d tensor or a ({b},) tensor, got shape {tuple(scale.shape)}"
            )
        check_finite(scale, "scale")
        if bool((scale <= 0).any()):
            raise ValueError(
                "scale must be > 0 (the paper's s; None gives the adaptive sqrt of the area ratio)"
            )
        return scale.to(device=dev, dtype=dt).reshape(-1).expand(b)
    return torch.full((b,), check_positive(scale, "scale"), device=dev, dtype=dt)


def geometric_loss(
    mesh_in: Mesh,
    mesh_out: Mesh,
    beta_u: Tensor,
    beta_v: Tensor,
    *,
    scale: float | Tensor | None = None,
    reduction: str = "sum",
) -> Tensor:
    """Geometric loss ``l_g`` (Eq. 3): weighted distance of the output edges from one uniform scaling.

    ``l_g = sum_u beta_u ||s e_u - e'_u|| + sum_v beta_v ||s e_v - e'_v||`` where ``e`` are the edges
    of the input mesh ``M_I`` (pixels of the input image), ``e'`` the same edges of the deformed
    output mesh ``M_f`` (pixels of the output image) and ``beta`` the weights of Eq. 5 (see
    :func:`edge_weights`). It is zero when every weighted edge is the input edge scaled by ``s``,
    whatever the translation. The norm ``||d||`` is computed as ``|d|^2 / sqrt(|d|^2 + eps)``
    with ``eps = 1e-10`` px^2 so that it is differentiable at ``d = 0`` (quadratic below about
    ``1e-5`` px, with a gradient bounded by 1.1) and still exactly 0 there; it differs from ``|d|``
    by at most about ``3e-6`` px and, for ``|d| >= 1`` px, by a relative ``eps / (2 |d|^2)``.

    Convention:
        ``mesh_in`` lives on the input image ``(h, w)`` (normally rigid), ``mesh_out`` on the output
        image ``(h', w')``; both have the grid ``(U, V)``.

    Args:
        mesh_in: the input mesh ``M_I``, batch ``B`` or 1.
        mesh_out: the deformed output mesh ``M_f``, batch ``B`` or 1.
        beta_u: ``(B, U+1, V)`` weights of the horizontal edges (batch 1 broadcasts).
        beta_v: ``(B, U, V+1)`` weights of the vertical edges.
        scale: ``s``. ``None`` (default) is the adaptive Eq. 4,
            ``s = sqrt(W(J) H(J) / (W(I) H(I)))`` from ``mesh_out.size`` and ``mesh_in.size``; a
            float or a ``(B,)`` tensor fixes it (the paper's ablation uses fixed values).
        reduction: ``"sum"`` (Eq. 3 per image, then the mean over the batch), ``"mean"`` (per image
            divided by the sum of its weights, 0 when they are all 0, then the batch mean) or
            ``"none"`` (the ``(B,)`` per-image sums of Eq. 3).

    Returns:
        A scalar tensor, or ``(B,)`` for ``reduction="none"``.

    Raises:
        ShapeError: grids, batches or weight shapes that do not match.
        TypeError: wrong types.
        ValueError: ``scale`` not > 0, non-finite weights, bad ``reduction``.

    Example:
        >>> m_in = Mesh.rigid(16, 16, grid=(2, 2))
        >>> beta_u, beta_v = torch.ones(1, 3, 2), torch.ones(1, 2, 3)
        >>> round(geometric_loss(m_in, Mesh.rigid(16, 4, grid=(2, 2)), beta_u, beta_v, scale=0.5).item(), 3)
        36.0
        >>> geometric_loss(m_in, Mesh(m_in.vertices * 0.5, (8, 8)), beta_u, beta_v).item()
        0.0
    """
    _check_mesh_pair(mesh_in, mesh_out)
    reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")
    u, v = mesh_in.grid
    check_tensor(beta_u, "beta_u")
    check_tensor(beta_v, "beta_v")
    check_shape(beta_u, "beta_u", ("B", u + 1, v), "compute it with edge_weights(boxes, valid, mesh_in)")
    check_shape(beta_v, "beta_v", ("B", u, v + 1), "compute it with edge_weights(boxes, valid, mesh_in)")
    check_finite(beta_u, "beta_u")
    check_finite(beta_v, "beta_v")
    batches = [mesh_in.batch_size, mesh_out.batch_size, beta_u.shape[0], beta_v.shape[0]]
    b = max(batches)
    if any(n not in (1, b) for n in batches):
        raise ShapeError(
            f"mesh_in, mesh_out, beta_u and beta_v have batches {batches}; they must match or be 1"
        )
    dt = torch.promote_types(mesh_in.dtype, mesh_out.dtype)
    s = _scale_tensor(scale, mesh_in, mesh_out, b, dt).view(b, 1, 1, 1)
    vin, vout = mesh_in.vertices.to(dt), mesh_out.vertices.to(dt)
    eu = vin[:, :, 1:] - vin[:, :, :-1]
    ev = vin[:, 1:] - vin[:, :-1]
    eu2 = vout[:, :, 1:] - vout[:, :, :-1]
    ev2 = vout[:, 1:] - vout[:, :-1]
    bu = beta_u.to(device=vout.device, dtype=dt).expand(b, -1, -1)
    bv = beta_v.to(device=vout.device, dtype=dt).expand(b, -1, -1)
    per = (bu * _smooth_norm(s * eu - eu2)).sum(dim=(1, 2)) + (bv * _smooth_norm(s * ev - ev2)).sum(
        dim=(1, 2)
    )
    per = per.expand(b)
    if reduction == "none":
        return per
    if reduction == "mean":
        weight = bu.sum(dim=(1, 2)) + bv.sum(dim=(1, 2))
        per = per / torch.where(weight > 0, weight, torch.ones_like(weight))
    return per.mean()


# ---------------------------------------------------------------------------- boundary loss
def boundary_loss(mesh_out: Mesh, *, reduction: str = "sum") -> Tensor:
    """Boundary loss ``l_b`` (Eq. 6-7): keep the deformed output mesh a rectangle.

    With ``f = mesh_out.motion()`` the displacement of each vertex from the rigid mesh ``M_J`` of
    the output size ``(H(J), W(J))``, the vertices of the top and bottom rows (the horizontal
    boundary) pay ``|f_y| + relu(|f_x| - d_u)`` and those of the left and right columns (the
    vertical boundary) pay ``|f_x| + relu(|f_y| - d_v)``, with ``d_u = W(J) / (2V)`` and
    ``d_v = H(J) / (2U)`` (Eq. 7): a boundary vertex must stay on its side and may slide along it
    by at most half a cell for free. The four corners belong to a row and a column and pay both.

    The paper writes the loss for width reduction only and notes (footnote) that it carries over
    to height resizing; this formula is symmetric in the two axes and is measured from the rigid
    mesh of the output size, so the same code covers width, height and two-axis resizing.

    Convention:
        ``mesh_out`` is the deformed mesh on the output image of size ``mesh_out.size``.

    Args:
        mesh_out: the deformed output mesh ``M_f``.
        reduction: ``"sum"`` (Eq. 6 per image, then the mean over the batch), ``"mean"`` (per image
            divided by the number of terms ``2 (U+1) + 2 (V+1)``, then the batch mean) or ``"none"``
            (the ``(B,)`` per-image sums).

    Returns:
        A scalar tensor, or ``(B,)`` for ``reduction="none"``.

    Raises:
        TypeError: ``mesh_out`` not a ``Mesh``.
        ValueError: bad ``reduction``.

    Example:
        >>> m = Mesh.rigid(16, 8, grid=(2, 2))
        >>> boundary_loss(m).item()
        0.0
        >>> motion = torch.zeros(1, 3, 3, 2)
        >>> motion[0, 0, 1] = torch.tensor([3.0, 1.0])  # top-middle vertex: 1 px off, 3 px along (d_u = 2)
        >>> boundary_loss(m.deform(motion)).item()
        2.0
    """
    _check_mesh(mesh_out, "mesh_out")
    reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")
    f = mesh_out.motion()
    h, w = mesh_out.size
    u, v = mesh_out.grid
    d_u, d_v = w / (2 * v), h / (2 * u)
    rows = torch.cat([f[:, 0], f[:, -1]], dim=1)  # (B, 2 (V+1), 2): horizontal boundary
    cols = torch.cat([f[:, :, 0], f[:, :, -1]], dim=1)  # (B, 2 (U+1), 2): vertical boundary
    term_h = rows[..., 1].abs() + F.relu(rows[..., 0].abs() - d_u)
    term_v = cols[..., 0].abs() + F.relu(cols[..., 1].abs() - d_v)
    per = term_h.sum(dim=1) + term_v.sum(dim=1)
    if reduction == "none":
        return per
    if reduction == "mean":
        per = per / (2 * (u + 1) + 2 * (v + 1))
    return per.mean()


# ---------------------------------------------------------------------------- axis loss
def axis_loss(mesh_in: Mesh, mesh_out: Mesh, *, straight: float = 1.0, reduction: str = "sum") -> Tensor:
    """Axis-aligned loss (not in the paper): keep the kept axis, keep grid lines straight.

    The objective of ``retarget()``'s default (:mod:`objectir.axis`), as a loss on a mesh pair.
    Blind raters rejected meshes that shrink an object and fill the freed height by stretching
    the sky or road vertically; the paper's losses allow exactly that. Two terms, per image:

    - *kept axis*: along an axis whose length does not change (the height, for a width
      change), every mesh edge pays ``log(l_out / l_in) ** 2``, ``l`` its length along that
      axis: rows keep their height (columns their width in a height change). A two-axis change
      keeps neither axis, and only the straight lines count;
    - *straight lines*: every grid line pays the variance of its vertices' cross coordinate (x
      along a vertical line, y along a horizontal one), in output cells squared, times
      ``straight``.

    Both are 0 for plain scaling and for any axis-aligned mesh (per-column widths and per-row
    heights, as :func:`objectir.axis.solve_axis_mesh` makes) that keeps the kept axis.

    Convention:
        ``mesh_in`` on the input image, ``mesh_out`` on the output image, same grid; for an
        enlargement pass the reduction pair, as for the paper's losses.

    Args:
        mesh_in: the input mesh (rigid for a reduction), batch ``B`` or 1.
        mesh_out: the output mesh, batch ``B`` or 1.
        straight: weight of the straight-line term (a number >= 0).
        reduction: ``"sum"`` (per image the sum of its terms, then the batch mean), ``"mean"``
            (each term divided by its count, then the batch mean) or ``"none"`` (the ``(B,)``
            per-image sums).

    Returns:
        A scalar tensor, or ``(B,)`` for ``reduction="none"``.

    Raises:
        TypeError: a mesh that is not a ``Mesh``.
        ShapeError: meshes of different grids, or batches that do not match and are not 1.
        ValueError: a negative ``straight``, bad ``reduction``.

    Example:
        >>> src, tgt = Mesh.rigid(32, 32, (4, 4)), Mesh.rigid(32, 16, (4, 4))
        >>> axis_loss(src, tgt).item()  # plain scaling to half the width
        0.0
        >>> motion = torch.zeros(1, 5, 5, 2)
        >>> motion[0, 1:4, 2, 1] = 4.0  # the middle column's inner vertices move down half a cell
        >>> round(axis_loss(src, tgt.deform(motion)).item(), 3)
        0.765
    """
    _check_mesh_pair(mesh_in, mesh_out)
    batches = [mesh_in.batch_size, mesh_out.batch_size]
    b = max(batches)
    if any(n not in (1, b) for n in batches):
        raise ShapeError(f"mesh_in and mesh_out have batches {batches}; they must match or be 1")
    straight = float(straight)
    if not straight >= 0:
        raise ValueError(f"straight must be a number >= 0, got {straight}")
    reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")
    (h, w), (h2, w2) = mesh_in.size, mesh_out.size
    u, v = mesh_in.grid
    dt = torch.promote_types(mesh_in.dtype, mesh_out.dtype)
    p, q = mesh_in.expand(b).vertices.to(dt), mesh_out.expand(b).vertices.to(dt)
    terms = []
    if h2 == h:  # vertical edges keep their length
        d_in, d_out = p[:, 1:, :, 1] - p[:, :-1, :, 1], q[:, 1:, :, 1] - q[:, :-1, :, 1]
        terms.append((d_out.clamp(min=1e-6) / d_in.clamp(min=1e-6)).log().square().flatten(1))
    if w2 == w:  # horizontal edges keep their length
        d_in, d_out = p[:, :, 1:, 0] - p[:, :, :-1, 0], q[:, :, 1:, 0] - q[:, :, :-1, 0]
        terms.append((d_out.clamp(min=1e-6) / d_in.clamp(min=1e-6)).log().square().flatten(1))
    kept = torch.cat(terms, 1) if terms else p.new_zeros(p.shape[0], 1)
    cw, ch = w2 / v, h2 / u
    lines_x = q[..., 0].var(dim=1, unbiased=False) / cw**2  # (B, V+1): each vertical line
    lines_y = q[..., 1].var(dim=2, unbiased=False) / ch**2  # (B, U+1): each horizontal line
    lines = torch.cat([lines_x, lines_y], 1)
    if reduction == "mean":
        per = kept.mean(1) + straight * lines.mean(1)
    else:
        per = kept.sum(1) + straight * lines.sum(1)
    return per if reduction == "none" else per.mean()


# ---------------------------------------------------------------------------- fold penalty
def fold_loss(mesh: Mesh, *, min_area: float = 0.05, reduction: str = "sum") -> Tensor:
    """Fold penalty (not in the paper): every quad of ``mesh`` should stay convex and unflipped.

    Each quad has four corner triangles ``(p[k-1], p[k], p[k+1])`` (:meth:`objectir.Mesh.signed_areas`).
    With ``a`` the signed area of one, relative to the same triangle of the rigid mesh of
    ``mesh.size`` (so ``a = 1`` on a rigid or uniformly scaled mesh), the triangle pays
    ``relu(min_area - a) ** 2``. The loss is therefore exactly 0 when every corner triangle keeps
    at least ``min_area`` of its rigid area (a fold-free mesh whose quads are not flattened below
    ``min_area``), and positive as soon as a quad folds (``a <= 0``: flipped, self-intersecting or
    with a reflex corner, what :meth:`objectir.Mesh.folded` reports) or flattens below
    ``min_area``. The squared hinge has a continuous gradient, which pushes the offending
    vertices back apart. ``min_area`` means what it means in :func:`objectir.repair_folds` and
    ``SolverConfig.min_area``.

    Use it when you optimise meshes yourself (gradient descent on vertices, or a network trained
    without the paper's smoothness), e.g. ``loss = ObjectIRLoss()(...)["total"] + 10 * fold_loss(m)``.

    Convention:
        ``mesh`` is any :class:`objectir.Mesh` (normally the deformed output mesh ``M_f``); areas
        are measured in its own pixels.

    Args:
        mesh: the mesh, batch ``B``.
        min_area: the smallest corner-triangle area that costs nothing, as a fraction of the rigid
            one (a number > 0; default 0.05).
        reduction: ``"sum"`` (per image the sum over its ``4 U V`` corner triangles, then the batch
            mean), ``"mean"`` (per image divided by ``4 U V``, then the batch mean) or ``"none"``
            (the ``(B,)`` per-image sums).

    Returns:
        A scalar tensor, or ``(B,)`` for ``reduction="none"``.

    Raises:
        TypeError: ``mesh`` not a ``Mesh``, ``min_area`` not a number.
        ValueError: ``min_area`` not finite and > 0, bad ``reduction``.

    Example:
        >>> m = Mesh.rigid(8, 8, grid=(2, 2))
        >>> fold_loss(m).item()
        0.0
        >>> motion = torch.zeros(1, 3, 3, 2)
        >>> motion[0, 1, 1, 0] = 6.0  # the centre vertex pushed past its right neighbour
        >>> folded = m.deform(motion)
        >>> folded.folded().item(), bool(fold_loss(folded) > 0)
        (True, True)
    """
    _check_mesh(mesh, "mesh")
    min_area = check_positive(min_area, "min_area")
    reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")
    (h, w), (u, v) = mesh.size, mesh.grid
    ref = (h / u) * (w / v)  # twice a rigid corner triangle, as signed_quad_areas measures it
    rel = signed_quad_areas(mesh.quads()) / ref  # (B, U, V, 4)
    per = F.relu(min_area - rel).square().sum(dim=(1, 2, 3))
    if reduction == "none":
        return per
    if reduction == "mean":
        per = per / (4 * u * v)
    return per.mean()


# ---------------------------------------------------------------------------- modules
class ObjectLoss(nn.Module):
    """Module face of :func:`object_loss` (Eq. 2); stores ``samples`` and ``reduction``.

    Args:
        samples: canvas points per axis.
        reduction: ``"mean"``, ``"sum"`` or ``"none"``.

    Example:
        >>> img = torch.rand(1, 3, 16, 16)
        >>> box = torch.tensor([[[2.0, 2.0, 10.0, 12.0]]])
        >>> ObjectLoss(samples=8)(img, img, box, box).item()
        0.0
    """

    def __init__(self, samples: int = 32, reduction: str = "mean") -> None:
        super().__init__()
        self.samples = _check_int(samples, "samples", 1)
        self.reduction = check_choice(reduction, _OBJECT_REDUCTIONS, "reduction")

    def forward(
        self,
        input_image: Tensor,
        output_image: Tensor,
        boxes_in: Tensor,
        boxes_out: Tensor,
        valid: Tensor | None = None,
    ) -> Tensor:
        return object_loss(
            input_image,
            output_image,
            boxes_in,
            boxes_out,
            valid,
            samples=self.samples,
            reduction=self.reduction,
        )

    def extra_repr(self) -> str:
        return f"samples={self.samples}, reduction={self.reduction!r}"


class GeometricLoss(nn.Module):
    """Module face of :func:`geometric_loss` (Eq. 3-4); stores ``scale`` and ``reduction``.

    Args:
        scale: ``None`` (adaptive Eq. 4), a float, or a ``(B,)`` tensor.
        reduction: ``"sum"``, ``"mean"`` or ``"none"``.

    Example:
        >>> m_in = Mesh.rigid(16, 16, grid=(2, 2))
        >>> beta_u, beta_v = torch.ones(1, 3, 2), torch.ones(1, 2, 3)
        >>> GeometricLoss()(m_in, Mesh.rigid(8, 8, grid=(2, 2)), beta_u, beta_v).item()
        0.0
    """

    def __init__(self, scale: float | Tensor | None = None, reduction: str = "sum") -> None:
        super().__init__()
        self.scale: float | Tensor | None
        if isinstance(scale, Tensor):  # a buffer, so it follows .to()
            self.register_buffer("scale", scale, persistent=False)
        else:
            self.scale = None if scale is None else check_positive(scale, "scale")
        self.reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")

    def forward(self, mesh_in: Mesh, mesh_out: Mesh, beta_u: Tensor, beta_v: Tensor) -> Tensor:
        return geometric_loss(mesh_in, mesh_out, beta_u, beta_v, scale=self.scale, reduction=self.reduction)

    def extra_repr(self) -> str:
        return f"scale={self.scale!r}, reduction={self.reduction!r}"


class BoundaryLoss(nn.Module):
    """Module face of :func:`boundary_loss` (Eq. 6-7); stores ``reduction``.

    Args:
        reduction: ``"sum"``, ``"mean"`` or ``"none"``.

    Example:
        >>> BoundaryLoss()(Mesh.rigid(16, 8, grid=(4, 4))).item()
        0.0
    """

    def __init__(self, reduction: str = "sum") -> None:
        super().__init__()
        self.reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")

    def forward(self, mesh_out: Mesh) -> Tensor:
        return boundary_loss(mesh_out, reduction=self.reduction)

    def extra_repr(self) -> str:
        return f"reduction={self.reduction!r}"


class AxisLoss(nn.Module):
    """Module face of :func:`axis_loss` (not in the paper); stores ``straight`` and ``reduction``.

    Args:
        straight: weight of the straight-line term.
        reduction: ``"sum"``, ``"mean"`` or ``"none"``.

    Example:
        >>> AxisLoss()(Mesh.rigid(16, 16, grid=(4, 4)), Mesh.rigid(16, 8, grid=(4, 4))).item()
        0.0
    """

    def __init__(self, straight: float = 1.0, reduction: str = "sum") -> None:
        super().__init__()
        straight = float(straight)
        if not straight >= 0:
            raise ValueError(f"straight must be a number >= 0, got {straight}")
        self.straight = straight
        self.reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")

    def forward(self, mesh_in: Mesh, mesh_out: Mesh) -> Tensor:
        return axis_loss(mesh_in, mesh_out, straight=self.straight, reduction=self.reduction)

    def extra_repr(self) -> str:
        return f"straight={self.straight}, reduction={self.reduction!r}"


class FoldLoss(nn.Module):
    """Module face of :func:`fold_loss` (not in the paper); stores ``min_area`` and ``reduction``.

    Args:
        min_area: the smallest corner-triangle area that costs nothing, as a fraction of the rigid one.
        reduction: ``"sum"``, ``"mean"`` or ``"none"``.

    Example:
        >>> FoldLoss()(Mesh.rigid(16, 8, grid=(4, 4))).item()
        0.0
    """

    def __init__(self, min_area: float = 0.05, reduction: str = "sum") -> None:
        super().__init__()
        self.min_area = check_positive(min_area, "min_area")
        self.reduction = check_choice(reduction, _MESH_REDUCTIONS, "reduction")

    def forward(self, mesh: Mesh) -> Tensor:
        return fold_loss(mesh, min_area=self.min_area, reduction=self.reduction)

    def extra_repr(self) -> str:
        return f"min_area={self.min_area}, reduction={self.reduction!r}"


class ObjectIRLoss(nn.Module):
    """The full objective of Eq. 1: ``lambda_o l_o + lambda_g l_g + lambda_b l_b``.

    ``forward`` warps ``image`` from the rigid ``mesh_in`` onto the deformed ``mesh_out``
    (:func:`objectir.warp_image`, or ``warper``), maps the boxes with
    :func:`objectir.map_boxes` ``(boxes, mesh_in, mesh_out)``, computes the edge weights with
    :func:`edge_weights` on ``mesh_in`` and combines :func:`object_loss` (``reduction="mean"``),
    :func:`geometric_loss` and :func:`boundary_loss` (both ``reduction="sum"``, as in the paper).
    The defaults are the paper's weights (1, 0.1, 0.01).

    This is the reduction case the paper trains on. For enlargement the paper applies the
    reduction mesh inversely; score such a result with the same objective on that reduction pair
    (rigid ``mesh_in`` on the input, deformed ``mesh_out`` on the reduced size).

    Args:
        lambda_o: weight of the object loss.
        lambda_g: weight of the geometric loss.
        lambda_b: weight of the boundary loss.
        scale: ``s`` of the geometric loss (``None``: adaptive Eq. 4).
        beta_mode: :func:`edge_weights` mode.
        samples: :func:`object_loss` canvas points per axis.

    Example:
        >>> img = torch.rand(2, 3, 32, 32)
        >>> boxes = torch.tensor([[[4.0, 4.0, 20.0, 28.0]], [[0.0, 0.0, 0.0, 0.0]]])
        >>> valid = torch.tensor([[True], [False]])
        >>> m_in, m_out = Mesh.rigid(32, 32, grid=(4, 4)), Mesh.rigid(32, 16, grid=(4, 4), batch=2)
        >>> out = ObjectIRLoss()(img, boxes, valid, m_in, m_out)
        >>> sorted(out), bool(out["geometric"] > 0), out["boundary"].item()
        (['boundary', 'geometric', 'object', 'total'], True, 0.0)
    """

    def __init__(
        self,
        lambda_o: float = 1.0,
        lambda_g: float = 0.1,
        lambda_b: float = 0.01,
        scale: float | Tensor | None = None,
        beta_mode: str = "fraction",
        samples: int = 32,
    ) -> None:
        super().__init__()
        for name, value in (("lambda_o", lambda_o), ("lambda_g", lambda_g), ("lambda_b", lambda_b)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{name} must be a number >= 0, got {value!r}")
        self.lambda_o, self.lambda_g, self.lambda_b = float(lambda_o), float(lambda_g), float(lambda_b)
        self.scale: float | Tensor | None
        if isinstance(scale, Tensor):  # a buffer, so it follows .to()
            self.register_buffer("scale", scale, persistent=False)
        else:
            self.scale = None if scale is None else check_positive(scale, "scale")
        self.beta_mode = check_choice(beta_mode, _BETA_MODES, "beta_mode")
        self.samples = _check_int(samples, "samples", 1)

    def forward(
        self,
        image: Tensor,
        boxes: Tensor,
        valid: Tensor | None,
        mesh_in: Mesh,
        mesh_out: Mesh,
        *,
        warper: Callable[[Tensor, Mesh, Mesh], Tensor] | None = None,
        importance: Tensor | None = None,
    ) -> dict[str, Tensor]:
        """Compute the three losses and their weighted sum.

        Args:
            image: ``(B, C, H, W)`` input image ``I`` on ``mesh_in.size``.
            boxes: ``(B, N, 4)`` object boxes in ``I``.
            valid: ``(B, N)`` bool mask (``None``: all valid).
            mesh_in: the rigid input mesh ``M_I``, batch ``B`` or 1.
            mesh_out: the deformed output mesh ``M_f``, batch ``B`` or 1.
            warper: a callable ``(image, source, target) -> output`` such as
                :class:`objectir.Warper`; default :func:`objectir.warp_image`.
            importance: optional ``(B, 1, H', W')`` map in [0, 1] for :func:`edge_weights`.

        Returns:
            ``{"total", "object", "geometric", "boundary"}``, each a scalar tensor (batch mean).
        """
        check_image(image, "image")
        _check_mesh(mesh_in, "mesh_in")
        _check_mesh(mesh_out, "mesh_out")
        check_box_batch(boxes, "boxes", image.shape[0])
        valid_t = _check_valid(valid, boxes)
        output = (
            warper(image, mesh_in, mesh_out) if warper is not None else warp_image(image, mesh_in, mesh_out)
        )
        if not isinstance(output, Tensor):
            raise TypeError(
                f"warper must return the warped image as a Tensor, got {type(output).__name__}; "
                "do not ask it for a mask"
            )
        clean = _sanitize(boxes, valid_t)
        boxes_out = map_boxes(clean, mesh_in, mesh_out) if boxes.shape[1] > 0 else clean
        beta_u, beta_v = edge_weights(boxes, valid_t, mesh_in, mode=self.beta_mode, importance=importance)
        l_o = object_loss(image, output, clean, boxes_out, valid_t, samples=self.samples)
        l_g = geometric_loss(mesh_in, mesh_out, beta_u, beta_v, scale=self.scale)
        l_b = boundary_loss(mesh_out)
        return {"total": self.weighted(l_o, l_g, l_b), "object": l_o, "geometric": l_g, "boundary": l_b}

    def weighted(self, l_o: Tensor, l_g: Tensor, l_b: Tensor) -> Tensor:
        """The weighted sum ``lambda_o l_o + lambda_g l_g + lambda_b l_b`` of the three losses (Eq. 1)."""
        return self.lambda_o * l_o + self.lambda_g * l_g + self.lambda_b * l_b

    def extra_repr(self) -> str:
        return (
            f"lambda_o={self.lambda_o}, lambda_g={self.lambda_g}, lambda_b={self.lambda_b}, "
            f"scale={self.scale!r}, beta_mode={self.beta_mode!r}, samples={self.samples}"
        )
