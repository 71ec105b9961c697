"""The viewers' camera and ground: frame the character, follow it, keep the grid under it.

Shared by ``surfanim play`` (:mod:`surfanim.viewer.server`) and ``surfanim view``
(:mod:`surfanim.viewer.playback`). The first view fits the character's height into the page's
vertical field of view (a 4.6 m robot ingested without ``--scale`` is framed as a 1.8 m one);
following moves each page's camera by the character's ground displacement, keeping its user's
own angle and distance; the ground grid is moved in whole sections to stay centred under the
character, so its lines do not jump and the character never walks off its edge.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

#: Share of the page's height the character takes in the first view.
FRAME_SHARE = 0.45
#: The ground grid: side (m), cell and section (m; the grid moves in whole sections).
GROUND_SIZE, GROUND_CELL, GROUND_SECTION = 40.0, 0.5, 2.0
#: Ground displacement (m) below which the cameras are not moved (no message per tick).
FOLLOW_STEP = 0.05
#: Seconds from a page's first camera report during which it is given the first view every
#: tick (the page may apply its own initial pose meanwhile, at its pace).
FRAME_FOR_S = 3.0
#: Camera poses sent to a page that are remembered, to tell its reports of them from its user's
#: own moves (200: 5 s at 40 Hz); and how far (m, plus a share of the camera's distance) a
#: reported pose may lie from the path of those sent and still be one of them.
SENT_POSES, SENT_TOLERANCE = 200, (0.01, 0.01)
#: viser's default vertical field of view (three.js PerspectiveCamera), radians.
DEFAULT_FOV = np.radians(75.0)


def up_index(up_axis: str) -> int:
    """The coordinate index of the store's up axis: 1 for ``"y"``, 2 for ``"z"``."""
    return 2 if up_axis.strip("+-").lower() == "z" else 1


def ground_of(points: np.ndarray, up: int = 1) -> np.ndarray:
    """The ground position under ``points``: their mean with the up coordinate set to 0.

    Parameters
    ----------
    points : (V, 3) float
        A mesh's vertices.
    up : int
        The up coordinate (:func:`up_index`).

    Returns
    -------
    (3,) float
    """
    g = np.asarray(points, np.float64).mean(0)
    g[up] = 0.0
    return g


