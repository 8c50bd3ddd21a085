"""The generic diagram driver (elastobif.core.driver) on systems built from the core
alone, against exact oracles: the elastica ``theta'' + P sin(theta) = 0`` with
Neumann ends (branch points at ``P = (n pi)**2``, mode ``n`` at ``P = 4 n**2 K(m)**2``,
``m = sin(theta(0)/2)**2``), and an algebraic pair of transcritical bridges whose
branch points share parameter values on different branches."""

import math

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.special import ellipk

from elastobif.core.basis import Basis
from elastobif.core.bvp import BVPSystem, CompiledBVP
from elastobif.core.continuation import ContPoint, Continuation, ContinuationOptions
from elastobif.core.driver import known_entry, start_points, trace_diagram


class Collect:
    """A trivial Recorder: every call, and the points of every branch."""

    def __init__(self):
        self.branches, self.calls, self.updates, self.forced = [], [], 0, 0

    def new_branch(self, parent, cont, first_value):
        self.branches.append(dict(parent=parent, first=first_value, points=[], labels=[], end=None, notes=None,
                                  cont=cont))
        self.calls.append("new")
        return len(self.branches) - 1

    def store(self, branch, point, label):
        b = self.branches[branch]
        b["points"].append(point)
        b["labels"].append(label)
        self.calls.append("store")

    def rewrite(self, branch, cont, points):
        b = self.branches[branch]
        assert len(points) == len(b["points"])
        b["points"], b["cont"] = list(points), cont
        self.calls.append("rewrite")

    def end_branch(self, branch, end_reason, notes):
        self.branches[branch]["end"], self.branches[branch]["notes"] = end_reason, list(notes)
        self.calls.append("end")

    def update(self, force=False):
        self.updates += 1
        self.forced += bool(force)

    def labelled(self):
        """(label, branch, index) in the order they were stored."""
        return [(lab, bi, i) for bi, b in enumerate(self.branches) for i, lab in enumerate(b["labels"]) if lab]


def elastica(N=48, resolved=None):
    """theta'' + P sin(theta) = 0 on [0, 1], theta'(0) = theta'(1) = 0, no monitor."""
    b = Basis("chebyshev", N, 1.0)
    x = ca.SX.sym("theta", N + 1)
    p = ca.SX.sym("p", 1)
    A = np.vstack((b.D[0], b.D2[1:N], b.D[N]))
    g = ca.vertcat(ca.SX(1, 1), p[0] * ca.sin(x[1:N]), ca.SX(1, 1))
    cb = CompiledBVP(x, p, g, name=f"elastica{N}", linear=A)
    mass = np.ones(N + 1)
    mass[[0, N]] = 0.0
    return BVPSystem(cb, b.w, mass, ("P",), monitor=None, resolved=resolved), b


def primary(sysm, lo, hi, **opts):
    cont = Continuation(sysm, np.array([lo]), 0, ContinuationOptions(tol=1e-10, **opts))
    return cont, start_points(cont, np.zeros(sysm.n), lo, hi)


def bp_values(n_max):
    return [(n * math.pi) ** 2 for n in range(1, n_max + 1)]


def mode_number(branch):
    """Which buckled mode a branch carries: mode n, ``theta ~ cos(n pi s)``, has n
    interior zeros."""
    y = branch["points"][-1].y[:-1]
    return int(np.count_nonzero(np.diff(np.sign(y[np.abs(y) > 1e-8 * np.abs(y).max()]))))


@pytest.fixture(scope="module")
def elastica_diagrams():
    out = {}
    for depth in (0, 1):
        sysm, _ = elastica()
        cont, firsts = primary(sysm, 1.0, 45.0, ds_max=2.0)
        rec = Collect()
        progress = []
        traced = trace_diagram(cont, firsts, 1.0, 45.0, 45.0, recorder=rec, depth=depth, progress=progress.append)
        out[depth] = (rec, traced, progress)
    return out


