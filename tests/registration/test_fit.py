"""The registration kernel against the studio's ground truth (issue 27.2): the studio's true
walk shares the template's connectivity, so vertex ``i`` of a fitted frame should land where
vertex ``i`` of the true frame is."""

import numpy as np
import pytest

from surfanim.registration import deform as D
from surfanim.registration.order import registration_order


@pytest.fixture(scope="module")
def walk():
    from surfanim.studio import build_studio

    return build_studio(n_vertices=2000, motions=["walk"])["walk"]


@pytest.fixture(scope="module")
def template(walk):
    return D.make_template(walk.vertices[0], walk.faces)


def _errors(template, fitted, truth):
    e = np.linalg.norm(fitted - truth, axis=1) / template.height
    return e.mean(), np.percentile(e, 95)


def test_self_fit_is_exact(template, walk):
    r = D.fit_frame(template, walk.vertices[0], walk.faces, D.rigid_state(template, np.eye(3), np.zeros(3)))
    assert np.abs(r.vertices - walk.vertices[0]).max() < 1e-3 * template.height
    assert r.residual_mean < 2e-4


def test_rigid_motion_recovered(template, walk):
    a = np.radians(25.0)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    moved = walk.vertices[0] @ rot.T + np.array([0.3, 0.0, -0.2])
    # Start from the centroid only: the fit finds the turn.
    start = D.rigid_state(template, np.eye(3), moved.mean(0) - walk.vertices[0].mean(0))
    r = D.fit_frame(template, moved, walk.faces, start)
    mean, p95 = _errors(template, r.vertices, moved)
    assert mean <= 0.01 and p95 <= 0.03  # issue 27 §2 bounds (measured 0.41 %, 1.9 % at 2k)


def test_tracked_walk_within_bounds(template, walk):
    """Issue 27 §2: mean <= 1 %, p95 <= 3 % of the height, surface residual <= 3 mm."""
    states = [D.rigid_state(template, np.eye(3), np.zeros(3))]
    for f in range(1, 9):
        start = D.predict(states[-1], states[-2]) if len(states) > 1 else states[-1]
        r = D.fit_frame(template, walk.vertices[f], walk.faces, start)
        mean, p95 = _errors(template, r.vertices, walk.vertices[f])
        assert mean <= 0.01 and p95 <= 0.03, (f, mean, p95)
        assert r.residual_mean <= 3e-3
        states.append(r.state)


def test_residual_flags_another_body(template, walk):
    own = D.fit_frame(template, walk.vertices[0], walk.faces, D.rigid_state(template, np.eye(3), np.zeros(3)))
    big = walk.vertices[0] * 1.3
    start = D.rigid_state(template, np.eye(3), big.mean(0) - walk.vertices[0].mean(0))
    other = D.fit_frame(template, big, walk.faces, start)
    assert other.residual_mean > 10 * max(own.residual_mean, 1e-4)


def _brute_prim(d, root):
    """Prim's tree by scanning every (in, out) pair at each step."""
    n = len(d)
    tree, parent = {root}, {root: -1}
    while len(tree) < n:
        cost, a, b = min((d[a, b], a, b) for a in sorted(tree) for b in range(n) if b not in tree)
        tree.add(b)
        parent[b] = a
    return parent


@pytest.mark.parametrize("seed", range(5))
def test_order_is_prims_tree_depth_first(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(9, 3))
    d = np.linalg.norm(x[:, None] - x[None], axis=2)  # distinct distances
    root = int(seed % 9)
    order = registration_order(d, root)
    assert order[0] == (root, -1)
    assert sorted(f for f, _ in order) == list(range(9))
    seen = set()
    for frame, parent in order:
        assert parent == -1 or parent in seen  # a parent before its children
        seen.add(frame)
    assert dict(order) == _brute_prim(d, root)
    # Depth first: each frame follows its parent or a frame of the parent's subtree.
    position = {f: i for i, (f, _) in enumerate(order)}
    for frame, parent in order[1:]:
        between = [f for f, _ in order[position[parent] + 1 : position[frame]]]
        ancestors_of = dict(order)
        for f in between:
            while f != -1 and f != parent:
                f = ancestors_of[f]
            assert f == parent


def test_order_refuses_a_non_square_matrix():
    with pytest.raises(ValueError, match="square"):
        registration_order(np.zeros((3, 4)))


def test_normal_blocks_equal_the_dense_normal_matrix(template):
    """The block kernel against ``J^T J`` and ``J^T r`` of the dense Jacobian."""
    rng = np.random.default_rng(3)
    pattern = template.pattern
    n = pattern.n
    rows = rng.choice(len(template.sample), 300)
    nodes = template.node_of[template.sample[rows]]
    jac = rng.normal(size=(len(rows), 4, nodes.shape[1], 6))
    res = rng.normal(size=(len(rows), 4))
    dense = np.zeros((len(rows) * 4, 6 * n))
    for m in range(len(rows)):  # brute force: every row into its nodes' columns
        for k in range(nodes.shape[1]):
            dense[4 * m : 4 * m + 4, 6 * nodes[m, k] : 6 * nodes[m, k] + 6] += jac[m, :, k]
    blocks, grad = D._normal_blocks(pattern, nodes, jac, res)
    import scipy.sparse as sp

    got = sp.bsr_matrix((blocks, pattern.indices, pattern.indptr), shape=(6 * n, 6 * n)).toarray()
    np.testing.assert_allclose(got, dense.T @ dense, atol=1e-9)
    np.testing.assert_allclose(grad.ravel(), dense.T @ res.ravel(), atol=1e-9)


def test_sampled_residual_matches_the_full_one(template, walk):
    """The residual from a sample of the target's vertices is the full one within 2 %."""
    target = D.MeshSurface.of(walk.vertices[3], walk.faces)
    moved = walk.vertices[2]
    full = D.surface_residual(moved, walk.faces, target)
    sampled = D.surface_residual(moved, walk.faces, target, most=600)
    np.testing.assert_allclose(sampled, full, rtol=0.02)


def test_data_kernel_equals_the_data_rows_through_the_block_kernel(template, walk):
    """The fused data kernel against the numpy rows (``_data_rows``) summed by ``_normal_blocks``."""
    rng = np.random.default_rng(4)
    state = D.rigid_state(template, np.eye(3), np.zeros(3))
    state = D.NodeState(
        D._rodrigues(rng.normal(scale=0.2, size=(len(template.nodes), 3))) @ state.rotation,
        state.position + rng.normal(scale=0.01, size=state.position.shape),
    )
    rows = rng.choice(len(template.sample), 400)
    normal = rng.normal(size=(400, 3))
    pairs = D._Pairs(rows, rng.normal(size=(400, 3)), normal / np.linalg.norm(normal, axis=1, keepdims=True))
    want = D._normal_blocks(template.pattern, *D._data_rows(template, state, pairs, 0.1))
    got = D._data_blocks(template, state, pairs, 0.1)
    np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got[1], want[1], rtol=1e-9, atol=1e-9)
