"""Codimension two for folds: a fold of any branch continued in a second parameter.

Oracles: Bratu's fold, ``lam ell**2 = 3.513830719125161`` with ``u(1/2) = 1.1868421686343895``
for every ``ell``; the cusp and the isola birth of two scalar normal forms; for the plate,
every point a solution with a null vector by a fresh evaluation, the limit ``dtheta -> 0``
on the exact (Airy) onset of the straight plate, and the mirror symmetry
``(Phi, dtheta) -> (-Phi, -dtheta)``.
"""

import math
import os
import shutil

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.core.basis import Basis
from elastobif.core.bvp import BVPSystem, CompiledBVP
from elastobif.core.codim2 import continue_fold, fold_null_vector, fold_system
from elastobif.core.continuation import Continuation, ContinuationOptions
from elastobif.onset import exact_onset, fold_curve
from elastobif.plate.linear import onset_roots
from elastobif.plate.model import COORDS
from elastobif.plate.problem import discretisation

BRATU_FOLD = 3.513830719125161      # lam * ell**2 at Bratu's fold
BRATU_U_HALF = 1.1868421686343895   # u(1/2) there
EPS8 = 8 * np.finfo(float).eps


def _first_fold(sysm, p, k, lam0, lam1, x0=None):
    """The first LP of a one-parameter run of ``sysm`` in ``p[k]`` from ``lam0``."""
    opts = ContinuationOptions(tol=1e-12, eigen=False, phi0_max=1e3, ds_max=(lam1 - lam0) / 25)
    cont = Continuation(sysm, p, k, opts)
    t0 = np.zeros(sysm.n + 1)
    t0[-1] = 1.0
    x0 = np.zeros(sysm.n) if x0 is None else x0
    first = cont.initial_point(np.append(x0, lam0), t0)
    cont.monitor_bounds = (-math.inf, math.inf)
    res = cont.run(first, lam0, lam1, lam1)
    lps = [res.points[i] for i in res.special if res.points[i].kind == "LP"]
    assert lps, res.end_reason
    return lps[0]


# ---------------------------------------------------------------------------
# Bratu, from the core alone

