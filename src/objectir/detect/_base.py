"""The detector protocol, its output type, the registry and the paper's box filtering.

Convention:
    Images are ``(B, C, H, W)`` floating tensors in [0, 1] (``C`` is 1, 3 or 4; a fourth, alpha
    channel is ignored). Boxes are ``[x1, y1, x2, y2]`` in continuous pixel coordinates of the input
    image: an ``(h, w)`` image spans ``[0, w] x [0, h]`` and a box over pixels 0..9 is
    ``[0, 0, 10, 10]`` (see ``docs/conventions.md``).
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import math
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from torch import Tensor

from .._checks import ShapeError, check_image, check_shape, check_tensor

__all__ = [
    "Detections",
    "Detector",
    "available_detectors",
    "detect_boxes",
    "filter_boxes",
    "get_detector",
    "register_detector",
]


@dataclass(frozen=True)
class Detections:
    """The objects found in one image.

    Convention:
        ``boxes`` are ``[x1, y1, x2, y2]`` pixels of the input image (continuous coordinates, ``x2``
        and ``y2`` exclusive): an ``(h, w)`` image spans ``[0, w] x [0, h]``.

    Args:
        boxes: ``(N, 4)`` floating tensor.
        scores: ``(N,)`` confidence of each box (higher is more confident; the scale is the
            detector's own).
        labels: ``N`` class names, or ``None`` where the detector does not know them.

    Raises:
        ShapeError: ``boxes`` is not ``(N, 4)``, ``scores`` not ``(N,)`` or ``labels`` of another length.
        TypeError: ``boxes`` or ``scores`` is not a tensor.

    Example:
        >>> det = Detections(torch.tensor([[0.0, 0.0, 10.0, 10.0]]), torch.tensor([0.9]), ["cat"])
        >>> len(det), det.labels
        (1, ['cat'])
        >>> len(Detections.empty())
        0
    """

    boxes: Tensor
    scores: Tensor
    labels: list[str] | None = None

    def __post_init__(self) -> None:
        check_tensor(self.boxes, "Detections.boxes")
        check_tensor(self.scores, "Detections.scores")
        check_shape(self.boxes, "Detections.boxes", (None, 4), "boxes are [x1, y1, x2, y2] rows")
        n = self.boxes.shape[0]
        if tuple(self.scores.shape) != (n,):
            raise ShapeError(
                f"Detections.scores must have shape ({n},) to match boxes, got {tuple(self.scores.shape)}"
            )
        if self.labels is not None and len(self.labels) != n:
            raise ShapeError(
                f"Detections.labels must have {n} entries to match boxes, got {len(self.labels)}"
            )

    def __len__(self) -> int:
        return int(self.boxes.shape[0])

    @classmethod
    def empty(
        cls, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None
    ) -> Detections:
        """No objects: ``(0, 4)`` boxes and ``(0,)`` scores."""
        return cls(torch.zeros(0, 4, dtype=dtype, device=device), torch.zeros(0, dtype=dtype, device=device))

    def select(self, keep: Tensor) -> Detections:
        """The detections where the boolean ``(N,)`` mask (or index tensor) ``keep`` selects them."""
        idx = keep.nonzero().flatten() if keep.dtype == torch.bool else keep
        labels = None if self.labels is None else [self.labels[int(i)] for i in idx]
        return Detections(self.boxes[idx], self.scores[idx], labels)


@runtime_checkable
class Detector(Protocol):
    """Anything that finds objects: a batch of images in, one :class:`Detections` per image out.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1]; the returned list has ``B`` entries whose boxes
        are ``[x1, y1, x2, y2]`` pixels of that image.

    Example:
        >>> class Centre:
        ...     def __call__(self, image):
        ...         h, w = image.shape[-2:]
        ...         box = torch.tensor([[w / 4, h / 4, 3 * w / 4, 3 * h / 4]])
        ...         return [Detections(box, torch.ones(1)) for _ in range(image.shape[0])]
        >>> isinstance(Centre(), Detector)
        True
    """

    def __call__(self, image: Tensor) -> list[Detections]: ...


# --------------------------------------------------------------------------------------------------
# Registry

_REGISTRY: dict[str, Callable[..., Detector]] = {}


def register_detector(
    name: str, factory: Callable[..., Detector] | None = None, *, overwrite: bool = False
) -> Any:
    """Register ``factory`` (a class or a function returning a :class:`Detector`) under ``name``.

    Works as a call or as a decorator. :func:`get_detector` calls the factory with the keyword
    arguments it receives, so a factory that needs an argument (a weights path) asks for it there.

    Args:
        name: the name users pass as ``detector=``; lower case, no ``":"``.
        factory: callable returning a detector; omitted when used as a decorator.
        overwrite: replace an existing entry instead of raising.

    Returns:
        ``factory`` (so it can decorate), or the decorator when ``factory`` is omitted.

    Raises:
        ValueError: ``name`` is taken (pass ``overwrite=True``) or malformed.

    Example:
        >>> @register_detector("nothing-doctest", overwrite=True)
        ... class Nothing:
        ...     def __call__(self, image):
        ...         return [Detections.empty() for _ in image]
        >>> "nothing-doctest" in available_detectors()
        True
    """
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"name must be a non-empty string without ':', got {name!r}")

    def deco(f: Callable[..., Detector]) -> Callable[..., Detector]:
        if not callable(f):
            raise TypeError(f"factory must be callable (a class or function), got {type(f).__name__}")
        if name in _REGISTRY and not overwrite and _REGISTRY[name] is not f:
            raise ValueError(
                f"a detector named {name!r} is already registered; pass overwrite=True to replace it"
            )
        _REGISTRY[name] = f
        return f

    return deco if factory is None else deco(factory)


def available_detectors() -> list[str]:
    """The registered detector names, sorted.

    Example:
        >>> {"default", "saliency"} <= set(available_detectors())
        True
    """
    return sorted(_REGISTRY)


class _CallableDetector:
    """Wrap a plain function ``f(image) -> boxes`` into a :class:`Detector`.

    ``f`` is called once per image with a ``(1, C, H, W)`` tensor and may return an ``(N, 4)`` tensor
    or ndarray of boxes, a :class:`Detections`, or a one-element list of either.
    """

    def __init__(self, fn: Callable[[Tensor], Any], name: str | None = None) -> None:
        self.fn = fn
        self.name: str = name or str(getattr(fn, "__name__", type(fn).__name__))

    def __call__(self, image: Tensor) -> list[Detections]:
        out = []
        for b in range(image.shape[0]):
            res = self.fn(image[b : b + 1])
            if isinstance(res, (list, tuple)) and len(res) == 1 and _is_one_result(res[0]):
                res = res[0]
            out.append(_as_detections(res, self.name, like=image))
        return out

    def __repr__(self) -> str:
        return f"_CallableDetector({self.name})"


def _is_one_result(x: Any) -> bool:
    """True when ``x`` is one image's result (not one box row of a nested list)."""
    return isinstance(x, Detections) or (isinstance(x, (Tensor, np.ndarray)) and x.ndim == 2)


