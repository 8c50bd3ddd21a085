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


def trivial_branch_point_system(x, p, r, x_star, k1, weights, v0, param_names=(), name="bp2"):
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

    Returns
    -------
    BVPSystem
        State ``(v, lam1)``; the monitored component is ``lam1`` (so that the
        continuation can keep it inside its physical range).
    """
    n = x.numel()
    sym = ca.MX if isinstance(x, ca.MX) else ca.SX
    v = sym.sym("v", n)
    lam1 = sym.sym("lam1")
    J = ca.jacobian(r, x)
    p_used = ca.vertcat(*[lam1 if i == k1 else p[i] for i in range(p.numel())])
    J = ca.substitute(J, ca.vertcat(x, p), ca.vertcat(ca.DM(x_star), p_used))
    ell = ca.DM(np.asarray(weights) * np.asarray(v0))
    if sym is ca.MX:
        ell = ca.MX(ell)
    g = ca.vertcat(ca.mtimes(J, v), ca.dot(ell, v) - 1.0)
    z = ca.vertcat(v, lam1)
    compiled = CompiledBVP(z, p, g, name=name)
    w = np.append(np.asarray(weights, dtype=float), 1.0)
    return BVPSystem(compiled, w, np.zeros(n + 1), tuple(param_names), check=None, monitor=n)
