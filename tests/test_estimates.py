"""Error bounds per stored point (elastobif.trace.refined_errors) against independent truths.

* a branch point of the straight plate against the exact onset ``T0c`` of
  :mod:`elastobif.plate.linear` (Airy functions, nothing of the solver);
* bent points (the issue's case ``T0 = 8.5576, S0 = 15.13973, theta_e = 0.691772,
  dtheta = 0.357486``) against the same points solved on a much finer
  discretisation (3x the degree, 1.6x the length; itself checked against a finer
  one still, and only errors well above that truth's own uncertainty are compared).

The target (issue 11): a bound is never below the true error, and at most 10 times above it.
"""

import logging
import math

import numpy as np
import pytest

import elastobif as eb
from elastobif.core.continuation import Continuation, ContinuationOptions
from elastobif.diagram import StartPoint
from elastobif.plate.linear import onset_T0
from elastobif.plate.model import COORDS
from elastobif.plate.problem import discretisation
from elastobif.trace import _transfer

ISSUE = dict(S0=15.13973, theta_e=0.691772, dtheta=0.357486)
T0_ISSUE = 8.5576


def fine(b, i, n_mult, l_mult, fix):
    """Point ``i`` of ``b`` solved on ``(n_mult N, l_mult L)``: at its parameter value
    (``fix="param"``) or at its ``Phi(0)`` (``fix="phi0"``); the solved state ``(x, lam)``."""
    pl = b.plate_at(i)
    N = int(math.ceil(b.N * n_mult / 2) * 2)
    d = discretisation(b.basis, N, b.L * l_mult, "robin", 1e-12, b.coords)
    names = COORDS[b.coords]
    p = np.array([getattr(pl, n) for n in names])
    cn = Continuation(d.system, p, names.index(b.param), ContinuationOptions(tol=1e-13, eigen=False))
    x = _transfer(StartPoint(pl, b.profiles[i], b.basis, b.N, b.L), d)
    y = np.append(x, b.values[i])
    row = np.zeros(len(y))
    j = -1 if fix == "param" else 0
    row[j] = 1.0
    res = cn.correct(y, row, y[j], max_iter=40)
    assert res.success, res.message
    return res.y


def true_errors(b, i):
    """``(err_phi0, err_param, uncertainty_phi0, uncertainty_param)`` of point ``i``."""
    a, a2 = fine(b, i, 3, 1.6, "param"), fine(b, i, 3.5, 1.8, "param")
    c, c2 = fine(b, i, 3, 1.6, "phi0"), fine(b, i, 3.5, 1.8, "phi0")
    return (abs(a[0] - b.phi0[i]), abs(c[-1] - b.values[i]), abs(a[0] - a2[0]), abs(c[-1] - c2[-1]))


@pytest.mark.parametrize("N", [16, 20])
@pytest.mark.parametrize("S0, theta_e", [(0.0, 1.0), (5.0, 2.0), (10.0, 0.5)])
def test_branch_point_bound_against_exact_onset(N, S0, theta_e):
    """A coarse ``N`` (the error well above the rounding level): the bound on the
    branch point's ``T0`` holds the exact onset, within 10 times its distance."""
    T0c = float(onset_T0(S0, theta_e))
    d = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=theta_e), "T0", 1.5 * T0c + 0.5, tol=1e-10, estimates=True, N=N,
                 switch=False, eigen=False)
    b = d.branches[0]
    bps = [i for i, k in enumerate(b.kinds) if k == "BP"]
    assert len(bps) == 1
    i = bps[0]
    true = abs(b.values[i] - T0c)
    assert true > 1e-11          # the case measures a discretisation error, not rounding
    assert b.estimated[i]
    assert true <= b.error_param[i] <= 10 * true
    assert b.errors[i] == b.error_param[i]


