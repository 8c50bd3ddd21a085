"""The compiled BVP residual of the generic core, against values written out by hand."""

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from elastobif.core.bvp import CompiledBVP


@pytest.mark.parametrize("linear", [None, np.diag([1.0, 2.0, 3.0])])
def test_residual_with_structural_zeros(linear):
    """g = [0, p x1**2, 0] with the zeros structural (rows wholly in the linear part):
    CasADi used to write the one nonzero into row 0 of the dense output."""
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 1)
    g = ca.vertcat(ca.SX(1, 1), p * x[1] ** 2, ca.SX(1, 1))
    cb = CompiledBVP(x, p, g, linear=linear)
    xv, pv = np.array([1.0, 2.0, 3.0]), np.array([2.0])
    A = np.zeros((3, 3)) if linear is None else linear
    r, Jx, Jp = cb.eval(xv, pv)
    assert_allclose(r, A @ xv + [0.0, 8.0, 0.0], rtol=0, atol=1e-15)
    assert_allclose(Jx, A + np.array([[0, 0, 0], [0, 8.0, 0], [0, 0, 0]]), rtol=0, atol=1e-15)
    assert_allclose(Jp[:, 0], [0.0, 4.0, 0.0], rtol=0, atol=1e-15)
    F, B = np.zeros(4), np.zeros((4, 4), order="F")
    cb.eval_bordered(xv, pv, 0, F, B)
    assert_allclose(F[:3], r, rtol=0, atol=1e-15)
    assert_allclose(B[:3, :3], Jx, rtol=0, atol=1e-15)
    assert_allclose(B[:3, 3], Jp[:, 0], rtol=0, atol=1e-15)
