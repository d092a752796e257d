"""Tests for objectir.mesh: the Mesh container, signed_quad_areas and repair_folds."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from objectir._checks import ShapeError
from objectir.mesh import Mesh, repair_folds, signed_quad_areas

SEED = 0


def _quad_mesh(corners: list[list[float]], size: tuple[int, int] = (10, 10)) -> Mesh:
    """A 1x1 mesh from its corners given in quad order TL, TR, BR, BL."""
    tl, tr, br, bl = corners
    verts = torch.tensor([[tl, tr], [bl, br]], dtype=torch.float64)[None]
    return Mesh(verts, size)


def _random_motion(mesh: Mesh, scale: float, seed: int = SEED) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    u, v = mesh.grid
    return (torch.rand(mesh.batch_size, u + 1, v + 1, 2, generator=gen, dtype=mesh.dtype) * 2 - 1) * scale


class TestMeshInit:
    def test_smoke(self):
        """A (B, U+1, V+1, 2) floating tensor and a size make a mesh with that grid and batch."""
        m = Mesh(torch.zeros(2, 4, 5, 2), (6, 7))
        assert m.grid == (3, 4)
        assert m.batch_size == 2
        assert len(m) == 2
        assert m.size == (6, 7)

    def test_size_normalised_to_ints(self):
        """An integral float or tensor size is stored as a tuple of ints."""
        m = Mesh(torch.zeros(1, 2, 2, 2), torch.tensor([6, 7]))
        assert m.size == (6, 7)
        assert all(type(s) is int for s in m.size)

    @pytest.mark.parametrize(
        "shape", [(2, 2, 2), (1, 2, 2, 3), (1, 1, 3, 2), (1, 3, 1, 2), (1, 2, 2, 2, 1)], ids=str
    )
    def test_bad_vertex_shape(self, shape):
        """Vertices that are not (B, U+1, V+1, 2) with U, V >= 1 raise ShapeError naming them."""
        with pytest.raises(ShapeError, match=r"vertices must have shape \(B, U\+1, V\+1, 2\)"):
            Mesh(torch.zeros(shape), (4, 4))

    def test_integer_vertices(self):
        """Integer vertices raise TypeError: the mesh is meant to be differentiated."""
        with pytest.raises(TypeError, match="vertices must be a floating tensor"):
            Mesh(torch.zeros(1, 2, 2, 2, dtype=torch.long), (4, 4))

    def test_not_a_tensor(self):
        """A list of vertices raises TypeError naming the argument."""
        with pytest.raises(TypeError, match=r"vertices must be a torch\.Tensor"):
            Mesh([[[[0.0, 0.0]]]], (4, 4))  # type: ignore[arg-type]

    @pytest.mark.parametrize("size", [(0, 4), (4,), (4, 4, 4), (2.5, 4), "ab", (True, 4)], ids=str)
    def test_bad_size(self, size):
        """A size that is not two ints >= 1 raises ValueError naming size."""
        with pytest.raises(ValueError, match="size must be a pair"):
            Mesh(torch.zeros(1, 2, 2, 2), size)

    def test_frozen(self):
        """A mesh is immutable: assigning an attribute raises."""
        m = Mesh.rigid(4, 4, grid=1)
        with pytest.raises(dataclasses.FrozenInstanceError):
            m.size = (5, 5)  # type: ignore[misc]

    def test_repr(self):
        """The repr names batch, grid, size and dtype."""
        r = repr(Mesh.rigid(6, 8, grid=(2, 3), batch=2))
        assert r.startswith("Mesh(batch=2, grid=(2, 3), size=(6, 8), dtype=torch.float32")


class TestRigid:
    def test_values(self):
        """Vertex [b, i, j] of a rigid mesh sits at (j * w / V, i * h / U)."""
        h, w, u, v = 10, 21, 3, 4
        m = Mesh.rigid(h, w, grid=(u, v), dtype=torch.float64)
        i = torch.arange(u + 1, dtype=torch.float64)[:, None].expand(u + 1, v + 1)
        j = torch.arange(v + 1, dtype=torch.float64)[None, :].expand(u + 1, v + 1)
        expected = torch.stack([j * w / v, i * h / u], dim=-1)
        torch.testing.assert_close(m.vertices[0], expected, rtol=0, atol=1e-12)

    def test_grid_int(self):
        """An int grid means that many quads along both axes."""
        m = Mesh.rigid(8, 12, grid=3)
        assert m.grid == (3, 3)
        assert m.vertices.shape == (1, 4, 4, 2)

    def test_default_grid_is_paper_8x8(self):
        """The default grid is the paper's 8 x 8."""
        assert Mesh.rigid(16, 16).grid == (8, 8)

    def test_batch(self):
        """batch=B gives B identical, independently writable items."""
        m = Mesh.rigid(8, 12, grid=(2, 3), batch=3)
        assert m.vertices.shape == (3, 3, 4, 2)
        assert torch.equal(m.vertices[0], m.vertices[2])
        assert m.vertices.is_contiguous()

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.float16])
    def test_dtype(self, dtype):
        """dtype sets the vertices' dtype."""
        assert Mesh.rigid(8, 8, grid=2, dtype=dtype).dtype == dtype

    def test_default_dtype(self):
        """Without dtype the vertices use torch's default dtype."""
        assert Mesh.rigid(8, 8, grid=2).dtype == torch.get_default_dtype()

    def test_device(self, device):
        """device sets where the vertices live."""
        m = Mesh.rigid(8, 8, grid=2, device=device)
        assert m.device.type == device

    def test_corners(self):
        """The four corner vertices are the image corners (0, 0), (w, 0), (w, h), (0, h)."""
        m = Mesh.rigid(7, 13, grid=(3, 5))
        q = m.vertices[0]
        assert q[0, 0].tolist() == [0.0, 0.0]
        assert q[0, -1].tolist() == [13.0, 0.0]
        assert q[-1, -1].tolist() == [13.0, 7.0]
        assert q[-1, 0].tolist() == [0.0, 7.0]

    @pytest.mark.parametrize("grid", [0, (0, 2), (2, -1), (2,), (1.5, 2)], ids=str)
    def test_bad_grid(self, grid):
        """A grid that is not one or two ints >= 1 raises ValueError naming grid."""
        with pytest.raises(ValueError, match="grid"):
            Mesh.rigid(8, 8, grid=grid)

    @pytest.mark.parametrize("batch", [0, -1, 1.0, True])
    def test_bad_batch(self, batch):
        """A batch that is not an int >= 1 raises ValueError naming batch."""
        with pytest.raises(ValueError, match="batch must be an int >= 1"):
            Mesh.rigid(8, 8, grid=2, batch=batch)

    @pytest.mark.parametrize(("height", "width"), [(0, 8), (8, 0), (-3, 8), (8.5, 8)])
    def test_bad_size(self, height, width):
        """A non-positive or fractional height/width raises ValueError naming them."""
        with pytest.raises(ValueError, match=r"\(height, width\)"):
            Mesh.rigid(height, width, grid=2)

    @settings(max_examples=25, deadline=None)
    @given(
        h=st.integers(1, 400),
        w=st.integers(1, 400),
        u=st.integers(1, 12),
        v=st.integers(1, 12),
    )
    def test_rigid_is_valid_and_covers_image(self, h, w, u, v):
        """A rigid mesh of any size and grid is unfolded, rigid, and spans exactly [0, w] x [0, h]."""
        m = Mesh.rigid(h, w, grid=(u, v))
        assert not m.folded().item()
        assert m.is_rigid()
        verts = m.vertices[0]
        assert verts[0, 0].tolist() == [0.0, 0.0]
        assert verts[-1, -1].tolist() == [float(w), float(h)]
        assert float(verts[..., 0].min()) == 0.0
        assert float(verts[..., 0].max()) == w
        assert float(verts[..., 1].min()) == 0.0
        assert float(verts[..., 1].max()) == h
        # the quads tile the image: their areas (half the sum of corner areas / 2) add up to h * w
        area = m.signed_areas().sum() / 4
        torch.testing.assert_close(
            area.double(), torch.tensor(float(h * w), dtype=torch.float64), rtol=1e-5, atol=0
        )


