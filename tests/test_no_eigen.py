"""Without eigenvalues (``eigen=False``), no two crossings of det Jx in one step go unseen.

Oracles: the exact onset of the straight plate (elastobif.plate.linear, Airy functions,
nothing of the solver), the branch points ``P = (k pi)**2`` of the elastica's trivial
branch, and near-zero spectra written out by hand.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.core import continuation as C
from elastobif.core.continuation import (ContPoint, Continuation, ContinuationOptions, _chord_certificate,
                                         _near_crossings)
from elastobif.core.newton import lu_factor
from elastobif.plate.linear import onset_roots

sys.path.insert(0, str(Path(__file__).parent))
from test_bvp_core import elastica  # noqa: E402


def test_plate_35_branch_points_without_eigenvalues():
    """S0 from 0 to 30 on the straight plate at theta_e = 2pi/3: the 35 exact onsets,
    spaced down to 0.6 against a step of 1.2 (without the step control: 13 found)."""
    T0, th = 0.25, 2 * math.pi / 3
    d = eb.trace(eb.Plate(T0=T0, theta_e=th), "S0", 30.0, eigen=False, switch=False)
    exact = onset_roots("S0", {"T0": T0, "theta_e": th}, 0.0, 30.0)
    assert len(exact) == 35
    found = np.sort([s.value for s in d.special if s.kind == "BP"])
    assert len(found) == len(exact)
    assert_allclose(found, exact, rtol=1e-9, atol=0)
    assert d.problems() == []


@pytest.mark.parametrize("N", [48, 160])
def test_elastica_one_step_over_two_branch_points(N):
    """theta'' + P sin(theta) = 0, Neumann ends: one step of 80 from P = 20 spans
    P = 4 pi**2 and 9 pi**2, and det Jx has the same sign at both ends. N = 48 takes
    the dense count (n <= NEAR_DENSE_N), N = 160 the subspace iteration."""
    sysm = elastica(N)
    assert (sysm.n <= C.NEAR_DENSE_N) == (N == 48)
    opts = ContinuationOptions(tol=1e-10, ds=80.0, ds_max=80.0, eigen=False)
    cont = Continuation(sysm, np.array([20.0]), 0, opts)
    t0 = np.zeros(sysm.n + 1)
    t0[-1] = 1.0
    first = cont.initial_point(np.append(np.zeros(sysm.n), 20.0), t0)
    res = cont.run(first, 20.0, 100.0, 100.0)
    assert res.end_reason == "stop"
    assert res.points[0].det_sign == res.points[-1].det_sign
    bps = [res.points[i].lam for i in res.special if res.points[i].kind == "BP"]
    assert_allclose(bps, [(2 * np.pi) ** 2, (3 * np.pi) ** 2], rtol=1e-9, atol=0)
    assert res.notes == []
    assert all(q.n_unstable == -1 for q in res.points)      # no eigenvalues were stored
    # the step over both has the same sign of det Jx at its ends: the chord certificate
    # must refuse it (Jx is affine in P on the trivial branch: the chord is the path)
    if N == 48:
        assert cont.cert_refused >= 1
    if N == 160:
        assert cont.near_iterations and all(q.near is not None for q in res.points[1:] if not q.kind)


def _pt(near, vectors):
    pt = ContPoint(np.zeros(2), np.zeros(2), 1.0, 0.0)
    pt.near = np.asarray(near, dtype=complex)
    pt.near_vectors = np.asarray(vectors, dtype=complex)
    return pt


def test_near_crossings_follow_eigenvectors_not_values():
    """A spectrum spaced 0.7 that moves by 0.4: by value, -0.25 would be paired with
    -0.55 (no crossing); by its eigenvector it goes to 0.15 (one crossing)."""
    la = [-0.25, 0.45, -0.95, 1.15, -5.0, 5.0]
    lb = [v + 0.4 for v in la]
    E = np.eye(8)[:, :6]
    assert _near_crossings(_pt(la, E), _pt(lb, E)) == 1
    # both ends' eigenvalues listed by magnitude (the order add_near gives): the pairing
    # follows the vectors, whatever the order
    o = np.argsort(np.abs(lb))
    assert _near_crossings(_pt(la, E), _pt(np.array(lb)[o], E[:, o])) == 1
    # two eigenvalues crossing, in opposite directions
    lc = [0.25, -0.15, -0.95, 1.15, -5.0, 5.0]
    assert _near_crossings(_pt(la, E), _pt(lc, E)) == 2


def test_near_crossings_complex_pair_and_untrusted_steps():
    v = np.zeros((8, 6), dtype=complex)
    v[0, 0], v[1, 0] = 1 / math.sqrt(2), 1j / math.sqrt(2)
    v[:, 1] = v[:, 0].conj()
    v[2:6, 2:6] = np.eye(4)
    la = [-0.1 + 1j, -0.1 - 1j, -2.0, 2.5, -6.0, 6.0]
    lb = [0.1 + 1j, 0.1 - 1j, -2.0, 2.5, -6.0, 6.0]
    # a complex pair crossing the imaginary axis: no real crossing (det Jx keeps its sign)
    assert _near_crossings(_pt(la, v), _pt(lb, v)) == 0
    E = np.eye(8)[:, :6]
    la = [-0.25, 0.45, -0.95, 1.15, -5.0, 5.0]
    # a move of a quarter of the radius or more: nothing is trusted
    assert _near_crossings(_pt(la, E), _pt([x + 1.3 for x in la], E)) is None
    # eigenvectors that turn (|cos| < NEAR_COS): not paired
    R = E.copy()
    R[:, 0] = (np.eye(8)[:, 0] + np.eye(8)[:, 6]) / math.sqrt(2)
    assert _near_crossings(_pt(la, E), _pt(la, R)) is None
    # no spectrum at one end
    assert _near_crossings(_pt(la, E), ContPoint(np.zeros(2), np.zeros(2), 1.0, 0.0)) is None


def test_unsplittable_step_is_noted(monkeypatch):
    """A step that must be split and whose midpoint does not converge says so on the
    result, instead of only in the log (elastica, one step over two branch points)."""
    sysm = elastica(48)
    opts = ContinuationOptions(tol=1e-10, ds=80.0, ds_max=80.0, eigen=False)
    cont = Continuation(sysm, np.array([20.0]), 0, opts)
    t0 = np.zeros(sysm.n + 1)
    t0[-1] = 1.0
    first = cont.initial_point(np.append(np.zeros(sysm.n), 20.0), t0)
    keller = cont.keller

    def failing_midpoint(base, s, eigen=True, guess=None, contract=False, near=False):
        pt, res = keller(base, s, eigen, guess, contract, near)
        if eigen and guess is None:          # the midpoints of events_between only
            return None, res
        return pt, res
    monkeypatch.setattr(cont, "keller", failing_midpoint)
    res = cont.run(first, 20.0, 100.0, 100.0)
    assert any("could not be" in n and "P = 20 to 100" in n for n in res.notes), res.notes


def _cert_pt(J, seed=0):
    """A point carrying the chord certificate's data for ``Jx = J``: a bordered
    matrix with a random border (seeded) and its LU."""
    J = np.asarray(J, dtype=float)
    n = J.shape[0]
    rng = np.random.default_rng(seed)
    B = np.zeros((n + 1, n + 1), order="F")
    B[:n, :n] = J
    B[:n, n] = rng.standard_normal(n)
    B[n, :n] = rng.standard_normal(n)
    B[n, n] = 3.0
    pt = ContPoint(np.zeros(n + 1), np.zeros(n + 1), 1.0, 0.0)
    pt.cert = [J, lu_factor(B.copy(order="F")), None]
    return pt


def test_chord_certificate_refuses_a_double_crossing():
    """Jx = diag(d, d, 1) to diag(-d, -d, 1): det has one sign at both ends and sigma_min
    = d is small at both, while the chord is singular at t = 1/2 (two eigenvalues cross
    together). By hand: Ja^-1 D = Jb^-1 D = diag(-2, -2, 0) up to sign, ra = rb = 2 sqrt 2,
    q = sqrt 2 >= 1, for any d."""
    for d in (1e-3, 1.0, 1e4):
        a, b = _cert_pt(np.diag([d, d, 1.0])), _cert_pt(np.diag([-d, -d, 1.0]), seed=1)
        assert np.sign(np.linalg.det(a.cert[0])) == np.sign(np.linalg.det(b.cert[0]))
        q = _chord_certificate(a, b)
        assert q >= 1.0
        assert_allclose(q, math.sqrt(2.0), rtol=1e-12, atol=0)
        # nor with a margin of nothing (the theorem says q < 1 would be false here)
        assert _chord_certificate(a, b, accept=0.0) >= 1.0
    # a full (non-diagonal) version: the same pair in another basis, Q diag Q^-1
    Q = np.linalg.qr(np.random.default_rng(3).standard_normal((5, 5)))[0] @ np.diag([1, 2, 3, 4, 5.0])
    Qi = np.linalg.inv(Q)
    a = _cert_pt(Q @ np.diag([1e-2, 1e-2, 1, 2, -3]) @ Qi)
    b = _cert_pt(Q @ np.diag([-1e-2, -1e-2, 1, 2, -3]) @ Qi, seed=2)
    assert _chord_certificate(a, b) >= 1.0


def test_chord_certificate_accepts_and_is_blind_to_row_scaling():
    """Jx = diag(1e6, 1) to diag(1.2e6, 1): sigma_min = 1 at both ends next to
    ||D||_2 = 2e5, so the Lipschitz bound of sigma_min says nothing, but
    Ja^-1 D = diag(0.2, 0): ra = 1/5, rb = 1/6, q = 1/11 (by hand). From a's side alone
    ra = 1/5 <= CERT_Q already settles it."""
    a, b = _cert_pt(np.diag([1e6, 1.0])), _cert_pt(np.diag([1.2e6, 1.0]), seed=1)
    assert_allclose(_chord_certificate(a, b), 0.2, rtol=1e-12, atol=0)
    assert_allclose(_chord_certificate(a, b, accept=0.0), 1 / 11, rtol=1e-12, atol=0)
    # both sides needed: diag(1, 1) to diag(1.8, 1): ra = 4/5 > CERT_Q, rb = 4/9, q = 2/7
    a, b = _cert_pt(np.eye(2)), _cert_pt(np.diag([1.8, 1.0]), seed=1)
    assert 0.8 > C.CERT_Q
    assert_allclose(_chord_certificate(a, b), 2 / 7, rtol=1e-12, atol=0)
    # the same Jacobians without certificate data at one end: refused
    b.cert = None
    assert _chord_certificate(a, b) == math.inf


def test_chord_certificate_settles_steps_between_branch_points():
    """The elastica's trivial branch with short steps (N = 48, the dense count): Jx is
    affine in P there, so the chord is the path; the steps away from P = 4 pi**2 and
    9 pi**2 are settled by the certificate, and both branch points are still found."""
    sysm = elastica(48)
    opts = ContinuationOptions(tol=1e-10, ds=2.0, ds_max=2.0, eigen=False)
    cont = Continuation(sysm, np.array([20.0]), 0, opts)
    t0 = np.zeros(sysm.n + 1)
    t0[-1] = 1.0
    first = cont.initial_point(np.append(np.zeros(sysm.n), 20.0), t0)
    res = cont.run(first, 20.0, 100.0, 100.0)
    assert res.end_reason == "stop"
    bps = [res.points[i].lam for i in res.special if res.points[i].kind == "BP"]
    assert_allclose(bps, [(2 * np.pi) ** 2, (3 * np.pi) ** 2], rtol=1e-9, atol=0)
    assert res.notes == []
    assert cont.cert_settled > cont.cert_refused > 0
    assert all(q.cert is None for q in res.points)      # dropped once the steps are done
