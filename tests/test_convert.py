"""Tests for objectir._convert: the numpy / PIL / torch boundary."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from objectir._checks import ShapeError, all_finite
from objectir._convert import ImageSpec, from_tensor, to_tensor

RNG_SEED = 0


def _uint8(shape: tuple[int, ...]) -> np.ndarray:
    return np.random.default_rng(RNG_SEED).integers(0, 256, size=shape, dtype=np.uint8)


def _unit(shape: tuple[int, ...], dtype: type) -> np.ndarray:
    return np.random.default_rng(RNG_SEED).random(shape).astype(dtype)


class TestToTensorNumpy:
    @pytest.mark.parametrize(
        ("shape", "expected"),
        [
            ((5, 7), (1, 1, 5, 7)),
            ((5, 7, 1), (1, 1, 5, 7)),
            ((5, 7, 3), (1, 3, 5, 7)),
            ((5, 7, 4), (1, 4, 5, 7)),
        ],
    )
    def test_shapes(self, shape, expected):
        """(H, W) and (H, W, C) arrays become (1, C, H, W) tensors."""
        t, spec = to_tensor(_uint8(shape))
        assert t.shape == expected
        assert spec.layout == ("HW" if len(shape) == 2 else "HWC")
        assert spec.channels == expected[1]

    def test_uint8_scaled_by_255(self):
        """uint8 values v become float32 v / 255, channels moved to axis 1."""
        img = _uint8((4, 6, 3))
        t, spec = to_tensor(img)
        assert t.dtype == torch.float32
        expected = torch.from_numpy(img.astype(np.float32) / 255).permute(2, 0, 1)[None]
        torch.testing.assert_close(t, expected, rtol=0, atol=1e-7)
        assert spec == ImageSpec("numpy", np.dtype(np.uint8), "HWC", 3)

    @pytest.mark.parametrize(
        ("dtype", "torch_dtype"),
        [(np.float16, torch.float32), (np.float32, torch.float32), (np.float64, torch.float64)],
    )
    def test_float_dtypes(self, dtype, torch_dtype):
        """float16/32 arrays give float32 tensors, float64 gives float64; values are not rescaled."""
        img = _unit((4, 6, 3), dtype)
        t, spec = to_tensor(img)
        assert t.dtype == torch_dtype
        np.testing.assert_array_equal(t[0].permute(1, 2, 0).numpy(), img.astype(t.numpy().dtype))
        assert spec.dtype == np.dtype(dtype)

    def test_copies_input(self):
        """The tensor does not share memory with the caller's array (in-place ops cannot leak)."""
        img = _unit((4, 6), np.float32)
        t, _ = to_tensor(img)
        t.mul_(0)
        assert img.max() > 0

    def test_readonly_and_strided_arrays(self):
        """Read-only, non-contiguous and reversed arrays convert like their contiguous copies."""
        base = _uint8((6, 8, 3))
        ro = base.copy()
        ro.flags.writeable = False
        for img in (ro, base[::-1, ::2], np.asfortranarray(base)):
            t, _ = to_tensor(img)
            torch.testing.assert_close(t, to_tensor(np.ascontiguousarray(img))[0], rtol=0, atol=0)

    def test_big_endian_float(self):
        """A big-endian float32 array is read correctly and comes back as native float32."""
        img = _unit((3, 4), np.float32)
        t, spec = to_tensor(img.astype(">f4"))
        assert spec.dtype == np.dtype(np.float32)
        np.testing.assert_array_equal(from_tensor(t, spec), img)

    def test_boundary_values_accepted(self):
        """Float values exactly 0 and 1 are accepted."""
        img = np.array([[0.0, 1.0], [1.0, 0.0]])
        t, _ = to_tensor(img)
        assert float(t.min()) == 0.0 and float(t.max()) == 1.0


