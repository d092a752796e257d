"""Time ``retarget()`` on an idle machine and while other processes keep the CPU cores busy.

With torch's default intra-op threads (one per core), a busy core stalls every parallel
region of a call (each waits for its slowest thread), so a pipeline of many small tensor
operations can slow down many times over. This script measures that for three thread
policies, interleaved run by run so that all three see the same background:

- ``default``: ``objectir.retarget(...)`` as shipped: detection and the mesh work at working
  resolution on ``Retargeter(solver_threads=1)``, the full-resolution conversion, antialiasing
  and warp on ``warp_threads=1``;
- ``mesh-1``: ``Retargeter(warp_threads=None)``: only the working-resolution work on one thread,
  the full-resolution work on torch's setting;
- ``unpinned``: ``Retargeter(solver_threads=None, warp_threads=None)``: everything on torch's
  setting (what the network path did before objectir pinned threads).

First with nothing else started, then with ``--busy`` busy processes (a torch loop with default
threads, like another test suite or training job, or a pure-Python spin). Usage:

    python benchmarks/under_load.py [--methods auto,net,solver] [--detect] [--busy 1] [--load torch|spin]
                                    [--runs 15] [--json OUT]

The image is skimage's "coffee" resized to 1024x683 with two hand-placed boxes (offline);
``--detect`` lets the default detector find the objects instead (``boxes=None``). Other jobs on
the machine add their own load to both phases: compare the policies within a phase.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import statistics
import time
from typing import Any


def _spin(stop: float) -> None:  # pragma: no cover - runs in a child process
    x = 0
    while time.time() < stop:
        x += 1


def _torch_job(stop: float) -> None:  # pragma: no cover - runs in a child process
    """Another torch program with default threads: small convolutions in a loop, like a test suite."""
    import torch

    x = torch.rand(1, 8, 64, 64)
    w = torch.rand(8, 8, 3, 3)
    while time.time() < stop:
        torch.nn.functional.conv2d(x, w, padding=1).sum()


def _loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on every platform
        return None


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", default="auto,net,solver")
    p.add_argument("--detect", action="store_true", help="boxes=None: the default detector finds them")
    p.add_argument("--busy", type=int, default=1, help="busy processes during the loaded runs")
    p.add_argument(
        "--load",
        choices=("torch", "spin"),
        default="torch",
        help="what the busy processes run: a torch loop with default threads, or a pure-Python spin",
    )
    p.add_argument("--runs", type=int, default=15)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    import numpy as np
    import skimage.data
    import torch
    from PIL import Image

    import objectir

    img = np.asarray(Image.fromarray(skimage.data.coffee()).resize((1024, 683), Image.BILINEAR))
    boxes = None if args.detect else np.array([[150.0, 60.0, 800.0, 600.0], [380.0, 90.0, 700.0, 330.0]])
    threads = torch.get_num_threads()
    retargeters = {
        "default": None,
        "mesh-1": objectir.Retargeter(warp_threads=None),
        "unpinned": objectir.Retargeter(solver_threads=None, warp_threads=None),
    }

    def call(policy: str, method: str) -> float:
        t0 = time.perf_counter()
        objectir.retarget(img, 0.5, boxes=boxes, method=method, retargeter=retargeters[policy])
        return time.perf_counter() - t0

    policies = tuple(retargeters)

    def phase(method: str) -> tuple[dict[str, float], float | None]:
        for pol in policies:
            call(pol, method)  # warm-up
        times: dict[str, list[float]] = {pol: [] for pol in policies}
        for _ in range(args.runs):
            for pol in policies:
                times[pol].append(call(pol, method))
        return {pol: statistics.median(ts) for pol, ts in times.items()}, _loadavg()

    rows: list[dict[str, Any]] = []
    print(
        f"| method | torch threads | policy | idle (load avg) | {args.busy} busy {args.load} process(es) "
        "(load avg) | slowdown |"
    )
    print("|---|---|---|---|---|---|")
    for method in args.methods.split(","):
        quiet, quiet_load = phase(method)
        ctx = mp.get_context("spawn")
        target = _torch_job if args.load == "torch" else _spin
        procs = [ctx.Process(target=target, args=(time.time() + 3600,)) for _ in range(args.busy)]
        for pr in procs:
            pr.start()
        time.sleep(2.0)  # let the busy processes start (a torch import takes about a second)
        try:
            loaded, loaded_load = phase(method)
        finally:
            for pr in procs:
                pr.terminate()
                pr.join()
        assert torch.get_num_threads() == threads, "retarget() changed the caller's torch threads"
        for pol in policies:
            row = {
                "method": method,
                "detect": args.detect,
                "policy": pol,
                "threads": threads,
                "busy": args.busy,
                "load": args.load,
                "runs": args.runs,
                "idle_s": quiet[pol],
                "loaded_s": loaded[pol],
                "slowdown": loaded[pol] / quiet[pol],
                "loadavg_idle": quiet_load,
                "loadavg_loaded": loaded_load,
                "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
                "cpus": os.cpu_count(),
            }
            rows.append(row)
            print(
                f"| {method} | {threads} | {pol} | {quiet[pol] * 1e3:.0f} ms ({quiet_load}) "
                f"| {loaded[pol] * 1e3:.0f} ms ({loaded_load}) | {loaded[pol] / quiet[pol]:.1f}x |"
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
