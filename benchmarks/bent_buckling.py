"""The strongly bent buckling branch of issue 11 (``T0 = 0.25, theta_e = 2pi/3``, the branch
from the second branch point), traced by ``eb.trace`` at ``tol = 1e-10`` with stability
at every point, on the discretisation ``trace`` chooses (one polynomial, then spectral
elements as ``c = -S0 / cos Phi(0)`` grows).

As the issue asks: the branch reaches ``S0 = 4.7`` from its branch point (over its fold
near ``S0 = 1.77``), then it is restarted from there towards ``S0 = S0_STOP``. Written:
``build/bench/bent_buckling.json``, per segment its time, points, ``|Phi(0)|`` reached,
the discretisation, and ``cos Phi(0)`` against ``S0`` (a power-law fit says how far
``S0`` must go for ``|Phi(0)| = 1.5``).

Run: ``PYTHONPATH=. python benchmarks/bent_buckling.py [S0_stop] [--no-eigen]``
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import elastobif as eb

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

PLATE = dict(T0=0.25, theta_e=2 * math.pi / 3, dtheta=0.0)


def main(S0_stop=20.0, eigen=True):
    t0 = time.perf_counter()
    first = eb.trace(eb.Plate(S0=3.0, **PLATE), "S0", 4.7, eigen=eigen, mirror=True)
    t1 = time.perf_counter()
    bp2 = next(s for s in first.special if s.kind == "BP")
    kids = [j for j, b in enumerate(first.branches) if b.parent == bp2.label]
    j = next(j for j in kids if first.branches[j].phi0[-1] > 0)
    b = first.branches[j]
    assert b.end_reason == "stop", b.end_reason
    second = eb.trace(first.point(f"b{j}:-1"), "S0", S0_stop, eigen=eigen, switch=False)
    t2 = time.perf_counter()
    c = second.branches[0]
    out = {"machine": machine_info(), "eigen": eigen, "S0_stop": S0_stop,
           "first": {"seconds": t1 - t0, "points": len(b), "bp": bp2.value, "phi0_end": b.phi0[-1],
                     "N": b.N, "L": b.L, "elements": max(len(b.breaks) - 1, 0)},
           "restart": {"seconds": t2 - t1, "points": len(c), "phi0_end": c.phi0[-1], "S0_end": c.values[-1],
                       "N": c.N, "L": c.L, "elements": max(len(c.breaks) - 1, 0), "end": c.end_reason,
                       "n_unstable": sorted(set(c.n_unstable)), "problems": second.problems()}}
    S0, ph = np.asarray(c.values), np.abs(np.asarray(c.phi0))
    m = S0 > 0.5 * S0_stop
    slope, icpt = np.polyfit(np.log(S0[m]), np.log(np.cos(ph[m])), 1)
    out["fit"] = {"cos_phi0_exponent": slope, "S0_for_phi0_1.5": math.exp((math.log(math.cos(1.5)) - icpt) / slope)}
    for k in ("first", "restart"):
        print(k, json.dumps(out[k]))
    print("fit", out["fit"])
    (results_dir() / "bent_buckling.json").write_text(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(float(args[0]) if args else 20.0, "--no-eigen" not in sys.argv)
