"""Branches that drive |Phi(0)| towards pi/2, where the coefficient
c = S0 (cos theta_L + cos theta_R) / cos Phi(0) blows up (docs/model.md).

They must end cleanly at |Phi(0)| = phi0_max, exactly, with reason
"phi0_max": no NaN or inf anywhere, no ERROR in the log, every point a solution.

* fig:h3 (a): H/Hc = 1.54, r = 250, theta_e from 0.1 to 3: the bent branches
  of the subcritical pitchfork run up to |Phi(0)| = phi0_max (1.5, the default,
  and 1.55, where c is 48 times its straight-plate value).
* fig:bifurcationbuckling: T0 = 0.25, theta_e = 2pi/3, S0 from 0 to 3.5 with
  switching: the BP2 branches turn at a fold and run up to phi0_max = 1.2
  before S0 = 3.5; the BP1 branches are subcritical and end at S0 = 0.
"""

import logging
import math

import numpy as np
import pytest

import elastobif as eb

from _stress import assert_finite, assert_points_solve


def _check_clean(diag, caplog, eigen):
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert not errors, [r.getMessage() for r in errors]
    assert_finite(diag, eigen=eigen)
    # near |Phi(0)| = pi/2 the mesh has N ~ 126 and the collocated second
    # derivative's entries ~ N**4 / L**2: a row's residual cannot be evaluated
    # below ~ 8 eps sum_j |J_ij| |x_j| (2e-9 there), so only what exceeds that
    # rounding level counts (as Newton's own criterion, core/newton.py)
    assert_points_solve(diag, floor=True)


def _assert_phi0_max_end(b, phi0_max):
    assert b.end_reason == "phi0_max", b.end_reason
    assert abs(b.phi0[-1]) == phi0_max, repr(b.phi0[-1])
    assert b.profiles[-1][0] == b.phi0[-1]
    ph = np.abs(np.asarray(b.phi0))
    assert np.all(ph[:-1] < phi0_max), "phi0_max must be reached at the last point only"


@pytest.mark.parametrize("phi0_max", [1.5, 1.55])
def test_h3a_bent_branches_end_at_phi0_max(phi0_max, caplog):
    caplog.set_level(logging.INFO)
    diag = eb.trace(eb.Plate.from_ratio(1.54, 250.0, 0.1), param="theta_e", stop=3.0, switch=True,
                    eigen=True, phi0_max=phi0_max)
    assert diag.branches[0].end_reason == "stop"
    bent = [b for b in diag.branches if b.parent]
    assert len(bent) == 2
    for b in bent:
        _assert_phi0_max_end(b, phi0_max)
    assert sorted(math.copysign(1, b.phi0[-1]) for b in bent) == [-1, 1]
    _check_clean(diag, caplog, eigen=True)


def test_buckling_branches_end_at_phi0_max(caplog):
    caplog.set_level(logging.INFO)
    phi0_max = 1.2
    diag = eb.trace(eb.Plate(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3), param="S0", stop=3.5,
                    switch=True, eigen=True, tol=1e-8, phi0_max=phi0_max)
    bp = {s.label: s for s in diag.special if s.kind == "BP"}
    assert sorted(bp) == ["BP1", "BP2"]
    bp1 = [b for b in diag.branches if b.parent == "BP1"]
    bp2 = [b for b in diag.branches if b.parent == "BP2"]
    assert len(bp1) == 2 and len(bp2) == 2
    for b in bp1:       # subcritical: back to S0 = 0 below phi0_max
        assert b.end_reason == "window" and b.values[-1] == 0.0
        assert np.all(np.abs(b.phi0) < phi0_max)
    for b in bp2:       # through a fold, then up to phi0_max
        _assert_phi0_max_end(b, phi0_max)
        assert b.values[-1] < 3.5
        assert any(k == "LP" for k in b.kinds)
    _check_clean(diag, caplog, eigen=True)


def test_phi0_max_near_pi_over_2_is_accepted_or_rejected_cleanly():
    """phi0_max must lie below pi/2: at pi/2 and above a ValueError, not a trace."""
    plate = eb.Plate.from_ratio(1.54, 250.0, 0.1)
    for bad in (math.pi / 2, 1.6, math.inf, math.nan, 0.0, -1.0):
        with pytest.raises(ValueError, match="phi0_max"):
            eb.trace(plate, param="theta_e", stop=3.0, phi0_max=bad)
