"""One exception hierarchy for the whole package.

The command line turns any :class:`SurfanimError` into one line on stderr and a non-zero
exit; everything else is a bug and keeps its traceback.
"""


class SurfanimError(Exception):
    """Base of every error surfanim raises on purpose."""


class InvalidMeshError(SurfanimError, ValueError):
    """A mesh or sequence is malformed: bad file, NaN coordinates, indices out of range, ..."""


class TopologyMismatchError(InvalidMeshError):
    """Meshes that must share one connectivity do not."""


class DuplicateSequenceError(InvalidMeshError):
    """Two sequences of one database share a name."""


class InputError(SurfanimError, ValueError):
    """A path, option or argument the user gave cannot be used."""


class MemoryLimitError(InputError):
    """A computation would need more memory than the machine has: refused before it starts,
    with the figure and the option that lowers it."""


class StoreError(SurfanimError):
    """A database store is missing, incomplete or corrupted."""


class StoreLockedError(StoreError):
    """Another process is writing the store."""


class ParameterError(InputError):
    """A parameter's value is out of range.

    Parameters
    ----------
    message : str
        What is wrong, naming the parameters as in Python.
    *names : str
        The parameters the message mentions.

    Attributes
    ----------
    names : tuple of str
        The parameters the message mentions, spelled as in Python (``L_min``); the command
        line prints them as its options (``--L-min``).
    """

    def __init__(self, message: str, *names: str):
        super().__init__(message)
        self.names = names


class UnknownSequenceError(InputError, KeyError):
    """A sequence name that is not in the database or store.

    Also a ``KeyError``, as a missing key of a mapping is.
    """

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class OutputError(SurfanimError):
    """An output could not be written whole (a full disk, a write error): the previous file
    at that path, if any, is kept."""


class RenderError(SurfanimError):
    """No OpenGL context could be created, or the video could not be written."""


class NoPathError(SurfanimError):
    """No path through the graph joins two key-frames."""


class FrameRateMismatchError(InputError):
    """Sequences of different frame rates where one rate is needed (a database's motion
    graph, parametric spaces, a blend)."""
