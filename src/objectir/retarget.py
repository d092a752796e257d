"""One-call retargeting: :func:`retarget` and the :class:`Retargeter` module.

Convention:
    ``ratio`` is target width / source width (height kept); a pair is
    ``(height_ratio, width_ratio)``. Sizes are ``(h, w)``; boxes ``[x1, y1, x2, y2]``
    pixels of the input image (see ``docs/conventions.md``).

Pipeline (Object-IR, Section 4.2 of the paper): the input is downsampled to a working
resolution (about 224 x 224 pixels of area, aspect kept), the mesh motion is found there
(by the per-image solver or by a pluggable network), the meshes are scaled to full
resolution, and the original image is warped quad by quad. Reduction uses a deformed
target mesh on the rigid input mesh; enlargement the inverse deformation (a deformed
source mesh on the input mapped onto the rigid output mesh).
"""

from __future__ import annotations

import contextlib
import functools
import math
import numbers
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ._checks import ShapeError, as_boxes, check_choice, check_grid, check_image, check_size
from ._convert import from_tensor, to_tensor
from .axis import AxisConfig, _is_banded, area_prefilter, axis_resample, banded_resample, solve_axis_mesh
from .mesh import Mesh, uses_inverse_deformation
from .methods import Method, PlanJob, get_method, method_names, register_method, resolve_method
from .solver import SolverConfig, invert_mesh, solve_mesh
from .warp import Warper, map_boxes

__all__ = ["MAX_BOXES", "MAX_PIXELS", "METHODS", "RetargetResult", "Retargeter", "retarget", "target_size"]


_MODEL_LOCK = threading.Lock()


@functools.lru_cache(maxsize=4)
def _load_default_model(device: str, dtype: torch.dtype) -> nn.Module:
    from .models import DEFAULT

    return DEFAULT.build(device=device, dtype=dtype)


