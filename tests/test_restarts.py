"""Restarts from every kind of stored point, in every parameter (issue 9, cases 5-7).

Oracles: branch points of the straight plate from the exact Airy condition
(docs/model.md); every stored point re-solved as a true solution; a start at a
fold is a fold of the new parameter too (its tangent has no parameter part).
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import optimize, special

import elastobif as eb

PARAMS = ["T0", "S0", "theta_e", "dtheta"]


def onset_residual(T0, S0, th):
    a = 2 * S0 * math.cos(th)
    ai, aip, _, _ = special.airy(a)
    return 2 * T0 * math.sin(th) * math.cos(math.pi / 4 - th / 2) + aip / ai


@pytest.fixture(scope="module")
def default():
    return eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, at=[3.5, 4.0])


@pytest.fixture(scope="module")
def hysteresis():
    """dtheta = 0.1 at H/Hc = 1.71, r = 250: the unfolded pitchfork turns at a fold (fig:h4)."""
    return eb.trace(eb.Plate.from_ratio(1.71, 250.0, 0.1, 0.1), "theta_e", 3.0, tol=1e-9, phi0_max=1.2)


def stops_for(plate, param):
    """One stop value each way from the plate's value of ``param``, inside its range."""
    v = getattr(plate, param)
    span = {"T0": 1.0, "S0": 2.0, "theta_e": 0.3, "dtheta": 0.05}[param]
    out = []
    for s in (v - span, v + span):
        try:
            plate.with_param(param, s)
            out.append(s)
        except ValueError:
            pass
    return out


def assert_solutions(diag, tol=1e-8):
    """Every stored point solves the plate BVP on its own discretisation: each residual
    row below ``tol`` or its rounding level ``8 eps sum_j |J_ij| |x_j|`` (Newton's own
    convergence test: a collocated second derivative has entries ~ N**4 / L**2)."""
    from elastobif.plate.problem import discretisation
    eps8 = 8 * np.finfo(float).eps
    for b in diag.branches:
        d = discretisation(b.basis, b.N, b.L, "robin", b.tol, b.coords)
        names = list(b.fixed)
        for i in range(len(b)):
            x = np.asarray(b.profiles[i])
            p = np.array([b.fixed[k] if k != b.param else b.values[i] for k in names])
            r, Jx, _ = d.compiled.eval(x, p)
            assert np.all(np.abs(r) <= tol + eps8 * (np.abs(Jx) @ np.abs(x))), (b.param, b.values[i])


@pytest.mark.parametrize("param", PARAMS)
def test_restart_from_a_fold_in_every_parameter(hysteresis, param):
    (lp,) = [s for s in hysteresis.special if s.kind == "LP"][:1]
    start = hysteresis.point(lp.label)
    for stop in stops_for(start.plate, param):
        d = eb.trace(start, param, stop, tol=1e-9, switch=False, phi0_max=1.2)
        assert len(d.branches) == 2, "a fold start gives both halves of the branch"
        for b in d.branches:
            assert len(b) >= 3, (param, stop, b.end_reason)
            assert not b.end_reason.startswith(("ds_min", "max_steps")), b.end_reason
        # both halves leave the fold on the same side in the parameter (a fold)
        side = [np.sign(b.values[2] - b.values[0]) for b in d.branches]
        assert side[0] == side[1], (param, stop)
        # at a fold the residual grows only quadratically along the null vector: the
        # state there is determined to ~ sqrt(residual / curvature), not to tol
        assert_allclose(d.branches[0].phi0[0], lp.phi0, atol=1e-5)


def test_restart_from_a_fold_cli(hysteresis, tmp_path):
    from _cli import run_cli
    hysteresis.save(tmp_path / "hy.h5")
    p = run_cli(["trace", "--from", "hy.h5:LP1", "--param", "T0", "--stop", "0", "-o", "out.h5", "--quiet"],
                tmp_path)
    assert p.returncode in (0, 3), p.stderr
    assert len(eb.load(tmp_path / "out.h5").branches) >= 2


@pytest.mark.parametrize("param,stop", [("T0", 6.0), ("T0", 0.0), ("S0", 0.0), ("S0", 12.0),
                                        ("theta_e", 0.3), ("theta_e", 1.2)])
