"""Onset curves: a branch point of the straight plate continued in a second parameter."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .core.codim2 import trivial_branch_point_system
from .core.continuation import ContinuationOptions, Continuation
from .core.switching import null_vector
from .core.continuation import ContPoint
from .plate.model import ALL_PARAMS, COORDS, c_range, choose_resolution, coords_of, plate_residual
from .plate.problem import discretisation

log = logging.getLogger(__name__)


@dataclass
class OnsetCurve:
    """Points ``(values, along_values)`` where the straight plate has a branch point.

    Attributes
    ----------
    param : str
        The parameter solved for (e.g. ``"T0"``).
    along : str
        The parameter continued (e.g. ``"S0"``).
    values, along_values : ndarray, shape (n,)
    modes : ndarray, shape (n, N+1)
        The neutral mode (null vector, ``sum(w v**2) = 1``) at every point.
    """

    param: str
    along: str
    basis: str
    N: int
    L: float
    tol: float
    fixed: dict
    S: np.ndarray
    values: list = field(default_factory=list)
    along_values: list = field(default_factory=list)
    modes: list = field(default_factory=list)
    end_reason: str = ""
    coords: str = "plate"
    #: "numeric" (continued branch point, with modes) or "exact" (Airy formula)
    kind: str = "numeric"
    label: str = ""

    def __len__(self):
        return len(self.values)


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
    if param not in ALL_PARAMS or along not in ALL_PARAMS or param == along:
        raise ValueError(f"param and along must be two different names of {ALL_PARAMS}, got {param!r}, {along!r}")
    used = (param, along, search_param)
    coords = "thickness" if any(coords_of(u) == "thickness" for u in used) else "plate"
    if any(u not in COORDS[coords] for u in used):
        raise ValueError(f"{param}, {along} and {search_param} must be parameters of one coordinate system")
    if plate.dtheta != 0:
        raise ValueError("onset curves are branch points of the straight plate, which needs dtheta = 0")
    if search_stop is None:
        raise ValueError("search_stop (where the search for the branch point ends) is required")
    stops = [stop] if np.isscalar(stop) else list(stop)
    stops = [_real("stop", s) for s in stops]
    names = COORDS[coords]
    diag = trace(plate, search_param, search_stop, switch=False, eigen=False, tol=tol, basis=basis, N=N, L=L)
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
