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

import cmath
import math

import numpy as np
import scipy.linalg
from scipy.linalg import lapack


_SPLITS = {}
#: the rounding of a product's entry per unit of its order (``SpectrumTracker.discs``)
_EPS16 = 16.0 * float(np.finfo(float).eps)


def _split(mass):
    """Index arrays of the algebraic (``b``) and differential (``i``) rows of ``mass``."""
    # by identity first (a system's mass is one array), by value where that misses
    hit = _SPLITS.get(id(mass))
    if hit is not None and hit[0] is mass:
        return hit[1]
    key = mass.tobytes()
    out = _SPLITS.get(key)
    if out is None:
        b, i = np.flatnonzero(mass == 0), np.flatnonzero(mass != 0)
        if b.size == 2 and i.size and b[0] == 0 and b[1] == mass.size - 1:
            # the boundary rows first and last (a collocated two-point problem):
            # slices, no gathers
            n = mass.size
            s, e = slice(1, n - 1), slice(0, n, n - 1)
            out = (b, i, (s, s), (e, e), (e, s), (s, e))
        else:
            out = (b, i, np.ix_(i, i), np.ix_(b, b), np.ix_(b, i), np.ix_(i, b))
        _SPLITS[key] = out
    if len(_SPLITS) > 256:
        _SPLITS.clear()
    _SPLITS[id(mass)] = (mass, out)
    return out


def schur_operator(J, mass):
    """The reduced operator whose eigenvalues are the finite ones of ``(J, M)``."""
    b, i, ii, bb, bi, ib = _split(np.asarray(mass))
    Jii = np.array(J[ii])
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
        A = schur_operator(J, mass)
        if A.size == 0:
            # no differential unknown (an onset or fold curve's augmented system): no
            # count to give. (geev refuses a 0 x 0 matrix, and LAPACK printed
            # "On entry to DGEEV parameter number 5 had an illegal value" at every step)
            raise np.linalg.LinAlgError("no differential unknowns: the system has no eigenvalues to count")
        wr, wi, _, _, info = lapack.dgeev(A, compute_vl=0, compute_vr=0)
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


def reduced_operator(J, mass):
    """The matrix whose eigenvalues are the finite eigenvalues of ``J v = lambda M v``:
    the Schur complement for a diagonal ``mass``, ``(B_1 Z)^-1 J_1 Z`` for a constant
    mass matrix whose reduced mass is regular (see the module notes); ``None`` where the
    pencil needs a deeper reduction (a hidden constraint)."""
    mass = np.asarray(mass)
    J = np.asarray(J, dtype=float)
    if mass.ndim == 1:
        return schur_operator(J, mass)
    a, d = _row_split(mass)
    if d.size == 0:
        return None
    Jr, Br = _eliminate(J, mass, a, d)
    if Jr.shape[0] != Jr.shape[1]:
        return None
    lu, piv, info = lapack.dgetrf(Br)
    udiag = np.abs(np.diag(lu))
    if not (info == 0 and udiag.min() > 1e-11 * udiag.max()):
        return None
    A, info = lapack.dgetrs(lu, piv, Jr)
    return A if info == 0 else None


def full_count(J, mass, rel=1e-9):
    """``n_unstable`` of ``J v = lambda M v`` from every eigenvalue of its reduced
    operator (:func:`reduced_operator`, LAPACK's ``geev``), or ``None`` where there is
    none (a hidden constraint) or an eigenvalue lies within ``rel`` of the imaginary
    axis, relative to the largest modulus (at least 1): on a crossing either count is
    right. The oracle of the checks of the tracked counts (the tests, and
    ``benchmarks/random_counts.py``)."""
    A = reduced_operator(np.asarray(J), mass)
    if A is None:
        return None
    lam = np.linalg.eigvals(A)
    if np.min(np.abs(lam.real)) <= rel * max(1.0, float(np.abs(lam).max())):
        return None
    return int(np.count_nonzero(lam.real > 0))