def test_elastica_branch_points_labelled_in_order(elastica_diagrams):
    rec, traced, _ = elastica_diagrams[1]
    labs = rec.labelled()
    assert [lab for lab, _, _ in labs] == ["BP1", "BP2"]
    assert all(bi == 0 for _, bi, _ in labs), "no branch point beyond the trivial branch's"
    P = [rec.branches[0]["points"][i].lam for _, _, i in labs]
    assert_allclose(P, bp_values(2), rtol=1e-9)
    assert rec.branches[0]["end"] == "stop" and rec.branches[0]["points"][-1].lam == 45.0
    assert np.all(np.abs([q.y[:-1] for q in rec.branches[0]["points"]]) < 1e-12), "trivial branch"
    # the driver's own account agrees with the recorder's
    assert [t.index for t in traced] == list(range(len(rec.branches)))
    assert traced[0].labels == {i: lab for lab, _, i in labs}


def test_elastica_switching_to_depth_1_traces_both_halves_onto_the_exact_branches(elastica_diagrams):
    rec, traced, _ = elastica_diagrams[1]
    assert [b["parent"] for b in rec.branches] == ["", "BP1", "BP1", "BP2", "BP2"]
    for j, label in enumerate(("BP1", "BP2")):
        n = j + 1
        halves = [b for b in rec.branches if b["parent"] == label]
        theta0 = []
        for b in halves:
            assert b["end"] == "stop", b["end"]
            assert b["labels"][0] == "", "the first point of an emanating branch is not labelled again"
            assert_allclose(b["first"], (n * math.pi) ** 2, rtol=1e-9)
            assert mode_number(b) == n
            pts = b["points"][1:]
            assert len(pts) >= 5
            th = np.array([q.y[0] for q in pts])
            P = np.array([q.lam for q in pts])
            assert_allclose(P, 4 * n**2 * ellipk(np.sin(th / 2) ** 2) ** 2, rtol=1e-8)
            theta0.append(th[-1])
        # the two halves: theta(0) of opposite signs, both well away from the trivial branch
        assert len(theta0) == 2 and theta0[0] * theta0[1] < 0 and min(map(abs, theta0)) > 0.5


def test_elastica_depth_0_traces_no_emanating_branch(elastica_diagrams):
    rec, traced, _ = elastica_diagrams[0]
    assert len(rec.branches) == len(traced) == 1
    assert [lab for lab, _, _ in rec.labelled()] == ["BP1", "BP2"]
    sysm, _ = elastica()
    cont, firsts = primary(sysm, 1.0, 45.0, ds_max=2.0)
    rec2 = Collect()
    trace_diagram(cont, firsts, 1.0, 45.0, 45.0, recorder=rec2, switch=False, depth=3)
    assert len(rec2.branches) == 1


def test_recorder_calls_and_progress(elastica_diagrams):
    rec, _, progress = elastica_diagrams[1]
    assert len(progress) == sum(len(b["points"]) for b in rec.branches)
    assert all(p["param"] == "P" for p in progress)
    # per branch the point count runs 1, 2, ..., n, in order
    for bi, b in enumerate(rec.branches):
        counts = [p["points"] for p in progress if p["branch"] == bi]
        assert counts == list(range(1, len(b["points"]) + 1))
        assert [p["value"] for p in progress if p["branch"] == bi] == [q.lam for q in b["points"]]
    # each branch: new, stores, end; an update after every store and every end
    ends = [i for i, c in enumerate(rec.calls) if c == "end"]
    assert len(ends) == len(rec.branches)
    assert rec.updates == len(progress) + len(rec.branches) and rec.forced == 0


def test_recorder_is_forced_to_update_when_the_run_fails():
    sysm, _ = elastica()
    cont, firsts = primary(sysm, 1.0, 20.0, ds_max=2.0)
    rec = Collect()

    def boom(info):
        if info["points"] == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        trace_diagram(cont, firsts, 1.0, 20.0, 20.0, recorder=rec, progress=boom)
    assert rec.forced == 1 and rec.branches[0]["end"] is None


# -- re-discretisation through the callback ---------------------------------------

def _coarse_then_fine():
    """The elastica on N = 24 that calls itself unresolved past theta(0) = 1; the
    refinement moves the branch to N = 48, which resolves everything."""
    coarse, b24 = elastica(24, resolved=lambda x, p: "theta(0) > 1" if abs(x[0]) > 1.0 else None)
    fine, b48 = elastica(48)
    return coarse, b24, fine, b48


