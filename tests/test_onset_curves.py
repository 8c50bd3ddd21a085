"""Onset curves: the branch point continued in a second parameter lies on the exact
Airy onset; the exact formula's limits (docs/model.md) hold."""

import math

import numpy as np
import pytest

import elastobif as eb
from elastobif.onset import trace_onset
from elastobif.plate.linear import AIRY_PRIME_ZEROS, bending_factor, onset_T0
from elastobif.scenes import threshold_laws, threshold_roots


@pytest.mark.parametrize("theta", [math.pi / 6, math.pi / 4, math.pi / 3, math.pi / 2])
def test_bending_onset_curve_on_exact(theta):
    curve = trace_onset(eb.Plate(T0=0.0, S0=10.0, theta_e=theta), "T0", "S0", 0.0, search_stop=10.0)
    S = np.array(curve.along_values)
    T = np.array(curve.values)
    assert S.min() == 0.0 and S.max() == 10.0
    assert len(curve) >= 10
    np.testing.assert_allclose(T, onset_T0(S, theta), rtol=0, atol=1e-8)


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_buckling_onset_modes_on_exact(mode):
    th = 2 * math.pi / 3
    curve = trace_onset(eb.Plate(T0=0.25, S0=0.0, theta_e=th), "T0", "S0", (0.0, 10.0), search_param="S0",
                        search_stop=8.0, mode=mode, param_range=(0.0, 3.0))
    S = np.array(curve.along_values)
    T = np.array(curve.values)
    assert len(curve) >= 10
    np.testing.assert_allclose(T, onset_T0(S, th), rtol=0, atol=1e-8)
    # the curve ends on pure buckling, T0 = 0 at 2 S0 cos(theta) = a'_n (docs/model.md)
    end = np.argmin(T)
    assert T[end] == 0.0
    assert abs(S[end] - AIRY_PRIME_ZEROS[mode - 1] / (2 * math.cos(th))) < 1e-8


def test_T0c_flat_at_right_angle():
    S = np.linspace(0, 10, 101)
    np.testing.assert_allclose(onset_T0(S, math.pi / 2), 0.364505566474, rtol=0, atol=1e-10)
    curve = trace_onset(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 2), "T0", "S0", 0.0, search_stop=1.0)
    T = np.array(curve.values)
    assert np.ptp(T) < 1e-10
    np.testing.assert_allclose(T, 0.364505566474, rtol=0, atol=1e-10)


def _trend_to_one(ratios):
    dev = np.abs(np.asarray(ratios) - 1.0)
    assert np.all(np.diff(dev) < 0), dev
    return dev


@pytest.mark.parametrize("theta", [math.pi / 6, math.pi / 4, math.pi / 3])
def test_large_S0_asymptote(theta):
    S = np.array([10.0, 100.0, 1000.0])
    ratio = onset_T0(S, theta) / (np.sqrt(2 * S * math.cos(theta)) / bending_factor(theta))
    dev = _trend_to_one(ratio)
    assert dev[-1] < 0.01


def test_threshold_law_small_angle():
    r = 250.0
    th = np.array([0.1, 0.03, 0.01])
    exact = [max(threshold_roots(t, r, x_lo=0.01, x_hi=4.0, n=6000)) for t in th]
    small, _, _ = threshold_laws(th, r)
    _trend_to_one(np.array(exact) / small)


def test_threshold_law_near_pi():
    r = 250.0
    th = math.pi - np.array([0.1, 0.03, 0.01])
    exact = [max(threshold_roots(t, r)) for t in th]
    _, near_pi, _ = threshold_laws(th, r)
    _trend_to_one(np.array(exact) / near_pi)


@pytest.mark.parametrize("n", [1, 2])
def test_threshold_law_buckling_modes(n):
    """Mode n at T0 << 1: H/Hc large, which the law reaches as r grows."""
    th = 2 * math.pi / 3
    ratios = []
    for r in (1e3, 1e6, 1e9):
        roots = sorted(threshold_roots(th, r, x_lo=0.3, x_hi=30.0, n=8000), reverse=True)
        _, _, buck = threshold_laws(np.array([th]), r, n)
        ratios.append(roots[n - 1] / buck[0])
    _trend_to_one(ratios)


def test_numeric_threshold_curve_on_exact():
    """Branch point in H/Hc continued in theta_e at fixed r (thickness coordinates)."""
    r = 250.0
    curve = trace_onset(eb.Plate.from_ratio(2.5, r, 1.0), "H_over_Hc", "theta_e", (0.6, 1.4), search_stop=0.5,
                        param_range=(0.05, 10.0))
    assert len(curve) >= 5
    for x, th in zip(curve.values, curve.along_values):
        exact = max(threshold_roots(th, r))
        assert abs(x - exact) < 1e-8


def test_an_onset_curve_prints_nothing(capfd):
    """The curve's augmented system has no differential unknown: nothing to count, and
    LAPACK is not asked (a 0 x 0 dgeev printed "On entry to DGEEV parameter number 5
    had an illegal value" 47 times on this curve, to file descriptor 1, past Python's
    logging and into the command line's output)."""
    trace_onset(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4), "T0", "S0", 0.0, search_stop=10.0)
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")
