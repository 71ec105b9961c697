"""A starting spaces file from the database itself: ``surfanim spaces DB -o spaces.json``.

Every 4D sequence is measured: its cycle (:func:`~surfanim.parametric.motion.find_cycle`, one-cycle
clips included), the speed and turn rate of its root, whether it is in place, how high its
centroid rises and how far it goes, and how much its body moves. For an in-place cycle (a
game clip) the speed it *would* travel at is estimated from its feet: in the local frame a
planted foot slides backwards at the body's speed (on the studio's walks and runs this reads
4-5 % below the truth). Then:

- **rest**: a cycle that goes nowhere and whose feet stay put; the one whose body moves
  least is the ``idle`` space (the start);
- **locomotion**: cycles that travel (or whose feet say they would) and turn less than
  ``TURNING_DEG_S``, ordered by speed: one ``speed`` space, measured when every source moves,
  annotated (``"parameters": {"speed": [...]}``) when some are in place;
- **turn**: moving cycles that turn, with the straight one nearest their speed: a
  ``direction`` space;
- **actions**: everything else (jumps, punches, waves, other rest cycles that move their
  body) one clip space each, ``"cyclic": false``.

Links join idle and locomotion, locomotion and turn, and every action to both idle and
locomotion; the first nine actions get the viewer's keys 1-9. The file also holds what was measured (``"measured"``, ignored when read), so a
user sees why each sequence went where it did and edits the few values that are wrong.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

__all__ = ["measure_sequence", "suggest_layout"]

#: A cycle travels (or its feet say it would) at this speed or more, m/s.
MOVING_SPEED = 0.3
#: A travelling cycle turning faster than this is a turn, deg/s.
TURNING_DEG_S = 10.0
#: A clip whose centroid rises this much above its start is a jump, metres.
JUMP_RISE = 0.15
#: Feet "stay put" below this sliding speed, m/s.
STILL_FEET = 0.3
#: An in-place cycle is a gait when its planted feet slide one way at least this consistently
#: (:func:`foot_slide`).
GAIT_CONSISTENCY = 0.6
#: Height fraction above the lowest vertex that counts as touching the floor.
CONTACT_FRACTION = 0.02


def foot_slide(local: np.ndarray, fps: float) -> tuple[float, float, np.ndarray]:
    """How the vertices on the floor slide, in the local (root-removed) frame.

    Parameters
    ----------
    local : (F, V, 3) float
        Local poses (``surfanim.parametric.motion.local_poses``), metres, y up.
    fps : float
        Frames per second.

    Returns
    -------
    speed : float
        Median sliding speed, m/s (0 when no vertex stays on the floor for two frames).
    consistency : float
        |mean sliding velocity| / mean sliding speed, in [0, 1]: near 1 when a planted foot
        slides one way, as in locomotion; low for the shuffles of a punch or a landing.
    direction : (2,) float
        Unit (x, z) the feet slide towards (a walker faces the other way); zeros without
        contact.
    """
    v = np.asarray(local, np.float64)
    y = v[..., 1]
    # Stance frames: the lowest point is near the clip's floor (a low percentile of the frames'
    # lowest points, so one vertex through the floor does not set it); in a run's flight it is
    # not. In them, the vertices near that frame's lowest point are the planted sole.
    band = CONTACT_FRACTION * float(np.ptp(y, axis=1).mean())
    lowest = y.min(1, keepdims=True)
    stance = lowest < float(np.percentile(lowest, 10)) + 3 * band
    near = (y < lowest + band) & stance
    both = near[:-1] & near[1:]  # on the floor at both ends of the step
    rows = both.any(1)
    if not rows.any():
        return 0.0, 0.0, np.zeros(2)
    step = np.diff(v[..., [0, 2]], axis=0)[rows] * fps  # (F', V, 2) m/s
    w = both[rows][..., None]
    per_frame = (step * w).sum(1) / w.sum(1)  # mean velocity of the contact vertices, per frame
    speed = float(np.median(np.linalg.norm(per_frame, axis=1)))
    mean = per_frame.mean(0)
    consistency = float(np.linalg.norm(mean) / max(np.linalg.norm(per_frame, axis=1).mean(), 1e-12))
    return speed, consistency, mean / max(float(np.linalg.norm(mean)), 1e-12)


def measure_sequence(seq) -> dict[str, Any]:
    """What :func:`suggest_layout` decides on, measured on one 4D sequence.

    Parameters
    ----------
    seq : MeshSequence
        One connectivity (4D video).

    Returns
    -------
    dict
        ``frames``, ``fps``, ``cycle_frames`` (None when the clip holds no cycle),
        ``one_cycle``, ``speed`` (root, m/s), ``turn_deg_s``, ``in_place``, ``foot_speed``
        (m/s), ``foot_consistency`` and ``forward`` (:func:`foot_slide`), ``rise`` (peak centroid
        height above the first frame, m), ``length`` (net ground displacement, m) and
        ``body_motion`` (mean local vertex speed, m/s; None for a clip of one frame).
    """
    from surfanim.data.geometry import root_steps
    from surfanim.parametric.motion import cycle_turn, find_cycle, headings, local_poses, root_motion, trunk_weights
    from surfanim.parametric.space import FORWARD
    from surfanim.tolerances import IN_PLACE_SPEED

    v = np.asarray(seq.vertices, np.float64)
    fps = float(seq.fps)
    ground, heading = root_motion(v, v[0])
    local = local_poses(v, ground, heading)
    try:
        cycle: float | None = find_cycle(local, fps)
    except ValueError:
        cycle = None
    seconds = max(seq.n_frames - 1, 1) / fps
    # The turn over whole cycles of the trunk's heading: from the first frame to the last the
    # heading also swings with the gait (a run's torso twist), which is no turn.
    trunk = headings(v, v[0], trunk_weights(v))
    turn = float(cycle_turn(trunk, cycle) / (cycle / fps) if cycle else (trunk[-1] - trunk[0]) / seconds)
    centroids = v.mean(1)
    speed = float(root_steps(centroids, fps).sum()) / seconds
    lv = np.asarray(local, np.float64)
    in_place = speed < IN_PLACE_SPEED
    # An in-place clip needs no root removed; removing its heading would turn with the torso's
    # twist (a run's), and swing the planted feet with it.
    slide = foot_slide(v if in_place else lv, fps)
    # The feet slide backwards: the character faces the other way (snapped to an axis).
    axes = {k: np.asarray(a) for k, a in FORWARD.items()}
    forward = max(axes, key=lambda k: float(-slide[2] @ axes[k]))
    return {
        "frames": int(seq.n_frames),
        "fps": fps,
        "cycle_frames": None if cycle is None else round(cycle, 2),
        "one_cycle": cycle is not None and cycle >= seq.n_frames - 1 - 1e-9,
        "speed": round(speed, 3),
        "turn_deg_s": round(float(np.degrees(turn)), 2),
        "in_place": in_place,
        "foot_speed": round(slide[0], 3),
        "foot_consistency": round(slide[1], 3),
        "forward": forward,
        "rise": round(float(centroids[:, 1].max() - centroids[0, 1]), 3),
        "length": round(float(np.linalg.norm(ground[-1] - ground[0])), 3),
        # One frame (a T-pose) has no motion to measure: null in the file (strict JSON, no NaN).
        "body_motion": (
            round(float(np.linalg.norm(np.diff(lv, axis=0), axis=-1).mean()) * fps, 3) if len(lv) > 1 else None
        ),
    }


def _space_name(name: str, taken: set[str]) -> str:
    """A space name from a sequence name: lower case, words joined by ``_``, unique."""
    base = re.sub(r"[^0-9a-zA-Z]+", "_", name).strip("_").lower() or "space"
    out, i = base, 2
    while out in taken:
        out, i = f"{base}_{i}", i + 1
    return out


def suggest_layout(measured: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """A spaces file (``surfanim.parametric.build``'s layout) from per-sequence measurements.

    Parameters
    ----------
    measured : dict of str to dict
        Sequence name -> :func:`measure_sequence`, in database order.

    Returns
    -------
    dict
        ``{"spaces", "links", "start", "measured"}``; each entry of ``measured`` gains
        ``"role"`` (rest, idle, locomotion, turn, action, or ``"left out: one frame"`` for a
        single pose, which no space can play) and ``"space"`` (None when left out).

    Raises
    ------
    InputError
        No sequence to build a space from.
    """
    from surfanim.errors import InputError

    if not measured:
        raise InputError("no 4D sequence to build parametric spaces from (3D video has no vertex correspondence)")
    poses = {n: dict(m, role="left out: one frame", space=None) for n, m in measured.items() if m["frames"] < 2}
    if len(poses) == len(measured):
        raise InputError(
            f"no sequence of two frames or more to build parametric spaces from ({', '.join(poses)}: one frame each)"
        )
    info = {n: dict(m) for n, m in measured.items() if n not in poses}
    cyclic = {n for n, m in info.items() if m["cycle_frames"] is not None}
    rest = [n for n in cyclic if info[n]["in_place"] and info[n]["foot_speed"] < STILL_FEET]
    moving = [n for n in cyclic if n not in rest and _travels(info[n]) >= MOVING_SPEED and _steps_along(info[n])]
    turning = [n for n in moving if not info[n]["in_place"] and abs(info[n]["turn_deg_s"]) >= TURNING_DEG_S]
    straight = sorted((n for n in moving if n not in turning), key=lambda n: _travels(info[n]))
    idle = min(rest, key=lambda n: info[n]["body_motion"]) if rest else None
    spaces: dict[str, Any] = {}
    links: list[list[str]] = []
    if idle is not None:
        spaces["idle"] = {"sources": [idle]}
        info[idle].update(role="idle", space="idle")
    kept: list[str] = []
    for n in straight:  # speeds must increase along the space: near-equal ones are left out
        if not kept or _travels(info[n]) > 1.05 * _travels(info[kept[-1]]):
            kept.append(n)
    if kept:
        spaces["locomotion"] = _locomotion_space(info, kept)
        for n in kept:
            info[n].update(role="locomotion", space="locomotion")
        if idle is not None:
            links.append(["idle", "locomotion"])
    order = _turn_sources(info, turning, kept) if turning and kept else None
    if order is not None:
        spaces["turn"] = {"sources": order, "parameter": "direction"}
        links.append(["locomotion", "turn"])
        for n in turning:
            info[n].update(role="turn", space="turn")
    _add_clip_spaces(info, rest, spaces, links)
    start = "idle" if "idle" in spaces else next(iter(spaces))
    info = {n: info.get(n) or poses[n] for n in measured}  # database order, the poses left out included
    return {"spaces": spaces, "links": links, "start": start, "measured": info}


def _travels(m: dict[str, Any]) -> float:
    """The speed it goes at, or would go at by its feet."""
    return m["speed"] if not m["in_place"] else m["foot_speed"]


def _steps_along(m: dict[str, Any]) -> bool:
    """A gait: no jump, and in place the planted feet slide one way."""
    return m["rise"] < JUMP_RISE and (not m["in_place"] or m["foot_consistency"] >= GAIT_CONSISTENCY)


def _locomotion_space(info: dict[str, dict[str, Any]], kept: list[str]) -> dict[str, Any]:
    """The locomotion space of the gaits ``kept`` (speeds increasing)."""
    space: dict[str, Any] = {"sources": kept}
    if any(info[n]["in_place"] for n in kept):  # game clips: the feet say how fast
        space["parameters"] = {"speed": [round(_travels(info[n]), 2) for n in kept]}
        facing = {info[n]["forward"] for n in kept if info[n]["in_place"]}
        if facing != {"+z"} and len(facing) == 1:
            space["forward"] = facing.pop()
    elif len(kept) > 1:
        space["parameter"] = "speed"
    else:
        space["parameters"] = {"speed": [round(info[kept[0]]["speed"], 2)]}
    return space


def _turn_sources(info: dict[str, dict[str, Any]], turning: list[str], kept: list[str]) -> list[str] | None:
    """The turn space's sources, turn rates increasing through the straight gait nearest their
    speed; None where that gait is in place or two rates tie."""
    ref = min(kept, key=lambda n: abs(_travels(info[n]) - np.mean([info[t]["speed"] for t in turning])))
    if info[ref]["in_place"]:
        return None
    order = sorted([*turning, ref], key=lambda n: info[n]["turn_deg_s"] if n != ref else 0.0)
    rates = [info[n]["turn_deg_s"] if n != ref else 0.0 for n in order]
    return order if all(b > a for a, b in zip(rates, rates[1:], strict=False)) else None


def _add_clip_spaces(
    info: dict[str, dict[str, Any]], rest: list[str], spaces: dict[str, Any], links: list[list[str]]
) -> None:
    """A clip space for every sequence in no space yet, linked from idle and locomotion."""
    for n in info:
        if "space" in info[n]:
            continue
        name = _space_name(n, set(spaces))
        spaces[name] = {"sources": [n], "cyclic": False}
        clips = sum(1 for d in spaces.values() if d.get("cyclic") is False)
        if clips <= 9:  # the viewer plays the first nine clips on keys 1-9
            spaces[name]["keys"] = {f"Digit{clips}": 1}
        kind = "jump" if info[n]["rise"] >= JUMP_RISE else "action"
        info[n].update(role=kind if n not in rest else "rest (body moves: an action)", space=name)
        links += [[a, name] for a in ("idle", "locomotion") if a in spaces]


#: Clip names that say "a gait" (game and mocap libraries name them so).
GAIT_NAME = re.compile(r"walk|run|jog|sprint|trot|gallop|strafe", re.IGNORECASE)


def layout_notes(layout: dict[str, Any]) -> list[str]:
    """What a user should check in a suggested layout: gaits by name the feet could not time.

    Parameters
    ----------
    layout : dict
        :func:`suggest_layout`'s result.

    Returns
    -------
    list of str
        One line per sequence to look at.
    """
    notes = []
    for name, m in layout["measured"].items():
        if m.get("role") == "left out: one frame":
            notes.append(f"{name} is one frame (a pose, no motion): no space can play it, left out")
        if m.get("role") in ("action", "rest (body moves: an action)") and m["cycle_frames"] and GAIT_NAME.search(name):
            notes.append(
                f"{name} is named like a gait, but its feet do not slide one way (consistency "
                f"{m['foot_consistency']:.2f}) to say how fast: if it is one, move it into spaces.locomotion "
                "with its speed in parameters.speed"
            )
    return notes


def suggest_for_store(store, *, progress=None) -> tuple[dict[str, Any], list[str]]:
    """:func:`suggest_layout` for every 4D sequence of one connectivity in a store.

    Parameters
    ----------
    store : Store
    progress : callable, optional
        ``progress(done, total)`` per sequence.

    Returns
    -------
    layout : dict
    notes : list of str
        Sequences left out and why.
    """
    from surfanim.data.store import characters

    entries = store.entries
    who = characters(entries)
    four_d = [e for e in entries if e.consistent_topology]
    notes = [f"{e.name}: 3D video (no vertex correspondence), left out" for e in entries if e not in four_d]
    main = who[four_d[0].name] if four_d else None
    measured = {}
    for i, e in enumerate(four_d):
        if who[e.name] != main:
            notes.append(f"{e.name}: another character than {four_d[0].name} (parametric blends need one), left out")
        else:
            measured[e.name] = measure_sequence(store.load_sequence(e.name))
        if progress is not None:
            progress(i + 1, len(four_d))
    layout = suggest_layout(measured)
    return layout, notes + layout_notes(layout)
