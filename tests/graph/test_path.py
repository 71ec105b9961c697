"""The optimal path against brute-force enumeration on small random graphs."""

import itertools

import numpy as np
import pytest

from conftest import segment_accounting
from surfanim.errors import NoPathError
from surfanim.graph.path import optimal_path
from surfanim.graph.problem import Targets, path_cost
from surfanim.graph.records import Transition


def random_graph(rng, n_seq=3, frames=20, n_edges=8, L=(2, 2)):
    names = [f"s{i}" for i in range(n_seq)]
    fr = {s: frames + int(rng.integers(0, 6)) for s in names}
    steps = {s: rng.uniform(0.0, 0.1, fr[s]) for s in names}
    trans = []
    for _ in range(n_edges):
        a, b = rng.choice(names, 2)
        trans.append(
            Transition(
                str(a),
                int(rng.integers(2, fr[a] - 2)),
                str(b),
                int(rng.integers(2, fr[b] - 2)),
                L=int(rng.integers(L[0], L[1] + 1)),
                cost=float(rng.uniform(0.0, 0.5)),
                angle=0.0,
            )
        )
    return fr, steps, trans


def brute_force(fr, steps, trans, start, end, max_edges, windows=True, **targets):
    best = None
    for k in range(max_edges + 1):
        for combo in itertools.product(range(len(trans)), repeat=k):
            r = path_cost(list(combo), fr, steps, trans, start, end, Targets(**targets), windows=windows)
            if r is not None and (best is None or r[0] < best[0] - 1e-12):
                best = (r[0], combo)
    return best


@pytest.mark.parametrize("windows", [True, False])
@pytest.mark.parametrize("solver", ["label", "milp"])
@pytest.mark.parametrize("seed", range(12))
def test_optimal_against_brute_force(seed, solver, windows):
    rng = np.random.default_rng(seed)
    # Windows of 1 to 6 frames on segments of a few to 20 frames: the window rule often bites.
    fr, steps, trans = random_graph(rng, n_edges=6, L=(1, 6))
    start, end = ("s0", 1), ("s1", int(fr["s1"] - 2))
    targets = [dict(), dict(distance=2.5), dict(time=60), dict(distance=3.0, time=70)][seed % 4]
    ref = brute_force(fr, steps, trans, start, end, max_edges=4, windows=windows, **targets)
    try:
        got = optimal_path(fr, steps, trans, start, end, solver=solver, windows=windows, **targets)
    except NoPathError:
        assert ref is None
        return
    assert ref is not None
    # The solver may use more than 4 transitions; it can only be as good or better.
    assert got.cost["total"] <= ref[0] + 1e-9
    # Its path is valid, and its reported figures are what summing its segments gives.
    ids = [trans.index(t) for t in got.transitions]
    assert path_cost(ids, fr, steps, trans, start, end, Targets(**targets), windows=windows) is not None
    check = segment_accounting(
        [s.to_dict() for s in got.segments], [t.to_dict() for t in got.transitions], steps, **targets
    )
    assert check is not None and check[0] == pytest.approx(got.cost["total"], abs=1e-9)
    assert got.frames == check[1] and got.distance == pytest.approx(check[2])
    if len(got.transitions) <= 4:
        assert got.cost["total"] == pytest.approx(ref[0], abs=1e-9)


@pytest.mark.parametrize("seed", range(16))
def test_label_search_and_integer_program_agree(seed):
    # Larger graphs than brute force can enumerate: the two exact methods must agree, with the
    # window rule (windows of 1 to 8 frames) and, for every fourth graph, without it.
    rng = np.random.default_rng(100 + seed)
    fr, steps, trans = random_graph(rng, n_seq=4, frames=30, n_edges=14, L=(1, 8))
    start, end = ("s0", 0), ("s2", int(fr["s2"] - 1))
    targets = [dict(distance=4.0), dict(time=90), dict(distance=5.0, time=100), dict(distance=1.0, time=40)][seed % 4]
    targets["windows"] = seed % 4 != 3
    try:
        a = optimal_path(fr, steps, trans, start, end, **targets)
    except NoPathError:
        with pytest.raises(NoPathError):
            optimal_path(fr, steps, trans, start, end, solver="milp", **targets)
        return
    b = optimal_path(fr, steps, trans, start, end, solver="milp", **targets)
    assert a.cost["total"] == pytest.approx(b.cost["total"], abs=1e-7)


def test_window_rule_holds_every_window_and_bites():
    # With the rule, concatenation gets every transition's L in full (no shortened window, no
    # cut); without it the optimum of some of these graphs takes a segment too short.
    from surfanim.synthesis.concat import blend_windows

    bitten = 0
    for seed in range(24):
        rng = np.random.default_rng(400 + seed)
        fr, steps, trans = random_graph(rng, n_seq=3, frames=24, n_edges=12, L=(2, 8))
        start, end = ("s0", 0), ("s1", int(fr["s1"] - 1))
        for windows in (True, False):
            try:
                got = optimal_path(fr, steps, trans, start, end, time=120, windows=windows)
            except NoPathError:
                continue
            full = [t.L for t in got.transitions]
            fitted = blend_windows(got, {})
            if windows:
                assert fitted == full, (seed, got.segments, got.transitions)
            else:
                bitten += fitted != full
    assert bitten >= 3


