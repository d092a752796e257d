"""Tests for objectir.methods: the registry of retargeting methods and baselines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import objectir
import objectir.methods as registry
from objectir import Mesh
from objectir.evaluation.methods import available_methods, label, run_method
from objectir.methods import Method, get_method, method_names, register_method, resolve_method

DOCS = Path(__file__).parents[1] / "docs" / "retargeting.md"


def _plan_rigid(r: objectir.Retargeter, job: registry.PlanJob) -> tuple[Mesh, Mesh, dict]:
    (h, w), (h2, w2), b = job.in_size, job.size, job.image.shape[0]
    job.info["method"] = "test-rigid"
    return Mesh.rigid(h, w, r.grid, batch=b), Mesh.rigid(h2, w2, r.grid, batch=b), job.info


@pytest.fixture
def rigid_method(monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setattr(registry, "_METHODS", dict(registry._METHODS))
    register_method(
        Method("test-rigid", "rigid test", "rigid meshes", detect_label="rigid, det", plan=_plan_rigid)
    )
    return "test-rigid"


class TestRegistry:
    def test_builtins(self) -> None:
        """The built-in methods are registered in their documented order."""
        assert method_names() == ("auto", "axis", "solver", "scale", "net", "net+refine")
        assert objectir.retarget.__module__ == "objectir.retarget"

    def test_docs_table(self) -> None:
        """docs/retargeting.md holds the registry's table verbatim."""
        assert registry.methods_table() in DOCS.read_text(encoding="utf-8")

    def test_unknown(self) -> None:
        """An unknown name raises ValueError naming the registered methods."""
        with pytest.raises(ValueError, match="method must be one of 'auto'"):
            get_method("magic")

    def test_duplicate(self, rigid_method: str) -> None:
        """Registering a taken name raises unless replace=True."""
        m = get_method(rigid_method)
        with pytest.raises(ValueError, match="already registered"):
            register_method(m)
        assert register_method(m, replace=True) is m

    def test_needs_planner(self) -> None:
        """A method without a planner or an alias is refused."""
        with pytest.raises(ValueError, match="planner"):
            register_method(Method("nothing", "x", "x"))
        with pytest.raises(TypeError, match="Method"):
            register_method("auto")  # type: ignore[arg-type]

    def test_auto_resolves(self) -> None:
        """auto runs the axis method without a model and the model with one."""
        import torch

        assert resolve_method("auto", objectir.Retargeter(detector=None)).name == "axis"
        assert resolve_method("auto", objectir.Retargeter(torch.nn.Identity(), detector=None)).name == "net"

    def test_new_method_everywhere(self, rigid_method: str) -> None:
        """One registration makes a method run in retarget() and objectir eval, under its label."""
        img = np.zeros((20, 30, 3), np.uint8)
        res = objectir.retarget(img, 0.5, boxes=[], method=rigid_method, return_result=True)
        assert res.image.shape == (20, 15, 3) and res.method == "test-rigid"
        assert available_methods()[rigid_method] is None
        assert label(rigid_method + "+det") == "rigid, det"
        out = run_method(rigid_method, img, 0.5, np.array([[0.0, 0.0, 10.0, 10.0]]))
        assert out.boxes.tolist() == [[0.0, 0.0, 5.0, 10.0]]

    def test_baseline_labels(self) -> None:
        """Baselines register the same way and keep their report labels."""
        assert registry.baseline_names() == ("scale", "crop", "sc", "lqr")
        assert (
            label("scale") == "SCL (scaling)" and label("auto") == "objectir default (auto), annotated boxes"
        )
