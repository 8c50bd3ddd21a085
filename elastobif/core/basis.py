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
    """Differentiation matrix from barycentric weights ``lam`` (negative-sum trick), in the
    precision of ``x``."""
    dx = x[:, None] - x[None, :]
    np.fill_diagonal(dx, 1.0)
    D = (lam[None, :] / lam[:, None]) / dx
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def _second_D(x, D):
    """The second-derivative matrix ``D @ D`` from ``D`` in O(N**2) (the recursion of
    Welfert 1997: ``D2_ij = 2 D_ij (D_ii - 1 / (x_i - x_j))`` off the diagonal, and the
    negative sum on it), in the precision of ``x``; a product in long double would cost a
    second at N = 400."""
    dx = x[:, None] - x[None, :]
    np.fill_diagonal(dx, 1.0)
    D2 = 2.0 * D * (D.diagonal()[:, None] - 1.0 / dx)
    np.fill_diagonal(D2, 0.0)
    np.fill_diagonal(D2, -D2.sum(axis=1))
    return D2


#: the extended precision of the reference matrices (80-bit x87 on x86-64 Linux: 11
#: more bits than double; where ``longdouble`` is double, as on some platforms, the
#: construction is simply done in double)
LD = np.longdouble
#: ``LD`` is finer than double (not so where it is double): what a residual evaluated
#: in it gains (``bvp.CompiledBVP``) and the rounding model of the bounds assumes
EXTENDED = bool(np.finfo(LD).eps < np.finfo(float).eps)


def _legendre_ld(N, x):
    """``P_N`` and its first two derivatives at ``x`` (interior points), in ``x``'s precision."""
    p0, p1 = np.ones_like(x), x.copy()
    for k in range(1, N):
        p0, p1 = p1, ((2 * k + 1) * x * p1 - k * p0) / (k + 1)
    d1 = N * (p0 - x * p1) / (1 - x * x)
    d2 = (2 * x * d1 - N * (N + 1) * p1) / (1 - x * x)
    return p1, d1, d2


def _reference_ld(kind, N, x0=None):
    """Lobatto nodes on ``[-1, 1]``, barycentric weights and ``D``, ``D2`` there, in
    extended precision (:data:`LD`).

    Rounded to double, the matrices are correct to about an ulp of each entry; ``D @ D``
    formed in double is off by up to 180 ulps at degree 16, and on a long element mesh
    those errors, not the solve, set the solution's rounding floor (measured on the Airy
    problem: 3.4e-10 against 7.9e-12 with correctly rounded entries, ``c = -150``, 27 313
    unknowns). ``x0``: the Legendre nodes in double, where already at hand."""
    j = np.arange(N + 1)
    if kind == "chebyshev":
        pi = np.arccos(LD(-1))
        x = -np.cos(pi * j.astype(LD) / N)
        lam = np.where(j % 2 == 0, LD(1), LD(-1))
        lam[0] /= 2
        lam[-1] /= 2
    else:
        x = (_legendre_lobatto(N)[0] if x0 is None else x0).astype(LD)
        inner = x[1:-1]
        for _ in range(3):      # Newton on P_N' from the double roots
            _, d1, d2 = _legendre_ld(N, inner)
            inner = inner - d1 / d2
        x[1:-1] = inner
        # barycentric weights of Lobatto points: 1 / P_N(x_j) (P_N(-1) = (-1)**N, P_N(1) = 1)
        PN = np.concatenate(([LD((-1) ** N)], _legendre_ld(N, inner)[0], [LD(1)]))
        lam = 1 / PN
    x = (x - x[::-1]) / 2           # exact symmetry of the nodes
    D = _barycentric_D(x, lam)
    return x, lam, D, _second_D(x, D)


@lru_cache(maxsize=16)
def reference_ld(kind, N):
    """``D`` and ``D2`` of degree ``N`` on ``[0, 2]`` in extended precision (read only):
    the reference element of :class:`~elastobif.core.elements.ElementBasis`, whose
    residual is evaluated in that precision."""
    _, _, D, D2 = _reference_ld(kind, int(N))
    D.flags.writeable = D2.flags.writeable = False
    return D, D2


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
            x0, w = None, _clenshaw_curtis(N)
        else:
            x0, w, _ = _legendre_lobatto(N)
        # nodes and matrices in extended precision, then rounded once (see _reference_ld)
        x_ld, lam_ld, D_ld, D2_ld = _reference_ld(self.kind, N, x0)
        scale = LD(2) / LD(self.L)
        x, lam = x_ld.astype(float), lam_ld.astype(float)
        set_ = object.__setattr__
        set_(self, "_x", x)
        set_(self, "_lam", lam)
        set_(self, "S", 0.5 * self.L * (x + 1.0))
        set_(self, "w", 0.5 * self.L * w)
        set_(self, "D", (scale * D_ld).astype(float))
        set_(self, "D2", (scale * scale * D2_ld).astype(float))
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