def _as_detections(res: Any, name: str, like: Tensor) -> Detections:
    """Coerce a detector's output for one image (boxes or Detections) into Detections."""
    if isinstance(res, Detections):
        return res
    try:
        boxes = torch.as_tensor(np.asarray(res, dtype=np.float64) if not isinstance(res, Tensor) else res)
    except (TypeError, ValueError):
        raise RuntimeError(
            f"detector {name!r} returned {type(res).__name__}; it must return (N, 4) boxes "
            "(Tensor or ndarray), a Detections or a list of them"
        ) from None
    if boxes.ndim == 1 and boxes.numel() == 0:
        boxes = boxes.reshape(0, 4)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise RuntimeError(f"detector {name!r} returned boxes of shape {tuple(boxes.shape)}; expected (N, 4)")
    boxes = boxes.to(dtype=like.dtype, device=like.device)
    return Detections(boxes, torch.ones(boxes.shape[0], dtype=like.dtype, device=like.device))


def get_detector(spec: Any = None, **kwargs: Any) -> Detector:
    """Resolve ``spec`` into a detector.

    Args:
        spec: ``None`` or ``"default"`` (the built-in default), a registered name
            (:func:`available_detectors`), ``"name:argument"`` (the argument goes to the factory as its
            first positional argument, e.g. ``"yolo:yolo11n.pt"``), an object satisfying
            :class:`Detector` (any object with a ``__call__`` method: it is called with the whole
            batch), or a plain function ``f(image) -> boxes`` (a function, lambda, method or
            ``functools.partial``: it is called once per image with a ``(1, C, H, W)`` tensor and
            returns ``(N, 4)`` boxes as a tensor, ndarray or nested list, a :class:`Detections`, or a
            one-element list of those).
        **kwargs: passed to the factory of a registered name.

    Returns:
        A :class:`Detector`.

    Raises:
        ValueError: an unknown name (the message lists the available ones), or a name whose
            factory needs an argument given without one (``"yolo"`` instead of ``"yolo:PATH"``).
        TypeError: ``spec`` is neither a string nor callable.
        ImportError: the detector needs an optional dependency; the message names the pip extra.

    Example:
        >>> det = get_detector(lambda image: [[2.0, 2.0, 6.0, 6.0]])
        >>> det(torch.rand(2, 3, 8, 8))[1].boxes
        tensor([[2., 2., 6., 6.]])
        >>> get_detector("no-such-detector")
        Traceback (most recent call last):
        ...
        ValueError: unknown detector 'no-such-detector'; available: ...
    """
    if spec is None:
        spec = "default"
    if isinstance(spec, str):
        name, _, arg = spec.partition(":")
        key = name.strip().lower()
        if key not in _REGISTRY:
            raise ValueError(
                f"unknown detector {spec!r}; available: {', '.join(available_detectors())} "
                "(or pass a Detector instance or a callable returning boxes)"
            )
        args = (arg,) if arg else ()
        factory = _REGISTRY[key]
        if not args and _needs_argument(factory, kwargs):
            raise ValueError(
                f"detector {spec!r} needs an argument: write it as '{key}:PATH' (for example "
                f"'yolo:yolo11n.pt' for a YOLO weights file), or pass a Detector instance"
            )
        det = factory(*args, **kwargs)
        if not hasattr(det, "name"):
            with contextlib.suppress(AttributeError):  # slotted objects keep their type name
                det.name = key  # type: ignore[attr-defined]
        return det
    if kwargs:
        raise TypeError(f"keyword arguments {sorted(kwargs)} only apply when spec is a registered name")
    if callable(spec) and not isinstance(spec, type):
        if _is_plain_function(spec):
            return _CallableDetector(spec)
        return spec  # type: ignore[no-any-return]
    raise TypeError(
        f"detector must be a registered name ({', '.join(available_detectors())}), a Detector or a "
        f"callable returning boxes, got {type(spec).__name__}"
    )


