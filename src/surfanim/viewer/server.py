"""``surfanim play DB``: the interactive character in the browser (viser).

The server runs the controller at ``hz`` ticks per second in a thread and streams the mesh to
every connected page (viser updates the vertex buffer in place; stale updates are dropped when a
page falls behind, so nothing queues up). The page shows the character on a ground grid with
sliders for speed, direction and jump, buttons for jump and stop, the current space, weights,
tick time and update rate, and a list of the stored sequences to play back.

Keyboard: viser sends no key events to Python, so a small script in a GUI HTML element (an
``onerror`` handler: viser inserts the HTML without running ``<script>`` tags) listens on the
page, before viser's own camera keys, and writes the held keys into a text field whose updates
reach Python. W/up and S/down change speed, A/left and D/right turn, space jumps. The field
is hidden from the user by the same script (``display: none``: viser's own ``visible=False``
takes it out of the page, and the script could no longer find it).

The surface carries its texture or vertex colours (:mod:`surfanim.viewer.surface`); messages
of the controller (a clamped or ignored command) show for ``MESSAGE_S`` seconds, their numbers
rounded.

Bound to 127.0.0.1 unless the user asks for another address.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from surfanim.viewer.surface import PLAIN_COLOR, Appearance, Surface
from surfanim.wording import plural

KEY_PREFIX = "keys:"
_KEYS = ("KeyW", "KeyA", "KeyS", "KeyD", "ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "Space")
#: A key code as the page reports it (``KeyQ``, ``Digit1``, ``ArrowUp``, ``Space``, ...).
_KEY_CODE = re.compile(r"^[A-Z][A-Za-z0-9]*$")
# Runs once per page: capture-phase key listeners (ahead of viser's camera keys, which they
# stop for these keys only, and never while typing in a field) that write the set of held keys
# into the text field starting with KEY_PREFIX, through React's own value setter and an input
# event, so the field's on_update fires in Python.
_BRIDGE_JS = """
if(!window.__surfanimKeys){window.__surfanimKeys=1;
 const held=new Set(); const KEYS=new Set(__KEYS__);
 const push=()=>{const f=[...document.querySelectorAll('input')].find(e=>e.value.startsWith('__PREFIX__'));
   if(!f)return; const v='__PREFIX__'+[...held].sort().join(','); if(f.value===v)return;
   Object.getOwnPropertyDescriptor(HTMLInputElement.prototype,'value').set.call(f,v);
   f.dispatchEvent(new Event('input',{bubbles:true}));};
 const h=(e)=>{const t=e.target; if(t&&(t.tagName==='INPUT'||t.tagName==='TEXTAREA'||t.isContentEditable))return;
   if(!KEYS.has(e.code))return; e.stopPropagation(); e.preventDefault();
   if(e.type==='keydown')held.add(e.code); else held.delete(e.code); push();};
 window.addEventListener('keydown',h,true); window.addEventListener('keyup',h,true);
 window.addEventListener('blur',()=>{held.clear();push();});
 const hide=()=>{const f=[...document.querySelectorAll('input')].find(e=>e.value.startsWith('__PREFIX__'));
   if(!f)return; let r=f; while(r.parentElement&&r.parentElement.querySelectorAll('input,button,select').length===1)r=r.parentElement;
   if(r.style.display!=='none')r.style.display='none';};
 hide(); setInterval(hide,250);}
"""


def key_bridge_html(keys, legend: str) -> str:
    """The page's key bridge (the script above) listening to ``keys``, with a ``legend``."""
    js = _BRIDGE_JS.replace("__KEYS__", str(sorted(keys))).replace("__PREFIX__", KEY_PREFIX)
    return (
        '<img src="data:," style="display:none" onerror="'
        + js.replace("\n", " ").replace('"', "&quot;")
        + f'"><small>{legend}</small>'
    )


KEY_BRIDGE_HTML = key_bridge_html(_KEYS, "keys: W/S or up/down speed, A/D or left/right turn, space jump")