class SpectrumTracker:
    """Certified counts of unstable eigenvalues from Gershgorin discs in an old eigenbasis.

    ``reset(A)`` diagonalises a reduced operator (:func:`reduced_operator`) once,
    ``A X = X Lambda``, and keeps ``X`` (unit columns) and ``X^-1``. At a later
    point of the branch, ``discs(A')`` forms ``G = X^-1 A' X``: similar to ``A'``, so
    by Gershgorin's theorem every eigenvalue of ``A'`` lies in a disc centred at
    ``G_ii`` of radius ``r_i = sum_{j != i} |G_ij| d_j / d_i`` for any positive
    scaling ``d`` (the similarity ``D^-1 G D``); and each connected component of the
    union of the discs holds as many eigenvalues as discs (the discs of
    ``diag(G) + t offdiag(G)``, ``0 <= t <= 1``, grow continuously from the
    centres). So where no disc meets the imaginary axis, every component lies in one
    half plane, and the number of eigenvalues with positive real part is *exactly*
    the number of centres with positive real part: that is the certificate.

    Where a disc touches the axis unscaled, the scaling is chosen by
    :func:`perron_scaling`: one linear solve that finds a ``d`` taking every disc off
    the axis wherever any diagonal scaling can (an old basis whose leading
    eigenvector has turned couples it strongly one way to the stiff modes and weakly
    the other: on the plate's straight branch the row of the leading disc sums to 40
    to 300 times its distance from the axis, yet the scaled discs separate, and no
    basis column needs renewing); then disc by disc (``d_i`` raised, which shrinks its
    own radius and grows the others' entries in column ``i``). Where one real
    eigenvalue alone is near the axis (its disc the only one on it, and isolated),
    its sign is that of ``det A`` times the parity of the other left centres
    (:func:`axis_disc`). Where none of that certifies, the point gets a full solve,
    which becomes the new basis; before that, a few columns are renewed by inverse
    iteration (:meth:`refresh`): first the one furthest from an eigenvector
    (:func:`stale_column`), then those whose discs meet the axis (:func:`touching`).
    Rounding: ``X^-1`` is computed (and updated column by column), so ``G`` is
    similar to ``A'`` only up to ``E = X^-1 X - I``, measured after every change of
    the basis; every disc is widened by ``margin``,
    ``(16 n eps + ||E||_F) ||X||_F ||X^-1||_F sqrt(n) ||A'||_F`` (the last factor
    bounds the row and column sums of ``A'``; a basis with ``||E||_F`` above ``1e-8``
    is dropped), times ``max(d) / min(d)`` in a scaling ``d``.

    Along a step (two points in one basis) the discs of the chord
    ``(1 - t) A_a + t A_b`` have centres on the segment between the ends' centres and
    radii at most the interpolated radii (same scaling), so a disc that avoids the
    axis at both ends with its centre on one side at both ends avoids it along the
    whole chord: no eigenvalue of the chord crosses there.
    """

    def __init__(self):
        self.X = self.Xi = None
        self.epoch = 0
        #: per column: index of its conjugate partner (itself for a real eigenvalue)
        self.partner = None
        self.kappa = math.inf
        #: ``||X^-1 X - I||_F`` of the current basis
        self.inv_err = math.inf

    def reset(self, A):
        """Diagonalise ``A``; its eigenvalues, largest real part first (the basis is
        kept only where it is well conditioned)."""
        wr, wi, _, vr, info = lapack.dgeev(A, compute_vl=0, compute_vr=1)
        if info != 0:
            raise RuntimeError(f"eigenvalues did not converge (dgeev info {info})")
        w = wr + 1j * wi
        o = np.argsort(-w.real, kind="stable")
        self.X = None
        self.epoch += 1
        n = w.size
        # LAPACK's real eigenvectors: a complex pair j, j+1 (positive imaginary part
        # first) is vr[:, j] +- i vr[:, j+1]
        partner = np.arange(n)
        p = np.flatnonzero(wi > 0)
        if p.size:
            if not (p[-1] + 1 < n and (wi[p + 1] < 0).all() and np.count_nonzero(wi) == 2 * p.size):
                return w[o]
            X = vr.astype(complex)
            X[:, p] += 1j * vr[:, p + 1]
            X[:, p + 1] = X[:, p].conj()
            partner[p], partner[p + 1] = p + 1, p
        else:
            X = vr
        inv = np.empty(n, dtype=int)
        inv[o] = np.arange(n)
        X, w, partner = X[:, o], w[o], inv[partner[o]]
        nrm = np.linalg.norm(X, axis=0)
        if not np.all(nrm > 0):
            return w
        X /= nrm
        getrf, getri = (lapack.zgetrf, lapack.zgetri) if np.iscomplexobj(X) else (lapack.dgetrf, lapack.dgetri)
        lu, piv, info = getrf(X)
        if info != 0:
            return w
        Xi, info = getri(lu, piv)
        if info != 0:
            return w
        kappa = math.sqrt(n) * float(np.linalg.norm(Xi))
        if not (math.isfinite(kappa) and kappa < 1e8):
            return w
        self.X, self.Xi, self.partner, self.kappa = X, Xi, partner, kappa
        if not self._check_inverse():
            self.X = None
        return w

    def _check_inverse(self):
        E = self.Xi @ self.X
        E[np.diag_indices(E.shape[0])] -= 1.0
        self.inv_err = float(np.linalg.norm(E))
        return self.inv_err <= 1e-8

    def refresh(self, A, idx):
        """Replace the basis columns ``idx`` (and their conjugate partners) by two
        steps of inverse iteration on ``A`` at their Rayleigh quotients: the
        eigenvectors of ``A`` that have moved away from the old ones. ``X^-1`` follows
        by Sherman-Morrison, one column at a time; the basis is a new one (``epoch``).
        Returns whether it succeeded (otherwise the basis is dropped)."""
        if self.X is None:
            return False
        n = A.shape[0]
        done = set()
        for i in idx:
            i = int(i)
            if i in done:
                continue
            j = int(self.partner[i])
            x = self.X[:, i]
            mu = complex(self.Xi[i] @ (A @ x))
            if mu.imag == 0 or j == i:
                mu = mu.real
                M = A - mu * np.eye(n)
                lu, piv, info = lapack.dgetrf(M)
                xr = x.real if np.iscomplexobj(x) else x
                sol = lambda b: lapack.dgetrs(lu, piv, b)[0]   # noqa: E731
            else:
                M = A - mu * np.eye(n)
                lu, piv, info = lapack.zgetrf(M)
                xr = x
                sol = lambda b: lapack.zgetrs(lu, piv, b)[0]   # noqa: E731
            if info < 0:
                self.X = None
                return False
            if info > 0:
                # mu is an eigenvalue to working precision: perturb the shift
                M[np.diag_indices(n)] -= 1e-10 * max(1.0, abs(mu))
                lu, piv, info = (lapack.dgetrf if np.isrealobj(M) else lapack.zgetrf)(M)
                if info != 0:
                    self.X = None
                    return False
            for _ in range(2):
                xr = sol(xr)
                nr = np.linalg.norm(xr)
                if not (nr > 0 and math.isfinite(nr)):
                    self.X = None
                    return False
                xr = xr / nr
            pairs = [(i, xr)] if j == i else [(i, xr), (j, xr.conj())]
            for col, xn in pairs:
                if np.iscomplexobj(xn) and not np.iscomplexobj(self.X):
                    self.X, self.Xi = self.X.astype(complex), self.Xi.astype(complex)
                u = xn - self.X[:, col]
                w = self.Xi @ u
                den = 1.0 + w[col]
                if not abs(den) > 1e-8:
                    self.X = None
                    return False
                self.Xi -= np.outer(w, self.Xi[col] / den)
                self.X[:, col] = xn
                done.add(col)
        if not np.all(np.isfinite(self.Xi)):
            self.X = None
            return False
        self.kappa = math.sqrt(n) * float(np.linalg.norm(self.Xi))
        if not self.kappa < 1e8 or not self._check_inverse():
            self.X = None
            return False
        self.epoch += 1
        return True

    def discs(self, A):
        """``(G, margin)`` of ``A`` in the current basis (``None`` without one)."""
        if self.X is None or A.shape != (self.X.shape[0],) * 2:
            return None
        G = self.Xi @ (A @ self.X)
        # one non-finite entry makes the sum non-finite (an overflowing sum of
        # finite entries only costs a full solve)
        if not cmath.isfinite(G.sum()):
            return None
        # ||A||_inf <= sqrt(n) ||A||_F: one dot product (a third of the row sums' cost)
        n = A.shape[0]
        norm = math.sqrt(n * abs(complex(np.vdot(A, A))))
        margin = (n * _EPS16 + self.inv_err) * self.kappa * norm
        return G, margin


