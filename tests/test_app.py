"""The application layer (issue 26.1): each operation's request checks itself with an
option-neutral ParameterError that the command line prints as its option; the runner the CLI
calls is the one a script calls, and a result's to_json() is exactly the report it wrote."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from conftest import shared
from surfanim.app import (
    BlendRequest,
    CaptureRequest,
    IngestRequest,
    RenderRequest,
    SynthesisRequest,
    run_blend,
    run_ingest,
    run_synthesis,
)
from surfanim.cli import main
from surfanim.errors import InputError, ParameterError
from surfanim.synthesis.plan import Interval

KEYS = (("stand", 0), ("walk", 20))


@pytest.mark.parametrize(
    ("make", "names"),
    [
        (lambda: SynthesisRequest(KEYS, (Interval(distance=-1.0),), "o"), ("distance",)),
        (lambda: SynthesisRequest(KEYS, (Interval(distance=float("nan")),), "o"), ("distance",)),
        (lambda: SynthesisRequest(KEYS, (Interval(frames=0),), "o"), ("frames",)),
        (lambda: SynthesisRequest(KEYS, (Interval(),), "o", w_dist=-1), ("w_dist", "w_time")),
        (lambda: SynthesisRequest(KEYS, (Interval(),), "o", w_time=0), ("w_dist", "w_time")),
        (lambda: SynthesisRequest(KEYS, (Interval(),), "o", solver="simplex"), ("solver",)),  # type: ignore[arg-type]
        (lambda: SynthesisRequest(KEYS[:1], (), "o"), ("keys",)),
        (lambda: BlendRequest(("walk",), (1.0,), "o"), ("sequences", "weights")),
        (lambda: BlendRequest(("walk", "jog"), (1.0,), "o"), ("sequences", "weights")),
        (lambda: BlendRequest(("walk", "jog"), (0.0, 0.0), "o"), ("weights",)),
        (lambda: BlendRequest(("walk", "jog"), (1.0, -1.0), "o"), ("weights",)),
        (lambda: BlendRequest(("walk", "jog"), (1.0, 1.0), "o", method="cubic"), ("method",)),  # type: ignore[arg-type]
        (lambda: IngestRequest(("a", "b"), "db", name="walk"), ("name",)),
        (lambda: IngestRequest(("a",), "db", views="v"), ("views", "calibration")),
        (lambda: IngestRequest(("a",), "db", scale=0.0), ("scale",)),
        (lambda: IngestRequest(("a",), "db", fps=float("inf")), ("fps",)),
        (lambda: IngestRequest(("a",), "db", topology="some"), ("topology",)),
        (lambda: IngestRequest((), "db"), ("sources",)),
        (lambda: CaptureRequest(cameras=65), ("cameras",)),
        (lambda: CaptureRequest(size=32), ("size",)),
        (lambda: CaptureRequest(every=0), ("every",)),
    ],
)
def test_requests_refuse_bad_values_naming_the_field(make, names):
    with pytest.raises(ParameterError) as e:
        make()
    assert e.value.names == names
    assert "--" not in str(e.value)  # option-neutral: the command line adds its spelling
    assert names[0] in str(e.value)


def test_requests_refuse_bad_names_and_outputs():
    with pytest.raises(InputError, match="plain file name"):
        SynthesisRequest(KEYS, (Interval(),), "o", name="a/b")
    with pytest.raises(InputError, match="plain file name"):
        BlendRequest(("walk", "jog"), (1, 1), "o", name="../x")
    with pytest.raises(InputError, match=r"\.mp4"):
        RenderRequest("walk", "walk.gif")


def test_requests_are_frozen_and_normalise_their_fields(tmp_path):
    r = SynthesisRequest([["stand", "0"], ["walk", 20]], [Interval(frames=80)], str(tmp_path))  # type: ignore[list-item]
    assert r.keys == (("stand", 0), ("walk", 20)) and r.out == tmp_path and r.target == {"distance": None, "frames": 80}
    with pytest.raises(AttributeError):
        r.name = "other"  # type: ignore[misc]
    two = SynthesisRequest((("stand", 0), ("walk", 5), ("walk", 20)), (Interval(1.0, 30), Interval(2.0, 40)), tmp_path)
    assert two.target == {"distance": 3.0, "frames": 69}  # the shared key-frame counted once
    b = BlendRequest(["walk", "jog"], [1, 3], tmp_path)  # type: ignore[arg-type]
    assert b.shares == (0.25, 0.75) and b.sequence_name == "blend_walk0.25_jog0.75"


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["capture", "{db}", "--cameras", "1"], "--cameras must be 2..64, got 1"),
        (["capture", "{db}", "--size", "8000"], "--size must be 64..4096 pixels, got 8000"),
        (["blend", "{db}", "--sequences", "walk,jog", "--weights", "0,0", "-o", "{out}"], "--weights must be finite"),
        (["ingest", "a", "b", "--name", "x", "-o", "{out}"], "--name applies to a single source"),
        (["studio", "-o", "{out}", "--vertices", "100"], "--vertices must be between 2000 and 60000, got 100"),
        (
            ["studio", "-o", "{out}", "--capture", "--remesh"],
            "--capture renders 4D video (one textured connectivity): not with --remesh",
        ),
        (["ingest", "a", "--views", "v", "-o", "{out}"], "--views and --calibration go together"),
    ],
)
def test_the_command_line_names_the_options_of_a_request(studio_store, tmp_path, capsys, argv, said):
    out = tmp_path / "out"
    argv = [a.format(db=studio_store.path, out=out) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0], err
    assert not out.exists()


@pytest.fixture(scope="module")
def studio_store(studio_db, tmp_path_factory):
    from surfanim.data.database import Database
    from surfanim.data.store import save_database

    db = Database([studio_db[n] for n in ("stand", "walk", "jog", "hit")])
    return save_database(db, tmp_path_factory.mktemp("app") / "db")


def test_synthesis_result_is_the_report_it_wrote(studio_store, tmp_path):
    request = SynthesisRequest(KEYS, (Interval(distance=2.0, frames=90),), tmp_path / "s", video=False)
    result = run_synthesis(studio_store, request, log=lambda _: None)
    report = json.loads((tmp_path / "s" / "report.json").read_text())
    assert json.loads(json.dumps(result.to_json(), default=float)) == report
    assert set(result.files) == {p.name for p in (tmp_path / "s").iterdir()} - {"report.json"}
    assert result.plan.frames == report["achieved"]["frames"] and report["target"] == {"distance": 2.0, "frames": 90}
    assert len(result.blends) == len(result.plan.transitions) == len(report["transitions"])
    assert result.distance_measured == report["achieved"]["distance_measured"]
    assert result.blended and report["blending"] == "non-linear"
    # The segments play the key-frames: the plan starts and ends where the request asked.
    first, last = result.plan.segments[0], result.plan.segments[-1]
    assert (first.sequence, first.start) == KEYS[0] and (last.sequence, last.end) == KEYS[1]


def test_cli_and_runner_make_the_same_motion(studio_store, tmp_path, capsys):
    """The command line parses into the same request and calls the same runner: the motions
    match frame for frame."""
    from surfanim.data.store import Store

    argv = ["synthesize", str(studio_store.path), "--key", "stand:0", "--frames", "90", "--key", "walk:20"]
    assert main([*argv, "--no-video", "-q", "--json", "-o", str(tmp_path / "cli")]) == 0
    printed = json.loads(capsys.readouterr().out)
    request = SynthesisRequest(KEYS, (Interval(frames=90),), tmp_path / "lib", video=False)
    result = run_synthesis(studio_store, request, log=lambda _: None)
    assert printed["segments"] == [s.to_dict() for s in result.plan.segments]
    a = Store.open(tmp_path / "cli" / "store").load_sequence("synthesis").vertices
    b = Store.open(tmp_path / "lib" / "store").load_sequence("synthesis").vertices
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_blend_result_is_its_report_and_into_adds_it(studio_store, tmp_path):
    from surfanim.data.store import Store

    into = Store.open_or_create(tmp_path / "into")
    request = BlendRequest(("walk", "jog"), (1.0, 1.0), tmp_path / "b", video=False)
    result = run_blend(studio_store, request, into=into, log=lambda _: None)
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    assert result.to_json() == {**report, "into": str(into.path)}  # into: after the folder landed
    assert result.name == "blend_walk0.50_jog0.50" and result.name in Store.open(tmp_path / "into").sequence_names
    assert report["weights"] == [0.5, 0.5] and report["weights_given"] == [1.0, 1.0]


def test_ingest_result_on_a_real_capture(tmp_path):
    """The samba's frames ingested through the runner: what the result says is what the store holds."""
    from surfanim.data.store import Store

    samba = shared("vlasic_samba")
    frames = tmp_path / "samba"
    frames.mkdir()
    for f in sorted(samba.glob("*.obj"))[:6]:
        shutil.copy(f, frames / f.name)
    result = run_ingest(IngestRequest((frames,), tmp_path / "db"), bar=None)
    (seq,) = result.sequences
    entry = Store.open(tmp_path / "db").entries[0]
    assert (seq.name, seq.frames, seq.vertices, seq.faces) == (entry.name, entry.frames, entry.vertices, entry.faces)
    assert seq.consistent_topology and result.stored == 1 and "views" not in result.to_json()
    assert result.to_json()["sequences"][0] == {
        "name": seq.name,
        "frames": 6,
        "vertices": seq.vertices,
        "faces": seq.faces,
        "consistent_topology": True,
        "fps": seq.fps,
        "notes": list(seq.notes),
    }


