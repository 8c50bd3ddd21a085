"""``trace``: from a plate (or a stored point) to a whole bifurcation diagram."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import logging
import math
import numpy as np
from scipy import special

from .archive import LiveArchive
from .core.continuation import BranchResult, ContPoint, ContinuationOptions, Continuation
from .core.newton import newton
from .core.switching import branch_starts
from .diagram import Branch, Diagram, SpecialPoint, StartPoint
from .plate.model import (ALL_PARAMS, COORDS, Plate, c_coefficient, c_range, choose_resolution, coords_of,
                          X_TAIL_MIN, domain_length, kappa_range, minimal_N, to_plate, torque_slope)
from .plate.problem import discretisation

log = logging.getLogger(__name__)


def _real(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _window_scales(plate, param, lo, hi, phi0):
    """``(c_min, c_max, kappa)`` over the window at ``Phi(0) = 0`` and at ``phi0``."""
    c1 = c_range(plate, param, lo, hi, 0.0)
    c2 = c_range(plate, param, lo, hi, phi0)
    kappa = max(kappa_range(plate, param, lo, hi, 0.0), kappa_range(plate, param, lo, hi, phi0))
    return min(c1[0], c2[0]), max(c1[1], c2[1]), _round_kappa(kappa)


def resolution(plate, param, lo, hi, tol, basis="chebyshev", phi0=0.0, L=None):
    """Automatic ``(N, L)`` for continuing ``plate`` in ``param`` over ``[lo, hi]``
    (``N`` alone, for the given ``L``).

    See :func:`elastobif.plate.model.choose_resolution`; ``c`` is taken over the
    window at ``Phi(0) = 0`` and at the start's ``phi0``.
    """
    c_min, c_max, kappa = _window_scales(plate, param, lo, hi, phi0)
    return choose_resolution(c_min, c_max, tol, basis, kappa=kappa, L=L)


def _shortfall(plate, param, lo, hi, tol, basis, phi0, N, L, far):
    """Why a user's ``(N, L)`` cannot resolve the window to ``tol`` ("" if it can)."""
    c_min, c_max, kappa = _window_scales(plate, param, lo, hi, phi0)
    if far == "robin" and L + c_min < X_TAIL_MIN:
        return (f"L = {L:g} is too short: the Airy tail condition needs L + c >= {X_TAIL_MIN:g}, "
                f"and c reaches {c_min:.4g}")
    if far == "dirichlet" and L < domain_length(c_min, c_max, tol):
        return f"L = {L:g} is too short for Phi(L) = 0 at tol = {tol:g} (need {domain_length(c_min, c_max, tol):g})"
    try:
        Nm, _ = minimal_N(c_min, c_max, tol, basis, L, kappa)
    except ValueError as exc:
        return str(exc)
    # (the boundary layer of the linearisation is checked point by point: it
    # flags the stability, not the solution)
    if N < Nm:
        return f"N = {N} is below the {Nm} that resolves the neutral modes on L = {L:g} to tol = {tol:g}"
    return ""


def _round_kappa(kappa):
    """``kappa`` rounded up to 2 significant digits (fewer distinct cache keys)."""
    if kappa <= 0:
        return 0.0
    e = 10.0 ** (math.floor(math.log10(kappa)) - 1)
    return math.ceil(kappa / e) * e


def _transfer(sp, disc):
    """Profile of the StartPoint ``sp`` on the nodes of ``disc`` (interpolated, Airy tail beyond L)."""
    if sp.basis == disc.basis.kind and sp.N == disc.N and sp.L == disc.L:
        return np.asarray(sp.profile, dtype=float).copy()
    from .core.basis import cached_basis
    old = cached_basis(sp.basis, sp.N, sp.L)
    S = disc.basis.S
    inside = S <= sp.L
    out = np.zeros_like(S)
    out[inside] = old.interpolate(sp.profile, S[inside])
    p = sp.plate
    c = c_coefficient(p.S0, p.theta_e, p.dtheta, sp.profile[0])
    x = np.maximum(S[~inside] + c, 0.0)
    scale = special.airye(max(sp.L + c, 0.0))[0]
    out[~inside] = sp.profile[-1] * special.airye(x)[0] / scale * np.exp(
        -2.0 / 3.0 * (x**1.5 - max(sp.L + c, 0.0) ** 1.5))
    return out