def key_bindings(layout: dict | None) -> dict[str, tuple[str, float]]:
    """The keys a spaces file binds: key code -> (space, rate).

    A space's ``"keys": {"KeyQ": 0.5, "KeyE": -0.5}`` changes its parameter by that much per
    second while the key is held; for a space without a parameter (a clip) a key plays it.

    Parameters
    ----------
    layout : dict or None
        A layout (``surfanim.parametric.build.read_layout``).

    Returns
    -------
    dict of str to (str, float)

    Raises
    ------
    InputError
        A key code that is not one (``KeyQ``, ``Digit1``, ``ArrowUp``...), or one the
        defaults (W, A, S, D, the arrows, space) already use.
    """
    from surfanim.errors import InputError

    out: dict[str, tuple[str, float]] = {}
    for name, d in ((layout or {}).get("spaces") or {}).items():
        for code, rate in (d.get("keys") or {}).items():
            if not _KEY_CODE.match(code):
                raise InputError(f"spaces.{name}.keys: {code!r} is not a key code (e.g. KeyQ, Digit1, ArrowUp)")
            if code in _KEYS or code in out:
                raise InputError(f"spaces.{name}.keys: {code!r} is already bound")
            out[code] = (name, float(rate))
    return out


#: Keyboard rates: speed change per second held, direction while a turn key is held.
SPEED_PER_S, TURN_DEG_S = 1.0, 25.0
#: Seconds a controller message stays on the page.
MESSAGE_S = 5.0
_LONG_FLOAT = re.compile(r"-?\d+\.\d{3,}")


def page_message(text: str) -> str:
    """A controller message as the page shows it: numbers with more than two decimals rounded
    to two (a slider's 0.30000000000000004 reads 0.30).

    Parameters
    ----------
    text : str
        The message.

    Returns
    -------
    str
    """
    return _LONG_FLOAT.sub(lambda m: f"{float(m.group()):.2f}", text)


