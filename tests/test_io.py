"""Tests for objectir._io: the atomic writer and image files with their metadata."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageCms, ImageOps

from objectir._io import (
    ImageInfo,
    _ijg_table,
    _png16,
    atomic_write,
    check_writable,
    image_format,
    read_image,
    save_torch,
    write_image,
    write_text,
)

RNG = np.random.default_rng(0)
SRGB = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()


def _rgb(h: int = 12, w: int = 16) -> np.ndarray:
    return RNG.integers(0, 256, (h, w, 3), dtype=np.uint8)


def _u16(shape: tuple[int, ...]) -> np.ndarray:
    return RNG.integers(0, 65536, shape, dtype=np.uint16)


def _png16_filtered(u16: np.ndarray, filt: int) -> bytes:
    """A 16-bit colour PNG whose rows use PNG filter ``filt`` (1 Sub, 3 Average, 4 Paeth), as
    libpng writes them: decoding it needs the 6- or 8-byte pixel stride, not Pillow's 8-bit one."""
    h, w, c = u16.shape
    rows = u16.astype(">u2").view(np.uint8).reshape(h, w * c * 2).astype(np.int64)
    bpp = 2 * c
    out = bytearray()
    for y in range(h):
        r = rows[y]
        up = rows[y - 1] if y else np.zeros_like(r)
        left = np.concatenate([np.zeros(bpp, np.int64), r[:-bpp]])
        upleft = np.concatenate([np.zeros(bpp, np.int64), up[:-bpp]])
        if filt == 1:
            pred = left
        elif filt == 3:
            pred = (left + up) // 2
        else:
            pa, pb, pc = np.abs(up - upleft), np.abs(left - upleft), np.abs(left + up - 2 * upleft)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, upleft))
        out.append(filt)
        out += bytes(((r - pred) % 256).astype(np.uint8))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", w, h, 16, {3: 2, 4: 6}[c], 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(bytes(out)))
        + chunk(b"IEND", b"")
    )


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


class TestAtomicWrite:
    def test_writes_and_returns_path(self, tmp_path: Path) -> None:
        """The writer's content lands at the path, in a folder created on the way, with no leftovers."""
        p = tmp_path / "new" / "a.txt"
        assert atomic_write(p, lambda tmp: tmp.write_text("hello")) == p
        assert p.read_text() == "hello"
        assert _leftovers(p.parent) == []

    def test_failure_midway_keeps_old_file(self, tmp_path: Path) -> None:
        """A writer that fails after writing part of the file leaves the old file as it was."""
        p = tmp_path / "a.png"
        p.write_bytes(b"precious")

        def broken(tmp: Path) -> None:
            tmp.write_bytes(b"\x89PNG half")
            raise OSError("disk full")

        with pytest.raises(OSError, match="disk full"):
            atomic_write(p, broken)
        assert p.read_bytes() == b"precious"
        assert _leftovers(tmp_path) == []

    def test_no_overwrite(self, tmp_path: Path) -> None:
        """overwrite=False refuses an existing file before the writer runs."""
        p = tmp_path / "a.txt"
        p.write_text("old")
        calls = []
        with pytest.raises(FileExistsError, match="--force"):
            atomic_write(p, calls.append, overwrite=False)
        assert calls == [] and p.read_text() == "old"

    def test_permissions(self, tmp_path: Path) -> None:
        """A new file gets 0o666 & ~umask (not mkstemp's 0o600); a replaced file keeps its mode."""
        mask = os.umask(0o022)
        try:
            p = tmp_path / "a.txt"
            write_text(p, "x")
            assert p.stat().st_mode & 0o777 == 0o644
            p.chmod(0o600)
            write_text(p, "y")
            assert p.stat().st_mode & 0o777 == 0o600 and p.read_text() == "y"
        finally:
            os.umask(mask)

    def test_save_torch(self, tmp_path: Path) -> None:
        """save_torch writes a file torch.load reads back."""
        import torch

        p = save_torch({"a": torch.arange(3)}, tmp_path / "c.pt")
        assert torch.load(p, weights_only=True)["a"].tolist() == [0, 1, 2]


