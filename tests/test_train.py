"""Tests of objectir.train: datasets, the loop, checkpoints, distributed runs, export, the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from objectir.axis import AxisConfig, solve_axis_mesh
from objectir.cli import main as cli_main
from objectir.losses import axis_loss
from objectir.mesh import Mesh
from objectir.models import load_checkpoint, load_model
from objectir.solver import SolverConfig, solve_mesh
from objectir.train import (
    CocoBoxes,
    StepBatches,
    SyntheticScenes,
    TrainConfig,
    TrainingSamples,
    axis_target,
    collate,
    filter_boxes,
    random_boxes,
    solver_target,
    train,
)
from objectir.train.loop import _spec_kwargs


def _tiny_folder(root: Path, n: int = 4, size: tuple[int, int] = (40, 56)) -> Path:
    """A handful of generated images with a boxes JSON: the training set of the loop tests."""
    root.mkdir(parents=True, exist_ok=True)
    table = {}
    scenes = SyntheticScenes(n)
    for i in range(n):
        img, boxes = scenes.render(i, size, np.random.default_rng(i))
        while len(boxes) == 0:  # every image gets objects
            img, boxes = scenes.render(i, size, np.random.default_rng(100 + i))
        Image.fromarray(img.permute(1, 2, 0).numpy()).save(root / f"img{i}.png")
        table[f"img{i}.png"] = boxes.tolist()
    (root / "boxes.json").write_text(json.dumps(table))
    return root


def load_model_from_run(path: Path):
    """The network of a training checkpoint, in eval mode."""
    from objectir.train.loop import _model_from_checkpoint

    return _model_from_checkpoint(load_checkpoint(path)).eval()


def _cfg(tmp: Path, **kw) -> TrainConfig:
    base = dict(
        arch="objectir_small",
        folders=[str(_tiny_folder(tmp / "data"))],
        folder_boxes=str(tmp / "data" / "boxes.json"),
        input_size=(32, 48),
        batch_size=4,
        ratios=(0.5, 0.5),
        box_area=(0.01, 0.9),
        lr=1e-3,
        max_steps=20,
        log_every=5,
        checkpoint_every=10,
        out=str(tmp / "run"),
        threads=1,
        quiet=True,
    )
    base.update(kw)
    return TrainConfig(**base)


class TestDatasets:
    def test_filter_boxes(self) -> None:
        """Boxes are clipped, then kept when their area lies in [min_area, max_area] of the image."""
        b = filter_boxes(
            np.array([[-10, 0, 40, 50], [0, 0, 2, 2], [0, 0, 100, 60]]), (100, 100), max_area=0.5
        )
        assert b.tolist() == [[0.0, 0.0, 40.0, 50.0]]

    def test_random_boxes_inside(self) -> None:
        """Generated boxes lie inside the image with positive sizes."""
        rng = np.random.default_rng(0)
        for _ in range(50):
            b = random_boxes(rng, (60, 80))
            assert ((b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])).all()
            assert (b >= 0).all() and (b[:, 2] <= 80 + 1e-9).all() and (b[:, 3] <= 60 + 1e-9).all()

    def test_coco_reading_and_filter(self, tmp_path) -> None:
        """A hand-made COCO file: xywh -> xyxy, crowd skipped, empty images and big boxes dropped."""
        for name, size in (
            ("a.jpg", (50, 100)),
            ("b.jpg", (50, 100)),
            ("c.jpg", (40, 40)),
            ("d.jpg", (40, 40)),
        ):
            Image.fromarray(np.zeros((*size, 3), np.uint8)).save(tmp_path / name)
        ann = {
            "images": [
                {"id": 1, "file_name": "a.jpg", "width": 100, "height": 50},
                {"id": 2, "file_name": "b.jpg", "width": 100, "height": 50},
                {"id": 3, "file_name": "c.jpg", "width": 40, "height": 40},
                {"id": 4, "file_name": "d.jpg", "width": 40, "height": 40},
            ],
            "annotations": [
                {"id": 1, "image_id": 1, "bbox": [10, 5, 20, 30], "category_id": 1, "iscrowd": 0},
                {"id": 2, "image_id": 1, "bbox": [50, 10, 10, 10], "category_id": 3, "iscrowd": 0},
                {"id": 3, "image_id": 1, "bbox": [0, 0, 100, 50], "category_id": 1, "iscrowd": 1},
                {"id": 4, "image_id": 2, "bbox": [0, 0, 90, 40], "category_id": 1, "iscrowd": 0},
                {"id": 5, "image_id": 4, "bbox": [5, 5, 10, 10], "category_id": 2, "iscrowd": 0},
            ],
            "categories": [{"id": 1, "name": "person"}, {"id": 2, "name": "cat"}, {"id": 3, "name": "car"}],
        }
        (tmp_path / "instances_tiny.json").write_text(json.dumps(ann))
        ds = CocoBoxes(tmp_path / "instances_tiny.json", tmp_path)
        assert [p.name for p in ds.files] == ["a.jpg", "d.jpg"]
        assert ds.boxes[0].tolist() == [[10.0, 5.0, 30.0, 35.0], [50.0, 10.0, 60.0, 20.0]]
        img, boxes = ds.get(0, np.random.default_rng(0))
        assert tuple(img.shape) == (3, 50, 100) and img.dtype == torch.uint8
        assert boxes.tolist() == ds.boxes[0].tolist()  # kept at full size: no rescaling
        assert len(CocoBoxes(tmp_path / "instances_tiny.json", tmp_path, paper_filter=False)) == 4
        with pytest.raises(ValueError, match="COCO"):
            (tmp_path / "bad.json").write_text("[1, 2]")
            CocoBoxes(tmp_path / "bad.json", tmp_path)

    def test_step_batches_deterministic(self) -> None:
        """A step's keys depend only on (seed, step, rank): same ratio on all ranks, different items."""
        spec = _spec_kwargs(TrainConfig(ratios=(0.3, 0.9), enlarge_ratios=(1.1, 2.0), axes=(1, 1, 1)))
        a = StepBatches(
            [10, 5], weights=None, batch_size=4, start=0, stop=3, seed=1, rank=0, world=2, spec=spec
        )
        b = StepBatches(
            [10, 5], weights=None, batch_size=4, start=0, stop=3, seed=1, rank=1, world=2, spec=spec
        )
        assert a.batch(2) == a.batch(2) == list(a)[2]
        assert a.batch(2)[0][2:6] == b.batch(2)[0][2:6]  # sizes shared across ranks
        assert a.batch(2) != b.batch(2)
        assert len({k[2:6] for k in a.batch(1)}) == 1  # one size per batch

    def test_samples_and_collate(self) -> None:
        """Samples have the batch input size; collate pads boxes with a mask; targets have the grid shape."""
        ds = TrainingSamples([SyntheticScenes(8)], grid=(4, 4), distill=True)
        keys = [(0, i, 30, 40, 30, 20, i) for i in range(3)]
        batch = collate([ds[k] for k in keys])
        assert batch["image"].shape == (3, 3, 30, 40) and batch["out_size"] == (30, 20)
        assert batch["boxes"].shape[:2] == batch["valid"].shape and batch["target"].shape == (3, 5, 5, 2)

    @pytest.mark.parametrize("out_size", [(40, 30), (40, 70), (25, 60)])
    def test_solver_target_is_the_solver_mesh(self, out_size: tuple[int, int]) -> None:
        """The distillation target is the solver least-squares M_f (target, or source scaled if enlarging)."""
        boxes = torch.tensor([[5.0, 5.0, 25.0, 30.0], [30.0, 10.0, 50.0, 35.0]])
        t = solver_target(boxes, (40, 60), out_size, (4, 4))
        src, tgt, _ = solve_mesh(torch.zeros(1, 1, 40, 60), boxes, out_size, (4, 4), SolverConfig(steps=0))
        h2, w2 = out_size
        m_f = src.scale_to(h2, w2) if h2 * w2 > 40 * 60 else tgt
        expect = (m_f.motion()[0] / torch.tensor([w2 / 4, h2 / 4])).float()
        torch.testing.assert_close(t, expect, atol=1e-4, rtol=0)


