"""The carried count where two eigenvalues meet within a step (``_near_groups``).

A family ``A(t) = Q diag-blocks Q^T`` with a 2 x 2 block ``[[a, 1], [-d(t), a]]`` whose
eigenvalues ``a +- sqrt(-d)`` are real for ``d < 0`` and a complex pair for ``d > 0``:
across a step from ``d < 0`` to ``d > 0`` the two real eigenvectors become one complex
pair, so no one-to-one pairing exists, but the plane they span is the block's. The
eigenvalues and eigenvectors come from a dense solve of ``A(t)`` (exact here), not from
the code under test.
"""

import types

import numpy as np

from elastobif.core.continuation import _count_change, _near_groups, _near_pairs


def _dense(a, d, n=40, seed=3):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    D = np.diag(np.concatenate([np.linspace(-2.0, -0.3, 15), [0.0, 0.0], np.linspace(0.35, 3.0, n - 17)]))
    D[15:17, 15:17] = [[a, 1.0], [-d, a]]
    return Q @ D @ Q.T


def _point(a, d, m=8, seed=3):
    """The ``m`` eigenvalues of ``A`` nearest zero and their unit eigenvectors, as
    ``Continuation.add_near`` stores them."""
    lam, V = np.linalg.eig(_dense(a, d, seed=seed))
    o = np.argsort(np.abs(lam))[:m]
    return types.SimpleNamespace(near=lam[o], near_vectors=V[:, o] / np.linalg.norm(V[:, o], axis=0))


def _carried(a, b, groups, qa, qb):
    """The change of the count over the groups, as ``Continuation._carry`` adds it (the
    sign of ``det A`` at both ends from the dense matrices)."""
    flips = np.linalg.slogdet(_dense(*qa))[0] != np.linalg.slogdet(_dense(*qb))[0]
    return _count_change(np.concatenate([a.near[i] for i, _ in groups]),
                         np.concatenate([b.near[j] for _, j in groups]), flips)


def _exact(qa, qb):
    return (np.count_nonzero(np.linalg.eigvals(_dense(*qb)).real > 0)
            - np.count_nonzero(np.linalg.eigvals(_dense(*qa)).real > 0))


def test_a_real_pair_turning_complex_is_one_group_with_its_count():
    qa, qb = (0.12, -0.0025), (0.12, 0.0025)    # 0.07 and 0.17, then 0.12 +- 0.05i
    a, b = _point(*qa), _point(*qb)
    assert np.all(np.abs(a.near.imag) < 1e-8) and np.count_nonzero(np.abs(b.near.imag) > 1e-8) == 2
    assert _near_pairs(a, b) is None
    groups = _near_groups(a, b)
    assert groups is not None
    r = min(np.abs(a.near).max(), np.abs(b.near).max())
    inside = set(np.flatnonzero(np.abs(a.near) < 0.5 * r).tolist())
    assert inside <= {int(i) for g in groups for i in g[0]} and all(len(i) == len(j) for i, j in groups)
    assert _carried(a, b, groups, qa, qb) == _exact(qa, qb) == 0


def test_a_pair_that_crosses_the_axis_while_it_meets_is_counted():
    qa, qb = (0.02, -0.0009), (-0.02, 0.0009)   # 0.05 and -0.01, then -0.02 +- 0.03i
    a, b = _point(*qa), _point(*qb)
    assert _near_pairs(a, b) is None
    groups = _near_groups(a, b)
    assert groups is not None
    assert _carried(a, b, groups, qa, qb) == _exact(qa, qb) == -1


def test_no_groups_where_the_subspace_is_not_kept():
    # the pair's plane at the other end turned by 45 degrees out of itself (towards a
    # vector orthogonal to every near eigenvector): its members still join the real
    # pair (|cos| ~ 0.7 >= GROUP_COS), as many at both ends, none moving far, but the
    # plane is not the same, and nothing is carried
    a, b = _point(0.12, -0.0025), _point(0.12, 0.0025)
    V = np.hstack([a.near_vectors, b.near_vectors])
    Q = np.linalg.qr(np.hstack([V.real, V.imag]))[0]
    w = np.random.default_rng(7).standard_normal(V.shape[0])
    w -= Q @ (Q.T @ w)
    w /= np.linalg.norm(w)
    pair = np.flatnonzero(np.abs(b.near.imag) > 1e-8)
    v = b.near_vectors[:, pair[0]]
    u = (v + w) / np.linalg.norm(v + w)
    b.near_vectors[:, pair[0]], b.near_vectors[:, pair[1]] = u, u.conj()
    assert _near_groups(a, b) is None
    # the same step with the pair's own vectors: carried
    assert _near_groups(a, _point(0.12, 0.0025)) is not None


def test_a_count_that_disagrees_with_the_determinant_is_not_carried():
    # one real eigenvalue crosses zero (the determinant flips): carried with the flip,
    # refused without it; half a conjugate pair at an end is refused
    x, y = np.array([-0.1, 0.5]), np.array([0.1, 0.5])
    assert _count_change(x, y, True) == 1 and _count_change(x, y, False) is None
    assert _count_change(np.array([0.2 + 0.1j]), np.array([0.2 + 0.1j]), False) is None
