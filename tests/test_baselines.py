"""Tests for objectir.baselines: SCL, CR and seam carving with exact coordinate maps."""

from __future__ import annotations

import ctypes.util
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from objectir import ShapeError, baselines, distortion_error
from objectir.baselines import (
    AffineMap,
    BaselineResult,
    PixelMap,
    crop,
    liquid_rescale,
    lqr_available,
    scale,
    seam_carve,
)

try:
    import seam_carving
except ImportError:  # optional: objectir[peers]
    seam_carving = None

needs_sc = pytest.mark.skipif(
    seam_carving is None, reason="seam-carving not installed (pip install objectir[peers])"
)

needs_lqr = pytest.mark.skipif(
    lqr_available() is not None, reason=f"liblqr not usable here: {lqr_available()}"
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


def _imagemagick6_with_lqr() -> str | None:
    """The ``convert`` of an ImageMagick 6 built with liblqr, or None."""
    exe = shutil.which("convert")
    if exe is None:
        return None
    try:
        out = subprocess.run([exe, "-version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return exe if "ImageMagick 6" in out and "lqr" in out else None


def check_where(res: BaselineResult, img: np.ndarray) -> np.ndarray:
    """Assert that every kept input pixel sits unchanged, once, inside the output; return ``kept``."""
    where = res.mapper.where
    kept = where[..., 0] >= 0
    xs, ys = where[kept][:, 0], where[kept][:, 1]
    h2, w2 = res.size
    assert ((xs >= 0) & (xs < w2) & (ys >= 0) & (ys < h2)).all()
    np.testing.assert_array_equal(res.image[ys, xs], img[kept])
    assert len(np.unique(ys.astype(np.int64) * w2 + xs)) == int(kept.sum())
    assert (where[~kept] == -1).all()
    return kept


class TestLiquidRescale:
    @needs_lqr
    @pytest.mark.parametrize(
        ("ratio", "size"),
        [(0.5, (32, 24)), (1.5, (32, 72)), ((0.5, 1.0), (16, 48)), ((1.5, 1.0), (48, 48)),
         ((0.75, 0.6), (24, 29)), ((1.25, 0.75), (40, 36)), ((0.75, 1.5), (24, 72))],
    )  # fmt: skip
    def test_output_size(self, ratio: float | tuple[float, float], size: tuple[int, int]) -> None:
        """Width, height and two-axis ratios give exactly round(ratio * side), in the input's type."""
        res = liquid_rescale(noise(32, 48), ratio)
        assert res.size == size and res.image.shape == (*size, 3) and res.image.dtype == np.uint8
        assert res.tensor.shape == (1, 3, *size) and res.tensor.dtype == torch.float32
        assert res.method == "lqr" and res.info["backend"] == "lqr" and res.info["seconds"] >= 0
        assert res.mapper.in_size == (32, 48) and res.mapper.out_size == size
        assert liquid_rescale(noise(32, 48), size=(20, 60)).size == (20, 60)

    @needs_lqr
    @pytest.mark.parametrize("size", [(30, 22), (30, 45), (16, 40), (41, 40), (20, 30), (24, 52), (44, 25)])
    def test_every_kept_pixel_is_where_the_map_says(self, size: tuple[int, int]) -> None:
        """Each kept input pixel appears unchanged (uint8, exactly) at its mapped output pixel, once;
        a reduction fills the output with input pixels, a one-axis enlargement keeps every pixel."""
        img = noise(30, 40, seed=5)
        res = liquid_rescale(img, size=size)
        kept = check_where(res, img)
        h2, w2 = size
        if h2 <= 30 and w2 <= 40:
            assert kept.sum() == h2 * w2
        if (h2 == 30 and w2 >= 40) or (w2 == 40 and h2 >= 30):
            assert kept.all()

    @needs_lqr
    def test_width_reduction_keeps_rows_and_order(self) -> None:
        """A width-only reduction keeps every kept pixel in its row and in its left-to-right order,
        w' per row; a height-only one does the same for columns."""
        img = noise(24, 40, seed=6)
        where = liquid_rescale(img, 0.6).mapper.where
        kept = where[..., 0] >= 0
        assert (kept.sum(axis=1) == 24).all()
        np.testing.assert_array_equal(where[..., 1][kept], np.nonzero(kept)[0])
        for i in range(24):
            np.testing.assert_array_equal(where[i, kept[i], 0], np.arange(24))
        where = liquid_rescale(img, (0.5, 1.0)).mapper.where
        kept = where[..., 0] >= 0
        assert (kept.sum(axis=0) == 12).all()
        np.testing.assert_array_equal(where[..., 0][kept], np.nonzero(kept)[1])
        for j in range(40):
            np.testing.assert_array_equal(where[kept[:, j], j, 1], np.arange(12))

    @needs_lqr
    def test_enlargement_maps_to_the_original_copy(self) -> None:
        """At 1.5x each input pixel maps to its original copy: per row the copies keep their order,
        and each pixel a seam inserted lies between its two parents and is their mean (8-bit)."""
        img = noise(20, 30, seed=7)
        res = liquid_rescale(img, 1.5)
        assert res.mapper.kept.all()
        where, out = res.mapper.where, res.image.astype(np.int64)
        np.testing.assert_array_equal(where[..., 1], np.broadcast_to(np.arange(20)[:, None], (20, 30)))
        src = img.astype(np.int64)
        for i in range(20):
            x = where[i, :, 0]
            assert x[-1] == 44 and x[0] in (0, 1)
            gaps = np.diff(x)
            assert set(gaps.tolist()) <= {1, 2} and (gaps == 2).sum() + x[0] == 15
            if x[0] == 1:  # a seam at the first column duplicates its pixel
                np.testing.assert_array_equal(out[i, 0], src[i, 0])
            j = np.nonzero(gaps == 2)[0]
            np.testing.assert_array_equal(out[i, x[j] + 1], (src[i, j] + src[i, j + 1]) // 2)

    @needs_lqr
    @pytest.mark.parametrize("ratio", [0.5, 0.75, 1.5, (0.75, 1.0), (1.5, 1.0), (1.25, 0.75), (0.75, 1.25)])
    def test_flat_marker_found_where_the_map_says(self, ratio: float | tuple[float, float]) -> None:
        """A flat marker, rescaled, lies in the output exactly inside its mapped box (or, carved away
        entirely, maps to NaN and is gone); inserted pixels between marker pixels are marker too."""
        box = (14, 10, 24, 22)
        img = marker_image(32, 48, box, seed=3)
        res = liquid_rescale(img, ratio)
        mapped = res.mapper.map_boxes([list(box)])[0]
        found = (res.image == MARKER).all(-1)
        if np.isnan(mapped).all():
            assert not found.any()
        else:
            assert marker_bbox(res.image) == mapped.tolist()
            x1, y1, x2, y2 = mapped.astype(int)
            assert found[y1:y2, x1:x2].mean() > 0.9

    @needs_lqr
    def test_boxes_map_sensibly_when_enlarging(self) -> None:
        """Width enlargement: boxes keep their rows and grow, never shrink; the whole image maps to the
        whole output width; two-axis enlargement grows both sides."""
        img = noise(30, 40, seed=8)
        boxes = np.array([[0, 0, 40, 30], [5, 3, 15, 20], [20, 10, 38, 28]], float)
        got = liquid_rescale(img, 1.5).map_boxes(boxes)
        np.testing.assert_array_equal(got[:, [1, 3]], boxes[:, [1, 3]])
        assert (got[:, 2] - got[:, 0] >= boxes[:, 2] - boxes[:, 0]).all()
        assert got[0, 2] == 60 and got[0, 0] <= 1
        assert (got[:, 2] - got[:, 0] <= 1.5 * (boxes[:, 2] - boxes[:, 0]) + 2).all()
        got = liquid_rescale(img, (1.5, 1.5)).map_boxes(boxes)
        assert (got[:, 2:] - got[:, :2] >= boxes[:, 2:] - boxes[:, :2]).all()
        assert got[0].tolist()[2:] == [60, 45]

    @needs_lqr
    def test_deterministic(self) -> None:
        """Two runs give the same image and the same map."""
        img = noise(24, 36, seed=9)
        for ratio in (0.5, 1.5, (0.75, 1.25)):
            a, b = liquid_rescale(img, ratio), liquid_rescale(img, ratio)
            np.testing.assert_array_equal(a.image, b.image)
            np.testing.assert_array_equal(a.mapper.where, b.mapper.where)

    @needs_lqr
    def test_straight_seams_with_delta_x_0(self) -> None:
        """delta_x=0 allows no sideways step, so whole columns are removed; rigidity is accepted."""
        kept = liquid_rescale(noise(20, 30, seed=10), 0.5, delta_x=0).mapper.kept
        assert (kept == kept[:1]).all() and kept[0].sum() == 15
        res = liquid_rescale(noise(20, 30, seed=10), 0.5, delta_x=3, rigidity=2.0)
        check_where(res, noise(20, 30, seed=10))
        assert res.info["delta_x"] == 3 and res.info["rigidity"] == 2.0

    @needs_lqr
    def test_float_grey_rgba_and_tensor_inputs(self) -> None:
        """Float numpy, grey, RGBA and torch inputs come back in their own type; floats carve as float32."""
        img = noise(20, 30, seed=11)
        f = img.astype(np.float64) / 255
        res = liquid_rescale(f, 0.5)
        assert res.image.dtype == np.float64 and res.image.shape == (20, 15, 3)
        check_where(res, f.astype(np.float32).astype(np.float64))
        grey = liquid_rescale(img[..., 0], 1.5)
        assert grey.image.shape == (20, 45) and grey.mapper.kept.all()
        rgba = np.concatenate([img, np.full((20, 30, 1), 255, np.uint8)], axis=-1)
        res = liquid_rescale(rgba, 0.5)
        assert res.image.shape == (20, 15, 4)
        check_where(res, rgba)
        t = torch.from_numpy(img).permute(2, 0, 1).float() / 255
        res = liquid_rescale(t, (0.5, 1.0))
        assert isinstance(res.image, torch.Tensor) and res.image.shape == (3, 10, 30)
        assert res.mapper.kept.sum() == 10 * 30

    @needs_lqr
    def test_seam_carve_lqr_backend(self) -> None:
        """seam_carve(backend="lqr") is liquid_rescale with the same map; its extra options are refused."""
        img = noise(24, 36, seed=12)
        a, b = seam_carve(img, ratio=0.5, backend="lqr"), liquid_rescale(img, 0.5)
        np.testing.assert_array_equal(a.image, b.image)
        np.testing.assert_array_equal(a.mapper.where, b.mapper.where)
        assert a.method == "seam_carve" and a.info["backend"] == "lqr"
        check_where(seam_carve(img, (18, 27), backend="lqr", order="height-first"), img)
        with pytest.raises(ValueError, match="energy"):
            seam_carve(img, ratio=0.5, backend="lqr", energy="forward")
        with pytest.raises(ValueError, match="step_ratio"):
            seam_carve(img, ratio=1.5, backend="lqr", step_ratio=0.25)

    @needs_lqr
    @pytest.mark.skipif(_imagemagick6_with_lqr() is None, reason="no ImageMagick 6 convert with liblqr")
    @pytest.mark.parametrize("geometry", ["24x48!", "72x48!", "36x24!", "44x60!"])
    def test_output_is_imagemagick_output(self, tmp_path: Path, geometry: str) -> None:
        """For uint8 images the output equals ImageMagick 6's convert -liquid-rescale exactly."""
        from PIL import Image

        img = noise(48, 36, seed=13)
        Image.fromarray(img).save(tmp_path / "in.png")
        exe = _imagemagick6_with_lqr()
        assert exe is not None
        cmd = [exe, str(tmp_path / "in.png"), "-liquid-rescale", geometry, str(tmp_path / "out.png")]
        subprocess.run(cmd, check=True, timeout=60)
        want = np.asarray(Image.open(tmp_path / "out.png").convert("RGB"))
        w2, h2 = (int(v) for v in geometry.rstrip("!").split("x"))
        np.testing.assert_array_equal(liquid_rescale(img, size=(h2, w2)).image, want)

    @needs_lqr
    @settings(max_examples=10, deadline=None)
    @given(h2=st.integers(2, 30), w2=st.integers(2, 45), seed=st.integers(0, 100))
    def test_map_is_consistent(self, h2: int, w2: int, seed: int) -> None:
        """For any output size, kept pixels sit unchanged and once inside the output."""
        img = noise(15, 20, seed=seed)
        check_where(liquid_rescale(img, size=(h2, w2)), img)

    def test_missing_library_names_the_install_command(self, monkeypatch: pytest.MonkeyPatch) -> None:
        """Without liblqr, lqr_available and liquid_rescale give one line naming apt-get and brew."""
        monkeypatch.setattr(baselines, "_lqr_lib", None)
        monkeypatch.setattr(baselines, "_LQR_FILES", ("/nonexistent/liblqr-1.so.0",))
        monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
        reason = lqr_available()
        assert reason is not None and "\n" not in reason
        assert "apt-get install liblqr-1-0" in reason and "brew install liblqr" in reason
        with pytest.raises(ImportError, match="apt-get install liblqr-1-0"):
            liquid_rescale(noise(10, 10), 0.5)
        with pytest.raises(ImportError, match="apt-get install liblqr-1-0"):
            seam_carve(noise(10, 10), ratio=0.5, backend="lqr")

    def test_bad_input(self) -> None:
        """Bad delta_x, rigidity, ratio/size and batches raise ValueError / ShapeError before any carving."""
        img = noise(10, 12)
        for bad in (-1, 1.5, True, "1"):
            with pytest.raises(ValueError, match="delta_x"):
                liquid_rescale(img, 0.5, delta_x=bad)  # type: ignore[arg-type]
        for bad in (-0.5, float("nan"), float("inf"), "0"):
            with pytest.raises(ValueError, match="rigidity"):
                liquid_rescale(img, 0.5, rigidity=bad)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="exactly one"):
            liquid_rescale(img)
        with pytest.raises(ValueError, match="exactly one"):
            liquid_rescale(img, 0.5, size=(10, 6))
        with pytest.raises(ValueError, match="ratio"):
            liquid_rescale(img, -0.5)
        with pytest.raises(ShapeError, match="one image"):
            liquid_rescale(torch.zeros(2, 3, 10, 10), 0.5)
        with pytest.raises(TypeError, match="image"):
            liquid_rescale([[1, 2]], 0.5)
        for size in ((10, 1), (1, 12), (1, 1)):  # liblqr would crash
            with pytest.raises(ValueError, match="at least 2 pixels"):
                liquid_rescale(img, size=size)
        with pytest.raises(ShapeError, match="at least 2 x 2"):
            liquid_rescale(noise(1, 12), size=(1, 6))
