"""Building a 4D Parametric Motion Graph from a database: which spaces, which links.

A graph is described by a JSON file (``--spaces``; ``surfanim spaces DB`` writes a starting
one from the database; the JSON Schema ``spaces.schema.json`` ships beside this module)::

    {"spaces": {"stand": {"sources": ["stand"]},
                "locomotion": {"sources": ["walk_slow", "walk", "run"], "parameter": "speed"},
                "game_walk": {"sources": ["Walking", "Running"], "parameters": {"speed": [1.4, 3.2]}},
                "punch": {"sources": ["Punch"], "cyclic": false},
                "jump_length": {"sources": ["jump_short", "jump_long"], "parameter": "length", "cyclic": false}},
     "links": [["stand", "locomotion"], ["locomotion", "jump_length"], ["jump_length", "stand"]],
     "start": "stand",
     "roles": {"idle": "stand", "locomotion": "locomotion"}}

Sources of a space are listed in the order of their parameter. Every source must be in the
database. A parameter is measured on the blends' root (``speed``, ``direction``, ``length``,
``height``) or annotated per source in ``"parameters"`` (any name; see
``surfanim.parametric.space``). ``roles`` are optional: ``idle`` defaults to ``"start"``, else
the first space without a parameter, else the first space; ``locomotion``, ``turn``,
``jump_length`` and ``jump_height`` to the first space whose parameter is ``speed``,
``direction`` (both cyclic), ``length`` and ``height`` (clips). A space whose sources are a
grid (a list of rows) spans two measured parameters, ``"parameter": ["speed", "direction"]``
(``surfanim.parametric.space.GridMap``). Without a file the command line
takes the studio's layout (``surfanim.studio.layout.default_layout``: its spaces the database
has the motions of).
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from surfanim.errors import InputError
from surfanim.parametric.controller import Roles
from surfanim.parametric.graph import ParametricGraph
from surfanim.parametric.space import SpaceSpec, build_space


@cache
def layout_schema() -> dict:
    """The JSON Schema of a ``--spaces`` file (``spaces.schema.json``, shipped with the package)."""
    from importlib.resources import files

    return json.loads(files("surfanim.parametric").joinpath("spaces.schema.json").read_text())


def validate_layout(layout: Any, where: str = "spaces file") -> dict:
    """Check a layout against the JSON Schema and against itself (links and roles name spaces).

    Parameters
    ----------
    layout : any
        The parsed JSON.
    where : str
        What to name in the message (the file's path).

    Returns
    -------
    dict
        ``layout``, unchanged.

    Raises
    ------
    InputError
        One line naming the first offending key, e.g. ``spaces.walk.sources: [] should be
        non-empty``, or an unknown key and the known ones (``spaces.walk: unknown key
        'cyclc' (known: sources, parameter, ...)``).
    """
    import jsonschema
    from jsonschema.exceptions import best_match

    schema = layout_schema()
    if isinstance(layout, dict):  # the counts first: validating 20,000 spaces alone takes seconds
        for key in ("spaces", "links"):
            most = schema["properties"][key].get("maxProperties", schema["properties"][key].get("maxItems"))
            if isinstance(layout.get(key), (dict, list)) and len(layout[key]) > most:
                raise InputError(
                    f"{where}: {key}: {len(layout[key])} {key}, more than the {most} a spaces file may hold"
                )
    error = best_match(jsonschema.Draft202012Validator(schema).iter_errors(layout))
    if error is not None:
        key = ".".join(str(p) for p in error.absolute_path) or "(top level)"
        if error.validator == "additionalProperties" and error.validator_value is False:
            # A misspelt key ("cyclc") would otherwise read as the schema's wording of it.
            known = list(error.schema.get("properties", {}))
            extra = next(k for k in error.instance if k not in known)
            raise InputError(
                f"{where}: {key}: unknown key {extra!r} (known: {', '.join(known)}; see docs/parametric.md)"
            )
        raise InputError(f"{where}: {key}: {error.message} (see docs/parametric.md)")
    spaces = layout["spaces"]
    for i, link in enumerate(layout.get("links", [])):
        for end in link:
            if end not in spaces:
                raise InputError(f"{where}: links.{i}: no space {end!r} (spaces: {', '.join(spaces)})")
    named = {"start": layout.get("start")} | {f"roles.{k}": v for k, v in layout.get("roles", {}).items()}
    for key, value in named.items():
        if value is not None and value not in spaces:
            raise InputError(f"{where}: {key}: no space {value!r} (spaces: {', '.join(spaces)})")
    for name, d in spaces.items():
        given = d.get("parameters", {})
        if given and d.get("parameter") not in (None, *given):
            raise InputError(
                f"{where}: spaces.{name}.parameters: names {next(iter(given))!r}, the space's parameter is "
                f"{d['parameter']!r}"
            )
        for pname, values in given.items():
            if len(values) != len(d["sources"]):
                raise InputError(
                    f"{where}: spaces.{name}.parameters.{pname}: {len(values)} values for "
                    f"{len(d['sources'])} sources (one per source, in their order)"
                )
    return layout


def read_layout(path: str | Path) -> dict:
    """The layout of a ``--spaces`` JSON file (the module docstring's form), validated.

    Parameters
    ----------
    path : path
        The JSON file.

    Returns
    -------
    dict
        The parsed layout (:func:`validate_layout`).

    Raises
    ------
    InputError
        The file cannot be read or parsed, or does not follow the schema (one line naming the
        key).
    """
    from surfanim.jsonfile import read_json

    path = Path(path)
    return validate_layout(read_json(path, "spaces file"), str(path))


def space_specs(layout: dict) -> list[SpaceSpec]:
    """The :class:`SpaceSpec` of every space of a layout, in its order.

    Parameters
    ----------
    layout : dict
        As the module docstring (checked by :func:`validate_layout` when read from a file).

    Returns
    -------
    list of SpaceSpec

    Raises
    ------
    InputError
        A malformed space (naming it).
    """
    specs = []
    for name, d in layout["spaces"].items():
        if not isinstance(d, dict) or not isinstance(d.get("sources"), list):
            raise InputError(f'space {name!r}: expected {{"sources": [...], "parameter": ...}}')
        given = d.get("parameters") or {}
        parameter, values = d.get("parameter"), None
        if given:
            parameter, values = next(iter(given.items()))
        sources = d["sources"]
        if sources and all(isinstance(row, list) for row in sources):  # a grid: rows x columns
            if len({len(row) for row in sources}) != 1:
                raise InputError(f"space {name!r}: the rows of a grid of sources must have one length")
            axes = tuple(parameter) if isinstance(parameter, list) else None
            specs.append(
                SpaceSpec(
                    name,
                    [x for row in sources for x in row],
                    None,
                    bool(d.get("cyclic", True)),
                    forward=d.get("forward", "+z"),
                    axes=axes,  # SpaceSpec checks there are two
                    grid=(len(sources), len(sources[0])),
                )
            )
            continue
        if isinstance(parameter, list):
            raise InputError(f"space {name!r}: two parameters need a grid of sources (a list of rows)")
        specs.append(
            SpaceSpec(
                name,
                list(sources),
                parameter,
                bool(d.get("cyclic", True)),
                values=values,
                forward=d.get("forward", "+z"),
            )
        )
    return specs


def layout_roles(layout: dict, specs: list[SpaceSpec]) -> Roles:
    """The roles of a layout: those it names, the others found by parameter (module docstring).

    Parameters
    ----------
    layout : dict
        Its ``"roles"`` and ``"start"`` are read.
    specs : list of SpaceSpec
        The layout's spaces.

    Returns
    -------
    Roles
        ``idle`` always names a space; the others None where no space fits.
    """
    given = dict(layout.get("roles", {}))

    def first(parameter: str, cyclic: bool) -> str | None:
        return next((s.name for s in specs if parameter in s.names and s.cyclic == cyclic), None)

    idle = given.get("idle") or layout.get("start")
    if idle is None:
        idle = next((s.name for s in specs if s.parameter is None), specs[0].name)
    names = {s.name for s in specs}
    found = {
        "locomotion": first("speed", True),
        "turn": first("direction", True),
        "jump_length": first("length", False),
        "jump_height": first("height", False),
    }
    by_name = {s.name: s for s in specs}
    for role, (parameter, cyclic) in _ROLE_NEEDS.items():
        spec = by_name.get(given.get(role))  # type: ignore[arg-type]
        if spec is not None and (parameter not in spec.names or spec.cyclic != cyclic):
            kind = "a cyclic space" if cyclic else "a one-shot space (cyclic: false)"
            raise InputError(
                f"spaces file: roles.{role}: {spec.name!r} cannot steer it: {role} needs {kind} with a {parameter!r} "
                f"parameter ({spec.name!r} has {', '.join(map(repr, spec.names)) or 'no parameter'})"
            )
    roles = {k: given[k] if given.get(k) in names else found[k] for k in found}
    return Roles(idle=idle, **roles)


# What each steering role needs of its space: the parameter it sets, and whether it loops.
_ROLE_NEEDS = {
    "locomotion": ("speed", True),
    "turn": ("direction", True),
    "jump_length": ("length", False),
    "jump_height": ("height", False),
}


#: Bump when a space's arrays would come out differently (invalidates cached spaces).
SPACE_ALGORITHM = 4  # 4: annotated root parameters matched exactly after the time warp


def build_parametric_graph(
    sequences: dict, layout: dict, *, hybrid: int = 3, bar=None, log=None, store=None
) -> tuple[ParametricGraph, Roles]:
    """Spaces, links and roles from ``layout``.

    With ``store`` (the store the sequences come from) each space is cached in it as derived
    data, keyed by its definition and its sources' content hashes, so the next run starts in
    seconds.

    Parameters
    ----------
    sequences : dict of str to MeshSequence
        Holds every source of the layout (4D video, one connectivity).
    layout : dict
        ``{"spaces": ..., "links": ..., "roles": ...}`` as in the module docstring
        (``surfanim.studio.layout.default_layout`` makes the studio's for a database).
    hybrid : int
        Weights sampled per neighbouring pair (see :func:`build_space`).
    bar : callable, optional
        A progress-bar factory like :func:`surfanim.progress.bar` (the default).
    log : callable, optional
        ``log(message)`` for one line per space built.
    store : Store, optional
        Where spaces are cached.

    Returns
    -------
    graph : ParametricGraph
        The spaces and the links between spaces that were built.
    roles : Roles
        The layout's roles (:func:`layout_roles`).

    Raises
    ------
    InputError
        A malformed space, a source missing from ``sequences``, a start space that is not
        one, sources of different frame rates (``FrameRateMismatchError``), or anything
        :func:`build_space` refuses.
    StoreError
        With ``store``: it is locked by another writer, or a space was replaced while written.
    """
    specs = space_specs(layout)
    for spec in specs:
        missing = [s for s in spec.sources if s not in sequences]
        if missing:
            raise InputError(f"space {spec.name!r}: no sequence {missing[0]!r} in the database")
    from surfanim.data.timing import common_rate

    # The controller steps one clock: a 5 fps source among 25 fps ones would play 5x too fast.
    common_rate({n: sequences[n].fps for spec in specs for n in spec.sources}, "the layout's sources")
    if not specs:
        raise InputError('the layout has no spaces (see docs/parametric.md, or write one with "surfanim spaces DB")')
    roles = layout_roles(layout, specs)
    if roles.idle not in {s.name for s in specs}:
        raise InputError(f"the layout's start space {roles.idle!r} is not one of its spaces")
    first = sequences[specs[0].sources[0]]
    canonical = first.vertices[0]
    if bar is None:
        from surfanim.progress import bar
    spaces = {}
    for spec in specs:
        if log:
            log(f"space {spec.name}: {', '.join(spec.sources)}")

        def build(spec=spec):
            with bar(None, f"space {spec.name}", unit="sample") as step:
                return build_space(spec, sequences, canonical, first.faces, hybrid=hybrid, progress=step)

        spaces[spec.name] = build() if store is None else _stored_space(store, spec, specs[0], hybrid, build)
    # Repeated links count once (dict keeps their first order): the work stays linear in the file.
    links = list(
        dict.fromkeys(tuple(link) for link in layout.get("links", []) if link[0] in spaces and link[1] in spaces)
    )
    return ParametricGraph(spaces, links), roles


_CACHED = ("poses", "steps", "heights", "frames", "mids", "velocities", "source_frames")


def _stored_space(store, spec: SpaceSpec, first: SpaceSpec, hybrid: int, build):
    """The space from the store's ``parametric-NAME`` stage, built by ``build()`` and stored
    when it is not there (keyed by the spec, the canonical pose's source and the sources'
    content hashes)."""
    import numpy as np

    from surfanim.parametric.space import GridMap, ParameterMap, Space

    built = []

    def compute(g):
        space = build()
        built.append(space)
        g.attrs["fps"] = space.fps
        for k in _CACHED:
            g.create_array(k, data=getattr(space, k))
        if isinstance(space.map, GridMap):
            g.create_array("map_u1", data=space.map.u1)
            g.create_array("map_u2", data=space.map.u2)
            g.create_array("map_p", data=space.map.p)
        elif space.map is not None:
            g.create_array("map_u", data=space.map.u)
            g.create_array("map_p", data=space.map.p)

    params = {
        "sources": spec.sources,
        "parameter": spec.parameter,
        "cyclic": spec.cyclic,
        "values": spec.values,
        "forward": spec.forward,
        **({"grid": list(spec.grid), "axes": list(spec.axes or ())} if spec.grid else {}),
        "hybrid": hybrid,
        "canonical": first.sources[0],
    }
    inputs = [store.hash_of(n) for n in [first.sources[0], *spec.sources]]
    found = store.stage(f"parametric-{spec.name}", params, inputs, SPACE_ALGORITHM, compute).group
    if built:  # computed just now: no need to read it back
        return built[0]
    arrays = {k: np.asarray(found[k][...]) for k in _CACHED}
    space = Space(
        spec,
        float(found.attrs["fps"]),
        arrays["poses"],
        arrays["steps"],
        arrays["heights"],
        arrays["frames"],
        arrays["mids"],
        velocities=arrays["velocities"],
        source_frames=arrays["source_frames"],
    )
    if "map_u" in found:
        space.map = ParameterMap(np.asarray(found["map_u"][...]), np.asarray(found["map_p"][...]))
    elif "map_u1" in found:
        assert spec.axes is not None  # a grid's map
        u1, u2, p = (np.asarray(found[k][...]) for k in ("map_u1", "map_u2", "map_p"))
        space.map = GridMap(u1, u2, p, (spec.axes[0], spec.axes[1]))
    return space
