"""A user's boundary-value problem, written as for ``scipy.integrate.solve_bvp``.

:class:`BVP` holds the problem: ``fun(s, y, p)`` (``dy/ds`` for a first-order
system, ``y''`` for ``order=2``), ``bc(ya, yb, p)``, the interval, named
parameters, integral conditions with the parameters they free (AUTO-07p's NINT
and ICP), and the time derivatives that stability refers to. ``y`` and ``p``
are CasADi symbols, so the user writes ordinary expressions and the Jacobian is
exact. :meth:`BVP.discretise` collocates it on a Chebyshev or Legendre basis
into the :class:`~elastobif.core.bvp.BVPSystem` that the continuation follows.

Collocation is rectangular (Driscoll & Hale, IMA J. Numer. Anal. 36, 2016): the
``N + 1`` nodal values of each component are the unknowns; the differential
equation of order ``k`` is imposed at ``N + 1 - k`` points of a second grid
(first-kind Chebyshev, or Gauss-Legendre, points), through the interpolation
matrix ``P`` from the nodes to that grid, and the boundary and integral
conditions fill the remaining rows. No boundary row replaces a collocation
row, so any form of ``bc`` works (separated, mixed, periodic), and the
discrete spectrum has no spurious eigenvalues from replaced rows.

The residual is split automatically into a constant linear part and the rest
(``A x + g(x, p)``, see :class:`~elastobif.core.bvp.CompiledBVP`): the
derivative matrices, and every term of ``fun`` whose derivative with respect
to a component is a constant number, go into ``A``; the user does not say
what is linear.
"""

from __future__ import annotations

import inspect
import logging
import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.polynomial import legendre as npleg

from .basis import BASES, cached_basis
from .bvp import BVPSystem, CompiledBVP

log = logging.getLogger(__name__)

#: largest number of components tried when ``fun``'s output size is inferred
_MAX_COMPONENTS = 32


