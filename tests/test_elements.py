"""Spectral elements (core/elements.py) and the sparse LU (core/newton.py) against exact oracles."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.special import airy

from elastobif.core.elements import ElementBasis, wavelength_breaks
from elastobif.core.newton import newton, splu_factor, splu_logdet, splu_solve


def _unit(n, i):
    e = np.zeros(n)
    e[i] = 1.0
    return e


def _wave(kind, p, L, h, k=3.0):
    """u'' = -k**2 u, u(0) = 0, u'(0) = k (both conditions at the left: the phase
    error accumulates along the domain); exact u = sin(k S)."""
    K = int(round(L / h))
    eb = ElementBasis(kind, p, tuple(np.linspace(0.0, L, K + 1)))
    n = eb.N + 1
    A = eb.operator(_unit(n, 0), eb.D_first) + k**2 * sp.diags(eb.interior.astype(float))
    rhs = _unit(n, n - 1) * k
    u = sla.spsolve(A.tocsc(), rhs)
    return eb, float(np.abs(u - np.sin(k * eb.S)).max())


def _airy(kind, p, L, c, breaks=None):
    """Phi'' = (S + c) Phi with Dirichlet data from Ai: exact Phi = Ai(S + c)."""
    if breaks is None:
        eb = ElementBasis.for_coefficient(kind, p, L, lambda s: s + c)
    else:
        eb = ElementBasis(kind, p, tuple(breaks))
    n = eb.N + 1
    A = eb.operator(_unit(n, 0), _unit(n, n - 1)) - sp.diags(eb.interior * (eb.S + c))
    rhs = np.zeros(n)
    rhs[0], rhs[-1] = airy(c)[0], airy(L + c)[0]
    u = sla.spsolve(A.tocsc(), rhs)
    ex = airy(eb.S + c)[0]
    return eb, u, float(np.abs(u - ex).max() / np.abs(ex).max())


def test_nodes_weights_and_derivative_rows():
    eb = ElementBasis("chebyshev", 10, (0.0, 0.7, 2.0, 3.5))
    assert eb.K == 3 and eb.N == 30 and eb.S[0] == 0.0 and eb.S[-1] == 3.5
    assert np.all(np.diff(eb.S) > 0)
    assert eb.S[10] == 0.7 and eb.S[20] == 2.0
    # quadrature exact for polynomials of degree p on each element
    np.testing.assert_allclose(eb.w @ eb.S**5, 3.5**6 / 6, rtol=1e-13)
    # interior rows: the second derivative of a cubic exactly; interface rows: no jump in its derivative
    f = eb.S**3 - 2 * eb.S
    r = eb.D2 @ f
    np.testing.assert_allclose(r[eb.interior], 6 * eb.S[eb.interior], rtol=1e-10)
    np.testing.assert_allclose(r[[10, 20]], 0.0, atol=1e-10)
    np.testing.assert_allclose([eb.D_first @ f, eb.D_last @ f], [-2.0, 3 * 3.5**2 - 2], rtol=1e-11)
    assert np.all(r[[0, 30]] == 0.0)


def test_interpolation_and_tails():
    eb = ElementBasis("legendre", 12, (0.0, 1.0, 2.5, 4.0))
    f = np.sin(2 * eb.S)
    Snew = np.linspace(0.0, 4.0, 57)
    np.testing.assert_allclose(eb.interpolate(f, Snew), np.sin(2 * Snew), atol=1e-10)
    np.testing.assert_allclose(eb.interpolate(f, eb.S), f, atol=0)
    # several profiles at once, at the interfaces and the ends too: each column as alone
    F = np.column_stack([f, np.cos(eb.S), eb.S**3])
    at = np.concatenate([Snew, [0.0, 1.0, 2.5, 4.0]])
    got = eb.interpolate(F, at)
    assert got.shape == (at.size, 3)
    for j in range(3):
        np.testing.assert_allclose(got[:, j], eb.interpolate(F[:, j], at), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(got[:, 2], at**3, rtol=1e-13, atol=1e-13)
    # a piecewise polynomial of degree 5: every tail coefficient (degrees 10..12) is zero
    assert eb.tail(eb.S**5 - eb.S, k=3) < 1e-13
    t = eb.tails(np.sin(8 * eb.S))
    assert t.shape == (3,) and np.all(t > 1e-12)


@pytest.mark.parametrize("kind", ["chebyshev", "legendre"])
def test_wave_spectral_in_p(kind):
    errs = [_wave(kind, p, 20.0, 2.0)[1] for p in (8, 10, 12, 14, 16)]
    # geometric convergence: every two degrees at least 10 times smaller, down to 1e-9
    for a, b in zip(errs, errs[1:]):
        assert b < a / 10
    assert errs[-1] < 1e-9


@pytest.mark.parametrize("kind", ["chebyshev", "legendre"])
def test_wave_error_proportional_to_L(kind):
    # fixed p and element length: the phase error accumulates linearly in L
    e = {L: _wave(kind, 12, L, 2.0)[1] for L in (10.0, 40.0, 160.0)}
    per = np.array([e[L] / L for L in e])
    assert per.max() / per.min() < 2.5
    assert e[160.0] > 4 * e[10.0]


@pytest.mark.parametrize("kind", ["chebyshev", "legendre"])
def test_airy_long_domain(kind):
    # 50 units of oscillation (about 55 wavelengths) before the Airy tail
    c, L = -50.0, 70.0
    errs = []
    for p in (10, 14, 18):
        br = wavelength_breaks(L, lambda s: s + c, 10, ratio=4.0)
        eb, u, err = _airy(kind, p, L, c, breaks=br)
        errs.append(err)
        assert eb.tail(u) < 1e-2
    assert errs[1] < errs[0] / 100 and errs[2] < errs[1] / 100
    assert errs[2] < 1e-10
    # the sizing follows the wavelength: short elements where S + c << 0
    h = np.diff(br)
    S_mid = 0.5 * (br[1:] + br[:-1])
    assert h[S_mid < 10].max() < h[np.abs(S_mid + c) < 3].min()


def test_airy_unknowns_linear_in_L():
    # the number of unknowns grows like the number of wavelengths (~ L**1.5), but for a fixed
    # coefficient range the element count is linear in the domain length
    n = []
    for L in (20.0, 40.0, 80.0):
        n.append(ElementBasis.for_coefficient("chebyshev", 12, L, lambda s: -25.0).N)
    assert n[1] == pytest.approx(2 * n[0], rel=0.1) and n[2] == pytest.approx(2 * n[1], rel=0.1)


def test_bad_input():
    with pytest.raises(ValueError, match="p must"):
        ElementBasis("chebyshev", 4, (0.0, 1.0))
    with pytest.raises(ValueError, match="breaks"):
        ElementBasis("chebyshev", 10, (0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="basis"):
        ElementBasis("fourier", 10, (0.0, 1.0))
    with pytest.raises(ValueError, match="lie in"):
        ElementBasis("chebyshev", 10, (0.0, 1.0)).interpolate(np.zeros(11), [1.5])


@pytest.mark.parametrize("seed", range(8))
def test_splu_logdet_against_slogdet(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 60))
    A = sp.random(n, n, density=0.15, random_state=rng, format="csc") + sp.diags(rng.normal(size=n))
    A = A.tocsc()
    sgn, ld = splu_logdet(splu_factor(A))
    s_ref, l_ref = np.linalg.slogdet(A.toarray())
    assert sgn == s_ref
    np.testing.assert_allclose(ld, l_ref, rtol=1e-10, atol=1e-10)
    # swapping two rows flips the sign
    P = np.arange(n)
    P[[0, n - 1]] = P[[n - 1, 0]]
    assert splu_logdet(splu_factor(A[P]))[0] == -s_ref


def test_splu_singular_and_solve():
    A = sp.csc_matrix(np.array([[1.0, 2.0], [2.0, 4.0]]))
    assert splu_logdet(splu_factor(A)) == (0.0, -np.inf)
    B = sp.csc_matrix(np.array([[0.0, 2.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -3.0]]))
    lu = splu_factor(B)
    np.testing.assert_allclose(splu_solve(lu, [2.0, 1.0, 3.0]), [1.0, 1.0, -1.0], rtol=1e-15)
    assert splu_logdet(lu)[0] == np.sign(np.linalg.det(B.toarray()))


def _pendulum(kind):
    """``u'' + sin(u) = f`` on 15 elements of [0, 30] with the manufactured solution
    ``u = 0.5 sin(S)``: ``(fun, exact, A, m)``, ``fun(u) -> (F, sparse J)``."""
    L = 30.0
    eb = ElementBasis(kind, 14, tuple(np.linspace(0.0, L, 16)))
    n = eb.N + 1
    A = eb.operator(_unit(n, 0), _unit(n, n - 1))
    m = eb.interior.astype(float)
    ue = 0.5 * np.sin(eb.S)
    f = m * (-ue + np.sin(ue))
    rhs = np.zeros(n)
    rhs[-1] = ue[-1]

    def fun(u):
        return A @ u + m * np.sin(u) - f - rhs, A + sp.diags(m * np.cos(u))
    return fun, ue, A, m


@pytest.mark.parametrize("kind", ["chebyshev", "legendre"])
def test_sparse_newton_pendulum_on_elements(kind):
    # u'' = -k**2 sin(u) linearised at small amplitude is the wave problem; here the
    # nonlinear equation u'' + sin(u) = f with the manufactured solution u = 0.5 sin(S)
    fun, ue, _, _ = _pendulum(kind)
    n = len(ue)
    dense = newton(lambda u: (fun(u)[0], np.asfortranarray(fun(u)[1].toarray())), np.zeros(n), 1e-12)
    res = newton(fun, np.zeros(n), 1e-12, sparse=True)
    assert res.success and dense.success
    assert np.abs(res.y - ue).max() < 1e-10
    np.testing.assert_allclose(res.y, dense.y, atol=1e-12)
    J = fun(res.y)[1].toarray()
    assert splu_logdet(res.lu)[0] == np.linalg.slogdet(J)[0]


@pytest.mark.parametrize("q0", [3.0, 12.0, 30.0])
def test_sparse_eigenvalues_count(q0):
    # J = d2/dS2 + q(S), Dirichlet, q = q0 - S on [0, 12]: self-adjoint, real spectrum,
    # lambda <= max q = q0 (Rayleigh quotient); the count against the dense solve
    from elastobif.core.stability import eigenvalues, sparse_eigenvalues
    L = 12.0
    eb = ElementBasis.for_coefficient("chebyshev", 12, L, lambda s: q0 - s, ratio=3.0)
    n = eb.N + 1
    J = eb.operator(_unit(n, 0), _unit(n, n - 1)) + sp.diags(eb.interior * (q0 - eb.S))
    mass = eb.interior.astype(float)
    nu_d, lead_d = eigenvalues(J.toarray(), mass, 4)
    nu_s, lead_s = sparse_eigenvalues(J, mass, bound=q0, bound_im=0.0, n_keep=4)
    assert nu_s == nu_d and nu_d > 0
    np.testing.assert_allclose(lead_s.real, lead_d.real, rtol=1e-8, atol=1e-8)
    # another shift, a complex search region: the same count
    assert sparse_eigenvalues(J, mass, bound=q0, n_keep=4, sigma=-0.5)[0] == nu_d
    # the exact count: u'' + (q0 - S - lam) u = 0 is solved by Ai, Bi of x = S - q0 + lam, and
    # lam is an eigenvalue where Ai(x0) Bi(x1) - Ai(x1) Bi(x0) = 0 (x0 = lam - q0, x1 = x0 + L)
    lam = np.linspace(1e-9, q0, 100001)
    a0, _, b0, _ = airy(lam - q0)
    a1, _, b1, _ = airy(lam - q0 + L)
    f = a0 * b1 - a1 * b0
    assert nu_s == int(np.count_nonzero(np.sign(f[1:]) != np.sign(f[:-1])))
    # the first request is only a guess (a continuation passes its last count): too
    # small, about right, or beyond k_max, the same certified count
    for k0 in (4, nu_d + 3, 2 * nu_d + 8, 1000):
        assert sparse_eigenvalues(J, mass, bound=q0, bound_im=0.0, n_keep=4, k0=k0)[0] == nu_d
    # and a count that needs more than k_max eigenvalues is refused, whatever the guess
    if nu_d > 2:
        for k0 in (1, nu_d - 1, 1000):
            with pytest.raises(RuntimeError, match="eigenvalues lie within the bound"):
                sparse_eigenvalues(J, mass, bound=q0, bound_im=0.0, n_keep=1, k0=k0, k_max=nu_d - 1)


def test_sparse_eigenvalues_count_of_hundreds():
    # a long buckled plate has hundreds of unstable eigenvalues (random set 39: 273);
    # the same model as above with q0 = 900 on [0, 30] has 284, against the exact Airy
    # count. A first request of 200 (a continuation's guess) doubles once; the old cap
    # of 256 refuses it
    from elastobif.core.stability import sparse_eigenvalues
    q0, L = 900.0, 30.0
    eb = ElementBasis.for_coefficient("chebyshev", 16, L, lambda s: q0 - s, ratio=3.0)
    n = eb.N + 1
    J = eb.operator(_unit(n, 0), _unit(n, n - 1)) + sp.diags(eb.interior * (q0 - eb.S))
    mass = eb.interior.astype(float)
    lam = np.linspace(1e-9, q0, 200001)
    a0, _, b0, _ = airy(lam - q0)
    a1, _, b1, _ = airy(lam - q0 + L)
    f = a0 * b1 - a1 * b0
    exact = int(np.count_nonzero(np.sign(f[1:]) != np.sign(f[:-1])))
    assert exact > 256
    nu, lead = sparse_eigenvalues(J, mass, bound=q0, bound_im=0.0, n_keep=4, k0=200)
    assert nu == exact
    with pytest.raises(RuntimeError, match="more than 256 eigenvalues lie within the bound"):
        sparse_eigenvalues(J, mass, bound=q0, bound_im=0.0, n_keep=4, k0=200, k_max=256)


# -- the plate on elements ----------------------------------------------------

def _plate_elements(c_min=-8.0, L=20.0, tol=1e-10):
    from elastobif.plate.problem import PlateElements, element_breaks
    return PlateElements("chebyshev", 16, element_breaks(c_min, 0.0, L, kappa=2.0), tol=tol)


def test_plate_elements_jacobian_exact():
    pe = _plate_elements()
    x = 0.3 * np.exp(-pe.basis.S / 3) * np.cos(pe.basis.S)
    p = np.array([0.25, 4.0, 2 * np.pi / 3, 0.1])
    r, J, Jp = pe.compiled.eval(x, p)
    assert sp.issparse(J) and pe.system.sparse
    np.testing.assert_allclose(r, pe.compiled.residual(x, p), atol=1e-13)
    h = 1e-6
    n = pe.N + 1
    Jfd = np.column_stack([(pe.compiled.residual(x + h * _unit(n, j), p) - pe.compiled.residual(x - h * _unit(n, j), p))
                           / (2 * h) for j in range(n)])
    np.testing.assert_allclose(J.toarray(), Jfd, atol=1e-7 * np.abs(Jfd).max())
    F, row = np.zeros(n + 1), np.linspace(1.0, 2.0, n + 1)
    B = pe.compiled.bordered_sparse(x, p, 1, F, row).toarray()
    np.testing.assert_array_equal(B[:n, :n], J.toarray())
    np.testing.assert_array_equal(B[:n, n], Jp[:, 1])
    np.testing.assert_array_equal(B[n], row)
    np.testing.assert_array_equal(F[:n], r)


def test_a_sparse_problem_holds_no_dense_square_array():
    # a sparse problem's n can be tens of thousands (random set 6's refined mesh for its
    # bounds: n = 77217, whose dense n x n buffer, never used, was 44 GiB: MemoryError)
    from elastobif.core.continuation import Continuation, ContinuationOptions
    pe = _plate_elements()
    n = pe.N + 1
    cn = Continuation(pe.system, np.array([0.25, 4.0, 2 * np.pi / 3, 0.1]), 1, ContinuationOptions(tol=1e-10))
    for obj in (pe.compiled, cn):
        big = [k for k, v in vars(obj).items() if isinstance(v, np.ndarray) and v.size >= n * n]
        assert not big, f"{type(obj).__name__} holds dense n x n arrays: {big}"


def test_plate_elements_buckling_thresholds():
    # the straight plate's branch points in S0 on elements against the exact Airy onset roots
    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.plate.linear import onset_S0
    T0, th = 0.25, 2 * np.pi / 3
    pe = _plate_elements()
    cn = Continuation(pe.system, np.array([T0, 0.0, th, 0.0]), 1, ContinuationOptions(tol=1e-10, eigen=False))
    n = pe.N + 1
    t0 = _unit(n + 1, n)
    res = cn.run(cn.initial_point(np.zeros(n + 1), t0), 0.0, 5.0, 5.0)
    bps = [res.points[i].lam for i in res.special if res.points[i].kind == "BP"]
    exact = onset_S0(T0, th, 5.0)
    assert len(bps) == len(exact) == 3
    np.testing.assert_allclose(bps, exact, atol=1e-9)


def test_plate_elements_sparse_count_matches_dense():
    # on the bent branch from the second branch point (a boundary-layer eigenvalue ~ kappa**2)
    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.core.stability import eigenvalues
    from elastobif.core.switching import branch_starts
    T0, th = 0.25, 2 * np.pi / 3
    pe = _plate_elements(c_min=-20.0, L=30.0, tol=1e-8)
    p = np.array([T0, 0.0, th, 0.0])
    opts = ContinuationOptions(tol=1e-8, eigen=False, phi0_max=1.5, ds_max=0.2)
    cn = Continuation(pe.system, p, 1, opts)
    n = pe.N + 1
    tr = cn.run(cn.initial_point(np.zeros(n + 1), _unit(n + 1, n)), 0.0, 3.5, 3.5)
    bp = [tr.points[i] for i in tr.special if tr.points[i].kind == "BP"][1]
    cn2 = Continuation(pe.system, p, 1, opts)
    b = cn2.run(branch_starts(cn, bp)[0], 0.0, 5.0, 5.0, skip_first=True, ds=1e-3)
    assert len(b.points) > 10
    for q in b.points[2::max(1, len(b.points) // 5)]:
        pp = p.copy()
        pp[1] = q.lam
        cn2.add_eigen(q)
        _, Jx, _ = pe.compiled.eval(q.y[:-1], pp)
        nd, lead = eigenvalues(Jx.toarray(), pe.system.mass, 2)
        assert q.n_unstable == nd
        np.testing.assert_allclose(q.eigs[0].real, lead[0].real, rtol=1e-8)


def test_choose_discretisation():
    from elastobif.plate.problem import ELEMENTS_ABOVE, choose_discretisation
    # the default scene's window (c small): one global polynomial
    kind, N, L = choose_discretisation(-1.5, 0.0, 1e-10)
    assert kind == "global" and N + 1 <= ELEMENTS_ABOVE
    # a long oscillatory stretch (the bent buckling branch near S0 = 40): elements
    kind, breaks, L = choose_discretisation(-120.0, 0.0, 1e-10)
    assert kind == "elements" and breaks[-1] == L and L + (-64.0) >= 6


def test_trace_beyond_one_polynomial_buckling_thresholds(tmp_path):
    """Pure buckling (T0 = 0) at theta_e = 3pi/4 and S0 near 71 (c = 2 S0 cos theta_e
    near -100, beyond N = 400 of one polynomial): trace goes onto spectral elements by
    itself, finds the branch points where 2 S0 cos theta_e = a'_n (the zeros of Ai'),
    within 1e-9, and the archive keeps the elements (the profile read back evaluates
    as stored). Without eigenvalues: the straight plate has ~400 unstable modes here,
    and the shift-invert count must find them all (~2.6 s a point; see the README).
    The unstable count on elements is checked in test_plate_elements_sparse_count_matches_dense."""
    import math

    from scipy.special import ai_zeros

    import elastobif as eb
    th = 0.75 * math.pi
    k = -2 * math.cos(th)
    lo, hi = 70.5, 71.0
    diag = eb.trace(eb.Plate(T0=0.0, S0=lo, theta_e=th), "S0", hi, switch=False, eigen=False)
    b = diag.branches[0]
    assert b.end_reason == "stop" and len(b.breaks) > 2 and b.N > 400
    ap = ai_zeros(400)[1]                         # a'_n, descending
    expect = sorted(-ap[(-ap > k * lo) & (-ap < k * hi)] / k)
    found = sorted(s.value for s in diag.special if s.kind == "BP")
    assert len(expect) >= 2 and len(found) == len(expect)
    np.testing.assert_allclose(found, expect, rtol=0, atol=1e-9)
    path = tmp_path / "el.h5"
    diag.save(path)
    back = eb.load(path)
    bb = back.branches[0]
    assert bb.breaks == b.breaks and bb.N == b.N
    sp_ = back.point("b0:-1")
    assert sp_.breaks == b.breaks
    s_ = np.linspace(0, b.L, 7)
    np.testing.assert_array_equal(bb.solution(-1)(s_), b.solution(-1)(s_))


def test_trace_refuses_beyond_the_elements():
    """Where even spectral elements would need more than ELEMENTS_N_MAX unknowns: one
    clear refusal, not a wrong answer."""
    import math

    import elastobif as eb
    with pytest.raises(ValueError, match="no affordable discretisation"):
        eb.trace(eb.Plate(T0=0.0, S0=2e4, theta_e=0.75 * math.pi), "T0", 1.0, switch=False)


def test_sparse_newton_stalled_at_rounding_is_said(kind="chebyshev"):
    """A step noise of 1e-10 (max ~3e-10 over the unknowns: the rounding of a solve at
    thousands of unknowns, above tol = 1e-10): the steps stall at that level, and the sparse Newton
    returns the iterate with status "rounding" and a message, not "no convergence"; a
    noise below tol converges as before."""
    exact_fun, ue, A, m = _pendulum(kind)
    n = len(ue)
    J0 = A + sp.diags(m * np.cos(ue))
    rng = np.random.default_rng(1)

    def noisy(level):
        def fun(u):
            F, J = exact_fun(u)
            return F + J0 @ (level * rng.standard_normal(n)), J      # a step error of ~level
        return fun
    res = newton(noisy(1e-10), np.zeros(n), 1e-10, max_iter=20, sparse=True)
    assert res.success and res.status == "rounding" and "stall" in res.message
    assert np.abs(res.y - ue).max() < 1e-8
    quiet = newton(noisy(1e-16), np.zeros(n), 1e-10, max_iter=20, sparse=True)
    assert quiet.success and quiet.status == "converged"
    # a continuation's corrector must contract: a step that grows within FLOOR * tol is
    # that rounding too, not the corrector wandering off (random set 6's branch ended at
    # ds_min on "Newton step grew from 1.39e-10 to 2.51e-10"); above it, it still fails
    for seed in range(6):
        rng = np.random.default_rng(seed)
        res = newton(noisy(1e-10), np.zeros(n), 1e-10, max_iter=20, sparse=True, contract=True)
        assert res.success and res.status == "rounding", (seed, res.message)
        assert np.abs(res.y - ue).max() < 1e-8
        loud = newton(noisy(1e-6), np.zeros(n), 1e-10, max_iter=20, sparse=True, contract=True)
        assert not loud.success and loud.status == "no contraction", (seed, loud.message)


def test_nested_elements_are_recognised():
    from elastobif.plate.problem import PlateElements, element_breaks
    from elastobif.trace import _nested
    br = element_breaks(-8.0, 0.0, 20.0, kappa=2.0)
    a = PlateElements("chebyshev", 16, br, tol=1e-10)
    half = tuple(sorted(set(br) | {0.5 * (br[0] + br[1]), 0.5 * (br[-2] + br[-1])}))
    assert _nested(a, PlateElements("chebyshev", 16, half, tol=1e-10))
    assert not _nested(a, PlateElements("chebyshev", 16, tuple(np.linspace(0.0, 20.0, len(br) + 2)), tol=1e-10))
    assert not _nested(a, PlateElements("chebyshev", 16, br[:-1] + (25.0,), tol=1e-10))


@pytest.mark.parametrize("near", [6, 2])
def test_carried_counts_match_the_airy_count_across_branch_points(monkeypatch, near):
    """The straight plate in pure buckling on elements (theta_e = 3pi/4, S0 from 70.5 to
    71: c near -100, about 210 unstable modes, three branch points): the first point
    gets a full shift-invert count, the others carry it across their steps from the
    near-zero spectra (Continuation._carry). Every count, carried or not, equals the
    exact one of the Airy relation (tests/test_resolution.py), and most were carried."""
    import math

    import elastobif as eb
    from elastobif.core import continuation as C
    from test_resolution import exact_unstable_count
    carried = []
    orig = C.Continuation._carry

    widened = []

    def spy(self, pt, ref, Jx, b, bi):
        # the straight plate's spectrum is real, so any bound on |Im mu| holds; 0.4
        # (as the bent plate's) makes the two nearest zero too few to reach past it
        ok = orig(self, pt, ref, Jx, b, max(bi, 0.4) if near == 2 else bi)
        carried.append(ok)
        widened.append(self.near_m)
        return ok
    monkeypatch.setattr(C.Continuation, "_carry", spy)
    # near = 2: too few near-zero eigenvalues at first; the carried count widens them
    # (Continuation.near_m) instead of making a full count
    monkeypatch.setattr(C, "NEAR", near)
    th = 0.75 * math.pi
    diag = eb.trace(eb.Plate(T0=0.0, S0=70.5, theta_e=th), "S0", 71.0, switch=False)
    b = diag.branches[0]
    assert len(b.breaks) > 2 and b.end_reason == "stop"
    assert sum(1 for s in diag.special if s.kind == "BP") >= 2
    checked = 0
    for i in range(len(b)):
        if b.kinds[i] == "BP":
            continue
        assert b.n_unstable[i] == exact_unstable_count(0.0, b.values[i], th), (i, b.values[i])
        checked += 1
    assert checked >= 10
    assert sum(carried) >= 0.7 * len(carried) and sum(carried) >= 10, (sum(carried), len(carried))
    if near == 2:
        assert max(widened) > 2


def test_error_bounds_on_elements_cover_the_airy_branch_points():
    """estimates=True on spectral elements (every element halved and the domain
    lengthened for the refined solve): the bounds of the straight plate's branch points
    at theta_e = 3pi/4, S0 from 70.5 to 71, are never below their true errors against the
    zeros of Ai', and every stored point gets a finite bound below tol."""
    import math

    from scipy.special import ai_zeros

    import elastobif as eb
    th = 0.75 * math.pi
    k = -2 * math.cos(th)
    diag = eb.trace(eb.Plate(T0=0.0, S0=70.5, theta_e=th), "S0", 71.0, switch=False, eigen=False,
                    estimates=True)
    b = diag.branches[0]
    assert len(b.breaks) > 2 and diag.problems() == []
    assert any(b.estimated) and all(np.isfinite(b.errors)) and max(b.errors) <= b.tol
    ap = ai_zeros(400)[1]
    expect = sorted(-ap[(-ap > k * 70.5) & (-ap < k * 71.0)] / k)
    bps = sorted((s for s in diag.special if s.kind == "BP"), key=lambda s: s.value)
    assert len(bps) == len(expect) >= 2
    for s, e in zip(bps, expect):
        assert b.errors[s.index] >= abs(s.value - e), (s.value, e, b.errors[s.index])


