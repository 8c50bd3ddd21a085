"""The pieces of the fast continuation step, each against an independent oracle.

* the residual split ``A x + g(x, p)`` against the collocated equations of
  docs/model.md written out with the basis matrices;
* the in-place bordered assembly against the plain evaluation;
* the determinant sign and log from an LU against numpy's ``slogdet``;
* the null vector by inverse iteration against the SVD's;
* Newton's contraction test on a function whose Newton steps provably grow.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from elastobif.core.continuation import Continuation, ContinuationOptions, ContPoint
from elastobif.core.newton import lu_factor, lu_logdet, newton
from elastobif.core.switching import null_vector
from elastobif.plate.linear import onset_T0
from elastobif.plate.model import airy_ratio_large, c_coefficient, torque_G
from elastobif.plate.problem import discretisation


def _profile(S, phi0, k=1.3):
    return phi0 * np.exp(-k * S) * (1 + 0.2 * np.sin(S))


@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
@pytest.mark.parametrize("far", ["robin", "dirichlet"])
def test_residual_split_equals_the_collocated_equations(basis, far):
    N, L = 24, 6.0
    disc = discretisation(basis, N, L, far=far)
    b = disc.basis
    x = _profile(b.S, 0.6)
    T0, S0, th, dth = 2.0, 4.0, 1.1, 0.2
    c = c_coefficient(S0, th, dth, x[0])
    want = np.empty(N + 1)
    want[0] = b.D[0] @ x - T0 * torque_G(x[0], th - dth / 2, th + dth / 2)
    want[1:N] = b.D2[1:N] @ x - (b.S[1:N] + c) * np.sin(x[1:N])
    want[N] = b.D[N] @ x - airy_ratio_large(L + c) * x[N] if far == "robin" else x[N]
    got = disc.compiled.residual(x, np.array([T0, S0, th, dth]))
    assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
def test_bordered_assembly_equals_plain_evaluation(basis):
    disc = discretisation(basis, 30, 5.0)
    cb, n = disc.compiled, 31
    x = _profile(disc.basis.S, -0.4)
    p = np.array([3.0, 10.0, math.pi / 4, 0.1])
    r, Jx, Jp = (a.copy() for a in cb.eval(x, p))
    for k in range(4):
        F, B = np.full(n + 1, np.nan), np.full((n + 1, n + 1), np.nan, order="F")
        cb.eval_bordered(x, p, k, F, B)
        assert np.array_equal(F[:n], r)
        assert np.array_equal(B[:n, :n], Jx)
        assert np.array_equal(B[:n, n], Jp[:, k])
        # the last row is the caller's: untouched
        assert np.all(np.isnan(F[n])) and np.all(np.isnan(B[n]))
    # a C-ordered B would take the scatter in a copy and lose it: refused
    with pytest.raises(ValueError, match="Fortran"):
        cb.eval_bordered(x, p, 0, np.zeros(n + 1), np.zeros((n + 1, n + 1)))


def test_lu_logdet_equals_slogdet():
    rng = np.random.default_rng(7)
    for n in (2, 5, 17, 44):
        for _ in range(50):
            A = rng.normal(size=(n, n))
            sign, logdet = lu_logdet(lu_factor(A))
            s_ref, l_ref = np.linalg.slogdet(A)
            assert sign == s_ref
            assert abs(logdet - l_ref) <= 1e-10 * max(1.0, abs(l_ref))


@pytest.mark.parametrize("N, L", [(42, 4.75), (120, 6.0)])
def test_null_vector_at_the_exact_branch_point_equals_the_svd_one(N, L):
    S0, th = 10.0, math.pi / 4
    T0c = onset_T0(S0, th)
    disc = discretisation("chebyshev", N, L)
    cont = Continuation(disc.system, np.array([T0c, S0, th, 0.0]), 0, ContinuationOptions())
    y = np.zeros(N + 2)
    y[-1] = T0c
    v, res = null_vector(cont, ContPoint(y, y, 1.0, 0.0))
    _, J, _ = disc.compiled.eval(y[:-1], cont._params(T0c))
    _, sv, Vt = np.linalg.svd(J)
    w = Vt[-1] * np.sign(Vt[-1] @ v)
    assert sv[-1] / sv[-2] < 1e-8          # it is a branch point to rounding
    assert abs(np.linalg.norm(v) - 1.0) < 1e-14
    assert np.abs(v - w).max() < 1e-10
    assert res < 1e-14


def test_contraction_test_stops_a_diverging_newton():
    # Newton on arctan(y) diverges from |y0| > 1.3918 (each step longer than the last)
    fun = lambda y: (np.arctan(y), np.array([[1.0 / (1.0 + y[0] ** 2)]]))
    res = newton(fun, np.array([1.5]), 1e-12, max_iter=30, contract=True)
    assert not res.success and res.status == "no contraction", res.status
    assert res.iterations == 1            # the second step is the first to grow
    with np.errstate(over="ignore"):          # without the test, the iterates blow up
        plain = newton(fun, np.array([1.5]), 1e-12, max_iter=30)
    assert not plain.success and plain.status != "no contraction"
    # from inside the basin it contracts at every step and converges to 0
    good = newton(fun, np.array([1.0]), 1e-12, contract=True)
    assert good.success and abs(good.y[0]) < 1e-15


def test_codim2_system_same_with_and_without_the_linear_split():
    import casadi as ca
    from elastobif.core.codim2 import trivial_branch_point_system
    from elastobif.plate.model import plate_residual
    disc = discretisation("chebyshev", 20, 6.0)
    x, p, g, A = plate_residual(disc.basis)
    w = disc.basis.w
    v0 = np.cos(np.arange(21.0))
    v0 /= math.sqrt(np.sum(w * v0 * v0))
    split = trivial_branch_point_system(x, p, g, np.zeros(21), 0, w, v0, linear=A)
    whole = trivial_branch_point_system(x, p, ca.mtimes(ca.DM(A), x) + g, np.zeros(21), 0, w, v0)
    z = np.append(_profile(disc.basis.S, 0.3), 2.5)
    q = np.array([0.0, 4.0, 1.0, 0.0])
    for a, b in zip(split.compiled.eval(z, q), whole.compiled.eval(z, q)):
        assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))


def _counted(fun):
    calls = []

    def f(y):
        calls.append(float(y[0]))
        return fun(y)
    return f, calls


@pytest.mark.parametrize("sparse", [False, True])
def test_newton_stops_one_iteration_early_where_convergence_is_quadratic(sparse):
    # y**3 = 2 from 1.5, errors 0.24, 0.036, 1.0e-3, 8.1e-7, 5.2e-13: at tol = 1e-7 the
    # step of 8.1e-7 is within 10 tol and 1/1250 of the step before, so it is the last
    # one (the next iteration would only confirm it)
    import scipy.sparse as sps
    wrap = sps.csc_matrix if sparse else np.array
    fun = lambda y: (y ** 3 - 2.0, wrap([[3.0 * y[0] ** 2]]))
    exact = 2.0 ** (1.0 / 3.0)
    f1, early = _counted(fun)
    r1 = newton(f1, np.array([1.5]), 1e-7, sparse=sparse)
    f2, late = _counted(fun)
    r2 = newton(f2, np.array([1.5]), 1e-7, sparse=sparse, early=False)
    assert r1.success and r2.success
    assert len(early) == len(late) - 1
    # what the early stop promised: an error below tol / 100
    assert abs(r1.y[0] - exact) <= 1e-9
    assert abs(r2.y[0] - exact) <= 1e-15


def test_newton_does_not_stop_early_where_convergence_is_linear():
    # a double root (y**2 = 0): Newton halves the error at every step, the
    # contraction test never passes, and the iteration runs to its step <= tol
    fun = lambda y: (y ** 2, np.array([[2.0 * y[0]]]))
    f1, early = _counted(fun)
    r1 = newton(f1, np.array([1.0]), 1e-10, max_iter=60)
    f2, late = _counted(fun)
    r2 = newton(f2, np.array([1.0]), 1e-10, max_iter=60, early=False)
    assert r1.success and r2.success and early == late
    assert abs(r1.y[0]) <= 1e-10


def test_sparse_chord_on_a_nearby_factorisation_converges_to_the_solution():
    # u'' = exp(u) - 1 + a on a grid (a sparse, nonlinear system): the chord method on
    # the LU of the solution at a = 0.10 solves the system at a = 0.11 to the solution
    # full Newton finds, with no LU of its own; one far off (a = 3) does not contract
    # and says so instead of returning another point
    import scipy.sparse as sps
    from elastobif.core.newton import splu_factor
    n = 200
    h = 1.0 / (n + 1)
    D2 = sps.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]) / h**2

    def fun_at(a):
        return lambda y: (D2 @ y - np.exp(y) + 1.0 - a, sps.csc_matrix(D2 - sps.diags(np.exp(y))))
    y0 = newton(fun_at(0.10), np.zeros(n), 1e-13, sparse=True).y
    lu0 = splu_factor(fun_at(0.10)(y0)[1])
    exact = newton(fun_at(0.11), y0, 1e-14, sparse=True, early=False)
    assert exact.success
    r = newton(fun_at(0.11), y0, 1e-13, sparse=True, chord=True, lu0=lu0, contract=True)
    assert r.success and r.lu is lu0
    assert np.abs(r.y - exact.y).max() <= 1e-13
    # a factorisation of another system altogether: the steps grow, the chord stops
    far = splu_factor(sps.csc_matrix(D2 + 5e5 * sps.eye(n)))
    bad = newton(fun_at(0.11), y0, 1e-13, sparse=True, chord=True, lu0=far, contract=True, max_iter=50)
    assert not bad.success
    with pytest.raises(ValueError, match="chord"):
        newton(fun_at(0.11), y0, 1e-13, sparse=True, lu0=lu0)