class TestCat:
    def test_concatenates_in_order(self):
        """Mesh.cat stacks the items along the batch axis, in order."""
        a = Mesh.rigid(8, 8, grid=2)
        b = a.deform(torch.ones(2, 3, 3, 2))
        c = Mesh.cat([a, b])
        assert c.batch_size == 3
        assert c.size == (8, 8)
        assert torch.equal(c.vertices[0], a.vertices[0])
        assert torch.equal(c.vertices[1:], b.vertices)

    def test_size_mismatch(self):
        """Meshes on different image sizes raise ShapeError naming the offending item."""
        with pytest.raises(ShapeError, match=r"meshes\[1\] has size \(8, 9\)"):
            Mesh.cat([Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 9, grid=2)])

    def test_grid_mismatch(self):
        """Meshes with different grids raise ShapeError naming the offending item."""
        with pytest.raises(ShapeError, match=r"meshes\[2\].*grid \(2, 3\)"):
            Mesh.cat([Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 8, grid=(2, 3))])

    def test_empty(self):
        """An empty list raises ValueError naming meshes."""
        with pytest.raises(ValueError, match="meshes must hold at least one Mesh"):
            Mesh.cat([])


class TestGetitem:
    def _mesh(self) -> Mesh:
        return Mesh.rigid(8, 8, grid=2, batch=3).deform(torch.arange(3.0).view(3, 1, 1, 1).expand(3, 3, 3, 2))

    def test_int_keeps_batch_axis(self):
        """mesh[k] is a batch-1 mesh holding item k."""
        m = self._mesh()
        item = m[1]
        assert item.batch_size == 1
        assert torch.equal(item.vertices[0], m.vertices[1])
        assert item.size == m.size

    def test_negative_int(self):
        """mesh[-1] is the last item and mesh[-2] the one before."""
        m = self._mesh()
        assert torch.equal(m[-1].vertices, m.vertices[2:])
        assert torch.equal(m[-2].vertices, m.vertices[1:2])

    def test_slice_and_mask(self):
        """Slices and boolean tensors select several items."""
        m = self._mesh()
        assert m[1:].batch_size == 2
        sel = m[torch.tensor([True, False, True])]
        assert torch.equal(sel.vertices, m.vertices[[0, 2]])


