"""Object proposals for the saliency detector: hierarchical grouping and thresholded components.

Both work on a small ``(h, w, 3)`` float image in [0, 1] (and a saliency map of the same size) and
return boxes as ``[x1, y1, x2, y2]`` in that image's pixels (continuous coordinates, end exclusive),
with, for each box, the pixel count of the region that produced it and the saliency summed over that
region.

The hierarchical grouping follows selective search (Uijlings et al., "Selective Search for Object
Recognition", IJCV 2013): start from a Felzenszwalb-Huttenlocher over-segmentation and greedily merge
the most similar pair of neighbouring regions (colour-histogram intersection + small size + good fit
in their joint bounding box) until one region is left; every region ever formed is a proposal. The
texture term of the paper is left out (it costs more than it gains on downscaled images).
"""

from __future__ import annotations

import heapq

import numpy as np
from scipy import ndimage as ndi  # type: ignore[import-untyped]

__all__ = ["selective_search", "threshold_components"]


def selective_search(
    rgb: np.ndarray,
    values: np.ndarray,
    *,
    scale: float = 100.0,
    sigma: float = 0.8,
    min_size: int = 30,
    bins: int = 16,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hierarchical-grouping proposals.

    Args:
        rgb: ``(h, w, 3)`` float image in [0, 1].
        values: ``(h, w)`` per-pixel values (the saliency map) summed over each region.
        scale: Felzenszwalb's ``scale`` (larger gives fewer, larger initial regions).
        sigma: Felzenszwalb's pre-smoothing.
        min_size: Felzenszwalb's minimum region size in pixels.
        bins: colour-histogram bins per channel.

    Returns:
        ``boxes (M, 4)`` float64, ``sizes (M,)`` region pixel counts and ``sums (M,)`` sums of ``values``.
    """
    from skimage.segmentation import felzenszwalb

    h, w = rgb.shape[:2]
    seg = felzenszwalb(rgb, scale=scale, sigma=sigma, min_size=min_size)
    n = int(seg.max()) + 1
    flat = seg.ravel()
    size = np.bincount(flat, minlength=n).astype(np.float64)
    sums = np.bincount(flat, values.ravel(), minlength=n)
    q = np.minimum((rgb * bins).astype(np.int64), bins - 1)
    hist = np.zeros((n, 3 * bins))
    for c in range(3):
        hist[:, c * bins : (c + 1) * bins] = np.bincount(
            flat * bins + q[..., c].ravel(), minlength=n * bins
        ).reshape(n, bins)
    hist /= size[:, None]
    objs = ndi.find_objects(seg + 1)
    box = np.array([[s[1].start, s[0].start, s[1].stop, s[0].stop] for s in objs], dtype=np.float64)

    # neighbouring pairs (4-connectivity)
    a = np.concatenate([seg[:, :-1].ravel(), seg[:-1, :].ravel()])
    b = np.concatenate([seg[:, 1:].ravel(), seg[1:, :].ravel()])
    m = a != b
    pairs = np.unique(np.stack([np.minimum(a[m], b[m]), np.maximum(a[m], b[m])], 1), axis=0)

    hists = list(hist)
    sizes = list(size)
    vsums = list(sums)
    boxes = [bx for bx in box]
    neigh: list[set[int]] = [set() for _ in range(n)]
    for i, j in pairs.tolist():
        neigh[i].add(j)
        neigh[j].add(i)
    area = float(h * w)

    def similarity(i: int, j: int) -> float:
        bi, bj = boxes[i], boxes[j]
        joint = (max(bi[2], bj[2]) - min(bi[0], bj[0])) * (max(bi[3], bj[3]) - min(bi[1], bj[1]))
        colour = float(np.minimum(hists[i], hists[j]).sum()) / 3.0
        small = 1.0 - (sizes[i] + sizes[j]) / area
        fill = 1.0 - (joint - sizes[i] - sizes[j]) / area
        return float(colour + small + fill)

    heap = [(-similarity(i, j), i, j) for i, j in pairs.tolist()]
    heapq.heapify(heap)
    alive = [True] * n
    while heap:
        _, i, j = heapq.heappop(heap)
        if not (alive[i] and alive[j]):
            continue
        k = len(sizes)
        si, sj = sizes[i], sizes[j]
        hists.append((hists[i] * si + hists[j] * sj) / (si + sj))
        sizes.append(si + sj)
        vsums.append(vsums[i] + vsums[j])
        bi, bj = boxes[i], boxes[j]
        boxes.append(np.array([min(bi[0], bj[0]), min(bi[1], bj[1]), max(bi[2], bj[2]), max(bi[3], bj[3])]))
        alive[i] = alive[j] = False
        alive.append(True)
        nk = (neigh[i] | neigh[j]) - {i, j}
        neigh.append(nk)
        for t in nk:
            neigh[t].discard(i)
            neigh[t].discard(j)
            neigh[t].add(k)
            heapq.heappush(heap, (-similarity(k, t), k, t))
    return np.array(boxes, dtype=np.float64).reshape(-1, 4), np.array(sizes), np.array(vsums)


def threshold_components(
    saliency: np.ndarray, thresholds: tuple[float, ...] = (0.2, 0.35, 0.5, 0.65)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Proposals from the 8-connected components of the saliency map above each threshold.

    Args:
        saliency: ``(h, w)`` map in [0, 1].
        thresholds: fractions of the map's maximum.

    Returns:
        ``boxes (M, 4)``, ``sizes (M,)`` component pixel counts and ``sums (M,)`` saliency sums.
    """
    boxes, sizes, sums = [], [], []
    top = float(saliency.max())
    if top <= 0:
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0)
    for t in thresholds:
        mask = saliency > t * top
        mask = ndi.binary_closing(mask) | mask
        lab, n = ndi.label(mask, np.ones((3, 3), bool))
        if n == 0:
            continue
        idx = np.arange(1, n + 1)
        cnt = ndi.sum_labels(np.ones_like(saliency), lab, idx)
        mass = ndi.sum_labels(saliency, lab, idx)
        for k, sl in enumerate(ndi.find_objects(lab)):
            boxes.append([sl[1].start, sl[0].start, sl[1].stop, sl[0].stop])
            sizes.append(cnt[k])
            sums.append(mass[k])
    return np.array(boxes, dtype=np.float64).reshape(-1, 4), np.array(sizes), np.array(sums)
