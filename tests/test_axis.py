"""Tests for objectir.axis: the axis-aligned solver (per-column / per-row scales, bounded crop)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.optimize import minimize

import objectir
from objectir import Mesh
from objectir.axis import (
    BANDED,
    AxisConfig,
    _active_set,
    _block_solve,
    _qp,
    axis_importance,
    axis_scales,
    banded_resample,
    banded_scales,
    solve_axis_mesh,
    straight_lines,
)
from objectir.evaluation.measures import cross_axis_stretch, line_bending, mesh_point_map


def _scene(h: int = 60, w: int = 90) -> torch.Tensor:
    """A flat grey image with a textured square object at x in [30, 60)."""
    g = torch.Generator().manual_seed(0)
    img = torch.full((1, 3, h, w), 0.5)
    img[..., 20:50, 30:60] = torch.rand(1, 3, 30, 30, generator=g)
    return img


class TestQP:
    @pytest.mark.parametrize("seed", range(4))
    @pytest.mark.parametrize(("total", "lo", "hi"), [(32.0, 0.15, 1.0), (96.0, 1.0, 4.0)])
    def test_matches_a_general_solver(self, seed: int, total: float, lo: float, hi: float) -> None:
        """The active-set solution has the optimum of a general constrained solver (SLSQP)."""
        rng = np.random.default_rng(seed)
        m = rng.random(64) * rng.choice([0.2, 5.0, 20.0], 64) + 0.1
        c, e = _qp(m, total, lo, hi, 2.0)
        assert c.sum() == pytest.approx(total) and c.min() >= lo - 1e-12 and c.max() <= hi + 1e-12

        def f(x: np.ndarray) -> float:
            return float(np.sum(m * (x - 1) ** 2) + 2.0 * np.sum(np.diff(x) ** 2))

        ref = minimize(
            f,
            np.full(64, total / 64),
            bounds=[(lo, hi)] * 64,
            constraints=[{"type": "eq", "fun": lambda x: x.sum() - total}],
            method="SLSQP",
            options={"maxiter": 1000, "ftol": 1e-13},
        )
        assert e == pytest.approx(f(c)) and e <= ref.fun + 1e-7

    @pytest.mark.parametrize("seed", range(3))
    def test_per_cell_upper_bounds(self, seed: int) -> None:
        """One upper bound per cell: respected, and the optimum of SLSQP with the same bounds."""
        rng = np.random.default_rng(seed)
        m = rng.random(48) * rng.choice([0.2, 5.0, 20.0], 48) + 0.1
        hi = 1.5 + 2.5 * rng.random(48)
        c, e = _qp(m, 72.0, 1.0, hi, 2.0)
        assert c.sum() == pytest.approx(72.0) and c.min() >= 1 - 1e-12 and (c <= hi + 1e-12).all()

        def f(x: np.ndarray) -> float:
            return float(np.sum(m * (x - 1) ** 2) + 2.0 * np.sum(np.diff(x) ** 2))

        ref = minimize(
            f,
            np.full(48, 1.5),
            bounds=list(zip(np.ones(48), hi, strict=True)),
            constraints=[{"type": "eq", "fun": lambda x: x.sum() - 72.0}],
            method="SLSQP",
            options={"maxiter": 1000, "ftol": 1e-13},
        )
        assert e <= ref.fun + 1e-7


class TestAxisScales:
    def test_resistant_cells_change_less(self) -> None:
        """Cells with more resistance keep more of their size; the kept cells sum to ratio * N."""
        res = np.array([0.2] * 8 + [10.0] * 8 + [0.2] * 8)
        s, crop, _ = axis_scales(res, 0.6, AxisConfig(crop=0.0))
        assert crop == (0, 0) and s.sum() == pytest.approx(0.6 * 24)
        assert s[8:16].min() > 0.9 > s[:8].max()

    def test_enlargement_never_shrinks(self) -> None:
        """Enlarging keeps every scale >= 1, plain cells stretching most."""
        res = np.array([0.2] * 8 + [10.0] * 8 + [0.2] * 8)
        s, crop, _ = axis_scales(res, 1.5, AxisConfig())
        assert crop == (0, 0) and s.min() >= 1.0 and s[:8].mean() > s[8:16].mean()

    def test_crop_edge_stops_before_a_subject(self) -> None:
        """A plain margin, then a mildly resistant subject at the edge: without edge costs the crop
        takes part of the subject; with them it stops at the subject's edge."""
        res = np.full(32, 3.0)
        res[:2], res[2:8], res[-2:] = 0.05, 1.0, 0.05
        kw = {"crop": 0.35, "crop_cost": 1.0, "smooth": 0.5}
        _, plain, _ = axis_scales(res, 0.5, AxisConfig(**kw))
        _, edged, _ = axis_scales(res, 0.5, AxisConfig(crop_edge=0.5, **kw))
        assert plain[0] > 2 and edged == (2, 2)

    def test_rejects_bad_crop_edge(self) -> None:
        with pytest.raises(ValueError, match="crop_edge"):
            AxisConfig(crop_edge=-1.0)

    def test_crops_only_unimportant_margins(self) -> None:
        """A plain margin is cropped (within the bound); a busy one is not."""
        cfg = AxisConfig(crop=0.25)
        plain_left = np.array([0.05] * 6 + [5.0] * 18)
        _, (a, b), _ = axis_scales(plain_left, 0.5, cfg)
        assert a > 0 and b == 0 and a + b <= 6
        _, crop, _ = axis_scales(np.full(24, 5.0), 0.5, cfg)
        assert crop == (0, 0)
        _, crop0, _ = axis_scales(plain_left, 0.5, AxisConfig(crop=0.0))
        assert crop0 == (0, 0)


class TestEnlargementBound:
    def test_plain_columns_take_the_width(self) -> None:
        """At 1.5x plain margins stretch up to max_scale (4 by default) so the subject between them
        keeps more of its width than with the earlier bound of 2.5; no column exceeds the bound."""
        r = np.full(64, 0.01)
        r[8:56] = 10.0  # a subject over three quarters of the width, plain margins
        s4, _, _ = axis_scales(r, 1.5, AxisConfig())
        s25, _, _ = axis_scales(r, 1.5, AxisConfig(max_scale=2.5))
        assert AxisConfig().max_scale == 4.0
        assert s4.max() <= 4.0 + 1e-9 and s25.max() <= 2.5 + 1e-9
        assert s4[8:56].mean() < s25[8:56].mean() - 0.1 and s4[:8].max() > 2.5
        assert np.isclose(s4.sum(), 1.5 * 64) and np.isclose(s25.sum(), 1.5 * 64)

    def test_stretch_bound_by_resistance(self) -> None:
        """With stretch_bound_by_resistance a cell's bound falls from max_scale (plain) to the
        ratio (the busiest), by its resistance before the contrast exponent: a textured margin is
        stretched less, and the rest takes the difference."""
        r = np.full(64, 0.01)
        r[8:56] = 10.0  # a subject
        r[:8] = 0.01 + 10.0 * 0.3**4  # a textured margin: 0.3 of the subject's, before the contrast
        on = AxisConfig(stretch_bound_by_resistance=True, smooth=0.0)
        s_on, _, _ = axis_scales(r, 1.75, on)
        s_off, _, _ = axis_scales(r, 1.75, AxisConfig(smooth=0.0))
        assert np.isclose(s_on.sum(), 112.0) and np.isclose(s_off.sum(), 112.0)
        bound = 1 + 3 * (1 - 0.3)
        assert s_on[:8].max() == pytest.approx(bound, abs=1e-3) and s_off[:8].min() > bound + 0.1
        assert np.allclose(s_on[56:], 4.0) and np.allclose(s_off[56:], 4.0)  # plain: max_scale
        assert s_on[8:56].min() > s_off[8:56].max() and s_on[8:56].max() <= 1.75 + 1e-9


