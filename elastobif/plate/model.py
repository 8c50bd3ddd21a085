"""The plate of docs/model.md: parameters, the meniscus torque G, and its BVP.

Unknowns are the nodal values ``Phi(S_j)`` of a Gauss-Lobatto basis on ``[0, L]``.
Rows of the residual, in order:

* ``0``: meniscus condition ``Phi'(0) - T0 G(Phi(0)) = 0``;
* ``1 .. N-1``: bulk ``Phi'' - (S + c) sin Phi = 0`` with the nonlocal
  ``c = S0 (cos theta_L + cos theta_R) / cos Phi(0)``;
* ``N``: the far end, ``Phi'(L) - q(L + c) Phi(L) = 0`` with ``q = Ai'/Ai``
  from its large-argument series (the linear Airy tail), or ``Phi(L) = 0``.
"""

from __future__ import annotations

import math
import sys
from functools import lru_cache
from dataclasses import dataclass, asdict, replace

import numpy as np

# CasADi and SciPy are imported where they are used: reading an archive (``elastobif
# info``, ``eb.load``) needs the plate's coordinates and none of them, and the two
# imports are most of the package's (0.35 s of 0.9 s here)

PARAMS = ("T0", "S0", "theta_e", "dtheta")

#: Two coordinate systems for the parameters. ``"plate"``: the dimensionless
#: numbers themselves. ``"thickness"``: the experimental ones of docs/model.md, the
#: thickness ``H/Hc`` and ``r = l_EG/l_gamma``, with
#: ``T0 = (H/Hc)**(-7/3)`` and ``S0 = (H/Hc)**(-5/3) r**(1/7)``.
COORDS = {"plate": PARAMS, "thickness": ("H_over_Hc", "r", "theta_e", "dtheta")}
ALL_PARAMS = PARAMS + ("H_over_Hc", "r")


def coords_of(param):
    """The coordinate system in which ``param`` is a coordinate."""
    return "thickness" if param in ("H_over_Hc", "r") else "plate"


def to_plate(p, coords, lib=np):
    """``(T0, S0, theta_e, dtheta)`` from a parameter vector in ``coords``."""
    if coords == "plate":
        return p[0], p[1], p[2], p[3]
    x, r = p[0], p[1]
    return x ** (-7.0 / 3.0), x ** (-5.0 / 3.0) * r ** (1.0 / 7.0), p[2], p[3]

#: smallest ``L + c`` at which the asymptotic series of Ai'/Ai is trusted for
#: the far-end condition (relative error of q below 1e-9 there, and it
#: multiplies the tiny Phi(L)).
X_TAIL_MIN = 6.0

#: largest |c| accepted for c < 0: the oscillatory part of the plate is as long
#: as -c, and at c = -200 the neutral modes need N of several hundred
C_MIN = 200.0


