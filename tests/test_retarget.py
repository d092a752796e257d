"""Tests for objectir.retarget: the one-call API and the Retargeter module."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

import objectir
from objectir import Retargeter, RetargetResult, distortion_error, map_boxes, retarget, scale_retention
from objectir.retarget import target_size
from objectir.warp import warp_image


def _scene(h: int = 90, w: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic photo: textured background and two discs whose boxes are known."""
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack(
        [0.4 + 0.1 * np.sin(xx / 7.0), 0.5 + 0.1 * np.cos(yy / 5.0), 0.3 + 0.05 * rng.random((h, w))], -1
    )
    boxes = np.array([[20.0, 25.0, 60.0, 65.0], [95.0, 30.0, 125.0, 60.0]])
    for x1, y1, x2, y2 in boxes:
        cx, cy, r = (x1 + x2) / 2, (y1 + y2) / 2, (x2 - x1) / 2
        disc = (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= r**2
        img[disc] = [0.9, 0.2, 0.1]
    return (img * 255).astype(np.uint8), boxes


class TestTargetSize:
    @pytest.mark.parametrize(
        ("ratio", "size", "expected"),
        [
            (0.5, None, (100, 100)),
            ((0.5, 1.0), None, (50, 200)),
            ((2.0, 0.25), None, (200, 50)),
            (None, (7, 9), (7, 9)),
        ],
    )
    def test_values(self, ratio, size, expected) -> None:
        """A float is a width ratio, a pair is (height, width) ratios, size is explicit pixels."""
        assert target_size((100, 200), ratio, size) == expected

    @pytest.mark.parametrize("ratio", [0.0, -1.0, float("nan"), float("inf"), (0.5, 0.0), "half", (1, 2, 3)])
    def test_bad_ratio(self, ratio) -> None:
        """Non-positive, non-finite or malformed ratios raise ValueError naming ratio."""
        with pytest.raises(ValueError, match="ratio"):
            target_size((100, 200), ratio)

    def test_both_or_neither(self) -> None:
        """Exactly one of ratio and size must be given."""
        with pytest.raises(ValueError, match="exactly one"):
            target_size((10, 10), 0.5, (5, 5))
        with pytest.raises(ValueError, match="exactly one"):
            target_size((10, 10))

    def test_bad_size(self) -> None:
        """A size of 0 raises ValueError naming size."""
        with pytest.raises(ValueError, match="size"):
            target_size((10, 10), size=(0, 5))

    @pytest.mark.parametrize(
        "ratio",
        [
            np.float32(0.5),
            np.float16(0.5),
            np.int64(1),
            torch.tensor(0.5),
            torch.tensor([0.5]),
            np.array(0.5),
        ],
    )
    def test_numpy_and_torch_scalars(self, ratio) -> None:
        """numpy scalars of any width and one-element tensors are ratios like Python floats."""
        want = (100, 200) if float(ratio) == 1 else (100, 100)
        assert target_size((100, 200), ratio) == want

    @pytest.mark.parametrize(
        "ratio", [(np.float32(0.5), np.float32(2.0)), np.array([0.5, 2.0]), torch.tensor([0.5, 2.0])]
    )
    def test_pairs_of_any_kind(self, ratio) -> None:
        """A pair may be a tuple of numpy scalars, an array or a tensor of two."""
        assert target_size((100, 200), ratio) == (50, 400)

    @pytest.mark.parametrize(("ratio", "size"), [(1e3, None), (None, (30000, 30000))])
    def test_pixel_limit(self, ratio, size) -> None:
        """An output above MAX_PIXELS raises ValueError naming max_pixels; None lifts the limit."""
        from objectir.retarget import MAX_PIXELS

        with pytest.raises(ValueError, match="max_pixels"):
            target_size((600, 800), ratio, size)
        h2, w2 = target_size((600, 800), ratio, size, max_pixels=None)
        assert h2 * w2 > MAX_PIXELS
        with pytest.raises(ValueError, match="max_pixels"):
            target_size((10, 10), 2.0, max_pixels=150)

    @pytest.mark.parametrize("ratio", [1e300, (1e300, 1e300), 1e12])
    def test_overflow(self, ratio) -> None:
        """Ratios too large to compute raise ValueError (not OverflowError), with or without a limit."""
        for limit in (None, 2**28):
            with pytest.raises(ValueError, match="too large"):
                target_size((683, 1024), ratio, max_pixels=limit)


class TestRetarget:
    @pytest.mark.parametrize("ratio", [0.1, 0.5, 0.75, 1.25, 1.75, 4.0, (0.5, 1.0), (1.5, 0.7), (0.6, 0.6)])
    def test_exact_size(self, ratio) -> None:
        """Reduction, enlargement, width, height and both axes return exactly the requested size."""
        img, boxes = _scene()
        out = retarget(img, ratio, boxes=boxes)
        h2, w2 = target_size(img.shape[:2], ratio)
        assert out.shape == (h2, w2, 3) and out.dtype == np.uint8

    @pytest.mark.parametrize("ratio", [0.5, 1.5])
    def test_objects_keep_shape(self, ratio) -> None:
        """The discs keep their aspect ratio far better than plain scaling and are not shrunk away."""
        img, boxes = _scene()
        res = retarget(img, ratio, boxes=boxes, return_result=True)
        bi = torch.tensor(boxes, dtype=torch.float32)
        bo = map_boxes(bi, res.source_mesh.to(torch.float32), res.target_mesh.to(torch.float32))
        err = distortion_error(bi, bo)
        # the discs cover 47% of the width: at 0.5x the background (53%) can give at most its crop
        # (AxisConfig.crop, 20%) and a squeeze of the rest to AxisConfig.min_scale (0.3), so the
        # discs fit 40% of the input width, 0.85 of theirs; plain scaling's error is 0.5
        assert err < 0.35 * abs(1 - ratio)
        s = math.sqrt(res.size[0] * res.size[1] / (img.shape[0] * img.shape[1]))
        assert scale_retention(bi, bo, s) > 0.6

    def test_disc_stays_round_in_pixels(self) -> None:
        """Measured on the output pixels, the red disc is still about as wide as it is tall: within
        20% (the crop takes at most 20% of the width, so the discs give up about 15%; plain
        scaling halves them)."""
        img, boxes = _scene()
        out = retarget(img, 0.5, boxes=boxes)
        red = (out[..., 0] > 180) & (out[..., 1] < 100)
        ys, xs = np.nonzero(red[:, : out.shape[1] // 2])
        w, h = xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
        assert abs(w / h - 1) < 0.2

    def test_result_fields(self) -> None:
        """return_result gives meshes in input/output pixels, the boxes and their mapped places."""
        img, boxes = _scene()
        res = retarget(img, 0.5, boxes=boxes, return_result=True)
        assert isinstance(res, RetargetResult)
        assert res.source_mesh.size == img.shape[:2] and res.target_mesh.size == (90, 75)
        assert res.boxes[0].shape == (2, 4) and res.mapped_boxes[0].shape == (2, 4)
        assert res.image.shape == (90, 75, 3) and res.tensor.shape == (1, 3, 90, 75)
        assert res.method == "axis"  # auto: the axis-aligned method (the blind study's choice)

    def test_solver_method(self) -> None:
        """method='solver' runs the per-image solver."""
        img, boxes = _scene()
        assert retarget(img, 0.5, boxes=boxes, method="solver", return_result=True).method == "solver"

    def test_image_is_the_warp_of_the_meshes(self) -> None:
        """The returned image is the input warped by the returned meshes (after the antialias prefilter)."""
        img, boxes = _scene()
        r = Retargeter(detector=None, antialias=False)
        res = retarget(img, 0.5, boxes=boxes, return_result=True, retargeter=r)
        t = torch.from_numpy(img.copy()).permute(2, 0, 1)[None].float() / 255
        again = warp_image(t, res.source_mesh.to(torch.float32), res.target_mesh.to(torch.float32))
        assert float((again - res.tensor).abs().max()) < 1 / 255 + 1e-6

    def test_rectangular_output(self) -> None:
        """The target mesh covers the whole output: no zero-filled border."""
        img, boxes = _scene()
        res = retarget(img, 0.5, boxes=boxes, return_result=True)
        t = torch.from_numpy(img.copy()).permute(2, 0, 1)[None].float() / 255
        _, mask = warp_image(
            t, res.source_mesh.to(torch.float32), res.target_mesh.to(torch.float32), return_mask=True
        )
        assert float(mask.float().mean()) > 0.995

    @pytest.mark.parametrize("kind", ["float_numpy", "gray", "rgba", "pil", "torch_chw", "torch_bchw64"])
    def test_types_round_trip(self, kind) -> None:
        """numpy, PIL and torch inputs come back in their own type, dtype and layout."""
        img, boxes = _scene(40, 60)
        boxes = boxes * 0.4
        if kind == "float_numpy":
            x = img.astype(np.float32) / 255
        elif kind == "gray":
            x = img[..., 0]
        elif kind == "rgba":
            x = np.concatenate([img, np.full((*img.shape[:2], 1), 200, np.uint8)], -1)
        elif kind == "pil":
            x = Image.fromarray(img)
        elif kind == "torch_chw":
            x = torch.from_numpy(img.copy()).permute(2, 0, 1).float() / 255
        else:
            x = (torch.from_numpy(img.copy()).permute(2, 0, 1).double() / 255)[None].repeat(2, 1, 1, 1)
        out = retarget(x, 0.5, boxes=boxes)
        assert type(out) is type(x)
        if isinstance(x, np.ndarray):
            assert out.dtype == x.dtype and out.shape == (*x.shape[:1], 30, *x.shape[2:])
        elif isinstance(x, Image.Image):
            assert out.size == (30, 40) and out.mode == x.mode
        else:
            assert out.dtype == x.dtype and out.shape[:-1] == x.shape[:-1] and out.shape[-1] == 30

    def test_alpha_warped(self) -> None:
        """The alpha channel is warped like any other channel."""
        img, _boxes = _scene(40, 60)
        a = np.zeros((*img.shape[:2], 1), np.uint8)
        a[:, :30] = 255
        out = retarget(np.concatenate([img, a], -1), 0.5, boxes=[])
        assert out[:, :5, 3].min() == 255 and out[:, -5:, 3].max() == 0
        assert (np.diff(out[..., 3].astype(int), axis=1) <= 0).all()  # the step stays one step

    def test_no_boxes_found_is_fine(self) -> None:
        """A flat image with no detectable object is retargeted, not refused."""
        out = retarget(np.full((40, 60, 3), 128, np.uint8), 0.5)
        assert out.shape == (40, 30, 3) and int(out.min()) == 128 and int(out.max()) == 128

    def test_empty_boxes_is_plain_scaling(self) -> None:
        """boxes=[] means no objects: the solver's mesh stays rigid (plain scaling)."""
        img, _ = _scene()
        res = retarget(img, 0.5, boxes=[], method="solver", return_result=True)
        assert res.target_mesh.is_rigid(atol=1e-2)

    def test_empty_boxes_axis_follows_structure(self) -> None:
        """With boxes=[] the default still follows the image: rows kept, busy columns kept wider."""
        img = np.full((40, 80, 3), 128, np.uint8)
        img[:, 50:70] = (np.random.default_rng(0).random((40, 20, 3)) * 255).astype(np.uint8)
        res = retarget(img, 0.5, boxes=[], return_result=True)
        assert res.method == "axis"
        (box,) = objectir.map_boxes(torch.tensor([[50.0, 0.0, 70.0, 40.0]]), res.source_mesh, res.target_mesh)
        assert float(box[2] - box[0]) > 15 and float(box[3] - box[1]) == pytest.approx(40.0)

    def test_batch_with_per_image_boxes(self) -> None:
        """A (B, C, H, W) batch takes one box array per image."""
        img, boxes = _scene()
        t = torch.from_numpy(img.copy()).permute(2, 0, 1).float()[None].repeat(2, 1, 1, 1) / 255
        res = retarget(t, 0.5, boxes=[boxes, boxes[:1]], return_result=True)
        assert res.tensor.shape == (2, 3, 90, 75)
        assert res.boxes[0].shape == (2, 4) and res.boxes[1].shape == (1, 4)

    def test_input_not_modified(self) -> None:
        """The caller's image and boxes are left untouched."""
        img, boxes = _scene()
        img0, boxes0 = img.copy(), boxes.copy()
        retarget(img, 0.5, boxes=boxes)
        assert np.array_equal(img, img0) and np.array_equal(boxes, boxes0)

    @pytest.mark.parametrize(
        ("boxes", "match"),
        [
            ([[10, 10, 5, 20]], "x2 > x1"),
            ([[10, 10, 20, 10]], "y2 > y1"),
            ([[-5, 0, 10, 10]], "outside"),
            ([[0, 0, 10, 1000]], "outside"),
            ([[0, 0, 10]], "shape"),
            ([[0, 0, float("nan"), 5]], "NaN"),
        ],
    )
    def test_bad_boxes(self, boxes, match) -> None:
        """Bad boxes raise ValueError with a message saying what is wrong."""
        img, _ = _scene()
        with pytest.raises(ValueError, match=match):
            retarget(img, 0.5, boxes=boxes)

    def test_bad_method(self) -> None:
        """An unknown method raises ValueError listing the methods."""
        with pytest.raises(ValueError, match="method"):
            retarget(np.zeros((10, 10), np.uint8), 0.5, method="magic")

    def test_bad_image(self) -> None:
        """An unsupported image type raises TypeError."""
        with pytest.raises(TypeError):
            retarget("not an image", 0.5)

    def test_scale_method_is_plain_resize(self) -> None:
        """method='scale' is plain scaling: equal to a bilinear resize away from the border."""
        img, _ = _scene()
        r = Retargeter(detector=None, antialias=False)
        t = torch.from_numpy(img.copy()).permute(2, 0, 1)[None].float() / 255
        out = retarget(t, 0.5, boxes=[], method="scale", retargeter=r)
        ref = torch.nn.functional.interpolate(t, (90, 75), mode="bilinear", align_corners=False)
        assert float((out - ref)[..., 2:-2, 2:-2].abs().max()) < 1e-4


class _ShiftModel(nn.Module):
    """A toy model: moves the interior vertices of the output mesh right by one pixel."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple] = []

    def forward(self, image, out_size, boxes, valid):
        self.calls.append((tuple(image.shape), tuple(out_size), tuple(boxes.shape), tuple(valid.shape)))
        m = torch.zeros(image.shape[0], 9, 9, 2, dtype=image.dtype)
        m[:, 1:-1, 1:-1, 0] = 1.0
        return m


class TestRetargeterModel:
    def test_model_protocol(self) -> None:
        """A plugged model gets the working image, output size, padded boxes and mask; its motion is used."""
        img, boxes = _scene()
        model = _ShiftModel()
        r = Retargeter(model, detector=None)
        res = retarget(img, 0.5, boxes=boxes, retargeter=r, return_result=True)
        (ishape, osize, bshape, vshape) = model.calls[0]
        assert ishape == (1, 3, 90, 150) and osize == (90, 75) and bshape == (1, 2, 4) and vshape == (1, 2)
        assert res.source_mesh.is_rigid()
        assert float(res.target_mesh.motion()[0, 4, 4, 0]) > 0

    def test_model_bad_output(self) -> None:
        """A model returning the wrong shape raises ShapeError naming the expected shape."""

        class Bad(nn.Module):
            def forward(self, image, out_size, boxes, valid):
                return torch.zeros(1, 3, 3, 2)

        with pytest.raises(objectir.ShapeError, match="motion"):
            retarget(_scene()[0], 0.5, boxes=[], retargeter=Retargeter(Bad(), detector=None))

    def test_not_a_module(self) -> None:
        """model must be an nn.Module."""
        with pytest.raises(TypeError, match="model"):
            Retargeter(lambda *a: None)  # type: ignore[arg-type]

    def test_enlargement_inverse_with_model(self) -> None:
        """For enlargement the model's mesh, scaled to the input, becomes the source mesh."""
        img, boxes = _scene()
        r = Retargeter(_ShiftModel(), detector=None)
        res = retarget(img, 1.5, boxes=boxes, retargeter=r, return_result=True)
        assert res.target_mesh.is_rigid() and not res.source_mesh.is_rigid()
        assert res.source_mesh.size == img.shape[:2]

    def test_model_enlargement_wins_with_a_warning(self) -> None:
        """A model's own enlargement overrides Retargeter(enlargement="forward") and says so,
        on enlargements only."""
        img, boxes = _scene()
        model = _ShiftModel()
        model.enlargement = "inverse"
        r = Retargeter(model, detector=None, enlargement="forward")
        with pytest.warns(UserWarning, match=r"enlargement='forward'\) does not apply to the network"):
            res = retarget(img, 1.5, boxes=boxes, retargeter=r, return_result=True)
        assert res.target_mesh.is_rigid() and not res.source_mesh.is_rigid()  # the inverse deformation
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            retarget(img, 0.5, boxes=boxes, retargeter=r)


class TestImportance:
    def test_map_protects_region(self) -> None:
        """An importance map over a disc keeps it round without any box."""
        img, boxes = _scene()
        imp = np.zeros(img.shape[:2], np.float32)
        x1, y1, x2, y2 = boxes[0].astype(int)
        imp[y1:y2, x1:x2] = 1.0
        res = retarget(img, 0.5, boxes=[], importance=imp, return_result=True)
        bi = torch.tensor(boxes[:1], dtype=torch.float32)
        bo = map_boxes(bi, res.source_mesh.to(torch.float32), res.target_mesh.to(torch.float32))
        assert distortion_error(bi, bo) < 0.15
        plain = retarget(img, 0.5, boxes=[], return_result=True)
        bp = map_boxes(bi, plain.source_mesh.to(torch.float32), plain.target_mesh.to(torch.float32))
        assert distortion_error(bi, bo) < 0.5 * distortion_error(bi, bp)

    def test_saliency(self) -> None:
        """importance='saliency' runs the built-in saliency map and returns the right size."""
        img, _ = _scene()
        assert retarget(img, 0.5, boxes=[], importance="saliency").shape == (90, 75, 3)

    @pytest.mark.parametrize(
        ("imp", "match"),
        [(np.ones((5, 5)), "shape"), (np.full((90, 150), 2.0), r"\[0, 1\]"), ("edges", "saliency")],
    )
    def test_bad(self, imp, match) -> None:
        """A map of the wrong size, out of [0, 1], or an unknown name raises ValueError."""
        with pytest.raises(ValueError, match=match):
            retarget(_scene()[0], 0.5, boxes=[], importance=imp)


class TestAntialias:
    def test_matches_scipy_gaussian(self) -> None:
        """The downscaling prefilter is scikit-image's per-axis Gaussian (scipy, nearest borders)."""
        from scipy.ndimage import gaussian_filter1d

        from objectir.retarget import _antialias

        rng = np.random.default_rng(0)
        img = rng.random((1, 2, 30, 40))
        out = _antialias(torch.from_numpy(img), (30, 40), (10, 20)).numpy()
        ref = gaussian_filter1d(img, (30 / 10 - 1) / 2, axis=2, mode="nearest", truncate=3.0)
        ref = gaussian_filter1d(ref, (40 / 20 - 1) / 2, axis=3, mode="nearest", truncate=3.0)
        assert np.abs(out - ref).max() < 1e-6

    def test_no_blur_when_not_shrinking(self) -> None:
        """Enlargement and mild reduction leave the image untouched."""
        from objectir.retarget import _antialias

        img = torch.rand(1, 3, 20, 20)
        assert torch.equal(_antialias(img, (20, 20), (20, 40)), img)
        assert torch.equal(_antialias(img, (20, 20), (19, 18)), img)


class _TinyNet(nn.Module):
    """A differentiable toy mesh model: motion linear in the boxes and the image mean."""

    def __init__(self, grid: tuple[int, int] = (2, 2), dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        u, v = grid
        self.shape = (u + 1, v + 1, 2)
        self.lin = nn.Linear(5, (u + 1) * (v + 1) * 2, dtype=dtype)
        with torch.no_grad():
            gen = torch.Generator().manual_seed(0)
            self.lin.weight.copy_(torch.randn(self.lin.weight.shape, generator=gen) * 0.05)
            self.lin.bias.zero_()
        self.threads: list[int] = []

    def forward(self, image, out_size, boxes, valid):
        self.threads.append(torch.get_num_threads())
        h, w = image.shape[-2:]
        rel = (boxes * valid[..., None]).sum(1) / boxes.new_tensor([w, h, w, h])
        feat = torch.cat([rel, image.mean((1, 2, 3))[:, None]], 1)
        return self.lin(feat).view(image.shape[0], *self.shape)


class TestGradients:
    """Retargeter is differentiable end to end: image, model parameters and float boxes."""

    @staticmethod
    def _setup():
        img = torch.rand(1, 1, 8, 12, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
        boxes = torch.tensor([[2.3, 1.7, 6.9, 5.6]], dtype=torch.float64)
        net = _TinyNet()
        r = Retargeter(net, grid=(2, 2), detector=None, work_area=96)
        return img, boxes, net, r

    def test_gradcheck_image_and_boxes(self) -> None:
        """float64 gradcheck of the output image and mapped boxes w.r.t. the image and the boxes."""
        img, boxes, _, r = self._setup()

        def fn(x, b):
            res = r(x, (8, 7), [b])
            return res.tensor, res.mapped_boxes[0]

        assert torch.autograd.gradcheck(fn, (img.requires_grad_(), boxes.requires_grad_()), atol=1e-5)

    def test_gradcheck_model_parameters(self) -> None:
        """float64 gradcheck of the output w.r.t. the model's weight (through torch.func.functional_call)."""
        img, boxes, net, r = self._setup()
        weight = net.lin.weight.detach().clone().requires_grad_()

        def fn(wt):
            return torch.func.functional_call(r, {"model.lin.weight": wt}, (img, (8, 7), [boxes])).tensor

        assert torch.autograd.gradcheck(fn, (weight,), atol=1e-5)

    def test_backward_reaches_everything(self) -> None:
        """One backward gives non-zero gradients to the image, the boxes and every model parameter."""
        img, boxes, net, r = self._setup()
        img.requires_grad_()
        boxes.requires_grad_()
        res = r(img, (8, 7), [boxes])
        (res.tensor.sum() + res.mapped_boxes[0].sum()).backward()
        for g in (img.grad, boxes.grad, net.lin.weight.grad, net.lin.bias.grad):
            assert g is not None and bool(torch.isfinite(g).all()) and float(g.abs().sum()) > 0

    @pytest.mark.parametrize("size", [(60, 40), (60, 120)])
    def test_shipped_net_with_grad_boxes(self, size) -> None:
        """The shipped network's path (boundary snapping, padding) works with boxes that require grad."""
        img = torch.rand(1, 3, 60, 80, requires_grad=True)
        boxes = torch.tensor([[10.0, 12.0, 30.0, 40.0]], requires_grad=True)
        res = Retargeter(detector=None)(img, size, [boxes], method="net")
        (res.mapped_boxes[0].sum() + res.tensor.mean()).backward()
        assert boxes.grad is not None and float(boxes.grad.abs().sum()) > 0
        assert img.grad is not None and float(img.grad.abs().sum()) > 0

    @pytest.mark.parametrize("method", ["auto", "axis", "solver", "net", "net+refine", "scale"])
    @pytest.mark.parametrize("size", [(60, 40), (60, 120)])
    def test_every_method_backpropagates(self, method, size) -> None:
        """Every method runs on an image and boxes that require grad; backward reaches both (the
        solver's and the axis method's meshes are constants: through the warp and map_boxes)."""
        img = torch.rand(1, 3, 60, 80, requires_grad=True)
        boxes = torch.tensor([[10.0, 12.0, 30.0, 40.0]], requires_grad=True)
        res = Retargeter(detector=None)(img, size, [boxes], method=method)
        (res.tensor.sum() + res.mapped_boxes[0].sum()).backward()
        assert float(img.grad.abs().sum()) > 0 and float(boxes.grad.abs().sum()) > 0

    def test_retarget_is_inference_by_default(self) -> None:
        """retarget() runs under no_grad: the result carries no graph even for an input that requires grad."""
        img, boxes, _, r = self._setup()
        out = retarget(img.requires_grad_(), size=(8, 7), boxes=boxes, retargeter=r)
        assert not out.requires_grad

    def test_retarget_grad_keeps_graph(self) -> None:
        """retarget(..., grad=True) returns a tensor with a graph to the image and tensor boxes."""
        img, boxes, _, r = self._setup()
        img.requires_grad_()
        boxes.requires_grad_()
        res = retarget(img, size=(8, 7), boxes=boxes, retargeter=r, grad=True, return_result=True)
        assert res.image.requires_grad and res.tensor.requires_grad
        (res.image.sum() + res.mapped_boxes[0].sum()).backward()
        assert float(img.grad.abs().sum()) > 0 and float(boxes.grad.abs().sum()) > 0

    def test_retarget_grad_still_checks_boxes(self) -> None:
        """Boxes that require grad are validated like any others."""
        img, _, _, r = self._setup()
        bad = torch.tensor([[5.0, 1.0, 2.0, 4.0]], dtype=torch.float64, requires_grad=True)
        with pytest.raises(ValueError, match="x2 > x1"):
            retarget(img, size=(8, 7), boxes=bad, retargeter=r, grad=True)

    def test_snap_boundary_out_of_place(self) -> None:
        """_snap_boundary does not modify its input and passes gradients to interior coordinates only."""
        from objectir.solver import _snap_boundary

        v = (Mesh_rigid := objectir.Mesh.rigid(8, 8, grid=(2, 2), dtype=torch.float64)).vertices.clone()
        v = (v + 0.5).requires_grad_()
        before = v.detach().clone()
        out = _snap_boundary(v, Mesh_rigid.size)
        assert torch.equal(v.detach(), before)
        assert out[0, 0, :, 1].tolist() == [0.0] * 3 and out[0, :, -1, 0].tolist() == [8.0] * 3
        out.sum().backward()
        assert v.grad[0, 1, 1].tolist() == [1.0, 1.0]  # interior vertex: both coordinates free
        assert v.grad[0, 0, 1].tolist() == [1.0, 0.0]  # top row: x free, y snapped
        assert v.grad[0, 2, 2].tolist() == [0.0, 0.0]  # corner: both snapped


class TestThreads:
    """Detection and the mesh work run on solver_threads; the caller's setting comes back."""

    def test_model_and_detector_run_on_one_thread(self) -> None:
        """A plugged model and a callable detector see 1 torch thread; afterwards the setting is back."""
        seen: list[int] = []

        def detector(image):
            seen.append(torch.get_num_threads())
            return [[2.0, 2.0, 6.0, 5.0]]

        net = _TinyNet()
        r = Retargeter(net, grid=(2, 2), detector=detector, work_area=96)
        before = torch.get_num_threads()
        torch.set_num_threads(2)
        try:
            r(torch.rand(1, 1, 8, 12, dtype=torch.float64), (8, 7))
            assert seen == [1] and net.threads == [1]
            assert torch.get_num_threads() == 2
        finally:
            torch.set_num_threads(before)

    def test_warp_and_conversions_on_warp_threads(self, monkeypatch) -> None:
        """The full-resolution warp and retarget()'s conversions run on warp_threads (1 by default);
        warp_threads=None leaves them on the caller's setting."""
        import sys

        seen: list[tuple[str, int]] = []

        class Recording(objectir.Warper):
            def forward(self, *args, **kwargs):
                seen.append(("warp", torch.get_num_threads()))
                return super().forward(*args, **kwargs)

        rt = sys.modules["objectir.retarget"]
        real_from = rt.from_tensor

        def from_tensor(*args, **kwargs):
            seen.append(("from_tensor", torch.get_num_threads()))
            return real_from(*args, **kwargs)

        monkeypatch.setattr(rt, "from_tensor", from_tensor)
        img = _scene()[0]
        before = torch.get_num_threads()
        torch.set_num_threads(2)
        try:
            retarget(img, 0.5, boxes=[], retargeter=Retargeter(detector=None, warper=Recording()))
            assert seen == [("warp", 1), ("from_tensor", 1)] and torch.get_num_threads() == 2
            seen.clear()
            r = Retargeter(detector=None, warper=Recording(), warp_threads=None)
            retarget(img, 0.5, boxes=[], retargeter=r)
            assert seen == [("warp", 2), ("from_tensor", 2)]
        finally:
            torch.set_num_threads(before)

    def test_none_leaves_threads_alone(self) -> None:
        """solver_threads=None runs the model on the caller's setting."""
        net = _TinyNet()
        r = Retargeter(net, grid=(2, 2), detector=None, work_area=96, solver_threads=None)
        before = torch.get_num_threads()
        torch.set_num_threads(2)
        try:
            r(torch.rand(1, 1, 8, 12, dtype=torch.float64), (8, 7), [torch.zeros(0, 4)])
            assert net.threads == [2]
        finally:
            torch.set_num_threads(before)

    def test_shared_retargeter_across_threads(self) -> None:
        """Four threads sharing one Retargeter all finish, and the caller's thread setting survives."""
        import threading

        r = Retargeter(detector=None)
        img = torch.rand(1, 3, 60, 80)
        boxes = [torch.tensor([[10.0, 12.0, 30.0, 40.0]])]
        before = torch.get_num_threads()
        results: list[tuple[int, ...]] = []
        errors: list[BaseException] = []

        def work() -> None:
            try:
                for method in ("net", "solver"):
                    results.append(tuple(r(img, (60, 40), boxes, method=method).tensor.shape))
            except BaseException as e:  # pragma: no cover - reported below
                errors.append(e)

        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors and results == [(1, 3, 60, 40)] * 8
        assert torch.get_num_threads() == before
        fresh: list[int] = []
        t = threading.Thread(target=lambda: fresh.append(torch.get_num_threads()))
        t.start()
        t.join()
        assert fresh == [before]

    def test_default_model_loaded_once(self, monkeypatch) -> None:
        """Four threads asking for the shipped network at once build it once and share it."""
        import threading
        import time

        from objectir.models import Weights
        from objectir.retarget import _default_model, _load_default_model

        builds: list[int] = []
        real_build = Weights.build

        def slow_build(self, **kwargs):
            builds.append(1)
            time.sleep(0.3)  # wide enough for every thread to miss the cache without the lock
            return real_build(self, **kwargs)

        monkeypatch.setattr(Weights, "build", slow_build)
        _load_default_model.cache_clear()
        try:
            barrier = threading.Barrier(4)
            models: list[nn.Module] = []

            def work() -> None:
                barrier.wait()
                models.append(_default_model("cpu", torch.float32))

            threads = [threading.Thread(target=work) for _ in range(4)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        finally:
            _load_default_model.cache_clear()
        assert len(builds) == 1
        assert len(models) == 4 and all(m is models[0] for m in models)


class TestSafety:
    def test_retarget_refuses_huge_outputs_quickly(self) -> None:
        """retarget() checks the output size before allocating anything."""
        img, _ = _scene()
        with pytest.raises(ValueError, match="max_pixels"):
            retarget(img, size=(30000, 30000), boxes=[])
        with pytest.raises(ValueError, match="max_pixels"):
            Retargeter(detector=None)(torch.rand(1, 3, 20, 30), (30000, 30000), boxes=[torch.zeros(0, 4)])

    def test_forward_checks_image(self) -> None:
        """Retargeter.forward raises ShapeError / TypeError naming ``image`` for a bad image."""
        r = Retargeter(detector=None)
        with pytest.raises(objectir.ShapeError, match=r"image must have shape \(B, C, H, W\)"):
            r(torch.rand(3, 20, 30), (20, 15), boxes=[torch.zeros(0, 4)])
        with pytest.raises(TypeError, match="image must be a floating tensor"):
            r(torch.zeros(1, 3, 20, 30, dtype=torch.uint8), (20, 15), boxes=[torch.zeros(0, 4)])
        with pytest.raises(TypeError, match=r"image must be a torch\.Tensor"):
            r(np.zeros((1, 3, 20, 30)), (20, 15), boxes=[torch.zeros(0, 4)])

    @pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
    @pytest.mark.parametrize("hw", [(40, 60), (300, 400)])
    def test_half_precision(self, dtype, hw) -> None:
        """float16/bfloat16 input (below and above the working resolution) gives the float32
        result, rounded to the input's dtype, on every call."""
        img = torch.rand(1, 3, *hw, generator=torch.Generator().manual_seed(0))
        boxes = [[5.0, 5.0, 25.0, 30.0]]
        ref = retarget(img, 0.5, boxes=boxes, method="solver")
        eps = float(torch.finfo(dtype).eps)
        for _ in range(3):
            out = retarget(img.to(dtype), 0.5, boxes=boxes, method="solver")
            assert out.dtype == dtype and out.shape == ref.shape
            assert float((out.float() - ref).abs().mean()) < eps

    def test_batch_of_one_with_box_list(self) -> None:
        """A batch of one with boxes=[tensor] (one entry per image) is accepted like a larger batch."""
        img = torch.rand(1, 3, 40, 60)
        box = torch.tensor([[5.0, 5.0, 25.0, 30.0]])
        res = retarget(img, 0.5, boxes=[box], method="scale", return_result=True)
        assert res.boxes[0].tolist() == box.tolist()
        res = retarget(img, 0.5, boxes=[np.asarray(box)], method="scale", return_result=True)
        assert res.boxes[0].tolist() == box.tolist()

    def test_box_limit(self) -> None:
        """More than MAX_BOXES boxes keep the largest with a warning, so the solver stays fast."""
        from objectir.retarget import MAX_BOXES

        rng = np.random.default_rng(0)
        n = 10 * MAX_BOXES
        x1, y1 = rng.random(n) * 100, rng.random(n) * 60
        side = np.where(np.arange(n) < MAX_BOXES, 20.0, 2.0)  # the first MAX_BOXES are the large ones
        boxes = np.stack([x1, y1, x1 + side, y1 + side], 1)
        img, _ = _scene()
        with pytest.warns(UserWarning, match="MAX_BOXES"):
            res = retarget(img, 0.5, boxes=boxes, method="solver", return_result=True)
        kept = res.boxes[0]
        assert kept.shape == (MAX_BOXES, 4)
        assert torch.allclose(kept[:, 2] - kept[:, 0], torch.tensor(20.0, dtype=kept.dtype))

    def test_scale_runs_no_detector(self) -> None:
        """method='scale' never calls the detector."""

        def boom(image):
            raise AssertionError("detector called")

        img, _ = _scene()
        res = retarget(img, 0.5, method="scale", detector=boom, return_result=True)
        assert res.method == "scale" and res.boxes[0].shape == (0, 4)
