"""Baselines for the work-precision benchmark: what a SciPy user writes first.

The plate of /work/shared/MODEL.md, written here from MODEL.md alone (nothing
is imported from elastobif, so that the baselines are an independent check of
its model code):

    Phi'' = (S + c) sin Phi,   c = S0 (cos thL + cos thR) / cos Phi(0),   0 < S < L
    Phi'(0) = T0 G(Phi(0))                          (meniscus)
    Phi'(L) = (Ai'/Ai)(L + c) Phi(L)                (linear Airy tail)

Two methods, each used for the three pieces of work of work_precision.py:

1. ``scipy.integrate.solve_bvp`` with natural-parameter continuation: the state
   is ``y = (Phi, Phi')``, the unknown parameter ``p[0] = phi0 = Phi(0)`` (so the
   right-hand side can use ``c(phi0)``) with the extra boundary condition
   ``Phi(0) - p[0] = 0``. Analytic ``fun_jac`` and ``bc_jac`` are supplied. Each
   continuation step starts from the previous solution (mesh, profile, p).
2. Shooting: ``solve_ivp`` (DOP853, ``rtol = atol``) from ``S = 0`` with
   ``Phi(0) = p, Phi'(0) = T0 G(p)`` to ``S = L``; ``brentq`` on ``p`` for the
   far-end residual ``Phi'(L) - q(L + c) Phi(L)``. The residual is divided by
   ``sqrt(Phi(L)**2 + Phi'(L)**2)`` (same sign, same roots, O(1) size): the growing
   mode ``Bi`` makes the raw residual span many decades.

Branch points (works b and c) are located by both baselines in the same way:
on the straight plate ``Phi = 0`` the linearised problem is

    v'' = (S + c0) v,   v'(0) = T0 G'(0) v(0),   v'(L) = q(L + c0) v(L),
    c0 = 2 S0 cos(theta_e),   G'(0) = -2 sin(theta_e) cos(pi/4 - theta_e/2)

(``G'(0)`` by differentiating the small-``p`` form of ``G`` by hand: ``dZ = 2 p
cos(pi/4 - theta_e/2) + O(p**3)``, the pressure term is ``O(p|p|)``; a finite
difference would be off by ``O(h)`` because of that ``p|p|`` term). A branch
point is a parameter value where this has a nontrivial solution:

* solve_bvp, work (b): an eigenvalue BVP with ``T0`` the unknown parameter,
  normalisation ``v(0) = 1``. Work (c): for each ``S0`` the BVP ``v(L) = 1,
  v'(L) = q`` (the decaying solution), and the pole-free onset function
  ``f(S0) = (v'(0) - T0 G'(0) v(0)) / |(v(0), v'(0))|``, scanned on a grid
  (continuation: previous solution as the guess) and polished with brentq,
  every evaluation one solve_bvp call.
* shooting: integrate ``v(0) = 1, v'(0) = T0 G'(0)`` to ``L`` and brentq on the
  normalised far-end residual, in ``T0`` (b) or in ``S0`` after a grid scan (c).

Note that with the exact ``Ai'/Ai`` in the far-end condition the linear problem
is exact at any ``L``: the accuracy of (b) and (c) measures the ODE/BVP solver.
``q`` is computed with ``scipy.special.airye`` (exponentially scaled Airy
functions, whose ratio is exactly ``Ai'/Ai`` and which never underflow).

All functions return plain dicts: values, timing (``time.perf_counter``), status.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy import optimize, special
from scipy.integrate import solve_bvp, solve_ivp

# default scene of work (a) and (b)
SCENE = dict(S0=10.0, theta_e=math.pi / 4, dtheta=0.0)
#: truncation length for the baselines on the default scene: c = 14.1/cos(phi0) >= 14.1,
#: Ai(L + c)/Ai(c) < 1e-10 at L = 5, so the nonlinear tail error ~ Phi(L)**3 is negligible.
L_SCENE = 5.0
#: length for work (c): c0 = -S0 down to -8, L + c0 >= 6 over the whole window
L_BUCKLING = 14.0


# ----------------------------------------------------------------------------- the model

def meniscus_rise(a):
    return 2.0 * math.sin(math.pi / 4 - a / 2)


def G(p, thL, thR):
    """Meniscus torque of MODEL.md (errata 1 applied), scalar."""
    k = math.cos(p)
    ZL = meniscus_rise(thL - p)
    ZR = meniscus_rise(thR + p)
    dZ = ZL - ZR
    if dZ >= 0:
        return -dZ * math.sin(thR) / k + (ZL + 2 * ZR) * dZ**2 / (6 * k**2)
    return -dZ * math.sin(thL) / k - (2 * ZL + ZR) * dZ**2 / (6 * k**2)


def dG(p, thL, thR, h=1e-7):
    """dG/dp by a central difference (used only in Jacobians, away from p = 0)."""
    return (G(p + h, thL, thR) - G(p - h, thL, thR)) / (2 * h)


def dG0(theta_e):
    """G'(0) for dtheta = 0, by hand (see the module docstring)."""
    return -2.0 * math.sin(theta_e) * math.cos(math.pi / 4 - theta_e / 2)


