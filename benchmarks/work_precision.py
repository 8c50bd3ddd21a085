"""Work-precision benchmark: elastobif against solve_bvp and shooting (benchmarks/baselines.py).

Run:  cd /work/main && .venv/bin/python benchmarks/work_precision.py      (~3-5 min)

Three pieces of work, all in one run on this machine:

(a) the bent branch of the default scene (S0 = 10, theta_e = pi/4, dtheta = 0):
    Phi(0) at the 31 values T0 = 3, 3.1, ..., 6.
    error = max over the grid of |Phi(0) - reference|.
(b) the branch point of the default scene, against T0c = 2.891616200409 (docs/model.md, exact).
(c) the five branch points in S0 in [0, 8] at T0 = 0.25, theta_e = 2 pi/3 (docs/model.md, exact);
    error = max of the five; a run that does not find exactly five is a failure.
    For (b) and (c) the exact values are recomputed here to full double precision from the onset
    equation of docs/model.md (scipy.special.airy, brentq); they agree with docs/model.md's 12 decimals
    to < 5e-13 (asserted), so errors down to ~1e-15 are meaningful.

Methods
  elastobif  eb.trace, basis "chebyshev" and "legendre", eigen=False (the baselines compute no
             stability), for N over a list at fixed L (L = 5 for a, b as for the baselines,
             L = 14 for c) and with the automatic N, L at several tol.
             (a): from the straight plate at T0 = 0 to 6 with switch=True and at=[grid]; the
             AT points of the branch with Phi(0) > 0 are read (the run also traces the straight
             branch and the mirror branch: that is the whole run timed).
             (a, "restart"): eb_trace(diag.point(<the bent AT point at T0 = 3>), "T0", 6,
             switch=False, at=grid) with the automatic N, L: only the bent branch, the same
             work as the baselines; the StartPoint comes from an untimed run.
             (b): straight branch T0 0 -> 6, switch=False, the BP found on it.
             (c): straight branch S0 0 -> 8, switch=False, the BPs found on it.
  solve_bvp  baselines.bvp_trace / bvp_bp_T0 / bvp_bp_S0 over tol (= bc_tol).
             (a) two variants of the continuation guess: "fresh" (previous solution
             interpolated onto the 30-node starting mesh) and "reuse" (previous sol.x, sol.y).
  shooting   baselines.shoot_trace / shoot_bp_T0 / shoot_bp_S0 over rtol = atol (DOP853).

References for (a) (computed here, by a method other than the one measured):
  for the baselines: elastobif, Legendre N = 100, L = 8, tol = 1e-12;
  for elastobif:     shooting, DOP853 rtol = atol = 1e-13, L = 5, brentq xtol = 1e-15;
  the two are compared (and against solve_bvp at tol = 1e-10) and the difference is stored.

Timing: time.perf_counter around the whole call. elastobif: one cold run (includes building
and compiling the CasADi functions of each new (basis, N, L)), then the median of REPEATS warm
runs; the warm median is what is plotted. Baselines: median of REPEATS runs when one run takes
under 1 s, else one run. "time per point": total / 31 for (a) (per requested solution point;
elastobif's per-continuation-point time is stored too), total / 1 for (b) and total / 5 for (c)
(per branch point found).

Writes build/bench/work_precision.json and work_precision.png (make bench-publish
copies them to benchmarks/results/); prints a table.
``--plot-only`` redraws the PNG and the table from the stored JSON.
"""

from __future__ import annotations

import json
import logging
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import baselines as B  # noqa: E402
from _machine import machine_info, results_dir, without_bounds  # noqa: E402
import elastobif as eb  # noqa: E402

#: the continuation's cost, without the error bounds (see _machine.without_bounds)
eb_trace = without_bounds(eb)



