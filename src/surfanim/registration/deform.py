"""Non-rigid fitting of a template mesh to one reconstructed frame.

Coarse to fine, as Sumner et al. (2007, "Embedded deformation for shape manipulation") and
Li et al. (2009, "Robust single-view geometry and motion reconstruction") fit a template to
scans:

1. **Embedded deformation graph, by Gauss-Newton.** A few hundred nodes spread over the
   template; each vertex follows its nearest nodes (by distance *along the surface*, so a hand
   resting on a thigh does not follow the thigh), each node a rotation and a position. Every
   iteration finds correspondences for a fixed sample of template vertices (both ways:
   template to frame pulls the template onto the surface, frame to template pulls it into
   limbs it has not reached) and takes one Gauss-Newton step on the point-to-plane distance
   (plus a little point-to-point) and the graph's as-rigid-as-possible term, in the nodes'
   rotation increments and translations: one sparse ``6N x 6N`` solve. The rigidity weight
   falls stage by stage (stiff to supple) and the reach of a correspondence with it.
2. **Detail.** The vertices themselves move onto their exact closest points while keeping the
   coarse fit's Laplacian coordinates: one sparse system, factorised once per template and
   solved by back-substitution.

Correspondences are kept only where the normals agree (within ``MAX_NORMAL_ANGLE``) and the
distance is below the stage's reach, so a limb is not pulled onto the wrong side of the body.
The coarse stages query the frame's *vertices* (a k-d tree built once per frame): with the
point-to-plane distance a nearest vertex is as good as the nearest surface point, and ten
times cheaper; the detail stage and the residuals use exact closest points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numba as nb
import numpy as np

from surfanim.data.geometry import vertex_normals as _unit_normals
from surfanim.shape.proximity import SurfaceIndex

__all__ = [
    "FitParams",
    "FitResult",
    "MeshSurface",
    "NodeState",
    "Template",
    "deformed",
    "fit_frame",
    "make_template",
    "predict",
    "rigid_state",
    "surface_residual",
    "vertex_normals",
]

#: Nodes each vertex follows.
NODES_PER_VERTEX = 4
#: Conjugate-gradient iterations per Gauss-Newton step.
CG_ITERATIONS = 60
#: Reconstruction vertices a fit's residual measures at most (:func:`surface_residual`).
RESIDUAL_SAMPLE = 10_000
#: Closest points whose normals differ by more than this are not correspondences, degrees.
MAX_NORMAL_ANGLE = 60.0


@dataclass(frozen=True)
class FitParams:
    """How hard and how long to fit (lengths are fractions of the template's height).

    Attributes
    ----------
    node_spacing : float
        Distance between deformation nodes.
    samples : int
        Template vertices (and as many frame vertices) the coarse stages fit.
    stiffness : tuple of float
        Weight of the graph's rigidity against the data at each coarse stage, stiff to supple.
    reach : tuple of float
        The farthest a correspondence may be at each stage.
    iterations : tuple of int
        Gauss-Newton steps (each with fresh correspondences) at each coarse stage.
    point_weight : float
        Share of the point-to-point distance in the data term (the rest point-to-plane).
    inertia : float
        Weight of the start pose (the prediction) against the data.
    rest_shape : float
        The shape of the graph that rigidity keeps, from the start pose's (0: a frame-to-frame
        prior, what has stretched stays stretched) to the template's (1).
    detail : float
        Weight of the Laplacian coordinates in the detail stage (0: no detail stage).
    detail_iterations : int
        Iterations of the detail stage.
    detail_reach : float
        The farthest a correspondence may be in the detail stage.
    """

    node_spacing: float = 0.05
    # 2,500 samples and two steps at the supple stages rather than 1,000 and three: all 14
    # studio motions at 1 cm 1.37 -> 1.11 % mean error, the samba 1.26 -> 1.00 %, as fast;
    # the stiff stage keeps three (a start 25 degrees off needs them).
    samples: int = 2500
    stiffness: tuple[float, ...] = (3.0, 0.3, 0.03)
    reach: tuple[float, ...] = (0.15, 0.06, 0.02)
    iterations: tuple[int, ...] = (3, 2, 2)
    point_weight: float = 0.1
    inertia: float = 0.0
    rest_shape: float = 0.1
    detail: float = 4.0
    detail_iterations: int = 1
    detail_reach: float = 0.01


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
    sample : (S,) int64
        The template vertices the coarse stages fit.
    normals : (V, 3) float64
        Rest vertex normals.
    laplacian : scipy.sparse.csr_matrix
        The uniform Laplacian of the template (V x V).
    params : FitParams
    pattern : _BlockPattern
        Where the Gauss-Newton system has blocks.
    """

    vertices: np.ndarray
    faces: np.ndarray
    height: float
    nodes: np.ndarray
    node_of: np.ndarray
    weight: np.ndarray
    edges: np.ndarray
    sample: np.ndarray
    normals: np.ndarray
    laplacian: object
    params: FitParams
    pattern: _BlockPattern
    _solve_detail: object = field(repr=False, default=None)

    def detail_solve(self, rhs: np.ndarray) -> np.ndarray:
        """``(I + mu L^T L)^-1 rhs`` by the factorisation made with the template."""
        return np.column_stack([self._solve_detail(rhs[:, c]) for c in range(rhs.shape[1])])  # type: ignore[operator]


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
        The two-way surface distance (template to frame and back), metres.
    """

    vertices: np.ndarray
    state: NodeState
    residual_mean: float
    residual_p95: float


def make_template(vertices: np.ndarray, faces: np.ndarray, params: FitParams | None = None) -> Template:
    """The template's deformation graph, skinning weights, samples and detail factorisation.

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
    sample = _spread_sample(len(v), params.samples)
    lap = _uniform_laplacian(f, len(v))
    system = (sp.identity(len(v)) + params.detail * (lap.T @ lap)).tocsc()
    normals = vertex_normals(v, f)
    pattern = _BlockPattern.of(edges, len(nodes))
    return Template(
        v, f, height, v[nodes], node_of, weight, edges, sample, normals, lap, params, pattern, factorized(system)
    )


