"""Memory budgets: estimate a computation's peak before allocating it, refuse what cannot fit.

A command that would outgrow the machine is refused at once, in one line with the figure
and the option that lowers it, instead of swapping for minutes and being killed.
``SURFANIM_MEMORY_LIMIT`` (bytes, or with a ``K``/``M``/``G`` suffix) caps the budget below
what the machine has, for shared machines and for tests.
"""

from __future__ import annotations

import os
from pathlib import Path

from surfanim.errors import MemoryLimitError

__all__ = ["available_memory", "check_disk", "check_memory", "format_bytes"]

#: The share of the available memory one computation may plan to use: the rest is headroom
#: for the estimate's slack, the interpreter and the rest of the machine.
BUDGET_SHARE = 0.8

_SUFFIX = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def _limit_from_env() -> int | None:
    text = os.environ.get("SURFANIM_MEMORY_LIMIT", "").strip().upper().removesuffix("B").removesuffix("I")
    if not text:
        return None
    unit = text[-1] if text[-1] in _SUFFIX and not text[-1].isdigit() else ""
    try:
        return int(float(text[: len(text) - len(unit)]) * _SUFFIX[unit])
    except ValueError:
        raise MemoryLimitError(f"SURFANIM_MEMORY_LIMIT={os.environ['SURFANIM_MEMORY_LIMIT']!r}: not a size") from None


def _cgroup_room() -> int | None:
    """What the cgroup (container) still lets this process have, if it sets a limit."""
    base = Path("/sys/fs/cgroup")
    try:
        limit = (base / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(0, int(limit) - int((base / "memory.current").read_text()))
    except (OSError, ValueError):
        return None


def available_memory() -> int:
    """Bytes this process may still allocate without swapping.

    Returns
    -------
    int
        The least of the kernel's ``MemAvailable``, the cgroup's remaining room and
        ``SURFANIM_MEMORY_LIMIT``; where none can be read, the free physical pages.
    """
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    room = _cgroup_room()
    if room is not None:
        found.append(room)
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            found.append(1 << 62)  # unknown: only the explicit limit applies
    limit = _limit_from_env()
    if limit is not None:
        found.append(limit)
    return min(found)


def format_bytes(n: float) -> str:
    """``n`` bytes in the largest unit that keeps it at least 1 (``"12.3 GB"``)."""
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if abs(n) < 1024 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TB"


def check_memory(need: float, what: str, lower: str) -> None:
    """Refuse a computation whose estimated peak does not fit in memory.

    Parameters
    ----------
    need : float
        The estimated peak, bytes.
    what : str
        What needs it, for the message (``"synthesizing 100000 frames of 10000 vertices"``).
    lower : str
        What the user can do about it (``"lower --frames"``).

    Raises
    ------
    MemoryLimitError
        When ``need`` exceeds ``BUDGET_SHARE`` of :func:`available_memory`.
    """
    have = available_memory()
    if need > BUDGET_SHARE * have:
        raise MemoryLimitError(
            f"{what} needs about {format_bytes(need)} of memory and {format_bytes(have)} is available: {lower}"
        )


def check_disk(need: float, folder: str | os.PathLike, what: str, lower: str) -> None:
    """Refuse writing an output that does not fit on the disk holding ``folder``.

    Parameters
    ----------
    need : float
        Bytes the output will take.
    folder : path
        Where it goes (the nearest existing parent is measured).
    what, lower : str
        As :func:`check_memory`.

    Raises
    ------
    MemoryLimitError
        When ``need`` exceeds the free space there.
    """
    import shutil

    here = Path(folder).resolve()
    while not here.exists() and here != here.parent:
        here = here.parent
    free = shutil.disk_usage(here).free
    if need > free:
        raise MemoryLimitError(
            f"{what} needs about {format_bytes(need)} of disk in {here} and {format_bytes(free)} is free: {lower}"
        )