def airy_q(x):
    """Ai'(x)/Ai(x)."""
    ai, aip, _, _ = special.airye(x)
    return aip / ai


def airy_dq(x):
    """d/dx (Ai'/Ai) = x - q**2 (Riccati form of Ai'' = x Ai)."""
    q = airy_q(x)
    return x - q * q


def c_of(phi0, S0, theta_e, dtheta):
    return S0 * (math.cos(theta_e - dtheta / 2) + math.cos(theta_e + dtheta / 2)) / math.cos(phi0)


def airy_mode(S, c, amp):
    """amp * Ai(S + c)/Ai(c) (a guess: the straight plate's neutral mode)."""
    x = np.asarray(S) + c
    return amp * special.airye(x)[0] / special.airye(c)[0] * np.exp(-2 / 3 * (x**1.5 - c**1.5))


# ----------------------------------------------------------------------------- solve_bvp, nonlinear

class PlateBVP:
    """The plate as a solve_bvp problem at fixed (S0, theta_e, dtheta), parameter T0 settable."""

    def __init__(self, S0=10.0, theta_e=math.pi / 4, dtheta=0.0, L=L_SCENE):
        self.S0, self.th, self.dth, self.L = S0, theta_e, dtheta, L
        self.thL, self.thR = theta_e - dtheta / 2, theta_e + dtheta / 2
        self.T0 = 0.0

    def c(self, phi0):
        return c_of(phi0, self.S0, self.th, self.dth)

    def fun(self, x, y, p):
        c = self.c(p[0])
        return np.vstack((y[1], (x + c) * np.sin(y[0])))

    def fun_jac(self, x, y, p):
        m = x.size
        c = self.c(p[0])
        dfdy = np.zeros((2, 2, m))
        dfdy[0, 1] = 1.0
        dfdy[1, 0] = (x + c) * np.cos(y[0])
        dfdp = np.zeros((2, 1, m))
        dfdp[1, 0] = c * math.tan(p[0]) * np.sin(y[0])
        return dfdy, dfdp

    def bc(self, ya, yb, p):
        c = self.c(p[0])
        return np.array([ya[1] - self.T0 * G(p[0], self.thL, self.thR),
                         yb[1] - airy_q(self.L + c) * yb[0],
                         ya[0] - p[0]])

    def bc_jac(self, ya, yb, p):
        c = self.c(p[0])
        x = self.L + c
        dya = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
        dyb = np.array([[0.0, 0.0], [-airy_q(x), 1.0], [0.0, 0.0]])
        dp = np.array([[-self.T0 * dG(p[0], self.thL, self.thR)],
                       [-airy_dq(x) * c * math.tan(p[0]) * yb[0]],
                       [-1.0]])
        return dya, dyb, dp


