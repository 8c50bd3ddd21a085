"""Bad starting guesses and continuations that cannot step.

* Damped Newton from far-off guesses (Phi = +-1.4 everywhere, a ramp, seeded
  random profiles, huge values, NaN) either converges - and then the point
  re-checks as a solution - or stops within its iteration cap with one of the
  documented statuses and a one-line message.
* A continuation whose steps cannot be as large as ds_min (ds_min = 0.5 on a
  branch that turns at a sharp fold; or correctors limited to one Newton
  iteration) ends with a reason starting 'ds_min', in bounded time, instead of
  looping.
"""

import math
import time

import numpy as np
import pytest

import elastobif as eb
from elastobif.core.continuation import Continuation, ContinuationOptions
from elastobif.core.newton import newton
from elastobif.plate.problem import discretisation

from _stress import assert_finite, assert_points_solve, one_line

TOL = 1e-10
STATUSES = {"converged", "no convergence", "singular Jacobian", "non-finite values", "domain"}
MAX_ITER = 40


def _guesses(n):
    rng = np.random.default_rng(20240611)
    g = {
        "+1.4": np.full(n, 1.4),
        "-1.4": np.full(n, -1.4),
        "ramp": np.linspace(1.5, 0.0, n),
        "alternating": 1.4 * (-1.0) ** np.arange(n),
        "huge-interior": np.concatenate(([0.3], np.full(n - 1, 1e6))),
        "huge": np.full(n, 1e3),
    }
    for k in range(6):
        g[f"uniform{k}"] = rng.uniform(-1.5, 1.5, n)
    for k in range(3):
        x = rng.normal(0.0, 30.0, n)
        x[0] = rng.uniform(-1.5, 1.5)
        g[f"wild{k}"] = x
    return g


@pytest.fixture(scope="module")
def disc():
    return discretisation("chebyshev", 42, 4.75, "robin", TOL)


@pytest.mark.parametrize("T0", [0.0, 3.0, 6.0])
@pytest.mark.parametrize("name", list(_guesses(43)))
def test_damped_newton_from_far_off(disc, T0, name):
    p = np.array([T0, 10.0, math.pi / 4, 0.0])
    y0 = _guesses(disc.N + 1)[name]
    t = time.perf_counter()
    res = newton(lambda y: disc.compiled.eval(y, p)[:2], y0, TOL, max_iter=MAX_ITER,
                 check=disc.system.check, damped=True)
    assert time.perf_counter() - t < 30
    assert res.status in STATUSES, res.status
    assert isinstance(res.message, str) and res.message and one_line(res.message)
    assert 0 <= res.iterations <= MAX_ITER
    if res.success:
        assert res.status == "converged"
        assert np.all(np.isfinite(res.y))
        r = float(np.max(np.abs(disc.compiled.residual(res.y, p))))
        assert r < TOL, f"converged but |r| = {r:.3e}"
        assert abs(res.y[0]) < math.pi / 2
        # a converged point stays put under one more Newton solve
        again = newton(lambda y: disc.compiled.eval(y, p)[:2], res.y, TOL, max_iter=2,
                       check=disc.system.check)
        assert again.success and again.iterations == 0
        assert np.max(np.abs(again.y - res.y)) < 1e-9
    else:
        assert res.status != "converged"
        if res.status == "no convergence":
            assert res.iterations == MAX_ITER
            assert str(MAX_ITER) in res.message


@pytest.mark.parametrize("where", ["phi0", "interior"])
def test_non_finite_guess_is_reported_as_such(disc, where):
    """A NaN in the guess is 'non-finite values', not a claim about the physics."""
    p = np.array([3.0, 10.0, math.pi / 4, 0.0])
    y0 = np.full(disc.N + 1, 0.1)
    y0[0 if where == "phi0" else 5] = np.nan
    res = newton(lambda y: disc.compiled.eval(y, p)[:2], y0, TOL, max_iter=MAX_ITER,
                 check=disc.system.check, damped=True)
    assert not res.success
    assert res.status == "non-finite values", (res.status, res.message)
    assert "pi/2" not in res.message, res.message


