"""Evaluation data: images with object boxes and published results of other methods."""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._annotations import image_size, load_boxes_file

# ----------------------------------------------------------------------------- data


@dataclass
class Sample:
    """One evaluation image.

    Attributes:
        name: file name (no folders), the key of published results.
        path: the image file.
        boxes: ``(N, 4)`` float64 ``[x1, y1, x2, y2]`` input pixels (zero-size boxes dropped
            with a warning; inverted or out-of-image boxes are refused by :func:`load_dataset`).
        labels: one label per box (``""`` when the annotations have none).
        rel: the path relative to the data folder, as annotations name it (e.g. ``images/a.png``).
    """

    name: str
    path: Path
    boxes: np.ndarray
    labels: list[str] = field(default_factory=list)
    rel: str = ""

    def load(self) -> np.ndarray:
        """The image as an ``(H, W, 3)`` uint8 array (alpha dropped, palettes and grey as RGB).

        Pixels are in the file's stored order (no EXIF rotation: the boxes were annotated on
        them); 16-bit files are scaled to 8 bits (``round(255 x / 65535)``), not clipped.

        Raises:
            ValueError: the file is not an image, or is truncated or corrupt.
        """
        from .._io import read_image

        arr, _ = read_image(self.path, orient=False)
        if arr.dtype != np.uint8:
            arr = np.round(arr * 255).astype(np.uint8)
        if arr.ndim == 2:
            arr = np.repeat(arr[:, :, None], 3, axis=2)
        return np.ascontiguousarray(arr[:, :, :3])


def _find_annotations(data: Path) -> Path:
    if data.is_file():
        return data
    for name in ("annotations.json", "instances.json", "coco.json"):
        if (data / name).is_file():
            return data / name
    found = sorted(data.glob("*.json")) + sorted(data.glob("annotations/*.json"))
    found = [p for p in found if p.name != "baseline_boxes.json"]
    if len(found) == 1:
        return found[0]
    raise FileNotFoundError(
        f"no annotations in {data}: expected annotations.json (retarget-dev format) or one COCO .json; "
        "name the file with --annotations"
    )


def _resolve_image(root: Path, ref: str) -> Path | None:
    for cand in (root / ref, root / "images" / ref, root / Path(ref).name, root / "images" / Path(ref).name):
        if cand.is_file():
            return cand
    return None


