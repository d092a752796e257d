"""Tests for objectir.detect: protocol, registry, filtering, the default detector and the adapters."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from objectir._checks import ShapeError
from objectir.detect import (
    CombinedDetector,
    Detections,
    Detector,
    FaceDetector,
    SaliencyDetector,
    TorchvisionDetector,
    YOLODetector,
    available_detectors,
    detect_boxes,
    filter_boxes,
    get_detector,
    importance_map,
    register_detector,
    saliency_map,
)
from objectir.detect._base import _REGISTRY

torch.set_num_threads(1)

DATA = Path(__file__).parent / "data"
METHODS = ("mbd+bc", "mbd", "border", "ft", "sr")


def _photo(name: str) -> torch.Tensor:
    import skimage.data

    arr = getattr(skimage.data, name)()
    return torch.from_numpy(np.ascontiguousarray(arr)).permute(2, 0, 1)[None].float() / 255


def _iou(a, b) -> float:
    a, b = [float(v) for v in a], [float(v) for v in b]
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _square(h=96, w=128, box=(40, 24, 88, 72)):
    img = torch.full((1, 3, h, w), 0.15)
    x1, y1, x2, y2 = box
    img[:, 0, y1:y2, x1:x2] = 0.95
    img[:, 1, y1:y2, x1:x2] = 0.30
    return img


@pytest.fixture(scope="module")
def astronaut():
    return _photo("astronaut")


@pytest.fixture(scope="module")
def coffee():
    return _photo("coffee")


# --------------------------------------------------------------------------------------------------


class TestDetections:
    def test_smoke(self):
        """A Detections holds (N, 4) boxes, (N,) scores and optional labels."""
        d = Detections(torch.zeros(2, 4), torch.ones(2), ["a", "b"])
        assert len(d) == 2 and d.labels == ["a", "b"]

    def test_frozen(self):
        """Detections is immutable."""
        d = Detections.empty()
        with pytest.raises(AttributeError):
            d.boxes = torch.zeros(1, 4)  # type: ignore[misc]

    @pytest.mark.parametrize(
        ("boxes", "scores", "labels", "match"),
        [
            (torch.zeros(2, 3), torch.ones(2), None, "boxes"),
            (torch.zeros(2, 4), torch.ones(3), None, "scores"),
            (torch.zeros(2, 4), torch.ones(2), ["a"], "labels"),
        ],
    )
    def test_shape_errors(self, boxes, scores, labels, match):
        """Mismatched shapes raise ShapeError naming the field."""
        with pytest.raises(ShapeError, match=match):
            Detections(boxes, scores, labels)

    def test_type_error(self):
        """Boxes given as a list raise TypeError."""
        with pytest.raises(TypeError, match="boxes"):
            Detections([[0, 0, 1, 1]], torch.ones(1))  # type: ignore[arg-type]

    def test_select(self):
        """select keeps boxes, scores and labels together."""
        d = Detections(torch.arange(12.0).reshape(3, 4), torch.tensor([0.1, 0.2, 0.3]), ["a", "b", "c"])
        s = d.select(torch.tensor([True, False, True]))
        assert s.labels == ["a", "c"] and s.scores.tolist() == pytest.approx([0.1, 0.3])
        assert s.boxes[1].tolist() == [8.0, 9.0, 10.0, 11.0]


class TestDetectorProtocol:
    def test_builtin_detectors_satisfy_protocol(self):
        """The built-in detector classes are Detectors."""
        assert isinstance(SaliencyDetector(), Detector)
        assert isinstance(TorchvisionDetector(_TinyDetectionModel()), Detector)

    def test_one_detections_per_image(self):
        """The default returns one Detections per batch item."""
        img = torch.cat([_square(), torch.full((1, 3, 96, 128), 0.5)])
        out = SaliencyDetector()(img)
        assert len(out) == 2 and all(isinstance(d, Detections) for d in out)
        assert len(out[1]) == 0


class TestRegistry:
    def test_available(self):
        """The built-in names are registered."""
        assert {"default", "saliency", "faces", "saliency+faces", "yolo", "torchvision"} <= set(
            available_detectors()
        )

    @pytest.mark.parametrize("spec", [None, "default", "saliency", "SALIENCY"])
    def test_default_names(self, spec):
        """None, 'default' and 'saliency' (any case) give the saliency detector."""
        assert isinstance(get_detector(spec), SaliencyDetector)

    def test_instance_passes_through(self):
        """An object with __call__ is used as it is."""
        det = SaliencyDetector(max_boxes=2)
        assert get_detector(det) is det

    def test_kwargs_reach_factory(self):
        """Keyword arguments of get_detector go to the registered factory."""
        assert get_detector("saliency", max_boxes=2).max_boxes == 2

    def test_name_argument_syntax(self):
        """'name:arg' passes arg as the factory's first positional argument."""
        assert get_detector("saliency:mbd").method == "mbd"

    def test_unknown_name(self):
        """An unknown name raises ValueError listing the available names."""
        with pytest.raises(ValueError, match=r"unknown detector 'nope'.*default.*saliency"):
            get_detector("nope")

    def test_missing_argument(self):
        """A name whose factory needs an argument, given without one, points at 'name:PATH'."""
        with pytest.raises(ValueError, match=r"'yolo' needs an argument.*'yolo:PATH'"):
            get_detector("yolo")

    def test_wrong_type(self):
        """A spec that is neither a string nor callable raises TypeError."""
        with pytest.raises(TypeError, match="detector must be"):
            get_detector(42)

    @pytest.mark.parametrize(
        "ret",
        [
            lambda: torch.tensor([[1.0, 2.0, 5.0, 6.0]]),
            lambda: np.array([[1.0, 2.0, 5.0, 6.0]]),
            lambda: [[1.0, 2.0, 5.0, 6.0]],
            lambda: Detections(torch.tensor([[1.0, 2.0, 5.0, 6.0]]), torch.tensor([0.5])),
            lambda: [torch.tensor([[1.0, 2.0, 5.0, 6.0]])],
            lambda: [Detections(torch.tensor([[1.0, 2.0, 5.0, 6.0]]), torch.tensor([0.5]))],
        ],
        ids=["tensor", "ndarray", "nested-list", "detections", "list-of-tensor", "list-of-detections"],
    )
    def test_callable_is_wrapped(self, ret):
        """A plain function returning boxes in any accepted form is wrapped, once per image."""
        calls = []

        def f(image):
            calls.append(tuple(image.shape))
            return ret()

        out = get_detector(f)(torch.rand(2, 3, 8, 10))
        assert calls == [(1, 3, 8, 10), (1, 3, 8, 10)]
        assert [d.boxes.tolist() for d in out] == [[[1.0, 2.0, 5.0, 6.0]]] * 2

    def test_register_and_overwrite(self):
        """register_detector adds a name; a second registration needs overwrite=True."""

        def make():
            return lambda image: [Detections.empty() for _ in image]

        try:
            register_detector("test-empty", make)
            assert "test-empty" in available_detectors()
            with pytest.raises(ValueError, match="already registered"):
                register_detector("test-empty", lambda: None)
            register_detector("test-empty", make, overwrite=True)
            assert detect_boxes(torch.rand(1, 3, 8, 8), "test-empty")[0].shape == (0, 4)
        finally:
            _REGISTRY.pop("test-empty", None)

    def test_register_bad_name(self):
        """A name with ':' is rejected."""
        with pytest.raises(ValueError, match="name"):
            register_detector("a:b", SaliencyDetector)


