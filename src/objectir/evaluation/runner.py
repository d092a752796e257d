"""The evaluation loop: :func:`evaluate`."""

from __future__ import annotations

import datetime
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from .._annotations import image_size
from .data import Sample, load_dataset, load_published
from .measures import _score, perceptual_measures, point_map_of
from .methods import MethodOutput, _warm_up, available_methods, label, run_method
from .report import EvalReport, _aggregate, _checks, _machine, _ratio_key

#: The paper's width ratios (Tables 1-3 and 6).
DEFAULT_RATIOS = (0.5, 0.75, 1.25, 1.5, 1.75)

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
                    rec.update(
                        perceptual_measures(point_map_of(out), in_size, out.size, p, s.boxes, out.boxes)
                    )
                    if on_output is not None:
                        on_output(m, _ratio_key(p), s, out)
                except Exception as err:  # a failure is a result: counted, kept, never fatal
                    rec.update(
                        failure=f"{type(err).__name__}: {err}", seconds=None, errors=[], retention=[], lost=0
                    )
                records.append(rec)
                bar.update(1)
    bar.close()

    labels = {m: label(m) for m in run}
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
            img_size = image_size(s.path)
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
                bo = np.array([[math.nan] * 4 if b is None else b for b in e.boxes], dtype=np.float64)
                rec.update(
                    perceptual_measures(None, img_size, e.out_size or img_size, (1.0, e.ratio), s.boxes, bo)
                )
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
    from .. import __version__

    return __version__
