import importlib.util
import multiprocessing as mp
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from surfanim import Database, MeshSequence, StoreError, StoreLockedError
from surfanim.data import store as store_mod
from surfanim.data.hashing import sequence_hash
from surfanim.data.store import Store, load_database, save_database
from surfanim.errors import InvalidMeshError


def make_seq(name, frames=4, n=50, seed=0, per_frame=False):
    rng = np.random.default_rng(seed)
    v = rng.random((frames, n, 3)).astype(np.float32)
    f = rng.integers(0, n, (2 * n, 3)).astype(np.int32)
    if per_frame:
        return MeshSequence(name, list(v), [f] * frames, colors=[rng.integers(0, 255, (n, 3), dtype=np.uint8)] * frames)
    return MeshSequence(
        name,
        v,
        f,
        fps=30.0,
        uv=rng.random((n, 2)),
        texture=rng.integers(0, 255, (8, 8, 3), dtype=np.uint8),
        metadata={"speed": 1.25, "nested": {"a": [1, 2]}},
    )


def assert_same(a, b):
    assert a.name == b.name and a.fps == b.fps and a.metadata == b.metadata
    assert a.consistent_topology == b.consistent_topology
    assert a.n_frames == b.n_frames and (a.colors is None) == (b.colors is None)
    for i in range(a.n_frames):
        np.testing.assert_array_equal(a.frame_vertices(i), b.frame_vertices(i))
        np.testing.assert_array_equal(a.frame_faces(i), b.frame_faces(i))
        if a.colors is not None:
            np.testing.assert_array_equal(a.frame_colors(i), b.frame_colors(i))
    for field in ("uv", "uv_faces", "texture", "vertex_offsets", "face_offsets"):
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)


def test_roundtrip_4d_and_3d(tmp_path):
    seqs = [make_seq("walk"), make_seq("recon", per_frame=True, seed=1)]
    save_database(Database(seqs, metadata={"studio": {"seed": 3}}), tmp_path / "db")
    db = load_database(tmp_path / "db")
    assert db.names == ["walk", "recon"]
    assert db.metadata == {"studio": {"seed": 3}}
    for a in seqs:
        assert_same(a, db[a.name])
        assert sequence_hash(db[a.name]) == sequence_hash(a)
    recon = db["recon"]  # read back packed, as it is stored
    assert recon.vertices.shape == (200, 3) and recon.faces.shape == (400, 3) and recon.colors.shape == (200, 3)
    assert recon.vertex_offsets.tolist() == [0, 50, 100, 150, 200] and recon.face_offsets.tolist() == [
        0,
        100,
        200,
        300,
        400,
    ]
    np.testing.assert_array_equal(recon.frame_colors(2), seqs[1].frame_colors(2))


FIXTURES = Path(__file__).parents[1] / "fixtures"
# The content hashes tests/fixtures/make_store_v1.py printed when it wrote fixtures/store_v1 at commit
# 79c799c, while 3D video was still held as per-frame lists. They are recorded in stores, so a
# change here means stores written before can no longer be verified: never update them.
V1_HASHES = {"recon": "73d6b0e5c1720a6537b5efd2d47957f0", "walk": "e57b5dc7e412caf36a4e7561d01b0f78"}


