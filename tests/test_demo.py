import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from surfanim.cli import main


@pytest.mark.slow
def test_demo_writes_store_sheet_and_videos(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--vertices", "2000", "--width", "160", "--height", "120", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["videos"]) == 15  # 14 motions and the blended walk
    assert all(Path(p).stat().st_size > 1000 for p in summary["videos"].values())
    # The scripted interactive run: its transitions, its video and its 4D Video Textures video.
    inter = Path(summary["interactive"]["folder"])
    assert len(summary["interactive"]["transitions"]) >= 5
    assert {"animation.mp4", "animation_4dvt.mp4", "parameters.png", "report.json"} <= {p.name for p in inter.iterdir()}
    assert (inter / "animation_4dvt.mp4").stat().st_size > 1000
    sheet = np.asarray(Image.open(out / "contact_sheet.png"))
    assert sheet.shape[:2] == (14 * 192, 6 * 256)
    capsys.readouterr()
    assert main(["info", str(out / "studio"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["sequences"]) == 14 and info["shared_topology"] is True
    names = {s["name"] for s in info["sequences"]}
    assert {
        "stand",
        "walk_slow",
        "walk",
        "walk_fast",
        "jog",
        "run",
        "walk_turn_left",
        "walk_turn_right",
        "jump_short",
        "jump_long",
        "jump_low",
        "jump_high",
        "hit",
        "wave",
    } == names
