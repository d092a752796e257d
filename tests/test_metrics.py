"""Tests for objectir.metrics: the paper's distortion error (Sec. 3.3) and scale retention."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from objectir._checks import ShapeError
from objectir.mesh import Mesh
from objectir.metrics import distortion_error, scale_retention
from objectir.warp import map_boxes

BOXES_IN = [[0.0, 0.0, 10.0, 20.0], [5.0, 5.0, 15.0, 10.0], [2.0, 3.0, 8.0, 6.0]]


def _scaled(boxes, fx: float, fy: float):
    return [[x1 * fx, y1 * fy, x2 * fx, y2 * fy] for x1, y1, x2, y2 in boxes]


_box = st.tuples(st.floats(0, 100), st.floats(0, 100), st.floats(0.5, 100), st.floats(0.5, 100)).map(
    lambda t: [t[0], t[1], t[0] + t[2], t[1] + t[3]]
)


class TestDistortionError:
    def test_hand_computed(self):
        """ar 0.5 -> 0.25 (error .5), ar 2 -> 3 (error .5), ar 2 -> 2 (error 0): mean 1/3."""
        out = [[0.0, 0.0, 5.0, 20.0], [0.0, 0.0, 6.0, 2.0], [0.0, 0.0, 4.0, 2.0]]
        assert distortion_error(BOXES_IN, out, reduction="none").tolist() == pytest.approx([0.5, 0.5, 0.0])
        assert distortion_error(BOXES_IN, out) == pytest.approx(1 / 3)

    @pytest.mark.parametrize("r", [0.25, 0.5, 0.8, 1.0, 1.5, 3.0])
    def test_width_scaling_gives_abs_one_minus_r(self, r):
        """Scaling only the width by r gives exactly |1 - r| for every object."""
        errs = distortion_error(BOXES_IN, _scaled(BOXES_IN, r, 1.0), reduction="none")
        assert errs.tolist() == pytest.approx([abs(1 - r)] * 3, rel=1e-12, abs=1e-12)

    @pytest.mark.parametrize("r", [0.3, 1.0, 2.0])
    def test_uniform_scaling_is_zero(self, r):
        """Scaling both axes by the same r leaves every aspect ratio: error 0."""
        assert distortion_error(BOXES_IN, _scaled(BOXES_IN, r, r)) == pytest.approx(0.0, abs=1e-12)

    @pytest.mark.parametrize(
        "vanished",
        [None, [math.nan] * 4, [3.0, 3.0, 3.0, 9.0], [3.0, 3.0, 9.0, 3.0], [5.0, 1.0, 2.0, 9.0]],
        ids=["None", "nan", "zero-width", "zero-height", "negative-width"],
    )
    def test_vanished_counts_error_one(self, vanished):
        """A vanished object (None, NaN, w <= 0 or h <= 0) counts ar_out = 0, error 1."""
        out = [[0.0, 0.0, 10.0, 20.0], vanished, [2.0, 3.0, 8.0, 6.0]]
        assert distortion_error(BOXES_IN, out, reduction="none").tolist() == [0.0, 1.0, 0.0]
        assert distortion_error(BOXES_IN, out) == pytest.approx(1 / 3)

    def test_accepts_tensors_arrays_and_lists(self):
        """Tensors, numpy arrays (with NaN rows) and lists give the same result."""
        out = [[0.0, 0.0, 5.0, 20.0], None, [0.0, 0.0, 4.0, 2.0]]
        out_arr = np.array([[0.0, 0.0, 5.0, 20.0], [np.nan] * 4, [0.0, 0.0, 4.0, 2.0]])
        ref = distortion_error(BOXES_IN, out)
        assert distortion_error(np.array(BOXES_IN), out_arr) == ref
        assert distortion_error(torch.tensor(BOXES_IN), torch.from_numpy(out_arr).float()) == pytest.approx(
            ref
        )
        assert distortion_error(np.array(BOXES_IN, dtype=np.int64), np.array(out, dtype=object)) == ref
        assert distortion_error([torch.tensor(b) for b in BOXES_IN], out) == pytest.approx(ref)

    def test_reductions(self):
        """mean, sum and none agree; none is a float64 (N,) array; mean/sum are floats."""
        out = _scaled(BOXES_IN, 0.5, 1.0)
        per = distortion_error(BOXES_IN, out, reduction="none")
        assert isinstance(per, np.ndarray) and per.dtype == np.float64 and per.shape == (3,)
        total = distortion_error(BOXES_IN, out, reduction="sum")
        mean = distortion_error(BOXES_IN, out)
        assert isinstance(total, float) and isinstance(mean, float)
        assert total == pytest.approx(per.sum()) and mean == pytest.approx(per.mean())

    def test_no_objects(self):
        """N = 0: mean is NaN (nothing to score), sum 0, none an empty array."""
        assert math.isnan(distortion_error([], []))
        assert distortion_error(np.zeros((0, 4)), torch.zeros(0, 4), reduction="sum") == 0.0
        assert distortion_error([], [], reduction="none").shape == (0,)

    def test_mapped_boxes_of_a_rigid_squash(self):
        """Boxes mapped through a rigid half-width mesh (any method's output boxes) give 0.5 each."""
        boxes = torch.tensor(BOXES_IN)
        out = map_boxes(boxes, Mesh.rigid(32, 32, grid=(4, 4)), Mesh.rigid(32, 16, grid=(4, 4)))
        assert distortion_error(boxes, out, reduction="none").tolist() == pytest.approx([0.5] * 3, abs=1e-6)

    @settings(max_examples=50, deadline=None, derandomize=True)
    @given(boxes=st.lists(_box, min_size=1, max_size=6), r=st.floats(0.05, 4.0))
    def test_width_scaling_invariant(self, boxes, r):
        """For any boxes and width factor r, every per-object error is |1 - r| and the mean too."""
        errs = distortion_error(boxes, _scaled(boxes, r, 1.0), reduction="none")
        np.testing.assert_allclose(errs, abs(1 - r), rtol=1e-9, atol=1e-9)

    @pytest.mark.parametrize(
        ("boxes_in", "boxes_out", "kwargs", "exc", "match"),
        [
            ([[0, 0, 1]], [[0, 0, 1, 1]], {}, ShapeError, "boxes_in"),
            (np.zeros((2, 3)), [[0, 0, 1, 1]] * 2, {}, ShapeError, "boxes_in"),
            (torch.zeros(1, 2, 4), [[0, 0, 1, 1]], {}, ShapeError, "boxes_in"),
            ([0, 0, 1, 1], [[0, 0, 1, 1]], {}, ShapeError, "boxes_in"),
            ([[0, 0, 1, 1]], [[0, 0, 1, 1]] * 2, {}, ShapeError, "boxes_out"),
            ([[0, 0, 1, 1]], [[0, 0, 1, 1, 1]], {}, ShapeError, "boxes_out"),
            ([None], [[0, 0, 1, 1]], {}, ValueError, "boxes_in"),
            ([[0, 0, 0, 1]], [[0, 0, 1, 1]], {}, ValueError, "boxes_in"),
            ([[0, 0, math.nan, 1]], [[0, 0, 1, 1]], {}, ValueError, "boxes_in"),
            ([[0, 0, 1, 1]], [[0, 0, math.inf, 1]], {}, ValueError, "boxes_out"),
            ("boxes", [[0, 0, 1, 1]], {}, TypeError, "boxes_in"),
            ([[0, 0, "a", 1]], [[0, 0, 1, 1]], {}, TypeError, "boxes_in"),
            ([[0, 0, 1, 1]], [[0, 0, 1, 1]], {"reduction": "max"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, boxes_in, boxes_out, kwargs, exc, match):
        """Bad inputs raise the documented error naming the argument."""
        with pytest.raises(exc, match=match):
            distortion_error(boxes_in, boxes_out, **kwargs)


class TestScaleRetention:
    def test_hand_computed(self):
        """Areas 200 -> 50, 50 -> 50, 18 -> 0 (vanished) with s = 0.5: 1, 4, 0."""
        out = [[0.0, 0.0, 5.0, 10.0], [0.0, 0.0, 10.0, 5.0], None]
        per = scale_retention(BOXES_IN, out, 0.5, reduction="none")
        assert per.tolist() == pytest.approx([1.0, 4.0, 0.0])
        assert scale_retention(BOXES_IN, out, 0.5) == pytest.approx(5 / 3)

    @pytest.mark.parametrize("r", [0.25, 0.5, 1.0, 2.0])
    def test_uniform_scaling_by_s_is_one(self, r):
        """Objects scaled uniformly by s keep all of their expected area: retention 1."""
        assert scale_retention(BOXES_IN, _scaled(BOXES_IN, r, r), r) == pytest.approx(1.0)

    def test_width_squash(self):
        """A width-only squash by r with the adaptive s = sqrt(r) retains r / s^2 = 1."""
        r = 0.5
        assert scale_retention(BOXES_IN, _scaled(BOXES_IN, r, 1.0), math.sqrt(r)) == pytest.approx(1.0)
        # with the full-size expectation s = 1 the same output keeps only half of each area
        assert scale_retention(BOXES_IN, _scaled(BOXES_IN, r, 1.0), 1.0) == pytest.approx(0.5)

    def test_vanished_counts_zero(self):
        """None, NaN and empty output boxes count 0."""
        out = [None, [math.nan] * 4, [3.0, 3.0, 3.0, 5.0]]
        assert scale_retention(BOXES_IN, out, 1.0, reduction="none").tolist() == [0.0, 0.0, 0.0]

    def test_reductions_and_empty(self):
        """sum and mean agree with none; N = 0 gives NaN for mean and 0 for sum."""
        out = _scaled(BOXES_IN, 0.5, 0.7)
        per = scale_retention(BOXES_IN, out, 0.6, reduction="none")
        assert scale_retention(BOXES_IN, out, 0.6, reduction="sum") == pytest.approx(per.sum())
        assert scale_retention(BOXES_IN, out, 0.6) == pytest.approx(per.mean())
        assert math.isnan(scale_retention([], [], 1.0))
        assert scale_retention([], [], 1.0, reduction="sum") == 0.0

    @pytest.mark.parametrize(
        ("scale", "kwargs", "exc", "match"),
        [
            (0.0, {}, ValueError, "scale"),
            (-1.0, {}, ValueError, "scale"),
            (math.nan, {}, ValueError, "scale"),
            ("half", {}, TypeError, "scale"),
            (1.0, {"reduction": "avg"}, ValueError, "reduction"),
        ],
    )
    def test_bad_inputs(self, scale, kwargs, exc, match):
        """Bad scale or reduction raise naming the argument; box checks are distortion_error's."""
        with pytest.raises(exc, match=match):
            scale_retention(BOXES_IN, BOXES_IN, scale, **kwargs)
        with pytest.raises(ShapeError, match="boxes_out"):
            scale_retention(BOXES_IN, BOXES_IN[:2], 1.0)
