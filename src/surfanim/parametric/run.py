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
from pathlib import Path
from typing import Any

import numpy as np

from surfanim.data.records import FrameSource
from surfanim.errors import InputError
from surfanim.files import check_name, check_output
from surfanim.outputs import result_folder

#: The keys of a script object.
SCRIPT_KEYS = ("seconds", "commands")
#: The keys of a jump command's value.
JUMP_KEYS = ("length", "height")


def check_commands(commands: list[dict], names, where: str = "script") -> None:
    """Refuse a command key the graph does not take, before anything is built or written.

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

    Raises
    ------
    InputError
        A command with a key that is neither ``t`` nor one of ``names``, or a ``jump`` value
        with a key other than ``JUMP_KEYS``; naming the command and the key.
    """
    known = tuple(dict.fromkeys(("t", *names)))
    for i, c in enumerate(commands):
        unknown = [k for k in c if k not in known]
        if unknown:
            raise InputError(f"{where}: command {i}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
        jump = c.get("jump")
        odd = [k for k in jump if k not in JUMP_KEYS] if isinstance(jump, dict) else []
        if odd:
            raise InputError(f"{where}: command {i}: jump: unknown key {odd[0]!r} (known: {', '.join(JUMP_KEYS)})")
        for key, value in c.items():  # the types, strictly: a script is checked before it runs
            if key == "stop":
                ok, want = isinstance(value, bool), "true or false"
            elif key == "space":
                ok, want = isinstance(value, str), "a space's name"
            elif key == "jump":
                ok = isinstance(value, dict) and bool(value) and all(map(is_number, value.values()))
                want = 'an object such as {"length": 0.8}'
            else:  # t, speed, direction and the spaces' own parameters
                ok, want = is_number(value), "a number"
            if not ok:
                raise InputError(f"{where}: command {i}: {key} must be {want}, got {json.dumps(value)}")


def is_number(value) -> bool:
    """Whether a JSON value is a finite number (``true`` and ``"10"`` are not).

    Parameters
    ----------
    value : any

    Returns
    -------
    bool
    """
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))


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
    commands: list[dict], status: list[dict], achieved: dict, graph, fps: float, settle_s: float = 1.0
) -> list[dict]:
    """How close the run came to each parameter command, over the second before the next one.

    Speed and direction are measured on the output meshes (:func:`achieved_parameters`'s
    ``ground`` and ``heading``, from the window's first frame to its last); any
    other parameter is read off the space played (its map at the weight played: what the
    controller did, as a label has no measurement).

    Parameters
    ----------
    commands : list of dict
        The script's commands, with their ``t`` (seconds).
    status : list of dict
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
    times = sorted(float(c.get("t", 0.0)) for c in commands)
    n = len(status)
    out = []
    for c in sorted(commands, key=lambda c: float(c.get("t", 0.0))):
        t = float(c.get("t", 0.0))
        later = [x for x in times if x > t + 1e-9]
        end = min(later[0] if later else n / fps, n / fps)
        lo, hi = int(round(max(t, end - settle_s) * fps)), int(round(end * fps))
        if hi <= lo:
            continue
        for key, value in c.items():
            if key in ("t", "space", "stop", "jump") or not isinstance(value, (int, float)):
                continue
            if key in ("speed", "direction"):
                # From the window's first frame to its last, both played under this command (a
                # centred window's mean would take in half a window of the next one).
                if hi - 1 <= lo:
                    continue
                span = (hi - 1 - lo) / fps
                if key == "speed":
                    got = float(np.linalg.norm(achieved["ground"][hi - 1] - achieved["ground"][lo])) / span
                else:
                    got = float(achieved["heading"][hi - 1] - achieved["heading"][lo]) / span
            else:
                vals = []
                for st in status[lo:hi]:
                    sp = graph.spaces[st["node"]]
                    if sp.spec.parameter == key and sp.map is not None:
                        vals.append(float(np.interp(st["u"], sp.map.u, sp.map.p)))
                if not vals:
                    continue
                got = float(np.mean(vals))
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


def frame_sources(graph, status: list[dict]) -> list[list[FrameSource]]:
    """Per frame of a controller run, the source frames it shows (what 4D Video Textures
    colour it from).

    Parameters
    ----------
    graph : ParametricGraph
        The graph the run was made on.
    status : list of dict
        ``run_script``'s per-frame status: the space (``node``), its fractional sample ``k``
        (of the space's time-warped timeline) and its weight ``u``.

    Returns
    -------
    list of list of FrameSource
        One list per frame: every source of the frame's space with non-zero weight, at its
        fractional frame (in the source sequence) at sample ``k``, the weights summing to 1.
    """
    out = []
    for st in status:
        sp = graph.spaces[st["node"]]
        out.append(
            [
                FrameSource(n, float(f), float(w))
                for n, f, w in zip(sp.spec.sources, sp.frames_at(st["k"]), sp.weights(st["u"]), strict=False)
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
    from surfanim.data.sequence import MeshSequence
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.parametric.controller import Controller, run_script

    if bar is None:
        from surfanim.progress import bar
    out = Path(out)
    check_output(out, replace)
    check_name(name)
    script = check_script(script, where)
    from surfanim.io.export import check_output_memory

    entries = store.entries
    check_output_memory(  # before the graph is built: the run's length is known from the script
        int(np.ceil(script["seconds"] * max((e.fps for e in entries), default=25.0))) + 1,
        max((e.vertices for e in entries), default=0),
        'shorten the script ("seconds")',
    )
    timings = {}
    t = time.perf_counter()
    sequences = {n: store.load_sequence(n) for n in store.sequence_names}
    if layout is None:
        from surfanim.studio.layout import default_layout

        layout = default_layout(sequences)
    from surfanim.parametric.build import space_specs
    from surfanim.parametric.controller import COMMANDS

    # Before the spaces are built (and cached in the store): the graph's commands are the
    # fixed ones and its spaces' parameters, as Controller.commands.
    check_commands(script["commands"], [*COMMANDS, *(n for spec in space_specs(layout) for n in spec.names)], where)
    graph, roles = build_parametric_graph(sequences, layout, bar=bar, log=log, store=store)
    timings["build"] = time.perf_counter() - t
    fps = float(next(iter(graph.spaces.values())).fps)
    controller = Controller(graph, roles, fps=fps, transition_options=dict(transition_options or {}))
    t = time.perf_counter()
    with bar(None, "controller", unit="frame") as step:
        run = run_script(controller, script["commands"], script["seconds"], progress=step)
    timings["controller"] = time.perf_counter() - t
    faces = sequences[graph.spaces[roles.idle].spec.sources[0]].faces
    first = sequences[graph.spaces[roles.idle].spec.sources[0]]
    seq = MeshSequence(
        name,
        run["vertices"],
        faces,
        fps=fps,
        uv=first.uv,
        uv_faces=first.uv_faces,
        texture=first.texture,
        colors=first.colors,  # the character's vertex colours (a rigged GLB's), shared by every space
        metadata={"source": "surfanim play", "script": script},
    )
    achieved = achieved_parameters(run["vertices"], fps)
    captures = per_frame = None
    if four_dvt:
        from surfanim.appearance.texture import captures_for, frames_needed
        from surfanim.studio.capture import is_studio, studio_capture

        per_frame = frame_sources(graph, run["status"])
        captures = captures_for(
            store,
            frames_needed(per_frame),
            sequences,
            size=view_size,
            bar=bar,
            log=log,
            make_missing=studio_capture,
            makes=is_studio,
        )
    ticks = np.array([s["tick_ms"] for s in run["status"][1:]])
    report: dict[str, Any] = {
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
        "commands_reached": commands_reached(script["commands"], run["status"], achieved, graph, fps),
        "messages": controller.messages,
        "tick_ms": {
            "mean": float(ticks.mean()) if len(ticks) else 0.0,
            "max": float(ticks.max()) if len(ticks) else 0.0,
        },
        "timings": timings,
    }
    for m in controller.messages:
        log(f"note: t={m['time_s']:.2f} s: {m['message']}")
    with result_folder(out, log=log) as folder:
        folder.add_sequence(seq)
        folder.add_picture(
            "parameters.png", lambda path: plot_parameters(run["requested"], run["status"], achieved, fps, path)
        )
        if video:
            timings["render"] = folder.add_video(seq, width=width, height=height, bar=bar)
        if captures is not None:
            from surfanim.appearance.texture import write_4dvt

            assert per_frame is not None  # set with captures
            report["4dvt"] = write_4dvt(
                folder.path,
                run["vertices"],
                faces,
                per_frame,
                captures,
                sequences,
                size=view_size,
                fps=fps,
                headings=np.radians([s["heading_deg"] for s in run["status"]]),
                bar=bar,
                camera=camera,
            )
            timings["4dvt"] = report["4dvt"]["seconds"]
        report = finite_report(report)  # strict JSON: a value that cannot be measured is null, not NaN
        folder.add_report(report)
    return report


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
    status : list of dict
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
    nodes = [s["node"] for s in status]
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
