"""Faces of the default method: recall of annotated faces and heads on retarget-dev, and time.

The axis method (``retarget(img, r)``'s default) protects the faces its face detector finds
(``objectir.retarget._face_detector()``: MTCNN since 2026-12-15, ``MTCNNFaceDetector(max_side=256,
min_size=0.1, thresholds=(0.7, 0.7, 0.95), expand=1.2)``; before, OpenCV's Haar and the bundled LBP
cascade, ``--faces cascades``). This script reports, on the dev set's annotations:

- recall at IoU >= 0.5 of the boxes labelled ``face`` (frontal human faces), and of ``face`` plus
  ``head`` (heads seen from the side, back or top, and an eagle's head: not what a frontal face
  detector finds);
- the detections on images without an annotated face (false positives are protected too);
- the median time per photo with ``torch.get_num_threads()`` threads and OpenCV on one thread;
- with ``--faces mtcnn`` (``--faces cascades``), the same for the axis method's MTCNN detector
  (the cascades);
- with ``--cascades``, the same for another cascade list (``FaceDetector``'s names), e.g.
  ``--cascades frontalface_alt2`` for the Haar cascade alone (the default before 2026-12-15);
  ``--max-side`` and ``--min-size`` change the working size and the smallest face.

``--list DIR`` prints the faces found on every image of a folder without annotations (the
held-out sets of ``benchmarks/unseen_photos.py``), to be checked by eye.

Usage (from the repository root)::

    python benchmarks/faces.py [--data ../shared/data/retarget-dev] [--cascades A,B]
    python benchmarks/faces.py --faces mtcnn
    python benchmarks/faces.py --list unseen6/images [--cascades A,B]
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
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir.detect import MTCNNFaceDetector, box_iou  # noqa: E402
from objectir.retarget import DEFAULT_FACES, _face_detector  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/retarget-dev")
    p.add_argument(
        "--cascades", default=None, help="comma-separated cascade names (default: the axis method's)"
    )
    p.add_argument(
        "--list", type=Path, default=None, help="a folder of images: print the faces found on each"
    )
    p.add_argument(
        "--faces",
        default=None,
        help="the axis method's face detector by name (mtcnn, cascades; default: its default)",
    )
    p.add_argument("--max-side", type=int, default=None, help="working size (default: the method's)")
    p.add_argument("--min-size", type=float, default=None, help="smallest face (of the shorter side)")
    args = p.parse_args()
    torch.set_num_threads(1)
    try:  # optional: only the cascades need it
        import cv2

        cv2.setNumThreads(1)
        cv_threads = str(cv2.getNumThreads())
    except ImportError:
        cv_threads = "not installed"
    try:
        det = _face_detector(args.faces or DEFAULT_FACES)
    except ImportError as exc:
        raise SystemExit(str(exc)) from exc
    if isinstance(det, MTCNNFaceDetector):
        if args.cascades:
            raise SystemExit("--cascades is an option of the cascades, not of --faces mtcnn")
        if args.max_side or args.min_size:
            det = MTCNNFaceDetector(
                max_side=args.max_side or det.max_side,
                min_size=args.min_size or det.min_size,
                thresholds=det.thresholds,
                factor=det.factor,
                expand=det.expand,
            )
    elif args.cascades or args.max_side or args.min_size:
        from objectir.detect import FaceDetector

        det = FaceDetector(
            cascades=tuple(args.cascades.split(",")) if args.cascades else det.cascades,
            max_side=args.max_side or det.max_side,
            scale_factor=det.scale_factor,
            min_neighbors=det.min_neighbors,
            min_size=args.min_size or det.min_size,
            expand=det.expand,
        )
    if args.list is not None:
        files = sorted(f for f in args.list.iterdir() if f.suffix.lower() in (".png", ".jpg", ".jpeg"))
        print(f"detector {det!r}; {len(files)} images in {args.list}")
        for f in files:
            img = np.asarray(Image.open(f).convert("RGB")).copy()
            found = det(torch.as_tensor(img).permute(2, 0, 1)[None].float() / 255)[0].boxes
            if len(found):
                print(f"{f.name}: {[[round(v) for v in b] for b in found.tolist()]}")
        return
    ann = json.loads((args.data / "annotations.json").read_text())
    hits = {"face": [0, 0], "face+head": [0, 0]}
    extra, times = [], []
    for im in ann["images"]:
        path = args.data / "images" / Path(im["file"]).name
        img = np.asarray(Image.open(path).convert("RGB")).copy()
        t = torch.as_tensor(img).permute(2, 0, 1)[None].float() / 255
        t0 = time.perf_counter()
        found = det(t)[0].boxes.double()
        times.append(time.perf_counter() - t0)
        for key, labels in (("face", ("face",)), ("face+head", ("face", "head"))):
            gt = np.array([b["xyxy"] for b in im["boxes"] if b["label"] in labels], dtype=np.float64)
            if gt.size == 0:
                continue
            ok = (box_iou(gt, found.numpy()).max(1) >= 0.5).sum() if len(found) else 0
            hits[key][0] += int(ok)
            hits[key][1] += gt.shape[0]
        if not any(b["label"] in ("face", "head") for b in im["boxes"]) and len(found):
            extra.append(f"{path.name}: {len(found)}")
    print(f"threads: torch {torch.get_num_threads()}, OpenCV {cv_threads}; detector {det!r}")
    for key, (h, n) in hits.items():
        print(f"recall at IoU 0.5, {key} boxes: {h}/{n} = {h / max(n, 1):.2f}")
    print(f"detections on images without an annotated face or head: {', '.join(extra) or 'none'}")
    print(f"median time per photo: {statistics.median(times) * 1000:.1f} ms ({len(times)} photos)")


if __name__ == "__main__":
    main()