def bvp_trace(T0s, tol, phi0_guess=0.05, L=L_SCENE, n_mesh=30, max_nodes=200000, **scene):
    """Natural-parameter continuation of the bent branch with solve_bvp over ``T0s`` (ascending).

    The first point starts from the straight plate's neutral mode ``phi0_guess Ai(S + c)/Ai(c)``
    on ``n_mesh`` uniform nodes; every later one from the previous solution.
    A point is a failure if solve_bvp reports failure or if it fell onto the straight plate.
    The continuation goes on after a failure (from the last good solution).
    """
    sc = dict(SCENE)
    sc.update(scene)
    prob = PlateBVP(sc["S0"], sc["theta_e"], sc["dtheta"], L)
    x = np.linspace(0.0, L, n_mesh)
    c = prob.c(phi0_guess)
    phi = airy_mode(x, c, phi0_guess)
    y = np.vstack((phi, np.gradient(phi, x)))
    pv = np.array([phi0_guess])
    out = {"phi0": [], "status": [], "nodes": [], "message": []}
    t = time.perf_counter()
    for T0 in T0s:
        prob.T0 = T0
        sol = solve_bvp(prob.fun, prob.bc, x, y, p=pv, fun_jac=prob.fun_jac, bc_jac=prob.bc_jac,
                        tol=tol, bc_tol=tol, max_nodes=max_nodes)
        ok = sol.status == 0 and abs(sol.p[0]) > 1e-6
        out["phi0"].append(float(sol.p[0]) if ok else float("nan"))
        out["status"].append(int(sol.status))
        out["nodes"].append(int(sol.x.size))
        out["message"].append(sol.message if sol.status else ("straight plate" if not ok else ""))
        if ok:
            x, y, pv = sol.x, sol.y, sol.p
    out["time"] = time.perf_counter() - t
    out["success"] = bool(np.all(np.isfinite(out["phi0"])))
    out["n"] = len(T0s)
    return out


# ----------------------------------------------------------------------------- shooting, nonlinear

def _shoot_residual(p, T0, S0, theta_e, dtheta, L, rtol, counter):
    thL, thR = theta_e - dtheta / 2, theta_e + dtheta / 2
    c = c_of(p, S0, theta_e, dtheta)

    def rhs(s, y):
        return (y[1], (s + c) * math.sin(y[0]))

    sol = solve_ivp(rhs, (0.0, L), (p, T0 * G(p, thL, thR)), method="DOP853", rtol=rtol, atol=rtol)
    counter[0] += 1
    if sol.status != 0:
        raise RuntimeError(sol.message)
    ph, dph = sol.y[0, -1], sol.y[1, -1]
    return (dph - airy_q(L + c) * ph) / math.hypot(ph, dph)