def _needs_argument(factory: Callable[..., Any], kwargs: dict[str, Any]) -> bool:
    """Whether ``factory(**kwargs)`` lacks a required positional argument (``"name:ARG"``)."""
    try:
        params = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):  # no signature (some builtins): let the call decide
        return False
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return any(
        p.kind in positional and p.default is inspect.Parameter.empty and p.name not in kwargs for p in params
    )


def _is_plain_function(obj: Any) -> bool:
    """Functions, lambdas, methods and partials are wrapped; objects with ``__call__`` are Detectors."""
    return isinstance(
        obj, (types.FunctionType, types.BuiltinFunctionType, types.MethodType, functools.partial)
    )


def _detector_name(det: Any) -> str:
    name = getattr(det, "name", None)
    if isinstance(name, str):
        return name
    return getattr(det, "__name__", type(det).__name__)


# --------------------------------------------------------------------------------------------------
# Filtering


def filter_boxes(
    boxes: Tensor | Detections,
    image_size: Sequence[int],
    max_area: float | None = 0.5,
    min_area: float | None = 0.01,
    *,
    max_boxes: int | None = None,
) -> Any:
    """Keep the boxes the warp can usefully protect: the paper's filtering (Section 4.1).

    The paper trains on COCO images whose boxes all cover at most half of the image, and its official
    code also drops tiny boxes. A box over most of the image protects nothing (the warp would have to
    scale everything uniformly), and a tiny one only constrains a cell or two. So this drops boxes
    whose area is more than ``max_area`` of the image, less than ``min_area`` of it, or zero; then,
    when ``max_boxes`` is given, keeps the highest scoring ones (for plain boxes, the order given).

    Convention:
        ``boxes`` are ``[x1, y1, x2, y2]`` pixels of an image of size ``image_size = (h, w)``;
        areas are fractions of ``h * w``.

    Args:
        boxes: ``(N, 4)`` tensor, or a :class:`Detections` (then scores and labels follow the boxes).
        image_size: ``(h, w)`` of the image the boxes live on.
        max_area: drop boxes covering more than this fraction of the image; ``None`` keeps them all.
        min_area: drop boxes covering less than this fraction; ``None`` keeps them (zero-area boxes
            are always dropped).
        max_boxes: keep at most this many (highest score first); ``None`` for no limit.

    Returns:
        The kept boxes, of the same type as ``boxes`` (an ``(M, 4)`` tensor or a :class:`Detections`).

    Raises:
        ShapeError: ``boxes`` is not ``(N, 4)``.
        ValueError: ``image_size`` is not two positive ints, or the area bounds are not in [0, 1].

    Example:
        >>> boxes = torch.tensor([[0.0, 0.0, 100.0, 80.0], [10.0, 10.0, 40.0, 40.0], [0.0, 0.0, 2.0, 2.0]])
        >>> filter_boxes(boxes, (100, 100))  # drops the 80% box and the 0.04% box
        tensor([[10., 10., 40., 40.]])
    """
    from .._checks import check_size

    h, w = check_size(image_size, "image_size")
    for value, argname in ((max_area, "max_area"), (min_area, "min_area")):
        if value is not None and not (
            isinstance(value, (int, float)) and 0 <= value <= 1 and math.isfinite(value)
        ):
            raise ValueError(
                f"{argname} must be a fraction of the image area in [0, 1] or None, got {value!r}"
            )
    if max_boxes is not None and (not isinstance(max_boxes, int) or max_boxes < 0):
        raise ValueError(f"max_boxes must be an int >= 0 or None, got {max_boxes!r}")
    det = boxes if isinstance(boxes, Detections) else None
    b = det.boxes if det is not None else check_tensor(boxes, "boxes")
    check_shape(b, "boxes", (None, 4), "boxes are [x1, y1, x2, y2] rows")
    bw = (b[:, 2] - b[:, 0]).clamp_min(0)
    bh = (b[:, 3] - b[:, 1]).clamp_min(0)
    frac = bw * bh / float(h * w)
    keep = frac > 0
    if max_area is not None:
        keep &= frac <= max_area
    if min_area is not None:
        keep &= frac >= min_area
    idx = keep.nonzero().flatten()
    if max_boxes is not None and idx.numel() > max_boxes:
        if det is not None:
            order = torch.argsort(det.scores[idx], descending=True, stable=True)
            idx = idx[order[:max_boxes]].sort().values
        else:
            idx = idx[:max_boxes]
    if det is not None:
        return det.select(idx)
    return b[idx]


