"""Progress bars for long work (tqdm on stderr; silent when not a terminal or when asked)."""

from __future__ import annotations

import contextlib
import sys

_enabled = True


def set_enabled(flag: bool) -> None:
    """Turn every later progress bar on (still only on a terminal) or off.

    Parameters
    ----------
    flag : bool
        False silences the bars (``--quiet``).
    """
    global _enabled
    _enabled = flag


@contextlib.contextmanager
def bar(total: int | None, desc: str, unit: str = "frame"):
    """A progress bar on stderr, as a context manager yielding ``step(done=None, new_total=None)``.

    Call ``step(i, n)`` with absolute progress, ``step()`` to advance by one, or
    ``step(name)`` to advance by one showing ``name`` (its first 30 characters). The bar is
    closed on leaving.

    Parameters
    ----------
    total : int or None
        Steps expected; None: unknown (``step(i, n)`` can set it later).
    desc : str
        The bar's label.
    unit : str
        What a step is called.

    Yields
    ------
    callable
        ``step(done=None, new_total=None)``.
    """
    from tqdm import tqdm

    pbar = tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=None if _enabled else True,
        leave=False,
        dynamic_ncols=True,
    )

    def step(done=None, new_total=None):
        if isinstance(done, str):  # callbacks that report a name
            pbar.set_postfix_str(done[:30])
            pbar.update(1)
            return
        if new_total is not None and pbar.total != new_total:
            pbar.total = new_total
        if done is None:
            pbar.update(1)
        else:
            pbar.update(done - pbar.n)

    try:
        yield step
    finally:
        pbar.close()
