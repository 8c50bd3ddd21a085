"""Physical units (docs/model.md, "Dimensional parameters").

Plate thickness ``H``, Young's modulus ``E``, density ``rho`` (plate = liquid),
surface tension ``gamma``, gravity ``g``; bending stiffness ``B = E H**3 / 12``.

Quantities with units are read by pint, and each is checked against the
dimension it must have (:data:`DIMENSIONS`): ``"0.05deg"`` is not a surface
tension. Bare numbers are SI (radians for angles).
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass

#: what each named quantity must be: (description, SI unit shown, pint dimensionality).
#: Angles are dimensionless in pint; they are told apart from plain numbers by
#: their root unit, the radian.
DIMENSIONS = {
    "H": ("a length", "m", "[length]"),
    "E": ("a pressure", "Pa", "[mass] / [length] / [time] ** 2"),
    "rho": ("a density", "kg/m3", "[mass] / [length] ** 3"),
    "gamma": ("a surface tension", "N/m", "[mass] / [time] ** 2"),
    "g": ("an acceleration", "m/s2", "[length] / [time] ** 2"),
    "theta_e": ("an angle", "rad", "angle"),
    "dtheta": ("an angle", "rad", "angle"),
}

#: quantities that must be strictly positive
POSITIVE = ("H", "E", "rho", "gamma", "g")

#: units as elastobif's own parser spelled them before pint; pint is
#: case-sensitive, so a spelling it does not know is looked up here
#: case-insensitively ("66kpa" keeps meaning 66 kPa)
_LEGACY = {u.lower(): u for u in ("m", "cm", "mm", "um", "µm", "nm", "Pa", "kPa", "MPa", "GPa",
                                  "N/m", "mN/m", "kg/m3", "g/cm3", "m/s2", "rad", "deg")}

#: the units accepted, with any SI prefix and in any combination: the metric
#: ones. pint knows furlongs and psi too; a plate problem written in them is
#: far more likely a typo than a wish, and bare numbers are SI.
METRIC = ("meter", "gram", "second", "pascal", "newton", "joule", "liter", "bar", "radian", "degree")

_NUMBER = re.compile(r"\s*([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)\s*(.*?)\s*")

_UREG = None


def _exponents(text):
    """pint reads ``m**3`` and ``m^3``; also read ``m3``, ``s2`` (as in ``kg/m3``)."""
    return re.sub(r"(?<=[A-Za-zµμ])([0-9]+)", r"**\1", text)


def _registry():
    """The pint UnitRegistry, built on first use: building it takes about 0.2 s,
    which ``import elastobif`` should not pay."""
    global _UREG
    if _UREG is None:
        import pint
        _UREG = pint.UnitRegistry(preprocessors=[_exponents])
    return _UREG


_KNOWN = (("a length", "[length]"), ("a pressure", "[mass] / [length] / [time] ** 2"),
          ("a density", "[mass] / [length] ** 3"), ("a surface tension", "[mass] / [time] ** 2"),
          ("an acceleration", "[length] / [time] ** 2"), ("a mass", "[mass]"), ("a time", "[time]"),
          ("a force", "[length] * [mass] / [time] ** 2"), ("a velocity", "[length] / [time]"),
          ("an area", "[length] ** 2"), ("a volume", "[length] ** 3"), ("a temperature", "[temperature]"))


def _is_angle(q):
    return q.dimensionless and q.to_root_units().units == _registry().radian


def _describe(q):
    """What kind of quantity ``q`` is, in words: ``"an angle"``, ``"a length"``..."""
    if _is_angle(q):
        return "an angle"
    if q.dimensionless:
        return "a dimensionless number"
    ureg = _registry()
    for words, dim in _KNOWN:
        if q.dimensionality == ureg.get_dimensionality(dim):
            return words
    return f"of dimension {q.dimensionality}"


def _parse(text, where):
    """``text`` as a pint Quantity, or None for a bare number (SI)."""
    t = str(text)
    m = _NUMBER.fullmatch(t)
    if not m:
        raise ValueError(f"{where}not a quantity: {text!r}")
    number, unit = float(m.group(1)), m.group(2)
    if not unit:
        return number, None
    import pint
    ureg = _registry()
    try:
        units = ureg.parse_units(unit)
    except (pint.errors.PintError, AttributeError, TypeError, ValueError, SyntaxError):
        if unit.lower() not in _LEGACY:
            raise ValueError(f"{where}unknown unit {unit!r} in {text!r}") from None
        units = ureg.parse_units(_LEGACY[unit.lower()])
    for unit_name in units._units:
        if not all(parsed[1] in METRIC for parsed in ureg.parse_unit_name(unit_name)):
            raise ValueError(f"{where}unit {unit_name!r} in {text!r} is not metric "
                             f"(use m, Pa, N/m, kg/m3, m/s2, rad or deg, with SI prefixes)")
    return number, ureg.Quantity(number, units)


def quantity(text, name=None):
    """A number in SI units (radians for angles) from ``"0.8mm"``, ``"66kPa"``,
    ``"1020"``, ``"1g/cm3"``, ``"50mN/m"``, ``"45deg"``...

    Parameters
    ----------
    text : str or real
        A bare number (SI, or radians) or a number followed by a unit, read by pint.
    name : str, optional
        One of :data:`DIMENSIONS` (``"H"``, ``"E"``, ``"rho"``, ``"gamma"``,
        ``"g"``, ``"theta_e"``, ``"dtheta"``): the quantity is then checked to
        have that dimension (and, for ``H, E, rho, gamma, g``, to be positive),
        and errors name it. Without a name, any unit is converted to SI and
        nothing is checked.

    Raises
    ------
    ValueError
        One line naming the quantity, e.g. ``gamma: expected a surface tension
        (N/m), got '0.05deg' (an angle)``.
    """
    if name is not None and name not in DIMENSIONS:
        raise ValueError(f"unknown quantity name {name!r}; known: {', '.join(DIMENSIONS)}")
    where = f"{name}: " if name else ""
    if isinstance(text, bool):
        raise ValueError(f"{where}expected a number or a quantity with units, got {text!r}")
    if isinstance(text, numbers.Real):
        v = float(text)
    elif isinstance(text, str):
        number, q = _parse(text, where)
        if q is None:
            v = number
        elif name is None:
            v = float(q.to("radian").magnitude if _is_angle(q) else q.to_base_units().magnitude)
        else:
            words, si, dim = DIMENSIONS[name]
            if dim == "angle":
                ok = _is_angle(q)
            else:
                ok = q.dimensionality == _registry().get_dimensionality(dim)
            if not ok:
                raise ValueError(f"{name}: expected {words} ({si}), got {text!r} ({_describe(q)})")
            v = float(q.to("radian").magnitude if dim == "angle" else q.to_base_units().magnitude)
    else:
        raise ValueError(f"{where}expected a number or a string such as '0.8mm', got {text!r}")
    if not math.isfinite(v):
        raise ValueError(f"{where}not a finite quantity: {text!r}")
    if name in POSITIVE and not v > 0:
        raise ValueError(f"{name} must be positive, got {text!r}")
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
