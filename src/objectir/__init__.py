"""objectir: content-aware image retargeting by object-preserving mesh warping (Object-IR).

Example:
    >>> import numpy as np, objectir
    >>> img = np.zeros((60, 90, 3), dtype=np.uint8)
    >>> objectir.retarget(img, 0.5, boxes=[]).shape
    (60, 45, 3)
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from ._checks import ShapeError, as_boxes
from ._convert import ImageSpec, from_tensor, to_tensor
from .losses import (
    AxisLoss,
    BoundaryLoss,
    FoldLoss,
    GeometricLoss,
    ObjectIRLoss,
    ObjectLoss,
    axis_loss,
    boundary_loss,
    edge_weights,
    fold_loss,
    geometric_loss,
    object_loss,
)
from .mesh import Mesh, repair_folds
from .metrics import distortion_error, scale_retention
from .retarget import Retargeter, RetargetResult, retarget, target_size
from .solver import SolverConfig, solve_mesh
from .warp import Warper, map_boxes, map_points, warp_image

try:
    __version__ = version("objectir")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = [
    "AxisLoss",
    "BoundaryLoss",
    "FoldLoss",
    "GeometricLoss",
    "ImageSpec",
    "Mesh",
    "ObjectIRLoss",
    "ObjectLoss",
    "RetargetResult",
    "Retargeter",
    "ShapeError",
    "SolverConfig",
    "Warper",
    "__version__",
    "as_boxes",
    "axis_loss",
    "boundary_loss",
    "distortion_error",
    "edge_weights",
    "fold_loss",
    "from_tensor",
    "geometric_loss",
    "map_boxes",
    "map_points",
    "object_loss",
    "repair_folds",
    "retarget",
    "scale_retention",
    "solve_mesh",
    "target_size",
    "to_tensor",
    "warp_image",
]
