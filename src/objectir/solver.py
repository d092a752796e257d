"""Per-image mesh solver: Object-IR's objective optimised directly, no training needed.

The solver finds the free mesh of one image in two stages:

1. **Initialisation by least squares** (closed form, a few milliseconds). The
   geometric loss of Object-IR asks every mesh edge inside an object to become ``s``
   times its input edge; background edges are free in the paper (the network supplies
   the smoothness). Here background edges are pulled, with a small weight, towards
   plain scaling, grid lines towards staying straight, and the boundary vertices are
   held on the output rectangle. With axis-aligned targets the energy separates into
   two small linear systems (x and y), solved exactly.
2. **Refinement** with Adam against :class:`objectir.losses.ObjectIRLoss` (object,
   geometric and boundary losses with the paper's weights) plus the background
   regulariser of stage 1 and a barrier that keeps every quad convex, at a working
   resolution (about 224 x 224 pixels of area, aspect kept), stopping early when the
   loss stops improving.

Reduction solves the deformed *target* mesh on the rigid input mesh. Enlargement
solves the paper's inverse deformation: the deformed *source* mesh on the input image
that maps onto the rigid output mesh (objects then keep a uniform scale ``s > 1``);
``β`` then comes from the boxes on the current source mesh.

The result is deterministic for a given input (fixed iteration order, no randomness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ._checks import check_choice, check_image
from .losses import _edge_points, _in_boxes, _sample_map, boundary_loss, object_loss
from .mesh import Mesh, _snap_boundary, signed_quad_areas, uses_inverse_deformation
from .warp import map_boxes, warp_image

__all__ = ["SolverConfig", "edge_coverage", "invert_mesh", "least_squares_mesh", "solve_mesh"]


@dataclass(frozen=True)
class SolverConfig:
    """Options of the per-image solver.

    Attributes:
        steps: maximum Adam refinement steps (0: least squares only).
        lr: Adam learning rate, in working-resolution pixels.
        tol: relative loss improvement under which refinement counts as converged.
        patience: steps without ``tol`` improvement before stopping.
        background: weight of the background pull towards plain scaling (objects weigh 1).
        straightness: weight keeping grid lines straight in the background (objects: 1).
        scale_prior: weight pulling each object's own scale towards the paper's ``s``.
        min_edge: shortest edge allowed, as a fraction of its plain-scaling length.
        lambda_o, lambda_b: the paper's object and boundary loss weights.
        lambda_r: weight of the stage-1 energy during refinement; it is the geometric term
            (Eq. 3 with per-object scales, squared norm), so it replaces the paper's ``λ_g``.
        min_area: smallest corner-triangle area kept, as a fraction of the rigid one.
        object_loss: include the object loss (needs one warp per step).
    """

    steps: int = 15
    lr: float = 0.02
    tol: float = 1e-4
    patience: int = 8
    background: float = 0.002
    straightness: float = 0.2
    scale_prior: float = 0.05
    min_edge: float = 0.15
    lambda_o: float = 1.0
    lambda_b: float = 0.01
    lambda_r: float = 1.0
    min_area: float = 0.1
    object_loss: bool = True


def edge_coverage(
    boxes: Tensor, mesh: Mesh, *, samples: int = 8, importance: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Per-object fraction of each edge of ``mesh`` (batch 1) inside each box.

    Column ``k`` is :func:`objectir.edge_weights`' ``"fraction"`` beta of box ``k`` alone (the same
    sample points and inside test), kept per object because stage 1 gives each object its own scale.

    Args:
        boxes: ``(N, 4)`` boxes in pixels of the mesh's image.
        mesh: batch-1 mesh (rigid or deformed).
        samples: points per edge (at segment midpoints).
        importance: optional ``(1, 1, H, W)`` map in [0, 1] on the same image; its mean
            along each edge is appended as one more "object" column.

    Returns:
        ``(cov_u (U+1, V, K), cov_v (U, V+1, K))`` in [0, 1], ``K = N`` (+1 with an
        importance map).

    Example:
        >>> cu, cv = edge_coverage(torch.tensor([[0.0, 0.0, 4.0, 8.0]]), Mesh.rigid(8, 8, grid=(2, 2)))
        >>> cu[..., 0].tolist()
        [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]
    """
    # the sample points and the inside test are edge_weights' ("fraction" mode), per object
    first = Mesh(mesh.vertices[:1].detach(), mesh.size)
    t = (torch.arange(samples, device=first.device, dtype=first.dtype) + 0.5) / samples
    hu, vv = _edge_points(first, t)  # (1, U+1, V, S, 2), (1, U, V+1, S, 2)

    def cover(p: Tensor) -> Tensor:
        cols = [_in_boxes(p, boxes.to(p)[None]).to(p.dtype).mean(-2)[0]]
        if importance is not None:
            h, w = importance.shape[-2:]
            cols.append(_sample_map(importance.to(p), p, (h, w))[0].mean(-1, keepdim=True))
        return torch.cat(cols, -1)

    return cover(hu), cover(vv)


