"""Retargeting as a transform for PyTorch data pipelines: :class:`Retarget`.

``Retarget(0.5)`` is an ``nn.Module`` that takes what a dataset or a ``torchvision.transforms.v2``
pipeline hands over, an image or an ``(image, target)`` sample, and returns the same structure with
the image retargeted and its annotations moved with it: boxes through the meshes
(:func:`objectir.map_boxes`), masks warped by the same meshes (nearest sampling) and keypoints
mapped point by point (:func:`objectir.map_points`). It needs no torchvision; when torchvision is
installed, ``tv_tensors`` (``Image``, ``BoundingBoxes`` in any axis-aligned format, ``Mask``,
``KeyPoints``) come back as the same ``tv_tensors`` with the new ``canvas_size``.

Convention:
    Images: torch ``(C, H, W)`` / ``(B, C, H, W)`` float in [0, 1] or uint8 (also numpy and PIL,
    as :func:`objectir.to_tensor` reads them), returned in the input's type, dtype and layout.
    ``ratio`` is target width / source width (a pair is ``(height_ratio, width_ratio)``). Boxes
    ``(N, 4)`` ``[x1, y1, x2, y2]`` input pixels (torchvision's ``XYXY``); masks ``(N, H, W)`` or
    ``(H, W)``; keypoints ``(..., 2)`` ``(x, y)`` pixels, or ``(..., 3)`` with a visibility column
    that is kept. For a batch ``(B, C, H, W)`` with ``B > 1`` each annotation is a list of ``B``
    per-image entries.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from ._checks import ShapeError, as_boxes, check_positive, check_size
from ._convert import from_tensor, to_tensor
from .mesh import Mesh
from .methods import get_method
from .retarget import Retargeter, RetargetResult, target_size
from .warp import map_points, warp_image

__all__ = ["Retarget"]

#: Box formats :class:`Retarget` maps (torchvision's axis-aligned ``BoundingBoxFormat`` names).
_BOX_FORMATS = ("XYXY", "XYWH", "CXCYWH")


def _is_tv(x: Any) -> bool:
    """Whether ``x`` is a torchvision ``tv_tensor`` (checked without importing torchvision)."""
    return isinstance(x, Tensor) and type(x).__module__.startswith("torchvision.")


def _plain(x: Any) -> Any:
    """A tensor subclass (``tv_tensors``) as a plain tensor, without a copy; anything else as it is."""
    return x.as_subclass(Tensor) if isinstance(x, Tensor) and type(x) is not Tensor else x


def _rewrap(out: Tensor, like: Any, **meta: Any) -> Any:
    """``out`` as the ``tv_tensor`` type of ``like`` (with ``meta`` overriding its metadata)."""
    if not _is_tv(like):
        return out
    from torchvision import tv_tensors

    return tv_tensors.wrap(out, like=like, **meta)


def _box_format(boxes: Any, name: str) -> str:
    fmt = getattr(boxes, "format", None)
    if fmt is None:
        return "XYXY"
    label = str(getattr(fmt, "name", fmt)).upper()
    if label not in _BOX_FORMATS:
        raise ValueError(
            f"{name} has format {label}; Retarget maps axis-aligned boxes ({', '.join(_BOX_FORMATS)}) "
            "only; convert them, e.g. with torchvision.transforms.v2.ConvertBoundingBoxFormat('XYXY')"
        )
    return label


def _to_xyxy(b: Tensor, fmt: str) -> Tensor:
    if fmt == "XYWH":
        x, y, w, h = b.unbind(-1)
        return torch.stack([x, y, x + w, y + h], -1)
    if fmt == "CXCYWH":
        cx, cy, w, h = b.unbind(-1)
        return torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], -1)
    return b


def _from_xyxy(b: Tensor, fmt: str) -> Tensor:
    x1, y1, x2, y2 = b.unbind(-1)
    if fmt == "XYWH":
        return torch.stack([x1, y1, x2 - x1, y2 - y1], -1)
    if fmt == "CXCYWH":
        return torch.stack([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1], -1)
    return b


def _is_sequence_of_arrays(value: Any) -> bool:
    """A list or tuple of per-image arrays (tensors or numpy), as batches pass annotations."""
    return (
        isinstance(value, (list, tuple))
        and len(value) > 0
        and all(isinstance(x, (Tensor, np.ndarray)) for x in value)
    )


def _float_like(out: Tensor, like: Tensor) -> Tensor:
    """``out`` on ``like``'s device, in ``like``'s dtype when floating (else float32)."""
    return out.to(device=like.device, dtype=like.dtype if like.is_floating_point() else torch.float32)


class Retarget(nn.Module):
    """Retarget an image and move its boxes, masks and keypoints with it (a pipeline transform).

    Takes one of

    - an image: a torch ``(C, H, W)`` / ``(B, C, H, W)`` tensor (float in [0, 1] or uint8), a
      ``tv_tensors.Image``, a numpy array or a PIL image;
    - a tuple or list ``(image, target, ...)``: each dict after the image has its
      ``boxes_key``, ``masks_key`` and ``keypoints_key`` entries moved, other items pass through
      (so ``(image, label)`` classification samples work too);
    - a dict ``{image_key: image, boxes_key: boxes, ...}``;

    and returns the same structure (new dicts and tuples; the inputs are not modified) with the
    image retargeted to ``ratio`` or ``size``. With boxes, the meshes protect them (as
    ``retarget(..., boxes=...)``); without, the retargeter's detector finds the objects. Boxes
    are mapped with :func:`objectir.map_boxes` and returned in their dtype when it is floating
    (float32 otherwise); masks are warped by the same meshes with nearest sampling (their dtype
    kept); keypoints are mapped with :func:`objectir.map_points` (points outside the image are
    extrapolated). Called with several arguments (as ``torchvision.transforms.v2.Compose`` calls
    a transform on an unpacked sample) it returns a tuple.

    Differentiable like :class:`objectir.Retargeter`, which it runs: an image or boxes that
    require grad get gradients (wrap the call in ``torch.no_grad()`` for pure inference). Put
    it before any normalisation: the image must be in [0, 1] (or uint8).

    Convention:
        ``ratio`` is target width / source width, or ``(height_ratio, width_ratio)``; ``size`` is
        ``(h, w)`` pixels. Boxes ``(N, 4)`` ``[x1, y1, x2, y2]`` pixels of the input (other
        axis-aligned formats of a ``tv_tensors.BoundingBoxes`` are converted and restored);
        masks ``(N, H, W)`` or ``(H, W)``; keypoints ``(..., 2)`` ``(x, y)`` or ``(..., 3)``
        ``(x, y, visibility)``. For a batch with ``B > 1`` each annotation is a list of ``B``
        per-image entries.

    Args:
        ratio: target width / source width, or ``(height_ratio, width_ratio)``.
        size: ``(h, w)`` output size instead of ``ratio``.
        method: as in :func:`objectir.retarget` (``"auto"`` by default; what it runs is described
            in ``docs/retargeting.md``, "What method="auto" runs").
        boxes_key, image_key, masks_key, keypoints_key: the dict keys read and written.
        retargeter: a configured :class:`objectir.Retargeter` (then ``grid``, ``detector`` and
            ``enlargement`` are its own).
        grid: ``(U, V)`` mesh quads.
        detector: object source when a sample has no boxes (see :mod:`objectir.detect`).
        enlargement: ``"inverse"`` (the paper's) or ``"forward"``.

    Raises:
        ValueError: bad ``ratio``, ``size`` or ``method``; boxes outside the image, degenerate, or in
            a rotated format.
        ShapeError: annotations of the wrong shape or count.
        TypeError: an unsupported image type.

    Example:
        >>> t = Retarget(0.5)
        >>> torch.nn.Sequential(t)(torch.rand(3, 40, 60)).shape
        torch.Size([3, 40, 30])
        >>> img, target = t(torch.rand(3, 40, 60), {"boxes": torch.tensor([[10.0, 5.0, 30.0, 35.0]])})
        >>> img.shape, target["boxes"].shape
        (torch.Size([3, 40, 30]), torch.Size([1, 4]))
    """

    def __init__(
        self,
        ratio: float | Sequence[float] | None = None,
        size: tuple[int, int] | None = None,
        *,
        method: str = "auto",
        boxes_key: str = "boxes",
        image_key: str = "image",
        masks_key: str = "masks",
        keypoints_key: str = "keypoints",
        retargeter: Retargeter | None = None,
        grid: tuple[int, int] | int = (8, 8),
        detector: Any = "default",
        enlargement: str = "inverse",
    ) -> None:
        super().__init__()
        if (ratio is None) == (size is None):
            raise ValueError("give exactly one of ratio (e.g. 0.5 or (1.0, 0.5)) and size=(h, w)")
        if size is not None:
            size = check_size(size, "size")
        else:  # checked now rather than at the first sample (target_size checks it again there)
            pair = ratio if isinstance(ratio, (tuple, list)) else (ratio,)
            if isinstance(ratio, (bool, str)) or len(pair) not in (1, 2):
                raise ValueError(
                    "ratio must be a number (width ratio) or a pair (height_ratio, width_ratio), "
                    f"got {ratio!r}"
                )
            for r in pair:
                check_positive(r, "ratio")
        get_method(method)  # an unknown method raises ValueError naming the registered ones
        if retargeter is not None and not isinstance(retargeter, Retargeter):
            raise TypeError(f"retargeter must be an objectir.Retargeter, got {type(retargeter).__name__}")
        self.ratio = ratio
        self.size = size
        self.method = method
        self.boxes_key, self.image_key = boxes_key, image_key
        self.masks_key, self.keypoints_key = masks_key, keypoints_key
        self.retargeter = (
            retargeter
            if retargeter is not None
            else Retargeter(grid=grid, detector=detector, enlargement=enlargement)
        )

    def forward(self, *inputs: Any) -> Any:
        """Retarget one sample (see the class docstring); several arguments come back as a tuple."""
        if not inputs:
            raise TypeError("Retarget needs a sample: an image, (image, target) or a dict with an image")
        sample = inputs[0] if len(inputs) == 1 else inputs
        if isinstance(sample, Mapping):
            if self.image_key not in sample:
                raise KeyError(
                    f"the sample dict has no {self.image_key!r} entry (keys: {sorted(map(str, sample))}); "
                    "set Retarget(image_key=...)"
                )
            image, updates = self._run(sample[self.image_key], sample)
            return {**sample, self.image_key: image, **updates}
        if isinstance(sample, (tuple, list)):
            if not sample:
                raise TypeError("Retarget got an empty sample; pass (image, target)")
            anns = [x for x in sample[1:] if isinstance(x, Mapping)]
            if len(anns) > 1:
                raise ValueError("Retarget got several target dicts after the image; pass one")
            image, updates = self._run(sample[0], anns[0] if anns else None)
            rest = [{**x, **updates} if isinstance(x, Mapping) else x for x in sample[1:]]
            return type(sample)([image, *rest]) if isinstance(sample, list) else (image, *rest)
        return self._run(sample, None)[0]

    # ------------------------------------------------------------------ one image + annotations
    def _run(self, image: Any, ann: Mapping[Any, Any] | None) -> tuple[Any, dict[Any, Any]]:
        tensor, spec = to_tensor(_plain(image), name="image")
        b, _, h, w = tensor.shape
        size = target_size((h, w), self.ratio, self.size)
        ann = ann or {}
        boxes_in = ann.get(self.boxes_key)
        box_list = fmts = None
        if boxes_in is not None:
            items = self._per_item(boxes_in, b, self.boxes_key)
            fmts = [_box_format(bx, self.boxes_key) for bx in items]
            box_list = []
            for i, (bx, fmt) in enumerate(zip(items, fmts, strict=True)):
                t = _plain(bx) if isinstance(bx, Tensor) else torch.as_tensor(bx, dtype=torch.float64)
                t = t if t.is_floating_point() else t.to(torch.float64)
                name = self.boxes_key if b == 1 else f"{self.boxes_key}[{i}]"
                box_list.append(as_boxes(_to_xyxy(t, fmt), (h, w), name, keep_graph=True))
        res = self.retargeter(tensor, size, box_list, method=self.method)
        out_image = _rewrap(from_tensor(res.tensor, spec), image)
        updates: dict[Any, Any] = {}
        if boxes_in is not None and fmts is not None:
            items = self._per_item(boxes_in, b, self.boxes_key)
            mapped = [
                self._box_out(res.mapped_boxes[i], bx, fmt, size)
                for i, (bx, fmt) in enumerate(zip(items, fmts, strict=True))
            ]
            updates[self.boxes_key] = self._pack(mapped, boxes_in)
        masks_in = ann.get(self.masks_key)
        if masks_in is not None:
            items = self._per_item(masks_in, b, self.masks_key)
            warped = [self._mask_out(m, res, i, (h, w), size) for i, m in enumerate(items)]
            updates[self.masks_key] = self._pack(warped, masks_in)
        kps_in = ann.get(self.keypoints_key)
        if kps_in is not None:
            items = self._per_item(kps_in, b, self.keypoints_key)
            moved = [self._points_out(k, res, i, size) for i, k in enumerate(items)]
            updates[self.keypoints_key] = self._pack(moved, kps_in)
        return out_image, updates

    @staticmethod
    def _per_item(value: Any, batch: int, name: str) -> list[Any]:
        """One annotation per image: the value itself for one image, a list of ``batch`` otherwise."""
        if _is_sequence_of_arrays(value):
            if len(value) != batch:
                raise ShapeError(f"{name} must hold one entry per image: {batch} expected, got {len(value)}")
            return list(value)
        if batch != 1:
            raise ShapeError(
                f"{name} must be a list of {batch} per-image entries for a batch of {batch} images, "
                f"got {type(value).__name__}"
            )
        return [value]

    @staticmethod
    def _pack(items: list[Any], like: Any) -> Any:
        """Per-image results in the container the annotation came in."""
        if _is_sequence_of_arrays(like):
            return type(like)(items)
        return items[0]

    @staticmethod
    def _box_out(mapped: Tensor, like: Any, fmt: str, size: tuple[int, int]) -> Any:
        ref = _plain(like) if isinstance(like, Tensor) else torch.zeros(0, dtype=torch.float64)
        out = _float_like(_from_xyxy(mapped, fmt), ref)
        return _rewrap(out, like, canvas_size=size)

    @staticmethod
    def _mask_out(
        mask: Any, res: RetargetResult, i: int, in_size: tuple[int, int], size: tuple[int, int]
    ) -> Any:
        m = _plain(mask) if isinstance(mask, Tensor) else torch.as_tensor(mask)
        if m.ndim < 2 or tuple(m.shape[-2:]) != in_size:
            raise ShapeError(
                f"masks must have shape (N, H, W) or (H, W) with (H, W) = {in_size}, the image's, "
                f"got {tuple(m.shape)}"
            )
        exact = m.dtype in (torch.int32, torch.int64, torch.float64)  # values float32 cannot hold
        dt = torch.float64 if exact else res.tensor.dtype
        src, tgt = res.source_mesh[i].to(dt), res.target_mesh[i].to(dt)
        flat = m.reshape(1, -1, *in_size).to(device=src.device, dtype=dt)
        if flat.shape[1] == 0:
            out = flat.new_zeros(1, 0, *size)
        else:
            out = warp_image(flat, src, tgt, mode="nearest", padding_mode="zeros")
        out = out.reshape(*m.shape[:-2], *size)
        out = out.to(m.dtype) if m.is_floating_point() else out.round().to(m.dtype)
        return _rewrap(out.to(m.device), mask)

    @staticmethod
    def _points_out(points: Any, res: RetargetResult, i: int, size: tuple[int, int]) -> Any:
        k = _plain(points) if isinstance(points, Tensor) else torch.as_tensor(points)
        if k.ndim < 1 or k.shape[-1] not in (2, 3):
            raise ShapeError(
                "keypoints must have shape (..., 2) (x, y) or (..., 3) (x, y, visibility), "
                f"got {tuple(k.shape)}"
            )
        src: Mesh = res.source_mesh[i]
        tgt: Mesh = res.target_mesh[i]
        xy = k[..., :2].reshape(1, -1, 2).to(device=src.device, dtype=src.dtype)
        if xy.shape[1] > 0:
            xy = map_points(xy, src, tgt)
        out = _float_like(xy.reshape(*k.shape[:-1], 2), k)
        if k.shape[-1] == 3:
            out = torch.cat([out, k[..., 2:].to(out)], -1)
        return _rewrap(out, points, canvas_size=size)

    def extra_repr(self) -> str:
        target = f"ratio={self.ratio!r}" if self.size is None else f"size={self.size!r}"
        return f"{target}, method={self.method!r}, boxes_key={self.boxes_key!r}"
