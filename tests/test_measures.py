"""Tests for objectir.evaluation.measures: the perceptual measures of one output."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from objectir import Mesh
from objectir.evaluation import run_method
from objectir.evaluation.measures import (
    cross_axis_stretch,
    line_bending,
    lost_content,
    mesh_point_map,
    object_scale,
    perceptual_measures,
    point_map_of,
)


def _image(h: int = 48, w: int = 64) -> np.ndarray:
    return (np.random.default_rng(0).random((h, w, 3)) * 255).astype(np.uint8)


def _taller_top(h: int = 40, w: int = 40, w2: int = 20, top: float = 30.0) -> tuple[Mesh, Mesh]:
    """A 2x2 mesh whose top row of quads takes ``top`` of the output's ``h`` rows (input: h / 2)."""
    src = Mesh.rigid(h, w, grid=(2, 2), dtype=torch.float64)
    v = Mesh.rigid(h, w2, grid=(2, 2), dtype=torch.float64).vertices.clone()
    v[:, 1, :, 1] = top
    return src, Mesh(v, (h, w2))


class TestCrossAxisStretch:
    @pytest.mark.parametrize(
        ("method", "ratio"),
        [("scale", 0.5), ("scale", 1.5), ("scale", (0.5, 1.0)), ("crop", 0.5), ("crop", (0.5, 1.0))],
    )
    def test_baselines_are_zero(self, method: str, ratio: object) -> None:
        """Plain scaling and a reducing crop keep the cross axis: stretch 0 (mean and worst)."""
        out = run_method(method, _image(), ratio, np.zeros((0, 4)))
        pair = ratio if isinstance(ratio, tuple) else (1.0, ratio)
        mean, worst = cross_axis_stretch(point_map_of(out), (48, 64), pair)
        assert mean == pytest.approx(0.0, abs=1e-9) and worst == pytest.approx(0.0, abs=1e-9)

    def test_rigid_mesh_is_zero(self) -> None:
        """A rigid-to-rigid mesh warp (plain scaling through meshes) scores 0."""
        f = mesh_point_map(Mesh.rigid(40, 40, grid=(4, 4)), Mesh.rigid(40, 20, grid=(4, 4)))
        assert cross_axis_stretch(f, (40, 40), (1.0, 0.5))[0] == pytest.approx(0.0, abs=1e-9)

    def test_stretched_top_by_hand(self) -> None:
        """Top half 1.5x taller, bottom half 0.5x: area-weighted mean of |log s| and worst log 2."""
        src, tgt = _taller_top()
        mean, worst = cross_axis_stretch(mesh_point_map(src, tgt), (40, 40), (1.0, 0.5), cells=40)
        # output areas: top 30 rows, bottom 10 rows of equal width; lattice cells straddling y=20 mix
        want = (30 * math.log(1.5) + 10 * math.log(2.0)) / 40
        assert mean == pytest.approx(want, rel=0.05)
        assert worst == pytest.approx(math.log(2.0), rel=0.02)

    def test_two_axis_relative_to_scaling(self) -> None:
        """For a two-axis change the cross axis is judged against plain scaling's own scale."""
        f = lambda p: p * np.array([0.5, 0.8])  # noqa: E731
        assert cross_axis_stretch(f, (40, 60), (0.8, 0.5))[0] == pytest.approx(0.0, abs=1e-12)
        g = lambda p: p * np.array([0.5, 1.0])  # noqa: E731
        assert cross_axis_stretch(g, (40, 60), (0.8, 0.5))[0] == pytest.approx(math.log(1 / 0.8))


class TestLineBending:
    def test_straight_lines_score_zero(self) -> None:
        """Scaling keeps lines straight; the stretched-top mesh does too (its lines stay horizontal)."""
        assert line_bending(lambda p: p * 0.5, (40, 60), (1.0, 0.5)) == pytest.approx(0.0, abs=1e-9)
        src, tgt = _taller_top()
        assert line_bending(mesh_point_map(src, tgt), (40, 40), (1.0, 0.5)) == pytest.approx(0.0, abs=1e-9)

    def test_bent_middle_line(self) -> None:
        """Moving the middle vertex of the middle row bends the horizontal lines near it."""
        src = Mesh.rigid(40, 40, grid=(2, 2), dtype=torch.float64)
        v = Mesh.rigid(40, 20, grid=(2, 2), dtype=torch.float64).vertices.clone()
        v[:, 1, 1, 1] = 28.0
        bend = line_bending(mesh_point_map(src, Mesh(v, (40, 20))), (40, 40), (1.0, 0.5))
        assert bend > 0.5


class TestLostContent:
    def test_crop_loses_the_cut(self) -> None:
        """A centre crop to half the width loses half of the input; scaling loses nothing."""
        img = _image()
        crop = run_method("crop", img, 0.5, np.zeros((0, 4)))
        scale = run_method("scale", img, 0.5, np.zeros((0, 4)))
        assert lost_content(point_map_of(crop), (48, 64), (48, 32)) == pytest.approx(0.5, abs=0.02)
        assert lost_content(point_map_of(scale), (48, 64), (48, 32)) == 0.0


class TestObjectScale:
    def test_by_hand(self) -> None:
        """sqrt(area ratio) per object; a vanished (NaN) box scores 0."""
        bi = np.array([[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 4.0, 4.0]])
        bo = np.array([[0.0, 0.0, 5.0, 5.0], [np.nan] * 4])
        assert object_scale(bi, bo) == pytest.approx([0.5, 0.0])


class TestPerceptualMeasures:
    def test_unknown_map_gives_nan(self) -> None:
        """Without a coordinate map (published results) only the object scale is known."""
        res = perceptual_measures(
            None, (10, 10), (10, 5), (1.0, 0.5), np.array([[0.0, 0.0, 4, 4]]), np.array([[0.0, 0, 2, 4]])
        )
        assert math.isnan(res["stretch"]) and math.isnan(res["lost_content"])
        assert res["object_scale"] == pytest.approx([math.sqrt(0.5)])

    def test_solver_output(self) -> None:
        """objectir outputs are measured through their meshes: finite numbers, nothing lost."""
        out = run_method("solver", _image(), 0.5, np.array([[10.0, 10.0, 30.0, 40.0]]))
        res = perceptual_measures(point_map_of(out), (48, 64), out.size, (1.0, 0.5), np.zeros((0, 4)), None)
        assert (
            res["lost_content"] == 0.0
            and np.isfinite(res["stretch"])
            and res["stretch_max"] >= res["stretch"]
        )
