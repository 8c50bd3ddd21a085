"""Issue 12's check on the random benchmark: every count of unstable eigenvalues that
a trace stores on the dense path (the tracked counts: Gershgorin discs in an old
eigenbasis, ``sign det``, renewed columns) against LAPACK's eigenvalues of the same
reduced operator.

Each set of :mod:`random_sets` is traced as that benchmark traces it (from the middle
of its window, with switching, ``depth = 1``, ``tol = 1e-10``), without the error
bounds; at every point where the count is computed the full spectrum is solved beside
it. Points on a crossing (an eigenvalue within ``1e-9`` of the axis, relative: a
located branch point) are skipped, where either count is right. The sparse counts
(spectral elements) are not checked here: their dense spectrum is out of reach at
thousands of unknowns. Sets 6, 42 and 56 are left out (each takes over 20 minutes).

usage: python benchmarks/random_counts.py   (writes random_counts.json into build/bench/, as every
benchmark; published into benchmarks/results/ on purpose)
"""
import json
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import random_sets as R                                  # noqa: E402
from _machine import machine_info, results_dir           # noqa: E402

import elastobif as eb                                   # noqa: E402
from elastobif.core import continuation as C             # noqa: E402
from elastobif.core.stability import full_count          # noqa: E402

SLOW = {6, 42, 56}
LIMIT = 120


def main():
    seen = []
    orig = C.Continuation.add_eigen

    def add_eigen(self, pt, Jx=None, ref=None):
        orig(self, pt, Jx, ref)
        if not self.sparse and pt.n_unstable >= 0:
            m = full_count(self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))[1], self.system.mass)
            if m is not None:
                seen.append((float(pt.lam), pt.n_unstable, m))
    C.Continuation.add_eigen = add_eigen

    def alarm(*_):
        raise TimeoutError
    signal.signal(signal.SIGALRM, alarm)
    out = {}
    for s in R.draw_sets():
        k = s["set"]
        if k in SLOW:
            continue
        seen.clear()
        mid = 0.5 * (s["lo"] + s["hi"])
        pl = eb.Plate(T0=s["T0"], S0=s["S0"], theta_e=s["theta_e"], dtheta=s["dtheta"]).with_param(s["param"], mid)
        t = time.perf_counter()
        signal.alarm(LIMIT)
        try:
            eb.trace(pl, s["param"], s["hi"], tol=R.TOL, switch=True, depth=1, estimates=False)
            status = "done"
        except TimeoutError:
            status = f"over {LIMIT} s (the counts until then checked)"
        except Exception as exc:        # noqa: BLE001 -- recorded (set 28 has no state)
            status = f"{type(exc).__name__}: {exc}"[:120]
        finally:
            signal.alarm(0)
        bad = [x for x in seen if x[1] != x[2]]
        out[k] = {"status": status, "checked": len(seen), "disagree": bad, "time": time.perf_counter() - t}
        print(f"set {k:2d}: {len(seen):4d} counts, {len(bad)} disagree ({status})", flush=True)
    summary = {"sets": len(out), "counts": sum(v["checked"] for v in out.values()),
               "disagree": sum(len(v["disagree"]) for v in out.values())}
    print(summary)
    (results_dir() / "random_counts.json").write_text(json.dumps(
        {"machine": machine_info(), "summary": summary, "sets": out}, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