def test_branch_point_at_auto_resolution_is_not_below_truth():
    """At the automatic resolution the onset is found to the rounding level: the
    bound still holds it (no upper ratio at the rounding level)."""
    T0c = float(onset_T0(5.0, 2.0))
    d = eb.trace(eb.Plate(T0=0.0, S0=5.0, theta_e=2.0), "T0", 1.5 * T0c, tol=1e-10, estimates=True, switch=False, eigen=False)
    b = d.branches[0]
    i = b.kinds.index("BP")
    assert abs(b.values[i] - T0c) <= b.error_param[i] <= 1e-10
    assert not b.flags[i]


@pytest.fixture(scope="module")
def issue_branch():
    d = eb.trace(eb.Plate(T0=0.0, **ISSUE), "T0", 10.0, at=(T0_ISSUE,), tol=1e-10, estimates=True, switch=False, eigen=False)
    return d.branches[0]


def test_issue_point(issue_branch):
    """The issue's point (N = 42, L = 3.75: true error 1.8e-11 in Phi(0), 3.0e-12 reported)."""
    b = issue_branch
    i = b.kinds.index("AT")
    assert (b.N, b.L) == (42, 3.75)
    assert abs(b.phi0[i] - 0.75884) < 1e-5
    ep, el, up, ul = true_errors(b, i)
    assert up < 0.1 * ep and ul < 0.1 * el
    assert ep <= b.error_phi0[i] <= 10 * ep
    assert el <= b.error_param[i] <= 10 * el
    # the tail estimate it replaces was below the truth
    assert max(b.error_truncation, b.error_discretisation) < ep


@pytest.mark.parametrize("N", [16, 20])
def test_bent_branch_bounds(N):
    """Every point of a coarse branch (sampled or interpolated) whose true error is
    well above its truth's uncertainty: bound >= truth, and <= 10 truth at the samples."""
    d = eb.trace(eb.Plate(T0=0.0, **ISSUE), "T0", 10.0, tol=1e-10, estimates=True, N=N, switch=False, eigen=False)
    b = d.branches[0]
    compared = 0
    for i in range(len(b)):
        ep, el, up, ul = true_errors(b, i)
        if ep > 10 * up and ep > 1e-12:
            assert b.error_phi0[i] >= ep
            if b.estimated[i]:
                assert b.error_phi0[i] <= 10 * ep
            compared += 1
        if el > 10 * ul and el > 1e-12:
            assert b.error_param[i] >= el
            if b.estimated[i]:
                assert b.error_param[i] <= 10 * el
    assert compared >= len(b) - 2
    assert all(f.startswith("unresolved") for f in b.flags[1:])   # above tol at N = 16, 20


def test_unresolved_flag_follows_the_bound(issue_branch):
    b = issue_branch
    assert all((e > b.tol) == ("unresolved" in f) for e, f in zip(b.errors, b.flags))
    assert not any(b.flags)


def test_tol_below_double_precision_says_so(caplog):
    """tol = 1e-14 on the bent plate from ``T0 = 6`` to 9: its bounds stay above it (up
    to 1.3e-14 at ``N = 240``), and no finer mesh can bring them below: one line on the
    branch, one warning, not a pretence. (This was the branch from ``T0 = 0`` to 2 at
    1e-13 until the bounds on one polynomial measured their rounding instead of
    modelling it: it now refines to ``N = 96`` and meets 1e-13, bounds in ``Phi(0)`` of
    1e-15 to 8e-14 against true errors of 1e-16 to 8e-15 by the benchmark's shooting,
    and to ``N = 144`` at 1e-14, 1e-16 to 2e-15 against 5e-18 to 2e-16.)"""
    with caplog.at_level(logging.WARNING, logger="elastobif.trace"):
        d = eb.trace(eb.Plate(T0=6.0, **ISSUE), "T0", 9.0, tol=1e-14, estimates=True, switch=False, eigen=False)
    b = d.branches[0]
    lines = [n for n in b.notes if "below what double precision allows" in n]
    assert len(lines) == 1
    assert sum("below what double precision allows" in r.getMessage() for r in caplog.records) == 1
    assert any("below what double precision allows" in p for p in d.problems())
    assert any("unresolved" in f for f in b.flags)


