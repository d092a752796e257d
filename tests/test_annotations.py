"""objectir._annotations: the one annotation reader, shared by the CLI, evaluation and training."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image

import objectir.cli
import objectir.detect
import objectir.train
import objectir.train.datasets
from objectir import _annotations
from objectir.metrics import _vanished


class TestOnePlace:
    def test_cli_reexports_the_reader(self) -> None:
        """The CLI's load_boxes_file and IMAGE_SUFFIXES are the library's, not copies."""
        assert objectir.cli.load_boxes_file is _annotations.load_boxes_file
        assert objectir.cli.IMAGE_SUFFIXES is _annotations.IMAGE_SUFFIXES
        assert objectir.train.datasets.IMAGE_SUFFIXES is _annotations.IMAGE_SUFFIXES

    def test_library_does_not_import_the_cli(self, tmp_path: Path) -> None:
        """Evaluation data and training datasets read a boxes file without importing objectir.cli."""
        Image.new("RGB", (20, 10)).save(tmp_path / "a.png")
        (tmp_path / "boxes.json").write_text('{"a.png": [[1, 1, 9, 9]]}')
        code = (
            "import sys; from objectir.evaluation.data import load_dataset; "
            "from objectir.train.datasets import ImageFolderBoxes; "
            f"d = {str(tmp_path)!r}; "
            "s = load_dataset(d, d + '/boxes.json'); f = ImageFolderBoxes(d, boxes=d + '/boxes.json'); "
            "print(len(s), f.boxes[0].tolist(), 'objectir.cli' in sys.modules)"
        )
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        assert out.stdout.split("\n")[-2] == "1 [[1.0, 1.0, 9.0, 9.0]] False"


class TestImageSize:
    def test_height_then_width(self, tmp_path: Path) -> None:
        """image_size reads (h, w) from the file header."""
        p = tmp_path / "a.png"
        Image.new("RGB", (7, 3)).save(p)
        assert _annotations.image_size(p) == (3, 7)


class TestFilterBoxes:
    def test_train_filter_is_detect_filter_after_clipping(self) -> None:
        """objectir.train.filter_boxes clips, then keeps exactly what objectir.detect.filter_boxes keeps."""
        rng = np.random.default_rng(0)
        xy = rng.uniform(-20, 120, (200, 2))
        boxes = np.concatenate([xy, xy + rng.uniform(0, 80, (200, 2))], 1)
        got = objectir.train.filter_boxes(boxes, (90, 110), min_area=0.02, max_area=0.4)
        clipped = boxes.copy()
        clipped[:, [0, 2]] = clipped[:, [0, 2]].clip(0, 110)
        clipped[:, [1, 3]] = clipped[:, [1, 3]].clip(0, 90)
        want = objectir.detect.filter_boxes(torch.from_numpy(clipped), (90, 110), 0.4, 0.02).numpy()
        assert 0 < len(got) < 200
        np.testing.assert_array_equal(got, want)


class TestVanished:
    def test_rule(self) -> None:
        """A box vanished when it holds NaN or has width or height <= 0."""
        bo = np.array([[0, 0, 4, 4], [2, 0, 2, 4], [0, 3, 4, 1], [np.nan, 0, 1, 1]], dtype=np.float64)
        assert _vanished(bo).tolist() == [False, True, True, True]