def test_hopf_points_on_elements_match_one_polynomial(monkeypatch):
    """The mirror bent half of the default scene continued in theta_e crosses two Hopf
    points (tests/test_stability_tracking.py). Restarted on 14 spectral elements (the
    sparse path: shift-invert counts with the bent plate's bound on |Im|, the pair found
    among the leading eigenvalues and located by shift-invert at a complex shift), the
    Hopf points and their frequencies agree with those of one polynomial (dense path),
    a different discretisation and a different eigenvalue solver: to 1e-9 in theta_e and
    1e-7 relative in omega. The pairs are at omega = 46.6 and 512: the count needs the
    bound b_im = b (BENT_IM = None), beyond the default heuristic 0.5."""
    import math

    import elastobif as eb
    from elastobif.plate import problem
    monkeypatch.setattr(problem, "BENT_IM", None)
    from elastobif.diagram import StartPoint
    from elastobif.plate.problem import element_discretisation
    from elastobif.trace import _transfer
    d0 = eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4), "T0", 6.0, at=(4.0,), switch=True)
    at = next(s.label for s in d0.special if s.kind == "AT" and abs(s.value - 4.0) < 1e-12 and s.phi0 > 0)
    sp = d0.point(at)
    glob = sorted((s.value, s.omega) for s in eb.trace(sp, "theta_e", 0.1).special if s.kind == "HB")
    breaks = tuple(np.linspace(0.0, sp.L, 15))
    disc = element_discretisation(sp.basis, 16, breaks, "robin", 1e-10, "plate")
    spe = StartPoint(sp.plate, _transfer(sp, disc), sp.basis, disc.N, disc.L, kind=sp.kind, breaks=breaks)
    de = eb.trace(spe, "theta_e", 0.1)
    assert all(len(b.breaks) > 2 for b in de.branches)
    el = sorted((s.value, s.omega) for s in de.special if s.kind == "HB")
    assert len(glob) == len(el) == 2 and de.problems() == []
    for (vg, wg), (ve, we) in zip(glob, el):
        assert abs(vg - ve) < 1e-9 and abs(wg - we) < 1e-7 * wg, ((vg, wg), (ve, we))


