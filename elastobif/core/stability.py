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
import scipy.linalg as sla


def schur_operator(J, mass):
    """The reduced operator whose eigenvalues are the finite ones of ``(J, M)``."""
    b = np.flatnonzero(mass == 0)
    i = np.flatnonzero(mass != 0)
    Jii = J[np.ix_(i, i)]
    if b.size == 0:
        return Jii
    Jbb = J[np.ix_(b, b)]
    Jbi = J[np.ix_(b, i)]
    Jib = J[np.ix_(i, b)]
    return Jii - Jib @ np.linalg.solve(Jbb, Jbi)


def eigenvalues(J, mass, n_keep=6):
    """Finite eigenvalues of ``J v = lambda M v``, largest real part first.

    Returns
    -------
    n_unstable : int
        Number of eigenvalues with positive real part.
    leading : ndarray, shape (n_keep,), complex
        The ``n_keep`` eigenvalues of largest real part.
    """
    lam = sla.eigvals(schur_operator(J, mass), check_finite=False)
    lam = lam[np.argsort(-lam.real)]
    n_unstable = int(np.count_nonzero(lam.real > 0))
    lead = np.full(n_keep, np.nan + 0j)
    lead[: min(n_keep, lam.size)] = lam[:n_keep]
    return n_unstable, lead