class TestAxisTarget:
    @pytest.mark.parametrize("out_size", [(40, 30), (40, 90), (25, 60), (30, 45)])
    def test_is_the_axis_mesh_on_the_grid(self, out_size: tuple[int, int]) -> None:
        """Every grid vertex goes where the axis method's column (row) map sends it; an
        enlargement is the inverse map at the rigid output vertices, scaled to the output."""
        boxes = torch.tensor([[5.0, 5.0, 25.0, 30.0], [30.0, 10.0, 50.0, 35.0]])
        h2, w2 = out_size
        t = axis_target(boxes, (40, 60), out_size, (4, 4))
        src, tgt, _ = solve_axis_mesh(
            torch.zeros(1, 1, 40, 60), boxes.double(), out_size, AxisConfig(crop=0.0)
        )
        sx, tx = src.vertices[0, 0, :, 0].numpy(), tgt.vertices[0, 0, :, 0].numpy()
        sy, ty = src.vertices[0, :, 0, 1].numpy(), tgt.vertices[0, :, 0, 1].numpy()
        gx, gy = np.linspace(0, w2, 5), np.linspace(0, h2, 5)
        if h2 * w2 > 40 * 60:
            px, py = np.interp(gx, tx, sx) * w2 / 60, np.interp(gy, ty, sy) * h2 / 40
        else:
            px, py = np.interp(np.linspace(0, 60, 5), sx, tx), np.interp(np.linspace(0, 40, 5), sy, ty)
        m_f = Mesh.rigid(h2, w2, (4, 4)).deform(t[None] * torch.tensor([w2 / 4, h2 / 4]))
        np.testing.assert_allclose(m_f.vertices[0, 2, :, 0].numpy(), px, atol=1e-4)
        np.testing.assert_allclose(m_f.vertices[0, :, 2, 1].numpy(), py, atol=1e-4)
        rigid_in = Mesh.rigid(40, 60, (4, 4))
        pair = (m_f.scale_to(40, 60), Mesh.rigid(h2, w2, (4, 4))) if h2 * w2 > 2400 else (rigid_in, m_f)
        assert axis_loss(*pair).item() < 1e-10  # the target keeps the kept axis, lines straight

    def test_no_boxes_is_plain_scaling_and_boxes_keep_their_width(self) -> None:
        assert axis_target(torch.zeros(0, 4), (40, 60), (40, 30), (4, 4)).abs().max() < 1e-6
        t = axis_target(torch.tensor([[0.0, 0.0, 15.0, 40.0]]), (40, 60), (40, 30), (4, 4))
        # the box (the first 15 px, a quarter) keeps (nearly) its 15 px: 2 output cells of 7.5 px
        assert t[0, 1, 0].item() + 1 == pytest.approx(2.0, abs=0.05)
        assert t[..., 1].abs().max() == 0  # rows keep their height
        with pytest.raises(ValueError, match="crop=0"):
            axis_target(torch.zeros(0, 4), (40, 60), (40, 30), (4, 4), AxisConfig())
        with pytest.raises(ValueError, match=r"zoom=1\.2"):  # a zoom would crop rows of the input
            axis_target(torch.zeros(0, 4), (40, 60), (40, 90), (4, 4), AxisConfig(crop=0.0, zoom=1.2))

    def test_samples_carry_the_chosen_target(self) -> None:
        ds = TrainingSamples([SyntheticScenes(4)], grid=(4, 4), distill=True, distill_target="axis")
        s = ds[(0, 1, 30, 40, 30, 20, 1)]
        torch.testing.assert_close(s["target"], axis_target(s["boxes"], (30, 40), (30, 20), (4, 4)))
        with pytest.raises(ValueError, match="distill_target"):
            TrainingSamples([SyntheticScenes(4)], distill_target="seams")
        with pytest.raises(ValueError, match="distill_target"):
            TrainConfig(distill_target="seams")

    @pytest.mark.slow
    def test_axis_recipe_trains_and_keeps_rows(self, tmp_path) -> None:
        """A few steps of the shipped recipe (axis prior, axis target, axis loss) run; the trained
        network keeps every row's height in a width change and its loss falls."""
        cfg = _cfg(
            tmp_path,
            model={"prior": "axis"},
            distill=1.0,
            distill_target="axis",
            axis_weight=1.0,
            paper_weight=0.0,
            max_steps=20,
        )
        summary = train(cfg)
        assert np.mean(summary["last_losses"]) < np.mean(summary["first_losses"])
        net = load_model_from_run(tmp_path / "run" / "last.pt")
        boxes = torch.tensor([[[4.0, 4.0, 20.0, 28.0]]])
        with torch.no_grad():
            motion = net(torch.rand(1, 3, 32, 48), (32, 24), boxes)
        assert motion[..., 1].abs().max() == 0


