"""The optimal path against brute-force enumeration on small random graphs."""

import itertools

import numpy as np
import pytest
from conftest import segment_accounting

from surfanim.graph.path import NoPathError, optimal_path, path_cost


def random_graph(rng, n_seq=3, frames=20, n_edges=8):
    names = [f"s{i}" for i in range(n_seq)]
    fr = {s: frames + int(rng.integers(0, 6)) for s in names}
    steps = {s: rng.uniform(0.0, 0.1, fr[s]) for s in names}
    trans = []
    for _ in range(n_edges):
        a, b = rng.choice(names, 2)
        trans.append({"from": str(a), "m": int(rng.integers(2, fr[a] - 2)), "to": str(b), "n": int(rng.integers(2, fr[b] - 2)),
                      "cost": float(rng.uniform(0.0, 0.5))})
    return fr, steps, trans


def brute_force(fr, steps, trans, start, end, max_edges, **targets):
    best = None
    for k in range(max_edges + 1):
        for combo in itertools.product(range(len(trans)), repeat=k):
            r = path_cost(list(combo), fr, steps, trans, start, end, **targets)
            if r is not None and (best is None or r[0] < best[0] - 1e-12):
                best = (r[0], combo)
    return best


@pytest.mark.parametrize("solver", ["label", "milp"])
@pytest.mark.parametrize("seed", range(12))
def test_optimal_against_brute_force(seed, solver):
    rng = np.random.default_rng(seed)
    fr, steps, trans = random_graph(rng, n_edges=6)
    start, end = ("s0", 1), ("s1", int(fr["s1"] - 2))
    targets = [dict(), dict(distance=2.5), dict(time=60), dict(distance=3.0, time=70)][seed % 4]
    ref = brute_force(fr, steps, trans, start, end, max_edges=4, **targets)
    try:
        got = optimal_path(fr, steps, trans, start, end, solver=solver, **targets)
    except NoPathError:
        assert ref is None
        return
    assert ref is not None
    # The solver may use more than 4 transitions; it can only be as good or better.
    assert got.cost["total"] <= ref[0] + 1e-9
    # Its path is valid, and its reported figures are what summing its segments gives.
    ids = [trans.index(t) for t in got.transitions]
    assert path_cost(ids, fr, steps, trans, start, end, **targets) is not None
    check = segment_accounting(got.segments, got.transitions, steps, **targets)
    assert check is not None and check[0] == pytest.approx(got.cost["total"], abs=1e-9)
    assert got.frames == check[1] and got.distance == pytest.approx(check[2])
    if len(got.transitions) <= 4:
        assert got.cost["total"] == pytest.approx(ref[0], abs=1e-9)


@pytest.mark.parametrize("seed", range(16))
def test_label_search_and_integer_program_agree(seed):
    # Larger graphs than brute force can enumerate: the two exact methods must agree.
    rng = np.random.default_rng(100 + seed)
    fr, steps, trans = random_graph(rng, n_seq=4, frames=30, n_edges=14)
    start, end = ("s0", 0), ("s2", int(fr["s2"] - 1))
    targets = [dict(distance=4.0), dict(time=90), dict(distance=5.0, time=100), dict(distance=1.0, time=40)][seed % 4]
    try:
        a = optimal_path(fr, steps, trans, start, end, **targets)
    except NoPathError:
        with pytest.raises(NoPathError):
            optimal_path(fr, steps, trans, start, end, solver="milp", **targets)
        return
    b = optimal_path(fr, steps, trans, start, end, solver="milp", **targets)
    assert a.cost["total"] == pytest.approx(b.cost["total"], abs=1e-7)


@pytest.mark.parametrize("solver", ["label", "milp"])
def test_loops_reach_a_distance_target(solver):
    # One walk of 30 frames moving 0.05 m per frame, with a loop from frame 27 back to frame 1.
    fr = {"walk": 30}
    steps = {"walk": np.full(30, 0.05)}
    trans = [{"from": "walk", "m": 27, "to": "walk", "n": 1, "cost": 0.01}]
    got = optimal_path(fr, steps, trans, ("walk", 0), ("walk", 29), distance=10.0, solver=solver)
    # Each loop adds 1.3 m, so 10 m is reached by repeating it; the best repeat count:
    by_hand = min((path_cost([0] * k, fr, steps, trans, ("walk", 0), ("walk", 29), distance=10.0)[0], k) for k in range(15))
    assert len(got.transitions) == by_hand[1] >= 6
    assert got.cost["total"] == pytest.approx(by_hand[0])
    assert abs(got.distance - 10.0) < 0.65


def test_no_path_and_bad_key_frames():
    fr = {"a": 10, "b": 10}
    steps = {"a": np.zeros(10), "b": np.zeros(10)}
    with pytest.raises(NoPathError, match="no path joins a:0 to b:5"):
        optimal_path(fr, steps, [], ("a", 0), ("b", 5))
    with pytest.raises(NoPathError, match="outside"):
        optimal_path(fr, steps, [], ("a", 12), ("a", 5))
    with pytest.raises(NoPathError, match="unknown sequence"):
        optimal_path(fr, steps, [], ("c", 0), ("a", 5))


@pytest.mark.parametrize("seed", range(4))
def test_binned_table_bounds_every_path(seed):
    # Every path of the graph must find, in the bin of its metres at its frame count, an
    # entry no larger than its transition cost (else the bound could prune an optimum).
    from surfanim.graph.label_search import binned_tables
    from surfanim.graph.path import build_problem

    rng = np.random.default_rng(200 + seed)
    fr, steps, trans = random_graph(rng, n_edges=6)
    start, end = ("s0", 1), ("s1", int(fr["s1"] - 2))
    p = build_problem(fr, steps, trans, start, end)
    delta, nb = 0.2, 12
    table = binned_tables(p.arc_ptr, p.arc_to, p.arc_dt, p.arc_dx, p.arc_dc, p.fin_dt, p.fin_dx, 150, delta, nb)
    checked = 0
    for k in range(4):
        for combo in itertools.product(range(len(trans)), repeat=k):
            r = path_cost(list(combo), fr, steps, trans, start, end)
            if r is None or r[1] > 150:
                continue
            c, frames, metres = r
            assert table[0, frames, min(int(metres / delta), nb - 1)] <= c + 1e-6
            checked += 1
    assert checked > 0