def test_refined_fallback_newton_on_elements():
    """The refined solve's fallback Newton (at the trace's own tol) on a sparse
    continuation: it factorises the sparse bordered Jacobian (it once passed it to the
    dense LU and raised), and from a perturbed point of the Airy branch it returns to
    the straight plate, which is exact on any mesh."""
    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.trace import newton_at
    pe = _plate_elements()
    cn = Continuation(pe.system, np.array([0.25, 0.0, 2 * np.pi / 3, 0.0]), 1,
                      ContinuationOptions(tol=1e-10, eigen=False))
    assert cn.sparse
    n = pe.N + 1
    y = np.append(1e-3 * np.exp(-pe.basis.S), 1.0)      # S0 = 1: below the first onset
    row = _unit(n + 1, n)
    res = newton_at(cn, y, row, 1e-10)
    assert res is not None
    assert np.abs(res.y[:-1]).max() < 1e-12 and res.y[-1] == 1.0


def test_leading_eigenvalues_with_an_isolated_top():
    """The carried count's leading eigenvalues where the largest lies far above the
    rest (the meniscus layer's ~kappa**2 on strongly bent plates): split shifts give
    the same six as a dense solve."""
    from elastobif.core.continuation import _leading_near
    rng = np.random.default_rng(3)
    n = 600
    d = np.concatenate([[12648.0], -np.linspace(0.85, 400.0, n - 1)])
    J = sp.diags(d) + sp.random(n, n, density=3.0 / n, random_state=rng) * 1e-3
    mass = np.ones(n)
    exact = np.linalg.eigvals(J.toarray())
    exact = exact[np.argsort(-exact.real)][:6]
    prev = exact * (1 + 1e-3)          # the last point's, a little off
    got = _leading_near(sp.csc_matrix(J), mass, prev, 2e4, 6)
    np.testing.assert_allclose(got, exact, rtol=1e-7)


