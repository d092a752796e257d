"""Tests of objectir.models: the ResNet-50 backbone, ObjectIRNet, ObjectIRSmall, weights, export."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from objectir import Mesh, Retargeter, retarget
from objectir.models import (
    DEFAULT,
    MeshNet,
    ObjectIRNet,
    ObjectIRSmall,
    ResNet50Backbone,
    Weights,
    box_channels,
    build_model,
    get_weights,
    load_backbone_state_dict,
    load_checkpoint,
    load_model,
    save_weights,
    sha256_file,
)

torch.manual_seed(0)

_BN = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")


def _torchvision_resnet50_keys(stages: dict[str, int]) -> list[str]:
    """The state-dict keys of torchvision's ``resnet50()``, written out from its architecture.

    torchvision's ResNet: ``conv1`` (7x7) + ``bn1``; then ``layerK`` of Bottleneck blocks, each
    with ``conv1``/``bn1`` (1x1), ``conv2``/``bn2`` (3x3), ``conv3``/``bn3`` (1x1), and, in the
    first block of a stage, ``downsample.0`` (1x1 conv) + ``downsample.1`` (BN). resnet50 has
    3, 4, 6, 3 blocks in layer1..layer4 and ``fc``.
    """
    keys = ["conv1.weight", *(f"bn1.{k}" for k in _BN)]
    for layer, blocks in stages.items():
        for b in range(blocks):
            for i in (1, 2, 3):
                keys.append(f"{layer}.{b}.conv{i}.weight")
                keys += [f"{layer}.{b}.bn{i}.{k}" for k in _BN]
            if b == 0:
                keys.append(f"{layer}.{b}.downsample.0.weight")
                keys += [f"{layer}.{b}.downsample.1.{k}" for k in _BN]
    return keys


#: the keys up to layer2 (what the backbone holds) and of the whole torchvision resnet50
BACKBONE_KEYS = _torchvision_resnet50_keys({"layer1": 3, "layer2": 4})
FULL_KEYS = [
    *_torchvision_resnet50_keys({"layer1": 3, "layer2": 4, "layer3": 6, "layer4": 3}),
    "fc.weight",
    "fc.bias",
]


def _fake_torchvision_state_dict() -> dict[str, torch.Tensor]:
    """A random state dict with torchvision resnet50's keys and shapes for the first stages."""
    ref = ResNet50Backbone().state_dict()
    sd = {
        k: torch.randn_like(v.float()).to(v.dtype) if v.is_floating_point() else v.clone()
        for k, v in ref.items()
    }
    for k in FULL_KEYS:
        if k not in sd:
            sd[k] = torch.zeros(1)
    return sd


class TestResNet50Backbone:
    def test_keys_match_torchvision(self) -> None:
        """The backbone's state-dict keys are exactly torchvision resnet50's up to layer2, in order."""
        assert list(ResNet50Backbone().state_dict().keys()) == BACKBONE_KEYS

    def test_key_shapes(self) -> None:
        """A few parameters have torchvision's shapes (stride on conv2, v1.5; 4x expansion)."""
        sd = ResNet50Backbone().state_dict()
        assert tuple(sd["conv1.weight"].shape) == (64, 3, 7, 7)
        assert tuple(sd["layer1.0.downsample.0.weight"].shape) == (256, 64, 1, 1)
        assert tuple(sd["layer2.0.conv1.weight"].shape) == (128, 256, 1, 1)
        assert tuple(sd["layer2.0.conv2.weight"].shape) == (128, 128, 3, 3)
        assert tuple(sd["layer2.0.downsample.0.weight"].shape) == (512, 256, 1, 1)
        assert tuple(sd["layer2.3.conv3.weight"].shape) == (512, 128, 1, 1)
        net = ResNet50Backbone()
        assert net.layer2[0].conv2.stride == (2, 2) and net.layer2[0].conv1.stride == (1, 1)

    @pytest.mark.parametrize("size", [(224, 224), (64, 96), (57, 33)])
    def test_shape_one_eighth(self, size: tuple[int, int]) -> None:
        """The output has 512 channels at ceil(1/8) of the input size."""
        out = ResNet50Backbone().eval()(torch.rand(2, 3, *size))
        assert out.shape == (2, 512, math.ceil(size[0] / 8), math.ceil(size[1] / 8))

    def test_load_torchvision_state_dict(self) -> None:
        """A full torchvision-named state dict loads; layer3, layer4 and fc are skipped and returned."""
        sd = _fake_torchvision_state_dict()
        net = ResNet50Backbone()
        skipped = load_backbone_state_dict(net, sd)
        assert set(skipped) == set(FULL_KEYS) - set(BACKBONE_KEYS)
        torch.testing.assert_close(net.layer2[3].conv3.weight, sd["layer2.3.conv3.weight"])

    def test_load_from_file_with_prefix(self, tmp_path) -> None:
        """A .pth file (read with weights_only) with a 'module.' prefix loads too."""
        sd = {f"module.{k}": v for k, v in _fake_torchvision_state_dict().items()}
        torch.save(sd, tmp_path / "r50.pth")
        net = ObjectIRNet()
        net.load_backbone_state_dict(tmp_path / "r50.pth")
        torch.testing.assert_close(net.backbone.conv1.weight, sd["module.conv1.weight"])

    def test_load_missing_or_wrong_shape_raises(self) -> None:
        """A missing backbone key raises KeyError; a wrong shape raises ValueError."""
        sd = _fake_torchvision_state_dict()
        del sd["layer2.1.bn2.running_var"]
        with pytest.raises(KeyError, match="lacks"):
            load_backbone_state_dict(ResNet50Backbone(), sd)
        sd = _fake_torchvision_state_dict()
        sd["conv1.weight"] = torch.zeros(64, 3, 3, 3)
        with pytest.raises(ValueError, match=r"conv1\.weight"):
            load_backbone_state_dict(ResNet50Backbone(), sd)


