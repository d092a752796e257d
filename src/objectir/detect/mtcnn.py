"""Faces from MTCNN (Zhang et al. 2016), a three-stage cascade of small CNNs, with bundled weights.

MTCNN scans an image pyramid with a fully convolutional proposal network (P-Net, 12 x 12
windows), refines the surviving windows with R-Net (24 x 24 crops) and scores them with O-Net
(48 x 48 crops), each stage regressing the box and non-maximum suppression merging overlaps. It
finds turned and tilted faces that frontal Haar and LBP cascades miss, in about the time of one
cascade at the 256 px working size (``benchmarks/faces.py``). Pure torch: no OpenCV needed.

The weights (2 MB, ``objectir/data/mtcnn.pt``) are those of the ``facenet-pytorch`` 2.6.0 wheel
(MIT), converted there from David Sandberg's ``facenet`` (MIT), which converted the original
authors' release; ``objectir/data/README.md`` gives the provenance.

Convention:
    Images are ``(B, C, H, W)`` floating tensors in [0, 1]; boxes are ``[x1, y1, x2, y2]`` pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from importlib import resources

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .._checks import check_image
from ._base import Detections, register_detector
from .saliency import greedy_nms

__all__ = ["MTCNNFaceDetector"]

_WEIGHTS = "mtcnn.pt"


class _PNet(nn.Module):
    """Proposal network: 12 x 12 windows, stride 2; (box offsets, face probability) per window."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1, self.prelu1 = nn.Conv2d(3, 10, 3), nn.PReLU(10)
        self.conv2, self.prelu2 = nn.Conv2d(10, 16, 3), nn.PReLU(16)
        self.conv3, self.prelu3 = nn.Conv2d(16, 32, 3), nn.PReLU(32)
        self.conv4_1, self.conv4_2 = nn.Conv2d(32, 2, 1), nn.Conv2d(32, 4, 1)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        x = x.contiguous(memory_format=torch.channels_last)  # about 3x faster pooling on CPU
        x = F.max_pool2d(self.prelu1(self.conv1(x)), 2, 2, ceil_mode=True)
        x = self.prelu3(self.conv3(self.prelu2(self.conv2(x))))
        return self.conv4_2(x), F.softmax(self.conv4_1(x), 1)[:, 1]


class _RNet(nn.Module):
    """Refinement network on 24 x 24 crops."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1, self.prelu1 = nn.Conv2d(3, 28, 3), nn.PReLU(28)
        self.conv2, self.prelu2 = nn.Conv2d(28, 48, 3), nn.PReLU(48)
        self.conv3, self.prelu3 = nn.Conv2d(48, 64, 2), nn.PReLU(64)
        self.dense4, self.prelu4 = nn.Linear(576, 128), nn.PReLU(128)
        self.dense5_1, self.dense5_2 = nn.Linear(128, 2), nn.Linear(128, 4)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        x = x.contiguous(memory_format=torch.channels_last)  # about 3x faster pooling on CPU
        x = F.max_pool2d(self.prelu1(self.conv1(x)), 3, 2, ceil_mode=True)
        x = F.max_pool2d(self.prelu2(self.conv2(x)), 3, 2, ceil_mode=True)
        # the dense layer was trained on (x, y, channel)-ordered features (the converted weights)
        x = self.prelu4(self.dense4(self.prelu3(self.conv3(x)).permute(0, 3, 2, 1).flatten(1)))
        return self.dense5_2(x), F.softmax(self.dense5_1(x), 1)[:, 1]


class _ONet(nn.Module):
    """Output network on 48 x 48 crops (its five landmarks are not used)."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1, self.prelu1 = nn.Conv2d(3, 32, 3), nn.PReLU(32)
        self.conv2, self.prelu2 = nn.Conv2d(32, 64, 3), nn.PReLU(64)
        self.conv3, self.prelu3 = nn.Conv2d(64, 64, 3), nn.PReLU(64)
        self.conv4, self.prelu4 = nn.Conv2d(64, 128, 2), nn.PReLU(128)
        self.dense5, self.prelu5 = nn.Linear(1152, 256), nn.PReLU(256)
        self.dense6_1, self.dense6_2, self.dense6_3 = nn.Linear(256, 2), nn.Linear(256, 4), nn.Linear(256, 10)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        x = x.contiguous(memory_format=torch.channels_last)  # about 3x faster pooling on CPU
        x = F.max_pool2d(self.prelu1(self.conv1(x)), 3, 2, ceil_mode=True)
        x = F.max_pool2d(self.prelu2(self.conv2(x)), 3, 2, ceil_mode=True)
        x = F.max_pool2d(self.prelu3(self.conv3(x)), 2, 2, ceil_mode=True)
        x = self.prelu5(self.dense5(self.prelu4(self.conv4(x)).permute(0, 3, 2, 1).flatten(1)))
        return self.dense6_2(x), F.softmax(self.dense6_1(x), 1)[:, 1]


