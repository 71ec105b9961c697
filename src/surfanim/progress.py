"""Progress of long work on stderr: a tqdm bar on a terminal, log lines elsewhere, or nothing.

On a terminal each stage shows a bar that vanishes when done. Where stderr is not a terminal
(CI, a log file, ``2> log``) a bar's redraws would be noise, so each stage writes plain lines
instead: one line ``DESC: N UNITs in S s`` when it ends, and while it runs at most one line
every :data:`LOG_EVERY` seconds with the fraction done (``DESC: 120/400 frames (30%), 10 s``).
A stage shorter than :data:`LOG_MIN` seconds leaves no line, and a stage that fails no closing
line, so that bad input found early still gets one line on stderr, the error.
``set_enabled(False)`` (``--quiet``) silences both.
"""

from __future__ import annotations

import contextlib
import sys
import time

from surfanim.wording import plural

__all__ = ["LOG_EVERY", "LOG_MIN", "bar", "set_enabled"]

_enabled = True

#: Seconds between two progress lines of one stage when stderr is not a terminal: a 2-minute
#: synthesize then writes about a dozen lines, few enough for a CI log, often enough to show
#: that it is alive.
LOG_EVERY = 10.0

#: Stages shorter than this (seconds) write no line: reading a handful of frames or a cached
#: stage is not worth one, and an error found just after it stays the only line.
LOG_MIN = 1.0

# The clock of the log lines (a test replaces it to step time by hand).
_clock = time.monotonic


def set_enabled(flag: bool) -> None:
    """Turn every later progress bar or progress line on or off.

    Parameters
    ----------
    flag : bool
        False silences them (``--quiet``).
    """
    global _enabled
    _enabled = flag


class _Lines:
    """The log-line counterpart of a tqdm bar: ``update``, ``total``, ``n``, ``close``."""

    def __init__(self, total: int | None, desc: str, unit: str, stream):
        self.total, self.desc, self.unit, self.stream = total, desc, unit, stream
        self.n = 0
        self.start = self.last = _clock()
        self.postfix = ""
        self.said = False

    def _say(self, text: str) -> None:
        print(f"{self.desc}: {text}", file=self.stream, flush=True)

    def update(self, k: int) -> None:
        self.n += k
        now = _clock()
        if now - self.last >= LOG_EVERY:
            self.last = now
            self.said = True
            done = plural(self.n, self.unit) if not self.total else f"{self.n}/{plural(self.total, self.unit)}"
            pct = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
            at = f", at {self.postfix}" if self.postfix else ""
            self._say(f"{done}{pct}, {now - self.start:.0f} s{at}")

    def close(self) -> None:
        if self.said or _clock() - self.start >= LOG_MIN:
            seconds = _clock() - self.start
            self._say(
                f"done in {seconds:.1f} s"
                if not (self.n or self.total)
                else f"{plural(self.n, self.unit)} in {seconds:.1f} s"
            )


@contextlib.contextmanager
def bar(total: int | None, desc: str, unit: str = "frame"):
    """Progress of one stage on stderr, as a context manager yielding ``step(done=None, new_total=None)``.

    Call ``step(i, n)`` with absolute progress, ``step()`` to advance by one, or
    ``step(name)`` to advance by one showing ``name`` (its first 30 characters). On a terminal
    it is a tqdm bar, closed on leaving; elsewhere the log lines of the module docstring.

    Parameters
    ----------
    total : int or None
        Steps expected; None: unknown (``step(i, n)`` can set it later).
    desc : str
        The stage's label.
    unit : str
        What a step is called (singular).

    Yields
    ------
    callable
        ``step(done=None, new_total=None)``.
    """
    stream = sys.stderr
    if not _enabled:
        yield lambda done=None, new_total=None: None
        return
    if stream.isatty():
        from tqdm import tqdm

        pbar = tqdm(total=total, desc=desc, unit=unit, file=stream, leave=False, dynamic_ncols=True)
    else:
        pbar = _Lines(total, desc, unit, stream)

    def step(done=None, new_total=None):
        if isinstance(done, str):  # callbacks that report a name
            if isinstance(pbar, _Lines):
                pbar.postfix = done[:30]
            else:
                pbar.set_postfix_str(done[:30])
            pbar.update(1)
            return
        if new_total is not None and pbar.total != new_total:
            pbar.total = new_total
        if done is None:
            pbar.update(1)
        else:
            pbar.update(done - pbar.n)

    if isinstance(pbar, _Lines):
        yield step  # an exception skips the closing line: the error is what is said last
        pbar.close()
        return
    try:
        yield step
    finally:
        pbar.close()
