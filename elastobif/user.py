"""``continuation``: a user's boundary-value problem (:class:`elastobif.BVP`) from a
start to a whole bifurcation diagram, by the same driver as the plate's ``trace``."""

from __future__ import annotations

import datetime as _dt
import logging
import math
from dataclasses import dataclass

import numpy as np

from .archive import LiveArchive
from .core.continuation import ContPoint, Continuation, ContinuationOptions
from .core.driver import start_points, trace_diagram
from .core.newton import newton
from .core.problem import BVP, discretisation
from .core.threads import single_threaded
from .diagram import Branch, Diagram, DiagramRecorder, StartPoint

log = logging.getLogger(__name__)

#: first degree tried by the automatic resolution
N_START = 16


def _real(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _next_N(N):
    """The next degree of the automatic resolution: 1.5 times, even."""
    return int(math.ceil(1.5 * N / 2) * 2)


def _start(start, params, problem):
    """``(problem, parameter values, start state or None, its discretisation, kind)``."""
    if isinstance(start, BVP):
        prob, vals, x, src, kind = start, dict(start.params), None, None, ""
    elif isinstance(start, StartPoint):
        if start.plate is not None:
            raise ValueError("a plate's point restarts with elastobif.trace, not continuation")
        prob = problem if problem is not None else start.problem
        if prob is None:
            raise ValueError(f"the point {start.label!r} comes from an archive: pass problem= (the BVP "
                             f"{start.problem_name!r} it was computed with)")
        if not isinstance(prob, BVP):
            raise ValueError(f"problem must be an elastobif.BVP, got {type(prob).__name__}")
        vals = dict(start.params)
        missing = [k for k in prob.params if k not in vals]
        if missing:
            raise ValueError(f"the point has no value of {', '.join(missing)}: not a point of this problem")
        src = discretisation(prob, start.basis, start.N)
        x = np.asarray(start.profile, dtype=float)
        if x.size != src.layout.size:
            raise ValueError(f"the point's state has {x.size} entries, the problem on N = {start.N} has "
                             f"{src.layout.size}: not a point of this problem")
        kind = start.kind
    else:
        raise ValueError(f"start must be an elastobif.BVP or a point (diag.point(label)), got {type(start).__name__}")
    for k, v in (params or {}).items():
        if k not in prob.params:
            raise ValueError(f"params: {k!r} is not a parameter of the problem ({', '.join(prob.params)})")
        vals[k] = _real(f"params[{k!r}]", v)
    return prob, vals, x, src, kind


def _guess_state(disc, guess, vals):
    if guess is None:
        return disc.state(lambda s: np.zeros((disc.layout.n, s.size)), vals)
    if not callable(guess):
        raise ValueError("guess must be callable: guess(s) -> array of shape (n, len(s))")
    try:
        return disc.state(guess, vals)
    except Exception as exc:
        raise ValueError(f"guess(s) must return an array of shape ({disc.layout.n}, len(s)): {exc}") from None


def _resolution(prob, basis, N, N_max, tol, guess, vals, x_src, src, N_first=None, singular=False):
    """The discretisation of the start and the start state on it: the user's ``N``, or
    the smallest automatic one (``N_START`` times 1.5**k) on which the start solution
    (Newton from the guess) is resolved to ``tol``."""
    pvec = np.array([vals[k] for k in prob.params])

    def state_on(d):
        if x_src is not None:
            return d.transfer(x_src, src) if (d.N != src.N or d.basis.kind != src.basis.kind) else x_src.copy()
        return _guess_state(d, guess, vals)

    if N is not None:
        d = discretisation(prob, basis, N, tol)
        return d, state_on(d)
    N = max(N_START, N_first or 0, src.N if src is not None and src.basis.kind == basis else 0)
    if singular and src is not None and src.basis.kind == basis and N == src.N and src.error(x_src) <= tol:
        # a stored fold or branch point: Newton at its fixed parameter has a singular
        # Jacobian there (start_points polishes it on the null vector's hyperplane), so
        # only its resolution is judged
        return discretisation(prob, basis, N, tol), x_src.copy()
    while True:
        d = discretisation(prob, basis, N, tol)
        x0 = state_on(d)
        res = newton(lambda x: d.compiled.eval(x, pvec)[:2], x0, tol, max_iter=60, damped=True)
        if res.success and d.error(res.y) <= tol:
            return d, x0
        if _next_N(N) > N_max:
            # the start is refined no further: start_points reports a start that does
            # not converge, and the stored points carry their error estimates
            log.warning("the start is not resolved to tol = %g by N <= %d (%s)", tol, N_max,
                        "estimate %.1e" % d.error(res.y) if res.success else res.message)
            return d, x0
        N = _next_N(N)


class _Recorder(DiagramRecorder):
    """A user problem's :class:`DiagramRecorder`: a branch holds every parameter by
    name, the problem's components, domain and monitor; a point's estimate is its
    coefficient tail (:meth:`Discretisation.error`)."""

    def __init__(self, diag, live, prob, param, vals, basis, tol, n_eigs):
        super().__init__(diag, live, tol, n_eigs)
        self.prob, self.param, self.vals, self.basis = prob, param, vals, basis

    def new_branch(self, parent, cont, first_value):
        d = cont.disc
        fixed = dict(self.vals)
        fixed[self.param] = first_value
        b = Branch(param=self.param, basis=self.basis, N=d.N, L=self.prob.length, tol=self.tol, fixed=fixed,
                   S=d.s.copy(), parent=parent, coords="", problem=self.prob.name,
                   components=self.prob.components, domain=self.prob.domain, free=self.prob.free,
                   monitor=self.prob.monitor_name)
        return self.open(b, d)

    def estimate(self, b, disc, x):
        err = disc.error(x)
        b.error_discretisation = max(b.error_discretisation, err)
        return err

    def set_resolution(self, b, disc):
        b.N, b.S = disc.N, disc.s.copy()


def _refiner(prob, basis, tol, N_max):
    """The driver's re-discretisation callback: 1.5 times ``N``, every point of the
    branch solved again on its own Keller hyperplane (regular at folds too)."""
    def refine(cn, points, why):
        d = cn.disc
        # extrapolated from the coefficients' decay at the last point, with a margin of
        # three orders for a branch that goes on getting harder (each refinement solves
        # every point of the branch again)
        N_new = d.needed_N(points[-1].y[:-1], tol)
        if N_new > N_max and d.N < N_max:
            N_new = N_max
        if N_new > N_max:
            return None, None, f"N would exceed {N_max} (N = {N_new})"
        d2 = discretisation(prob, basis, N_new, tol)
        log.info("re-discretising at %s = %.6g: N %d -> %d", cn.system.param_names[cn.k], points[-1].lam,
                 d.N, N_new)
        cn2 = Continuation(d2.system, cn.p, cn.k, cn.opts)
        cn2.disc, cn2.refine = d2, cn.refine
        moved = []
        for pt in points:
            y = np.append(d2.transfer(pt.y[:-1], d), pt.lam)
            t = np.append(d2.transfer(pt.t[:-1], d), pt.t[-1])
            t /= math.sqrt(cn2.dot(t, t))
            new, res = cn2.solve_at(y, t, cn2.row(t), cn2.row(t) @ y, eigen=False)
            if new is None and pt.kind == "BP":
                # a branch point (the first point of a branch that leaves one): the
                # hyperplane along the leaving direction is tangent to the other branch,
                # and the bordered matrix is singular there. It was accepted resolved on
                # the coarser mesh: interpolated, it stays a solution to that accuracy
                new = ContPoint(y, t, pt.det_sign, pt.logdet, pt.n_unstable, pt.eigs, pt.kind, 0)
            if new is None:
                return None, None, (f"the point at {cn.system.param_names[cn.k]} = {pt.lam:.6g} does not "
                                    f"converge on N = {N_new}: {res.message}")
            new.kind, new.n_unstable, new.eigs = pt.kind, pt.n_unstable, pt.eigs
            new.stability_note = pt.stability_note
            moved.append(new)
        return cn2, moved, ""
    return refine


@single_threaded
def continuation(start, param, stop, *, guess=None, params=None, at=(), switch=True, depth=1, tol=1e-10,
                 basis="chebyshev", N=None, N_max=400, eigen=None, ds=None, ds_min=1e-9, ds_max=None,
                 max_steps=2000, monitor_max=None, bounds=None, archive=None, progress=None, problem=None,
                 command=""):
    """Continue a boundary-value problem in ``param`` from its start value to ``stop``.

    Parameters
    ----------
    start : BVP or StartPoint
        A problem (its start values, or ``params``), or a stored point
        (``diag.point("LP1")``) to restart from, in any parameter.
    param : str
        The continued parameter (one of the problem's, not a free one).
    stop : float
        End value; a branch that gets there ends exactly on it.
    guess : callable(s) -> array, shape (n, len(s)), optional
        Start profile, polished by Newton (default zero).
    params : dict, optional
        Start values that differ from the problem's.
    at : sequence of float
        Values of ``param`` at which every branch stores a point (kind ``"AT"``).
    switch, depth
        Follow the branches leaving every branch point, to ``depth`` levels.
    tol : float
        Newton tolerance, and the target of the automatic resolution.
    basis : {"chebyshev", "legendre"}
    N : int, optional
        Polynomial degree; default automatic (from 16, times 1.5 until the start is
        resolved to ``tol``; refined along a branch up to ``N_max``). A given ``N``
        is not refined: its points are flagged where it falls short.
    eigen : bool, optional
        Stability at every stored point (default: when the problem has a mass).
    ds, ds_min, ds_max, max_steps
        Step control (see :class:`elastobif.core.continuation.ContinuationOptions`).
    monitor_max : float, optional
        A branch ends where ``|monitor|`` reaches this (a bound for branches that
        run off to infinity; default none).
    bounds : (float, float), optional
        The window of ``param`` every branch stays in (AUTO-07p's RL0, RL1); default
        from the start to ``stop`` and as far again behind the start.
    archive : path, optional
        HDF5 archive kept up to date while computing.
    progress : callable(dict), optional
    problem : BVP, optional
        The problem of a point loaded from an archive (which does not store code).

    Returns
    -------
    Diagram
        ``diag.special``, ``diag.branches[i].values``, ``.n_unstable``,
        ``.solution(j)(s)``; ``diag.point(label)`` to restart from.
    """
    prob, vals, x_src, src, kind = _start(start, params, problem)
    if param not in prob.params:
        raise ValueError(f"param must be one of {', '.join(prob.params)}, got {param!r}")
    if param in prob.free:
        raise ValueError(f"{param!r} is a free parameter (solved for): it cannot be continued")
    stop = _real("stop", stop)
    v0 = vals[param]
    if stop == v0:
        raise ValueError(f"stop ({stop!r}) equals the start value of {param}")
    at = tuple(_real("at", v) for v in at)
    if eigen is None:
        eigen = prob.has_stability
    elif eigen and not prob.has_stability:
        raise ValueError("stability of a first-order problem needs its mass: BVP(..., mass=M) with "
                         "M dy/dt = y' - fun(s, y, p)")
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise ValueError(f"depth must be a non-negative integer, got {depth!r}")
    if N is not None and (isinstance(N, bool) or int(N) != N or N < 8 or N > 1000):
        raise ValueError(f"N must be an integer from 8 to 1000, got {N!r}")
    if isinstance(N_max, bool) or not isinstance(N_max, int) or N_max < N_START:
        raise ValueError(f"N_max must be an integer >= {N_START}, got {N_max!r}")
    if monitor_max is not None:
        monitor_max = _real("monitor_max", monitor_max)
    lo, hi = min(v0, stop), max(v0, stop)
    if ds_max is None:
        ds_max = (hi - lo) / 25
    opts = ContinuationOptions(tol=tol, ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=max_steps,
                               phi0_max=monitor_max if monitor_max is not None else 1e300, dphi0_max=1e300,
                               eigen=bool(eigen))
    # a branch that turns back may go on behind the start, as far again
    back = v0 - (stop - v0)
    run_lo, run_hi = min(back, stop), max(back, stop)
    if bounds is not None:
        try:
            run_lo, run_hi = (_real("bounds", v) for v in bounds)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bounds must be a pair (lo, hi) of numbers: {exc}") from None
        if not run_lo <= min(v0, stop) <= max(v0, stop) <= run_hi or run_lo == run_hi:
            raise ValueError(f"bounds ({run_lo:g}, {run_hi:g}) must contain the start {v0:g} and the stop {stop:g}")
        # the stop is the window's edge on its side
        run_lo, run_hi = (run_lo, stop) if stop > v0 else (stop, run_hi)
    outside = [v for v in at if not run_lo <= v <= run_hi]
    if outside:
        raise ValueError(f"at value {outside[0]:g} lies outside the window [{run_lo:g}, {run_hi:g}] of {param}")
    N_first = None
    for attempt in range(3):
        diag, N_more = _run(prob, param, v0, stop, vals, x_src, src, kind, guess, basis, N, N_first, N_max, tol,
                            opts, at, switch, depth, run_lo, run_hi, archive, progress, command, last=attempt == 2)
        if N_more is None:
            break
        log.info("a special point's null vector is not resolved on N = %d: tracing again from N = %d",
                 diag.branches[0].N, N_more)
        N_first = N_more
    return diag


def _unresolved_special(traced, tol, N_max):
    """The degree the special points of ``traced`` need (their null vectors resolved to
    ``tol``, relative), or ``None`` when every one is resolved where it was found; and
    the unresolved ones as ``(branch, label, relative error, N)``.

    A branch point of a trivial branch lies where a mode of the linearisation
    becomes neutral; the solution (zero) says nothing of the mode's resolution, and a
    coarse mesh misplaces the point by its mode's error.
    """
    from .core.switching import null_vector
    need = 0
    unresolved = []
    for seg in traced:
        d = seg.cont.disc
        for idx in seg.result.special:
            pt = seg.result.points[idx]
            if pt.kind not in ("BP", "LP") or (idx == 0 and seg.parent):
                continue
            v, _ = null_vector(seg.cont, pt)
            err = d.relative_error(v)
            if err > tol:
                top = float(np.abs(d.layout.values(v)).max())
                need = max(need, d.needed_N(v / top, tol))
                unresolved.append((seg.index, seg.labels.get(idx, pt.kind), err, d.N))
    return (min(need, N_max) if need else None), unresolved


def _run(prob, param, v0, stop, vals, x_src, src, kind, guess, basis, N, N_first, N_max, tol, opts, at, switch,
         depth, run_lo, run_hi, archive, progress, command, last=False):
    """One pass of :func:`continuation`: ``(diagram, None)``, or ``(diagram, N)`` when its
    special points need the degree ``N`` to start from. Where no further pass can
    resolve them (the user's ``N``, ``N_max``, or the ``last`` pass) each branch says so
    in a note, which ``Diagram.problems`` reports."""
    disc, x0 = _resolution(prob, basis, N, N_max, tol, guess, vals, x_src, src, N_first, kind in ("LP", "BP"))
    log.info("continuation of %s in %s from %g to %g: basis %s, N = %d", prob.name, param, v0, stop, basis, disc.N)

    k = prob.param_names.index(param)
    pvec = np.array([vals[name] for name in prob.params])
    cont = Continuation(disc.system, pvec, k, opts)
    cont.disc = disc
    cont.refine = N is None
    meta = {"command": command, "created": _dt.datetime.now(_dt.timezone.utc).isoformat(), "problem": prob.name}
    diag = Diagram(meta=meta, complete=False)
    diag.problem = prob
    live = LiveArchive(archive, diag) if archive is not None else None
    rec = _Recorder(diag, live, prob, param, vals, basis, tol, opts.n_eigs)
    try:
        firsts = start_points(cont, x0, v0, stop, kind, tol)
        traced = trace_diagram(cont, firsts, run_lo, run_hi, stop, recorder=rec, at=at, switch=switch, depth=depth,
                               refine=_refiner(prob, basis, tol, N_max) if N is None else None, progress=progress)
        more, unresolved = _unresolved_special(traced, tol, N_max)
        if N is not None or last or (more is not None and more <= disc.N):
            more = None
            for bi, label, err, n_at in unresolved:
                text = (f"{label}: its null vector is resolved only to {err:.1e} (relative) at N = {n_at}, "
                        f"so its location is not certified to tol = {tol:g}")
                if text not in diag.branches[bi].notes:
                    diag.branches[bi].notes.append(text)
    except BaseException:
        if live is not None:
            live.update(force=True)
        raise
    diag.complete = True
    if live is not None:
        live.close(complete=True)
    return diag, more


def crossings(diag, name, value, problem=None):
    """The points of ``diag`` where the quantity ``name`` equals ``value``.

    ``name`` is a free parameter of the problem (AUTO-07p's user values on an
    extra parameter: ``p2 = 3`` on the demo ``bvp``) or ``"monitor"``. Between every
    pair of stored points that brackets ``value`` the point is solved for exactly
    (Newton on the problem with that quantity fixed, the continued parameter free).

    Returns
    -------
    list of (int, Solution)
        Branch index and solution (its ``params`` include the continued one).
    """
    prob = problem if problem is not None else diag.problem
    if prob is None:
        raise ValueError("the diagram comes from an archive: pass problem= (its BVP)")
    value = _real("value", value)
    out = []
    for bi, b in enumerate(diag.branches):
        if not b.problem or len(b) < 2:
            continue
        d = discretisation(prob, b.basis, b.N, b.tol)
        if name == "monitor":
            idx = d.layout.monitor_index
        elif name in prob.free:
            idx = d.layout.n * (d.N + 1) + prob.free.index(name)
        else:
            raise ValueError(f"name must be 'monitor' or a free parameter ({', '.join(prob.free) or 'none'})")
        k = prob.param_names.index(b.param)
        pvec = np.array([b.fixed[n_] for n_ in prob.params])
        cont = Continuation(d.system, pvec, k, ContinuationOptions(tol=b.tol, eigen=False))
        X = np.asarray(b.profiles)
        q = X[:, idx] - value
        for j in np.flatnonzero(np.sign(q[:-1]) * np.sign(q[1:]) < 0):
            f = q[j] / (q[j] - q[j + 1])
            y = np.append(X[j] + f * (X[j + 1] - X[j]), b.values[j] + f * (b.values[j + 1] - b.values[j]))
            e = np.zeros(y.size)
            e[idx] = 1.0
            res = cont.correct(y, e, value)
            if not res.success:
                raise RuntimeError(f"branch {bi}: the point where {name} = {value:g} does not converge: {res.message}")
            vals = dict(b.fixed)
            vals[b.param] = float(res.y[-1])
            out.append((bi, d.solution(res.y[:-1], vals)))
    return out


@dataclass
class FoldCurve:
    """A fold of a user problem continued in a second parameter.

    Attributes
    ----------
    param : str
        The parameter the fold is a fold in (solved for along the curve).
    along : str
        The continued parameter.
    values, along_values, monitor : ndarray, shape (n,)
        ``param``, ``along`` and the monitor at every point.
    states : ndarray, shape (n, size)
        The solution's state at every point (see :meth:`solution`).
    end_reason : str
        ``"stop"``, or where the fold stops being one (``"cusp at ..."``,
        ``"branch point at ..."``), or the continuation's early end.
    notes : list of str
    """

    param: str
    along: str
    values: np.ndarray
    along_values: np.ndarray
    monitor: np.ndarray
    states: np.ndarray
    end_reason: str
    notes: list
    problem: object = None
    basis: str = "chebyshev"
    N: int = 0
    fixed: dict = None

    def solution(self, j):
        d = discretisation(self.problem, self.basis, self.N)
        vals = dict(self.fixed)
        vals[self.param], vals[self.along] = float(self.values[j]), float(self.along_values[j])
        return d.solution(self.states[j], vals)


@single_threaded
def fold_curve(point, along, stop, *, problem=None, tol=1e-10, ds=None, ds_max=None, ds_min=1e-9, max_steps=2000,
               at=()):
    """Continue the fold ``point`` (``diag.point("LP1")`` of a user problem) in ``along``.

    The fold system ``r(x, p) = 0, Jx v = 0, l . v = 1`` in ``(x, v, param)`` is
    continued in ``along`` (:func:`elastobif.core.codim2.continue_fold`), at the
    point's discretisation; its second derivatives are exact (CasADi).

    Returns
    -------
    FoldCurve
    """
    from .core.codim2 import continue_fold, fold_null_vector, fold_system
    if not isinstance(point, StartPoint) or point.plate is not None:
        raise ValueError("point must be a point of a user problem: diag.point(label)")
    if point.kind != "LP":
        raise ValueError(f"point {point.label!r} is not a fold (kind {point.kind!r}): start from an LP label")
    prob, vals, x, _, _ = _start(point, None, problem)
    if along not in prob.params or along in prob.free:
        raise ValueError(f"along must be a parameter of the problem, not free ({', '.join(prob.params)}), "
                         f"got {along!r}")
    param = point.param
    if along == param:
        raise ValueError(f"along ({along!r}) is the fold's own parameter")
    stop = _real("stop", stop)
    v0 = vals[along]
    if stop == v0:
        raise ValueError(f"stop equals the start value of {along}")
    lo, hi = min(v0, stop), max(v0, stop)
    opts = ContinuationOptions(tol=tol, ds=ds, ds_min=ds_min, ds_max=ds_max if ds_max is not None else (hi - lo) / 25,
                               max_steps=max_steps, eigen=False, phi0_max=1e300, dphi0_max=1e300)
    d = discretisation(prob, point.basis, point.N, tol)
    xs, ps, g, A = d.symbols
    names = prob.param_names
    k1, k2 = names.index(param), names.index(along)
    pvec = np.array([vals[k] for k in names])
    v, _ = fold_null_vector(d.compiled, x, pvec, d.system.weights)
    fs = fold_system(xs, ps, g, k1, d.system.weights, v, names, name=f"{prob.name}_lp2", linear=A)
    res = continue_fold(fs, pvec, k2, np.concatenate((x, v, [vals[param]])), lo, hi, stop, opts, at=at)
    n = d.layout.size
    Z = np.array([q.y for q in res.points])
    return FoldCurve(param, along, Z[:, 2 * n], Z[:, -1], Z[:, n - 1], Z[:, :n], res.end_reason, list(res.notes),
                     prob, point.basis, point.N, dict(vals))
