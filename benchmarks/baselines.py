"""Baselines for the work-precision benchmark: what a SciPy user writes first.

The plate of docs/model.md, written here from that statement of the model alone (nothing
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
   far-end residual ``Phi'(L) - q(L + c) Phi(L)``. That residual measures the growing
   mode ``Bi`` at ``L``; off the root the growing mode saturates (``|Phi(L)| = O(1)``,
   the nonlinearity caps it), so the residual is a smoothed step in ``p`` whose linear
   part is only ~``exp(-(4/3)((L+c)**1.5 - c**1.5))`` wide: brentq essentially
   bisects (~25 IVP solves per point). This is the ill-conditioning of shooting
   on the Airy problem; the root itself is still found to ~rtol.

Branch points (works b and c) are located by both baselines in the same way:
on the straight plate ``Phi = 0`` the linearised problem is

    v'' = (S + c0) v,   v'(0) = T0 G'(0) v(0),   v'(L) = q(L + c0) v(L),
    c0 = 2 S0 cos(theta_e),   G'(0) = -2 sin(theta_e) cos(pi/4 - theta_e/2)

(``G'(0)`` by differentiating the small-``p`` form of ``G`` by hand: ``dZ = 2 p
cos(pi/4 - theta_e/2) + O(p**3)``, the pressure term is ``O(p|p|)``; a finite
difference would be off by ``O(h)`` because of that ``p|p|`` term). A branch
point is a parameter value where this has a nontrivial solution:

* solve_bvp, work (b): an eigenvalue BVP with ``T0`` the unknown parameter,
  normalisation ``v(0) = 1``. Work (c): for each ``S0`` the BVP ``v(0) = 1``,
  Airy tail at ``L``, and the onset function ``f(S0) = v'(0) - T0 G'(0)``,
  scanned on a grid (continuation: previous solution as the guess) and polished
  with brentq, every evaluation one solve_bvp call. (Normalising at the far end
  instead, ``v(L) = 1``, avoids the poles of ``f`` but asks solve_bvp for
  relative accuracy over 15 decades of ``v``: it then stalls at tol = 1e-8.)
* shooting: integrate ``v(0) = 1, v'(0) = T0 G'(0)`` to ``L`` and brentq on the
  far-end residual, in ``T0`` (b) or in ``S0`` after a grid scan (c).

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
    """Meniscus torque of docs/model.md (errata 1 applied), scalar."""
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


def bvp_trace(T0s, tol, phi0_guess=0.05, L=L_SCENE, n_mesh=30, max_nodes=200000, mesh="fresh",
              time_limit=None, **scene):
    """Natural-parameter continuation of the bent branch with solve_bvp over ``T0s`` (ascending).

    The first point starts from the straight plate's neutral mode ``phi0_guess Ai(S + c)/Ai(c)``
    on ``n_mesh`` uniform nodes; every later one from the previous solution:

    * ``mesh="fresh"``: the previous solution (its C1 interpolant ``sol.sol``) on the
      ``n_mesh`` starting nodes, so that solve_bvp refines from a coarse mesh at every step;
    * ``mesh="reuse"``: the previous solution on its own final mesh (``sol.x, sol.y``), the
      first thing one writes. solve_bvp only ever inserts nodes, and the mesh balloons
      (see work_precision.py's results).

    A point is a failure if solve_bvp reports failure or if it fell onto the straight plate.
    The continuation goes on after a failure (from the last good solution). ``time_limit``
    (s): the remaining points are marked failed ("time limit") once it is exceeded.
    """
    sc = dict(SCENE)
    sc.update(scene)
    prob = PlateBVP(sc["S0"], sc["theta_e"], sc["dtheta"], L)
    x0 = np.linspace(0.0, L, n_mesh)
    c = prob.c(phi0_guess)
    phi = airy_mode(x0, c, phi0_guess)
    x, y = x0, np.vstack((phi, np.gradient(phi, x0)))
    pv = np.array([phi0_guess])
    out = {"phi0": [], "status": [], "nodes": [], "message": []}
    t = time.perf_counter()
    for T0 in T0s:
        if time_limit is not None and time.perf_counter() - t > time_limit:
            out["phi0"].append(float("nan"))
            out["status"].append(-1)
            out["nodes"].append(0)
            out["message"].append("time limit")
            continue
        prob.T0 = T0
        sol = solve_bvp(prob.fun, prob.bc, x, y, p=pv, fun_jac=prob.fun_jac, bc_jac=prob.bc_jac,
                        tol=tol, bc_tol=tol, max_nodes=max_nodes)
        ok = sol.status == 0 and abs(sol.p[0]) > 1e-6
        out["phi0"].append(float(sol.p[0]) if ok else float("nan"))
        out["status"].append(int(sol.status))
        out["nodes"].append(int(sol.x.size))
        out["message"].append(sol.message if sol.status else ("" if ok else "fell onto the straight plate"))
        if ok:
            pv = sol.p
            if mesh == "fresh":
                x, y = x0, sol.sol(x0)
            else:
                x, y = sol.x, sol.y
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
    return dph - airy_q(L + c) * ph


def shoot_point(T0, bracket, rtol, L=L_SCENE, **scene):
    """Phi(0) of the bent solution at ``T0``: widen ``bracket`` (kept > 0) to a sign change, brentq.

    brentq's ``xtol = rtol / 100``: the residual is noisy at the integrator's error level (the
    adaptive step sequence changes with ``p``) and a tighter xtol only buys bisection steps on
    that noise.
    Returns ``(phi0, number of IVP solves)``.
    """
    sc = dict(SCENE)
    sc.update(scene)
    counter = [0]
    f = lambda p: _shoot_residual(p, T0, sc["S0"], sc["theta_e"], sc["dtheta"], L, rtol, counter)
    a, b = bracket
    fa, fb = f(a), f(b)
    while fa * fb > 0:
        w = b - a
        if b < 1.4:
            b = min(1.4, b + w)
            fb = f(b)
        if fa * fb > 0 and a > 1e-3:
            a = max(1e-3, a - w)
            fa = f(a)
        if fa * fb > 0 and a <= 1e-3 and b >= 1.4:
            raise RuntimeError("no bracket for the bent solution")
    p = optimize.brentq(f, a, b, xtol=max(1e-15, rtol / 100), rtol=4 * np.finfo(float).eps, maxiter=200)
    return p, counter[0]


def shoot_trace(T0s, rtol, L=L_SCENE, **scene):
    """Bent branch by shooting over ``T0s`` (ascending).

    First point: brentq on ``[1e-3, 1.4]`` (``p = 0``, the straight plate, is the other root).
    Later points: a bracket of half-width ``0.3 |dp| + 1e-4`` around the linear extrapolation
    of the last two roots, widened until the residual changes sign.
    """
    out = {"phi0": [], "ivp_calls": [], "message": []}
    prev = []
    t = time.perf_counter()
    for T0 in T0s:
        if not prev:
            br = (1e-3, 1.4)
        else:
            dp = prev[-1] - prev[-2] if len(prev) > 1 else 0.05
            g = prev[-1] + dp
            w = 0.3 * abs(dp) + 1e-4
            br = (max(1e-3, g - w), min(1.4, g + w))
        try:
            p, n = shoot_point(T0, br, rtol, L, **scene)
            out["phi0"].append(float(p))
            out["ivp_calls"].append(n)
            out["message"].append("")
            prev.append(p)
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


def _bvp_linear(c0, L, x, y, tol, max_nodes):
    """v'' = (S + c0) v on [0, L], v(0) = 1, v'(L) = q(L + c0) v(L), by solve_bvp."""
    q = airy_q(L + c0)
    fun = lambda x, y: np.vstack((y[1], (x + c0) * y[0]))

    def fun_jac(x, y):
        dfdy = np.zeros((2, 2, x.size))
        dfdy[0, 1] = 1.0
        dfdy[1, 0] = x + c0
        return dfdy

    bc = lambda ya, yb: np.array([ya[0] - 1.0, yb[1] - q * yb[0]])
    bc_jac = lambda ya, yb: (np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 0.0], [-q, 1.0]]))
    return solve_bvp(fun, bc, x, y, fun_jac=fun_jac, bc_jac=bc_jac, tol=tol, bc_tol=tol, max_nodes=max_nodes)


