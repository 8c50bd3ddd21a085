"""Leaving a branch point onto the branches that emanate from it.

At a simple branch point the null space of ``[Jx, J_lam]`` is two-dimensional:
it holds the tangent ``t`` of the branch being followed and ``(v, 0)`` with
``v`` the null vector of ``Jx``. The other branch leaves in a direction of that
plane; we start along the part of ``(v, 0)`` orthogonal to ``t`` and let the
Keller corrector find the branch on the hyperplane a short step away.

This uses no second derivatives, on purpose: the plate's bending pitchfork is
a corner (``T0 - T0c ~ |Phi(0)|``, docs/model.md), where the algebraic bifurcation
equation of smooth pitchforks does not apply. The two directions ``+d`` and
``-d`` give the two halves of the pitchfork.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg  # noqa: F401  (sps.linalg.norm)

from .continuation import ContPoint
from .newton import lu_factor, lu_solve, splu_factor


def null_vector(cont, bp):
    """Unit (Euclidean) null vector of ``Jx`` at the branch point ``bp``, and its
    relative residual ``|Jx v| / |Jx|`` (Frobenius; small = a clean null vector).

    Inverse iteration on the LU of ``Jx``: at a located branch point ``Jx`` is
    singular to rounding, so one solve already lands on the null vector; three
    make sure. A dense SVD would cost ~10 N**3 instead of N**3 / 3 (0.1 s at N = 192).
    """
    _, Jx, _ = cont.system.compiled.eval(bp.y[:-1], cont._params(bp.lam))
    n = Jx.shape[0]
    v = np.cos(np.arange(n) + 0.5)          # fixed start: deterministic, not orthogonal to smooth modes
    if hasattr(Jx, "toarray"):
        # a sparse system (spectral elements): SuperLU, shifted by rounding if
        # the located point is singular to the last bit
        Jx = sps.csc_matrix(Jx)
        f = splu_factor(Jx)
        if f is None:
            scale = float(abs(Jx).max())
            f = splu_factor((Jx + np.finfo(float).eps * scale * sps.identity(n, format="csc")).tocsc())
        for _ in range(3):
            v = f.solve(v)
            v /= np.linalg.norm(v)
        return v, float(np.linalg.norm(Jx @ v) / sps.linalg.norm(Jx))
    Jx = np.array(Jx)
    LU, piv = lu_factor(np.asfortranarray(Jx))
    d = LU.diagonal().copy()
    tiny = np.finfo(float).eps * max(float(np.abs(d).max()), np.finfo(float).tiny)
    d[np.abs(d) < tiny] = tiny              # an exactly zero pivot: the iteration still works
    np.fill_diagonal(LU, d)
    for _ in range(3):
        v = lu_solve((LU, piv), v)
        v /= np.linalg.norm(v)
    return v, float(np.linalg.norm(Jx @ v) / np.linalg.norm(Jx))


def branch_starts(cont, bp):
    """Two start points at ``bp`` whose tangents lead onto the emanating branch.

    The first has a positive monitored component (``Phi(0) > 0`` for the plate);
    without a monitor, a positive largest state component.
    """
    v, _ = null_vector(cont, bp)
    d = np.concatenate((v, [0.0]))
    d = d - cont.dot(d, bp.t) * bp.t
    d /= math.sqrt(cont.dot(d, d))
    # orientation: the monitored component positive, or without a monitor the
    # largest component of the state (a deterministic choice either way)
    mon = cont.system.monitor
    lead = mon if mon is not None else int(np.argmax(np.abs(d[:-1])))
    if d[lead] < 0:
        d = -d
    out = []
    for sgn in (1.0, -1.0):
        out.append(ContPoint(bp.y.copy(), sgn * d, bp.det_sign, bp.logdet, bp.n_unstable,
                             None if bp.eigs is None else bp.eigs.copy(), "BP", 0))
    return out
