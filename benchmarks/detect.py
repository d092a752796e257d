"""Score objectir's built-in detectors against the hand-annotated boxes of retarget-dev.

Usage (from the repository root)::

    python benchmarks/detect.py                      # the default detector, 1 and 2 threads
    python benchmarks/detect.py --candidates         # every candidate, 1 thread
    python benchmarks/detect.py --json out/detect.json

Metrics, over the 37 photos (111 boxes; ``large`` boxes cover more than half their image):

- recall at IoU 0.5 and 0.3: the fraction of annotated boxes matched one-to-one (maximum bipartite
  matching) by a predicted box at that IoU, over all boxes and over the non-large ones;
- precision at IoU 0.5: the fraction of predicted boxes matched;
- main-subject recall: per image, whether the largest non-large annotated box is hit (IoU 0.5 / 0.3)
  by some predicted box -- the failure that hurts retargeting most is missing the main subject;
- boxes per image, and the median time per image of ``detect_boxes`` (decode excluded): wall clock
  and process CPU time (less sensitive to other jobs on a shared machine), the median of 5 runs on
  the 1024x683 photo, ``torch.get_num_threads()``, and a floor measured in the same run: one
  ``F.interpolate`` of the image to 224 x 224 (bilinear).

The boxes scored are what ``detect_boxes(image, detector)`` returns, i.e. after the paper's filtering
(boxes over half the image or under 1% of it dropped).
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
from scipy.optimize import linear_sum_assignment

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir.detect import (  # noqa: E402
    SaliencyDetector,
    box_iou,
    detect_boxes,
)


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of ``[x1, y1, x2, y2]`` boxes (the detector's own helper)."""
    return box_iou(np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4))


def matches(pred: np.ndarray, gt: np.ndarray, thr: float) -> int:
    """Size of the maximum one-to-one matching between ``pred`` and ``gt`` at IoU >= ``thr``."""
    if len(pred) == 0 or len(gt) == 0:
        return 0
    m = iou(pred, gt)
    rows, cols = linear_sum_assignment(-(m >= thr).astype(float) - 1e-3 * m)
    return int((m[rows, cols] >= thr).sum())


def load(data: Path) -> list[dict]:
    ann = json.loads((data / "annotations.json").read_text())
    items = []
    for im in ann["images"]:
        arr = np.asarray(Image.open(data / im["file"]).convert("RGB"), dtype=np.float32) / 255
        items.append(
            dict(
                file=im["file"],
                image=torch.from_numpy(arr).permute(2, 0, 1)[None].contiguous(),
                gt=np.array([b["xyxy"] for b in im["boxes"]], float).reshape(-1, 4),
                large=np.array([bool(b["large"]) for b in im["boxes"]], bool),
            )
        )
    return items


def floor_ms(items: list[dict]) -> float:
    ts = []
    for it in items:
        t = time.perf_counter()
        F.interpolate(it["image"], size=(224, 224), mode="bilinear", align_corners=False)
        ts.append(time.perf_counter() - t)
    return 1000 * statistics.median(ts)


def score(items: list[dict], detector, threads: int, name: str) -> dict:
    torch.set_num_threads(threads)
    detect_boxes(items[0]["image"], detector)  # warm-up (imports, caches)
    n_all = n_small = r5 = r3 = r5s = r3s = tp = n_pred = 0
    main5 = main3 = n_main = 0
    times, cpu = [], []
    per_image = []
    for it in items:
        t, c = time.perf_counter(), time.process_time()
        boxes = detect_boxes(it["image"], detector)[0]
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        b = boxes.double().numpy()
        gt, large = it["gt"], it["large"]
        small = gt[~large]
        m5, m3 = matches(b, gt, 0.5), matches(b, gt, 0.3)
        n_all += len(gt)
        n_small += len(small)
        r5 += m5
        r3 += m3
        r5s += matches(b, small, 0.5)
        r3s += matches(b, small, 0.3)
        tp += m5
        n_pred += len(b)
        if len(small):
            n_main += 1
            area = (small[:, 2] - small[:, 0]) * (small[:, 3] - small[:, 1])
            best = iou(small[np.argmax(area)], b).max() if len(b) else 0.0
            main5 += best >= 0.5
            main3 += best >= 0.3
        per_image.append(dict(file=it["file"], boxes=np.round(b, 1).tolist(), matched_05=m5, n_gt=len(gt)))
    hw = [(it["image"].shape[-2], it["image"].shape[-1]) for it in items]
    photo = next((it for it, s in zip(items, hw, strict=True) if s == (683, 1024)), items[0])
    photo_ts = []
    for _ in range(5):
        t = time.perf_counter()
        detect_boxes(photo["image"], detector)
        photo_ts.append(time.perf_counter() - t)
    return dict(
        detector=name,
        recall_50=r5 / n_all,
        recall_30=r3 / n_all,
        recall_50_non_large=r5s / n_small,
        recall_30_non_large=r3s / n_small,
        precision_50=tp / max(n_pred, 1),
        main_recall_50=main5 / n_main,
        main_recall_30=main3 / n_main,
        boxes_per_image=n_pred / len(items),
        ms_median=1000 * statistics.median(times),
        cpu_ms_median=1000 * statistics.median(cpu),
        ms_1024x683=1000 * statistics.median(photo_ts),
        photo=photo["file"],
        threads=torch.get_num_threads(),
        floor_ms=floor_ms(items),
        n_images=len(items),
        n_boxes=n_all,
        n_boxes_non_large=n_small,
        per_image=per_image,
    )


