"""elastobif on the four jobs for which issue 4 quotes AUTO-07p's times.

AUTO-07p is not installed here, so its numbers are quoted, not measured: they
come from issue 4 ("measured through its Python layer" on a 2-core machine of
this kind, one thread) and are printed next to ours as a guide, not as a
same-run ratio. AUTO computes no stability for this problem; elastobif is timed
with eigenvalues at every point (its default) and without.

Jobs (tol = 1e-10, the default, automatic N and L):

1. straight branch of the default scene (S0 = 10, theta_e = pi/4, T0 0 -> 6)
   with its branch point;
2. one bent branch from that point to T0 = 6 (restarted from the first bent
   point after the branch point);
3. the whole default diagram (straight branch and both bent branches);
4. straight branch of the buckling scene (T0 = 0.25, theta_e = 2 pi/3, S0 0 -> 8)
   with its five branch points;
5. the branch-point locus in (T0, S0) from S0 = 10 to 0.

Accuracy, against oracles computed here independently of elastobif: branch
points against the exact Airy onset condition of docs/model.md (scipy.special.airy);
the locus against the same condition at every one of its points; the bent
branch against shooting (benchmarks/baselines.py, DOP853 at rtol 1e-13) at
T0 = 3.5, 4, 5, 6.

Run:  .venv/bin/python benchmarks/anchor_auto.py    (part of ``make bench``)
Writes build/bench/anchor_auto.json (make bench-publish copies it to benchmarks/results/).
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy import optimize, special

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import baselines as B  # noqa: E402
from _machine import machine_info, results_dir, without_bounds  # noqa: E402
import elastobif as eb  # noqa: E402
from elastobif.onset import trace_onset  # noqa: E402

#: the continuation's cost, without the error bounds (see _machine.without_bounds)
eb_trace = without_bounds(eb)

REPEATS = 15

#: issue 4's AUTO-07p figures: (points, seconds, accuracy it was run to)
AUTO = {
    "straight": (63, 0.056, 1e-11),
    "bent": (41, 0.030, 1e-11),
    "whole": (None, 0.12, 1e-11),
    "buckling": (166, 0.13, 6e-11),
    "locus": (106, 0.48, None),
}

SCENE_A = dict(T0=0.0, S0=10.0, theta_e=math.pi / 4)
SCENE_C = dict(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3)


# ----------------------------------------------------------------------------- oracles

def _k(theta_e):
    """``2 sin(theta_e) cos(pi/4 - theta_e/2)``: the meniscus torque's slope over T0."""
    return 2.0 * math.sin(theta_e) * math.cos(math.pi / 4 - theta_e / 2)


def exact_T0c(S0, theta_e):
    ai, aip, _, _ = special.airy(2.0 * S0 * math.cos(theta_e))
    return -aip / ai / _k(theta_e)


def exact_S0_roots(T0, theta_e, hi):
    """Roots in ``S0`` of ``k T0 Ai(c) + Ai'(c)``, ``c = 2 S0 cos(theta_e)`` (pole-free form)."""
    def f(S0):
        ai, aip, _, _ = special.airy(2.0 * S0 * math.cos(theta_e))
        return _k(theta_e) * T0 * ai + aip
    grid = np.linspace(0.0, hi, 4001)
    vals = [f(s) for s in grid]
    return [optimize.brentq(f, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps)
            for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]) if fa * fb < 0]


# ----------------------------------------------------------------------------- timing

def timed(fn):
    fn()                                   # warm: CasADi graphs built once
    ts = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def main():
    t_all = time.perf_counter()
    A, C = eb.Plate(**SCENE_A), eb.Plate(**SCENE_C)
    d_full = eb_trace(A, "T0", 6.0, eigen=False)
    bent = next(i for i, b in enumerate(d_full.branches) if b.parent and b.phi0[-1] > 0)
    bent_start = d_full.point(f"b{bent}:1")
    at = [3.5, 4.0, 5.0, 6.0]

    jobs = {
        "straight": lambda e: eb_trace(A, "T0", 6.0, switch=False, eigen=e),
        "bent": lambda e: eb_trace(bent_start, "T0", 6.0, switch=False, eigen=e, at=at),
        "whole": lambda e: eb_trace(A, "T0", 6.0, switch=True, eigen=e),
        "buckling": lambda e: eb_trace(C, "S0", 8.0, switch=False, eigen=e),
        "locus": lambda e: trace_onset(A, "T0", "S0", 0.0, search_stop=6.0),
    }
    T0c = exact_T0c(10.0, math.pi / 4)
    roots_c = exact_S0_roots(0.25, 2 * math.pi / 3, 8.0)
    ref_bent = {T0: B.shoot_point(T0, (0.01, 1.2), 1e-13)[0] for T0 in at}

    rows = {}
    for name, job in jobs.items():
        row = {}
        for eigen in ((True, False) if name != "locus" else (False,)):
            t, out = timed(lambda: job(eigen))
            row["eigen" if eigen else "no_eigen"] = t
        if name == "locus":
            pts = len(out.values)
            err = max(abs(T0 - exact_T0c(S0, math.pi / 4)) for T0, S0 in zip(out.values, out.along_values))
        else:
            pts = sum(len(b) for b in out.branches)
            if name == "straight" or name == "whole":
                bps = [s.value for s in out.special if s.kind == "BP"]
                err = max(abs(v - T0c) for v in bps) if bps else math.nan
            elif name == "buckling":
                bps = sorted(s.value for s in out.special if s.kind == "BP")
                err = (max(abs(a - b) for a, b in zip(bps, roots_c)) if len(bps) == len(roots_c) else math.nan)
            else:
                vals = {round(s.value, 10): s.phi0 for s in out.special if s.kind == "AT"}
                err = max(abs(vals[T0] - ref_bent[T0]) for T0 in at)
        row.update(points=pts, error=err)
        rows[name] = row

    out = {"machine": machine_info(),
           "auto_quoted": {k: {"points": v[0], "time_s": v[1], "accuracy": v[2]} for k, v in AUTO.items()},
           "elastobif": rows, "repeats": REPEATS, "wall_s": time.perf_counter() - t_all}
    (results_dir() / "anchor_auto.json").write_text(json.dumps(out, indent=1) + "\n")

    print("AUTO-07p anchors (quoted from issue 4, not measured here) against elastobif (measured, "
          f"median of {REPEATS} warm runs, tol 1e-10)")
    print(f"{'job':<10} {'AUTO pts':>8} {'AUTO s':>8} | {'pts':>5} {'eigen s':>9} {'no eig s':>9} "
          f"{'AUTO/eig':>8} {'AUTO/no':>8} {'error':>9}")
    for name, r in rows.items():
        n_a, t_a, _ = AUTO[name]
        te = r.get("eigen", math.nan)
        print(f"{name:<10} {n_a if n_a else '-':>8} {t_a:>8.3f} | {r['points']:>5} {te:>9.4f} "
              f"{r['no_eigen']:>9.4f} {t_a / te if te == te else math.nan:>8.1f} {t_a / r['no_eigen']:>8.1f} "
              f"{r['error']:>9.1e}")
    print("errors: BPs against the exact Airy condition, locus at each of its points, bent branch "
          "against shooting at rtol 1e-13 (T0 = 3.5, 4, 5, 6). The locus has no stability to compute.")


if __name__ == "__main__":
    main()
