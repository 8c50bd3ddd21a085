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
from elastobif.core.continuation import ContPoint, Continuation, ContinuationOptions, _near_crossings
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


@pytest.mark.parametrize("N", [48, 96])
def test_elastica_one_step_over_two_branch_points(N):
    """theta'' + P sin(theta) = 0, Neumann ends: one step of 80 from P = 20 spans
    P = 4 pi**2 and 9 pi**2, and det Jx has the same sign at both ends. N = 48 takes
    the dense count (n <= NEAR_DENSE_N), N = 96 the subspace iteration."""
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
    if N == 96:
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
