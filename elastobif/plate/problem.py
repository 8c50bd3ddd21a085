"""The plate BVP discretised on a basis and compiled: one per (basis, N, L).

Two discretisations: one global polynomial (:class:`PlateDiscretisation`, dense
Jacobian) and spectral elements (:class:`PlateElements`, sparse Jacobian, the
continuation on SuperLU), for long oscillatory stretches where the global degree
would grow like ``L**1.5``. :func:`choose_discretisation` picks the cheaper.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..core.basis import EXTENDED, LD, Basis, reference_ld
from ..core.bvp import BVPSystem, CompiledBVP
from ..core.elements import ElementBasis, wavelength_breaks
from .model import (COORDS, KAPPA_TAIL, X_TAIL_MIN, airy_ratio_large, c_coefficient, plate_residual, to_plate,
                    torque_G, torque_slope)


def _domain(x):
    if not abs(x[0]) < math.pi / 2:
        return "|Phi(0)| reached pi/2 (the plate lies on the bath)"
    return None


def _resolved(basis, tol, coords, short="coefficient tail {t:.1e} > tol (N too small)"):
    """Accept a solution only while the tail condition and the polynomial resolve it.

    * ``L + c >= X_TAIL_MIN``: the Airy series of the far-end condition is valid;
    * ``|Phi(L)| <= tol**(1/3)``: the tail is linear to ``tol`` (sin Phi - Phi ~ Phi**3);
    * the last three Chebyshev/Legendre coefficients below ``tol`` (absolute: the
      stored error estimate).
    """
    cut = tol ** (1.0 / 3.0)

    def resolved(x, p):
        _, S0, th, dth = to_plate(p, coords)
        c = c_coefficient(float(S0), float(th), float(dth), float(x[0]), lib=math)
        if basis.L + c < X_TAIL_MIN:
            return f"L + c = {basis.L + c:.3g} < {X_TAIL_MIN:g} (domain too short for c = {c:.4g})"
        if abs(x[-1]) > cut:
            return f"|Phi(L)| = {abs(x[-1]):.2e} > tol**(1/3) (domain too short)"
        # the same estimate as the stored one (elastobif.trace): a point accepted
        # here is never stored with an estimate above tol
        t = float(np.abs(basis.last_coefficients(x)).max())
        if t > tol:
            return short.format(t=t)
        return None
    return resolved


def _straight(p):
    """The straight plate solves the problem where there is no hysteresis."""
    return float(p[3]) == 0.0


def _kappa_resolved(basis):
    """The largest ``kappa`` whose layer ``exp(-kappa S)`` ``basis`` resolves to
    ``KAPPA_TAIL`` (bisection on the coefficient tail, which grows with ``kappa``;
    computed once per basis, so that the check per point is one comparison)."""
    def tail(k):
        return basis.tail(np.exp(-k * basis.S), k=2)
    lo, hi = 0.0, 1.0
    while tail(hi) <= KAPPA_TAIL and hi < 1e12:
        lo, hi = hi, 2 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tail(mid) <= KAPPA_TAIL else (lo, mid)
    return lo


def _certify(basis, coords, d00=None):
    """The count of unstable eigenvalues holds only where the basis resolves the
    boundary layer ``exp(-kappa S)`` of the linearised meniscus condition
    (``kappa = -T0 G'(Phi(0))``, see :func:`elastobif.plate.model.kappa_range`): an
    unresolved layer loses its eigenvalue ``~ kappa**2``, which is positive."""
    limit = []
    d00 = float(basis.D[0, 0]) if d00 is None else float(d00)

    def certify(x, p, Jx):
        # row 0 of the residual is D[0] x - T0 G(x_0): its diagonal entry in the exact
        # Jacobian is D[0, 0] - T0 G'(Phi(0)) = D[0, 0] + kappa
        kappa = float(Jx[0, 0]) - d00
        if kappa <= 0:
            return None
        if not limit:
            limit.append(_kappa_resolved(basis))
        if kappa > limit[0]:
            return (f"boundary layer of the linearisation (width 1/kappa = {1 / kappa:.2g}) "
                    f"unresolved at N = {basis.N} (resolved up to kappa = {limit[0]:.3g})")
        return None
    return certify


#: weigh the profile in the arclength by its mean square over the domain
ARC_RMS = True


class _PlateMesh:
    """What the plate's discretisations share: ``basis`` (its ``N``, ``L``), ``compiled``,
    ``system`` (the plate's BVPSystem: its monitor ``Phi(0)``, the straight plate as
    trivial branch, odd in ``Phi``), ``coords``, ``far``."""

    def _build(self, x, p, g, A, name, mass, far, coords, **system):
        self.coords, self.far = coords, far
        self.compiled = CompiledBVP(x, p, g, name=name, linear=A)
        # the arclength weighs the profile by its mean square over [0, L] (AUTO-07p's
        # norm on its unit interval), not its integral: on a long domain the integral
        # makes the profile's phase drift dominate every step (see ARC_RMS)
        w = self.basis.w / self.basis.L if ARC_RMS else self.basis.w
        self.system = BVPSystem(self.compiled, w, mass, COORDS[coords], check=_domain, monitor=0,
                                trivial=_straight, odd=True, **system)

    @property
    def N(self):
        return self.basis.N

    @property
    def L(self):
        return self.basis.L


class PlateDiscretisation(_PlateMesh):
    """The plate on ``basis`` with ``N`` and ``L``: nodes, compiled residual, BVP system."""

    def __init__(self, basis, N, L, far="robin", tol=1e-10, coords="plate"):
        self.basis = Basis(basis, N, L)
        mass = np.ones(N + 1)
        mass[[0, N]] = 0.0
        self._build(*plate_residual(self.basis, far, coords), f"plate_{basis}_{N}", mass, far, coords,
                    resolved=_resolved(self.basis, tol, coords), certify=_certify(self.basis, coords))
        self._linear_ld = None

    def residual_exact(self, x, p):
        """The residual at ``(x, p)`` with its linear part (the collocated derivatives,
        whose rounding in double is what the solution's rounding comes from on one
        polynomial) evaluated in extended precision, from the matrices built in it
        (:func:`elastobif.core.basis.reference_ld`), and rounded once. Newton's
        correction from it, ``J^-1 r``, is the solution's rounding error (the solve
        adds only its own relative rounding to that correction): the bounds measure
        with it what they otherwise model (``trace.refined_errors``). ``None`` where
        ``longdouble`` is double."""
        if not EXTENDED:
            return None
        if self._linear_ld is None:
            N, L = self.basis.N, self.basis.L
            D, D2 = reference_ld(self.basis.kind, N)
            sc = LD(2) / LD(L)
            last = sc * D[N] if self.far == "robin" else np.zeros(N + 1, dtype=LD)
            self._linear_ld = np.vstack((sc * D[0], sc * sc * D2[1:N], last))
        g = np.asarray(self.compiled.residual_function(x, p), dtype=float).ravel()
        return (self._linear_ld @ np.asarray(x, dtype=float).astype(LD) + g.astype(LD)).astype(float)


@lru_cache(maxsize=32)
def discretisation(basis, N, L, far="robin", tol=1e-10, coords="plate"):
    """Cached :class:`PlateDiscretisation` (the CasADi graph is built once per key)."""
    return PlateDiscretisation(basis, int(N), float(L), far, tol, coords)


# -- spectral elements -------------------------------------------------------

#: degree on every element, and element length over the local scale ``|S + c|**-0.5``
#: (see :func:`elastobif.core.elements.wavelength_breaks`): measured on the Airy
#: problem, p = 16 with ratio 3 resolves ``Ai(S + c)`` to ~1e-11 relative
ELEMENT_P, ELEMENT_RATIO = 16, 3.0


def plate_residual_elements(eb, far="robin", coords="plate"):
    """:func:`elastobif.plate.model.plate_residual` on spectral elements ``eb``.

    Row 0 is ``Phi'(0) - T0 G``, row ``N`` the far-end condition, an interior node
    of an element ``Phi'' - (S + c) sin Phi``, and an interface node the jump of
    ``Phi'`` (no pointwise term). ``A`` is sparse (CSC), in extended precision.
    """
    n = eb.N + 1
    x = ca.SX.sym("phi", n)
    p = ca.SX.sym("p", 4)
    T0, S0, th, dth = to_plate(p, coords, lib=ca)
    thL, thR = th - dth / 2, th + dth / 2
    phi0 = x[0]
    c = c_coefficient(S0, th, dth, phi0, lib=ca)
    idx = np.flatnonzero(eb.interior)
    S = ca.DM(eb.S[idx])
    g = ca.SX.zeros(n)
    g[0] = -T0 * torque_G(phi0, thL, thR)
    g[[int(i) for i in idx]] = -(S + c) * ca.sin(x[[int(i) for i in idx]])
    last = np.zeros(n, dtype=np.longdouble)
    if far == "robin":
        g[n - 1] = -airy_ratio_large(eb.L + c) * x[n - 1]
        last = eb.D_last_exact
    elif far == "dirichlet":
        g[n - 1] = x[n - 1]
    else:
        raise ValueError(f"far must be 'robin' or 'dirichlet', got {far!r}")
    # in extended precision: the residual's rounding floor on thousands of unknowns
    # (see ElementBasis.operator)
    return x, p, g, eb.operator(eb.D_first_exact, last, exact=True)


def _stability_bound(eb, coords):
    """A bound on the real parts of the spectrum of the linearisation (see Notes of
    :class:`PlateElements`)."""
    S = eb.S[eb.interior]
    d00 = float(eb.D_first[0])

    def bound(x, p):
        T0, S0, th, dth = to_plate(p, coords)
        c = c_coefficient(float(S0), float(th), float(dth), float(x[0]), lib=math)
        q = float(np.max(-(S + c) * np.cos(x[eb.interior])))
        kappa = max(0.0, -float(torque_slope(float(T0), float(th), float(dth), float(x[0]))))
        # the straight plate's linearisation is self-adjoint (c does not vary with
        # Phi(0) to first order there): a real spectrum; a bent one's is not (see Notes)
        b = max(q, 0.0) + 1.5 * kappa**2 + 1.0
        return b, (0.0 if not np.any(x) else (b if BENT_IM is None else BENT_IM))
    return bound


#: the bound on ``|Im lambda|`` of the unstable and near-axis eigenvalues of a bent plate
#: (a heuristic, see :class:`PlateElements`); ``None``: the bound on ``Re lambda`` itself
#: (a square, which holds the Hopf pairs seen at omega = 46.6 and 512 on the default
#: scene's bent branch, but whose disk holds hundreds of eigenvalues on a strongly bent
#: buckled plate: a count there costs a dense solve)
BENT_IM = 0.5


class PlateElements(_PlateMesh):
    """The plate on spectral elements of degree ``p`` with break points ``breaks``.

    Parameters
    ----------
    basis : {"chebyshev", "legendre"}
    p : int
    breaks : tuple of float
        From 0 to ``L``.
    far, tol, coords
        As for :class:`PlateDiscretisation`.

    Notes
    -----
    The stability count uses shift-invert Arnoldi with the bound
    ``b = max(0, max_S -(S + c) cos Phi) + 1.5 kappa**2 + 1`` on ``Re lambda`` and a real
    unstable spectrum (``b_im = 0``), ``kappa = -T0 G'(Phi(0))``. For the operator
    ``v'' - (S + c) cos Phi v`` with ``v'(0) = -kappa v(0)`` that is the Rayleigh-quotient
    bound of a self-adjoint problem (``kappa v(0)**2 <= int v'**2 + kappa**2 int v**2``).
    The plate's Jacobian adds a rank-one column (``c`` depends on ``Phi(0)``) and the
    torque row, which that bound does not cover: on the buckling branch the
    boundary-layer eigenvalue was measured 5-10% above ``max q + kappa**2`` (607 against
    582 at ``kappa = 24``), so ``kappa**2`` enters with a factor 1.5. A heuristic
    margin, checked against the dense count (benchmarks/elements.py), not a proof.
    On the straight plate the spectrum is real (``b_im = 0``). A bent plate's is not:
    on random-benchmark set 16 a complex pair crosses the imaginary axis at ``+-0.26 i``
    (a Hopf point, near ``S0 = 37.468``, dense count 17 -> 15), which a disk for a real
    spectrum leaves out; there ``b_im = BENT_IM = 0.5`` (twice that), again a heuristic, not a proof.
    It is not enough everywhere: the default scene's mirror bent branch, continued in
    ``theta_e``, has Hopf pairs at ``omega = 46.6`` and ``512``, which a count on elements
    sees only with ``BENT_IM = None`` (``b_im = b``; tests/test_elements.py).
    """

    def __init__(self, basis, p, breaks, far="robin", tol=1e-10, coords="plate"):
        self.basis = eb = ElementBasis(basis, int(p), tuple(breaks))
        self._build(*plate_residual_elements(eb, far, coords), f"plate_{basis}_el{eb.K}x{eb.p}",
                    eb.interior.astype(float), far, coords, resolved=_resolved_elements(eb, tol, coords),
                    certify=_certify(eb, coords, d00=eb.D_first[0]), stability_bound=_stability_bound(eb, coords))


def _resolved_elements(eb, tol, coords):
    """:func:`_resolved` with the tail of every element."""
    return _resolved(eb, tol, coords, short="element coefficient tail {t:.1e} > tol (elements too long)")


#: the most unknowns of one branch on spectral elements (a sparse LU of that size
#: costs ~20 ms, its memory a few MB); a finer mesh is refused
ELEMENTS_N_MAX = 40000


def element_breaks(c_min, c_max, L, p=ELEMENT_P, ratio=ELEMENT_RATIO, kappa=0.0):
    """Break points on ``[0, L]`` for ``c`` in ``[c_min, c_max]``: the element length
    follows the shortest local scale ``|S + c|**-0.5`` over the range (the linearisation's
    coefficient is ``(S + c) cos Phi``, no larger), and near ``S = 0`` the boundary
    layer ``exp(-kappa S)`` of the meniscus condition (a scale ``1 / kappa``, over the
    ``25 / kappa`` where the layer is above ``1e-11`` of its value at 0)."""
    # a layer thinner than 1e-8 is not resolved (its points are flagged "stability")
    kappa = min(float(kappa), 1e8)

    def a(S):
        v = max(abs(S + c_min), abs(S + c_max))
        if kappa > 0 and S < 25.0 / kappa:
            v = max(v, kappa**2)
        return v
    return tuple(wavelength_breaks(L, a, p, ratio, max_elements=ELEMENTS_N_MAX // p))


@lru_cache(maxsize=32)
def element_discretisation(basis, p, breaks, far="robin", tol=1e-10, coords="plate"):
    """Cached :class:`PlateElements`."""
    return PlateElements(basis, int(p), tuple(breaks), far, tol, coords)


def transfer(disc_from, disc_to, y):
    """``y = (x, lam)`` of ``disc_from`` interpolated onto the nodes of ``disc_to``
    (either a global or an element discretisation)."""
    x = disc_from.basis.interpolate(y[:-1], np.minimum(disc_to.basis.S, disc_from.basis.L))
    return np.append(x, y[-1])


def split_unresolved(disc, x, tol, frac=0.25):
    """Break points of ``disc`` with every element whose coefficient tail exceeds
    ``frac * tol`` halved (h-refinement where the continuation found the elements too long)."""
    return split_breaks(disc.basis, x, frac * tol)


def split_breaks(eb, x, limit):
    """The break points of the element basis ``eb`` with every element on which the
    nodal values ``x`` (shape ``(N+1,)``, or ``(N+1, m)`` for ``m`` profiles: the
    largest over them) have a coefficient tail above ``limit`` halved."""
    t = np.abs(eb.last_coefficients(x))
    t = t.max(axis=tuple(i for i in range(t.ndim) if i != 1))
    b = list(eb.breaks)
    out = [b[0]]
    for e in range(eb.K):
        if t[e] > limit:
            out.append(0.5 * (b[e] + b[e + 1]))
        out.append(b[e + 1])
    return tuple(out)


#: global against elements: the elements are chosen only where one polynomial would
#: need more than this many unknowns (N > 400). The sparse LU alone wins from n ~ 250
#: (benchmarks/elements.py, one BLAS thread: dense LU + solve 0.53 against 0.45 ms at
#: n = 257, 3.4 against 0.66 ms at n = 513), but the stability count does not: where
#: the meniscus layer is thin (large T0 G'), the bound on the spectrum that the
#: shift-invert count needs is ~kappa**2 and Arnoldi must find every eigenvalue below
#: it: T0 from 0 to 1000 at theta_e = pi/2 took 1.7 s per point on 16 elements
#: (n = 257) against ~0.03 s for the dense count of one polynomial
ELEMENTS_ABOVE = 401


def choose_discretisation(c_min, c_max, tol, basis="chebyshev", kappa=0.0, N_max=400, L=None):
    """``("global", N, L)`` or ``("elements", breaks, L)``: the cheaper resolving discretisation.

    The global degree is :func:`elastobif.plate.model.choose_resolution`'s; where it
    would exceed ``ELEMENTS_ABOVE`` unknowns (or ``N_max``, or ``c`` is beyond what a
    global polynomial affords) the elements of :func:`element_breaks` on the same
    (or, for ``c_min`` below ``-C_MIN``, a longer) domain are chosen instead. ``L``
    given: on that domain (the degree resolves the modes and the layer there).
    """
    from .model import choose_resolution, domain_length
    try:
        N, L = choose_resolution(c_min, c_max, tol, basis, N_max, kappa, L)
        if N + 1 <= ELEMENTS_ABOVE:
            return "global", N, L
    except ValueError:
        L = None
    if L is None:
        L = max(domain_length(max(c_min, -199.0), c_max, tol), -c_min + 14.0)
    return "elements", element_breaks(c_min, c_max, L, kappa=kappa), L
