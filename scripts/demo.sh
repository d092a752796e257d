#!/usr/bin/env bash
# Retarget the bundled sample photo to half its width and save the result and the mesh overlay.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup-env.sh

out=out/demo
mkdir -p "$out"
cp src/objectir/data/sample.jpg "$out/input.jpg"
objectir retarget "$out/input.jpg" -o "$out/retargeted_0.5.jpg" --ratio 0.5 --force --show-mesh "$out/mesh.jpg"

for f in input.jpg retargeted_0.5.jpg mesh.jpg; do
    [ -s "$out/$f" ] || { echo "demo.sh: expected $out/$f was not written" >&2; exit 1; }
done
echo "demo: input      $PWD/$out/input.jpg"
echo "demo: retargeted $PWD/$out/retargeted_0.5.jpg  (ratio 0.5: target width / source width)"
echo "demo: mesh       $PWD/$out/mesh.jpg"
