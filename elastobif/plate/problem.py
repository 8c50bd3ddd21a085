"""The plate BVP discretised on a basis and compiled: one per (basis, N, L)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..core.basis import Basis
from ..core.bvp import BVPSystem, CompiledBVP
from .model import COORDS, KAPPA_TAIL, X_TAIL_MIN, c_coefficient, plate_residual, to_plate


def _domain(x):
    if not abs(x[0]) < math.pi / 2:
        return "|Phi(0)| reached pi/2 (the plate lies on the bath)"
    return None


def _resolved(basis, tol, coords):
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
            return f"coefficient tail {t:.1e} > tol (N too small)"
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


def _certify(basis, coords):
    """The count of unstable eigenvalues holds only where the basis resolves the
    boundary layer ``exp(-kappa S)`` of the linearised meniscus condition
    (``kappa = -T0 G'(Phi(0))``, see :func:`elastobif.plate.model.kappa_range`): an
    unresolved layer loses its eigenvalue ``~ kappa**2``, which is positive."""
    limit = []
    d00 = float(basis.D[0, 0])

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


class PlateDiscretisation:
    """The plate on ``basis`` with ``N`` and ``L``: nodes, compiled residual, BVP system."""

    def __init__(self, basis, N, L, far="robin", tol=1e-10, coords="plate"):
        self.basis = Basis(basis, N, L)
        x, p, g, A = plate_residual(self.basis, far, coords)
        self.coords = coords
        self.compiled = CompiledBVP(x, p, g, name=f"plate_{basis}_{N}", linear=A)
        mass = np.ones(N + 1)
        mass[[0, N]] = 0.0
        self.system = BVPSystem(self.compiled, self.basis.w, mass, COORDS[coords], check=_domain, monitor=0,
                                resolved=_resolved(self.basis, tol, coords), certify=_certify(self.basis, coords),
                                trivial=_straight)
        self.far = far

    @property
    def N(self):
        return self.basis.N

    @property
    def L(self):
        return self.basis.L


@lru_cache(maxsize=32)
def discretisation(basis, N, L, far="robin", tol=1e-10, coords="plate"):
    """Cached :class:`PlateDiscretisation` (the CasADi graph is built once per key)."""
    return PlateDiscretisation(basis, int(N), float(L), far, tol, coords)
