"""The report of an evaluation run: :class:`EvalReport` (JSON, CSV, Markdown) and the self-checks."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Result files :func:`EvalReport.write` produces.
RESULT_FILES = ("results.json", "results.csv", "table.md")

#: Self-check of the published scoring: Cycle-IR at 0.5x on its 27 RetargetMe images.
CYCLEIR_EXPECTED = (0.455, 0.01)
CYCLEIR_IMAGES = 27
# the same evaluation's plain scaling and centred crop on those images (retarget-dev README)
SCL_ON_CYCLEIR = (0.500, 0.01)
CROP_ON_CYCLEIR = (0.344, 0.01)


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
    ok = [r for r in records if r.get("failure") is None]

    def mean_of(key: str) -> float:
        vals = [float(r[key]) for r in ok if r.get(key) is not None and not math.isnan(float(r[key]))]
        return float(np.mean(vals)) if vals else math.nan

    scales = [x for r in ok for x in r.get("object_scale", [])]
    return {
        "images": len(scored),
        "objects": len(objs),
        "de_image": float(np.mean(per_image)) if per_image else math.nan,
        "de_object": float(np.mean(objs)) if objs else math.nan,
        "lost": int(sum(r["lost"] for r in scored)),
        "retention": float(np.mean(ret)) if ret else math.nan,
        "object_scale": float(np.mean(scales)) if scales else math.nan,
        "stretch": mean_of("stretch"),
        "stretch_max": mean_of("stretch_max"),
        "bending": mean_of("bending"),
        "lost_content": mean_of("lost_content"),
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
            "## Object scale (linear: sqrt(mapped area / input area), mean over objects; 0 for a lost one)",
            "",
            *self._matrix("object_scale", 3),
            "",
            "## Cross-axis stretch (mean |log| of the local scale of the axis that should keep its size; "
            "0 is ideal)",
            "",
            *self._matrix("stretch", 3),
            "",
            "## Worst cell's cross-axis stretch (per image, mean over images)",
            "",
            *self._matrix("stretch_max", 3),
            "",
            "## Line bending (mean deviation of mapped grid lines from straight, output pixels)",
            "",
            *self._matrix("bending", 2),
            "",
            "## Lost content (fraction of the input's area that no output pixel comes from)",
            "",
            *self._matrix("lost_content", 3),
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

        Each file is written atomically (a temporary file renamed over it).

        Raises:
            FileExistsError: one of them exists and ``force`` is false.
            OSError: ``out`` cannot be written (a file in its place, no permission).
        """
        from .._io import check_writable, write_text

        folder = Path(out)
        paths = [folder / f for f in RESULT_FILES]
        existing = [str(p) for p in paths if p.exists()]
        if existing and not force:
            raise FileExistsError(f"refusing to overwrite {', '.join(existing)}; pass --force (force=True)")
        for p in paths:
            check_writable(p)
        texts = [json.dumps(self.to_json(), indent=1) + "\n", self.csv(), self.table()]
        for p, text in zip(paths, texts, strict=True):
            write_text(p, text, overwrite=force)  # atomic: a failed write keeps the old file
        return paths


#: Per (method, ratio) numbers in :attr:`EvalReport.summary` and the CSV.
SUMMARY_FIELDS = (
    "images",
    "objects",
    "de_image",
    "de_object",
    "lost",
    "retention",
    "object_scale",
    "stretch",
    "stretch_max",
    "bending",
    "lost_content",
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
        stretch = row.get("stretch", math.nan)
        if not math.isnan(stretch):
            checks.append(
                {
                    "name": f"zero_stretch_scl_{row['ratio_key']}",
                    "value": stretch,
                    "expected": 0.0,
                    "ok": bool(stretch < 1e-9 and row.get("lost_content", 0.0) < 1e-9),
                    "text": (
                        f"SCL at {row['ratio_key']}: cross-axis stretch {stretch:.2e} and lost content "
                        f"{row.get('lost_content', math.nan):.2e} (both 0 by construction)"
                    ),
                }
            )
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
