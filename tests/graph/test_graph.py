"""Transitions and the Surface Motion Graph: brute force, ground truth, caching, dask."""

import json

import numpy as np
import pytest

from conftest import shared
from surfanim import Database, MeshSequence
from surfanim.cli import main
from surfanim.data.store import Store, save_database
from surfanim.graph.build import build_graph
from surfanim.graph.transitions import TransitionParams, distortion, find_transitions, window_costs


@pytest.mark.parametrize("normalise", ["mean", "sum"])
def test_window_costs_match_definition(normalise):
    rng = np.random.default_rng(4)
    c = rng.random((40, 33))
    p = TransitionParams(L_min=2, L_max=6, normalise=normalise, tolerance=0.0)
    best, best_l = window_costs(c, p)
    for m in range(40):
        for n in range(33):
            options = [
                (distortion(c, m, n, L, normalise=normalise), L)
                for L in range(2, 7)
                if m - L >= 0 and n - L >= 0 and m + L < 40 and n + L < 33
            ]
            if not options:
                assert np.isinf(best[m, n])
                continue
            d, L = min(options)
            assert best[m, n] == pytest.approx(d, abs=1e-5)
            assert best_l[m, n] == L


def test_tolerance_prefers_the_longest_nearly_equal_window():
    c = np.ones((60, 60))
    for k in range(-8, 9):  # a valley along the diagonal through (30, 30), flat for 8 frames
        c[30 + k, 30 + k] = 0.1
    best, best_l = window_costs(c, TransitionParams(L_min=2, L_max=12, tolerance=0.15))
    # alpha'(+-L) = 0, so L = 9 weighs exactly the 17 valley frames: as long as the valley.
    assert best_l[30, 30] == 9
    strict, strict_l = window_costs(c, TransitionParams(L_min=2, L_max=12, tolerance=0.0))
    assert strict[30, 30] == pytest.approx(0.1) and best[30, 30] == pytest.approx(0.1)
    assert strict_l[30, 30] < best_l[30, 30]  # without tolerance any equal window may win


def test_transitions_are_distinct_sorted_local_minima():
    rng = np.random.default_rng(0)
    n = 90
    dist = rng.random((2 * n, 2 * n)).astype(np.float32)
    dist = (dist + dist.T) / 2
    params = TransitionParams(L_min=2, L_max=5, top=6, min_gap=10)
    # Not cyclic: the end-to-start loops (wrap_loop) are another rule, tested on their own.
    acyclic = {"a": False, "b": False}
    trans = find_transitions(
        dist, np.zeros_like(dist, np.int16), np.array([0, n, 2 * n]), ["a", "b"], params, 40, cyclic=acyclic
    )
    for src in "ab":
        for dst in "ab":
            picked = [t for t in trans if t.source == src and t.target == dst]
            assert len(picked) == 6
            costs = [t.cost for t in picked]
            assert costs == sorted(costs)
            block = dist[(src == "b") * n : (src == "b") * n + n, (dst == "b") * n : (dst == "b") * n + n]
            full, lens = window_costs(block, params)
            if src == dst:
                mm, nn = np.indices(full.shape)
                full[np.abs(mm - nn) < 10] = np.inf
            assert costs[0] == pytest.approx(float(full.min()), abs=1e-6)  # the best is the global minimum
            for t in picked:
                assert t.cost == pytest.approx(float(full[t.m, t.n]), abs=1e-6) and t.L == lens[t.m, t.n]
                if src == dst:
                    assert abs(t.m - t.n) >= 10
            for x in range(6):
                for y in range(x + 1, 6):
                    a, b = picked[x], picked[y]
                    assert max(abs(a.m - b.m), abs(a.n - b.n)) > params.nms_radius


def graph_of(db, tmp_path, **kw):
    store = save_database(db, tmp_path / "db")
    return build_graph(store, scheduler="local", **kw), store


def test_a_sequence_followed_by_its_copy_finds_the_splice(studio_db, tmp_path):
    walk = studio_db["walk"]
    part = walk.vertices[:45]
    twice = MeshSequence("twice", np.concatenate([part, part]), walk.faces)
    (graph, _, _), _ = graph_of(Database([twice]), tmp_path)
    best = min(graph.edges("twice", "twice"), key=lambda t: t.cost)
    assert abs(best.n - best.m) == 45
    assert best.cost < 1e-6


