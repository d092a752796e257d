"""Training data for the mesh networks: images with object boxes, batches with one target ratio.

Sources (each maps an index to an image and its boxes):

- :class:`CocoBoxes`: a COCO-format annotation file (``instances_*.json``) with its image
  folder, filtered as in the paper (Sec. 4.1: images with at least one object and no box over
  half the image);
- :class:`ImageFolderBoxes`: a folder of images with boxes from a detector
  (:func:`objectir.detect.detect_boxes`, computed once and cached in a JSON file), from a
  boxes file, or generated at random for every sample;
- :class:`SkimagePhotos`: photos of ``skimage.data`` (offline) with generated boxes;
- :class:`SyntheticScenes`: procedurally generated scenes (textured shapes on textured
  backgrounds) whose boxes are known exactly.

:class:`TrainingSamples` turns ``(source, index, size, seed)`` keys into samples (random crop,
resize to the batch's input size, box clipping and filtering, and optionally the solver's
mesh as a distillation target, see :func:`solver_target`); :class:`StepBatches` draws, for
every step, one input size and one target ratio for the whole batch (as the paper draws the
ratio per batch) and each rank's items, deterministically from ``(seed, step, rank)``, so a
resumed or distributed run sees exactly the data of an uninterrupted one.

Convention:
    images ``(3, h, w)`` float in [0, 1]; boxes ``[x1, y1, x2, y2]`` pixels of the sample image;
    sizes ``(h, w)``; ratios target / source.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .._annotations import IMAGE_SUFFIXES, image_size, load_boxes_file
from .._io import write_text
from ..mesh import Mesh, uses_inverse_deformation
from ..solver import SolverConfig, solve_mesh

if TYPE_CHECKING:
    from ..axis import AxisConfig

__all__ = [
    "IMAGE_SUFFIXES",
    "BatchSpec",
    "BoxSource",
    "CocoBoxes",
    "ImageFolderBoxes",
    "SkimagePhotos",
    "StepBatches",
    "SyntheticScenes",
    "TrainingSamples",
    "axis_target",
    "collate",
    "filter_boxes",
    "random_boxes",
    "solver_target",
]

#: Distillation targets of :class:`TrainingSamples`: the Object-IR solver's least-squares mesh
#: (:func:`solver_target`) or the axis-aligned method's (:func:`axis_target`).
DISTILL_TARGETS = ("solver", "axis")

_MAX_SIDE = 640  # photos are kept in memory at most this large


# ---------------------------------------------------------------------------- boxes
def filter_boxes(
    boxes: np.ndarray, size: tuple[int, int], *, min_area: float = 0.01, max_area: float | None = None
) -> np.ndarray:
    """Boxes clipped to the image, keeping those with area in ``[min_area, max_area]`` of the image.

    The numpy face of :func:`objectir.detect.filter_boxes` (the one filtering rule), which runs on
    the boxes once they are clipped to the image.

    Example:
        >>> filter_boxes(np.array([[0, 0, 5, 5], [0, 0, 90, 90], [-5, 0, 50, 50]]), (100, 100), max_area=0.5)
        array([[ 0.,  0., 50., 50.]])
    """
    from ..detect import filter_boxes as filter_detections

    h, w = size
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    b[:, [0, 2]] = b[:, [0, 2]].clip(0, w)
    b[:, [1, 3]] = b[:, [1, 3]].clip(0, h)
    out: np.ndarray = filter_detections(torch.from_numpy(b), (h, w), max_area, min_area).numpy()
    return out


def random_boxes(
    rng: np.random.Generator,
    size: tuple[int, int],
    *,
    max_boxes: int = 6,
    area: tuple[float, float] = (0.01, 0.5),
    large: float = 0.1,
    aspect: tuple[float, float] = (1 / 3, 3.0),
) -> np.ndarray:
    """Random object boxes on an image of ``size``: 0 to ``max_boxes`` boxes, log-uniform areas.

    Args:
        rng: the generator.
        size: ``(h, w)``.
        max_boxes: most boxes (the count is uniform in ``[0, max_boxes]``, 0 rarer).
        area: range of box areas as fractions of the image (log-uniform).
        large: probability of a box of area in ``[0.5, 0.85]`` instead.
        aspect: range of the boxes' ``w / h`` in pixels (log-uniform).

    Returns:
        ``(N, 4)`` float64 boxes inside the image.
    """
    h, w = size
    n = int(rng.integers(1, max_boxes + 1)) if rng.random() > 0.05 else 0
    out = []
    for _ in range(n):
        if rng.random() < large:
            a = rng.uniform(0.5, 0.85)
        else:
            a = math.exp(rng.uniform(math.log(area[0]), math.log(area[1])))
        ar = math.exp(rng.uniform(math.log(aspect[0]), math.log(aspect[1])))
        bw = min(w, math.sqrt(a * h * w * ar))
        bh = min(h, a * h * w / bw)
        x1 = rng.uniform(0, w - bw)
        y1 = rng.uniform(0, h - bh)
        out.append([x1, y1, x1 + bw, y1 + bh])
    return np.asarray(out, dtype=np.float64).reshape(-1, 4)


# ---------------------------------------------------------------------------- sources
class BoxSource:
    """A source of training images and boxes. ``get(index, rng)`` -> ``(image, boxes)``.

    ``image`` is a ``(3, H, W)`` uint8 tensor, ``boxes`` a ``(N, 4)`` float64 array in its
    pixels, or ``None`` when boxes are to be generated (:func:`random_boxes`) for every sample.
    Sources that render at the requested size set ``renders = True`` and implement ``render``.
    """

    renders = False
    name = "source"

    def __len__(self) -> int:
        raise NotImplementedError

    def get(self, index: int, rng: np.random.Generator) -> tuple[Tensor, np.ndarray | None]:
        raise NotImplementedError

    def render(
        self, index: int, size: tuple[int, int], rng: np.random.Generator
    ) -> tuple[Tensor, np.ndarray]:
        raise NotImplementedError


def _load_image(path: Path) -> Tensor:
    from PIL import Image

    with Image.open(path) as im:
        im = im.convert("RGB")
        scale = _MAX_SIDE / max(im.size)
        if scale < 1:
            im = im.resize(
                (max(1, round(im.width * scale)), max(1, round(im.height * scale))), Image.Resampling.BILINEAR
            )
        arr = np.asarray(im, dtype=np.uint8)
    return torch.from_numpy(arr.copy()).permute(2, 0, 1).contiguous()


class _PhotoCache:
    """Images decoded once per process, kept in memory (the training sets here are small)."""

    def __init__(self) -> None:
        self._images: dict[str, Tensor] = {}

    def __call__(self, path: Path) -> Tensor:
        key = str(path)
        if key not in self._images:
            self._images[key] = _load_image(path)
        return self._images[key]


class CocoBoxes(BoxSource):
    """A COCO-format detection set: ``instances_*.json`` and its image folder.

    Boxes are ``bbox = [x, y, w, h]`` converted to ``[x1, y1, x2, y2]``; crowd annotations are
    skipped. With ``paper_filter`` (default) only images with at least one box and no box over
    ``max_area`` (0.5) of the image are kept, as in the paper (Sec. 4.1).

    Args:
        annotations: the JSON file.
        images: the image folder (``file_name`` is relative to it).
        paper_filter: apply the paper's image filter.
        max_area: largest box area as a fraction of the image.
        min_area: drop boxes smaller than this fraction (the image stays).
        categories: keep only these category ids (``None``: all).

    Example:
        >>> import tempfile, os
        >>> d = tempfile.mkdtemp()
        >>> ann = {"images": [{"id": 1, "file_name": "a.jpg", "width": 100, "height": 50}],
        ...        "annotations": [{"image_id": 1, "bbox": [10, 5, 20, 20], "category_id": 1, "iscrowd": 0}]}
        >>> _ = open(os.path.join(d, "i.json"), "w").write(json.dumps(ann))
        >>> ds = CocoBoxes(os.path.join(d, "i.json"), d)
        >>> len(ds), ds.boxes[0].tolist()
        (1, [[10.0, 5.0, 30.0, 25.0]])
    """

    name = "coco"

    def __init__(
        self,
        annotations: str | Path,
        images: str | Path,
        *,
        paper_filter: bool = True,
        max_area: float = 0.5,
        min_area: float = 0.0,
        categories: Sequence[int] | None = None,
    ) -> None:
        path = Path(annotations)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"annotations: cannot read COCO file {path}: {err}") from None
        if not isinstance(data, dict) or not isinstance(data.get("images"), list):
            raise ValueError(
                f"annotations: {path} is not COCO format (needs 'images' and 'annotations' lists)"
            )
        self.root = Path(images)
        per: dict[Any, list[list[float]]] = {}
        for a in data.get("annotations", []):
            if a.get("iscrowd", 0):
                continue
            if categories is not None and a.get("category_id") not in categories:
                continue
            x, y, bw, bh = (float(t) for t in a["bbox"])
            if bw > 0 and bh > 0:
                per.setdefault(a["image_id"], []).append([x, y, x + bw, y + bh])
        self.files: list[Path] = []
        self.sizes: list[tuple[int, int]] = []
        self.boxes: list[np.ndarray] = []
        for im in data["images"]:
            h, w = int(im["height"]), int(im["width"])
            b = np.asarray(per.get(im["id"], []), dtype=np.float64).reshape(-1, 4)
            area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) / (h * w)
            if paper_filter and (len(b) == 0 or bool((area > max_area).any())):
                continue
            b = b[area >= min_area]
            self.files.append(self.root / im["file_name"])
            self.sizes.append((h, w))
            self.boxes.append(b)
        self._cache = _PhotoCache()

    def __len__(self) -> int:
        return len(self.files)

    def get(self, index: int, rng: np.random.Generator) -> tuple[Tensor, np.ndarray]:
        img = self._cache(self.files[index])
        h, w = self.sizes[index]
        f = np.array([img.shape[2] / w, img.shape[1] / h] * 2)
        return img, self.boxes[index] * f


class ImageFolderBoxes(BoxSource):
    """A folder of images (not recursive) with boxes from a detector, a file, or generated.

    Args:
        root: the folder.
        boxes: ``"random"`` (fresh :func:`random_boxes` for every sample), a detector name for
            :func:`objectir.detect.detect_boxes` (run once per image, cached in
            ``cache_dir``), or the path of a boxes JSON (``{file name: [[x1, y1, x2, y2], ...]}``
            or any format :func:`objectir.cli.load_boxes_file` reads).
        cache_dir: where detector boxes are cached (default: ``root``'s parent is not written;
            ``~/.cache/objectir/boxes``).
    """

    name = "folder"

    def __init__(
        self, root: str | Path, *, boxes: str = "random", cache_dir: str | Path | None = None
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise ValueError(f"folder: {self.root} is not a directory")
        self.files = sorted(p for p in self.root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise ValueError(f"folder: no images ({', '.join(IMAGE_SUFFIXES)}) in {self.root}")
        self.mode = boxes
        self._cache = _PhotoCache()
        self.boxes: list[np.ndarray] | None = None
        if boxes == "random":
            return
        if Path(boxes).suffix == ".json":
            table = load_boxes_file(boxes)
            if not isinstance(table, dict):
                raise ValueError(f"folder: {boxes} must map file names to boxes")
            self.boxes = [
                np.asarray(table.get(p.name, []), dtype=np.float64).reshape(-1, 4) for p in self.files
            ]
            self._sizes = [image_size(p) for p in self.files]
            return
        self.boxes = self._detect(
            boxes, Path(cache_dir) if cache_dir else Path.home() / ".cache" / "objectir" / "boxes"
        )
        self._sizes = [image_size(p) for p in self.files]

    def _detect(self, detector: str, cache_dir: Path) -> list[np.ndarray]:
        """Boxes of every image from ``detector``, read from or written to the cache."""
        listing = "\n".join(f"{p.name}:{p.stat().st_size}:{int(p.stat().st_mtime)}" for p in self.files)
        key = hashlib.sha1(f"{self.root.resolve()}\n{detector}\n{listing}".encode()).hexdigest()[:16]
        cache = cache_dir / f"{detector}-{key}.json"
        if cache.is_file():
            cached = json.loads(cache.read_text())
            return [np.asarray(cached[p.name], dtype=np.float64).reshape(-1, 4) for p in self.files]
        from ..detect import detect_boxes

        table: dict[str, list[list[float]]] = {}
        for p in self.files:
            from PIL import Image

            with Image.open(p) as im:
                arr = np.asarray(im.convert("RGB"), dtype=np.float32) / 255
            t = torch.from_numpy(arr).permute(2, 0, 1)[None]
            table[p.name] = detect_boxes(t, detector)[0].double().tolist()
        write_text(cache, json.dumps(table))  # atomic: parallel ranks never read half a cache
        return [np.asarray(table[p.name], dtype=np.float64).reshape(-1, 4) for p in self.files]

    def __len__(self) -> int:
        return len(self.files)

    def get(self, index: int, rng: np.random.Generator) -> tuple[Tensor, np.ndarray | None]:
        img = self._cache(self.files[index])
        if self.boxes is None:
            return img, None
        h, w = self._sizes[index]
        f = np.array([img.shape[2] / w, img.shape[1] / h] * 2)
        return img, self.boxes[index] * f


#: ``skimage.data`` photos that ship with scikit-image (no download).
SKIMAGE_PHOTOS = (
    "astronaut",
    "coffee",
    "chelsea",
    "rocket",
    "immunohistochemistry",
    "hubble_deep_field",
    "stereo_motorcycle",
    "colorwheel",
    "camera",
    "coins",
    "moon",
    "page",
    "clock",
    "grass",
    "brick",
)


class SkimagePhotos(BoxSource):
    """Photos of ``skimage.data`` (bundled with scikit-image) with generated boxes."""

    name = "skimage"

    def __init__(self, names: Sequence[str] = SKIMAGE_PHOTOS) -> None:
        import skimage.data

        self.images: list[Tensor] = []
        for n in names:
            arr = getattr(skimage.data, n)()
            if isinstance(arr, tuple):
                arr = arr[0]
            arr = np.asarray(arr)
            if arr.ndim == 2:
                arr = np.repeat(arr[..., None], 3, -1)
            t = torch.from_numpy(np.ascontiguousarray(arr[..., :3])).permute(2, 0, 1).contiguous()
            scale = _MAX_SIDE / max(t.shape[1:])
            if scale < 1:
                size = (round(t.shape[1] * scale), round(t.shape[2] * scale))
                t = (
                    F.interpolate(t[None].float(), size, mode="bilinear", antialias=True)[0]
                    .round()
                    .clamp(0, 255)
                    .to(torch.uint8)
                )
            self.images.append(t)

    def __len__(self) -> int:
        return len(self.images)

    def get(self, index: int, rng: np.random.Generator) -> tuple[Tensor, None]:
        return self.images[index], None


class SyntheticScenes(BoxSource):
    """Procedurally generated scenes with known boxes (``length`` virtual items, rendered on demand).

    A scene is a smooth colour gradient with noise and stripes, and 0 to ``max_objects``
    objects (ellipses, rectangles, triangles; flat, striped, checked or noisy) whose bounding
    boxes are the boxes. Item ``i`` with a given ``rng`` is reproducible.

    Example:
        >>> img, boxes = SyntheticScenes(4).render(0, (48, 64), np.random.default_rng(0))
        >>> img.shape, img.dtype, boxes.shape[1]
        (torch.Size([3, 48, 64]), torch.uint8, 4)
    """

    renders = True
    name = "synthetic"

    def __init__(self, length: int = 10_000, *, max_objects: int = 6) -> None:
        if length < 1:
            raise ValueError(f"length must be >= 1, got {length}")
        self.length = length
        self.max_objects = max_objects

    def __len__(self) -> int:
        return self.length

    def render(
        self, index: int, size: tuple[int, int], rng: np.random.Generator
    ) -> tuple[Tensor, np.ndarray]:
        h, w = size
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        yy, xx = (yy + 0.5) / h, (xx + 0.5) / w
        c0, c1 = rng.random(3), rng.random(3)
        ang = rng.uniform(0, 2 * math.pi)
        t = (np.cos(ang) * xx + np.sin(ang) * yy + 1.5) / 3.0
        img = c0[:, None, None] * (1 - t) + c1[:, None, None] * t
        freq = rng.uniform(2, 12)
        img = img + 0.08 * np.sin(2 * math.pi * freq * (xx * np.cos(ang + 1) + yy * np.sin(ang + 1)))[None]
        img = img + 0.05 * rng.standard_normal((3, h, w))
        boxes = random_boxes(rng, size, max_boxes=self.max_objects, large=0.05)
        for x1, y1, x2, y2 in boxes:
            col = rng.random(3)
            cx, cy = (x1 + x2) / 2 / w, (y1 + y2) / 2 / h
            rx, ry = max((x2 - x1) / 2 / w, 1e-3), max((y2 - y1) / 2 / h, 1e-3)
            dx, dy = (xx - cx) / rx, (yy - cy) / ry
            kind = rng.integers(3)
            if kind == 0:
                mask = dx**2 + dy**2 <= 1
            elif kind == 1:
                mask = (np.abs(dx) <= 1) & (np.abs(dy) <= 1)
            else:  # triangle with its apex on the top side, base on the bottom
                mask = (dy <= 1) & (dy >= -1) & (np.abs(dx) <= (dy + 1) / 2)
            pattern = rng.integers(4)
            tex: np.ndarray = np.ones((h, w), np.float64)
            if pattern == 1:
                tex = 0.7 + 0.3 * (np.sin(dx * rng.uniform(3, 10)) > 0)
            elif pattern == 2:
                tex = 0.7 + 0.3 * ((np.floor(dx * 3) + np.floor(dy * 3)) % 2)
            elif pattern == 3:
                tex = 0.8 + 0.2 * rng.random((h, w))
            obj = col[:, None, None] * tex[None]
            img = np.where(mask[None], obj, img)
            # the box is the shape's bounding box, exactly (pixel-quantised)
        boxes = _shape_boxes(boxes, size)
        arr = (np.clip(img, 0, 1) * 255).round().astype(np.uint8)
        return torch.from_numpy(arr), boxes

    def get(self, index: int, rng: np.random.Generator) -> tuple[Tensor, np.ndarray]:
        return self.render(index, (224, 224), rng)


def _shape_boxes(boxes: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Boxes snapped outwards to whole pixels, as the rasterised shapes cover them."""
    h, w = size
    b = boxes.copy()
    b[:, 0:2] = np.floor(b[:, 0:2])
    b[:, 2:4] = np.ceil(b[:, 2:4])
    b[:, [0, 2]] = b[:, [0, 2]].clip(0, w)
    b[:, [1, 3]] = b[:, [1, 3]].clip(0, h)
    return np.asarray(b, dtype=np.float64)


