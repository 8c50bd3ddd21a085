"""Hopf points (kind ``"HB"``) and the crossings of the imaginary axis, on the Brusselator.

Oracle (issue 12): on ``[0, 1]`` with ``u = A``, ``v = B / A`` at both ends, the uniform
state solves the Brusselator for every ``B``, and its linearisation splits into the
modes ``sin(n pi s)``: on mode ``n`` (``k = n pi``) the 2 x 2 matrix
``[[B - 1 - D1 k**2, A**2], [-B, -A**2 - D2 k**2]]`` (time derivatives ``u_t, v_t``).
Its eigenvalues, mode by mode, are the exact spectrum: a real one crosses zero where
the determinant vanishes (a branch point), a complex pair crosses where the trace
vanishes with the determinant positive (a Hopf point, ``omega = sqrt(det)``), and the
number of unstable eigenvalues at any ``B`` is the sum over the modes. Nothing here
is computed by elastobif.
"""

import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
sys.path.insert(0, str(EXAMPLES))
from brusselator import brusselator  # noqa: E402

#: the issue's parameters and its exact special points of B in (1, 3.5)
A, D1, D2 = 1.0, 0.01, 0.02
ISSUE = [(2.296088132032681, "HB"), (2.9511598607776968, "BP"), (3.161298971572797, "BP"),
         (3.3957654030566036, "BP")]


def mode_matrix(B, n, A, D1, D2):
    k2 = (n * math.pi) ** 2
    return np.array([[B - 1 - D1 * k2, A ** 2], [-B, -A ** 2 - D2 * k2]])


def exact_special(A, D1, D2, lo, hi, n_max=40):
    """``(B, kind, omega)`` of every branch point and Hopf point of the uniform state in
    ``(lo, hi)``, in order, from the closed forms of the mode matrices."""
    out = []
    for n in range(1, n_max + 1):
        k2 = (n * math.pi) ** 2
        b_bp = (1 + D1 * k2) * (A ** 2 + D2 * k2) / (D2 * k2)
        if lo < b_bp < hi:
            out.append((b_bp, "BP", 0.0))
        b_hb = 1 + A ** 2 + (D1 + D2) * k2
        det = np.linalg.det(mode_matrix(b_hb, n, A, D1, D2))
        if lo < b_hb < hi and det > 0:
            out.append((b_hb, "HB", math.sqrt(det)))
    return sorted(out)


def exact_unstable(B, A, D1, D2, n_max=200):
    """Eigenvalues with positive real part of the uniform state at ``B``, mode by mode."""
    return sum(int(np.count_nonzero(np.linalg.eigvals(mode_matrix(B, n, A, D1, D2)).real > 0))
               for n in range(1, n_max + 1))


def omega_d2(omega, A=1.0, D1=0.01):
    """``D2`` for which mode 1's Hopf point has frequency ``omega``: with ``a = D1 pi**2``,
    ``b = D2 pi**2`` the determinant at the Hopf point is ``A**2 (1 + a) - b (A**2 + b)``."""
    a = D1 * math.pi ** 2
    b = (-A ** 2 + math.sqrt(A ** 4 + 4 * (A ** 2 * (1 + a) - omega ** 2))) / 2
    return b / math.pi ** 2


def check_diagram(diag, exact, A, D1, D2):
    """Every exact special point found in order within 1e-10, nothing else reported, and
    n_unstable equal to the modal count at every stored point but the special ones."""
    assert diag.problems() == []
    got = [(s.value, s.kind) for s in diag.special]
    assert [k for _, k in got] == [k for _, k, _ in exact], got
    assert_allclose([v for v, _ in got], [v for v, _, _ in exact], rtol=0, atol=1e-10)
    for s, (_, kind, om) in zip(diag.special, exact):
        if kind == "HB":
            assert s.label.startswith("HB")
            assert_allclose(s.omega, om, rtol=1e-9)
        else:
            assert s.omega == 0.0
    b = diag.branches[0]
    special = {s.index for s in diag.special}
    for i, (B, nu) in enumerate(zip(b.values, b.n_unstable)):
        if i not in special:
            assert nu == exact_unstable(B, A, D1, D2), f"B = {B!r}: n_unstable {nu}"


def test_issue_values_are_the_closed_forms():
    got = exact_special(A, D1, D2, 1.0, 3.5)
    assert [k for _, k, _ in got] == [k for _, k in ISSUE]
    assert_allclose([v for v, _, _ in got], [v for v, _ in ISSUE], rtol=1e-15)


