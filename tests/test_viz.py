"""Tests for objectir.viz: drawing meshes and boxes, side-by-side panels, saving images."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from objectir._checks import ShapeError
from objectir.mesh import Mesh
from objectir.viz import draw_boxes, draw_mesh, save_image, side_by_side

SEED = 0
RED = (1.0, 0.2, 0.2)


def _lines(h: int, w: int, rows: list[int], cols: list[int]) -> torch.Tensor:
    """(h, w) bool mask with the given full rows and columns set."""
    m = torch.zeros(h, w, dtype=torch.bool)
    m[rows] = True
    m[:, cols] = True
    return m


def _outline(h: int, w: int, r0: int, r1: int, c0: int, c1: int) -> torch.Tensor:
    """(h, w) bool mask of the one-pixel outline of rows r0..r1, columns c0..c1 (inclusive)."""
    m = torch.zeros(h, w, dtype=torch.bool)
    m[r0, c0 : c1 + 1] = m[r1, c0 : c1 + 1] = True
    m[r0 : r1 + 1, c0] = m[r0 : r1 + 1, c1] = True
    return m


class TestDrawMesh:
    def test_rigid_lines(self):
        """A rigid 2 x 2 mesh on a black 9 x 9 image colours the centre and border rows/columns only."""
        out = draw_mesh(torch.zeros(3, 9, 9), Mesh.rigid(9, 9, grid=2), vertices=False)
        expected = _lines(9, 9, [0, 4, 8], [0, 4, 8])
        assert torch.equal(out[0] > 0, expected)
        torch.testing.assert_close(
            out[:, expected], torch.tensor(RED).view(3, 1).expand(3, int(expected.sum()))
        )

    def test_vertices(self):
        """vertices=True adds a 3 x 3 square (thickness 1) around each vertex's pixel."""
        out = draw_mesh(torch.zeros(3, 9, 9), Mesh.rigid(9, 9, grid=2))
        drawn = out[0] > 0
        assert drawn[3:6, 3:6].all()  # around the centre vertex (4.5, 4.5) -> pixel (4, 4)
        assert drawn[:2, :2].all()  # the corner vertex (0, 0), clipped to the image
        assert not drawn[2, 2] and not drawn[6, 2] and not drawn[2, 6]

    def test_thickness_odd(self):
        """thickness=3 widens each line by one pixel on both sides."""
        out = draw_mesh(torch.zeros(1, 15, 15), Mesh.rigid(15, 15, grid=2), thickness=3, vertices=False)
        expected = _lines(15, 15, [0, 1, 6, 7, 8, 13, 14], [0, 1, 6, 7, 8, 13, 14])
        assert torch.equal(out[0] > 0, expected)

    def test_thickness_even(self):
        """thickness=2 widens each line to the right and down."""
        out = draw_mesh(torch.zeros(1, 15, 15), Mesh.rigid(15, 15, grid=2), thickness=2, vertices=False)
        expected = _lines(15, 15, [0, 1, 7, 8, 14], [0, 1, 7, 8, 14])
        assert torch.equal(out[0] > 0, expected)

    def test_deformed_edges_pass_through_vertices(self):
        """On a deformed mesh each vertex pixel is drawn, and each edge midpoint's pixel or a neighbour."""
        m = Mesh.rigid(40, 50, grid=(4, 5), dtype=torch.float64)
        gen = torch.Generator().manual_seed(SEED)
        m = m.deform((torch.rand(1, 5, 6, 2, generator=gen, dtype=torch.float64) - 0.5) * 4)
        v = m.vertices[0].clamp(min=0)
        v = torch.minimum(v, torch.tensor([49.99, 39.99], dtype=torch.float64))
        m = Mesh(v[None], (40, 50))
        drawn = draw_mesh(torch.zeros(1, 40, 50), m, vertices=False)[0] > 0
        mids = torch.cat([((v[:, 1:] + v[:, :-1]) / 2).reshape(-1, 2), ((v[1:] + v[:-1]) / 2).reshape(-1, 2)])
        for x, y in v.reshape(-1, 2).floor().long().tolist():
            assert drawn[y, x], (x, y)
        for x, y in mids.floor().long().tolist():
            assert drawn[max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2].any(), (x, y)
        assert drawn.float().mean() < 0.3

    def test_diagonal_edge(self):
        """A 45-degree edge colours exactly the diagonal pixels; a steep one leaves no row empty."""
        diag = Mesh(torch.tensor([[[[0.5, 0.5], [9.5, 9.5]], [[0.5, 0.5], [9.5, 9.5]]]]), (10, 10))
        drawn = draw_mesh(torch.zeros(1, 10, 10), diag, vertices=False)[0] > 0
        assert torch.equal(drawn, torch.eye(10, dtype=torch.bool))
        steep = Mesh(torch.tensor([[[[0.5, 0.5], [3.5, 19.5]], [[0.5, 0.5], [3.5, 19.5]]]]), (20, 10))
        drawn = draw_mesh(torch.zeros(1, 20, 10), steep, vertices=False)[0] > 0
        assert drawn.any(dim=1).all()
        assert drawn.sum() <= 20 + 4

    def test_grey_uses_mean_colour(self):
        """A grey image is drawn with the colour's mean."""
        out = draw_mesh(torch.zeros(1, 9, 9), Mesh.rigid(9, 9, grid=2), vertices=False)
        assert out[0, 4, 1].item() == pytest.approx(sum(RED) / 3)

    def test_rgba_alpha_one(self):
        """An RGBA image gets the colour and alpha 1 on the lines, its own alpha elsewhere."""
        img = torch.zeros(4, 9, 9)
        img[3] = 0.5
        out = draw_mesh(img, Mesh.rigid(9, 9, grid=2), color=(0.0, 0.0, 1.0), vertices=False)
        assert out[:, 4, 1].tolist() == [0.0, 0.0, 1.0, 1.0]
        assert out[:, 2, 2].tolist() == [0.0, 0.0, 0.0, 0.5]

    def test_input_not_modified(self):
        """The input image is left untouched and a new tensor is returned."""
        img = torch.rand(3, 12, 16, generator=torch.Generator().manual_seed(SEED))
        before = img.clone()
        out = draw_mesh(img, Mesh.rigid(12, 16, grid=3))
        assert torch.equal(img, before)
        assert out.data_ptr() != img.data_ptr()
        assert not torch.equal(out, img)

    @pytest.mark.parametrize("shape", [(3, 12, 16), (2, 3, 12, 16), (1, 12, 16), (2, 4, 12, 16)], ids=str)
    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_shape_dtype_preserved(self, shape, dtype):
        """(C, H, W) and (B, C, H, W) images come back in their shape and dtype."""
        out = draw_mesh(torch.rand(shape, dtype=dtype), Mesh.rigid(12, 16, grid=(2, 4)))
        assert out.shape == shape
        assert out.dtype == dtype

    def test_batched_meshes(self):
        """Each image of a batch gets its own mesh; a batch-1 mesh is shared."""
        img = torch.zeros(2, 3, 12, 12)
        a = Mesh.rigid(12, 12, grid=2)
        b = a.deform(torch.full((1, 3, 3, 2), 2.0))
        both = draw_mesh(img, Mesh.cat([a, b]))
        assert torch.equal(both[0], draw_mesh(img[0], a))
        assert torch.equal(both[1], draw_mesh(img[1], b))
        assert not torch.equal(both[0], both[1])
        shared = draw_mesh(img, a)
        assert torch.equal(shared[0], shared[1])

    def test_size_mismatch(self):
        """A mesh on another image size raises ShapeError suggesting scale_to."""
        with pytest.raises(ShapeError, match=r"mesh lives on .* \(8, 8\).*scale_to\(9, 9\)"):
            draw_mesh(torch.zeros(3, 9, 9), Mesh.rigid(8, 8, grid=2))

    def test_batch_mismatch(self):
        """A mesh batch other than 1 or the image's raises ShapeError."""
        with pytest.raises(ShapeError, match="mesh has batch 2, image has 3"):
            draw_mesh(torch.zeros(3, 3, 8, 8), Mesh.rigid(8, 8, grid=2, batch=2))

    @pytest.mark.parametrize("shape", [(8, 8), (1, 1, 3, 8, 8)], ids=str)
    def test_bad_ndim(self, shape):
        """An image that is neither (C, H, W) nor (B, C, H, W) raises ShapeError naming image."""
        with pytest.raises(ShapeError, match=r"image must have shape \(C, H, W\) or \(B, C, H, W\)"):
            draw_mesh(torch.zeros(shape), Mesh.rigid(8, 8, grid=2))

    def test_bad_channels(self):
        """A 2-channel image raises ShapeError naming the channels."""
        with pytest.raises(ShapeError, match="image must have 1, 3 or 4 channels"):
            draw_mesh(torch.zeros(2, 8, 8), Mesh.rigid(8, 8, grid=2))

    def test_integer_image(self):
        """A uint8 image raises TypeError: nothing is rescaled silently."""
        with pytest.raises(TypeError, match="image must be a floating tensor"):
            draw_mesh(torch.zeros(3, 8, 8, dtype=torch.uint8), Mesh.rigid(8, 8, grid=2))

    def test_not_a_mesh(self):
        """Raw vertices instead of a Mesh raise TypeError naming mesh."""
        with pytest.raises(TypeError, match=r"mesh must be an objectir\.Mesh"):
            draw_mesh(torch.zeros(3, 8, 8), Mesh.rigid(8, 8, grid=2).vertices)  # type: ignore[arg-type]

    @pytest.mark.parametrize("color", [(1.0, 0.0), (1.0, 0.0, 2.0), (0.5, 0.5, 0.5, 1.0)], ids=str)
    def test_bad_color(self, color):
        """A colour that is not 3 numbers in [0, 1] raises ValueError naming color."""
        with pytest.raises(ValueError, match=r"color must be 3 numbers \(r, g, b\) in \[0, 1\]"):
            draw_mesh(torch.zeros(3, 8, 8), Mesh.rigid(8, 8, grid=2), color=color)

    @pytest.mark.parametrize("thickness", [0, -1, 1.5, True])
    def test_bad_thickness(self, thickness):
        """A thickness that is not an int >= 1 raises ValueError naming thickness."""
        with pytest.raises(ValueError, match="thickness must be an int >= 1"):
            draw_mesh(torch.zeros(3, 8, 8), Mesh.rigid(8, 8, grid=2), thickness=thickness)


