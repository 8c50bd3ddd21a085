"""Stored points are solutions; the Jacobian is exact; the discretisation converges spectrally."""


import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.plate.linear import onset_T0
from elastobif.plate.model import PARAMS
from elastobif.plate.problem import discretisation

from _scenes import DEFAULT_AT, DEFAULT_PLATE, DEFAULT_STOP, bp_of_branch, children

TOL = 1e-10


def _params(branch, i):
    p = np.array([branch.fixed[name] for name in PARAMS])
    p[PARAMS.index(branch.param)] = branch.values[i]
    return p


def test_every_stored_point_solves_the_bvp(default_diagram):
    n_checked = 0
    for bi, b in enumerate(default_diagram.branches):
        disc = discretisation(b.basis, b.N, b.L, "robin", b.tol)
        assert_allclose(disc.basis.S, b.S, rtol=0, atol=1e-14)
        for i in range(len(b)):
            r = disc.compiled.residual(np.asarray(b.profiles[i]), _params(b, i))
            res = float(np.max(np.abs(r)))
            assert res < TOL, f"branch {bi} point {i} ({b.param} = {b.values[i]!r}): |r| = {res:.3e}"
            n_checked += 1
    assert n_checked == sum(len(b) for b in default_diagram.branches) > 40


def test_fixed_holds_the_first_value(default_diagram):
    for b in default_diagram.branches:
        assert set(b.fixed) == set(PARAMS)
        assert b.fixed[b.param] == b.values[0]
        for name in PARAMS:
            if name != b.param:
                assert b.fixed[name] == DEFAULT_PLATE[name]


def test_special_points_match_their_branch(default_diagram):
    for s in default_diagram.special:
        b = default_diagram.branches[s.branch]
        assert b.kinds[s.index] == s.kind
        assert b.values[s.index] == s.value
        assert b.phi0[s.index] == s.phi0
        assert b.phi0[s.index] == b.profiles[s.index][0]


def _fd_jacobians(cb, x, p, h):
    n, m = x.size, p.size
    Jx = np.empty((n, n))
    Jp = np.empty((n, m))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        Jx[:, j] = (cb.residual(x + e, p) - cb.residual(x - e, p)) / (2 * h)
    for j in range(m):
        e = np.zeros(m)
        e[j] = h
        Jp[:, j] = (cb.residual(x, p + e) - cb.residual(x, p - e)) / (2 * h)
    return Jx, Jp


@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
@pytest.mark.parametrize("far", ["robin", "dirichlet"])
@pytest.mark.parametrize("dtheta", [0.0, 0.15])
def test_jacobian_against_central_differences(basis, far, dtheta):
    """Exact Jx and Jp against central differences at seeded random bent profiles."""
    N, L = 20, 6.0
    disc = discretisation(basis, N, L, far=far)
    cb = disc.compiled
    S = disc.basis.S
    rng = np.random.default_rng(12345)
    for _ in range(3):
        phi0 = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.9)
        x = phi0 * np.exp(-rng.uniform(0.3, 1.0) * S) * (1 + 0.3 * np.sin(rng.uniform(0.5, 2.0) * S))
        p = np.array([rng.uniform(0.5, 3.0), rng.uniform(0.5, 5.0), rng.uniform(0.4, 2.7), dtheta])
        r, Jx, Jp = (np.array(a, copy=True) for a in cb.eval(x, p))
        assert_allclose(r, cb.residual(x, p), rtol=0, atol=1e-12 * max(1.0, np.abs(r).max()))
        Jx_fd, Jp_fd = _fd_jacobians(cb, x, p, 1e-6)
        assert_allclose(Jx, Jx_fd, rtol=1e-6, atol=1e-6 * np.abs(Jx).max())
        assert_allclose(Jp, Jp_fd, rtol=1e-6, atol=1e-6 * np.abs(Jp).max())


def test_jacobian_at_a_stored_bent_point(default_diagram):
    """Same check at a real solution on a bent branch, perturbed by seeded noise."""
    b = default_diagram.branches[children(default_diagram, "BP1")[0]]
    disc = discretisation(b.basis, b.N, b.L, "robin", b.tol)
    rng = np.random.default_rng(7)
    i = len(b) // 2
    x = np.asarray(b.profiles[i]) + 1e-3 * rng.standard_normal(b.N + 1)
    p = _params(b, i)
    _, Jx, Jp = (np.array(a, copy=True) for a in disc.compiled.eval(x, p))
    Jx_fd, Jp_fd = _fd_jacobians(disc.compiled, x, p, 1e-6)
    assert_allclose(Jx, Jx_fd, rtol=1e-6, atol=1e-6 * np.abs(Jx).max())
    assert_allclose(Jp, Jp_fd, rtol=1e-6, atol=1e-6 * np.abs(Jp).max())


CONV_N = (12, 16, 20, 24, 28)


@pytest.fixture(scope="module")
def bp_errors():
    exact = float(onset_T0(DEFAULT_PLATE["S0"], DEFAULT_PLATE["theta_e"]))
    errs = {}
    for N in CONV_N:
        diag = eb.trace(eb.Plate(**DEFAULT_PLATE), param="T0", stop=DEFAULT_STOP, switch=False,
                        eigen=False, N=N, L=5.0, tol=TOL)
        b0 = diag.branches[0]
        assert (b0.N, b0.L) == (N, 5.0)
        bps = bp_of_branch(diag, 0)
        assert len(bps) == 1, f"N = {N}: {len(bps)} branch points"
        errs[N] = abs(bps[0].value - exact)
    return errs


def test_spectral_convergence_of_the_branch_point(bp_errors):
    e = [bp_errors[N] for N in CONV_N]
    for k in range(1, len(e)):
        assert e[k] < e[k - 1] or e[k] < 1e-12, f"N = {CONV_N[k]}: error {e[k]:.2e} after {e[k - 1]:.2e}"
    assert e[-1] < 1e-10
    # exponential, not algebraic: 12 more modes buy at least two digits
    assert bp_errors[24] <= bp_errors[12] / 100


def test_at_points_and_stop_are_exact(default_diagram):
    for bi, b in enumerate(default_diagram.branches):
        v = np.asarray(b.values)
        at = [v[i] for i, k in enumerate(b.kinds) if k == "AT"]
        crossed = [a for a in DEFAULT_AT if v.min() < a < v.max()]
        assert sorted(at) == sorted(crossed), f"branch {bi}: AT points {at}, crossings {crossed}"
        for a in at:
            assert a in DEFAULT_AT  # bit-exact
        if b.end_reason == "stop":
            assert b.values[-1] == DEFAULT_STOP
    assert all(b.end_reason == "stop" for b in default_diagram.branches)
    n_at = sum(1 for s in default_diagram.special if s.kind == "AT")
    assert n_at == 2 * len(default_diagram.branches)
