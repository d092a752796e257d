"""Reproduce the paper's tables (Tables 1-3 and 6 of Object-IR) on retarget-dev, with figures.

A thin wrapper around :func:`objectir.evaluate.evaluate`: every available method (objectir's solver,
and net / net+refine where this build has them, each with the annotated and with detected boxes;
SCL; CR; SC when ``seam-carving`` is installed) at width ratios 0.5, 0.75, 1.25, 1.5, 1.75, plus
the published results in ``baseline_boxes.json``. Writes ``results.json``, ``results.csv`` and
``table.md`` into ``benchmarks/results/``, a comparison grid per chosen image and the distortion
against ratio plot into ``docs/figures/``.

Usage (from the repository root)::

    python benchmarks/paper_tables.py                       # everything (SC takes most of the time)
    python benchmarks/paper_tables.py --no-sc --no-detected # the fast part (solver, SCL, CR, published)
    python benchmarks/paper_tables.py --data PATH --out DIR --force
    python benchmarks/paper_tables.py --all-grids benchmarks/results/grids   # a grid for every image

The same evaluation from the command line: ``objectir eval ../shared/data/retarget-dev --methods all
--detected --published --out benchmarks/results``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from objectir.evaluate import DEFAULT_RATIOS, RESULT_FILES, available_methods, evaluate, load_dataset  # noqa: E402

DATA = Path("../shared/data/retarget-dev")  # relative to the repository root
FIGURE_IMAGES = ("butterfly.png", "1024px-Sport_football_8.jpg")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=DATA, help="data folder (relative paths: from the repo root)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    p.add_argument("--figures", type=Path, default=Path("docs/figures"), help="figure folder ('' for none)")
    p.add_argument("--figure-images", default=",".join(FIGURE_IMAGES), help="comma-separated file names")
    p.add_argument(
        "--all-grids", type=Path, default=None, metavar="DIR", help="also a grid for every image, in DIR"
    )
    p.add_argument("--no-sc", action="store_true", help="skip seam carving (the slow one)")
    p.add_argument("--no-detected", action="store_true", help="skip the runs with detected boxes")
    p.add_argument("--limit", type=int, default=None)
    p.add_argument("--force", action="store_true", help="overwrite existing results")
    args = p.parse_args(argv)
    data = (args.data if args.data.is_absolute() else ROOT / args.data).resolve()
    out = args.out if args.out.is_absolute() else ROOT / args.out
    if any((out / f).exists() for f in RESULT_FILES) and not args.force:
        print(f"paper_tables: results exist in {out}; pass --force to overwrite", file=sys.stderr)
        return 1
    avail = available_methods()
    methods = [m for m in avail if avail[m] is None]
    if args.no_sc:
        methods = [m for m in methods if m != "sc"]
    if args.no_detected:
        methods = [m for m in methods if not m.endswith("+det")]
    for m, why in avail.items():
        if why is not None:
            print(f"paper_tables: skipping {m}: {why}", file=sys.stderr)
    t0 = time.perf_counter()
    report = evaluate(
        data,
        methods=methods,
        ratios=DEFAULT_RATIOS,
        published=True,
        limit=args.limit,
        command=" ".join(["python benchmarks/paper_tables.py", *(sys.argv[1:] if argv is None else argv)]),
    )
    report.write(out, force=args.force)
    print(report.table())
    for c in report.checks:
        print(f"self-check {'OK' if c['ok'] else 'FAILED'}: {c['text']}")
    print(f"wrote {out} in {time.perf_counter() - t0:.0f} s")
    if str(args.figures):
        from figures import comparison_grid, ratio_plot, save_small_png

        fig_dir = args.figures if args.figures.is_absolute() else ROOT / args.figures
        samples = {s.name: s for s in load_dataset(data)}
        for name in [n for n in args.figure_images.split(",") if n]:
            if name not in samples:
                print(f"paper_tables: no image {name} for a figure", file=sys.stderr)
                continue
            s = samples[name]
            path = fig_dir / f"compare_{Path(name).stem}.png"
            save_small_png(comparison_grid(s.load(), s.boxes, ratio=0.5, sc=not args.no_sc), path)
            print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
        if args.all_grids is not None:
            grid_dir = args.all_grids if args.all_grids.is_absolute() else ROOT / args.all_grids
            for s in samples.values():
                path = grid_dir / f"compare_{Path(s.name).stem}.png"
                save_small_png(comparison_grid(s.load(), s.boxes, ratio=0.5, sc=not args.no_sc), path)
            print(f"wrote {len(samples)} grids into {grid_dir}")
        path = fig_dir / "distortion_vs_ratio.png"
        save_small_png(ratio_plot(json.loads((out / "results.json").read_text())), path)
        print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    return 0 if all(c["ok"] for c in report.checks) else 3


if __name__ == "__main__":
    raise SystemExit(main())