def least_squares_mesh(
    cov_u: Tensor,
    cov_v: Tensor,
    size: tuple[int, int],
    edge_u: float,
    edge_v: float,
    scale: float,
    cfg: SolverConfig,
) -> tuple[Mesh, Tensor]:
    """Stage 1: the mesh on an image of ``size`` that keeps objects similar (uniformly scaled).

    Unknowns: the vertex coordinates and one scale ``σ_k`` per object. Least-squares
    residuals (``β`` = union coverage of an edge, ``a_k`` its normalised per-object
    coverage):

    - object edges: ``β (e' - e Σ_k a_k σ_k)`` along the edge (horizontal x, vertical y),
      i.e. Object-IR's geometric loss with the object's own uniform scale;
    - a prior ``σ_k ≈ s`` (the paper's adaptive scale), weighted by the object's edge mass;
    - background edges towards plain scaling (weight ``cfg.background``);
    - grid lines straight (``β + cfg.straightness``): horizontal edges keep ``dy = 0``,
      vertical edges ``dx = 0``;
    - boundary vertices on the rectangle (hard), and every edge at least
      ``cfg.min_edge`` of its plain length (an active set of hard inequalities), which
      keeps the mesh fold-free.

    Args:
        cov_u: ``(U+1, V, K)`` per-object coverage of horizontal edges.
        cov_v: ``(U, V+1, K)`` per-object coverage of vertical edges.
        size: ``(h, w)`` of the image the solved mesh lives on.
        edge_u, edge_v: horizontal and vertical edge lengths of the reference rigid mesh.
        scale: the prior object scale ``s``.
        cfg: weights.

    Returns:
        ``(mesh, sigma)``: the batch-1 mesh and the ``(K,)`` object scales.
    """
    h, w = size
    u, v = cov_v.shape[0], cov_u.shape[1]
    dev = cov_u.device
    f64 = torch.float64
    if cov_u.shape[-1] == 0:  # no objects: one dummy column of zeros
        cov_u = cov_u.new_zeros((*cov_u.shape[:-1], 1))
        cov_v = cov_v.new_zeros((*cov_v.shape[:-1], 1))
    k = cov_u.shape[-1]
    r, c = u + 1, v + 1
    n = r * c
    nz = 2 * n + k
    idx = torch.arange(n, device=dev).view(r, c)
    ha, hb = idx[:, :-1].reshape(-1), idx[:, 1:].reshape(-1)
    va, vb = idx[:-1, :].reshape(-1), idx[1:, :].reshape(-1)
    beta_u = cov_u.amax(-1).clamp(max=1).reshape(-1).to(f64)
    beta_v = cov_v.amax(-1).clamp(max=1).reshape(-1).to(f64)

    def diff(a: Tensor, b: Tensor, off: int) -> Tensor:
        m = a.numel()
        d = torch.zeros(m, nz, device=dev, dtype=f64)
        e = torch.arange(m, device=dev)
        d[e, off + b] = 1.0
        d[e, off + a] = -1.0
        return d

    dhx, dhy = diff(ha, hb, 0), diff(ha, hb, n)  # horizontal edges: dx, dy
    dvx, dvy = diff(va, vb, 0), diff(va, vb, n)  # vertical edges: dx, dy
    rows: list[Tensor] = []
    rhs: list[Tensor] = []

    def add(a: Tensor, b: Tensor, weight: Tensor) -> None:
        sw = weight.to(f64).sqrt()
        rows.append(a * sw[:, None])
        rhs.append(b.to(f64) * sw)

    # object edges: e' = e * sum_k a_k sigma_k
    for d, cov, elen, beta in ((dhx, cov_u, edge_u, beta_u), (dvy, cov_v, edge_v, beta_v)):
        cv = cov.reshape(-1, k).to(f64)
        a = cv / cv.sum(-1, keepdim=True).clamp(min=1e-9)
        obj = d.clone()
        obj[:, 2 * n :] -= elen * a
        add(obj, torch.zeros(d.shape[0], device=dev), beta)
    # background towards plain scaling, lines straight
    add(dhx, torch.full((dhx.shape[0],), w / v, device=dev), torch.full((dhx.shape[0],), cfg.background))
    add(dvy, torch.full((dvy.shape[0],), h / u, device=dev), torch.full((dvy.shape[0],), cfg.background))
    add(dhy, torch.zeros(dhy.shape[0], device=dev), beta_u + cfg.straightness)
    add(dvx, torch.zeros(dvx.shape[0], device=dev), beta_v + cfg.straightness)
    # prior on the object scales
    mass = cov_u.reshape(-1, k).sum(0).to(f64) + cov_v.reshape(-1, k).sum(0).to(f64)
    prior = torch.zeros(k, nz, device=dev, dtype=f64)
    prior[torch.arange(k, device=dev), 2 * n + torch.arange(k, device=dev)] = 1.0
    add(prior, torch.full((k,), scale, device=dev), cfg.scale_prior * mass.clamp(min=1e-3))
    a0, b0 = torch.cat(rows), torch.cat(rhs)

    fixed = torch.zeros(nz, dtype=torch.bool, device=dev)
    val = torch.zeros(nz, device=dev, dtype=f64)
    fixed[idx[:, 0]] = True
    fixed[idx[:, -1]] = True
    val[idx[:, -1]] = float(w)
    fixed[n + idx[0, :]] = True
    fixed[n + idx[-1, :]] = True
    val[n + idx[-1, :]] = float(h)
    free = ~fixed
    # inequalities dx >= min_edge * w / V (horizontal edges), dy >= min_edge * h / U (vertical)
    ineq = torch.cat([dhx, dvy])
    lower = torch.cat(
        [torch.full((dhx.shape[0],), cfg.min_edge * w / v), torch.full((dvy.shape[0],), cfg.min_edge * h / u)]
    ).to(device=dev, dtype=f64)
    active = torch.zeros(ineq.shape[0], dtype=torch.bool, device=dev)
    stiff = 1e4 * float(a0.abs().amax().clamp(min=1.0)) ** 2
    eye = 1e-9 * torch.eye(int(free.sum()), device=dev, dtype=f64)
    z = val
    for _ in range(8):
        a = torch.cat([a0, ineq[active] * stiff**0.5])
        b = torch.cat([b0, lower[active] * stiff**0.5])
        rhs_f = b - a[:, fixed] @ val[fixed]
        af = a[:, free]
        z = val.clone()
        z[free] = torch.linalg.solve(af.T @ af + eye, af.T @ rhs_f)
        new = ((ineq @ z) < lower * (1 - 1e-6)) & ~active
        if not bool(new.any()):
            break
        active |= new
    x = z[:n].view(r, c)
    y = z[n : 2 * n].view(r, c)
    verts = torch.stack([x, y], -1).unsqueeze(0).to(cov_u.dtype)
    return Mesh(verts, (h, w)), z[2 * n :].to(cov_u.dtype)


