"""Parametric spaces, the 4D Parametric Motion Graph's run-time transitions and the controller,
against the studio's ground truth and brute-force references."""

import json

import numpy as np
import pytest

from surfanim.parametric.build import build_parametric_graph
from surfanim.parametric.controller import Controller, run_script
from surfanim.parametric.graph import _trellis
from surfanim.parametric.motion import find_cycle, headings, local_poses, root_motion


@pytest.fixture(scope="module")
def studio(parametric_studio):
    return parametric_studio


@pytest.fixture(scope="module")
def pgraph(parametric_graph):
    return parametric_graph


def truth(seq):
    return seq.metadata["ground_truth"]


@pytest.mark.parametrize("name", ["walk", "jog", "walk_turn_left"])
def test_cycle_and_heading_match_the_studio(studio, name):
    seq = studio[name]
    ground, heading = root_motion(seq.vertices, studio["stand"].vertices[0])
    period = find_cycle(local_poses(seq.vertices, ground, heading), seq.fps)
    assert abs(period - truth(seq)["cycle_frames"]) < 0.3
    rate = np.degrees(heading[-1] - heading[0]) / ((seq.n_frames - 1) / seq.fps)
    assert abs(rate - truth(seq)["turn_rate_deg_s"]) < 1.5


def test_heading_is_rotation_covariant(studio):
    from surfanim.data.geometry import rotation_y

    v = studio["walk"].vertices
    canon = studio["stand"].vertices[0]
    turned = (v.astype(np.float64) @ rotation_y(0.7).T).astype(np.float32)
    np.testing.assert_allclose(headings(turned, canon) - headings(v, canon), 0.7, atol=1e-4)


def test_source_parameters_match_ground_truth(studio, pgraph):
    graph, _ = pgraph
    checks = [
        ("locomotion", "speed", ["walk_slow", "walk", "jog"], "speed"),
        ("turn", "direction", ["walk_turn_right", "walk", "walk_turn_left"], "turn_rate_deg_s"),
        ("jump_length", "length", ["jump_short", "jump_long"], "jump_length"),
    ]
    for space, parameter, names, key in checks:
        sp = graph.spaces[space]
        want = np.array([truth(studio[n])[key] for n in names])
        got = np.array([sp.measure(u)[parameter] for u in range(sp.n)])
        span = want.max() - want.min()
        assert np.abs(got - want).max() <= 0.02 * span, (space, got, want)


def test_inverse_map_round_trip_and_clamping(pgraph):
    graph, _ = pgraph
    rng = np.random.default_rng(0)
    for name in ("locomotion", "turn", "jump_length"):
        sp = graph.spaces[name]
        lo, hi = sp.map.range
        for p in rng.uniform(lo, hi, 12):
            u, clamped = sp.map.inverse(p)
            assert not clamped
            assert abs(sp.measure(u)[sp.spec.parameter] - p) <= 0.02 * (hi - lo)
        u, clamped = sp.map.inverse(hi + 10)
        # Clamped to the weight with the largest sampled parameter.
        assert clamped and abs(u - sp.map.u[np.argmax(sp.map.p)]) < 1e-6


def test_dissimilarity_table_matches_direct_distances(pgraph):
    graph, _ = pgraph
    a, b = graph.spaces["locomotion"], graph.spaces["turn"]
    table = graph.links[("locomotion", "turn")]
    i, j, k, kk = 2, 0, 5, 11
    shape = np.sqrt(((a.poses[i, k] - b.poses[j, kk]) ** 2).sum(1).mean())
    motion = np.sqrt(((a.velocities[i, k] - b.velocities[j, kk]) ** 2).sum(1).mean())
    assert table[i, j, k, kk] == pytest.approx(shape + 5.0 * motion, rel=1e-4)
    np.testing.assert_allclose(graph.links[("turn", "locomotion")][j, i, kk, k], table[i, j, k, kk], rtol=1e-6)


