"""The studio's skeleton: joints, bones, and poses built from a few high-level angles.

A pose is a dict of per-frame arrays (``F`` frames):

* ``pelvis (F, 3)`` position, ``yaw (F,)`` heading of the pelvis (radians about y, 0 = +z),
  ``chest_yaw (F,)`` relative twist of the chest, ``lean (F,)`` forward pitch of the torso;
* ``ankle_l``, ``ankle_r (F, 3)`` ankle targets, ``foot_yaw_l/_r (F,)``,
  ``foot_pitch_l/_r (F,)`` (positive lifts the heel) about ``pivot_l/_r (F, 3)``;
* arms either as angles (``arm_swing_l/_r``, ``elbow_l/_r``, ``arm_abduct_l/_r``)
  or as wrist targets (``wrist_l/_r (F, 3)``) solved by two-bone IK.

:func:`joint_positions` turns that into world positions of every joint, and
:func:`bone_frames` into one rigid transform per bone, which skin the mesh.
"""

from __future__ import annotations

import numpy as np

from surfanim.data.geometry import rotation_x, rotation_y, rotation_z

# Rest skeleton (metres, y up, facing +z; the character's left is +x). Height 1.75 m.
REST = {
    "pelvis": (0.0, 0.95, 0.0),
    "spine": (0.0, 1.10, -0.005),
    "chest": (0.0, 1.30, -0.01),
    "neck": (0.0, 1.50, -0.01),
    "head": (0.0, 1.60, 0.0),
    "head_top": (0.0, 1.75, 0.0),
    "shoulder_l": (0.185, 1.44, -0.015),
    "elbow_l": (0.245, 1.165, -0.03),
    "wrist_l": (0.285, 0.915, -0.005),
    "hand_l": (0.30, 0.76, 0.0),
    "hip_l": (0.092, 0.915, 0.0),
    "knee_l": (0.097, 0.50, 0.015),
    "ankle_l": (0.10, 0.085, -0.015),
    "toe_l": (0.11, 0.02, 0.15),
}
for _k in list(REST):
    if _k.endswith("_l"):
        x, y, z = REST[_k]
        REST[_k[:-2] + "_r"] = (-x, y, z)

JOINTS = list(REST)
J = {name: i for i, name in enumerate(JOINTS)}
REST_POSITIONS = np.array([REST[n] for n in JOINTS], dtype=np.float64)

#: bone name -> (from joint, to joint, pole): pole "fwd" uses the bone's body part forward
#: axis, "lat" its lateral axis, to fix the twist about the bone.
BONES = {
    "pelvis": ("pelvis", "spine", "pelvis_fwd"),
    "spine": ("spine", "chest", "chest_fwd"),
    "chest": ("chest", "neck", "chest_fwd"),
    "head": ("neck", "head_top", "chest_fwd"),
}
for side in "lr":
    BONES.update(
        {
            f"upper_arm_{side}": (f"shoulder_{side}", f"elbow_{side}", "chest_lat"),
            f"forearm_{side}": (f"elbow_{side}", f"wrist_{side}", "chest_lat"),
            f"hand_{side}": (f"wrist_{side}", f"hand_{side}", "chest_lat"),
            f"thigh_{side}": (f"hip_{side}", f"knee_{side}", "pelvis_lat"),
            f"shin_{side}": (f"knee_{side}", f"ankle_{side}", f"shin_lat_{side}"),
            f"foot_{side}": (f"ankle_{side}", f"toe_{side}", f"foot_lat_{side}"),
        }
    )
BONE_NAMES = list(BONES)

LEG_UPPER = float(np.linalg.norm(REST_POSITIONS[J["hip_l"]] - REST_POSITIONS[J["knee_l"]]))
LEG_LOWER = float(np.linalg.norm(REST_POSITIONS[J["knee_l"]] - REST_POSITIONS[J["ankle_l"]]))
ARM_UPPER = float(np.linalg.norm(REST_POSITIONS[J["shoulder_l"]] - REST_POSITIONS[J["elbow_l"]]))
ARM_LOWER = float(np.linalg.norm(REST_POSITIONS[J["elbow_l"]] - REST_POSITIONS[J["wrist_l"]]))
STAND_PELVIS_Y = REST["pelvis"][1]


def apply(m: np.ndarray, v) -> np.ndarray:
    """Per-frame matrix times vector.

    Parameters
    ----------
    m : (F, 3, 3) float
        Matrices.
    v : (3,) or (F, 3) array_like of float
        One vector for all frames, or one per frame.

    Returns
    -------
    (F, 3) float64
    """
    return np.einsum("fij,fj->fi", m, np.broadcast_to(np.asarray(v, float), m.shape[:1] + (3,)))