class TestCropContrast:
    def test_a_busy_margin_costs_more_to_crop(self) -> None:
        """crop_contrast=1 charges a cropped cell by its resistance before sharpening: a margin of
        moderate structure is cropped less (squeezed instead); a plain margin is still cropped."""
        top = 10.0
        busy = np.full(64, 0.01 + top * 0.5**4)  # half the subject's resistance, before contrast 4
        busy[16:48] = top + 0.01
        plain = busy.copy()
        plain[:16] = plain[48:] = 0.01
        default, linear = AxisConfig(), AxisConfig(crop_contrast=1.0)
        _, cut_busy_default, _ = axis_scales(busy, 0.5, default)
        _, cut_busy_linear, _ = axis_scales(busy, 0.5, linear)
        assert sum(cut_busy_linear) < sum(cut_busy_default)
        _, cut_plain_default, _ = axis_scales(plain, 0.5, default)
        _, cut_plain_linear, _ = axis_scales(plain, 0.5, linear)
        assert sum(cut_plain_linear) == sum(cut_plain_default) > 0
        assert axis_scales(busy, 0.5, AxisConfig(crop_contrast=4.0))[1] == cut_busy_default  # = contrast
        with pytest.raises(ValueError, match="crop_contrast"):
            AxisConfig(crop_contrast=0.0)


class TestAxisImportance:
    def test_boxes_and_faces(self) -> None:
        """Columns under a box resist more than the rest; a face box more than an object box."""
        img = torch.full((1, 3, 40, 80), 0.5)
        box = torch.tensor([[20.0, 5.0, 40.0, 15.0]])
        cfg = AxisConfig(cells=8)
        obj = axis_importance(img, box, 1, cfg, labels=["object"])
        face = axis_importance(img, box, 1, cfg, labels=["face"])
        assert obj[2] == pytest.approx(cfg.floor + cfg.box_weight) and obj[0] == pytest.approx(cfg.floor)
        assert face[2] == pytest.approx(cfg.floor + cfg.face_weight)
        rows = axis_importance(img, box, 0, cfg)  # rows: the box covers y in [5, 15)
        assert rows[1] > rows[6]

    def test_face_margin(self) -> None:
        """face_margin widens a face's protection along the axis by that fraction of its extent on
        each side (clipped to the image); object boxes and the other axis are unchanged."""
        img = torch.full((1, 3, 40, 80), 0.5)
        box = torch.tensor([[20.0, 5.0, 40.0, 15.0]])  # cells 2 and 3 of 8 (10 px each)
        cfg = AxisConfig(cells=8, face_margin=0.5)  # 10 px more on each side: cells 1 to 4
        face = axis_importance(img, box, 1, cfg, labels=["face"])
        full = cfg.floor + cfg.face_weight
        assert face[1:5] == pytest.approx([full] * 4)
        assert face[0] == pytest.approx(cfg.floor) and face[5] == pytest.approx(cfg.floor)
        obj = axis_importance(img, box, 1, cfg, labels=["object"])
        assert obj[1] == pytest.approx(cfg.floor) and obj[2] == pytest.approx(cfg.floor + cfg.box_weight)
        edge = axis_importance(img, torch.tensor([[0.0, 5.0, 20.0, 15.0]]), 1, cfg, labels=["face"])
        assert edge[:3] == pytest.approx([full] * 3) and edge[3] == pytest.approx(cfg.floor)
        rows = axis_importance(img, box, 0, AxisConfig(cells=8, face_margin=1.0), labels=["face"])
        assert rows[0:5] == pytest.approx([full] * 5) and rows[5] == pytest.approx(cfg.floor)  # y in [0, 25)

    def test_face_crop(self) -> None:
        """face_crop raises the crop bound of an image with a face box (not of one without)."""
        img = torch.full((1, 3, 60, 128), 0.5)
        box = torch.tensor([[32.0, 10.0, 96.0, 50.0]])  # half the width: it cannot fit at 0.4x
        out = (60, 51)
        cfg = AxisConfig(face_crop=0.5)

        def cut(labels: list[str], c: AxisConfig) -> float:
            crop = solve_axis_mesh(img, box, out, c, labels=labels)[2]["crop"]
            return float(crop[0] + crop[1])

        assert AxisConfig().crop == 0.2
        assert cut(["face"], AxisConfig()) <= 0.2 * 128 + 1e-6
        assert 0.2 * 128 + 1 < cut(["face"], cfg) <= 0.5 * 128 + 1e-6
        assert cut(["object"], cfg) == cut(["object"], AxisConfig())
        with pytest.raises(ValueError, match="face_crop"):
            AxisConfig(face_crop=1.0)

    def test_face_margin_weight(self) -> None:
        """With face_margin_weight the margin is a band of that weight; the face keeps its own."""
        img = torch.full((1, 3, 40, 80), 0.5)
        box = torch.tensor([[20.0, 5.0, 40.0, 15.0]])  # cells 2 and 3 of 8
        cfg = AxisConfig(cells=8, face_margin=0.5, face_margin_weight=4.0, contrast=1.0)
        r = axis_importance(img, box, 1, cfg, labels=["face"])
        assert r[2:4] == pytest.approx([cfg.floor + cfg.face_weight] * 2)
        assert r[[1, 4]] == pytest.approx([cfg.floor + 4.0] * 2)
        assert r[[0, 5]] == pytest.approx([cfg.floor] * 2)
        with pytest.raises(ValueError, match="face_margin_weight"):
            AxisConfig(face_margin_weight=-1.0)

    def test_enlarge_face_margin(self) -> None:
        """Enlarging, the columns beside a face resist like an object (the default: its own
        width each side, as far as the shoulders), so they stretch less than without, and the
        plain columns beyond take the change; reducing is unchanged."""
        img = torch.full((1, 3, 60, 128), 0.5)
        box = torch.tensor([[48.0, 10.0, 80.0, 40.0]])
        off = AxisConfig(enlarge_face_margin=0.0)
        assert AxisConfig().enlarge_face_margin == 1.0

        def widths(out: tuple[int, int], cfg: AxisConfig) -> np.ndarray:
            src, tgt, _ = solve_axis_mesh(img, box, out, cfg, labels=["face"])
            return np.diff(tgt.vertices[0, 0, :, 0].numpy()) / np.diff(src.vertices[0, 0, :, 0].numpy())

        on, no = widths((60, 192), AxisConfig()), widths((60, 192), off)
        beside = [*range(8, 24), *range(40, 56)]  # the cells within 1 x 32 px of the face
        assert (on[beside] < no[beside]).all() and on[beside].mean() < no[beside].mean() - 0.03
        plain = [*range(8), *range(56, 64)]  # beyond the band: they take the rest
        assert on[plain].mean() > no[plain].mean() + 0.1
        assert np.abs(on[24:40] - 1).max() < 0.2  # the face itself stays near its width
        assert np.allclose(widths((60, 64), AxisConfig()), widths((60, 64), off))
        with pytest.raises(ValueError, match="enlarge_face_margin"):
            AxisConfig(enlarge_face_margin=-1)

    def test_face_margin_checked(self) -> None:
        """A negative or non-numeric face_margin raises ValueError naming it."""
        for bad in (-0.1, "0.2"):
            with pytest.raises(ValueError, match="face_margin"):
                AxisConfig(face_margin=bad)


