"""Keller pseudo-arclength continuation of ``r(x, lam) = 0`` in one parameter.

The unknown is ``y = (x, lam)``. From a point ``y_k`` with unit tangent ``t_k``
a step of length ``ds`` predicts ``y_k + ds t_k`` and corrects on the
hyperplane ``<t_k, y - y_k> = ds`` with Newton's method on the bordered system

    [ Jx   J_lam ] [dx  ]     [ r                ]
    [ W t_x  t_lam ] [dlam] = - [ <t_k, y - y_k> - ds ].

The inner product weights the state by the quadrature weights ``W`` (an L2 norm
of the profile, independent of the node count). The LU of that bordered matrix
at the converged point gives, without another factorisation:

* the new tangent ``z`` from ``B z = e_last`` (so ``<t_k, z> = 1 > 0``: the
  orientation is kept);
* the sign of ``det Jx``: ``det Jx = det B * z_lam`` (Schur complement).

The predictor is the parabola through the previous point, tangent at the
current one. Every corrector of a step must contract (each Newton step shorter
than the last); one that does not is a failed step, and ``ds`` is halved. A
corrector that wanders before it converges has usually found another branch.

Special points between two accepted points are found from sign changes:
``t_lam`` changes sign at a fold (LP); ``det Jx`` changes sign while ``t_lam``
keeps its sign at a branch point (BP); with eigenvalues, the real part of a
complex pair changes sign at a Hopf point (HB, its frequency ``omega`` on the
point). Each special point is located by Brent's method on the arclength of the
Keller family (a Hopf point on the real part of its eigenvalue, polished by
Newton's method on ``(Jx - mu M) v = 0``: :func:`refine_eigenvalue`).

With eigenvalues, the count at every point is exact, by one of two routes:

* a full solve (LAPACK ``dgeev`` of the reduced operator: every finite eigenvalue);
* from ``TRACK_N`` unknowns on, Gershgorin discs of the reduced operator in the
  eigenbasis of an earlier point (:class:`~elastobif.core.stability.SpectrumTracker`):
  where no disc meets the imaginary axis, the number of eigenvalues with positive
  real part *is* the number of disc centres there (each connected union of discs
  holds as many eigenvalues as discs, and none straddles the axis), up to a
  rounding margin that widens every disc. The discs are taken in a diagonal
  scaling: the last point's where it serves, else one found by a linear solve
  wherever any scaling takes every disc off the axis (Perron-Frobenius, see
  :func:`~elastobif.core.stability.perron_scaling`). Where only one disc meets
  the axis and it is isolated from the rest (one real eigenvalue near zero: next
  to or on a branch point or fold), its eigenvalue is real and its sign is
  ``sign det A`` times ``(-1)**m``, ``m`` the other centres left of the axis (the
  complex pairs contribute positive factors, the other real eigenvalues their
  signs): one LU of ``A``. Where a disc meets the axis otherwise, its basis
  column is renewed by inverse iteration; where that does not separate it either,
  the point gets a full solve, which becomes the new basis (except at a branch's
  last point, whose basis no later point would use). So the count at a point
  never comes from the points before it: each is a certificate of that point's
  operator alone, as exact as a full solve (both exact for a matrix within
  rounding of it).

Across a step every eigenvalue is followed from one end to the other, by its disc
(two ends in one basis, one scaling -- either end's, or a Perron scaling of both:
a disc that avoids the axis at both ends with its centre on one side at both avoids
it along the whole chord between the ends' operators) or, where the discs cannot
say, by pairing the two full spectra
(:func:`_spectral_crossings`: mutual nearest neighbours closer than half their
separation). The step is split until every eigenvalue that crosses is followed and
each step holds at most one crossing: a real one where ``det Jx`` changes sign (a
BP or LP), a complex pair (a HB) where it does not. Two eigenvalues that meet on
the real axis (no step follows them through the meeting) form a cluster; a cluster
whose count does not change has no crossing, and one of two members that changes it
by one, next to a sign change of ``det Jx``, is that real crossing when the sum of
its members keeps its sign (where it changes, a Hopf crossing may precede the
meeting: split). What the points cannot show, none of this can either: an
eigenvalue that crosses the axis and back within one step, two members of one
cluster crossing in opposite directions, and a branch that departs from the
chord between two points so far that a disc avoided at both ends is met between.

On the sparse path (spectral elements) the first point of a run gets a full count
(shift-invert Arnoldi within the problem's bound, :func:`sparse_eigenvalues`); after
it, a point's count is carried across its step from the near-zero spectra of its
ends, paired as below or in groups that keep their invariant subspace
(:meth:`Continuation._carry`), so that its cost is linear in ``n`` however many
eigenvalues are unstable; a full count is made wherever neither is trusted. A located
special point's count is carried from its step's start.

Without eigenvalues (``eigen=False``) the same subdivision runs on a cheaper
count. Up to ``NEAR_DENSE_N`` unknowns that count is exact: one dense eigenvalue
solve per point, which at that size costs little more than the Python around it.
Beyond, every point gets the ``NEAR = 6`` eigenvalues of ``Jx v = mu M v``
nearest zero, by subspace iteration on ``Jx^-1 M`` with the LU the corrector
already has (no factorisation; warm-started, half the block fresh random
vectors; 4 to 6 solves with 12 right-hand sides a point on the 35-branch-point
plate, N = 193: 1.3 ms a point, median, against 6.7 ms for the eigenvalues and
the stability certificate, one BLAS thread). A step's ends are
paired eigenvalue by eigenvalue through their eigenvectors (a spectrum that
shifts by more than its spacing looks unchanged by value); the real pairs whose
signs differ are the real crossings of ``det Jx``. The step is split while that
pairing is not trusted (see ``_near_crossings``), while more than one real
eigenvalue crosses, or while the count disagrees with the sign of ``det Jx``.
What a step cannot split (8 levels, or a midpoint that fails) is a note on the
result, never only a log line.

Up to ``CERT_N`` unknowns a step whose ends have the same sign of ``det Jx`` is
first offered to a cheaper certificate (``_chord_certificate``): with
``D = Jx(b) - Jx(a)``, ``q = ra rb / (ra + rb) < 1`` for ``ra = ||Jx(a)^-1 D||_F``,
``rb = ||Jx(b)^-1 D||_F`` proves every matrix on the chord ``Jx(a) + t D``,
``0 <= t <= 1``, regular. A step with ``q <= CERT_Q = 1/2`` is settled: no real
eigenvalue crosses zero in it, and no count is computed. The inverses come from
the corrector's LU, one a point (about 20 us at ``n = 43``), and a step costs one
or two products with ``D`` (about 6 us each), against about 0.2 ms for the dense
count at each end (one BLAS thread). Only steps
that it refuses (near a branch point or a fold, or where ``Jx`` changes fast) pay
for the count. Default scene (``T0`` to 6 at ``S0 = 10``, ``theta_e = pi/4``):
53 of 57 steps settled.

Where this can still miss a pair: on a settled step, a branch whose ``Jx`` departs
from the chord between its ends by more than the margin (a departure ``P`` with
``||Jx(end)^-1 P||_F >= 1 - q >= 1/2`` from the nearer end) and is singular there
(the departure is of second order in the step, the chord's own change ``D`` of
first); a real eigenvalue that starts beyond the six
nearest zero and moves more than four times as fast as those inside (the bound
is checked on the ones inside only); eigenvectors that stay parallel while their
eigenvalues swap (a near-defective pair); and two crossings in opposite
directions within one step, which leave a count of unstable eigenvalues unchanged
(the dense path, as with eigenvalues) and are seen by the pairing only. A complex
pair crossing the imaginary axis is no zero of ``det Jx``: without eigenvalues it is
not reported (with them it is a Hopf point).
"""

from __future__ import annotations

import bisect
import logging
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy import optimize
from scipy.linalg import lapack

from scipy.sparse.linalg import ArpackNoConvergence

from .newton import newton, lu_factor, lu_logdet, lu_solve, splu_factor, splu_logdet
from .stability import (SpectrumTracker, axis_disc, det_sign_count, eigenvalues, gershgorin, joint_gershgorin,
                        leading, nearest_eigenvalues, offdiag_abs, reduced_operator, refine_eigenvalue,
                        sparse_eigenvalues, spectrum, stale_column, top_eigenvalues, touching,
                        tracked_eigenvalues)

log = logging.getLogger(__name__)

#: near-zero spectrum without eigenvalues: how many eigenvalues, at most how many
#: subspace iterations, and their relative residual
NEAR, NEAR_ITER, NEAR_TOL = 6, 40, 1e-3
#: the carried count widens its near-zero spectra (doubling ``NEAR``) up to this many
#: eigenvalues where the ``NEAR`` nearest do not reach twice the problem's bound on
#: ``|Im mu|`` (a dense spectrum near zero: set 32 of the random benchmark, 45
#: unstable eigenvalues within a radius of 1 of zero). 24 until 2026-12-25: on random
#: set 6 at 17 777 unknowns the 24 nearest lie within 0.99 of zero, and every point
#: paid a full count (31 to 44 s each); with 48 the count is carried again
NEAR_WIDE = 96
#: fewest subspace iterations: the random half of the block must grow where an
#: eigenvalue nearer zero than the warm start's lies
NEAR_MIN_ITER = 4
#: least |cos| between an eigenvector and its partner across a step
NEAR_COS = 0.9
#: sparse path with eigenvalues: carry a point's count across its step from the
#: near-zero spectra of its ends (:meth:`Continuation._carry`) instead of a full count
CARRY = True
#: up to this size, the step control counts the unstable eigenvalues exactly (one
#: dense solve, which there costs less than the subspace iteration) where the chord
#: certificate refuses a step. Measured on the plate's bent branch, one BLAS thread:
#: 0.32 against 1.20 ms a point at N = 64 and 0.62 against 1.38 at N = 96 (certificate
#: and dense count against the iteration); 1.39 against 1.83 at N = 128, 2.6 against
#: 3.0 at N = 192, but the 35 branch points at N = 193 (many refused steps) take
#: 519 ms against 428 with the iteration
NEAR_DENSE_N = 128
#: up to this size a step is first offered to the chord certificate
#: (:func:`_chord_certificate`, two solves with ``n`` right-hand sides a step); the
#: dense count is computed only where the certificate refuses
CERT_N = NEAR_DENSE_N
#: with eigenvalues: from this size of the reduced operator on, the counts are
#: certified by Gershgorin discs in an old eigenbasis (:class:`SpectrumTracker`)
#: instead of a full solve at every point (below it the full solve costs less than
#: the Python around the discs). Measured (benchmarks/stability.py, one BLAS
#: thread): a full solve is 20 LUs of the bordered matrix at N = 42, 28 at N = 96
#: and 46 at N = 256; a point's discs (Perron scaling included) 2.2 to 3.5 LUs at
#: every N (two products of order n and one solve: they grow as the LU does). A
#: whole tracked point at N = 42 (reduced operator, discs, leading eigenvalues)
#: costs about 85 us against 180 us for the full solve
TRACK_N = 32
#: largest ``q`` the chord certificate accepts (``q < 1`` already makes the chord
#: regular; the rest is the margin for the branch's departure from the chord)
CERT_Q = 0.5


