"""The user BVP of elastobif.core.problem: collocation, exact Jacobian, spectra, errors."""

import math

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from elastobif.core.newton import newton
from elastobif.core.problem import BVP
from elastobif.core.stability import eigenvalues


def bratu1(**kw):
    return BVP(lambda s, y, p: [y[1], -p["lam"] * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
               (0.0, 1.0), {"lam": 1.0}, mass=[[0, 0], [1, 0]], **kw)


def bratu2(**kw):
    return BVP(lambda s, y, p: [-p.lam * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
               (0.0, 1.0), {"lam": 1.0}, order=2, **kw)


def auto_bvp():
    """AUTO-07p's demo bvp: u'' = -(p1 pi)**2 u + u**2, u(0) = u(1) = 0, p2 = integral of u."""
    return BVP(lambda s, y, p: [-(p["p1"] * math.pi) ** 2 * y[0] + y[0] ** 2],
               lambda ya, yb, p: [ya[0], yb[0]], (0.0, 1.0), {"p1": 1.0, "p2": 0.0}, order=2,
               integrals=lambda s, y, p: [y[0] - p["p2"]], free=("p2",))


def free_in_fun():
    """A free parameter inside fun (a column shared by every collocation row), two components."""
    return BVP(lambda s, y, p: [p["c"] * y[0] + s * y[1] ** 2, y[1] * ca.sin(y[0]) - p["c"] * p["d"]],
               lambda ya, yb, p: [ya[0], yb[0], ya[1] - p["d"], yb[1]], (0.0, 1.5), {"c": 0.5, "d": 0.2},
               order=2, integrals=lambda s, y, p: [y[0] - 1.0], free=("c",))


def odd_problem():
    """Two components, order 2, y' and s in fun, mixed and periodic-looking conditions."""
    def fun(s, y, p):
        u, v, du, dv = y[0], y[1], y[2], y[3]
        return [p["a"] * ca.sin(u) * dv + s * v ** 2 - du, ca.exp(-s) * u * v + p["b"] * du ** 2]

    def bc(ya, yb, p):
        return [ya[0] - 0.1, yb[0] + ya[1] - p["b"], ya[2] - yb[3], yb[1] * yb[1] - 0.2]
    return BVP(fun, bc, (-0.5, 2.0), {"a": 0.3, "b": 0.7}, order=2, mass=[1.0, 2.0])


@pytest.mark.parametrize("make", [bratu1, bratu2, auto_bvp, free_in_fun, odd_problem])
@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
def test_exact_jacobian_against_central_differences(make, basis):
    prob = make()
    d = prob.discretise(basis, 14)
    rng = np.random.default_rng(3)
    x = 0.3 * rng.standard_normal(d.layout.size)
    p = np.array(list(prob.params.values())) + 0.1
    r, Jx, Jp = (np.array(a) for a in d.compiled.eval(x, p))
    h = 1e-6
    for j in range(d.layout.size):
        e = np.zeros_like(x)
        e[j] = h
        fd = (d.compiled.residual(x + e, p) - d.compiled.residual(x - e, p)) / (2 * h)
        assert_allclose(Jx[:, j], fd, rtol=0, atol=1e-6 * max(1.0, np.abs(Jx).max()))
    for k in range(p.size):
        e = np.zeros_like(p)
        e[k] = h
        fd = (d.compiled.residual(x, p + e) - d.compiled.residual(x, p - e)) / (2 * h)
        assert_allclose(Jp[:, k], fd, rtol=0, atol=1e-6 * max(1.0, np.abs(Jp).max()))
    assert_allclose(r, d.compiled.residual(x, p), rtol=0, atol=1e-12)


def test_linear_terms_go_to_the_linear_part():
    """y0' = y1 is constant in the Jacobian: only lam exp(y0) is left to CasADi, one
    nonzero per node (P is applied in NumPy), and the two boundary rows."""
    d = bratu1().discretise("chebyshev", 20)
    assert d.compiled._nz.size == 21 + 2
    # with y' in the nonlinear part the collocation rows are dense through D and P
    prob = BVP(lambda s, y, p: [-p["lam"] * ca.exp(y[0]) * y[1] ** 2], lambda ya, yb, p: [ya[0], yb[0]],
               (0.0, 1.0), {"lam": 1.0}, order=2)
    assert prob.discretise("chebyshev", 20).compiled._nz.size == 19 * 21 + 2


@pytest.mark.parametrize("make,mass", [(bratu1, 1.0), (bratu2, 1.0), (lambda: bratu2(mass=[4.0]), 4.0)])
@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
def test_spectrum_of_the_laplacian(make, mass, basis):
    """At lam = 0 the linearisation is u'' = mass lambda u with Dirichlet ends: lambda = -(k pi)**2 / mass.
    The first-order form has a singular mass: its hidden constraint is eliminated exactly."""
    prob = make()
    d = prob.discretise(basis, 40)
    x = np.zeros(d.layout.size)
    _, J, _ = d.compiled.eval(x, np.array([0.0]))
    n_unstable, lead = eigenvalues(np.array(J), d.mass, 6)
    assert n_unstable == 0
    assert_allclose(lead, -(np.arange(1, 7) * np.pi) ** 2 / mass, rtol=1e-9)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
def test_spectral_convergence_on_an_exact_solution(order, basis):
    """u'' = u + s, u(0) = 0, u'(1) = cosh(1) - 1: u = sinh(s) - s."""
    if order == 2:
        prob = BVP(lambda s, y, p: [y[0] + s], lambda ya, yb, p: [ya[0], yb[1] - (math.cosh(1) - 1)],
                   (0.0, 1.0), {"k": 0.0}, order=2)
    else:
        prob = BVP(lambda s, y, p: [y[1], y[0] + s], lambda ya, yb, p: [ya[0], yb[1] - (math.cosh(1) - 1)],
                   (0.0, 1.0), {"k": 0.0})
    errs = []
    for N in (8, 12, 16):
        d = prob.discretise(basis, N)
        res = newton(lambda x: d.compiled.eval(x, np.array([0.0]))[:2], np.zeros(d.layout.size), 1e-13)
        assert res.success
        sol = d.solution(res.y)
        s = np.linspace(0, 1, 37)
        errs.append(np.abs(sol(s)[0] - (np.sinh(s) - s)).max())
    assert errs[-1] < 1e-13
    assert errs[0] > 1e3 * errs[-1]          # spectral: each step in N gains orders


def test_integral_condition_with_a_free_parameter():
    """u'' = c, u(0) = u(1) = 0, integral of u = 1: u = c s (s - 1) / 2, c = -12."""
    prob = BVP(lambda s, y, p: [p["c"]], lambda ya, yb, p: [ya[0], yb[0]], (0.0, 1.0), {"c": 0.0, "mu": 0.0},
               order=2, integrals=lambda s, y, p: [y[0] - 1.0], free=("c",))
    d = prob.discretise("chebyshev", 12)
    res = newton(lambda x: d.compiled.eval(x, np.array([0.0, 0.0]))[:2], np.zeros(d.layout.size), 1e-13)
    assert res.success
    sol = d.solution(res.y)
    assert_allclose(sol.params["c"], -12.0, rtol=1e-12)
    s = np.linspace(0, 1, 11)
    assert_allclose(sol(s)[0], -6.0 * s * (s - 1), rtol=0, atol=1e-12)


def test_half_line_truncated_with_a_far_end_condition():
    """u'' = u on (0, inf), u(0) = 1, the decaying far-end condition u'(L) + u(L) = 0: u = exp(-s)."""
    prob = BVP(lambda s, y, p: [y[0]], lambda ya, yb, p: [ya[0] - 1.0, yb[1] + yb[0]], (0.0, math.inf),
               {"k": 0.0}, order=2, L=20.0)
    assert prob.domain == (0.0, 20.0)
    d = prob.discretise("chebyshev", 60)
    res = newton(lambda x: d.compiled.eval(x, np.array([0.0]))[:2], np.zeros(d.layout.size), 1e-13)
    s = np.linspace(0, 20, 41)
    assert_allclose(d.solution(res.y)(s)[0], np.exp(-s), rtol=0, atol=1e-12)


def test_monitor_is_the_component_at_its_point():
    prob = bratu2(monitor=(0, 0.3))
    d = prob.discretise("chebyshev", 16)
    x = d.state(lambda s: np.sin(np.pi * s)[None, :])
    assert_allclose(x[d.layout.monitor_index], math.sin(0.3 * math.pi), rtol=1e-10)
    r = d.compiled.residual(x, np.array([0.0]))
    assert abs(r[-1]) < 1e-14
    assert prob.monitor_name == "y0(0.3)"


@pytest.mark.parametrize("kwargs,match", [
    (dict(fun=lambda s, y, p: [y[1], y[0]], bc=lambda ya, yb, p: [ya[0]], domain=(0, 1), params={"a": 0.0}),
     "1 boundary and 0 integral conditions for 2 components of order 1 and 0 free parameters: 2"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(1, 0), params={"a": 0.0},
          order=2), "a < b"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, math.inf),
          params={"a": 0.0}, order=2), "needs L"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, 1), params={},
          order=2), "params"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, 1), params={"a": 0.0},
          order=3), "order"),
    (dict(fun=lambda s, y, p: [y[0] * p["nope"]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, 1),
          params={"a": 0.0}, order=2, components=("u",)), "KeyError"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, 1), params={"a": 0.0},
          order=2, free=("b",)), "free parameter 'b'"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, 1), params={"a": 0.0},
          order=2, mass=[[1.0]]), "mass"),
    (dict(fun=lambda s, y, p: [y[0]], bc=lambda ya, yb, p: [ya[0], yb[0]], domain=(0, 1), params={"a": 0.0},
          order=2, monitor=(0, 2.0)), "outside the domain"),
])
def test_bad_problems_say_what_is_wrong(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BVP(**kwargs)
