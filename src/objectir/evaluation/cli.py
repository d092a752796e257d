"""``objectir eval``: the command line of the harness (a plugin of :mod:`objectir.cli`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from .._io import check_writable
from .methods import _objectir_names, available_methods
from .report import RESULT_FILES
from .runner import DEFAULT_RATIOS, evaluate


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
    try:  # before the run, which can take minutes
        for f in RESULT_FILES:
            check_writable(out / f)
    except OSError as err:
        print(f"objectir eval: {err}", file=sys.stderr)
        return 2
    avail = available_methods()
    if args.methods == "all":
        methods = [m for m in avail if avail[m] is None and (args.detected or not m.endswith("+det"))]
    else:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        if args.detected:
            methods += [m + "+det" for m in methods if m in _objectir_names()]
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
    except (OSError, ValueError) as err:
        print(f"objectir eval: {err}", file=sys.stderr)
        return 2
    try:
        paths = report.write(out, force=args.force)
    except OSError as err:
        print(f"objectir eval: {err}", file=sys.stderr)
        return 2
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
