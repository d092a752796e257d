"""Tests for objectir.solver: least squares stage, refinement, inverse deformation."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from objectir import Mesh, ShapeError, SolverConfig, edge_weights, map_boxes, solve_mesh
from objectir.solver import edge_coverage, invert_mesh, least_squares_mesh


def _aspect_error(b_in: torch.Tensor, b_out: torch.Tensor) -> torch.Tensor:
    ar_in = (b_in[:, 2] - b_in[:, 0]) / (b_in[:, 3] - b_in[:, 1])
    ar_out = (b_out[:, 2] - b_out[:, 0]) / (b_out[:, 3] - b_out[:, 1])
    return (ar_in - ar_out).abs() / ar_in


class TestEdgeCoverage:
    def test_box_on_left_half(self) -> None:
        """Horizontal edges inside a box covering the left half are fully covered, others not."""
        cu, cv = edge_coverage(torch.tensor([[0.0, 0.0, 4.0, 8.0]]), Mesh.rigid(8, 8, grid=(2, 2)))
        assert cu.shape == (3, 2, 1) and cv.shape == (2, 3, 1)
        assert cu[:, 0, 0].tolist() == [1.0, 1.0, 1.0]
        assert cu[:, 1, 0].tolist() == [0.0, 0.0, 0.0]

    def test_no_boxes(self) -> None:
        """Zero boxes give zero object columns."""
        cu, cv = edge_coverage(torch.zeros(0, 4), Mesh.rigid(8, 8, grid=(2, 2)))
        assert cu.shape == (3, 2, 0) and cv.shape == (2, 3, 0)

    def test_importance_column(self) -> None:
        """An importance map adds one column holding its mean along each edge."""
        imp = torch.ones(1, 1, 8, 8)
        cu, _ = edge_coverage(torch.zeros(0, 4), Mesh.rigid(8, 8, grid=(2, 2)), importance=imp)
        assert cu.shape[-1] == 1 and torch.allclose(cu, torch.ones_like(cu))

    def test_is_edge_weights_per_object(self) -> None:
        """Each object column (and the importance column) is exactly edge_weights' "fraction" beta
        of that object (or map) alone, on a deformed mesh too."""
        gen = torch.Generator().manual_seed(3)
        mesh = Mesh.rigid(40, 60, grid=(4, 6), dtype=torch.float64)
        mesh = mesh.deform(torch.randn(mesh.vertices.shape, generator=gen, dtype=torch.float64))
        boxes = torch.tensor([[3.0, 4.0, 25.0, 30.0], [20.0, 10.5, 55.0, 39.0]], dtype=torch.float64)
        imp = torch.rand(1, 1, 40, 60, generator=gen, dtype=torch.float64)
        cu, cv = edge_coverage(boxes, mesh, samples=5, importance=imp)
        for k in range(2):
            bu, bv = edge_weights(boxes[None, k : k + 1], None, mesh, samples=5)
            assert torch.equal(cu[..., k], bu[0]) and torch.equal(cv[..., k], bv[0])
        bu, bv = edge_weights(None, None, mesh, samples=5, importance=imp)
        assert torch.equal(cu[..., 2], bu[0]) and torch.equal(cv[..., 2], bv[0])


class TestLeastSquaresMesh:
    def test_no_objects_is_plain_scaling(self) -> None:
        """Without objects the solution is the rigid output mesh (plain scaling)."""
        cu, cv = edge_coverage(torch.zeros(0, 4), Mesh.rigid(40, 60, grid=(4, 4)))
        mesh, _ = least_squares_mesh(cu, cv, (40, 30), 15.0, 10.0, math.sqrt(0.5), SolverConfig())
        assert torch.allclose(mesh.vertices, Mesh.rigid(40, 30, grid=(4, 4)).vertices, atol=1e-3)

    def test_object_kept_similar(self) -> None:
        """A small object in the middle keeps its aspect ratio within 5% at half width."""
        box = torch.tensor([[25.0, 15.0, 35.0, 25.0]])
        rin = Mesh.rigid(40, 60, grid=(8, 8))
        cu, cv = edge_coverage(box, rin)
        mesh, sigma = least_squares_mesh(cu, cv, (40, 30), 60 / 8, 40 / 8, math.sqrt(0.5), SolverConfig())
        out = map_boxes(box, rin, mesh)
        assert float(_aspect_error(box, out)) < 0.05
        assert not bool(mesh.folded().any())
        assert sigma.shape == (1,)

    def test_boundary_exact_and_min_edge(self) -> None:
        """Boundary vertices lie on the rectangle and no edge is shorter than min_edge of plain."""
        boxes = torch.tensor([[0.0, 0.0, 50.0, 40.0]])  # an object too wide to keep
        rin = Mesh.rigid(40, 60, grid=(4, 4))
        cu, cv = edge_coverage(boxes, rin)
        cfg = SolverConfig()
        mesh, _ = least_squares_mesh(cu, cv, (40, 20), 15.0, 10.0, math.sqrt(1 / 3), cfg)
        v = mesh.vertices[0]
        assert torch.allclose(v[:, 0, 0], torch.zeros(5), atol=1e-4)
        assert torch.allclose(v[:, -1, 0], torch.full((5,), 20.0), atol=1e-4)
        dx = mesh.horizontal_edges()[0, ..., 0]
        assert float(dx.min()) >= cfg.min_edge * 20 / 4 * (1 - 1e-3)


class TestSolveMesh:
    def test_reduction_pair(self) -> None:
        """Reduction: rigid source on the input, deformed target of the output size."""
        img = torch.rand(1, 3, 32, 48, generator=torch.Generator().manual_seed(0))
        src, tgt, info = solve_mesh(img, torch.tensor([[8.0, 8.0, 24.0, 24.0]]), (32, 24), grid=(4, 4))
        assert src.is_rigid() and src.size == (32, 48) and tgt.size == (32, 24)
        assert not tgt.is_rigid()
        assert info["steps"] >= 1

    def test_enlargement_inverse(self) -> None:
        """Inverse enlargement: deformed source on the input, rigid target on the output."""
        img = torch.rand(1, 3, 32, 48, generator=torch.Generator().manual_seed(0))
        src, tgt, _ = solve_mesh(img, torch.tensor([[8.0, 8.0, 24.0, 24.0]]), (32, 72), grid=(4, 4))
        assert tgt.is_rigid() and tgt.size == (32, 72) and src.size == (32, 48)
        assert not bool(src.folded().any())
        out = map_boxes(torch.tensor([[8.0, 8.0, 24.0, 24.0]]), src, tgt)
        assert float(_aspect_error(torch.tensor([[8.0, 8.0, 24.0, 24.0]]), out)) < 0.15

    def test_enlargement_forward(self) -> None:
        """Forward enlargement keeps the source rigid and deforms the target."""
        img = torch.rand(1, 3, 32, 48, generator=torch.Generator().manual_seed(0))
        src, tgt, _ = solve_mesh(
            img, torch.tensor([[8.0, 8.0, 24.0, 24.0]]), (32, 72), grid=(4, 4), enlargement="forward"
        )
        assert src.is_rigid() and not tgt.is_rigid()

    def test_deterministic(self) -> None:
        """Two runs on the same input give identical meshes."""
        img = torch.rand(1, 3, 40, 60, generator=torch.Generator().manual_seed(1))
        boxes = torch.tensor([[5.0, 5.0, 30.0, 35.0], [35.0, 10.0, 55.0, 30.0]])
        a = solve_mesh(img, boxes, (40, 30))[1].vertices
        b = solve_mesh(img, boxes, (40, 30))[1].vertices
        assert torch.equal(a, b)

    def test_bad_enlargement(self) -> None:
        """An unknown enlargement mode raises ValueError naming it."""
        with pytest.raises(ValueError, match="enlargement"):
            solve_mesh(torch.rand(1, 3, 8, 8), torch.zeros(0, 4), (8, 4), enlargement="sideways")

    def test_bad_image(self) -> None:
        """An unbatched or integer image raises ShapeError / TypeError naming ``image``."""
        with pytest.raises(ShapeError, match=r"image must have shape \(B, C, H, W\)"):
            solve_mesh(torch.rand(3, 8, 8), torch.zeros(0, 4), (8, 4))
        with pytest.raises(TypeError, match="image must be a floating tensor"):
            solve_mesh(torch.zeros(1, 3, 8, 8, dtype=torch.uint8), torch.zeros(0, 4), (8, 4))

    @settings(max_examples=20, deadline=None)
    @given(
        st.integers(20, 60),
        st.integers(20, 80),
        st.floats(0.3, 1.9),
        st.floats(0.0, 0.6),
        st.floats(0.0, 0.6),
    )
    def test_never_folds(self, h: int, w: int, r: float, bx: float, by: float) -> None:
        """For any size, ratio and box, the solved meshes are fold-free and exactly cover the output."""
        box = torch.tensor([[bx * w, by * h, (bx + 0.35) * w, (by + 0.35) * h]])
        w2 = max(2, round(w * r))
        img = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))
        src, tgt, _ = solve_mesh(img, box, (h, w2), grid=(4, 4), cfg=SolverConfig(steps=2))
        assert not bool(src.folded().any()) and not bool(tgt.folded().any())
        v = tgt.vertices[0]
        assert float(v[..., 0].min()) >= 0 and float(v[..., 0].max()) <= w2 + 1e-4


class TestInvertMesh:
    def test_rigid_inverse_is_rigid(self) -> None:
        """The inverse of plain scaling is the rigid input mesh."""
        assert invert_mesh(Mesh.rigid(8, 16, grid=(2, 2)), (8, 8)).is_rigid()

    def test_inverse_agrees_with_forward(self) -> None:
        """Points map to nearly the same place through the inverse pair as through the forward pair.

        Per-quad homographies of the inverse mesh only approximate the exact inverse, so the
        agreement is pinned relative to the 4-pixel deformation (exact at the vertices).
        """
        from objectir import map_points

        motion = torch.zeros(1, 3, 3, 2)
        motion[0, 1, 1] = torch.tensor([4.0, 1.0])
        fwd = Mesh.rigid(20, 40, grid=(2, 2)).deform(motion)
        rin, rout = Mesh.rigid(20, 30, grid=(2, 2)), Mesh.rigid(20, 40, grid=(2, 2))
        inv = invert_mesh(fwd, (20, 30))
        assert inv.size == (20, 30) and not bool(inv.folded().any())
        pts = torch.rand(50, 2, generator=torch.Generator().manual_seed(0)) * torch.tensor([30.0, 20.0])
        a = map_points(pts, rin, fwd)
        b = map_points(pts, inv, rout)
        assert float((a - b).abs().max()) < 0.4 * 4.0
        assert float((a - b).abs().mean()) < 0.1 * 4.0
        # the inverse vertices land exactly on the rigid output vertices
        v = map_points(inv.vertices.reshape(-1, 2), inv, rout)
        assert torch.allclose(v, rout.vertices.reshape(-1, 2), atol=1e-3)


class TestAdam:
    """The solver's hand-written Adam step (no torch.optim, so no torch._dynamo import)."""

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_matches_torch_adam(self, dtype) -> None:
        """Twelve steps on a quadratic give exactly what torch.optim.Adam gives."""
        from objectir.solver import _Adam

        g = torch.Generator().manual_seed(0)
        start = torch.randn(1, 5, 5, 2, generator=g, dtype=dtype)
        target = torch.randn(1, 5, 5, 2, generator=g, dtype=dtype)
        ours = start.clone().requires_grad_()
        ref = start.clone().requires_grad_()
        adam, opt = _Adam(ours, 0.02), torch.optim.Adam([ref], lr=0.02)
        for _ in range(12):
            for p in (ours, ref):
                p.grad = None
                ((p - target) ** 2 * torch.arange(50, dtype=dtype).view(1, 5, 5, 2)).sum().backward()
            adam.step()
            opt.step()
        torch.testing.assert_close(ours, ref, rtol=0, atol=0)

    def test_solver_does_not_import_dynamo(self) -> None:
        """A fresh process runs the solver (with refinement) and the shipped network without torch._dynamo."""
        import subprocess
        import sys

        code = (
            "import sys, torch, objectir\n"
            "img = torch.rand(1, 3, 40, 60)\n"
            "b = [torch.tensor([[10.0, 8.0, 30.0, 32.0]])]\n"
            "r = objectir.Retargeter(detector=None)\n"
            "res = r(img, (40, 30), b, method='solver')\n"
            "assert res.info['solver'][0]['steps'] > 0\n"
            "r(img, (40, 30), b, method='net')\n"
            "print('torch._dynamo' in sys.modules)\n"
        )
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == "False"
