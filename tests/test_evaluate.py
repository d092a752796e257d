"""Tests for objectir.evaluate: the evaluation harness and ``objectir eval``."""

from __future__ import annotations

import argparse
import csv
import importlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import objectir.evaluate as ev
import objectir.evaluation.methods as ev_methods
import objectir.evaluation.runner as ev_runner
import objectir.methods as registry
from objectir.evaluate import available_methods, evaluate, load_dataset, load_published, run_method

# three generated images, widths divisible by 4 so every ratio gives a whole-pixel width
IMAGES = {
    "a.png": ((32, 48), [[4, 4, 20, 28], [28, 6, 44, 18]]),
    "b.png": ((40, 64), [[20, 10, 44, 34]]),
    "c.jpg": ((36, 56), [[2, 2, 12, 30], [30, 8, 52, 32]]),
}
# hand-made published results, boxes aligned with the inputs' (None: the object is gone)
PUBLISHED = [
    {
        "file": "baselines/a_0.50_toy.png",
        "input": "images/a.png",
        "method": "toy",
        "width_ratio": 0.5,
        "boxes": [[2, 4, 10, 28], None],
        "partial": [],
    },  # errors 0.5 and 1 -> 0.75
    {
        "file": "baselines/b_0.50_toy.png",
        "input": "images/b.png",
        "method": "toy",
        "width_ratio": 0.5,
        "boxes": [[10, 10, 34, 34]],
        "partial": [],
    },  # error 0
]


def make_dataset(root: Path, published: bool = True) -> Path:
    (root / "images").mkdir(parents=True)
    rng = np.random.default_rng(0)
    entries = []
    for name, ((h, w), boxes) in IMAGES.items():
        Image.fromarray((rng.random((h, w, 3)) * 255).astype(np.uint8)).save(root / "images" / name)
        entries.append(
            {
                "file": f"images/{name}",
                "width": w,
                "height": h,
                "boxes": [{"label": "thing", "xyxy": b, "large": False} for b in boxes],
            }
        )
    baselines = [
        {
            "input": p["input"],
            "file": p["file"],
            "method": "toy",
            "width_ratio": 0.5,
            "width": 24 if "a_" in p["file"] else 32,
            "height": 32 if "a_" in p["file"] else 40,
        }
        for p in PUBLISHED
    ]
    (root / "annotations.json").write_text(json.dumps({"images": entries, "baselines": baselines}))
    if published:
        (root / "baseline_boxes.json").write_text(json.dumps({"baselines": PUBLISHED}))
    return root


@pytest.fixture
def data(tmp_path: Path) -> Path:
    return make_dataset(tmp_path / "data")


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> ev.EvalReport:
    root = make_dataset(tmp_path_factory.mktemp("eval") / "data")
    return evaluate(
        root, methods=["scale", "crop"], ratios=(0.5, 0.75, 1.25, 1.5, 1.75), published=True, progress=False
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="objectir")
    ev.register(p.add_subparsers(dest="command", required=True))
    return p


def cli(*argv: str) -> int:
    args = parser().parse_args(["eval", *argv])
    return int(args.func(args))


