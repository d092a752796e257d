"""Speed suite: retarget time per image against image size and ratio, per method, with a floor.

For widths 256, 512, 1024, 2048 and 4096 px (aspect 1.5: 171, 341, 683, 1365, 2731 rows) and
width ratios 0.5 and 1.5, every method is timed on the same image, and so is the **floor**: one
``F.interpolate(image, target_size, mode="bilinear", antialias=True)``, the least any resizing can
cost. The floor is measured in the same process and run as the methods, so the ratio
method / floor is a figure that holds across machines even where milliseconds do not.

Methods: ``solver`` (objectir's per-image solver with the annotated boxes), ``scale`` (SCL),
``crop`` (CR), ``sc`` (seam carving, ``seam-carving`` package; at 1024 px only, ``--sc-repeats``
runs, default 1: it takes seconds) and ``lqr`` (seam carving by liblqr, ImageMagick's
``-liquid-rescale``, through ``objectir.baselines.liquid_rescale``, here on float32 pixels; at
1024 px only, ``--repeats`` runs). Inputs are ``(1, 3, H, W)`` float32 tensors (the conversion
from numpy is not timed, the public functions' input checks are); after one untimed warm-up, the
method and the floor are timed alternately ``--repeats`` times, so that other load on a shared
machine hits both alike; the figures are the median times and the median of the per-pair ratios.

The image is ``cat.png`` of retarget-dev (1024 x 683, 4 annotated boxes), resized to each width
with its boxes scaled; without the data set, objectir's sample image with one central box.

Memory: the peak at 4096 x 2731 is measured per method in a fresh child process: after the image
is loaded and the method warmed up on a small image, the kernel's peak-RSS counter is reset
(``/proc/self/clear_refs``, Linux), and the figure is the peak resident memory during one call
(``VmHWM``) minus the resident memory before it. It counts everything the call allocates (torch's
CPU allocator, numpy, numba) above what is already resident, input image included in neither.
Elsewhere it falls back to the growth of ``ru_maxrss`` (a lower bound).

Usage (from the repository root)::

    python benchmarks/speed.py                  # full suite (a few minutes on 2 cores)
    python benchmarks/speed.py --quick          # 256 and 1024 px, 1 repeat, no memory
    python benchmarks/speed.py --quick --repeats 5 --sc-repeats 3   # the 1024 px peers with medians
    python benchmarks/speed.py --json benchmarks/results/speed.json --md benchmarks/results/speed.md
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir.evaluation import available_methods  # noqa: E402
from objectir.evaluation.report import _machine  # noqa: E402

WIDTHS = (256, 512, 1024, 2048, 4096)
RATIOS = (0.5, 1.5)
DATA = ROOT.parent / "shared" / "data" / "retarget-dev"
SC_WIDTHS = (1024,)  # seam carving (sc, lqr) only at these widths
MEMORY_SIZE = (2731, 4096)


def base_image(data: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """The test photo and its boxes."""
    ann = data / "annotations.json"
    if ann.is_file():
        for im in json.loads(ann.read_text())["images"]:
            if im["file"].endswith("cat.png"):
                img = np.asarray(Image.open(data / im["file"]).convert("RGB"))
                return img, np.array([b["xyxy"] for b in im["boxes"]], float), "retarget-dev cat.png"
    img = np.asarray(Image.open(ROOT / "src" / "objectir" / "data" / "sample.jpg").convert("RGB"))
    h, w = img.shape[:2]
    return img, np.array([[w * 0.35, h * 0.25, w * 0.65, h * 0.85]]), "objectir sample.jpg"


def sized(img: np.ndarray, boxes: np.ndarray, w: int) -> tuple[torch.Tensor, np.ndarray]:
    h = round(w / 1.5)
    pil = Image.fromarray(img).resize((w, h), Image.Resampling.BICUBIC)
    t = torch.from_numpy(np.array(pil)).permute(2, 0, 1)[None].float() / 255
    sx, sy = w / img.shape[1], h / img.shape[0]
    return t, boxes * np.array([sx, sy, sx, sy])


def timed_pair(fn: Callable[[], Any], floor: Callable[[], Any], repeats: int) -> tuple[float, float, float]:
    """Median seconds of ``fn`` and of ``floor``, timed alternately (so load on a shared machine
    hits both alike), and the median of the per-pair ratios ``fn / floor``."""
    fn()
    floor()  # warm-up
    t_fn, t_floor, ratios = [], [], []
    for _ in range(repeats):
        a = time.perf_counter()
        floor()
        b = time.perf_counter()
        fn()
        c = time.perf_counter()
        t_floor.append(b - a)
        t_fn.append(c - b)
        ratios.append((c - b) / (b - a))
    return statistics.median(t_fn), statistics.median(t_floor), statistics.median(ratios)


def method_call(method: str, t: torch.Tensor, ratio: float, boxes: np.ndarray) -> Callable[[], Any]:
    if method == "solver":
        from objectir import retarget

        return lambda: retarget(t, ratio, boxes=boxes, method="solver", detector=None)
    img = t  # baselines take tensors too
    from objectir import baselines

    fn = {
        "scale": baselines.scale,
        "crop": baselines.crop,
        "sc": baselines.seam_carve,
        "lqr": baselines.liquid_rescale,
    }[method]
    return lambda: fn(img, ratio=ratio)


def floor_call(t: torch.Tensor, ratio: float) -> Callable[[], Any]:
    size = (t.shape[-2], round(t.shape[-1] * ratio))
    return lambda: F.interpolate(t, size=size, mode="bilinear", align_corners=False, antialias=True)


def _status_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise KeyError(field)


def memory_child(method: str, ratio: float, data: Path) -> None:
    """Print the peak resident-memory growth (KiB) of one call at 4096 x 2731 (in a fresh process).

    Linux: the peak (``VmHWM``) is reset through ``/proc/self/clear_refs`` after the setup, so the
    figure is the call's own peak above the memory resident before it. Elsewhere: the growth of
    ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` (a lower bound when setup peaked higher).
    """
    import gc

    img, boxes, _ = base_image(data)
    t, b = sized(img, boxes, MEMORY_SIZE[1])
    small, sb = sized(img, boxes, 256)
    del img
    with torch.no_grad():
        if method == "floor":
            floor_call(small, ratio)()
            call = floor_call(t, ratio)
        else:
            method_call(method, small, ratio, sb)()
            call = method_call(method, t, ratio, b)
        gc.collect()
        try:
            Path("/proc/self/clear_refs").write_text("5")
            before = _status_kib("VmRSS")
            call()
            peak, how = _status_kib("VmHWM") - before, "VmHWM after clear_refs"
        except OSError:
            before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            call()
            peak, how = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before, "ru_maxrss growth"
    print(
        json.dumps({"method": method, "ratio": ratio, "peak_kib": peak, "rss_before_kib": before, "how": how})
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="256 and 1024 px, 1 repeat, no memory")
    p.add_argument(
        "--repeats", type=int, default=None, help="timed runs per figure (default 5, 3 from 2048 px)"
    )
    p.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    p.add_argument("--data", type=Path, default=DATA)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--md", type=Path, default=None)
    p.add_argument("--no-sc", action="store_true", help="skip seam carving (sc and lqr)")
    p.add_argument("--sc-repeats", type=int, default=1, help="timed runs of sc (default 1: it takes seconds)")
    p.add_argument("--memory-child", nargs=2, metavar=("METHOD", "RATIO"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.memory_child:
        memory_child(args.memory_child[0], float(args.memory_child[1]), args.data)
        return 0
    widths = (256, 1024) if args.quick else WIDTHS
    methods = ["solver", "scale", "crop"]
    if not args.no_sc and available_methods()["sc"] is None:
        methods.append("sc")
    if not args.no_sc:
        from objectir.baselines import lqr_available

        if (why := lqr_available()) is None:
            methods.append("lqr")
        else:
            print(f"lqr skipped: {why}", flush=True)
    print(f"torch.get_num_threads() = {torch.get_num_threads()}", flush=True)
    img, boxes, source = base_image(args.data)
    rows: list[dict[str, Any]] = []
    torch.set_grad_enabled(False)
    for w in widths:
        t, b = sized(img, boxes, w)
        reps = args.repeats or (1 if args.quick else (7 if w <= 1024 else 3))
        for r in RATIOS:
            floors = []
            for m in methods:
                if m in ("sc", "lqr") and w not in SC_WIDTHS:
                    continue
                n = args.sc_repeats if m == "sc" else reps
                sec, floor, ratio = timed_pair(method_call(m, t, r, b), floor_call(t, r), n)
                floors.append(floor)
                rows.append({"method": m, "width": w, "height": t.shape[-2], "ratio": r, "ms": sec * 1e3,
                             "floor_ms": floor * 1e3, "x_floor": ratio, "repeats": n})  # fmt: skip
                print(f"{m:>6} {w:>5} px {r:g}x: {sec * 1e3:9.1f} ms ({ratio:7.1f} x floor)", flush=True)
            rows.append({"method": "floor", "width": w, "height": t.shape[-2], "ratio": r,
                         "ms": statistics.median(floors) * 1e3})  # fmt: skip
    memory: list[dict[str, Any]] = []
    if not args.quick:
        for m in ["floor", *[m for m in methods if m not in ("sc", "lqr")]]:
            for r in RATIOS:
                cmd = [sys.executable, __file__, "--memory-child", m, str(r), "--data", str(args.data)]
                if args.threads:
                    cmd += ["--threads", str(args.threads)]
                out = (
                    subprocess.run(cmd, capture_output=True, text=True, check=True)
                    .stdout.strip()
                    .splitlines()
                )
                rec = json.loads(out[-1])
                memory.append(rec)
                print(f"memory {m:>6} 4096x2731 {r:g}x: peak +{rec['peak_kib'] / 1024:.0f} MiB", flush=True)
    meta = {
        "machine": _machine(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "image": source,
        "command": " ".join(["python benchmarks/speed.py", *(sys.argv[1:] if argv is None else argv)]),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "memory_method": "peak resident memory above the resident memory before one call, in a fresh process "
        "(Linux VmHWM reset through /proc/self/clear_refs)",
    }
    md = markdown(rows, memory, meta, widths, methods)
    print(md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"meta": meta, "times": rows, "memory": memory}, indent=1) + "\n")
    if args.md:
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(md + "\n")
    return 0


def markdown(
    rows: list[dict[str, Any]],
    memory: list[dict[str, Any]],
    meta: dict[str, Any],
    widths: Any,
    methods: list[str],
) -> str:
    head = "| method | ratio | " + " | ".join(f"{w}x{round(w / 1.5)}" for w in widths) + " |"
    out = [
        f"Machine: {meta['machine']}; torch {meta['torch']}, {meta['threads']} thread(s); "
        f"image: {meta['image']}.",
        f"Command: `{meta['command']}`",
        "",
        "Median ms per image, and in parentheses the median ratio to the floor (one antialiased bilinear",
        "`F.interpolate` to the target size, timed alternately with the method in the same run).",
        "",
        head,
        "|" + " --- |" * (len(widths) + 2),
    ]
    for m in ["floor", *methods]:
        for r in RATIOS:
            cells = []
            for w in widths:
                row = next(
                    (x for x in rows if x["method"] == m and x["width"] == w and x["ratio"] == r), None
                )
                if row is None:
                    cells.append("--")
                elif m == "floor":
                    cells.append(f"{row['ms']:.1f}")
                else:
                    cells.append(f"{row['ms']:.0f} ({row['x_floor']:.1f}x)")
            out.append(f"| {m} | {r:g}x | " + " | ".join(cells) + " |")
    if memory:
        out += ["", f"Peak memory at 4096x2731 ({meta['memory_method']}):", "", "| method | 0.5x | 1.5x |",
                "| --- | --- | --- |"]  # fmt: skip
        for m in dict.fromkeys(x["method"] for x in memory):
            peaks = [
                next(x["peak_kib"] for x in memory if x["method"] == m and x["ratio"] == r) for r in RATIOS
            ]
            cells = [f"{k / 1024:.0f} MiB" for k in peaks]
            out.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
