"""A least-recently-used mapping bounded by the bytes its values take.

For caches whose entries differ in size by orders of magnitude (a blend's per-triangle
decomposition, a capture frame's textures on the GPU), where ``functools.lru_cache``'s entry
count says nothing about memory.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class ByteBudgetLRU(Generic[V]):
    """Values by key, the least recently used dropped first once their bytes pass a budget.

    The newest entry is always kept, even alone over the budget (a cache that cannot hold
    what it was just given would recompute it on the next call).

    Parameters
    ----------
    budget : int
        Bytes the values may take together.
    on_evict : callable, optional
        ``on_evict(value)`` for every value dropped (to release GPU objects, say).

    Attributes
    ----------
    nbytes : int
        Bytes the cached values take now.
    """

    def __init__(self, budget: int, on_evict: Callable[[V], None] | None = None):
        self.budget = int(budget)
        self.on_evict = on_evict
        self._entries: OrderedDict[Hashable, tuple[V, int]] = OrderedDict()
        self.nbytes = 0

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: Hashable) -> V | None:
        """The value of ``key`` (now the most recently used), or None."""
        hit = self._entries.get(key)
        if hit is None:
            return None
        self._entries.move_to_end(key)
        return hit[0]

    def put(self, key: Hashable, value: V, nbytes: int) -> None:
        """Keep ``value`` under ``key``, taking ``nbytes``; drop the oldest past the budget."""
        if key in self._entries:
            self.nbytes -= self._entries.pop(key)[1]
        self._entries[key] = (value, int(nbytes))
        self.nbytes += int(nbytes)
        while self.nbytes > self.budget and len(self._entries) > 1:
            _, (old, size) = self._entries.popitem(last=False)
            self.nbytes -= size
            if self.on_evict is not None:
                self.on_evict(old)

    def clear(self) -> None:
        """Drop every entry (without ``on_evict``: for a context released as a whole)."""
        self._entries.clear()
        self.nbytes = 0
