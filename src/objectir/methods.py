"""The registry of retargeting methods and comparison baselines: one entry per method.

Every ``method=`` that :func:`objectir.retarget`, :class:`objectir.Retargeter`, the command line
(``objectir retarget --method``) and the evaluation harness (``objectir eval``) accept is a
:class:`Method` registered here; so is every comparison baseline of ``objectir eval``. Adding a
method is one module with its planner plus one :func:`register_method` call (see "Adding a
method" in ``docs/retargeting.md``).

A planner is ``plan(retargeter, job) -> (source, target, info)``: full-resolution meshes on the
input and the output (pixels of each) for the :class:`PlanJob` ``job``, and a dict of details
(``info["method"]`` names what ran). The job carries the working-resolution copies that most
planners need (computed on first use).

Example:
    >>> get_method("solver").label
    'Object-IR solver'
    >>> "axis" in method_names() and "crop" in baseline_names()
    True
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch.nn.functional as F
from torch import Tensor

if TYPE_CHECKING:
    from .mesh import Mesh
    from .retarget import Retargeter

__all__ = [
    "Method",
    "PlanJob",
    "baseline_names",
    "get_baseline",
    "get_method",
    "method_names",
    "methods_table",
    "register_baseline",
    "register_method",
    "resolve_method",
]

Planner = Callable[["Retargeter", "PlanJob"], "tuple[Mesh, Mesh, dict[str, Any]]"]


@dataclass(frozen=True)
class Method:
    """One retargeting method or comparison baseline.

    Attributes:
        name: the ``method=`` string.
        label: its name in evaluation reports (run on the annotated boxes).
        summary: one line for the command line's help and the docs' table.
        detect_label: the report name of its ``NAME+det`` variant (run on its own detection),
            ``None`` where it has none (baselines).
        plan: the planner (retargeting methods): ``plan(retargeter, job) -> (source, target, info)``.
        run: the function (baselines): ``run(image, ratio=(height_ratio, width_ratio))`` returning
            a :class:`objectir.baselines.BaselineResult`.
        needs_boxes: whether it protects object boxes; ``False``: with the default detector it
            finds its own objects (no boxes are detected for it).
        uses_boxes: whether it reads boxes at all (``False``: no detector runs for it).
        learned: whether it runs a trained network.
        resolve: for an alias (``"auto"``): ``resolve(retargeter)`` names the method it runs.
        available: ``available() -> None`` when it can run here, else the reason it cannot
            (``None``: always available).
    """

    name: str
    label: str
    summary: str
    detect_label: str | None = None
    plan: Planner | None = None
    run: Callable[..., Any] | None = None
    needs_boxes: bool = True
    uses_boxes: bool = True
    learned: bool = False
    resolve: Callable[[Retargeter], str] | None = None
    available: Callable[[], str | None] | None = None


_METHODS: dict[str, Method] = {}
_BASELINES: dict[str, Method] = {}


def _register(table: dict[str, Method], method: Method, replace: bool, what: str) -> Method:
    if not isinstance(method, Method):
        raise TypeError(f"{what} must be an objectir.methods.Method, got {type(method).__name__}")
    if method.name in table and not replace:
        raise ValueError(f"{what} {method.name!r} is already registered; pass replace=True to replace it")
    table[method.name] = method
    return method


def register_method(method: Method, *, replace: bool = False) -> Method:
    """Register a retargeting method (it needs ``plan`` or ``resolve``); returns it.

    Raises:
        ValueError: the name is taken (and ``replace`` is false), or neither ``plan`` nor
            ``resolve`` is given.
    """
    if isinstance(method, Method) and method.plan is None and method.resolve is None:
        raise ValueError(f"method {method.name!r} needs a planner (plan=) or an alias (resolve=)")
    return _register(_METHODS, method, replace, "method")


def register_baseline(method: Method, *, replace: bool = False) -> Method:
    """Register a comparison baseline of ``objectir eval`` (it needs ``run``); returns it."""
    if isinstance(method, Method) and method.run is None:
        raise ValueError(f"baseline {method.name!r} needs a function (run=)")
    return _register(_BASELINES, method, replace, "baseline")


@functools.cache
def _builtins() -> None:
    """Import the modules that register the built-in methods and baselines."""
    from . import baselines, retarget  # noqa: F401


def method_names() -> tuple[str, ...]:
    """The registered retargeting methods, in registration order."""
    _builtins()
    return tuple(_METHODS)


def baseline_names() -> tuple[str, ...]:
    """The registered comparison baselines, in registration order."""
    _builtins()
    return tuple(_BASELINES)


def get_method(name: str) -> Method:
    """The registered retargeting method ``name``.

    Raises:
        ValueError: no such method (the message lists them).
    """
    from ._checks import check_choice

    return _METHODS[check_choice(name, method_names(), "method")]


def get_baseline(name: str) -> Method:
    """The registered baseline ``name`` (raises ``ValueError`` naming them for another)."""
    from ._checks import check_choice

    return _BASELINES[check_choice(name, baseline_names(), "baseline")]


def resolve_method(name: str, retargeter: Retargeter) -> Method:
    """The method that ``name`` runs on ``retargeter`` (an alias such as ``"auto"`` resolved)."""
    method = get_method(name)
    seen = {method.name}
    while method.resolve is not None:
        method = get_method(method.resolve(retargeter))
        if method.name in seen:
            raise ValueError(f"method {name!r} resolves in a cycle through {sorted(seen)}")
        seen.add(method.name)
    return method


def _work_size(in_size: tuple[int, int], work_area: int) -> tuple[int, int]:
    h, w = in_size
    f = min(1.0, math.sqrt(work_area / (h * w)))
    return max(2, round(h * f)), max(2, round(w * f))


class PlanJob:
    """What a planner plans for: the input, the output size, the boxes, and their working copies.

    Convention:
        ``image`` ``(B, C, H, W)``; ``size`` ``(h', w')``; ``boxes`` one ``(N_i, 4)`` tensor per item,
        input pixels; ``importance`` ``(B, 1, H, W)`` or ``None``. The working resolution keeps the
        aspect at about ``work_area`` pixels; ``small``, ``work_boxes`` and ``imp_small`` are the
        image, boxes and importance there, ``work_out_size`` the output size there.

    Attributes:
        method: the name the caller asked for (before an alias is resolved), for messages.
    """

    def __init__(
        self,
        image: Tensor,
        size: tuple[int, int],
        boxes: list[Tensor],
        importance: Tensor | None,
        work_area: int,
        method: str,
    ) -> None:
        self.image, self.size, self.boxes = image, size, boxes
        self.importance, self.method = importance, method
        h, w = self.in_size = (image.shape[-2], image.shape[-1])
        h2, w2 = size
        hw, ww = self.work_size = _work_size((h, w), work_area)
        self.work_out_size = (max(1, round(h2 * hw / h)), max(1, round(w2 * ww / w)))
        #: details a planner adds to (and returns)
        self.info: dict[str, Any] = {"work_size": self.work_size, "work_out_size": self.work_out_size}

    @functools.cached_property
    def small(self) -> Tensor:
        """The image at working resolution (bilinear, antialiased)."""
        return F.interpolate(self.image, self.work_size, mode="bilinear", align_corners=False, antialias=True)

    @functools.cached_property
    def work_boxes(self) -> list[Tensor]:
        """The boxes in working-input pixels, in the image's dtype."""
        (h, w), (hw, ww), dt = self.in_size, self.work_size, self.image.dtype
        fx, fy = ww / w, hw / h
        return [bx.to(dt) * bx.new_tensor([fx, fy, fx, fy]).to(dt) for bx in self.boxes]

    @functools.cached_property
    def imp_small(self) -> Tensor | None:
        """The importance map at working resolution, or ``None``."""
        if self.importance is None:
            return None
        return F.interpolate(
            self.importance.to(self.image.dtype),
            self.work_size,
            mode="bilinear",
            align_corners=False,
            antialias=True,
        )


def methods_table() -> str:
    """The Markdown table of the registered methods (``docs/retargeting.md`` holds it; a test checks)."""
    rows = ["| `method=` | what it runs | needs boxes | learned |", "| --- | --- | --- | --- |"]
    for name in method_names():
        m = _METHODS[name]
        boxes, learned = (
            ("alias", "alias")
            if m.resolve
            else (
                "yes"
                if m.needs_boxes
                else "no (finds its own objects)"
                if m.uses_boxes
                else "no (reads none)",
                "yes" if m.learned else "no (reads none)",
            )
        )
        rows.append(f"| `{name}` | {m.summary} | {boxes} | {learned} |")
    return "\n".join(rows)