def _centre_box(image: torch.Tensor) -> list[list[float]]:
    h, w = image.shape[-2:]
    return [[w / 4, h / 4, 3 * w / 4, 3 * h / 4]]


def candidates() -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = [("centre box (reference)", _centre_box)]
    for proposals in ("threshold", "selective"):
        for method in ("sr", "ft", "border", "mbd", "mbd+bc"):
            out.append((f"{method} + {proposals}", SaliencyDetector(method=method, proposals=proposals)))
    try:
        from objectir.detect import CombinedDetector, FaceDetector

        out.append(("faces only (OpenCV)", FaceDetector()))
        out.append(
            ("faces + mbd+bc + selective (OpenCV)", CombinedDetector([FaceDetector(), SaliencyDetector()]))
        )
    except ImportError as exc:
        print(f"(skipping the OpenCV candidates: {exc})", file=sys.stderr)
    return out


COLUMNS = [
    ("detector", "detector", "{}"),
    ("R@0.5", "recall_50", "{:.3f}"),
    ("R@0.3", "recall_30", "{:.3f}"),
    ("R@0.5 non-large", "recall_50_non_large", "{:.3f}"),
    ("R@0.3 non-large", "recall_30_non_large", "{:.3f}"),
    ("P@0.5", "precision_50", "{:.3f}"),
    ("main R@0.5", "main_recall_50", "{:.3f}"),
    ("main R@0.3", "main_recall_30", "{:.3f}"),
    ("boxes/img", "boxes_per_image", "{:.2f}"),
    ("ms/img (median)", "ms_median", "{:.1f}"),
    ("CPU ms/img", "cpu_ms_median", "{:.1f}"),
    ("ms 1024x683", "ms_1024x683", "{:.1f}"),
    ("threads", "threads", "{}"),
    ("floor ms", "floor_ms", "{:.2f}"),
]


def table(rows: list[dict]) -> str:
    head = "| " + " | ".join(c[0] for c in COLUMNS) + " |"
    sep = "|" + "|".join(" --- " for _ in COLUMNS) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join(fmt.format(r[k]) for _, k, fmt in COLUMNS) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "retarget-dev")
    p.add_argument("--detector", default="default", help="registered detector name (default: %(default)s)")
    p.add_argument("--candidates", action="store_true", help="score every candidate (1 thread)")
    p.add_argument("--threads", default="1,2", help="comma-separated thread counts for --detector")
    p.add_argument("--json", type=Path, help="save the figures (and per-image boxes) here")
    args = p.parse_args(argv)
    if not (args.data / "annotations.json").is_file():
        p.error(f"--data: no annotations.json in {args.data}")
    items = load(args.data)
    rows = []
    if args.candidates:
        for name, det in candidates():
            rows.append(score(items, det, 1, name))
            print(f"  {name}: R@0.5 {rows[-1]['recall_50']:.3f}", file=sys.stderr)
    else:
        for t in (int(x) for x in args.threads.split(",")):
            rows.append(score(items, args.detector, t, args.detector))
    print(
        f"retarget-dev: {len(items)} images, {rows[0]['n_boxes']} boxes "
        f"({rows[0]['n_boxes_non_large']} non-large); 1024x683 timing on {rows[0]['photo']}\n"
    )
    print(table(rows))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