def _v1_sequences():
    spec = importlib.util.spec_from_file_location("make_store_v1", FIXTURES / "make_store_v1.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.fixture_sequences()


def test_store_written_before_packing_still_loads_with_its_hashes(tmp_path):
    import zarr

    old = tmp_path / "v1"
    shutil.copytree(FIXTURES / "store_v1", old)  # a copy: the fixture stays as it was written
    stored = Store.open(old)
    assert {e["name"]: e["hash"] for e in stored.manifest["sequences"]} == V1_HASHES
    db = stored.load()  # verifies every sequence against its recorded hash
    assert all(s["in_place"] is None for s in stored.describe()["sequences"])  # not recorded then
    expected = _v1_sequences()
    for seq in expected:
        assert_same(seq, db[seq.name])
        assert sequence_hash(seq) == sequence_hash(db[seq.name]) == V1_HASHES[seq.name]
    assert db["recon"].vertex_offsets.tolist() == [0, 5, 12, 16] and not db["recon"].consistent_topology
    # Written today: the same manifest entries and the same arrays, chunks and attributes on disk.
    now = save_database(Database(expected), tmp_path / "now")
    for a, b in zip(stored.manifest["sequences"], now.manifest["sequences"], strict=False):
        # The distance is now the root trajectory's (the v1 store holds the raw centroid path)
        # and in_place and body_height are new; nothing else may move at all.
        a.pop("distance")
        assert b.pop("distance") == pytest.approx(db[b["name"]].distance_travelled(), abs=2e-6)
        assert isinstance(b.pop("in_place"), bool)
        assert b.pop("body_height") <= b["bounds"][1][1] - b["bounds"][0][1] + 1e-6
        assert a == b
        ga, gb = (
            zarr.open_group(str(old / a["path"]), mode="r"),
            zarr.open_group(str(tmp_path / "now" / b["path"]), mode="r"),
        )
        assert dict(ga.attrs) == dict(gb.attrs) and sorted(ga.array_keys()) == sorted(gb.array_keys())
        for key in ga.array_keys():
            x, y = ga[key], gb[key]
            assert (x.dtype, x.shape, x.chunks) == (y.dtype, y.shape, y.chunks), key
            np.testing.assert_array_equal(x[...], y[...])


def test_manifest_answers_info_without_reading_arrays(tmp_path):
    s = make_seq("walk")
    store = save_database(Database([s]), tmp_path / "db")
    entry = store.manifest["sequences"][0]
    assert entry["frames"] == 4 and entry["vertices"] == 50
    assert entry["distance"] == pytest.approx(s.distance_travelled(), abs=1e-5)
    np.testing.assert_allclose(entry["bounds"], s.bounds(), atol=1e-5)


def test_duplicate_names_refused_and_nothing_written(tmp_path):
    store = save_database(Database([make_seq("walk")]), tmp_path / "db")
    before = (tmp_path / "db" / "surfanim.json").read_text()
    with pytest.raises(InvalidMeshError, match="already exists"):
        store.write_sequences([make_seq("jog"), make_seq("walk", seed=5)])
    assert (tmp_path / "db" / "surfanim.json").read_text() == before
    assert Store.open(tmp_path / "db").sequence_names == ["walk"]
    store.write_sequences([make_seq("walk", seed=5)], replace=True)
    assert_same(load_database(tmp_path / "db")["walk"], make_seq("walk", seed=5))
    # The replaced group was deleted, not left behind.
    assert len(list((tmp_path / "db" / "sequences").iterdir())) == 1


def test_interrupted_write_keeps_previous_state(tmp_path, monkeypatch):
    store = save_database(Database([make_seq("walk")]), tmp_path / "db")
    real = store_mod._write_sequence_group
    calls = []

    def crash_on_second(path, seq):
        calls.append(seq.name)
        if len(calls) == 2:
            real(path, seq)  # half of the data is on disk ...
            raise KeyboardInterrupt  # ... when the user presses Ctrl-C
        real(path, seq)

    monkeypatch.setattr(store_mod, "_write_sequence_group", crash_on_second)
    with pytest.raises(KeyboardInterrupt):
        store.write_sequences([make_seq("jog", seed=2), make_seq("run", seed=3)])
    db = load_database(tmp_path / "db")
    assert db.names == ["walk"]
    assert not any((tmp_path / "db" / ".staging").iterdir())


_WRITER = textwrap.dedent("""
    import sys, numpy as np
    from surfanim import MeshSequence
    from surfanim.data.store import Store
    store = Store.open(sys.argv[1])
    v = np.random.default_rng(0).random((400, 30000, 3)).astype(np.float32)
    f = np.random.default_rng(1).integers(0, 30000, (60000, 3)).astype(np.int32)
    store.write_sequences([MeshSequence("huge", v, f)])
""")


def test_killed_writer_leaves_a_loadable_store(tmp_path):
    db_path = tmp_path / "db"
    save_database(Database([make_seq("walk")]), db_path)
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(db_path)])
    staging = db_path / ".staging"
    deadline = time.time() + 60
    # Kill it (SIGKILL: no cleanup at all) once it has started writing arrays.
    while time.time() < deadline:
        if staging.is_dir() and any(p.is_dir() and any(p.rglob("c")) for p in staging.iterdir()):
            break
        if proc.poll() is not None:
            pytest.fail("writer finished before it could be interrupted")
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert any(staging.iterdir()), "the killed writer should have left its staging folder"
    db = load_database(db_path)
    assert db.names == ["walk"]
    # The next writer clears what the dead one left.
    Store.open(db_path).write_sequences([make_seq("jog")])
    assert not any(staging.iterdir())
    assert load_database(db_path).names == ["walk", "jog"]


