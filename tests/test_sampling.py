"""Sampling of branches and requested values (issue 9, cases 8 and 9).

Oracles: a branch drawn as a curve in the (param, phi0) plane has no step longer
than the options allow; requested values are stored exactly, once, and labelled;
bad requests are refused.
"""

import math

import numpy as np
import pytest

import elastobif as eb

from _cli import run_cli, stderr_lines


@pytest.mark.parametrize("S0,theta_deg,stop", [(300.0, 45.0, 30.0), (50.0, 45.0, 30.0), (300.0, 5.0, 250.0)])
def test_bent_branches_are_sampled_finely(S0, theta_deg, stop):
    """A profile in a boundary layer (large c) has a small L2 norm: the bent branches
    used to get 2 points. Every step now moves phi0 by at most dphi0_max and the
    parameter by at most ds_max."""
    d = eb.trace(eb.Plate(S0=S0, theta_e=theta_deg * math.pi / 180), "T0", stop)
    bent = [b for b in d.branches if b.parent]
    assert len(bent) == 2
    ds_max = stop / 25
    for b in bent:
        v, p = np.asarray(b.values), np.asarray(b.phi0)
        assert len(b) >= 10
        assert np.abs(np.diff(p)).max() <= 0.1 + 1e-12
        assert np.abs(np.diff(v)).max() <= ds_max * 1.0001


def test_dphi0_max_option():
    d = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, dphi0_max=0.02)
    for b in d.branches[1:]:
        assert np.abs(np.diff(b.phi0)).max() <= 0.02 + 1e-12
    with pytest.raises(ValueError, match="dphi0_max"):
        eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, dphi0_max=0.0)


def test_at_the_stop_value_is_stored_once():
    d = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 8.0, at=[8.0], switch=False)
    b = d.branches[0]
    assert b.values.count(8.0) == 1
    assert b.kinds[-1] == "AT" and b.values[-1] == 8.0 and b.end_reason == "stop"


def test_a_regular_step_landing_on_a_requested_value_is_labelled():
    """ds_max = 0.5 from T0 = 0: the regular steps land on 20 and 25 exactly."""
    d = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 30.0, at=[20.0, 25.0], ds_max=0.5, switch=False)
    b = d.branches[0]
    for v in (20.0, 25.0):
        assert b.values.count(v) == 1
        assert b.kinds[b.values.index(v)] == "AT"
    assert sorted(s.value for s in d.special if s.kind == "AT") == [20.0, 25.0]


def test_requested_values_are_exact_on_every_branch():
    at = [3.0, 3.5, 4.0, 4.5, 5.0]
    d = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, at=at)
    for b in d.branches:
        got = [v for v, k in zip(b.values, b.kinds) if k == "AT"]
        assert got == at      # exactly, not to rounding
    # and restarted from a point next to the branch point, where the bordered LU is worst
    d2 = eb.trace(d.point("BP1"), "T0", 3.0, at=[2.9, 2.95])
    for b in d2.branches[1:]:
        assert [v for v, k in zip(b.values, b.kinds) if k == "AT"] == [2.9, 2.95]


def test_requested_values_stay_exact_when_the_branch_is_re_discretised():
    """theta_e = 1.4, S0 = 10: the bent branch is re-discretised three times on its way
    to T0 = 0.05 (N 42 -> 118, its meniscus layer), after it has passed T0 = 0.6. Its
    points are solved again on each new mesh; a requested value is solved at that value,
    not on its Keller hyperplane (which moved 0.6 to 0.600000000000101)."""
    d = eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=1.4), "T0", 6.0, at=[0.6, 0.3, 0.07])
    bent = [b for b in d.branches if b.parent]
    assert bent and all(b.N > d.branches[0].N for b in bent)     # re-discretised
    for b in bent:
        assert [v for v, k in zip(b.values, b.kinds) if k == "AT"] == [0.6, 0.3, 0.07]
    assert sorted({s.value for s in d.special if s.kind == "AT"}) == [0.07, 0.3, 0.6]


def test_at_outside_the_window_is_refused():
    with pytest.raises(ValueError, match="outside the window"):
        eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 6.0, at=[10.0])


@pytest.mark.parametrize("at", ["", "3,,4", ",", "10"])
def test_bad_at_on_the_command_line(tmp_path, at):
    p = run_cli(["trace", "--param", "T0", "--stop", "6", "--S0", "10", "--at", at, "-o", "x.h5", "--quiet"],
                tmp_path)
    assert p.returncode == 2
    lines = stderr_lines(p.stderr)
    assert len(lines) == 1 and lines[0].startswith("elastobif: error: ")
    assert not (tmp_path / "x.h5").exists()