class TestToTensorPIL:
    @pytest.mark.parametrize(
        ("mode", "channels", "out_mode"),
        [
            ("L", 1, "L"),
            ("RGB", 3, "RGB"),
            ("RGBA", 4, "RGBA"),
            ("LA", 4, "LA"),
            ("P", 3, "RGB"),
            ("PA", 4, "RGBA"),
        ],
    )
    def test_modes(self, mode, channels, out_mode):
        """Each supported PIL mode gives the documented channel count and output mode."""
        pil = Image.fromarray(_uint8((5, 7, 3))).convert(mode)
        t, spec = to_tensor(pil)
        assert t.shape == (1, channels, 5, 7)
        assert t.dtype == torch.float32
        assert spec.kind == "pil" and spec.mode == out_mode and spec.dtype == np.dtype(np.uint8)

    def test_rgb_values(self):
        """An RGB image's pixels equal the uint8 array's pixels / 255."""
        img = _uint8((5, 7, 3))
        t, _ = to_tensor(Image.fromarray(img))
        torch.testing.assert_close(t, to_tensor(img)[0], rtol=0, atol=0)

    def test_la_grey_copied_to_rgb(self):
        """An LA image becomes RGBA with its grey level in R, G and B and its alpha in A."""
        grey, alpha = _uint8((4, 5)), _uint8((4, 5))[::-1].copy()
        pil = Image.merge("LA", (Image.fromarray(grey), Image.fromarray(alpha)))
        t, _ = to_tensor(pil)
        for ch in range(3):
            np.testing.assert_array_equal(np.round(t[0, ch].numpy() * 255).astype(np.uint8), grey)
        np.testing.assert_array_equal(np.round(t[0, 3].numpy() * 255).astype(np.uint8), alpha)

    def test_palette_with_transparency_is_rgba(self):
        """A P image with a transparent index is read as RGBA and comes back as RGBA."""
        pil = Image.fromarray(_uint8((4, 5, 3))).convert("P")
        pil.info["transparency"] = 0
        t, spec = to_tensor(pil)
        assert t.shape[1] == 4 and spec.mode == "RGBA"
        assert from_tensor(t, spec).mode == "RGBA"


class TestToTensorTorch:
    def test_bchw_float_no_copy(self):
        """A (B, C, H, W) float tensor is returned as the same object."""
        x = torch.rand(2, 3, 4, 5)
        t, spec = to_tensor(x)
        assert t is x
        assert spec == ImageSpec("torch", torch.float32, "BCHW", 3, device=torch.device("cpu"))

    def test_chw_float_view(self):
        """A (C, H, W) float tensor gains a batch axis as a view of the same storage."""
        x = torch.rand(3, 4, 5, dtype=torch.float64)
        t, spec = to_tensor(x)
        assert t.shape == (1, 3, 4, 5) and t.dtype == torch.float64
        assert t.data_ptr() == x.data_ptr()
        assert spec.layout == "CHW"

    @pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32, torch.float64])
    def test_float_dtype_kept(self, dtype):
        """Floating tensors keep their dtype."""
        x = torch.rand(1, 1, 3, 3).to(dtype)
        t, spec = to_tensor(x)
        assert t.dtype == dtype and spec.dtype == dtype

    def test_uint8_scaled(self):
        """A uint8 tensor becomes float32 / 255."""
        x = torch.from_numpy(_uint8((3, 4, 5)))
        t, spec = to_tensor(x)
        assert t.dtype == torch.float32 and spec.dtype == torch.uint8
        torch.testing.assert_close(t[0], x.float() / 255, rtol=0, atol=0)

    def test_keeps_autograd_graph(self):
        """A float tensor that requires grad keeps its graph through to_tensor and from_tensor."""
        x = torch.rand(1, 3, 4, 4, dtype=torch.float64, requires_grad=True)
        t, spec = to_tensor(x)
        from_tensor(t * 0.5, spec).sum().backward()
        assert x.grad is not None
        torch.testing.assert_close(x.grad, torch.full_like(x, 0.5))

    def test_device_kept(self, device):
        """The tensor stays on the input's device, the spec records it, and results return to it."""
        x = torch.rand(3, 4, 4, device=device)
        t, spec = to_tensor(x)
        assert t.device == x.device and spec.device == x.device
        assert from_tensor(t.cpu(), spec).device == x.device


