"""Command line: ``objectir retarget``, ``objectir eval``, ``objectir train``.

Each subcommand lives in its own module and registers itself through a
``register(subparsers)`` function that adds its parser and sets ``func``.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from ._annotations import IMAGE_SUFFIXES, load_boxes_file

__all__ = ["IMAGE_SUFFIXES", "load_boxes_file", "main"]

# subcommand modules that provide register(subparsers); missing ones are skipped
_PLUGINS = ("objectir.evaluation", "objectir.evaluation.study", "objectir.train")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``objectir <cmd>: <message>`` on stderr, exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _parse_size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(t) for t in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must look like HxW (e.g. 683x512), got {text!r}") from None
    if h < 1 or w < 1:
        raise argparse.ArgumentTypeError(f"--size must be HxW with H and W >= 1, got {text!r}")
    return h, w


def _parse_grid(text: str) -> tuple[int, int]:
    try:
        parts = text.lower().split("x") if "x" in text.lower() else [text, text]
        u, v = (int(t) for t in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--grid must look like UxV (e.g. 8x8), got {text!r}") from None
    if u < 1 or v < 1:
        raise argparse.ArgumentTypeError(f"--grid must be UxV with U and V >= 1 quads, got {text!r}")
    return u, v


def _parse_ratio(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _parse_quality(text: str) -> int:
    try:
        q = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--quality must be an int in 1..100, got {text!r}") from None
    if not 1 <= q <= 100:
        raise argparse.ArgumentTypeError(f"--quality must be an int in 1..100, got {text!r}")
    return q


def _fail(message: Any, code: int = 2) -> int:
    print(f"objectir retarget: {message}", file=sys.stderr)
    return code


def _cmd_retarget(args: argparse.Namespace) -> int:
    """``objectir retarget``: check everything that can be checked, then retarget file by file.

    Before any image is computed: the input exists, every output and overlay path has a known
    image extension and a writable folder, nothing would be overwritten without ``--force``, the
    boxes file and the detector name are valid. Then each image is read (EXIF orientation
    applied, 16-bit kept), checked against its output format (alpha), retargeted and written
    atomically with its ICC profile and EXIF. A bad file in a folder is reported and skipped;
    the exit code says how it went (0 all written, 1 refused to overwrite, 2 bad input).
    """
    from ._io import check_writable, image_format, read_image
    from .retarget import Retargeter

    src, out = Path(args.input), Path(args.output)
    if not src.exists():
        return _fail(f"input {src} does not exist")
    folder = src.is_dir()
    if folder:
        files = sorted(p for p in src.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not files:
            return _fail(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {src}")
        if out.exists() and not out.is_dir():
            return _fail(f"input is a folder, so -o must be a folder; {out} is a file")
        pairs = [(f, out / f.name) for f in files]
    else:
        if out.is_dir():
            out = out / src.name
        pairs = [(src, out)]
    meshes: dict[Path, Path] = {}
    if args.show_mesh:
        mesh_out = Path(args.show_mesh)
        if folder and mesh_out.exists() and not mesh_out.is_dir():
            return _fail(f"input is a folder, so --show-mesh must be a folder; {mesh_out} is a file")
        if not folder and mesh_out.is_dir():
            mesh_out = mesh_out / src.name
        meshes = {f: mesh_out / f.name if folder else mesh_out for f, _ in pairs}
    if args.size is not None and (args.ratio is not None or args.height_ratio is not None):
        return _fail("give --size or --ratio/--height-ratio, not both")
    if args.size is None and args.ratio is None and args.height_ratio is None:
        return _fail("give --ratio, --height-ratio or --size")
    ratio: Any = None
    if args.size is None:
        ratio = (
            args.height_ratio if args.height_ratio is not None else 1.0,
            args.ratio if args.ratio is not None else 1.0,
        )
    targets = [o for _, o in pairs] + list(meshes.values())
    clash = sorted({str(t) for t in targets if targets.count(t) > 1})
    if clash:
        return _fail(f"-o and --show-mesh name the same file {', '.join(clash)}; give them different names")
    try:
        for t in targets:
            image_format(t)
            check_writable(t)
    except (ValueError, OSError) as err:
        return _fail(err)
    existing = [str(t) for t in targets if t.exists()]
    if existing and not args.force:
        return _fail(
            f"refusing to overwrite {', '.join(existing[:3])}{' and more' if len(existing) > 3 else ''}; "
            "pass --force to overwrite",
            1,
        )
    try:
        boxes_map: Any = load_boxes_file(args.boxes) if args.boxes else None
    except ValueError as err:
        return _fail(err)
    detector: Any = None if args.detector == "none" else args.detector
    if detector not in (None, "default"):
        from .detect import get_detector

        try:  # built once here: a bad name fails now, a model file loads once
            detector = get_detector(detector)
        except (ValueError, TypeError, ImportError, OSError) as err:
            return _fail(f"--detector: {err}")
    importance: Any = None
    if args.importance == "saliency":
        importance = "saliency"
    elif args.importance:
        try:
            importance, _ = read_image(args.importance)
        except (ValueError, OSError) as err:
            return _fail(f"--importance: {err}")
    faces: Any = {"default": True, "none": False}.get(args.faces, args.faces)
    try:  # faces="cascades" without OpenCV fails here, naming the extra to install
        r = Retargeter(grid=args.grid, detector=detector, enlargement=args.enlargement, faces=faces)
    except ImportError as err:
        return _fail(f"--faces {args.faces}: {err}")
    from tqdm import tqdm  # type: ignore[import-untyped, unused-ignore]

    bar = tqdm(pairs, desc="retarget", unit="img", disable=len(pairs) < 2 or args.quiet)
    failed = 0
    for f, o in bar:
        try:
            line = _retarget_file(f, o, meshes.get(f), args, ratio, boxes_map, importance, r)
        except (ValueError, TypeError, OSError, MemoryError, RuntimeError) as err:
            if isinstance(err, RuntimeError) and "memory" not in str(err).lower():
                raise  # a bug, not bad input: keep the traceback
            failed += 1
            text = str(err) if str(f) in str(err) else f"{f}: {err}"
            bar.write(f"objectir retarget: {text}", file=sys.stderr)
            continue
        if not args.quiet and len(pairs) == 1:
            print(line)
    if failed:
        if len(pairs) == 1:
            return 2
        return _fail(f"{failed} of {len(pairs)} images failed (listed above); the others were written")
    return 0


def _retarget_file(
    f: Path,
    o: Path,
    mesh: Path | None,
    args: argparse.Namespace,
    ratio: Any,
    boxes_map: Any,
    importance: Any,
    r: Any,
) -> str:
    """Retarget one file into ``o`` (and its overlay into ``mesh``); the summary line."""
    import numpy as np

    from ._io import image_format, read_image, write_image
    from .retarget import retarget

    img, info = read_image(f)
    image_format(o, alpha=img.ndim == 3 and img.shape[2] == 4)  # before the work, not after
    boxes: Any = None
    if isinstance(boxes_map, dict):
        boxes = boxes_map.get(f.name)
    elif boxes_map is not None:
        boxes = boxes_map
    imp = importance
    if isinstance(importance, np.ndarray):
        imp = _importance_map(importance, img.shape[:2])
    res = retarget(
        img,
        ratio,
        size=args.size,
        boxes=boxes,
        method=args.method,
        retargeter=r,
        return_result=True,
        importance=imp,
        max_pixels=args.max_pixels or None,
    )
    write_image(o, res.image, info=info, quality=args.quality, overwrite=args.force)
    if mesh is not None:
        write_image(mesh, _mesh_figure(img, res), overwrite=args.force)
    n = res.boxes[0].shape[0]
    if boxes is not None:
        source = "given"
    elif args.method == "scale":
        source = "none used by --method scale"
    elif r.detector is None:
        source = "--detector none"
    else:
        source = "detected"
    h, w = img.shape[:2]
    h2, w2 = res.size
    found = f"{n} object box{'es' if n != 1 else ''} ({source})"
    if res.method == "axis":  # the axis method protects faces and salient columns, not only boxes
        faces = res.info.get("faces", [0])[0]
        found = (
            (f"{n} object box{'es' if n != 1 else ''} ({source}), " if boxes is not None else "")
            + f"{faces} face{'s' if faces != 1 else ''}"
            + (", saliency map" if r.detector is not None else " (--detector none: no saliency map)")
        )
    return f"{f} ({h}x{w}) -> {o} ({h2}x{w2}), sizes HxW; method={res.method}, {found}"


def _importance_map(image: Any, size: tuple[int, int]) -> Any:
    """A grey ``(H, W)`` float32 map in [0, 1] from an image array, resized to ``size``."""
    import numpy as np
    from PIL import Image

    a = image.astype(np.float32) / 255 if image.dtype == np.uint8 else image.astype(np.float32)
    if a.ndim == 3:  # ITU-R 601 luma, as PIL's convert("L"); alpha ignored
        a = a[..., :3] @ np.array([0.299, 0.587, 0.114], np.float32)
    m = Image.fromarray(np.ascontiguousarray(a), mode="F").resize(
        (size[1], size[0]), Image.Resampling.BILINEAR
    )
    return np.clip(np.asarray(m), 0, 1)


def _mesh_figure(image: Any, res: Any) -> Any:
    """The input and output side by side with their meshes and boxes, as ``(H, W, 3)`` uint8."""
    import torch

    from ._convert import to_tensor
    from .viz import draw_boxes, draw_mesh, side_by_side

    def rgb(t: Any) -> Any:
        t = t.float()
        return t.expand(3, -1, -1) if t.shape[0] == 1 else t[:3]

    vis = draw_mesh(rgb(to_tensor(image, name="image")[0][0]), res.source_mesh[0])
    if res.boxes[0].shape[0]:
        vis = draw_boxes(vis, res.boxes[0])
    vis_out = draw_mesh(rgb(res.tensor[0]), res.target_mesh[0])
    if res.mapped_boxes[0].shape[0]:
        vis_out = draw_boxes(vis_out, res.mapped_boxes[0])
    fig = (side_by_side([vis, vis_out]).clamp(0, 1) * 255).round().to(torch.uint8)
    return fig.permute(1, 2, 0).numpy()


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .methods import get_method, method_names
    from .retarget import FACE_DETECTORS, MAX_PIXELS

    p = _Parser(prog="objectir", description="Content-aware image retargeting (Object-IR).")
    p.add_argument("--version", action="version", version=f"objectir {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("retarget", help="retarget an image or a folder of images")
    r.add_argument("input", help="image file or folder of images")
    r.add_argument("-o", "--output", required=True, help="output file (or folder for a folder input)")
    r.add_argument("--ratio", type=_parse_ratio, help="target width / source width (> 0)")
    r.add_argument("--height-ratio", type=_parse_ratio, help="target height / source height (> 0)")
    r.add_argument("--size", type=_parse_size, help="output size HxW in pixels (instead of ratios)")
    r.add_argument("--boxes", help="JSON file of object boxes (list, {file: boxes}, retarget-dev or COCO)")
    methods = method_names()
    r.add_argument(
        "--method",
        default="auto",
        choices=methods,
        help="; ".join(f"{m}: {get_method(m).summary}" for m in methods) + " (default: auto)",
    )
    r.add_argument("--grid", type=_parse_grid, default=(8, 8), help="mesh quads UxV (default 8x8)")
    r.add_argument(
        "--detector", default="default", help="object detector: a name, name:ARG (e.g. yolo:PATH), or 'none'"
    )
    r.add_argument(
        "--faces",
        default="default",
        choices=("default", *FACE_DETECTORS, "none"),
        help="faces the axis method protects more: default (mtcnn), mtcnn, cascades (OpenCV), or none",
    )
    r.add_argument("--enlargement", default="inverse", choices=("inverse", "forward"))
    r.add_argument(
        "--importance",
        metavar="saliency|PATH",
        help="soft importance to protect besides boxes: 'saliency' or a grayscale image (white = important)",
    )
    r.add_argument("--show-mesh", metavar="PATH", help="also save the input and output with meshes and boxes")
    r.add_argument(
        "--quality",
        type=_parse_quality,
        help="JPEG/WebP quality 1-100 (default: the input JPEG's estimated quality, else 95)",
    )
    r.add_argument(
        "--max-pixels",
        type=int,
        default=MAX_PIXELS,
        metavar="N",
        help=f"refuse outputs of more than N pixels (default {MAX_PIXELS} = 2**28; 0: no limit)",
    )
    r.add_argument("--force", action="store_true", help="overwrite existing output files (and overlays)")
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
