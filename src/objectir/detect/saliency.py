"""Weight-free saliency maps and the default detector built on them.

The default saliency is MBD+-style (Zhang, Sclaroff, Lin, Shen, Price and Mech, "Minimum Barrier
Salient Object Detection at 80 FPS", ICCV 2015): the minimum barrier distance of every pixel to the
image border in CIE Lab (how much the colour must rise and fall along the easiest path out), plus the
image-boundary contrast cue of the same paper (Mahalanobis colour distance to each of the four border
strips, summing the four but dropping the largest, so an object that touches one side is not taken
for background). Objects are then proposed by hierarchical grouping of a Felzenszwalb segmentation
(selective search) and ranked by the saliency they hold above the image mean.

Convention:
    Images are ``(B, C, H, W)`` floating tensors in [0, 1] with 1 (gray), 3 (RGB) or 4 (RGBA, alpha
    ignored) channels. Boxes are ``[x1, y1, x2, y2]`` pixels of the input image.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage as ndi  # type: ignore[import-untyped]
from torch import Tensor

from .._checks import check_choice, check_image
from ._base import Detections, register_detector
from ._proposals import selective_search, threshold_components

__all__ = ["SALIENCY_METHODS", "SaliencyDetector", "box_iou", "importance_map", "saliency_map"]

#: The saliency models :func:`saliency_map` offers (``"mbd+bc"`` is the default).
SALIENCY_METHODS = ("mbd+bc", "mbd", "border", "ft", "sr")


# --------------------------------------------------------------------------------------------------
# Preprocessing


def _working_size(h: int, w: int, size: int) -> tuple[int, int]:
    s = size / max(h, w)
    return max(1, round(h * s)), max(1, round(w * s))


def _small_rgb(image: Tensor, size: int) -> np.ndarray:
    """``(B, C, H, W)`` -> ``(B, h, w, 3)`` float64 RGB whose longer side is ``size`` pixels."""
    h, w = image.shape[-2:]
    hs, ws = _working_size(int(h), int(w), size)
    x = image.detach()[:, :3] if image.shape[1] >= 3 else image.detach()[:, :1].expand(-1, 3, -1, -1)
    x = x.float().clamp(0, 1)
    if (hs, ws) != (h, w):
        mode = "area" if hs <= h and ws <= w else "bilinear"
        x = F.interpolate(
            x, size=(hs, ws), mode=mode, **({"align_corners": False} if mode == "bilinear" else {})
        )
    return x.permute(0, 2, 3, 1).cpu().numpy().astype(np.float64)


def _lab(rgb: np.ndarray, blur: float = 0.7) -> np.ndarray:
    from skimage.color import rgb2lab

    if blur:
        rgb = ndi.gaussian_filter(rgb, (blur, blur, 0))
    return np.asarray(rgb2lab(np.clip(rgb, 0, 1)), dtype=np.float64)


def _normalize(s: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Scale ``s`` to [0, 1]; a map whose range is at most ``floor`` (noise) becomes zeros."""
    s = s - s.min()
    top = s.max()
    return s / top if top > floor else np.zeros_like(s)


# --------------------------------------------------------------------------------------------------
# Saliency models (each ``(h, w, 3)`` -> ``(h, w)`` in [0, 1])