@dataclass(frozen=True)
class Plate:
    """Dimensionless parameters of the plate (docs/model.md).

    Parameters
    ----------
    T0 : float
        Bending strength, ``>= 0``.
    S0 : float
        Buckling strength, ``>= 0``.
    theta_e : float
        Contact angle in radians, in ``(0, pi)``.
    dtheta : float
        Contact-angle hysteresis: ``theta_L = theta_e - dtheta/2``,
        ``theta_R = theta_e + dtheta/2``; both must stay in ``(0, pi)``.
    """

    T0: float = 0.0
    S0: float = 0.0
    theta_e: float = math.pi / 4
    dtheta: float = 0.0

    def __post_init__(self):
        for name in PARAMS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"{name} must be a real number, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))
        check_params({name: getattr(self, name) for name in PARAMS})

    @classmethod
    def from_physical(cls, H, E, rho, gamma, theta_e, dtheta=0.0, g=9.81):
        """The plate of thickness ``H``, modulus ``E``, density ``rho`` in a liquid of
        surface tension ``gamma`` (SI numbers, or strings with units: ``"0.8mm"``,
        ``"66kPa"``, ``"45deg"``), each checked against its dimension
        (:func:`elastobif.plate.units.quantity`)."""
        from .units import lengths, quantity
        ls = lengths(quantity(H, "H"), quantity(E, "E"), quantity(rho, "rho"), quantity(gamma, "gamma"),
                     quantity(g, "g"))
        return cls(T0=ls.T0, S0=ls.S0, theta_e=quantity(theta_e, "theta_e"), dtheta=quantity(dtheta, "dtheta"))

    @classmethod
    def from_ratio(cls, H_over_Hc, r, theta_e, dtheta=0.0):
        """The plate at thickness ``H/Hc`` for ``r = l_EG/l_gamma`` (docs/model.md)."""
        from .units import from_ratio
        T0, S0 = from_ratio(H_over_Hc, r)
        return cls(T0=T0, S0=S0, theta_e=theta_e, dtheta=dtheta)

    def with_(self, **kw):
        """A copy with some parameters changed (validated)."""
        return replace(self, **kw)

    def as_dict(self):
        return asdict(self)

    @property
    def H_over_Hc(self):
        """Thickness in units of ``Hc``: ``T0**(-3/7)`` (needs ``T0 > 0``)."""
        if self.T0 <= 0:
            raise ValueError("H/Hc is defined for T0 > 0 only")
        return self.T0 ** (-3.0 / 7.0)

    @property
    def r(self):
        """``l_EG / l_gamma = S0**7 / T0**5`` (needs ``T0 > 0``)."""
        if self.T0 <= 0:
            raise ValueError("r is defined for T0 > 0 only")
        return self.S0**7 / self.T0**5

    def coords(self, coords):
        """The parameter vector (a dict) in ``coords``."""
        return {name: getattr(self, name) for name in COORDS[coords]}

    def with_param(self, name, value):
        """A copy with one parameter (in either coordinate system) set."""
        if coords_of(name) == "plate":
            return replace(self, **{name: value})
        q = self.coords("thickness")
        q[name] = value
        return Plate.from_ratio(q["H_over_Hc"], q["r"], self.theta_e, self.dtheta)

    @classmethod
    def from_coords(cls, values, coords):
        """The plate from a dict of parameters in ``coords``."""
        if coords == "plate":
            return cls(**{k: values[k] for k in PARAMS})
        return cls.from_ratio(values["H_over_Hc"], values["r"], values["theta_e"], values["dtheta"])


def check_params(p):
    """Raise ``ValueError`` naming the first parameter out of its physical range."""
    if p["T0"] < 0:
        raise ValueError(f"T0 must be >= 0, got {p['T0']!r}")
    if p["S0"] < 0:
        raise ValueError(f"S0 must be >= 0, got {p['S0']!r}")
    if not 0 < p["theta_e"] < math.pi:
        raise ValueError(f"theta_e must lie in (0, pi), got {p['theta_e']!r}")
    tl, tr = p["theta_e"] - p["dtheta"] / 2, p["theta_e"] + p["dtheta"] / 2
    if not (0 < tl < math.pi and 0 < tr < math.pi):
        raise ValueError(
            f"dtheta={p['dtheta']!r} puts theta_L or theta_R outside (0, pi) at theta_e={p['theta_e']!r}")


# --------------------------------------------------------------------------
# The meniscus (works on floats, NumPy arrays and CasADi symbols alike)

def _lib(x):
    ca = sys.modules.get("casadi")  # a CasADi symbol means CasADi is imported
    return ca if ca is not None and isinstance(x, (ca.SX, ca.MX, ca.DM)) else np


def meniscus_rise(a):
    """Signed meniscus rise ``Z(a) = 2 sin(pi/4 - a/2)``."""
    return 2 * _lib(a).sin(math.pi / 4 - a / 2)


