"""Files in and out: one atomic writer for everything objectir writes, and image files with their metadata.

Every file objectir writes (retarget outputs, mesh overlays, evaluation results, exported weights and
their sidecars, training checkpoints, caches) goes through :func:`atomic_write`: the content is
written to a temporary file in the target's folder and renamed over the target only once it is
complete, so a save that fails midway leaves an existing file as it was and never a partial file.
``overwrite=False`` refuses to replace an existing file (the command line's default; ``--force``
allows it).

Images (:func:`read_image`, :func:`write_image`):

* read: the EXIF orientation is applied (a portrait tagged "rotate 90" comes out upright); 8-bit
  files give uint8 arrays, 16-bit files (grey ``I;16`` PNG/TIFF, and RGB/RGBA PNG/TIFF, read at full
  depth) float32 arrays in [0, 1] (``x / 65535``); grey stays ``(H, W)``, alpha is kept (``LA`` is
  read as RGBA with the grey copied, and written back as ``LA``); palettes become RGB(A). 32-bit
  integer and float files (modes ``I``, ``F``) have no fixed [0, 1] scale and are refused.
* write: the format comes from the extension (:data:`IMAGE_FORMATS`) and is checked before any work
  by :func:`image_format`; the ICC profile and the EXIF data of the input are kept (orientation reset
  to 1, pixel dimensions updated); JPEG and WebP use quality 95 unless the input JPEG's estimated
  quality or an explicit ``quality`` says otherwise; 16-bit input goes back out as 16-bit where the
  format allows it (PNG, TIFF), else as 8-bit (``round(255 x)``).
"""

from __future__ import annotations

import contextlib
import os
import struct
import tempfile
import warnings
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "IMAGE_FORMATS",
    "ImageInfo",
    "atomic_write",
    "check_writable",
    "image_format",
    "read_image",
    "save_torch",
    "write_image",
    "write_text",
]

#: Output extensions and the Pillow format each one writes.
IMAGE_FORMATS = {
    ".png": "PNG",
    ".jpg": "JPEG",
    ".jpeg": "JPEG",
    ".bmp": "BMP",
    ".tif": "TIFF",
    ".tiff": "TIFF",
    ".webp": "WEBP",
}
# formats that keep an alpha channel (Pillow writes RGBA BMP, but reads it back as RGB)
_ALPHA = ("PNG", "TIFF", "WEBP")
# formats written at 16 bits per channel when the input had them
_WIDE = ("PNG", "TIFF")
_LOSSY = ("JPEG", "WEBP")
DEFAULT_QUALITY = 95


# ------------------------------------------------------------------------------------ writing
def check_writable(path: str | os.PathLike[str], *, overwrite: bool = True) -> Path:
    """Check, before any work, that ``path`` can be written; return it as a ``Path``.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
        IsADirectoryError: ``path`` is a folder.
        NotADirectoryError: a parent of ``path`` is a file.
        PermissionError: the folder that would hold ``path`` is not writable.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> (d / "a.png").write_bytes(b"x")
        1
        >>> check_writable(d / "a.png", overwrite=False)
        Traceback (most recent call last):
        ...
        FileExistsError: ... exists; pass --force (overwrite=True) to replace it
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder; name a file inside it")
    if not overwrite and (path.exists() or path.is_symlink()):
        raise FileExistsError(f"{path} exists; pass --force (overwrite=True) to replace it")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise NotADirectoryError(f"cannot write {path}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PermissionError(f"cannot write {path}: the folder {folder} is not writable")
    return path


def atomic_write(
    path: str | os.PathLike[str], writer: Callable[[Path], Any], *, overwrite: bool = True
) -> Path:
    """Write a file through ``writer(tmp)`` into a temporary file, then rename it over ``path``.

    The temporary file lives in ``path``'s folder (created if needed), so the rename is atomic:
    ``path`` holds either its old content or the complete new one, never a partial file. When
    ``writer`` raises, the temporary file is removed and ``path`` is untouched. The new file gets the
    permissions of the file it replaces (or the usual ``0o666 & ~umask``), not ``mkstemp``'s ``0o600``.

    Args:
        path: the file to write.
        writer: called with the temporary file's path; writes the whole content there.
        overwrite: replace an existing ``path`` (``False``: raise ``FileExistsError``).

    Returns:
        ``path`` as a ``Path``.

    Raises:
        FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError: see
            :func:`check_writable`; and whatever ``writer`` raises.

    Example:
        >>> import tempfile
        >>> p = Path(tempfile.mkdtemp()) / "notes.txt"
        >>> _ = atomic_write(p, lambda tmp: tmp.write_text("hello"))
        >>> p.read_text()
        'hello'
    """
    path = check_writable(path, overwrite=overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = _new_file_mode(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        writer(tmp)
        with open(tmp, "rb") as f:  # the data reaches the disk before the name does
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        if overwrite:
            os.replace(tmp, path)
        else:
            _link_no_clobber(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return path


def _link_no_clobber(tmp: Path, path: Path) -> None:
    """Rename ``tmp`` to ``path`` unless ``path`` appeared meanwhile (a hard link fails then)."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise FileExistsError(f"{path} exists; pass --force (overwrite=True) to replace it") from None
    except OSError:  # no hard links on this file system
        if path.exists():
            raise FileExistsError(f"{path} exists; pass --force (overwrite=True) to replace it") from None
        os.replace(tmp, path)