@dataclass(frozen=True)
class ContinuationOptions:
    """How hard the continuation tries.

    Parameters
    ----------
    tol : float
        Newton tolerance on the residual and the step (max norms).
    ds, ds_min, ds_max : float or None
        Initial, smallest and largest arclength step; ``None`` means a fraction
        of the parameter window (``ds_max = width / 25``, ``ds = ds_max / 4``).
    max_steps : int
        Steps per branch.
    phi0_max : float
        A branch ends where the monitored component (``Phi(0)`` for the plate)
        reaches this in absolute value. Any positive bound: the plate's own limit
        (below pi/2) is checked by :func:`elastobif.trace`.
    dphi0_max : float
        Largest change of the monitored component in one step: a longer step is
        rejected and ``ds`` halved. The arclength norm weighs the profile by its
        L2 norm, which is small for a profile concentrated in a boundary layer
        (large ``c``); without this bound a branch can be sampled by two points.
    max_newton : int
        Newton iterations per corrector.
    angle_max : float
        Largest angle (radians) between successive tangents before a step is
        rejected and halved.
    max_corrector : float
        Largest distance from predictor to corrected point, relative to ``ds``,
        before a step is rejected and halved (a guard against branch jumping).
    eigen : bool
        Compute the eigenvalues (stability) at every stored point.
    n_eigs : int
        How many leading eigenvalues are kept per point.
    """

    tol: float = 1e-10
    ds: Optional[float] = None
    ds_min: float = 1e-9
    ds_max: Optional[float] = None
    max_steps: int = 2000
    phi0_max: float = 1.5
    dphi0_max: float = 0.1
    max_newton: int = 12
    angle_max: float = 0.3
    max_corrector: float = 0.5
    eigen: bool = True
    n_eigs: int = 6

    def __post_init__(self):
        def pos(name, v, allow_none=False):
            if v is None and allow_none:
                return
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        pos("tol", self.tol)
        if not self.tol < 1e-2:
            raise ValueError(f"tol must be below 1e-2, got {self.tol!r}")
        if self.tol < 1e-14:
            raise ValueError(f"tol must be at least 1e-14 (double precision), got {self.tol!r}")
        pos("ds", self.ds, True)
        pos("ds_min", self.ds_min)
        pos("ds_max", self.ds_max, True)
        pos("phi0_max", self.phi0_max)
        pos("dphi0_max", self.dphi0_max)
        if self.ds_max is not None and self.ds_min > self.ds_max:
            raise ValueError(f"ds_min ({self.ds_min!r}) exceeds ds_max ({self.ds_max!r})")
        if self.ds is not None and self.ds_max is not None and self.ds > self.ds_max:
            raise ValueError(f"ds ({self.ds!r}) exceeds ds_max ({self.ds_max!r})")
        pos("angle_max", self.angle_max)
        pos("max_corrector", self.max_corrector)
        for name in ("max_steps", "max_newton", "n_eigs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")


#: a sparse system whose shift-invert Arnoldi fails falls back on a dense eigenvalue
#: solve up to this many unknowns (~3 s at 3000, one thread); above, its point's
#: stability is left undecided (``n_unstable = -1``, with a note)
DENSE_FALLBACK_N = 3000
#: a full count on the sparse path first asks ARPACK for ``COUNT_HINT_GROWTH`` times
#: the continuation's last count, plus 8, eigenvalues (then doubles, as from 8, until
#: the farthest lies beyond the disk of the unstable ones: the count's certainty does
#: not depend on the first request, only its cost)
COUNT_HINT_GROWTH = 1.25


@dataclass
class ContPoint:
    """One accepted point: ``y = (x, lam)``, its unit tangent and test functions."""

    y: np.ndarray
    t: np.ndarray
    det_sign: float
    logdet: float
    n_unstable: int = -1
    eigs: Optional[np.ndarray] = None
    kind: str = ""
    iterations: int = 0
    #: why the discretisation does not resolve this point ("" when it does)
    note: str = ""
    #: why the count of unstable eigenvalues is not certified ("" when it is)
    stability_note: str = ""
    #: the system's ``certify`` gave ``stability_note`` (a finer discretisation may certify it)
    refinable: bool = False
    #: without eigenvalues (``eigen=False``): the eigenvalues of ``(Jx, M)`` nearest
    #: zero, by magnitude (see :meth:`Continuation.add_near`); ``None``: not computed
    near: Optional[np.ndarray] = None
    #: their eigenvectors (unit columns; dropped once the point's steps are done)
    near_vectors: Optional[np.ndarray] = field(default=None, repr=False)
    #: without eigenvalues, on a small system (``n <= NEAR_DENSE_N``): the exact count
    #: of unstable eigenvalues, kept for the step control only (-1: not computed)
    near_unstable: int = -1
    #: without eigenvalues, on a small system (``n <= CERT_N``): ``[Jx, lu, Jx^-1]``
    #: of the corrector's last iterate (``Jx`` copied, the bordered LU, the inverse
    #: once computed) for :func:`_chord_certificate` (dropped once the point's steps
    #: are done)
    cert: Optional[list] = field(default=None, repr=False, compare=False)
    #: at a Hopf point (kind ``"HB"``): the frequency ``omega`` of the pair ``+- i omega``
    #: on the imaginary axis (NaN elsewhere)
    omega: float = math.nan
    #: with eigenvalues: every finite eigenvalue, largest real part first, where the
    #: point's count came from a full solve (dropped once the point's steps are done)
    spectrum: Optional[np.ndarray] = field(default=None, repr=False, compare=False)
    #: with eigenvalues: ``[epoch, A, G, margin, d]``, the reduced operator and its
    #: Gershgorin data in the tracker's basis (see :class:`SpectrumTracker`; dropped
    #: once the point's steps are done)
    track: Optional[list] = field(default=None, repr=False, compare=False)
    #: with eigenvalues, on the dense path: the corrector's ``Jx`` (a copy) of a point
    #: whose eigenvalues wait until its step is accepted (dropped once they are in)
    jx: Optional[np.ndarray] = field(default=None, repr=False, compare=False)

    @property
    def lam(self):
        return float(self.y[-1])


@dataclass
class BranchResult:
    """Points of one branch (in order), why it ended, and where its special points are."""

    points: list
    end_reason: str
    special: list = field(default_factory=list)  # indices into points
    #: what the result must say beyond its points (unlocated special points, counts
    #: of unstable eigenvalues that changed without a matching crossing)
    notes: list = field(default_factory=list)


