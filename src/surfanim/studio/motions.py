"""The studio's motion library: procedural poses with exactly known parameters.

Locomotion is planned from footsteps: each foot is planted for its stance phase at a point
beside the path (so it cannot slide), rolls from heel to toe about a fixed pivot, and swings
to the next plant; the legs reach their feet by two-bone IK and the pelvis is lowered where
a leg could not otherwise reach. Jumps are ballistic between a planted take-off and landing.
Every generator returns the pose and its ground truth: speed, turn rate, jump length and
height, and per-frame foot contacts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from surfanim.data.geometry import rotation_x, rotation_y
from surfanim.studio.skeleton import (
    REST_JOINTS,
    STAND_PELVIS_Y,
    J,
    apply,
    leg_reach_height,
)

G = 9.81
RJ = REST_JOINTS[0]
ANKLE_Y = RJ[J["ankle_l"]][1]
FOOT_HEEL = np.array([0.0, -ANKLE_Y, -0.05])  # ankle to the heel's ground contact, foot frame
FOOT_BALL = np.array([0.0, -ANKLE_Y, 0.175])  # ankle to the tip of the toes (heel-off pivot)
HIP_DROP = RJ[J["pelvis"]][1] - RJ[J["hip_l"]][1]
HIP_HALF_WIDTH = abs(RJ[J["hip_l"]][0])


@dataclass
class Motion:
    """One procedural motion of the studio.

    Attributes
    ----------
    name : str
        The motion's (and its sequence's) name.
    pose : dict
        Per-frame arrays of the skeleton's pose (see :mod:`surfanim.studio.skeleton`).
    truth : dict
        JSON-serialisable ground truth: ``motion`` (its kind), parameters such as ``speed``
        (m/s) or ``jump_length`` (m), and per-frame foot ``contacts``.
    """

    name: str
    pose: dict
    truth: dict = field(default_factory=dict)


def ease(x):
    """Smootherstep on [0, 1] (zero first and second derivatives at the ends).

    Parameters
    ----------
    x : array_like of float
        Clipped to [0, 1].

    Returns
    -------
    ndarray or float
        In [0, 1], same shape as ``x``.
    """
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def ramp(t, t0, t1):
    """Eased step from 0 at ``t0`` to 1 at ``t1`` (:func:`ease`).

    Parameters
    ----------
    t : array_like of float
        Times, seconds.
    t0, t1 : float
        Start and end of the step, seconds.

    Returns
    -------
    ndarray or float
        0 before ``t0``, 1 after ``t1``.
    """
    return ease((t - t0) / max(t1 - t0, 1e-9))


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return x
    r = int(3 * sigma) + 1
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    return np.convolve(np.pad(x, r, mode="edge"), k, mode="valid")


def _path(t: np.ndarray, speed: float, turn: float):
    """Ground path from the origin heading +z: positions (n, 3), headings (n,)."""
    heading = turn * t
    if abs(turn) < 1e-9:
        pos = np.stack([np.zeros_like(t), np.zeros_like(t), speed * t], 1)
    else:
        r = speed / turn
        pos = np.stack([r * (1 - np.cos(heading)), np.zeros_like(t), r * np.sin(heading)], 1)
    return pos, heading


def _foot_point(plant: np.ndarray, yaw: np.ndarray, pitch: np.ndarray, pivot_local: np.ndarray):
    """Ankle position when the foot, yawed and pitched, rests on the ground pivot ``plant``."""
    rot = rotation_y(yaw) @ rotation_x(pitch)
    return plant + apply(rot, -pivot_local)


def locomotion(
    name: str,
    *,
    speed: float,
    duration: float,
    fps: float,
    stride_freq: float,
    duty: float,
    turn_deg_s: float = 0.0,
    lift: float = 0.12,
    bob: float = 0.02,
    arm_swing: float = 0.35,
    elbow: float = 0.25,
    lean: float = 0.04,
    width: float = 0.09,
    run: bool = False,
) -> Motion:
    """A cyclic walk/jog/run at constant ``speed`` and turn rate along a planned path.

    Parameters
    ----------
    name : str
        The motion's name.
    speed : float
        Ground speed along the path, m/s.
    duration : float
        Seconds.
    fps : float
        Frames per second.
    stride_freq : float
        Gait cycles (two steps) per second, Hz.
    duty : float
        Fraction of a cycle each foot is planted, in (0, 1).
    turn_deg_s : float
        Turn rate, degrees per second; positive turns left (towards +x from +z).
    lift : float
        Height of the swinging ankle's arc, metres.
    bob : float
        Amplitude of the pelvis's vertical bob, metres.
    arm_swing : float
        Amplitude of the arm swing, radians.
    elbow : float
        Elbow flexion, radians (it varies over the cycle around this).
    lean : float
        Forward pitch of the torso, radians.
    width : float
        Sideways distance of each foot's plants from the path, metres.
    run : bool
        Run timing of the pelvis bob and a lower pelvis (``truth["motion"]`` is ``"run"``).

    Returns
    -------
    Motion
        Ground truth: ``speed``, ``turn_rate_deg_s``, ``stride_frequency``, ``duty_factor``,
        ``cycle_frames``, ``foot_strikes_s`` (seconds per foot) and per-frame ``contacts``.
    """
    n = int(round(duration * fps))
    t = np.arange(n) / fps
    gait = _Gait(speed, np.radians(turn_deg_s), stride_freq, duty, width, lift)
    pose: dict = {}
    contacts, strikes, phases = {}, {}, {}  # per side: stance (n,) bool, strike times, cycle phase (n,)
    for side, offset, sign in (("l", 0.0, 1.0), ("r", 0.5, -1.0)):
        ankle, yaw, pitch, contacts[side], strikes[side], phases[side] = _foot_track(gait, t, offset, sign, duration)
        pose[f"ankle_{side}"], pose[f"foot_yaw_{side}"], pose[f"foot_pitch_{side}"] = ankle, yaw, pitch
    ul = phases["l"]
    pelvis, pelvis_yaw, yaw_osc = _pelvis_track(gait, t, ul, pose, bob=bob, run=run)
    pose.update({"pelvis": pelvis, "yaw": pelvis_yaw})
    pose.update(_gait_upper_body(ul, yaw_osc, duty=duty, lean=lean, arm_swing=arm_swing, elbow=elbow))
    truth = {
        "motion": "run" if run else "walk",
        "speed": speed,
        "turn_rate_deg_s": turn_deg_s,
        "stride_frequency": stride_freq,
        "duty_factor": duty,
        "cycle_frames": fps / stride_freq,
        "foot_strikes_s": strikes,
        "contacts": {s: contacts[s].astype(int).tolist() for s in contacts},
    }
    return Motion(name, pose, truth)


@dataclass(frozen=True)
class _Gait:
    """A gait's timing and placement, as :func:`locomotion` takes them (``turn`` in rad/s)."""

    speed: float
    turn: float
    stride_freq: float
    duty: float
    width: float
    lift: float


