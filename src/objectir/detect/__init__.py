"""Object detection for retargeting: the detector protocol, a registry, filtering and detectors.

Retargeting protects the boxes of the important objects from distortion. When the caller gives no
boxes, a detector finds them: by default :class:`SaliencyDetector`, which needs no downloaded
weights. Real detectors plug in through :class:`YOLODetector` (Ultralytics, ``pip install
objectir[yolo]``), :class:`TorchvisionDetector` (any torchvision-style detection model) or any callable
returning boxes; :class:`FaceDetector` adds OpenCV's bundled face cascades (``pip install
objectir[opencv]``) and :class:`MTCNNFaceDetector` the MTCNN face detector (weights bundled, pure
torch).

Convention:
    Images are ``(B, C, H, W)`` floating tensors in [0, 1]. Boxes are ``[x1, y1, x2, y2]`` in
    continuous pixel coordinates of the input image (an ``(h, w)`` image spans ``[0, w] x [0, h]``;
    a box over pixels 0..9 is ``[0, 0, 10, 10]``).

Example:
    >>> import torch
    >>> img = torch.full((1, 3, 90, 120), 0.1)
    >>> img[:, :, 30:70, 40:90] = 0.9
    >>> [b.shape for b in detect_boxes(img)]
    [torch.Size([1, 4])]
"""

from __future__ import annotations

from ._base import (
    Detections,
    Detector,
    available_detectors,
    detect_boxes,
    filter_boxes,
    get_detector,
    register_detector,
    run_detector,
)
from .adapters import TorchvisionDetector, YOLODetector
from .faces import BUNDLED_CASCADES, CombinedDetector, FaceDetector
from .mtcnn import MTCNNFaceDetector
from .saliency import SALIENCY_METHODS, SaliencyDetector, box_iou, importance_map, saliency_map

__all__ = [
    "BUNDLED_CASCADES",
    "SALIENCY_METHODS",
    "CombinedDetector",
    "Detections",
    "Detector",
    "FaceDetector",
    "MTCNNFaceDetector",
    "SaliencyDetector",
    "TorchvisionDetector",
    "YOLODetector",
    "available_detectors",
    "box_iou",
    "detect_boxes",
    "filter_boxes",
    "get_detector",
    "importance_map",
    "register_detector",
    "run_detector",
    "saliency_map",
]
