"""Writes ``store_v1/``: a tiny store in the on-disk format of surfanim's store version 1.

It was run once at commit 79c799c, before 3D video was held as packed arrays in memory,
so ``tests/test_store.py`` can check that a store written by that code still loads with the
same content hashes. Do not regenerate it to make a failing test pass: a change of these files
or of the hashes recorded in the test is a change of the on-disk format.

    PYTHONPATH=src python tests/data/make_store_v1.py
"""

from pathlib import Path

import numpy as np

from surfanim import Database, MeshSequence
from surfanim.data.store import save_database


def fixture_sequences() -> list[MeshSequence]:
    rng = np.random.default_rng(7)
    counts = [5, 7, 4]  # vertices per frame: three independent reconstructions
    verts = [rng.random((n, 3)).astype(np.float32) for n in counts]
    faces = [rng.integers(0, n, (n + 1, 3)).astype(np.int32) for n in counts]
    colors = [rng.integers(0, 255, (n, 3), dtype=np.uint8) for n in counts]
    recon = MeshSequence("recon", verts, faces, fps=30.0, colors=colors, metadata={"source": "fixture"})
    walk = MeshSequence(
        "walk",
        rng.random((3, 6, 3)).astype(np.float32),
        faces[0],
        fps=25.0,
        colors=rng.integers(0, 255, (6, 4), dtype=np.uint8),
    )
    return [recon, walk]


if __name__ == "__main__":
    out = Path(__file__).with_name("store_v1")
    store = save_database(Database(fixture_sequences()), out)
    (out / ".lock").unlink(missing_ok=True)
    for e in store.manifest["sequences"]:
        print(e["name"], e["hash"])