def _ls_energy(
    free: Mesh, cov_u: Tensor, cov_v: Tensor, sigma: Tensor, ref: Mesh, cfg: SolverConfig
) -> Tensor:
    """The stage-1 least-squares energy of ``free`` with the object scales ``sigma`` fixed,
    in squared pixels per edge (the refinement's regulariser)."""
    (h, w), (u, v) = free.size, free.grid
    he = free.horizontal_edges()[0]
    ve = free.vertical_edges()[0]
    eu = ref.size[1] / v
    ev = ref.size[0] / u

    def target(cov: Tensor) -> tuple[Tensor, Tensor]:
        if cov.shape[-1] == 0:
            return cov.new_zeros(cov.shape[:-1]), cov.new_zeros(cov.shape[:-1])
        beta = cov.amax(-1).clamp(max=1)
        a = cov / cov.sum(-1, keepdim=True).clamp(min=1e-9)
        return beta, (a * sigma.to(cov)).sum(-1)

    bu, su = target(cov_u)
    bv, sv = target(cov_v)
    e = (bu * (he[..., 0] - su * eu).square()).sum() + (bv * (ve[..., 1] - sv * ev).square()).sum()
    e = e + cfg.background * ((he[..., 0] - w / v).square().sum() + (ve[..., 1] - h / u).square().sum())
    e = (
        e
        + ((bu + cfg.straightness) * he[..., 1].square()).sum()
        + ((bv + cfg.straightness) * ve[..., 0].square()).sum()
    )
    return e / (he[..., 0].numel() + ve[..., 0].numel())


def _barrier(mesh: Mesh, ref_area: float, min_area: float) -> Tensor:
    areas = signed_quad_areas(mesh.quads())
    return torch.relu(min_area * ref_area - areas).square().sum() / max(ref_area, 1e-9)