def test_damaged_or_partial_store_is_reported(tmp_path):
    db_path = tmp_path / "db"
    save_database(Database([make_seq("walk")]), db_path)
    chunk = next(
        p for p in (db_path / "sequences").rglob("*") if p.is_file() and p.parent.name == "0" and "vertices" in p.parts
    )
    chunk.unlink()  # a chunk lost: zarr alone would read zeros
    with pytest.raises(StoreError, match="content hash"):
        load_database(db_path)
    (db_path / "surfanim.json").write_text('{"format": "surfanim-store", "seq')  # truncated manifest
    with pytest.raises(StoreError, match="manifest is corrupted"):
        Store.open(db_path)
    (db_path / "surfanim.json").unlink()
    with pytest.raises(StoreError, match="written halfway"):
        Store.open(db_path)
    with pytest.raises(StoreError, match="no such"):
        Store.open(tmp_path / "missing")


def test_derived_cache_reuses_unchanged_and_never_stale(tmp_path):
    store = save_database(Database([make_seq("walk")]), tmp_path / "db")
    params = {"shells": 5, "phi": 20}
    calls = []

    def compute(g):
        calls.append(1)
        g.create_array("H", data=np.arange(6.0).reshape(2, 3))

    assert store.cached("histograms", params, [store.content_hash], 1) is None
    first = store.stage("histograms", params, [store.content_hash], 1, compute)
    assert not first.cached and len(calls) == 1
    again = Store.open(tmp_path / "db").stage("histograms", params, [store.content_hash], 1, compute)
    assert again.cached and again.key == first.key and len(calls) == 1
    np.testing.assert_array_equal(again.group["H"][...], np.arange(6.0).reshape(2, 3))
    assert store.cached("histograms", {"shells": 6, "phi": 20}, [store.content_hash], 1) is None
    assert store.cached("histograms", params, [store.content_hash], 2) is None  # a new algorithm version
    store.stage("histograms", params, [store.content_hash], 1, compute, replace=True)
    assert len(calls) == 2
    old_hash = store.content_hash
    store.write_sequences([make_seq("walk", seed=9)], replace=True)
    assert store.content_hash != old_hash
    assert store.cached("histograms", params, [store.content_hash], 1) is None


def test_failed_derived_write_commits_nothing(tmp_path):
    store = save_database(Database([make_seq("walk")]), tmp_path / "db")

    def crash(g):
        g.create_array("C", data=np.ones((3, 3)))
        raise RuntimeError("crash while computing")

    with pytest.raises(RuntimeError):
        store.stage("similarity", {}, [store.content_hash], 1, crash)
    assert store.cached("similarity", {}, [store.content_hash], 1) is None
    assert "similarity" not in Store.open(tmp_path / "db").manifest["derived"]


def _writer(path, names, seed):
    store = Store.open(path, timeout=60)
    for i, name in enumerate(names):
        store.write_sequences([make_seq(name, frames=20, n=2000, seed=seed + i)])


def test_concurrent_writers_lose_no_update(tmp_path):
    path = tmp_path / "db"
    save_database(Database([make_seq("base")]), path)
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(path, [f"p{k}_{i}" for i in range(3)], 10 * k)) for k in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    db = load_database(path)
    assert sorted(db.names) == sorted(["base"] + [f"p{k}_{i}" for k in range(2) for i in range(3)])