def test_restart_from_a_branch_point_switches(default, param, stop):
    start = default.point("BP1")
    d = eb.trace(start, param, stop)
    b0 = d.branches[0]
    assert b0.kinds[0] == "BP" and d.special[0].label == "BP1" and d.special[0].index == 0
    assert b0.end_reason == "stop" and b0.values[-1] == stop
    assert np.all(np.asarray(b0.phi0) == 0.0), "the branch carrying the parameter is the straight plate"
    bent = [b for b in d.branches if b.parent == "BP1"]
    assert len(bent) == 2
    assert_allclose(sorted(b.phi0[-1] for b in bent)[0], -sorted(b.phi0[-1] for b in bent)[1], rtol=1e-8)
    for b in bent:
        assert len(b) >= 5 and not b.ended_early, b.end_reason


@pytest.mark.parametrize("plate", [eb.Plate(S0=10.0, theta_e=math.pi / 4), eb.Plate(S0=3.0, theta_e=math.pi / 3),
                                   eb.Plate(S0=0.0, theta_e=math.pi / 6)])
def test_restart_from_branch_point_over_several_plates(plate):
    d0 = eb.trace(plate, "T0", 8.0, switch=False)
    start = d0.point("BP1")
    d = eb.trace(start, "T0", 8.0)
    assert len([b for b in d.branches if b.parent == "BP1"]) == 2


@pytest.mark.parametrize("label,param,stop", [("AT4", "theta_e", 0.1), ("AT3", "T0", 0.0), ("AT4", "S0", 30.0)])
def test_bent_branch_arriving_at_the_straight_plate_reports_the_branch_point(default, label, param, stop):
    """The bending pitchfork is a corner: a bent branch followed into it used to end
    with ds_min there, or to slide onto the straight plate without a word."""
    start = default.point(label)
    d = eb.trace(start, param, stop)
    b0 = d.branches[0]
    assert b0.end_reason == "reached branch point", b0.end_reason
    bp = d.special[0]
    assert bp.kind == "BP" and bp.index == len(b0) - 1 and bp.phi0 == 0.0
    pl = b0.plate_at(bp.index)
    assert abs(onset_residual(pl.T0, pl.S0, pl.theta_e)) < 1e-8
    # and the trace goes on along the straight plate to the stop
    straight = [b for b in d.branches if b.parent == bp.label and np.all(np.asarray(b.phi0) == 0.0)]
    assert straight and straight[0].values[-1] == stop


@pytest.mark.parametrize("param,stop", [("r", 5000.0), ("H_over_Hc", 0.5)])
def test_branch_turning_back_past_its_start_goes_on(param, stop):
    """Case 7: bent branches that head back past the start value are not cut there
    (the paper's plate, theta_e = 100deg: the pitchfork is subcritical in r and H/Hc)."""
    plate = eb.Plate(T0=0.280185, S0=0.884816, theta_e=100 * math.pi / 180)
    v0 = getattr(plate, param)
    d = eb.trace(plate, param, stop, tol=1e-8)
    bent = [b for b in d.branches if b.parent]
    assert len(bent) == 2
    for b in bent:
        assert len(b) >= 10, (len(b), b.end_reason)
        v = np.asarray(b.values)
        assert np.any((v - v0) * (stop - v0) < 0), "the branch goes on behind the start"
        assert b.end_reason in ("window", "phi0_max", "stop"), b.end_reason
    assert not d.problems()


def test_branch_running_into_the_straight_plate_stops_at_its_branch_point(default):
    """From AT4 (T0 = 4) down in theta_e the bent half with Phi(0) > 0 runs into the
    straight plate at a corner (Phi(0) ~ |theta_e - theta_c|). The branch point is
    located where the monitor, extrapolated along the tangent, reaches zero within a
    failed step: at the exact Airy onset (k T0 Ai(c) + Ai'(c) = 0, c = 2 S0 cos theta_e)
    to 1e-10, after a dozen points, not after 17 more crept within 7e-8 of it."""
    d = eb.trace(default.point("AT4"), "theta_e", 0.1)
    (b,) = [b for b in d.branches if b.end_reason == "reached branch point"]
    assert b.kinds[-1] == "BP" and b.phi0[-1] == 0.0

    def onset(th):
        ai, aip, _, _ = special.airy(2.0 * 10.0 * math.cos(th))
        return 2.0 * math.sin(th) * math.cos(math.pi / 4 - th / 2) * 4.0 * ai + aip
    exact = optimize.brentq(onset, 0.55, 0.65, xtol=1e-15)
    assert abs(b.values[-1] - exact) < 1e-10
    assert len(b) <= 15, len(b)
    assert all(abs(p) > 1e-4 for p in b.phi0[:-1])


