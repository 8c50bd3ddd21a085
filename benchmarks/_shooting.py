"""An independent solver of the plate (MODEL.md) by shooting, for benchmarks' truth.

Nothing here comes from the package's discretisations: the bulk equation

    Phi'' = (S + c) sin Phi,   c = S0 (cos theta_L + cos theta_R) / cos p,   p = Phi(0)

is integrated with ``scipy.integrate.solve_ivp`` (DOP853) *backward*, from a far
point ``S_far`` where ``Phi`` is so small that the equation is linear and the
decaying solution is ``a Ai(S + c)``, to ``S = 0`` (backward, the decaying solution
grows and the growing one decays: the integration is stable). The two conditions at
``S = 0`` are

    Phi(0; a, p, q) = p,        Phi'(0; a, p, q) = T0 G(p)

with ``G`` the meniscus torque of MODEL.md, written here again (not imported).
The derivatives in ``a``, ``p`` and the parameter ``q`` (``S0`` or ``T0``) come from
the variational equations, integrated with the state, so Newton is exact-Jacobian.

* :func:`solve_phi0`: at fixed parameters, ``(a, p)`` -> the true ``Phi(0)``;
* :func:`solve_param`: at fixed ``p = Phi(0)``, ``(a, q)`` -> the true parameter;
* :func:`fold_param`: the extremum of the true ``q`` along ``p`` (a fold);
* :func:`onset_root`: a root of MODEL.md's exact onset equation in ``q`` (the
  straight plate's branch points), no shooting at all.

``S_far`` is chosen so that the linear tail has decayed by ``exp(-decay)`` from its
turning point (or from ``S = 0`` where ``c > 0``); the truth's uncertainty is
measured by solving again with a larger ``decay`` and another ``rtol``
(:func:`truth`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, special
from scipy.integrate import solve_ivp

RTOL = 3e-14
ATOL = 1e-60
DECAY = 30.0
_DEBUG = False


# -- the meniscus, written out from MODEL.md ------------------------------------

def Z(a):
    """Signed meniscus rise ``2 sin(pi/4 - a/2)``."""
    return 2.0 * math.sin(math.pi / 4 - a / 2)


def G(p, theta_e, dtheta):
    """The meniscus torque ``G(p)`` (MODEL.md, errata 1 applied). ``dZ = ZL - ZR`` is
    taken in product form, ``4 cos(pi/4 - theta_e/2) sin((dtheta + 2 p)/4)`` (the same
    number, without the cancellation of the difference near ``dZ = 0``)."""
    tl, tr = theta_e - dtheta / 2, theta_e + dtheta / 2
    k = math.cos(p)
    ZL, ZR = Z(tl - p), Z(tr + p)
    dZ = 4.0 * math.cos(math.pi / 4 - theta_e / 2) * math.sin((dtheta + 2 * p) / 4)
    if dZ >= 0:
        return -dZ * math.sin(tr) / k + (ZL + 2 * ZR) * dZ**2 / (6 * k**2)
    return -dZ * math.sin(tl) / k - (2 * ZL + ZR) * dZ**2 / (6 * k**2)


def dG(p, theta_e, dtheta):
    """``G'(p)`` by a one-sided difference on the side of ``dZ``'s sign at ``p`` (``G'``
    jumps where ``dZ = 0``, at ``p = -dtheta/2``); only Newton's Jacobian uses it."""
    h = 1e-7
    s = 1.0 if p >= -dtheta / 2 else -1.0
    return (G(p + s * h, theta_e, dtheta) - G(p, theta_e, dtheta)) / (s * h)


def ccoef(S0, theta_e, dtheta):
    """``C`` with ``c = S0 C / cos p``."""
    return math.cos(theta_e - dtheta / 2) + math.cos(theta_e + dtheta / 2)


# -- the Airy tail --------------------------------------------------------------

def _zeta(x):
    return 2.0 / 3.0 * x**1.5


def s_far(c, decay=DECAY):
    """The start of the backward integration: ``x = S_far + c`` with
    ``zeta(x) - zeta(max(c, 0)) = decay`` (the tail has decayed by ``exp(-decay)``
    from the turning point, or from ``S = 0`` when ``c > 0``), and ``x >= 8``."""
    z = _zeta(max(c, 0.0)) + decay
    x = (1.5 * z) ** (2.0 / 3.0)
    x = max(x, 8.0)
    return max(x - c, 1e-3), x


