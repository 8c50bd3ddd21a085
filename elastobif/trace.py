"""``trace``: from a plate (or a stored point) to a whole bifurcation diagram.

The plate's layer on the generic driver :func:`elastobif.core.driver.trace_diagram`:
validation, the automatic resolution, the start, a :class:`_PlateRecorder` that
writes :class:`Diagram` and its live archive, and :func:`_refine` (a finer
``N, L`` for a branch that outgrows its discretisation) as the driver's callback.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import logging
import math
import numpy as np
from scipy import optimize, special

from .archive import LiveArchive
from .core.basis import EXTENDED
from .core.continuation import ContPoint, ContinuationOptions, Continuation
from .core.newton import lu_factor, lu_solve
from .core.driver import start_points, trace_diagram
from .core.threads import single_threaded
from .diagram import Branch, Diagram, DiagramRecorder, StartPoint, point_flags
from .plate.model import (ALL_PARAMS, COORDS, Plate, c_coefficient, choose_resolution, coords_of,
                          X_TAIL_MIN, domain_length, minimal_N, to_plate, torque_slope, window_ranges)
from .plate.problem import (ELEMENT_P, ELEMENTS_ABOVE, ELEMENTS_N_MAX, choose_discretisation, discretisation,
                            element_breaks, element_discretisation, split_breaks, split_unresolved)

log = logging.getLogger(__name__)


def _real(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _window_scales(plate, param, lo, hi, phi0):
    """``(c_min, c_max, kappa)`` over the window at ``Phi(0) = 0`` and at ``phi0``."""
    c_min, c_max, kappa = window_ranges(plate, param, lo, hi, (0.0, phi0))
    return c_min, c_max, _round_kappa(kappa)


def resolution(plate, param, lo, hi, tol, basis="chebyshev", phi0=0.0, L=None):
    """Automatic ``(N, L)`` for continuing ``plate`` in ``param`` over ``[lo, hi]``
    (``N`` alone, for the given ``L``).

    See :func:`elastobif.plate.model.choose_resolution`; ``c`` is taken over the
    window at ``Phi(0) = 0`` and at the start's ``phi0``.
    """
    c_min, c_max, kappa = _window_scales(plate, param, lo, hi, phi0)
    return choose_resolution(c_min, c_max, tol, basis, kappa=kappa, L=L)


def _make_disc(choice, basis, far, tol, coords):
    """The discretisation of a :func:`elastobif.plate.problem.choose_discretisation` result."""
    kind, a, L = choice
    if kind == "global":
        return discretisation(basis, int(a), float(L), far, tol, coords)
    if ELEMENT_P * (len(a) - 1) > ELEMENTS_N_MAX:
        raise ValueError(f"no affordable discretisation: {len(a) - 1} elements of degree {ELEMENT_P} "
                         f"exceed {ELEMENTS_N_MAX} unknowns")
    return element_discretisation(basis, ELEMENT_P, tuple(a), far, tol, coords)


def _automatic(plate, param, lo, hi, tol, basis, phi0, x_start, far, coords):
    """The cheaper resolving discretisation for the window (one polynomial or spectral
    elements, :func:`elastobif.plate.problem.choose_discretisation`), never coarser
    than the start's."""
    c_min, c_max, kappa = _window_scales(plate, param, lo, hi, phi0)
    choice = choose_discretisation(c_min, c_max, tol, basis, kappa=kappa)
    if x_start is not None and x_start.basis == basis:
        if choice[0] == "global" and not x_start.breaks:
            choice = ("global", max(choice[1], x_start.N), max(choice[2], x_start.L))
        elif x_start.breaks and (choice[0] == "global" or x_start.N > ELEMENT_P * (len(choice[1]) - 1)):
            choice = ("elements", tuple(x_start.breaks), x_start.L)
    return _make_disc(choice, basis, far, tol, coords)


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


def _breaks(disc):
    """The element ends of ``disc`` (``()`` for one global polynomial)."""
    return tuple(getattr(disc.basis, "breaks", ()))


def _transfer(sp, disc):
    """Profile of the StartPoint ``sp`` on the nodes of ``disc`` (interpolated, Airy tail beyond L)."""
    if (sp.basis == disc.basis.kind and sp.N == disc.N and sp.L == disc.L
            and tuple(sp.breaks) == _breaks(disc)):
        return np.asarray(sp.profile, dtype=float).copy()
    p = sp.plate
    c = c_coefficient(p.S0, p.theta_e, p.dtheta, sp.profile[0])
    return _transfer_many(sp.basis, sp.N, sp.L, sp.breaks, np.asarray(sp.profile, dtype=float)[:, None],
                          np.array([c]), disc)[:, 0]


def _transfer_many(kind, N, L, breaks, X, c, disc):
    """Profiles ``X`` (shape ``(N+1, m)``, on ``basis_for(kind, N, L, breaks)``) on the
    nodes of ``disc``: interpolated in one product, and beyond ``L`` continued by the Airy
    tail of each column's ``c`` (shape ``(m,)``)."""
    from .core.elements import basis_for
    old = basis_for(kind, N, L, breaks)
    S = disc.basis.S
    inside = S <= L
    out = np.zeros((S.size, X.shape[1]))
    out[inside] = old.interpolate(X, S[inside])
    if not inside.all():
        for j in range(X.shape[1]):
            x = np.maximum(S[~inside] + c[j], 0.0)
            a = max(L + c[j], 0.0)
            out[~inside, j] = X[-1, j] * special.airye(x)[0] / special.airye(a)[0] * np.exp(
                -2.0 / 3.0 * (x**1.5 - a**1.5))
    return out


