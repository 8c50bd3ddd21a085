"""Physical units: docs/model.md's numbers for the paper's plate."""

import math
import subprocess
import sys

import pytest

import elastobif as eb
from elastobif.plate.units import lengths, quantity


def test_paper_plate():
    p = eb.Plate.from_physical(H="0.8mm", E="66kPa", rho=1020, gamma=0.05, theta_e="45deg")
    assert round(p.S0, 3) == 0.885
    assert round(p.T0, 3) == 0.280
    ls = lengths(0.8e-3, 66e3, 1020, 0.05)
    assert round(ls.Hc * 1e3, 3) == 0.464
    assert round(ls.r) == 246
    assert round(ls.l_chi * 1e3, 2) == 7.06
    assert round(ls.l_EC * 1e3, 2) == 7.50
    assert round(ls.l_gamma * 1e3, 2) == 2.24
    assert round(ls.l_EG, 3) == 0.550
    assert p.theta_e == pytest.approx(math.pi / 4, abs=1e-15)


def test_ratio():
    p = eb.Plate.from_ratio(1.71, 250, 1.0)
    assert round(p.T0, 5) == 0.28598
    assert round(p.S0, 5) == 0.89999
    # and back
    assert p.H_over_Hc == pytest.approx(1.71, rel=1e-14)
    assert p.r == pytest.approx(250, rel=1e-12)


@pytest.mark.parametrize("text,si", [("0.8mm", 8e-4), ("66kPa", 66e3), ("1020", 1020.0), ("0.05", 0.05),
                                     ("2cm", 0.02), ("45deg", math.pi / 4), ("1.5e-3m", 1.5e-3)])
def test_quantity(text, si):
    assert quantity(text) == pytest.approx(si, rel=1e-15)


@pytest.mark.parametrize("bad", ["", "mm", "1.2furlong", "nan", "inf"])
def test_quantity_bad(bad):
    with pytest.raises(ValueError):
        quantity(bad)


def test_units_cli():
    out = subprocess.run([sys.executable, "-m", "elastobif", "units", "--H", "0.8mm", "--E", "66kPa",
                          "--rho", "1020", "--gamma", "0.05"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "S0      = 0.884816" in out.stdout
    assert "Hc      = 0.463747 mm" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "elastobif", "units", "--H", "-1mm", "--E", "66kPa",
                          "--rho", "1020", "--gamma", "0.05"], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1


PAPER = dict(H="0.8mm", E="66kPa", rho="1020", gamma="0.05", theta_e="45deg")


@pytest.mark.parametrize("field,text,expected,got", [
    ("gamma", "0.05deg", "a surface tension (N/m)", "an angle"),
    ("H", "0.8kPa", "a length (m)", "a pressure"),
    ("E", "66mm", "a pressure (Pa)", "a length"),
    ("rho", "1020m/s2", "a density (kg/m3)", "an acceleration"),
    ("g", "9.81N/m", "an acceleration (m/s2)", "a surface tension"),
    ("theta_e", "0.5mm", "an angle (rad)", "a length"),
    ("dtheta", "0.1kg/m3", "an angle (rad)", "a density"),
])
def test_wrong_dimension_is_refused(field, text, expected, got):
    with pytest.raises(ValueError) as exc:
        eb.Plate.from_physical(**{**PAPER, field: text})
    assert str(exc.value) == f"{field}: expected {expected}, got {text!r} ({got})"


@pytest.mark.parametrize("field,text", [("gamma", "0.05deg"), ("H", "0.8kPa"), ("E", "66mm"), ("rho", "2deg")])
def test_wrong_dimension_cli(field, text):
    args = {"H": "0.8mm", "E": "66kPa", "rho": "1020", "gamma": "0.05", field: text}
    argv = [sys.executable, "-m", "elastobif", "units"] + [f"--{k}={v}" for k, v in args.items()]
    out = subprocess.run(argv, capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stdout == ""
    assert out.stderr.startswith(f"elastobif: error: {field}: expected ")
    assert "Traceback" not in out.stderr and out.stderr.count("\n") == 1


@pytest.mark.parametrize("field,text,si", [
    ("H", "0.8mm", 0.8e-3), ("H", "800um", 0.8e-3), ("H", "800µm", 0.8e-3), ("H", "0.08 cm", 0.8e-3),
    ("E", "66kPa", 66e3), ("E", "0.066MPa", 66e3), ("E", "66kpa", 66e3),
    ("rho", "1020", 1020.0), ("rho", "1020kg/m3", 1020.0), ("rho", "1.02g/cm3", 1020.0),
    ("rho", "1020 kg/m^3", 1020.0), ("gamma", "0.05N/m", 0.05), ("gamma", "50mN/m", 0.05),
    ("g", "9.81m/s2", 9.81), ("theta_e", "45deg", math.pi / 4), ("theta_e", "0.5rad", 0.5),
    ("dtheta", "-2deg", -math.pi / 90),
])
def test_named_quantity(field, text, si):
    assert quantity(text, field) == pytest.approx(si, rel=1e-14)


@pytest.mark.parametrize("field,text", [("H", "-0.8mm"), ("H", "0mm"), ("E", "-66kPa"), ("rho", "0"),
                                        ("gamma", "-50mN/m"), ("g", "0m/s2"), ("gamma", -0.05)])
def test_non_positive_is_refused(field, text):
    with pytest.raises(ValueError, match=f"^{field} must be positive, got "):
        quantity(text, field)
    with pytest.raises(ValueError, match=f"^{field} must be positive"):
        eb.Plate.from_physical(**{**PAPER, field: text})


@pytest.mark.parametrize("text,msg", [("mm", "not a quantity"), ("1.2 parsec-ish", "unknown unit"), ("0.03 inch", "unit .inch. in .0.03 inch. is not metric"),
                                      ("1 mm mm mm", "expected a length"), (True, "expected a number")])
def test_bad_named_quantity(text, msg):
    with pytest.raises(ValueError, match=f"^H: {msg}"):
        quantity(text, "H")


def test_pint_is_not_imported_by_import_elastobif():
    code = "import sys, elastobif; print('pint' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
