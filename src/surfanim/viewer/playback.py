"""``surfanim view DB``: play back one stored sequence in the browser (viser).

The page shows the sequence on a ground grid with its texture or vertex colours
(:mod:`surfanim.viewer.surface`), a frame slider (the timeline: dragging it seeks), a
play/pause button and the sequence's name, frame count and rate. Playback runs at the
sequence's own fps in a thread; a mesh is sent only when the shown frame changes.

4D video streams positions into one vertex buffer (updated in place on the page); 3D video
(each frame reconstructed on its own) sends each frame's vertices and faces together, in the
plain colour: its per-frame vertex colours are not shown.

The first view frames the first frame's body (its height, not the ground the whole sequence
covers); the camera follows the character ("camera follows", on) and the ground grid moves
under it (:mod:`surfanim.viewer.camera`). An exception in the playback loop is one line on
stderr and a red line on the page, and playback goes on.

Bound to 127.0.0.1 unless the user asks for another address.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque

import numpy as np

from surfanim.data.colors import PLAIN_COLOR
from surfanim.viewer.camera import (
    GROUND_CELL,
    GROUND_SECTION,
    GROUND_SIZE,
    Follower,
    ground_of,
    up_index,
)
from surfanim.viewer.escape import markdown_text
from surfanim.viewer.surface import Surface, appearance_of

#: Seconds between updates of the frame slider and the status text while playing.
GUI_PERIOD_S = 0.25


class SequenceViewer:
    """A stored sequence played back in the browser; ``start()`` plays it, ``stop()`` ends it.

    The server listens from construction on.

    Parameters
    ----------
    seq : MeshSequence
        The sequence: 4D video (textured or coloured as it is) or 3D video (plain).
    host : str
        Address to bind.
    port : int
        Port to listen on; viser moves on to a free one when it is busy.
    up_axis : str
        The store's up axis (``"y"`` or ``"z"``).
    max_hz : float
        Most loop ticks per second (a faster sequence skips frames rather than queueing).

    Attributes
    ----------
    port : int
        The port actually listened on.
    frame : float
        The playback position, in frames (shown: ``int(frame)``).
    playing : bool
        Whether the frame advances.
    updates : int
        Meshes sent so far.
    """

    def __init__(self, seq, *, host: str = "127.0.0.1", port: int = 8080, up_axis: str = "y", max_hz: float = 60.0):
        from surfanim.viewer.guard import guarded_viser_server
        from surfanim.viewer.server import check_host

        self.seq = seq
        self.hz = float(min(seq.fps, max_hz))
        check_host(host)
        # Bounded connections, one terminal line per kind of malformed message (viewer/guard.py).
        self.server, self.guard = guarded_viser_server(host, port)
        self.host, self.port = host, self.server.get_port()
        self.frame, self.playing, self.updates = 0.0, True, 0
        self.shown = -1  # the frame last sent
        self._stop = threading.Event()
        self._lock = threading.Lock()
        s = self.server
        up = up_index(up_axis)
        s.scene.set_up_direction("+z" if up == 2 else "+y")
        s.gui.main_panel.dock_right()  # beside the canvas, not over the character
        first = np.asarray(seq.frame(0)[0], np.float64)
        lo, hi = first.min(0), first.max(0)
        grid = s.scene.add_grid(
            "/ground",
            width=GROUND_SIZE,
            height=GROUND_SIZE,
            plane="xy" if up == 2 else "xz",
            cell_size=GROUND_CELL,
            section_size=GROUND_SECTION,
        )
        self.up = up
        self.follower = Follower(s, grid, lo, hi, up=up)
        self._ground = ground_of(first, up)  # under the frame shown
        self.errors: deque[str] = deque(maxlen=100)
        if seq.consistent_topology:
            self.surface: Surface | None = Surface(s, "/sequence", seq.vertices[0], appearance_of(seq))
            self.mesh = self.surface.mesh
        else:
            self.surface = None
            v, f = seq.frame(0)
            self.mesh = s.scene.add_mesh_simple(
                "/sequence", vertices=np.asarray(v, np.float32), faces=np.asarray(f, np.uint32), color=PLAIN_COLOR
            )
        kind = "4D video" if seq.consistent_topology else "3D video"
        look_of = self.surface.appearance.kind if self.surface else "plain"
        s.gui.add_markdown(
            f"**{markdown_text(seq.name)}**  \n{seq.n_frames} frames at {seq.fps:g} fps, {kind}, {markdown_text(look_of)}"
        )
        self.slider = s.gui.add_slider("frame", min=0, max=max(seq.n_frames - 1, 1), step=1, initial_value=0)
        self.play_button = s.gui.add_button("pause")
        self.follow = s.gui.add_checkbox("camera follows", initial_value=True)
        self.status_md = s.gui.add_markdown("")

        # Frames the loop wrote into the slider lately: a page echoes them back (its slider's
        # change events), and seeking to those would pull playback back (measured: 3 frames/s
        # instead of 25 without this filter).
        self._sent: deque[int] = deque(maxlen=8)

        @self.slider.on_update
        def _(event):
            # A page may send any frame: seeks stay on the timeline.
            value = min(max(int(self.slider.value), 0), self.seq.n_frames - 1)
            with self._lock:
                # Paused, nothing is echoed (the loop sends no frames): every change is a seek.
                if event.client is not None and (not self.playing or value not in self._sent):
                    self.frame = float(value)

        @self.play_button.on_click
        def _(_):
            self.playing = not self.playing
            self.play_button.label = "pause" if self.playing else "play"

        self._show(0)
        self._thread = threading.Thread(target=self._loop, daemon=True, name="surfanim-view")

    def _show(self, f: int) -> None:
        if f == self.shown:
            return
        if self.surface is not None:
            v = self.seq.vertices[f]
            self.surface.update(v)
        else:
            v, faces = self.seq.frame(f)
            with self.server.atomic():  # vertices and faces of one frame arrive together
                self.mesh.vertices = np.asarray(v, np.float32)
                self.mesh.faces = np.asarray(faces, np.uint32)
        self.shown = f
        self.updates += 1
        self._ground = ground_of(v, self.up)

    def _loop(self) -> None:
        period = 1.0 / self.hz
        last = status_t = time.perf_counter()
        while not self._stop.is_set():
            # Not capped: playback keeps to the clock, skipping frames after a slow tick (a page
            # busy with its texture made ticks slow enough to play at 8 of 25 fps with a cap).
            now = time.perf_counter()
            dt, last = now - last, now
            with self._lock:
                if self.playing:
                    self.frame = (self.frame + dt * self.seq.fps) % self.seq.n_frames
                f = int(self.frame)
            try:
                self._show(f)
                self.follower.update(self._ground, cameras=bool(self.follow.value))
                # The slider and text a few times a second only: every GUI update re-renders the
                # page's panel, work a 25 Hz timeline does not need.
                if now - status_t >= GUI_PERIOD_S:
                    status_t = now
                    if int(self.slider.value) != f:
                        self._sent.append(f)
                        self.slider.value = f  # type: ignore[misc]  # viser's setter does not follow its getter
                    error = f"  \n**error** {markdown_text(self.errors[-1])}" if self.errors else ""
                    self.status_md.content = f"frame {f} / {self.seq.n_frames - 1}, {f / self.seq.fps:.2f} s{error}"
            except Exception as exc:  # noqa: BLE001 - one line on the terminal and the page; playback goes on
                from surfanim.wording import error_line

                line = error_line(exc)
                if line not in self.errors:
                    print(f"view: error in the playback loop: {line}; playback goes on", file=sys.stderr, flush=True)
                self.errors.append(line)
                self.shown = f  # not retried every tick
            time.sleep(max(0.0, period - (time.perf_counter() - now)))

    def start(self) -> SequenceViewer:
        """Start playback in its thread; returns the viewer."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop playback, wait for its thread, and stop the server."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self.server.stop()
        self.guard.close()


