"""Hysteresis dtheta = 0.2: G' jumps where Z_L = Z_R, at Phi(0) = -dtheta/2 (docs/model.md).

Z(a) = 2 sin(pi/4 - a/2) is one-to-one on (-pi/2, 3pi/2), so
Z(theta_L - p) = Z(theta_R + p) exactly at p = (theta_L - theta_R)/2 = -dtheta/2.
Continuations that cross it (the branch not connected to the straight plate, at
H/Hc = 1.71, r = 250 as in fig:h4, reached by restart; in theta_e, and from
three of its points in S0) must not stall there (no 'ds_min' end), must not
report a branch point there, and every stored point must be a solution.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import optimize

import elastobif as eb
from elastobif.plate.model import meniscus_rise, torque_G

from _stress import assert_finite, assert_points_solve

DTHETA = 0.2
X, R = 1.71, 250.0


def kink(theta_e):
    tl, tr = theta_e - DTHETA / 2, theta_e + DTHETA / 2
    return optimize.brentq(lambda p: meniscus_rise(tl - p) - meniscus_rise(tr + p), -1.0, 1.0,
                           xtol=1e-15, rtol=1e-15)


@pytest.mark.parametrize("theta_e", [0.5, 1.3, 2.1, 2.9])
def test_the_kink_is_at_minus_half_dtheta(theta_e):
    p = kink(theta_e)
    assert_allclose(p, -DTHETA / 2, rtol=0, atol=1e-14)
    # and G' really jumps there: one-sided slopes differ by T0-independent amounts
    tl, tr = theta_e - DTHETA / 2, theta_e + DTHETA / 2
    h = 1e-6
    left = (torque_G(p, tl, tr) - torque_G(p - h, tl, tr)) / h
    right = (torque_G(p + h, tl, tr) - torque_G(p, tl, tr)) / h
    assert abs(float(left) - float(right)) > 1e-3


@pytest.fixture(scope="module")
def disconnected():
    """The disconnected branch at dtheta = 0.2, from theta_e = 1.3 (Phi(0) < 0) up to 3."""
    d0 = eb.trace(eb.Plate.from_ratio(X, R, 0.1), "theta_e", 3.0, at=[1.3], switch=True, eigen=False)
    label = next(s.label for s in d0.special if s.kind == "AT" and s.phi0 < 0)
    hyst = eb.trace(d0.point(label), "dtheta", DTHETA, switch=False, eigen=False)
    assert hyst.branches[-1].end_reason == "stop"
    start = hyst.point(f"b{len(hyst.branches) - 1}:-1")
    assert start.plate.dtheta == DTHETA and start.profile[0] < -DTHETA / 2
    up = eb.trace(start, "theta_e", 3.0, at=[1.9, 2.1], switch=False, eigen=True)
    return up


def _crosses(b, p):
    ph = np.asarray(b.phi0) - p
    return np.flatnonzero(np.sign(ph[:-1]) != np.sign(ph[1:]))


def _check(diag):
    p = -DTHETA / 2
    b = diag.branches[0]
    assert not b.end_reason.startswith("ds_min"), b.end_reason
    assert b.end_reason == "stop", b.end_reason
    assert _crosses(b, p).size >= 1, f"phi0 from {b.phi0[0]} to {b.phi0[-1]} does not cross {p}"
    assert not [s for s in diag.special if s.kind == "BP"], \
        f"branch points reported on an imperfect branch: {[(s.value, s.phi0) for s in diag.special]}"
    assert_finite(diag, eigen=True)
    assert_points_solve(diag)


def test_theta_e_through_the_kink(disconnected):
    _check(disconnected)


@pytest.mark.parametrize("label, stop", [("AT1", 2.7), ("AT2", 2.7)])
def test_S0_through_the_kink(disconnected, label, stop):
    sp = disconnected.point(label)
    assert sp.profile[0] < -DTHETA / 2
    diag = eb.trace(sp, "S0", stop, switch=False, eigen=True)
    _check(diag)


def test_S0_through_the_kink_with_tiny_steps(disconnected):
    """Steps of 1e-3 near the kink: some correctors land within a hair of it."""
    sp = disconnected.point("AT2")
    S0 = sp.plate.S0
    diag = eb.trace(sp, "S0", S0 + 0.2, switch=False, eigen=False, ds_max=1e-3)
    b = diag.branches[0]
    assert not b.end_reason.startswith("ds_min"), b.end_reason
    assert b.end_reason == "stop", b.end_reason
    near = np.min(np.abs(np.asarray(b.phi0) + DTHETA / 2))
    assert near < 1e-3
    assert _crosses(b, -DTHETA / 2).size == 1
    assert not [s for s in diag.special if s.kind == "BP"]
    assert_finite(diag)
    assert_points_solve(diag)


def test_restart_exactly_on_the_kink(disconnected):
    """Solve for the point of the branch whose Phi(0) is the kink itself (Keller on
    the monitored component, as the continuation lands on phi0_max), then restart
    from it both ways in theta_e."""
    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.diagram import StartPoint
    from elastobif.plate.problem import discretisation
    from _stress import point_params
    b = disconnected.branches[0]
    i = int(_crosses(b, -DTHETA / 2)[0])
    disc = discretisation(b.basis, b.N, b.L, "robin", b.tol)
    k = 2  # theta_e
    cont = Continuation(disc.system, point_params(b, i), k, ContinuationOptions(tol=b.tol, eigen=False))
    y0 = np.append(b.profiles[i], b.values[i])
    e = np.zeros(b.N + 2)
    e[0] = 1.0
    t_ref = np.zeros(b.N + 2)
    t_ref[-1] = 1.0
    pt, res = cont.solve_at(y0, t_ref, e, -DTHETA / 2)
    assert pt is not None, res.message
    assert abs(pt.y[0] + DTHETA / 2) < 1e-14
    th = pt.lam
    assert b.values[i] < th < b.values[i + 1]
    sp = StartPoint(b.plate_at(i).with_(theta_e=th), pt.y[:-1].copy(), b.basis, b.N, b.L)
    for stop in (3.0, 1.3):
        diag = eb.trace(sp, "theta_e", stop, switch=False, eigen=True)
        r = diag.branches[0]
        assert r.end_reason == "stop", r.end_reason
        assert r.values[-1] == stop
        assert abs(r.phi0[0] + DTHETA / 2) < 1e-12
        assert not [s for s in diag.special if s.kind == "BP"]
        assert_finite(diag, eigen=True)
        assert_points_solve(diag)