def test_the_guides_python_for_the_app_layer_runs_as_written(studio_store, tmp_path, monkeypatch, capsys):
    """docs/guide.md's Python for `surfanim.app`, on a store of the studio where it says
    out/demo/studio (the video left out: the suite renders videos elsewhere)."""
    import re
    from pathlib import Path

    guide = (Path(__file__).resolve().parents[1] / "docs" / "guide.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", guide, flags=re.S) if "run_synthesis" in b]
    code = re.sub(r"(?m)^  ", "", block)
    code = code.replace('"out/demo/studio"', repr(str(studio_store.path)))
    code = code.replace('"out/stand_to_hit")', f"{str(tmp_path / 'stand_to_hit')!r}, video=False)")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "guide.md", "exec"), {})
    frames, *_ = capsys.readouterr().out.strip().splitlines()[-1].split()  # after the runner's notes
    assert int(frames) > 100 and (tmp_path / "stand_to_hit" / "report.json").exists()


def test_play_result_is_the_report_it_wrote(studio_store, tmp_path):
    from surfanim.app import PlayRequest, run_play

    request = PlayRequest({"seconds": 3, "commands": [{"t": 0.5, "speed": 1.2}]}, tmp_path / "p", video=False)
    result = run_play(studio_store, request, log=lambda _: None)
    report = json.loads((tmp_path / "p" / "report.json").read_text())
    assert json.loads(json.dumps(result.to_json())) == report
    assert result.frames == report["frames"] == round(3 * result.fps)  # 3 s of frames
    assert set(result.files) == {p.name for p in (tmp_path / "p").iterdir()} - {"report.json"}
    with pytest.raises(InputError, match="fly"):  # the layout's commands: known once the store is
        run_play(studio_store, PlayRequest([{"t": 0, "fly": 1}], tmp_path / "q"), log=lambda _: None)
    assert not (tmp_path / "q").exists()
