"""Cost of the NaN/inf checks on the default path: ``all_finite`` against ``torch.isfinite(x).all()``.

Every image and tensor that enters or leaves ``retarget()`` is tested for NaN and inf. This script
times the two tests on the default path's outputs at 1024 x 683 (0.5x and 1.5x width, float32,
contiguous and channels-last), with one ``F.interpolate`` of the same tensor as the floor,
medians over ``--repeats`` calls with ``torch.get_num_threads()`` threads (1 unless ``--threads``).

Usage (from the repository root)::

    python benchmarks/checks.py [--repeats 50] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from objectir._checks import all_finite  # noqa: E402


def _median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1000


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    for width in (512, 1536):
        x = torch.rand(1, 3, 683, width)
        for layout, t in (
            ("contiguous", x),
            ("channels-last", x.contiguous(memory_format=torch.channels_last)),
        ):
            exact = _median_ms(lambda t=t: bool(torch.isfinite(t).all()), args.repeats)
            fast = _median_ms(lambda t=t: all_finite(t), args.repeats)
            floor = _median_ms(lambda t=t: F.interpolate(t, scale_factor=0.5, mode="area"), args.repeats)
            print(
                f"(1, 3, 683, {width}) {layout}: isfinite().all() {exact:.2f} ms, all_finite {fast:.2f} ms "
                f"({exact / fast:.0f}x), floor (area resize to half) {floor:.2f} ms"
            )


if __name__ == "__main__":
    main()