def two_bone_ik(root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray):
    """Middle-joint and end positions of a two-bone chain reaching for ``target``.

    The middle joint bends towards ``pole``. An unreachable target is approached along the
    line (the end stops short).

    Parameters
    ----------
    root : (F, 3) float
        The chain's root (hip, shoulder), metres.
    target : (F, 3) float
        Where the end should be, metres.
    l1, l2 : float
        Lengths of the upper and lower bone, metres.
    pole : (F, 3) float
        Direction the middle joint bends towards.

    Returns
    -------
    middle : (F, 3) float64
        The middle joint (knee, elbow).
    end : (F, 3) float64
        The end (ankle, wrist): ``target`` where it is reachable.
    """
    d = target - root
    dist = np.linalg.norm(d, axis=1)
    u = d / np.maximum(dist, 1e-9)[:, None]
    reach = np.clip(dist, abs(l1 - l2) + 1e-4, (l1 + l2) * 0.9999)
    a = (l1 * l1 - l2 * l2 + reach * reach) / (2 * reach)
    h = np.sqrt(np.maximum(l1 * l1 - a * a, 0.0))
    p = pole - np.sum(pole * u, axis=1, keepdims=True) * u
    p /= np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-9)
    middle = root + a[:, None] * u + h[:, None] * p
    return middle, root + reach[:, None] * u


def leg_reach_height(hip_offset_y: float, ankle: np.ndarray, hip_xz: np.ndarray) -> np.ndarray:
    """Highest pelvis y at which a hip (at ``hip_xz``) still reaches ``ankle`` with a
    slightly bent knee.

    Parameters
    ----------
    hip_offset_y : float
        Height of the pelvis joint above the hip joint, metres.
    ankle : (F, 3) float
        Ankle positions, metres.
    hip_xz : (F, 2) float
        Ground-plane (x, z) position of the hip, metres.

    Returns
    -------
    (F,) float64
        Pelvis heights, metres.
    """
    horiz = np.linalg.norm(ankle[:, [0, 2]] - hip_xz, axis=1)
    length = (LEG_UPPER + LEG_LOWER) * 0.985
    return ankle[:, 1] + np.sqrt(np.maximum(length**2 - horiz**2, 0.0)) + hip_offset_y


def joint_positions(pose: dict) -> tuple[np.ndarray, dict]:
    """World positions of every joint and the pole axes of the body parts.

    Parameters
    ----------
    pose : dict
        Per-frame arrays, as described in the module docstring (``pelvis``, ``yaw``, the
        ankles and foot angles are required; the rest default to zero or rest).

    Returns
    -------
    joints : (F, len(JOINTS), 3) float64
        Metres, in ``JOINTS`` order.
    axes : dict of str to (F, 3) float64
        ``pelvis_fwd``, ``pelvis_lat``, ``chest_fwd``, ``chest_lat``, ``foot_lat_l/_r`` (unit
        vectors) and ``shin_lat_l/_r`` (not normalised): the poles of :data:`BONES`.
    """
    P = pose["pelvis"]
    F = len(P)
    R = REST_POSITIONS
    out = np.zeros((F, len(JOINTS), 3))
    yaw = pose["yaw"]
    r_pelvis = rotation_y(yaw) @ rotation_z(pose.get("pelvis_roll", np.zeros(F)))
    r_chest = rotation_y(yaw + pose.get("chest_yaw", np.zeros(F))) @ rotation_x(pose.get("lean", np.zeros(F)))
    out[:, J["pelvis"]] = P
    out[:, J["spine"]] = P + apply(
        r_pelvis @ rotation_x(0.5 * pose.get("lean", np.zeros(F))), R[J["spine"]] - R[J["pelvis"]]
    )
    for name in ("chest", "neck", "head", "head_top"):
        out[:, J[name]] = out[:, J["spine"]] + apply(r_chest, R[J[name]] - R[J["spine"]])
    if "head_nod" in pose:
        r_head = r_chest @ rotation_x(pose["head_nod"])
        for name in ("head", "head_top"):
            out[:, J[name]] = out[:, J["neck"]] + apply(r_head, R[J[name]] - R[J["neck"]])
    axes = {
        "pelvis_fwd": apply(r_pelvis, (0, 0, 1)),
        "pelvis_lat": apply(r_pelvis, (1, 0, 0)),
        "chest_fwd": apply(r_chest, (0, 0, 1)),
        "chest_lat": apply(r_chest, (1, 0, 0)),
    }
    for side, sign in (("l", 1.0), ("r", -1.0)):
        s = f"_{side}"
        out[:, J["hip" + s]] = P + apply(r_pelvis, R[J["hip" + s]] - R[J["pelvis"]])
        shoulder = out[:, J["spine"]] + apply(r_chest, R[J["shoulder" + s]] - R[J["spine"]])
        out[:, J["shoulder" + s]] = shoulder
        if "wrist" + s in pose:
            pole = apply(r_chest, (0.3 * sign, -0.6, -1.0))
            elbow, wrist = two_bone_ik(shoulder, pose["wrist" + s], ARM_UPPER, ARM_LOWER, pole)
            hand_dir = wrist - elbow
        else:
            swing = pose.get("arm_swing" + s, np.zeros(F))
            abduct = pose.get("arm_abduct" + s, np.zeros(F))
            flex = pose.get("elbow" + s, np.zeros(F))
            up_rest = R[J["elbow" + s]] - R[J["shoulder" + s]]
            fo_rest = R[J["wrist" + s]] - R[J["elbow" + s]]
            r_up = r_chest @ rotation_z(sign * abduct) @ rotation_x(-swing)
            elbow = shoulder + apply(r_up, up_rest)
            wrist = elbow + apply(r_up @ rotation_x(-flex), fo_rest)
            hand_dir = apply(r_up @ rotation_x(-flex), fo_rest)
        out[:, J["elbow" + s]] = elbow
        out[:, J["wrist" + s]] = wrist
        hand_len = np.linalg.norm(R[J["hand" + s]] - R[J["wrist" + s]])
        out[:, J["hand" + s]] = wrist + hand_len * hand_dir / np.linalg.norm(hand_dir, axis=1, keepdims=True)

        # Foot: rigid, yawed, pitched about a pivot on the ground (heel or toe).
        foot_rot = rotation_y(pose["foot_yaw" + s]) @ rotation_x(pose.get("foot_pitch" + s, np.zeros(F)))
        ankle_rest = R[J["ankle" + s]]
        toe_rest = R[J["toe" + s]]
        ankle = pose["ankle" + s]
        toe = ankle + apply(foot_rot, toe_rest - ankle_rest)
        knee, ankle_reached = two_bone_ik(out[:, J["hip" + s]], ankle, LEG_UPPER, LEG_LOWER, axes["pelvis_fwd"])
        shift = ankle_reached - ankle  # nonzero only if the target was out of reach
        out[:, J["knee" + s]] = knee
        out[:, J["ankle" + s]] = ankle_reached
        out[:, J["toe" + s]] = toe + shift
        axes["foot_lat" + s] = apply(foot_rot, (1, 0, 0))
        axes["shin_lat" + s] = axes["pelvis_lat"] + axes["foot_lat" + s]
    return out, axes


