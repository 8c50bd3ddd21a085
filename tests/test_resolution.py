"""The automatic resolution against exact oracles where it used to fail silently.

* the count of unstable eigenvalues of the straight plate, exact from the Airy
  relation ``Ai'(c + lam) / Ai(c + lam) = -kappa`` (docs/model.md), with
  ``kappa = 2 T0 sin(theta_e) cos(pi/4 - theta_e/2)``: for large ``kappa`` the
  unstable mode is a boundary layer ``~ exp(-kappa S)`` at ``S = 0``;
* the branch point at huge ``S0`` (``c`` of order 1e6: the modes decay over
  ``1/sqrt(c)``), exact from the large-argument series of ``Ai'/Ai``;
* a domain length ``L`` given without ``N`` gets the ``N`` that resolves it; a
  resolution the user fixes too coarse is flagged on every point.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import optimize, special

import elastobif as eb
from elastobif.plate.model import C_MIN, choose_resolution

DEG = math.pi / 180


def kappa_of(T0, theta_e):
    return 2 * T0 * math.sin(theta_e) * math.cos(math.pi / 4 - theta_e / 2)


def airy_ratio(mu):
    """``Ai'/Ai(mu)`` for ``mu > 0``: scipy's scaled Airy up to 1e4, then the series
    ``-sqrt(mu) - 1/(4 mu) + 5/(32 mu**2.5)`` (next term below 1e-12 there)."""
    if mu <= 1e4:
        ai, aip, _, _ = special.airye(mu)
        return aip / ai
    return -math.sqrt(mu) - 1 / (4 * mu) + 5 / (32 * mu**2.5)


def exact_unstable_count(T0, S0, theta_e):
    """Roots ``mu > c`` of ``Ai'(mu) + kappa Ai(mu)`` (eigenvalues ``lam = mu - c > 0``).

    On ``mu > 0``, ``Ai > 0`` and ``Ai'/Ai`` decreases from ``Ai'(0)/Ai(0)`` to
    ``-inf``: one root there iff ``Ai'/Ai(max(c, 0)) + kappa > 0``. On ``c < mu < 0``
    (buckling, ``c >= -200``) the roots are counted as sign changes on a grid far
    finer than the spacing of Airy zeros there (> 0.2)."""
    kap = kappa_of(T0, theta_e)
    c = 2 * S0 * math.cos(theta_e)
    n = 0
    if c < 0:
        mu = np.linspace(c, 0.0, int(-c / 0.002) + 2)
        ai, aip, _, _ = special.airy(mu)
        h = aip + kap * ai
        n += int(np.count_nonzero(np.sign(h[1:]) != np.sign(h[:-1])))
    if airy_ratio(max(c, 1e-300)) + kap > 0:
        n += 1
    return n


def largest_S0(theta_e, tol):
    """The largest S0 (within 1%) that a trace at theta_e accepts, capped at 1e6.

    For buckling angles (c = 2 S0 cos theta_e < 0) the oscillatory part of the plate
    grows with -c until no N up to 400 resolves it; the bound is found by bisection
    on the automatic resolution (which refuses beyond it, test_refused_beyond_affordable)."""
    if math.cos(theta_e) >= 0:
        return 1e6

    def accepted(c):
        try:
            choose_resolution(c, 0.0, tol)
            return True
        except ValueError:
            return False
    lo, hi = 0.0, C_MIN
    while hi - lo > 0.5:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if accepted(-mid) else (lo, mid)
    return 0.99 * lo / (-2 * math.cos(theta_e))


CASES = [(th, S0) for th in (1, 20, 45, 90, 135, 179) for S0 in (0.0, 10.0, None)]


@pytest.mark.parametrize("theta_deg,S0", CASES)
def test_straight_plate_stability_matches_airy_count(theta_deg, S0):
    th = theta_deg * DEG
    S0 = largest_S0(th, 1e-8) if S0 is None else S0
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=th), "T0", 1000.0, switch=False, tol=1e-8)
    b = diag.branches[0]
    assert b.end_reason == "stop", b.end_reason
    checked = 0
    for i in range(len(b)):
        if b.phi0[i] != 0.0 or b.kinds[i] == "BP":
            continue    # exactly at a branch point the count is ambiguous
        if "stability" in b.flags[i]:
            continue    # not certified, and said so (checked below)
        pl = b.plate_at(i)
        assert b.n_unstable[i] == exact_unstable_count(pl.T0, pl.S0, pl.theta_e), \
            f"T0 = {pl.T0:.6g}: n_unstable {b.n_unstable[i]}, exact {exact_unstable_count(pl.T0, pl.S0, pl.theta_e)}"
        checked += 1
    assert checked >= 5
    # uncertified counts only where the layer 1/kappa is too thin for N <= 400 on this L
    for i in range(len(b)):
        if "stability" in b.flags[i]:
            assert b.N == 400 and kappa_of(b.values[i], th) * b.L > 3000, (b.N, b.L, b.values[i])
            assert any("stability" in p for p in diag.problems())


def test_leading_eigenvalue_of_the_boundary_layer_mode():
    """theta_e = 20deg, S0 = 10, T0 = 491.6: lam ~ 7.6e4 (the issue's case), within 1%."""
    th, S0, T0 = 20 * DEG, 10.0, 491.6
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=th), "T0", 500.0, at=[T0], switch=False)
    b = diag.branches[0]
    i = b.kinds.index("AT")
    c, kap = 2 * S0 * math.cos(th), kappa_of(T0, th)
    mu = optimize.brentq(lambda m: airy_ratio(m) + kap, 1.0, 4 * kap**2)
    assert_allclose(b.eigenvalues[i][0].real, mu - c, rtol=1e-2)
    assert b.n_unstable[i] == 1


