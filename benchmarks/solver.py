"""Time the per-image solver end to end: retarget(img, 0.5, boxes=...) on a 1024x683 photo.

Prints the median of N runs (after a warm-up), the split into mesh solving and warping,
and a floor measured in the same run: one bilinear antialiased resize of the image to
the same output size. Usage:

    python benchmarks/solver.py [--threads N] [--runs 5] [--image PATH] [--json OUT]

Without --image it uses a 1024x683 resize of skimage's "astronaut" and "coffee" photos
with hand-placed boxes, so it runs offline anywhere.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numpy as np
import torch
import torch.nn.functional as F


def _photo(path: str | None) -> tuple[np.ndarray, np.ndarray]:
    from PIL import Image

    if path:
        img = np.asarray(Image.open(path).convert("RGB").resize((1024, 683), Image.BILINEAR))
        return img, np.array([[300.0, 150.0, 700.0, 600.0]])
    import skimage.data

    img = np.asarray(Image.fromarray(skimage.data.coffee()).resize((1024, 683), Image.BILINEAR))
    # the cup and saucer, by eye on the 1024x683 resize
    return img, np.array([[150.0, 60.0, 800.0, 600.0], [380.0, 90.0, 700.0, 330.0]])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--ratio", type=float, default=0.5)
    p.add_argument("--image", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    import objectir
    from objectir.retarget import Retargeter

    img, boxes = _photo(args.image)
    r = Retargeter(detector=None)
    t = torch.from_numpy(img.copy()).permute(2, 0, 1)[None].float() / 255
    out_size = objectir.target_size(img.shape[:2], args.ratio)

    def floor() -> None:
        F.interpolate(t, out_size, mode="bilinear", antialias=True, align_corners=False)

    def run() -> objectir.RetargetResult:
        return objectir.retarget(
            img, args.ratio, boxes=boxes, retargeter=r, return_result=True, method="solver"
        )

    run()
    floor()
    times, mesh, warp, steps = [], [], [], []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        res = run()
        times.append(time.perf_counter() - t0)
        mesh.append(res.info["time_mesh"])
        warp.append(res.info["time_warp"])
        steps.append(res.info["solver"][0]["steps"])
    fl = []
    for _ in range(max(args.runs, 20)):
        t0 = time.perf_counter()
        floor()
        fl.append(time.perf_counter() - t0)
    med = statistics.median(times)
    fmed = statistics.median(fl)
    row = {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "threads": torch.get_num_threads(),
        "image": args.image or "skimage coffee resized to 1024x683",
        "ratio": args.ratio,
        "runs": args.runs,
        "median_s": med,
        "mesh_s": statistics.median(mesh),
        "warp_s": statistics.median(warp),
        "refine_steps": statistics.median(steps),
        "floor_resize_ms": fmed * 1e3,
        "ratio_to_floor": med / fmed,
    }
    print("| threads | retarget median | mesh (solver) | warp | refine steps | floor (resize) | / floor |")
    print("|---|---|---|---|---|---|---|")
    print(
        f"| {row['threads']} | {med * 1e3:.0f} ms | {row['mesh_s'] * 1e3:.0f} ms "
        f"| {row['warp_s'] * 1e3:.0f} ms "
        f"| {row['refine_steps']:.0f} | {fmed * 1e3:.1f} ms | {med / fmed:.0f}x |"
    )
    print(f"target: <= 1 s median ({'met' if med <= 1.0 else 'NOT met'})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(row, fh, indent=2)


if __name__ == "__main__":
    main()
