"""Tests for objectir.transforms: the Retarget pipeline transform."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

import objectir
import objectir.transforms
from objectir import Retargeter, ShapeError, map_boxes, map_points, retarget
from objectir.transforms import Retarget

BOXES = torch.tensor([[10.0, 8.0, 34.0, 40.0], [50.0, 12.0, 80.0, 44.0]])


def _image(c: int = 3, h: int = 60, w: int = 90, *, seed: int = 0) -> torch.Tensor:
    return torch.rand(c, h, w, generator=torch.Generator().manual_seed(seed))


def _masks(h: int = 60, w: int = 90) -> torch.Tensor:
    """One mask per box of BOXES, filling the box (pixel centres inside it)."""
    m = torch.zeros(2, h, w, dtype=torch.uint8)
    for k, (x1, y1, x2, y2) in enumerate(BOXES.long().tolist()):
        m[k, y1:y2, x1:x2] = 1
    return m


def _tv():
    """torchvision's tv_tensors and v2, or skip (absent, or built for another torch)."""
    try:
        from torchvision import tv_tensors
        from torchvision.transforms import v2
    except Exception as e:  # ImportError, or RuntimeError from a torchvision built for another torch
        pytest.skip(f"torchvision is not usable here: {type(e).__name__}: {e}")
    return tv_tensors, v2