class TestBoxChannels:
    def test_exact_coverage(self) -> None:
        """Each pixel holds the fraction of its area inside the box; the ring is the inner border."""
        ch = box_channels(torch.tensor([[[0.125, 0.0, 0.5, 0.5]]]), torch.tensor([[True]]), (4, 4))
        union = ch[0, 0]
        assert union[:2].tolist() == [[0.5, 1.0, 0.0, 0.0]] * 2
        assert float(union[2:].sum()) == 0.0
        assert float(ch[0, 1].max()) <= 1.0 and float(ch[0, 1].sum()) > 0

    def test_padding_and_empty(self) -> None:
        """Invalid rows are ignored whatever they hold; no boxes give zero channels."""
        b = torch.tensor([[[0.1, 0.1, 0.4, 0.6], [0.0, 0.0, 1.0, 1.0]]])
        one = box_channels(b[:, :1], torch.tensor([[True]]), (8, 8))
        two = box_channels(b, torch.tensor([[True, False]]), (8, 8))
        torch.testing.assert_close(one, two)
        assert (
            float(box_channels(torch.zeros(2, 0, 4), torch.zeros(2, 0, dtype=torch.bool), (8, 8)).abs().sum())
            == 0
        )


class TestObjectIRNet:
    def test_paper_shapes(self) -> None:
        """224 x 224 input: head output 128 x 3 x 3 = 1152 features, regressor to (U+1)(V+1)2."""
        net = ObjectIRNet()
        assert net.feature_size == (3, 3)
        assert net.regressor.in_features == 1152 and net.regressor.out_features == 9 * 9 * 2
        assert sum(isinstance(m, nn.Conv2d) for m in net.head) == 6
        assert sum(isinstance(m, nn.MaxPool2d) for m in net.head) == 3

    @pytest.mark.parametrize("grid", [(4, 4), (8, 8), (6, 10)])
    def test_output_shape(self, grid: tuple[int, int]) -> None:
        """The motion has shape (B, U+1, V+1, 2) for any grid and input size; zero at initialisation."""
        net = ObjectIRNet(grid=grid, input_size=(64, 64), inputs=("image", "boxes", "ratio")).eval()
        with torch.no_grad():
            m = net(torch.rand(2, 3, 50, 70), (50, 35), torch.tensor([[[5.0, 5.0, 30.0, 40.0]]] * 2))
        assert m.shape == (2, grid[0] + 1, grid[1] + 1, 2)
        assert float(m.abs().max()) == 0.0

    def test_custom_backbone(self) -> None:
        """Any module with a known output channel count can replace ResNet-50."""
        bb = nn.Sequential(nn.Conv2d(3, 16, 3, stride=8, padding=1), nn.ReLU())
        net = ObjectIRNet(grid=(2, 2), input_size=(64, 64), backbone=bb, backbone_channels=16)
        assert net(torch.rand(1, 3, 64, 64), (64, 32)).shape == (1, 3, 3, 2)

    def test_bad_inputs(self) -> None:
        """Unknown inputs, a net without the image, or a custom backbone without channels raise ValueError."""
        with pytest.raises(ValueError, match="inputs"):
            ObjectIRNet(inputs=("image", "depth"))
        with pytest.raises(ValueError, match="image"):
            ObjectIRNet(inputs=("boxes",))
        with pytest.raises(ValueError, match="backbone_channels"):
            ObjectIRNet(backbone=nn.Identity())

    def test_gradients_reach_backbone(self) -> None:
        """A loss on the motion trains every part once the regressor has moved."""
        net = ObjectIRNet(grid=(2, 2), input_size=(64, 64))
        nn.init.normal_(net.regressor.weight, std=0.01)
        net(torch.rand(2, 3, 64, 64), (64, 32)).square().sum().backward()
        assert (
            net.backbone.conv1.weight.grad is not None
            and float(net.backbone.conv1.weight.grad.abs().sum()) > 0
        )

    def test_config_round_trip(self) -> None:
        """build_model(arch, **config()) rebuilds the same architecture (same state-dict keys)."""
        net = ObjectIRNet(grid=(4, 6), input_size=(96, 96), inputs=("image", "boxes"))
        again = build_model(net.arch, **net.config())
        assert again.grid == (4, 6) and list(again.state_dict()) == list(net.state_dict())