class TestTrainLoop:
    @pytest.mark.slow
    def test_twenty_steps_loss_falls(self, tmp_path) -> None:
        """20 steps of the paper's recipe (ObjectIRNet, Adam 1e-4) on a tiny image: the loss falls."""
        data = _tiny_folder(tmp_path / "one", n=1)
        cfg = _cfg(
            tmp_path,
            arch="objectir_net",
            model={"input_size": [64, 64]},
            lr=1e-4,
            folders=[str(data)],
            folder_boxes=str(data / "boxes.json"),
        )
        summary = train(cfg)
        first, last = np.mean(summary["first_losses"]), np.mean(summary["last_losses"])
        assert last < 0.9 * first, (first, last)
        run = tmp_path / "run"
        rows = (run / "log.csv").read_text().strip().splitlines()
        assert rows[0].startswith("step,lr,total") and len(rows) == 1 + 4
        ckpt = load_checkpoint(run / "last.pt")
        assert ckpt["step"] == 20 and ckpt["config"]["arch"] == "objectir_net"
        assert json.loads((run / "summary.json").read_text())["steps"] == 20

    @pytest.mark.slow
    def test_resume_equals_uninterrupted(self, tmp_path) -> None:
        """Stopping at step 3 and resuming to 6 gives exactly the state of 6 uninterrupted steps."""
        kw = dict(distill=1.0, enlarge_ratios=(1.2, 1.6), ratios=(0.4, 0.8), checkpoint_every=3)
        train(_cfg(tmp_path / "a", max_steps=6, **kw))
        train(_cfg(tmp_path / "b", max_steps=3, **kw))
        train(_cfg(tmp_path / "b", max_steps=6, resume="auto", **kw))
        a = load_checkpoint(tmp_path / "a" / "run" / "last.pt")
        b = load_checkpoint(tmp_path / "b" / "run" / "last.pt")
        assert a["step"] == b["step"] == 6
        for k in a["model"]:
            torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
        assert a["scheduler"]["last_epoch"] == b["scheduler"]["last_epoch"]
        sa, sb = a["optimizer"]["state"], b["optimizer"]["state"]
        assert all(torch.equal(sa[i]["exp_avg"], sb[i]["exp_avg"]) for i in sa)

    def test_bad_config(self, tmp_path) -> None:
        """Bad ratios or no data raise ValueError."""
        with pytest.raises(ValueError, match="ratios"):
            TrainConfig(ratios=(0.5, 1.5))
        with pytest.raises(ValueError, match="data"):
            train(TrainConfig(arch="objectir_small", max_steps=1, out=str(tmp_path), quiet=True))


