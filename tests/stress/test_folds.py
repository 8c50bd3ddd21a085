"""A fold in T0 on the branch that is not connected to the straight plate.

With hysteresis (dtheta = 0.1, S0 = 10, theta_e = pi/4) the bending pitchfork
unfolds; the branch with Phi(0) < 0 is reached only by restart: the dtheta = 0
diagram in T0 to 6, its bent branch with Phi(0) < 0 at T0 = 6, continued in
dtheta to 0.1, then in T0 down to 0. It turns at a fold (LP) in T0.

The fold must be where T0 is smallest along the branch: a dense resampling
(restart from the point before it with a tiny ds_max) must find no smaller
T0 than the fold's and none more than 1e-9 above it. One eigenvalue crosses
zero there. And natural-parameter continuation (Newton at fixed steps in T0
from the previous solution) cannot pass it: below the fold value there is no
solution nearby, and Newton fails.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.core.newton import newton
from elastobif.plate.problem import discretisation

from _stress import assert_finite, assert_points_solve

S0, THETA_E, DTHETA = 10.0, math.pi / 4, 0.1
TOL = 1e-10


@pytest.fixture(scope="module")
def path():
    sym = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=THETA_E), param="T0", stop=6.0, switch=True, eigen=False)
    neg = [i for i, b in enumerate(sym.branches) if b.parent and b.phi0[-1] < 0]
    assert len(neg) == 1, [(b.parent, b.phi0[-1]) for b in sym.branches]
    bent = sym.branches[neg[0]]
    assert bent.values[-1] == 6.0 and bent.end_reason == "stop"
    hyst = eb.trace(sym.point(f"b{neg[0]}:-1"), param="dtheta", stop=DTHETA, switch=False, eigen=False)
    h = hyst.branches[-1]
    assert h.values[-1] == DTHETA and h.end_reason == "stop"
    assert h.phi0[-1] < 0
    start = hyst.point(f"b{len(hyst.branches) - 1}:-1")
    assert start.plate == eb.Plate(T0=6.0, S0=S0, theta_e=THETA_E, dtheta=DTHETA)
    down = eb.trace(start, param="T0", stop=0.0, switch=False, eigen=True)
    return start, down


@pytest.fixture(scope="module")
def fold(path):
    _, down = path
    lps = [s for s in down.special if s.kind == "LP"]
    assert len(lps) == 1, f"expected one fold, got {lps}"
    return lps[0]


def test_fold_is_detected_on_the_disconnected_branch(path, fold):
    _, down = path
    b = down.branches[fold.branch]
    assert b.param == "T0" and b.fixed["dtheta"] == DTHETA
    assert 0 < fold.index < len(b) - 1
    assert b.kinds[fold.index] == "LP"
    assert fold.phi0 < 0
    v = np.asarray(b.values)
    # T0 decreases into the fold and increases after it
    assert np.all(np.diff(v[: fold.index + 1]) < 0)
    assert np.all(np.diff(v[fold.index:]) > 0)
    assert not [s for s in down.special if s.kind == "BP"], "no branch point on an imperfect branch"
    assert_finite(down, eigen=True)
    assert_points_solve(down)


def test_one_eigenvalue_crosses_at_the_fold(path, fold):
    _, down = path
    nu = np.asarray(down.branches[fold.branch].n_unstable)
    i = fold.index
    assert abs(int(nu[i + 1]) - int(nu[i - 1])) == 1, nu
    assert np.all(nu[:i] == nu[0]) and np.all(nu[i + 1:] == nu[-1]), nu


@pytest.fixture(scope="module")
def dense(path, fold):
    """Re-trace through the fold from the point before it with a tiny ds_max."""
    _, down = path
    sp = down.point(f"b{fold.branch}:{fold.index - 1}")
    diag = eb.trace(sp, param="T0", stop=fold.value - 0.01, switch=False, eigen=False,
                    ds_max=2e-6, max_steps=20000)
    return diag


def test_dense_resampling_turns_back(dense, path, fold):
    """The branch turns at the fold, goes back past its start and on to the window's
    far edge (as far behind the start as the stop is ahead of it)."""
    d = dense.branches[0]
    assert d.end_reason == "window", d.end_reason
    v = np.asarray(d.values)
    assert v[-1] == v[0] - (fold.value - 0.01 - v[0])
    assert np.any(v > v[0])
    assert len(d) > 100
    assert_points_solve(dense)


def test_fold_is_the_minimum_of_T0(dense, fold):
    d = dense.branches[0]
    # the regular steps only: the dense trace's own LP would make the check circular
    v = np.array([x for x, k in zip(d.values, d.kinds) if k == ""])
    assert v.size > 100
    gap = v.min() - fold.value
    assert gap >= -1e-12, f"the dense branch goes below the fold: by {-gap:.3e}"
    assert gap < 1e-9, f"fold at T0 = {fold.value!r}, smallest T0 of the dense branch {v.min()!r}"
    # the dense trace finds the same fold again
    lps = [s for s in dense.special if s.kind == "LP"]
    assert len(lps) == 1
    assert_allclose(lps[0].value, fold.value, rtol=0, atol=1e-9)
    assert_allclose(lps[0].phi0, fold.phi0, rtol=0, atol=1e-6)


def _natural(disc, x0, T_values):
    """Newton at each T0 in turn from the previous solution; the results, in order."""
    p = np.array([0.0, S0, THETA_E, DTHETA])
    out, x = [], np.array(x0, dtype=float)
    for T in T_values:
        p[0] = T
        res = newton(lambda y: disc.compiled.eval(y, p)[:2], x, TOL, max_iter=30, check=disc.system.check)
        out.append((T, res))
        if not res.success:
            break
        x = res.y
    return out


@pytest.mark.parametrize("dT", [0.05, 0.01])
def test_natural_continuation_cannot_pass_the_fold(path, fold, dT):
    start, _ = path
    disc = discretisation(start.basis, start.N, start.L, "robin", TOL)
    T_values = [6.0 - k * dT for k in range(1, int(round(6.0 / dT)))]
    steps = _natural(disc, start.profile, T_values)
    above = [(T, r) for T, r in steps if T > fold.value]
    below = [(T, r) for T, r in steps if T < fold.value]
    assert all(r.success for _, r in above), [(T, r.message) for T, r in above if not r.success]
    assert len(above) == sum(T > fold.value for T in T_values)
    # the first value below the fold is where it stops, and it does not converge
    assert len(below) == 1, [(T, r.success, float(r.y[0])) for T, r in below]
    T, r = below[0]
    assert not r.success, f"Newton converged at T0 = {T} below the fold {fold.value}: phi0 = {r.y[0]}"
    assert r.status in ("no convergence", "domain", "singular Jacobian", "non-finite values")
    # and above the fold it really followed the traced branch
    last_T, last = above[-1]
    assert last.y[0] < 0


def test_natural_continuation_fine_steps_near_the_fold(path, fold):
    """Even with steps of 1e-3 from just above the fold: no solution below it."""
    start, down = path
    b = down.branches[fold.branch]
    i = fold.index - 1
    disc = discretisation(b.basis, b.N, b.L, "robin", TOL)
    T_values = [b.values[i] - k * 1e-3 for k in range(1, 40)]
    steps = _natural(disc, b.profiles[i], T_values)
    assert all(r.success for T, r in steps if T > fold.value)
    T, r = steps[-1]
    assert T < fold.value and not r.success, (T, r.status, r.message)
