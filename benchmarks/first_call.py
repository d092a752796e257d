"""Time the first call of a fresh process: import, first and second ``retarget()`` per method.

Each method is measured in its own fresh interpreter (a subprocess), so the first call pays
whatever lazy imports and one-time set-up the library triggers; the second call is the steady
state. The script also records whether ``torch._dynamo`` got imported (it costs about a second
on a small CPU and nothing on the default path needs it). Usage:

    python benchmarks/first_call.py [--methods auto,solver,net] [--threads N] [--repeats 3] [--json OUT]

The image is skimage's "coffee" resized to 1024x683 with two hand-placed boxes, so it runs offline.
``--src DIR`` imports objectir from another source tree (e.g. an unpacked older version) to
compare before and after a change in the same environment.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import torch
if {threads}:
    torch.set_num_threads({threads})
import objectir
t1 = time.perf_counter()
import skimage.data
from PIL import Image
img = np.asarray(Image.fromarray(skimage.data.coffee()).resize((1024, 683), Image.BILINEAR))
boxes = np.array([[150.0, 60.0, 800.0, 600.0], [380.0, 90.0, 700.0, 330.0]])
t2 = time.perf_counter()
objectir.retarget(img, 0.5, boxes=boxes, method={method!r})
t3 = time.perf_counter()
objectir.retarget(img, 0.5, boxes=boxes, method={method!r})
t4 = time.perf_counter()
print(json.dumps({{"import_s": t1 - t0, "first_s": t3 - t2, "second_s": t4 - t3,
                  "threads": torch.get_num_threads(), "dynamo": "torch._dynamo" in sys.modules,
                  "objectir": objectir.__file__}}))
"""


def _one(method: str, threads: int, src: str | None) -> dict[str, object]:
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    code = _CHILD.format(method=method, threads=threads)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", default="auto,solver,net")
    p.add_argument("--threads", type=int, default=0, help="torch.set_num_threads (0: torch's default)")
    p.add_argument("--repeats", type=int, default=3, help="fresh processes per method (median reported)")
    p.add_argument("--src", default=None, help="import objectir from this source directory")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    print("| method | torch threads | import | first call | second call | torch._dynamo imported |")
    print("|---|---|---|---|---|---|")
    for method in args.methods.split(","):
        runs = [_one(method, args.threads, args.src) for _ in range(args.repeats)]
        row = {
            "method": method,
            "threads": runs[0]["threads"],
            "import_s": statistics.median(float(r["import_s"]) for r in runs),  # type: ignore[arg-type]
            "first_s": statistics.median(float(r["first_s"]) for r in runs),  # type: ignore[arg-type]
            "second_s": statistics.median(float(r["second_s"]) for r in runs),  # type: ignore[arg-type]
            "dynamo": any(bool(r["dynamo"]) for r in runs),
            "objectir": runs[0]["objectir"],
            "repeats": args.repeats,
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
            "cpus": os.cpu_count(),
        }
        rows.append(row)
        print(
            f"| {method} | {row['threads']} | {row['import_s']:.2f} s | {row['first_s']:.2f} s "
            f"| {row['second_s']:.3f} s | {'yes' if row['dynamo'] else 'no'} |"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
