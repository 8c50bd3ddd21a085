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
from elastobif.core.stability import (SpectrumTracker, axis_disc, det_sign_count, full_count, gershgorin,
                                      joint_gershgorin, perron_scaling, stale_column)

from _scenes import BUCKLING_PLATE, DEFAULT_PLATE


@pytest.fixture
def checked(monkeypatch):
    """Force the tracker at every size and compare every count it gives with a full
    solve; returns the list of (parameter, count, full count) compared."""
    monkeypatch.setattr(C, "TRACK_N", 0)
    seen = []
    orig = C.Continuation.add_eigen

    def add_eigen(self, pt, Jx=None, ref=None):
        orig(self, pt, Jx, ref)
        if self.sparse or pt.n_unstable < 0:
            return
        _, J, _ = self.system.compiled.eval(pt.y[:-1], self._params(pt.lam))
        # (None on a crossing, a located special point: either count is right there)
        m = full_count(J, self.system.mass)
        if m is not None:
            seen.append((pt.lam, pt.n_unstable, m, self.tracked))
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


def _path(case):
    """``lam(t)`` and the basis ``X0 + t E`` of the paths below (cond(X0) = 10)."""
    rng = np.random.default_rng(7)
    n = 12
    base = [-3.0, -4.5, -6.0, -8.0, -11.0, -15.0, -20.0, -30.0]
    if case == "close crossings":
        def lam(t):
            return [t - 0.5, t - 0.51, t - 0.52, -1.0 - t] + base
    elif case == "near equal":
        def lam(t):
            return [t - 0.5, t - 0.5 + 1e-7, -1.0, -1.5] + base
    elif case == "one crossing":
        def lam(t):
            return [t - 0.5, -1.0, -1.5, -2.0] + base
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
    return lam, X0, E


@pytest.mark.parametrize("case", ["close crossings", "near equal", "one crossing", "pair from two real"])
def test_axis_disc_and_joint_scaling_never_give_a_wrong_count(case):
    """Along the same exact paths, in the basis of t = 0 renewed only where nothing
    certifies: every count from one disc on the axis and ``sign det A``
    (:func:`axis_disc`, :func:`det_sign_count`) is the exact one, and so is every
    count of two consecutive points in one joint Perron scaling; one real crossing
    alone is settled that way next to it (within 0.01 of the crossing, where its
    disc meets the axis)."""
    lam, X0, E = _path(case)
    tr = SpectrumTracker()
    by_det, near, joint, prev = 0, 0, 0, None
    for t in np.linspace(0.0, 1.0, 401):
        ev = lam(t)
        A = _matrix(ev, X0 + t * E)
        exact = sum(1 for v in ev if np.real(v) > 0)
        got = tr.discs(A)
        if got is None:
            tr.reset(A)
            prev = None
            continue
        G, margin = got
        if prev is not None and prev[0] == tr.epoch:
            both = joint_gershgorin(prev[1], prev[2], G, margin)
            if both is not None:
                assert both[0].d is both[1].d
                assert int(np.count_nonzero(both[0].c.real > 0)) == prev[3], (case, t)
                assert int(np.count_nonzero(both[1].c.real > 0)) == exact, (case, t)
                joint += 1
        prev = (tr.epoch, G, margin, exact)
        if gershgorin(G, margin) is not None:
            continue
        ax = axis_disc(G, margin)
        n_u = det_sign_count(A, ax[1].c, ax[0]) if ax is not None else None
        if n_u is not None:
            # on the axis exactly (t = 0.5 here) either count is right
            assert n_u == exact or min(abs(np.real(v)) for v in ev) == 0.0, (case, t)
            by_det += 1
            near += abs(t - 0.5) < 0.01
        else:
            tr.reset(A)
            prev = None
    assert joint > 100, joint
    if case == "one crossing":
        # the step onto the crossing (t = 0.5) is settled by sign det, without a new basis
        assert near >= 1, (by_det, near)
    if case == "near equal":
        # two eigenvalues 1e-7 apart share every disc: never one disc alone on the axis
        assert by_det == 0


def test_perron_scaling_against_a_closed_form():
    """``G = [[-1, a], [b, -1]]`` has the eigenvalues ``-1 +- sqrt(ab)``: for ``a = 10``
    no unscaled disc avoids the axis, a scaling does iff ``ab < 1`` (both stable),
    and where ``ab > 1`` (one unstable) nothing is certified."""
    for a, b, stable in ((10.0, 0.01, True), (10.0, 0.099, True), (10.0, 0.11, False), (10.0, 1.0, False)):
        G = np.array([[-1.0, a], [b, -1.0]])
        F = np.abs(G - np.diag(np.diag(G)))
        d = perron_scaling(F, np.ones(2))
        g = gershgorin(G, 0.0)
        if stable:
            assert d is not None and g is not None
            assert int(np.count_nonzero(g.c.real > 0)) == 0
            assert np.all(g.r < 1.0)
        else:
            assert g is None
            assert d is None or not np.all((F @ d) / d < 1.0)


