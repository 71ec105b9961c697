"""Loops stay on their heading (issue 24.3): an in-place one-cycle clip looped end to start
keeps facing where it faced, at most 0.5 degree of drift per cycle.

The heading of the output at each cycle is measured exactly: the middle frame of every cycle
(outside the blend windows) is the clip's middle frame moved rigidly, so the fit of one onto
the other is exact whatever the weights. Clips whose last frame repeats the first (as
RobotExpressive's and the Fox's are baked) loop onto a pose they already hold; the same clips
without that last frame (one step before the first, as many loops are baked) are moved on by
the cycle's own turn. Measured before the fix (a fit of frame 0 onto the last frame
extrapolated one step, on the whole body): 1.6 and 1.2 degrees per cycle on RobotExpressive's
Running and Walking.
"""

import numpy as np
import pytest

from conftest import shared
from surfanim.blend.align import align_rigid_y
from surfanim.data.sequence import MeshSequence
from surfanim.graph.records import Segment, Transition
from surfanim.io.ingest import read_gltf
from surfanim.synthesis.concat import concatenate

CYCLES = 10
#: The goal of issue 24.3, degrees per cycle.
DRIFT_DEG = 0.5


def _loop_headings(clip: MeshSequence, cut: bool) -> np.ndarray:
    """The heading of every cycle of ``CYCLES`` end-to-start loops of ``clip``, degrees
    (``cut``: its last frame is one step before its first, else it repeats the first)."""
    F = clip.n_frames
    P = F if cut else F - 1
    start = 0 if cut else 1
    plan = type("Plan", (), {})()
    plan.segments = [Segment(clip.name, 0, F - 1)] + [Segment(clip.name, start, F - 1)] * (CYCLES - 1)
    plan.transitions = [Transition(clip.name, F - 1, clip.name, F - 1 - P, L=6, cost=0.0, angle=0.0)] * (CYCLES - 1)
    out, details = concatenate(plan, {clip.name: clip})
    assert out.n_frames == CYCLES * P + (0 if cut else 1)
    mid = P // 2
    v = np.asarray(out.vertices, np.float64)
    src = np.asarray(clip.vertices[mid], np.float64)
    return np.degrees([align_rigid_y(src, v[k * P + mid])[0] for k in range(CYCLES)])


def _clips(parts, names, scale):
    seqs = {s.name: s for s in read_gltf(shared(*parts), name=None, fps=25.0, up="y", scale=scale)}
    for n in names:
        seq = seqs[n]
        yield seq, False
        yield MeshSequence(n + "Cut", np.asarray(seq.vertices)[:-1], seq.faces, fps=seq.fps), True


@pytest.mark.parametrize(
    ("parts", "names", "scale"),
    [
        (("robot_expressive", "RobotExpressive.glb"), ("Running", "Walking"), 0.38),
        (("fox", "Fox.glb"), ("Run", "Walk"), 0.01),
    ],
)
def test_in_place_loops_keep_their_heading(parts, names, scale):
    for clip, cut in _clips(parts, names, scale):
        h = _loop_headings(clip, cut)
        per_cycle = np.abs(np.diff(h))
        assert per_cycle.max() <= DRIFT_DEG, (clip.name, np.round(h, 2))


def test_measured_turn_rates_are_the_roots(parametric_studio):
    """``spaces`` measures a clip's turn over whole cycles of its trunk's heading: within
    1 deg/s of the studio's exact rates (before: the heading from first to last frame, which
    swings with the gait: -4.1 deg/s on the studio's run), and of 0 on the in-place cycles of
    RobotExpressive and the Fox with and without their closing frame (their last frame repeats
    the first exactly: they do not turn)."""
    from surfanim.parametric.suggest import measure_sequence
    from surfanim.studio import build_studio

    studio = {**parametric_studio, **{s.name: s for s in build_studio(n_vertices=2000, motions=["run"])}}
    for name, seq in studio.items():
        truth = seq.metadata["ground_truth"].get("turn_rate_deg_s")
        if truth is None:  # not locomotion
            continue
        assert measure_sequence(seq)["turn_deg_s"] == pytest.approx(truth, abs=1.0), name
    for parts, names, scale in [
        (("robot_expressive", "RobotExpressive.glb"), ("Running", "Walking"), 0.38),
        (("fox", "Fox.glb"), ("Run", "Walk"), 0.01),
    ]:
        for clip, _ in _clips(parts, names, scale):
            assert abs(measure_sequence(clip)["turn_deg_s"]) <= 1.0, clip.name