class Shooter:
    """The plate at ``(T0, S0, theta_e, dtheta)``, the parameter ``q`` (``"S0"`` or
    ``"T0"``) in which derivatives are taken, and a fixed ``S_far`` (set by
    :meth:`set_far` from a guess of ``p``)."""

    def __init__(self, T0, S0, theta_e, dtheta, q="S0", rtol=RTOL, decay=DECAY):
        self.T0, self.S0, self.th, self.dth = float(T0), float(S0), float(theta_e), float(dtheta)
        if q not in ("S0", "T0"):
            raise ValueError(f"q must be S0 or T0, got {q!r}")
        self.q = q
        self.rtol, self.decay = rtol, decay
        self.C = ccoef(self.S0, self.th, self.dth)
        self.S_far = None
        self.nfev = 0

    def with_q(self, v):
        setattr(self, self.q, float(v))
        return self

    def c(self, p):
        return self.S0 * self.C / math.cos(p)

    def set_far(self, p):
        self.S_far, self.x_ref = s_far(self.c(p), self.decay)
        self.z_ref = _zeta(self.x_ref)

    def _tail(self, x):
        """``A(x), A'(x)``: ``exp(-decay) Ai(x) / Ai(x_ref)``, without underflow."""
        ai, aip, _, _ = special.airye(x)
        ai0 = special.airye(self.x_ref)[0]
        f = math.exp(-self.decay - (_zeta(x) - self.z_ref))
        return ai / ai0 * f, aip / ai0 * f

    def integrate(self, a, p, dense=False):
        """``y(0)``: ``[Phi, Phi', Phi_a, Phi'_a, Phi_p, Phi'_p, Phi_q, Phi'_q]`` at ``S = 0``."""
        if self.S_far is None:
            self.set_far(p)
        c = self.c(p)
        cp = self.S0 * self.C * math.sin(p) / math.cos(p) ** 2          # dc/dp
        cq = self.C / math.cos(p) if self.q == "S0" else 0.0          # dc/dq
        x = self.S_far + c
        A, Ap = self._tail(x)
        y0 = np.array([a * A, a * Ap, A, Ap, a * Ap * cp, a * x * A * cp, a * Ap * cq, a * x * A * cq])

        def f(S, y):
            k = S + c
            s, co = math.sin(y[0]), math.cos(y[0])
            kc = k * co
            return [y[1], k * s, y[3], kc * y[2], y[5], kc * y[4] + cp * s, y[7], kc * y[6] + cq * s]

        sol = solve_ivp(f, (self.S_far, 0.0), y0, method="DOP853", rtol=self.rtol, atol=ATOL,
                        dense_output=dense)
        self.nfev += sol.nfev
        if not sol.success:
            raise ArithmeticError(f"solve_ivp failed: {sol.message}")
        return (sol.y[:, -1], sol) if dense else sol.y[:, -1]

    def residual(self, a, p):
        """``F = (Phi(0) - p, Phi'(0) - T0 G(p))`` and its derivatives in ``a``, ``p``, ``q``."""
        y = self.integrate(a, p)
        F = np.array([y[0] - p, y[1] - self.T0 * G(p, self.th, self.dth)])
        Fa = np.array([y[2], y[3]])
        Fp = np.array([y[4] - 1.0, y[5] - self.T0 * dG(p, self.th, self.dth)])
        Fq = np.array([y[6], y[7] - (G(p, self.th, self.dth) if self.q == "T0" else 0.0)])
        return F, Fa, Fp, Fq

    def amplitude_from_tail(self, S_t, phi_t, p):
        """``a`` such that ``a A(S_t + c(p)) = phi_t``: the amplitude of a solution known
        (e.g. stored by another solver) to be ``phi_t`` at ``S_t`` on its linear tail."""
        if self.S_far is None:
            self.set_far(p)
        A, _ = self._tail(S_t + self.c(p))
        return phi_t / A

    def amplitude_guess(self, p, a_guess=None):
        """``a`` with ``Phi(0) = p`` (Newton in ``a`` alone, from the linear tail's
        estimate or ``a_guess``, each step kept within a factor 3 of ``a``)."""
        if p == 0.0:
            return 0.0
        if a_guess is None:
            eps = 1e-8
            y = self.integrate(eps, p)
            a = p * eps / y[0]
        else:
            a = a_guess
        for _ in range(60):
            y = self.integrate(a, p)
            if y[2] == 0:
                break
            a_new = a - (y[0] - p) / y[2]
            r = a_new / a
            if not r > 0:
                r = 1 / 3
            a_new = a * min(3.0, max(1 / 3, r))
            if abs(a_new - a) <= 1e-14 * abs(a):
                return a_new
            a = a_new
        return a


