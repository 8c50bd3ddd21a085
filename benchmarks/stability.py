"""What stability costs (issue 12): the jobs of benchmarks/anchor_auto.py with and
without eigenvalues, and the per-point eigenvalue cost against N.

Modes, timed in one run with interleaved repeats on one BLAS thread:

* ``full``: a full eigenvalue solve (LAPACK ``dgeev`` of the reduced operator) at
  every point, as before issue 12 (``TRACK_N`` set beyond every size);
* ``tracked``: every count certified by Gershgorin discs in an old eigenbasis
  (:class:`elastobif.core.stability.SpectrumTracker`), a full solve only where they
  cannot certify (``TRACK_N = 0``);
* ``default``: what ``eb.trace`` does (tracked from ``TRACK_N`` unknowns on);
* ``none``: ``eigen=False``.

Per-point costs against N (straight plate, S0 = 10, theta_e = pi/4, N given): the LU
of the bordered matrix (what a corrector iteration costs), the full solve, and the
disc certificate of a point in the basis of its neighbour, medians over the points.
Per job also how its counts were made (default mode, one untimed run): stored points,
stability computations, counts certified by the discs (``tracked``), by one disc on
the axis and ``sign det`` (``det_certified``), after renewing a few basis columns
(``refreshed``), and full solves.

Run:  .venv/bin/python benchmarks/stability.py [repeats]
Writes build/bench/stability.json.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import machine_info, results_dir, without_bounds  # noqa: E402
import elastobif as eb  # noqa: E402
from elastobif.core import continuation as C  # noqa: E402
from elastobif.core.newton import lu_factor  # noqa: E402
from elastobif.core.stability import SpectrumTracker, gershgorin, reduced_operator, spectrum  # noqa: E402

#: the continuation's cost, without the error bounds (see _machine.without_bounds)
eb_trace = without_bounds(eb)

MODES = {"full": 10 ** 9, "tracked": 0, "default": C.TRACK_N}


def jobs():
    A = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)
    Cc = eb.Plate(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3)
    d_full = eb_trace(A, "T0", 6.0, eigen=False)
    bent = next(i for i, b in enumerate(d_full.branches) if b.parent and b.phi0[-1] > 0)
    bent_start = d_full.point(f"b{bent}:1")
    return {
        "straight": lambda e: eb_trace(A, "T0", 6.0, switch=False, eigen=e),
        "bent": lambda e: eb_trace(bent_start, "T0", 6.0, switch=False, eigen=e, at=[3.5, 4.0, 5.0, 6.0]),
        "whole": lambda e: eb_trace(A, "T0", 6.0, switch=True, eigen=e),
        "buckling": lambda e: eb_trace(Cc, "S0", 8.0, switch=False, eigen=e),
    }


def count_job(job):
    """One untimed run of ``job(True)`` with the default ``TRACK_N``: its stored points,
    the stability computations (``add_eigen`` calls) and how each count was made."""
    made, calls = [], [0]
    init, add = C.Continuation.__init__, C.Continuation.add_eigen

    def init_(self, *a, **k):
        init(self, *a, **k)
        made.append(self)

    def add_(self, pt, Jx=None):
        calls[0] += 1
        return add(self, pt, Jx)
    C.Continuation.__init__, C.Continuation.add_eigen = init_, add_
    try:
        d = job(True)
    finally:
        C.Continuation.__init__, C.Continuation.add_eigen = init, add
    tot = {k: sum(getattr(c, k, 0) for c in made) for k in ("tracked", "det_certified", "refreshed", "full_solves")}
    return {"stored": sum(len(b) for b in d.branches), "add_eigen": calls[0], **tot}


def time_jobs(repeats):
    rows = {}
    for name, job in jobs().items():
        for m in MODES.values():
            C.TRACK_N = m
            job(True)
        job(False)
        t = {k: [] for k in list(MODES) + ["none"]}
        for _ in range(repeats):
            for k, m in MODES.items():
                C.TRACK_N = m
                t0 = time.perf_counter()
                d = job(True)
                t[k].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            job(False)
            t["none"].append(time.perf_counter() - t0)
        C.TRACK_N = MODES["default"]
        med = {k: statistics.median(v) for k, v in t.items()}
        rows[name] = {"ms": {k: 1e3 * v for k, v in med.items()},
                      "ratio_to_none": {k: med[k] / med["none"] for k in MODES},
                      "points": sum(len(b) for b in d.branches), "N": [b.N for b in d.branches]}
        r = rows[name]
        r["counts"] = count_job(job)
        print(f"{name:<9} pts {r['points']:>4} N {r['N']}: " + "  ".join(
            f"{k} {r['ms'][k]:7.2f} ms" + (f" ({r['ratio_to_none'][k]:.2f}x)" if k in MODES else "")
            for k in list(MODES) + ["none"]), flush=True)
        print("          counts (default): " + ", ".join(f"{k} {v}" for k, v in r["counts"].items()), flush=True)
    return rows


def _median_us(fn, reps=20):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(ts)


def per_point_cost(Ns=(42, 64, 96, 128, 192, 256)):
    """Medians over the stored points of a straight-plate trace at each N."""
    out = {}
    plate = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)
    for N in Ns:
        pts = []
        orig = C.Continuation.add_eigen

        def grab(self, pt, Jx=None):
            orig(self, pt, Jx)
            pts.append((self, pt.y.copy(), pt.lam))
        C.Continuation.add_eigen = grab
        try:
            eb_trace(plate, "T0", 2.5, switch=False, N=N, max_steps=12)
        finally:
            C.Continuation.add_eigen = orig
        lu_t, full_t, disc_t = [], [], []
        for (cn, y0, l0), (_, y1, l1) in zip(pts[2:-1:2], pts[3::2]):
            _, J0, _ = cn.system.compiled.eval(y0[:-1], cn._params(l0))
            _, J1, _ = cn.system.compiled.eval(y1[:-1], cn._params(l1))
            J0, J1 = np.asarray(J0), np.asarray(J1)
            Bm = np.zeros((J1.shape[0] + 1,) * 2, order="F")
            Bm[:-1, :-1] = J1
            Bm[-1] = 1.0
            Bm[:-1, -1] = 1.0
            lu_t.append(_median_us(lambda: lu_factor(Bm)))
            full_t.append(_median_us(lambda: spectrum(reduced_operator(J1, cn.system.mass),
                                                       np.ones(J1.shape[0] - 2))))
            tr = SpectrumTracker()
            tr.reset(reduced_operator(J0, cn.system.mass))

            def disc():
                got = tr.discs(reduced_operator(J1, cn.system.mass))
                return gershgorin(*got) if got is not None else None
            disc_t.append(_median_us(disc))
        out[N] = {"lu_us": statistics.median(lu_t), "full_us": statistics.median(full_t),
                  "discs_us": statistics.median(disc_t)}
        r = out[N]
        print(f"N = {N:>4}: LU {r['lu_us']:8.1f} us   full solve {r['full_us']:9.1f} us "
              f"({r['full_us'] / r['lu_us']:5.1f} LUs)   discs {r['discs_us']:8.1f} us "
              f"({r['discs_us'] / r['lu_us']:5.1f} LUs)", flush=True)
    return out


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 11
    t_all = time.perf_counter()
    with threadpool_limits(1):
        print(f"jobs of benchmarks/anchor_auto.py, medians of {repeats} interleaved repeats, one BLAS thread")
        rows = time_jobs(repeats)
        print("per-point cost against N (straight plate)")
        cost = per_point_cost()
    out = {"machine": machine_info(), "repeats": repeats, "track_n": MODES["default"], "jobs": rows,
           "per_point": {str(k): v for k, v in cost.items()}, "wall_s": time.perf_counter() - t_all}
    (results_dir() / "stability.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