class TestDrawBoxes:
    def test_outline(self):
        """A box colours exactly the pixels containing its edges, not its inside."""
        out = draw_boxes(torch.zeros(1, 12, 12), torch.tensor([[2.0, 3.0, 7.0, 8.0]]), thickness=1)
        assert torch.equal(out[0] > 0, _outline(12, 12, 3, 8, 2, 7))

    def test_fractional_box(self):
        """Fractional coordinates colour the pixels that contain the edges."""
        out = draw_boxes(torch.zeros(1, 12, 12), torch.tensor([[2.6, 3.2, 7.9, 8.5]]), thickness=1)
        assert torch.equal(out[0] > 0, _outline(12, 12, 3, 8, 2, 7))

    def test_default_thickness_two(self):
        """The default thickness 2 grows the outline right and down."""
        out = draw_boxes(torch.zeros(1, 12, 12), torch.tensor([[2.0, 3.0, 7.0, 8.0]]))
        expected = _outline(12, 12, 3, 8, 2, 7)
        expected[1:] |= expected[:-1].clone()
        expected[:, 1:] |= expected[:, :-1].clone()
        assert torch.equal(out[0] > 0, expected)

    def test_image_border(self):
        """A box on the image border is drawn on the outermost pixels."""
        out = draw_boxes(torch.zeros(3, 10, 14), torch.tensor([[0.0, 0.0, 14.0, 10.0]]), thickness=1)
        assert torch.equal(out[1] > 0, _outline(10, 14, 0, 9, 0, 13))

    def test_colour(self):
        """Outline pixels take the colour; the rest keep the image's values."""
        img = torch.full((3, 10, 10), 0.5)
        out = draw_boxes(img, torch.tensor([[1.0, 1.0, 5.0, 5.0]]), color=(0.0, 1.0, 0.25), thickness=1)
        assert out[:, 1, 3].tolist() == [0.0, 1.0, 0.25]
        assert out[:, 3, 3].tolist() == [0.5, 0.5, 0.5]

    def test_outside_parts_dropped(self):
        """Parts of a box outside the image are not drawn; a box entirely outside changes nothing."""
        img = torch.zeros(1, 10, 10)
        out = draw_boxes(img, torch.tensor([[5.0, 5.0, 20.0, 20.0], [-9.0, -9.0, -2.0, -1.0]]), thickness=1)
        expected = torch.zeros(10, 10, dtype=torch.bool)
        expected[5, 5:] = expected[5:, 5] = True
        assert torch.equal(out[0] > 0, expected)

    def test_batched_boxes(self):
        """(B, N, 4) boxes go to their own image; (N, 4) boxes are shared."""
        img = torch.zeros(2, 1, 10, 10)
        boxes = torch.tensor([[[1.0, 1.0, 4.0, 4.0]], [[5.0, 5.0, 8.0, 8.0]]])
        out = draw_boxes(img, boxes, thickness=1)
        assert torch.equal(out[0, 0] > 0, _outline(10, 10, 1, 4, 1, 4))
        assert torch.equal(out[1, 0] > 0, _outline(10, 10, 5, 8, 5, 8))
        shared = draw_boxes(img, boxes[0], thickness=1)
        assert torch.equal(shared[0], shared[1])

    def test_no_boxes(self):
        """No boxes returns an unchanged copy."""
        img = torch.rand(3, 6, 6)
        out = draw_boxes(img, torch.zeros(0, 4))
        assert torch.equal(out, img)
        assert out.data_ptr() != img.data_ptr()

    def test_input_not_modified(self):
        """The input image is left untouched."""
        img = torch.rand(2, 3, 10, 10, generator=torch.Generator().manual_seed(SEED))
        before = img.clone()
        out = draw_boxes(img, torch.tensor([[1.0, 1.0, 8.0, 8.0]]))
        assert torch.equal(img, before)
        assert out.shape == img.shape

    @pytest.mark.parametrize("shape", [(4,), (2, 3), (3, 1, 4)], ids=str)
    def test_bad_shape(self, shape):
        """Boxes that are not (N, 4) or (B, N, 4) for the image raise ShapeError naming boxes."""
        with pytest.raises(ShapeError, match="boxes must have shape"):
            draw_boxes(torch.zeros(2, 3, 8, 8), torch.zeros(shape))

    def test_non_finite(self):
        """NaN boxes raise ValueError naming boxes."""
        with pytest.raises(ValueError, match="boxes contains NaN"):
            draw_boxes(torch.zeros(3, 8, 8), torch.tensor([[0.0, float("nan"), 2.0, 2.0]]))

    def test_not_tensor(self):
        """A list of boxes raises TypeError naming boxes."""
        with pytest.raises(TypeError, match=r"boxes must be a torch\.Tensor"):
            draw_boxes(torch.zeros(3, 8, 8), [[0.0, 0.0, 2.0, 2.0]])  # type: ignore[arg-type]


