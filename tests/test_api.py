"""The front door (``surfanim.similarity``, ``transitions``, ``SurfaceMotionGraph.from_database``,
``synthesize``, ``blend``) against the store pipeline and the kernels it wraps."""

import numpy as np
import pytest

import surfanim
from surfanim.data.store import save_database
from surfanim.graph.build import build_graph


def test_in_memory_pipeline_equals_the_store_pipeline(studio_db, tmp_path):
    db = surfanim.Database([studio_db["walk"], studio_db["stand"]])
    store = save_database(db, tmp_path / "db")
    graph, sim, _ = build_graph(store, scheduler="local")
    dist, angle = surfanim.similarity(db)
    np.testing.assert_allclose(dist, sim["dist"][...], rtol=1e-5, atol=1e-6)
    assert dist.shape == (db.n_frames, db.n_frames) and np.abs(angle).max() <= np.pi
    mem = surfanim.SurfaceMotionGraph.from_database(db)
    assert mem.transitions == graph.transitions and mem.names == graph.names
    assert all(isinstance(t, surfanim.Transition) for t in mem.transitions)


def test_synthesize_in_memory(studio_db):
    db = surfanim.Database([studio_db["walk"], studio_db["jog"]])
    result = surfanim.synthesize(db, [("walk", 0), ("jog", 20)], frames=120)
    assert result.sequence.n_frames == result.plan.frames
    assert abs(result.plan.frames - 120) <= 10  # the frame target is soft, but cheap to meet here
    with pytest.raises(surfanim.InputError):
        surfanim.synthesize(db, [("walk", 0)])


def test_blend_package_is_callable(studio_db):
    walk = studio_db["walk"]
    pair = walk.vertices[[0, 10]]
    np.testing.assert_allclose(surfanim.blend(pair, [0.5, 0.5], method="linear"), pair.mean(0), atol=1e-6)
    with pytest.raises(surfanim.ParameterError, match="weights"):
        surfanim.blend(pair, [1.0], faces=walk.faces)


def test_every_subpackage_lists_its_public_names_and_they_resolve():
    import importlib
    import pkgutil

    import surfanim

    packages = [m.name for m in pkgutil.iter_modules(surfanim.__path__) if m.ispkg]
    assert len(packages) >= 12
    for name in packages:
        pkg = importlib.import_module(f"surfanim.{name}")
        assert pkg.__all__, name
        for public in pkg.__all__:
            assert getattr(pkg, public) is not None, f"surfanim.{name}.{public}"