def view(database: str, sequence: str | None = None, *, host: str = "127.0.0.1", port: int = 8080, log=print) -> int:
    """Play back one stored sequence in the browser until Ctrl-C.

    Parameters
    ----------
    database : str
        Path of the store.
    sequence : str, optional
        The sequence to play (default the store's first).
    host : str
        Address to bind (a warning on stderr when it is not this machine only).
    port : int
        Port to listen on (the next free one when busy).
    log : callable
        ``log(message)`` for progress.

    Returns
    -------
    int
        0, the exit status, once stopped by Ctrl-C.

    Raises
    ------
    StoreError
        The store cannot be opened or the sequence read.
    UnknownSequenceError
        ``sequence`` is not in the store.
    InputError
        The store holds no sequence.
    """
    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.viewer.server import check_host, warn_if_open

    check_host(host)
    warn_if_open(host, port)
    store = Store.open(database)
    if sequence is None:
        if not store.sequence_names:
            raise InputError(f"{database}: the store holds no sequence to view")
        sequence = store.sequence_names[0]
    store.require([sequence], option="--sequence")
    log(f"reading {sequence} from {database}")
    seq = store.load_sequence(sequence)
    viewer = SequenceViewer(seq, host=host, port=port, up_axis=str(store.manifest.get("up_axis", "y"))).start()
    look = viewer.surface.appearance.kind if viewer.surface else "plain"
    log(f"{seq.name}: {seq.n_frames} frames at {seq.fps:g} fps, {look} surface")
    log(f"surfanim view on http://{host}:{viewer.port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0


__all__ = ["SequenceViewer", "view"]