#: Foot pitch at heel strike and at toe-off, radians.
_HS_PITCH, _TO_PITCH = -0.25, 0.7


def _foot_track(gait: _Gait, t: np.ndarray, offset: float, sign: float, duration: float):
    """One foot over times ``t``: ankle (n, 3), yaw and pitch (n,), stance (n,) bool, its heel
    strikes (seconds, within ``duration``) and its phase within the cycle (n,)."""
    n = len(t)
    stride_freq, duty = gait.stride_freq, gait.duty
    phase0 = 0.15  # start mid-gait, not at a standstill
    hs_pitch, to_pitch = _HS_PITCH, _TO_PITCH
    phase = stride_freq * t + phase0 - offset
    k = np.floor(phase)
    u = phase - k  # 0..1 within the cycle; stance is u < duty
    ks = np.arange(k.min() - 1, k.max() + 2)
    t_on = (ks - phase0 + offset) / stride_freq
    t_mid = t_on + 0.5 * duty / stride_freq
    mid_pos, mid_head = _path(t_mid, gait.speed, gait.turn)
    lat = np.stack([np.cos(mid_head), np.zeros_like(mid_head), -np.sin(mid_head)], 1)
    ankle_flat = mid_pos + sign * gait.width * lat
    ankle_flat[:, 1] = ANKLE_Y
    # Pivots of heel strike and toe-off, on the ground, for every plant.
    heel = ankle_flat + apply(rotation_y(mid_head), FOOT_HEEL)
    ball = ankle_flat + apply(rotation_y(mid_head), FOOT_BALL)
    idx = (k - ks[0]).astype(int)
    stance = u < duty
    su = np.clip(u / duty, 0, 1)
    # Stance: heel strike (rolls about the heel), flat, heel off (rolls about the ball).
    p_hs = hs_pitch * (1 - ramp(su, 0.0, 0.15))
    p_to = to_pitch * ramp(su, 0.55, 1.0)
    a_hs = _foot_point(heel[idx], mid_head[idx], p_hs, FOOT_HEEL)
    a_to = _foot_point(ball[idx], mid_head[idx], p_to, FOOT_BALL)
    ankle_stance = np.where((su < 0.15)[:, None], a_hs, np.where((su > 0.55)[:, None], a_to, ankle_flat[idx]))
    pitch_stance = np.where(su < 0.15, p_hs, np.where(su > 0.55, p_to, 0.0))
    # Swing: from this plant's toe-off to the next plant's heel strike.
    wu = np.clip((u - duty) / (1 - duty), 0, 1)
    start = _foot_point(ball[idx], mid_head[idx], np.full(n, to_pitch), FOOT_BALL)
    end = _foot_point(heel[idx + 1], mid_head[idx + 1], np.full(n, hs_pitch), FOOT_HEEL)
    s = ease(wu)
    swing = start + (end - start) * s[:, None]
    swing[:, 1] += gait.lift * np.sin(np.pi * wu) ** 1.5
    ankle = np.where(stance[:, None], ankle_stance, swing)
    pitch = np.where(stance, pitch_stance, to_pitch + (hs_pitch - to_pitch) * ease(wu))
    yaw = np.where(stance, mid_head[idx], mid_head[idx] + (mid_head[idx + 1] - mid_head[idx]) * s)
    on = t_on[(t_on >= 0) & (t_on < duration)]
    return ankle, yaw, pitch, stance, [float(x) for x in on], u


