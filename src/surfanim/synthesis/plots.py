"""A picture of a synthesized motion: the ground trajectory seen from above, one colour per
segment, transitions marked, the velocity jump along time against the motion's own, and a
timeline of the segments (which sequence, which source frames) along the output frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from surfanim.wording import plural

#: The narrowest trajectory panel, metres: below it the centimetres of sway of an in-place
#: motion would be magnified into noise.
MIN_SPAN = 0.1

#: A path whose ground extent is below this (metres) is called in place in the picture.
IN_PLACE_SPAN = 0.5


def _timeline(ax, segments: list, offsets: np.ndarray, names: list[str], cmap, transitions: list) -> None:
    """The segments as coloured bars along the output frames, each labelled with its sequence
    and source frames where it is wide enough, transitions as black ticks."""
    total = int(offsets[-1])
    for k, seg in enumerate(segments):
        a, n = int(offsets[k]), int(seg.n_frames)
        ax.barh(0, n, left=a, height=0.8, color=cmap(names.index(seg.sequence) % 10), edgecolor="white")
        label = f"{seg.sequence} {seg.start}-{seg.end}"
        if n >= total * len(label) / 140:  # about what fits at this width
            ax.text(a + n / 2, 0, label, ha="center", va="center", fontsize=7, color="white", clip_on=True)
    for t in transitions:
        ax.axvline(t["output_frame"], color="black", lw=0.8)
    ax.set_xlim(0, total)
    ax.set_ylim(-0.5, 0.5)
    ax.set_yticks([])
    ax.set_xlabel(f"output frame: {plural(len(segments), 'segment')} (sequence, source frames); ticks: transitions")


def plot_synthesis(
    centroids: np.ndarray, segments: list, quality: dict, velocity_changes: np.ndarray, out: str | Path
) -> Path:
    """The picture of the module docstring, written to ``out`` (PNG).

    Parameters
    ----------
    centroids : (F, 3) float
        The output's surface centroids, metres (y up).
    segments : list of Segment
        The plan's, in play order (``sum(n_frames) == F``).
    quality, velocity_changes : dict, (F,) float
        As returned by ``quality_report``.

    Returns
    -------
    Path
        ``out``.
    """
    from surfanim.graph.plots import _plt

    plt = _plt()
    out = Path(out)
    fig = plt.figure(figsize=(12, 6.4))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.2, 1], height_ratios=[5, 1.1])
    ax, ax2 = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    timeline = fig.add_subplot(grid[1, :])
    offsets = np.concatenate([[0], np.cumsum([s.n_frames for s in segments])])
    cmap = plt.get_cmap("tab10")
    names = list(dict.fromkeys(s.sequence for s in segments))
    labelled = set()
    for k, s in enumerate(segments):
        a, b = offsets[k], min(offsets[k + 1] + 1, len(centroids))
        name = s.sequence
        ax.plot(
            centroids[a:b, 0],
            centroids[a:b, 2],
            "-",
            color=cmap(names.index(name) % 10),
            lw=2.5,
            label=None if name in labelled else name,
        )  # one legend entry per sequence
        labelled.add(name)
    for t in quality["velocity_jump"]["transitions"]:
        f = t["output_frame"]
        ax.plot(centroids[f, 0], centroids[f, 2], "k^" if t["method"] != "cut" else "rx", ms=7)
    ax.plot(centroids[0, 0], centroids[0, 2], "go", ms=9, label="start")
    ax.plot(centroids[-1, 0], centroids[-1, 2], "rs", ms=9, label="end")
    # Equal scales, fitted to the path: a path that stays in place is zoomed in on (its sway
    # fills the panel, not a dot in a metre-wide square), and a straight one is not a sliver.
    cx, cz = centroids[:, 0], centroids[:, 2]
    extent = max(np.ptp(cx), np.ptp(cz))
    span = max(extent, MIN_SPAN) / 2 * 1.15
    ax.set_xlim((cx.min() + cx.max()) / 2 - span, (cx.min() + cx.max()) / 2 + span)
    ax.set_ylim((cz.min() + cz.max()) / 2 - span, (cz.min() + cz.max()) / 2 + span)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    zoom = f"\nin place: the whole path within {100 * extent:.0f} cm, zoomed in" if extent < IN_PLACE_SPAN else ""
    ax.set_title(f"ground trajectory (from above); triangles: blended transitions{zoom}", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    _velocity_panel(ax2, quality, velocity_changes)
    _timeline(timeline, segments, offsets, names, cmap, quality["velocity_jump"]["transitions"])
    ax2.set_xlim(timeline.get_xlim())
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _velocity_panel(ax, quality: dict, velocity_changes: np.ndarray) -> None:
    """The velocity change per output frame, blend windows shaded, the baseline dashed."""
    ax.plot(velocity_changes, color="0.3", lw=1)
    for t in quality["velocity_jump"]["transitions"]:
        L = max(t["L_blend"], 1)
        ax.axvspan(t["output_frame"] - L, t["output_frame"] + L, color="tab:orange", alpha=0.3)
    base = quality["velocity_jump"]["baseline_p95"]
    if base is not None:
        ax.axhline(base, color="tab:blue", ls="--", label="95th percentile outside transitions")
        ax.legend(fontsize=8)
    ax.set_xlabel("output frame")
    ax.set_ylabel("velocity change (m/s per frame, RMS over vertices)")
    ax.set_title("smoothness: blend windows shaded")
    ax.grid(alpha=0.3)