def trace(start, param, stop, *, at=(), switch=True, depth=1, tol=1e-10, basis="chebyshev",
          N=None, L=None, far="robin", eigen=True, ds=None, ds_min=1e-9, ds_max=None,
          max_steps=2000, phi0_max=1.5, dphi0_max=0.1, archive=None, progress=None, command=""):
    """Trace the branches of the plate through ``param`` from its start value to ``stop``.

    Parameters
    ----------
    start : Plate or StartPoint
        A plate starts from the straight profile (polished by Newton, which for
        ``dtheta != 0`` finds the bent solution connected to it); a
        :class:`StartPoint` (``diag.point(label)``) restarts from a stored solution.
    param : {"T0", "S0", "theta_e", "dtheta"}
    stop : float
        End value; the last point of a branch that gets there lies exactly on it.
    at : sequence of float
        Values at which every branch that crosses them stores a point (kind "AT").
    switch : bool
        Follow the branches that leave every branch point found, to ``depth`` levels.
    tol : float
        Newton tolerance; also the target of the automatic ``N, L``.
    basis : {"chebyshev", "legendre"}
    N, L : int, float, optional
        Override the automatic resolution.
    far : {"robin", "dirichlet"}
        Far-end condition: the Airy tail ``Phi'(L) = (Ai'/Ai)(L + c) Phi(L)`` or ``Phi(L) = 0``.
    eigen : bool
        Stability at every stored point.
    ds, ds_min, ds_max, max_steps, phi0_max, dphi0_max
        See :class:`ContinuationOptions`.
    archive : path, optional
        Keep an HDF5 archive of the diagram up to date while computing.
    progress : callable(dict), optional
        Called after every point with ``branch``, ``points``, ``value``.

    Returns
    -------
    Diagram
    """
    if param not in ALL_PARAMS:
        raise ValueError(f"param must be one of {', '.join(ALL_PARAMS)}, got {param!r}")
    coords = coords_of(param)
    names = COORDS[coords]
    if isinstance(start, StartPoint):
        plate, x_start = start.plate, start
    elif isinstance(start, Plate):
        plate, x_start = start, None
    else:
        raise ValueError(f"start must be a Plate or a StartPoint, got {type(start).__name__}")
    stop = _real("stop", stop)
    v0 = getattr(plate, param)
    if stop == v0:
        raise ValueError(f"stop ({stop!r}) equals the start value of {param}")
    try:
        plate.with_param(param, stop)
    except ValueError as exc:
        raise ValueError(f"stop={stop!r} is outside the range of {param}: {exc}") from None
    at = tuple(_real("at", v) for v in at)
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise ValueError(f"depth must be a non-negative integer, got {depth!r}")
    if not (isinstance(phi0_max, (int, float)) and not isinstance(phi0_max, bool) and phi0_max < math.pi / 2):
        raise ValueError(f"phi0_max must be below pi/2 (the plate lies on the bath there), got {phi0_max!r}")
    opts = ContinuationOptions(tol=tol, ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=max_steps,
                               phi0_max=phi0_max, dphi0_max=dphi0_max, eigen=eigen)
    lo, hi = min(v0, stop), max(v0, stop)
    ds_max_eff = opts.ds_max if opts.ds_max is not None else (hi - lo) / 25
    # steps are sized on the requested window; a branch that turns back may go on
    # past the start, as far again (within the parameter's range)
    if opts.ds_max is None:
        opts = dataclasses.replace(opts, ds_max=ds_max_eff)
    back = _back_edge(plate, param, v0, stop)
    run_lo, run_hi = min(back, stop), max(back, stop)
    outside = [v for v in at if not run_lo <= v <= run_hi]
    if outside:
        raise ValueError(f"at value {outside[0]:g} lies outside the window [{run_lo:g}, {run_hi:g}] of {param} "
                         f"(from {v0:g} to the stop {stop:g}, and as far back behind the start)")
    if opts.ds_min > ds_max_eff:
        raise ValueError(f"ds_min ({opts.ds_min:g}) exceeds ds_max ({ds_max_eff:g}"
                         f"{'' if opts.ds_max is not None else ', the default: the window width / 25'})")
    if N is not None and (isinstance(N, bool) or int(N) != N or N < 8):
        raise ValueError(f"N must be an integer >= 8, got {N!r}")
    if N is not None and N > 1000:
        raise ValueError(f"N must be at most 1000, got {N!r}")
    if L is not None:
        L = _real("L", L)
        if L <= 0:
            raise ValueError(f"L must be positive, got {L!r}")
    user_resolution = N is not None or L is not None
    phi_s = float(x_start.profile[0]) if x_start is not None else 0.0
    if N is None or L is None:
        N_auto, L_auto = resolution(plate, param, lo, hi, tol, basis, phi_s, L=L)
        if x_start is not None and x_start.basis == basis:
            N_auto = max(N_auto, x_start.N)
            L_auto = L_auto if L is not None else max(L_auto, x_start.L)
        N = N if N is not None else N_auto
        L = L if L is not None else L_auto
    # a resolution set by the user is not refined: say a priori where it falls short
    # of what the automatic choice would need, and flag every point it computes
    shortfall = _shortfall(plate, param, lo, hi, tol, basis, phi_s, int(N), float(L), far) if user_resolution else ""
    if shortfall:
        log.warning("%s: every point is flagged unresolved", shortfall)
    disc = discretisation(basis, int(N), float(L), far, tol, coords)
    log.info("trace %s from %g to %g: basis %s, N = %d, L = %g", param, v0, stop, basis, disc.N, disc.L)

    k = names.index(param)
    pvec = np.array([getattr(plate, name) for name in names])
    cont = Continuation(disc.system, pvec, k, opts)
    cont.disc = disc
    cont.refine = not user_resolution

    meta = {"command": command, "created": _dt.datetime.now(_dt.timezone.utc).isoformat()}
    diag = Diagram(meta=meta, complete=False)
    live = LiveArchive(archive, diag) if archive is not None else None

    # the first point
    x0 = _transfer(x_start, disc) if x_start is not None else np.zeros(disc.N + 1)
    cb = disc.compiled
    firsts = _start_points(cont, x0, v0, stop, x_start.kind if x_start is not None else "", tol)

    counters = {"BP": 0, "LP": 0, "AT": 0}
    diag_disc = []
    nan_eigs = np.full(opts.n_eigs, np.nan + 0j)

    def new_branch(parent, cn, lam0):
        d = cn.disc
        b = Branch(param=param, basis=basis, N=d.N, L=d.L, tol=tol, fixed=plate.coords(coords),
                   S=d.basis.S.copy(), parent=parent, coords=coords)
        b.fixed[param] = lam0
        diag.branches.append(b)
        diag_disc.append(d)
        return len(diag.branches) - 1, b

    def store(bi, b, pt, label_it=True):
        kind = pt.kind if label_it else ""
        err = _note_errors(b, diag_disc[bi].basis, pt.y[:-1], far)
        b.append(pt.lam, pt.y[:-1], pt.n_unstable, pt.eigs if pt.eigs is not None else nan_eigs, kind,
                 err, _flags(err, tol, pt.note or shortfall, pt.stability_note))
        if kind:
            counters[kind] += 1
            diag.special.append(SpecialPoint(kind, bi, len(b) - 1, pt.lam, float(pt.y[0]), f"{kind}{counters[kind]}"))
        if progress is not None:
            progress({"branch": bi, "points": len(b), "value": pt.lam, "param": param})
        if live is not None:
            live.update()

    def run_branch(cn, first_pt, parent, skip_first, known, first_ds=None, label_first=True):
        """One branch; when it outgrows N or L, every point so far is solved again on a
        finer discretisation and the branch goes on there (one branch, one discretisation)."""
        bi, b = new_branch(parent, cn, first_pt.lam)
        # the first point is new only on the primary branch
        store(bi, b, first_pt, label_it=not parent and label_first)
        b.end_reason = ""        # while it is being computed (an interrupted run shows it)
        points = [first_pt]
        special = [0] if (first_pt.kind == "BP" and not parent and label_first) else []
        refinements = 0
        while True:
            result = cn.run(first_pt, run_lo, run_hi, stop, at=at, known=known, skip_first=skip_first,
                            on_point=lambda pt: store(bi, b, pt), ds=first_ds)
            offset = len(points) - 1
            points.extend(result.points[1:])
            special.extend(offset + i for i in result.special if i > 0)
            b.end_reason = result.end_reason
            b.notes.extend(n for n in result.notes if n not in b.notes)
            if not result.end_reason.startswith("resolution") or refinements >= 8:
                break
            refinements += 1
            cn2, moved, why_not = _refine(cn, points, plate, param, tol, basis, far, opts, result.end_reason,
                                          coords)
            if cn2 is None:
                b.end_reason += f" (no finer discretisation: {why_not})"
                break
            cn, points = cn2, moved
            _rewrite(bi, b, cn, points)
            b.end_reason = ""
            first_pt, skip_first, first_ds = points[-1], False, None
        log.info("branch %d: %d points (N = %d, L = %g), ended: %s", bi, len(b), b.N, b.L, b.end_reason)
        if live is not None:
            live.update()
        return [(bi, BranchResult(points, b.end_reason, sorted(set(special))), cn)]

    def _rewrite(bi, b, cn, points):
        """Replace the stored points of branch ``bi`` by ``points`` on ``cn``'s discretisation."""
        d = cn.disc
        kinds = list(b.kinds)
        b.N, b.L, b.S = d.N, d.L, d.basis.S.copy()
        diag_disc[bi] = d
        b.values, b.phi0, b.profiles, b.n_unstable, b.eigenvalues, b.kinds = [], [], [], [], [], []
        b.error_truncation = b.error_discretisation = 0.0
        b.errors, b.flags = [], []
        for pt, kind in zip(points, kinds):
            err = _note_errors(b, d.basis, pt.y[:-1], far)
            b.append(pt.lam, pt.y[:-1], pt.n_unstable, pt.eigs if pt.eigs is not None else nan_eigs, kind,
                     err, _flags(err, tol, pt.note or shortfall, pt.stability_note))
        for sp in diag.special:
            if sp.branch == bi:
                sp.value, sp.phi0 = b.values[sp.index], b.phi0[sp.index]

    try:
        # a regular start gives one branch; a fold or branch point at the start gives
        # the two halves of the branch through it (the fold labelled once)
        segs = []
        for j, first in enumerate(firsts):
            segs += run_branch(cont, first, "", len(firsts) > 1 or bool(first.kind), [], label_first=j == 0)
        queue = [(segs, 1)] if switch and depth > 0 else []
        while queue:
            segs, level = queue.pop(0)
            for bi, result, cn in segs:
                for idx in result.special:
                    pt = result.points[idx]
                    if pt.kind != "BP" or (idx == 0 and diag.branches[bi].parent):
                        continue
                    label = next(s.label for s in diag.special if s.branch == bi and s.kind == "BP"
                                 and s.value == pt.lam and s.phi0 == float(pt.y[0]))
                    starts = branch_starts(cn, pt)
                    if result.end_reason == "reached branch point" and idx == len(result.points) - 1:
                        # arrived along one half of a pitchfork: go on along the trivial
                        # branch towards the stop, and along the mirror half (the half
                        # it came by is the branch itself)
                        came = float(result.points[idx - 1].y[cn.system.monitor]) if idx > 0 else 0.0
                        t_triv = pt.t.copy()
                        if t_triv[-1] * (stop - pt.lam) < 0:
                            t_triv = -t_triv
                        triv = ContPoint(pt.y.copy(), t_triv, pt.det_sign, pt.logdet, pt.n_unstable,
                                         pt.eigs, "BP", 0)
                        starts = [triv] + [q for q in starts if q.t[cn.system.monitor] * came < 0]
                    for start_pt in starts:
                        known = [(s.value, s.phi0) for s in diag.special if s.kind == "BP"]
                        new = run_branch(cn, start_pt, label, True, known, first_ds=opts.ds_max / 10)
                        if level < depth:
                            queue.append((new, level + 1))
    except BaseException:
        if live is not None:
            live.update(force=True)
        raise
    diag.complete = True
    if live is not None:
        live.close(complete=True)
    return diag


