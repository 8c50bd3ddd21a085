"""How the cost of a continuation point grows with the number of unknowns (issue 11's chart).

Two parts, one chart (build/bench/scaling.png, two panels sharing the time axis:
per stored point on the left, the kernels of one point on the right):

1. One global polynomial, the whole default diagram (S0 = 10, theta_e = pi/4, T0
   0 -> 6, both bent branches) traced with N fixed by hand (L = 5, refinement off)
   for N from 16 to 1000, with and without eigenvalues (with only up to N = 384);
   time per stored point is the median of a few warm runs. Alongside, the three
   kernels of a point at the same N: the residual and bordered Jacobian (CasADi
   plus the constant collocation block), the LU of the bordered matrix (LAPACK
   getrf, n = N + 2) and the dense eigenvalues (Schur complement, n = N - 1).
2. The straight plate in buckling at theta_e = 3 pi / 4 with c = 2 S0 cos(theta_e)
   from -5 to -400, where the physics sets the unknowns: on one polynomial (up to
   c = -50) and on spectral elements (all of them, 273 to 28785 unknowns), with
   the sparse LU and the shift-invert stability count (benchmarks/scaling_elements.py,
   which this script runs; its own results go to build/bench/scaling_elements.json).

The growth exponent of every curve (the log-log least-squares slope over
n >= 200) is printed and stored under "slopes" (``[exponent, n_min, n_max, points]``).
One BLAS thread (set before NumPy is imported, unless already set); every time is a
median of repeats; the machine and the load average at the start and at the end are
recorded.

Run:  .venv/bin/python benchmarks/scaling.py   (part of ``make bench``; about 10 minutes)
      .venv/bin/python benchmarks/scaling.py --plot-only   (the chart again from the JSON)
      .venv/bin/python benchmarks/scaling.py --elements-only   (part 2 again, part 1 kept from the JSON)
Writes build/bench/scaling.json, scaling_elements.json and scaling.png (make
bench-publish copies them to benchmarks/results/).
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
import timeit  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

import elastobif as eb  # noqa: E402
from elastobif.core.stability import eigenvalues  # noqa: E402
from elastobif.plate.problem import discretisation  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir, without_bounds  # noqa: E402
import scaling_elements  # noqa: E402

#: the continuation's cost, without the error bounds (see _machine.without_bounds)
eb_trace = without_bounds(eb)

HERE = Path(__file__).resolve().parent
N_LIST = [16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1000]
N_EIGEN_MAX = 384        # beyond this a diagram with eigenvalues takes minutes
L = 5.0
PLATE = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)


def diagram_time(N, eigen, repeats):
    eb_trace(PLATE, "T0", 6.0, N=N, L=L, eigen=eigen)         # warm: builds the graph
    ts, n = [], 0
    for _ in range(repeats):
        t = time.perf_counter()
        d = eb_trace(PLATE, "T0", 6.0, N=N, L=L, eigen=eigen)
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
        return statistics.median(timeit.repeat(f, number=number, repeat=5)) / number
    return {"residual+Jacobian": t(lambda: cb.eval_bordered(x, p, 0, F, B)),
            "LU": t(lambda: lapack.dgetrf(B)),
            "eigenvalues": t(lambda: eigenvalues(J, disc.system.mass))}


def global_rows():
    # small N leave the bent branch under-resolved on purpose: the warnings say so, once per run
    logging.getLogger("elastobif").setLevel(logging.ERROR)
    rows = []
    for N in N_LIST:
        reps = 5 if N <= 96 else 3
        row = {"N": N, "n": N + 1}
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
    return rows


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if "--plot-only" in argv:
        out = json.loads((results_dir() / "scaling.json").read_text())
        el = results_dir() / "scaling_elements.json"
        out["elements"] = json.loads(el.read_text()) if el.exists() else None
        out["slopes"] = slopes(out)
        plot(out)
        return out
    machine = machine_info()
    if "--elements-only" in argv:        # keep the global rows of the last run
        old = results_dir() / "scaling.json"
        rows = json.loads(old.read_text())["rows"] if old.exists() else []
    else:
        rows = global_rows()
    el = scaling_elements.main()
    machine["loadavg_at_end"] = list(os.getloadavg())
    out = {"machine": machine, "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "L": L, "rows": rows}
    out["elements_file"] = "scaling_elements.json"
    out["elements"] = el
    out["slopes"] = slopes(out)
    for name, (a, lo, hi, npts) in out["slopes"].items():
        print(f"growth beyond n = {N_FIT_MIN}: {name:45s} ~ n**{a:.2f}  (n {lo}-{hi}, {npts} points)")
    stored = {k: v for k, v in out.items() if k != "elements"}
    (results_dir() / "scaling.json").write_text(json.dumps(stored, indent=1) + "\n")
    plot(out)
    return out


#: the growth exponents are fitted on n >= this
N_FIT_MIN = 200


def _fit(n, t):
    """Least-squares slope of log t against log n over n >= N_FIT_MIN (None below 2 points)."""
    n, t = np.asarray(n, float), np.asarray(t, float)
    ok = (n >= N_FIT_MIN) & np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return None
    a = np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0]
    return [round(float(a), 3), int(n[ok].min()), int(n[ok].max()), int(ok.sum())]


def curves(out):
    """Every curve of the chart: ``{name: (n, seconds)}``."""
    cv = {}
    rows = out.get("rows") or []
    if rows:
        n = [r.get("n", r["N"] + 1) for r in rows]
        cv["default diagram, global: point, no eigenvalues"] = (n, [r["per_point_no_eigen_s"] for r in rows])
        cv["default diagram, global: point, with eigenvalues"] = (
            [r.get("n", r["N"] + 1) for r in rows if "per_point_eigen_s" in r],
            [r["per_point_eigen_s"] for r in rows if "per_point_eigen_s" in r])
        for key in ("residual+Jacobian", "LU", "eigenvalues"):
            cv[f"default diagram, global: kernel {key}"] = (n, [r["kernels_s"][key] for r in rows])
    el = out.get("elements")
    if el:
        for path in ("global", "elements"):
            rs = [r for r in el["rows"] if r["path"] == path]
            cv[f"straight plate, {path}: point, no eigenvalues"] = (
                [r["n"] for r in rs], [r["no_eigen"]["per_point_s"] for r in rs])
            re_ = [r for r in rs if r.get("eigen", {}).get("decided")]
            cv[f"straight plate, {path}: point, with eigenvalues"] = (
                [r["n"] for r in re_], [r["eigen"]["per_point_s"] for r in re_])
            for key in ("residual+Jacobian", "LU", "stability"):
                rk = [r for r in rs if key in r["kernels_s"]]
                cv[f"straight plate, {path}: kernel {key}"] = ([r["n"] for r in rk],
                                                                 [r["kernels_s"][key] for r in rk])
        rc = [r for r in el["rows"] if r["path"] == "elements"
              and (r.get("eigen") or {}).get("carried_kernel") and r["eigen"]["carried_kernel"]["carried"]]
        if rc:
            cv["straight plate, elements: kernel stability, carried"] = (
                [r["n"] for r in rc], [r["eigen"]["carried_kernel"]["seconds"] for r in rc])
        mo = el.get("model_operator") or []
        if mo:
            cv["model operator (1 unstable), elements: kernel stability"] = (
                [r["n"] for r in mo], [r["eig_s"] for r in mo])
        rk = [r for r in el["rows"] if r["path"] == "elements" and "stability_sliced" in r["kernels_s"]]
        if rk:
            cv["straight plate, elements: kernel stability, sliced (experiment)"] = (
                [r["n"] for r in rk], [r["kernels_s"]["stability_sliced"] for r in rk])
    return cv


def slopes(out):
    return {k: f for k, (n, t) in curves(out).items() if (f := _fit(n, t)) is not None}


def plot(out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cv = curves(out)
    sl = out.get("slopes") or slopes(out)
    fig, axes = plt.subplots(1, 2, figsize=(14, 6.2), sharey=True)
    style = {"default diagram, global": dict(ls="-", marker="o", ms=4, mfc="none"),
             "straight plate, global": dict(ls="--", marker="^", ms=5),
             "straight plate, elements": dict(ls="-", marker="D", ms=4),
             "model operator (1 unstable), elements": dict(ls="-.", marker="x", ms=5)}
    colour = {"point, no eigenvalues": "C0", "point, with eigenvalues": "C3", "kernel residual+Jacobian": "C2",
              "kernel LU": "C1", "kernel eigenvalues": "C4", "kernel stability": "C4",
              "kernel stability, sliced (experiment)": "C5", "kernel stability, carried": "C6"}
    for name, (n, t) in cv.items():
        if not len(n):
            continue
        fam, what = name.split(": ")
        ax = axes[0] if what.startswith("point") else axes[1]
        lab = name + (f"  (~n^{sl[name][0]:.2f})" if name in sl else "")
        ax.loglog(n, t, color=colour[what], label=lab, lw=1.2, **style[fam])
    el = out.get("elements")
    if el:
        for r in el["rows"]:
            e = r.get("eigen")
            if r["path"] == "elements" and e and e.get("decided"):
                axes[0].annotate(f"{e['n_unstable'][0]}", (r["n"], e["per_point_s"]), fontsize=7, color="C3",
                                 xytext=(3, 4), textcoords="offset points")
    anchors = ("straight plate, elements: point, no eigenvalues", "straight plate, elements: kernel LU")
    for ax, anchor in zip(axes, anchors):
        lo, hi = ax.get_xlim()
        xs = np.array([max(lo, 20.0), hi])
        n_a, t_a = cv.get(anchor, ([1000.0], [1e-3]))
        if len(n_a):
            i = int(np.argmin(np.abs(np.log(np.asarray(n_a, float) / 1000.0))))
            ax.loglog(xs, 0.5 * t_a[i] * xs / n_a[i], "k:", lw=0.9, label="~ n (reference)")
        ax.axvline(N_FIT_MIN, color="grey", lw=0.6)
        ax.set_xlabel("unknowns n")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6.5, loc="upper left")
    axes[0].set_ylabel("time (s)")
    axes[0].set_title("time per stored point (red labels: unstable eigenvalues counted)", fontsize=9)
    axes[1].set_title("kernels of one point on their own", fontsize=9)
    m = out["machine"]
    la0, la1 = m.get("loadavg_at_start", [math.nan])[0], m.get("loadavg_at_end", [math.nan])[0]
    fig.suptitle(f"cost per continuation point against the unknowns: default diagram (global, N by hand, L = "
                 f"{out.get('L', L):g}) and the straight plate at theta_e = 3pi/4, c = -5 ... -400 (global and "
                 f"spectral elements)\n{m['cpu_model']}, {m['cpu_count']} cores, one BLAS thread, load "
                 f"{la0:.1f} -> {la1:.1f}, Python {m['python']}, {m['date'][:10]}; slopes fitted on n >= "
                 f"{N_FIT_MIN}", fontsize=9)
    fig.tight_layout()
    fig.savefig(results_dir() / "scaling.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