class TestRetarget:
    def test_importable(self) -> None:
        """objectir.transforms is a public module exporting Retarget."""
        assert objectir.transforms.__all__ == ["Retarget"]
        assert isinstance(Retarget(0.5), nn.Module)

    def test_sequential_on_plain_tensor(self) -> None:
        """nn.Sequential(Retarget(0.5)) takes a (C, H, W) tensor and returns (C, H, W/2)."""
        out = nn.Sequential(objectir.transforms.Retarget(0.5))(_image())
        assert isinstance(out, torch.Tensor) and out.shape == (3, 60, 45) and out.dtype == torch.float32

    @pytest.mark.parametrize(
        ("kwargs", "shape"), [({"ratio": 0.5}, (2, 3, 60, 45)), ({"size": (30, 100)}, (2, 3, 30, 100))]
    )
    def test_batch(self, kwargs, shape) -> None:
        """A (B, C, H, W) batch keeps its layout; ratio or size give the output size."""
        img = torch.stack([_image(), _image(seed=1)])
        assert Retarget(**kwargs, detector=None)(img).shape == shape

    def test_uint8(self) -> None:
        """A uint8 image comes back uint8."""
        img = (_image() * 255).to(torch.uint8)
        out = Retarget(1.5, detector=None)(img)
        assert out.dtype == torch.uint8 and out.shape == (3, 60, 135)

    def test_same_as_retarget(self) -> None:
        """The image and boxes are what retarget(..., boxes=..., return_result=True) computes."""
        img = _image()
        res = retarget(img, 0.5, boxes=BOXES, method="solver", return_result=True)
        out = Retarget(0.5, method="solver")({"image": img, "boxes": BOXES})
        torch.testing.assert_close(out["image"], res.image)
        torch.testing.assert_close(out["boxes"], res.mapped_boxes[0])
        assert out["boxes"].dtype == BOXES.dtype

    def test_boxes_follow_meshes(self) -> None:
        """Mapped boxes equal map_boxes through the meshes the image was warped with."""
        img = _image()
        r = Retargeter(detector=None)
        res = r(img[None], (60, 45), [BOXES], method="solver")
        _, target = Retarget(0.5, method="solver", retargeter=r)(img, {"boxes": BOXES})
        expected = map_boxes(BOXES, res.source_mesh, res.target_mesh)
        torch.testing.assert_close(target["boxes"], expected)

    def test_tuple_sample_passes_other_entries(self) -> None:
        """(image, target) comes back as a new tuple and target dict; labels pass, the input is untouched."""
        target = {"boxes": BOXES.clone(), "labels": torch.tensor([3, 7]), "id": "x"}
        sample = (_image(), target)
        out = Retarget(0.5)(sample)
        assert isinstance(out, tuple) and len(out) == 2 and out[1] is not target
        assert out[1]["labels"] is target["labels"] and out[1]["id"] == "x"
        assert torch.equal(target["boxes"], BOXES)  # not modified in place
        assert out[0].shape == (3, 60, 45) and out[1]["boxes"].shape == (2, 4)
        assert float(out[1]["boxes"][:, 2].max()) <= 45.0

    def test_list_and_classification_samples(self) -> None:
        """A list stays a list; (image, label) passes the label through."""
        out = Retarget(0.5, detector=None)([_image(), {"boxes": BOXES}])
        assert isinstance(out, list) and out[1]["boxes"].shape == (2, 4)
        img, label = Retarget(0.5, detector=None)((_image(), 4))
        assert img.shape == (3, 60, 45) and label == 4

    def test_several_arguments(self) -> None:
        """Called as v2.Compose calls an unpacked sample, t(image, target), it returns a tuple."""
        img, target = Retarget(0.5)(_image(), {"boxes": BOXES})
        assert img.shape == (3, 60, 45) and target["boxes"].shape == (2, 4)

    def test_dict_keys(self) -> None:
        """Custom keys are read and written; other keys pass through."""
        t = Retarget(0.5, image_key="img", boxes_key="bbox")
        out = t({"img": _image(), "bbox": BOXES, "meta": 1})
        assert out["img"].shape == (3, 60, 45) and out["bbox"].shape == (2, 4) and out["meta"] == 1

    def test_empty_boxes_is_plain_scaling(self) -> None:
        """Empty boxes mean no objects: the solver gives plain scaling, and no boxes come back."""
        img = _image()
        out = Retarget(0.5, method="solver")({"image": img, "boxes": torch.zeros(0, 4)})
        ref = retarget(img, 0.5, boxes=[], method="scale")
        torch.testing.assert_close(out["image"], ref, atol=1e-3, rtol=0)
        assert out["boxes"].shape == (0, 4)

    @pytest.mark.parametrize("dtype", [torch.uint8, torch.bool, torch.int64])
    def test_masks_nearest(self, dtype) -> None:
        """Masks are warped by the same meshes with nearest sampling: dtype kept, values in {0, 1}, and
        each mask's extent matches its mapped box to within a pixel."""
        masks = _masks().to(dtype)
        out = Retarget(0.5, method="solver")({"image": _image(), "boxes": BOXES, "masks": masks})
        m = out["masks"]
        assert m.dtype == dtype and m.shape == (2, 60, 45)
        assert set(torch.unique(m.to(torch.int64)).tolist()) <= {0, 1}
        for k in range(2):
            ys, xs = torch.nonzero(m[k].to(torch.int64), as_tuple=True)
            extent = torch.tensor([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=torch.float32)
            assert float((extent - out["boxes"][k]).abs().max()) <= 1.5

    def test_single_mask_and_empty_masks(self) -> None:
        """A (H, W) mask stays (h', w'); zero masks (0, H, W) give (0, h', w')."""
        one = Retarget(0.5)({"image": _image(), "boxes": BOXES, "masks": _masks()[0]})["masks"]
        assert one.shape == (60, 45)
        none = Retarget(0.5)({"image": _image(), "boxes": BOXES, "masks": _masks()[:0]})["masks"]
        assert none.shape == (0, 60, 45)

    def test_keypoints(self) -> None:
        """Keypoints (N, K, 2) are mapped by map_points through the meshes; a visibility column is kept."""
        img = _image()
        r = Retargeter(detector=None)
        kps = torch.tensor([[[20.0, 20.0], [30.0, 35.0]], [[60.0, 20.0], [75.0, 40.0]]])
        out = Retarget(0.5, method="solver", retargeter=r)({"image": img, "boxes": BOXES, "keypoints": kps})
        res = r(img[None], (60, 45), [BOXES], method="solver")
        expected = map_points(kps.reshape(-1, 2), res.source_mesh, res.target_mesh).reshape(2, 2, 2)
        torch.testing.assert_close(out["keypoints"], expected)
        vis = torch.cat([kps, torch.tensor([[[2.0], [0.0]], [[1.0], [2.0]]])], -1)
        out3 = Retarget(0.5, method="solver", retargeter=r)({"image": img, "boxes": BOXES, "keypoints": vis})
        torch.testing.assert_close(out3["keypoints"][..., :2], expected)
        assert torch.equal(out3["keypoints"][..., 2], vis[..., 2])

    def test_batch_annotations(self) -> None:
        """A batch takes one entry per image (lists) and returns lists, item by item as for one image."""
        imgs = torch.stack([_image(), _image(seed=1)])
        boxes = [BOXES, BOXES[:1] + 2]
        t = Retarget(0.5, method="solver")
        out = t({"image": imgs, "boxes": boxes, "masks": [_masks(), _masks()[:1]]})
        assert isinstance(out["boxes"], list) and [b.shape for b in out["boxes"]] == [(2, 4), (1, 4)]
        assert [m.shape for m in out["masks"]] == [(2, 60, 45), (1, 60, 45)]
        single = t({"image": imgs[1], "boxes": boxes[1]})
        torch.testing.assert_close(out["boxes"][1], single["boxes"])
        torch.testing.assert_close(out["image"][1], single["image"])

    def test_numpy_image(self) -> None:
        """A numpy (H, W, 3) uint8 image comes back as numpy, like retarget()."""
        img = (np.random.default_rng(0).random((60, 90, 3)) * 255).astype(np.uint8)
        out, target = Retarget(0.5)((img, {"boxes": BOXES.numpy()}))
        assert isinstance(out, np.ndarray) and out.shape == (60, 45, 3) and out.dtype == np.uint8
        assert target["boxes"].shape == (2, 4)

    def test_gradients(self) -> None:
        """The transform is differentiable: the image and float boxes that require grad get gradients."""
        img = _image().double().requires_grad_()
        boxes = BOXES.double().requires_grad_()
        out = Retarget(0.5, method="net")({"image": img, "boxes": boxes})
        (out["image"].sum() + out["boxes"].sum()).backward()
        assert img.grad is not None and float(img.grad.abs().sum()) > 0
        assert boxes.grad is not None and float(boxes.grad.abs().sum()) > 0

    def test_retargeter_is_a_submodule(self) -> None:
        """The Retargeter is registered (it follows .to() and shows in repr)."""
        t = Retarget(0.5)
        assert any(isinstance(m, Retargeter) for m in t.modules())
        assert "ratio=0.5" in repr(t)

    @pytest.mark.parametrize(
        ("kwargs", "exc", "match"),
        [
            ({}, ValueError, "exactly one"),
            ({"ratio": 0.5, "size": (4, 4)}, ValueError, "exactly one"),
            ({"ratio": -1.0}, ValueError, "ratio"),
            ({"ratio": "half"}, ValueError, "ratio"),
            ({"ratio": (1.0, 0.5, 2.0)}, ValueError, "ratio"),
            ({"size": (0, 4)}, ValueError, "size"),
            ({"ratio": 0.5, "method": "magic"}, ValueError, "method"),
            ({"ratio": 0.5, "retargeter": object()}, TypeError, "retargeter"),
        ],
    )
    def test_bad_options(self, kwargs, exc, match) -> None:
        """Bad options raise at construction, naming the argument."""
        with pytest.raises(exc, match=match):
            Retarget(**kwargs)

    def test_bad_samples(self) -> None:
        """Bad annotations raise errors that name them."""
        t = Retarget(0.5)
        with pytest.raises(ValueError, match="boxes"):
            t({"image": _image(), "boxes": torch.tensor([[0.0, 0.0, 200.0, 10.0]])})
        with pytest.raises(ShapeError, match="masks"):
            t({"image": _image(), "boxes": BOXES, "masks": torch.zeros(2, 10, 10)})
        with pytest.raises(ShapeError, match="keypoints"):
            t({"image": _image(), "boxes": BOXES, "keypoints": torch.zeros(2, 4)})
        with pytest.raises(ShapeError, match="per-image"):
            t({"image": torch.stack([_image(), _image()]), "boxes": BOXES})
        with pytest.raises(KeyError, match="image_key"):
            t({"img": _image()})
        with pytest.raises(TypeError, match="image"):
            t("not an image")


class TestTvTensors:
    """With torchvision installed, tv_tensors go through as tv_tensors (skipped without it)."""

    def test_compose(self) -> None:
        """In v2.Compose: Image, BoundingBoxes (XYWH), Mask and KeyPoints come back typed, new canvas."""
        tv_tensors, v2 = _tv()
        img = tv_tensors.Image(_image())
        xywh = torch.cat([BOXES[:, :2], BOXES[:, 2:] - BOXES[:, :2]], 1)
        boxes = tv_tensors.BoundingBoxes(xywh, format="XYWH", canvas_size=(60, 90))
        target = {"boxes": boxes, "masks": tv_tensors.Mask(_masks()), "labels": torch.tensor([1, 2])}
        if hasattr(tv_tensors, "KeyPoints"):
            target["keypoints"] = tv_tensors.KeyPoints(torch.tensor([[[20.0, 20.0]]]), canvas_size=(60, 90))
        pipe = v2.Compose([v2.ToDtype(torch.float32, scale=True), Retarget(0.5, method="solver")])
        out_img, out = pipe(img, target)
        assert isinstance(out_img, tv_tensors.Image) and out_img.shape == (3, 60, 45)
        assert isinstance(out["boxes"], tv_tensors.BoundingBoxes)
        assert tuple(out["boxes"].canvas_size) == (60, 45)
        assert out["boxes"].format.name == "XYWH"
        assert isinstance(out["masks"], tv_tensors.Mask) and out["masks"].shape == (2, 60, 45)
        plain = Retarget(0.5, method="solver")({"image": _image(), "boxes": BOXES})["boxes"]
        xyxy = torch.cat([out["boxes"][:, :2], out["boxes"][:, :2] + out["boxes"][:, 2:]], 1)
        torch.testing.assert_close(xyxy.as_subclass(torch.Tensor), plain)
        if "keypoints" in target:
            assert isinstance(out["keypoints"], tv_tensors.KeyPoints)
            assert tuple(out["keypoints"].canvas_size) == (60, 45)

    def test_then_torchvision_transform(self) -> None:
        """A torchvision transform after Retarget sees the new canvas (a flip mirrors the mapped boxes)."""
        tv_tensors, v2 = _tv()
        boxes = tv_tensors.BoundingBoxes(BOXES, format="XYXY", canvas_size=(60, 90))
        sample = {"image": tv_tensors.Image(_image()), "boxes": boxes}
        mapped = Retarget(0.5, method="solver")(sample)["boxes"]
        pipe = v2.Compose([Retarget(0.5, method="solver"), v2.RandomHorizontalFlip(p=1.0)])
        flipped = pipe(sample)["boxes"].as_subclass(torch.Tensor)
        torch.testing.assert_close(flipped[:, 0], 45 - mapped[:, 2].as_subclass(torch.Tensor))

    def test_rotated_boxes_rejected(self) -> None:
        """Rotated box formats raise ValueError naming the format."""
        tv_tensors, _ = _tv()
        if "XYWHR" not in tv_tensors.BoundingBoxFormat.__members__:
            pytest.skip("this torchvision has no rotated boxes")
        rotated = [[10.0, 10.0, 20.0, 20.0, 0.0]]
        boxes = tv_tensors.BoundingBoxes(rotated, format="XYWHR", canvas_size=(60, 90))
        with pytest.raises(ValueError, match="XYWHR"):
            Retarget(0.5)({"image": _image(), "boxes": boxes})