def bratu(N, basis):
    """``u'' + lam ell**2 exp(u) = 0`` on [0, 1], ``u(0) = u(1) = 0``; parameters ``(lam, ell)``."""
    b = Basis(basis, N, 1.0)
    x = ca.SX.sym("u", N + 1)
    p = ca.SX.sym("p", 2)
    eye = np.eye(N + 1)
    A = np.vstack((eye[0], b.D2[1:N], eye[N]))
    g = ca.vertcat(ca.SX(1, 1), p[0] * p[1] ** 2 * ca.exp(x[1:N]), ca.SX(1, 1))
    cb = CompiledBVP(x, p, g, name=f"bratu_{basis}_{N}", linear=A)
    mass = np.ones(N + 1)
    mass[[0, N]] = 0.0
    return b, (x, p, g, A), BVPSystem(cb, b.w, mass, ("lam", "ell"), monitor=N // 2)


@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
@pytest.mark.parametrize("N", [32, 40])
@pytest.mark.parametrize("stop", [0.5, 2.0])
def test_bratu_fold_continued_in_length(basis, N, stop):
    b, (x, p, g, A), sysm = bratu(N, basis)
    assert b.S[N // 2] == pytest.approx(0.5, abs=1e-15)
    lp = _first_fold(sysm, np.array([0.5, 1.0]), 0, 0.5, 4.0)
    p0 = np.array([lp.lam, 1.0])
    v0, rel = fold_null_vector(sysm.compiled, lp.y[:-1], p0, b.w)
    assert rel < 1e-12
    fs = fold_system(x, p, g, 0, b.w, v0, ("lam", "ell"), linear=A)
    at = [0.75, 1.5]
    opts = ContinuationOptions(tol=1e-12, eigen=False, ds_max=0.05)
    lo, hi = min(1.0, stop), max(1.0, stop)
    res = continue_fold(fs, p0, 1, np.concatenate((lp.y[:-1], v0, [lp.lam])), lo, hi, stop, opts,
                        at=[a for a in at if lo <= a <= hi])
    assert res.end_reason == "stop"
    pts = res.points
    assert len(pts) >= 10
    ell = np.array([q.lam for q in pts])
    lam = np.array([q.y[-2] for q in pts])
    assert ell[-1] == stop
    assert_allclose(lam * ell ** 2, BRATU_FOLD, rtol=1e-9)
    assert_allclose([q.y[N // 2] for q in pts], BRATU_U_HALF, rtol=1e-9)
    # the requested values of ell are points of the curve, exactly
    assert {a for a in at if lo < a < hi} <= {q.lam for q in pts if q.kind == "AT"}
    # a regular fold all along: neither test function changes sign (b > 0 by the
    # orientation of w at the start)
    a, b_ = np.array(res.a), np.array(res.b)
    assert np.all(a * a[0] > 0) and np.all(b_ > 0)


# ---------------------------------------------------------------------------
# where a fold stops being one: normal forms with exact curves

def scalar(expr_of, names):
    x = ca.SX.sym("x", 1)
    p = ca.SX.sym("p", 2)
    r = expr_of(x[0], p[0], p[1])
    cb = CompiledBVP(x, p, r, name="scalar")
    return x, p, r, BVPSystem(cb, np.ones(1), np.ones(1), names, monitor=0)


def _scalar_fold_curve(expr_of, p0, lam_span, x0, mu_stop, at=()):
    x, p, r, sysm = scalar(expr_of, ("lam", "mu"))
    lp = _first_fold(sysm, np.array(p0, dtype=float), 0, lam_span[0], lam_span[1], x0=np.array([x0]))
    pp = np.array([lp.lam, p0[1]])
    v0, _ = fold_null_vector(sysm.compiled, lp.y[:-1], pp, np.ones(1))
    fs = fold_system(x, p, r, 0, np.ones(1), v0, ("lam", "mu"))
    lo, hi = min(p0[1], mu_stop), max(p0[1], mu_stop)
    opts = ContinuationOptions(tol=1e-12, eigen=False, ds_max=0.02)
    return lp, continue_fold(fs, pp, 1, np.concatenate((lp.y[:-1], v0, [lp.lam])), lo, hi, mu_stop, opts, at=at)


def test_cusp_ends_the_fold_curve():
    """``x**3 - mu x + lam = 0``: folds at ``mu = 3 x**2, lam = 2 x**3``; the cusp at ``mu = 0``."""
    # from x**3 - x - 2 = 0 (lam = -2, mu = 1) up in lam: the fold at x = 1/sqrt(3)
    x0 = 1.5213797068045676
    lp, res = _scalar_fold_curve(lambda x, lam, mu: x ** 3 - mu * x + lam, (-2.0, 1.0), (-2.0, 2.0), x0, -1.0)
    assert lp.y[0] == pytest.approx(1 / math.sqrt(3), abs=1e-10)
    assert res.end_reason.startswith("cusp at mu = "), res.end_reason
    end = res.points[-1]
    assert end.kind == "CP"
    assert abs(end.lam) < 1e-8
    for q in res.points:
        xq, lam, mu = q.y[0], q.y[2], q.lam
        assert abs(mu - 3 * xq ** 2) < 1e-10 and abs(lam - 2 * xq ** 3) < 1e-10
    # a = w r_xx[v, v] = 6 x v**2 went to zero, b = w r_lam = 1 did not
    assert abs(res.a[-1]) < 1e-6 and abs(abs(res.b[-1]) - 1.0) < 1e-12


def test_branch_point_ends_the_fold_curve():
    """``x**2 + lam**2 + mu**2 = 1``: folds in ``lam`` at ``x = 0, lam**2 + mu**2 = 1``; at ``mu = 1``
    the circle shrinks to a point, ``r_lam = 2 lam = 0``: a branch point (the isola's birth)."""
    lp, res = _scalar_fold_curve(lambda x, lam, mu: x ** 2 + lam ** 2 + mu ** 2 - 1.0, (0.0, 0.0),
                                 (0.0, 2.0), 1.0, 2.0, at=[0.5, 0.9])
    assert lp.lam == pytest.approx(1.0, abs=1e-10)
    assert res.end_reason.startswith("branch point at mu = "), res.end_reason
    end = res.points[-1]
    assert end.kind == "BP" and abs(end.lam - 1.0) < 1e-8
    for q in res.points:
        assert abs(q.y[0]) < 1e-10
        assert abs(q.y[2] ** 2 + q.lam ** 2 - 1.0) < 1e-10
    assert abs(res.b[-1]) < 1e-6 and abs(abs(res.a[-1]) - 2.0) < 1e-12


# ---------------------------------------------------------------------------
# the plate: the fold of the unfolded pitchfork (fig:h4, H/Hc = 1.71, r = 250)

X, R = 1.71, 250.0
DTS = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5)


def _onset_theta():
    T0, S0 = X ** (-7 / 3), X ** (-5 / 3) * R ** (1 / 7)
    (th,) = onset_roots("theta_e", {"T0": T0, "S0": S0}, 0.05, 3.0)
    return th


@pytest.fixture(scope="module")
def folds():
    """The fold continued in dtheta from +-0.1 towards 0, with points at +-DTS."""
    out = {}
    for sgn in (1.0, -1.0):
        out[sgn] = fold_curve(eb.Plate.from_ratio(X, R, 0.1, sgn * 0.1), "theta_e", "dtheta", sgn * DTS[-1],
                              search_stop=3.0, at=[sgn * d for d in DTS], tol=1e-10)
    return out


def _at(curve, d):
    (i,) = [j for j, a in enumerate(curve.along_values) if a == d]
    return i


def _recheck(c):
    """Every point of the fold curve ``c``, by a fresh evaluation of the plate's residual: a
    solution (Newton's criterion, the residual at its rounding level), and ``Jx`` singular
    with the stored mode."""
    disc = discretisation(c.basis, c.N, c.L, "robin", c.tol, c.coords)
    names = COORDS[c.coords]
    for val, a, x, v in zip(c.values, c.along_values, c.profiles, c.modes):
        p = np.array([{**c.fixed, c.param: val, c.along: a}[n] for n in names])
        r = disc.compiled.residual(x, p)
        _, Jx, _ = disc.compiled.eval(x, p)
        Jx = np.array(Jx)
        assert np.all(np.abs(r) <= c.tol + EPS8 * (np.abs(Jx) @ np.abs(x))), np.abs(r).max()
        assert 0.5 < np.sum(disc.basis.w * v * v) < 2.0       # l.v = 1 keeps v near unit size
        Jv = Jx @ v
        assert np.all(np.abs(Jv) <= c.tol + EPS8 * (np.abs(Jx) @ np.abs(v))), np.abs(Jv).max()
        # a fold of the bent branch, not of a straight plate (there is none with hysteresis)
        assert x[0] * c.fixed["dtheta"] > 0


def test_plate_fold_points_are_folds(folds):
    c = folds[1.0]
    assert c.kind == "LP" and c.end_reason == "stop"
    assert len(c) >= 20
    assert c.along_values[0] == DTS[-1] and c.along_values[-1] == 0.1
    _recheck(c)
    # the one-parameter problem agrees where it is traced on its own: the fold of
    # the branch at dtheta = 0.01, located by the Keller run's sign change of d(theta)/ds
    d = eb.trace(eb.Plate.from_ratio(X, R, 0.1, 0.01), "theta_e", 3.0, switch=False, eigen=False, tol=1e-10)
    (lp,) = [s for s in d.special if s.kind == "LP"][:1]
    assert abs(lp.value - c.values[_at(c, 0.01)]) < 1e-8


def test_plate_fold_in_theta_solving_for_thickness():
    """The hysteresis region's boundary at dtheta = 0.1: the fold in H/Hc continued in theta_e
    both ways; every point a fold, and at theta_e = 2 the fold of a trace in theta_e at that H/Hc."""
    c = fold_curve(eb.Plate.from_ratio(X, R, 0.1, 0.1), "H_over_Hc", "theta_e", (1.0, 2.6), search_param="theta_e",
                   search_stop=3.0, at=[2.0], tol=1e-10)
    assert c.end_reason == "stop; stop" and c.coords == "thickness"
    assert c.along_values[0] == 1.0 and c.along_values[-1] == 2.6
    assert np.all(np.diff(c.along_values) > 0)
    _recheck(c)
    x2 = c.values[_at(c, 2.0)]
    d = eb.trace(eb.Plate.from_ratio(x2, R, 1.0, 0.1), "theta_e", 3.0, switch=False, eigen=False, tol=1e-10)
    lps = [s.value for s in d.special if s.kind == "LP"]
    assert min(abs(v - 2.0) for v in lps) < 1e-8, lps


def test_plate_fold_tends_to_the_exact_onset(folds):
    """As dtheta -> 0 the fold tends to the pitchfork of the straight plate, theta_c of the
    Airy formula, as dtheta**(1/2): the pitchfork's quadratic term is Phi|Phi| (docs/model.md:
    T0 - T0c ~ |Phi(0)|), and mu Phi + b Phi|Phi| + e dtheta = 0 folds at |Phi| ~ mu ~ dtheta**(1/2)
    (a smooth pitchfork would give dtheta**(2/3))."""
    c = folds[1.0]
    th_c = _onset_theta()
    gaps = np.array([th_c - c.values[_at(c, d)] for d in DTS])
    phi0 = np.array([c.profiles[_at(c, d)][0] for d in DTS])
    assert np.all(gaps > 0) and np.all(np.diff(gaps) < 0)          # from below, closer and closer
    assert gaps[-1] < 2e-3
    # the local exponents d log(gap) / d log(dtheta) tend to 1/2, from above
    alpha = np.diff(np.log(gaps)) / np.diff(np.log(DTS))
    assert np.all(alpha > 0.5) and np.all(np.diff(alpha) < 0), alpha
    assert alpha[-1] - 0.5 < 0.02, alpha
    # and so does Phi(0) at the fold, from below
    beta = np.diff(np.log(phi0)) / np.diff(np.log(DTS))
    assert np.all(beta < 0.5) and np.all(np.diff(beta) > 0), beta
    assert 0.5 - beta[-1] < 0.05, beta
    # the exact onset the scene draws it against is the same number
    assert exact_onset(eb.Plate.from_ratio(X, R, 1.7, 0.1), "theta_e", "dtheta", [0.0], 1.6)[0] == \
        pytest.approx(th_c, abs=1e-13)


def test_plate_fold_mirror_symmetry(folds):
    """(Phi, dtheta) -> (-Phi, -dtheta): the same fold values, the profiles and modes mirrored."""
    a, b = folds[1.0], folds[-1.0]
    for d in DTS + (0.1,):
        i, j = _at(a, d), _at(b, -d)
        assert abs(a.values[i] - b.values[j]) < 1e-10
        assert_allclose(b.profiles[j], -a.profiles[i], rtol=0, atol=1e-9)
        # the null vector is defined up to sign; l.v = 1 fixes it on each curve
        s = math.copysign(1.0, float(np.dot(a.modes[i], b.modes[j])))
        assert_allclose(s * b.modes[j], a.modes[i], rtol=0, atol=1e-7)


def test_fold_curve_bad_input():
    plate = eb.Plate.from_ratio(X, R, 0.1, 0.1)
    with pytest.raises(ValueError, match="different"):
        fold_curve(plate, "theta_e", "theta_e", 0.0, search_stop=3.0)
    with pytest.raises(ValueError, match="search_stop"):
        fold_curve(plate, "theta_e", "dtheta", 0.0)
    with pytest.raises(ValueError, match="fold must be"):
        fold_curve(plate, "theta_e", "dtheta", 0.0, search_stop=3.0, fold=0)
    with pytest.raises(RuntimeError, match="no fold number 2"):
        fold_curve(plate, "theta_e", "dtheta", 0.01, search_stop=3.0, fold=2)


def test_hysteresis_scene(tmp_path):
    """The scene: two fold curves, each with the exact onset it is drawn against."""
    from elastobif.archive import load
    from elastobif.scenes import load_scene, run_scene
    from elastobif.scenes import threshold_roots
    src = os.path.join(os.path.dirname(__file__), "..", "branches", "hysteresis.toml")
    dst = tmp_path / "hysteresis.toml"
    shutil.copy(src, dst)
    sc = load_scene(dst)
    assert sc.kind == "fold"
    run_scene(dst)
    assert (tmp_path / "hysteresis.png").stat().st_size > 0
    diag = load(str(tmp_path / "hysteresis.h5"))
    assert [c.kind for c in diag.curves] == ["LP", "exact", "LP", "exact"]
    fold_a, exact_a, fold_b, exact_b = diag.curves
    assert fold_a.param == "H_over_Hc" and fold_a.along == "theta_e"
    assert min(fold_a.along_values) == 1.0 and max(fold_a.along_values) == 2.6
    # the exact onset there is the threshold of fig:h
    for th, x in list(zip(exact_a.along_values, exact_a.values))[::40]:
        assert abs(x - max(threshold_roots(th, R))) < 1e-10
    assert exact_b.along_values == [0.0]
    assert abs(exact_b.values[0] - _onset_theta()) < 1e-12
    assert min(fold_b.along_values) == 1e-4


@pytest.mark.parametrize("bad, match", [
    ({"param": "H_over_Hc", "along": "H_over_Hc"}, "must differ"),
    ({"fold": 0}, "fold: must be at least 1"),
    ({"colour": "red"}, "unknown keys"),
])
def test_fold_scene_checks(tmp_path, bad, match):
    from elastobif.scenes import SceneError, load_scene
    fd = {"plate": '{ H_over_Hc = 1.71, r = 250, theta_e = 0.1, dtheta = 0.1 }', "param": '"theta_e"',
          "along": '"dtheta"', "stop": "1e-3", "search_stop": "3.0"}
    fd.update({k: (f'"{v}"' if isinstance(v, str) and k != "plate" else str(v)) for k, v in bad.items()})
    text = 'kind = "fold"\n[[fold]]\n' + "".join(f"{k} = {v}\n" for k, v in fd.items())
    p = tmp_path / "f.toml"
    p.write_text(text)
    with pytest.raises(SceneError, match=match):
        load_scene(p)
