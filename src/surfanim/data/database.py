"""The database: every captured sequence of one character."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from surfanim.data.sequence import MeshSequence
from surfanim.errors import DuplicateSequenceError, UnknownSequenceError
from surfanim.tolerances import UNITS, UP_AXIS


class Database:
    """The named sequences of one character, in order, with a global frame index.

    Frames are addressed as ``(sequence name, frame)`` or, across the database, by a global
    index: sequence ``k``'s frame ``i`` is ``frame_offsets[k] + i``.

    Parameters
    ----------
    sequences : iterable of MeshSequence, optional
        Added in order with :meth:`add`.
    units : str
        Length unit of the coordinates; canonically ``"m"`` (ingest converts).
    up_axis : str
        Vertical axis; canonically ``"y"``, with the ground at y = 0.
    metadata : dict, optional
        Free JSON-serialisable information (the studio stores its ground truth here).

    Attributes
    ----------
    units, up_axis : str
        As given.
    metadata : dict
        A copy of the given metadata.

    Raises
    ------
    DuplicateSequenceError
        Two of ``sequences`` share a name.
    """

    def __init__(
        self,
        sequences: Iterable[MeshSequence] = (),
        *,
        units: str = UNITS,
        up_axis: str = UP_AXIS,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        self.units = units
        self.up_axis = up_axis
        self.metadata: dict[str, Any] = dict(metadata or {})
        self._sequences: dict[str, MeshSequence] = {}
        for seq in sequences:
            self.add(seq)

    # -- container ------------------------------------------------------------------------
    def add(self, seq: MeshSequence, *, replace: bool = False) -> None:
        """Append a sequence (or replace the one of the same name, keeping its place).

        Parameters
        ----------
        seq : MeshSequence
            The sequence to add.
        replace : bool
            Replace a sequence of the same name instead of refusing it.

        Raises
        ------
        TypeError
            ``seq`` is not a :class:`MeshSequence`.
        DuplicateSequenceError
            A sequence of that name is present and ``replace`` is False.
        """
        if not isinstance(seq, MeshSequence):
            raise TypeError(f"expected a MeshSequence, got {type(seq).__name__}")
        if seq.name in self._sequences and not replace:
            raise DuplicateSequenceError(f"sequence {seq.name!r} is already in the database")
        self._sequences[seq.name] = seq

    def __getitem__(self, name: str) -> MeshSequence:
        try:
            return self._sequences[name]
        except KeyError:
            known = ", ".join(self._sequences) or "none"
            raise UnknownSequenceError(f"no sequence {name!r} in the database (known: {known})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._sequences

    def __iter__(self) -> Iterator[MeshSequence]:
        return iter(self._sequences.values())

    def __len__(self) -> int:
        return len(self._sequences)

    @property
    def names(self) -> list[str]:
        """Sequence names, in order."""
        return list(self._sequences)

    # -- global frame index -----------------------------------------------------------------
    @property
    def frame_offsets(self) -> np.ndarray:
        """``(S + 1,) int64``: global index of each sequence's first frame, then the total."""
        counts = [s.n_frames for s in self._sequences.values()]
        return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64)

    @property
    def n_frames(self) -> int:
        """Total frame count over all sequences."""
        return int(self.frame_offsets[-1])

    def global_index(self, name: str, frame: int) -> int:
        """Global frame index of frame ``frame`` of sequence ``name``.

        Parameters
        ----------
        name : str
            Sequence name.
        frame : int
            Frame of that sequence, ``0 <= frame < n_frames`` (no negative indexing).

        Returns
        -------
        int
            ``frame_offsets[k] + frame``, ``k`` the sequence's position.

        Raises
        ------
        UnknownSequenceError
            No sequence ``name``.
        IndexError
            ``frame`` is outside the sequence.
        """
        seq = self[name]
        if not 0 <= frame < seq.n_frames:
            raise IndexError(f"frame {frame} is outside sequence {name!r} (0..{seq.n_frames - 1})")
        return int(self.frame_offsets[self.names.index(name)] + frame)

    def locate(self, index: int) -> tuple[str, int]:
        """``(sequence name, frame)`` of a global frame index.

        Parameters
        ----------
        index : int
            Global frame index, ``0 <= index < n_frames``.

        Returns
        -------
        name : str
            The sequence holding the frame.
        frame : int
            Frame index within that sequence.

        Raises
        ------
        IndexError
            ``index`` is outside the database.
        """
        offsets = self.frame_offsets
        if not 0 <= index < offsets[-1]:
            raise IndexError(f"global frame {index} is outside the database (0..{offsets[-1] - 1})")
        k = int(np.searchsorted(offsets, index, side="right") - 1)
        return self.names[k], int(index - offsets[k])

    # -- connectivity -----------------------------------------------------------------------
    @property
    def shared_topology(self) -> bool:
        """True when every sequence is 4D video with one and the same connectivity.

        This is what blending across sequences (transitions, parametric motion) needs.
        """
        seqs = list(self._sequences.values())
        if not seqs or not all(s.consistent_topology for s in seqs):
            return False
        first = seqs[0]
        return all(s.n_vertices == first.n_vertices and np.array_equal(s.faces, first.faces) for s in seqs[1:])

    def __repr__(self) -> str:
        return f"Database({len(self)} sequences, {self.n_frames} frames, shared_topology={self.shared_topology})"
