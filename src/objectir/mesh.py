"""The mesh: a grid of ``(U+1) x (V+1)`` vertices laid on an image.

Convention:
    - ``vertices``: ``(B, U+1, V+1, 2)`` ``(x, y)`` pixel positions on the image the mesh
      lives on, whose size is ``size = (h, w)``; the image spans ``[0, w] x [0, h]``.
    - ``U`` rows of quads along y, ``V`` columns along x; a rigid mesh has vertex
      ``[b, i, j]`` at ``(j * w / V, i * h / U)``.
    - quad ``[b, i, j]`` has corners top-left, top-right, bottom-right, bottom-left =
      vertices ``[i, j], [i, j+1], [i+1, j+1], [i+1, j]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from ._checks import ShapeError, check_finite, check_grid, check_size, check_tensor

__all__ = ["Mesh", "repair_folds", "signed_quad_areas", "uses_inverse_deformation"]


@dataclass(frozen=True, eq=False)
class Mesh:
    """Vertex positions of a ``U x V`` quad mesh on an image of size ``(h, w)``.

    A light, immutable container: every method returns a new ``Mesh``. Operations are
    differentiable with respect to ``vertices``.

    Convention:
        ``vertices`` is ``(B, U+1, V+1, 2)``, ``(x, y)`` pixels of the image of size
        ``size = (h, w)``; ``grid = (U, V)`` quads (rows, columns).

    Args:
        vertices: ``(B, U+1, V+1, 2)`` floating tensor.
        size: ``(h, w)`` of the image the mesh lives on.

    Raises:
        ShapeError: if ``vertices`` is not ``(B, U+1, V+1, 2)`` with ``U, V >= 1``.
        ValueError: if ``size`` is not two ints >= 1 or vertices are not finite.

    Example:
        >>> m = Mesh.rigid(32, 48, grid=(4, 4))
        >>> m.grid, m.size, tuple(m.vertices.shape)
        ((4, 4), (32, 48), (1, 5, 5, 2))
        >>> m.vertices[0, 1, 2].tolist()
        [24.0, 8.0]
    """

    vertices: Tensor
    size: tuple[int, int]

    def __post_init__(self) -> None:
        v = check_tensor(self.vertices, "vertices")
        if v.ndim != 4 or v.shape[-1] != 2 or v.shape[1] < 2 or v.shape[2] < 2:
            raise ShapeError(
                f"vertices must have shape (B, U+1, V+1, 2) with U, V >= 1, got {tuple(v.shape)}; "
                "build one with Mesh.rigid(h, w, grid=(U, V))"
            )
        if not v.is_floating_point():
            raise TypeError(f"vertices must be a floating tensor, got {v.dtype}; use vertices.float()")
        check_finite(v.detach(), "vertices")
        object.__setattr__(self, "size", check_size(self.size, "size"))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def rigid(
        cls,
        height: int,
        width: int,
        grid: tuple[int, int] | int = (8, 8),
        *,
        batch: int = 1,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
    ) -> Mesh:
        """A uniform mesh of ``grid = (U, V)`` quads covering an ``height x width`` image.

        Example:
            >>> Mesh.rigid(10, 20, grid=(2, 4)).vertices[0, :, :, 0][0].tolist()
            [0.0, 5.0, 10.0, 15.0, 20.0]
        """
        h, w = check_size((height, width), "(height, width)")
        u, v = check_grid(grid)
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ValueError(f"batch must be an int >= 1, got {batch!r}")
        dtype = dtype or torch.get_default_dtype()
        ys = torch.linspace(0, h, u + 1, device=device, dtype=dtype)
        xs = torch.linspace(0, w, v + 1, device=device, dtype=dtype)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        verts = torch.stack([gx, gy], dim=-1).unsqueeze(0).expand(batch, -1, -1, -1).contiguous()
        return cls(verts, (h, w))

    @classmethod
    def cat(cls, meshes: list[Mesh]) -> Mesh:
        """Concatenate meshes of the same size and grid along the batch axis."""
        if not meshes:
            raise ValueError("meshes must hold at least one Mesh")
        first = meshes[0]
        for k, m in enumerate(meshes):
            if m.size != first.size or m.grid != first.grid:
                raise ShapeError(
                    f"meshes[{k}] has size {m.size} and grid {m.grid}, expected {first.size} and "
                    f"{first.grid}; rescale with scale_to() first"
                )
        return cls(torch.cat([m.vertices for m in meshes], dim=0), first.size)

    # ------------------------------------------------------------------ properties
    @property
    def grid(self) -> tuple[int, int]:
        """``(U, V)``: rows and columns of quads."""
        return self.vertices.shape[1] - 1, self.vertices.shape[2] - 1

    @property
    def batch_size(self) -> int:
        return self.vertices.shape[0]

    @property
    def device(self) -> torch.device:
        return self.vertices.device

    @property
    def dtype(self) -> torch.dtype:
        return self.vertices.dtype

    def __len__(self) -> int:
        return self.batch_size

    def __getitem__(self, index: int | slice | Tensor) -> Mesh:
        """Select batch items; an int keeps the batch axis (``mesh[0]`` has batch 1)."""
        if isinstance(index, int):
            index = slice(index, index + 1 if index != -1 else None)
        return Mesh(self.vertices[index], self.size)

    def __repr__(self) -> str:
        return (
            f"Mesh(batch={self.batch_size}, grid={self.grid}, size={self.size}, "
            f"dtype={self.dtype}, device={self.device})"
        )

    # ------------------------------------------------------------------ transforms
    def to(self, *args: Any, **kwargs: Any) -> Mesh:
        """Move/cast the vertices like ``Tensor.to``."""
        return Mesh(self.vertices.to(*args, **kwargs), self.size)

    def detach(self) -> Mesh:
        return Mesh(self.vertices.detach(), self.size)

    def expand(self, batch: int) -> Mesh:
        """Repeat a batch-1 mesh ``batch`` times."""
        if self.batch_size == batch:
            return self
        if self.batch_size != 1:
            raise ShapeError(f"only a batch-1 mesh can be expanded, this one has batch {self.batch_size}")
        return Mesh(self.vertices.expand(batch, -1, -1, -1), self.size)

    def deform(self, motion: Tensor) -> Mesh:
        """Add ``motion`` ``(B, U+1, V+1, 2)`` pixels to the vertices (broadcast over batch 1).

        Example:
            >>> m = Mesh.rigid(8, 8, grid=(1, 1)).deform(torch.ones(1, 2, 2, 2))
            >>> m.vertices[0, 0, 0].tolist()
            [1.0, 1.0]
        """
        check_tensor(motion, "motion")
        u, v = self.grid
        if motion.ndim != 4 or tuple(motion.shape[1:]) != (u + 1, v + 1, 2):
            raise ShapeError(
                f"motion must have shape (B, {u + 1}, {v + 1}, 2) to match this mesh's grid {self.grid}, "
                f"got {tuple(motion.shape)}"
            )
        if motion.shape[0] not in (1, self.batch_size) and self.batch_size != 1:
            raise ShapeError(f"motion has batch {motion.shape[0]}, the mesh has {self.batch_size}")
        return Mesh(self.vertices + motion.to(self.vertices), self.size)

    def motion(self) -> Tensor:
        """Displacement of the vertices from the rigid mesh of the same size and grid."""
        return (
            self.vertices - Mesh.rigid(*self.size, self.grid, device=self.device, dtype=self.dtype).vertices
        )

    def scale_to(self, height: int, width: int) -> Mesh:
        """The same mesh on an image of another size: x scaled by ``width / w``, y by ``height / h``.

        Example:
            >>> Mesh.rigid(224, 224, grid=(2, 2)).scale_to(448, 112).vertices[0, 2, 2].tolist()
            [112.0, 448.0]
        """
        h2, w2 = check_size((height, width), "(height, width)")
        h, w = self.size
        factor = self.vertices.new_tensor([w2 / w, h2 / h])
        return Mesh(self.vertices * factor, (h2, w2))

    def snapped(self) -> Mesh:
        """Boundary vertices exactly on the image rectangle ``[0, w] x [0, h]``, the rest clamped into it.

        Out of place, so it can sit inside an autograd graph.

        Example:
            >>> m = Mesh.rigid(4, 4, grid=(1, 1)).deform(torch.full((1, 2, 2, 2), 0.5))
            >>> m.snapped().vertices[0, 1, 1].tolist()
            [4.0, 4.0]
        """
        return Mesh(_snap_boundary(self.vertices, self.size), self.size)

    def finalized(self, *, min_area: float = 0.05) -> Mesh:
        """The mesh a warp can use: :meth:`snapped` to its rectangle, then folds repaired
        (:func:`repair_folds` with ``min_area``). Every planner's meshes pass through this one step.

        Example:
            >>> Mesh.rigid(4, 6, grid=(2, 2)).finalized().is_rigid()
            True
        """
        return repair_folds(self.snapped(), min_area=min_area)[0]

    def normalized(self) -> Tensor:
        """Vertices in ``[-1, 1]`` as ``F.grid_sample(align_corners=False)`` reads them."""
        h, w = self.size
        return self.vertices / self.vertices.new_tensor([w, h]) * 2 - 1

    # ------------------------------------------------------------------ geometry
    def horizontal_edges(self) -> Tensor:
        """``(B, U+1, V, 2)``: vector from vertex ``[i, j]`` to ``[i, j+1]``."""
        return self.vertices[:, :, 1:] - self.vertices[:, :, :-1]

    def vertical_edges(self) -> Tensor:
        """``(B, U, V+1, 2)``: vector from vertex ``[i, j]`` to ``[i+1, j]``."""
        return self.vertices[:, 1:] - self.vertices[:, :-1]

    def quads(self) -> Tensor:
        """``(B, U, V, 4, 2)``: corners top-left, top-right, bottom-right, bottom-left."""
        v = self.vertices
        return torch.stack([v[:, :-1, :-1], v[:, :-1, 1:], v[:, 1:, 1:], v[:, 1:, :-1]], dim=-2)

    def is_rigid(self, atol: float = 1e-4) -> bool:
        """Whether every item equals the rigid mesh of its size (within ``atol`` pixels)."""
        return bool(self.motion().abs().max() <= atol)

    def signed_areas(self) -> Tensor:
        """``(B, U, V, 4)`` signed areas of the corner triangles of each quad (positive = not flipped)."""
        return signed_quad_areas(self.quads())

    def folded(self, eps: float = 0.0) -> Tensor:
        """``(B,)`` bool: any quad flipped or self-intersecting (a corner triangle with area <= eps).

        A quad with corners in image order (y down) is valid when all four corner
        triangles ``(p[k-1], p[k], p[k+1])`` have positive signed area: that holds
        exactly for a convex, correctly oriented quad. A reflex (concave) corner
        counts as folded too, since its homography is not a bijection onto the quad.

        Example:
            >>> Mesh.rigid(8, 8, grid=(2, 2)).folded().tolist()
            [False]
        """
        return (self.signed_areas() <= eps).flatten(1).any(dim=1)

    def check_valid(self, name: str = "mesh") -> None:
        """Raise ``ValueError`` if vertices are not finite or any quad is folded."""
        check_finite(self.vertices, f"{name}.vertices")
        bad = self.folded()
        if bool(bad.any()):
            items = bad.nonzero().flatten().tolist()
            raise ValueError(
                f"{name} has folded or non-convex quads in batch items {items}; "
                "fix it with objectir.mesh.repair_folds(mesh)"
            )


def _snap_boundary(vertices: Tensor, size: tuple[int, int]) -> Tensor:
    """:meth:`Mesh.snapped` on raw ``(B, U+1, V+1, 2)`` vertices (the solver's optimised tensor).

    Out of place, so it can sit inside an autograd graph: the gradient flows to every
    coordinate that is not snapped or clamped.
    """
    h, w = size
    r, c = vertices.shape[1], vertices.shape[2]
    rows = torch.arange(r, device=vertices.device)[:, None]  # (U+1, 1)
    cols = torch.arange(c, device=vertices.device)[None, :]  # (1, V+1)
    x = vertices[..., 0].clamp(0, w)
    y = vertices[..., 1].clamp(0, h)
    x = torch.where(cols == 0, 0.0, torch.where(cols == c - 1, float(w), x))
    y = torch.where(rows == 0, 0.0, torch.where(rows == r - 1, float(h), y))
    return torch.stack([x, y], -1)


def uses_inverse_deformation(
    in_size: tuple[int, int], out_size: tuple[int, int], enlargement: str = "inverse"
) -> bool:
    """Whether the deformed mesh ``M_f`` is the *source* mesh (the paper's inverse deformation).

    True for an enlargement (more output pixels than input pixels, ``h' * w' > h * w``) with
    ``enlargement="inverse"``: ``M_f`` scaled to the input is the source mesh and the rigid output
    mesh the target. Otherwise ``M_f`` is the target mesh on the rigid input mesh.

    Example:
        >>> uses_inverse_deformation((10, 10), (10, 15)), uses_inverse_deformation((10, 10), (10, 5))
        (True, False)
        >>> uses_inverse_deformation((10, 10), (10, 15), "forward")
        False
    """
    (h, w), (h2, w2) = in_size, out_size
    return h2 * w2 > h * w and enlargement == "inverse"


def signed_quad_areas(quads: Tensor) -> Tensor:
    """Twice the signed area of each corner triangle of quads ``(..., 4, 2)`` -> ``(..., 4)``.

    Positive for a convex quad whose corners run top-left, top-right, bottom-right,
    bottom-left in image coordinates (y down, so this is clockwise on screen).
    """
    prev = quads.roll(1, dims=-2)
    nxt = quads.roll(-1, dims=-2)
    a = quads - prev
    b = nxt - quads
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def repair_folds(mesh: Mesh, *, min_area: float = 0.05, max_iter: int = 50) -> tuple[Mesh, Tensor]:
    """Blend folded items towards the rigid mesh until no quad is folded.

    Each folded item is replaced by ``rigid + t * motion``, where ``t`` in ``[0, 1]`` is found by
    bisection (not a grid search): starting from ``[0, 1]``, the midpoint is kept as the lower end
    when every corner triangle there has more than ``min_area`` times the rigid triangle's area,
    else as the upper end, until the interval is narrower than ``1e-3`` or ``max_iter`` steps ran;
    the lower end (always valid: ``t = 0`` is the rigid mesh) is used. Items that are not folded
    keep ``t = 1``.

    Args:
        mesh: the mesh to repair.
        min_area: minimum corner-triangle area, as a fraction of the rigid one.
        max_iter: most bisection steps.

    Returns:
        ``(repaired, t)``: the mesh and the ``(B,)`` blend factor kept per item (1 where
        nothing changed).

    Example:
        >>> m = Mesh.rigid(8, 8, grid=(1, 1))
        >>> bad = m.deform(torch.tensor([[[[0., 0.], [-12., 0.]], [[0., 0.], [0., 0.]]]]))
        >>> bad.folded().item(), repair_folds(bad)[0].folded().item()
        (True, False)
    """
    rigid = Mesh.rigid(*mesh.size, mesh.grid, device=mesh.device, dtype=mesh.dtype)
    motion = mesh.vertices - rigid.vertices
    ref = signed_quad_areas(rigid.quads())[0, 0, 0, 0]
    thresh = float(ref) * min_area

    def ok(t: Tensor) -> Tensor:
        verts = rigid.vertices + t.view(-1, 1, 1, 1) * motion
        areas = signed_quad_areas(Mesh(verts, mesh.size).quads())
        return (areas > thresh).flatten(1).all(dim=1)

    one = torch.ones(mesh.batch_size, device=mesh.device, dtype=mesh.dtype)
    good = ok(one)
    if bool(good.all()):
        return mesh, one
    lo = torch.zeros_like(one)
    hi = one.clone()
    with torch.no_grad():
        for _ in range(max_iter):
            mid = (lo + hi) / 2
            m_ok = ok(mid)
            lo = torch.where(m_ok, mid, lo)
            hi = torch.where(m_ok, hi, mid)
            if bool((hi - lo).max() < 1e-3):
                break
    t = torch.where(good, one, lo)
    verts = rigid.vertices + t.view(-1, 1, 1, 1) * motion
    return Mesh(verts, mesh.size), t
