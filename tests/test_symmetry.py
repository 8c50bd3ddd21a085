"""Mirror symmetry (docs/model.md, "Symmetry").

For ``dtheta = 0``, ``Phi -> -Phi`` maps solutions to solutions: the two halves
of a pitchfork are mirror images. For ``dtheta != 0``, ``(Phi, dtheta) ->
(-Phi, -dtheta)`` does, already at the level of the discrete residual.
"""


import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb
from elastobif.plate.problem import discretisation

from _scenes import DEFAULT_PLATE, DEFAULT_STOP, buckling_scene, children, default_scene


@pytest.fixture(scope="module", params=["default", "buckling"])
def traced_both(request):
    """A scene with both halves of every pitchfork traced (``mirror=False``), and the
    same scene with the second half taken as the mirror image of the first."""
    scene = default_scene if request.param == "default" else buckling_scene
    return scene(mirror=False), scene()


def test_branches_from_bp1_are_mirror_images(traced_both):
    """Traced independently, the two halves agree with Phi -> -Phi to 1e-10: what
    makes the mirror shortcut (mirror=True) exact."""
    diag = traced_both[0]
    kids = children(diag, "BP1")
    assert len(kids) == 2
    a, b = (diag.branches[i] for i in kids)
    assert len(a) == len(b) > 2
    assert (a.N, a.L, a.basis) == (b.N, b.L, b.basis)
    # genuinely bent, one to each side
    assert max(abs(p) for p in a.phi0) > 0.1
    assert np.sign(a.phi0[-1]) == -np.sign(b.phi0[-1]) != 0
    assert_allclose(a.values, b.values, rtol=0, atol=1e-10)
    assert_allclose(a.phi0, -np.asarray(b.phi0), rtol=0, atol=1e-10)
    assert_allclose(np.asarray(a.profiles), -np.asarray(b.profiles), rtol=0, atol=1e-10)
    assert a.n_unstable == b.n_unstable


def test_mirror_shortcut_equals_the_traced_diagram(traced_both):
    """The diagram with mirrored halves is the traced one: branches, labels, kinds,
    stability, and values and profiles to 1e-10."""
    full, short = traced_both
    assert len(full.branches) == len(short.branches)
    assert [(s.label, s.branch, s.index) for s in full.special] == [(s.label, s.branch, s.index) for s in short.special]
    for p, q in zip(full.branches, short.branches):
        assert (len(p), p.parent, p.end_reason, p.N, p.L) == (len(q), q.parent, q.end_reason, q.N, q.L)
        assert p.kinds == q.kinds and p.n_unstable == q.n_unstable
        assert_allclose(p.values, q.values, rtol=0, atol=1e-10)
        assert_allclose(np.asarray(p.profiles), np.asarray(q.profiles), rtol=0, atol=1e-10)


def test_mirror_special_points(default_diagram):
    """The 'at' points of the two bent branches: same value, opposite phi0."""
    kids = children(default_diagram, "BP1")
    at = {i: sorted((s for s in default_diagram.special if s.branch == i and s.kind == "AT"),
                    key=lambda s: s.index) for i in kids}
    a, b = (at[i] for i in kids)
    assert len(a) == len(b) == 2
    for p, q in zip(a, b):
        assert p.index == q.index
        assert p.value == q.value
        assert_allclose(p.phi0, -q.phi0, rtol=0, atol=1e-10)


@pytest.mark.parametrize("basis", ["chebyshev", "legendre"])
@pytest.mark.parametrize("far", ["robin", "dirichlet"])
@pytest.mark.parametrize("dtheta", [0.0, 0.1, 0.4])
def test_residual_is_equivariant(basis, far, dtheta):
    """r(-x; -dtheta) = -r(x; dtheta) for the discrete residual (random smooth profiles)."""
    disc = discretisation(basis, 24, 6.0, far=far)
    S = disc.basis.S
    rng = np.random.default_rng(20261213)
    for _ in range(5):
        amp = rng.uniform(-0.8, 0.8)
        x = amp * np.exp(-rng.uniform(0.3, 1.5) * S) * np.cos(rng.uniform(0, 2) * S)
        p = np.array([rng.uniform(0, 3), rng.uniform(0, 5), rng.uniform(0.3, 2.8), dtheta])
        q = p.copy()
        q[3] = -dtheta
        r = disc.compiled.residual(x, p)
        r_mirror = disc.compiled.residual(-x, q)
        assert_allclose(r_mirror, -r, rtol=0, atol=1e-12 * max(1.0, np.abs(r).max()))


def test_hysteresis_traces_are_mirror_images():
    """Tracing with dtheta and -dtheta gives mirror-image branches."""
    out = []
    for dth in (0.1, -0.1):
        plate = eb.Plate(**{**DEFAULT_PLATE, "dtheta": dth})
        out.append(eb.trace(plate, param="T0", stop=DEFAULT_STOP, switch=True, eigen=False, tol=1e-10))
    a, b = out
    assert len(a.branches) == len(b.branches) >= 1
    assert max(abs(p) for p in a.branches[0].phi0) > 0.1
    for p, q in zip(a.branches, b.branches):
        assert len(p) == len(q)
        assert_allclose(p.values, q.values, rtol=0, atol=1e-10)
        assert_allclose(np.asarray(p.profiles), -np.asarray(q.profiles), rtol=0, atol=1e-10)
