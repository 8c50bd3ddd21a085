"""Depth of branch switching (issue 9, case 15): ``trace(..., depth=K)``, CLI ``--depth K``.

Level 0 is the primary branch; level k + 1 are the branches leaving the branch
points found on level-k branches. ``depth = K`` traces levels 0..K.

The plate has no secondary bifurcation on its bent branches: the kernel of the
linearisation is at most one-dimensional (one decaying solution of a
second-order ODE), and a bent branch (dtheta = 0 or not) has no symmetry left,
so a branch point on it is not generic. A search over S0 in [0, 8]
(theta_e = 1.7..2.9, T0 = 0.05..1.5), theta_e in [0.1, 3] (T0 = 0.05..4,
S0 = 0.5..10), the thickness coordinates (H/Hc = 1.54, 0.77, 1.71 at r = 250)
and hysteresis dtheta = 0.05, 0.1 found none. Deeper levels appear in the
other way: a trace restarted on a bent branch (level 0) runs into the
straight plate at a branch point; the straight plate and the mirror half leave
that point (level 1); the straight plate crosses the next buckling modes, whose
bent branches are level 2. That is the deep scene here:

* ``T0 = 0.25, theta_e = 2pi/3`` (fig:bifurcationbuckling), continued in ``S0``:
  the straight plate has branch points at the exact Airy roots
  (:func:`elastobif.plate.linear.onset_S0`); every bent branch of the buckling
  modes is subcritical (it heads to smaller ``S0``);
* scene A: the straight plate from ``S0 = 0`` to 5: three branch points, six bent
  branches (level 1), none of which has a branch point;
* scene B: a restart on the bent branch of the third mode, continued up in ``S0``
  to 8: it arrives at the third root (level 0), goes on along the straight plate
  (level 1, with the fourth and fifth roots) and the mirror half (level 1); the
  bent branches of modes 4 and 5 are level 2; nothing is level 3.

The oracles do not come from the code: the exact roots, the smallest singular
value of the discrete Jacobian at every branch point, the residual at every
stored point, the sign of ``det Jx`` (numpy) along every bent branch, the mirror
symmetry ``Phi -> -Phi``, and the counts and parents the definition of depth
implies. ``phi0_max = 0.4`` keeps the bent branches short (and cheap).
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.interpolate import CubicSpline

import elastobif as eb
from elastobif.plate.linear import onset_S0
from elastobif.plate.problem import discretisation

T0, THETA_E = 0.25, 2 * math.pi / 3
STOP_A, STOP_B = 5.0, 8.0
OPTS = dict(tol=1e-8, eigen=False, phi0_max=0.4)
#: smallest / largest singular value of Jx at a branch point (a true null vector)
SINGULAR = 1e-10
#: residual of a stored point (Newton's tolerance is 1e-8)
RESIDUAL = 1e-8
#: a branch point against the exact Airy root
ATOL_ROOT = 1e-8


# -- helpers -----------------------------------------------------------------

def _eval(branch, i):
    """``(r, Jx)`` of the discretised system at the stored point ``i`` of ``branch``."""
    disc = discretisation(branch.basis, branch.N, branch.L, "robin", branch.tol, branch.coords)
    pl = branch.plate_at(i)
    p = np.array([getattr(pl, n) for n in ("T0", "S0", "theta_e", "dtheta")])
    assert branch.coords == "plate"
    r, Jx, _ = disc.compiled.eval(np.asarray(branch.profiles[i], dtype=float), p)
    return np.asarray(r, dtype=float).ravel(), np.array(Jx, dtype=float)


def _sv_ratio(branch, i):
    s = np.linalg.svd(_eval(branch, i)[1], compute_uv=False)
    return s[-1] / s[0]


def _straight(branch):
    return bool(np.all(np.asarray(branch.profiles) == 0.0))


def _bps(diag):
    return [s for s in diag.special if s.kind == "BP"]


def _levels(diag):
    """Level of every branch from the parents alone (0: no parent)."""
    where = {s.label: s.branch for s in diag.special}
    levels = []
    for b in diag.branches:
        if not b.parent:
            levels.append(0)
        else:
            assert b.parent in where, f"parent {b.parent!r} is no special point"
            src = where[b.parent]
            assert src < len(levels), "a branch is traced before the branch it leaves"
            levels.append(levels[src] + 1)
    return levels


def _children(diag, label):
    return [i for i, b in enumerate(diag.branches) if b.parent == label]


def _trace_a(depth):
    return eb.trace(eb.Plate(T0=T0, S0=0.0, theta_e=THETA_E), "S0", STOP_A, depth=depth, **OPTS)


@pytest.fixture(scope="module")
def roots():
    r = onset_S0(T0, THETA_E, STOP_B)
    # the five modes of docs/model.md, as a check on the oracle itself
    assert_allclose(r[:5], [0.515612146471, 3.119174977939, 4.733590332390, 6.095710550514, 7.315671019524],
                    rtol=0, atol=1e-11)
    return r


@pytest.fixture(scope="module")
def scene_a():
    return {k: _trace_a(k) for k in (0, 1, 2)}


@pytest.fixture(scope="module")
def start_b(scene_a, roots):
    """A bent point of the third mode (|Phi(0)| > 0.1, below its root in S0)."""
    d = scene_a[1]
    bp3 = min(_bps(d), key=lambda s: abs(s.value - roots[2]))
    kid = next(i for i in _children(d, bp3.label) if d.branches[i].phi0[-1] > 0)
    b = d.branches[kid]
    i = next(j for j, p in enumerate(b.phi0) if p > 0.1)
    sp = d.point(f"b{kid}:{i}")
    assert sp.plate.S0 < roots[2] and sp.profile[0] > 0.1
    return sp


@pytest.fixture(scope="module")
def scene_b(start_b):
    return {k: eb.trace(start_b, "S0", STOP_B, depth=k, **OPTS) for k in (0, 1, 2, 3)}


def _all_diagrams(scene_a, scene_b):
    return [("A", k, d) for k, d in scene_a.items()] + [("B", k, d) for k, d in scene_b.items()]


# -- every point and every branch point is what it claims ----------------------

def test_every_stored_point_solves(scene_a, scene_b):
    for name, k, d in _all_diagrams(scene_a, scene_b):
        for bi, b in enumerate(d.branches):
            assert not b.ended_early, (name, k, bi, b.end_reason)
            for i in range(len(b)):
                r = float(np.abs(_eval(b, i)[0]).max())
                assert r <= RESIDUAL, (name, k, bi, i, r)


def test_every_branch_point_is_singular(scene_a, scene_b):
    """Jx has a null vector at every stored branch point; and only there on the
    straight plate (away from the exact roots Jx is regular)."""
    for name, k, d in _all_diagrams(scene_a, scene_b):
        for s in _bps(d):
            b = d.branches[s.branch]
            assert b.kinds[s.index] == "BP" and b.values[s.index] == s.value and b.phi0[s.index] == s.phi0
            ratio = _sv_ratio(b, s.index)
            assert ratio < SINGULAR, (name, k, s.label, ratio)
    # the test can fail: the straight plate is regular half-way between the roots
    b = scene_a[0].branches[0]
    for i in range(len(b)):
        if b.kinds[i] != "BP":
            assert _sv_ratio(b, i) > 1e3 * SINGULAR, (i, b.values[i])


def test_branch_points_of_the_straight_plate_are_the_airy_roots(scene_a, scene_b, roots):
    for name, k, d in _all_diagrams(scene_a, scene_b):
        for bi, b in enumerate(d.branches):
            if not _straight(b):
                continue
            lo, hi = min(b.values), max(b.values)
            expected = roots[(roots >= lo - ATOL_ROOT) & (roots <= hi + ATOL_ROOT)]
            found = sorted(b.values[i] for i in range(len(b)) if b.kinds[i] == "BP"
                           or (i == 0 and b.parent))
            assert len(found) == len(expected), (name, k, bi, found, expected)
            assert_allclose(found, expected, rtol=0, atol=ATOL_ROOT)


def test_no_branch_point_missed_on_bent_branches(scene_a, scene_b):
    """Independent of the code's detection: numpy's sign of det Jx along each bent
    branch changes only at a stored branch point or at a fold (the parameter turns)."""
    checked = 0
    for name, k, d in _all_diagrams(scene_a, scene_b):
        for bi, b in enumerate(d.branches):
            if _straight(b):
                continue
            idx = [i for i in range(len(b)) if _sv_ratio(b, i) > SINGULAR]   # the end points may be BPs
            signs = [np.linalg.slogdet(_eval(b, i)[1])[0] for i in idx]
            v = np.asarray(b.values)
            for (i, si), (j, sj) in zip(zip(idx, signs), zip(idx[1:], signs[1:])):
                if si != sj:
                    turn = np.any(np.diff(np.sign(np.diff(v[max(i - 1, 0):j + 2]))) != 0)
                    bp = any(b.kinds[m] == "BP" for m in range(i, j + 1))
                    assert turn or bp, (name, k, bi, i, j)
            checked += 1
    assert checked >= 6


# -- depth 0, 1, 2, 3 ------------------------------------------------------------

def test_depth_0_traces_only_the_primary_branch(scene_a, scene_b, roots):
    for d in (scene_a[0], scene_b[0]):
        assert len(d.branches) == 1 and d.branches[0].parent == ""
    # the branch points are still found, labelled and stored: exactly the roots
    assert_allclose(sorted(s.value for s in _bps(scene_a[0])), roots[roots <= STOP_A], rtol=0, atol=ATOL_ROOT)
    # depth 0 is no switching
    d = eb.trace(eb.Plate(T0=T0, S0=0.0, theta_e=THETA_E), "S0", STOP_A, switch=False, **OPTS)
    assert_array_equal(d.branches[0].values, scene_a[0].branches[0].values)
    assert [s.label for s in d.special] == [s.label for s in scene_a[0].special]
    # and switch=False wins over any depth
    d = eb.trace(eb.Plate(T0=T0, S0=0.0, theta_e=THETA_E), "S0", STOP_A, switch=False, depth=3, **OPTS)
    assert len(d.branches) == 1


def test_branch_counts_per_depth(scene_a, scene_b, roots):
    """From the exact roots alone: scene A has n roots below 5, each with two bent
    branches, none with branch points; scene B arrives at root 3 (two branches
    leave it), then the straight plate crosses the m roots up to 8."""
    n = int(np.sum(roots <= STOP_A))
    m = int(np.sum((roots > roots[2] + ATOL_ROOT) & (roots <= STOP_B)))
    assert (n, m) == (3, 2)
    assert [len(scene_a[k].branches) for k in (0, 1, 2)] == [1, 1 + 2 * n, 1 + 2 * n]
    assert [len(scene_b[k].branches) for k in (0, 1, 2, 3)] == [1, 3, 3 + 2 * m, 3 + 2 * m]
    # depth 2 goes deeper than depth 1 in scene B: level-2 branches exist
    assert max(_levels(scene_b[2])) == 2 and max(_levels(scene_b[1])) == 1


@pytest.mark.parametrize("scene,k", [("A", 0), ("A", 1), ("B", 0), ("B", 1), ("B", 2)])
def test_deeper_trace_extends_the_shallower_one(scene_a, scene_b, scene, k):
    """depth k + 1 holds depth k's branches exactly (same order, same points, same
    labels), plus two children of each branch point on a level-k branch, and no more."""
    ds = scene_a if scene == "A" else scene_b
    a, b = ds[k], ds[k + 1]
    assert len(b.branches) >= len(a.branches)
    for x, y in zip(a.branches, b.branches):
        assert (x.parent, x.end_reason, x.N, x.L) == (y.parent, y.end_reason, y.N, y.L)
        assert_array_equal(x.values, y.values)
        assert_array_equal(np.asarray(x.profiles), np.asarray(y.profiles))
        assert x.kinds == y.kinds
    assert [(s.label, s.branch, s.index) for s in a.special] == \
        [(s.label, s.branch, s.index) for s in b.special][:len(a.special)]
    lev = _levels(a)
    at_k = [s.label for s in _bps(a) if lev[s.branch] == k]
    extra = b.branches[len(a.branches):]
    assert sorted(x.parent for x in extra) == sorted(at_k * 2)


@pytest.mark.parametrize("scene,k", [("A", 0), ("A", 1), ("A", 2), ("B", 0), ("B", 1), ("B", 2), ("B", 3)])
def test_levels_and_parents(scene_a, scene_b, scene, k):
    """No branch deeper than the depth; each branch point on a level below it has
    exactly two children, leaving from its stored point; those on level = depth none."""
    d = (scene_a if scene == "A" else scene_b)[k]
    lev = _levels(d)
    assert lev[0] == 0 and all(x >= 1 for x in lev[1:])
    assert max(lev) <= k
    for s in _bps(d):
        kids = _children(d, s.label)
        assert len(kids) == (2 if lev[s.branch] < k else 0), (s.label, lev[s.branch], kids)
        for c in kids:
            assert lev[c] == lev[s.branch] + 1
            br = d.branches[c]
            assert br.values[0] == s.value and br.phi0[0] == s.phi0
            src = d.branches[s.branch]
            if (br.N, br.L) == (src.N, src.L):
                assert_array_equal(br.profiles[0], src.profiles[s.index])
            else:       # the child was re-discretised (it outgrew N): the straight plate is exact on any mesh
                assert not np.any(src.profiles[s.index]) and not np.any(br.profiles[0])
            # the child's start is not labelled again
            assert br.kinds[0] == "" and not any(t.branch == c and t.index == 0 for t in d.special)


def test_no_level_beyond_the_last_branch_point(scene_b, start_b):
    """A depth beyond the deepest branch point changes nothing (and ends)."""
    d = eb.trace(start_b, "S0", STOP_B, depth=50, **OPTS)
    assert [b.parent for b in d.branches] == [b.parent for b in scene_b[3].branches]
    for x, y in zip(d.branches, scene_b[3].branches):
        assert_array_equal(x.values, y.values)


@pytest.mark.parametrize("depth", [0, 1, 2])
def test_restart_at_a_branch_point(scene_a, roots, depth):
    """A start at a branch point: the primary branch (the straight plate, carrying S0)
    holds the start as its first point, labelled; its children are level 1 like
    those of every other branch point on it. Counts from the roots in [root 2, 8]."""
    start = min(_bps(scene_a[0]), key=lambda s: abs(s.value - roots[1]))
    d = eb.trace(scene_a[0].point(start.label), "S0", STOP_B, depth=depth, **OPTS)
    p = d.branches[0]
    assert _straight(p) and p.kinds[0] == "BP" and p.values[0] == start.value and p.values[-1] == STOP_B
    expected = roots[(roots >= start.value - ATOL_ROOT) & (roots <= STOP_B)]
    assert_allclose(sorted(s.value for s in _bps(d)), expected, rtol=0, atol=ATOL_ROOT)
    assert len(d.branches) == (1 if depth == 0 else 1 + 2 * len(expected))
    lev = _levels(d)
    for s in _bps(d):
        assert len(_children(d, s.label)) == (2 if depth > 0 else 0)
    assert max(lev) == min(depth, 1)


# -- symmetry --------------------------------------------------------------------

def test_bent_children_of_the_straight_plate_are_mirror_pairs(scene_a, scene_b):
    pairs = 0
    for d in (scene_a[2], scene_b[3]):
        for s in _bps(d):
            if not _straight(d.branches[s.branch]):
                continue
            kids = _children(d, s.label)
            if not kids:
                continue
            a, b = (d.branches[i] for i in kids)
            assert not _straight(a) and not _straight(b)
            assert np.sign(a.phi0[-1]) == -np.sign(b.phi0[-1]) != 0
            assert len(a) == len(b)
            assert_allclose(a.values, b.values, rtol=0, atol=1e-10)
            assert_allclose(np.asarray(a.profiles), -np.asarray(b.profiles), rtol=0, atol=1e-10)
            pairs += 1
    assert pairs == 3 + 2


def test_arrival_gives_the_straight_plate_and_the_mirror_half(scene_b, start_b, roots):
    d = scene_b[1]
    p = d.branches[0]
    assert p.end_reason == "reached branch point"
    arrival = next(s for s in _bps(d) if s.branch == 0)
    assert arrival.index == len(p) - 1 and arrival.phi0 == 0.0
    assert_allclose(arrival.value, roots[2], rtol=0, atol=ATOL_ROOT)
    kids = [d.branches[i] for i in _children(d, arrival.label)]
    straight = [b for b in kids if _straight(b)]
    bent = [b for b in kids if not _straight(b)]
    assert len(straight) == 1 and len(bent) == 1
    assert straight[0].values[-1] == STOP_B and straight[0].end_reason == "stop"
    # the mirror half: the mirror image of the start lies on it (Phi(0) monotone along it)
    m = bent[0]
    ph, v = -np.asarray(m.phi0), np.asarray(m.values)
    assert np.all(np.diff(ph) > 0) and ph[-1] > start_b.profile[0]
    assert_allclose(CubicSpline(ph, v)(start_b.profile[0]), start_b.plate.S0, rtol=0, atol=1e-4)


# -- validation and the command line -------------------------------------------

@pytest.mark.parametrize("bad", [-1, 1.5, True, "2", None])
def test_bad_depth_is_refused(bad):
    with pytest.raises(ValueError, match="depth"):
        eb.trace(eb.Plate(T0=T0, S0=0.0, theta_e=THETA_E), "S0", STOP_A, depth=bad, **OPTS)


def test_cli_depth(scene_a, start_b, scene_b, tmp_path):
    from _cli import run_cli
    d = scene_a[1]
    label = next(f"b{bi}:{i}" for bi, b in enumerate(d.branches) for i in range(len(b))
                 if b.values[i] == start_b.plate.S0 and b.phi0[i] == start_b.profile[0])
    d.save(tmp_path / "a.h5")
    for k in (0, 2):
        p = run_cli(["trace", "--from", f"a.h5:{label}", "--param", "S0", "--stop", STOP_B, "--depth", k,
                     "--tol", "1e-8", "--no-eigen", "--phi0-max", "0.4", "-o", f"d{k}.h5", "--quiet"], tmp_path)
        assert p.returncode == 0, p.stderr
        got = eb.load(tmp_path / f"d{k}.h5")
        want = scene_b[k]
        assert [b.parent for b in got.branches] == [b.parent for b in want.branches]
        for x, y in zip(got.branches, want.branches):
            assert_allclose(x.values, y.values, rtol=0, atol=1e-12)
