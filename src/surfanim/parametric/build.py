"""Building a 4D Parametric Motion Graph from a database: which spaces, which links.

A graph is described by a JSON file (``--spaces``)::

    {"spaces": {"stand": {"sources": ["stand"]},
                "locomotion": {"sources": ["walk_slow", "walk", "run"], "parameter": "speed"},
                "jump_length": {"sources": ["jump_short", "jump_long"], "parameter": "length", "cyclic": false}},
     "links": [["stand", "locomotion"], ["locomotion", "jump_length"], ["jump_length", "stand"]],
     "roles": {"idle": "stand", "locomotion": "locomotion", "jump_length": "jump_length"}}

Sources of a space are listed in the order of their parameter. Every source must be in the
database. ``roles`` must name the ``idle`` and ``locomotion`` spaces; ``turn``, ``jump_length``
and ``jump_height`` are optional (their commands are then ignored). Without a file the caller picks a layout; the command line takes the studio's
(``surfanim.studio.layout.default_layout``: its spaces the database has the motions of).
"""

from __future__ import annotations

from pathlib import Path

from surfanim.errors import InputError
from surfanim.parametric.controller import Roles
from surfanim.parametric.graph import ParametricGraph
from surfanim.parametric.space import SpaceSpec, build_space


def read_layout(path: str | Path) -> dict:
    """The layout of a ``--spaces`` JSON file (the module docstring's form).

    Parameters
    ----------
    path : path
        The JSON file.

    Returns
    -------
    dict
        The parsed layout; only its ``"spaces"`` object is checked here.

    Raises
    ------
    InputError
        The file cannot be read or parsed, or has no ``"spaces"`` object.
    """
    from surfanim.io.jsonfile import read_json

    path = Path(path)
    layout = read_json(path, "spaces file")
    if not isinstance(layout, dict) or not isinstance(layout.get("spaces"), dict):
        raise InputError(f'{path}: expected an object with "spaces" (see docs/parametric.md)')
    return layout


#: Bump when a space's arrays would come out differently (invalidates cached spaces).
SPACE_ALGORITHM = 2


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
        The layout's roles; optional roles naming no space become None.

    Raises
    ------
    InputError
        A malformed space, a source missing from ``sequences``, no ``idle`` or
        ``locomotion`` role naming a space, or anything :func:`build_space` refuses.
    StoreError
        With ``store``: it is locked by another writer, or a space was replaced while written.
    """
    specs = []
    for name, d in layout["spaces"].items():
        if not isinstance(d, dict) or not isinstance(d.get("sources"), list):
            raise InputError(f'space {name!r}: expected {{"sources": [...], "parameter": ...}}')
        sources = list(d["sources"])
        missing = [s for s in sources if s not in sequences]
        if missing:
            raise InputError(f"space {name!r}: no sequence {missing[0]!r} in the database")
        specs.append(SpaceSpec(name, sources, d.get("parameter"), bool(d.get("cyclic", True))))
    given = layout.get("roles", {})
    built = {s.name for s in specs}
    for role in ("idle", "locomotion"):
        if given.get(role) not in built:
            named = f"{given[role]!r} is not one of" if role in given else "the layout's roles name none of"
            raise InputError(
                f"the graph needs {'an' if role == 'idle' else 'a'} {role} space ({named}: {', '.join(sorted(built)) or 'none'}); "
                'give --spaces with "roles" (docs/parametric.md)'
            )
    roles = Roles(**{k: v for k, v in given.items() if k in Roles.__dataclass_fields__})
    for role in ("turn", "jump_length", "jump_height"):
        if getattr(roles, role) not in built:
            setattr(roles, role, None)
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
    links = [tuple(link) for link in layout.get("links", []) if link[0] in spaces and link[1] in spaces]
    return ParametricGraph(spaces, links), roles


_CACHED = ("poses", "steps", "heights", "frames", "mids", "velocities", "source_frames")


def _stored_space(store, spec: SpaceSpec, first: SpaceSpec, hybrid: int, build):
    """The space from the store's ``parametric-NAME`` stage, built by ``build()`` and stored
    when it is not there (keyed by the spec, the canonical pose's source and the sources'
    content hashes)."""
    import numpy as np

    from surfanim.parametric.space import ParameterMap, Space

    built = []

    def compute(g):
        space = build()
        built.append(space)
        g.attrs["fps"] = space.fps
        for k in _CACHED:
            g.create_array(k, data=getattr(space, k))
        if space.map is not None:
            g.create_array("map_u", data=space.map.u)
            g.create_array("map_p", data=space.map.p)

    params = {
        "sources": spec.sources,
        "parameter": spec.parameter,
        "cyclic": spec.cyclic,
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
    return space