def torque_G(p, theta_L, theta_R):
    """The meniscus torque ``G(Phi(0))`` of docs/model.md (errata 1 applied).

    Both formulas are evaluated and the one for the sign of ``dZ`` is chosen;
    ``G`` is continuous through ``dZ = 0`` (both vanish there) but ``G'`` jumps.
    """
    lib = _lib(p)
    k = lib.cos(p)
    ZL = meniscus_rise(theta_L - p)
    ZR = meniscus_rise(theta_R + p)
    dZ = ZL - ZR
    up = -dZ * lib.sin(theta_R) / k + (ZL + 2 * ZR) * dZ**2 / (6 * k**2)
    down = -dZ * lib.sin(theta_L) / k - (2 * ZL + ZR) * dZ**2 / (6 * k**2)
    if lib is not np:
        return lib.if_else(dZ >= 0, up, down)
    return np.where(dZ >= 0, up, down)


# --------------------------------------------------------------------------
# Ai'/Ai for large arguments, as a CasADi expression

def _airy_series(n_terms):
    """Coefficients u_k, v_k of the asymptotic series of Ai and Ai' (DLMF 9.7.2)."""
    u = [1.0]
    for k in range(1, n_terms):
        u.append(u[-1] * (6 * k - 5) * (6 * k - 3) * (6 * k - 1) / ((2 * k - 1) * 216 * k))
    v = [1.0] + [-(6 * k + 1) / (6 * k - 1) * u[k] for k in range(1, n_terms)]
    return np.array(u), np.array(v)


_U, _V = _airy_series(14)


def airy_ratio_large(x):
    """``Ai'(x)/Ai(x)`` from the large-``x`` series (accurate for ``x >= 6``)."""
    lib = _lib(x)
    zeta = 2.0 / 3.0 * x * lib.sqrt(x)
    iz = 1.0 / zeta
    num, den = 0.0, 0.0
    pw = 1.0
    for k in range(len(_U)):
        num = num + (-1) ** k * _V[k] * pw
        den = den + (-1) ** k * _U[k] * pw
        pw = pw * iz
    return -lib.sqrt(x) * num / den


# --------------------------------------------------------------------------

def c_coefficient(S0, theta_e, dtheta, phi0, lib=np):
    """``c = S0 (cos theta_L + cos theta_R) / cos Phi(0)``."""
    return S0 * (lib.cos(theta_e - dtheta / 2) + lib.cos(theta_e + dtheta / 2)) / lib.cos(phi0)


def plate_residual(basis, far="robin", coords="plate"):
    """CasADi residual of the plate BVP on ``basis``, split as ``A x + g(x, p)``.

    ``A`` holds the collocated derivatives, the same for every parameter: the
    rows ``Phi'(0)``, ``Phi''(S_i)`` (interior nodes) and ``Phi'(L)``. ``g`` is
    the rest: the meniscus torque, ``-(S + c) sin Phi`` and the Airy far-end
    term. Only ``g`` goes into the CasADi graph, which stays ``O(N)`` nodes with
    an ``O(N)``-sparse Jacobian (the dense ``D2 @ phi`` in scalar nodes would be
    ``N**2`` of them, slow to evaluate and, at ``N`` in the hundreds, to build).

    Returns
    -------
    x : casadi.SX, shape (N+1,)
        Nodal values of ``Phi``.
    p : casadi.SX, shape (4,)
        The parameters of ``COORDS[coords]``.
    g : casadi.SX, shape (N+1,)
        Nonlinear part of the residual.
    A : ndarray, shape (N+1, N+1)
        Linear part: the full residual is ``A @ x + g``.
    """
    import casadi as ca
    N = basis.N
    x = ca.SX.sym("phi", N + 1)
    p = ca.SX.sym("p", 4)
    T0, S0, th, dth = to_plate(p, coords, lib=ca)
    thL, thR = th - dth / 2, th + dth / 2
    phi0 = x[0]
    c = c_coefficient(S0, th, dth, phi0, lib=ca)
    S = ca.DM(basis.S[1:N])
    men = -T0 * torque_G(phi0, thL, thR)
    bulk = -(S + c) * ca.sin(x[1:N])
    if far == "robin":
        end = -airy_ratio_large(basis.L + c) * x[N]
        A = np.vstack((basis.D[0], basis.D2[1:N], basis.D[N]))
    elif far == "dirichlet":
        end = x[N]
        A = np.vstack((basis.D[0], basis.D2[1:N], np.zeros(N + 1)))
    else:
        raise ValueError(f"far must be 'robin' or 'dirichlet', got {far!r}")
    return x, p, ca.vertcat(men, bulk, end), A