def _new_file_mode(path: Path) -> int:
    with contextlib.suppress(OSError):
        return path.stat().st_mode & 0o7777
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_text(path: str | os.PathLike[str], text: str, *, overwrite: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), overwrite=overwrite)


def save_torch(obj: Any, path: str | os.PathLike[str], *, overwrite: bool = True) -> Path:
    """``torch.save(obj, path)`` atomically (see :func:`atomic_write`)."""
    import torch

    return atomic_write(path, lambda tmp: torch.save(obj, tmp), overwrite=overwrite)


# ------------------------------------------------------------------------------------ images
@dataclass(frozen=True)
class ImageInfo:
    """What :func:`read_image` found in a file, for :func:`write_image` to keep.

    Attributes:
        format: Pillow's name of the file's format (``"PNG"``, ``"JPEG"``...), ``None`` if unknown.
        mode: the file's PIL mode (``"I;16"`` for 16-bit grey, ``"RGB"`` for 8- and 16-bit colour).
        bits: bits per channel as read: 8 or 16.
        grey_alpha: the file was grey with alpha (``LA``): read as RGBA, written back as ``LA``.
        icc_profile: the embedded ICC profile (``None``: none, or one that no longer fits the pixels,
            such as a CMYK profile after conversion to RGB).
        exif: the EXIF block with the orientation reset to 1 (``None``: none).
        orientation: the EXIF orientation that was applied on reading (1: none).
        quality: the estimated JPEG quality of the file (``None`` for other formats).
    """

    format: str | None = None
    mode: str = "RGB"
    bits: int = 8
    grey_alpha: bool = False
    icc_profile: bytes | None = None
    exif: bytes | None = None
    orientation: int = 1
    quality: int | None = None


def image_format(path: str | os.PathLike[str], *, alpha: bool = False) -> str:
    """The Pillow format of an output path, checked before any work is done.

    Args:
        path: the output file; its extension picks the format (:data:`IMAGE_FORMATS`).
        alpha: the image to write has an alpha channel.

    Returns:
        The format name (``"PNG"``, ``"JPEG"``, ``"BMP"``, ``"TIFF"`` or ``"WEBP"``).

    Raises:
        ValueError: an unknown extension, or ``alpha`` with a format that cannot keep it.

    Example:
        >>> image_format("out.JPG")
        'JPEG'
        >>> image_format("logo.jpg", alpha=True)
        Traceback (most recent call last):
        ...
        ValueError: cannot write logo.jpg: the image has an alpha channel, which JPEG cannot store; ...
    """
    p = Path(path)
    fmt = IMAGE_FORMATS.get(p.suffix.lower())
    if fmt is None:
        known = ", ".join(IMAGE_FORMATS)
        got = f"extension {p.suffix!r}" if p.suffix else "no extension"
        raise ValueError(
            f"cannot write {p}: {got} is not an image format objectir writes; use one of {known}"
        )
    if fmt == "WEBP":
        from PIL import features

        if not features.check("webp"):
            raise ValueError(f"cannot write {p}: this Pillow has no WebP support; use .png or .jpg")
    if alpha and fmt not in _ALPHA:
        raise ValueError(
            f"cannot write {p}: the image has an alpha channel, which {fmt} cannot store; "
            "write .png, .webp or .tif instead, or remove the alpha channel from the input first"
        )
    return fmt


