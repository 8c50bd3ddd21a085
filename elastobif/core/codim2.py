"""Following a branch point of a trivial branch in a second parameter.

On a trivial branch ``x = x*`` (for the plate: the straight plate, ``Phi = 0``
for every parameter) a branch point is where ``Jx(x*, p)`` is singular. With the
null vector ``v`` and the first parameter ``lam1`` as unknowns,

    Jx(x*, p(lam1, lam2)) v = 0,      l . v = 1,

is a regular system of ``n + 1`` equations in ``n + 1`` unknowns at a simple
branch point, and its solutions form a curve in the second parameter ``lam2``:
the onset curve. It is continued by the same Keller method as any branch
(:class:`~elastobif.core.continuation.Continuation`), with ``(v, lam1)`` as the
state and ``lam2`` as the continued parameter. The normalisation ``l = W v0``
keeps ``v`` near the first null vector's scale.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .bvp import BVPSystem, CompiledBVP


def trivial_branch_point_system(x, p, r, x_star, k1, weights, v0, param_names=(), name="bp2", linear=None):
    """The augmented system of a branch point on the trivial branch ``x = x_star``.

    Parameters
    ----------
    x, p, r : casadi.SX
        State, parameters and residual of the original problem.
    x_star : ndarray, shape (n,)
        The trivial solution (valid for every parameter).
    k1 : int
        Index of the parameter that becomes an unknown.
    weights : ndarray, shape (n,)
        Inner-product weights of the state.
    v0 : ndarray, shape (n,)
        A null vector at the start, normalised so that ``sum(weights v0**2) = 1``.
    param_names : tuple of str
        Names of the entries of ``p``.
    linear : ndarray, shape (n, n), optional
        Constant part ``A`` of the residual ``A @ x + r`` (see
        :class:`~elastobif.core.bvp.CompiledBVP`); it stays a constant block of
        the augmented system, ``[[A, 0], [l, 0]]``.

    Returns
    -------
    BVPSystem
        State ``(v, lam1)``; the monitored component is ``lam1`` (so that the
        continuation can keep it inside its physical range).
    """
    n = x.numel()
    v = ca.SX.sym("v", n)
    lam1 = ca.SX.sym("lam1")
    J = ca.jacobian(r, x)
    p_used = ca.vertcat(*[lam1 if i == k1 else p[i] for i in range(p.numel())])
    J = ca.substitute(J, ca.vertcat(x, p), ca.vertcat(ca.DM(x_star), p_used))
    ell = np.asarray(weights, dtype=float) * np.asarray(v0, dtype=float)
    z = ca.vertcat(v, lam1)
    if linear is None:
        g = ca.vertcat(ca.mtimes(J, v), ca.dot(ca.DM(ell), v) - 1.0)
        compiled = CompiledBVP(z, p, g, name=name)
    else:
        # the augmented residual [A v + J_g v; l.v - 1]: [[A, 0], [l, 0]] is constant
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = linear
        A[n, :n] = ell
        g = ca.vertcat(ca.mtimes(J, v), -1.0)
        compiled = CompiledBVP(z, p, g, name=name, linear=A)
    w = np.append(np.asarray(weights, dtype=float), 1.0)
    return BVPSystem(compiled, w, np.zeros(n + 1), tuple(param_names), check=None, monitor=n)
