"""The label search's thread count (``surfanim.cpu``, chosen from the free cores) changes its
speed only: the path, its figures and even the labels created are the same with any count."""

import numba
import numpy as np
import pytest
from test_path import random_graph

import surfanim.cpu
from surfanim.graph.path import optimal_path


@pytest.mark.parametrize("seed", range(4))
def test_thread_count_does_not_change_the_path(seed, monkeypatch):
    rng = np.random.default_rng(300 + seed)
    fr, steps, trans = random_graph(rng, n_seq=5, frames=40, n_edges=40)
    start, end = ("s0", 0), ("s1", int(fr["s1"] - 1))
    # Both targets: the binned table and the bucket bounds, the two parallel kernels, both run.
    targets = dict(distance=6.0, time=150)
    answers, asked = [], []
    for n in (1, 2, numba.config.NUMBA_NUM_THREADS):
        monkeypatch.setattr(surfanim.cpu, "free_cores", lambda n=n: asked.append(n) or n)
        r = optimal_path(fr, steps, trans, start, end, **targets)
        answers.append((r.segments, r.transitions, r.frames, r.distance, r.cost, r.solver["labels"]))
    assert asked, "the label search did not choose its thread count"
    assert all(a == answers[0] for a in answers[1:])


def test_numba_threads_caps_and_restores():
    before = numba.get_num_threads()
    with surfanim.cpu.numba_threads(10**6) as n:
        assert n == numba.config.NUMBA_NUM_THREADS == numba.get_num_threads()
    with surfanim.cpu.numba_threads(0) as n:
        assert n == 1 == numba.get_num_threads()
    assert numba.get_num_threads() == before


def test_free_cores_within_usable_cores():
    assert 1 <= surfanim.cpu.free_cores() <= surfanim.cpu.usable_cores()
