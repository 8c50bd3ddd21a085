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
U_MAX = 2e-12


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



# -- the comparison with the independent solver ------------------------------------

#: points compared per set at most (every special point, the rest evenly spread)
MAX_POINTS = 24
VARIANTS = None     # _shooting.truth default: (rtol, decay) = (3e-14, 30), (3e-14, 45), (1e-13, 30)


def pick_points(d, cap=MAX_POINTS):
    """``(branch, index)`` of the points to compare: every special point, then the
    others evenly over the diagram up to ``cap`` in all; straight-plate points
    (``Phi`` identically 0) are exact on any mesh and are counted, not picked."""
    special, rest, straight = [], [], 0
    for j, b in enumerate(d.branches):
        for i in range(len(b)):
            if not np.any(b.profiles[i]):
                straight += 1
                if b.kinds[i] == "BP":
                    special.append((j, i))
                continue
            (special if b.kinds[i] in ("BP", "LP") else rest).append((j, i))
    room = max(cap - len(special), 0)
    if len(rest) > room:
        rest = [rest[k] for k in np.unique(np.linspace(0, len(rest) - 1, room).round().astype(int))]
    return sorted(special + rest), straight


def tail_point(b, i, level=1e-4):
    """``(S, Phi(S))`` of the stored point on its linear tail, for the amplitude's
    start: the farthest node past the turning point (``S + c > 2``) where ``|Phi|`` is
    still above ``level`` times its maximum (farther out the stored values are at the
    collocation's rounding, nearer in ``Phi`` may be nonlinear); ``None`` if none."""
    from _shooting import ccoef
    pl = b.plate_at(i)
    x = np.asarray(b.profiles[i], dtype=float)
    S = np.asarray(b.S, dtype=float)
    c = pl.S0 * ccoef(pl.S0, pl.theta_e, pl.dtheta) / math.cos(x[0])
    ok = np.nonzero((np.abs(x) >= level * np.abs(x).max()) & (S + c > 2.0))[0]
    if not len(ok):
        return None
    k = ok[np.argmax(S[ok])]
    return float(S[k]), float(x[k])


def compare_point(b, i):
    """The stored point ``i`` of branch ``b`` against the truth: a dict of true
    errors, their uncertainties and the stored bounds."""
    import _shooting as sh
    q = b.param
    pl = b.plate_at(i)
    plate = (pl.T0, pl.S0, pl.theta_e, pl.dtheta)
    v, p, kind = float(b.values[i]), float(b.phi0[i]), b.kinds[i]
    tail = tail_point(b, i)
    r = {"branch_N": int(b.N), "kind": kind, "value": v, "phi0": p,
         "bound_phi0": float(b.error_phi0[i]), "bound_param": float(b.error_param[i]),
         "estimated": bool(b.estimated[i]), "flags": b.flags[i]}
    t = time.perf_counter()
    try:
        if kind == "BP":
            if pl.dtheta == 0.0 and abs(p) < 1e-6:
                tv = sh.onset_root(pl.T0, pl.S0, pl.theta_e, q, v)
                r.update(true_special=tv, err_special=abs(v - tv), unc_special=0.0, how="onset root")
            else:
                r["skip"] = "branch point off the straight plate: no truth"
        elif kind == "LP":
            tv, u = sh.truth("fold", plate, q, v, p, tail)
            r.update(true_special=tv, err_special=abs(v - tv), unc_special=u, how="fold of the shooting")
        else:
            try:
                tv, u = sh.truth("phi0", plate, q, v, p, tail)
                r.update(true_phi0=tv, err_phi0=abs(p - tv), unc_phi0=u)
            except (ArithmeticError, ValueError) as exc:
                r["fail_phi0"] = str(exc)
            try:
                tv, u = sh.truth("param", plate, q, v, p, tail)
                r.update(true_param=tv, err_param=abs(v - tv), unc_param=u)
            except (ArithmeticError, ValueError) as exc:
                r["fail_param"] = str(exc)
    except (ArithmeticError, ValueError) as exc:
        r["fail"] = f"{type(exc).__name__}: {exc}"
    r["time"] = time.perf_counter() - t
    return r


