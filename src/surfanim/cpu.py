"""CPU shares: how many cores a parallel kernel may use now, so it does not fight other programs.

numba's ``parallel=True`` kernels split each loop over numba's worker threads and wait at its
end for the slowest one. When another CPU-bound program holds a core, a worker waits for the
scheduler for milliseconds, at every loop: the label search runs hundreds of short loops per
pass, and on this project's 2-core machine one competitor made it 5-15x slower with two
threads, not slower at all with one (``docs/benchmarks.md``, synthesis). So a kernel asks
``free_cores()`` just before it runs and takes that many threads (``numba_threads``), never
more than numba started. The choice changes the speed only: every kernel run this way gives
the same result with any number of threads.

``free_cores()`` counts the cores this process may use (its affinity, and a cgroup CPU quota)
less the runnable threads of other processes at this instant (Linux ``/proc/loadavg``'s
running count, less this process's own running threads). An instant, not the load average:
the one-minute average lags a competitor's start and end by a minute.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["free_cores", "numba_threads", "usable_cores"]


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity, capped by a cgroup v2 CPU quota."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        n = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            n = min(n, max(1, math.ceil(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, n)


def _own_running() -> int:
    """Threads of this process in state R (running or runnable), this one included."""
    n = 0
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return 1
    for tid in tasks:
        try:
            stat = Path(f"/proc/self/task/{tid}/stat").read_text()
        except OSError:  # the thread ended meanwhile
            continue
        # The state follows the command name, which is in parentheses and may hold spaces.
        if stat[stat.rfind(")") + 2 : stat.rfind(")") + 3] == "R":
            n += 1
    return max(1, n)


def free_cores() -> int:
    """Cores not taken by other processes' runnable threads at this instant, at least 1.

    Where ``/proc/loadavg`` cannot be read (not Linux), the one-minute load average stands in
    for the other processes' threads.
    """
    cores = usable_cores()
    try:
        running = int(Path("/proc/loadavg").read_text().split()[3].split("/")[0])
        others = running - _own_running()
    except (OSError, ValueError, IndexError):
        try:
            others = int(os.getloadavg()[0])
        except (OSError, AttributeError):
            others = 0
    return max(1, min(cores, cores - max(0, others)))


@contextmanager
def numba_threads(n: int | None = None) -> Iterator[int]:
    """Run the block's numba parallel kernels on ``n`` threads (default ``free_cores()``).

    Capped by the threads numba started (``NUMBA_NUM_THREADS``); the previous count is restored
    on exit. numba's count is per calling thread, so other threads are not affected.

    Yields
    ------
    int
        The thread count in force.
    """
    import numba

    previous = numba.get_num_threads()
    n = free_cores() if n is None else int(n)
    n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(previous)
