"""How the cost of a continuation point grows with N.

The whole default diagram (S0 = 10, theta_e = pi/4, T0 0 -> 6, both bent
branches) is traced with N fixed by hand (L = 5, refinement off) for N from 16
to 384, with and without eigenvalues, and the time per stored point is recorded
(median of a few warm runs). Alongside, the three kernels of a point are timed
on their own at the same N: the residual and bordered Jacobian (CasADi plus the
constant collocation block), the LU of the bordered matrix (n = N + 2) and the
eigenvalues of the Schur complement (n = N - 1).

What to expect: at small N a point costs a roughly constant Python overhead;
the LU grows like N**3 and the dense eigenvalue solve like 10 N**3, so with
eigenvalues the cost turns to N**3 early, without them only at large N; the
residual and Jacobian grow like N**2 (copying the dense collocation block).

Run:  .venv/bin/python benchmarks/scaling.py   (part of ``make bench``)
Writes build/bench/scaling.json and scaling.png (make bench-publish copies them to
benchmarks/results/).
"""

from __future__ import annotations

import json
import logging
import math
import statistics
import sys
import time
import timeit
from pathlib import Path

import numpy as np
from scipy.linalg import lapack

import elastobif as eb
from elastobif.core.stability import eigenvalues
from elastobif.plate.problem import discretisation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

HERE = Path(__file__).resolve().parent
N_LIST = [16, 24, 32, 48, 64, 96, 128, 192, 256, 384]
N_EIGEN_MAX = 192        # beyond this a diagram with eigenvalues takes tens of seconds
L = 5.0
PLATE = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)


def diagram_time(N, eigen, repeats):
    eb.trace(PLATE, "T0", 6.0, N=N, L=L, eigen=eigen)         # warm: builds the graph
    ts, n = [], 0
    for _ in range(repeats):
        t = time.perf_counter()
        d = eb.trace(PLATE, "T0", 6.0, N=N, L=L, eigen=eigen)
        ts.append(time.perf_counter() - t)
        n = sum(len(b) for b in d.branches)
    return statistics.median(ts) / n, n


def kernel_times(N):
    disc = discretisation("chebyshev", N, L)
    cb, n = disc.compiled, N + 1
    x = 0.3 * np.exp(-3.8 * disc.basis.S)
    p = np.array([4.0, 10.0, math.pi / 4, 0.0])
    F, B = np.zeros(n + 1), np.zeros((n + 1, n + 1), order="F")
    B[n, :] = 1.0
    cb.eval_bordered(x, p, 0, F, B)
    _, J, _ = cb.eval(x, p)
    J = J.copy()
    number = max(3, int(2000 / N))

    def t(f):
        return min(timeit.repeat(f, number=number, repeat=5)) / number
    return {"residual+Jacobian": t(lambda: cb.eval_bordered(x, p, 0, F, B)),
            "LU": t(lambda: lapack.dgetrf(B)),
            "eigenvalues": t(lambda: eigenvalues(J, disc.system.mass))}


def main():
    # small N leave the bent branch under-resolved on purpose: the warnings say so, once per run
    logging.getLogger("elastobif").setLevel(logging.ERROR)
    rows = []
    for N in N_LIST:
        reps = 5 if N <= 96 else 3
        row = {"N": N}
        row["per_point_no_eigen_s"], row["points"] = diagram_time(N, False, reps)
        if N <= N_EIGEN_MAX:
            row["per_point_eigen_s"], _ = diagram_time(N, True, reps)
        row["kernels_s"] = kernel_times(N)
        rows.append(row)
        k = row["kernels_s"]
        print(f"N = {N:4d}: {row['points']:3d} points, per point {1e3 * row['per_point_no_eigen_s']:7.3f} ms "
              f"(no eigen), {1e3 * row.get('per_point_eigen_s', math.nan):8.3f} ms (eigen); kernels: "
              f"r+J {1e6 * k['residual+Jacobian']:7.1f} us, LU {1e6 * k['LU']:8.1f} us, "
              f"eig {1e6 * k['eigenvalues']:9.1f} us", flush=True)
    out = {"machine": machine_info(),
           "L": L, "rows": rows}
    (results_dir() / "scaling.json").write_text(json.dumps(out, indent=1) + "\n")
    plot(out)


def plot(out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = out["rows"]
    N = np.array([r["N"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    ax.loglog(N, [r["per_point_no_eigen_s"] for r in rows], "o-", color="C0", label="point, no eigenvalues")
    Ne = [r["N"] for r in rows if "per_point_eigen_s" in r]
    ax.loglog(Ne, [r["per_point_eigen_s"] for r in rows if "per_point_eigen_s" in r], "s-", color="C3",
              label="point, with eigenvalues")
    for key, c in (("residual+Jacobian", "C2"), ("LU", "C1"), ("eigenvalues", "C4")):
        ax.loglog(N, [r["kernels_s"][key] for r in rows], ":", marker=".", color=c, label=f"kernel: {key}")
    # reference slopes through the last LU point
    n0, t0 = N[-1], rows[-1]["kernels_s"]["LU"]
    ax.loglog(N, t0 * (N / n0) ** 3, "k--", lw=0.8, label="~ N**3")
    t2 = rows[-1]["kernels_s"]["residual+Jacobian"]
    ax.loglog(N, t2 * (N / n0) ** 2, "k-.", lw=0.8, label="~ N**2")
    ax.set_xlabel("N (degree; N + 1 nodes)")
    ax.set_ylabel("time (s)")
    m = out["machine"]
    ax.set_title(f"cost per continuation point against N (default diagram, L = {out['L']:g})\n"
                 f"{m['cpu_model']}, {m['cpu_count']} cores, Python {m['python']}, {m['date'][:10]}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(results_dir() / "scaling.png", dpi=110)


if __name__ == "__main__":
    main()
