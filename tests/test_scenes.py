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


# --- bad scene files (issue 9, case 11) --------------------------------------

ONSET = 'kind = "onset"\n[[curve]]\nplate = { T0 = 0.0, S0 = 1.0, theta_e = "pi/4" }\nrange = [0.0, 2.0]\nsamples = 20\n'
DIAGRAM = 'kind = "diagram"\n[[trace]]\nplate = { T0 = 0.0, S0 = 10.0, theta_e = "pi/4" }\nparam = "T0"\nstop = 1.0\n'
THRESHOLD = 'kind = "threshold"\nr = 250\ntheta_range = [0.1, 3.0]\nsamples = 20\nmodes = 1\n'


def _scene_cli_error(path, capsys):
    from elastobif.cli import main
    assert main(["scene", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("elastobif: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("name", ["../../escape", "../escape", "sub/escape", "ABSOLUTE", "..", ".",
                                  "a\\b", "", " x"])
def test_scene_name_stays_in_its_folder(tmp_path, capsys, name):
    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    name = str(tmp_path / "escape") if name == "ABSOLUTE" else name
    p = folder / "s.toml"
    p.write_text(f"name = '{name}'\n" + ONSET)   # a TOML literal string: no escapes
    with pytest.raises(SceneError, match=rf"^{p}: name: must be a plain file name"):
        load_scene(p)
    line = _scene_cli_error(p, capsys)
    assert f"{p}: name: must be a plain file name" in line
    written = sorted(str(q.relative_to(tmp_path)) for q in tmp_path.rglob("*") if q.is_file())
    assert written == ["a/b/s.toml"]


def test_scene_name_plain_is_written_beside_it(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('name = "other"\n' + ONSET)
    run_scene(p)
    assert (tmp_path / "other.h5").is_file() and (tmp_path / "other.png").is_file()


@pytest.mark.parametrize("body,field", [
    (DIAGRAM + "[plot]\nxlim = [0]\n", "plot.xlim: expected a list of two numbers"),
    (DIAGRAM + "[plot]\nylim = [1, \"a\"]\n", "plot.ylim[1]: not a number or angle"),
    (DIAGRAM + "[plot]\nxlim = [2, 1]\n", "plot.xlim: expected [lo, hi] with lo < hi"),
    (DIAGRAM + "[plot]\nxlim = 3\n", "plot.xlim: expected a list of two numbers"),
    (DIAGRAM + "[plot]\npanel_titles = [\"a\", \"b\"]\n", "plot.panel_titles: 2 titles for 1 panels"),
    (DIAGRAM + "[plot]\nzoom = 2\n", "plot: unknown keys ['zoom']"),
    (DIAGRAM.replace("[[trace]]\n", "plot = 1\n[[trace]]\n"), "plot: expected a table"),
    ('kind = "diagram"\ntrace = 1\n', "trace: expected one or more [[trace]] tables"),
    (DIAGRAM + "at = 1.5\n", "trace 0.at: expected a list of numbers"),
    (DIAGRAM + "tol = -1e-8\n", "trace 0.tol: must be positive"),
    (DIAGRAM + "switch = \"yes\"\n", "trace 0.switch: expected true or false"),
    (DIAGRAM + "N = 20.5\n", "trace 0.N: expected an integer"),
    (DIAGRAM + "basis = \"fourier\"\n", "trace 0.basis: must be one of chebyshev, legendre"),
    (DIAGRAM + "style = \"bold\"\n", "trace 0.style: must be one of thin, thick"),
    (DIAGRAM.replace("stop = 1.0\n", ""), "trace 0: missing stop"),
    (DIAGRAM.replace("stop = 1.0", "stop = \"pi/0\""), "trace 0.stop: not a number or angle"),
    (DIAGRAM.replace("theta_e = \"pi/4\"", "theta_e = 4"), "trace 0.plate: theta_e"),
    (DIAGRAM + "[[trace]]\nfrom = \"nope:BP1\"\nparam = \"T0\"\nstop = 2\n", "trace 1.from: no earlier trace 'nope'"),
    (DIAGRAM + "[[trace]]\nfrom = \"t0\"\nparam = \"T0\"\nstop = 2\n", "trace 1.from: expected \"ID:LABEL\""),
    (DIAGRAM + "id = \"a\"\n[[trace]]\nid = \"a\"\nfrom = \"a:BP1\"\nparam = \"T0\"\nstop = 2\n",
     "trace 1.id: 'a' is already the id"),
    (DIAGRAM + "[defaults]\ntoll = 1\n", "defaults: unknown keys ['toll']"),
    (DIAGRAM.replace("{ T0 = 0.0, S0 = 10.0, theta_e = \"pi/4\" }", "{ H_over_Hc = 1.5, theta_e = 1 }"),
     "trace 0.plate: missing r"),
    (DIAGRAM.replace("[[trace]]\n", "bogus = 1\n[[trace]]\n"), "unknown keys ['bogus'] for a diagram scene"),
    ('name = 3\n' + ONSET, "name: expected a string"),
    ('title = ["x"]\n' + ONSET, "title: expected a string"),
    (ONSET.replace("range = [0.0, 2.0]", "range = [0]"), "curve 0.range: expected a list of two numbers"),
    (ONSET.replace("samples = 20", "samples = 0"), "curve 0.samples: must be at least 2"),
    (ONSET + "numeric = true\n", "curve 0: missing stop, search_stop"),
    (ONSET + "modes = 2\n", "curve 0.modes: expected a list of mode numbers"),
    (ONSET.replace("range = [0.0, 2.0]\n", ""), "curve 0: missing range"),
    (ONSET.replace(', theta_e = "pi/4"', ""), "curve 0.plate: missing theta_e"),
    ('kind = "onset"\ncurve = [1, 2]\n', "curve: expected one or more [[curve]] tables"),
    (THRESHOLD.replace("theta_range = [0.1, 3.0]", "theta_range = [0]"), "theta_range: expected a list of two"),
    (THRESHOLD.replace("theta_range = [0.1, 3.0]", "theta_range = [0.1, 4.0]"), "theta_range: must lie inside"),
    (THRESHOLD.replace("r = 250", "r = -1"), "r: must be positive"),
    (THRESHOLD.replace("samples = 20", "samples = 1"), "samples: must be at least 2"),
    (THRESHOLD.replace("modes = 1", "modes = \"all\""), "modes: expected an integer"),
    (THRESHOLD + "[[numeric]]\ntheta_e = 1.0\nH_over_Hc = 2.5\nstop = [0.1]\nsearch_stop = 0.5\n",
     "numeric 0.stop: expected a list of two numbers"),
])
def test_bad_field_names_file_and_field(tmp_path, capsys, body, field):
    p = tmp_path / "bad.toml"
    p.write_text(body)
    with pytest.raises(SceneError) as exc:
        load_scene(p)
    assert str(exc.value).startswith(f"{p}: ") and field in str(exc.value), str(exc.value)
    line = _scene_cli_error(p, capsys)
    assert field in line
    assert not (tmp_path / "bad.h5").exists()


def test_scene_not_utf8(tmp_path, capsys):
    p = tmp_path / "latin1.toml"
    p.write_bytes('kind = "diagram"\ntitle = "θ"\n'.encode() + 'name = "é"\n'.encode("latin-1"))
    with pytest.raises(SceneError, match=rf"^{p}: line 3: not UTF-8"):
        load_scene(p)
    assert f"{p}: line 3: not UTF-8" in _scene_cli_error(p, capsys)


@pytest.mark.parametrize("body,line", [('kind = "onset"\n\n[[curve]]\nrange = [0, 1\n', 4),
                                       ('kind = "onset"\n\n[[curve]]\nrange = [0, 1', 4),
                                       ('kind = "onset"\ntitle = "x\nname = "y"\n', 2),
                                       ('kind = = 1\n', 1)])
def test_scene_invalid_toml_names_the_line(tmp_path, capsys, body, line):
    p = tmp_path / "bad.toml"
    p.write_text(body)
    with pytest.raises(SceneError, match=rf"^{p}: line {line}: not valid TOML: "):
        load_scene(p)
    assert f"{p}: line {line}: not valid TOML" in _scene_cli_error(p, capsys)


def test_negative_angle_value():
    assert value("-pi/4", "x") == pytest.approx(-math.pi / 4, rel=1e-15)
    with pytest.raises(SceneError, match="^x: not a number or angle"):
        value("pi/0", "x")


def test_scene_output_taken_fails_before_computing(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    p = folder / "s.toml"
    p.write_text(DIAGRAM)
    (folder / "s.h5").mkdir()   # the output path is taken by a directory
    with pytest.raises(eb.ArchiveError, match="is a directory"):
        run_scene(p)
    assert not (folder / "s.png").exists()


def test_plot_limits_may_be_angles(tmp_path):
    """Limits are checked like every other number of a scene (``"pi"`` is one), and
    the figure gets the checked numbers."""
    p = tmp_path / "lim.toml"
    p.write_text(ONSET + '[plot]\nxlim = [0, "pi"]\nylim = ["0", 3]\n')
    sc = load_scene(p)
    assert sc.plot["xlim"] == (0.0, math.pi) and sc.plot["ylim"] == (0.0, 3.0)
    diag = run_scene(p)
    ax = scene_figure(sc, diag).axes[0]
    assert ax.get_xlim() == (0.0, math.pi) and ax.get_ylim() == (0.0, 3.0)


def test_scene_path_is_a_directory(tmp_path, capsys):
    with pytest.raises(SceneError, match="is a directory"):
        load_scene(tmp_path)
    assert "is a directory" in _scene_cli_error(tmp_path, capsys)
