"""Figures of the evaluation: comparison grids (the paper's Figs. 8-10) and distortion against ratio.

Usage (from the repository root)::

    python benchmarks/figures.py grid DATA IMAGE [IMAGE ...] --out docs/figures
    python benchmarks/figures.py plot benchmarks/results/results.json \
        --out docs/figures/distortion_vs_ratio.png

``grid`` draws, per image, a first row at one ratio (default 0.5): the input with its annotated
boxes and objectir's source mesh, SCL, CR, SC (liblqr, when installed; else the ``seam-carving``
package) and objectir's **default pipeline** (``retarget(img, r)`` with its own detection: method
key ``auto+det``) with its target mesh, every output with the annotated boxes mapped into it
(green); and a second row with objectir at every ratio. ``plot`` draws the per-image distortion
error against the width ratio, one line per method, from a ``results.json`` of ``objectir eval``.
Both are plain PIL drawings (no matplotlib); PNGs are written in full colour (no palette, no
dithering: a palette's dithering shows as noise exactly where retargeting artifacts are judged).

Usage (from the repository root)::

    python benchmarks/figures.py grid DATA IMAGE [IMAGE ...] --out docs/figures
    python benchmarks/figures.py plot benchmarks/results/results.json \
        --out docs/figures/distortion_vs_ratio.png
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image, ImageDraw, ImageFont

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir.evaluate import available_methods, load_dataset, run_method  # noqa: E402
from objectir.viz import draw_boxes, draw_mesh  # noqa: E402

WHITE = (255, 255, 255)
BLACK = (20, 20, 20)
PALETTE = [
    (31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
]  # fmt: skip


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def _to_tensor(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.array(img[..., :3])).permute(2, 0, 1).float() / 255


def _to_pil(t: torch.Tensor) -> Image.Image:
    arr = (t.clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()
    return Image.fromarray(arr)


def _finite_boxes(boxes: np.ndarray) -> torch.Tensor:
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    keep = np.isfinite(b).all(axis=1) & (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
    return torch.as_tensor(b[keep], dtype=torch.float32)


def _panel(img: torch.Tensor, label: str, height: int, font: Any) -> Image.Image:
    """Resize ``img`` ``(3, H, W)`` to ``height`` rows and put ``label`` above it."""
    pil = _to_pil(img)
    w = max(1, round(pil.width * height / pil.height))
    pil = pil.resize((w, height), Image.Resampling.LANCZOS)
    strip = 18
    text_w = int(ImageDraw.Draw(pil).textlength(label, font=font)) + 4
    out = Image.new("RGB", (max(w, text_w), height + strip), WHITE)
    out.paste(pil, (0, strip))
    ImageDraw.Draw(out).text((1, 2), label, fill=BLACK, font=font)
    return out


def _row(panels: Sequence[Image.Image], pad: int = 6) -> Image.Image:
    h = max(p.height for p in panels)
    w = sum(p.width for p in panels) + pad * (len(panels) - 1)
    out = Image.new("RGB", (w, h), WHITE)
    x = 0
    for p in panels:
        out.paste(p, (x, 0))
        x += p.width + pad
    return out


def _stack(rows: Sequence[Image.Image], pad: int = 8) -> Image.Image:
    w = max(r.width for r in rows)
    h = sum(r.height for r in rows) + pad * (len(rows) - 1)
    out = Image.new("RGB", (w, h), WHITE)
    y = 0
    for r in rows:
        out.paste(r, (0, y))
        y += r.height + pad
    return out


def save_small_png(img: Image.Image, path: Path) -> None:
    """Write a full-colour PNG (no palette quantisation, no dithering)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    img.convert("RGB").save(path, optimize=True)


def comparison_grid(
    image: np.ndarray,
    boxes: np.ndarray,
    *,
    ratio: float = 0.5,
    ratios: Sequence[float] = (0.5, 0.75, 1.25, 1.5, 1.75),
    method: str = "auto+det",
    height: int = 150,
    title: str = "",
    sc: bool = True,
) -> Image.Image:
    """The comparison grid of one image (see the module docstring)."""
    font = _font(12)
    avail = available_methods()
    src = _to_tensor(image)
    main = run_method(method, image, ratio, boxes)
    vis_in = draw_mesh(src, main.extra["source_mesh"][0], color=(1.0, 0.25, 0.2), thickness=2)
    vis_in = draw_boxes(vis_in, _finite_boxes(boxes), thickness=3)
    first = [_panel(vis_in, f"{title} input {image.shape[1]}x{image.shape[0]}".strip(), height, font)]
    seams = "lqr" if avail.get("lqr") is None else "sc"
    for key, label in (("scale", "SCL"), ("crop", "CR"), (seams, "SC")):
        if avail.get(key) is not None or (key == seams and not sc):
            continue
        out = run_method(key, image, ratio, boxes)
        vis = draw_boxes(_to_tensor(out.image), _finite_boxes(out.boxes), thickness=3)
        first.append(_panel(vis, f"{label} {ratio:g}x", height, font))
    vis = draw_mesh(_to_tensor(main.image), main.extra["target_mesh"][0], color=(1.0, 0.25, 0.2), thickness=2)
    vis = draw_boxes(vis, _finite_boxes(main.boxes), thickness=3)
    first.append(_panel(vis, f"objectir default {ratio:g}x", height, font))
    second = []
    for r in ratios:
        out = main if r == ratio else run_method(method, image, r, boxes)
        vis = draw_boxes(_to_tensor(out.image), _finite_boxes(out.boxes), thickness=3)
        second.append(_panel(vis, f"objectir {r:g}x", height, font))
    return _stack([_row(first), _row(second)])


