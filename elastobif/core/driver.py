"""One generic driver of a bifurcation diagram, for any discretised problem.

From the first point(s) of a branch in one parameter, :func:`trace_diagram`

* continues the primary branch (two halves from a singular start) to ``stop``;
* at every branch point it finds, follows the branches that leave it (both
  halves), and so on to ``depth`` levels (breadth first);
* labels the special points in the order they are stored, one counter per kind
  (``BP1, BP2, ..., LP1, ..., AT1, ...``);
* ends a branch that runs into a branch point already labelled (``"reached
  known branch point"``), and goes on from one that arrives at the trivial
  branch of a symmetric problem along the trivial branch and along the mirror
  half;
* re-discretises a branch that outgrows its discretisation (end reason
  ``"resolution: ..."``) through a callback, and goes on with it;
* reports every point, branch and end to a :class:`Recorder` (which writes the
  caller's diagram and its live archive) and to an optional progress callback.

It knows nothing of the problem beyond :class:`~elastobif.core.continuation.Continuation`:
the plate's :func:`elastobif.trace` is one layer on it.
"""

from __future__ import annotations

import logging
import math
import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from .continuation import BranchResult, ContPoint, Continuation
from .newton import newton
from .switching import branch_starts, null_vector

log = logging.getLogger(__name__)


class Recorder(Protocol):
    """What :func:`trace_diagram` tells the caller; the caller keeps the diagram.

    Branches are numbered ``0, 1, ...`` in the order :meth:`new_branch` returns
    them. Every method is called from the driver only, in this order for a branch:
    ``new_branch``, ``store`` (its first point, then every point as it is
    accepted, with :meth:`update` after each), possibly ``rewrite`` (then more
    ``store``), and ``end_branch`` once, followed by ``update``.
    """

    def new_branch(self, parent: str, cont: Continuation, first_value: float) -> int:
        """Open a branch; ``parent`` is the label of the branch point it leaves
        (``""`` for the primary branch), ``cont`` its continuation (discretisation)
        and ``first_value`` the parameter at its first point. Returns its index,
        the number of branches opened before it."""
        ...

    def store(self, branch: int, point: ContPoint, label: str) -> None:
        """Append ``point`` to ``branch``. ``label`` (``"BP3"``, ``"LP1"``...) is
        ``""`` for a point that is not a special point of the diagram (a regular
        point, or the first point of a branch that leaves a labelled one); the
        point's kind is then to be stored as ``""`` whatever ``point.kind`` says."""
        ...

    def rewrite(self, branch: int, cont: Continuation, points: list) -> None:
        """Replace every stored point of ``branch`` by ``points`` (one for one, same
        order, same labels), solved on the finer ``cont`` it goes on with."""
        ...

    def end_branch(self, branch: int, end_reason: str, notes: list) -> None:
        """``branch`` is finished: why it ended, and what the continuation could
        not settle on it (messages, each once)."""
        ...

    # optional: ``mirrored(branch, source)``, called before ``end_branch`` of a branch
    # stored as the mirror image of ``source`` (what is known of ``source``'s points,
    # such as error bounds, holds for it point by point)
    # optional: ``unresolved(branch) -> str``, called when a branch has ended and
    # before ``end_branch``: a reason (``"error bound ..."``) when its stored points
    # are not resolved to tol, and the driver then solves them again on a finer
    # discretisation (``refine``, then ``rewrite``) and asks again; ``""`` when
    # they are (or nothing finer would help)

    def update(self, force: bool = False) -> None:
        """A chance to write a live archive (``force``: now, the run is failing)."""
        ...


@dataclass
class TracedBranch:
    """One branch as the driver traced it.

    Attributes
    ----------
    index : int
        Its number (the :class:`Recorder`'s).
    parent : str
        Label of the branch point it leaves (``""`` for a primary branch).
    result : BranchResult
        Every stored point in order (after any re-discretisation, on the last
        one), the end reason, the indices of its branch points and folds, notes.
    cont : Continuation
        The continuation it ended on (a re-discretised one after a refinement).
    labels : dict
        Point index -> label of its labelled points.
    """

    index: int
    parent: str
    result: BranchResult
    cont: Continuation
    labels: dict = field(default_factory=dict)


#: ``refine(cont, points, why) -> (new_cont, new_points, why_not)``: a finer
#: discretisation for a branch whose continuation ended with ``why`` (a
#: ``"resolution: ..."`` reason), and its points solved on it one for one (kinds,
#: stability kept); ``(None, None, reason)`` when there is none.
Refine = Callable[[Continuation, list, str], tuple]


