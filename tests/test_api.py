"""The public API: names listed in objectir.__all__ stay there."""

from __future__ import annotations

import objectir

#: Public names users rely on; removing one must be a deliberate, changelogged decision.
EXPECTED = {
    "BoundaryLoss", "FoldLoss", "GeometricLoss", "ImageSpec", "Mesh", "ObjectIRLoss", "ObjectLoss",
    "RetargetResult", "Retargeter", "ShapeError", "SolverConfig", "Warper", "__version__", "as_boxes",
    "boundary_loss",
    "distortion_error", "edge_weights", "fold_loss", "from_tensor", "geometric_loss", "map_boxes",
    "map_points", "object_loss", "repair_folds", "retarget", "scale_retention", "solve_mesh", "target_size",
    "to_tensor", "warp_image",
}  # fmt: skip


def test_expected_names_exported() -> None:
    """Every expected public name is in __all__ and importable from objectir."""
    missing = EXPECTED - set(objectir.__all__)
    assert not missing, f"removed from objectir.__all__: {sorted(missing)}"
    for name in EXPECTED:
        assert hasattr(objectir, name), name


def test_all_names_resolve() -> None:
    """Everything in __all__ exists (no stale names)."""
    for name in objectir.__all__:
        assert hasattr(objectir, name), name


def test_errors_subclass_builtins() -> None:
    """ShapeError is a ValueError, so one except ValueError catches bad input."""
    assert issubclass(objectir.ShapeError, ValueError)


def test_version_string() -> None:
    """__version__ comes from the installed metadata."""
    assert isinstance(objectir.__version__, str) and objectir.__version__[0].isdigit()