def point_error(r):
    """A point's true error as a point of the diagram and its uncertainty: for a
    special point, of its located value; otherwise the smaller of the two (as
    ``Branch.errors``); ``(None, None)`` where no truth is usable."""
    if "err_special" in r:
        return (r["err_special"], r["unc_special"]) if r["unc_special"] <= U_MAX else (None, None)
    cand = [(r[f"err_{k}"], r[f"unc_{k}"]) for k in ("phi0", "param")
            if f"err_{k}" in r and r[f"unc_{k}"] <= U_MAX]
    return min(cand) if cand else (None, None)


def ratios(r):
    """bound / true error where the true error is measurable (above 10 times the
    truth's uncertainty and 1e-13)."""
    out = []
    pairs = [("special", "bound_param")] if "err_special" in r else [("phi0", "bound_phi0"), ("param", "bound_param")]
    for k, bk in pairs:
        if f"err_{k}" not in r:
            continue
        e, u = r[f"err_{k}"], r[f"unc_{k}"]
        if u <= U_MAX and e > max(10 * u, 1e-13) and math.isfinite(r[bk]):
            out.append(r[bk] / e)
    return out


def phase_compare(elements=False, deadline=None):
    import elastobif as eb
    outdir = results_dir() / ("random_sets_elements" if elements else "random_sets")
    traces = json.loads((outdir / "traces.json").read_text())
    sets, meta = traces["sets"], traces["meta"]
    t0 = time.perf_counter()
    for s in sets:
        if not s.get("completed"):
            continue
        if deadline is not None and time.time() > deadline:
            s["compare"] = "not compared: out of time"
            continue
        d = eb.load(s["archive"])
        picks, straight = pick_points(d)
        s["points_total"] = sum(len(b) for b in d.branches)
        s["points_straight"] = straight
        rows = []
        for j, i in picks:
            r = compare_point(d.branches[j], i)
            r["branch"], r["index"] = j, i
            rows.append(r)
        s["points"] = rows
        errs = [point_error(r) for r in rows]
        ok = [e for e, u in errs if e is not None]
        s["compared"] = len(ok)
        s["excluded"] = len(rows) - len(ok)
        s["worst_error"] = max(ok, default=None)
        s["worst_phi0"] = max((r["err_phi0"] for r in rows if "err_phi0" in r and r["unc_phi0"] <= U_MAX),
                              default=None)
        s["worst_param"] = max((r.get("err_param", r.get("err_special")) for r in rows
                                if ("err_param" in r and r["unc_param"] <= U_MAX)
                                or ("err_special" in r and r["unc_special"] <= U_MAX)), default=None)
        s["worst_unc"] = max((r[k] for r in rows for k in ("unc_phi0", "unc_param", "unc_special") if k in r),
                             default=None)
        rr = [x for r in rows for x in ratios(r)]
        s["ratio_min"] = min(rr, default=None)
        s["ratio_max"] = max(rr, default=None)
        s["ratio_n"] = len(rr)
        s["below_truth"] = sum(1 for x in rr if x < 1)
        s["compare_time"] = sum(r["time"] for r in rows)
        print(f"set {s['set']:2d}: {len(rows)} points ({s['points_total']} stored, {straight} straight), "
              f"worst {s['worst_error']}, ratio [{s['ratio_min']}, {s['ratio_max']}] "
              f"excluded {s['excluded']}, {s['compare_time']:.1f} s", flush=True)
        (outdir / "compare.json").write_text(json.dumps({"meta": meta, "sets": sets}, indent=1, default=str))
    meta["compare_wall"] = time.perf_counter() - t0
    meta["loadavg_after_compare"] = list(__import__("os").getloadavg())
    out = {"meta": meta, "summary": summarise(sets), "sets": sets}
    name = "random_sets_elements" if elements else "random_sets"
    (results_dir() / f"{name}.json").write_text(json.dumps(out, indent=1, default=str) + "\n")
    (results_dir() / f"{name}.md").write_text(table(out))
    print(table(out))
    return out


