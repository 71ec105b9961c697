"""The optimal-path problem shared by every solver, and its independent cost accounting.

Frame accounting. A path is a list of segments; segment k plays frames start_k..end_k of
sequence s_k. A transition (i, m) -> (j, n) ends a segment at frame m of S_i and starts the
next at frame n + 1 of S_j (the 2L + 1 blended frames are centred there: the blend changes
what is shown, not how many frames there are). time(P) = sum of (end_k - start_k + 1) frames;
dist(P) = the ground-plane displacements of consecutive output frames, taken from the source
frames (within a segment frame f -> f + 1 of its sequence; across a transition the step
n -> n + 1 of S_j). C(P) = C_tran + w_dist |dist - d_V| + w_time |time - t_V|, C_tran the sum
of the transitions' D. Loops and repeated edges are allowed: a walk cycle repeated k times is
how a path covers 10 m.

Blend windows (``windows=True``, the default). A transition's window plays frames m - L .. m of
its source (frame m - L unblended) and n + 1 .. n + L of its target (frame n + L unblended), so a
path may take it only where its segments hold those frames: segment k, entered at its *ready*
frame r_k (the start key-frame for the first segment; n + max(L, 1) after a transition, the
incoming window's unblended last frame), may leave by a transition only if m - L >= r_k and may
end at the end key-frame e only if e >= r_k. Two windows may share their unblended end frame;
no blended frame is ever lost, so concatenation never has to shorten a window into a cut. Both
solvers enforce this exactly (the label search on the state graph's arcs, the integer program
on a position graph whose nodes are the ready and leave frames); ``windows=False`` is the plain
accounting (r_k = the entry frame, leave at m), for 3D video or keys that force a cut.

``build_problem`` turns one interval (a start and an end key-frame) into arrays: the state
graph the label search walks and the position graph its bound tables are built on (the integer
program builds its own graph of frame positions from the same problem). ``path_cost`` recounts
any explicit path by the accounting above, independently of every solver: the reported figures
never depend on a solver's sums. Every solver (``surfanim.solvers``) answers a
:class:`PathProblem` and :class:`Targets` with the same :class:`SolverResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from surfanim.errors import InputError, NoPathError, ParameterError
from surfanim.graph.records import Transition

__all__ = [
    "PathProblem",
    "PositionGraph",
    "SolverResult",
    "StateGraph",
    "Targets",
    "build_problem",
    "check_key",
    "entry_step",
    "leave_frame",
    "path_cost",
    "ready_frame",
    "usable_transitions",
]

#: Without a time target, paths are capped at this many frames (with one the cost caps them).
MAX_FRAMES_UNTIMED = 100_000


@dataclass(frozen=True, slots=True)
class Targets:
    """The soft targets of one interval, their weights and the path-length cap (Eq. 16.7).

    Attributes
    ----------
    distance : float or None
        d_V, metres.
    time : int or None
        t_V, frames played, both key-frames included.
    w_dist : float
        Cost per metre of ``|dist - d_V|``.
    w_time : float
        Cost per frame of ``|time - t_V|``.
    max_frames : int or None
        The longest path considered, in frames. None: no cap with a time target (the label
        search's follows from the cost, the integer program takes 4 t_V + 1000), and
        ``MAX_FRAMES_UNTIMED`` without one (see ``frame_cap``).

    Raises
    ------
    InputError
        When ``distance`` is negative or not finite, ``time`` is below 1, or a weight is not
        finite, ``w_dist`` negative or ``w_time`` not positive.
    """

    distance: float | None = None
    time: int | None = None
    w_dist: float = 1 / 0.3
    w_time: float = 1 / 10
    max_frames: int | None = None

    def __post_init__(self) -> None:
        distance, time, w_dist, w_time = self.distance, self.time, self.w_dist, self.w_time
        if distance is not None and not (np.isfinite(distance) and distance >= 0):
            raise ParameterError(f"distance must be a non-negative number of metres, got {distance}", "distance")
        if time is not None and not time >= 1:
            raise InputError(f"time target must be at least 1 frame, got {time}")
        if not (w_dist >= 0 and w_time > 0 and np.isfinite(w_dist) and np.isfinite(w_time)):
            raise InputError(f"weights must be finite, w_dist >= 0 and w_time > 0 (got {w_dist}, {w_time})")

    def penalties(self, metres: float, frames: int) -> tuple[float, float]:
        """The distance and time terms of C(P) for a path of ``metres`` and ``frames``.

        Parameters
        ----------
        metres : float
            The path's ground distance.
        frames : int
            The path's frames played, both key-frames included.

        Returns
        -------
        distance, time : float
            ``w_dist |metres - d_V|`` and ``w_time |frames - t_V|``; 0.0 without that target.
        """
        distance = self.w_dist * abs(metres - self.distance) if self.distance is not None else 0.0
        time = self.w_time * abs(frames - self.time) if self.time is not None else 0.0
        return distance, time

    @property
    def frame_cap(self) -> int | None:
        """``max_frames``, or ``MAX_FRAMES_UNTIMED`` when neither it nor a time target is given."""
        if self.max_frames is None and self.time is None:
            return MAX_FRAMES_UNTIMED
        return self.max_frames


@dataclass(frozen=True, slots=True)
class SolverResult:
    """What every solver answers: the optimal path as transition ids, and its own figures.

    Attributes
    ----------
    edges : tuple of int
        Indices into ``PathProblem.transitions`` of the transitions taken, in order.
    frames : int
        Frames played, by the solver's own sums.
    metres : float
        Distance covered, by the solver's own sums (``path_cost`` recounts both).
    stats : dict
        ``seconds`` (wall time of the solve), then the solver's own counts (label search:
        ``labels`` created; integer program: connectivity ``cuts`` added).
    """

    edges: tuple[int, ...]
    frames: int
    metres: float
    stats: dict[str, Any] = field(default_factory=dict)


class StateGraph(NamedTuple):
    """One interval's search graph, as arrays (see ``surfanim.solvers._label_kernels``).

    State 0 is the start key-frame; state 1 + k is "just took transition k". Arc a goes from
    state s to ``arc_to[a]`` adding ``arc_dt`` frames, ``arc_dx`` metres and ``arc_dc`` cost.
    From state s the path may finish at the end key-frame when ``fin_dt[s] >= 0``, adding
    ``fin_dt[s]`` frames and ``fin_dx[s]`` metres. A tuple of arrays, so that the numba kernels
    take it as one argument.
    """

    arc_ptr: np.ndarray  # (n_states + 1,) int64: arcs of state s are arc_ptr[s] .. arc_ptr[s + 1]
    arc_to: np.ndarray  # (A,) int64
    arc_dt: np.ndarray  # (A,) int64, >= 1 frames
    arc_dx: np.ndarray  # (A,) float64, metres
    arc_dc: np.ndarray  # (A,) float64, transition cost
    fin_dt: np.ndarray  # (n_states,) int64 frames, -1 where the end key-frame is not ahead
    fin_dx: np.ndarray  # (n_states,) float64 metres


class PositionGraph(NamedTuple):
    """The same arcs grouped by where they leave, for the bound tables (a tuple of arrays, one
    argument of the numba kernels).

    An arc from state s (entering its sequence at frame s0) to the exit at frame m plays
    m - s0 + 1 frames and covers X_e - cum[s0] metres, X_e = cum[m] + the step it enters on. So
    in per-sequence absolute coordinates (frames tau = r + s0, metres xi = x + cum[s0]) every
    state of a sequence sees the same completions, restricted to the exits at or after s0: a
    suffix minimum over the sequence's exit frames. Groups are the distinct exit frames of a
    sequence in decreasing order; ``grp_prev`` is the group before (later frame) or -1.

    With the window rule (``PathProblem.windows``) a position is a (sequence, s0, ready frame):
    its first group is the first exit frame at or after the ready frame, and it finishes only
    from there, as the state graph does. What no suffix over exit frames expresses is the
    exit's own window, m - L >= ready: the tables allow those exits too. The rule only removes
    completions, so the tables' least costs stay lower bounds of the state graph's (exact
    without the rule) and the label search stays exact (its arcs obey the rule).
    """

    grp_m: np.ndarray  # (G,) int64 exit frame
    grp_prev: np.ndarray  # (G,) int64
    grp_ptr: np.ndarray  # (G + 1,) int64 exits of group g: grp_ptr[g] .. grp_ptr[g + 1]
    ex_pos: np.ndarray  # (E,) int64 position reached
    ex_x: np.ndarray  # (E,) float64 X_e, metres
    ex_dc: np.ndarray  # (E,) float64 transition cost
    # Positions: the distinct (sequence, entry frame s0) of the states, one table row each.
    pos_grp: np.ndarray  # (P,) int64 first group at or after s0, or -1
    pos_s0: np.ndarray  # (P,) int64
    pos_cum: np.ndarray  # (P,) float64 cum[s0], metres
    pos_fin_dt: np.ndarray  # (P,) int64 frames to the end key-frame from s0, -1 where it is not ahead
    pos_fin_dx: np.ndarray  # (P,) float64 metres
    st_pos: np.ndarray  # (n_states,) int64 each state's position
    ring: int  # more than any sequence's frame count: rows of a group live this many steps


@dataclass
class PathProblem:
    """One interval: its key-frames, the graph's transitions and the arrays the solvers search.

    Attributes
    ----------
    frames : dict of str to int
        Frame count F of every sequence.
    cum : dict of str to (F,) float64
        Per sequence, metres from frame 0 to frame f along the sequence.
    transitions : list of Transition
        The graph's, all of them (state 1 + k is transition k).
    start, end : (str, int)
        The key-frames (sequence, frame).
    entry_dx : (K,) float64
        Per transition, the metres of the step it enters its target on (:func:`entry_step`).
    states : StateGraph
        The state graph the label search walks.
    pos : PositionGraph
        The arcs grouped by where they leave (for the label search's bound tables: with
        ``windows`` a relaxation of the rule, so its bounds stay lower bounds).
    windows : bool
        Whether every transition's blend window must fit in its segments (module docstring).
    """

    frames: dict[str, int]
    cum: dict[str, np.ndarray]  # per sequence (F,): metres from frame 0 to frame f along the sequence
    transitions: list[Transition]
    start: tuple[str, int]
    end: tuple[str, int]
    entry_dx: np.ndarray
    states: StateGraph
    pos: PositionGraph
    windows: bool = True

    def no_path(self) -> NoPathError:
        """The error for "no path joins the two key-frames" (for a solver to raise)."""
        return NoPathError(f"no path joins {self.start[0]}:{self.start[1]} to {self.end[0]}:{self.end[1]} in the graph")


def check_key(frames: dict[str, int], key: tuple[str, int]) -> None:
    """Check that key-frame ``key = (sequence, frame)`` is a frame of a sequence in ``frames``.

    Parameters
    ----------
    frames : dict of str to int
        Frame count of every sequence.
    key : (str, int)
        The key-frame (sequence, frame).

    Raises
    ------
    NoPathError
        When the sequence is unknown or the frame lies outside it.
    """
    name, f = key
    if name not in frames:
        raise NoPathError(f"unknown sequence {name!r} in key-frame {name}:{f} (known: {', '.join(frames)})")
    if not 0 <= f < frames[name]:
        raise NoPathError(f"key-frame {name}:{f} is outside {name} (frames 0..{frames[name] - 1})")


def entry_step(steps: np.ndarray, n: int) -> float:
    """Metres of the step a transition enters its target on: n -> n + 1.

    An end-to-start loop of a clip whose last frame is one step before its first
    (:func:`~surfanim.graph.transitions.wrap_loop`, n = -1) enters on the step from the last
    frame to the first a cycle later; the clip's last step stands for it.

    Parameters
    ----------
    steps : (F,) float
        The target's ground steps, metres (the last entry unused).
    n : int
        The transition's frame n, -1 .. F - 2.

    Returns
    -------
    float
    """
    return float(steps[n] if n >= 0 else steps[len(steps) - 2])


def ready_frame(e: Transition, windows: bool = True) -> int:
    """The first frame of ``e``'s target at which the segment after it may leave or end: the
    frame its window's unblended last frame n + L lands on (n + 1, the entry frame, for L = 0 or
    without ``windows``). See the module docstring.

    Parameters
    ----------
    e : Transition
    windows : bool
        Whether the blend window must fit.

    Returns
    -------
    int
    """
    return e.n + (max(int(e.L), 1) if windows else 1)


def leave_frame(e: Transition, windows: bool = True) -> int:
    """The frame of ``e``'s source its window starts at, m - L (m without ``windows``): a
    segment may leave by ``e`` only if this is at or after the segment's ready frame.

    Parameters
    ----------
    e : Transition
    windows : bool
        Whether the blend window must fit.

    Returns
    -------
    int
    """
    return e.m - (int(e.L) if windows else 0)


def usable_transitions(frames: dict[str, int], transitions: list[Transition]) -> list[int]:
    """Indices of the transitions a path can take: both ends in known sequences, m a frame of
    the source and n + 1 a frame of the target (one that lands on a target's last frame leads
    nowhere; n = -1, an end-to-start loop, goes on at frame 0).

    Parameters
    ----------
    frames : dict of str to int
        Frame count of every sequence.
    transitions : list of Transition

    Returns
    -------
    list of int
        Indices into ``transitions``, in order.
    """
    return [
        k
        for k, e in enumerate(transitions)
        if e.source in frames
        and e.target in frames
        and 0 <= e.m < frames[e.source]
        and -1 <= e.n
        and e.n + 1 < frames[e.target]
    ]


def build_problem(
    frames: dict[str, int],
    steps: dict[str, np.ndarray],
    transitions: list[Transition],
    start: tuple[str, int],
    end: tuple[str, int],
    *,
    windows: bool = True,
) -> PathProblem:
    """The arrays of one interval: its state graph and position graph.

    Parameters
    ----------
    frames : dict of str to int
        Frame count F of every sequence.
    steps : dict of str to (F,) float
        Per sequence, the ground distance in metres from frame f to f + 1 (the last entry unused).
    transitions : list of Transition
        The graph's; those ``usable_transitions`` leaves out get states without arcs.
    start, end : (str, int)
        The key-frames (sequence, frame).
    windows : bool
        Whether a path may take a transition only where its blend window fits in the segments
        around it (module docstring); the state graph's arcs and finishes obey it.

    Returns
    -------
    PathProblem

    Raises
    ------
    NoPathError
        When a key-frame names an unknown sequence or a frame outside it.
    InputError
        When a sequence's ``steps`` has the wrong length or a transition cost is negative.
    """
    for key_frame in (start, end):
        check_key(frames, key_frame)
    for name in frames:
        if len(steps[name]) != frames[name]:
            raise InputError(f"steps of {name!r} has {len(steps[name])} entries for {frames[name]} frames")
    cost = np.array([float(e.cost) for e in transitions])
    if (cost < 0).any():
        raise InputError("transition costs must be non-negative")
    table = _state_table(frames, steps, transitions, start, cost, windows)
    states = _state_graph(table, end)
    pos = _position_graph(table, states, frames, transitions)
    return PathProblem(frames, table.cum, transitions, start, end, table.entry_dx, states, pos, windows)


@dataclass(frozen=True)
class _StateTable:
    """The states of one interval (state 0 the start key-frame, state 1 + k transition k's
    entry) and the transitions' exits, as :func:`build_problem` assembles its graphs from."""

    names: list[str]
    seq_of: dict[str, int]
    cum: dict[str, np.ndarray]  # per sequence, metres from frame 0 to each frame
    cost: np.ndarray  # (E,) per transition
    state_seq: np.ndarray  # (n_states,) sequence index, -1 for an unusable transition's state
    state_s0: np.ndarray  # (n_states,) the frame it enters at
    state_ready: np.ndarray  # (n_states,) the frame its segment may leave or end from
    exit_m: np.ndarray  # (E,) where each transition leaves
    exit_w: np.ndarray  # (E,) where its window starts
    entry_dx: np.ndarray  # (E,) metres of the step it enters on
    out_k: dict[int, np.ndarray]  # per sequence index, its usable out-transitions