class Viewer:
    """The viewer server around a controller; ``start()`` runs it, ``stop()`` ends it.

    The server listens from construction on; the controller's loop runs once started.

    Parameters
    ----------
    graph : ParametricGraph
        The 4D Parametric Motion Graph the controller runs.
    roles : Roles
        Which of its spaces play idle, locomotion, turn and jump.
    faces : (T, 3) int
        The character's connectivity.
    sequences : dict, optional
        Name -> MeshSequence offered for playback, of that connectivity.
    host : str
        Address to bind.
    port : int
        Port to listen on; viser moves on to a free one when it is busy.
    hz : float
        Controller ticks (mesh updates) per second.
    color : (3,) int
        RGB of the character, 0 to 255, where ``appearance`` is plain.
    appearance : Appearance, optional
        Texture or vertex colours of the character (``surface.appearance_of`` its idle
        source); default plain ``color``.
    transition_options : dict, optional
        Options of every transition query (``l_max``, ``du``, ``lam``; see
        ``ParametricGraph.transition``).
    keys : dict, optional
        Key code -> (space, rate), the spaces file's bindings (:func:`key_bindings`), on top
        of the defaults for speed, direction and jump.
    textures : PageTextures, optional
        The character's 4D Video Textures (``viewer.video_texture``): a toggle on the page
        switches between them, rendered at each page's viewpoint, and the textured mesh.

    Attributes
    ----------
    port : int
        The port actually listened on.
    controller : Controller
        The running controller.
    updates : int
        Mesh updates sent so far.
    rate : float
        Mesh updates and 4D Video Texture images sent per second over the last half second.
    images : int
        4D Video Texture images sent so far (one per page per update while shown).
    """

    def __init__(
        self,
        graph,
        roles,
        faces,
        *,
        sequences: dict | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        hz: float = 40.0,
        color=PLAIN_COLOR,
        appearance: Appearance | None = None,
        transition_options: dict | None = None,
        keys: dict[str, tuple[str, float]] | None = None,
        textures=None,
    ):
        import viser

        from surfanim.parametric.controller import Controller

        self.graph, self.roles = graph, roles
        self.bindings = dict(keys or {})  # key code -> (space, rate): the spaces file's keys
        # Every space of a graph is built at its sources' frame rate (one rate per database).
        fps = float(graph.spaces[roles.idle].fps)
        self.controller = Controller(graph, roles, fps=fps, transition_options=dict(transition_options or {}))
        self.sequences = sequences or {}
        self.hz = float(hz)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.host, self.port = host, self.server.get_port()  # viser moves on when the port is busy
        self.updates = 0  # mesh updates sent
        self.textures = textures
        self.images = 0  # 4D Video Texture images sent
        self._textured = False  # the pages show the 4D Video Textures (the mesh hidden)
        self._unsent: dict = {}  # page -> (image, depth) drawn last tick, sent this one
        self.rate = 0.0  # of the last half second
        self.held: set[str] = set()
        self.playback: tuple | None = None  # (sequence, frame) while playing a stored one
        self._root = None  # the character's ground position last time the cameras followed
        self._turning = False  # a turn key was held last tick (releasing it straightens the slider)
        self._messages = 0  # controller messages seen so far
        self._message_t = -np.inf  # when the last one was first seen (perf_counter)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        s = self.server
        s.scene.set_up_direction("+y")
        s.initial_camera.position = (0.0, 1.6, 4.5)
        s.initial_camera.look_at = (0.0, 0.9, 0.0)
        s.scene.add_grid("/ground", width=40, height=40, plane="xz", cell_size=0.5, section_size=2.0)
        mesh, _ = self.controller.tick(0.0)
        appearance = appearance or Appearance(None, np.asarray(faces, np.uint32))
        self.surface = Surface(s, "/character", mesh, appearance, color=color)
        self.mesh = self.surface.mesh
        self._gui()
        self._thread = threading.Thread(target=self._loop, daemon=True, name="surfanim-viewer")

    # -- page ---------------------------------------------------------------------------------

    def _gui(self) -> None:
        """The page's controls: only the commands this graph has (speed, direction and jump
        where their spaces exist; a control per other space), and the keys bound to them."""
        s, g, r = self.server, self.graph, self.roles
        self.status_md = s.gui.add_markdown("starting")
        self.speed = self.direction = None
        if r.locomotion:
            lo, hi = g.spaces[r.locomotion].map.range_of("speed")
            self.speed = s.gui.add_slider("speed (m/s)", min=0.0, max=round(hi, 2), step=0.05, initial_value=0.0)
        if r.turn:
            lo, hi = g.spaces[r.turn].map.range_of("direction")
            self.direction = s.gui.add_slider(
                "direction (deg/s)", min=round(lo, 1), max=round(hi, 1), step=1.0, initial_value=0.0
            )
        self.jump_kind = self.jump_value = None
        kinds = [k for k, role in (("length", r.jump_length), ("height", r.jump_height)) if role]
        if kinds:
            self.jump_kind = s.gui.add_dropdown("jump by", options=kinds, initial_value=kinds[0])
            space = g.spaces[r.jump_length if kinds[0] == "length" else r.jump_height]
            lo, hi = space.map.range
            self.jump_value = s.gui.add_slider(
                "jump (m)", min=round(lo, 2), max=round(hi, 2), step=0.01, initial_value=round((lo + hi) / 2, 2)
            )
            jump = s.gui.add_button("jump (space)")
            jump.on_click(lambda _: self._jump())

            @self.jump_kind.on_update
            def _(_):
                sp = g.spaces[r.jump_length if self.jump_kind.value == "length" else r.jump_height]
                lo, hi = sp.map.range
                self.jump_value.min, self.jump_value.max = round(lo, 2), round(hi, 2)
                self.jump_value.value = round((lo + hi) / 2, 2)

        stop = s.gui.add_button("stop")
        stop.on_click(lambda _: self._command({"stop": True}, sliders=True))
        if self.speed is not None:
            speed = self.speed
            speed.on_update(lambda _: self._command({"speed": speed.value}))
        if self.direction is not None:
            direction = self.direction
            direction.on_update(lambda _: self._command({"direction": direction.value}))
        self.space_sliders: dict[str, Any] = {}
        steered = {r.idle, r.locomotion, r.turn, r.jump_length, r.jump_height}
        others = [n for n in g.spaces if n not in steered]
        if others:
            with s.gui.add_folder("spaces"):
                for name in others:
                    self._space_control(name)
        if self.sequences:
            names = ["(interactive)"] + sorted(self.sequences)
            self.play_list = s.gui.add_dropdown("play back", options=names, initial_value=names[0])

            @self.play_list.on_update
            def _(_):
                name = self.play_list.value
                with self._lock:
                    self.playback = None if name == "(interactive)" else (name, 0.0)

        self.follow = s.gui.add_checkbox("camera follows", initial_value=True)
        self.video_texture = None
        if self.textures is not None:
            self.video_texture = s.gui.add_checkbox("4D Video Textures", initial_value=True)
        self.keys_field = s.gui.add_text("keyboard", initial_value=KEY_PREFIX)
        legend = []
        if self.speed is not None:
            legend.append("W/S or up/down speed")
        if self.direction is not None:
            legend.append("A/D or left/right turn")
        if kinds:
            legend.append("space jump")
        legend += [
            f"{code.removeprefix('Key').removeprefix('Digit')} {name}" for code, (name, _) in self.bindings.items()
        ]
        s.gui.add_html(key_bridge_html(set(_KEYS) | set(self.bindings), "keys: " + (", ".join(legend) or "none")))
        s.gui.add_markdown("**commands** " + ", ".join(self.controller.commands))

        @self.keys_field.on_update
        def _(_):
            v = self.keys_field.value
            held = set(filter(None, v[len(KEY_PREFIX) :].split(","))) if v.startswith(KEY_PREFIX) else set()
            pressed, self.held = held - self.held, held
            if "Space" in pressed:
                self._jump()
            for code in pressed:  # a clip's key plays it
                name = self.bindings.get(code, (None, 0.0))[0]
                if name is not None and not self.graph.spaces[name].spec.names:
                    self._command({"space": name})

    def _space_control(self, name: str) -> None:
        """A button entering space ``name``, with a slider for its parameter if it has one."""
        s, sp = self.server, self.graph.spaces[name]
        button = s.gui.add_button(name)
        if sp.spec.grid is None and sp.spec.names:
            parameter = sp.spec.names[0]
            lo, hi = sp.map.range_of(parameter)
            step = max((hi - lo) / 100, 1e-3)
            slider = s.gui.add_slider(
                f"{name}: {parameter}", min=round(lo, 3), max=round(hi, 3), step=step, initial_value=round(lo, 3)
            )
            self.space_sliders[name] = slider
            slider.on_update(lambda _: self._command({"space": name, parameter: float(slider.value)}))
            button.on_click(lambda _: self._command({"space": name, parameter: float(slider.value)}))
        else:
            button.on_click(lambda _: self._command({"space": name}))

    def _command(self, cmd: dict, sliders: bool = False) -> None:
        with self._lock:
            self.controller.command(cmd)
        if sliders:
            if self.speed is not None:
                self.speed.value = 0.0  # type: ignore[misc]  # viser's setter does not follow its getter
            if self.direction is not None:
                self.direction.value = 0.0  # type: ignore[misc]

    def _jump(self) -> None:
        if self.jump_kind is not None:
            assert self.jump_value is not None
            self._command({"jump": {self.jump_kind.value: float(self.jump_value.value)}})

    # -- loop ---------------------------------------------------------------------------------

    def _keys(self, dt: float) -> None:
        h = self.held
        up = ("KeyW" in h or "ArrowUp" in h) - ("KeyS" in h or "ArrowDown" in h)
        turn = ("KeyA" in h or "ArrowLeft" in h) - ("KeyD" in h or "ArrowRight" in h)
        if up and self.speed is not None:
            self.speed.value = float(np.clip(self.speed.value + up * SPEED_PER_S * dt, 0.0, self.speed.max))  # type: ignore[misc]
        for code, (name, rate) in self.bindings.items():  # the spaces file's keys: a parameter per second
            slider = self.space_sliders.get(name)
            if code in h and slider is not None and rate:
                slider.value = float(np.clip(slider.value + rate * dt, slider.min, slider.max))
        if self.direction is not None:
            want = float(np.clip(turn * TURN_DEG_S, self.direction.min, self.direction.max))
            if (turn or self._turning) and self.direction.value != want:
                self.direction.value = want  # type: ignore[misc]
        elif turn and not self._turning:  # no turn space: the controller says so, once per press
            self._command({"direction": turn * TURN_DEG_S})
        self._turning = bool(turn)

    def _loop(self) -> None:
        period = 1.0 / self.hz
        next_t = last = time.perf_counter()
        count_t, count_n = last, 0
        status: dict[str, Any]
        while not self._stop.is_set():
            now = time.perf_counter()
            dt = min(now - last, 0.25)
            last = now
            self._keys(dt)
            with self._lock:
                if self.playback is not None:
                    name, f = self.playback
                    seq = self.sequences[name]
                    f = (f + dt * seq.fps) % seq.n_frames
                    self.playback = (name, f)
                    mesh, status = (
                        seq.vertices[int(f)],
                        {"node": f"playback {name}", "frame": int(f), "weights": [], "tick_ms": 0.0, "sources": []},
                    )
                else:
                    mesh, status = self.controller.tick(dt)
            if not self._textured:  # a hidden mesh's vertices would cost the pages for nothing
                self.surface.update(mesh)
                self.updates += 1
            self._follow(mesh)
            self._show_textures(mesh, status)
            if now - count_t >= 0.5:
                # What the pages got: mesh updates, or 4D Video Texture images while those show.
                sent = self.updates + self.images
                self.rate = (sent - count_n) / (now - count_t)
                count_t, count_n = now, sent
                weights = ", ".join(
                    f"{n} {w:.2f}" for n, w in zip(status["sources"], status["weights"], strict=False) if w > 0
                )
                self.status_md.content = (
                    f"**space** {status['node']}  \n**weights** {weights or '-'}  \n"
                    f"**updates** {self.rate:.1f}/s, tick {status['tick_ms']:.2f} ms  \n" + self.message(now)
                )
            next_t += period
            pause = next_t - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            else:
                next_t = time.perf_counter()

    def _show_textures(self, mesh: np.ndarray, status: dict) -> None:
        """Send each page the 4D Video Texture at its own viewpoint while the toggle is on
        (the interactive character only: a stored sequence plays as its mesh); hide the mesh
        meanwhile, and bring it back, the background cleared, when the toggle goes off."""
        from surfanim.viewer.video_texture import JPEG_QUALITY, page_camera

        want = (
            self.video_texture is not None
            and bool(self.video_texture.value)
            and self.playback is None
            and "k" in status
        )
        if want != self._textured:
            self._textured = want
            self._unsent.clear()
            if not want:
                self.surface.update(mesh)  # not updated while hidden
                self.server.scene.set_background_image(None)
            self.mesh.visible = not want
        if not want:
            return
        assert self.textures is not None
        for client in list(self.server.get_clients().values()):
            try:
                cam = client.camera
                view = page_camera(cam.position, cam.wxyz, cam.fov, cam.aspect, self.textures.size)
            except AssertionError:  # the page has not reported its camera yet
                continue
            # This tick's passes rasterise while the page's previous image is encoded and sent
            # (each page's image goes out one tick after it is drawn).
            queued = self.textures.queue(mesh, status, view)
            previous = self._unsent.pop(client.client_id, None)
            if previous is not None:
                try:
                    client.scene.set_background_image(
                        previous[0], format="jpeg", jpeg_quality=JPEG_QUALITY, depth=previous[1]
                    )
                    self.images += 1
                except Exception:  # noqa: BLE001 - a page closing mid-update: its image is dropped
                    pass
            self._unsent[client.client_id] = self.textures.collect(queued)

    def message(self, now: float) -> str:
        """The controller's last message as the page shows it (rounded, in italics), or "" once
        it is ``MESSAGE_S`` seconds old.

        Parameters
        ----------
        now : float
            ``time.perf_counter()`` now.
        """
        msgs = self.controller.messages
        if len(msgs) != self._messages:
            self._messages, self._message_t = len(msgs), now
        if not msgs or now - self._message_t > MESSAGE_S:
            return ""
        return f"*{page_message(msgs[-1]['message'])}*"

    def _follow(self, mesh: np.ndarray) -> None:
        """Keep every page's camera on the character, each from its user's own angle and
        distance (the offset from the point it looks at)."""
        root = mesh[:, [0, 2]].mean(0)
        if self._root is not None and float(np.hypot(*(root - self._root))) < 0.05:
            return
        self._root = root
        if not self.follow.value:
            return
        target = np.array([root[0], 0.9, root[1]])
        for client in list(self.server.get_clients().values()):
            try:
                offset = np.asarray(client.camera.position) - np.asarray(client.camera.look_at)
                with client.atomic():
                    client.camera.look_at = tuple(target)
                    client.camera.position = tuple(target + offset)
            except Exception:  # noqa: BLE001 - a page closing mid-update (viser warns or raises): skip that page
                continue

    def start(self) -> Viewer:
        """Start the controller loop in its thread; returns the viewer."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop, wait for its thread, and stop the server."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        if self.textures is not None:
            self.textures.release()
        self.server.stop()


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only.

    Parameters
    ----------
    host : str
        An address or host name, as ``--host`` takes it.

    Returns
    -------
    bool
        True for ``localhost``, 127.0.0.0/8 and ``::1``; False for any other address and for
        host names (they may resolve to anything).
    """
    import ipaddress

    if host.lower() in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