def _pelvis_track(gait: _Gait, t: np.ndarray, ul: np.ndarray, pose: dict, *, bob: float, run: bool):
    """The pelvis (n, 3) along the path (bobbing, swaying, low enough for both ankles of
    ``pose`` to be reached), its yaw (n,) and the yaw's oscillation about the heading (n,)."""
    duty = gait.duty
    pos, head = _path(t, gait.speed, gait.turn)
    lat = np.stack([np.cos(head), np.zeros_like(head), -np.sin(head)], 1)
    if run:
        vertical = -bob * np.cos(4 * np.pi * (ul - duty / 2))
    else:
        vertical = -bob * np.cos(4 * np.pi * ul)
    sway = (0.012 if run else 0.022) * np.cos(2 * np.pi * (ul - duty / 2))
    pelvis = pos + sway[:, None] * lat
    y_nominal = STAND_PELVIS_Y - (0.05 if run else 0.015) + vertical
    yaw_osc = -(0.10 if not run else 0.14) * np.cos(2 * np.pi * ul)
    pelvis_yaw = head + yaw_osc
    y = y_nominal.copy()
    for side, sign in (("l", 1.0), ("r", -1.0)):
        hip_xz = pelvis[:, [0, 2]] + sign * HIP_HALF_WIDTH * np.stack([np.cos(pelvis_yaw), -np.sin(pelvis_yaw)], 1)
        y = np.minimum(y, leg_reach_height(HIP_DROP, pose[f"ankle_{side}"], hip_xz))
    y = np.minimum(_smooth(y, 1.0), y + 0.004)
    pelvis[:, 1] = y
    return pelvis, pelvis_yaw, yaw_osc


def _gait_upper_body(ul: np.ndarray, yaw_osc: np.ndarray, *, duty: float, lean: float, arm_swing: float, elbow: float):
    """The torso's and arms' channels over the left foot's phase ``ul`` (n,)."""
    n = len(ul)
    return {
        "chest_yaw": -1.3 * yaw_osc,
        "lean": np.full(n, lean) + 0.02 * np.cos(4 * np.pi * ul),
        "pelvis_roll": 0.03 * np.cos(2 * np.pi * (ul - duty / 2)),
        "arm_swing_l": -arm_swing * np.cos(2 * np.pi * ul),
        "arm_swing_r": arm_swing * np.cos(2 * np.pi * ul),
        "elbow_l": elbow + 0.5 * elbow * (1 - np.cos(2 * np.pi * ul)) * 0.5,
        "elbow_r": elbow + 0.5 * elbow * (1 + np.cos(2 * np.pi * ul)) * 0.5,
        "arm_abduct_l": np.full(n, 0.04),
        "arm_abduct_r": np.full(n, 0.04),
    }


