"""Tests for objectir.losses: the Object-IR objective (paper Sec. 3.2, Eq. 1-7)."""

from __future__ import annotations

import inspect
import math

import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from objectir._checks import ShapeError
from objectir.losses import (
    AxisLoss,
    BoundaryLoss,
    FoldLoss,
    GeometricLoss,
    ObjectIRLoss,
    ObjectLoss,
    axis_loss,
    boundary_loss,
    edge_weights,
    fold_loss,
    geometric_loss,
    object_loss,
)
from objectir.mesh import Mesh
from objectir.warp import Warper, map_boxes, warp_image

SEED = 0
F64 = torch.float64
HYPOTHESIS = settings(max_examples=25, deadline=None, derandomize=True)


def _gen(seed: int = SEED) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _affine_image(h: int, w: int, *, batch: int = 1, channels: int = 3, seed: int = SEED) -> torch.Tensor:
    """Each channel is ``a + b x + c y`` in [0, 1]: bilinear resampling reproduces it exactly."""
    g = _gen(seed)
    coef = torch.rand(batch, channels, 3, generator=g, dtype=F64)
    coef = coef / coef.sum(-1, keepdim=True)
    ys, xs = torch.meshgrid(
        (torch.arange(h, dtype=F64) + 0.5) / h, (torch.arange(w, dtype=F64) + 0.5) / w, indexing="ij"
    )
    return coef[..., 0, None, None] + coef[..., 1, None, None] * xs + coef[..., 2, None, None] * ys


def _rand(*shape: int, seed: int = SEED) -> torch.Tensor:
    return torch.rand(*shape, generator=_gen(seed), dtype=F64)


# A batch of 3 images with 4 box slots: 2, 1 and 0 valid boxes, padded slots hold NaN.
_BOXES = torch.tensor(
    [
        [[2.0, 3.0, 12.0, 14.0], [0.0, 0.0, 0.0, 0.0], [8.0, 1.0, 19.0, 9.0], [0.0, 0.0, 0.0, 0.0]],
        [[0.0, 0.0, 0.0, 0.0], [5.0, 6.0, 15.0, 15.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]],
        [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]],
    ],
    dtype=F64,
)
_VALID = torch.tensor([[True, False, True, False], [False, True, False, False], [False] * 4])


def _padded_boxes() -> torch.Tensor:
    return torch.where(_VALID[..., None], _BOXES, torch.full_like(_BOXES, math.nan))