class Discs:
    """Gershgorin discs of ``G`` that avoid the imaginary axis: centres ``c``, radii
    ``r`` for the scaling ``d`` (``None``: none) of the rows (``cols`` False) or of the
    columns (the discs of ``G^T``, which has the same eigenvalues)."""

    __slots__ = ("c", "r", "d", "cols", "F", "spread")

    def __init__(self, c, r, d, cols, F=None, spread=None):
        self.c, self.r, self.d, self.cols = c, r, d, cols
        #: the off-diagonal moduli of ``G`` (kept for another scaling of the same discs)
        self.F = F
        #: ``max(d) / min(d)`` (1 unscaled), which widens the rounding margin
        self.spread = _spread(d) if spread is None else spread

    @property
    def key(self):
        return (self.cols, None if self.d is None else self.d.tobytes())


def offdiag_abs(G):
    F = np.abs(G)
    F.flat[::G.shape[0] + 1] = 0.0
    return F


def perron_scaling(F, dist):
    """The row scaling ``d > 0`` that takes every Gershgorin disc off the axis where
    any diagonal scaling can, or ``None``: with ``W = diag(1 / dist) F`` (``F`` the
    off-diagonal moduli, ``dist`` each centre's distance from the axis, less the
    margin), scaled radii ``r_i = (F d)_i / d_i`` below ``dist_i`` mean ``W d < d``,
    which some ``d > 0`` satisfies iff the spectral radius of ``W`` is below one
    (Perron-Frobenius); then ``d = (I - W)^-1 1 = sum_k W**k 1 > 0`` does, with
    ``W d = d - 1``. One solve of order ``n`` (two where ``W / (1/2)`` has spectral
    radius one or more: the scaling with radii below half the distances is tried
    first, which the branch's next point can then share); the caller checks the
    radii of the ``d`` returned afresh (what certifies is that check, not this
    argument).
    ``F`` may be the elementwise maximum over several matrices (one scaling for all)."""
    if not (dist > 0).all():
        return None
    # first with room to spare, W / theta for theta = 1/2 (radii at most half the
    # distances: the next point of the branch can take the same scaling), then tight
    for theta in (0.5, 1.0):
        M = F / (-theta * dist[:, None])
        M.flat[::M.shape[0] + 1] += 1.0
        # (not overwrite_a: on a C-ordered M that costs a transposed copy, 1.8 times the solve)
        _, _, d, info = lapack.dgesv(M, np.ones(dist.size))
        if info == 0 and np.isfinite(d).all() and (d > 0).all():
            return d
    return None