class TestTo:
    def test_float64(self):
        """.to(torch.float64) casts the vertices and keeps the values and size."""
        m = Mesh.rigid(7, 9, grid=(2, 3))
        m64 = m.to(torch.float64)
        assert m64.dtype == torch.float64
        assert m64.size == m.size
        torch.testing.assert_close(m64.vertices, m.vertices.double())

    def test_device(self, device):
        """.to(device) moves the vertices."""
        assert Mesh.rigid(4, 4, grid=1).to(device).device.type == device

    def test_detach(self):
        """detach() cuts the autograd graph."""
        v = Mesh.rigid(4, 4, grid=1).vertices.requires_grad_()
        assert not Mesh(v * 2, (4, 4)).detach().vertices.requires_grad


class TestExpand:
    def test_batch_one(self):
        """A batch-1 mesh expands to any batch with identical items."""
        m = Mesh.rigid(4, 6, grid=2).expand(3)
        assert m.batch_size == 3
        assert torch.equal(m.vertices[0], m.vertices[2])

    def test_same_batch_is_noop(self):
        """Expanding to the current batch returns the same mesh."""
        m = Mesh.rigid(4, 6, grid=2, batch=2)
        assert m.expand(2) is m

    def test_larger_batch_raises(self):
        """Only a batch-1 mesh can be expanded."""
        with pytest.raises(ShapeError, match="only a batch-1 mesh can be expanded"):
            Mesh.rigid(4, 6, grid=2, batch=2).expand(3)