def test_lock_held_by_another_process_gives_clear_error(tmp_path):
    path = tmp_path / "db"
    save_database(Database([make_seq("base")]), path)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
        import time
        from filelock import FileLock
        lock = FileLock({str(path / ".lock")!r}); lock.acquire()
        print('locked', flush=True); time.sleep(30)
    """),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        store = Store.open(path, timeout=0.3)
        with pytest.raises(StoreLockedError, match="another process is writing"):
            store.write_sequences([make_seq("jog")])
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    assert load_database(path).names == ["base"]


def test_create_refuses_a_foreign_folder(tmp_path):
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "a.jpg").write_bytes(b"x")
    with pytest.raises(StoreError, match="not empty"):
        Store.create(tmp_path / "photos")
    (tmp_path / "file").write_text("x")
    with pytest.raises(StoreError, match="file"):
        Store.create(tmp_path / "file")


def _group_files(store, kind):
    group = store.path / store.manifest["derived"][kind]["path"]
    return [p for p in sorted(group.rglob("*")) if p.is_file() and "/c/" in p.as_posix()]  # chunk files


@pytest.mark.parametrize("damage", ["delete", "edit", "truncate", "checksums"])
def test_a_damaged_derived_result_is_computed_again_never_served(tmp_path, capsys, damage):
    store = save_database(Database([make_seq("walk")]), tmp_path / "db")
    data = np.arange(64.0, dtype=np.float32).reshape(8, 8)
    calls = []

    def compute(g):
        calls.append(1)
        g.create_array("C", data=data, chunks=(4, 4))

    store.stage("similarity", {}, [store.content_hash], 1, compute)
    chunks = _group_files(store, "similarity")
    assert len(chunks) == 4
    if damage == "delete":
        chunks[1].unlink()
    elif damage == "edit":
        raw = bytearray(chunks[2].read_bytes())
        raw[len(raw) // 2] ^= 0xFF
        chunks[2].write_bytes(bytes(raw))
    elif damage == "truncate":
        chunks[0].write_bytes(chunks[0].read_bytes()[:5])
    else:
        (store.path / store.manifest["derived"]["similarity"]["path"] / "checksums.json").write_text("{}")
    again = Store.open(tmp_path / "db").stage("similarity", {}, [store.content_hash], 1, compute)
    assert not again.cached and len(calls) == 2
    np.testing.assert_array_equal(again.group["C"][...], data)
    err = capsys.readouterr().err
    assert "damaged" in err and "computing it again" in err and len(err.strip().splitlines()) == 1
    third = Store.open(tmp_path / "db").stage("similarity", {}, [store.content_hash], 1, compute)
    assert third.cached and len(calls) == 2  # the recomputed result is whole again
    # Only the new group is left on disk.
    assert len(list((tmp_path / "db" / "derived").iterdir())) == 1


def test_a_damaged_user_supplied_result_is_an_error_not_dropped(tmp_path):
    store = save_database(Database([make_seq("walk")]), tmp_path / "db")
    store.stage("capture-walk", {}, [store.content_hash], 1, lambda g: g.create_array("x", data=np.ones(10)))
    _group_files(store, "capture-walk")[0].unlink()
    with pytest.raises(StoreError, match="damaged.*missing"):
        Store.open(tmp_path / "db").cached("capture-walk", {}, [store.content_hash], 1)


def test_frames_read_one_at_a_time_equal_the_loaded_sequence(tmp_path):
    """Store.frames (a frame at a time from disk) gives what load_sequence gives, for 3D
    video (packed, each frame its own mesh) and 4D video."""
    from surfanim.data.sequence import MeshSequence

    rng = np.random.default_rng(5)
    verts = [rng.normal(size=(n, 3)).astype(np.float32) for n in (5, 9, 4)]
    faces = [rng.integers(0, len(v), size=(len(v) + 2, 3)) for v in verts]
    packed = MeshSequence.from_frames("recon", verts, faces, fps=12.0, metadata={"made": "here"})
    tracked = MeshSequence("tracked", rng.normal(size=(4, 6, 3)).astype(np.float32), faces[0][:3] % 6, fps=30.0)
    store = save_database(Database([packed, tracked]), tmp_path / "db")
    for name in ("recon", "tracked"):
        whole, lazy = store.load_sequence(name), store.frames(name)
        assert (lazy.name, lazy.fps, lazy.n_frames, lazy.metadata) == (name, whole.fps, whole.n_frames, whole.metadata)
        assert lazy.consistent_topology == whole.consistent_topology
        for f in range(whole.n_frames):
            np.testing.assert_array_equal(lazy.frame_vertices(f), whole.frame_vertices(f))
            np.testing.assert_array_equal(lazy.frame_faces(f), whole.frame_faces(f))
