"""Issue 11's random benchmark, checked against an independent solver.

A seeded set of 50 parameter sets (``S0`` in [0, 60], ``theta_e`` in (0.05, pi - 0.05),
``T0`` in [0, 10], ``dtheta`` in [-0.4, 0.4]), and 10 more with ``dtheta = 0`` (a
uniform ``dtheta`` is never 0: no branch point, no switching, would be tested
without them); each is traced over a window in one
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

Phases: ``trace`` writes one archive per set to ``build/bench/random_sets/``,
``compare`` reads them (resuming an interrupted compare; ``RANDOM_SETS_MAX_POINTS``
points per set at most, default 16), ``report`` writes the table again. With
``--elements`` the sets whose window ``choose_discretisation`` gives to spectral
elements are traced on ``PlateElements`` by a loop of this file (primary branch,
no switching, no bounds, no stability: the elements are not in ``eb.trace`` yet),
to ``build/bench/random_sets_elements*``.

Run: ``PYTHONPATH=. python benchmarks/random_sets.py [trace|compare|report|all] [n_sets] [--elements]``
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
#: seconds per set (trace); 60 until 2026-12-21, when the element residual in extended
#: precision brought the long buckled sets (32, 38) from 210 to 290 s to 75 to 80 s
LIMIT = int(__import__("os").environ.get("RANDOM_SETS_LIMIT", 300))
LIMIT_ELEMENTS = 150  # the same for the elements prototype (no stability there)
#: seconds for one point's truth (compare): the shooting from the Airy tail can take
#: minutes on strongly bent states (set 0's branch to |Phi(0)| = 1.26 at S0 ~ 30)
LIMIT_POINT = int(__import__("os").environ.get("RANDOM_SETS_POINT_LIMIT", 90))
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
    trace starts at the window's middle and goes both ways (``eb.trace`` covers as much
    behind its start as ahead), to its edges."""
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


def run_trace(s, outdir):
    import elastobif as eb
    rec = dict(s)
    # from the middle of the window: eb.trace goes both ways, to the stop and as far
    # behind the start, so that it covers [lo, hi] and no more (until 2026-12-15 20:10
    # the trace started at lo and covered [2 lo - hi, hi], twice the window)
    mid = 0.5 * (s["lo"] + s["hi"])
    pl = eb.Plate(T0=s["T0"], S0=s["S0"], theta_e=s["theta_e"], dtheta=s["dtheta"]).with_param(s["param"], mid)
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