# ---------------------------------------------------------------------------- targets
def solver_target(
    boxes: Tensor,
    in_size: tuple[int, int],
    out_size: tuple[int, int],
    grid: tuple[int, int],
    cfg: SolverConfig | None = None,
) -> Tensor:
    """The distillation target: the solver's least-squares mesh as motion in cell units.

    Stage 1 of :func:`objectir.solver.solve_mesh` (``steps=0``: closed form, milliseconds;
    it depends only on the boxes and the sizes) for an image of ``in_size`` retargeted to
    ``out_size``. For a reduction the target mesh; for an enlargement the paper's inverse
    deformation: the solver's source mesh scaled to ``out_size`` (the ``M_f`` of the model
    protocol). Returned as the ``(U+1, V+1, 2)`` motion from ``Mesh.rigid(*out_size, grid)``,
    x in units of ``w' / V`` and y of ``h' / U``.

    Example:
        >>> t = solver_target(torch.zeros(0, 4), (32, 32), (32, 16), (4, 4))
        >>> t.shape, t.abs().max().item() < 1e-5
        (torch.Size([5, 5, 2]), True)
    """
    h, w = in_size
    h2, w2 = out_size
    cfg = cfg or SolverConfig(steps=0)
    img = torch.zeros(1, 1, 1, 1, dtype=torch.float64).expand(1, 1, h, w)
    src, tgt, _ = solve_mesh(
        img, boxes.to(torch.float64).reshape(-1, 4), out_size, grid, cfg, enlargement="inverse"
    )
    m_f = src.scale_to(h2, w2) if uses_inverse_deformation((h, w), (h2, w2)) else tgt
    rigid = Mesh.rigid(h2, w2, grid, dtype=torch.float64)
    u, v = grid
    motion = (m_f.vertices - rigid.vertices)[0] / torch.tensor([w2 / v, h2 / u], dtype=torch.float64)
    return motion.float()