def test_archive_round_trip_and_old_archives(tmp_path, issue_branch):
    import h5py
    d = eb.Diagram(branches=[issue_branch])
    path = tmp_path / "a.h5"
    d.save(path)
    e = eb.load(path).branches[0]
    assert np.array_equal(e.error_phi0, issue_branch.error_phi0)
    assert np.array_equal(e.error_param, issue_branch.error_param)
    assert e.estimated == issue_branch.estimated
    # an archive written before the bounds: NaN, and it still loads (its digest is its own)
    old = tmp_path / "old.h5"
    d.save(old)
    from elastobif.archive import _content_digest, _read_header, _seal
    with h5py.File(old, "r+") as f:
        for k in ("error_phi0", "error_param", "estimated"):
            del f["branches/000"][k]
    with h5py.File(old, "r") as f:
        content = _content_digest(f)
    _seal(str(old), content)
    g = eb.load(old).branches[0]
    assert np.isnan(g.error_phi0).all() and np.isnan(g.error_param).all() and not any(g.estimated)
    assert g.errors == list(issue_branch.errors)


def test_info_shows_the_bounds(tmp_path, issue_branch, capsys):
    """``elastobif info``: the branch's ``err est`` is its largest bound; --json and
    --csv carry every point's bounds."""
    import csv
    import io
    import json
    from elastobif.cli import main
    path = tmp_path / "a.h5"
    eb.Diagram(branches=[issue_branch]).save(path)
    b = issue_branch
    main(["info", str(path)])
    out = capsys.readouterr().out
    assert f"{max(b.errors):>8.1e}" in out.splitlines()[2]
    main(["info", str(path), "--json"])
    s = json.loads(capsys.readouterr().out)["branches"][0]
    assert s["error_phi0"] == [float(v) for v in b.error_phi0]
    assert s["error_param"] == [float(v) for v in b.error_param]
    main(["info", str(path), "--csv"])
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert [float(r["error_phi0"]) for r in rows] == [float(v) for v in b.error_phi0]
    assert [r["estimated"] for r in rows] == [str(bool(v)) for v in b.estimated]


def test_bounds_above_tol_refine_the_branch():
    """Random set 11 of the benchmark (T0 from 2.38 to 3.57 at S0 = 9.4687): on the
    automatic resolution its bounds were 1.2e-10, above tol = 1e-10, and every point was
    flagged. The bounds now drive a refinement of the branch: no point is flagged, and
    the true errors (the shooting of benchmarks/_shooting.py from the Airy tail, not
    the collocation) are below tol and below each point's bound."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import _shooting as sh
    q = dict(S0=9.468718791458684, theta_e=2.0399577506035067, dtheta=0.19609429105278797)
    d = eb.trace(eb.Plate(T0=2.3824082997057365, **q), "T0", 3.5736124495586052, tol=1e-10, estimates=True)
    b = d.branches[0]
    assert d.problems() == [] and not b.flagged and max(b.errors) <= b.tol
    for i in (1, len(b) // 2, len(b) - 1):
        true = sh.solve_phi0(b.values[i], q["S0"], q["theta_e"], q["dtheta"], b.phi0[i], "T0")[0]
        assert abs(true - b.phi0[i]) <= min(b.tol, b.error_phi0[i]), (i, true - b.phi0[i], b.error_phi0[i])


def test_mirror_branches_take_their_sources_bounds(monkeypatch, caplog):
    """Where dtheta = 0 the second half of a pitchfork is stored as the mirror image of
    the first; its error bounds are the first's, copied, not solved again (half the
    refined solves). Computed on the mirrored points they come out the same."""
    import sys
    T = sys.modules["elastobif.trace"]
    plate = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)

    def solves(diag_of):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="elastobif.trace"):
            d = diag_of()
        return d, sum(int(r.getMessage().split()[2]) for r in caplog.records
                      if r.getMessage().startswith("error bounds:"))
    d1, n1 = solves(lambda: eb.trace(plate, "T0", 5.0, estimates=True, eigen=False))
    monkeypatch.setattr(T._PlateRecorder, "mirrored", lambda self, branch, source: None)
    d2, n2 = solves(lambda: eb.trace(plate, "T0", 5.0, estimates=True, eigen=False))
    assert 0 < n1 < n2
    pairs = [(i, j) for i, b in enumerate(d1.branches) for j, a in enumerate(d1.branches)
             if b.parent and j < i and a.parent == b.parent and len(a) == len(b)
             and np.allclose(b.phi0, -np.asarray(a.phi0), atol=0.0)]
    assert pairs
    for i, j in pairs:
        b1, a1, b2 = d1.branches[i], d1.branches[j], d2.branches[i]
        assert b1.errors == a1.errors and b1.error_phi0 == a1.error_phi0
        assert not b1.flagged
        for e1, e2 in zip(b1.errors, b2.errors):
            assert e1 == pytest.approx(e2, rel=1e-3, abs=1e-15)


FOLD_PLATE = dict(T0=5.0, S0=10.0, theta_e=math.pi / 4, dtheta=0.1)


@pytest.fixture(scope="module")
def fold_truth():
    """The fold in S0 of FOLD_PLATE's branch (near S0 = 11.4769) by the shooting of
    benchmarks/_shooting.py (the extremum of the true S0 along Phi(0)): not the
    collocation."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import _shooting
    return _shooting.fold_param(FOLD_PLATE["T0"], 11.4769221, FOLD_PLATE["theta_e"], FOLD_PLATE["dtheta"],
                                -0.2454733, "S0")[0]


