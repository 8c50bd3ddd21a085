"""Codimension two: a branch point of a trivial branch, or a fold of any branch,
continued in a second parameter.

On a trivial branch ``x = x*`` (for the plate: the straight plate, ``Phi = 0``
for every parameter) a branch point is where ``Jx(x*, p)`` is singular. With the
null vector ``v`` and the first parameter ``lam1`` as unknowns,

    Jx(x*, p(lam1, lam2)) v = 0,      l . v = 1,

is a regular system of ``n + 1`` equations in ``n + 1`` unknowns at a simple
branch point, and its solutions form a curve in the second parameter ``lam2``:
the onset curve. It is continued by the same Keller method as any branch
(:class:`~elastobif.core.continuation.Continuation`), with ``(v, lam1)`` as the
state and ``lam2`` as the continued parameter. The normalisation ``l = W v0``
keeps ``v`` near the first null vector's scale.

A fold (limit point) of any branch ``x(lam1)`` is where ``Jx(x, p)`` is singular
on the branch itself. With the state, the null vector and ``lam1`` as unknowns,

    r(x, p) = 0,      Jx(x, p) v = 0,      l . v = 1,

is ``2 n + 1`` equations in ``2 n + 1`` unknowns (:func:`fold_system`), regular at
a fold where ``w . r_lam1 != 0`` (``w`` the left null vector: ``J_lam1`` is not in
the range of ``Jx``) and ``w . r_xx[v, v] != 0`` (the fold is quadratic). Its
solutions form the fold curve in ``lam2``. Where either of those two numbers
vanishes, at a branch point of the one-parameter problem or at a cusp, the
Jacobian of the fold system in ``(x, v, lam1)`` is singular and the curve turns
in ``lam2``: its continuation sees a fold of its own, and
:func:`continue_fold` ends the curve there, naming which of the two it is.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Optional

import casadi as ca
import numpy as np

from .bvp import BVPSystem, CompiledBVP
from .continuation import Continuation
from .newton import lu_factor, lu_solve

log = logging.getLogger(__name__)


def trivial_branch_point_system(x, p, r, x_star, k1, weights, v0, param_names=(), name="bp2", linear=None):
    """The augmented system of a branch point on the trivial branch ``x = x_star``.

    Parameters
    ----------
    x, p, r : casadi.SX
        State, parameters and residual of the original problem.
    x_star : ndarray, shape (n,)
        The trivial solution (valid for every parameter).
    k1 : int
        Index of the parameter that becomes an unknown.
    weights : ndarray, shape (n,)
        Inner-product weights of the state.
    v0 : ndarray, shape (n,)
        A null vector at the start, normalised so that ``sum(weights v0**2) = 1``.
    param_names : tuple of str
        Names of the entries of ``p``.
    linear : ndarray, shape (n, n), optional
        Constant part ``A`` of the residual ``A @ x + r`` (see
        :class:`~elastobif.core.bvp.CompiledBVP`); it stays a constant block of
        the augmented system, ``[[A, 0], [l, 0]]``.

    Returns
    -------
    BVPSystem
        State ``(v, lam1)``; the monitored component is ``lam1`` (so that the
        continuation can keep it inside its physical range).
    """
    n = x.numel()
    v = ca.SX.sym("v", n)
    lam1 = ca.SX.sym("lam1")
    J = ca.jacobian(r, x)
    p_used = ca.vertcat(*[lam1 if i == k1 else p[i] for i in range(p.numel())])
    J = ca.substitute(J, ca.vertcat(x, p), ca.vertcat(ca.DM(x_star), p_used))
    ell = np.asarray(weights, dtype=float) * np.asarray(v0, dtype=float)
    z = ca.vertcat(v, lam1)
    if linear is None:
        g = ca.vertcat(ca.mtimes(J, v), ca.dot(ca.DM(ell), v) - 1.0)
        compiled = CompiledBVP(z, p, g, name=name)
    else:
        # the augmented residual [A v + J_g v; l.v - 1]: [[A, 0], [l, 0]] is constant
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = linear
        A[n, :n] = ell
        g = ca.vertcat(ca.mtimes(J, v), -1.0)
        compiled = CompiledBVP(z, p, g, name=name, linear=A)
    w = np.append(np.asarray(weights, dtype=float), 1.0)
    return BVPSystem(compiled, w, np.zeros(n + 1), tuple(param_names), check=None, monitor=n,
                     certify_crossings=False)


# --------------------------------------------------------------------------
# folds


def _unit_null(M):
    """Unit null vector of the nearly singular ``M`` (inverse iteration on its LU,
    as :func:`elastobif.core.switching.null_vector`) and ``|M v| / |M|``."""
    v = np.cos(np.arange(M.shape[0]) + 0.5)
    norm = float(np.linalg.norm(M))
    if norm == 0.0:
        # every vector is a null vector of the zero matrix
        return v / np.linalg.norm(v), 0.0
    LU, piv = lu_factor(np.array(M, order="F"))
    d = LU.diagonal().copy()
    tiny = np.finfo(float).eps * float(np.abs(d).max())
    d[np.abs(d) < tiny] = tiny
    np.fill_diagonal(LU, d)
    for _ in range(3):
        v = lu_solve((LU, piv), v)
        v /= np.linalg.norm(v)
    return v, float(np.linalg.norm(M @ v) / norm)


@dataclass
class FoldSystem:
    """The fold system of :func:`fold_system` and what judges its points.

    Attributes
    ----------
    system : BVPSystem
        State ``z = (x, v, lam1)``, ``2 n + 1`` unknowns; the monitored component
        is ``lam1`` (index ``2 n``).
    n : int
        Size of the original state ``x``.
    k1 : int
        Index of the parameter ``lam1`` in ``p``.
    compiled : CompiledBVP
        The original residual ``r(x, p)`` (for the test functions and re-checks).
    """

    system: BVPSystem
    n: int
    k1: int
    compiled: CompiledBVP
    #: ``r_xx[v, v]`` of the original residual, a Function of ``(x, p, v)``
    second: Optional[ca.Function] = field(repr=False, default=None)

    def split(self, z):
        """``(x, v, lam1)`` of a state ``z`` of the fold system."""
        n = self.n
        return z[:n], z[n:2 * n], float(z[2 * n])

    def params(self, p, lam1):
        """The original problem's parameters at a point: ``p`` with ``lam1`` in place."""
        q = np.array(p, dtype=float)
        q[self.k1] = lam1
        return q


