"""The Brusselator on [0, 1], continued in B along its uniform state: one Hopf point
and three branch points, all exact.

    u_t = D1 u'' + A - (B + 1) u + u**2 v,    v_t = D2 v'' + B u - u**2 v,
    u = A, v = B / A at both ends.

The uniform state ``u = A, v = B / A`` solves it for every ``B``. On the mode
``sin(n pi s)`` (``k = n pi``) the linearisation is the 2 x 2 matrix
``[[B - 1 - D1 k**2, A**2], [-B, -A**2 - D2 k**2]]``: a real eigenvalue crosses zero
where its determinant vanishes, at ``B = (1 + D1 k**2)(A**2 + D2 k**2) / (D2 k**2)``
(a branch point), and a complex pair crosses the imaginary axis where its trace
vanishes while its determinant is positive, at ``B = 1 + A**2 + (D1 + D2) k**2``
(a Hopf point, frequency ``omega = sqrt(det)``). With ``A = 1, D1 = 0.01, D2 = 0.02``
and ``B`` from 1 to 3.5: the Hopf point of mode 1 at ``B = 2 + 0.03 pi**2``, then the
branch points of modes 3, 2 and 4.

Written for :class:`elastobif.BVP` as ``y'' = fun`` with the time derivatives in
``mass``: ``(1 / D1) u_t = u'' - fun_u`` and ``(1 / D2) v_t = v'' - fun_v``.

Run it:  python examples/brusselator.py
"""

import math

import elastobif as eb

A, D1, D2 = 1.0, 0.01, 0.02


def brusselator(A=A, D1=D1, D2=D2, B=1.0):
    """The problem in the deviation ``(U, V) = (u - A, v - B / A)`` from the uniform state,
    two components, order 2, parameter ``B`` (start value ``B``).

    The reaction terms are expanded in ``(U, V)``, so that the uniform state is
    ``U = V = 0`` with a residual that is exactly zero, not zero to rounding: near a
    branch point the bordered Newton system is nearly singular and would amplify a
    rounding residual of the collocated ``u''`` (entries of order ``N**4``) into
    steps above the tolerance."""
    def fun(s, y, p):
        U, V, b = y[0], y[1], p["B"]
        # u**2 v - (B + 1) u + A with u = A + U, v = B / A + V, the constant terms cancelled
        nl = (b / A) * U ** 2 + 2 * A * U * V + U ** 2 * V
        f_u = (b - 1) * U + A ** 2 * V + nl
        f_v = -b * U - A ** 2 * V - nl
        return [-f_u / D1, -f_v / D2]

    def bc(ya, yb, p):
        return [ya[0], yb[0], ya[1], yb[1]]

    return eb.BVP(fun, bc, domain=(0.0, 1.0), params={"B": B}, order=2, mass=[1.0 / D1, 1.0 / D2],
                  components=("U", "V"), monitor=("U", 0.5), name="brusselator")


def exact(A=A, D1=D1, D2=D2, B_max=3.5, n_max=20):
    """The special points of the uniform branch for ``B`` in ``(1, B_max)``, in order:
    ``(B, kind, mode, omega)`` (``omega`` the Hopf frequency, 0 at a branch point)."""
    out = []
    for n in range(1, n_max + 1):
        k2 = (n * math.pi) ** 2
        b_bp = (1 + D1 * k2) * (A ** 2 + D2 * k2) / (D2 * k2)
        if 1 < b_bp < B_max:
            out.append((b_bp, "BP", n, 0.0))
        b_hb = 1 + A ** 2 + (D1 + D2) * k2
        det = (b_hb - 1 - D1 * k2) * (-A ** 2 - D2 * k2) + A ** 2 * b_hb
        if 1 < b_hb < B_max and det > 0:
            out.append((b_hb, "HB", n, math.sqrt(det)))
    return sorted(out)


def main(quiet=False, **kw):
    diag = eb.continuation(brusselator(), "B", stop=3.5, switch=False, **kw)
    if not quiet:
        print(diag.table())
        for s, (b, kind, n, om) in zip(diag.special, exact()):
            print(f"{s.label:>4}: B = {s.value:.15f}   exact {kind} (mode {n}) {b:.15f}   error {s.value - b:.1e}")
        print("problems:", diag.problems() or "none")
    return diag


if __name__ == "__main__":
    main()
