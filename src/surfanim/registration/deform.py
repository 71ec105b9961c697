"""Non-rigid fitting of a template mesh to one reconstructed frame.

Coarse to fine, as Sumner et al. (2007, "Embedded deformation") and Li et al. (2009) fit a
template to scans:

1. **Embedded deformation graph.** A few hundred nodes spread over the template; each vertex
   follows its nearest nodes (by distance *along the surface*, so a hand resting on a thigh
   does not follow the thigh), each node a rotation and a position. The fit alternates
   closest points (both ways: template to reconstruction pulls the template onto the
   surface, reconstruction to template pulls it into limbs it has not reached), a linear
   solve for the node positions with the rotations held (a small dense system: nodes x
   nodes), and each node's rotation by Procrustes over its vertices and neighbours
   (as-rigid-as-possible), from stiff to supple.
2. **Detail.** The vertices themselves move onto their closest points while keeping the
   coarse fit's Laplacian coordinates: one sparse system, factorised once per template and
   solved by back-substitution for every frame and iteration.

Closest points are kept only where the normals agree (within ``MAX_NORMAL_ANGLE``) and the
distance is below a bound that shrinks with the stiffness, so a limb is not pulled onto the
wrong side of the body.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from surfanim.registration.surface import MeshSurface, vertex_normals

__all__ = ["FitParams", "FitResult", "NodeState", "Template", "fit_frame", "make_template", "rigid_state"]

#: Nodes each vertex follows, and neighbours a node keeps rigid with.
NODES_PER_VERTEX = 4
#: Closest points whose normals differ by more than this are not correspondences, degrees.
MAX_NORMAL_ANGLE = 60.0


@dataclass(frozen=True)
class FitParams:
    """How hard and how long to fit (lengths are fractions of the template's height).

    Attributes
    ----------
    node_spacing : float
        Distance between deformation nodes.
    stiffness : tuple of float
        The rigidity weight of each coarse stage, stiff to supple.
    reach : tuple of float
        The farthest a correspondence may be at each stage.
    iterations : int
        Iterations per coarse stage.
    detail : float
        Weight of the Laplacian coordinates in the detail stage (0: no detail stage).
    detail_iterations : int
        Iterations of the detail stage.
    detail_reach : float
        The farthest a correspondence may be in the detail stage.
    """

    node_spacing: float = 0.05
    stiffness: tuple[float, ...] = (50.0, 20.0, 5.0, 1.0)
    reach: tuple[float, ...] = (0.3, 0.15, 0.06, 0.025)
    iterations: int = 5
    detail: float = 4.0
    detail_iterations: int = 2
    detail_reach: float = 0.015


@dataclass(frozen=True)
class Template:
    """A template mesh with its deformation graph and its factorised detail system.

    Attributes
    ----------
    vertices : (V, 3) float64
        The rest shape.
    faces : (T, 3) int64
    height : float
        Its extent along +y, metres: the unit of :class:`FitParams`.
    nodes : (N, 3) float64
        Node rest positions (template vertices).
    node_of : (V, K) int64
        Each vertex's nodes.
    weight : (V, K) float64
        Their weights, summing to 1.
    edges : (E, 2) int64
        Node pairs kept rigid with each other, both directions.
    laplacian : scipy.sparse.csr_matrix
        The uniform Laplacian of the template (V x V).
    params : FitParams
    """

    vertices: np.ndarray
    faces: np.ndarray
    height: float
    nodes: np.ndarray
    node_of: np.ndarray
    weight: np.ndarray
    edges: np.ndarray
    laplacian: object
    params: FitParams
    _solve_detail: object = field(repr=False, default=None)

    def detail_solve(self, rhs: np.ndarray) -> np.ndarray:
        """``(I + mu L^T L)^-1 rhs`` by the factorisation made with the template."""
        return np.column_stack([self._solve_detail(rhs[:, c]) for c in range(rhs.shape[1])])  # type: ignore[misc]


@dataclass(frozen=True)
class NodeState:
    """The deformation graph's pose: each node's rotation and position.

    Attributes
    ----------
    rotation : (N, 3, 3) float64
    position : (N, 3) float64
    """

    rotation: np.ndarray
    position: np.ndarray


@dataclass(frozen=True)
class FitResult:
    """One frame fitted.

    Attributes
    ----------
    vertices : (V, 3) float64
        The template on the frame.
    state : NodeState
        The coarse fit's node pose (where the next frames start from).
    residual_mean, residual_p95 : float
        The two-way surface distance (template to reconstruction and back), metres.
    """

    vertices: np.ndarray
    state: NodeState
    residual_mean: float
    residual_p95: float


def make_template(vertices: np.ndarray, faces: np.ndarray, params: FitParams | None = None) -> Template:
    """The template's deformation graph, skinning weights and detail factorisation.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (T, 3) int
        One connected character is best; each vertex follows nodes of its own piece.
    params : FitParams, optional

    Returns
    -------
    Template
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import factorized

    params = params or FitParams()
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    height = float(np.ptp(v[:, 1])) or float(np.ptp(v, axis=0).max())
    nodes = _node_indices(v, params.node_spacing * height)
    node_of, weight = _skinning(v, f, nodes, params.node_spacing * height)
    edges = _node_edges(node_of, len(nodes))
    lap = _uniform_laplacian(f, len(v))
    system = (sp.identity(len(v)) + params.detail * (lap.T @ lap)).tocsc()
    return Template(v, f, height, v[nodes], node_of, weight, edges, lap, params, factorized(system))


def rigid_state(template: Template, rotation: np.ndarray, translation: np.ndarray) -> NodeState:
    """The node pose of the whole template moved rigidly: ``x -> rotation @ x + translation``."""
    n = len(template.nodes)
    return NodeState(np.broadcast_to(rotation, (n, 3, 3)).copy(), template.nodes @ rotation.T + translation)


def deformed(template: Template, state: NodeState) -> np.ndarray:
    """The template's vertices under a node pose (embedded deformation), ``(V, 3)``."""
    j = template.node_of
    rel = template.vertices[:, None, :] - template.nodes[j]  # (V, K, 3)
    moved = np.einsum("vkab,vkb->vka", state.rotation[j], rel) + state.position[j]
    return np.einsum("vk,vka->va", template.weight, moved)


def fit_frame(template: Template, target_vertices: np.ndarray, target_faces: np.ndarray, start: NodeState) -> FitResult:
    """Fit the template to one reconstructed frame, from a starting node pose.

    Parameters
    ----------
    template : Template
    target_vertices : (P, 3) float
    target_faces : (Q, 3) int
        The reconstruction (any connectivity; open meshes are fine).
    start : NodeState
        Where to start: the most similar frame already fitted, turned and moved onto this
        one (:func:`rigid_state` for the first).

    Returns
    -------
    FitResult
    """
    target = MeshSurface.of(target_vertices, target_faces)
    prm, h = template.params, template.height
    state = start
    for stiffness, reach in zip(prm.stiffness, prm.reach, strict=True):
        for _ in range(prm.iterations):
            v = deformed(template, state)
            weights, goals = _correspondences(v, template.faces, target, reach * h)
            state = _solve_nodes(template, state, weights, goals, stiffness)
    coarse = deformed(template, state)
    x = coarse
    if prm.detail > 0:
        delta = template.laplacian @ coarse  # type: ignore[operator]
        for _ in range(prm.detail_iterations):
            weights, goals = _correspondences(x, template.faces, target, prm.detail_reach * h)
            # Constant unit weights keep the factorisation: where no correspondence is kept
            # the vertex's goal is where it is.
            kept = weights > 0
            goal = np.where(kept[:, None], goals, x)
            x = template.detail_solve(goal + prm.detail * (template.laplacian.T @ delta))  # type: ignore[attr-defined]
    mean, p95 = surface_residual(x, template.faces, target)
    return FitResult(x, state, mean, p95)


def surface_residual(vertices: np.ndarray, faces: np.ndarray, target: MeshSurface) -> tuple[float, float]:
    """Mean and 95th percentile of the two-way surface distance (metres): every vertex of
    each mesh to the other's surface."""
    _, d_fwd, _, _ = target.closest(vertices)
    _, d_back, _, _ = MeshSurface.of(vertices, faces).closest(target.vertices)
    d = np.concatenate([d_fwd, d_back])
    return float(d.mean()), float(np.percentile(d, 95))


def _correspondences(v: np.ndarray, faces: np.ndarray, target: MeshSurface, reach: float):
    """Per template vertex a weight and a goal: its closest point on the target (where the
    normals agree and it is within ``reach``), averaged with the target vertices whose
    nearest template vertex it is (the reverse direction)."""
    from scipy.spatial import cKDTree

    cos_max = np.cos(np.radians(MAX_NORMAL_ANGLE))
    n_v = vertex_normals(v, faces)
    q, d, tri, bary = target.closest(v, k=6)
    n_q = target.normals_at(tri, bary)
    fwd = (d < reach) & (np.einsum("ij,ij->i", n_v, n_q) > cos_max)
    weight = fwd.astype(np.float64)
    total = np.where(fwd[:, None], q, 0.0)
    # Back: each target vertex pulls its nearest template vertex.
    # Of its few nearest template vertices, the nearest whose normal agrees (the nearest
    # alone is often the other leg's).
    dist, cand = cKDTree(v).query(target.vertices, k=8)
    agree = (np.einsum("pi,pki->pk", target.normals, n_v[cand]) > cos_max) & (dist < reach)
    first = np.argmax(agree, axis=1)
    rows = np.arange(len(cand))
    near, back = cand[rows, first], agree[rows, first]
    count = np.bincount(near[back], minlength=len(v)).astype(np.float64)
    for c in range(3):
        total[:, c] += np.bincount(near[back], weights=target.vertices[back, c], minlength=len(v))
    weight += count
    goals = np.divide(total, weight[:, None], out=v.copy(), where=weight[:, None] > 0)
    return weight, goals


def _solve_nodes(template: Template, state: NodeState, weights: np.ndarray, goals: np.ndarray, stiffness: float):
    """One alternation: node positions by least squares with the rotations held, then each
    node's rotation by Procrustes."""
    import scipy.sparse as sp

    j, w = template.node_of, template.weight
    n = len(template.nodes)
    rel = template.vertices[:, None, :] - template.nodes[j]
    # v = sum_k w_k (R_k rel_k + g'_k): linear in the positions g' once the rotations are held.
    rotated = np.einsum("vk,vka->va", w, np.einsum("vkab,vkb->vka", state.rotation[j], rel))
    wt = weights
    rows = np.repeat(np.arange(len(j)), j.shape[1])
    cols, vals = j.ravel(), w.ravel()
    W = sp.csr_matrix((vals, (rows, cols)), shape=(len(j), n))
    a = (W.T @ W.multiply(wt[:, None])).toarray()
    b = W.T @ (wt[:, None] * (goals - rotated))
    # Rigidity: node k seen from node j where j's rotation puts it.
    e0, e1 = template.edges[:, 0], template.edges[:, 1]
    arm = np.einsum("eab,eb->ea", state.rotation[e0], template.nodes[e1] - template.nodes[e0])
    scale = stiffness * max(wt.sum(), 1.0) / max(len(e0), 1)
    D = sp.csr_matrix(
        (np.r_[np.ones(len(e0)), -np.ones(len(e0))], (np.r_[np.arange(len(e0)), np.arange(len(e0))], np.r_[e1, e0])),
        shape=(len(e0), n),
    )
    a += scale * (D.T @ D).toarray()
    b += scale * (D.T @ arm)
    a[np.diag_indices(n)] += 1e-9 * max(scale, 1.0)  # nodes that nothing reaches stay defined
    position = np.linalg.solve(a, b)
    # Rotations: Procrustes of each node's rest neighbourhood onto where it now is.
    cov = np.zeros((n, 9))
    target_rel = goals[:, None, :] - position[j]  # (V, K, 3)
    outer = np.einsum("vk,vka,vkb->vkab", w * wt[:, None], target_rel, rel).reshape(-1, 9)
    for c in range(9):
        cov[:, c] += np.bincount(j.ravel(), weights=outer[:, c], minlength=n)
    edge_outer = np.einsum("ea,eb->eab", position[e1] - position[e0], template.nodes[e1] - template.nodes[e0])
    for c in range(9):
        cov[:, c] += scale * np.bincount(e0, weights=edge_outer.reshape(-1, 9)[:, c], minlength=n)
    u, _, vt = np.linalg.svd(cov.reshape(n, 3, 3))
    flip = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= flip[:, None]
    return NodeState(u @ vt, position)


def _node_indices(v: np.ndarray, spacing: float) -> np.ndarray:
    """Template vertices spread about ``spacing`` apart: the vertex nearest the mean of each
    occupied cell of a grid of that spacing."""
    cell = np.floor((v - v.min(axis=0)) / spacing).astype(np.int64)
    _, inverse = np.unique(cell, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    counts = np.bincount(inverse)
    means = np.stack([np.bincount(inverse, weights=v[:, c]) for c in range(3)], axis=1) / counts[:, None]
    d = np.linalg.norm(v - means[inverse], axis=1)
    order = np.lexsort((d, inverse))
    first = np.r_[True, inverse[order][1:] != inverse[order][:-1]]
    return np.sort(order[first])


def _skinning(v: np.ndarray, f: np.ndarray, nodes: np.ndarray, spacing: float):
    """Each vertex's ``NODES_PER_VERTEX`` nearest nodes along the surface and their weights
    ``(1 - d / d_max)^2`` (Sumner et al.), normalised."""
    from scipy.sparse.csgraph import dijkstra

    k = min(NODES_PER_VERTEX, len(nodes))
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    import scipy.sparse as sp

    graph = sp.csr_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(v), len(v)))
    geo = dijkstra(graph, directed=False, indices=nodes, limit=4.0 * spacing)  # (N, V), inf beyond
    # A vertex no node reaches along the surface (a small separate piece) follows the nearest
    # nodes in space.
    unreached = ~np.isfinite(geo).any(axis=0)
    if unreached.any():
        euclid = np.linalg.norm(v[None, unreached] - v[nodes][:, None], axis=2)
        geo[:, unreached] = euclid
    geo = np.where(np.isfinite(geo), geo, 1e9)
    near = np.argsort(geo, axis=0)[: k + 1].T  # (V, k + 1)
    d = np.take_along_axis(geo.T, near, axis=1)
    d_max = np.maximum(d[:, -1:], 1e-12)
    w = (1 - d[:, :k] / d_max) ** 2 + 1e-6
    return near[:, :k], w / w.sum(axis=1, keepdims=True)


def _node_edges(node_of: np.ndarray, n: int) -> np.ndarray:
    """Nodes that share a vertex are neighbours (both directions)."""
    k = node_of.shape[1]
    pairs = np.concatenate([node_of[:, [a, b]] for a in range(k) for b in range(k) if a != b])
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return np.unique(pairs, axis=0)


def _uniform_laplacian(f: np.ndarray, n: int):
    """``L = I - D^-1 A`` of the mesh's vertex graph (V x V, sparse)."""
    import scipy.sparse as sp

    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    adj = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    adj.data[:] = 1.0  # duplicate edges summed: back to one
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return sp.identity(n) - sp.diags(1.0 / np.maximum(deg, 1)) @ adj
