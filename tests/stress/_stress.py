"""Helpers shared by the stress tests: re-checking stored points (the CLI runner is tests/_cli.py).

The re-check is independent of the continuation: each stored profile is put
back into the compiled residual of its own discretisation (basis, N, L, tol and
parameter coordinates of its branch) and must be below the branch's ``tol``.
"""

import numpy as np

from elastobif.plate.model import COORDS
from elastobif.plate.problem import discretisation, element_discretisation


def point_params(branch, i):
    """Parameter vector of point ``i`` of ``branch``, in the branch's coordinates."""
    q = dict(branch.fixed)
    q[branch.param] = branch.values[i]
    return np.array([q[name] for name in COORDS[branch.coords]], dtype=float)


def branch_discretisation(branch, far="robin"):
    if len(branch.breaks):
        p = branch.N // (len(branch.breaks) - 1)
        return element_discretisation(branch.basis, p, tuple(branch.breaks), far, branch.tol, branch.coords)
    return discretisation(branch.basis, branch.N, branch.L, far, branch.tol, branch.coords)


def residuals(branch, far="robin", floor=False):
    """Max-norm residual of every stored point of ``branch``, shape (n,).

    With ``floor``, each row's residual is first reduced by its rounding level
    ``8 eps sum_j |J_ij| |x_j|`` (the level below which core/newton.py documents
    that no iteration can push a row): only what exceeds it counts. That matters
    only for huge parameters (T0 = 1e6 makes the meniscus row ~1e6 large).
    """
    d = branch_discretisation(branch, far)
    np.testing.assert_allclose(d.basis.S, branch.S, rtol=0, atol=1e-12)
    out = []
    for i in range(len(branch)):
        x, p = np.asarray(branch.profiles[i], dtype=float), point_params(branch, i)
        r = d.compiled.residual(x, p)
        if floor:
            _, J, _ = d.compiled.eval(x, p)
            r = np.maximum(np.abs(r) - 8 * np.finfo(float).eps * (abs(J) @ np.abs(x)), 0.0)
        out.append(float(np.max(np.abs(r))))
    return np.array(out)


def assert_finite(diag, eigen=False):
    """No NaN or inf in the stored values, phi0 and profiles (and eigenvalues if computed)."""
    for bi, b in enumerate(diag.branches):
        f = b.freeze()
        for key in ("values", "phi0", "profiles"):
            assert np.all(np.isfinite(f[key])), f"branch {bi}: non-finite {key}"
        if eigen:
            # a point whose count was made has its eigenvalues; one whose count was not
            # made (n_unstable -1) has none (NaN), and says so (flag "stability", a note
            # in problems())
            decided = f["n_unstable"] >= 0
            assert np.all(np.isfinite(f["eigenvalues"][decided])), f"branch {bi}: non-finite eigenvalues"
            assert np.all(np.isnan(f["eigenvalues"][~decided])), f"branch {bi}: eigenvalues of an undecided count"
            undecided = ~decided & np.array(["stability" not in g for g in b.flags], dtype=bool)
            assert not np.any(undecided), f"branch {bi}: stability not computed and not flagged"
        np.testing.assert_array_equal(f["phi0"], f["profiles"][:, 0], err_msg=f"branch {bi}: phi0 is not Phi(S=0)")


def assert_points_solve(diag, far="robin", floor=False):
    """Every stored point of every branch re-solves below its branch's tol
    (see :func:`residuals` for ``floor``)."""
    n = 0
    for bi, b in enumerate(diag.branches):
        if not len(b):
            continue
        r = residuals(b, far, floor)
        bad = np.flatnonzero(~(r < b.tol))
        assert bad.size == 0, (f"branch {bi} ({b.param}, N = {b.N}, L = {b.L}): points {bad.tolist()} "
                               f"at {b.param} = {[b.values[i] for i in bad]} have |r| = {r[bad].tolist()} "
                               f">= tol = {b.tol}")
        n += len(b)
    return n


def crossing_count(values, roots):
    """Number of ``roots`` strictly below each value."""
    return np.searchsorted(np.sort(roots), np.asarray(values), side="left")


# --- the command line (running it: tests/_cli.py) ---------------------------------

def one_line(msg):
    return "\n" not in str(msg).strip() and "\r" not in str(msg)