def test_refine_callback_moves_the_branch_and_it_goes_on():
    coarse, b24, fine, b48 = _coarse_then_fine()
    cont, firsts = primary(coarse, 1.0, 30.0, ds_max=2.0)
    calls = []

    def refine(cn, points, why):
        calls.append((why, len(points)))
        c2 = Continuation(fine, cn.p, cn.k, cn.opts)
        moved = []
        for q in points:
            y = np.append(b24.interpolate(q.y[:-1], b48.S), q.lam)
            t = np.append(b24.interpolate(q.t[:-1], b48.S), q.t[-1])
            t /= math.sqrt(c2.dot(t, t))
            if not np.any(q.y[:-1]):
                # the branch point on theta = 0 (exact on any mesh; singular there)
                moved.append(ContPoint(y, t, q.det_sign, q.logdet, q.n_unstable, q.eigs, q.kind))
                continue
            new, _ = c2.solve_at(y, t, c2.row(t), c2.row(t) @ y)
            assert new is not None
            new.kind = q.kind
            moved.append(new)
        return c2, moved, ""

    rec = Collect()
    traced = trace_diagram(cont, firsts, 1.0, 30.0, 30.0, recorder=rec, refine=refine)
    # the trivial branch never leaves theta = 0; each half of mode 1 is refined once
    assert [why for why, _ in calls] == ["resolution: theta(0) > 1"] * 2
    assert [c for c in rec.calls if c in ("rewrite", "end")] == ["end", "rewrite", "end", "rewrite", "end"]
    for t, b in zip(traced[1:], rec.branches[1:]):
        assert b["end"] == "stop" and t.cont.system is fine and b["cont"].system is fine
        assert all(q.y.size == 50 for q in b["points"])
        th = np.array([q.y[0] for q in b["points"][1:]])
        assert np.abs(th).max() > 1.5
        P = np.array([q.lam for q in b["points"][1:]])
        assert_allclose(P, 4 * ellipk(np.sin(th / 2) ** 2) ** 2, rtol=1e-8)
        assert t.result.points == b["points"]


def test_refine_that_finds_nothing_and_max_refinements():
    coarse, _, _, _ = _coarse_then_fine()
    cont, firsts = primary(coarse, 1.0, 30.0, ds_max=2.0)
    rec = Collect()
    trace_diagram(cont, firsts, 1.0, 30.0, 30.0, recorder=rec, refine=lambda cn, pts, why: (None, None, "no mesh"))
    assert [b["end"] for b in rec.branches[1:]] == ["resolution: theta(0) > 1 (no finer discretisation: no mesh)"] * 2
    cont, firsts = primary(coarse, 1.0, 30.0, ds_max=2.0)
    rec = Collect()
    trace_diagram(cont, firsts, 1.0, 30.0, 30.0, recorder=rec, max_refinements=0,
                  refine=lambda cn, pts, why: pytest.fail("refine called with max_refinements=0"))
    assert [b["end"] for b in rec.branches[1:]] == ["resolution: theta(0) > 1"] * 2


# -- known branch points: compared by state without a monitor ---------------------

