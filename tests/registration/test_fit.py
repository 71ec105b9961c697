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
