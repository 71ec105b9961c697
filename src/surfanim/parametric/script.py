"""What a scripted run of the 4D Parametric Motion Graph is made of and measured by: the
script (read, checked, decoded into command records), the parameters a run achieved, which
commands it reached, its frames' sources for 4D Video Textures, and its plot. The run itself
(``surfanim play DB --script S -o OUT``) is :mod:`surfanim.app.play`.

A script is JSON: ``{"seconds": 16, "commands": [{"t": 1.0, "speed": 1.3}, {"t": 7, "direction": 25},
{"t": 11, "jump": {"length": 0.8}}, {"t": 14, "stop": true}]}`` (or just the list of commands,
then ``seconds`` is 3 s past the last command). The output folder (assembled beside ``OUT`` and
renamed into place, like ``synthesize``) holds ``store/`` with the sequence, ``NAME.glb``,
``animation.mp4``, ``parameters.png`` (requested and achieved speed, direction, height over
time) and ``report.json`` (transitions with their costs and query times, messages).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from surfanim.data.records import FrameSource
from surfanim.errors import InputError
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