def _skip_headings(clip: MeshSequence, skip: int) -> np.ndarray:
    """Headings (degrees) of the segments of ``CYCLES`` cycles of ``clip`` (its last frame
    repeats the first), each cycle jumping ``skip`` frames ahead or back at a third of the way
    by a transition inside the clip, as the path search takes them (Walking frame 2 -> 22)."""
    F = clip.n_frames
    m = F // 3
    n = m + skip
    segs, trans = [Segment(clip.name, 0, m)], []
    for k in range(CYCLES):
        trans.append(Transition(clip.name, m, clip.name, n, L=2, cost=0.0, angle=0.0))
        segs.append(Segment(clip.name, n + 1, F - 1))
        if k + 1 < CYCLES:
            trans.append(Transition(clip.name, F - 1, clip.name, 0, L=2, cost=0.0, angle=0.0))
            segs.append(Segment(clip.name, 1, m))
    plan = type("Plan", (), {})()
    plan.segments, plan.transitions = segs, trans
    out, _ = concatenate(plan, {clip.name: clip})
    v = np.asarray(out.vertices, np.float64)
    src = np.asarray(clip.vertices, np.float64)
    at, heads = 0, []
    for s in segs:
        f = (s.start + s.end) // 2
        heads.append(np.degrees(align_rigid_y(src[f], v[at + f - s.start])[0]))
        at += s.end - s.start + 1
    return np.array(heads)


@pytest.mark.parametrize(
    ("parts", "names", "scale"),
    [
        (("robot_expressive", "RobotExpressive.glb"), ("Running", "Walking"), 0.38),
        (("fox", "Fox.glb"), ("Run", "Walk"), 0.01),
    ],
)
def test_transitions_inside_a_cycle_keep_the_heading(parts, names, scale):
    """A transition between two frames of an in-place cycle places the roots on each other,
    not the torsos, which the gait twists differently (before: Walking 2 -> 22 turned 2.8
    degrees each time, 8.4 over one synthesis of 240 frames)."""
    for clip, cut in _clips(parts, names, scale):
        if cut:
            continue
        for skip in (-4, -3, 3, 4):
            h = _skip_headings(clip, skip)
            assert abs(h[-1] - h[0]) / CYCLES <= DRIFT_DEG, (clip.name, skip, np.round(h, 2))


def _heading_rate(vertices, fps: float, a: float, b: float) -> float:
    """The least-squares slope of the trunk's heading from ``a`` to ``b`` seconds, deg/s."""
    from surfanim.parametric.motion import headings, trunk_weights

    v = np.asarray(vertices, np.float64)[int(a * fps) : int(b * fps)]
    h = np.degrees(headings(v, v[0], trunk_weights(v)))
    return float(np.polyfit(np.arange(len(v)) / fps, h, 1)[0])


def test_a_straight_command_walks_straight_in_the_studio(parametric_graph):
    """Turning left, then told to go straight, the studio's walk goes straight (within 1 deg/s
    over 4 s: several gait cycles, so their twist averages out)."""
    from surfanim.parametric.controller import Controller, run_script

    graph, roles = parametric_graph
    script = [{"t": 0.5, "speed": 1.3}, {"t": 3.0, "direction": 25}, {"t": 6.0, "direction": 0}]
    run = run_script(Controller(graph, roles), script, 12.0)
    assert _heading_rate(run["vertices"], 25.0, 4.5, 6.0) > 15  # it did turn
    assert abs(_heading_rate(run["vertices"], 25.0, 8.0, 12.0)) <= 1.0


@pytest.mark.parametrize(
    ("parts", "scale", "walk"),
    [(("robot_expressive", "RobotExpressive.glb"), "0.38", "Walking"), (("fox", "Fox.glb"), "0.01", "Walk")],
)
def test_a_straight_command_walks_straight_on_game_clips(tmp_path, parts, scale, walk):
    """``spaces`` then ``play`` with a speed and a straight direction: the in-place walk cycle,
    put on the controller's root, walks straight (within 1 deg/s over 8 s)."""
    import json

    from surfanim.cli import main
    from surfanim.data.store import Store

    db, spaces = tmp_path / "db", tmp_path / "s.json"
    assert main(["-q", "ingest", str(shared(*parts)), "--scale", scale, "-o", str(db)]) == 0
    assert main(["-q", "spaces", str(db), "-o", str(spaces)]) == 0
    loco = json.loads(spaces.read_text())["spaces"]["locomotion"]  # the file as spaces wrote it
    assert walk in loco["sources"]
    speed = min(loco["parameters"]["speed"])  # the walk's own (a one-clip space has one speed)
    script = tmp_path / "walk.json"
    script.write_text(json.dumps({"seconds": 11, "commands": [{"t": 0.5, "speed": speed}, {"t": 2, "direction": 0}]}))
    out = tmp_path / "out"
    args = ["-q", "play", str(db), "--spaces", str(spaces), "--script", str(script), "-o", str(out), "--no-video"]
    assert main(args) == 0
    store = Store.open(out / "store")
    seq = store.load_sequence(store.sequence_names[0])
    assert abs(_heading_rate(seq.vertices, seq.fps, 3.0, 11.0)) <= 1.0