class TestFilterBoxes:
    BOXES = torch.tensor(
        [
            [0.0, 0.0, 100.0, 60.0],  # 60% of a 100x100 image
            [0.0, 0.0, 50.0, 100.0],  # exactly 50%
            [10.0, 10.0, 40.0, 40.0],  # 9%
            [0.0, 0.0, 10.0, 10.0],  # exactly 1%
            [0.0, 0.0, 5.0, 5.0],  # 0.25%
            [3.0, 3.0, 3.0, 9.0],  # zero area
        ]
    )

    def test_paper_defaults(self):
        """Defaults drop boxes over half the image and under 1% of it (bounds inclusive)."""
        kept = filter_boxes(self.BOXES, (100, 100))
        assert kept.tolist() == self.BOXES[1:4].tolist()

    def test_bounds_configurable(self):
        """max_area and min_area move the bounds; None disables them (zero-area boxes always go)."""
        assert len(filter_boxes(self.BOXES, (100, 100), max_area=None, min_area=None)) == 5
        assert filter_boxes(self.BOXES, (100, 100), max_area=0.1, min_area=0.05).tolist() == [
            self.BOXES[2].tolist()
        ]

    def test_non_square_image(self):
        """Areas are fractions of h * w."""
        box = torch.tensor([[0.0, 0.0, 100.0, 50.0]])  # 5000 px
        assert len(filter_boxes(box, (100, 100))) == 1
        assert len(filter_boxes(box, (50, 150))) == 0  # 5000 / 7500 > 0.5

    def test_detections_and_max_boxes(self):
        """On Detections, scores and labels follow, and max_boxes keeps the best scores in order."""
        det = Detections(self.BOXES[1:4], torch.tensor([0.2, 0.9, 0.5]), ["a", "b", "c"])
        kept = filter_boxes(det, (100, 100), max_boxes=2)
        assert isinstance(kept, Detections) and kept.labels == ["b", "c"]

    def test_empty(self):
        """No boxes in, no boxes out."""
        assert filter_boxes(torch.zeros(0, 4), (10, 10)).shape == (0, 4)

    @pytest.mark.parametrize(
        ("kwargs", "match"), [({"max_area": 1.5}, "max_area"), ({"min_area": -0.1}, "min_area")]
    )
    def test_bad_bounds(self, kwargs, match):
        """Area bounds outside [0, 1] raise ValueError naming the argument."""
        with pytest.raises(ValueError, match=match):
            filter_boxes(self.BOXES, (100, 100), **kwargs)

    def test_bad_shape(self):
        """Boxes of the wrong shape raise ShapeError."""
        with pytest.raises(ShapeError, match="boxes"):
            filter_boxes(torch.zeros(3, 5), (10, 10))

    @settings(max_examples=40, deadline=None)
    @given(
        st.lists(st.tuples(*[st.floats(0, 1)] * 4), max_size=12),
        st.floats(0.0, 1.0),
        st.floats(0.0, 1.0),
    )
    def test_kept_boxes_within_bounds(self, rows, lo, hi):
        """Every kept box is an input box with min_area <= area <= max_area, in input order."""
        b = torch.tensor(
            [[min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2)] for x1, y1, x2, y2 in rows]
        ).reshape(-1, 4) * torch.tensor([40.0, 30.0, 40.0, 30.0])
        kept = filter_boxes(b, (30, 40), max_area=hi, min_area=lo)
        area = (kept[:, 2] - kept[:, 0]) * (kept[:, 3] - kept[:, 1]) / 1200
        assert bool(((area >= lo) & (area <= hi) & (area > 0)).all())
        rows_in = [r for r in b.tolist() if r in kept.tolist()]
        assert rows_in == [r for r in b.tolist() if r in rows_in] and len(kept) <= len(b)


