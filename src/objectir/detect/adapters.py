"""Adapters for detectors users already have: Ultralytics YOLO and torchvision-style models.

Neither adapter downloads anything by itself. ``YOLODetector("path/to/weights.pt")`` loads a local
checkpoint through Ultralytics (``pip install objectir[yolo]``); note that Ultralytics itself fetches
its official weights (``"yolo11n.pt"`` and the like) from the internet when the file is not found
locally, so on an offline machine pass a path to a file you have. A model built from a YAML config
(``"yolo11n.yaml"``) has random weights: useful only to test the plumbing.

Convention:
    Images are ``(B, C, H, W)`` floating tensors in [0, 1]; boxes are ``[x1, y1, x2, y2]`` pixels of the
    input image, returned on its device and in its dtype.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from .._checks import check_image
from ._base import Detections, register_detector

__all__ = ["TorchvisionDetector", "YOLODetector"]


def _to_tensor(x: Any) -> Tensor:
    if isinstance(x, Tensor):
        return x.detach()
    return torch.as_tensor(np.asarray(x))


def _names(names: Any, ids: Tensor) -> list[str]:
    out = []
    for i in ids.tolist():
        k = int(i)
        if isinstance(names, Mapping):
            out.append(str(names.get(k, k)))
        elif isinstance(names, Sequence) and not isinstance(names, str) and 0 <= k < len(names):
            out.append(str(names[k]))
        else:
            out.append(str(k))
    return out


def _rgb3(image: Tensor) -> Tensor:
    """``(B, C, H, W)`` gray/RGB/RGBA -> ``(B, 3, H, W)`` RGB (alpha dropped, gray repeated)."""
    return image[:, :3] if image.shape[1] >= 3 else image[:, :1].expand(-1, 3, -1, -1)


class YOLODetector:
    """Ultralytics YOLO (the paper's detector, YOLO11) as a :class:`~objectir.detect.Detector`.

    Each image goes to the model as an ``(H, W, 3)`` uint8 BGR array (Ultralytics' convention for
    arrays), so Ultralytics letterboxes it and maps the boxes back to the input's pixels itself.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1] (gray, RGB or RGBA); boxes are ``[x1, y1, x2, y2]``
        input pixels; labels are the model's class names.

    Args:
        model: a weights path or name for ``ultralytics.YOLO`` (``.pt``, or ``.yaml`` for an untrained
            model), or an already built model: an ``ultralytics.YOLO`` or any object whose
            ``predict(source, **kwargs)`` (or ``__call__``) returns a list of Ultralytics ``Results``
            (objects with ``.boxes.xyxy``, ``.boxes.conf``, ``.boxes.cls`` and ``.names``).
        conf: confidence threshold.
        iou: non-maximum-suppression IoU threshold.
        classes: keep only these class ids (``None``: all).
        imgsz: inference size (Ultralytics' ``imgsz``).
        device: Ultralytics' ``device`` (``None``: its default).
        max_det: at most this many boxes per image.
        **predict_kwargs: further keyword arguments for ``predict``.

    Raises:
        ImportError: ``model`` is a path or name and ``ultralytics`` is not installed; the message names
            ``pip install objectir[yolo]``.

    Example:
        >>> class Boxes:  # what an Ultralytics ``Results.boxes`` holds
        ...     xyxy = torch.tensor([[4.0, 2.0, 20.0, 14.0]])
        ...     conf = torch.tensor([0.8])
        ...     cls = torch.tensor([15.0])
        >>> class Results:
        ...     boxes, names = Boxes(), {15: "cat"}
        >>> class FakeYOLO:
        ...     def predict(self, source, **kwargs):
        ...         return [Results() for _ in source]
        >>> det = YOLODetector(FakeYOLO())(torch.rand(1, 3, 16, 24))[0]
        >>> det.boxes.tolist(), det.labels
        ([[4.0, 2.0, 20.0, 14.0]], ['cat'])
    """

    name = "yolo"

    def __init__(
        self,
        model: Any,
        *,
        conf: float = 0.25,
        iou: float = 0.7,
        classes: Sequence[int] | None = None,
        imgsz: int | Sequence[int] = 640,
        device: Any = None,
        max_det: int = 300,
        **predict_kwargs: Any,
    ) -> None:
        if isinstance(model, (str, os.PathLike)):
            try:
                from ultralytics import YOLO
            except ImportError as exc:
                raise ImportError(
                    f"YOLODetector({os.fspath(model)!r}) needs Ultralytics, which is not installed: "
                    "pip install objectir[yolo] (or pass boxes= / detector='saliency')"
                ) from exc
            model = YOLO(os.fspath(model))
        if not (hasattr(model, "predict") or callable(model)):
            raise TypeError(
                f"model must be a weights path, an ultralytics.YOLO or an object with predict(), "
                f"got {type(model).__name__}"
            )
        self.model = model
        self.kwargs = dict(conf=conf, iou=iou, classes=classes, imgsz=imgsz, max_det=max_det, verbose=False)
        if device is not None:
            self.kwargs["device"] = device
        self.kwargs.update(predict_kwargs)

    def __repr__(self) -> str:
        return f"YOLODetector({type(self.model).__name__}, conf={self.kwargs['conf']})"

    def __call__(self, image: Tensor) -> list[Detections]:
        """Detect objects in each image of the ``(B, C, H, W)`` batch."""
        image = check_image(image, channels=(1, 3, 4))
        x = (_rgb3(image.detach()).float().clamp(0, 1) * 255).round().to(torch.uint8)
        arrays = [np.ascontiguousarray(a.permute(1, 2, 0).cpu().numpy()[..., ::-1]) for a in x]  # RGB -> BGR
        predict = self.model.predict if hasattr(self.model, "predict") else self.model
        results = list(predict(arrays, **self.kwargs))
        if len(results) != len(arrays):
            raise RuntimeError(f"the YOLO model returned {len(results)} results for {len(arrays)} images")
        return [self._convert(r, image) for r in results]

    @staticmethod
    def _convert(result: Any, like: Tensor) -> Detections:
        b = getattr(result, "boxes", None)
        if b is None:
            return Detections.empty(like.dtype, like.device)
        xyxy = _to_tensor(b.xyxy).reshape(-1, 4).to(dtype=like.dtype, device=like.device)
        conf = _to_tensor(b.conf).reshape(-1).to(dtype=like.dtype, device=like.device)
        cls = _to_tensor(b.cls).reshape(-1)
        return Detections(xyxy, conf, _names(getattr(result, "names", None), cls))


class TorchvisionDetector:
    """Any torchvision-style detection model (Faster R-CNN, RetinaNet, SSD, FCOS, DETR wrappers...).

    The model is called as ``model(list_of_images)`` with ``(3, H, W)`` float tensors in [0, 1] and
    must return one ``{"boxes": (N, 4) xyxy pixels, "scores": (N,), "labels": (N,) int}`` dict per
    image, as torchvision's detection models do in eval mode. The adapter puts the model in eval mode,
    runs it under ``torch.no_grad()`` on the device and in the dtype of its parameters, and returns
    the boxes on the input's device.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1] (gray repeated to RGB, alpha dropped); boxes are
        ``[x1, y1, x2, y2]`` input pixels.

    Args:
        model: the detection model (a ``torch.nn.Module`` or any callable with that interface).
        score_threshold: drop boxes scoring below this.
        categories: class names, a list indexed by label id (e.g. ``weights.meta["categories"]``) or a
            ``{id: name}`` mapping; ``None`` gives the ids as strings.
        classes: keep only these label ids (``None``: all).

    Example:
        >>> class Tiny(torch.nn.Module):
        ...     def forward(self, images):
        ...         return [{"boxes": torch.tensor([[1.0, 2.0, 8.0, 9.0]]), "scores": torch.tensor([0.9]),
        ...                  "labels": torch.tensor([1])} for _ in images]
        >>> det = TorchvisionDetector(Tiny(), categories=["__background__", "person"])
        >>> det(torch.rand(1, 3, 12, 12))[0].labels
        ['person']
    """

    name = "torchvision"

    def __init__(
        self,
        model: Any,
        *,
        score_threshold: float = 0.5,
        categories: Sequence[str] | Mapping[int, str] | None = None,
        classes: Sequence[int] | None = None,
    ) -> None:
        if not callable(model):
            raise TypeError(f"model must be a callable detection model, got {type(model).__name__}")
        if isinstance(model, torch.nn.Module):
            model.eval()
        self.model = model
        self.score_threshold = float(score_threshold)
        self.categories = categories
        self.classes = None if classes is None else {int(c) for c in classes}

    def __repr__(self) -> str:
        return f"TorchvisionDetector({type(self.model).__name__}, score_threshold={self.score_threshold})"

    def __call__(self, image: Tensor) -> list[Detections]:
        """Detect objects in each image of the ``(B, C, H, W)`` batch."""
        image = check_image(image, channels=(1, 3, 4))
        x = _rgb3(image.detach())
        params = (
            next(iter(self.model.parameters()), None) if isinstance(self.model, torch.nn.Module) else None
        )
        if params is not None:
            x = x.to(device=params.device, dtype=params.dtype)
        with torch.no_grad():
            outs = self.model(list(x))
        if len(outs) != image.shape[0]:
            raise RuntimeError(
                f"the detection model returned {len(outs)} results for {image.shape[0]} images"
            )
        dets = []
        for o in outs:
            if not isinstance(o, Mapping) or "boxes" not in o or "scores" not in o:
                raise RuntimeError(
                    "a torchvision-style model must return dicts with 'boxes', 'scores' and 'labels', "
                    f"got {type(o).__name__}"
                )
            boxes, scores, labels = o["boxes"], o["scores"], o.get("labels")
            boxes = _to_tensor(boxes).reshape(-1, 4).to(dtype=image.dtype, device=image.device)
            scores = _to_tensor(scores).reshape(-1).to(dtype=image.dtype, device=image.device)
            ids = _to_tensor(labels).reshape(-1).long().cpu() if labels is not None else None
            keep = scores >= self.score_threshold
            if self.classes is not None and ids is not None:
                keep &= torch.tensor(
                    [int(i) in self.classes for i in ids], dtype=torch.bool, device=keep.device
                )
            names = _names(self.categories, ids) if ids is not None else None
            dets.append(Detections(boxes, scores, names).select(keep))
        return dets


register_detector("yolo", YOLODetector)
register_detector("torchvision", TorchvisionDetector)
