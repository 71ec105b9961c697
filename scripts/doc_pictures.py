"""Regenerate the docs' pictures of real data: docs/images/{samba,robot}_{graph,similarity,path}.png.

Runs the command line on the Vlasic samba capture (one sequence: its graph is its loops) and
on RobotExpressive (14 clips of one character, in place), from ../shared/data, then shrinks
the PNGs to a 128-colour palette (each well under 300 KB). About two minutes on two cores.

    python scripts/doc_pictures.py [WORK]

WORK (default /tmp/surfanim-doc-pictures) keeps the stores, so a second run reuses every
cached stage.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
IMAGES = REPO / "docs" / "images"


def cli(*args) -> None:
    from surfanim.cli import main

    code = main([str(a) for a in args])
    if code:
        sys.exit(f"surfanim {args[0]} failed ({code})")


def shrink(src: Path, dst: Path, width: int = 1000) -> None:
    """``src`` as a palette PNG at most ``width`` pixels wide."""
    from PIL import Image

    im = Image.open(src).convert("RGB")
    if im.width > width:
        im = im.resize((width, round(im.height * width / im.width)), Image.Resampling.LANCZOS)
    im.quantize(colors=128).save(dst, optimize=True)
    print(f"{dst.relative_to(REPO)}: {dst.stat().st_size // 1024} KB")


def main(work: Path) -> None:
    work.mkdir(parents=True, exist_ok=True)
    if not (work / "samba").exists():
        cli("ingest", DATA / "vlasic_samba", "-o", work / "samba")
    if not (work / "robot").exists():
        # RobotExpressive is modelled about 4.6 units tall: 0.38 makes it a 1.75 m figure.
        cli("ingest", DATA / "robot_expressive" / "RobotExpressive.glb", "-o", work / "robot", "--scale", "0.38")
    cli("graph", work / "samba", "--plot", work / "samba_plot", "--show", "0")
    cli("graph", work / "robot", "--plot", work / "robot_plot", "--show", "0")
    # samba: 300 frames from its first frame to its last: the path must take its loops.
    cli("synthesize", work / "samba", "--key", "vlasic_samba:0", "--frames", "300", "--key", "vlasic_samba:174",
        "--no-video", "-o", work / "samba_syn", "--replace")  # fmt: skip
    # RobotExpressive's clips are in place: path.png zooms in on the sway.
    cli("synthesize", work / "robot", "--key", "Idle:0", "--frames", "150", "--key", "Wave:40",
        "--no-video", "-o", work / "robot_syn", "--replace")  # fmt: skip
    for name in ("samba", "robot"):
        shrink(work / f"{name}_plot" / "graph.png", IMAGES / f"{name}_graph.png")
        shrink(work / f"{name}_plot" / "similarity.png", IMAGES / f"{name}_similarity.png")
        shrink(work / f"{name}_syn" / "path.png", IMAGES / f"{name}_path.png")
        shutil.copy(work / f"{name}_syn" / "report.json", work / f"{name}_report.json")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("/tmp/surfanim-doc-pictures"))