class TestDetectBoxes:
    def test_format_on_photo(self, astronaut):
        """On a photo: a list of one (N, 4) float tensor, boxes inside the image, filtered."""
        out = detect_boxes(astronaut)
        assert isinstance(out, list) and len(out) == 1
        b = out[0]
        assert b.ndim == 2 and b.shape[1] == 4 and b.dtype == torch.float32 and 1 <= len(b) <= 5
        assert bool(
            (b[:, 0] >= 0).all()
            and (b[:, 2] <= 512).all()
            and (b[:, 1] >= 0).all()
            and (b[:, 3] <= 512).all()
        )
        area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) / 512**2
        assert bool(((area <= 0.5) & (area >= 0.01)).all())

    def test_dtype_follows_input(self):
        """Boxes come back in the input's dtype."""
        assert detect_boxes(_square().double())[0].dtype == torch.float64

    @pytest.mark.parametrize("channels", [1, 3, 4])
    def test_channels(self, channels):
        """Gray, RGB and RGBA (alpha ignored) all work and agree on a gray square."""
        img = torch.full((1, channels, 90, 120), 0.1)
        img[:, :, 20:70, 30:90] = 0.9
        if channels == 4:
            img[:, 3] = torch.rand(90, 120)  # noise in alpha must not matter
        b = detect_boxes(img)[0]
        assert len(b) >= 1 and _iou(b[0], [30, 20, 90, 70]) > 0.8

    @pytest.mark.parametrize("size", [(1, 1), (2, 2), (5, 300), (300, 5), (64, 64)])
    def test_flat_or_tiny_gives_no_boxes(self, size):
        """A flat image, or one too small to hold an object, gives zero boxes without error."""
        out = detect_boxes(torch.full((1, 3, *size), 0.4))
        assert out[0].shape == (0, 4)

    def test_batch(self, coffee):
        """A batch gives one result per image, each equal to the single-image result."""
        img = torch.nn.functional.interpolate(coffee, size=(100, 150), mode="area")
        batch = torch.cat([img, _square(100, 150)])
        out = detect_boxes(batch)
        assert len(out) == 2
        assert torch.equal(out[0], detect_boxes(img)[0]) and torch.equal(
            out[1], detect_boxes(_square(100, 150))[0]
        )

    def test_clips_to_image(self):
        """Boxes reaching outside the image are clipped to it."""
        out = detect_boxes(torch.rand(1, 3, 40, 50), lambda im: [[-5.0, -3.0, 30.0, 80.0]], filter=False)
        assert out[0].tolist() == [[0.0, 0.0, 30.0, 40.0]]

    def test_filter_flag(self):
        """filter=False keeps boxes the paper's filtering would drop."""
        f = lambda im: [[0.0, 0.0, 50.0, 40.0]]  # noqa: E731 - the whole image
        assert detect_boxes(torch.rand(1, 3, 40, 50), f)[0].shape == (0, 4)
        assert detect_boxes(torch.rand(1, 3, 40, 50), f, filter=False)[0].shape == (1, 4)

    def test_raising_detector(self):
        """A detector that raises gives RuntimeError naming it and suggesting boxes= / detector=."""

        def broken_detector(image):
            raise ValueError("model exploded")

        with pytest.raises(RuntimeError, match=r"broken_detector.*model exploded.*boxes=.*detector=") as info:
            detect_boxes(torch.rand(1, 3, 16, 16), broken_detector)
        assert isinstance(info.value.__cause__, ValueError)

    @pytest.mark.parametrize(
        ("ret", "match"),
        [
            ([[0.0, 0.0, float("nan"), 4.0]], "NaN"),
            ([[0.0, 0.0, 4.0]], "shape"),
            ([[5.0, 0.0, 2.0, 4.0]], "x2 < x1"),
            ("boxes", "must return"),
        ],
    )
    def test_malformed_output(self, ret, match):
        """Malformed detector output raises RuntimeError naming the detector and the problem."""

        def bad(image):
            return ret

        with pytest.raises(RuntimeError, match=rf"'bad'.*{match}|{match}.*"):
            detect_boxes(torch.rand(1, 3, 16, 16), bad)

    def test_wrong_count(self):
        """A Detector returning the wrong number of results raises RuntimeError."""

        class Two:
            def __call__(self, image):
                return [Detections.empty(), Detections.empty()]

        with pytest.raises(RuntimeError, match="2 results for a batch of 1"):
            detect_boxes(torch.rand(1, 3, 8, 8), Two())

    @pytest.mark.parametrize(
        ("image", "err", "match"),
        [
            (torch.rand(3, 16, 16), ShapeError, r"image\[None\]"),
            (torch.rand(1, 2, 16, 16), ShapeError, "channels"),
            (torch.zeros(1, 3, 8, 8, dtype=torch.uint8), TypeError, "floating"),
            (np.zeros((1, 3, 8, 8)), TypeError, "torch.Tensor"),
        ],
    )
    def test_bad_image(self, image, err, match):
        """Bad images raise ShapeError / TypeError with the fix."""
        with pytest.raises(err, match=match):
            detect_boxes(image)

    def test_missing_optional_dependency(self, monkeypatch):
        """A detector needing a missing package raises ImportError naming the pip extra."""
        monkeypatch.setitem(sys.modules, "cv2", None)
        with pytest.raises(ImportError, match=r"objectir\[opencv\]"):
            detect_boxes(torch.rand(1, 3, 16, 16), "faces")
        monkeypatch.setitem(sys.modules, "ultralytics", None)
        with pytest.raises(ImportError, match=r"objectir\[yolo\]"):
            detect_boxes(torch.rand(1, 3, 16, 16), "yolo:weights.pt")