class TestFromTensor:
    def test_numpy_new_size(self):
        """A result of a different (H, W) comes back in the caller's layout and dtype."""
        _, spec = to_tensor(_uint8((6, 8, 3)))
        out = from_tensor(torch.rand(1, 3, 6, 4), spec)
        assert out.shape == (6, 4, 3) and out.dtype == np.uint8
        _, spec = to_tensor(_unit((6, 8), np.float16))
        out = from_tensor(torch.rand(1, 1, 3, 8), spec)
        assert out.shape == (3, 8) and out.dtype == np.float16

    def test_pil_new_size(self):
        """A PIL result has the new size and the spec's mode."""
        for mode in ("L", "RGB", "RGBA", "LA"):
            pil = Image.fromarray(_uint8((6, 8, 3))).convert(mode)
            t, spec = to_tensor(pil)
            out = from_tensor(torch.rand(1, t.shape[1], 6, 4), spec)
            assert isinstance(out, Image.Image)
            assert out.mode == mode and out.size == (4, 6)

    def test_uint8_rounds_and_clips(self):
        """uint8 results are round(255 * x) with x clipped to [0, 1]."""
        _, spec = to_tensor(_uint8((2, 2)))
        t = torch.tensor([[[[-0.5, 0.2], [1.5, 0.5 / 255 + 1e-4]]]])
        np.testing.assert_array_equal(from_tensor(t, spec), np.array([[0, 51], [255, 1]], dtype=np.uint8))

    def test_float_clips(self):
        """Float results are clipped to [0, 1], for numpy and torch alike."""
        t = torch.tensor([[[[-0.1, 0.3], [1.2, 1.0]]]], dtype=torch.float64)
        expected = np.array([[0.0, 0.3], [1.0, 1.0]])
        _, spec = to_tensor(np.zeros((2, 2)))
        np.testing.assert_array_equal(from_tensor(t, spec), expected)
        _, spec = to_tensor(torch.zeros(1, 1, 2, 2, dtype=torch.float64))
        np.testing.assert_array_equal(from_tensor(t, spec).numpy(), expected[None, None])

    def test_torch_uint8_restored(self):
        """A uint8 torch input comes back as uint8 in its (C, H, W) layout."""
        _, spec = to_tensor(torch.zeros(3, 4, 4, dtype=torch.uint8))
        out = from_tensor(torch.full((1, 3, 2, 5), 0.5), spec)
        assert out.dtype == torch.uint8 and out.shape == (3, 2, 5)
        assert int(out[0, 0, 0]) == 128

    def test_half_precision_to_uint8(self):
        """A float16 result is converted to uint8 exactly like its float32 value."""
        _, spec = to_tensor(_uint8((2, 3)))
        t = torch.linspace(0, 1, 6).reshape(1, 1, 2, 3)
        np.testing.assert_array_equal(from_tensor(t.half(), spec), from_tensor(t.half().float(), spec))

    def test_batch_kept_for_bchw(self):
        """A (B, C, H, W) torch spec accepts and returns a whole batch."""
        _, spec = to_tensor(torch.rand(3, 1, 4, 4))
        assert from_tensor(torch.rand(3, 1, 2, 2), spec).shape == (3, 1, 2, 2)