def _standing_feet(pose: dict, n: int, *, left=(0.0, 0.0), right=(0.0, 0.0)):
    for side, sign, shift in (("l", 1.0, left), ("r", -1.0, right)):
        a = np.tile(RJ[J[f"ankle_{side}"]], (n, 1)).astype(float)
        a[:, 0] += shift[0]
        a[:, 2] += shift[1]
        pose[f"ankle_{side}"] = a
        pose[f"foot_yaw_{side}"] = np.full(n, 0.06 * sign)
        pose[f"foot_pitch_{side}"] = np.zeros(n)


def idle(name: str, *, duration: float, fps: float) -> Motion:
    """Standing in place, swaying and breathing.

    Parameters
    ----------
    name, duration, fps : str, float, float
        As :func:`locomotion`.

    Returns
    -------
    Motion
        Ground truth ``motion = "stand"``, speed 0, both feet always in contact.
    """
    n = int(round(duration * fps))
    t = np.arange(n) / fps
    pose: dict = {}
    _standing_feet(pose, n)
    sway = 0.018 * np.sin(2 * np.pi * 0.22 * t)
    breathe = 0.004 * np.sin(2 * np.pi * 0.3 * t)
    pose.update(
        {
            "pelvis": np.stack(
                [
                    sway,
                    STAND_PELVIS_Y - 0.012 + breathe + 0.004 * np.cos(4 * np.pi * 0.22 * t),
                    0.004 * np.sin(2 * np.pi * 0.13 * t),
                ],
                1,
            ),
            "yaw": 0.03 * np.sin(2 * np.pi * 0.11 * t),
            "chest_yaw": 0.04 * np.sin(2 * np.pi * 0.17 * t + 1.0),
            "lean": 0.01 + 0.01 * np.sin(2 * np.pi * 0.3 * t),
            "pelvis_roll": -0.02 * np.sin(2 * np.pi * 0.22 * t),
            "head_nod": 0.05 * np.sin(2 * np.pi * 0.19 * t + 0.5),
            "arm_swing_l": 0.03 * np.sin(2 * np.pi * 0.22 * t),
            "arm_swing_r": -0.03 * np.sin(2 * np.pi * 0.22 * t),
            "elbow_l": np.full(n, 0.15),
            "elbow_r": np.full(n, 0.15),
            "arm_abduct_l": np.full(n, 0.05),
            "arm_abduct_r": np.full(n, 0.05),
        }
    )
    truth = {"motion": "stand", "speed": 0.0, "contacts": {"l": [1] * n, "r": [1] * n}}
    return Motion(name, pose, truth)


def jump(name: str, *, length: float, height: float, fps: float) -> Motion:
    """A standing jump: crouch, take off, ballistic flight, land, recover.

    Parameters
    ----------
    length : float
        Distance from the take-off plant to the landing plant, metres (0 jumps in place).
    height : float
        Rise of the pelvis in flight, metres.
    name, fps : str, float
        As :func:`locomotion`.

    Returns
    -------
    Motion
        Ground truth: ``jump_length``, ``jump_height``, ``takeoff_frame``,
        ``landing_frame``, ``flight_time_s`` and per-frame ``contacts``.
    """
    t_flight = 2 * np.sqrt(2 * height / G)
    phases = [
        ("stand", 0.4),
        ("crouch", 0.45),
        ("push", 0.18),
        ("flight", t_flight),
        ("land", 0.22),
        ("recover", 0.5),
        ("stand2", 0.35),
    ]
    edges = np.cumsum([0.0] + [d for _, d in phases])
    T = {p: (edges[i], edges[i + 1]) for i, (p, _) in enumerate(phases)}
    n = int(round(edges[-1] * fps)) + 1
    t = np.arange(n) / fps
    pose: dict = {"pelvis": _jump_pelvis(t, T, t_flight, length, height)}
    t0, t1 = T["flight"]
    tau = np.clip(t - t0, 0, t_flight)
    # Feet: planted until take-off (heels rise during the push), tucked in flight, planted at landing.
    for side, sign in (("l", 1.0), ("r", -1.0)):
        a0 = RJ[J[f"ankle_{side}"]].astype(float)
        ball0 = a0 + FOOT_BALL
        pitch = 0.6 * ramp(t, T["push"][0] + 0.05, T["push"][1])
        a_push = _foot_point(np.tile(ball0, (n, 1)), np.zeros(n), pitch, FOOT_BALL)
        fu = np.clip(tau / t_flight, 0, 1)
        start = _foot_point(ball0[None], np.zeros(1), np.array([0.6]), FOOT_BALL)[0]
        end = a0 + np.array([0.0, 0.0, length])
        fl = start + (end - start) * ease(fu)[:, None]
        fl[:, 1] += (0.12 + 0.5 * height) * np.sin(np.pi * fu) ** 0.8
        ankle = np.where((t < t0)[:, None], a_push, np.where((t <= t1)[:, None], fl, np.tile(end, (n, 1))))
        pose[f"ankle_{side}"] = ankle
        pose[f"foot_yaw_{side}"] = np.full(n, 0.06 * sign)
        pose[f"foot_pitch_{side}"] = np.where(t < t0, pitch, np.where(t <= t1, 0.6 * (1 - ease(fu)), 0.0))
    pose.update(_jump_upper_body(t, T, t_flight))
    contact = ((t < t0) | (t > t1)).astype(int).tolist()
    truth = {
        "motion": "jump",
        "jump_length": length,
        "jump_height": height,
        "takeoff_frame": int(np.floor(t0 * fps)),
        "landing_frame": int(np.ceil(t1 * fps)),
        "flight_time_s": t_flight,
        "contacts": {"l": contact, "r": contact},
    }
    return Motion(name, pose, truth)