def run_trace_elements(s, outdir):
    """The elements prototype (``elastobif.plate.problem.choose_discretisation``,
    ``PlateElements``) on the set's window, *outside* ``eb.trace`` (not wired in yet):
    the primary branch only (no switching, no error bounds), re-meshed as
    benchmarks/elements.py does when a segment ends for resolution. A set where the
    choice is the global basis is left to the main run."""
    import pickle

    import elastobif as eb
    from elastobif.core.continuation import Continuation, ContinuationOptions
    from elastobif.plate.model import COORDS, c_coefficient, torque_slope
    from elastobif.plate.problem import (PlateElements, choose_discretisation, element_breaks,
                                         split_unresolved, transfer)
    from elastobif.trace import _back_edge, _window_scales

    rec = dict(s)
    param = s["param"]
    pl = eb.Plate(T0=s["T0"], S0=s["S0"], theta_e=s["theta_e"], dtheta=s["dtheta"]).with_param(param, s["lo"])
    c_min, c_max, kappa = _window_scales(pl, param, s["lo"], s["hi"], 0.0)
    choice = choose_discretisation(c_min, c_max, TOL, "chebyshev", kappa=kappa)
    rec["choice"] = choice[0]
    if choice[0] == "global":
        rec.update(completed=False, error="global basis chosen (as in the main run)", skipped=True)
        return rec
    names = COORDS["plate"]
    k = names.index(param)
    pvec = np.array([getattr(pl, nm) for nm in names])
    # without stability: the truth compared is the solution's (and the elements' count is
    # benchmarks/elements.py's subject)
    opts = ContinuationOptions(tol=TOL, eigen=False, phi0_max=1.5, ds_max=(s["hi"] - s["lo"]) / 25)
    back = _back_edge(pl, param, s["lo"], s["hi"])
    lo, hi = min(back, s["hi"]), max(back, s["hi"])

    def mesh(v, phi0, L=None):
        q = pl.with_param(param, v)
        cs = [c_coefficient(q.S0, q.theta_e, q.dtheta, x) for x in (0.0, phi0, phi0 + math.copysign(0.15, phi0 or 1))]
        kap = max(0.0, max(-float(torque_slope(q.T0, q.theta_e, q.dtheta, x)) for x in (0.0, phi0)))
        ch = choose_discretisation(min(cs + [c_min]), max(cs + [c_max]), TOL, "chebyshev", kappa=kap)
        Ln = ch[2] if ch[0] == "elements" else ch[2]
        if L is not None:
            Ln = max(Ln, L)
        lo_c = min(cs + [c_min])
        return PlateElements("chebyshev", 16, element_breaks(lo_c, max(cs + [c_max]), Ln, kappa=1.5 * kap + 1.0),
                             tol=TOL)

    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT_ELEMENTS)
    t = time.perf_counter()
    segments = []
    try:
        disc = PlateElements("chebyshev", 16, choice[1], tol=TOL)
        cn = Continuation(disc.system, pvec, k, opts)
        # (core.driver.start_points polishes with a dense Newton: not for a sparse system
        # yet). The guess: the main run's first point where it has one, else Phi = 0
        x0 = np.zeros(disc.N + 1)
        main = results_dir() / "random_sets" / f"set_{s['set']:02d}.h5"
        if main.exists():
            from elastobif.core.basis import cached_basis
            b0 = eb.load(main).branches[0]
            x0 = cached_basis(b0.basis, int(b0.N), float(b0.L)).interpolate(
                b0.profiles[0], np.minimum(disc.basis.S, b0.L))
            rec["start_guess"] = "main run's first point"
        y0 = np.append(x0, s["lo"])
        row = np.zeros(len(y0))
        row[-1] = 1.0
        from elastobif.core.newton import newton
        r0 = newton(cn._bordered(row, s["lo"]), y0, TOL, 60, check=cn._check, damped=True, sparse=True)
        if not r0.success:
            raise RuntimeError(f"no solution at the start: {r0.message}")
        t0 = row.copy()
        res = cn.run(cn.initial_point(r0.y, t0), lo, hi, s["hi"])
        while True:
            segments.append((disc, res))
            if not res.end_reason.startswith("resolution") or len(segments) >= 12:
                break
            last = res.points[-1]
            if "tail" in res.end_reason:
                new = PlateElements("chebyshev", 16, split_unresolved(disc, last.y[:-1], TOL), tol=TOL)
            else:
                new = mesh(last.lam, float(last.y[0]), disc.L)
            y, tt = transfer(disc, new, last.y), transfer(disc, new, last.t)
            tt /= np.linalg.norm(tt)
            disc = new
            cn = Continuation(disc.system, pvec, k, opts)
            res = cn.run(cn.initial_point(y, tt), lo, hi, s["hi"])
        signal.alarm(0)
    except _Timeout:
        rec.update(completed=False, error=f"time limit: over {LIMIT_ELEMENTS} s ({len(segments)} segments)",
                   time=LIMIT_ELEMENTS)
        return rec
    except Exception as exc:          # noqa: BLE001
        signal.alarm(0)
        rec.update(completed=False, error=f"{type(exc).__name__}: {exc}", time=time.perf_counter() - t,
                   traceback=traceback.format_exc(limit=6))
        return rec
    rec["time"] = time.perf_counter() - t
    d = eb.Diagram()
    for disc, res in segments:
        b = eb.Branch(param=param, basis="chebyshev", N=disc.N, L=disc.L, tol=TOL, fixed=pl.as_dict(),
                      S=disc.basis.S.copy())
        b.fixed[param] = s["lo"]
        for q in res.points:
            b.append(q.lam, q.y[:-1], q.n_unstable, q.eigs if q.eigs is not None else [], q.kind, float("nan"),
                     ",".join(x for x in (q.note and "unresolved", q.stability_note and "stability") if x))
        b.end_reason = res.end_reason
        b.notes = list(res.notes)
        d.branches.append(b)
    path = outdir / f"set_{s['set']:02d}.pkl"
    path.write_bytes(pickle.dumps(d))
    rec["archive"] = str(path)
    rec["problems"] = d.problems()
    rec["branches"] = [{"N": int(b.N), "L": float(b.L), "points": len(b), "end_reason": b.end_reason,
                        "notes": list(b.notes), "flagged": len(b.flagged), "K": disc.basis.K}
                       for b, (disc, _) in zip(d.branches, segments)]
    # a segment that ends for resolution and goes on re-meshed is not an end of the branch
    rec["resolution_ends"] = int(segments[-1][1].end_reason.startswith("resolution"))
    rec["N_max"] = max(int(b.N) for b in d.branches)
    rec["completed"] = True
    return rec