def test_walk_loops_over_one_cycle(studio_db, tmp_path):
    db = Database([studio_db["walk"], studio_db["jog"], studio_db["stand"]])
    (graph, _, _), _ = graph_of(db, tmp_path)
    frames = {s["name"]: s["frames"] for s in graph.sequences}
    for name in ("walk", "jog"):
        cycle = studio_db[name].metadata["ground_truth"]["cycle_frames"]
        inner = [t for t in graph.edges(name, name) if t.m < frames[name] - 1]
        best = min(inner, key=lambda t: t.cost)
        span = abs(best.n - best.m)
        assert min(abs(span - k * cycle) for k in (1, 2, 3)) <= 1.0, (name, span, cycle)
        # Where the clip ends about where a cycle does, its end-to-start loop spans whole cycles.
        for t in graph.edges(name, name):
            if t.m == frames[name] - 1:
                assert t.n <= 0 and abs((t.m - t.n) / cycle - round((t.m - t.n) / cycle)) * cycle <= 1.0
    # walk and jog connect both ways; every window that does not wrap around fits its sequences
    assert graph.edges("walk", "jog") and graph.edges("jog", "walk")
    for t in graph.transitions:
        if t.m < frames[t.source] - 1:
            assert t.L <= t.m < frames[t.source] - t.L
            assert t.L <= t.n < frames[t.target] - t.L


def test_turning_walk_transitions_carry_the_heading(studio_db, tmp_path):
    db = Database([studio_db["walk"], studio_db["walk_turn_left"]])
    (graph, sim, _), _ = graph_of(db, tmp_path)
    fps = studio_db["walk"].fps
    rate = np.radians(studio_db["walk_turn_left"].metadata["ground_truth"]["turn_rate_deg_s"])
    for t in graph.edges("walk_turn_left", "walk"):
        # Frame m of the turning walk faces rate * m / fps; the straight walk faces +z.
        expected = (rate * t.m / fps + np.pi) % (2 * np.pi) - np.pi
        assert abs((t.angle - expected + np.pi) % (2 * np.pi) - np.pi) < np.radians(12)


def test_stages_are_cached_and_invalidated_exactly(studio_db, tmp_path):
    db = Database([studio_db["walk"], studio_db["stand"]])
    (graph, _, stages), store = graph_of(db, tmp_path)
    assert [s.cached for s in stages] == [False, False, False]
    again = build_graph(Store.open(store.path), scheduler="local")
    assert [s.cached for s in again[2]] == [True, True, True]
    assert again[0].transitions == graph.transitions
    _, _, st = build_graph(store, scheduler="local", transitions=TransitionParams(L_max=6))
    assert [s.cached for s in st] == [True, True, False]
    store.write_sequences([studio_db["jog"]])
    _, _, st = build_graph(store, scheduler="local", transitions=TransitionParams(L_max=6))
    assert [s.cached for s in st] == [False, False, False]


def test_dask_cluster_gives_identical_results(studio_db, tmp_path):
    from distributed import LocalCluster

    db = Database([studio_db["walk"], studio_db["hit"], studio_db["stand"]])
    store = save_database(db, tmp_path / "db")
    _, local, _ = build_graph(store, scheduler="local", block=96)
    local_dist, local_shift = local["dist"][...], local["shift"][...]
    threads_store = save_database(db, tmp_path / "db2")
    _, threads, _ = build_graph(threads_store, scheduler="threads", block=96)
    # The same block kernel on the same inputs; BLAS may order its sums differently when two
    # products run at once, so the last float32 bits can differ (sqrt amplifies them near 0).
    np.testing.assert_allclose(threads["dist"][...], local_dist, rtol=1e-4, atol=1e-6)
    assert (threads["shift"][...] == local_shift).mean() > 0.999
    cluster_store = save_database(db, tmp_path / "db3")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        _, dist_group, _ = build_graph(cluster_store, scheduler=cluster.scheduler_address, block=96)
        np.testing.assert_allclose(dist_group["dist"][...], local_dist, rtol=1e-4, atol=1e-6)
        assert (dist_group["shift"][...] == local_shift).mean() > 0.999


