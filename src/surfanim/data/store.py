"""The on-disk store of a database: zarr arrays plus one JSON manifest.

Layout of a store folder ``DB/``::

    surfanim.json              the manifest: the only thing a reader trusts
    sequences/<id>/            one zarr group per sequence (arrays + attrs)
    derived/<kind>-<key>/      one zarr group per derived result (histograms, graphs, ...)
    .staging/                  groups being written; never read
    .lock                      held by the one process writing

Why it is safe:

* Atomic writes. A group is written completely under ``.staging/`` and renamed into place;
  only then is the manifest replaced (write to a temporary file, fsync, ``os.replace``).
  A crash or Ctrl-C at any moment leaves the previous manifest, which names only complete
  groups, so the store loads as it was before the write.
* Content hashes. The manifest records each sequence's content hash, checked on load,
  so a group damaged or copied halfway is reported, not silently read as zeros.
* Derived data records the kind, its parameters and the hashes of its inputs; the key of a
  result is a hash of all three, so a stale result can never be found and an unchanged one
  always is.
* One writer at a time: writers take ``.lock`` (waiting up to ``timeout`` seconds, then a
  :class:`~surfanim.errors.StoreLockedError` with a clear message); the manifest is read,
  changed and replaced while the lock is held, so no update is lost.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from surfanim.data.database import Database
from surfanim.data.hashing import canonical_json, combine, sequence_hash
from surfanim.data.records import SequenceEntry
from surfanim.data.sequence import MeshSequence
from surfanim.errors import InvalidMeshError, StoreError, StoreLockedError, UnknownSequenceError
from surfanim.processes import pid_alive
from surfanim.tolerances import SLAB_BYTES, STORE_FRAME_CHUNK, STORE_LOCK_TIMEOUT, UNITS, UP_AXIS

MANIFEST = "surfanim.json"
# Staging folders carry the writer's host and pid: only this host's dead writers are cleaned,
# never a live writer on another machine sharing the store.
_HOST = "".join(c if c.isalnum() else "_" for c in __import__("socket").gethostname())[:40] or "host"
FORMAT = "surfanim-store"
VERSION = 1


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _safe_id(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:40]
    return keep.strip(".") or "seq"


class Store:
    """A database store on disk. Open with :meth:`open` or :meth:`create`.

    The constructor takes a manifest already read; it does not check the folder.

    Parameters
    ----------
    path : Path
        The store folder.
    manifest : dict
        Its parsed manifest (``surfanim.json``).
    timeout : float
        Seconds a writer waits for another process's lock before giving up.

    Attributes
    ----------
    path : Path
        The store folder.
    timeout : float
        Lock timeout, seconds.
    """

    def __init__(self, path: Path, manifest: dict[str, Any], *, timeout: float = STORE_LOCK_TIMEOUT):
        self.path = Path(path)
        self._manifest = manifest
        self.timeout = timeout

    # -- opening ----------------------------------------------------------------------------
    @staticmethod
    def exists(path: str | os.PathLike) -> bool:
        """Whether ``path`` is a store folder (holds a manifest).

        Parameters
        ----------
        path : str or PathLike
            A folder.

        Returns
        -------
        bool
        """
        return (Path(path) / MANIFEST).is_file()

    @classmethod
    def open(cls, path: str | os.PathLike, *, timeout: float = STORE_LOCK_TIMEOUT) -> Store:
        """Open an existing store.

        Parameters
        ----------
        path : str or PathLike
            The store folder.
        timeout : float
            Seconds a write waits for another writer's lock.

        Returns
        -------
        Store

        Raises
        ------
        StoreError
            Naming the path: it does not exist, is a file, has no manifest, or its manifest
            is corrupted or of a newer store version.
        """
        path = Path(path)
        if not path.exists():
            raise StoreError(f"{path}: no such database store")
        if not path.is_dir():
            raise StoreError(f"{path}: not a database store (it is a file)")
        return cls(path, cls._read_manifest(path), timeout=timeout)

    @classmethod
    def create(
        cls,
        path: str | os.PathLike,
        *,
        units: str = UNITS,
        up_axis: str = UP_AXIS,
        metadata: dict[str, Any] | None = None,
        timeout: float = STORE_LOCK_TIMEOUT,
    ) -> Store:
        """Create an empty store, or open it if another process just created it.

        Parameters
        ----------
        path : str or PathLike
            The store folder; created with its parents. An existing folder must be empty
            (or a store).
        units : str
            Length unit recorded in the manifest (canonically ``"m"``).
        up_axis : str
            Up axis recorded in the manifest (canonically ``"y"``).
        metadata : dict, optional
            Initial JSON-serialisable database metadata.
        timeout : float
            As :meth:`open`.

        Returns
        -------
        Store
            Empty, or as the other process left it.

        Raises
        ------
        StoreError
            ``path`` is a file, or a non-empty folder that is not a store.
        StoreLockedError
            Another process held the lock for ``timeout`` seconds.
        """
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise StoreError(f"{path}: exists and is a file, not a database store")
        if path.is_dir() and not cls.exists(path) and any(p.name not in (".lock", ".staging") for p in path.iterdir()):
            raise StoreError(f"{path}: folder exists, is not empty and is not a database store")
        path.mkdir(parents=True, exist_ok=True)
        store = cls(path, {}, timeout=timeout)
        with store._locked():
            if not cls.exists(path):
                manifest = {
                    "format": FORMAT,
                    "version": VERSION,
                    "units": units,
                    "up_axis": up_axis,
                    "metadata": dict(metadata or {}),
                    "sequences": [],
                    "derived": {},
                }
                _atomic_write_text(path / MANIFEST, json.dumps(manifest, indent=1))
            store._manifest = cls._read_manifest(path)
        return store

    @classmethod
    def open_or_create(cls, path: str | os.PathLike, *, timeout: float = STORE_LOCK_TIMEOUT, **create_kwargs) -> Store:
        """Open the store at ``path``, creating it if there is none.

        Parameters
        ----------
        path, timeout
            As :meth:`open`.
        **create_kwargs
            ``units``, ``up_axis``, ``metadata`` for :meth:`create`; ignored when the store
            exists.

        Returns
        -------
        Store

        Raises
        ------
        StoreError, StoreLockedError
            As :meth:`open` and :meth:`create`.
        """
        if cls.exists(path):
            return cls.open(path, timeout=timeout)
        return cls.create(path, timeout=timeout, **create_kwargs)

    @staticmethod
    def _read_manifest(path: Path) -> dict[str, Any]:
        file = path / MANIFEST
        if not file.is_file():
            raise StoreError(f"{path}: not a database store (no {MANIFEST}); it may have been written halfway")
        try:
            manifest = json.loads(file.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise StoreError(f"{file}: manifest is corrupted ({exc})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise StoreError(f"{file}: not a surfanim store manifest")
        if manifest.get("version", 0) > VERSION:
            raise StoreError(f"{file}: store version {manifest['version']} is newer than this surfanim ({VERSION})")
        return manifest

    def refresh(self) -> None:
        """Re-read the manifest from disk (to see other processes' writes).

        Raises
        ------
        StoreError
            The manifest is missing or corrupted.
        """
        self._manifest = self._read_manifest(self.path)

    # -- locking ----------------------------------------------------------------------------
    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        from filelock import FileLock, Timeout

        lock = FileLock(str(self.path / ".lock"))
        try:
            lock.acquire(timeout=self.timeout)
        except Timeout:
            raise StoreLockedError(
                f"{self.path}: another process is writing this store; waited {self.timeout:g} s "
                "(try again when it finishes)"
            ) from None
        try:
            yield
        finally:
            lock.release()

    # -- manifest views ---------------------------------------------------------------------
    @property
    def manifest(self) -> dict[str, Any]:
        """A deep copy of the manifest as last read or written."""
        return json.loads(json.dumps(self._manifest))

    @property
    def entries(self) -> list[SequenceEntry]:
        """What the manifest records of each sequence, in order, as typed records."""
        return [SequenceEntry.from_dict(e) for e in self._manifest["sequences"]]

    @property
    def sequence_names(self) -> list[str]:
        """Stored sequence names, in order."""
        return [e["name"] for e in self._manifest["sequences"]]

    def hash_of(self, name: str) -> str:
        """Content hash of one stored sequence (keys caches that depend on it alone).

        Parameters
        ----------
        name : str
            A stored sequence.

        Returns
        -------
        str
            Its :func:`~surfanim.data.hashing.sequence_hash`, as recorded in the manifest.

        Raises
        ------
        UnknownSequenceError
            No stored sequence ``name``.
        """
        return self._entry(name)["hash"]

    def _entry(self, name: str) -> dict[str, Any]:
        for e in self._manifest["sequences"]:
            if e["name"] == name:
                return e
        raise self._unknown(name)

    def require(self, names: Iterable[str], *, option: str | None = None) -> None:
        """Check that every name is a stored sequence.

        Parameters
        ----------
        names : iterable of str
            Sequence names.
        option : str, optional
            The option or argument the names came from (``"--sequence"``), named in the error.

        Raises
        ------
        UnknownSequenceError
            Naming the first unknown sequence, the store and the sequences it holds.
        """
        present = set(self.sequence_names)
        for name in names:
            if name not in present:
                raise self._unknown(name, option)

    def _unknown(self, name: str, option: str | None = None) -> UnknownSequenceError:
        known = ", ".join(self.sequence_names) or "none"
        where = f"{option}: " if option else ""
        return UnknownSequenceError(f"{where}no sequence {name!r} in {self.path} (known: {known})")

    def describe(self) -> dict[str, Any]:
        """What ``surfanim info --json`` prints, from the manifest alone (no array is read).

        Returns
        -------
        dict
            ``path``, ``units``, ``up_axis``, ``shared_topology``, ``frames`` (total),
            ``sequences`` (per sequence: name, frames, vertices, faces, fps,
            consistent_topology, duration in s, bounds in m, distance in m (of the root
            trajectory), in_place (root speed below 0.05 m/s; None in a store that predates
            it), textured, character: see :func:`characters`, cyclic: declared at ingest
            (True or False; None: detected when the graph is built)) and
            ``derived`` (the kinds of cached results). See docs/formats.md.
        """
        keys = ("name", "frames", "vertices", "faces", "fps", "consistent_topology", "duration", "bounds", "distance")
        entries = self._manifest["sequences"]
        who = characters(self.entries)
        seqs = [
            # in_place: None for a store written before it was recorded (its distance is the
            # raw centroid path then; re-ingest to measure the root).
            {
                **{k: e[k] for k in keys},
                "in_place": e.get("in_place"),
                "cyclic": e.get("cyclic"),
                "textured": e.get("textured", False),
                "character": who[e["name"]],
            }
            for e in entries
        ]
        m = self._manifest
        return {
            "path": str(self.path),
            "units": m.get("units"),
            "up_axis": m.get("up_axis"),
            "shared_topology": self.shared_topology,
            "frames": sum(s["frames"] for s in seqs),
            "sequences": seqs,
            "derived": sorted(m.get("derived", {})),
        }

    @property
    def shared_topology(self) -> bool:
        """Every sequence is 4D video with one and the same connectivity."""
        tops = [e.get("topology") for e in self._manifest["sequences"]]
        return bool(tops) and None not in tops and len(set(tops)) == 1

    @property
    def content_hash(self) -> str:
        """Hash of all sequences' content hashes, in order: the input key of derived data."""
        return combine(e["hash"] for e in self._manifest["sequences"])

    # -- staging ----------------------------------------------------------------------------
    @contextlib.contextmanager
    def _staging(self) -> Iterator[Path]:
        root = self.path / ".staging"
        root.mkdir(exist_ok=True)
        tmp = root / f"{_HOST}-{os.getpid()}-{uuid.uuid4().hex[:12]}"
        tmp.mkdir()
        try:
            yield tmp
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def _commit(self, staged: dict[str, Path], change) -> None:
        """Under the lock: apply ``change(manifest)`` (which may refuse), move staged groups
        into place, replace the manifest atomically, then delete groups it no longer names.

        Group paths are content-addressed (a sequence's path holds its content hash, a derived
        result's its key), so a group already in place is identical and is kept as it is.
        """
        with self._locked():
            manifest = self._read_manifest(self.path)
            change(manifest)
            for rel, src in staged.items():
                dst = self.path / rel
                if dst.exists():
                    continue
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.rename(src, dst)
                _fsync_dir(dst.parent)
            _atomic_write_text(self.path / MANIFEST, json.dumps(manifest, indent=1))
            _fsync_dir(self.path)
            self._manifest = manifest
            self._collect_garbage(manifest)

    def _collect_garbage(self, manifest: dict[str, Any]) -> None:
        live = {e["path"] for e in manifest["sequences"]} | {e["path"] for e in manifest["derived"].values()}
        for sub in ("sequences", "derived"):
            folder = self.path / sub
            if folder.is_dir():
                for child in folder.iterdir():
                    if f"{sub}/{child.name}" not in live:
                        shutil.rmtree(child, ignore_errors=True)
        staging = self.path / ".staging"
        if staging.is_dir():  # leftovers of processes of this host that died mid-write
            for child in staging.iterdir():
                host, _, pid = child.name.rpartition("-")[0].rpartition("-")  # HOST-PID-UNIQUE
                if host == _HOST and pid.isdigit() and not pid_alive(int(pid)):
                    shutil.rmtree(child, ignore_errors=True)

    # -- sequences --------------------------------------------------------------------------
    def write_sequences(
        self, sequences: Iterable[MeshSequence], *, replace: bool = False, derived: Iterable[DerivedWrite] = ()
    ) -> None:
        """Add sequences in one atomic step; nothing is written when any is refused.

        New names are appended to the store's order; a replaced sequence keeps its place.

        Parameters
        ----------
        sequences : iterable of MeshSequence
            The sequences, with distinct names.
        replace : bool
            Replace stored sequences of the same names instead of refusing them.
        derived : iterable of DerivedWrite
            Results that belong with these sequences (a capture the user supplied with them),
            filled first and committed in the same step: an exception while filling one
            writes neither them nor the sequences.

        Raises
        ------
        InvalidMeshError
            Two of ``sequences`` share a name, or (without ``replace``) a name is already
            stored.
        StoreLockedError
            Another process held the lock for ``timeout`` seconds.
        """
        sequences = list(sequences)
        names = [s.name for s in sequences]
        dupes = {n for n in names if names.count(n) > 1}
        if dupes:
            raise InvalidMeshError(f"duplicate sequence names in one ingest: {', '.join(sorted(dupes))}")
        if not replace:
            clash = [n for n in names if n in self.sequence_names]
            if clash:
                raise InvalidMeshError(
                    f"{self.path}: sequence {clash[0]!r} already exists (use another --name or --replace)"
                )
        with self._staging() as tmp:
            staged: dict[str, Path] = {}
            entries = []
            for seq in sequences:
                digest = sequence_hash(seq)
                rel = f"sequences/{_safe_id(seq.name)}-{digest[:12]}"
                _write_sequence_group(tmp / rel.replace("/", "_"), seq)
                staged[rel] = tmp / rel.replace("/", "_")
                entries.append(_sequence_entry(seq, rel, digest))
            results = {}
            for i, d in enumerate(derived):
                rel, entry = self._fill_derived(
                    tmp / f"derived{i}", d.kind, {**d.params, "algorithm": d.version}, d.inputs, d.compute
                )
                staged[rel] = tmp / f"derived{i}"
                results[d.kind] = entry

            def change(manifest):
                present = [e["name"] for e in manifest["sequences"]]
                if not replace:
                    clash = [e["name"] for e in entries if e["name"] in present]
                    if clash:
                        raise InvalidMeshError(f"{self.path}: sequence {clash[0]!r} already exists")
                by_name = {e["name"]: e for e in manifest["sequences"]}
                for e in entries:
                    by_name[e["name"]] = e
                order = present + [e["name"] for e in entries if e["name"] not in present]
                manifest["sequences"] = [by_name[n] for n in order]
                manifest["derived"].update(results)

            self._commit(staged, change)

    def remove_sequences(self, names: Iterable[str]) -> None:
        """Remove sequences in one atomic step (their groups are deleted afterwards).

        Parameters
        ----------
        names : iterable of str
            Stored sequence names.

        Raises
        ------
        UnknownSequenceError
            A name is not stored; nothing is removed.
        StoreLockedError
            Another process held the lock for ``timeout`` seconds.
        """
        names = set(names)
        for n in names:
            self._entry(n)

        def change(manifest):
            manifest["sequences"] = [e for e in manifest["sequences"] if e["name"] not in names]

        self._commit({}, change)

    def update_metadata(self, metadata: dict[str, Any]) -> None:
        """Merge ``metadata`` into the database metadata (top-level keys replaced).

        Parameters
        ----------
        metadata : dict
            JSON-serialisable values (numpy scalars and arrays are converted).

        Raises
        ------
        TypeError
            A value is not JSON-serialisable.
        StoreLockedError
            Another process held the lock for ``timeout`` seconds.
        """

        def change(manifest):
            manifest["metadata"].update(json.loads(canonical_json(metadata)))

        self._commit({}, change)

    def load_sequence(self, name: str, *, verify: bool = True) -> MeshSequence:
        """Read and validate one stored sequence.

        Parameters
        ----------
        name : str
            A stored sequence.
        verify : bool
            Check its content hash against the manifest's.

        Returns
        -------
        MeshSequence

        Raises
        ------
        UnknownSequenceError
            No stored sequence ``name``.
        StoreError
            Its group is missing, damaged, invalid, or (with ``verify``) does not match its
            recorded hash.
        """
        entry = self._entry(name)
        group_path = self.path / entry["path"]
        try:
            seq = _read_sequence_group(group_path)
        except (InvalidMeshError, StoreError) as exc:
            raise StoreError(f"{group_path}: {exc}") from None
        except Exception as exc:  # zarr/numcodecs raise many types on damaged chunks
            raise StoreError(f"{group_path}: sequence {name!r} cannot be read ({type(exc).__name__}: {exc})") from None
        if verify and sequence_hash(seq) != entry["hash"]:
            raise StoreError(
                f"{group_path}: sequence {name!r} does not match its recorded content hash "
                "(damaged, or written halfway)"
            )
        return seq

    def frames(self, name: str) -> StoredFrames:
        """One stored sequence's frames, each read from disk when asked for: a pass over a
        long capture holds one frame at a time, not the sequence (its content hash is not
        checked: that needs every frame; :meth:`load_sequence` checks it).

        Raises
        ------
        UnknownSequenceError
            No stored sequence ``name``.
        StoreError
            Its group is missing or not a sequence.
        """
        import zarr

        entry = self._entry(name)
        path = self.path / entry["path"]
        try:
            g = zarr.open_group(str(path), mode="r")
            attrs: dict[str, Any] = dict(g.attrs)
            packed = attrs["layout"] == "per-frame"
            offsets = (np.asarray(g["vertex_offsets"]), np.asarray(g["face_offsets"])) if packed else (None, None)
            faces = g["faces"] if packed else np.asarray(g["faces"])
            return StoredFrames(
                name, float(attrs["fps"]), attrs.get("metadata", {}), int(entry["frames"]), not packed,
                g["vertices"], faces, *offsets,
            )  # fmt: skip
        except Exception as exc:  # zarr raises many types on a damaged group
            raise StoreError(f"{path}: sequence {name!r} cannot be read ({type(exc).__name__}: {exc})") from None

    def load(self, *, verify: bool = True, names: Iterable[str] | None = None) -> Database:
        """The whole database (or the named sequences), validated and hash-checked.

        Parameters
        ----------
        verify : bool
            Check every sequence's content hash (see :meth:`load_sequence`).
        names : iterable of str, optional
            The sequences to load, in this order; default all, in store order.

        Returns
        -------
        Database
            With the store's units, up axis and metadata.

        Raises
        ------
        UnknownSequenceError, StoreError
            As :meth:`load_sequence`.
        """
        m = self._manifest
        wanted = list(names) if names is not None else self.sequence_names
        return Database(
            (self.load_sequence(n, verify=verify) for n in wanted),
            units=m.get("units", UNITS),
            up_axis=m.get("up_axis", UP_AXIS),
            metadata=m.get("metadata", {}),
        )

    # -- derived data -----------------------------------------------------------------------
    def stage(
        self,
        kind: str,
        params: dict[str, Any],
        inputs: Iterable[str],
        version: int,
        compute: Callable[[Any], None],
        *,
        replace: bool = False,
    ) -> StageResult:
        """The cached result of one stage, computed and stored first if there is none.

        Every derived result (histograms, similarity, transitions, ground steps, parametric
        spaces, captures) goes through here: the result is keyed by ``kind``, ``params``,
        ``version`` and ``inputs``, so a change to any of them computes anew and an unchanged
        rerun reads the stored group. Data the user supplies rather than the store computes
        (a capture's images) is written with ``replace=True`` and read with :meth:`cached`.

        Parameters
        ----------
        kind : str
            The result's name in the manifest (one result per kind is kept).
        params : dict
            JSON-serialisable parameters of the computation.
        inputs : iterable of str
            Content hashes or stage keys the result depends on (e.g. ``[store.content_hash]``,
            or the ``key`` of the stage it reads).
        version : int
            The algorithm's version: bump it when the computation changes, so results of
            older code are never reused.
        compute : callable
            ``compute(group)`` fills a fresh zarr group (arrays, attrs). An exception inside
            it stores nothing.
        replace : bool
            Compute and store even when a result with this key is stored (for data that
            carries new content under the same key).

        Returns
        -------
        StageResult
            ``group`` (read-only zarr group), ``key`` (to pass on as the next stage's input),
            ``cached`` and ``seconds``.

        Raises
        ------
        StoreError
            Another writer replaced the result while it was written.
        StoreLockedError
            Another process held the lock for ``timeout`` seconds.
        """
        inputs = list(inputs)
        keyed = {**params, "algorithm": version}
        key = self.derived_key(kind, keyed, inputs)
        start = time.perf_counter()
        group = None if replace else self._find_derived(kind, keyed, inputs)
        cached = group is not None
        if group is None:
            seen = self._manifest["derived"].get(kind)  # absent, of other parameters, or damaged
            with self._write_derived(kind, keyed, inputs, keep_other=False if replace else seen) as g:
                compute(g)
            # Its checksums were taken from these very files a moment ago: no second hashing pass.
            group = self._find_derived(kind, keyed, inputs, verify=False)
            if group is None:  # another writer replaced it at once: ours was complete, read it back
                raise StoreError(f"{self.path}: the {kind} result was replaced while it was written; run again")
        return StageResult(kind, group, key, cached, time.perf_counter() - start)

    def cached(self, kind: str, params: dict[str, Any], inputs: Iterable[str], version: int):
        """The stored group of a :meth:`stage` with this key, or None.

        For readers that must not compute: a stage whose inputs only the user can supply.

        Parameters
        ----------
        kind, params, inputs, version
            As :meth:`stage`.

        Returns
        -------
        zarr.Group or None
            Read-only; None when no result of ``kind`` has this key.

        Raises
        ------
        StoreError
            The stored result is damaged (a file missing or changed since it was written):
            what the user supplied cannot be computed again, so it is not silently dropped.
        """
        return self._find_derived(kind, {**params, "algorithm": version}, inputs, damaged="raise")

    @staticmethod
    def derived_key(kind: str, params: dict[str, Any], inputs: Iterable[str]) -> str:
        """The key of a derived result: a hash of its kind, parameters and inputs.

        Parameters
        ----------
        kind : str
            The result's kind.
        params : dict
            JSON-serialisable parameters (:meth:`stage` passes them with the algorithm
            version added as ``"algorithm"``).
        inputs : iterable of str
            Input hashes or keys, in order.

        Returns
        -------
        str
            32 hex digits.
        """
        return combine(list(inputs), {"kind": kind, "params": params})

    def _find_derived(
        self,
        kind: str,
        params: dict[str, Any],
        inputs: Iterable[str],
        *,
        damaged: str = "recompute",
        verify: bool = True,
    ):
        """The zarr group of a result computed from exactly these parameters and inputs,
        or ``None``.

        Every file of the group is checked against the checksums written with it, so a lost
        chunk or an edited value is never served: with ``damaged="recompute"`` a damaged
        result is reported in one line on stderr and treated as missing; with ``"raise"`` it
        raises :class:`StoreError`.
        """
        import zarr

        key = self.derived_key(kind, params, inputs)
        entry = self._manifest["derived"].get(kind)
        if entry is None or entry["key"] != key:
            return None
        path = self.path / entry["path"]
        problem = _damage(path, entry.get("checksums")) if verify else (None if path.is_dir() else "missing")
        if problem is not None:
            if damaged == "raise":
                raise StoreError(f"{path}: the stored {kind} is damaged ({problem}); write it again")
            print(f"note: the stored {kind} result is damaged ({problem}); computing it again", file=sys.stderr)
            return None
        return zarr.open_group(str(path), mode="r")

    @contextlib.contextmanager
    def _write_derived(
        self, kind: str, params: dict[str, Any], inputs: Iterable[str], *, keep_other: dict | None | bool = False
    ):
        """Write a derived result into a fresh zarr group, committed atomically on exit.

        The previous result of the same ``kind`` is replaced (and its files deleted) only
        once the new one is complete; an exception inside the block commits nothing.

        ``keep_other`` (anything but False: the manifest entry seen before computing, or None)
        makes the first commit win: when another process committed a result of this very key
        meanwhile (an entry other than the one seen), it stands and this one is dropped, so
        two runs of one analysis on one store both succeed and neither deletes the group the
        other is reading.
        """
        inputs = list(inputs)
        key = self.derived_key(kind, params, inputs)
        with self._staging() as tmp:
            rel, entry, group = self._open_derived(tmp / "group", kind, params, inputs)
            yield group
            entry["checksums"] = _write_checksums(tmp / "group")

            def change(manifest):
                current = manifest["derived"].get(kind)
                if keep_other is not False and current is not None and current["key"] == key and current != keep_other:
                    return  # another writer's result of this key came first: it stands, ours is collected
                manifest["derived"][kind] = entry

            self._commit({rel: tmp / "group"}, change)

    def _open_derived(self, group_path: Path, kind: str, params: dict[str, Any], inputs: list[str]):
        """A fresh zarr group at ``group_path`` for a result of this key, with its manifest
        entry (checksums still to be taken once it is filled) and its place in the store."""
        import zarr

        key = self.derived_key(kind, params, inputs)
        group = zarr.open_group(str(group_path), mode="w")
        group.attrs.update({"kind": kind, "params": json.loads(canonical_json(params)), "inputs": inputs})
        # A fresh path each time: a damaged group of the same key is replaced, not kept.
        rel = f"derived/{_safe_id(kind)}-{key[:16]}-{uuid.uuid4().hex[:8]}"
        entry = {
            "kind": kind,
            "key": key,
            "params": json.loads(canonical_json(params)),
            "inputs": inputs,
            "path": rel,
            "checksums": None,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        return rel, entry, group

    def _fill_derived(self, group_path: Path, kind: str, params: dict[str, Any], inputs, compute):
        """Open, fill (``compute(group)``) and checksum one result in staging: its place and entry."""
        rel, entry, group = self._open_derived(group_path, kind, params, list(inputs))
        compute(group)
        entry["checksums"] = _write_checksums(group_path)
        return rel, entry


# The per-file checksums of a derived group, written beside its chunks; the manifest holds
# this file's own hash, so neither can change unnoticed.
CHECKSUMS = "checksums.json"


def _file_digest(path: Path) -> str:
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_checksums(group: Path) -> str:
    """Write ``CHECKSUMS`` for every file (chunk, metadata) of ``group``; returns its digest."""
    table = {p.relative_to(group).as_posix(): _file_digest(p) for p in sorted(group.rglob("*")) if p.is_file()}
    (group / CHECKSUMS).write_text(canonical_json(table))
    return _file_digest(group / CHECKSUMS)


def _damage(group: Path, digest: str | None) -> str | None:
    """What is wrong with a stored derived group (a missing or changed file), or None."""
    table_path = group / CHECKSUMS
    if digest is None:
        return "written without checksums by an older version"
    if not table_path.is_file() or _file_digest(table_path) != digest:
        return f"{CHECKSUMS} missing or changed"
    table = json.loads(table_path.read_text())
    for rel, want in table.items():
        p = group / rel
        if not p.is_file():
            return f"{rel} missing"
        if _file_digest(p) != want:
            return f"{rel} changed"
    return None


@dataclass(frozen=True)
class StageResult:
    """What :meth:`Store.stage` returns: the stored group of a stage and how it was had.

    Attributes
    ----------
    kind : str
        The stage's kind.
    group : zarr.Group
        The stored result, read-only.
    key : str
        The result's key: the input of the stages that read it.
    cached : bool
        Read from the store rather than computed.
    seconds : float
        Wall time the stage took (reading or computing and storing).
    """

    kind: str
    group: Any  # zarr.Group, read-only
    key: str  # the result's key: the input of the stages that read it
    cached: bool  # read from the store rather than computed
    seconds: float


@dataclass(frozen=True)
class DerivedWrite:
    """A result to commit together with sequences (:meth:`Store.write_sequences`): what
    :meth:`Store.stage` takes, for data that must not exist without them.

    Attributes
    ----------
    kind, params, inputs, version, compute
        As :meth:`Store.stage`; ``inputs`` may hold the content hashes of the sequences being
        written (:func:`~surfanim.data.hashing.sequence_hash`).
    """

    kind: str
    params: dict[str, Any]
    inputs: list[str]
    version: int
    compute: Callable[[Any], None]


def topology_hash(seq: MeshSequence) -> str | None:
    """Hash of a 4D sequence's connectivity: equal hashes mean the sequences can be blended.

    Parameters
    ----------
    seq : MeshSequence

    Returns
    -------
    str or None
        32 hex digits over the vertex count and faces; None for 3D video.
    """
    from surfanim.data.hashing import hash_arrays

    return hash_arrays([seq.n_vertices, seq.faces]) if seq.consistent_topology else None


#: 3D-video sequences are one performer while their heights differ by less than this factor.
CHARACTER_HEIGHT_RATIO = 1.15


def characters(entries) -> dict[str, str]:
    """Which character (performer) each sequence shows, from the manifest alone.

    4D video: one character per connectivity (the ``topology`` hash): a tracked mesh is one
    body. 3D video (a mesh per frame, no shared connectivity): sequences sorted by height
    (a frame's own vertical extent, the median frame's: a jump does not make the performer
    taller; the bounds' extent in stores that predate it) form one character while each is within
    ``CHARACTER_HEIGHT_RATIO`` of the previous one; a different person is usually a
    different height, and a shape test on the meshes themselves would need their arrays.

    Parameters
    ----------
    entries : list of SequenceEntry
        The sequences (their ``name``, ``topology`` and ``height`` are read: any records with
        those attributes).

    Returns
    -------
    dict of str to str
        Sequence name -> ``"c1"``, ``"c2"``, ... numbered in order of first appearance.
    """
    key: dict[str, Any] = {}
    for e in entries:
        if e.topology:
            key[e.name] = ("mesh", e.topology)

    def body(e) -> float:  # the performer's height in a pose; the bounds' in older stores
        h = getattr(e, "body_height", None)
        return e.height if h is None else h

    group, last = 0, None
    for e in sorted((e for e in entries if not e.topology), key=body):
        height = max(body(e), 1e-9)
        if last is None or height > last * CHARACTER_HEIGHT_RATIO:
            group += 1
        last = height
        key[e.name] = ("height", group)
    labels: dict[Any, str] = {}
    for e in entries:
        labels.setdefault(key[e.name], f"c{len(labels) + 1}")
    return {e.name: labels[key[e.name]] for e in entries}


def _sequence_entry(seq: MeshSequence, rel: str, digest: str) -> dict[str, Any]:
    """The manifest entry: enough to answer ``info`` without reading any array."""
    from surfanim.tolerances import IN_PLACE_SPEED

    bounds = seq.bounds()
    distance = seq.distance_travelled()
    return {
        "name": seq.name,
        "path": rel,
        "hash": digest,
        "frames": seq.n_frames,
        "vertices": seq.n_vertices,
        "faces": seq.n_faces,
        "fps": seq.fps,
        "duration": seq.duration,
        "consistent_topology": seq.consistent_topology,
        "topology": topology_hash(seq),
        "bounds": bounds.round(6).tolist(),
        # Root distance (the centroid averaged over about a cycle): in-place clips travel ~0 m.
        "distance": round(distance, 6),
        "in_place": distance / seq.duration < IN_PLACE_SPEED,
        # Declared by the user (ingest --cyclic / --acyclic); absent: detected by the graph.
        **({"cyclic": bool(seq.metadata["cyclic"])} if seq.metadata.get("cyclic") is not None else {}),
        "textured": seq.texture is not None,
        "colors": seq.colors is not None,
        # A frame's own height (the median frame's): the bounds' extent grows with a jump.
        "body_height": round(float(np.median(np.diff(seq.frame_bounds()[:, :, 1], axis=1))), 6),
    }


@dataclass(frozen=True)
class StoredFrames:
    """A stored sequence read a frame at a time (:meth:`Store.frames`): the name, fps,
    metadata and frame count, and ``frame_vertices(f)`` / ``frame_faces(f)`` as
    :class:`~surfanim.data.sequence.MeshSequence` has them, each read from disk."""

    name: str
    fps: float
    metadata: dict
    n_frames: int
    consistent_topology: bool
    vertices: Any = field(repr=False)
    faces: Any = field(repr=False)
    vertex_offsets: np.ndarray | None = field(default=None, repr=False)
    face_offsets: np.ndarray | None = field(default=None, repr=False)

    def frame_vertices(self, i: int) -> np.ndarray:
        """Frame ``i``'s vertices ``(V_i, 3) float32``."""
        if self.vertex_offsets is None:
            return np.asarray(self.vertices[i])
        return np.asarray(self.vertices[self.vertex_offsets[i] : self.vertex_offsets[i + 1]])

    def frame_faces(self, i: int) -> np.ndarray:
        """Frame ``i``'s triangles ``(T_i, 3) int32``, indexing its own vertices."""
        if self.face_offsets is None:
            return self.faces
        return np.asarray(self.faces[self.face_offsets[i] : self.face_offsets[i + 1]])


def _write_sequence_group(path: Path, seq: MeshSequence) -> None:
    import zarr

    shared = seq.consistent_topology
    g = zarr.open_group(str(path), mode="w")
    g.attrs.update(
        {
            "name": seq.name,
            "fps": seq.fps,
            "layout": "shared" if shared else "per-frame",
            "metadata": json.loads(canonical_json(seq.metadata)),
        }
    )

    def put(name: str, data: np.ndarray, chunks=None) -> None:
        if isinstance(data, np.ndarray):
            g.create_array(name, data=data, chunks=chunks if chunks is not None else "auto")
            return
        # Held on disk (a synthesis streams its frames): copied a chunk row at a time.
        arr = g.create_array(name, shape=data.shape, dtype=data.dtype, chunks=chunks or data.chunks)
        rows = arr.chunks[0] * max(1, SLAB_BYTES // max(1, arr.chunks[0] * int(np.prod(data.shape[1:])) * 4))
        for start in range(0, data.shape[0], rows):
            arr[start : start + rows] = data[start : start + rows]

    # 4D video is chunked by frames; packed 3D video (with its offsets) is written as it is held.
    put("vertices", seq.vertices, (min(seq.n_frames, STORE_FRAME_CHUNK),) + seq.vertices.shape[1:] if shared else None)
    for name in ("faces", "colors", "vertex_offsets", "face_offsets", "uv", "uv_faces", "texture"):
        value = getattr(seq, name)
        if value is not None:
            put(name, value)


def _read_sequence_group(path: Path) -> MeshSequence:
    import zarr

    if not path.is_dir():
        raise StoreError("group is missing (store written halfway?)")
    g = zarr.open_group(str(path), mode="r")
    attrs: dict[str, Any] = dict(g.attrs)
    keys = set(g.array_keys())

    def get(name):
        return np.asarray(g[name]) if name in keys else None

    layout = attrs.get("layout")
    if layout not in ("shared", "per-frame"):
        raise StoreError(f"unknown sequence layout {layout!r}")
    per_frame = layout == "per-frame"
    if per_frame and not keys.issuperset(("vertex_offsets", "face_offsets")):
        raise StoreError("per-frame sequence group without its vertex_offsets and face_offsets")
    return MeshSequence(  # packed 3D video is read as it is stored, not split into frames
        name=attrs["name"],
        vertices=get("vertices"),
        faces=get("faces"),
        fps=attrs["fps"],
        uv=get("uv"),
        uv_faces=get("uv_faces"),
        texture=get("texture"),
        colors=get("colors"),
        metadata=attrs.get("metadata", {}),
        vertex_offsets=get("vertex_offsets") if per_frame else None,
        face_offsets=get("face_offsets") if per_frame else None,
    )


def save_database(db: Database, path: str | os.PathLike, *, replace: bool = True) -> Store:
    """Write a whole :class:`Database` to a store (created if needed).

    Parameters
    ----------
    db : Database
        Its units, up axis and metadata go to a new store; into an existing one only its
        metadata is merged.
    path : str or PathLike
        The store folder.
    replace : bool
        Replace stored sequences of the same names (else they are an error).

    Returns
    -------
    Store
        The store written.

    Raises
    ------
    StoreError
        ``path`` is neither a store nor an empty folder, or its manifest is corrupted.
    InvalidMeshError
        Without ``replace``, a sequence name is already stored.
    StoreLockedError
        Another process held the lock too long.

    Examples
    --------
    >>> import tempfile, surfanim
    >>> db = surfanim.build_studio(n_vertices=2000, motions=["stand"])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     store = surfanim.save_database(db, tmp + "/db")
    ...     back = surfanim.load_database(tmp + "/db")  # hash-checked
    >>> back.names == db.names and bool((back["stand"].vertices == db["stand"].vertices).all())
    True
    """
    store = Store.open_or_create(path, units=db.units, up_axis=db.up_axis, metadata=db.metadata)
    if db.metadata:
        store.update_metadata(db.metadata)
    store.write_sequences(db, replace=replace)
    return store


def load_database(path: str | os.PathLike, *, verify: bool = True) -> Database:
    """Read the whole database of a store.

    Parameters
    ----------
    path : str or PathLike
        The store folder.
    verify : bool
        Check every sequence's content hash.

    Returns
    -------
    Database

    Raises
    ------
    StoreError
        ``path`` is not a readable store, or a sequence is damaged.
    """
    return Store.open(path).load(verify=verify)