def read_image(path: str | os.PathLike[str], *, orient: bool = True) -> tuple[np.ndarray, ImageInfo]:
    """Read an image file as a numpy array (see the module docstring for the rules).

    Convention:
        ``(H, W)`` grey, ``(H, W, 3)`` RGB or ``(H, W, 4)`` RGBA; uint8 for 8-bit files, float32 in
        [0, 1] (``x / 65535``) for 16-bit ones; upright (EXIF orientation applied) unless ``orient``
        is false.

    Args:
        path: the image file.
        orient: apply the EXIF orientation (``False``: the stored pixel order, e.g. when boxes were
            annotated on it).

    Returns:
        ``(array, info)``; ``info`` (:class:`ImageInfo`) carries what :func:`write_image` keeps.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not an image, a truncated or corrupt file, or pixels with no [0, 1] scale.

    Example:
        >>> import tempfile
        >>> from PIL import Image
        >>> p = Path(tempfile.mkdtemp()) / "grey16.png"
        >>> Image.fromarray(np.full((2, 3), 65535, np.uint16)).save(p)
        >>> arr, info = read_image(p)
        >>> arr.dtype, arr.shape, float(arr.max()), info.bits
        (dtype('float32'), (2, 3), 1.0, 16)
    """
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        if path.exists():
            raise ValueError(f"cannot read {path}: it is a folder, not an image file")
        raise FileNotFoundError(f"{path} does not exist")
    try:
        with Image.open(path) as im:
            arr, info = _decode(im, path)
            exif = im.getexif()
    except Image.DecompressionBombError as err:
        raise ValueError(
            f"cannot read {path}: {err} (Pillow's guard against decompression bombs; raise "
            "PIL.Image.MAX_IMAGE_PIXELS if the file is trusted)"
        ) from None
    except (FileNotFoundError, PermissionError):
        raise
    except ValueError as err:
        raise ValueError(f"cannot read {path}: {err}") from None
    except (OSError, SyntaxError, EOFError, struct.error, zlib.error, IndexError, KeyError) as err:
        what = "not an image file" if "cannot identify" in str(err) else "truncated or corrupt"
        raise ValueError(f"cannot read {path}: {what} ({err})") from None
    orientation = int(exif.get(0x0112, 1) or 1) if orient else 1
    if orientation in range(2, 9):
        arr = _orient(arr, orientation)
        exif[0x0112] = 1
    else:
        orientation = 1
    exif_bytes = bytes(exif.tobytes()) if len(exif) else None
    return np.ascontiguousarray(arr), ImageInfo(
        info.format,
        info.mode,
        info.bits,
        info.grey_alpha,
        info.icc_profile,
        exif_bytes,
        orientation,
        info.quality,
    )