@pytest.mark.parametrize("N", [28, 32, 40, 46, 64])
def test_fold_bound_against_shooting(N, fold_truth):
    """A fold's bound (the fold located again on the refined mesh and on that mesh's
    refinement) is never below its true error: at N = 28, 32 the error is the
    discretisation's (1e-8, 1e-9), at N = 40, 46, 64 the rounding's (1e-11 to 1e-13),
    where the refined mesh's fold is off by as much as the stored one. Before, the
    bound came from the one refined point on the fold's hyperplane: 7.5e-14 against a
    true 1.4e-13 at N = 46, within 8 % of the truth at N = 40, and 2 % below it on
    random set 54. The truth's own uncertainty is about 2e-14 there."""
    d = eb.trace(eb.Plate(**FOLD_PLATE), "S0", 14.0, switch=False, eigen=False, estimates=True, N=N)
    lp = [s for s in d.special if s.kind == "LP"]
    assert len(lp) == 1
    s = lp[0]
    err = abs(s.value - fold_truth)
    bound = d.branches[s.branch].errors[s.index]
    assert bound >= err
    if N <= 32:
        assert err > 1e-10 and bound <= 10 * err
    else:
        assert bound < 1e-10


@pytest.mark.parametrize("L", [0.1, 1000.0])
def test_straight_plate_branch_point_bound_on_a_given_domain(L):
    """A branch point of the straight plate on a domain the user fixed (N chosen for
    it): its bound is finite and not below its error against the exact Airy onset
    (on L = 0.1 the secant along the branch on the refined mesh fails; the branch
    point is then located on that mesh's straight branch by the sign of det Jx)."""
    d = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, L=L, switch=False, estimates=True)
    assert d.problems() == []
    b = d.branches[0]
    i = b.kinds.index("BP")
    exact = onset_T0(10.0, math.pi / 4)
    assert math.isfinite(b.error_param[i])
    assert abs(b.values[i] - exact) <= b.error_param[i] <= 1e-10