def _spread(d):
    """``max(d) / min(d)`` of a scaling (1 unscaled)."""
    return 1.0 if d is None else float(d.max() / d.min())


def _off_axis(c, r, d, margin, spread=None):
    """Do the discs (centres ``c``, radii ``r`` in the scaling ``d``) avoid the axis
    once widened by the rounding margin? The margin bounds the row (and column) sums
    of the error of ``G``; in the scaling ``D`` that error is ``D^-1 dG D``, whose row
    sums are at most ``spread = max(d) / min(d)`` times as large."""
    if spread is None:
        spread = _spread(d)
    return bool((r + margin * spread < np.abs(c.real)).all())


def gershgorin(G, margin, like=None, F=None):
    """The :class:`Discs` of ``G`` (see :class:`SpectrumTracker`), or ``None`` where
    none separates every disc from the axis: with the scaling and orientation of
    ``like`` where given, otherwise unscaled rows, unscaled columns, then (on the
    orientation with fewer discs on the axis) a scaling raised disc by disc, each by
    the factor that takes it off the axis while keeping every other disc off it."""
    c = G.diagonal().copy()
    if F is None:
        F = offdiag_abs(G)
    if like is not None:
        r = _scaled_radii(F, like)
        if not _off_axis(c, r, like.d, margin, like.spread):
            return None
        return Discs(c, r, like.d, like.cols, F, like.spread)
    dist = np.abs(c.real)
    dist -= margin
    r = F.sum(axis=1)
    ok = r < dist
    if ok.all():
        return Discs(c, r, None, False, F)
    rc = F.sum(axis=0)
    okc = rc < dist
    if okc.all():
        return Discs(c, rc, None, True, F)
    d = perron_scaling(F, dist)
    if d is not None:
        r, s = (F @ d) / d, _spread(d)
        if _off_axis(c, r, d, margin, s):
            return Discs(c, r, d, False, F, s)
    tries = [(int(np.count_nonzero(~ok)), False, F, r), (int(np.count_nonzero(~okc)), True, F.T, rc)]
    nbad, cols, M, r = min(tries, key=lambda t: t[0])
    if nbad > 8:
        return None
    d = np.ones(c.size)
    for i in np.flatnonzero(r >= dist):
        if r[i] < dist[i]:
            continue
        if not dist[i] > 0:
            return None
        # raising d_i by k divides disc i's radius by k and adds M_ji d_i (k - 1) / d_j
        # to every other: k must exceed r_i / dist_i, and stay below 1 + the least
        # slack (dist_j - r_j) d_j / (M_ji d_i) of the discs that avoid the axis now
        k_lo = r[i] / dist[i]
        col = M[:, i] * d[i] / d
        col[i] = 0.0
        good = (r < dist) & (col > 0)
        k_hi = 1.0 + float(np.min((dist[good] - r[good]) / col[good])) if good.any() else math.inf
        if not k_lo * 1.01 < k_hi:
            return None
        k = min(2.0 * k_lo, 0.5 * (k_lo + k_hi)) if math.isfinite(k_hi) else 2.0 * k_lo
        r = r + col * (k - 1.0)
        r[i] = r[i] / k
        d[i] *= k
    # the radii from the final scaling, computed afresh (not accumulated)
    r, s = ((d @ F) if cols else (F @ d)) / d, _spread(d)
    return Discs(c, r, d, cols, F, s) if _off_axis(c, r, d, margin, s) else None


