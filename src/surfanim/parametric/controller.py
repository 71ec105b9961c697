"""A real-time character on a 4D Parametric Motion Graph.

Each tick the controller advances time, follows the user's current commands (``speed`` m/s,
``direction`` deg/s, ``jump`` with a ``height`` or ``length``, ``stop``), makes transitions
between spaces when the commands ask for another one (found at run time on the trellises of
``surfanim.graph``'s parametric counterpart, ``ParametricGraph.transition``), and returns the
mesh on its integrated root. Internally it steps whole frames of the data's frame rate; a tick
of any length runs the frames that are due and interpolates the shown mesh between the last
two, so a 60 Hz display stays smooth over 25 fps data.

Commands are the graph's own: besides ``speed``, ``direction``, ``jump`` and ``stop``, the name
of any space's parameter (``{"strength": 0.7}`` goes to the space with that parameter, the
current one first) and ``{"space": NAME}`` with or without its parameter (``{"space": "punch",
"strength": 0.7}``). A cyclic space is then played until another command; a clip (a jump, a
punch) once, after which the character goes back to what the other commands say.

Bad commands (unknown names, parameters outside a space's range, a jump with neither height nor
length) leave a message in ``messages`` and the character carries on with the last valid state:
out-of-range values are clamped to the range, unknown commands ignored.

The commands are records (``Speed``, ``Direction``, ``Jump``, ``Stop``, ``EnterSpace``,
``SetParameter`` of :mod:`surfanim.parametric.commands`), decoded once where they come in (a
script file, a JSON object given to :meth:`Controller.command`) or built by the viewer from its
widgets. Each tick returns a frozen :class:`Status`, read as fields (the weights per source are
computed there once); ``Status.to_json()`` is the dict the reports carry.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, get_args

import numpy as np

from surfanim.parametric.commands import (
    Command,
    Direction,
    EnterSpace,
    Ignored,
    Jump,
    Scheduled,
    SetParameter,
    Speed,
    Stop,
    decode_command,
    schedule,
)
from surfanim.parametric.graph import L_MAX, ParametricGraph
from surfanim.parametric.motion import place

#: Frames over which a switch between spaces is cross-faded, and the most the weight moves
#: per frame during free play (so speed and direction change smoothly).
CROSSFADE, DU_FREE = 5, 0.04
#: The commands every graph has; each space's parameter name is one more (module docstring).
COMMANDS = ("speed", "direction", "jump", "stop", "space")
#: The record types ``Controller.command`` takes as they are (anything else is decoded).
COMMAND_TYPES = get_args(Command)


@dataclass
class Roles:
    """Which space plays which part (names of spaces in the graph).

    Attributes
    ----------
    idle : str
        The space the character starts and rests in (its parameter, if any, is left alone).
    locomotion : str or None
        The space the speed command steers; None where the graph has none.
    turn, jump_length, jump_height : str or None
        The spaces of the turn, long-jump and high-jump commands; None where the graph has none.
    """

    idle: str
    locomotion: str | None = None
    turn: str | None = None
    jump_length: str | None = None
    jump_height: str | None = None


@dataclass
class State:
    """Where the character is: its space, pose in it and root.

    Attributes
    ----------
    node : str
        The current space.
    k, u : float
        Fractional sample and weight in it (``u`` a ``(2,)`` array in a grid of sources).
    x, z : float
        The root's ground position, metres.
    heading : float
        The root's heading, radians about +y.
    """

    node: str
    k: float
    u: Any  # float, or a (2,) array in a grid of sources
    x: float = 0.0
    z: float = 0.0
    heading: float = 0.0


@dataclass
class Fade:
    """The pose being cross-faded out after a switch between spaces.

    Attributes
    ----------
    node : str
        The space left.
    k, u : float
        Fractional sample and weight in it, played on during the fade.
    left : int
        Frames of the fade still to play.
    """

    node: str
    k: float
    u: Any  # as State.u
    left: int


@dataclass(frozen=True)
class Clip:
    """A clip (a jump, a punch) the commands asked to play once.

    Attributes
    ----------
    space : str
        The clip's space.
    u : float
        Its weight there.
    values : dict
        The parameter values asked for, by name (a jump's clamped ``length`` or ``height``).
    """

    space: str
    u: Any  # as State.u
    values: Mapping[str, float]

    def to_json(self) -> dict:
        """``{"space", "u", **values}``, as ``run_script``'s ``requested`` has it."""
        return {"space": self.space, "u": self.u, **self.values}


@dataclass(frozen=True, eq=False)  # eq=False: compared by identity, its arrays have no truth value
class Status:
    """What a tick shows: the character's space, pose in it, weights and root.

    Attributes
    ----------
    frame : int
        Frames stepped so far.
    node : str
        The current space.
    k : float
        Fractional sample in it.
    u : float or (2,) float
        Its weight (a ``(2,)`` array in a grid of sources; a copy).
    weights : (S,) float
        Per source of the space, summing to 1: the one computation of them that the reports,
        the page and the 4D Video Textures read.
    sources : tuple of str
        The space's sources, in ``weights``' order.
    x, z : float
        The root's ground position, metres.
    heading : float
        The root's heading, radians about +y.
    in_transition : bool
        A transition is being played (its plan, or the cross-fade after it).
    tick_ms : float
        Wall time of the tick, milliseconds.
    """

    frame: int
    node: str
    k: float
    u: Any
    weights: np.ndarray
    sources: tuple[str, ...]
    x: float
    z: float
    heading: float
    in_transition: bool
    tick_ms: float

    @property
    def heading_deg(self) -> float:
        """The root's heading, degrees about +y."""
        return float(np.degrees(self.heading))

    def to_json(self) -> dict:
        """The status as a JSON dict.

        Returns
        -------
        dict
            ``frame``, ``node``, ``k``, ``u``, ``weights`` (per source, rounded to 3 decimals),
            ``sources``, ``x``, ``z`` (metres), ``heading_deg``, ``in_transition`` and
            ``tick_ms``.
        """
        return {
            "frame": self.frame,
            "node": self.node,
            "k": self.k,
            "u": self.u.tolist() if isinstance(self.u, np.ndarray) else self.u,
            "weights": self.weights.round(3).tolist(),
            "sources": list(self.sources),
            "x": self.x,
            "z": self.z,
            "heading_deg": self.heading_deg,
            "in_transition": self.in_transition,
            "tick_ms": self.tick_ms,
        }


@dataclass
class Controller:
    """A character driven by commands on a 4D Parametric Motion Graph (see the module docstring).

    Attributes
    ----------
    graph : ParametricGraph
        The spaces and links.
    roles : Roles
        Which space plays which part; ``idle`` and ``locomotion`` must be spaces of ``graph``.
    fps : float
        Frames per second the controller steps (the data's frame rate).
    start_heading : float
        The root's initial heading, radians about +y.
    transition_options : dict
        Options of every transition query (``l_max``, ``du``, ``lam``; see
        ``ParametricGraph.transition``).
    state : State
        Where the character is now (set on construction, in the idle space).
    messages : list of dict
        ``{"frame", "time_s", "message"}`` per ignored or clamped command.
    transitions : list of dict
        Per switch between spaces: frame, time, spaces, latency, costs, query time.

    Raises
    ------
    InputError
        A role names a space ``graph`` does not have.
    """

    graph: ParametricGraph
    roles: Roles
    fps: float = 25.0
    start_heading: float = 0.0
    #: Options of every transition query (``l_max``, ``du``, ``lam``; see ``ParametricGraph.transition``).
    transition_options: dict = field(default_factory=dict)

    def __post_init__(self):
        from surfanim.errors import InputError

        g = self.graph
        for role, name in vars(self.roles).items():
            if (name is not None or role == "idle") and name not in g.spaces:
                raise InputError(f"the graph has no {role} space {name!r} (spaces: {', '.join(g.spaces)})")
        self.state = State(self.roles.idle, 0.0, g.spaces[self.roles.idle].origin, heading=self.start_heading)
        self.goal: tuple[str, float] | None = None  # a cyclic space a generic command asked for
        self.u_target = g.spaces[self.roles.idle].origin
        self.speed = 0.0
        self.direction = 0.0
        self.stopped = True
        self.jump: Clip | None = None
        self.plan: deque = deque()
        self.fade: Fade | None = None
        self.frame = 0
        self.messages: list[dict] = []
        self.transitions: list[dict] = []
        self._clock = 0.0
        self._last = self._pose()
        self._prev = self._last

    # -- commands -----------------------------------------------------------------------------

    def command(self, cmd: Command | Mapping) -> None:
        """Apply one command; problems become ``messages`` rather than errors.

        Parameters
        ----------
        cmd : Command or dict
            A record of :mod:`surfanim.parametric.commands` (``Speed(1.2)``,
            ``Jump(length=0.8)``, ``EnterSpace("punch", {"strength": 0.7})``...), or a JSON
            object of them (``{"speed": m/s}``, ``{"direction": deg/s}``, ``{"jump":
            {"length": m}}``, ``{"stop": true}``...; a ``"t"`` key is ignored), decoded here
            (``decode_command(..., strict=False)``: what it refuses becomes a message). Values
            outside a space's range are clamped to it.
        """
        if isinstance(cmd, COMMAND_TYPES):
            self._apply(cmd)
            return
        for c in decode_command(cmd, self.commands, strict=False):
            self._apply(c)

    def _apply(self, cmd: Command) -> None:
        match cmd:
            case Ignored(message):
                self._say(message)
            case Stop():
                self.stopped, self.speed, self.direction, self.goal = True, 0.0, 0.0, None
            case Speed(value):
                self._set_speed(value)
            case Direction(value):
                self._set_direction(value)
            case Jump():
                self._jump(cmd)
            case SetParameter(name, value):
                space = self._space_with(name)
                if space is None:
                    self._say(f"unknown command {name!r} (known: {', '.join(self.commands)}); ignored")
                else:
                    self._enter(EnterSpace(space, {name: value}))
            case EnterSpace():
                self._enter(cmd)

    def _set_speed(self, value: float) -> None:
        loc = self.roles.locomotion
        v = self._number("speed", value)
        if loc is None:
            self._say("speed: this graph has no locomotion space (a cyclic space with a speed parameter); ignored")
        elif v is not None:
            self.speed = self._clamped(loc, "speed", v)
            self.stopped = self.speed <= 0
            self.goal = None
            self._note_turn_speed()

    def _set_direction(self, value: float) -> None:
        v = self._number("direction", value)
        if v is None:
            pass
        elif self.roles.turn is None:
            if v:
                self._say(
                    f"direction {v:g}: this graph has no turn space (a cyclic space with a direction "
                    "parameter): the character goes straight"
                )
        else:
            self.direction = self._clamped(self.roles.turn, "direction", v)
            if self.stopped and self.direction:
                self._say("direction given while stopped: it applies once a speed is set")
            self._note_turn_speed()

    def _note_turn_speed(self) -> None:
        """Say so when a turn is asked at a speed its space does not go at: a turn space plays
        its sources' own speed (a walk's turns slow a jog to a walk)."""
        turn = self.roles.turn
        if turn is None or self.stopped or not self.direction or turn == self.roles.locomotion:
            return
        sp = self.graph.spaces[turn]
        if sp.map is None or not sp.cyclic or "speed" in sp.spec.names:
            return
        speed = sp.measure(sp.map.inverse(self.direction)[0])["speed"]
        if abs(speed - self.speed) > 0.05 * self.speed:
            self._say(
                f"direction {self.direction:g} at speed {self.speed:g}: {turn} turns at {speed:.2f} m/s "
                "(its sources' speed)"
            )

    @property
    def commands(self) -> tuple[str, ...]:
        """The command names this graph takes: ``COMMANDS`` and every space's parameter."""
        own = [name for sp in self.graph.spaces.values() for name in sp.spec.names]
        return tuple(dict.fromkeys([*COMMANDS, *own]))

    def _space_with(self, parameter: str) -> str | None:
        """The space whose parameter is ``parameter``: the current one if it is, else the
        first; None if none has it."""
        if parameter in self.graph.spaces[self.state.node].spec.names:
            return self.state.node
        return next((n for n, sp in self.graph.spaces.items() if parameter in sp.spec.names), None)

    def _enter(self, cmd: EnterSpace) -> None:
        """Go to ``cmd.space`` with its parameters' values, if any (a cyclic space until
        another command, a clip once)."""
        name = cmd.space
        if name not in self.graph.spaces:
            self._say(f"unknown space {name!r} (spaces: {', '.join(self.graph.spaces)}); ignored")
            return
        sp = self.graph.spaces[name]
        wrong = [k for k in cmd.parameters if k not in sp.spec.names]
        if wrong:
            has = f"its parameters are {list(sp.spec.names)}" if sp.spec.names else "it has no parameter"
            self._say(f"space {name!r}: {wrong[0]!r} is not its parameter ({has}); ignored")
            return
        u = self.state.u if name == self.state.node else sp.origin
        if cmd.parameters:
            values = {}
            for k, given in cmd.parameters.items():
                v = self._number(k, given)
                if v is None:
                    return
                values[k] = self._clamped(name, k, v)
            u = self._target(name, values, near=u)
        if sp.cyclic:
            self.goal, self.stopped = (name, u), False
        else:
            self.jump = Clip(name, u, dict(cmd.parameters))

    def _jump(self, cmd: Jump) -> None:
        kind = cmd.kind
        role = self.roles.jump_length if kind == "length" else self.roles.jump_height
        if role is None or role not in self.graph.spaces:
            self._say(f"jump {kind}: this graph has no such jump space; ignored")
            return
        v = self._number(f"jump {kind}", cmd.value)
        if v is not None:
            value = self._clamped(role, kind, v)
            m = self.graph.spaces[role].map
            assert m is not None  # a jump space has a parameter
            self.jump = Clip(role, m.inverse(value)[0], {kind: value})

    def _number(self, name: str, value: float) -> float | None:
        """``value``, or None with a message where it is not finite (a record built directly,
        such as the page's ``Speed(nan)``: what is decoded is checked already)."""
        v = float(value)
        if not np.isfinite(v):
            self._say(f"{name} {value!r} is not a number; ignored")
            return None
        return v

    def _clamped(self, space: str, parameter: str, value: float) -> float:
        m = self.graph.spaces[space].map
        if parameter == "speed" and value <= 0:
            return 0.0
        if parameter == "direction" and abs(value) < 1.0:
            return 0.0
        if m is None:
            return value
        lo, hi = m.range_of(parameter)
        if not lo - 1e-9 <= value <= hi + 1e-9:
            clamped = float(np.clip(value, lo, hi))
            sp = self.graph.spaces[space]
            if sp.n == 1:  # one source: the space has its one value (docs/parametric.md)
                self._say(
                    f"{parameter} {value:g}: {space} has one source ({sp.spec.sources[0]}), whose {parameter} is "
                    f"{lo:.2f} only: using {clamped:.2f}"
                )
            else:
                self._say(f"{parameter} {value:g} is outside {space}'s range {lo:.2f}..{hi:.2f}: using {clamped:.2f}")
            return clamped
        return value

    def _say(self, text: str) -> None:
        self.messages.append({"frame": self.frame, "time_s": self.frame / self.fps, "message": text})

    # -- what the commands ask for ------------------------------------------------------------

    def _wanted(self) -> tuple[str, Any]:
        """(space, weight) the current commands ask for."""
        r = self.roles
        if self.jump is not None:
            return self.jump.space, self.jump.u
        if self.goal is not None:
            return self.goal
        if self.stopped or self.speed <= 0 or r.locomotion is None:
            return r.idle, self.graph.spaces[r.idle].origin
        loc = self.graph.spaces[r.locomotion]
        if "direction" in loc.spec.names:  # a grid of speed x direction: both at once
            return r.locomotion, self._target(r.locomotion, {"speed": self.speed, "direction": self.direction})
        if self.direction and r.turn is not None:
            sp = self.graph.spaces[r.turn]
            assert sp.map is not None
            return r.turn, sp.map.inverse(self.direction, near=self.state.u)[0]
        sp = self.graph.spaces[r.locomotion]
        assert sp.map is not None
        return r.locomotion, sp.map.inverse(self.speed, near=self.state.u)[0]

    def _target(self, name: str, values: dict, near=None):
        """The weights of space ``name`` for parameter ``values`` (a dict by name); a grid's
        parameter not given keeps its value at ``near`` (0 for a direction)."""
        sp = self.graph.spaces[name]
        m: Any = sp.map  # a ParameterMap, or a GridMap for a grid
        assert m is not None  # only spaces with parameters are steered
        if sp.spec.grid is None:
            return m.inverse(values[sp.spec.names[0]], near=near)[0]
        here = m.forward(near if near is not None else sp.origin)
        want = [values.get(a, 0.0 if a == "direction" else float(here[i])) for i, a in enumerate(sp.spec.names)]
        return m.inverse(np.array(want))[0]

    def _route(self, src: str, dst: str) -> str:
        """The next space on the fewest links from ``src`` to ``dst`` (breadth first); ``src``
        itself when ``dst`` cannot be reached."""
        came = {src: src}
        frontier = [src]
        while frontier and dst not in came:
            nxt = []
            for a in frontier:
                for b in self.graph.spaces:
                    if b not in came and self.graph.linked(a, b):
                        came[b] = a
                        nxt.append(b)
            frontier = nxt
        if dst not in came:
            return src  # unreachable: stay
        hop = dst
        while came[hop] != src:
            hop = came[hop]
        return hop

    # -- time -----------------------------------------------------------------------------------

    def tick(self, dt: float) -> tuple[np.ndarray, Status]:
        """Advance ``dt`` seconds, running the frames that fall due.

        Parameters
        ----------
        dt : float
            Seconds since the last tick.

        Returns
        -------
        mesh : (V, 3) float32
            The world-space mesh, interpolated between the last two frames, metres.
        status : Status
            As :meth:`status`, with this tick's wall time.
        """
        t0 = time.perf_counter()
        self._clock += dt * self.fps
        while self._clock >= 1.0:
            self._clock -= 1.0
            self._step()
        a = float(self._clock)
        mesh = self._last if a < 1e-6 else ((1 - a) * self._prev + a * self._last).astype(np.float32)
        return mesh, self.status(time.perf_counter() - t0)

    def status(self, seconds: float = 0.0) -> Status:
        """The character's state now.

        Parameters
        ----------
        seconds : float
            Wall time of the tick, reported as ``tick_ms``.

        Returns
        -------
        Status
            Its ``to_json()`` is the dict reports and scripts carry.
        """
        s = self.state
        sp = self.graph.spaces[s.node]
        return Status(
            frame=self.frame,
            node=s.node,
            k=s.k,
            u=s.u.copy() if isinstance(s.u, np.ndarray) else s.u,
            weights=sp.weights(s.u),
            sources=tuple(sp.spec.sources),
            x=s.x,
            z=s.z,
            heading=s.heading,
            in_transition=bool(self.plan) or self.fade is not None,
            tick_ms=1000 * seconds,
        )

    def _rate(self, node: str, u: float) -> float:
        sp = self.graph.spaces[node]
        return sp.samples / sp.duration(u)

    def _advance_root(self, node: str, k: float, u: float, samples: float) -> None:
        step = self.graph.spaces[node].step(k, u) * samples
        s = self.state
        c, sn = np.cos(s.heading), np.sin(s.heading)
        s.x += c * step[0] + sn * step[1]
        s.z += -sn * step[0] + c * step[1]
        s.heading += step[2]

    def _step(self) -> None:
        """One frame: follow a planned transition, or play freely (which may plan one, played
        from its first frame right away); then the cross-fade and the pose."""
        self.frame += 1
        if not self.plan:
            self._free_play()
        if self.plan:
            self._follow_plan()
        if self.fade is not None:
            f = self.fade
            f.k = self.graph.spaces[f.node].advance(f.k, self._rate(f.node, f.u))
            f.left -= 1
            if f.left <= 0:
                self.fade = None
        self._prev, self._last = self._last, self._pose()

    def _follow_plan(self) -> None:
        s = self.state
        node, k, u = self.plan.popleft()
        if node == s.node:
            sp = self.graph.spaces[node]
            self._advance_root(node, s.k, s.u, (k - s.k) % sp.samples if sp.cyclic else k - s.k)
        else:  # the switch: root steps on at the destination's rate
            self._advance_root(node, k, u, self._rate(node, u))
            self.fade = Fade(s.node, s.k, s.u, CROSSFADE)
        s.node, s.k, s.u = node, k, u

    def _free_play(self) -> None:
        """Advance within the current space towards the commands' weight, or plan the
        transition the commands ask for (leaving the frame to the plan)."""
        s = self.state
        sp = self.graph.spaces[s.node]
        want, u_want = self._wanted()
        if want == s.node:
            self.u_target = u_want
        l_max = self.transition_options.get("l_max", L_MAX)
        clip_done = not sp.cyclic and s.k >= sp.samples - 1 - l_max * self._rate(s.node, s.u)
        if clip_done and self.jump is not None and want == s.node:
            self.jump = None  # the jump is played out: go back to what the commands say
            want, u_want = self._wanted()
        if want != s.node and (sp.cyclic or clip_done):
            hop = self._route(s.node, want)
            self._start_transition(hop, u_want if hop == want else None)
            if self.plan:
                return
        rate = self._rate(s.node, s.u)
        self._advance_root(s.node, s.k, s.u, rate)
        s.k = sp.advance(s.k, rate)
        step = np.clip(np.asarray(self.u_target) - s.u, -DU_FREE, DU_FREE)
        s.u = s.u + step if isinstance(s.u, np.ndarray) else float(s.u + step)

    def _start_transition(self, dst: str, u_d: float | None) -> None:
        s = self.state
        D = self.graph.spaces[dst]
        if dst == s.node:
            return
        if u_d is None:  # a space on the way: its weight for the current speed, or straight
            u_d = D.origin
            if "speed" in D.spec.names:
                assert D.map is not None
                u_d = self._target(dst, {"speed": max(self.speed, D.map.range_of("speed")[0]), "direction": 0.0})
            elif "direction" in D.spec.names:
                u_d = self._target(dst, {"direction": 0.0})
        tr = self.graph.transition(s.node, s.k, s.u, dst, u_d, **self.transition_options)
        steps = [(s.node, k, u) for k, u in tr.forward[1:]]
        steps += [(dst, k, u) for k, u in tr.backward]
        self.plan.extend(steps)
        self.u_target = u_d
        self.transitions.append(
            {
                "frame": self.frame,
                "time_s": self.frame / self.fps,
                "from": s.node,
                "to": dst,
                "switch_after_frames": len(tr.forward) - 1,
                "latency_frames": tr.latency,
                "shape_cost": tr.shape,
                "cost": tr.cost,
                "query_ms": 1000 * tr.seconds,
            }
        )

    def _pose(self) -> np.ndarray:
        s = self.state
        p = self.graph.spaces[s.node].pose(s.k, s.u)
        if self.fade is not None:
            f = self.fade
            a = 1.0 - f.left / (CROSSFADE + 1)
            p = ((1 - a) * self.graph.spaces[f.node].pose(f.k, f.u) + a * p).astype(np.float32)
        return place(p, s.x, s.z, s.heading)


def run_script(controller: Controller, commands: Sequence[Mapping | Scheduled], seconds: float, progress=None) -> dict:
    """Drive ``controller`` offline at its frame rate.

    Parameters
    ----------
    controller : Controller
        Fresh or running; it is advanced in place.
    commands : list of dict or Scheduled
        Each applied at its ``t`` (seconds, default 0): script entries as JSON objects
        (:meth:`Controller.command`'s, decoded here, what they get wrong becoming messages), or
        decoded already (``commands.schedule``).
    seconds : float
        Length of the run; F = ``round(seconds * controller.fps)`` frames.
    progress : callable, optional
        ``progress(done, total)`` per frame.

    Returns
    -------
    dict
        ``vertices`` ``(F, V, 3) float32`` (world space, metres), ``status`` (per frame, a
        :class:`Status`) and ``requested`` (per frame: ``speed``, ``direction``, ``jump``).
    """
    n = int(round(seconds * controller.fps))
    dt = 1.0 / controller.fps
    entries = [c if isinstance(c, Scheduled) else schedule(c, controller.commands, strict=False) for c in commands]
    entries.sort(key=lambda e: e.t)
    i = 0
    verts, status, requested = [], [], []
    for f in range(n):
        t = f * dt
        while i < len(entries) and entries[i].t <= t + 1e-9:
            for c in entries[i].commands:
                controller.command(c)
            i += 1
        mesh, st = controller.tick(dt) if f else (controller._last, controller.status())
        verts.append(mesh)
        status.append(st)
        requested.append(
            {
                "speed": 0.0 if controller.stopped else controller.speed,
                "direction": controller.direction,
                "jump": controller.jump.to_json() if controller.jump else None,
            }
        )
        if progress is not None:
            progress(f + 1, n)
    return {"vertices": np.stack(verts), "status": status, "requested": requested}
