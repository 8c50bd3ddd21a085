"""A user's problem against the plate: time per continuation point at the same N.

Run:  .venv/bin/python benchmarks/bench_user.py      (or ``make bench``)

Measured (time.perf_counter, one BLAS thread, in-process after a warm-up, medians of
REPEATS interleaved repeats):

* ms per stored point of one branch at a fixed N (32, 64, 128), with and without
  eigenvalues, for
    - the plate: ``Plate(S0=10, theta_e=pi/4)`` in T0 from 0 to 6 from the bent
      start at T0 = 3.5 (a bent branch, every point a full Newton solve), L = 12;
    - Bratu ``u'' + lam exp(u) = 0`` (examples/bratu.py, order 2) in lam from 0 to 3.4,
      the lower branch short of its fold (no special point on either job: the same
      work per point, a Newton corrector and a tangent, plus the eigenvalues);
  and their ratio (Bratu / plate). The user problem's residual passes through the
  rectangular-collocation matrix (dense in the nonlinear term), the plate's does not;
* Bratu's whole branch with the automatic resolution, to u(1/2) = 4 and to 10,
  with and without stability (ms), and the examples' wall time.

Writes build/bench/user.json.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "examples"))
from _machine import machine_info, results_dir  # noqa: E402

import elastobif as eb  # noqa: E402
import bratu  # noqa: E402
import elastica  # noqa: E402
import auto_bvp  # noqa: E402

REPEATS = 7
OUT = results_dir() / "user.json"


def timed(f):
    t = time.perf_counter()
    d = f()
    return time.perf_counter() - t, d


def points(d):
    return sum(len(b) for b in d.branches)


def main():
    prob = bratu.bratu(2)
    start = eb.trace(eb.Plate(S0=10.0, theta_e=math.pi / 4), "T0", 3.5, at=(3.5,))
    bent = next(b for b in start.branches if b.parent and max(b.phi0) > 0.1)
    i = min(range(len(bent)), key=lambda j: abs(bent.values[j] - 3.5))
    sp = start.point(f"b{start.branches.index(bent)}:{i}")
    rows = []
    for N in (32, 64, 128):
        for eigen in (True, False):
            jobs = {
                "plate": lambda: eb.trace(sp, "T0", 6.0, switch=False, N=N, L=12.0, eigen=eigen),
                "bratu": lambda: eb.continuation(prob, "lam", 3.4, N=N, eigen=eigen, switch=False),
            }
            for f in jobs.values():
                f()
            times = {k: [] for k in jobs}
            npts = {}
            for _ in range(REPEATS):
                for k, f in jobs.items():
                    t, d = timed(f)
                    times[k].append(t)
                    npts[k] = points(d)
            row = {"N": N, "eigen": eigen}
            for k in jobs:
                row[f"{k}_ms_per_point"] = 1e3 * statistics.median(times[k]) / npts[k]
                row[f"{k}_points"] = npts[k]
            row["ratio"] = row["bratu_ms_per_point"] / row["plate_ms_per_point"]
            rows.append(row)
            print(f"N = {N:4d} eigen = {eigen!s:5}: plate {row['plate_ms_per_point']:.3f} ms/pt "
                  f"({npts['plate']} pts), Bratu {row['bratu_ms_per_point']:.3f} ms/pt ({npts['bratu']} pts), "
                  f"ratio {row['ratio']:.2f}", flush=True)
    whole = []
    for mm in (4.0, 10.0):
        for eigen in (True, False):
            f = lambda: eb.continuation(prob, "lam", 4.0, eigen=eigen, monitor_max=mm)
            f()
            ts = []
            for _ in range(REPEATS):
                t, d = timed(f)
                ts.append(t)
            b = d.branches[0]
            whole.append({"u_half_max": mm, "eigen": eigen, "ms": 1e3 * statistics.median(ts), "points": len(b),
                          "N": b.N})
            print(f"Bratu whole branch to u(1/2) = {mm:g}, eigen = {eigen}: {whole[-1]['ms']:.1f} ms "
                  f"({len(b)} points, N = {b.N})", flush=True)
    examples = {}
    for name, f in (("bratu", lambda: bratu.main(quiet=True)), ("elastica", lambda: elastica.main(quiet=True)),
                    ("auto_bvp", lambda: auto_bvp.main(quiet=True))):
        f()
        ts = [timed(f)[0] for _ in range(3)]
        examples[name] = 1e3 * statistics.median(ts)
        print(f"example {name}: {examples[name]:.0f} ms", flush=True)
    OUT.write_text(json.dumps({"machine": machine_info(), "per_point": rows, "bratu_whole_branch": whole,
                               "examples_ms": examples}, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
