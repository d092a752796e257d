"""Mesh networks: the paper's :class:`ObjectIRNet`, the shipped :class:`ObjectIRSmall`, their weights.

Every network follows the model protocol of :class:`objectir.Retargeter` (see
:class:`MeshNet`): ``model(image, out_size, boxes, valid) -> motion (B, U+1, V+1, 2)``.

Example:
    >>> from objectir.models import ObjectIRSmall
    >>> ObjectIRSmall(grid=(4, 4))(torch.rand(1, 3, 40, 60), (40, 30)).shape
    torch.Size([1, 5, 5, 2])
"""

from __future__ import annotations

from typing import Any

import torch  # noqa: F401  (used by the doctest)
from torch import nn

from .._checks import check_choice
from .objectir_net import INPUTS, MeshNet, ObjectIRNet, box_channels
from .resnet import Bottleneck, ResNet50Backbone, backbone_state_dict_keys, load_backbone_state_dict
from .small import ObjectIRSmall
from .weights import (
    DEFAULT,
    WEIGHTS,
    Weights,
    get_weights,
    load_checkpoint,
    save_weights,
    sha256_file,
    state_digest,
)

__all__ = [
    "ARCHS",
    "DEFAULT",
    "INPUTS",
    "WEIGHTS",
    "Bottleneck",
    "MeshNet",
    "ObjectIRNet",
    "ObjectIRSmall",
    "ResNet50Backbone",
    "Weights",
    "backbone_state_dict_keys",
    "box_channels",
    "build_model",
    "get_weights",
    "load_backbone_state_dict",
    "load_checkpoint",
    "load_model",
    "save_weights",
    "sha256_file",
    "state_digest",
]

#: Architectures by name (the ``arch`` of a weights file or checkpoint).
ARCHS: dict[str, type[MeshNet]] = {"objectir_net": ObjectIRNet, "objectir_small": ObjectIRSmall}


def build_model(arch: str, **config: Any) -> MeshNet:
    """An untrained network of architecture ``arch`` (``"objectir_net"`` or ``"objectir_small"``).

    Example:
        >>> build_model("objectir_small", grid=[4, 4]).grid
        (4, 4)
    """
    check_choice(arch, sorted(ARCHS), "arch")
    kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in config.items()}
    return ARCHS[arch](**kw)


def load_model(weights: str | Weights = "default", **kwargs: Any) -> nn.Module:
    """The network of registered ``weights`` (default :data:`DEFAULT`), checked and in eval mode.

    A path to a weights file written by :func:`save_weights` (``objectir export``) works too;
    its sha256 is then read from the ``.json`` next to it when there is one; without it, the
    tensors are checked against the digest stored in the file (``state_sha256``), and a file
    with neither loads with a warning that its integrity was not checked.

    Raises:
        ValueError: an unknown name, a file that is not an objectir weights file (garbage, a
            truncated file, another format), or one whose sha256 or digest does not match.
    """
    if isinstance(weights, str) and weights != "default" and weights not in WEIGHTS:
        from pathlib import Path

        p = Path(weights)
        if not p.is_file():
            raise ValueError(
                f"weights must be a registered name {['default', *WEIGHTS]} or a file, got {weights!r}"
            )
        import json

        from .weights import FORMAT, _unchecked_warning

        side = p.with_suffix(".json")
        sha = None
        if side.is_file():
            try:
                sha = json.loads(side.read_text()).get("sha256")
            except (OSError, json.JSONDecodeError, AttributeError) as err:
                raise ValueError(f"cannot read the sidecar {side} of {p}: {err}") from None
        data = load_checkpoint(p, sha)
        if data.get("format") != FORMAT or data.get("arch") not in ARCHS:
            raise ValueError(
                f"{p} is not an objectir weights file (format {data.get('format')!r}, arch "
                f"{data.get('arch')!r}); write one from a training checkpoint with `objectir export`"
            )
        if sha is None and "state_sha256" not in data:
            _unchecked_warning(p)
        weights = Weights(p.stem, str(p.resolve()), sha or sha256_file(p), str(data.get("arch")))
    return get_weights(weights).build(**kwargs)