class Continuation:
    """Continuation of one discretised system in parameter index ``k``.

    Parameters
    ----------
    system : BVPSystem
    p : ndarray, shape (m,)
        Full parameter vector; entry ``k`` is overwritten by the continued value.
    k : int
    opts : ContinuationOptions
    """

    def __init__(self, system, p, k, opts):
        self.system = system
        self.p = np.array(p, dtype=float)
        self.k = k
        self.opts = opts
        self.n = system.n
        #: inner-product weights of y = (x, lam): the quadrature weights, and 1 for lam
        self._W1 = np.append(np.asarray(system.weights, dtype=float), 1.0)
        #: end a branch that its discretisation no longer resolves (so that the
        #: caller can refine); when False, only warn once
        self.refine = True
        #: also end a branch (for the caller to refine) at a point whose count the
        #: system cannot certify on this discretisation (``system.certify``); the
        #: caller clears it where no finer discretisation would
        self.refine_stability = True
        #: the point that ended the last run for resolution (not stored)
        self.rejected = None
        #: range of the monitored component (default ``+-phi0_max``) and the
        #: end reason when a branch reaches its edge
        self.monitor_bounds = None
        self.monitor_reason = "phi0_max"
        self._warned = False
        #: the last full count on the sparse path (the next one's first ARPACK request)
        self._count_hint = -1
        #: what the current run() must report on its result (see _note)
        self.notes = []
        self._e_lam = np.zeros(self.n + 1)
        self._e_lam[-1] = 1.0
        # work arrays of the bordered system (see _bordered)
        self._pw = self.p.copy()
        self._F = np.zeros(self.n + 1)
        #: a sparse system (spectral elements): the bordered matrix as CSC, SuperLU
        #: for the corrector, the tangent and det; no dense n x n array anywhere
        self.sparse = bool(getattr(system.compiled, "sparse", False))
        self._B = None if self.sparse else np.zeros((self.n + 1, self.n + 1), order="F")
        #: last subspace of the near-zero spectrum (warm start of add_near)
        self._near_V = None
        #: how many near-zero eigenvalues a point gets (widened by the carried count)
        self.near_m = NEAR
        self._rng = np.random.default_rng(0)
        #: subspace iterations of every near-zero spectrum (a measure of its cost)
        self.near_iterations = []
        #: steps the chord certificate settled, and steps it refused (these paid
        #: for the dense count), without eigenvalues
        self.cert_settled = 0
        #: sparse path: points whose count was carried across their step (:meth:`_carry`)
        self.carried = 0
        self.cert_refused = 0
        #: with eigenvalues: the eigenbasis the counts are certified in, and how many
        #: points were certified by it (``tracked``) or needed a full solve
        self._tracker = SpectrumTracker()
        self.tracked = 0
        self.full_solves = 0
        self.refreshed = 0
        #: points whose count came from one disc on the axis and ``sign det``
        self.det_certified = 0
        #: ``(epoch, Discs)`` of the last point certified by the discs
        self._hint = None
        self._renew = True
        #: inside :meth:`_locate`: the corrector runs to its confirming iteration
        self._locating = False

    # -- small linear-algebra helpers ------------------------------------
    def dot(self, a, b):
        return float(np.dot(a, self._W1 * b))

    def row(self, t):
        return self._W1 * t

    def _params(self, lam):
        p = self.p.copy()
        p[self.k] = lam
        return p

    def _bordered(self, row, target):
        """``F, B`` of Newton on ``r(x, lam) = 0, row . y = target``, in work arrays."""
        n, k, cb = self.n, self.k, self.system.compiled
        F, B, pw = self._F, self._B, self._pw
        if self.sparse:
            def fun_sparse(y):
                pw[k] = y[n]
                Bs = cb.bordered_sparse(y[:n], pw, k, F, row)
                F[n] = row @ y - target
                return F, Bs
            return fun_sparse
        B[n] = row

        def fun(y):
            pw[k] = y[n]
            cb.eval_bordered(y[:n], pw, k, F, B)
            F[n] = row @ y - target
            return F, B
        return fun

    def _check(self, y):
        chk = self.system.check
        return chk(y[:-1]) if chk is not None else None

    def correct(self, y_guess, row, target, max_iter=None, contract=False, chord=False, tol=None, lu0=None):
        """Newton on ``r = 0, row . y = target`` (``chord``, ``lu0``: see :func:`newton`;
        ``tol``: instead of the options')."""
        return newton(self._bordered(row, target), y_guess, tol or self.opts.tol,
                      max_iter or self.opts.max_newton, check=self._check, contract=contract,
                      sparse=self.sparse, chord=chord, early=not self._locating, lu0=lu0)

    def _logdet_jx(self, Jx):
        """Sign and log|det| of ``Jx`` (dense LAPACK LU, or SuperLU for a sparse system)."""
        if self.sparse:
            return splu_logdet(splu_factor(Jx))
        return lu_logdet(lu_factor(np.array(Jx, order="F")))

    def finish(self, res, t_ref, eigen=True, near=False):
        """Turn a converged corrector into a :class:`ContPoint` (tangent, det sign, eigenvalues).

        Without eigenvalues (``opts.eigen`` False), a point that would get them
        (``eigen``) or asks for it (``near``) gets its near-zero spectrum instead,
        from the LU the corrector already has."""
        if self.sparse:
            z = res.lu.solve(self._e_lam)
            sB, lB = splu_logdet(res.lu)
        else:
            z = lu_solve(res.lu, self._e_lam)
            sB, lB = lu_logdet(res.lu)
        zl = z[-1]
        det_sign = sB * math.copysign(1.0, zl) if zl != 0 else 0.0
        logdet = lB + (math.log(abs(zl)) if zl != 0 else -math.inf)
        wz = self._W1 * z
        scale = 1.0 / math.sqrt(float(np.dot(z, wz)))
        if t_ref is not None and np.dot(t_ref, wz) < 0:
            scale = -scale
        pt = ContPoint(res.y, z * scale, det_sign, logdet, iterations=res.iterations)
        if res.status == "rounding":
            pt.note = res.message
        if eigen and self.opts.eigen:
            # the corrector's Jx (at its last iterate, within 10 tol of the point)
            self.add_eigen(pt, None if self.sparse else self._B[:self.n, :self.n])
        elif self.opts.eigen and near and not self.sparse:
            # a step's end (``near``): kept for its eigenvalues once the step is
            # accepted (run), no second evaluation of the Jacobian there; not for the
            # trial points of a location
            pt.jx = self._B[:self.n, :self.n].copy()
        elif (eigen or near) and not self.opts.eigen:
            if self.n <= CERT_N and self.system.certify_crossings and not self.sparse:
                # the dense count waits until a step's chord certificate refuses
                # (events_between); the corrector's Jx and LU are kept for it
                pt.cert = [self._B[:self.n, :self.n].copy(), res.lu, None]
            else:
                self.add_near(pt, res.lu, z)
        return pt

    def add_near(self, pt, lu=None, z=None, m=None):
        """The ``m`` (default: this continuation's ``near_m``, at first ``NEAR``)
        eigenvalues of ``Jx v = mu M v`` nearest zero, on ``pt.near``.

        Subspace iteration with Rayleigh-Ritz on ``Jx^-1 M`` (block size
        ``2 m``), warm-started from the last point's subspace: one iteration at
        most points. ``Jx^-1`` comes from the bordered LU of the corrector (``lu``,
        with ``z = B^-1 e_last``): ``B [U; m] = [W; 0]`` gives
        ``Jx^-1 W = U - z_x m / z_lam``. Without ``lu`` (a point built elsewhere),
        ``Jx`` is factorised. ``pt.near`` stays ``None`` where the iteration does not
        converge or ``Jx`` is singular.
        """
        n = self.n
        M = np.asarray(self.system.mass, dtype=float)
        if n <= NEAR_DENSE_N:
            # a dense eigenvalue solve costs less than the iteration below
            _, Jx, _ = self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))
            if self.sparse:
                Jx = Jx.toarray()
            try:
                pt.near_unstable, _ = eigenvalues(Jx, self.system.mass, 1)
            except (RuntimeError, np.linalg.LinAlgError):
                pt.near_unstable = -1
            return
        if self.sparse and lu is not None and z is not None and z[-1] != 0 and math.isfinite(z[-1]):
            zx = z[:n] / z[-1]

            def solve(W):
                X = lu.solve(np.asfortranarray(np.vstack([W, np.zeros((1, W.shape[1]))])))
                return X[:n] - np.outer(zx, X[n])
        elif self.sparse:
            _, Jx, _ = self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))
            f = splu_factor(Jx)
            if f is None:
                pt.near = None
                return

            def solve(W):
                return f.solve(np.asfortranarray(W))
        elif lu is not None and z is not None and z[-1] != 0 and math.isfinite(z[-1]):
            zx = z[:n] / z[-1]

            def solve(W):
                X, _ = lapack.dgetrs(lu[0], lu[1], np.vstack([W, np.zeros((1, W.shape[1]))]))
                return X[:n] - np.outer(zx, X[n])
        else:
            _, Jx, _ = self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))
            LU, piv, info = lapack.dgetrf(np.array(Jx, order="F"))
            if info != 0:
                pt.near = None
                return

            def solve(W):
                return lapack.dgetrs(LU, piv, W)[0]
        m = min(m or self.near_m, n // 2)
        # the last point's m Ritz vectors and m fresh random ones: a warm start alone
        # converges to eigenpairs it already holds, not necessarily the nearest zero
        V = self._rng.standard_normal((n, 2 * m))
        if self._near_V is not None and self._near_V.shape[0] == n:
            k = min(m, self._near_V.shape[1])
            V[:, :k] = self._near_V[:, :k]
        mu = None
        with np.errstate(all="ignore"):
            for it in range(NEAR_ITER):
                Q, _ = np.linalg.qr(V)
                AQ = solve(M @ Q if M.ndim == 2 else M[:, None] * Q)
                th, Y = np.linalg.eig(Q.T @ AQ)
                o = np.argsort(-np.abs(th))[:m]
                th, Y = th[o], Y[:, o]
                if not (np.all(np.isfinite(th)) and np.all(th != 0)):
                    break
                X = Q @ Y
                R = AQ @ Y - X * th
                V = AQ
                # converged: the Ritz pairs within half the radius (the ones that are
                # paired across a step), and the nearest
                inner = np.abs(th) >= 2.0 * np.abs(th[-1])
                inner[0] = True
                ok = np.abs(R).max(axis=0) <= NEAR_TOL * np.abs(th) * np.abs(X).max(axis=0)
                if it + 1 >= NEAR_MIN_ITER and np.all(ok[inner]):
                    mu = 1.0 / th
                    self.near_iterations.append(it + 1)
                    break
        if mu is not None:
            # the Ritz vectors, real (a complex pair spans the real and imaginary parts)
            W = np.hstack([X.real, X.imag])
            self._near_V = np.linalg.qr(W[:, np.abs(W).max(axis=0) > 0])[0][:, :m]
        if mu is None:
            pt.near = pt.near_vectors = None
            return
        o = np.argsort(np.abs(mu))
        pt.near = mu[o]
        pt.near_vectors = X[:, o] / np.linalg.norm(X[:, o], axis=0)

    def add_eigen(self, pt, Jx=None, ref=None):
        """``n_unstable`` and the leading eigenvalues of ``pt`` (``Jx`` its Jacobian, or
        evaluated here): certified in the tracker's basis where it can be (see
        :class:`SpectrumTracker`), from a full solve (which renews the basis) where not.
        On the sparse path, ``ref`` (the point before ``pt`` on its branch) offers the
        count carried across the step (:meth:`_carry`) before a full count."""
        p = self._params(pt.lam)
        if Jx is None:
            _, Jx, _ = self.system.compiled.eval(pt.y[:-1], p)
        bound = self.system.stability_bound
        pt.track = None
        if self.sparse and bound is not None:
            # shift-invert Arnoldi; the count is certain given the problem's bound
            # (see core.stability.sparse_eigenvalues)
            b, bi = bound(pt.y[:-1], p)
            if ref is None or not self._carry(pt, ref, Jx, b, bi):
                # the first request sized by the last count: on a long buckled plate
                # with 146 unstable eigenvalues, asking for 8, 16, ..., 256 took 3.9 s a
                # count (random set 6, N = 6672), of which the last request 2.9 s
                hint = self._count_hint
                k0 = max(8, int(COUNT_HINT_GROWTH * hint) + 8) if hint > 0 else 8
                try:
                    pt.n_unstable, pt.eigs = sparse_eigenvalues(Jx, self.system.mass, b, bi, self.opts.n_eigs,
                                                                k0=k0, dense_max=DENSE_FALLBACK_N)
                    self._count_hint = pt.n_unstable
                except (ArpackNoConvergence, RuntimeError, ValueError) as exc:
                    if self.n > DENSE_FALLBACK_N:
                        pt.n_unstable, pt.eigs = -1, None
                        pt.stability_note = f"stability not decided: shift-invert Arnoldi failed ({exc})"
                        return
                    log.debug("shift-invert Arnoldi failed (%s): a dense solve instead", exc)
                    pt.n_unstable, pt.eigs = eigenvalues(Jx.toarray(), self.system.mass, self.opts.n_eigs)
        else:
            Jd = Jx.toarray() if self.sparse else Jx
            A = None if self.sparse else reduced_operator(Jd, self.system.mass)
            if A is not None and A.shape[0] < TRACK_N:
                pt.spectrum = spectrum(A, np.ones(A.shape[0]))
                pt.n_unstable, pt.eigs = leading(pt.spectrum, self.opts.n_eigs)
            elif A is None:
                pt.spectrum = spectrum(Jd, self.system.mass)
                pt.n_unstable, pt.eigs = leading(pt.spectrum, self.opts.n_eigs)
            else:
                self._tracked_stability(pt, A)
        if self.system.certify is not None:
            pt.stability_note = self.system.certify(pt.y[:-1], p, Jx) or ""
            pt.refinable = bool(pt.stability_note)

    def _carry(self, pt, ref, Jx, bound, bound_im=0.0):
        """The count of ``pt`` carried from ``ref`` across the step between them (sparse
        path); False where it cannot be, and a full count follows.

        The problem's ``stability_bound`` bounds ``|Im mu|`` of the eigenvalues near the
        imaginary axis by ``bound_im`` (as :func:`sparse_eigenvalues` assumes too), so
        an eigenvalue of ``Jx v = mu M v`` changes half plane only within ``bound_im``
        of zero. Both ends get the ``NEAR`` eigenvalues nearest zero (:meth:`add_near`,
        linear in ``n``), paired across the step through their eigenvectors exactly as
        the step control without eigenvalues pairs them (:func:`_near_pairs`:
        one-to-one, ``|cos| >= NEAR_COS``, no pair moving by a quarter of the radius
        ``r``, so that no eigenvalue from beyond ``r / 2`` can have reached the axis).
        With ``bound_im < r / 2`` every crossing is among the pairs; the count is then
        ``ref``'s plus the pairs that go from ``Re mu < 0`` to ``> 0`` (a real one, or
        each member of a complex pair: a Hopf crossing), minus those that go back,
        provided that the parity agrees with the sign of ``det Jx`` (a real crossing
        flips it, a complex pair does not). Where no one-to-one pairing exists (two
        eigenvalues meeting within the step), groups that keep their invariant subspace
        (:func:`_near_groups`) carry the count instead: each group's unstable members at
        ``pt`` replace those at ``ref``, the parity of its negative real members follows
        ``det Jx``. A full count is made where neither is trusted, ``r / 2 <= bound_im``
        with ``NEAR_WIDE`` eigenvalues, the parity disagrees, ``ref`` has no certified
        count, or ``n <= NEAR_DENSE_N``.
        What this adds to the full count's assumptions is what the pairing cannot see
        (the module docstring): an eigenvalue beyond the six nearest zero moving four
        times faster than those inside, a near-defective pair whose eigenvectors stay
        parallel, an eigenvalue out and back within one step. The leading
        eigenvalues of a carried point are the ``n_keep`` nearest a shift just above
        ``ref``'s largest (:func:`top_eigenvalues`): informative, not part of the count."""
        if not CARRY or self.n <= NEAR_DENSE_N or ref.n_unstable < 0 or getattr(ref, "eigs", None) is None:
            return False
        if ref.det_sign == 0 or pt.det_sign == 0:
            return False
        self._near_of(ref)
        if pt.near is None:
            self.add_near(pt)
        while True:
            if ref.near is None or pt.near is None:
                return False
            pairs = _near_pairs(ref, pt)
            # where two eigenvalues meet within the step (a real pair turning complex, far
            # from the axis: random set 6), no one-to-one pairing exists; the groups that
            # keep their invariant subspace serve instead
            groups = _near_groups(ref, pt) if pairs is None else None
            if pairs is None and groups is None:
                return False
            r = min(float(np.abs(ref.near).max()), float(np.abs(pt.near).max()))
            if bound_im < 0.5 * r:
                break
            # too few eigenvalues to reach beyond the bound: more of them at both ends
            # (and from here on along the branch)
            m = 2 * max(len(ref.near), len(pt.near))
            if m > NEAR_WIDE or m > self.n // 2:
                return False
            self.near_m = max(self.near_m, m)
            self.add_near(ref, m=m)
            self.add_near(pt, m=m)
        if pairs is not None:
            x, y = pairs
        else:
            x = np.concatenate([ref.near[i] for i, _ in groups])
            y = np.concatenate([pt.near[j] for _, j in groups])
        change = _count_change(x, y, ref.det_sign != pt.det_sign)
        if change is None or ref.n_unstable + change < 0:
            return False
        # the leading eigenvalues near the last point's (the bound is loose, and
        # Arnoldi converges slowly far from its shift)
        top = ref.eigs[np.isfinite(ref.eigs)]
        if top.size == 0:
            return False
        try:
            eigs = _leading_near(Jx, self.system.mass, top, bound, self.opts.n_eigs)
        except (ArpackNoConvergence, RuntimeError, ValueError):
            return False
        pt.n_unstable, pt.eigs = ref.n_unstable + change, eigs
        self.carried += 1
        return True

    def _tracked_stability(self, pt, A):
        """The count and leading eigenvalues of the reduced operator ``A`` of ``pt``:
        Gershgorin discs in the tracker's basis, or a full solve that renews it."""
        tr, k = self._tracker, self.opts.n_eigs
        G = margin = F = hint = None
        for attempt in range(3):
            if attempt:
                # eigenvectors that moved: renew those columns only, first the one
                # whose column disc is widest for its distance from the axis (the
                # eigenvalue that moved most: on the plate's straight branch, the one
                # that crosses), then those whose discs still meet the axis
                cols = stale_column(G, margin, F) if attempt == 1 else touching(G, margin, F)
                if not (0 < cols.size <= 4 and tr.refresh(A, cols)):
                    break
                self.refreshed += 1
            got = tr.discs(A)
            if got is None:
                break
            G, margin = got
            F = offdiag_abs(G)
            # first the scaling of the last point certified in this basis (usually the
            # step's other end: then both ends share it, see _tracked_crossings)
            hint = self._hint[1] if self._hint is not None and self._hint[0] == tr.epoch else None
            g = gershgorin(G, margin, hint, F) if hint is not None else None
            if g is None:
                g = gershgorin(G, margin, F=F)
            if g is not None:
                self._tracked_point(pt, A, G, margin, g, int(np.count_nonzero(g.c.real > 0)))
                self._hint = (tr.epoch, g)
                self.tracked += 1
                return
            if np.isrealobj(A):
                # one real eigenvalue near the axis (next to a branch point or a fold,
                # or on one: a located point), isolated in its disc: its sign from
                # sign det A (see core.stability.axis_disc), no new basis
                ax = axis_disc(G, margin, F, hint)
                n_u = det_sign_count(A, ax[1].c, ax[0]) if ax is not None else None
                if n_u is not None:
                    self._tracked_point(pt, A, G, margin, False, n_u)
                    self.det_certified += 1
                    return
        self.full_solves += 1
        if not self._renew:
            pt.spectrum = spectrum(A, np.ones(A.shape[0]))
            pt.n_unstable, pt.eigs = leading(pt.spectrum, k)
            pt.track = [None, A, None, None, None]
            return
        w = tr.reset(A)
        pt.spectrum = w
        pt.n_unstable, pt.eigs = leading(w, k)
        got = tr.discs(A)
        pt.track = [tr.epoch, A] + (list(got) if got is not None else [None, None]) + [None]

    def _tracked_point(self, pt, A, G, margin, g, n_unstable):
        """Store a count certified in the tracker's basis on ``pt``, with the leading
        eigenvalues to second order (``g``: its :class:`Discs`, ``False`` where one disc
        meets the axis and the count came from ``sign det``)."""
        k = self.opts.n_eigs
        pt.n_unstable = n_unstable
        idx = np.argsort(-G.diagonal().real, kind="stable")[:k]
        lead = tracked_eigenvalues(G, idx)
        lead = lead[np.argsort(-lead.real, kind="stable")]
        if lead.size == k:
            pt.eigs = lead.astype(complex)
        else:
            pt.eigs = np.full(k, np.nan + 0j)
            pt.eigs[:lead.size] = lead
        pt.track = [self._tracker.epoch, A, G, margin, g]

    def _retrack(self, pt):
        """``pt.track`` in the tracker's current basis (``False`` where it cannot be)."""
        t, tr = pt.track, self._tracker
        if t is None or tr.X is None:
            return False
        if t[0] != tr.epoch or t[2] is None:
            got = tr.discs(t[1])
            if got is None:
                return False
            t[0], t[2], t[3], t[4] = tr.epoch, got[0], got[1], None
        return True

    def _current(self, a, b):
        e = self._tracker.epoch
        return all(p.track is not None and p.track[0] == e and p.track[2] is not None for p in (a, b))

    def _tracked_crossings(self, a, b):
        """:func:`_spectral_crossings` from the Gershgorin discs of the two ends in one
        basis, without their spectra; ``None`` where the discs cannot say.

        With one scaling for both ends and no disc meeting the axis at either, the
        discs whose centre changes side are the eigenvalues that cross along the chord
        between the ends' operators, and no other does (see :class:`SpectrumTracker`).
        Each must be isolated from every other disc at both ends: then it holds one
        eigenvalue there, real where its basis column is (a real crossing), one of a
        conjugate pair otherwise (a Hopf crossing)."""
        if not (self._retrack(a) and self._retrack(b)):
            return None
        ta, tb = a.track, b.track
        if ta[4] is False or tb[4] is False:
            # a disc on the axis at an end: its eigenvalue is not followed by its centre
            return None
        ga, gb = ta[4], tb[4]
        if ga is None or gb is None or ga.key != gb.key:
            # one scaling and orientation for both ends: b's, or a's
            Fa, Fb = (ga.F if ga is not None else None), (gb.F if gb is not None else None)
            if gb is not None and (g2 := gershgorin(ta[2], ta[3], gb, Fa)) is not None:
                ga = g2
            elif ga is not None and (g2 := gershgorin(tb[2], tb[3], ga, Fb)) is not None:
                gb = g2
            else:
                both = joint_gershgorin(ta[2], ta[3], tb[2], tb[3], Fa, Fb)
                if both is None:
                    return None
                ga, gb = both
        ca, ra, cb, rb = ga.c, ga.r, gb.c, gb.r
        cross = (ca.real > 0) != (cb.real > 0)
        if not cross.any():
            return 0, [], []
        for i in np.flatnonzero(cross):
            for c, r in ((ca, ra), (cb, rb)):
                sep = np.abs(c - c[i]) - r - r[i]
                sep[i] = math.inf
                if sep.min() <= 0:
                    return None
        partner = self._tracker.partner
        real = partner == np.arange(partner.size)
        n_real = int(np.count_nonzero(cross & real))
        hopf = []
        for i in np.flatnonzero(cross & ~real):
            if ca[i].imag > 0:
                hopf.append((complex(tracked_eigenvalues(ta[2], [i])[0]), complex(tracked_eigenvalues(tb[2], [i])[0])))
        return n_real, hopf, []

    def _full_spectrum(self, pt):
        """The full spectrum of ``pt`` (from its reduced operator), where it has none."""
        if pt.spectrum is None and pt.track is not None:
            pt.spectrum = spectrum(pt.track[1], np.ones(pt.track[1].shape[0]))

    def solve_at(self, y_guess, t_ref, row, target, eigen=True, contract=False, near=False):
        res = self.correct(y_guess, row, target, contract=contract)
        if not res.success:
            return None, res
        return self.finish(res, t_ref, eigen, near), res

    def keller(self, base, s, eigen=True, guess=None, contract=False, near=False):
        """Point on the branch at arclength projection ``s`` from ``base`` along ``base.t``."""
        row = self.row(base.t)
        if guess is None:
            guess = base.y + s * base.t
        return self.solve_at(guess, base.t, row, row @ base.y + s, eigen, contract, near)

    def predict(self, a, prev, s):
        """Predictor ``s`` along the branch from ``a``: the parabola through ``prev``
        and ``a`` tangent to ``a.t`` (the tangent line without ``prev``).

        Its error is ``O(s**3)`` against ``O(s**2)`` for the tangent (on the bent
        branch of the default scene: 1.9 LUs per point instead of 2.7). It is used only
        where ``prev`` lies at least ``|s| / 5`` back (a tiny ``h`` would amplify
        the points' own errors by ``1 / h**2``).
        """
        y = a.y + s * a.t
        if prev is None:
            return y
        d = prev.y - a.y
        h = -self.dot(a.t, d)
        if not h >= 0.2 * abs(s):
            return y
        return y + (s / h) ** 2 * (d + h * a.t)

    def initial_point(self, y0, t0):
        """Polish ``y0`` at fixed parameter and return it as a point with tangent near ``t0``."""
        e = np.zeros(self.n + 1)
        e[-1] = 1.0
        pt, res = self.solve_at(y0, t0, e, y0[-1])
        if pt is None:
            raise RuntimeError(f"start point does not converge: {res.message}")
        return pt

    def _is_known(self, q, known):
        """Is ``q`` one of the branch points ``known``?

        Entries are ``(lam, monitor, y)``: the parameter, the monitored component
        and the point ``y = (x, lam)`` (``(lam, monitor)`` pairs are taken too).
        The same point: ``lam`` within ``1e-7`` (relative, at least absolute), and
        the monitored component within ``1e-6``; without a monitor, the state
        within ``1e-6 * max(1, |x|, |x_known|)`` in the weighted norm of
        :meth:`dot` (two branch points at one parameter on different branches
        differ there). An entry without ``y`` then compares ``lam`` only.
        """
        mon = self.system.monitor
        w = None
        for kp in known:
            if not abs(kp[0] - q.lam) < 1e-7 * max(1.0, abs(q.lam)):
                continue
            if mon is not None:
                if abs(kp[1] - q.y[mon]) < 1e-6:
                    return True
                continue
            if len(kp) < 3 or kp[2] is None:
                return True
            if w is None:
                w = self._W1[:-1]
                xq = q.y[:-1]
                nq = float(np.dot(xq, w * xq))
            xk = np.asarray(kp[2], dtype=float)[:-1]
            d = xk - xq
            if math.sqrt(float(np.dot(d, w * d))) <= 1e-6 * math.sqrt(max(1.0, nq, float(np.dot(xk, w * xk)))):
                return True
        return False

    def _note(self, text):
        """Something the result must say (a missed or unlocated special point): kept
        on the branch (``BranchResult.notes``; dropped again if its step is rejected)."""
        log.debug("note: %s", text)
        self.notes.append(text)

    # -- events -------------------------------------------------------------
    def _locate(self, a, b, test, kind):
        """Find the zero of ``test(point)`` between points ``a`` and ``b`` (Brent on s)."""
        s_b = self.dot(a.t, b.y - a.y)

        def f(s):
            pt, res = self.keller(a, s, eigen=False)
            if pt is None:
                # exactly at a branch point of a trivial branch the bordered
                # matrix is singular: step off it by a hair (the test function
                # is continuous, so Brent's bracket is unharmed)
                for ds_ in (1e-9 * s_b, -1e-9 * s_b):
                    pt, res = self.keller(a, s + ds_, eigen=False)
                    if pt is not None:
                        break
            if pt is None:
                raise _LocateError(res.message)
            return test(pt)
        fa, fb = test(a), test(b)
        if fa == 0:
            return a
        # the test functions (det Jx, the tangent, an eigenvalue) at the point itself,
        # not at an iterate up to 10 tol away (see newton's ``early``)
        self._locating = True
        try:
            return self._locate_zero(a, b, f, fa, fb, s_b, kind)
        finally:
            self._locating = False

    def _locate_zero(self, a, b, f, fa, fb, s_b, kind):
        try:
            s_star = optimize.brentq(lambda s: f(s) if 0 < s < s_b else (fa if s <= 0 else fb),
                                     0.0, s_b, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=100)
        except (_LocateError, ValueError, RuntimeError) as exc:
            self._note(f"could not locate the {kind} between {self.system.param_names[self.k]} = "
                       f"{a.lam:.8g} and {b.lam:.8g}: {exc}")
            return None
        # no near-zero spectrum on a located point: it never ends a step; nor does it
        # renew the tracker's basis (its crossing eigenvalue is on the axis)
        self._renew = False
        try:
            pt, res = self.keller(a, s_star, eigen=False)
            if pt is not None and self.opts.eigen:
                # on the sparse path its count is carried from the step's start (a full
                # count costs 7 to 30 s at n = 8 000 to 13 000 with 175 unstable
                # eigenvalues: random set 6); the corrector's Jx on the dense one
                self.add_eigen(pt, None if self.sparse else self._B[:self.n, :self.n], ref=a)
        finally:
            self._renew = True
        if pt is None:
            self._note(f"could not locate the {kind} between {self.system.param_names[self.k]} = "
                       f"{a.lam:.8g} and {b.lam:.8g}: the point found does not converge ({res.message})")
            return None
        pt.kind = kind
        return pt

    def events_between(self, a, b, depth=0):
        """Special points strictly between ``a`` and ``b``, and subdivision points, in order."""
        out = []
        fold = np.sign(a.t[-1]) != np.sign(b.t[-1]) and a.t[-1] != 0 and b.t[-1] != 0
        det_change = a.det_sign != b.det_sign
        n_sign = 1 if det_change else 0
        name = self.system.param_names[self.k]
        hopf, unpaired = [], False
        if self.opts.eigen:
            dn = abs(b.n_unstable - a.n_unstable)
            quiet = dn == 0 and not det_change and not fold
            # where nothing changes, the discs are compared only where both ends are
            # in the current basis already (bringing one over costs as much as the
            # count it would confirm)
            crossings = self._tracked_crossings(a, b) if not quiet or self._current(a, b) else None
            if crossings is None and dn == 0 and not det_change and not fold \
                    and (a.spectrum is None or b.spectrum is None):
                # both counts certified and equal, no real crossing: nothing to follow
                # (what a count at the points cannot see, an eigenvalue out and back
                # within the step, a pairing of full spectra would not see either)
                crossings = (0, [], [])
            if crossings is None:
                self._full_spectrum(a), self._full_spectrum(b)
                crossings = _spectral_crossings(a, b)
            if crossings is None:
                # no full spectra (the sparse path): the counts and det Jx only; a
                # count changed by two without det Jx is a complex pair, located when
                # it is among the eigenvalues nearest zero at both ends
                split = dn > n_sign
                unpaired = split
                if self.sparse and dn == 2 and not det_change and not fold:
                    pair = self._near_hopf(a, b)
                    if pair is not None:
                        hopf, split, unpaired = [pair], False, False
            else:
                # every eigenvalue followed across the step (see _spectral_crossings):
                # one event a step, the real crossings as many as det Jx says
                n_real, hopf, clusters = crossings
                if len(clusters) == 1 and abs(clusters[0][0]) == 1 and clusters[0][1] <= 2 \
                        and det_change and n_real == 0 and not hopf \
                        and (clusters[0][2] > 0) == (clusters[0][3] > 0):
                    # two eigenvalues that meet on the real axis next to a branch point
                    # (a complex pair turning into the real pair of which one crosses),
                    # their sum (smooth through the meeting) on one side of zero: the one
                    # real crossing det Jx says. Where the sum changes sign the pair may
                    # have crossed as a complex one first (a Hopf point, then the meeting
                    # and the branch point): split.
                    n_real, clusters = 1, []
                unpaired = bool(clusters) or n_real % 2 != n_sign or n_real > 1
                split = unpaired or len(hopf) > 1 or (n_real > 0 and len(hopf) > 0)
        elif not self.system.certify_crossings:
            # an augmented system (a fold or branch point continued in two parameters):
            # its Jacobian repeats the spectrum of the original one, which the pairing
            # below cannot tell apart; its own ends are found by test functions
            dn, split = n_sign, False
        elif not det_change and _chord_certificate(a, b) <= CERT_Q:
            # no singular Jx on the chord between the ends' Jacobians, with margin:
            # no crossing at all, and the dense count is not needed
            self.cert_settled += 1
            dn, split = 0, False
        else:
            # no eigenvalue count: the real crossings of the near-zero spectrum
            if a.cert is not None or b.cert is not None:
                self.cert_refused += 1
            self._near_of(a), self._near_of(b)
            if a.near_unstable >= 0 and b.near_unstable >= 0:
                dn = abs(b.near_unstable - a.near_unstable)
            else:
                dn = _near_crossings(a, b)
            split = dn is None or dn > 1 or dn % 2 != n_sign
        if (split or (fold and not det_change)) and depth < 8:
            s_b = self.dot(a.t, b.y - a.y)
            mid, res = self.keller(a, 0.5 * s_b)
            if mid is not None:
                return self.events_between(a, mid, depth + 1) + [mid] + self.events_between(mid, b, depth + 1)
            self._note(f"a step that must be split ({name} = {a.lam:.8g} to {b.lam:.8g}) could not be: "
                       f"its midpoint does not converge ({res.message}); special points in it may be missed")
        elif fold and not det_change:
            self._note(f"a fold without a sign change of det Jx between {name} = {a.lam:.8g} and "
                       f"{b.lam:.8g}: a branch point next to it is not located")
        if self.opts.eigen and unpaired and crossings is None and dn == 2 and not det_change:
            # the sparse path: two eigenvalues cross without a sign change of det Jx
            self._note(f"n_unstable changes by 2 near {name} = {b.lam:.6g} without a sign change of det Jx: "
                       "a complex pair crosses the imaginary axis (a Hopf point), not located on spectral "
                       "elements")
        elif self.opts.eigen and unpaired and (dn > n_sign or crossings is not None):
            self._note(f"n_unstable changes by {dn} near {name} = {b.lam:.6g} without a matching crossing "
                       "(eigenvalues not followed across the step, or a point not located)")
        elif not self.opts.eigen and split:
            self._note(f"without eigenvalues, the crossings of det Jx between {name} = {a.lam:.8g} and "
                       f"{b.lam:.8g} are not certified ("
                       + ("near-zero spectrum not matched across the step" if dn is None else
                          f"{dn} eigenvalues cross, det Jx says {'an odd' if det_change else 'an even'}"
                          " number of real ones") + "): a branch point may be missed")
        if fold:
            pt = self._locate(a, b, lambda p: p.t[-1], "LP")
            if pt is not None:
                out.append(pt)
        elif det_change:
            ref = a.logdet

            def det_test(p):
                return p.det_sign * math.exp(min(p.logdet - ref, 700.0))
            pt = self._locate(a, b, det_test, "BP")
            if pt is None and depth == 0:
                # no continuous branch between a and b carries the sign change:
                # the corrector most likely jumped to a neighbouring branch
                raise _StepRejected("det Jx changes sign but no branch point lies between the points")
            if pt is not None:
                out.append(pt)
        for la, lb in hopf:
            pt = self._locate_hopf(a, b, la, lb)
            if pt is not None:
                out.append(pt)
        return out

    def _hopf_eigenvalue(self, pt, guess):
        """The eigenvalue of ``pt``'s linearisation in the upper half plane nearest
        ``guess`` (from the full spectrum), polished by :func:`refine_eigenvalue`."""
        _, Jx, _ = self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))
        if self.sparse:
            # shift-invert Arnoldi at the guess (complex shift): the few eigenvalues nearest it
            try:
                lam = nearest_eigenvalues(Jx, self.system.mass, guess, 4)
            except (ArpackNoConvergence, RuntimeError, ValueError) as exc:
                raise _LocateError(f"no eigenvalue near {guess:.4g}: {exc}") from None
            up = lam[lam.imag > 0]
            if not up.size:
                raise _LocateError("no complex eigenvalue left near the tracked pair")
            return up[np.argmin(np.abs(up - guess))]
        lam = pt.spectrum if pt.spectrum is not None else spectrum(Jx, self.system.mass)
        up = lam[lam.imag > 0]
        if not up.size:
            raise _LocateError("no complex eigenvalue left near the tracked pair")
        near = up[np.argmin(np.abs(up - guess))]
        mu, _, ok = refine_eigenvalue(Jx, self.system.mass, near)
        if not ok or not abs(mu - near) <= 1e-3 * max(1.0, abs(near)):
            # the correction went elsewhere: the QR estimate is what there is
            mu = near
        return mu

    def _locate_hopf(self, a, b, la, lb):
        """The Hopf point between ``a`` and ``b``: the zero of the real part of the
        complex eigenvalue followed from ``la`` (at ``a``) to ``lb`` (at ``b``), by
        Brent's method on the arclength of ``a``'s Keller family, as a fold or a
        branch point. The eigenvalue at each trial point is the one nearest the
        chord from ``la`` to ``lb`` (a step is only offered here when that pairing is
        unambiguous, see :func:`_complex_crossing`)."""
        s_b = self.dot(a.t, b.y - a.y)

        def track(p):
            f = min(max(self.dot(a.t, p.y - a.y) / s_b, 0.0), 1.0)
            return self._hopf_eigenvalue(p, la + f * (lb - la))
        try:
            ends = {id(a): track(a).real, id(b): track(b).real}
        except _LocateError as exc:
            self._note(f"could not locate the HB between {self.system.param_names[self.k]} = "
                       f"{a.lam:.8g} and {b.lam:.8g}: {exc}")
            return None
        if abs(ends[id(a)]) <= 1e-9 * max(1.0, abs(la)):
            # the step starts on the crossing (a restart from a Hopf point): it is
            # that point, not one inside the step
            return None
        if ends[id(a)] * ends[id(b)] > 0:
            # the refined ends disagree with the counts (a pair within rounding of the axis)
            self._note(f"the HB between {self.system.param_names[self.k]} = {a.lam:.8g} and {b.lam:.8g} "
                       "is not located: the pair's real part keeps its sign once refined")
            return None
        pt = self._locate(a, b, lambda p: ends[id(p)] if id(p) in ends else track(p).real, "HB")
        if pt is not None:
            try:
                mu = track(pt)
            except _LocateError:
                mu = complex(math.nan, math.nan)
            pt.omega = abs(mu.imag)
            log.info("Hopf point at %s = %.12g, omega = %.10g", self.system.param_names[self.k], pt.lam,
                     pt.omega)
        return pt

    def _near_hopf(self, a, b):
        """``(la, lb)``: the member in the upper half plane of a complex pair that
        crosses the imaginary axis between ``a`` and ``b``, at each end: from their
        near-zero spectra paired across the step (:func:`_near_pairs`), or from their
        leading eigenvalues; None where there is not exactly one such pair."""
        self._near_of(a), self._near_of(b)
        pairs = _near_pairs(a, b)
        if pairs is not None:
            x, y = pairs
            upper = ~_is_real(x) & ~_is_real(y) & (x.imag > 0) & (y.imag > 0)
            cross = upper & (np.sign(x.real) != np.sign(y.real))
            if np.count_nonzero(cross) == 1:
                k = int(np.flatnonzero(cross)[0])
                return complex(x[k]), complex(y[k])
        # a pair far from zero: among the leading eigenvalues of both ends (their
        # largest real parts), paired by value when each is the other's nearest
        ea, eb_ = (np.asarray(p.eigs) if p.eigs is not None else np.zeros(0) for p in (a, b))
        ua = ea[np.isfinite(ea) & (ea.imag > 0)]
        ub = eb_[np.isfinite(eb_) & (eb_.imag > 0)]
        found = []
        for la in ua:
            lb = ub[np.argmin(np.abs(ub - la))] if ub.size else None
            if lb is None or np.sign(la.real) == np.sign(lb.real):
                continue
            back = ua[np.argmin(np.abs(ua - lb))]
            if back == la and abs(lb - la) < 0.25 * abs(la.imag):
                found.append((complex(la), complex(lb)))
        return found[0] if len(found) == 1 else None

    def _near_of(self, pt):
        """Compute the near-zero spectrum of ``pt`` (factorising ``Jx``) where it has none."""
        if pt.near is None and pt.near_unstable < 0:
            self.add_near(pt)

    def _trivial_det(self, lam, ref):
        """Continuous sign-carrying ``det Jx`` on the trivial solution ``x = 0`` at ``lam``."""
        _, Jx, _ = self.system.compiled.eval(np.zeros(self.n), self._params(lam))
        sgn, ld = self._logdet_jx(Jx)
        return sgn * math.exp(min(ld - ref, 700.0)) if sgn else 0.0

    def trivial_branch_point(self, guess, h, grow=2.0, tries=6, ref_lam=None):
        """The branch point of the trivial solution ``x = 0`` near ``guess``: a sign
        change of ``det Jx(0, lam)`` bracketed in ``[guess - h, guess + h]``, ``h``
        multiplied by ``grow`` up to ``tries`` times, then Brent's method. Returns
        ``(lam, h)``, ``lam`` None where no bracket was found (``h`` the last tried).
        The determinants are scaled by their value at ``ref_lam`` (default ``guess``).
        ``ValueError`` or ``LinAlgError`` where a determinant cannot be evaluated."""
        _, Jx0, _ = self.system.compiled.eval(np.zeros(self.n), self._params(guess if ref_lam is None else ref_lam))
        _, ref = self._logdet_jx(Jx0)
        for k in range(tries):
            if k:
                h *= grow
            lo, hi = guess - h, guess + h
            if self._trivial_det(lo, ref) * self._trivial_det(hi, ref) < 0:
                lam = optimize.brentq(lambda v: self._trivial_det(v, ref), lo, hi, xtol=1e-14,
                                      rtol=4 * np.finfo(float).eps, maxiter=100)
                return lam, h
        return None, h

    def _corner_within(self, a, ds):
        """Does the monitor, extrapolated along ``a``'s tangent, reach zero within the
        step ``ds`` (where ``x = 0`` solves the problem)? Only then is a failed step
        taken for a corner ahead (:meth:`_arrival`)."""
        sysm, mon = self.system, self.system.monitor
        if sysm.trivial is None or mon is None or a.t[mon] == 0.0:
            return False
        s_zero = -float(a.y[mon]) / float(a.t[mon])
        return 0.0 < s_zero <= abs(ds) and bool(sysm.trivial(self._params(a.lam)))

    def _arrival(self, a, b):
        """The branch point where a branch from ``a`` meets the trivial solution.

        Where ``x = 0`` solves the problem (``system.trivial``), a branch whose
        monitored component goes to zero arrives at a branch point of the trivial
        branch. For a corner (the plate's bending pitchfork, ``Phi(0) ~ |T0 - T0c|``)
        ``det Jx`` keeps its sign along the path through it, so the test functions
        do not see it; the step either slides onto the trivial branch (``b`` has
        the monitor at zero), crosses to the mirror half (its sign flips), or fails
        at the corner (``b is None``). The branch point is then located on the
        trivial branch, near the parameter extrapolated along ``a``'s tangent, by
        Brent's method on the sign of ``det Jx(0, lam)``. Returns it (kind ``"BP"``,
        tangent along the trivial branch) or ``None``.
        """
        sysm, mon = self.system, self.system.monitor
        if sysm.trivial is None or mon is None or not sysm.trivial(self._params(a.lam)):
            return None
        ma = float(a.y[mon])
        if ma == 0.0 or a.t[mon] == 0.0:
            return None
        onto = False
        if b is not None:
            mb = float(b.y[mon])
            # onto: the monitor fell by 1e3 tol in one step, or the step approaches the
            # trivial solution and ends with the whole state within 1e3 tol of it (a
            # corner approached along a line, where the steps would shrink towards the
            # ill-conditioned corner; a branch leaving a branch point moves away)
            onto = abs(mb) <= 1e3 * self.opts.tol * abs(ma) or (
                abs(mb) < abs(ma) and float(np.abs(b.y[:-1]).max()) <= 1e3 * self.opts.tol)
            if not (mb * ma < 0 or onto):
                return None
        guess = a.lam - ma * a.t[-1] / a.t[mon]
        h = max(abs(guess - a.lam), abs(b.lam - a.lam) if b is not None else 0.0, 1e-9 * max(1.0, abs(guess)))
        # a step that slid onto the trivial branch has met it: not locating the branch
        # point there is a failure to report (a step that ends the branch, b None, has
        # its end reason; one that crosses to the mirror half may not have met it)
        where = (f"the branch reaches the trivial solution near {sysm.param_names[self.k]} = {guess:.8g}, "
                 "but its branch point is not located")
        try:
            lam, h = self.trivial_branch_point(guess, h, ref_lam=a.lam)
        except (ValueError, np.linalg.LinAlgError) as exc:
            if onto:
                self._note(f"{where} ({exc})")
            return None
        if lam is None:
            if onto:
                self._note(f"{where} (det Jx(0) keeps its sign within {h:.3g} of it)")
            return None
        y = np.zeros(self.n + 1)
        y[-1] = lam
        t = np.zeros(self.n + 1)
        t[-1] = 1.0 if lam >= a.lam else -1.0
        pt = ContPoint(y, t, 0.0, -math.inf, kind="BP")
        if self.opts.eigen:
            self.add_eigen(pt)
        log.info("branch arrives at the trivial branch: branch point at %s = %.12g",
                 sysm.param_names[self.k], lam)
        return pt

    # -- the branch ---------------------------------------------------------
    def run(self, first, lo, hi, stop, at=(), known=(), skip_first=False, progress=None, on_point=None,
            ds=None):
        """Continue from ``first`` (a ContPoint whose tangent points the way to go).

        Parameters
        ----------
        first : ContPoint
        lo, hi : float
            Parameter window; leaving it ends the branch exactly on its edge.
        stop : float
            ``lo`` or ``hi``: the edge that counts as the intended end.
        at : sequence of float
            Parameter values at which to store points exactly (kind ``"AT"``).
        known : sequence of (lam, monitor, y)
            Branch points already traced (:func:`elastobif.core.driver.known_entry`):
            running into one ends the branch. Compared by the parameter and the
            monitored component, or by the state without a monitor.
        skip_first : bool
            No event detection on the first step (``first`` is a branch point).
        progress : callable(n_points, lam), optional
        on_point : callable(ContPoint), optional
            Called for every point after ``first`` as it is accepted, in order.
        ds : float, optional
            First step, instead of the options' (a short one to leave a branch point).
        """
        o = self.opts
        self.notes = []
        width = hi - lo
        ds_max = o.ds_max if o.ds_max is not None else width / 25
        if ds is None:
            ds = o.ds if o.ds is not None else ds_max / 4
        ds = min(ds, ds_max)
        mon = self.system.monitor
        at_all = sorted(set(float(v) for v in at))
        at_set = set(at_all)
        at_in = [v for v in at_all if lo <= v <= hi]
        pts = [first]
        special = [0] if first.kind else []
        cos_max = math.cos(o.angle_max)
        end = None
        steps = 0
        # the point from which the branch point of a corner ahead was last sought (once
        # a point: the search does not depend on the step)
        corner_from = None
        while end is None:
            if steps >= o.max_steps:
                end = "max_steps"
                break
            steps += 1
            a = pts[-1]
            a_lam = a.lam
            # the first tangent from a branch point is a direction to leave by,
            # not the branch's tangent: no angle test on that step
            leaving = skip_first and len(pts) == 1
            # a requested value within the predicted step: step onto it directly
            # (one solve instead of a Keller step plus a landing); Keller's step
            # where that fails (near a fold, lam is no coordinate)
            prev = pts[-2] if len(pts) > 1 and not leaving else None
            b = None
            lam_pred = a_lam + ds * a.t[-1]
            v = None if leaving else _first_between(at_in, a_lam, lam_pred)
            if v is not None:
                pred = self.predict(a, prev, (v - a_lam) / (lam_pred - a_lam) * ds)
                b, res = self.solve_at(pred, a.t, self._e_lam, v, eigen=False, contract=True, near=True)
                if b is not None:
                    b.y[-1] = v
                    b.kind = "AT"
            if b is None:
                pred = self.predict(a, prev, ds)
                # stability only once the step is accepted (below)
                b, res = self.keller(a, ds, eigen=False, guess=pred, contract=True, near=True)
            turn_ok = leaving or (b is not None and self.dot(a.t, b.t) >= cos_max)
            # a corrector that lands far from its predictor may have jumped to
            # another branch (near a sharp fold or an imperfect pitchfork)
            if b is not None and turn_ok and not leaving:
                d = b.y - pred
                turn_ok = math.sqrt(self.dot(d, d)) <= o.max_corrector * ds
            # sample the curve in the plane (param, monitor) as a plot draws it: no
            # step longer than ds_max in the parameter or dphi0_max in the monitor
            if b is not None and turn_ok and ds > o.ds_min:
                turn_ok = abs(b.lam - a_lam) <= 1.0001 * ds_max and (
                    mon is None or abs(b.y[mon] - a.y[mon]) <= o.dphi0_max)
            bp = None
            if (b is None or not turn_ok) and corner_from is not a and self._corner_within(a, ds):
                # the branch runs into the trivial one at a corner within this step:
                # located now, not after the steps have shrunk towards it (the default
                # scene's bent branch from T0 = 4 down in theta_e crept 17 points
                # within 7e-8 of the corner before reaching ds_min)
                corner_from = a
                bp = self._arrival(a, None)
            if bp is None and (b is None or not turn_ok):
                if ds > o.ds_min:
                    ds = max(0.5 * ds, o.ds_min)
                    continue
                # a branch that runs into the trivial one at a corner (a pitchfork
                # with a non-smooth bifurcation equation) cannot be stepped past
                bp = self._arrival(a, None) if corner_from is not a else None
                if bp is None:
                    why = res.message if b is None else "tangent turns too fast"
                    end = f"ds_min: no step of ds >= {o.ds_min:g} ({why})"
                    break
            elif not leaving:
                bp = self._arrival(a, b)
            if bp is not None:
                pts.append(bp)
                end = "reached branch point"
                if self._is_known(bp, known):
                    bp.kind, end = "", "reached known branch point"     # traced already
                else:
                    special.append(len(pts) - 1)
                if on_point is not None:
                    on_point(bp)
                break
            # where does the step leave the window or the monitor range?
            landing = []
            if b.lam > hi or b.lam < lo:
                edge = hi if b.lam > hi else lo
                frac = (edge - a.lam) / (b.lam - a.lam)
                e = np.zeros(self.n + 1)
                e[-1] = 1.0
                landing.append((frac, e, edge, "stop" if edge == stop else "window"))
            m_lo, m_hi = self.monitor_bounds if self.monitor_bounds is not None else (-o.phi0_max, o.phi0_max)
            if mon is not None and not (m_lo <= b.y[mon] <= m_hi) and m_lo <= a.y[mon] <= m_hi:
                target = m_hi if b.y[mon] > m_hi else m_lo
                frac = (target - a.y[mon]) / (b.y[mon] - a.y[mon])
                e = np.zeros(self.n + 1)
                e[mon] = 1.0
                landing.append((frac, e, target, self.monitor_reason))
            if landing:
                frac, e, target, why = min(landing, key=lambda q: q[0])
                guess = a.y + frac * (b.y - a.y)
                c, res = self.solve_at(guess, a.t, e, target, eigen=False, near=True)
                if c is None:
                    ds = max(0.5 * ds, o.ds_min)
                    if ds <= o.ds_min:
                        end = f"{why}: landing failed ({res.message})"
                        break
                    continue
                # the constraint is linear in one coordinate: Newton leaves it within
                # rounding of the target; make it the target exactly
                c.y[np.flatnonzero(e)[0]] = target
                b = c
                end = why
            if self.system.resolved is not None:
                why = self.system.resolved(b.y[:-1], self._params(b.lam))
                if why and not self.refine:
                    b.note = why
                    if not self._warned:
                        log.warning("%s at %s = %.6g (resolution fixed by the user: going on, "
                                    "the points flagged)",
                                    why, self.system.param_names[self.k], b.lam)
                        self._warned = True
                elif why:
                    end = f"resolution: {why}"
                    break
            if o.eigen:
                # the branch's last point: a full solve there renews no basis (its
                # eigenvectors would serve no later point of this branch)
                self._renew = end is None
                try:
                    self.add_eigen(b, b.jx, ref=a)
                finally:
                    self._renew = True
                    b.jx = None
                if b.stability_note and b.refinable and self.refine and self.refine_stability:
                    self.rejected = b
                    end = f"resolution: {b.stability_note}"
                    break
            # events and exact parameter values between a and b
            n_notes = len(self.notes)
            try:
                inserted = [] if (skip_first and len(pts) == 1) else self.events_between(a, b)
            except _StepRejected as exc:
                if ds > 64 * o.ds_min:
                    log.debug("step rejected at %s = %.8g: %s", self.system.param_names[self.k], a.lam, exc)
                    # what the rejected step noted is not the branch's (the retry decides)
                    del self.notes[n_notes:]
                    ds *= 0.5
                    end = None
                    continue
                self._note(f"{exc} near {self.system.param_names[self.k]} = {a.lam:.8g}")
                inserted = []
            b_lam = b.lam
            if b_lam in at_set:
                b.kind = b.kind or "AT"
            if end is None and (b_lam == hi or b_lam == lo):
                # a step that lands exactly on an edge (onto a requested value there)
                end = "stop" if b_lam == stop else "window"
            for v in _between(at_all, a_lam, b_lam):
                frac = (v - a_lam) / (b_lam - a_lam)
                c, res_v = self.solve_at(a.y + frac * (b.y - a.y), a.t, self._e_lam, v)
                if c is None:
                    self._note(f"no point stored at the requested {self.system.param_names[self.k]} = {v:.8g}: "
                               f"it does not converge ({res_v.message})")
                else:
                    # lam is fixed by a linear constraint, but near a singular point the
                    # bordered LU leaves it off by cond * eps: make it v exactly
                    c.y[-1] = v
                    c.kind = "AT"
                    inserted.append(c)
            inserted.sort(key=lambda q: self.dot(a.t, q.y - a.y))
            step_pts = []
            for q in inserted:
                step_pts.append(q)
                if q.kind == "BP" and end is None and len(pts) > 1:
                    if self._is_known(q, known):
                        end = "reached known branch point"
                        q.kind = ""
                        break
            if end != "reached known branch point":
                step_pts.append(b)
            for q in step_pts:
                pts.append(q)
                if q.kind:
                    special.append(len(pts) - 1)
                if on_point is not None:
                    on_point(q)
            # the eigenvectors of the near-zero spectrum, and the Jacobians of the
            # chord certificate, pair one step's ends only
            a.near_vectors = a.cert = a.spectrum = a.track = a.jx = None
            for q in inserted:
                q.near_vectors = q.cert = q.spectrum = q.track = q.jx = None
            if progress is not None:
                progress(len(pts), pts[-1].lam)
            if b.iterations <= 2:
                ds = min(ds * 1.6, ds_max)
            elif b.iterations >= 5:
                ds = max(ds * 0.6, o.ds_min)
        # the last point's certificate data serves no further step
        pts[-1].cert = pts[-1].spectrum = pts[-1].track = pts[-1].jx = None
        for text in self.notes:
            log.warning("%s", text)
        return BranchResult(pts, end, special, list(self.notes))