def _load(path):
    import pickle

    import elastobif as eb
    return pickle.loads(Path(path).read_bytes()) if str(path).endswith(".pkl") else eb.load(path)


def phase_trace(n, elements=False):
    outdir = results_dir() / ("random_sets_elements" if elements else "random_sets")
    outdir.mkdir(parents=True, exist_ok=True)
    recs = []
    t0 = time.perf_counter()
    for s in draw_sets(n):
        r = run_trace_elements(s, outdir) if elements else run_trace(s, outdir)
        recs.append(r)
        print(f"set {s['set']:2d} {s['param']} [{s['lo']:.4g}, {s['hi']:.4g}] T0={s['T0']:.4g} S0={s['S0']:.4g} "
              f"th={s['theta_e']:.4g} dth={s['dtheta']:.4g}: "
              + (f"{r['time']:.1f} s, {len(r['branches'])} branches/segments, N_max {r['N_max']}, "
                 f"{len(r['problems'])} problems" if r["completed"] else r["error"]), flush=True)
        (outdir / "traces.json").write_text(json.dumps(recs, indent=1, default=str) + "\n")
    meta = {"machine": machine_info(), "tol": TOL, "limit": LIMIT, "seed": SEED,
            "wall": time.perf_counter() - t0, "loadavg_at_end": list(__import__("os").getloadavg())}
    (outdir / "traces.json").write_text(json.dumps({"meta": meta, "sets": recs}, indent=1, default=str) + "\n")
    return recs



# -- the comparison with the independent solver ------------------------------------

#: points compared per set at most (every special point, the rest evenly spread)
MAX_POINTS = int(__import__("os").environ.get("RANDOM_SETS_MAX_POINTS", 16))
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


#: a truth of ``Phi(0)`` farther than this from the stored point is checked by
#: continuing the truth from the branch's last point that agreed (see ``continued_truth``)
SUSPECT = 1e-6
#: the continued truth's largest step in the parameter
CONT_STEP = 0.04