def _window(plate, param, lo, hi, n=41):
    """Parameter vectors (rows of ``COORDS``) over the window, and their coordinates."""
    coords = coords_of(param)
    names = COORDS[coords]
    q = plate.coords(coords)
    P = np.array([np.full(n, float(q[k])) for k in names])
    P[names.index(param)] = np.linspace(lo, hi, n)
    return P, coords


def c_range(plate, param, lo, hi, phi0=0.0):
    """Smallest and largest ``c`` over the parameter window at ``Phi(0) = phi0``."""
    return window_ranges(plate, param, lo, hi, (phi0,))[:2]


def window_ranges(plate, param, lo, hi, phis=(0.0,)):
    """``(c_min, c_max, kappa)`` over the parameter window and the ``Phi(0)`` values
    ``phis``: :func:`c_range` and :func:`kappa_range` from one sampling of the window."""
    P, coords = _window(plate, param, lo, hi)
    T0, S0, th, dth = to_plate(P, coords)
    ph = np.array(sorted({float(v) for v in phis}))[:, None]
    c = c_coefficient(S0, th, dth, ph)
    kappa = float(max(0.0, np.max(-torque_slope(T0, th, dth, ph))))
    return float(c.min()), float(c.max()), kappa


def torque_slope(T0, theta_e, dtheta, phi0):
    """``T0 G'(Phi(0))``: the coefficient of the linearised meniscus condition
    ``v'(0) = T0 G'(Phi(0)) v(0)`` (central difference; both one-sided slopes where
    ``G'`` jumps, the more negative one)."""
    h = 1e-6
    thL, thR = theta_e - dtheta / 2, theta_e + dtheta / 2
    g = [torque_G(phi0 + d, thL, thR) for d in (-h, 0.0, h)]
    return T0 * np.minimum((g[1] - g[0]) / h, (g[2] - g[1]) / h)


def kappa_range(plate, param, lo, hi, phi0=0.0):
    """Largest ``kappa = -T0 G'(Phi(0))`` over the window (0 if it is never positive).

    With ``v'(0) = -kappa v(0)`` and ``kappa`` large, the linearisation has an
    unstable mode ``~ exp(-kappa S)`` with eigenvalue ``~ kappa**2`` (on the
    straight plate exactly ``Ai(S + c + lam)``, ``Ai'/Ai(c + lam) = -kappa``): a
    boundary layer of width ``1/kappa`` at ``S = 0`` that the basis must resolve,
    or the discrete spectrum loses that eigenvalue and calls the plate stable.
    """
    return window_ranges(plate, param, lo, hi, (phi0,))[2]


#: largest coefficient tail, relative, of the boundary-layer mode ``exp(-kappa S)``
#: of the linearisation. It decides the count of unstable eigenvalues, not the
#: solution, and its eigenvalue is ``~ kappa**2``, far from zero: two digits
#: suffice. Measured on the straight plate (kappa = 275, 560, 2000), the relative
#: error of that eigenvalue is about the tail (1e-2 gives 1%; a tail of 0.1 or
#: more loses the eigenvalue altogether); 1e-10 would double N.
KAPPA_TAIL = 1e-2


def _log_ai(x):
    """``log|Ai(x)|`` without underflow: the exponentially scaled Airy function for
    moderate ``x > 0``, its asymptotic series beyond (where ``airye`` returns NaN)."""
    from scipy import special
    x = np.asarray(x, dtype=float)
    pos = np.maximum(x, 0.0)
    big = pos > 1e4
    mid = np.where(big, 1.0, pos)
    zeta = 2.0 / 3.0 * np.maximum(pos, 1e4) ** 1.5
    with np.errstate(divide="ignore"):
        scaled = np.log(np.abs(special.airye(mid)[0])) - 2.0 / 3.0 * mid**1.5
        series = (-zeta - 0.25 * np.log(np.maximum(pos, 1e4)) - 0.5 * math.log(4 * math.pi)
                  + np.log1p(-5.0 / (72.0 * zeta)))
        neg = np.log(np.abs(special.airy(np.minimum(x, 0.0))[0]))
    return np.where(x > 0, np.where(big, series, scaled), neg)