def axis_target(
    boxes: Tensor,
    in_size: tuple[int, int],
    out_size: tuple[int, int],
    grid: tuple[int, int],
    cfg: AxisConfig | None = None,
) -> Tensor:
    """The distillation target of the new objective: the axis-aligned method's mesh from boxes.

    :func:`objectir.axis.solve_axis_mesh` on a flat image (the boxes are all it sees, as the
    network), with ``cfg`` (default ``AxisConfig(crop=0)``: the network's mesh always covers the
    whole input, so no crop), resampled onto the ``grid`` mesh: every vertical grid line of the
    input goes where the method's piecewise-linear column map sends it, rows keep their height
    in a width change (columns in a height change), and grid lines stay straight. For a
    reduction the target mesh; for an enlargement the inverse deformation (the source positions
    of the rigid output vertices, scaled to ``out_size``), as :func:`solver_target`. Returned
    as the ``(U+1, V+1, 2)`` motion from ``Mesh.rigid(*out_size, grid)`` in cell units.

    Raises:
        ValueError: a ``cfg`` that crops, zooms or has bands (not a mesh of the whole input by
            columns).

    Example:
        >>> t = axis_target(torch.tensor([[0.0, 0.0, 16.0, 32.0]]), (32, 32), (32, 24), (4, 4))
        >>> t.shape, t[..., 1].abs().max().item() == 0.0  # rows keep their height
        (torch.Size([5, 5, 2]), True)
        >>> round(float(t[0, 2, 0]) + 2, 1)  # the box (left half) keeps its width, 2.67 cells (scaling: 2)
        2.7
    """
    from ..axis import AxisConfig, solve_axis_mesh

    h, w = in_size
    h2, w2 = out_size
    cfg = cfg or AxisConfig(crop=0.0)
    if cfg.crop > 0 or cfg.bands > 1 or cfg.zoom > 1:
        raise ValueError(
            f"cfg must have crop=0, no bands and no zoom (the network's mesh covers the whole input "
            f"with whole columns), got crop={cfg.crop}, bands={cfg.bands}, zoom={cfg.zoom}; "
            "use dataclasses.replace(cfg, crop=0.0, bands=0, zoom=1.0)"
        )
    img = torch.zeros(1, 1, 1, 1, dtype=torch.float64).expand(1, 1, h, w)
    src, tgt, _ = solve_axis_mesh(img, boxes.to(torch.float64).reshape(-1, 4), out_size, cfg)
    sv, tv = src.vertices[0].numpy(), tgt.vertices[0].numpy()
    sx, tx, sy, ty = sv[0, :, 0], tv[0, :, 0], sv[:, 0, 1], tv[:, 0, 1]
    u, v = grid
    gx, gy = np.linspace(0.0, w2, v + 1), np.linspace(0.0, h2, u + 1)
    if uses_inverse_deformation((h, w), (h2, w2)):
        px = np.interp(gx, tx, sx) * (w2 / w)
        py = np.interp(gy, ty, sy) * (h2 / h)
    else:
        px = np.interp(np.linspace(0.0, w, v + 1), sx, tx)
        py = np.interp(np.linspace(0.0, h, u + 1), sy, ty)
    mx = (px - gx) / (w2 / v)
    my = (py - gy) / (h2 / u)
    motion = np.stack(np.broadcast_arrays(mx[None, :], my[:, None]), -1)
    return torch.as_tensor(motion, dtype=torch.float32)