def start_points(cont, x0, v0, stop, kind="", tol=None):
    """The first point(s) of a trace: ``[point]`` at a regular start, two points
    (the two halves of the branch) at a fold or a branch point.

    Parameters
    ----------
    cont : Continuation
    x0 : ndarray, shape (n,)
        State at the start value (a guess: polished here).
    v0 : float
        Start value of the continued parameter.
    stop : float
        End value: the first tangent points towards it.
    kind : {"", "BP", "LP"}
        What ``x0`` was stored as (a restart from a special point).
    tol : float, optional
        Newton tolerance (default: the continuation's).

    Returns
    -------
    list of ContPoint

    Notes
    -----
    A stored fold or branch point is singular: ``Jx`` has a null vector ``v``, and
    Newton at fixed parameter does not converge (its steps stay at the rounding
    level of ``1 / sigma_min``). A state whose residual is already below ``tol``
    on this discretisation is taken as it is; otherwise it is polished on the
    hyperplane ``<v, x> = <v, x0>`` in ``(x, param)``, regular at a fold. Then:

    * ``J_param`` outside the range of ``Jx``: the branch through it has tangent
      ``~ (v, 0)``; both halves are traced (a fold of the new parameter when it was
      stored as a fold; a branch point met by a symmetry-breaking parameter, such
      as the plate's ``dtheta`` at a pitchfork of the straight plate, is passed
      through);
    * a branch point (``J_param`` in the range): the branch that carries the
      parameter has tangent ``(w, 1)`` with ``Jx w = -J_param``, ``w`` orthogonal to
      ``v``; the first point is kind ``"BP"`` and switching leaves it along ``v``.
    """
    tol = cont.opts.tol if tol is None else tol
    sysm = cont.system
    cb = sysm.compiled
    p = cont._params(v0)
    res = newton(lambda x: cb.eval(x, p)[:2], x0, tol, max_iter=60, check=sysm.check, damped=True,
                 sparse=sysm.sparse)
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
            raise RuntimeError(f"no solution at the start ({sysm.param_names[cont.k]} = {v0:g}): "
                               f"{res.message}")
        x = pt.y[:-1]
    y = np.append(x, v0)
    probe = ContPoint(y, np.zeros(cont.n + 1), 0.0, 0.0)
    v, _ = null_vector(cont, probe)
    _, Jx, Jp = cb.eval(x, p)
    Jp = np.asarray(Jp[:, cont.k].toarray()).ravel() if hasattr(Jp, "toarray") else Jp[:, cont.k].copy()
    # [Jx v; v' 0] is regular at a simple singular point: solve Jx w + mu v = -Jp, v.w = 0
    n = cont.n
    if sysm.sparse:
        A = sps.bmat([[sps.csc_matrix(Jx), sps.csc_matrix(v[:, None])], [sps.csc_matrix(v[None, :]), None]],
                     format="csc")
        sol = spla.spsolve(A, np.append(-Jp, 0.0))
        Jx_w = Jx @ sol[:n]
    else:
        Jx = np.array(Jx)
        A = np.zeros((n + 1, n + 1))
        A[:n, :n], A[:n, n], A[n, :n] = Jx, v, v
        sol = np.linalg.solve(A, np.append(-Jp, 0.0))
        Jx_w = Jx @ sol[:n]
    w, mu = sol[:n], sol[n]
    # mu = 0 exactly when Jp lies in the range of Jx (a branch point); compare it with
    # what a fold would give, |Jp| / |Jx| (both scale alike with the rows)
    is_bp = abs(mu) <= 1e-6 * float(np.abs(Jp).max() + np.abs(Jx_w).max() + 1e-300) or not np.any(Jp)
    sign = math.copysign(1.0, stop - v0)
    if is_bp:
        t = np.append(w, 1.0) * sign
        t /= math.sqrt(cont.dot(t, t))
        pt = ContPoint(y.copy(), t, 0.0, -math.inf, kind="BP")
        if cont.opts.eigen:
            cont.add_eigen(pt)
        log.info("start at a branch point (%s = %.10g)", sysm.param_names[cont.k], v0)
        return [pt]
    # J_param outside the range of Jx: the branch through the point is tangent to
    # (v, 0), and both halves leave along +-v. It is a fold of the new parameter when
    # it was stored as one (generic); a branch point of the old parameter met by a
    # parameter that breaks its symmetry is passed through instead, its halves
    # going opposite ways: no label.
    out = []
    for sgn in (1.0, -1.0):
        t = np.append(sgn * v, 0.0)
        t /= math.sqrt(cont.dot(t, t))
        pt = ContPoint(y.copy(), t, 0.0, -math.inf, kind="LP" if kind == "LP" else "")
        if cont.opts.eigen:
            cont.add_eigen(pt)
        out.append(pt)
    log.info("start at a singular point (%s = %.10g, stored as %s): tracing both halves",
             sysm.param_names[cont.k], v0, kind or "a regular point")
    return out


