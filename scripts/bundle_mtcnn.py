"""Rebuild ``src/objectir/data/mtcnn.pt`` from the ``facenet-pytorch`` 2.6.0 wheel.

The wheel holds MTCNN's three networks as state dicts (``facenet_pytorch/data/{pnet,rnet,onet}.pt``);
this script checks their sha256, loads them (tensors only) and saves them as one file
``{"pnet": ..., "rnet": ..., "onet": ...}``, the file :class:`objectir.detect.MTCNNFaceDetector`
loads. No install of facenet-pytorch is needed (it would pull torchvision).

Usage (from the repository root)::

    pip download --no-deps facenet-pytorch==2.6.0 -d /tmp/fp
    python scripts/bundle_mtcnn.py /tmp/fp/facenet_pytorch-2.6.0-py3-none-any.whl
"""

from __future__ import annotations

import hashlib
import io
import sys
import zipfile
from pathlib import Path

import torch

SHA256 = {
    "pnet": "a2a71925e0b9996a42f63e47efc1ca19043e69558b5c523b978d611dfae49c8f",
    "rnet": "bbb937de72efc9ef83b186c49f5f558467a1d7e3453a8ece0d71a886633f6a86",
    "onet": "165bfbe42940416ccfb977545cf0e976d5bf321f67083ae2aaaa5c764280118d",
}
OUT = Path(__file__).resolve().parents[1] / "src" / "objectir" / "data" / "mtcnn.pt"


def main() -> None:
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    state = {}
    with zipfile.ZipFile(sys.argv[1]) as z:
        for name, digest in SHA256.items():
            raw = z.read(f"facenet_pytorch/data/{name}.pt")
            if hashlib.sha256(raw).hexdigest() != digest:
                raise SystemExit(f"{name}.pt in {sys.argv[1]} is not the file of facenet-pytorch 2.6.0")
            state[name] = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    torch.save(state, OUT)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