class TestSideBySide:
    def test_widths_add_up(self):
        """The output width is the sum of the widths plus pad between neighbours."""
        imgs = [torch.zeros(3, 10, 5), torch.zeros(3, 10, 7), torch.zeros(3, 10, 2)]
        out = side_by_side(imgs, pad=4, background=0.75)
        assert out.shape == (3, 10, 5 + 7 + 2 + 2 * 4)
        assert (out[:, :, 5:9] == 0.75).all() and (out[:, :, 16:20] == 0.75).all()
        assert (out[:, :, :5] == 0).all() and (out[:, :, 9:16] == 0).all() and (out[:, :, 20:] == 0).all()

    def test_centred_on_tallest(self):
        """Without height, shorter panels are centred vertically on background."""
        a = torch.rand(3, 10, 4, generator=torch.Generator().manual_seed(SEED))
        b = torch.rand(3, 6, 3, generator=torch.Generator().manual_seed(1))
        out = side_by_side([a, b], pad=1, background=1.0)
        assert out.shape == (3, 10, 8)
        assert torch.equal(out[:, :, :4], a)
        assert torch.equal(out[:, 2:8, 5:], b)
        assert (out[:, :2, 5:] == 1).all() and (out[:, 8:, 5:] == 1).all()

    def test_height_resizes_keeping_aspect(self):
        """With height, each panel is resized to it with its aspect ratio kept."""
        imgs = [torch.full((1, 10, 20), 0.3), torch.full((1, 40, 10), 0.6)]
        out = side_by_side(imgs, pad=2, height=20)
        assert out.shape == (1, 20, 40 + 2 + 5)
        torch.testing.assert_close(out[:, :, :40], torch.full((1, 20, 40), 0.3))
        torch.testing.assert_close(out[:, :, 42:], torch.full((1, 20, 5), 0.6))

    def test_channels_promoted(self):
        """A grey panel next to RGB is repeated to RGB; RGB next to RGBA gets alpha 1."""
        grey = torch.full((1, 4, 4), 0.2)
        out = side_by_side([grey, torch.zeros(3, 4, 4)], pad=0)
        assert out.shape == (3, 4, 8)
        assert (out[:, :, :4] == 0.2).all()
        out4 = side_by_side([torch.zeros(3, 4, 4), torch.zeros(4, 4, 4)], pad=0)
        assert out4.shape == (4, 4, 8)
        assert (out4[3, :, :4] == 1).all() and (out4[3, :, 4:] == 0).all()

    def test_batched(self):
        """(B, C, H, W) panels with the same B give a (B, C, H, W') figure."""
        out = side_by_side([torch.zeros(2, 3, 5, 4), torch.ones(2, 3, 5, 6)], pad=3)
        assert out.shape == (2, 3, 5, 13)

    def test_single_panel(self):
        """A single panel comes back as it is (no padding)."""
        img = torch.rand(3, 5, 7)
        assert torch.equal(side_by_side([img]), img)

    def test_inputs_not_modified(self):
        """The panels are left untouched."""
        imgs = [torch.rand(3, 5, 7), torch.rand(1, 9, 7)]
        before = [i.clone() for i in imgs]
        side_by_side(imgs, height=6)
        assert all(torch.equal(a, b) for a, b in zip(imgs, before, strict=True))

    def test_empty(self):
        """An empty list raises ShapeError."""
        with pytest.raises(ShapeError, match="images must be a non-empty list"):
            side_by_side([])

    def test_mixed_layouts(self):
        """Mixing (C, H, W) and (B, C, H, W) panels raises ShapeError naming the panel."""
        with pytest.raises(ShapeError, match=r"images\[1\] has shape \(1, 3, 4, 4\)"):
            side_by_side([torch.zeros(3, 4, 4), torch.zeros(1, 3, 4, 4)])

    def test_mixed_dtypes(self):
        """Panels of different dtypes raise TypeError naming the panel."""
        with pytest.raises(TypeError, match=r"images\[1\] is torch.float64"):
            side_by_side([torch.zeros(3, 4, 4), torch.zeros(3, 4, 4, dtype=torch.float64)])

    def test_bad_panel_channels(self):
        """A panel with 2 channels raises ShapeError naming it."""
        with pytest.raises(ShapeError, match=r"images\[0\] must have 1, 3 or 4 channels"):
            side_by_side([torch.zeros(2, 4, 4)])

    @pytest.mark.parametrize(
        ("kwargs", "match"),
        [
            ({"pad": -1}, "pad must be"),
            ({"height": 0}, "height must be"),
            ({"background": 2.0}, "background must be"),
        ],
        ids=str,
    )
    def test_bad_options(self, kwargs, match):
        """Bad pad, height or background raise ValueError naming them."""
        with pytest.raises(ValueError, match=match):
            side_by_side([torch.zeros(3, 4, 4)], **kwargs)