def known_entry(cont, pt):
    """``pt`` as an entry of the ``known`` list of :meth:`Continuation.run`:
    ``(lam, monitored value or nan, y)``."""
    mon = cont.system.monitor
    return (pt.lam, float(pt.y[mon]) if mon is not None else math.nan, pt.y)


def leaving_points(cont, result, idx, stop):
    """Start points of the branches that leave the branch point ``result.points[idx]``.

    Normally the two halves of the emanating branch (:func:`branch_starts`). A
    branch that ended on arriving at the trivial branch (end reason ``"reached
    branch point"``, a pitchfork met along one of its halves) goes on along the
    trivial branch towards ``stop`` and along the mirror half: the half it came by
    is the branch itself. Which half is the mirror one is told by the monitored
    component (its sign flips), or without a monitor by the tangent pointing away
    from the previous point.
    """
    pt = result.points[idx]
    starts = branch_starts(cont, pt)
    if result.end_reason != "reached branch point" or idx != len(result.points) - 1:
        return starts
    t_triv = pt.t.copy()
    if t_triv[-1] * (stop - pt.lam) < 0:
        t_triv = -t_triv
    triv = ContPoint(pt.y.copy(), t_triv, pt.det_sign, pt.logdet, pt.n_unstable, pt.eigs, "BP", 0)
    mon = cont.system.monitor
    if mon is not None:
        came = float(result.points[idx - 1].y[mon]) if idx > 0 else 0.0
        mirror = [q for q in starts if q.t[mon] * came < 0]
    else:
        back = result.points[idx - 1].y - pt.y if idx > 0 else np.zeros_like(pt.y)
        mirror = [q for q in starts if cont.dot(q.t, back) < 0]
    return [triv] + mirror


def _mirror(pt):
    """The mirror image ``x -> -x`` of a point of an odd system (see ``BVPSystem.odd``):
    the same parameter, spectrum and test functions; state, tangent and eigenvectors
    negated; nothing that belongs to the continuation that computed ``pt``."""
    y, t = pt.y.copy(), pt.t.copy()
    y[:-1] *= -1.0
    t[:-1] *= -1.0
    return dataclasses.replace(pt, y=y, t=t, cert=None, track=None,
                               eigs=None if pt.eigs is None else pt.eigs.copy(),
                               near_vectors=None if pt.near_vectors is None else -pt.near_vectors)


def _mirror_pair(cont, starts):
    """True when ``starts`` are the two halves of a pitchfork of an odd system at a
    trivial point: the second is the mirror image of the first (then the second half
    is the first's mirror image, computed for nothing)."""
    sysm = cont.system
    if not sysm.odd or sysm.trivial is None or len(starts) != 2:
        return False
    a, b = starts
    if a.lam != b.lam or not sysm.trivial(cont._params(a.lam)):
        return False
    scale = max(float(np.abs(a.y[:-1]).max(initial=0.0)), 1.0)
    return (float(np.abs(a.y[:-1] + b.y[:-1]).max(initial=0.0)) <= 1e-14 * scale
            and float(np.abs(a.t[:-1] + b.t[:-1]).max(initial=0.0)) <= 1e-12
            and abs(a.t[-1] - b.t[-1]) <= 1e-12)