class TestRoundTrip:
    @pytest.mark.parametrize("shape", [(5, 7), (5, 7, 1), (5, 7, 3), (5, 7, 4)])
    def test_numpy_uint8_exact(self, shape):
        """numpy uint8 images round-trip exactly, with dtype and layout."""
        img = _uint8(shape)
        out = from_tensor(*to_tensor(img))
        assert out.dtype == img.dtype and out.shape == img.shape
        np.testing.assert_array_equal(out, img)

    @pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
    @pytest.mark.parametrize("shape", [(5, 7), (5, 7, 3)])
    def test_numpy_float_exact(self, dtype, shape):
        """numpy float images round-trip exactly, with dtype and layout."""
        img = _unit(shape, dtype)
        out = from_tensor(*to_tensor(img))
        assert out.dtype == img.dtype and out.shape == img.shape
        np.testing.assert_array_equal(out, img)

    @pytest.mark.parametrize("mode", ["L", "RGB", "RGBA", "LA"])
    def test_pil_exact(self, mode):
        """PIL images in modes L, RGB, RGBA and LA round-trip exactly, with their mode."""
        pil = Image.fromarray(_uint8((5, 7, 4)), "RGBA") if mode == "RGBA" else None
        pil = pil or Image.fromarray(_uint8((5, 7, 3))).convert(mode)
        out = from_tensor(*to_tensor(pil))
        assert out.mode == pil.mode and out.size == pil.size
        np.testing.assert_array_equal(np.asarray(out), np.asarray(pil))

    def test_pil_palette_as_rgb(self):
        """A P image comes back as the RGB image its palette describes."""
        pil = Image.fromarray(_uint8((5, 7, 3))).convert("P")
        out = from_tensor(*to_tensor(pil))
        np.testing.assert_array_equal(np.asarray(out), np.asarray(pil.convert("RGB")))

    @pytest.mark.parametrize("shape", [(3, 5, 7), (2, 4, 5, 7)])
    @pytest.mark.parametrize("dtype", [torch.uint8, torch.float16, torch.float32, torch.float64])
    def test_torch_exact(self, shape, dtype):
        """torch images round-trip exactly, with dtype, layout and device."""
        x = torch.from_numpy(_uint8(shape))
        x = x if dtype == torch.uint8 else (x.to(torch.float64) / 255).to(dtype)
        out = from_tensor(*to_tensor(x))
        assert out.dtype == x.dtype and out.shape == x.shape and out.device == x.device
        torch.testing.assert_close(out, x, rtol=0, atol=0)

    @given(
        arrays(
            np.uint8,
            st.tuples(st.integers(2, 9), st.integers(2, 9), st.sampled_from([0, 1, 3, 4])).map(
                lambda s: s[:2] if s[2] == 0 else s
            ),
        )
    )
    @settings(max_examples=50, deadline=None)
    def test_uint8_roundtrip_property(self, img):
        """Any small uint8 image round-trips exactly through to_tensor and from_tensor."""
        t, spec = to_tensor(img)
        assert t.min() >= 0 and t.max() <= 1
        np.testing.assert_array_equal(from_tensor(t, spec), img)


class TestSixteenBit:
    @pytest.mark.parametrize("shape", [(5, 7), (5, 7, 3), (5, 7, 4)])
    def test_float32_from_16bit_round_trips_exactly(self, shape):
        """16-bit data scaled to float32 (k / 65535, as objectir's file reader gives it) survives the
        boundary: round(65535 x) of the result gives back every 16-bit value."""
        u = np.random.default_rng(RNG_SEED).integers(0, 65536, size=shape, dtype=np.uint16)
        arr = u.astype(np.float32) / 65535
        t, spec = to_tensor(arr)
        back = from_tensor(t, spec)
        assert back.dtype == np.float32
        np.testing.assert_array_equal(np.round(back * 65535).astype(np.uint16), u)

    def test_16bit_pil_refused_with_scaling_hint(self):
        """A PIL I;16 image is still refused (no silent rescaling), with the explicit scaling to use."""
        with pytest.raises(TypeError, match="65535"):
            to_tensor(Image.new("I;16", (4, 4)))