@single_threaded
def trace(start, param, stop, *, at=(), switch=True, depth=1, tol=1e-10, basis="chebyshev",
          N=None, L=None, far="robin", eigen=True, ds=None, ds_min=1e-9, ds_max=None,
          max_steps=2000, phi0_max=1.5, dphi0_max=0.1, archive=None, progress=None, command="",
          estimates=True, mirror=True):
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
    estimates : bool
        When a branch ends, bound the error of its points by solving a sample of
        them again on a refined discretisation (``Branch.error_phi0``,
        ``Branch.error_param``); without, ``errors`` holds the tail estimates.
        Where a bound is above ``tol`` (and the rounding allows ``tol``), the branch is
        solved again on the bounds' refined discretisation and bounded again, at most
        ``MAX_BOUND_REFINEMENTS`` times (not on a resolution the user fixed); points
        still above ``tol`` are flagged ``unresolved``: a point above ``tol`` is not
        stored as converged. On by default (``--no-estimates`` on the command line
        turns them off). Measured on this project's 2-core machine: ``make figures``
        72 s with them, 60 s without, every scene resolved to tol either way (the
        phase map's sweep 28 s against 22 s). Without, a point's error is its tail
        estimate, which can be below its true error (a point 2.2e-10 off at ``tol =
        1e-10`` was stored unflagged). The bounds are conservative: at the rounding
        level they can be tens of times the true error.
    mirror : bool
        Where ``dtheta = 0``, the second half of a pitchfork of the straight plate is
        the mirror image ``Phi -> -Phi`` of the first (exact in the model): it is
        stored as that, not traced again. ``False`` traces both halves.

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
    disc = None
    if not user_resolution:
        disc = _automatic(plate, param, lo, hi, tol, basis, phi_s, x_start, far, coords)
    elif N is None or L is None:
        N_auto, L_auto = resolution(plate, param, lo, hi, tol, basis, phi_s, L=L)
        if x_start is not None and x_start.basis == basis and not x_start.breaks:
            N_auto = max(N_auto, x_start.N)
            L_auto = L_auto if L is not None else max(L_auto, x_start.L)
        N = N if N is not None else N_auto
        L = L if L is not None else L_auto
    # a resolution set by the user is not refined: say a priori where it falls short
    # of what the automatic choice would need, and flag every point it computes
    shortfall = _shortfall(plate, param, lo, hi, tol, basis, phi_s, int(N), float(L), far) if user_resolution else ""
    if shortfall:
        log.warning("%s: every point is flagged unresolved", shortfall)
    if disc is None:
        disc = discretisation(basis, int(N), float(L), far, tol, coords)
    log.info("trace %s from %g to %g: basis %s, N = %d, L = %g%s", param, v0, stop, basis, disc.N, disc.L,
             f", {len(_breaks(disc)) - 1} elements" if _breaks(disc) else "")

    k = names.index(param)
    pvec = np.array([getattr(plate, name) for name in names])
    cont = Continuation(disc.system, pvec, k, opts)
    cont.disc = disc
    cont.refine = not user_resolution

    # the first point(s)
    x0 = _transfer(x_start, disc) if x_start is not None else np.zeros(disc.N + 1)
    try:
        firsts = start_points(cont, x0, v0, stop, x_start.kind if x_start is not None else "", tol)
    except RuntimeError as exc:
        if x_start is not None or plate.dtheta == 0 or param == "dtheta" or not str(exc).startswith("no solution"):
            raise
        # hysteresis, and Newton from the straight profile fails: the straight plate
        # solves dtheta = 0 exactly, and its continuation in dtheta reaches this plate
        # on its primary branch
        sp, why = _start_by_dtheta(plate, tol, basis, far, phi0_max)
        if sp is None:
            raise RuntimeError(f"{exc}; nor did the continuation in dtheta from the straight plate reach "
                               f"dtheta = {plate.dtheta:g}: {why}") from None
        log.info("start: Newton from Phi = 0 failed (%s); reached by continuation in dtheta from the straight "
                 "plate, Phi(0) = %.6g", exc, sp.profile[0])
        return trace(sp, param, stop, at=at, switch=switch, depth=depth, tol=tol, basis=basis, N=N, L=L, far=far,
                     eigen=eigen, ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=max_steps, phi0_max=phi0_max,
                     dphi0_max=dphi0_max, archive=archive, progress=progress, command=command,
                     estimates=estimates, mirror=mirror)

    meta = {"command": command, "created": _dt.datetime.now(_dt.timezone.utc).isoformat()}
    diag = Diagram(meta=meta, complete=False)
    live = LiveArchive(archive, diag) if archive is not None else None
    rec = _PlateRecorder(diag, live, plate, param, coords, basis, tol, far, shortfall, opts.n_eigs, estimates,
                         refine_bounds=not user_resolution)

    def refine(cn, points, why):
        return _refine(cn, points, plate, param, tol, basis, far, opts, why, coords)

    trace_diagram(cont, firsts, run_lo, run_hi, stop, recorder=rec, at=at, switch=switch, depth=depth,
                  refine=refine, first_ds=opts.ds_max / 10, progress=progress, mirror=mirror,
                  max_refinements=MAX_REFINEMENTS)
    diag.complete = True
    if rec.estimate_solves:
        log.info("error bounds: %d refined solves, %.3g s", rec.estimate_solves, rec.estimate_seconds)
    if live is not None:
        live.close(complete=True)
    return diag


def _start_by_dtheta(plate, tol, basis, far, phi0_max):
    """The plate's state on the continuation in ``dtheta`` of the straight plate
    (``dtheta = 0``, the other parameters the plate's): ``(StartPoint, "")``, or
    ``(None, why)`` where neither that branch nor its mirror image reaches the
    plate's ``dtheta``.

    The branch leaves the straight plate towards the plate's ``dtheta``; past
    the branch point of the straight plate (an imperfect pitchfork) it turns at
    a fold before reaching it, and its other half, the one that reaches it, is
    the mirror image ``(Phi, dtheta) -> (-Phi, -dtheta)`` of the half traced (exact
    in the model, MODEL.md): a point of the traced half at ``-dtheta``, mirrored,
    starts a short continuation to ``dtheta``. Where the traced half does not reach
    ``-dtheta`` either (before ``|Phi(0)| = phi0_max``), the plate has no state on
    the branch of the straight plate: ``why`` says which values it covers."""
    target = plate.dtheta
    # (the start only: the trace that starts from it bounds its own points)
    h = trace(plate.with_param("dtheta", 0.0), "dtheta", target, switch=False, tol=tol, basis=basis, far=far,
              eigen=False, phi0_max=phi0_max, estimates=False)
    b = h.branches[0]
    if b.end_reason == "stop" and b.values[-1] == target:
        return h.point("b0:-1"), ""
    v = np.asarray(b.values, dtype=float)
    lo, hi = float(v.min()), float(v.max())
    # the mirror half: the first stored point past -target, then a continuation to target
    past = np.flatnonzero((v >= -target) if target < 0 else (v <= -target))
    if past.size:
        sp = h.point(f"b0:{int(past[0])}")
        sp = dataclasses.replace(sp, plate=sp.plate.with_param("dtheta", -float(v[past[0]])), profile=-sp.profile,
                                 label="", kind="")
        if sp.plate.dtheta == target:
            # the traced half ends there (the window behind its start reaches -target)
            return sp, ""
        m = trace(sp, "dtheta", target, switch=False, tol=tol, basis=basis, far=far, eigen=False,
                  phi0_max=phi0_max, estimates=False)
        mb = m.branches[0]
        if mb.end_reason == "stop" and mb.values[-1] == target:
            return m.point("b0:-1"), ""
        return None, (f"its mirror image, continued from dtheta = {sp.plate.dtheta:g}, ended at "
                      f"dtheta = {mb.values[-1]:g}: {mb.end_reason}")
    lo, hi = min(lo, -hi), max(hi, -lo)
    why = (f"the branch of the straight plate and its mirror image cover dtheta in [{lo:.6g}, {hi:.6g}] "
           f"before |Phi(0)| = {phi0_max:g} (phi0_max): no state there has dtheta = {target:g}"
           if b.end_reason == "phi0_max" else f"the branch of the straight plate ended: {b.end_reason}")
    return None, why


class _PlateRecorder(DiagramRecorder):
    """The plate's :class:`DiagramRecorder`: a branch holds the plate's four
    parameters; while it is computed a point's estimate is the larger of the far-end
    truncation and the coefficient tail (:func:`_note_errors`); when it ends, a
    sample of its points is solved again on a refined discretisation and every
    point gets bounds in ``Phi(0)`` and in the parameter (:meth:`bound_errors`)."""

    def __init__(self, diag, live, plate, param, coords, basis, tol, far, shortfall, n_eigs, estimates=True,
                 refine_bounds=True):
        super().__init__(diag, live, tol, n_eigs, note=shortfall)
        self.plate, self.param, self.coords = plate, param, coords
        self.basis, self.far = basis, far
        self.estimates = estimates
        self.conts, self.cpts = [], []
        self.cache = {}
        self.warned = False
        #: per branch: the notes of its bounds, computed for ``unresolved`` and not
        #: changed since (a rewrite drops them)
        self.bounded = {}
        #: per branch stored as a mirror image: its source; per bounded branch: its notes
        self.mirror_of, self.bound_notes = {}, {}
        #: refine where the bounds are above tol (not on a resolution the user fixed),
        #: at most MAX_BOUND_REFINEMENTS times per branch
        self.refine_bounds = refine_bounds
        self.bound_refinements = {}
        #: seconds spent on the refined solves, and how many there were
        self.estimate_seconds = 0.0
        self.estimate_solves = 0

    def new_branch(self, parent, cont, first_value):
        d = cont.disc
        b = Branch(param=self.param, basis=self.basis, N=d.N, L=d.L, tol=self.tol,
                   fixed=self.plate.coords(self.coords), S=d.basis.S.copy(), parent=parent, coords=self.coords,
                   breaks=_breaks(d))
        b.fixed[self.param] = first_value
        self.conts.append(cont)
        self.cpts.append([])
        # end_reason stays "" while the branch is computed (an interrupted run shows it)
        return self.open(b, d)

    def store(self, branch, point, label):
        self.cpts[branch].append(point)
        super().store(branch, point, label)

    def rewrite(self, branch, cont, points):
        self.conts[branch], self.cpts[branch] = cont, list(points)
        self.bounded.pop(branch, None)
        super().rewrite(branch, cont, points)

    def unresolved(self, branch):
        """The driver's question at a branch's end (see
        :class:`elastobif.core.driver.Recorder`): with ``estimates``, the branch's
        bounds, and a reason to refine when a point's is above tol where the
        rounding allows tol (otherwise the points stay flagged, and the notes say so)."""
        if not (self.estimates and len(self.cpts[branch])):
            return ""
        notes, rnd = self.bound_errors(branch)
        self.bounded[branch] = notes
        b = self.diag.branches[branch]
        worst = max(range(len(b)), key=lambda i: b.errors[i])
        if not b.errors[worst] > self.tol or self.floor_after_refinement(b, rnd) > self.tol \
                or not self.refine_bounds:
            return ""
        self.bound_refinements[branch] = self.bound_refinements.get(branch, 0) + 1
        if self.bound_refinements[branch] > MAX_BOUND_REFINEMENTS:
            notes.append(f"error bounds above tol after {MAX_BOUND_REFINEMENTS} refinements for them: "
                         "the points are flagged")
            return ""
        return (f"error bound {b.errors[worst]:.2g} above tol at {self.param} = {b.values[worst]:.8g} "
                f"(N = {b.N}, L = {b.L:g})")

    def mirrored(self, branch, source):
        self.mirror_of[branch] = source

    def end_branch(self, branch, end_reason, notes):
        if self.estimates and len(self.cpts[branch]):
            src = self.mirror_of.get(branch)
            if src is not None:
                # the mirror image x -> -x of an odd problem: its bounds are its source's
                more = self._copy_bounds(branch, src)
            else:
                more = self.bounded.pop(branch, None)
                if more is None:
                    more = self.bound_errors(branch)[0]
                self.bound_notes[branch] = more
            notes = list(notes) + [n for n in more if n not in notes]
        super().end_branch(branch, end_reason, notes)

    def _copy_bounds(self, branch, src):
        b, a = self.diag.branches[branch], self.diag.branches[src]
        b.error_phi0, b.error_param, b.estimated = list(a.error_phi0), list(a.error_param), list(a.estimated)
        for i, pt in enumerate(self.cpts[branch]):
            b.errors[i] = a.errors[i]
            b.flags[i] = point_flags(b.errors[i], self.tol, pt.note or self.note, pt.stability_note)
        return list(self.bound_notes.get(src, []))

    def bound_errors(self, branch):
        """Replace the tail estimates of ``branch`` by bounds (see :func:`refined_errors`):
        at the points of :func:`sample_indices`, by a solve on the refined
        discretisation; in between by :func:`interpolate_bounds`. A point's
        ``errors`` entry is its error as a point of the diagram: for a branch point or
        fold the error of its located parameter value, otherwise the smaller of the
        two (its ``Phi(0)`` at its parameter value, or its parameter at its
        ``Phi(0)``: the first is large where the branch is steep, the second where
        it is flat). Returns the branch's notes and the collocation's rounding level."""
        import time
        t0 = time.perf_counter()
        b, cn, pts = self.diag.branches[branch], self.conts[branch], self.cpts[branch]
        cheap = np.asarray(b.errors, dtype=float)
        idx = sample_indices(b.kinds, cheap, self.tol)
        got, rnd = {}, 0.0
        for _ in range(2):
            for i in idx:
                if i not in got:
                    e1, e2, r = refined_errors(cn, pts[i], b.kinds[i], self.far, self.tol, self.cache)
                    got[i] = (e1, e2)
                    rnd = max(rnd, r)
            idx = sorted(got)
            eph = interpolate_bounds(idx, [got[i][0] for i in idx], cheap)
            epa = interpolate_bounds(idx, [got[i][1] for i in idx], cheap)
            # a point between samples whose interpolated bound is above tol is solved
            # again itself before it is flagged (next to a fold the interpolation takes
            # the neighbour's larger bound, scaled by the tail: 1.8e-10 for a point
            # 1.4e-12 off)
            more = [i for i in range(len(b)) if i not in got and b.kinds[i] not in ("BP", "LP")
                    and min(eph[i], epa[i]) > self.tol]
            if not more:
                break
            idx = idx + more
        self.estimate_solves += len(got)
        b.error_phi0 = list(eph)
        b.error_param = list(epa)
        b.estimated = [i in got for i in range(len(b))]
        for i, pt in enumerate(pts):
            special = b.kinds[i] in ("BP", "LP")
            e = b.error_param[i] if special else min(b.error_phi0[i], b.error_param[i])
            b.errors[i] = float(e)
            b.flags[i] = point_flags(b.errors[i], self.tol, pt.note or self.note, pt.stability_note)
        self.estimate_seconds += time.perf_counter() - t0
        out = []
        # where a bound is above tol and the floor of the bounds on a finer mesh would
        # be above tol too, no refinement can certify tol: said in one line
        if max(b.errors) > self.tol and self.floor_after_refinement(b, rnd) > self.tol:
            d = cn.disc
            d2 = refined_discretisation(d.basis.kind, d.N, d.L, self.far, self.tol, d.coords, _breaks(d))
            out.append(f"tol = {self.tol:g} is below what double precision allows here: the collocation's "
                       f"rounding at N = {d2.N} can reach ~{rnd:.1e} in Phi(0)")
            if not self.warned:
                self.warned = True
                log.warning("branch %d: %s", branch, out[-1])
        return out, rnd

    @staticmethod
    def floor_after_refinement(b, rnd):
        """The least bound a refinement of branch ``b`` could give, from ``rnd``, the
        rounding level of its bounds' refined mesh: the bounds of the refined branch
        are measured on a mesh finer still, whose rounding grows with it
        (:func:`rounding_level`: ``N**2``, or ``p N`` on elements), and their floor
        is that level over ``ROUND_MODEL_DIV``. (The level itself, times ``SAFETY``,
        refused the refinement of the phase map's branches at ``N = 82``, ``max|Phi|
        = 3.1``, whose bounds of up to 1.8e-10 a refinement brings below tol.)"""
        # (ROUND_OWN, per degree, is below this wherever it is near tol)
        growth = 2.0 * REFINE_L if b.breaks else (REFINE_N * REFINE_L) ** 2
        return rnd / ROUND_MODEL_DIV * growth

    def estimate(self, b, disc, x):
        return _note_errors(b, disc.basis, x, self.far)

    def set_resolution(self, b, disc):
        b.N, b.L, b.S, b.breaks = disc.N, disc.L, disc.basis.S.copy(), _breaks(disc)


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


def _note_errors(branch, basis, x, far):
    """Keep the branch's largest truncation and discretisation error estimates up to
    date; return the point's estimate (the larger of the two)."""
    end = abs(float(x[-1]))
    trunc = end**3 / 6 if far == "robin" else end
    disc = float(np.abs(basis.last_coefficients(x)).max())
    branch.error_truncation = max(branch.error_truncation, trunc)
    branch.error_discretisation = max(branch.error_discretisation, disc)
    return max(trunc, disc)




#: re-discretisations per branch driven by its error bounds (a branch whose bounds are
#: above tol is solved again on the bounds' refined discretisation)
MAX_BOUND_REFINEMENTS = 2

#: re-discretisations per branch: a branch on elements whose c grows or whose shape
#: sharpens along it is re-meshed a few times more than one on a polynomial (the
#: random benchmark's set 16 used 8 by S0 = 58.8 of its window's 60)
MAX_REFINEMENTS = 16

#: a branch on elements is meshed for ``c`` down to this factor times its present
#: (negative) ``c``: a geometric look ahead, so that a branch whose ``c`` grows many
#: times is re-meshed (and its points solved again) only a few times
ELEMENT_AHEAD = 1.5

#: a new element mesh is split until the branch's last profile, interpolated onto it,
#: has every element's tail below ``SETTLE * tol`` (a margin for the branch ahead)
SETTLE = 1e-2


def _nested(d, disc):
    """``disc`` has ``d``'s elements, some halved: same degree, same domain, every old
    element end among the new ones (a function of ``d`` is one of ``disc``)."""
    b0, b1 = _breaks(d), _breaks(disc)
    if not b0 or not b1 or disc.L != d.L or d.N * (len(b1) - 1) != disc.N * (len(b0) - 1):
        return False
    new = np.asarray(b1)
    return all(np.min(np.abs(new - v)) <= 1e-12 * max(1.0, d.L) for v in b0)


def _settled_breaks(breaks, basis, sp, tol, rounds=4):
    """``breaks`` with the elements that would not resolve the profile of ``sp`` halved
    (the wavelength sizing does not see a nonlinear boundary layer or a sharp bend)."""
    from .core.elements import basis_for
    old = basis_for(sp.basis, sp.N, sp.L, sp.breaks)
    for _ in range(rounds):
        eb = basis_for(basis, ELEMENT_P * (len(breaks) - 1), breaks[-1], breaks)
        x = old.interpolate(sp.profile, np.minimum(eb.S, sp.L))
        new = split_breaks(eb, x, SETTLE * tol)
        if len(new) == len(breaks):
            break
        breaks = new
    return tuple(breaks)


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
    layer = "boundary layer" in why and cn.rejected is not None
    if layer:
        # the count at the next point (not stored) needs its layer resolved, and a
        # little more for the step after it
        T0_r, _, th_r, dth_r = (float(v) for v in to_plate(cn._params(cn.rejected.lam), coords))
        kappa = max(kappa, 1.25 * -float(torque_slope(T0_r, th_r, dth_r, float(cn.rejected.y[0]))))
    elements = bool(_breaks(d))
    disc = None
    if why.startswith("error bound"):
        # the bounds found points above tol: the branch goes on the bounds' own refined
        # discretisation (more N or halved elements, and a longer domain), whose
        # solution they were measured against; one polynomial too long for it goes to
        # elements by the choice below
        try:
            disc = refined_discretisation(basis, d.N, d.L, far, tol, coords, _breaks(d))
        except ValueError as exc:
            return None, None, str(exc)
        if elements and ELEMENT_P * (len(_breaks(disc)) - 1) > ELEMENTS_N_MAX:
            return None, None, f"{len(_breaks(disc)) - 1} elements exceed {ELEMENTS_N_MAX} unknowns"
        if not elements and disc.N + 1 > ELEMENTS_ABOVE:
            disc, why = None, why + ", N too small"
    if disc is None:
        try:
            if elements and "elements too long" in why:
                # h-refinement: halve the elements whose tail is large (the mesh is right elsewhere)
                choice = ("elements", split_unresolved(d, last.y[:-1], tol, frac=SETTLE), d.L)
            else:
                choice = choose_discretisation(min(cs), max(cs), tol, basis, kappa=_round_kappa(kappa))
                if choice[0] == "global" and not elements and choice[2] < d.L:
                    # the branch keeps its longer domain: the degree must resolve on that one
                    choice = choose_discretisation(min(cs), max(cs), tol, basis, kappa=_round_kappa(kappa), L=d.L)
                if choice[0] == "global" and not elements:
                    N_new = choice[1]
                    if "N too small" in why:
                        N_new = max(N_new, int(math.ceil(d.N * 1.5 / 2) * 2))
                    choice = ("global", max(N_new, d.N), max(choice[2], d.L))
                if choice[0] == "elements" or elements or choice[1] + 1 > ELEMENTS_ABOVE:
                    # never back from elements to one polynomial, nor to a shorter domain, along
                    # a branch; the mesh looks ahead by a factor in c, not in Phi(0) (near pi/2
                    # a step in Phi(0) multiplies c, and the mesh with it)
                    c_now = min(cs[:2])
                    c_lo = ELEMENT_AHEAD * c_now if c_now < 0 else c_now
                    L_el = max(d.L, -c_lo + 14.0, domain_length(max(c_lo, -199.0), max(cs), tol))
                    choice = ("elements", element_breaks(c_lo, max(cs), L_el, kappa=_round_kappa(kappa)), L_el)
            if choice[0] == "elements":
                choice = ("elements", _settled_breaks(choice[1], basis, StartPoint(None, last.y[:-1], basis, d.N, d.L,
                                                                                breaks=_breaks(d)), tol), choice[2])
        except ValueError as exc:
            return None, None, str(exc)
        try:
            disc = _make_disc(choice, basis, far, tol, coords)
        except ValueError as exc:
            return None, None, str(exc)
    if disc.N == d.N and _breaks(disc) == _breaks(d) and disc.L == d.L:
        if layer:
            # the count cannot be certified on any affordable mesh: go on, the points flagged
            log.info("%s at %s = %.6g: no finer discretisation resolves it (points flagged)", why, param,
                     cn.rejected.lam)
            cn.refine_stability = False
            cn.rejected = None
            return cn, points, ""
        return None, None, f"no finer discretisation found ({why})"
    log.info("re-discretising at %s = %.6g: N %d -> %d, L %g -> %g%s (%s)", param, last.lam, d.N, disc.N, d.L,
             disc.L, f" ({len(_breaks(disc)) - 1} elements)" if _breaks(disc) else "", why)
    # every point's profile and tangent in one interpolation (the tail beyond the old L,
    # if the domain grew, from each point's own c)
    c_all = np.array([c_coefficient(*(float(v) for v in to_plate(cn._params(pt.lam), coords)[1:]),
                                    float(pt.y[0])) for pt in points])
    cols = np.column_stack([pt.y[:-1] for pt in points] + [pt.t[:-1] for pt in points])

    def transfer_all(disc):
        return _transfer_many(basis, d.N, d.L, _breaks(d), cols, np.concatenate([c_all, c_all]), disc)

    def solve_all(disc, both=None):
        cn2 = Continuation(disc.system, cn.p, cn.k, cn.opts)
        cn2.disc, cn2.refine = disc, cn.refine
        # the branch's last count sizes the first ARPACK request on the new mesh (from
        # 8, doubling to 256, a count took 31 s instead of ~10 at n = 12 881: random set 6),
        # and its near-zero spectra keep their width
        cn2._count_hint, cn2.near_m = cn._count_hint, cn.near_m
        moved = []
        if both is None:
            both = transfer_all(disc)
        nested = _nested(d, disc)
        for j, pt in enumerate(points):
            x, tx = both[:, j], both[:, len(points) + j]
            y = np.append(x, pt.lam)
            t = np.append(tx, pt.t[-1])
            t /= math.sqrt(cn2.dot(t, t))
            if not np.any(pt.y[:-1]) or (nested and j < len(points) - 1):
                # the straight plate is exact on any mesh; on halved elements of the same
                # degree and domain the old piecewise polynomial is the same function
                # (the interpolation is exact): the point, resolved on the old mesh,
                # stays as it was (its bounds come at the branch's end). The last point
                # is solved again: the branch goes on from it on the new mesh
                new = ContPoint(y, t, pt.det_sign, pt.logdet, pt.n_unstable, pt.eigs, pt.kind, 0)
                new.stability_note, new.note = pt.stability_note, pt.note
            else:
                # stability was decided on a mesh that resolved this point: keep it.
                # A requested value, the branch's start and its last point keep their
                # parameter exactly (solved at it, not on the point's Keller hyperplane,
                # which moves the parameter by the change of the solution between the
                # meshes); the hyperplane where that fails or lands elsewhere
                new = None
                if pt.kind == "AT" or (not pt.kind and j in (0, len(points) - 1)):
                    e = np.zeros(y.size)
                    e[-1] = 1.0
                    new, res = cn2.solve_at(y, t, e, pt.lam, eigen=False, contract=True)
                    if new is not None and float(np.abs(new.y - y).max()) > 1e-6 * max(1.0, float(np.abs(y).max())):
                        new = None
                    if new is not None:
                        new.y[-1] = pt.lam
                if new is None:
                    new, res = cn2.solve_at(y, t, cn2.row(t), cn2.row(t) @ y, eigen=False)
                if new is None:
                    return None, (f"the point at {param} = {pt.lam:.6g} does not converge on N = {disc.N}, "
                                  f"L = {disc.L:g}: {res.message}")
                new.kind, new.n_unstable, new.eigs = pt.kind, pt.n_unstable, pt.eigs
                new.stability_note = pt.stability_note
            moved.append(new)
        return cn2, moved

    def halved(disc, X):
        """``disc`` with every element halved on which a column of ``X`` has a tail near
        ``tol``; ``None`` where there is none, or on one polynomial (``ValueError``: no
        such mesh)."""
        if not _breaks(disc):
            return None
        breaks = split_breaks(disc.basis, X, SETTLE * tol)
        if len(breaks) == len(disc.basis.breaks):
            return None
        return _make_disc(("elements", breaks, disc.L), basis, far, tol, coords)

    # every point of the branch, not only the last, must be resolved on the new
    # elements: halve those on which one of them has a tail near tol. First on the
    # profiles moved onto the new mesh (resolved on the old one, they are within its
    # error of their solutions here): each round costs an interpolation, where a round
    # of solves cost a minute on random set 42 (557 points, 12 000 unknowns, three
    # rounds); then on the solutions, and solve again
    both = transfer_all(disc)
    for _ in range(4):
        try:
            new = halved(disc, both[:, :len(points)])
        except ValueError as exc:
            return None, None, str(exc)
        if new is None:
            break
        disc = new
        log.info("re-discretising: %d elements, for every point of the branch (moved profiles)", disc.basis.K)
        both = transfer_all(disc)
    out = solve_all(disc, both)
    for _ in range(3):
        try:
            new = halved(disc, np.column_stack([q.y[:-1] for q in out[1]])) if out[0] is not None else None
        except ValueError as exc:
            return None, None, str(exc)
        if new is None:
            break
        disc = new
        log.info("re-discretising: %d elements, for every point of the branch", disc.basis.K)
        out = solve_all(disc)
    if out[0] is None:
        return None, None, out[1]
    return out[0], out[1], ""


# -- error estimates that bound the true error ----------------------------------
#: the refined discretisation of an estimate: ``L' = REFINE_L * L`` and
#: ``N' = REFINE_N * N * L' / L`` (even), so that the nodes are denser by REFINE_N
#: over the old domain too
REFINE_N, REFINE_L = 1.5, 1.25
#: besides its special points, its first and last, and every point whose tail
#: estimate is within a factor ``NEAR_TOL`` of ``tol``, a branch's points are solved
#: again on the refined discretisation every ``EVERY``-th
EVERY = 4
NEAR_TOL = 100.0
#: the modelled rounding level of a collocated solution, ``ROUNDING * eps * N'**2 *
#: max|Phi|`` (one polynomial; ``p N'`` on elements): a worst case. It sets how far
#: the refined solve's Newton goes (below it Newton would stall), and whether a finer
#: mesh could bring a bound below tol
ROUNDING = 1.0
#: the rounding floor of a bound: the modelled level over ``ROUND_MODEL_DIV``, and at
#: least ``ROUND_ULPS`` ulps of ``max|Phi|``. The model itself is far above the errors
#: measured: on the buckling scene's branch from its second branch point (one
#: polynomial, ``N' = 552``) it is 2.1e-10 where the true errors of the three points
#: the shooting could check are 6e-14 to 2e-12 (as a floor it flagged 134 of the 148
#: points; with the model over 8 they are at most 5.2e-11 and none is flagged), at ``N' = 180`` 40
#: times the refined solution's error. A floor is needed all the same: both meshes
#: can share an error that their difference does not show. On random sets 12 and 16
#: (elements, ``N'`` 2944 and 3200) a floor of 4 times the measured rounding noise
#: (one more Newton step at the refined solution) let 4 bounds of 63 fall to 0.32 to
#: 0.58 times the true error, where the model over 8 is 1.9 and 2.9 times it. (That
#: noise is not used: at 1e-16 it differs between processes, whose BLAS rounds alike
#: only to the last bits, and the stored values must not)
ROUND_ULPS, ROUND_MODEL_DIV = 64, 8.0
#: (on one polynomial both floors are measured instead, where ``longdouble`` is finer
#: than double: :func:`_rounding_shifts`; the model and ``ROUND_OWN`` remain where it is
#: not.) On one polynomial the modelled floor is also at least ``ROUND_OWN`` ulps of ``max|Phi|``
#: per degree of the stored mesh, ``64 N eps max|Phi|``. At small ``N``
#: the stored points' rounding is close to the worst case ``eps N**2 max|Phi|`` and
#: the two meshes' difference does not show it: on random sets 19 and 36 (``N`` = 42
#: and 36) 10 points were 1.1 to 2.0 times their bound of the refined model over 8
#: (errors 2.2e-14 to 5.4e-14, 32 to 36 ulps per degree). At large ``N`` the rounding
#: measured is far below ``eps N**2`` (the buckling scene's branch from BP2, ``N =
#: 294``: errors of at most 2e-12, 22 ulps per degree), and a floor of the stored
#: mesh's ``eps N**2`` would flag ``h3``'s branches at ``N = 458``. An empirical
#: floor, from these measurements: on elements no bound at the floor was below its error.
#: (Measured again on 2026-12-21: set 36's errors, 3e-15 to 4e-14, are ``N = 36``'s
#: truncation, not rounding: ``N = 72`` on the same domain agrees with the truth to
#: 1e-14, and the extended residual moves the points by 2e-15 at most; the refined
#: difference now bounds them, 2.3 to 5.9 times, with neither floor.)
ROUND_OWN = 64
#: the estimate is ``SAFETY`` times the difference of the two solutions: the refined
#: solution's own error (spectrally smaller, but not zero) and the rounding of both
SAFETY = 2.0
_EPS = float(np.finfo(float).eps)
#: the least bound on a located branch point, in ulps of its value (the bordered
#: determinant's root is found to a few ulps; measured: 12 ulps off the exact Airy
#: onset on elements at S0 = 70.7, where both meshes agree to the last bit)
BP_ULPS = 32


#: Newton iterations of a refined solve at 1e-2 tol: from the interpolated point it
#: converges in a few; where it has not by then it stalls at the finer mesh's rounding
#: (30 cost 0.6 s a point on random set 32's 9000 unknowns), and the solve at the
#: trace's own tol follows
REFINED_NEWTON = 10


def refined_discretisation(basis, N, L, far, tol, coords="plate", breaks=()):
    """The discretisation on which a point of ``(basis, N, L)`` is solved again for its
    estimate. On spectral elements (``breaks``): every element halved, and the domain
    extended to at least ``REFINE_L * L`` by elements as long as the last halved one
    (whole ones: a last element cut short at ``REFINE_L * L`` would set a tiny length
    for the extension of this mesh's own refinement, which a fold's bound makes)."""
    L2 = L * REFINE_L
    if len(breaks):
        p = N // (len(breaks) - 1)
        b = list(breaks)
        new = sorted(b + [0.5 * (b[i] + b[i + 1]) for i in range(len(b) - 1)])
        h = new[-1] - new[-2]
        while new[-1] < L2 - 1e-9 * L2:
            new.append(new[-1] + h)
        return element_discretisation(basis, p, tuple(new), far, tol, coords)
    N2 = max(N + 8, int(math.ceil(N * REFINE_N * REFINE_L / 2) * 2))
    return discretisation(basis, N2, L2, far, tol, coords)


def rounding_level(N, x, p=None):
    """``eps * N**2 * max|Phi|`` (one polynomial of degree ``N``) or, on ``N / p``
    elements of degree ``p``, ``eps * N * max|Phi|``: below this no collocation
    resolves ``x``.

    On elements the residual is evaluated in extended precision (``ElementBasis.operator``
    and ``CompiledBVP``), and Newton is an iterative refinement whose floor is the LU's
    rounding of each correction: ``eps * N`` is a worst case of that (the Airy problem on
    27 313 unknowns: 8e-14, the model 6e-12). Where ``longdouble`` is double (as on
    Windows) the residual is in double and the level ``eps * p * N * max|Phi|`` (each
    element's ``p**2`` accumulated over the elements: 3.4e-10 measured on that Airy
    problem), as it was everywhere until 2026-12-21. With that level the refined solves
    of the bounds stopped at it (their Newton tolerance), and the bounds on elements were
    up to 84 times the true error on the random benchmark (set 10: 8.3 to 84)."""
    if p is None:
        scale = N**2
    else:
        scale = N if EXTENDED else p * N
    return ROUNDING * _EPS * scale * max(float(np.abs(x).max()), 1e-300)


def _secant_along(cn2, base, test, h, xtol, max_iter):
    """Secant in the arclength ``s`` from ``base`` (a point on ``cn2``'s discretisation)
    along ``base.t`` for a zero of ``test(q)``, ``q`` the branch's point at ``s``:
    ``(q, seen, f)``, ``q`` the point where the steps fell below ``xtol`` (None where they
    did not), ``seen`` the ``(s, test)`` pairs evaluated, ``f(s) -> (test, q)``."""
    def f(s):
        if s == 0.0:
            return test(base), base
        q, _ = cn2.keller(base, s, eigen=False)
        if q is None:
            raise ArithmeticError
        return test(q), q
    seen = []
    try:
        s0, s1 = 0.0, h
        f0, _ = f(s0)
        f1, q = f(s1)
        seen += [(s0, f0), (s1, f1)]
        for _ in range(max_iter):
            if f1 == f0:
                break
            s2 = s1 - f1 * (s1 - s0) / (f1 - f0)
            s0, f0 = s1, f1
            s1 = s2
            f1, q = f(s1)
            seen.append((s1, f1))
            if abs(s1 - s0) <= xtol:
                return q, seen, f
    except (ArithmeticError, OverflowError, ValueError):
        pass
    return None, seen, f


def _bp_shift(cn2, base, lam0, tol):
    """The parameter value of the branch point nearest ``base`` (a point on ``cn2``'s
    discretisation) minus ``lam0``: secant on the bordered determinant along the
    branch; ``nan`` when it does not converge."""
    scale = max(1.0, abs(base.lam))
    q, seen, f = _secant_along(cn2, base, lambda q: q.det_sign * math.exp(min(q.logdet - base.logdet, 700.0)),
                               1e-6 * scale, 1e-13 * scale, 30)
    if q is not None:
        return q.lam - lam0
    # the secant stalled (a determinant that changes by many orders over the step, as
    # on spectral elements): bisect a sign change it has seen, if any
    seen.sort()
    for (sa, fa), (sb, fb) in zip(seen, seen[1:]):
        if fa * fb < 0:
            try:
                root = optimize.brentq(lambda v: f(v)[0], sa, sb, xtol=1e-13 * scale, maxiter=100)
                return f(root)[1].lam - lam0
            except (ArithmeticError, OverflowError, ValueError, RuntimeError):
                break
    return float("nan")


def _refined_shift(cn2, y2, fixed, read, tol2):
    """``|y[read] - y2[read]|`` of the refined solution with ``y[fixed]`` held at
    ``y2[fixed]`` (Newton from ``y2``, contracting); ``inf`` where it does not converge
    (at fixed ``lam`` next to a fold, for one)."""
    e = np.zeros(y2.size)
    e[fixed] = 1.0
    res = cn2.correct(y2, e, float(y2[fixed]), contract=True, chord=cn2.sparse, tol=tol2)
    if not res.success:
        return math.inf
    return abs(float(res.y[read]) - float(y2[read]))


def _trivial_bp_shift(cn2, lam0):
    """The branch point of ``cn2``'s trivial solution ``x = 0`` nearest ``lam0``, minus
    ``lam0`` (:meth:`Continuation.trivial_branch_point` from a bracket of ``1e-10``
    grown by 8 up to ``1e-3`` relative); ``nan`` where none is found."""
    scale = max(1.0, abs(lam0))
    try:
        lam, _ = cn2.trivial_branch_point(lam0, 1e-10 * scale, grow=8.0, tries=8)
    except (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError):
        return float("nan")
    return lam - lam0 if lam is not None else float("nan")


#: the key in a bounds' cache of the last sparse factorisation on a refined mesh:
#: ``(refined mesh's key, SuperLU)``, reused by the next point's chord method
_LU_KEY = "_chord_lu"


def _refined(cn, y, t, kind, far, tol, cache):
    """The point ``(y, t)`` of continuation ``cn`` solved again on
    :func:`refined_discretisation`, on its own Keller hyperplane (regular at folds):
    ``(cn2, res, y2, t2, rnd)``, ``res`` None where Newton fails there; ``rnd`` the
    refined mesh's rounding level. ``cache`` keeps a continuation per refined
    discretisation."""
    d = cn.disc
    br = _breaks(d)
    d2 = refined_discretisation(d.basis.kind, d.N, d.L, far, tol, d.coords, br)
    key = (d2.N, d2.L, _breaks(d2), tuple(cn.p), cn.k)
    cn2 = cache.get(key)
    if cn2 is None:
        opts = ContinuationOptions(tol=max(tol * 1e-2, 1e-14), eigen=False, max_newton=REFINED_NEWTON)
        cn2 = cache[key] = Continuation(d2.system, cn.p, cn.k, opts)
        cn2.disc = d2
    x, lam = y[:-1], float(y[-1])
    rnd = rounding_level(d2.N, x, (d2.N // (len(_breaks(d2)) - 1)) if br else None)
    plate = to_plate(cn._params(lam), d.coords)
    # (for the transfer's tail only: a point within rounding of a range's edge, as
    # S0 = -4.6e-14 at a window's end at 0, is taken on it)
    T0, S0, th, dth = (float(v) for v in plate)
    pl = Plate(max(T0, 0.0), max(S0, 0.0), th, dth)
    x2 = _transfer(StartPoint(pl, x, d.basis.kind, d.N, d.L, breaks=br), d2)
    t2 = np.append(_transfer(StartPoint(pl, t[:-1], d.basis.kind, d.N, d.L, breaks=br), d2), t[-1])
    t2 /= math.sqrt(cn2.dot(t2, t2))
    y2 = np.append(x2, lam)
    row = cn2.row(t2)
    # to 1e-2 tol, but not below the refined mesh's own rounding (there Newton
    # stalls); on elements by a chord method: the moved point is within the coarse
    # mesh's error of the refined solution, and each step costs a solve, not an LU
    tol2 = max(cn2.opts.tol, rnd)
    res = None
    reuse = cn2.sparse and kind not in ("BP", "LP")
    if reuse and cache.get(_LU_KEY, (None,))[0] == key:
        # the chord method on the factorisation of the branch's last refined point (a
        # step away: it contracts, more slowly than its own LU, at the cost of a solve
        # a step; an LU of 30 000 unknowns costs tens of them). A branch point's or a
        # fold's tangent and determinant come from res.lu: their own. To a hundredth
        # of tol2: the last step of a chord contracting by q leaves q times itself (its
        # own LU's q is second order, near zero). At a tenth, bounds on random set 10
        # were up to 8 times those from the point's own LU; at a hundredth and at a
        # thousandth alike up to 2.2 times, never below: the refined solve's rounding
        res = cn2.correct(y2, row, row @ y2, chord=True, tol=0.01 * tol2, lu0=cache[_LU_KEY][1], contract=True)
        if not res.success:
            res = None
    if res is None:
        res = cn2.correct(y2, row, row @ y2, chord=cn2.sparse, tol=tol2)
        if reuse and res.success:
            cache[_LU_KEY] = (key, res.lu)
    if not res.success and cn2.sparse:
        res = cn2.correct(y2, row, row @ y2, tol=tol2)
    if not res.success and kind == "BP":
        # a branch point located to the rounding level is singular on the refined
        # mesh too: solve a little along the branch, and locate from there
        h = 1e-6 * max(1.0, abs(lam))
        res = cn2.correct(y2 + h * t2, row, row @ y2 + h)
    if not res.success:
        # at the rounding level a tighter Newton may stall: the trace's own tolerance
        res = newton_at(cn2, y2, row, tol)
    return cn2, res, y2, t2, rnd


def _rounding_shifts(cn, y, t, lu=None):
    """``(in Phi(0), in the parameter)``: how far the point ``y`` (tangent ``t``) of a
    continuation on one polynomial lies from the solution of its own discretisation, the
    residual's linear part evaluated in extended precision
    (``PlateDiscretisation.residual_exact``): one Newton correction on the Keller
    hyperplane, read at the point's parameter and at its ``Phi(0)`` as the bounds read
    the refined solve's. That is the point's rounding error (and any Newton error left),
    measured. ``lu``: the bordered matrix's factorisation at ``y``, where at hand.
    ``None`` on elements (their residual is in extended precision: the model holds) and
    where ``longdouble`` is double.

    Why measured: the modelled level ``eps N'**2 max|Phi|`` over 8, and 64 ulps per
    degree of the stored mesh (``ROUND_OWN``), are worst cases; on random set 58
    (``N = 216``) they were up to 26 times errors of 2e-13 that are the discretisation's,
    while the rounding measured this way is 1e-15 to 1e-14 there. On random set 19
    (``N = 42``), where the errors are the rounding's (5e-15 and 7.5e-15), this
    correction is 4e-15 and 7e-15."""
    exact = getattr(cn.disc, "residual_exact", None)     # one polynomial only
    if exact is None:
        return None
    r = exact(y[:-1], cn._params(float(y[-1])))
    if r is None:
        return None
    if lu is None:
        _, B = cn._bordered(cn.row(t), 0.0)(y)
        lu = lu_factor(B)
    d = lu_solve(lu, np.append(r, 0.0))
    if not np.all(np.isfinite(d)):
        return math.inf, math.inf
    return _on_hyperplane(d, t)


def _on_hyperplane(d, t):
    """A shift ``d`` of a point along its Keller hyperplane (tangent ``t``) read as the
    branch's: ``(in Phi(0) at the point's parameter, in the parameter at its Phi(0))``
    (``inf`` where the tangent has no component to read it with, at a fold)."""
    tp, tl = float(t[0]), float(t[-1])
    dp, dl = float(d[0]), float(d[-1])
    return (abs(dp - tp / tl * dl) if tl != 0 else math.inf,
            abs(dl - tl / tp * dp) if tp != 0 else math.inf)


def refined_errors(cn, pt, kind, far, tol, cache):
    """``(e_phi0, e_param, rounding)``: bounds on the error of the stored point ``pt`` of
    continuation ``cn`` in ``Phi(0)`` (at its parameter value) and in the parameter
    (at its ``Phi(0)``), from the point solved again on :func:`refined_discretisation`
    on its own Keller hyperplane (regular at folds); for a branch point or a fold
    ``e_param`` is the shift of its located value. ``rounding`` is the rounding
    level of the refined solve. ``cache`` keeps a continuation per refined
    discretisation."""
    x = pt.y[:-1]
    if not np.any(x) and kind != "BP":
        return 0.0, 0.0, 0.0
    cn2, res, y2, t2, rnd = _refined(cn, pt.y, pt.t, kind, far, tol, cache)
    if res is None:
        return math.inf, math.inf, rnd
    ulp = _EPS * max(float(np.abs(x).max()), 1e-300)
    tp, tl = float(t2[0]), float(t2[-1])
    slope = abs(tl / tp) if tp != 0 else math.inf
    # the floors in Phi(0) and in the parameter: on one polynomial the rounding of both
    # solutions measured (_rounding_shifts), on elements modelled (their residual is in
    # extended precision already, and the model over ROUND_MODEL_DIV is near the errors)
    # (the straight plate is exact on any mesh: no rounding to measure)
    own, fine = ((0.0, 0.0),) * 2 if not np.any(x) else (
        _rounding_shifts(cn, pt.y, pt.t), _rounding_shifts(cn2, res.y, t2, res.lu))
    if own is None or fine is None:
        floor_phi = max(rnd / ROUND_MODEL_DIV, ROUND_ULPS * ulp,
                        0.0 if len(_breaks(cn.disc)) else ROUND_OWN * cn.disc.N * ulp)
        floor_lam = floor_phi * slope
    else:
        floor_phi = max(ROUND_ULPS * ulp, SAFETY * (own[0] + fine[0]))
        floor_lam = max(ROUND_ULPS * ulp * slope, SAFETY * (own[1] + fine[1]))
    # the refined branch through res.y runs along t2: read at the stored lam and at
    # the stored Phi(0)
    e_phi, e_lam = _on_hyperplane(res.y - y2, t2)
    if not np.any(x):
        e_phi = 0.0     # the straight plate is exact on any mesh
    tail = _cheap(cn2.disc.basis, res.y[:-1], far)
    if kind not in ("BP", "LP") and min(SAFETY * e_phi, SAFETY * e_lam) + tail > tol:
        # above tol by the tangent's correction, which is linear: next to a fold the
        # branch bends away from it over the correction (measured: 9e-11 off in lam at
        # the stored Phi(0), 1.4e-12 the true error). Solved on the refined mesh at the
        # stored lam and at the stored Phi(0) instead, where Newton converges there
        tol2 = max(cn2.opts.tol, rnd)
        e_phi = min(e_phi, _refined_shift(cn2, y2, -1, 0, tol2))
        e_lam = min(e_lam, _refined_shift(cn2, y2, 0, -1, tol2))
    e_phi = max(SAFETY * e_phi, floor_phi) + tail
    e_lam = (max(SAFETY * e_lam, floor_lam) + tail * slope) if tp != 0 else math.inf
    if kind == "BP":
        q = cn2.finish(res, t2, eigen=False)
        # where both meshes locate it alike (the straight plate's, whose modes both
        # resolve), the shift is rounding: the floor is BP_ULPS ulps of the value
        shift = _bp_shift(cn2, q, pt.lam, tol)
        if not math.isfinite(shift) and not np.any(x) and cn2.system.trivial is not None:
            # a branch point of the straight plate: on the refined mesh's straight
            # branch, by the sign of det Jx(0, lam) (the secant along the branch fails
            # where the determinant changes by many orders over its steps: L = 0.1)
            shift = _trivial_bp_shift(cn2, pt.lam)
        e_lam = max(SAFETY * abs(shift), BP_ULPS * _EPS * max(1.0, abs(pt.lam)))
        if not math.isfinite(e_lam):
            e_lam = math.inf
    elif kind == "LP":
        e_lam = _fold_bound(cn2, res, t2, pt.lam, far, tol, cache, e_lam)
    return e_phi, e_lam, rnd


def _fold_bound(cn2, res, t2, lam0, far, tol, cache, fallback):
    """The bound on a fold's located value ``lam0`` from the fold located on the
    refined mesh (through ``res``, its point on the stored fold's hyperplane) and on
    that mesh's own refinement: ``SAFETY`` times the sum of the two shifts.

    The hyperplane's point alone is off the refined fold by a term second order in
    their distance along the branch, which can cancel the shift (random set 54: a
    bound 2 % below the truth); and at the rounding level (thousands of unknowns on
    elements) the refined mesh's fold is off the truth by about as much as the stored
    one, so the first shift alone does not bound the error either: the second, the
    refined mesh's own, is added. ``fallback`` (the hyperplane's estimate) where the
    fold is not found on the refined mesh; the larger of it and the first shift where
    it is not found on that mesh's refinement."""
    shift, q = _lp_shift(cn2, cn2.finish(res, t2, eigen=False), lam0)
    if not math.isfinite(shift):
        return fallback
    floor = BP_ULPS * _EPS * max(1.0, abs(lam0))
    cn3, res3, y3, t3, _ = _refined(cn2, q.y, q.t, "LP", far, tol, cache)
    shift2 = _lp_shift(cn3, cn3.finish(res3, t3, eigen=False), q.lam)[0] if res3 is not None else math.nan
    if not math.isfinite(shift2):
        return max(fallback, SAFETY * abs(shift), floor)
    return max(SAFETY * (abs(shift) + abs(shift2)), floor)


def _lp_shift(cn2, base, lam0):
    """The parameter value of the fold nearest ``base`` (a point on ``cn2``'s
    discretisation) minus ``lam0``, and the fold: secant on the tangent's parameter
    component along the branch (it changes sign at the fold, linearly); ``(nan,
    None)`` when it does not converge. The fold's value is quadratic in the distance
    along the branch: steps of 1e-8 are plenty."""
    scale = max(1.0, abs(base.lam))
    q, _, _ = _secant_along(cn2, base, lambda q: float(q.t[-1]), 1e-6 * scale, 1e-8 * scale, 20)
    return (q.lam - lam0, q) if q is not None else (math.nan, None)


def newton_at(cn2, y, row, tol):
    """Newton on ``cn2``'s hyperplane ``row`` through ``y`` at ``tol`` (not its options'),
    30 iterations at most; the result, or None."""
    res = cn2.correct(y, row, row @ y, max_iter=30, tol=tol)
    return res if res.success else None


def _cheap(basis, x, far):
    end = abs(float(x[-1]))
    return max(end**3 / 6 if far == "robin" else end, float(np.abs(basis.last_coefficients(x)).max()))


def sample_indices(kinds, cheap, tol, every=EVERY):
    """The points of a branch solved again on the refined discretisation: every
    ``every``-th, the special ones, the first and the last, and any whose tail
    estimate is within ``NEAR_TOL`` of ``tol``."""
    n = len(kinds)
    out = {0, n - 1} | set(range(0, n, every))
    out |= {i for i in range(n) if kinds[i] or cheap[i] * NEAR_TOL > tol}
    return sorted(i for i in out if 0 <= i < n)


def interpolate_bounds(idx, bounds, cheap):
    """The bound at every point from the ``bounds`` at the sampled ``idx``: at a
    point between two samples, the larger of the two, scaled up by the point's
    tail estimate over the larger of theirs when that ratio exceeds one (where the
    tail grows between two samples the error is taken to grow as much). A point
    whose tail estimate is within ``NEAR_TOL`` of ``tol`` is always a sample
    (:func:`sample_indices`)."""
    n = len(cheap)
    out = np.empty(n)
    pos = {j: k for k, j in enumerate(idx)}
    for i in range(n):
        if i in pos:
            out[i] = bounds[pos[i]]
            continue
        k = int(np.searchsorted(idx, i))
        a, b = idx[k - 1], idx[k]
        ref = max(cheap[a], cheap[b])
        scale = max(1.0, cheap[i] / ref) if ref > 0 else 1.0
        out[i] = max(bounds[pos[a]], bounds[pos[b]]) * scale
    return out