def _between(values, a, b):
    """The entries of the sorted list ``values`` strictly between ``a`` and ``b``."""
    lo, hi = (a, b) if a <= b else (b, a)
    return values[bisect.bisect_right(values, lo):bisect.bisect_left(values, hi)]


def _first_between(values, a, b):
    """The entry of the sorted list ``values`` strictly between ``a`` and ``b`` nearest ``a``."""
    inside = _between(values, a, b)
    if not inside:
        return None
    return inside[0] if b > a else inside[-1]


def _is_real(z):
    """Entries of ``z`` real to rounding (an imaginary part below 1e-8 of the modulus)."""
    return np.abs(z.imag) <= 1e-8 * np.abs(z)


def _near_crossings(a, b):
    """How many real eigenvalues cross zero between the near-zero spectra of ``a`` and
    ``b`` (:func:`_near_pairs`), or ``None`` when the spectra cannot be paired."""
    pairs = _near_pairs(a, b)
    if pairs is None:
        return None
    x, y = pairs
    real = _is_real(x) & _is_real(y)
    return int(np.count_nonzero(real & (np.sign(x.real) != np.sign(y.real))))


#: a leading eigenvalue this many times farther from the next than the next is from
#: zero is found on its own shift (see :func:`_leading_near`)
ISOLATED = 10.0