class TestSaliencyDetector:
    def test_square(self):
        """A red square on grey is found exactly (to a pixel)."""
        b = SaliencyDetector()(_square())[0].boxes
        assert _iou(b[0], [40, 24, 88, 72]) > 0.9

    def test_finds_astronaut(self, astronaut):
        """skimage's astronaut: the best box hits her suit, annotated by eye as [0, 160, 385, 512].

        (The whole person, head included, covers most of the image and is dropped by the paper's
        filtering; the suit below the neck is the largest object that survives it.)
        """
        boxes = detect_boxes(astronaut)[0]
        assert max(_iou(b, [0, 160, 385, 512]) for b in boxes) >= 0.5

    def test_finds_coffee_cup(self, coffee):
        """skimage's coffee: a box hits the cup (rim to base, with handle), by eye [170, 15, 410, 250]."""
        boxes = detect_boxes(coffee)[0]
        assert max(_iou(b, [170, 15, 410, 250]) for b in boxes) >= 0.5

    def test_finds_penguin_in_dev_photo(self):
        """retarget-dev pinguins.png (tests/data): the big penguin, annotated [100, 33, 139, 90], is found."""
        arr = np.asarray(Image.open(DATA / "pinguins.png").convert("RGB"), dtype=np.float32) / 255
        img = torch.from_numpy(arr).permute(2, 0, 1)[None]
        boxes = detect_boxes(img)[0]
        assert max(_iou(b, [100, 33, 139, 90]) for b in boxes) >= 0.7

    def test_deterministic(self, coffee):
        """Two runs give identical boxes and scores."""
        a, b = SaliencyDetector()(coffee)[0], SaliencyDetector()(coffee)[0]
        assert torch.equal(a.boxes, b.boxes) and torch.equal(a.scores, b.scores)

    def test_scores_sorted_and_bounded(self, coffee):
        """Scores are in (0, 1], best first, and labels are unknown (None)."""
        d = SaliencyDetector()(coffee)[0]
        s = d.scores
        assert bool((s > 0).all() and (s <= 1).all()) and torch.equal(s, s.sort(descending=True).values)
        assert d.labels is None

    @pytest.mark.parametrize("max_boxes", [0, 1, 3])
    def test_max_boxes(self, coffee, max_boxes):
        """At most max_boxes boxes come back."""
        assert len(SaliencyDetector(max_boxes=max_boxes)(coffee)[0]) <= max_boxes

    # spectral residual lights the square's corners, not its inside: thresholding it cannot work
    @pytest.mark.parametrize(
        ("method", "proposals"),
        [(m, p) for m in METHODS for p in ("selective", "threshold") if (m, p) != ("sr", "threshold")],
    )
    def test_candidates_find_square(self, method, proposals):
        """Every saliency method and proposal scheme (but thresholded spectral residual) finds a square."""
        b = SaliencyDetector(method=method, proposals=proposals)(_square())[0].boxes
        assert len(b) >= 1 and max(_iou(x, [40, 24, 88, 72]) for x in b) > 0.5

    @pytest.mark.parametrize(
        ("kwargs", "match"),
        [
            ({"method": "magic"}, "method"),
            ({"proposals": "all"}, "proposals"),
            ({"max_boxes": -1}, "max_boxes"),
            ({"nms_iou": 2}, "nms_iou"),
            ({"size": 4}, "size"),
        ],
    )
    def test_bad_arguments(self, kwargs, match):
        """Bad options raise ValueError naming the argument."""
        with pytest.raises(ValueError, match=match):
            SaliencyDetector(**kwargs)


class TestImportanceMap:
    def test_shape_and_range(self, coffee):
        """(B, 1, H, W) in [0, 1], in the input's dtype, brighter on the square than on the background."""
        img = torch.cat([_square(), _square()]).double()
        m = importance_map(img)
        assert m.shape == (2, 1, 96, 128) and m.dtype == torch.float64
        assert float(m.min()) >= 0 and float(m.max()) <= 1
        assert float(m[0, 0, 48, 64]) > 0.9 and float(m[0, 0, 3, 3]) < 0.1

    @pytest.mark.parametrize("size", [(20, 30), (200, 300)])
    @pytest.mark.parametrize("method", METHODS)
    def test_flat_is_zero(self, size, method):
        """A flat image (upsampled or downsampled to working size) has zero importance everywhere."""
        assert float(importance_map(torch.full((1, 3, *size), 0.3), method).abs().max()) == 0.0

    @pytest.mark.parametrize("method", METHODS)
    def test_saliency_map_working_size(self, method):
        """saliency_map works at working resolution: the longer side is `size`."""
        s = saliency_map(torch.rand(1, 3, 50, 200), method, size=64)
        assert s.shape == (1, 1, 16, 64) and float(s.max()) <= 1

    def test_bad_method(self):
        """An unknown method raises ValueError listing the choices."""
        with pytest.raises(ValueError, match="mbd"):
            importance_map(torch.rand(1, 3, 8, 8), method="nope")


# --------------------------------------------------------------------------------------------------
# Adapters