def load_dataset(
    data: str | os.PathLike[str],
    annotations: str | os.PathLike[str] | None = None,
    *,
    limit: int | None = None,
) -> list[Sample]:
    """Read the images and boxes of an evaluation set.

    Formats (detected from the JSON): the retarget-dev ``annotations.json`` (``images[]`` with
    ``file`` and ``boxes[].xyxy``), a COCO file (``images``/``annotations`` with ``bbox = [x, y, w,
    h]``), or anything :func:`objectir.cli.load_boxes_file` reads (``{file name: [[x1, y1, x2, y2],
    ...]}``). Images are looked up as named, under ``images/``, or by file name in ``data``.

    Args:
        data: the data folder (or the annotation file itself, whose folder holds the images).
        annotations: the annotation file (default: ``data/annotations.json``, else the only
            ``.json`` in ``data``).
        limit: keep the first ``limit`` images (in annotation order).

    Returns:
        The :class:`Sample` list, in annotation order.

    Raises:
        FileNotFoundError: no annotations, or an image they name is missing.
        ValueError: an unreadable or malformed annotation file, an image file that is not an
            image, or a box that is inverted (``x2 < x1`` or ``y2 < y1``) or lies outside its image
            by more than :data:`BOX_TOLERANCE` pixels (a smaller overshoot is clipped). Zero-size
            boxes are dropped with a warning.
    """

    root = Path(data)
    ann = Path(annotations) if annotations is not None else _find_annotations(root)
    if root.is_file():
        root = root.parent
    try:
        raw = json.loads(ann.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read annotations {ann}: {err}") from None
    try:
        entries = _entries(raw, ann)
    except (KeyError, TypeError, AttributeError, IndexError) as err:
        raise ValueError(
            f"annotations {ann} are malformed ({type(err).__name__}: {err}); expected the retarget-dev "
            "format, COCO or {file: [[x1, y1, x2, y2], ...]}"
        ) from None
    samples = []
    for ref, boxes, labels in entries[: limit if limit is not None else None]:
        path = _resolve_image(root, ref)
        if path is None:
            raise FileNotFoundError(
                f"image {ref!r} named in {ann} is not in {root} (nor in {root / 'images'})"
            )
        arr, keep = _checked_boxes(boxes, ref, ann, _readable_size(path))
        samples.append(
            Sample(Path(ref).name, path, arr, [lb for lb, g in zip(labels, keep, strict=True) if g], ref)
        )
    return samples


#: How far (pixels) an annotated box may overshoot its image before :func:`load_dataset` refuses
#: it; a smaller overshoot (rounding in the annotation tool) is clipped to the image.
BOX_TOLERANCE = 1.0


def _readable_size(path: Path) -> tuple[int, int]:
    """``(h, w)`` of an image file from its header, or a ValueError naming it."""
    from PIL import Image, UnidentifiedImageError

    try:
        return image_size(path)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as err:
        if isinstance(err, PermissionError):
            raise
        raise ValueError(f"cannot read image {path}: not an image file ({err})") from None
    except Image.DecompressionBombError as err:
        raise ValueError(f"cannot read image {path}: {err}") from None


def _checked_boxes(boxes: Any, ref: str, ann: Path, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """An image's boxes as ``(N, 4)`` float64, checked against its ``size``, and which were kept."""
    try:
        arr = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    except (TypeError, ValueError):
        raise ValueError(f"annotations {ann}: the boxes of {ref!r} must be [x1, y1, x2, y2] lists") from None
    if not np.isfinite(arr).all():
        raise ValueError(f"annotations {ann}: a box of {ref!r} holds NaN or inf")
    h, w = size
    inverted = (arr[:, 2] < arr[:, 0]) | (arr[:, 3] < arr[:, 1])
    if inverted.any():
        k = int(np.flatnonzero(inverted)[0])
        raise ValueError(
            f"annotations {ann}: box {k} of {ref!r}, {arr[k].tolist()}, is inverted (needs x2 > x1 and "
            "y2 > y1, [x1, y1, x2, y2] pixels; COCO's [x, y, w, h] belongs in a COCO file)"
        )
    t = BOX_TOLERANCE
    outside = (arr[:, 0] < -t) | (arr[:, 1] < -t) | (arr[:, 2] > w + t) | (arr[:, 3] > h + t)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"annotations {ann}: box {k} of {ref!r}, {arr[k].tolist()}, lies outside the {w}x{h} (WxH) "
            f"image by more than {t:g} pixel; fix the annotation (or the image it names)"
        )
    arr = np.clip(arr, 0, [w, h, w, h])
    keep = (arr[:, 2] > arr[:, 0]) & (arr[:, 3] > arr[:, 1])
    if not keep.all():
        warnings.warn(
            f"annotations {ann}: dropped {int((~keep).sum())} zero-size box(es) of {ref!r}",
            UserWarning,
            stacklevel=4,
        )
    return arr[keep], keep


def _entries(raw: Any, ann: Path) -> list[tuple[str, list[list[float]], list[str]]]:
    """``(image reference, boxes, labels)`` per image of a parsed annotation file."""
    entries: list[tuple[str, list[list[float]], list[str]]] = []
    if (
        isinstance(raw, dict)
        and isinstance(raw.get("images"), list)
        and isinstance(raw.get("annotations"), list)
    ):
        names = {im["id"]: im["file_name"] for im in raw["images"]}
        per: dict[Any, tuple[list[list[float]], list[str]]] = {i: ([], []) for i in names}
        cats = {c["id"]: c.get("name", str(c["id"])) for c in raw.get("categories", [])}
        for a in raw["annotations"]:
            x, y, w, h = (float(t) for t in a["bbox"])
            per[a["image_id"]][0].append([x, y, x + w, y + h])
            per[a["image_id"]][1].append(str(cats.get(a.get("category_id"), "")))
        entries = [(names[i], per[i][0], per[i][1]) for i in names]
    elif isinstance(raw, dict) and isinstance(raw.get("images"), list):
        for im in raw["images"]:
            bx = im.get("boxes", [])
            entries.append(
                (
                    im["file"],
                    [list(b["xyxy"]) if isinstance(b, dict) else list(b) for b in bx],
                    [str(b.get("label", "")) if isinstance(b, dict) else "" for b in bx],
                )
            )
    else:
        loaded = load_boxes_file(ann)
        if not isinstance(loaded, dict):
            raise ValueError(
                f"annotations {ann} hold one list of boxes; name each image's boxes ({{file: boxes}})"
            )
        entries = [(k, v, [""] * len(v)) for k, v in loaded.items()]
    return entries


@dataclass
class _Published:
    code: str
    ratio: float
    image: str  # input file name
    boxes: list[list[float] | None]
    out_size: tuple[int, int] | None
    file: str


def load_published(
    data: str | os.PathLike[str], path: str | os.PathLike[str] | None = None
) -> list[_Published]:
    """Read published results' output boxes (``baseline_boxes.json``, retarget-dev format).

    Each entry: ``file``, ``input`` (the input image), ``method``, ``width_ratio`` and ``boxes``
    (aligned with the input's boxes; ``null`` for an object that is gone). Output sizes come from
    ``annotations.json``'s ``baselines[]`` (``width``, ``height``) when present.

    Args:
        data: the data folder.
        path: the file (default ``data/baseline_boxes.json``).

    Returns:
        A list of entries (empty when there is no such file).
    """
    root = Path(data)
    if root.is_file():
        root = root.parent
    p = Path(path) if path is not None else root / "baseline_boxes.json"
    if not p.is_file():
        return []
    raw = json.loads(p.read_text())
    sizes: dict[str, tuple[int, int]] = {}
    ann = root / "annotations.json"
    if ann.is_file():
        for b in json.loads(ann.read_text()).get("baselines", []):
            if "width" in b and "height" in b:
                sizes[b["file"]] = (int(b["height"]), int(b["width"]))
    out = []
    for e in raw.get("baselines", raw if isinstance(raw, list) else []):
        size = sizes.get(e["file"])
        if size is None and "width" in e and "height" in e:
            size = (int(e["height"]), int(e["width"]))
        out.append(
            _Published(
                str(e["method"]),
                float(e["width_ratio"]),
                Path(e["input"]).name,
                list(e["boxes"]),
                size,
                e["file"],
            )
        )
    return out