def _log_ai_rel(S, c):
    """``log|Ai(S + c)| - log(peak of |Ai| over [c, inf))`` for ``S >= 0``.

    For large ``c`` both logs are ``~ -c**1.5`` and their difference would lose
    its digits to rounding (at ``c = 1e6``, 1e-7 relative noise in the mode): there
    ``(S + c)**1.5 - c**1.5`` is formed without cancellation and the series of
    ``log Ai`` is used (its next term is below 1e-10 for ``x >= 1e3``)."""
    S = np.asarray(S, dtype=float)
    if c <= 1e3:
        return _log_ai(S + c) - _log_peak(c)
    a, b = np.sqrt(S + c), math.sqrt(c)
    dz = 2.0 / 3.0 * S / (a + b) * (a * a + a * b + b * b)   # zeta(S + c) - zeta(c)
    zx, zc = 2.0 / 3.0 * (S + c) ** 1.5, 2.0 / 3.0 * c**1.5
    return -dz - 0.25 * np.log1p(S / c) + np.log1p(-5.0 / (72.0 * zx)) - math.log1p(-5.0 / (72.0 * zc))


def _log_peak(c):
    """log of the largest ``|Ai|`` over ``[c, inf)`` (envelope for oscillatory c)."""
    if c >= airy_a1p():
        return float(_log_ai(c))
    return math.log(0.5 / math.sqrt(math.pi) * abs(c) ** -0.25 * 1.2)


def _round_length(L):
    """``L`` rounded up to a coarse grid (0.25 above 1, two significant digits below),
    so that nearby windows share one discretisation (and its compiled residual)."""
    if L >= 1.0:
        return math.ceil(L * 4 - 1e-9) / 4
    e = 10.0 ** (math.floor(math.log10(L)) - 1)
    return math.ceil(L / e - 1e-9) * e


def _decay_length(c, log_eps):
    """Smallest ``L`` with ``L + c >= X_TAIL_MIN`` at which ``Ai(L + c)`` is below
    ``exp(log_eps)`` times its peak over ``[c, inf)``."""
    from scipy import optimize, special
    L0 = max(X_TAIL_MIN - c, 0.0)
    if c <= 1e3:
        # scalar arithmetic, the peak once (this runs for every window and refinement)
        level = _log_peak(c) + log_eps

        def f(L):
            x = L + c
            if x > 1e4:
                return float(_log_ai(x)) - level
            return math.log(abs(float(special.airye(x)[0]))) - 2.0 / 3.0 * x**1.5 - level
    else:
        def f(L):
            return float(_log_ai_rel(L, c)) - log_eps
    if f(L0) <= 0:
        return L0
    # log Ai decreases on [X_TAIL_MIN, inf), at least like -sqrt(x) per unit length
    hi = L0 + 1.0
    while f(hi) > 0:
        hi = L0 + 2 * (hi - L0)
    # the length is rounded up to a grid of 0.25 (_round_length): 1e-9 is plenty
    return optimize.brentq(f, L0, hi, xtol=1e-9 * hi, rtol=1e-9)


def _resolving_N(basis, L, mode, target, N, N_max):
    """Smallest even ``N`` (from ``N``, growing ~8% a step) whose interpolant of
    ``mode(S)`` on ``[0, L]`` has a relative coefficient tail below ``target``."""
    from ..core.basis import cached_basis
    while True:
        # the coefficients do not depend on L: one basis per N on [0, 2], nodes scaled
        b = cached_basis(basis, N, 2.0)
        if b.tail(mode(b.S * (0.5 * L)), k=2) < target:
            return N
        if N >= N_max:
            return None
        N = min(N_max, max(N + 4, int(math.ceil(N * 1.08 / 2) * 2)))