class _Driver:
    """The state of one :func:`trace_diagram`: labels, points per branch, known
    branch points (in label order)."""

    def __init__(self, recorder, lo, hi, stop, at, progress, refine, max_refinements):
        self.recorder = recorder
        self.lo, self.hi, self.stop, self.at = lo, hi, stop, at
        self.progress = progress
        self.refine = refine
        self.max_refinements = max_refinements
        self.counters = {}
        self.points = []        # per branch: its stored ContPoints
        self.labels = []        # per branch: point index -> label
        self.bps = []           # (branch, index) of every labelled branch point, in order
        self.name = ""

    def store(self, bi, pt, label_it=True):
        label = ""
        pts = self.points[bi]
        if label_it and pt.kind:
            self.counters[pt.kind] = self.counters.get(pt.kind, 0) + 1
            label = f"{pt.kind}{self.counters[pt.kind]}"
            self.labels[bi][len(pts)] = label
            if pt.kind == "BP":
                self.bps.append((bi, len(pts)))
        pts.append(pt)
        self.recorder.store(bi, pt, label)
        if self.progress is not None:
            self.progress({"branch": bi, "points": len(pts), "value": pt.lam, "param": self.name})
        self.recorder.update()

    def mirror_branch(self, seg, parent):
        """The mirror image of the traced branch ``seg`` (``x -> -x``), stored as a new
        branch from ``parent``: its points, kinds, stability and end as ``seg``'s."""
        res = seg.result
        bi = self.recorder.new_branch(parent, seg.cont, res.points[0].lam)
        self.points.append([])
        self.labels.append({})
        for i, pt in enumerate(res.points):
            self.store(bi, _mirror(pt), label_it=i > 0)
        log.info("branch %d: the mirror image of branch %d (x -> -x, an odd problem)", bi, seg.index)
        mirrored = getattr(self.recorder, "mirrored", None)
        if mirrored is not None:
            mirrored(bi, seg.index)
        self.recorder.end_branch(bi, res.end_reason, list(res.notes))
        self.recorder.update()
        return TracedBranch(bi, parent, BranchResult(list(self.points[bi]), res.end_reason, list(res.special),
                                                     list(res.notes)), seg.cont, dict(self.labels[bi]))

    def known(self, cont):
        """Every branch point labelled so far, as :meth:`Continuation.run` takes them."""
        return [known_entry(cont, self.points[bi][i]) for bi, i in self.bps]

    def _resolve(self, bi, cn, refinements, notes):
        """The ended branch ``bi`` solved again on finer discretisations while the
        recorder finds its points above tol (``unresolved``); its continuation."""
        unresolved = getattr(self.recorder, "unresolved", None)
        while unresolved is not None and self.refine is not None and refinements < self.max_refinements:
            why = unresolved(bi)
            if not why:
                break
            refinements += 1
            cn2, moved, why_not = self.refine(cn, self.points[bi], why)
            if cn2 is None:
                notes.append(f"{why}: no finer discretisation ({why_not})")
                break
            cn = cn2
            self.points[bi] = list(moved)
            self.recorder.rewrite(bi, cn, self.points[bi])
        return cn

    def run_branch(self, cn, first, parent, skip_first, known, first_ds=None, label_first=True):
        """One branch from ``first``; when it outgrows its discretisation, every point
        so far is solved again on a finer one (``refine``) and the branch goes on
        there (one branch, one discretisation)."""
        bi = self.recorder.new_branch(parent, cn, first.lam)
        self.points.append([])
        self.labels.append({})
        self.name = cn.system.param_names[cn.k]
        # the first point is new only on the primary branch
        primary = not parent
        self.store(bi, first, label_it=primary and label_first)
        special = [0] if (first.kind == "BP" and primary and label_first) else []
        notes = []
        refinements = 0
        while True:
            offset = len(self.points[bi]) - 1
            result = cn.run(first, self.lo, self.hi, self.stop, at=self.at, known=known,
                            skip_first=skip_first, on_point=lambda pt: self.store(bi, pt), ds=first_ds)
            special.extend(offset + i for i in result.special if i > 0)
            end = result.end_reason
            for text in result.notes:
                if text not in notes:
                    notes.append(text)
            if not end.startswith("resolution") or self.refine is None or refinements >= self.max_refinements:
                break
            refinements += 1
            cn2, moved, why_not = self.refine(cn, self.points[bi], end)
            if cn2 is None:
                end += f" (no finer discretisation: {why_not})"
                break
            changed = cn2.n != cn.n
            cn = cn2
            self.points[bi] = list(moved)
            self.recorder.rewrite(bi, cn, self.points[bi])
            # re-discretised at its first point (a branch point it was leaving) onto more
            # unknowns: still leaving it, along the same direction (its step needs no
            # events between the branch point, where det Jx is 0, and the first point
            # off it). Where the refinement kept the size (its points, the branch point
            # alone, are resolved), the same first step would fail again: the branch
            # restarts from it as from any point, with a step of its own.
            leaving = skip_first and len(self.points[bi]) == 1 and changed
            first, skip_first, first_ds = self.points[bi][-1], leaving, first_ds if leaving else None
        cn = self._resolve(bi, cn, refinements, notes)
        log.debug("branch %d: %d points, ended: %s", bi, len(self.points[bi]), end)
        self.recorder.end_branch(bi, end, notes)
        self.recorder.update()
        return TracedBranch(bi, parent, BranchResult(list(self.points[bi]), end, sorted(set(special)), notes),
                            cn, dict(self.labels[bi]))