# ---------------------------------------------------------------------------- sampling
@dataclass(frozen=True)
class BatchSpec:
    """What a step draws for its whole batch: input size and output size."""

    in_size: tuple[int, int]
    out_size: tuple[int, int]


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) if hi > lo else float(lo)


def draw_spec(
    rng: np.random.Generator,
    *,
    input_size: tuple[int, int],
    input_aspects: tuple[float, float] | None,
    ratios: tuple[float, float],
    enlarge_ratios: tuple[float, float] | None,
    enlarge_prob: float,
    axes: tuple[float, float, float],
) -> BatchSpec:
    """One batch's sizes: the input (fixed, or aspect drawn with the same area) and the target ratio.

    ``axes`` are the probabilities of width-only, height-only and two-axis resizing; each
    resized axis draws its ratio uniformly from ``ratios`` (reduction) or, with probability
    ``enlarge_prob``, from ``enlarge_ratios``.
    """
    if input_aspects is None:
        h, w = input_size
    else:
        area = input_size[0] * input_size[1]
        a = _log_uniform(rng, *input_aspects)
        h, w = max(8, round(math.sqrt(area / a))), max(8, round(math.sqrt(area * a)))
    p = np.asarray(axes, dtype=np.float64)
    mode = int(rng.choice(3, p=p / p.sum()))

    def ratio() -> float:
        if enlarge_ratios is not None and rng.random() < enlarge_prob:
            return float(rng.uniform(*enlarge_ratios))
        return float(rng.uniform(*ratios))

    rh = ratio() if mode in (1, 2) else 1.0
    rw = ratio() if mode in (0, 2) else 1.0
    h2, w2 = max(2, round(h * rh)), max(2, round(w * rw))
    if (h2, w2) == (h, w):
        w2 = max(2, w - 1)
    return BatchSpec((h, w), (h2, w2))


