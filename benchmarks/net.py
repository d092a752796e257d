"""The shipped mesh network against the per-image solver: quality on retarget-dev, and timings.

Usage (from the repository root)::

    python benchmarks/net.py                       # quality (5 ratios, 3 methods) and timings
    python benchmarks/net.py --no-timing --json out/net.json
    python benchmarks/net.py --weights runs/small/objectir_small.pt   # a candidate weights file

Quality, over the 37 photos of ``../shared/data/retarget-dev`` with their annotated boxes (the
network never saw them in training), at the width ratios 0.5, 0.75, 1.25, 1.5 and 1.75, for
``method="solver"``, ``"net"`` and ``"net+refine"``:

- ``de``: the mean over images of the per-image distortion error (paper Sec. 3.3) of
  ``map_boxes(annotated boxes, res.source_mesh, res.target_mesh)``;
- ``sr``: the mean over images of the scale retention (``objectir.scale_retention`` with
  ``s = sqrt(ratio)``), ``sr_min`` its minimum (anti-shrink: >= 0.6 required);
- ``uncovered``: the mean fraction of output pixels that no target quad covers (rectangularity:
  0 for a mesh whose boundary stays on the output rectangle);
- ``stretch``: the mean over images of the cross-axis stretch
  (``objectir.evaluation.cross_axis_stretch``: for a width change, how far the local vertical
  scale strays from 1; 0 when rows keep their height), the measure of the issue that made the
  axis-aligned method the default.

``--methods`` may add ``axis`` (the default's axis-aligned method with the annotated boxes,
``method="axis"``; it reads the pixels too, the network only the boxes) for reference.

The bar (``meets_bar``): at each ratio the network's ``de`` is at most 1.25 times the solver's,
its mean ``sr`` at least 0.6 and its ``uncovered`` no larger than the solver's (+1e-4);
``net+refine``'s ``de`` at most the solver's.

The meshes are what ``retarget(img, ratio, boxes=..., method=m, return_result=True)`` returns
(``Retargeter.plan``, the warp is skipped here since it does not change them).

Timings (median of ``--repeat`` runs, after a warm-up), with ``torch.get_num_threads()``:
``retarget(img, 0.5, boxes=..., method="net")`` end to end on a 1024 x 683 photo (numpy uint8 in,
numpy out), the same with ``method="solver"``, the network's forward pass at batch 16 at working
resolution, and a floor measured in the same run: one bilinear ``F.interpolate`` of the image to
the output size.
"""

from __future__ import annotations

import argparse
import json
import math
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

from objectir import (  # noqa: E402
    Retargeter,
    as_boxes,
    distortion_error,
    map_boxes,
    retarget,
    scale_retention,
    to_tensor,
)
from objectir.evaluation.measures import cross_axis_stretch, mesh_point_map  # noqa: E402
from objectir.retarget import target_size  # noqa: E402
from objectir.warp import assign_pixels  # noqa: E402

RATIOS = (0.5, 0.75, 1.25, 1.5, 1.75)
METHODS = ("solver", "net", "net+refine")
DATA = ROOT.parent / "shared" / "data" / "retarget-dev"


def load(data: Path) -> list[dict]:
    ann = json.loads((data / "annotations.json").read_text())
    items = []
    for im in ann["images"]:
        boxes = np.array([b["xyxy"] for b in im["boxes"]], float).reshape(-1, 4)
        if len(boxes) == 0:
            continue
        arr = np.asarray(Image.open(data / im["file"]).convert("RGB"))
        items.append({"file": im["file"], "image": arr, "boxes": boxes})
    return items


def quality(items: list[dict], retargeters: dict[str, Retargeter], ratios=RATIOS) -> dict:
    out: dict = {}
    for ratio in ratios:
        row = {}
        for m, r in retargeters.items():
            de, sr, unc, secs, stretch = [], [], [], [], []
            for it in items:
                t, _ = to_tensor(it["image"], name="image")
                h, w = t.shape[-2:]
                size = target_size((h, w), ratio)
                bx = as_boxes(it["boxes"], (h, w)).to(t.dtype)
                t0 = time.perf_counter()
                with torch.no_grad():
                    src, tgt, _ = r.plan(t, size, [bx], method=m)
                secs.append(time.perf_counter() - t0)
                b64 = torch.as_tensor(it["boxes"], dtype=torch.float64)
                mb = map_boxes(b64[None], src.to(torch.float64), tgt.to(torch.float64))[0]
                de.append(distortion_error(b64, mb))
                sr.append(scale_retention(b64, mb, math.sqrt(ratio)))
                unc.append(float((assign_pixels(tgt) < 0).double().mean()))
                fmap = mesh_point_map(src, tgt)
                stretch.append(cross_axis_stretch(fmap, (h, w), (size[0] / h, size[1] / w))[0])
            row[m] = {
                "de": float(np.mean(de)),
                "sr": float(np.mean(sr)),
                "sr_min": float(np.min(sr)),
                "uncovered": float(np.mean(unc)),
                "stretch": float(np.nanmean(stretch)),
                "mesh_ms": 1000 * float(np.median(secs)),
            }
        out[str(ratio)] = row
    return out


