"""Euler's elastica with free (Neumann) ends: theta'' + P sin(theta) = 0 on [0, 1],
theta'(0) = theta'(1) = 0, continued in the load P.

The straight rod theta = 0 loses stability at the branch points P = (n pi)**2; along
mode n the exact solution is an elliptic function with P = 4 n**2 K(m)**2,
m = sin(theta(0)/2)**2 (scipy.special.ellipk takes the parameter m).

Run it:  python examples/elastica.py
"""

import casadi as ca
import numpy as np
from scipy.special import ellipk

import elastobif as eb


def elastica():
    return eb.BVP(lambda s, y, p: [-p["P"] * ca.sin(y[0])],
                  lambda ya, yb, p: [ya[1], yb[1]],          # theta'(0) = theta'(1) = 0
                  domain=(0.0, 1.0), params={"P": 1.0}, order=2, components=("theta",),
                  monitor=("theta", 0.0), name="elastica")


def main(quiet=False):
    # the three first modes; each buckled branch to theta(0) = 3 (nearly folded over)
    diag = eb.continuation(elastica(), "P", stop=100.0, monitor_max=3.0)
    if not quiet:
        print(diag.table())
        for s in diag.special:
            if s.kind == "BP":
                print(f"{s.label}: P = {s.value:.12f}, P / pi**2 = {s.value / np.pi**2:.12f}")
        for j, b in enumerate(diag.branches[1:], 1):
            theta0 = np.asarray(b.phi0)
            n = round(np.sqrt(b.values[0]) / np.pi)
            exact = 4 * n**2 * ellipk(np.sin(theta0 / 2) ** 2) ** 2
            print(f"branch {j} (mode {n}): max |P - 4 n^2 K(m)^2| = {np.abs(np.asarray(b.values) - exact).max():.2e}")
        print("problems:", diag.problems() or "none")
    return diag


if __name__ == "__main__":
    main()
