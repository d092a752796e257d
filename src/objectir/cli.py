"""Command line: ``objectir retarget``, ``objectir eval``, ``objectir train``.

Each subcommand lives in its own module and registers itself through a
``register(subparsers)`` function that adds its parser and sets ``func``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["IMAGE_SUFFIXES", "load_boxes_file", "main"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")

# subcommand modules that provide register(subparsers); missing ones are skipped
_PLUGINS = ("objectir.evaluation", "objectir.evaluation.study", "objectir.train")


def _parse_size(text: str) -> tuple[int, int]:
    try:
        h, w = text.lower().split("x")
        return int(h), int(w)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must look like HxW (e.g. 683x512), got {text!r}") from None


def _parse_grid(text: str) -> tuple[int, int]:
    try:
        if "x" in text.lower():
            u, v = text.lower().split("x")
            return int(u), int(v)
        return int(text), int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--grid must look like UxV (e.g. 8x8), got {text!r}") from None


def load_boxes_file(path: str | Path) -> dict[str, list[list[float]]] | list[list[float]]:
    """Read boxes from JSON: a list of ``[x1, y1, x2, y2]``; ``{"boxes": [...]}``; a map
    ``{file name: [[x1, y1, x2, y2], ...]}``; the retarget-dev ``annotations.json`` format
    (``images[].file`` with ``boxes[].xyxy``); or a COCO file (``images``/``annotations``
    with ``bbox = [x, y, w, h]``). Maps are keyed by file name (no folders).

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "b.json")
        >>> _ = open(p, "w").write('{"a.jpg": [[0, 0, 5, 5]]}')
        >>> load_boxes_file(p)
        {'a.jpg': [[0.0, 0.0, 5.0, 5.0]]}
    """
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"--boxes: cannot read {path}: {err}") from None

    def boxes_of(obj: Any) -> list[list[float]]:
        out = []
        for b in obj:
            b = b.get("xyxy", b.get("box")) if isinstance(b, dict) else b
            if not isinstance(b, (list, tuple)) or len(b) != 4:
                raise ValueError(f"--boxes: each box must be [x1, y1, x2, y2], got {b!r} in {path}")
            out.append([float(x) for x in b])
        return out

    if isinstance(data, list):
        return boxes_of(data)
    if not isinstance(data, dict):
        raise ValueError(f"--boxes: {path} must hold a JSON list or object")
    if "annotations" in data and "images" in data and isinstance(data["annotations"], list):  # COCO
        names = {im["id"]: Path(im["file_name"]).name for im in data["images"]}
        coco: dict[str, list[list[float]]] = {n: [] for n in names.values()}
        for a in data["annotations"]:
            x, y, w, h = (float(t) for t in a["bbox"])
            coco[names[a["image_id"]]].append([x, y, x + w, y + h])
        return coco
    if "images" in data and isinstance(data["images"], list):  # retarget-dev annotations
        return {Path(im["file"]).name: boxes_of(im.get("boxes", [])) for im in data["images"]}
    if "boxes" in data:
        return boxes_of(data["boxes"])
    return {Path(k).name: boxes_of(v) for k, v in data.items()}


def _cmd_retarget(args: argparse.Namespace) -> int:
    import numpy as np
    from PIL import Image

    from .retarget import Retargeter, retarget
    from .viz import draw_boxes, draw_mesh

    src = Path(args.input)
    out = Path(args.output)
    if not src.exists():
        print(f"objectir retarget: input {src} does not exist", file=sys.stderr)
        return 2
    if src.is_dir():
        files = sorted(p for p in src.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            print(f"objectir retarget: no images ({', '.join(IMAGE_SUFFIXES)}) in {src}", file=sys.stderr)
            return 2
        if out.exists() and not out.is_dir():
            print(
                f"objectir retarget: input is a folder, so -o must be a folder; {out} is a file",
                file=sys.stderr,
            )
            return 2
        pairs = [(f, out / f.name) for f in files]
    else:
        if out.is_dir():
            out = out / src.name
        pairs = [(src, out)]
    mesh_out = Path(args.show_mesh) if args.show_mesh else None
    if mesh_out is not None and src.is_dir():
        mesh_out.mkdir(parents=True, exist_ok=True)
    existing = [str(o) for _, o in pairs if o.exists()]
    if mesh_out is not None and not src.is_dir() and mesh_out.exists():
        existing.append(str(mesh_out))
    if existing and not args.force:
        print(
            f"objectir retarget: refusing to overwrite {', '.join(existing[:3])}"
            f"{' and more' if len(existing) > 3 else ''}; pass --force to overwrite",
            file=sys.stderr,
        )
        return 1
    if args.size is not None and (args.ratio is not None or args.height_ratio is not None):
        print("objectir retarget: give --size or --ratio/--height-ratio, not both", file=sys.stderr)
        return 2
    boxes_map: Any = load_boxes_file(args.boxes) if args.boxes else None
    ratio: Any = None
    if args.size is None:
        ratio = (args.height_ratio or 1.0, args.ratio if args.ratio is not None else 1.0)
        if args.ratio is None and args.height_ratio is None:
            print("objectir retarget: give --ratio, --height-ratio or --size", file=sys.stderr)
            return 2
    detector: Any = None if args.detector == "none" else args.detector
    r = Retargeter(grid=args.grid, detector=detector, enlargement=args.enlargement)
    from tqdm import tqdm

    bar = tqdm(pairs, desc="retarget", unit="img", disable=len(pairs) < 2 or args.quiet)
    for f, o in bar:
        img = np.asarray(Image.open(f).convert("RGBA" if _has_alpha(f) else "RGB"))
        boxes: Any = None
        if isinstance(boxes_map, dict):
            boxes = boxes_map.get(f.name)
        elif boxes_map is not None:
            boxes = boxes_map
        importance: Any = None
        if args.importance == "saliency":
            importance = "saliency"
        elif args.importance:
            with Image.open(args.importance) as im:
                size = (img.shape[1], img.shape[0])
                m = np.asarray(im.convert("L").resize(size, Image.Resampling.BILINEAR))
            importance = m.astype(np.float32) / 255
        try:
            res = retarget(
                img,
                ratio,
                size=args.size,
                boxes=boxes,
                method=args.method,
                retargeter=r,
                return_result=True,
                importance=importance,
            )
        except (ValueError, TypeError) as err:
            print(f"objectir retarget: {f}: {err}", file=sys.stderr)
            return 2
        o.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(res.image).save(o)
        if mesh_out is not None:
            import torch

            from ._convert import to_tensor

            t = to_tensor(img[..., :3], name="image")[0][0]
            vis = draw_mesh(t, res.source_mesh[0])
            if res.boxes[0].shape[0]:
                vis = draw_boxes(vis, res.boxes[0])
            ot = res.tensor[0, :3]
            vis_out = draw_mesh(ot, res.target_mesh[0])
            if res.mapped_boxes[0].shape[0]:
                vis_out = draw_boxes(vis_out, res.mapped_boxes[0])
            from .viz import side_by_side

            target = mesh_out / f.name if src.is_dir() else mesh_out
            fig = (side_by_side([vis, vis_out]).clamp(0, 1) * 255).round().to(torch.uint8)
            Image.fromarray(fig.permute(1, 2, 0).numpy()).save(target)
        if not args.quiet and len(pairs) == 1:
            n = res.boxes[0].shape[0]
            print(
                f"{f} ({img.shape[1]}x{img.shape[0]}) -> {o} ({res.size[1]}x{res.size[0]}); "
                f"method={res.method}, {n} object box{'es' if n != 1 else ''}"
                f"{' (detected)' if boxes is None else ''}"
            )
    return 0


def _has_alpha(path: Path) -> bool:
    from PIL import Image

    with Image.open(path) as im:
        return im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info)


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="objectir", description="Content-aware image retargeting (Object-IR).")
    p.add_argument("--version", action="version", version=f"objectir {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("retarget", help="retarget an image or a folder of images")
    r.add_argument("input", help="image file or folder of images")
    r.add_argument("-o", "--output", required=True, help="output file (or folder for a folder input)")
    r.add_argument("--ratio", type=float, help="target width / source width")
    r.add_argument("--height-ratio", type=float, help="target height / source height")
    r.add_argument("--size", type=_parse_size, help="output size HxW in pixels (instead of ratios)")
    r.add_argument("--boxes", help="JSON file of object boxes (list, {file: boxes}, retarget-dev or COCO)")
    r.add_argument("--method", default="auto", help="auto (default), solver or scale")
    r.add_argument("--grid", type=_parse_grid, default=(8, 8), help="mesh quads UxV (default 8x8)")
    r.add_argument("--detector", default="default", help="object detector name, or 'none'")
    r.add_argument("--enlargement", default="inverse", choices=("inverse", "forward"))
    r.add_argument(
        "--importance",
        metavar="saliency|PATH",
        help="soft importance to protect besides boxes: 'saliency' or a grayscale image (white = important)",
    )
    r.add_argument("--show-mesh", metavar="PATH", help="also save the input and output with meshes and boxes")
    r.add_argument("--force", action="store_true", help="overwrite existing output files")
    r.add_argument("-q", "--quiet", action="store_true")
    r.set_defaults(func=_cmd_retarget)
    for name in _PLUGINS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:
                raise
            continue
        mod.register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``objectir`` command."""
    args = _build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