def _leading_near(Jx, mass, top, bound, n_keep):
    """The ``n_keep`` leading eigenvalues of a point whose predecessor's were ``top``
    (largest real part first), by shift-invert just above them (:func:`top_eigenvalues`).
    Where the largest is isolated far above the rest (the meniscus layer's ~kappa**2,
    12648 against -0.85 next on the bent buckling branch at S0 ~ 15), one shift just
    above it sees the others as one cluster and Arnoldi crawls (0.38 s at n = 5057):
    that one is found alone and the others from a shift just above the second (0.025 s)."""
    def shift(k):
        gap = float(top[k].real - top[k + 1].real) if top.size > k + 1 else 1.0
        return min(float(top[k].real) + 0.25 * max(gap, 1e-3 * abs(float(top[k].real)), 1e-6), bound)
    if top.size > 2 and n_keep > 1 and top[0].real - top[1].real > ISOLATED * (abs(top[1].real) + 1.0):
        first = top_eigenvalues(Jx, mass, shift(0), 1)
        rest = top_eigenvalues(Jx, mass, shift(1), n_keep - 1)
        lam = np.concatenate([first[np.isfinite(first)], rest[np.isfinite(rest)]])
        return leading(lam[np.argsort(-lam.real)], n_keep)[1]
    return top_eigenvalues(Jx, mass, shift(0), n_keep)


