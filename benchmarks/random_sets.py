"""Issue 11's random benchmark, checked against an independent solver.

A seeded set of parameter sets (``S0`` in [0, 60], ``theta_e`` in (0.05, pi - 0.05),
``T0`` in [0, 10], ``dtheta`` in [-0.4, 0.4]); each is traced over a window in one
parameter (``S0`` or ``T0``, alternately) with branch switching (``depth = 1``) at
``tol = 1e-10`` and ``estimates=True``, under a per-set time limit. Every stored
point is then compared with the truth of :mod:`_shooting` (shooting with DOP853 from
the linear Airy tail, *not* the package's collocation):

* ``Phi(0)`` at the stored parameter value, and the parameter at the stored ``Phi(0)``;
* a branch point on the straight plate: its located value against the root of the
  exact onset equation (MODEL.md's linear theory);
* a fold: its located value against the extremum of the true parameter along ``Phi(0)``.

Each truth is computed twice more (a farther start of the tail, a different DOP853
``rtol``): the spread is the truth's uncertainty. A point is compared only where that
uncertainty is below ``U_MAX`` (the others are counted); the ratio bound / true error
only where the true error is above ``10 * uncertainty`` and ``1e-13``.

Two phases, so that the (long) traces are kept: ``trace`` writes one archive per set
to ``build/bench/random_sets/`` and ``compare`` reads them.

Run: ``PYTHONPATH=. python benchmarks/random_sets.py [trace|compare|all] [n_sets] [--elements]``
Results: ``build/bench/random_sets.json`` and ``build/bench/random_sets.md``.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

TOL = 1e-10
LIMIT = 60            # seconds per set (trace)
SEED = 11011
N_SETS = 50
#: the truth is used only where its own uncertainty is below this
U_MAX = 1e-12


#: extra sets with ``dtheta = 0`` (drawn after the issue's): a uniform ``dtheta`` is
#: never 0, so without them no branch point (the straight plate's) and no switching
#: would be tested
N_SYMMETRIC = 10


def draw_sets(n=N_SETS, seed=SEED, n_sym=N_SYMMETRIC):
    """``n`` parameter sets in the issue's ranges (then ``n_sym`` more with ``dtheta = 0``),
    and a window per set in ``S0`` or ``T0`` (alternately): ``+-20 %`` around the drawn
    value, at least ``+-1`` (``S0``) or ``+-0.5`` (``T0``), clipped to the range. The
    trace starts at the lower edge."""
    rng = np.random.default_rng(seed)
    out = []
    for j in range(n + n_sym):
        T0, S0 = rng.uniform(0, 10), rng.uniform(0, 60)
        th, dth = rng.uniform(0.05, math.pi - 0.05), rng.uniform(-0.4, 0.4)
        if j >= n:
            dth = 0.0
        param = ("S0", "T0")[j % 2]
        v = {"S0": S0, "T0": T0}[param]
        top = {"S0": 60.0, "T0": 10.0}[param]
        w = max(0.2 * v, {"S0": 1.0, "T0": 0.5}[param])
        lo, hi = max(0.0, v - w), min(top, v + w)
        out.append({"set": j, "T0": float(T0), "S0": float(S0), "theta_e": float(th), "dtheta": float(dth),
                    "param": param, "lo": float(lo), "hi": float(hi)})
    return out


class _Timeout(Exception):
    pass


def _alarm(*_):
    raise _Timeout


def run_trace(s, outdir, elements=False):
    import elastobif as eb
    rec = dict(s)
    pl = eb.Plate(T0=s["T0"], S0=s["S0"], theta_e=s["theta_e"], dtheta=s["dtheta"]).with_param(s["param"], s["lo"])
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT)
    t = time.perf_counter()
    try:
        d = eb.trace(pl, s["param"], s["hi"], tol=TOL, switch=True, depth=1, estimates=True)
        signal.alarm(0)
    except _Timeout:
        rec.update(completed=False, error=f"time limit: trace took over {LIMIT} s", time=LIMIT)
        return rec
    except Exception as exc:          # noqa: BLE001 -- a benchmark records every failure
        signal.alarm(0)
        rec.update(completed=False, error=f"{type(exc).__name__}: {exc}", time=time.perf_counter() - t,
                   traceback=traceback.format_exc(limit=6))
        return rec
    rec["time"] = time.perf_counter() - t
    path = outdir / f"set_{s['set']:02d}.h5"
    d.save(path)
    rec["archive"] = str(path)
    rec["problems"] = d.problems()
    rec["branches"] = [{"N": int(b.N), "L": float(b.L), "points": len(b), "end_reason": b.end_reason,
                        "notes": list(b.notes), "flagged": len(b.flagged)} for b in d.branches]
    rec["resolution_ends"] = sum(1 for b in d.branches if b.end_reason.startswith("resolution")
                                 or "N would exceed" in b.end_reason)
    rec["N_max"] = max(int(b.N) for b in d.branches)
    rec["completed"] = True
    return rec


def phase_trace(n, elements=False):
    outdir = results_dir() / ("random_sets_elements" if elements else "random_sets")
    outdir.mkdir(parents=True, exist_ok=True)
    recs = []
    t0 = time.perf_counter()
    for s in draw_sets(n):
        r = run_trace(s, outdir, elements)
        recs.append(r)
        print(f"set {s['set']:2d} {s['param']} [{s['lo']:.4g}, {s['hi']:.4g}] T0={s['T0']:.4g} S0={s['S0']:.4g} "
              f"th={s['theta_e']:.4g} dth={s['dtheta']:.4g}: "
              + (f"{r['time']:.1f} s, {len(r['branches'])} branches, N_max {r['N_max']}, "
                 f"{len(r['problems'])} problems" if r["completed"] else r["error"]), flush=True)
        (outdir / "traces.json").write_text(json.dumps(recs, indent=1, default=str) + "\n")
    meta = {"machine": machine_info(), "tol": TOL, "limit": LIMIT, "seed": SEED,
            "wall": time.perf_counter() - t0, "loadavg_at_end": list(__import__("os").getloadavg())}
    (outdir / "traces.json").write_text(json.dumps({"meta": meta, "sets": recs}, indent=1, default=str) + "\n")
    return recs


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    phase = args[0] if args else "all"
    n = int(args[1]) if len(args) > 1 else N_SETS
    el = "--elements" in sys.argv
    if phase in ("trace", "all"):
        phase_trace(n, el)
    if phase in ("compare", "all"):
        phase_compare(el)