def test_graph_cli_json_and_pictures(studio_db, tmp_path, capsys):
    db = Database([studio_db["walk"], studio_db["jog"], studio_db["jump_long"]])
    save_database(db, tmp_path / "db")
    assert (
        main(["graph", str(tmp_path / "db"), "--json", "--plot", str(tmp_path / "pics"), "--scheduler", "local"]) == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert [s["name"] for s in doc["sequences"]] == ["walk", "jog", "jump_long"]
    assert doc["transitions"]
    for t in doc["transitions"]:
        assert set(t) >= {"from", "m", "to", "n", "L", "cost", "angle"}
        assert isinstance(t["m"], int) and isinstance(t["cost"], float)
    for name in ("similarity.png", "similarity.svg", "graph.png", "graph.svg", "graph.json"):
        assert (tmp_path / "pics" / name).stat().st_size > 1000
    assert (
        main(
            [
                "similarity",
                str(tmp_path / "db"),
                "-o",
                str(tmp_path / "C.npy"),
                "--angles",
                str(tmp_path / "A.npy"),
                "--scheduler",
                "local",
            ]
        )
        == 0
    )
    c = np.load(tmp_path / "C.npy")
    assert c.shape == (db.n_frames, db.n_frames) and np.array_equal(c, c.T)


def test_graph_cli_bad_input(tmp_path, capsys):
    Store.create(tmp_path / "empty")
    assert main(["graph", str(tmp_path / "empty")]) == 2
    assert "no sequences" in capsys.readouterr().err
    assert main(["graph", str(tmp_path / "empty"), "--L-min", "8", "--L-max", "3"]) == 2
    assert "--L-min" in capsys.readouterr().err
    assert main(["graph", str(tmp_path / "nowhere")]) == 2
    assert "no such database" in capsys.readouterr().err


def test_robot_expressive_graph(tmp_path):
    from surfanim.io.ingest import read_source

    seqs = read_source(shared("robot_expressive", "RobotExpressive.glb"), scale=0.38)
    keep = [s for s in seqs if s.name in ("Idle", "Walking", "Running", "Standing", "Jump")]
    (graph, _, _), _ = graph_of(Database(keep), tmp_path)
    walk_run = min(t.cost for t in graph.edges("Walking", "Running"))
    walk_jump = min(t.cost for t in graph.edges("Walking", "Jump"))
    assert walk_run < walk_jump  # a person would agree: walking is closer to running than to jumping
    assert graph.edges("Idle", "Idle")


def test_graph_and_blend_argument_checks(studio_db, tmp_path, capsys):
    save_database(Database([studio_db["walk"], studio_db["jog"]]), tmp_path / "db")
    assert main(["graph", str(tmp_path / "db"), "--min-gap", "0"]) == 2
    assert "--min-gap" in capsys.readouterr().err
    assert (
        main(
            ["blend", str(tmp_path / "db"), "--sequences", "walk,jog", "--weights", "nan,1", "-o", str(tmp_path / "o")]
        )
        == 2
    )
    assert "--weights" in capsys.readouterr().err
    # A blend added to a database may not silently replace a captured sequence.
    assert (
        main(
            [
                "blend",
                str(tmp_path / "db"),
                "--sequences",
                "walk,jog",
                "--weights",
                "1,1",
                "-o",
                str(tmp_path / "o"),
                "--name",
                "walk",
                "--into",
                str(tmp_path / "db"),
                "--no-video",
            ]
        )
        == 2
    )
    assert "already a sequence" in capsys.readouterr().err
    assert Store.open(tmp_path / "db").load_sequence("walk").n_frames == studio_db["walk"].n_frames


def test_similarity_with_a_lost_chunk_is_recomputed_not_served_as_zeros(tmp_path, capsys):
    from conftest import box_mesh
    from surfanim.cli import main
    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    v, f = box_mesh()
    frames = np.stack([v * (1 + 0.05 * i) for i in range(40)]).astype(np.float32)
    store = save_database(Database([MeshSequence("a", frames, f)]), tmp_path / "db")
    assert main(["similarity", str(store.path), "-o", str(tmp_path / "clean.npy"), "-q"]) == 0
    group = store.path / Store.open(store.path).manifest["derived"]["similarity"]["path"]
    chunk = next(p for p in sorted((group / "dist").rglob("*")) if p.is_file() and p.name != "zarr.json")
    chunk.unlink()
    capsys.readouterr()
    assert main(["similarity", str(store.path), "-o", str(tmp_path / "again.npy"), "-q"]) == 0
    assert "damaged" in capsys.readouterr().err
    np.testing.assert_array_equal(np.load(tmp_path / "again.npy"), np.load(tmp_path / "clean.npy"))