def test_branch_re_discretised_at_its_branch_point_still_leaves_it():
    """Random set 54 (T0 = 5.80, theta_e = 1.97, the straight plate on N = 178): the bent
    branches of its branch points at S0 = 31.42 and 32.23 need a finer mesh at once, and
    the trace re-discretises them at their first point, the branch point. The restart
    there must still leave the branch point: once it restarted as from an ordinary
    point, found det Jx go from 0 (the branch point) to -1 on every step, rejected them
    all, and ended each branch after one point (ds_min)."""
    import elastobif as eb
    p = eb.Plate(T0=5.804768771425169, S0=27.003597623532478, theta_e=1.9729934732438106)
    d = eb.trace(p, "S0", 32.404317148238974, switch=False, eigen=False)
    bp = next(s for s in d.special if s.kind == "BP" and abs(s.value - 31.4217) < 1e-3)
    sp = d.point(bp.label)
    assert (sp.N, sp.L) == (178, 34.75)
    d2 = eb.trace(sp, "S0", 32.4, switch=True, depth=1, ds_max=0.432, max_steps=8)
    bent = [b for b in d2.branches if b.parent]
    assert len(bent) == 4
    for b in bent:
        assert len(b) > 5 and len(b.breaks) > 2, (len(b), b.end_reason)
        assert not b.end_reason.startswith("ds_min") and abs(b.phi0[1]) > 0