def shoot_point(T0, guess, rtol, L=L_SCENE, **scene):
    """Phi(0) of the bent solution at ``T0`` near ``guess > 0``: bracket, then brentq."""
    sc = dict(SCENE)
    sc.update(scene)
    counter = [0]
    f = lambda p: _shoot_residual(p, T0, sc["S0"], sc["theta_e"], sc["dtheta"], L, rtol, counter)
    a, b = 0.8 * guess, 1.25 * guess + 0.01
    fa, fb = f(a), f(b)
    while fa * fb > 0:
        if b < 1.4:
            b = min(1.4, b + 2 * (b - a))
            fb = f(b)
        else:
            a *= 0.5
            fa = f(a)
            if a < 1e-4:
                raise RuntimeError("no bracket for the bent solution")
    p = optimize.brentq(f, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    return p, counter[0]


def shoot_trace(T0s, rtol, phi0_guess=0.05, L=L_SCENE, **scene):
    """Bent branch by shooting over ``T0s``, the previous root as the next guess."""
    out = {"phi0": [], "ivp_calls": [], "message": []}
    g = phi0_guess
    t = time.perf_counter()
    for T0 in T0s:
        try:
            p, n = shoot_point(T0, g, rtol, L, **scene)
            out["phi0"].append(float(p))
            out["ivp_calls"].append(n)
            out["message"].append("")
            g = p
        except (RuntimeError, ValueError) as exc:
            out["phi0"].append(float("nan"))
            out["ivp_calls"].append(0)
            out["message"].append(str(exc))
    out["time"] = time.perf_counter() - t
    out["success"] = bool(np.all(np.isfinite(out["phi0"])))
    out["n"] = len(T0s)
    return out


# ----------------------------------------------------------------------------- branch points: solve_bvp

def bvp_bp_T0(tol, S0=10.0, theta_e=math.pi / 4, L=L_SCENE, n_mesh=30, T0_guess=1.0, max_nodes=200000):
    """Work (b) with solve_bvp: the linear eigen-BVP with T0 the unknown parameter, v(0) = 1."""
    c0 = 2 * S0 * math.cos(theta_e)
    g0 = dG0(theta_e)
    q = airy_q(L + c0)

    def fun(x, y, p):
        return np.vstack((y[1], (x + c0) * y[0]))

    def fun_jac(x, y, p):
        m = x.size
        dfdy = np.zeros((2, 2, m))
        dfdy[0, 1] = 1.0
        dfdy[1, 0] = x + c0
        return dfdy, np.zeros((2, 1, m))

    def bc(ya, yb, p):
        return np.array([ya[0] - 1.0, ya[1] - p[0] * g0, yb[1] - q * yb[0]])

    def bc_jac(ya, yb, p):
        return (np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]),
                np.array([[0.0, 0.0], [0.0, 0.0], [-q, 1.0]]),
                np.array([[0.0], [-g0], [0.0]]))

    x = np.linspace(0.0, L, n_mesh)
    k = math.sqrt(max(c0, 1.0))
    y = np.vstack((np.exp(-k * x), -k * np.exp(-k * x)))       # a decaying guess, not the answer
    t = time.perf_counter()
    sol = solve_bvp(fun, bc, x, y, p=[T0_guess], fun_jac=fun_jac, bc_jac=bc_jac, tol=tol, bc_tol=tol,
                    max_nodes=max_nodes)
    dt = time.perf_counter() - t
    return {"values": [float(sol.p[0])], "time": dt, "success": sol.status == 0, "status": int(sol.status),
            "message": sol.message, "nodes": int(sol.x.size), "n": 1}


class _DecayingMode:
    """v'' = (S + c0) v on [0, L] with v(L) = 1, v'(L) = q(L + c0), by solve_bvp with warm starts."""

    def __init__(self, L, tol, n_mesh=40, max_nodes=200000):
        self.L, self.tol, self.max_nodes = L, tol, max_nodes
        self.x = np.linspace(0.0, L, n_mesh)
        self.y = None
        self.calls = 0
        self.fail = 0

    def solve(self, c0, guess=None):
        q = airy_q(self.L + c0)
        fun = lambda x, y: np.vstack((y[1], (x + c0) * y[0]))

        def fun_jac(x, y):
            dfdy = np.zeros((2, 2, x.size))
            dfdy[0, 1] = 1.0
            dfdy[1, 0] = x + c0
            return dfdy

        bc = lambda ya, yb: np.array([yb[0] - 1.0, yb[1] - q])
        bc_jac = lambda ya, yb: (np.zeros((2, 2)), np.array([[1.0, 0.0], [0.0, 1.0]]))
        x, y = guess if guess is not None else (self.x, self.y)
        if y is None:
            k = math.sqrt(max(self.L + c0, 1.0))
            y = np.vstack((np.exp(k * (self.L - x)), -k * np.exp(k * (self.L - x))))
        sol = solve_bvp(fun, bc, x, y, fun_jac=fun_jac, bc_jac=bc_jac, tol=self.tol, bc_tol=self.tol,
                        max_nodes=self.max_nodes)
        self.calls += 1
        if sol.status != 0:
            self.fail += 1
        return sol


