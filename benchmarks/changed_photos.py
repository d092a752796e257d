"""The photos whose output an axis-method variant changes: the data of a direct A/B study.

(``objectir study make ... --changed-only`` now leaves the unchanged comparisons out in one step;
this script made the data of the studies of 2026-12-15.)

A direct A/B study (``objectir study make DATA --pair objectir:auto+det --axis OPTIONS``) shows a
variant beside the default itself; on photos where the two outputs are the same every sheet is a
tie. This script runs ``retarget(img, r)`` with the default and with the variant on every photo of
``DATA`` (a folder with ``annotations.json``, the format ``objectir study make`` reads) and copies
those whose outputs differ by more than ``--threshold`` grey levels on average (0-255 scale) into
``OUT_<ratio>/`` (``images/`` and ``annotations.json``), one folder per ratio. The studies'
``images.json`` files list the photos chosen this way (threshold 0.5 for the studies of
2026-12-15 afternoon, 1.0 before).

Usage (from the repository root)::

    python benchmarks/changed_photos.py DATA OUT --axis max_scale=6 --ratios 1.5 [--threshold 0.5]
    python benchmarks/changed_photos.py DATA OUT --faces mtcnn --ratios 0.5,1.5
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import objectir  # noqa: E402
from objectir.evaluation.study import _axis_arg  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("data", type=Path, help="folder with annotations.json and its images")
    p.add_argument("out", type=Path, help="output prefix: OUT_<ratio>/ is written per ratio")
    p.add_argument("--axis", default=None, help="the variant (objectir study make --axis syntax)")
    p.add_argument("--faces", default=None, help="the variant's face detector (objectir study make --faces)")
    p.add_argument("--ratios", default="0.5", help="comma-separated width ratios")
    p.add_argument("--threshold", type=float, default=0.5, help="mean absolute difference, grey levels")
    args = p.parse_args()
    torch.set_num_threads(1)
    ratios = [float(r) for r in args.ratios.split(",")]
    outs = {r: Path(f"{args.out}_{r}") for r in ratios}
    for o in outs.values():
        if o.exists() and any(o.iterdir()):
            raise SystemExit(f"{o} is not empty; choose a new OUT")
    if args.axis is None and args.faces is None:
        raise SystemExit("give the variant: --axis OPTIONS and/or --faces NAME")
    variant = objectir.Retargeter(
        axis=None if args.axis is None else _axis_arg(args.axis), faces=args.faces or True
    )
    ann = json.loads((args.data / "annotations.json").read_text())
    keep: dict[float, list[dict]] = {r: [] for r in ratios}
    for im in ann["images"]:
        img = np.asarray(Image.open(args.data / im["file"]).convert("RGB"))
        for r in ratios:
            a = np.asarray(objectir.retarget(img, r)).astype(np.float64)
            b = np.asarray(objectir.retarget(img, r, retargeter=variant)).astype(np.float64)
            if a.shape != b.shape or np.abs(a - b).mean() > args.threshold:
                keep[r].append(im)
    for r, o in outs.items():
        (o / "images").mkdir(parents=True, exist_ok=True)
        for im in keep[r]:
            dst = o / im["file"]
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(args.data / im["file"], dst)
        (o / "annotations.json").write_text(json.dumps({"images": keep[r]}, indent=1) + "\n")
        print(f"{r}: {len(keep[r])} of {len(ann['images'])} photos changed -> {o}")


if __name__ == "__main__":
    main()