def trace_diagram(cont, firsts, lo, hi, stop, *, recorder, at=(), switch=True, depth=1, refine=None,
                  first_ds=None, max_refinements=8, progress=None, mirror=True):
    """Trace a bifurcation diagram: the primary branch and, to ``depth`` levels,
    the branches that leave its branch points.

    Parameters
    ----------
    cont : Continuation
        The continuation of the primary branch (its system, parameter, options).
    firsts : list of ContPoint
        The primary branch's first point, or the two halves' first points from a
        singular start (see :func:`start_points`). The first one is labelled when
        it is special (a branch point start is switched at too; of two halves,
        the first one carries the label).
    lo, hi : float
        Parameter window of every branch: leaving it ends the branch on its edge.
    stop : float
        ``lo`` or ``hi``: the intended end (reason ``"stop"``; the other edge is
        ``"window"``).
    recorder : Recorder
        Receives the branches and points (see :class:`Recorder`).
    at : sequence of float
        Values at which every branch that crosses them stores a point (``"AT"``).
    switch : bool
        Follow the branches that leave the branch points (``False`` is ``depth=0``).
    depth : int
        Levels of branch switching: 1 follows the branches from the primary
        branch's branch points, 2 also those from theirs, ...
    refine : callable, optional
        ``refine(cont, points, why) -> (new_cont, new_points, why_not)`` (see
        :data:`Refine`), called when a branch ends with ``"resolution: ..."``;
        without it such a branch ends there.
    first_ds : float, optional
        First step onto an emanating branch (default a tenth of ``cont.opts.ds_max``,
        or of ``(hi - lo) / 25`` when that is not set).
    max_refinements : int
        Re-discretisations per branch.
    progress : callable(dict), optional
        Called after every stored point with ``branch``, ``points`` (the branch's
        count so far), ``value`` and ``param`` (the continued parameter's name).
    mirror : bool
        For an odd system (``BVPSystem.odd``), take the second half of a pitchfork
        of the trivial branch as the mirror image of the first (``x -> -x``)
        instead of tracing it; ``False`` traces both.

    Returns
    -------
    list of TracedBranch
        Every branch, in the recorder's order.

    Notes
    -----
    Labels count per kind over the whole diagram, in the order the points are
    stored: the primary branch (both halves), then breadth first the emanating
    branches, each half in turn (``+`` first, see :func:`branch_starts`). A branch
    that leaves a branch point does not label its first point. A branch runs
    until it meets a branch point labelled before it started (compared by the
    parameter and the monitored component, or the state without a monitor).
    On any exception the recorder gets ``update(force=True)`` before it propagates.
    """
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise ValueError(f"depth must be a non-negative integer, got {depth!r}")
    if isinstance(max_refinements, bool) or not isinstance(max_refinements, int) or max_refinements < 0:
        raise ValueError(f"max_refinements must be a non-negative integer, got {max_refinements!r}")
    if not firsts:
        raise ValueError("firsts is empty: no first point")
    if not lo < hi or not (stop == lo or stop == hi):
        raise ValueError(f"need lo < hi and stop one of them, got lo={lo!r}, hi={hi!r}, stop={stop!r}")
    if first_ds is None:
        ds_max = cont.opts.ds_max if cont.opts.ds_max is not None else (hi - lo) / 25
        first_ds = ds_max / 10
    drv = _Driver(recorder, lo, hi, stop, tuple(at), progress, refine, max_refinements)
    out = []
    try:
        # a regular start gives one branch; a fold or branch point at the start gives
        # the two halves of the branch through it (the fold labelled once)
        segs = []
        for j, first in enumerate(firsts):
            segs.append(drv.run_branch(cont, first, "", len(firsts) > 1 or bool(first.kind), [],
                                       label_first=j == 0))
        out.extend(segs)
        queue = [(segs, 1)] if switch and depth > 0 else []
        while queue:
            segs, level = queue.pop(0)
            for seg in segs:
                for idx in seg.result.special:
                    pt = seg.result.points[idx]
                    if pt.kind != "BP" or (idx == 0 and seg.parent):
                        continue
                    label = seg.labels[idx]
                    starts = leaving_points(seg.cont, seg.result, idx, stop)
                    mirrored = mirror and _mirror_pair(seg.cont, starts)
                    for j, start_pt in enumerate(starts):
                        if j == 1 and mirrored:
                            new = drv.mirror_branch(out[-1], label)
                        else:
                            new = drv.run_branch(seg.cont, start_pt, label, True, drv.known(seg.cont),
                                                 first_ds=first_ds)
                        out.append(new)
                        if level < depth:
                            queue.append(([new], level + 1))
    except BaseException:
        recorder.update(force=True)
        raise
    return out
