"""Retarget a photo to 0.5x and 1.5x its width and save a side-by-side comparison figure.

Each row of the figure shows, for one ratio: the input with its object boxes (green) and the
source mesh (red), plain scaling, and objectir's result with its target mesh and the boxes mapped
into it.

Usage::

    python examples/retarget_photo.py [PHOTO] [--boxes x1,y1,x2,y2 ...] [-o comparison.png]

Without PHOTO it uses the sample photo bundled with objectir (Chelsea the cat, CC0); without
--boxes the default method finds what to protect itself (faces, the saliency map, edges).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from PIL import Image

import objectir
from objectir.viz import draw_boxes, draw_mesh, save_image, side_by_side


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("photo", nargs="?", default=None, help="photo to retarget (default: the bundled sample)")
    p.add_argument("--boxes", nargs="*", default=None, help="object boxes as x1,y1,x2,y2 in pixels")
    p.add_argument("--ratios", default="0.5,1.5", help="width ratios (default 0.5,1.5)")
    p.add_argument("-o", "--output", default="comparison.png", help="figure to write (PNG or JPEG)")
    p.add_argument("--force", action="store_true", help="overwrite an existing figure")
    args = p.parse_args()

    out = Path(args.output)
    if out.exists() and not args.force:
        raise SystemExit(f"{out} exists; pass --force to overwrite it")
    photo = Path(args.photo) if args.photo else Path(objectir.__file__).parent / "data" / "sample.jpg"
    img = np.asarray(Image.open(photo).convert("RGB"))
    boxes = None
    if args.boxes is not None:
        boxes = np.array([[float(v) for v in b.split(",")] for b in args.boxes]).reshape(-1, 4)

    rows = []
    for ratio in (float(r) for r in args.ratios.split(",")):
        res = objectir.retarget(img, ratio, boxes=boxes, return_result=True)
        plain = objectir.retarget(img, ratio, boxes=[], method="scale")
        t_in = objectir.to_tensor(img)[0][0]
        left = draw_mesh(t_in, res.source_mesh[0])
        if res.boxes[0].shape[0]:
            left = draw_boxes(left, res.boxes[0])
        right = draw_mesh(res.tensor[0], res.target_mesh[0])
        if res.mapped_boxes[0].shape[0]:
            right = draw_boxes(right, res.mapped_boxes[0])
        rows.append(side_by_side([left, objectir.to_tensor(plain)[0][0], right]))
        print(
            f"ratio {ratio}: {img.shape[1]}x{img.shape[0]} -> {res.size[1]}x{res.size[0]}, "
            f"method={res.method}"
        )

    width = max(r.shape[-1] for r in rows)
    padded = [torch.nn.functional.pad(r, (0, width - r.shape[-1]), value=1.0) for r in rows]
    gap = torch.ones(3, 8, width)
    figure = torch.cat([x for r in padded for x in (r, gap)][:-1], dim=1)
    save_image(figure, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