class TestLoadDataset:
    def test_retarget_dev_format(self, data: Path) -> None:
        """annotations.json of the retarget-dev format gives one Sample per image with its boxes."""
        samples = load_dataset(data)
        assert [s.name for s in samples] == ["a.png", "b.png", "c.jpg"]
        np.testing.assert_array_equal(samples[0].boxes, IMAGES["a.png"][1])
        assert samples[0].labels == ["thing", "thing"] and samples[0].load().shape == (32, 48, 3)
        assert len(load_dataset(data, limit=2)) == 2

    def test_coco_format(self, data: Path) -> None:
        """A COCO file (bbox = [x, y, w, h]) gives the same boxes as [x1, y1, x2, y2]."""
        coco = {
            "images": [{"id": 7, "file_name": "b.png"}],
            "annotations": [
                {"image_id": 7, "bbox": [20, 10, 24, 24], "category_id": 1},
                {"image_id": 7, "bbox": [3, 3, 0, 5], "category_id": 1},
            ],  # degenerate: dropped, with a warning
            "categories": [{"id": 1, "name": "dog"}],
        }
        (data / "coco.json").write_text(json.dumps(coco))
        with pytest.warns(UserWarning, match="zero-size"):
            (s,) = load_dataset(data, data / "coco.json")
        assert s.name == "b.png" and s.boxes.tolist() == [[20, 10, 44, 34]] and s.labels == ["dog"]

    def test_missing(self, tmp_path: Path, data: Path) -> None:
        """A folder without annotations, or annotations naming a missing image, raise FileNotFoundError."""
        (tmp_path / "empty").mkdir()
        with pytest.raises(FileNotFoundError, match="annotations"):
            load_dataset(tmp_path / "empty")
        (data / "images" / "c.jpg").unlink()
        with pytest.raises(FileNotFoundError, match=r"c\.jpg"):
            load_dataset(data)


def _with_boxes(root: Path, boxes: list[list[float]]) -> Path:
    """The test set with the boxes of a.png (32 x 48, HxW) replaced by ``boxes``."""
    ann = json.loads((root / "annotations.json").read_text())
    ann["images"][0]["boxes"] = [{"xyxy": b} for b in boxes]
    (root / "annotations.json").write_text(json.dumps(ann))
    return root