def bridges():
    """``u (u - p1(P)) = 0, w (w - p2(P)) = 0`` with ``p1 = (P-1)(3-P)``,
    ``p2 = (P-2)(4-P)``: branch points of the trivial branch at P = 1, 2, 3, 4, and
    where the bridges ``(p1, 0)`` and ``(0, p2)`` meet the zeros of the other
    factor: at P = 2, 4 with state ``(p1, 0)`` and at P = 1, 3 with ``(0, p2)``,
    the same parameters as trivial branch points, other states."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 1)
    P = p[0]
    g = ca.vertcat(x[0] * (x[0] - (P - 1) * (3 - P)), x[1] * (x[1] - (P - 2) * (4 - P)))
    return BVPSystem(CompiledBVP(x, p, g, name="bridges"), np.ones(2), np.ones(2), ("P",), monitor=None)


def p1(P):
    return (P - 1) * (3 - P)


def p2(P):
    return (P - 2) * (4 - P)


def test_is_known_compares_states_without_a_monitor():
    cont = Continuation(bridges(), np.array([0.0]), 0, ContinuationOptions(eigen=False))
    q = ContPoint(np.array([1.0, 0.0, 2.0]), np.zeros(3), 0.0, 0.0, kind="BP")
    trivial = ContPoint(np.array([0.0, 0.0, 2.0]), np.zeros(3), 0.0, 0.0, kind="BP")
    assert not cont._is_known(q, [known_entry(cont, trivial)])
    assert cont._is_known(q, [known_entry(cont, trivial), known_entry(cont, q)])
    assert cont._is_known(q, [(2.0, math.nan, np.array([1.0 + 1e-9, 0.0, 2.0]))])
    assert not cont._is_known(q, [(2.0, math.nan, np.array([1.0 + 1e-5, 0.0, 2.0]))])
    assert not cont._is_known(q, [(2.0 + 1e-5, math.nan, q.y)])
    # a pair without the state: the parameter alone
    assert cont._is_known(q, [(2.0, math.nan)])


@pytest.fixture(scope="module")
def bridge_diagram():
    sysm = bridges()
    cont = Continuation(sysm, np.array([0.0]), 0, ContinuationOptions(tol=1e-12, ds_max=0.1, eigen=False))
    firsts = start_points(cont, np.zeros(2), 0.0, 5.0)
    rec = Collect()
    trace_diagram(cont, firsts, 0.0, 5.0, 5.0, recorder=rec, depth=1)
    return rec


def _bp_states(rec):
    return {lab: rec.branches[bi]["points"][i].y for lab, bi, i in rec.labelled()}


def test_branch_points_at_one_parameter_on_different_branches_are_not_conflated(bridge_diagram):
    rec = bridge_diagram
    bps = _bp_states(rec)
    # the trivial branch's, then (breadth first, the + half first) the bridges'
    expect = {"BP1": (0, 0, 1), "BP2": (0, 0, 2), "BP3": (0, 0, 3), "BP4": (0, 0, 4),
              "BP5": (p1(2.0), 0, 2), "BP6": (0, p2(3.0), 3), "BP7": (0, p2(1.0), 1), "BP8": (p1(4.0), 0, 4)}
    assert list(bps) == list(expect)
    for lab, y in expect.items():
        assert_allclose(bps[lab], y, rtol=0, atol=1e-9, err_msg=lab)
    assert [b["parent"] for b in rec.branches] == ["", "BP1", "BP1", "BP2", "BP2", "BP3", "BP3", "BP4", "BP4"]
    # every point of a bridge lies on it exactly
    for b in rec.branches[1:]:
        Y = np.array([q.y for q in b["points"]])
        on_u = np.abs(Y[:, 1]).max() < 1e-12
        f = p1 if on_u else p2
        assert_allclose(Y[:, 0 if on_u else 1], f(Y[:, 2]), rtol=0, atol=1e-9)
        assert np.abs(Y[:, 1 if on_u else 0]).max() < 1e-12


def test_branch_running_into_a_known_branch_point_ends_there(bridge_diagram):
    rec = bridge_diagram
    ends = [(b["end"], b["points"][-1].lam) for b in rec.branches[1:]]
    known = "reached known branch point"
    assert [e for e, _ in ends] == [known, "window", known, "window", known, "stop", known, "stop"]
    # BP1+ runs past BP5 (its own, new) into the trivial BP3; BP2+ past BP6 into BP4;
    # BP3+ back into BP5 and BP4+ into BP6, the bridges' points labelled before them
    lasts = [rec.branches[i]["points"][-1] for i in (1, 3, 5, 7)]
    assert_allclose([q.y for q in lasts], [(0, 0, 3), (0, 0, 4), (p1(2.0), 0, 2), (0, p2(3.0), 3)],
                    rtol=0, atol=1e-9)
    for i in (1, 3, 5, 7):
        assert rec.branches[i]["labels"][-1] == "", "a known branch point is not labelled again"


def test_branches_leaving_their_branch_point_at_a_coarse_tol_are_not_arrivals():
    """A bent branch starts next to its branch point with a small state; at a coarse tol
    (1e-4: a state within 1e3 tol = 0.1 of the straight plate) it must not be taken for
    a branch arriving at that branch point. (The arrival test once ended both bent
    branches of the default scene after 3 points, until it asked the step to approach
    the trivial solution: a branch leaving moves away from it.)"""
    import elastobif as eb
    d = eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4), "T0", 6.0, tol=1e-4)
    assert len(d.branches) == 3
    for b in d.branches[1:]:
        assert b.end_reason == "stop" and len(b) > 10 and abs(b.values[-1] - 6.0) < 1e-12
