"""The compiled BVP residual of the generic core, against values written out by hand."""

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from elastobif.core.bvp import CompiledBVP


@pytest.mark.parametrize("linear", [None, np.diag([1.0, 2.0, 3.0])])
def test_residual_with_structural_zeros(linear):
    """g = [0, p x1**2, 0] with the zeros structural (rows wholly in the linear part):
    CasADi used to write the one nonzero into row 0 of the dense output."""
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 1)
    g = ca.vertcat(ca.SX(1, 1), p * x[1] ** 2, ca.SX(1, 1))
    cb = CompiledBVP(x, p, g, linear=linear)
    xv, pv = np.array([1.0, 2.0, 3.0]), np.array([2.0])
    A = np.zeros((3, 3)) if linear is None else linear
    r, Jx, Jp = cb.eval(xv, pv)
    assert_allclose(r, A @ xv + [0.0, 8.0, 0.0], rtol=0, atol=1e-15)
    assert_allclose(Jx, A + np.array([[0, 0, 0], [0, 8.0, 0], [0, 0, 0]]), rtol=0, atol=1e-15)
    assert_allclose(Jp[:, 0], [0.0, 4.0, 0.0], rtol=0, atol=1e-15)
    F, B = np.zeros(4), np.zeros((4, 4), order="F")
    cb.eval_bordered(xv, pv, 0, F, B)
    assert_allclose(F[:3], r, rtol=0, atol=1e-15)
    assert_allclose(B[:3, :3], Jx, rtol=0, atol=1e-15)
    assert_allclose(B[:3, 3], Jp[:, 0], rtol=0, atol=1e-15)


def elastica(N=48, basis="chebyshev"):
    """theta'' + P sin(theta) = 0 on [0, 1], theta'(0) = theta'(1) = 0, collocated by the core
    alone (no plate): branch points of the trivial branch at P = (n pi)**2."""
    from elastobif.core.basis import Basis
    from elastobif.core.bvp import BVPSystem
    b = Basis(basis, N, 1.0)
    x = ca.SX.sym("theta", N + 1)
    p = ca.SX.sym("p", 1)
    A = np.vstack((b.D[0], b.D2[1:N], b.D[N]))
    g = ca.vertcat(ca.SX(1, 1), p[0] * ca.sin(x[1:N]), ca.SX(1, 1))
    cb = CompiledBVP(x, p, g, name="elastica", linear=A)
    mass = np.ones(N + 1)
    mass[[0, N]] = 0.0
    return BVPSystem(cb, b.w, mass, ("P",), monitor=None)


def test_elastica_branch_points_and_switching_without_a_monitor():
    """Every branch point P = (n pi)**2 of the trivial branch is located (the generic
    core used to call the bordered matrix singular near them and lose them), and
    switching works on a system without a monitored component (it used to raise
    'truth value of an array is ambiguous')."""
    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.core.switching import branch_starts
    sysm = elastica()
    opts = ContinuationOptions(tol=1e-10, ds_max=2.0)
    cont = Continuation(sysm, np.array([1.0]), 0, opts)
    t0 = np.zeros(sysm.n + 1)
    t0[-1] = 1.0
    first = cont.initial_point(np.append(np.zeros(sysm.n), 1.0), t0)
    res = cont.run(first, 1.0, 100.0, 100.0)
    assert res.end_reason == "stop"
    bps = [res.points[i].lam for i in res.special if res.points[i].kind == "BP"]
    assert_allclose(bps, [(k * np.pi) ** 2 for k in (1, 2, 3)], rtol=1e-9)
    bp = next(res.points[i] for i in res.special if res.points[i].kind == "BP")
    starts = branch_starts(cont, bp)
    assert len(starts) == 2
    assert_allclose(starts[0].t, -starts[1].t, rtol=0, atol=1e-14)
    # onto the first buckled mode, where exactly P = 4 K(m)**2, m = sin(theta(0)/2)**2
    # (Neumann ends: theta(0) is the amplitude; scipy's ellipk takes the parameter m)
    from scipy.special import ellipk
    out = cont.run(starts[0], 1.0, 30.0, 30.0, skip_first=True, ds=0.05)
    pts = out.points[1:]
    assert len(pts) >= 5
    theta0 = np.array([q.y[0] for q in pts])
    assert np.abs(theta0).max() > 1.0
    P = np.array([q.lam for q in pts])
    assert_allclose(P, 4 * ellipk(np.sin(theta0 / 2) ** 2) ** 2, rtol=1e-8)


def test_generic_options_take_any_monitor_bound():
    """pi/2 is the plate's limit, not the core's (Bratu's u(1/2) goes past 1.5)."""
    from elastobif.core.continuation import ContinuationOptions
    assert ContinuationOptions(phi0_max=10.0).phi0_max == 10.0
    with pytest.raises(ValueError, match="phi0_max"):
        ContinuationOptions(phi0_max=0.0)
    import math
    import elastobif as eb
    with pytest.raises(ValueError, match="below pi/2"):
        eb.trace(eb.Plate(S0=10.0), "T0", 6.0, phi0_max=1.6)
