"""Gauss-Lobatto collocation bases on an interval ``[0, L]``.

Two bases are offered, both with nodes that include the end points:

* ``"chebyshev"``: Chebyshev-Gauss-Lobatto points ``x_j = -cos(pi j / N)``;
* ``"legendre"``: Legendre-Gauss-Lobatto points, the roots of ``P_N'`` and
  the two end points.

Everything here is plain NumPy: CasADi only ever sees ``D @ phi``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as npcheb
from numpy.polynomial import legendre as npleg

BASES = ("chebyshev", "legendre")


def _legendre_lobatto(N):
    """Nodes on [-1, 1] (ascending) and the Lobatto weights for degree N."""
    cN = np.zeros(N + 1)
    cN[N] = 1.0
    interior = np.sort(npleg.legroots(npleg.legder(cN)).real)
    # One Newton polish of the interior roots of P_N' (legroots is a
    # companion-matrix eigen-solve, good to a few ulps times N).
    d1, d2 = npleg.legder(cN), npleg.legder(cN, 2)
    interior = interior - npleg.legval(interior, d1) / npleg.legval(interior, d2)
    x = np.concatenate(([-1.0], interior, [1.0]))
    PN = npleg.legval(x, cN)
    w = 2.0 / (N * (N + 1) * PN**2)
    return x, w, PN


def _barycentric_D(x, lam):
    """Differentiation matrix from barycentric weights ``lam`` (negative-sum trick)."""
    dx = x[:, None] - x[None, :]
    np.fill_diagonal(dx, 1.0)
    D = (lam[None, :] / lam[:, None]) / dx
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


@dataclass(frozen=True)
class Basis:
    """Collocation nodes, quadrature weights and differentiation matrices on ``[0, L]``.

    Parameters
    ----------
    kind : {"chebyshev", "legendre"}
    N : int
        Polynomial degree; there are ``N + 1`` nodes, ``S[0] = 0`` and ``S[N] = L``.
    L : float
        Length of the domain.

    Attributes
    ----------
    S : ndarray, shape (N+1,)
        Nodes, ascending.
    w : ndarray, shape (N+1,)
        Quadrature weights on ``[0, L]`` (exact for degree ``N`` polynomials at least).
    D, D2 : ndarray, shape (N+1, N+1)
        First and second derivative matrices.
    """

    kind: str
    N: int
    L: float
    S: np.ndarray = field(init=False, repr=False, compare=False)
    w: np.ndarray = field(init=False, repr=False, compare=False)
    D: np.ndarray = field(init=False, repr=False, compare=False)
    D2: np.ndarray = field(init=False, repr=False, compare=False)
    _x: np.ndarray = field(init=False, repr=False, compare=False)
    _lam: np.ndarray = field(init=False, repr=False, compare=False)
    _to_coef: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in BASES:
            raise ValueError(f"basis must be one of {BASES}, got {self.kind!r}")
        if int(self.N) != self.N or self.N < 8:
            raise ValueError(f"N must be an integer >= 8, got {self.N!r}")
        if not (np.isfinite(self.L) and self.L > 0):
            raise ValueError(f"L must be a positive finite number, got {self.L!r}")
        N = int(self.N)
        if self.kind == "chebyshev":
            j = np.arange(N + 1)
            x = -np.cos(np.pi * j / N)
            # exact symmetry of the nodes
            x = 0.5 * (x - x[::-1])
            lam = (-1.0) ** j
            lam[0] *= 0.5
            lam[-1] *= 0.5
            w = _clenshaw_curtis(N)
        else:
            x, w, PN = _legendre_lobatto(N)
            lam = 1.0 / PN  # barycentric weights of Lobatto points are ~ 1/P_N(x_j)
            # sign/scale do not matter for D: D_ij = lam_j/lam_i /(x_i-x_j)
        D = _barycentric_D(x, lam)
        scale = 2.0 / self.L
        set_ = object.__setattr__
        set_(self, "_x", x)
        set_(self, "_lam", lam)
        set_(self, "S", 0.5 * self.L * (x + 1.0))
        set_(self, "w", 0.5 * self.L * w)
        set_(self, "D", scale * D)
        set_(self, "D2", (scale * D) @ (scale * D))
        V = (npcheb.chebvander if self.kind == "chebyshev" else npleg.legvander)(x, N)
        set_(self, "_to_coef", np.linalg.inv(V))

    def interpolate(self, values, S_new):
        """Evaluate the interpolating polynomial of nodal ``values`` at ``S_new``.

        Barycentric formula of the second kind; exact at the nodes. Points outside
        ``[0, L]`` are not allowed (a polynomial extrapolated is no tail).
        """
        S_new = np.asarray(S_new, dtype=float)
        x_new = 2.0 * S_new / self.L - 1.0
        if np.any(x_new < -1 - 1e-12) or np.any(x_new > 1 + 1e-12):
            raise ValueError("interpolation points must lie in [0, L]")
        diff = x_new[:, None] - self._x[None, :]
        exact = np.isclose(diff, 0.0, atol=1e-15, rtol=0)
        diff[exact] = 1.0
        k = self._lam[None, :] / diff
        values = np.asarray(values)
        den = k.sum(axis=1)
        out = (k @ values) / (den if values.ndim == 1 else den[:, None])
        rows, cols = np.nonzero(exact)
        out[rows] = np.asarray(values)[cols]
        return out

    def coefficients(self, values):
        """Chebyshev (or Legendre) coefficients of the nodal interpolant.

        Used to estimate the discretisation error: the size of the last few
        coefficients against the largest.
        """
        return self._to_coef @ np.asarray(values, dtype=float)

    def last_coefficients(self, values, k=3):
        """The last ``k`` coefficients only (``k`` rows of the transform)."""
        return self._to_coef[-k:] @ np.asarray(values, dtype=float)

    def tail(self, values, k=3):
        """Largest of the last ``k`` coefficients, relative to the largest coefficient."""
        a = np.abs(self.coefficients(values))
        top = a.max()
        return float(a[-k:].max() / top) if top > 0 else 0.0


@lru_cache(maxsize=64)
def cached_basis(kind, N, L):
    """A shared :class:`Basis` per ``(kind, N, L)`` (its matrices are read only)."""
    return Basis(kind, int(N), float(L))


def _clenshaw_curtis(N):
    """Clenshaw-Curtis weights on [-1, 1] for the N+1 Chebyshev-Lobatto points."""
    theta = np.pi * np.arange(N + 1) / N
    w = np.zeros(N + 1)
    v = np.ones(N - 1)
    if N % 2 == 0:
        w[0] = w[N] = 1.0 / (N**2 - 1)
        for k in range(1, N // 2):
            v -= 2.0 * np.cos(2 * k * theta[1:-1]) / (4 * k**2 - 1)
        v -= np.cos(N * theta[1:-1]) / (N**2 - 1)
    else:
        w[0] = w[N] = 1.0 / N**2
        for k in range(1, (N - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * theta[1:-1]) / (4 * k**2 - 1)
    w[1:-1] = 2.0 * v / N
    return w[::-1].copy()