def test_brusselator_issue_case():
    """The issue's check: stable up to the Hopf point, then 2, 3, 4, 5 unstable."""
    diag = eb.continuation(brusselator(), "B", stop=3.5, switch=False)
    check_diagram(diag, exact_special(A, D1, D2, 1.0, 3.5), A, D1, D2)
    b = diag.branches[0]
    idx = [s.index for s in diag.special]
    nu = np.asarray(b.n_unstable)
    for (i, j), want in zip(zip([-1] + idx, idx + [len(nu)]), [0, 2, 3, 4, 5]):
        assert np.all(nu[i + 1:j] == want), (want, nu[i + 1:j].tolist())
    # the Hopf point: a pair +- i omega on the axis in the stored leading eigenvalues
    hb = diag.special[0]
    lead = np.asarray(b.eigenvalues[hb.index])
    k = np.argmin(np.abs(lead - 1j * hb.omega))
    assert abs(lead[k].real) <= 1e-8 and abs(lead[k].imag - hb.omega) <= 1e-8


@pytest.mark.parametrize("omega", [0.1, 0.02])
@pytest.mark.parametrize("up", [True, False])
def test_hopf_next_to_a_branch_point(omega, up):
    """Mode 1's Hopf point with a small frequency: its pair meets on the real axis just
    after the crossing, near the axis, and one of the two crosses back at mode 1's
    branch point (0.015 and 6e-4 further on in B): crossings close together, two
    nearly equal eigenvalues, and a complex pair born from two real ones near the axis
    (going down in B). Before them the branch points of modes 2 and 3."""
    d2 = omega_d2(omega)
    lo, hi = 1.0, 2.8
    exact = exact_special(A, D1, d2, lo, hi)
    hb = next(v for v, k, _ in exact if k == "HB")
    assert_allclose(np.linalg.det(mode_matrix(hb, 1, A, D1, d2)), omega ** 2, rtol=1e-12)
    start, stop = (lo, hi) if up else (hi, lo)
    diag = eb.continuation(brusselator(A, D1, d2, B=start), "B", stop=stop, switch=False)
    check_diagram(diag, exact if up else exact[::-1], A, D1, d2)


def test_a_real_pair_meeting_off_the_axis_is_no_hopf_point():
    """The issue's parameters from B = 2.2 down to 0.3 (below the Hopf point): mode 3's
    real pair meets and turns complex near B = 1.78 and back to real near B = 0.44, at
    real part about -1.4 and -2.1, far from the axis. No special point, nothing noted,
    n_unstable 0 everywhere."""
    meetings = []
    Bs = np.linspace(0.3, 2.2, 1901)
    for n in range(1, 8):
        disc = np.array([np.trace(m) ** 2 - 4 * np.linalg.det(m) for m in (mode_matrix(B, n, A, D1, D2) for B in Bs)])
        for i in np.flatnonzero(np.diff(np.sign(disc)) != 0):
            meetings.append((n, Bs[i], 0.5 * np.trace(mode_matrix(Bs[i], n, A, D1, D2))))
    assert [m[0] for m in meetings] == [3, 3] and all(m[2] < -1.0 for m in meetings), meetings
    diag = eb.continuation(brusselator(B=2.2), "B", stop=0.3, switch=False)
    assert diag.special == []
    assert diag.problems() == []
    assert all(nu == 0 for nu in diag.branches[0].n_unstable)


def test_hopf_point_archived_and_shown(tmp_path):
    diag = eb.continuation(brusselator(), "B", stop=2.5, switch=False)
    (hb,) = [s for s in diag.special if s.kind == "HB"]
    assert hb.label == "HB1"
    diag.save(tmp_path / "b.h5")
    back = eb.load(tmp_path / "b.h5")
    (hb2,) = back.special
    assert (hb2.kind, hb2.label, hb2.index) == ("HB", "HB1", hb.index)
    assert hb2.value == hb.value and hb2.omega == hb.omega
    assert "HB1" in back.table() and f"omega={hb.omega:.10g}" in back.table()
    assert back.summary()["special"][0]["omega"] == hb.omega


def test_restart_from_a_hopf_point():
    """From HB1 back down in B: the start is the Hopf point (no second one found at it),
    and the branch below is stable."""
    diag = eb.continuation(brusselator(), "B", stop=2.5, switch=False)
    back = eb.continuation(diag.point("HB1"), "B", stop=2.2, switch=False, problem=brusselator())
    assert back.special == [] and back.problems() == []
    assert all(nu == 0 for nu in back.branches[0].n_unstable[1:])


def test_example_script():
    ns = runpy.run_path(str(EXAMPLES / "brusselator.py"), run_name="example")
    diag = ns["main"](quiet=True)
    assert [s.kind for s in diag.special] == [k for _, k in ISSUE]
    assert_allclose([s.value for s in diag.special], [v for v, _ in ISSUE], rtol=0, atol=1e-10)