# ---------------------------------------------------------------------------- object_loss
class TestObjectLoss:
    def test_identity_is_exactly_zero(self):
        """The same image and the same boxes give exactly 0."""
        img = _rand(2, 3, 16, 20)
        boxes = torch.tensor([[[1.0, 2.0, 9.5, 13.0]], [[0.0, 0.0, 20.0, 16.0]]], dtype=F64)
        assert object_loss(img, img, boxes, boxes).item() == 0.0

    @pytest.mark.parametrize("r", [0.5, 0.75, 0.4, 1.25])
    def test_uniform_scaling_is_zero(self, r):
        """Content uniformly rescaled by r (F.interpolate) with boxes scaled by r gives 0."""
        img = _affine_image(24, 32)
        out = F.interpolate(img, scale_factor=r, mode="bilinear", align_corners=False)
        boxes = torch.tensor([[[3.0, 2.0, 20.0, 15.0], [6.5, 5.0, 28.0, 21.0]]], dtype=F64)
        assert object_loss(img, out, boxes, boxes * r).item() < 1e-14

    @pytest.mark.parametrize("size", [(24, 16), (36, 32), (24, 40)])
    def test_squash_or_stretch_is_positive(self, size):
        """A non-uniform resize (width or height only), boxes mapped accordingly, gives a positive loss."""
        img = _affine_image(24, 32)
        out = F.interpolate(img, size=size, mode="bilinear", align_corners=False)
        f = torch.tensor([size[1] / 32, size[0] / 24] * 2, dtype=F64)
        boxes = torch.tensor([[[3.0, 2.0, 20.0, 15.0]]], dtype=F64)
        assert object_loss(img, out, boxes, boxes * f).item() > 1e-4

    def test_misplaced_box_is_positive(self):
        """Shifting the output box off the object makes the loss positive."""
        img = _affine_image(24, 32)
        boxes = torch.tensor([[[3.0, 2.0, 20.0, 15.0]]], dtype=F64)
        shift = torch.tensor([2.0, 0.0, 2.0, 0.0], dtype=F64)
        assert object_loss(img, img, boxes, boxes + shift).item() > 1e-4

    def test_hand_built_zero_padding(self):
        """Constants a (input) and b (output), output box (w/2, 2h): MSE = ((a-b)^2 + a^2 + b^2) / 4."""
        a, b = 0.8, 0.3
        img_in = torch.full((1, 1, 20, 20), a, dtype=F64)
        img_out = torch.full((1, 1, 40, 20), b, dtype=F64)
        box_in = torch.tensor([[[4.0, 4.0, 12.0, 12.0]]], dtype=F64)  # 8 x 8
        box_out = torch.tensor([[[2.0, 4.0, 6.0, 20.0]]], dtype=F64)  # 4 wide, 16 high: same area, s = 1
        expected = ((a - b) ** 2 + a**2 + b**2) / 4
        got = object_loss(img_in, img_out, box_in, box_out, samples=8)
        assert got.item() == pytest.approx(expected, abs=1e-12)

    def test_constant_colour_difference(self):
        """Same boxes, constant images a and b: the loss is (a - b)^2 averaged over channels."""
        img_in = torch.tensor([0.2, 0.6], dtype=F64).view(1, 2, 1, 1).expand(1, 2, 10, 10)
        img_out = torch.tensor([0.5, 0.6], dtype=F64).view(1, 2, 1, 1).expand(1, 2, 10, 10)
        box = torch.tensor([[[1.0, 1.0, 7.0, 9.0]]], dtype=F64)
        assert object_loss(img_in, img_out, box, box).item() == pytest.approx(0.09 / 2, abs=1e-12)

    @pytest.mark.parametrize("n", [0, 1, 5])
    def test_shapes(self, n):
        """Scalar for mean/sum and (B, N) for none, for 0, 1 and many boxes."""
        img = _rand(2, 3, 16, 16)
        xy = _rand(2, n, 2) * 8
        boxes = torch.cat([xy, xy + 4], dim=-1)
        assert object_loss(img, img, boxes, boxes).shape == ()
        assert object_loss(img, img, boxes, boxes, reduction="sum").shape == ()
        assert object_loss(img, img, boxes, boxes, reduction="none").shape == (2, n)

    def test_no_objects_is_zero(self):
        """N = 0, or every box invalid, gives a finite 0."""
        img, out = _rand(2, 3, 16, 16), _rand(2, 3, 16, 8, seed=1)
        empty = torch.zeros(2, 0, 4, dtype=F64)
        assert object_loss(img, out, empty, empty).item() == 0.0
        boxes = torch.tensor([[[1.0, 1.0, 5.0, 5.0]]] * 2, dtype=F64)
        none = torch.zeros(2, 1, dtype=torch.bool)
        assert object_loss(img, out, boxes, boxes * 0.5, none).item() == 0.0

    def test_padding_does_not_change_result(self):
        """A padded batch (NaN in padded rows, mixed counts) equals per-image calls on the valid boxes."""
        img = _rand(3, 3, 16, 20)
        out = _rand(3, 3, 16, 12, seed=1)
        boxes = _padded_boxes()
        boxes_out = boxes * torch.tensor([0.6, 1.0, 0.6, 1.0], dtype=F64)
        per = object_loss(img, out, boxes, boxes_out, _VALID, samples=8, reduction="none")
        means = []
        for i in range(3):
            k = _VALID[i]
            one = object_loss(
                img[i : i + 1], out[i : i + 1], boxes[i : i + 1, k], boxes_out[i : i + 1, k], samples=8
            )
            means.append(one)
            alone = object_loss(
                img[i : i + 1],
                out[i : i + 1],
                boxes[i : i + 1, k],
                boxes_out[i : i + 1, k],
                samples=8,
                reduction="none",
            )
            torch.testing.assert_close(per[i, k], alone[0])
            assert bool((per[i, ~k] == 0).all())
        total = object_loss(img, out, boxes, boxes_out, _VALID, samples=8)
        torch.testing.assert_close(total, torch.stack(means).mean())

    def test_reductions(self):
        """mean = per-image mean over valid objects then batch mean; sum = per-image sum then batch mean."""
        img, out = _rand(3, 3, 16, 20), _rand(3, 3, 16, 12, seed=1)
        boxes = _padded_boxes()
        bo = boxes * 0.7
        per = object_loss(img, out, boxes, bo, _VALID, reduction="none")
        counts = _VALID.sum(1).clamp(min=1)
        torch.testing.assert_close(object_loss(img, out, boxes, bo, _VALID), (per.sum(1) / counts).mean())
        torch.testing.assert_close(
            object_loss(img, out, boxes, bo, _VALID, reduction="sum"), per.sum(1).mean()
        )

    def test_vanished_box_is_finite(self):
        """A valid object whose output box has zero width gives a finite loss and finite gradients."""
        img = _rand(1, 3, 16, 16)
        box = torch.tensor([[[2.0, 2.0, 10.0, 10.0]]], dtype=F64)
        box_out = torch.tensor([[[5.0, 2.0, 5.0, 10.0]]], dtype=F64, requires_grad=True)
        out = img.clone().requires_grad_()
        loss = object_loss(img, out, box, box_out)
        loss.backward()
        assert math.isfinite(loss.item())
        assert bool(torch.isfinite(box_out.grad).all()) and bool(torch.isfinite(out.grad).all())

    def test_gradient_reaches_output_and_boxes(self):
        """Gradients w.r.t. the output image and every coordinate of boxes_out are non-zero."""
        img = _rand(1, 3, 16, 16)
        out = _rand(1, 3, 16, 10, seed=1).requires_grad_()
        box = torch.tensor([[[2.0, 3.0, 11.0, 12.0]]], dtype=F64)
        box_out = (box * torch.tensor([0.6, 1.0, 0.6, 1.0], dtype=F64) + 0.3).requires_grad_()
        object_loss(img, out, box, box_out).backward()
        assert out.grad.abs().sum() > 0
        assert bool((box_out.grad.abs() > 0).all())

    def test_gradcheck(self):
        """float64 gradcheck w.r.t. the output image and boxes_out (small sizes)."""
        img = _rand(1, 2, 10, 12)
        out = _rand(1, 2, 9, 8, seed=1).requires_grad_()
        box_in = torch.tensor([[[1.0, 1.5, 7.3, 8.2], [2.2, 0.7, 9.1, 5.3]]], dtype=F64)
        box_out = torch.tensor([[[0.6, 1.1, 5.3, 7.9], [1.7, 2.1, 6.9, 4.4]]], dtype=F64, requires_grad=True)
        valid = torch.tensor([[True, True]])
        assert torch.autograd.gradcheck(
            lambda o, b: object_loss(img, o, box_in, b, valid, samples=4), (out, box_out)
        )

    def test_keeps_dtype(self):
        """float32 inputs give a float32 loss (nothing is cast behind the caller's back)."""
        img = torch.rand(1, 3, 8, 8, generator=_gen())
        box = torch.tensor([[[1.0, 1.0, 6.0, 6.0]]])
        assert object_loss(img, img, box, box).dtype == torch.float32

    @HYPOTHESIS
    @given(
        h=st.integers(10, 24),
        w=st.integers(10, 24),
        r=st.sampled_from([0.5, 0.625, 0.75, 0.8]),
        fx=st.tuples(st.floats(0, 1), st.floats(0, 1)),
        fy=st.tuples(st.floats(0, 1), st.floats(0, 1)),
    )
    def test_uniform_scaling_zero_invariant(self, h, w, r, fx, fy):
        """For any size, reduction factor and interior box, uniform rescaling gives loss ~ 0."""
        img = _affine_image(h, w)
        out = F.interpolate(img, scale_factor=r, mode="bilinear", align_corners=False)
        h2, w2 = out.shape[-2:]
        # keep the box where both images are sampled at interior points: [0.5 / r, (n' - 0.5) / r]
        lo_x, hi_x = 0.5 / r, (w2 - 0.5) / r
        lo_y, hi_y = 0.5 / r, (h2 - 0.5) / r
        x1, x2 = sorted(lo_x + (hi_x - lo_x) * f for f in fx)
        y1, y2 = sorted(lo_y + (hi_y - lo_y) * f for f in fy)
        if x2 - x1 < 1 or y2 - y1 < 1:
            x1, x2, y1, y2 = lo_x, hi_x, lo_y, hi_y
        box = torch.tensor([[[x1, y1, x2, y2]]], dtype=F64)
        assert object_loss(img, out, box, box * r, samples=8).item() < 1e-14

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"input_image": torch.zeros(3, 8, 8)}, ShapeError, "input_image"),
            ({"output_image": torch.zeros(1, 2, 8, 8)}, ShapeError, "output_image"),
            ({"output_image": torch.zeros(1, 3, 8, 8, dtype=torch.uint8)}, TypeError, "output_image"),
            ({"boxes_in": torch.zeros(1, 4)}, ShapeError, "boxes_in"),
            ({"boxes_out": torch.zeros(1, 2, 4)}, ShapeError, "boxes_out"),
            ({"boxes_out": [[[0, 0, 1, 1]]]}, TypeError, "boxes_out"),
            ({"valid": torch.ones(1, 1)}, TypeError, "valid"),
            ({"valid": torch.ones(1, 2, dtype=torch.bool)}, ShapeError, "valid"),
            ({"boxes_in": torch.tensor([[[4.0, 1.0, 2.0, 5.0]]])}, ValueError, "boxes_in"),
            ({"boxes_out": torch.tensor([[[math.inf, 1.0, 2.0, 5.0]]])}, ValueError, "boxes_out"),
            ({"samples": 0}, ValueError, "samples"),
            ({"reduction": "max"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, kwargs, exc, match):
        """Bad inputs raise the documented error naming the argument."""
        args = {
            "input_image": torch.zeros(1, 3, 8, 8),
            "output_image": torch.zeros(1, 3, 8, 4),
            "boxes_in": torch.tensor([[[1.0, 1.0, 5.0, 5.0]]]),
            "boxes_out": torch.tensor([[[0.5, 1.0, 2.5, 5.0]]]),
        }
        args.update(kwargs)
        with pytest.raises(exc, match=match):
            object_loss(**args)


# ---------------------------------------------------------------------------- edge_weights
class TestEdgeWeights:
    MESH = Mesh.rigid(8, 8, grid=(2, 2), dtype=F64)  # vertices at 0, 4, 8

    def _beta(self, box, mode, **kw):
        return edge_weights(torch.tensor([[box]], dtype=F64), None, self.MESH, mode=mode, **kw)

    @pytest.mark.parametrize(("mode", "expected"), [("fraction", 0.75), ("midpoint", 1.0), ("all", 0.0)])
    def test_modes_hand_values(self, mode, expected):
        """Box [0, 0, 3, 4] covers 3/4 of the top-left horizontal edge: fraction .75, midpoint 1, all 0."""
        beta_u, beta_v = self._beta([0.0, 0.0, 3.0, 4.0], mode)
        assert beta_u[0, 0, 0].item() == expected
        assert beta_u[0, 1, 0].item() == expected  # y = 4 lies on the closed box's bottom side
        assert beta_u[0, 2].tolist() == [0.0, 0.0]
        assert beta_v[0, 0].tolist() == [1.0, 0.0, 0.0]  # x = 0 inside, x = 4 and 8 outside
        assert beta_v[0, 1].tolist() == [0.0, 0.0, 0.0]

    def test_all_mode_cell_edges(self):
        """In 'all' mode a box over exactly one cell gives its four edges weight 1 and no other edge."""
        beta_u, beta_v = self._beta([0.0, 0.0, 4.0, 4.0], "all")
        assert beta_u[0].tolist() == [[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]
        assert beta_v[0].tolist() == [[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]]

    def test_union_of_boxes(self):
        """An edge covered by two touching boxes together (neither alone) is inside the union."""
        boxes = torch.tensor([[[0.0, 0.0, 2.0, 1.0], [2.0, 0.0, 4.0, 1.0]]], dtype=F64)
        beta_u, _ = edge_weights(boxes, None, self.MESH, mode="all")
        assert beta_u[0, 0, 0].item() == 1.0
        single, _ = edge_weights(boxes[:, :1], None, self.MESH, mode="all")
        assert single[0, 0, 0].item() == 0.0

    def test_small_object_weighs_in_fraction_mode(self):
        """An object smaller than a cell that crosses a grid line gets a soft weight only in 'fraction'."""
        box = [3.0, 3.0, 5.0, 5.0]  # 2 x 2 around the centre vertex (4, 4)
        assert sum(b.sum().item() for b in self._beta(box, "fraction")) == pytest.approx(1.0)  # 4 edges x 1/4
        assert sum(b.sum().item() for b in self._beta(box, "all")) == 0.0

    @pytest.mark.parametrize("grid", [(1, 1), (2, 3), (8, 8)])
    @pytest.mark.parametrize("n", [0, 1, 4])
    def test_shapes(self, grid, n):
        """beta_u is (B, U+1, V) and beta_v (B, U, V+1) in [0, 1], for 0, 1 and many boxes."""
        mesh = Mesh.rigid(16, 24, grid=grid)
        xy = torch.rand(3, n, 2, generator=_gen()) * 12
        beta_u, beta_v = edge_weights(torch.cat([xy, xy + 6], -1), None, mesh)
        u, v = grid
        assert beta_u.shape == (3, u + 1, v) and beta_v.shape == (3, u, v + 1)
        assert bool(((beta_u >= 0) & (beta_u <= 1)).all()) and bool(((beta_v >= 0) & (beta_v <= 1)).all())

    def test_no_boxes_is_zero(self):
        """N = 0 (or every box invalid) gives all-zero weights."""
        beta_u, beta_v = edge_weights(torch.zeros(2, 0, 4), None, self.MESH)
        assert beta_u.abs().sum() == 0 and beta_v.abs().sum() == 0 and beta_u.shape[0] == 2
        boxes = torch.tensor([[[0.0, 0.0, 8.0, 8.0]]])
        beta_u, _ = edge_weights(boxes, torch.tensor([[False]]), self.MESH)
        assert beta_u.abs().sum() == 0

    def test_padding_does_not_change_result(self):
        """Padded NaN rows are ignored: the batch equals per-image calls on the valid boxes."""
        mesh = Mesh.rigid(16, 20, grid=(4, 5), dtype=F64)
        boxes = _padded_boxes()
        for mode in ("fraction", "midpoint", "all"):
            beta_u, beta_v = edge_weights(boxes, _VALID, mesh, mode=mode)
            for i in range(3):
                bu, bv = edge_weights(boxes[i : i + 1, _VALID[i]], None, mesh, mode=mode)
                assert torch.equal(beta_u[i], bu[0]) and torch.equal(beta_v[i], bv[0])

    def test_importance_alone_and_with_boxes(self):
        """A constant importance 0.3 gives beta 0.3 everywhere; with boxes, beta is the maximum of both."""
        imp = torch.full((1, 1, 8, 8), 0.3, dtype=F64)
        beta_u, beta_v = edge_weights(None, None, self.MESH, importance=imp)
        torch.testing.assert_close(beta_u, torch.full_like(beta_u, 0.3))
        torch.testing.assert_close(beta_v, torch.full_like(beta_v, 0.3))
        box = torch.tensor([[[0.0, 0.0, 4.0, 4.0]]], dtype=F64)
        beta_u, _ = edge_weights(box, None, self.MESH, mode="all", importance=imp)
        assert beta_u[0].tolist() == [[1.0, 0.3], [1.0, 0.3], [0.3, 0.3]]

    def test_importance_any_resolution(self):
        """The importance map is read in normalised coordinates, whatever its resolution."""
        imp = torch.zeros(1, 1, 4, 4, dtype=F64)
        imp[..., :2] = 1.0  # left half of the image
        _, beta_v = edge_weights(None, None, self.MESH, importance=imp)
        assert beta_v[0, :, 0].tolist() == [1.0, 1.0]
        assert beta_v[0, :, 2].tolist() == [0.0, 0.0]

    def test_importance_gradient(self):
        """beta is differentiable w.r.t. the importance map."""
        imp = _rand(1, 1, 8, 8).requires_grad_()
        beta_u, beta_v = edge_weights(None, None, self.MESH, importance=imp)
        (beta_u.sum() + beta_v.sum()).backward()
        assert imp.grad.abs().sum() > 0

    def test_mesh_batch_broadcast(self):
        """A batch-1 mesh serves a batch of boxes."""
        boxes = torch.tensor([[[0.0, 0.0, 4.0, 4.0]], [[4.0, 4.0, 8.0, 8.0]]])
        beta_u, _ = edge_weights(boxes, None, Mesh.rigid(8, 8, grid=(2, 2)), mode="all")
        assert beta_u[0].tolist() == [[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]
        assert beta_u[1].tolist() == [[0.0, 0.0], [0.0, 1.0], [0.0, 1.0]]

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"mesh_in": torch.zeros(1, 3, 3, 2)}, TypeError, "mesh_in"),
            ({"boxes": torch.zeros(2, 4)}, ShapeError, "boxes"),
            ({"boxes": None}, ValueError, "boxes or importance"),
            ({"valid": torch.ones(1, 2, dtype=torch.bool)}, ShapeError, "valid"),
            ({"mode": "any"}, ValueError, "mode"),
            ({"mode": "all", "samples": 1}, ValueError, "samples"),
            ({"samples": 2.5}, TypeError, "samples"),
            ({"importance": torch.full((1, 1, 8, 8), 2.0)}, ValueError, "importance"),
            ({"importance": torch.zeros(1, 3, 8, 8)}, ShapeError, "importance"),
            ({"importance": torch.zeros(3, 1, 8, 8)}, ShapeError, "batches"),
            ({"boxes": torch.tensor([[[0.0, math.nan, 1.0, 1.0]]])}, ValueError, "boxes"),
        ],
    )
    def test_bad_inputs(self, kwargs, exc, match):
        """Bad inputs raise the documented error naming the argument."""
        args = {"boxes": torch.tensor([[[0.0, 0.0, 4.0, 4.0]], [[1.0, 1.0, 2.0, 2.0]]]), "valid": None}
        args["mesh_in"] = Mesh.rigid(8, 8, grid=(2, 2))
        args.update(kwargs)
        with pytest.raises(exc, match=match):
            edge_weights(**args)


