#!/usr/bin/env bash
# Check that a freshly built wheel works outside the source tree (CI step, after the tests).
#
#   bash scripts/check-wheel.sh
#
# Steps, all in temporary folders that are removed on exit (the project's .venv is never used):
#   1. create a clean venv with `python3 -m venv` and install torch==$OBJECTIR_TORCH_VERSION first
#      (as scripts/setup-env.sh does, so pip does not resolve `torch` to a multi-GB CUDA build);
#   2. build the wheel from the working tree with that venv's pip (`pip wheel --no-deps`; the build
#      backend goes into pip's isolated build environment, not into the venv);
#   3. install the wheel with its dependencies from the package index, no extras (so no OpenCV:
#      the default path must work without it);
#   4. from an empty folder, run the README's "Quick start" code (numpy, PIL and torch inputs) on a
#      generated photo and on the bundled sample photo, with asserts on the outputs, then
#      `objectir --version` and one `objectir retarget` call on a generated PNG.
#
# Environment:
#   OBJECTIR_PYTHON         interpreter that creates the venv (default: python3; needs >= 3.10)
#   OBJECTIR_TORCH_VERSION  torch version installed first (default: 2.13.0)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
base="${OBJECTIR_PYTHON:-python3}"
torch_version="${OBJECTIR_TORCH_VERSION:-2.13.0}"
start=$SECONDS

tmp="$(mktemp -d "${TMPDIR:-/tmp}/objectir-check-wheel.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
venv="$tmp/venv"
dist="$tmp/dist"
work="$tmp/work"
mkdir -p "$dist" "$work"

step() { echo "check-wheel: $*" >&2; }
fail() { echo "check-wheel: FAILED: $*" >&2; exit 1; }

# Nothing from the caller's environment may leak into the clean venv's imports.
unset PYTHONPATH PYTHONHOME VIRTUAL_ENV PYTHONSTARTUP
export PYTHONNOUSERSITE=1

"$base" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null \
    || fail "$base must be Python >= 3.10 (got: $("$base" --version 2>&1)); set OBJECTIR_PYTHON"

step "creating a clean venv in $venv"
"$base" -m venv "$venv" || fail "'$base -m venv' failed"
py="$venv/bin/python"

step "installing torch==$torch_version"
"$py" -m pip install -q "torch==$torch_version" || fail "'pip install torch==$torch_version' failed"

step "building the wheel from $root"
"$py" -m pip wheel -q --no-deps -w "$dist" "$root" || fail "building the wheel failed"
shopt -s nullglob
wheels=("$dist"/objectir-*.whl)
shopt -u nullglob
[ "${#wheels[@]}" -eq 1 ] || fail "expected one objectir wheel in $dist, found ${#wheels[@]}"
wheel="${wheels[0]}"
step "built $(basename "$wheel")"

step "installing the wheel (dependencies from the index, no extras)"
"$py" -m pip install -q "$wheel" || fail "installing $(basename "$wheel") failed"
# torch must still be the build installed first (a dependency must not have replaced it)
"$py" -c "import importlib.metadata as m, sys; sys.exit(m.version('torch').split('+')[0] != sys.argv[1])" \
    "$torch_version" || fail "torch is no longer $torch_version after installing the wheel"

cd "$work"
step "README quick start in $work"
OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" "$py" - "$root" <<'EOF'
import importlib.resources
import shutil
import sys
from pathlib import Path

import numpy as np
from PIL import Image
import torch
import objectir

root = Path(sys.argv[1]).resolve()
pkg = Path(objectir.__file__).resolve()
assert root not in pkg.parents, f"objectir imported from the source tree: {pkg}"
assert Path(sys.prefix).resolve() in pkg.parents, f"objectir not from the clean venv: {pkg}"