def bvp_bp_S0(tol, T0=0.25, theta_e=2 * math.pi / 3, S0_max=8.0, n_scan=81, L=L_BUCKLING):
    """Work (c) with solve_bvp: grid scan + brentq of the pole-free onset function in S0."""
    g0 = dG0(theta_e)
    mode = _DecayingMode(L, tol)
    cache = {}

    def f(S0, guess=None):
        sol = mode.solve(2 * S0 * math.cos(theta_e), guess)
        cache[S0] = (sol.x, sol.y)
        v, dv = sol.y[0, 0], sol.y[1, 0]
        return (dv - T0 * g0 * v) / math.hypot(v, dv), sol

    t = time.perf_counter()
    grid = np.linspace(0.0, S0_max, n_scan)
    vals, sols = [], []
    for s in grid:
        fv, sol = f(s)
        mode.x, mode.y = sol.x, sol.y        # continuation along the scan
        vals.append(fv)
        sols.append((sol.x, sol.y))
    roots = []
    for i in range(n_scan - 1):
        if vals[i] * vals[i + 1] < 0:
            guess = sols[i]
            roots.append(optimize.brentq(lambda s: f(s, guess)[0], grid[i], grid[i + 1],
                                         xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=100))
    dt = time.perf_counter() - t
    return {"values": roots, "time": dt, "success": mode.fail == 0, "bvp_calls": mode.calls,
            "bvp_failures": mode.fail, "n": len(roots)}


# ----------------------------------------------------------------------------- branch points: shooting

def _shoot_linear(c0, a0, L, rtol):
    """Normalised far-end residual of v(0) = 1, v'(0) = a0 on v'' = (S + c0) v."""
    sol = solve_ivp(lambda s, y: (y[1], (s + c0) * y[0]), (0.0, L), (1.0, a0), method="DOP853",
                    rtol=rtol, atol=rtol)
    if sol.status != 0:
        raise RuntimeError(sol.message)
    v, dv = sol.y[0, -1], sol.y[1, -1]
    return (dv - airy_q(L + c0) * v) / math.hypot(v, dv)


def shoot_bp_T0(rtol, S0=10.0, theta_e=math.pi / 4, L=L_SCENE, T0_bracket=(0.0, 20.0)):
    """Work (b) by shooting the linearised problem: brentq in T0 on the far-end residual."""
    c0 = 2 * S0 * math.cos(theta_e)
    g0 = dG0(theta_e)
    n = [0]

    def f(T0):
        n[0] += 1
        return _shoot_linear(c0, T0 * g0, L, rtol)

    t = time.perf_counter()
    try:
        r = optimize.brentq(f, *T0_bracket, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
        ok, msg = True, ""
    except (RuntimeError, ValueError) as exc:
        r, ok, msg = float("nan"), False, str(exc)
    return {"values": [r], "time": time.perf_counter() - t, "success": ok, "ivp_calls": n[0],
            "message": msg, "n": 1}


def shoot_bp_S0(rtol, T0=0.25, theta_e=2 * math.pi / 3, S0_max=8.0, n_scan=81, L=L_BUCKLING):
    """Work (c) by shooting: scan S0, brentq on every sign change of the far-end residual."""
    g0 = dG0(theta_e)
    n = [0]

    def f(S0):
        n[0] += 1
        return _shoot_linear(2 * S0 * math.cos(theta_e), T0 * g0, L, rtol)

    t = time.perf_counter()
    grid = np.linspace(0.0, S0_max, n_scan)
    vals = [f(s) for s in grid]
    roots = [optimize.brentq(f, grid[i], grid[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=100)
             for i in range(n_scan - 1) if vals[i] * vals[i + 1] < 0]
    return {"values": roots, "time": time.perf_counter() - t, "success": True, "ivp_calls": n[0],
            "n": len(roots)}
