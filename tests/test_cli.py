"""Tests for the objectir command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objectir.cli import load_boxes_file, main


@pytest.fixture
def photo(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    img = (rng.random((40, 60, 3)) * 255).astype(np.uint8)
    p = tmp_path / "in.png"
    Image.fromarray(img).save(p)
    return p


class TestRetargetCommand:
    def test_ratio(self, photo: Path, tmp_path: Path) -> None:
        """--ratio 0.5 writes an image of half the width."""
        out = tmp_path / "out.png"
        assert (
            main(["retarget", str(photo), "-o", str(out), "--ratio", "0.5", "--detector", "none", "-q"]) == 0
        )
        assert Image.open(out).size == (30, 40)

    def test_height_ratio_and_size(self, photo: Path, tmp_path: Path) -> None:
        """--height-ratio changes the height; --size gives exact pixels."""
        a, b = tmp_path / "a.png", tmp_path / "b.png"
        assert (
            main(["retarget", str(photo), "-o", str(a), "--height-ratio", "0.5", "--detector", "none", "-q"])
            == 0
        )
        assert Image.open(a).size == (60, 20)
        assert (
            main(["retarget", str(photo), "-o", str(b), "--size", "30x45", "--detector", "none", "-q"]) == 0
        )
        assert Image.open(b).size == (45, 30)

    def test_refuses_overwrite(self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """An existing output is not overwritten without --force, and is overwritten with it."""
        out = tmp_path / "out.png"
        out.write_bytes(b"keep me")
        args = ["retarget", str(photo), "-o", str(out), "--ratio", "0.5", "--detector", "none", "-q"]
        assert main(args) == 1
        assert out.read_bytes() == b"keep me"
        assert "--force" in capsys.readouterr().err
        assert main([*args, "--force"]) == 0
        assert Image.open(out).size == (30, 40)

    def test_boxes_and_show_mesh(self, photo: Path, tmp_path: Path) -> None:
        """--boxes reads a JSON list and --show-mesh writes the overlay figure."""
        boxes = tmp_path / "boxes.json"
        boxes.write_text(json.dumps([[10, 10, 30, 30]]))
        out, mesh = tmp_path / "out.png", tmp_path / "mesh.png"
        code = main(
            [
                "retarget",
                str(photo),
                "-o",
                str(out),
                "--ratio",
                "0.5",
                "--boxes",
                str(boxes),
                "--show-mesh",
                str(mesh),
                "-q",
            ]
        )
        assert code == 0 and out.exists()
        w, h = Image.open(mesh).size
        assert h == 40 and w > 60 + 30

    def test_folder(self, photo: Path, tmp_path: Path) -> None:
        """A folder input retargets every image into the output folder."""
        src = tmp_path / "src"
        src.mkdir()
        for k in range(3):
            Image.open(photo).save(src / f"img{k}.png")
        (src / "notes.txt").write_text("not an image")
        dst = tmp_path / "dst"
        assert main(["retarget", str(src), "-o", str(dst), "--ratio", "1.5", "--detector", "none", "-q"]) == 0
        assert sorted(p.name for p in dst.iterdir()) == ["img0.png", "img1.png", "img2.png"]
        assert Image.open(dst / "img0.png").size == (90, 40)

    def test_bad_input(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """A missing input file exits 2 with a message naming it."""
        assert (
            main(["retarget", str(tmp_path / "nope.png"), "-o", str(tmp_path / "o.png"), "--ratio", "0.5"])
            == 2
        )
        assert "does not exist" in capsys.readouterr().err

    def test_bad_boxes_message(self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """Boxes outside the image exit 2 with the validation message."""
        boxes = tmp_path / "boxes.json"
        boxes.write_text(json.dumps([[10, 10, 300, 30]]))
        code = main(
            ["retarget", str(photo), "-o", str(tmp_path / "o.png"), "--ratio", "0.5", "--boxes", str(boxes)]
        )
        assert code == 2 and "outside" in capsys.readouterr().err

    def test_no_ratio(self, photo: Path, tmp_path: Path) -> None:
        """Without --ratio, --height-ratio or --size the command exits 2."""
        assert main(["retarget", str(photo), "-o", str(tmp_path / "o.png")]) == 2


class TestLoadBoxes:
    def test_formats(self, tmp_path: Path) -> None:
        """Plain lists, {'boxes'}, file maps, retarget-dev annotations and COCO files are read."""
        p = tmp_path / "b.json"
        p.write_text(json.dumps({"boxes": [[1, 2, 3, 4]]}))
        assert load_boxes_file(p) == [[1.0, 2.0, 3.0, 4.0]]
        p.write_text(json.dumps({"images": [{"file": "images/a.png", "boxes": [{"xyxy": [0, 0, 5, 6]}]}]}))
        assert load_boxes_file(p) == {"a.png": [[0.0, 0.0, 5.0, 6.0]]}
        coco = {
            "images": [{"id": 7, "file_name": "x/b.jpg"}],
            "annotations": [{"image_id": 7, "bbox": [1, 2, 3, 4]}],
            "categories": [],
        }
        p.write_text(json.dumps(coco))
        assert load_boxes_file(p) == {"b.jpg": [[1.0, 2.0, 4.0, 6.0]]}

    def test_bad(self, tmp_path: Path) -> None:
        """Unreadable files and malformed boxes raise ValueError naming --boxes."""
        p = tmp_path / "b.json"
        p.write_text("{not json")
        with pytest.raises(ValueError, match="--boxes"):
            load_boxes_file(p)
        p.write_text(json.dumps([[1, 2, 3]]))
        with pytest.raises(ValueError, match="--boxes"):
            load_boxes_file(p)


class TestImportanceOption:
    def test_importance_image(self, photo: Path, tmp_path: Path) -> None:
        """--importance takes a grayscale image and 'saliency'."""
        mask = tmp_path / "mask.png"
        m = np.zeros((40, 60), np.uint8)
        m[10:30, 10:30] = 255
        Image.fromarray(m).save(mask)
        for imp in (str(mask), "saliency"):
            out = tmp_path / f"out_{Path(imp).stem}.png"
            code = main(
                [
                    "retarget",
                    str(photo),
                    "-o",
                    str(out),
                    "--ratio",
                    "0.5",
                    "--detector",
                    "none",
                    "--importance",
                    imp,
                    "-q",
                ]
            )
            assert code == 0 and Image.open(out).size == (30, 40)
