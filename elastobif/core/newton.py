"""Newton's method with the exact Jacobian, for square systems.

Converged means both the residual (max norm) and the Newton step (max norm)
from the returned point are below ``tol``. A residual row may instead sit at
the rounding level of its own evaluation, ``8 eps sum_j |J_ij| |y_j|``: with
``N`` in the hundreds a collocated second derivative has entries of order
``N**4 / L**2``, and no iteration can push that row's residual below its
rounding error (the step criterion still has to hold). The LU factorisation at the returned
point is part of the result, so that callers can reuse it (tangent, determinant
sign) without factorising again.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.sparse import csgraph
from scipy.sparse import linalg as spla


@dataclass
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    y : ndarray
        Last iterate (the solution when ``success``: the iterate at which both
        criteria held, plus its final Newton step).
    success : bool
    status : str
        ``"converged"``, ``"no convergence"``, ``"no contraction"``,
        ``"singular Jacobian"``, ``"non-finite values"`` or ``"domain"``; on the sparse
        path also ``"rounding"`` (a success: the steps stalled within ``FLOOR * tol``).
    message : str
    iterations : int
    residual : float
        Max norm of the residual at ``y``.
    lu : tuple or None
        :func:`lu_factor` of the Jacobian at the last iterate (when
        converged), which is within ``tol`` of ``y``.
    """

    y: np.ndarray
    success: bool
    status: str
    message: str
    iterations: int
    residual: float
    lu: Optional[Any] = None


_EPS8 = 8 * np.finfo(float).eps
#: LAPACK's LU, looked up at every newton() call (so that a profiler can wrap them)
_getrf, _getrs = lapack.dgetrf, lapack.dgetrs


def lu_factor(A):
    """LU with partial pivoting, ``(lu, piv)`` as ``scipy.linalg.lu_factor`` returns it.

    LAPACK's getrf called directly: the scipy wrapper's checks cost as much as
    the factorisation itself at the sizes of the hot path (N ~ 40).
    """
    lu, piv, info = lapack.dgetrf(A)
    if info < 0:
        raise ValueError(f"dgetrf: illegal argument {-info}")
    return lu, piv


def lu_solve(lu, b):
    """Solve with a factorisation from :func:`lu_factor`."""
    x, info = lapack.dgetrs(lu[0], lu[1], b)
    return x


@functools.lru_cache(maxsize=16)
def _arange(n):
    """``0, ..., n - 1`` (read-only, cached: the identity permutation of a pivot vector)."""
    a = np.arange(n, dtype=np.int32)
    a.flags.writeable = False
    return a


def lu_logdet(lu):
    """Sign and log|det| of a matrix from its ``lu_factor`` output."""
    LU, piv = lu
    d = LU.diagonal()
    if not d.all():
        return 0.0, -math.inf
    # scipy's piv is 0-based: row i was swapped with row piv[i] (not swapped: piv[i] == i)
    odd = (np.count_nonzero(d < 0) + np.count_nonzero(piv != _arange(piv.size))) % 2
    return (-1.0 if odd else 1.0), float(np.log(np.abs(d)).sum())


def splu_factor(A):
    """Sparse LU of a square matrix, ``scipy.sparse.linalg.splu`` of its CSC form.

    Returns the ``SuperLU`` object, or ``None`` when SuperLU finds the matrix
    exactly singular (a zero pivot).
    """
    A = sp.csc_matrix(A)
    try:
        return spla.splu(A)
    except RuntimeError:        # "Factor is exactly singular"
        return None


def splu_solve(lu, b):
    """Solve with a factorisation from :func:`splu_factor`."""
    return lu.solve(np.asarray(b, dtype=float))


def _perm_odd(perm):
    """Parity of a permutation: ``n - (number of cycles)`` transpositions.

    The cycles are the connected components of the graph ``i -> perm[i]``
    (O(n), in C): no Python loop over ``n``.
    """
    n = perm.size
    G = sp.csr_matrix((np.ones(n), (np.arange(n), perm)), shape=(n, n))
    ncyc = csgraph.connected_components(G, directed=True, connection="weak", return_labels=False)
    return (n - ncyc) % 2


def splu_logdet(lu):
    """Sign and log|det| of a matrix from its :func:`splu_factor` output.

    Notes
    -----
    SuperLU factorises ``Pr A Pc = L U`` with ``L`` unit lower triangular and the
    permutation matrices ``Pr[perm_r[j], j] = 1``, ``Pc[j, perm_c[j]] = 1``. So
    ``det A = det U / (det Pr det Pc) = prod(diag U) sgn(perm_r) sgn(perm_c)``
    (a permutation matrix has determinant ``+-1``, equal to its inverse's, the
    sign of the permutation it carries). The sign is therefore the parity of
    the negative diagonal entries of ``U`` plus those of both permutations.
    ``None`` (exactly singular) gives ``(0.0, -inf)``.
    """
    if lu is None:
        return 0.0, -math.inf
    d = lu.U.diagonal()
    if not d.all():
        return 0.0, -math.inf
    odd = (np.count_nonzero(d < 0) + _perm_odd(lu.perm_r) + _perm_odd(lu.perm_c)) % 2
    return (-1.0 if odd else 1.0), float(np.log(np.abs(d)).sum())