class TestDeform:
    def test_adds_motion(self):
        """deform(motion) adds motion to the vertices."""
        m = Mesh.rigid(8, 8, grid=(1, 2), dtype=torch.float64)
        motion = _random_motion(m, 1.0)
        torch.testing.assert_close(m.deform(motion).vertices, m.vertices + motion)

    def test_broadcast_motion_over_batch(self):
        """A batch-1 motion is added to every item of a batched mesh."""
        m = Mesh.rigid(8, 8, grid=2, batch=2)
        out = m.deform(torch.ones(1, 3, 3, 2))
        assert out.batch_size == 2
        torch.testing.assert_close(out.vertices, m.vertices + 1)

    def test_broadcast_mesh_over_motion(self):
        """A batched motion on a batch-1 mesh gives a batched mesh."""
        m = Mesh.rigid(8, 8, grid=2)
        motion = torch.arange(2.0).view(2, 1, 1, 1).expand(2, 3, 3, 2)
        out = m.deform(motion)
        assert out.batch_size == 2
        torch.testing.assert_close(out.vertices[1], m.vertices[0] + 1)

    def test_motion_cast_to_mesh_dtype(self):
        """The motion is cast to the vertices' dtype."""
        m = Mesh.rigid(8, 8, grid=2, dtype=torch.float64)
        assert m.deform(torch.ones(1, 3, 3, 2, dtype=torch.float32)).dtype == torch.float64

    def test_differentiable(self):
        """Gradients flow from the deformed vertices to the motion."""
        motion = torch.zeros(1, 3, 3, 2, requires_grad=True)
        Mesh.rigid(8, 8, grid=2).deform(motion).vertices.sum().backward()
        assert motion.grad is not None
        torch.testing.assert_close(motion.grad, torch.ones_like(motion))

    @pytest.mark.parametrize("shape", [(3, 3, 2), (1, 3, 4, 2), (1, 3, 3, 1), (1, 4, 3, 2)], ids=str)
    def test_bad_shape(self, shape):
        """A motion that does not match the grid raises ShapeError naming motion and the grid."""
        with pytest.raises(ShapeError, match=r"motion must have shape \(B, 3, 3, 2\).*grid \(2, 2\)"):
            Mesh.rigid(8, 8, grid=2).deform(torch.zeros(shape))

    def test_batch_mismatch(self):
        """A motion batch that is neither 1 nor the mesh's raises ShapeError."""
        with pytest.raises(ShapeError, match="motion has batch 3, the mesh has 2"):
            Mesh.rigid(8, 8, grid=2, batch=2).deform(torch.zeros(3, 3, 3, 2))

    def test_not_a_tensor(self):
        """A non-tensor motion raises TypeError naming motion."""
        with pytest.raises(TypeError, match=r"motion must be a torch\.Tensor"):
            Mesh.rigid(8, 8, grid=2).deform(0.5)  # type: ignore[arg-type]


class TestMotion:
    def test_rigid_is_zero(self):
        """A rigid mesh has zero motion."""
        assert torch.equal(Mesh.rigid(9, 7, grid=(3, 2)).motion(), torch.zeros(1, 4, 3, 2))

    def test_inverse_of_deform(self):
        """motion() returns what deform() added, per batch item."""
        m = Mesh.rigid(9, 7, grid=(3, 2), batch=2, dtype=torch.float64)
        motion = _random_motion(m, 2.0)
        torch.testing.assert_close(m.deform(motion).motion(), motion)


class TestIsRigid:
    def test_tolerance(self):
        """is_rigid holds within atol pixels and fails beyond it."""
        m = Mesh.rigid(8, 8, grid=2, dtype=torch.float64)
        nudge = torch.zeros(1, 3, 3, 2, dtype=torch.float64)
        nudge[0, 1, 1, 0] = 1e-5
        assert m.is_rigid()
        assert m.deform(nudge).is_rigid()
        assert not m.deform(nudge * 100).is_rigid()
        assert m.deform(nudge * 100).is_rigid(atol=1e-2)

    def test_any_item(self):
        """A batch is rigid only if every item is."""
        m = Mesh.rigid(8, 8, grid=2, batch=2)
        nudge = torch.zeros(2, 3, 3, 2)
        nudge[1, 2, 2, 1] = 0.5
        assert not m.deform(nudge).is_rigid()


class TestScaleTo:
    def test_values(self):
        """scale_to multiplies x by width / w and y by height / h."""
        m = Mesh.rigid(10, 20, grid=2, dtype=torch.float64).deform(
            torch.ones(1, 3, 3, 2, dtype=torch.float64)
        )
        s = m.scale_to(30, 5)
        assert s.size == (30, 5)
        torch.testing.assert_close(s.vertices, m.vertices * torch.tensor([0.25, 3.0], dtype=torch.float64))

    def test_rigid_to_rigid(self):
        """A scaled rigid mesh is the rigid mesh of the new size."""
        s = Mesh.rigid(24, 36, grid=(3, 4)).scale_to(10, 50)
        torch.testing.assert_close(s.vertices, Mesh.rigid(10, 50, grid=(3, 4)).vertices)

    def test_bad_size(self):
        """A non-positive size raises ValueError."""
        with pytest.raises(ValueError, match=r"\(height, width\)"):
            Mesh.rigid(8, 8, grid=2).scale_to(0, 8)

    @settings(max_examples=25, deadline=None)
    @given(
        h=st.integers(1, 300),
        w=st.integers(1, 300),
        h2=st.integers(1, 300),
        w2=st.integers(1, 300),
        u=st.integers(1, 8),
        v=st.integers(1, 8),
    )
    def test_round_trip(self, h, w, h2, w2, u, v):
        """scale_to another size and back returns the original vertices and size."""
        m = Mesh.rigid(h, w, grid=(u, v), dtype=torch.float64)
        m = m.deform(_random_motion(m, 0.1 * min(h / u, w / v)))
        back = m.scale_to(h2, w2).scale_to(h, w)
        assert back.size == (h, w)
        torch.testing.assert_close(back.vertices, m.vertices, rtol=1e-12, atol=1e-10)


