"""Render the shipped network's outputs as "published" results of a study data folder.

Writes DATA (default /tmp/netab): the dev photos with their annotated boxes, and
``baselines/NAME_R_netv1.png`` with ``baseline_boxes.json`` entries (method ``netv1``), the
outputs of ``retarget(img, r, boxes=annotated, method="net")`` with the weights installed when it
runs. Run it with the shipped weights, then install the candidate and make the study.

Usage (from the repository root)::

    python benchmarks/results/study_net_axis_ab/mk_netv1_outputs.py [DEV] [DATA]
"""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from objectir.evaluation.methods import run_method

torch.set_num_threads(2)
dev = Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/retarget-dev")
out = Path(sys.argv[2] if len(sys.argv) > 2 else "/tmp/netab")
(out / "baselines").mkdir(parents=True, exist_ok=True)
shutil.copytree(dev / "images", out / "images", dirs_exist_ok=True)
ann = json.loads((dev / "annotations.json").read_text())
entries, sizes = [], []
note = 'objectir_small_v1 (the shipped network), retarget(img, r, boxes=annotated, method="net")'
for im in ann["images"]:
    boxes = np.array([b["xyxy"] for b in im["boxes"]], float).reshape(-1, 4)
    if len(boxes) == 0:
        continue
    img = np.asarray(Image.open(dev / im["file"]).convert("RGB"))
    stem = Path(im["file"]).stem
    for r in (0.5, 1.5):
        res = run_method("net", img, r, boxes)
        f = f"baselines/{stem}_{r:.2f}_netv1.png"
        Image.fromarray(res.image).save(out / f)
        entries.append(
            {"file": f, "input": im["file"], "method": "netv1", "width_ratio": r, "boxes": res.boxes.tolist()}
        )
        h, w = res.size
        sizes.append({"input": im["file"], "file": f, "method": "netv1", "width_ratio": r})
        sizes[-1].update(width=w, height=h, note=note)
ann["baselines"] = sizes
(out / "annotations.json").write_text(json.dumps(ann, indent=1))
(out / "baseline_boxes.json").write_text(json.dumps({"baselines": entries}, indent=1))
print(len(entries))
