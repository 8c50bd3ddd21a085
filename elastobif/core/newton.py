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

import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from scipy.linalg import lapack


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
        ``"converged"``, ``"no convergence"``, ``"singular Jacobian"``,
        ``"non-finite values"`` or ``"domain"``.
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


def lu_logdet(lu):
    """Sign and log|det| of a matrix from its ``lu_factor`` output."""
    LU, piv = lu
    d = np.diag(LU)
    swaps = np.count_nonzero(piv != np.arange(piv.size))
    sign = (-1.0) ** swaps * np.prod(np.sign(d))
    with np.errstate(divide="ignore"):
        return float(sign), float(np.sum(np.log(np.abs(d))))


def newton(fun, y0, tol, max_iter=12, check=None, damped=False):
    """Solve ``F(y) = 0`` by Newton's method.

    Parameters
    ----------
    fun : callable(y) -> (F, J)
        Residual, shape (n,), and Jacobian, shape (n, n).
    y0 : ndarray, shape (n,)
    tol : float
    max_iter : int
    check : callable(y) -> str or None, optional
        Domain check; a message stops the iteration with status ``"domain"``.
    damped : bool
        Backtrack on the residual norm (for far-off starting guesses).
    """
    y = np.array(y0, dtype=float)
    step_norm = math.inf
    for k in range(max_iter + 1):
        if not math.isfinite(y.sum()):
            return NewtonResult(y, False, "non-finite values", "non-finite iterate", k, math.nan)
        if check is not None:
            msg = check(y)
            if msg:
                return NewtonResult(y, False, "domain", msg, k, math.nan)
        F, J = fun(y)
        absF = np.abs(F)
        res = float(absF.max())
        # a non-finite Jacobian shows in its LU diagonal: no separate n**2 check
        lu = lu_factor(J)
        udiag = np.abs(lu[0].diagonal())
        if not (math.isfinite(res) and math.isfinite(udiag.sum())):
            return NewtonResult(y, False, "non-finite values", "non-finite residual or Jacobian", k, math.nan)
        dmin = udiag.min()
        if dmin == 0.0 or dmin < 1e-14 * udiag.max():
            return NewtonResult(y, False, "singular Jacobian", "singular Jacobian", k, res)
        res_ok = res <= tol or bool(np.all(absF <= tol + _EPS8 * (np.abs(J) @ np.abs(y))))
        dy = lu_solve(lu, -F)
        step_norm = float(np.abs(dy).max())
        if res_ok and step_norm <= tol:
            # take the last step too: it costs nothing and, Newton being
            # quadratic, leaves an error of order step**2 instead of step. The
            # LU stays that of the Jacobian at y, within tol of the returned point.
            return NewtonResult(y + dy, True, "converged", "converged", k, res, lu)
        if k == max_iter:
            break
        if damped:
            t = 1.0
            while t > 1e-3:
                y_try = y + t * dy
                if check is None or not check(y_try):
                    F_try, _ = fun(y_try)
                    if np.all(np.isfinite(F_try)) and np.max(np.abs(F_try)) < (1 - 0.25 * t) * res + tol:
                        break
                t *= 0.5
            y = y + t * dy
        else:
            y = y + dy
    return NewtonResult(y, False, "no convergence",
                        f"no convergence in {max_iter} iterations (residual {res:.3g}, step {step_norm:.3g})",
                        max_iter, res)