def _failing(s):
    """Why set ``s`` misses the target ("" if it does not)."""
    why = []
    if not s.get("completed"):
        return s.get("error", "did not complete")
    if s.get("resolution_ends"):
        why.append(f"{s['resolution_ends']} branch(es) ended for lack of resolution")
    early = [b["end_reason"] for b in s["branches"] if b["end_reason"] and not b["end_reason"].startswith(
        ("stop", "window", "phi0_max", "reached known branch point", "closed loop", "reached branch point"))
        and not b["end_reason"].startswith("resolution")]
    if early:
        why.append(f"{len(early)} branch(es) ended early: {early[0]}")
    if s.get("worst_error") is not None and s["worst_error"] > TOL:
        why.append(f"true error {s['worst_error']:.2g} > {TOL:g}")
    return "; ".join(why)


def summarise(sets):
    done = [s for s in sets if s.get("completed")]
    comp = [s for s in done if "points" in s]
    rr = [(s["ratio_min"], s["ratio_max"]) for s in comp if s.get("ratio_n")]
    return {
        "sets": len(sets), "completed": len(done),
        "meeting_target": sum(1 for s in sets if not _failing(s)),
        "resolution_ends": sum(s.get("resolution_ends", 0) for s in done),
        "sets_with_resolution_ends": sum(1 for s in done if s.get("resolution_ends")),
        "N_over_400_or_no_start": sum(1 for s in sets if not s.get("completed")),
        "points_compared": sum(s["compared"] for s in comp),
        "points_excluded": sum(s["excluded"] for s in comp),
        "worst_error": max((s["worst_error"] for s in comp if s["worst_error"] is not None), default=None),
        "worst_phi0": max((s["worst_phi0"] for s in comp if s["worst_phi0"] is not None), default=None),
        "worst_param": max((s["worst_param"] for s in comp if s["worst_param"] is not None), default=None),
        "worst_truth_uncertainty": max((s["worst_unc"] for s in comp if s["worst_unc"] is not None), default=None),
        "ratio_min": min((a for a, b in rr), default=None), "ratio_max": max((b for a, b in rr), default=None),
        "ratio_points": sum(s["ratio_n"] for s in comp),
        "points_bound_below_truth": sum(s["below_truth"] for s in comp),
        "trace_time": sum(s.get("time", 0.0) for s in sets),
    }


def _g(x, f="{:.2g}"):
    return "-" if x is None else f.format(x)


def table(out):
    sm = out["summary"]
    lines = [f"# Random benchmark (issue 11), tol = {TOL:g}, seed {SEED}", "",
             f"commit {out['meta']['machine'].get('git_commit')}, {out['meta']['machine']['date']}, "
             f"load {out['meta']['machine']['loadavg_at_start']} -> {out['meta'].get('loadavg_after_compare')}", "",
             "| set | param | window | T0 | S0 | theta_e | dtheta | done | time s | branches | N max | "
             "early ends | compared (excl.) | worst err | worst Phi(0) | worst param | bound/true min | max | why not |",
             "|" + "---|" * 20]
    for s in out["sets"]:
        lines.append("| " + " | ".join([
            str(s["set"]), s["param"], f"[{s['lo']:.4g}, {s['hi']:.4g}]", f"{s['T0']:.4g}", f"{s['S0']:.4g}",
            f"{s['theta_e']:.4g}", f"{s['dtheta']:.4g}", "yes" if s.get("completed") else "NO",
            _g(s.get("time"), "{:.1f}"), str(len(s.get("branches", []))), str(s.get("N_max", "-")),
            str(sum(1 for b in s.get("branches", []) if b["end_reason"] and not b["end_reason"].startswith(
                ("stop", "window", "phi0_max", "reached known branch point", "closed loop", "reached branch point"))))
            if s.get("completed") else "-",
            f"{s.get('compared', '-')} ({s.get('excluded', '-')})", _g(s.get("worst_error")),
            _g(s.get("worst_phi0")), _g(s.get("worst_param")), _g(s.get("ratio_min")), _g(s.get("ratio_max")),
            _failing(s).replace("|", "/")[:160]]) + " |")
    lines += ["", "## Summary", ""] + [f"- {k}: {_g(v) if isinstance(v, float) else v}" for k, v in sm.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    phase = args[0] if args else "all"
    n = int(args[1]) if len(args) > 1 else N_SETS
    el = "--elements" in sys.argv
    if phase in ("trace", "all"):
        phase_trace(n, el)
    if phase in ("compare", "all"):
        phase_compare(el)
