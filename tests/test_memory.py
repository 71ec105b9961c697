"""Memory budgets: a command that would outgrow the machine is refused at once, in one line
with the figure and the option that lowers it, and writes nothing."""

import time

import numpy as np
import pytest

from conftest import box_mesh
from surfanim.cli import main
from surfanim.data.store import Store
from surfanim.errors import InputError, MemoryLimitError
from surfanim.memory import available_memory, check_memory, format_bytes


def test_the_budget_follows_the_machine_and_the_environment(monkeypatch):
    monkeypatch.delenv("SURFANIM_MEMORY_LIMIT", raising=False)
    machine = available_memory()
    assert machine > 1 << 20
    for text, expect in [("300M", 300 << 20), ("2G", 2 << 30), ("1.5GiB", int(1.5 * (1 << 30))), ("4096", 4096)]:
        monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", text)
        assert available_memory() == min(machine, expect)
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "lots")
    with pytest.raises(MemoryLimitError, match="not a size"):
        available_memory()
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "100M")
    check_memory(50 << 20, "a small thing", "nothing")
    with pytest.raises(MemoryLimitError, match=r"a big thing needs about 1\.0 GB .* 100\.0 MB .*: lower --x"):
        check_memory(1 << 30, "a big thing", "lower --x")
    assert format_bytes(1536) == "1.5 KB" and format_bytes(12) == "12 B"


@pytest.fixture
def small_db(tmp_path):
    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    v, f = box_mesh()
    walk = np.stack([v + [0.05 * i, 0, 0] for i in range(40)]).astype(np.float32)
    return save_database(
        Database([MeshSequence("walk", walk, f), MeshSequence("jog", walk * 1.01, f)]), tmp_path / "db"
    )


@pytest.mark.parametrize("solver", ["label", "milp"])
def test_a_synthesis_too_long_for_memory_is_refused_before_the_search(small_db, tmp_path, capsys, solver):
    out = tmp_path / "out"
    t = time.perf_counter()
    code = main(
        ["synthesize", str(small_db.path), "--key", "walk:0", "--frames", "3000000", "--key", "jog:10"]
        + ["--solver", solver, "--no-video", "-o", str(out)]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and time.perf_counter() - t < 20
    # One connectivity: the frames stream to disk, so the disk is what it lacks (the GLB's
    # morph weights grow with frames squared).
    assert err[-1].startswith("surfanim synthesize: error: synthesizing 3000000 frames of 8 vertices needs about")
    assert err[-1].endswith("lower --frames") and " TB of disk in " in err[-1]
    assert not out.exists()


def test_the_label_search_refuses_tables_it_cannot_hold(monkeypatch):
    from surfanim.graph.path import optimal_path
    from surfanim.graph.records import Transition

    frames = {"a": 40, "b": 40}
    steps = {s: np.full(40, 0.05) for s in frames}
    trans = [
        Transition("a", 20, "b", 5, L=2, cost=0.1, angle=0.0),
        Transition("b", 30, "a", 3, L=2, cost=0.1, angle=0.0),
    ]
    found = optimal_path(frames, steps, trans, ("a", 0), ("b", 39), time=200)  # fits
    assert found.frames >= 40
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "20M")  # below the label store's minimum
    with pytest.raises(MemoryLimitError, match="the path search over .* frames needs about .*lower --frames"):
        optimal_path(frames, steps, trans, ("a", 0), ("b", 39), time=200)


def test_play_export_and_blend_check_memory_first(small_db, tmp_path, capsys, monkeypatch):
    import json

    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "1K")
    script = tmp_path / "run.json"
    script.write_text(json.dumps({"seconds": 60, "commands": [{"t": 1, "speed": 1.0}]}))
    runs = [
        (
            ["play", small_db.path, "--script", script, "--no-video", "-o", tmp_path / "p"],
            'shorten the script ("seconds")',
        ),
        (
            ["export", small_db.path, "--sequence", "walk", "-o", tmp_path / "w.usdc"],
            "a GLB or a folder of OBJ/PLY frames (-o FOLDER)",
        ),
        (
            ["blend", small_db.path, "--sequences", "walk,jog", "--weights", "1,1", "--no-video", "-o", tmp_path / "b"],
            "blend shorter sequences",
        ),
    ]
    for args, hint in runs:
        code = main([str(a) for a in args])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and "of memory" in err[-1] and err[-1].endswith(hint), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db", "run.json"]