def _frame(direction: np.ndarray, pole: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` orthonormal frames: column 0 along ``direction``, column 2 towards ``pole``."""
    x = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    z = pole - np.sum(pole * x, axis=-1, keepdims=True) * x
    z /= np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-9)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def bone_frames(joints: np.ndarray, axes: dict) -> tuple[np.ndarray, np.ndarray]:
    """Rigid transforms of every bone.

    A rest-space point ``x`` of bone ``b`` goes to ``R[f, b] @ (x - rest_origin[b]) + origins[f, b]``
    (``rest_origin`` is ``BONE_REST_ORIGINS``).

    Parameters
    ----------
    joints : (F, len(JOINTS), 3) float
        Joint positions, metres (:func:`joint_positions`).
    axes : dict of str to (F, 3) float
        Pole axes (:func:`joint_positions`).

    Returns
    -------
    rotations : (F, B, 3, 3) float64
        ``B = len(BONE_NAMES)``.
    origins : (F, B, 3) float64
        Each bone's first joint, metres.
    """
    rest_joints, rest_axes = REST_JOINTS, REST_AXES
    F = joints.shape[0]
    rots = np.zeros((F, len(BONES), 3, 3))
    origins = np.zeros((F, len(BONES), 3))
    for b, (a, c, pole) in enumerate(BONES.values()):
        pose_frame = _frame(joints[:, J[c]] - joints[:, J[a]], axes[pole])
        rest_frame = _frame(rest_joints[:, J[c]] - rest_joints[:, J[a]], rest_axes[pole])
        rots[:, b] = pose_frame @ np.swapaxes(rest_frame, -1, -2)
        origins[:, b] = joints[:, J[a]]
    return rots, origins


def rest_pose(frames: int = 1) -> dict:
    """The rest pose repeated over ``frames`` frames: pelvis, yaw, ankles and foot yaws.

    Parameters
    ----------
    frames : int
        Frame count ``F``.

    Returns
    -------
    dict
        A pose (see the module docstring) with ``(F, 3)`` positions and ``(F,)`` angles.
    """
    z = np.zeros(frames)
    pose = {"pelvis": np.tile(REST["pelvis"], (frames, 1)), "yaw": z.copy()}
    for s in "lr":
        pose[f"ankle_{s}"] = np.tile(REST[f"ankle_{s}"], (frames, 1))
        pose[f"foot_yaw_{s}"] = z.copy()
    return pose


REST_JOINTS, REST_AXES = joint_positions(rest_pose())
BONE_REST_ORIGINS = np.array([REST_JOINTS[0, J[a]] for a, _, _ in BONES.values()])
