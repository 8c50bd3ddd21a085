"""The examples/ scripts, run as a user runs them, against exact or published values.

* Bratu: the fold from the exact solution ``lam = t**2 / (2 cosh(t/4)**2)``,
  ``u(1/2) = 2 ln cosh(t/4)``;
* the elastica with free ends: branch points at ``P = (n pi)**2``, and along mode
  ``n`` the exact ``P = 4 n**2 K(m)**2``, ``m = sin(theta(0)/2)**2``;
* AUTO-07p's demo ``bvp``: the values AUTO-07p prints (NTST 100, tolerances 1e-10),
  to its six digits.
"""

import logging
import math
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import optimize
from scipy.special import ellipk

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name):
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="example")


def bratu_fold():
    """The exact fold: the maximum of lam(t) = t**2 / (2 cosh(t/4)**2)."""
    # d lam / dt = 0  <=>  2 = (t / 2) tanh(t / 4)
    t = optimize.brentq(lambda t: 0.5 * t * math.tanh(t / 4) - 2.0, 1.0, 10.0, xtol=1e-15, rtol=1e-15)
    return t**2 / (2 * math.cosh(t / 4) ** 2), 2 * math.log(math.cosh(t / 4))


def test_exact_bratu_fold_is_the_issue_value():
    lam, u = bratu_fold()
    assert_allclose([lam, u], [3.513830719125161, 1.1868421686343895], rtol=1e-14)


@pytest.fixture
def no_warnings(caplog):
    caplog.set_level(logging.WARNING, logger="elastobif")
    yield caplog
    bad = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert not bad, f"warnings: {bad}"


@pytest.mark.parametrize("order", [1, 2])
def test_bratu(order, no_warnings):
    diag = load("bratu")["main"](order=order, quiet=True)
    lam_f, u_f = bratu_fold()
    folds = [s for s in diag.special if s.kind == "LP"]
    assert len(folds) == 1 and len(diag.special) == 1
    fold = folds[0]
    b = diag.branches[fold.branch]
    assert abs(fold.value - lam_f) < 1e-10
    assert abs(b.solution(fold.index)(0.5)[0] - u_f) < 1e-10
    nu = np.asarray(b.n_unstable)
    assert set(nu[:fold.index]) == {0} and set(nu[fold.index + 1:]) == {1}
    assert diag.problems() == []
    # every stored point on the exact curve: u(1/2) = 2 ln cosh(t/4) gives t, then lam(t)
    for j in range(len(b)):
        u_mid = b.solution(j)(0.5)[0]
        t = 4 * math.acosh(math.exp(u_mid / 2))
        assert abs(b.values[j] - t**2 / (2 * math.cosh(t / 4) ** 2)) < 1e-9
    assert b.end_reason == "phi0_max" and abs(b.phi0[-1]) == 10.0


def test_elastica(no_warnings):
    diag = load("elastica")["main"](quiet=True)
    bps = [s for s in diag.special if s.kind == "BP"]
    assert [s.label for s in bps] == ["BP1", "BP2", "BP3"]
    assert_allclose([s.value for s in bps], [(n * np.pi) ** 2 for n in (1, 2, 3)], rtol=0, atol=1e-10)
    assert diag.problems() == []
    # switching onto every mode, both halves (theta(0) of opposite signs)
    modes = {}
    for b in diag.branches[1:]:
        n = round(math.sqrt(b.values[0]) / math.pi)
        modes.setdefault(n, []).append(np.sign(b.phi0[-1]))
        theta0 = np.asarray(b.phi0)
        P = np.asarray(b.values)
        assert len(b) >= 10 and np.abs(theta0).max() > 0.9
        # P = 4 n**2 K(m)**2 along the branch (relative: dP/dtheta(0) grows without bound
        # as theta(0) -> pi, so P carries theta(0)'s error amplified)
        assert_allclose(P, 4 * n**2 * ellipk(np.sin(theta0 / 2) ** 2) ** 2, rtol=1e-10, atol=0)
        # and the mode shape: theta changes sign n times
        sol = b.solution(len(b) - 1)
        th = sol(np.linspace(0, 1, 401))[0]
        assert np.count_nonzero(np.diff(np.sign(th[np.abs(th) > 1e-8]))) == n
    assert {n: sorted(v) for n, v in modes.items()} == {1: [-1, 1], 2: [-1, 1], 3: [-1, 1]}