@pytest.fixture(scope="module")
def fold_start():
    """T0 = 6 on the disconnected branch of S0 = 10, theta_e = pi/4, dtheta = 0.1:
    going down in T0 it turns at a sharp fold near T0 = 4.671."""
    d = eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4), "T0", 6.0, switch=True, eigen=False)
    neg = next(i for i, b in enumerate(d.branches) if b.parent and b.phi0[-1] < 0)
    h = eb.trace(d.point(f"b{neg}:-1"), "dtheta", 0.1, switch=False, eigen=False)
    return h.point("b0:-1")


@pytest.mark.parametrize("kw", [dict(ds=1.0, ds_min=0.5, ds_max=1.0),
                                dict(ds=0.5, ds_min=0.5, ds_max=0.5),
                                dict(ds_min=0.2, ds_max=2.0)],
                         ids=["ds=1,min=0.5", "ds=min=max=0.5", "min=0.2,max=2"])
def test_trace_that_cannot_step_ends_with_ds_min(fold_start, kw):
    t = time.perf_counter()
    diag = eb.trace(fold_start, "T0", 0.0, switch=False, eigen=False, max_steps=500, **kw)
    assert time.perf_counter() - t < 60
    b = diag.branches[0]
    assert b.end_reason.startswith("ds_min"), b.end_reason
    assert str(kw["ds_min"]) in b.end_reason
    assert len(b) < 500
    # it stopped short of the fold, on the branch
    assert b.values[-1] > 4.67
    assert_finite(diag)
    assert_points_solve(diag)


def _steps(diag, far="robin"):
    """Weighted (arclength) distance between consecutive stored points."""
    from _stress import branch_discretisation
    b = diag.branches[0]
    w = branch_discretisation(b, far).basis.w
    P, v = np.asarray(b.profiles), np.asarray(b.values)
    return np.sqrt(np.sum(w * np.diff(P, axis=0) ** 2, axis=1) + np.diff(v) ** 2)


@pytest.mark.parametrize("ds_max", [None, 0.1], ids=["ds_max=default(0.24)", "ds_max=0.1"])
def test_ds_min_above_ds_max_is_refused_or_respected(fold_start, ds_max):
    """ds_min = 0.5 is larger than ds_max (given, or the default 6/25 = 0.24): either
    the options are refused, or no regular step is shorter than ds_min."""
    try:
        diag = eb.trace(fold_start, "T0", 0.0, switch=False, eigen=False, max_steps=500,
                        ds_min=0.5, ds_max=ds_max)
    except ValueError as exc:
        assert "ds_min" in str(exc) and one_line(exc)
        return
    b = diag.branches[0]
    steps = _steps(diag)
    # the last step may land on an edge; every other one is a regular step of length >= ds
    regular = steps[:-1] if b.end_reason in ("stop", "window", "phi0_max") else steps
    short = regular[regular < 0.5 * (1 - 1e-9)]
    assert short.size == 0, (f"steps of length {short.tolist()} taken with ds_min = 0.5 "
                             f"(end: {b.end_reason})")


@pytest.mark.parametrize("max_newton, ds_min", [(1, 0.05), (2, 1e-3), (1, 1e-4)])
def test_continuation_with_starved_corrector_ends_with_ds_min(fold_start, max_newton, ds_min):
    sp = fold_start
    disc = discretisation(sp.basis, sp.N, sp.L, "robin", TOL)
    p = np.array([6.0, 10.0, math.pi / 4, 0.1])
    good = Continuation(disc.system, p, 0, ContinuationOptions(tol=TOL, eigen=False))
    t0 = np.zeros(disc.N + 2)
    t0[-1] = -1.0
    first = good.initial_point(np.append(sp.profile, 6.0), t0)
    opts = ContinuationOptions(tol=TOL, max_newton=max_newton, ds_min=ds_min, ds=0.2, ds_max=0.2,
                               max_steps=3000, eigen=False)
    cont = Continuation(disc.system, p, 0, opts)
    t = time.perf_counter()
    res = cont.run(first, 0.0, 6.0, 0.0)
    assert time.perf_counter() - t < 60
    assert res.end_reason.startswith("ds_min") or res.end_reason in ("stop", "window"), res.end_reason
    if max_newton == 1 and ds_min >= 0.05:
        assert res.end_reason.startswith("ds_min"), res.end_reason
    assert len(res.points) <= opts.max_steps + 1
    for q in res.points:
        r = float(np.max(np.abs(disc.compiled.residual(q.y[:-1], cont._params(q.lam)))))
        assert r < TOL