def test_branch_point_at_huge_S0():
    """S0 = 1e6, theta_e = pi/4: c = sqrt(2) 1e6 and T0c = -(Ai'/Ai)(c) / (2 sin cos(pi/8))."""
    th = math.pi / 4
    c = 2e6 * math.cos(th)
    T0c = -airy_ratio(c) / kappa_of(1.0, th)
    diag = eb.trace(eb.Plate(S0=1e6, theta_e=th), "T0", 2000.0, switch=False)
    bps = [s.value for s in diag.special if s.kind == "BP"]
    assert len(bps) == 1
    assert_allclose(bps[0], T0c, rtol=1e-9)


@pytest.mark.parametrize("L", [0.1, 1000.0])
def test_given_L_gets_its_own_N(L):
    """--L without --N: the N that resolves that L (the branch point exact to 1e-9)."""
    diag = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, L=L, switch=False)
    bps = [s.value for s in diag.special if s.kind == "BP"]
    assert len(bps) == 1
    assert_allclose(bps[0], 2.891616200409, rtol=1e-9)
    assert not diag.problems()


def test_user_resolution_too_coarse_is_flagged():
    """N fixed by the user below what the window needs: every point flagged, a problem reported."""
    diag = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, N=16, L=40.0, switch=False)
    assert diag.branches[0].N == 16
    b = diag.branches[0]
    assert all("unresolved" in f for f in b.flags)
    assert any("flagged" in p for p in diag.problems())


def test_error_estimate_above_tol_is_flagged():
    """N = 30 fixed on the bent branch (enough for the neutral modes, so no a priori
    flag; not for every bent profile): a point is flagged exactly where its own
    estimate exceeds tol, and both kinds occur. The tail estimates (no bounds); with
    the bounds (estimates=True) every point of this branch is above tol."""
    d = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, at=[4.0])
    start = next(d.point(s.label) for s in d.special if s.kind == "AT" and s.phi0 > 0)
    r = eb.trace(start, "T0", 6.0, N=30, L=4.75, switch=False, estimates=False)
    b = r.branches[0]
    assert b.N == 30
    over = [e > b.tol for e in b.errors]
    assert any(over) and not all(over)
    assert b.flags == ["unresolved" if o else "" for o in over]
    assert any("flagged (unresolved)" in p for p in r.problems())


