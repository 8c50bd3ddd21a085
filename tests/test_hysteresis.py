"""Hysteresis (dtheta != 0): the pitchfork unfolds; folds are true folds; the
branches tend to the dtheta = 0 ones as dtheta -> 0."""

import numpy as np
import pytest

import elastobif as eb

R, X = 250.0, 1.71   # fig:h4


@pytest.fixture(scope="module")
def bp_theta():
    d = eb.trace(eb.Plate.from_ratio(X, R, 0.1), "theta_e", 3.0, switch=False, eigen=False, tol=1e-9)
    (bp,) = [s for s in d.special if s.kind == "BP"]
    return bp.value


@pytest.fixture(scope="module")
def smooth():
    """The branch connected to the nearly straight plate, for three hystereses."""
    return {dt: eb.trace(eb.Plate.from_ratio(X, R, 0.1, dt), "theta_e", 3.0, tol=1e-9, phi0_max=1.2)
            for dt in (0.1, 0.01, 0.001)}


def test_no_straight_solution_with_hysteresis(smooth):
    b = smooth[0.1].branches[0]
    assert np.all(np.asarray(b.phi0) > 0)


@pytest.mark.parametrize("dt", [0.1, 0.01, 0.001])
def test_folds_are_true_folds(smooth, dt):
    d = smooth[dt]
    folds = [s for s in d.special if s.kind == "LP"]
    assert folds, "the unfolded pitchfork turns at a fold"
    for s in folds:
        b = d.branches[s.branch]
        v, nu, i = np.asarray(b.values), np.asarray(b.n_unstable), s.index
        assert 0 < i < len(v) - 1
        # d(param)/ds changes sign: the fold value is a local extremum of the branch
        assert (v[i - 1] - v[i]) * (v[i + 1] - v[i]) > 0
        # and one eigenvalue crosses zero there
        assert abs(int(nu[i + 1]) - int(nu[i - 1])) == 1


def test_branches_tend_to_symmetric_ones(smooth, bp_theta):
    """As dtheta -> 0 the fold tends to the branch point and Phi(0) below it to 0."""
    fold_gap, phi_at_1 = [], []
    for dt in (0.1, 0.01, 0.001):
        d = smooth[dt]
        (lp,) = [s for s in d.special if s.kind == "LP"][:1]
        fold_gap.append(abs(lp.value - bp_theta))
        b = d.branches[0]
        v, ph = np.asarray(b.values), np.asarray(b.phi0)
        k = int(np.argmin(np.abs(v - 1.0)))
        phi_at_1.append(abs(ph[k]))
    assert np.all(np.diff(fold_gap) < 0), fold_gap
    assert np.all(np.diff(phi_at_1) < 0), phi_at_1
    assert fold_gap[-1] < 0.05 and phi_at_1[-1] < 1e-3


def test_mirror_symmetry_with_hysteresis():
    """(Phi, dtheta) -> (-Phi, -dtheta) maps solutions to solutions."""
    a = eb.trace(eb.Plate.from_ratio(X, R, 0.1, 0.1), "theta_e", 1.5, tol=1e-10, switch=False)
    b = eb.trace(eb.Plate.from_ratio(X, R, 0.1, -0.1), "theta_e", 1.5, tol=1e-10, switch=False)
    ba, bb = a.branches[0], b.branches[0]
    np.testing.assert_allclose(bb.values, ba.values, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(bb.profiles), -np.asarray(ba.profiles), rtol=0, atol=1e-10)


#: a plate with hysteresis whose state Newton does not reach from the straight profile
#: (found by a random search: the strongly bent state, Phi(0) ~ 0.99)
HARD_START = dict(T0=4.0459372884781555, S0=26.613867207268775, theta_e=1.0652843944919659,
                  dtheta=-0.24222498532400324)


def test_start_reached_by_continuation_in_dtheta():
    """Where Newton from Phi = 0 fails, the first point is the straight plate continued
    in dtheta: the trace starts, its first point solves the plate (residual re-check), and
    the mirror plate (-dtheta) starts at the mirror state (MODEL.md: (Phi, dtheta) ->
    (-Phi, -dtheta)), to 1e-9."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent / "stress"))
    from _stress import residuals
    d = eb.trace(eb.Plate(**HARD_START), "T0", HARD_START["T0"] + 0.5, switch=False, eigen=False)
    b = d.branches[0]
    assert b.values[0] == HARD_START["T0"] and b.end_reason == "stop"
    assert abs(b.phi0[0]) > 0.5
    assert residuals(b, floor=True).max() < 1e-8
    m = eb.trace(eb.Plate(**{**HARD_START, "dtheta": -HARD_START["dtheta"]}), "T0", HARD_START["T0"] + 0.5,
                 switch=False, eigen=False)
    assert abs(m.branches[0].phi0[0] + b.phi0[0]) < 1e-9


SET28 = dict(T0=8.553953903842563, theta_e=0.8688668709721648)


def _shooting():
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import _shooting
    return _shooting


def test_no_start_says_why():
    """Random benchmark set 28: neither Newton nor the continuation in dtheta (it folds
    back before dtheta = -0.24, and so does its mirror image) reaches a state: one error
    naming both, and saying that no state has that dtheta. The independent shooting
    agrees: the meniscus mismatch of the decaying bulk solution keeps one sign over
    |Phi(0)| <= 1.5, so no state of the plate has Phi(0) there."""
    pl = eb.Plate(S0=35.83408678415374, dtheta=-0.24165010845458632, **SET28)
    with pytest.raises(RuntimeError, match=r"no solution at the start.*continuation in dtheta.*mirror image "
                                           r"cover dtheta in \[-0.17\d+, 0.17\d+\].*no state there has"):
        eb.trace(pl, "S0", 53.75113017623062)
    m = _shooting().meniscus_mismatch(pl.T0, pl.S0, pl.theta_e, pl.dtheta, np.linspace(-1.5, 1.5, 61))
    assert np.isfinite(m).all()
    assert (np.sign(m) == np.sign(m[0])).all() and np.abs(m).min() > 0.1


def test_start_reached_through_the_mirror_image():
    """Set 28's plate at dtheta = -0.15: the straight plate's continuation in dtheta
    turns at a fold (dtheta = -0.12) before it, but its mirror image (MODEL.md:
    (Phi, dtheta) -> (-Phi, -dtheta)) reaches it: the trace starts there, on the state
    the shooting finds (to 1e-9: the default trace has no error estimates)."""
    pl = eb.Plate(S0=44.79260848019218, dtheta=-0.15, **SET28)
    h = eb.trace(pl.with_param("dtheta", 0.0), "dtheta", -0.15, switch=False, eigen=False)
    assert min(h.branches[0].values) > -0.13
    d = eb.trace(pl, "S0", pl.S0 + 1, switch=False, eigen=False)
    b = d.branches[0]
    assert b.values[0] == pl.S0 and b.end_reason == "stop"
    p = _shooting().solve_phi0(pl.T0, pl.S0, pl.theta_e, pl.dtheta, b.phi0[0])[0]
    assert abs(p - b.phi0[0]) < 1e-9 and p < -1.0