class StepBatches:
    """Batch sampler: for each step, one :class:`BatchSpec` and this rank's ``batch_size`` items.

    Yields lists of keys ``(source, index, h, w, h', w', seed)`` for :class:`TrainingSamples`.
    Step ``t`` of rank ``r`` is a pure function of ``(seed, t, r)``.

    Args:
        sources: lengths of the sources.
        weights: sampling probability of each source (``None``: proportional to length).
        batch_size: items per rank and step.
        start, stop: step range.
        seed: base seed.
        rank, world: this process and the number of processes.
        spec: keyword arguments of :func:`draw_spec`.
    """

    def __init__(
        self,
        sources: Sequence[int],
        *,
        weights: Sequence[float] | None,
        batch_size: int,
        start: int,
        stop: int,
        seed: int,
        rank: int = 0,
        world: int = 1,
        spec: dict[str, Any],
    ) -> None:
        self.lengths = list(sources)
        w = np.asarray(weights if weights is not None else self.lengths, dtype=np.float64)
        self.p = w / w.sum()
        self.batch_size, self.start, self.stop = batch_size, start, stop
        self.seed, self.rank, self.world, self.spec = seed, rank, world, spec

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def batch(self, step: int) -> list[tuple[int, ...]]:
        spec = draw_spec(np.random.default_rng([self.seed, step]), **self.spec)
        rng = np.random.default_rng([self.seed, step, 1 + self.rank])
        keys: list[tuple[int, ...]] = []
        for _ in range(self.batch_size):
            s = int(rng.choice(len(self.lengths), p=self.p))
            i = int(rng.integers(self.lengths[s]))
            keys.append((s, i, *spec.in_size, *spec.out_size, int(rng.integers(2**31))))
        return keys

    def __iter__(self) -> Iterator[list[tuple[int, ...]]]:
        for step in range(self.start, self.stop):
            yield self.batch(step)