class _Collect(logging.Handler):
    """Keeps elastobif's warnings (except the expected 'N, L fixed by the user' ones) per run."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages = []

    def emit(self, record):
        msg = record.getMessage()
        if "going on" not in msg:
            self.messages.append(msg)


EB_LOG = _Collect()
logging.getLogger("elastobif").addHandler(EB_LOG)
logging.getLogger("elastobif").propagate = False

T0_GRID = [round(3.0 + 0.1 * i, 10) for i in range(31)]
#: docs/model.md's values (12 decimals); the errors are measured against the full-precision roots of
#: the onset equation computed below (scipy Airy + brentq, nothing of elastobif), which agree
#: with these to < 5e-13.
T0C_MODEL = 2.891616200409
BP_C_MODEL = [0.515612146471, 3.119174977939, 4.733590332390, 6.095710550514, 7.315671019524]


def _exact_onsets():
    from scipy import optimize, special
    th = math.pi / 4
    k = 2 * math.sin(th) * math.cos(math.pi / 4 - th / 2)
    ai, aip, _, _ = special.airy(2 * 10.0 * math.cos(th))
    t0c = -aip / ai / k
    th = 2 * math.pi / 3
    k = 2 * math.sin(th) * math.cos(math.pi / 4 - th / 2)

    def f(S0):       # pole-free onset function k T0 Ai(c) + Ai'(c), c = 2 S0 cos theta_e
        ai, aip, _, _ = special.airy(2 * S0 * math.cos(th))
        return k * 0.25 * ai + aip
    g = np.linspace(0.0, 8.0, 801)
    fg = [f(x) for x in g]
    roots = [optimize.brentq(f, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps)
             for a, b, fa, fb in zip(g[:-1], g[1:], fg[:-1], fg[1:]) if fa * fb < 0]
    return float(t0c), roots


T0C, BP_C = _exact_onsets()
assert abs(T0C - T0C_MODEL) < 5e-13 and len(BP_C) == 5, (T0C, BP_C)
assert max(abs(a - b) for a, b in zip(BP_C, BP_C_MODEL)) < 5e-13, BP_C
SCENE_A = dict(T0=0.0, S0=10.0, theta_e=math.pi / 4)
SCENE_C = dict(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3)
L_AB, L_C = B.L_SCENE, B.L_BUCKLING
N_AB = [16, 20, 24, 28, 32, 40, 48, 56, 64]
N_C = [24, 32, 40, 48, 56, 64, 80, 96]
TOL_AUTO = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12]
REPEATS = 5          # elastobif warm runs; baselines under 1 s: 3 runs
EB_TOL_FIXED_N = 1e-12   # Newton tol for the fixed-N runs (the default 1e-10 leaves ~1e-11 in Phi(0))

BVP_TOL_A = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11]
BVP_TOL_A_REUSE = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
SHOOT_RTOL_A = [1e-4, 1e-6, 1e-8, 1e-10, 1e-12]
BVP_TOL_B = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11]
SHOOT_RTOL_B = [1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-13]
BVP_TOL_C = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
SHOOT_RTOL_C = [1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-13]
TIME_LIMIT = 20.0     # s, for the solve_bvp runs that can stall


# ----------------------------------------------------------------------------- machine

# ----------------------------------------------------------------------------- elastobif runs

def bent_at_points(diag):
    """{T0: Phi(0)} of the AT points with Phi(0) > 0 off the primary (straight) branch."""
    out = {}
    for s in diag.special:
        if s.kind == "AT" and s.branch != 0 and s.phi0 > 0:
            out[round(s.value, 10)] = s.phi0
    return out


def eb_work(work, basis, N, L, tol, start=None):
    """One elastobif run of ``work``; returns (values, n_continuation_points, diag)."""
    if work == "a":
        d = eb_trace(eb.Plate(**SCENE_A), "T0", 6.0, at=T0_GRID, switch=True, eigen=False,
                     basis=basis, N=N, L=L, tol=tol)
        return bent_at_points(d), d
    if work == "a_restart":
        d = eb_trace(start, "T0", 6.0, at=T0_GRID, switch=False, eigen=False, basis=basis, N=N, L=L,
                     tol=tol)
        vals = {round(s.value, 10): s.phi0 for s in d.special if s.kind == "AT"}
        vals[3.0] = float(start.profile[0]) if 3.0 not in vals else vals[3.0]
        return vals, d
    if work == "b":
        d = eb_trace(eb.Plate(**SCENE_A), "T0", 6.0, switch=False, eigen=False, basis=basis, N=N, L=L, tol=tol)
        return sorted(s.value for s in d.special if s.kind == "BP"), d
    if work == "c":
        d = eb_trace(eb.Plate(**SCENE_C), "S0", 8.0, switch=False, eigen=False, basis=basis, N=N, L=L, tol=tol)
        return sorted(s.value for s in d.special if s.kind == "BP"), d
    raise ValueError(work)


def timed_eb(work, basis, N, L, tol, start=None):
    """Cold run + median of REPEATS warm runs. Exceptions are recorded as failures."""
    EB_LOG.messages = []
    try:
        t = time.perf_counter()
        vals, d = eb_work(work, basis, N, L, tol, start)
        cold = time.perf_counter() - t
        warm = []
        for _ in range(REPEATS):
            t = time.perf_counter()
            vals, d = eb_work(work, basis, N, L, tol, start)
            warm.append(time.perf_counter() - t)
    except Exception as exc:     # noqa: BLE001 - a failed setting is a data point
        return {"values": None, "cold_s": None, "time": None, "message": f"{type(exc).__name__}: {exc}",
                "eb_warnings": sorted(set(EB_LOG.messages))}
    b = d.branches[0]
    return {"values": vals, "cold_s": cold, "time": statistics.median(warm), "warm_s": warm,
            "n_cont": sum(len(br) for br in d.branches), "N_used": sorted({br.N for br in d.branches}),
            "L_used": sorted({br.L for br in d.branches}),
            "end_reasons": [br.end_reason for br in d.branches],
            "message": "; ".join(sorted(set(EB_LOG.messages))), "eb_warnings": sorted(set(EB_LOG.messages)),
            "per_cont_point_s": statistics.median(warm) / sum(len(br) for br in d.branches),
            "error_discretisation": max(br.error_discretisation for br in d.branches),
            "N0": b.N, "L0": b.L}


def timed_baseline(fn, *args, **kw):
    r = fn(*args, **kw)
    times = [r["time"]]
    if r["time"] < 1.0:
        for _ in range(REPEATS - 1):
            times.append(fn(*args, **kw)["time"])
    r["time_runs"] = times
    r["time"] = statistics.median(times)
    return r


# ----------------------------------------------------------------------------- errors

def err_a(vals, ref):
    """max |Phi(0) - ref| over the grid; (error, n_found, success)."""
    if vals is None:
        return float("nan"), 0, False
    if isinstance(vals, dict):
        got = [vals.get(round(t, 10), float("nan")) for t in T0_GRID]
    else:
        got = list(vals)
    got = np.asarray(got, dtype=float)
    ok = np.isfinite(got)
    e = float(np.max(np.abs(got[ok] - ref[ok]))) if ok.any() else float("nan")
    return e, int(ok.sum()), bool(ok.all())


def err_bp(vals, exact):
    if vals is None:
        return float("nan"), 0, False
    v = np.asarray(sorted(vals), dtype=float)
    if len(v) != len(exact):
        # match each exact value to the nearest found one (for the record); failure anyway
        e = float(max(np.min(np.abs(v - x)) for x in exact)) if len(v) else float("nan")
        return e, len(v), False
    return float(np.max(np.abs(v - np.asarray(exact)))), len(v), True


# ----------------------------------------------------------------------------- main

def main():
    t_start = time.perf_counter()
    info = machine_info()
    print(f"machine: {info['cpu_model']}, {info['cpu_count']} cores, load {info['loadavg_at_start']}")
    points = []

    def add(work, method, setting, error, total, n_req, success, **extra):
        pp = total / n_req if (total is not None and n_req) else None
        rec = dict(work=work, method=method, setting=setting, error=error, total_s=total,
                   per_point_s=pp, n_points=n_req, success=bool(success))
        rec.update(extra)
        points.append(rec)
        e = f"{error:.2e}" if error == error else "nan"
        tt = f"{total:8.3f}" if total is not None else "     ---"
        ppt = f"{1e3 * pp:9.3f}" if pp is not None else "      ---"
        print(f"  ({work}) {method:22s} {setting:22s} err {e:>9s}  total {tt} s  {ppt} ms/pt  "
              f"{'ok' if success else 'FAIL ' + str(extra.get('message', ''))[:60]}", flush=True)

    # ---------------- references for (a)
    print("references for (a) ...", flush=True)
    t = time.perf_counter()
    d_ref = eb_trace(eb.Plate(**SCENE_A), "T0", 6.0, at=T0_GRID, switch=True, eigen=False,
                     basis="legendre", N=100, L=8.0, tol=1e-12)
    ref_eb_d = bent_at_points(d_ref)
    ref_eb = np.array([ref_eb_d[round(x, 10)] for x in T0_GRID])
    t_ref_eb = time.perf_counter() - t
    t = time.perf_counter()
    sh = B.shoot_trace(T0_GRID, 1e-13)
    # polish xtol to 1e-15 for the reference (shoot_trace uses xtol = rtol/100)
    ref_sh = np.array([B.optimize.brentq(lambda p: B._shoot_residual(p, T0, 10.0, math.pi / 4, 0.0, L_AB,
                                                                     1e-13, [0]),
                                         v - 1e-12, v + 1e-12, xtol=1e-15, rtol=4 * np.finfo(float).eps)
                       for T0, v in zip(T0_GRID, sh["phi0"])])
    t_ref_sh = time.perf_counter() - t
    bvp_ref = B.bvp_trace(T0_GRID, 1e-10)
    ref_bvp = np.array(bvp_ref["phi0"])
    d_eb_sh = float(np.max(np.abs(ref_eb - ref_sh)))
    d_eb_bvp = float(np.max(np.abs(ref_eb - ref_bvp)))
    d_c = eb_trace(eb.Plate(**SCENE_A), "T0", 6.0, at=T0_GRID, switch=True, eigen=False,
                   basis="chebyshev", N=100, L=8.0, tol=1e-12)
    cheb_ref = bent_at_points(d_c)
    d_eb_cheb = float(np.max(np.abs(ref_eb - np.array([cheb_ref[round(x, 10)] for x in T0_GRID]))))
    print(f"  elastobif Legendre N=100 L=8 ({t_ref_eb:.1f} s) vs shooting rtol=1e-13 L=5 ({t_ref_sh:.1f} s): "
          f"max diff {d_eb_sh:.2e}; vs solve_bvp tol=1e-10: {d_eb_bvp:.2e}; vs elastobif Chebyshev N=100 L=8: "
          f"{d_eb_cheb:.2e}", flush=True)
    refs = {"elastobif_legendre_N100_L8": ref_eb.tolist(), "shooting_rtol1e-13_L5": ref_sh.tolist(),
            "solve_bvp_tol1e-10_L5": ref_bvp.tolist(),
            "max_diff_eb_vs_shooting": d_eb_sh, "max_diff_eb_vs_solve_bvp": d_eb_bvp,
            "max_diff_eb_legendre_vs_chebyshev_N100": d_eb_cheb,
            "used": {"baselines": "elastobif_legendre_N100_L8", "elastobif": "shooting_rtol1e-13_L5"}}

    # ---------------- elastobif
    print("elastobif ...", flush=True)
    for basis in ("chebyshev", "legendre"):
        m = f"elastobif {basis[:4]}"
        for N in N_AB:
            r = timed_eb("a", basis, N, L_AB, EB_TOL_FIXED_N)
            e, n, ok = err_a(r["values"], ref_sh)
            add("a", m, f"N={N} L={L_AB:g}", e, r["time"], 31, ok and n == 31, N=N, L=L_AB,
                **{k: v for k, v in r.items() if k not in ("values", "time")})
        for tol in TOL_AUTO:
            r = timed_eb("a", basis, None, None, tol)
            e, n, ok = err_a(r["values"], ref_sh)
            add("a", m + " auto", f"tol={tol:.0e}", e, r["time"], 31, ok and n == 31, tol=tol,
                **{k: v for k, v in r.items() if k not in ("values", "time")})
        # restart from the bent point at T0 = 3 (StartPoint from an untimed run)
        for tol in TOL_AUTO:
            d0 = eb_trace(eb.Plate(**SCENE_A), "T0", 6.0, at=[3.0], switch=True, eigen=False, basis=basis,
                          tol=tol)
            lab = next(s.label for s in d0.special if s.kind == "AT" and s.branch != 0 and s.phi0 > 0)
            r = timed_eb("a_restart", basis, None, None, tol, start=d0.point(lab))
            e, n, ok = err_a(r["values"], ref_sh)
            add("a", m + " restart", f"tol={tol:.0e}", e, r["time"], 31, ok and n == 31, tol=tol,
                **{k: v for k, v in r.items() if k not in ("values", "time")})
        for N in N_AB:
            r = timed_eb("b", basis, N, L_AB, EB_TOL_FIXED_N)
            e, n, ok = err_bp(r["values"], [T0C])
            add("b", m, f"N={N} L={L_AB:g}", e, r["time"], 1, ok, N=N, L=L_AB,
                **{k: v for k, v in r.items() if k not in ("time",)})
        for tol in TOL_AUTO:
            r = timed_eb("b", basis, None, None, tol)
            e, n, ok = err_bp(r["values"], [T0C])
            add("b", m + " auto", f"tol={tol:.0e}", e, r["time"], 1, ok, tol=tol,
                **{k: v for k, v in r.items() if k not in ("time",)})
        for N in N_C:
            r = timed_eb("c", basis, N, L_C, EB_TOL_FIXED_N)
            e, n, ok = err_bp(r["values"], BP_C)
            add("c", m, f"N={N} L={L_C:g}", e, r["time"], 5, ok, N=N, L=L_C, n_found=n,
                **{k: v for k, v in r.items() if k not in ("time",)})
        for tol in TOL_AUTO:
            r = timed_eb("c", basis, None, None, tol)
            e, n, ok = err_bp(r["values"], BP_C)
            add("c", m + " auto", f"tol={tol:.0e}", e, r["time"], 5, ok, tol=tol, n_found=n,
                **{k: v for k, v in r.items() if k not in ("time",)})

    # ---------------- solve_bvp
    print("solve_bvp ...", flush=True)
    for mesh in ("fresh", "reuse"):
        for tol in (BVP_TOL_A if mesh == "fresh" else BVP_TOL_A_REUSE):
            r = timed_baseline(B.bvp_trace, T0_GRID, tol, mesh=mesh, time_limit=TIME_LIMIT)
            e, n, ok = err_a(r["phi0"], ref_eb)
            msgs = sorted({m_ for m_ in r["message"] if m_})
            add("a", f"solve_bvp {mesh}", f"tol={tol:.0e}", e, r["time"], 31, ok, tol=tol,
                max_nodes_used=max(r["nodes"]), statuses=sorted(set(r["status"])), message="; ".join(msgs),
                time_runs=r["time_runs"])
    for tol in BVP_TOL_B:
        r = timed_baseline(B.bvp_bp_T0, tol)
        e, n, ok = err_bp(r["values"] if r["success"] else None, [T0C])
        add("b", "solve_bvp", f"tol={tol:.0e}", e, r["time"], 1, ok, tol=tol, nodes=r["nodes"],
            message=r["message"] if not r["success"] else "", value=r["values"][0], time_runs=r["time_runs"])
    for tol in BVP_TOL_C:
        r = timed_baseline(B.bvp_bp_S0, tol, time_limit=TIME_LIMIT)
        e, n, ok = err_bp(r["values"], BP_C)
        add("c", "solve_bvp", f"tol={tol:.0e}", e, r["time"], 5, ok and r["success"], tol=tol, n_found=n,
            bvp_calls=r["bvp_calls"], bvp_failures=r["bvp_failures"], message=r["message"],
            values=r["values"], time_runs=r["time_runs"])

    # ---------------- shooting
    print("shooting ...", flush=True)
    for rtol in SHOOT_RTOL_A:
        r = timed_baseline(B.shoot_trace, T0_GRID, rtol)
        e, n, ok = err_a(r["phi0"], ref_eb)
        add("a", "shooting", f"rtol={rtol:.0e}", e, r["time"], 31, ok, rtol=rtol,
            ivp_calls=int(sum(r["ivp_calls"])), message="; ".join(sorted({m_ for m_ in r["message"] if m_})),
            time_runs=r["time_runs"])
    for rtol in SHOOT_RTOL_B:
        r = timed_baseline(B.shoot_bp_T0, rtol)
        e, n, ok = err_bp(r["values"] if r["success"] else None, [T0C])
        add("b", "shooting", f"rtol={rtol:.0e}", e, r["time"], 1, ok, rtol=rtol, ivp_calls=r["ivp_calls"],
            message=r["message"], time_runs=r["time_runs"])
    for rtol in SHOOT_RTOL_C:
        r = timed_baseline(B.shoot_bp_S0, rtol)
        e, n, ok = err_bp(r["values"], BP_C)
        add("c", "shooting", f"rtol={rtol:.0e}", e, r["time"], 5, ok, rtol=rtol, n_found=n,
            ivp_calls=r["ivp_calls"], values=r["values"], time_runs=r["time_runs"])

    # ---------------- speed ratios at equal accuracy
    def cheapest(work, method_prefix, target, exclude=()):
        c = [p for p in points if p["work"] == work and p["method"].startswith(method_prefix)
             and not any(p["method"].startswith(x) for x in exclude)
             and p["success"] and p["error"] == p["error"] and p["error"] <= target]
        return min(c, key=lambda p: p["per_point_s"]) if c else None

    ratios = {}
    for work in ("a", "b", "c"):
        for target in (1e-6, 1e-8, 1e-10):
            row = {}
            ebp = cheapest(work, "elastobif", target, exclude=("elastobif cheb restart", "elastobif lege restart"))
            ebr = cheapest(work, "elastobif", target)
            for name, pref in (("solve_bvp", "solve_bvp fresh" if work == "a" else "solve_bvp"),
                               ("solve_bvp_reuse", "solve_bvp reuse"), ("shooting", "shooting")):
                if name == "solve_bvp_reuse" and work != "a":
                    continue
                bp = cheapest(work, pref, target)
                row[name] = None
                if bp is not None and ebp is not None:
                    row[name] = {"ratio_time_per_point": bp["per_point_s"] / ebp["per_point_s"],
                                 "baseline": f"{bp['method']} {bp['setting']}", "baseline_error": bp["error"],
                                 "baseline_per_point_s": bp["per_point_s"],
                                 "elastobif": f"{ebp['method']} {ebp['setting']}", "elastobif_error": ebp["error"],
                                 "elastobif_per_point_s": ebp["per_point_s"]}
                    if work == "a" and ebr is not None:
                        row[name]["ratio_vs_best_elastobif_incl_restart"] = bp["per_point_s"] / ebr["per_point_s"]
                        row[name]["best_elastobif_incl_restart"] = f"{ebr['method']} {ebr['setting']}"
            ratios[f"{work}@{target:.0e}"] = row

    total_run = time.perf_counter() - t_start
    info["loadavg_at_end"] = list(os.getloadavg())
    out = {"machine": info, "total_run_s": total_run, "references_a": refs,
           "settings": {"T0_grid": T0_GRID, "T0c_exact": T0C, "bp_c_exact": BP_C, "T0c_model_md": T0C_MODEL,
                        "bp_c_model_md": BP_C_MODEL, "eb_newton_tol_fixed_N": EB_TOL_FIXED_N, "L_ab": L_AB, "L_c": L_C,
                        "repeats": REPEATS, "time_limit_s": TIME_LIMIT,
                        "time_per_point": "a: total/31 requested points; b: total/1; c: total/5 branch points",
                        "elastobif_timing": "median of warm runs after one cold run (cold_s stored)"},
           "points": points, "ratios": ratios}
    with open(results_dir() / "work_precision.json", "w") as f:
        json.dump(out, f, indent=1, default=float)
    plot(out)
    print_table(out)
    print(f"\ntotal run time {total_run:.0f} s; wrote {results_dir() / 'work_precision.json'} and work_precision.png")


def print_table(out):
    print("\n=== compact table: best (cheapest) setting per method reaching each error level, ms per point ===")
    levels = [1e-4, 1e-6, 1e-8, 1e-10, 1e-12]
    for work, title in (("a", "(a) bent branch, 31 points"), ("b", "(b) BP of the default scene"),
                        ("c", "(c) five buckling BPs")):
        print(f"\n{title}")
        print(f"  {'method':26s}" + "".join(f"{'<=' + format(l, '.0e'):>12s}" for l in levels) + f"{'best err':>11s}")
        methods = sorted({p["method"] for p in out["points"] if p["work"] == work})
        for m in methods:
            ps = [p for p in out["points"] if p["work"] == work and p["method"] == m]
            cells = []
            for l in levels:
                c = [p for p in ps if p["success"] and p["error"] == p["error"] and p["error"] <= l]
                cells.append(f"{1e3 * min(p['per_point_s'] for p in c):12.3f}" if c else f"{'-':>12s}")
            good = [p["error"] for p in ps if p["success"] and p["error"] == p["error"]]
            be = f"{min(good):11.1e}" if good else f"{'none':>11s}"
            nf = sum(not p["success"] for p in ps)
            print(f"  {m:26s}" + "".join(cells) + be + (f"   ({nf} failed settings)" if nf else ""))
    print("\n=== speed ratios (baseline time per point / elastobif time per point, cheapest settings) ===")
    for key, row in out["ratios"].items():
        for name, v in row.items():
            if v is None:
                print(f"  {key:10s} {name:16s} not reached by one of the two")
            else:
                extra = (f"  [vs incl. restart: {v['ratio_vs_best_elastobif_incl_restart']:.1f}x]"
                         if "ratio_vs_best_elastobif_incl_restart" in v else "")
                print(f"  {key:10s} {name:16s} {v['ratio_time_per_point']:8.1f}x   "
                      f"{v['baseline']} ({v['baseline_error']:.1e}) vs {v['elastobif']} ({v['elastobif_error']:.1e})"
                      + extra)


STYLE = {
    "elastobif cheb": dict(color="C0", marker="o", ls="-"),
    "elastobif lege": dict(color="C1", marker="s", ls="-"),
    "elastobif cheb auto": dict(color="C0", marker="*", ls=":", ms=9),
    "elastobif lege auto": dict(color="C1", marker="*", ls=":", ms=9),
    "elastobif cheb restart": dict(color="C0", marker="P", ls="-.", ms=7),
    "elastobif lege restart": dict(color="C1", marker="P", ls="-.", ms=7),
    "solve_bvp fresh": dict(color="C2", marker="^", ls="-"),
    "solve_bvp reuse": dict(color="C4", marker="v", ls="--"),
    "solve_bvp": dict(color="C2", marker="^", ls="-"),
    "shooting": dict(color="C3", marker="D", ls="-"),
}


def plot(out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.8))
    titles = {"a": "(a) bent branch, 31 values of T0 in [3, 6]\nerror = max |Phi(0) - ref|",
              "b": "(b) branch point, S0 = 10, theta_e = pi/4\nerror = |T0c - exact|, exact = 2.891616200409",
              "c": "(c) five BPs in S0 in [0, 8], T0 = 0.25, theta_e = 2pi/3\n"
                   "error = max of five (x: wrong number found / failed)"}
    xl = {"a": "time per solution point [s]", "b": "time per branch point [s]", "c": "time per branch point [s]"}
    floor = 1e-16
    for ax, work in zip(axes, "abc"):
        methods = []
        for p in out["points"]:
            if p["work"] == work and p["method"] not in methods:
                methods.append(p["method"])
        for m in methods:
            ps = [p for p in out["points"] if p["work"] == work and p["method"] == m and p["per_point_s"]]
            st = dict(STYLE.get(m, {}))
            # joined in the order of the sweep (N up, tol down), not sorted by time
            good = [p for p in ps if p["success"] and p["error"] == p["error"]]
            if good:
                ax.plot([p["per_point_s"] for p in good], [max(p["error"], floor) for p in good],
                        label=m, ms=st.pop("ms", 5), **st)
            bad = [p for p in ps if not p["success"]]
            if bad:
                y = [max(p["error"], floor) if p["error"] == p["error"] else 1.0 for p in bad]
                ax.plot([p["per_point_s"] for p in bad], y, ls="none", marker="x", ms=9, mew=2,
                        color=STYLE.get(m, {}).get("color", "k"),
                        label=f"{m}: failed" if not good else None)
        ax.set_xscale("log")
        from matplotlib.ticker import NullFormatter
        ax.xaxis.set_minor_formatter(NullFormatter())  # minor labels collide on short decades
        ax.set_yscale("log")
        ax.set_title(titles[work], fontsize=10)
        ax.set_xlabel(xl[work])
        ax.set_ylabel("error")
        ax.grid(True, which="major", alpha=0.4)
        ax.grid(True, which="minor", alpha=0.1)
        ax.legend(fontsize=7, loc="best")
    mi = out["machine"]
    fig.suptitle(f"elastobif work-precision vs solve_bvp and shooting — {mi['cpu_model']}, {mi['cpu_count']} cores, "
                 f"Python {mi['python']}, SciPy {mi['scipy']}, CasADi {mi['casadi']}, {mi['date'][:10]}  "
                 f"load {mi['loadavg_at_start'][0]:.1f}\n(x: failed setting; elastobif: warm median of {out['settings']['repeats']}"
                 f" after a cold run, eigen=False; baselines: median of 3 if < 1 s)", fontsize=10)
    fig.tight_layout()
    fig.savefig(results_dir() / "work_precision.png", dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    if "--plot-only" in sys.argv:        # redraw the PNG and the table from the stored JSON
        with open(results_dir() / "work_precision.json") as f:
            stored = json.load(f)
        plot(stored)
        print_table(stored)
    else:
        main()