def _state_table(frames, steps, transitions: list[Transition], start, cost: np.ndarray, windows: bool) -> _StateTable:
    """The states and exits of :func:`build_problem`'s interval."""
    cum = {s: np.concatenate([[0.0], np.cumsum(np.asarray(steps[s], np.float64)[:-1])]) for s in frames}
    names = list(frames)
    seq_of = {s: i for i, s in enumerate(names)}
    usable = usable_transitions(frames, transitions)
    n_states = 1 + len(transitions)
    state_seq = np.full(n_states, -1)
    state_s0 = np.zeros(n_states, np.int64)
    state_seq[0], state_s0[0] = seq_of[start[0]], start[1]
    # Per state the frame its segment may leave or end from (``ready_frame``; the start key-frame
    # for state 0); per transition where it leaves (m), where its window starts
    # (``leave_frame``) and the metres of the step n -> n + 1 it enters on.
    state_ready = state_s0.copy()
    exit_m = np.zeros(len(transitions), np.int64)
    exit_w = np.zeros(len(transitions), np.int64)
    entry_dx = np.zeros(len(transitions))
    for k in usable:
        e = transitions[k]
        state_seq[1 + k], state_s0[1 + k] = seq_of[e.target], e.n + 1
        state_ready[1 + k] = ready_frame(e, windows)
        exit_m[k], exit_w[k], entry_dx[k] = e.m, leave_frame(e, windows), entry_step(steps[e.target], e.n)
    # Out-transitions per sequence.
    out: dict[int, list[int]] = {i: [] for i in range(len(names))}
    for k in usable:
        out[seq_of[transitions[k].source]].append(k)
    out_k = {i: np.array(ks, np.int64) for i, ks in out.items()}
    return _StateTable(names, seq_of, cum, cost, state_seq, state_s0, state_ready, exit_m, exit_w, entry_dx, out_k)


