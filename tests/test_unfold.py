"""The disconnected branches of the imperfect plate (elastobif.unfold), against the
paper's fig:h4 recipe done by hand and the symmetry ``(Phi, dtheta) -> (-Phi, -dtheta)``
of MODEL.md."""

import numpy as np
import pytest

import elastobif as eb
from elastobif.unfold import SAME_BRANCH, trace_disconnected

#: fig:h4's plate (the h4 scene): H/Hc = 1.71, r = 250
H4 = {"H_over_Hc": 1.71, "r": 250.0, "theta_e": 0.1}


def plate(dtheta):
    return eb.Plate.from_coords({**H4, "dtheta": dtheta}, "thickness")


def at_point(diag, value):
    """``Phi(0)`` at every stored point of ``diag`` with the parameter exactly ``value``."""
    return [float(b.phi0[i]) for b in diag.branches for i in range(len(b)) if b.values[i] == value]


@pytest.fixture(scope="module")
def h4():
    primary = eb.trace(plate(0.1), "theta_e", 3.0, phi0_max=1.45, at=[1.3])
    # its bent branches are unstable at dtheta = 0 (subcritical): seed from them all
    found = trace_disconnected(plate(0.1), "theta_e", 3.0, known=primary, phi0_max=1.45, at=[1.3],
                               stable_only=False)
    return primary, found


def test_the_h4_recipe_by_hand_lands_on_the_branch_found(h4):
    """The h4 scene's restart: the dtheta = 0 bent branch at theta_e = 1.3 (Phi(0) < 0),
    continued in dtheta to 0.1. trace_disconnected's branch passes through that point."""
    primary, found = h4
    assert found.branches, found.meta["notes"]
    sym = eb.trace(plate(0.0), "theta_e", 3.0, phi0_max=1.45, at=[1.3])
    labels = [s.label for s in sym.special if s.kind == "AT" and sym.branches[s.branch].parent
              and s.phi0 < 0]
    assert labels
    hand = eb.trace(sym.point(labels[0]), "dtheta", 0.1, switch=False, phi0_max=1.45)
    assert hand.branches[0].end_reason == "stop"
    target = float(hand.branches[0].phi0[-1])
    got = at_point(found, 1.3)
    assert got and min(abs(g - target) for g in got) < 1e-8, (got, target)
    # and it is not the primary branch
    assert all(abs(p - target) > 10 * SAME_BRANCH for p in at_point(primary, 1.3))


def test_mirror_image_at_opposite_hysteresis(h4):
    """(Phi, dtheta) -> (-Phi, -dtheta) maps solutions to solutions (MODEL.md): the
    branches found at dtheta = -0.1 are the mirror images of those at +0.1."""
    _, found = h4
    primary_m = eb.trace(plate(-0.1), "theta_e", 3.0, phi0_max=1.45, at=[1.3])
    found_m = trace_disconnected(plate(-0.1), "theta_e", 3.0, known=primary_m, phi0_max=1.45, at=[1.3],
                                 stable_only=False)
    a, b = sorted(at_point(found, 1.3)), sorted(-p for p in at_point(found_m, 1.3))
    assert len(a) == len(b) > 0
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_every_point_found_solves_the_plate(h4):
    """Each stored point of the new branches, its residual re-checked at its own
    parameters on its own discretisation."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent / "stress"))
    from _stress import residuals
    _, found = h4
    for b in found.branches:
        assert b.end_reason in ("stop", "phi0_max", "window"), b.end_reason
        assert residuals(b, floor=True).max() < 1e-8


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="dtheta = 0"):
        trace_disconnected(plate(0.0), "theta_e", 3.0)
    with pytest.raises(ValueError, match="dtheta itself"):
        trace_disconnected(plate(0.1), "dtheta", 0.2)


def test_sweep_unfold_adds_the_disconnected_branches(tmp_path):
    """At H/Hc = 1 the symmetric plate's bent branches are stable near their pitchfork
    (supercritical): the sweep's members at dtheta = 0.1 seed from them."""
    grid = {"H_over_Hc": [1.0], "dtheta": [0.0, 0.1]}
    sw = eb.sweep({"r": 250.0, "theta_e": 0.1}, "theta_e", 3.0, grid=grid, workers=1, unfold=True,
                  phi0_max=1.45, archive=tmp_path / "u.h5")
    loaded = eb.load(tmp_path / "u.h5")
    groups = [[b.group for b in m.diagram.branches] for m in loaded.members]
    assert "unfold" not in groups[0]          # dtheta = 0: nothing is disconnected
    assert "unfold" in groups[1]
    plain = eb.sweep({"r": 250.0, "theta_e": 0.1}, "theta_e", 3.0, grid=grid, workers=1, phi0_max=1.45)
    assert len(plain.members[1].diagram.branches) < len(sw.members[1].diagram.branches)
    # an archive of the sweep with unfold is not resumed as the sweep without it
    with pytest.raises(ValueError, match="another sweep"):
        eb.sweep({"r": 250.0, "theta_e": 0.1}, "theta_e", 3.0, grid=grid, workers=1, phi0_max=1.45,
                 archive=tmp_path / "u.h5")