def continued_truth(plate, q, prev, v, p_prev, deadline):
    """The truth of ``Phi(0)`` at ``q = v``, continued in ``q`` from the branch's last
    compared point that agreed with its direct truth (``prev = (value, tail)``,
    ``p_prev`` its ``Phi(0)``): steps of at most ``CONT_STEP``, each Newton started
    from the secant predictor of ``(Phi(0), a)``, and a step whose ``Phi(0)`` lands
    farther from the predictor than a tenth of the step's change (or 1e-6) is halved.
    On strongly oscillatory branches (set 10: 14 unstable eigenvalues, ``S + c < 0``
    over 28 of the 39 units of the domain) the shooting from a guess can land on
    another solution at the same parameter; the continued one stays on the stored
    point's branch, or fails. Returns ``(truth, uncertainty)`` or raises."""
    import _shooting as sh
    T0, S0, th, dth = plate
    v0, tail = prev

    def solve(w, p, a, rtol=sh.RTOL):
        """``(Phi(0), a, dPhi(0)/dq, da/dq)`` at ``q = w``: the tangent from the
        shooting's own Jacobian, ``[F_a F_p] (da, dp) = -F_q``."""
        args = {"T0": T0, "S0": S0, q: w}
        p, a, shooter = sh.solve_phi0(args["T0"], args["S0"], th, dth, p, q, rtol=rtol, a_guess=a,
                                      tail=tail if a is None else None)
        _, Fa, Fp, Fq = shooter.residual(a, p)
        da, dp = np.linalg.solve(np.column_stack((Fa, Fp)), -Fq)
        return p, a, float(dp), float(da)

    p, a, dp, da = solve(v0, p_prev, None)
    w, h = v0, math.copysign(min(CONT_STEP, abs(v - v0)), v - v0)
    while abs(v - w) > 0:
        if time.perf_counter() > deadline:
            raise ArithmeticError(f"continued truth: out of time at {q} = {w:.8g}")
        h = math.copysign(min(abs(h), abs(v - w)), v - w)
        pp, ap = p + dp * h, a + da * h          # Euler predictor
        try:
            pn, an, dpn, dan = solve(w + h, pp, ap)
            ok = abs(pn - pp) <= max(0.1 * abs(pn - p), 1e-6)
        except (ArithmeticError, np.linalg.LinAlgError):
            ok = False
        if not ok:
            h /= 2
            if abs(h) < 1e-4:
                raise ArithmeticError(f"continued truth: the step fell below 1e-4 at {q} = {w:.8g}")
            continue
        w, p, a, dp, da = w + h, pn, an, dpn, dan
        h *= 1.5
    p2 = solve(v, p, a, rtol=1e-13)[0]
    return p, abs(p2 - p)


def compare_point(b, i, prev=None):
    """The stored point ``i`` of branch ``b`` against the truth: a dict of true
    errors, their uncertainties and the stored bounds. ``prev``: ``(value, tail,
    phi0)`` of the branch's last compared point that agreed with its truth, for
    :func:`continued_truth`."""
    import _shooting as sh
    q = b.param
    pl = b.plate_at(i)
    plate = (pl.T0, pl.S0, pl.theta_e, pl.dtheta)
    v, p, kind = float(b.values[i]), float(b.phi0[i]), b.kinds[i]
    tail = tail_point(b, i)
    r = {"branch_N": int(b.N), "kind": kind, "value": v, "phi0": p,
         "bound_phi0": float(b.error_phi0[i]), "bound_param": float(b.error_param[i]),
         "bound_point": float(b.errors[i]), "estimated": bool(b.estimated[i]), "flags": b.flags[i]}
    t = time.perf_counter()
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT_POINT)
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
            if r.get("err_phi0", 0.0) > SUSPECT and prev is not None:
                # another solution at the same parameter, or a wrong stored point:
                # the truth continued along the branch decides, or the point is excluded
                r["direct_phi0"] = r.pop("true_phi0")
                r.pop("err_phi0"), r.pop("unc_phi0")
                try:
                    tv, u = continued_truth(plate, q, prev[:2], v, prev[2], t + LIMIT_POINT - 5)
                    r.update(true_phi0=tv, err_phi0=abs(p - tv), unc_phi0=u, how="continued from "
                             f"{q} = {prev[0]:.10g}")
                except (ArithmeticError, ValueError) as exc:
                    r["fail_phi0"] = (f"truth ambiguous: the direct shooting lands {abs(p - r['direct_phi0']):.2g} "
                                      f"away and its continuation failed ({exc})")
            try:
                tv, u = sh.truth("param", plate, q, v, p, tail)
                r.update(true_param=tv, err_param=abs(v - tv), unc_param=u)
            except (ArithmeticError, ValueError) as exc:
                r["fail_param"] = str(exc)
    except (ArithmeticError, ValueError) as exc:
        r["fail"] = f"{type(exc).__name__}: {exc}"
    except _Timeout:
        r["fail"] = f"time limit: the truth took over {LIMIT_POINT} s"
    finally:
        signal.alarm(0)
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


