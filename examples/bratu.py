"""Bratu's problem u'' + lam exp(u) = 0, u(0) = u(1) = 0, continued in lam.

Exact: with t > 0, lam = t**2 / (2 cosh(t/4)**2) and u(1/2) = 2 ln cosh(t/4); the
fold is where d lam / dt = 0, at lam = 3.513830719125161, u(1/2) = 1.1868421686343895.
The lower branch is stable, the upper one has one unstable eigenvalue.

Run it:  python examples/bratu.py
"""

import casadi as ca

import elastobif as eb


def bratu(order=2):
    """The problem, as a second-order equation or as a first-order system y = (u, u')."""
    def bc(ya, yb, p):
        return [ya[0], yb[0]]          # u(0) = 0, u(1) = 0 (ya[0] is u either way)

    if order == 2:
        return eb.BVP(lambda s, y, p: [-p["lam"] * ca.exp(y[0])], bc, domain=(0.0, 1.0),
                      params={"lam": 0.0}, order=2, components=("u",), name="bratu")
    # stability of the first-order form: M dy/dt = y' - fun, M = [[0, 0], [1, 0]] says
    # du/dt = (u')' + lam exp(u), with u' = du/ds an algebraic constraint
    return eb.BVP(lambda s, y, p: [y[1], -p["lam"] * ca.exp(y[0])], bc, domain=(0.0, 1.0),
                  params={"lam": 0.0}, mass=[[0.0, 0.0], [1.0, 0.0]], components=("u", "du"),
                  name="bratu_system")


def main(order=2, quiet=False):
    diag = eb.continuation(bratu(order), "lam", stop=4.0, monitor_max=10.0)
    fold = next(s for s in diag.special if s.kind == "LP")
    b = diag.branches[fold.branch]
    if not quiet:
        print(diag.table())
        print(f"fold at lam = {fold.value:.15f}, u(1/2) = {b.solution(fold.index)(0.5)[0]:.15f}")
        print("problems:", diag.problems() or "none")
    return diag


if __name__ == "__main__":
    main()
