"""Faces from OpenCV's bundled Haar cascades (optional), and a detector that merges detectors.

OpenCV is an optional dependency: ``pip install objectir[opencv]``. The cascades ship inside the
``opencv-python`` / ``opencv-python-headless`` 4.x wheels (``cv2.data.haarcascades``); the 5.x wheels
no longer include them, so install ``"opencv-python-headless<5"``. Nothing is downloaded.

Convention:
    Images are ``(B, C, H, W)`` floating tensors in [0, 1]; boxes are ``[x1, y1, x2, y2]`` pixels.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .._checks import check_image
from ._base import Detections, get_detector, register_detector
from .saliency import SaliencyDetector, box_iou, greedy_nms

__all__ = ["BUNDLED_CASCADES", "CombinedDetector", "FaceDetector"]

_CV2_HINT = (
    'install OpenCV with `pip install objectir[opencv]` (or `pip install "opencv-python-headless<5"`: '
    "the 4.x wheels ship the Haar cascades), or use MTCNN, which needs no OpenCV: "
    "MTCNNFaceDetector, detector='saliency+mtcnn', Retargeter(faces='mtcnn')"
)


BUNDLED_CASCADES = ("lbp_frontalface_improved",)
"""Cascades shipped inside this package (``objectir/data``), usable by name in :class:`FaceDetector`."""


def _bundled_path(name: str) -> Any:
    """The file of a bundled cascade (``lbp_x`` is ``data/lbpcascade_x.xml``)."""
    import importlib.resources

    return importlib.resources.files("objectir").joinpath("data", f"lbpcascade_{name[4:]}.xml")


def _require_cv2() -> Any:
    try:
        import cv2
    except ImportError as exc:
        raise ImportError(f"FaceDetector needs OpenCV, which is not installed: {_CV2_HINT}") from exc
    return cv2


class FaceDetector:
    """Frontal (and optionally profile) faces with OpenCV's bundled Haar cascades.

    Each image is converted to gray, resized so its longer side is ``max_side`` pixels, histogram
    equalised, and scanned with each cascade (``cv2.CascadeClassifier.detectMultiScale``). Boxes
    found by several cascades are merged (the first one wins at IoU above 0.3). Each box is grown
    about its centre by ``expand`` (Haar boxes hug the eyes and mouth; 1.0 keeps them). Scores are 1;
    labels are ``"face"``.

    Cascades come from two places: OpenCV's wheel (its Haar cascades, ``cv2.data.haarcascades``:
    the name without the ``haarcascade_`` prefix, e.g. ``"frontalface_alt2"``) and this package
    (:data:`BUNDLED_CASCADES`: ``"lbp_frontalface_improved"``, the LBP cascade of Puttemans, Ergun
    and Goedemé, 2017, from OpenCV's source tree, which its wheels leave out; it finds close-up and
    slightly turned faces the Haar cascades miss, in a fifth of their time).

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1]; boxes are ``[x1, y1, x2, y2]`` input pixels.

    Args:
        cascades: cascade names: OpenCV's Haar cascades without the ``haarcascade_`` prefix and
            ``.xml`` suffix (``"frontalface_alt2"``, ``"frontalface_default"``, ``"profileface"``)
            or a bundled one (``"lbp_frontalface_improved"``).
        max_side: working resolution of the longer side (smaller is faster and misses small faces).
        scale_factor: ``detectMultiScale``'s pyramid step.
        min_neighbors: ``detectMultiScale``'s vote threshold (higher: fewer false faces).
        min_size: smallest face, as a fraction of the working image's shorter side.
        expand: scale factor applied to each box about its centre (then clipped to the image).

    Raises:
        ImportError: OpenCV is missing or ships no cascades; the message names ``objectir[opencv]``.
        ValueError: an unknown cascade name.

    Example:
        >>> det = FaceDetector()  # doctest: +SKIP
        >>> det(torch.rand(1, 3, 64, 64))[0].labels  # doctest: +SKIP
        []
    """

    name = "faces"

    def __init__(
        self,
        cascades: Sequence[str] = ("frontalface_alt2",),
        max_side: int = 320,
        scale_factor: float = 1.1,
        min_neighbors: int = 5,
        min_size: float = 0.08,
        expand: float = 1.0,
    ) -> None:
        cv2 = _require_cv2()
        root = getattr(getattr(cv2, "data", None), "haarcascades", None)
        if isinstance(cascades, str):
            cascades = (cascades,)
        self._cascades = []
        for c in cascades:
            if c in BUNDLED_CASCADES:
                path = str(_bundled_path(c))
                if not os.path.isfile(path):  # a broken install: never go on without the faces
                    raise FileNotFoundError(
                        f"objectir's bundled cascade {path} is missing; reinstall objectir"
                    )
            else:
                path = os.path.join(root or "", f"haarcascade_{c}.xml")
                if root is None or not os.path.isfile(path):
                    found = (
                        sorted(f[12:-4] for f in os.listdir(root) if f.startswith("haarcascade_"))
                        if root
                        else []
                    )
                    if not found:
                        raise ImportError(
                            f"this OpenCV ({getattr(cv2, '__version__', '?')}) ships no Haar cascades; "
                            f"{_CV2_HINT}"
                        )
                    raise ValueError(
                        f"cascades: unknown cascade {c!r}; available: "
                        f"{', '.join(found + list(BUNDLED_CASCADES))}"
                    )
            clf = cv2.CascadeClassifier(path)
            if clf.empty():  # pragma: no cover - a corrupt install
                raise ImportError(f"OpenCV could not load {path}; reinstall it: {_CV2_HINT}")
            self._cascades.append(clf)
        self._cv2 = cv2
        self.cascades = tuple(cascades)
        self.max_side = int(max_side)
        self.scale_factor = float(scale_factor)
        self.min_neighbors = int(min_neighbors)
        self.min_size = float(min_size)
        self.expand = float(expand)

    def __repr__(self) -> str:
        return f"FaceDetector(cascades={self.cascades!r}, max_side={self.max_side})"

    def __call__(self, image: Tensor) -> list[Detections]:
        """Detect faces in each image of the ``(B, C, H, W)`` batch."""
        cv2 = self._cv2
        image = check_image(image, channels=(1, 3, 4))
        h, w = int(image.shape[-2]), int(image.shape[-1])
        s = min(1.0, self.max_side / max(h, w))
        hs, ws = max(1, round(h * s)), max(1, round(w * s))
        x = image.detach()[:, :3].float().clamp(0, 1)
        # one pass over the pixels (a product and a sum over channels would make two full-size copies)
        weights = x.new_tensor([0.299, 0.587, 0.114]) if x.shape[1] == 3 else x.new_full((1,), 1.0)
        gray = torch.einsum("bchw,c->bhw", x, weights)[:, None]
        if (hs, ws) != (h, w):
            gray = F.interpolate(gray, size=(hs, ws), mode="area")
        gray_u8 = (gray[:, 0] * 255).round().to(torch.uint8).cpu().numpy()
        side = max(8, round(self.min_size * min(hs, ws)))
        out = []
        for g in gray_u8:
            g = cv2.equalizeHist(np.ascontiguousarray(g))
            boxes = np.zeros((0, 4))
            for clf in self._cascades:
                r = clf.detectMultiScale(
                    g, scaleFactor=self.scale_factor, minNeighbors=self.min_neighbors, minSize=(side, side)
                )
                b = np.array([[x0, y0, x0 + bw, y0 + bh] for x0, y0, bw, bh in np.reshape(r, (-1, 4))], float)
                b = b.reshape(-1, 4)
                if len(boxes) and len(b):
                    b = b[box_iou(b, boxes).max(1) <= 0.3]
                boxes = np.concatenate([boxes, b])
            boxes = boxes / np.array([ws / w, hs / h, ws / w, hs / h])
            if self.expand != 1.0 and len(boxes):
                c = (boxes[:, :2] + boxes[:, 2:]) / 2
                half = (boxes[:, 2:] - boxes[:, :2]) / 2 * self.expand
                boxes = np.concatenate([c - half, c + half], 1)
            boxes = np.clip(boxes, 0, [w, h, w, h])
            bt = torch.as_tensor(boxes, dtype=image.dtype, device=image.device).reshape(-1, 4)
            out.append(
                Detections(
                    bt, torch.ones(len(bt), dtype=image.dtype, device=image.device), ["face"] * len(bt)
                )
            )
        return out


class CombinedDetector:
    """Run several detectors and merge their boxes, earlier detectors first.

    A box from a later detector is dropped when it overlaps an already kept box by more than
    ``nms_iou``. Scores are each detector's own; labels are kept where known (``"object"`` fills in
    for detectors without labels, ``None`` if no detector has any).

    Args:
        detectors: anything :func:`~objectir.detect.get_detector` accepts, in priority order.
        nms_iou: overlap above which a later box is a duplicate.
        max_boxes: at most this many boxes per image (in priority order); ``None`` for no limit.

    Example:
        >>> a = lambda im: [[0.0, 0.0, 10.0, 10.0]]
        >>> b = lambda im: [[1.0, 1.0, 10.0, 10.0], [20.0, 20.0, 30.0, 30.0]]
        >>> CombinedDetector([a, b])(torch.rand(1, 3, 32, 32))[0].boxes.tolist()
        [[0.0, 0.0, 10.0, 10.0], [20.0, 20.0, 30.0, 30.0]]
    """

    def __init__(self, detectors: Sequence[Any], nms_iou: float = 0.5, max_boxes: int | None = None) -> None:
        if isinstance(detectors, (str, bytes)) or not isinstance(detectors, Sequence) or not detectors:
            raise ValueError(
                "detectors must be a non-empty sequence of detectors (names, instances or callables)"
            )
        self.detectors = [get_detector(d) for d in detectors]
        self.nms_iou = float(nms_iou)
        self.max_boxes = max_boxes
        self.name = "+".join(str(getattr(d, "name", type(d).__name__)) for d in self.detectors)

    def __repr__(self) -> str:
        return f"CombinedDetector({self.detectors!r})"

    def __call__(self, image: Tensor) -> list[Detections]:
        """Detect with every detector and merge, per image of the ``(B, C, H, W)`` batch."""
        from ._base import _validate

        image = check_image(image, channels=(1, 3, 4))
        size = (int(image.shape[-2]), int(image.shape[-1]))
        runs = []
        for d in self.detectors:
            res: Any = d(image)
            if not isinstance(res, (list, tuple)):
                res = [res]
            runs.append([_validate(r, str(getattr(d, "name", type(d).__name__)), size, image) for r in res])
        any_labels = any(r.labels is not None for run in runs for r in run)
        out = []
        for b in range(image.shape[0]):
            dets = [run[b] for run in runs]  # in priority order
            boxes = np.concatenate([d.boxes.detach().cpu().double().numpy().reshape(-1, 4) for d in dets])
            scores = np.concatenate([d.scores.detach().cpu().double().numpy().reshape(-1) for d in dets])
            labels = [lb for d in dets for lb in (d.labels if d.labels is not None else ["object"] * len(d))]
            keep = greedy_nms(boxes, self.nms_iou, max_keep=self.max_boxes)
            bt = torch.as_tensor(boxes[keep].reshape(-1, 4), dtype=image.dtype, device=image.device)
            st = torch.as_tensor(scores[keep], dtype=image.dtype, device=image.device).reshape(-1)
            out.append(Detections(bt, st, [labels[i] for i in keep] if any_labels else None))
        return out


def _saliency_faces(**kwargs: Any) -> CombinedDetector:
    return CombinedDetector([FaceDetector(**kwargs), SaliencyDetector()])


def _saliency_mtcnn(**kwargs: Any) -> CombinedDetector:
    """MTCNN's faces (with the default method's settings unless given), then the saliency boxes."""
    from .mtcnn import MTCNNFaceDetector

    opts: dict[str, Any] = {"thresholds": (0.7, 0.7, 0.95), "expand": 1.2, **kwargs}
    return CombinedDetector([MTCNNFaceDetector(**opts), SaliencyDetector()])


register_detector("faces", FaceDetector)
register_detector("saliency+faces", _saliency_faces)
register_detector("saliency+mtcnn", _saliency_mtcnn)
