"""Cost of a point against the number of unknowns: one global polynomial against spectral elements.

The linear kernels of a continuation point are timed on the same operator,
``J = d2/dS2 + q(S)`` with ``q = 5 - 20 tanh(S / 10)`` (a well near ``S = 0``
holding two unstable and a dozen stable bound states, as the plate's linearisation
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

Run:  .venv/bin/python benchmarks/elements.py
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


def main():
    info = machine_info()
    glob, elem = [], []
    for n in SIZES:
        g = global_case(n) if n <= DENSE_LU_MAX else {"n": n}
        e = element_case(n)
        glob.append(g)
        elem.append(e)
        print(f"n = {n:5d}  global: LU {g.get('lu_s', float('nan')) * 1e3:9.3f} ms  "
              f"eig {g.get('eig_s', float('nan')) * 1e3:10.3f} ms  unstable {g.get('n_unstable', '-')}   "
              f"elements (K = {e['K']}): LU {e['lu_s'] * 1e3:8.3f} ms  eig {e['eig_s'] * 1e3:9.3f} ms  "
              f"unstable {e['n_unstable']}", flush=True)
    info["loadavg_at_end"] = list(os.getloadavg())
    info["blas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    out = {"machine": info, "p": P, "global": glob, "elements": elem,
           "note": "lu_s: factor + one solve + det sign; eig_s: eigenvalues with the unstable count; "
                   "with stability = lu_s + eig_s"}
    d = results_dir()
    (d / "elements.json").write_text(json.dumps(out, indent=1))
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