class TestErrors:
    @pytest.mark.parametrize(
        "dtype", [np.int16, np.uint16, np.int64, np.bool_, np.complex64, np.uint32, object]
    )
    def test_numpy_dtype(self, dtype):
        """Unsupported numpy dtypes raise TypeError naming the argument and dtype."""
        with pytest.raises(TypeError, match=r"photo must be uint8 or float16/32/64 in \[0, 1\], got dtype"):
            to_tensor(np.zeros((4, 4), dtype=dtype), name="photo")

    def test_numpy_bool_fix(self):
        """A bool mask's error message suggests the uint8 conversion."""
        with pytest.raises(TypeError, match=r"astype\(np.uint8\) \* 255"):
            to_tensor(np.zeros((4, 4), dtype=bool))

    @pytest.mark.parametrize("dtype", [torch.int16, torch.int64, torch.bool, torch.complex64])
    def test_torch_dtype(self, dtype):
        """Unsupported torch dtypes raise TypeError naming the dtype."""
        with pytest.raises(TypeError, match=f"image must be a floating tensor .* got dtype {dtype}"):
            to_tensor(torch.zeros(1, 3, 4, 4, dtype=dtype))

    @pytest.mark.parametrize("bad", [[[0, 1], [1, 0]], "cat.jpg", 3.0, None])
    def test_unsupported_type(self, bad):
        """Lists, strings, numbers and None raise TypeError."""
        with pytest.raises(TypeError, match="image must be a numpy array, PIL image or torch tensor"):
            to_tensor(bad)

    @pytest.mark.parametrize("mode", ["I;16", "I", "F"])
    def test_pil_wide_modes(self, mode):
        """16/32-bit integer and float PIL modes are refused with a scaling hint."""
        with pytest.raises(TypeError, match=f"got mode '{mode}', which has no fixed"):
            to_tensor(Image.new(mode, (4, 4)))

    @pytest.mark.parametrize(("mode", "fix"), [("1", 'convert\\("L"\\)'), ("CMYK", 'convert\\("RGB"\\)')])
    def test_pil_other_modes(self, mode, fix):
        """Other PIL modes raise TypeError with the convert() call that fixes them."""
        with pytest.raises(TypeError, match=fix):
            to_tensor(Image.new(mode, (4, 4)))

    def test_numpy_range(self):
        """0-255 float data raises ValueError telling the caller to divide by 255."""
        with pytest.raises(ValueError, match=r"image must have float values in \[0, 1\].*divide by 255"):
            to_tensor(np.full((4, 4, 3), 200.0, dtype=np.float32))

    def test_numpy_negative(self):
        """Slightly negative float data raises ValueError suggesting np.clip."""
        with pytest.raises(ValueError, match=r"got values in \[-0.01, 0.5\].*np.clip"):
            to_tensor(np.array([[-0.01, 0.5], [0.2, 0.3]]))

    def test_torch_range(self):
        """A float tensor outside [0, 1] raises ValueError."""
        with pytest.raises(ValueError, match=r"x must have float values in \[0, 1\]"):
            to_tensor(torch.full((1, 3, 4, 4), 2.0), name="x")

    @pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
    def test_non_finite(self, value):
        """NaN and inf raise ValueError for numpy and torch inputs."""
        arr = np.full((4, 4), 0.5)
        arr[1, 2] = value
        with pytest.raises(ValueError, match="image contains NaN or inf"):
            to_tensor(arr)
        with pytest.raises(ValueError, match="image contains NaN or inf"):
            to_tensor(torch.from_numpy(arr)[None])

    @pytest.mark.parametrize("shape", [(0, 5), (5, 0, 3), (1, 5), (5, 1, 3), (1, 1)])
    def test_numpy_too_small(self, shape):
        """Empty and 1-pixel-wide numpy images raise ShapeError."""
        with pytest.raises(ShapeError, match=r"image must be at least 2 x 2 pixels"):
            to_tensor(np.zeros(shape, dtype=np.uint8))

    @pytest.mark.parametrize("shape", [(3, 1, 5), (1, 3, 0, 5), (2, 1, 4, 1)])
    def test_torch_too_small(self, shape):
        """Empty and 1-pixel-wide tensors raise ShapeError."""
        with pytest.raises(ShapeError, match=r"image must be at least 2 x 2 pixels"):
            to_tensor(torch.zeros(shape))

    def test_torch_empty_batch(self):
        """A batch of zero images raises ShapeError."""
        with pytest.raises(ShapeError, match="at least one image"):
            to_tensor(torch.zeros(0, 3, 4, 4))

    @pytest.mark.parametrize("size", [(1, 5), (5, 1)])
    def test_pil_too_small(self, size):
        """A PIL image narrower or shorter than 2 pixels raises ShapeError."""
        with pytest.raises(ShapeError, match="at least 2 x 2 pixels"):
            to_tensor(Image.new("RGB", size))

    @pytest.mark.parametrize("shape", [(4,), (2, 4, 4, 3), ()])
    def test_numpy_ndim(self, shape):
        """numpy arrays that are not 2-D or 3-D raise ShapeError."""
        with pytest.raises(ShapeError, match=r"image must have shape \(H, W\) or \(H, W, C\)"):
            to_tensor(np.zeros(shape, dtype=np.uint8))

    @pytest.mark.parametrize("shape", [(4, 4), (1, 1, 3, 4, 4)])
    def test_torch_ndim(self, shape):
        """Tensors that are not 3-D or 4-D raise ShapeError."""
        with pytest.raises(ShapeError, match=r"image must have shape \(C, H, W\) or \(B, C, H, W\)"):
            to_tensor(torch.zeros(shape))

    @pytest.mark.parametrize("c", [2, 5])
    def test_numpy_channels(self, c):
        """numpy images with C not in 1, 3, 4 raise ShapeError."""
        with pytest.raises(ShapeError, match=r"1, 3 or 4 channels in the last axis.*grey \(1\), RGB \(3\)"):
            to_tensor(np.zeros((8, 8, c), dtype=np.uint8))

    def test_numpy_channels_first_hint(self):
        """A (C, H, W) numpy array is recognised as channels-first."""
        with pytest.raises(ShapeError, match=r"got \(3, 64, 64\); it looks channels-first.*np.moveaxis"):
            to_tensor(np.zeros((3, 64, 64), dtype=np.uint8))

    @pytest.mark.parametrize(
        ("shape", "hint"),
        [
            ((64, 64, 3), r"permute\(2, 0, 1\)"),
            ((2, 64, 64, 3), r"permute\(0, 3, 1, 2\)"),
            ((2, 8, 8), "grey"),
        ],
    )
    def test_torch_channels(self, shape, hint):
        """Tensors with C not in 1, 3, 4 raise ShapeError, with a channels-last hint where it fits."""
        with pytest.raises(ShapeError, match=hint):
            to_tensor(torch.zeros(shape))


