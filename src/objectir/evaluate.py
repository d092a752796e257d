"""The evaluation harness, kept importable under its first name: see :mod:`objectir.evaluation`.

``objectir.evaluate`` re-exports the public names of :mod:`objectir.evaluation` (``evaluate``,
``run_method``, ``load_dataset``, ...); new code imports from :mod:`objectir.evaluation`.
"""

from __future__ import annotations

from .evaluation import *  # noqa: F403
from .evaluation import __all__ as __all__
from .evaluation.report import _machine as _machine  # benchmarks/speed.py