def _jump_pelvis(t: np.ndarray, T: dict, t_flight: float, length: float, height: float) -> np.ndarray:
    """The pelvis (n, 3) of a jump over times ``t`` with phases ``T`` (name -> (start, end) s):
    down in the crouch, ballistic in flight, absorbing the landing."""
    n = len(t)
    t0, t1 = T["flight"]
    y0 = STAND_PELVIS_Y - 0.012
    crouch = 0.20 + 0.15 * height
    vy = G * t_flight / 2
    tau = np.clip(t - t0, 0, t_flight)
    y = np.where(t < T["crouch"][1], y0 - crouch * ramp(t, *T["crouch"]), y0 - crouch * (1 - ramp(t, *T["push"])))
    y = np.where((t >= t0) & (t <= t1), y0 + vy * tau - 0.5 * G * tau**2, y)
    land_depth = 0.15 + 0.15 * height
    after = t > t1
    y = np.where(after, y0 - land_depth * ramp(t, *T["land"]) * (1 - ramp(t, *T["recover"])), y)
    z_back = -0.06 * min(length, 1.0)
    z = z_back * ramp(t, *T["crouch"]) * (1 - ramp(t, *T["push"]))
    z = np.where((t >= t0) & (t <= t1), length * tau / t_flight, z)
    z = np.where(after, length + 0.06 * min(length, 1.0) * ramp(t, *T["land"]) * (1 - ramp(t, *T["recover"])), z)
    return np.stack([np.zeros(n), y, z], 1)


def _jump_upper_body(t: np.ndarray, T: dict, t_flight: float) -> dict:
    """The torso's and arms' channels of a jump: arms back in the crouch, swung up through the
    take-off."""
    n = len(t)
    t0, t1 = T["flight"]
    after = t > t1
    swing = (
        -0.7 * ramp(t, *T["crouch"])
        + 2.1 * ramp(t, T["push"][0], t0 + 0.3 * t_flight)
        - 1.4 * ramp(t, t0 + 0.3 * t_flight, T["land"][1])
        - 0.0 * after
    )
    swing = np.where(after, 0.0 + (1 - ramp(t, *T["recover"])) * 0.2, swing)
    return {
        "yaw": np.zeros(n),
        "lean": 0.05
        + 0.35 * ramp(t, *T["crouch"]) * (1 - ramp(t, *T["push"]))
        + 0.25 * ramp(t, *T["land"]) * (1 - ramp(t, *T["recover"])),
        "arm_swing_l": swing,
        "arm_swing_r": swing,
        "elbow_l": 0.2 + 0.3 * ramp(t, *T["push"]) * (1 - ramp(t, *T["recover"])),
        "elbow_r": 0.2 + 0.3 * ramp(t, *T["push"]) * (1 - ramp(t, *T["recover"])),
        "arm_abduct_l": np.full(n, 0.08),
        "arm_abduct_r": np.full(n, 0.08),
    }


