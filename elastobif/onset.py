"""Codimension two for the plate: onset curves (a branch point of the straight
plate continued in a second parameter) and fold curves (a fold of any branch,
continued the same way: with hysteresis, the boundary of the hysteresis region)."""

from __future__ import annotations

import logging
import math
import numpy as np

from .core.codim2 import continue_fold, fold_null_vector, fold_system, trivial_branch_point_system
from .core.continuation import ContinuationOptions, Continuation
from .core.switching import null_vector
from .core.continuation import ContPoint
from .core.threads import single_threaded
from .diagram import OnsetCurve  # noqa: F401  (its home was here)
from .plate.model import ALL_PARAMS, COORDS, c_range, choose_resolution, coords_of, plate_residual
from .plate.problem import discretisation

log = logging.getLogger(__name__)


def _curve_coords(param, along, search_param):
    """The coordinate system of a curve's three parameters (they must share one)."""
    if param not in ALL_PARAMS or along not in ALL_PARAMS or param == along:
        raise ValueError(f"param and along must be two different names of {ALL_PARAMS}, got {param!r}, {along!r}")
    used = (param, along, search_param)
    coords = "thickness" if any(coords_of(u) == "thickness" for u in used) else "plate"
    if any(u not in COORDS[coords] for u in used):
        raise ValueError(f"{param}, {along} and {search_param} must be parameters of one coordinate system")
    return coords


@single_threaded
def trace_onset(plate, param, along, stop, *, search_param=None, search_stop=None, mode=1,
                param_range=(0.0, math.inf), tol=1e-10, basis="chebyshev", N=None, L=None,
                ds_max=None, max_steps=2000):
    """Continue the ``mode``-th branch point of the straight plate in a second parameter.

    The branch point is found the usual way, by tracing the straight plate in
    ``search_param`` (default ``param``) from its value in ``plate`` to
    ``search_stop`` with detection by the sign of ``det Jx``. It is then
    continued along ``along`` as the regular system ``Jx(0, p) v = 0, l . v = 1``
    in the unknowns ``(v, param)``, towards ``stop`` (a value, or a pair
    ``(lo, hi)`` to go both ways), until ``param`` leaves ``param_range``.

    Returns
    -------
    OnsetCurve
        Points ordered by ``along``.
    """
    from .trace import trace, _real
    search_param = search_param or param
    coords = _curve_coords(param, along, search_param)
    if plate.dtheta != 0:
        raise ValueError("onset curves are branch points of the straight plate, which needs dtheta = 0")
    if search_stop is None:
        raise ValueError("search_stop (where the search for the branch point ends) is required")
    stops = [stop] if np.isscalar(stop) else list(stop)
    stops = [_real("stop", s) for s in stops]
    names = COORDS[coords]
    # (a search: the curve's points are solved on the branch-point system itself)
    diag = trace(plate, search_param, search_stop, switch=False, eigen=False, tol=tol, basis=basis, N=N, L=L,
                 estimates=False)
    bps = [s for s in diag.special if s.kind == "BP"]
    if len(bps) < mode:
        raise RuntimeError(f"no branch point number {mode} of the straight plate in {search_param} "
                           f"up to {search_stop:g}")
    bp = bps[mode - 1]
    plate_bp = diag.branches[bp.branch].plate_at(bp.index)
    a0 = getattr(plate_bp, along)
    lo2, hi2 = min([a0] + stops), max([a0] + stops)
    # resolution over the along-window, at the branch point's param and its range
    N_auto, L_auto = choose_resolution(*c_range(plate_bp, along, lo2, hi2), tol, basis)
    N, L = N or N_auto, L or L_auto
    disc = discretisation(basis, int(N), float(L), "robin", tol, coords)
    k1, k2 = names.index(param), names.index(along)
    p = np.array([getattr(plate_bp, n) for n in names])
    # null vector at the branch point, W-normalised
    cont1 = Continuation(disc.system, p, k1, ContinuationOptions(tol=tol, eigen=False))
    y_bp = np.zeros(disc.N + 2)
    y_bp[-1] = p[k1]
    v, _ = null_vector(cont1, ContPoint(y_bp, y_bp, 1.0, 0.0))
    w = disc.basis.w
    v = v / math.sqrt(np.sum(w * v * v))
    if v[0] < 0:
        v = -v
    x, ps, g, A = plate_residual(disc.basis, "robin", coords)
    system = trivial_branch_point_system(x, ps, g, np.zeros(disc.N + 1), k1, w, v, names,
                                         name=f"onset_{basis}_{disc.N}", linear=A)
    opts = ContinuationOptions(tol=tol, eigen=False, ds_max=ds_max, max_steps=max_steps)
    curve = OnsetCurve(param, along, basis, disc.N, disc.L, tol, plate_bp.coords(coords), disc.basis.S.copy(),
                       coords=coords)
    pieces, reasons = [], []
    for s_ in stops:
        if s_ == a0:
            continue
        cont = Continuation(system, p, k2, opts)
        cont.monitor_bounds = param_range
        cont.monitor_reason = f"{param} left [{param_range[0]:g}, {param_range[1]:g}]"
        y0 = np.concatenate((v, [p[k1], a0]))
        t0 = np.zeros_like(y0)
        t0[-1] = math.copysign(1.0, s_ - a0)
        first = cont.initial_point(y0, t0)
        res = cont.run(first, min(a0, s_), max(a0, s_), s_)
        pts = res.points if s_ > a0 else res.points[::-1]
        pieces.append(pts)
        reasons.append(res.end_reason)
    pts = pieces[0] if len(pieces) == 1 else (pieces[0] + pieces[1][1:] if pieces[0][-1].lam == a0
                                              else pieces[1] + pieces[0][1:])
    for pt in pts:
        curve.values.append(float(pt.y[-2]))
        curve.along_values.append(float(pt.y[-1]))
        curve.modes.append(pt.y[:-2].copy())
    curve.end_reason = "; ".join(reasons)
    log.info("onset curve %s(%s): %d points, ended: %s", param, along, len(curve), curve.end_reason)
    return curve