def fold_system(x, p, r, k1, weights, v0, param_names=(), name="lp2", linear=None, check=None, resolved=None):
    """The augmented system of a fold (limit point) of any branch of ``r(x, p) = 0``.

    Parameters
    ----------
    x, p, r : casadi.SX
        State, parameters and residual of the original problem (with ``linear``,
        the residual's part beyond ``linear @ x``).
    k1 : int
        Index of the parameter that becomes an unknown (the one the fold is a
        fold in).
    weights : ndarray, shape (n,)
        Inner-product weights of the state.
    v0 : ndarray, shape (n,)
        A null vector of ``Jx`` at the start, normalised so that
        ``sum(weights v0**2) = 1``; the normalisation is ``l . v = 1`` with
        ``l = weights * v0``.
    param_names : tuple of str
        Names of the entries of ``p``.
    linear : ndarray, shape (n, n), optional
        Constant part ``A`` of the residual ``A @ x + r``. It stays a constant
        block of the fold system, ``[[A, 0, 0], [0, A, 0], [0, l, 0]]``, so that
        only the nonlinear part ``[g, dg/dx v, -1]`` is a CasADi graph.
    check : callable(x) -> str or None, optional
        The original problem's domain check, applied to the state part.
    resolved : callable(x, p) -> str or None, optional
        The original problem's resolution check, applied to ``(x, p)`` with
        ``lam1`` in place.

    Returns
    -------
    FoldSystem

    Notes
    -----
    With ``J = A + dg/dx`` the equations are

        A x + g(x, p) = 0,      A v + (dg/dx)(x, p) v = 0,      l . v - 1 = 0,

    in the unknowns ``(x, v, lam1 = p[k1])``. ``(dg/dx) v`` is CasADi's
    directional derivative (``jtimes``), so the Jacobian of the fold system,
    which contains the second derivatives ``g_xx[v, .]`` and ``g_x lam1 v``, is
    exact.
    """
    n = x.numel()
    v = ca.SX.sym("v", n)
    lam1 = ca.SX.sym("lam1")
    p_used = ca.vertcat(*[lam1 if i == k1 else p[i] for i in range(p.numel())])
    g = ca.substitute(r, p, p_used)
    gv = ca.jtimes(g, x, v)
    ell = np.asarray(weights, dtype=float) * np.asarray(v0, dtype=float)
    z = ca.vertcat(x, v, lam1)
    m = 2 * n + 1
    if linear is None:
        G = ca.vertcat(g, gv, ca.dot(ca.DM(ell), v) - 1.0)
        compiled = CompiledBVP(z, p, G, name=name)
        orig = CompiledBVP(x, p, r, name=name + "_r")
    else:
        A = np.zeros((m, m))
        A[:n, :n] = linear
        A[n:2 * n, n:2 * n] = linear
        A[2 * n, n:2 * n] = ell
        G = ca.vertcat(g, gv, ca.DM(-1.0))
        compiled = CompiledBVP(z, p, G, name=name, linear=A)
        orig = CompiledBVP(x, p, r, name=name + "_r", linear=linear)
    # r_xx[v, v] of the original residual (the linear part has none)
    second = ca.Function(name + "_rxx", [x, p, v], [ca.jtimes(ca.jtimes(r, x, v), x, v)])
    w = np.concatenate((np.asarray(weights, dtype=float), np.asarray(weights, dtype=float), [1.0]))

    chk = None if check is None else (lambda zz: check(zz[:n]))
    res = None
    if resolved is not None:
        def res(zz, pp):
            q = np.array(pp, dtype=float)
            q[k1] = zz[2 * n]
            return resolved(zz[:n], q)
    system = BVPSystem(compiled, w, np.zeros(m), tuple(param_names), check=chk, monitor=2 * n, resolved=res,
                       certify_crossings=False)
    return FoldSystem(system, n, k1, orig, second)


