"""Spectral elements on ``[0, L]``: a Lobatto grid of degree ``p`` on each of ``K`` subintervals.

One global polynomial needs a degree that grows like ``L**1.5`` where a
second-order equation ``u'' = a(S) u`` oscillates (``a < 0``) over a long
stretch, and every dense solve then costs ``N**3``. Elements of a length set by
the local wavelength ``|a|**-0.5`` keep the degree fixed and the number of
unknowns proportional to the number of wavelengths; the collocation matrix is
banded (each row touches one element, or two at an interface), so a sparse LU
costs ``O(n)``.

Layout of the unknowns: the nodal values at the ``n = K p + 1`` nodes, shared
at the interfaces (so the values are continuous by construction). The rows of
a second-order collocation, one per node, in node order:

* row ``0`` and row ``n - 1``: left to the caller (boundary conditions);
* a node inside element ``e``: the second derivative from element ``e``;
* an interface node: the jump of the first derivative,
  ``u'(from the left element) - u'(from the right element)``, which makes
  ``u'`` continuous too.

So row ``i`` of an element operator has the meaning row ``i`` of the global
``vstack((D[0], D2[1:N], D[N]))`` has, except at the ``K - 1`` interface rows,
where a pointwise term of the equation must not be added (:attr:`interior`
says where it goes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from .basis import BASES, LD, Basis, cached_basis, reference_ld


def wavelength_breaks(L, a, p, ratio=None, h_max=None, slope=1.0, max_elements=None):
    """Element break points on ``[0, L]`` from a local length scale.

    Parameters
    ----------
    L : float
        Length of the domain.
    a : callable(S) -> float
        Coefficient of ``u'' = a(S) u`` (for the plate ``S + c``, in its
        linearisation). The local scale is ``ell(S) = (|a(S)| + slope**(2/3))**-0.5``:
        the wavelength over ``2 pi`` where ``a < 0``, the e-folding length of the
        Airy decay where ``a > 0``, and the Airy length ``slope**(-1/3)`` at a
        turning point.
    p : int
        Degree on each element.
    ratio : float, optional
        Element length over ``ell``; default ``p / 2`` (about ``4 pi`` nodes per
        wavelength, well inside Chebyshev's resolution limit of ``pi``).
    h_max : float, optional
        Longest element; default ``L`` (no cap).
    slope : float
        ``|a'|`` near a turning point (1 for the plate's ``S + c``).
    max_elements : int, optional
        Give up (``ValueError``) as soon as the mesh would have more elements.

    Returns
    -------
    breaks : ndarray, shape (K+1,)
        Ascending, ``breaks[0] = 0`` and ``breaks[-1] = L`` exactly.
    """
    if not (np.isfinite(L) and L > 0):
        raise ValueError(f"L must be a positive finite number, got {L!r}")
    ratio = 0.5 * p if ratio is None else float(ratio)
    if not ratio > 0:
        raise ValueError(f"ratio must be positive, got {ratio!r}")
    h_max = float(L) if h_max is None else float(h_max)
    floor = float(slope) ** (2.0 / 3.0)
    out = [0.0]
    S = 0.0
    # an element is sized from the smallest scale found on it: sample its span
    # (the scale can only shrink by much over one element where |a| grows)
    while S < L:
        h = min(h_max, ratio / math.sqrt(abs(a(S)) + floor))
        for _ in range(4):
            probe = np.linspace(S, min(S + h, L), 5)
            worst = max(abs(a(s)) for s in probe)
            h_new = min(h_max, ratio / math.sqrt(worst + floor))
            if h_new >= 0.999 * h:
                break
            h = h_new
        S = S + h
        if S >= L - 1e-9 * L or L - S < 0.25 * h:
            # no sliver at the end: the last element takes the remainder
            break
        out.append(S)
        if max_elements is not None and len(out) > max_elements:
            raise ValueError(f"no affordable discretisation: more than {max_elements} elements of degree {p} "
                             f"(the local scale on [0, {L:g}] is too short)")
    out.append(float(L))
    return np.asarray(out)


@dataclass(frozen=True)
class ElementBasis:
    """Lobatto grids of degree ``p`` on the elements ``[breaks[e], breaks[e+1]]``.

    Parameters
    ----------
    kind : {"chebyshev", "legendre"}
    p : int
        Degree on every element (``p >= 8``).
    breaks : array_like, shape (K+1,)
        Element end points, strictly increasing, from 0.

    Attributes
    ----------
    K : int
        Number of elements.
    N : int
        ``K p``: the last node index (so there are ``N + 1`` nodes, as for
        :class:`~elastobif.core.basis.Basis`).
    L : float
    S : ndarray, shape (N+1,)
        Nodes, ascending; the interfaces are shared nodes.
    w : ndarray, shape (N+1,)
        Quadrature weights on ``[0, L]`` (the elements' Lobatto weights, summed
        at the interfaces).
    interior : ndarray of bool, shape (N+1,)
        Nodes inside an element (where the equation is collocated); False at
        the two ends and at the interfaces.
    D2 : scipy.sparse.csr_matrix, shape (N+1, N+1)
        Rows of the collocation (see the module notes): the second derivative
        at interior nodes, the jump of the first derivative at interfaces, and
        zero rows ``0`` and ``N``.
    D_first, D_last : ndarray, shape (N+1,)
        The first derivative at ``S = 0`` and at ``S = L`` as dense rows (only
        the first and the last ``p + 1`` entries are nonzero).
    D : scipy.sparse.csr_matrix, shape (N+1, N+1)
        Nodal first derivative, each element's own inside it and the mean of the
        two one-sided ones at an interface (they agree on a collocated solution,
        whose ``u'`` is continuous there).
    D2_exact, D_first_exact, D_last_exact
        :attr:`D2`, :attr:`D_first` and :attr:`D_last` in extended precision
        (``numpy.longdouble``), of which those are the roundings: for
        :meth:`operator` with ``exact=True``.
    """

    kind: str
    p: int
    breaks: tuple
    K: int = field(init=False)
    N: int = field(init=False)
    L: float = field(init=False)
    S: np.ndarray = field(init=False, repr=False, compare=False)
    w: np.ndarray = field(init=False, repr=False, compare=False)
    interior: np.ndarray = field(init=False, repr=False, compare=False)
    D2: sp.csr_matrix = field(init=False, repr=False, compare=False)
    D_first: np.ndarray = field(init=False, repr=False, compare=False)
    D_last: np.ndarray = field(init=False, repr=False, compare=False)
    D: sp.csr_matrix = field(init=False, repr=False, compare=False)
    D2_exact: sp.csr_matrix = field(init=False, repr=False, compare=False)
    D_first_exact: np.ndarray = field(init=False, repr=False, compare=False)
    D_last_exact: np.ndarray = field(init=False, repr=False, compare=False)
    _ref: Basis = field(init=False, repr=False, compare=False)
    _h: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in BASES:
            raise ValueError(f"basis must be one of {BASES}, got {self.kind!r}")
        if int(self.p) != self.p or self.p < 8:
            raise ValueError(f"p must be an integer >= 8, got {self.p!r}")
        b = np.asarray(self.breaks, dtype=float)
        if b.ndim != 1 or b.size < 2 or b[0] != 0.0 or not np.all(np.isfinite(b)) or np.any(np.diff(b) <= 0):
            raise ValueError("breaks must be strictly increasing and finite, from 0, with at least two entries")
        set_ = object.__setattr__
        set_(self, "breaks", tuple(float(v) for v in b))
        p, K = int(self.p), b.size - 1
        # reference element on [0, 2]: S_ref = x + 1
        ref = Basis(self.kind, p, 2.0)
        h = np.diff(b)
        n = K * p + 1
        S = np.empty(n)
        w = np.zeros(n)
        for e in range(K):
            S[e * p:e * p + p + 1] = b[e] + 0.5 * h[e] * ref.S
            w[e * p:e * p + p + 1] += 0.5 * h[e] * ref.w
        S[0], S[-1] = 0.0, b[-1]
        S[p:n - 1:p] = b[1:-1]      # interfaces exactly at the breaks
        interior = np.ones(n, dtype=bool)
        interior[::p] = False
        # the collocation rows in extended precision (the residual is evaluated in it, see
        # operator), from the reference element's matrices in that precision
        rD, rD2 = reference_ld(self.kind, p)
        hl = np.diff(b.astype(LD))
        rows, cols, vals = [], [], []
        loc = np.arange(p + 1)
        for e in range(K):
            scale = 2 / hl[e]
            D2e = scale * scale * rD2[1:p]       # interior rows of element e
            r = e * p + 1 + np.repeat(np.arange(p - 1), p + 1)
            c = e * p + np.tile(loc, p - 1)
            rows.append(r), cols.append(c), vals.append(D2e.ravel())
            if e > 0:       # interface at node e p: u'(left element) - u'(right element)
                i = e * p
                sl = 2 / hl[e - 1]
                rows.append(np.full(2 * (p + 1), i))
                cols.append(np.concatenate(((e - 1) * p + loc, e * p + loc)))
                vals.append(np.concatenate((sl * rD[p], -scale * rD[0])))
        D2x = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
        D2 = D2x.astype(float)
        # first derivative: element e's rows 0..p; an interface row gets half of each side
        r1, c1, v1 = [], [], []
        for e in range(K):
            De = (2.0 / h[e]) * ref.D
            wt = np.ones(p + 1)
            wt[0] = 0.5 if e > 0 else 1.0
            wt[p] = 0.5 if e < K - 1 else 1.0
            r1.append(e * p + np.repeat(loc, p + 1))
            c1.append(e * p + np.tile(loc, p + 1))
            v1.append((wt[:, None] * De).ravel())
        D1 = sp.csr_matrix((np.concatenate(v1), (np.concatenate(r1), np.concatenate(c1))), shape=(n, n))
        D_first_x = np.zeros(n, dtype=LD)
        D_first_x[:p + 1] = (2 / hl[0]) * rD[0]
        D_last_x = np.zeros(n, dtype=LD)
        D_last_x[n - p - 1:] = (2 / hl[-1]) * rD[p]
        D_first, D_last = D_first_x.astype(float), D_last_x.astype(float)
        set_(self, "K", K)
        set_(self, "N", n - 1)
        set_(self, "L", float(b[-1]))
        set_(self, "S", S)
        set_(self, "w", w)
        set_(self, "interior", interior)
        set_(self, "D2", D2)
        set_(self, "D_first", D_first)
        set_(self, "D_last", D_last)
        set_(self, "D", D1)
        set_(self, "D2_exact", D2x)
        set_(self, "D_first_exact", D_first_x)
        set_(self, "D_last_exact", D_last_x)
        set_(self, "_ref", ref)
        set_(self, "_h", h)

    @classmethod
    def for_coefficient(cls, kind, p, L, a, ratio=None, h_max=None, slope=1.0):
        """Elements sized by :func:`wavelength_breaks` for ``u'' = a(S) u``."""
        return cls(kind, p, tuple(wavelength_breaks(L, a, p, ratio, h_max, slope)))

    def operator(self, first, last, exact=False):
        """The square collocation matrix with ``first`` as row 0 and ``last`` as row ``N``.

        Parameters
        ----------
        first, last : ndarray, shape (N+1,)
            Boundary rows (for example :attr:`D_first`, or a unit vector for a
            Dirichlet condition).
        exact : bool
            In extended precision (``numpy.longdouble``, from :attr:`D2_exact`; give
            ``first`` and ``last`` in it too, such as :attr:`D_first_exact`). A
            :class:`~elastobif.core.bvp.CompiledBVP` given such a matrix evaluates its
            residual in that precision and factorises its rounding: the rounding
            floor of a long mesh is then that of the extended precision, not of
            double (measured on the Airy problem ``u'' = (S + c) u``, ``c = -150``,
            27 313 unknowns: 3.4e-10 in double, 8e-14 so; the double Jacobian only
            makes Newton converge linearly at a rate of its rounding).

        Returns
        -------
        scipy.sparse.csc_matrix, shape (N+1, N+1)
        """
        n = self.N + 1
        dtype = LD if exact else float
        first, last = np.asarray(first, dtype=dtype), np.asarray(last, dtype=dtype)
        if first.shape != (n,) or last.shape != (n,):
            raise ValueError(f"boundary rows must have shape ({n},)")
        B = sp.csr_matrix(np.vstack((first, last)))
        ends = sp.csr_matrix((B.data, B.indices, B.indptr), shape=(2, n))
        pick = sp.csr_matrix((np.ones(2, dtype=dtype), ([0, n - 1], [0, 1])), shape=(n, 2))
        return ((self.D2_exact if exact else self.D2) + pick @ ends).tocsc()

    def element_of(self, S_new):
        """Index of the element holding each point (an interface counts to the left)."""
        S_new = np.asarray(S_new, dtype=float)
        if np.any(S_new < -1e-12 * self.L) or np.any(S_new > self.L * (1 + 1e-12)):
            raise ValueError("interpolation points must lie in [0, L]")
        b = np.asarray(self.breaks)
        return np.clip(np.searchsorted(b, S_new, side="left") - 1, 0, self.K - 1)

    def element_values(self, values, e):
        """The ``p + 1`` nodal values of element ``e``."""
        p = self.p
        return np.asarray(values)[e * p:e * p + p + 1]

    def interpolate(self, values, S_new):
        """Evaluate the piecewise interpolant of nodal ``values`` (shape ``(N+1,)`` or
        ``(N+1, m)``) at ``S_new``."""
        S_new = np.atleast_1d(np.asarray(S_new, dtype=float))
        values = np.asarray(values)
        el = self.element_of(S_new)
        # every point at once, each from its element's p + 1 values: the reference
        # element's barycentric formula (as Basis.interpolate) on a gathered block
        # (a loop over the elements cost O(K) passes over the points: 100 s of random
        # set 42's 770 s, with 774 elements and 31 000 points a transfer)
        ref, p = self._ref, self.p
        x = np.clip(2.0 * (S_new - np.asarray(self.breaks)[el]) / self._h[el], 0.0, 2.0) - 1.0
        diff = x[:, None] - ref._x[None, :]
        exact = np.abs(diff) <= 1e-15
        diff[exact] = 1.0
        k = ref._lam[None, :] / diff
        V = values[(el * p)[:, None] + np.arange(p + 1)[None, :]]
        den = k.sum(axis=1)
        if values.ndim == 1:
            out = np.einsum("ij,ij->i", k, V) / den
        else:
            out = np.einsum("ij,ij...->i...", k, V) / den.reshape((-1,) + (1,) * (values.ndim - 1))
        rows, cols = np.nonzero(exact)
        out[rows] = V[rows, cols]
        return out

    def last_coefficients(self, values, k=3):
        """The last ``k`` coefficients of every element's interpolant, shape ``(k, K)``
        (``(k, K, m)`` for ``values`` of shape ``(N+1, m)``; as :meth:`Basis.last_coefficients`)."""
        p = self.p
        V = np.asarray(values, dtype=float)
        idx = np.arange(self.K)[None, :] * p + np.arange(p + 1)[:, None]
        return np.tensordot(self._ref._to_coef[-k:], V[idx], axes=(1, 0))

    def tails(self, values, k=3):
        """Per element: the largest of the last ``k`` coefficients of the local
        interpolant, relative to the largest coefficient over all elements.

        Returns
        -------
        ndarray, shape (K,)
        """
        p = self.p
        V = np.asarray(values, dtype=float)
        # all elements at once: (p+1) x K nodal values, one transform
        idx = np.arange(self.K)[None, :] * p + np.arange(p + 1)[:, None]
        a = np.abs(self._ref._to_coef @ V[idx])
        top = a.max()
        if top == 0:
            return np.zeros(self.K)
        return a[-k:].max(axis=0) / top

    def tail(self, values, k=3):
        """Largest of :meth:`tails` (a scalar error indicator)."""
        return float(self.tails(values, k).max())


@lru_cache(maxsize=32)
def cached_element_basis(kind, p, breaks):
    """A shared :class:`ElementBasis` per ``(kind, p, breaks)``."""
    return ElementBasis(kind, int(p), tuple(float(v) for v in breaks))


def basis_for(kind, N, L, breaks=()):
    """The basis a stored profile lives on: one polynomial of degree ``N`` on
    ``[0, L]``, or, with ``breaks``, elements of degree ``N / K`` (``K = len(breaks) - 1``)."""
    if not len(breaks):
        return cached_basis(kind, int(N), float(L))
    K = len(breaks) - 1
    if int(N) % K:
        raise ValueError(f"N = {N} is not a multiple of the {K} elements")
    return cached_element_basis(kind, int(N) // K, tuple(float(v) for v in breaks))