def joint_gershgorin(Ga, ma, Gb, mb, Fa=None, Fb=None):
    """:class:`Discs` of ``Ga`` and ``Gb`` (margins ``ma``, ``mb``) in one row scaling,
    each off the axis, or ``None``: the scaling of :func:`perron_scaling` for the
    elementwise maximum of ``diag(1 / dist) F`` over the two ends (a ``d`` with
    ``W_max d < d`` has ``W_a d < d`` and ``W_b d < d``); the radii of both ends are
    then computed afresh with it."""
    ca, cb = Ga.diagonal(), Gb.diagonal()
    da, db = np.abs(ca.real) - ma, np.abs(cb.real) - mb
    if not ((da > 0).all() and (db > 0).all()):
        return None
    Fa = offdiag_abs(Ga) if Fa is None else Fa
    Fb = offdiag_abs(Gb) if Fb is None else Fb
    d = perron_scaling(np.maximum(Fa / da[:, None], Fb / db[:, None]), np.ones(ca.size))
    if d is None:
        return None
    ra, rb, s = (Fa @ d) / d, (Fb @ d) / d, _spread(d)
    if not (_off_axis(ca, ra, d, ma, s) and _off_axis(cb, rb, d, mb, s)):
        return None
    return Discs(ca.copy(), ra, d, False, Fa, s), Discs(cb.copy(), rb, d, False, Fb, s)


def _scaled_radii(F, like):
    """The radii of the discs with the scaling and orientation of the :class:`Discs` ``like``."""
    if like.d is None:
        return F.sum(axis=0 if like.cols else 1)
    return ((like.d @ F) if like.cols else (F @ like.d)) / like.d


