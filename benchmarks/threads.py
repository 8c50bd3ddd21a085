"""BLAS threads: one against two on small dense problems, idle and under a competing load.

Measures, interleaved, medians of ``--reps`` (default 5):

1. the kernels: LU (``dgetrf``) and eigenvalues (``dgeev``) of a random dense
   matrix at n = 100..1000 with 1 and with 2 BLAS threads;
2. the cost of entering ``threadpoolctl.threadpool_limits`` (why the limit is
   entered once per entry point, not per LU);
3. elastobif before/after: with the BLAS threads left alone (``blas_threads(None)``
   around the call, which is what the package did before the limit) against the
   default (one thread): the default scene ``trace(Plate(S0=10, theta_e=pi/4),
   "T0", 6)``, the buckling branch scene's trace (branches/bifurcationbuckling.toml)
   and the dense eigenvalue solve of the plate's Jacobian at N = 114.

Each is run idle and with a competing load (another python process spinning on
one core). Writes build/bench/threads.json (benchmarks/_machine.py).

    PYTHONPATH=. python benchmarks/threads.py [--reps 5] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
from scipy.linalg import lapack
from threadpoolctl import threadpool_info, threadpool_limits

sys.path.insert(0, os.path.dirname(__file__))
from _machine import machine_info, results_dir, without_bounds  # noqa: E402

import elastobif as eb  # noqa: E402
from elastobif.core.stability import eigenvalues  # noqa: E402
from elastobif.core.threads import blas_threads  # noqa: E402

#: the continuation's cost, without the error bounds (see _machine.without_bounds)
eb_trace = without_bounds(eb)


def _time(f, reps_inner=1):
    t0 = time.perf_counter()
    for _ in range(reps_inner):
        f()
    return (time.perf_counter() - t0) / reps_inner


def _interleaved(variants, reps):
    """``{name: median seconds}`` of ``variants`` (name -> callable), run in turn ``reps`` times."""
    times = {k: [] for k in variants}
    for _ in range(reps):
        for k, f in variants.items():
            times[k].append(f())
    return {k: float(np.median(v)) for k, v in times.items()}, {k: v for k, v in times.items()}


def kernels(sizes, reps):
    rng = np.random.default_rng(11)
    out = []
    for n in sizes:
        A = np.asfortranarray(rng.standard_normal((n, n)))
        inner = max(1, int(2e7 / n**3))  # ~ tens of ms per sample

        def lu(k):
            def run():
                with threadpool_limits(k, user_api="blas"):
                    return _time(lambda: lapack.dgetrf(A), inner)
            return run

        def geev(k):
            def run():
                with threadpool_limits(k, user_api="blas"):
                    return _time(lambda: lapack.dgeev(A, compute_vl=0, compute_vr=0), max(1, inner // 10))
            return run
        med, _ = _interleaved({"lu_1": lu(1), "lu_2": lu(2), "geev_1": geev(1), "geev_2": geev(2)}, reps)
        row = {"n": n, **{k: v * 1e3 for k, v in med.items()}}
        out.append(row)
        print(f"  n = {n:5d}: LU {row['lu_1']:8.3f} / {row['lu_2']:8.3f} ms (1/2 threads), "
              f"dgeev {row['geev_1']:9.2f} / {row['geev_2']:9.2f} ms", flush=True)
    return out


def entry_cost(reps):
    """Microseconds to enter and leave ``threadpool_limits`` and elastobif's ``blas_threads``
    (which keeps its ``ThreadpoolController``)."""
    def fresh():
        with threadpool_limits(1, user_api="blas"):
            pass

    def kept():
        with blas_threads(1):
            pass
    fresh(), kept()
    med, _ = _interleaved({"threadpool_limits": lambda: _time(fresh, 50), "blas_threads": lambda: _time(kept, 50)},
                          reps)
    return {k: v * 1e6 for k, v in med.items()}


def elastobif_cases(reps, buckling_scene=True):
    plate = eb.Plate(S0=10, theta_e=0.7853981633974483)
    buck = eb.Plate(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3)

    def default_scene():
        return eb_trace(plate, "T0", 6)

    def buckling():
        return eb_trace(buck, "S0", 8.0, switch=True, tol=1e-6, phi0_max=1.2)

    # the dense eigenvalue solve at N = 114 on the plate's own Jacobian, mid-branch
    from elastobif.plate.problem import discretisation
    disc = discretisation("chebyshev", 114, 12.0, "robin", 1e-10, "plate")
    d = eb_trace(plate, "T0", 6, N=114, L=12.0, switch=False, eigen=False)
    br = d.branches[0]
    i = len(br) // 2
    x = np.asarray(br.profiles[i], dtype=float)
    pl = br.plate_at(i)
    _, Jx, _ = disc.system.compiled.eval(x, np.array([getattr(pl, n) for n in ("T0", "S0", "theta_e", "dtheta")]))
    Jx, mass = np.array(Jx), disc.system.mass

    def eig114():
        return _time(lambda: eigenvalues(Jx, mass, 6), 10)

    cases = {"default_scene": default_scene}
    if buckling_scene:  # 20 to 90 s a run under load with two threads
        cases["buckling_scene"] = buckling
    for f in cases.values():  # compile once (CasADi), outside the timings
        f()
    res = {}
    for name, f in [("eig_N114_per_point", eig114), *cases.items()]:
        def before(f=f):
            with blas_threads(None):
                return _time(f) if f is not eig114 else f()

        def after(f=f):
            if f is eig114:  # a core function: the entry point around it holds the limit
                with blas_threads(1):
                    return f()
            return _time(f)
        med, raw = _interleaved({"before": before, "after": after}, reps)
        res[name] = {"before_ms": med["before"] * 1e3, "after_ms": med["after"] * 1e3,
                     "raw_before_ms": [t * 1e3 for t in raw["before"]], "raw_after_ms": [t * 1e3 for t in raw["after"]]}
        print(f"  {name:20s}: before {med['before'] * 1e3:10.2f} ms, after {med['after'] * 1e3:10.2f} ms "
              f"(x{med['before'] / med['after']:.2f})", flush=True)
    return res


def spinner():
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="kernels only, smaller sizes")
    ap.add_argument("--skip-kernels", action="store_true")
    ap.add_argument("--skip-buckling", action="store_true", help="without the buckling scene (slow under load)")
    args = ap.parse_args(argv)
    info = machine_info()
    info["blas"] = [{k: i[k] for k in ("filepath", "internal_api", "num_threads", "version")}
                    for i in threadpool_info()]
    info["env"] = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "ELASTOBIF_BLAS_THREADS")}
    sizes = [100, 200, 400, 700, 1000] if not args.quick else [100, 200]
    out = {"machine": info, "reps": args.reps, "runs": {}}
    for load in ("idle", "loaded"):
        proc = spinner() if load == "loaded" else None
        try:
            time.sleep(0.5)
            print(f"{load} (loadavg {os.getloadavg()[0]:.2f}):", flush=True)
            run = {"loadavg_at_start": list(os.getloadavg())}
            run["threadpool_limits_entry_us"] = entry_cost(args.reps)
            print("  entering: " + ", ".join(f"{k} {v:.1f} us" for k, v in run["threadpool_limits_entry_us"].items()),
                  flush=True)
            if not args.skip_kernels:
                run["kernels_ms"] = kernels(sizes, args.reps)
            if not args.quick:
                run["elastobif"] = elastobif_cases(args.reps, not args.skip_buckling)
            run["loadavg_at_end"] = list(os.getloadavg())
            out["runs"][load] = run
        finally:
            if proc is not None:
                proc.kill()
                proc.wait()
    path = results_dir() / "threads.json"
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