def _physical_range(param, plate):
    """The range of ``param`` in which the plate is defined (a fold curve ends at its edge)."""
    if param == "theta_e":
        h = abs(plate.dtheta) / 2
        return (h, math.pi - h)
    if param == "dtheta":
        m = 2 * min(plate.theta_e, math.pi - plate.theta_e)
        return (-m, m)
    return (0.0, math.inf)


@single_threaded
def fold_curve(plate, param, along, stop, *, search_param=None, search_stop=None, fold=1, param_range=None,
               at=(), tol=1e-10, basis="chebyshev", N=None, L=None, ds_max=None, max_steps=2000):
    """Continue the ``fold``-th fold of the plate's primary branch in a second parameter.

    The fold is found by tracing the plate (any ``dtheta``: with hysteresis the
    branch connected to the nearly straight plate turns at the fold of the
    unfolded pitchfork) in ``search_param`` (default ``param``) to ``search_stop``.
    It is then continued along ``along`` as the regular system
    ``r(Phi, p) = 0, Jx v = 0, l . v = 1`` in the unknowns ``(Phi, v, param)``
    (:func:`elastobif.core.codim2.fold_system`), towards ``stop`` (a value, or a
    pair ``(lo, hi)`` to go both ways), until ``param`` leaves ``param_range``
    (default: its physical range), or the fold stops being one: at a cusp, or at
    a branch point (the end reason says which, and where).

    ``dtheta = 0`` itself is no place for a fold curve in ``dtheta`` to end: there
    the unfolded pitchfork is the pitchfork again, a branch point of the straight
    plate where ``G`` has its corner (docs/model.md) and the fold system is
    singular. Stop short of it; the fold tends to the exact onset as
    ``|dtheta|**(1/2)`` (tests/test_codim2.py).

    Parameters
    ----------
    at : sequence of float
        Values of ``along`` at which the curve has a point exactly.

    Returns
    -------
    OnsetCurve
        ``kind = "LP"``, points ordered by ``along``; ``fixed`` holds the fold's
        parameters in the curve's coordinates.
    """
    from .trace import _real, _transfer, resolution, trace
    search_param = search_param or param
    coords = _curve_coords(param, along, search_param)
    if search_stop is None:
        raise ValueError("search_stop (where the search for the fold ends) is required")
    if isinstance(fold, bool) or not isinstance(fold, int) or fold < 1:
        raise ValueError(f"fold must be a positive integer, got {fold!r}")
    stops = [stop] if np.isscalar(stop) else list(stop)
    stops = [_real("stop", s) for s in stops]
    at = [_real("at", a) for a in at]
    names = COORDS[coords]
    diag = trace(plate, search_param, search_stop, switch=False, eigen=False, tol=tol, basis=basis,
                 estimates=False)
    lps = [s for s in diag.special if s.kind == "LP"]
    if len(lps) < fold:
        raise RuntimeError(f"no fold number {fold} on the branch traced in {search_param} "
                           f"up to {search_stop:g} (folds found: {len(lps)})")
    sp = diag.point(lps[fold - 1].label)
    plate_lp = sp.plate
    a0 = getattr(plate_lp, along)
    for s_ in stops:
        try:
            plate_lp.with_param(along, s_)
        except ValueError as exc:
            raise ValueError(f"stop={s_!r} is outside the range of {along}: {exc}") from None
    lo2, hi2 = min([a0] + stops), max([a0] + stops)
    if param_range is None:
        param_range = _physical_range(param, plate_lp)
    # resolution over the along-window at the fold's Phi(0), and at least the trace's
    phi0 = float(sp.profile[0])
    if N is None or L is None:
        N_auto, L_auto = resolution(plate_lp, along, lo2, hi2, tol, basis, phi0, L=L)
        if sp.basis == basis:
            N_auto, L_auto = max(N_auto, sp.N), max(L_auto, sp.L)
        N, L = N or N_auto, L or L_auto
    disc = discretisation(basis, int(N), float(L), "robin", tol, coords)
    k1, k2 = names.index(param), names.index(along)
    p = np.array([getattr(plate_lp, n) for n in names])
    x0 = _transfer(sp, disc)
    w = disc.basis.w
    v0, _ = fold_null_vector(disc.compiled, x0, p, w)
    x, ps, g, A = plate_residual(disc.basis, "robin", coords)
    fs = fold_system(x, ps, g, k1, w, v0, names, name=f"fold_{basis}_{disc.N}", linear=A,
                     check=disc.system.check, resolved=disc.system.resolved)
    opts = ContinuationOptions(tol=tol, eigen=False, ds_max=ds_max, max_steps=max_steps)
    curve = OnsetCurve(param, along, basis, disc.N, disc.L, tol, plate_lp.coords(coords), disc.basis.S.copy(),
                       coords=coords, kind="LP")
    z0 = np.concatenate((x0, v0, [p[k1]]))
    pieces, reasons = [], []
    for s_ in stops:
        if s_ == a0:
            continue
        lo, hi = min(a0, s_), max(a0, s_)
        res = continue_fold(fs, p, k2, z0, lo, hi, s_, opts, at=[a for a in at if lo <= a <= hi],
                            lam1_range=param_range,
                            lam1_reason=f"{param} left [{param_range[0]:g}, {param_range[1]:g}]")
        rows = list(zip(res.points, res.a, res.b))
        # ordered by along: a piece below the start ends on it, one above starts on it
        pieces.append(rows if s_ > a0 else rows[::-1])
        reasons.append(res.end_reason)
    below = [pc for s_, pc in zip([s for s in stops if s != a0], pieces) if s_ < a0]
    above = [pc for s_, pc in zip([s for s in stops if s != a0], pieces) if s_ > a0]
    rows = (below[0] if below else []) + (above[0][1 if below else 0:] if above else [])
    n = disc.N + 1
    for pt, a, b in rows:
        curve.values.append(float(pt.y[2 * n]))
        curve.along_values.append(float(pt.y[-1]))
        curve.profiles.append(pt.y[:n].copy())
        curve.modes.append(pt.y[n:2 * n].copy())
        curve.tests_a.append(a)
        curve.tests_b.append(b)
    curve.end_reason = "; ".join(reasons)
    log.info("fold curve %s(%s): %d points, ended: %s", param, along, len(curve), curve.end_reason)
    return curve