def _airy_newton(eb, c, exact):
    """``Phi'' = (S + c) Phi``, Dirichlet data from ``Ai``, as the plate is solved: a
    :class:`CompiledBVP` with the element operator as its sparse linear part (in extended
    precision where ``exact``), by the sparse Newton; max error relative to ``max|Ai|``."""
    import casadi as ca
    from elastobif.core.basis import LD
    from elastobif.core.bvp import CompiledBVP
    n = eb.N + 1
    dt = LD if exact else float
    e0, eN = np.zeros(n, dtype=dt), np.zeros(n, dtype=dt)
    e0[0] = eN[-1] = 1
    A = eb.operator(e0, eN, exact=exact)
    x, p = ca.SX.sym("x", n), ca.SX.sym("p", 1)
    idx = [int(i) for i in np.flatnonzero(eb.interior)]
    g = ca.SX.zeros(n)
    g[idx] = -ca.DM(eb.S[idx] + c) * x[idx]
    g[0], g[n - 1] = -airy(c)[0], -airy(eb.L + c)[0]
    bvp = CompiledBVP(x, p, g, linear=A)

    def fun(y):
        r, J, _ = bvp.eval(y, [0.0])
        return r, J
    res = newton(fun, np.zeros(n), 1e-15, max_iter=8, sparse=True)
    ex = airy(eb.S + c)[0]
    return float(np.abs(res.y - ex).max() / np.abs(ex).max())


def test_a_long_mesh_solves_to_the_extended_precisions_floor():
    # 6097 unknowns on elements of 0.1 to 0.4 (the plate's long buckled sets have such
    # meshes): in double the second-derivative rows (entries ~ p**4 / h**2 = 6e6) leave
    # the solution a rounding error of 1e-11 that no Newton step removes; with the
    # operator and the residual in extended precision (the Jacobian still in double)
    # it is the extended precision's, below the accuracy of Ai itself here
    c, L = -50.0, 65.0
    eb = ElementBasis("chebyshev", 16, tuple(wavelength_breaks(L, lambda s: s + c, 16, ratio=0.75)))
    assert eb.N + 1 > 6000
    err_exact, err_double = _airy_newton(eb, c, True), _airy_newton(eb, c, False)
    assert err_exact < 3e-13
    assert err_exact < err_double / 10
    # the double operator is the extended one rounded, and both assemble the same rows
    assert abs(eb.operator(eb.D_first_exact, eb.D_last_exact, exact=True).astype(float)
               - eb.operator(eb.D_first, eb.D_last)).max() == 0