def test_det_sign_count_against_a_closed_form():
    """One real eigenvalue ``mu`` near the axis beside a stable complex pair and a
    stable and an unstable real one, ``A(mu) = X(mu) D X(mu)^-1`` with the basis
    turning with ``mu``; discs in the eigenbasis of ``A(0.05)``: where no scaling takes
    every disc off the axis (``|mu|`` small), disc 0 meets it alone and isolated, and
    the count is ``1 + (mu > 0)`` on either side."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    E = rng.standard_normal((5, 5))

    def A(mu):
        return _matrix([mu, complex(-2.0, 3.0), complex(-2.0, -3.0), -5.0, 4.0], Q + 0.5 * (mu - 0.05) * E)
    tr = SpectrumTracker()
    tr.reset(A(0.05))
    checked = 0
    for mu in (1e-3, -1e-3, 2e-3, -2e-3, 0.01, -0.01):
        G, margin = tr.discs(A(mu))
        g = gershgorin(G, margin)
        if g is not None:
            assert int(np.count_nonzero(g.c.real > 0)) == 1 + (mu > 0)
            continue
        ax = axis_disc(G, margin)
        assert ax is not None
        i = ax[0]
        assert abs(G[i, i].real - mu) < 0.01, "disc i is mu's"
        assert det_sign_count(A(mu), ax[1].c, i) == 1 + (mu > 0), mu
        checked += 1
    assert checked >= 4, checked


def test_axis_disc_in_the_last_scaling_settles_what_the_unscaled_discs_cannot():
    """``G(mu)`` = a strong lower and a weak upper triangle on the diagonal ``(mu, -4,
    -6, -8, -10, 3)``: unscaled, every row and column disc but the first two meets the
    axis; the Perron scaling of ``G(1)`` (the last point's) takes them off it. For
    ``|mu| <= 1e-3`` no scaling takes disc 0 off the axis, and only in that scaling is
    it the one disc on the axis, isolated: the count from ``sign det`` is then the
    exact one (LAPACK's eigenvalues of ``G(mu)``)."""
    def G(mu):
        n = 6
        M = np.tril(np.full((n, n), 1.5), -1) + np.triu(np.full((n, n), 0.002), 1)
        return M + np.diag([mu, -4.0, -6.0, -8.0, -10.0, 3.0])
    hint = gershgorin(G(1.0), 0.0)
    assert hint is not None and hint.d is not None
    for mu in (1e-3, -1e-3, 1e-4, -1e-4):
        g = G(mu)
        exact = int(np.count_nonzero(np.linalg.eigvals(g).real > 0))
        assert gershgorin(g, 0.0) is None and axis_disc(g, 0.0) is None, mu
        ax = axis_disc(g, 0.0, like=hint)
        assert ax is not None and ax[0] == 0, mu
        assert det_sign_count(g, ax[1].c, ax[0]) == exact, mu


@pytest.mark.parametrize("new, e, a", [(0.5, 0.05, 1.0), (0.5, 0.1, 1.0), (-0.5, 0.1, 0.5)])
def test_stale_column_is_the_eigenvector_that_moved(new, e, a):
    """The spectrum ``(2, -1, -3, ...)`` in an orthogonal basis ``Q``; then every
    eigenvector moves by ``e`` and the one of ``-1`` by ``a`` more, and ``-1`` goes to
    ``new``. In the old basis the discs do not certify; :func:`stale_column` names the
    column of ``-1`` (the second: the basis is sorted by real part), and once that
    column alone is renewed the discs certify the exact count."""
    rng = np.random.default_rng(5)
    n = 8
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    E = rng.standard_normal((n, n))
    lam0 = [-1.0, -3.0, -4.0, -5.0, -6.5, -8.0, 2.0, -12.0]
    X1 = Q + e * E
    X1[:, 0] = Q[:, 0] + a * (Q[:, 1] + Q[:, 6] + Q[:, 3])
    A1 = _matrix([new] + lam0[1:], X1)
    tr = SpectrumTracker()
    tr.reset(_matrix(lam0, Q))
    G, margin = tr.discs(A1)
    assert gershgorin(G, margin) is None
    cols = stale_column(G, margin)
    assert list(cols) == [1]
    assert tr.refresh(A1, cols)
    G, margin = tr.discs(A1)
    g = gershgorin(G, margin)
    assert g is not None
    assert int(np.count_nonzero(g.c.real > 0)) == int(np.count_nonzero(np.linalg.eigvals(A1).real > 0))


@pytest.mark.parametrize("case", ["close crossings", "near equal", "pair from two real"])
def test_discs_never_certify_a_wrong_count(case):
    """A path A(t) = X(t) D(t) X(t)^-1 whose exact count is known at every t, its
    eigenbasis turning with t (X(t) = X0 + t E, cond(X0) = 10): every count the
    discs certify (in the basis of an earlier t, renewed where they cannot certify)
    is the exact one. Crossings close together (three within 0.02), two nearly equal
    eigenvalues crossing together, and a real pair that meets at -0.01 and leaves as
    a complex pair that crosses at t = 0.75."""
    lam, X0, E = _path(case)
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
