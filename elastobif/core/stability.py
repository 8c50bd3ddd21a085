"""Linear stability: the generalised eigenproblem ``J v = lambda M v``.

``M`` is diagonal with ones on the differential rows and zeros on the boundary
rows. The boundary rows are constraints ``J_bb v_b + J_bi v_i = 0``; eliminating
``v_b`` leaves the ordinary eigenproblem of the Schur complement

    (J_ii - J_ib J_bb^{-1} J_bi) v_i = lambda v_i,

which has the same finite eigenvalues and none of the infinite ones that a
QZ solve of the singular pencil would return.

A user's problem collocated rectangularly (:mod:`elastobif.core.problem`) has a
full mass matrix ``B``: its differential rows see the mass through the
interpolation matrix, and its boundary and integral rows are zero. The same
reduction applies with ``B`` for ``M``: the algebraic rows ``J_2 v = 0`` are solved
for as many unknowns (columns chosen by pivoted QR), leaving a square pencil
``(J_1 Z, B_1 Z)`` on the rest. Where ``B_1 Z`` is regular the finite
eigenvalues are those of ``(B_1 Z)^{-1} J_1 Z``; where it is not (a first-order
system whose mass is singular, such as ``y = (u, u')`` with ``M = [[0, 0], [1, 0]]``:
a constraint hidden one level deeper) the reduction is repeated on that pencil,
with an SVD to separate its algebraic rows, until the mass is regular. Every
level removes only exact infinite eigenvalues, so nothing is classified by a
threshold on ``|beta|``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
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


_ROW_SPLITS = {}


def _row_split(B):
    """Rows of the constant mass ``B`` that are zero (algebraic) and the others; cached."""
    key = id(B)
    out = _ROW_SPLITS.get(key)
    if out is None or out[2] is not B:
        zero = ~np.any(B != 0.0, axis=1)
        a, d = np.flatnonzero(zero), np.flatnonzero(~zero)
        if len(_ROW_SPLITS) > 64:
            _ROW_SPLITS.clear()
        out = _ROW_SPLITS[key] = (a, d, B)
    return out[0], out[1]


def _eliminate(J, B, a, d):
    """The square pencil left when the algebraic rows ``a`` of ``(J, B)`` are solved for
    as many unknowns: ``(J_1 Z, B_1 Z)`` with ``Z`` the null space of ``J[a]``."""
    if a.size == 0:
        return J[d], B[d]
    J2 = J[a]
    # the unknowns to eliminate: the best-conditioned columns of J2 (pivoted QR)
    _, _, perm = scipy.linalg.qr(J2, mode="economic", pivoting=True)
    c, f = np.sort(perm[:a.size]), np.sort(perm[a.size:])
    X = np.linalg.solve(J2[:, c], J2[:, f])
    J1, B1 = J[d], B[d]
    return J1[:, f] - J1[:, c] @ X, B1[:, f] - B1[:, c] @ X


def pencil_eigenvalues(J, B, depth=0):
    """Finite eigenvalues of ``J v = lambda B v`` for a constant (possibly singular)
    ``B`` whose nonzero rows are independent: see the module notes."""
    if depth == 0:
        a, d = _row_split(B)
    else:
        # a point-dependent mass: its algebraic rows from an SVD
        U, sv, _ = np.linalg.svd(B)
        r = int(np.count_nonzero(sv > 1e-12 * max(sv[0], np.finfo(float).tiny))) if sv.size else 0
        J, B = U.T @ J, U.T @ B
        B[r:] = 0.0
        a, d = np.arange(r, J.shape[0]), np.arange(r)
    if d.size == 0:
        return np.zeros(0, dtype=complex)
    Jr, Br = _eliminate(J, B, a, d)
    if Jr.shape[0] != Jr.shape[1]:
        raise np.linalg.LinAlgError("the mass matrix rows are not independent")
    lu, piv, info = lapack.dgetrf(Br)
    udiag = np.abs(np.diag(lu))
    regular = info == 0 and udiag.min() > 1e-11 * udiag.max()
    if regular:
        Br_inv_J, info = lapack.dgetrs(lu, piv, Jr)
        wr, wi, _, _, info = lapack.dgeev(Br_inv_J, compute_vl=0, compute_vr=0)
        if info != 0:
            raise RuntimeError(f"eigenvalues did not converge (dgeev info {info})")
        return wr + 1j * wi
    if depth >= 4:
        raise np.linalg.LinAlgError("the mass matrix leaves a pencil of index above 5")
    return pencil_eigenvalues(Jr, Br, depth + 1)


def spectrum(J, mass):
    """Every finite eigenvalue of ``J v = lambda M v``, largest real part first.

    ``mass`` is the diagonal of ``M`` (shape ``(n,)``) or a constant mass matrix
    (shape ``(n, n)``, see :func:`pencil_eigenvalues`)."""
    mass = np.asarray(mass)
    if mass.ndim == 2:
        lam = pencil_eigenvalues(np.asarray(J, dtype=float), mass)
    else:
        # LAPACK's geev directly (eigenvalues only): the scipy wrapper's overhead
        # is a fifth of the cost at N ~ 40
        wr, wi, _, _, info = lapack.dgeev(schur_operator(J, mass), compute_vl=0, compute_vr=0)
        if info != 0:
            raise RuntimeError(f"eigenvalues did not converge (dgeev info {info})")
        lam = wr + 1j * wi
    return lam[np.argsort(-lam.real, kind="stable")]


def leading(lam, n_keep):
    """``n_unstable`` and the ``n_keep`` first entries of the sorted spectrum ``lam`` (NaN-padded)."""
    n_unstable = int(np.count_nonzero(lam.real > 0))
    lead = np.full(n_keep, np.nan + 0j)
    lead[: min(n_keep, lam.size)] = lam[:n_keep]
    return n_unstable, lead


def eigenvalues(J, mass, n_keep=6):
    """Finite eigenvalues of ``J v = lambda M v``, largest real part first.

    Returns
    -------
    n_unstable : int
        Number of eigenvalues with positive real part.
    leading : ndarray, shape (n_keep,), complex
        The ``n_keep`` eigenvalues of largest real part.
    """
    return leading(spectrum(J, mass), n_keep)


def _mass_matrix(mass, n):
    m = np.asarray(mass, dtype=float)
    return np.diag(m) if m.ndim == 1 else m


def refine_eigenvalue(J, mass, lam, v=None, max_iter=10):
    """The eigenvalue of ``J v = lambda M v`` nearest the estimate ``lam``, to the
    rounding of ``J``'s own rows: Newton's method on

        (J - lambda M) v = 0,   c^H v = 1,

    whose Jacobian ``[[J - lambda M, -M v], [c^H, 0]]`` is regular at a simple
    eigenvalue (``c`` the start vector, from two steps of inverse iteration at
    ``lam`` when ``v`` is not given).

    A dense QR solve of the reduced operator (:func:`spectrum`) errs by
    ``eps ||A|| cond(lambda)`` with ``||A||`` of order ``N**4`` for a collocated second
    derivative; this residual-driven correction sees each row at its own scale,
    which is what lets a Hopf point be located to ``1e-10`` and better.

    Returns
    -------
    lam : complex
    v : ndarray, shape (n,), complex
    ok : bool
        Whether the correction converged (``|d lambda| <= 1e-13 max(1, |lambda|)``).
    """
    J = np.asarray(J.toarray() if hasattr(J, "toarray") else J, dtype=float)
    n = J.shape[0]
    M = _mass_matrix(mass, n)
    lam = complex(lam)
    if v is None:
        try:
            lu = scipy.linalg.lu_factor(J - lam * M, check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            return lam, None, False
        w = np.random.default_rng(0).standard_normal(n) + 0j
        for _ in range(2):
            w = scipy.linalg.lu_solve(lu, M @ w, check_finite=False)
            w /= np.linalg.norm(w)
        v = w
    v = np.asarray(v, dtype=complex)
    c = v / np.vdot(v, v)
    A = np.zeros((n + 1, n + 1), dtype=complex)
    A[n, :n] = c.conj()
    rhs = np.zeros(n + 1, dtype=complex)
    ok = False
    for _ in range(max_iter):
        Mv = M @ v
        A[:n, :n] = J - lam * M
        A[:n, n] = -Mv
        rhs[:n] = -(J @ v - lam * Mv)
        rhs[n] = 1.0 - np.vdot(c, v)
        try:
            d = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(d)):
            break
        v = v + d[:n]
        lam = lam + d[n]
        if abs(d[n]) <= 1e-13 * max(1.0, abs(lam)):
            ok = True
            break
    return lam, v, ok


def sparse_eigenvalues(J, mass, bound, bound_im=None, n_keep=6, sigma=None, k0=8, seed=0):
    """The unstable eigenvalues of ``J v = lambda M v`` without a dense solve: shift-invert Arnoldi.

    Parameters
    ----------
    J : scipy.sparse matrix, shape (n, n)
    mass : ndarray, shape (n,)
        Diagonal of ``M`` (zeros on the algebraic rows: boundaries, element interfaces).
    bound : float
        An upper bound on ``Re lambda`` over the finite spectrum, given by the problem
        (for ``J = d2/dS2 + q(S)`` with conditions that make it self-adjoint, ``max q``;
        see Notes). Nothing here can check it: a wrong bound is a wrong count.
    bound_im : float, optional
        A bound on ``|Im lambda|`` over the unstable eigenvalues; default ``bound``
        (0 for a real spectrum).
    n_keep : int
        How many eigenvalues to return, largest real part first.
    sigma : float, optional
        The shift; ``J - sigma M`` is factorised once by ``splu``. Default
        ``bound / 2``, the centre of the region that holds the unstable eigenvalues
        (for a real spectrum the disk searched is then just ``[0, bound]``, and the
        dense cluster of a long domain's eigenvalues near zero is not asked for).
    k0 : int
        Eigenvalues asked for first.

    Returns
    -------
    n_unstable : int
        Number of eigenvalues with positive real part.
    leading : ndarray, shape (n_keep,), complex
        The found eigenvalues of largest real part.

    Notes
    -----
    Why the count is certain: every unstable eigenvalue lies in the rectangle
    ``0 < Re lambda <= bound``, ``|Im lambda| <= bound_im``, so within the disk
    ``|lambda - sigma| <= R = hypot(max(|sigma|, |bound - sigma|), bound_im)``
    (the distance from ``sigma`` to the rectangle's farthest corner). ARPACK in shift-invert mode returns the ``k`` eigenvalues nearest
    ``sigma`` (the largest ``|nu|`` of ``(J - sigma M)^-1 M``, ``nu = 1 / (lambda -
    sigma)``; the infinite eigenvalues of the singular ``M`` map to ``nu = 0`` and
    come last). ``k`` is doubled until the farthest of them lies beyond that disk:
    then no eigenvalue inside it is missing, unstable ones included. When ``k``
    would reach the number of finite eigenvalues, the dense solve is used instead.
    ARPACK's own failure to converge raises (``ArpackNoConvergence``), never a
    silent short list.
    """
    import scipy.sparse as sp
    from scipy.sparse import linalg as spla

    J = sp.csc_matrix(J)
    mass = np.asarray(mass, dtype=float)
    n = J.shape[0]
    if mass.shape != (n,):
        raise ValueError(f"mass must have shape ({n},), got {mass.shape}")
    if not np.isfinite(bound):
        raise ValueError(f"bound must be finite, got {bound!r}")
    bound = max(float(bound), 0.0)
    bound_im = bound if bound_im is None else abs(float(bound_im))
    sigma = 0.5 * bound if sigma is None else float(sigma)
    R = math.hypot(max(abs(sigma), abs(bound - sigma)), bound_im)
    n_fin = int(np.count_nonzero(mass))
    M = sp.diags(mass).tocsc()
    lu = spla.splu((J - sigma * M).tocsc())
    op = spla.LinearOperator((n, n), matvec=lambda v: lu.solve(mass * v), dtype=float)
    v0 = np.random.default_rng(seed).standard_normal(n) * (mass != 0)
    k = max(int(k0), n_keep)
    while True:
        if k >= n_fin - 2:
            return eigenvalues(J.toarray(), mass, n_keep)
        nu = spla.eigs(op, k=k, which="LM", v0=v0, return_eigenvectors=False)
        lam = sigma + 1.0 / nu
        if np.abs(lam - sigma).max() > R:
            break
        k *= 2
    return leading(lam[np.argsort(-lam.real)], n_keep)
