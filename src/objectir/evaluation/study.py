"""Blind pairwise study: sheets for raters, a separate key, and the scores of their answers.

The protocol of RetargetMe's user study (Rubinstein et al. 2010, paired comparisons): each rater
sees the input and two results of it, ``A`` and ``B``, from two methods they are not told, and
says which one a typical person would rather use (or ``=``). :func:`make_study` writes the
sheets (``objectir study make``); :func:`score_study` joins the raters' answers with the key and
computes the statistics (``objectir study score``).

Folder layout of a study ``DIR``::

    DIR/rater_1/pair_001.png ...   sheets: the input on top, A and B below, no method names
    DIR/rater_1/INSTRUCTIONS.md    the instruction and the answers format
    DIR/rater_1/answers.jsonl      a template, one line per sheet, for the rater to fill in
    DIR/rater_1/part_1/ ...        with :func:`split_study`: a rater's sheets split between
                                   reviewers, each part a folder as above
    DIR/key/key.jsonl              which method is A and B on every rater's sheet (never shown)
    DIR/key/study.json             how the study was made (data, pairs, ratios, seed, ...)
    DIR/key/outputs/*.png          every method's output, computed once, shared by all raters
    DIR/scores.json, scores.md     written by :func:`score_study`

Convention:
    ``ratio`` is target width / source width (height kept), or ``(height_ratio, width_ratio)``
    for a height or two-axis change (written ``[h, w]`` in the key; reports label them
    ``height 0.6x`` and ``0.8x0.6``). A side of a pair is a method key of
    :func:`~objectir.evaluation.available_methods` (run by
    :func:`~objectir.evaluation.run_method` with the annotated boxes), ``objectir`` (the default
    pipeline ``objectir.retarget(image, ratio)``, which detects its own objects), or
    ``published:CODE`` (published outputs listed in ``DATA/annotations.json``'s ``baselines[]``;
    only the images and ratios they exist for). The preference of a comparison is that of the
    first method of its pair.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import re
import shutil
import sys
import tempfile
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write, write_text

__all__ = ["INSTRUCTION", "make_study", "register", "score_study", "split_study"]

#: The neutral instruction given to every rater (also written into each rater's INSTRUCTIONS.md).
INSTRUCTION = (
    "For each sheet: the top image is the original photo; A and B are two resized versions of it. "
    "Judge which result a typical person would rather use: natural look, objects keep their shape, "
    "nothing important lost, no stretched or smeared regions, no artifacts. "
    "Answer A, B, or = if you truly cannot choose."
)

_FORMAT = "objectir-study/1"
_PUBLISHED = "published:"
_ALIAS = "objectir"
_BACKGROUND = (224, 224, 224)  # neutral light grey
_INK = (32, 32, 32)
_CHOICES = ("A", "B", "=")
_Z95 = 1.959963984540054
_BOOTSTRAP = 2000
_STOPWORDS = frozenset(
    "and are but for from has have its than that the this too was "  # noqa: SIM905
    "were with more less very not one all".split()
)


# ----------------------------------------------------------------------------- sides and pairs


def _parse_pair(pair: str | Sequence[str]) -> tuple[str, str]:
    """``"a:b"`` (``published:CODE`` counts as one side) or ``(a, b)`` -> ``(a, b)``."""
    if isinstance(pair, str):
        tokens = [t.strip() for t in pair.split(":")]
        sides: list[str] = []
        i = 0
        while i < len(tokens):
            if tokens[i] == "published" and i + 1 < len(tokens):
                sides.append(_PUBLISHED + tokens[i + 1])
                i += 2
            else:
                sides.append(tokens[i])
                i += 1
        if len(sides) != 2 or not all(sides):
            raise ValueError(
                f"pair must look like A:B (e.g. objectir:scale or objectir:published:cycleir), got {pair!r}"
            )
        return sides[0], sides[1]
    sides = [str(s) for s in pair]
    if len(sides) != 2:
        raise ValueError(f"pair must have two methods, got {pair!r}")
    return sides[0], sides[1]


def _annotation_file(data: Path) -> Path | None:
    if data.is_file():
        return data
    ann = data / "annotations.json"
    return ann if ann.is_file() else None


def _published_entries(data: Path) -> list[dict[str, Any]]:
    """``baselines[]`` of DATA's annotations (``input``, ``file``, ``method``, ``width_ratio``)."""
    ann = _annotation_file(data)
    if ann is None:
        return []
    try:
        raw = json.loads(ann.read_text())
    except (OSError, json.JSONDecodeError):
        return []  # load_dataset reports an unreadable file
    entries = raw.get("baselines", []) if isinstance(raw, dict) else []
    return [
        e for e in entries if isinstance(e, dict) and {"input", "file", "method", "width_ratio"} <= set(e)
    ]


def _check_sides(sides: Iterable[str], published_codes: set[str], data: Path) -> None:
    from .methods import available_methods

    avail = available_methods()
    for side in sides:
        if side == _ALIAS:
            continue
        if side.startswith(_PUBLISHED):
            code = side[len(_PUBLISHED) :]
            if code not in published_codes:
                have = ", ".join(sorted(published_codes)) or "none"
                raise ValueError(
                    f"unknown published method {side!r}: {data} lists published outputs of {have} "
                    "(annotations.json baselines[])"
                )
            continue
        if side not in avail:
            known = [_ALIAS, *avail, *(_PUBLISHED + c for c in sorted(published_codes))]
            raise ValueError(f"unknown method {side!r}; choose from {', '.join(known)}")
        if avail[side] is not None:
            raise ValueError(f"method {side!r} cannot run here: {avail[side]}")


#: A study's ratio: a width ratio, or ``(height_ratio, width_ratio)`` where the height changes.
Ratio = float | tuple[float, float]


def _ratio_id(ratio: Ratio) -> float | None:
    """The width ratio that published outputs are indexed by; ``None`` where the height changes
    (published outputs are width changes)."""
    return None if isinstance(ratio, tuple) else round(float(ratio), 6)


def _as_ratio(r: Any) -> Ratio:
    """A ratio as given (a number, or a ``(height_ratio, width_ratio)`` pair, e.g. from JSON) in its
    canonical form: a width-only pair becomes its width ratio."""
    if isinstance(r, (list, tuple)):
        h, w = (float(v) for v in r)
        return w if h == 1.0 else (h, w)
    return float(r)


def _as_json(r: Ratio) -> float | list[float]:
    """A ratio as written in the key and ``study.json``: a number, or ``[h, w]``."""
    return [r[0], r[1]] if isinstance(r, tuple) else r


def _ratio_text(r: Ratio) -> str:
    """``0.5x`` (width), ``height 0.6x``, or ``0.8x0.6`` (height x width)."""
    if not isinstance(r, tuple):
        return f"{r:g}x"
    h, w = r
    return f"height {h:g}x" if w == 1.0 else f"{h:g}x{w:g}"


def _ratio_tag(r: Ratio) -> str:
    """The ratio in output file names: ``0.5x``, ``h0.6x``, ``0.8x0.6``."""
    return _ratio_text(r).replace("height ", "h")


def _safe(method: str) -> str:
    return re.sub(r"[^A-Za-z0-9+.-]", "-", method)


# ----------------------------------------------------------------------------- sheets


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the small bitmap font
        return ImageFont.load_default()