def test_keys_too_close_for_a_window():
    # The only transition leaves a at 12 with L = 5 (window from frame 7) and enters b at 3
    # (window to frame 2 + 5 = 7): from a:9 no segment holds it, from a:7 one does; to b:6
    # neither does, to b:7 the end key-frame is the window's unblended last frame.
    fr = {"a": 20, "b": 20}
    steps = {"a": np.full(20, 0.02), "b": np.full(20, 0.02)}
    trans = [Transition("a", 12, "b", 2, L=5, cost=0.1, angle=0.0)]
    for solver in ("label", "milp"):
        with pytest.raises(NoPathError):
            optimal_path(fr, steps, trans, ("a", 9), ("b", 10), solver=solver)
        with pytest.raises(NoPathError):
            optimal_path(fr, steps, trans, ("a", 7), ("b", 6), solver=solver)
        got = optimal_path(fr, steps, trans, ("a", 7), ("b", 7), solver=solver)
        assert got.frames == (12 - 7 + 1) + (7 - 3 + 1)
        assert optimal_path(fr, steps, trans, ("a", 9), ("b", 6), solver=solver, windows=False).frames == 4 + 4


@pytest.mark.parametrize("solver", ["label", "milp"])
def test_loops_reach_a_distance_target(solver):
    # One walk of 30 frames moving 0.05 m per frame, with a loop from frame 27 back to frame 1.
    fr = {"walk": 30}
    steps = {"walk": np.full(30, 0.05)}
    trans = [Transition("walk", 27, "walk", 1, L=2, cost=0.01, angle=0.0)]
    got = optimal_path(fr, steps, trans, ("walk", 0), ("walk", 29), distance=10.0, solver=solver)
    # Each loop adds 1.3 m, so 10 m is reached by repeating it; the best repeat count:
    by_hand = min(
        (path_cost([0] * k, fr, steps, trans, ("walk", 0), ("walk", 29), Targets(distance=10.0))[0], k)
        for k in range(15)
    )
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
    # Every path of the graph, seen from any distance still needed, must find a bin whose bound
    # is no larger than the path's cost for that need (else the bound could prune an optimum),
    # and its own bin at its frame count an entry no larger than its transition cost.
    from surfanim.graph.problem import build_problem
    from surfanim.solvers._label_kernels import _Q_UNIT, _binned_term, binned_tables

    rng = np.random.default_rng(200 + seed)
    fr, steps, trans = random_graph(rng, n_edges=6)
    start, end = ("s0", 1), ("s1", int(fr["s1"] - 2))
    p = build_problem(fr, steps, trans, start, end)
    delta, nb, w_d = 0.2, 12, 3.0
    table = binned_tables(p.pos, 150, delta, nb)
    checked = tight = 0
    for k in range(4):
        for combo in itertools.product(range(len(trans)), repeat=k):
            r = path_cost(list(combo), fr, steps, trans, start, end)
            if r is None or r[1] > 150:
                continue
            c, frames, metres = r
            row = p.pos.st_pos[0]
            assert table[row, frames, min(int(metres / delta), nb - 1)] * _Q_UNIT <= c + 1e-9
            for need in metres + np.array([0.0, 0.05, -0.05, 0.13, -0.13, 0.5, -0.5]):
                bound = _binned_term(table, row, frames, need, 1e9, delta, w_d)
                assert bound <= c + w_d * abs(metres - need) + 1e-9
                tight += bound > c + w_d * abs(metres - need) - 1e-3
            checked += 1
    assert checked > 0
    assert tight > 0  # and the bound is exact for some (not vacuous)


def arc_lambda_tables(p, t_cap, lams):
    """Reference for the position-graph kernel: the backward DP over the state graph's arcs,
    plainly (least c + lam x of a completion of exactly r frames from each state)."""
    g = p.states
    lo = np.full((len(lams), len(g.fin_dt), t_cap + 1), np.inf)
    for r in range(t_cap + 1):
        for s in range(len(g.fin_dt)):
            if g.fin_dt[s] == r:
                lo[:, s, r] = lams * g.fin_dx[s]
            for a in range(g.arc_ptr[s], g.arc_ptr[s + 1]):
                rr = r - g.arc_dt[a]
                if rr >= 0 and np.isfinite(lo[0, g.arc_to[a], rr]):
                    lo[:, s, r] = np.minimum(lo[:, s, r], g.arc_dc[a] + lams * g.arc_dx[a] + lo[:, g.arc_to[a], rr])
    return lo


@pytest.mark.parametrize("seed", range(6))
def test_lambda_tables_match_the_arc_dp(seed):
    from surfanim.graph.problem import build_problem
    from surfanim.solvers._label_kernels import timed_bound_tables

    rng = np.random.default_rng(300 + seed)
    fr, steps, trans = random_graph(rng, n_seq=3 + seed % 2, n_edges=10 + 2 * seed, L=(1, 5))
    lams = np.array([0.0, 3.0, -3.0, 0.75, -0.75])
    # Without the window rule the position-graph tables are the state graph's exactly.
    p = build_problem(fr, steps, trans, ("s0", 1), ("s1", int(fr["s1"] - 2)), windows=False)
    got = np.moveaxis(timed_bound_tables(p.pos, 120, lams)[p.pos.st_pos], 2, 0)
    want = arc_lambda_tables(p, 120, lams)
    assert np.isfinite(want).sum() > 100  # the comparison covers many reachable entries
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], atol=1e-9)
    # With it they are a relaxation: never above the windowed state graph's (lower bounds).
    pw = build_problem(fr, steps, trans, ("s0", 1), ("s1", int(fr["s1"] - 2)))
    got_w = np.moveaxis(timed_bound_tables(pw.pos, 120, lams)[pw.pos.st_pos], 2, 0)
    want_w = arc_lambda_tables(pw, 120, lams)
    reach = np.isfinite(want_w)
    assert reach.sum() > 20 and np.isfinite(got_w[reach]).all()
    # c + lam x of one completion is at least the least c + lam x for the same frames.
    assert (got_w[reach] <= want_w[reach] + 1e-9).all()
