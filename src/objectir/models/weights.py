"""Weights registry of the shipped mesh networks (torchvision's weights API, kept small).

A :class:`Weights` entry names a file inside the package (``objectir/data/``), its sha256, the
architecture and the metadata (licence, training data, recipe, input size, measured quality).
Nothing loads at import and nothing is ever downloaded: :meth:`Weights.build` reads the file
when asked, checks its sha256 and opens it with ``torch.load(..., weights_only=True)``, so a
weights file is never a pickle that runs code.

Weights file format (written by :func:`save_weights`, read by :func:`load_checkpoint`): a dict
``{"format": "objectir-weights/1", "arch": str, "config": dict, "state_dict": dict,
"state_sha256": str}`` of plain types and tensors. ``state_sha256`` (:func:`state_digest`) lets a
weights file be checked even without its ``.json`` sidecar; files written before it existed lack it.

Example:
    >>> DEFAULT.name, DEFAULT.meta["input_size"]
    ('objectir_small_v1', [64, 64])
"""

from __future__ import annotations

import hashlib
import json
import pickle
import warnings
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import torch
from torch import nn

from .._io import atomic_write, check_writable, write_text

__all__ = [
    "DEFAULT",
    "WEIGHTS",
    "Weights",
    "get_weights",
    "load_checkpoint",
    "save_weights",
    "sha256_file",
    "state_digest",
]

FORMAT = "objectir-weights/1"


def sha256_file(path: str | Path) -> str:
    """The hex sha256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_checkpoint(
    path: str | Path, sha256: str | None = None, *, map_location: Any = "cpu"
) -> dict[str, Any]:
    """Read a weights or training checkpoint file safely.

    Args:
        path: the file.
        sha256: the expected hex digest (``None``: not checked).
        map_location: passed to ``torch.load``.

    Returns:
        The dict stored in the file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the sha256 differs (a corrupted or substituted file), the file is not one
            ``torch.load(..., weights_only=True)`` reads (garbage, a truncated file, a pickle of
            arbitrary objects), or it does not hold a dict.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"weights file {path} does not exist")
    if sha256 is not None:
        got = sha256_file(path)
        if got != sha256:
            raise ValueError(
                f"sha256 of {path} is {got}, expected {sha256}: the file is corrupted or not the one "
                "registered; reinstall objectir or re-export the weights"
            )
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, pickle.UnpicklingError, EOFError, zipfile.BadZipFile, ValueError, KeyError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(
            f"{path} is not a weights or checkpoint file objectir can read safely (torch.load with "
            f"weights_only=True failed: {first}); it may be truncated, corrupted or not a torch file"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a dict, got {type(data).__name__}")
    return data


def state_digest(state_dict: Mapping[str, Any]) -> str:
    """The hex sha256 of a state dict's names, dtypes, shapes and bytes (in name order).

    Stored in a weights file as ``state_sha256``, it checks the tensors a file holds even when
    the ``.json`` sidecar (with the file's own sha256) is missing.
    """
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name]
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def save_weights(
    model: nn.Module,
    path: str | Path,
    *,
    meta: Mapping[str, Any] | None = None,
    overwrite: bool = True,
) -> str:
    """Write ``model`` (a :class:`objectir.models.MeshNet`) in the weights format, atomically.

    A JSON file with the metadata, the sha256 and the size is written next to it
    (``path`` with suffix ``.json``), atomically too. Both are checked before anything is
    written: ``path`` must not itself end in ``.json``, and with ``overwrite=False`` neither file
    may exist.

    Returns:
        The sha256 of the written file.

    Raises:
        TypeError: ``model`` is not a :class:`objectir.models.MeshNet`.
        ValueError: ``path`` ends in ``.json`` (the name of the metadata sidecar).
        FileExistsError: ``overwrite`` is false and the file or its sidecar exists.
    """
    config = getattr(model, "config", None)
    arch = getattr(model, "arch", None)
    if not callable(config) or not isinstance(arch, str):
        raise TypeError(
            f"model must be an objectir.models.MeshNet (with arch and config()), got {type(model).__name__}"
        )
    path = Path(path)
    if path.suffix.lower() == ".json":
        raise ValueError(
            f"path must not end in .json, got {str(path)!r}: that is the name of the metadata sidecar "
            f"written next to the weights; use {path.with_suffix('.pt').name!r}"
        )
    sidecar = path.with_suffix(".json")
    check_writable(path, overwrite=overwrite)
    check_writable(sidecar, overwrite=overwrite)
    state = {k: v.detach().cpu().clone().contiguous() for k, v in model.state_dict().items()}
    blob = {
        "format": FORMAT,
        "arch": arch,
        "config": config(),
        "state_dict": state,
        "state_sha256": state_digest(state),
    }
    written: dict[str, Any] = {}

    def write(tmp: Path) -> None:
        torch.save(blob, tmp)
        written.update(sha256=sha256_file(tmp), bytes=tmp.stat().st_size)

    atomic_write(path, write, overwrite=overwrite)
    info = dict(meta or {})
    info.update(file=path.name, sha256=written["sha256"], bytes=written["bytes"], arch=arch, config=config())
    write_text(sidecar, json.dumps(info, indent=2) + "\n", overwrite=overwrite)
    return str(written["sha256"])