def axis_disc(G, margin, F=None, like=None):
    """The one Gershgorin disc of ``G`` that meets the imaginary axis, where every
    other disc avoids it and it is isolated from them: ``(i, Discs)`` with ``i`` its
    index, or ``None``. Tried in the scaling and orientation of ``like`` first (a
    :class:`Discs`, usually the last point's: its scaling kept the other discs off the
    axis there), then unscaled, rows and columns.

    Why that settles the count with ``sign det``: disc ``i``, widened to be symmetric
    about the real axis (centre ``Re G_ii``, radius ``r_i + |Im G_ii|``) and isolated,
    is a connected component of the union of the discs, so it holds exactly one
    eigenvalue ``mu`` (see :class:`SpectrumTracker`; any positive diagonal scaling
    gives discs that hold the spectrum, and the counting argument holds for each);
    the operator is real, so ``conj(mu)`` is an eigenvalue too, in the reflected
    disc, which is the same disc: ``mu`` is real. Every other component lies in one
    half plane and holds as many eigenvalues as discs, and a complex pair there has
    both members on one side; so ``det A = mu prod(others)`` has the sign of ``mu``
    times ``(-1)**m`` with ``m`` the number of the other centres in the left half
    plane (the complex pairs among them contribute ``|.|**2 > 0`` and an even number
    to ``m``). See :func:`det_sign_count`."""
    c = G.diagonal()
    if F is None:
        F = offdiag_abs(G)
    # (scaling, columns, its spread, radii)
    tries = []
    if like is not None and like.d is not None:
        tries.append((like.d, like.cols, like.spread, _scaled_radii(F, like)))
    tries += [(None, False, 1.0, F.sum(axis=1)), (None, True, 1.0, F.sum(axis=0))]
    for d, cols, s, r in tries:
        m = margin * s
        dist = np.abs(c.real) - m
        bad = np.flatnonzero(r >= dist)
        if bad.size != 1:
            continue
        i = int(bad[0])
        ri = r[i] + abs(c[i].imag) + m
        sep = np.abs(c - c[i].real) - r - m - ri
        sep[i] = math.inf
        if sep.min() > 0:
            return i, Discs(c.copy(), r, d, cols, F, s)
    return None


def det_sign_count(A, c, i):
    """``n_unstable`` of the real matrix ``A`` whose discs (centres ``c``) avoid the
    imaginary axis but disc ``i``, which holds one real eigenvalue
    (:func:`axis_disc`): the centres right of the axis, and disc ``i``'s eigenvalue
    where ``sign det A (-1)**m > 0`` (``m`` the other centres left of it). ``sign
    det A`` from its LU factorisation (partial pivoting), exact for a matrix within
    the backward error of ``A``, as the eigenvalues of a full solve are: neither says
    more where ``mu`` is within rounding of zero (a point located on a real
    crossing). ``None`` where the factorisation finds ``A`` singular."""
    lu, piv, info = lapack.dgetrf(A)
    if info != 0:
        return None
    d = lu.diagonal()
    neg = int(np.count_nonzero(d < 0)) + int(np.count_nonzero(piv != np.arange(piv.size)))
    right = c.real > 0
    right[i] = False
    left = c.real < 0
    left[i] = False
    mu_pos = (neg + int(np.count_nonzero(left))) % 2 == 0
    return int(np.count_nonzero(right)) + int(mu_pos)


def touching(G, margin, F=None):
    """Indices of the discs of ``G`` (rows and columns alike) that meet the axis."""
    c = np.abs(G.diagonal().real) - margin
    if F is None:
        F = offdiag_abs(G)
    return np.flatnonzero((F.sum(axis=1) >= c) & (F.sum(axis=0) >= c))


def stale_column(G, margin, F=None):
    """The basis column furthest from an eigenvector of the operator whose discs are
    ``G``: the largest column radius ``sum_j |G_ji|`` (``A x_i = X G[:, i]``, so that
    column is zero off the diagonal for an eigenvector) over its centre's distance from
    the axis, among the discs that meet the axis in columns (none: an empty array)."""
    if F is None:
        F = offdiag_abs(G)
    rc = F.sum(axis=0)
    dist = np.abs(G.diagonal().real)
    on = rc >= dist - margin
    if not on.any():
        return np.zeros(0, dtype=int)
    score = np.where(on, rc / np.maximum(dist, np.finfo(float).tiny), -1.0)
    return np.array([int(np.argmax(score))])


def tracked_eigenvalues(G, idx):
    """The eigenvalues of ``G`` in the discs ``idx``, to second order in its
    off-diagonal part: ``G_ii + sum_j G_ij G_ji / (G_ii - G_jj)``."""
    idx = np.asarray(idx, dtype=int)
    c = G.diagonal()
    ci = c[idx]
    den = ci[:, None] - c
    # the term j = i left out: its (finite) numerator over an infinite denominator
    den.flat[idx + c.size * np.arange(idx.size)] = np.inf
    num = G[idx] * G[:, idx].T
    num /= den
    return ci + num.sum(axis=1)