# --------------------------------------------------------------------------------------------------
# Running a detector safely


def _validate(det: Any, name: str, size: tuple[int, int], like: Tensor) -> Detections:
    """Check one image's detections (shape, finite, corner order) and clip them to the image."""
    det = _as_detections(det, name, like)
    boxes = det.boxes.to(dtype=like.dtype, device=like.device)
    if not bool(torch.isfinite(boxes).all()):
        raise RuntimeError(f"detector {name!r} returned boxes with NaN or inf: {boxes.tolist()}")
    if bool((boxes[:, 2] < boxes[:, 0]).any() or (boxes[:, 3] < boxes[:, 1]).any()):
        raise RuntimeError(
            f"detector {name!r} returned boxes with x2 < x1 or y2 < y1; boxes must be [x1, y1, x2, y2] "
            "(convert [x, y, w, h] with torch.cat([b[:, :2], b[:, :2] + b[:, 2:]], 1))"
        )
    h, w = size
    lo = boxes.new_zeros(4)
    hi = boxes.new_tensor([w, h, w, h])
    boxes = torch.maximum(torch.minimum(boxes, hi), lo)
    scores = det.scores.to(dtype=like.dtype, device=like.device)
    return Detections(boxes, scores, det.labels)


def run_detector(image: Tensor, detector: Any = "default") -> list[Detections]:
    """Run ``detector`` on ``image`` with the checks and error messages of :func:`detect_boxes`.

    Returns one validated, clipped (but unfiltered) :class:`Detections` per image.

    Example:
        >>> run_detector(torch.rand(1, 3, 8, 8), lambda im: [[-2.0, 1.0, 5.0, 20.0]])[0].boxes
        tensor([[0., 1., 5., 8.]])
    """
    image = check_image(image, channels=(1, 3, 4))
    det = get_detector(detector)
    name = detector if isinstance(detector, str) else _detector_name(det)
    try:
        with torch.no_grad():
            out = det(image)
    except ImportError:
        raise
    except Exception as exc:
        raise RuntimeError(
            f"detector {name!r} failed on an image of shape {tuple(image.shape)}: "
            f"{type(exc).__name__}: {exc}. "
            "Pass boxes= explicitly, or choose another detector= "
            f"({', '.join(available_detectors())}, a Detector or a callable)"
        ) from exc
    if isinstance(out, (Detections, Tensor, np.ndarray)) or not isinstance(out, (list, tuple)):
        if image.shape[0] == 1:
            out = [out]
        else:
            raise RuntimeError(
                f"detector {name!r} returned {type(out).__name__} for a batch of {image.shape[0]} images; "
                "a Detector returns a list with one Detections per image"
            )
    if len(out) != image.shape[0]:
        raise RuntimeError(
            f"detector {name!r} returned {len(out)} results for a batch of {image.shape[0]} images; "
            "a Detector returns one Detections per image"
        )
    size = (int(image.shape[-2]), int(image.shape[-1]))
    return [_validate(d, name, size, image) for d in out]