def _measurable(e, u):
    return e is not None and u is not None and u <= U_MAX and e > max(10 * u, 1e-13)


def ratios(r):
    """``{"phi0": ..., "param": ..., "point": ...}``: bound / true error where the true
    error is measurable (above 10 times the truth's uncertainty and 1e-13); "point" is
    ``Branch.errors`` against :func:`point_error`."""
    out = {}
    if "err_special" in r:
        if _measurable(r["err_special"], r["unc_special"]) and math.isfinite(r["bound_param"]):
            out["param"] = out["point"] = r["bound_param"] / r["err_special"]
        return out
    for k in ("phi0", "param"):
        b = r[f"bound_{k}"]
        if f"err_{k}" in r and _measurable(r[f"err_{k}"], r[f"unc_{k}"]) and math.isfinite(b):
            out[k] = b / r[f"err_{k}"]
    e, u = point_error(r)
    # only where both truths are usable: with one of them uncertain the smaller error
    # is not known, and the one left is an upper estimate of the point's error (set 20,
    # 2026-12-21: a Phi(0) truth uncertain to 1.2e-9 left the parameter's 5.1e-11 against
    # a point bound of 8.8e-12, the Phi(0) bound, while that Phi(0) was 2.8e-12 off)
    usable = all(r[f"unc_{k}"] <= U_MAX for k in ("phi0", "param") if f"err_{k}" in r)
    if "bound_point" in r and usable and _measurable(e, u) and math.isfinite(r["bound_point"]):
        out["point"] = r["bound_point"] / e
    return out


def set_stats(s):
    """Per-set worst errors and ratios from its compared ``points``."""
    rows = s["points"]
    errs = [(point_error(r), r) for r in rows]
    ok = [(e, r) for (e, u), r in errs if e is not None]
    s["compared"] = len(ok)
    s["excluded"] = len(rows) - len(ok)
    s["excluded_why"] = sorted({("failed: " + (r.get("fail") or r.get("fail_phi0") or r.get("fail_param") or "")[:60])
                                if ("fail" in r or ("err_phi0" not in r and "err_param" not in r))
                                else r.get("skip", "truth uncertainty above U_MAX")
                                for (e, u), r in errs if e is None})
    s["worst_error"] = max((e for e, r in ok), default=None)
    s["worst_error_unflagged"] = max((e for e, r in ok if not r["flags"]), default=None)
    s["flagged_compared"] = sum(1 for e, r in ok if r["flags"])
    s["worst_phi0"] = max((r["err_phi0"] for r in rows if "err_phi0" in r and r["unc_phi0"] <= U_MAX), default=None)
    s["worst_param"] = max((r.get("err_param", r.get("err_special")) for r in rows
                            if ("err_param" in r and r["unc_param"] <= U_MAX)
                            or ("err_special" in r and r["unc_special"] <= U_MAX)), default=None)
    s["worst_special"] = max((r["err_special"] for r in rows if "err_special" in r and r["unc_special"] <= U_MAX),
                             default=None)
    s["worst_unc"] = max((r[k] for r in rows for k in ("unc_phi0", "unc_param", "unc_special") if k in r),
                         default=None)
    for k in ("phi0", "param", "point"):
        rr = [x for r in rows for kk, x in ratios(r).items() if kk == k]
        s[f"ratio_{k}"] = (min(rr), max(rr), len(rr), sum(1 for x in rr if x < 1)) if rr else None
    s["compare_time"] = sum(r["time"] for r in rows)
    # a bound that is certainly below the true error (by more than the truth's
    # uncertainty), over every compared point, measurable ratio or not
    s["bounds_below_truth"] = sum(1 for r in rows for k, bk in (("phi0", "bound_phi0"), ("param", "bound_param"),
                                                                ("special", "bound_param"))
                                  if f"err_{k}" in r and r[f"unc_{k}"] <= U_MAX
                                  and r[f"err_{k}"] - r[f"unc_{k}"] > r[bk])
    s["bounds_checked"] = sum(1 for r in rows for k in ("phi0", "param", "special")
                              if f"err_{k}" in r and r[f"unc_{k}"] <= U_MAX)


