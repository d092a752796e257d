"""Drawing helpers for figures and debugging: meshes, boxes, side-by-side panels, image files.

Convention:
    - images ``(C, H, W)`` or ``(B, C, H, W)`` floating in [0, 1] with ``C`` 1 (grey),
      3 (RGB) or 4 (RGBA); results keep the input's layout, dtype and device, and the input
      is never modified;
    - points are ``(x, y)`` pixels, origin top-left; pixel ``(i, j)`` covers
      ``[j, j + 1) x [i, i + 1)``, so a drawn point colours the pixel that contains it, and a
      point on the right or bottom image border colours the last column or row;
    - colours are ``(r, g, b)`` in [0, 1]: grey images get their mean, RGBA images get
      alpha 1 where something is drawn.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor

from ._checks import ShapeError, check_finite, check_image, check_tensor
from .mesh import Mesh

__all__ = ["draw_boxes", "draw_mesh", "save_image", "side_by_side"]

_CHANNELS = (1, 3, 4)


def _batched(image: Tensor, name: str) -> tuple[Tensor, bool]:
    """``image`` checked and as ``(B, C, H, W)``, and whether it arrived as one ``(C, H, W)`` image."""
    img = check_image(image, name, channels=_CHANNELS, unbatched=True, fix=f"objectir.to_tensor({name})")
    return (img[None], True) if img.ndim == 3 else (img, False)


def _check_thickness(thickness: int) -> int:
    if isinstance(thickness, bool) or not isinstance(thickness, int) or thickness < 1:
        raise ValueError(f"thickness must be an int >= 1 (pixels), got {thickness!r}")
    return thickness


def _colour(color: Sequence[float], channels: int, like: Tensor) -> Tensor:
    """``(C,)`` fill values for ``color`` on an image with ``channels`` channels."""
    try:
        values = [float(c) for c in color]
    except (TypeError, ValueError):
        raise TypeError(f"color must be a sequence of 3 numbers (r, g, b), got {color!r}") from None
    if len(values) != 3 or not all(0.0 <= c <= 1.0 for c in values):
        raise ValueError(f"color must be 3 numbers (r, g, b) in [0, 1], got {tuple(color)!r}")
    if channels == 1:
        values = [sum(values) / 3]
    elif channels == 4:
        values = [*values, 1.0]
    return torch.tensor(values, dtype=like.dtype, device=like.device)


def _rasterise(p0: Tensor, p1: Tensor, size: tuple[int, int]) -> Tensor:
    """``(B, 1, H, W)`` bool mask of the pixels the segments ``p0 -> p1`` ``(B, S, 2)`` pass through.

    Each segment is sampled at most half a pixel apart, so the drawn line is 8-connected;
    sample points outside ``[0, w] x [0, h]`` are dropped.
    """
    h, w = size
    b = p0.shape[0]
    mask = torch.zeros(b * h * w, dtype=torch.bool, device=p0.device)
    if p0.shape[1] > 0:
        length = float((p1 - p0).norm(dim=-1).max())
        n = max(2, math.ceil(2 * length) + 1)
        t = torch.linspace(0, 1, n, device=p0.device, dtype=p0.dtype).view(1, 1, n, 1)
        pts = p0[:, :, None] + t * (p1 - p0)[:, :, None]  # (B, S, n, 2)
        x, y = pts[..., 0], pts[..., 1]
        keep = torch.isfinite(pts).all(-1) & (x >= 0) & (x <= w) & (y >= 0) & (y <= h)
        col = torch.floor(x.nan_to_num()).long().clamp(0, w - 1)
        row = torch.floor(y.nan_to_num()).long().clamp(0, h - 1)
        item = torch.arange(b, device=p0.device).view(b, 1, 1).expand_as(col)
        mask[((item * h + row) * w + col)[keep]] = True
    return mask.view(b, 1, h, w)


def _dilate(mask: Tensor, k: int) -> Tensor:
    """Grow a ``(B, 1, H, W)`` bool mask to ``k x k`` squares (an even ``k`` grows right/down)."""
    if k == 1:
        return mask
    lo, hi = k // 2, (k - 1) // 2  # output o reads input o - lo .. o + hi
    grown = F.max_pool2d(F.pad(mask.float(), (lo, hi, lo, hi)), k, stride=1)
    return grown > 0


def _paint(image: Tensor, mask: Tensor, colour: Tensor) -> Tensor:
    m = mask.to(image.dtype)
    return image * (1 - m) + colour.view(1, -1, 1, 1) * m


def draw_mesh(
    image: Tensor,
    mesh: Mesh,
    *,
    color: Sequence[float] = (1.0, 0.2, 0.2),
    thickness: int = 1,
    vertices: bool = True,
) -> Tensor:
    """Draw the edges (and vertices) of ``mesh`` over ``image``.

    Convention:
        ``image`` ``(C, H, W)`` or ``(B, C, H, W)`` floating in [0, 1], ``C`` in 1, 3, 4;
        ``mesh.size == (H, W)``. Each edge is sampled at most half a pixel apart and
        every sample colours the pixel that contains it (pixel ``(i, j)`` covers
        ``[j, j + 1) x [i, i + 1)``), which gives an 8-connected line from the pixel of one
        vertex to the other's; lines on the right or bottom border land on the last
        column or row.

    Args:
        image: the image the mesh lives on.
        mesh: batch 1 (shared) or ``B``.
        color: ``(r, g, b)`` in [0, 1]; grey images get its mean, RGBA alpha 1.
        thickness: line width in pixels (``thickness x thickness`` dilation; an even
            width grows right and down).
        vertices: also mark each vertex with a ``(thickness + 2)``-pixel square.

    Returns:
        A new tensor of the image's shape, dtype and device.

    Raises:
        ShapeError: wrong image shape or channels, a mesh on another size, or a mesh batch
            that matches neither 1 nor the image's.
        TypeError: a non-tensor or non-floating image, or a ``mesh`` that is not a Mesh.
        ValueError: a bad ``color`` or ``thickness``.

    Example:
        >>> out = draw_mesh(torch.zeros(3, 9, 9), Mesh.rigid(9, 9, grid=2), vertices=False)
        >>> out[0, 4].tolist() == [1.0] * 9, out[0, :, 4].tolist() == [1.0] * 9
        (True, True)
        >>> out[0, 2, 2].item(), out.shape
        (0.0, torch.Size([3, 9, 9]))
    """
    img, squeeze = _batched(image, "image")
    if not isinstance(mesh, Mesh):
        raise TypeError(f"mesh must be an objectir.Mesh, got {type(mesh).__name__}")
    k = _check_thickness(thickness)
    h, w = img.shape[-2:]
    if mesh.size != (h, w):
        raise ShapeError(
            f"mesh lives on an image of size {mesh.size} but image has size {(h, w)}; "
            f"rescale it with mesh.scale_to({h}, {w})"
        )
    b = img.shape[0]
    if mesh.batch_size not in (1, b):
        raise ShapeError(
            f"mesh has batch {mesh.batch_size}, image has {b}; they must match or the mesh must be 1"
        )
    colour = _colour(color, img.shape[1], img)
    verts = mesh.vertices.detach().to(device=img.device, dtype=torch.promote_types(mesh.dtype, torch.float32))
    verts = verts.expand(b, -1, -1, -1)
    p0 = torch.cat([verts[:, :, :-1].reshape(b, -1, 2), verts[:, :-1].reshape(b, -1, 2)], dim=1)
    p1 = torch.cat([verts[:, :, 1:].reshape(b, -1, 2), verts[:, 1:].reshape(b, -1, 2)], dim=1)
    mask = _dilate(_rasterise(p0, p1, (h, w)), k)
    if vertices:
        dots = verts.reshape(b, -1, 2)
        mask = mask | _dilate(_rasterise(dots, dots, (h, w)), k + 2)
    out = _paint(img, mask, colour)
    return out[0] if squeeze else out


def draw_boxes(
    image: Tensor,
    boxes: Tensor,
    *,
    color: Sequence[float] = (0.1, 0.9, 0.1),
    thickness: int = 2,
) -> Tensor:
    """Draw the outlines of ``[x1, y1, x2, y2]`` boxes over ``image``.

    Convention:
        ``image`` as in :func:`draw_mesh`; boxes in ``(x, y)`` pixels of that image. The
        outline runs through the pixels containing the box's edges (so the right edge
        ``x = x2`` colours column ``floor(x2)``, or the last column if ``x2 == W``).

    Args:
        image: ``(C, H, W)`` or ``(B, C, H, W)`` floating in [0, 1].
        boxes: ``(N, 4)`` (shared by every image) or ``(B, N, 4)``.
        color: ``(r, g, b)`` in [0, 1].
        thickness: line width in pixels (an even width grows right and down).

    Returns:
        A new tensor of the image's shape, dtype and device.

    Raises:
        ShapeError: wrong image or boxes shape, or a boxes batch that is not the image's.
        TypeError: a non-tensor or non-floating image, or non-tensor boxes.
        ValueError: non-finite boxes, a bad ``color`` or ``thickness``.

    Example:
        >>> out = draw_boxes(torch.zeros(1, 8, 8), torch.tensor([[1.0, 2.0, 6.0, 5.0]]), thickness=1)
        >>> (out[0] > 0).int()[1:7].tolist()  # doctest: +NORMALIZE_WHITESPACE
        [[0, 0, 0, 0, 0, 0, 0, 0],
         [0, 1, 1, 1, 1, 1, 1, 0],
         [0, 1, 0, 0, 0, 0, 1, 0],
         [0, 1, 0, 0, 0, 0, 1, 0],
         [0, 1, 1, 1, 1, 1, 1, 0],
         [0, 0, 0, 0, 0, 0, 0, 0]]
    """
    img, squeeze = _batched(image, "image")
    check_tensor(boxes, "boxes")
    k = _check_thickness(thickness)
    b = img.shape[0]
    bx = boxes[None] if boxes.ndim == 2 else boxes
    if bx.ndim != 3 or bx.shape[-1] != 4 or bx.shape[0] not in (1, b):
        raise ShapeError(
            f"boxes must have shape (N, 4) or ({b}, N, 4) for this image, got {tuple(boxes.shape)}; "
            "pass [x1, y1, x2, y2] pixels"
        )
    check_finite(bx, "boxes")
    colour = _colour(color, img.shape[1], img)
    bx = bx.detach().to(device=img.device, dtype=torch.promote_types(bx.dtype, torch.float32))
    bx = bx.expand(b, -1, -1)
    x1, y1, x2, y2 = bx.unbind(-1)
    tl, tr = torch.stack([x1, y1], -1), torch.stack([x2, y1], -1)
    br, bl = torch.stack([x2, y2], -1), torch.stack([x1, y2], -1)
    p0 = torch.cat([tl, tr, br, bl], dim=1)
    p1 = torch.cat([tr, br, bl, tl], dim=1)
    mask = _dilate(_rasterise(p0, p1, tuple(img.shape[-2:])), k)  # type: ignore[arg-type]
    out = _paint(img, mask, colour)
    return out[0] if squeeze else out


def _to_channels(img: Tensor, channels: int) -> Tensor:
    """Grey -> RGB(A) by repetition, RGB -> RGBA with alpha 1."""
    c = img.shape[1]
    if c == channels:
        return img
    if c == 1:
        img = img.expand(-1, 3, -1, -1)
    if channels == 4:
        img = torch.cat([img, torch.ones_like(img[:, :1])], dim=1)
    return img


def side_by_side(
    images: Sequence[Tensor], *, pad: int = 8, background: float = 1.0, height: int | None = None
) -> Tensor:
    """Concatenate images horizontally for comparison figures.

    Without ``height`` every image keeps its size and is centred vertically on the tallest
    one's height; with it every image is resized (bilinear, antialiased) to ``height``
    rows, keeping its aspect ratio. Grey images are repeated to RGB and RGB ones given
    alpha 1 when another panel has more channels.

    Convention:
        every image ``(C, H, W)``, or every image ``(B, C, H, W)`` with the same ``B``;
        floating in [0, 1], one dtype and device.

    Args:
        images: a list (or tuple) of the panels, left to right.
        pad: background columns between neighbouring panels.
        background: fill value of the padding (every channel, alpha included).
        height: common height in pixels, or ``None`` for the tallest panel's.

    Returns:
        ``(C, H, sum(widths) + pad * (len(images) - 1))`` (or with the batch axis).

    Raises:
        ShapeError: an empty list, mixed layouts or batches, or bad channel counts.
        TypeError: a non-tensor or non-floating panel, or mixed dtypes/devices.
        ValueError: a bad ``pad``, ``background`` or ``height``.

    Example:
        >>> side_by_side([torch.zeros(3, 4, 5), torch.zeros(1, 2, 6)], pad=2).shape
        torch.Size([3, 4, 13])
        >>> side_by_side([torch.zeros(3, 4, 5), torch.zeros(3, 8, 6)], height=2, pad=0).shape
        torch.Size([3, 2, 4])
    """
    if not isinstance(images, (list, tuple)) or len(images) == 0:
        raise ShapeError("images must be a non-empty list of (C, H, W) or (B, C, H, W) tensors")
    if isinstance(pad, bool) or not isinstance(pad, int) or pad < 0:
        raise ValueError(f"pad must be an int >= 0 (pixels), got {pad!r}")
    if not 0.0 <= float(background) <= 1.0:
        raise ValueError(f"background must be in [0, 1], got {background!r}")
    if height is not None and (isinstance(height, bool) or not isinstance(height, int) or height < 1):
        raise ValueError(f"height must be None or an int >= 1 (pixels), got {height!r}")
    panels = []
    for k, im in enumerate(images):
        img, _ = _batched(im, f"images[{k}]")
        first = images[0]
        if k > 0:
            if im.ndim != first.ndim or (im.ndim == 4 and im.shape[0] != first.shape[0]):
                raise ShapeError(
                    f"images[{k}] has shape {tuple(im.shape)} but images[0] has {tuple(first.shape)}; "
                    "use one layout, (C, H, W) or (B, C, H, W) with the same B, for every panel"
                )
            if im.dtype != first.dtype or im.device != first.device:
                raise TypeError(
                    f"images[{k}] is {im.dtype} on {im.device} but images[0] is {first.dtype} on "
                    f"{first.device}; convert them with .to(images[0])"
                )
        panels.append(img)
    squeeze = images[0].ndim == 3
    channels = max(p.shape[1] for p in panels)
    panels = [_to_channels(p, channels) for p in panels]
    if height is not None:
        resized = []
        for p in panels:
            h, w = p.shape[-2:]
            new_w = max(1, round(w * height / h))
            if (h, w) != (height, new_w):
                p = F.interpolate(
                    p, size=(height, new_w), mode="bilinear", align_corners=False, antialias=True
                )
            resized.append(p)
        panels = resized
    rows = max(p.shape[-2] for p in panels)
    pieces: list[Tensor] = []
    for k, p in enumerate(panels):
        if k > 0 and pad > 0:
            pieces.append(p.new_full((p.shape[0], channels, rows, pad), float(background)))
        top = (rows - p.shape[-2]) // 2
        bottom = rows - p.shape[-2] - top
        if top or bottom:
            p = F.pad(p, (0, 0, top, bottom), value=float(background))
        pieces.append(p)
    out = torch.cat(pieces, dim=-1)
    return out[0] if squeeze else out


def save_image(tensor: Tensor, path: str | os.PathLike[str]) -> None:
    """Write an image tensor to a PNG or JPEG file with PIL.

    Values are quantised to 8 bits by rounding; nothing is rescaled. The file is written
    atomically (a temporary file renamed over ``path``); JPEG at quality 95.

    Args:
        tensor: ``(C, H, W)`` or ``(1, C, H, W)`` floating in [0, 1]; ``C`` 1 (mode ``L``),
            3 (``RGB``) or 4 (``RGBA``, PNG only).
        path: file name ending in ``.png``, ``.jpg`` or ``.jpeg``.

    Raises:
        ShapeError: a batch of more than one image, or a bad shape.
        TypeError: a non-tensor or non-floating tensor.
        ValueError: values outside [0, 1], an unsupported suffix, or RGBA to JPEG.

    Example:
        >>> import os, tempfile
        >>> from PIL import Image
        >>> path = os.path.join(tempfile.mkdtemp(), "mesh.png")
        >>> save_image(draw_mesh(torch.zeros(3, 16, 24), Mesh.rigid(16, 24, grid=4)), path)
        >>> Image.open(path).size, Image.open(path).mode
        ((24, 16), 'RGB')
    """
    from ._io import write_image

    img, _ = _batched(tensor, "tensor")
    if img.shape[0] != 1:
        raise ShapeError(
            f"tensor must be one image (C, H, W) or (1, C, H, W), got {tuple(tensor.shape)}; "
            "save the items one by one (tensor[k])"
        )
    suffix = Path(path).suffix.lower()
    if suffix not in (".png", ".jpg", ".jpeg"):
        raise ValueError(f"path must end in .png, .jpg or .jpeg, got {os.fspath(path)!r}")
    c = img.shape[1]
    if c == 4 and suffix != ".png":
        raise ValueError(
            "JPEG has no alpha channel; save RGBA as .png or drop alpha with tensor[..., :3, :, :]"
        )
    data = img[0].detach()
    check_finite(data, "tensor")
    lo, hi = float(data.min()), float(data.max())
    if lo < -1e-4 or hi > 1 + 1e-4:
        raise ValueError(
            f"tensor must hold values in [0, 1], got [{lo:.4g}, {hi:.4g}]; clip it with tensor.clamp(0, 1)"
        )
    arr = (data.clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).cpu().numpy()
    write_image(path, arr[..., 0] if c == 1 else arr)  # mode L, RGB or RGBA from the shape; atomic