def _sparse_singular(J, lu, rtol=1e-14):
    """:func:`_singular` for a SuperLU factorisation: each pivot of ``U`` against
    the largest entry of the row of ``J`` it came from (row ``i`` of ``Pr J`` is
    row ``j`` of ``J`` where ``perm_r[j] = i``).

    With column pivoting too this is a heuristic, as for the dense LU: a tiny
    relative pivot flags the matrix, a regular one never shows one that small.
    """
    scale = abs(J).max(axis=1).toarray().ravel()
    src = np.empty_like(lu.perm_r)
    src[lu.perm_r] = np.arange(lu.perm_r.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(lu.U.diagonal()) / scale[src]
    return not bool(np.all(rel >= rtol))


def _singular(J, LU, piv, rtol=1e-14):
    """Is ``J`` singular to rounding, judged row by row?

    The plain pivot ratio ``min |U_ii| / max |U_ii|`` mixes the scales of the
    rows: a collocated second derivative on a short domain has entries of order
    ``N**4 / L**2`` next to boundary rows of order ``N**2 / L`` and the arclength
    row of order ``L / N``, so a regular matrix can show a ratio of 1e-11 and a
    matrix near a branch point one below 1e-14 long before it is singular to
    rounding. Each pivot is compared instead with the largest entry of the row it
    came from (partial pivoting: row ``i`` of ``U`` is row ``perm[i]`` of ``J``
    after elimination).
    """
    n = piv.size
    perm = np.arange(n)
    for i, p in enumerate(piv):
        if p != i:
            perm[i], perm[p] = perm[p], perm[i]
    scale = np.abs(J).max(axis=1)[perm]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(LU.diagonal()) / scale
    return not bool(np.all(rel >= rtol))


def _next_iterate(fun, y, dy, res, tol, check, damped):
    """``y - dy``, or with ``damped`` the longest ``y - t dy`` (``t`` halved from 1 to 1e-3)
    whose residual falls by at least ``t / 4`` of ``res`` (backtracking on the residual)."""
    if not damped:
        return y - dy
    t = 1.0
    while t > 1e-3:
        y_try = y - t * dy
        if check is None or not check(y_try):
            F_try, _ = fun(y_try)
            if np.all(np.isfinite(F_try)) and np.max(np.abs(F_try)) < (1 - 0.25 * t) * res + tol:
                break
        t *= 0.5
    return y - t * dy


#: early acceptance: a Newton step within ``QUAD_STEP * tol``, in the quadratic regime
#: (see :func:`_quadratic`), is the last one needed
QUAD_STEP, QUAD_ERR, QUAD_KAPPA = 10.0, 0.01, 1e-3


def _quadratic(step, last_step, res, last_res, tol, rcond):
    """Is the iterate after ``step`` within ``tol`` already, so that the iteration that
    would confirm it (one more evaluation and LU, whose step is at the rounding level)
    can be saved? Where the steps contract by ``theta = step / last_step``, the error
    left after taking ``step`` is at most ``theta / (1 - theta) * step`` (a contraction
    that persists; Newton's is quadratic, so it only improves), asked to be below
    ``QUAD_ERR * tol``. Accepted only with ``step <= QUAD_STEP * tol`` (the Jacobian
    and LU returned, at the iterate before the step, stay within ``10 tol`` of the
    point) and a residual that fell by a tenth at least. Measured on the bent branch
    of the default scene: steps 1.3e-5, 4.0e-10, then 1.1e-14 where the bound said
    1.2e-14.

    Not next to a singular Jacobian: the point's tangent and ``det`` are read from
    that LU, and a Jacobian ``step`` away moves them by about ``kappa * step``
    (``kappa`` at least ``1 / rcond``, the ratio of the extreme pivots), asked to be
    below ``QUAD_KAPPA``. Near a branch point (pivot ratio 1e-11 on spectral
    elements) the early stop had moved the tangents enough to land points within
    1e-8 of it, where the solve stalls at its conditioning."""
    if not (last_step < math.inf and step <= QUAD_STEP * tol and res <= 0.1 * last_res
            and step <= QUAD_KAPPA * rcond):
        return False
    theta = step / last_step
    return theta < 0.5 and theta / (1.0 - theta) * step <= QUAD_ERR * tol


def _no_convergence(y, max_iter, res, step_norm):
    return NewtonResult(y, False, "no convergence",
                        f"no convergence in {max_iter} iterations (residual {res:.3g}, step {step_norm:.3g})",
                        max_iter, res)


def newton(fun, y0, tol, max_iter=12, check=None, damped=False, contract=False, sparse=False, chord=False,
           early=True, lu0=None):
    """Solve ``F(y) = 0`` by Newton's method.

    Parameters
    ----------
    fun : callable(y) -> (F, J)
        Residual, shape (n,), and Jacobian, shape (n, n). The arrays may be
        buffers that the next call overwrites.
    y0 : ndarray, shape (n,)
    tol : float
    max_iter : int
    check : callable(y) -> str or None, optional
        Domain check; a message stops the iteration with status ``"domain"``.
    damped : bool
        Backtrack on the residual norm (for far-off starting guesses).
    contract : bool
        Fail (status ``"no contraction"``) as soon as a Newton step is longer
        than the one before. Newton from a good guess contracts at every
        step; a corrector that wanders off first and converges later has
        usually found another solution (a continuation step jumping branches).
    sparse : bool
        ``fun`` returns a ``scipy.sparse`` Jacobian: factorised by
        :func:`splu_factor`, and the result's ``lu`` is the ``SuperLU`` object
        (use :func:`splu_solve` and :func:`splu_logdet` on it). The dense path
        is unchanged.
    lu0 : SuperLU, optional
        Sparse chord method only: this factorisation (of a nearby point's Jacobian)
        instead of one at ``y0``. The iterate it converges to solves ``F = 0`` all the
        same; only the rate depends on how near. Pass ``contract=True`` with it.
    chord : bool
        Sparse path: factorise the Jacobian at ``y0`` only and reuse it (a chord
        method, linear convergence): for a start within rounding of the solution
        (a point moved onto a finer mesh) the steps cost one solve each, not an LU.
        The result's ``lu`` is the factorisation at ``y0``.
    early : bool
        Stop one iteration early where the contraction shows that the last step left
        an error below ``tol / 100`` (:func:`_quadratic`); then the returned ``lu`` is
        that of an iterate within ``10 tol`` of the point, not within ``tol``. Off
        where a test function is read from the factorisation to locate a point.
    """
    if sparse:
        return _newton_sparse(fun, y0, tol, max_iter, check, damped, contract, chord, early, lu0)
    if lu0 is not None:
        raise ValueError("lu0 is for the sparse chord method")
    y = np.array(y0, dtype=float)
    if not math.isfinite(y.sum()):
        return NewtonResult(y, False, "non-finite values", "non-finite iterate", 0, math.nan)
    step_norm = last_step = last_res = math.inf
    getrf, getrs = _getrf, _getrs
    for k in range(max_iter + 1):
        if check is not None:
            msg = check(y)
            if msg:
                return NewtonResult(y, False, "domain", msg, k, math.nan)
        F, J = fun(y)
        res = float(np.abs(F).max())
        # a non-finite Jacobian shows in its LU diagonal: no separate n**2 check
        LU, piv, info = getrf(J)
        if info < 0:
            raise ValueError(f"dgetrf: illegal argument {-info}")
        udiag = np.abs(LU.diagonal())
        dmin, dmax = float(udiag.min()), float(udiag.max())
        if not (math.isfinite(res) and math.isfinite(dmax)):
            return NewtonResult(y, False, "non-finite values", "non-finite residual or Jacobian", k, math.nan)
        if dmin == 0.0 or (dmin < 1e-14 * dmax and _singular(J, LU, piv)):
            return NewtonResult(y, False, "singular Jacobian", "singular Jacobian", k, res)
        dy, _ = getrs(LU, piv, F)      # J dy = F: the Newton step is -dy
        step_norm = float(np.abs(dy).max())
        if not math.isfinite(step_norm):
            return NewtonResult(y, False, "non-finite values", "non-finite Newton step", k, res)
        if contract and step_norm > last_step and step_norm > tol:
            return NewtonResult(y, False, "no contraction",
                                f"Newton step grew from {last_step:.3g} to {step_norm:.3g}", k, res)
        if step_norm <= tol and (res <= tol or bool(np.all(np.abs(F) <= tol + _EPS8 * (np.abs(J) @ np.abs(y))))):
            # take the last step too: it costs nothing and, Newton being
            # quadratic, leaves an error of order step**2 instead of step. The
            # LU stays that of the Jacobian at y, within tol of the returned point.
            return NewtonResult(y - dy, True, "converged", "converged", k, res, (LU, piv))
        if early and _quadratic(step_norm, last_step, res, last_res, tol, dmin / dmax):
            # the confirming iteration saved; counted as done (the step control
            # reads the count)
            return NewtonResult(y - dy, True, "converged", "converged", k + 1, res, (LU, piv))
        last_step, last_res = step_norm, res
        if k == max_iter:
            break
        y = _next_iterate(fun, y, dy, res, tol, check, damped)
    return _no_convergence(y, max_iter, res, step_norm)


#: sparse Newton: steps that stop shrinking (by half or more) while within this factor
#: of ``tol`` are the solve's rounding; the iterate is returned with status
#: ``"rounding"`` (a success, which the caller flags) instead of "no convergence"
FLOOR = 10.0


def _rounding(y, step, tol, pivots, k, res, lu):
    """The sparse Newton's result where its steps stall within ``FLOOR * tol`` (a success
    that the caller flags, with the level reached)."""
    return NewtonResult(y, True, "rounding",
                        f"Newton steps stall at {step:.2g}, above tol = {tol:g}: the rounding "
                        f"of the linear solve at n = {len(y)} (pivot ratio {pivots:.1e})", k, res, lu)


def _newton_sparse(fun, y0, tol, max_iter, check, damped, contract, chord=False, early=True, lu0=None):
    """:func:`newton` with a sparse Jacobian: the same criteria, step by step."""
    y = np.array(y0, dtype=float)
    if not math.isfinite(y.sum()):
        return NewtonResult(y, False, "non-finite values", "non-finite iterate", 0, math.nan)
    if lu0 is not None and not chord:
        raise ValueError("lu0 is for the chord method")
    step_norm = last_step = last_res = math.inf
    band = 0
    lu, dmin, dmax = lu0, 1.0, 1.0
    for k in range(max_iter + 1):
        if check is not None:
            msg = check(y)
            if msg:
                return NewtonResult(y, False, "domain", msg, k, math.nan)
        F, J = fun(y)
        J = sp.csc_matrix(J)
        res = float(np.abs(F).max())
        if not (math.isfinite(res) and np.all(np.isfinite(J.data))):
            return NewtonResult(y, False, "non-finite values", "non-finite residual or Jacobian", k, math.nan)
        if not (chord and (k > 0 or lu0 is not None)):
            lu = splu_factor(J)
            if lu is None:
                return NewtonResult(y, False, "singular Jacobian", "singular Jacobian", k, res)
            udiag = np.abs(lu.U.diagonal())
            dmin, dmax = float(udiag.min()), float(udiag.max())
            if dmin == 0.0 or (dmin < 1e-14 * dmax and _sparse_singular(J, lu)):
                return NewtonResult(y, False, "singular Jacobian", "singular Jacobian", k, res)
        dy = lu.solve(np.asarray(F, dtype=float))
        step_norm = float(np.abs(dy).max())
        if not math.isfinite(step_norm):
            return NewtonResult(y, False, "non-finite values", "non-finite Newton step", k, res)
        if contract and step_norm > last_step and step_norm > tol:
            if not chord and k >= 2 and step_norm <= FLOOR * tol:
                # a step that grows within FLOOR * tol after one that was there too is
                # the rounding of the solve, not a corrector wandering off to another
                # solution: the iterate before it (random set 6's branch ended at
                # ds_min on "Newton step grew from 1.39e-10 to 2.51e-10" at n = 15345)
                return _rounding(y, last_step, tol, dmin / dmax, k, res, lu)
            return NewtonResult(y, False, "no contraction",
                                f"Newton step grew from {last_step:.3g} to {step_norm:.3g}", k, res)
        # within FLOOR * tol and not shrinking (by half), or there three times
        band = band + 1 if tol < step_norm <= FLOOR * tol else 0
        # (not for a chord method, whose steps shrink linearly by design)
        stalled = not chord and k >= 2 and band and (step_norm >= 0.5 * last_step or band >= 3)
        if step_norm <= tol and (res <= tol or bool(np.all(np.abs(F) <= tol + _EPS8 * (abs(J) @ np.abs(y))))):
            return NewtonResult(y - dy, True, "converged", "converged", k, res, lu)
        if early and not chord and _quadratic(step_norm, last_step, res, last_res, tol, dmin / dmax):
            return NewtonResult(y - dy, True, "converged", "converged", k + 1, res, lu)
        last_step, last_res = step_norm, res
        if stalled:
            # the steps no longer shrink, within FLOOR * tol: they are the rounding of
            # the solve (tens of thousands of unknowns, or a Jacobian near singular:
            # the pivot ratio says which), not convergence still to come
            return _rounding(y - dy, step_norm, tol, dmin / dmax, k, res, lu)
        if k == max_iter:
            break
        y = _next_iterate(fun, y, dy, res, tol, check, damped)
    return _no_convergence(y, max_iter, res, step_norm)