def _arm_targets(n: int, keys: list[tuple[float, np.ndarray]], t: np.ndarray) -> np.ndarray:
    """Piecewise eased interpolation of ``(time, offset)`` keys, ``(n, 3)``."""
    out = np.tile(keys[0][1], (n, 1)).astype(float)
    for (ta, a), (tb, b) in zip(keys[:-1], keys[1:], strict=False):
        s = ramp(t, ta, tb)[:, None]
        inside = (t >= ta)[:, None]
        out = np.where(inside, a + (b - a) * s, out)
    return out


def _chest_point(pose: dict, offset: np.ndarray) -> np.ndarray:
    """World position of a chest-frame offset given the torso part of ``pose``."""
    from surfanim.studio.skeleton import joint_positions

    joints, axes = joint_positions(pose)
    fwd, lat = axes["chest_fwd"], axes["chest_lat"]
    up = np.cross(fwd, lat)
    return joints[:, J["chest"]] + offset[:, :1] * lat + offset[:, 1:2] * up + offset[:, 2:3] * fwd


def hit(name: str, *, fps: float) -> Motion:
    """A right straight punch from a standing guard.

    Parameters
    ----------
    name, fps : str, float
        As :func:`locomotion`; the punch lasts 2.6 s, ``round(2.6 * fps)`` frames.

    Returns
    -------
    Motion
        Ground truth includes ``punch_frame``, the frame of full extension.
    """
    duration = 2.6
    n = int(round(duration * fps))
    t = np.arange(n) / fps
    pose: dict = {}
    _standing_feet(pose, n, left=(0.0, 0.06), right=(0.0, -0.06))
    twist = 0.45 * ramp(t, 1.05, 1.22) * (1 - ramp(t, 1.42, 1.9)) - 0.12 * ramp(t, 0.85, 1.05) * (
        1 - ramp(t, 1.05, 1.2)
    )
    pose.update(
        {
            "pelvis": np.stack(
                [
                    np.zeros(n),
                    STAND_PELVIS_Y - 0.02 - 0.03 * ramp(t, 0.4, 0.8) * (1 - ramp(t, 1.9, 2.3)),
                    0.05 * ramp(t, 1.05, 1.22) * (1 - ramp(t, 1.42, 1.9)),
                ],
                1,
            ),
            "yaw": 0.5 * twist,
            "chest_yaw": twist,
            "lean": 0.03 + 0.08 * ramp(t, 1.05, 1.22) * (1 - ramp(t, 1.42, 1.9)),
            "head_nod": np.full(n, 0.05),
        }
    )
    rest_l = RJ[J["wrist_l"]] - RJ[J["chest"]]
    rest_r = RJ[J["wrist_r"]] - RJ[J["chest"]]
    guard_l = np.array([0.10, 0.20, 0.22])
    guard_r = np.array([-0.11, 0.18, 0.20])
    wind_r = np.array([-0.13, 0.14, 0.12])
    punch_r = np.array([-0.02, 0.20, 0.60])
    left = _arm_targets(n, [(0.0, rest_l), (0.4, rest_l), (0.85, guard_l), (1.9, guard_l), (2.35, rest_l)], t)
    right = _arm_targets(
        n,
        [
            (0.0, rest_r),
            (0.4, rest_r),
            (0.85, guard_r),
            (1.05, wind_r),
            (1.22, punch_r),
            (1.42, punch_r),
            (1.9, guard_r),
            (2.35, rest_r),
        ],
        t,
    )
    pose["wrist_l"] = _chest_point(pose, left)
    pose["wrist_r"] = _chest_point(pose, right)
    punch_frame = int(round(1.22 * fps))
    truth = {"motion": "hit", "speed": 0.0, "punch_frame": punch_frame, "contacts": {"l": [1] * n, "r": [1] * n}}
    return Motion(name, pose, truth)