def test_a_point_next_to_a_fold_is_solved_again_before_it_is_flagged():
    """A member of the issue-13 sweep (S0 = 10, theta_e = 0.935484, the 20th of 32 values
    from 0.2 to 1.4, dtheta = 0.1, T0 from 0 to 6): next to the fold of its hysteresis loop, the bound interpolated
    between samples was 1.8e-10 (the fold's neighbour's, scaled by the tail) for a
    point whose true error in T0 at its Phi(0) is 1.4e-12, and the point was flagged.
    A point whose interpolated bound is above tol is solved on the refined mesh
    itself, at its T0 and at its Phi(0): no point is flagged, and next to the fold the
    bounds are not below the true errors of the shooting (benchmarks/_shooting.py)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import _shooting as sh
    th = float(np.linspace(0.2, 1.4, 32)[19])
    d = eb.trace(eb.Plate(S0=10.0, theta_e=th, dtheta=0.1), "T0", 6.0, estimates=True)
    assert d.problems() == []
    b = d.branches[0]
    k = b.kinds.index("LP")
    for i in (k - 2, k - 1):
        true = sh.solve_param(b.values[i], 10.0, th, 0.1, b.phi0[i], "T0")[0]
        assert abs(true - b.values[i]) <= b.error_param[i] <= b.tol, (i, true - b.values[i], b.error_param[i])


def test_bounds_above_tol_refine_where_the_finer_meshs_floor_allows():
    """The phase map's member ``H/Hc = 1.2, dtheta = 0`` (r = 250), the bent branch from
    the straight plate's second branch point, traced to ``theta_e = 3``. Its last points
    had bounds of 1.0e-10 to 1.8e-10 at ``N = 82`` (``max|Phi| = 3.1``), and the
    refinement was refused because the worst-case rounding of the mesh after it, times
    the bounds' safety factor, was above tol: the points stayed flagged, with no note
    why. A refinement's bounds cannot go below their floor (the modelled rounding over
    ``ROUND_MODEL_DIV``), and that floor allows tol here: the branch is refined and no
    point is flagged. The truth is the same branch on ``N = 400, L = 25`` (fixed, the
    requested values solved there at their parameter; ``N = 300, L = 20`` agrees
    with it to 4e-13)."""
    at = (2.9, 2.95, 2.99)
    plate = eb.Plate.from_ratio(1.2, 250, 0.1, 0.0)
    d = eb.trace(plate, "theta_e", 3.0, phi0_max=1.45, estimates=True, at=at)
    ref = eb.trace(plate, "theta_e", 3.0, phi0_max=1.45, at=at, N=400, L=25.0, eigen=False)
    assert d.problems() == [] and not any(b.flagged for b in d.branches)

    def at_values(diag):
        return {(round(v, 12), p > 0): (p, b, i) for b in diag.branches for i, (v, p) in
                enumerate(zip(b.values, b.phi0)) if abs(p) > 0.1 and any(abs(v - a) < 1e-12 for a in at)}
    got, truth = at_values(d), at_values(ref)
    assert len(got) == 2 * len(at) and set(got) == set(truth)
    for k, (p, b, i) in got.items():
        assert abs(p - truth[k][0]) <= b.error_phi0[i] <= b.tol, (k, p - truth[k][0], b.error_phi0[i])


def test_bounds_at_the_rounding_floor_of_a_small_mesh_are_not_below_the_truth():
    """Random set 19 (``N = 42``): the errors of its points are the rounding's (a few
    1e-14) and both meshes' difference does not show them, so the bound is its floor.
    The refined mesh's model over 8 alone was 2.8e-14 for an error of 5.4e-14 in
    ``Phi(0)`` and 3.4e-13 for 6.3e-13 in ``T0`` (the shooting of
    benchmarks/_shooting.py); the floor on one polynomial is now also 64 ulps per
    degree of the stored mesh (ROUND_OWN)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import _shooting as sh
    q = dict(S0=1.8374904771888745, theta_e=0.4707098373301575, dtheta=-0.13591803337384983)
    d = eb.trace(eb.Plate(T0=6.108479360852808, **q), "T0", 7.33017523302337, switch=False)
    b = d.branches[0]
    assert b.N == 42 and b.basis == "chebyshev" and not b.breaks
    for i in (0, 2, 4):
        true_phi0 = sh.solve_phi0(b.values[i], q["S0"], q["theta_e"], q["dtheta"], b.phi0[i], "T0")[0]
        true_T0 = sh.solve_param(b.values[i], q["S0"], q["theta_e"], q["dtheta"], b.phi0[i], "T0")[0]
        assert abs(true_phi0 - b.phi0[i]) <= b.error_phi0[i], (i, true_phi0 - b.phi0[i], b.error_phi0[i])
        assert abs(true_T0 - b.values[i]) <= b.error_param[i], (i, true_T0 - b.values[i], b.error_param[i])


