"""Two commands on one store (issue 25.4): runs of one analysis started together on a fresh
store all succeed with identical results. Before, one of two `graph` runs died in 3 of 4
trials (``KeyError: 'hist'``, ".../hist does not exist"): the second commit of the same result
replaced the first and deleted the group the first run was reading."""

import json
import subprocess
import sys

import numpy as np
import pytest

from surfanim.data.store import Store


@pytest.fixture
def fresh_store(tmp_path):
    db = tmp_path / "db"
    cmd = [sys.executable, "-m", "surfanim", "-q", "studio", "-o", str(db), "--vertices", "2000"]
    subprocess.run(cmd, check=True, timeout=300)
    return db


def _together(commands, cwd):
    procs = [subprocess.Popen(c, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    outs = [p.communicate(timeout=900) for p in procs]
    return [(p.returncode, out, err) for p, (out, err) in zip(procs, outs, strict=True)]


def test_concurrent_graph_similarity_and_synthesize_all_succeed(fresh_store, tmp_path):
    base = [sys.executable, "-m", "surfanim", "-q"]
    subset = ["--sequences", "stand,walk,jog"]
    commands = [
        [*base, "graph", str(fresh_store), *subset, "--json"],
        [*base, "graph", str(fresh_store), *subset, "--json"],
        [*base, "similarity", str(fresh_store), *subset, "-o", str(tmp_path / "C.npy")],
        [*base, "synthesize", str(fresh_store), *subset, "--key", "stand:0", "--key", "jog:10"]
        + ["--no-video", "-o", str(tmp_path / "syn")],
    ]
    results = _together(commands, tmp_path)
    for cmd, (code, _, err) in zip(commands, results, strict=True):
        assert code == 0, f"{cmd[4]}: exit {code}\n{err[-2000:]}"
        assert "Traceback" not in err
    first, second = (json.loads(out) for _, out, _ in results[:2])
    assert first["transitions"] == second["transitions"]
    # The stored similarity is the one every run saw, and it reads back whole.
    store = Store.open(fresh_store)
    kinds = set(store.describe()["derived"])
    assert {"histograms", "similarity"} <= kinds
    exported = np.load(tmp_path / "C.npy")
    assert exported.shape[0] == exported.shape[1] > 0
    again = subprocess.run([*commands[0]], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and json.loads(again.stdout)["transitions"] == first["transitions"]
