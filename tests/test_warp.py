"""Tests for objectir.warp: per-quad homography warping between two meshes.

Reference implementations here are deliberately independent of ``warp.py``: pixel-to-quad
assignment by testing every pixel centre against every quad (numpy crossing test),
homographies by solving the 8x8 DLT system with numpy, and bilinear sampling written out
with ``border`` clamping. Pixel ``(i, j)`` has centre ``(j + 0.5, i + 0.5)`` throughout.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st
from kornia.geometry.transform import warp_perspective

from objectir._checks import ShapeError
from objectir.mesh import Mesh
from objectir.warp import (
    Warper,
    assign_pixels,
    locate_points,
    map_boxes,
    map_points,
    quad_homographies,
    warp_image,
)

SEED = 0
F64 = torch.float64
HYP = settings(max_examples=25, deadline=None)
CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")


# ---------------------------------------------------------------------- helpers
def _smooth_image(
    b: int, c: int, h: int, w: int, *, dtype: torch.dtype = F64, seed: int = SEED
) -> torch.Tensor:
    """Low-frequency sinusoids in [0.2, 0.8] (no sharp bilinear kinks, no clipping)."""
    gen = torch.Generator().manual_seed(seed)
    phase = torch.rand(b, c, 2, generator=gen, dtype=F64) * 2 * math.pi
    ys = torch.arange(h, dtype=F64).view(1, 1, h, 1)
    xs = torch.arange(w, dtype=F64).view(1, 1, 1, w)
    img = (
        0.5
        + 0.15 * torch.sin(0.45 * xs + phase[..., 0, None, None])
        + 0.15 * torch.cos(0.35 * ys + phase[..., 1, None, None])
    )
    return img.to(dtype)


def _random_mesh(
    h: int,
    w: int,
    grid: tuple[int, int],
    *,
    amp: float = 0.2,
    seed: int = SEED,
    border: bool = True,
    batch: int = 1,
    dtype: torch.dtype = F64,
) -> Mesh:
    """Rigid plus uniform random motion of at most ``amp`` cells per axis (fold-free for amp < 0.25).

    With ``border`` the boundary vertices only slide along the image border, so the mesh
    still covers its image exactly.
    """
    u, v = grid
    m = Mesh.rigid(h, w, grid, batch=batch, dtype=F64)
    gen = torch.Generator().manual_seed(seed)
    motion = torch.rand(batch, u + 1, v + 1, 2, generator=gen, dtype=F64) * 2 - 1
    motion = motion * torch.tensor([w / v, h / u], dtype=F64) * amp
    if border:
        motion[:, :, 0, 0] = 0
        motion[:, :, -1, 0] = 0
        motion[:, 0, :, 1] = 0
        motion[:, -1, :, 1] = 0
    return m.deform(motion).to(dtype)


def _apply_h(hmat: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    """Apply a 3x3 homography to (..., 2) points."""
    hom = torch.cat([pts, torch.ones_like(pts[..., :1])], dim=-1) @ hmat.T
    return hom[..., :2] / hom[..., 2:]


def _mapped_mesh(hmat: torch.Tensor, mesh: Mesh, size: tuple[int, int]) -> Mesh:
    """The mesh whose vertices are ``hmat`` applied to ``mesh``'s, on an image of ``size``."""
    return Mesh(_apply_h(hmat.to(mesh.dtype), mesh.vertices), size)


def _shift(d: float) -> torch.Tensor:
    return torch.tensor([[1.0, 0.0, d], [0.0, 1.0, d], [0.0, 0.0, 1.0]], dtype=F64)


def _kornia_warp(image: torch.Tensor, dst_H_src: torch.Tensor, dsize: tuple[int, int]) -> torch.Tensor:
    """kornia's warp of ``image`` by a homography in objectir's half-pixel convention.

    kornia 0.9 takes the source->destination pixel homography and puts pixel centres on
    integers (with ``align_corners=True``, grid -1 is the centre of pixel 0); objectir's
    centres are at ``+0.5``, so the matrix is conjugated by that shift.
    """
    m = _shift(-0.5) @ dst_H_src @ _shift(0.5)
    return warp_perspective(image, m[None].to(image.dtype), dsize, align_corners=True)


def _pixel_centres(h: int, w: int) -> torch.Tensor:
    ys, xs = torch.meshgrid(torch.arange(h, dtype=F64) + 0.5, torch.arange(w, dtype=F64) + 0.5, indexing="ij")
    return torch.stack([xs, ys], dim=-1)  # (h, w, 2)


def _interior(pts: torch.Tensor, h: int, w: int, margin: float = 1.0) -> torch.Tensor:
    """Points at least ``margin`` px inside the image, where both bilinear taps exist."""
    x, y = pts[..., 0], pts[..., 1]
    return (x >= margin) & (x <= w - margin) & (y >= margin) & (y <= h - margin)