def _near_pairs(a, b):
    """How many real eigenvalues cross zero between the near-zero spectra of the
    points ``a`` and ``b``, or ``None`` when the spectra cannot be paired across the step.

    Each point holds the ``m`` eigenvalues nearest zero, so every eigenvalue within
    ``r = min(max|a.near|, max|b.near|)`` of zero at both ends. An eigenvalue is
    followed across the step by its eigenvector, not by its value (a spectrum that
    shifts by more than its spacing looks unchanged by value): every eigenvalue
    within ``r / 2`` of zero, at either end, is paired with the one at the other end
    whose eigenvector is most nearly parallel to its own, and so is the eigenvalue
    nearest zero at ``a`` (so that a spectrum far from zero still measures its
    motion). The pairing is trusted when
    it is one-to-one, every pair's eigenvectors have ``|cos| >= NEAR_COS``, and
    no pair moves by ``r / 4`` or more (an eigenvalue beyond ``r / 2`` that moves no
    farther than those inside cannot reach zero). A crossing is a pair of real
    eigenvalues of opposite signs. Returns the paired eigenvalues ``(at a, at b)``.
    """
    la, lb, va, vb = a.near, b.near, a.near_vectors, b.near_vectors
    if la is None or lb is None or va is None or vb is None or va.shape[0] != vb.shape[0]:
        return None
    r = min(float(np.abs(la).max()), float(np.abs(lb).max()))
    cos = np.abs(va.conj().T @ vb)
    # the nearest eigenvalue always: its motion bounds what lies beyond r / 2
    pairs = {(0, int(np.argmax(cos[0])))}
    for k in np.flatnonzero(np.abs(la) < 0.5 * r):
        pairs.add((int(k), int(np.argmax(cos[k]))))
    for j in np.flatnonzero(np.abs(lb) < 0.5 * r):
        pairs.add((int(np.argmax(cos[:, j])), int(j)))
    ii = np.array([p[0] for p in pairs])
    jj = np.array([p[1] for p in pairs])
    if np.unique(ii).size != ii.size or np.unique(jj).size != jj.size:
        return None
    x, y = la[ii], lb[jj]
    if not (np.all(cos[ii, jj] >= NEAR_COS) and float(np.abs(x - y).max()) < 0.25 * r):
        return None
    return x, y