def brute_force_transition(graph, src, k_s, u_s, dst, u_d, l_max, du, lam):
    """Every (forward, backward) trellis node pair, one at a time."""
    S, D = graph.spaces[src], graph.spaces[dst]
    table = graph.links[(src, dst)]
    best = np.inf
    rate_s = S.samples / S.duration(u_s)
    for a in range(l_max + 1):
        for jf in range(-a, a + 1):
            uf = float(np.clip(u_s + jf * du, 0, S.u_max))
            kf = int(np.rint(k_s + a * rate_s)) % S.samples
            wf, idf = S.corners(np.array([uf]))
            for kd in range(D.samples):
                for b in range(l_max + 1):
                    for jb in range(-b, b + 1):
                        ub = float(np.clip(u_d + jb * du, 0, D.u_max))
                        wb, idb = D.corners(np.array([ub]))
                        es = sum(
                            wf[0, x] * wb[0, y] * table[idf[0, x], idb[0, y], kf, kd]
                            for x in range(2)
                            for y in range(2)
                        )
                        best = min(best, es + lam * (a + b))
    return best


def test_transition_query_is_the_trellis_optimum(pgraph):
    graph, _ = pgraph
    for k_s, u_s, u_d in [(3.0, 0.4, 1.2), (17.5, 2.0, 0.5)]:
        tr = graph.transition("locomotion", k_s, u_s, "turn", u_d, l_max=3, du=0.2, lam=0.01)
        assert tr.cost == pytest.approx(
            brute_force_transition(graph, "locomotion", k_s, u_s, "turn", u_d, 3, 0.2, 0.01), rel=1e-6
        )
        assert tr.latency == len(tr.forward) - 1 + len(tr.backward) - 1
    a, j = _trellis(3)
    assert len(a) == 16 and (np.abs(j) <= a).all()


SCRIPT = [
    {"t": 0.5, "speed": 1.3},
    {"t": 3.0, "speed": 2.0},
    {"t": 5.5, "speed": 1.3, "direction": 25},
    {"t": 8.0, "direction": 0},
    {"t": 9.0, "jump": {"length": 0.8}},
    {"t": 11.5, "stop": True},
    {"t": 12.0, "fly": 1},
    {"t": 12.1, "speed": 9.0},
    {"t": 12.2, "stop": True},
]


def test_frame_sources_are_the_frames_each_run_frame_shows(pgraph, studio):
    # Per output frame: sources of the frame's space only, positive weights summing to 1, at
    # frames inside their sequences; with a speed change there are frames that blend two.
    from surfanim.parametric.script import frame_sources

    graph, roles = pgraph
    run = run_script(Controller(graph, roles), SCRIPT[:3], 7.0)
    per = frame_sources(graph, run["status"])
    assert len(per) == len(run["status"]) == len(run["vertices"])
    for st, srcs in zip(run["status"], per, strict=False):
        assert srcs and {s.sequence for s in srcs} <= set(graph.spaces[st.node].spec.sources)
        assert sum(s.weight for s in srcs) == pytest.approx(1.0)
        assert all(s.weight > 0 and 0 <= s.frame <= studio[s.sequence].n_frames - 1 for s in srcs)
    assert any(len(srcs) == 2 for srcs in per)


