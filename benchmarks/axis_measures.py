"""Distortion error and lost content of the axis method's variants, and of the network's teacher.

Over the 37 photos of ``../shared/data/retarget-dev`` with annotated boxes, at the width ratios
0.5 and 0.75 (``--ratios``; 0.5 and 1.5 for the teacher):

- for the default ``retarget(img, r)`` and each ``--axis OPTIONS`` variant (the syntax of
  ``objectir study make --axis``): the mean per-image distortion error of the annotated boxes
  mapped through the meshes (clipped to the output, as ``objectir eval`` scores a crop), with the
  annotated boxes given (``hand``) and with the method's own detection (``det``), and the mean
  fraction of the input's area cropped (``lost``; the width for a width reduction, the height
  for a zoomed enlargement) and the mean cross-axis stretch (``stretch hand`` / ``stretch det``,
  :func:`objectir.evaluation.cross_axis_stretch`, the issue's bar: 0.10);
- with ``--teacher``: the same error for the box-only axis method (a flat image, so boxes are all
  it sees) on 64 columns without and with its crop, for its resampling onto the 8 x 8 grid
  (``objectir.train.axis_target``, the retrained network's distillation target) and for plain
  scaling.

Usage (from the repository root)::

    python benchmarks/axis_measures.py --axis crop=0.2
    python benchmarks/axis_measures.py --axis max_scale=4 --ratios 1.25,1.5,1.75
    python benchmarks/axis_measures.py --teacher
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from net import DATA, load  # noqa: E402

import objectir  # noqa: E402
from objectir import Mesh, distortion_error, map_boxes  # noqa: E402
from objectir.axis import AxisConfig, solve_axis_mesh  # noqa: E402
from objectir.evaluation.measures import cross_axis_stretch, mesh_point_map  # noqa: E402
from objectir.evaluation.study import _axis_arg  # noqa: E402
from objectir.retarget import target_size  # noqa: E402
from objectir.train import axis_target  # noqa: E402


def _de(boxes: torch.Tensor, src: Mesh, tgt: Mesh, size: tuple[int, int]) -> float:
    h2, w2 = size
    mb = map_boxes(boxes[None], src.to(torch.float64), tgt.to(torch.float64))[0]
    lim = boxes.new_tensor([w2, h2, w2, h2])
    return distortion_error(boxes, torch.minimum(mb.clamp(min=0), lim))


def variants(items: list[dict], specs: list[str], ratios: list[float]) -> None:
    rts = {"default": objectir.Retargeter(), **{s: objectir.Retargeter(axis=_axis_arg(s)) for s in specs}}
    for name, rt in rts.items():
        for ratio in ratios:
            res: dict[str, list[float]] = {
                "hand": [],
                "det": [],
                "lost": [],
                "stretch hand": [],
                "stretch det": [],
            }
            for it in items:
                h, w = it["image"].shape[:2]
                b64 = torch.as_tensor(it["boxes"], dtype=torch.float64)
                for key, given in (("hand", it["boxes"]), ("det", None)):
                    o = objectir.retarget(it["image"], ratio, boxes=given, retargeter=rt, return_result=True)
                    res[key].append(_de(b64, o.source_mesh, o.target_mesh, o.size))
                    fmap = mesh_point_map(o.source_mesh, o.target_mesh)
                    pair = (o.size[0] / h, o.size[1] / w)
                    res[f"stretch {key}"].append(cross_axis_stretch(fmap, (h, w), pair)[0])
                    if key == "det":  # the fraction of the input's area cropped
                        xs, ys = o.source_mesh.vertices[0, ..., 0], o.source_mesh.vertices[0, ..., 1]
                        kept = float(xs.max() - xs.min()) * float(ys.max() - ys.min()) / (w * h)
                        res["lost"].append(max(0.0, 1 - kept))
            print(f"{name} at {ratio}: " + ", ".join(f"{k} {np.mean(v):.4f}" for k, v in res.items()))


def teacher(items: list[dict]) -> None:
    for ratio in (0.5, 1.5):
        res: dict[str, list[float]] = {
            "64 columns": [],
            "64 columns, crop": [],
            "8 x 8 target": [],
            "scale": [],
        }
        for it in items:
            h, w = it["image"].shape[:2]
            h2, w2 = size = target_size((h, w), ratio)
            b64 = torch.as_tensor(it["boxes"], dtype=torch.float64)
            flat = torch.zeros(1, 1, h, w, dtype=torch.float64)
            for key, cfg in (("64 columns", AxisConfig(crop=0.0)), ("64 columns, crop", AxisConfig())):
                s, t, _ = solve_axis_mesh(flat, b64, size, cfg)
                res[key].append(_de(b64, s, t, size))
            m = axis_target(b64.float(), (h, w), size, (8, 8)).double()
            cells = torch.tensor([w2 / 8, h2 / 8], dtype=torch.float64)
            m_f = Mesh.rigid(h2, w2, (8, 8), dtype=torch.float64).deform(m[None] * cells)
            rin, rout = (
                Mesh.rigid(h, w, (8, 8), dtype=torch.float64),
                Mesh.rigid(h2, w2, (8, 8), dtype=torch.float64),
            )
            pair = (m_f.scale_to(h, w), rout) if ratio > 1 else (rin, m_f)
            res["8 x 8 target"].append(_de(b64, *pair, size))
            res["scale"].append(_de(b64, rin, rout, size))
        print(f"teacher at {ratio}: " + ", ".join(f"{k} {np.mean(v):.4f}" for k, v in res.items()))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=DATA)
    p.add_argument("--axis", action="append", default=[], metavar="OPTIONS", help="a variant; repeatable")
    p.add_argument("--teacher", action="store_true", help="the network's distillation target instead")
    p.add_argument("--ratios", default="0.5,0.75", help="width ratios of the variants (default 0.5,0.75)")
    args = p.parse_args()
    torch.set_num_threads(1)
    items = load(args.data)
    print(f"torch.get_num_threads() = {torch.get_num_threads()}; {len(items)} photos")
    if args.teacher:
        teacher(items)
    else:
        variants(items, args.axis, [float(r) for r in args.ratios.split(",")])


if __name__ == "__main__":
    main()
