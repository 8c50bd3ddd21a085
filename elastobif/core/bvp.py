"""A BVP as CasADi expressions -> one compiled Function with the exact Jacobian.

The symbolic work happens once, in :class:`CompiledBVP`; afterwards every call
writes straight into preallocated NumPy arrays through CasADi's function buffer,
so the hot path has no DM-to-NumPy conversion.

A collocated BVP is mostly linear: the differentiation matrices act on the
nodal values, the same for every parameter. Such a residual is given as
``A @ x + g(x, p)`` with ``A`` a constant matrix; only ``g`` is a CasADi graph,
and its Jacobian is sparse (for the plate: a diagonal, a column and the
boundary rows). ``Jx = A + dg/dx`` is assembled in NumPy, exact as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import casadi as ca
import numpy as np
import scipy.sparse as sps

from .basis import EXTENDED


class CompiledBVP:
    """Residual ``r(x, p)``, ``dr/dx`` and ``dr/dp`` of a discretised BVP.

    Parameters
    ----------
    x : casadi.SX, shape (n, 1)
        State symbols.
    p : casadi.SX, shape (m, 1)
        Parameter symbols.
    r : casadi.SX, shape (n, 1)
        Residual expression; with ``linear``, only its part beyond ``linear @ x``.
    name : str
    linear : ndarray, shape (n, n), optional
        Constant matrix ``A`` of the residual ``A @ x + r(x, p)``.
    left : ndarray, shape (n, n_r), optional
        Constant matrix ``L`` of the residual ``A @ x + L @ r(x, p)``, with ``r`` of any
        length ``n_r``: a pointwise ``r`` (sparse Jacobian) seen through a dense
        interpolation, such as rectangular collocation's. ``L @ dr/dx`` is formed in
        NumPy from the sparse nonzeros, instead of CasADi differentiating a dense graph.
        A ``scipy.sparse`` ``linear`` (spectral elements) makes the problem sparse
        (:attr:`sparse`): :meth:`eval` then returns ``Jx`` as a CSC matrix, and
        :meth:`bordered_sparse` replaces :meth:`eval_bordered` (``left`` is not
        supported with it). A sparse ``linear`` of dtype ``numpy.longdouble`` is used in
        that precision for the residual, and rounded to double for the Jacobian
        (see :meth:`_sparse_residual`).

    Notes
    -----
    The outputs of :meth:`eval` are views of internal buffers, overwritten by
    the next call: copy what must be kept.
    """

    def __init__(self, x, p, r, name="bvp", linear=None, left=None):
        n, m = x.numel(), p.numel()
        self.sparse = linear is not None and sps.issparse(linear)
        self._exact = None
        if self.sparse:
            if left is not None:
                raise ValueError("a sparse linear part does not go with left")
            if linear.dtype == np.longdouble and EXTENDED:
                # the residual's linear part in extended precision; the Jacobian its rounding
                # (where longdouble is double, as on Windows, it is a double matrix like any)
                self._exact = sps.csr_matrix(linear)
            sparse_linear, linear = sps.csc_matrix(linear, dtype=float), None
            if sparse_linear.shape != (n, n):
                raise ValueError(f"linear part has shape {sparse_linear.shape}, expected ({n}, {n})")
        if left is not None:
            left = np.array(left, dtype=float, order="F")
            if left.shape != (n, r.numel()):
                raise ValueError(f"left has shape {left.shape}, expected ({n}, {r.numel()})")
        elif r.numel() != n:
            raise ValueError(f"residual has {r.numel()} rows for {n} unknowns")
        self.left = left
        if linear is not None:
            linear = np.array(linear, dtype=float, order="F")
            if linear.shape != (n, n):
                raise ValueError(f"linear part has shape {linear.shape}, expected ({n}, {n})")
        self.linear = linear
        # the output buffer is dense: a residual with structural zeros (a row that
        # lives wholly in the linear part) must be densified, or CasADi writes its
        # nonzeros contiguously, into the wrong rows
        r = ca.densify(r)
        Jx = ca.jacobian(r, x)
        sp = Jx.sparsity()
        # nonzeros of dr/dx in CasADi's (column-major) order, and where they go
        # in a Fortran-ordered n x n array
        cols = np.repeat(np.arange(n), np.diff(np.asarray(sp.colind())))
        rows = np.asarray(sp.row(), dtype=np.intp)
        if left is None:
            self._jx_flat = rows + n * cols
            # the same nonzeros in the n x n block of an (n + 1) x (n + 1) bordered matrix
            self._bordered_flat = rows + (n + 1) * cols
        else:
            self._g_rows, self._g_cols = rows, cols
            self._setup_left(left, rows, cols, n)
        Jp = ca.densify(ca.jacobian(r, p))
        self.function = ca.Function(name, [x, p], [r, Jx.nz[:], Jp], ["x", "p"], ["r", "Jx_nz", "Jp"])
        if self.function.has_free():
            raise ValueError(f"{name}: free symbols in the residual")
        self.residual_function = ca.Function(name + "_r", [x, p], [r], ["x", "p"], ["r"])
        self.n, self.m = n, m
        ng = r.numel()
        self._x = np.zeros(n)
        self._p = np.zeros(m)
        self._g = np.zeros(ng)
        self._nz = np.zeros(rows.size)
        self._r = np.zeros(n)
        # the dense Jacobian's buffer: not for a sparse problem, whose n may be tens of
        # thousands (random set 6's refined mesh: n = 77217, 44 GiB)
        self._Jx = None if self.sparse else np.zeros((n, n), order="F")
        self._Jx_flat = None if self.sparse else self._Jx.reshape(-1, order="F")   # a view: CasADi's layout
        self._Jp = np.zeros((n, m), order="F")
        # dg/dp: the residual's own when there is no left factor
        self._Jpg = self._Jp if left is None else np.zeros((ng, m), order="F")
        self._buf, self._trigger = self.function.buffer()
        self._buf.set_arg(0, memoryview(self._x))
        self._buf.set_arg(1, memoryview(self._p))
        self._buf.set_res(0, memoryview(self._g))
        self._buf.set_res(1, memoryview(self._nz))
        self._buf.set_res(2, memoryview(self._Jpg.reshape(-1, order="F")))
        self._rbuf, self._rtrigger = self.residual_function.buffer()
        self._rx = np.zeros(n)
        self._rp = np.zeros(m)
        self._rr = np.zeros(ng)
        self._rbuf.set_arg(0, memoryview(self._rx))
        self._rbuf.set_arg(1, memoryview(self._rp))
        self._rbuf.set_res(0, memoryview(self._rr))
        if self.sparse:
            self._setup_sparse(sparse_linear, rows, cols, n)

    def _setup_sparse(self, A, rows, cols, n):
        """The union pattern of ``A`` and ``dg/dx`` (CSC, sorted), where the entries of
        ``A`` and CasADi's nonzeros go in its data, and the same in the bordered
        ``(n + 1) x (n + 1)`` pattern: column ``j < n`` gets one more entry (row
        ``n``, the arclength row), column ``n`` is dense (``dr/dp_k`` and the corner)."""
        A = A.copy()
        A.sum_duplicates()
        A.sort_indices()
        G = sps.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
        pat = (abs(A) + G).tocsc()
        pat.sum_duplicates()
        pat.sort_indices()
        colj = np.repeat(np.arange(n), np.diff(pat.indptr))
        keys = colj.astype(np.int64) * n + pat.indices      # ascending in CSC order
        Aj = np.repeat(np.arange(n), np.diff(A.indptr))
        posA = np.searchsorted(keys, Aj.astype(np.int64) * n + A.indices)
        posG = np.searchsorted(keys, cols.astype(np.int64) * n + rows)
        base = np.zeros(pat.nnz)
        base[posA] = A.data
        self._sp_linear = A
        self._sp_indices, self._sp_indptr = pat.indices.copy(), pat.indptr.copy()
        self._sp_base, self._sp_posG = base, posG
        # bordered: column j holds pat's column j, then row n
        ip = pat.indptr
        b_indptr = np.concatenate((ip[:n + 1] + np.arange(n + 1), [ip[n] + n + n + 1]))
        b_ind = np.empty(b_indptr[-1], dtype=pat.indices.dtype)
        shift = np.repeat(np.arange(n), np.diff(ip))      # entry e of pat moves by its column index
        b_ind[np.arange(pat.nnz) + shift] = pat.indices
        self._b_last_row = ip[1:n + 1] + np.arange(n)     # row n of column j
        b_ind[self._b_last_row] = n
        self._b_col_n = np.arange(b_indptr[n], b_indptr[n + 1])
        b_ind[self._b_col_n] = np.arange(n + 1)
        self._b_shift = np.arange(pat.nnz) + shift          # where pat's data go
        self._b_indices, self._b_indptr = b_ind, b_indptr
        self._b_data = np.zeros(b_indptr[-1])

    def _sparse_residual(self, x, g, out):
        """``out = A @ x + g``; with an extended-precision ``A`` evaluated in that precision
        and rounded once (so that Newton, which factorises the rounding of ``A``, converges
        to the solution of the exact ``A`` within the extended precision's rounding: an
        iterative refinement with a residual of higher precision, as Wilkinson's)."""
        if self._exact is None:
            np.add(self._sp_linear @ x, g, out=out)
        else:
            out[:] = self._exact @ x.astype(np.longdouble) + g

    def _sparse_jx_data(self):
        data = self._sp_base.copy()
        data[self._sp_posG] += self._nz
        return data

    def bordered_sparse(self, x, p, k, F, row):
        """The bordered matrix of a continuation step as CSC (sparse problems only).

        Writes ``r`` into ``F[:n]`` and returns ``[[dr/dx, dr/dp_k], [row]]``,
        shape ``(n + 1, n + 1)``; ``F[n]`` is left to the caller. The matrix shares
        its data with the next call: factorise (or copy) it before.
        """
        n = self.n
        self._x[:] = x
        self._p[:] = p
        self._trigger()
        self._sparse_residual(self._x, self._g, F[:n])
        d = self._b_data
        d[self._b_shift] = self._sparse_jx_data()
        d[self._b_last_row] = row[:n]
        d[self._b_col_n[:n]] = self._Jp[:, k]
        d[self._b_col_n[n]] = row[n]
        return sps.csc_matrix((d, self._b_indices, self._b_indptr), shape=(n + 1, n + 1))

    def _setup_left(self, left, rows, cols, n):
        """Where the nonzeros of ``left @ dg/dx`` go: every nonzero ``k`` of ``dg/dx``
        (row ``rows[k]``, column ``cols[k]``) adds ``left[i, rows[k]] * nz[k]`` to entry
        ``(i, cols[k])`` for each row ``i`` where ``left[i, rows[k]]`` is nonzero."""
        Lk = left[:, rows]
        ii, kk = np.nonzero(Lk)
        self._left_coef = Lk[ii, kk]
        self._left_src = kk
        targets = {}
        for key, stride in (("jx", n), ("bordered", n + 1)):
            t = ii + stride * cols[kk]
            u, inv = np.unique(t, return_inverse=True)
            # two nonzeros onto one entry (a column shared by many rows of g, such as
            # a free parameter's): summed by bincount; otherwise a plain add
            targets[key] = (t, None, None) if u.size == t.size else (u, inv, u.size)
        self._jx_flat, self._bordered_flat = targets["jx"], targets["bordered"]

    def _assemble(self, x, p, r, Jx, J_mem, flat):
        """Evaluate at ``(x, p)``: ``r`` and ``Jx`` (views to fill), where ``J_mem``
        is the memory under ``Jx`` and ``flat`` the offsets there of CasADi's nonzeros."""
        self._x[:] = x
        self._p[:] = p
        self._trigger()
        A, L = self.linear, self.left
        if L is not None:
            np.dot(L, self._g, out=r)
            if A is not None:
                r += A @ self._x
                Jx[...] = A
            else:
                Jx.fill(0.0)
            vals = self._left_coef * self._nz[self._left_src]
            t, inv, size = flat
            if inv is None:
                J_mem[t] += vals
            else:
                J_mem[t] += np.bincount(inv, weights=vals, minlength=size)
            return
        if A is None:
            r[:] = self._g
            Jx.fill(0.0)
        else:
            np.dot(A, self._x, out=r)
            r += self._g
            Jx[...] = A
        # CasADi's nonzeros are unique: a plain fancy-index add is exact (no np.add.at)
        J_mem[flat] += self._nz

    def eval(self, x, p):
        """Return ``(r, Jx, Jp)`` at ``(x, p)`` (views of internal buffers; ``Jx`` a new
        CSC matrix for a sparse problem)."""
        if self.sparse:
            self._x[:] = x
            self._p[:] = p
            self._trigger()
            self._sparse_residual(self._x, self._g, self._r)
            Jx = sps.csc_matrix((self._sparse_jx_data(), self._sp_indices, self._sp_indptr),
                               shape=(self.n, self.n))
            return self._r, Jx, self._Jp
        self._assemble(x, p, self._r, self._Jx, self._Jx_flat, self._jx_flat)
        if self.left is not None:
            self._Jp[...] = self.left @ self._Jpg
        return self._r, self._Jx, self._Jp

    def eval_bordered(self, x, p, k, F, B):
        """Write ``r`` into ``F[:n]``, ``dr/dx`` into ``B[:n, :n]`` and ``dr/dp_k``
        into ``B[:n, n]``; ``B`` is Fortran-ordered, shape ``(n + 1, n + 1)``.

        The bordered matrix of a continuation step, assembled in place (no
        intermediate copies on the hot path). Row ``n`` is left to the caller.
        """
        if self.sparse:
            raise ValueError("a sparse problem has bordered_sparse, not eval_bordered")
        if not B.flags.f_contiguous:
            raise ValueError("B must be a Fortran-ordered (column-major) array")
        n = self.n
        self._assemble(x, p, F[:n], B[:n, :n], B.reshape(-1, order="F"), self._bordered_flat)
        if self.left is not None:
            np.dot(self.left, self._Jpg[:, k], out=B[:n, n])
        else:
            B[:n, n] = self._Jp[:, k]

    def residual(self, x, p):
        """Residual only, as a new array."""
        self._rx[:] = x
        self._rp[:] = p
        self._rtrigger()
        g = self._rr if self.left is None else self.left @ self._rr
        if self.sparse:
            out = np.empty(self.n)
            self._sparse_residual(self._rx, g, out)
            return out
        if self.linear is None:
            return g.copy()
        return self.linear @ self._rx + g


@dataclass
class BVPSystem:
    """What the continuation needs to know about a discretised problem.

    Attributes
    ----------
    compiled : CompiledBVP
    weights : ndarray, shape (n,)
        Quadrature weights: the state part of the arclength inner product is
        ``sum(weights * dx * dy)`` (an L2 norm, independent of the node count).
    mass : ndarray, shape (n,)
        Diagonal of ``M`` in ``J v = lambda M v``: 1 on differential rows, 0 on
        boundary (algebraic) rows.
    param_names : tuple of str
    check : callable(x) -> str or None
        Returns a message when ``x`` leaves the domain where the residual is defined.
    monitor : int or None
        Index of the state component reported as the branch's scalar measure
        (``phi0`` for the plate), which ends a branch at ``phi0_max``; ``None``
        for none.
    resolved : callable(x, p) -> str or None
        Returns a message when an accepted solution is no longer resolved by
        the discretisation (the continuation then ends the branch with reason
        ``"resolution: ..."`` so that the caller can re-discretise).
    certify : callable(x, p, Jx) -> str or None
        Returns a message when the discretisation cannot certify the count of
        unstable eigenvalues at ``x`` (an eigenfunction it does not resolve);
        the point is then flagged ``"stability"``, not ended.
    trivial : callable(p) -> bool
        True where ``x = 0`` solves the problem at ``p`` (a symmetric problem's
        trivial branch): a branch that runs into it ends there at a branch point.
    stability_bound : callable(x, p) -> (float, float), optional
        For a sparse system: bounds ``(b, b_im)`` with every eigenvalue of
        ``Jx v = lambda M v`` at ``Re lambda <= b`` and every unstable one at
        ``|Im lambda| <= b_im``; with them the stability count comes from
        shift-invert Arnoldi (:func:`~elastobif.core.stability.sparse_eigenvalues`).
        Without, a sparse system's eigenvalues are a dense solve.
    certify_crossings : bool
        Without eigenvalues, certify from the near-zero spectrum that no step
        hides two real crossings (see :mod:`elastobif.core.continuation`). Off for
        augmented systems (codimension two), whose Jacobian repeats the original
        spectrum: there only the sign of ``det`` is watched.
    odd : bool
        The residual is odd in ``x`` wherever ``trivial(p)`` holds, ``F(-x) = -F(x)``:
        ``-x`` is a solution with the same spectrum (``Jx(-x) = Jx(x)``). The
        driver then takes the second half of a pitchfork from the trivial branch as
        the mirror image of the first instead of computing it.
    """

    compiled: CompiledBVP
    weights: np.ndarray
    mass: np.ndarray
    param_names: tuple
    check: Optional[Callable] = None
    monitor: Optional[int] = 0
    resolved: Optional[Callable] = None
    certify: Optional[Callable] = None
    trivial: Optional[Callable] = None
    certify_crossings: bool = True
    stability_bound: Optional[Callable] = None
    odd: bool = False

    @property
    def n(self):
        return self.compiled.n

    @property
    def sparse(self):
        """A sparse discretisation (its Jacobians are ``scipy.sparse``)."""
        return bool(getattr(self.compiled, "sparse", False))
