"""Build the held-out photo sets `unseen4` and `unseen5` of the blind studies from Debian packages.

The photos come from Debian bookworm packages that anyone can fetch (`apt-get download`, no
install needed): OpenCV's sample data, the Plasma, MATE, Lomiri and UKUI wallpapers. Each photo is
reduced so its longer side is at most 640 pixels (PIL's ``thumbnail``, as the studies used them)
and written as PNG with an ``annotations.json`` without boxes, the format `objectir study make`
reads. Used in `benchmarks/results/study_*_unseen4` and `study_*_unseen5` (`docs/benchmarks.md`).

    mkdir debs && (cd debs && apt-get download opencv-doc plasma-workspace-wallpapers \\
        mate-backgrounds lomiri-wallpapers-16.04 lomiri-wallpapers-20.04)
    python benchmarks/unseen_photos.py debs unseen4 DATA4
    python benchmarks/unseen_photos.py debs unseen5 DATA5

Licences: each package's ``/usr/share/doc/PACKAGE/copyright``. The photos are not copied into
this repository; only their names and the studies' answers are.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import tempfile
from pathlib import Path

from PIL import Image

_CV = "opencv-doc:/usr/share/doc/opencv-doc/examples/data/"
_KDE = "plasma-workspace-wallpapers:/usr/share/wallpapers/"
_MATE = "mate-backgrounds:/usr/share/backgrounds/mate/nature/"
_LOM = "lomiri-wallpapers-16.04:/usr/share/backgrounds/"
_LOM20 = "lomiri-wallpapers-20.04:/usr/share/backgrounds/"

# name -> "package:path" (a Plasma wallpaper folder: its smallest image file by bytes)
SETS: dict[str, dict[str, str]] = {
    "unseen4": {
        **{
            f"kde_{n}": f"{_KDE}{n}"
            for n in (
                "BytheWater",
                "ColdRipple",
                "ColorfulCups",
                "DarkestHour",
                "EveningGlow",
                "FallenLeaf",
                "Kite",
                "OneStandsOut",
                "Path",
                "summer_1am",
            )
        },
        **{
            f"mate_{n}": f"{_MATE}{n}.jpg"
            for n in (
                "Aqua",
                "Dune",
                "FreshFlower",
                "Garden",
                "LadyBird",
                "RainDrops",
                "TwoWings",
                "YellowFlower",
                "Storm",
            )
        },
        **{
            f"cv_{n}": f"{_CV}{n}.{'png' if n == 'basketball1' else 'jpg'}"
            for n in (
                "aero1",
                "aloeL",
                "apple",
                "baboon",
                "building",
                "butterfly",
                "fruits",
                "home",
                "leuvenA",
                "messi5",
                "squirrel_cls",
                "basketball1",
                "orange",
            )
        },
    },
    "unseen5": {
        **{
            n[:24]: f"{_LOM}{n}.jpg"
            for n in (
                "Bridge_by_Sander_Klootwijk",
                "Dragonfly_by_Bolly",
                "Picture_0B_by_freespace",
                "Picture_1A_by_freespace",
                "Wine_by_Jakkub_Mede",
                "aitzgorri_by_Aitzol_Berasategi",
                "free_by_Peter_Nerlich",
                "friends_by_Aitzol_Berasategi",
                "greentock_by_Peter_Nerlich",
                "life_by_Aitzol_Berasategi",
                "picosdeeuropa_by_Aitzol_Berasategi",
                "seeding_by_Clements_Engelhardt",
                "sunset_by_Aitzol_Berasategi",
            )
        },
        **{n[:24]: f"{_LOM20}{n}.jpg" for n in ("Kleiber_by_Lukas_Baubkus", "Infinite-Sea_by_Aury88")},
        "mate_GreenMeadow": f"{_MATE}GreenMeadow.jpg",
        "cv_rubberwhale1": f"{_CV}rubberwhale1.png",
        "cv_graf1": f"{_CV}graf1.png",
        "cv_stuff": f"{_CV}stuff.jpg",
        "kde_Autumn": f"{_KDE}Autumn",
    },
}


def _source(root: Path, spec: str) -> Path:
    package, path = spec.split(":", 1)
    where = root / package / path.lstrip("/")
    if where.is_dir():  # a Plasma wallpaper: its smallest image file
        files = sorted(glob.glob(str(where / "contents/images/*")), key=os.path.getsize)
        if not files:
            raise SystemExit(f"no image in {where}")
        return Path(files[0])
    if not where.is_file():
        raise SystemExit(f"{where} is missing: is {package} among the downloaded .deb files?")
    return where


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("debs", type=Path, help="folder with the downloaded .deb files")
    p.add_argument("set", choices=sorted(SETS))
    p.add_argument("out", type=Path, help="output folder (DATA): images/ and annotations.json")
    args = p.parse_args()
    if args.out.exists() and any(args.out.iterdir()):
        raise SystemExit(f"{args.out} is not empty; choose a new folder")
    (args.out / "images").mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        packages = {spec.split(":", 1)[0] for spec in SETS[args.set].values()}
        for package in sorted(packages):
            debs = sorted(args.debs.glob(f"{package}_*.deb"))
            if not debs:
                raise SystemExit(f"{package}_*.deb not found in {args.debs}: apt-get download {package}")
            subprocess.run(["dpkg-deb", "-x", str(debs[-1]), str(root / package)], check=True)
        names = []
        for name, spec in sorted(SETS[args.set].items()):
            im = Image.open(_source(root, spec)).convert("RGB")
            im.thumbnail((640, 640))
            im.save(args.out / "images" / f"{name}.png")
            names.append(f"{name}.png")
    ann = {"images": [{"file": f"images/{n}", "boxes": []} for n in sorted(names)]}
    (args.out / "annotations.json").write_text(json.dumps(ann, indent=1) + "\n")
    print(f"wrote {len(names)} photos to {args.out}")


if __name__ == "__main__":
    main()
