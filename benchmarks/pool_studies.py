"""Pool the judgements of recorded blind studies: one preference over several photo sets.

Each study in ``benchmarks/results/`` keeps its ``scores.json`` (``objectir study score``). For a
pair of methods and a ratio, this script adds up the comparisons of the named studies (wins, ties
and judgements of the first method) and prints the pooled preference, (wins + ties / 2) /
judgements, with its 95% Wilson interval (the kit's ``_wilson``), and each study's share.

The held-out figures of ``docs/benchmarks.md`` ("Pooled over the held-out sets") are::

    python benchmarks/pool_studies.py --second lqr --ratio 0.5 study_v3_unseen5 study_v3_unseen5_b \\
        study_v3_unseen6 study_v4_unseen7 study_v8_unseen8 study_v9_unseen9 \\
        study_v10_unseen10 study_v11_unseen11 study_v12_unseen12
    python benchmarks/pool_studies.py --second lqr --ratio 1.5 study_v3_unseen5 study_v3_unseen5_b \\
        study_v3_unseen6 study_v7_unseen7_1.5x study_v8_unseen8 study_v9_unseen9 \\
        study_v10_unseen10 study_v11_unseen11 study_v12_unseen12
    python benchmarks/pool_studies.py --second scale --ratio 0.5 study_v3_scale_unseen5 \\
        study_v3_unseen6 study_v4_unseen7 study_v8_unseen8 study_v9_unseen9 \\
        study_v10_unseen10 study_v11_unseen11 study_v12_unseen12
    python benchmarks/pool_studies.py --second scale --ratio 1.5 study_v3_scale_unseen5 \\
        study_v3_unseen6 study_v7_unseen7_1.5x study_v8_unseen8 study_v9_unseen9 \\
        study_v10_unseen10 study_v11_unseen11 study_v12_unseen12
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir.evaluation.study import _as_ratio, _ratio_text, _wilson  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("studies", nargs="+", help="folders under benchmarks/results (or paths)")
    p.add_argument("--first", default="objectir", help="the first method of the pair (default objectir)")
    p.add_argument("--second", required=True, help="the second method of the pair (lqr, scale, ...)")
    p.add_argument("--ratio", type=float, required=True, help="the width ratio")
    args = p.parse_args()
    wins = ties = n = 0
    for name in args.studies:
        folder = Path(name) if Path(name).is_dir() else ROOT / "benchmarks" / "results" / name
        scores = json.loads((folder / "scores.json").read_text())
        rows = [
            c
            for c in scores["comparisons"]
            if (c["first"], c["second"]) == (args.first, args.second)
            and _as_ratio(c["ratio"]) == _as_ratio(args.ratio)
        ]
        if not rows:
            raise SystemExit(f"{folder}: no {args.first} vs {args.second} at {_ratio_text(args.ratio)}")
        c = rows[0]
        wins, ties, n = wins + c["first_wins"], ties + c["ties"], n + c["judgements"]
        print(f"{folder.name}: {c['preference']:.2f} ({c['judgements']} judgements)")
    lo, hi = _wilson(wins + ties / 2, n)
    print(
        f"pooled {args.first} vs {args.second} at {_ratio_text(args.ratio)}: {(wins + ties / 2) / n:.3f} "
        f"(95% Wilson {lo:.2f}-{hi:.2f}), {wins} / {ties} / {n - wins - ties} of {n} judgements"
    )


if __name__ == "__main__":
    main()