@dataclass(frozen=True)
class Weights:
    """A registered weights file.

    Attributes:
        name: registry name.
        file: file name inside ``objectir/data`` (or an absolute path).
        sha256: expected hex digest of the file.
        arch: architecture name (see :data:`objectir.models.ARCHS`).
        meta: licence, training data, recipe, input size, measured quality.
    """

    name: str
    file: str
    sha256: str
    arch: str
    meta: Mapping[str, Any] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        p = Path(self.file)
        if p.is_absolute():
            return p
        return Path(str(resources.files("objectir") / "data" / self.file))

    def get_state(self) -> dict[str, Any]:
        """The checked file contents (``format``, ``arch``, ``config``, ``state_dict``)."""
        data = load_checkpoint(self.path, self.sha256)
        if data.get("format") != FORMAT or data.get("arch") != self.arch:
            raise ValueError(
                f"{self.path} is not an {self.arch!r} weights file of format {FORMAT!r} "
                f"(got {data.get('format')!r}, {data.get('arch')!r})"
            )
        _check_state(data, self.path)
        return data

    def build(self, *, device: Any = None, dtype: torch.dtype | None = None) -> nn.Module:
        """The network with these weights, in eval mode, gradients off."""
        from . import build_model

        data = self.get_state()
        model = build_model(self.arch, **data["config"])
        model.load_state_dict(data["state_dict"])
        model.eval().requires_grad_(False)
        if device is not None or dtype is not None:
            model.to(device=device, dtype=dtype)
        return model


def _check_state(data: Mapping[str, Any], path: Path) -> None:
    """Check a weights file's ``state_dict`` against its embedded ``state_sha256`` (when it has one)."""
    state = data.get("state_dict")
    if not isinstance(state, Mapping) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path} has no state_dict of tensors; it is not an objectir weights file")
    want = data.get("state_sha256")
    if want is not None and state_digest(state) != want:
        raise ValueError(
            f"the tensors in {path} do not match the digest stored with them (state_sha256): the file is "
            "corrupted; re-export the weights"
        )


def _unchecked_warning(path: Path) -> None:
    warnings.warn(
        f"weights {path} have no {path.with_suffix('.json').name} sidecar and no embedded digest "
        "(written before objectir stored one), so their integrity cannot be checked; re-export them "
        "with `objectir export` to add it",
        UserWarning,
        stacklevel=3,
    )


def meets_quality_bar(quality: dict[str, Any], *, factor: float = 1.25, min_sr: float = 0.6) -> bool:
    """Whether a network's measured ``quality`` (``benchmarks/net.py``) meets the bar: at every
    ratio its distortion error is within ``factor`` times the solver's, its mean scale retention
    at least ``min_sr``, and no output pixel is uncovered.

    Example:
        >>> q = {"0.5": {"solver": {"de": 0.2}, "net": {"de": 0.22, "sr": 0.9, "uncovered": 0.0}}}
        >>> meets_quality_bar(q), meets_quality_bar(q, factor=1.05)
        (True, False)
    """
    rows = [v for k, v in quality.items() if k not in ("data", "metrics")]
    return bool(rows) and all(
        r["net"]["de"] <= factor * r["solver"]["de"]
        and r["net"]["sr"] >= min_sr
        and r["net"]["uncovered"] == 0
        for r in rows
    )