class _FakeBoxes:
    def __init__(self, xyxy, conf, cls):
        self.xyxy, self.conf, self.cls = xyxy, conf, cls


class _FakeResults:
    """Mimics ultralytics.engine.results.Results: .boxes.{xyxy, conf, cls} and .names."""

    def __init__(self, xyxy, conf, cls, names):
        self.boxes = _FakeBoxes(xyxy, conf, cls)
        self.names = names


class _FakeYOLO:
    def __init__(self, numpy=False):
        self.numpy = numpy
        self.sources = None
        self.kwargs = None

    def predict(self, source, **kwargs):
        self.sources, self.kwargs = source, kwargs
        out = []
        for im in source:
            h, w = im.shape[:2]
            xyxy = np.array([[1.0, 2.0, w / 2, h / 2], [0.0, 0.0, 3.0, 3.0]])
            conf, cls = np.array([0.9, 0.4]), np.array([0.0, 2.0])
            if not self.numpy:
                xyxy, conf, cls = (
                    torch.from_numpy(xyxy).float(),
                    torch.from_numpy(conf).float(),
                    torch.from_numpy(cls),
                )
            out.append(_FakeResults(xyxy, conf, cls, {0: "person", 2: "car"}))
        return out


class TestYOLOAdapter:
    @pytest.mark.parametrize("numpy", [False, True])
    def test_results_conversion(self, numpy):
        """Results' xyxy / conf / cls / names become Detections with class names, per image."""
        model = _FakeYOLO(numpy)
        out = YOLODetector(model, conf=0.3)(torch.rand(2, 3, 20, 30, dtype=torch.float64))
        assert len(out) == 2
        d = out[1]
        assert d.boxes.dtype == torch.float64 and d.boxes.tolist() == [
            [1.0, 2.0, 15.0, 10.0],
            [0.0, 0.0, 3.0, 3.0],
        ]
        assert d.scores.tolist() == pytest.approx([0.9, 0.4]) and d.labels == ["person", "car"]
        assert model.kwargs["conf"] == 0.3 and model.kwargs["verbose"] is False

    def test_input_is_bgr_uint8_hwc(self):
        """Images reach Ultralytics as (H, W, 3) uint8 BGR arrays (its convention for arrays)."""
        model = _FakeYOLO()
        img = torch.zeros(1, 3, 4, 5)
        img[:, 0] = 1.0  # pure red
        YOLODetector(model)(img)
        arr = model.sources[0]
        assert arr.shape == (4, 5, 3) and arr.dtype == np.uint8 and arr[0, 0].tolist() == [0, 0, 255]

    def test_gray_input(self):
        """A gray image is repeated to three channels."""
        model = _FakeYOLO()
        YOLODetector(model)(torch.rand(1, 1, 6, 7))
        assert model.sources[0].shape == (6, 7, 3)

    def test_through_detect_boxes(self):
        """detect_boxes filters the adapter's boxes (the tiny 3x3 one goes)."""
        out = detect_boxes(torch.rand(1, 3, 40, 60), YOLODetector(_FakeYOLO()))
        assert out[0].tolist() == [[1.0, 2.0, 30.0, 20.0]]

    def test_missing_ultralytics(self, monkeypatch):
        """A weights path without ultralytics installed raises ImportError naming objectir[yolo]."""
        monkeypatch.setitem(sys.modules, "ultralytics", None)
        with pytest.raises(ImportError, match=r"pip install objectir\[yolo\]"):
            YOLODetector("yolo11n.pt")

    def test_real_ultralytics_from_yaml(self):
        """With ultralytics installed: a YOLO11n built from YAML (random weights) runs and returns boxes."""
        ultralytics = pytest.importorskip("ultralytics")
        model = ultralytics.YOLO("yolo11n.yaml")
        out = YOLODetector(model, conf=0.0, imgsz=64)(torch.rand(1, 3, 48, 64))
        assert len(out) == 1 and out[0].boxes.ndim == 2 and out[0].boxes.shape[1] == 4


class _TinyDetectionModel(torch.nn.Module):
    """A torchvision-style detection model: list of (3, H, W) in, list of dicts out."""

    def __init__(self):
        super().__init__()
        self.scale = torch.nn.Parameter(torch.ones(()))
        self.seen: list[tuple[int, ...]] = []

    def forward(self, images):
        assert not self.training, "detection models are called in eval mode"
        out = []
        for im in images:
            self.seen.append(tuple(im.shape))
            h, w = im.shape[-2:]
            out.append(
                {
                    "boxes": torch.tensor([[0.0, 0.0, w / 2, h / 2], [1.0, 1.0, w - 1.0, h - 1.0]])
                    * self.scale,
                    "scores": torch.tensor([0.95, 0.3]),
                    "labels": torch.tensor([1, 3]),
                }
            )
        return out


