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
of the controller (a clamped or ignored command) and of the viewer (a turn the graph cannot
make) show for ``MESSAGE_S`` seconds, their numbers rounded.

An exception in the control loop (or in a command from the page) does not end it: it is one
line on stderr (the traceback with ``verbose``), a red line at the top of the page and a
notification, for ``ERROR_S`` seconds after its last occurrence; a controller that raised is
told to stop (the sliders go to 0, the keys then held count again once pressed anew) and the
loop goes on with the next tick.

The camera frames the character's height and follows it; the ground grid moves under it
(:mod:`surfanim.viewer.camera`); the panel is docked to the right edge, so the canvas the
character is framed in is the part of the page the panel leaves free.

Bound to 127.0.0.1 unless the user asks for another address.
"""

from __future__ import annotations

import re
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from surfanim.data.colors import PLAIN_COLOR
from surfanim.parametric.commands import JUMP_KEYS, Direction, EnterSpace, Jump, Speed, Stop
from surfanim.viewer.camera import GROUND_CELL, GROUND_SECTION, GROUND_SIZE, Follower, ground_of
from surfanim.viewer.escape import html_text, markdown_text
from surfanim.viewer.surface import Appearance, Surface
from surfanim.wording import error_line, plural

if TYPE_CHECKING:
    from surfanim.parametric.commands import Command
    from surfanim.parametric.controller import Status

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
        + f'"><small>{html_text(legend)}</small>'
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
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not abs(rate) <= MAX_KEY_RATE:
                raise InputError(
                    f"spaces.{name}.keys.{code}: the rate must be a number within +-{MAX_KEY_RATE:g} per second, "
                    f"got {rate!r}"
                )
            out[code] = (name, float(rate))
    return out


#: The largest rate a key binding may give (parameter units per second held): a key held for a
#: tick must not throw the parameter past every range (NaN, inf and 1e308 were accepted).
MAX_KEY_RATE = 1000.0


#: Keyboard rates: speed change per second held, direction while a turn key is held.
SPEED_PER_S, TURN_DEG_S = 1.0, 25.0
#: Seconds a controller message stays on the page.
MESSAGE_S = 5.0
#: Seconds an error stays on the page after its last occurrence; seconds between terminal lines
#: of one error repeating (every tick, say).
ERROR_S, ERROR_REPEAT_S = 15.0, 10.0
_TURN_KEYS = frozenset({"KeyA", "KeyD", "ArrowLeft", "ArrowRight"})
_LONG_FLOAT = re.compile(r"-?\d+\.\d{3,}")


@dataclass(frozen=True)
class PlaybackStatus:
    """What a tick shows while a stored sequence plays back instead of the character (the
    controller's ticks return a ``Status``).

    Attributes
    ----------
    sequence : str
        The sequence played, as the playback list names it.
    frame : int
        Its frame shown.
    """

    sequence: str
    frame: int


def status_markdown(status: Status | PlaybackStatus, rate: float) -> str:
    """The page's status lines for a tick: the space and its weights, or the sequence played
    back; the update rate and the tick's time.

    Parameters
    ----------
    status : Status or PlaybackStatus
    rate : float
        Updates sent per second.

    Returns
    -------
    str
        Markdown, its names escaped.
    """
    if isinstance(status, PlaybackStatus):
        space, weights, tick_ms = f"playback {status.sequence}", "", 0.0
    else:
        space, tick_ms = status.node, status.tick_ms
        weights = ", ".join(
            f"{markdown_text(n)} {w:.2f}" for n, w in zip(status.sources, status.weights, strict=False) if w > 0
        )
    return (
        f"**space** {markdown_text(space)}  \n**weights** {weights or '-'}  \n"
        f"**updates** {rate:.1f}/s, tick {tick_ms:.2f} ms  \n"
    )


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


def page_commands(graph, roles) -> tuple[str, ...]:
    """The commands a graph can obey, as the page lists them: ``speed`` with a locomotion
    space, ``direction`` with a turn space or a speed x direction grid, ``jump`` with a jump
    space, ``stop``, ``space`` when there is more than one, and every space's own parameter.

    Parameters
    ----------
    graph : ParametricGraph
    roles : Roles

    Returns
    -------
    tuple of str
    """
    own = [name for sp in graph.spaces.values() for name in sp.spec.names]
    loc = graph.spaces[roles.locomotion] if roles.locomotion else None
    obeyed = {
        "speed": loc is not None,
        "direction": roles.turn is not None or (loc is not None and "direction" in loc.spec.names),
        "jump": bool(roles.jump_length or roles.jump_height),
        "stop": True,
        "space": len(graph.spaces) > 1,
    }
    return tuple(dict.fromkeys([*(c for c, ok in obeyed.items() if ok), *own]))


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
    verbose : bool
        Print an error's traceback on stderr, not only its line.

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
    errors : deque of str
        The last 100 errors caught in the loop or a command, one line each (:func:`error_line`).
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
        verbose: bool = False,
    ):
        from surfanim.parametric.controller import Controller
        from surfanim.viewer.guard import guarded_viser_server

        self.graph, self.roles = graph, roles
        self.bindings = dict(keys or {})  # key code -> (space, rate): the spaces file's keys
        # Every space of a graph is built at its sources' frame rate (one rate per database).
        fps = float(graph.spaces[roles.idle].fps)
        self.controller = Controller(graph, roles, fps=fps, transition_options=dict(transition_options or {}))
        self.sequences = sequences or {}
        self.hz = float(hz)
        check_host(host)
        # Bounded connections, one terminal line per kind of malformed message (viewer/guard.py).
        self.server, self.guard = guarded_viser_server(host, port, verbose=verbose)
        self.host, self.port = host, self.server.get_port()  # viser moves on when the port is busy
        self.updates = 0  # mesh updates sent
        self.textures = textures
        self.images = 0  # 4D Video Texture images sent
        self._textured = False  # the pages show the 4D Video Textures (the mesh hidden)
        self._unsent: dict = {}  # page -> (image, depth) drawn last tick, sent this one
        self.rate = 0.0  # of the last half second
        self.held: set[str] = set()
        self._suspended: set[str] = set()  # keys held when an error stopped the character: ignored until released
        self.playback: tuple | None = None  # (sequence, frame) while playing a stored one
        self.verbose = verbose
        self.errors: deque[str] = deque(maxlen=100)
        self._error_t = -np.inf  # when the last error happened (perf_counter)
        self._printed: tuple[str, float, int] = ("", -np.inf, 0)  # last error printed, when, repeats since
        self._turning = False  # a turn key was held last tick (releasing it straightens the slider)
        self._messages = 0  # controller messages seen so far
        self._message = ""  # the last message, the controller's or the viewer's
        self._message_t = -np.inf  # when it was first seen (perf_counter)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        s = self.server
        s.scene.set_up_direction("+y")
        # Docked, the panel takes its width from the canvas instead of covering the character.
        s.gui.main_panel.dock_right()
        mesh, _ = self.controller.tick(0.0)
        grid = s.scene.add_grid(
            "/ground",
            width=GROUND_SIZE,
            height=GROUND_SIZE,
            plane="xz",
            cell_size=GROUND_CELL,
            section_size=GROUND_SECTION,
        )
        self.follower = Follower(s, grid, mesh.min(0), mesh.max(0))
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
        self.error_md = s.gui.add_markdown("", visible=False)
        self.status_md = s.gui.add_markdown("starting")
        self._motion_controls()
        kinds = self._jump_controls()
        stop = s.gui.add_button("stop")
        stop.on_click(lambda _: self._command(Stop(), sliders=True))
        if self.speed is not None:
            speed = self.speed
            speed.on_update(lambda _: self._command(Speed(speed.value)))
        if self.direction is not None:
            direction = self.direction
            direction.on_update(lambda _: self._command(Direction(direction.value)))
        self.space_sliders: dict[str, Any] = {}
        steered = {r.idle, r.locomotion, r.turn, r.jump_length, r.jump_height}
        others = [n for n in g.spaces if n not in steered]
        if others:
            with s.gui.add_folder("spaces"):
                for name in others:
                    self._space_control(name)
        if self.sequences:
            self._playback_list()
        self.follow = s.gui.add_checkbox("camera follows", initial_value=True)
        self.video_texture = None
        if self.textures is not None:
            self.video_texture = s.gui.add_checkbox("4D Video Textures", initial_value=True)
        self._keyboard(bool(kinds))
        s.gui.add_markdown("**commands** " + ", ".join(markdown_text(c) for c in page_commands(g, r)))

    def _motion_controls(self) -> None:
        """The speed and direction sliders, where the graph has their spaces (else None)."""
        s, g, r = self.server, self.graph, self.roles
        self.speed = self.direction = None
        if r.locomotion:
            lo, hi = g.spaces[r.locomotion].map.range_of("speed")
            self.speed = s.gui.add_slider("speed (m/s)", min=0.0, max=round(hi, 2), step=0.05, initial_value=0.0)
        if r.turn:
            lo, hi = g.spaces[r.turn].map.range_of("direction")
            self.direction = s.gui.add_slider(
                "direction (deg/s)", min=round(lo, 1), max=round(hi, 1), step=1.0, initial_value=0.0
            )

    def _jump_controls(self) -> list[str]:
        """The jump's kind, its slider and its button, where the graph has jump spaces;
        returns the kinds offered (``length``, ``height``), none without."""
        s, g, r = self.server, self.graph, self.roles
        # Any: viser types a handle's value as read-only, though setting it is how a page is updated.
        self.jump_kind: Any = None
        self.jump_value: Any = None
        kinds = [k for k, role in (("length", r.jump_length), ("height", r.jump_height)) if role]
        if not kinds:
            return kinds
        jump_kind: Any = s.gui.add_dropdown("jump by", options=kinds, initial_value=kinds[0])
        space = g.spaces[r.jump_length if kinds[0] == "length" else r.jump_height]
        lo, hi = space.map.range
        jump_value: Any = s.gui.add_slider(
            "jump (m)", min=round(lo, 2), max=round(hi, 2), step=0.01, initial_value=round((lo + hi) / 2, 2)
        )
        self.jump_kind, self.jump_value = jump_kind, jump_value
        jump = s.gui.add_button("jump (space)")
        jump.on_click(lambda _: self._jump())

        @jump_kind.on_update
        def _(_):
            if jump_kind.value not in kinds:  # a page may send any value: back to an option
                jump_kind.value = kinds[0]
                return
            sp = g.spaces[r.jump_length if jump_kind.value == "length" else r.jump_height]
            lo, hi = sp.map.range
            jump_value.min, jump_value.max = round(lo, 2), round(hi, 2)
            jump_value.value = round((lo + hi) / 2, 2)

        return kinds

    def _playback_list(self) -> None:
        """The list of stored sequences to play back instead of the character."""
        names = ["(interactive)"] + sorted(self.sequences)
        play_list: Any = self.server.gui.add_dropdown("play back", options=names, initial_value=names[0])
        self.play_list = play_list

        @play_list.on_update
        def _(_):
            name = play_list.value
            if name not in names:  # a page may send any value: back to what plays
                play_list.value = self.playback[0] if self.playback else names[0]
                return
            with self._lock:
                self.playback = None if name == "(interactive)" else (name, 0.0)

    def _keyboard(self, jumps: bool) -> None:
        """The key bridge (module docstring), its legend, and what the held keys do when they
        change (``jumps``: the space key jumps)."""
        s = self.server
        self.keys_field = s.gui.add_text("keyboard", initial_value=KEY_PREFIX)
        legend = []
        if self.speed is not None:
            legend.append("W/S or up/down speed")
        if self.direction is not None:
            legend.append("A/D or left/right turn")
        if jumps:
            legend.append("space jump")
        legend += [
            f"{code.removeprefix('Key').removeprefix('Digit')} {name}" for code, (name, _) in self.bindings.items()
        ]
        s.gui.add_html(key_bridge_html(set(_KEYS) | set(self.bindings), "keys: " + (", ".join(legend) or "none")))

        @self.keys_field.on_update
        def _(_):
            v = self.keys_field.value
            held = set(filter(None, v[len(KEY_PREFIX) :].split(","))) if v.startswith(KEY_PREFIX) else set()
            pressed, self.held = held - self.held, held
            self._suspended &= held
            if "Space" in pressed:
                self._jump()
            if pressed & _TURN_KEYS:
                note = self.turn_note()
                if note:
                    self.say(note)
            for code in pressed:  # a clip's key plays it
                name = self.bindings.get(code, (None, 0.0))[0]
                if name is not None and not self.graph.spaces[name].spec.names:
                    self._command(EnterSpace(name))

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
            slider.on_update(lambda _: self._command(EnterSpace(name, {parameter: float(slider.value)})))
            button.on_click(lambda _: self._command(EnterSpace(name, {parameter: float(slider.value)})))
        else:
            button.on_click(lambda _: self._command(EnterSpace(name)))

    def _command(self, cmd: Command, sliders: bool = False) -> None:
        """Give the controller a command built from the page's widgets (their values typed by
        viser: the records are built here, nothing is decoded); with ``sliders``, set the
        speed and direction sliders back to 0."""
        try:
            with self._lock:
                self.controller.command(cmd)
        except Exception as exc:  # noqa: BLE001 - shown on the page and the terminal, the viewer goes on
            self.report(exc, "a command from the page")
        if sliders:
            if self.speed is not None:
                self.speed.value = 0.0  # type: ignore[misc]  # viser's setter does not follow its getter
            if self.direction is not None:
                self.direction.value = 0.0  # type: ignore[misc]

    def turn_note(self) -> str:
        """What the page says when a turn key is pressed and the graph cannot turn at the
        commanded speed ("" when it can, or when stopped: the controller says that itself).

        Returns
        -------
        str
        """
        g, r = self.graph, self.roles
        loc = g.spaces[r.locomotion] if r.locomotion else None
        grid = loc is not None and "direction" in loc.spec.names
        if r.turn is None and not grid:
            return "A/D: this graph cannot turn (no space with a direction parameter); ignored"
        speed = float(self.controller.speed)
        if self.controller.stopped or speed <= 0:
            return ""
        if grid:
            assert loc is not None and loc.map is not None
            names = loc.spec.names
            d = names.index("direction")
            reach = []
            for sign in (-1.0, 1.0):
                want = np.zeros(2)
                want[names.index("speed")], want[d] = speed, sign * 1e3
                reach.append(float(loc.map.forward(loc.map.inverse(want)[0])[d]))
            if max(abs(x) for x in reach) < 1.0:
                return f"A/D: at {speed:.2f} m/s this graph cannot turn ({r.locomotion} has no turn at that speed)"
            return ""
        lo, hi = self._turn_speeds
        if not 0.9 * lo <= speed <= 1.1 * hi:
            return f"A/D: this graph turns only at {lo:.2f}-{hi:.2f} m/s ({r.turn}), not at {speed:.2f} m/s"
        return ""

    @property
    def _turn_speeds(self) -> tuple[float, float]:
        """The slowest and fastest speed of the turn space's sources (measured on their root)."""
        sp = self.graph.spaces[self.roles.turn]
        v = [sp.measure(float(u))["speed"] for u in range(sp.n)]
        return float(min(v)), float(max(v))

    def say(self, text: str) -> None:
        """Show a message of the viewer's own on the page, as the controller's are."""
        self._message, self._message_t = text, time.perf_counter()

    def report(self, exc: BaseException, where: str) -> None:
        """An exception caught ``where``: one line on stderr (repeats of the same one at most
        every ``ERROR_REPEAT_S`` seconds, counted), on the page for ``ERROR_S`` seconds.

        Parameters
        ----------
        exc : BaseException
        where : str
            What raised: "the control loop", "a command from the page".
        """
        line = error_line(exc)
        now = time.perf_counter()
        self.errors.append(line)
        self._error_t = now
        last, t, repeats = self._printed
        if line != last or now - t >= ERROR_REPEAT_S:
            again = f" (and {repeats} times since the last line)" if line == last and repeats else ""
            print(f"viewer: error in {where}: {line}{again}; the viewer goes on", file=sys.stderr, flush=True)
            if self.verbose:
                traceback.print_exception(exc, file=sys.stderr)
            self._printed = (line, now, 0)
            text = f"**error** in {markdown_text(where)}: {markdown_text(page_message(line))} (the viewer goes on)"
            self.error_md.content = f'<span style="color:#c62828">{text}</span>'
            self.error_md.visible = True
            for client in list(self.server.get_clients().values()):
                try:
                    client.add_notification(
                        "error", markdown_text(page_message(line)), color="red", auto_close_seconds=ERROR_S
                    )
                except Exception:  # noqa: BLE001 - a page closing: it has no error to show
                    pass
        else:
            self._printed = (last, t, repeats + 1)

    def _jump(self) -> None:
        if self.jump_kind is not None:
            assert self.jump_value is not None
            kind = self.jump_kind.value
            if kind in JUMP_KEYS:  # else a page's stray value, which the dropdown snaps back from
                self._command(Jump(**{kind: float(self.jump_value.value)}))

    # -- loop ---------------------------------------------------------------------------------

    def _keys(self, dt: float) -> None:
        h = self.held - self._suspended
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
            self._command(Direction(turn * TURN_DEG_S))
        self._turning = bool(turn)

    def _loop(self) -> None:
        period = 1.0 / self.hz
        next_t = last = time.perf_counter()
        count_t, count_n = last, 0
        while not self._stop.is_set():
            now = time.perf_counter()
            dt = min(now - last, 0.25)
            last = now
            try:
                status = self._tick(dt)
                if now - count_t >= 0.5:
                    # What the pages got: mesh updates, or 4D Video Texture images while those show.
                    sent = self.updates + self.images
                    self.rate = (sent - count_n) / (now - count_t)
                    count_t, count_n = now, sent
                    self._show_status(status, now)
            except Exception as exc:  # noqa: BLE001 - shown on the page and the terminal; the loop goes on
                self.report(exc, "the control loop")
                if self.playback is None:
                    # The commands that led here are dropped: the character goes back to idle,
                    # and the keys held (W, say) count again once released and pressed anew.
                    self._suspended = set(self.held)
                    self._command(Stop(), sliders=True)
            if now - self._error_t > ERROR_S and self.error_md.visible:
                self.error_md.visible = False
            next_t += period
            pause = next_t - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            else:
                next_t = time.perf_counter()

    def _show_status(self, status: Status | PlaybackStatus, now: float) -> None:
        self.status_md.content = status_markdown(status, self.rate) + self.message(now)

    def _tick(self, dt: float) -> Status | PlaybackStatus:
        """One tick: keys, the controller (or the stored sequence played), the pages; returns
        the status."""
        self._keys(dt)
        status: Status | PlaybackStatus
        with self._lock:
            if self.playback is not None:
                name, f = self.playback
                seq = self.sequences[name]
                f = (f + dt * seq.fps) % seq.n_frames
                self.playback = (name, f)
                mesh, status = seq.vertices[int(f)], PlaybackStatus(name, int(f))
            else:
                mesh, status = self.controller.tick(dt)
        if not self._textured:  # a hidden mesh's vertices would cost the pages for nothing
            self.surface.update(mesh)
            self.updates += 1
        self.follower.update(ground_of(mesh), cameras=bool(self.follow.value))
        self._show_textures(mesh, status)
        return status

    def _show_textures(self, mesh: np.ndarray, status: Status | PlaybackStatus) -> None:
        """Send each page the 4D Video Texture at its own viewpoint while the toggle is on
        (the interactive character only: a stored sequence plays as its mesh); hide the mesh
        meanwhile, and bring it back, the background cleared, when the toggle goes off."""
        from surfanim.viewer.video_texture import JPEG_QUALITY, page_camera

        want = (
            self.video_texture is not None
            and bool(self.video_texture.value)
            and self.playback is None
            and not isinstance(status, PlaybackStatus)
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
            self._messages, self._message, self._message_t = len(msgs), msgs[-1]["message"], now
        if not self._message or now - self._message_t > MESSAGE_S:
            return ""
        return f"*{markdown_text(page_message(self._message))}*"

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
        self.guard.close()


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


def check_host(host: str) -> None:
    """Refuse a ``--host`` this machine cannot listen on, before a server is started (viser
    reports the failed bind from its thread and the viewer would serve nothing).

    Parameters
    ----------
    host : str
        The address to bind.

    Raises
    ------
    InputError
        ``host`` does not resolve, or is not an address of this machine.
    """
    import socket

    from surfanim.errors import InputError

    try:
        family, kind, _, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
    except (socket.gaierror, UnicodeError) as exc:
        raise InputError(f"--host {host}: not an address ({getattr(exc, 'strerror', None) or exc})") from None
    with socket.socket(family, kind) as probe:
        try:
            probe.bind(address[:2])
        except OSError as exc:
            raise InputError(
                f"--host {host}: cannot listen there ({exc.strerror}); give an address of this machine, "
                "such as 127.0.0.1 or 0.0.0.0"
            ) from None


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
    verbose: bool = False,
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
    verbose : bool
        Print the traceback of an error the viewer goes on after, not only its line.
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
    check_host(host)
    warn_if_open(host, port)
    keys = key_bindings(layout)  # a bad binding is refused before the long build
    c = _character(database, layout, playback, log, view_size=view_size if four_dvt else None)
    viewer = _start_viewer(
        c, log, host=host, port=port, hz=hz, transition_options=transition_options, keys=keys, verbose=verbose
    )
    log(f"surfanim viewer on http://{host}:{viewer.port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0


@dataclass(frozen=True)
class _Character:
    """What :func:`serve` serves (:func:`_character`)."""

    graph: Any  # ParametricGraph
    roles: Any  # Roles
    faces: np.ndarray  # (T, 3) int: the character's connectivity
    appearance: Appearance
    playable: dict  # name -> MeshSequence of that connectivity
    textures: Any  # PageTextures, or None


def _character(database: str, layout: dict | None, playback: Sequence[str], log, *, view_size: int | None):
    """The graph of ``layout`` (the studio's by default) built from the store at
    ``database`` (stored spaces read back), the character's look, the sequences to play
    back, and its 4D Video Textures at ``view_size`` (None: without)."""
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.viewer.surface import appearance_of

    store = Store.open(database)
    log(f"reading {plural(len(store.sequence_names), 'sequence')} from {database}")
    sequences = {n: store.load_sequence(n) for n in store.sequence_names}
    if layout is None:
        from surfanim.studio.layout import default_layout

        layout = default_layout(sequences)
    log(f"building {plural(len(layout.get('spaces', {})), 'parametric space')} (stored ones are read back)")
    graph, roles = build_parametric_graph(sequences, layout, log=log, store=store)
    idle = sequences[graph.spaces[roles.idle].spec.sources[0]]
    playable = _playable(sequences, playback, idle.faces, log)
    textures = None if view_size is None else _page_textures(store, graph, sequences, idle.faces, view_size, log)
    return _Character(graph, roles, idle.faces, appearance_of(idle), playable, textures)


def _start_viewer(c: _Character, log, **options) -> Viewer:
    """The viewer of ``c``, started; ``options`` as :class:`Viewer` takes them."""
    log(f"starting the viewer ({c.appearance.kind} surface, {c.graph.spaces[c.roles.idle].fps:g} fps)")
    return Viewer(
        c.graph, c.roles, c.faces, sequences=c.playable, appearance=c.appearance, textures=c.textures, **options
    ).start()


def _playable(sequences: dict, playback: Sequence[str], faces: np.ndarray, log) -> dict:
    """The sequences of the database and of the ``playback`` stores that have the
    character's connectivity (a note logged for each other one left out)."""
    from surfanim.data.store import Store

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
    return playable


def _page_textures(store, graph, sequences: dict, faces: np.ndarray, view_size: int, log):
    """The character's 4D Video Textures for the pages: every source's capture of every
    frame (the studio's own made and stored where missing)."""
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
    return textures
