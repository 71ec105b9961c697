"""Pictures of a Surface Motion Graph: the similarity matrix with its transitions (like the
chapter's Fig. 16.4) and the graph of sequences (like Fig. 16.2), as PNG and SVG."""

from __future__ import annotations

from pathlib import Path

import numpy as np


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
    for r in range(m):
        band = np.asarray(matrix[r * f : min(n, (r + 1) * f)], dtype=np.float32)
        pad = (-band.shape[1]) % f
        if pad:
            band = np.pad(band, ((0, 0), (0, pad)), mode="edge")
        out[r] = band.reshape(band.shape[0], -1, f).mean(axis=(0, 2))[:m]
    return out, f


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
    centres = (offsets[:-1] + offsets[1:]) / 2
    names = [s["name"] for s in graph.sequences]
    ax.set_xticks(centres, names, rotation=90, fontsize=7)
    ax.set_yticks(centres, names, fontsize=7)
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
    fig.colorbar(im, ax=ax, shrink=0.8, label="c (rotation-invariant histogram distance)")
    fig.tight_layout()
    return _save(fig, out_dir / name)


def plot_graph(graph, out_dir: Path, *, name: str = "graph", keep: float = 0.35) -> list[Path]:
    """The graph of sequences (like the chapter's Fig. 16.2).

    Sequences on a circle, one arrow per ordered pair whose best transition is among the
    cheapest ``keep`` fraction of pairs (width by how cheap), loops drawn as small circles.

    Parameters
    ----------
    graph : SurfaceMotionGraph
    out_dir : Path
        Folder of the pictures (made if missing).
    name : str
        File name stem.
    keep : float
        Fraction (0..1) of the ordered pairs of distinct sequences drawn, cheapest first; 1
        or more draws them all.

    Returns
    -------
    list of Path
        ``NAME.png`` and ``NAME.svg``.
    """
    plt = _plt()
    names = [s["name"] for s in graph.sequences]
    k = len(names)
    ang = np.pi / 2 - 2 * np.pi * np.arange(k) / max(k, 1)
    pos = {n: (np.cos(a), np.sin(a)) for n, a in zip(names, ang, strict=False)}
    best: dict[tuple[str, str], float] = {}
    for t in graph.transitions:
        key = (t.source, t.target)
        best[key] = min(best.get(key, np.inf), t.cost)
    shown = len(best)
    if best and keep < 1:
        cut = float(np.quantile([c for (a, b), c in best.items() if a != b] or [0.0], keep))
        best = {k: c for k, c in best.items() if c <= cut or k[0] == k[1]}
        shown = sum(a != b for a, b in best)
    costs = np.array(list(best.values())) if best else np.array([1.0])
    lo, hi = float(costs.min()), float(costs.max()) if costs.max() > costs.min() else float(costs.min()) + 1
    fig, ax = plt.subplots(figsize=(9, 9), dpi=130)
    for (a, b), c in best.items():
        w = 0.4 + 2.6 * (hi - c) / (hi - lo)
        if a == b:
            x, y = pos[a]
            ax.add_patch(plt.Circle((x * 1.13, y * 1.13), 0.06, fill=False, color="tab:orange", lw=w))
            continue
        (x0, y0), (x1, y1) = pos[a], pos[b]
        ax.annotate(
            "",
            xy=(x1, y1),
            xytext=(x0, y0),
            arrowprops=dict(
                arrowstyle="-|>",
                color="tab:blue",
                lw=w,
                alpha=0.55,
                shrinkA=16,
                shrinkB=16,
                connectionstyle="arc3,rad=0.12",
            ),
        )
    frames = {s["name"]: s["frames"] for s in graph.sequences}
    for n, (x, y) in pos.items():
        ax.scatter([x], [y], s=300 + 4 * frames[n], c="white", edgecolors="black", zorder=3)
        ax.text(x * 1.28, y * 1.28, f"{n}\n{frames[n]} frames", ha="center", va="center", fontsize=8)
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.6, 1.6)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(
        f"Surface Motion Graph: {k} sequences, {len(graph.transitions)} transitions, "
        f"{sum(a == b for a, b in best)} sequences loop\n{shown} cheapest sequence pairs shown; "
        "thicker = cheaper"
    )
    fig.tight_layout()
    return _save(fig, out_dir / name)


def _save(fig, stem: Path) -> list[Path]:
    plt = _plt()
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    from surfanim.outputs import atomic_file

    for p in paths:
        with atomic_file(p) as tmp:
            fig.savefig(tmp, format=p.suffix[1:])
    plt.close(fig)
    return paths