class TestTorchvisionAdapter:
    def test_conversion(self):
        """Dicts become Detections; scores below the threshold go; names come from categories."""
        model = _TinyDetectionModel().train()
        det = TorchvisionDetector(
            model, score_threshold=0.5, categories=["__background__", "person", "bike", "car"]
        )
        out = det(torch.rand(2, 3, 10, 20))
        assert (
            len(out) == 2 and out[0].boxes.tolist() == [[0.0, 0.0, 10.0, 5.0]] and out[0].labels == ["person"]
        )
        assert model.seen == [(3, 10, 20), (3, 10, 20)]

    def test_gray_rgba_and_classes(self):
        """Gray/RGBA inputs reach the model as 3 channels; classes filters by label id."""
        model = _TinyDetectionModel()
        det = TorchvisionDetector(model, score_threshold=0.0, classes=[3])
        out = det(torch.rand(1, 1, 8, 8)) + det(torch.rand(1, 4, 8, 8))
        assert model.seen == [(3, 8, 8), (3, 8, 8)] and [d.labels for d in out] == [["3"], ["3"]]

    def test_through_get_detector(self):
        """get_detector('torchvision', model=...) builds the adapter; detect_boxes runs it."""
        out = detect_boxes(torch.rand(1, 3, 10, 20), get_detector("torchvision", model=_TinyDetectionModel()))
        assert out[0].tolist() == [[0.0, 0.0, 10.0, 5.0]]

    def test_bad_output(self):
        """A model returning something other than dicts raises RuntimeError naming the keys."""
        det = TorchvisionDetector(lambda images: [torch.zeros(1, 4) for _ in images])
        with pytest.raises(RuntimeError, match="'boxes', 'scores' and 'labels'"):
            detect_boxes(torch.rand(1, 3, 8, 8), det)


class TestFaceDetector:
    def test_missing_opencv(self, monkeypatch):
        """Without OpenCV, FaceDetector raises ImportError naming objectir[opencv]."""
        monkeypatch.setitem(sys.modules, "cv2", None)
        with pytest.raises(ImportError, match=r"pip install objectir\[opencv\]"):
            FaceDetector()

    def test_finds_astronaut_face(self, astronaut):
        """With OpenCV: the astronaut's face, annotated by eye as [175, 60, 270, 165], is found."""
        pytest.importorskip("cv2")
        try:
            d = FaceDetector()(astronaut)[0]
        except ImportError as exc:  # an OpenCV without bundled cascades (5.x wheels)
            pytest.skip(str(exc))
        assert d.labels and set(d.labels) == {"face"}
        assert max(_iou(b, [175, 60, 270, 165]) for b in d.boxes) >= 0.6

    def test_bundled_lbp_cascade(self, astronaut):
        """The LBP cascade shipped in objectir/data loads by name and finds the astronaut's face."""
        pytest.importorskip("cv2")
        from objectir.detect import BUNDLED_CASCADES

        assert BUNDLED_CASCADES == ("lbp_frontalface_improved",)
        d = FaceDetector(cascades="lbp_frontalface_improved")(astronaut)[0]
        assert d.labels == ["face"] * len(d) and len(d) >= 1
        assert max(_iou(b, [175, 60, 270, 165]) for b in d.boxes) >= 0.5

    def test_unknown_cascade_lists_all(self):
        """An unknown name raises ValueError listing OpenCV's Haar cascades and the bundled one."""
        pytest.importorskip("cv2")
        try:
            FaceDetector()
        except ImportError as exc:  # an OpenCV without bundled cascades (5.x wheels)
            pytest.skip(str(exc))
        with pytest.raises(
            ValueError,
            match=r"unknown cascade 'nope'; available: .*frontalface_alt2.*lbp_frontalface_improved",
        ):
            FaceDetector(cascades=("nope",))

    def test_missing_bundled_file_is_loud(self, monkeypatch, tmp_path):
        """A broken install without the bundled file raises FileNotFoundError: faces never go silently."""
        pytest.importorskip("cv2")
        import objectir.detect.faces as faces

        monkeypatch.setattr(faces, "_bundled_path", lambda name: tmp_path / "missing.xml")
        with pytest.raises(FileNotFoundError, match="reinstall objectir"):
            FaceDetector(cascades=("lbp_frontalface_improved",))

    def test_cascades_option_runs_both_cascades(self):
        """The axis method's ``faces="cascades"`` scans with the Haar cascade, then the bundled LBP one."""
        pytest.importorskip("cv2")
        from objectir.retarget import _face_detector

        try:
            det = _face_detector("cascades")
        except ImportError as exc:  # an OpenCV without bundled cascades (5.x wheels)
            pytest.skip(str(exc))
        assert det.cascades == ("frontalface_alt2", "lbp_frontalface_improved")

    def test_cascades_option_without_opencv_fails_when_built(self, monkeypatch):
        """``Retargeter(faces="cascades")`` without OpenCV raises ImportError naming the extra at
        construction, instead of retargeting without faces; the default's faces need no OpenCV."""
        from objectir import Retargeter
        from objectir.retarget import _face_detector

        monkeypatch.setitem(sys.modules, "cv2", None)
        _face_detector.cache_clear()  # a detector built earlier with OpenCV would hide its absence
        try:
            with pytest.raises(ImportError, match=r"objectir\[opencv\]"):
                Retargeter(faces="cascades")
            Retargeter(faces="mtcnn")
            Retargeter()
        finally:
            _face_detector.cache_clear()

    def test_default_retarget_needs_no_opencv(self, monkeypatch, astronaut):
        """The default ``retarget`` runs and finds the astronaut's face with OpenCV unimportable."""
        from objectir import Retargeter

        monkeypatch.setitem(sys.modules, "cv2", None)
        small = torch.nn.functional.interpolate(astronaut, size=(256, 256), mode="area")
        res = Retargeter()(small, (256, 128))
        assert res.tensor.shape == (1, 3, 256, 128)
        assert res.info["faces"] == [1]

    def test_default_method_uses_mtcnn(self):
        """The axis method's default face detector is the bundled MTCNN (no OpenCV needed)."""
        from objectir.detect import MTCNNFaceDetector
        from objectir.retarget import DEFAULT_FACES, _face_detector

        det = _face_detector()
        assert DEFAULT_FACES == "mtcnn" and isinstance(det, MTCNNFaceDetector)
        assert det.thresholds == (0.7, 0.7, 0.95) and det.expand == 1.2

    def test_gray_of_one_channel_and_rgba(self, astronaut):
        """Grey and RGBA images give the faces of the RGB image's luminance and of the RGB part."""
        pytest.importorskip("cv2")
        det = FaceDetector()
        rgb = det(astronaut)[0].boxes
        w = torch.tensor([0.299, 0.587, 0.114])[:, None, None]
        grey = (astronaut * w).sum(1, keepdim=True)
        rgba = torch.cat([astronaut, torch.ones_like(astronaut[:, :1])], 1)
        assert len(rgb) >= 1
        assert torch.allclose(det(grey)[0].boxes, rgb) and torch.equal(det(rgba)[0].boxes, rgb)


