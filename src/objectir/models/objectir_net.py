"""The Object-IR network (paper Sec. 3.1) and the model protocol it shares with every objectir mesh net.

:class:`MeshNet` is the base: it implements the model protocol of :class:`objectir.Retargeter`
around a tensor core :meth:`MeshNet.predict`, which subclasses define.

Model protocol (what :class:`objectir.Retargeter` calls)::

    motion = model(image, out_size, boxes, valid)

- ``image``: ``(B, C, h, w)`` float in [0, 1], the input at working resolution (about
  224 x 224 pixels of area, aspect kept);
- ``out_size``: ``(h', w')``, the output size at working resolution;
- ``boxes``: ``(B, N, 4)`` ``[x1, y1, x2, y2]`` object boxes in pixels of ``image`` (``N`` may
  be 0), ``valid``: their ``(B, N)`` bool mask (padded rows are ignored);
- returns the motion ``(B, U+1, V+1, 2)`` in pixels of the output (working resolution),
  relative to the rigid output mesh ``Mesh.rigid(h', w', grid)``: ``rigid + motion`` is the
  deformed mesh ``M_f``. For a reduction ``M_f`` is the target mesh (the input carries the
  rigid mesh); for an enlargement ``M_f`` scaled to the input size is the source mesh and the
  rigid output mesh the target (the paper's inverse deformation). The attribute
  ``enlargement = "inverse"`` says so.

Inside, :meth:`MeshNet.forward` resizes the image to the network's ``input_size``, expresses the
boxes in ``[0, 1]`` coordinates of the input, builds the condition vector ``cond`` =
``(log(w / h), log(h' / h), log(w' / w))`` (input aspect, height and width ratios) and calls
``predict(x, boxes, valid, cond)``, which returns the motion in *cell units* (x in units of
``w' / V``, y of ``h' / U``); ``forward`` multiplies by the cell size. ``predict`` has only tensor
arguments and a fixed input size, so it traces to TorchScript (see ``objectir export``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .._checks import ShapeError, check_grid, check_size, check_tensor
from .resnet import ResNet50Backbone, load_backbone_state_dict

__all__ = ["INPUTS", "MeshNet", "ObjectIRNet", "box_channels"]

#: The inputs a mesh net can be conditioned on.
INPUTS = ("image", "boxes", "ratio")

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def box_channels(boxes: Tensor, valid: Tensor, size: tuple[int, int]) -> Tensor:
    """Rasterise boxes into two ``size`` channels: the union of the boxes and their outlines.

    Each pixel holds the exact fraction of its area inside a box (anti-aliased, so a box
    edge inside a pixel still moves the channel); the union is the maximum over boxes; the
    outline is a one-pixel ring inside each box (it separates touching objects).

    Convention:
        ``boxes`` ``(B, N, 4)`` ``[x1, y1, x2, y2]`` in ``[0, 1]`` coordinates of the image
        (x / width, y / height); the channels span the same image at ``size = (h, w)`` pixels.

    Args:
        boxes: ``(B, N, 4)`` normalised boxes (``N`` may be 0).
        valid: ``(B, N)`` bool mask of the real rows.
        size: ``(h, w)`` of the channels.

    Returns:
        ``(B, 2, h, w)`` in [0, 1].

    Example:
        >>> ch = box_channels(torch.tensor([[[0.0, 0.0, 0.5, 1.0]]]), torch.tensor([[True]]), (4, 4))
        >>> ch[0, 0].sum(dim=0).tolist()
        [4.0, 4.0, 0.0, 0.0]
    """
    h, w = size
    b = boxes.shape[0]
    pad = boxes.new_zeros(b, 1, 4)
    bx = torch.cat([boxes, pad], 1)
    ok = torch.cat([valid, valid.new_zeros(b, 1)], 1).to(boxes.dtype)
    xs = torch.arange(w + 1, device=boxes.device, dtype=boxes.dtype) / w
    ys = torch.arange(h + 1, device=boxes.device, dtype=boxes.dtype) / h

    def cover(lo: Tensor, hi: Tensor, edges: Tensor, n: int) -> Tensor:  # (B, N) -> (B, N, n)
        left = torch.maximum(lo[..., None], edges[:-1])
        right = torch.minimum(hi[..., None], edges[1:])
        return (right - left).clamp(min=0) * n

    def area(x1: Tensor, y1: Tensor, x2: Tensor, y2: Tensor) -> Tensor:  # (B, N, h, w)
        return cover(y1, y2, ys, h)[..., :, None] * cover(x1, x2, xs, w)[..., None, :]

    x1, y1, x2, y2 = bx.unbind(-1)
    full = area(x1, y1, x2, y2)
    inner = area(x1 + 1.0 / w, y1 + 1.0 / h, x2 - 1.0 / w, y2 - 1.0 / h)
    k = ok[..., None, None]
    union = (full * k).amax(1)
    ring = ((full - inner).clamp(min=0) * k).amax(1)
    return torch.stack([union, ring], 1)


def _check_inputs(inputs: Sequence[str]) -> tuple[str, ...]:
    if isinstance(inputs, str) or not all(i in INPUTS for i in inputs) or len(set(inputs)) != len(inputs):
        raise ValueError(f"inputs must be distinct names from {INPUTS}, got {inputs!r}")
    return tuple(i for i in INPUTS if i in inputs)


class MeshNet(nn.Module):
    """Base class of objectir's mesh networks: the :class:`objectir.Retargeter` model protocol.

    Subclasses define :meth:`predict`; ``forward`` does the resizing, the box normalisation
    and the units (see the module docstring for the protocol).

    Args:
        grid: ``(U, V)`` quads of the mesh.
        input_size: ``(h, w)`` the image is resized to before :meth:`predict`.
        inputs: what the network is conditioned on, a subset of :data:`INPUTS`: ``"image"``
            (the pixels), ``"boxes"`` (channels rasterised from the object boxes by
            :func:`box_channels`) and ``"ratio"`` (the condition vector: input aspect and
            target height and width ratios).
        enlargement: how the motion of an enlargement is meant (only ``"inverse"``, the paper's).
            :class:`objectir.Retargeter` uses it for the network path whatever its own
            ``enlargement``; ``Retargeter(enlargement="forward")`` then warns on an enlargement.
    """

    arch = "mesh_net"

    def __init__(
        self,
        grid: tuple[int, int] | int = (8, 8),
        *,
        input_size: tuple[int, int] = (224, 224),
        inputs: Sequence[str] = ("image", "ratio"),
        enlargement: str = "inverse",
    ) -> None:
        super().__init__()
        self.grid = check_grid(grid)
        self.input_size = check_size(input_size, "input_size")
        self.inputs = _check_inputs(inputs)
        if enlargement != "inverse":
            raise ValueError(
                f"enlargement must be 'inverse' (the paper's inverse deformation), got {enlargement!r}"
            )
        self.enlargement = enlargement

    # ------------------------------------------------------------------ configuration
    def config(self) -> dict[str, Any]:
        """The keyword arguments that rebuild this network (stored in checkpoints and weights files)."""
        return {"grid": list(self.grid), "input_size": list(self.input_size), "inputs": list(self.inputs)}

    @property
    def num_outputs(self) -> int:
        u, v = self.grid
        return (u + 1) * (v + 1) * 2

    # ------------------------------------------------------------------ protocol
    def forward(
        self,
        image: Tensor,
        out_size: tuple[int, int],
        boxes: Tensor | None = None,
        valid: Tensor | None = None,
    ) -> Tensor:
        """Mesh motion for ``image`` ``(B, C, h, w)`` retargeted to ``out_size = (h', w')``.

        Convention:
            ``boxes`` ``(B, N, 4)`` pixels of ``image``; returns ``(B, U+1, V+1, 2)`` output
            pixels relative to ``Mesh.rigid(h', w', grid)`` (see the module docstring).

        Args:
            image: ``(B, C, h, w)`` float in [0, 1] (C = 3; 1 is repeated, 4 drops alpha).
            out_size: ``(h', w')``.
            boxes: ``(B, N, 4)`` object boxes, or ``None`` for none.
            valid: ``(B, N)`` bool, or ``None`` (all valid).

        Returns:
            ``(B, U+1, V+1, 2)`` motion in output pixels.

        Raises:
            ShapeError: wrong shapes. TypeError: non-tensor or non-floating image.
        """
        check_tensor(image, "image")
        if image.ndim != 4:
            raise ShapeError(
                f"image must have shape (B, C, H, W), got {tuple(image.shape)}; "
                "add a batch axis with image[None]"
            )
        if not image.is_floating_point():
            raise TypeError(
                f"image must be a floating tensor in [0, 1], got {image.dtype}; use image.float() / 255"
            )
        b, c, h, w = image.shape
        h2, w2 = check_size(out_size, "out_size")
        if boxes is None:
            boxes = image.new_zeros(b, 0, 4)
        check_tensor(boxes, "boxes")
        if boxes.ndim != 3 or boxes.shape[0] != b or boxes.shape[2] != 4:
            raise ShapeError(f"boxes must have shape (B, N, 4) with B = {b}, got {tuple(boxes.shape)}")
        if valid is None:
            valid = torch.ones(boxes.shape[:2], dtype=torch.bool, device=image.device)
        if tuple(valid.shape) != tuple(boxes.shape[:2]):
            raise ShapeError(
                f"valid must have shape {tuple(boxes.shape[:2])} to match boxes, got {tuple(valid.shape)}"
            )
        dt = image.dtype
        if "image" in self.inputs:
            x = image[:, :3] if c >= 3 else image.expand(b, 3, h, w)
            if (h, w) != self.input_size:
                x = F.interpolate(x, self.input_size, mode="bilinear", align_corners=False, antialias=True)
        else:
            x = image.new_zeros(b, 3, 1, 1)
        norm = boxes.to(dt) / boxes.new_tensor([w, h, w, h]).to(dt)
        norm = torch.where(valid[..., None].to(image.device), norm, torch.zeros_like(norm))
        cond = image.new_tensor([math.log(w / h), math.log(h2 / h), math.log(w2 / w)]).expand(b, 3)
        motion = self.predict(x, norm.clamp(0, 1), valid.to(image.device), cond)
        u, v = self.grid
        return motion * image.new_tensor([w2 / v, h2 / u])

    def predict(self, x: Tensor, boxes: Tensor, valid: Tensor, cond: Tensor) -> Tensor:
        """The tensor core: motion in cell units from the prepared inputs.

        Args:
            x: ``(B, 3, *input_size)`` image (``(B, 3, 1, 1)`` zeros when ``"image"`` is not an input).
            boxes: ``(B, N, 4)`` boxes in ``[0, 1]`` coordinates.
            valid: ``(B, N)`` bool.
            cond: ``(B, 3)`` ``(log(w / h), log(h' / h), log(w' / w))``.

        Returns:
            ``(B, U+1, V+1, 2)`` motion, x in units of ``w' / V`` and y of ``h' / U``.
        """
        raise NotImplementedError

    def _extras(
        self, boxes: Tensor, valid: Tensor, cond: Tensor, size: tuple[int, int], dtype: torch.dtype
    ) -> list[Tensor]:
        """The condition channels at ``size``: box channels and constant planes of ``cond``."""
        out = []
        b = boxes.shape[0]
        if "boxes" in self.inputs:
            out.append(box_channels(boxes.to(dtype), valid, size))
        if "ratio" in self.inputs:
            out.append(cond.to(dtype)[:, :, None, None].expand(b, 3, size[0], size[1]))
        return out


def _conv_relu(cin: int, cout: int) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(inplace=True)]


class ObjectIRNet(MeshNet):
    """The paper's network (Sec. 3.1): ResNet-50 features at 1/8, six convolutions, a regressor.

    ``input_size`` 224 x 224 -> ResNet-50 up to ``layer2`` (512 x 28 x 28) -> 6 conv 3 x 3 + ReLU
    layers with 2 x 2 max-pooling after the 2nd, 4th and 6th (128 x 3 x 3) -> flatten (1152) ->
    one fully connected layer -> ``(U+1) x (V+1) x 2`` vertex motions. The paper does not say how
    the target ratio enters; here the condition channels (``"ratio"``: three constant planes,
    ``"boxes"``: :func:`box_channels`) are concatenated to the backbone features. The regressor
    starts at zero (the rigid mesh, i.e. plain scaling) and outputs cell units (see
    :class:`MeshNet`). The backbone loads torchvision's ImageNet weights with
    :meth:`load_backbone_state_dict`; the input is normalised with ImageNet's mean and std.

    Args:
        grid: ``(U, V)`` quads (paper: 8 x 8).
        input_size: ``(h, w)`` network input (paper: 224 x 224).
        inputs: a subset of :data:`INPUTS` holding ``"image"`` (default ``("image", "ratio")``).
        backbone: ``"resnet50"`` or any ``nn.Module`` mapping ``(B, 3, h, w)`` to
            ``(B, C, h / 8, w / 8)`` (give ``backbone_channels`` and ``backbone_stride`` then).
        backbone_channels: ``C`` of a custom backbone.
        backbone_stride: its output stride (8 in the paper).
        widths: output channels of the six convolutions.

    Example:
        >>> net = ObjectIRNet(grid=(4, 4), input_size=(64, 64))
        >>> net(torch.rand(2, 3, 48, 80), (48, 40)).shape
        torch.Size([2, 5, 5, 2])
    """

    arch = "objectir_net"
    mean: Tensor
    std: Tensor

    def __init__(
        self,
        grid: tuple[int, int] | int = (8, 8),
        *,
        input_size: tuple[int, int] = (224, 224),
        inputs: Sequence[str] = ("image", "ratio"),
        backbone: str | nn.Module = "resnet50",
        backbone_channels: int | None = None,
        backbone_stride: int = 8,
        widths: Sequence[int] = (256, 256, 128, 128, 128, 128),
        enlargement: str = "inverse",
    ) -> None:
        super().__init__(grid, input_size=input_size, inputs=inputs, enlargement=enlargement)
        if "image" not in self.inputs:
            raise ValueError(
                f"ObjectIRNet needs 'image' among its inputs (its backbone reads pixels), got {inputs!r}"
            )
        if isinstance(backbone, str):
            if backbone != "resnet50":
                raise ValueError(f"backbone must be 'resnet50' or an nn.Module, got {backbone!r}")
            self.backbone: nn.Module = ResNet50Backbone()
            channels, stride = ResNet50Backbone.out_channels, ResNet50Backbone.stride
        elif isinstance(backbone, nn.Module):
            if backbone_channels is None:
                raise ValueError("a custom backbone needs backbone_channels (its output channels)")
            self.backbone, channels, stride = backbone, int(backbone_channels), int(backbone_stride)
        else:
            raise TypeError(f"backbone must be 'resnet50' or an nn.Module, got {type(backbone).__name__}")
        widths = tuple(int(c) for c in widths)
        if len(widths) != 6:
            raise ValueError(f"widths must give the channels of the 6 convolutions, got {widths!r}")
        self._backbone_name = backbone if isinstance(backbone, str) else "custom"
        self.widths = widths
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        extra = 2 * ("boxes" in self.inputs) + 3 * ("ratio" in self.inputs)
        layers: list[nn.Module] = []
        cin = channels + extra
        for k, cout in enumerate(widths):
            layers += _conv_relu(cin, cout)
            cin = cout
            if k % 2 == 1:
                layers.append(nn.MaxPool2d(2, 2))
        self.head = nn.Sequential(*layers)
        fh, fw = (math.ceil(s / stride) for s in self.input_size)
        for _ in range(3):
            fh, fw = fh // 2, fw // 2
        if fh < 1 or fw < 1:
            raise ValueError(
                f"input_size {self.input_size} is too small for 3 poolings after stride {stride}"
            )
        self.feature_size = (fh, fw)
        self.regressor = nn.Linear(widths[-1] * fh * fw, self.num_outputs)
        nn.init.zeros_(self.regressor.weight)
        nn.init.zeros_(self.regressor.bias)

    def config(self) -> dict[str, Any]:
        cfg = super().config()
        if self._backbone_name != "resnet50":
            raise ValueError(
                "a network with a custom backbone cannot be rebuilt from its config; save its state_dict"
            )
        cfg.update(backbone="resnet50", widths=list(self.widths))
        return cfg

    def load_backbone_state_dict(self, state_dict: Any, *, strict: bool = True) -> list[str]:
        """Load torchvision ResNet-50 weights into the backbone (see :func:`load_backbone_state_dict`)."""
        return load_backbone_state_dict(self.backbone, state_dict, strict=strict)

    def predict(self, x: Tensor, boxes: Tensor, valid: Tensor, cond: Tensor) -> Tensor:
        f = self.backbone((x - self.mean.to(x)) / self.std.to(x))
        size = (int(f.shape[-2]), int(f.shape[-1]))
        f = torch.cat([f, *self._extras(boxes, valid, cond, size, f.dtype)], 1)
        f = self.head(f).flatten(1)
        u, v = self.grid
        out: Tensor = self.regressor(f)
        return out.view(-1, u + 1, v + 1, 2)
