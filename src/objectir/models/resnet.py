"""ResNet-50 up to ``layer2``: the feature extractor of Object-IR (paper Sec. 3.1), 1/8 resolution.

Written here so objectir does not depend on torchvision, with torchvision's parameter names
(``conv1``, ``bn1``, ``layer1.0.conv1``, ``layer1.0.downsample.0``, ...) and its layout (ResNet v1.5:
the stride of a bottleneck sits on its 3 x 3 convolution), so the first stages of torchvision's
ImageNet ResNet-50 weights load unchanged with :func:`load_backbone_state_dict`.

Convention:
    input ``(B, 3, H, W)`` normalised as the weights expect (ImageNet mean and std for
    torchvision's); output ``(B, 512, ceil(H / 8), ceil(W / 8))``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

__all__ = ["Bottleneck", "ResNet50Backbone", "backbone_state_dict_keys", "load_backbone_state_dict"]

#: The stages kept, as torchvision names them: (name, blocks, width, stride).
_STAGES = (("layer1", 3, 64, 1), ("layer2", 4, 128, 2))


class Bottleneck(nn.Module):
    """torchvision's ResNet bottleneck: 1x1 -> 3x3 (stride) -> 1x1 (x4 channels), plus a shortcut.

    Args:
        inplanes: input channels.
        planes: width of the block (output channels ``4 * planes``).
        stride: stride of the 3 x 3 convolution.
        downsample: shortcut projection (``None``: identity).
    """

    expansion = 4

    def __init__(
        self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None
    ) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * self.expansion, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return torch.relu(out + identity)


def _stage(inplanes: int, blocks: int, planes: int, stride: int) -> nn.Sequential:
    """A torchvision ResNet stage: ``blocks`` bottlenecks, the first one with stride and shortcut."""
    layers: list[nn.Module] = []
    for k in range(blocks):
        s = stride if k == 0 else 1
        down = None
        if k == 0 and (s != 1 or inplanes != planes * Bottleneck.expansion):
            down = nn.Sequential(
                nn.Conv2d(inplanes, planes * Bottleneck.expansion, 1, stride=s, bias=False),
                nn.BatchNorm2d(planes * Bottleneck.expansion),
            )
        layers.append(Bottleneck(inplanes, planes, s, down))
        inplanes = planes * Bottleneck.expansion
    return nn.Sequential(*layers)


class ResNet50Backbone(nn.Module):
    """The stem, ``layer1`` and ``layer2`` of ResNet-50: 512 channels at 1/8 of the input size.

    Convention:
        ``(B, 3, H, W)`` -> ``(B, 512, ceil(H / 8), ceil(W / 8))``; no normalisation inside
        (the caller applies the mean and std its weights were trained with).

    Args:
        in_channels: input channels (3 for torchvision's weights).

    Example:
        >>> ResNet50Backbone()(torch.rand(1, 3, 64, 96)).shape
        torch.Size([1, 512, 8, 12])
    """

    out_channels = 512
    stride = 8

    def __init__(self, in_channels: int = 3) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, 64, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        self.layer1 = _stage(64, *_STAGES[0][1:])
        self.layer2 = _stage(64 * Bottleneck.expansion, *_STAGES[1][1:])
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        for m in self.modules():  # zero-init the last BN of each block, as torchvision's zero_init_residual
            if isinstance(m, Bottleneck):
                nn.init.zeros_(m.bn3.weight)

    def forward(self, x: Tensor) -> Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        out: Tensor = self.layer2(self.layer1(x))
        return out


def backbone_state_dict_keys(module: nn.Module | None = None) -> list[str]:
    """The state-dict keys a backbone takes from a torchvision ResNet-50 checkpoint (in order)."""
    return list((module or ResNet50Backbone()).state_dict().keys())


def load_backbone_state_dict(
    backbone: nn.Module, state_dict: Mapping[str, Tensor] | str | Path, *, strict: bool = True
) -> list[str]:
    """Load the ``conv1``/``bn1``/``layer1``/``layer2`` entries of a torchvision ResNet-50 state dict.

    The later stages (``layer3``, ``layer4``) and the classifier (``fc``) are skipped; a
    ``"module."`` or ``"backbone."`` prefix (DataParallel, detection models) is stripped.

    Args:
        backbone: a :class:`ResNet50Backbone` (or a module holding one as ``.backbone``).
        state_dict: the mapping, or the path of a ``.pth`` file holding it (read with
            ``torch.load(..., weights_only=True)``; nothing in it is executed).
        strict: raise when a backbone key is missing or has another shape.

    Returns:
        The keys of ``state_dict`` that were skipped.

    Raises:
        KeyError: with ``strict``, a backbone parameter the state dict does not hold.
        ValueError: a parameter whose shape differs.

    Example:
        >>> src = ResNet50Backbone()
        >>> sd = dict(src.state_dict(), **{"fc.weight": torch.zeros(1000, 2048)})
        >>> load_backbone_state_dict(ResNet50Backbone(), sd)
        ['fc.weight']
    """
    target = getattr(backbone, "backbone", backbone)
    if not isinstance(target, nn.Module):
        raise TypeError(f"backbone must be an nn.Module, got {type(backbone).__name__}")
    if isinstance(state_dict, (str, Path)):
        loaded: Any = torch.load(state_dict, map_location="cpu", weights_only=True)
        if isinstance(loaded, Mapping) and "state_dict" in loaded:
            loaded = loaded["state_dict"]
        state_dict = loaded
    if not isinstance(state_dict, Mapping):
        raise TypeError(f"state_dict must be a mapping of names to tensors, got {type(state_dict).__name__}")
    clean: dict[str, Tensor] = {}
    for k, v in state_dict.items():
        clean[_strip(k)] = v
    own = target.state_dict()
    missing = [k for k in own if k not in clean]
    if missing and strict:
        raise KeyError(
            f"state_dict lacks {len(missing)} backbone entries, e.g. {missing[:3]}; "
            "pass torchvision's resnet50 state dict (or strict=False)"
        )
    for k in own:
        if k in clean and tuple(clean[k].shape) != tuple(own[k].shape):
            raise ValueError(
                f"state_dict[{k!r}] has shape {tuple(clean[k].shape)}, expected {tuple(own[k].shape)}"
            )
    target.load_state_dict({k: clean[k] for k in own if k in clean}, strict=strict)
    return [k for k in state_dict if _strip(k) not in own]


def _strip(k: str) -> str:
    for prefix in ("module.", "backbone.", "body."):
        if k.startswith(prefix):
            k = k[len(prefix) :]
    return k
