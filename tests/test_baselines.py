"""Tests for objectir.baselines: SCL, CR and seam carving with exact coordinate maps."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from objectir import ShapeError, distortion_error
from objectir.baselines import AffineMap, BaselineResult, PixelMap, crop, scale, seam_carve

try:
    import seam_carving
except ImportError:  # optional: objectir[peers]
    seam_carving = None

needs_sc = pytest.mark.skipif(
    seam_carving is None, reason="seam-carving not installed (pip install objectir[peers])"
)

MARKER = np.array([255, 0, 255], dtype=np.uint8)


def noise(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Textured uint8 RGB noise whose pixels are never the marker colour."""
    img = (np.random.default_rng(seed).random((h, w, 3)) * 200).astype(np.uint8)
    img[..., 1] |= 1  # green never 0, so no pixel equals MARKER
    return img


def marker_image(h: int, w: int, box: tuple[int, int, int, int], seed: int = 0) -> np.ndarray:
    x1, y1, x2, y2 = box
    img = noise(h, w, seed)
    img[y1:y2, x1:x2] = MARKER
    return img


def marker_bbox(img: np.ndarray) -> list[float]:
    ys, xs = np.nonzero((img == MARKER).all(-1))
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)]


class TestScale:
    def test_smoke(self) -> None:
        """scale returns a BaselineResult of the requested size in the input's type."""
        res = scale(noise(40, 60), (40, 30))
        assert isinstance(res, BaselineResult)
        assert res.image.shape == (40, 30, 3) and res.image.dtype == np.uint8
        assert res.tensor.shape == (1, 3, 40, 30) and res.size == (40, 30) and res.method == "scale"
        assert res.info["seconds"] >= 0

    @pytest.mark.parametrize(
        ("image", "shape"),
        [
            (np.zeros((20, 30), np.uint8), (20, 15)),
            (np.zeros((20, 30, 3), np.float32), (20, 15, 3)),
            (torch.zeros(3, 20, 30), (3, 20, 15)),
            (torch.zeros(1, 4, 20, 30), (1, 4, 20, 15)),
        ],
    )
    def test_layouts(self, image: object, shape: tuple[int, ...]) -> None:
        """Numpy HW/HWC and torch CHW/BCHW come back in their own layout."""
        assert tuple(scale(image, ratio=0.5).image.shape) == shape

    def test_boxes_map_exactly(self) -> None:
        """Boxes follow x' = x w'/w, y' = y h'/h, so a width-only scale gives E = |1 - w'/w|."""
        res = scale(noise(40, 60), ratio=(0.5, 1.5))
        assert res.size == (20, 90)
        got = res.mapper.map_boxes([[10, 4, 20, 24]])
        np.testing.assert_allclose(got, [[15, 2, 30, 12]])
        boxes = np.array([[0, 0, 10, 10], [5, 5, 30, 20]], float)
        res = scale(noise(40, 60), ratio=0.75)
        assert distortion_error(boxes, res.mapper(boxes)) == pytest.approx(0.25, abs=1e-12)

    def test_matches_bilinear_resize(self) -> None:
        """SCL is one antialiased bilinear resize of the whole image."""
        x = torch.rand(1, 3, 24, 36, generator=torch.Generator().manual_seed(0))
        want = torch.nn.functional.interpolate(
            x, (24, 18), mode="bilinear", align_corners=False, antialias=True
        )
        torch.testing.assert_close(scale(x, (24, 18)).tensor, want)

    def test_errors(self) -> None:
        """Neither or both of size and ratio, and batches, are refused with clear messages."""
        with pytest.raises(ValueError, match="exactly one"):
            scale(noise(10, 10))
        with pytest.raises(ValueError, match="exactly one"):
            scale(noise(10, 10), (5, 5), ratio=0.5)
        with pytest.raises(ShapeError, match="one image"):
            scale(torch.zeros(2, 3, 10, 10), ratio=0.5)
        with pytest.raises(TypeError, match="image"):
            scale([[1, 2]], ratio=0.5)


