"""OpenCV's HOG people detector (compiled into the OpenCV wheel) on the dev set's people.

The issue that made faces part of the default asked to check what the OpenCV wheel ships for
people too. ``cv2.HOGDescriptor_getDefaultPeopleDetector()`` is the Dalal-Triggs pedestrian
detector (64 x 128 upright windows). This script reports, for working sizes of 320, 400 and 512
pixels (longer side) and two SVM thresholds, its recall at IoU >= 0.5 of the boxes labelled
``person`` or ``cyclist`` in ``../shared/data/retarget-dev``, the detections that match no such
box, and the median time per photo with one OpenCV thread.

Usage (from the repository root)::

    python benchmarks/people_hog.py [--data ../shared/data/retarget-dev]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir.detect import box_iou  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/retarget-dev")
    args = p.parse_args()
    import cv2

    cv2.setNumThreads(1)
    ann = json.loads((args.data / "annotations.json").read_text())
    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    photos = []
    for im in ann["images"]:
        img = np.asarray(Image.open(args.data / "images" / Path(im["file"]).name).convert("RGB"))
        gt = [b["xyxy"] for b in im["boxes"] if b["label"] in ("person", "cyclist")]
        photos.append((img, np.array(gt, dtype=np.float64).reshape(-1, 4)))
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} thread; {sum(len(g) for _, g in photos)} people")
    for side in (320, 400, 512):
        for thr in (0.0, 0.5):
            hits, other, times = 0, 0, []
            for img, gt in photos:
                h, w = img.shape[:2]
                s = min(1.0, side / max(h, w))
                small = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
                t0 = time.perf_counter()
                r, _ = hog.detectMultiScale(
                    small, winStride=(8, 8), padding=(8, 8), scale=1.1, hitThreshold=thr
                )
                times.append(time.perf_counter() - t0)
                r = np.reshape(r, (-1, 4)).astype(np.float64) / s
                found = np.c_[r[:, 0], r[:, 1], r[:, 0] + r[:, 2], r[:, 1] + r[:, 3]]
                if len(gt) and len(found):
                    hits += int((box_iou(gt, found).max(1) >= 0.5).sum())
                    other += int((box_iou(found, gt).max(1) < 0.3).sum())
                elif len(found):
                    other += len(found)
            n = sum(len(g) for _, g in photos)
            print(
                f"working size {side} px, threshold {thr}: recall {hits}/{n}, detections matching no "
                f"person {other}, median {1000 * statistics.median(times):.1f} ms"
            )


if __name__ == "__main__":
    main()