def framing(lo, hi, *, up: int = 1, fov: float = DEFAULT_FOV, share: float = FRAME_SHARE):
    """The first camera: in front of the character (+z for y up, -y for z up), looking at the
    middle of its height, from the distance at which its height is ``share`` of the view.

    Parameters
    ----------
    lo, hi : (3,) float
        The character's bounding box (one pose: the first frame).
    up : int
        The up coordinate (:func:`up_index`).
    fov : float
        Vertical field of view, radians.
    share : float
        Share of the view's height the character takes.

    Returns
    -------
    position, look_at : (3,) float
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    height = max(float(hi[up] - lo[up]), 1e-3)
    look = (lo + hi) / 2
    distance = height / share / (2 * np.tan(fov / 2))
    back = np.array([0.0, -1.0, 0.0]) if up == 2 else np.array([0.0, 0.0, 1.0])
    back[up] = 0.25  # a little from above: the ground shows around the feet
    return look + distance * back / np.linalg.norm(back), look


def ground_position(ground: np.ndarray, section: float = GROUND_SECTION) -> np.ndarray:
    """Where the grid's centre goes for a character at ``ground``: the nearest whole section
    (the grid's lines then stay where they were on the floor).

    Parameters
    ----------
    ground : (3,) float
        The character's ground position (up coordinate 0).
    section : float
        The grid's section size, m.

    Returns
    -------
    (3,) float
    """
    return np.round(np.asarray(ground, np.float64) / section) * section


class Follower:
    """Frames every new page on the character, moves every page's camera with it, and the
    ground grid under it.

    Parameters
    ----------
    server : viser.ViserServer
        The server whose pages' cameras move.
    grid : viser GridHandle
        The ground grid (moved in whole sections).
    lo, hi : (3,) float
        The character's bounding box at the start (:func:`framing`).
    up : int
        The up coordinate (:func:`up_index`).

    Attributes
    ----------
    ground : (3,) float
        The character's ground position last time the cameras moved.
    """

    def __init__(self, server, grid, lo, hi, up: int = 1):
        self.server, self.grid, self.up = server, grid, up
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        position, look_at = framing(lo, hi, up=up, fov=server.initial_camera.fov)
        server.initial_camera.position, server.initial_camera.look_at = position, look_at  # "Reset View"
        self.ground = ground_of(np.stack([lo, hi]), up)
        self.lift, self.offset = np.zeros(3), position - look_at
        self.lift[up] = look_at[up]  # the cameras look at the middle of its height
        self.grid.position = tuple(ground_position(self.ground))
        self._framed: dict = {}  # page -> when it was first given its first view (perf_counter)
        self._offsets: dict = {}  # page -> the offset (position - look_at) it was last sent
        self._sent: dict = {}  # page -> deque of the (position, look_at) it was sent lately

    def update(self, ground, *, cameras: bool = True) -> None:
        """The character is at ``ground`` now: give a new page its first view of it, move the
        grid, and with ``cameras`` have each page's camera look at it from its user's own angle
        and distance.

        Parameters
        ----------
        ground : (3,) float
            Its ground position.
        cameras : bool
            Move the cameras too ("camera follows" ticked).
        """
        ground = np.asarray(ground, np.float64)
        clients = list(self.server.get_clients().values())
        # The initial camera alone did not always reach a page (measured: 1 start in 2 kept
        # viser's default at (3, 3, 3), the character half as big), nor did one move once the
        # page reported its camera (the page's own initial pose came after it, 1 start in 4):
        # each page gets the first view every tick for FRAME_FOR_S seconds.
        now = time.perf_counter()
        for client in clients:
            if now - self._framed.get(client.client_id, now) < FRAME_FOR_S:
                self._move(client, ground + self.lift, self.offset)
        step = float(np.linalg.norm(ground - self.ground))
        if step < FOLLOW_STEP:
            return
        self.ground = ground
        centre = ground_position(ground)
        if not np.allclose(centre, self.grid.position):
            self.grid.position = tuple(centre)
        if not cameras:
            return
        for client in clients:
            if now - self._framed.get(client.client_id, now) >= FRAME_FOR_S:
                self._move(client, ground + self.lift)

    def _move(self, client, target: np.ndarray, offset: np.ndarray | None = None) -> None:
        """Point ``client``'s camera at ``target`` from ``offset`` (default :meth:`_offset`)."""
        try:
            cam = client.camera
            if offset is None:
                offset = self._offset(client)
            with client.atomic():
                # The position first: viser's position setter shifts look_at along with it, so
                # a look_at set before it was shifted a second time, and the camera drifted from
                # the character by its every step (it shrank to a dot).
                cam.position = tuple(target + offset)
                cam.look_at = tuple(target)
            cid = client.client_id
            self._offsets[cid] = np.asarray(offset, np.float64)
            self._sent.setdefault(cid, deque(maxlen=SENT_POSES)).append(np.concatenate([target + offset, target]))
            self._framed.setdefault(cid, time.perf_counter())
        except Exception:  # noqa: BLE001 - a page not yet reporting its camera, or closing: next tick
            pass

    def _offset(self, client) -> np.ndarray:
        """The user's own angle and distance on ``client``'s page: the offset it was last sent,
        while what the page reports is one of the poses it was sent (or on the way between two);
        the page's reported position minus look_at once its user moved the camera.

        Taking the page's report every time drifted: a page reports its camera's position as
        drawn, which eases towards the one sent, with the look_at already sent, so a report
        made in between reads the offset short by the step, and the camera crept closer with
        every one (measured 1.43x the character's height after a 30 s walk in headless Chromium).
        """
        cam, cid = client.camera, client.client_id
        pose = np.concatenate([np.asarray(cam.position, np.float64), np.asarray(cam.look_at, np.float64)])
        mine, sent = self._offsets.get(cid), self._sent.get(cid)
        if mine is not None and sent:
            tol = SENT_TOLERANCE[0] + SENT_TOLERANCE[1] * float(np.linalg.norm(mine))
            path = np.asarray(sent)
            if max(_off_path(pose[:3], path[:, :3]), _off_path(pose[3:], path[:, 3:])) <= tol:
                return mine
        # The user's own pose joins the poses the page is known to show: its later reports of
        # that position, with a look_at sent since, are not taken for another move.
        self._sent.setdefault(cid, deque(maxlen=SENT_POSES)).append(pose)
        return pose[:3] - pose[3:]


def _off_path(p: np.ndarray, path: np.ndarray) -> float:
    """Distance from point ``p`` to the polyline through ``path`` (N, 3)."""
    if len(path) == 1:
        return float(np.linalg.norm(p - path[0]))
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(a + t[:, None] * ab - p, axis=1).min())