class TestObjectIRSmall:
    @pytest.mark.parametrize(
        ("size", "out"), [((60, 90), (60, 45)), ((90, 60), (90, 120)), ((64, 64), (32, 80))]
    )
    def test_shapes(self, size: tuple[int, int], out: tuple[int, int]) -> None:
        """Any input and output size gives (B, 9, 9, 2) motion."""
        net = ObjectIRSmall()
        boxes = torch.tensor([[[4.0, 4.0, 30.0, 40.0], [0.0, 0.0, 0.0, 0.0]]])
        valid = torch.tensor([[True, False]])
        assert net(torch.rand(1, 3, *size), out, boxes, valid).shape == (1, 9, 9, 2)

    def test_box_order_and_padding_invariance(self) -> None:
        """The prediction ignores the order of the boxes and the content of padded rows."""
        net = ObjectIRSmall(grid=(4, 4))
        for p in net.parameters():
            nn.init.normal_(p, std=0.05)
        img = torch.rand(1, 3, 48, 64)
        b = torch.tensor([[[4.0, 4.0, 20.0, 30.0], [30.0, 10.0, 60.0, 40.0]]])
        with torch.no_grad():
            ref = net(img, (48, 32), b)
            flipped = net(img, (48, 32), b.flip(1))
            padded = net(
                img,
                (48, 32),
                torch.cat([b, torch.full((1, 1, 4), 7.0)], 1),
                torch.tensor([[True, True, False]]),
            )
        torch.testing.assert_close(ref, flipped)
        torch.testing.assert_close(ref, padded)

    def test_protocol_with_retargeter(self) -> None:
        """Plugged into a Retargeter, even the untrained net keeps the box far rounder than plain scaling."""
        r = Retargeter(ObjectIRSmall(), detector=None)
        box = torch.tensor([[10.0, 10.0, 30.0, 40.0]])
        res = r(torch.rand(1, 3, 60, 80), (60, 40), boxes=[box], method="net")
        assert res.tensor.shape == (1, 3, 60, 40) and res.method == "net"
        assert res.source_mesh.is_rigid() and not bool(res.target_mesh.folded().any())
        out = res.mapped_boxes[0][0]
        ar = float((out[2] - out[0]) / (out[3] - out[1]))
        assert abs(ar - 20 / 30) / (20 / 30) < 0.25  # plain scaling: 0.5

    def test_no_boxes_is_plain_scaling(self) -> None:
        """Without boxes the untrained net's springs are uniform: the rigid mesh (plain scaling)."""
        with torch.no_grad():
            motion = ObjectIRSmall()(torch.rand(2, 3, 60, 80), (60, 40))
        assert float(motion.abs().max()) < 1e-5

    @pytest.mark.parametrize("out", [(60, 40), (60, 130), (30, 80)])
    def test_axis_prior_keeps_the_kept_axis(self, out: tuple[int, int]) -> None:
        """prior="axis": whatever the weights, an axis whose length does not change keeps every
        edge (rows keep their height in a width change; the paper's prior moves them), and the
        untrained net keeps the box's input width where it fits."""
        net = ObjectIRSmall(grid=(4, 4), prior="axis")
        for p in net.parameters():
            nn.init.normal_(p, std=0.05)
        box = torch.tensor([[[20.0, 10.0, 40.0, 50.0]]])  # exactly the second column of cells
        with torch.no_grad():
            motion = net(torch.rand(1, 3, 60, 80), out, box)
        if out[0] == 60:
            assert motion[..., 1].abs().max() == 0
        if out[1] == 80:
            assert motion[..., 0].abs().max() == 0
        with torch.no_grad():
            img = torch.rand(1, 3, 60, 80)
            axis = ObjectIRSmall(grid=(4, 4), prior="axis")(img, (60, 40), box)
            paper = ObjectIRSmall(grid=(4, 4), prior="paper")(img, (60, 40), box)
        # its output width (cells of 10 px) stays 20 px; the paper's prior moves rows instead
        assert abs(10 + float(axis[0, 2, 2, 0] - axis[0, 2, 1, 0]) - 20) < 1.0
        assert axis[..., 1].abs().max() == 0 < paper[..., 1].abs().max()

    def test_prior_is_checked_and_round_trips(self) -> None:
        with pytest.raises(ValueError, match="prior"):
            ObjectIRSmall(prior="seams")
        net = ObjectIRSmall(grid=(4, 4), prior="axis")
        assert build_model("objectir_small", **net.config()).prior == "axis"
        assert ObjectIRSmall().prior == "paper"
        assert "prior" not in ObjectIRSmall(grid=(4, 4)).config()  # files written before the option load

    def test_spring_lengths_closed_form(self) -> None:
        """Stiff objects keep their rest length; soft edges share the rest of the span equally."""
        from objectir.models.small import spring_lengths

        k = torch.tensor([[8.0, -8.0, -8.0]])  # one stiff edge, two soft
        out = spring_lengths(k, torch.tensor([[1.5, 1.0, 1.0]]), 3.0, -1)
        assert abs(float(out[0, 0]) - 1.5) < 3e-3 and abs(float(out[0, 1]) - 0.75) < 3e-3
        assert abs(float(out.sum()) - 3.0) < 1e-5

    def test_module_units(self) -> None:
        """forward = predict (cell units) times the output cell size."""
        net = ObjectIRSmall(grid=(4, 4))
        nn.init.normal_(net.regressor[-1].weight, std=0.1)
        img = torch.rand(1, 3, 40, 80)
        boxes = torch.tensor([[[8.0, 4.0, 40.0, 36.0]]])
        with torch.no_grad():
            motion = net(img, (40, 60), boxes)
            cond = torch.tensor([[math.log(2.0), 0.0, math.log(60 / 80)]])
            core = net.predict(
                torch.zeros(1, 3, 1, 1),
                boxes / torch.tensor([80.0, 40, 80, 40]),
                torch.tensor([[True]]),
                cond,
            )
        torch.testing.assert_close(motion, core * torch.tensor([60 / 4, 40 / 4]))


