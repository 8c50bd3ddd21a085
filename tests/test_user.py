"""eb.continuation and eb.fold_curve on user problems: restarts, folds in two
parameters, the resolution, bad input. Oracles: Bratu's exact solution family."""

import math

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb

LAM_FOLD, U_FOLD = 3.513830719125161, 1.1868421686343895


def bratu_ell(**kw):
    """u'' + lam ell**2 exp(u) = 0 on [0, 1], u(0) = u(1) = 0: Bratu on [0, ell] rescaled,
    so every solution has lam ell**2 = t**2 / (2 cosh(t/4)**2), u(1/2) = 2 ln cosh(t/4)."""
    return eb.BVP(lambda s, y, p: [-p["lam"] * p["ell"] ** 2 * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
                  (0.0, 1.0), {"lam": 0.0, "ell": 1.0}, order=2, components=("u",), name="bratu_ell", **kw)


def on_bratu_curve(lam_ell2, u_half):
    t = 4 * np.arccosh(np.exp(np.asarray(u_half) / 2))
    return np.abs(np.asarray(lam_ell2) - t**2 / (2 * np.cosh(t / 4) ** 2))


@pytest.fixture(scope="module")
def diag():
    return eb.continuation(bratu_ell(), "lam", 4.0, monitor_max=3.0)


@pytest.mark.parametrize("stop", [2.0, 0.5])
def test_fold_continued_in_a_second_parameter(diag, stop):
    fc = eb.fold_curve(diag.point("LP1"), "ell", stop)
    assert fc.end_reason == "stop" and fc.along_values[-1] == stop
    assert len(fc.values) >= 10
    assert_allclose(fc.values * fc.along_values ** 2, LAM_FOLD, rtol=1e-10)
    assert_allclose(fc.monitor, U_FOLD, rtol=0, atol=1e-10)
    sol = fc.solution(len(fc.values) // 2)
    assert_allclose(sol(0.5)[0], U_FOLD, atol=1e-10)


def test_restart_from_the_fold_in_another_parameter(diag):
    """The contract's eb.continuation(diag.point("LP1"), "mu", stop=...): at fixed lam the
    fold is a fold in ell too; both halves are traced, and every point is on the curve."""
    d2 = eb.continuation(diag.point("LP1"), "ell", 1.5, monitor_max=4.0)
    assert d2.problems() == []
    assert len(d2.branches) == 2
    for b in d2.branches:
        lam = b.fixed["lam"]
        assert lam == pytest.approx(LAM_FOLD, abs=1e-10)
        ell = np.asarray(b.values)
        u = np.array([b.solution(j)(0.5)[0] for j in range(len(b))])
        assert np.all(ell <= 1.0 + 1e-12)          # lam ell**2 beyond the fold has no solution
        assert on_bratu_curve(lam * ell**2, u).max() < 1e-9
    assert {d2.special[0].kind} == {"LP"}


def test_legendre_and_first_order_agree_with_the_exact_fold():
    prob = eb.BVP(lambda s, y, p: [y[1], -p["lam"] * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
                  (0.0, 1.0), {"lam": 0.0}, mass=[[0, 0], [1, 0]])
    d = eb.continuation(prob, "lam", 4.0, basis="legendre", monitor_max=2.0)
    fold = next(s for s in d.special if s.kind == "LP")
    assert abs(fold.value - LAM_FOLD) < 1e-10 and abs(fold.phi0 - U_FOLD) < 1e-10


def test_a_given_N_too_small_is_flagged_not_refined():
    d = eb.continuation(bratu_ell(), "lam", 4.0, N=12, monitor_max=3.0)
    b = d.branches[0]
    assert b.N == 12
    assert any("unresolved" in f for f in b.flags)
    assert any("flagged" in p for p in d.problems())
    # the flagged points are the ones whose estimate exceeds tol
    assert all(("unresolved" in f) == (e > b.tol) for f, e in zip(b.flags, b.errors))


def test_automatic_resolution_reaches_tol_and_points_are_solutions(diag):
    b = diag.branches[0]
    assert max(b.errors) <= b.tol
    d = eb.core.problem.discretisation(diag.problem, b.basis, b.N)
    for j in range(0, len(b), 7):
        r = d.compiled.residual(np.asarray(b.profiles[j]), np.array([b.values[j], 1.0]))
        assert np.abs(r).max() < 1e-8


def test_progress_and_bounds():
    seen = []
    d = eb.continuation(bratu_ell(), "lam", 2.0, bounds=(0.0, 2.0), progress=seen.append)
    assert seen and seen[-1]["value"] == 2.0 and seen[-1]["param"] == "lam"
    b = d.branches[0]
    assert b.end_reason == "stop" and min(b.values) >= 0.0


def test_guess_selects_the_upper_branch():
    # u = 4 sin(pi s): near the upper solution at lam = 1 (u(1/2) = 4.7...), Newton lands there
    d = eb.continuation(bratu_ell(), "lam", 2.0, params={"lam": 1.0}, guess=lambda s: 4.5 * np.sin(np.pi * s)[None, :],
                        switch=False)
    b = d.branches[0]
    assert b.phi0[0] > 3.0 and b.n_unstable[0] == 1
    assert on_bratu_curve(b.values[0], b.phi0[0]) < 1e-9


@pytest.mark.parametrize("args,kwargs,match", [
    (("nope", 1.0), {}, "param must be one of lam, ell"),
    (("lam", 0.0), {}, "equals the start value"),
    (("lam", 1.0), {"params": {"mu": 1.0}}, "not a parameter"),
    (("lam", 1.0), {"N": 4}, "N must be"),
    (("lam", 1.0), {"bounds": (0.5, 2.0)}, "must contain the start"),
    (("lam", 1.0), {"guess": 3.0}, "guess must be callable"),
    (("lam", 1.0), {"at": (7.0,)}, "outside the window"),
])
def test_bad_calls_say_what_is_wrong(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        eb.continuation(bratu_ell(), *args, **kwargs)


def test_free_parameter_cannot_be_continued_and_stability_needs_a_mass():
    prob = eb.BVP(lambda s, y, p: [p["c"]], lambda ya, yb, p: [ya[0], yb[0]], (0.0, 1.0), {"c": 0.0, "mu": 0.0},
                  order=2, integrals=lambda s, y, p: [y[0] - p["mu"]], free=("c",))
    with pytest.raises(ValueError, match="free parameter"):
        eb.continuation(prob, "c", 1.0)
    first = eb.BVP(lambda s, y, p: [y[1], -p["lam"] * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
                   (0.0, 1.0), {"lam": 0.0})
    with pytest.raises(ValueError, match="needs its mass"):
        eb.continuation(first, "lam", 1.0, eigen=True)
    d = eb.continuation(first, "lam", 1.0)          # without: no stability, said by n_unstable = -1
    assert set(d.branches[0].n_unstable) == {-1}


def test_fold_curve_refuses_a_regular_point(diag):
    with pytest.raises(ValueError, match="not a fold"):
        eb.fold_curve(diag.point("b0:3"), "ell", 2.0)
    with pytest.raises(ValueError, match="fold's own parameter"):
        eb.fold_curve(diag.point("LP1"), "lam", 2.0)


def test_a_given_N_that_leaves_a_null_vector_unresolved_says_so():
    """At N = 16 the elastica's third mode is resolved to ~1e-5 only: its branch point is
    misplaced by ~3e-8, which the result must say (it used to be silent with a given N)."""
    prob = eb.BVP(lambda s, y, p: [-p["P"] * ca.sin(y[0])], lambda ya, yb, p: [ya[1], yb[1]], (0.0, 1.0),
                  {"P": 1.0}, order=2, monitor=(0, 0.0))
    d = eb.continuation(prob, "P", 100.0, N=16, switch=False)
    notes = d.branches[0].notes
    assert any(n.startswith("BP3: its null vector is resolved only to") for n in notes)
    assert not any(n.startswith("BP1:") for n in notes)
    assert any("BP3: its null vector" in p for p in d.problems())
    auto = eb.continuation(prob, "P", 100.0, switch=False)       # automatic N: traced again, resolved
    assert auto.problems() == [] and abs(auto.special[2].value - 9 * math.pi**2) < 1e-10