def _decode(im: Any, path: Path) -> tuple[np.ndarray, ImageInfo]:
    """Pixels of an open PIL image as uint8 or float32 [0, 1], and what the file said about them."""
    mode, fmt = im.mode, im.format
    quality = _jpeg_quality(im) if fmt in ("JPEG", "MPO") else None
    icc = im.info.get("icc_profile") or None
    bits, grey_alpha = 8, False
    if mode in ("I;16", "I;16L", "I;16B", "I;16N") or (mode == "I" and fmt == "PNG"):
        # 16-bit grey (older Pillow opens 16-bit PNG as mode I; its values are 0..65535)
        data = np.asarray(im)
        if mode == "I" and (int(data.min()) < 0 or int(data.max()) > 65535):
            raise ValueError(f"16-bit grey pixels out of range [{data.min()}, {data.max()}]")
        arr = (data.astype(np.float32) / 65535).astype(np.float32)
        bits, out_mode = 16, "I;16"
    elif mode in ("I", "F"):
        kind = "32-bit integer" if mode == "I" else "32-bit float"
        raise ValueError(
            f"its {kind} pixels (mode {mode}) have no fixed [0, 1] scale; convert it to an 8- or 16-bit "
            "image first"
        )
    elif mode in ("RGB", "RGBA") and _wide_colour_tiles(im):
        arr, bits = _read_wide_colour(im, path)
        out_mode = mode
    elif mode in ("L", "RGB", "RGBA"):
        arr, out_mode = np.asarray(im), mode
    elif mode == "1":
        arr, out_mode = np.asarray(im.convert("L")), "L"
    elif mode in ("LA", "La"):
        arr, out_mode, grey_alpha = np.asarray(im.convert("RGBA")), "RGBA", True
    elif mode in ("P", "PA"):
        has_alpha = mode == "PA" or "transparency" in im.info or getattr(im.palette, "mode", "") == "RGBA"
        out_mode = "RGBA" if has_alpha else "RGB"
        arr = np.asarray(im.convert(out_mode))
    elif mode in ("RGBa", "RGBX"):
        out_mode = "RGBA" if mode == "RGBa" else "RGB"
        arr = np.asarray(im.convert(out_mode))
    elif mode in ("CMYK", "YCbCr", "LAB", "HSV"):
        arr, out_mode = np.asarray(im.convert("RGB")), "RGB"
    else:
        raise ValueError(f"its PIL mode {mode!r} is not supported; convert it to RGB or grey first")
    if icc is not None and not _icc_fits(icc, out_mode):
        icc = None  # e.g. a CMYK profile after conversion to RGB
    return arr, ImageInfo(fmt, mode, bits, grey_alpha, icc, None, 1, quality)


def _icc_fits(icc: bytes, mode: str) -> bool:
    """Whether an ICC profile's colour space (bytes 16-20 of its header) fits the pixels."""
    space = icc[16:20]
    return space == (b"GRAY" if mode in ("L", "I;16") else b"RGB ")


_WIDE_RAWMODES = {"RGB;16B": "RGB;16L", "RGB;16L": "RGB;16B", "RGBA;16B": "RGBA;16L", "RGBA;16L": "RGBA;16B"}


def _tile_rawmode(tile: Any) -> str | None:
    args = tile[3]
    if isinstance(args, str):
        return args
    if isinstance(args, tuple) and args and isinstance(args[0], str):
        return args[0]
    return None


def _wide_colour_tiles(im: Any) -> bool:
    """Whether an unloaded PIL image holds 16-bit colour samples in a codec we can read twice."""
    tiles = getattr(im, "tile", None) or []
    return bool(tiles) and all(t[0] in ("zip", "raw") and _tile_rawmode(t) in _WIDE_RAWMODES for t in tiles)


def _read_wide_colour(im: Any, path: Path) -> tuple[np.ndarray, int]:
    """16-bit RGB(A) at full depth: Pillow keeps the high byte; a second decode gets the low one.

    Pillow opens 16-bit colour PNG and TIFF files as 8-bit ``RGB``/``RGBA`` (its unpacker keeps the
    high byte of each sample). Decoding the file again with the opposite byte order makes the same
    unpacker keep the low byte; ``256 * high + low`` is the 16-bit sample. If that fails the image is
    read at 8 bits, with a warning.
    """
    from PIL import Image

    tiles = list(im.tile)
    high = np.asarray(im).astype(np.uint16)
    try:
        with Image.open(path) as again:
            swapped = []
            for t in tiles:
                raw = _WIDE_RAWMODES[_tile_rawmode(t) or ""]
                args = raw if isinstance(t[3], str) else (raw, *t[3][1:])
                swapped.append(type(t)(t[0], t[1], t[2], args) if hasattr(t, "_fields") else (*t[:3], args))
            again.tile = swapped
            low = np.asarray(again).astype(np.uint16)
        if low.shape != high.shape:
            raise ValueError("the two decodes disagree in shape")
    except Exception as err:  # Pillow internals differ: fall back to what Pillow gives
        warnings.warn(
            f"{path}: 16-bit colour read at 8 bits per channel ({type(err).__name__}: {err})", stacklevel=3
        )
        return high.astype(np.uint8), 8
    return ((high << 8) | low).astype(np.float32) / 65535, 16