def test_scripted_run_follows_commands_smoothly(pgraph):
    graph, roles = pgraph
    c = Controller(graph, roles)
    run = run_script(c, SCRIPT, 14.0)
    again = run_script(Controller(graph, roles), SCRIPT, 14.0)
    np.testing.assert_array_equal(run["vertices"], again["vertices"])  # deterministic
    from surfanim.parametric.script import achieved_parameters

    ach = achieved_parameters(run["vertices"], 25.0)
    fr = lambda t: int(t * 25)  # noqa: E731
    assert abs(ach["speed"][fr(2.5)] - 1.3) < 0.1
    assert abs(ach["speed"][fr(5.0)] - 2.0) < 0.15
    assert ach["direction"][fr(7.5)] > 15  # turning left
    nodes = [s.node for s in run["status"]]
    assert "jump_length" in nodes[fr(9.0) : fr(11.5)]
    jump = slice(nodes.index("jump_length"), len(nodes) - nodes[::-1].index("jump_length"))
    assert ach["height"][jump].max() > 0.1
    assert nodes[-1] == "stand"
    texts = " ".join(m["message"] for m in c.messages)
    assert "unknown command 'fly'" in texts and "outside locomotion's range" in texts
    # No pops: around each switch of space the centroid's velocity changes no more than twice
    # as much per frame as it does within the motions themselves (their 99th percentile).
    cen = run["vertices"].mean(1)
    acc = np.linalg.norm(np.diff(cen, 2, axis=0), axis=1)
    switches = [f for f in range(1, len(nodes)) if nodes[f] != nodes[f - 1]]
    near = np.zeros(len(acc), bool)
    for f in switches:
        near[max(f - 4, 0) : f + 4] = True
    assert len(switches) >= 5
    assert acc[near].max() <= 2.0 * np.percentile(acc[~near], 99)


def test_bad_commands_keep_the_character_running(pgraph):
    graph, roles = pgraph
    c = Controller(graph, roles)
    for bad in [{"speed": "fast"}, {"jump": {"length": 1, "height": 1}}, {"jump": 3}, "walk", {}]:
        c.command(bad)
    assert len(c.messages) == 5
    mesh, status = c.tick(1.0)
    assert np.isfinite(mesh).all() and status.node == "stand"


def test_spaces_without_correspondence_are_refused(studio):
    from surfanim.data.sequence import MeshSequence
    from surfanim.errors import InputError

    other = MeshSequence("blob", studio["walk"].vertices[:, :1500], np.array([[0, 1, 2]], np.int32), fps=25.0)
    seqs = dict(studio, blob=other)
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "locomotion": {"sources": ["walk", "blob"], "parameter": "speed"}},
        "links": [["stand", "locomotion"]],
        "roles": {"idle": "stand", "locomotion": "locomotion"},
    }
    with pytest.raises(InputError, match="no correspondence|cannot be blended"):
        build_parametric_graph(seqs, layout)