class TestNormalized:
    def test_corners(self):
        """The image corners map to (-1, -1) and (1, 1) and the centre to (0, 0)."""
        n = Mesh.rigid(7, 12, grid=2).normalized()[0]
        assert n[0, 0].tolist() == [-1.0, -1.0]
        assert n[-1, -1].tolist() == [1.0, 1.0]
        assert n[0, -1].tolist() == [1.0, -1.0]
        torch.testing.assert_close(n[1, 1], torch.zeros(2))

    def test_grid_sample_reads_pixel_centres(self):
        """Vertices on pixel centres (j + 0.5, i + 0.5) read pixel (i, j) through grid_sample."""
        h, w = 5, 7
        img = torch.rand(1, 1, h, w, generator=torch.Generator().manual_seed(SEED), dtype=torch.float64)
        verts = Mesh.rigid(h - 1, w - 1, grid=(h - 1, w - 1), dtype=torch.float64).vertices + 0.5
        m = Mesh(verts, (h, w))
        out = F.grid_sample(img, m.normalized(), mode="bilinear", align_corners=False)
        torch.testing.assert_close(out, img)


class TestEdges:
    def test_rigid_values(self):
        """On a rigid mesh every horizontal edge is (w/V, 0) and every vertical edge (0, h/U)."""
        h, w, u, v = 12, 20, 3, 5
        m = Mesh.rigid(h, w, grid=(u, v), batch=2)
        he, ve = m.horizontal_edges(), m.vertical_edges()
        assert he.shape == (2, u + 1, v, 2)
        assert ve.shape == (2, u, v + 1, 2)
        torch.testing.assert_close(he, torch.tensor([w / v, 0.0]).expand_as(he))
        torch.testing.assert_close(ve, torch.tensor([0.0, h / u]).expand_as(ve))

    def test_deformed(self):
        """Edges are differences of neighbouring vertices: [i, j] -> [i, j+1] and [i, j] -> [i+1, j]."""
        m = Mesh.rigid(8, 8, grid=2, dtype=torch.float64)
        m = m.deform(_random_motion(m, 1.0))
        v = m.vertices
        torch.testing.assert_close(m.horizontal_edges()[0, 1, 0], v[0, 1, 1] - v[0, 1, 0])
        torch.testing.assert_close(m.vertical_edges()[0, 0, 2], v[0, 1, 2] - v[0, 0, 2])


class TestQuads:
    def test_order(self):
        """Quad [i, j] lists vertices [i, j], [i, j+1], [i+1, j+1], [i+1, j] (TL, TR, BR, BL)."""
        m = Mesh.rigid(6, 9, grid=(2, 3))
        q = m.quads()
        assert q.shape == (1, 2, 3, 4, 2)
        assert q[0, 1, 2].tolist() == [[6.0, 3.0], [9.0, 3.0], [9.0, 6.0], [6.0, 6.0]]

    def test_deformed_order(self):
        """The corner order follows the vertex indices, not the positions, on a deformed mesh."""
        m = Mesh.rigid(6, 9, grid=(2, 3), dtype=torch.float64)
        m = m.deform(_random_motion(m, 0.7))
        v, q = m.vertices[0], m.quads()[0]
        i, j = 1, 0
        torch.testing.assert_close(q[i, j], torch.stack([v[i, j], v[i, j + 1], v[i + 1, j + 1], v[i + 1, j]]))


