"""Speed of the default path: ``retarget(img, r)`` at 1024 x 683, with a floor from the same run.

Times, per width ratio (0.5 and 1.5) and torch thread count (1 and 2, ``--threads``):

- ``default``: ``objectir.retarget(img, r)`` as a user calls it (numpy uint8 in and out: the
  conversion, the axis method with its own faces and saliency map, the warp);
- ``axis+boxes``: the same with the annotated boxes (no detection of boxes; faces still run);
- ``solver``: ``method="solver"`` with the annotated boxes (the paper's objective, per image);
- the parts of the default path (``info["time_detect"/"time_mesh"/"time_warp"]``);
- ``axis[OPTIONS]``: with ``--axis OPTIONS``, ``retarget(img, r)`` with that variant of the axis
  method (``objectir study make --axis``'s syntax); ``faces[NAME]``: with ``--faces NAME``, with
  that face detector (``Retargeter(faces=NAME)``);
- the **floor**: one ``F.interpolate(..., antialias=True)`` to the same size, the least any
  resize costs, timed alternately with the methods so that load on a shared machine hits both.

The image is ``cat.png`` of retarget-dev (1024 x 683) when ``--data`` has it, else objectir's
sample image resized to 1024 x 683. Medians over ``--repeats`` runs after two warm-up calls.

Usage (from the repository root)::

    python benchmarks/default_path.py [--data ../shared/data/retarget-dev] [--repeats 15]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import objectir  # noqa: E402
from objectir.evaluation.report import _machine  # noqa: E402
from objectir.evaluation.study import _axis_arg  # noqa: E402


def _load(data: Path) -> tuple[np.ndarray, np.ndarray]:
    ann = data / "annotations.json"
    if ann.is_file():
        for im in json.loads(ann.read_text())["images"]:
            if im["file"].endswith("cat.png"):
                img = np.asarray(Image.open(data / "images" / "cat.png").convert("RGB"))
                return img, np.array([b["xyxy"] for b in im["boxes"]], dtype=np.float64)
    sample = Image.open(ROOT / "src/objectir/data/sample.jpg").convert("RGB").resize((1024, 683))
    return np.asarray(sample), np.array([[312.0, 170.0, 712.0, 683.0]])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/retarget-dev")
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--threads", default="1,2")
    p.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="OPTIONS",
        help="also time a variant of the axis method (as `objectir study make --axis`: 'banded', "
        "'banded,texture=true', ...); repeatable",
    )
    p.add_argument(
        "--faces",
        action="append",
        default=[],
        metavar="NAME",
        help="also time the default with another face detector (Retargeter(faces=NAME): mtcnn, cascades)",
    )
    args = p.parse_args()
    variants = {f"axis[{a}]": objectir.Retargeter(axis=_axis_arg(a)) for a in args.axis}
    variants.update({f"faces[{f}]": objectir.Retargeter(faces=f) for f in args.faces})
    img, boxes = _load(args.data)
    t_img = torch.as_tensor(img.copy()).permute(2, 0, 1)[None].float() / 255
    print(f"machine: {_machine()}; torch {torch.__version__}; image {img.shape[1]}x{img.shape[0]}")
    rows = []
    for threads in [int(t) for t in args.threads.split(",")]:
        torch.set_num_threads(threads)
        for ratio in (0.5, 1.5):
            size = objectir.target_size(img.shape[:2], ratio)
            runs = {
                "default": lambda r=ratio: objectir.retarget(img, r, return_result=True),
                "axis+boxes": lambda r=ratio: objectir.retarget(img, r, boxes=boxes, return_result=True),
                "solver": lambda r=ratio: objectir.retarget(
                    img, r, boxes=boxes, method="solver", return_result=True
                ),
            }
            for name, rt in variants.items():
                runs[name] = lambda r=ratio, rt=rt: objectir.retarget(
                    img, r, retargeter=rt, return_result=True
                )
            for fn in runs.values():
                fn()
                fn()
            times: dict[str, list[float]] = {k: [] for k in [*runs, "floor"]}
            parts: dict[str, list[float]] = {"time_detect": [], "time_mesh": [], "time_warp": []}
            for _ in range(args.repeats):
                for name, fn in runs.items():
                    t0 = time.perf_counter()
                    res = fn()
                    times[name].append(time.perf_counter() - t0)
                    if name == "default":
                        for k in parts:
                            parts[k].append(float(res.info[k]))
                    t0 = time.perf_counter()
                    F.interpolate(t_img, size=size, mode="bilinear", antialias=True)
                    times["floor"].append(time.perf_counter() - t0)
            med = {k: statistics.median(v) * 1000 for k, v in times.items()}
            part = {k: statistics.median(v) * 1000 for k, v in parts.items()}
            rows.append((threads, ratio, med, part))
            print(
                f"threads={torch.get_num_threads()} ratio={ratio}: "
                + ", ".join(f"{k} {v:.1f} ms" for k, v in med.items())
                + f" | default = {med['default'] / med['floor']:.1f}x floor"
                + " | default parts: "
                + ", ".join(f"{k[5:]} {v:.1f} ms" for k, v in part.items())
            )


if __name__ == "__main__":
    main()
