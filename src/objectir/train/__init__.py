"""Training of the mesh networks: ``objectir train`` and ``objectir export``.

See :mod:`objectir.train.loop` (the loop, checkpoints, distributed runs, export) and
:mod:`objectir.train.datasets` (COCO, image folders, ``skimage.data``, generated scenes);
``docs/training.md`` has the recipes.
"""

from __future__ import annotations

from .datasets import (
    CocoBoxes,
    ImageFolderBoxes,
    SkimagePhotos,
    StepBatches,
    SyntheticScenes,
    TrainingSamples,
    axis_target,
    collate,
    filter_boxes,
    random_boxes,
    solver_target,
)
from .loop import (
    TrainConfig,
    build_sources,
    export_torchscript,
    export_weights,
    register,
    save_checkpoint,
    train,
    train_step_losses,
)

__all__ = [
    "CocoBoxes",
    "ImageFolderBoxes",
    "SkimagePhotos",
    "StepBatches",
    "SyntheticScenes",
    "TrainConfig",
    "TrainingSamples",
    "axis_target",
    "build_sources",
    "collate",
    "export_torchscript",
    "export_weights",
    "filter_boxes",
    "random_boxes",
    "register",
    "save_checkpoint",
    "solver_target",
    "train",
    "train_step_losses",
]
