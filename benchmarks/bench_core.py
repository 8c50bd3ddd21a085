"""Core benchmark of elastobif: resolution, accuracy and speed of the default scene.

Run:  cd /work/main && .venv/bin/python benchmarks/bench_core.py
      (or ``make bench``)

Scene: Plate(T0=0, S0=10, theta_e=pi/4) continued in T0 from 0 to 6, with branch
switching (straight branch + both bent branches), tol = 1e-10.

Measured (time.perf_counter throughout):
  * the automatic N, L and the branch-point error against the exact T0c;
  * cold start, in fresh subprocesses: ``import elastobif`` and the first trace
    (which builds and compiles the CasADi graph) timed separately;
  * warm whole-diagram time with and without eigenvalues, in-process after a
    warm-up, median of REPEATS interleaved repeats, and ms per continuation point
    (points = sum of len(branch.values) over all branches);
  * the same warm figures for basis="legendre";
  * wall time of ``make demo`` (median of 3), after ``make setup`` (a no-op when
    .venv is installed). ``make demo`` rewrites branches/demo.h5 and demo.png;
    the files present before are restored afterwards.

Prints a report and writes build/bench/core.json (make bench-publish copies it to
benchmarks/results/). Takes ~20-30 s.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import results_dir  # noqa: E402

RESULTS = results_dir()
OUT = RESULTS / "core.json"

T0C_EXACT = 2.891616200409   # docs/model.md, S0 = 10, theta_e = pi/4 (given to 1e-12)
SCENE = dict(T0=0.0, S0=10.0, theta_e=math.pi / 4)
PARAM, STOP, TOL = "T0", 6.0, 1e-10
REPEATS = 15          # warm repeats per configuration (brief: >= 7)
COLD_RUNS = 3         # fresh subprocesses for the cold start
DEMO_RUNS = 3

COLD_CODE = r"""
import json, math, time
t0 = time.perf_counter()
import elastobif as eb
t1 = time.perf_counter()
plate = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)
d = eb.trace(plate, "T0", 6.0, switch=True, tol=1e-10, eigen=True)
t2 = time.perf_counter()
d = eb.trace(plate, "T0", 6.0, switch=True, tol=1e-10, eigen=True)
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_trace_s": t2 - t1, "second_trace_s": t3 - t2,
                  "points": sum(len(b.values) for b in d.branches)}))
