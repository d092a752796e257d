"""Benchmark the mesh warp against the floor of one ``F.grid_sample`` of the same output size.

The paper's reduction case: a 683 x 1024 (h x w) image retargeted to half width, 683 x 512,
with an 8 x 8 mesh. Timed, forward only under ``torch.no_grad()``, median of ``--repeats``
runs after ``--warmup`` runs, all in one process so the floor is measured under the same
load as the rest:

- ``floor: F.grid_sample``: one ``F.grid_sample`` of the image onto a plain 0.5x resize grid;
- ``floor ... own grid``: one ``F.grid_sample`` producing the same output as the warp (its own
  final sampling grid, precomputed). A deformed grid samples the input with less locality than a
  plain resize (about 2-3x slower here), so the targets (deformed warp <= 10x, fast path <= 5x)
  are checked against this floor; both ratios are printed;
- ``warp (deformed target)``: rigid source on the input, deformed target (reduction);
- ``warp (fast path)``: rigid 683 x 512 target, deformed 683 x 1024 source (enlargement
  form, where each output pixel's quad follows from its position);
- ``assign_pixels strips`` / ``assign_pixels raster``: the pixel-to-quad assignment alone.

The deformed mesh is realistic: rigid plus a smooth motion (wider central columns, a gentle
wave across rows), its boundary vertices sliding along the image border only.

Usage::

    python benchmarks/warp.py [--threads N] [--repeats 25] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F

from objectir.mesh import Mesh
from objectir.warp import _sampling_grid, assign_pixels, warp_image

H, W, W_OUT, GRID = 683, 1024, 512, (8, 8)
TARGETS = {"warp (deformed target)": 10.0, "warp (fast path)": 5.0}


def deformed_mesh(h: int, w: int, grid: tuple[int, int] = GRID) -> Mesh:
    """Rigid plus a smooth motion whose boundary vertices stay on the image border."""
    u, v = grid
    rigid = Mesh.rigid(h, w, grid, dtype=torch.float64)
    x = rigid.vertices[..., 0] / w  # in [0, 1]
    y = rigid.vertices[..., 1] / h
    # columns: widen the centre (x -> x + a sin(2 pi x) pulls lines away from the middle),
    # plus a wave that bends the vertical lines along y; both vanish at x = 0 and x = 1
    dx = -0.25 * (w / v) * torch.sin(2 * math.pi * x) + 0.15 * (w / v) * torch.sin(math.pi * x) * torch.sin(
        2 * math.pi * y
    )
    # rows: a gentle wave that vanishes at y = 0 and y = 1
    dy = 0.15 * (h / u) * torch.sin(math.pi * y) * torch.sin(2 * math.pi * x)
    mesh = rigid.deform(torch.stack([dx, dy], dim=-1))
    if bool(mesh.folded().any()):
        raise RuntimeError("benchmark mesh is folded")
    return mesh.to(torch.float32)


def timeit(fn: Callable[[], object], repeats: int, warmup: int) -> float:
    """Median wall time of ``fn()`` in milliseconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    parser.add_argument("--repeats", type=int, default=25, help="timed runs per case (>= 20)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed runs per case first")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--machine", default="", help="a description of the machine, for the record")
    args = parser.parse_args(argv)
    if args.repeats < 20:
        parser.error("--repeats must be >= 20")
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    image = torch.rand(1, 3, H, W)
    rigid_in = Mesh.rigid(H, W, GRID)
    target = deformed_mesh(H, W_OUT)  # deformed on the output (reduction)
    rigid_out = Mesh.rigid(H, W_OUT, GRID)
    source = deformed_mesh(H, W)  # deformed on the input (fast path)
    # the floor: any grid of the output size; this one is a plain 0.5x resize
    theta = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    grid = F.affine_grid(theta, [1, 3, H, W_OUT], align_corners=False)

    # "one F.grid_sample producing the same output": the warp's own final sampling grid,
    # precomputed, so the ratio is the warp's overhead over the sampling it must do
    grid_red = _sampling_grid(rigid_in, target)[0]
    grid_fast = _sampling_grid(source, rigid_out)[0]
    cases: dict[str, Callable[[], object]] = {
        "floor: F.grid_sample": lambda: F.grid_sample(
            image, grid, mode="bilinear", padding_mode="border", align_corners=False
        ),
        "floor: F.grid_sample on the reduction warp's own grid": lambda: F.grid_sample(
            image, grid_red, mode="bilinear", padding_mode="border", align_corners=False
        ),
        "floor: F.grid_sample on the fast path's own grid": lambda: F.grid_sample(
            image, grid_fast, mode="bilinear", padding_mode="border", align_corners=False
        ),
        "warp (deformed target)": lambda: warp_image(image, rigid_in, target),
        "warp (fast path)": lambda: warp_image(image, source, rigid_out),
        "assign_pixels strips": lambda: assign_pixels(target, method="strips"),
        "assign_pixels raster": lambda: assign_pixels(target, method="raster"),
    }
    results: dict[str, float] = {}
    with torch.no_grad():
        assert torch.equal(assign_pixels(target, method="strips"), assign_pixels(target, method="raster"))
        for name, fn in cases.items():
            results[name] = timeit(fn, args.repeats, args.warmup)
    floor = results["floor: F.grid_sample"]

    print(
        f"{H}x{W} -> {H}x{W_OUT} (h x w), grid {GRID[0]}x{GRID[1]}, float32, CPU, forward only; "
        f"torch {torch.__version__}, torch.get_num_threads() = {torch.get_num_threads()}, "
        f"median of {args.repeats} runs after {args.warmup} warm-up"
        + (f"; machine: {args.machine}" if args.machine else "")
    )
    print()
    own = {
        "warp (deformed target)": results["floor: F.grid_sample on the reduction warp's own grid"],
        "warp (fast path)": results["floor: F.grid_sample on the fast path's own grid"],
    }
    print("| case | time (ms) | / resize floor | / same-output floor | target (same-output floor) |")
    print("|---|---:|---:|---:|---|")
    for name, ms in results.items():
        target_txt = (
            f"<= {TARGETS[name]:g}x: {'met' if ms / own[name] <= TARGETS[name] else 'MISSED'}"
            if name in TARGETS
            else ""
        )
        same = f"{ms / own[name]:.2f}x" if name in own else ""
        print(f"| {name} | {ms:.2f} | {ms / floor:.2f}x | {same} | {target_txt} |")

    record: dict[str, object] = {
        "size_in": [H, W],
        "size_out": [H, W_OUT],
        "grid": list(GRID),
        "dtype": "float32",
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "platform": platform.platform(),
        "processor": platform.processor(),
        "machine": args.machine,
        "repeats": args.repeats,
        "warmup": args.warmup,
        "ms": results,
        "ratio_to_floor": {k: v / floor for k, v in results.items()},
        "ratio_to_same_output_floor": {k: results[k] / v for k, v in own.items()},
        "targets": TARGETS,
    }
    if args.json is not None:
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    return record


if __name__ == "__main__":
    main()