def phase_compare(elements=False, deadline=None, resume=True):
    import elastobif as eb
    outdir = results_dir() / ("random_sets_elements" if elements else "random_sets")
    traces = json.loads((outdir / "traces.json").read_text())
    if isinstance(traces, list):        # a trace phase still running: the sets so far
        traces = {"sets": traces, "meta": {"machine": machine_info(), "note": "trace phase unfinished"}}
    sets, meta = traces["sets"], traces["meta"]
    # resume: the sets an interrupted compare finished are kept
    old = outdir / "compare.json"
    done = {}
    if resume and old.exists():
        done = {s["set"]: s for s in json.loads(old.read_text())["sets"] if "points" in s}
    sets = [done.get(s["set"], s) for s in sets]
    t0 = time.perf_counter()
    for s in sets:
        if not s.get("completed") and "no state there has" in s.get("error", "") and "no_state" not in s:
            s["no_state"] = no_state_check(s)
            print(f"set {s['set']:2d}: no state reported; shooting: {s['no_state']}", flush=True)
            continue
        if not s.get("completed") or "points" in s:
            continue
        if deadline is not None and time.time() > deadline:
            s["compare"] = "not compared: out of time"
            continue
        d = _load(s["archive"])
        picks, straight = pick_points(d, MAX_POINTS)
        s["points_total"] = sum(len(b) for b in d.branches)
        s["points_straight"] = straight
        rows, prev = [], {}
        for j, i in picks:
            r = compare_point(d.branches[j], i, prev.get(j))
            r["branch"], r["index"] = j, i
            if r.get("err_phi0", 1.0) <= 1e-8 and r.get("unc_phi0", 1.0) <= U_MAX and not r["kind"]:
                b = d.branches[j]
                prev[j] = (float(b.values[i]), tail_point(b, i), float(b.phi0[i]))
            rows.append(r)
        s["points"] = rows
        set_stats(s)
        print(f"set {s['set']:2d}: {len(rows)} points ({s['points_total']} stored, {straight} straight), "
              f"worst {s['worst_error']}, ratio point {s['ratio_point']} "
              f"excluded {s['excluded']}, {s['compare_time']:.1f} s", flush=True)
        (outdir / "compare.json").write_text(json.dumps({"meta": meta, "sets": sets}, indent=1, default=str))
    meta["compare_wall"] = time.perf_counter() - t0
    meta["loadavg_after_compare"] = list(__import__("os").getloadavg())
    (outdir / "compare.json").write_text(json.dumps({"meta": meta, "sets": sets}, indent=1, default=str))
    return phase_report(elements)


def phase_report(elements=False):
    """The table and summary from ``compare.json`` (a bound of every point added from
    the archives where an older compare did not record it)."""
    import elastobif as eb
    outdir = results_dir() / ("random_sets_elements" if elements else "random_sets")
    data = json.loads((outdir / "compare.json").read_text())
    sets, meta = data["sets"], data["meta"]
    for s in sets:
        if "points" not in s:
            continue
        if any("bound_point" not in r for r in s["points"]):
            d = _load(s["archive"])
            for r in s["points"]:
                r["bound_point"] = float(d.branches[r["branch"]].errors[r["index"]])
        set_stats(s)
    out = {"meta": meta, "summary": summarise(sets), "sets": sets}
    name = "random_sets_elements" if elements else "random_sets"
    (results_dir() / f"{name}.json").write_text(json.dumps(out, indent=1, default=str) + "\n")
    (results_dir() / f"{name}.md").write_text(table(out))
    print(table(out))
    return out


