"""Pictures of a Surface Motion Graph: the similarity matrix with its transitions (like the
chapter's Fig. 16.4) and the graph of sequences (like Fig. 16.2), as PNG and SVG."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from surfanim.wording import plural


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def downsample(matrix, max_size: int = 1500) -> tuple[np.ndarray, int]:
    """Block-mean of an ``(N, N)`` array-like to at most ``max_size`` pixels a side.

    Parameters
    ----------
    matrix : (N, N) array-like
        numpy or zarr; read one band of rows at a time.
    max_size : int
        The largest side of the result, in pixels.

    Returns
    -------
    image : (M, M) float32
        Means of ``f x f`` blocks, M = ceil(N / f) (the last block padded by repeating the
        edge).
    f : int
        The block size, in frames.
    """
    n = matrix.shape[0]
    f = max(1, int(np.ceil(n / max_size)))
    m = -(-n // f)
    out = np.zeros((m, m), np.float32)
    # Bands of k output rows (about 8 million values, 32 MB) per read: a zarr read costs ~8 ms
    # however small, so a row at a time took 10 s for the demo's 1,283 frames.
    k = max(1, 8_000_000 // (n * f))
    for r0 in range(0, m, k):
        r1 = min(m, r0 + k)
        band = np.asarray(matrix[r0 * f : min(n, r1 * f)], dtype=np.float32)
        for r in range(r0, r1):
            rows = band[(r - r0) * f : (r - r0 + 1) * f]
            pad = (-rows.shape[1]) % f
            if pad:
                rows = np.pad(rows, ((0, 0), (0, pad)), mode="edge")
            out[r] = rows.reshape(rows.shape[0], -1, f).mean(axis=(0, 2))[:m]
    return out, f


def _nice_step(raw: float) -> int:
    """The smallest of 1, 2, 5, 10, 20, 25, 50, 100, ... that is at least ``raw``."""
    step = 1
    while True:
        for m in (1, 2, 2.5, 5):
            if m * step >= raw and (m * step) == int(m * step):
                return int(m * step)
        step *= 10


def frame_ticks(offsets: np.ndarray, max_ticks: int = 30) -> tuple[list[float], list[str]]:
    """Tick positions and labels of each sequence's own frame numbers along a stacked axis.

    Parameters
    ----------
    offsets : (S + 1,) int
        Where each sequence starts on the axis, and the total at the end.
    max_ticks : int
        About the most ticks wanted along the whole axis.

    Returns
    -------
    ticks : list of float
        Positions: the centre of frame f of sequence k is ``offsets[k] + f + 0.5``.
    labels : list of str
        The frame numbers, from 0 in every sequence; none closer than half a step to the
        next sequence's 0.
    """
    step = _nice_step(max(1.0, float(offsets[-1]) / max_ticks))
    ticks, labels = [], []
    for a, b in zip(offsets[:-1], offsets[1:], strict=True):
        for f in range(0, int(b - a), step):
            if f and b - a - f < step / 2:
                break
            ticks.append(a + f + 0.5)
            labels.append(str(f))
    return ticks, labels


def plot_similarity(dist, graph, out_dir: Path, *, name: str = "similarity") -> list[Path]:
    """The similarity matrix with the graph's transitions marked (like the chapter's Fig. 16.4).

    Parameters
    ----------
    dist : (N, N) float32 array-like
        The similarity matrix (numpy or zarr), frames in the order of ``graph.sequences``.
    graph : SurfaceMotionGraph
        Its sequences split the matrix; transitions are circles, loops crosses.
    out_dir : Path
        Folder of the pictures (made if missing).
    name : str
        File name stem.

    Returns
    -------
    list of Path
        ``NAME.png`` and ``NAME.svg``.
    """
    plt = _plt()
    img, f = downsample(dist)
    offsets = np.concatenate([[0], np.cumsum([s["frames"] for s in graph.sequences])])
    index = {s["name"]: k for k, s in enumerate(graph.sequences)}
    fig, ax = plt.subplots(figsize=(9, 8), dpi=130)
    im = ax.imshow(
        img,
        cmap="viridis_r",
        origin="upper",
        extent=(0, offsets[-1], offsets[-1], 0),
        interpolation="nearest",
        vmin=0,
        vmax=float(np.percentile(img, 98)),
    )
    for o in offsets[1:-1]:
        ax.axhline(o, color="white", lw=0.6)
        ax.axvline(o, color="white", lw=0.6)
    # Frame ticks (each sequence's own frame numbers) on the left and bottom, the sequences'
    # names on the top and right: a transition's circle can be read back as its m and n.
    ticks, labels = frame_ticks(offsets)
    ax.set_xticks(ticks, labels, fontsize=6, rotation=90 if len(ticks) > 12 else 0)
    ax.set_yticks(ticks, labels, fontsize=6)
    centres = (offsets[:-1] + offsets[1:]) / 2
    names = [s["name"] for s in graph.sequences]
    top = ax.secondary_xaxis("top")
    top.set_xticks(centres, names, rotation=90, fontsize=7)
    right = ax.secondary_yaxis("right")
    right.set_yticks(centres, names, fontsize=7)
    if graph.transitions:
        rows = [offsets[index[t.source]] + t.m for t in graph.transitions]
        # n = -1 (an end-to-start loop entering at frame 0) is drawn at frame 0 of its sequence.
        cols = [offsets[index[t.target]] + max(t.n, 0) for t in graph.transitions]
        loops = [t.is_loop for t in graph.transitions]
        ax.scatter(
            np.array(cols)[~np.array(loops)],
            np.array(rows)[~np.array(loops)],
            s=9,
            facecolors="none",
            edgecolors="red",
            linewidths=0.7,
            label="transition",
        )
        ax.scatter(
            np.array(cols)[np.array(loops)],
            np.array(rows)[np.array(loops)],
            s=12,
            marker="x",
            c="orange",
            linewidths=0.7,
            label="loop",
        )
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xlabel("frame n of the target sequence")
    ax.set_ylabel("frame m of the source sequence")
    ax.set_title(f"Shape dissimilarity c(m, n) and the {len(graph.transitions)} transitions")
    fig.colorbar(im, ax=ax, shrink=0.8, pad=0.12, label="c (rotation-invariant histogram distance)")
    fig.tight_layout()
    return _save(fig, out_dir / name)


def pair_summary(transitions) -> dict[tuple[str, str], tuple[int, float]]:
    """Per ordered pair of sequences ``(source, target)`` its transition count and cheapest cost.

    Parameters
    ----------
    transitions : iterable of Transition
        ``source``, ``target`` and ``cost`` are read.

    Returns
    -------
    dict
        ``(source, target) -> (count, best cost)``, for every pair joined at least once
        (a sequence's loops under ``(name, name)``).
    """
    out: dict[tuple[str, str], tuple[int, float]] = {}
    for t in transitions:
        n, best = out.get((t.source, t.target), (0, np.inf))
        out[(t.source, t.target)] = (n + 1, min(best, float(t.cost)))
    return out


def plot_graph(graph, out_dir: Path, *, name: str = "graph") -> list[Path]:
    """The graph of sequences (like the chapter's Fig. 16.2): every connected pair drawn.

    Sequences on a circle, one arrow per ordered pair joined by at least one transition,
    its width by how many transitions join the pair and its colour by the cheapest one;
    a sequence's loops are a ring beside it, drawn the same way. A one-sequence graph has no
    pairs: it is drawn as its loops instead, arcs over the sequence's frames from each
    loop's frame m back to its n (:func:`plot_loops`).

    Parameters
    ----------
    graph : SurfaceMotionGraph
    out_dir : Path
        Folder of the pictures (made if missing).
    name : str
        File name stem.

    Returns
    -------
    list of Path
        ``NAME.png`` and ``NAME.svg``.
    """
    if len(graph.sequences) == 1:
        return plot_loops(graph, out_dir, name=name)
    plt = _plt()
    import matplotlib.colors as mcolors

    names = [s["name"] for s in graph.sequences]
    k = len(names)
    ang = np.pi / 2 - 2 * np.pi * np.arange(k) / max(k, 1)
    pos = {n: (np.cos(a), np.sin(a)) for n, a in zip(names, ang, strict=False)}
    pairs = pair_summary(graph.transitions)
    cmap = plt.get_cmap("viridis")
    costs = [c for _, c in pairs.values()] or [0.0, 1.0]
    norm = mcolors.Normalize(vmin=min(costs), vmax=max(max(costs), min(costs) + 1e-9))
    style = _PairStyle(cmap, norm, max([n for n, _ in pairs.values()] or [1]))
    fig, ax = plt.subplots(figsize=(9.5, 9), dpi=110)
    _draw_pairs(ax, plt, pairs, pos, style)
    frames = {s["name"]: s["frames"] for s in graph.sequences}
    for n, (x, y) in pos.items():
        ax.scatter([x], [y], s=200 + 3 * min(frames[n], 400), c="white", edgecolors="black", zorder=3)
        ax.text(x * 1.3, y * 1.3, f"{n}\n{frames[n]} frames", ha="center", va="center", fontsize=8)
    _pair_keys(fig, ax, plt, style)
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.6, 1.6)
    ax.set_aspect("equal")
    ax.axis("off")
    loops = sum(t.is_loop for t in graph.transitions)
    joined = sum(a != b for a, b in pairs)
    ax.set_title(
        f"Surface Motion Graph: {plural(k, 'sequence')}, {plural(len(graph.transitions), 'transition')} "
        f"({plural(loops, 'loop')})\nall {plural(joined, 'connected pair')} drawn; rings: a sequence's loops"
    )
    fig.tight_layout()
    return _save(fig, out_dir / name)


@dataclass(frozen=True)
class _PairStyle:
    """How :func:`plot_graph` draws a pair: width by its transition count (``most`` the
    largest), colour by its cheapest cost (``norm`` over the pairs')."""

    cmap: Any
    norm: Any
    most: int

    def width(self, count: int) -> float:
        """Line width of a pair of ``count`` transitions."""
        # By the logarithm: a pair of 1 transition stays visible beside one of 40.
        return 0.5 + 2.3 * np.log1p(count) / np.log1p(self.most) if self.most > 1 else 1.5

    def colour(self, cost: float):
        """Colour of a pair whose cheapest transition costs ``cost``."""
        return self.cmap(0.85 * self.norm(cost))  # viridis' last yellows are lost on white


def _draw_pairs(ax, plt, pairs: dict, pos: dict, style: _PairStyle) -> None:
    """An arrow per ordered pair, a ring beside a sequence for its loops."""
    # The dearest first, so the cheap pairs (the ones a path takes) are drawn on top.
    for (a, b), (count, cost) in sorted(pairs.items(), key=lambda kv: -kv[1][1]):
        if a == b:
            x, y = pos[a]
            ring = plt.Circle(
                (x * 1.13, y * 1.13), 0.06, fill=False, color=style.colour(cost), lw=style.width(count), zorder=2
            )
            ax.add_patch(ring)
            continue
        (x0, y0), (x1, y1) = pos[a], pos[b]
        ax.annotate(
            "",
            xy=(x1, y1),
            xytext=(x0, y0),
            arrowprops=dict(
                arrowstyle="-|>",
                color=style.colour(cost),
                lw=style.width(count),
                alpha=0.3 + 0.6 * (1 - float(style.norm(cost))),  # the dear pairs fade behind the cheap
                shrinkA=14,
                shrinkB=14,
                connectionstyle="arc3,rad=0.12",
            ),
            zorder=1,
        )


def _pair_keys(fig, ax, plt, style: _PairStyle) -> None:
    """The colour bar of the costs and the legend of the widths."""
    import matplotlib.colors as mcolors
    from matplotlib.lines import Line2D

    cmap, norm, most = style.cmap, style.norm, style.most
    sm = plt.cm.ScalarMappable(cmap=mcolors.ListedColormap(cmap(np.linspace(0, 0.85, 256))), norm=norm)
    fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.02, label="cheapest transition of the pair (cost)")
    counts = sorted({1, max(1, most // 4), most})
    ax.legend(
        [Line2D([], [], color="0.3", lw=style.width(c)) for c in counts],
        [plural(c, "transition") for c in counts],
        title="width",
        loc="lower left",
        fontsize=8,
        frameon=False,
    )


def plot_loops(graph, out_dir: Path, *, name: str = "graph") -> list[Path]:
    """The graph of one sequence: its frames as a line, each loop an arc from frame m back to n.

    Coloured by cost (cheapest on top); an end-to-start loop (``n = -1``) arcs back to
    frame 0.

    Parameters
    ----------
    graph : SurfaceMotionGraph
        Of one sequence (others are ignored).
    out_dir : Path
        Folder of the pictures (made if missing).
    name : str
        File name stem.

    Returns
    -------
    list of Path
        ``NAME.png`` and ``NAME.svg``.
    """
    plt = _plt()
    import matplotlib.colors as mcolors
    from matplotlib.patches import Arc

    seq = graph.sequences[0]
    frames = int(seq["frames"])
    loops = [t for t in graph.transitions if t.source == seq["name"] and t.target == seq["name"]]
    fig, ax = plt.subplots(figsize=(10, 4), dpi=110)
    cmap = plt.get_cmap("viridis")
    costs = [float(t.cost) for t in loops] or [0.0]
    norm = mcolors.Normalize(vmin=min(costs), vmax=max(max(costs), min(costs) + 1e-9))
    top = 0.0
    for t in sorted(loops, key=lambda t: -t.cost):
        a, b = float(max(t.n, 0)), float(t.m)
        centre, span = (a + b) / 2, abs(b - a)
        top = max(top, span / 2)
        ax.add_patch(
            Arc((centre, 0), span, span, theta1=0, theta2=180, color=cmap(0.85 * norm(t.cost)), lw=1.6, alpha=0.9)
        )
        ax.plot([b], [0], marker="o", ms=3, color="tab:red", zorder=3)
        ax.plot([a], [0], marker="v", ms=4, color="tab:blue", zorder=3)
    ax.plot([0, frames - 1], [0, 0], color="black", lw=3, solid_capstyle="butt", zorder=2)
    ax.set_xlim(-0.03 * frames, 1.03 * frames)
    ax.set_ylim(-0.06 * max(top, 1), 1.1 * max(top, 1))
    ax.set_aspect("equal")
    ax.get_yaxis().set_visible(False)
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.set_xlabel(f"frame of {seq['name']} (dots: leave at m; triangles: enter at n)")
    sm = plt.cm.ScalarMappable(cmap=mcolors.ListedColormap(cmap(np.linspace(0, 0.85, 256))), norm=norm)
    fig.colorbar(sm, ax=ax, shrink=0.5, label="loop cost")
    cyc = f", loops end to start every {seq['cycle']} frames" if seq.get("cycle") else ""
    ax.set_title(
        f"Surface Motion Graph of one sequence: {seq['name']}, {frames} frames, "
        f"{plural(len(loops), 'loop')}{cyc}\neach arc jumps back (or ahead) from frame m to frame n"
    )
    fig.tight_layout()
    return _save(fig, out_dir / name)


def _save(fig, stem: Path) -> list[Path]:
    plt = _plt()
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    from surfanim.files import atomic_file

    for p in paths:
        with atomic_file(p) as tmp:
            fig.savefig(tmp, format=p.suffix[1:], bbox_inches="tight")
    plt.close(fig)
    return paths