class TrainingSamples(torch.utils.data.Dataset):  # type: ignore[type-arg]
    """Samples for keys of :class:`StepBatches`: image, boxes and (optionally) the solver target.

    Photos are randomly cropped (``crop`` = range of the kept area fraction, aspect jittered)
    and resized to the batch's input size, aspect not kept (the paper resizes to 224 x 224);
    known boxes follow, clipped, and are kept when at least 60 % of them survives; generated
    boxes are drawn on the resized image. Boxes are then filtered to ``box_area`` (fractions
    of the image) and at most ``max_boxes`` are kept.

    Args:
        sources: the :class:`BoxSource` list.
        grid: mesh grid (for the targets).
        distill: compute a distillation target for every sample.
        distill_target: ``"solver"`` (:func:`solver_target`, the Object-IR solver's mesh) or
            ``"axis"`` (:func:`axis_target`, the axis-aligned method's mesh).
        crop: range of the crop's area fraction (``(1, 1)``: whole images).
        box_area: kept box areas, fractions of the image (the paper: at most 0.5 for COCO).
        max_boxes: most boxes per sample.
        flip: random horizontal flips.
    """

    def __init__(
        self,
        sources: Sequence[BoxSource],
        *,
        grid: tuple[int, int] = (8, 8),
        distill: bool = False,
        distill_target: str = "solver",
        crop: tuple[float, float] = (0.6, 1.0),
        box_area: tuple[float, float] = (0.01, 0.9),
        max_boxes: int = 8,
        flip: bool = True,
    ) -> None:
        if not sources:
            raise ValueError("give at least one data source (COCO, a folder, skimage or synthetic scenes)")
        self.sources = list(sources)
        self.grid = grid
        if distill_target not in DISTILL_TARGETS:
            raise ValueError(f"distill_target must be one of {list(DISTILL_TARGETS)}, got {distill_target!r}")
        self.distill = distill
        self.distill_target = distill_target
        self.crop = crop
        self.box_area = box_area
        self.max_boxes = max_boxes
        self.flip = flip

    def __len__(self) -> int:
        return sum(len(s) for s in self.sources)

    def __getitem__(self, key: tuple[int, ...]) -> dict[str, Any]:
        s, i, h, w, h2, w2, seed = key
        rng = np.random.default_rng(seed)
        src = self.sources[s]
        if src.renders:
            img_u8, boxes = src.render(i, (h, w), rng)
            img = img_u8.float() / 255
        else:
            raw, known = src.get(i, rng)
            img, boxes = self._crop_resize(raw, known, (h, w), rng)
        if self.flip and rng.random() < 0.5:
            img = img.flip(-1)
            boxes = (
                np.stack([w - boxes[:, 2], boxes[:, 1], w - boxes[:, 0], boxes[:, 3]], 1)
                if len(boxes)
                else boxes
            )
        boxes = filter_boxes(boxes, (h, w), min_area=self.box_area[0], max_area=self.box_area[1])[
            : self.max_boxes
        ]
        bt = torch.from_numpy(boxes).float().reshape(-1, 4)
        out: dict[str, Any] = {"image": img, "boxes": bt, "out_size": (h2, w2)}
        if self.distill:
            target = axis_target if self.distill_target == "axis" else solver_target
            out["target"] = target(bt, (h, w), (h2, w2), self.grid)
        return out

    def _crop_resize(
        self, raw: Tensor, known: np.ndarray | None, size: tuple[int, int], rng: np.random.Generator
    ) -> tuple[Tensor, np.ndarray]:
        _, hh, ww = raw.shape
        frac = rng.uniform(*self.crop)
        jitter = math.exp(rng.uniform(-0.3, 0.3))
        cw = min(ww, max(2, round(ww * math.sqrt(frac) * jitter)))
        ch = min(hh, max(2, round(hh * math.sqrt(frac) / jitter)))
        x0 = int(rng.integers(0, ww - cw + 1))
        y0 = int(rng.integers(0, hh - ch + 1))
        crop = raw[:, y0 : y0 + ch, x0 : x0 + cw].float()[None] / 255
        img = F.interpolate(crop, size, mode="bilinear", align_corners=False, antialias=True)[0].clamp(0, 1)
        h, w = size
        if known is None:
            return img, random_boxes(rng, size, area=(self.box_area[0], min(0.5, self.box_area[1])))
        b = known.copy().reshape(-1, 4)
        area0 = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        b[:, [0, 2]] = (b[:, [0, 2]] - x0).clip(0, cw)
        b[:, [1, 3]] = (b[:, [1, 3]] - y0).clip(0, ch)
        area1 = (b[:, 2] - b[:, 0]).clip(min=0) * (b[:, 3] - b[:, 1]).clip(min=0)
        b = b[area1 >= 0.6 * np.maximum(area0, 1e-9)]
        b = b * np.array([w / cw, h / ch, w / cw, h / ch])
        return img, b


def collate(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack a batch: images ``(B, 3, h, w)``, padded boxes ``(B, N, 4)``, ``valid`` ``(B, N)``, targets."""
    b = len(samples)
    n = max([s["boxes"].shape[0] for s in samples] + [0])
    boxes = torch.zeros(b, n, 4)
    valid = torch.zeros(b, n, dtype=torch.bool)
    for k, s in enumerate(samples):
        m = s["boxes"].shape[0]
        boxes[k, :m] = s["boxes"]
        valid[k, :m] = True
    out: dict[str, Any] = {
        "image": torch.stack([s["image"] for s in samples]),
        "boxes": boxes,
        "valid": valid,
        "out_size": samples[0]["out_size"],
    }
    if "target" in samples[0]:
        out["target"] = torch.stack([s["target"] for s in samples])
    return out
