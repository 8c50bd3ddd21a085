"""How the cost of a continuation point grows with the number of unknowns when the physics sets it.

The family: the straight plate in buckling (``dtheta = 0``, ``theta_e = 3 pi / 4``),
``S0 = c / (2 cos theta_e)`` for ``c`` from -5 to -400. ``(S + c) < 0`` over
``[0, -c]``: the solution space oscillates there (about ``(-c)**1.5 / (3 pi)``
wavelengths), so the unknowns the mesh needs grow like ``(-c)**1.5``. For each ``c``
a short branch in ``T0`` (0 -> 1, about 28 stored points, no refinement) is traced
on a fixed discretisation, with and without stability:

* elements: spectral elements of degree ``ELEMENT_P`` on ``element_breaks(c, c, L)``,
  ``L = 14 - c`` (what ``choose_discretisation`` gives beyond one polynomial), sparse
  LU (SuperLU), the stability count by shift-invert Arnoldi with the plate's bound
  (``core.stability.sparse_eigenvalues``);
* global: one Chebyshev polynomial of the degree ``choose_resolution`` gives with
  ``N_max = 1000`` (``trace``'s limit; the automatic choice goes onto elements above
  401 unknowns, c below about -60), dense LU, the dense (tracked) count.

Both paths run on the same ``c`` from -5 to -120, so they overlap in n between 273
and 961 and, at equal physics (equal ``c``), the crossover shows. Alongside, the kernels of one point at the straight state
(``T0 = 0.5``) are timed on their own: residual + bordered Jacobian, the LU of the
bordered matrix (``splu`` or LAPACK ``getrf``), and the stability count (shift-invert
Arnoldi including its ``splu``, or the dense Schur-complement eigenvalues).

The straight plate here is unstable many times over: its linearisation
``v'' - (S + c) v`` has about ``(2 / (3 pi)) (-c)**1.5`` positive eigenvalues (WKB;
the count measured is stored), all inside the disk the count must search, so
ARPACK must find a number of eigenvalues that grows like the unknowns
themselves. ``sparse_eigenvalues`` gives up above ``k_max = 256`` of them, which
is ``c`` below about -113: branches with stability are traced only down to
``c = -110`` (4385 unknowns); the kernel alone is tried at -150 to show the failure.
Two more stability kernels separate the method from the physics:

* ``sliced_count`` (an experiment here, not the library's count): the same
  certificate slice by slice over ``(0, bound]``, a bounded number of eigenvalues
  per Arnoldi run, checked against the library's count where that decides;
* the model operator of ``benchmarks/elements.py`` (``d2/dS2 + 5 - 20 tanh(S / 10)``,
  one unstable eigenvalue at every n) on the same elements: the count's cost where
  the number of unstable eigenvalues does not grow.

One BLAS thread (``OPENBLAS_NUM_THREADS=1`` before NumPy, and ``trace``'s own
``single_threaded``); every time is the median of repeats (fewer where one run takes
long), and the load average is recorded at the start and at the end.

Run:  .venv/bin/python benchmarks/scaling_elements.py  (``benchmarks/scaling.py`` runs it too
and joins its results into one chart). Writes build/bench/scaling_elements.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

from elastobif.core.continuation import Continuation, ContinuationOptions, DENSE_FALLBACK_N  # noqa: E402
from elastobif.core.driver import start_points  # noqa: E402
from elastobif.core.newton import splu_factor  # noqa: E402
from elastobif.core.stability import eigenvalues, sparse_eigenvalues  # noqa: E402
from elastobif.core.threads import single_threaded  # noqa: E402
from elastobif.plate.model import COORDS, choose_resolution  # noqa: E402
from elastobif.plate.problem import ELEMENT_P, discretisation, element_breaks, element_discretisation  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402
import elements as model_operator  # noqa: E402  (benchmarks/elements.py)

THETA_E = 3 * math.pi / 4
TOL = 1e-10
T_STOP = 1.0
C_ELEMENTS = [-5, -10, -15, -20, -30, -50, -70, -100, -110, -150, -200, -300, -400]
C_GLOBAL = [-5, -10, -15, -20, -30, -40, -50, -60, -70, -80, -100, -120]
#: the global degree is choose_resolution's up to this (trace's limit on N; the
#: automatic choice, choose_discretisation, goes onto elements above 401 unknowns)
N_MAX_GLOBAL = 1000
#: with stability, elements only while the count is decidable (<= k_max = 256 unstable
#: eigenvalues: c >= -113); the kernel alone is tried once at -150 to show the failure
C_EIGEN_MIN = -110
#: sparse_eigenvalues' default k_max
K_MAX = 256
#: the longest a curve's repeats may take (s): fewer repeats beyond
BUDGET = 40.0


def _plate_params(c, T0=0.0):
    S0 = c / (2.0 * math.cos(THETA_E))
    d = dict(T0=T0, S0=S0, theta_e=THETA_E, dtheta=0.0)
    names = COORDS["plate"]
    return np.array([d[nm] for nm in names]), names.index("T0")


def make_disc(c, kind):
    L = 14.0 - c
    if kind == "elements":
        return element_discretisation("chebyshev", ELEMENT_P, element_breaks(c, c, L), tol=TOL)
    N, L = choose_resolution(c, c, TOL, "chebyshev", N_MAX_GLOBAL)
    return discretisation("chebyshev", N, L, tol=TOL)


@single_threaded
def branch_time(disc, c, eigen):
    """Seconds per stored point of one branch in ``T0`` from 0 to ``T_STOP``, the branch,
    and its continuation."""
    p, k = _plate_params(c)
    opts = ContinuationOptions(tol=TOL, ds_max=T_STOP / 25, eigen=eigen)
    cont = Continuation(disc.system, p, k, opts)
    cont.disc = disc
    cont.refine = False
    t0 = time.perf_counter()
    first = start_points(cont, np.zeros(disc.N + 1), 0.0, T_STOP, "", TOL)
    res = cont.run(first[0], 0.0, T_STOP, T_STOP)
    return (time.perf_counter() - t0) / len(res.points), res, cont


@single_threaded
def carried_kernel(cont, res):
    """Seconds of one carried count (``Continuation._carry``: the near-zero spectrum of
    the new point, paired with its predecessor's, and the leading eigenvalues near the
    last ones) in the middle of the branch, and whether it carried."""
    import copy
    carried = int(cont.carried)
    pts = res.points
    j = len(pts) // 2
    if j < 1:
        return None
    # the predecessor's near-zero eigenvectors are dropped once its step is done: its
    # spectrum again (in a run the step before computed it), outside the timing
    ref = copy.copy(pts[j - 1])
    ref.near = ref.near_vectors = None
    cont.add_near(ref)
    if ref.near is None:
        return None
    p = cont._params(pts[j].lam)
    _, Jx, _ = cont.system.compiled.eval(pts[j].y[:-1], p)
    b, bi = cont.system.stability_bound(pts[j].y[:-1], p)

    def once():
        q = copy.copy(pts[j])
        q.near = q.near_vectors = None
        return cont._carry(q, ref, Jx, b, bi)
    t, ok = _med(once, budget=2.0)
    return {"seconds": t, "carried": bool(ok), "points_carried": carried, "points": len(pts)}


def curve_point(disc, c, eigen):
    """Median seconds per stored point over repeats: a warm run first (discarded unless
    it alone took more than ``BUDGET / 4``), then up to 3 within ``BUDGET``."""
    t, res, cont = branch_time(disc, c, eigen)
    ts = [t] if t * len(res.points) > BUDGET / 4 else []
    while len(ts) < 3 and sum(ts) * len(res.points) < BUDGET / 2:
        t, res, cont = branch_time(disc, c, eigen)
        ts.append(t)
    nu = [q.n_unstable for q in res.points]
    out = {"per_point_s": statistics.median(ts), "repeats": len(ts), "points": len(res.points),
           "end_reason": res.end_reason, "n_unstable": sorted(set(nu)),
           "decided": bool(eigen) and all(v >= 0 for v in nu)}
    if eigen and disc.system.compiled is not None and getattr(disc.system.compiled, "sparse", False):
        out["carried_kernel"] = carried_kernel(cont, res)
    return out


def _carried_text(e):
    ck = e.get("carried_kernel")
    if not ck:
        return "-"
    return f"{ck['points_carried']}/{ck['points']} points, one {1e3 * ck['seconds']:.2f} ms"


def wkb_unstable(c):
    """About how many positive eigenvalues ``v'' - (S + c) v`` has on the straight plate."""
    return 2.0 / (3.0 * math.pi) * max(-c, 0.0) ** 1.5


def _med(f, budget=1.0, max_reps=30):
    """Median wall time of ``f()`` over repeats within ``budget`` seconds (at least 3 unless
    one call takes longer than the budget), and the last result."""
    t0 = time.perf_counter()
    out = f()
    ts = [time.perf_counter() - t0]
    while len(ts) < max_reps and (sum(ts) < budget or len(ts) < 3) and ts[0] < budget:
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


@single_threaded
def kernels(disc, c, kind):
    """Kernels of one point at the straight state, ``T0 = 0.5``."""
    p, k = _plate_params(c, T0=0.5)
    cb, n = disc.system.compiled, disc.N + 1
    x = np.zeros(n)
    F = np.zeros(n + 1)
    row = np.append(np.asarray(disc.system.weights, float), 1.0)
    mass = disc.system.mass
    out = {"n_unstable_wkb": wkb_unstable(c)}
    if kind == "elements":
        out["residual+Jacobian"], _ = _med(lambda: cb.bordered_sparse(x, p, k, F, row))
        B = cb.bordered_sparse(x, p, k, F, row).copy()
        out["LU"], _ = _med(lambda: splu_factor(B))
        _, Jx, _ = cb.eval(x, p)
        Jx = Jx.copy()
        b, bi = disc.system.stability_bound(x, p)
        out["bound"] = b
        if wkb_unstable(c) > 2 * K_MAX:
            out["stability_failed"] = "not run: the count would need more than k_max eigenvalues"
        else:
            try:
                out["stability"], r = _med(lambda: sparse_eigenvalues(Jx, mass, b, bi, 6,
                                                                      dense_max=DENSE_FALLBACK_N), budget=3.0)
                out["n_unstable"] = int(r[0])
            except RuntimeError as exc:      # more than k_max eigenvalues in the disk: no count
                out["stability_failed"] = str(exc)
        if wkb_unstable(c) >= 10:
            try:
                out["stability_sliced"], (out["n_unstable_sliced"], out["slices"]) = _med(
                    lambda: sliced_count(Jx, mass, b), budget=3.0)
            except Exception as exc:     # an experiment: report, do not stop the benchmark
                out["stability_sliced_failed"] = repr(exc)
    else:
        Bd = np.zeros((n + 1, n + 1), order="F")
        Bd[n] = row
        out["residual+Jacobian"], _ = _med(lambda: cb.eval_bordered(x, p, k, F, Bd))
        out["LU"], _ = _med(lambda: lapack.dgetrf(Bd))
        _, Jx, _ = cb.eval(x, p)
        Jx = Jx.copy()
        out["stability"], r = _med(lambda: eigenvalues(Jx, mass), budget=3.0)
        out["n_unstable"] = int(r[0])
    return out


def sliced_count(J, mass, bound, k_slice=32, seed=0):
    """An experiment (not the library's count): the unstable eigenvalues of ``J v = lambda M v``
    with a real unstable spectrum in ``(0, bound]``, found slice by slice.

    ``(0, bound]`` is cut into intervals ``(a, a + w]``; on each, shift-invert Arnoldi at
    its midpoint ``sigma`` with ``k`` doubled (as in ``sparse_eigenvalues``) until the
    farthest eigenvalue returned lies beyond ``R = 0.55 w`` (the interval's half-width
    and a margin): then every eigenvalue of the interval is among those returned, and
    those with ``a < Re lambda <= a + w`` are counted. The intervals are disjoint, so
    nothing is counted twice; an eigenvalue within ``1e-8 bound`` of an interval's end
    moves the end. ``w`` adapts so that a slice holds about ``k_slice`` eigenvalues.
    Cost: a ``splu`` and an Arnoldi of ~``2 k_slice`` vectors per slice, slices
    ``~ n_unstable / k_slice``: ``O(n n_unstable k_slice)`` instead of
    ``O(n n_unstable**2)`` for one disk holding them all.

    Returns ``(n_unstable, slices)``.
    """
    import scipy.sparse as sp
    from scipy.sparse import linalg as spla

    J = sp.csc_matrix(J)
    n = J.shape[0]
    M = sp.diags(mass).tocsc()
    v0 = np.random.default_rng(seed).standard_normal(n) * (mass != 0)
    a, w, count, slices = 0.0, bound / 8.0, 0, 0
    while a < bound:
        hi = min(a + w, bound)
        sigma, R = 0.5 * (a + hi), 0.55 * (hi - a)
        lu = spla.splu((J - sigma * M).tocsc())
        op = spla.LinearOperator((n, n), matvec=lambda v, lu=lu: lu.solve(mass * v), dtype=float)
        k, dense = k_slice, False
        while True:
            if k >= n - 2:
                raise RuntimeError("a slice needs every eigenvalue")
            nu = spla.eigs(op, k=k, which="LM", v0=v0, return_eigenvectors=False)
            lam = sigma + 1.0 / nu
            if np.abs(lam - sigma).max() > R:
                break
            if k >= 2 * k_slice:
                dense = True
                break
            k *= 2
        if dense:                            # too many in this slice: halve it, try again
            w *= 0.5
            continue
        near = np.abs(lam.real - hi) < 1e-8 * bound
        if hi < bound and near.any():
            w *= 0.97
            continue
        inside = (lam.real > a) & (lam.real <= hi) & (np.abs(lam - sigma) <= R)
        found = int(np.count_nonzero(inside))
        count += found
        slices += 1
        a = hi
        w = min(2.0 * w, max(0.5 * w, w * 0.6 * k_slice / max(found, 1)))
    return count, slices


def run(log_lines=print):
    logging.getLogger("elastobif").setLevel(logging.ERROR)
    rows = []
    for kind, cs in (("global", C_GLOBAL), ("elements", C_ELEMENTS)):
        for c in cs:
            disc = make_disc(c, kind)
            row = {"path": kind, "c": c, "S0": c / (2.0 * math.cos(THETA_E)), "n": disc.N + 1, "L": disc.L,
                   "elements": (len(disc.basis.breaks) - 1) if kind == "elements" else 0}
            row["no_eigen"] = curve_point(disc, c, False)
            if kind == "global" or c >= C_EIGEN_MIN:
                row["eigen"] = curve_point(disc, c, True)
            row["kernels_s"] = kernels(disc, c, kind)
            rows.append(row)
            kk = row["kernels_s"]
            e = row.get("eigen", {})
            log_lines(f"{kind:8s} c = {c:5d}: n = {row['n']:6d}, {row['no_eigen']['points']:3d} pts, per point "
                      f"{1e3 * row['no_eigen']['per_point_s']:8.2f} ms (no eigen), "
                      f"{1e3 * e.get('per_point_s', math.nan):9.2f} ms (eigen, unstable {e.get('n_unstable')}, "
                      f"carried {_carried_text(e)}); "
                      f"r+J {1e3 * kk['residual+Jacobian']:7.3f} ms, LU {1e3 * kk['LU']:7.3f} ms, "
                      f"stab {1e3 * kk.get('stability', math.nan):9.2f} ms, sliced "
                      f"{1e3 * kk.get('stability_sliced', math.nan):9.2f} ms ({kk.get('n_unstable_sliced')} in "
                      f"{kk.get('slices')} slices)")
    return rows


#: sizes of the model operator's stability kernel (benchmarks/elements.py)
MODEL_SIZES = [257, 513, 1025, 2049, 4097, 8193]


@single_threaded
def model_rows(log_lines=print):
    """The stability kernel where the unstable count stays 1 as n grows: ``J = d2/dS2 + q(S)``,
    ``q = 5 - 20 tanh(S / 10)``, on ``[0, n / 8]``, elements of degree 16
    (``benchmarks/elements.py``' ``element_case``: LU + solve + sign, and the count)."""
    out = []
    for n in MODEL_SIZES:
        r = model_operator.element_case(n)
        out.append(r)
        log_lines(f"model operator n = {n:5d}: LU {1e3 * r['lu_s']:8.3f} ms, stability {1e3 * r['eig_s']:8.3f} ms "
                  f"(unstable {r['n_unstable']})")
    return out


def main():
    m = machine_info()
    rows = run(lambda s: print(s, flush=True))
    model = model_rows(lambda s: print(s, flush=True))
    m["loadavg_at_end"] = list(os.getloadavg())
    out = {"machine": m, "theta_e": THETA_E, "tol": TOL, "T_stop": T_STOP, "element_p": ELEMENT_P,
           "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "rows": rows, "model_operator": model}
    (results_dir() / "scaling_elements.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