class TestDataChecks:
    def test_inverted_box_refused(self, data: Path) -> None:
        """An inverted box (x2 < x1) raises ValueError naming the image, instead of being dropped."""
        with pytest.raises(ValueError, match=r"box 1 of 'images/a\.png'.*inverted"):
            load_dataset(_with_boxes(data, [[4, 4, 20, 28], [30, 6, 10, 18]]))

    def test_out_of_image_box_refused(self, data: Path) -> None:
        """A box outside its image by more than BOX_TOLERANCE raises ValueError instead of being scored."""
        with pytest.raises(ValueError, match=r"outside the 48x32"):
            load_dataset(_with_boxes(data, [[4, 4, 60, 28]]))

    def test_rounding_overshoot_clipped_and_empty_dropped(self, data: Path) -> None:
        """A sub-pixel overshoot is clipped; a zero-size box is dropped with a warning."""
        with pytest.warns(UserWarning, match="zero-size"):
            samples = load_dataset(_with_boxes(data, [[-0.5, 4, 48.5, 28], [5, 5, 5, 9]]))
        assert samples[0].boxes.tolist() == [[0.0, 4.0, 48.0, 28.0]]

    def test_corrupt_image(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """A non-image or truncated image gives a one-line message and exit 2 from objectir eval."""
        good = (data / "images" / "b.png").read_bytes()
        (data / "images" / "b.png").write_bytes(good[: len(good) // 3])
        assert (
            cli(str(data), "--methods", "scale", "--ratios", "0.5", "--out", str(tmp_path / "o"), "-q") == 2
        )
        err = capsys.readouterr().err
        assert err.startswith("objectir eval: cannot read") and "b.png" in err and len(err.splitlines()) == 1
        (data / "images" / "b.png").write_text("not an image")
        assert (
            cli(str(data), "--methods", "scale", "--ratios", "0.5", "--out", str(tmp_path / "o"), "-q") == 2
        )
        assert "not an image file" in capsys.readouterr().err

    def test_16bit_image_scaled_not_clipped(self, data: Path) -> None:
        """A 16-bit grey evaluation image loads as RGB uint8 of round(255 x / 65535), not white."""
        ramp = np.tile(np.linspace(0, 65535, 48), (32, 1)).astype(np.uint16)
        Image.fromarray(ramp).save(data / "images" / "a.png")
        img = load_dataset(data)[0].load()
        assert img.shape == (32, 48, 3) and img.dtype == np.uint8
        np.testing.assert_array_equal(img[..., 0], np.round(ramp / 257).astype(np.uint8))

    def test_unwritable_out_refused_before_the_run(
        self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """--out under a file is refused at once with one line (not after the whole run)."""
        (tmp_path / "f").write_text("")
        assert cli(str(data), "--methods", "scale", "--out", str(tmp_path / "f" / "res"), "-q") == 2
        assert "is a file, not a folder" in capsys.readouterr().err


class TestRunMethod:
    def test_scale_and_crop(self) -> None:
        """run_method maps the annotated boxes through each baseline's map."""
        img = np.zeros((40, 60, 3), np.uint8)
        boxes = np.array([[0.0, 0.0, 10.0, 10.0], [20.0, 10.0, 40.0, 30.0]])
        out = run_method("crop", img, 0.5, boxes)
        assert out.size == (40, 30) and out.boxes.tolist() == [[0, 0, 0, 10], [5, 10, 25, 30]]
        assert run_method("scale", img, (0.5, 1.0), boxes).boxes.tolist() == [[0, 0, 10, 5], [20, 5, 40, 15]]

    def test_solver_boxes_come_from_the_meshes(self) -> None:
        """The solver's scored boxes are the annotated boxes mapped through the returned meshes."""
        from objectir import map_boxes

        img = (np.random.default_rng(1).random((32, 48, 3)) * 255).astype(np.uint8)
        boxes = np.array([[4.0, 4.0, 20.0, 28.0]])
        out = run_method("solver", img, 0.5, boxes)
        import torch

        want = map_boxes(torch.tensor(boxes), out.extra["source_mesh"], out.extra["target_mesh"])
        np.testing.assert_allclose(out.boxes, want.numpy())
        assert out.image.shape == (32, 24, 3) and out.seconds > 0

    def test_unknown(self) -> None:
        """An unknown method raises ValueError naming the choices."""
        with pytest.raises(ValueError, match="scale"):
            run_method("magic", np.zeros((8, 8, 3), np.uint8), 0.5, np.zeros((0, 4)))


class TestAvailableMethods:
    def test_net_only_when_registered_and_runnable(self, monkeypatch: pytest.MonkeyPatch) -> None:
        """net and net+refine are listed exactly when registered, and available when their probe runs."""
        monkeypatch.setattr(
            registry, "_METHODS", {k: registry._METHODS[k] for k in ("auto", "solver", "scale")}
        )
        got = available_methods()
        assert got["solver"] is None and got["scale"] is None and got["crop"] is None
        assert "net" not in got and "net+refine+det" not in got
        monkeypatch.undo()
        monkeypatch.setattr(ev_methods, "_probe", lambda method: None)
        assert available_methods()["net"] is None

    def test_listed_but_unrunnable_is_skipped(self, monkeypatch: pytest.MonkeyPatch) -> None:
        """A listed method whose probe run fails (e.g. missing weights) is unavailable, with the error."""
        rt = importlib.import_module("objectir.retarget")

        def no_weights(*args: object, **kwargs: object) -> None:
            raise FileNotFoundError("weights file nowhere.pt does not exist")

        monkeypatch.setattr(rt, "retarget", no_weights)
        ev_methods._probe.cache_clear()
        assert "nowhere.pt" in str(ev_methods._probe("net"))
        ev_methods._probe.cache_clear()

    def test_skipped_methods_are_reported(self, data: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        """A method that cannot run here is skipped with its reason, not run and not fatal."""
        monkeypatch.setattr(ev_methods, "_probe", lambda method: f"{method}: no weights here")
        rep = evaluate(data, methods=["scale", "net"], ratios=(0.5,), progress=False)
        assert rep.methods == ["scale"] and "net" in rep.skipped


class TestEvaluate:
    def test_scl_is_exactly_one_minus_ratio(self, report: ev.EvalReport) -> None:
        """SCL scores |1 - ratio| exactly, per image and per object, and the self-check says so."""
        for r in (0.5, 0.75, 1.25, 1.5, 1.75):
            row = report.cell("scale", f"{r:g}x")
            assert row is not None
            assert row["de_image"] == pytest.approx(abs(1 - r), abs=1e-12)
            assert row["de_object"] == pytest.approx(abs(1 - r), abs=1e-12)
            assert row["lost"] == 0 and row["retention"] == pytest.approx(1.0)
        scl = [c for c in report.checks if c["name"].startswith("scl_")]
        assert len(scl) == 5 and all(c["ok"] for c in scl)

    def test_crop_by_hand(self, report: ev.EvalReport) -> None:
        """CR at 0.5x matches a hand computation: clipped boxes, vanished ones count 1."""
        # a: window x in [12, 36): box 1 -> [0, 4, 8, 28] (ar 8/24 vs 16/24: 0.5), box 2 -> [16, 6, 24, 18]
        #    (ar 8/12 vs 16/12: 0.5); b: window [16, 48): box -> [4, 10, 28, 34], error 0;
        # c: window [14, 42): box 1 cut out (1), box 2 -> [16, 8, 28, 32] (12/24 vs 22/24: 5/11)
        want = np.mean([0.5, 0.0, (1 + 5 / 11) / 2])
        row = report.cell("crop", "0.5x")
        assert row["de_image"] == pytest.approx(want, abs=1e-12) and row["lost"] == 1
        assert row["de_object"] == pytest.approx((0.5 + 0.5 + 0 + 1 + 5 / 11) / 5, abs=1e-12)

    def test_published_rows(self, report: ev.EvalReport) -> None:
        """Published boxes are scored on the images they cover: (0.5 + 1) / 2 and 0 -> 0.375."""
        row = report.cell("published:toy", "0.5x")
        assert row["images"] == 2 and row["objects"] == 3 and row["lost"] == 1
        assert row["de_image"] == pytest.approx(0.375, abs=1e-12)
        assert row["de_object"] == pytest.approx(0.5, abs=1e-12)
        # retention: a box 2 -> 8x24 of 16x24 at s^2 = 0.5 -> 1.0, vanished 0; b: 24x24 of 24x24 / 0.5 = 2
        assert row["retention"] == pytest.approx((1.0 + 0.0 + 2.0) / 3)
        assert report.cell("published:toy", "0.75x") is None
        (group,) = report.meta["published_groups"]
        assert group["images"] == ["a.png", "b.png"]
        assert [r["method"] for r in group["rows"]] == ["published:toy", "scale", "crop"]

    def test_failures_are_counted(self, data: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        """An exception on one image is caught, counted, and its message kept; the rest is scored."""
        real = ev.run_method

        def flaky(method: str, image: np.ndarray, ratio: object, boxes: np.ndarray) -> ev.MethodOutput:
            if image.shape[1] == 64:
                raise RuntimeError("boom on b")
            return real(method, image, ratio, boxes)

        monkeypatch.setattr(ev_runner, "run_method", flaky)
        rep = evaluate(data, methods=["scale"], ratios=(0.5,), progress=False)
        row = rep.cell("scale", "0.5x")
        assert row["failures"] == 1 and row["images"] == 2
        (bad,) = [r for r in rep.records if r["failure"]]
        assert bad["image"] == "b.png" and "boom on b" in bad["failure"]

    def test_solver_and_height_ratios(self, data: Path) -> None:
        """The solver runs on every image; height ratios get their own columns."""
        rep = evaluate(
            data, methods=["solver", "scale"], ratios=(0.5,), height_ratios=(0.75,), progress=False
        )
        assert rep.ratios == ["0.5x", "h0.75x"]
        row = rep.cell("solver", "0.5x")
        assert row["failures"] == 0 and row["images"] == 3 and 0 <= row["de_image"] < 0.5
        assert row["sec_median"] > 0 and rep.meta["threads"] >= 1
        # a height-only scale by 0.75 stretches aspect ratios by 1 / 0.75
        assert rep.cell("scale", "h0.75x")["de_image"] == pytest.approx(1 / 0.75 - 1, abs=1e-12)


class TestWrite:
    def test_files(self, report: ev.EvalReport, tmp_path: Path) -> None:
        """results.json, results.csv and table.md hold the summary, the records and the checks."""
        paths = report.write(tmp_path / "out")
        assert [p.name for p in paths] == ["results.json", "results.csv", "table.md"]
        js = json.loads(paths[0].read_text())
        assert {"meta", "summary", "records", "checks", "methods", "ratios"} <= set(js)
        assert len(js["records"]) == 3 * 2 * 5 + 2 and js["meta"]["images"] == 3
        rows = list(csv.DictReader(io.StringIO(paths[1].read_text())))
        assert len(rows) == 2 * 5 + 1
        scl = next(r for r in rows if r["method"] == "scale" and r["ratio_key"] == "1.5x")
        assert float(scl["de_image"]) == pytest.approx(0.5) and scl["axis"] == "width"
        md = paths[2].read_text()
        assert "| SCL (scaling) | 0.5000 | 0.2500 | 0.2500 | 0.5000 | 0.7500 |" in md
        assert "toy (published) | 0.3750 (2) |" in md and "## Self-checks" in md

    def test_refuses_to_overwrite(self, report: ev.EvalReport, tmp_path: Path) -> None:
        """Existing results are never overwritten without force."""
        report.write(tmp_path)
        with pytest.raises(FileExistsError, match="--force"):
            report.write(tmp_path)
        report.write(tmp_path, force=True)


class TestCommandLine:
    def test_eval(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """objectir eval writes the three files and prints the table and the SCL self-check."""
        out = tmp_path / "res"
        assert (
            cli(str(data), "--methods", "scale,crop", "--ratios", "0.5,1.5", "--out", str(out), "--published")
            == 0
        )
        text = capsys.readouterr().out
        assert "self-check OK: SCL at 0.5x" in text and "| CR (centre crop) |" in text
        assert (out / "table.md").exists() and (out / "results.csv").exists()
        js = json.loads((out / "results.json").read_text())
        assert js["ratios"] == ["0.5x", "1.5x"] and js["meta"]["command"].startswith("objectir eval")

    def test_refuses_to_overwrite(
        self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """A second run into the same folder is refused (rc 1) unless --force."""
        args = (str(data), "--methods", "scale", "--ratios", "0.5", "--out", str(tmp_path), "-q")
        assert cli(*args) == 0
        before = (tmp_path / "results.json").read_text()
        assert cli(*args) == 1
        assert "refusing to overwrite" in capsys.readouterr().err
        assert (tmp_path / "results.json").read_text() == before
        assert cli(*args, "--force") == 0

    def test_bad_input(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """Unknown methods and missing folders exit with 2 and a message."""
        assert cli(str(data), "--methods", "magic", "--out", str(tmp_path / "x")) == 2
        assert "unknown method" in capsys.readouterr().err
        assert cli(str(tmp_path / "nope"), "--out", str(tmp_path / "y")) == 2
        with pytest.raises(SystemExit):
            parser().parse_args(["eval", str(data), "--ratios", "0.5,-1"])

    def test_registered_as_plugin(self) -> None:
        """objectir.cli lists objectir.evaluation among its subcommand plugins."""
        from objectir import cli as cli_mod

        assert "objectir.evaluation" in cli_mod._PLUGINS


def test_published_loader(data: Path) -> None:
    """load_published reads the boxes (None kept) and the output sizes from annotations.json."""
    entries = load_published(data)
    assert [e.image for e in entries] == ["a.png", "b.png"]
    assert entries[0].boxes[1] is None and entries[0].out_size == (32, 24) and entries[0].ratio == 0.5
    assert load_published(data, data / "missing.json") == []
