"""Tests for the objectir command line."""

from __future__ import annotations

import importlib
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

    def test_faces_option(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """--faces picks the axis method's face detector: the astronaut's face is found by the
        default (the same output as --faces mtcnn) and none with --faces none, which changes the
        output; an unknown name exits 2 naming --faces."""
        import skimage.data

        src = tmp_path / "astronaut.png"
        Image.fromarray(skimage.data.astronaut()).save(src)
        for faces, said in (("default", "1 face"), ("mtcnn", "1 face"), ("none", "0 faces")):
            out = tmp_path / f"{faces}.png"
            assert main(["retarget", str(src), "-o", str(out), "--ratio", "0.5", "--faces", faces]) == 0
            assert said in capsys.readouterr().out
        assert np.array_equal(
            np.asarray(Image.open(tmp_path / "default.png")), np.asarray(Image.open(tmp_path / "mtcnn.png"))
        )
        assert not np.array_equal(
            np.asarray(Image.open(tmp_path / "default.png")), np.asarray(Image.open(tmp_path / "none.png"))
        )
        with pytest.raises(SystemExit) as exc:
            main(["retarget", str(src), "-o", str(tmp_path / "x.png"), "--ratio", "0.5", "--faces", "haar"])
        assert exc.value.code == 2 and "--faces" in capsys.readouterr().err

    def test_faces_cascades_without_opencv(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
    ) -> None:
        """--faces cascades without OpenCV exits 2 naming --faces and the extra; nothing is written."""
        import sys

        from objectir.retarget import _face_detector

        monkeypatch.setitem(sys.modules, "cv2", None)
        _face_detector.cache_clear()  # a detector built earlier with OpenCV would hide its absence
        try:
            out = tmp_path / "out.png"
            assert (
                main(["retarget", str(photo), "-o", str(out), "--ratio", "0.5", "--faces", "cascades"]) == 2
            )
            err = capsys.readouterr().err
            assert err.startswith("objectir retarget: --faces cascades:") and "objectir[opencv]" in err
            assert not out.exists()
        finally:
            _face_detector.cache_clear()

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


# --------------------------------------------------------------------------- safe with real files
def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``objectir ARGV`` (argparse errors included)."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _one_line(err: str, *pieces: str) -> None:
    """The error is one line ``objectir <cmd>: ...`` holding ``pieces``, with no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("objectir ") and "Traceback" not in err
    for piece in pieces:
        assert piece in lines[0], (piece, lines[0])


def _retarget(*args: str) -> list[str]:
    return ["retarget", *args, "--detector", "none", "-q"]


class TestNoDataLoss:
    def test_rgba_to_jpeg_keeps_old_file(
        self, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
    ) -> None:
        """RGBA to an existing JPEG with --force is refused before computing; the old file stays."""
        logo = tmp_path / "logo.png"
        Image.fromarray(np.full((20, 30, 4), 200, np.uint8)).save(logo)
        old = tmp_path / "old.jpg"
        old.write_bytes(b"precious")
        rt = importlib.import_module("objectir.retarget")  # the module, not objectir.retarget()
        monkeypatch.setattr(rt, "retarget", lambda *a, **k: pytest.fail("computed before the check"))
        code, _, err = _run(_retarget(str(logo), "-o", str(old), "--ratio", "0.5", "--force"), capsys)
        assert code == 2 and old.read_bytes() == b"precious"
        _one_line(err, "alpha", "JPEG")
        assert sorted(p.name for p in tmp_path.iterdir()) == ["logo.png", "old.jpg"]

    def test_failed_write_keeps_existing_png(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
    ) -> None:
        """A save that fails midway leaves the existing output untouched (no truncated PNG)."""
        out = tmp_path / "out.png"
        Image.fromarray(np.zeros((5, 5, 3), np.uint8)).save(out)
        before = out.read_bytes()

        def failing_save(self, fp, format=None, **params):
            Path(fp).write_bytes(before[:20])
            raise OSError("No space left on device")

        monkeypatch.setattr(Image.Image, "save", failing_save)
        code, _, err = _run(_retarget(str(photo), "-o", str(out), "--ratio", "0.5", "--force"), capsys)
        assert code == 2 and out.read_bytes() == before
        _one_line(err, "No space left")
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]

    def test_folder_show_mesh_refuses_overwrite(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """Folder mode with --show-mesh DIR refuses to replace existing overlays without --force."""
        src, dst, meshes = tmp_path / "src", tmp_path / "dst", tmp_path / "meshes"
        src.mkdir()
        meshes.mkdir()
        for k in range(2):
            Image.open(photo).save(src / f"img{k}.png")
        (meshes / "img1.png").write_bytes(b"keep")
        args = _retarget(str(src), "-o", str(dst), "--ratio", "0.5", "--show-mesh", str(meshes))
        code, _, err = _run(args, capsys)
        assert code == 1 and (meshes / "img1.png").read_bytes() == b"keep"
        _one_line(err, "refusing to overwrite", "img1.png", "--force")
        assert not dst.exists()
        assert _run([*args, "--force"], capsys)[0] == 0
        assert Image.open(meshes / "img1.png").size[1] == 40

    def test_output_and_overlay_clash(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """-o and --show-mesh naming the same file is refused."""
        out = tmp_path / "o.png"
        code, _, err = _run(
            _retarget(str(photo), "-o", str(out), "--ratio", "0.5", "--show-mesh", str(out)), capsys
        )
        assert code == 2 and not out.exists()
        _one_line(err, "same file")


class TestImageFiles:
    def test_16bit_grey_png(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """A 16-bit grey PNG comes out as a 16-bit grey PNG with the input's values, not white."""
        ramp = np.tile(np.linspace(1000, 60000, 60), (40, 1)).astype(np.uint16)
        src = tmp_path / "g16.png"
        Image.fromarray(ramp).save(src)
        out = tmp_path / "o.png"
        assert (
            _run(_retarget(str(src), "-o", str(out), "--ratio", "0.5", "--method", "scale"), capsys)[0] == 0
        )
        im = Image.open(out)
        got = np.asarray(im).astype(np.float64)
        assert im.mode == "I;16" and got.shape == (40, 30)
        assert abs(got.mean() - ramp.mean()) < 300 and got.max() < 62000 and got.min() > 500

    def test_16bit_rgb_png(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """A 16-bit RGB PNG is read at full depth and written back as 16-bit RGB."""
        from objectir._io import _png16, read_image

        u = (np.random.default_rng(1).random((40, 60, 3)) * 65535).astype(np.uint16)
        src = tmp_path / "c16.png"
        src.write_bytes(_png16(u, None, None))
        out = tmp_path / "o.png"
        assert _run(_retarget(str(src), "-o", str(out), "--ratio", "1", "--method", "scale"), capsys)[0] == 0
        got, info = read_image(out)
        assert info.bits == 16 and got.shape == (40, 60, 3)
        assert np.abs(got * 65535 - u).max() < 2  # same size: the scaling warp is the identity

    def test_jpeg_quality(self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """JPEG output is quality 95 by default, the input's quality for a JPEG, or --quality."""
        from objectir._io import _ijg_table

        def table(p: Path) -> list[int]:
            return list(Image.open(p).quantization[0])

        a, b, c = tmp_path / "a.jpg", tmp_path / "b.jpg", tmp_path / "c.jpg"
        assert _run(_retarget(str(photo), "-o", str(a), "--ratio", "0.5"), capsys)[0] == 0
        assert table(a) == _ijg_table(95).tolist()
        Image.open(photo).save(tmp_path / "in.jpg", quality=70)
        assert _run(_retarget(str(tmp_path / "in.jpg"), "-o", str(b), "--ratio", "0.5"), capsys)[0] == 0
        assert table(b) == _ijg_table(70).tolist()
        assert _run(_retarget(str(photo), "-o", str(c), "--ratio", "0.5", "--quality", "40"), capsys)[0] == 0
        assert table(c) == _ijg_table(40).tolist()

    def test_icc_exif_orientation(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """A portrait tagged orientation 6 is processed upright; ICC and EXIF are kept, orientation 1."""
        from PIL import ImageCms

        icc = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
        stored = np.zeros((40, 60, 3), np.uint8)  # landscape as stored, portrait when shown
        stored[:, :30] = 255
        im = Image.fromarray(stored)
        exif = im.getexif()
        exif[0x0112] = 6
        exif[0x010F] = "Canon"
        src = tmp_path / "portrait.jpg"
        im.save(src, exif=exif.tobytes(), icc_profile=icc, quality=95)
        out = tmp_path / "o.jpg"
        assert _run(_retarget(str(src), "-o", str(out), "--height-ratio", "0.5"), capsys)[0] == 0
        res = Image.open(out)
        assert res.size == (40, 30)  # upright 60x40 (h x w) -> height halved
        assert res.info.get("icc_profile") == icc
        assert res.getexif().get(0x0112) == 1 and res.getexif().get(0x010F) == "Canon"

    def test_grey_stays_grey_and_alpha_is_warped(
        self, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """Grey input is written as grey (L); RGBA keeps its alpha, warped with the image."""
        grey = tmp_path / "g.png"
        Image.fromarray(np.tile(np.arange(60, dtype=np.uint8) * 4, (40, 1))).save(grey)
        assert _run(_retarget(str(grey), "-o", str(tmp_path / "g.jpg"), "--ratio", "0.5"), capsys)[0] == 0
        assert Image.open(tmp_path / "g.jpg").mode == "L"
        rgba = np.full((40, 60, 4), 128, np.uint8)
        rgba[:, :30, 3] = 0
        rgba[:, 30:, 3] = 255
        Image.fromarray(rgba).save(tmp_path / "logo.png")
        out = tmp_path / "logo_o.png"
        assert (
            _run(
                _retarget(str(tmp_path / "logo.png"), "-o", str(out), "--ratio", "0.5", "--method", "scale"),
                capsys,
            )[0]
            == 0
        )
        alpha = np.asarray(Image.open(out))[..., 3]
        assert Image.open(out).mode == "RGBA" and alpha.shape == (40, 30)
        assert alpha[:, :13].max() == 0 and alpha[:, 17:].min() == 255


class TestOneLineErrors:
    @pytest.mark.parametrize(
        ("extra", "piece"),
        [
            (["--height-ratio", "0"], "--height-ratio"),
            (["--ratio", "-1"], "--ratio"),
            (["--ratio", "0.5", "--grid", "0"], "--grid"),
            (["--size", "0x5"], "--size"),
            (["--ratio", "0.5", "--quality", "0"], "--quality"),
            (["--ratio", "0.5", "--method", "magic"], "net+refine"),
            (["--ratio", "1e6"], "max_pixels"),
            (["--ratio", "1e300"], "too large"),
        ],
    )
    def test_bad_options(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], piece: str
    ) -> None:
        """Bad option values exit 2 with one line naming the option, and no output file."""
        out = tmp_path / "o.png"
        code, _, err = _run(["retarget", str(photo), "-o", str(out), *extra], capsys)
        assert code == 2 and not out.exists()
        _one_line(err, "objectir retarget:", piece)

    def test_bad_files(self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """Truncated and non-image inputs, unknown extensions, a file as parent, malformed --boxes."""
        trunc = tmp_path / "t.png"
        trunc.write_bytes(photo.read_bytes()[:120])
        text = tmp_path / "n.png"
        text.write_text("not an image")
        boxes = tmp_path / "b.json"
        boxes.write_text("{not json")
        mapped = tmp_path / "m.json"
        mapped.write_text(json.dumps({"in.png": [[1, 2, "x", 4]]}))
        cases = [
            ([str(trunc), "-o", str(tmp_path / "o.png")], "truncated"),
            ([str(text), "-o", str(tmp_path / "o.png")], "not an image"),
            ([str(photo), "-o", str(tmp_path / "o.xyz")], "'.xyz'"),
            ([str(photo), "-o", str(photo / "o.png")], "is a file, not a folder"),
            ([str(photo), "-o", str(tmp_path / "o.png"), "--boxes", str(boxes)], "--boxes"),
            ([str(photo), "-o", str(tmp_path / "o.png"), "--boxes", str(mapped)], "4 numbers"),
        ]
        for args, piece in cases:
            code, _, err = _run(_retarget(*args, "--ratio", "0.5"), capsys)
            assert code == 2, (args, err)
            _one_line(err, "objectir retarget:", piece)
        assert not (tmp_path / "o.png").exists()

    def test_unwritable_folder(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
    ) -> None:
        """An output folder without write permission is reported before any work."""
        import os

        monkeypatch.setattr(os, "access", lambda path, mode: False)
        code, _, err = _run(_retarget(str(photo), "-o", str(tmp_path / "o.png"), "--ratio", "0.5"), capsys)
        assert code == 2
        _one_line(err, "not writable")

    def test_yolo_without_path(self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """--detector yolo without a weights path points at yolo:PATH."""
        argv = ["retarget", str(photo), "-o", str(tmp_path / "o.png"), "--ratio", "0.5", "--detector", "yolo"]
        code, _, err = _run(argv, capsys)
        assert code == 2
        _one_line(err, "yolo:PATH")

    def test_folder_continues_past_bad_files(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """In folder mode a bad file is reported and skipped; the rest are written; exit 2 with a count."""
        src, dst = tmp_path / "src", tmp_path / "dst"
        src.mkdir()
        Image.open(photo).save(src / "a.png")
        (src / "b.png").write_bytes(photo.read_bytes()[:120])
        (src / "c.png").write_text("text")
        Image.open(photo).save(src / "d.png")
        code, _, err = _run(_retarget(str(src), "-o", str(dst), "--ratio", "0.5"), capsys)
        assert code == 2
        assert sorted(p.name for p in dst.iterdir()) == ["a.png", "d.png"]
        lines = [ln for ln in err.splitlines() if ln.startswith("objectir retarget:")]
        assert len(lines) == 3 and "b.png" in lines[0] and "c.png" in lines[1]
        assert "2 of 4 images failed" in lines[2] and "Traceback" not in err


class TestSmallerItems:
    def test_size_printout_is_h_by_w(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """--size 30x45 (HxW) is printed as HxW, like the option, for input and output."""
        argv = [
            "retarget",
            str(photo),
            "-o",
            str(tmp_path / "o.png"),
            "--size",
            "30x45",
            "--detector",
            "none",
        ]
        code, out, _ = _run(argv, capsys)
        assert code == 0 and "(40x60)" in out and "(30x45)" in out and "HxW" in out
        assert Image.open(tmp_path / "o.png").size == (45, 30)

    def test_detector_none_is_not_detected(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """--detector none says so instead of '(detected)'."""
        argv = ["retarget", str(photo), "-o", str(tmp_path / "o.png"), "--ratio", "0.5", "--detector", "none"]
        code, out, _ = _run(argv, capsys)
        assert code == 0 and "(detected)" not in out and "--detector none" in out

    def test_default_reports_faces_and_saliency(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """The default (axis) method says what it protected: faces and the saliency map, not boxes."""
        argv = ["retarget", str(photo), "-o", str(tmp_path / "o.png"), "--ratio", "0.5"]
        code, out, _ = _run(argv, capsys)
        assert code == 0 and "method=axis" in out and "face" in out and "saliency map" in out
        assert "(detected)" not in out

    def test_method_choices_follow_methods(self, capsys: pytest.CaptureFixture[str]) -> None:
        """--method's help and choices are objectir.retarget.METHODS."""
        from objectir.retarget import METHODS

        code, out, _ = _run(["retarget", "--help"], capsys)
        assert code == 0
        assert "{" + ",".join(METHODS) + "}" in out.replace("\n", "").replace(" ", "")

    def test_scale_runs_no_detector(
        self, photo: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """--method scale never calls the detector."""
        from objectir.detect import register_detector

        def boom(image):
            raise AssertionError("detector called")

        register_detector("boom-cli-test", lambda: boom, overwrite=True)
        argv = ["retarget", str(photo), "-o", str(tmp_path / "o.png"), "--ratio", "0.5"]
        assert _run([*argv, "--method", "scale", "--detector", "boom-cli-test"], capsys)[0] == 0


@pytest.fixture
def weights(tmp_path: Path) -> Path:
    """A copy of the shipped weights file (a valid export input), without its sidecar."""
    from objectir.models import DEFAULT

    p = tmp_path / "W.pt"
    p.write_bytes(DEFAULT.path.read_bytes())
    return p


class TestExportSafety:
    def test_refuses_json_output(
        self, weights: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """export -o model.json is refused: the weights would be replaced by their own metadata."""
        code, _, err = _run(["export", str(weights), "-o", str(tmp_path / "model.json")], capsys)
        assert code == 2 and not (tmp_path / "model.json").exists()
        _one_line(err, "objectir export:", ".json")

    def test_sidecar_not_replaced_without_force(
        self, weights: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        """An unrelated notes.json next to -o notes.pt is kept unless --force."""
        notes = tmp_path / "notes.json"
        notes.write_text("my notes")
        argv = ["export", str(weights), "-o", str(tmp_path / "notes.pt")]
        code, _, err = _run(argv, capsys)
        assert code == 1 and notes.read_text() == "my notes" and not (tmp_path / "notes.pt").exists()
        _one_line(err, "refusing to overwrite", "notes.json", "--force")
        assert _run([*argv, "--force"], capsys)[0] == 0
        meta = json.loads(notes.read_text())
        assert meta["file"] == "notes.pt" and len(meta["sha256"]) == 64

    def test_garbage_checkpoint(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """A checkpoint that is not a torch file gives a one-line error."""
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"garbage" * 10)
        code, _, err = _run(["export", str(bad), "-o", str(tmp_path / "o.pt")], capsys)
        assert code == 2
        _one_line(err, "objectir export:", "bad.pt")
