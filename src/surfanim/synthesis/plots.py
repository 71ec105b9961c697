"""A picture of a synthesized motion: the ground trajectory seen from above, one colour per
segment, transitions marked, and the velocity jump along time against the motion's own."""

from __future__ import annotations

from pathlib import Path

import numpy as np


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
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.2, 1]})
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
    # Equal scales, but never squeezed to a sliver when the path runs straight.
    cx, cz = centroids[:, 0], centroids[:, 2]
    span = max(np.ptp(cx), np.ptp(cz), 1.0) / 2 + 0.3
    ax.set_xlim(cx.mean() - span, cx.mean() + span)
    ax.set_ylim(cz.mean() - span, cz.mean() + span)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("ground trajectory (from above); triangles: blended transitions")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    ax2.plot(velocity_changes, color="0.3", lw=1)
    for t in quality["velocity_jump"]["transitions"]:
        L = max(t["L_blend"], 1)
        ax2.axvspan(t["output_frame"] - L, t["output_frame"] + L, color="tab:orange", alpha=0.3)
    base = quality["velocity_jump"]["baseline_p95"]
    if base is not None:
        ax2.axhline(base, color="tab:blue", ls="--", label="95th percentile outside transitions")
        ax2.legend(fontsize=8)
    ax2.set_xlabel("output frame")
    ax2.set_ylabel("velocity change (m/s per frame, RMS over vertices)")
    ax2.set_title("smoothness: blend windows shaded")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