#: restarts of shift-invert Arnoldi before it gives up (``ArpackNoConvergence``, which
#: every caller turns into a count not made, or a dense solve where that is
#: affordable). Near a well separated shift it converges in a few; SciPy's default,
#: ``10 n``, let a cluster of hundreds of eigenvalues around the shift (a straight plate
#: at ``c = -200``, 10 512 unknowns) run for many minutes at one point
ARPACK_MAXITER = 300
#: the most eigenvalues a sparse count asks ARPACK for (:func:`sparse_eigenvalues`):
#: a long buckled plate has hundreds of unstable ones (random set 39: 273, at
#: ``N = 4864``; with 256 as the cap every one of its 28 points was left undecided, and
#: the trace took 50 s instead of 12), and the Arnoldi basis of ``2 k + 1`` vectors of
#: ``n`` is kept within ``ARNOLDI_BYTES``
K_MAX, ARNOLDI_BYTES = 1024, 2 << 30


def sparse_eigenvalues(J, mass, bound, bound_im=None, n_keep=6, sigma=None, k0=8, seed=0, k_max=K_MAX,
                       dense_max=3000):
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
        Eigenvalues asked for first (a guess: the count does not depend on it; a
        continuation passes its last count, see :meth:`Continuation.add_eigen`).
    k_max, dense_max : int
        Give up (``RuntimeError``) when the disk holds more than ``k_max`` eigenvalues
        (fewer where ``2 k_max + 1`` Arnoldi vectors of ``n`` would exceed
        ``ARNOLDI_BYTES``), and when the dense solve it would come to has more than
        ``dense_max`` unknowns (its memory grows as ``n**2``): a count that is not
        affordable is not made.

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
    k_max = max(1, min(int(k_max), (ARNOLDI_BYTES // (8 * n) - 1) // 2))
    k = min(max(int(k0), n_keep), k_max)
    while True:
        if k >= n_fin - 2:
            if n > dense_max:
                raise RuntimeError(f"the count needs every eigenvalue of n = {n} unknowns (dense above {dense_max})")
            return eigenvalues(J.toarray(), mass, n_keep)
        nu = spla.eigs(op, k=k, which="LM", v0=v0, return_eigenvectors=False, maxiter=ARPACK_MAXITER)
        lam = sigma + 1.0 / nu
        if np.abs(lam - sigma).max() > R:
            break
        if k >= k_max:
            raise RuntimeError(f"more than {k_max} eigenvalues lie within the bound {bound:.3g} of the spectrum")
        k = min(2 * k, k_max)
    return leading(lam[np.argsort(-lam.real)], n_keep)


def nearest_eigenvalues(J, mass, sigma, k=4, tol=1e-13):
    """The ``k`` eigenvalues of ``J v = lambda M v`` nearest ``sigma``: shift-invert
    Arnoldi on ``(J - sigma M)^-1 M`` with one sparse LU, in complex arithmetic only
    for a complex ``sigma``."""
    import scipy.sparse as sp
    from scipy.sparse import linalg as spla

    J = sp.csc_matrix(J)
    mass = np.asarray(mass, dtype=float)
    n = J.shape[0]
    dtype = complex if np.iscomplexobj(sigma) and complex(sigma).imag != 0 else float
    sigma = dtype(sigma)
    lu = spla.splu((J.astype(dtype) - sigma * sp.diags(mass)).tocsc())
    op = spla.LinearOperator((n, n), matvec=lambda v: lu.solve((mass * v).astype(dtype)), dtype=dtype)
    v0 = (np.random.default_rng(0).standard_normal(n) * (mass != 0)).astype(dtype)
    k = min(int(k), int(np.count_nonzero(mass)) - 2)
    nu = spla.eigs(op, k=k, which="LM", v0=v0, return_eigenvectors=False, tol=tol, maxiter=ARPACK_MAXITER,
                   ncv=min(max(20, 2 * k + 1), n - 1))
    return sigma + 1.0 / nu


def top_eigenvalues(J, mass, sigma, n_keep=6):
    """The ``n_keep`` eigenvalues nearest ``sigma`` (:func:`nearest_eigenvalues`),
    largest real part first and NaN-padded as :func:`leading`. With ``sigma`` just above
    the largest eigenvalue of a real spectrum (the last point's, on a branch) they are
    the leading ones; ARPACK converges fast near ``sigma``, slowly far from it (a loose
    bound). Informative values (a count does not rest on them): to 1e-8."""
    lam = nearest_eigenvalues(J, mass, float(sigma), n_keep, tol=1e-8)
    return leading(lam[np.argsort(-lam.real)], n_keep)[1]
