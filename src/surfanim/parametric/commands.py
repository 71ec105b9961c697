"""The controller's commands as records, decoded once where they come in.

A command reaches the controller as one of the frozen records below, never as a dict: the
script file and ``Controller.command``'s dict door decode their JSON objects here
(:func:`decode_command`), and the browser viewer builds the records from its widgets' values
(viser has checked their types). One JSON object may hold several commands (``{"speed": 1.3,
"direction": 25}``); it decodes to them in its key order, so the controller's messages come in
the order the keys were given.

Two readings of one object, one decoder:

- ``strict=True`` (a script file, checked whole before anything is built): a key the graph
  does not take, or a value of the wrong JSON type, raises ``InputError`` naming the command
  and the key.
- ``strict=False`` (a live command, where the character carries on): the same problems become
  :class:`Ignored` records, whose message the controller reports, and numbers are read as
  ``float()`` reads them.

What only the graph can judge (a space that does not exist, a parameter outside its range, a
jump the graph has no space for) is the controller's to say, in both readings.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from surfanim.errors import InputError

#: The keys of a jump command's value.
JUMP_KEYS = ("length", "height")


@dataclass(frozen=True)
class Speed:
    """Walk or run at ``value`` m/s (0 stops); steers the locomotion space."""

    value: float

    def to_json(self) -> dict:
        """``{"speed": value}``, the JSON object :func:`decode_command` reads back."""
        return {"speed": self.value}


@dataclass(frozen=True)
class Direction:
    """Turn at ``value`` deg/s (positive to the left); steers the turn space."""

    value: float

    def to_json(self) -> dict:
        """``{"direction": value}``."""
        return {"direction": self.value}


@dataclass(frozen=True)
class Jump:
    """Jump once, by its ``length`` or its ``height`` (metres): exactly one of the two.

    Raises
    ------
    ValueError
        Both or neither given (a JSON object that does is decoded to :class:`Ignored`).
    """

    length: float | None = None
    height: float | None = None

    def __post_init__(self):
        if (self.length is None) == (self.height is None):
            raise ValueError(f"Jump takes exactly one of length and height, got {self!r}")

    @property
    def kind(self) -> str:
        """``"length"`` or ``"height"``: the one given."""
        return "length" if self.length is not None else "height"

    @property
    def value(self) -> float:
        """The one given, metres."""
        value = self.length if self.length is not None else self.height
        assert value is not None  # __post_init__
        return value

    def to_json(self) -> dict:
        """``{"jump": {"length": m}}`` or ``{"jump": {"height": m}}``."""
        return {"jump": {self.kind: self.value}}


@dataclass(frozen=True)
class Stop:
    """Stop: speed and direction to 0, the character back to its idle space."""

    def to_json(self) -> dict:
        """``{"stop": true}``."""
        return {"stop": True}


@dataclass(frozen=True)
class EnterSpace:
    """Go to space ``space``, with ``parameters`` (name -> value) for its weight; a cyclic
    space plays until another command, a clip once."""

    space: str
    parameters: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        # Read-only, as the record is: a caller's dict changed later does not change it.
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))

    def __repr__(self) -> str:
        return f"EnterSpace(space={self.space!r}, parameters={dict(self.parameters)!r})"

    def to_json(self) -> dict:
        """``{"space": NAME, PARAMETER: value, ...}``."""
        return {"space": self.space, **self.parameters}


@dataclass(frozen=True)
class SetParameter:
    """Set the parameter ``name`` of the space that has it (the current one first) to
    ``value``, going there."""

    name: str
    value: float

    def to_json(self) -> dict:
        """``{NAME: value}``."""
        return {self.name: self.value}


@dataclass(frozen=True)
class Ignored:
    """A command refused as it was decoded; the controller reports ``message``, in its turn."""

    message: str


#: Any of the records the controller obeys.
Command = Speed | Direction | Jump | Stop | EnterSpace | SetParameter | Ignored


@dataclass(frozen=True)
class Scheduled:
    """The commands of one script entry and the time they apply at.

    Attributes
    ----------
    t : float
        Seconds from the start of the run.
    commands : tuple of Command
        In the entry's key order.
    """

    t: float
    commands: tuple[Command, ...]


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


def decode_command(
    mapping, names: Iterable[str], where: str = "command", *, strict: bool = True
) -> tuple[Command, ...]:
    """The commands of one JSON object, checked (see the module docstring for the two readings).

    Parameters
    ----------
    mapping : dict
        ``{"speed": m/s}``, ``{"direction": deg/s}``, ``{"jump": {"length": m}}`` or
        ``{"jump": {"height": m}}``, ``{"stop": true}``, ``{"space": NAME, PARAMETER: value,
        ...}``, ``{PARAMETER: value}``, several at once; a ``"t"`` key (seconds) is not a
        command and is left out. Anything else where ``strict`` is False.
    names : iterable of str
        The command names the graph takes (``Controller.commands``: ``COMMANDS`` and every
        space's parameter).
    where : str
        What the errors name (``"run.json: command 3"``).
    strict : bool
        Raise on an unknown key or a value of the wrong type; else decode it to
        :class:`Ignored`.

    Returns
    -------
    tuple of Command
        In the object's key order; a ``space`` key makes one :class:`EnterSpace` of the whole
        object.

    Raises
    ------
    InputError
        With ``strict``: a key that is neither ``t`` nor one of ``names``, a ``jump`` value
        with a key other than ``JUMP_KEYS``, ``stop`` not true or false, ``space`` not a
        string, ``jump`` not an object of numbers, any other value not a finite number; or
        ``mapping`` not an object.

    Examples
    --------
    >>> decode_command({"t": 2, "speed": 1.3, "direction": 25}, ["speed", "direction"])
    (Speed(value=1.3), Direction(value=25.0))
    >>> decode_command({"fly": 1}, ["speed"], strict=False)
    (Ignored(message="unknown command 'fly' (known: speed); ignored"),)
    """
    names = tuple(dict.fromkeys(names))
    if strict:
        check_strictly(mapping, names, where)
    if not isinstance(mapping, Mapping) or not mapping:
        return (Ignored(f'ignored command {mapping!r}: expected an object such as {{"speed": 1.2}}'),)
    if "space" in mapping:
        return (_enter_space(mapping),)
    out: list[Command] = []
    for key, value in mapping.items():
        if key == "t":
            continue
        if key not in names:
            out.append(Ignored(f"unknown command {key!r} (known: {', '.join(names)}); ignored"))
        elif key == "stop":
            out.append(Stop())  # whatever its value, as the controller always did
        elif key == "jump":
            out.append(_jump(value))
        else:
            v = _number(key, value)
            if isinstance(v, Ignored):
                out.append(v)
            elif key == "speed":
                out.append(Speed(v))
            elif key == "direction":
                out.append(Direction(v))
            else:
                out.append(SetParameter(key, v))
    return tuple(out)


def check_strictly(mapping, names: Iterable[str], where: str = "command") -> None:
    """:func:`decode_command`'s strict checks: the keys and the JSON types of their values.

    Parameters
    ----------
    mapping : any
        The JSON value of one command.
    names : iterable of str
        The command names the graph takes.
    where : str
        What the errors name.

    Raises
    ------
    InputError
        As :func:`decode_command` with ``strict``.
    """
    if not isinstance(mapping, Mapping):
        raise InputError(f"{where} is not an object: {mapping!r}")
    known = tuple(dict.fromkeys(("t", *names)))
    unknown = [k for k in mapping if k not in known]
    if unknown:
        raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
    jump = mapping.get("jump")
    odd = [k for k in jump if k not in JUMP_KEYS] if isinstance(jump, Mapping) else []
    if odd:
        raise InputError(f"{where}: jump: unknown key {odd[0]!r} (known: {', '.join(JUMP_KEYS)})")
    for key, value in mapping.items():
        if key == "stop":
            ok, want = isinstance(value, bool), "true or false"
        elif key == "space":
            ok, want = isinstance(value, str), "a space's name"
        elif key == "jump":
            ok = isinstance(value, Mapping) and bool(value) and all(map(is_number, value.values()))
            want = 'an object such as {"length": 0.8}'
        else:  # t, speed, direction and the spaces' own parameters
            ok, want = is_number(value), "a number"
        if not ok:
            raise InputError(f"{where}: {key} must be {want}, got {json.dumps(value)}")


def schedule(mapping, names: Iterable[str], where: str = "command", *, strict: bool = True) -> Scheduled:
    """One script entry, decoded (:func:`decode_command`) with its time ``t`` (default 0).

    Parameters
    ----------
    mapping, names, where, strict
        As :func:`decode_command`.

    Returns
    -------
    Scheduled
    """
    commands = decode_command(mapping, names, where, strict=strict)
    t = mapping.get("t", 0.0) if isinstance(mapping, Mapping) else 0.0
    return Scheduled(float(t), commands)


def _number(name: str, value) -> float | Ignored:
    """``value`` as ``float()`` reads it, or the message for one that is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v):
        return Ignored(f"{name} {value!r} is not a number; ignored")
    return v


def _jump(value) -> Jump | Ignored:
    if not isinstance(value, Mapping) or len(set(JUMP_KEYS) & set(value)) != 1:
        return Ignored(f'jump {value!r}: give exactly one of {{"length": m}} or {{"height": m}}; ignored')
    kind = "length" if "length" in value else "height"
    v = _number(f"jump {kind}", value[kind])
    return v if isinstance(v, Ignored) else Jump(**{kind: v})


def _enter_space(mapping: Mapping) -> EnterSpace | Ignored:
    """``{"space": NAME, ...}``: every other key (but ``t``) is a parameter of that space."""
    name = mapping["space"]
    if not isinstance(name, str):
        return Ignored(f"space {name!r} is not a space's name; ignored")
    parameters = {}
    for key, value in mapping.items():
        if key in ("t", "space"):
            continue
        v = _number(key, value)
        if isinstance(v, Ignored):
            return v
        parameters[key] = v
    return EnterSpace(name, parameters)


__all__ = [
    "JUMP_KEYS",
    "Command",
    "Direction",
    "EnterSpace",
    "Ignored",
    "Jump",
    "Scheduled",
    "SetParameter",
    "Speed",
    "Stop",
    "check_strictly",
    "decode_command",
    "is_number",
    "schedule",
]