def rigid_state(template: Template, rotation: np.ndarray, translation: np.ndarray) -> NodeState:
    """The node pose of the whole template moved rigidly: ``x -> rotation @ x + translation``."""
    n = len(template.nodes)
    return NodeState(np.broadcast_to(rotation, (n, 3, 3)).copy(), template.nodes @ rotation.T + translation)


def deformed(template: Template, state: NodeState, which: np.ndarray | None = None) -> np.ndarray:
    """The template's vertices (or those of ``which``) under a node pose, ``(V, 3)``."""
    which = slice(None) if which is None else which  # type: ignore[assignment]
    j = template.node_of[which]
    rel = template.vertices[which][:, None, :] - template.nodes[j]  # (V, K, 3)
    moved = np.einsum("vkab,vkb->vka", state.rotation[j], rel) + state.position[j]
    return np.einsum("vk,vka->va", template.weight[which], moved)


def fit_frame(template: Template, target_vertices: np.ndarray, target_faces: np.ndarray, start: NodeState) -> FitResult:
    """Fit the template to one frame, from a starting node pose.

    Parameters
    ----------
    template : Template
    target_vertices : (P, 3) float
    target_faces : (Q, 3) int
        The frame (any connectivity; open meshes are fine).
    start : NodeState
        Where to start: the previous frame's pose, predicted forward, or the most similar
        frame already fitted, turned and moved onto this one (:func:`rigid_state` for the
        first).

    Returns
    -------
    FitResult
    """
    from concurrent.futures import ThreadPoolExecutor

    from scipy.spatial import cKDTree

    target = MeshSurface.of(target_vertices, target_faces)
    prm, h = template.params, template.height
    tree = cKDTree(target.vertices, balanced_tree=False, compact_nodes=False)
    frame = _FrameSide(target, tree, _spread_sample(len(target.vertices), prm.samples))
    # The frame's exact closest-point index (for the detail stage) is built on another core
    # while the coarse stages run, which query the vertex tree only.
    indexing = ThreadPoolExecutor(1, thread_name_prefix="surfanim-index")
    ready = indexing.submit(lambda: target.index)
    e0, e1 = template.edges[:, 0], template.edges[:, 1]
    # Rigidity keeps the start's shape of the graph, drawn a little towards the template's
    # (one term with blended arms: the same minimum as the two terms).
    arms = np.einsum("eba,eb->ea", start.rotation[e0], start.position[e1] - start.position[e0])
    arms += prm.rest_shape * (template.nodes[e1] - template.nodes[e0] - arms)
    state = start
    for stiffness, reach, steps in zip(prm.stiffness, prm.reach, prm.iterations, strict=True):
        for _ in range(steps):
            rows = _sample_pairs(template, state, frame, reach * h)
            state = _gauss_newton_step(template, state, rows, stiffness, start, prm.inertia, arms)
    ready.result()
    indexing.shutdown()
    x = deformed(template, state)
    if prm.detail > 0:
        x = _detail(template, x, target, prm.detail_reach * h)
    mean, p95 = surface_residual(x, template.faces, target, RESIDUAL_SAMPLE)
    return FitResult(x, state, mean, p95)


