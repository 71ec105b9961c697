"""Defaults and tolerances, documented once (like trimesh's ``tol``)."""

#: Frames per second when a source does not say (the chapter's capture rate).
DEFAULT_FPS = 25.0

#: Canonical units and orientation of a database: metres, y up, ground at y = 0.
UNITS = "m"
UP_AXIS = "y"

#: Two frames "share connectivity" only if their face arrays are identical.
#: Vertex positions of a capture are float32; coordinates beyond this magnitude
#: (metres) are treated as corrupt rather than as a very large performer.
MAX_ABS_COORDINATE = 1.0e6

#: The smallest mesh taken for a performer, metres: smaller is a scale error (a mesh collapsed to a point).
MIN_EXTENT = 1.0e-4

#: The highest frame rate taken, frames per second (high-speed capture stays below it).
MAX_FPS = 10000.0

#: The most bytes of frames read at once where frames are walked through (hashing, checks,
#: copies, bounds): frames held on disk never come into memory whole.
SLAB_BYTES = 16 << 20

#: Chunk size of frames along the time axis in the store: one chunk holds this many frames.
STORE_FRAME_CHUNK = 16

#: Seconds a writer waits for another process's lock on a store before giving up.
STORE_LOCK_TIMEOUT = 30.0

#: Seconds of the window over which the root trajectory averages the surface centroid
#: (``surfanim.data.geometry.root_steps``): about one gait cycle (walks 1.0-1.2 s, runs
#: 0.6-0.8 s), so the sway of a cycle cancels and an in-place clip travels ~0 m.
ROOT_WINDOW_S = 1.2

#: Root speed (m/s, distance over duration) below which a sequence is "in place".
IN_PLACE_SPEED = 0.05

#: Bytes of per-triangle decompositions (rotations and stretches of the input meshes) a
#: non-linear blender keeps for repeated blends of the same meshes, least recently used
#: dropped first: ~4 MB per pair of 10k-vertex meshes, so about 16 pairs.
BLEND_CACHE_BYTES = 64 << 20

#: A transition is a hard change (flagged in the synthesis report, and warned) when its
#: velocity jump exceeds this many times the motion's own 95th percentile outside every
#: window. A blend of two well-matched frames stays near 1x (the loop of a one-cycle run: 1.1x);
#: a cut between a run's poses was 5.4x, the Idle -> Walk cut 35x.
JUMP_FLAG_FACTOR = 3.0
