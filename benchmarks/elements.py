"""Cost of a point against the number of unknowns: one global polynomial against spectral elements.

The linear kernels of a continuation point are timed on the same operator,
``J = d2/dS2 + q(S)`` with ``q = 5 - 20 tanh(S / 10)`` (a well near ``S = 0``
holding one unstable (both bases count 1) and many stable bound states, as the plate's linearisation
has a few, then a continuum below ``-15``), Dirichlet ends, on ``[0, L]`` with
``L = n / 8`` (the same node density for both bases):

* global: one Chebyshev polynomial of degree ``n - 1``; dense LU (LAPACK getrf),
  a solve, the sign of det from the LU; eigenvalues by the dense Schur-complement
  solve (``core.stability.eigenvalues``);
* elements: Chebyshev degree ``p = 16`` on ``K = (n - 1) / 16`` equal elements;
  ``splu`` (SuperLU, COLAMD ordering), a solve, the sign of det from the factors
  (``core.newton.splu_logdet``); eigenvalues by shift-invert Arnoldi with the
  count certified (``core.stability.sparse_eigenvalues``, bound = max q = 1,
  real spectrum, bound = max q = 5).

"Without stability" is LU + solve + sign; "with stability" adds the eigenvalues.
The dense eigenvalue solve is skipped above 1281 unknowns and the dense LU above
4097 (minutes). One BLAS thread (``OPENBLAS_NUM_THREADS=1`` is set before NumPy
is imported unless already set).

Second part: the strongly bent buckling branch of issue 11 (``T0 = 0.25``,
``theta_e = 2 pi / 3``, from the second branch point of the straight plate towards
``S0 = 20``, ``|Phi(0)|`` up to 1.5) on spectral elements at ``tol = 1e-10``, with and
without stability. The elements are re-chosen (``element_breaks``) from the ``c`` and
the boundary-layer ``kappa`` of the last point whenever the continuation ends a
segment for resolution, and the point is interpolated onto the new elements. With
stability, the shift-invert count is compared with the dense count at a few points.

Run:  .venv/bin/python benchmarks/elements.py [--kernels-only | --buckling-only]
Writes build/bench/elements.json and elements.png.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

from elastobif.core.basis import Basis  # noqa: E402
from elastobif.core.elements import ElementBasis  # noqa: E402
from elastobif.core.newton import lu_logdet, splu_factor, splu_logdet  # noqa: E402
from elastobif.core.stability import eigenvalues, sparse_eigenvalues  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

P = 16
SIZES = [17, 33, 65, 129, 257, 513, 1025, 2049, 4097, 8193]
DENSE_EIG_MAX, DENSE_LU_MAX = 1281, 4097


def q(S):
    return 5.0 - 20.0 * np.tanh(S / 10.0)


def timed(f, budget=0.6, max_reps=50):
    """Median wall time of ``f()`` over repetitions within ``budget`` seconds (at least 3, one if slow)."""
    t0 = time.perf_counter()
    out = f()
    first = time.perf_counter() - t0
    if first > budget:
        return first, out
    times = [first]
    while len(times) < max_reps and sum(times) < budget:
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def global_case(n):
    L = n / 8.0
    b = Basis("chebyshev", n - 1, L)
    J = b.D2.copy()
    J[np.diag_indices(n)] += q(b.S)
    J[0] = 0.0
    J[0, 0] = 1.0
    J[-1] = 0.0
    J[-1, -1] = 1.0
    J = np.asfortranarray(J)
    mass = np.ones(n)
    mass[[0, -1]] = 0.0
    rhs = np.ones(n)

    def lu():
        LU, piv, _ = lapack.dgetrf(J)
        x, _ = lapack.dgetrs(LU, piv, rhs)
        return lu_logdet((LU, piv))[0]

    row = {"n": n, "L": L}
    if n <= DENSE_LU_MAX:
        row["lu_s"], row["det_sign"] = timed(lu)
    if n <= DENSE_EIG_MAX:
        row["eig_s"], (row["n_unstable"], _) = timed(lambda: eigenvalues(J, mass, 6))
    return row


def element_case(n):
    K = (n - 1) // P
    L = n / 8.0
    eb = ElementBasis("chebyshev", P, tuple(np.linspace(0.0, L, K + 1)))
    e0, eN = np.zeros(n), np.zeros(n)
    e0[0], eN[-1] = 1.0, 1.0
    J = (eb.operator(e0, eN) + sp.diags(eb.interior * q(eb.S))).tocsc()
    mass = eb.interior.astype(float)
    rhs = np.ones(n)

    def lu():
        f = splu_factor(J)
        f.solve(rhs)
        return splu_logdet(f)[0]

    row = {"n": n, "L": L, "K": K, "p": P, "nnz": int(J.nnz)}
    row["lu_s"], row["det_sign"] = timed(lu)
    row["eig_s"], (row["n_unstable"], _) = timed(lambda: sparse_eigenvalues(J, mass, bound=5.0, bound_im=0.0))
    return row


def buckling(eigen, tol=1e-10, S0_stop=20.0, n_check=4):
    """The buckling branch on elements, re-meshed along the way; returns a summary dict."""
    import math

    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.core.switching import branch_starts
    from elastobif.plate.model import c_coefficient, domain_length, torque_slope
    from elastobif.plate.problem import PlateElements, element_breaks, split_unresolved, transfer

    T0, th = 0.25, 2 * math.pi / 3
    p = np.array([T0, 0.0, th, 0.0])
    opts = ContinuationOptions(tol=tol, eigen=eigen, phi0_max=1.5, ds_max=0.2)

    def mesh(S0, phi0):
        c = c_coefficient(S0, th, 0.0, phi0, lib=math)
        kappa = max(0.0, -float(torque_slope(T0, th, 0.0, phi0)))
        c_min = 1.3 * min(c, 0.0) - 8.0
        L = max(domain_length(max(c_min, -199.0), 0.0, tol), -c_min + 14.0)
        return PlateElements("chebyshev", 16, element_breaks(c_min, 0.0, L, kappa=1.5 * kappa + 1.0), tol=tol)

    t_all = time.perf_counter()
    disc = mesh(3.5, 0.0)
    cn = Continuation(disc.system, p, 1, opts)
    n = disc.N + 1
    y0, t0 = np.zeros(n + 1), np.zeros(n + 1)
    t0[-1] = 1.0
    triv = cn.run(cn.initial_point(y0, t0), 0.0, 3.5, 3.5)
    bps = [triv.points[i] for i in triv.special if triv.points[i].kind == "BP"]
    bp = bps[1]
    t_triv = time.perf_counter() - t_all
    segments, points = [], []
    cn = Continuation(disc.system, p, 1, opts)
    res = cn.run(branch_starts(cn, bp)[0], 0.0, S0_stop, S0_stop, skip_first=True, ds=1e-3)
    while True:
        P = res.points
        segments.append({"K": disc.basis.K, "p": disc.basis.p, "N": disc.N, "L": disc.L, "points": len(P),
                         "S0_end": P[-1].lam, "phi0_end": float(P[-1].y[0]), "end": res.end_reason})
        points += [(q, disc) for q in P]
        print(f"  segment K = {disc.basis.K:4d} (n = {disc.N + 1:5d}, L = {disc.L:.1f}): {len(P):4d} points to "
              f"S0 = {P[-1].lam:.5f}, Phi(0) = {P[-1].y[0]:.6f}, end {res.end_reason}", flush=True)
        if not res.end_reason.startswith("resolution") or len(segments) >= 12:
            break
        last = P[-1]
        if "tail" in res.end_reason:
            # the elements are too long somewhere: halve those whose tail is large
            new = PlateElements("chebyshev", 16, split_unresolved(disc, last.y[:-1], tol), tol=tol)
        else:
            new = mesh(last.lam, abs(float(last.y[0])))
        y, t = transfer(disc, new, last.y), transfer(disc, new, last.t)
        disc = new
        cn = Continuation(disc.system, p, 1, opts)
        res = cn.run(cn.initial_point(y, t), 0.0, S0_stop, S0_stop)
    t_branch = time.perf_counter() - t_all - t_triv
    out = {"eigen": eigen, "tol": tol, "time_trivial_s": t_triv, "time_branch_s": t_branch,
           "points": len(points), "ms_per_point": 1e3 * t_branch / len(points),
           "max_abs_phi0": max(abs(float(q.y[0])) for q, _ in points), "segments": segments,
           "bp_S0": [q.lam for q in bps], "notes": res.notes}
    if eigen:
        from elastobif.core.stability import eigenvalues
        checks = []
        small = [i for i, (_, d) in enumerate(points) if d.N < 3200]   # dense checks: minutes above
        for i in np.unique(np.linspace(small[1], small[-1], n_check).astype(int)):
            q, d = points[i]
            pp = p.copy()
            pp[1] = q.lam
            _, Jx, _ = d.compiled.eval(q.y[:-1], pp)
            nd, _ = eigenvalues(Jx.toarray(), d.system.mass, 1)
            checks.append({"S0": q.lam, "phi0": float(q.y[0]), "n": d.N + 1, "sparse": q.n_unstable, "dense": nd})
        out["dense_checks"] = checks
    return out


def main():
    info = machine_info()
    only = sys.argv[1] if len(sys.argv) > 1 else ""
    glob, elem = [], []
    for n in SIZES if only != "--buckling-only" else []:
        g = global_case(n) if n <= DENSE_LU_MAX else {"n": n}
        e = element_case(n)
        glob.append(g)
        elem.append(e)
        print(f"n = {n:5d}  global: LU {g.get('lu_s', float('nan')) * 1e3:9.3f} ms  "
              f"eig {g.get('eig_s', float('nan')) * 1e3:10.3f} ms  unstable {g.get('n_unstable', '-')}   "
              f"elements (K = {e['K']}): LU {e['lu_s'] * 1e3:8.3f} ms  eig {e['eig_s'] * 1e3:9.3f} ms  "
              f"unstable {e['n_unstable']}", flush=True)
    buck = []
    for eigen in ((False, True) if only != "--kernels-only" else ()):
        print(f"buckling branch, eigen = {eigen}", flush=True)
        b = buckling(eigen)
        buck.append(b)
        print(f"  {b['points']} points in {b['time_branch_s']:.2f} s ({b['ms_per_point']:.1f} ms a point), "
              f"max |Phi(0)| = {b['max_abs_phi0']:.5f}; trivial branch {b['time_trivial_s']:.2f} s; "
              f"checks {b.get('dense_checks')}", flush=True)
    info["loadavg_at_end"] = list(os.getloadavg())
    info["blas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    out = {"machine": info, "p": P, "global": glob, "elements": elem, "buckling": buck,
           "note": "lu_s: factor + one solve + det sign; eig_s: eigenvalues with the unstable count; "
                   "with stability = lu_s + eig_s"}
    d = results_dir()
    (d / "elements.json").write_text(json.dumps(out, indent=1, default=str))
    if not elem:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    for rows, name, mk in ((glob, "global", "o"), (elem, f"elements p={P}", "s")):
        for key, ls, lab in (("lu_s", "-", "LU+solve+sign"), ("eig_s", "--", "eigenvalues")):
            pts = [(r["n"], r[key]) for r in rows if key in r]
            if pts:
                ax.loglog(*zip(*pts), ls, marker=mk, label=f"{name}: {lab}")
        pts = [(r["n"], r["lu_s"] + r["eig_s"]) for r in rows if "lu_s" in r and "eig_s" in r]
        ax.loglog(*zip(*pts), ":", marker=mk, label=f"{name}: with stability")
    nn = np.array([200, SIZES[-1]])
    ax.loglog(nn, elem[4]["lu_s"] * nn / elem[4]["n"], "k-", lw=0.6, label="linear")
    ax.set_xlabel("unknowns n")
    ax.set_ylabel("time per point [s]")
    ax.set_title(f"one BLAS thread, load {info['loadavg_at_start'][0]:.1f} -> {info['loadavg_at_end'][0]:.1f}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(d / "elements.png", dpi=120)
    print(f"wrote {d / 'elements.json'} and elements.png; load {info['loadavg_at_start']} -> {info['loadavg_at_end']}")


if __name__ == "__main__":
    main()