def test_bounds_on_one_polynomial_measure_the_rounding_instead_of_modelling_it():
    """Random set 58 of benchmarks/random_sets.py (``S0`` from 12.74 to 19.11, one
    polynomial, ``N = 216``, traced as the benchmark does): along its long buckled
    branches the true errors grow from 1e-14 to 4e-12 (the discretisation's: the
    extended-precision residual moves these points by 1e-15 at most). Every bound is at
    least the error and, where the error is well above the truth's uncertainty and
    1e-13, at most 10 times it. With the modelled rounding floor (``eps N'**2 max|Phi|``
    over 8, and 64 ulps per degree) the bounds were 4.9e-12 for an error of 1.9e-13, 26
    times (the benchmark's truth: the shooting of benchmarks/_shooting.py)."""
    q = dict(T0=0.013661897028064418, theta_e=1.8742495225430646, dtheta=0.0)
    lo, hi = 12.739218915658387, 19.10882837348758
    d = eb.trace(eb.Plate(S0=0.5 * (lo + hi), **q), "S0", hi, switch=True, depth=1, eigen=False)
    long_ = [b for b in d.branches if b.N == 216 and len(b) >= 50 and not b.breaks]
    assert len(long_) >= 2 and not any(b.flagged for b in d.branches)
    # the last points, where the errors are largest (since 2026-12-25, with the profile
    # weighed by its mean square in the arclength, the branches have 55 and 66 points
    # instead of 56 and 70, and the errors 11 and 18 points from the end are below 1e-13:
    # too small to hold a bound to)
    checked = sum(_within_ten_of_the_shooting(b, (len(b) - 2, len(b) - 4, len(b) - 7)) for b in long_[:2])
    assert checked >= 6, checked


def _within_ten_of_the_shooting(b, indices):
    """Assert that the bounds of points ``indices`` of ``b`` are at least their true
    errors (the random benchmark's shooting truth, less its uncertainty) and, where the
    error is well above that uncertainty and 1e-13, at most 10 times it; the number of
    such measurable errors."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import random_sets as R
    checked = 0
    for i in indices:
        if b.kinds[i]:
            continue
        r = R.compare_point(b, i)
        for e, u, bound in ((r["err_phi0"], r["unc_phi0"], b.error_phi0[i]),
                            (r["err_param"], r["unc_param"], b.error_param[i])):
            assert e - u <= bound, (i, e, u, bound)
            if e > 10 * u and e > 1e-13:
                assert bound <= 10 * e, (i, e, bound)
                checked += 1
    return checked


def test_bounds_on_spectral_elements_against_the_shooting():
    """Random set 12 of benchmarks/random_sets.py (``S0`` from 22.12 to 26.55, spectral
    elements, ``N = 1472``): at the last points, where the true errors are 1e-13 to 2e-11
    (the benchmark's truth: the shooting of benchmarks/_shooting.py from the linear tail,
    no collocation, with its uncertainty), every bound is at least the error and, where
    the error is well above the truth's uncertainty, at most 10 times it. With the
    element residual's rounding level taken as that of a residual in double (``eps p N'
    max|Phi|``) the refined solves stopped at it and the bounds were 15 to 31 times these
    errors."""
    q = dict(T0=6.366073941572907, theta_e=1.9306162490573329, dtheta=-0.19952994582405614)
    mid = 0.5 * (17.696851449959205 + 26.54527717493881)
    d = eb.trace(eb.Plate(S0=mid, **q), "S0", 26.54527717493881, switch=False, eigen=False)
    b = d.branches[0]
    assert b.breaks and not b.flagged
    assert _within_ten_of_the_shooting(b, (len(b) - 1, len(b) - 6, len(b) - 11)) >= 3
