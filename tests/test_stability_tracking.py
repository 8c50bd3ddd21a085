"""The certified counts of unstable eigenvalues (Gershgorin discs in an old eigenbasis,
:class:`elastobif.core.stability.SpectrumTracker`) against a full eigenvalue solve at
every point where stability is computed, and the disc certificate itself against
matrices whose spectra are known exactly.

Oracles: LAPACK's full eigenvalue solve of the same reduced operator (nothing of the
tracker), and matrices built as ``X diag(lam) X^-1`` with ``lam`` given.
"""

import math

import numpy as np
import pytest

import elastobif as eb
from elastobif.core import continuation as C
from elastobif.core.stability import SpectrumTracker, gershgorin, reduced_operator

from _scenes import BUCKLING_PLATE, DEFAULT_PLATE


@pytest.fixture
def checked(monkeypatch):
    """Force the tracker at every size and compare every count it gives with a full
    solve; returns the list of (parameter, count, full count) compared."""
    monkeypatch.setattr(C, "TRACK_N", 0)
    seen = []
    orig = C.Continuation.add_eigen

    def add_eigen(self, pt, Jx=None):
        orig(self, pt, Jx)
        if self.sparse or pt.n_unstable < 0:
            return
        _, J, _ = self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))
        A = reduced_operator(np.asarray(J), self.system.mass)
        if A is None:
            return
        lam = np.linalg.eigvals(A)
        # a point on a crossing (a located special point) has an eigenvalue on the
        # axis: either count is right there
        scale = max(1.0, float(np.abs(lam).max()))
        if np.min(np.abs(lam.real)) <= 1e-9 * scale:
            return
        seen.append((pt.lam, pt.n_unstable, int(np.count_nonzero(lam.real > 0)), self.tracked))
    monkeypatch.setattr(C.Continuation, "add_eigen", add_eigen)
    return seen


def _assert_agree(seen, min_tracked=1):
    assert seen
    bad = [(v, n, m) for v, n, m, _ in seen if n != m]
    assert bad == [], bad
    assert max(t for *_, t in seen) >= min_tracked, "the tracker certified no point"


def test_default_scene_counts(checked):
    eb.trace(eb.Plate(**DEFAULT_PLATE), "T0", 6.0, at=(3.5, 4.0), switch=True)
    _assert_agree(checked, 10)


def test_buckling_scene_counts(checked):
    """S0 to 8: the five branch points of the straight plate and the branches of BP1."""
    eb.trace(eb.Plate(**BUCKLING_PLATE), "S0", 8.0, switch=True, depth=1)
    _assert_agree(checked, 10)


def test_hysteresis_plate_counts(checked):
    """The hysteresis scene's search trace (dtheta = 0.1: the unfolded pitchfork, folds)."""
    eb.trace(eb.Plate.from_ratio(1.71, 250, 0.1, 0.1), "theta_e", 3.0, switch=True)
    _assert_agree(checked, 5)


def test_hopf_restart_counts(checked):
    """The mirror bent half of the default scene in theta_e, through its two Hopf points."""
    d0 = eb.trace(eb.Plate(**DEFAULT_PLATE), "T0", 6.0, at=(4.0,), switch=True)
    at = next(s.label for s in d0.special if s.kind == "AT" and abs(s.value - 4.0) < 1e-12 and s.phi0 > 0)
    d = eb.trace(d0.point(at), "theta_e", 0.1)
    assert [s.kind for s in d.special].count("HB") == 2
    _assert_agree(checked, 5)


@pytest.mark.parametrize("seed", range(4))
def test_random_plates_counts(checked, seed):
    """Seeded random plates (benchmarks/estimates.py's ranges): S0 in [0, 20], theta_e in
    [0.3, 2.6], traced in T0 or S0 with switching."""
    rng = np.random.default_rng(100 + seed)
    S0, th = float(rng.uniform(0, 20)), float(rng.uniform(0.3, 2.6))
    if th < math.pi / 2:
        eb.trace(eb.Plate(T0=0.0, S0=S0, theta_e=th), "T0", 6.0, switch=True, max_steps=200)
    else:
        eb.trace(eb.Plate(T0=0.25, S0=0.0, theta_e=th), "S0", max(S0, 2.0), switch=True, max_steps=200)
    _assert_agree(checked, 1)


def test_brusselator_counts(checked):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "examples"))
    from brusselator import brusselator
    eb.continuation(brusselator(), "B", stop=3.5, switch=False)
    _assert_agree(checked, 5)


def _matrix(lam, X):
    """``X D X^-1`` with ``D`` real block diagonal with the eigenvalues ``lam`` (closed
    under conjugation, a pair as consecutive entries)."""
    n = len(lam)
    D = np.zeros((n, n))
    i = 0
    while i < n:
        if np.imag(lam[i]) != 0:
            a, b = np.real(lam[i]), abs(np.imag(lam[i]))
            D[i:i + 2, i:i + 2] = [[a, b], [-b, a]]
            i += 2
        else:
            D[i, i] = np.real(lam[i])
            i += 1
    return X @ D @ np.linalg.inv(X)


@pytest.mark.parametrize("case", ["close crossings", "near equal", "pair from two real"])
def test_discs_never_certify_a_wrong_count(case):
    """A path A(t) = X(t) D(t) X(t)^-1 whose exact count is known at every t, its
    eigenbasis turning with t (X(t) = X0 + t E, cond(X0) = 10): every count the
    discs certify (in the basis of an earlier t, renewed where they cannot certify)
    is the exact one. Crossings close together (three within 0.02), two nearly equal
    eigenvalues crossing together, and a real pair that meets at -0.01 and leaves as
    a complex pair that crosses at t = 0.75."""
    rng = np.random.default_rng(7)
    n = 12
    base = [-3.0, -4.5, -6.0, -8.0, -11.0, -15.0, -20.0, -30.0]
    if case == "close crossings":
        def lam(t):
            return [t - 0.5, t - 0.51, t - 0.52, -1.0 - t] + base
    elif case == "near equal":
        def lam(t):
            return [t - 0.5, t - 0.5 + 1e-7, -1.0, -1.5] + base
    else:
        def lam(t):
            s = 0.5 - t
            if s >= 0:
                return [-0.01 + s, -0.01 - s, -1.0, -1.5] + base
            re = -0.01 + 0.04 * (t - 0.5)
            return [complex(re, s), complex(re, -s), -1.0, -1.5] + base
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    X0 = Q1 @ np.diag(np.geomspace(1.0, 10.0, n)) @ Q2
    E = 0.5 * rng.standard_normal((n, n))
    tr = SpectrumTracker()
    certified = renewed = 0
    for t in np.linspace(0.0, 1.0, 401):
        ev = lam(t)
        A = _matrix(ev, X0 + t * E)
        exact = sum(1 for v in ev if np.real(v) > 0)
        got = tr.discs(A)
        g = gershgorin(*got) if got is not None else None
        if g is not None:
            assert int(np.count_nonzero(g.c.real > 0)) == exact, (case, t)
            certified += 1
        else:
            tr.reset(A)
            renewed += 1
    assert certified > 100 and renewed >= 2, (certified, renewed)
