"""Physical units (MODEL.md, "the experimental perspective").

Plate thickness ``H``, Young's modulus ``E``, density ``rho`` (plate = liquid),
surface tension ``gamma``, gravity ``g``; bending stiffness ``B = E H**3 / 12``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

_SUFFIX = {
    "m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "nm": 1e-9,
    "pa": 1.0, "kpa": 1e3, "mpa": 1e6, "gpa": 1e9,
    "n/m": 1.0, "mn/m": 1e-3,
    "kg/m3": 1.0, "kg/m^3": 1.0, "g/cm3": 1e3, "g/cm^3": 1e3,
    "m/s2": 1.0, "m/s^2": 1.0,
    "rad": 1.0, "deg": math.pi / 180,
}


def quantity(text):
    """A number in SI units, from ``"0.8mm"``, ``"66kPa"``, ``"1020"``, ``"45deg"``..."""
    if isinstance(text, (int, float)):
        v = float(text)
    else:
        t = str(text).strip()
        m = re.fullmatch(r"([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*([A-Za-zµ/^0-9]*)", t)
        if not m:
            raise ValueError(f"not a quantity: {text!r}")
        unit = m.group(2).lower()
        if unit and unit not in _SUFFIX:
            raise ValueError(f"unknown unit {m.group(2)!r} in {text!r}")
        v = float(m.group(1)) * _SUFFIX.get(unit, 1.0)
    if not math.isfinite(v):
        raise ValueError(f"not a finite quantity: {text!r}")
    return v


@dataclass(frozen=True)
class Lengths:
    """The four lengths of the problem and the derived dimensionless numbers."""

    l_chi: float
    l_EC: float
    l_gamma: float
    l_EG: float

    @property
    def S0(self):
        return (self.l_chi / self.l_EC) ** 2

    @property
    def T0(self):
        return self.l_chi * self.l_gamma / self.l_EC**2

    @property
    def r(self):
        return self.l_EG / self.l_gamma

    @property
    def Hc(self):
        return self.l_gamma ** (9 / 7) * self.l_EG ** (-2 / 7)


def lengths(H, E, rho, gamma, g=9.81):
    """The lengths ``l_chi, l_EC, l_gamma, l_EG`` of a plate in SI units."""
    for name, v in (("H", H), ("E", E), ("rho", rho), ("gamma", gamma), ("g", g)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive finite number, got {v!r}")
    B = E * H**3 / 12
    return Lengths(l_chi=(B / (rho * g * H)) ** (1 / 3), l_EC=math.sqrt(B / gamma),
                   l_gamma=math.sqrt(gamma / (rho * g)), l_EG=E / (12 * rho * g))


def from_ratio(H_over_Hc, r):
    """``(T0, S0)`` from ``H/Hc`` and ``r = l_EG / l_gamma``:
    ``T0 = (Hc/H)**(7/3)``, ``S0 = (Hc/H)**(5/3) r**(1/7)``."""
    if not (math.isfinite(H_over_Hc) and H_over_Hc > 0):
        raise ValueError(f"H/Hc must be positive, got {H_over_Hc!r}")
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"r must be positive, got {r!r}")
    return H_over_Hc ** (-7 / 3), H_over_Hc ** (-5 / 3) * r ** (1 / 7)
