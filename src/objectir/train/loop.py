"""The training loop (``objectir train``) and model export (``objectir export``).

The default :class:`TrainConfig` is the paper's recipe (Sec. 4.2): 224 x 224 inputs, Adam with
an exponentially decaying learning rate from 1e-4, batch 16, one target width ratio per batch
drawn in [0.25, 0.5], ``lambda_o = 1``, ``lambda_g = 0.1``, ``lambda_b = 0.01``, an 8 x 8 grid,
boxes filtered as in Sec. 4.1, and :class:`objectir.models.ObjectIRNet`. Options add
enlargement ratios (trained directly as the paper's inverse deformation: the source mesh
``M_f`` scaled to the input, scored by the same losses on that pair), height and two-axis
resizing, a varying input aspect, and a distillation term towards the solver's closed-form
mesh (:func:`objectir.train.datasets.solver_target`), which is how the shipped small network
was trained (``scripts/train_default.sh``).

Distributed: the same command runs under ``torchrun`` (one process per GPU or CPU slot, any
number of nodes) with :class:`torch.nn.parallel.DistributedDataParallel`: NCCL on GPUs, Gloo on
CPUs. Every rank draws its own items of each step (and all ranks the same ratio).

Outputs in ``--out``: ``last.pt`` (model, optimiser, scheduler, step, config; written
atomically every ``--checkpoint-every`` steps and at the end; ``--resume auto`` continues from
it), ``log.csv`` (step, learning rate, losses, seconds), ``summary.json``, and TensorBoard
events with ``--tensorboard`` (when ``tensorboard`` is installed).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from .._io import atomic_write, check_writable, save_torch, write_text
from ..losses import ObjectIRLoss, axis_loss, boundary_loss
from ..mesh import Mesh, uses_inverse_deformation
from ..models import MeshNet, build_model, load_checkpoint, save_weights
from ..warp import map_boxes
from .datasets import (
    DISTILL_TARGETS,
    BoxSource,
    CocoBoxes,
    ImageFolderBoxes,
    SkimagePhotos,
    StepBatches,
    SyntheticScenes,
    TrainingSamples,
    collate,
)

__all__ = [
    "TrainConfig",
    "build_sources",
    "export_torchscript",
    "export_weights",
    "register",
    "save_checkpoint",
    "train",
    "train_step_losses",
]

CHECKPOINT_FORMAT = "objectir-train/1"


@dataclass
class TrainConfig:
    """Options of :func:`train`; the defaults are the paper's recipe (Sec. 4.2).

    Attributes:
        arch: ``"objectir_net"`` (the paper's ResNet-50 network) or ``"objectir_small"``.
        model: extra keyword arguments of the network (e.g. ``{"inputs": ["image", "ratio"]}``).
        grid: ``(U, V)`` mesh quads.
        backbone_weights: torchvision ResNet-50 state dict (``.pth``) for ``objectir_net``.
        coco, coco_images: a COCO ``instances_*.json`` and its image folder.
        folders: image folders; ``folder_boxes`` says where their boxes come from
            (``"random"``, a detector name, or a boxes JSON).
        skimage: add the ``skimage.data`` photos (generated boxes).
        synthetic: number of generated scenes (0: none).
        source_weights: sampling weight of each source in the order coco, folders, skimage,
            synthetic (``None``: proportional to their sizes).
        box_cache: folder for cached detector boxes.
        input_size: network training input ``(h, w)``.
        input_aspects: draw each batch's input aspect ``w / h`` log-uniformly in this range
            (same area as ``input_size``); ``None``: always ``input_size`` (the paper).
        crop: range of the random crop's area fraction (``(1, 1)``: whole images, the paper).
        box_area: kept boxes as fractions of the image area.
        batch_size: items per process and step.
        lr, lr_decay, lr_decay_steps: Adam's rate ``lr * lr_decay ** (step / lr_decay_steps)``.
        ratios: range of reduction ratios (uniform).
        enlarge_ratios, enlarge_prob: range of enlargement ratios and how often one is drawn.
        axes: probabilities of width-only, height-only and two-axis resizing.
        lambda_o, lambda_g, lambda_b: the paper's loss weights.
        paper_weight: weight of the paper's objective in the total.
        distill: weight of the distillation term towards the solver's mesh (0: none, the paper).
        distill_target: the mesh distilled: ``"solver"`` (the Object-IR solver's least-squares
            mesh, :func:`~objectir.train.datasets.solver_target`) or ``"axis"`` (the axis-aligned
            method's mesh from the boxes, :func:`~objectir.train.datasets.axis_target`: the
            objective of ``retarget()``'s default).
        axis_weight: weight of :func:`objectir.losses.axis_loss` (the kept axis keeps its scale,
            grid lines stay straight; 0: none, the paper).
        aspect: weight of the distortion term: the paper's distortion error (Sec. 3.3) of the
            training boxes mapped through the predicted meshes (0: none, the paper).
        max_steps: steps to train.
        seed: seed of the model initialisation and of the data.
        workers: data-loading processes per rank.
        out: output folder.
        checkpoint_every, log_every: intervals in steps.
        val_every, val_batches: validation on held-out generated batches (0: never).
        resume: ``None``, ``"auto"`` (``out/last.pt`` if present) or a checkpoint path.
        tensorboard: also write TensorBoard events.
        device: ``"auto"``, ``"cpu"``, ``"cuda"``.
        threads: ``torch.set_num_threads`` (``None``: unchanged).
        check_sync: at the end, compare the parameters of all ranks (written to summary.json).
        quiet: no progress bar.
        force: start a new run even though ``out`` holds one (its ``last.pt`` and ``log.csv`` are
            then replaced); without it, that raises ``FileExistsError`` (``resume="auto"``
            continues the run instead).
    """

    arch: str = "objectir_net"
    model: dict[str, Any] = field(default_factory=dict)
    grid: tuple[int, int] = (8, 8)
    backbone_weights: str | None = None
    coco: str | None = None
    coco_images: str | None = None
    folders: list[str] = field(default_factory=list)
    folder_boxes: str = "random"
    skimage: bool = False
    synthetic: int = 0
    source_weights: list[float] | None = None
    box_cache: str | None = None
    input_size: tuple[int, int] = (224, 224)
    input_aspects: tuple[float, float] | None = None
    crop: tuple[float, float] = (1.0, 1.0)
    box_area: tuple[float, float] = (0.01, 0.5)
    batch_size: int = 16
    lr: float = 1e-4
    lr_decay: float = 0.96
    lr_decay_steps: int = 1000
    ratios: tuple[float, float] = (0.25, 0.5)
    enlarge_ratios: tuple[float, float] | None = None
    enlarge_prob: float = 0.5
    axes: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lambda_o: float = 1.0
    lambda_g: float = 0.1
    lambda_b: float = 0.01
    paper_weight: float = 1.0
    distill: float = 0.0
    distill_target: str = "solver"
    axis_weight: float = 0.0
    aspect: float = 0.0
    max_steps: int = 50_000
    seed: int = 0
    workers: int = 0
    out: str = "runs/objectir"
    checkpoint_every: int = 500
    log_every: int = 10
    val_every: int = 0
    val_batches: int = 4
    resume: str | None = None
    tensorboard: bool = False
    device: str = "auto"
    threads: int | None = None
    check_sync: bool = False
    quiet: bool = False
    force: bool = False

    def __post_init__(self) -> None:
        for name in ("grid", "input_size", "crop", "box_area", "ratios", "axes"):
            setattr(self, name, tuple(getattr(self, name)))
        for name in ("input_aspects", "enlarge_ratios"):
            if getattr(self, name) is not None:
                setattr(self, name, tuple(getattr(self, name)))
        lo, hi = self.ratios
        if not 0 < lo <= hi < 1:
            raise ValueError(f"ratios must satisfy 0 < lo <= hi < 1 (reduction), got {self.ratios}")
        if self.enlarge_ratios is not None and not 1 < self.enlarge_ratios[0] <= self.enlarge_ratios[1]:
            raise ValueError(f"enlarge_ratios must satisfy 1 < lo <= hi, got {self.enlarge_ratios}")
        if self.batch_size < 1 or self.max_steps < 0:
            raise ValueError("batch_size must be >= 1 and max_steps >= 0")
        if (
            min(self.distill, self.paper_weight, self.aspect, self.axis_weight) < 0
            or self.distill + self.paper_weight + self.aspect + self.axis_weight == 0
        ):
            raise ValueError("distill, aspect, axis_weight and paper_weight must be >= 0, and not all 0")
        if self.distill_target not in DISTILL_TARGETS:
            raise ValueError(
                f"distill_target must be one of {list(DISTILL_TARGETS)}, got {self.distill_target!r}"
            )


# ---------------------------------------------------------------------------- data
def build_sources(cfg: TrainConfig) -> list[BoxSource]:
    """The data sources of ``cfg`` in the order COCO, folders, skimage, synthetic."""
    sources: list[BoxSource] = []
    if cfg.coco:
        if not cfg.coco_images:
            raise ValueError("--coco needs --coco-images (the folder the file_name entries are relative to)")
        sources.append(CocoBoxes(cfg.coco, cfg.coco_images, max_area=cfg.box_area[1]))
    for folder in cfg.folders:
        sources.append(ImageFolderBoxes(folder, boxes=cfg.folder_boxes, cache_dir=cfg.box_cache))
    if cfg.skimage:
        sources.append(SkimagePhotos())
    if cfg.synthetic:
        sources.append(SyntheticScenes(cfg.synthetic))
    if not sources:
        raise ValueError("no training data: give --coco/--coco-images, --folder, --skimage or --synthetic N")
    if cfg.source_weights is not None and len(cfg.source_weights) != len(sources):
        raise ValueError(
            f"source_weights needs one weight per source ({len(sources)}), got {cfg.source_weights}"
        )
    return sources


def _spec_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    return {
        "input_size": cfg.input_size,
        "input_aspects": cfg.input_aspects,
        "ratios": cfg.ratios,
        "enlarge_ratios": cfg.enlarge_ratios,
        "enlarge_prob": cfg.enlarge_prob if cfg.enlarge_ratios is not None else 0.0,
        "axes": cfg.axes,
    }


# ---------------------------------------------------------------------------- losses
def train_step_losses(
    model: nn.Module, batch: dict[str, Any], loss_fn: ObjectIRLoss, cfg: TrainConfig
) -> dict[str, Tensor]:
    """The losses of one batch: the paper's objective and the distillation term.

    The paper's objective is weighted by ``loss_fn``'s ``lambda_o``, ``lambda_g`` and ``lambda_b``
    (:func:`train` builds it from ``cfg``'s).

    Reduction: the rigid input mesh and ``M_f`` (the network's output mesh) as in the paper.
    Enlargement: ``M_f`` scaled to the input is the source mesh and the rigid output mesh the
    target (the paper's inverse deformation); object and geometric losses are taken on that
    pair (edge weights from the boxes on the source mesh) and the boundary loss on the source
    mesh. Distillation: mean absolute vertex and edge error in cell units against the solver's
    mesh (``batch["target"]``).
    """
    img, boxes, valid = batch["image"], batch["boxes"], batch["valid"]
    b, _, h, w = img.shape
    h2, w2 = batch["out_size"]
    grid = (int(cfg.grid[0]), int(cfg.grid[1]))
    motion = model(img, (h2, w2), boxes, valid)
    zero = motion.sum() * 0
    out: dict[str, Tensor] = {
        "object": zero,
        "geometric": zero,
        "boundary": zero,
        "distill": zero,
        "axis": zero,
        "aspect": zero,
    }
    m_f = Mesh.rigid(h2, w2, grid, batch=b, device=img.device, dtype=img.dtype).deform(motion)
    if cfg.paper_weight > 0:
        if uses_inverse_deformation((h, w), (h2, w2)):
            src = m_f.scale_to(h, w)
            parts = loss_fn(
                img, boxes, valid, src, Mesh.rigid(h2, w2, grid, device=img.device, dtype=img.dtype)
            )
            # the boundary loss belongs to the deformed source mesh here, not the rigid target:
            # the total loss_fn returned counted the target's, so it is re-weighted with this one
            parts["boundary"] = boundary_loss(src)
            parts["total"] = loss_fn.weighted(parts["object"], parts["geometric"], parts["boundary"])
        else:
            parts = loss_fn(
                img, boxes, valid, Mesh.rigid(h, w, grid, device=img.device, dtype=img.dtype), m_f
            )
        for k in ("object", "geometric", "boundary"):
            out[k] = parts[k]
        paper = parts["total"]
    else:
        paper = zero
    if cfg.distill > 0:
        u, v = grid
        pred = motion / motion.new_tensor([w2 / v, h2 / u])
        err = pred - batch["target"].to(pred)
        edge = (err[:, :, 1:] - err[:, :, :-1]).abs().mean() + (err[:, 1:] - err[:, :-1]).abs().mean()
        out["distill"] = err.abs().mean() + edge
    if cfg.axis_weight > 0:
        if uses_inverse_deformation((h, w), (h2, w2)):
            pair = (m_f.scale_to(h, w), Mesh.rigid(h2, w2, grid, batch=b, device=img.device, dtype=img.dtype))
        else:
            pair = (Mesh.rigid(h, w, grid, batch=b, device=img.device, dtype=img.dtype), m_f)
        out["axis"] = axis_loss(*pair, reduction="mean")
    if cfg.aspect > 0 and boxes.shape[1] > 0:
        dummy = boxes.new_tensor([0.0, 0.0, 1.0, 1.0])
        clean = torch.where(valid[..., None], boxes, dummy)
        rigid_in = Mesh.rigid(h, w, grid, batch=b, device=img.device, dtype=img.dtype)
        rigid_out = Mesh.rigid(h2, w2, grid, batch=b, device=img.device, dtype=img.dtype)
        if uses_inverse_deformation((h, w), (h2, w2)):
            mapped = map_boxes(clean, m_f.scale_to(h, w), rigid_out)
        else:
            mapped = map_boxes(clean, rigid_in, m_f)
        ar_in = (clean[..., 2] - clean[..., 0]) / (clean[..., 3] - clean[..., 1])
        ar_out = (mapped[..., 2] - mapped[..., 0]).clamp(min=1e-3) / (mapped[..., 3] - mapped[..., 1]).clamp(
            min=1e-3
        )
        err = (ar_out / ar_in - 1).abs() * valid.to(ar_in.dtype)
        out["aspect"] = err.sum() / valid.sum().clamp(min=1)
    out["paper"] = paper
    out["total"] = (
        cfg.paper_weight * paper
        + cfg.distill * out["distill"]
        + cfg.axis_weight * out["axis"]
        + cfg.aspect * out["aspect"]
    )
    return out


# ---------------------------------------------------------------------------- checkpoints
def save_checkpoint(
    path: str | Path,
    model: MeshNet,
    optimizer: torch.optim.Optimizer,
    scheduler: Any,
    step: int,
    cfg: TrainConfig,
) -> None:
    """Write a resumable checkpoint atomically (:func:`objectir._io.atomic_write`: a temporary
    file renamed over ``path``, so an interrupted save keeps the previous checkpoint)."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "arch": model.arch,
        "model_config": model.config(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "step": int(step),
        "config": dataclasses.asdict(cfg),
    }
    save_torch(state, path)


def _model_from_checkpoint(data: dict[str, Any]) -> MeshNet:
    try:
        if data.get("format") == CHECKPOINT_FORMAT:
            model = build_model(data["arch"], **data["model_config"])
            model.load_state_dict(data["model"])
        elif "state_dict" in data and "arch" in data:  # a weights file
            model = build_model(data["arch"], **data["config"])
            model.load_state_dict(data["state_dict"])
        else:
            raise ValueError("not an objectir training checkpoint or weights file")
    except (KeyError, TypeError, RuntimeError) as err:  # missing entries, wrong shapes
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"the checkpoint does not hold a model objectir can rebuild: {first}") from None
    return model


# ---------------------------------------------------------------------------- distributed
def _dist_env() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return rank, world, local


def _device(cfg: TrainConfig, local: int) -> torch.device:
    if cfg.device == "auto":
        return torch.device(f"cuda:{local}") if torch.cuda.is_available() else torch.device("cpu")
    if cfg.device == "cuda":
        return torch.device(f"cuda:{local}")
    return torch.device(cfg.device)


def _to(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    return {k: v.to(device, non_blocking=True) if isinstance(v, Tensor) else v for k, v in batch.items()}


# ---------------------------------------------------------------------------- training
def train(cfg: TrainConfig) -> dict[str, Any]:
    """Train a mesh network with ``cfg``; returns the summary (also written to ``out/summary.json``).

    Runs as one process, or as one rank of a ``torchrun`` job (``WORLD_SIZE > 1``: the process
    group is initialised here, NCCL on GPUs and Gloo on CPUs).

    Example (a few steps on generated scenes)::

        from objectir.train import TrainConfig, train
        train(TrainConfig(arch="objectir_small", synthetic=64, max_steps=20, out="runs/try"))
    """
    rank, world, local = _dist_env()
    previous = Path(cfg.out) / "last.pt"
    if previous.exists() and not cfg.resume and not cfg.force:
        raise FileExistsError(
            f"{previous} exists (an earlier run); pass --resume auto to continue it, or --force to start "
            "over and replace it"
        )
    device = _device(cfg, local)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    distributed = world > 1
    if distributed:
        import torch.distributed as dist

        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
        if device.type == "cuda":
            torch.cuda.set_device(device)
    out_dir = Path(cfg.out)
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)

    torch.manual_seed(cfg.seed)
    kwargs = dict(cfg.model)
    kwargs.setdefault("grid", list(cfg.grid))
    model = build_model(cfg.arch, **kwargs)
    if cfg.backbone_weights:
        loader_fn = getattr(model, "load_backbone_state_dict", None)
        if not callable(loader_fn):
            raise ValueError(
                f"--backbone-weights needs a network with a ResNet-50 backbone, not {cfg.arch!r}"
            )
        loader_fn(cfg.backbone_weights)
    model.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gamma = cfg.lr_decay ** (1.0 / max(1, cfg.lr_decay_steps))
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=gamma)
    start = 0
    resume = cfg.resume
    if resume == "auto":
        resume = str(out_dir / "last.pt") if (out_dir / "last.pt").is_file() else None
    if resume:
        data = load_checkpoint(resume, map_location=device)
        if data.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{resume} is not an objectir training checkpoint")
        model.load_state_dict(data["model"])
        optimizer.load_state_dict(data["optimizer"])
        scheduler.load_state_dict(data["scheduler"])
        start = int(data["step"])
    net: nn.Module = model
    if distributed:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)

    sources = build_sources(cfg)
    samples = TrainingSamples(
        sources,
        grid=(int(cfg.grid[0]), int(cfg.grid[1])),
        distill=cfg.distill > 0,
        distill_target=cfg.distill_target,
        crop=cfg.crop,
        box_area=cfg.box_area,
    )
    sampler = StepBatches(
        [len(s) for s in sources],
        weights=cfg.source_weights,
        batch_size=cfg.batch_size,
        start=start,
        stop=cfg.max_steps,
        seed=cfg.seed,
        rank=rank,
        world=world,
        spec=_spec_kwargs(cfg),
    )
    loader = torch.utils.data.DataLoader(
        samples,
        batch_sampler=sampler,
        collate_fn=collate,
        num_workers=cfg.workers,
        persistent_workers=False,
        pin_memory=device.type == "cuda",
    )
    loss_fn = ObjectIRLoss(cfg.lambda_o, cfg.lambda_g, cfg.lambda_b).to(device)

    log_path = out_dir / "log.csv"
    fields = ["step", "lr", "total", "paper", "object", "geometric", "boundary", "distill", "axis", "aspect"]
    fields += ["val_total", "val_distill", "val_aspect", "seconds"]
    writer = None
    tb = None
    if rank == 0:
        new = not log_path.exists() or start == 0
        log_file = open(log_path, "w" if new else "a", newline="")  # noqa: SIM115 (closed at the end)
        writer = csv.DictWriter(log_file, fieldnames=fields)
        if new:
            writer.writeheader()
        if cfg.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                tb = SummaryWriter(str(out_dir / "tensorboard"))
            except ImportError:
                print(
                    "objectir train: tensorboard is not installed; writing the CSV log only", file=sys.stderr
                )
    from tqdm import tqdm

    bar = tqdm(total=cfg.max_steps, initial=start, desc="train", unit="step", disable=rank != 0 or cfg.quiet)
    t0 = time.perf_counter()
    history: list[float] = []
    acc: dict[str, float] = {}
    n_acc = 0
    step = start
    net.train()
    for batch in loader:
        batch = _to(batch, device)
        losses = train_step_losses(net, batch, loss_fn, cfg)
        optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        optimizer.step()
        scheduler.step()
        step += 1
        vals = {k: float(v.detach()) for k, v in losses.items()}
        if distributed:
            import torch.distributed as dist

            t = torch.tensor([vals[k] for k in sorted(vals)], device=device)
            dist.all_reduce(t)
            vals = dict(zip(sorted(vals), (t / world).tolist(), strict=True))
        if not math.isfinite(vals["total"]):
            raise FloatingPointError(f"loss is {vals['total']} at step {step}; lower --lr")
        history.append(vals["total"])
        for k, x in vals.items():
            acc[k] = acc.get(k, 0.0) + x
        n_acc += 1
        if rank == 0:
            bar.update(1)
            bar.set_postfix(
                {k: f"{vals[k]:.4g}" for k in ("total", "object", "geometric", "distill", "axis", "aspect")}
            )
        last = step == cfg.max_steps
        row: dict[str, Any] | None = None
        if step % cfg.log_every == 0 or last:
            row = {k: acc[k] / n_acc for k in acc if k in fields}
            row.update(step=step, lr=scheduler.get_last_lr()[0], seconds=round(time.perf_counter() - t0, 2))
            acc, n_acc = {}, 0
        if cfg.val_every and (step % cfg.val_every == 0 or last):
            val = _validate(net, samples, cfg, loss_fn, device, rank)
            row = row or {
                "step": step,
                "lr": scheduler.get_last_lr()[0],
                "seconds": round(time.perf_counter() - t0, 2),
            }
            row.update(val_total=val["total"], val_distill=val["distill"], val_aspect=val["aspect"])
        if row is not None and rank == 0:
            assert writer is not None
            writer.writerow(row)
            log_file.flush()
            if tb is not None:
                for k, x in row.items():
                    if k not in ("step", "seconds") and isinstance(x, float):
                        tb.add_scalar(k, x, step)
        if rank == 0 and (step % cfg.checkpoint_every == 0 or last):
            save_checkpoint(out_dir / "last.pt", model, optimizer, scheduler, step, cfg)
    bar.close()
    summary: dict[str, Any] = {
        "steps": step,
        "start": start,
        "seconds": round(time.perf_counter() - t0, 2),
        "world_size": world,
        "device": str(device),
        "threads": torch.get_num_threads(),
        "first_losses": history[:5],
        "last_losses": history[-5:],
    }
    if distributed:
        import torch.distributed as dist

        if cfg.check_sync:
            flat = torch.cat([p.detach().flatten() for p in model.parameters()])
            gathered = [torch.empty_like(flat) for _ in range(world)]
            dist.all_gather(gathered, flat)
            summary["max_param_diff"] = max(float((g - gathered[0]).abs().max()) for g in gathered)
            summary["param_checksums"] = [float(g.double().sum()) for g in gathered]
        dist.barrier()
    if rank == 0:
        write_text(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        assert writer is not None
        log_file.close()
        if tb is not None:
            tb.close()
    if distributed:
        import torch.distributed as dist

        dist.destroy_process_group()
    return summary


@torch.no_grad()
def _validate(
    net: nn.Module,
    samples: TrainingSamples,
    cfg: TrainConfig,
    loss_fn: ObjectIRLoss,
    device: torch.device,
    rank: int,
) -> dict[str, float]:
    """Mean losses on ``cfg.val_batches`` held-out batches (seeds disjoint from training's)."""
    sampler = StepBatches(
        [len(s) for s in samples.sources],
        weights=cfg.source_weights,
        batch_size=cfg.batch_size,
        start=0,
        stop=cfg.val_batches,
        seed=cfg.seed + 7_919_000,
        rank=rank,
        spec=_spec_kwargs(cfg),
    )
    was = net.training
    net.eval()
    tot: dict[str, float] = {"total": 0.0, "distill": 0.0, "aspect": 0.0}
    for keys in sampler:
        batch = _to(collate([samples[k] for k in keys]), device)
        losses = train_step_losses(net, batch, loss_fn, cfg)
        for k in tot:
            tot[k] += float(losses[k]) / cfg.val_batches
    net.train(was)
    return tot


# ---------------------------------------------------------------------------- export
def export_weights(
    checkpoint: str | Path,
    path: str | Path,
    *,
    meta: dict[str, Any] | None = None,
    overwrite: bool = True,
) -> str:
    """Write the model of a training checkpoint in the package's weights format; returns its sha256.

    The weights and their ``.json`` sidecar are written atomically (see :func:`save_weights`,
    which also refuses a ``.json`` path, and with ``overwrite=False`` an existing file or sidecar).
    """
    if Path(path).suffix.lower() == ".json":
        raise ValueError(
            f"path must not end in .json, got {str(path)!r}: that is the name of the metadata sidecar "
            "written next to the weights; use a .pt path"
        )
    if not overwrite:
        check_writable(path, overwrite=False)
        check_writable(Path(path).with_suffix(".json"), overwrite=False)
    data = load_checkpoint(checkpoint)
    model = _model_from_checkpoint(data)
    info = dict(meta or {})
    if data.get("format") == CHECKPOINT_FORMAT:
        info.setdefault("trained_steps", data["step"])
        info.setdefault("train_config", data["config"])
    return save_weights(model, path, meta=info, overwrite=overwrite)


class _Core(nn.Module):
    """The tensor core of a mesh net (``predict``) as a module, for tracing."""

    def __init__(self, model: MeshNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: Tensor, boxes: Tensor, valid: Tensor, cond: Tensor) -> Tensor:
        return self.model.predict(x, boxes, valid, cond)


def export_torchscript(
    model: MeshNet | str | Path, path: str | Path, *, overwrite: bool = True
) -> torch.jit.ScriptModule:
    """Trace the network's tensor core :meth:`MeshNet.predict` to TorchScript and save it.

    The traced module takes ``(x, boxes, valid, cond)`` as :meth:`MeshNet.predict` does (``x``
    ``(B, 3, *input_size)``, or ``(B, 3, 1, 1)`` zeros for a network without the ``"image"``
    input; boxes in ``[0, 1]`` coordinates; ``cond = (log(w / h), log(h' / h), log(w' / w))``)
    and returns the motion in cell units; any batch size and number of boxes. The file is
    written atomically; ``overwrite=False`` refuses to replace an existing one.
    """
    check_writable(path, overwrite=overwrite)
    if not isinstance(model, nn.Module):
        model = _model_from_checkpoint(load_checkpoint(model))
    model = model.eval()
    core = _Core(model).eval()
    b, n = 2, 3
    x = torch.rand(b, 3, *model.input_size) if "image" in model.inputs else torch.zeros(b, 3, 1, 1)
    boxes = torch.tensor([[0.1, 0.2, 0.5, 0.7], [0.4, 0.1, 0.9, 0.6], [0.0, 0.0, 0.3, 0.3]]).expand(b, n, 4)
    valid = torch.tensor([[True, True, False], [True, False, False]])
    cond = torch.tensor([[0.4, 0.0, -0.7], [0.4, 0.0, 0.4]])
    with torch.no_grad():
        traced = torch.jit.trace(core, (x, boxes.contiguous(), valid, cond), check_trace=False)
    traced = torch.jit.freeze(traced)
    atomic_write(path, lambda tmp: torch.jit.save(traced, str(tmp)), overwrite=overwrite)
    return traced  # type: ignore[no-any-return]


# ---------------------------------------------------------------------------- CLI
def _pair(kind: type, sep: str = ",") -> Any:
    def parse(text: str) -> tuple[Any, ...]:
        parts = text.lower().replace("x", sep).split(sep) if kind is int else text.split(sep)
        try:
            vals = tuple(kind(p) for p in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected two numbers like 'a{sep}b', got {text!r}") from None
        if len(vals) != 2:
            raise argparse.ArgumentTypeError(f"expected two numbers like 'a{sep}b', got {text!r}")
        return vals

    return parse


def _triple(text: str) -> tuple[float, float, float]:
    try:
        a, b, c = (float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--axes needs three probabilities 'width,height,both', got {text!r}"
        ) from None
    return a, b, c


def _cmd_train(args: argparse.Namespace) -> int:
    model: dict[str, Any] = {}
    if args.inputs:
        model["inputs"] = [s.strip() for s in args.inputs.split(",") if s.strip()]
    if args.prior is not None:
        if args.arch != "objectir_small":
            print(
                f"objectir train: --prior is an option of --arch objectir_small, not {args.arch}",
                file=sys.stderr,
            )
            return 2
        model["prior"] = args.prior
    cfg = TrainConfig(
        arch=args.arch,
        model=model,
        grid=args.grid,
        backbone_weights=args.backbone_weights,
        coco=args.coco,
        coco_images=args.coco_images,
        folders=list(args.folder or []),
        folder_boxes=args.folder_boxes,
        skimage=args.skimage,
        synthetic=args.synthetic,
        source_weights=args.source_weights,
        box_cache=args.box_cache,
        input_size=args.input_size,
        input_aspects=args.input_aspects,
        crop=args.crop,
        box_area=args.box_area,
        batch_size=args.batch_size,
        lr=args.lr,
        lr_decay=args.lr_decay,
        lr_decay_steps=args.lr_decay_steps,
        ratios=args.ratios,
        enlarge_ratios=args.enlarge_ratios,
        enlarge_prob=args.enlarge_prob,
        axes=args.axes,
        lambda_o=args.lambda_o,
        lambda_g=args.lambda_g,
        lambda_b=args.lambda_b,
        paper_weight=args.paper_weight,
        distill=args.distill,
        distill_target=args.distill_target,
        axis_weight=args.axis_loss,
        aspect=args.aspect,
        max_steps=args.max_steps,
        seed=args.seed,
        workers=args.workers,
        out=args.out,
        checkpoint_every=args.checkpoint_every,
        log_every=args.log_every,
        val_every=args.val_every,
        resume=args.resume,
        tensorboard=args.tensorboard,
        device=args.device,
        threads=args.threads,
        check_sync=args.check_sync,
        quiet=args.quiet,
        force=args.force,
    )
    try:
        summary = train(cfg)
    except FileExistsError as err:
        print(f"objectir train: {err}", file=sys.stderr)
        return 1
    if int(os.environ.get("RANK", "0")) == 0 and not args.quiet:
        print(
            f"objectir train: {summary['steps']} steps in {summary['seconds']} s; "
            f"checkpoint {Path(cfg.out) / 'last.pt'}"
        )
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    out = Path(args.output)
    targets = [out, out.with_suffix(".json")] if args.format == "weights" else [out]
    if args.format == "weights" and out.suffix.lower() == ".json":
        print(
            f"objectir export: -o {out} ends in .json, the name of the metadata sidecar written next to "
            f"the weights; use -o {out.with_suffix('.pt')}",
            file=sys.stderr,
        )
        return 2
    existing = [str(t) for t in targets if t.exists()]
    if existing and not args.force:
        print(f"objectir export: refusing to overwrite {', '.join(existing)}; pass --force", file=sys.stderr)
        return 1
    try:
        for t in targets:
            check_writable(t)
        if args.format == "weights":
            try:
                meta = json.loads(Path(args.meta).read_text()) if args.meta else None
            except (OSError, json.JSONDecodeError) as err:
                raise ValueError(f"--meta: cannot read {args.meta}: {err}") from None
            if meta is not None and not isinstance(meta, dict):
                raise ValueError(f"--meta: {args.meta} must hold a JSON object")
            digest = export_weights(args.checkpoint, out, meta=meta, overwrite=args.force)
            print(f"objectir export: {out} (sha256 {digest}) and {out.with_suffix('.json')}")
        else:
            export_torchscript(args.checkpoint, out, overwrite=args.force)
            print(f"objectir export: TorchScript core of {args.checkpoint} -> {out}")
    except (ValueError, OSError) as err:
        print(f"objectir export: {err}", file=sys.stderr)
        return 2
    return 0


def register(subparsers: Any) -> None:
    """Add ``objectir train`` and ``objectir export`` to the CLI."""
    d = TrainConfig()
    p = subparsers.add_parser(
        "train",
        help="train a mesh network (the paper's recipe by default; runs under torchrun too)",
        description="Train an Object-IR mesh network. Defaults: the paper's recipe (Sec. 4.2).",
    )
    g = p.add_argument_group("model")
    g.add_argument("--arch", default=d.arch, choices=("objectir_net", "objectir_small"))
    g.add_argument("--inputs", help="comma-separated network inputs among image, boxes, ratio")
    g.add_argument(
        "--prior",
        choices=["paper", "axis"],
        help="objectir_small's rest-length prior: the paper's uniform scale or the axis-aligned objective",
    )
    g.add_argument("--grid", type=_pair(int), default=d.grid, help="mesh quads UxV (default 8x8)")
    g.add_argument("--backbone-weights", help="torchvision ResNet-50 state dict (.pth) for objectir_net")
    g = p.add_argument_group("data")
    g.add_argument("--coco", help="COCO annotation file (instances_*.json)")
    g.add_argument("--coco-images", help="image folder of the COCO file")
    g.add_argument("--folder", action="append", help="image folder (repeatable)")
    g.add_argument(
        "--folder-boxes",
        default=d.folder_boxes,
        help="boxes of the folders: random, a detector name, or a JSON file",
    )
    g.add_argument("--box-cache", help="folder for cached detector boxes (default ~/.cache/objectir/boxes)")
    g.add_argument("--skimage", action="store_true", help="add the skimage.data photos (generated boxes)")
    g.add_argument(
        "--synthetic", type=int, default=0, metavar="N", help="add N generated scenes with known boxes"
    )
    g.add_argument(
        "--source-weights",
        type=lambda s: [float(t) for t in s.split(",")],
        help="sampling weights per source",
    )
    g = p.add_argument_group("recipe")
    g.add_argument(
        "--input-size", type=_pair(int), default=d.input_size, help="training input HxW (default 224x224)"
    )
    g.add_argument(
        "--input-aspects", type=_pair(float), help="draw the input aspect w/h in LO,HI (same area)"
    )
    g.add_argument(
        "--crop", type=_pair(float), default=d.crop, help="random crop area fraction LO,HI (default 1,1)"
    )
    g.add_argument("--box-area", type=_pair(float), default=d.box_area, help="kept box area fractions LO,HI")
    g.add_argument("--batch-size", type=int, default=d.batch_size)
    g.add_argument("--lr", type=float, default=d.lr)
    g.add_argument("--lr-decay", type=float, default=d.lr_decay, help="factor per --lr-decay-steps")
    g.add_argument("--lr-decay-steps", type=int, default=d.lr_decay_steps)
    g.add_argument(
        "--ratios", type=_pair(float), default=d.ratios, help="reduction ratios LO,HI (default 0.25,0.5)"
    )
    g.add_argument("--enlarge-ratios", type=_pair(float), help="enlargement ratios LO,HI (e.g. 1.1,2)")
    g.add_argument(
        "--enlarge-prob", type=float, default=0.5, help="share of enlargement batches (with --enlarge-ratios)"
    )
    g.add_argument("--axes", type=_triple, default=d.axes, help="probabilities of width,height,both resizing")
    g.add_argument("--lambda-o", type=float, default=d.lambda_o)
    g.add_argument("--lambda-g", type=float, default=d.lambda_g)
    g.add_argument("--lambda-b", type=float, default=d.lambda_b)
    g.add_argument(
        "--paper-weight", type=float, default=d.paper_weight, help="weight of the paper's objective"
    )
    g.add_argument(
        "--distill", type=float, default=d.distill, help="weight of distillation to the solver's mesh"
    )
    g.add_argument(
        "--distill-target",
        choices=list(DISTILL_TARGETS),
        default=d.distill_target,
        help="mesh to distil: the Object-IR solver's or the axis-aligned method's",
    )
    g.add_argument(
        "--axis-loss",
        type=float,
        default=d.axis_weight,
        help="weight of the axis loss (kept axis keeps its scale, straight grid lines)",
    )
    g.add_argument("--aspect", type=float, default=d.aspect, help="weight of the boxes' distortion error")
    g = p.add_argument_group("run")
    g.add_argument("--max-steps", type=int, default=d.max_steps)
    g.add_argument("--seed", type=int, default=d.seed)
    g.add_argument("--workers", type=int, default=d.workers, help="data-loading processes per rank")
    g.add_argument("--out", default=d.out, help="output folder (checkpoints, log.csv)")
    g.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    g.add_argument("--log-every", type=int, default=d.log_every)
    g.add_argument("--val-every", type=int, default=d.val_every)
    g.add_argument("--resume", help="'auto' (OUT/last.pt if present) or a checkpoint")
    g.add_argument("--tensorboard", action="store_true")
    g.add_argument("--device", default=d.device)
    g.add_argument("--threads", type=int)
    g.add_argument("--check-sync", action="store_true", help="compare parameters across ranks at the end")
    g.add_argument("-q", "--quiet", action="store_true")
    g.add_argument("--force", action="store_true", help="start over in an --out that holds an earlier run")
    p.set_defaults(func=_cmd_train)

    e = subparsers.add_parser("export", help="export a trained model (weights file or TorchScript)")
    e.add_argument("checkpoint", help="training checkpoint (last.pt) or weights file")
    e.add_argument(
        "-o",
        "--output",
        required=True,
        help="output file (weights: also writes its .json sidecar next to it)",
    )
    e.add_argument("--format", default="weights", choices=("weights", "torchscript"))
    e.add_argument("--meta", help="JSON of metadata for the weights file (licence, data, recipe, metrics)")
    e.add_argument("--force", action="store_true", help="overwrite an existing output (and sidecar)")
    e.set_defaults(func=_cmd_export)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m objectir.train.loop ...`` = ``objectir train ...``."""
    parser = argparse.ArgumentParser(prog="objectir")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["train", *(argv if argv is not None else sys.argv[1:])])
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
