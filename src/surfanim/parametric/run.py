"""``surfanim play DB --script S -o OUT``: a scripted interactive run, stored and rendered.

A script is JSON: ``{"seconds": 16, "commands": [{"t": 1.0, "speed": 1.3}, {"t": 7, "direction": 25},
{"t": 11, "jump": {"length": 0.8}}, {"t": 14, "stop": true}]}`` (or just the list of commands,
then ``seconds`` is 3 s past the last command). The output folder (assembled beside ``OUT`` and
renamed into place, like ``synthesize``) holds ``store/`` with the sequence, ``NAME.glb``,
``animation.mp4``, ``parameters.png`` (requested and achieved speed, direction, height over
time) and ``report.json`` (transitions with their costs and query times, messages).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from surfanim.data.records import FrameSource
from surfanim.errors import InputError
from surfanim.files import check_name, check_output
from surfanim.outputs import result_folder
from surfanim.parametric.commands import (
    JUMP_KEYS,  # noqa: F401 - where readers of the script format found it
    Direction,
    EnterSpace,
    Scheduled,
    SetParameter,
    Speed,
    is_number,
    schedule,
)

if TYPE_CHECKING:
    from surfanim.parametric.controller import Status

#: The keys of a script object.
SCRIPT_KEYS = ("seconds", "commands")


def check_commands(commands: list[dict], names, where: str = "script") -> list[Scheduled]:
    """The script's commands decoded, refusing a key the graph does not take or a value of
    the wrong type, before anything is built or written.

    The controller itself ignores such a key with a message (a live viewer carries on); a
    script is checked whole first, so a misspelt command is a one-line error, not a run that
    silently does something else.

    Parameters
    ----------
    commands : list of dict
        The script's commands (:func:`check_script`).
    names : iterable of str
        The command names the graph takes (``Controller.commands``: the fixed ones and every
        space's parameter).
    where : str
        What to name in the message (the script's path).

    Returns
    -------
    list of Scheduled
        Per command, in the script's order, its time and records
        (``commands.decode_command`` with ``strict``).

    Raises
    ------
    InputError
        A command with a key that is neither ``t`` nor one of ``names``, a ``jump`` value
        with a key other than ``JUMP_KEYS``, or a value of the wrong type; naming the command
        and the key.
    """
    names = tuple(names)
    return [schedule(c, names, f"{where}: command {i}") for i, c in enumerate(commands)]


def read_script(path: str | Path) -> dict:
    """The checked script of a JSON file (:func:`check_script`).

    Parameters
    ----------
    path : path
        The JSON file: a script object or a list of commands.

    Returns
    -------
    dict
        ``{"seconds": float, "commands": list}``.

    Raises
    ------
    InputError
        The file cannot be read or parsed, or the script is malformed.
    """
    from surfanim.jsonfile import read_json

    return check_script(read_json(path, "script"), str(path))


def check_script(script, where: str = "script") -> dict:
    """A script in its full form, checked: commands are objects with times, seconds in range.

    Parameters
    ----------
    script : dict or list
        ``{"seconds": s, "commands": [...]}``, or just the list of commands (``seconds`` is
        then 3 s past the last command's ``t``).
    where : str
        What to name in error messages (the file's path).

    Returns
    -------
    dict
        ``{"seconds": float, "commands": list}``; the commands themselves are not copied.

    Raises
    ------
    InputError
        No list of commands, a key other than ``SCRIPT_KEYS``, a command that is not an
        object or whose ``t`` is not a number of seconds >= 0, or ``seconds`` outside
        (0, 3600].
    """
    if isinstance(script, list):
        script = {"commands": script}
    if not isinstance(script, dict) or not isinstance(script.get("commands"), list):
        raise InputError(f'{where}: expected {{"commands": [{{"t": seconds, ...}}, ...]}} or a list of commands')
    unknown = [k for k in script if k not in SCRIPT_KEYS]
    if unknown:  # a misspelt "seconds" would otherwise leave the default length, silently
        raise InputError(f"{where}: unknown key {unknown[0]!r} (a script has {' and '.join(SCRIPT_KEYS)})")
    for i, c in enumerate(script["commands"]):
        if not isinstance(c, dict):
            raise InputError(f"{where}: command {i} is not an object: {c!r}")
        t = c.get("t", 0.0)
        if not is_number(t):
            raise InputError(f"{where}: command {i} has a non-numeric time t={json.dumps(t)}")
        if t < 0:
            raise InputError(f"{where}: command {i} has time t={t!r}; times are seconds >= 0")
    last = max([float(c.get("t", 0.0)) for c in script["commands"]], default=0.0)
    if "seconds" not in script:
        seconds = last + 3.0
        if seconds > 3600:
            raise InputError(
                f"{where}: the last command is at t={last:g} s, and a script runs at most 3600 s (3 s past its last "
                "command unless seconds says otherwise)"
            )
    elif not is_number(script["seconds"]) or not 0 < script["seconds"] <= 3600:
        raise InputError(f"{where}: seconds must be a duration in (0, 3600], got {json.dumps(script['seconds'])}")
    else:
        seconds = float(script["seconds"])
    return {"seconds": seconds, "commands": script["commands"]}


def achieved_parameters(vertices: np.ndarray, fps: float, window_s: float = 1.0) -> dict:
    """Speed, direction and height per frame, measured on the output meshes themselves.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The run's meshes, metres, y up (one connectivity).
    fps : float
        Frames per second.
    window_s : float
        Length of the centred window speed and direction are measured over, seconds
        (shortened at the ends).

    Returns
    -------
    dict
        ``speed`` (F,) m/s of the vertex centroid on the ground, ``direction`` (F,) deg/s of
        the heading, ``height`` (F,) m of the centroid above its first frame's; ``ground``
        (F, 2) the centroid's x, z (m) and ``heading`` (F,) degrees, which they are measured on.
    """
    from surfanim.parametric.motion import headings

    cen = vertices.mean(1)
    heading = np.degrees(headings(vertices, vertices[0]))
    n = len(vertices)
    h = max(1, int(round(window_s * fps / 2)))
    lo, hi = np.clip(np.arange(n) - h, 0, n - 1), np.clip(np.arange(n) + h, 0, n - 1)
    span = np.maximum(hi - lo, 1) / fps
    speed = np.linalg.norm(cen[hi][:, [0, 2]] - cen[lo][:, [0, 2]], axis=1) / span
    direction = (heading[hi] - heading[lo]) / span
    return {
        "speed": speed,
        "direction": direction,
        "height": cen[:, 1] - cen[0, 1],
        "ground": cen[:, [0, 2]],
        "heading": heading,
    }


def commands_reached(
    commands: list[Scheduled], status: list[Status], achieved: dict, graph, fps: float, settle_s: float = 1.0
) -> list[dict]:
    """How close the run came to each parameter command, over the second before the next one.

    Speed and direction are measured on the output meshes (:func:`achieved_parameters`'s
    ``ground`` and ``heading``, from the window's first frame to its last); any
    other parameter is read off the space played (its map at the weight played: what the
    controller did, as a label has no measurement).

    Parameters
    ----------
    commands : list of Scheduled
        The script's commands with their times (:func:`check_commands`).
    status : list of Status
        ``run_script``'s per-frame status (``node``, ``u``).
    achieved : dict
        :func:`achieved_parameters` of the run.
    graph : ParametricGraph
        The graph the run was made on.
    fps : float
        Frames per second.
    settle_s : float
        The window before the next command (or the end) the figure is averaged over, seconds.

    Returns
    -------
    list of dict
        Per command with a value: ``t``, ``parameter``, ``value``, ``achieved``, ``error_pct``
        (relative to the value; absolute difference for a value of 0), ``window_s``.
    """
    times = sorted(e.t for e in commands)
    n = len(status)
    out = []
    for entry in sorted(commands, key=lambda e: e.t):
        t = entry.t
        later = [x for x in times if x > t + 1e-9]
        end = min(later[0] if later else n / fps, n / fps)
        lo, hi = int(round(max(t, end - settle_s) * fps)), int(round(end * fps))
        if hi <= lo:
            continue
        for key, value in parameter_values(entry.commands):
            got = _reached(key, status[lo:hi], achieved, graph, lo, hi, fps)
            if got is None:
                continue
            err = 100 * abs(got - value) / abs(value) if value else abs(got - value)
            out.append(
                {
                    "t": t,
                    "parameter": key,
                    "value": float(value),
                    "achieved": got,
                    "error_pct": err,
                    "window_s": (hi - lo) / fps,
                }
            )
    return out


def parameter_values(commands) -> list[tuple[str, float]]:
    """The (parameter, value) pairs a script entry's commands ask for, in their order: speed,
    direction, a space's own parameter (a jump and a stop have none).

    Parameters
    ----------
    commands : iterable of Command

    Returns
    -------
    list of (str, float)
    """
    out: list[tuple[str, float]] = []
    for c in commands:
        if isinstance(c, Speed):
            out.append(("speed", c.value))
        elif isinstance(c, Direction):
            out.append(("direction", c.value))
        elif isinstance(c, SetParameter):
            out.append((c.name, c.value))
        elif isinstance(c, EnterSpace):
            out.extend(c.parameters.items())
    return out


def _reached(key: str, window: list[Status], achieved: dict, graph, lo: int, hi: int, fps: float) -> float | None:
    """The value of parameter ``key`` reached over frames ``lo:hi`` (their ``window`` of
    status), or None where it cannot be told."""
    if key in ("speed", "direction"):
        # From the window's first frame to its last, both played under this command (a
        # centred window's mean would take in half a window of the next one).
        if hi - 1 <= lo:
            return None
        span = (hi - 1 - lo) / fps
        if key == "speed":
            return float(np.linalg.norm(achieved["ground"][hi - 1] - achieved["ground"][lo])) / span
        return float(achieved["heading"][hi - 1] - achieved["heading"][lo]) / span
    vals = []
    for st in window:
        sp = graph.spaces[st.node]
        if sp.spec.parameter == key and sp.map is not None:
            vals.append(float(np.interp(st.u, sp.map.u, sp.map.p)))
    return float(np.mean(vals)) if vals else None


def frame_sources(graph, status: list[Status]) -> list[list[FrameSource]]:
    """Per frame of a controller run, the source frames it shows (what 4D Video Textures
    colour it from).

    Parameters
    ----------
    graph : ParametricGraph
        The graph the run was made on.
    status : list of Status
        ``run_script``'s per-frame status: the space (``node``), its fractional sample ``k``
        (of the space's time-warped timeline) and the weights of its sources.

    Returns
    -------
    list of list of FrameSource
        One list per frame: every source of the frame's space with non-zero weight, at its
        fractional frame (in the source sequence) at sample ``k``, the weights summing to 1.
    """
    out = []
    for st in status:
        sp = graph.spaces[st.node]
        out.append(
            [
                FrameSource(n, float(f), float(w))
                for n, f, w in zip(st.sources, sp.frames_at(st.k), st.weights, strict=False)
                if w > 0
            ]
        )
    return out


def play_script(
    store,
    script: dict,
    out: str | Path,
    *,
    layout: dict | None = None,
    name: str = "play",
    video: bool = True,
    width: int = 640,
    height: int = 480,
    replace: bool = False,
    transition_options: dict | None = None,
    four_dvt: bool = False,
    view_size: int = 384,
    camera=None,
    bar=None,
    log=print,
    where: str = "script",
) -> dict:
    """Drive the character with a script and write the run as a result folder.

    Parameters
    ----------
    store : Store
        The database the parametric spaces are built from (and cached in).
    script : dict
        ``{"seconds": s, "commands": [{"t": seconds, ...}, ...]}`` (see :func:`check_script`).
    out : path
        The result folder: ``store/``, ``NAME.glb``, ``NAME.usdc``, ``animation.mp4``,
        ``parameters.png``, ``report.json`` (and ``animation_4dvt.mp4`` with ``four_dvt``).
    layout : dict, optional
        Spaces, links and roles; default the studio's layout for what the store holds.
    name : str
        The run's sequence name (a plain file name).
    video, width, height, replace
        As :func:`surfanim.synthesis.run.synthesize` (``animation.mp4`` and its size in
        pixels; overwrite a non-empty ``out``).
    transition_options : dict, optional
        ``l_max`` (frames), ``du`` (weight per frame), ``lam`` (latency weight).
    four_dvt : bool
        Also ``animation_4dvt.mp4``, the run in its sources' multi-view video (4D Video
        Textures; sequences without a capture get one).
    view_size, camera, bar, log
        As :func:`surfanim.synthesis.run.synthesize` (capture image size in pixels, the 4D
        Video Textures' viewpoint, a progress-bar factory, ``log(message)`` for notes).
    where : str
        What to name in messages about the script (its path).

    Returns
    -------
    dict
        The report (also written as ``report.json``).

    Raises
    ------
    InputError
        A bad script (an unknown key included: :func:`check_commands`), ``out`` not empty
        without ``replace``, ``name`` not a plain file name, a layout the database cannot
        fill.
    """
    if bar is None:
        from surfanim.progress import bar
    out = Path(out)
    script = _check_play(store, script, out, name, replace, where)
    played = _play(store, script, layout, transition_options, bar=bar, log=log, where=where)
    seq = _run_sequence(name, played, script)
    achieved = achieved_parameters(played.run["vertices"], played.fps)
    textures = _four_dvt_writer(store, played, view_size, camera, bar=bar, log=log) if four_dvt else None
    report = _play_report(script, played, achieved)
    for m in played.controller.messages:
        log(f"note: t={m['time_s']:.2f} s: {m['message']}")
    with result_folder(out, log=log) as folder:
        report = _write_play(
            folder, seq, played, achieved, report, textures, video=video, width=width, height=height, bar=bar
        )
    return report


@dataclass
class _Played:
    """A scripted run and what it was made with (:func:`_play`)."""

    sequences: dict
    graph: Any  # ParametricGraph
    roles: Any  # Roles
    controller: Any  # Controller, advanced through the script
    entries: list[Scheduled]
    run: dict  # run_script's
    timings: dict[str, float]

    @property
    def fps(self) -> float:
        return self.controller.fps

    @property
    def first(self):
        """The idle space's first source: the look (uv, texture, colours) the run is shown in."""
        return self.sequences[self.graph.spaces[self.roles.idle].spec.sources[0]]


def _play(
    store, script: dict, layout: dict | None, transition_options: dict | None, *, bar, log, where: str
) -> _Played:
    """Build the graph of ``layout`` (the studio's by default) and drive its controller with
    ``script``, its commands decoded (and refused whole if any is wrong) before the build."""
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.parametric.controller import Controller, run_script

    timings: dict[str, float] = {}
    t = time.perf_counter()
    sequences = {n: store.load_sequence(n) for n in store.sequence_names}
    if layout is None:
        from surfanim.studio.layout import default_layout

        layout = default_layout(sequences)
    # Before the spaces are built (and cached in the store): decoded once, here.
    entries = check_commands(script["commands"], layout_commands(layout), where)
    graph, roles = build_parametric_graph(sequences, layout, bar=bar, log=log, store=store)
    timings["build"] = time.perf_counter() - t
    fps = float(next(iter(graph.spaces.values())).fps)
    controller = Controller(graph, roles, fps=fps, transition_options=dict(transition_options or {}))
    t = time.perf_counter()
    with bar(None, "controller", unit="frame") as step:
        run = run_script(controller, entries, script["seconds"], progress=step)
    timings["controller"] = time.perf_counter() - t
    return _Played(sequences, graph, roles, controller, entries, run, timings)


def _four_dvt_writer(store, played: _Played, view_size: int, camera, *, bar, log) -> Callable[[Path], dict]:
    """The captures of the source frames the run shows (made now for studio sequences that
    have none), and the writer of its 4D Video Textures into a folder (``write_4dvt``)."""
    from surfanim.appearance.texture import captures_for, frames_needed, write_4dvt
    from surfanim.studio.capture import is_studio, studio_capture

    run = played.run
    per_frame = frame_sources(played.graph, run["status"])
    captures = captures_for(
        store,
        frames_needed(per_frame),
        played.sequences,
        size=view_size,
        bar=bar,
        log=log,
        make_missing=studio_capture,
        makes=is_studio,
    )
    headings = np.array([s.heading for s in run["status"]])
    return lambda path: write_4dvt(
        path,
        run["vertices"],
        played.first.faces,
        per_frame,
        captures,
        played.sequences,
        size=view_size,
        fps=played.fps,
        headings=headings,
        bar=bar,
        camera=camera,
    )


def _write_play(
    folder, seq, played: _Played, achieved: dict, report: dict, textures, *, video: bool, width: int, height: int, bar
) -> dict:
    """Into the result folder: the run's sequence, its parameters' plot, its video and 4D
    Video Textures (``textures(path)``, if any) and the report, made strict JSON. Returns the
    report written."""
    run, timings = played.run, played.timings
    folder.add_sequence(seq)
    folder.add_picture(
        "parameters.png", lambda path: plot_parameters(run["requested"], run["status"], achieved, played.fps, path)
    )
    if video:
        timings["render"] = folder.add_video(seq, width=width, height=height, bar=bar)
    if textures is not None:
        report["4dvt"] = textures(folder.path)
        timings["4dvt"] = report["4dvt"]["seconds"]
    report = finite_report(report)  # strict JSON: a value that cannot be measured is null, not NaN
    folder.add_report(report)
    return report


def _check_play(store, script, out: Path, name: str, replace: bool, where: str) -> dict:
    """:func:`play_script`'s checks before anything is read: the output, the name, the
    script, and the memory its run will take. Returns the checked script."""
    from surfanim.io.export import check_output_memory

    check_output(out, replace)
    check_name(name)
    script = check_script(script, where)
    entries = store.entries
    check_output_memory(  # before the graph is built: the run's length is known from the script
        int(np.ceil(script["seconds"] * max((e.fps for e in entries), default=25.0))) + 1,
        max((e.vertices for e in entries), default=0),
        'shorten the script ("seconds")',
    )
    return script


def layout_commands(layout: dict) -> list[str]:
    """The command names a layout's graph will take, known before its spaces are built: the
    fixed ones and its spaces' parameters, as ``Controller.commands``.

    Parameters
    ----------
    layout : dict
        Spaces, links and roles (``surfanim.parametric.build.read_layout``).

    Returns
    -------
    list of str
    """
    from surfanim.parametric.build import space_specs
    from surfanim.parametric.controller import COMMANDS

    return [*COMMANDS, *(n for spec in space_specs(layout) for n in spec.names)]


def _run_sequence(name: str, played: _Played, script: dict):
    """The run as a MeshSequence, in the look (uv, texture, colours) of its idle source."""
    from surfanim.data.sequence import MeshSequence

    first = played.first
    return MeshSequence(
        name,
        played.run["vertices"],
        first.faces,
        fps=played.fps,
        uv=first.uv,
        uv_faces=first.uv_faces,
        texture=first.texture,
        colors=first.colors,  # the character's vertex colours (a rigged GLB's), shared by every space
        metadata={"source": "surfanim play", "script": script},
    )


def _play_report(script: dict, played: _Played, achieved: dict) -> dict:
    """:func:`play_script`'s report (before its 4D Video Textures); the timings are kept by
    reference, so what is timed later still lands in it."""
    graph, controller, run, fps = played.graph, played.controller, played.run, played.fps
    ticks = np.array([s.tick_ms for s in run["status"][1:]])
    return {
        "script": script,
        "frames": len(run["vertices"]),
        "fps": fps,
        "spaces": {
            n: {
                "sources": sp.spec.sources,
                "parameter": sp.spec.parameter,
                "range": sp.map.range if sp.map else None,
                "samples": sp.samples,
            }
            for n, sp in graph.spaces.items()
        },
        "links": sorted({tuple(sorted(k)) for k in graph.links}),
        "transition_options": controller.transition_options,
        "transitions": controller.transitions,
        "commands_reached": commands_reached(played.entries, run["status"], achieved, graph, fps),
        "messages": controller.messages,
        "tick_ms": {
            "mean": float(ticks.mean()) if len(ticks) else 0.0,
            "max": float(ticks.max()) if len(ticks) else 0.0,
        },
        "timings": played.timings,
    }


def finite_report(value):
    """A report with every non-finite number (NaN, infinity) replaced by None, so that it is
    strict JSON (``json.dumps(..., allow_nan=False)`` writes it; other languages read it).

    Parameters
    ----------
    value : any
        Dicts, lists, tuples, numbers (numpy scalars included) and anything else, nested.

    Returns
    -------
    any
        The same structure (new dicts and lists; tuples become lists, as JSON has them).
    """
    if isinstance(value, dict):
        return {k: finite_report(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_report(v) for v in value]
    if isinstance(value, (float, np.floating)) and not np.isfinite(value):
        return None
    return value


def plot_parameters(requested: list, status: list, achieved: dict, fps: float, out: Path) -> None:
    """Requested against achieved speed, direction and centroid height, with the active space.

    Parameters
    ----------
    requested : list of dict
        Per frame, ``run_script``'s ``requested`` (``speed``, ``direction``, ``jump``).
    status : list of Status
        Per frame, ``run_script``'s ``status`` (its ``node`` shades the active space).
    achieved : dict
        As :func:`achieved_parameters` returns it.
    fps : float
        Frames per second.
    out : Path
        The PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(status)) / fps
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    ax[0].plot(t, [r["speed"] for r in requested], "k--", label="requested")
    ax[0].plot(t, achieved["speed"], "C0", label="achieved (root, 1 s window)")
    ax[0].set_ylabel("speed (m/s)")
    ax[1].plot(t, [r["direction"] for r in requested], "k--")
    ax[1].plot(t, achieved["direction"], "C1")
    ax[1].set_ylabel("direction (deg/s)")
    jump = [r["jump"] for r in requested]
    ax[2].plot(t, achieved["height"], "C2", label="centroid height above start")
    for i, j in enumerate(jump):
        if j is not None and (i == 0 or jump[i - 1] != j):
            ax[2].axvline(t[i], color="k", ls=":")
            ax[2].text(
                t[i],
                0.02,
                f" {j['space']} " + ", ".join(f"{k} {v:.2f}" for k, v in j.items() if k not in ("space", "u")),
                fontsize=8,
            )
    ax[2].set_ylabel("height (m)")
    ax[2].set_xlabel("time (s)")
    # Shade the active space.
    nodes = [s.node for s in status]
    names = list(dict.fromkeys(nodes))
    for a in ax:
        start = 0
        for i in range(1, len(nodes) + 1):
            if i == len(nodes) or nodes[i] != nodes[start]:
                a.axvspan(t[start], t[min(i, len(t) - 1)], color=f"C{names.index(nodes[start]) % 10}", alpha=0.08, lw=0)
                start = i
    handles = [plt.Rectangle((0, 0), 1, 1, color=f"C{i % 10}", alpha=0.25) for i in range(len(names))]
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].legend(handles, names, loc="upper right", fontsize=8, title="space")
    fig.suptitle("Scripted run: requested vs achieved parameters")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