def _newton(fun, z, tol=4e-15, max_iter=40):
    """Newton on ``fun(z) -> (F, J)`` with a backtracking line search while the steps
    are large; converged when a step is below ``tol`` relative to its own component
    (the amplitude ``a`` and ``p`` can be tiny: no absolute floor). Within the last
    digits (steps below 1e-9) ``F`` is rounding noise: the iterate of smallest
    ``|F|`` is returned once a step no longer lowers it."""
    F, J = fun(z)
    nf = float(np.linalg.norm(F))
    best = (nf, z)
    for it in range(max_iter):
        dz = np.linalg.solve(J, -F)
        lam = 1.0
        small = float(np.max(np.abs(dz) / np.maximum(np.abs(z), 1e-300))) < 1e-9
        while True:
            zn = z + lam * dz
            try:
                Fn, Jn = fun(zn)
                nn = float(np.linalg.norm(Fn))
            except (ArithmeticError, ValueError, FloatingPointError, TypeError):
                nn = math.inf
            if nn < nf or small or lam < 1e-4 or nn == 0.0:
                break
            lam *= 0.5
        if not math.isfinite(nn):
            raise ArithmeticError("Newton: the shooting failed along the step")
        rel = float(np.max(np.abs(lam * dz) / np.maximum(np.abs(zn), 1e-300)))
        if _DEBUG:
            print("newton", it, lam, rel, nn)
        z, F, J, nf = zn, Fn, Jn, nn
        if rel <= tol or nf == 0.0:
            return z
        if small and nf >= best[0]:
            return best[1]
        if nf < best[0]:
            best = (nf, z)
    raise ArithmeticError(f"Newton: no convergence in {max_iter} iterations (|F| = {nf:.3g})")


def _start_amplitude(sh, p, a_guess, tail):
    if a_guess is not None:
        return a_guess
    if tail is not None:
        return sh.amplitude_from_tail(tail[0], tail[1], p)
    return sh.amplitude_guess(p)


def solve_phi0(T0, S0, theta_e, dtheta, p_guess, q="S0", rtol=RTOL, decay=DECAY, a_guess=None, tail=None):
    """The true ``Phi(0)`` at the given parameters, from ``p_guess``; the amplitude from
    ``a_guess``, else from a point ``tail = (S, Phi(S))`` of the linear tail, else by
    :meth:`Shooter.amplitude_guess`. Returns ``(p, a, shooter)``."""
    sh = Shooter(T0, S0, theta_e, dtheta, q, rtol, decay)
    sh.set_far(p_guess)
    a0 = _start_amplitude(sh, p_guess, a_guess, tail)

    def fun(z):
        F, Fa, Fp, _ = sh.residual(z[0], z[1])
        return F, np.column_stack((Fa, Fp))
    a, p = _newton(fun, np.array([a0, p_guess]))
    return float(p), float(a), sh


def solve_param(T0, S0, theta_e, dtheta, p, q, q_guess=None, rtol=RTOL, decay=DECAY, a_guess=None, tail=None):
    """The true parameter ``q`` (``"S0"`` or ``"T0"``) at fixed ``Phi(0) = p``; the
    other parameters fixed, ``q``'s start from the passed value (or ``q_guess``).
    Returns ``(q, a, shooter)``."""
    sh = Shooter(T0, S0, theta_e, dtheta, q, rtol, decay)
    if q_guess is not None:
        sh.with_q(q_guess)
        sh.C = ccoef(sh.S0, sh.th, sh.dth)
    sh.set_far(p)
    a0 = _start_amplitude(sh, p, a_guess, tail)

    def fun(z):
        sh.with_q(z[1])
        F, Fa, _, Fq = sh.residual(z[0], p)
        return F, np.column_stack((Fa, Fq))
    a, v = _newton(fun, np.array([a0, getattr(sh, q)]))
    sh.with_q(v)
    return float(v), float(a), sh


def dq_dp(sh, a, p):
    """Along the true branch through ``(a, p, q)`` (``sh`` at ``q``): ``dq/dp``."""
    F, Fa, Fp, Fq = sh.residual(a, p)
    J = np.column_stack((Fa, Fq))
    return float(np.linalg.solve(J, -Fp)[1])


def fold_param(T0, S0, theta_e, dtheta, p_guess, q, rtol=RTOL, decay=DECAY, tail=None):
    """The fold nearest ``p_guess``: the extremum of the true ``q`` along ``p``.
    Returns ``(q_fold, p_fold)``."""
    base = Shooter(T0, S0, theta_e, dtheta, q, rtol, decay)
    q0 = getattr(base, q)
    state = {"a": None, "q": q0, "tail": tail}

    def g(p):
        v, a, sh = solve_param(T0, S0, theta_e, dtheta, p, q, q_guess=state["q"], rtol=rtol, decay=decay,
                               a_guess=state["a"], tail=state["tail"])
        state.update(a=a, q=v)
        return dq_dp(sh, a, p), v
    h = 1e-4 * max(abs(p_guess), 1e-3)
    p0, p1 = p_guess - h, p_guess + h
    g0, _ = g(p0)
    g1, v = g(p1)
    for _ in range(40):
        if g1 == g0:
            break
        p2 = p1 - g1 * (p1 - p0) / (g1 - g0)
        p0, g0 = p1, g1
        p1 = p2
        g1, v = g(p1)
        if abs(p1 - p0) <= 1e-12 * max(1.0, abs(p1)):
            break
    # q is stationary in p there: its error is second order in p's
    return float(v), float(p1)