def test_complex_pair_crossing_is_a_hopf_point(default, tmp_path):
    """From AT4 (a bent point at T0 = 4) down in theta_e, the mirror bent half passes
    a complex pair across the imaginary axis near theta_e = 0.9166 and back near
    0.9182: det Jx keeps its sign, so no BP or LP explains the change of n_unstable.
    It used to be a note on the branch (issue 12: Hopf points); it is now two Hopf
    points, HB1 and HB2, with two unstable eigenvalues between them (a complex pair)
    and a pair +- i omega on the axis at each, and nothing left to note."""
    d = eb.trace(default.point("AT4"), "theta_e", 0.1)
    assert d.problems() == []
    hbs = [s for s in d.special if s.kind == "HB"]
    assert [s.label for s in hbs] == ["HB1", "HB2"]
    j = hbs[0].branch
    assert hbs[1].branch == j
    b = d.branches[j]
    assert 0.9160 < hbs[0].value < hbs[1].value < 0.9190
    nu = np.asarray(b.n_unstable)
    i0, i1 = hbs[0].index, hbs[1].index
    assert np.all(nu[i0 + 1:i1] == 2) and nu[i0 - 1] == 0 and nu[i1 + 1] == 0
    for i in range(i0 + 1, i1):
        lead = np.asarray(b.eigenvalues[i][:2])
        assert np.all(lead.real > 0) and abs(lead[0].imag) > 1.0
        assert_allclose(lead[0], np.conj(lead[1]), rtol=1e-8)
    for s in hbs:
        lead = np.asarray(b.eigenvalues[s.index])
        k = int(np.argmin(np.abs(lead - 1j * s.omega)))
        assert abs(lead[k].real) <= 1e-6 * s.omega and s.omega > 1.0
        assert_allclose(lead[k].imag, s.omega, rtol=1e-6)
    d.save(tmp_path / "n.h5")
    back = eb.load(tmp_path / "n.h5")
    assert [(s.label, s.omega) for s in back.special if s.kind == "HB"] == [(s.label, s.omega) for s in hbs]


def test_branch_point_restarted_in_a_symmetry_breaking_parameter(default):
    """From the straight plate's BP1 in dtheta (hysteresis breaks the symmetry): the
    family through it is traced both ways, mirror images of each other
    ((Phi, dtheta) -> (-Phi, -dtheta)), and the start is not called a fold."""
    d = eb.trace(default.point("BP1"), "dtheta", 0.1)
    assert len(d.branches) == 2
    a, b = d.branches
    assert not [s for s in d.special if s.kind in ("LP", "BP")]
    assert a.values[-1] == 0.1 and b.values[-1] == -0.1
    assert_allclose(a.phi0[-1], -b.phi0[-1], rtol=1e-9)
    assert not d.problems()


@pytest.mark.parametrize("label", ["AT4", "b1:5", "b0:-1", "BP1"])
@pytest.mark.parametrize("param", PARAMS)
def test_restart_from_every_kind_of_label_in_every_parameter(default, label, param):
    """Every label kind, every parameter, both ways: a trace that starts and goes on,
    whose every stored point solves the plate equations."""
    start = default.point(label)
    for stop in stops_for(start.plate, param):
        d = eb.trace(start, param, stop, tol=1e-9, max_steps=400)
        b0 = d.branches[0]
        assert len(b0) >= 2, (label, param, stop, b0.end_reason)
        for b in d.branches:
            assert not b.end_reason.startswith(("ds_min", "max_steps")), (label, param, stop, b.end_reason)
        assert_solutions(d, tol=1e-7)
