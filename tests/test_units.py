"""Physical units: MODEL.md's numbers for the paper's plate."""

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