class TestSignedQuadAreas:
    def test_rectangle(self):
        """Each corner of an axis-aligned a x b rectangle in TL, TR, BR, BL order gives +a*b."""
        rect = torch.tensor([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])
        torch.testing.assert_close(signed_quad_areas(rect), torch.full((4,), 12.0))

    def test_reversed_orientation_negative(self):
        """Corners in the opposite order (counter-clockwise on screen) give negative areas."""
        rect = torch.tensor([[0.0, 0.0], [0.0, 3.0], [4.0, 3.0], [4.0, 0.0]])
        torch.testing.assert_close(signed_quad_areas(rect), torch.full((4,), -12.0))

    def test_batched_shape(self):
        """Leading dimensions are kept: (..., 4, 2) -> (..., 4)."""
        assert signed_quad_areas(torch.rand(2, 3, 5, 4, 2)).shape == (2, 3, 5, 4)

    def test_method_matches_function(self):
        """Mesh.signed_areas equals signed_quad_areas of its quads."""
        m = Mesh.rigid(8, 10, grid=(2, 3), dtype=torch.float64)
        m = m.deform(_random_motion(m, 0.8))
        torch.testing.assert_close(m.signed_areas(), signed_quad_areas(m.quads()))


class TestFolded:
    def test_rigid(self):
        """A rigid mesh is not folded."""
        assert Mesh.rigid(8, 8, grid=(3, 4), batch=2).folded().tolist() == [False, False]

    def test_convex_deformed_quad(self):
        """A convex, correctly oriented non-rectangular quad is not folded."""
        assert not _quad_mesh([[1, 0], [9, 2], [8, 9], [0, 7]]).folded().item()

    def test_flipped(self):
        """A mirrored quad (corners in reverse orientation) is folded."""
        assert _quad_mesh([[10, 0], [0, 0], [0, 10], [10, 10]]).folded().item()

    def test_bow_tie(self):
        """A self-intersecting bow-tie quad is folded."""
        assert _quad_mesh([[0, 0], [10, 10], [10, 0], [0, 10]]).folded().item()

    def test_concave(self):
        """A concave (dart) quad, with one reflex corner, is folded."""
        m = _quad_mesh([[0, 0], [10, 0], [4, 4], [0, 10]])
        assert (m.signed_areas() < 0).sum() == 1
        assert m.folded().item()

    def test_degenerate(self):
        """A quad with three collinear corners (zero-area corner) is folded."""
        assert _quad_mesh([[0, 0], [5, 0], [10, 0], [0, 10]]).folded().item()

    def test_eps(self):
        """eps marks corners of area <= eps as folded."""
        m = Mesh.rigid(8, 8, grid=2)  # each corner area is 4 * 4 = 16
        assert not m.folded(eps=15.9).item()
        assert m.folded(eps=16.0).item()

    def test_per_item(self):
        """folded() is per batch item: only the item with a folded quad is True."""
        m = Mesh.rigid(8, 8, grid=2, batch=3)
        motion = torch.zeros(3, 3, 3, 2)
        motion[1, 1, 1, 0] = 5.0  # centre vertex pushed past the right neighbour (x=4 -> 9 > 8)
        assert m.deform(motion).folded().tolist() == [False, True, False]

    def test_one_bad_quad_in_larger_mesh(self):
        """One folded quad anywhere in a larger mesh makes the item folded."""
        m = Mesh.rigid(30, 40, grid=(3, 4), dtype=torch.float64)
        motion = torch.zeros(1, 4, 5, 2, dtype=torch.float64)
        motion[0, 3, 4, 1] = -12.0  # bottom-right corner above its upper neighbour
        assert m.deform(motion).folded().item()


class TestCheckValid:
    def test_valid(self):
        """A valid mesh passes silently."""
        Mesh.rigid(8, 8, grid=2).check_valid()

    def test_folded_names_items(self):
        """A folded mesh raises ValueError naming the mesh and the bad batch items."""
        m = Mesh.rigid(8, 8, grid=2, batch=3)
        motion = torch.zeros(3, 3, 3, 2)
        motion[2, 1, 1, 0] = 5.0
        with pytest.raises(ValueError, match=r"target has folded or non-convex quads in batch items \[2\]"):
            m.deform(motion).check_valid("target")

    def test_non_finite(self):
        """A NaN vertex is refused when the Mesh is built, naming the vertices."""
        v = Mesh.rigid(8, 8, grid=2).vertices.clone()
        v[0, 1, 1, 0] = float("nan")
        with pytest.raises(ValueError, match=r"vertices contains NaN or inf"):
            Mesh(v, (8, 8))