# ---------------------------------------------------------------------------- geometric_loss
def _ones_beta(grid: tuple[int, int], batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    u, v = grid
    return torch.ones(batch, u + 1, v, dtype=F64), torch.ones(batch, u, v + 1, dtype=F64)


class TestGeometricLoss:
    def test_uniform_scaling_is_zero(self):
        """mesh_out = s * rigid_in with the adaptive s (and any translation) gives 0."""
        m_in = Mesh.rigid(32, 32, grid=(4, 4), dtype=F64)
        s = math.sqrt(16 / 32)
        m_out = Mesh(m_in.vertices * s + torch.tensor([3.0, -1.0], dtype=F64), (32, 16))
        assert geometric_loss(m_in, m_out, *_ones_beta((4, 4))).item() < 1e-9

    def test_identity_is_exactly_zero(self):
        """Identical meshes with scale 1 give exactly 0 (the smoothed norm is exact at 0)."""
        m = Mesh.rigid(24, 36, grid=(3, 4))
        beta = (torch.ones(1, 4, 4), torch.ones(1, 3, 5))
        assert geometric_loss(m, m, *beta, scale=1.0).item() == 0.0
        assert geometric_loss(m, Mesh.rigid(12, 18, grid=(3, 4)), *beta).item() == 0.0

    def test_rigid_narrower_hand_value(self):
        """A rigid output of half the width: every weighted edge pays |s e - e'| as computed by hand."""
        m_in = Mesh.rigid(32, 32, grid=(4, 4), dtype=F64)
        m_out = Mesh.rigid(32, 16, grid=(4, 4), dtype=F64)
        s = math.sqrt(0.5)
        expected = 20 * abs(8 * s - 4) + 20 * abs(8 * s - 8)  # 20 horizontal, 20 vertical edges
        got = geometric_loss(m_in, m_out, *_ones_beta((4, 4)))
        assert got.item() == pytest.approx(expected, abs=1e-4)

    def test_rigid_narrower_positive_with_boxes(self):
        """With object boxes, a rigid (uniformly squashed) output mesh pays a positive loss."""
        m_in = Mesh.rigid(32, 32, grid=(4, 4))
        beta = edge_weights(torch.tensor([[[4.0, 4.0, 20.0, 28.0]]]), None, m_in)
        assert geometric_loss(m_in, Mesh.rigid(32, 16, grid=(4, 4)), *beta).item() > 1.0

    def test_no_boxes_is_zero(self):
        """With no boxes every beta is 0 and any output mesh, however wild, gives 0."""
        m_in = Mesh.rigid(32, 32, grid=(4, 4))
        beta = edge_weights(torch.zeros(1, 0, 4), None, m_in)
        wild = Mesh.rigid(32, 16, grid=(4, 4)).deform(torch.randn(1, 5, 5, 2, generator=_gen()) * 5)
        assert geometric_loss(m_in, wild, *beta).item() == 0.0
        assert geometric_loss(m_in, wild, *beta, reduction="mean").item() == 0.0

    def test_fixed_scale(self):
        """scale=1 asks edges to keep their input length; a (B,) tensor sets s per image."""
        m_in = Mesh.rigid(16, 16, grid=(2, 2), dtype=F64)
        m_out = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64)
        beta = _ones_beta((2, 2))
        # horizontal edges 8 -> 4 (6 edges), vertical edges unchanged
        assert geometric_loss(m_in, m_out, *beta, scale=1.0).item() == pytest.approx(24.0, abs=1e-4)
        m2 = Mesh.cat([m_out, m_out])
        per = geometric_loss(m_in, m2, *beta, scale=torch.tensor([1.0, 0.5], dtype=F64), reduction="none")
        assert per.tolist() == pytest.approx([24.0, 24.0], abs=1e-4)  # s = 0.5: vertical 4 vs 8

    def test_reductions(self):
        """sum is the per-image Eq. 3 averaged over the batch; mean divides each by the sum of beta."""
        m_in = Mesh.rigid(16, 16, grid=(2, 2), dtype=F64)
        m_out = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64, batch=2)
        bu = torch.stack([torch.ones(3, 2), torch.zeros(3, 2)]).to(F64)
        bv = torch.stack([torch.full((2, 3), 0.5), torch.zeros(2, 3)]).to(F64)
        per = geometric_loss(m_in, m_out, bu, bv, reduction="none")
        assert per.shape == (2,) and per[1].item() == 0.0
        torch.testing.assert_close(geometric_loss(m_in, m_out, bu, bv), per.mean())
        torch.testing.assert_close(geometric_loss(m_in, m_out, bu, bv, reduction="mean"), per[0] / 9.0 / 2)

    def test_padding_does_not_change_result(self):
        """Weights from a padded batch give the per-image results of separate calls."""
        m_in = Mesh.rigid(16, 20, grid=(4, 5), dtype=F64)
        motion = torch.randn(3, 5, 6, 2, generator=_gen(), dtype=F64)
        m_out = Mesh.rigid(16, 12, grid=(4, 5), dtype=F64, batch=3).deform(motion)
        per = geometric_loss(m_in, m_out, *edge_weights(_padded_boxes(), _VALID, m_in), reduction="none")
        for i in range(3):
            beta = edge_weights(_BOXES[i : i + 1, _VALID[i]], None, m_in)
            torch.testing.assert_close(per[i], geometric_loss(m_in, m_out[i], *beta))

    @pytest.mark.parametrize("which", ["out", "in"])
    def test_gradcheck(self, which):
        """float64 gradcheck w.r.t. the output (or input) mesh vertices."""
        m_in = Mesh.rigid(12, 12, grid=(2, 3), dtype=F64)
        m_out = Mesh.rigid(12, 8, grid=(2, 3), dtype=F64).deform(
            torch.randn(1, 3, 4, 2, generator=_gen(), dtype=F64)
        )
        beta_u, beta_v = _rand(1, 3, 3), _rand(1, 2, 4, seed=1)
        if which == "out":
            verts = m_out.vertices.clone().requires_grad_()
            fn = lambda x: geometric_loss(m_in, Mesh(x, m_out.size), beta_u, beta_v)  # noqa: E731
        else:
            verts = m_in.vertices.clone().requires_grad_()
            fn = lambda x: geometric_loss(Mesh(x, m_in.size), m_out, beta_u, beta_v)  # noqa: E731
        assert torch.autograd.gradcheck(fn, (verts,))

    def test_gradient_finite_at_zero(self):
        """At a perfect match the gradient is finite (and zero)."""
        m_in = Mesh.rigid(16, 16, grid=(2, 2))
        verts = Mesh.rigid(8, 8, grid=(2, 2)).vertices.clone().requires_grad_()
        geometric_loss(m_in, Mesh(verts, (8, 8)), torch.ones(1, 3, 2), torch.ones(1, 2, 3)).backward()
        assert bool(torch.isfinite(verts.grad).all()) and verts.grad.abs().max() == 0

    @HYPOTHESIS
    @given(
        h=st.integers(4, 64),
        w=st.integers(4, 64),
        h2=st.integers(2, 64),
        w2=st.integers(2, 64),
        u=st.integers(1, 6),
        v=st.integers(1, 6),
        tx=st.floats(-10, 10),
        ty=st.floats(-10, 10),
    )
    def test_scaled_translated_zero_invariant(self, h, w, h2, w2, u, v, tx, ty):
        """For any sizes and grids, s * rigid_in + t with the adaptive s gives loss ~ 0."""
        m_in = Mesh.rigid(h, w, grid=(u, v), dtype=F64)
        s = math.sqrt(h2 * w2 / (h * w))
        m_out = Mesh(m_in.vertices * s + torch.tensor([tx, ty], dtype=F64), (h2, w2))
        beta_u = torch.rand(1, u + 1, v, generator=_gen(), dtype=F64)
        beta_v = torch.rand(1, u, v + 1, generator=_gen(), dtype=F64)
        assert geometric_loss(m_in, m_out, beta_u, beta_v).item() < 1e-7

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"mesh_out": Mesh.rigid(8, 4, grid=(2, 3))}, ShapeError, "mesh_in and mesh_out"),
            ({"mesh_in": "rigid"}, TypeError, "mesh_in"),
            ({"beta_u": torch.ones(1, 2, 2)}, ShapeError, "beta_u"),
            ({"beta_v": torch.ones(1, 3, 2)}, ShapeError, "beta_v"),
            ({"beta_v": torch.full((1, 2, 3), math.nan)}, ValueError, "beta_v"),
            ({"beta_u": torch.ones(3, 3, 2), "beta_v": torch.ones(2, 2, 3)}, ShapeError, "batches"),
            ({"scale": -1.0}, ValueError, "scale"),
            ({"scale": torch.ones(2, 2)}, ShapeError, "scale"),
            ({"scale": torch.tensor([0.0])}, ValueError, "scale"),
            ({"reduction": "avg"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, kwargs, exc, match):
        """Bad inputs raise the documented error naming the argument."""
        args = {
            "mesh_in": Mesh.rigid(8, 8, grid=(2, 2)),
            "mesh_out": Mesh.rigid(8, 4, grid=(2, 2)),
            "beta_u": torch.ones(1, 3, 2),
            "beta_v": torch.ones(1, 2, 3),
        }
        args.update(kwargs)
        with pytest.raises(exc, match=match):
            geometric_loss(**args)


# ---------------------------------------------------------------------------- boundary_loss
def _move(mesh: Mesh, i: int, j: int, dx: float, dy: float) -> Mesh:
    motion = torch.zeros_like(mesh.vertices)
    motion[:, i, j] = torch.tensor([dx, dy], dtype=mesh.dtype)
    return mesh.deform(motion)


class TestBoundaryLoss:
    @pytest.mark.parametrize("size", [(32, 16), (16, 32), (20, 50), (7, 3)])
    @pytest.mark.parametrize("grid", [(1, 1), (4, 4), (3, 5)])
    def test_rigid_is_zero(self, size, grid):
        """Any rigid output mesh (width, height or both changed) gives exactly 0."""
        assert boundary_loss(Mesh.rigid(*size, grid=grid, batch=2)).item() == 0.0

    def test_off_edge_is_positive(self):
        """A top-row vertex moved 1 px off its side pays 1; a left-column vertex moved 2 px in x pays 2."""
        m = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64)
        assert boundary_loss(_move(m, 0, 1, 0.0, 1.0)).item() == pytest.approx(1.0)
        assert boundary_loss(_move(m, 1, 0, -2.0, 0.0)).item() == pytest.approx(2.0)
        assert boundary_loss(_move(m, 2, 1, 0.0, -1.5)).item() == pytest.approx(1.5)  # bottom row

    def test_relu_inactive_within_d(self):
        """Sliding along the side is free up to d_u = W/(2V) (d_v = H/(2U)) and linear beyond."""
        m = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64)  # d_u = 2, d_v = 4
        assert boundary_loss(_move(m, 0, 1, 1.9, 0.0)).item() == 0.0
        assert boundary_loss(_move(m, 0, 1, -3.0, 0.0)).item() == pytest.approx(1.0)
        assert boundary_loss(_move(m, 1, 2, 0.0, 3.9)).item() == 0.0
        assert boundary_loss(_move(m, 1, 2, 0.0, 4.5)).item() == pytest.approx(0.5)

    def test_corner_counts_in_both(self):
        """A corner is on a row and a column: moved (3, 0) with d_u = 2 it pays relu(3-2) + |3| = 4."""
        m = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64)
        assert boundary_loss(_move(m, 0, 0, 3.0, 0.0)).item() == pytest.approx(4.0)
        assert boundary_loss(_move(m, 2, 2, 1.0, 1.0)).item() == pytest.approx(2.0)

    def test_interior_vertices_are_free(self):
        """Moving interior vertices costs nothing."""
        m = Mesh.rigid(16, 16, grid=(4, 4))
        motion = torch.zeros(1, 5, 5, 2)
        motion[:, 1:-1, 1:-1] = torch.randn(1, 3, 3, 2, generator=_gen()) * 3
        assert boundary_loss(m.deform(motion)).item() == 0.0

    def test_height_resizing_symmetric(self):
        """Transposing a deformation (height resizing) transposes the loss terms: the value is the same."""
        m = Mesh.rigid(12, 20, grid=(3, 5), dtype=F64)
        motion = torch.randn(1, 4, 6, 2, generator=_gen(), dtype=F64) * 4
        mt = Mesh.rigid(20, 12, grid=(5, 3), dtype=F64).deform(motion.transpose(1, 2).flip(-1))
        torch.testing.assert_close(boundary_loss(m.deform(motion)), boundary_loss(mt))

    def test_reductions(self):
        """sum: per image then batch mean; mean divides by 2(U+1) + 2(V+1); none gives (B,)."""
        m = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64, batch=2)
        motion = torch.zeros(2, 3, 3, 2, dtype=F64)
        motion[0, 0, 1, 1] = 3.0
        moved = m.deform(motion)
        assert boundary_loss(moved, reduction="none").tolist() == [3.0, 0.0]
        assert boundary_loss(moved).item() == pytest.approx(1.5)
        assert boundary_loss(moved, reduction="mean").item() == pytest.approx(3.0 / 12 / 2)

    def test_gradcheck(self):
        """float64 gradcheck w.r.t. the output mesh vertices."""
        m = Mesh.rigid(12, 10, grid=(3, 2), dtype=F64)
        # displacements away from the kinks of |.| and relu(|.| - d)
        motion = 0.5 + torch.rand(1, 4, 3, 2, generator=_gen(), dtype=F64) * 3
        verts = (m.vertices + motion).requires_grad_()
        assert torch.autograd.gradcheck(lambda x: boundary_loss(Mesh(x, m.size)), (verts,))

    @HYPOTHESIS
    @given(
        h=st.integers(2, 96),
        w=st.integers(2, 96),
        u=st.integers(1, 8),
        v=st.integers(1, 8),
        frac=st.floats(-0.99, 0.99),
    )
    def test_sliding_within_half_cell_is_zero(self, h, w, u, v, frac):
        """For any size and grid, rigid plus sliding boundary vertices along their side by < d is 0."""
        m = Mesh.rigid(h, w, grid=(u, v), dtype=F64)
        motion = torch.zeros_like(m.vertices)
        motion[:, 0, 1:-1, 0] = frac * w / (2 * v)
        motion[:, -1, 1:-1, 0] = -frac * w / (2 * v)
        motion[:, 1:-1, 0, 1] = frac * h / (2 * u)
        motion[:, 1:-1, -1, 1] = -frac * h / (2 * u)
        assert boundary_loss(m.deform(motion)).item() == 0.0

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"mesh_out": torch.zeros(1, 3, 3, 2)}, TypeError, "mesh_out"),
            ({"reduction": "x"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, kwargs, exc, match):
        """Bad inputs raise the documented error naming the argument."""
        args = {"mesh_out": Mesh.rigid(8, 8, grid=(2, 2))}
        args.update(kwargs)
        with pytest.raises(exc, match=match):
            boundary_loss(**args)


# ---------------------------------------------------------------------------- modules
def _defaults(fn) -> dict:
    return {k: p.default for k, p in inspect.signature(fn).parameters.items() if p.default is not p.empty}


class TestObjectLossModule:
    def test_equals_function(self):
        """ObjectLoss(...)(args) == object_loss(args, ...)."""
        img, out = _rand(3, 3, 16, 20), _rand(3, 3, 16, 12, seed=1)
        boxes = _padded_boxes()
        for kw in ({}, {"samples": 5, "reduction": "none"}, {"reduction": "sum"}):
            torch.testing.assert_close(
                ObjectLoss(**kw)(img, out, boxes, boxes * 0.6, _VALID),
                object_loss(img, out, boxes, boxes * 0.6, _VALID, **kw),
            )

    def test_same_defaults(self):
        """The module's defaults are the function's."""
        fn = _defaults(object_loss)
        assert _defaults(ObjectLoss.__init__) == {k: fn[k] for k in ("samples", "reduction")}
        assert "samples=32" in repr(ObjectLoss())

    def test_bad_options(self):
        """Bad options raise at construction."""
        with pytest.raises(ValueError, match="reduction"):
            ObjectLoss(reduction="avg")
        with pytest.raises(ValueError, match="samples"):
            ObjectLoss(samples=0)


class TestGeometricLossModule:
    def test_equals_function(self):
        """GeometricLoss(...)(args) == geometric_loss(args, ...)."""
        m_in = Mesh.rigid(16, 16, grid=(2, 2), dtype=F64)
        m_out = Mesh.rigid(16, 8, grid=(2, 2), dtype=F64).deform(
            torch.randn(1, 3, 3, 2, generator=_gen(), dtype=F64)
        )
        beta = _rand(1, 3, 2), _rand(1, 2, 3, seed=1)
        for kw in ({}, {"scale": 0.8}, {"reduction": "mean"}, {"scale": torch.tensor([0.6], dtype=F64)}):
            torch.testing.assert_close(
                GeometricLoss(**kw)(m_in, m_out, *beta), geometric_loss(m_in, m_out, *beta, **kw)
            )

    def test_same_defaults(self):
        """The module's defaults are the function's."""
        fn = _defaults(geometric_loss)
        assert _defaults(GeometricLoss.__init__) == {k: fn[k] for k in ("scale", "reduction")}

    def test_bad_options(self):
        """Bad options raise at construction."""
        with pytest.raises(ValueError, match="scale"):
            GeometricLoss(scale=0.0)
        with pytest.raises(ValueError, match="reduction"):
            GeometricLoss(reduction="avg")


class TestBoundaryLossModule:
    def test_equals_function(self):
        """BoundaryLoss(...)(mesh) == boundary_loss(mesh, ...)."""
        m = Mesh.rigid(16, 8, grid=(2, 2)).deform(torch.randn(2, 3, 3, 2, generator=_gen()) * 3)
        for red in ("sum", "mean", "none"):
            torch.testing.assert_close(BoundaryLoss(red)(m), boundary_loss(m, reduction=red))

    def test_same_defaults(self):
        """The module's defaults are the function's."""
        assert _defaults(BoundaryLoss.__init__) == _defaults(boundary_loss)

    def test_bad_options(self):
        """Bad options raise at construction."""
        with pytest.raises(ValueError, match="reduction"):
            BoundaryLoss(reduction="max")


class TestObjectIRLoss:
    def _setup(self):
        img = _rand(3, 3, 16, 20)
        m_in = Mesh.rigid(16, 20, grid=(4, 5), dtype=F64)
        motion = torch.randn(3, 5, 6, 2, generator=_gen(), dtype=F64) * 0.4
        m_out = Mesh.rigid(16, 12, grid=(4, 5), dtype=F64, batch=3).deform(motion)
        return img, m_in, m_out

    def test_keys_and_weighted_sum(self):
        """forward returns scalar total/object/geometric/boundary with total = the weighted sum."""
        img, m_in, m_out = self._setup()
        loss = ObjectIRLoss(lambda_o=2.0, lambda_g=0.5, lambda_b=0.25)
        out = loss(img, _padded_boxes(), _VALID, m_in, m_out)
        assert set(out) == {"total", "object", "geometric", "boundary"}
        assert all(v.shape == () for v in out.values())
        expected = 2.0 * out["object"] + 0.5 * out["geometric"] + 0.25 * out["boundary"]
        torch.testing.assert_close(out["total"], expected)

    def test_weighted_is_the_total(self):
        """weighted() is the total's weighting (Eq. 1), reusable on terms computed elsewhere."""
        img, m_in, m_out = self._setup()
        loss = ObjectIRLoss(lambda_o=2.0, lambda_g=0.5, lambda_b=0.25)
        out = loss(img, _padded_boxes(), _VALID, m_in, m_out)
        assert torch.equal(loss.weighted(out["object"], out["geometric"], out["boundary"]), out["total"])
        one = torch.tensor(1.0, dtype=F64)
        assert float(loss.weighted(one, 2 * one, 4 * one)) == 2.0 + 1.0 + 1.0

    def test_matches_components(self):
        """Each term equals the function applied to the warped image and the mapped boxes."""
        img, m_in, m_out = self._setup()
        boxes = _padded_boxes()
        out = ObjectIRLoss(samples=8, beta_mode="all")(img, boxes, _VALID, m_in, m_out)
        clean = torch.where(_VALID[..., None], boxes, torch.tensor([0.0, 0.0, 1.0, 1.0], dtype=F64))
        warped = warp_image(img, m_in, m_out)
        mapped = map_boxes(clean, m_in, m_out)
        torch.testing.assert_close(out["object"], object_loss(img, warped, clean, mapped, _VALID, samples=8))
        beta = edge_weights(boxes, _VALID, m_in, mode="all")
        torch.testing.assert_close(out["geometric"], geometric_loss(m_in, m_out, *beta))
        torch.testing.assert_close(out["boundary"], boundary_loss(m_out))

    def test_identity_is_zero(self):
        """Retargeting to the same size with the rigid mesh costs nothing."""
        img = _rand(2, 3, 16, 16)
        m = Mesh.rigid(16, 16, grid=(4, 4), dtype=F64)
        boxes = torch.tensor([[[2.0, 2.0, 10.0, 12.0]], [[4.0, 1.0, 15.0, 9.0]]], dtype=F64)
        out = ObjectIRLoss()(img, boxes, None, m, m)
        assert out["total"].item() < 1e-9

    def test_no_objects_uniform_squash_is_zero(self):
        """Without objects a rigid squash is free: object, geometric and boundary are all 0."""
        img = _rand(2, 3, 16, 16)
        out = ObjectIRLoss()(img, torch.zeros(2, 0, 4), None, Mesh.rigid(16, 16), Mesh.rigid(16, 8, batch=2))
        assert out["total"].item() == 0.0 and out["object"].item() == 0.0

    def test_gradient_reaches_mesh(self):
        """total is differentiable w.r.t. the deformed mesh vertices."""
        img, m_in, m_out = self._setup()
        verts = m_out.vertices.clone().requires_grad_()
        ObjectIRLoss()(img, _padded_boxes(), _VALID, m_in, Mesh(verts, m_out.size))["total"].backward()
        assert bool(torch.isfinite(verts.grad).all()) and verts.grad.abs().sum() > 0

    def test_custom_warper_and_importance(self):
        """A given warper is used for the image, and importance reaches the edge weights."""
        img, m_in, m_out = self._setup()
        empty = torch.zeros(3, 0, 4, dtype=F64)
        nearest = Warper(mode="nearest")
        loss = ObjectIRLoss()
        a = loss(img, _padded_boxes(), _VALID, m_in, m_out, warper=nearest)
        warped = nearest(img, m_in, m_out)
        clean = torch.where(_VALID[..., None], _padded_boxes(), torch.tensor([0.0, 0.0, 1.0, 1.0], dtype=F64))
        expected = object_loss(img, warped, clean, map_boxes(clean, m_in, m_out), _VALID)
        torch.testing.assert_close(a["object"], expected)
        imp = torch.ones(1, 1, 16, 20, dtype=F64)
        b = loss(img, empty, None, m_in, m_out, importance=imp)
        torch.testing.assert_close(b["geometric"], geometric_loss(m_in, m_out, *_ones_beta((4, 5))))

    def test_padding_does_not_change_result(self):
        """The batch result is the mean of per-image results on the valid boxes alone."""
        img, m_in, m_out = self._setup()
        loss = ObjectIRLoss(samples=8)
        full = loss(img, _padded_boxes(), _VALID, m_in, m_out)
        parts = [loss(img[i : i + 1], _BOXES[i : i + 1, _VALID[i]], None, m_in, m_out[i]) for i in range(3)]
        for key in full:
            torch.testing.assert_close(full[key], torch.stack([p[key] for p in parts]).mean())

    def test_device_and_dtype_follow_inputs(self, device):
        """Every term stays on the inputs' device and dtype (float32), and backward works there."""
        img = torch.rand(2, 3, 16, 16, generator=_gen()).to(device)
        boxes = torch.tensor([[[2.0, 2.0, 10.0, 12.0]], [[0.0, 0.0, 0.0, 0.0]]], device=device)
        valid = torch.tensor([[True], [False]], device=device)
        m_in = Mesh.rigid(16, 16, grid=(4, 4), device=device)
        motion = (torch.randn(2, 5, 5, 2, generator=_gen()) * 0.3).to(device).requires_grad_()
        m_out = Mesh.rigid(16, 8, grid=(4, 4), device=device, batch=2).deform(motion)
        out = ObjectIRLoss()(img, boxes, valid, m_in, m_out, importance=torch.rand(2, 1, 16, 16).to(device))
        assert all(v.device.type == device and v.dtype == torch.float32 for v in out.values())
        out["total"].backward()
        assert bool(torch.isfinite(motion.grad).all())

    def test_paper_defaults(self):
        """Defaults are the paper's weights (1, 0.1, 0.01), adaptive scale, and the function defaults."""
        d = _defaults(ObjectIRLoss.__init__)
        assert d == {
            "lambda_o": 1.0,
            "lambda_g": 0.1,
            "lambda_b": 0.01,
            "scale": None,
            "beta_mode": "fraction",
            "samples": 32,
        }
        assert (
            d["beta_mode"] == _defaults(edge_weights)["mode"]
            and d["samples"] == _defaults(object_loss)["samples"]
        )
        assert "lambda_g=0.1" in repr(ObjectIRLoss())

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"lambda_o": -1.0}, ValueError, "lambda_o"),
            ({"lambda_g": "a"}, ValueError, "lambda_g"),
            ({"scale": -2.0}, ValueError, "scale"),
            ({"beta_mode": "soft"}, ValueError, "beta_mode"),
            ({"samples": 0}, ValueError, "samples"),
        ],
    )
    def test_bad_options(self, kwargs, exc, match):
        """Bad options raise at construction, naming the argument."""
        with pytest.raises(exc, match=match):
            ObjectIRLoss(**kwargs)

    def test_bad_forward_inputs(self):
        """Bad forward inputs raise naming the argument."""
        img, m_in, m_out = self._setup()
        with pytest.raises(ShapeError, match="boxes"):
            ObjectIRLoss()(img, torch.zeros(2, 1, 4, dtype=F64), None, m_in, m_out)
        with pytest.raises(TypeError, match="mesh_out"):
            ObjectIRLoss()(img, torch.zeros(3, 0, 4, dtype=F64), None, m_in, m_out.vertices)
        with pytest.raises(ShapeError, match="image"):
            ObjectIRLoss()(img[0], torch.zeros(3, 0, 4, dtype=F64), None, m_in, m_out)


