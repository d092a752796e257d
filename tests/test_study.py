"""Tests for objectir.evaluation.study: the blind pairwise study kit and ``objectir study``."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import objectir.evaluation.methods as ev_methods
from objectir.cli import main
from objectir.evaluation import run_method
from objectir.evaluation.study import (
    INSTRUCTION,
    _agreement,
    _sheet,
    _wilson,
    make_study,
    score_study,
    split_study,
)

# three generated images, widths divisible by 4 so every ratio gives a whole-pixel width
IMAGES = {
    "a.png": ((32, 48), [[4, 4, 20, 28], [28, 6, 44, 18]]),
    "b.png": ((40, 64), [[20, 10, 44, 34]]),
    "c.jpg": ((36, 56), [[2, 2, 12, 30]]),
}
H = 48  # display height: small, so the tests are fast


def make_dataset(root: Path, published: tuple[str, ...] = ("a.png",)) -> Path:
    """Images with boxes, and a published "toy" output at 0.5x for the images in ``published``."""
    (root / "images").mkdir(parents=True)
    (root / "baselines").mkdir()
    rng = np.random.default_rng(0)
    entries, baselines = [], []
    for name, ((h, w), boxes) in IMAGES.items():
        Image.fromarray((rng.random((h, w, 3)) * 255).astype(np.uint8)).save(root / "images" / name)
        entries.append({"file": f"images/{name}", "boxes": [{"label": "thing", "xyxy": b} for b in boxes]})
        if name in published:
            file = f"baselines/{Path(name).stem}_0.50_toy.png"
            Image.new("RGB", (w // 2, h), (200, 40, 40)).save(root / file)
            baselines.append({"input": f"images/{name}", "file": file, "method": "toy", "width_ratio": 0.5})
    (root / "annotations.json").write_text(json.dumps({"images": entries, "baselines": baselines}))
    return root


@pytest.fixture
def data(tmp_path: Path) -> Path:
    return make_dataset(tmp_path / "data")


def key_of(study: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (study / "key" / "key.jsonl").read_text().splitlines()]


def answer(study: Path, choose: Callable[[dict[str, Any]], Any], **extra: Any) -> None:
    """Write every rater's answers.jsonl, ``choose(key line)`` giving the choice."""
    lines: dict[int, list[str]] = {}
    for line in key_of(study):
        obj = {"file": line["file"], "choice": choose(line), **extra}
        lines.setdefault(line["rater"], []).append(json.dumps(obj))
    for k, ls in lines.items():
        (study / f"rater_{k}" / "answers.jsonl").write_text("\n".join(ls) + "\n")


def side_of(method: str) -> Callable[[dict[str, Any]], str]:
    """A scripted rater who always picks ``method``."""
    return lambda line: "A" if line["A"] == method else "B"


