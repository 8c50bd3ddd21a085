"""Results: branches, special points, and the diagram that holds them."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .plate.model import Plate

_log = logging.getLogger(__name__)


@dataclass
class SpecialPoint:
    """A branch point (``"BP"``), fold (``"LP"``), Hopf point (``"HB"``) or requested
    value (``"AT"``).

    ``branch`` and ``index`` locate it in ``Diagram.branches[branch]``;
    ``label`` names it for a restart (``diag.point(label)``, CLI ``--from FILE:LABEL``).
    ``omega`` is the frequency of the crossing: at a Hopf point the eigenvalues
    ``+- i omega`` on the imaginary axis; 0 for the other kinds (a real eigenvalue
    crosses zero at a branch point or fold; nothing crosses at a requested value).
    """

    kind: str
    branch: int
    index: int
    value: float
    phi0: float
    label: str
    omega: float = 0.0


#: end reasons of a branch that got where it was meant to go: the stop value, the
#: other edge of the window (a branch that turned back), the monitor's limit
#: (``phi0_max``), a branch point already traced, or its own start (a closed loop). Every other reason (``ds_min``, ``max_steps``, ``resolution``...) is an early end, reported by :meth:`Diagram.problems`.
NORMAL_ENDS = ("stop", "window", "phi0_max", "reached known branch point", "closed loop",
               "reached branch point")


@dataclass
class Branch:
    """One branch: every point's parameter value, ``Phi(0)``, profile and stability.

    Attributes
    ----------
    param : str
        The continued parameter.
    values, phi0 : ndarray, shape (n,)
    profiles : ndarray, shape (n, N+1)
        ``Phi`` at the nodes ``S``.
    n_unstable : ndarray of int, shape (n,)
        ``-1`` where stability was not computed.
    eigenvalues : ndarray of complex, shape (n, k)
        Leading eigenvalues (largest real part first).
    S : ndarray, shape (N+1,)
    fixed : dict
        All four parameters (of ``coords``); the continued one holds the branch's first value.
    kinds : list of str
        Per point: ``""``, ``"BP"``, ``"LP"``, ``"HB"`` or ``"AT"``.
    errors : list of float
        Per point: its error bound as a point of the diagram, to compare with
        ``tol``: for a branch point or fold, the error of its located parameter
        value; otherwise the smaller of ``error_phi0`` and ``error_param``. Where the
        bounds were not computed (``trace(..., estimates=False)``, an archive written
        before them, a branch still being computed) the tail estimate: the larger of
        the far-end truncation and the last coefficients (which is no bound).
    error_phi0, error_param : list of float
        Per point: bounds on the error of ``Phi(0)`` at the point's parameter value,
        and of the parameter at its ``Phi(0)`` (at a branch point: of its located
        value), from the point solved again on a refined discretisation
        (:func:`elastobif.trace.refined_errors`); ``inf`` where one is undefined (a
        fold, a flat branch), ``nan`` where not computed.
    estimated : list of bool
        Per point: its bounds come from its own refined solve (``False``:
        interpolated from its neighbours', see :func:`elastobif.trace.interpolate_bounds`).
    flags : list of str
        Per point: ``""`` when the point is converged, resolved to ``tol`` and its
        stability decided; otherwise comma-separated reasons, among
        ``"unresolved"`` (estimate above ``tol``) and ``"stability"`` (the count of
        unstable eigenvalues could not be certified on this discretisation).
    """

    param: str
    basis: str
    N: int
    L: float
    tol: float
    fixed: dict
    S: np.ndarray
    values: list = field(default_factory=list)
    phi0: list = field(default_factory=list)
    profiles: list = field(default_factory=list)
    n_unstable: list = field(default_factory=list)
    eigenvalues: list = field(default_factory=list)
    kinds: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    flags: list = field(default_factory=list)
    error_phi0: list = field(default_factory=list)
    error_param: list = field(default_factory=list)
    estimated: list = field(default_factory=list)
    #: what the continuation could not settle on this branch, in words (a special
    #: point it could not locate, a change of n_unstable without a crossing)
    notes: list = field(default_factory=list)
    end_reason: str = ""
    parent: str = ""
    #: parameter coordinates of ``fixed`` and ``param``: "plate" or "thickness"
    coords: str = "plate"
    #: a name shared by the branches of one trace in a scene (for styling)
    group: str = ""
    #: largest estimate over the branch of the far-end truncation error
    #: (``|Phi(L)|**3 / 6`` for the Airy tail condition, ``|Phi(L)|`` for Dirichlet)
    error_truncation: float = 0.0
    #: largest absolute size of the last three polynomial coefficients over the branch
    error_discretisation: float = 0.0
    #: a user problem's name ("" for the plate); with it, ``fixed`` holds its
    #: parameters by name, ``profiles`` the whole state (every component at the
    #: nodes, the free parameters, the monitor) and ``phi0`` the monitor
    problem: str = ""
    components: tuple = ()
    #: the interval ``(a, b)`` of a user problem (the plate's is ``(0, L)``)
    domain: tuple = ()
    free: tuple = ()
    #: what ``phi0`` measures: ``"phi0"`` for the plate, e.g. ``"u(0.5)"`` for a user problem
    monitor: str = "phi0"
    #: spectral elements: the element ends from 0 to ``L`` (degree ``N / K`` on each of
    #: the ``K = len(breaks) - 1``); empty for one polynomial of degree ``N``
    breaks: tuple = ()

    def append(self, value, profile, n_unstable, eigs, kind="", error=0.0, flags=""):
        self.values.append(float(value))
        self.profiles.append(np.asarray(profile, dtype=float).copy())
        # the plate's monitor is Phi(0); a user problem's is the last entry of its state
        self.phi0.append(float(profile[-1] if self.problem else profile[0]))
        self.n_unstable.append(int(n_unstable))
        self.eigenvalues.append(np.asarray(eigs, dtype=complex).copy())
        self.kinds.append(kind)
        self.errors.append(float(error))
        self.flags.append(flags)
        self.error_phi0.append(float("nan"))
        self.error_param.append(float("nan"))
        self.estimated.append(False)

    @property
    def ended_early(self):
        """True when the branch stopped before its intended end (see :data:`NORMAL_ENDS`)."""
        return not self.end_reason.startswith(NORMAL_ENDS)

    @property
    def flagged(self):
        """Indices of the points whose ``flags`` are not empty."""
        return [i for i, f in enumerate(self.flags) if f]

    def freeze(self):
        """Lists to arrays (after the branch is complete or when saving)."""
        k = max((len(e) for e in self.eigenvalues), default=0)
        return dict(
            values=np.asarray(self.values, dtype=float),
            phi0=np.asarray(self.phi0, dtype=float),
            profiles=np.asarray(self.profiles, dtype=float).reshape(len(self.values), self.state_size),
            n_unstable=np.asarray(self.n_unstable, dtype=np.int64),
            eigenvalues=np.asarray(self.eigenvalues, dtype=complex).reshape(len(self.values), k),
            errors=np.asarray(self.errors, dtype=float),
            error_phi0=np.asarray(self.error_phi0, dtype=float),
            error_param=np.asarray(self.error_param, dtype=float),
            estimated=np.asarray(self.estimated, dtype=bool),
        )

    def __len__(self):
        return len(self.values)

    @property
    def state_size(self):
        """Length of a stored profile."""
        if not self.problem:
            return self.N + 1
        return len(self.components) * (self.N + 1) + len(self.free) + 1

    def params_at(self, i):
        """Every parameter at point ``i``, by name (a user problem's free ones as solved for)."""
        q = dict(self.fixed)
        q[self.param] = float(self.values[i])
        if self.problem:
            nn = (self.N + 1) * len(self.components)
            for j, name in enumerate(self.free):
                q[name] = float(self.profiles[i][nn + j])
        return q

    def solution(self, i):
        """The solution at point ``i``: ``sol(s)`` is ``y`` at ``s``, shape ``(n, len(s))``
        (for the plate, ``n = 1``: ``Phi``), as ``scipy.integrate.solve_bvp``'s ``sol``."""
        from .core.elements import basis_for
        from .core.problem import Solution
        i = range(len(self))[i]
        a = self.domain[0] if self.problem else 0.0
        basis = basis_for(self.basis, int(self.N), float(self.L), self.breaks)
        x = np.asarray(self.profiles[i], dtype=float)
        if not self.problem:
            x = np.append(x, x[0])          # the plate's monitor, Phi(0), as the last entry
            return Solution(basis, a, 1, (), x, self.params_at(i))
        return Solution(basis, a, len(self.components), self.free, x, self.params_at(i))

    def plate_at(self, i):
        """The :class:`Plate` of point ``i``."""
        if self.problem:
            raise ValueError(f"branch of the problem {self.problem!r}, not of the plate")
        q = dict(self.fixed)
        q[self.param] = self.values[i]
        return Plate.from_coords(q, self.coords)


@dataclass
class StartPoint:
    """A stored solution to restart from: parameters, profile and its discretisation."""

    plate: Plate
    profile: np.ndarray
    basis: str
    N: int
    L: float
    label: str = ""
    #: the stored point's kind: "BP" and "LP" starts are singular (see trace)
    kind: str = ""
    #: a user problem's point: every parameter by name, and the problem (a
    #: :class:`elastobif.BVP`; ``None`` when the diagram was loaded from an archive)
    params: dict = None
    problem: object = None
    problem_name: str = ""
    #: the parameter its branch was continued in
    param: str = ""
    #: element ends of the profile's basis (see :attr:`Branch.breaks`)
    breaks: tuple = ()


def _basis_label(b):
    """``chebyshev`` for one polynomial, ``cheb/K`` on ``K`` elements."""
    return b.basis if not b.breaks else f"{b.basis[:4]}/{len(b.breaks) - 1}"


@dataclass
class Diagram:
    """A bifurcation diagram: branches, special points and provenance."""

    branches: list = field(default_factory=list)
    special: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    complete: bool = True
    #: onset curves (elastobif.onset.OnsetCurve), numeric and exact
    curves: list = field(default_factory=list)
    #: the user problem (an :class:`elastobif.BVP`) whose branches these are; not archived
    problem: object = None

    def extend(self, other, group=""):
        """Append ``other``'s branches, special points and curves (a scene's traces
        in one archive). Labels of ``other`` get the prefix ``group + "/"``."""
        offset = len(self.branches)
        for b in other.branches:
            b.group = group
            if b.parent and group:
                b.parent = f"{group}/{b.parent}"
            self.branches.append(b)
        for s in other.special:
            label = f"{group}/{s.label}" if group else s.label
            self.special.append(SpecialPoint(s.kind, s.branch + offset, s.index, s.value, s.phi0, label,
                                             s.omega))
        self.curves.extend(other.curves)

    def problems(self):
        """One line per thing a user must know before trusting the diagram: branches
        that ended early, points that are flagged, a run that did not finish.
        Empty when every branch reached its intended end and every point is clean."""
        out = []
        if not self.complete:
            out.append("the run did not finish (archive incomplete)")
        for j, b in enumerate(self.branches):
            if not b.end_reason and not self.complete:
                out.append(f"branch {j} was being computed when the run stopped (interrupted)"
                           + (f" at {b.param} = {b.values[-1]:.8g}" if len(b) else ""))
            elif b.ended_early:
                out.append(f"branch {j} ended early at {b.param} = {b.values[-1]:.8g}: {b.end_reason}"
                           if len(b) else f"branch {j} ended early: {b.end_reason}")
            out.extend(f"branch {j}: {n}" for n in b.notes)
            bad = b.flagged
            if bad:
                kinds = sorted({k for i in bad for k in b.flags[i].split(",")})
                out.append(f"branch {j}: {len(bad)} of {len(b)} points flagged ({', '.join(kinds)})")
        return out

    def save(self, path):
        from .archive import save
        save(self, path)

    def point(self, label):
        """The :class:`StartPoint` named ``label``.

        ``label`` is a special point's label (``"BP1"``, ``"LP2"``, ``"AT3"``) or
        ``"b<branch>:<index>"`` for any stored point (negative index counts from the end).
        """
        label = str(label).strip()
        sp = next((s for s in self.special if s.label == label), None)
        if sp is not None:
            b, i = sp.branch, sp.index
        elif label.startswith("b") and ":" in label:
            try:
                b, i = (int(v) for v in label[1:].split(":", 1))
                br = self.branches[b]
                i = range(len(br))[i]
            except (ValueError, IndexError):
                raise KeyError(f"no point {label!r} in this diagram") from None
        else:
            known = ", ".join(s.label for s in self.special) or "none"
            raise KeyError(f"no point labelled {label!r} (special points: {known}; or use b<branch>:<index>)")
        br = self.branches[b]
        kind = br.kinds[i] if i < len(br.kinds) else ""
        if br.problem:
            return StartPoint(None, np.asarray(br.profiles[i]), br.basis, br.N, br.L, label, kind,
                              params=br.params_at(i), problem=self.problem, problem_name=br.problem,
                              param=br.param, breaks=br.breaks)
        return StartPoint(br.plate_at(i), np.asarray(br.profiles[i]), br.basis, br.N, br.L, label, kind,
                          breaks=br.breaks)

    def summary(self):
        """The diagram without its profiles, as plain Python data (what ``elastobif info
        --json`` writes): per branch its parameters, resolution, end reason and, per
        point, value, ``phi0``, ``n_unstable``, kind, error estimate and flags; the
        special points; :meth:`problems`. Non-finite numbers become ``None``."""
        def num(v):
            v = float(v)
            return v if np.isfinite(v) else None

        branches = []
        for j, b in enumerate(self.branches):
            branches.append({
                "branch": j, "param": b.param, "coords": b.coords, "group": b.group, "parent": b.parent,
                "problem": b.problem, "components": list(b.components), "domain": [num(v) for v in b.domain],
                "free": list(b.free), "monitor": b.monitor,
                "basis": b.basis, "N": int(b.N), "L": num(b.L), "tol": num(b.tol),
                "elements": max(len(b.breaks) - 1, 0),
                "fixed": {k: num(v) for k, v in b.fixed.items()},
                "end_reason": b.end_reason, "ended_early": bool(b.ended_early),
                "n_flagged": len(b.flagged),
                "error_truncation": num(b.error_truncation), "error_discretisation": num(b.error_discretisation),
                "values": [num(v) for v in b.values], "phi0": [num(v) for v in b.phi0],
                "n_unstable": [int(v) for v in b.n_unstable], "kinds": list(b.kinds),
                "errors": [num(v) for v in b.errors], "flags": list(b.flags),
                "error_phi0": [num(v) for v in b.error_phi0], "error_param": [num(v) for v in b.error_param],
                "estimated": [bool(v) for v in b.estimated],
            })
        special = []
        for s in self.special:
            br = self.branches[s.branch]
            special.append({"label": s.label, "kind": s.kind, "branch": int(s.branch), "index": int(s.index),
                            "param": br.param, "value": num(s.value), "phi0": num(s.phi0),
                            "n_unstable": int(br.n_unstable[s.index]), "omega": num(s.omega),
                            "error": num(br.errors[s.index]) if s.index < len(br.errors) else None,
                            "error_param": num(br.error_param[s.index]) if s.index < len(br.error_param) else None,
                            "flags": br.flags[s.index] if s.index < len(br.flags) else ""})
        return {"complete": bool(self.complete), "meta": {k: str(v) for k, v in self.meta.items()},
                "branches": branches, "special": special, "problems": self.problems()}

    #: columns of :meth:`point_rows` (``elastobif info --csv``)
    POINT_COLUMNS = ("branch", "index", "param", "value", "phi0", "n_unstable", "kind", "label", "error",
                     "flags", "parent", "end_reason", "ended_early", "error_phi0", "error_param", "estimated")

    def point_rows(self):
        """One row (a tuple in :attr:`POINT_COLUMNS` order) per stored point: its branch,
        index, parameter value, ``phi0``, ``n_unstable``, kind and special label, error
        bound (``errors``), flags, its branch's parent, end reason and whether it ended
        early, and its bounds in ``phi0`` and in the parameter and whether they are its
        own (``estimated``) or interpolated."""
        labels = {(s.branch, s.index): s.label for s in self.special}
        rows = []
        for j, b in enumerate(self.branches):
            for i in range(len(b)):
                rows.append((j, i, b.param, float(b.values[i]), float(b.phi0[i]), int(b.n_unstable[i]),
                             b.kinds[i], labels.get((j, i), ""), float(b.errors[i]), b.flags[i], b.parent,
                             b.end_reason, bool(b.ended_early), float(b.error_phi0[i]),
                             float(b.error_param[i]), bool(b.estimated[i])))
        return rows

    def table(self):
        """Text table of branches and special points (what ``elastobif info`` prints).

        Per branch, ``early`` is ``EARLY`` when it ended before its intended end
        (:attr:`Branch.ended_early`) and ``flagged`` counts its flagged points; per
        special point, ``err est`` is its bound (:attr:`Branch.errors`) and ``flags``
        are the point's flags; a branch's ``err est`` is the largest of its points'. The problems themselves,
        in words, are :meth:`problems`."""
        lines = []
        state = "complete" if self.complete else "INCOMPLETE"
        if self.meta.get("checksum"):
            state += f"; checksum: {self.meta['checksum']}"
        lines.append(f"diagram: {len(self.branches)} branches, {len(self.special)} special points ({state})")
        lines.append(f"{'branch':>6} {'param':>8} {'points':>6} {'from':>10} {'to':>10} "
                     f"{'phi0 range':>22} {'basis':>9} {'N':>4} {'L':>6} {'err est':>8} {'early':>5} {'flagged':>7}"
                     f"  parent  end")
        for j, b in enumerate(self.branches):
            v = np.asarray(b.values)
            ph = np.asarray(b.phi0)
            if len(v):
                lines.append(f"{j:>6} {b.param:>8} {len(v):>6} {v[0]:>10.6g} {v[-1]:>10.6g} "
                             f"{ph.min():>10.4g} .. {ph.max():<9.4g} {_basis_label(b):>9} {b.N:>4} {b.L:>6.3g} "
                             f"{_err_est(b):>8.1e} "
                             f"{'EARLY' if b.ended_early else '-':>5} {len(b.flagged) or '-':>7}  "
                             f"{b.parent or '-':>6}  {b.end_reason or ('' if self.complete else 'interrupted')}")
        if self.special:
            lines.append("")
            lines.append(f"{'label':>6} {'kind':>4} {'branch':>6} {'index':>5} {'value':>20} {'phi0':>12} {'n_unstable':>10}"
                         f" {'err est':>8}  flags")
            for s in self.special:
                br = self.branches[s.branch]
                nu = br.n_unstable[s.index]
                flags = br.flags[s.index] if s.index < len(br.flags) else ""
                if s.kind == "HB":
                    flags = f"omega={s.omega:.10g}" + (f",{flags}" if flags else "")
                lines.append(f"{s.label:>6} {s.kind:>4} {s.branch:>6} {s.index:>5} "
                             f"{br.param + '=' + format(s.value, '.12g'):>20} {s.phi0:>12.4g} {nu:>10} "
                             f"{br.errors[s.index] if s.index < len(br.errors) else float('nan'):>8.1e}  {flags or '-'}")
        return "\n".join(lines)


def _err_est(b):
    """A branch's ``err est`` column: the largest of its points' ``errors`` (bounds,
    or tail estimates where there are none), or its tail estimates without points."""
    e = np.asarray(b.errors, dtype=float)
    e = e[~np.isnan(e)]
    return float(e.max()) if len(e) else max(b.error_truncation, b.error_discretisation)


def point_flags(err, tol, note="", stability_note=""):
    """The flags of a stored point: ``"unresolved"`` for an error estimate above
    ``tol`` or a reason (``note``) why its discretisation cannot resolve it;
    ``"stability"`` when its count of unstable eigenvalues is not certified."""
    out = []
    if err > tol or note:
        out.append("unresolved")
    if stability_note:
        out.append("stability")
    return ",".join(out)


def _omega(point):
    """A stored point's crossing frequency: a Hopf point's ``omega``, 0 for the others."""
    om = float(getattr(point, "omega", math.nan))
    return om if point.kind == "HB" and math.isfinite(om) else 0.0


class DiagramRecorder:
    """The :class:`elastobif.core.driver.Recorder` that writes a :class:`Diagram`:
    branches, points (with error estimates and flags), special points, and the
    live archive. A model says how a branch starts (:meth:`new_branch`), what a
    point's error estimate is (:meth:`estimate`) and what a discretisation's
    resolution looks like on the branch (:meth:`set_resolution`)."""

    def __init__(self, diag, live, tol, n_eigs, note=""):
        self.diag, self.live, self.tol = diag, live, tol
        #: a reason every point is flagged (a user-fixed resolution that falls short)
        self.note = note
        self.nan_eigs = np.full(n_eigs, np.nan + 0j)
        self.discs = []          # per branch: its discretisation

    def open(self, b, disc):
        """Add the new branch ``b`` on ``disc``; its index."""
        self.diag.branches.append(b)
        self.discs.append(disc)
        return len(self.diag.branches) - 1

    def estimate(self, b, disc, x):
        """Error estimate of state ``x`` on ``disc`` (keeping ``b``'s largest up to date)."""
        raise NotImplementedError

    def set_resolution(self, b, disc):
        """Write ``disc``'s ``N`` (and ``L``, nodes) on ``b``."""
        raise NotImplementedError

    def _append(self, b, disc, pt, kind):
        x = pt.y[:-1]
        err = self.estimate(b, disc, x)
        b.append(pt.lam, x, pt.n_unstable, pt.eigs if pt.eigs is not None else self.nan_eigs, kind, err,
                 point_flags(err, self.tol, pt.note or self.note, pt.stability_note))

    def store(self, branch, point, label):
        b = self.diag.branches[branch]
        kind = point.kind if label else ""
        self._append(b, self.discs[branch], point, kind)
        if label:
            self.diag.special.append(SpecialPoint(kind, branch, len(b) - 1, point.lam, b.phi0[-1], label,
                                                  _omega(point)))

    def rewrite(self, branch, cont, points):
        """Replace the stored points of ``branch`` by ``points`` on ``cont``'s discretisation."""
        b, d = self.diag.branches[branch], cont.disc
        kinds = list(b.kinds)
        self.set_resolution(b, d)
        self.discs[branch] = d
        b.values, b.phi0, b.profiles, b.n_unstable, b.eigenvalues, b.kinds = [], [], [], [], [], []
        b.error_truncation = b.error_discretisation = 0.0
        b.errors, b.flags, b.error_phi0, b.error_param, b.estimated = [], [], [], [], []
        for pt, kind in zip(points, kinds):
            self._append(b, d, pt, kind)
        for sp in self.diag.special:
            if sp.branch == branch:
                sp.value, sp.phi0 = b.values[sp.index], b.phi0[sp.index]
                if sp.kind == "HB" and math.isfinite(getattr(points[sp.index], "omega", math.nan)):
                    sp.omega = _omega(points[sp.index])

    def end_branch(self, branch, end_reason, notes):
        b = self.diag.branches[branch]
        b.end_reason = end_reason
        b.notes.extend(n for n in notes if n not in b.notes)
        _log.info("branch %d: %d points (N = %d, L = %g), ended: %s", branch, len(b), b.N, b.L, end_reason)

    def update(self, force=False):
        if self.live is not None:
            self.live.update(force=force)


@dataclass
class OnsetCurve:
    """Points ``(values, along_values)`` where the straight plate has a branch point.

    For a fold curve (``kind = "LP"``) the points are folds of the plate's
    branches instead: ``values`` are the fold's ``param``, ``modes`` the null
    vectors, ``profiles`` the solutions.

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
    #: "numeric" (continued branch point, with modes), "exact" (Airy formula) or
    #: "LP" (continued fold, :func:`fold_curve`)
    kind: str = "numeric"
    label: str = ""
    #: a fold curve's profiles ``Phi`` at every point (not archived: the archive
    #: keeps the modes, and a point is re-solved from its parameters)
    profiles: list = field(default_factory=list)
    #: a fold curve's test functions at every point (:class:`elastobif.core.codim2.FoldResult`)
    tests_a: list = field(default_factory=list)
    tests_b: list = field(default_factory=list)

    def __len__(self):
        return len(self.values)
