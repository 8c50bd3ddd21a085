"""The plate BVP discretised on a basis and compiled: one per (basis, N, L)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..core.basis import Basis
from ..core.bvp import BVPSystem, CompiledBVP
from .model import PARAMS, plate_residual


def _domain(x):
    if not abs(x[0]) < math.pi / 2:
        return "|Phi(0)| reached pi/2 (the plate lies on the bath)"
    return None


class PlateDiscretisation:
    """The plate on ``basis`` with ``N`` and ``L``: nodes, compiled residual, BVP system."""

    def __init__(self, basis, N, L, far="robin"):
        self.basis = Basis(basis, N, L)
        x, p, r = plate_residual(self.basis, far)
        self.compiled = CompiledBVP(x, p, r, name=f"plate_{basis}_{N}")
        mass = np.ones(N + 1)
        mass[[0, N]] = 0.0
        self.system = BVPSystem(self.compiled, self.basis.w, mass, PARAMS, check=_domain, monitor=0)
        self.far = far

    @property
    def N(self):
        return self.basis.N

    @property
    def L(self):
        return self.basis.L


@lru_cache(maxsize=32)
def discretisation(basis, N, L, far="robin"):
    """Cached :class:`PlateDiscretisation` (the CasADi graph is built once per key)."""
    return PlateDiscretisation(basis, int(N), float(L), far)
