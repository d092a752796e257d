"""Reading annotations: boxes files, image suffixes and image sizes (CLI, evaluation, training).

The library's one annotation reader; :mod:`objectir.cli` re-exports :func:`load_boxes_file` and
:data:`IMAGE_SUFFIXES` for its ``--boxes`` option.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["IMAGE_SUFFIXES", "image_size", "load_boxes_file"]

#: File suffixes (lower case) read as images when a folder is given.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def image_size(path: str | Path) -> tuple[int, int]:
    """``(h, w)`` of the image file at ``path``, read from its header (the pixels are not decoded)."""
    from PIL import Image

    with Image.open(path) as im:
        return int(im.size[1]), int(im.size[0])


def load_boxes_file(path: str | Path) -> dict[str, list[list[float]]] | list[list[float]]:
    """Read boxes from JSON: a list of ``[x1, y1, x2, y2]``; ``{"boxes": [...]}``; a map
    ``{file name: [[x1, y1, x2, y2], ...]}``; the retarget-dev ``annotations.json`` format
    (``images[].file`` with ``boxes[].xyxy``); or a COCO file (``images``/``annotations``
    with ``bbox = [x, y, w, h]``). Maps are keyed by file name (no folders).

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "b.json")
        >>> _ = open(p, "w").write('{"a.jpg": [[0, 0, 5, 5]]}')
        >>> load_boxes_file(p)
        {'a.jpg': [[0.0, 0.0, 5.0, 5.0]]}
    """
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"--boxes: cannot read {path}: {err}") from None

    def boxes_of(obj: Any) -> list[list[float]]:
        if not isinstance(obj, list):
            raise ValueError(f"--boxes: expected a list of [x1, y1, x2, y2] boxes, got {obj!r} in {path}")
        out = []
        for b in obj:
            b = b.get("xyxy", b.get("box")) if isinstance(b, dict) else b
            if not isinstance(b, (list, tuple)) or len(b) != 4:
                raise ValueError(f"--boxes: each box must be [x1, y1, x2, y2], got {b!r} in {path}")
            try:
                out.append([float(x) for x in b])
            except (TypeError, ValueError):
                raise ValueError(
                    f"--boxes: each box must be 4 numbers [x1, y1, x2, y2], got {b!r} in {path}"
                ) from None
        return out

    try:
        return _boxes_from_json(data, boxes_of, path)
    except (KeyError, TypeError, AttributeError, IndexError) as err:
        raise ValueError(
            f"--boxes: {path} is malformed ({type(err).__name__}: {err}); expected a list of boxes, "
            "{file: boxes}, retarget-dev annotations or a COCO file"
        ) from None


def _boxes_from_json(
    data: Any, boxes_of: Callable[[Any], list[list[float]]], path: str | Path
) -> dict[str, list[list[float]]] | list[list[float]]:
    if isinstance(data, list):
        return boxes_of(data)
    if not isinstance(data, dict):
        raise ValueError(f"--boxes: {path} must hold a JSON list or object")
    if "annotations" in data and "images" in data and isinstance(data["annotations"], list):  # COCO
        names = {im["id"]: Path(im["file_name"]).name for im in data["images"]}
        coco: dict[str, list[list[float]]] = {n: [] for n in names.values()}
        for a in data["annotations"]:
            x, y, w, h = (float(t) for t in a["bbox"])
            coco[names[a["image_id"]]].append([x, y, x + w, y + h])
        return coco
    if "images" in data and isinstance(data["images"], list):  # retarget-dev annotations
        return {Path(im["file"]).name: boxes_of(im.get("boxes", [])) for im in data["images"]}
    if "boxes" in data:
        return boxes_of(data["boxes"])
    return {Path(k).name: boxes_of(v) for k, v in data.items()}
