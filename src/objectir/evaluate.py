"""Evaluation harness: every method at every ratio, scored by the paper's distortion error.

``objectir eval DATA`` (and :func:`evaluate`) runs objectir's methods and the baselines of
:mod:`objectir.baselines` on a folder of images with object boxes, maps each annotated box into
each output exactly (objectir through the returned meshes with :func:`objectir.map_boxes`, the
baselines through their coordinate maps), and reports, per method and ratio:

- the distortion error ``E`` of the paper (Sec. 3.3; Tables 1-3): per image (the mean over each
  image's objects, then the mean over images, the paper's number) and per object;
- the objects lost (boxes that vanished; they count an error of 1, as the paper says);
- the object scale retention: mapped box area / (``s^2`` x input box area), with
  ``s = sqrt(h' w' / (h w))``, averaged over objects (1: kept its expected size; a method cannot
  hide a low ``E`` behind objects it shrank away);
- seconds per image (median and mean; the paper's Table 6), with ``torch.get_num_threads()``;
- failures (exceptions caught per image, counted, their messages kept in the JSON).

Published results of methods we cannot run (``baseline_boxes.json`` in the retarget-dev format)
enter the same tables, scored on the images they cover.

Convention:
    ``ratio`` is target width / source width (height kept); a height ratio keeps the width. Boxes
    are ``[x1, y1, x2, y2]`` pixels of the input (``x2``, ``y2`` exclusive). Methods are named by
    key: ``solver``, ``solver+det``, ``net``, ``net+det``, ``net+refine``, ``net+refine+det``
    (objectir; ``+det`` retargets with the default detector's boxes but scores the annotated ones),
    ``scale`` (SCL), ``crop`` (CR), ``sc`` (seam carving, optional).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import datetime
import functools
import io
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .metrics import distortion_error, scale_retention

__all__ = [
    "DEFAULT_RATIOS",
    "RESULT_FILES",
    "SUMMARY_FIELDS",
    "EvalReport",
    "MethodOutput",
    "Sample",
    "available_methods",
    "evaluate",
    "load_dataset",
    "load_published",
    "register",
    "run_method",
]

#: The paper's width ratios (Tables 1-3 and 6).
DEFAULT_RATIOS = (0.5, 0.75, 1.25, 1.5, 1.75)

#: Result files :func:`EvalReport.write` produces.
RESULT_FILES = ("results.json", "results.csv", "table.md")

_LABELS = {
    "solver": "Object-IR solver",
    "solver+det": "Object-IR solver, detected boxes",
    "net": "Object-IR net",
    "net+det": "Object-IR net, detected boxes",
    "net+refine": "Object-IR net+refine",
    "net+refine+det": "Object-IR net+refine, detected boxes",
    "scale": "SCL (scaling)",
    "crop": "CR (centre crop)",
    "sc": "SC (seam carving)",
}
_OBJECTIR = ("solver", "net", "net+refine")
_BASELINES = ("scale", "crop", "sc")
_PUBLISHED_NAMES = {
    "cycleir": "Cycle-IR",
    "sns": "SNS",
    "cr": "CR (manual)",
    "scl": "SCL",
    "sc": "SC",
    "multiop": "Multi-op",
    "sm": "Shift-map",
    "sv": "SV",
    "warp": "Warp",
    "lg": "LG",
    "qp": "QP",
    "osa": "OSA",
}
#: Self-check of the published scoring: Cycle-IR at 0.5x on its 27 RetargetMe images.
CYCLEIR_EXPECTED = (0.455, 0.01)
CYCLEIR_IMAGES = 27
# the same evaluation's plain scaling and centred crop on those images (retarget-dev README)
SCL_ON_CYCLEIR = (0.500, 0.01)
CROP_ON_CYCLEIR = (0.344, 0.01)


# ----------------------------------------------------------------------------- data


@dataclass
class Sample:
    """One evaluation image.

    Attributes:
        name: file name (no folders), the key of published results.
        path: the image file.
        boxes: ``(N, 4)`` float64 ``[x1, y1, x2, y2]`` input pixels (degenerate boxes dropped).
        labels: one label per box (``""`` when the annotations have none).
        rel: the path relative to the data folder, as annotations name it (e.g. ``images/a.png``).
    """

    name: str
    path: Path
    boxes: np.ndarray
    labels: list[str] = field(default_factory=list)
    rel: str = ""

    def load(self) -> np.ndarray:
        """The image as an ``(H, W, 3)`` uint8 array (alpha and palettes flattened to RGB)."""
        from PIL import Image

        with Image.open(self.path) as im:
            return np.asarray(im.convert("RGB"))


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
        ValueError: an unreadable annotation file.
    """
    from .cli import load_boxes_file

    root = Path(data)
    ann = Path(annotations) if annotations is not None else _find_annotations(root)
    if root.is_file():
        root = root.parent
    try:
        raw = json.loads(ann.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read annotations {ann}: {err}") from None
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
    samples = []
    for ref, boxes, labels in entries[: limit if limit is not None else None]:
        path = _resolve_image(root, ref)
        if path is None:
            raise FileNotFoundError(
                f"image {ref!r} named in {ann} is not in {root} (nor in {root / 'images'})"
            )
        arr = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        good = (arr[:, 2] > arr[:, 0]) & (arr[:, 3] > arr[:, 1])
        samples.append(
            Sample(
                Path(ref).name, path, arr[good], [lb for lb, g in zip(labels, good, strict=True) if g], ref
            )
        )
    return samples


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


# ----------------------------------------------------------------------------- methods


@dataclass
class MethodOutput:
    """What one method made of one image.

    Attributes:
        image: the output, ``(h', w', 3)`` uint8.
        boxes: ``(N, 4)`` float64: the annotated boxes mapped into the output (NaN rows or zero
            width: vanished).
        size: ``(h', w')``.
        seconds: wall clock of the method call.
        extra: ``source_mesh``/``target_mesh``/``used_boxes`` (objectir), ``mapper`` (baselines).
    """

    image: np.ndarray
    boxes: np.ndarray
    size: tuple[int, int]
    seconds: float
    extra: dict[str, Any] = field(default_factory=dict)


def _objectir_methods() -> tuple[str, ...]:
    import importlib

    return tuple(importlib.import_module("objectir.retarget").METHODS)


@functools.cache
def _probe(method: str, methods: tuple[str, ...]) -> str | None:
    """``None`` if ``retarget(method=method)`` runs here (e.g. its weights exist), else why not."""
    from .retarget import retarget

    img = np.zeros((32, 48, 3), np.uint8)
    try:
        retarget(img, 0.5, boxes=[[8, 8, 24, 24]], method=method, detector=None)
    except Exception as err:
        return f"retarget(method={method!r}) cannot run here: {type(err).__name__}: {err}"
    return None


def available_methods() -> dict[str, str | None]:
    """Every method key, mapped to ``None`` when it can run here or to the reason it cannot.

    Example:
        >>> available_methods()["scale"] is None
        True
    """
    have = _objectir_methods()
    out: dict[str, str | None] = {}
    for m in _OBJECTIR:
        if m not in have:
            why: str | None = f"objectir.retarget.METHODS has no {m!r} (this build has {', '.join(have)})"
        else:
            why = None if m == "solver" else _probe(m, have)
        out[m] = why
        out[m + "+det"] = why
    out["scale"] = None
    out["crop"] = None
    try:
        from .baselines import _seam_carving_module

        _seam_carving_module()
        out["sc"] = None
    except ImportError as err:
        out["sc"] = str(err)
    return out


def _ratio_pair(ratio: float | tuple[float, float]) -> tuple[float, float]:
    if isinstance(ratio, tuple):
        return float(ratio[0]), float(ratio[1])
    return 1.0, float(ratio)


def run_method(
    method: str, image: np.ndarray, ratio: float | tuple[float, float], boxes: np.ndarray
) -> MethodOutput:
    """Run one method on one image and map the annotated ``boxes`` into its output.

    Args:
        method: a key of :func:`available_methods`.
        image: ``(H, W, 3)`` uint8.
        ratio: width ratio, or ``(height_ratio, width_ratio)``.
        boxes: ``(N, 4)`` annotated boxes (given to the method unless it detects its own).

    Returns:
        A :class:`MethodOutput`.

    Example:
        >>> img = np.zeros((40, 60, 3), np.uint8)
        >>> out = run_method("scale", img, 0.5, np.array([[10.0, 10.0, 30.0, 20.0]]))
        >>> out.size, out.boxes.tolist()
        ((40, 30), [[5.0, 10.0, 15.0, 20.0]])
    """
    pair = _ratio_pair(ratio)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if method in _BASELINES:
        from . import baselines

        fn = {"scale": baselines.scale, "crop": baselines.crop, "sc": baselines.seam_carve}[method]
        t0 = time.perf_counter()
        res = fn(image, ratio=pair)
        seconds = time.perf_counter() - t0
        mapped = np.asarray(res.mapper.map_boxes(boxes), dtype=np.float64).reshape(-1, 4)
        return MethodOutput(res.image, mapped, res.size, seconds, {"mapper": res.mapper})
    detect = method.endswith("+det")
    base = method[: -len("+det")] if detect else method
    if base not in _OBJECTIR:
        raise ValueError(f"method must be one of {', '.join(available_methods())}, got {method!r}")
    from .retarget import retarget
    from .warp import map_boxes

    t0 = time.perf_counter()
    res = retarget(
        image,
        pair,
        boxes=None if detect else boxes,
        method=base,
        detector="default" if detect else None,
        return_result=True,
    )
    seconds = time.perf_counter() - t0
    if boxes.shape[0]:
        mapped_t = map_boxes(torch.as_tensor(boxes, dtype=torch.float64), res.source_mesh, res.target_mesh)
        mapped = mapped_t.detach().cpu().numpy().reshape(-1, 4)
    else:
        mapped = boxes.copy()
    extra = {"source_mesh": res.source_mesh, "target_mesh": res.target_mesh, "used_boxes": res.boxes[0]}
    return MethodOutput(res.image, mapped, tuple(res.size), seconds, extra)


# ----------------------------------------------------------------------------- scoring


def _vanished(boxes_out: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        w, h = boxes_out[:, 2] - boxes_out[:, 0], boxes_out[:, 3] - boxes_out[:, 1]
        gone: np.ndarray = np.isnan(boxes_out).any(axis=1) | ~(w > 0) | ~(h > 0)
        return gone


def _score(
    boxes_in: np.ndarray, boxes_out: Any, in_size: tuple[int, int], out_size: tuple[int, int] | None
) -> dict[str, Any]:
    bo = np.array([[math.nan] * 4 if b is None else list(b) for b in boxes_out], dtype=np.float64).reshape(
        -1, 4
    )
    errors = np.asarray(distortion_error(boxes_in, bo, reduction="none"), dtype=np.float64)
    if out_size is not None:
        s = math.sqrt(out_size[0] * out_size[1] / (in_size[0] * in_size[1]))
        retention = np.asarray(scale_retention(boxes_in, bo, s, reduction="none"), dtype=np.float64).tolist()
    else:
        retention = [math.nan] * len(errors)
    return {
        "errors": errors.tolist(),
        "retention": retention,
        "lost": int(_vanished(bo).sum()),
        "boxes_out": [None if np.isnan(b).any() else [round(float(v), 3) for v in b] for b in bo],
    }


def _ratio_key(pair: tuple[float, float]) -> str:
    rh, rw = pair
    if rh == 1.0:
        return f"{rw:g}x"
    if rw == 1.0:
        return f"h{rh:g}x"
    return f"h{rh:g}w{rw:g}x"


def _aggregate(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    scored = [r for r in records if r.get("failure") is None and r.get("errors")]
    per_image = [float(np.mean(r["errors"])) for r in scored]
    objs = [e for r in scored for e in r["errors"]]
    ret = [x for r in scored for x in r["retention"] if not math.isnan(x)]
    secs = [r["seconds"] for r in records if r.get("failure") is None and r.get("seconds") is not None]
    return {
        "images": len(scored),
        "objects": len(objs),
        "de_image": float(np.mean(per_image)) if per_image else math.nan,
        "de_object": float(np.mean(objs)) if objs else math.nan,
        "lost": int(sum(r["lost"] for r in scored)),
        "retention": float(np.mean(ret)) if ret else math.nan,
        "sec_median": float(statistics.median(secs)) if secs else math.nan,
        "sec_mean": float(np.mean(secs)) if secs else math.nan,
        "failures": sum(1 for r in records if r.get("failure") is not None),
    }


# ----------------------------------------------------------------------------- the report


def _fmt(x: float, digits: int = 4) -> str:
    return "--" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


@dataclass
class EvalReport:
    """The result of :func:`evaluate`: per-image records, summaries, self-checks, metadata.

    Attributes:
        meta: machine, threads, versions, data, command, wall time.
        records: one dict per (method, ratio, image): ``errors`` and ``retention`` per object,
            ``lost``, ``seconds``, ``failure`` (the message, or ``None``), sizes and mapped boxes.
        summary: one dict per (method, ratio) with :data:`SUMMARY_FIELDS`.
        checks: the self-checks (``name``, ``value``, ``expected``, ``ok``, ``text``).
        skipped: methods that could not run, with the reason.
        methods: the method keys in table order (published ones are ``published:CODE``).
        ratios: the ratio keys in column order (``"0.5x"``, ``"h0.75x"``...).
        labels: display names of the methods.
    """

    meta: dict[str, Any]
    records: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    checks: list[dict[str, Any]]
    skipped: dict[str, str]
    methods: list[str]
    ratios: list[str]
    labels: dict[str, str]

    def cell(self, method: str, ratio: str) -> dict[str, Any] | None:
        """The summary row of ``method`` at ``ratio`` (``None`` when it did not run there)."""
        for row in self.summary:
            if row["method"] == method and row["ratio_key"] == ratio:
                return row
        return None

    def to_json(self) -> dict[str, Any]:
        """Everything, as plain JSON-ready data (NaN written as ``null``)."""

        def clean(x: Any) -> Any:
            if isinstance(x, float):
                return None if math.isnan(x) else x
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            return x

        data: dict[str, Any] = clean(
            {
                "meta": self.meta,
                "methods": [{"key": m, "label": self.labels[m]} for m in self.methods],
                "ratios": self.ratios,
                "summary": self.summary,
                "checks": self.checks,
                "skipped": self.skipped,
                "records": self.records,
            }
        )
        return data

    def csv(self) -> str:
        """The summary as CSV (one row per method and ratio)."""
        buf = io.StringIO()
        fields = ["method", "label", "axis", "ratio", "ratio_key", "source", *SUMMARY_FIELDS]
        w = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for row in self.summary:
            w.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()})
        return buf.getvalue()

    def _matrix(self, key: str, digits: int = 4, total: bool = False, published: bool = True) -> list[str]:
        n_images = self.meta.get("images", 0)
        head = "| method | " + " | ".join(self.ratios) + " |"
        lines = [head, "|" + " --- |" * (len(self.ratios) + 1)]
        for m in self.methods:
            if not published and m.startswith("published:"):
                continue
            cells = []
            for r in self.ratios:
                row = self.cell(m, r)
                if row is None:
                    cells.append("--")
                    continue
                v = row[key]
                text = (
                    (str(v) if isinstance(v, int) else _fmt(v, digits))
                    if not total
                    else f"{v} / {row['objects']}"
                )
                if row["images"] != n_images and key not in ("failures",):
                    text += f" ({row['images']})"
                cells.append(text)
            lines.append(f"| {self.labels[m]} | " + " | ".join(cells) + " |")
        return lines

    def table(self) -> str:
        """The Markdown report: the paper-style tables, the subsets of published results, checks."""
        m = self.meta
        out = [
            "# objectir evaluation",
            "",
            f"Data: `{m.get('data')}`, {m.get('images')} images, {m.get('objects')} objects. "
            f"Machine: {m.get('machine')}; torch {m.get('torch')} with {m.get('threads')} thread(s). "
            f"Wall time {m.get('wall_seconds', 0):.0f} s.",
            "",
            f"Command: `{m.get('command')}`",
            "",
            "Cells with `(n)` were scored on n images only (published results cover a subset); "
            "`--`: not run. Distortion errors: lower is better.",
            "",
            "## Distortion error per image (mean over each image's objects, then over images)",
            "",
            *self._matrix("de_image"),
            "",
            "## Distortion error per object (mean over all objects)",
            "",
            *self._matrix("de_object"),
            "",
            "## Objects lost (vanished from the output; each counts an error of 1)",
            "",
            *self._matrix("lost", total=True),
            "",
            "## Object scale retention (mapped area / (s^2 x input area), s = sqrt(h'w' / hw); 1 is ideal)",
            "",
            *self._matrix("retention", 3),
            "",
            f"## Seconds per image (median; {m.get('threads')} CPU thread(s), decode excluded)",
            "",
            *self._matrix("sec_median", 3, published=False),
            "",
            "## Failures (images whose method raised; see `records[].failure` in results.json)",
            "",
            *self._matrix("failures", published=False),
            "",
        ]
        groups = self.meta.get("published_groups", [])
        if groups:
            out += ["## On the images of published results", ""]
            for g in groups:
                names = ", ".join(g["images"]) if len(g["images"]) <= 3 else f"{len(g['images'])} images"
                out += [
                    f"### {g['ratio_key']}: {names}",
                    "",
                    "| method | E per image | E per object | lost | retention | images |",
                    "| --- | --- | --- | --- | --- | --- |",
                ]
                for row in g["rows"]:
                    out.append(
                        f"| {row['label']} | {_fmt(row['de_image'])} | {_fmt(row['de_object'])} | "
                        f"{row['lost']} / {row['objects']} | {_fmt(row['retention'], 3)} | {row['images']} |"
                    )
                out.append("")
        if self.checks:
            out += ["## Self-checks", ""] + [
                f"- {'OK' if c['ok'] else 'FAILED'}: {c['text']}" for c in self.checks
            ]
            out.append("")
        if self.skipped:
            out += ["## Skipped methods", ""] + [f"- `{k}`: {v}" for k, v in self.skipped.items()]
            out.append("")
        return "\n".join(out)

    def write(self, out: str | os.PathLike[str], *, force: bool = False) -> list[Path]:
        """Write ``results.json``, ``results.csv`` and ``table.md`` into ``out``.

        Raises:
            FileExistsError: one of them exists and ``force`` is false.
        """
        folder = Path(out)
        paths = [folder / f for f in RESULT_FILES]
        existing = [str(p) for p in paths if p.exists()]
        if existing and not force:
            raise FileExistsError(f"refusing to overwrite {', '.join(existing)}; pass --force (force=True)")
        folder.mkdir(parents=True, exist_ok=True)
        paths[0].write_text(json.dumps(self.to_json(), indent=1) + "\n")
        paths[1].write_text(self.csv())
        paths[2].write_text(self.table())
        return paths


#: Per (method, ratio) numbers in :attr:`EvalReport.summary` and the CSV.
SUMMARY_FIELDS = (
    "images",
    "objects",
    "de_image",
    "de_object",
    "lost",
    "retention",
    "sec_median",
    "sec_mean",
    "failures",
)


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()}"


