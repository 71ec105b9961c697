"""Progress bars for long work (tqdm on stderr; silent when not a terminal or when asked)."""

from __future__ import annotations

import contextlib
import sys

_enabled = True


def set_enabled(flag: bool) -> None:
    global _enabled
    _enabled = flag


@contextlib.contextmanager
def bar(total: int | None, desc: str, unit: str = "frame"):
    """A context manager yielding ``step(done=None, total=None)``.

    Call ``step(i, n)`` with absolute progress or ``step()`` to advance by one.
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
