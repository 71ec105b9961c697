"""Separate performers and cost cut-offs: sequences are grouped into characters, no transition
joins two unless asked, the cost cuts hold, and each sequence keeps a floor of transitions."""

import json

import numpy as np
import pytest

from conftest import shared
from surfanim import Database, MeshSequence
from surfanim.cli import main
from surfanim.data.store import characters, save_database
from surfanim.graph.build import build_graph
from surfanim.graph.transitions import TransitionParams
from surfanim.io.ingest import read_source


def _entry(name, topology, height):
    from surfanim.data.records import SequenceEntry

    return SequenceEntry(
        name, f"sequences/{name}", "0" * 32, 10, 100, 196, 25.0, 0.4, topology is not None, topology,
        ((0.0, 0.0, 0.0), (1.0, height, 1.0)), 0.0,
    )  # fmt: skip


def test_characters_by_connectivity_and_by_height():
    entries = [
        _entry("robot_walk", "t1", 1.4),
        _entry("fox_run", "t2", 0.6),
        _entry("robot_idle", "t1", 1.4),
        _entry("recon_a", None, 1.70),  # 3D video: no connectivity to go by
        _entry("recon_b", None, 1.75),
        _entry("recon_child", None, 1.10),
    ]
    who = characters(entries)
    assert who["robot_walk"] == who["robot_idle"] != who["fox_run"]
    assert who["recon_a"] == who["recon_b"] != who["recon_child"]
    assert len(set(who.values())) == 4


def test_a_jump_does_not_make_3d_video_another_performer(tmp_path):
    """A reconstructed jump's bounds are taller by the jump (0.5 m here); the performer is
    not: the manifest's body height (the median frame's own) keeps it with the others."""
    from surfanim.shape.reconstruct import reconstruct_sequence
    from surfanim.studio import build_studio

    true = build_studio(n_vertices=2000, motions=["stand", "jump_high"], fps=5)
    made = Database([reconstruct_sequence(s, 0.05, seed=1).sequence for s in true])
    store = save_database(made, tmp_path / "recon")
    jump = next(e for e in store.entries if e.name == "jump_high")
    stand = next(e for e in store.entries if e.name == "stand")
    assert jump.height > 1.15 * stand.height  # the bounds alone would split them
    who = characters(store.entries)
    assert who["stand"] == who["jump_high"]


@pytest.fixture(scope="module")
def two_performers(tmp_path_factory):
    """RobotExpressive's walk, run and idle and the Fox's three clips in one database."""
    robot = [s for s in read_source(shared("robot_expressive", "RobotExpressive.glb"), scale=0.38, fps=25)]
    fox = read_source(shared("fox", "Fox.glb"), scale=0.01, fps=25)
    keep = [s for s in robot if s.name in ("Walking", "Running", "Idle")] + fox
    return save_database(Database(keep), tmp_path_factory.mktemp("perf") / "db")


def test_two_performers_are_never_joined_unless_asked(two_performers, capsys):
    db = str(two_performers.path)
    assert main(["info", db, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    who = {s["name"]: s["character"] for s in info["sequences"]}
    robot, fox = {"Walking", "Running", "Idle"}, {"Survey", "Walk", "Run"}
    assert len({who[n] for n in robot}) == 1 and len({who[n] for n in fox}) == 1 and who["Walking"] != who["Run"]
    graph, _, _ = build_graph(two_performers, scheduler="local")
    assert graph.transitions and all(who[t.source] == who[t.target] for t in graph.transitions)
    mixed, _, _ = build_graph(two_performers, scheduler="local", transitions=TransitionParams(across_characters=True))
    assert any(who[t.source] != who[t.target] for t in mixed.transitions)
    capsys.readouterr()  # the library calls' progress lines above are not the command's
    code = main(["synthesize", db, "--key", "Walking:0", "--key", "Run:5", "--no-video", "-o", db + "_out", "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "--key Walking:0 and --key Run:5 show different characters" in err
    assert len(err.strip().splitlines()) == 1


def test_cost_cuts_hold(two_performers):
    graph, _, _ = build_graph(two_performers, scheduler="local")
    costs = np.array([t.cost for t in graph.transitions])
    cut = float(np.median(costs))
    absolute, _, _ = build_graph(two_performers, scheduler="local", transitions=TransitionParams(max_cost=cut))
    assert absolute.transitions and max(t.cost for t in absolute.transitions) <= cut
    assert len(absolute.transitions) < len(graph.transitions)
    loops = np.median([t.cost for t in graph.transitions if t.source == t.target])
    relative, _, _ = build_graph(two_performers, scheduler="local", transitions=TransitionParams(max_relative=1.5))
    assert relative.transitions and max(t.cost for t in relative.transitions) <= 1.5 * loops + 1e-12


def test_one_long_capture_keeps_a_floor_of_loops(studio_db, tmp_path):
    (tmp_path / "a").mkdir()
    walk = studio_db["walk"]
    # Declared not cyclic: the walk's last frame leads back to its first (4.03 cycles), and its
    # end-to-start loop would come on top of the counts below.
    capture = MeshSequence("capture", walk.vertices, walk.faces, metadata={"cyclic": False})
    db = save_database(Database([capture]), tmp_path / "a" / "db")
    top_only, _, _ = build_graph(db, scheduler="local", transitions=TransitionParams(floor=0))
    floored, _, _ = build_graph(db, scheduler="local")
    assert len(top_only.transitions) <= 4 < len(floored.transitions) <= 10
    # The floor adds the next-cheapest: the per-pair top stays, nothing cheaper was skipped.
    assert {(t.m, t.n) for t in top_only.transitions} <= {(t.m, t.n) for t in floored.transitions}
    extra = [t.cost for t in floored.transitions if (t.m, t.n) not in {(u.m, u.n) for u in top_only.transitions}]
    assert min(extra) >= max(t.cost for t in top_only.transitions)


def test_samba_capture_gets_more_than_four_transitions(tmp_path):
    samba = read_source(shared("vlasic_samba"), fps=25)
    (graph, _, _) = build_graph(save_database(Database(samba), tmp_path / "db"), scheduler="local")
    assert len(graph.transitions) >= 8  # was 4: the per-pair top of one sequence


def test_cost_options_are_checked():
    from surfanim.errors import ParameterError

    for bad in ({"max_cost": 0.0}, {"max_relative": -1.0}, {"floor": -1}, {"max_cost": float("nan")}):
        with pytest.raises(ParameterError):
            TransitionParams(**bad)
