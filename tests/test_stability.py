"""Stability along the branches (docs/model.md, "Stability").

Supercritical bending (fig:bifurcationbending): the straight plate loses
stability at the branch point and the bent branches are stable. Subcritical
buckling (fig:bifurcationbuckling): the branches from BP1 are unstable and
bend back to smaller S0.
"""

import numpy as np
import pytest

from _scenes import bp_of_branch, children


def test_default_straight_branch_loses_stability_at_bp(default_diagram):
    b = default_diagram.branches[0]
    bp = bp_of_branch(default_diagram, 0)[0]
    nu = np.asarray(b.n_unstable)
    assert np.all(nu[: bp.index] == 0)
    assert np.all(nu[bp.index + 1:] == 1)
    assert bp.index + 1 < len(nu)


def test_default_bent_branches_are_stable(default_diagram):
    kids = children(default_diagram, "BP1")
    assert len(kids) == 2
    for i in kids:
        nu = np.asarray(default_diagram.branches[i].n_unstable)
        assert len(nu) > 2
        # index 0 is the branch point itself (a zero eigenvalue: either count)
        assert np.all(nu[1:] == 0), f"branch {i}: n_unstable = {nu.tolist()}"


def test_buckling_straight_branch_loses_stability_at_bp1(buckling_diagram):
    b = buckling_diagram.branches[0]
    bp = bp_of_branch(buckling_diagram, 0)[0]
    assert bp.label == "BP1"
    nu = np.asarray(b.n_unstable)
    assert np.all(nu[: bp.index] == 0)
    assert np.all(nu[bp.index + 1:] == 1)
    assert bp.index + 1 < len(nu)


def test_buckling_branches_from_bp1_are_unstable_and_subcritical(buckling_diagram):
    bp = bp_of_branch(buckling_diagram, 0)[0]
    kids = children(buckling_diagram, bp.label)
    assert len(kids) == 2
    for i in kids:
        b = buckling_diagram.branches[i]
        nu = np.asarray(b.n_unstable)
        v = np.asarray(b.values)
        assert len(v) > 2
        assert np.all(nu[1:] >= 1), f"branch {i}: n_unstable = {nu.tolist()}"
        # subcritical: the bent branches exist below the branch point's S0
        assert np.all(v[1:] < bp.value), f"branch {i}: S0 from {v[0]} to {v.max()}"


@pytest.mark.parametrize("scene", ["default_diagram", "buckling_diagram"])
def test_stability_changes_only_at_special_points(scene, request):
    diag = request.getfixturevalue(scene)
    for i, b in enumerate(diag.branches):
        nu = np.asarray(b.n_unstable)
        assert np.all(nu >= 0), f"branch {i}: stability not computed"
        special = {s.index for s in diag.special if s.branch == i and s.kind in ("BP", "LP")}
        for j in range(len(nu) - 1):
            if nu[j] == nu[j + 1] or (j == 0 and b.parent):
                continue
            assert {j, j + 1} & special, (
                f"branch {i}: n_unstable {nu[j]} -> {nu[j + 1]} between points {j} and {j + 1} "
                f"({b.param} = {b.values[j]!r} .. {b.values[j + 1]!r}) with no BP/LP there")