class TestFromTensorErrors:
    def test_spec_type(self):
        """A spec that is not an ImageSpec raises TypeError."""
        with pytest.raises(TypeError, match="spec must be the ImageSpec"):
            from_tensor(torch.rand(1, 3, 4, 4), "numpy")

    def test_tensor_type(self):
        """A numpy array passed as the tensor raises TypeError."""
        _, spec = to_tensor(_uint8((4, 4)))
        with pytest.raises(TypeError, match=r"tensor must be a torch\.Tensor"):
            from_tensor(np.zeros((1, 1, 4, 4)), spec)

    def test_integer_tensor(self):
        """An integer tensor raises TypeError."""
        _, spec = to_tensor(_uint8((4, 4)))
        with pytest.raises(TypeError, match="tensor must be a floating tensor"):
            from_tensor(torch.zeros(1, 1, 4, 4, dtype=torch.uint8), spec)

    def test_ndim(self):
        """A tensor that is not (B, C, H, W) raises ShapeError."""
        _, spec = to_tensor(_uint8((4, 4)))
        with pytest.raises(ShapeError, match=r"tensor must have shape \(B, C, H, W\), got \(1, 4, 4\)"):
            from_tensor(torch.rand(1, 4, 4), spec)

    def test_channels_mismatch(self):
        """A tensor whose C differs from the input's raises ShapeError."""
        _, spec = to_tensor(_uint8((4, 4, 3)))
        with pytest.raises(ShapeError, match=r"tensor must have 3 channel\(s\)"):
            from_tensor(torch.rand(1, 1, 4, 4), spec)

    def test_batch_for_single_image(self):
        """A batch of several images for a numpy spec raises ShapeError with the slicing fix."""
        _, spec = to_tensor(_uint8((4, 4, 3)))
        with pytest.raises(ShapeError, match=r"B == 1.*tensor\[i:i \+ 1\]"):
            from_tensor(torch.rand(2, 3, 4, 4), spec)

    def test_empty(self):
        """An empty tensor raises ShapeError."""
        _, spec = to_tensor(_uint8((4, 4, 3)))
        with pytest.raises(ShapeError, match="must not be empty"):
            from_tensor(torch.rand(1, 3, 0, 4), spec)

    def test_non_finite(self):
        """A tensor with NaN raises ValueError instead of producing garbage pixels."""
        _, spec = to_tensor(_uint8((4, 4)))
        t = torch.rand(1, 1, 4, 4)
        t[0, 0, 1, 1] = float("nan")
        with pytest.raises(ValueError, match="tensor contains NaN or inf"):
            from_tensor(t, spec)