def fold_null_vector(compiled, x, p, weights):
    """The null vector of ``Jx(x, p)`` at a fold, ``sum(weights v**2) = 1``, its
    largest component positive (a deterministic orientation); and the relative
    residual ``|Jx v| / |Jx|`` (small at a located fold)."""
    _, Jx, _ = compiled.eval(np.asarray(x, dtype=float), np.asarray(p, dtype=float))
    v, rel = _unit_null(np.array(Jx))
    v = v / math.sqrt(float(np.sum(np.asarray(weights) * v * v)))
    if v[int(np.argmax(np.abs(v)))] < 0:
        v = -v
    return v, rel


@dataclass
class FoldResult:
    """A fold curve: points of the fold system continued in ``lam2``, in order.

    Attributes
    ----------
    points : list of ContPoint
        ``y = (x, v, lam1, lam2)``.
    end_reason : str
        The continuation's (``"stop"``, ``"window"``, ``"ds_min: ..."``, the
        monitor's reason...), or ``"cusp at ..."`` / ``"branch point at ..."``
        where the fold stops being a regular fold.
    a, b : list of float
        The test functions at every point, with ``w`` the unit left null vector
        of ``Jx`` and ``v`` the null vector (``l . v = 1``): ``a = w . r_xx[v, v]``
        vanishes at a cusp, ``b = w . r_lam1`` where ``J_lam1`` enters the range
        of ``Jx`` (a branch point of the one-parameter problem). ``w`` is
        oriented continuously along the curve (``w . r_lam1 > 0`` at the start),
        so a sign change of either is meaningful.
    notes : list of str
    """

    points: list
    end_reason: str
    a: list = field(default_factory=list)
    b: list = field(default_factory=list)
    notes: list = field(default_factory=list)


class _Stop(Exception):
    pass


