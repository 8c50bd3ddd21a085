"""Onset curves: a branch point of the straight plate continued in a second parameter."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .core.codim2 import trivial_branch_point_system
from .core.continuation import ContinuationOptions, Continuation
from .core.switching import null_vector
from .plate.model import PARAMS, Plate, c_coefficient, choose_resolution, plate_residual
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

    def __len__(self):
        return len(self.values)


def trace_onset(plate, param, along, stop, *, tol=1e-10, basis="chebyshev", N=None, L=None,
                ds_max=None, max_steps=2000, mode=1, search_stop=None):
    """Continue the ``mode``-th branch point of the straight plate in ``param`` along ``along``.

    The branch point is first found the usual way (a trace of the straight plate
    in ``param`` from its value in ``plate`` to ``search_stop``, with detection
    by the sign of ``det Jx``); it is then continued in ``along`` from its value
    in ``plate`` to ``stop`` as the regular system ``Jx(0, p) v = 0, l . v = 1``.

    Returns
    -------
    OnsetCurve
    """
    from .trace import trace, _real
    if param not in PARAMS or along not in PARAMS or param == along:
        raise ValueError(f"param and along must be two different names of {PARAMS}, got {param!r}, {along!r}")
    if plate.dtheta != 0:
        raise ValueError("onset curves are branch points of the straight plate, which needs dtheta = 0")
    stop = _real("stop", stop)
    a0 = getattr(plate, along)
    lo2, hi2 = min(a0, stop), max(a0, stop)
    if search_stop is None:
        raise ValueError("search_stop (the end of the search for the branch point in param) is required")
    # resolution over both windows
    cs = []
    v1 = getattr(plate, param)
    for u in (v1, search_stop):
        for w_ in np.linspace(lo2, hi2, 21):
            q = plate.as_dict()
            q[param], q[along] = u, w_
            cs.append(c_coefficient(q["S0"], q["theta_e"], q["dtheta"], 0.0))
    N_auto, L_auto = choose_resolution(min(cs), max(cs), tol, basis)
    N = N or N_auto
    L = L or L_auto
    diag = trace(plate, param, search_stop, switch=False, eigen=False, tol=tol, basis=basis, N=N, L=L)
    bps = [s for s in diag.special if s.kind == "BP"]
    if len(bps) < mode:
        raise RuntimeError(f"no branch point number {mode} of the straight plate in {param} up to {search_stop:g}")
    bp = bps[mode - 1]
    disc = discretisation(basis, int(N), float(L), "robin", tol)
    k1, k2 = PARAMS.index(param), PARAMS.index(along)
    p = np.array([getattr(plate, n) for n in PARAMS])
    p[k1] = bp.value
    # null vector at the branch point, W-normalised
    cont1 = Continuation(disc.system, p, k1, ContinuationOptions(tol=tol, eigen=False))
    from .core.continuation import ContPoint
    y_bp = np.zeros(disc.N + 2)
    y_bp[-1] = bp.value
    v, _ = null_vector(cont1, ContPoint(y_bp, y_bp, 1.0, 0.0))
    w = disc.basis.w
    v = v / math.sqrt(np.sum(w * v * v))
    if v[0] < 0:
        v = -v
    x, ps, r = plate_residual(disc.basis, "robin")
    system = trivial_branch_point_system(x, ps, r, np.zeros(disc.N + 1), k1, w, v, name=f"onset_{basis}_{N}")
    system.param_names = PARAMS
    opts = ContinuationOptions(tol=tol, eigen=False, ds_max=ds_max, max_steps=max_steps)
    cont = Continuation(system, p, k2, opts)
    y0 = np.append(np.append(v, bp.value), a0)
    t0 = np.zeros_like(y0)
    t0[-1] = math.copysign(1.0, stop - a0)
    first = cont.initial_point(y0, t0)
    curve = OnsetCurve(param, along, basis, disc.N, disc.L, tol, plate.as_dict(), disc.basis.S.copy())

    def store(pt):
        curve.values.append(float(pt.y[-2]))
        curve.along_values.append(float(pt.y[-1]))
        curve.modes.append(pt.y[:-2].copy())
    store(first)
    res = cont.run(first, lo2, hi2, stop, on_point=store)
    curve.end_reason = res.end_reason
    log.info("onset curve %s(%s): %d points, ended: %s", param, along, len(curve), curve.end_reason)
    return curve
