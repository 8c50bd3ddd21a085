"""AUTO-07p's demo 'bvp': a nonlinear ODE eigenvalue problem with an integral condition.

    u'' = -(p1 pi)**2 u + u**2,   u(0) = u(1) = 0,   p2 = integral of u over [0, 1],

continued in p1 with p2 free (AUTO's ICP = [1, 2], NINT = 1). The trivial solution
has branch points at p1 = 1, 2, 3, 4, 5; AUTO-07p reports, on the branch from
p1 = 1, p1 = 1.18420 where p2 = 3, and folds at p1 = 2.96314 (p2 = -1.93212, on the
branch from p1 = 3) and p1 = 4.97821 (p2 = -1.92422, from p1 = 5). As in the demo's
script (bvp.auto) the branches stop at p1 in [0, 5.5] and |p2| = 9.

Run it:  python examples/auto_bvp.py
"""

import math

import elastobif as eb


def auto_bvp():
    return eb.BVP(lambda s, y, p: [-(p["p1"] * math.pi) ** 2 * y[0] + y[0] ** 2],
                  lambda ya, yb, p: [ya[0], yb[0]],
                  domain=(0.0, 1.0), params={"p1": 0.0, "p2": 0.0}, order=2, components=("u",),
                  integrals=lambda s, y, p: [y[0] - p["p2"]], free=("p2",), monitor="p2", name="bvp")


def main(quiet=False):
    diag = eb.continuation(auto_bvp(), "p1", stop=5.5, bounds=(0.0, 5.5), monitor_max=9.0)
    if not quiet:
        print(diag.table())
        for s in diag.special:
            if s.kind in ("BP", "LP"):
                print(f"{s.label}: p1 = {s.value:.6f}, p2 = {s.phi0:.6f}")
        for bi, sol in eb.crossings(diag, "p2", 3.0):
            print(f"branch {bi} (from {diag.branches[bi].parent}): p2 = 3 at p1 = {sol.params['p1']:.6f}")
        print("problems:", diag.problems() or "none")
    return diag


if __name__ == "__main__":
    main()