class Params(dict):
    """The parameters handed to ``fun``, ``bc`` and ``integrals``: ``p["lam"]`` or ``p.lam``."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"no parameter {name!r} (parameters: {', '.join(self)})") from None


def _finite(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _as_column(value, what):
    """``value`` (an SX, a number, or a sequence of them) as an SX column."""
    if isinstance(value, (ca.SX, ca.DM)):
        out = ca.SX(value)
    elif isinstance(value, (list, tuple)):
        out = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in value]) if value else ca.SX(0, 1)
    elif isinstance(value, np.ndarray):
        out = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in value.ravel()])
    elif isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        out = ca.SX(float(value))
    else:
        raise ValueError(f"{what} must return CasADi expressions (a list, an SX or numbers), "
                         f"got {type(value).__name__}")
    if out.size2() != 1:
        out = ca.vec(out)
    return out


def _call(func, what, *args):
    try:
        return func(*args)
    except Exception as exc:   # the user's code: name it in the message
        raise ValueError(f"{what} raised {type(exc).__name__}: {exc}") from None


@dataclass(frozen=True)
class Layout:
    """Where things are in the state ``x`` of a discretised problem.

    ``x = (y_1 at the N + 1 nodes, ..., y_n at the nodes, free parameters, monitor)``.
    The monitor (a component at one point, see :class:`BVP`) is an unknown of its
    own, fixed by a linear row: the continuation can then bound it, land on a
    value of it, and read it as one entry of the state, as it does ``Phi(0)`` of
    the plate.
    """

    n: int
    N: int
    free: tuple

    @property
    def size(self):
        return self.n * (self.N + 1) + len(self.free) + 1

    @property
    def monitor_index(self):
        """The last entry of ``x``: the monitor, an unknown tied to ``y`` by one linear row."""
        return self.size - 1

    def values(self, x):
        """Nodal values, shape ``(n, N + 1)``."""
        return np.asarray(x[: self.n * (self.N + 1)]).reshape(self.n, self.N + 1)

    def free_values(self, x):
        return {name: float(x[self.n * (self.N + 1) + j]) for j, name in enumerate(self.free)}


class BVP:
    """A boundary-value problem with named parameters, to be continued.

    Parameters
    ----------
    fun : callable(s, y, p) -> sequence of n expressions
        ``order=1``: ``dy/ds`` (as in ``scipy.integrate.solve_bvp``), ``y`` a CasADi
        column of the ``n`` components at ``s``. ``order=2``: ``y''``, with ``y`` the
        column ``(y_1, ..., y_n, y_1', ..., y_n')`` (so ``y[0]`` is the first component
        either way). ``s`` is a float, ``p`` maps parameter names to CasADi symbols
        (``p["lam"]`` or ``p.lam``).
    bc : callable(ya, yb, p) -> sequence
        Boundary conditions ``bc(ya, yb, p) = 0``; ``ya``, ``yb`` are ``y`` at the two
        ends (for ``order=2``: ``(y(a), y'(a))`` stacked as in ``fun``).
    domain : (float, float)
        The interval ``(a, b)``; ``b = inf`` for a half line, truncated at ``a + L``
        (``L`` required), where ``bc`` imposes the user's far-end condition.
    params : dict of str to float
        Every parameter with its start value.
    order : {1, 2}
    mass : sequence or array, optional
        The time derivatives stability refers to. ``order=2``: one factor per
        component, ``mass_i d(y_i)/dt = y_i'' - fun_i(s, y, p)`` (default 1 each).
        ``order=1``: a constant ``(n, n)`` matrix ``M``, ``M dy/dt = y' - fun(s, y, p)``
        (Bratu written as ``y = (u, u')``: ``M = [[0, 0], [1, 0]]``); without it a
        first-order problem has no stability.
    integrals : callable(s, y, p) -> sequence, optional
        Integral conditions ``integral_a^b integrals(s, y, p) ds = 0``.
    free : sequence of str
        Parameters that become unknowns (one per integral condition, or per boundary
        condition beyond ``n * order``): they are solved for, not continued.
    components : sequence of str, optional
        Names of the components (also fixes ``n``; otherwise it is inferred from
        ``mass`` or from the size of ``fun``'s output).
    L : float, optional
        Truncation length of a half-line domain.
    monitor : (component, s) or str, optional
        The scalar measure of a solution: component ``component`` (index or name)
        at ``s``, or a free parameter by name; default the first component at the
        middle of the domain. It is
        stored with every point, drawn by ``elastobif plot``, bounds a branch
        (``monitor_max``) and orients the branches leaving a branch point.
    name : str
    """

    def __init__(self, fun, bc, domain, params, *, order=1, mass=None, integrals=None, free=(),
                 components=None, L=None, monitor=None, name="bvp"):
        if not callable(fun):
            raise ValueError("fun must be callable: fun(s, y, p)")
        if not callable(bc):
            raise ValueError("bc must be callable: bc(ya, yb, p)")
        if integrals is not None and not callable(integrals):
            raise ValueError("integrals must be callable: integrals(s, y, p)")
        if isinstance(order, bool) or order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        try:
            a, b = domain
        except (TypeError, ValueError):
            raise ValueError(f"domain must be a pair (a, b), got {domain!r}") from None
        a = _finite("domain start", a)
        if isinstance(b, (int, float, np.floating)) and not isinstance(b, bool) and b == math.inf:
            if L is None:
                raise ValueError("a half-line domain (a, inf) needs L, the truncation length")
            L = _finite("L", L)
            if L <= 0:
                raise ValueError(f"L must be positive, got {L!r}")
            b = a + L
        else:
            b = _finite("domain end", b)
            if L is not None:
                raise ValueError("L is the truncation of a half-line domain (a, inf); this domain is finite")
        if not b > a:
            raise ValueError(f"domain must have a < b, got ({a!r}, {b!r})")
        if not isinstance(params, dict) or not params:
            raise ValueError("params must be a non-empty dict of name: start value")
        self.params = {}
        for k, v in params.items():
            if not isinstance(k, str) or not k:
                raise ValueError(f"parameter names must be non-empty strings, got {k!r}")
            self.params[k] = _finite(f"params[{k!r}]", v)
        free = tuple(free) if not isinstance(free, str) else (free,)
        for f_ in free:
            if f_ not in self.params:
                raise ValueError(f"free parameter {f_!r} is not in params ({', '.join(self.params)})")
        if len(set(free)) != len(free):
            raise ValueError(f"free lists a parameter twice: {free!r}")
        self.fun, self.bc, self.integrals = fun, bc, integrals
        self.domain = (a, b)
        self.half_line = L is not None
        self.order = order
        self.free = free
        self.name = str(name)
        n = self._components(components, mass)
        self.n = n
        self.components = tuple(components) if components is not None else tuple(f"y{i}" for i in range(n))
        self.monitor = self._monitor(monitor)
        self.mass = self._mass(mass)
        self._check_counts()

    # -- construction helpers ------------------------------------------------
    def _pdict(self, p_sym=None, free_sym=None):
        names = list(self.params)
        if p_sym is None:
            p_sym = ca.SX.sym("p", len(names))
        out = Params()
        for i, k in enumerate(names):
            out[k] = p_sym[i]
        if free_sym is not None:
            for j, k in enumerate(self.free):
                out[k] = free_sym[j]
        return out

    def _components(self, components, mass):
        if components is not None:
            if isinstance(components, str) or not all(isinstance(c, str) for c in components) or not components:
                raise ValueError(f"components must be a sequence of names, got {components!r}")
            return len(components)
        if mass is not None:
            m = np.asarray(mass, dtype=float)
            if self.order == 2 and m.ndim == 1:
                return m.size
            if self.order == 1 and m.ndim == 2:
                return m.shape[0]
        # infer n from fun: the size of its output for a y of size n * order
        a = self.domain[0]
        p = self._pdict()
        for n in range(1, _MAX_COMPONENTS + 1):
            y = ca.SX.sym("y", n * self.order)
            try:
                out = _as_column(self.fun(a, y, p), "fun")
            except Exception:
                continue
            if out.numel() == n:
                return n
        raise ValueError("could not infer the number of components from fun: give components=(...)")

    def _monitor(self, monitor):
        a, b = self.domain
        if monitor is None:
            return 0, 0.5 * (a + b)
        if isinstance(monitor, str):
            if monitor not in self.free:
                raise ValueError(f"monitor {monitor!r}: a name alone must be a free parameter "
                                 f"({', '.join(self.free) or 'none'}); a component needs (component, s)")
            return monitor, None
        try:
            comp, at = monitor
        except (TypeError, ValueError):
            raise ValueError(f"monitor must be a pair (component, s), got {monitor!r}") from None
        if isinstance(comp, str):
            if comp not in self.components:
                raise ValueError(f"monitor component {comp!r} is not one of {self.components}")
            comp = self.components.index(comp)
        if isinstance(comp, bool) or not isinstance(comp, (int, np.integer)) or not 0 <= comp < self.n:
            raise ValueError(f"monitor component must be a name or an index below {self.n}, got {comp!r}")
        at = _finite("monitor position", at)
        if not a <= at <= b:
            raise ValueError(f"monitor position {at!r} lies outside the domain [{a:g}, {b:g}]")
        return int(comp), at

    @property
    def monitor_name(self):
        """How the monitor reads: e.g. ``"u(0.5)"``."""
        comp, at = self.monitor
        if at is None:
            return comp
        return f"{self.components[comp]}({at:g})"

    def _mass(self, mass):
        n = self.n
        if self.order == 2:
            m = np.ones(n) if mass is None else np.asarray(mass, dtype=float)
            if m.shape != (n,) or not np.all(np.isfinite(m)):
                raise ValueError(f"mass of an order-2 problem must be {n} finite factors, got {mass!r}")
            return m
        if mass is None:
            return None
        m = np.asarray(mass, dtype=float)
        if m.shape != (n, n) or not np.all(np.isfinite(m)):
            raise ValueError(f"mass of a first-order problem must be a finite ({n}, {n}) matrix, got {mass!r}")
        return m

    def _check_counts(self):
        n, k = self.n, self.order
        p = self._pdict(free_sym=ca.SX.sym("q", len(self.free)))
        ya, yb = ca.SX.sym("ya", n * k), ca.SX.sym("yb", n * k)
        out = _as_column(_call(self.bc, "bc", ya, yb, p), "bc")
        self.n_bc = out.numel()
        self.n_int = 0
        if self.integrals is not None:
            y = ca.SX.sym("y", n * k)
            self.n_int = _as_column(_call(self.integrals, "integrals", self.domain[0], y, p), "integrals").numel()
        y = ca.SX.sym("y", n * k)
        f = _as_column(_call(self.fun, "fun", self.domain[0], y, p), "fun")
        if f.numel() != n:
            raise ValueError(f"fun returns {f.numel()} entries for {n} components")
        need = n * k + len(self.free)
        if self.n_bc + self.n_int != need:
            raise ValueError(
                f"{self.n_bc} boundary and {self.n_int} integral conditions for {n} components of order {k} "
                f"and {len(self.free)} free parameters: {need} conditions are needed")

    @property
    def has_stability(self):
        """True when ``mass`` defines the time evolution that stability refers to."""
        return self.mass is not None

    @property
    def param_names(self):
        return tuple(self.params)

    @property
    def length(self):
        return self.domain[1] - self.domain[0]

    def discretise(self, basis="chebyshev", N=32, tol=1e-10):
        """The problem collocated on ``basis`` with degree ``N``: a :class:`Discretisation`."""
        return discretisation(self, basis, N, tol)

    def __repr__(self):
        return (f"BVP({self.name!r}, n={self.n}, order={self.order}, domain={self.domain}, "
                f"params={self.params}, free={self.free})")


def _collocation_points(kind, m, a, b):
    """``m`` interior points of the second grid on ``[a, b]``, ascending."""
    if kind == "chebyshev":
        x = -np.cos((2 * np.arange(m) + 1) * np.pi / (2 * m))
    else:
        x = npleg.leggauss(m)[0]
    return a + 0.5 * (b - a) * (x + 1.0)


class Discretisation:
    """A :class:`BVP` collocated on one basis: nodes, compiled residual, BVP system.

    Attributes
    ----------
    basis : Basis
        On ``[0, b - a]``; the nodes in the problem's coordinate are ``s``.
    s : ndarray, shape (N+1,)
    layout : Layout
    compiled : CompiledBVP
    system : BVPSystem
    symbols : tuple
        ``(x, p, g, A)``: the state and parameter symbols, the nonlinear part and
        the constant linear part of the residual (for augmented systems: folds).
    """

    def __init__(self, prob, basis, N, tol=1e-10):
        if basis not in BASES:
            raise ValueError(f"basis must be one of {BASES}, got {basis!r}")
        a, b = prob.domain
        self.problem = prob
        self.basis = cached_basis(basis, int(N), float(b - a))
        self.N = N = int(N)
        self.s = a + self.basis.S
        n, k = prob.n, prob.order
        self.layout = Layout(n, N, prob.free)
        nn = N + 1
        m = nn - k
        sc = _collocation_points(basis, m, a, b)
        P = self.basis.interpolate(np.eye(nn), sc - a)              # (m, N+1)
        D = self.basis.D
        Dk = D if k == 1 else self.basis.D2
        PDk = P @ Dk
        nx = self.layout.size
        Y = ca.SX.sym("y", n * nn)
        q = ca.SX.sym("q", len(prob.free))
        mon = ca.SX.sym("m")
        x = ca.vertcat(Y, q, mon)
        psym = ca.SX.sym("p", len(prob.params))
        pd = prob._pdict(psym, q)
        cols = [np.arange(i * nn, (i + 1) * nn) for i in range(n)]
        Yc = [Y[i * nn:(i + 1) * nn] for i in range(n)]
        A = np.zeros((nx, nx))
        # derivatives at the nodes, built only where used (order 2)
        DY = [ca.mtimes(ca.DM(D), Yc[i]) for i in range(n)] if k == 2 else None
        z = ca.SX.sym("z", n) if k == 2 else None      # stand-in for y' at a node
        f_nl = [[None] * nn for _ in range(n)]
        uses_z = False
        node_args = []
        for j in range(nn):
            yj = ca.vertcat(*[Yc[i][j] for i in range(n)])
            var = yj if k == 1 else ca.vertcat(yj, z)
            fj = _as_column(_call(prob.fun, "fun", float(self.s[j]), var, pd), "fun")
            if fj.numel() != n:
                raise ValueError(f"fun returns {fj.numel()} entries at s = {self.s[j]:g} for {n} components")
            Jf = ca.jacobian(fj, var)
            for i in range(n):
                const = []
                for v in range(var.numel()):
                    e = Jf[i, v]
                    if e.is_constant():
                        c = float(ca.DM(e))
                        const.append(v)
                        if c != 0.0:
                            # -c y_v at node j, seen through P (or -c (D y)_j for a derivative)
                            if v < n:
                                A[i * m:(i + 1) * m, cols[v][j]] -= c * P[:, j]
                            else:
                                A[i * m:(i + 1) * m, cols[v - n]] -= c * np.outer(P[:, j], D[j])
                fi = fj[i]
                if const:
                    fi = ca.substitute(fi, ca.vertcat(*[var[v] for v in const]), ca.SX.zeros(len(const)))
                if k == 2 and ca.depends_on(fi, z):
                    uses_z = True
                    fi = ca.substitute(fi, z, ca.vertcat(*[DY[c_][j] for c_ in range(n)]))
                f_nl[i][j] = fi
            node_args.append(yj if k == 1 else ca.vertcat(yj, *[DY[c_][j] for c_ in range(n)]))
        # a pointwise nonlinear part (no derivatives in it) is handed to CasADi as it is,
        # node by node, and seen through P by CompiledBVP's left factor (NumPy forms
        # P times its sparse Jacobian); one that involves y' is dense anyway
        pointwise = not uses_z
        rows = []
        for i in range(n):
            A[i * m:(i + 1) * m, cols[i]] += PDk
            fi = ca.vertcat(*f_nl[i])
            rows.append(-fi if pointwise else -ca.mtimes(ca.DM(P), fi))
        ya, yb = node_args[0], node_args[-1]
        rows.append(_as_column(_call(prob.bc, "bc", ya, yb, pd), "bc"))
        if prob.integrals is not None:
            w = self.basis.w
            acc = 0
            for j in range(nn):
                acc = acc + w[j] * _as_column(_call(prob.integrals, "integrals", float(self.s[j]), node_args[j], pd),
                                              "integrals")
            rows.append(acc)
        # the monitor row: m - y_c(s_m) = 0, all linear
        comp, at = prob.monitor
        A[nx - 1, nx - 1] = 1.0
        if at is None:       # a free parameter
            A[nx - 1, n * nn + prob.free.index(comp)] = -1.0
        else:
            A[nx - 1, cols[comp]] = -self.basis.interpolate(np.eye(nn), np.array([at - a]))[0]
        rows.append(ca.SX(1, 1))
        g = ca.vertcat(*rows)
        n_ode = n * (nn if pointwise else m)
        if g.numel() - n_ode + n * m != nx:
            raise ValueError(f"the collocated problem has {g.numel() - n_ode + n * m} equations for {nx} unknowns")
        left = None
        if pointwise:
            left = np.zeros((nx, g.numel()))
            for i in range(n):
                left[i * m:(i + 1) * m, i * nn:(i + 1) * nn] = P
            left[n * m:, n_ode:] = np.eye(nx - n * m)
        name = f"{prob.name}_{basis}_{N}"
        if left is None:
            self.compiled = CompiledBVP(x, psym, g, name=name, linear=A)
        else:
            self.compiled = _PointwiseBVP(x, psym, g, name=name, linear=A, left=left, blocks=(n, m, nn))
        # (x, p, g, A) with the residual A x + g, for augmented systems (folds)
        self.symbols = (x, psym, g if left is None else ca.mtimes(ca.DM(left), g), A)
        # M: the ODE rows see the mass through P; boundary and integral rows are algebraic
        B = np.zeros((nx, nx))
        if prob.mass is not None:
            for i in range(n):
                if k == 2:
                    B[i * m:(i + 1) * m, cols[i]] = prob.mass[i] * P
                else:
                    for c_ in range(n):
                        if prob.mass[i, c_] != 0.0:
                            B[i * m:(i + 1) * m, cols[c_]] = prob.mass[i, c_] * P
        self.mass = B
        # the monitor is a function of y: no weight of its own in the arclength
        weights = np.concatenate([self.basis.w] * n + [np.ones(len(prob.free)), [0.0]])
        self.system = BVPSystem(self.compiled, weights, B, prob.param_names, check=None, monitor=nx - 1,
                                resolved=self._resolved_check(tol), certify=None, trivial=None)
        self.tol = tol

    def _resolved_check(self, tol):
        def resolved(x, p):
            t = self.error(x)
            if t > tol:
                return f"coefficient tail {t:.1e} > tol (N too small)"
            return None
        return resolved

    def error(self, x):
        """Discretisation error estimate of state ``x``: the largest of the last three
        polynomial coefficients of any component (absolute)."""
        Yv = self.layout.values(x)
        return float(np.abs(self.basis.last_coefficients(Yv.T)).max())

    def solution(self, x, p=None):
        """The :class:`Solution` of state ``x`` (parameters ``p``, a dict, optional)."""
        return Solution(self.basis, self.problem.domain[0], self.layout.n, self.layout.free,
                        np.asarray(x, dtype=float).copy(), dict(p or {}))

    def transfer(self, x, other):
        """State ``x`` of ``other`` (a Discretisation of the same problem) on this one."""
        Yv = other.layout.values(x)
        M = _interpolation_matrix(other.basis.kind, other.N, self.basis.kind, self.N, self.basis.L)
        out = Yv @ M.T
        return np.concatenate([out.ravel(), np.asarray(x[other.layout.n * (other.N + 1):], dtype=float)])

    def decay_rate(self, x):
        """``log rho`` of the geometric decay ``|a_k| ~ rho**-k`` of the polynomial
        coefficients of ``x`` (the largest over the components, fitted over the upper
        half of the degrees); 0 when they do not decay."""
        a = np.abs(self.basis.coefficients(self.layout.values(x).T)).max(axis=1)
        k = np.arange(a.size)
        upper = k >= a.size // 2
        top = float(a.max())
        if not top > 0:
            return math.inf          # zero: resolved at any degree
        la = np.log(np.maximum(a[upper], 1e-17 * top))
        slope = np.polyfit(k[upper], la, 1)[0]
        return max(0.0, -float(slope))

    def relative_error(self, v):
        """:meth:`error` of ``v`` relative to its largest nodal value (for a direction:
        a null vector, an eigenvector)."""
        top = float(np.abs(self.layout.values(v)).max())
        return self.error(v) / top if top > 0 else 0.0

    def needed_N(self, x, tol, margin=1e-3):
        """The degree at which the coefficients of ``x`` would fall to ``margin * tol``,
        extrapolated from their geometric decay (twice ``N`` when they do not decay);
        at least 1.25 times ``N``, at most 3 times, even."""
        rate = self.decay_rate(x)
        tail = max(self.error(x), np.finfo(float).tiny)
        if tail <= margin * tol:
            return self.N
        if rate < 1e-2:
            N_new = 2 * self.N
        else:
            N_new = self.N + math.log(tail / (margin * tol)) / rate
        N_new = min(max(N_new, 1.25 * self.N), 3 * self.N)
        return int(math.ceil(N_new / 2) * 2)

    def state(self, func, params=None):
        """The state ``x`` of the profile ``func(s) -> (n, len(s))`` (free parameters from
        ``params``, default their start values; the monitor consistent with it)."""
        prob = self.problem
        Yv = self.basis_values(func)
        vals = dict(prob.params)
        vals.update(params or {})
        x = np.concatenate([Yv.ravel(), [vals[k] for k in prob.free], [0.0]])
        comp, at = prob.monitor
        if at is None:
            x[-1] = vals[comp]
        else:
            x[-1] = float(self.basis.interpolate(Yv[comp], np.array([at - prob.domain[0]]))[0])
        return x

    def basis_values(self, func):
        """``func(s)`` at the nodes, shape ``(n, N + 1)``."""
        return np.asarray(func(self.s), dtype=float).reshape(self.layout.n, self.N + 1)


class Solution:
    """A stored solution: ``sol(s)`` gives ``y`` at ``s``, shape ``(n, len(s))``, as
    ``scipy.integrate.solve_bvp``'s ``sol``.

    Attributes
    ----------
    s : ndarray, shape (N+1,)
        The collocation nodes.
    y : ndarray, shape (n, N+1)
        The nodal values.
    params : dict
        Every parameter at this point, the free ones as solved for.
    monitor : float
    """

    def __init__(self, basis, a, n, free, x, params):
        self.basis = basis
        self.a = float(a)
        self.x = np.asarray(x, dtype=float)
        nn = basis.N + 1
        self.y = self.x[: n * nn].reshape(n, nn)
        self.s = self.a + basis.S
        self.params = dict(params)
        for j, name in enumerate(free):
            self.params[name] = float(self.x[n * nn + j])
        self.monitor = float(self.x[-1])

    @property
    def domain(self):
        return self.a, self.a + self.basis.L

    def _local(self, s):
        s = np.asarray(s, dtype=float)
        flat = np.atleast_1d(s).ravel()
        a, b = self.domain
        slack = 1e-12 * max(1.0, b - a)
        if np.any(flat < a - slack) or np.any(flat > b + slack):
            raise ValueError(f"s must lie in the domain [{a:g}, {b:g}]")
        return s, np.clip(flat, a, b) - a

    def __call__(self, s):
        s, loc = self._local(s)
        out = self.basis.interpolate(self.y.T, loc).T
        return out if s.ndim else out[:, 0]

    def derivative(self, s):
        """``y'`` at ``s``, shape ``(n, len(s))``."""
        s, loc = self._local(s)
        out = self.basis.interpolate((self.basis.D @ self.y.T), loc).T
        return out if s.ndim else out[:, 0]

    def l2(self):
        """``sqrt(integral of sum_i y_i**2 ds)``: AUTO-07p's L2 norm."""
        return float(math.sqrt(float(np.sum(self.basis.w * np.sum(self.y ** 2, axis=0)))))


class _PointwiseBVP(CompiledBVP):
    """:class:`CompiledBVP` with ``left = [[blockdiag(P, ..., P), 0], [0, I]]`` and a
    nonlinear part that is pointwise on the collocation rows: the Jacobian of
    ``f_i`` at node ``j`` with respect to ``y_c`` at node ``j`` is a diagonal per pair
    ``(i, c)``, so ``P @ dg/dx`` is ``P * d_ic`` (columns scaled): one dense, contiguous
    update per pair instead of a scatter of ``N**2`` entries. Every other nonzero
    (free parameters, the boundary and integral rows) goes through the scatter."""

    def __init__(self, x, p, g, name, linear, left, blocks):
        n, m, nn = blocks
        super().__init__(x, p, g, name=name, linear=linear, left=left)
        rows, cols = self._g_rows, self._g_cols
        ode = rows < n * nn
        i_r, j_r = np.divmod(rows, nn)
        c_c, j_c = np.divmod(cols, nn)
        diag = ode & (cols < n * nn) & (j_r == j_c)
        self._pairs = sorted(set(zip(i_r[diag].tolist(), c_c[diag].tolist())))
        index = {pc: q for q, pc in enumerate(self._pairs)}
        self._diag_nz = np.flatnonzero(diag)
        self._diag_pos = np.array([index[(i, c)] for i, c in zip(i_r[diag], c_c[diag])], dtype=np.intp) * nn \
            + j_r[diag]
        self._dvals = np.zeros(len(self._pairs) * nn)
        self._blk = (n, m, nn)
        self._P = np.array(left[:m, :nn], order="F")
        rest = np.flatnonzero(~diag)
        self._setup_left(left, rows[rest], cols[rest], self.n)
        self._left_src = rest[self._left_src]

    def _assemble(self, x, p, r, Jx, J_mem, flat):
        super()._assemble(x, p, r, Jx, J_mem, flat)
        n, m, nn = self._blk
        d = self._dvals
        d.fill(0.0)
        d[self._diag_pos] = self._nz[self._diag_nz]
        P = self._P
        for q, (i, c) in enumerate(self._pairs):
            Jx[i * m:(i + 1) * m, c * nn:(c + 1) * nn] += P * d[q * nn:(q + 1) * nn]


@lru_cache(maxsize=64)
def _interpolation_matrix(kind_from, N_from, kind_to, N_to, L):
    """Nodal values on ``(kind_to, N_to)`` from those on ``(kind_from, N_from)``, both on
    ``[0, L]``: a matrix of shape ``(N_to + 1, N_from + 1)``."""
    src, dst = cached_basis(kind_from, N_from, L), cached_basis(kind_to, N_to, L)
    return src.interpolate(np.eye(N_from + 1), dst.S)


_CACHE = {}


def discretisation(prob, basis, N, tol=1e-10):
    """Cached :class:`Discretisation` per ``(problem, basis, N, tol)`` (built once: the
    CasADi graph is the expensive part)."""
    key = (id(prob), basis, int(N), float(tol))
    d = _CACHE.get(key)
    if d is None or d.problem is not prob:
        d = _CACHE[key] = Discretisation(prob, basis, int(N), tol)
        if len(_CACHE) > 64:
            _CACHE.pop(next(iter(_CACHE)))
    return d