class TestCheckWritable:
    def test_parent_is_a_file(self, tmp_path: Path) -> None:
        """A parent that is a file raises NotADirectoryError naming it."""
        (tmp_path / "f").write_text("")
        with pytest.raises(NotADirectoryError, match="is a file, not a folder"):
            check_writable(tmp_path / "f" / "sub" / "a.png")

    def test_folder_target(self, tmp_path: Path) -> None:
        """A folder in the file's place raises IsADirectoryError."""
        with pytest.raises(IsADirectoryError, match="is a folder"):
            check_writable(tmp_path)

    def test_unwritable_folder(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        """A folder without write permission raises PermissionError naming the folder."""
        monkeypatch.setattr(os, "access", lambda path, mode: False)
        with pytest.raises(PermissionError, match="not writable"):
            check_writable(tmp_path / "a.png")


class TestImageFormat:
    @pytest.mark.parametrize(
        ("name", "fmt"), [("a.PNG", "PNG"), ("a.jpeg", "JPEG"), ("a.tif", "TIFF"), ("a.webp", "WEBP")]
    )
    def test_known(self, name: str, fmt: str) -> None:
        """Extensions map to Pillow formats, case-insensitively."""
        assert image_format(name) == fmt

    @pytest.mark.parametrize("name", ["a.xyz", "a", "a.gif"])
    def test_unknown(self, name: str) -> None:
        """An unknown or missing extension raises ValueError listing the known ones."""
        with pytest.raises(ValueError, match=r"use one of \.png"):
            image_format(name)

    @pytest.mark.parametrize("name", ["a.jpg", "a.bmp"])
    def test_alpha_refused(self, name: str) -> None:
        """Alpha for a format that cannot keep it raises ValueError (BMP reads back without alpha)."""
        with pytest.raises(ValueError, match="alpha channel"):
            image_format(name, alpha=True)
        assert image_format("a.png", alpha=True) == "PNG"


class TestReadImage:
    @pytest.mark.parametrize(
        ("mode", "shape", "grey_alpha"),
        [("L", (12, 16), False), ("RGB", (12, 16, 3), False), ("RGBA", (12, 16, 4), False)],
    )
    def test_8bit_modes(self, tmp_path: Path, mode: str, shape: tuple[int, ...], grey_alpha: bool) -> None:
        """8-bit grey stays (H, W), colour is (H, W, 3|4), uint8 and unchanged."""
        arr = RNG.integers(0, 256, shape, dtype=np.uint8)
        Image.fromarray(arr).save(tmp_path / "a.png")
        got, info = read_image(tmp_path / "a.png")
        assert got.dtype == np.uint8 and info.bits == 8 and info.grey_alpha is grey_alpha
        np.testing.assert_array_equal(got, arr)

    def test_la_palette_and_bilevel(self, tmp_path: Path) -> None:
        """LA reads as RGBA (grey copied, flagged), palettes as RGB or RGBA, mode 1 as L."""
        la = RNG.integers(0, 256, (6, 8, 2), dtype=np.uint8)
        Image.fromarray(la, "LA").save(tmp_path / "la.png")
        got, info = read_image(tmp_path / "la.png")
        assert got.shape == (6, 8, 4) and info.grey_alpha
        np.testing.assert_array_equal(got[..., 1], la[..., 0])
        np.testing.assert_array_equal(got[..., 3], la[..., 1])
        pal = Image.fromarray(_rgb()).convert("P")
        pal.save(tmp_path / "p.png")
        assert read_image(tmp_path / "p.png")[0].shape == (12, 16, 3)
        pal.save(tmp_path / "pt.png", transparency=0)
        assert read_image(tmp_path / "pt.png")[0].shape == (12, 16, 4)
        Image.new("1", (8, 6), 1).save(tmp_path / "b.png")
        got, _ = read_image(tmp_path / "b.png")
        assert got.shape == (6, 8) and got.max() == 255

    def test_16bit_grey(self, tmp_path: Path) -> None:
        """A 16-bit grey PNG is read as x / 65535 in float32 (not saturated to white)."""
        u = _u16((10, 14))
        Image.fromarray(u).save(tmp_path / "g.png")
        got, info = read_image(tmp_path / "g.png")
        assert got.dtype == np.float32 and got.shape == (10, 14) and info.bits == 16
        np.testing.assert_array_equal(np.round(got * 65535).astype(np.uint16), u)

    @pytest.mark.parametrize("filt", [1, 3, 4])
    @pytest.mark.parametrize("channels", [3, 4])
    def test_16bit_colour_png(self, tmp_path: Path, filt: int, channels: int) -> None:
        """16-bit RGB and RGBA PNGs (Sub, Average, Paeth rows) are read at full depth."""
        u = _u16((7, 9, channels))
        (tmp_path / "c.png").write_bytes(_png16_filtered(u, filt))
        got, info = read_image(tmp_path / "c.png")
        assert info.bits == 16 and got.shape == u.shape
        np.testing.assert_array_equal(np.round(got * 65535).astype(np.uint16), u)

    def test_16bit_colour_tiff(self, tmp_path: Path) -> None:
        """A 16-bit RGB TIFF (little-endian, as tifffile writes it) is read at full depth."""
        import tifffile

        u = _u16((7, 9, 3))
        tifffile.imwrite(tmp_path / "c.tif", u, photometric="rgb")
        got, info = read_image(tmp_path / "c.tif")
        assert info.bits == 16
        np.testing.assert_array_equal(np.round(got * 65535).astype(np.uint16), u)

    @pytest.mark.parametrize("orientation", range(1, 9))
    def test_exif_orientation(self, tmp_path: Path, orientation: int) -> None:
        """Every EXIF orientation is applied as ImageOps.exif_transpose does, and reset to 1."""
        im = Image.fromarray(_rgb(5, 7))
        exif = im.getexif()
        exif[0x0112] = orientation
        im.save(tmp_path / "o.png", exif=exif.tobytes())
        got, info = read_image(tmp_path / "o.png")
        want = np.asarray(ImageOps.exif_transpose(Image.open(tmp_path / "o.png")))
        np.testing.assert_array_equal(got, want)
        assert info.orientation == orientation
        ex = Image.Exif()
        ex.load(info.exif)
        assert ex.get(0x0112) == 1

    def test_orient_false_keeps_stored_pixels(self, tmp_path: Path) -> None:
        """orient=False gives the stored pixel order and keeps the tag."""
        arr = _rgb(5, 7)
        im = Image.fromarray(arr)
        exif = im.getexif()
        exif[0x0112] = 6
        im.save(tmp_path / "o.png", exif=exif.tobytes())
        got, info = read_image(tmp_path / "o.png", orient=False)
        np.testing.assert_array_equal(got, arr)
        assert info.orientation == 1

    @pytest.mark.parametrize("quality", [40, 75, 90])
    def test_jpeg_quality_estimate(self, tmp_path: Path, quality: int) -> None:
        """The quality of a Pillow/libjpeg JPEG is recovered from its quantisation table."""
        Image.fromarray(_rgb()).save(tmp_path / "a.jpg", quality=quality)
        assert read_image(tmp_path / "a.jpg")[1].quality == quality

    def test_icc_profile(self, tmp_path: Path) -> None:
        """An RGB ICC profile is kept; a CMYK one is dropped once the pixels are RGB."""
        Image.fromarray(_rgb()).save(tmp_path / "a.png", icc_profile=SRGB)
        assert read_image(tmp_path / "a.png")[1].icc_profile == SRGB
        cmyk = bytearray(SRGB)
        cmyk[16:20] = b"CMYK"
        Image.new("CMYK", (8, 6)).save(tmp_path / "c.jpg", icc_profile=bytes(cmyk))
        got, info = read_image(tmp_path / "c.jpg")
        assert got.shape == (6, 8, 3) and info.icc_profile is None

    @pytest.mark.parametrize("mode", ["I", "F"])
    def test_wide_modes_refused(self, tmp_path: Path, mode: str) -> None:
        """32-bit integer and float TIFFs have no [0, 1] scale and raise ValueError."""
        Image.new(mode, (4, 4)).save(tmp_path / "w.tif")
        with pytest.raises(ValueError, match="no fixed"):
            read_image(tmp_path / "w.tif")

    def test_bad_files(self, tmp_path: Path) -> None:
        """Truncated, non-image, missing files and folders raise clear errors naming the file."""
        Image.fromarray(_rgb(64, 64)).save(tmp_path / "a.png")
        (tmp_path / "t.png").write_bytes((tmp_path / "a.png").read_bytes()[:300])
        with pytest.raises(ValueError, match=r"t\.png: truncated or corrupt"):
            read_image(tmp_path / "t.png")
        (tmp_path / "n.png").write_text("hello")
        with pytest.raises(ValueError, match=r"n\.png: not an image file"):
            read_image(tmp_path / "n.png")
        with pytest.raises(FileNotFoundError, match="does not exist"):
            read_image(tmp_path / "missing.png")
        with pytest.raises(ValueError, match="folder"):
            read_image(tmp_path)

    def test_decompression_bomb(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        """An image past Pillow's pixel guard raises ValueError naming the guard, not a traceback."""
        Image.fromarray(_rgb(12, 16)).save(tmp_path / "a.png")
        monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 50)
        with pytest.raises(ValueError, match="MAX_IMAGE_PIXELS"):
            read_image(tmp_path / "a.png")


class TestWriteImage:
    @pytest.mark.parametrize("shape", [(10, 14), (10, 14, 3), (10, 14, 4)])
    @pytest.mark.parametrize("ext", [".png", ".tif"])
    def test_16bit_round_trip(self, tmp_path: Path, shape: tuple[int, ...], ext: str) -> None:
        """16-bit grey, RGB and RGBA go back out as 16-bit PNG and TIFF, exactly."""
        u = _u16(shape)
        arr = u.astype(np.float32) / 65535
        write_image(tmp_path / f"o{ext}", arr, info=ImageInfo(bits=16))
        got, info = read_image(tmp_path / f"o{ext}")
        assert info.bits == 16
        np.testing.assert_array_equal(np.round(got * 65535).astype(np.uint16), u)

    def test_16bit_to_8bit_format(self, tmp_path: Path) -> None:
        """A 16-bit image to a format without 16 bits is scaled to round(255 x), not clipped."""
        arr = np.linspace(0, 1, 6 * 8, dtype=np.float32).reshape(6, 8)
        write_image(tmp_path / "o.bmp", arr, info=ImageInfo(bits=16))
        got = np.asarray(Image.open(tmp_path / "o.bmp"))
        np.testing.assert_array_equal(got, np.round(arr * 255).astype(np.uint8))

    def test_png16_encoder_matches_pillow(self, tmp_path: Path) -> None:
        """The 16-bit PNG encoder writes what Pillow decodes back (grey via Pillow's own reader)."""
        u = _u16((5, 7))
        (tmp_path / "g.png").write_bytes(_png16(u, None, None))
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "g.png")), u)

    def test_jpeg_quality(self, tmp_path: Path) -> None:
        """JPEG is written at 95 by default, at the input's estimated quality, or as asked."""
        arr = _rgb()
        write_image(tmp_path / "a.jpg", arr)
        assert list(Image.open(tmp_path / "a.jpg").quantization[0]) == _ijg_table(95).tolist()
        write_image(tmp_path / "b.jpg", arr, info=ImageInfo(quality=60))
        assert list(Image.open(tmp_path / "b.jpg").quantization[0]) == _ijg_table(60).tolist()
        write_image(tmp_path / "c.jpg", arr, info=ImageInfo(quality=60), quality=30)
        assert list(Image.open(tmp_path / "c.jpg").quantization[0]) == _ijg_table(30).tolist()

    @pytest.mark.parametrize("ext", [".png", ".jpg", ".webp", ".tif"])
    def test_metadata_kept(self, tmp_path: Path, ext: str) -> None:
        """The ICC profile and EXIF survive, with orientation 1 and the new pixel dimensions."""
        im = Image.fromarray(_rgb(8, 12))
        exif = im.getexif()
        exif[0x0112] = 6
        exif[0x010F] = "Canon"
        exif.get_ifd(0x8769)[0xA002] = 12
        im.save(tmp_path / "in.jpg", exif=exif.tobytes(), icc_profile=SRGB)
        arr, info = read_image(tmp_path / "in.jpg")
        write_image(tmp_path / f"out{ext}", arr[:, :5], info=info)
        out = Image.open(tmp_path / f"out{ext}")
        assert out.size == (5, 12)
        assert out.info.get("icc_profile") == SRGB
        if ext != ".tif":
            ex = out.getexif()
            assert ex.get(0x0112) == 1 and ex.get(0x010F) == "Canon"
            assert ex.get_ifd(0x8769).get(0xA002) == 5

    def test_grey_alpha_written_back(self, tmp_path: Path) -> None:
        """An image read from LA goes back to a PNG as LA, not RGBA."""
        Image.fromarray(RNG.integers(0, 256, (6, 8, 2), dtype=np.uint8), "LA").save(tmp_path / "la.png")
        arr, info = read_image(tmp_path / "la.png")
        write_image(tmp_path / "o.png", arr, info=info)
        assert Image.open(tmp_path / "o.png").mode == "LA"

    def test_refusals_leave_no_file(self, tmp_path: Path) -> None:
        """Alpha to JPEG, an unknown extension or a bad quality raise before any file exists."""
        rgba = RNG.integers(0, 256, (6, 8, 4), dtype=np.uint8)
        with pytest.raises(ValueError, match="alpha"):
            write_image(tmp_path / "a.jpg", rgba)
        with pytest.raises(ValueError, match="extension"):
            write_image(tmp_path / "a.xyz", rgba)
        with pytest.raises(ValueError, match="quality"):
            write_image(tmp_path / "a.jpg", rgba[..., :3], quality=0)
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            write_image(tmp_path / "a.png", np.full((4, 4), 2.0))
        assert list(tmp_path.iterdir()) == []

    def test_failed_save_keeps_old_file(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        """A save that fails midway (Pillow raises after writing part) leaves the old file intact."""
        p = tmp_path / "a.png"
        Image.fromarray(_rgb()).save(p)
        before = p.read_bytes()

        def failing_save(self, fp, format=None, **params):
            Path(fp).write_bytes(b"\x89PNG\r\n partial")
            raise OSError("No space left on device")

        monkeypatch.setattr(Image.Image, "save", failing_save)
        with pytest.raises(OSError, match="No space"):
            write_image(p, _rgb())
        assert p.read_bytes() == before
        assert _leftovers(tmp_path) == []

    def test_no_overwrite(self, tmp_path: Path) -> None:
        """overwrite=False refuses an existing image."""
        p = tmp_path / "a.png"
        p.write_bytes(b"old")
        with pytest.raises(FileExistsError):
            write_image(p, _rgb(), overwrite=False)
        assert p.read_bytes() == b"old"