def _state_graph(t: _StateTable, end: tuple[str, int]) -> StateGraph:
    """Every state's arcs (the usable exits of its segment) and its finish at ``end``."""
    ptr = [0]
    to, dt, dx, dc = [], [], [], []
    for s in range(len(t.state_seq)):
        i, s0 = int(t.state_seq[s]), int(t.state_s0[s])
        if i < 0:  # an unusable transition's state: no arcs
            ks = np.empty(0, np.int64)
            ms, along = ks, np.zeros(0)
        else:
            ks = t.out_k[i]
            ks = ks[(t.exit_m[ks] >= s0) & (t.exit_w[ks] >= t.state_ready[s])]
            ms = t.exit_m[ks]
            along = t.cum[t.names[i]][ms] - t.cum[t.names[i]][s0]
        to.append(1 + ks)
        dt.append(ms - s0 + 1)
        dx.append(along + t.entry_dx[ks])
        dc.append(t.cost[ks])
        ptr.append(ptr[-1] + len(ks))
    # Finishing, by the window rule: the end key-frame at or after the ready frame.
    ok = (t.state_seq == t.seq_of[end[0]]) & (t.state_s0 <= end[1]) & (t.state_ready <= end[1])
    fin_dt = np.where(ok, end[1] - t.state_s0 + 1, -1).astype(np.int64)
    fin_dx = np.where(ok, t.cum[end[0]][end[1]] - t.cum[end[0]][np.where(ok, t.state_s0, 0)], 0.0)
    return StateGraph(
        np.asarray(ptr, np.int64),
        np.concatenate(to),
        np.concatenate(dt),
        np.concatenate(dx),
        np.concatenate(dc),
        fin_dt,
        fin_dx,
    )


