"""Cost profile of elastobif's continuation step on the default scene.

Times, per stored point, what the hot path spends on: residual and Jacobian
evaluation (CasADi), linear algebra (LU factorisation and solves), eigenvalues,
archive writing, and the rest (Python overhead: predictor, step control,
events, bookkeeping). Instruments the functions by wrapping them with timers,
runs the whole default diagram (straight branch and both bent branches, T0 0
to 6) warm, with an archive, and writes build/bench/profile_step.json (make
bench-publish copies it to benchmarks/results/).
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time

import elastobif as eb
from elastobif import archive as _archive
from elastobif.core import bvp as _bvp
from elastobif.core import continuation as _cont
from elastobif.core import newton as _newton
from elastobif.core import stability as _stab

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from _machine import results_dir  # noqa: E402
BUCKETS = ("residual+Jacobian", "LU factor+solve", "eigenvalues", "archive writing")


def _instrument(acc):
    """Wrap the hot-path functions; returns a function that undoes it."""
    saved = []

    def wrap(owner, name, bucket):
        fn = getattr(owner, name)
        saved.append((owner, name, fn))

        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[bucket] += time.perf_counter() - t
        setattr(owner, name, timed)

    wrap(_bvp.CompiledBVP, "eval", "residual+Jacobian")
    wrap(_bvp.CompiledBVP, "eval_bordered", "residual+Jacobian")
    wrap(_newton, "_getrf", "LU factor+solve")
    wrap(_newton, "_getrs", "LU factor+solve")
    wrap(_newton, "lu_factor", "LU factor+solve")
    wrap(_newton, "lu_solve", "LU factor+solve")
    wrap(_cont, "lu_solve", "LU factor+solve")
    wrap(_stab, "eigenvalues", "eigenvalues")
    wrap(_cont, "eigenvalues", "eigenvalues")
    wrap(_archive, "save", "archive writing")

    def undo():
        for owner, name, fn in reversed(saved):
            setattr(owner, name, fn)
    return undo


def profile(eigen=True, repeats=7):
    plate = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)
    eb.trace(plate, "T0", 6.0, eigen=eigen, estimates=False)  # warm: the CasADi graph is built once
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            acc = dict.fromkeys(BUCKETS, 0.0)
            undo = _instrument(acc)
            try:
                t0 = time.perf_counter()
                d = eb.trace(plate, "T0", 6.0, eigen=eigen, estimates=False, archive=os.path.join(tmp, "p.h5"))
                total = time.perf_counter() - t0
            finally:
                undo()
            n = sum(len(b) for b in d.branches)
            acc["Python and the rest"] = total - sum(acc.values())
            runs.append({"total_ms": 1e3 * total, "points": n,
                         "per_point_ms": {k: 1e3 * v / n for k, v in acc.items()}})
    best = min(runs, key=lambda r: r["total_ms"])
    med = {k: statistics.median(r["per_point_ms"][k] for r in runs) for k in best["per_point_ms"]}
    return {"eigen": eigen, "points": best["points"], "total_ms_median": statistics.median(r["total_ms"] for r in runs),
            "per_point_ms_median": med}


def main():
    out = {"machine": {"platform": platform.platform(), "python": sys.version.split()[0],
                       "cpu": next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo")
                                    if l.startswith("model name")), "?"), "cores": os.cpu_count()},
           "date": time.strftime("%Y-%m-%dT%H:%M:%S"), "profiles": [profile(True), profile(False)]}
    print("cost profile of a continuation point, default scene (T0 0 -> 6, both bent branches, archive on)")
    print(f"{'':24s} {'with eigen':>12s} {'no eigen':>12s}   (ms per stored point, median of 7)")
    keys = list(out["profiles"][0]["per_point_ms_median"])
    for k in keys:
        a, b = (p["per_point_ms_median"][k] for p in out["profiles"])
        print(f"{k:24s} {a:12.3f} {b:12.3f}")
    a, b = (p["total_ms_median"] for p in out["profiles"])
    print(f"{'whole diagram (ms)':24s} {a:12.1f} {b:12.1f}   ({out['profiles'][0]['points']} points)")
    with open(results_dir() / "profile_step.json", "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