def _fit_height(img: np.ndarray, height: int) -> Any:
    from PIL import Image

    im = Image.fromarray(np.ascontiguousarray(img[..., :3]), "RGB")
    w = max(1, round(im.width * height / im.height))
    return im.resize((w, height), Image.Resampling.LANCZOS)


def _sheet(image: np.ndarray, a: np.ndarray, b: np.ndarray, height: int) -> Any:
    """The input on top; ``A`` and ``B`` side by side below; all three scaled by one factor, which
    makes the tallest ``height`` pixels tall (all three, in a width change): a height change shows
    the results at their true size relative to the input."""
    from PIL import Image, ImageDraw

    tallest = max(x.shape[0] for x in (image, a, b))
    top, ia, ib = (_fit_height(x, max(1, round(x.shape[0] * height / tallest))) for x in (image, a, b))
    row_h = max(ia.height, ib.height)
    gap = max(6, height // 30)
    margin = 2 * gap
    font = _font(max(12, height // 12))
    draw_probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    label_h = max(draw_probe.textbbox((0, 0), t, font=font)[3] for t in ("A", "B")) + gap
    row_w = ia.width + gap + ib.width
    width = max(top.width, row_w) + 2 * margin
    total_h = margin + top.height + 2 * gap + label_h + row_h + margin
    sheet = Image.new("RGB", (width, total_h), _BACKGROUND)
    sheet.paste(top, ((width - top.width) // 2, margin))
    y_label = margin + top.height + 2 * gap
    y_row = y_label + label_h
    x = (width - row_w) // 2
    draw = ImageDraw.Draw(sheet)
    for label, im in (("A", ia), ("B", ib)):
        box = draw.textbbox((0, 0), label, font=font)
        draw.text((x + (im.width - (box[2] - box[0])) // 2 - box[0], y_label), label, fill=_INK, font=font)
        sheet.paste(im, (x, y_row))
        x += im.width + gap
    return sheet


def _rater_instructions(n_sheets: int, digits: int, files: Sequence[str] | None = None) -> str:
    """A rater's INSTRUCTIONS.md: all ``n_sheets`` sheets, or those ``files`` of a part."""
    first, last = f"pair_{1:0{digits}d}.png", f"pair_{n_sheets:0{digits}d}.png"
    which = f"There are {n_sheets} sheets, `{first}` to `{last}`."
    if files is not None:
        first, last = files[0], files[-1]
        which = f"This folder holds {len(files)} sheets, `{first}` to `{last}`."
    second = f"pair_{2:0{digits}d}.png" if files is None else (files[1] if len(files) > 1 else first)
    return f"""# Instructions

{INSTRUCTION}

{which} Look at them in this order, each on its own,
at a size where you see the whole sheet.

## Your answers

Fill in `answers.jsonl` in this folder: one line per sheet, already listed, each a JSON object.
Replace `null` after `"choice"` with `"A"`, `"B"` or `"="`. Optionally set `"strength"` to 1
(slight preference), 2 (clear) or 3 (strong), and write a few words in `"reason"`:

    {{"file": "{first}", "choice": "A", "strength": 2, "reason": "the person in B is squashed"}}
    {{"file": "{second}", "choice": "=", "strength": null, "reason": ""}}

Leave a line with `"choice": null` if you skip a sheet. Send back the whole file.
"""


def _is_study(folder: Path) -> bool:
    return (folder / "key" / "study.json").is_file()


def make_study(
    data: str | os.PathLike[str],
    pairs: Sequence[str | Sequence[str]],
    ratios: float | Sequence[float | Sequence[float]],
    raters: int,
    out: str | os.PathLike[str],
    *,
    seed: int = 0,
    limit: int | None = None,
    force: bool = False,
    height: int = 360,
    progress: bool = False,
    axis: Any = None,
    faces: Any = None,
    changed_only: float | None = None,
) -> Path:
    """Write a blind pairwise study: one folder of sheets per rater and a separate key.

    Every comparison (pair of methods, ratio, image) becomes one sheet for every rater. Each
    rater gets all sheets, in an order of their own, and with sides of their own: within a rater
    the first method of a pair is ``A`` on half of the sheets (random which), ``B`` on the others.
    Both are drawn from ``seed`` and the rater's number, so the same call writes the same study.
    Each method's output for an image and ratio is computed once (cached in ``out/key/outputs``).

    Convention:
        ``ratio`` is target width / source width (height kept), or ``(height_ratio,
        width_ratio)`` for a height or two-axis change. A sheet shows the input on top
        and ``A`` and ``B`` side by side below, all three scaled (Lanczos) by the one factor that
        makes the tallest ``height`` pixels tall (so in a width change all three are), on a
        light-grey background; labelled only ``A`` and ``B``.

    Args:
        data: folder with images and annotations (see :func:`~objectir.evaluation.load_dataset`);
            published outputs come from its ``annotations.json`` ``baselines[]``.
        pairs: method pairs, ``"first:second"`` or ``(first, second)``: keys of
            :func:`~objectir.evaluation.available_methods`, ``"objectir"`` (``retarget(image,
            ratio)`` with its own detection) or ``"published:CODE"``.
        ratios: width ratios, or ``(height_ratio, width_ratio)`` pairs (e.g. ``(0.6, 1.0)`` for a
            height change; published outputs exist only for width changes).
        raters: number of raters (folders ``rater_1`` ... ``rater_K``).
        out: the study folder (new, empty, or with ``force`` an earlier study, which is replaced
            whole, answers included).
        seed: seed of the sheet orders and side assignments (an int >= 0).
        limit: only the first ``limit`` images.
        force: replace an existing study at ``out``.
        height: display height in pixels of the tallest of the input and the results (of all
            three in a width change).
        progress: show progress bars.
        axis: options of the axis method for the ``"objectir"`` side: an
            :class:`~objectir.axis.AxisConfig` (``retarget(image, ratio,
            retargeter=Retargeter(axis=axis))``), to rate a variant of the default; recorded in
            the key's ``study.json``. ``None``: the default.
        faces: the face detector of the ``"objectir"`` side, a name of
            :data:`objectir.retarget.FACE_DETECTORS` (``Retargeter(faces=faces)``), to rate
            another face detector against the default; recorded in ``study.json``. ``None``: the
            default.
        changed_only: a threshold in grey levels (0-255): only comparisons whose two outputs
            differ by more than it on average (or in size) get sheets, the rest are listed as
            ``unchanged`` in ``study.json`` (a direct A/B of a variant against the default,
            ``--pair objectir:auto+det``, is then rated only where the variant changes the
            output). ``None``: every comparison.

    Returns:
        ``out`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: a malformed pair, an unknown method (the message lists the known ones), a
            method that cannot run here (the message says why), bad ratios, raters, seed or
            height, or no comparison to make.
        FileNotFoundError: the data or a published output is missing.
        FileExistsError: ``out`` holds a study and ``force`` is false, or holds other files.

    Example:
        >>> import json, tempfile; from pathlib import Path; from PIL import Image
        >>> root = Path(tempfile.mkdtemp()); (root / "images").mkdir()
        >>> Image.new("RGB", (48, 32), "teal").save(root / "images" / "a.png")
        >>> ann = {"images": [{"file": "a.png", "boxes": [{"xyxy": [4, 4, 20, 28]}]}]}
        >>> _ = (root / "annotations.json").write_text(json.dumps(ann))
        >>> study = make_study(root, ["scale:crop"], [0.5, 1.5], 2, root / "study", height=48)
        >>> sorted(p.name for p in (study / "rater_1").iterdir())
        ['INSTRUCTIONS.md', 'answers.jsonl', 'pair_001.png', 'pair_002.png']
    """
    from tqdm import tqdm

    from .data import load_dataset

    root = Path(data)
    if not root.exists():
        raise FileNotFoundError(f"data {root} does not exist")
    ratio_list, pair_list = _check_study_args(pairs, ratios, raters, seed, height, limit)
    from ..axis import AxisConfig

    if axis is not None and not isinstance(axis, AxisConfig):
        raise ValueError(f"axis must be an objectir.axis.AxisConfig or None, got {type(axis).__name__}")
    from ..retarget import FACE_DETECTORS

    if faces is not None and faces not in FACE_DETECTORS:
        raise ValueError(f"faces must be one of {', '.join(FACE_DETECTORS)} or None, got {faces!r}")
    if changed_only is not None and not (
        isinstance(changed_only, (int, float)) and not isinstance(changed_only, bool) and changed_only >= 0
    ):
        raise ValueError(f"changed_only must be a number of grey levels >= 0 or None, got {changed_only!r}")
    published = _published_entries(root)
    _check_sides(dict.fromkeys(s for p in pair_list for s in p), {str(e["method"]) for e in published}, root)
    out = Path(out)
    _check_out(out, force)
    samples = load_dataset(root, limit=limit)
    pub_index: dict[tuple[str, str, float], dict[str, Any]] = {}
    for e in published:
        pub_index.setdefault((str(e["method"]), Path(e["input"]).name, _ratio_id(e["width_ratio"])), e)
    comparisons, skipped = _plan(pair_list, ratio_list, [s.name for s in samples], pub_index)
    stems = Counter(Path(s.name).stem for s in samples)

    def out_name(method: str, image: str, ratio: Ratio) -> str:
        stem = Path(image).stem if stems[Path(image).stem] == 1 else image.replace(".", "_")
        return f"{stem}_{_ratio_tag(ratio)}_{_safe(method)}.png"

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        (tmp / "key" / "outputs").mkdir(parents=True)
        inputs, outputs, failures = _compute_outputs(
            comparisons, {s.name: s for s in samples}, root, pub_index, progress, axis, faces
        )
        for (method, image, ratio), res in outputs.items():
            _save_png(res, tmp / "key" / "outputs" / out_name(method, image, ratio))
        made = [c for c in comparisons if (c[0], c[3], c[2]) in outputs and (c[1], c[3], c[2]) in outputs]
        if not made:
            raise ValueError(
                "every comparison failed: "
                + "; ".join(f"{f['method']} on {f['image']}: {f['error']}" for f in failures[:3])
            )
        unchanged: list[dict[str, Any]] = []
        if changed_only is not None:
            kept = []
            for a, b, r, im in made:
                if _differ(outputs[(a, im, r)], outputs[(b, im, r)], changed_only):
                    kept.append((a, b, r, im))
                else:
                    unchanged.append({"pair": [a, b], "ratio": _as_json(r), "image": im})
            if not kept:
                raise ValueError(
                    f"changed_only={changed_only:g}: no comparison's two outputs differ by more than "
                    f"{changed_only:g} grey levels on average ({len(made)} compared); nothing to rate"
                )
            made = kept
        n = len(made)
        digits = max(3, len(str(n)))
        key_lines = []
        for k in range(1, raters + 1):
            rng = np.random.default_rng([int(seed), k])
            order = rng.permutation(n)
            swap = rng.permutation(np.arange(n) % 2).astype(bool)  # the first method is B on half
            folder = tmp / f"rater_{k}"
            folder.mkdir()
            answers = []
            for pos, idx in enumerate(tqdm(order, desc=f"rater {k}", unit="sheet", disable=not progress)):
                a, b, ratio, image = made[int(idx)]
                jratio = _as_json(ratio)
                side_a, side_b = (b, a) if swap[pos] else (a, b)
                fname = f"pair_{pos + 1:0{digits}d}.png"
                sheet = _sheet(
                    inputs[image], outputs[(side_a, image, ratio)], outputs[(side_b, image, ratio)], height
                )
                _save_pil(sheet, folder / fname)
                key_lines.append(
                    {
                        "rater": k,
                        "file": fname,
                        "image": image,
                        "ratio": jratio,
                        "A": side_a,
                        "B": side_b,
                        "pair": [a, b],
                        "A_output": out_name(side_a, image, ratio),
                        "B_output": out_name(side_b, image, ratio),
                    }
                )
                answers.append(json.dumps({"file": fname, "choice": None, "strength": None, "reason": ""}))
            write_text(folder / "answers.jsonl", "\n".join(answers) + "\n")
            write_text(folder / "INSTRUCTIONS.md", _rater_instructions(n, digits))
        write_text(tmp / "key" / "key.jsonl", "".join(json.dumps(line) + "\n" for line in key_lines))
        from .. import __version__

        meta = {
            "format": _FORMAT,
            "data": str(root.resolve()),
            "pairs": [list(p) for p in pair_list],
            "ratios": [_as_json(r) for r in ratio_list],
            "raters": raters,
            "seed": int(seed),
            "height": height,
            "limit": limit,
            "images": [s.name for s in samples],
            "comparisons": [
                {
                    "pair": [a, b],
                    "ratio": _as_json(r),
                    "image": im,
                    "outputs": [out_name(a, im, r), out_name(b, im, r)],
                }
                for a, b, r, im in made
            ],
            "sheets_per_rater": n,
            "failures": failures,
            "skipped": skipped,
            "changed_only": changed_only,
            "unchanged": unchanged,
            "instruction": INSTRUCTION,
            "objectir": __version__,
            "axis": None if axis is None else dataclasses.asdict(axis),
            "faces": faces,
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }
        write_text(tmp / "key" / "study.json", json.dumps(meta, indent=2) + "\n")
        _install(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _check_study_args(
    pairs: Sequence[str | Sequence[str]],
    ratios: Any,
    raters: Any,
    seed: Any,
    height: Any,
    limit: Any,
) -> tuple[list[Ratio], list[tuple[str, str]]]:
    bad = ValueError(
        "ratios must be positive numbers (target width / source width) or (height_ratio, "
        f"width_ratio) pairs of positive numbers, not both 1, got {ratios!r}"
    )
    items = [ratios] if isinstance(ratios, (int, float)) and not isinstance(ratios, bool) else ratios
    try:
        raw = list(items)
        ratio_list = [_as_ratio(r) for r in raw]
    except (TypeError, ValueError):
        raise bad from None
    if any(isinstance(r, bool) for r in raw) or any(
        isinstance(r, (list, tuple)) and len(r) != 2 for r in raw
    ):
        raise bad
    values = [v for r in ratio_list for v in (r if isinstance(r, tuple) else (r,))]
    same = any(isinstance(r, (list, tuple)) and tuple(map(float, r)) == (1.0, 1.0) for r in raw)
    if not ratio_list or same or any(not math.isfinite(v) or v <= 0 for v in values):
        raise bad
    if isinstance(raters, bool) or not isinstance(raters, int) or raters < 1:
        raise ValueError(f"raters must be a positive int, got {raters!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if isinstance(height, bool) or not isinstance(height, int) or height < 16:
        raise ValueError(f"height must be an int >= 16 (pixels), got {height!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit must be a positive int or None, got {limit!r}")
    pair_list = [_parse_pair(p) for p in ([pairs] if isinstance(pairs, str) else pairs)]
    if not pair_list:
        raise ValueError("pairs must name at least one pair of methods (e.g. objectir:scale)")
    seen: set[frozenset[str]] = set()
    for a, b in pair_list:
        if a == b:
            raise ValueError(f"pair {a}:{b} compares a method with itself")
        if frozenset((a, b)) in seen:
            raise ValueError(f"pair {a}:{b} is given twice (in either order)")
        seen.add(frozenset((a, b)))
    return list(dict.fromkeys(ratio_list)), pair_list


def _check_out(out: Path, force: bool) -> None:
    """Raise unless ``out`` is new, empty, or (with ``force``) an earlier study."""
    if not out.exists():
        return
    if not out.is_dir():
        raise FileExistsError(f"study folder {out} is a file; choose another --out")
    if not any(out.iterdir()):
        return
    if not _is_study(out):
        raise FileExistsError(
            f"{out} exists and is not an objectir study (no key/study.json); choose a new or empty folder"
        )
    if not force:
        raise FileExistsError(f"refusing to overwrite the study in {out}; pass --force to replace it")


_Comparison = tuple[str, str, Ratio, str]  # first, second, ratio, image


def _plan(
    pairs: Sequence[tuple[str, str]],
    ratios: Sequence[Ratio],
    images: Sequence[str],
    pub_index: dict[tuple[str, str, float], dict[str, Any]],
) -> tuple[list[_Comparison], list[dict[str, Any]]]:
    """Every (pair, ratio, image) both sides exist for, and the (pair, ratio) left without any."""

    def has(side: str, image: str, ratio: Ratio) -> bool:
        code = side[len(_PUBLISHED) :]
        return not side.startswith(_PUBLISHED) or (code, image, _ratio_id(ratio)) in pub_index

    comparisons = [
        (a, b, r, im) for a, b in pairs for r in ratios for im in images if has(a, im, r) and has(b, im, r)
    ]
    skipped = [
        {
            "pair": [a, b],
            "ratio": _as_json(r),
            "reason": "no image has outputs of both at this ratio",
        }
        for a, b in pairs
        for r in ratios
        if not any(c[:3] == (a, b, r) for c in comparisons)
    ]
    for a, b in pairs:
        if not any(c[:2] == (a, b) for c in comparisons):
            pub = [s[len(_PUBLISHED) :] for s in (a, b) if s.startswith(_PUBLISHED)]
            at = sorted({k[2] for k in pub_index if pub and k[0] == pub[0]})
            where = (
                f"; {_PUBLISHED}{pub[0]} exists at ratios {', '.join(f'{x:g}' for x in at)}" if pub else ""
            )
            raise ValueError(
                f"pair {a}:{b} gives no comparison at ratios {', '.join(_ratio_text(r) for r in ratios)} "
                f"on these {len(images)} images{where}"
            )
    return comparisons, skipped


def _differ(a: np.ndarray, b: np.ndarray, threshold: float) -> bool:
    """Whether two outputs differ in size or by more than ``threshold`` grey levels on average."""
    if a.shape != b.shape:
        return True
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64)).mean()) > threshold


def _compute_outputs(
    comparisons: Sequence[_Comparison],
    samples: dict[str, Any],
    root: Path,
    pub_index: dict[tuple[str, str, float], dict[str, Any]],
    progress: bool,
    axis: Any = None,
    faces: Any = None,
) -> tuple[dict[str, np.ndarray], dict[tuple[str, str, Ratio], np.ndarray], list[dict[str, Any]]]:
    """Each (method, image, ratio) output once: the inputs, the outputs, and the failures."""
    from PIL import Image
    from tqdm import tqdm

    from ..retarget import Retargeter, retarget

    own = None
    if axis is not None or faces is not None:
        own = Retargeter(axis=axis, faces=True if faces is None else faces)
    from .methods import run_method

    inputs: dict[str, np.ndarray] = {}
    outputs: dict[tuple[str, str, Ratio], np.ndarray] = {}
    failures: list[dict[str, Any]] = []
    needed = list(dict.fromkeys((m, c[3], c[2]) for c in comparisons for m in c[:2]))
    for method, image, ratio in tqdm(needed, desc="methods", unit="output", disable=not progress):
        if image not in inputs:
            inputs[image] = samples[image].load()
        img = inputs[image]
        try:
            if method == _ALIAS:
                res = np.asarray(retarget(img, ratio, retargeter=own))
            elif method.startswith(_PUBLISHED):
                e = pub_index[(method[len(_PUBLISHED) :], image, _ratio_id(ratio))]
                path = (root if root.is_dir() else root.parent) / e["file"]
                if not path.is_file():
                    raise FileNotFoundError(f"published output {path} (of {method}) is missing")
                with Image.open(path) as im:
                    res = np.asarray(im.convert("RGB"))
            else:
                res = run_method(method, img, ratio, samples[image].boxes).image
        except FileNotFoundError:
            raise
        except Exception as err:  # recorded; the comparisons that need it are left out
            error = f"{type(err).__name__}: {err}"
            jr = _as_json(ratio)
            failures.append({"method": method, "image": image, "ratio": jr, "error": error})
            continue
        outputs[(method, image, ratio)] = res
    return inputs, outputs, failures


def _save_png(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    _save_pil(Image.fromarray(np.ascontiguousarray(img[..., :3])), path)


def _save_pil(image: Any, path: Path) -> None:
    """Save a PIL image as PNG at ``path`` atomically."""
    atomic_write(path, lambda tmp: image.save(tmp, format="PNG"))


def _install(tmp: Path, out: Path) -> None:
    """Move the finished study ``tmp`` to ``out``, replacing an earlier study there."""
    old = None
    if out.exists():
        if any(out.iterdir()):
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            os.replace(out, old / out.name)
        else:
            out.rmdir()
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _part_folders(rater: Path) -> list[Path]:
    """The ``part_J`` folders :func:`split_study` wrote in a rater's folder, by ``J`` (other
    folders, ``part_old`` say, are not the study's and are left alone)."""
    found = [d for d in rater.glob("part_*") if d.is_dir() and d.name[5:].isdigit()]
    return sorted(found, key=lambda d: int(d.name[5:]))


def split_study(study: str | os.PathLike[str], parts: int, *, force: bool = False) -> list[Path]:
    """Split each rater's sheets between ``parts`` reviewers: ``rater_K/part_J/`` folders.

    A rater's sheets, in their order, are cut into ``parts`` runs of consecutive sheets (the first
    runs one sheet longer where they do not divide evenly); each ``part_J`` folder gets copies of
    its sheets, an ``INSTRUCTIONS.md`` naming them and an ``answers.jsonl`` template, so that one
    reviewer can be given just that folder. :func:`score_study` reads the parts' answers together with
    ``rater_K/answers.jsonl`` as that rater's (a sheet answered in two places is an error).

    Args:
        study: a study folder written by :func:`make_study`.
        parts: reviewers per rater (at least 1, at most the sheets per rater).
        force: replace existing part folders (their answers included).

    Returns:
        The part folders, rater by rater.

    Raises:
        FileNotFoundError: ``study`` is not a study. ValueError: a bad ``parts``.
        FileExistsError: part folders exist and ``force`` is false.

    Example:
        >>> import json, tempfile; from pathlib import Path; from PIL import Image
        >>> root = Path(tempfile.mkdtemp()); (root / "images").mkdir()
        >>> Image.new("RGB", (48, 32), "teal").save(root / "images" / "a.png")
        >>> ann = {"images": [{"file": "a.png", "boxes": [{"xyxy": [4, 4, 20, 28]}]}]}
        >>> _ = (root / "annotations.json").write_text(json.dumps(ann))
        >>> study = make_study(root, ["scale:crop"], [0.5, 1.5, 0.75], 1, root / "study", height=32)
        >>> [(d.name, sorted(p.name for p in d.glob("pair_*"))) for d in split_study(study, 2)]
        [('part_1', ['pair_001.png', 'pair_002.png']), ('part_2', ['pair_003.png'])]
    """
    root = Path(study)
    if not _is_study(root):
        raise FileNotFoundError(f"{root} is not a study written by objectir study make (no key/study.json)")
    key = _read_key(root)
    by_rater: dict[int, list[str]] = defaultdict(list)
    for line in key:
        by_rater[int(line["rater"])].append(line["file"])
    n = min((len(v) for v in by_rater.values()), default=0)
    if isinstance(parts, bool) or not isinstance(parts, int) or not 1 <= parts <= max(n, 1):
        raise ValueError(f"parts must be an int from 1 to the sheets per rater ({n}), got {parts!r}")
    existing = [str(p) for k in sorted(by_rater) for p in _part_folders(root / f"rater_{k}")]
    if existing and not force:
        raise FileExistsError(
            f"{root} is already split ({existing[0]} ...); pass --force to split it again "
            "(the parts' answers are lost)"
        )
    digits = max(3, len(str(n)))
    folders = []
    for k in sorted(by_rater):
        rater = root / f"rater_{k}"
        for old in _part_folders(rater):
            shutil.rmtree(old)
        files = sorted(by_rater[k])
        sizes = [len(files) // parts + (j < len(files) % parts) for j in range(parts)]  # first ones larger
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        for j in range(parts):
            mine = files[bounds[j] : bounds[j + 1]]
            folder = rater / f"part_{j + 1}"
            folder.mkdir()
            for f in mine:
                shutil.copyfile(rater / f, folder / f)
            template = [json.dumps({"file": f, "choice": None, "strength": None, "reason": ""}) for f in mine]
            write_text(folder / "answers.jsonl", "\n".join(template) + "\n")
            write_text(folder / "INSTRUCTIONS.md", _rater_instructions(len(files), digits, mine))
            folders.append(folder)
    return folders


# ----------------------------------------------------------------------------- statistics


def _wilson(successes: float, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion (``successes`` may be fractional: ties count half)."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(max(p * (1 - p) / n + z * z / (4 * n * n), 0.0)) / denom
    # rounded so that p = 0 or 1 gives exactly 0 or 1 at that end
    return max(0.0, round(centre - half, 12)), min(1.0, round(centre + half, 12))


def _bootstrap_images(per_image: Sequence[tuple[float, int]], seed: int = 0) -> tuple[float, float]:
    """Percentile 95% interval of the preference, resampling images (each with all its judgements)."""
    if not per_image:
        return math.nan, math.nan
    score = np.array([s for s, _ in per_image], dtype=np.float64)
    count = np.array([c for _, c in per_image], dtype=np.float64)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(per_image), size=(_BOOTSTRAP, len(per_image)))
    prefs = score[idx].sum(axis=1) / count[idx].sum(axis=1)
    lo, hi = np.percentile(prefs, [2.5, 97.5])
    return float(lo), float(hi)


def _agreement(items: Sequence[Sequence[str]]) -> tuple[float, float, int]:
    """Mean fraction of agreeing rater pairs per item, Fleiss' kappa, and the items used (>= 2 raters).

    Items may have different numbers of judgements; kappa uses the pooled category shares. It is
    NaN when every judgement falls in one category (no disagreement possible by chance or not).
    """
    used = [list(c) for c in items if len(c) >= 2]
    if not used:
        return math.nan, math.nan, 0
    per_item = []
    totals: Counter[str] = Counter()
    for cats in used:
        m = len(cats)
        counts = Counter(cats)
        totals.update(counts)
        per_item.append(sum(v * (v - 1) for v in counts.values()) / (m * (m - 1)))
    p_bar = float(np.mean(per_item))
    n_all = sum(totals.values())
    p_e = sum((v / n_all) ** 2 for v in totals.values())
    kappa = math.nan if p_e >= 1 - 1e-12 else (p_bar - p_e) / (1 - p_e)
    return p_bar, kappa, len(used)


def _bradley_terry(
    wins: dict[tuple[str, str], float], methods: Sequence[str], iterations: int = 10000
) -> dict[str, float] | None:
    """Bradley-Terry strengths (sum 1) by Hunter's MM iteration, or ``None`` if the graph is split.

    ``wins[(i, j)]`` is how often ``i`` beat ``j`` (ties counted half to each). Every compared pair
    gets one virtual tie (half a win each way), so that a method that won or lost every judgement
    still gets a finite strength.
    """
    w: dict[tuple[str, str], float] = defaultdict(float)
    pairs = {frozenset(k) for k, v in wins.items() if v > 0 or wins.get((k[1], k[0]), 0) > 0}
    for (i, j), v in wins.items():
        w[(i, j)] += v
    for pr in pairs:
        i, j = sorted(pr)
        w[(i, j)] += 0.5
        w[(j, i)] += 0.5
    # connected?
    reach, todo = {methods[0]}, [methods[0]]
    while todo:
        i = todo.pop()
        for pr in pairs:
            if i in pr:
                (j,) = pr - {i}
                if j not in reach:
                    reach.add(j)
                    todo.append(j)
    if len(reach) != len(methods):
        return None
    p = dict.fromkeys(methods, 1.0 / len(methods))
    for _ in range(iterations):
        new = {}
        for i in methods:
            total_wins = sum(w[(i, j)] for j in methods if j != i)
            denom = sum((w[(i, j)] + w[(j, i)]) / (p[i] + p[j]) for j in methods if j != i)
            new[i] = total_wins / denom if denom > 0 else p[i]
        s = sum(new.values())
        new = {k: v / s for k, v in new.items()}
        change = max(abs(new[k] - p[k]) / p[k] for k in methods)
        p = new
        if change < 1e-12:
            break
    return p


def _words(text: str) -> list[str]:
    return [t for t in re.findall(r"[a-z][a-z'-]+", text.lower()) if len(t) > 2 and t not in _STOPWORDS]


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    return x


# ----------------------------------------------------------------------------- scoring


def _read_key(folder: Path) -> list[dict[str, Any]]:
    path = folder / "key" / "key.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"no key at {path}: is {folder} a study written by objectir study make?")
    lines = []
    for no, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as err:
                raise ValueError(f"{path}, line {no}: malformed JSON ({err.msg})") from None
            if isinstance(obj, dict) and "ratio" in obj:
                obj["ratio"] = _as_ratio(obj["ratio"])  # [h, w] pairs: hashable, comparable
            lines.append(obj)
    return lines


def _read_answers(path: Path, sheets: set[str], rater: str) -> dict[str, dict[str, Any]]:
    """``{file: answer}`` of one rater's answers.jsonl (unanswered lines, ``choice`` null, left out)."""
    answers: dict[str, dict[str, Any]] = {}
    first_line: dict[str, int] = {}
    for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        where = f"{path}, line {no}"
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(f"{where}: malformed JSON ({err.msg} at column {err.colno})") from None
        if not isinstance(obj, dict):
            raise ValueError(f'{where}: each line must be a JSON object {{"file": ..., "choice": ...}}')
        name = obj.get("file")
        if not isinstance(name, str) or not name:
            raise ValueError(f'{where}: "file" must name a sheet (e.g. "pair_001.png"), got {name!r}')
        name = Path(name).name
        if name not in sheets and name + ".png" in sheets:
            name += ".png"
        if name not in sheets:
            some = sorted(sheets)
            raise ValueError(
                f"{where}: sheet {obj['file']!r} does not exist in {rater} "
                f"(its sheets are {some[0]} ... {some[-1]})"
            )
        if name in first_line:
            raise ValueError(f"{where}: {name} is answered twice (first on line {first_line[name]})")
        first_line[name] = no
        choice = obj.get("choice")
        if choice is None or (isinstance(choice, str) and not choice.strip()):
            continue
        c = choice.strip().upper() if isinstance(choice, str) else choice
        if c not in _CHOICES:
            raise ValueError(f'{where}: choice must be "A", "B" or "=", got {choice!r}')
        strength = obj.get("strength")
        if strength is not None and (
            isinstance(strength, bool) or not isinstance(strength, int) or not 1 <= strength <= 3
        ):
            raise ValueError(f"{where}: strength must be 1, 2, 3 or null, got {strength!r}")
        reason = obj.get("reason") or ""
        if not isinstance(reason, str):
            raise ValueError(f"{where}: reason must be text, got {reason!r}")
        answers[name] = {"choice": c, "strength": strength, "reason": reason}
    return answers


def score_study(folder: str | os.PathLike[str], *, write: bool = True, force: bool = False) -> dict[str, Any]:
    """Score a study: join each rater's ``answers.jsonl`` with the key and compute the statistics.

    Per comparison (pair of methods and ratio; "first" is the pair's first method):

    - ``preference``: (first's wins + ties / 2) / judgements, with a 95% **Wilson score interval**
      (``ci95``; judgements treated as independent) and a 95% percentile **bootstrap over images**
      (``ci95_images``; 2000 resamples of the images, each with all its judgements, seed 0);
    - judgement counts (``first_wins``, ``ties``, ``second_wins``) and the mean ``strength`` given
      for each side;
    - ``majority``: the fraction of images that the first method wins by majority (more of the
      image's judgements for it than against it; ``images_tied`` have as many of each);
    - ``agreement``: the mean fraction of rater pairs that agree per sheet (first / tie / second),
      and ``fleiss_kappa`` (``None`` when every judgement is the same, where kappa is undefined).

    With more than two methods at a ratio, Bradley-Terry strengths (Hunter's MM iteration; one
    virtual tie per compared pair). Missing answer files and unanswered sheets are counted.

    Args:
        folder: a study written by :func:`make_study`.
        write: write ``folder/scores.json`` and ``folder/scores.md`` (atomically).
        force: overwrite existing scores.

    Returns:
        The scores (what ``scores.json`` holds); ``NaN`` is ``None``.

    Raises:
        FileNotFoundError: no key in ``folder``.
        ValueError: a malformed answers line, an answer for a sheet that does not exist, a bad
            choice or strength (each message names the file and line).
        FileExistsError: scores exist, ``write`` is true and ``force`` is false.
    """
    root = Path(folder)
    key = _read_key(root)
    existing = [str(p) for p in (root / "scores.json", root / "scores.md") if p.exists()]
    if write and existing and not force:
        raise FileExistsError(f"refusing to overwrite {', '.join(existing)}; pass --force")
    meta: dict[str, Any] = {}
    if (root / "key" / "study.json").is_file():
        meta = json.loads((root / "key" / "study.json").read_text())
    judgements, missing_files, unanswered = _collect(root, key)
    pairs = [tuple(p) for p in meta.get("pairs") or dict.fromkeys(tuple(line["pair"]) for line in key)]
    ratios = [_as_ratio(r) for r in meta.get("ratios") or []] or list(
        dict.fromkeys(sorted((line["ratio"] for line in key), key=lambda r: (isinstance(r, tuple), r)))
    )
    comparisons = []
    all_items: list[list[str]] = []
    for first, second in pairs:
        for ratio in ratios:
            n_images = len(
                {
                    line["image"]
                    for line in key
                    if tuple(line["pair"]) == (first, second) and line["ratio"] == ratio
                }
            )
            if n_images:
                items = [js for it, js in judgements.items() if it[:3] == (first, second, ratio)]
                comparisons.append(_comparison_stats(first, second, ratio, items, n_images))
                all_items += [[j[0] for j in js] for js in items]
    bt = [b for b in (_bt_at(ratio, judgements) for ratio in ratios) if b is not None]
    agree, kappa, n_agree = _agreement(all_items)
    scores = {
        "study": {
            "folder": str(root),
            "raters": len({line["rater"] for line in key}),
            "sheets": len(key),
            "judgements": sum(len(js) for js in judgements.values()),
            "pairs": [list(p) for p in pairs],
            "ratios": [_as_json(r) for r in ratios],
            "interval": "ci95: Wilson score interval over judgements; ci95_images: percentile bootstrap "
            f"over images ({_BOOTSTRAP} resamples, seed 0)",
            "data": meta.get("data"),
            "seed": meta.get("seed"),
        },
        "comparisons": comparisons,
        "bradley_terry": bt,
        "agreement": {"agreement": agree, "fleiss_kappa": kappa, "sheets": n_agree},
        "reasons": _reason_words(judgements),
        "missing": {
            "answer_files": missing_files,
            "unanswered": unanswered,
            "unanswered_total": sum(unanswered.values()),
        },
    }
    scores = dict(_nan_to_none(scores))
    if write:
        write_text(root / "scores.json", json.dumps(scores, indent=2, allow_nan=False) + "\n")
        write_text(root / "scores.md", _markdown(scores))
    return scores


# one judgement: category ("first", "tie", "second"), strength, reason, the chosen method (None: tie)
_Judgement = tuple[str, int | None, str, str | None]


def _collect(
    root: Path, key: Sequence[dict[str, Any]]
) -> tuple[dict[_Comparison, list[_Judgement]], list[str], dict[str, int]]:
    """Judgements per sheet (first, second, ratio, image), missing answer files, unanswered counts."""
    by_rater: dict[int, dict[str, dict[str, Any]]] = defaultdict(dict)
    for line in key:
        by_rater[int(line["rater"])][line["file"]] = line
    judgements: dict[_Comparison, list[_Judgement]] = defaultdict(list)
    missing_files: list[str] = []
    unanswered: dict[str, int] = {}
    for k in sorted(by_rater):
        name, sheets = f"rater_{k}", by_rater[k]
        path = root / name / "answers.jsonl"
        parts = _part_folders(root / name)
        part_files = [d / "answers.jsonl" for d in parts if (d / "answers.jsonl").is_file()]
        missing_files += [
            f"{name}/{d.name}/answers.jsonl" for d in parts if not (d / "answers.jsonl").is_file()
        ]
        if not path.is_file() and not part_files:
            missing_files.append(f"{name}/answers.jsonl")
            unanswered[name] = len(sheets)
            continue
        answers: dict[str, dict[str, Any]] = {}
        where: dict[str, Path] = {}
        for f in [path] * path.is_file() + part_files:  # a rater's own file, then its parts'
            for fname, ans in _read_answers(f, set(sheets), name).items():
                if fname in answers:
                    raise ValueError(f"{fname} of {name} is answered in both {where[fname]} and {f}")
                answers[fname], where[fname] = ans, f
        unanswered[name] = len(sheets) - len(answers)
        for fname, ans in answers.items():
            line = sheets[fname]
            first, second = line["pair"]
            chosen = None if ans["choice"] == "=" else line[ans["choice"]]
            cat = "tie" if chosen is None else ("first" if chosen == first else "second")
            judgements[(first, second, line["ratio"], line["image"])].append(
                (cat, ans["strength"], ans["reason"], chosen)
            )
    return judgements, missing_files, unanswered


def _comparison_stats(
    first: str, second: str, ratio: float, items: Sequence[Sequence[_Judgement]], n_images: int
) -> dict[str, Any]:
    """The statistics of one comparison; ``items``: the judgements of each image's sheets."""
    cats = [j[0] for js in items for j in js]
    n = len(cats)
    fw, ties, sw = cats.count("first"), cats.count("tie"), cats.count("second")
    per_image, margins = [], []
    for js in items:
        c = [j[0] for j in js]
        per_image.append((c.count("first") + c.count("tie") / 2, len(c)))
        margins.append(c.count("first") - c.count("second"))
    agree, kappa, n_agree = _agreement([[j[0] for j in js] for js in items])

    def mean_strength(side: str) -> float:
        vals = [j[1] for js in items for j in js if j[0] == side and j[1] is not None]
        return float(np.mean(vals)) if vals else math.nan

    won = sum(m > 0 for m in margins)
    return {
        "first": first,
        "second": second,
        "ratio": ratio,
        "judgements": n,
        "first_wins": fw,
        "ties": ties,
        "second_wins": sw,
        "preference": (fw + ties / 2) / n if n else math.nan,
        "ci95": list(_wilson(fw + ties / 2, n)),
        "ci95_images": list(_bootstrap_images(per_image)),
        "images": len(items),
        "images_in_study": n_images,
        "images_first": won,
        "images_second": sum(m < 0 for m in margins),
        "images_tied": sum(m == 0 for m in margins),
        "majority": won / len(items) if items else math.nan,
        "agreement": agree,
        "fleiss_kappa": kappa,
        "agreement_sheets": n_agree,
        "strength_first": mean_strength("first"),
        "strength_second": mean_strength("second"),
    }


def _bt_at(ratio: float, judgements: dict[_Comparison, list[_Judgement]]) -> dict[str, Any] | None:
    """Bradley-Terry strengths at one ratio, or ``None`` with two methods or fewer there."""
    wins: dict[tuple[str, str], float] = defaultdict(float)
    methods: list[str] = []
    counts: Counter[str] = Counter()
    for (first, second, r, _), js in judgements.items():
        if r != ratio:
            continue
        methods += [m for m in (first, second) if m not in methods]
        for cat, *_ in js:
            counts.update((first, second))
            if cat == "first":
                wins[(first, second)] += 1
            elif cat == "second":
                wins[(second, first)] += 1
            else:
                wins[(first, second)] += 0.5
                wins[(second, first)] += 0.5
    if len(methods) <= 2:
        return None
    strengths = _bradley_terry(wins, methods)
    if strengths is None:
        return {"ratio": ratio, "methods": [], "note": "the compared pairs do not connect all methods"}
    mean_log = float(np.mean([math.log(v) for v in strengths.values()]))
    return {
        "ratio": ratio,
        "methods": [
            {
                "method": m,
                "strength": strengths[m],
                "log_strength": math.log(strengths[m]) - mean_log,
                "wins": sum(v for (i, _), v in wins.items() if i == m),
                "judgements": counts[m],
            }
            for m in sorted(methods, key=lambda m: -strengths[m])
        ],
        "note": "strengths sum to 1; P(i preferred to j) = s_i / (s_i + s_j)",
    }


def _reason_words(judgements: dict[_Comparison, list[_Judgement]]) -> dict[str, list[list[Any]]]:
    """The 8 most common words of the reasons, per chosen method (``=`` for ties)."""
    words: dict[str, Counter[str]] = defaultdict(Counter)
    for js in judgements.values():
        for _, _, reason, chosen in js:
            if reason:
                words[chosen if chosen is not None else "="].update(_words(reason))
    return {side: [[w, c] for w, c in cnt.most_common(8)] for side, cnt in sorted(words.items())}


def _f(x: Any, digits: int = 2) -> str:
    return "--" if x is None else f"{x:.{digits}f}"


def _ci(pair: Sequence[Any]) -> str:
    return "--" if pair[0] is None else f"{pair[0]:.2f}-{pair[1]:.2f}"


def _markdown(scores: dict[str, Any]) -> str:
    st = scores["study"]
    lines = [
        "# Blind pairwise study: scores",
        "",
        f"{st['raters']} rater(s), {st['sheets']} sheets, {st['judgements']} judgements "
        f"({scores['missing']['unanswered_total']} sheets unanswered"
        + (
            f"; no answers file from {', '.join(scores['missing']['answer_files'])}"
            if scores["missing"]["answer_files"]
            else ""
        )
        + ").",
        "",
        "Preference: (wins of the first method + ties / 2) / judgements. 95% intervals: Wilson score "
        "interval over judgements, and a bootstrap over images. Majority: the fraction of images the "
        "first method wins by majority. Agreement: the mean fraction of agreeing rater pairs per sheet.",
        "",
        "| first vs second | ratio | first / = / second | preference | 95% Wilson | 95% images "
        "| majority (images) | agreement | Fleiss' kappa |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in scores["comparisons"]:
        lines.append(
            f"| {c['first']} vs {c['second']} | {_ratio_text(_as_ratio(c['ratio']))} | "
            f"{c['first_wins']} / {c['ties']} / "
            f"{c['second_wins']} | {_f(c['preference'])} | {_ci(c['ci95'])} | {_ci(c['ci95_images'])} "
            f"| {_f(c['majority'])} ({c['images_first']} of {c['images']}) | {_f(c['agreement'])} "
            f"| {_f(c['fleiss_kappa'])} |"
        )
    for b in scores["bradley_terry"]:
        lines += ["", f"## Bradley-Terry at {_ratio_text(_as_ratio(b['ratio']))}", ""]
        if not b["methods"]:
            lines.append(b["note"])
            continue
        lines += [
            "| method | strength | log strength | wins | judgements |",
            "| --- | --- | --- | --- | --- |",
        ]
        lines += [
            f"| {m['method']} | {m['strength']:.3f} | {m['log_strength']:+.2f} | {m['wins']:g} "
            f"| {m['judgements']} |"
            for m in b["methods"]
        ]
    a = scores["agreement"]
    lines += [
        "",
        f"Overall: agreement {_f(a['agreement'])}, Fleiss' kappa {_f(a['fleiss_kappa'])} "
        f"over {a['sheets']} sheets with two or more judgements.",
    ]
    if scores["reasons"]:
        lines += ["", "## Most common reason words (by the chosen method; = for ties)", ""]
        lines += [
            f"- {side}: " + ", ".join(f"{w} ({c})" for w, c in ws) for side, ws in scores["reasons"].items()
        ]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- command line


def _pair_arg(text: str) -> tuple[str, str]:
    try:
        return _parse_pair(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _run(fn: Callable[[], Any]) -> tuple[Any, int]:
    """``fn()``, or its error as one line: exit 1 for a refused overwrite, 2 for bad input."""
    try:
        return fn(), 0
    except FileExistsError as err:
        print(f"objectir study: {err}", file=sys.stderr)
        return None, 1
    except (FileNotFoundError, ValueError, ImportError) as err:  # ImportError: --faces cascades, no OpenCV
        print(f"objectir study: {err}", file=sys.stderr)
        return None, 2


def _axis_arg(text: str) -> Any:
    """``--axis``: ``banded`` and/or ``KEY=VALUE`` pairs of :class:`~objectir.axis.AxisConfig`."""
    from ..axis import BANDED, AxisConfig

    fields = {f.name: f.type for f in dataclasses.fields(AxisConfig)}
    cfg, changes = AxisConfig(), {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        if part == "banded":
            cfg = BANDED
            continue
        key, sep, value = part.partition("=")
        if not sep or key not in fields:
            raise argparse.ArgumentTypeError(
                f"{part!r}: expected 'banded' or KEY=VALUE with KEY one of {', '.join(fields)}"
            )
        kind = str(fields[key])
        try:
            if kind == "bool":
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(value)
                changes[key] = value.lower() in ("true", "1")
            else:
                changes[key] = int(value) if kind == "int" else float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r}: {key} takes a{'n' if kind == 'int' else ''} {kind}"
            ) from None
    return dataclasses.replace(cfg, **changes)


def _cmd_make(args: argparse.Namespace) -> int:
    out, code = _run(
        lambda: make_study(
            args.data,
            args.pair,
            [
                *(args.ratios or ([] if args.height_ratios else [0.5])),
                *((h, 1.0) for h in args.height_ratios or []),
            ],
            args.raters,
            args.out,
            seed=args.seed,
            limit=args.limit,
            force=args.force,
            height=args.height,
            progress=not args.quiet,
            axis=args.axis,
            faces=args.faces,
            changed_only=args.changed_only,
        )
    )
    if code:
        return code
    meta = json.loads((out / "key" / "study.json").read_text())
    for f in meta["failures"]:
        at = _ratio_text(_as_ratio(f["ratio"]))
        print(f"objectir study: left out {f['method']} on {f['image']} at {at}: {f['error']}")
    for s in meta["skipped"]:
        at = _ratio_text(_as_ratio(s["ratio"]))
        print(f"objectir study: no sheets for {':'.join(s['pair'])} at {at}: {s['reason']}")
    if meta["unchanged"]:
        print(
            f"objectir study: {len(meta['unchanged'])} comparison(s) left out, their two outputs within "
            f"{meta['changed_only']:g} grey levels (--changed-only; listed in the key's study.json)"
        )
    print(
        f"wrote {meta['raters']} rater folder(s) of {meta['sheets_per_rater']} sheets to {out}/rater_*; "
        f"the key is in {out}/key (do not give it to raters)"
    )
    return 0


def _cmd_score(args: argparse.Namespace) -> int:
    scores, code = _run(lambda: score_study(args.folder, force=args.force))
    if code:
        return code
    if not args.quiet:
        print(_markdown(scores), end="")
    root = Path(args.folder)
    print(f"wrote {root / 'scores.json'}, {root / 'scores.md'}")
    return 0


def _cmd_split(args: argparse.Namespace) -> int:
    folders, code = _run(lambda: split_study(args.folder, args.parts, force=args.force))
    if code:
        return code
    print(f"wrote {len(folders)} part folder(s): {folders[0]} ... {folders[-1]}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``objectir study make`` and ``objectir study score`` (a plugin of :mod:`objectir.cli`)."""
    from .cli import _floats

    p = subparsers.add_parser(
        "study",
        help="blind pairwise user study: make rater sheets, score the answers",
        description="Blind pairwise comparisons in the manner of RetargetMe's user study.",
    )
    sub = p.add_subparsers(dest="study_command", required=True)
    m = sub.add_parser(
        "make",
        help="write sheets for raters and a separate key",
        description="Write DIR/rater_K/ (sheets pair_NNN.png, INSTRUCTIONS.md, answers.jsonl) and DIR/key/.",
    )
    m.add_argument(
        "data", help="folder with images and annotations.json (retarget-dev format) or a COCO .json"
    )
    m.add_argument(
        "--pair",
        action="append",
        required=True,
        type=_pair_arg,
        metavar="FIRST:SECOND",
        help="methods to compare (repeatable): objectir (the default pipeline), an 'objectir eval' method "
        "key (solver, scale, crop, sc, ...), or published:CODE (e.g. published:cycleir)",
    )
    m.add_argument(
        "--ratios", type=_floats, default=None, help="width ratios (default 0.5 without --height-ratios)"
    )
    m.add_argument(
        "--height-ratios",
        type=_floats,
        default=None,
        help="height ratios (width kept), rated besides --ratios (only these when --ratios is not given)",
    )
    m.add_argument("--raters", type=int, default=3, help="number of raters (default 3)")
    m.add_argument("--out", required=True, help="the study folder")
    m.add_argument("--seed", type=int, default=0, help="seed of sheet orders and sides (default 0)")
    m.add_argument("--limit", type=int, default=None, help="only the first N images")
    m.add_argument(
        "--height",
        type=int,
        default=360,
        help="display height of the tallest of the input and results (default 360)",
    )
    m.add_argument("--force", action="store_true", help="replace an existing study (answers included)")
    m.add_argument(
        "--axis",
        type=_axis_arg,
        default=None,
        metavar="OPTIONS",
        help="options of the axis method for the objectir side, to rate a variant of the default: "
        "'banded' (objectir.axis.BANDED), or KEY=VALUE pairs of objectir.axis.AxisConfig, comma-separated, "
        "optionally after 'banded,' (e.g. 'banded,rank=6,crop=0')",
    )
    m.add_argument(
        "--faces",
        default=None,
        metavar="NAME",
        help="the face detector of the objectir side (objectir.retarget.FACE_DETECTORS: mtcnn, cascades), "
        "to rate another face detector against the default",
    )
    m.add_argument(
        "--changed-only",
        type=float,
        nargs="?",
        const=0.5,
        default=None,
        metavar="GREY",
        help="only comparisons whose two outputs differ by more than GREY grey levels on average "
        "(default 0.5 when given without a value): rate a variant (--axis, --faces against auto+det) "
        "only where it changes the output",
    )
    m.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    m.set_defaults(func=_cmd_make)
    s = sub.add_parser(
        "score",
        help="score the raters' answers",
        description="Join DIR/rater_K/answers.jsonl with the key; write DIR/scores.json and DIR/scores.md.",
    )
    s.add_argument("folder", metavar="DIR", help="the study folder")
    s.add_argument("--force", action="store_true", help="overwrite existing scores")
    s.add_argument("-q", "--quiet", action="store_true", help="no table on stdout")
    s.set_defaults(func=_cmd_score)
    sp = sub.add_parser(
        "split",
        help="split each rater's sheets between several reviewers",
        description="Write DIR/rater_K/part_J/ (a run of the rater's sheets, INSTRUCTIONS.md, answers.jsonl) "
        "for PARTS reviewers per rater; 'score' reads their answers as the rater's.",
    )
    sp.add_argument("folder", metavar="DIR", help="the study folder")
    sp.add_argument("--parts", type=int, required=True, help="reviewers per rater")
    sp.add_argument("--force", action="store_true", help="split again (the parts' answers are lost)")
    sp.set_defaults(func=_cmd_split)