def surface_residual(
    vertices: np.ndarray, faces: np.ndarray, target: MeshSurface, most: int | None = None
) -> tuple[float, float]:
    """Mean and 95th percentile of the two-way surface distance (metres): every vertex of
    each mesh to the other's surface.

    ``most`` caps the target vertices measured (a fixed spread sample of them, each standing
    for its share of all; default all): the back distance of a 1 cm reconstruction's 29k
    vertices was 40 % of a fit's time, and 10,000 of them give the same figures within 1 %."""
    _, d_fwd, _, _ = target.closest(vertices)
    n = len(target.vertices)
    back = np.arange(n) if most is None else _spread_sample(n, most)
    _, d_back, _, _ = MeshSurface.of(vertices, faces).closest(target.vertices[back])
    d = np.concatenate([d_fwd, d_back])
    w = np.concatenate([np.ones(len(d_fwd)), np.full(len(d_back), n / max(len(back), 1))])
    order = np.argsort(d)
    cum = np.cumsum(w[order])
    p95 = d[order][min(np.searchsorted(cum, 0.95 * cum[-1]), len(d) - 1)]
    return float(np.average(d, weights=w)), float(p95)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """:func:`surfanim.data.geometry.vertex_normals` in float64 (the fits' precision)."""
    return _unit_normals(vertices, np.asarray(faces, np.int64)).astype(np.float64)


