"""Branch points of the straight plate against the exact Airy onset (docs/model.md, "Linear theory").

The headline values are the literal numbers of docs/model.md; the grid checks use
the closed form ``onset_T0`` / ``onset_S0`` of :mod:`elastobif.plate.linear`,
which is scipy's Airy functions and nothing of the solver.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import special

import elastobif as eb
from elastobif.plate.linear import onset_S0, onset_T0

from _scenes import BUCKLING_PLATE, bp_of_branch

# --- literal values of docs/model.md -------------------------------------------
T0C_S0_10_PI_4 = 2.891616200409
BUCKLING_BPS = (0.515612146471, 3.119174977939, 4.733590332390, 6.095710550514, 7.315671019524)
T0C_PI_2 = 0.364505566474


def test_model_literals_agree_with_airy():
    """The literal values are what the onset equation says (guards the oracle itself)."""
    assert_allclose(float(onset_T0(10.0, math.pi / 4)), T0C_S0_10_PI_4, rtol=0, atol=1e-12)
    assert_allclose(onset_S0(0.25, 2 * math.pi / 3, 8.0), BUCKLING_BPS, rtol=0, atol=1e-12)
    ai, aip, _, _ = special.airy(0.0)
    assert_allclose(-aip / (2 * ai), T0C_PI_2, rtol=0, atol=1e-12)


def test_bending_onset_default_scene(default_diagram):
    bps = bp_of_branch(default_diagram, 0)
    assert bps, "no branch point on the straight branch"
    assert bps[0].phi0 == 0.0
    assert_allclose(bps[0].value, T0C_S0_10_PI_4, rtol=0, atol=1e-10)
    assert_allclose(bps[0].value, float(onset_T0(10.0, math.pi / 4)), rtol=0, atol=1e-10)


@pytest.fixture(scope="module")
def buckling_to_8():
    return eb.trace(eb.Plate(**BUCKLING_PLATE), param="S0", stop=8.0, switch=False, eigen=False, tol=1e-10)


def test_buckling_onsets_exactly_five(buckling_to_8):
    bps = [s for s in buckling_to_8.special if s.kind == "BP"]
    assert len(bps) == 5
    assert all(s.branch == 0 for s in bps)
    values = sorted(s.value for s in bps)
    assert_allclose(values, BUCKLING_BPS, rtol=0, atol=1e-9)
    assert_allclose(values, onset_S0(0.25, 2 * math.pi / 3, 8.0), rtol=0, atol=1e-9)


@pytest.mark.parametrize("S0", [0.0, 3.0, 10.0])
def test_bending_onset_at_right_angle_independent_of_S0(S0):
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=math.pi / 2), param="T0", stop=1.0,
                    switch=False, tol=1e-10)
    bps = bp_of_branch(diag, 0)
    assert len(bps) == 1
    assert_allclose(bps[0].value, T0C_PI_2, rtol=0, atol=1e-9)


# --- a deterministic grid over (S0, theta_e), both sides of pi/2 ---------------
THETA_GRID = np.linspace(0.1, 3.0, 11)
S0_GRID = (0.0, 1.0, 3.0, 6.0, 10.0)
# pairs whose onset is at T0 > 0.05 (for theta_e > pi/2 and large S0 the
# straight plate is already unstable at T0 = 0: onset_T0 < 0, skipped)
GRID = [(S0, float(th)) for th in THETA_GRID for S0 in S0_GRID if onset_T0(S0, th) > 0.05]


def test_grid_has_enough_pairs():
    assert len(GRID) >= 20
    assert sum(th < math.pi / 2 for _, th in GRID) >= 5
    assert sum(th > math.pi / 2 for _, th in GRID) >= 5


@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
@pytest.mark.parametrize("S0, theta_e", GRID, ids=[f"S0={s:g}-th={t:.2f}" for s, t in GRID])
def test_first_branch_point_is_the_onset(basis, S0, theta_e):
    exact = float(onset_T0(S0, theta_e))
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=theta_e), param="T0", stop=exact + 1.0,
                    switch=False, eigen=False, basis=basis, tol=1e-10)
    assert diag.branches[0].basis == basis
    bps = bp_of_branch(diag, 0)
    assert bps, f"no branch point found (exact onset T0 = {exact!r})"
    assert_allclose(bps[0].value, exact, rtol=0, atol=1e-9)
