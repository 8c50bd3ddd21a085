"""Branches of the imperfect plate that its primary branch does not reach.

With contact-angle hysteresis (``dtheta != 0``) the pitchfork of the straight plate
unfolds: one half of each bent branch joins the nearly straight primary branch, the
other half becomes a branch of its own, disconnected from it. Continuation from the
primary branch never finds it, yet it holds stable bent states (fig:h4 of the paper,
and the hysteresis window of a phase map). :func:`trace_disconnected` reaches it the
way the ``h4`` scene does by hand: trace the symmetric plate (``dtheta = 0``) over the
window, take a point on each of its bent branches, continue it in ``dtheta`` to the
plate's value, and trace from there in the parameter both ways.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from .diagram import Diagram

log = logging.getLogger(__name__)

#: the seeds on a bent branch of the symmetric plate, tried in turn: its stored points
#: with ``|Phi(0)|`` nearest these (strongly bent states first: the imperfection moves
#: them least, while near the pitchfork a seed's branch may turn back in ``dtheta``
#: before reaching the plate's value)
SEED_PHI0 = (1.2, 0.9, 0.5)
#: steps of a seed's continuation in ``dtheta`` (one that needs more wanders through folds)
SEED_STEPS = 80
#: a landing point within this distance, in the ``(parameter, Phi(0))`` plane, of a
#: branch already traced is on that branch (distinct branches of the plate at one
#: parameter value are tenths apart in ``Phi(0)``; a polyline of stored points follows
#: its branch to about a hundredth)
SAME_BRANCH = 0.02


def trace_disconnected(plate, param, stop, *, known=None, stable_only=True, **options):
    """The branches of ``plate`` (``dtheta != 0``) over the window from its ``param``
    to ``stop`` that leave from the bent branches of the symmetric plate.

    Parameters
    ----------
    plate : Plate
        With ``dtheta != 0``.
    param : str
        The continued parameter (not ``dtheta``).
    stop : float
    known : Diagram, optional
        Branches already traced (typically ``trace(plate, param, stop)``): a landing
        point on one of them is not traced again.
    stable_only : bool
        Seed only from the bent branches that hold a stable state at ``dtheta = 0``
        (what a phase map asks for: a branch unstable throughout stays so under a
        small imperfection, except near its special points, so this is a heuristic;
        False seeds from every bent branch, at several times the cost).
    **options
        Passed to every :func:`elastobif.trace` (``tol``, ``phi0_max``, ...).

    Returns
    -------
    Diagram
        The new branches (none where every landing point was known), each traced
        without switching; ``meta["notes"]`` says which seeds did not reach ``dtheta``.
    """
    from .trace import trace
    if param == "dtheta":
        raise ValueError("trace_disconnected continues in dtheta itself: choose another parameter")
    if plate.dtheta == 0:
        raise ValueError("dtheta = 0: the plate is symmetric and every branch connects to the straight one")
    opts = {k: v for k, v in options.items() if k not in ("switch", "depth")}
    plain = {k: v for k, v in opts.items() if k != "at"}
    v0 = getattr(plate, param)
    lo, hi = min(v0, stop), max(v0, stop)
    sym = trace(plate.with_param("dtheta", 0.0), param, stop, **opts)
    out = Diagram(meta={"command": "trace_disconnected", "notes": []})
    seen = list(known.branches) if known is not None else []
    for j, b in enumerate(sym.branches):
        if not b.parent or len(b) < 3 or (stable_only and 0 not in list(b.n_unstable)):
            continue
        phi = np.abs(np.asarray(b.phi0, dtype=float))
        inside = [i for i in range(1, len(b) - 1) if lo < b.values[i] < hi]
        seeds = []
        for target in SEED_PHI0:
            if inside:
                i = min(inside, key=lambda k: abs(phi[k] - target))
                if i not in seeds:
                    seeds.append(i)
        h = None
        for i in seeds:
            h = trace(sym.point(f"b{j}:{i}"), "dtheta", plate.dtheta, switch=False,
                      **{"max_steps": SEED_STEPS, **plain, "estimates": False})
            if h.branches[0].end_reason == "stop":
                break
            log.debug("seed b%d:%d did not reach dtheta = %g (%s)", j, i, plate.dtheta, h.branches[0].end_reason)
            h = None
        if h is None:
            if seeds:
                note = (f"no seed on the bent branch from {b.parent} of the symmetric plate reached "
                        f"dtheta = {plate.dtheta:g}")
                log.info("%s", note)
                out.meta["notes"].append(note)
            continue
        hb = h.branches[0]
        v, ph = float(b.values[i]), float(hb.phi0[-1])
        if any(_near(k, param, v, ph) for k in seen + out.branches):
            continue
        land = h.point("b0:-1")
        for end in (lo, hi):
            if math.isclose(v, end, rel_tol=0, abs_tol=1e-12):
                continue
            out.extend(trace(land, param, end, switch=False, **opts))
    return out


def _near(branch, param, v, phi0):
    """``(v, phi0)`` lies within :data:`SAME_BRANCH` of the polyline of ``branch``'s
    stored points (in the ``(param, Phi(0))`` plane)."""
    if branch.param != param or len(branch) < 2:
        return False
    x = np.asarray(branch.values, dtype=float)
    y = np.asarray(branch.phi0, dtype=float)
    p = np.array([v, phi0])
    a = np.column_stack([x[:-1], y[:-1]])
    d = np.column_stack([x[1:], y[1:]]) - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    dist = np.hypot(*(a + t[:, None] * d - p).T)
    return bool(dist.min() < SAME_BRANCH)