class TestCrop:
    def test_reduction_is_a_pure_crop(self) -> None:
        """A width reduction cuts the central columns without resampling."""
        img = noise(30, 50)
        res = crop(img, ratio=0.5)
        assert res.info["window"] == [12, 0, 37, 30]
        np.testing.assert_array_equal(res.image, img[:, 12:37])

    def test_boxes_clipped_and_vanish(self) -> None:
        """Boxes are clipped to the window; a box cut out has zero width (vanished)."""
        res = crop(noise(30, 50), ratio=0.5)  # window x in [12, 37)
        got = res.mapper.map_boxes(
            np.array([[0, 0, 10, 10], [10, 5, 20, 15], [14, 2, 30, 20], [40, 0, 50, 5]], float)
        )
        np.testing.assert_allclose(got, [[0, 0, 0, 10], [0, 5, 8, 15], [2, 2, 18, 20], [25, 0, 25, 5]])
        err = distortion_error([[0, 0, 10, 10], [14, 2, 30, 20]], got[[0, 2]], reduction="none")
        np.testing.assert_allclose(err, [1.0, 0.0])

    def test_marker_where_the_map_says(self) -> None:
        """A flat marker inside the window is found in the output exactly at its mapped box."""
        img = marker_image(30, 50, (20, 8, 30, 20))
        res = crop(img, ratio=0.6)
        assert marker_bbox(res.image) == res.mapper.map_boxes([[20, 8, 30, 20]]).tolist()[0]

    def test_enlargement_crops_rows_then_scales(self) -> None:
        """An enlargement keeps the width, crops rows to the target aspect ratio and scales up."""
        res = crop(noise(40, 60), ratio=1.5)
        assert res.size == (40, 90)
        assert res.info["window"] == [0, 6, 60, 33]  # round(60 * 40 / 90) = 27 rows
        sx, sy = res.mapper.scale
        assert sx == pytest.approx(1.5) and sy == pytest.approx(40 / 27)
        # objects keep their aspect ratio up to the window's rounding
        boxes = np.array([[10, 10, 30, 30]], float)
        assert distortion_error(boxes, res.mapper(boxes)) == pytest.approx(abs(1 - 1.5 * 27 / 40), abs=1e-12)

    @settings(max_examples=30, deadline=None)
    @given(
        h=st.integers(8, 40),
        w=st.integers(8, 40),
        rw=st.sampled_from([0.5, 0.75, 1.25, 1.5]),
        box=st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1), st.floats(0, 1)),
    )
    def test_mapped_boxes_lie_in_the_output(self, h: int, w: int, rw: float, box: tuple[float, ...]) -> None:
        """Every mapped box lies inside the output, and its width is 0 exactly when it left the window."""
        x1, x2 = sorted((box[0] * w, box[2] * w))
        y1, y2 = sorted((box[1] * h, box[3] * h))
        res = crop(np.zeros((h, w, 3), np.uint8), ratio=rw)
        b = res.mapper.map_boxes([[x1, y1, x2 + 1e-3, y2 + 1e-3]])[0]
        h2, w2 = res.size
        assert 0 <= b[0] <= b[2] <= w2 and 0 <= b[1] <= b[3] <= h2
        wx0, _, wx1, _ = res.info["window"]
        assert (b[2] - b[0] == 0) == (x2 + 1e-3 <= wx0 or x1 >= wx1)


class TestAffineMap:
    def test_points_outside_are_nan(self) -> None:
        """Points that leave the output map to NaN; points inside map affinely."""
        m = AffineMap((10, 20), (10, 10), scale=(1.0, 1.0), offset=(-5.0, 0.0))
        got = m.map_points([[2.0, 3.0], [7.5, 3.0]])
        assert np.isnan(got[0]).all() and got[1].tolist() == [2.5, 3.0]

    def test_call_dispatch_and_tensors(self) -> None:
        """mapper(x) maps (N, 2) points and (N, 4) boxes; tensors come back as tensors."""
        m = AffineMap((10, 10), (5, 5), scale=(0.5, 0.5))
        out = m(torch.tensor([[2.0, 4.0]]))
        assert isinstance(out, torch.Tensor) and out.tolist() == [[1.0, 2.0]]
        assert m(np.array([[0, 0, 10, 10]])).tolist() == [[0, 0, 5, 5]]
        with pytest.raises(ShapeError, match="coords"):
            m(np.zeros((2, 3)))
        with pytest.raises(ValueError, match="NaN"):
            m.map_boxes([[0, 0, np.nan, 1]])


class TestPixelMap:
    def test_boxes_and_points(self) -> None:
        """A box maps to the bounding box of its surviving pixels; a fully removed one is NaN."""
        where = np.full((2, 4, 2), -1, np.int32)
        where[0, 0], where[0, 3], where[1, 3] = (0, 0), (1, 0), (1, 1)
        m = PixelMap(where, (2, 2))
        got = m.map_boxes([[0, 0, 4, 2], [1, 0, 3, 2], [3, 1, 4, 2]])
        assert got[0].tolist() == [0, 0, 2, 2] and np.isnan(got[1]).all() and got[2].tolist() == [1, 1, 2, 2]
        assert m.map_points([[3.5, 1.25]]).tolist() == [[1.5, 1.25]]
        assert np.isnan(m.map_points([[1.5, 0.5]])).all()
        assert m.kept.sum() == 3

    def test_bad_where(self) -> None:
        """where must be an (H, W, 2) integer array."""
        with pytest.raises(ShapeError, match="where"):
            PixelMap(np.zeros((3, 3)), (3, 3))