_SMALL_META: dict[str, Any] = {
    "licence": (
        "weights: MIT, like objectir. Training images: procedurally generated scenes (ours), "
        "skimage.data photos (public domain / CC0 / CC-BY, see scikit-image's data/README) and the "
        "Places50 and SIGD16 photos of ../shared/data/unlabeled (Places: research and education use; "
        "SIGD16: public photo collections). The images only enter through the object loss; the "
        "network reads boxes, not pixels."
    ),
    "training_data": (
        "generated boxes on 50 Places50 + 16 SIGD16 photos and 15 skimage.data photos, plus generated "
        "scenes with known boxes; never the evaluation set (../shared/data/retarget-dev)"
    ),
    "recipe": (
        "ObjectIRSmall (box channels -> CNN -> per-edge stiffness and rest-length corrections -> closed-form "
        "spring layer; enlargement by line-wise inversion). Loss: Object-IR's self-supervised objective "
        "(lambda_o=1, lambda_g=0.1, lambda_b=0.01; weight 0.001) + distillation towards objectir.solver's "
        "least-squares mesh computed on the fly from the generated boxes (weight 1: mean absolute vertex and "
        "edge error in cells) + the paper's distortion error of the mapped training boxes (weight 1). Adam, "
        "learning rate 1e-4 decaying exponentially to 1e-5 over 1200 steps of batch 16; one input aspect "
        "(w/h in [0.6, 2], 224x224 pixels of area) and one target size per batch: width ratios in "
        "[0.25, 0.99], or half the time enlargements in [1.02, 1.95] (learnt as the inverse deformation), "
        "7.5% height and 7.5% two-axis batches. Command: scripts/train_default.sh (see docs/training.md)"
    ),
    "input_size": [64, 64],
    "inputs": ["boxes", "ratio"],
    "grid": [8, 8],
    # measured by benchmarks/net.py on ../shared/data/retarget-dev with the annotated boxes
    "quality": {
        "data": "../shared/data/retarget-dev, 37 photos, annotated boxes, width ratios; benchmarks/net.py",
        "metrics": "de: mean per-image distortion error; sr: mean scale retention; uncovered: output pixels",
        "0.5": {
            "solver": {"de": 0.1082, "sr": 0.8973, "sr_min": 0.5083, "uncovered": 0.0},
            "net": {"de": 0.0927, "sr": 0.8969, "sr_min": 0.5129, "uncovered": 0.0},
            "net+refine": {"de": 0.0909, "sr": 0.8957, "sr_min": 0.5139, "uncovered": 0.0},
        },
        "0.75": {
            "solver": {"de": 0.0364, "sr": 0.9589, "sr_min": 0.758, "uncovered": 0.0},
            "net": {"de": 0.0348, "sr": 0.9953, "sr_min": 0.7562, "uncovered": 0.0},
            "net+refine": {"de": 0.0328, "sr": 0.9911, "sr_min": 0.7567, "uncovered": 0.0},
        },
        "1.25": {
            "solver": {"de": 0.0557, "sr": 1.0655, "sr_min": 0.8177, "uncovered": 0.0},
            "net": {"de": 0.0492, "sr": 1.0251, "sr_min": 0.8158, "uncovered": 0.0},
            "net+refine": {"de": 0.0489, "sr": 1.0246, "sr_min": 0.8158, "uncovered": 0.0},
        },
        "1.5": {
            "solver": {"de": 0.1207, "sr": 1.1153, "sr_min": 0.6801, "uncovered": 0.0},
            "net": {"de": 0.1068, "sr": 1.0096, "sr_min": 0.6795, "uncovered": 0.0},
            "net+refine": {"de": 0.1064, "sr": 1.009, "sr_min": 0.6795, "uncovered": 0.0},
        },
        "1.75": {
            "solver": {"de": 0.2031, "sr": 1.1414, "sr_min": 0.6066, "uncovered": 0.0},
            "net": {"de": 0.1693, "sr": 0.9918, "sr_min": 0.6051, "uncovered": 0.0},
            "net+refine": {"de": 0.168, "sr": 0.9934, "sr_min": 0.6051, "uncovered": 0.0},
        },
    },
}
# measured, not typed: recomputed from the quality table above (tests/test_models.py checks it);
# it routes nothing ("What auto runs" in docs/retargeting.md decides what method="auto" runs)
_SMALL_META["meets_auto_bar"] = meets_quality_bar(_SMALL_META["quality"])

WEIGHTS: dict[str, Weights] = {
    "objectir_small_v1": Weights(
        name="objectir_small_v1",
        file="objectir_small.pt",
        sha256="dcb4ccf8633950a206ff2ad48c39c5d1d3cf507cac40c2c10995e6823ee72bfb",
        arch="objectir_small",
        meta=_SMALL_META,
    ),
}

#: The default weights (``Retargeter.from_pretrained()``, ``retarget(..., method="net")``).
DEFAULT = WEIGHTS["objectir_small_v1"]


def get_weights(name: str | Weights = "default") -> Weights:
    """A registered :class:`Weights` by name (``"default"``: :data:`DEFAULT`), or ``name`` itself."""
    if isinstance(name, Weights):
        return name
    if name == "default":
        return DEFAULT
    if name not in WEIGHTS:
        raise ValueError(f"unknown weights {name!r}; registered: {['default', *WEIGHTS]}")
    return WEIGHTS[name]