def test_auto_bvp_against_auto07p(no_warnings):
    ex = load("auto_bvp")
    diag = ex["main"](quiet=True)
    import elastobif as eb
    bps = [s for s in diag.special if s.kind == "BP"]
    assert_allclose([s.value for s in bps], [1, 2, 3, 4, 5], rtol=0, atol=1e-10)
    assert all(diag.branches[s.branch].parent == "" for s in bps)
    folds = sorted((s for s in diag.special if s.kind == "LP"), key=lambda s: s.value)
    # AUTO-07p: folds at p1 = 2.96314 (p2 = -1.93212), from p1 = 3, and 4.97821 (-1.92422), from p1 = 5
    assert [round(s.value, 5) for s in folds] == [2.96314, 4.97821]
    assert [round(s.phi0, 5) for s in folds] == [-1.93212, -1.92422]
    assert [diag.branches[s.branch].parent for s in folds] == ["BP3", "BP5"]
    # on the branch from p1 = 1, p1 = 1.18420 where p2 = 3
    hits = [(bi, sol) for bi, sol in eb.crossings(diag, "p2", 3.0) if diag.branches[bi].parent == "BP1"]
    assert len(hits) == 1
    assert round(hits[0][1].params["p1"], 5) == 1.18420
    assert abs(hits[0][1].params["p2"] - 3.0) < 1e-12
    assert diag.problems() == []
    # Second, tighter check against AUTO-07p's full printed precision (fort.7, 11 significant
    # digits), run by benchmarks/anchor_auto_bvp.sh: AUTO commit 44cc1c4 (2025-06-26), demo bvp
    # as bvp.auto runs it, NTST = 100, NCOL = 4, IAD = 3, EPSL = EPSU = EPSS = 1e-10, JAC = 1
    # (analytic derivatives added to demos/bvp/bvp.f90; with the demo's JAC = 0 AUTO loses both
    # folds at EPSS = 1e-10), NMX = 2000. NTST = 200 prints the same digits (NTST = 50 differs
    # by 1e-10 in the p1 = 5 fold's p1, 6e-10 in its p2). Measured agreement: <= 4.9e-11, i.e.
    # within AUTO's print rounding (half a unit of its last digit, 5e-11); atol = one unit, 1e-10.
    assert_allclose([s.value for s in folds], [2.9631388834, 4.9782099776], rtol=0, atol=1e-10)
    assert_allclose([s.phi0 for s in folds], [-1.9321226838, -1.9242239839], rtol=0, atol=1e-10)
    assert_allclose(hits[0][1].params["p1"], 1.1842021393, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ["bratu", "elastica", "auto_bvp"])
def test_example_runs_as_a_script(name):
    out = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py")], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "problems: none" in out.stdout


@pytest.mark.parametrize("name,param,stop,kw", [
    ("elastica", "P", 100.0, dict(monitor_max=3.0)),
    ("auto_bvp", "p1", 5.5, dict(bounds=(0.0, 5.5), monitor_max=9.0)),
])
def test_without_eigenvalues_the_same_points(name, param, stop, kw, no_warnings):
    """eigen=False certifies its steps by the near-zero spectrum of the pencil (a full mass
    matrix here): the same branch points and folds as with eigenvalues, to 1e-10."""
    import elastobif as eb
    make = load(name)["elastica" if name == "elastica" else "auto_bvp"]
    with_ = eb.continuation(make(), param, stop, **kw)
    without = eb.continuation(make(), param, stop, eigen=False, **kw)
    assert [s.kind for s in without.special] == [s.kind for s in with_.special]
    assert_allclose([s.value for s in without.special], [s.value for s in with_.special], rtol=0, atol=1e-10)
    assert without.problems() == []
    assert set(without.branches[0].n_unstable) == {-1}