@pytest.mark.slow
def test_synthesis_memory_does_not_grow_with_the_output_length(studio_db, tmp_path, monkeypatch):
    """One connectivity: the frames stream to disk (store, GLB), so six times the frames take
    about the same memory. Measured with tracemalloc (numpy's allocations included)."""
    import tracemalloc

    import surfanim.outputs
    from surfanim.app import SynthesisRequest, run_synthesis
    from surfanim.data.store import save_database
    from surfanim.synthesis.plan import Interval

    def synthesize(frames, out):
        request = SynthesisRequest(keys, (Interval(frames=frames),), out, video=False)
        return run_synthesis(store, request, log=lambda _: None)

    monkeypatch.setattr(surfanim.outputs, "USD_MAX_STREAMED", 0)  # USD holds its samples in memory
    store = save_database(studio_db, tmp_path / "db")
    keys = [("stand", 0), ("walk", 20)]
    synthesize(100, tmp_path / "warm")  # the graph
    peaks = {}
    for frames in (400, 2400):
        tracemalloc.start()
        result = synthesize(frames, tmp_path / f"f{frames}")
        peaks[frames] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert result.plan.frames == frames and "synthesis.usdc" not in result.files
        assert not (tmp_path / f"f{frames}" / "synthesis.usdc").exists()
        assert not (tmp_path / f"f{frames}" / ".frames.zarr").exists()  # the scratch frames are gone
    output_growth = 2000 * studio_db["walk"].n_vertices * 12  # bytes of the extra frames
    assert peaks[2400] - peaks[400] < 0.15 * output_growth, (peaks, output_growth)
    back = Store.open(tmp_path / "f2400" / "store").load_sequence("synthesis")
    assert back.n_frames == 2400 and isinstance(back.vertices, np.ndarray)


@pytest.mark.parametrize("theta", ["3000", "100000"])
def test_histogram_parameters_too_big_for_memory_are_refused_before_any_histogram(small_db, capsys, monkeypatch, theta):
    """Before: ``--theta 3000`` under a 4G limit grew to 6.3 GB and ended in a MemoryError
    traceback, ``--theta 100000`` a traceback at once."""
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "4M")  # 80 frames: 4M plays the part of 4G
    t = time.perf_counter()
    code = main(["graph", str(small_db.path), "--theta", theta])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and time.perf_counter() - t < 20
    assert len(err) == 1 and f"shape histograms of 80 frames at 5x{theta}x40 bins needs about" in err[0], err
    assert err[0].endswith("lower --theta, --phi, --shells or --sub")
    assert Store.open(small_db.path).describe()["derived"] == []  # nothing computed or stored


def test_the_histogram_estimate_covers_what_the_histograms_take(small_db, monkeypatch):
    """The estimate is not a guess: at the default bins it is at least the stored array."""
    from surfanim.graph.build import check_histogram_memory
    from surfanim.shape.histogram import HistogramParams

    params = HistogramParams()
    stored = 80 * params.bins * params.sub * 4  # float32
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", str(int(stored / 0.8) - 1))
    with pytest.raises(MemoryLimitError):
        check_histogram_memory(80, params, 1024, None)
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "1G")
    check_histogram_memory(80, params, 1024, None)


def test_a_synthesis_whose_glb_would_pass_4_gib_is_refused_before_the_search(small_db, tmp_path, capsys):
    """Before: a 30,000-frame synthesis's GLB failed with ``struct.error`` after 94 s. Its
    morph weights alone are 30,000 x 30,001 float32 (3.4 GiB) beside the positions."""
    from surfanim.io.glb import GLB_LIMIT, check_glb_size

    out = tmp_path / "out"
    t = time.perf_counter()
    code = main(
        ["synthesize", str(small_db.path), "--key", "walk:0", "--frames", "33000", "--key", "jog:10"]
        + ["--no-video", "-o", str(out)]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and time.perf_counter() - t < 20
    assert "its GLB would take at least" in err[-1] and "4 GiB" in err[-1] and err[-1].endswith("lower --frames")
    assert not out.exists()
    # The bound is a lower bound of the real file: a small GLB is larger than its figure.
    from surfanim.data.sequence import MeshSequence
    from surfanim.io.glb import glb_bytes

    v, f = box_mesh()
    seq = MeshSequence("box", np.stack([v * (1 + 0.01 * i) for i in range(50)]).astype(np.float32), f)
    assert len(glb_bytes(seq)) >= 9.0 * 50 * 8 + 4.0 * 50 * 51
    check_glb_size(20_000, 8, "x", "y")  # 1.6 GB of weights, under the limit: no refusal
    with pytest.raises(InputError, match="4 GiB"):
        check_glb_size(int(GLB_LIMIT**0.5), 8, "x", "y")


def test_a_space_that_does_not_fit_is_refused_before_its_arrays(parametric_studio, monkeypatch):
    """Issue 25.3: each space of a spaces file is estimated before its poses and blends are
    made (a 1 MB file of many spaces grew 4 GB a minute); the estimate names the space."""
    from surfanim.errors import MemoryLimitError
    from surfanim.parametric.build import build_parametric_graph

    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            "locomotion": {"sources": ["walk_slow", "walk", "jog"], "parameter": "speed"},
        },
        "links": [["stand", "locomotion"]],
    }
    # Each space is a few MB (stand: 100 samples of 1,990 vertices): 1 MB refuses the first.
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "1M")
    with pytest.raises(
        MemoryLimitError, match=r"space '(stand|locomotion)' \(\d motions x \d+ samples of 1990 vertices"
    ):
        build_parametric_graph(parametric_studio, layout, log=None)
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "2G")
    graph, _ = build_parametric_graph(parametric_studio, layout, log=None)
    assert set(graph.spaces) == {"stand", "locomotion"}


