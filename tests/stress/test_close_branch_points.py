"""Many close branch points: T0 = 0.25, theta_e = 2pi/3, S0 from 0 to 30.

The straight plate has 35 branch points in that window (the higher buckling
modes); near S0 = 30 they are ~0.6 apart, less than one default step
(ds_max = 30/25 on the straight branch, where arclength is |dS0|), and with
ds_max = 3 up to five fall in one step. Each must be found exactly once, at the
exact Airy root (docs/model.md, "Linear theory"), and the count of unstable
eigenvalues must step by one at each of them. ds_max = 30 asks for the whole
window in one step (the step must be cut until each crossing is alone).
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.plate.linear import onset_S0

from _stress import assert_finite, assert_points_solve, crossing_count

T0, THETA_E, S0_MAX = 0.25, 2 * math.pi / 3, 30.0
ATOL_BP = 1e-8
# docs/model.md's literal first five
MODEL_BPS = (0.515612146471, 3.119174977939, 4.733590332390, 6.095710550514, 7.315671019524)


@pytest.fixture(scope="module")
def exact():
    roots = onset_S0(T0, THETA_E, S0_MAX)
    assert_allclose(roots[:5], MODEL_BPS, rtol=0, atol=1e-12)
    return roots


@pytest.fixture(scope="module", params=[("chebyshev", None), ("chebyshev", 3.0), ("chebyshev", 30.0),
                                        ("legendre", 3.0)],
                ids=["ds_max=default", "ds_max=3", "ds_max=30(one step)", "legendre-ds_max=3"])
def diagram(request):
    basis, ds_max = request.param
    diag = eb.trace(eb.Plate(T0=T0, S0=0.0, theta_e=THETA_E), param="S0", stop=S0_MAX,
                    switch=False, eigen=True, ds_max=ds_max, basis=basis)
    assert diag.branches[0].basis == basis
    return ds_max, diag


def test_oracle_has_roots_closer_than_a_step(exact, diagram):
    """The scene really is a stress: somewhere two roots fall within one step."""
    ds_max, _ = diagram
    step = ds_max if ds_max is not None else S0_MAX / 25
    assert len(exact) == 35
    assert np.min(np.diff(exact)) < step / 2


def test_branch_reaches_the_stop(diagram):
    _, diag = diagram
    b = diag.branches[0]
    assert b.end_reason == "stop", b.end_reason
    assert b.values[0] == 0.0 and b.values[-1] == S0_MAX
    assert np.all(np.diff(b.values) > 0), "the straight branch must advance monotonically in S0"
    assert np.all(np.asarray(b.profiles) == 0.0), "the straight plate is exactly Phi = 0"


def test_every_root_found_exactly_once(exact, diagram):
    _, diag = diagram
    bps = np.array(sorted(s.value for s in diag.special if s.kind == "BP"))
    near = np.abs(bps[:, None] - exact[None, :]) < ATOL_BP
    missing = exact[near.sum(axis=0) == 0]
    twice = exact[near.sum(axis=0) > 1]
    spurious = bps[near.sum(axis=1) == 0]
    assert missing.size == 0, f"roots not found: {missing.tolist()}"
    assert twice.size == 0, f"roots found more than once: {twice.tolist()}"
    assert spurious.size == 0, f"spurious branch points: {spurious.tolist()}"
    assert len(bps) == len(exact)
    assert_allclose(bps, exact, rtol=0, atol=ATOL_BP)
    for s in diag.special:
        if s.kind == "BP":
            assert s.branch == 0 and s.phi0 == 0.0
            assert diag.branches[0].kinds[s.index] == "BP"


def test_labels_are_unique_and_ordered(diagram):
    _, diag = diagram
    labels = [s.label for s in diag.special if s.kind == "BP"]
    assert labels == [f"BP{k}" for k in range(1, len(labels) + 1)]
    idx = [s.index for s in diag.special if s.kind == "BP"]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)


def test_n_unstable_counts_the_roots_below(exact, diagram):
    """Away from the roots (1e-6), the straight plate has one unstable mode per root below."""
    _, diag = diagram
    b = diag.branches[0]
    v = np.asarray(b.values)
    nu = np.asarray(b.n_unstable)
    away = np.min(np.abs(v[:, None] - exact[None, :]), axis=1) > 1e-6
    expected = crossing_count(v, exact)
    wrong = np.flatnonzero(away & (nu != expected))
    assert wrong.size == 0, [(v[i], int(nu[i]), int(expected[i])) for i in wrong]
    assert nu[-1] == len(exact)


def test_points_are_solutions(diagram):
    _, diag = diagram
    assert_finite(diag, eigen=True)
    assert assert_points_solve(diag) == len(diag.branches[0])