def _exit_groups(t: _StateTable):
    """Per sequence its exits grouped by frame, latest first: each group's frame, the group
    before it, its exits' span of ``ex_k`` (the transitions), and each state's first group."""
    grp_m: list[np.int64] = []
    grp_prev: list[int] = []
    grp_ptr: list[int] = [0]
    ex_list: list[np.int64] = []
    st_grp = np.full(len(t.state_seq), -1, np.int64)
    for i in range(len(t.names)):
        ks = t.out_k[i]
        ms = np.unique(t.exit_m[ks])[::-1]
        g0 = len(grp_m)
        for j, m in enumerate(ms):
            grp_m.append(m)
            grp_prev.append(g0 + j - 1 if j else -1)
            ex_list.extend(ks[t.exit_m[ks] == m])
            grp_ptr.append(len(ex_list))
        mine = np.flatnonzero(t.state_seq == i)
        # The first group a state may leave by is the one with the smallest m >= its ready
        # frame (>= s0; the window rule also needs m - L >= ready, which no suffix over m
        # expresses: the tables relax only that).
        n_at_or_after = np.searchsorted(-ms, -t.state_ready[mine], side="right")
        st_grp[mine] = np.where(n_at_or_after > 0, g0 + n_at_or_after - 1, -1)
    return grp_m, grp_prev, grp_ptr, np.asarray(ex_list, np.int64), st_grp


