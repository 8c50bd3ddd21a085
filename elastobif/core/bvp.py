"""A BVP as CasADi expressions -> one compiled Function with the exact Jacobian.

The symbolic work happens once, in :class:`CompiledBVP`; afterwards every call
writes straight into preallocated NumPy arrays through CasADi's function buffer,
so the hot path has no DM-to-NumPy conversion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import casadi as ca
import numpy as np


class CompiledBVP:
    """Residual ``r(x, p)``, ``dr/dx`` and ``dr/dp`` of a discretised BVP.

    Parameters
    ----------
    x : casadi.SX, shape (n, 1)
        State symbols.
    p : casadi.SX, shape (m, 1)
        Parameter symbols.
    r : casadi.SX, shape (n, 1)
        Residual expression.
    name : str

    Notes
    -----
    The outputs of :meth:`eval` are views of internal buffers, overwritten by
    the next call: copy what must be kept.
    """

    def __init__(self, x, p, r, name="bvp"):
        n, m = x.numel(), p.numel()
        if r.numel() != n:
            raise ValueError(f"residual has {r.numel()} rows for {n} unknowns")
        Jx = ca.densify(ca.jacobian(r, x))
        Jp = ca.densify(ca.jacobian(r, p))
        self.function = ca.Function(name, [x, p], [r, Jx, Jp], ["x", "p"], ["r", "Jx", "Jp"])
        if self.function.has_free():
            raise ValueError(f"{name}: free symbols in the residual")
        self.residual_function = ca.Function(name + "_r", [x, p], [r], ["x", "p"], ["r"])
        self.n, self.m = n, m
        self._x = np.zeros(n)
        self._p = np.zeros(m)
        self._r = np.zeros(n)
        self._Jx = np.zeros((n, n), order="F")
        self._Jp = np.zeros((n, m), order="F")
        self._buf, self._trigger = self.function.buffer()
        self._buf.set_arg(0, memoryview(self._x))
        self._buf.set_arg(1, memoryview(self._p))
        self._buf.set_res(0, memoryview(self._r))
        # CasADi stores column-major; a Fortran-ordered array's ravel(order='K') is that layout
        self._buf.set_res(1, memoryview(self._Jx.reshape(-1, order="F")))
        self._buf.set_res(2, memoryview(self._Jp.reshape(-1, order="F")))
        self._rbuf, self._rtrigger = self.residual_function.buffer()
        self._rx = np.zeros(n)
        self._rp = np.zeros(m)
        self._rr = np.zeros(n)
        self._rbuf.set_arg(0, memoryview(self._rx))
        self._rbuf.set_arg(1, memoryview(self._rp))
        self._rbuf.set_res(0, memoryview(self._rr))

    def eval(self, x, p):
        """Return ``(r, Jx, Jp)`` at ``(x, p)`` (views of internal buffers)."""
        self._x[:] = x
        self._p[:] = p
        self._trigger()
        return self._r, self._Jx, self._Jp

    def residual(self, x, p):
        """Residual only, as a new array."""
        self._rx[:] = x
        self._rp[:] = p
        self._rtrigger()
        return self._rr.copy()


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
    """

    compiled: CompiledBVP
    weights: np.ndarray
    mass: np.ndarray
    param_names: tuple
    check: Optional[Callable] = None
    monitor: Optional[int] = 0
    resolved: Optional[Callable] = None

    @property
    def n(self):
        return self.compiled.n