@pytest.mark.slow
def test_ddp_two_gloo_processes(tmp_path) -> None:
    """torchrun with 2 Gloo processes on the CPU: both ranks hold identical parameters after 3 steps."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
        "-m", "objectir", "train", "--arch", "objectir_small", "--synthetic", "16", "--input-size", "32x32",
        "--batch-size", "2", "--max-steps", "3", "--lr", "1e-3", "--distill", "1", "--check-sync",
        "--threads", "1", "--out", str(tmp_path / "ddp"), "-q",
    ]  # fmt: skip
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "ddp" / "summary.json").read_text())
    assert summary["world_size"] == 2 and summary["steps"] == 3
    assert summary["max_param_diff"] == 0.0
    assert load_checkpoint(tmp_path / "ddp" / "last.pt")["step"] == 3


class TestCli:
    @pytest.mark.filterwarnings("ignore:`torch.jit:DeprecationWarning")
    def test_train_and_export(self, tmp_path, capsys) -> None:
        """objectir train runs; objectir export writes a loadable weights file and a TorchScript core."""
        data = _tiny_folder(tmp_path / "data", n=2, size=(24, 32))
        args = ["train", "--arch", "objectir_small", "--folder", str(data), "--folder-boxes"]
        args += [str(data / "boxes.json"), "--input-size", "24x32", "--batch-size", "2", "--max-steps", "2"]
        rc = cli_main([*args, "--out", str(tmp_path / "run"), "-q"])
        assert rc == 0
        ckpt = tmp_path / "run" / "last.pt"
        assert cli_main(["export", str(ckpt), "-o", str(tmp_path / "w.pt")]) == 0
        meta = json.loads((tmp_path / "w.json").read_text())
        assert meta["trained_steps"] == 2 and len(meta["sha256"]) == 64
        net = load_model(str(tmp_path / "w.pt"))
        assert net(torch.rand(1, 3, 24, 32), (24, 16)).shape == (1, 9, 9, 2)
        assert (
            cli_main(["export", str(ckpt), "-o", str(tmp_path / "core.ts"), "--format", "torchscript"]) == 0
        )
        assert (tmp_path / "core.ts").stat().st_size > 0

    def test_refuses_to_start_over_an_earlier_run(self, tmp_path, capsys) -> None:
        """A new run into an --out that holds last.pt is refused (exit 1, checkpoint kept) unless
        --resume auto or --force."""
        data = _tiny_folder(tmp_path / "data", n=2, size=(24, 32))
        args = ["train", "--arch", "objectir_small", "--folder", str(data), "--folder-boxes"]
        args += [str(data / "boxes.json"), "--input-size", "24x32", "--batch-size", "2", "--max-steps", "1"]
        args += ["--out", str(tmp_path / "run"), "-q"]
        assert cli_main(args) == 0
        before = (tmp_path / "run" / "last.pt").read_bytes()
        assert cli_main(args) == 1
        err = capsys.readouterr().err
        assert err.startswith("objectir train:") and "--resume auto" in err and "--force" in err
        assert (tmp_path / "run" / "last.pt").read_bytes() == before
        assert cli_main([*args, "--force"]) == 0

    def test_prior_needs_the_small_network(self, tmp_path, capsys) -> None:
        """--prior is an option of objectir_small: with objectir_net it exits 2 and says so."""
        rc = cli_main(
            ["train", "--arch", "objectir_net", "--prior", "axis", "--synthetic", "2", "--out", str(tmp_path)]
        )
        assert rc == 2 and "--prior" in capsys.readouterr().err

    def test_export_missing_file(self, tmp_path, capsys) -> None:
        """Exporting a missing checkpoint fails with exit code 2 and a message."""
        assert cli_main(["export", str(tmp_path / "nope.pt"), "-o", str(tmp_path / "w.pt")]) == 2
        assert "does not exist" in capsys.readouterr().err