class TestWeights:
    def test_default_file(self) -> None:
        """The shipped weights exist, are at most 20 MB, match their registered sha256 and carry metadata."""
        assert DEFAULT.path.is_file()
        assert DEFAULT.path.stat().st_size <= 20 * 2**20
        assert sha256_file(DEFAULT.path) == DEFAULT.sha256
        for key in ("licence", "training_data", "recipe", "input_size", "quality"):
            assert DEFAULT.meta[key]
        assert get_weights("default") is DEFAULT

    def test_build_default(self) -> None:
        """DEFAULT.build() gives an eval-mode ObjectIRSmall without gradients that follows the protocol."""
        net = DEFAULT.build()
        assert isinstance(net, ObjectIRSmall) and not net.training
        assert not any(p.requires_grad for p in net.parameters())
        assert net(torch.rand(1, 3, 60, 90), (60, 45), torch.tensor([[[10.0, 10.0, 40.0, 50.0]]])).shape == (
            1,
            9,
            9,
            2,
        )

    def test_sha256_mismatch_raises(self, tmp_path) -> None:
        """A corrupted copy of the weights is refused before it is unpickled."""
        data = bytearray(DEFAULT.path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        bad = tmp_path / "bad.pt"
        bad.write_bytes(bytes(data))
        w = Weights("bad", str(bad), DEFAULT.sha256, DEFAULT.arch)
        with pytest.raises(ValueError, match="sha256"):
            w.build()

    def test_weights_only_refuses_code(self, tmp_path) -> None:
        """load_checkpoint uses weights_only: a file holding an arbitrary object fails to load."""
        torch.save({"state_dict": {}, "evil": _Evil()}, tmp_path / "evil.pt")
        with pytest.raises(Exception, match=r"(?i)weights_only|unsupported|global"):
            load_checkpoint(tmp_path / "evil.pt")

    def test_save_and_load_round_trip(self, tmp_path) -> None:
        """save_weights writes the file and a JSON with its sha256; load_model(path) restores the net."""
        net = ObjectIRSmall(grid=(4, 4))
        nn.init.normal_(net.regressor[-1].weight, std=0.1)
        digest = save_weights(net, tmp_path / "w.pt", meta={"licence": "MIT"})
        assert digest == sha256_file(tmp_path / "w.pt")
        again = load_model(str(tmp_path / "w.pt"))
        x = (torch.rand(1, 3, 40, 60), (40, 30), torch.tensor([[[5.0, 5.0, 30.0, 30.0]]]))
        with torch.no_grad():
            torch.testing.assert_close(again(*x), net(*x))

    def test_unknown_name(self) -> None:
        """An unknown weights name raises ValueError listing the registered ones."""
        with pytest.raises(ValueError, match="registered"):
            get_weights("nope")


class TestWeightsFiles:
    def test_json_path_refused(self, tmp_path) -> None:
        """save_weights refuses a .json path (the sidecar's name) before writing anything."""
        with pytest.raises(ValueError, match=r"\.json"):
            save_weights(ObjectIRSmall(grid=(4, 4)), tmp_path / "model.json")
        assert list(tmp_path.iterdir()) == []

    def test_no_overwrite_checks_both_files(self, tmp_path) -> None:
        """overwrite=False refuses when the sidecar alone exists, and writes nothing."""
        (tmp_path / "w.json").write_text("notes")
        with pytest.raises(FileExistsError, match=r"w\.json"):
            save_weights(ObjectIRSmall(grid=(4, 4)), tmp_path / "w.pt", overwrite=False)
        assert not (tmp_path / "w.pt").exists() and (tmp_path / "w.json").read_text() == "notes"

    def test_without_sidecar_checked_by_digest(self, tmp_path) -> None:
        """Without its .json, a weights file is checked against its embedded state digest."""
        import warnings

        net = ObjectIRSmall(grid=(4, 4))
        save_weights(net, tmp_path / "w.pt")
        (tmp_path / "w.json").unlink()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            load_model(str(tmp_path / "w.pt"))
        blob = torch.load(tmp_path / "w.pt", weights_only=True)
        name = next(iter(blob["state_dict"]))
        blob["state_dict"][name] = blob["state_dict"][name] + 1  # corrupted tensors, old digest
        torch.save(blob, tmp_path / "w.pt")
        with pytest.raises(ValueError, match="state_sha256"):
            load_model(str(tmp_path / "w.pt"))

    def test_old_file_without_sidecar_warns(self, tmp_path) -> None:
        """A file with neither sidecar nor digest (as written before the digest existed) loads with a
        warning that it is unchecked."""
        data = torch.load(DEFAULT.path, weights_only=True)
        data.pop("state_sha256", None)
        p = tmp_path / "old.pt"
        torch.save(data, p)
        with pytest.warns(UserWarning, match="integrity"):
            load_model(str(p))

    @pytest.mark.parametrize("content", [b"", b"garbage" * 100, b"PK\x03\x04 truncated zip"])
    def test_garbage_file(self, tmp_path, content) -> None:
        """Garbage, empty or truncated files raise ValueError saying the file is not readable."""
        p = tmp_path / "g.pt"
        p.write_bytes(content)
        with pytest.raises(ValueError, match="not a weights or checkpoint file"):
            load_model(str(p))

    def test_not_a_weights_file(self, tmp_path) -> None:
        """A readable torch file of another kind raises ValueError naming the expected format."""
        torch.save({"a": torch.zeros(2)}, tmp_path / "x.pt")
        with pytest.raises(ValueError, match="not an objectir weights file"):
            load_model(str(tmp_path / "x.pt"))


class _Evil:
    def __reduce__(self):  # pragma: no cover - must never run
        return (print, ("this must not run",))


class TestPretrained:
    def test_from_pretrained(self) -> None:
        """Retargeter.from_pretrained() holds the shipped net and runs it (method 'net')."""
        r = Retargeter.from_pretrained(detector=None)
        assert isinstance(r.model, MeshNet) and r.grid == r.model.grid
        res = r(torch.rand(1, 3, 60, 90), (60, 45), boxes=[torch.tensor([[10.0, 10.0, 40.0, 50.0]])])
        assert res.method == "net" and res.tensor.shape == (1, 3, 60, 45)

    @pytest.mark.parametrize("ratio", [0.5, 1.5, (0.7, 1.0)])
    def test_retarget_net_methods(self, ratio) -> None:
        """retarget(method='net' / 'net+refine') returns the size asked, fold-free meshes, the method used."""
        img = (np.random.default_rng(0).random((60, 90, 3)) * 255).astype(np.uint8)
        for method in ("net", "net+refine"):
            res = retarget(img, ratio, boxes=[[10, 10, 40, 50]], method=method, return_result=True)
            assert res.image.shape[:2] == res.size and res.method == method
            assert not bool(res.source_mesh.folded().any()) and not bool(res.target_mesh.folded().any())

    def test_net_keeps_object_shape(self) -> None:
        """On a box, the shipped net halves the width with far less distortion than plain scaling."""
        img = torch.rand(1, 3, 120, 180)
        box = torch.tensor([[30.0, 30.0, 80.0, 100.0]])
        res = retarget(img, 0.5, boxes=box, method="net", return_result=True)
        out = res.mapped_boxes[0][0]
        ar_in = 50 / 70
        ar_out = float((out[2] - out[0]) / (out[3] - out[1]))
        assert abs(ar_out - ar_in) / ar_in < 0.2  # plain scaling: 0.5

    def test_grid_mismatch_falls_back(self) -> None:
        """Asking the 8 x 8 default net for another grid runs the solver, warning with the net's grid."""
        r = Retargeter(grid=(4, 4), detector=None)
        with pytest.warns(UserWarning, match=r"grid=\(8, 8\)"):
            res = r(torch.rand(1, 3, 40, 60), (40, 30), boxes=[torch.zeros(0, 4)], method="net")
        assert res.method == "solver" and res.target_mesh.grid == (4, 4)


class TestExport:
    @pytest.mark.filterwarnings(
        "ignore:`torch.jit:DeprecationWarning"
    )  # torch >= 2.11 deprecates TorchScript
    def test_torchscript_round_trip(self, tmp_path) -> None:
        """The traced core saves, loads and equals predict() for other batch sizes and box counts."""
        from objectir.train import export_torchscript

        net = ObjectIRSmall(grid=(4, 4))
        for p in net.parameters():
            nn.init.normal_(p, std=0.05)
        export_torchscript(net, tmp_path / "core.ts")
        loaded = torch.jit.load(str(tmp_path / "core.ts"))
        for b, n in ((1, 1), (3, 5), (2, 0)):
            boxes = torch.rand(b, n, 4).sort(-1).values[..., [0, 1, 2, 3]]
            boxes = torch.stack(
                [
                    boxes[..., 0],
                    boxes[..., 1],
                    boxes[..., 2].clamp(min=boxes[..., 0] + 0.1),
                    boxes[..., 3].clamp(min=boxes[..., 1] + 0.1),
                ],
                -1,
            ).clamp(0, 1)
            valid = torch.rand(b, n) > 0.3
            cond = torch.randn(b, 3) * 0.3
            x = torch.zeros(b, 3, 1, 1)
            with torch.no_grad():
                torch.testing.assert_close(loaded(x, boxes, valid, cond), net.predict(x, boxes, valid, cond))


def test_mesh_rigid_plus_motion() -> None:
    """The motion convention: rigid output mesh + motion is M_f (zero motion: the rigid mesh)."""
    m = Mesh.rigid(40, 30, (8, 8)).deform(ObjectIRSmall()(torch.rand(1, 3, 40, 60), (40, 30)).detach())
    assert m.is_rigid()


class TestAutoBar:
    def test_meets_auto_bar_is_measured(self) -> None:
        """meets_auto_bar is recomputed from the quality table (the sidecar agrees); no routing flag."""
        import json

        from objectir.models import DEFAULT
        from objectir.models.weights import meets_quality_bar

        assert DEFAULT.meta["meets_auto_bar"] is meets_quality_bar(DEFAULT.meta["quality"]) is True
        side = json.loads(DEFAULT.path.with_suffix(".json").read_text(encoding="utf-8"))
        assert side["meets_auto_bar"] is DEFAULT.meta["meets_auto_bar"]
        assert "use_for_auto" not in DEFAULT.meta and "use_for_auto" not in side
        worse = {k: v for k, v in DEFAULT.meta["quality"].items()}
        worse["0.5"] = {**worse["0.5"], "net": {**worse["0.5"]["net"], "uncovered": 0.01}}
        assert not meets_quality_bar(worse)