def invert_mesh(forward: Mesh, source_size: tuple[int, int], *, min_area: float = 0.1) -> Mesh:
    """The paper's inverse deformation: the source mesh on an image of ``source_size``
    that the per-quad warp maps onto the rigid mesh of ``forward.size``.

    ``forward`` is the deformed target mesh of a warp from the rigid mesh of
    ``source_size``; each rigid output vertex is mapped back through it. Boundary
    vertices are snapped onto the rectangle and folds repaired.

    Example:
        >>> f = Mesh.rigid(8, 16, grid=(2, 2))
        >>> invert_mesh(f, (8, 8)).is_rigid()
        True
    """
    from .warp import map_points

    b = forward.batch_size
    u, v = forward.grid
    rigid_out = Mesh.rigid(*forward.size, forward.grid, batch=b, device=forward.device, dtype=forward.dtype)
    rigid_in = Mesh.rigid(*source_size, forward.grid, batch=b, device=forward.device, dtype=forward.dtype)
    pts = map_points(rigid_out.vertices.reshape(b, -1, 2), forward, rigid_in)
    return Mesh(pts.reshape(b, u + 1, v + 1, 2), source_size).finalized(min_area=min_area)


def solve_mesh(
    image: Tensor,
    boxes: Tensor,
    out_size: tuple[int, int],
    grid: tuple[int, int] = (8, 8),
    cfg: SolverConfig | None = None,
    *,
    importance: Tensor | None = None,
    enlargement: str = "inverse",
    init: Mesh | None = None,
) -> tuple[Mesh, Mesh, dict[str, object]]:
    """Solve the source and target meshes of one image at its own (working) resolution.

    Args:
        image: ``(1, C, h, w)`` image at working resolution, float in [0, 1].
        boxes: ``(N, 4)`` object boxes in its pixels (``N`` may be 0).
        out_size: ``(h', w')`` output size at working resolution.
        grid: ``(U, V)`` quads.
        cfg: solver options.
        importance: optional ``(1, 1, h, w)`` soft importance map in [0, 1].
        enlargement: when the output is larger (area) than the input: ``"inverse"`` (the
            paper's inverse deformation: a deformed source mesh mapped onto the rigid
            output mesh) or ``"forward"`` (a deformed target mesh, as for reduction).
        init: optional batch-1 starting mesh of the refinement on ``out_size`` (the free
            mesh: the deformed target mesh of the forward warp, also for an inverse
            enlargement), e.g. a network's prediction; ``None`` starts from the least-squares
            mesh. Stage 1 still runs (its object scales and energy regularise stage 2).

    Returns:
        ``(source, target, info)``: meshes on ``(h, w)`` and ``out_size``, constants (no
        gradient flows back to ``image``, ``boxes`` or ``init``). ``info`` holds
        ``steps`` (refinement steps run), ``loss`` (best refinement objective) and
        ``scales`` (the objects' uniform scales from stage 1).

    Example:
        >>> img = torch.rand(1, 3, 32, 48)
        >>> src, tgt, info = solve_mesh(img, torch.tensor([[8.0, 8.0, 24.0, 24.0]]), (32, 24), grid=(4, 4))
        >>> src.is_rigid(), tgt.size, bool(tgt.folded().any())
        (True, (32, 24), False)
    """
    image = check_image(image, "image")
    check_choice(enlargement, ("inverse", "forward"), "enlargement")
    cfg = cfg or SolverConfig()
    # the solver's meshes are constants of its inputs (an optimisation, not differentiated
    # through): detached, so the refinement's own backward passes never reach the caller's graph
    image, boxes = image.detach(), boxes.detach()
    importance = None if importance is None else importance.detach()
    h, w = image.shape[-2:]
    h2, w2 = out_size
    dt = torch.float64 if image.dtype == torch.float64 else torch.float32
    dev = image.device
    boxes = boxes.to(device=dev, dtype=dt).reshape(-1, 4)
    u, v = grid
    s = math.sqrt((h2 * w2) / (h * w))
    rigid_in = Mesh.rigid(h, w, grid, device=dev, dtype=dt)
    imp = importance.to(device=dev, dtype=dt) if importance is not None else None

    # stage 1: closed-form least squares for the deformed output mesh
    cov_u, cov_v = edge_coverage(boxes, rigid_in, importance=imp)
    free, sigma = least_squares_mesh(cov_u, cov_v, (h2, w2), w / v, h / u, s, cfg)
    free = Mesh(free.vertices, (h2, w2)).finalized(min_area=cfg.min_area)
    if init is not None:
        if (
            not isinstance(init, Mesh)
            or init.size != (h2, w2)
            or init.grid != tuple(grid)
            or init.batch_size != 1
        ):
            raise ValueError(
                f"init must be a batch-1 Mesh of size {(h2, w2)} and grid {tuple(grid)}, got "
                f"{init!r}; build it on the output size"
            )
        init_v = init.vertices.detach().to(device=dev, dtype=dt)
        free = Mesh(init_v, (h2, w2)).finalized(min_area=cfg.min_area)
    info: dict[str, object] = {"steps": 0, "loss": float("nan"), "scales": sigma.tolist()}

    # stage 2: Adam on Object-IR's objective + the stage-1 energy as regulariser
    if cfg.steps > 0 and boxes.shape[0] + (imp is not None) > 0:
        free = _refine(image.to(dt), boxes, rigid_in, free, cov_u, cov_v, sigma, cfg, info)

    free = free.detach()
    rigid_out = Mesh.rigid(h2, w2, grid, device=dev, dtype=dt)
    if uses_inverse_deformation((h, w), (h2, w2), enlargement):
        return invert_mesh(free, (h, w), min_area=cfg.min_area), rigid_out, info
    return rigid_in, free, info