def _mbd(lab: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Minimum barrier distance to the border, summed over the Lab channels (raster-scan approximation).

    Each pass sweeps rows (then columns) in one direction and relaxes every pixel through its
    neighbour in the previous row (column), all channels and columns at once; ``iterations`` rounds of
    the four sweeps approximate the exact distance (Zhang et al. use three; two suffice at this size).
    """
    x = np.ascontiguousarray(lab.transpose(2, 0, 1))
    c, h, w = x.shape
    dist = np.full((c, h, w), np.inf)
    hi = x.copy()
    lo = x.copy()
    dist[:, 0, :] = dist[:, -1, :] = dist[:, :, 0] = dist[:, :, -1] = 0.0
    # the column sweeps are row sweeps of the transposed views
    views = ((x, dist, hi, lo), tuple(a.transpose(0, 2, 1) for a in (x, dist, hi, lo)))
    for _ in range(iterations):
        for xs, ds, his, los in views:
            n = xs.shape[1]
            u = np.empty_like(xs[:, 0])
            low = np.empty_like(u)
            d = np.empty_like(u)
            better = np.empty(u.shape, bool)
            for order, step in ((range(1, n), -1), (range(n - 2, -1, -1), 1)):
                for i in order:
                    xi = xs[:, i]
                    np.maximum(his[:, i + step], xi, out=u)
                    np.minimum(los[:, i + step], xi, out=low)
                    np.subtract(u, low, out=d)
                    np.less(d, ds[:, i], out=better)
                    np.copyto(ds[:, i], d, where=better)
                    np.copyto(his[:, i], u, where=better)
                    np.copyto(los[:, i], low, where=better)
    dist[~np.isfinite(dist)] = 0.0
    return _normalize(dist.sum(0), floor=1.0)  # under one Lab unit of barrier: no object


def _border_contrast(lab: np.ndarray, width: float = 0.1) -> np.ndarray:
    """MBD+'s image-boundary contrast: Mahalanobis distance to each border strip, all but the largest."""
    h, w, _ = lab.shape
    rh = max(1, round(width * h))
    rw = max(1, round(width * w))
    strips = (lab[:rh], lab[-rh:], lab[:, :rw], lab[:, -rw:])
    flat = lab.reshape(-1, 3)
    maps = []
    for strip in strips:
        s = strip.reshape(-1, 3)
        mean = s.mean(0)
        cov = np.cov(s.T) if len(s) > 1 else np.zeros((3, 3))
        inv = np.linalg.inv(np.atleast_2d(cov) + np.eye(3) * 0.1)
        z = flat - mean
        maps.append(_normalize(np.sqrt(np.maximum(((z @ inv) * z).sum(1), 0)).reshape(h, w), floor=0.5))
    stack = np.stack(maps)
    return _normalize(stack.sum(0) - stack.max(0))


def _frequency_tuned(lab: np.ndarray) -> np.ndarray:
    """Achanta et al. (CVPR 2009): distance of the blurred Lab image to its mean colour."""
    blurred = ndi.gaussian_filter(lab, (1.0, 1.0, 0))
    return _normalize(((blurred - lab.reshape(-1, 3).mean(0)) ** 2).sum(2), floor=1.0)


def _spectral_residual(rgb: np.ndarray) -> np.ndarray:
    """Hou and Zhang (CVPR 2007): the log-spectrum's residual, back to the image at 64 px."""
    h, w = rgb.shape[:2]
    gray = torch.from_numpy(rgb.mean(2))[None, None]
    hs, ws = _working_size(h, w, 64)
    g = F.interpolate(gray, size=(hs, ws), mode="area")[0, 0].numpy()
    f = np.fft.fft2(g)
    log_amp = np.log(np.abs(f) + 1e-8)
    residual = log_amp - ndi.uniform_filter(log_amp, 3, mode="nearest")
    s = np.abs(np.fft.ifft2(np.exp(residual + 1j * np.angle(f)))) ** 2
    s = ndi.gaussian_filter(s, 2.5)
    up = F.interpolate(torch.from_numpy(s)[None, None], size=(h, w), mode="bilinear", align_corners=False)
    return _normalize(up[0, 0].numpy())


def _saliency_np(rgb: np.ndarray, method: str) -> np.ndarray:
    if min(rgb.shape[:2]) < 3 or float(np.ptp(rgb)) < 2 / 255:  # too small, or no contrast at all
        return np.zeros(rgb.shape[:2])
    if method == "sr":
        return _spectral_residual(rgb)
    lab = _lab(rgb)
    if method == "ft":
        return _frequency_tuned(lab)
    if method == "border":
        return _border_contrast(lab)
    if method == "mbd":
        return _mbd(lab)
    return _normalize(_mbd(lab) + _border_contrast(lab))


def saliency_map(image: Tensor, method: str = "mbd+bc", size: int = 160) -> Tensor:
    """Saliency of each image at working resolution (longer side ``size``), in [0, 1].

    Methods: ``"mbd+bc"`` (default: minimum barrier distance plus boundary contrast, Zhang et al.
    2015), ``"mbd"`` (minimum barrier distance alone), ``"border"`` (boundary contrast alone), ``"ft"``
    (frequency-tuned, Achanta et al. 2009), ``"sr"`` (spectral residual, Hou and Zhang 2007). Each map
    is scaled so its maximum is 1; a flat image gives zeros.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1] (gray, RGB or RGBA; alpha is ignored).

    Args:
        image: ``(B, C, H, W)`` images.
        method: one of :data:`SALIENCY_METHODS`.
        size: working resolution of the longer side, in pixels.

    Returns:
        ``(B, 1, h, w)`` float32 tensor on ``image``'s device, ``max(h, w) == size``.

    Raises:
        ShapeError: ``image`` is not ``(B, C, H, W)`` with 1, 3 or 4 channels.
        ValueError: unknown ``method``.

    Example:
        >>> img = torch.zeros(1, 3, 60, 90)
        >>> img[:, 0, 20:40, 30:60] = 1.0  # a red square on black
        >>> s = saliency_map(img, size=45)
        >>> s.shape, bool(s[0, 0, 15, 22] > 0.9), bool(s[0, 0, 2, 2] < 0.1)
        (torch.Size([1, 1, 30, 45]), True, True)
    """
    image = check_image(image, channels=(1, 3, 4))
    check_choice(method, SALIENCY_METHODS, "method")
    if not isinstance(size, int) or size < 8:
        raise ValueError(f"size must be an int >= 8 (pixels of the longer side), got {size!r}")
    rgb = _small_rgb(image, size)
    maps = np.stack([_saliency_np(x, method) for x in rgb])[:, None]
    return torch.from_numpy(maps.astype(np.float32)).to(image.device)


def importance_map(image: Tensor, method: str = "mbd+bc", size: int = 160) -> Tensor:
    """Soft importance of every pixel: the default saliency, upsampled to the image, in [0, 1].

    Suitable as a per-pixel weight (for instance of a distortion loss). It is the map the default
    detector's boxes come from, computed at working resolution and resized bilinearly.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1]; the result lives on its device, in its dtype.

    Args:
        image: ``(B, C, H, W)`` images (gray, RGB or RGBA).
        method: see :func:`saliency_map`.
        size: working resolution of the longer side.

    Returns:
        ``(B, 1, H, W)`` tensor in [0, 1] (all zeros for a flat image).

    Example:
        >>> img = torch.zeros(2, 3, 48, 64)
        >>> img[:, :, 16:32, 24:40] = 1.0
        >>> m = importance_map(img)
        >>> m.shape, bool(m[0, 0, 24, 32] > m[0, 0, 2, 2])
        (torch.Size([2, 1, 48, 64]), True)
    """
    s = saliency_map(image, method, size)
    h, w = image.shape[-2:]
    if s.shape[-2:] != (h, w):
        s = F.interpolate(s, size=(int(h), int(w)), mode="bilinear", align_corners=False)
    return s.clamp(0, 1).to(image.dtype)


# --------------------------------------------------------------------------------------------------
# Boxes from saliency


def box_iou(a: Any, b: Any) -> np.ndarray:
    """Pairwise intersection over union of ``(N, 4)`` and ``(M, 4)`` ``[x1, y1, x2, y2]`` boxes: ``(N, M)``.

    Example:
        >>> box_iou([[0, 0, 2, 2]], [[1, 0, 3, 2], [0, 0, 2, 2]]).round(3).tolist()
        [[0.333, 1.0]]
    """
    a, b = (np.asarray(x) for x in (a, b))
    a, b = (x.reshape(-1, 4) if x.dtype.kind == "f" else x.astype(np.float64).reshape(-1, 4) for x in (a, b))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    aa = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    bb = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    out: np.ndarray = inter / np.maximum(aa[:, None] + bb[None, :] - inter, 1e-12)
    return out


def greedy_nms(
    boxes: Any,
    threshold: float,
    order: Any = None,
    *,
    by_min: bool = False,
    max_keep: int | None = None,
) -> np.ndarray:
    """Greedy non-maximum suppression: the indices of the boxes kept, in ``order``.

    Each box, in ``order`` (default: as given; pass ``np.argsort(-scores, kind="stable")`` for
    best first), is kept unless it overlaps a box kept before it by more than ``threshold``:
    intersection over union, or with ``by_min`` intersection over the smaller box's area. At
    most ``max_keep`` boxes are kept. Memory is linear in the number of boxes.

    Example:
        >>> greedy_nms([[0, 0, 2, 2], [0, 0, 2, 1], [5, 5, 6, 6]], 0.4).tolist()
        [0, 2]
        >>> greedy_nms([[0, 0, 2, 2], [0, 0, 2, 1], [5, 5, 6, 6]], 0.4, [1, 0, 2]).tolist()
        [1, 2]
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    rest = np.arange(len(b)) if order is None else np.asarray(order, dtype=np.int64).reshape(-1)
    area = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    keep: list[int] = []
    while rest.size and (max_keep is None or len(keep) < max_keep):
        i, rest = int(rest[0]), rest[1:]
        keep.append(i)
        iw = np.clip(np.minimum(b[i, 2], b[rest, 2]) - np.maximum(b[i, 0], b[rest, 0]), 0, None)
        ih = np.clip(np.minimum(b[i, 3], b[rest, 3]) - np.maximum(b[i, 1], b[rest, 1]), 0, None)
        inter = iw * ih
        den = np.minimum(area[i], area[rest]) if by_min else area[i] + area[rest] - inter
        rest = rest[inter / np.maximum(den, 1e-12) <= threshold]
    return np.asarray(keep, dtype=np.int64)


def _select(
    boxes: np.ndarray,
    scores: np.ndarray,
    max_boxes: int,
    nms_iou: float,
    min_rel: float,
    min_score: float = 0.0,
) -> np.ndarray:
    """Greedy non-maximum suppression, best first, of the boxes scoring above ``min_score`` and at
    least ``min_rel`` times the best score."""
    order = np.argsort(-scores, kind="stable")
    if not order.size or scores[order[0]] <= max(min_score, 0.0):
        return np.zeros(0, dtype=np.int64)
    floor = max(min_score, 0.0)
    strong = order[(scores[order] > floor) & (scores[order] >= min_rel * scores[order[0]])]
    return greedy_nms(boxes, nms_iou, strong, max_keep=max_boxes)


class SaliencyDetector:
    """The default detector: weight-free saliency, object proposals, a few boxes on the main subjects.

    1. The image is resized so its longer side is ``size`` pixels (area averaging), converted to CIE
       Lab, and its saliency computed (``method``, see :func:`saliency_map`; default MBD+ style).
    2. Proposals: every region of a selective-search hierarchy over a Felzenszwalb segmentation
       (``proposals="selective"``), or the connected components of the saliency map thresholded at
       several levels (``proposals="threshold"``).
    3. Each proposal is scored by the saliency its region holds above the image's mean saliency,
       as a fraction of the image's total saliency (``sum(S - mean(S))`` over the region, a number
       in [0, 1]); proposals outside ``[min_area, max_area]`` of the image are dropped (so that the
       boxes survive :func:`~objectir.detect.filter_boxes`).
    4. Greedy non-maximum suppression keeps at most ``max_boxes`` boxes, best first, skipping boxes
       overlapping a kept one by more than ``nms_iou`` and stopping below ``min_relative_score``
       times the best score or below ``min_score``.

    An image with no contrast (flat, or smaller than 3 pixels) gives no boxes. Deterministic; CPU
    only (inputs on another device are copied to the CPU for the computation, the boxes come back on
    the input's device and in its dtype). Labels are ``None``.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1] (gray, RGB or RGBA; alpha ignored); boxes are
        ``[x1, y1, x2, y2]`` pixels of the input image.

    Args:
        method: saliency model, one of :data:`SALIENCY_METHODS`.
        size: working resolution of the longer side, in pixels.
        proposals: ``"selective"`` or ``"threshold"``.
        max_boxes: at most this many boxes per image.
        nms_iou: overlap above which a lower-scoring box is dropped.
        min_relative_score: drop boxes scoring below this fraction of the best box.
        min_score: drop boxes scoring at most this (the fraction of the image's saliency the region
            holds above the mean).
        min_area: smallest proposal kept, as a fraction of the image area.
        max_area: largest proposal kept, as a fraction of the image area (the paper's 0.5).
        segment_scale: Felzenszwalb ``scale`` of the initial segmentation at working resolution.

    Example:
        >>> img = torch.full((1, 3, 120, 160), 0.2)
        >>> img[:, 0, 30:90, 40:100] = 0.9  # a red square on grey
        >>> det = SaliencyDetector()(img)[0]
        >>> [round(v) for v in det.boxes[0].tolist()]
        [40, 30, 100, 90]
    """

    name = "saliency"

    def __init__(
        self,
        method: str = "mbd+bc",
        size: int = 160,
        proposals: str = "selective",
        max_boxes: int = 5,
        nms_iou: float = 0.4,
        min_relative_score: float = 0.15,
        min_score: float = 0.02,
        min_area: float = 0.01,
        max_area: float = 0.5,
        segment_scale: float = 100.0,
    ) -> None:
        self.method = check_choice(method, SALIENCY_METHODS, "method")
        if not isinstance(size, int) or size < 8:
            raise ValueError(f"size must be an int >= 8, got {size!r}")
        check_choice(proposals, ("selective", "threshold"), "proposals")
        if not isinstance(max_boxes, int) or max_boxes < 0:
            raise ValueError(f"max_boxes must be an int >= 0, got {max_boxes!r}")
        for v, n in (
            (nms_iou, "nms_iou"),
            (min_relative_score, "min_relative_score"),
            (min_score, "min_score"),
            (min_area, "min_area"),
            (max_area, "max_area"),
        ):
            if not 0 <= float(v) <= 1:
                raise ValueError(f"{n} must be in [0, 1], got {v!r}")
        self.size = size
        self.proposals = proposals
        self.max_boxes = max_boxes
        self.nms_iou = float(nms_iou)
        self.min_relative_score = float(min_relative_score)
        self.min_score = float(min_score)
        self.min_area = float(min_area)
        self.max_area = float(max_area)
        self.segment_scale = float(segment_scale)

    def __repr__(self) -> str:
        return (
            f"SaliencyDetector(method={self.method!r}, size={self.size}, proposals={self.proposals!r}, "
            f"max_boxes={self.max_boxes})"
        )

    def _one(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = rgb.shape[:2]
        sal = _saliency_np(rgb, self.method)
        total = float(sal.sum())
        if total <= 1e-9 or self.max_boxes == 0 or min(h, w) < 3:
            return np.zeros((0, 4)), np.zeros(0)
        if self.proposals == "selective":
            boxes, sizes, sums = selective_search(rgb, sal, scale=self.segment_scale)
        else:
            boxes, sizes, sums = threshold_components(sal)
        if len(boxes) == 0:
            return np.zeros((0, 4)), np.zeros(0)
        frac = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]) / (h * w)
        ok = (frac >= self.min_area) & (frac <= self.max_area)
        boxes, sizes, sums = boxes[ok], sizes[ok], sums[ok]
        scores = (sums - sal.mean() * sizes) / total
        keep = _select(boxes, scores, self.max_boxes, self.nms_iou, self.min_relative_score, self.min_score)
        return boxes[keep], scores[keep]

    def __call__(self, image: Tensor) -> list[Detections]:
        """Detect salient objects in each image of the ``(B, C, H, W)`` batch."""
        image = check_image(image, channels=(1, 3, 4))
        h, w = int(image.shape[-2]), int(image.shape[-1])
        rgb = _small_rgb(image, self.size)
        hs, ws = rgb.shape[1:3]
        scale = np.array([w / ws, h / hs, w / ws, h / hs])
        out = []
        for x in rgb:
            boxes, scores = self._one(x)
            bt = torch.as_tensor(boxes * scale, dtype=image.dtype, device=image.device).reshape(-1, 4)
            st = torch.as_tensor(scores, dtype=image.dtype, device=image.device).reshape(-1)
            out.append(Detections(bt, st, None))
        return out


def _default(**kwargs: Any) -> SaliencyDetector:
    return SaliencyDetector(**kwargs)


register_detector("saliency", SaliencyDetector)
register_detector("default", _default)
