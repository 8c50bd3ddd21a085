"""Two versions of elastobif on the jobs of benchmarks/anchor_auto.py, in one process.

A change's effect on speed is measured against the version before it in the same
process, repeat by repeat (new then old, old then new, alternately), with and
without eigenvalues: on a shared machine whose speed drifts by tens of per cent
from minute to minute, two runs in two processes do not tell a 10 % change apart.
The old version is ``git archive REV elastobif`` imported as the package
``elastobif_old`` (every import inside the package is relative). Also counted, in
one untimed run per version and job: Jacobian evaluations (bordered ones in the
corrector, plain ones elsewhere) and the stability counts made by a full solve.

Run:  PYTHONPATH=. .venv/bin/python benchmarks/versions.py REV [repeats]
Writes build/bench/versions.json.
"""

from __future__ import annotations

import collections
import importlib
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _machine import ROOT, machine_info, results_dir  # noqa: E402


def old_package(rev):
    """Import ``elastobif`` at commit ``rev`` as ``elastobif_old``."""
    tmp = Path(tempfile.mkdtemp())
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "elastobif"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=tar, check=True)
    (tmp / "elastobif").rename(tmp / "elastobif_old")
    sys.path.insert(0, str(tmp))
    return importlib.import_module("elastobif_old")


def jobs(eb):
    from _machine import without_bounds
    trace = without_bounds(eb)
    A = eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4)
    C = eb.Plate(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3)
    d_full = trace(A, "T0", 6.0, eigen=False)
    bent = next(i for i, b in enumerate(d_full.branches) if b.parent and b.phi0[-1] > 0)
    start = d_full.point(f"b{bent}:1")
    return {"straight": lambda e: trace(A, "T0", 6.0, switch=False, eigen=e),
            "bent": lambda e: trace(start, "T0", 6.0, switch=False, eigen=e, at=[3.5, 4.0, 5.0, 6.0]),
            "whole": lambda e: trace(A, "T0", 6.0, switch=True, eigen=e),
            "buckling": lambda e: trace(C, "S0", 8.0, switch=False, eigen=e)}


def counts(pkg, job):
    """Jacobian evaluations and full eigenvalue solves of one run of ``job(True)``."""
    bvp = importlib.import_module(pkg + ".core.bvp")
    cn = importlib.import_module(pkg + ".core.continuation")
    n = collections.Counter()
    saved = {name: getattr(bvp.CompiledBVP, name) for name in ("eval", "eval_bordered")}
    run = cn.Continuation.run

    def counted(name):
        f = saved[name]

        def g(self, *a, **k):
            n[name] += 1
            return f(self, *a, **k)
        return g

    def run_counted(self, *a, **k):
        out = run(self, *a, **k)
        n["full_solves"] += self.full_solves
        return out
    try:
        for name in saved:
            setattr(bvp.CompiledBVP, name, counted(name))
        cn.Continuation.run = run_counted
        d = job(True)
    finally:
        for name, f in saved.items():
            setattr(bvp.CompiledBVP, name, f)
        cn.Continuation.run = run
    n["points"] = sum(len(b) for b in d.branches)
    return dict(n)


def main():
    rev = sys.argv[1]
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 31
    from threadpoolctl import threadpool_limits
    import elastobif as new
    old = old_package(rev)
    J = {"new": jobs(new), "old": jobs(old)}
    out = {"machine": machine_info(), "old": rev, "repeats": repeats, "jobs": {}}
    with threadpool_limits(1, user_api="blas"):
        for name in J["new"]:
            ts = {(v, e): [] for v in J for e in (True, False)}
            for v in J:
                for e in (True, False):
                    J[v][name](e)
            for k in range(repeats):
                for e in (True, False):
                    for v in (("new", "old") if k % 2 else ("old", "new")):
                        t = time.perf_counter()
                        J[v][name](e)
                        ts[(v, e)].append(time.perf_counter() - t)
            med = {f"{v}_{'eigen' if e else 'no_eigen'}_ms": 1e3 * statistics.median(x) for (v, e), x in ts.items()}
            row = dict(med, counts={"new": counts("elastobif", J["new"][name]),
                                    "old": counts("elastobif_old", J["old"][name])})
            out["jobs"][name] = row
            print(f"{name}: with eigenvalues new {med['new_eigen_ms']:.2f} ms, old {med['old_eigen_ms']:.2f} ms "
                  f"(x{med['old_eigen_ms'] / med['new_eigen_ms']:.2f}); without new {med['new_no_eigen_ms']:.2f}, "
                  f"old {med['old_no_eigen_ms']:.2f} (x{med['old_no_eigen_ms'] / med['new_no_eigen_ms']:.2f}); "
                  f"eigen / no-eigen new {med['new_eigen_ms'] / med['new_no_eigen_ms']:.2f}, "
                  f"old {med['old_eigen_ms'] / med['old_no_eigen_ms']:.2f}; counts {row['counts']}")
    path = results_dir() / "versions.json"
    path.write_text(json.dumps(out, indent=1, default=str))
    print(f"-> {path}")


if __name__ == "__main__":
    main()