# A generated photo: gradient background, a dark "object" in the middle.
h, w = 180, 240
yy, xx = np.mgrid[0:h, 0:w]
gen = np.stack([xx * 255 // w, yy * 255 // h, np.full_like(xx, 128)], axis=-1).astype(np.uint8)
gen[60:120, 100:150] = (20, 30, 200)
Image.fromarray(gen).save("photo.jpg", quality=95)

# The bundled sample photo, found through the installed package.
sample = importlib.resources.files("objectir").joinpath("data", "sample.jpg")
with importlib.resources.as_file(sample) as p:
    shutil.copyfile(p, "sample.jpg")

for name in ("photo.jpg", "sample.jpg"):
    # --- README "Quick start" ---
    img = np.asarray(Image.open(name))     # (H, W, 3) uint8
    out = objectir.retarget(img, 0.5)      # (H, W/2 rounded, 3) uint8
    pil_out = objectir.retarget(Image.open(name), 0.5)     # PIL in, PIL out
    # ----------------------------
    H, W = img.shape[:2]
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8, (name, img.shape, img.dtype)
    assert isinstance(out, np.ndarray), (name, type(out))
    assert out.dtype == np.uint8, (name, out.dtype)
    assert out.shape[0] == H and out.shape[2] == 3, (name, img.shape, out.shape)
    assert abs(out.shape[1] - W / 2) <= 1, (name, img.shape, out.shape)
    assert isinstance(pil_out, Image.Image), (name, type(pil_out))
    assert pil_out.size == (out.shape[1], out.shape[0]), (name, pil_out.size, out.shape)
    print(f"check-wheel: {name} {img.shape} -> numpy {out.shape}, PIL {pil_out.size}", file=sys.stderr)

# the face cascade objectir ships is package data of the installed wheel; OpenCV, which reads
# it, is an optional extra: without it (the default install: the quick start above ran without
# OpenCV) the cascades fail with an ImportError that says what to install
import importlib.util
from objectir.detect import BUNDLED_CASCADES, FaceDetector, MTCNNFaceDetector
assert importlib.resources.files("objectir").joinpath("data", "lbpcascade_frontalface_improved.xml").is_file()
if importlib.util.find_spec("cv2") is None:
    try:
        FaceDetector(cascades=BUNDLED_CASCADES)
    except ImportError as exc:
        assert "objectir[opencv]" in str(exc), exc
    else:
        raise AssertionError("FaceDetector without OpenCV did not raise ImportError")
    print("check-wheel: no OpenCV in the default install; FaceDetector names objectir[opencv]", file=sys.stderr)
else:
    assert FaceDetector(cascades=BUNDLED_CASCADES).cascades == BUNDLED_CASCADES
# and so do the MTCNN weights (objectir/data/mtcnn.pt): a flat image has no face
assert len(MTCNNFaceDetector()(torch.full((1, 3, 64, 64), 0.5))[0]) == 0

t_out = objectir.retarget(torch.rand(1, 3, 240, 320), 0.5)    # (B, C, H, W) float in [0, 1]
assert isinstance(t_out, torch.Tensor), type(t_out)
assert t_out.shape == (1, 3, 240, 160), t_out.shape
assert t_out.dtype == torch.float32 and t_out.device.type == "cpu", (t_out.dtype, t_out.device)
assert bool(torch.isfinite(t_out).all()) and 0 <= float(t_out.min()) and float(t_out.max()) <= 1
print(f"check-wheel: torch (1, 3, 240, 320) -> {tuple(t_out.shape)}", file=sys.stderr)
EOF
[ "$(ls -A "$work" | sort | tr '\n' ' ')" = "photo.jpg sample.jpg " ] \
    || fail "the quick start left unexpected files in $work: $(ls -A "$work" | tr '\n' ' ')"

step "command line"
version="$("$venv/bin/objectir" --version)" || fail "'objectir --version' failed"
want="$("$py" -c 'import importlib.metadata as m; print(m.version("objectir"))')"
[ "$version" = "objectir $want" ] || fail "'objectir --version' printed '$version', expected 'objectir $want'"
step "$version"

"$py" -c '
import numpy as np
from PIL import Image
rng = np.random.default_rng(0)
img = np.full((120, 200, 3), 200, np.uint8)
img[30:90, 70:130] = rng.integers(0, 255, (60, 60, 3), dtype=np.uint8)
Image.fromarray(img).save("gen.png")
'
OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" "$venv/bin/objectir" retarget gen.png -o gen_half.png --ratio 0.5 -q \
    || fail "'objectir retarget gen.png -o gen_half.png --ratio 0.5' failed"
"$py" -c '
from PIL import Image
im = Image.open("gen_half.png")
assert im.format == "PNG" and im.mode == "RGB" and im.size == (100, 120), (im.format, im.mode, im.size)
' || fail "gen_half.png is not a 100x120 RGB PNG"
step "objectir retarget gen.png (200x120) -> gen_half.png (100x120)"

cd "$root"
echo "check-wheel: OK ($((SECONDS - start)) s)"