def detect_boxes(
    image: Tensor,
    detector: Any = "default",
    *,
    filter: bool = True,
    max_area: float | None = 0.5,
    min_area: float | None = 0.01,
    max_boxes: int | None = None,
) -> list[Tensor]:
    """Find the object boxes that retargeting should protect, one ``(N, 4)`` tensor per image.

    Runs ``detector``, checks its output (shape, finite values, corner order), clips the boxes to the
    image and, with ``filter=True``, applies :func:`filter_boxes` (the paper's filtering). An image in
    which nothing is found gives an empty ``(0, 4)`` tensor: retargeting then proceeds without boxes.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1]; boxes are ``[x1, y1, x2, y2]`` pixels of it, on
        its device and in its dtype.

    Args:
        image: ``(B, C, H, W)`` images (gray, RGB or RGBA; alpha is ignored by the built-in detectors).
        detector: anything :func:`get_detector` accepts (a name, a :class:`Detector`, a callable).
        filter: apply :func:`filter_boxes` with the bounds below.
        max_area: largest kept box as a fraction of the image area (the paper: 0.5).
        min_area: smallest kept box as a fraction of the image area.
        max_boxes: keep at most this many boxes per image (highest score first).

    Returns:
        A list of ``B`` tensors of shape ``(N_b, 4)``.

    Raises:
        ShapeError: ``image`` is not ``(B, C, H, W)`` with 1, 3 or 4 channels.
        TypeError: ``image`` is not a floating tensor.
        ValueError: ``detector`` is an unknown name.
        ImportError: the detector needs an optional dependency (the message names the pip extra).
        RuntimeError: the detector raised or returned malformed boxes; the message names it and suggests
            passing ``boxes=`` or another ``detector=``.

    Example:
        >>> img = torch.zeros(1, 3, 64, 96)
        >>> img[:, :, 20:40, 30:60] = 1.0  # a bright rectangle on black
        >>> detect_boxes(img, lambda im: [[30.0, 20.0, 60.0, 40.0], [0.0, 0.0, 96.0, 64.0]])
        [tensor([[30., 20., 60., 40.]])]
        >>> detect_boxes(torch.full((1, 3, 64, 64), 0.5))  # nothing to find
        [tensor([], size=(0, 4))]
    """
    dets = run_detector(image, detector)
    size = (int(image.shape[-2]), int(image.shape[-1]))
    out = []
    for d in dets:
        if filter:
            d = filter_boxes(d, size, max_area, min_area, max_boxes=max_boxes)
        elif max_boxes is not None:
            d = filter_boxes(d, size, None, None, max_boxes=max_boxes)
        out.append(d.boxes)
    return out