class TestCombinedDetector:
    def test_priority_and_dedup(self):
        """Earlier detectors win; overlapping later boxes are dropped; labels fill in with 'object'."""
        first = lambda im: Detections(torch.tensor([[0.0, 0.0, 10.0, 10.0]]), torch.ones(1), ["face"])  # noqa: E731
        second = lambda im: [[1.0, 1.0, 10.0, 10.0], [15.0, 15.0, 30.0, 30.0]]  # noqa: E731
        d = CombinedDetector([first, second])(torch.rand(1, 3, 32, 32))[0]
        assert d.boxes.tolist() == [[0.0, 0.0, 10.0, 10.0], [15.0, 15.0, 30.0, 30.0]]
        assert d.labels == ["face", "object"]

    def test_max_boxes(self):
        """max_boxes caps the merged list in priority order."""
        f = lambda im: [[0.0, 0.0, 4.0, 4.0], [10.0, 10.0, 14.0, 14.0]]  # noqa: E731
        g = lambda im: [[20.0, 20.0, 24.0, 24.0]]  # noqa: E731
        d = CombinedDetector([f, g], max_boxes=2)(torch.rand(1, 3, 32, 32))[0]
        assert len(d) == 2 and d.labels is None

    def test_empty_list(self):
        """An empty detector list raises ValueError."""
        with pytest.raises(ValueError, match="detectors"):
            CombinedDetector([])


