"""Two source trees side by side: the same traces, alternating, in fresh subprocesses.

A change to the continuation itself (its norm, its step control, the stability count)
moves every scene; this runs each job of ``JOBS`` on tree A and tree B in turn, ``R``
times (A, B, A, B, ...: the machine's drift falls on both), and reports per job the
median wall time of the trace, its points, its special points and, for the default scene,
the branch point against the exact ``T0c``.

Run: ``python benchmarks/ab_trees.py TREE_A TREE_B [R] [job ...]`` (each tree a checkout
with ``elastobif/`` at its top; the venv's packages serve both). Writes
``$ELASTOBIF_BENCH_DIR/ab_trees.json`` (default ``build/bench``).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

T0C_EXACT = 2.891616200409   # docs/model.md, S0 = 10, theta_e = pi/4

#: name -> (plate, param, stop, trace keywords); random sets from benchmarks/random_sets.py
JOBS = {
    "default": (dict(T0=0.0, S0=10.0, theta_e=0.7853981633974483), "T0", 6.0, dict(switch=True)),
    "default_noeig": (dict(T0=0.0, S0=10.0, theta_e=0.7853981633974483), "T0", 6.0, dict(switch=True, eigen=False)),
    "set12": ("random", 12), "set34": ("random", 34), "set10": ("random", 10),
    "set20": ("random", 20), "set38": ("random", 38), "set32": ("random", 32),
}

CODE = r"""
import json, sys, time
sys.path.insert(0, {bench!r})
import elastobif as eb
job = {job!r}
if job[0] == "random":
    import random_sets as R
    s = R.draw_sets()[job[1]]
    mid = 0.5 * (s["lo"] + s["hi"])
    pl = eb.Plate(T0=s["T0"], S0=s["S0"], theta_e=s["theta_e"], dtheta=s["dtheta"]).with_param(s["param"], mid)
    param, stop, kw = s["param"], s["hi"], dict(tol=R.TOL, switch=True, depth=1, estimates=True)
else:
    q, param, stop, kw = job
    pl = eb.Plate(**q)
    kw = dict(kw, tol=1e-10)
t = time.perf_counter()
d = eb.trace(pl, param, stop, **kw)
dt = time.perf_counter() - t
sp = sorted((k, round(v, 9)) for b in d.branches for k, v in zip(b.kinds, b.values) if k)
bp = [v for b in d.branches for k, v in zip(b.kinds, b.values) if k == "BP"]
print(json.dumps(dict(time=dt, points=sum(len(b) for b in d.branches), branches=len(d.branches),
                      N_max=max(int(b.N) for b in d.branches), special=sp, bp=bp,
                      problems=len(d.problems()))))
"""


def run(tree, job):
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    code = CODE.format(bench=str(Path(__file__).resolve().parent), job=job)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv):
    a, b = argv[0], argv[1]
    reps = int(argv[2]) if len(argv) > 2 else 3
    names = argv[3:] or list(JOBS)
    rows = {}
    for name in names:
        job = JOBS[name]
        res = {"A": [], "B": []}
        for _ in range(reps):
            for key, tree in (("A", a), ("B", b)):
                res[key].append(run(tree, job))
        row = {"job": name}
        for key in "AB":
            ok = [r for r in res[key] if "error" not in r]
            if not ok:
                row[key] = {"error": res[key][0]["error"]}
                continue
            r0 = ok[0]
            row[key] = dict(time=statistics.median(r["time"] for r in ok), points=r0["points"],
                            branches=r0["branches"], N_max=r0["N_max"], problems=r0["problems"],
                            special=r0["special"])
            if name.startswith("default") and r0["bp"]:
                row[key]["bp_error"] = min(abs(v - T0C_EXACT) for v in r0["bp"])
        if "time" in row["A"] and "time" in row["B"]:
            row["B/A"] = row["B"]["time"] / row["A"]["time"]
        rows[name] = row
        print(json.dumps(row), flush=True)
    out = results_dir() / "ab_trees.json"
    out.write_text(json.dumps({"machine": machine_info(), "A": a, "B": b, "repeats": reps, "rows": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