def _sheet(n: int, bend: float) -> tuple[np.ndarray, np.ndarray]:
    """An n x n grid bent by ``bend``: (n^2, 3) vertices, 2 (n - 1)^2 faces."""
    u, w = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    v = np.stack([u, bend * np.sin(3 * u) * w, w], -1).reshape(-1, 3).astype(np.float32)
    i = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None]).reshape(-1)
    f = np.concatenate([np.stack([i, i + n, i + 1], 1), np.stack([i + 1, i + n, i + n + 1], 1)])
    return v, f.astype(np.int32)


def _glb_bake(path, monkeypatch) -> list[tuple[int, str, int]]:
    """Read a glTF as ingest does; per memory check (the frames' least, then the bake's),
    its estimate, its advice, and what the read really allocated from that check to the next
    beyond what it held at the check (tracemalloc's peak less its current then)."""
    import tracemalloc

    import surfanim.io.gltf as gltf
    from surfanim.io.ingest import read_source

    checks = []

    def record(need, what, lower):
        if checks:
            checks[-1][2] = tracemalloc.get_traced_memory()[1] - checks[-1][2]
        checks.append([need, lower, tracemalloc.get_traced_memory()[0]])
        tracemalloc.reset_peak()

    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    try:
        with monkeypatch.context() as patch:
            patch.setattr(gltf, "check_memory", record)
            read_source(path)
        checks[-1][2] = tracemalloc.get_traced_memory()[1] - checks[-1][2]
    finally:
        if started:
            tracemalloc.stop()
    return [tuple(c) for c in checks]


def test_the_glb_bake_estimate_follows_the_layout(tmp_path, monkeypatch, capsys):
    """A 3D-video GLB (a node per frame, shown in turn) holds one frame's mesh per frame, not
    every node's: the estimate was frames x all nodes' vertices (this 300-frame video of ~2,100
    vertices a frame: 6.1 GB for a read that adds 29 MB), and advised a lower --fps."""
    from surfanim.data.sequence import MeshSequence
    from surfanim.io.export import export_sequence

    frames = [_sheet(44 + i % 5, 0.1 + 0.001 * i) for i in range(300)]
    video = MeshSequence.from_frames("video", [v for v, _ in frames], [f for _, f in frames])
    path = tmp_path / "video.glb"
    export_sequence(video, path)
    (least, _, _), (need, lower, added) = _glb_bake(path, monkeypatch)
    assert added <= need <= 3 * added, (need, added)  # measured: 1.13x
    assert "split the video into shorter files" in lower and "--fps" not in lower
    total_vertices = int(video.vertex_counts.sum())
    old = 2.0 * 12 * 300 * total_vertices + 64 * 48.0 * total_vertices  # the estimate before
    limit = int(2.5 * need)  # 2x the estimate fits the 80% budget; the old estimate did not
    assert old > 0.8 * limit
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", str(limit))
    assert main(["ingest", str(path), "-o", str(tmp_path / "db"), "-q"]) == 0
    # Between the frames' least (checked first) and the bake's estimate: refused, in its words.
    assert least < need
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", str(int((least + need) / 2 / 0.8)))
    assert main(["ingest", str(path), "-o", str(tmp_path / "db2"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "(300 frames, each its own mesh: " in err and err.endswith("split the video into shorter files")
    # Below even the frames' least (what a damaged key time's billions of frames meet first,
    # before anything is sampled): the frame count and its duration, and a lower --fps.
    monkeypatch.setenv("SURFANIM_MEMORY_LIMIT", "1M")
    assert main(["ingest", str(path), "-o", str(tmp_path / "db3"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "(300 frames over 12 s at 25 fps)" in err and err.endswith("give a lower --fps")


@pytest.mark.parametrize("source", ["robot_expressive/RobotExpressive.glb", "fox/Fox.glb"])
def test_the_glb_bake_estimate_covers_a_skinned_character(source, monkeypatch):
    """One mesh posed in every frame (skinned, rigid parts and morph targets): the estimate
    is at least what the read adds, and within 3x of it (measured: 1.14x and 1.18x; the
    estimate before, 64 x 48 bytes a vertex for a chunk of posing, was 8.5 MB for Fox's
    43 MB: skinning gathers a 4x4 matrix per vertex and frame)."""
    from conftest import shared

    *_, (need, lower, added) = _glb_bake(shared(*source.split("/")), monkeypatch)
    assert added <= need <= 3 * added, (need, added)
    assert lower == "give a lower --fps"