class TestRepairFolds:
    def _folded_item(self, batch: int = 1) -> Mesh:
        m = Mesh.rigid(8, 8, grid=(1, 1), batch=batch, dtype=torch.float64)
        motion = torch.zeros(batch, 2, 2, 2, dtype=torch.float64)
        motion[-1, 0, 1, 0] = -12.0  # top-right corner (8, 0) moves to (-4, 0)
        return m.deform(motion)

    def test_fixes_folded(self):
        """A folded mesh comes back unfolded, as rigid + t * motion with 0 <= t < 1."""
        bad = self._folded_item()
        assert bad.folded().item()
        fixed, t = repair_folds(bad)
        assert not fixed.folded().item()
        assert 0.0 <= float(t) < 1.0
        rigid = Mesh.rigid(8, 8, grid=1, dtype=torch.float64)
        torch.testing.assert_close(fixed.vertices, rigid.vertices + t.view(-1, 1, 1, 1) * bad.motion())

    def test_largest_blend(self):
        """t is the largest blend keeping every corner area above min_area (within the bisection's 1e-3)."""
        # corner areas of rigid + t * motion are 64 - 96 t at TL and TR: > 0.05 * 64 iff t < 0.6333...
        _, t = repair_folds(self._folded_item(), min_area=0.05)
        t_star = (64 - 3.2) / 96
        assert t_star - 1e-3 <= float(t) <= t_star

    def test_min_area(self):
        """Every corner of the repaired mesh keeps at least min_area of the rigid corner area."""
        m = Mesh.rigid(20, 20, grid=(2, 2), dtype=torch.float64)
        motion = torch.zeros(1, 3, 3, 2, dtype=torch.float64)
        motion[0, 1, 1] = torch.tensor([14.0, 13.0])
        bad = m.deform(motion)
        assert bad.folded().item()
        fixed, _ = repair_folds(bad, min_area=0.2)
        assert float(fixed.signed_areas().min()) > 0.2 * 100

    def test_valid_untouched(self):
        """A valid mesh is returned as it is, with t = 1."""
        m = Mesh.rigid(8, 8, grid=2, dtype=torch.float64)
        m = m.deform(_random_motion(m, 0.5))
        fixed, t = repair_folds(m)
        assert fixed is m
        assert t.tolist() == [1.0]

    def test_batch_items_independent(self):
        """Only the folded item is blended; the valid one keeps t = 1 and its vertices."""
        m = Mesh.rigid(8, 8, grid=(1, 1), batch=2, dtype=torch.float64)
        motion = torch.zeros(2, 2, 2, 2, dtype=torch.float64)
        motion[0, 1, 1] = torch.tensor([0.7, -0.4])  # valid
        motion[1, 0, 1, 0] = -12.0  # folded
        bad = m.deform(motion)
        assert bad.folded().tolist() == [False, True]
        fixed, t = repair_folds(bad)
        assert fixed.folded().tolist() == [False, False]
        assert float(t[0]) == 1.0
        assert float(t[1]) < 1.0
        torch.testing.assert_close(fixed.vertices[0], bad.vertices[0])

    def test_differentiable(self):
        """The repaired vertices stay differentiable with respect to the input vertices."""
        v = self._folded_item().vertices.clone().requires_grad_()
        fixed, t = repair_folds(Mesh(v, (8, 8)))
        fixed.vertices.sum().backward()
        assert v.grad is not None
        torch.testing.assert_close(v.grad, torch.full_like(v, float(t)))


class TestFinalized:
    def test_snaps_and_repairs(self) -> None:
        """finalized() puts the boundary on the rectangle and leaves no fold (snap, then repair)."""
        from objectir.mesh import repair_folds

        motion = torch.zeros(1, 3, 3, 2)
        motion[0, 1, 1] = torch.tensor([9.0, 0.0])  # folds the centre vertex over its neighbours
        motion[0, 0, 1] = torch.tensor([0.0, -3.0])  # pulls a top vertex off the image
        m = Mesh.rigid(8, 8, grid=(2, 2)).deform(motion)
        done = m.finalized()
        assert done.vertices[0, 0, 1, 1].item() == 0.0
        assert not bool(done.folded().any())
        assert torch.equal(done.vertices, repair_folds(m.snapped())[0].vertices)

    def test_inverse_predicate(self) -> None:
        """The inverse deformation applies to enlargements by area, only with enlargement='inverse'."""
        from objectir.mesh import uses_inverse_deformation

        assert uses_inverse_deformation((10, 10), (5, 21))
        assert not uses_inverse_deformation((10, 10), (5, 20))
        assert not uses_inverse_deformation((10, 10), (10, 20), "forward")