def _position_graph(t: _StateTable, states: StateGraph, frames, transitions: list[Transition]) -> PositionGraph:
    """The position graph: one position per distinct (sequence, entry frame, ready frame)."""
    # Position graph: per sequence its exits grouped by frame, latest first.
    grp_m, grp_prev, grp_ptr, ex_k, st_grp = _exit_groups(t)
    n_states = len(t.state_seq)
    state_seq, state_s0, cum = t.state_seq, t.state_s0, t.cum
    # States entering the same frame of the same sequence, ready at the same frame, have the
    # same completions: one position (table row) each; unusable transitions' states share a
    # dead row.
    base = max(frames.values()) + 1
    ready_off = np.clip(t.state_ready - state_s0, 0, base)  # 0 .. L - 1 (0 without windows)
    key = np.where(state_seq >= 0, (state_seq * base + state_s0) * (base + 1) + ready_off, -1)
    keys, st_pos = np.unique(key, return_inverse=True)
    first_state = np.zeros(len(keys), np.int64)
    first_state[st_pos[::-1]] = np.arange(n_states)[::-1]
    pos_cum = np.array([cum[t.names[state_seq[s]]][state_s0[s]] if state_seq[s] >= 0 else 0.0 for s in first_state])
    ex_x = np.array([cum[transitions[k].source][t.exit_m[k]] for k in ex_k]).reshape(-1) + t.entry_dx[ex_k]
    return PositionGraph(
        np.asarray(grp_m, np.int64),
        np.asarray(grp_prev, np.int64),
        np.asarray(grp_ptr, np.int64),
        st_pos[1 + ex_k].astype(np.int64),
        ex_x,
        t.cost[ex_k],
        st_grp[first_state],
        state_s0[first_state].astype(np.int64),
        pos_cum,
        states.fin_dt[first_state],
        states.fin_dx[first_state],
        st_pos.astype(np.int64),
        int(max(frames.values())) + 1,
    )