def _count_change(x, y, det_flips):
    """The change of ``n_unstable`` across a step from the eigenvalues ``x`` (at its start)
    and ``y`` (at its end) that hold every one able to cross the imaginary axis in it
    (pairs of :func:`_near_pairs` or groups of :func:`_near_groups`): the unstable ones
    at the end minus those at the start; ``None`` where that disagrees with the sign of
    ``det Jx`` (its flip, ``det_flips``, is the parity of the change in negative real
    eigenvalues: a complex pair's product is positive) or where an end holds an odd
    number of unstable complex eigenvalues (half a conjugate pair)."""
    def counts(z):
        real = _is_real(z)
        return (int(np.count_nonzero(z.real > 0)), int(np.count_nonzero(real & (z.real > 0))),
                int(np.count_nonzero(real & (z.real < 0))))
    ua, ra, na = counts(x)
    ub, rb, nb = counts(y)
    if (nb - na) % 2 != bool(det_flips) or (ua - ra) % 2 or (ub - rb) % 2:
        return None
    return ub - ua


#: least |cos| between two eigenvectors (at either end of a step) that joins them
#: into one group of :func:`_near_groups`
GROUP_COS = 0.5


def _near_groups(a, b):
    """The near-zero spectra of ``a`` and ``b`` in groups that keep their invariant
    subspace across the step, where :func:`_near_pairs` finds no one-to-one pairing
    (two eigenvalues that meet within the step: their eigenvectors turn, the plane
    they span does not). A list of index arrays ``(at a, at b)``, or ``None``.

    Eigenvalues are joined (across the step) to their best partner and to every
    eigenvector with ``|cos| >= GROUP_COS``; each connected group that holds an
    eigenvalue within ``r / 2`` of zero (or the nearest at ``a``), with ``r`` as in
    :func:`_near_pairs`, must have as many members at both ends, principal angles
    between its two subspaces with ``cos >= NEAR_COS``, and no member farther than
    ``r / 4`` from the other end's members. Then every eigenvalue that can reach the
    imaginary axis within the step is in a group, and the group's count of unstable
    members at each end is its share of ``n_unstable`` there.
    """
    la, lb, va, vb = a.near, b.near, a.near_vectors, b.near_vectors
    if la is None or lb is None or va is None or vb is None or va.shape[0] != vb.shape[0]:
        return None
    ma, mb = len(la), len(lb)
    r = min(float(np.abs(la).max()), float(np.abs(lb).max()))
    cos = np.abs(va.conj().T @ vb)
    parent = list(range(ma + mb))

    def root(u):
        while parent[u] != u:
            parent[u] = parent[parent[u]]
            u = parent[u]
        return u

    def join(i, j):
        parent[root(i)] = root(ma + j)
    for i in range(ma):
        join(i, int(np.argmax(cos[i])))
    for j in range(mb):
        join(int(np.argmax(cos[:, j])), j)
    for i, j in zip(*np.nonzero(cos >= GROUP_COS)):
        join(int(i), int(j))
    need = {root(int(i)) for i in np.flatnonzero(np.abs(la) < 0.5 * r)} | {root(0)}
    need |= {root(ma + int(j)) for j in np.flatnonzero(np.abs(lb) < 0.5 * r)}
    groups = []
    for g in sorted(need):
        ii = np.array([i for i in range(ma) if root(i) == g])
        jj = np.array([j for j in range(mb) if root(ma + j) == g])
        if ii.size != jj.size or ii.size == 0:
            return None
        qa, qb = np.linalg.qr(va[:, ii])[0], np.linalg.qr(vb[:, jj])[0]
        if float(np.linalg.svd(qa.conj().T @ qb, compute_uv=False).min()) < NEAR_COS:
            return None
        d = np.abs(la[ii][:, None] - lb[jj][None, :])
        if max(float(d.min(axis=1).max()), float(d.min(axis=0).max())) >= 0.25 * r:
            return None
        groups.append((ii, jj))
    return groups


