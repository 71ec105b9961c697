"""The byte-budgeted LRU of the blend and 4D Video Texture caches, against a list-based model."""

import numpy as np

from surfanim.lru import ByteBudgetLRU


def test_random_operations_match_a_list_model():
    rng = np.random.default_rng(0)
    evicted: list = []
    lru: ByteBudgetLRU[int] = ByteBudgetLRU(100, on_evict=evicted.append)
    model: list[tuple[int, int, int]] = []  # (key, value, bytes), least recent first
    model_evicted: list = []
    for step in range(3000):
        key = int(rng.integers(0, 12))
        if rng.random() < 0.5:
            found = next((e for e in model if e[0] == key), None)
            if found is not None:
                model.remove(found)
                model.append(found)
            assert lru.get(key) == (None if found is None else found[1])
        else:
            size = int(rng.integers(0, 60))
            model = [e for e in model if e[0] != key] + [(key, step, size)]
            while sum(e[2] for e in model) > 100 and len(model) > 1:
                model_evicted.append(model.pop(0)[1])
            lru.put(key, step, size)
        assert len(lru) == len(model) and lru.nbytes == sum(e[2] for e in model)
        assert evicted == model_evicted


def test_the_newest_entry_stays_even_over_the_budget():
    lru: ByteBudgetLRU[str] = ByteBudgetLRU(10)
    lru.put("a", "small", 4)
    lru.put("b", "huge", 50)
    assert lru.get("a") is None and lru.get("b") == "huge" and lru.nbytes == 50
    lru.clear()
    assert len(lru) == 0 and lru.nbytes == 0