class TestSaveImage:
    @pytest.mark.parametrize(("channels", "mode"), [(1, "L"), (3, "RGB"), (4, "RGBA")])
    def test_png_round_trip(self, tmp_path, channels, mode):
        """A PNG holds round(255 * x) in the PIL mode of the channel count."""
        img = torch.rand(channels, 7, 9, generator=torch.Generator().manual_seed(SEED))
        path = tmp_path / "out.png"
        save_image(img, path)
        with Image.open(path) as im:
            assert im.mode == mode
            arr = np.asarray(im)
        expected = (img * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()
        np.testing.assert_array_equal(arr.reshape(expected.shape), expected)

    def test_batch_axis_and_str_path(self, tmp_path):
        """A (1, C, H, W) tensor and a str path are accepted."""
        path = str(tmp_path / "out.png")
        save_image(torch.zeros(1, 3, 4, 5), path)
        with Image.open(path) as im:
            assert im.size == (5, 4)

    def test_jpeg(self, tmp_path):
        """A JPEG is written as RGB, close to the input."""
        img = torch.full((3, 16, 16), 0.5)
        save_image(img, tmp_path / "out.JPG")
        with Image.open(tmp_path / "out.JPG") as im:
            assert im.format == "JPEG"
            assert np.abs(np.asarray(im).astype(float) - 127.5).max() <= 2

    def test_rounding_tolerance(self, tmp_path):
        """Float noise just outside [0, 1] is clipped, not refused."""
        save_image(torch.full((1, 2, 2), 1 + 1e-6), tmp_path / "out.png")
        with Image.open(tmp_path / "out.png") as im:
            assert np.asarray(im).max() == 255

    def test_out_of_range(self, tmp_path):
        """Values outside [0, 1] raise ValueError suggesting clamp."""
        with pytest.raises(ValueError, match=r"tensor must hold values in \[0, 1\].*clamp"):
            save_image(torch.full((3, 2, 2), 255.0), tmp_path / "out.png")

    def test_batch_of_two(self, tmp_path):
        """A batch of two images raises ShapeError."""
        with pytest.raises(ShapeError, match="tensor must be one image"):
            save_image(torch.zeros(2, 3, 4, 4), tmp_path / "out.png")

    def test_bad_suffix(self, tmp_path):
        """A suffix other than .png/.jpg/.jpeg raises ValueError naming path."""
        with pytest.raises(ValueError, match=r"path must end in \.png, \.jpg or \.jpeg"):
            save_image(torch.zeros(3, 4, 4), tmp_path / "out.bmp")

    def test_rgba_jpeg(self, tmp_path):
        """RGBA to JPEG raises ValueError about the alpha channel."""
        with pytest.raises(ValueError, match="JPEG has no alpha channel"):
            save_image(torch.zeros(4, 4, 4), tmp_path / "out.jpg")

    def test_integer_tensor(self, tmp_path):
        """A uint8 tensor raises TypeError naming tensor."""
        with pytest.raises(TypeError, match="tensor must be a floating tensor"):
            save_image(torch.zeros(3, 4, 4, dtype=torch.uint8), tmp_path / "out.png")