def _spectral_crossings(a, b):
    """The crossings of the imaginary axis between the points ``a`` and ``b``, from
    their full spectra: ``(n_real, hopf, clusters)``, or ``None`` where either end
    has no full spectrum.

    Every eigenvalue is followed across the step by value: each eigenvalue of ``a``
    is joined to its nearest at ``b`` and each of ``b`` to its nearest at ``a``. A
    pair that are each other's nearest and lie closer together than half the
    distance from either to any other eigenvalue of its own spectrum (its conjugate
    included) is *followed*: an eigenvalue that moves less than half its separation
    cannot have swapped with a neighbour. The rest fall into clusters (the connected
    groups of the joins). A followed pair whose real part changes sign is a
    crossing: a real one (``n_real``, real at both ends) or a complex one (``hopf``:
    ``(at a, at b)`` of its member in the upper half plane, complex at both ends).
    ``clusters`` lists ``(change, size, sum_a, sum_b)`` for every cluster that changes
    its count of unstable eigenvalues (``size``: its most members at one end;
    ``sum_a``, ``sum_b``: the real parts of its members summed at each end), and for
    every followed pair that crosses while it changes from real to complex:
    the step must be split until the eigenvalues that cross are followed. A real pair that meets
    and leaves the real axis away from the imaginary axis (a collision, where no
    step is short enough to follow the two) is a cluster whose count does not change:
    no crossing, and nothing to split.

    What this cannot see: two crossings in opposite directions by the members of
    one cluster (its count unchanged), and an eigenvalue that crosses the axis and
    back within one step (a count unchanged at both ends) -- the limits of any count
    made at the points only.
    """
    la, lb = a.spectrum, b.spectrum
    if la is None or lb is None or la.size != lb.size or la.size == 0:
        return None
    D = np.abs(la[:, None] - lb[None, :])
    ia = np.argmin(D, axis=1)           # nearest at b of each eigenvalue of a
    jb = np.argmin(D, axis=0)           # nearest at a of each eigenvalue of b

    def separation(lam):
        S = np.abs(lam[:, None] - lam[None, :])
        np.fill_diagonal(S, math.inf)
        return S.min(axis=1) if lam.size > 1 else np.full(1, math.inf)
    sa, sb = separation(la), separation(lb)
    n = la.size
    idx = np.arange(n)
    mutual = jb[ia] == idx
    d = D[idx, ia]
    followed = mutual & (d < 0.5 * np.minimum(sa, sb[ia]))
    ua, ub = la.real > 0, lb.real > 0
    cross = followed & (ua != ub[ia])
    real_a, real_b = la.imag == 0, lb.imag[ia] == 0
    n_real = int(np.count_nonzero(cross & real_a & real_b))
    clusters = [(int(ub[ia[i]]) - int(ua[i]), 1, la[i].real, lb[ia[i]].real)
                for i in np.flatnonzero(cross & (real_a != real_b))]
    hopf = [(la[i], lb[ia[i]]) for i in np.flatnonzero(cross & ~real_a & ~real_b & (la.imag > 0))]
    rest = np.flatnonzero(~followed)
    if rest.size:
        # clusters: union-find over the joins of the eigenvalues not followed
        parent = list(range(2 * n))

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x
        for i in range(n):
            if not followed[i]:
                parent[find(i)] = find(n + int(ia[i]))
        followed_b = np.zeros(n, dtype=bool)
        followed_b[ia[followed]] = True
        for j in np.flatnonzero(~followed_b):
            parent[find(n + int(j))] = find(int(jb[j]))
        count, size_a, size_b, sum_a, sum_b = {}, {}, {}, {}, {}
        for i in rest:
            r = find(int(i))
            count[r] = count.get(r, 0) - int(ua[i])
            size_a[r] = size_a.get(r, 0) + 1
            sum_a[r] = sum_a.get(r, 0.0) + la[i].real
        for j in np.flatnonzero(~followed_b):
            r = find(n + int(j))
            count[r] = count.get(r, 0) + int(ub[j])
            size_b[r] = size_b.get(r, 0) + 1
            sum_b[r] = sum_b.get(r, 0.0) + lb[j].real
        clusters += [(v, max(size_a.get(r, 0), size_b.get(r, 0)), sum_a.get(r, 0.0), sum_b.get(r, 0.0))
                     for r, v in count.items() if v != 0]
    return n_real, hopf, clusters


def _chord_certificate(a, b, accept=CERT_Q):
    """An upper bound of ``q`` for the chord between the Jacobians of the points
    ``a`` and ``b`` (``q < 1`` proves every matrix on it regular), ``inf`` where it
    cannot be computed.

    With ``Ja, Jb`` the ends' ``Jx`` and ``D = Jb - Ja``, the chord is
    ``J(t) = Ja + t D = Ja (I + t Ja^-1 D) = Jb (I - (1 - t) Jb^-1 D)``, ``0 <= t <= 1``.
    ``I + E`` is regular whenever ``||E|| < 1`` in any submultiplicative norm, so
    with ``ra = ||Ja^-1 D||_F`` and ``rb = ||Jb^-1 D||_F`` the chord is regular
    for ``t < 1 / ra`` (from ``a``'s side) and for ``1 - t < 1 / rb`` (from ``b``'s);
    the two cover ``[0, 1]`` iff ``1 / ra + 1 / rb > 1``, i.e. iff
    ``q = ra rb / (ra + rb) < 1``. Split at ``t0 = rb / (ra + rb)``, each half is
    then ``Je (I + F)`` with ``||F||_F <= q`` (``Je`` its end), so a path
    ``J(t) + P(t)`` stays regular wherever ``||Je^-1 P(t)||_F < 1 - q``. Where
    ``ra <= accept`` already, ``ra`` is returned without ``rb`` (``q < ra``, and
    ``a``'s side alone covers the chord with ``||F||_F <= ra``).

    Notes
    -----
    ``Ja^-1`` costs no factorisation: it comes from the corrector's bordered LU
    (:func:`_cert_inverse`), once a point, which serves the two steps the point
    ends; a step then costs one or two products ``Ja^-1 D`` (``O(n**3)``, BLAS 3:
    about 8 us each at ``n = 43`` against 23 us for the solve with ``n``
    right-hand sides).
    The ratios are invariant under any row scaling of ``Jx`` (``(S Ja)^-1 S D``), so
    the plate's rows of size ``N**4 / L**2`` next to ``O(1)`` ones cost nothing,
    unlike the Lipschitz bound of ``sigma_min`` on the raw or a scaled matrix,
    ``sigma_min(Ja) + sigma_min(Jb) > ||D||`` (measured on the default scene with
    the same margin, ``>= 2 ||D||_F`` and ``sigma_min >= 1 / ||J^-1||_F``: 25 of 57
    steps raw, 20 row-scaled, 19 row-and-column-scaled; ``q <= 1/2``: 53). Rounding:
    the computed inverse is off by about ``cond(Jx) eps`` relative (on the default
    scene ``cond(Jx) <= 9e5``, and ``ra`` from the inverse and from a solve agree
    to 1.5e-15 relative), and ``Ja, Jb`` are the Jacobians at the corrector's
    last iterates, within its tolerance of the points; both are far inside the
    margin ``1 - CERT_Q``.
    """
    ca, cb = a.cert, b.cert
    if ca is None or cb is None or ca[0].shape != cb[0].shape:
        return math.inf
    D = cb[0] - ca[0]
    rho = []
    for c in (ca, cb):
        Ji = _cert_inverse(c)
        if Ji is None:
            return math.inf
        P = Ji @ D
        r = math.sqrt(float(np.einsum("ij,ij->", P, P)))
        if not math.isfinite(r):
            return math.inf
        if not rho and r <= accept:
            return r
        rho.append(r)
    ra, rb = rho
    return 0.0 if ra == 0.0 or rb == 0.0 else ra * rb / (ra + rb)


def _cert_inverse(c):
    """``Jx^-1`` of a point's certificate data ``c = [Jx, lu, inverse]``, computed
    once from the bordered LU (``None`` where ``Jx`` is singular to it).

    ``Jx^-1`` is the Schur complement of the bordered inverse:
    ``Jx^-1 = Bi_xx - Bi_x,lam Bi_lam,x / Bi_lam,lam`` with ``Bi = B^-1``.
    """
    if c[2] is None:
        lu, n = c[1], c[0].shape[0]
        Bi, info = lapack.dgetri(lu[0], lu[1])
        d = Bi[n, n] if info == 0 else 0.0
        if not (d != 0 and math.isfinite(d)):
            c[2] = False
        else:
            c[2] = Bi[:n, :n] - np.outer(Bi[:n, n], Bi[n, :n] / d)
    return c[2] if c[2] is not False else None


class _LocateError(Exception):
    pass


class _StepRejected(Exception):
    pass