class TestSolveAxisMesh:
    @pytest.mark.parametrize("ratio", [0.5, 0.75, 1.5])
    def test_rows_kept_and_fold_free(self, ratio: float) -> None:
        """Whole columns (bands=0) keep every row: cross-axis stretch 0, straight lines, no folds."""
        img = _scene()
        w2 = round(90 * ratio)
        src, tgt, _info = solve_axis_mesh(img, torch.zeros(0, 4), (60, w2), AxisConfig(bands=0))
        assert tgt.size == (60, w2) and not bool(tgt.folded().any()) and not bool(src.folded().any())
        assert torch.equal(src.vertices[..., 1], tgt.vertices[..., 1])
        f = mesh_point_map(src, tgt)
        assert cross_axis_stretch(f, (60, 90), (1.0, ratio))[0] == pytest.approx(0.0, abs=1e-9)
        assert line_bending(f, (60, 90), (1.0, ratio)) == pytest.approx(0.0, abs=1e-6)

    @pytest.mark.parametrize("ratio", [0.5, 0.75, 1.5])
    def test_banded_keeps_rows_straight(self, ratio: float) -> None:
        """The banded mesh: every horizontal line stays where it was and straight, the
        input knots are shared by every line, no folds, and the rows barely stretch (shear only)."""
        img = _scene()
        w2 = round(90 * ratio)
        src, tgt, info = solve_axis_mesh(img, torch.tensor([[30.0, 20.0, 60.0, 50.0]]), (60, w2), BANDED)
        assert info["bands"] == BANDED.bands and src.grid == (BANDED.bands, BANDED.cells)
        assert tgt.size == (60, w2) and not bool(tgt.folded().any())
        assert torch.equal(src.vertices[..., 1], tgt.vertices[..., 1])
        assert bool((tgt.vertices[..., 1] == tgt.vertices[:, :, :1, 1]).all())  # straight rows
        assert bool((src.vertices[..., 0] == src.vertices[:, :1, :, 0]).all())
        assert float(tgt.vertices[..., 0].min()) == 0.0 and float(tgt.vertices[..., 0].max()) == w2
        f = mesh_point_map(src, tgt)
        assert cross_axis_stretch(f, (60, 90), (1.0, ratio))[0] < 0.05

    def test_object_kept_when_it_fits(self) -> None:
        """A textured object that fits keeps (nearly) its width; the plain background gives way."""
        src, tgt, _ = solve_axis_mesh(_scene(), torch.tensor([[30.0, 20.0, 60.0, 50.0]]), (60, 54))
        box = objectir.map_boxes(torch.tensor([[30.0, 20.0, 60.0, 50.0]], dtype=torch.float64), src, tgt)[0]
        assert float(box[2] - box[0]) > 0.9 * 30 and float(box[3] - box[1]) == pytest.approx(30.0, abs=0.1)

    def test_height_and_two_axis(self) -> None:
        """Height changes move rows only; two-axis changes move both, exactly to the output size."""
        img = _scene()
        src, tgt, _ = solve_axis_mesh(img, torch.zeros(0, 4), (30, 90))
        assert torch.equal(src.vertices[..., 0], tgt.vertices[..., 0]) and tgt.size == (30, 90)
        src, tgt, _ = solve_axis_mesh(img, torch.zeros(0, 4), (45, 60))
        assert tgt.size == (45, 60) and float(tgt.vertices[..., 0].max()) == 60.0
        assert float(tgt.vertices[..., 1].max()) == 45.0

    def test_two_axis_is_plain_scaling_and_one_axis(self) -> None:
        """A change of both axes the same way is plain scaling by the factor they share, then the
        other axis retargeted by the rest: (0.75, 0.5) scales rows uniformly to 0.75 (no row
        cropped or squeezed) and retargets the columns by 2/3; the same change of both axes is
        plain scaling; a growing and a shrinking axis are each retargeted. ``shared_scale=False``
        retargets both axes by their own ratios."""
        from objectir.axis import shared_scale

        img = _banner()  # plain rows above and below a textured band: the rows would give way
        src, tgt, info = solve_axis_mesh(img, torch.zeros(0, 4), (48, 64))
        ys, yt = src.vertices[0, :, 0, 1], tgt.vertices[0, :, 0, 1]
        assert torch.allclose(yt, ys * 0.75) and float(ys[0]) == 0.0 and float(ys[-1]) == 64.0
        assert info["shared_scale"] == 0.75 and info["crop"][2:] == [0.0, 0.0] and "scales_y" not in info
        assert tgt.size == (48, 64) and not bool(tgt.folded().any())
        assert float(tgt.vertices[..., 0].max()) == 64.0
        assert sum(info["scales_x"]) * 128 / 64 == pytest.approx(64.0, rel=1e-6)  # true scales
        old = AxisConfig(shared_scale=False)
        s2, t2, i2 = solve_axis_mesh(img, torch.zeros(0, 4), (48, 64), old)
        rows = t2.vertices[0, :, 0, 1] - s2.vertices[0, :, 0, 1] * 0.75
        assert "shared_scale" not in i2 and ("scales_y" in i2) and float(rows.abs().max()) > 1.0
        s3, t3, i3 = solve_axis_mesh(img, torch.zeros(0, 4), (32, 64))  # (0.5, 0.5): plain scaling
        assert torch.allclose(t3.vertices, s3.vertices * 0.5) and i3["crop"] == [0.0] * 4
        _, t4, i4 = solve_axis_mesh(img, torch.zeros(0, 4), (80, 96))  # (1.25, 0.75): both retargeted
        assert "shared_scale" not in i4 and "scales_x" in i4 and "scales_y" in i4 and t4.size == (80, 96)
        assert shared_scale(1.25, 2.0) == 1.25 and shared_scale(1.0, 0.5) == 1.0
        # ratios that differ by the rounding of whole-pixel sizes only: plain scaling too
        s5, t5, i5 = solve_axis_mesh(img, torch.zeros(0, 4), (31, 63))  # 0.484 x 0.492
        assert "scales_x" not in i5 and "scales_y" not in i5 and t5.size == (31, 63)
        assert torch.allclose(t5.vertices[..., 0], s5.vertices[..., 0] * 63 / 128)

    def test_deterministic(self) -> None:
        """The same input gives bit-identical meshes."""
        a = solve_axis_mesh(_scene(), torch.zeros(0, 4), (60, 40))
        b = solve_axis_mesh(_scene(), torch.zeros(0, 4), (60, 40))
        assert torch.equal(a[0].vertices, b[0].vertices) and torch.equal(a[1].vertices, b[1].vertices)


def _banner(h: int = 64, w: int = 128) -> torch.Tensor:
    """Plain grey rows above and below a textured band (rows 16 to 48) holding a wide object."""
    g = torch.Generator().manual_seed(1)
    img = torch.full((1, 3, h, w), 0.5)
    img[..., 16:48, :] = 0.4 + 0.2 * torch.rand(1, 3, 32, w, generator=g)
    img[..., 16:48, 8:120] = torch.rand(1, 3, 32, 112, generator=g)
    return img


