"""A thin boundary layer: theta_e = pi/6, S0 = 100 (c = 2 S0 cos theta_e = 173).

The neutral mode ``Ai(S + c)`` decays over ``1/sqrt(c)``: the automatic ``N, L``
must resolve a layer at ``S = 0`` an order of magnitude thinner than in the
paper's scenes. The branch point must still sit on the exact onset.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.plate.linear import onset_T0

from _stress import assert_finite, assert_points_solve

THETA_E = math.pi / 6


@pytest.mark.parametrize("S0", [100.0, 1000.0])
def test_branch_point_on_the_exact_onset(S0):
    exact = float(onset_T0(S0, THETA_E))
    assert exact > 10.0
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=THETA_E), param="T0", stop=1.5 * exact,
                    switch=False, eigen=False)
    b = diag.branches[0]
    assert b.end_reason == "stop", b.end_reason
    assert b.values[-1] == 1.5 * exact
    bps = [s for s in diag.special if s.kind == "BP"]
    assert len(bps) == 1, [s.value for s in bps]
    assert bps[0].phi0 == 0.0
    assert_allclose(bps[0].value, exact, rtol=0, atol=1e-9)
    assert_finite(diag)
    assert_points_solve(diag)


def test_automatic_resolution_resolves_the_layer():
    """The neutral mode at onset, Ai(S + c) on the chosen nodes, has a negligible
    polynomial tail (the criterion the resolution promises, README)."""
    from scipy import special
    from elastobif.core.basis import Basis
    S0 = 100.0
    exact = float(onset_T0(S0, THETA_E))
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=THETA_E), param="T0", stop=1.5 * exact,
                    switch=False, eigen=False, max_steps=1)
    b = diag.branches[0]
    c = 2 * S0 * math.cos(THETA_E)
    basis = Basis(b.basis, b.N, b.L)
    mode = special.airye(basis.S + c)[0] * np.exp(-2 / 3 * ((basis.S + c) ** 1.5 - c ** 1.5))
    mode /= mode[0]
    tol = 1e-10
    # README, "How the numbers are chosen": decayed by sqrt(tol) 1e-3 at L, tail below tol/100
    assert abs(mode[-1]) <= math.sqrt(tol) * 1e-3
    assert basis.tail(mode, k=2) < tol / 100