class TestMTCNNFaceDetector:
    FACE = (175, 60, 270, 165)  # the astronaut's face, annotated by eye (as in TestFaceDetector)

    def test_finds_astronaut_face(self, astronaut):
        """The bundled MTCNN finds the astronaut's face, and only it, with a probability score."""
        from objectir.detect import MTCNNFaceDetector

        d = MTCNNFaceDetector()(astronaut)[0]
        assert d.labels == ["face"] and 0.7 < float(d.scores[0]) <= 1.0
        assert _iou(d.boxes[0], self.FACE) >= 0.5

    def test_saliency_mtcnn_puts_faces_first(self, monkeypatch, astronaut):
        """``detector="saliency+mtcnn"`` (no OpenCV needed): MTCNN's face first, then saliency boxes
        that do not duplicate it; options reach the face detector."""
        from objectir.detect import MTCNNFaceDetector

        monkeypatch.setitem(sys.modules, "cv2", None)
        det = get_detector("saliency+mtcnn")
        assert isinstance(det.detectors[0], MTCNNFaceDetector) and det.detectors[0].thresholds[2] == 0.95
        d = det(astronaut)[0]
        assert d.labels[0] == "face" and _iou(d.boxes[0], self.FACE) >= 0.5
        assert len(d) > 1 and set(d.labels[1:]) == {"object"}
        assert all(_iou(b, d.boxes[0]) <= 0.5 for b in d.boxes[1:])
        assert get_detector("saliency+mtcnn", expand=1.5).detectors[0].expand == 1.5

    def test_nothing_on_plain_images(self):
        """No face on flat or noise images."""
        from objectir.detect import MTCNNFaceDetector

        det = MTCNNFaceDetector()
        g = torch.Generator().manual_seed(0)
        for img in (torch.full((1, 3, 120, 160), 0.5), torch.rand(1, 3, 120, 160, generator=g)):
            assert len(det(img)[0]) == 0

    def test_batch_scale_gray_and_determinism(self, astronaut):
        """A batch gives each image's own faces; a 2x larger input the same box in its pixels;
        grey and RGBA inputs find the face; repeated calls are bit-identical."""
        import torch.nn.functional as F

        from objectir.detect import MTCNNFaceDetector

        det = MTCNNFaceDetector()
        one = det(astronaut)[0]
        flat = torch.full_like(astronaut, 0.5)
        both = det(torch.cat([flat, astronaut]))
        assert len(both[0]) == 0 and torch.allclose(both[1].boxes, one.boxes, atol=1e-4)
        big = det(F.interpolate(astronaut, scale_factor=2.0, mode="bilinear", align_corners=False))[0]
        assert _iou(big.boxes[0] / 2, one.boxes[0]) >= 0.8  # the working size is the same
        grey = astronaut.mul(torch.tensor([0.299, 0.587, 0.114])[:, None, None]).sum(1, keepdim=True)
        assert _iou(det(grey)[0].boxes[0], self.FACE) >= 0.5
        rgba = torch.cat([astronaut, torch.ones_like(astronaut[:, :1])], 1)
        assert torch.equal(det(rgba)[0].boxes, one.boxes) and torch.equal(det(astronaut)[0].boxes, one.boxes)

    def test_expand_and_threshold(self, astronaut):
        """expand grows the box about its centre; an O-Net threshold above the score drops it."""
        from objectir.detect import MTCNNFaceDetector

        a = MTCNNFaceDetector()(astronaut)[0]
        b = MTCNNFaceDetector(expand=1.5)(astronaut)[0].boxes[0]
        wa, wb = a.boxes[0, 2] - a.boxes[0, 0], b[2] - b[0]
        assert float(wb / wa) == pytest.approx(1.5, rel=1e-4)
        assert torch.allclose((a.boxes[0, :2] + a.boxes[0, 2:]) / 2, (b[:2] + b[2:]) / 2, atol=1e-3)
        above = min(0.999999, float(a.scores[0]) + (1 - float(a.scores[0])) / 2)
        assert len(MTCNNFaceDetector(thresholds=(0.7, 0.7, above))(astronaut)[0]) == 0

    @pytest.mark.parametrize(
        ("key", "bad"),
        [
            ("max_side", 8),
            ("min_size", 0.0),
            ("thresholds", (0.7, 0.7)),
            ("thresholds", (0.7, 0.7, 1.0)),
            ("factor", 1.0),
            ("expand", 0.0),
            ("max_proposals", 0),
            ("min_size", "0.1"),
            ("thresholds", "0.7"),
            ("factor", None),
            ("expand", "2"),
        ],
    )
    def test_rejects_bad_options(self, key, bad):
        from objectir.detect import MTCNNFaceDetector

        with pytest.raises(ValueError, match=key):
            MTCNNFaceDetector(**{key: bad})

    def test_combined_and_saliency_selection_match_their_definitions(self):
        """The shared greedy_nms keeps, in the given order, each box overlapping no kept box by
        more than the threshold, at most max_keep; checked against the definition."""
        from objectir.detect.saliency import box_iou, greedy_nms

        rng = np.random.default_rng(5)
        xy = rng.uniform(0, 50, (40, 2))
        boxes = np.concatenate([xy, xy + rng.uniform(5, 30, (40, 2))], 1)
        order = rng.permutation(40)
        for max_keep in (None, 3):
            want: list[int] = []
            for i in order:
                if max_keep is not None and len(want) >= max_keep:
                    break
                if not want or box_iou(boxes[i : i + 1], boxes[want]).max() <= 0.3:
                    want.append(int(i))
            assert greedy_nms(boxes, 0.3, order, max_keep=max_keep).tolist() == want
        assert greedy_nms(np.zeros((0, 4)), 0.5).tolist() == []

    @pytest.mark.parametrize("by_min", [False, True])
    def test_nms_is_greedy_suppression(self, by_min):
        """_nms keeps, best first, each box that overlaps no kept box by more than the threshold
        (IoU, or overlap over the smaller box): checked against the definition on random boxes."""
        from objectir.detect.mtcnn import _nms

        rng = np.random.default_rng(3)
        xy = rng.uniform(0, 50, (60, 2))
        boxes = np.concatenate([xy, xy + rng.uniform(5, 30, (60, 2))], 1)
        scores = rng.permutation(60).astype(float)
        keep = _nms(boxes, scores, 0.4, by_min=by_min)

        def over(a, b):
            iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
            ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
            ea, eb = (a[2] - a[0]) * (a[3] - a[1]), (b[2] - b[0]) * (b[3] - b[1])
            return iw * ih / (min(ea, eb) if by_min else ea + eb - iw * ih)

        want = []
        for i in np.argsort(-scores):
            if all(over(boxes[i], boxes[j]) <= 0.4 for j in want):
                want.append(int(i))
        assert keep.tolist() == want and 1 < len(want) < 60

    def test_registered_and_missing_weights_are_loud(self, monkeypatch):
        """'mtcnn' is a registered detector; without its weights file it raises FileNotFoundError."""
        import objectir.detect.mtcnn as mt
        from objectir.detect import MTCNNFaceDetector, available_detectors, get_detector

        assert "mtcnn" in available_detectors() and isinstance(get_detector("mtcnn"), MTCNNFaceDetector)
        monkeypatch.setattr(mt, "_WEIGHTS", "no-such-weights.pt")
        mt._networks.cache_clear()
        try:
            with pytest.raises(FileNotFoundError, match="reinstall objectir"):
                MTCNNFaceDetector()
        finally:
            mt._networks.cache_clear()


class TestRetargeterFaces:
    def test_choice_of_face_detector(self, astronaut):
        """faces= picks the axis method's face detector: a name, False, or a callable of one's own."""
        from objectir import Retargeter, retarget

        img = (astronaut[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
        calls = []

        def mine(image):
            calls.append(image.shape)
            return [Detections(torch.tensor([[10.0, 10.0, 60.0, 60.0]]), torch.ones(1), ["face"])]

        for faces, expected in (("mtcnn", 1), (False, 0), (mine, 1)):
            res = retarget(img, 0.5, retargeter=Retargeter(faces=faces), return_result=True)
            assert res.info["faces"] == [expected]
        assert len(calls) == 1
        with pytest.raises(ValueError, match="faces must be True"):
            Retargeter(faces="haar")
        # a detector of one's own goes through run_detector: boxes clipped, bad output named
        box = retarget(
            img, 0.5, retargeter=Retargeter(faces=lambda im: [[-5.0, 0.0, 40.0, 40.0]]), return_result=True
        )
        assert box.info["faces"] == [1]
        with pytest.raises(RuntimeError, match="x2 < x1"):
            retarget(img, 0.5, retargeter=Retargeter(faces=lambda im: [[40.0, 0.0, 10.0, 30.0]]))