def ratio_plot(
    results: dict[str, Any], *, size: tuple[int, int] = (720, 440), key: str = "de_image"
) -> Image.Image:
    """Distortion error (``key``) against width ratio, one line per run method, published as points."""
    w, h = size
    font, small = _font(13), _font(11)
    left, right, top, bottom = 56, 230, 30, 46
    img = Image.new("RGB", (w, h), WHITE)
    d = ImageDraw.Draw(img)
    rows = [r for r in results["summary"] if r["axis"] == "width" and r.get(key) is not None]
    if not rows:
        raise ValueError("results hold no width-ratio rows to plot")
    xs = sorted({float(r["ratio"]) for r in rows})
    x_lo, x_hi = min([*xs, 0.5]) - 0.05, max([*xs, 1.75]) + 0.05
    y_hi = max(0.1, math.ceil(max(float(r[key]) for r in rows) * 10 + 0.5) / 10)

    def px(x: float) -> float:
        return left + (x - x_lo) / (x_hi - x_lo) * (w - left - right)

    def py(y: float) -> float:
        return top + (1 - y / y_hi) * (h - top - bottom)

    d.rectangle([left, top, w - right, h - bottom], outline=BLACK)
    for k in range(round(y_hi * 10) + 1):
        y = k / 10
        d.line([left, py(y), w - right, py(y)], fill=(225, 225, 225))
        d.text((left - 30, py(y) - 6), f"{y:.1f}", fill=BLACK, font=small)
    for x in xs:
        d.line([px(x), h - bottom, px(x), h - bottom + 4], fill=BLACK)
        d.text((px(x) - 12, h - bottom + 6), f"{x:g}x", fill=BLACK, font=small)
    d.text(
        (left + (w - left - right) // 2 - 60, h - 20), "width ratio (target / source)", fill=BLACK, font=font
    )
    label = "distortion error per image" if key == "de_image" else "distortion error per object"
    d.text((left, 8), label + " (lower is better)", fill=BLACK, font=font)
    order = [m["key"] for m in results["methods"]]
    labels = {m["key"]: m["label"] for m in results["methods"]}
    legend_y = top
    n_images = results["meta"]["images"]
    for i, m in enumerate(order):
        pts = sorted((float(r["ratio"]), float(r[key]), r["images"]) for r in rows if r["method"] == m)
        if not pts:
            continue
        colour = PALETTE[i % len(PALETTE)]
        published = m.startswith("published:")
        if published and all(n < max(3, n_images // 2) for _, _, n in pts):
            continue  # one or two images: not a curve worth drawing
        line = [(px(x), py(y)) for x, y, _ in pts]
        if len(line) > 1 and not published:
            d.line(line, fill=colour, width=3)
        for x, y in line:
            r_ = 5 if published else 4
            shape = [x - r_, y - r_, x + r_, y + r_]
            (d.rectangle if published else d.ellipse)(
                shape, fill=colour, outline=BLACK if published else colour
            )
        extra = f" ({pts[0][2]} img)" if published else ""
        if published:
            d.rectangle(
                [w - right + 17, legend_y + 2, w - right + 27, legend_y + 12], fill=colour, outline=BLACK
            )
        else:
            d.line([w - right + 12, legend_y + 7, w - right + 32, legend_y + 7], fill=colour, width=3)
        d.text((w - right + 38, legend_y), labels[m] + extra, fill=BLACK, font=small)
        legend_y += 18
    return img


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("grid", help="comparison grids for some images of a data set")
    g.add_argument("data")
    g.add_argument("images", nargs="+", help="file names (as in the annotations)")
    g.add_argument("--out", default="docs/figures")
    g.add_argument("--ratio", type=float, default=0.5)
    g.add_argument("--height", type=int, default=150)
    q = sub.add_parser("plot", help="distortion error against ratio from results.json")
    q.add_argument("results")
    q.add_argument("--out", default="docs/figures/distortion_vs_ratio.png")
    q.add_argument("--key", default="de_image", choices=("de_image", "de_object"))
    args = p.parse_args(argv)
    if args.cmd == "grid":
        samples = {s.name: s for s in load_dataset(args.data)}
        for name in args.images:
            s = samples[name]
            fig = comparison_grid(s.load(), s.boxes, ratio=args.ratio, height=args.height)
            path = Path(args.out) / f"compare_{Path(name).stem}.png"
            save_small_png(fig, path)
            print(f"wrote {path} ({path.stat().st_size // 1024} KB, {fig.width}x{fig.height})")
    else:
        res = json.loads(Path(args.results).read_text())
        path = Path(args.out)
        save_small_png(ratio_plot(res, key=args.key), path)
        print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