@dataclass(frozen=True)
class MeshSurface:
    """A mesh with its vertex normals, for closest points (its
    :class:`~surfanim.shape.proximity.SurfaceIndex`, built at the first query and kept).

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (T, 3) int64
    normals : (V, 3) float64
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> MeshSurface:
        """The surface of a mesh."""
        v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
        return cls(v, f, vertex_normals(v, f))

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each point's exact closest point: ``(point (P, 3), distance (P,), triangle (P,), barycentric (P, 3))``."""
        tri, bary, dist = self.index.closest(points)
        q = np.einsum("pk,pki->pi", bary, self.vertices[self.faces[tri]])
        return q, dist, tri, bary

    @cached_property
    def index(self) -> SurfaceIndex:
        """The exact closest-point index of the mesh (made once: the detail stage and the
        residual query the same frame)."""
        return SurfaceIndex.of(self.vertices, self.faces)

    def normals_at(self, triangle: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
        """Unit normals interpolated from the vertex normals at surface points."""
        n = np.einsum("pk,pki->pi", barycentric, self.normals[self.faces[triangle]])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


@dataclass(frozen=True)
class _FrameSide:
    """The frame as the coarse stages see it: its surface, a k-d tree over its vertices and
    the sample of them that pulls the template."""

    surface: MeshSurface
    tree: object
    sample: np.ndarray


@dataclass(frozen=True)
class _Pairs:
    """Correspondences as data rows: template sample ``row`` should lie on the plane through
    ``point`` with normal ``normal``."""

    row: np.ndarray
    point: np.ndarray
    normal: np.ndarray


def _sample_pairs(template: Template, state: NodeState, frame: _FrameSide, reach: float) -> _Pairs:
    """Correspondences of the coarse stages, both ways, kept where the normals agree and
    within ``reach``: each template sample's nearest frame vertex, and each frame sample's
    nearest template sample (of the few nearest, the first whose normal agrees: the nearest
    alone is often the other leg's)."""
    from scipy.spatial import cKDTree

    cos_max = np.cos(np.radians(MAX_NORMAL_ANGLE))
    v = deformed(template, state, template.sample)
    n = _deformed_normals(template, state, template.sample)
    fv, fn = frame.surface.vertices, frame.surface.normals
    # Forward: template sample -> frame vertex.
    dist, cand = frame.tree.query(v, k=4)  # type: ignore[attr-defined]
    agree = (np.einsum("pi,pki->pk", n, fn[cand]) > cos_max) & (dist < reach)
    first = np.argmax(agree, axis=1)
    rows = np.arange(len(v))
    near, fwd = cand[rows, first], agree[rows, first]
    # Back: frame sample -> template sample.
    p, n_p = fv[frame.sample], fn[frame.sample]
    dist, cand = cKDTree(v).query(p, k=4)
    agree = (np.einsum("pi,pki->pk", n_p, n[cand]) > cos_max) & (dist < reach)
    first = np.argmax(agree, axis=1)
    rows = np.arange(len(p))
    back_row, back = cand[rows, first], agree[rows, first]
    return _Pairs(
        np.concatenate([np.flatnonzero(fwd), back_row[back]]),
        np.concatenate([fv[near[fwd]], p[back]]),
        np.concatenate([fn[near[fwd]], n_p[back]]),
    )


def _deformed_normals(template: Template, state: NodeState, which: np.ndarray) -> np.ndarray:
    """Rest normals turned by the blend of their nodes' rotations, unit, ``(S, 3)``."""
    j = template.node_of[which]
    turned = np.einsum("sk,skab,sb->sa", template.weight[which], state.rotation[j], template.normals[which])
    return turned / np.maximum(np.linalg.norm(turned, axis=1, keepdims=True), 1e-12)


def _skew(u: np.ndarray) -> np.ndarray:
    """``[u]_x``, the cross-product matrices of ``u : (..., 3)``, ``(..., 3, 3)``."""
    z = np.zeros(u.shape[:-1])
    x, y, w = u[..., 0], u[..., 1], u[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def _data_rows(template: Template, state: NodeState, pairs: _Pairs, point_weight: float):
    """The data term's rows in numpy (what :func:`_data_blocks`'s kernel sums without
    forming them; the reference it is tested against): per pair one point-to-plane row and three point-to-point rows
    (weighted ``sqrt(point_weight)``), in the unknowns ``(omega_k, dp_k)`` of the pair's
    nodes. Returns ``(nodes (M, K), jacobian (M, 4, K, 6), residual (M, 4))``."""
    i = template.sample[pairs.row]
    j, w = template.node_of[i], template.weight[i]
    u = np.einsum("mkab,mkb->mka", state.rotation[j], template.vertices[i][:, None, :] - template.nodes[j])
    r = np.einsum("mk,mka->ma", w, u + state.position[j]) - pairs.point  # (M, 3)
    # d v / d omega_k = -w_k [u_k]_x, d v / d dp_k = w_k I.
    d_omega = -w[..., None, None] * _skew(u)  # (M, K, 3 axes, 3)
    d_pos = np.broadcast_to(w[..., None, None] * np.eye(3), d_omega.shape)
    jac = np.concatenate([d_omega, d_pos], axis=3).transpose(0, 2, 1, 3)  # (M, 3 axes, K, 6)
    plane = np.einsum("ma,makc->mkc", pairs.normal, jac)
    root = np.sqrt(point_weight)
    jacobian = np.concatenate([plane[:, None], root * jac], axis=1)
    residual = np.column_stack([np.einsum("ma,ma->m", pairs.normal, r), root * r])
    return j, jacobian, residual


def _rigidity_rows(template: Template, state: NodeState, arms: np.ndarray):
    """The graph's rigidity rows: node ``e1`` where node ``e0``'s pose puts it, against where
    it is. Returns ``(nodes (E, 2), jacobian (E, 3, 2, 6), residual (E, 3))``."""
    e0, e1 = template.edges[:, 0], template.edges[:, 1]
    arm = np.einsum("eab,eb->ea", state.rotation[e0], arms)
    r = arm + state.position[e0] - state.position[e1]
    jac = np.zeros((len(e0), 3, 2, 6))
    jac[:, :, 0, :3] = -_skew(arm)
    jac[:, :, 0, 3:] = np.eye(3)
    jac[:, :, 1, 3:] = -np.eye(3)
    return template.edges, jac, r


def _data_blocks(template: Template, state: NodeState, pairs: _Pairs, point_weight: float):
    """``J^T J`` blocks and ``J^T r`` of the data term (the rows of :func:`_data_rows`),
    built row by row in a numba kernel without the ``(M, 4, K, 6)`` Jacobian."""
    i = template.sample[pairs.row]
    j, w = template.node_of[i], template.weight[i]
    u = np.einsum("mkab,mkb->mka", state.rotation[j], template.vertices[i][:, None, :] - template.nodes[j])
    r = np.einsum("mk,mka->ma", w, u + state.position[j]) - pairs.point  # (M, 3)
    pattern = template.pattern
    blocks = np.zeros((len(pattern.keys), 6, 6))
    grad = np.zeros((pattern.n, 6))
    _accumulate_data(
        pattern.keys, pattern.n, np.ascontiguousarray(j, np.int64), np.ascontiguousarray(w), np.ascontiguousarray(u),
        np.ascontiguousarray(r), np.ascontiguousarray(pairs.normal, np.float64), float(point_weight), blocks, grad,
    )  # fmt: skip
    return blocks, grad


@nb.njit(cache=True, nogil=True, fastmath=True)
def _accumulate_data(keys, n, nodes, w, u, r, normal, point_weight, blocks, grad):  # pragma: no cover - numba
    """Per pair its four rows (point-to-plane, then point-to-point weighted
    ``sqrt(point_weight)``) in each of its nodes' six unknowns, ``d v / d omega_k = -w_k
    [u_k]_x``, ``d v / d dp_k = w_k I``, added into ``blocks`` and ``grad`` by
    :func:`_add_row_group`."""
    m_rows, k_nodes = nodes.shape
    root = np.sqrt(point_weight)
    jac = np.zeros((k_nodes, 6, 4))
    res = np.zeros(4)
    for m in range(m_rows):
        nx, ny, nz = normal[m, 0], normal[m, 1], normal[m, 2]
        res[0] = nx * r[m, 0] + ny * r[m, 1] + nz * r[m, 2]
        for c in range(3):
            res[1 + c] = root * r[m, c]
        for k in range(k_nodes):
            wk = w[m, k]
            ux, uy, uz = u[m, k, 0], u[m, k, 1], u[m, k, 2]
            # -[u]_x, row by row: (0, uz, -uy), (-uz, 0, ux), (uy, -ux, 0).
            s00, s01, s02 = 0.0, uz, -uy
            s10, s11, s12 = -uz, 0.0, ux
            s20, s21, s22 = uy, -ux, 0.0
            jac[k, 0, 0] = wk * (nx * s00 + ny * s10 + nz * s20)
            jac[k, 1, 0] = wk * (nx * s01 + ny * s11 + nz * s21)
            jac[k, 2, 0] = wk * (nx * s02 + ny * s12 + nz * s22)
            jac[k, 3, 0], jac[k, 4, 0], jac[k, 5, 0] = wk * nx, wk * ny, wk * nz
            rw = root * wk
            jac[k, 0, 1], jac[k, 1, 1], jac[k, 2, 1] = rw * s00, rw * s01, rw * s02
            jac[k, 0, 2], jac[k, 1, 2], jac[k, 2, 2] = rw * s10, rw * s11, rw * s12
            jac[k, 0, 3], jac[k, 1, 3], jac[k, 2, 3] = rw * s20, rw * s21, rw * s22
            for c in range(3):
                for d in range(3):
                    jac[k, 3 + c, 1 + d] = rw if c == d else 0.0
        _add_row_group(keys, n, nodes[m], jac, res, blocks, grad)


def _normal_blocks(pattern: _BlockPattern, nodes: np.ndarray, jac: np.ndarray, residual: np.ndarray):
    """``J^T J`` as ``6 x 6`` blocks on ``pattern`` and ``J^T r`` ``(N, 6)`` from rows that
    each touch a few nodes: ``nodes (M, K)``, ``jac (M, R, K, 6)``, ``residual (M, R)``."""
    blocks = np.zeros((len(pattern.keys), 6, 6))
    grad = np.zeros((pattern.n, 6))
    _accumulate_blocks(
        pattern.keys, pattern.n, np.ascontiguousarray(nodes, np.int64),
        np.ascontiguousarray(jac.transpose(0, 2, 3, 1), np.float64), np.ascontiguousarray(residual, np.float64),
        blocks, grad,
    )  # fmt: skip
    return blocks, grad


@nb.njit(cache=True, nogil=True, fastmath=True)
def _accumulate_blocks(keys, n, nodes, jac, residual, blocks, grad):  # pragma: no cover - numba
    """Add each row group's ``J_a^T J_b`` to the block of its nodes ``(a, b)`` (found in the
    sorted ``keys`` ``a * n + b``) and ``J_a^T r`` to node ``a``'s gradient, in place; ``jac``
    is ``(M, K, 6, R)`` (the rows last, contiguous)."""
    for m in range(jac.shape[0]):
        _add_row_group(keys, n, nodes[m], jac[m], residual[m], blocks, grad)


@nb.njit(cache=True, nogil=True, fastmath=True, inline="always")
def _add_row_group(keys, n, nodes, jac, residual, blocks, grad):  # pragma: no cover - numba
    """One group of rows (a pair's four, an edge's three) into the normal matrix: ``nodes
    (K,)``, ``jac (K, 6, R)``, ``residual (R,)``; each node pair's ``J_a^T J_b`` computed
    once and added to block ``(a, b)`` and, transposed, to ``(b, a)``; ``J_a^T r`` to node
    ``a``'s gradient."""
    k_nodes, _, r_rows = jac.shape
    for a in range(k_nodes):
        na = nodes[a]
        for c in range(6):
            g = 0.0
            for r in range(r_rows):
                g += residual[r] * jac[a, c, r]
            grad[na, c] += g
        for b in range(a, k_nodes):
            nb_ = nodes[b]
            ab = np.searchsorted(keys, na * n + nb_)
            ba = np.searchsorted(keys, nb_ * n + na)
            for c in range(6):
                for d in range(6):
                    t = 0.0
                    for r in range(r_rows):
                        t += jac[a, c, r] * jac[b, d, r]
                    blocks[ab, c, d] += t
                    if b != a:
                        blocks[ba, d, c] += t


def _gauss_newton_step(
    template: Template,
    state: NodeState,
    pairs: _Pairs,
    stiffness: float,
    start: NodeState,
    inertia: float,
    arms: np.ndarray,
) -> NodeState:
    """One Gauss-Newton step on data + ``stiffness`` x rigidity, in each node's rotation
    increment (left-multiplied) and translation: a block-sparse ``6N x 6N`` system, solved
    inexactly by conjugate gradients (the next step corrects what this one leaves).

    ``inertia`` weighs each node's distance from its pose in ``start``; ``arms`` ``(E, 3)``
    are the graph's edges in the frame of their first node as rigidity keeps them."""
    pattern = template.pattern
    n = pattern.n
    a, b = _data_blocks(template, state, pairs, template.params.point_weight)
    # Rigidity weighed against the data's size, so ``stiffness`` does not depend on the counts.
    scale = stiffness * max(len(pairs.row), 1) / max(len(template.edges), 1)
    a_r, b_r = _normal_blocks(pattern, *_rigidity_rows(template, state, arms))
    a, b = a + scale * a_r, b + scale * b_r
    if inertia > 0:
        # Pull towards the start (the prediction): where the data leave the pose free (a
        # surface sliding along itself, a limb twisting about its axis) it stays predicted.
        c = inertia * max(len(pairs.row), 1) / n
        reach = template.params.node_spacing * template.height
        turn = np.einsum("nab,ncb->nac", start.rotation, state.rotation)
        omega = 0.5 * np.stack(
            [turn[:, 2, 1] - turn[:, 1, 2], turn[:, 0, 2] - turn[:, 2, 0], turn[:, 1, 0] - turn[:, 0, 1]], 1
        )
        diag = np.r_[np.full(3, reach**2), np.ones(3)]
        a[pattern.diagonal] += c * np.diag(diag)
        b -= c * diag * np.column_stack([omega, start.position - state.position])
    step = _block_cg(pattern, a, -b.ravel()).reshape(n, 6)
    return NodeState(_rodrigues(step[:, :3]) @ state.rotation, state.position + step[:, 3:])


def _block_cg(pattern: _BlockPattern, blocks: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^-1 b`` for the block-sparse ``A`` by conjugate gradients preconditioned by the
    inverses of its diagonal blocks (a node each), from zero, ``CG_ITERATIONS`` at most.

    Why not a factorisation: SuperLU takes 36-80 ms for the ``2016 x 2016`` system of 336
    nodes (fill-in), 60 preconditioned iterations ~10 ms to 1 % of the exact step."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import LinearOperator, cg

    n = pattern.n
    a = sp.bsr_matrix((blocks, pattern.indices, pattern.indptr), shape=(6 * n, 6 * n))
    inv = np.linalg.inv(blocks[pattern.diagonal] + 1e-12 * np.eye(6))
    pre = LinearOperator(a.shape, matvec=lambda x: (inv @ x.reshape(n, 6, 1)).ravel())
    x, _ = cg(a, b, M=pre, maxiter=CG_ITERATIONS, rtol=1e-6)
    return x


@dataclass(frozen=True)
class _BlockPattern:
    """Where the normal matrix has blocks: node pairs ``j * n + k`` sorted (the graph's edges
    and the diagonal), as a BSR matrix's ``indptr`` and ``indices``, and the diagonal's slots."""

    n: int
    keys: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    diagonal: np.ndarray

    @classmethod
    def of(cls, edges: np.ndarray, n: int) -> _BlockPattern:
        """The pattern of a graph with ``n`` nodes and ``edges (E, 2)`` (both directions)."""
        own = np.arange(n)
        keys = np.unique(np.r_[edges[:, 0] * n + edges[:, 1], own * n + own])
        rows, cols = keys // n, keys % n
        indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=n))]
        return cls(n, keys, indptr, cols, np.searchsorted(keys, own * n + own))