def no_state_check(s, n=301):
    """A set whose trace reports that no state exists at its start (|Phi(0)| up to
    phi0_max = 1.5), checked by the shooting: the meniscus mismatch of the decaying
    bulk solution over a grid of ``n`` values of ``Phi(0)`` in [-1.5, 1.5]
    (:func:`_shooting.meniscus_mismatch`); its roots are the states."""
    import _shooting
    mid = 0.5 * (s["lo"] + s["hi"])
    q = {"T0": s["T0"], "S0": s["S0"]}
    q[s["param"]] = mid
    ps = np.linspace(-1.5, 1.5, n)
    m = _shooting.meniscus_mismatch(q["T0"], q["S0"], s["theta_e"], s["dtheta"], ps)
    ok = np.isfinite(m)
    roots = int(np.count_nonzero(np.sign(m[ok][:-1]) != np.sign(m[ok][1:])))
    return {"grid": n, "failed_shots": int(np.count_nonzero(~ok)), "sign_changes": roots,
            "min_abs_mismatch": float(np.min(np.abs(m[ok]))) if ok.any() else None,
            "confirmed": bool(ok.all() and roots == 0)}


def _failing(s):
    """Why set ``s`` misses the target ("" if it does not)."""
    why = []
    if s.get("no_state", {}).get("confirmed"):
        return ""
    if not s.get("completed"):
        return s.get("error", "did not complete")
    if s.get("resolution_ends"):
        why.append(f"{s['resolution_ends']} branch(es) ended for lack of resolution")
    early = [b["end_reason"] for b in s["branches"] if b["end_reason"] and not b["end_reason"].startswith(
        ("stop", "window", "phi0_max", "reached known branch point", "closed loop", "reached branch point"))
        and not b["end_reason"].startswith("resolution")]
    if early:
        why.append(f"{len(early)} branch(es) ended early: {early[0]}")
    flagged = sum(b["flagged"] for b in s["branches"])
    if flagged:
        why.append(f"{flagged} of {sum(b['points'] for b in s['branches'])} points flagged")
    if s.get("worst_error") is not None and s["worst_error"] > TOL:
        why.append(f"true error {s['worst_error']:.2g} > {TOL:g}")
    return "; ".join(why)


def summarise(sets):
    done = [s for s in sets if s.get("completed")]
    comp = [s for s in done if "points" in s]

    def worst(key):
        return max((s[key] for s in comp if s.get(key) is not None), default=None)
    out = {
        "sets": len(sets), "completed": len(done),
        "meeting_target": sum(1 for s in sets if not _failing(s) and "points" in s),
        # no state at the set's parameters (|Phi(0)| <= 1.5), reported by the trace and
        # confirmed by the shooting: the right answer, not a failure
        "no_state_confirmed": sum(1 for s in sets if s.get("no_state", {}).get("confirmed")),
        "not_compared": sum(1 for s in done if "points" not in s),
        "resolution_ends": sum(s.get("resolution_ends", 0) for s in done),
        "sets_with_resolution_ends": sum(1 for s in done if s.get("resolution_ends")),
        "sets_failed_to_start_or_run": sum(1 for s in sets if not s.get("completed")),
        "points_stored": sum(s.get("points_total", 0) for s in comp),
        "points_straight_exact": sum(s.get("points_straight", 0) for s in comp),
        "points_compared": sum(s["compared"] for s in comp),
        "points_excluded": sum(s["excluded"] for s in comp),
        "flagged_points_compared": sum(s["flagged_compared"] for s in comp),
        "worst_error": worst("worst_error"), "worst_error_unflagged": worst("worst_error_unflagged"),
        "worst_phi0": worst("worst_phi0"), "worst_param": worst("worst_param"),
        "worst_special": worst("worst_special"),
        "worst_truth_uncertainty_used": max((u for s in comp for r in s["points"]
                                             for u in [point_error(r)[1]] if u is not None), default=None),
        "trace_time_s": sum(s.get("time", 0.0) for s in sets),
        "compare_time_s": sum(s.get("compare_time", 0.0) for s in comp),
        "bounds_checked": sum(s["bounds_checked"] for s in comp),
        "bounds_below_truth": sum(s["bounds_below_truth"] for s in comp),
    }
    for k in ("phi0", "param", "point"):
        rr = [s[f"ratio_{k}"] for s in comp if s.get(f"ratio_{k}")]
        out[f"ratio_{k}"] = {"min": min(r[0] for r in rr), "max": max(r[1] for r in rr),
                             "n": sum(r[2] for r in rr), "below_1": sum(r[3] for r in rr)} if rr else None
    return out