def warn_if_open(host: str, port: int) -> None:
    """Warn on stderr (not silenced by ``--quiet``: the user must see it) when ``host`` is not
    loopback: the viewer has no authentication.

    Parameters
    ----------
    host : str
        The address to bind.
    port : int
        The port, named in the warning.
    """
    if not is_loopback(host):
        print(
            f"warning: the viewer has no authentication; anyone who can reach {host} on port {port} "
            "can watch and steer it (use --host 127.0.0.1 to keep it to this machine)",
            file=sys.stderr,
        )


def serve(
    database: str,
    layout: dict | None,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    hz: float = 40.0,
    playback: Sequence[str] = (),
    transition_options: dict | None = None,
    four_dvt: bool = False,
    view_size: int = 384,
    log=print,
) -> int:
    """Build the graph from the store at ``database`` and serve it until Ctrl-C.

    The sequences of the ``playback`` stores (synthesized runs, say) join the database's in
    the page's playback list, where they have the character's connectivity (a note is logged
    for those left out).

    Parameters
    ----------
    database : str
        Path of the store the graph is built from.
    layout : dict or None
        Spaces and roles (``surfanim.parametric.build.read_layout``); None: the studio's
        (``surfanim.studio.layout.default_layout``).
    host : str
        Address to bind.
    port : int
        Port to listen on (the next free one when busy).
    hz : float
        Controller ticks per second.
    playback : sequence of str
        Paths of further stores whose sequences can be played back.
    transition_options : dict, optional
        Options of every transition query (``l_max``, ``du``, ``lam``).
    four_dvt : bool
        Offer the character's 4D Video Textures, rendered at each page's viewpoint (a toggle
        on the page; on at the start). Every source needs a multi-view capture; the studio's
        own sequences without one are captured first, every frame, and stored.
    view_size : int
        Pixels of each 4D Video Texture image, about ``view_size ** 2``, and the size of new
        studio captures.
    log : callable
        ``log(message)`` for progress and notes.

    Returns
    -------
    int
        0, the exit status, once stopped by Ctrl-C.

    Raises
    ------
    StoreError
        A store cannot be opened or a sequence read.
    InputError
        The layout names no idle or locomotion space, or sequences the store lacks; with
        ``four_dvt``, a source without a capture that cannot be made.
    """
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph

    warn_if_open(host, port)
    from surfanim.viewer.surface import appearance_of

    keys = key_bindings(layout)  # a bad binding is refused before the long build
    store = Store.open(database)
    log(f"reading {plural(len(store.sequence_names), 'sequence')} from {database}")
    sequences = {n: store.load_sequence(n) for n in store.sequence_names}
    if layout is None:
        from surfanim.studio.layout import default_layout

        layout = default_layout(sequences)
    log(f"building {plural(len(layout.get('spaces', {})), 'parametric space')} (stored ones are read back)")
    graph, roles = build_parametric_graph(sequences, layout, log=log, store=store)
    idle = sequences[graph.spaces[roles.idle].spec.sources[0]]
    faces = idle.faces
    appearance = appearance_of(idle)
    extra = {}
    for path in playback:
        other = Store.open(path)
        log(f"reading {plural(len(other.sequence_names), 'sequence')} from {path} for playback")
        extra.update({f"{n} ({path})": other.load_sequence(n) for n in other.sequence_names})
    playable = {
        n: s
        for n, s in {**sequences, **extra}.items()
        if s.consistent_topology and s.faces.shape == faces.shape and np.array_equal(s.faces, faces)
    }
    for n in sorted(set(extra) - set(playable)):
        log(f"note: {n} has another connectivity than the character: not in the playback list")
    textures = None
    if four_dvt:
        from surfanim.appearance.texture import captures_for
        from surfanim.studio.capture import is_studio, studio_capture
        from surfanim.viewer.video_texture import PageTextures

        names = sorted({n for sp in graph.spaces.values() for n in sp.spec.sources})
        captures = captures_for(
            store,
            {n: list(range(sequences[n].n_frames)) for n in names},
            sequences,
            size=view_size,
            log=log,
            make_missing=studio_capture,
            makes=is_studio,
        )
        textures = PageTextures(graph, captures, sequences, faces, size=view_size)
        log(f"4D Video Textures of {len(names)} sources at about {view_size}x{view_size} pixels a page")
    log(f"starting the viewer ({appearance.kind} surface, {graph.spaces[roles.idle].fps:g} fps)")
    viewer = Viewer(
        graph,
        roles,
        faces,
        sequences=playable,
        host=host,
        port=port,
        hz=hz,
        appearance=appearance,
        transition_options=transition_options,
        keys=keys,
        textures=textures,
    ).start()
    log(f"surfanim viewer on http://{host}:{viewer.port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0
