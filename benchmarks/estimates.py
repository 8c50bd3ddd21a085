"""Error bounds per stored point against the true error, and their cost (issue 11, item 3).

For the issue's cases and a seeded random set of parameter sets (``S0`` in [0, 40],
``theta_e`` in (0.05, pi - 0.05), ``T0`` in [0, 10], ``dtheta`` in [-0.4, 0.4]), each
a short trace at ``tol = 1e-10`` (no switching, with stability), every stored point is
solved again on a much finer discretisation (3x the degree, 1.6x the length) at its
parameter value and at its ``Phi(0)``; a second truth (3.5x, 1.8x) measures the first
one's uncertainty, and a point is compared only where the error exceeds 10 times
that uncertainty and 1e-13 (the others are counted, not compared). Written:
``build/bench/estimates.json`` -- per set, the ratios bound / true error (min, median,
max; at the sampled points and at all), and the time of the trace without and with
the bounds (cold: the refined discretisations compiled; warm: cached).

Run: ``PYTHONPATH=. python benchmarks/estimates.py [n_sets]``
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

import elastobif as eb
from elastobif.core.continuation import Continuation, ContinuationOptions
from elastobif.diagram import StartPoint
from elastobif.plate.model import COORDS
from elastobif.plate.problem import discretisation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

_transfer = sys.modules["elastobif.trace"]._transfer
TOL = 1e-10
LIMIT = 90          # seconds per set


def fine(b, i, n_mult, l_mult, fix):
    pl = b.plate_at(i)
    N = int(math.ceil(b.N * n_mult / 2) * 2)
    d = discretisation(b.basis, N, b.L * l_mult, "robin", 1e-12, b.coords)
    names = COORDS[b.coords]
    p = np.array([getattr(pl, n) for n in names])
    cn = Continuation(d.system, p, names.index(b.param), ContinuationOptions(tol=1e-13, eigen=False))
    y = np.append(_transfer(StartPoint(pl, b.profiles[i], b.basis, b.N, b.L), d), b.values[i])
    row = np.zeros(len(y))
    j = -1 if fix == "param" else 0
    row[j] = 1.0
    res = cn.correct(y, row, y[j], max_iter=40)
    return res.y if res.success else None


def compare(b):
    """Per point: (kind, sampled, bound_phi0, true_phi0, bound_param, true_param), None where not compared."""
    out = []
    for i in range(len(b)):
        a, a2 = fine(b, i, 3, 1.6, "param"), fine(b, i, 3.5, 1.8, "param")
        c, c2 = fine(b, i, 3, 1.6, "phi0"), fine(b, i, 3.5, 1.8, "phi0")
        ep = el = None
        if a is not None and a2 is not None:
            e, u = abs(a[0] - b.phi0[i]), abs(a[0] - a2[0])
            ep = e if (e > 10 * u and e > 1e-13) else None
        if c is not None and c2 is not None:
            e, u = abs(c[-1] - b.values[i]), abs(c[-1] - c2[-1])
            el = e if (e > 10 * u and e > 1e-13) else None
        out.append((b.kinds[i], bool(b.estimated[i]), float(b.error_phi0[i]), ep, float(b.error_param[i]), el))
    return out


def stats(r):
    r = [x for x in r if x is not None and math.isfinite(x)]
    if not r:
        return None
    return {"n": len(r), "min": float(np.min(r)), "median": float(np.median(r)), "max": float(np.max(r))}


def ratios(rows, sampled_only=False):
    rp = [bp / tp for k, s, bp, tp, bl, tl in rows if tp and (s or not sampled_only)]
    rl = [bl / tl for k, s, bp, tp, bl, tl in rows if tl and (s or not sampled_only)]
    return rp, rl


class _Timeout(Exception):
    pass


def _alarm(*_):
    raise _Timeout


def run_case(name, plate, param, stop, **kw):
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT)
    rec = {"name": name, "plate": {k: getattr(plate, k) for k in ("T0", "S0", "theta_e", "dtheta")},
           "param": param, "stop": stop}
    try:
        t = time.perf_counter()
        d1 = eb.trace(plate, param, stop, tol=TOL, switch=False, estimates=False, **kw)
        rec["t_plain"] = time.perf_counter() - t
        t = time.perf_counter()
        d = eb.trace(plate, param, stop, tol=TOL, switch=False, **kw)
        rec["t_bounds_cold"] = time.perf_counter() - t
        t = time.perf_counter()
        d = eb.trace(plate, param, stop, tol=TOL, switch=False, **kw)
        rec["t_bounds_warm"] = time.perf_counter() - t
        t = time.perf_counter()
        d1 = eb.trace(plate, param, stop, tol=TOL, switch=False, estimates=False, **kw)
        rec["t_plain"] = min(rec["t_plain"], time.perf_counter() - t)
        signal.alarm(0)
    except _Timeout:
        rec["error"] = f"trace took over {LIMIT} s"
        return rec
    except (RuntimeError, ValueError) as exc:
        signal.alarm(0)
        rec["error"] = str(exc)
        return rec
    b = d.branches[0]
    rows = compare(b)
    rp, rl = ratios(rows)
    sp, sl = ratios(rows, sampled_only=True)
    rec.update(N=int(b.N), L=float(b.L), points=len(b), sampled=int(sum(b.estimated)),
               end_reason=b.end_reason, flagged=len(b.flagged), notes=list(b.notes),
               compared_phi0=len(rp), compared_param=len(rl),
               ratio_phi0=stats(rp), ratio_param=stats(rl),
               ratio_phi0_sampled=stats(sp), ratio_param_sampled=stats(sl),
               below=int(sum(r < 1 for r in rp + rl)),
               tail_ratio=stats([max(b.error_truncation, b.error_discretisation) / tp
                                 for k, s, bp, tp, bl, tl in rows if tp]),
               special=[{"kind": k, "bound_param": bl, "true_param": tl} for k, s, bp, tp, bl, tl in rows if k])
    del d1
    return rec


def main(n_sets=20):
    cases = [run_case("issue: T0 = 8.5576 point", eb.Plate(T0=0.0, S0=15.13973, theta_e=0.691772,
                                                          dtheta=0.357486), "T0", 10.0, at=(8.5576,))]
    rng = np.random.default_rng(11)
    for j in range(n_sets):
        T0, S0 = rng.uniform(0, 10), rng.uniform(0, 40)
        th, dth = rng.uniform(0.05, math.pi - 0.05), rng.uniform(-0.4, 0.4)
        param = ("T0", "S0", "theta_e", "dtheta")[j % 4]
        try:
            pl = eb.Plate(T0=T0, S0=S0, theta_e=th, dtheta=dth)
        except ValueError as exc:
            cases.append({"name": f"random {j}", "error": str(exc)})
            continue
        v = getattr(pl, param)
        step = {"T0": 1.0, "S0": 2.0, "theta_e": 0.1, "dtheta": 0.05}[param]
        stop = v + step
        try:
            pl.with_param(param, stop)
        except ValueError:
            stop = v - step
        cases.append(run_case(f"random {j}", pl, param, stop, max_steps=30))
        c = cases[-1]
        print(c["name"], c.get("error") or (c["N"], c["points"], c["ratio_phi0"], c["ratio_param"],
                                            "plain %.3f cold %.3f warm %.3f" % (c["t_plain"], c["t_bounds_cold"],
                                                                                c["t_bounds_warm"])), flush=True)
    done = [c for c in cases if "error" not in c]
    allr = {"phi0": [], "param": []}
    for c in done:
        for key in ("phi0", "param"):
            s = c[f"ratio_{key}"]
            if s:
                allr[key] += [s["min"], s["max"]]
    summary = {
        "sets": len(cases), "completed": len(done),
        "ratio_phi0_min": min(allr["phi0"], default=None), "ratio_phi0_max": max(allr["phi0"], default=None),
        "ratio_param_min": min(allr["param"], default=None), "ratio_param_max": max(allr["param"], default=None),
        "median_of_medians_phi0": float(np.median([c["ratio_phi0"]["median"] for c in done if c["ratio_phi0"]])),
        "points_below_truth": int(sum(c["below"] for c in done)),
        "points_compared": int(sum(c["compared_phi0"] + c["compared_param"] for c in done)),
        "cost_warm": float(sum(c["t_bounds_warm"] for c in done) / sum(c["t_plain"] for c in done)),
        "cost_cold": float(sum(c["t_bounds_cold"] for c in done) / sum(c["t_plain"] for c in done)),
    }
    out = {"machine": machine_info(), "tol": TOL, "summary": summary, "cases": cases}
    (results_dir() / "estimates.json").write_text(json.dumps(out, indent=1, default=str) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
