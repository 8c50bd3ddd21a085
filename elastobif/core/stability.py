"""Linear stability: the generalised eigenproblem ``J v = lambda M v``.

``M`` is diagonal with ones on the differential rows and zeros on the boundary
rows. The boundary rows are constraints ``J_bb v_b + J_bi v_i = 0``; eliminating
``v_b`` leaves the ordinary eigenproblem of the Schur complement

    (J_ii - J_ib J_bb^{-1} J_bi) v_i = lambda v_i,

which has the same finite eigenvalues and none of the infinite ones that a
QZ solve of the singular pencil would return.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


_SPLITS = {}


def _split(mass):
    """Index arrays of the algebraic (``b``) and differential (``i``) rows of ``mass``."""
    key = mass.tobytes()
    out = _SPLITS.get(key)
    if out is None:
        b, i = np.flatnonzero(mass == 0), np.flatnonzero(mass != 0)
        out = _SPLITS[key] = (b, i, np.ix_(i, i), np.ix_(b, b), np.ix_(b, i), np.ix_(i, b))
    return out


def schur_operator(J, mass):
    """The reduced operator whose eigenvalues are the finite ones of ``(J, M)``."""
    b, i, ii, bb, bi, ib = _split(np.asarray(mass))
    Jii = J[ii]
    if b.size == 0:
        return Jii
    _, _, X, info = lapack.dgesv(J[bb], J[bi])
    if info != 0:
        raise np.linalg.LinAlgError(f"boundary block of the Jacobian is singular (dgesv info {info})")
    Jii -= J[ib] @ X
    return Jii


def eigenvalues(J, mass, n_keep=6):
    """Finite eigenvalues of ``J v = lambda M v``, largest real part first.

    Returns
    -------
    n_unstable : int
        Number of eigenvalues with positive real part.
    leading : ndarray, shape (n_keep,), complex
        The ``n_keep`` eigenvalues of largest real part.
    """
    # LAPACK's geev directly (eigenvalues only): the scipy wrapper's overhead
    # is a fifth of the cost at N ~ 40
    wr, wi, _, _, info = lapack.dgeev(schur_operator(J, mass), compute_vl=0, compute_vr=0)
    if info != 0:
        raise RuntimeError(f"eigenvalues did not converge (dgeev info {info})")
    lam = wr + 1j * wi
    lam = lam[np.argsort(-lam.real)]
    n_unstable = int(np.count_nonzero(lam.real > 0))
    lead = np.full(n_keep, np.nan + 0j)
    lead[: min(n_keep, lam.size)] = lam[:n_keep]
    return n_unstable, lead