def _rodrigues(omega: np.ndarray) -> np.ndarray:
    """Rotation matrices ``exp([omega]_x)``, ``(N, 3, 3)``."""
    theta = np.linalg.norm(omega, axis=1)
    k = _skew(omega / np.maximum(theta, 1e-12)[:, None])
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _detail(template: Template, coarse: np.ndarray, target: MeshSurface, reach: float) -> np.ndarray:
    """The detail stage: vertices onto their exact closest points (where the normals agree and
    within ``reach``), keeping the coarse fit's Laplacian coordinates."""
    prm = template.params
    cos_max = np.cos(np.radians(MAX_NORMAL_ANGLE))
    pull = prm.detail * (template.laplacian.T @ (template.laplacian @ coarse))  # type: ignore[attr-defined]
    x = coarse
    for _ in range(prm.detail_iterations):
        q, d, tri, bary = target.closest(x)
        agree = np.einsum("ij,ij->i", vertex_normals(x, template.faces), target.normals_at(tri, bary)) > cos_max
        # Constant unit weights keep the factorisation: where no correspondence is kept the
        # vertex's goal is where it is.
        goal = np.where(((d < reach) & agree)[:, None], q, x)
        x = template.detail_solve(goal + pull)
    return x


def _spread_sample(n: int, count: int) -> np.ndarray:
    """``count`` of ``n`` indices (all if fewer), drawn without replacement by a fixed seed."""
    if count >= n:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, count, replace=False))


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


def predict(state: NodeState, previous: NodeState) -> NodeState:
    """The next frame's start at constant velocity: each node turned and moved again as it
    turned and moved from ``previous`` to ``state``.

    Parameters
    ----------
    state, previous : NodeState
        The last two frames' fitted poses.

    Returns
    -------
    NodeState
    """
    turn = np.einsum("nab,ncb->nac", state.rotation, previous.rotation)  # R R_prev^T
    u, _, vt = np.linalg.svd(turn @ state.rotation)
    return NodeState(u @ vt, 2 * state.position - previous.position)