# -- the straight plate's exact branch points (MODEL.md's linear theory) ----------

def onset_function(T0, S0, theta_e):
    """``2 T0 sin(theta_e) cos(pi/4 - theta_e/2) + Ai'(x) / Ai(x)``, ``x = 2 S0 cos theta_e``."""
    x = 2 * S0 * math.cos(theta_e)
    ai, aip, _, _ = special.airy(x)
    return 2 * T0 * math.sin(theta_e) * math.cos(math.pi / 4 - theta_e / 2) + aip / ai


def onset_root(T0, S0, theta_e, q, guess):
    """The root of :func:`onset_function` in ``q`` nearest ``guess`` (``T0`` is linear
    in it; ``S0`` by a bracketing search outwards from ``guess``)."""
    if q == "T0":
        x = 2 * S0 * math.cos(theta_e)
        ai, aip, _, _ = special.airy(x)
        return -aip / ai / (2 * math.sin(theta_e) * math.cos(math.pi / 4 - theta_e / 2))

    def f(s):
        return onset_function(T0, s, theta_e)
    h = 1e-6 * max(1.0, abs(guess))
    for _ in range(40):
        lo, hi = max(guess - h, 0.0), guess + h
        if f(lo) * f(hi) < 0:
            # Ai has poles of Ai'/Ai at its zeros: keep the root, not a pole
            r = optimize.brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
            if abs(f(r)) < 1e-6:
                return float(r)
        h *= 2
    raise ArithmeticError(f"no onset root near S0 = {guess}")


# -- the truth and its uncertainty ------------------------------------------------

def truth(kind, plate, q, value, phi0, tail=None,
          variants=((RTOL, DECAY), (RTOL, DECAY + 15.0), (1e-13, DECAY))):
    """The true value of one stored point, three times (the variants of ``(rtol, decay)``):
    ``kind`` is ``"phi0"`` (true ``Phi(0)`` at the stored parameter ``value``), ``"param"``
    (true parameter at the stored ``phi0``) or ``"fold"`` (the fold's parameter value).
    ``plate`` is ``(T0, S0, theta_e, dtheta)`` with ``q`` set to ``value``; ``tail``
    ``(S, Phi(S))`` a point of the stored solution on its linear tail (the start of
    the amplitude; without it, :meth:`Shooter.amplitude_guess`).
    Returns ``(truth, uncertainty)``: the first variant and the largest spread."""
    T0, S0, th, dth = plate
    out = []
    for rtol, decay in variants:
        if kind == "phi0":
            v = solve_phi0(T0, S0, th, dth, phi0, q, rtol, decay, tail=tail)[0]
        elif kind == "param":
            v = solve_param(T0, S0, th, dth, phi0, q, rtol=rtol, decay=decay, tail=tail)[0]
        elif kind == "fold":
            v = fold_param(T0, S0, th, dth, phi0, q, rtol, decay, tail=tail)[0]
        else:
            raise ValueError(kind)
        out.append(v)
    return out[0], max(abs(v - out[0]) for v in out)


def meniscus_mismatch(T0, S0, theta_e, dtheta, ps, rtol=1e-11):
    """``Phi'(0) - T0 G(p)`` for each ``p`` of ``ps``: the decaying bulk solution with
    ``Phi(0) = p`` (its amplitude by Newton in ``a`` alone, :meth:`Shooter.amplitude_guess`),
    and the meniscus condition's mismatch there. The plate's states at these parameters
    are the roots in ``p``: where the mismatch keeps one sign over a fine grid, no state
    has ``Phi(0)`` in its range (up to a pair of roots closer than the grid's spacing,
    which the smallest ``|mismatch|`` on the grid shows). NaN where the shooting fails."""
    out = []
    for p in ps:
        sh = Shooter(T0, S0, theta_e, dtheta, "S0", rtol)
        sh.set_far(p)
        try:
            a = sh.amplitude_guess(p)
            y = sh.integrate(a, p)
            out.append(float(y[1] - T0 * G(p, theta_e, dtheta)) if abs(y[0] - p) <= 1e-9 * max(abs(p), 1e-3)
                       else math.nan)
        except (ArithmeticError, ValueError, FloatingPointError):
            out.append(math.nan)
    return np.array(out)