def _checks(report_rows: list[dict[str, Any]], records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The self-checks: SCL == |1 - ratio| and the published Cycle-IR row."""
    checks = []
    for row in report_rows:
        if row["method"] != "scale" or row["images"] == 0:
            continue
        recs = [
            r
            for r in records
            if r["method"] == "scale" and r["ratio_key"] == row["ratio_key"] and r.get("errors")
        ]
        rh, rw = row["ratio_pair"]
        recs = [r for r in recs if r.get("failure") is None]

        def whole_pixels(r: dict[str, Any]) -> float:  # |1 - ar_out / ar_in| of a uniform stretch
            (h, w), (h2, w2) = r["in_size"], r["out_size"]
            return float(abs(1 - (w2 / w) / (h2 / h)))

        exact = float(np.mean([whole_pixels(r) for r in recs]))
        nominal = abs(1 - rw / rh)
        per_obj_ok = all(abs(e - whole_pixels(r)) < 1e-9 for r in recs for e in r["errors"])
        ok = per_obj_ok and abs(row["de_image"] - exact) < 1e-9
        checks.append(
            {
                "name": f"scl_{row['ratio_key']}",
                "value": row["de_image"],
                "expected": nominal,
                "expected_whole_pixels": exact,
                "ok": bool(ok),
                "text": (
                    f"SCL at {row['ratio_key']}: E = {row['de_image']:.6f}; |1 - ratio| = {nominal:.6f}; "
                    f"every object {'equals' if per_obj_ok else 'DIFFERS from'} |1 - (w'/w) / (h'/h)| of its "
                    f"whole-pixel output size (mean {exact:.6f}; rounding gap {abs(exact - nominal):.1e})"
                ),
            }
        )
    # the independent evaluation of retarget-dev (its README) on Cycle-IR's 27 RetargetMe images
    cyc = [r for r in records if r["method"] == "published:cycleir" and r["ratio_key"] == "0.5x"]
    cyc_images = {r["image"] for r in cyc}
    if len(cyc_images) == CYCLEIR_IMAGES:
        for key, label, (exp, tol) in (
            ("published:cycleir", "Cycle-IR (published)", CYCLEIR_EXPECTED),
            ("scale", "SCL", SCL_ON_CYCLEIR),
            ("crop", "CR", CROP_ON_CYCLEIR),
        ):
            recs = [
                r
                for r in records
                if r["method"] == key and r["ratio_key"] == "0.5x" and r["image"] in cyc_images
            ]
            if len(recs) != CYCLEIR_IMAGES:
                continue
            agg = _aggregate(recs)
            ok = abs(agg["de_image"] - exp) <= tol
            checks.append(
                {
                    "name": f"{key.split(':')[-1]}_on_cycleir_0.5x",
                    "value": agg["de_image"],
                    "expected": exp,
                    "tolerance": tol,
                    "lost": agg["lost"],
                    "objects": agg["objects"],
                    "ok": bool(ok),
                    "text": (
                        f"{label} at 0.5x on the {agg['images']} images of Cycle-IR's published results: "
                        f"E = {agg['de_image']:.4f}, {agg['lost']} of {agg['objects']} objects lost "
                        f"(the independent evaluation: {exp} +/- {tol})"
                    ),
                }
            )
    return checks


def evaluate(
    data: str | os.PathLike[str],
    *,
    methods: Sequence[str] = ("solver", "scale", "crop"),
    ratios: Sequence[float] = DEFAULT_RATIOS,
    height_ratios: Sequence[float] = (),
    annotations: str | os.PathLike[str] | None = None,
    published: bool | str | os.PathLike[str] = False,
    limit: int | None = None,
    progress: bool = True,
    command: str | None = None,
    on_output: Callable[[str, str, Sample, MethodOutput], None] | None = None,
) -> EvalReport:
    """Run ``methods`` on every image at every ratio and score them (see the module docstring).

    Args:
        data: folder with the images and annotations (see :func:`load_dataset`).
        methods: method keys (:func:`available_methods`); those that cannot run here are skipped
            and listed in ``EvalReport.skipped``.
        ratios: width ratios.
        height_ratios: height ratios (width kept), also run.
        annotations: the annotation file, if not found in ``data``.
        published: also score published results (``True``: ``data/baseline_boxes.json``; or a path).
        limit: only the first ``limit`` images.
        progress: show a tqdm progress bar (stderr).
        command: the command line to record in the metadata.
        on_output: called as ``on_output(method, ratio_key, sample, output)`` after each run (figures).

    Returns:
        An :class:`EvalReport`.

    Raises:
        ValueError: an unknown method or a bad ratio.
    """
    from tqdm import tqdm  # type: ignore[import-untyped, unused-ignore]

    t_start = time.perf_counter()
    avail = available_methods()
    unknown = [m for m in methods if m not in avail]
    if unknown:
        raise ValueError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(avail)}")
    run = [m for m in dict.fromkeys(methods) if avail[m] is None]
    skipped = {m: str(avail[m]) for m in dict.fromkeys(methods) if avail[m] is not None}
    pairs = [(1.0, float(r)) for r in ratios] + [(float(r), 1.0) for r in height_ratios]
    for rh, rw in pairs:
        if not (math.isfinite(rh) and math.isfinite(rw) and rh > 0 and rw > 0):
            raise ValueError(f"ratios must be finite numbers > 0, got {(rh, rw)}")
    samples = load_dataset(data, annotations, limit=limit)
    records: list[dict[str, Any]] = []
    tasks = [(s, m, p) for s in samples for m in run for p in pairs]
    bar = tqdm(total=len(tasks), desc="eval", unit="run", disable=not progress, file=sys.stderr)
    _warm_up(run, pairs)
    for s in samples:
        img = s.load()
        in_size = (int(img.shape[0]), int(img.shape[1]))
        for m in run:
            for p in pairs:
                bar.set_postfix_str(f"{m} {_ratio_key(p)} {s.name[:24]}", refresh=False)
                rec: dict[str, Any] = {
                    "method": m,
                    "ratio_key": _ratio_key(p),
                    "ratio_pair": list(p),
                    "image": s.name,
                    "in_size": list(in_size),
                    "failure": None,
                }
                try:
                    out = run_method(m, img, p, s.boxes)
                    rec.update(out_size=list(out.size), seconds=out.seconds)
                    if s.boxes.shape[0]:
                        rec.update(_score(s.boxes, out.boxes, in_size, out.size))
                    else:
                        rec.update(errors=[], retention=[], lost=0, boxes_out=[])
                    if on_output is not None:
                        on_output(m, _ratio_key(p), s, out)
                except Exception as err:  # a failure is a result: counted, kept, never fatal
                    rec.update(
                        failure=f"{type(err).__name__}: {err}", seconds=None, errors=[], retention=[], lost=0
                    )
                records.append(rec)
                bar.update(1)
    bar.close()

    labels = {m: _LABELS[m] for m in run}
    method_order = list(run)
    by_name = {s.name: s for s in samples}
    groups_meta: list[dict[str, Any]] = []
    if published:
        entries = load_published(data, None if published is True else published)
        for e in entries:
            key = f"published:{e.code}"
            found = by_name.get(e.image)
            if found is None:  # an input outside this run (--limit, another data set)
                continue
            s = found
            if key not in labels:
                labels[key] = f"{_PUBLISHED_NAMES.get(e.code, e.code)} (published)"
                method_order.append(key)
            img_size = _image_size(s.path)
            rec = {
                "method": key,
                "ratio_key": _ratio_key((1.0, e.ratio)),
                "ratio_pair": [1.0, e.ratio],
                "image": s.name,
                "in_size": list(img_size),
                "out_size": list(e.out_size) if e.out_size else None,
                "seconds": None,
                "failure": None,
                "file": e.file,
            }
            if len(e.boxes) != s.boxes.shape[0]:
                rec.update(
                    failure=f"{e.file}: {len(e.boxes)} boxes for the input's {s.boxes.shape[0]}",
                    errors=[],
                    retention=[],
                    lost=0,
                )
            else:
                rec.update(_score(s.boxes, e.boxes, img_size, e.out_size))
            records.append(rec)
            if rec["ratio_key"] not in [_ratio_key(p) for p in pairs]:
                pairs.append((1.0, e.ratio))
    ratio_keys = list(dict.fromkeys(_ratio_key(p) for p in pairs))
    summary = []
    for m in method_order:
        for p in dict.fromkeys(pairs):
            rk = _ratio_key(p)
            recs = [r for r in records if r["method"] == m and r["ratio_key"] == rk]
            if not recs:
                continue
            row = {
                "method": m,
                "label": labels[m],
                "axis": "width" if p[0] == 1.0 else "height",
                "ratio": p[1] if p[0] == 1.0 else p[0],
                "ratio_key": rk,
                "ratio_pair": list(p),
                "source": "published" if m.startswith("published:") else "run",
            }
            row.update(_aggregate(recs))
            summary.append(row)
    # the run methods on exactly the images each published result covers
    if published:
        seen: dict[tuple[str, tuple[str, ...]], list[str]] = {}
        for m in method_order:
            if not m.startswith("published:"):
                continue
            for rk in ratio_keys:
                imgs = tuple(sorted(r["image"] for r in records if r["method"] == m and r["ratio_key"] == rk))
                if imgs:
                    seen.setdefault((rk, imgs), []).append(m)
        for (rk, imgs), pubs in seen.items():
            rows = []
            for m in pubs + run:
                recs = [
                    r for r in records if r["method"] == m and r["ratio_key"] == rk and r["image"] in imgs
                ]
                if recs:
                    rows.append({"method": m, "label": labels[m], **_aggregate(recs)})
            groups_meta.append({"ratio_key": rk, "images": list(imgs), "rows": rows})
    checks = _checks(summary, records)
    n_obj = int(sum(s.boxes.shape[0] for s in samples))
    meta = {
        "data": str(data),
        "images": len(samples),
        "objects": n_obj,
        "methods": run,
        "ratios": ratio_keys,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "objectir": _version(),
        "python": platform.python_version(),
        "machine": _machine(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": command or "objectir.evaluate.evaluate(...)",
        "wall_seconds": time.perf_counter() - t_start,
        "published_groups": groups_meta,
    }
    return EvalReport(meta, records, summary, checks, skipped, method_order, ratio_keys, labels)


def _version() -> str:
    from . import __version__

    return __version__


def _image_size(path: Path) -> tuple[int, int]:
    from PIL import Image

    with Image.open(path) as im:
        return int(im.size[1]), int(im.size[0])


def _warm_up(methods: Iterable[str], pairs: Sequence[tuple[float, float]]) -> None:
    """One untimed run per method on a small image (imports, JIT caches, allocator)."""
    img = (np.random.default_rng(0).random((48, 72, 3)) * 255).astype(np.uint8)
    boxes = np.array([[20.0, 12.0, 44.0, 40.0]])
    for m in methods:
        for p in {(p[0] < 1 or p[1] < 1): p for p in pairs}.values():
            with contextlib.suppress(Exception):  # failures are recorded in the real run
                run_method(m, img, p, boxes)


# ----------------------------------------------------------------------------- command line


def _floats(text: str) -> list[float]:
    try:
        vals = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers (e.g. 0.5,0.75), got {text!r}"
        ) from None
    if not vals or any(not math.isfinite(v) or v <= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"expected positive ratios (e.g. 0.5,0.75), got {text!r}")
    return vals


def _cmd_eval(args: argparse.Namespace) -> int:
    data = Path(args.data)
    if not data.exists():
        print(f"objectir eval: {data} does not exist", file=sys.stderr)
        return 2
    out = Path(args.out)
    existing = [str(out / f) for f in RESULT_FILES if (out / f).exists()]
    if existing and not args.force:
        print(f"objectir eval: refusing to overwrite {', '.join(existing)}; pass --force", file=sys.stderr)
        return 1
    avail = available_methods()
    if args.methods == "all":
        methods = [m for m in avail if avail[m] is None and (args.detected or not m.endswith("+det"))]
    else:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        if args.detected:
            methods += [m + "+det" for m in methods if m in _OBJECTIR]
    unknown = [m for m in methods if m not in avail]
    if unknown:
        print(
            f"objectir eval: unknown method(s) {', '.join(unknown)}; choose from {', '.join(avail)}",
            file=sys.stderr,
        )
        return 2
    for m in methods:
        if avail[m] is not None:
            print(f"objectir eval: skipping {m}: {avail[m]}", file=sys.stderr)
    published: Any = False
    if args.published is not None:
        published = True if args.published == "auto" else args.published
    command = "objectir eval " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["eval"] else None
    try:
        report = evaluate(
            data,
            methods=methods,
            ratios=args.ratios,
            height_ratios=args.height_ratios or (),
            annotations=args.annotations,
            published=published,
            limit=args.limit,
            progress=not args.quiet,
            command=command or f"objectir eval {args.data}",
        )
    except (FileNotFoundError, ValueError) as err:
        print(f"objectir eval: {err}", file=sys.stderr)
        return 2
    paths = report.write(out, force=args.force)
    if not args.quiet:
        print(report.table())
    for c in report.checks:
        print(f"self-check {'OK' if c['ok'] else 'FAILED'}: {c['text']}")
    print(
        f"wrote {', '.join(str(p) for p in paths)} ({report.meta['wall_seconds']:.0f} s, "
        f"{report.meta['threads']} torch thread(s))"
    )
    return 0 if all(c["ok"] for c in report.checks) else 3


def register(subparsers: Any) -> None:
    """Add ``objectir eval`` to the command line (a plugin of :mod:`objectir.cli`)."""
    p = subparsers.add_parser(
        "eval",
        help="score every method at every ratio on a folder of images with boxes",
        description="Score objectir and baselines by the distortion error (Object-IR, Sec. 3.3) and write "
        "results.json, results.csv and table.md.",
    )
    p.add_argument(
        "data", help="folder with images and annotations.json (retarget-dev format) or a COCO .json"
    )
    p.add_argument("--annotations", help="annotation file (default: DATA/annotations.json or the only .json)")
    p.add_argument(
        "--methods",
        default="solver,scale,crop",
        help="comma-separated: solver, net, net+refine (objectir; +det: detected boxes), scale, crop, sc; "
        "or 'all' (every method installed). Default: solver,scale,crop",
    )
    p.add_argument(
        "--ratios",
        type=_floats,
        default=list(DEFAULT_RATIOS),
        help="width ratios (default 0.5,0.75,1.25,1.5,1.75)",
    )
    p.add_argument(
        "--height-ratios", type=_floats, default=None, help="height ratios to run too (width kept)"
    )
    p.add_argument(
        "--detected", action="store_true", help="also run each objectir method with detected boxes (+det)"
    )
    p.add_argument(
        "--published",
        nargs="?",
        const="auto",
        default=None,
        metavar="FILE",
        help="also score published results (default file: DATA/baseline_boxes.json)",
    )
    p.add_argument("--out", default="objectir-eval", help="output folder (default ./objectir-eval)")
    p.add_argument("--force", action="store_true", help="overwrite existing results")
    p.add_argument("--limit", type=int, default=None, help="only the first N images")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or table on stdout")
    p.set_defaults(func=_cmd_eval)
