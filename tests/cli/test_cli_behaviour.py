"""Issue 18, points 4-8: progress off a terminal, --json everywhere, whole names and right
wording, pictures that show the whole graph, and skeletal motion capture refused with a route."""

import json

import numpy as np
import pytest

from conftest import box_mesh, shared
from surfanim.cli import main


def run(*args, capsys):
    code = main([*map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def obj_folder(path, frames=4):
    from surfanim.io.meshfile import write_obj

    path.mkdir()
    v, f = box_mesh()
    for i in range(frames):
        write_obj(path / f"frame_{i}.obj", v + [0.2 * i, 0, 0], f)
    return path


@pytest.fixture
def box_store(tmp_path):
    """Two 30-frame box sequences, ``a`` and ``b`` (``b`` played backwards), that breathe."""
    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    v, f = box_mesh()
    frames = np.stack([v * [1, 1 + 0.3 * np.sin(i / 3), 1] + [0.1 * i, 0, 0] for i in range(30)]).astype(np.float32)
    return save_database(
        Database([MeshSequence("a", frames, f), MeshSequence("b", frames[::-1].copy(), f)]), tmp_path / "db"
    )


class FakeClock:
    """A monotonic clock that a test moves by hand."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@pytest.fixture
def clock(monkeypatch):
    from surfanim import progress

    fake = FakeClock()
    monkeypatch.setattr(progress, "_clock", fake)
    monkeypatch.setattr(progress, "_enabled", True)
    return fake


# -- 4. progress when stderr is not a terminal -------------------------------------------------


def test_progress_lines_at_most_every_ten_seconds_with_the_fraction(clock, capsys):
    from surfanim.progress import LOG_EVERY, bar

    with bar(400, "render") as step:
        for i in range(400):
            clock.t += 0.25  # 100 s in all
            step(i + 1, 400)
    lines = capsys.readouterr().err.strip().splitlines()
    periodic, last = lines[:-1], lines[-1]
    assert 100 / LOG_EVERY - 1 <= len(periodic) <= 100 / LOG_EVERY
    times = [float(line.rsplit(", ", 1)[1].removesuffix(" s")) for line in periodic]
    assert all(b - a >= LOG_EVERY for a, b in zip(times, times[1:], strict=False))
    assert periodic[0].startswith("render: 40/400 frames (10%), 10 s")
    assert last == "render: 400 frames in 100.0 s"


def test_progress_one_line_per_stage_none_for_short_or_failed_ones(clock, capsys):
    from surfanim.progress import bar

    with bar(None, "histograms", unit="block") as step:
        clock.t += 3
        step()
    with bar(5, "quick") as step:  # well under a second: not worth a line
        step(5, 5)
    with pytest.raises(RuntimeError), bar(5, "doomed") as step:
        clock.t += 4
        raise RuntimeError
    with bar(None, "reading robot.glb") as step:  # a reader that never counts
        clock.t += 2
    assert capsys.readouterr().err.splitlines() == ["histograms: 1 block in 3.0 s", "reading robot.glb: done in 2.0 s"]


def test_progress_from_the_command_line_and_quiet_silences_it(tmp_path, capsys, monkeypatch):
    from surfanim import progress

    ticks = iter(range(0, 10_000, 3))  # every look at the clock: 3 s later
    monkeypatch.setattr(progress, "_clock", lambda: float(next(ticks)))
    src = obj_folder(tmp_path / "cap", frames=6)
    code, out, err = run("ingest", src, "-o", tmp_path / "db", capsys=capsys)
    assert code == 0 and "reading cap: 6 frames in" in err
    code, out, err = run("ingest", src, "-o", tmp_path / "db2", "-q", capsys=capsys)
    assert code == 0 and err == ""


# -- 5. --json on every command that reports ---------------------------------------------------


def test_ingest_and_graph_json_on_stdout_human_lines_on_stderr(tmp_path, capsys):
    src = obj_folder(tmp_path / "cap")
    code, out, err = run("ingest", src, "-o", tmp_path / "db", "--json", "-q", capsys=capsys)
    assert code == 0
    report = json.loads(out)
    assert report["store"] == str(tmp_path / "db") and report["stored"] == 1
    assert [s["name"] for s in report["sequences"]] == ["cap"] and report["sequences"][0]["frames"] == 4
    assert "cap: 4 frames, 8 vertices, 12 faces" in err and "(1 sequence in the store)" in err
    code, out, err = run("graph", tmp_path / "db", "--json", "-q", "--scheduler", "local", capsys=capsys)
    assert code == 0 and [s["name"] for s in json.loads(out)["sequences"]] == ["cap"]
    assert "1 sequence," in err


def test_synthesize_and_blend_json_is_the_report(box_store, tmp_path, capsys):
    out_dir = tmp_path / "syn"
    argv = ["synthesize", box_store.path, "--key", "a:0", "--key", "b:20", "--no-video", "-o", f"{out_dir}/"]
    code, out, err = run(*argv, "--json", "-q", "--scheduler", "local", capsys=capsys)
    assert code == 0, err
    assert json.loads(out) == json.loads((out_dir / "report.json").read_text())
    assert f"-> {out_dir}/" in err and f"{out_dir}//" not in err  # no double slash
    listed = json.loads(out)["outputs"]  # every file the report lists is there (no scratch)
    assert listed and all((out_dir / name).exists() for name in listed), listed
    out_dir = tmp_path / "blend"
    argv = ["blend", box_store.path, "--sequences", "a,b", "--weights", "0.5,0.5", "--no-video", "-o", f"{out_dir}//"]
    code, out, err = run(*argv, "--json", "-q", capsys=capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report == json.loads((out_dir / "report.json").read_text())
    assert report["frames"] == 30 and f"-> {out_dir}/" in err and "//" not in err


@pytest.mark.parametrize("command", ["ingest", "graph", "blend", "synthesize", "play", "capture", "render", "info"])
def test_every_reporting_command_has_json(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert "--json" in capsys.readouterr().out


def test_play_json_without_a_script_is_refused(box_store, capsys):
    code, out, err = run("play", box_store.path, "--json", capsys=capsys)
    assert code == 2 and "--json reports a --script run" in err and out == ""


# -- 6. whole names, one slash, the right number -----------------------------------------------


def test_info_prints_whole_names_and_counts_in_the_right_number(tmp_path, capsys):
    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    v, f = box_mesh()
    long = "blend_Walking0.50_Running0.50_and_more"
    save_database(Database([MeshSequence(long, np.stack([v, v + 0.1]).astype(np.float32), f)]), tmp_path / "db")
    code, out, err = run("info", tmp_path / "db", capsys=capsys)
    assert code == 0
    assert ": 1 sequence, 2 frames," in out
    row = next(line for line in out.splitlines() if line.startswith("blend_"))
    assert row.split()[0] == long  # whole, so it can be pasted into --sequence
    header = next(line for line in out.splitlines() if line.startswith("sequence"))
    assert header.index("frames") + len("frames") == row.index(" 2 ") + 2  # the columns still line up


def test_wording_helpers():
    from surfanim.wording import folder, plural

    assert [plural(n, "sequence") for n in (0, 1, 2)] == ["0 sequences", "1 sequence", "2 sequences"]
    assert plural(1, "vertex", "vertices") == "1 vertex" and plural(3, "vertex", "vertices") == "3 vertices"
    assert plural(2, "box") == "2 boxes"
    assert folder("out/stand_to_hit/") == folder("out/stand_to_hit") == "out/stand_to_hit/"
    assert folder("out//") == "out/" and folder("/") == "/"


# -- 7. pictures -------------------------------------------------------------------------------


def _graph(names, transitions):
    from surfanim.graph.motion_graph import SurfaceMotionGraph
    from surfanim.graph.records import Transition

    return SurfaceMotionGraph(
        [{"name": n, "frames": 40} for n in names],
        [Transition(a, m, b, n, 2, cost, 0.0) for a, m, b, n, cost in transitions],
    )


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions save, kept open to be looked into."""
    pytest.importorskip("matplotlib")
    from surfanim.graph import plots

    kept = []

    def save(fig, stem):
        kept.append(fig)
        fig.savefig(stem.with_suffix(".png"))
        return [stem.with_suffix(".png")]

    monkeypatch.setattr(plots, "_save", save)
    yield kept
    import matplotlib.pyplot as plt

    for fig in kept:
        plt.close(fig)


def test_graph_picture_draws_every_connected_pair(figures, tmp_path):
    from matplotlib.patches import Circle, FancyArrowPatch

    from surfanim.graph.plots import pair_summary, plot_graph

    names = [f"s{i}" for i in range(12)]
    # 12 x 11 pairs each with 1..3 transitions, the dearest of them 'stand -> walk'-like pairs
    # that the old picture (the 35 % cheapest pairs) left out; loops on four sequences.
    rng = np.random.default_rng(0)
    ts = [
        (a, 5, b, 7 + k, float(rng.uniform(0.01, 0.05)))
        for a in names
        for b in names
        if a != b
        for k in range(int(rng.integers(1, 4)))
    ]
    ts += [(n, 30, n, 3, 0.002) for n in names[:4]]
    graph = _graph(names, ts)
    pairs = pair_summary(graph.transitions)
    assert len(pairs) == 12 * 11 + 4
    plot_graph(graph, tmp_path)
    (fig,) = figures
    ax = fig.axes[0]
    arrows = [t.arrow_patch for t in ax.texts if isinstance(getattr(t, "arrow_patch", None), FancyArrowPatch)]
    rings = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(arrows) == 12 * 11 and len(rings) == 4
    # one width per count of transitions, one colour per cheapest cost
    assert len({round(p.get_linewidth(), 3) for p in arrows}) == len({c for (a, b), (c, _) in pairs.items() if a != b})
    assert len({p.get_edgecolor()[:3] for p in arrows}) > 50  # by cost (a 256-step colour map)


def test_one_sequence_graph_is_drawn_as_its_loops(figures, tmp_path):
    from matplotlib.patches import Arc

    from surfanim.graph.plots import plot_graph

    graph = _graph(["samba"], [("samba", 30, "samba", 3, 0.01), ("samba", 39, "samba", -1, 0.02)])
    plot_graph(graph, tmp_path)
    (fig,) = figures
    arcs = [p for p in fig.axes[0].patches if isinstance(p, Arc)]
    assert len(arcs) == 2 and "2 loops" in fig.axes[0].get_title()
    assert sorted(a.width for a in arcs) == [27.0, 39.0]  # 3 .. 30 and the end-to-start loop 0 .. 39


def test_similarity_picture_has_frame_ticks(figures, tmp_path):
    from surfanim.graph.plots import frame_ticks, plot_similarity

    offsets = np.array([0, 40, 80, 95])
    ticks, labels = frame_ticks(offsets, max_ticks=10)
    assert labels[0] == "0" and labels.count("0") == 3  # each sequence counts from 0
    assert all(0 < t < 95 for t in ticks) and ticks == sorted(ticks)
    graph = _graph(["a", "b"], [("a", 5, "b", 7, 0.01)])
    graph.sequences[1]["frames"] = 40
    plot_similarity(np.random.default_rng(1).random((80, 80)).astype(np.float32), graph, tmp_path)
    (fig,) = figures
    shown = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert shown.count("0") == 2 and "20" in shown


def test_path_picture_has_a_segment_timeline_and_zooms_in_place(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from surfanim.graph.records import Segment
    from surfanim.synthesis import plots

    segments = [Segment("stand", 0, 19), Segment("wave", 5, 44), Segment("stand", 3, 22)]
    t = np.arange(80)
    centroids = np.stack([0.01 * np.sin(t / 5), 0.9 + 0 * t, 0.01 * np.cos(t / 7)], 1)  # sways 2 cm
    quality = {
        "velocity_jump": {
            "transitions": [
                {"output_frame": 19, "method": "nonlinear", "L_blend": 2},
                {"output_frame": 59, "method": "nonlinear", "L_blend": 2},
            ],
            "baseline_p95": None,
        }
    }
    kept = []
    real_close = plt.close
    plt.close = lambda fig=None: kept.append(fig)
    try:
        plots.plot_synthesis(centroids, segments, quality, np.zeros(80), tmp_path / "path.png")
    finally:
        plt.close = real_close
    (fig,) = kept
    trajectory, _, timeline = fig.axes
    assert len(timeline.patches) == 3  # one bar per segment, along the output frames
    assert [(p.get_x(), p.get_width()) for p in timeline.patches] == [(0, 20), (20, 40), (60, 20)]
    assert "wave 5-44" in [t.get_text() for t in timeline.texts]
    lo, hi = trajectory.get_xlim()
    assert hi - lo < 0.2 and "in place" in trajectory.get_title()  # not a dot in a metre-wide square
    plt.close(fig)


def test_doc_pictures_are_in_the_docs_and_small():
    from conftest import REPO

    for name in ("samba_graph", "samba_similarity", "samba_path", "robot_graph", "robot_similarity", "robot_path"):
        path = REPO / "docs" / "images" / f"{name}.png"
        assert path.stat().st_size < 300_000, name
    docs = (REPO / "docs" / "motion-graph.md").read_text() + (REPO / "docs" / "synthesis.md").read_text()
    for name in ("samba_graph", "samba_similarity", "robot_graph", "robot_similarity", "samba_path", "robot_path"):
        assert f"images/{name}.png" in docs, name


# -- 8. skeletal motion capture ----------------------------------------------------------------


def _assert_route(err, named):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(named) in lines[0] and "Traceback" not in err
    for words in ("skeletal motion", "mesh bound to it", "Blender", "glTF", "ingest that GLB", "docs/formats.md"):
        assert words in lines[0], words


def test_bvh_is_refused_with_the_route_to_a_mesh(tmp_path, capsys):
    bvh = tmp_path / "walk.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\n")
    code, out, err = run("ingest", bvh, "-o", tmp_path / "db", capsys=capsys)
    assert code == 2
    _assert_route(err, bvh)
    assert not (tmp_path / "db").exists()


def test_cmu_mocap_folder_is_refused_with_the_route(tmp_path, capsys):
    folder = shared("cmu_mocap_131")
    code, out, err = run("ingest", folder, "-o", tmp_path / "db", capsys=capsys)
    assert code == 2
    _assert_route(err, folder)
    assert not (tmp_path / "db").exists()


def test_render_json(box_store, tmp_path, capsys):
    out = tmp_path / "a.mp4"
    argv = ["render", box_store.path, "--sequence", "a", "-o", out, "--width", "64", "--height", "48", "--json", "-q"]
    code, stdout, err = run(*argv, capsys=capsys)
    assert code == 0, err
    report = json.loads(stdout)
    assert (report["sequence"], report["frames"], report["width"], report["output"]) == ("a", 30, 64, str(out))
    assert "a: 30 frames at 64x48" in err and out.stat().st_size > 0


@pytest.mark.parametrize("n", [7, 40, 3001])
def test_similarity_picture_downsample_is_the_block_mean(n, tmp_path):
    """The picture's block means, read in bands (numpy or zarr), against a brute-force mean of
    each f x f block, the last block padded by its edge."""
    import zarr

    from surfanim.graph.plots import downsample

    rng = np.random.default_rng(n)
    c = rng.random((n, n)).astype(np.float32)
    f = max(1, int(np.ceil(n / 1500)))
    m = -(-n // f)
    padded = np.pad(c, ((0, m * f - n), (0, m * f - n)), mode="edge")
    padded[n:] = padded[n - 1]  # rows are not padded: a short last band averages what it has
    want = np.array(
        [
            [
                c[r * f : (r + 1) * f, q * f : (q + 1) * f].mean()
                if q * f + f <= n
                else padded[r * f : min(n, (r + 1) * f), q * f : (q + 1) * f].mean()
                for q in range(m)
            ]
            for r in range(m)
        ]
    )
    z = zarr.open_array(str(tmp_path / "c.zarr"), mode="w", shape=c.shape, chunks=(256, 256), dtype="f4")
    z[:] = c
    for matrix in (c, z):
        img, got_f = downsample(matrix)
        assert got_f == f and img.shape == (m, m)
        np.testing.assert_allclose(img, want, rtol=1e-5)