"""


# ----------------------------------------------------------------------------- machine

def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info():
    import numpy, scipy, casadi
    import elastobif
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    return {
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_affinity": affinity,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
        "elastobif": elastobif.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "loadavg_1_5_15": LOAD_AT_START,   # other processes skew timings on a small machine
        "threads_env": {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
                        if k in os.environ},
    }


# ----------------------------------------------------------------------------- helpers

def run_trace(eb, basis, eigen):
    return eb.trace(eb.Plate(**SCENE), PARAM, STOP, switch=True, tol=TOL, eigen=eigen, basis=basis,
                    estimates=False)   # the continuation alone, whatever the default


def summary(diag):
    """Resolution, point count and branch point of a diagram."""
    b0 = diag.branches[0]
    bps = [s for s in diag.special if s.kind == "BP" and s.branch == 0]
    bp = bps[0].value if bps else float("nan")
    return {
        "N": b0.N,
        "L": b0.L,
        "branches": [{"points": len(b), "N": b.N, "L": b.L, "parent": b.parent, "end": b.end_reason}
                     for b in diag.branches],
        "points": sum(len(b.values) for b in diag.branches),
        "n_bp": len(bps),
        "T0c": bp,
        "bp_error": bp - T0C_EXACT,
    }


def warm(eb, basis):
    """Median warm time with/without eigenvalues; repeats interleaved so drift hits both alike."""
    for eigen in (True, False):            # warm-up: builds every (basis, N, L) the diagram needs
        run_trace(eb, basis, eigen)
    times = {True: [], False: []}
    points = {}
    for _ in range(REPEATS):
        for eigen in (True, False):
            t = time.perf_counter()
            d = run_trace(eb, basis, eigen)
            times[eigen].append(time.perf_counter() - t)
            points[eigen] = sum(len(b.values) for b in d.branches)
    res = {}
    for eigen, key in ((True, "eigen"), (False, "no_eigen")):
        ts = times[eigen]
        med = statistics.median(ts)
        res[key] = {"median_s": med, "min_s": min(ts), "max_s": max(ts), "repeats": len(ts),
                    "points": points[eigen], "ms_per_point": 1e3 * med / points[eigen]}
    res["ratio_eigen_over_no_eigen"] = res["eigen"]["median_s"] / res["no_eigen"]["median_s"]
    res["summary"] = summary(d)
    return res


def cold():
    runs = []
    for _ in range(COLD_RUNS):
        p = subprocess.run([sys.executable, "-c", COLD_CODE], cwd=ROOT, capture_output=True, text=True,
                           timeout=120)
        if p.returncode != 0:
            raise RuntimeError(f"cold subprocess failed:\n{p.stderr}")
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
    med = {k: statistics.median(r[k] for r in runs) for k in ("import_s", "first_trace_s", "second_trace_s")}
    return {"runs": runs, "median": med, "note": "run 1 may also include a cold OS file cache"}


def make_demo():
    make = shutil.which("make")
    if make is None:
        return {"error": "make not found"}
    setup = subprocess.run([make, "setup"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    if setup.returncode != 0:
        return {"error": f"make setup failed: {setup.stderr.strip()[-500:]}"}
    # make demo overwrites branches/demo.{h5,png}: keep the files that were there
    saved = {}
    tmp = Path(tempfile.mkdtemp(prefix="bench_demo_"))
    for name in ("demo.h5", "demo.png"):
        f = ROOT / "branches" / name
        if f.exists():
            shutil.copy2(f, tmp / name)
            saved[name] = f
    times, err = [], None
    try:
        for _ in range(DEMO_RUNS):
            t = time.perf_counter()
            p = subprocess.run([make, "demo"], cwd=ROOT, capture_output=True, text=True, timeout=300)
            dt_ = time.perf_counter() - t
            if p.returncode != 0:
                err = f"make demo exited {p.returncode}: {p.stderr.strip()[-500:]}"
                break
            times.append(dt_)
    finally:
        for name, f in saved.items():
            shutil.copy2(tmp / name, f)
        shutil.rmtree(tmp, ignore_errors=True)
    out = {"runs_s": times, "median_s": statistics.median(times) if times else None}
    if err:
        out["error"] = err
    return out


# ----------------------------------------------------------------------------- main

LOAD_AT_START = None


def main():
    global LOAD_AT_START
    t_start = time.perf_counter()
    LOAD_AT_START = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    RESULTS.mkdir(parents=True, exist_ok=True)

    cold_res = cold()                       # before anything else warms the OS caches further

    import elastobif as eb
    info = machine_info()
    warm_res = {basis: warm(eb, basis) for basis in ("chebyshev", "legendre")}
    demo_res = make_demo()
    total = time.perf_counter() - t_start

    result = {"machine": info,
              "scene": {**SCENE, "param": PARAM, "stop": STOP, "tol": TOL, "switch": True,
                        "T0c_exact": T0C_EXACT},
              "cold": cold_res, "warm": warm_res, "make_demo": demo_res, "bench_wall_s": total}
    OUT.write_text(json.dumps(result, indent=2) + "\n")

    # ---- report
    m = info
    dirty = "+dirty" if m["git_dirty"] else ""
    load = f"  load avg {m['loadavg_1_5_15'][0]:.2f}" if m["loadavg_1_5_15"] else ""
    print(f"elastobif {m['elastobif']} ({m['git_commit']}{dirty}) bench_core  {m['date']}{load}")
    print(f"{m['platform']} | {m['cpu_model']} | {m['cpu_count']} cores | python {m['python']} "
          f"numpy {m['numpy']} scipy {m['scipy']} casadi {m['casadi']}")
    print(f"scene: Plate(T0=0, S0=10, theta_e=pi/4), T0 0 -> 6, switch, tol 1e-10")
    for basis, r in warm_res.items():
        s = r["summary"]
        segs = ", ".join(f"{b['points']}@N{b['N']}" for b in s["branches"])
        print(f"[{basis}] auto N = {s['N']}, L = {s['L']:g}; {len(s['branches'])} branches ({segs}); "
              f"BP T0c = {s['T0c']:.13f}, error = {s['bp_error']:+.1e} (ref. given to 1e-12)")
    c = cold_res["median"]
    print(f"cold (median of {COLD_RUNS} fresh processes): import {c['import_s'] * 1e3:.0f} ms, "
          f"first trace {c['first_trace_s'] * 1e3:.0f} ms (second in same process "
          f"{c['second_trace_s'] * 1e3:.0f} ms)")
    print(f"warm whole diagram (median of {REPEATS}):")
    print(f"  {'basis':<10} {'eigen':>10} {'ms/pt':>7} {'no eigen':>10} {'ms/pt':>7} {'ratio':>6} {'points':>6}")
    for basis, r in warm_res.items():
        e, n = r["eigen"], r["no_eigen"]
        print(f"  {basis:<10} {e['median_s'] * 1e3:>8.1f}ms {e['ms_per_point']:>7.2f} "
              f"{n['median_s'] * 1e3:>8.1f}ms {n['ms_per_point']:>7.2f} "
              f"{r['ratio_eigen_over_no_eigen']:>6.2f} {e['points']:>6}")
    if demo_res.get("median_s") is not None:
        runs = ", ".join(f"{t:.2f}" for t in demo_res["runs_s"])
        print(f"make demo: median {demo_res['median_s']:.2f} s ({runs})")
    if "error" in demo_res:
        print(f"make demo: ERROR {demo_res['error']}")
    print(f"total {total:.1f} s -> {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