def _g(x, f="{:.2g}"):
    return "-" if x is None else f.format(x)


def table(out):
    sm = out["summary"]
    lines = [f"# Random benchmark (issue 11), tol = {TOL:g}, seed {SEED}", "",
             f"commit {out['meta']['machine'].get('git_commit')}, {out['meta']['machine']['date']}, "
             f"load {out['meta']['machine']['loadavg_at_start']} -> {out['meta'].get('loadavg_after_compare')}", "",
             "Errors are true errors against the shooting truth; 'worst err' is a point's error as a point of "
             "the diagram (special points: the located value; others: the smaller of its Phi(0) at its "
             "parameter and its parameter at its Phi(0)), over every compared point, flagged ones included; "
             "'unflagged' leaves out the points the trace flagged 'unresolved'. bound/true: Branch.errors "
             "against that error (min / max over the measurable points).", "",
             "| set | param | window | T0 | S0 | theta_e | dtheta | done | time s | branches | N max | "
             "early ends | compared (excl.) | worst err | unflagged | worst Phi(0) | worst param | "
             "bound/true min | max | bounds below truth | why not |",
             "|" + "---|" * 22]
    for s in out["sets"]:
        lines.append("| " + " | ".join([
            str(s["set"]), s["param"], f"[{s['lo']:.4g}, {s['hi']:.4g}]", f"{s['T0']:.4g}", f"{s['S0']:.4g}",
            f"{s['theta_e']:.4g}", f"{s['dtheta']:.4g}",
            "yes" if s.get("completed") else "no state" if s.get("no_state", {}).get("confirmed") else "NO",
            _g(s.get("time"), "{:.1f}"), str(len(s.get("branches", []))), str(s.get("N_max", "-")),
            str(sum(1 for b in s.get("branches", []) if b["end_reason"] and not b["end_reason"].startswith(
                ("stop", "window", "phi0_max", "reached known branch point", "closed loop", "reached branch point"))))
            if s.get("completed") else "-",
            f"{s.get('compared', '-')} ({s.get('excluded', '-')})", _g(s.get("worst_error")),
            _g(s.get("worst_error_unflagged")), _g(s.get("worst_phi0")), _g(s.get("worst_param")),
            _g(s["ratio_point"][0] if s.get("ratio_point") else None),
            _g(s["ratio_point"][1] if s.get("ratio_point") else None),
            f"{s['bounds_below_truth']}/{s['bounds_checked']}" if "bounds_checked" in s else "-",
            (_failing(s) or (f"no state with |Phi(0)| <= 1.5, reported; the shooting finds none either (min "
                             f"|mismatch| {s['no_state']['min_abs_mismatch']:.2g} on {s['no_state']['grid']} "
                             f"values of Phi(0))" if s.get("no_state", {}).get("confirmed") else "")
             ).replace("|", "/")[:160]]) + " |")
    lines += ["", "## Summary", ""] + [f"- {k}: {_g(v, '{:.3g}') if isinstance(v, float) else v}"
                                       for k, v in sm.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    phase = args[0] if args else "all"
    n = int(args[1]) if len(args) > 1 else N_SETS
    el = "--elements" in sys.argv
    if phase in ("trace", "all"):
        phase_trace(n, el)
    if phase in ("compare", "all"):
        # "compare" resumes an interrupted compare; "all" compares its new traces (a
        # resumed compare would keep the old traces' points)
        phase_compare(el, resume=phase == "compare")
    if phase == "report":
        phase_report(el)
