"""Contact angles at the edges of (0, pi) and on both sides of pi/2.

Where the exact onset ``onset_T0(S0, theta_e)`` is positive, tracing T0 from 0
past it finds exactly one branch point there (relative error 1e-9), with the
straight plate stable below and once unstable above. Where it is <= 0 (large
S0 near pi: the straight plate is already buckled at T0 = 0), no branch point
may be reported for T0 >= 0 and the straight plate is unstable from the start,
with the same number of unstable modes all the way (the onset equation, linear
in T0, has no root there).
"""

import math

import numpy as np
import pytest

import elastobif as eb
from elastobif.plate.linear import onset_T0

from _stress import assert_finite, assert_points_solve

THETAS = [0.02, math.pi / 2 - 1e-6, math.pi / 2, math.pi / 2 + 1e-6, math.pi - 0.02]
S0S = [0.0, 1.0, 5.0]
CASES = [(th, S0) for th in THETAS for S0 in S0S]


def _id(case):
    th, S0 = case
    return f"th={th!r}-S0={S0:g}"


@pytest.mark.parametrize("theta_e, S0", CASES, ids=[_id(c) for c in CASES])
def test_onset_at_extreme_angles(theta_e, S0):
    exact = float(onset_T0(S0, theta_e))
    assert math.isfinite(exact)
    stop = 1.5 * exact if exact > 0 else 2.0
    diag = eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=theta_e), param="T0", stop=stop,
                    switch=False, eigen=True)
    b = diag.branches[0]
    assert b.end_reason == "stop", b.end_reason
    assert b.values[0] == 0.0 and b.values[-1] == stop
    v, nu = np.asarray(b.values), np.asarray(b.n_unstable)
    bps = [s for s in diag.special if s.kind == "BP"]
    if exact > 0:
        assert len(bps) == 1, f"exact onset {exact!r}, found {[s.value for s in bps]}"
        rel = abs(bps[0].value - exact) / exact
        assert rel < 1e-9, f"BP at {bps[0].value!r}, exact {exact!r}: relative error {rel:.2e}"
        assert bps[0].phi0 == 0.0
        below, above = v < exact * (1 - 1e-6), v > exact * (1 + 1e-6)
        assert np.all(nu[below] == 0), nu[below]
        assert np.all(nu[above] == 1), nu[above]
    else:
        assert not bps, f"onset_T0 = {exact!r} <= 0, yet BPs at {[s.value for s in bps]}"
        assert nu[0] >= 1, "the straight plate is unstable at T0 = 0 beyond onset"
        assert np.all(nu == nu[0]), f"no eigenvalue can cross zero for T0 > onset: {nu}"
    assert_finite(diag, eigen=True)
    assert_points_solve(diag)


def test_grid_covers_both_signs_of_the_onset():
    signs = [onset_T0(S0, th) > 0 for th, S0 in CASES]
    assert any(signs) and not all(signs)