def bvp_bp_S0(tol, T0=0.25, theta_e=2 * math.pi / 3, S0_max=8.0, n_scan=81, L=L_BUCKLING, n_mesh=40,
              max_nodes=200000, time_limit=None):
    """Work (c) with solve_bvp: grid scan + brentq of the onset function in S0.

    For each ``S0`` the linear BVP ``v(0) = 1``, Airy tail at ``L`` is solved (continuation
    along the scan: previous solution and mesh as the guess; brentq evaluations start from
    the solution at the left end of their bracket) and ``f(S0) = v'(0) - T0 G'(0)``.
    ``f`` has poles where ``Ai(c0) = 0`` (no solution with ``v(0) = 1``): it increases between
    them (``d(Ai'/Ai)/dc = c - q**2 < 0``, ``c0 = -S0``), so a sign change from + to - is a
    pole and is skipped.
    ``time_limit`` (s): give up (``success = False``, ``message = "time limit"``) once exceeded.
    """
    g0 = dG0(theta_e)
    calls, fails = [0], [0]
    t = time.perf_counter()

    class TimeUp(Exception):
        pass

    def f(S0, x, y):
        if time_limit is not None and time.perf_counter() - t > time_limit:
            raise TimeUp
        sol = _bvp_linear(2 * S0 * math.cos(theta_e), L, x, y, tol, max_nodes)
        calls[0] += 1
        fails[0] += sol.status != 0
        return sol.y[1, 0] - T0 * g0, sol

    grid = np.linspace(0.0, S0_max, n_scan)
    x = np.linspace(0.0, L, n_mesh)
    y = np.vstack((np.exp(-x), -np.exp(-x)))
    vals, sols, roots, msg = [], [], [], ""
    try:
        for s in grid:
            fv, sol = f(s, x, y)
            x, y = sol.x, sol.y
            vals.append(fv)
            sols.append((sol.x, sol.y))
        for i in range(n_scan - 1):
            if vals[i] < 0 < vals[i + 1]:
                xg, yg = sols[i]
                roots.append(optimize.brentq(lambda s: f(s, xg, yg)[0], grid[i], grid[i + 1],
                                             xtol=1e-15, rtol=4 * np.finfo(float).eps,
                                             maxiter=100))
    except TimeUp:
        msg = "time limit"
    dt = time.perf_counter() - t
    if fails[0]:
        msg = (msg + "; " if msg else "") + f"{fails[0]} of {calls[0]} solve_bvp calls failed"
    return {"values": roots, "time": dt, "success": fails[0] == 0 and not msg, "bvp_calls": calls[0],
            "bvp_failures": fails[0], "n": len(roots), "message": msg}


# ----------------------------------------------------------------------------- branch points: shooting

def _shoot_linear(c0, a0, L, rtol):
    """Far-end residual of v(0) = 1, v'(0) = a0 on v'' = (S + c0) v (raw, see _shoot_residual)."""
    sol = solve_ivp(lambda s, y: (y[1], (s + c0) * y[0]), (0.0, L), (1.0, a0), method="DOP853",
                    rtol=rtol, atol=rtol)
    if sol.status != 0:
        raise RuntimeError(sol.message)
    v, dv = sol.y[0, -1], sol.y[1, -1]
    return dv - airy_q(L + c0) * v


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
        r = optimize.brentq(f, *T0_bracket, xtol=max(1e-15, rtol / 100), rtol=4 * np.finfo(float).eps,
                            maxiter=200)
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
    roots = [optimize.brentq(f, grid[i], grid[i + 1], xtol=max(1e-15, rtol / 100), rtol=4 * np.finfo(float).eps,
                             maxiter=100)
             for i in range(n_scan - 1) if vals[i] * vals[i + 1] < 0]
    return {"values": roots, "time": time.perf_counter() - t, "success": True, "ivp_calls": n[0],
            "n": len(roots)}