def _brute_inside(quads: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Crossing-number test of every point (P,) against every quad (K, 4, 2) -> (P, K) bool.

    Half-open: a point on an edge shared by two quads is inside the one to its left/top side
    excluded (x < crossing), as for pixels on grid lines of a rigid mesh.
    """
    px = px[:, None]
    py = py[:, None]
    inside = np.zeros((px.shape[0], quads.shape[0]), dtype=bool)
    for k in range(4):
        a, c = quads[:, k], quads[:, (k + 1) % 4]
        straddle = (a[:, 1] > py) != (c[:, 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[:, 0] + (py - a[:, 1]) * (c[:, 0] - a[:, 0]) / (c[:, 1] - a[:, 1])
        inside ^= straddle & (px < x_cross)
    return inside


def _brute_assign(mesh: Mesh) -> np.ndarray:
    """``(B, h, w)`` index of the quad holding each pixel centre, testing all pixels x all quads."""
    h, w = mesh.size
    u, v = mesh.grid
    quads = mesh.quads().detach().double().cpu().numpy().reshape(mesh.batch_size, u * v, 4, 2)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    out = np.full((mesh.batch_size, h * w), -1, dtype=np.int64)
    for b in range(mesh.batch_size):
        inside = _brute_inside(quads[b], xs.ravel(), ys.ravel())
        count = inside.sum(axis=1)
        assert (count <= 1).all(), "reference: a pixel lies in two quads of a fold-free mesh"
        out[b] = np.where(count == 1, inside.argmax(axis=1), -1)
    return out.reshape(mesh.batch_size, h, w)


def _dlt(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The homography (h33 = 1) mapping 4 points ``src`` onto ``dst``, by the 8x8 DLT system."""
    a, rhs = [], []
    for (x, y), (xx, yy) in zip(src, dst, strict=True):
        a.append([x, y, 1, 0, 0, 0, -xx * x, -xx * y])
        a.append([0, 0, 0, x, y, 1, -yy * x, -yy * y])
        rhs += [xx, yy]
    return np.append(np.linalg.solve(np.array(a), np.array(rhs)), 1.0).reshape(3, 3)


def _bilinear_border(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sample (C, H, W) at half-pixel coordinates ``x, y`` (P,) -> (C, P), clamping to the border."""
    _, hh, ww = img.shape
    ix = np.clip(x - 0.5, 0, ww - 1)
    iy = np.clip(y - 0.5, 0, hh - 1)
    x0 = np.floor(ix).astype(np.int64)
    y0 = np.floor(iy).astype(np.int64)
    x1 = np.minimum(x0 + 1, ww - 1)
    y1 = np.minimum(y0 + 1, hh - 1)
    fx, fy = ix - x0, iy - y0
    return (
        img[:, y0, x0] * (1 - fx) * (1 - fy)
        + img[:, y0, x1] * fx * (1 - fy)
        + img[:, y1, x0] * (1 - fx) * fy
        + img[:, y1, x1] * fx * fy
    )


def _reference_warp(image: torch.Tensor, source: Mesh, target: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force per-quad homography warp: ``(B, C, h', w')`` output and ``(B, h', w')`` mask."""
    b = image.shape[0]
    source, target = source.expand(b), target.expand(b)
    img = image.detach().double().cpu().numpy()
    h2, w2 = target.size
    u, v = target.grid
    idx = _brute_assign(target).reshape(b, -1)
    sq = source.quads().detach().double().cpu().numpy().reshape(b, u * v, 4, 2)
    tq = target.quads().detach().double().cpu().numpy().reshape(b, u * v, 4, 2)
    ys, xs = np.mgrid[0:h2, 0:w2].astype(np.float64) + 0.5
    pts = np.stack([xs.ravel(), ys.ravel(), np.ones(h2 * w2)], axis=-1)
    out = np.zeros((b, img.shape[1], h2 * w2))
    for i in range(b):
        hs = np.stack([_dlt(tq[i, k], sq[i, k]) for k in range(u * v)])  # src_H_tgt per quad
        ok = idx[i] >= 0
        q = np.einsum("pij,pj->pi", hs[idx[i, ok]], pts[ok])
        out[i][:, ok] = _bilinear_border(img[i], q[:, 0] / q[:, 2], q[:, 1] / q[:, 2])
    return out.reshape(b, -1, h2, w2), idx.reshape(b, h2, w2) >= 0


# The strongly slanted mesh of a 20 x 40 image: vertical lines with slope 1.5 on the left,
# horizontal ones with slope 1 on the right. Fold-free, but the product of the largest slopes
# is >= 1, where strip assignment is not guaranteed exact.
_SLANTED = Mesh(
    torch.tensor([[[0, 0], [10, 0], [30, 0], [40, 10]], [[15, 10], [25, 10], [30, 10], [40, 20]]], dtype=F64)[
        None
    ],
    (20, 40),
)


@st.composite
def _mesh_pairs(draw: st.DrawFn) -> tuple[Mesh, Mesh, str]:
    """A (source, target) pair of small fold-free meshes for one of the three warp situations."""
    case = draw(st.sampled_from(["reduce", "enlarge", "both"]))
    u, v = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    h, w = draw(st.integers(4 * u, 24)), draw(st.integers(4 * v, 24))
    h2, w2 = draw(st.integers(4 * u, 24)), draw(st.integers(4 * v, 24))
    amp = draw(st.floats(0.02, 0.2))
    seed = draw(st.integers(0, 2**16))
    border = draw(st.booleans())
    rigid_s, rigid_t = Mesh.rigid(h, w, (u, v), dtype=F64), Mesh.rigid(h2, w2, (u, v), dtype=F64)
    deformed_s = _random_mesh(h, w, (u, v), amp=amp, seed=seed, border=border)
    deformed_t = _random_mesh(h2, w2, (u, v), amp=amp, seed=seed + 1, border=border)
    if case == "reduce":
        return rigid_s, deformed_t, case
    if case == "enlarge":
        return deformed_s, rigid_t, case
    return deformed_s, deformed_t, case


# ---------------------------------------------------------------------- quad_homographies
class TestQuadHomographies:
    def test_shape_and_corners(self):
        """Each (B, U, V, 3, 3) homography maps its source quad's corners onto the target quad's."""
        s = _random_mesh(12, 15, (2, 3), seed=1, batch=2)
        t = _random_mesh(9, 20, (2, 3), seed=2, batch=2, border=False)
        hs = quad_homographies(s, t)
        assert hs.shape == (2, 2, 3, 3, 3)
        mapped = torch.stack(
            [_apply_h(hs[b, i, j], s.quads()[b, i, j]) for b in range(2) for i in range(2) for j in range(3)]
        )
        torch.testing.assert_close(mapped, t.quads().reshape(-1, 4, 2), rtol=0, atol=1e-9)

    def test_inverse(self):
        """Swapping the meshes gives the inverse homographies."""
        s = _random_mesh(12, 15, (2, 3), seed=1)
        t = _random_mesh(9, 20, (2, 3), seed=2)
        prod = quad_homographies(t, s) @ quad_homographies(s, t)
        prod = prod / prod[..., 2:, 2:]
        torch.testing.assert_close(prod, torch.eye(3, dtype=F64).expand_as(prod), rtol=0, atol=1e-9)

    def test_rigid_scaling(self):
        """Between rigid meshes each homography is the diagonal scaling (w'/w, h'/h, 1)."""
        hs = quad_homographies(Mesh.rigid(10, 20, grid=(2, 2)), Mesh.rigid(30, 5, grid=(2, 2)))
        expected = torch.diag(torch.tensor([0.25, 3.0, 1.0])).expand(1, 2, 2, 3, 3)
        torch.testing.assert_close(hs, expected, rtol=0, atol=1e-5)

    def test_broadcast_batch(self):
        """A batch-1 source is shared by every item of a batched target."""
        t = _random_mesh(9, 20, (2, 3), seed=2, batch=3)
        assert quad_homographies(Mesh.rigid(9, 9, (2, 3), dtype=F64), t).shape == (3, 2, 3, 3, 3)

    def test_grid_mismatch(self):
        """Meshes with different grids raise ShapeError."""
        with pytest.raises(ShapeError, match="same grid"):
            quad_homographies(Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 8, grid=3))


# ---------------------------------------------------------------------- locate_points
class TestLocatePoints:
    def test_rigid(self):
        """On a rigid mesh the index is row * V + col of the cell, shared edges going right/down."""
        m = Mesh.rigid(10, 20, grid=(2, 4))
        pts = torch.tensor([[[0.0, 0.0], [4.9, 4.9], [5.0, 4.9], [19.9, 5.0], [20.0, 10.0]]])
        assert locate_points(pts, m).tolist() == [[0, 0, 1, 7, 7]]

    def test_deformed_matches_brute_force(self):
        """On a deformed mesh the index agrees with testing every quad; points outside get -1."""
        m = _random_mesh(16, 20, (3, 4), amp=0.2, seed=3, border=False)
        gen = torch.Generator().manual_seed(SEED)
        pts = torch.rand(1, 300, 2, generator=gen, dtype=F64) * torch.tensor([24.0, 20.0]) - 2
        got = locate_points(pts, m)[0].numpy()
        inside = _brute_inside(
            m.quads()[0].reshape(-1, 4, 2).numpy(), pts[0, :, 0].numpy(), pts[0, :, 1].numpy()
        )
        expected = np.where(inside.any(1), inside.argmax(1), -1)
        np.testing.assert_array_equal(got, expected)
        assert (got == -1).any()
        assert (got >= 0).any()


# ---------------------------------------------------------------------- assign_pixels
class TestAssignPixels:
    def test_doc_example(self):
        """A rigid 2 x 2 mesh on a 4 x 4 image gives each 2 x 2 block its quad."""
        expected = [[0, 0, 1, 1], [0, 0, 1, 1], [2, 2, 3, 3], [2, 2, 3, 3]]
        for method in ("auto", "strips", "raster"):
            assert assign_pixels(Mesh.rigid(4, 4, grid=(2, 2)), method=method)[0].tolist() == expected

    @pytest.mark.parametrize(
        ("h", "w", "grid"), [(9, 7, (2, 2)), (41, 5, (2, 1)), (49, 3, (8, 1)), (5, 47, (1, 4))]
    )
    def test_rigid_ties(self, h, w, grid):
        """Pixel centres exactly on a rigid grid line go to the lower/right quad by every method."""
        m = Mesh.rigid(h, w, grid=grid)
        expected = _brute_assign(m)
        for method in ("auto", "strips", "raster"):
            np.testing.assert_array_equal(assign_pixels(m, method=method).numpy(), expected, err_msg=method)

    @HYP
    @given(pair=_mesh_pairs(), method=st.sampled_from(["strips", "raster", "auto"]))
    def test_matches_brute_force(self, pair, method):
        """Strips, raster and auto all equal the every-pixel-against-every-quad assignment."""
        _, target, _ = pair
        np.testing.assert_array_equal(assign_pixels(target, method=method).numpy(), _brute_assign(target))

    def test_batch_items_independent(self):
        """Each batch item is assigned on its own mesh."""
        a = _random_mesh(15, 18, (3, 3), seed=4)
        b = _random_mesh(15, 18, (3, 3), seed=5, border=False)
        both = Mesh.cat([a, b])
        for method in ("strips", "raster"):
            out = assign_pixels(both, method=method)
            assert torch.equal(out[0], assign_pixels(a, method=method)[0])
            assert torch.equal(out[1], assign_pixels(b, method=method)[0])

    def test_uncovered_pixels(self):
        """Pixels outside a mesh that does not reach the border get -1."""
        m = Mesh(
            Mesh.rigid(6, 8, grid=2).vertices + torch.tensor([4.0, 3.0]), (12, 16)
        )  # covers [4, 12] x [3, 9]
        out = assign_pixels(m, method="strips")[0]
        assert (out[:3] == -1).all() and (out[9:] == -1).all()
        assert (out[:, :4] == -1).all() and (out[:, 12:] == -1).all()
        assert sorted(out[3:9, 4:12].unique().tolist()) == [0, 1, 2, 3]

    def test_slanted_falls_back(self):
        """On a strongly slanted mesh "strips" raises while "auto" falls back to the exact raster."""
        assert not _SLANTED.folded().item()
        with pytest.raises(ValueError, match="not monotone enough"):
            assign_pixels(_SLANTED, method="strips")
        auto = assign_pixels(_SLANTED)
        np.testing.assert_array_equal(auto.numpy(), _brute_assign(_SLANTED))
        assert torch.equal(auto, assign_pixels(_SLANTED, method="raster"))

    def test_non_monotone_falls_back(self):
        """A vertical line that turns back up (not y-monotone) makes strips refuse; auto uses raster."""
        m = Mesh.rigid(20, 20, grid=(3, 2), dtype=F64)
        motion = torch.zeros(1, 4, 3, 2, dtype=F64)
        motion[0, 1, 1] = torch.tensor([6.0, 0.0])
        motion[0, 2, 1] = torch.tensor([6.0, -8.0])  # below-vertex above its upper neighbour: folded
        bad = m.deform(motion)
        with pytest.raises(ValueError, match="not monotone enough"):
            assign_pixels(bad, method="strips")
        assert torch.equal(assign_pixels(bad), assign_pixels(bad, method="raster"))

    def test_bad_method(self):
        """An unknown method raises ValueError naming method."""
        with pytest.raises(ValueError, match="method must be 'auto', 'strips' or 'raster'"):
            assign_pixels(Mesh.rigid(4, 4, grid=2), method="scan")


# ---------------------------------------------------------------------- warp_image
class TestWarpImage:
    @HYP
    @given(
        h=st.integers(1, 48),
        w=st.integers(1, 48),
        u=st.integers(1, 8),
        v=st.integers(1, 8),
        c=st.sampled_from([1, 3, 4]),
    )
    def test_identity(self, h, w, u, v, c):
        """Warping between two identical rigid meshes returns the input (float32, error < 1e-4)."""
        img = torch.rand(2, c, h, w, generator=torch.Generator().manual_seed(SEED))
        m = Mesh.rigid(h, w, grid=(u, v))
        out = Warper()(img, m, m)
        assert out.dtype == torch.float32
        assert float((out - img).abs().max()) < 1e-4

    @pytest.mark.parametrize(
        ("size", "size2", "grid"),
        [
            ((32, 48), (32, 24), (4, 4)),
            ((20, 30), (33, 17), (3, 5)),
            ((13, 17), (13, 9), (8, 8)),
            ((9, 9), (25, 14), (2, 3)),
        ],
        ids=str,
    )
    def test_rigid_resize_is_bilinear_interpolate(self, size, size2, grid):
        """Rigid to rigid of another size is F.interpolate(bilinear, align_corners=False) 2 px inside."""
        img = torch.rand(1, 3, *size, generator=torch.Generator().manual_seed(SEED), dtype=F64)
        out = warp_image(img, Mesh.rigid(*size, grid=grid), Mesh.rigid(*size2, grid=grid))
        ref = F.interpolate(img, size=size2, mode="bilinear", align_corners=False)
        assert out.shape == ref.shape
        torch.testing.assert_close(out[..., 2:-2, 2:-2], ref[..., 2:-2, 2:-2], rtol=0, atol=1e-6)

    def _compare_kornia(self, img, source, target, dst_H_src, *, min_fraction=0.4):
        out, mask = warp_image(img, source, target, return_mask=True)
        h2, w2 = target.size
        ref = _kornia_warp(img, dst_H_src, (h2, w2))
        # compare where our pixel is covered by the target mesh and the sample lies >= 1 px inside
        src_pts = _apply_h(torch.linalg.inv(dst_H_src), _pixel_centres(h2, w2))
        valid = mask[0, 0] & _interior(src_pts, *source.size)
        assert valid.float().mean() >= min_fraction
        torch.testing.assert_close(out[..., valid], ref[..., valid], rtol=0, atol=1e-8)

    def test_affine_matches_kornia(self):
        """A target that is one affine map of a rigid source matches kornia's warp_perspective."""
        a = math.radians(12)
        hmat = torch.tensor(
            [
                [0.9 * math.cos(a), -0.9 * math.sin(a) + 0.1, 8.0],
                [0.8 * math.sin(a), 0.8 * math.cos(a), -1.5],
                [0, 0, 1],
            ],
            dtype=F64,
        )
        source = Mesh.rigid(40, 48, grid=(4, 5), dtype=F64)
        target = _mapped_mesh(hmat, source, (36, 44))
        self._compare_kornia(_smooth_image(1, 3, 40, 48), source, target, hmat)

    def test_perspective_reduction_matches_kornia(self):
        """Deformed target = H(rigid source): every quad's homography is H; kornia's warp by H (reduction)."""
        hmat = torch.tensor([[0.8, 0.1, 3.0], [0.05, 0.9, 2.0], [1e-3, 5e-4, 1.0]], dtype=F64)
        source = Mesh.rigid(40, 48, grid=(4, 4), dtype=F64)
        target = _mapped_mesh(hmat, source, (40, 48))
        torch.testing.assert_close(
            quad_homographies(source, target) / quad_homographies(source, target)[..., 2:, 2:],
            hmat.expand(1, 4, 4, 3, 3),
            rtol=0,
            atol=1e-9,
        )
        self._compare_kornia(
            torch.rand(1, 2, 40, 48, generator=torch.Generator().manual_seed(1), dtype=F64),
            source,
            target,
            hmat,
        )

    def test_perspective_enlargement_matches_kornia(self):
        """Rigid target, source = G(rigid target): kornia's warp by G^-1 (enlargement / fast path)."""
        src_H_tgt = torch.tensor([[0.7, -0.05, 4.0], [0.02, 0.8, 3.0], [-8e-4, 1e-3, 1.0]], dtype=F64)
        target = Mesh.rigid(30, 52, grid=(3, 4), dtype=F64)
        source = _mapped_mesh(src_H_tgt, target, (36, 40))
        img = torch.rand(1, 3, 36, 40, generator=torch.Generator().manual_seed(2), dtype=F64)
        self._compare_kornia(img, source, target, torch.linalg.inv(src_H_tgt))

    def test_perspective_deformed_to_deformed_matches_kornia(self):
        """Source = A(R), target = B(R) for one rigid R: kornia's warp by B A^-1."""
        a = torch.tensor([[0.9, 0.05, 2.0], [-0.03, 0.95, 1.0], [5e-4, -4e-4, 1.0]], dtype=F64)
        b = torch.tensor([[0.6, 0.02, 1.0], [0.04, 0.9, 2.5], [-6e-4, 8e-4, 1.0]], dtype=F64)
        r = Mesh.rigid(38, 44, grid=(3, 3), dtype=F64)
        source, target = _mapped_mesh(a, r, (38, 44)), _mapped_mesh(b, r, (36, 30))
        self._compare_kornia(_smooth_image(1, 3, 38, 44, seed=3), source, target, b @ torch.linalg.inv(a))

    def test_kornia_float32(self):
        """The comparison with kornia holds in float32 to 1e-4."""
        hmat = torch.tensor([[0.8, 0.1, 3.0], [0.05, 0.9, 2.0], [1e-3, 5e-4, 1.0]], dtype=F64)
        source = Mesh.rigid(40, 48, grid=(4, 4))
        target = _mapped_mesh(hmat, source, (40, 48))
        img = torch.rand(1, 3, 40, 48, generator=torch.Generator().manual_seed(1))
        out, mask = warp_image(img, source, target, return_mask=True)
        ref = _kornia_warp(img, hmat, (40, 48))
        valid = mask[0, 0] & _interior(_apply_h(torch.linalg.inv(hmat), _pixel_centres(40, 48)), 40, 48)
        assert out.dtype == torch.float32
        torch.testing.assert_close(out[..., valid], ref[..., valid], rtol=0, atol=1e-4)

    @HYP
    @given(pair=_mesh_pairs(), c=st.sampled_from([1, 3]))
    def test_matches_brute_force_reference(self, pair, c):
        """Reduce, enlarge and deformed-to-deformed warps equal a brute-force per-quad homography warp."""
        source, target, _ = pair
        img = torch.rand(1, c, *source.size, generator=torch.Generator().manual_seed(SEED), dtype=F64)
        out, mask = warp_image(img, source, target, return_mask=True)
        ref, ref_mask = _reference_warp(img, source, target)
        np.testing.assert_array_equal(mask[:, 0].numpy(), ref_mask)
        np.testing.assert_allclose(out.numpy(), ref, rtol=0, atol=1e-9)

    def test_mask_outside_shrunken_target(self):
        """Pixels outside a shrunken target mesh are zero and False in the mask, those inside True."""
        h2, w2 = 20, 24
        verts = Mesh.rigid(1, 1, grid=(3, 4), dtype=F64).vertices * torch.tensor([14.4, 11.3], dtype=F64)
        target = Mesh(
            verts + torch.tensor([4.3, 5.2], dtype=F64), (h2, w2)
        )  # covers [4.3, 18.7] x [5.2, 16.5]
        img = torch.ones(1, 2, 30, 30, dtype=F64)
        out, mask = warp_image(img, Mesh.rigid(30, 30, grid=(3, 4), dtype=F64), target, return_mask=True)
        c = _pixel_centres(h2, w2)
        inside = (c[..., 0] >= 4.3) & (c[..., 0] < 18.7) & (c[..., 1] >= 5.2) & (c[..., 1] < 16.5)
        assert mask.shape == (1, 1, h2, w2)
        assert mask.dtype == torch.bool
        assert torch.equal(mask[0, 0], inside)
        assert (out[:, :, ~inside] == 0).all()
        torch.testing.assert_close(out[:, :, inside], torch.ones_like(out[:, :, inside]))

    @pytest.mark.parametrize("rigid_target", [True, False])
    def test_mask_full_when_target_covers_image(self, rigid_target):
        """A target mesh whose boundary is the image border leaves no pixel uncovered."""
        target = (
            Mesh.rigid(17, 23, grid=(3, 4))
            if rigid_target
            else _random_mesh(17, 23, (3, 4), seed=6, dtype=torch.float32)
        )
        _, mask = warp_image(
            torch.rand(1, 1, 10, 12), Mesh.rigid(10, 12, grid=(3, 4)), target, return_mask=True
        )
        assert bool(mask.all())

    @pytest.mark.parametrize("case", ["reduce", "enlarge", "both"])
    def test_gradcheck(self, case):
        """Gradients w.r.t. source and target vertices and the image match finite differences (float64)."""
        h, w, h2, w2 = 12, 14, 12, 10
        s = (
            Mesh.rigid(h, w, (2, 2), dtype=F64)
            if case == "reduce"
            else _random_mesh(h, w, (2, 2), amp=0.15, seed=1)
        )
        t = (
            Mesh.rigid(h2, w2, (2, 2), dtype=F64)
            if case == "enlarge"
            else _random_mesh(h2, w2, (2, 2), amp=0.15, seed=2)
        )
        sv = s.vertices.clone().requires_grad_()
        tv = t.vertices.clone().requires_grad_()
        img = _smooth_image(1, 1, h, w).requires_grad_()

        def fn(a, b, c):
            return warp_image(c, Mesh(a, (h, w)), Mesh(b, (h2, w2)))

        assert torch.autograd.gradcheck(fn, (sv, tv, img))

    def test_gradient_reaches_target_vertices(self):
        """A loss on the output sends a nonzero gradient to the target mesh (the thing we learn)."""
        tv = _random_mesh(12, 10, (2, 2), seed=2).vertices.clone().requires_grad_()
        out = warp_image(
            _smooth_image(1, 1, 12, 14), Mesh.rigid(12, 14, (2, 2), dtype=F64), Mesh(tv, (12, 10))
        )
        out.square().sum().backward()
        assert tv.grad is not None
        assert float(tv.grad.abs().sum()) > 0

    def test_batched_equals_separate(self):
        """A batch of 2 with different meshes equals two batch-1 calls."""
        img = torch.rand(2, 3, 18, 22, generator=torch.Generator().manual_seed(SEED), dtype=F64)
        s = Mesh.cat([_random_mesh(18, 22, (3, 3), seed=7), Mesh.rigid(18, 22, (3, 3), dtype=F64)])
        t = Mesh.cat(
            [_random_mesh(18, 11, (3, 3), seed=8), _random_mesh(18, 11, (3, 3), seed=9, border=False)]
        )
        out, mask = warp_image(img, s, t, return_mask=True)
        for b in range(2):
            o, m = warp_image(img[b : b + 1], s[b], t[b], return_mask=True)
            torch.testing.assert_close(out[b : b + 1], o, rtol=0, atol=1e-12)
            assert torch.equal(mask[b : b + 1], m)

    def test_batch_one_mesh_broadcast(self):
        """Batch-1 meshes are shared by every image of the batch."""
        img = torch.rand(3, 1, 16, 16, generator=torch.Generator().manual_seed(SEED))
        s, t = Mesh.rigid(16, 16, (2, 2)), _random_mesh(16, 8, (2, 2), seed=3, dtype=torch.float32)
        out = warp_image(img, s, t)
        for b in range(3):
            torch.testing.assert_close(out[b : b + 1], warp_image(img[b : b + 1], s, t))

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_dtype_preserved(self, dtype):
        """The output has the image's dtype, whatever the meshes' dtype."""
        img = torch.rand(1, 3, 16, 20, dtype=dtype)
        s = Mesh.rigid(16, 20, (2, 2), dtype=torch.float32)
        t = _random_mesh(16, 10, (2, 2), seed=3, dtype=torch.float64)
        assert warp_image(img, s, t).dtype == dtype

    def test_float32_close_to_float64(self):
        """float32 and float64 warps of a 683 x 1024 image to half width agree to 1e-3."""
        img = torch.rand(1, 1, 683, 1024, generator=torch.Generator().manual_seed(SEED))
        s = Mesh.rigid(683, 1024, (8, 8))
        t = _random_mesh(683, 512, (8, 8), seed=4)
        o32 = warp_image(img, s, t.to(torch.float32))
        o64 = warp_image(img.double(), s.to(F64), t)
        assert float((o32.double() - o64).abs().max()) < 1e-3

    @pytest.mark.parametrize(
        ("size", "size2", "grid"),
        [((13, 17), (13, 9), (3, 4)), ((7, 5), (11, 3), (2, 1)), ((1, 9), (1, 4), (1, 2))],
        ids=str,
    )
    def test_non_square_odd_sizes(self, size, size2, grid):
        """Odd and non-square sizes give target.size outputs equal to the brute-force reference."""
        img = torch.rand(2, 3, *size, generator=torch.Generator().manual_seed(SEED), dtype=F64)
        s = _random_mesh(*size, grid, seed=5)
        t = _random_mesh(*size2, grid, seed=6)
        out = warp_image(img, s, t)
        assert out.shape == (2, 3, *size2)
        np.testing.assert_allclose(out.numpy(), _reference_warp(img, s, t)[0], rtol=0, atol=1e-9)

    def test_nearest(self):
        """mode="nearest" only copies input values."""
        img = torch.rand(1, 1, 12, 12, generator=torch.Generator().manual_seed(SEED))
        out = warp_image(
            img,
            Mesh.rigid(12, 12, (2, 2)),
            _random_mesh(12, 7, (2, 2), seed=3, dtype=torch.float32),
            mode="nearest",
        )
        assert torch.isin(out, img).all()

    def test_padding_zeros(self):
        """padding_mode="zeros" returns zeros where the samples land far outside the input."""
        source = Mesh(Mesh.rigid(8, 8, (1, 1)).vertices + 20.0, (8, 8))  # the quad lies outside the image
        out = warp_image(torch.ones(1, 1, 8, 8), source, Mesh.rigid(8, 8, (1, 1)), padding_mode="zeros")
        assert (out == 0).all()

    def test_image_ndim(self):
        """A (C, H, W) image raises ShapeError naming image and suggesting image[None]."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(ShapeError, match=r"image must have shape \(B, C, H, W\).*image\[None\]"):
            warp_image(torch.rand(3, 8, 8), m, m)

    def test_image_size_mismatch(self):
        """An image whose size is not source.size raises ShapeError naming the source mesh."""
        with pytest.raises(ShapeError, match=r"image has size \(8, 9\) but source mesh lives on \(8, 8\)"):
            warp_image(torch.rand(1, 3, 8, 9), Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 4, grid=2))

    def test_grid_mismatch(self):
        """Source and target with different grids raise ShapeError."""
        with pytest.raises(ShapeError, match="source and target must have the same grid"):
            warp_image(torch.rand(1, 3, 8, 8), Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 4, grid=(2, 3)))

    def test_mesh_batch_mismatch(self):
        """Source and target batches of 2 and 3 raise ShapeError."""
        with pytest.raises(ShapeError, match=r"source and target batch sizes differ \(2 vs 3\)"):
            warp_image(
                torch.rand(1, 3, 8, 8), Mesh.rigid(8, 8, grid=2, batch=2), Mesh.rigid(8, 4, grid=2, batch=3)
            )

    def test_image_batch_mismatch(self):
        """An image batch that matches neither mesh batch raises ShapeError naming the image."""
        with pytest.raises(ShapeError, match="image batch 3 does not match mesh batches 2, 2"):
            warp_image(
                torch.rand(3, 3, 8, 8), Mesh.rigid(8, 8, grid=2, batch=2), Mesh.rigid(8, 4, grid=2, batch=2)
            )

    @pytest.mark.parametrize("which", ["source", "target"])
    def test_not_a_mesh(self, which):
        """A tensor instead of a Mesh raises TypeError naming source and target."""
        m = Mesh.rigid(8, 8, grid=2)
        args = {"source": m, "target": m, which: m.vertices}
        with pytest.raises(TypeError, match=r"source and target must be objectir\.Mesh"):
            warp_image(torch.rand(1, 3, 8, 8), **args)

    def test_image_not_tensor(self):
        """A numpy image raises TypeError naming image."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(TypeError, match=r"image must be a torch\.Tensor"):
            warp_image(np.zeros((1, 3, 8, 8)), m, m)  # type: ignore[arg-type]

    def test_image_integer(self):
        """A uint8 image raises TypeError: nothing is rescaled silently."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(TypeError, match="image must be a floating tensor"):
            warp_image(torch.zeros(1, 3, 8, 8, dtype=torch.uint8), m, m)

    @CUDA
    def test_cuda_matches_cpu(self):
        """The same warp on CUDA equals the CPU one (float32, 1e-4) and stays on the device."""
        img = torch.rand(2, 3, 64, 96, generator=torch.Generator().manual_seed(SEED))
        s = Mesh.rigid(64, 96, (8, 8))
        t = Mesh.cat([_random_mesh(64, 48, (8, 8), seed=s_, dtype=torch.float32) for s_ in (1, 2)])
        for src, tgt in [(s, t), (t.scale_to(64, 96), Mesh.rigid(64, 48, (8, 8)))]:
            cpu, cmask = warp_image(img, src, tgt, return_mask=True)
            gpu, gmask = warp_image(img.cuda(), src.to("cuda"), tgt.to("cuda"), return_mask=True)
            assert gpu.device.type == "cuda"
            torch.testing.assert_close(gpu.cpu(), cpu, rtol=0, atol=1e-4)
            assert torch.equal(gmask.cpu(), cmask)


class TestWarper:
    def test_module_equals_function(self):
        """Warper(mode, padding_mode)(...) equals warp_image with the same options."""
        img = torch.rand(1, 3, 16, 20, generator=torch.Generator().manual_seed(SEED))
        s, t = Mesh.rigid(16, 20, (2, 2)), _random_mesh(16, 10, (2, 2), seed=3, dtype=torch.float32)
        for mode, pad in [("bilinear", "border"), ("nearest", "zeros"), ("bilinear", "reflection")]:
            out, mask = Warper(mode, pad)(img, s, t, return_mask=True)
            ref, rmask = warp_image(img, s, t, mode=mode, padding_mode=pad, return_mask=True)
            assert torch.equal(out, ref)
            assert torch.equal(mask, rmask)

    def test_doc_shape(self):
        """The module maps a 32 x 48 image to its target's 32 x 24."""
        img = torch.rand(1, 3, 32, 48)
        assert Warper()(img, Mesh.rigid(32, 48, grid=(4, 4)), Mesh.rigid(32, 24, grid=(4, 4))).shape == (
            1,
            3,
            32,
            24,
        )

    def test_map_methods_equal_functions(self):
        """Warper.map_points and Warper.map_boxes equal the functions."""
        s, t = _random_mesh(16, 20, (2, 2), seed=1), _random_mesh(16, 10, (2, 2), seed=2)
        pts = torch.tensor([[3.0, 4.0], [15.5, 9.25]], dtype=F64)
        boxes = torch.tensor([[1.0, 2.0, 13.0, 9.0]], dtype=F64)
        assert torch.equal(Warper().map_points(pts, s, t), map_points(pts, s, t))
        assert torch.equal(Warper().map_boxes(boxes, s, t, samples=8), map_boxes(boxes, s, t, samples=8))

    def test_bad_options(self):
        """Unknown mode or padding_mode raise ValueError naming them."""
        with pytest.raises(ValueError, match="mode must be 'bilinear' or 'nearest'"):
            Warper(mode="bicubic")
        with pytest.raises(ValueError, match="padding_mode must be"):
            Warper(padding_mode="wrap")

    def test_repr(self):
        """The repr shows the options."""
        assert "mode='nearest', padding_mode='zeros'" in repr(Warper("nearest", "zeros"))


# ---------------------------------------------------------------------- map_points
class TestMapPoints:
    def test_rigid_scaling(self):
        """Between rigid meshes a point scales by (w'/w, h'/h), inside and on the border."""
        s, t = Mesh.rigid(10, 20, grid=(2, 4)), Mesh.rigid(30, 5, grid=(2, 4))
        pts = torch.tensor([[0.0, 0.0], [3.3, 7.1], [20.0, 10.0], [12.5, 5.0]])
        torch.testing.assert_close(map_points(pts, s, t), pts * torch.tensor([0.25, 3.0]))

    def test_vertices_map_to_vertices(self):
        """Every source vertex, the outer ones included, maps onto its target vertex."""
        s = _random_mesh(16, 20, (3, 4), seed=1)
        t = _random_mesh(12, 9, (3, 4), seed=2, border=False)
        out = map_points(s.vertices.reshape(1, -1, 2), s, t)
        torch.testing.assert_close(out, t.vertices.reshape(1, -1, 2), rtol=0, atol=1e-9)

    @HYP
    @given(pair=_mesh_pairs(), seed=st.integers(0, 2**16))
    def test_round_trip(self, pair, seed):
        """Mapping points source -> target and back returns them, for all three situations."""
        source, target, _ = pair
        h, w = source.size
        gen = torch.Generator().manual_seed(seed)
        pts = torch.rand(1, 64, 2, generator=gen, dtype=F64) * torch.tensor([w, h], dtype=F64)
        fwd, valid = map_points(pts, source, target, return_valid=True)
        back, valid_back = map_points(fwd, target, source, return_valid=True)
        assert valid.float().mean() > 0.3
        assert bool(valid_back[valid].all())
        torch.testing.assert_close(back[valid], pts[valid], rtol=0, atol=1e-7)

    def test_outside_invalid_and_extrapolated(self):
        """A point outside a deformed source is invalid and mapped by its nearest quad's homography."""
        s = Mesh(Mesh.rigid(8, 8, (2, 2), dtype=F64).vertices + 4.0, (16, 16))  # covers [4, 12]^2
        s = s.deform(_random_motion_small(s))
        t = _random_mesh(10, 10, (2, 2), seed=3)
        pts = torch.tensor([[1.0, 1.0], [8.0, 8.0]], dtype=F64)
        out, valid = map_points(pts, s, t, return_valid=True)
        assert valid.tolist() == [False, True]
        torch.testing.assert_close(out[0], _apply_h(quad_homographies(s, t)[0, 0, 0], pts[0]))

    def test_batched_points(self):
        """(B, N, 2) points map item by item with batched meshes."""
        s = Mesh.cat([_random_mesh(16, 20, (2, 2), seed=1), Mesh.rigid(16, 20, (2, 2), dtype=F64)])
        t = Mesh.cat([_random_mesh(16, 10, (2, 2), seed=2), _random_mesh(16, 10, (2, 2), seed=3)])
        pts = torch.rand(2, 5, 2, generator=torch.Generator().manual_seed(SEED), dtype=F64) * 15
        out = map_points(pts, s, t)
        assert out.shape == (2, 5, 2)
        for b in range(2):
            torch.testing.assert_close(out[b], map_points(pts[b], s[b], t[b]))

    def test_unbatched_points_with_batched_meshes(self):
        """(N, 2) points with batch-2 meshes give (2, N, 2): no item is dropped."""
        s = Mesh.rigid(10, 10, grid=(2, 2)).expand(2)
        t = Mesh.cat(
            [
                Mesh.rigid(10, 5, grid=(2, 2)),
                Mesh.rigid(10, 5, grid=(2, 2)).deform(torch.full((1, 3, 3, 2), 0.3)),
            ]
        )
        out = map_points(torch.tensor([[4.0, 3.0]]), s, t)
        torch.testing.assert_close(out, torch.tensor([[[2.0, 3.0]], [[2.3, 3.3]]]))

    def test_differentiable(self):
        """Mapped points pass gradcheck w.r.t. both meshes' vertices (float64)."""
        s = _random_mesh(12, 14, (2, 2), seed=1)
        t = _random_mesh(12, 10, (2, 2), seed=2)
        pts = torch.tensor([[2.3, 3.1], [9.7, 4.4], [5.5, 10.2]], dtype=F64)
        sv, tv = s.vertices.clone().requires_grad_(), t.vertices.clone().requires_grad_()
        assert torch.autograd.gradcheck(
            lambda a, b: map_points(pts, Mesh(a, (12, 14)), Mesh(b, (12, 10))), (sv, tv)
        )

    @pytest.mark.parametrize("shape", [(5,), (5, 3), (1, 2, 5, 2)], ids=str)
    def test_bad_shape(self, shape):
        """Points that are not (N, 2) or (B, N, 2) raise ShapeError naming points."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(ShapeError, match="points must have shape"):
            map_points(torch.zeros(shape), m, m)

    def test_non_finite(self):
        """NaN points raise ValueError naming points."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(ValueError, match="points contains NaN"):
            map_points(torch.tensor([[float("nan"), 1.0]]), m, m)

    def test_not_tensor(self):
        """A list of points raises TypeError naming points."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(TypeError, match=r"points must be a torch\.Tensor"):
            map_points([[1.0, 2.0]], m, m)  # type: ignore[arg-type]

    def test_grid_mismatch(self):
        """Meshes with different grids raise ShapeError."""
        with pytest.raises(ShapeError, match="same grid"):
            map_points(torch.zeros(1, 2), Mesh.rigid(8, 8, grid=2), Mesh.rigid(8, 8, grid=3))


def _random_motion_small(mesh: Mesh) -> torch.Tensor:
    gen = torch.Generator().manual_seed(SEED)
    return (torch.rand(1, 3, 3, 2, generator=gen, dtype=mesh.dtype) * 2 - 1) * 0.5


# ---------------------------------------------------------------------- map_boxes
def _dense_box_map(boxes: torch.Tensor, source: Mesh, target: Mesh, n: int = 2000) -> torch.Tensor:
    """Brute force: the bounding box of ``n`` mapped points per side of each (N, 4) box."""
    t = torch.linspace(0, 1, n, dtype=F64)
    out = []
    for x1, y1, x2, y2 in boxes.tolist():
        xs, ys = x1 + t * (x2 - x1), y1 + t * (y2 - y1)
        sides = [
            torch.stack([xs, torch.full_like(xs, y1)], -1),
            torch.stack([xs, torch.full_like(xs, y2)], -1),
            torch.stack([torch.full_like(ys, x1), ys], -1),
            torch.stack([torch.full_like(ys, x2), ys], -1),
        ]
        q = map_points(torch.cat(sides), source, target)
        out.append(torch.cat([q.amin(0), q.amax(0)]))
    return torch.stack(out)


_BOXES = torch.tensor([[5.0, 4.0, 33.0, 27.0], [12.3, 17.1, 50.2, 38.9], [40.0, 1.0, 58.5, 12.5]], dtype=F64)


class TestMapBoxes:
    def test_rigid_scaling_exact(self):
        """Between rigid meshes a box scales exactly by (w'/w, h'/h)."""
        s, t = Mesh.rigid(40, 60, grid=(4, 4)), Mesh.rigid(40, 30, grid=(4, 4))
        out = map_boxes(_BOXES.float(), s, t)
        torch.testing.assert_close(
            out, _BOXES.float() * torch.tensor([0.5, 1.0, 0.5, 1.0]), rtol=0, atol=1e-5
        )

    def test_rigid_source_deformed_target_matches_dense(self):
        """Rigid source, deformed target: the box bounds the mapped boundary (vs 2000 points per side)."""
        s = Mesh.rigid(40, 60, grid=(4, 4), dtype=F64)
        t = _random_mesh(40, 30, (4, 4), amp=0.2, seed=1)
        out = map_boxes(_BOXES, s, t, clip=False)
        torch.testing.assert_close(out, _dense_box_map(_BOXES, s, t), rtol=0, atol=0.02)

    def test_deformed_source_matches_dense(self):
        """Deformed source: with enough samples per side the box bounds the dense mapped boundary."""
        s = _random_mesh(40, 60, (4, 4), amp=0.2, seed=2)
        t = Mesh.rigid(40, 90, grid=(4, 4), dtype=F64)
        dense = _dense_box_map(_BOXES, s, t)
        torch.testing.assert_close(map_boxes(_BOXES, s, t, clip=False, samples=512), dense, rtol=0, atol=0.02)
        torch.testing.assert_close(map_boxes(_BOXES, s, t, clip=False), dense, rtol=0, atol=0.25)

    def test_clip(self):
        """clip=True limits boxes to [0, w'] x [0, h']; clip=False keeps the overhang."""
        s, t = Mesh.rigid(20, 20, grid=2), Mesh.rigid(20, 10, grid=2)
        box = torch.tensor([[-4.0, 2.0, 30.0, 25.0]])
        assert map_boxes(box, s, t, clip=False).tolist() == [[-2.0, 2.0, 15.0, 25.0]]
        assert map_boxes(box, s, t).tolist() == [[0.0, 2.0, 10.0, 20.0]]

    def test_vanished(self):
        """Boxes mapped entirely outside the target image come back with zero width."""
        s, t = Mesh.rigid(20, 20, grid=2), Mesh.rigid(20, 10, grid=2)
        boxes = torch.tensor([[-30.0, 2.0, -10.0, 8.0], [25.0, 2.0, 40.0, 8.0]])
        out = map_boxes(boxes, s, t)
        assert (out[:, 2] - out[:, 0]).tolist() == [0.0, 0.0]
        assert out[:, 0].tolist() == [0.0, 10.0]

    def test_shapes(self):
        """(N, 4) and (B, N, 4) boxes keep their shape; (N, 4) with batch-2 meshes gives (2, N, 4)."""
        s, t = Mesh.rigid(20, 20, grid=2), _random_mesh(20, 10, (2, 2), seed=1, dtype=torch.float32)
        boxes = torch.tensor([[1.0, 2.0, 8.0, 9.0], [3.0, 3.0, 19.0, 15.0]])
        assert map_boxes(boxes, s, t).shape == (2, 4)
        assert map_boxes(boxes[None].expand(3, -1, -1), s, t).shape == (3, 2, 4)
        out = map_boxes(boxes, s, t.expand(2))
        assert out.shape == (2, 2, 4)
        torch.testing.assert_close(out[1], map_boxes(boxes, s, t))
        assert map_boxes(torch.zeros(0, 4), s, t).shape == (0, 4)

    def test_differentiable(self):
        """The mapped boxes carry gradients to the target vertices."""
        tv = _random_mesh(20, 10, (2, 2), seed=1).vertices.clone().requires_grad_()
        out = map_boxes(
            torch.tensor([[1.0, 2.0, 8.0, 9.0]], dtype=F64),
            Mesh.rigid(20, 20, (2, 2), dtype=F64),
            Mesh(tv, (20, 10)),
        )
        out.sum().backward()
        assert tv.grad is not None
        assert float(tv.grad.abs().sum()) > 0

    @pytest.mark.parametrize("shape", [(4,), (2, 3), (1, 2, 2, 4)], ids=str)
    def test_bad_shape(self, shape):
        """Boxes that are not (N, 4) or (B, N, 4) raise ShapeError naming boxes."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(ShapeError, match="boxes must have shape"):
            map_boxes(torch.zeros(shape), m, m)

    def test_bad_samples(self):
        """samples < 1 raises ValueError naming samples."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(ValueError, match="samples must be >= 1"):
            map_boxes(torch.zeros(1, 4), m, m, samples=0)

    def test_non_finite(self):
        """Infinite box coordinates raise ValueError naming boxes."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(ValueError, match="boxes contains NaN or inf"):
            map_boxes(torch.tensor([[0.0, 0.0, float("inf"), 1.0]]), m, m)

    def test_not_tensor(self):
        """A list of boxes raises TypeError naming boxes."""
        m = Mesh.rigid(8, 8, grid=2)
        with pytest.raises(TypeError, match=r"boxes must be a torch\.Tensor"):
            map_boxes([[0.0, 0.0, 1.0, 1.0]], m, m)  # type: ignore[arg-type]