def exact_onset(plate, param, along, along_values, near):
    """The straight plate's exact onset (the Airy formula of docs/model.md, at
    ``dtheta = 0``): for every value of ``along``, the root in ``param`` of the onset
    equation nearest ``near`` (then nearest the previous root). ``nan`` where no
    root is found within a factor 4 of the search interval around it.

    This is the pitchfork a fold curve is drawn against, and the limit of a fold
    curve in ``dtheta`` as ``dtheta -> 0``.
    """
    from scipy import optimize
    from .plate.linear import onset_function
    base = plate.with_(dtheta=0.0)

    def f(q, a):
        try:
            pl = base.with_param(along, a).with_param(param, q)
        except ValueError:
            return math.nan
        return float(onset_function(pl.T0, pl.S0, pl.theta_e))
    out = []
    guess = float(near)
    for a in np.atleast_1d(np.asarray(along_values, dtype=float)):
        h = 1e-3 * max(abs(guess), 1.0)
        root = math.nan
        for _ in range(12):
            lo_, hi_ = guess - h, guess + h
            f_lo, f_hi, f_0 = f(lo_, a), f(hi_, a), f(guess, a)
            if f_0 == 0.0:
                root = guess
                break
            if f_lo * f_0 <= 0 or f_0 * f_hi <= 0:
                a_, b_ = (lo_, guess) if f_lo * f_0 <= 0 else (guess, hi_)
                root = optimize.brentq(lambda q: f(q, a), a_, b_, xtol=1e-15, rtol=4 * np.finfo(float).eps)
                break
            h *= 2
        out.append(root)
        if math.isfinite(root):
            guess = root
    return np.array(out)