class TestAllFinite:
    """all_finite, the fast NaN/inf test behind the image checks (a sum, then the exact test)."""

    @pytest.mark.parametrize(
        "values", [[float("nan")], [float("inf")], [-float("inf")], [float("inf"), -float("inf")]]
    )
    @pytest.mark.parametrize("dtype", [torch.float16, torch.float32, torch.float64])
    def test_non_finite_found(self, values, dtype):
        """Any NaN or inf, also inf beside -inf (whose sum is NaN), makes it False."""
        t = torch.rand(1, 3, 17, 23).to(dtype)
        t.view(-1)[[5, 400][: len(values)]] = torch.tensor(values, dtype=dtype)
        assert all_finite(t) is False and all_finite(t.permute(0, 2, 3, 1)) is False

    def test_overflowing_sum_is_still_finite(self):
        """Finite values whose sum overflows (float16 above 65504) are finite: the exact test decides."""
        t = torch.full((1, 1, 64, 64), 60000.0, dtype=torch.float16)
        assert not torch.isfinite(t.sum()) and all_finite(t) is True

    def test_other_dtypes_and_empty(self):
        """Integer, bool and empty tensors are finite; a tensor needing grad is tested without a graph."""
        assert all_finite(torch.arange(5)) and all_finite(torch.zeros(3, dtype=torch.bool))
        assert all_finite(torch.zeros(0, 4))
        g = torch.rand(4, requires_grad=True)
        assert all_finite(g) is True and g.grad is None

    @settings(max_examples=50, deadline=None)
    @given(
        arrays(
            np.float32, st.integers(1, 40), elements=st.floats(width=32, allow_nan=True, allow_infinity=True)
        )
    )
    def test_matches_isfinite(self, arr):
        """The answer is torch.isfinite(x).all() for any float32 values."""
        t = torch.from_numpy(arr)
        assert all_finite(t) == bool(torch.isfinite(t).all())


class TestImageSpec:
    def test_frozen(self):
        """ImageSpec is immutable."""
        _, spec = to_tensor(_uint8((4, 4)))
        with pytest.raises(dataclasses.FrozenInstanceError):
            spec.kind = "torch"  # type: ignore[misc]

    def test_hashable_and_equal(self):
        """Specs of equal inputs are equal and hash alike."""
        a, b = to_tensor(_uint8((4, 4)))[1], to_tensor(_uint8((6, 9)))[1]
        assert a == b and hash(a) == hash(b)

    @pytest.mark.parametrize(
        ("kwargs", "error", "match"),
        [
            ({"kind": "jax"}, ValueError, "spec.kind"),
            ({"layout": "CHW"}, ValueError, "spec.layout"),
            ({"dtype": torch.uint8}, TypeError, "spec.dtype"),
            ({"channels": 2}, ValueError, "spec.channels"),
            ({"layout": "HW"}, ValueError, "spec.channels"),
            ({"mode": "RGB"}, ValueError, "spec.mode"),
        ],
    )
    def test_inconsistent(self, kwargs, error, match):
        """A hand-built spec that contradicts itself is refused at construction."""
        base = {"kind": "numpy", "dtype": np.dtype(np.uint8), "layout": "HWC", "channels": 3}
        with pytest.raises(error, match=match):
            ImageSpec(**(base | kwargs))
