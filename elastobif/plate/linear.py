"""Linear theory of the straight plate (docs/model.md): the exact onset.

The straight plate ``Phi = 0`` loses stability where

    F(T0, S0, theta_e) = 2 T0 sin(theta_e) cos(pi/4 - theta_e/2) + Ai'(c)/Ai(c) = 0,
    c = 2 S0 cos(theta_e).

These functions are the oracles of the test-suite and the exact onset curves of
the figures. They use scipy's Airy functions and nothing of the BVP solver.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, special

#: first zeros of Ai' (DLMF 9.9.2 values, for reference in tests and docs)
AIRY_PRIME_ZEROS = special.ai_zeros(20)[1]


def bending_factor(theta_e):
    """``2 sin(theta_e) cos(pi/4 - theta_e/2)``, the linear meniscus torque per unit ``T0``."""
    return 2.0 * np.sin(theta_e) * np.cos(np.pi / 4 - np.asarray(theta_e) / 2)


def airy_log_derivative(x):
    """``Ai'(x) / Ai(x)``; infinite at the zeros of Ai. Exponentially scaled
    Airy functions for ``x > 0`` (the scale cancels), so large ``x`` does not underflow."""
    x = np.asarray(x, dtype=float)
    ai, aip, _, _ = special.airy(np.minimum(x, 0.0))
    eai, eaip, _, _ = special.airye(np.maximum(x, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > 0, eaip / eai, aip / ai)


def onset_function(T0, S0, theta_e):
    """Left-hand side of the onset equation, written without the poles of Ai'/Ai.

    Returns ``2 T0 sin cos(.) Ai(c) + Ai'(c)`` (times ``exp(2/3 c**1.5)`` for
    ``c > 0``): the same roots and signs, smooth everywhere.
    """
    c = np.asarray(2.0 * S0 * np.cos(theta_e), dtype=float)
    # exponentially scaled for c > 0: same sign, same roots, no underflow
    ai, aip, _, _ = special.airy(np.minimum(c, 0.0))
    eai, eaip, _, _ = special.airye(np.maximum(c, 0.0))
    ai, aip = np.where(c > 0, eai, ai), np.where(c > 0, eaip, aip)
    return bending_factor(theta_e) * T0 * ai + aip


def onset_T0(S0, theta_e):
    """Critical ``T0`` at given ``S0, theta_e`` (only one root in ``T0``; may be negative)."""
    c = 2.0 * np.asarray(S0, dtype=float) * np.cos(theta_e)
    return -airy_log_derivative(c) / bending_factor(theta_e)


def onset_S0(T0, theta_e, S0_max, S0_min=0.0, n_grid=None):
    """Every root in ``S0`` in ``[S0_min, S0_max]`` of the onset equation, ascending.

    The roots are bracketed on a grid finer than the local half-wavelength of Ai
    and polished with Brent's method to machine precision.
    """
    if n_grid is None:
        c_extent = 2.0 * abs(math.cos(theta_e)) * max(abs(S0_max), abs(S0_min))
        n_grid = int(200 + 40 * c_extent ** 1.5)
    grid = np.linspace(S0_min, S0_max, n_grid)
    f = onset_function(T0, grid, theta_e)
    roots = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], f[:-1], f[1:]):
        if fa == 0.0:
            roots.append(a)
        elif fa * fb < 0:
            roots.append(optimize.brentq(lambda s: onset_function(T0, s, theta_e), a, b, xtol=1e-15, rtol=1e-15))
    if f[-1] == 0.0:
        roots.append(grid[-1])
    return np.array(roots)


def onset_roots(param, fixed, lo, hi):
    """Exact branch points of the straight plate in ``param`` over ``[lo, hi]``.

    Parameters
    ----------
    param : {"T0", "S0", "theta_e"}
    fixed : dict
        The other two of ``T0, S0, theta_e``.
    """
    T0, S0, th = fixed.get("T0"), fixed.get("S0"), fixed.get("theta_e")
    if param == "T0":
        t = float(onset_T0(S0, th))
        return np.array([t]) if lo <= t <= hi else np.array([])
    if param == "S0":
        return onset_S0(T0, th, hi, lo)
    if param == "theta_e":
        grid = np.linspace(lo, hi, 4000)
        g = lambda t: onset_function(T0, S0, t)
        f = g(grid)
        out = [optimize.brentq(g, a, b, xtol=1e-15, rtol=1e-15)
               for a, b, fa, fb in zip(grid[:-1], grid[1:], f[:-1], f[1:]) if fa * fb < 0]
        return np.array(out)
    raise ValueError(f"no exact onset in {param!r}")