class TestSeamCarveOptional:
    def test_missing_package_names_the_extra(self, monkeypatch: pytest.MonkeyPatch) -> None:
        """Without seam-carving, seam_carve raises ImportError naming pip install objectir[peers]."""
        monkeypatch.setitem(sys.modules, "seam_carving", None)
        with pytest.raises(ImportError, match=r"objectir\[peers\]"):
            seam_carve(noise(10, 10), ratio=0.5)

    def test_bad_options(self) -> None:
        """Unknown backends, energies and orders raise ValueError before any work."""
        with pytest.raises(ValueError, match="backend"):
            seam_carve(noise(10, 10), ratio=0.5, backend="lqr-magic")
        with pytest.raises(ValueError, match="energy"):
            seam_carve(noise(10, 10), ratio=0.5, energy="sideways")
        with pytest.raises(ValueError, match="order"):
            seam_carve(noise(10, 10), ratio=0.5, order="random")


@needs_sc
class TestSeamCarve:
    @pytest.mark.parametrize("size", [(24, 20), (24, 52), (16, 36), (30, 28)])
    @pytest.mark.parametrize("order", ["width-first", "height-first"])
    def test_output_is_the_package_output(self, size: tuple[int, int], order: str) -> None:
        """The output equals seam_carving.resize exactly (the bookkeeping changes nothing)."""
        img = noise(24, 36, seed=1)
        res = seam_carve(img, size, order=order)
        want = seam_carving.resize(img, (size[1], size[0]), order=order)
        np.testing.assert_array_equal(res.image, want)
        assert res.size == size and res.info["backend"] == "seam-carving"

    @pytest.mark.parametrize("size", [(24, 18), (24, 60), (18, 36), (30, 30)])
    def test_every_surviving_pixel_is_where_the_map_says(self, size: tuple[int, int]) -> None:
        """Each kept input pixel appears unchanged at its mapped output pixel, each at most once."""
        img = noise(24, 36, seed=2)
        res = seam_carve(img, size)
        where = res.mapper.where
        kept = where[..., 0] >= 0
        xs, ys = where[kept][:, 0], where[kept][:, 1]
        np.testing.assert_array_equal(res.image[ys, xs], img[kept])
        assert len({(x, y) for x, y in zip(xs.tolist(), ys.tolist(), strict=True)}) == int(kept.sum())
        h2, w2 = size
        assert kept.sum() == min(h2, 24) * min(w2, 36)

    @pytest.mark.parametrize("ratio", [0.5, 0.75, 1.5, (0.75, 1.0), (1.25, 0.75)])
    def test_flat_marker_found_where_the_map_says(self, ratio: float | tuple[float, float]) -> None:
        """A flat marker, carved, lies in the output exactly inside its mapped box, filling its corners."""
        box = (14, 10, 24, 22)
        img = marker_image(32, 48, box, seed=3)
        res = seam_carve(img, ratio=ratio)
        mapped = res.mapper.map_boxes([list(box)])[0].tolist()
        assert marker_bbox(res.image) == mapped
        # every output pixel that a marker pixel maps to is marker-coloured
        where = res.mapper.where[box[1] : box[3], box[0] : box[2]].reshape(-1, 2)
        where = where[where[:, 0] >= 0]
        assert (res.image[where[:, 1], where[:, 0]] == MARKER).all()

    def test_float_and_tensor_inputs(self) -> None:
        """Float numpy and torch inputs carve as float32 and come back in their own type."""
        img = noise(20, 30, seed=4)
        out = seam_carve(img.astype(np.float64) / 255, ratio=0.5)
        assert out.image.dtype == np.float64 and out.image.shape == (20, 15, 3)
        t = torch.from_numpy(img).permute(2, 0, 1).float() / 255
        res = seam_carve(t, ratio=0.5)
        assert isinstance(res.image, torch.Tensor) and res.image.shape == (3, 20, 15)
        kept = res.mapper.kept
        assert kept.sum() == 20 * 15

    @settings(max_examples=8, deadline=None)
    @given(w2=st.integers(4, 40), h2=st.integers(4, 20), seed=st.integers(0, 100))
    def test_map_is_consistent(self, w2: int, h2: int, seed: int) -> None:
        """For any size, kept pixels map inside the output, and each output row keeps w' of a reduction."""
        img = noise(12, 20, seed=seed)
        res = seam_carve(img, (h2, w2))
        where = res.mapper.where
        kept = where[..., 0] >= 0
        assert (where[kept][:, 0] < w2).all() and (where[kept][:, 1] < h2).all()
        np.testing.assert_array_equal(res.image[where[kept][:, 1], where[kept][:, 0]], img[kept])