def _default_model(device: str = "cpu", dtype: torch.dtype = torch.float32) -> nn.Module:
    """The shipped network (:data:`objectir.models.DEFAULT`), loaded once per device and dtype.

    Thread-safe: threads that ask at the same time wait for one load and share its model
    (in eval mode, gradients off).
    """
    with _MODEL_LOCK:
        return _load_default_model(device, dtype)


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads, then restore the calling thread's setting.

    ``None`` (or ``0``) leaves torch alone. torch's setting belongs to the calling thread (and
    seeds threads started meanwhile), so threads that share a :class:`Retargeter` each save and
    restore their own.
    """
    if not n:
        yield
        return
    before = torch.get_num_threads()
    if before == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


FACE_DETECTORS = ("mtcnn", "cascades")
"""The face detectors of the axis method, by name (``Retargeter(faces=NAME)``): ``"mtcnn"``
(:class:`objectir.detect.MTCNNFaceDetector`, bundled weights, pure torch) and ``"cascades"``
(OpenCV's Haar cascade and the bundled LBP cascade, :class:`objectir.detect.FaceDetector`)."""

DEFAULT_FACES = "mtcnn"
"""The face detector ``Retargeter(faces=True)`` (the default) uses."""


@functools.lru_cache(maxsize=len(FACE_DETECTORS))
def _face_detector(name: str = DEFAULT_FACES) -> Any:
    """The axis method's face detector ``name`` (:data:`FACE_DETECTORS`).

    Raises:
        ImportError: ``"cascades"`` without OpenCV (``pip install objectir[opencv]``).
    """
    if name == "mtcnn":
        from .detect.mtcnn import MTCNNFaceDetector

        # O-Net's 0.95: on the studies' 149 photos no false face (0.7 gave two); boxes grown 1.2x
        # are about as wide as the dev set's annotated faces (1.5x, as wide as the cascades' boxes,
        # took in the ears of close-up portraits: rated 0.56 / 0.52 against 0.61 / 0.52 for 1.2x)
        return MTCNNFaceDetector(max_side=256, min_size=0.1, thresholds=(0.7, 0.7, 0.95), expand=1.2)
    if name != "cascades":
        raise ValueError(f"faces: unknown face detector {name!r}; known: {', '.join(FACE_DETECTORS)}")
    from .detect.faces import FaceDetector

    # raises ImportError naming objectir[opencv] where OpenCV (an optional dependency) is missing
    return FaceDetector(
        cascades=("frontalface_alt2", "lbp_frontalface_improved"),
        max_side=256,
        scale_factor=1.2,
        min_size=0.1,
        expand=1.3,
    )


@dataclass
class RetargetResult:
    """Everything :func:`retarget` computed for one call.

    Attributes:
        image: the output in the caller's type, dtype and layout.
        tensor: the output as a ``(B, C, h', w')`` float tensor.
        source_mesh: mesh on the input image (pixels of the input).
        target_mesh: mesh on the output image (pixels of the output).
        boxes: the ``(N, 4)`` boxes used (given or detected), input pixels, one per item.
        mapped_boxes: the ``(N, 4)`` place of each box in the output, one per item.
        size: ``(h', w')``.
        method: the method that ran.
        info: timings (seconds) and solver details.
    """

    image: Any
    tensor: Tensor
    source_mesh: Mesh
    target_mesh: Mesh
    boxes: list[Tensor]
    mapped_boxes: list[Tensor]
    size: tuple[int, int]
    method: str
    info: dict[str, Any] = field(default_factory=dict)


#: Largest output :func:`retarget` and :func:`target_size` make, in pixels, unless ``max_pixels``
#: says otherwise (``None``: no limit): 2**28, e.g. 16384 x 16384 (an RGB float32 output tensor of
#: 3 GiB, and as much again for the warp's work).
MAX_PIXELS = 2**28

#: Most object boxes per image: with more, the ``MAX_BOXES`` largest are kept, with a warning
#: (the solver's cost grows with the number of boxes; 256 take it about a second).
MAX_BOXES = 256


def _ratio_value(r: Any, ratio: Any) -> float:
    """One ratio as a float: a Python or numpy real, or a one-element array or tensor."""
    if (isinstance(r, Tensor) and r.numel() == 1) or (isinstance(r, np.ndarray) and r.size == 1):
        r = r.item()
    if isinstance(r, (bool, np.bool_)) or not isinstance(r, numbers.Real):
        raise ValueError(
            f"ratio must be a number (width ratio) or a pair (height_ratio, width_ratio), got {ratio!r}"
        )
    return float(r)


def target_size(
    in_size: tuple[int, int],
    ratio: float | Sequence[float] | None = None,
    size: Any = None,
    *,
    max_pixels: int | None = MAX_PIXELS,
) -> tuple[int, int]:
    """The output ``(h', w')`` for ``ratio`` (width, or ``(height, width)``) or an explicit ``size``.

    ``ratio`` may be a Python or numpy number or a one-element tensor, or a pair of them (a tuple,
    list, array or tensor of two).

    Raises:
        ValueError: a bad ratio or size, both or neither, or an output of more than ``max_pixels``
            pixels (:data:`MAX_PIXELS` by default; ``None`` lifts the limit), or too large to compute.

    Example:
        >>> target_size((683, 1024), 0.5), target_size((683, 1024), (0.5, 1.0))
        ((683, 512), (342, 1024))
        >>> target_size((10, 10), size=(4, 6))
        (4, 6)
        >>> target_size((100, 100), 1e6)
        Traceback (most recent call last):
        ...
        ValueError: ratio 1000000.0 gives an output of 100 x 100000000 pixels ... more than max_pixels=...
    """
    h, w = in_size
    if (ratio is None) == (size is None):
        raise ValueError("give exactly one of ratio (e.g. 0.5 or (1.0, 0.5)) and size=(h, w)")
    if max_pixels is not None and (
        isinstance(max_pixels, bool) or not isinstance(max_pixels, int) or max_pixels < 1
    ):
        raise ValueError(f"max_pixels must be an int >= 1 or None, got {max_pixels!r}")
    if size is not None:
        h2, w2 = check_size(size, "size")
        what = f"size {(h2, w2)}"
    else:
        given: Any = ratio
        pair = given.tolist() if isinstance(given, (Tensor, np.ndarray)) and given.ndim == 1 else given
        if isinstance(pair, list) and len(pair) == 1 and isinstance(given, (Tensor, np.ndarray)):
            pair = pair[0]  # a one-element array or tensor is one ratio
        if isinstance(pair, (tuple, list)) and len(pair) == 2:
            rh, rw = _ratio_value(pair[0], ratio), _ratio_value(pair[1], ratio)
        elif isinstance(pair, (tuple, list)):
            raise ValueError(
                f"ratio must be a number (width ratio) or a pair (height_ratio, width_ratio), got {ratio!r}"
            )
        else:
            rh, rw = 1.0, _ratio_value(ratio, ratio)
        for name, r in (("height ratio", rh), ("width ratio", rw)):
            if not math.isfinite(r) or r <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {r!r}")
        fh, fw = h * rh, w * rw
        if not math.isfinite(fh * fw) or max(fh, fw) >= 2**31:
            raise ValueError(
                f"ratio {ratio!r} gives an output too large to compute from {in_size}; use a smaller ratio"
            )
        h2, w2 = round(fh), round(fw)
        if h2 < 1 or w2 < 1:
            raise ValueError(
                f"ratio {ratio!r} gives an empty output of size {(h2, w2)} from {in_size}; use a larger ratio"
            )
        what = f"ratio {ratio!r}"
    if max_pixels is not None and h2 * w2 > max_pixels:
        raise ValueError(
            f"{what} gives an output of {h2} x {w2} pixels from {in_size}, more than max_pixels="
            f"{max_pixels} ({max_pixels / 1e6:.3g} million); use a smaller ratio or size, or raise "
            "max_pixels (None, or --max-pixels 0 on the command line: no limit)"
        )
    return h2, w2


# the old private name, still imported by benchmarks/net.py: use objectir.as_boxes
_as_boxes = as_boxes


def _cap_boxes(t: Tensor, name: str = "boxes", *, stacklevel: int = 3) -> Tensor:
    """Keep the :data:`MAX_BOXES` largest of ``(N, 4)`` boxes (in their order), warning when any go."""
    if t.shape[0] <= MAX_BOXES:
        return t
    area = (t[:, 2] - t[:, 0]).clamp(min=0) * (t[:, 3] - t[:, 1]).clamp(min=0)
    keep = torch.sort(torch.topk(area.detach(), MAX_BOXES).indices).values
    warnings.warn(
        f"{name} holds {t.shape[0]} boxes, more than objectir.retarget.MAX_BOXES = {MAX_BOXES}; kept the "
        f"{MAX_BOXES} largest (merge small objects into group boxes to protect them)",
        UserWarning,
        stacklevel=stacklevel,
    )
    return t[keep]


def _as_importance(importance: Any, image: Tensor) -> Tensor | None:
    """Normalise ``importance``: ``None``, ``"saliency"``, or a map ``(H, W)``, ``(1, H, W)`` or
    ``(B, 1, H, W)`` in [0, 1], to ``(B, 1, H, W)``."""
    if importance is None:
        return None
    b, _, h, w = image.shape
    if isinstance(importance, str):
        if importance != "saliency":
            raise ValueError(f"importance must be a map or 'saliency', got {importance!r}")
        from .detect import importance_map

        return importance_map(image).to(image)
    t = torch.as_tensor(np.asarray(importance) if not isinstance(importance, Tensor) else importance)
    t = t.to(device=image.device, dtype=image.dtype)
    if t.ndim == 2:
        t = t[None, None]
    elif t.ndim == 3:
        t = t[None]
    if t.ndim != 4 or t.shape[1] != 1 or tuple(t.shape[-2:]) != (h, w) or t.shape[0] not in (1, b):
        raise ShapeError(
            f"importance must have shape (H, W), (1, H, W) or (B, 1, H, W) matching the image {(h, w)}, "
            f"got {tuple(t.shape)}"
        )
    if not bool(torch.isfinite(t).all()) or float(t.min()) < 0 or float(t.max()) > 1:
        raise ValueError("importance must hold finite values in [0, 1]; rescale it, e.g. m / m.max()")
    return t.expand(b, -1, -1, -1)


def _box_distortion(boxes: Tensor, source: Mesh, target: Mesh) -> float:
    """The paper's distortion error (Sec. 3.3) of ``boxes`` mapped from ``source`` to ``target``."""
    from .metrics import distortion_error

    b = boxes.to(torch.float64).reshape(-1, 4)
    mapped = map_boxes(b[None], source.to(torch.float64), target.to(torch.float64))[0]
    return float(distortion_error(b, mapped))


def _antialias(image: Tensor, in_size: tuple[int, int], out_size: tuple[int, int]) -> Tensor:
    """Gaussian prefilter per axis for downscaling (sigma = (1/scale - 1) / 2, as scikit-image).

    Separable: one 1-D pass per axis that shrinks (replicated borders), so a width-only
    reduction costs one horizontal pass.
    """
    out = image
    for axis, (n_in, n_out) in enumerate(zip(in_size, out_size, strict=True)):
        sigma = (n_in / n_out - 1) / 2
        if sigma < 0.25:
            continue
        r = math.ceil(3 * sigma)
        t = torch.arange(-r, r + 1, device=image.device, dtype=image.dtype)
        g = torch.exp(-0.5 * (t / sigma) ** 2)
        k = (g / g.sum()).tolist()
        # a weighted sum of shifted views: faster on CPU than a depthwise convolution
        if axis == 0:
            padded = F.pad(out, (0, 0, r, r), mode="replicate")
            views = [padded[:, :, i : i + out.shape[2]] for i in range(2 * r + 1)]
        else:
            padded = F.pad(out, (r, r, 0, 0), mode="replicate")
            views = [padded[:, :, :, i : i + out.shape[3]] for i in range(2 * r + 1)]
        acc = views[0] * k[0]
        for view, weight in zip(views[1:], k[1:], strict=True):
            # in place only outside an autograd graph
            acc = torch.add(acc, view, alpha=weight) if acc.requires_grad else acc.add_(view, alpha=weight)
        out = acc
    return out


class Retargeter(nn.Module):
    """Content-aware retargeting by Object-IR mesh warping.

    Holds the mesh model (``None``: the per-image solver), the grid, the object source
    and the :class:`Warper`.

    Model protocol (a pluggable ``nn.Module``): ``model(image, out_size, boxes, valid)``
    with ``image`` the ``(B, C, h, w)`` input at working resolution (float in [0, 1]),
    ``out_size = (h', w')`` the output size at working resolution, ``boxes`` ``(B, N, 4)``
    object boxes in working-input pixels and ``valid`` their ``(B, N)`` mask, returns the
    mesh motion ``(B, U+1, V+1, 2)`` in output working pixels, relative to the rigid
    output mesh ``Mesh.rigid(h', w', grid)``: the deformed mesh ``M_f`` of the paper. For a
    reduction ``M_f`` is the target mesh (source: the rigid input mesh); for an
    enlargement, as in the paper, ``M_f`` scaled to the input size is the source mesh
    and the rigid output mesh the target. (A model with an ``enlargement`` attribute,
    like :class:`objectir.models.MeshNet`, says which of the two its enlargement motion
    means; it then overrides ``enlargement`` for the network path.) See
    :mod:`objectir.models` for the shipped networks and :meth:`from_pretrained`.

    Args:
        model: the mesh model, or ``None`` for the per-image solver.
        grid: ``(U, V)`` quads (default 8 x 8).
        detector: object source when no boxes are given: a registered name, a detector
            instance or a callable (see :mod:`objectir.detect`), or ``None`` for none.
        warper: the :class:`Warper` (default bilinear).
        solver: :class:`SolverConfig` for ``model=None``.
        work_area: pixel area of the working resolution (default 224 * 224).
        enlargement: ``"inverse"`` (the paper's inverse deformation) or ``"forward"``. A network
            with an ``enlargement`` attribute (every :class:`objectir.models.MeshNet`: always
            ``"inverse"``) keeps its own; where they differ, an enlargement by the network warns.
        antialias: prefilter the input before a downscaling warp.
        solver_threads: torch intra-op threads for the work at working resolution: object
            detection, the network or the solver (tiny tensors, fastest and steadiest on one
            thread). The calling thread's setting is restored afterwards; ``None`` leaves
            torch's setting alone.
        warp_threads: torch threads for the full-resolution work: antialiasing, the warp,
            mapping the boxes (and :func:`retarget`'s image conversions). One thread (default)
            is about 10 ms slower per 1024 x 683 photo than two on an idle 2-core machine, but
            stays as fast when other processes keep the cores busy, where torch's default of
            one thread per core slows the call down about tenfold (``docs/benchmarks.md``,
            "Speed under load"). ``None`` uses torch's setting: faster on many idle cores.
        axis: options of the axis-aligned method (:class:`objectir.axis.AxisConfig`).
        faces: the faces the axis method protects more: ``True`` (the default detector,
            :data:`DEFAULT_FACES`), ``False`` (none), a name of :data:`FACE_DETECTORS`
            (``"mtcnn"``; ``"cascades"``, which needs OpenCV: ``pip install objectir[opencv]``)
            or a detector of your own (a callable taking the ``(B, C, H, W)`` image and
            returning one :class:`~objectir.detect.Detections`, or box array, per image; run
            through :func:`objectir.detect.run_detector`, so checked and clipped to the image).

    Raises:
        ValueError: an unknown ``faces``. ImportError: ``faces="cascades"`` without OpenCV.

    Example:
        >>> r = Retargeter(detector=None)
        >>> res = r(torch.rand(1, 3, 60, 80), (60, 40), boxes=[torch.tensor([[10.0, 10.0, 30.0, 40.0]])])
        >>> res.tensor.shape, res.target_mesh.size
        (torch.Size([1, 3, 60, 40]), (60, 40))
    """

    def __init__(
        self,
        model: nn.Module | None = None,
        *,
        grid: tuple[int, int] | int = (8, 8),
        detector: Any = "default",
        warper: Warper | None = None,
        solver: SolverConfig | None = None,
        work_area: int = 224 * 224,
        enlargement: str = "inverse",
        antialias: bool = True,
        solver_threads: int | None = 1,
        warp_threads: int | None = 1,
        axis: AxisConfig | None = None,
        faces: Any = True,
    ) -> None:
        super().__init__()
        if model is not None and not isinstance(model, nn.Module):
            raise TypeError(f"model must be an nn.Module or None, got {type(model).__name__}")
        check_choice(enlargement, ("inverse", "forward"), "enlargement")
        if not isinstance(work_area, int) or work_area < 64:
            raise ValueError(f"work_area must be an int >= 64 pixels, got {work_area!r}")
        self.model = model
        self.grid = check_grid(grid)
        self.detector = detector
        self.warper = warper if warper is not None else Warper()
        self.solver = solver or SolverConfig()
        self.work_area = work_area
        self.enlargement = enlargement
        self.antialias = antialias
        self.solver_threads = solver_threads
        self.warp_threads = warp_threads
        self.axis = axis or AxisConfig()
        if not (
            isinstance(faces, bool) or (isinstance(faces, str) and faces in FACE_DETECTORS) or callable(faces)
        ):
            raise ValueError(
                f"faces must be True (the default detector, {DEFAULT_FACES!r}), False (no faces), one of "
                f"{', '.join(map(repr, FACE_DETECTORS))} or a detector (a callable returning "
                f"Detections per image), got {faces!r}"
            )
        if faces == "cascades":
            _face_detector(faces)  # without OpenCV: ImportError naming objectir[opencv], here, not later
        self.faces = faces

    @classmethod
    def from_pretrained(cls, name: Any = "default", **kwargs: Any) -> Retargeter:
        """A :class:`Retargeter` with a shipped network (default :data:`objectir.models.DEFAULT`).

        Args:
            name: a registered weights name (``"default"``, ``"objectir_small_v1"``), a
                :class:`objectir.models.Weights`, or the path of an exported weights file.
            **kwargs: the other :class:`Retargeter` arguments (``grid`` defaults to the network's).

        Example:
            >>> r = Retargeter.from_pretrained(detector=None)
            >>> r(torch.rand(1, 3, 60, 80), (60, 40), boxes=[torch.tensor([[10.0, 10.0, 30.0, 40.0]])]).method
            'net'
        """
        from .models import load_model

        model = load_model(name)
        kwargs.setdefault("grid", getattr(model, "grid", (8, 8)))
        return cls(model, **kwargs)

    # ------------------------------------------------------------------ objects
    def find_boxes(self, image: Tensor) -> list[Tensor]:
        """Boxes from the detector for each item of ``image`` ``(B, C, H, W)`` (none without one)."""
        if self.detector is None:
            return [image.new_zeros(0, 4) for _ in range(image.shape[0])]
        from .detect import detect_boxes

        return [b.to(image) for b in detect_boxes(image, self.detector)]

    # ------------------------------------------------------------------ meshes
    def plan(
        self,
        image: Tensor,
        size: tuple[int, int],
        boxes: list[Tensor],
        *,
        method: str = "auto",
        importance: Tensor | None = None,
    ) -> tuple[Mesh, Mesh, dict[str, Any]]:
        """Full-resolution ``(source, target)`` meshes for ``image`` ``(B, C, H, W)`` -> ``size``.

        ``method``: ``"auto"`` (the default; what it runs is written in one place,
        "What "auto" runs" in ``docs/retargeting.md``), ``"axis"`` (the axis-aligned method),
        ``"solver"`` (the per-image solver), ``"net"`` (the model, or the shipped network when
        none is set), ``"net+refine"`` (the network's mesh as the starting point of the
        solver's refinement) or ``"scale"``. ``importance``: optional ``(B, 1, H, W)`` soft
        importance in [0, 1] (solver and refinement only).
        """
        spec = resolve_method(method, self)
        job = PlanJob(image, size, boxes, importance, self.work_area, method)
        if job.in_size == tuple(size):
            spec = get_method("scale")  # nothing to retarget
        assert spec.plan is not None  # registered methods have a planner or resolve to one
        return spec.plan(self, job)

    def _net(self, job: PlanJob, *, refine: bool) -> tuple[Mesh, Mesh, dict[str, Any]]:
        """The network's meshes (the model, or the shipped network); with ``refine`` refined by the solver."""
        image, small, work_boxes, imp_small = job.image, job.small, job.work_boxes, job.imp_small
        info = job.info
        b, _, h, w = image.shape
        h2, w2 = job.size
        hw, ww = job.work_size
        h2w, w2w = job.work_out_size
        dev, dt = image.device, image.dtype
        method = job.method
        model = self.model if self.model is not None else _default_model(str(dev), torch.float32)
        net_grid = getattr(model, "grid", None)
        why = None
        if net_grid is not None and tuple(net_grid) != tuple(self.grid):
            why = f"the network was trained for grid={tuple(net_grid)}, not grid={tuple(self.grid)}"
        elif imp_small is not None and not refine:
            why = "the network does not read importance maps"
        if why is not None:
            warnings.warn(f"method={method!r}: {why}; running the per-image solver instead", stacklevel=5)
            return self._solve(small, work_boxes, imp_small, (h, w), job.size, info, dt)
        motion = self._run_model(model, small, (h2w, w2w), work_boxes)
        rigid_out = Mesh.rigid(h2w, w2w, self.grid, batch=b, device=dev, dtype=dt)
        m_f = rigid_out.deform(motion.to(dt))
        enlargement = getattr(model, "enlargement", self.enlargement)
        inverse = uses_inverse_deformation((h, w), (h2, w2), enlargement)
        if enlargement != self.enlargement and uses_inverse_deformation((h, w), (h2, w2)):
            warnings.warn(
                f"method={method!r}: Retargeter(enlargement={self.enlargement!r}) does not apply to the "
                f"network, whose enlargement motion means {enlargement!r} (its enlargement attribute); "
                f"the network's {enlargement!r} is used (the per-image solver uses {self.enlargement!r})",
                UserWarning,
                stacklevel=5,
            )
        if inverse:
            src = m_f.scale_to(h, w).finalized()
            tgt = Mesh.rigid(h2, w2, self.grid, batch=b, device=dev, dtype=dt)
        else:
            tgt = m_f.scale_to(h2, w2).finalized()
            src = Mesh.rigid(h, w, self.grid, batch=b, device=dev, dtype=dt)
        info.update(method="net")
        if not refine:
            return src, tgt, info
        # net+refine: the solver's refinement started from the network's (forward) mesh, kept
        # for an item when it lowers the distortion error of that item's boxes
        inits = m_f
        if inverse:
            inits = invert_mesh(m_f.scale_to(hw, ww).finalized(), (h2w, w2w))
        r_src, r_tgt, info = self._solve(
            small, work_boxes, imp_small, (h, w), job.size, info, dt, inits=inits, name="net+refine"
        )
        kept = []
        for i, bx in enumerate(job.boxes):
            refined = _box_distortion(bx, r_src[i], r_tgt[i]) if bx.shape[0] else 0.0
            kept.append(bool(bx.shape[0] > 0 and refined < _box_distortion(bx, src[i], tgt[i])))
        sel = torch.tensor(kept, device=dev)[:, None, None, None]
        info["refined"] = kept
        return (
            Mesh(torch.where(sel, r_src.vertices, src.vertices), (h, w)),
            Mesh(torch.where(sel, r_tgt.vertices, tgt.vertices), (h2, w2)),
            info,
        )

    def _face_boxes(self, image: Tensor) -> list[Tensor]:
        """Face boxes per item (input pixels), or none when ``faces`` is off."""
        if self.faces is False:
            return [image.new_zeros(0, 4) for _ in range(image.shape[0])]
        if callable(self.faces):  # a detector of the caller's: validated and clipped, as detect_boxes does
            from .detect import run_detector

            return [d.boxes.to(image) for d in run_detector(image, self.faces)]
        det = _face_detector(DEFAULT_FACES if self.faces is True else self.faces)
        return [d.boxes.to(image) for d in det(image)]

    def _axis(
        self,
        image: Tensor,
        small: Tensor,
        work_boxes: list[Tensor],
        imp_small: Tensor | None,
        size: tuple[int, int],
        info: dict[str, Any],
    ) -> tuple[Mesh, Mesh, dict[str, Any]]:
        """The axis-aligned solver (:mod:`objectir.axis`) on every item, faces protected more."""
        (h, w), (h2, w2) = image.shape[-2:], size
        hw, ww = info["work_size"]
        f = image.new_tensor([ww / w, hw / h, ww / w, hw / h])
        faces = self._face_boxes(image)
        info["faces"] = [fb.shape[0] for fb in faces]
        sal = None
        if self.axis.saliency > 0 and self.detector is not None:
            from .detect import saliency_map

            sal = saliency_map(small, size=128)
        srcs, tgts, infos = [], [], []
        for i in range(small.shape[0]):
            bx = torch.cat([work_boxes[i].reshape(-1, 4), faces[i] * f])
            labels = ["object"] * work_boxes[i].shape[0] + ["face"] * faces[i].shape[0]
            s, t, inf = solve_axis_mesh(
                small[i : i + 1],
                bx,
                info["work_out_size"],
                self.axis,
                labels=labels,
                importance=None if imp_small is None else imp_small[i : i + 1],
                saliency=None if sal is None else sal[i : i + 1],
            )
            srcs.append(s.scale_to(h, w))
            tgts.append(t.scale_to(h2, w2))
            infos.append(inf)
        info.update(method="axis", axis=infos)
        return Mesh.cat(srcs).to(image.dtype), Mesh.cat(tgts).to(image.dtype), info

    def _solve(
        self,
        small: Tensor,
        work_boxes: list[Tensor],
        imp_small: Tensor | None,
        in_size: tuple[int, int],
        size: tuple[int, int],
        info: dict[str, Any],
        dt: torch.dtype,
        *,
        inits: Mesh | None = None,
        name: str = "solver",
    ) -> tuple[Mesh, Mesh, dict[str, Any]]:
        """The per-image solver on every item (refining ``inits``, the free meshes, when given)."""
        (h, w), (h2, w2) = in_size, size
        h2w, w2w = info["work_out_size"]
        srcs, tgts, infos = [], [], []
        with _torch_threads(self.solver_threads):
            for i in range(small.shape[0]):
                s, t, inf = solve_mesh(
                    small[i : i + 1],
                    work_boxes[i],
                    (h2w, w2w),
                    self.grid,
                    self.solver,
                    enlargement=self.enlargement,
                    importance=None if imp_small is None else imp_small[i : i + 1],
                    init=None if inits is None else inits[i],
                )
                srcs.append(s.scale_to(h, w))
                tgts.append(t.scale_to(h2, w2))
                infos.append(inf)
        info.update(method=name, solver=infos)
        return Mesh.cat(srcs).to(dt), Mesh.cat(tgts).to(dt), info

    def _run_model(
        self, model: nn.Module, small: Tensor, out_size: tuple[int, int], boxes: list[Tensor]
    ) -> Tensor:
        n = max([bx.shape[0] for bx in boxes] + [0])
        param = next(iter(model.parameters()), None)
        mdt = param.dtype if param is not None and param.is_floating_point() else small.dtype
        # padded out of place, so boxes that require grad keep their graph
        padded = torch.stack([F.pad(bx.to(mdt).reshape(-1, 4), (0, 0, 0, n - bx.shape[0])) for bx in boxes])
        counts = torch.tensor([bx.shape[0] for bx in boxes], device=small.device)
        valid = torch.arange(n, device=small.device)[None, :] < counts[:, None]
        motion = model(small.to(mdt), out_size, padded, valid)
        u, v = self.grid
        if not isinstance(motion, Tensor) or tuple(motion.shape) != (small.shape[0], u + 1, v + 1, 2):
            got = tuple(motion.shape) if isinstance(motion, Tensor) else type(motion).__name__
            grid = getattr(model, "grid", None)
            hint = (
                f"; the network's grid is {tuple(grid)}, use grid={tuple(grid)}" if grid is not None else ""
            )
            raise ShapeError(f"model must return motion of shape (B, {u + 1}, {v + 1}, 2), got {got}{hint}")
        return motion.to(small.dtype)

    # ------------------------------------------------------------------ forward
    def forward(
        self,
        image: Tensor,
        size: tuple[int, int],
        boxes: list[Tensor] | None = None,
        *,
        method: str = "auto",
        importance: Tensor | str | None = None,
        max_pixels: int | None = MAX_PIXELS,
    ) -> RetargetResult:
        """Retarget ``image`` ``(B, C, H, W)`` (float in [0, 1]) to ``size = (h', w')``.

        float16 and bfloat16 images are retargeted in float32 (half precision can neither
        resample with antialiasing nor solve accurately); the output comes back in their dtype,
        the meshes and boxes stay float32. With more than :data:`MAX_BOXES` boxes for an image,
        the largest are kept (with a warning); ``method="scale"`` runs no detector.

        Args:
            image: input batch.
            size: output size.
            boxes: one ``(N_i, 4)`` tensor per item in input pixels, or ``None`` to detect.
            method: ``"auto"`` (the default; what it runs is written in one place, "What
                "auto" runs" in ``docs/retargeting.md``), ``"axis"`` (the axis-aligned method),
                ``"solver"`` (always the per-image solver), ``"net"`` (the model, or the shipped
                network), ``"net+refine"`` (the network's mesh as the starting point of the
                solver's refinement) or ``"scale"`` (plain scaling through the warper).
            importance: optional soft importance ``(B, 1, H, W)`` in [0, 1] that the solver
                protects like boxes (weighted by the map), or ``"saliency"`` for the default
                detector's saliency map (:func:`objectir.detect.importance_map`).
            max_pixels: the largest output in pixels (:data:`MAX_PIXELS`; ``None``: no limit).

        Returns:
            A :class:`RetargetResult` (``image`` is the output tensor itself).
        """
        image = check_image(image, "image")
        spec = resolve_method(method, self)
        size = target_size((image.shape[-2], image.shape[-1]), size=size, max_pixels=max_pixels)
        in_dtype = image.dtype
        if in_dtype in (torch.float16, torch.bfloat16):
            image = image.float()
        if boxes is not None and len(boxes) != image.shape[0]:
            raise ValueError(
                f"boxes must hold one (N, 4) tensor per image: {image.shape[0]} expected, got {len(boxes)}"
            )
        # detection and the mesh work at working resolution run on solver_threads (tiny tensors:
        # one thread is fastest and does not stall when other processes keep the cores busy)
        with _torch_threads(self.solver_threads):
            t0 = time.perf_counter()
            if boxes is None and (
                not spec.uses_boxes or (not spec.needs_boxes and self.detector == "default")
            ):
                # a method that finds its own objects (the axis method: its saliency map and
                # faces) runs no default detector; one that reads no boxes (scale) runs none
                boxes = [image.new_zeros(0, 4) for _ in range(image.shape[0])]
            elif boxes is None:
                boxes = self.find_boxes(image)
            boxes = [
                _cap_boxes(torch.as_tensor(bx).to(image).reshape(-1, 4), f"boxes[{i}]")
                for i, bx in enumerate(boxes)
            ]
            t1 = time.perf_counter()
            imp = _as_importance(importance, image)
            src, tgt, info = self.plan(image, size, boxes, method=method, importance=imp)
            t2 = time.perf_counter()
        with _torch_threads(self.warp_threads):
            axis_warp = info.get("method") == "axis" and self.antialias
            banded = axis_warp and any(a.get("bands") for a in info.get("axis", []))
            # seam-like resampling asked for on whole-column (row) meshes: one-axis changes
            banded = banded or (axis_warp and self.axis.texture and _is_banded(src, tgt) >= 0)
            reduces = size[0] < image.shape[-2] or size[1] < image.shape[-1]
            default_warper = type(self.warper) is Warper and self.warper.mode == "bilinear"
            if banded and default_warper:
                # area resampling per row (column) of a banded mesh: each line its own knots
                out = banded_resample(image, src, tgt, texture=self.axis.texture)
            elif axis_warp and reduces and default_warper:
                # area resampling per column/row: the same geometry, filtered per footprint
                out = axis_resample(image, src, tgt)
            else:
                if not self.antialias:
                    warp_in = image
                elif axis_warp and not banded:  # per-column footprints (objectir.axis.area_prefilter)
                    warp_in = area_prefilter(image, src, tgt)
                else:
                    warp_in = _antialias(image, (image.shape[-2], image.shape[-1]), size)
                out = self.warper(warp_in, src, tgt)
            assert isinstance(out, Tensor)
            t3 = time.perf_counter()
            lim = image.new_tensor([size[1], size[0], size[1], size[0]])
            mapped = [
                torch.minimum(map_boxes(bx, src[i], tgt[i]).clamp(min=0), lim) if bx.shape[0] else bx.clone()
                for i, bx in enumerate(boxes)
            ]
        info.update(time_detect=t1 - t0, time_mesh=t2 - t1, time_warp=t3 - t2)
        out = out.to(in_dtype)
        return RetargetResult(out, out, src, tgt, boxes, mapped, size, str(info.get("method")), info)


def retarget(
    image: Any,
    ratio: float | Sequence[float] | None = None,
    *,
    size: Any = None,
    boxes: Any = None,
    method: str = "auto",
    grid: tuple[int, int] | int = (8, 8),
    detector: Any = "default",
    return_result: bool = False,
    retargeter: Retargeter | None = None,
    enlargement: str = "inverse",
    importance: Any = None,
    grad: bool = False,
    max_pixels: int | None = MAX_PIXELS,
) -> Any:
    """Retarget an image to a new aspect ratio, keeping its objects' shapes.

    This is the inference entry point: it runs under ``torch.no_grad()``. ``grad=True`` keeps
    the autograd graph instead (for a torch image or boxes that require grad; see
    "Gradients" in ``docs/retargeting.md``). In a model or a training pipeline use
    :class:`Retargeter` or :class:`objectir.transforms.Retarget` directly.

    Args:
        image: numpy ``(H, W)``/``(H, W, C)`` uint8 or float in [0, 1], a PIL image, or a
            torch ``(C, H, W)``/``(B, C, H, W)`` tensor.
        ratio: target width / source width (height kept), or ``(height_ratio, width_ratio)``.
        size: ``(h, w)`` output size in pixels instead of ``ratio``.
        boxes: ``(N, 4)`` ``[x1, y1, x2, y2]`` input pixel boxes of the objects to protect
            (for a batch: one per image). ``None``: found by ``detector``. An empty array
            means "no objects".
        method: ``"auto"`` (the default; what it runs is written in one place, "What "auto"
            runs" in ``docs/retargeting.md``), ``"axis"`` (the axis-aligned method),
            ``"solver"`` (the per-image solver), ``"net"`` (the shipped network, or the
            retargeter's model: milliseconds), ``"net+refine"`` (the network's mesh refined by a
            few solver steps) or ``"scale"`` (plain scaling, for comparison).
        grid: ``(U, V)`` mesh quads.
        detector: object source when ``boxes`` is ``None`` (see :mod:`objectir.detect`).
        return_result: return a :class:`RetargetResult` instead of the image alone.
        retargeter: a configured :class:`Retargeter` to use (then ``grid``, ``detector``
            and ``enlargement`` are its own).
        enlargement: ``"inverse"`` (the paper's) or ``"forward"`` deformation for enlargement.
        importance: optional soft importance map ``(H, W)`` (or ``(B, 1, H, W)``) in [0, 1] of
            what to protect besides the boxes, or ``"saliency"`` for the built-in saliency map.
            The solver weighs mesh edges by it (as one more object with its own scale).
        grad: run without ``torch.no_grad()``: a torch result (and ``RetargetResult.tensor``,
            ``mapped_boxes`` and the meshes) then carries the graph back to the image, to
            boxes given as a tensor that requires grad, and to the parameters of the
            retargeter's model. numpy and PIL results are detached copies.
        max_pixels: the largest output in pixels (:data:`MAX_PIXELS`, 2**28); ``None`` lifts
            the limit.

    Returns:
        The retargeted image in the input's type, dtype and layout, exactly the requested
        size; or a :class:`RetargetResult`.

    Raises:
        ValueError: bad ratio or size, an output above ``max_pixels``, boxes outside the
            image or with ``x2 <= x1``, an unknown method.
        TypeError: an unsupported image type.

    Example:
        >>> import numpy as np
        >>> img = (np.random.default_rng(0).random((60, 90, 3)) * 255).astype(np.uint8)
        >>> out = retarget(img, 0.5, boxes=[[10, 10, 40, 50]])
        >>> out.shape, out.dtype
        ((60, 45, 3), dtype('uint8'))
    """
    get_method(method)  # an unknown method fails before any work
    r = retargeter or Retargeter(grid=grid, detector=detector, enlargement=enlargement)
    with _torch_threads(r.warp_threads):  # full-resolution conversions: see Retargeter(warp_threads)
        tensor, spec = to_tensor(image, name="image")
    h, w = tensor.shape[-2:]
    out_size = target_size((h, w), ratio, size, max_pixels=max_pixels)
    if boxes is None:
        box_list = None
    elif (
        isinstance(boxes, (list, tuple))
        and len(boxes) == tensor.shape[0]
        and all(
            isinstance(bx, (Tensor, np.ndarray))
            or (isinstance(bx, (list, tuple)) and (not bx or np.ndim(bx) == 2))
            for bx in boxes
        )
    ):
        box_list = [as_boxes(bx, (h, w), f"boxes[{i}]", keep_graph=grad) for i, bx in enumerate(boxes)]
    else:
        one = as_boxes(boxes, (h, w), keep_graph=grad)
        box_list = [one] * tensor.shape[0]
    with contextlib.nullcontext() if grad else torch.no_grad():
        res = r(tensor, out_size, box_list, method=method, importance=importance, max_pixels=max_pixels)
    with _torch_threads(r.warp_threads):
        out_img = from_tensor(res.tensor, spec)
    if not return_result:
        return out_img
    res.image = out_img
    return res


# ----------------------------------------------------------------------------- built-in methods
# Each is a planner ``plan(retargeter, job) -> (source, target, info)`` and one registration
# (objectir.methods); docs/retargeting.md ("Adding a method") shows how to add one.


def _plan_scale(r: Retargeter, job: PlanJob) -> tuple[Mesh, Mesh, dict[str, Any]]:
    b, dev, dt = job.image.shape[0], job.image.device, job.image.dtype
    (h, w), (h2, w2) = job.in_size, job.size
    src = Mesh.rigid(h, w, r.grid, batch=b, device=dev, dtype=dt)
    return src, Mesh.rigid(h2, w2, r.grid, batch=b, device=dev, dtype=dt), {"method": "scale"}


def _plan_axis(r: Retargeter, job: PlanJob) -> tuple[Mesh, Mesh, dict[str, Any]]:
    # its meshes are constants (found in numpy): gradients reach the image through the warp
    imp = job.imp_small
    imp_d = None if imp is None else imp.detach()
    boxes_d = [bx.detach() for bx in job.work_boxes]
    return r._axis(job.image.detach(), job.small.detach(), boxes_d, imp_d, job.size, job.info)


def _plan_solver(r: Retargeter, job: PlanJob) -> tuple[Mesh, Mesh, dict[str, Any]]:
    return r._solve(
        job.small, job.work_boxes, job.imp_small, job.in_size, job.size, job.info, job.image.dtype
    )


def _plan_net(r: Retargeter, job: PlanJob) -> tuple[Mesh, Mesh, dict[str, Any]]:
    return r._net(job, refine=False)


def _plan_net_refine(r: Retargeter, job: PlanJob) -> tuple[Mesh, Mesh, dict[str, Any]]:
    return r._net(job, refine=True)


def _auto(r: Retargeter) -> str:
    """What ``"auto"`` runs: the retargeter's own model, else the axis method (docs/retargeting.md)."""
    return "net" if r.model is not None else "axis"


register_method(
    Method(
        "auto",
        "objectir default (auto), annotated boxes",
        "the default: the axis method, or the retargeter's own model (docs/retargeting.md)",
        detect_label="objectir default (auto)",
        resolve=_auto,
    )
)
register_method(
    Method(
        "axis",
        "objectir axis-aligned",
        "the axis-aligned method: whole columns (rows) squeezed or stretched, saliency and faces",
        detect_label="objectir axis-aligned, own detection",
        plan=_plan_axis,
        needs_boxes=False,
    )
)
register_method(
    Method(
        "solver",
        "Object-IR solver",
        "the per-image Object-IR solver (least squares, then Adam refinement)",
        detect_label="Object-IR solver, detected boxes",
        plan=_plan_solver,
    )
)
register_method(
    Method(
        "scale",
        "objectir scaling (rigid meshes)",
        "plain scaling through the warper, for comparison",
        plan=_plan_scale,
        needs_boxes=False,
        uses_boxes=False,
    )
)
register_method(
    Method(
        "net",
        "Object-IR net",
        "the shipped network, or the retargeter's model (milliseconds)",
        detect_label="Object-IR net, detected boxes",
        plan=_plan_net,
        learned=True,
    )
)
register_method(
    Method(
        "net+refine",
        "Object-IR net+refine",
        "the network's mesh refined by solver steps, kept per image where it lowers the box distortion",
        detect_label="Object-IR net+refine, detected boxes",
        plan=_plan_net_refine,
        learned=True,
    )
)

#: The built-in methods :func:`retarget` accepts (the registry: :func:`objectir.methods.method_names`).
METHODS = method_names()
