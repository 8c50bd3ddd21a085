"""The random benchmark's truth (benchmarks/_shooting.py) against MODEL.md's exact
linear theory: near a branch point of the straight plate the bent solutions have a
small amplitude, and the parameter at ``Phi(0) = h`` tends to the onset root as
``h -> 0`` (linearly: ``G`` has a ``p|p|`` term, critical exponent 1). Two amplitudes,
``h`` and ``2 h``, extrapolated linearly, leave ``O(h**2)``. The expected numbers are
MODEL.md's, not computed by the code under test."""

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _shooting as sh  # noqa: E402

H = 1e-7
#: MODEL.md quotes its branch points to 12 decimals
TOL = 1e-11


def extrapolated(T0, S0, theta_e, q):
    v1 = sh.solve_param(T0, S0, theta_e, 0.0, H, q)[0]
    v2 = sh.solve_param(T0, S0, theta_e, 0.0, 2 * H, q)[0]
    return 2 * v1 - v2


@pytest.mark.parametrize("S0c", [0.515612146471, 3.119174977939, 6.095710550514])
def test_buckling_branch_points(S0c):
    # T0 = 0.25, theta_e = 2 pi/3 (MODEL.md): first, second and fourth mode
    assert abs(extrapolated(0.25, S0c, 2 * math.pi / 3, "S0") - S0c) < TOL


@pytest.mark.parametrize("S0, theta_e, T0c", [(3.0, math.pi / 2, 0.3645055664736),
                                               (10.0, math.pi / 4, 2.891616200409)])
def test_bending_onset(S0, theta_e, T0c):
    # the continued parameter T0 enters only the meniscus condition; S0 = 3 at
    # pi/2 (c = 0 for every S0 there) and S0 = 10 at pi/4 (c = 14.1: a fast decay)
    assert abs(extrapolated(T0c, S0, theta_e, "T0") - T0c) < TOL


def test_pure_buckling_zero_of_ai_prime():
    # T0 = 0: 2 S0 cos(theta_e) = a'_1 = -1.0187929716...
    th = 2.0
    S0c = -1.0187929716 / (2 * math.cos(th))
    assert abs(extrapolated(0.0, S0c, th, "S0") - S0c) < 1e-10 * S0c


def test_two_solves_agree_and_mirror_symmetry():
    # a bent state at T0 = 0.25, theta_e = 2 pi/3: the parameter found at a fixed
    # Phi(0) gives back that Phi(0) when Phi(0) is solved for at that parameter, and
    # (Phi, dtheta) -> (-Phi, -dtheta) maps it to a solution (MODEL.md's symmetry)
    p, dth = 0.3, 0.1
    S0, a, _ = sh.solve_param(0.25, 2.0, 2 * math.pi / 3, dth, p, "S0")
    p2 = sh.solve_phi0(0.25, S0, 2 * math.pi / 3, dth, p * 1.02, "S0", a_guess=a)[0]
    assert abs(p2 - p) < 1e-12
    S0m = sh.solve_param(0.25, 2.0, 2 * math.pi / 3, -dth, -p, "S0")[0]
    assert abs(S0m - S0) < 1e-12 * S0