@lru_cache(maxsize=1)
def _networks() -> tuple[_PNet, _RNet, _ONet]:
    """The three networks with the bundled weights (loaded once per process)."""
    ref = resources.files("objectir") / "data" / _WEIGHTS
    if not ref.is_file():  # a broken install: never go on without the faces
        raise FileNotFoundError(f"objectir's bundled MTCNN weights {ref} are missing; reinstall objectir")
    with resources.as_file(ref) as path:
        state = torch.load(path, map_location="cpu", weights_only=True)
    nets = (_PNet(), _RNet(), _ONet())
    for key, net in zip(("pnet", "rnet", "onet"), nets, strict=True):
        net.load_state_dict(state[key])
        net.eval().requires_grad_(False)
    return nets


def _nms(boxes: np.ndarray, scores: np.ndarray, threshold: float, by_min: bool = False) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, best first (overlap over the union, or over
    the smaller box with ``by_min``)."""
    return greedy_nms(boxes, threshold, np.argsort(-scores, kind="stable"), by_min=by_min)


def _square(b: Tensor) -> Tensor:
    """Each box grown to a square about its centre (its longer side)."""
    c = (b[:, :2] + b[:, 2:]) / 2
    half = (b[:, 2:] - b[:, :2]).amax(1, keepdim=True) / 2
    return torch.cat([c - half, c + half], 1)


def _crops(x: Tensor, b: Tensor, size: int) -> Tensor:
    """``size x size`` bilinear crops of ``x`` (``(1, 3, H, W)``) over each box, zero outside."""
    n = b.shape[0]
    h, w = x.shape[-2:]
    t = (torch.arange(size, dtype=x.dtype) + 0.5) / size  # the crop's pixel centres in [0, 1]
    xs = (b[:, 0:1] + (b[:, 2:3] - b[:, 0:1]) * t) / w * 2 - 1
    ys = (b[:, 1:2] + (b[:, 3:4] - b[:, 1:2]) * t) / h * 2 - 1
    grid = torch.stack([xs[:, None, :].expand(n, size, size), ys[:, :, None].expand(n, size, size)], -1)
    return F.grid_sample(
        x.expand(n, -1, -1, -1), grid, mode="bilinear", padding_mode="zeros", align_corners=False
    )


def _regress(b: Tensor, offsets: Tensor) -> Tensor:
    """Boxes moved by the networks' offsets (fractions of each box's width and height)."""
    return b + offsets * (b[:, 2:] - b[:, :2]).repeat(1, 2)


class MTCNNFaceDetector:
    """Faces with MTCNN (Zhang, Zhang, Li and Qiao, 2016), bundled weights, no OpenCV needed.

    Each image is reduced so its longer side is ``max_side`` pixels and scanned at a pyramid of
    scales (step ``factor``) from faces of ``min_size`` times its shorter side upwards; P-Net's
    windows above ``thresholds[0]`` are merged and refined by R-Net and O-Net (each keeping
    windows above its threshold). Boxes are grown about their centre by ``expand`` and clipped to
    the image; scores are O-Net's face probability; labels are ``"face"``. Deterministic for a
    given ``torch.get_num_threads()``.

    Convention:
        ``image`` is ``(B, C, H, W)`` float in [0, 1] (1, 3 or 4 channels: gray is repeated,
        alpha ignored); boxes are ``[x1, y1, x2, y2]`` input pixels.

    Args:
        max_side: working resolution of the longer side (smaller is faster and misses small faces).
        min_size: smallest face, as a fraction of the working image's shorter side (at least 12
            working pixels, P-Net's window).
        thresholds: the face probabilities P-Net, R-Net and O-Net must exceed.
        factor: the pyramid's scale step, in (0, 1).
        expand: scale factor applied to each box about its centre (1.0 keeps MTCNN's box).
        max_proposals: the most P-Net windows passed to R-Net (the best first): bounds the time
            on busy images.

    Raises:
        ValueError: an option out of range (the message names it).
        FileNotFoundError: the bundled weights are missing (a broken install).

    Example:
        >>> det = MTCNNFaceDetector()
        >>> det(torch.full((1, 3, 64, 96), 0.5))[0].labels
        []
    """

    name = "mtcnn"

    def __init__(
        self,
        max_side: int = 256,
        min_size: float = 0.1,
        thresholds: Sequence[float] = (0.7, 0.7, 0.7),
        factor: float = 0.709,
        expand: float = 1.0,
        max_proposals: int = 100,
    ) -> None:
        def number(x: object) -> bool:
            return isinstance(x, (int, float)) and not isinstance(x, bool)

        if not (isinstance(max_side, int) and not isinstance(max_side, bool) and max_side >= 12):
            raise ValueError(f"max_side must be an integer >= 12 (pixels), got {max_side!r}")
        if not (number(min_size) and 0 < min_size <= 1):
            raise ValueError(f"min_size must be a fraction in (0, 1] of the shorter side, got {min_size!r}")
        th = tuple(thresholds) if isinstance(thresholds, Sequence) and not isinstance(thresholds, str) else ()
        if len(th) != 3 or not all(number(t) and 0 <= t < 1 for t in th):
            raise ValueError(f"thresholds must be three probabilities in [0, 1), got {thresholds!r}")
        if not (number(factor) and 0 < factor < 1):
            raise ValueError(f"factor must be in (0, 1) (the pyramid's step), got {factor!r}")
        if not (number(expand) and expand > 0):
            raise ValueError(f"expand must be > 0, got {expand!r}")
        if not (
            isinstance(max_proposals, int) and not isinstance(max_proposals, bool) and max_proposals >= 1
        ):
            raise ValueError(f"max_proposals must be an integer >= 1, got {max_proposals!r}")
        th = tuple(float(t) for t in th)
        self.max_side, self.min_size, self.thresholds = max_side, float(min_size), th
        self.factor, self.expand, self.max_proposals = float(factor), float(expand), max_proposals
        self._nets = _networks()

    def __repr__(self) -> str:
        return (
            f"MTCNNFaceDetector(max_side={self.max_side}, min_size={self.min_size}, "
            f"thresholds={self.thresholds}, expand={self.expand})"
        )

    @torch.no_grad()
    def __call__(self, image: Tensor) -> list[Detections]:
        """Detect faces in each image of the ``(B, C, H, W)`` batch."""
        image = check_image(image, channels=(1, 3, 4))
        h, w = int(image.shape[-2]), int(image.shape[-1])
        s = min(1.0, self.max_side / max(h, w))
        hs, ws = max(1, round(h * s)), max(1, round(w * s))
        x = image.detach()[:, :3].float().cpu()
        if (hs, ws) != (h, w):
            x = F.interpolate(x, size=(hs, ws), mode="area")
        if x.shape[1] == 1:
            x = x.expand(-1, 3, -1, -1)
        x = (x.clamp(0, 1) * 255 - 127.5) * 0.0078125  # the networks' input scale
        back = torch.tensor([ws / w, hs / h, ws / w, hs / h], dtype=torch.float64)
        out = []
        for i in range(x.shape[0]):
            boxes, scores = self._detect(x[i : i + 1])
            b = boxes.double() / back
            if self.expand != 1.0 and len(b):
                c, half = (b[:, :2] + b[:, 2:]) / 2, (b[:, 2:] - b[:, :2]) / 2 * self.expand
                b = torch.cat([c - half, c + half], 1)
            b = torch.minimum(b.clamp(min=0), torch.tensor([w, h, w, h], dtype=torch.float64))
            out.append(
                Detections(
                    b.to(image.dtype).to(image.device),
                    scores.to(image.dtype).to(image.device),
                    ["face"] * len(b),
                )
            )
        return out

    def _detect(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(boxes, scores)`` in the working image's pixels for one ``(1, 3, h, w)`` image."""
        pnet, rnet, onet = self._nets
        t1, t2, t3 = self.thresholds
        h, w = x.shape[-2:]
        none = (torch.zeros(0, 4), torch.zeros(0))
        face = max(12.0, self.min_size * min(h, w))
        scale, found = 12.0 / face, []
        while min(h, w) * scale >= 12:  # P-Net on each scale of the pyramid
            im = F.interpolate(x, (int(h * scale + 1), int(w * scale + 1)), mode="area")
            reg, prob = pnet(im)
            yx = (prob[0] >= t1).nonzero()
            if len(yx):
                p = prob[0, yx[:, 0], yx[:, 1]]
                q = yx.flip(1).to(x.dtype)  # (x, y) of each window on this scale
                b = torch.cat([((2 * q + 1) / scale).floor(), ((2 * q + 12) / scale).floor()], 1)
                r = reg[0, :, yx[:, 0], yx[:, 1]].T
                k = torch.as_tensor(_nms(b.numpy(), p.numpy(), 0.5))
                found.append(torch.cat([b[k], p[k, None], r[k]], 1))
            scale *= self.factor
        if not found:
            return none
        cand = torch.cat(found)
        cand = cand[torch.as_tensor(_nms(cand[:, :4].numpy(), cand[:, 4].numpy(), 0.7))]
        cand = cand[: self.max_proposals]  # best first
        b = _square(_regress(cand[:, :4], cand[:, 5:9]))
        for net, size, thr, last in ((rnet, 24, t2, False), (onet, 48, t3, True)):
            reg, p = net(_crops(x, b, size))
            keep = p > thr
            b, p, reg = b[keep], p[keep], reg[keep]
            if not len(b):
                return none
            if last:
                b = _regress(b, reg)
                k = torch.as_tensor(_nms(b.numpy(), p.numpy(), 0.7, by_min=True))
                return b[k], p[k]
            k = torch.as_tensor(_nms(b.numpy(), p.numpy(), 0.7))
            b = _square(_regress(b[k], reg[k]))
        raise AssertionError("unreachable")  # pragma: no cover


register_detector("mtcnn", MTCNNFaceDetector)