def _back_edge(plate, param, v0, stop):
    """The edge of the window behind the start: as far back as the stop is ahead,
    clipped to the parameter's range (``T0, S0 >= 0``; ``H/Hc`` and ``r`` down to a
    tenth of the start; both contact angles inside ``(0, pi)``, 1e-3 from its ends)."""
    back = v0 - (stop - v0)
    margin = 1e-3
    if param in ("T0", "S0"):
        back = max(back, 0.0)
    elif param in ("H_over_Hc", "r"):
        back = max(back, 0.1 * v0)
    elif param == "theta_e":
        h = abs(plate.dtheta) / 2 + margin
        back = min(max(back, h), math.pi - h)
    elif param == "dtheta":
        m = 2 * (min(plate.theta_e, math.pi - plate.theta_e) - margin)
        back = min(max(back, -m), m)
    for _ in range(60):
        try:
            plate.with_param(param, back)
            return back
        except ValueError:
            back = 0.5 * (back + v0)
    return v0


def _start_points(cont, x0, v0, stop, kind, tol):
    """The first point(s) of a trace: ``[point]`` at a regular start, two points
    (the two halves of the branch) at a fold or a branch point.

    A stored fold or branch point is singular: ``Jx`` has a null vector ``v``, and
    Newton at fixed parameter does not converge (its steps stay at the rounding
    level of ``1 / sigma_min``). A profile whose residual is already below ``tol``
    on this discretisation is taken as it is; otherwise it is polished on the
    hyperplane ``<v, x> = <v, x0>`` in ``(x, param)``, regular at a fold. Then:

    * ``J_param`` outside the range of ``Jx``: the branch through it has tangent
      ``~ (v, 0)``; both halves are traced (a fold of the new parameter when it was
      stored as a fold; a branch point met by a symmetry-breaking parameter, such
      as ``dtheta`` at a pitchfork of the straight plate, is passed through);
    * a branch point (``J_param`` in the range): the branch that carries the
      parameter has tangent ``(w, 1)`` with ``Jx w = -J_param``, ``w`` orthogonal to
      ``v``; the first point is kind ``"BP"`` and switching leaves it along ``v``.
    """
    from .core.switching import null_vector
    sysm = cont.system
    cb = sysm.compiled
    p = cont._params(v0)
    res = newton(lambda x: cb.eval(x, p)[:2], x0, tol, max_iter=60, check=sysm.check, damped=True)
    if res.success and kind not in ("BP", "LP"):
        t0 = np.zeros(cont.n + 1)
        t0[-1] = math.copysign(1.0, stop - v0)
        return [cont.initial_point(np.append(res.y, v0), t0)]
    x = res.y if res.success else x0
    F, _, _ = cb.eval(x, p)
    if not res.success and not float(np.abs(F).max()) <= tol:
        # polish on the null-vector hyperplane (regular at a fold)
        probe = ContPoint(np.append(x0, v0), np.zeros(cont.n + 1), 0.0, 0.0)
        v, _ = null_vector(cont, probe)
        row = cont.row(np.append(v, 0.0))
        pt, _ = cont.solve_at(np.append(x0, v0), None, row, float(row @ np.append(x0, v0)), eigen=False)
        if pt is None or abs(pt.lam - v0) > 1e3 * tol * max(1.0, abs(v0)):
            raise RuntimeError(f"no solution at the start ({cont.system.param_names[cont.k]} = {v0:g}): "
                               f"{res.message}")
        x = pt.y[:-1]
    y = np.append(x, v0)
    probe = ContPoint(y, np.zeros(cont.n + 1), 0.0, 0.0)
    v, _ = null_vector(cont, probe)
    _, Jx, Jp = cb.eval(x, p)
    Jx, Jp = np.array(Jx), Jp[:, cont.k].copy()
    # [Jx v; v' 0] is regular at a simple singular point: solve Jx w + mu v = -Jp, v.w = 0
    n = cont.n
    A = np.zeros((n + 1, n + 1))
    A[:n, :n], A[:n, n], A[n, :n] = Jx, v, v
    sol = np.linalg.solve(A, np.append(-Jp, 0.0))
    w, mu = sol[:n], sol[n]
    # mu = 0 exactly when Jp lies in the range of Jx (a branch point); compare it with
    # what a fold would give, |Jp| / |Jx| (both scale alike with the rows)
    is_bp = abs(mu) <= 1e-6 * float(np.abs(Jp).max() + np.abs(Jx @ w).max() + 1e-300) or not np.any(Jp)
    sign = math.copysign(1.0, stop - v0)
    if is_bp:
        t = np.append(w, 1.0) * sign
        t /= math.sqrt(cont.dot(t, t))
        pt = ContPoint(y.copy(), t, 0.0, -math.inf, kind="BP")
        if cont.opts.eigen:
            cont.add_eigen(pt)
        log.info("start at a branch point (%s = %.10g)", cont.system.param_names[cont.k], v0)
        return [pt]
    # J_param outside the range of Jx: the branch through the point is tangent to
    # (v, 0), and both halves leave along +-v. It is a fold of the new parameter when
    # it was stored as one (generic); a branch point of the old parameter met by a
    # parameter that breaks its symmetry (dtheta at a pitchfork of the straight
    # plate) is passed through instead, its halves going opposite ways: no label.
    out = []
    for sgn in (1.0, -1.0):
        t = np.append(sgn * v, 0.0)
        t /= math.sqrt(cont.dot(t, t))
        pt = ContPoint(y.copy(), t, 0.0, -math.inf, kind="LP" if kind == "LP" else "")
        if cont.opts.eigen:
            cont.add_eigen(pt)
        out.append(pt)
    log.info("start at a singular point (%s = %.10g, stored as %s): tracing both halves",
             cont.system.param_names[cont.k], v0, kind or "a regular point")
    return out