def continue_fold(fs, p, k2, z0, lo, hi, stop, opts, at=(), lam1_range=None, lam1_reason=None):
    """Locate the fold near ``z0`` at ``lam2 = p[k2]`` and continue it in ``lam2``.

    Parameters
    ----------
    fs : FoldSystem
    p : ndarray, shape (m,)
        Parameters at the start (``p[k2]`` is the start value of ``lam2``).
    k2 : int
        Index of the continued parameter ``lam2``.
    z0 : ndarray, shape (2 n + 1,)
        ``(x, v, lam1)`` near a fold, with ``v`` the ``v0`` the system was built with.
    lo, hi, stop : float
        The window of ``lam2`` and the edge to go to (``lo`` or ``hi``).
    opts : ContinuationOptions
    at : sequence of float
        Values of ``lam2`` at which to store points exactly.
    lam1_range : (float, float), optional
        The curve ends where ``lam1`` leaves it (reason ``lam1_reason``);
        unbounded by default.

    Returns
    -------
    FoldResult

    Notes
    -----
    The curve ends at the first special point of its own continuation, a fold
    in ``lam2`` or a branch point of the fold system: there the Jacobian of the
    fold system in ``(x, v, lam1)`` is singular, which is a cusp (``a = 0``) or a
    branch point of the one-parameter problem (``b = 0``). The smaller of the
    two test functions there names the end. The run is cut at that point by
    raising from ``on_point`` (the continuation has no event hook that stops it).
    """
    if stop not in (lo, hi):
        raise ValueError(f"stop ({stop!r}) must be lo ({lo!r}) or hi ({hi!r})")
    p = np.array(p, dtype=float)
    cont = Continuation(fs.system, p, k2, opts)
    # the monitored component is lam1: without a range it is unbounded (the
    # continuation's default, +-phi0_max, is the plate's bound on Phi(0))
    cont.monitor_bounds = tuple(lam1_range) if lam1_range is not None else (-math.inf, math.inf)
    if lam1_range is not None:
        name1 = fs.system.param_names[fs.k1] if fs.system.param_names else "lam1"
        cont.monitor_reason = lam1_reason or f"{name1} left [{lam1_range[0]:g}, {lam1_range[1]:g}]"
    y0 = np.append(np.asarray(z0, dtype=float), p[k2])
    t0 = np.zeros_like(y0)
    t0[-1] = 1.0 if stop > p[k2] else -1.0
    first = cont.initial_point(y0, t0)
    names = fs.system.param_names
    name2 = names[k2] if names else "lam2"
    pts = [first]
    ends = []

    def on_point(q):
        pts.append(q)
        if q.kind in ("LP", "BP"):
            ends.append(q)
            raise _Stop
    try:
        res = cont.run(first, lo, hi, stop, at=at, on_point=on_point)
        end, notes = res.end_reason, list(res.notes)
    except _Stop:
        end, notes = "", list(cont.notes)
    out = FoldResult(pts, end, notes=notes)
    w_ref = None
    for q in pts:
        a, b, w_ref = _tests(fs, q, cont, w_ref)
        out.a.append(a)
        out.b.append(b)
    if ends:
        q = ends[0]
        # which of the two went to zero, relative to its size at the start
        ra = abs(out.a[-1]) / max(abs(out.a[0]), np.finfo(float).tiny)
        rb = abs(out.b[-1]) / max(abs(out.b[0]), np.finfo(float).tiny)
        kind = "cusp" if ra <= rb else "branch point"
        name1 = names[fs.k1] if names else "lam1"
        out.end_reason = (f"{kind} at {name2} = {q.lam:.10g}, {name1} = {q.y[-2]:.10g} "
                          f"(test functions a = {out.a[-1]:.2e}, b = {out.b[-1]:.2e})")
        q.kind = "CP" if kind == "cusp" else "BP"
    log.info("fold curve in %s: %d points, ended: %s", name2, len(pts), out.end_reason)
    return out


def _tests(fs, q, cont, w_ref):
    """``(a, b, w)`` at the point ``q`` (see :class:`FoldResult`), ``w`` oriented along ``w_ref``."""
    n = fs.n
    x, v = q.y[:n], q.y[n:2 * n]
    pq = fs.params(cont._params(q.lam), float(q.y[2 * n]))
    _, Jx, Jp = fs.compiled.eval(x, pq)
    Jx = np.array(Jx)
    rl = np.array(Jp[:, fs.k1])
    w, _ = _unit_null(Jx.T)
    if w_ref is not None and w @ w_ref < 0:
        w = -w
    elif w_ref is None and w @ rl < 0:
        w = -w
    rxx = np.asarray(fs.second(x, pq, v)).ravel()
    return float(w @ rxx), float(w @ rl), w