class TestFoldLoss:
    def test_rigid_and_scaled_are_zero(self):
        """A rigid mesh, and the plain scaling of one (rigid on its own size), cost exactly 0."""
        assert fold_loss(Mesh.rigid(16, 24, grid=(4, 6))).item() == 0.0
        assert fold_loss(Mesh.rigid(16, 24, grid=(4, 6)).scale_to(16, 6)).item() == 0.0

    def test_fold_free_deformation_is_zero(self):
        """A deformed but fold-free mesh whose corner triangles keep > min_area of their area costs 0."""
        m = Mesh.rigid(16, 16, grid=(4, 4), dtype=F64)
        moved = _move(m, 2, 2, 1.5, -1.0)  # a cell is 4 px: the centre vertex moves well within it
        assert not bool(moved.folded().any())
        assert fold_loss(moved).item() == 0.0

    def test_fold_is_positive(self):
        """Pushing a vertex past its neighbour folds quads and gives a positive loss."""
        m = Mesh.rigid(16, 16, grid=(4, 4), dtype=F64)
        bad = _move(m, 2, 2, 5.0, 0.0)  # the centre vertex (x = 8) moved past its neighbour at x = 12
        assert bool(bad.folded().any()) and fold_loss(bad).item() > 0

    def test_value_by_hand(self):
        """One flattened corner triangle of relative area a pays (min_area - a)^2."""
        m = Mesh.rigid(10, 10, grid=(1, 1), dtype=F64)
        # top-right corner moved left by 9.5 px: triangles at TL, TR and BR shrink
        moved = _move(m, 0, 1, -9.5, 0.0)
        rel = moved.signed_areas() / 100.0  # rigid quad: twice a corner triangle = 10 * 10
        expected = torch.relu(0.2 - rel).square().sum()
        torch.testing.assert_close(fold_loss(moved, min_area=0.2), expected)
        assert expected.item() > 0

    def test_min_area_threshold(self):
        """A quad flattened to 30% of its area costs nothing at min_area=0.25 and something at 0.35."""
        m = Mesh.rigid(10, 10, grid=(1, 1), dtype=F64)
        moved = _move(_move(m, 0, 1, -7.0, 0.0), 1, 1, -7.0, 0.0)  # right side at x = 3: a = 0.3
        assert fold_loss(moved, min_area=0.25).item() == 0.0
        assert fold_loss(moved, min_area=0.35).item() == pytest.approx(4 * 0.05**2)

    def test_reductions(self):
        """sum: per image then batch mean; mean divides by 4 U V; none gives (B,)."""
        m = Mesh.rigid(8, 8, grid=(2, 2), dtype=F64, batch=2)
        motion = torch.zeros(2, 3, 3, 2, dtype=F64)
        motion[0, 1, 1, 0] = 6.0
        moved = m.deform(motion)
        per = fold_loss(moved, reduction="none")
        assert per.shape == (2,) and per[0].item() > 0 and per[1].item() == 0.0
        assert fold_loss(moved).item() == pytest.approx(per.mean().item())
        assert fold_loss(moved, reduction="mean").item() == pytest.approx(per.mean().item() / 16)

    def test_gradcheck(self):
        """float64 gradcheck w.r.t. the vertices of a folded mesh."""
        m = Mesh.rigid(12, 10, grid=(3, 2), dtype=F64)
        verts = (m.vertices + torch.randn(1, 4, 3, 2, generator=_gen(), dtype=F64) * 3).requires_grad_()
        assert fold_loss(Mesh(verts.detach(), m.size)).item() > 0
        assert torch.autograd.gradcheck(lambda x: fold_loss(Mesh(x, m.size), min_area=0.1), (verts,))

    def test_gradient_unfolds(self):
        """Gradient descent on the fold loss alone unfolds a folded mesh."""
        m = Mesh.rigid(16, 16, grid=(4, 4), dtype=F64)
        verts = _move(m, 2, 2, 5.0, 0.0).vertices.clone().requires_grad_()
        for _ in range(200):
            loss = fold_loss(Mesh(verts, m.size))
            (g,) = torch.autograd.grad(loss, verts)
            with torch.no_grad():
                verts -= 2.0 * g
        assert not bool(Mesh(verts.detach(), m.size).folded().any())

    @HYPOTHESIS
    @given(seed=st.integers(0, 10_000), amp=st.floats(0.0, 1.5), min_area=st.floats(0.01, 0.9))
    def test_zero_exactly_above_min_area(self, seed, amp, min_area):
        """For random deformations the loss is 0 exactly when every relative corner area is >= min_area."""
        m = Mesh.rigid(12, 18, grid=(3, 3), dtype=F64)
        moved = m.deform(torch.randn(1, 4, 4, 2, generator=_gen(seed), dtype=F64) * amp * 6)
        rel = moved.signed_areas() / (4.0 * 6.0)
        assert (fold_loss(moved, min_area=min_area).item() == 0.0) == bool((rel >= min_area).all())

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"mesh": torch.zeros(1, 3, 3, 2)}, TypeError, "mesh"),
            ({"min_area": 0.0}, ValueError, "min_area"),
            ({"min_area": float("nan")}, ValueError, "min_area"),
            ({"min_area": "a"}, TypeError, "min_area"),
            ({"reduction": "x"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, kwargs, exc, match):
        """Bad inputs raise the documented error naming the argument."""
        args = {"mesh": Mesh.rigid(8, 8, grid=(2, 2))}
        args.update(kwargs)
        with pytest.raises(exc, match=match):
            fold_loss(**args)


class TestFoldLossModule:
    def test_equals_function(self):
        """FoldLoss(...)(mesh) == fold_loss(mesh, ...)."""
        m = Mesh.rigid(16, 8, grid=(2, 2)).deform(torch.randn(2, 3, 3, 2, generator=_gen()) * 3)
        for red in ("sum", "mean", "none"):
            torch.testing.assert_close(FoldLoss(0.2, red)(m), fold_loss(m, min_area=0.2, reduction=red))

    def test_same_defaults(self):
        """The module's defaults are the function's."""
        assert _defaults(FoldLoss.__init__) == _defaults(fold_loss)
        assert "min_area=0.05" in repr(FoldLoss())

    def test_bad_options(self):
        """Bad options raise at construction."""
        with pytest.raises(ValueError, match="reduction"):
            FoldLoss(reduction="max")
        with pytest.raises(ValueError, match="min_area"):
            FoldLoss(min_area=-1.0)


def _columns(h: int, w: int, widths: list[float], rows: list[float] | None = None, grid=(4, 4)) -> Mesh:
    """An axis-aligned mesh on (h, w): the given column widths (and row heights), summing to w (h)."""
    xs = torch.cat([torch.zeros(1), torch.tensor(widths).cumsum(0)])
    ys = (
        torch.cat([torch.zeros(1), torch.tensor(rows).cumsum(0)])
        if rows
        else torch.linspace(0, h, grid[0] + 1)
    )
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return Mesh(torch.stack([gx, gy], -1)[None], (h, w))


class TestAxisLoss:
    def test_plain_scaling_and_axis_aligned_meshes_are_zero(self):
        """Plain scaling, per-column widths (rows kept) and two-axis per-column/per-row sizes cost 0."""
        src = Mesh.rigid(32, 40, (4, 4))
        assert axis_loss(src, Mesh.rigid(32, 20, (4, 4))).item() == 0.0
        assert axis_loss(src, _columns(32, 20, [10.0, 2.0, 2.0, 6.0])).item() == pytest.approx(0, abs=1e-10)
        both = _columns(16, 20, [10.0, 2.0, 2.0, 6.0], [2.0, 6.0, 6.0, 2.0])
        assert axis_loss(src, both).item() == pytest.approx(0, abs=1e-10)

    def test_vertical_stretch_in_a_width_change_costs(self):
        """Rows that change height in a width change pay log(ratio)^2 per vertical edge."""
        src = Mesh.rigid(32, 40, (4, 4))
        tall = _columns(32, 20, [5.0] * 4, [4.0, 12.0, 12.0, 4.0])
        expect = 5 * 2 * (math.log(0.5) ** 2 + math.log(1.5) ** 2)  # 5 vertical lines, 2 rows each
        assert axis_loss(src, tall).item() == pytest.approx(expect, rel=1e-5)
        assert axis_loss(src, tall, reduction="mean").item() == pytest.approx(expect / 20, rel=1e-5)
        # a height change: the same on columns
        wide = _columns(16, 40, [4.0, 16.0, 16.0, 4.0], [4.0] * 4)
        assert axis_loss(src, wide).item() == pytest.approx(
            5 * 2 * (math.log(0.4) ** 2 + math.log(1.6) ** 2), rel=1e-5
        )

    def test_bent_lines_cost_and_straight_weighs_them(self):
        src = Mesh.rigid(32, 32, (4, 4))
        motion = torch.zeros(1, 5, 5, 2)
        motion[0, 2, 2, 0] = 2.0  # the centre vertex moves right: its vertical line bends
        bent = Mesh.rigid(32, 16, (4, 4)).deform(motion)
        a = axis_loss(src, bent, straight=0.0).item()
        b = axis_loss(src, bent).item()
        c = axis_loss(src, bent, straight=2.0).item()
        assert a == 0.0 and b > 0 and c == pytest.approx(2 * b)

    def test_batch_none_module_and_gradient(self):
        src = Mesh.rigid(32, 40, (4, 4), batch=2)
        motion = torch.zeros(2, 5, 5, 2)
        motion[1, 1:4, 1, 1] = 3.0
        motion.requires_grad_(True)
        out = Mesh.rigid(32, 20, (4, 4), batch=2).deform(motion)
        per = axis_loss(src, out, reduction="none")
        assert per.shape == (2,) and per[0].item() == 0.0 and per[1].item() > 0
        assert torch.equal(AxisLoss()(src, out), axis_loss(src, out))
        # a batch-1 input mesh broadcasts, as in the paper's losses
        torch.testing.assert_close(axis_loss(Mesh.rigid(32, 40, (4, 4)), out, reduction="none"), per)
        assert "straight=1.0" in repr(AxisLoss())
        per.sum().backward()
        assert motion.grad is not None and motion.grad[1].abs().sum() > 0 and motion.grad[0].abs().sum() == 0

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({"mesh_out": "x"}, TypeError, "mesh_out"),
            ({"mesh_out": Mesh.rigid(32, 20, (2, 4))}, ShapeError, "same grid"),
            (
                {
                    "mesh_in": Mesh.rigid(32, 40, (4, 4), batch=2),
                    "mesh_out": Mesh.rigid(32, 20, (4, 4), batch=3),
                },
                ShapeError,
                "batches",
            ),
            ({"straight": -1.0}, ValueError, "straight"),
            ({"reduction": "max"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, kwargs, exc, match):
        args = {"mesh_in": Mesh.rigid(32, 40, (4, 4)), "mesh_out": Mesh.rigid(32, 20, (4, 4))}
        args.update(kwargs)
        with pytest.raises(exc, match=match):
            axis_loss(**args)
        with pytest.raises(ValueError, match="straight"):
            AxisLoss(straight=-1)