class TestZoom:
    BOX = torch.tensor([[8.0, 16.0, 120.0, 48.0]])  # too wide to keep its width in plain columns

    def _aspect_error(self, src: Mesh, tgt: Mesh) -> float:
        box = objectir.map_boxes(self.BOX.to(torch.float64), src, tgt)[0]
        return abs(math.log(float(box[2] - box[0]) / float(box[3] - box[1]) / 3.5))

    def test_crops_plain_rows_and_keeps_the_object(self) -> None:
        """Enlarging the width, the image is zoomed (rows scaled alike, plain rows cut at the top
        and bottom) so the object keeps its shape better than with whole columns alone."""
        img, out = _banner(), (64, 192)
        src, tgt, info = solve_axis_mesh(img, self.BOX, out, AxisConfig(zoom=1.2))
        s0, t0, _ = solve_axis_mesh(img, self.BOX, out, AxisConfig())
        assert tgt.size == out and not bool(tgt.folded().any()) and not bool(src.folded().any())
        z = float(info["zoom"])
        left, right, top, bottom = info["crop"]
        assert 1.0 < z <= 1.2 + 1e-9 and left == right == 0.0
        assert top <= 16 + 1e-6 and bottom <= 16 + 1e-6 and top + bottom > 0
        ys, yt = src.vertices[0, :, 0, 1].numpy(), tgt.vertices[0, :, 0, 1].numpy()
        assert np.allclose(np.diff(yt) / np.diff(ys), z)  # every row scaled by the zoom
        assert (src.vertices[0, 0, :, 0].numpy() == t0.vertices[0, 0, :, 0].numpy()).sum() < 65
        assert self._aspect_error(src, tgt) < self._aspect_error(s0, t0) - 0.05
        f = mesh_point_map(src, tgt)
        assert cross_axis_stretch(f, (64, 128), (1.0, 1.5))[0] == pytest.approx(math.log(z), abs=1e-3)

    def test_never_cuts_a_face(self) -> None:
        """A face (and a quarter of its height beyond it) is kept in the window."""
        img = _banner()
        face = torch.tensor([[56.0, 2.0, 72.0, 18.0]])
        _, _, free = solve_axis_mesh(img, self.BOX, (64, 192), AxisConfig(zoom=1.2))
        boxes, labels = torch.cat([self.BOX, face]), ["object", "face"]
        _, _, info = solve_axis_mesh(img, boxes, (64, 192), AxisConfig(zoom=1.2), labels=labels)
        assert free["crop"][2] > 2.0  # without the face the top would be cut ...
        assert info["crop"][2] == 0.0  # ... with it, only the bottom

    def test_height_enlargement_crops_columns(self) -> None:
        """A taller output zooms and cuts columns at the sides; the columns scale alike."""
        img = _banner().transpose(-1, -2)  # plain columns left and right
        src, tgt, info = solve_axis_mesh(img, self.BOX[:, [1, 0, 3, 2]], (192, 64), AxisConfig(zoom=1.2))
        left, right, top, bottom = info["crop"]
        assert tgt.size == (192, 64) and top == bottom == 0.0 and left + right > 0
        xs, xt = src.vertices[0, 0, :, 0].numpy(), tgt.vertices[0, 0, :, 0].numpy()
        assert np.allclose(np.diff(xt) / np.diff(xs), float(info["zoom"]))

    @pytest.mark.parametrize("out", [(64, 64), (48, 192), (64, 128), (32, 100)])
    def test_only_one_axis_enlarged(self, out: tuple[int, int]) -> None:
        """Reductions, two-axis changes and no change are not zoomed: the meshes are those of zoom=1."""
        img = _banner()
        a = solve_axis_mesh(img, self.BOX, out, AxisConfig(zoom=1.2))
        b = solve_axis_mesh(img, self.BOX, out, AxisConfig())
        assert torch.equal(a[0].vertices, b[0].vertices) and torch.equal(a[1].vertices, b[1].vertices)
        assert "zoom" not in a[2]

    def test_costly_cut_is_not_taken(self) -> None:
        """With a prohibitive zoom_cost no row is cut: the meshes are those of zoom=1."""
        img = _banner()
        a = solve_axis_mesh(img, self.BOX, (64, 192), AxisConfig(zoom=1.2, zoom_cost=1e6))
        b = solve_axis_mesh(img, self.BOX, (64, 192), AxisConfig())
        assert a[2]["zoom"] == 1.0 and torch.equal(a[1].vertices, b[1].vertices)
        assert torch.equal(a[0].vertices, b[0].vertices)

    @pytest.mark.parametrize(("key", "bad"), [("zoom", 0.9), ("zoom", "2"), ("zoom_cost", -1.0)])
    def test_rejects_bad_options(self, key: str, bad: object) -> None:
        with pytest.raises(ValueError, match=key):
            AxisConfig(**{key: bad})

    def test_retarget_exact_size(self) -> None:
        """Through retarget: exact size, deterministic, finite."""
        img = (_banner()[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
        r = objectir.Retargeter(axis=AxisConfig(zoom=1.2))
        a = objectir.retarget(img, 1.5, boxes=self.BOX.numpy(), retargeter=r)
        b = objectir.retarget(img, 1.5, boxes=self.BOX.numpy(), retargeter=r)
        assert a.shape == (64, 192, 3) and np.array_equal(a, b)


class TestRetargetAxis:
    @pytest.mark.parametrize("ratio", [0.5, 1.5, (0.5, 1.0), (1.25, 0.75)])
    def test_default_is_axis(self, ratio: object) -> None:
        """retarget() runs the axis method by default: exact size, every pixel filled."""
        img = (np.random.default_rng(0).random((60, 90, 3)) * 255).astype(np.uint8)
        res = objectir.retarget(img, ratio, return_result=True)
        h2, w2 = objectir.target_size((60, 90), ratio)
        assert res.method == "axis" and res.image.shape == (h2, w2, 3)
        assert bool(torch.isfinite(res.tensor).all())
        assert not bool(res.target_mesh.folded().any())

    @pytest.mark.parametrize("size", [(30, 45), (90, 135)])
    def test_aspect_keeping_resize_is_plain_scaling(self, size: tuple[int, int]) -> None:
        """A resize that keeps the aspect (both axes by one factor) crops nothing and maps the
        input uniformly (AxisConfig.shared_scale); without shared_scale both axes were retargeted."""
        t = _scene(60, 90)
        res = objectir.Retargeter()(t, size)
        assert res.info["axis"][0]["crop"] == [0.0] * 4 and res.tensor.shape[-2:] == size
        f = size[0] / 60
        assert torch.allclose(res.target_mesh.vertices, res.source_mesh.vertices * f, atol=1e-4)
        old = objectir.Retargeter(axis=AxisConfig(shared_scale=False))(t, size)
        assert not torch.allclose(old.target_mesh.vertices, old.source_mesh.vertices * f, atol=1e-2)

    def test_given_boxes_are_protected(self) -> None:
        """With boxes the default keeps the boxed object wider than plain scaling would."""
        img = (_scene()[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
        img[:, :, :] = 128
        res = objectir.retarget(img, 0.5, boxes=[[30, 20, 60, 50]], return_result=True)
        (box,) = res.mapped_boxes[0].tolist()
        assert box[2] - box[0] > 0.75 * 30


class TestNetworkFallback:
    def test_other_grid_falls_back_to_solver(self) -> None:
        """A grid the shipped network was not trained for runs the solver, with a warning."""
        r = objectir.Retargeter.from_pretrained(grid=(4, 4), detector=None)
        with pytest.warns(UserWarning, match="grid"):
            res = r(
                torch.rand(1, 3, 40, 60),
                (40, 30),
                boxes=[torch.tensor([[10.0, 10.0, 30.0, 30.0]])],
                method="net",
            )
        assert res.method == "solver" and res.tensor.shape == (1, 3, 40, 30)

    def test_importance_falls_back_to_solver(self) -> None:
        """An importance map with method='net' runs the solver (which reads it), with a warning."""
        img = torch.rand(1, 3, 40, 60)
        with pytest.warns(UserWarning, match="importance"):
            res = objectir.retarget(
                img, 0.5, boxes=[], method="net", importance=torch.ones(40, 60) * 0.5, return_result=True
            )
        assert res.method == "solver"


class TestCropKeepsGrid:
    def test_cropped_mesh_has_full_grid(self) -> None:
        """A crop splits output cells instead of dropping columns: the grid stays (lines, cells)."""
        img = torch.full((1, 3, 40, 120), 0.5)
        img[..., :, 20:] = torch.rand(1, 3, 40, 100, generator=torch.Generator().manual_seed(0))
        src, tgt, info = solve_axis_mesh(img, torch.zeros(0, 4), (40, 60), AxisConfig(crop_cost=0.5))
        assert info["crop"][0] > 0 and src.grid == tgt.grid == (8, 64)
        assert float(src.vertices[0, 0, 0, 0]) == pytest.approx(info["crop"][0])

    def test_batch_with_different_crops(self) -> None:
        """Items cropped differently still form one batch."""
        a = torch.full((1, 3, 40, 120), 0.5)
        a[..., :, 20:] = torch.rand(1, 3, 40, 100, generator=torch.Generator().manual_seed(0))
        b = torch.rand(1, 3, 40, 120, generator=torch.Generator().manual_seed(1))
        res = objectir.retarget(torch.cat([a, b]), 0.5, return_result=True)
        assert res.tensor.shape == (2, 3, 40, 60) and res.source_mesh.batch_size == 2


class TestAreaPrefilter:
    def test_only_reduced_columns_are_averaged(self) -> None:
        """Columns kept at scale 1 are untouched; columns squeezed 4x average stripes to grey."""
        from objectir.axis import area_prefilter

        img = torch.zeros(1, 1, 4, 16)
        img[..., ::2] = 1.0
        src = Mesh(
            torch.tensor([[[[0.0, 0.0], [8.0, 0.0], [16.0, 0.0]], [[0.0, 4.0], [8.0, 4.0], [16.0, 4.0]]]]),
            (4, 16),
        )
        tgt = Mesh(
            torch.tensor([[[[0.0, 0.0], [8.0, 0.0], [10.0, 0.0]], [[0.0, 4.0], [8.0, 4.0], [10.0, 4.0]]]]),
            (4, 10),
        )
        out = area_prefilter(img, src, tgt)
        assert torch.equal(out[..., :7], img[..., :7])
        assert torch.allclose(out[..., 10:14], torch.full((1, 1, 4, 4), 0.5))

    def test_default_path_uses_it(self) -> None:
        """retarget() on the axis method prefilters per column: a stripe pattern squeezed hard turns grey."""
        img = np.zeros((32, 96, 3), np.uint8)
        img[:, ::2] = 255
        img[:, 40:56] = (np.random.default_rng(0).random((32, 16, 3)) * 255).astype(np.uint8)
        # squeezed hard (to 1/20) and not cropped: the stripes are averaged, not aliased
        r = objectir.Retargeter(axis=AxisConfig(min_scale=0.05, crop=0.0))
        out = objectir.retarget(img, 0.4, boxes=[[40, 0, 56, 32]], retargeter=r).astype(float)
        res = objectir.retarget(img, 0.4, boxes=[[40, 0, 56, 32]], return_result=True, retargeter=r)
        (box,) = res.mapped_boxes[0].tolist()
        left = out[:, : int(box[0]) - 1]
        assert left.std() < 40  # no aliased stripes where the plain pattern was squeezed

    def test_matches_direct_box_average(self) -> None:
        """Each column is the exact average of the input over [x - f/2, x + f/2], f = 1 / local scale."""
        from objectir.axis import area_prefilter

        g = torch.Generator().manual_seed(3)
        img = torch.rand(1, 2, 5, 24, generator=g, dtype=torch.float64)
        xs_src = torch.tensor([0.0, 6.0, 12.0, 18.0, 24.0], dtype=torch.float64)
        xs_dst = torch.tensor([0.0, 1.5, 6.0, 7.0, 10.0], dtype=torch.float64)  # scales 1/4, 3/4, 1/6, 1/2
        ys = torch.tensor([0.0, 5.0], dtype=torch.float64)
        src = Mesh(torch.stack(torch.meshgrid(xs_src, ys, indexing="xy"), -1)[None], (5, 24))
        tgt = Mesh(torch.stack(torch.meshgrid(xs_dst, ys, indexing="xy"), -1)[None], (5, 10))
        out = area_prefilter(img, src, tgt)
        scales = [0.25, 0.75, 1 / 6, 0.5]
        for c in range(24):
            f = max(1.0, 1 / scales[c // 6])
            lo, hi = max(0.0, c + 0.5 - f / 2), min(24.0, c + 0.5 + f / 2)
            # integral of the piecewise-constant row over [lo, hi]
            t = torch.arange(24, dtype=torch.float64)
            overlap = (torch.minimum(t + 1, torch.tensor(hi)) - torch.maximum(t, torch.tensor(lo))).clamp(
                min=0
            )
            want = (img[0, :, :, :] * overlap).sum(-1) / (hi - lo)
            assert torch.allclose(out[0, :, :, c], want, atol=1e-9), c


class TestAxisResample:
    def test_same_geometry_as_the_warper(self) -> None:
        """On a smooth image, area resampling and the per-quad warp agree (only filtering differs)."""
        from objectir.axis import axis_resample

        yy, xx = torch.meshgrid(torch.arange(40.0), torch.arange(90.0), indexing="ij")
        img = (
            torch.stack([torch.sin(xx / 15), torch.cos(yy / 11), torch.sin((xx + yy) / 20)])[None] * 0.4 + 0.5
        )
        src, tgt, _ = solve_axis_mesh(_scene(60, 90), torch.zeros(0, 4), (30, 60))
        src, tgt = src.scale_to(40, 90), tgt.scale_to(30, 60)
        a = objectir.Warper()(img, src, tgt)
        b = axis_resample(img, src, tgt)
        assert b.shape == a.shape == (1, 3, 30, 60) and float((a - b).abs().mean()) < 0.01

    def test_box_filters_a_squeeze(self) -> None:
        """A 4x squeeze of one-pixel stripes averages them (no aliasing); enlargement interpolates."""
        from objectir.axis import axis_resample

        img = torch.zeros(1, 1, 3, 16)
        img[..., ::2] = 1.0
        out = axis_resample(img, Mesh.rigid(3, 16, grid=(1, 2)), Mesh.rigid(3, 4, grid=(1, 2)))
        assert torch.allclose(out, torch.full_like(out, 0.5))
        ramp = torch.arange(8.0).view(1, 1, 1, 8).expand(1, 1, 2, 8)
        up = axis_resample(ramp, Mesh.rigid(2, 8, grid=(1, 2)), Mesh.rigid(2, 16, grid=(1, 2)))
        assert torch.allclose(up[0, 0, 0, 2:-2], (torch.arange(16.0)[2:-2] + 0.5) / 2 - 0.5)

    def test_gradients_reach_image_and_vertices(self) -> None:
        """Differentiable in the image and in the target mesh's vertices."""
        from objectir.axis import axis_resample

        img = torch.rand(1, 1, 6, 12, dtype=torch.float64, requires_grad=True)
        src = Mesh.rigid(6, 12, grid=(1, 3), dtype=torch.float64)
        v = Mesh.rigid(6, 6, grid=(1, 3), dtype=torch.float64).vertices.clone().requires_grad_(True)
        out = axis_resample(img, src, Mesh(v, (6, 6)))
        out.sum().backward()
        assert img.grad is not None and float(img.grad.abs().sum()) > 0 and v.grad is not None


class TestBandedSolver:
    def test_block_solve_matches_dense(self) -> None:
        """The block-tridiagonal solve equals a dense solve, with some variables removed."""
        rng = np.random.default_rng(0)
        groups, n = 4, 6
        q = np.zeros((groups * n, groups * n))
        for g in range(groups):
            a = rng.random((n, n))
            q[g * n : (g + 1) * n, g * n : (g + 1) * n] = a @ a.T + n * np.eye(n)
            if g + 1 < groups:
                e = rng.random((n, n)) * 0.3
                q[g * n : (g + 1) * n, (g + 1) * n : (g + 2) * n] = e
                q[(g + 1) * n : (g + 2) * n, g * n : (g + 1) * n] = e.T
        free = rng.random(groups * n) > 0.3
        free[n : 2 * n] = False  # a group with every member fixed
        rhs = rng.random((int(free.sum()), 3))
        want = np.linalg.solve(q[np.ix_(free, free)], rhs)
        assert np.allclose(_block_solve(q, free, groups, rhs), want)

    @pytest.mark.parametrize("ratio", [0.5, 1.5])
    def test_lines_sum_and_bounds(self, ratio: float) -> None:
        """Every line's scales sum to ratio * N and stay within the bounds."""
        rng = np.random.default_rng(1)
        strips = rng.random((6, 32)) ** 3 + 0.01
        cfg = AxisConfig()
        c = banded_scales(strips, ratio, cfg)
        assert c.shape == (7, 32) and np.allclose(c.sum(1), ratio * 32)
        lo, hi = (cfg.min_scale, 1.0) if ratio < 1 else (1.0, cfg.max_scale)
        assert c.min() >= lo - 1e-12 and c.max() <= hi + 1e-12

    def test_matches_a_general_solver(self) -> None:
        """Several groups with their own sums: the optimum of SLSQP on the same energy."""
        rng = np.random.default_rng(2)
        nb, n, ratio = 2, 8, 0.6
        strips = rng.random((nb, n)) * rng.choice([0.1, 5.0], (nb, n)) + 0.05
        cfg = AxisConfig(smooth=0.5, shear=0.3, shear_weight=0.2, min_scale=0.3)
        c = banded_scales(strips, ratio, cfg, aspect=0.7)
        m = np.vstack([strips[:1], np.maximum(strips[:-1], strips[1:]), strips[-1:]])
        rel = np.maximum(m[:, :-1], m[:, 1:]) / m.max()

        def f(x: np.ndarray) -> float:
            x = x.reshape(nb + 1, n)
            e = np.sum(m * (x - 1) ** 2)
            e += np.sum(
                cfg.smooth * (cfg.smooth_floor + (1 - cfg.smooth_floor) * rel) * np.diff(x, axis=1) ** 2
            )
            knots = np.cumsum(x, 1)[:, :-1]
            for s in range(nb):
                wk = cfg.shear * 0.7**2 + cfg.shear_weight * np.maximum(strips[s, :-1], strips[s, 1:])
                e += np.sum(wk * (knots[s + 1] - knots[s]) ** 2)
            return float(e)

        cons = [
            {"type": "eq", "fun": (lambda x, k=k: x.reshape(nb + 1, n)[k].sum() - ratio * n)}
            for k in range(nb + 1)
        ]
        ref = minimize(
            f,
            np.full((nb + 1) * n, ratio),
            bounds=[(0.3, 1.0)] * ((nb + 1) * n),
            constraints=cons,
            method="SLSQP",
            options={"maxiter": 2000, "ftol": 1e-14},
        )
        assert f(c.reshape(-1)) <= ref.fun + 1e-7

    def test_strong_shear_weight_keeps_lines_alike(self) -> None:
        """An object that moves across the strips: without shear cost each line follows it; with a
        large one every line gets (nearly) the same scales."""
        r = np.ones((2, 8))
        r[0, :4] = r[1, 4:] = 20.0
        free = banded_scales(r, 0.6, AxisConfig(shear=0.0, shear_weight=0.0, smooth=0.0))
        assert free[0, :4].mean() > free[0, 4:].mean() and free[2, 4:].mean() > free[2, :4].mean()
        stiff = banded_scales(r, 0.6, AxisConfig(shear=1e4, shear_weight=0.0, smooth=0.0))
        assert np.abs(stiff[0] - stiff[2]).max() < 1e-2

    @pytest.mark.parametrize("seed", range(3))
    def test_tridiagonal_path_matches_the_general_one(self, seed: int) -> None:
        """_qp's banded solves give the general active set's answer, per-pair smoothness too."""
        rng = np.random.default_rng(seed)
        m = rng.random(40) * rng.choice([0.2, 5.0, 20.0], 40) + 0.05
        wk = rng.random(39) * rng.choice([0.0, 1.0, 50.0], 39)
        d = np.diff(np.eye(40), axis=0)
        q = np.diag(2 * m) + 2 * d.T @ (wk[:, None] * d)
        for total, lo, hi in ((14.0, 0.3, 1.0), (60.0, 1.0, 2.5)):
            c, _ = _qp(m, total, lo, hi, wk)
            ref = _active_set(q, -2 * m, 1, np.array([total]), lo, hi)
            assert np.allclose(c, ref, atol=1e-9) and c.sum() == pytest.approx(total)

    @pytest.mark.parametrize("wk", [0.0, 0.5])
    def test_tridiagonal_path_with_one_free_cell(self, wk: float) -> None:
        """Every cell but one at its bound (a box-only image, small target): one unknown left,
        which scipy's banded solver does not take; the answer is still the general one's."""
        m = np.array([0.01, 0.01, 50.0, 0.01, 0.01])
        c, _ = _qp(m, 2.1, 0.3, 1.0, wk)
        d = np.diff(np.eye(5), axis=0)
        q = np.diag(2 * m) + 2 * wk * d.T @ d
        ref = _active_set(q, -2 * m, 1, np.array([2.1]), 0.3, 1.0)
        assert np.allclose(c, ref, atol=1e-9) and np.allclose(c, [0.3, 0.3, 0.9, 0.3, 0.3])

    def test_active_set_one_group_is_the_qp(self) -> None:
        """One group: the same answer as _qp's single sum."""
        m = np.array([0.1, 0.1, 5.0, 5.0, 0.1])
        c, _ = _qp(m, 3.0, 0.2, 1.0, 0.0)
        c2 = _active_set(np.diag(2 * m), -2 * m, 1, np.array([3.0]), 0.2, 1.0)
        assert np.allclose(c, c2) and c.sum() == pytest.approx(3.0)


class TestTopFraction:
    def test_small_object_counts_with_a_small_fraction(self) -> None:
        """A small sharp object (a tenth of the height) outweighs texture over the whole height
        once the statistic takes the strongest tenth of the rows instead of a quarter."""
        g = torch.Generator().manual_seed(1)
        img = torch.full((1, 3, 100, 80), 0.5)
        img[..., :, 40:] += torch.rand(1, 1, 100, 40, generator=g) - 0.5  # texture, right half
        img[..., 45:55, :40] = ((torch.arange(40) // 2) % 2).float()  # a small striped object
        kw = {"cells": 8, "saliency": 0.0, "contrast": 1.0}
        quarter = axis_importance(img.clamp(0, 1), torch.zeros(0, 4), 1, AxisConfig(top_fraction=0.25, **kw))
        tenth = axis_importance(img.clamp(0, 1), torch.zeros(0, 4), 1, AxisConfig(top_fraction=0.1, **kw))
        assert quarter[:3].max() < quarter[4:].min()  # diluted by the 90 plain rows of its columns
        assert tenth[:3].min() > tenth[4:].max()

    @pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, "0.1"])
    def test_rejects_bad_fraction(self, bad: object) -> None:
        with pytest.raises(ValueError, match="top_fraction"):
            AxisConfig(top_fraction=bad)  # type: ignore[arg-type]


def _slanted_line_scene() -> torch.Tensor:
    """A flat image with a textured block on the left (resists) and a dark diagonal line across."""
    g = torch.Generator().manual_seed(2)
    img = torch.full((1, 3, 80, 120), 0.7)
    img[..., 10:70, 5:35] = torch.rand(1, 3, 60, 30, generator=g)
    t = torch.linspace(0, 1, 400)
    x, y = (10 + 100 * t).round().long(), (70 - 60 * t).round().long()
    for d in (-1, 0, 1):
        img[..., (y + d).clamp(0, 79), x] = 0.05
    return img


class TestStraightLines:
    def test_finds_a_drawn_line_deterministically(self) -> None:
        img = _slanted_line_scene()
        a, b = straight_lines(img), straight_lines(img)
        assert np.array_equal(a, b) and a.shape[1] == 4
        slope = (a[:, 3] - a[:, 1]) / np.where(a[:, 2] == a[:, 0], np.nan, a[:, 2] - a[:, 0])
        assert np.nanmin(np.abs(slope + 0.6)) < 0.1  # the drawn line: dy/dx = -60/100
        assert straight_lines(torch.full((1, 3, 40, 40), 0.5)).shape == (0, 4)

    def test_keeps_a_slanted_line_straight(self) -> None:
        """With ``straight`` the columns the line crosses take nearly one scale: the mapped line
        bends less than without."""
        img = _slanted_line_scene()

        def bend(cfg: AxisConfig) -> float:
            src, tgt, _ = solve_axis_mesh(img, torch.zeros(0, 4), (80, 60), cfg)
            t = torch.linspace(0.05, 0.95, 50, dtype=torch.float64)
            pts = torch.stack([10 + 100 * t, 70 - 60 * t], -1)
            out = np.asarray(mesh_point_map(src, tgt)(pts.numpy()))
            fit = np.polyfit(out[:, 0], out[:, 1], 1)
            return float(np.abs(np.polyval(fit, out[:, 0]) - out[:, 1]).max())

        plain, some, strong = (bend(AxisConfig(straight=w)) for w in (0.0, 20.0, 100.0))
        assert plain > 1.0 and some < 0.8 * plain and strong < 0.4 * plain

    def test_shortest_line(self) -> None:
        """Segments shorter than ``min_length`` times the shorter side are not returned."""
        img = _slanted_line_scene()  # the drawn line is about 117 px long, the shorter side 80
        assert straight_lines(img, 0.2).shape[0] > 0 and straight_lines(img, 1.6).shape[0] == 0

    @pytest.mark.parametrize(
        ("key", "bad"), [("straight", -1.0), ("straight_length", 0.0), ("straight", "x")]
    )
    def test_rejects_bad_options(self, key: str, bad: object) -> None:
        with pytest.raises(ValueError, match=key):
            AxisConfig(**{key: bad})  # type: ignore[arg-type]

    def test_axis_scales_checks_the_weights(self) -> None:
        with pytest.raises(ValueError, match="smooth"):
            axis_scales(np.ones(8), 0.5, AxisConfig(), smooth=np.ones(3))


class TestRankImportance:
    def test_invariant_to_global_contrast(self) -> None:
        """Ranks adapt to the photo: halving the image's contrast leaves the resistances as they are."""
        img = _scene()
        cfg = BANDED
        a = axis_importance(img, torch.zeros(0, 4), 1, cfg, bands=4)
        b = axis_importance(0.5 + 0.5 * (img - 0.5), torch.zeros(0, 4), 1, cfg, bands=4)
        assert np.allclose(a, b)
        assert a.min() == pytest.approx(cfg.floor) and a[:, 24:40].mean() > 10 * a[:, :16].mean()

    def test_flat_image_is_plain(self) -> None:
        """A flat image has no order to rank: every cell is plain (the floor)."""
        flat = torch.full((1, 3, 20, 40), 0.3)
        assert np.allclose(axis_importance(flat, torch.zeros(0, 4), 1, BANDED, bands=2), BANDED.floor)


class TestBandedResample:
    def test_identity_and_constant(self) -> None:
        """Rigid meshes of the same size reproduce the image; a constant image stays constant."""
        img = torch.rand(1, 3, 12, 20, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
        m = Mesh.rigid(12, 20, grid=(3, 4), dtype=torch.float64)
        assert torch.allclose(banded_resample(img, m, m), img)
        src, tgt, _ = solve_axis_mesh(_scene(), torch.zeros(0, 4), (60, 40), BANDED)
        const = torch.full((1, 2, 60, 90), 0.25)
        assert torch.allclose(banded_resample(const, src, tgt), torch.full((1, 2, 60, 40), 0.25), atol=1e-5)

    @pytest.mark.parametrize("size", [(60, 40), (60, 130)])
    def test_same_geometry_as_the_warper(self, size: tuple[int, int]) -> None:
        """On a smooth image the banded resample and the per-quad warp agree (only filtering and
        the interpolation inside a sheared quad differ)."""
        yy, xx = torch.meshgrid(torch.arange(60.0), torch.arange(90.0), indexing="ij")
        img = (
            torch.stack([torch.sin(xx / 15), torch.cos(yy / 11), torch.sin((xx + yy) / 20)])[None] * 0.4 + 0.5
        )
        src, tgt, _ = solve_axis_mesh(_scene(), torch.tensor([[30.0, 20.0, 60.0, 50.0]]), size, BANDED)
        a = objectir.Warper()(img, src, tgt)
        b = banded_resample(img, src, tgt)
        assert b.shape == a.shape and float((a - b).abs().mean()) < 0.01

    def test_height_change_is_the_transpose(self) -> None:
        """A height change resamples columns exactly as a width change of the transposed image."""
        img = _scene()
        src, tgt, _ = solve_axis_mesh(img.transpose(-1, -2), torch.zeros(0, 4), (90, 30), BANDED)
        wide = banded_resample(img.transpose(-1, -2), src, tgt)
        swap = lambda m: Mesh(m.vertices.transpose(1, 2).flip(-1), m.size[::-1])  # noqa: E731
        tall = banded_resample(img, swap(src), swap(tgt))
        assert tall.shape == (1, 3, 30, 90) and torch.allclose(tall, wide.transpose(-1, -2), atol=1e-6)

    def test_rejects_other_meshes(self) -> None:
        """A mesh that is not banded is refused with a message that names the function to use."""
        m = Mesh.rigid(10, 10, grid=(2, 2))
        v = m.vertices.clone()
        v[0, 1, 1] += 1.0  # a vertex moved along both axes
        with pytest.raises(ValueError, match="banded"):
            banded_resample(torch.rand(1, 1, 10, 10), m, Mesh(v, (10, 10)))

    def test_gradients_reach_image_and_vertices(self) -> None:
        """Differentiable in the image and in the target mesh's vertices."""
        img = torch.rand(1, 1, 6, 12, dtype=torch.float64, requires_grad=True)
        src = Mesh.rigid(6, 12, grid=(2, 3), dtype=torch.float64)
        v = Mesh.rigid(6, 6, grid=(2, 3), dtype=torch.float64).vertices.clone()
        v[0, 1, 1, 0] += 0.5  # a sheared knot
        v.requires_grad_(True)
        out = banded_resample(img, src, Mesh(v, (6, 6)))
        out.sum().backward()
        assert img.grad is not None and float(img.grad.abs().sum()) > 0
        assert v.grad is not None and float(v.grad.abs().sum()) > 0

    def test_retarget_uses_it(self) -> None:
        """retarget() with the banded config resamples per row (a stripe pattern squeezed hard
        turns grey instead of aliasing) and reports the bands."""
        img = np.zeros((32, 96, 3), np.uint8)
        img[:, ::2] = 255
        r = objectir.Retargeter(axis=BANDED)
        res = objectir.retarget(img, 0.25, retargeter=r, return_result=True)
        assert res.image.shape == (32, 24, 3) and res.image.astype(float).std() < 40
        assert res.info["axis"][0]["bands"] == BANDED.bands
        tall = objectir.retarget(img, (1.5, 1.0), retargeter=r, return_result=True)
        assert tall.image.shape == (48, 96, 3) and not bool(tall.target_mesh.folded().any())


class TestSeamLikeResampling:
    def _stretch(self, factor: float) -> tuple[Mesh, Mesh]:
        src = Mesh.rigid(40, 30, grid=(4, 3), dtype=torch.float64)
        return src, Mesh.rigid(40, round(30 * factor), grid=(4, 3), dtype=torch.float64)

    def test_stretch_by_two_duplicates_whole_pixels(self) -> None:
        """At a stretch of 2 every output pixel of a fine texture is (within a tenth of the texture's
        amplitude: a faint edge is blended a little) one input pixel of its row, each input pixel
        appears, and the duplicated places change from row to row (no vertical streak)."""
        g = torch.Generator().manual_seed(0)
        img = 0.5 + 0.1 * torch.rand(1, 1, 40, 30, generator=g, dtype=torch.float64)  # fine texture
        src, tgt = self._stretch(2.0)
        out = banded_resample(img, src, tgt, texture=True)[0, 0]
        for r in range(40):
            d = (out[r][:, None] - img[0, 0, r][None]).abs()
            assert float(d.min(1).values.max()) < 0.01  # a copy of some input pixel
            assert int((d < 0.01).any(0).sum()) >= 28  # (nearly) every input pixel is kept
        picks = (out[:, :, None] - img[0, 0][:, None, :]).abs().argmin(-1)  # (rows, out): input column
        dup = picks[:, 1:] == picks[:, :-1]
        assert not bool((dup == dup[:1]).all())

    def test_long_edges_are_interpolated(self) -> None:
        """A long vertical edge (a post) is not jagged: every row of the output is the same."""
        img = torch.zeros(1, 1, 40, 30, dtype=torch.float64)
        img[..., 12:15] = 0.8
        src, tgt = self._stretch(2.0)
        out = banded_resample(img, src, tgt, texture=True)[0, 0]
        assert torch.allclose(out, out[:1].expand_as(out))
        assert torch.allclose(out, banded_resample(img, src, tgt)[0, 0])

    def test_no_stretch_no_change_and_default_off(self) -> None:
        """Without a stretch the option changes nothing; without the option nothing is snapped."""
        g = torch.Generator().manual_seed(1)
        img = 0.5 + 0.1 * torch.rand(1, 2, 40, 30, generator=g, dtype=torch.float64)
        src, same = self._stretch(1.0)
        assert torch.allclose(banded_resample(img, src, same, texture=True), img)
        _, tgt = self._stretch(1.5)
        plain = banded_resample(img, src, tgt)
        assert not torch.allclose(plain, banded_resample(img, src, tgt, texture=True))
        ramp = torch.arange(30.0, dtype=torch.float64).view(1, 1, 1, 30).expand(1, 1, 40, 30)
        lin = banded_resample(ramp, src, tgt)[0, 0, 0, 2:-2]
        assert not torch.allclose(lin, lin.round())  # interpolated, not whole pixels

    def test_retarget_option_finite_and_deterministic(self) -> None:
        """AxisConfig(texture=True) with bands: finite, deterministic, the 0.5x output unchanged (no cell is
        stretched when reducing)."""
        import dataclasses

        img = (np.random.default_rng(3).random((48, 64, 3)) * 255).astype(np.uint8)
        tex = objectir.Retargeter(axis=dataclasses.replace(BANDED, texture=True))
        a = objectir.retarget(img, 1.5, retargeter=tex)
        assert a.shape == (48, 96, 3) and np.array_equal(a, objectir.retarget(img, 1.5, retargeter=tex))
        plain = objectir.Retargeter(axis=BANDED)
        assert np.array_equal(
            objectir.retarget(img, 0.5, retargeter=tex), objectir.retarget(img, 0.5, retargeter=plain)
        )

    def test_whole_columns_with_texture(self) -> None:
        """texture=True without bands: a one-axis enlargement is resampled seam-like from the whole-column
        mesh (the same meshes as the default); a two-axis change is not affected."""
        img = (0.5 + 0.1 * np.random.default_rng(4).random((48, 64, 3))) * 255
        img = img.astype(np.uint8)
        tex = objectir.Retargeter(axis=AxisConfig(texture=True))
        res = objectir.retarget(img, 1.5, retargeter=tex, return_result=True)
        ref = objectir.retarget(img, 1.5, return_result=True)
        assert torch.equal(res.target_mesh.vertices, ref.target_mesh.vertices)
        t = torch.as_tensor(img).permute(2, 0, 1)[None].float() / 255
        want = banded_resample(t, res.source_mesh, res.target_mesh, texture=True)
        assert torch.allclose(res.tensor, want.clamp(0, 1), atol=1 / 255 + 1e-6)
        assert not np.array_equal(res.image, ref.image)
        both = (1.25, 1.5)
        assert np.array_equal(objectir.retarget(img, both, retargeter=tex), objectir.retarget(img, both))