def path_cost(
    path_edges: list[int],
    frames: dict[str, int],
    steps: dict[str, np.ndarray],
    transitions: list[Transition],
    start: tuple[str, int],
    end: tuple[str, int],
    targets: Targets | None = None,
    *,
    windows: bool = True,
) -> tuple[float, int, float] | None:
    """C(P) of an explicit transition sequence by direct frame accounting (the module
    docstring), independent of every solver: the figures ``optimal_path`` reports and a
    reference for tests.

    Parameters
    ----------
    path_edges : list of int
        Indices into ``transitions``, in the order taken.
    frames, steps, transitions, start, end
        As for ``build_problem``.
    targets : Targets, optional
        The soft targets and their weights (default: none, so C(P) is the transition cost).
    windows : bool
        Whether every blend window must fit in its segments (module docstring).

    Returns
    -------
    (cost, frames, metres) : (float, int, float) or None
        None when the transitions do not make a path from ``start`` to ``end`` (or, with
        ``windows``, a window does not fit).
    """
    seq, s0 = start
    t = 0
    x = 0.0
    c = 0.0
    # Counted from the segments, not with ready_frame/leave_frame: the last frame of the
    # current segment the incoming window claims (its unblended end; none for the first).
    claimed = s0 - 1
    for k in path_edges:
        e = transitions[k]
        if e.source != seq or e.m < s0 or s0 >= frames[seq]:
            return None
        # The window's unblended first frame m - L lies in this segment, at or after the
        # incoming window's unblended last frame (two windows may share that one frame).
        if windows and (e.m - e.L < s0 or e.m - e.L < claimed):
            return None
        for f in range(s0, e.m):
            x += steps[seq][f]
        t += e.m - s0 + 1
        x += entry_step(steps[e.target], e.n)
        c += e.cost
        seq, s0 = e.target, e.n + 1
        claimed = s0 + e.L - 1  # frames n + 1 .. n + L are the window's
    if seq != end[0] or end[1] < s0 or s0 >= frames[seq]:
        return None
    if windows and end[1] < claimed:  # the end key-frame may be the window's unblended last frame
        return None
    for f in range(s0, end[1]):
        x += steps[seq][f]
    t += end[1] - s0 + 1
    d_cost, t_cost = (targets or Targets()).penalties(x, t)
    return c + d_cost + t_cost, t, x