def _note_errors(branch, basis, x, far):
    """Keep the branch's largest truncation and discretisation error estimates up to
    date; return the point's estimate (the larger of the two)."""
    end = abs(float(x[-1]))
    trunc = end**3 / 6 if far == "robin" else end
    disc = float(np.abs(basis.last_coefficients(x)).max())
    branch.error_truncation = max(branch.error_truncation, trunc)
    branch.error_discretisation = max(branch.error_discretisation, disc)
    return max(trunc, disc)


def _flags(err, tol, note="", stability_note=""):
    """The flags of a stored point: ``"unresolved"`` for an error estimate above
    ``tol`` or a reason (``note``) why its discretisation cannot resolve it;
    ``"stability"`` when its count of unstable eigenvalues is not certified."""
    out = []
    if err > tol or note:
        out.append("unresolved")
    if stability_note:
        out.append("stability")
    return ",".join(out)


def _refine(cn, points, plate, param, tol, basis, far, opts, why, coords="plate"):
    """A finer discretisation for the end of a branch, and the branch's points solved on
    it: ``(continuation, points, "")``, or ``(None, None, reason)`` when there is none.

    Each point is solved again on its own Keller hyperplane (its tangent through
    itself), which is regular at folds too; a point that is exactly the straight
    plate is exact on any mesh and is copied.
    """
    last = points[-1]
    d = cn.disc
    T0, S0, th, dth = (float(v) for v in to_plate(cn._params(last.lam), coords))
    ph = float(last.y[0])
    # look a little ahead of the branch (c grows like 1/cos Phi(0)), never past pi/2
    ahead = math.copysign(min(abs(ph) + 0.15, opts.phi0_max + 0.03, 0.5 * (opts.phi0_max + math.pi / 2)),
                          ph if ph != 0 else 1.0)
    cs = [c_coefficient(S0, th, dth, v) for v in (0.0, ph, ahead)]
    # kappa at the branch's own Phi(0), not ahead: G' grows like 1/cos(Phi(0))**2 and
    # a look ahead towards pi/2 would multiply N for nothing (points whose layer
    # outgrows N are flagged "stability", see elastobif.plate.problem)
    kappa = max(0.0, max(-float(torque_slope(T0, th, dth, v)) for v in (0.0, ph)))
    try:
        N_new, L_new = choose_resolution(min(cs), max(cs), tol, basis, kappa=_round_kappa(kappa))
    except ValueError as exc:
        return None, None, str(exc)
    if "N too small" in why:
        N_new = max(N_new, int(math.ceil(d.N * 1.5 / 2) * 2))
    N_new = max(N_new, d.N)
    L_new = max(L_new, d.L)
    if N_new > 400:
        return None, None, f"N would exceed 400 (N = {N_new})"
    disc = discretisation(basis, N_new, L_new, far, tol, coords)
    log.info("re-discretising at %s = %.6g: N %d -> %d, L %g -> %g", param, last.lam, d.N, disc.N, d.L, disc.L)
    cn2 = Continuation(disc.system, cn.p, cn.k, cn.opts)
    cn2.disc, cn2.refine = disc, cn.refine
    moved = []
    for pt in points:
        pl = plate.with_param(param, pt.lam)
        x = _transfer(StartPoint(pl, pt.y[:-1], basis, d.N, d.L), disc)
        tx = _transfer(StartPoint(pl, pt.t[:-1], basis, d.N, d.L), disc)
        y = np.append(x, pt.lam)
        t = np.append(tx, pt.t[-1])
        t /= math.sqrt(cn2.dot(t, t))
        if not np.any(pt.y[:-1]):
            new = ContPoint(y, t, pt.det_sign, pt.logdet, pt.n_unstable, pt.eigs, pt.kind, 0)
        else:
            # stability was decided on a mesh that resolved this point: keep it
            new, res = cn2.solve_at(y, t, cn2.row(t), cn2.row(t) @ y, eigen=False)
            if new is None:
                return None, None, (f"the point at {param} = {pt.lam:.6g} does not converge on N = {disc.N}, "
                                    f"L = {disc.L:g}: {res.message}")
            new.kind, new.n_unstable, new.eigs = pt.kind, pt.n_unstable, pt.eigs
            new.stability_note = pt.stability_note
        moved.append(new)
    return cn2, moved, ""
