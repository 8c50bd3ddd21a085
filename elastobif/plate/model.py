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
from functools import lru_cache
from dataclasses import dataclass, asdict, replace

import casadi as ca
import numpy as np
from scipy import special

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
    return ca if isinstance(x, (ca.SX, ca.MX, ca.DM)) else np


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
    if lib is ca:
        return ca.if_else(dZ >= 0, up, down)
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


def c_range(plate, param, lo, hi, phi0=0.0):
    """Smallest and largest ``c`` over the parameter window at ``Phi(0) = phi0``."""
    coords = coords_of(param)
    names = COORDS[coords]
    q = plate.coords(coords)
    P = np.array([np.full(41, float(q[n])) for n in names])
    P[names.index(param)] = np.linspace(lo, hi, 41)
    _, S0, th, dth = to_plate(P, coords)
    c = c_coefficient(S0, th, dth, phi0)
    return float(c.min()), float(c.max())


def _log_ai(x):
    """``log|Ai(x)|`` without underflow (exponentially scaled Airy for x > 0)."""
    x = np.asarray(x, dtype=float)
    pos = np.maximum(x, 0.0)
    with np.errstate(divide="ignore"):
        return np.where(x > 0, np.log(np.abs(special.airye(pos)[0])) - 2.0 / 3.0 * pos**1.5,
                        np.log(np.abs(special.airy(np.minimum(x, 0.0))[0])))


def _log_peak(c):
    """log of the largest ``|Ai|`` over ``[c, inf)`` (envelope for oscillatory c)."""
    if c >= AIRY_A1P:
        return float(_log_ai(c))
    return math.log(0.5 / math.sqrt(math.pi) * abs(c) ** -0.25 * 1.2)


@lru_cache(maxsize=256)
def choose_resolution(c_min, c_max, tol, basis="chebyshev", N_max=400):
    """``(N, L)`` for which the straight plate's neutral modes are resolved below ``tol``.

    The modes that matter near onset are ``Ai(S + c)`` (docs/model.md). ``L`` is the
    smallest length (on a grid of 0.25) at which ``Ai(L + c)`` has decayed by
    ``sqrt(tol) * 1e-3`` from its largest value over ``[c, inf)``, and with
    ``L + c >= X_TAIL_MIN``, for every ``c`` in ``[c_min, c_max]``. ``N`` is the
    smallest even degree whose interpolant of ``Ai(S + c)`` on ``[0, L]`` has a
    coefficient tail below ``tol / 100``, plus 50% for the nonlinear profiles.

    Returns
    -------
    N : int
    L : float
    """
    from ..core.basis import cached_basis

    if not (math.isfinite(c_min) and math.isfinite(c_max)):
        raise ValueError(f"c = S0 (cos theta_L + cos theta_R) / cos Phi(0) is not finite ({c_min}, {c_max})")
    if c_min < -C_MIN:
        raise ValueError(f"S0 cos(theta_e) is too negative (c = {c_min:.4g} < -{C_MIN:g}): the plate would "
                         f"oscillate over a length {-c_min:.3g} that no affordable N resolves")
    cs = np.unique(np.linspace(c_min, c_max, 9))
    log_eps = 0.5 * math.log(tol) + math.log(1e-3)
    L = 1.0
    for c in cs:
        L0 = max(X_TAIL_MIN - c, 1.0)
        target = log_eps + _log_peak(c)
        # first point of a 0.25-grid beyond L0 where Ai(L + c) has decayed enough
        # (log Ai decreases monotonically there: L + c >= X_TAIL_MIN > 0)
        grid = L0 + 0.25 * np.arange(4 * int(40 + 2 * abs(c)) + 1)
        below = np.flatnonzero(_log_ai(grid + c) <= target)
        L = max(L, float(grid[below[0]]) if below.size else float(grid[-1]))
    L = math.ceil(L * 4) / 4
    N = 16
    for c in cs:
        while N < N_max:
            b = cached_basis(basis, N, L)
            lm = _log_ai(b.S + c)
            sign = np.where(b.S + c > 0, 1.0, np.sign(special.airy(np.minimum(b.S + c, 0.0))[0]))
            mode = sign * np.exp(lm - lm.max())
            if b.tail(mode, k=2) < tol * 1e-2:
                break
            N += 4
        else:
            raise ValueError(f"no N up to {N_max} resolves the plate to tol={tol:g} at c = {c:.4g}")
    N = min(N_max, int(math.ceil(N * 1.5 / 2) * 2))
    return N, L


AIRY_A1P = float(special.ai_zeros(1)[1][0])