def test_play_cli_writes_the_run_and_rejects_bad_scripts(studio, tmp_path, capsys):
    from surfanim.cli import main
    from surfanim.data.store import Store

    store = Store.create(tmp_path / "db")
    store.write_sequences([studio[n] for n in ["stand", "walk_slow", "walk", "jump_short", "jump_long"]])
    script = tmp_path / "run.json"
    script.write_text(
        json.dumps(
            {
                "seconds": 6,
                "commands": [
                    {"t": 0.5, "speed": 1.0},
                    {"t": 3, "jump": {"length": 0.7}},
                    {"t": 4.5, "stop": True},
                ],
            }
        )
    )
    out = tmp_path / "run"
    assert (
        main(
            [
                "play",
                str(store.path),
                "--script",
                str(script),
                "-o",
                str(out),
                "--width",
                "160",
                "--height",
                "120",
                "--quiet",
            ]
        )
        == 0
    )
    assert "transitions" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert {"play.glb", "animation.mp4", "parameters.png", "store", "report.json"} <= {p.name for p in out.iterdir()}
    assert report["frames"] == 150 and len(report["transitions"]) >= 3
    assert Store.open(out / "store").load_sequence("play").n_frames == 150
    assert main(["play", str(store.path), "--script", str(script), "-o", str(tmp_path / "never"), "--l-max", "0"]) == 2
    assert "--l-max must be at least 1" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    for text, message in [
        ("{", "cannot read the script"),
        ('{"commands": [{"t": -1}]}', "times are seconds"),
        ('{"commands": 3}', "expected"),
        # A command the graph does not take is refused whole, before the run (issue 24): the
        # controller's message-and-carry-on is for the live viewer.
        ('{"commands": [{"t": 5, "moonwalk": true}]}', "command 0: unknown key 'moonwalk'"),
    ]:
        bad.write_text(text)
        target = tmp_path / "never"
        assert main(["play", str(store.path), "--script", str(bad), "-o", str(target)]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1
        assert not target.exists()


def test_spaces_are_cached_in_the_store(parametric_studio, tmp_path, monkeypatch):
    import surfanim.parametric.build as build_module
    from surfanim import MeshSequence
    from surfanim.data.store import Store
    from surfanim.studio.layout import default_layout

    store = Store.create(tmp_path / "db")
    store.write_sequences([parametric_studio[n] for n in ["stand", "walk_slow", "walk"]])
    seqs = {n: store.load_sequence(n) for n in store.sequence_names}
    layout = default_layout(seqs)
    fresh, _ = build_parametric_graph(seqs, layout, store=store)
    assert "parametric-locomotion" in store.manifest["derived"]

    def no_build(*args, **kwargs):
        raise AssertionError("a cached space was built again")

    monkeypatch.setattr(build_module, "build_space", no_build)
    again, _ = build_parametric_graph(seqs, layout, store=Store.open(store.path))
    a, b = fresh.spaces["locomotion"], again.spaces["locomotion"]
    for k in ("poses", "steps", "heights", "frames", "mids", "velocities", "source_frames"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    np.testing.assert_array_equal(a.map.p, b.map.p)
    # A changed source is a different input: the space is built anew.
    store.write_sequences([parametric_studio["jog"]])  # not a source: still cached
    build_parametric_graph(seqs, layout, store=Store.open(store.path))
    walk = parametric_studio["walk"]
    reversed_walk = MeshSequence("walk", walk.vertices[::-1].copy(), walk.faces, fps=walk.fps)
    changed = dict(seqs, walk=reversed_walk)
    store.write_sequences([changed["walk"]], replace=True)
    with pytest.raises(AssertionError, match="built again"):
        build_parametric_graph(changed, layout, store=Store.open(store.path))


def test_source_frames_show_the_sampled_poses(parametric_studio, pgraph):
    # Every sample's pose is its source's frame at the recorded (fractional) index, root removed.
    from surfanim.parametric.motion import interp_frames, local_poses, root_motion

    graph, _ = pgraph
    sp = graph.spaces["locomotion"]
    canonical = parametric_studio["stand"].vertices[0]
    for i, name in enumerate(sp.spec.sources):
        seq = parametric_studio[name]
        for k in (0, sp.samples // 2):
            f = sp.source_frames[i, k]  # (2 frames off fails this: checked)
            v = interp_frames(seq.vertices.astype(np.float64), np.array([f]))
            g, h = root_motion(v, canonical)
            err = np.linalg.norm(local_poses(v, g, h)[0] - sp.poses[i, k], axis=1)
            # Equal up to interpolating twice between frames (the pose moves ~cm per frame).
            assert err.mean() < 4e-3 and err.max() < 0.015


def test_clips_of_exactly_one_cycle_are_found(studio):
    """One-cycle clips (game and mocap loops) hold no lag that repeats inside them: the period
    is the clip, recognised by its last frame leading back to the first (issue 14.3)."""
    walk = studio["walk"]
    canon = studio["stand"].vertices[0]
    one = walk.vertices[26:53]  # one gait cycle (26.04 frames) past the start: its last frame repeats its first
    ground, heading = root_motion(one, canon)
    assert find_cycle(local_poses(one, ground, heading), walk.fps) == 26.0
    # A multi-cycle clip keeps its measured period (the test above), not the clip's length.


def test_robot_expressive_loops_are_one_cycle():
    from conftest import shared
    from surfanim.io.ingest import read_source

    clips = {s.name: s for s in read_source(shared("robot_expressive", "RobotExpressive.glb"), scale=0.38, fps=25)}
    canon = clips["Idle"].vertices[0]
    for name, period in (("Walking", 24.0), ("Running", 24.0)):  # 25 frames baked with both ends
        seq = clips[name]
        ground, heading = root_motion(seq.vertices, canon)
        assert find_cycle(local_poses(seq.vertices, ground, heading), seq.fps) == period, name  # was 12 and 12.5
