"""Scene files: parsing, bad input, and the cheap scenes end to end (archive + figure)."""

import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import elastobif as eb
from elastobif.plot import scene_figure
from elastobif.scenes import SceneError, load_scene, run_scene, value

HERE = os.path.dirname(__file__)
BRANCHES = os.path.join(HERE, "..", "branches")
ALL = ["bendingonset", "bifurcationbending", "bucklingonset", "bifurcationbuckling", "shapes", "h", "h3", "h4"]


@pytest.mark.parametrize("text,expected", [("pi/4", math.pi / 4), ("2pi/3", 2 * math.pi / 3),
                                           ("2*pi/3", 2 * math.pi / 3), ("pi", math.pi), ("45deg", math.pi / 4),
                                           (0.5, 0.5), ("1e-3", 1e-3)])
def test_values(text, expected):
    assert value(text, "x") == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("bad", ["pie", "nan", True, [1]])
def test_bad_values(bad):
    with pytest.raises(SceneError):
        value(bad, "x")


@pytest.mark.parametrize("name", ALL)
def test_every_scene_parses(name):
    sc = load_scene(os.path.join(BRANCHES, name + ".toml"))
    assert sc.name == name
    assert sc.figure.startswith("fig:")


@pytest.mark.parametrize("body,msg", [
    ('kind = "nope"', "kind"),
    ('kind = "diagram"', "[[trace]]"),
    ('kind = "diagram"\n[[trace]]\nparam = "T1"\nstop = 1\nplate = {T0 = 0, S0 = 1, theta_e = 1}', "param"),
    ('kind = "diagram"\n[[trace]]\nparam = "T0"\nstop = 1', "exactly one of plate or from"),
    ('kind = "diagram"\n[[trace]]\nparam = "T0"\nstop = 1\nplate = {T0 = 0}\nbogus = 1', "unknown keys"),
    ('kind = = 1', "TOML"),
])
def test_bad_scenes(tmp_path, body, msg):
    p = tmp_path / "bad.toml"
    p.write_text(body)
    with pytest.raises(SceneError, match=msg.replace("[", r"\[").replace("]", r"\]")):
        load_scene(p)
    r = subprocess.run([sys.executable, "-m", "elastobif", "scene", str(p)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _copy(tmp_path, name):
    dst = tmp_path / f"{name}.toml"
    shutil.copy(os.path.join(BRANCHES, f"{name}.toml"), dst)
    return dst


def test_bifurcationbending_scene(tmp_path):
    path = _copy(tmp_path, "bifurcationbending")
    diag = run_scene(path)
    assert (tmp_path / "bifurcationbending.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    d = eb.load(tmp_path / "bifurcationbending.h5")
    assert d.complete and len(d.branches) == 3
    (bp,) = [s for s in d.special if s.kind == "BP"]
    assert abs(bp.value - 2.891616200409) < 1e-10
    fig = scene_figure(load_scene(path), diag)
    ax = fig.axes[0]
    assert ax.get_xlabel() == r"$T_0$" and ax.get_ylabel() == r"$\Phi(0)$"


def test_bendingonset_scene(tmp_path):
    path = _copy(tmp_path, "bendingonset")
    diag = run_scene(path)
    d = eb.load(tmp_path / "bendingonset.h5")
    numeric = [c for c in d.curves if c.kind == "numeric"]
    exact = [c for c in d.curves if c.kind == "exact"]
    assert len(numeric) == 4 and len(exact) == 4
    from elastobif.plate.linear import onset_T0
    for c in numeric:
        th = eb.Plate.from_coords(c.fixed, c.coords).theta_e
        np.testing.assert_allclose(c.values, onset_T0(np.asarray(c.along_values), th), rtol=0, atol=1e-8)
    ax = scene_figure(load_scene(path), diag).axes[0]
    assert ax.get_xlabel() == r"$S_0$" and ax.get_ylabel() == r"$T_0$"


def test_restart_inside_a_scene(tmp_path):
    """A trace may start from a point of an earlier trace of the same scene."""
    p = tmp_path / "r.toml"
    p.write_text('kind = "diagram"\n'
                 '[[trace]]\nid = "a"\nplate = { T0 = 0.0, S0 = 10.0, theta_e = "pi/4" }\nparam = "T0"\n'
                 'stop = 4.0\nat = [3.5]\n'
                 '[[trace]]\nid = "b"\nfrom = "a:AT2"\nparam = "dtheta"\nstop = 0.05\n')
    d = run_scene(p)
    b = [br for br in d.branches if br.group == "b"]
    assert len(b) == 1 and b[0].values[-1] == 0.05
    assert b[0].values[0] == 0.0 and b[0].fixed["T0"] == 3.5


def test_h4_scene(tmp_path):
    """Hysteresis scene: restarts in dtheta then theta_e; folds marked; paper's axes."""
    path = _copy(tmp_path, "h4")
    diag = run_scene(path)
    groups = {b.group for b in diag.branches}
    assert groups == {"d0", "smooth", "disc_down", "disc_up"}  # "hyst" is not plotted
    assert any(s.kind == "LP" for s in diag.special)
    # the disconnected branch: Phi(0) < 0 all along, dtheta = 0.1
    for b in diag.branches:
        if b.group.startswith("disc"):
            assert b.fixed["dtheta"] == 0.1 and max(b.phi0) < 0
    ax = scene_figure(load_scene(path), diag).axes[0]
    assert ax.get_xlabel() == "θe" and ax.get_ylabel() == r"$\Phi(0)$"


def test_shapes_scene(tmp_path):
    path = _copy(tmp_path, "shapes")
    diag = run_scene(path)
    fig = scene_figure(load_scene(path), diag)
    left, right = fig.axes[:2]
    assert left.get_ylabel() == r"$z/\ell_\chi$" and right.get_xlabel() == r"$x/\ell_\chi$"
    # one neutral mode per branch point of the first trace, and the bent points
    assert len(left.get_lines()) == 5
    assert len(right.get_lines()) >= 2


def test_threshold_figure_axes(tmp_path):
    p = tmp_path / "hh.toml"
    p.write_text('kind = "threshold"\nfigure = "fig:h"\nr = 250\ntheta_range = [0.1, 3.0]\nsamples = 40\n'
                 'modes = 2\n')
    diag = run_scene(p)
    assert len([c for c in diag.curves if c.kind == "exact"]) >= 2
    ax = scene_figure(load_scene(p), diag).axes[0]
    assert ax.get_xlabel() == r"$\theta_e$" and ax.get_ylabel() == r"$H/\mathcal{H}$"