def test_beyond_one_polynomial_goes_onto_elements():
    """Beyond the largest S0 one polynomial affords (N <= 400): not a refusal, the trace
    goes onto spectral elements, and its branch point in T0 is the exact onset
    ``T0 = -(Ai'/Ai)(c) / kappa_of(1, theta_e)`` (the refusal beyond the elements:
    tests/test_elements.py)."""
    th = 135 * DEG
    S0 = largest_S0(th, 1e-8) / 0.99 * 1.05
    c = 2 * S0 * math.cos(th)
    ai, aip, _, _ = special.airy(c)
    T0c = -(aip / ai) / kappa_of(1.0, th)
    stop = 2 * T0c if T0c > 0 else 1.0
    diag = eb.trace(eb.Plate(S0=S0, theta_e=th), "T0", stop, switch=False, tol=1e-8, eigen=False)
    b = diag.branches[0]
    assert b.end_reason == "stop" and len(b.breaks) > 2
    bps = [s.value for s in diag.special if s.kind == "BP"]
    assert bps == ([pytest.approx(T0c, abs=1e-7)] if T0c > 0 else [])

def test_bent_branch_layer_is_refined_not_flagged():
    """The issue-13 sweep's member theta_e = 1.4, S0 = 10, T0 to 6: on the bent
    branches near Phi(0) = 1.5 the meniscus layer ``1/kappa`` thins (``kappa`` grows
    like ``1/cos(Phi(0))**2``, to ~270 there) beyond what the branch's first ``N``
    resolves. The trace refines instead of flagging the counts; every count of the
    last points then agrees with a dense count on a mesh 1.5 times finer, on which the
    point is solved again by Newton from its stored profile."""
    from elastobif.core.newton import newton
    from elastobif.core.stability import eigenvalues
    from elastobif.plate.problem import discretisation
    diag = eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=1.4), "T0", 6.0)
    assert diag.problems() == []
    bent = [b for b in diag.branches if b.parent]
    assert len(bent) == 2
    for b in bent:
        assert b.end_reason == "phi0_max"
        assert not any(b.flags), b.flags
        N2 = int(math.ceil(1.5 * b.N / 2) * 2)
        fine = discretisation(b.basis, N2, b.L, "robin", b.tol, b.coords)
        for i in range(len(b) - 4, len(b)):
            q = dict(b.fixed)
            q[b.param] = b.values[i]
            p = np.array([q[name] for name in ("T0", "S0", "theta_e", "dtheta")])
            x0 = b.solution(i)(fine.basis.S)[0]
            res = newton(lambda x: fine.compiled.eval(x, p)[:2], x0, 1e-12)
            assert res.success, res.message
            x = res.y
            assert abs(x[0] - b.phi0[i]) < 1e-8
            _, J, _ = fine.compiled.eval(x, p)
            n_fine, _ = eigenvalues(np.asarray(J), fine.system.mass)
            assert b.n_unstable[i] == n_fine, (i, b.n_unstable[i], n_fine)


def test_layer_refinement_keeps_the_branch_domain():
    """A phase-map member (H/Hc = 0.8, r = 250, theta_e from 0.1 to 3, tol 1e-6): the
    bent branch's layer needs a finer N on the branch's own L = 14, not on the shorter
    domain its window alone would get (there N = 54 looked enough, and the counts near
    phi0_max were flagged). Every count is certified; the last of the branch agrees
    with a dense count on a mesh 1.5 times finer."""
    from elastobif.core.newton import newton
    from elastobif.core.stability import eigenvalues
    from elastobif.plate.model import COORDS
    from elastobif.plate.problem import discretisation
    pl = eb.Plate.from_coords({"H_over_Hc": 0.8, "r": 250.0, "theta_e": 0.1, "dtheta": 0.0}, "thickness")
    diag = eb.trace(pl, "theta_e", 3.0, tol=1e-6, phi0_max=1.45)
    assert diag.problems() == []
    b = diag.branches[1]
    assert b.parent and b.end_reason == "phi0_max"
    fine = discretisation(b.basis, int(math.ceil(1.5 * b.N / 2) * 2), b.L, "robin", b.tol, b.coords)
    i = len(b) - 1
    q = dict(b.fixed)
    q[b.param] = b.values[i]
    p = np.array([q[name] for name in COORDS[b.coords]])
    res = newton(lambda x: fine.compiled.eval(x, p)[:2], b.solution(i)(fine.basis.S)[0], 1e-12)
    assert res.success, res.message
    _, J, _ = fine.compiled.eval(res.y, p)
    assert b.n_unstable[i] == eigenvalues(np.asarray(J), fine.system.mass)[0]