def _check_c(c_min, c_max, kappa):
    if not (math.isfinite(c_min) and math.isfinite(c_max) and math.isfinite(kappa)):
        raise ValueError(f"c = S0 (cos theta_L + cos theta_R) / cos Phi(0) is not finite ({c_min}, {c_max})")
    if c_min < -C_MIN:
        raise ValueError(f"S0 cos(theta_e) is too negative (c = {c_min:.4g} < -{C_MIN:g}): the plate would "
                         f"oscillate over a length {-c_min:.3g} that no affordable N resolves")


def domain_length(c_min, c_max, tol):
    """The ``L`` of :func:`choose_resolution`."""
    _check_c(c_min, c_max, 0.0)
    log_eps = 0.5 * math.log(tol) + math.log(1e-3)
    return _round_length(max(_decay_length(c, log_eps) for c in np.unique(np.linspace(c_min, c_max, 9))))


@lru_cache(maxsize=256)
def minimal_N(c_min, c_max, tol, basis, L, kappa=0.0, N_max=400):
    """``(N_modes, N_kappa)``: the smallest even degrees that resolve, on ``[0, L]``,
    the neutral modes ``Ai(S + c)`` to ``tol / 100`` and the boundary layer
    ``exp(-kappa S)`` to ``KAPPA_TAIL`` (``N_kappa = 0`` when ``kappa = 0``, and
    ``N_max`` when more would be needed). Raises ``ValueError`` when the modes
    need more than ``N_max``."""
    from scipy import special
    _check_c(c_min, c_max, kappa)
    N = 16
    for c in np.unique(np.linspace(c_min, c_max, 9)):
        def mode(S, c=c):
            sign = np.where(S + c > 0, 1.0, np.sign(special.airy(np.minimum(S + c, 0.0))[0]))
            return sign * np.exp(_log_ai_rel(S, c))
        N = _resolving_N(basis, L, mode, tol * 1e-2, N, N_max)
        if N is None:
            raise ValueError(f"no N up to {N_max} resolves the plate to tol={tol:g} at c = {c:.4g} on L = {L:g}")
    Nk = 0
    if kappa > 0:
        # beyond N_max the solution is still resolved; the points whose layer is
        # not are flagged "stability" (see elastobif.plate.problem)
        Nk = _resolving_N(basis, L, lambda S: np.exp(-kappa * S), KAPPA_TAIL, 16, N_max) or N_max
    return N, Nk


@lru_cache(maxsize=256)
def choose_resolution(c_min, c_max, tol, basis="chebyshev", N_max=400, kappa=0.0, L=None):
    """``(N, L)`` for which the straight plate's neutral modes are resolved below ``tol``.

    The modes that matter near onset are ``Ai(S + c)`` (docs/model.md). ``L`` (unless
    given) is the smallest length at which ``Ai(L + c)`` has decayed by
    ``sqrt(tol) * 1e-3`` from its largest value over ``[c, inf)``, and with
    ``L + c >= X_TAIL_MIN``, for every ``c`` in ``[c_min, c_max]`` (for large ``c``
    the decay length is ``~ 1/sqrt(c)``: a boundary layer, and ``L`` is short).
    ``N`` is the smallest even degree whose interpolant of ``Ai(S + c)`` on
    ``[0, L]`` has a coefficient tail below ``tol / 100``, plus 50% for the
    nonlinear profiles; and at least the degree that resolves the boundary layer
    ``exp(-kappa S)`` of the linearised meniscus condition to ``KAPPA_TAIL`` (see
    :func:`kappa_range`).

    Returns
    -------
    N : int
    L : float
    """
    _check_c(c_min, c_max, kappa)
    if L is None:
        L = domain_length(c_min, c_max, tol)
    N, Nk = minimal_N(c_min, c_max, tol, basis, L, kappa, N_max)
    return max(min(N_max, int(math.ceil(N * 1.5 / 2) * 2)), Nk), L


@lru_cache(maxsize=1)
def airy_a1p():
    """The first zero of ``Ai'``, ``a1' = -1.0188``."""
    from scipy import special
    return float(special.ai_zeros(1)[1][0])