class _Adam:
    """Adam on one tensor, the update of ``torch.optim.Adam`` (defaults, single-tensor path).

    Hand-written because constructing a ``torch.optim`` optimiser imports ``torch._dynamo``
    (about a second on a small CPU), which the solver's first call would otherwise pay.
    """

    def __init__(
        self, param: Tensor, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8
    ) -> None:
        self.param, self.lr, self.betas, self.eps = param, lr, betas, eps
        self.exp_avg = torch.zeros_like(param, memory_format=torch.preserve_format)
        self.exp_avg_sq = torch.zeros_like(param, memory_format=torch.preserve_format)
        self.t = 0

    @torch.no_grad()
    def step(self) -> None:
        grad = self.param.grad
        if grad is None:
            return
        b1, b2 = self.betas
        self.t += 1
        self.exp_avg.lerp_(grad, 1 - b1)
        self.exp_avg_sq.mul_(b2).addcmul_(grad, grad, value=1 - b2)
        step_size = self.lr / (1 - b1**self.t)
        denom = (self.exp_avg_sq.sqrt() / math.sqrt(1 - b2**self.t)).add_(self.eps)
        self.param.addcdiv_(self.exp_avg, denom, value=-step_size)


@torch.enable_grad()
def _refine(
    img: Tensor,
    boxes: Tensor,
    rigid_in: Mesh,
    free: Mesh,
    cov_u: Tensor,
    cov_v: Tensor,
    sigma: Tensor,
    cfg: SolverConfig,
    info: dict[str, object],
) -> Mesh:
    """Stage 2: Adam on the free (target) mesh, boundary kept exactly on the rectangle."""

    (h2, w2), (u, v) = free.size, free.grid
    ref_area = (h2 / u) * (w2 / v)  # signed_quad_areas of a rigid quad (twice a corner triangle)
    param = free.vertices.detach().clone().requires_grad_(True)
    adam = _Adam(param, cfg.lr)
    best, best_v, stall = math.inf, param.detach().clone(), 0
    valid = torch.ones(1, boxes.shape[0], dtype=torch.bool, device=img.device)
    sig = sigma.detach()
    for step in range(cfg.steps):
        param.grad = None
        cur = Mesh(param, (h2, w2))
        total = cfg.lambda_r * _ls_energy(cur, cov_u, cov_v, sig, rigid_in, cfg)
        total = total + cfg.lambda_b * boundary_loss(cur)
        if cfg.object_loss and cfg.lambda_o > 0 and boxes.shape[0] > 0:
            out = warp_image(img, rigid_in, cur)
            boxes_out = map_boxes(boxes[None], rigid_in, cur)
            total = total + cfg.lambda_o * object_loss(img, out, boxes[None], boxes_out, valid)
        total = total + 10.0 * _barrier(cur, ref_area, cfg.min_area)
        lv = float(total.detach())
        if lv < best * (1 - cfg.tol):
            best, best_v, stall = lv, param.detach().clone(), 0
        else:
            stall += 1
            if stall >= cfg.patience:
                break
        total.backward()
        adam.step()
        with torch.no_grad():  # keep the output rectangle exact
            param.copy_(_snap_boundary(param, (h2, w2)))
        info["steps"] = step + 1
    info["loss"] = best
    return Mesh(best_v, (h2, w2)).finalized(min_area=cfg.min_area)