def verdict(q: dict) -> dict:
    checks = {}
    for ratio, row in q.items():
        s, n = row["solver"], row["net"]
        c = {
            "net_de_ratio": n["de"] / max(s["de"], 1e-12),
            "net_de_ok": n["de"] <= 1.25 * s["de"],
            "net_sr_ok": n["sr"] >= 0.6,
            "net_rect_ok": n["uncovered"] <= s["uncovered"] + 1e-4,
        }
        if "net+refine" in row:
            c["refine_ok"] = row["net+refine"]["de"] <= s["de"] + 1e-9
        checks[ratio] = c
    net_ok = all(c["net_de_ok"] and c["net_sr_ok"] and c["net_rect_ok"] for c in checks.values())
    refine_ok = all(c.get("refine_ok", True) for c in checks.values())
    return {"per_ratio": checks, "meets_bar": net_ok, "refine_meets_bar": refine_ok}


def _median_ms(fn, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000 * statistics.median(ts)


def timings(r_net: Retargeter, repeat: int) -> dict:
    rng = np.random.default_rng(0)
    path = DATA / "images" / "Happy-girl-and-husky-dog-grass-summer_1024x768.jpg"
    img = (
        np.asarray(Image.open(path).convert("RGB").resize((1024, 683)))
        if path.is_file()
        else (rng.random((683, 1024, 3)) * 255).astype(np.uint8)
    )
    boxes = [[180.0, 120.0, 520.0, 660.0], [560.0, 260.0, 900.0, 640.0]]
    r_sol = Retargeter(detector=None)
    res = {
        "threads": torch.get_num_threads(),
        "image": list(img.shape),
        "net_end_to_end_ms": _median_ms(
            lambda: retarget(img, 0.5, boxes=boxes, method="net", retargeter=r_net), repeat
        ),
        "solver_end_to_end_ms": _median_ms(
            lambda: retarget(img, 0.5, boxes=boxes, method="solver", retargeter=r_sol), repeat
        ),
    }
    t, _ = to_tensor(img, name="image")
    res["floor_interpolate_ms"] = _median_ms(
        lambda: F.interpolate(t, (683, 512), mode="bilinear", align_corners=False), repeat
    )
    model = r_net.model
    assert model is not None
    x = torch.rand(16, 3, 183, 274)
    bx = torch.tensor(boxes).mul(274 / 1024).expand(16, 2, 4).contiguous()
    valid = torch.ones(16, 2, dtype=torch.bool)
    with torch.no_grad():
        res["net_forward_b16_ms"] = _median_ms(lambda: model(x, (183, 137), bx, valid), repeat)
        res["net_forward_b1_ms"] = _median_ms(lambda: model(x[:1], (183, 137), bx[:1], valid[:1]), repeat)
    one = retarget(img, 0.5, boxes=boxes, method="net", retargeter=r_net, return_result=True)
    res["net_breakdown_ms"] = {k: round(1000 * v, 2) for k, v in one.info.items() if k.startswith("time_")}
    return res


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=DATA)
    p.add_argument("--weights", default="default", help="registered weights name or exported weights file")
    p.add_argument("--ratios", type=lambda s: [float(x) for x in s.split(",")], default=list(RATIOS))
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--no-timing", action="store_true")
    p.add_argument("--no-quality", action="store_true")
    p.add_argument("--repeat", type=int, default=15)
    p.add_argument("--threads", type=int, help="torch.set_num_threads")
    p.add_argument("--json", type=Path, help="write the results here")
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    r_net = Retargeter.from_pretrained(args.weights, detector=None)
    report: dict = {"weights": args.weights, "threads": torch.get_num_threads()}
    if not args.no_quality:
        items = load(args.data)
        rs = {
            m: (Retargeter(detector=None) if m in ("solver", "axis") else r_net)
            for m in args.methods.split(",")
        }
        q = quality(items, rs, args.ratios)
        report["quality"] = q
        report["images"] = len(items)
        print(
            f"{'ratio':>6} {'method':>11} {'DE':>8} {'SR':>7} {'SRmin':>7} {'uncov':>8} {'stretch':>8} "
            f"{'mesh ms':>8}"
        )
        for ratio, row in q.items():
            for m, v in row.items():
                print(
                    f"{ratio:>6} {m:>11} {v['de']:8.4f} {v['sr']:7.3f} {v['sr_min']:7.3f} "
                    f"{v['uncovered']:8.5f} {v['stretch']:8.4f} {v['mesh_ms']:8.1f}"
                )
        if "solver" in rs and "net" in rs:
            report["verdict"] = verdict(q)
            print(
                "net/solver DE:",
                {k: round(c["net_de_ratio"], 3) for k, c in report["verdict"]["per_ratio"].items()},
            )
            print(
                "meets bar:",
                report["verdict"]["meets_bar"],
                " net+refine <= solver:",
                report["verdict"]["refine_meets_bar"],
            )
    if not args.no_timing:
        report["timing"] = timings(r_net, args.repeat)
        print(json.dumps(report["timing"], indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