def wave(name: str, *, fps: float) -> Motion:
    """Standing, waving the right hand above the shoulder.

    Parameters
    ----------
    name, fps : str, float
        As :func:`locomotion`; the wave lasts 4 s, ``round(4 * fps)`` frames.

    Returns
    -------
    Motion
        Ground truth includes ``wave_frequency`` (1.4 Hz).
    """
    duration = 4.0
    n = int(round(duration * fps))
    t = np.arange(n) / fps
    pose: dict = {}
    _standing_feet(pose, n)
    pose.update(
        {
            "pelvis": np.stack(
                [0.015 * np.sin(2 * np.pi * 0.25 * t), np.full(n, STAND_PELVIS_Y - 0.012), np.zeros(n)], 1
            ),
            "yaw": np.zeros(n),
            "chest_yaw": 0.05 * np.sin(2 * np.pi * 1.4 * t) * ramp(t, 0.6, 1.0),
            "lean": np.full(n, 0.0),
            "head_nod": np.full(n, -0.05),
            "arm_swing_l": np.zeros(n),
            "elbow_l": np.full(n, 0.15),
            "arm_abduct_l": np.full(n, 0.05),
        }
    )
    rest_r = RJ[J["wrist_r"]] - RJ[J["chest"]]
    up = np.array([-0.36, 0.42, 0.10])
    base = _arm_targets(n, [(0.0, rest_r), (0.3, rest_r), (0.9, up), (3.1, up), (3.7, rest_r)], t)
    amount = ramp(t, 0.8, 1.1) * (1 - ramp(t, 2.9, 3.2))
    base[:, 0] += 0.11 * np.sin(2 * np.pi * 1.4 * (t - 0.8)) * amount
    pose["wrist_r"] = _chest_point(pose, base)
    truth = {"motion": "wave", "speed": 0.0, "wave_frequency": 1.4, "contacts": {"l": [1] * n, "r": [1] * n}}
    return Motion(name, pose, truth)


def extra_motions(fps: float = 25.0) -> list[Motion]:
    """Motions the studio performs only when named (``build_studio(motions=[...])``): the
    turning jogs that, with the walks and turning walks, span a 2-D speed x direction space.

    Parameters
    ----------
    fps : float
        Frames per second of every motion.

    Returns
    -------
    list of Motion
        ``jog_turn_left`` and ``jog_turn_right``: the jog turning at +-30 deg/s.
    """
    return [
        locomotion("jog_turn_left", duration=6.0, fps=fps, turn_deg_s=30.0, **JOG),
        locomotion("jog_turn_right", duration=6.0, fps=fps, turn_deg_s=-30.0, **JOG),
    ]


#: The jog's gait, shared by the jog and the turning jogs.
JOG: dict[str, Any] = dict(
    speed=2.5,
    stride_freq=1.34,
    duty=0.40,
    lift=0.17,
    bob=0.035,
    arm_swing=0.5,
    elbow=1.2,
    lean=0.09,
    width=0.07,
    run=True,
)


def motion_library(fps: float = 25.0) -> list[Motion]:
    """The default motions of the studio, each with its ground truth.

    Parameters
    ----------
    fps : float
        Frames per second of every motion.

    Returns
    -------
    list of Motion
        Stand, five speeds of walk to run, left and right turns, four jumps, a punch and a
        wave.
    """
    walk: dict[str, Any] = dict(duty=0.61, lift=0.11, bob=0.018, arm_swing=0.32, elbow=0.22, lean=0.03, width=0.09)
    return [
        idle("stand", duration=4.0, fps=fps),
        locomotion("walk_slow", speed=0.8, duration=4.8, fps=fps, stride_freq=0.84, **walk),
        locomotion("walk", speed=1.3, duration=4.2, fps=fps, stride_freq=0.96, **walk),
        locomotion(
            "walk_fast", speed=1.8, duration=3.7, fps=fps, stride_freq=1.08, **{**walk, "duty": 0.58, "arm_swing": 0.42}
        ),
        locomotion("jog", duration=3.0, fps=fps, **JOG),
        locomotion(
            "run",
            speed=3.5,
            duration=2.6,
            fps=fps,
            stride_freq=1.46,
            duty=0.33,
            lift=0.24,
            bob=0.045,
            arm_swing=0.7,
            elbow=1.45,
            lean=0.14,
            width=0.06,
            run=True,
        ),
        locomotion("walk_turn_left", speed=1.3, duration=6.0, fps=fps, stride_freq=0.96, turn_deg_s=30.0, **walk),
        locomotion("walk_turn_right", speed=1.3, duration=6.0, fps=fps, stride_freq=0.96, turn_deg_s=-30.0, **walk),
        jump("jump_short", length=0.5, height=0.20, fps=fps),
        jump("jump_long", length=1.1, height=0.30, fps=fps),
        jump("jump_low", length=0.0, height=0.18, fps=fps),
        jump("jump_high", length=0.0, height=0.42, fps=fps),
        hit("hit", fps=fps),
        wave("wave", fps=fps),
    ]
