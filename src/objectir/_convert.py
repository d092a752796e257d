"""Conversions between the caller's image types and objectir's ``(B, C, H, W)`` tensors.

Every public entry point that accepts numpy arrays or PIL images goes through :func:`to_tensor`
on the way in and :func:`from_tensor` on the way out, so the boundary rules live in one place.

Convention:
    Inside objectir an image is a ``(B, C, H, W)`` floating tensor with values in [0, 1] and
    ``C`` in 1, 3 or 4. Outside it may be:

    * numpy ``(H, W)`` or ``(H, W, C)``, dtype uint8 (0..255) or float16/32/64 in [0, 1];
    * a PIL image in mode ``L``, ``RGB``, ``RGBA``, ``LA``, ``P`` or ``PA``;
    * a torch ``(C, H, W)`` or ``(B, C, H, W)`` tensor, floating in [0, 1] or uint8 (0..255).

    Nothing is rescaled silently: float data outside [0, 1] raises instead of being guessed at.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
from PIL import Image
from torch import Tensor

from objectir._checks import ShapeError, all_finite

__all__ = ["ImageSpec", "from_tensor", "to_tensor"]

Kind = Literal["numpy", "pil", "torch"]
Layout = Literal["HW", "HWC", "CHW", "BCHW"]

_CHANNELS = (1, 3, 4)
# PIL modes read as they are, and what comes back out.
_PIL_DIRECT = {"L": "L", "RGB": "RGB", "RGBA": "RGBA"}
# Integer and float PIL modes have no agreed [0, 1] scale, so they are refused, not guessed at.
_PIL_WIDE = ("I", "I;16", "I;16L", "I;16B", "I;16N", "F")


@dataclass(frozen=True)
class ImageSpec:
    """What :func:`from_tensor` needs to give an image back in the caller's form.

    Attributes:
        kind: ``"numpy"``, ``"pil"`` or ``"torch"``.
        dtype: The caller's element type: a ``numpy.dtype`` for numpy and PIL (always uint8 for
            PIL), a ``torch.dtype`` for torch.
        layout: ``"HW"`` or ``"HWC"`` (numpy), ``"HWC"`` (PIL, ``"HW"`` for mode ``L``),
            ``"CHW"`` or ``"BCHW"`` (torch).
        channels: ``C`` of the tensor :func:`to_tensor` returned (1, 3 or 4).
        mode: The PIL mode :func:`from_tensor` produces (``None`` unless ``kind == "pil"``).
            Mode ``P`` comes back as ``RGB`` (``RGBA`` with transparency) and ``PA`` as ``RGBA``,
            because a palette cannot hold the new colours interpolation creates.
        device: The caller's torch device (``None`` for numpy and PIL, which live on the CPU).

    Example:
        >>> import numpy as np
        >>> _, spec = to_tensor(np.zeros((4, 6, 3), dtype=np.uint8))
        >>> spec.kind, spec.layout, spec.channels, spec.dtype
        ('numpy', 'HWC', 3, dtype('uint8'))
    """

    kind: Kind
    dtype: np.dtype[Any] | torch.dtype
    layout: Layout
    channels: int
    mode: str | None = None
    device: torch.device | None = None

    def __post_init__(self) -> None:
        layouts = {"numpy": ("HW", "HWC"), "pil": ("HW", "HWC"), "torch": ("CHW", "BCHW")}
        if self.kind not in layouts:
            raise ValueError(f"spec.kind must be 'numpy', 'pil' or 'torch', got {self.kind!r}")
        if self.layout not in layouts[self.kind]:
            raise ValueError(
                f"spec.layout must be one of {layouts[self.kind]} for {self.kind}, got {self.layout!r}"
            )
        want_type = torch.dtype if self.kind == "torch" else np.dtype
        if not isinstance(self.dtype, want_type):
            raise TypeError(
                f"spec.dtype must be a {want_type.__module__}.{want_type.__name__} for {self.kind}, "
                f"got {self.dtype!r}; build specs with to_tensor(image)"
            )
        if self.channels not in _CHANNELS or (self.layout == "HW" and self.channels != 1):
            raise ValueError(f"spec.channels must be 1, 3 or 4 (1 for layout HW), got {self.channels!r}")
        if (self.mode is None) != (self.kind != "pil"):
            raise ValueError(f"spec.mode must be a PIL mode exactly when kind is 'pil', got {self.mode!r}")


def to_tensor(image: Any, *, name: str = "image") -> tuple[Tensor, ImageSpec]:
    """Turn a numpy array, PIL image or torch tensor into a ``(B, C, H, W)`` tensor in [0, 1].

    Convention:
        Returns ``(B, C, H, W)`` with ``C`` in 1, 3, 4 and values in [0, 1]. uint8 data is divided
        by 255; float data must already be in [0, 1]. numpy and PIL inputs give a new CPU tensor
        (float32, or float64 for float64 arrays; float16 arrays are widened to float32). torch
        floating inputs keep their dtype, device and autograd graph, and a ``(B, C, H, W)`` one is
        returned as the same object (no copy); torch uint8 becomes float32 on the same device.

        PIL modes: ``L``, ``RGB``, ``RGBA`` are read as they are; ``LA`` is read as ``RGBA`` (grey
        copied to R, G and B) and restored as ``LA``; ``P`` is read as ``RGB`` (``RGBA`` when it has
        transparency) and ``PA`` as ``RGBA``, and they are restored in that mode. Other modes
        (``1``, ``CMYK``, ``I;16``, ``I``, ``F``...) raise ``TypeError``.

    Args:
        image: numpy ``(H, W)`` / ``(H, W, C)``, PIL image, or torch ``(C, H, W)`` / ``(B, C, H, W)``.
        name: The argument's name, used in error messages.

    Returns:
        ``(tensor, spec)``: the ``(B, C, H, W)`` tensor (``B == 1`` unless a batch came in) and
        the :class:`ImageSpec` that :func:`from_tensor` uses to convert a result back.

    Raises:
        TypeError: An unsupported type, dtype or PIL mode.
        ShapeError: Wrong number of axes, ``C`` not in 1, 3, 4, an empty batch, or ``H`` or
            ``W`` below 2.
        ValueError: Float values outside [0, 1], NaN or inf.

    Example:
        >>> import numpy as np
        >>> t, spec = to_tensor(np.full((4, 6, 3), 255, dtype=np.uint8))
        >>> t.shape, t.dtype, float(t.max())
        (torch.Size([1, 3, 4, 6]), torch.float32, 1.0)
        >>> x = torch.rand(2, 3, 8, 8)
        >>> to_tensor(x)[0] is x
        True
    """
    if isinstance(image, Tensor):
        return _torch_to_tensor(image, name)
    if isinstance(image, np.ndarray):
        return _numpy_to_tensor(image, name)
    if isinstance(image, Image.Image):
        return _pil_to_tensor(image, name)
    fix = f"convert it with np.asarray({name})" if isinstance(image, (list, tuple)) else "pass one of those"
    raise TypeError(
        f"{name} must be a numpy array, PIL image or torch tensor, got {type(image).__name__}; {fix}"
    )


def from_tensor(tensor: Tensor, spec: ImageSpec) -> Any:
    """Turn a ``(B, C, H, W)`` tensor back into the caller's type, dtype and layout.

    Convention:
        ``tensor`` is ``(B, C, H, W)`` floating with ``C == spec.channels``; ``H`` and ``W`` may
        differ from the input's (retargeting changes the size). Values are clipped to [0, 1];
        uint8 results are ``round(255 * x)``. numpy and PIL results are new CPU arrays/images;
        torch results are moved to ``spec.device`` and ``spec.dtype`` (a float result keeps its
        autograd graph).

    Args:
        tensor: ``(B, C, H, W)`` floating tensor in [0, 1]; ``B`` must be 1 unless ``spec.layout``
            is ``"BCHW"``.
        spec: The :class:`ImageSpec` returned by :func:`to_tensor` for the input.

    Returns:
        A numpy array ``(H, W)`` / ``(H, W, C)``, a PIL image in ``spec.mode``, or a torch tensor
        ``(C, H, W)`` / ``(B, C, H, W)``, matching ``spec``.

    Raises:
        TypeError: ``tensor`` is not a floating tensor, or ``spec`` is not an :class:`ImageSpec`.
        ShapeError: ``tensor`` is not ``(B, C, H, W)``, has the wrong ``C``, is empty, or holds
            more than one image for a single-image ``spec``.
        ValueError: ``tensor`` contains NaN or inf.

    Example:
        >>> import numpy as np
        >>> img = np.arange(24, dtype=np.uint8).reshape(2, 4, 3)
        >>> t, spec = to_tensor(img)
        >>> out = from_tensor(t[..., :3], spec)  # a narrower result comes back as (H, W', C)
        >>> out.shape, out.dtype, bool((out == img[:, :3]).all())
        ((2, 3, 3), dtype('uint8'), True)
    """
    if not isinstance(spec, ImageSpec):
        raise TypeError(
            f"spec must be the ImageSpec returned by to_tensor, got {type(spec).__name__}; "
            "use `tensor, spec = to_tensor(image)`"
        )
    if not isinstance(tensor, Tensor):
        raise TypeError(f"tensor must be a torch.Tensor, got {type(tensor).__name__}")
    if not tensor.is_floating_point():
        raise TypeError(
            f"tensor must be a floating tensor in [0, 1], got dtype {tensor.dtype}; "
            "convert it with tensor.float() / 255 if it holds 0-255 data"
        )
    if tensor.ndim != 4:
        raise ShapeError(f"tensor must have shape (B, C, H, W), got {tuple(tensor.shape)}")
    b, c, h, w = tensor.shape
    if c != spec.channels:
        raise ShapeError(
            f"tensor must have {spec.channels} channel(s) to match the input image, got shape "
            f"{tuple(tensor.shape)}"
        )
    if b == 0 or h == 0 or w == 0:
        raise ShapeError(f"tensor must not be empty, got {tuple(tensor.shape)}")
    if b != 1 and spec.layout != "BCHW":
        raise ShapeError(
            f"tensor must hold one image (B == 1) to convert back to a {spec.kind} {spec.layout} "
            f"image, got {tuple(tensor.shape)}; convert each with from_tensor(tensor[i:i + 1], spec)"
        )
    if not all_finite(tensor.detach()):
        raise ValueError("tensor contains NaN or inf; fix their source before converting back")

    if isinstance(spec.dtype, torch.dtype):  # kind == "torch"
        return _tensor_to_torch(tensor, spec.dtype, spec)
    arr = _tensor_to_numpy(tensor, spec.dtype)
    if spec.kind == "numpy":
        return arr[:, :, 0] if spec.layout == "HW" else arr
    mode = spec.mode or "RGB"
    if mode == "L":
        return Image.fromarray(arr[:, :, 0])
    pil = Image.fromarray(arr)  # RGB for C == 3, RGBA for C == 4
    return pil.convert(mode) if pil.mode != mode else pil


# --- into a tensor -------------------------------------------------------------------------


def _torch_to_tensor(image: Tensor, name: str) -> tuple[Tensor, ImageSpec]:
    shape = tuple(image.shape)
    if image.ndim not in (3, 4):
        fix = f"add axes with {name}[None, None]" if image.ndim == 2 else "pass one image or one batch"
        raise ShapeError(f"{name} must have shape (C, H, W) or (B, C, H, W), got {shape}; {fix}")
    layout: Layout = "BCHW" if image.ndim == 4 else "CHW"
    c = shape[-3]
    if c not in _CHANNELS:
        if image.ndim == 3 and shape[-1] in _CHANNELS:
            fix = f"it looks channels-last (H, W, C): use {name}.permute(2, 0, 1)"
        elif image.ndim == 4 and shape[-1] in _CHANNELS:
            fix = f"it looks channels-last (B, H, W, C): use {name}.permute(0, 3, 1, 2)"
        else:
            fix = "pass a grey (1), RGB (3) or RGBA (4) image"
        raise ShapeError(f"{name} must have 1, 3 or 4 channels in axis -3 ({layout}), got {shape}; {fix}")
    if image.ndim == 4 and shape[0] == 0:
        raise ShapeError(f"{name} must hold at least one image, got an empty batch {shape}")
    _check_hw(shape[-2], shape[-1], name, shape)

    if image.dtype == torch.uint8:
        out = (image[None] if image.ndim == 3 else image).to(torch.float32).div_(255)
    elif image.is_floating_point():
        with torch.no_grad():
            _check_range(image, name)
        out = image[None] if image.ndim == 3 else image
    else:
        raise TypeError(
            f"{name} must be a floating tensor in [0, 1] or uint8, got dtype {image.dtype}; "
            f"{_dtype_fix(str(image.dtype).removeprefix('torch.'), name, torch_=True)}"
        )
    return out, ImageSpec("torch", image.dtype, layout, c, None, image.device)


def _numpy_to_tensor(image: np.ndarray[Any, Any], name: str) -> tuple[Tensor, ImageSpec]:
    shape = tuple(image.shape)
    if image.ndim not in (2, 3):
        fix = (
            f"pass one image at a time, e.g. {name}[0]"
            if image.ndim == 4
            else "pass a (H, W) grey or (H, W, C) colour image"
        )
        raise ShapeError(f"{name} must have shape (H, W) or (H, W, C), got {shape}; {fix}")
    layout: Layout = "HW" if image.ndim == 2 else "HWC"
    c = 1 if image.ndim == 2 else shape[2]
    if c not in _CHANNELS:
        if c > 4 and shape[0] <= 4:
            fix = f"it looks channels-first (C, H, W): use np.moveaxis({name}, 0, -1)"
        else:
            fix = "pass a grey (1), RGB (3) or RGBA (4) image"
        raise ShapeError(
            f"{name} must have 1, 3 or 4 channels in the last axis (H, W, C), got {shape}; {fix}"
        )
    _check_hw(shape[0], shape[1], name, shape)

    src = image.dtype
    dtype = src.newbyteorder("=")  # the spec records the native-order dtype
    if src.kind == "u" and src.itemsize == 1:
        # Always copy: the caller's array may be read-only (np.asarray of a PIL image) or shared.
        chw = np.array(_as_chw(image), dtype=np.uint8, order="C")
        out = torch.from_numpy(chw).to(torch.float32).div_(255)
    elif src.kind == "f" and src.itemsize in (2, 4, 8):
        _check_range_numpy(image, name)
        target = np.float64 if src.itemsize == 8 else np.float32
        out = torch.from_numpy(np.array(_as_chw(image), dtype=target, order="C"))
    else:
        fix = _dtype_fix(src.name, name)
        raise TypeError(f"{name} must be uint8 or float16/32/64 in [0, 1], got dtype {src}; {fix}")
    return out[None], ImageSpec("numpy", dtype, layout, c)


def _pil_to_tensor(image: Image.Image, name: str) -> tuple[Tensor, ImageSpec]:
    mode = image.mode
    if mode in _PIL_DIRECT:
        read, out_mode = mode, _PIL_DIRECT[mode]
    elif mode == "LA":
        read, out_mode = "RGBA", "LA"
    elif mode == "P":
        read = "RGBA" if _palette_has_alpha(image) else "RGB"
        out_mode = read
    elif mode == "PA":
        read, out_mode = "RGBA", "RGBA"
    elif mode in _PIL_WIDE:
        raise TypeError(
            f"{name} must be a PIL image in mode L, RGB, RGBA, LA, P or PA, got mode {mode!r}, which has "
            f"no fixed [0, 1] scale; convert it yourself, e.g. np.asarray({name}, dtype=np.float32) / 65535 "
            "for 16-bit data"
        )
    else:
        fix = f'{name}.convert("L")' if mode == "1" else f'{name}.convert("RGB")'
        raise TypeError(
            f"{name} must be a PIL image in mode L, RGB, RGBA, LA, P or PA, got mode {mode!r}; use {fix}"
        )
    w, h = image.size
    if h < 2 or w < 2:
        raise ShapeError(
            f"{name} must be at least 2 x 2 pixels, got a PIL image of size (h, w) = {(h, w)}; "
            "pass a larger image"
        )
    arr = np.asarray(image if read == mode else image.convert(read))
    tensor, spec = _numpy_to_tensor(arr, name)
    return tensor, ImageSpec("pil", np.dtype(np.uint8), spec.layout, spec.channels, out_mode)


def _as_chw(image: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    return image[None] if image.ndim == 2 else np.moveaxis(image, -1, 0)


def _check_hw(h: int, w: int, name: str, shape: tuple[int, ...]) -> None:
    if h < 2 or w < 2:
        what = "is empty" if h == 0 or w == 0 else "is too small"
        raise ShapeError(
            f"{name} must be at least 2 x 2 pixels (H, W >= 2), got {shape}, which {what}; "
            "pass a larger image"
        )


def _check_range_numpy(image: np.ndarray[Any, Any], name: str) -> None:
    if not bool(np.isfinite(image).all()):
        raise ValueError(f"{name} contains NaN or inf; replace them (np.nan_to_num) or fix their source")
    lo, hi = float(image.min()), float(image.max())
    if lo < 0 or hi > 1:
        raise ValueError(_range_message(name, lo, hi, "np.clip"))


def _check_range(image: Tensor, name: str) -> None:
    if not all_finite(image):
        raise ValueError(f"{name} contains NaN or inf; replace them (torch.nan_to_num) or fix their source")
    lo, hi = float(image.min()), float(image.max())
    if lo < 0 or hi > 1:
        raise ValueError(_range_message(name, lo, hi, "torch.clamp"))


def _range_message(name: str, lo: float, hi: float, clip: str) -> str:
    fix = (
        f"divide by 255 if it is 0-255 data ({name} / 255)"
        if hi > 1
        else f"clip it to [0, 1] ({clip}) if the overshoot is rounding error"
    )
    return f"{name} must have float values in [0, 1], got values in [{lo:.4g}, {hi:.4g}]; {fix}"


def _dtype_fix(dtype: str, name: str, *, torch_: bool = False) -> str:
    if dtype == "bool":
        return f"convert a mask with {name}.{'to(torch.uint8)' if torch_ else 'astype(np.uint8)'} * 255"
    if dtype == "uint16":
        return (
            f"scale 16-bit data yourself, e.g. {name}.{'float()' if torch_ else 'astype(np.float32)'} / 65535"
        )
    if dtype.startswith("complex"):
        return "take the magnitude or real part first and scale it to [0, 1]"
    cast = "float()" if torch_ else "astype(np.float32)"
    return f"scale it to [0, 1] yourself, e.g. {name}.{cast} / 255 for 0-255 data"


def _palette_has_alpha(image: Image.Image) -> bool:
    palette = image.palette
    return "transparency" in image.info or (palette is not None and palette.mode == "RGBA")


# --- out of a tensor -----------------------------------------------------------------------


def _to_uint8(t: Tensor) -> Tensor:
    """Floating tensor in [0, 1] -> uint8 ``round(255 * x)``, computed in float32 at least."""
    if t.dtype in (torch.float16, torch.bfloat16):
        t = t.float()
    return t.mul(255).round_().clamp_(0, 255).to(torch.uint8)


def _tensor_to_numpy(tensor: Tensor, dtype: np.dtype[Any]) -> np.ndarray[Any, Any]:
    """``(1, C, H, W)`` floating tensor -> ``(H, W, C)`` contiguous numpy array of ``dtype``."""
    t = tensor.detach()[0].permute(1, 2, 0).to("cpu")
    if dtype == np.uint8:
        return np.ascontiguousarray(_to_uint8(t).numpy())
    wide = torch.float64 if t.dtype == torch.float64 else torch.float32  # numpy has no bfloat16
    return np.ascontiguousarray(t.clamp(0, 1).to(wide).numpy().astype(dtype, copy=False))


def _tensor_to_torch(tensor: Tensor, dtype: torch.dtype, spec: ImageSpec) -> Tensor:
    if dtype == torch.uint8:
        out = _to_uint8(tensor.detach()).to(spec.device)
    else:
        out = tensor.clamp(0, 1).to(device=spec.device, dtype=dtype)
    return out[0] if spec.layout == "CHW" else out