def _orient(arr: np.ndarray, orientation: int) -> Any:
    """Apply an EXIF orientation (2..8) to an ``(H, W[, C])`` array, as ``ImageOps.exif_transpose``."""
    if orientation == 2:
        return arr[:, ::-1]
    if orientation == 3:
        return arr[::-1, ::-1]
    if orientation == 4:
        return arr[::-1]
    if orientation == 5:
        return arr.swapaxes(0, 1)
    if orientation == 6:
        return np.rot90(arr, -1)
    if orientation == 7:
        return arr[::-1, ::-1].swapaxes(0, 1)
    if orientation == 8:
        return np.rot90(arr, 1)
    return arr


# the IJG (libjpeg) luminance table that quality settings scale, in natural order
_IJG_LUMA = (
    16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55,
    14, 13, 16, 24, 40, 57, 69, 56, 14, 17, 22, 29, 51, 87, 80, 62,
    18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81, 104, 113, 92,
    49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99,
)  # fmt: skip


def _ijg_table(quality: int) -> np.ndarray:
    scale = 5000 // quality if quality < 50 else 200 - 2 * quality
    table: np.ndarray = np.clip((np.asarray(_IJG_LUMA) * scale + 50) // 100, 1, 255)
    return table


def _jpeg_quality(im: Any) -> int | None:
    """The IJG quality (1-100) whose luminance table is closest to the file's (``None``: no table)."""
    tables = getattr(im, "quantization", None) or {}
    luma = tables.get(0)
    if luma is None or len(luma) != 64:
        return None
    t = np.asarray(list(luma), dtype=np.int64)
    errors = [int(np.abs(_ijg_table(q) - t).sum()) for q in range(1, 101)]
    best = min(errors)
    return max(q for q in range(1, 101) if errors[q - 1] == best)


def write_image(
    path: str | os.PathLike[str],
    image: Any,
    *,
    info: ImageInfo | None = None,
    quality: int | None = None,
    overwrite: bool = True,
) -> Path:
    """Write an image array atomically, keeping what ``info`` carries (see the module docstring).

    Convention:
        ``image`` is ``(H, W)``, ``(H, W, 3)`` or ``(H, W, 4)``, uint8 or float in [0, 1]. A float
        image is written at 16 bits per channel where the format allows it (PNG, TIFF) unless
        ``info`` says the input had 8; otherwise ``round(255 x)``.

    Args:
        path: the output file; its extension picks the format (:func:`image_format`).
        image: the pixels.
        info: what :func:`read_image` returned for the input (ICC profile, EXIF, bit depth, ``LA``).
        quality: JPEG/WebP quality 1-100 (default: the input JPEG's estimated quality, else 95).
        overwrite: replace an existing file (``False``: raise ``FileExistsError``).

    Returns:
        ``path`` as a ``Path``.

    Raises:
        ValueError: an unknown extension, alpha for a format without it, a bad ``quality``, or an
            image that is not ``(H, W[, C])`` uint8/float in [0, 1].
        OSError: the file cannot be written (see :func:`check_writable`).

    Example:
        >>> import tempfile
        >>> p = Path(tempfile.mkdtemp()) / "out.jpg"
        >>> _ = write_image(p, np.zeros((4, 6, 3), np.uint8))
        >>> from PIL import Image
        >>> Image.open(p).size
        (6, 4)
    """
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (1, 3, 4)):
        raise ValueError(f"image must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.dtype != np.uint8 and arr.dtype.kind != "f":
        raise ValueError(f"image must be uint8 or float in [0, 1], got dtype {arr.dtype}")
    if arr.dtype.kind == "f" and not (np.isfinite(arr).all() and arr.min() >= 0 and arr.max() <= 1):
        raise ValueError("a float image must hold finite values in [0, 1]")
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    fmt = image_format(path, alpha=channels == 4)
    if quality is not None and (
        isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100
    ):
        raise ValueError(f"quality must be an int in 1..100, got {quality!r}")
    info = info or ImageInfo(bits=16 if arr.dtype.kind == "f" else 8)
    wide = arr.dtype.kind == "f" and info.bits == 16 and fmt in _WIDE
    h, w = arr.shape[:2]
    opts: dict[str, Any] = {}
    if info.icc_profile and fmt != "BMP":
        opts["icc_profile"] = info.icc_profile
    exif = _exif_for(info.exif, w, h) if fmt != "BMP" else None
    if exif:
        opts["exif"] = exif
    if fmt in _LOSSY:
        opts["quality"] = quality if quality is not None else info.quality or DEFAULT_QUALITY

    if wide:
        u16 = np.round(np.clip(arr, 0, 1) * 65535).astype(np.uint16)
        if channels == 1:
            writer = _pil_writer(_pil_image(u16, "I;16"), fmt, opts)
        elif fmt == "PNG":
            png = _png16(u16, info.icc_profile, exif, grey_alpha=info.grey_alpha)

            def writer(tmp: Path) -> None:
                tmp.write_bytes(png)

        else:
            writer = _tiff16_writer(u16, info.icc_profile)
    else:
        u8 = arr if arr.dtype == np.uint8 else np.round(np.clip(arr, 0, 1) * 255).astype(np.uint8)
        pil = _pil_image(u8, {1: "L", 3: "RGB", 4: "RGBA"}[channels])
        if info.grey_alpha and channels == 4 and fmt in ("PNG", "TIFF"):
            pil = pil.convert("LA")
        writer = _pil_writer(pil, fmt, opts)
    return atomic_write(path, writer, overwrite=overwrite)


def _pil_image(arr: np.ndarray, mode: str) -> Any:
    from PIL import Image

    if mode == "I;16":
        return Image.fromarray(np.ascontiguousarray(arr.astype("<u2")))
    return Image.fromarray(np.ascontiguousarray(arr))


def _pil_writer(pil: Any, fmt: str, opts: dict[str, Any]) -> Callable[[Path], None]:
    def write(tmp: Path) -> None:
        pil.save(tmp, format=fmt, **opts)

    return write


def _exif_for(exif: bytes | None, w: int, h: int) -> bytes | None:
    """The input's EXIF block with the pixel dimensions of the output (orientation already 1)."""
    if not exif:
        return None
    from PIL import Image

    ex = Image.Exif()
    try:
        ex.load(exif)
        sub = ex.get_ifd(0x8769)
        if 0xA002 in sub:
            sub[0xA002] = w
        if 0xA003 in sub:
            sub[0xA003] = h
        return bytes(ex.tobytes())
    except Exception:  # unreadable maker data and the like: keep the block as it was
        return exif


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def _png16(u16: np.ndarray, icc: bytes | None, exif: bytes | None, *, grey_alpha: bool = False) -> bytes:
    """A 16-bit PNG (Pillow cannot write 16-bit colour): IHDR, iCCP, eXIf, IDAT (filter Up), IEND."""
    if grey_alpha and u16.ndim == 3 and u16.shape[2] == 4:
        u16 = u16[:, :, [0, 3]]
    h, w = u16.shape[:2]
    c = 1 if u16.ndim == 2 else u16.shape[2]
    colour_type = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    rows = np.ascontiguousarray(u16.astype(">u2")).view(np.uint8).reshape(h, w * c * 2)
    filtered = np.empty((h, 1 + w * c * 2), np.uint8)
    filtered[:, 0] = 2  # "Up": each byte minus the one above, modulo 256
    filtered[0, 1:] = rows[0]
    filtered[1:, 1:] = rows[1:] - rows[:-1]
    out = [b"\x89PNG\r\n\x1a\n", _png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, colour_type, 0, 0, 0))]
    if icc:
        out.append(_png_chunk(b"iCCP", b"ICC Profile\x00\x00" + zlib.compress(icc)))
    if exif:
        out.append(_png_chunk(b"eXIf", exif[6:] if exif.startswith(b"Exif\x00\x00") else exif))
    data = zlib.compress(filtered.tobytes(), 6)
    step = 1 << 23
    out += [_png_chunk(b"IDAT", data[i : i + step]) for i in range(0, len(data), step)]
    out.append(_png_chunk(b"IEND", b""))
    return b"".join(out)


def _tiff16_writer(u16: np.ndarray, icc: bytes | None) -> Callable[[Path], None]:
    import tifffile  # a dependency of scikit-image

    def write(tmp: Path) -> None:
        alpha = ("unassalpha",) if u16.shape[2] == 4 else None
        tifffile.imwrite(tmp, u16, photometric="rgb", extrasamples=alpha, iccprofile=icc, metadata=None)

    return write