class TestMakeStudy:
    def test_folders(self, data: Path, tmp_path: Path) -> None:
        """Each rater folder holds every sheet, the instruction and an answers template; the key is apart."""
        study = make_study(data, ["scale:crop"], [0.5, 1.5], 3, tmp_path / "s", height=H)
        for k in (1, 2, 3):
            folder = study / f"rater_{k}"
            names = sorted(p.name for p in folder.iterdir())
            assert names == ["INSTRUCTIONS.md", "answers.jsonl"] + [f"pair_{i:03d}.png" for i in range(1, 7)]
            text = (folder / "INSTRUCTIONS.md").read_text() + (folder / "answers.jsonl").read_text()
            assert INSTRUCTION in text
            assert "scale" not in text and "crop" not in text  # no method names for raters
            template = [json.loads(x) for x in (folder / "answers.jsonl").read_text().splitlines()]
            assert [t["file"] for t in template] == [f"pair_{i:03d}.png" for i in range(1, 7)]
            assert all(t["choice"] is None for t in template)
        key = key_of(study)
        assert len(key) == 3 * 2 * 3 and {(x["rater"], x["file"]) for x in key} == {
            (k, f"pair_{i:03d}.png") for k in (1, 2, 3) for i in range(1, 7)
        }
        assert {(x["image"], x["ratio"]) for x in key} == {(i, r) for i in IMAGES for r in (0.5, 1.5)}
        assert not [p for p in study.glob("rater_*/**/*") if "key" in p.name]
        assert len(list((study / "key" / "outputs").glob("*.png"))) == 2 * 2 * 3

    def test_sheet_matches_key(self, data: Path, tmp_path: Path) -> None:
        """Each sheet shows the key's A output left and B output right, as RGB PNG at the display height."""
        study = make_study(data, ["scale:crop"], [0.5], 2, tmp_path / "s", height=H)
        for line in key_of(study)[:3]:
            with Image.open(study / f"rater_{line['rater']}" / line["file"]) as im:
                assert im.mode == "RGB"
                sheet = np.asarray(im)
            outputs = study / "key" / "outputs"
            a, b = (np.asarray(Image.open(outputs / line[s + "_output"]).convert("RGB")) for s in "AB")
            img = np.asarray(Image.open(data / "images" / line["image"]).convert("RGB"))
            assert sheet.shape[0] > 2 * H and tuple(sheet[0, 0]) == (224, 224, 224)
            np.testing.assert_array_equal(sheet, np.asarray(_sheet(img, a, b, H)))
            assert not np.array_equal(sheet, np.asarray(_sheet(img, b, a, H)))

    def test_outputs_are_the_methods(self, data: Path, tmp_path: Path) -> None:
        """The cached outputs are what run_method gives (computed once, shared by all raters)."""
        study = make_study(data, ["scale:crop"], [0.5], 2, tmp_path / "s", height=H)
        img = np.asarray(Image.open(data / "images" / "b.png").convert("RGB"))
        want = run_method("crop", img, 0.5, np.zeros((0, 4))).image
        got = np.asarray(Image.open(study / "key" / "outputs" / "b_0.5x_crop.png"))
        np.testing.assert_array_equal(got, want)

    def test_sides_and_orders_randomised(self, data: Path, tmp_path: Path) -> None:
        """Within each rater the first method is A on about half the sheets; raters differ in order."""
        study = make_study(data, ["scale:crop"], [0.5, 1.5], 3, tmp_path / "s", height=H)
        key = key_of(study)
        orders = []
        for k in (1, 2, 3):
            mine = [x for x in key if x["rater"] == k]
            first_on_a = sum(x["A"] == x["pair"][0] for x in mine)
            assert first_on_a == 3  # 6 sheets: balanced
            orders.append([(x["image"], x["ratio"]) for x in mine])
        assert len({tuple(o) for o in orders}) == 3

    def test_deterministic(self, data: Path, tmp_path: Path) -> None:
        """The same seed writes the same key and sheets; another seed another key."""
        s1 = make_study(data, ["scale:crop"], [0.5], 2, tmp_path / "s1", height=H, seed=7)
        s2 = make_study(data, ["scale:crop"], [0.5], 2, tmp_path / "s2", height=H, seed=7)
        s3 = make_study(data, ["scale:crop"], [0.5], 2, tmp_path / "s3", height=H, seed=8)
        assert (s1 / "key" / "key.jsonl").read_bytes() == (s2 / "key" / "key.jsonl").read_bytes()
        for p in sorted((s1 / "rater_2").glob("*.png")):
            assert p.read_bytes() == (s2 / "rater_2" / p.name).read_bytes()
        assert (s1 / "key" / "key.jsonl").read_bytes() != (s3 / "key" / "key.jsonl").read_bytes()

    def test_refuses_to_overwrite(self, data: Path, tmp_path: Path) -> None:
        """An existing study is replaced only with force; a folder of other files never."""
        out = tmp_path / "s"
        make_study(data, ["scale:crop"], [0.5], 1, out, height=H)
        (out / "rater_1" / "answers.jsonl").write_text("precious\n")
        with pytest.raises(FileExistsError, match="--force"):
            make_study(data, ["scale:crop"], [0.5], 1, out, height=H)
        assert (out / "rater_1" / "answers.jsonl").read_text() == "precious\n"
        make_study(data, ["scale:crop"], [0.5], 2, out, height=H, force=True)
        assert (out / "rater_2").is_dir() and "precious" not in (
            out / "rater_1" / "answers.jsonl"
        ).read_text()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folders left
        other = tmp_path / "other"
        other.mkdir()
        (other / "notes.txt").write_text("mine")
        with pytest.raises(FileExistsError, match="not an objectir study"):
            make_study(data, ["scale:crop"], [0.5], 1, other, height=H, force=True)
        assert (other / "notes.txt").read_text() == "mine"
        (tmp_path / "empty").mkdir()
        make_study(data, ["scale:crop"], [0.5], 1, tmp_path / "empty", height=H)

    def test_unknown_and_unavailable_methods(
        self, data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
    ) -> None:
        """An unknown method lists the known ones; one that cannot run says why; nothing is written."""
        with pytest.raises(ValueError, match=r"unknown method 'nope'; choose from objectir, .*scale.*toy"):
            make_study(data, ["scale:nope"], [0.5], 1, tmp_path / "s", height=H)
        with pytest.raises(ValueError, match=r"unknown published method 'published:zz'.*toy"):
            make_study(data, ["scale:published:zz"], [0.5], 1, tmp_path / "s", height=H)
        real = ev_methods.available_methods
        monkeypatch.setattr(
            ev_methods,
            "available_methods",
            lambda: {**real(), "crop": "needs liblqr: apt install liblqr-1-0"},
        )
        with pytest.raises(ValueError, match=r"'crop' cannot run here: needs liblqr"):
            make_study(data, ["scale:crop"], [0.5], 1, tmp_path / "s", height=H)
        assert not (tmp_path / "s").exists()

    @pytest.mark.parametrize(
        ("pairs", "match"),
        [(["scale"], "A:B"), (["scale:scale"], "itself"), (["scale:crop", "crop:scale"], "twice")],
    )
    def test_bad_pairs(self, data: Path, tmp_path: Path, pairs: list[str], match: str) -> None:
        """Malformed, self- and repeated pairs raise ValueError."""
        with pytest.raises(ValueError, match=match):
            make_study(data, pairs, [0.5], 1, tmp_path / "s", height=H)

    def test_published_only_where_it_exists(self, data: Path, tmp_path: Path) -> None:
        """A published side gives sheets only for its images and ratios; none at all is an error."""
        study = make_study(data, ["published:toy:scale"], [0.5, 1.5], 2, tmp_path / "s", height=H)
        key = key_of(study)
        assert {(x["image"], x["ratio"]) for x in key} == {("a.png", 0.5)} and len(key) == 2
        assert key[0]["pair"] == ["published:toy", "scale"]
        out = np.asarray(Image.open(study / "key" / "outputs" / "a_0.5x_published-toy.png"))
        assert out.shape == (32, 24, 3) and tuple(out[0, 0]) == (200, 40, 40)
        meta = json.loads((study / "key" / "study.json").read_text())
        assert [s["ratio"] for s in meta["skipped"]] == [1.5]
        with pytest.raises(ValueError, match=r"no comparison.*exists at ratios 0.5"):
            make_study(data, ["published:toy:scale"], [1.5], 1, tmp_path / "t", height=H)

    def test_height_and_two_axis_ratios(self, data: Path, tmp_path: Path) -> None:
        """``(height_ratio, width_ratio)`` ratios: outputs of that size, ``[h, w]`` in the key, tags in
        the file names, no published side there; scores grouped and labelled per ratio."""
        pairs, ratios = ["scale:crop", "published:toy:scale"], [0.5, (0.5, 1.0), (0.75, 0.5)]
        study = make_study(data, pairs, ratios, 2, tmp_path / "s", height=H)
        key = key_of(study)
        assert {json.dumps(x["ratio"]) for x in key} == {"0.5", "[0.5, 1.0]", "[0.75, 0.5]"}
        assert {x["pair"][0] for x in key if isinstance(x["ratio"], list)} == {"scale"}  # no published
        img = np.asarray(Image.open(data / "images" / "b.png").convert("RGB"))
        out = study / "key" / "outputs"
        got = np.asarray(Image.open(out / "b_h0.5x_crop.png"))
        np.testing.assert_array_equal(got, run_method("crop", img, (0.5, 1.0), np.zeros((0, 4))).image)
        assert got.shape == (20, 64, 3)
        assert np.asarray(Image.open(out / "b_0.75x0.5_scale.png")).shape == (30, 32, 3)
        meta = json.loads((study / "key" / "study.json").read_text())
        assert meta["ratios"] == [0.5, [0.5, 1.0], [0.75, 0.5]]
        answer(study, side_of("crop"))
        scores = score_study(study)
        rows = {(c["first"], json.dumps(c["ratio"])): c for c in scores["comparisons"]}
        assert rows[("scale", "[0.5, 1.0]")]["judgements"] == 6
        assert rows[("scale", "[0.5, 1.0]")]["preference"] == 0.0
        assert ("published:toy", "[0.5, 1.0]") not in rows
        md = (study / "scores.md").read_text()
        assert "| scale vs crop | height 0.5x | 0 / 0 / 6 |" in md and "| 0.75x0.5 |" in md
        # one scale factor on a sheet: the input H pixels tall, half-height results H / 2 (and the
        # results' row H / 2 shorter than with full-height results); the sheet is what the key says
        line = next(x for x in key if x["ratio"] == [0.5, 1.0] and x["image"] == "b.png")
        a, b = (np.asarray(Image.open(out / line[s + "_output"]).convert("RGB")) for s in "AB")
        with Image.open(study / f"rater_{line['rater']}" / line["file"]) as im:
            np.testing.assert_array_equal(np.asarray(im.convert("RGB")), np.asarray(_sheet(img, a, b, H)))
        assert _sheet(img, img, img, H).height - _sheet(img, a, b, H).height == H // 2
        full = _sheet(img, img, img, H).height  # a width change: all three H tall, as before
        assert _sheet(img, img[:, :32], img[:, 32:], H).height == full

    @pytest.mark.parametrize("ratios", [[(1.0, 1.0)], [(0.5,)], [True], ["x"], [(0.5, -1.0)], []])
    def test_bad_ratios(self, data: Path, tmp_path: Path, ratios: list[Any]) -> None:
        """Ratios that are not positive numbers or (height, width) pairs, or change nothing, raise."""
        with pytest.raises(ValueError, match="ratios must be positive numbers"):
            make_study(data, ["scale:crop"], ratios, 1, tmp_path / "s", height=H)
        assert not (tmp_path / "s").exists()

    def test_objectir_alias(self, data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        """``objectir`` runs retarget(image, ratio) with its own detection (no boxes given)."""
        calls: list[tuple[tuple[Any, ...], dict[str, Any]]] = []
        mod = sys.modules["objectir.retarget"]
        real = mod.retarget

        def spy(*args: Any, **kwargs: Any) -> Any:
            calls.append((args, kwargs))
            return real(*args, **kwargs)

        monkeypatch.setattr(mod, "retarget", spy)
        study = make_study(data, ["objectir:scale"], [0.5], 1, tmp_path / "s", height=H, limit=1)
        alias = [c for c in calls if "method" not in c[1]]  # (availability probes run other methods)
        assert len(alias) == 1 and alias[0][1] == {"retargeter": None} and alias[0][0][1] == 0.5
        out = np.asarray(Image.open(study / "key" / "outputs" / "a_0.5x_objectir.png"))
        assert out.shape == (32, 24, 3)


class TestScoreStudy:
    @pytest.fixture
    def study(self, data: Path, tmp_path: Path) -> Path:
        return make_study(data, ["crop:scale"], [0.5, 1.5], 3, tmp_path / "s", height=H)

    def test_known_winner(self, study: Path) -> None:
        """Raters who always pick crop give crop preference 1, a Wilson interval up to 1, full agreement."""
        answer(study, side_of("crop"), strength=3, reason="Objects keep their shape")
        scores = score_study(study)
        assert [(c["first"], c["second"], c["ratio"]) for c in scores["comparisons"]] == [
            ("crop", "scale", 0.5),
            ("crop", "scale", 1.5),
        ]
        for c in scores["comparisons"]:
            assert (c["judgements"], c["first_wins"], c["ties"], c["second_wins"]) == (9, 9, 0, 0)
            assert c["preference"] == 1.0 and c["majority"] == 1.0 and c["images_first"] == 3
            lo, hi = c["ci95"]
            assert hi == 1.0 and lo == pytest.approx(_wilson(9, 9)[0]) and 0.6 < lo < 0.75
            assert c["ci95_images"] == [1.0, 1.0]
            assert c["agreement"] == 1.0 and c["fleiss_kappa"] is None  # one category: kappa undefined
            assert c["strength_first"] == 3.0 and c["strength_second"] is None
        assert scores["bradley_terry"] == []  # two methods only
        assert dict(scores["reasons"]["crop"])["shape"] == 18
        assert scores["missing"] == {
            "answer_files": [],
            "unanswered": {"rater_1": 0, "rater_2": 0, "rater_3": 0},
            "unanswered_total": 0,
        }
        saved = json.loads((study / "scores.json").read_text())
        assert saved == scores
        assert "| crop vs scale | 0.5x | 9 / 0 / 0 | 1.00 |" in (study / "scores.md").read_text()

    @pytest.mark.skipif(sys.platform == "win32", reason="POSIX permissions")
    def test_written_atomically_with_usual_permissions(self, study: Path) -> None:
        """Study and score files are written through objectir._io.atomic_write: the usual
        0o666 & ~umask permissions (not mkstemp's 0o600), no temporary files left behind."""
        answer(study, side_of("crop"))
        score_study(study)
        mask = os.umask(0)
        os.umask(mask)
        want = 0o666 & ~mask
        for p in [study / "scores.json", study / "scores.md", study / "key" / "study.json",
                  *sorted((study / "rater_1").iterdir())]:  # fmt: skip
            assert p.stat().st_mode & 0o777 == want, p
        assert not [p for p in study.rglob("*.tmp")]

    def test_ties_count_half(self, study: Path) -> None:
        """Rater 1 picks crop, raters 2 and 3 answer '=': preference (3 + 6/2) / 9 per ratio."""
        answer(study, lambda line: side_of("crop")(line) if line["rater"] == 1 else "=")
        c = score_study(study, write=False)["comparisons"][0]
        assert (c["first_wins"], c["ties"], c["second_wins"]) == (3, 6, 0)
        assert c["preference"] == pytest.approx(6 / 9)
        assert c["majority"] == 1.0  # each image: one vote for crop, none against
        assert c["agreement"] == pytest.approx(1 / 3)  # per sheet 3 rater pairs, 1 agrees (the two ties)
        assert not (study / "scores.json").exists()

    def test_missing_answers_are_counted(self, study: Path) -> None:
        """A missing answers file and unanswered sheets are counted, not fatal."""
        answer(study, side_of("scale"))
        (study / "rater_3" / "answers.jsonl").unlink()
        lines = (study / "rater_2" / "answers.jsonl").read_text().splitlines()
        lines[0] = json.dumps({"file": json.loads(lines[0])["file"], "choice": None})
        (study / "rater_2" / "answers.jsonl").write_text("\n".join(lines[:4]) + "\n")
        scores = score_study(study, write=False)
        assert scores["missing"] == {
            "answer_files": ["rater_3/answers.jsonl"],
            "unanswered": {"rater_1": 0, "rater_2": 3, "rater_3": 6},
            "unanswered_total": 9,
        }
        assert sum(c["judgements"] for c in scores["comparisons"]) == 6 + 3
        assert all(c["preference"] == 0.0 for c in scores["comparisons"])

    def test_template_scores_nothing(self, study: Path) -> None:
        """The untouched answers templates give no judgements, every sheet unanswered."""
        scores = score_study(study, write=False)
        assert scores["missing"]["unanswered_total"] == 18
        assert all(c["judgements"] == 0 and c["preference"] is None for c in scores["comparisons"])

    def test_errors_name_file_and_line(self, study: Path) -> None:
        """Unknown sheets, malformed JSON, bad choices and strengths raise ValueError naming file and line."""
        path = study / "rater_2" / "answers.jsonl"
        good = '{"file": "pair_001.png", "choice": "A"}'
        cases = [
            (
                '{"file": "pair_999.png", "choice": "A"}',
                r"answers\.jsonl, line 2: sheet 'pair_999\.png' does not",
            ),
            ('{"file": "pair_002.png", "choice": "A"', r"rater_2.answers\.jsonl, line 2: malformed JSON"),
            (
                '{"file": "pair_002.png", "choice": "C"}',
                r"line 2: choice must be \"A\", \"B\" or \"=\", got 'C'",
            ),
            ('{"file": "pair_002.png", "choice": "B", "strength": 5}', r"line 2: strength must be 1, 2, 3"),
            (good, r"line 2: pair_001\.png is answered twice \(first on line 1\)"),
        ]
        for bad, match in cases:
            path.write_text(good + "\n" + bad + "\n")
            with pytest.raises(ValueError, match=match):
                score_study(study, write=False)

    def test_not_a_study(self, tmp_path: Path) -> None:
        """A folder without a key raises FileNotFoundError."""
        with pytest.raises(FileNotFoundError, match="no key"):
            score_study(tmp_path)

    def test_refuses_to_overwrite(self, study: Path) -> None:
        """Scores are overwritten only with force."""
        score_study(study)
        with pytest.raises(FileExistsError, match=r"scores\.json"):
            score_study(study)
        score_study(study, force=True)
        assert not [p for p in study.iterdir() if p.name.endswith(".tmp")]

    def test_bradley_terry_three_methods(self, tmp_path: Path) -> None:
        """Raters preferring scale > crop > toy in every pair give Bradley-Terry strengths in that order."""
        data = make_dataset(tmp_path / "data", published=tuple(IMAGES))
        study = make_study(
            data,
            ["scale:crop", "crop:published:toy", "published:toy:scale"],
            [0.5],
            2,
            tmp_path / "s",
            height=H,
        )
        rank = {"scale": 0, "crop": 1, "published:toy": 2}
        answer(study, lambda line: "A" if rank[line["A"]] < rank[line["B"]] else "B")
        scores = score_study(study, write=False)
        assert [c["preference"] for c in scores["comparisons"]] == [1.0, 1.0, 0.0]
        (bt,) = scores["bradley_terry"]
        assert [m["method"] for m in bt["methods"]] == ["scale", "crop", "published:toy"]
        s = [m["strength"] for m in bt["methods"]]
        assert s[0] > s[1] > s[2] > 0 and sum(s) == pytest.approx(1.0)


class TestStatistics:
    def test_wilson(self) -> None:
        """The Wilson interval of 5 of 10 is the textbook 0.2366-0.7634; 0 of n starts at exactly 0."""
        lo, hi = _wilson(5, 10)
        assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
        assert _wilson(0, 6)[0] == 0.0 and _wilson(6, 6)[1] == 1.0

    def test_fleiss_kappa(self) -> None:
        """Two sheets, one agreed and one split: agreement 1/2, kappa (1/2 - 5/8) / (3/8) = -1/3."""
        agree, kappa, n = _agreement([["first", "first"], ["first", "second"], ["tie"]])
        assert n == 2 and agree == 0.5 and kappa == pytest.approx(-1 / 3)


class TestSplit:
    def test_parts_cover_each_raters_sheets_once(self, data: Path, tmp_path: Path) -> None:
        """Each rater's sheets go to runs of consecutive sheets, the first ones larger, with
        their sheets, instructions naming them and a template; nothing else changes."""
        study = make_study(data, ["scale:crop"], [0.5, 1.5], 2, tmp_path / "s", height=H)
        before = sorted(str(p.relative_to(study)) for p in study.rglob("*"))
        folders = split_study(study, 4)
        assert [f.relative_to(study).as_posix() for f in folders] == [
            f"rater_{k}/part_{j}" for k in (1, 2) for j in (1, 2, 3, 4)
        ]
        for k in (1, 2):
            parts = [
                sorted(p.name for p in (study / f"rater_{k}" / f"part_{j}").glob("pair_*"))
                for j in (1, 2, 3, 4)
            ]
            assert [len(p) for p in parts] == [2, 2, 1, 1] and [f for p in parts for f in p] == [
                f"pair_{i:03d}.png" for i in range(1, 7)
            ]
            for j, files in enumerate(parts, 1):
                folder = study / f"rater_{k}" / f"part_{j}"
                for f in files:
                    assert (folder / f).read_bytes() == (study / f"rater_{k}" / f).read_bytes()
                text = (folder / "INSTRUCTIONS.md").read_text()
                assert INSTRUCTION in text and f"This folder holds {len(files)} sheets, `{files[0]}`" in text
                assert [
                    json.loads(x)["file"] for x in (folder / "answers.jsonl").read_text().splitlines()
                ] == files
        after = {str(p.relative_to(study)) for p in study.rglob("*")}
        assert set(before) <= after and all("part_" in p for p in after - set(before))

    def test_score_reads_the_parts(self, data: Path, tmp_path: Path) -> None:
        """Answers in the parts count as the rater's; a sheet answered twice and a part without
        answers are reported; splitting again needs force."""
        study = make_study(data, ["scale:crop"], [0.5, 1.5], 2, tmp_path / "s", height=H)
        split_study(study, 2)
        key = key_of(study)
        for line in key:
            folder = next(
                p for p in (study / f"rater_{line['rater']}").glob("part_*") if (p / line["file"]).exists()
            )
            path = folder / "answers.jsonl"
            lines = [json.loads(x) for x in path.read_text().splitlines()]
            for x in lines:
                if x["file"] == line["file"]:
                    x["choice"] = "A" if line["A"] == "crop" else "B"
            path.write_text("".join(json.dumps(x) + "\n" for x in lines))
        stray = study / "rater_1" / "part_old"  # not a part of the study's: ignored, kept
        stray.mkdir()
        (stray / "answers.jsonl").write_text("not json\n")
        scores = score_study(study)
        assert scores["study"]["judgements"] == 12 and scores["missing"]["unanswered_total"] == 0
        assert all(c["preference"] == 0.0 for c in scores["comparisons"])  # crop always chosen
        first = key[0]
        (study / f"rater_{first['rater']}" / "answers.jsonl").write_text(
            json.dumps({"file": first["file"], "choice": "="}) + "\n"
        )
        with pytest.raises(
            ValueError, match=f"{first['file']} of rater_{first['rater']} is answered in both"
        ):
            score_study(study, force=True)
        with pytest.raises(FileExistsError, match="already split"):
            split_study(study, 3)
        split_study(study, 3, force=True)  # the parts' answers are gone
        assert (stray / "answers.jsonl").read_text() == "not json\n"
        (study / f"rater_{first['rater']}" / "answers.jsonl").unlink()
        (study / "rater_2" / "part_3" / "answers.jsonl").unlink()
        scores = score_study(study, force=True)
        assert scores["study"]["judgements"] == 0
        assert "rater_2/part_3/answers.jsonl" in scores["missing"]["answer_files"]

    @pytest.mark.parametrize("parts", [0, 7, True, 1.5])
    def test_bad_parts(self, data: Path, tmp_path: Path, parts: Any) -> None:
        """``parts`` must be an int from 1 to the sheets per rater."""
        study = make_study(data, ["scale:crop"], [0.5, 1.5], 1, tmp_path / "s", height=H)
        with pytest.raises(ValueError, match="parts must be an int from 1 to the sheets per rater"):
            split_study(study, parts)
        with pytest.raises(FileNotFoundError, match="not a study"):
            split_study(tmp_path, 2)

    def test_cli(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """objectir study split: 0, then 1 without --force, 2 for a bad --parts."""
        study = make_study(data, ["scale:crop"], [0.5], 1, tmp_path / "s", height=H)
        assert main(["study", "split", str(study), "--parts", "3"]) == 0
        assert "wrote 3 part folder(s)" in capsys.readouterr().out
        assert main(["study", "split", str(study), "--parts", "3"]) == 1
        assert main(["study", "split", str(study), "--parts", "9", "--force"]) == 2


class TestCli:
    def test_make_and_score(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """objectir study make/score: 0 on success, 1 refusing to overwrite, 2 for bad input."""
        out = str(tmp_path / "s")
        make = ["study", "make", str(data), "--pair", "scale:crop", "--ratios", "0.5", "--raters", "2"]
        make += ["--out", out, "--height", str(H), "-q"]
        assert main(make) == 0
        assert main(make) == 1
        assert "objectir study: refusing to overwrite" in capsys.readouterr().err
        assert main([*make, "--force", "--seed", "3"]) == 0
        assert main([*make[:4], "scale:nope", *make[5:], "--force"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("objectir study: unknown method 'nope'") and err.count("\n") == 1
        answer(Path(out), side_of("crop"))
        assert main(["study", "score", out]) == 0
        assert "| scale vs crop | 0.5x | 0 / 0 / 6 | 0.00 |" in capsys.readouterr().out
        assert main(["study", "score", out]) == 1
        (Path(out) / "rater_1" / "answers.jsonl").write_text('{"file": "pair_001.png", "choice": "A"\n')
        assert main(["study", "score", out, "--force"]) == 2
        assert "line 1: malformed JSON" in capsys.readouterr().err
        assert main(["study", "score", str(tmp_path)]) == 2

    def test_faces_cascades_without_opencv(
        self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
    ) -> None:
        """study make --faces cascades without OpenCV exits 2 with one line naming the extra."""
        from objectir.retarget import _face_detector

        monkeypatch.setitem(sys.modules, "cv2", None)
        _face_detector.cache_clear()
        try:
            args = ["study", "make", str(data), "--pair", "objectir:scale", "--faces", "cascades"]
            assert main([*args, "--raters", "1", "--height", str(H), "--out", str(tmp_path / "s"), "-q"]) == 2
            err = capsys.readouterr().err
            assert err.startswith("objectir study:") and "objectir[opencv]" in err and err.count("\n") == 1
            assert not (tmp_path / "s").exists()
        finally:
            _face_detector.cache_clear()

    def test_height_ratios(self, data: Path, tmp_path: Path) -> None:
        """``--height-ratios`` alone rates only height changes; with ``--ratios`` both."""
        base = ["study", "make", str(data), "--pair", "scale:crop", "--raters", "1", "--height", str(H), "-q"]
        assert main([*base, "--height-ratios", "0.5,1.5", "--out", str(tmp_path / "h")]) == 0
        assert {json.dumps(x["ratio"]) for x in key_of(tmp_path / "h")} == {"[0.5, 1.0]", "[1.5, 1.0]"}
        assert main([*base, "--ratios", "0.5", "--height-ratios", "0.5", "--out", str(tmp_path / "b")]) == 0
        assert {json.dumps(x["ratio"]) for x in key_of(tmp_path / "b")} == {"0.5", "[0.5, 1.0]"}
        assert main([*base, "--out", str(tmp_path / "d")]) == 0
        assert {x["ratio"] for x in key_of(tmp_path / "d")} == {0.5}


class TestAxisVariant:
    def test_axis_option_changes_the_objectir_side_and_is_recorded(self, data: Path, tmp_path: Path) -> None:
        """``axis=`` rates a variant of the default: its outputs are those of a Retargeter with
        that config, and study.json records the config; without it, the default."""
        import dataclasses

        import objectir
        from objectir.axis import BANDED

        cfg = dataclasses.replace(BANDED, rank=6.0)
        study = make_study(data, ["objectir:scale"], [0.5], 1, tmp_path / "v", height=H, axis=cfg)
        meta = json.loads((study / "key" / "study.json").read_text())
        assert meta["axis"] == dataclasses.asdict(cfg)
        img = np.asarray(Image.open(data / "images" / "b.png").convert("RGB"))
        want = objectir.retarget(img, 0.5, retargeter=objectir.Retargeter(axis=cfg))
        got = np.asarray(Image.open(study / "key" / "outputs" / "b_0.5x_objectir.png"))
        assert np.array_equal(got, want)
        plain = make_study(data, ["objectir:scale"], [0.5], 1, tmp_path / "d", height=H)
        assert json.loads((plain / "key" / "study.json").read_text())["axis"] is None
        assert np.array_equal(
            np.asarray(Image.open(plain / "key" / "outputs" / "b_0.5x_objectir.png")),
            objectir.retarget(img, 0.5),
        )
        with pytest.raises(ValueError, match="AxisConfig"):
            make_study(data, ["objectir:scale"], [0.5], 1, tmp_path / "x", height=H, axis={"bands": 8})

    def test_faces_option(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """``faces=`` (``--faces``) gives the objectir side another face detector: its outputs are
        those of ``Retargeter(faces=...)``, study.json records the name; an unknown name fails."""
        import objectir

        study = make_study(data, ["objectir:scale"], [0.5], 1, tmp_path / "f", height=H, faces="mtcnn")
        assert json.loads((study / "key" / "study.json").read_text())["faces"] == "mtcnn"
        img = np.asarray(Image.open(data / "images" / "b.png").convert("RGB"))
        want = objectir.retarget(img, 0.5, retargeter=objectir.Retargeter(faces="mtcnn"))
        got = np.asarray(Image.open(study / "key" / "outputs" / "b_0.5x_objectir.png"))
        assert np.array_equal(got, want)
        with pytest.raises(ValueError, match="faces must be one of"):
            make_study(data, ["objectir:scale"], [0.5], 1, tmp_path / "x", height=H, faces="haar")
        args = ["study", "make", str(data), "--pair", "objectir:scale", "--raters", "1", "--height", str(H)]
        assert main([*args, "--out", str(tmp_path / "c"), "--faces", "cascades", "-q"]) == 0
        assert json.loads((tmp_path / "c" / "key" / "study.json").read_text())["faces"] == "cascades"
        capsys.readouterr()
        assert main([*args, "--out", str(tmp_path / "d"), "--faces", "haar", "-q"]) == 2
        assert "faces must be one of" in capsys.readouterr().err

    def test_changed_only(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """``changed_only`` rates a variant only where its output differs from the default's: a
        stretch bound changes nothing at 0.5x, so only the 1.5x comparisons get sheets, and the
        0.5x ones are listed as unchanged; a variant that changes nothing leaves nothing to rate."""
        from objectir.axis import AxisConfig

        cfg = AxisConfig(max_scale=1.6)  # only enlargements feel it
        pair = ["objectir:auto+det"]
        study = make_study(data, pair, [0.5, 1.5], 1, tmp_path / "c", height=H, axis=cfg, changed_only=0.5)
        meta = json.loads((study / "key" / "study.json").read_text())
        keys = key_of(study)
        assert keys and {k["ratio"] for k in keys} == {1.5} and meta["changed_only"] == 0.5
        assert meta["unchanged"] and {u["ratio"] for u in meta["unchanged"]} == {0.5}
        assert len(keys) + len(meta["unchanged"]) == 2 * len(meta["images"])
        full = make_study(data, pair, [0.5, 1.5], 1, tmp_path / "f", height=H, axis=cfg)
        assert len(key_of(full)) == 2 * len(meta["images"])
        assert json.loads((full / "key" / "study.json").read_text())["unchanged"] == []
        with pytest.raises(ValueError, match="nothing to rate"):
            make_study(data, pair, [0.5], 1, tmp_path / "n", height=H, axis=cfg, changed_only=0.5)
        with pytest.raises(ValueError, match="changed_only must be"):
            make_study(data, pair, [0.5], 1, tmp_path / "b", height=H, changed_only=-1)
        args = [
            "study",
            "make",
            str(data),
            "--pair",
            "objectir:auto+det",
            "--raters",
            "1",
            "--height",
            str(H),
        ]
        out = str(tmp_path / "cli")
        assert (
            main(
                [
                    *args,
                    "--ratios",
                    "0.5,1.5",
                    "--axis",
                    "max_scale=1.6",
                    "--changed-only",
                    "--out",
                    out,
                    "-q",
                ]
            )
            == 0
        )
        assert "left out, their two outputs within 0.5 grey levels" in capsys.readouterr().out
        assert {k["ratio"] for k in key_of(Path(out))} == {1.5}

    def test_cli_axis_option(self, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """``--axis banded,rank=6,crop=0`` parses into BANDED with two changes; bad options exit 2
        with a message naming the option."""
        from objectir.axis import BANDED

        out = str(tmp_path / "s")
        args = ["study", "make", str(data), "--pair", "objectir:scale", "--raters", "1", "--height", str(H)]
        assert main([*args, "--out", out, "--axis", "banded,rank=6,crop=0", "-q"]) == 0
        meta = json.loads((Path(out) / "key" / "study.json").read_text())
        assert (
            meta["axis"]["bands"] == BANDED.bands
            and meta["axis"]["rank"] == 6.0
            and meta["axis"]["crop"] == 0.0
        )
        capsys.readouterr()
        for bad in ("bands=eight", "colour=3", "per_term=maybe", "rank"):
            with pytest.raises(SystemExit) as exc:
                main([*args, "--out", str(tmp_path / "bad"), "--axis", bad, "-q"])
            assert exc.value.code == 2 and "--axis" in capsys.readouterr().err
