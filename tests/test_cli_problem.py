"""``elastobif trace --problem FILE.py:NAME``, ``info`` and ``plot`` of a user problem,
run as a user runs them (a subprocess), on a problem file written into tmp_path.

Oracle: Bratu's problem u'' + lam exp(u) = 0, u(0) = u(1) = 0 has the exact solutions
``u(s) = 2 ln(cosh(t/4) / cosh(t (s - 1/2) / 2))``, ``lam = t**2 / (2 cosh(t/4)**2)``,
and its fold at ``(t/4) tanh(t/4) = 1``: lam = 3.513830719125161.
"""

import math
import textwrap

import numpy as np
import pytest
from numpy.testing import assert_allclose

import elastobif as eb

from _cli import run_cli, stderr_lines

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
LAM_FOLD = 3.513830719125161
U_FOLD = 1.1868421686343895

MODEL = textwrap.dedent('''
    import casadi as ca
    import elastobif as eb


    def bratu():
        return eb.BVP(lambda s, y, p: [-p["lam"] * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
                      domain=(0.0, 1.0), params={"lam": 0.0, "mu": 1.0}, order=2, components=("u",),
                      name="bratu")


    BRATU = bratu()
    NUMBER = 3


    def needs_args(order):
        return bratu()


    def not_a_bvp():
        return 42


    def raises():
        raise ZeroDivisionError("no problem today")
''')


def _write_model(d):
    (d / "mymodel.py").write_text(MODEL)
    (d / "broken.py").write_text("import casadi\nraise RuntimeError('the file is broken')\n")
    return d / "mymodel.py"


def bratu_lam_of_u(u_half):
    t = 4 * math.acosh(math.exp(u_half / 2))
    return t ** 2 / (2 * math.cosh(t / 4) ** 2)


@pytest.fixture(scope="module")
def traced(tmp_path_factory):
    """One trace of Bratu's problem by the CLI, with a figure: (directory, result)."""
    d = tmp_path_factory.mktemp("bratu")
    _write_model(d)
    p = run_cli(["trace", "--problem", "mymodel.py:bratu", "--param", "lam", "--stop", "4",
                 "--monitor-max", "10", "--set", "lam=0.5", "-o", "out.h5", "--plot", "out.png"], d)
    return d, p


def test_trace_writes_the_exact_fold(traced):
    d, p = traced
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert p.stdout.splitlines()[-1].startswith("ok:")
    assert "u(0.5) = 1.18684" in p.stdout
    diag = eb.load(d / "out.h5")
    assert diag.meta["command"].startswith("elastobif trace --problem mymodel.py:bratu")
    b = diag.branches[0]
    assert (b.problem, b.components, b.monitor) == ("bratu", ("u",), "u(0.5)")
    # --set lam=0.5 is the start; mu keeps the file's value
    assert_allclose([b.values[0], b.fixed["lam"]], [0.5, 0.5], rtol=0, atol=1e-12)
    assert b.fixed["mu"] == 1.0
    fold = [s for s in diag.special if s.kind == "LP"]
    assert len(fold) == 1
    assert_allclose(fold[0].value, LAM_FOLD, rtol=0, atol=1e-10)
    assert_allclose(fold[0].phi0, U_FOLD, rtol=0, atol=1e-8)
    assert (d / "out.png").read_bytes()[:8] == PNG_MAGIC


def test_info_of_user_archive(traced):
    d, _ = traced
    p = run_cli(["info", "out.h5"], d)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0] == "diagram: 1 branches, 1 special points (complete)"
    row = next(ln for ln in lines if ln.split()[:1] == ["LP1"])
    key, value = row.split()[4].split("=")
    assert key == "lam"
    assert_allclose(float(value), LAM_FOLD, rtol=0, atol=1e-10)
    p = run_cli(["info", "out.h5", "--json"], d)
    assert p.returncode == 0, p.stderr
    import json
    br = json.loads(p.stdout)["branches"][0]
    assert br["problem"] == eb.load(d / "out.h5").branches[0].problem != ""
    assert br["monitor"] == "u(0.5)" and br["components"] == ["u"] and br["domain"] == [0.0, 1.0]
    assert br["fixed"]["lam"] == 0.5          # the start (--set lam=0.5)


def test_plot_of_user_archive(traced):
    """The monitor against the parameter, labelled by its name; --shapes draws u(s)."""
    from elastobif.plot import SOLUTION_GID, diagram_figure
    d, _ = traced
    p = run_cli(["plot", "out.h5", "-o", "fig.png", "--shapes", "LP1,b0:-1"], d)
    assert p.returncode == 0, p.stderr
    assert (d / "fig.png").read_bytes()[:8] == PNG_MAGIC
    diag = eb.load(d / "out.h5")
    fig = diagram_figure([diag], shapes=[(0, "LP1")])
    ax, sax = fig.axes[:2]
    assert ax.get_ylabel() == "u(0.5)" and ax.get_xlabel() == "lam"
    assert sax.get_xlabel() == "s"
    (line,) = [ln for ln in sax.get_lines() if (ln.get_gid() or "").startswith(SOLUTION_GID)]
    s, u = line.get_xdata(), line.get_ydata()
    t = 4 * math.acosh(math.exp(U_FOLD / 2))
    assert_allclose(u, 2 * np.log(math.cosh(t / 4) / np.cosh(t * (s - 0.5) / 2)), rtol=0, atol=1e-8)
    p = run_cli(["plot", "out.h5", "-o", "x.png", "--y", "x_end"], d)
    assert p.returncode == 2 and "is the plate's" in p.stderr and "Traceback" not in p.stderr


def test_restart_from_stored_fold(traced):
    d, _ = traced
    p = run_cli(["trace", "--problem", "mymodel.py:BRATU", "--from", "out.h5:LP1", "--param", "lam",
                 "--stop", "1", "--monitor-max", "6", "-o", "restart.h5", "--quiet"], d)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines() == ["ok: every branch reached its end, every point resolved to tol"]
    diag = eb.load(d / "restart.h5")
    assert len(diag.branches) == 2
    for b in diag.branches:
        assert_allclose(b.values[0], LAM_FOLD, rtol=0, atol=1e-10)
        assert_allclose(b.values[-1], 1.0, rtol=0, atol=1e-12)
        assert_allclose(b.values, [bratu_lam_of_u(u) for u in b.phi0], rtol=0, atol=1e-9)
    # one half below the fold (u(1/2) < U_FOLD), the other above
    assert sorted(b.phi0[-1] < U_FOLD for b in diag.branches) == [False, True]


def test_early_end_is_exit_3(tmp_path):
    _write_model(tmp_path)
    p = run_cli(["trace", "--problem", "mymodel.py:bratu", "--param", "lam", "--stop", "4", "--max-steps", "3",
                 "--no-switch", "--quiet"], tmp_path)
    assert p.returncode == 3, p.stderr
    assert p.stdout.splitlines()[-1].startswith("WARNING: 1 problem: branch 0 ended early")
    assert not (tmp_path / "out.h5").exists()


BAD = {
    "file missing": (["--problem", "nothere.py:bratu"], "no file 'nothere.py'"),
    "no colon": (["--problem", "mymodel.py"], "--problem must be FILE.py:NAME"),
    "no such name": (["--problem", "mymodel.py:nope"],
                     "has no 'nope' (it defines: bratu, BRATU, needs_args, not_a_bvp, raises)"),
    "not a BVP": (["--problem", "mymodel.py:NUMBER"],
                  "'NUMBER' in 'mymodel.py' is of type int, not an elastobif.BVP"),
    "returns no BVP": (["--problem", "mymodel.py:not_a_bvp"],
                       "not_a_bvp() in 'mymodel.py' returned an object of type int"),
    "required args": (["--problem", "mymodel.py:needs_args"], "has required arguments (order)"),
    "factory raises": (["--problem", "mymodel.py:raises"], "raised ZeroDivisionError: no problem today"),
    "import raises": (["--problem", "broken.py:bratu"],
                      "importing 'broken.py' raised RuntimeError: the file is broken"),
    "unknown --param": (["--problem", "mymodel.py:bratu", "--param", "nu"],
                        "--param: 'nu' is not a parameter of the problem 'bratu' (lam, mu)"),
    "unknown --set": (["--problem", "mymodel.py:bratu", "--set", "nu=1"],
                      "--set: 'nu' is not a parameter of the problem 'bratu' (lam, mu)"),
    "bad --set": (["--problem", "mymodel.py:bratu", "--set", "lam"], "--set must be NAME=VALUE"),
    "bad --bounds": (["--problem", "mymodel.py:bratu", "--bounds", "1"], "--bounds must be LO,HI"),
    "plate option": (["--problem", "mymodel.py:bratu", "--T0", "1", "--phi0-max", "2"],
                     "--T0, --phi0-max are options of the plate, not of --problem"),
    "problem option on the plate": (["--S0", "10", "--monitor-max", "2"],
                                    "--monitor-max is an option of --problem FILE.py:NAME, not of the plate"),
    "plate --from a user point": (["--S0", "10", "--from", "out.h5:LP1"],
                                  "is a point of the problem 'bratu': give --problem FILE.py:NAME too"),
    "--set with --from": (["--problem", "mymodel.py:bratu", "--from", "out.h5:LP1", "--set", "lam=1"],
                          "with --from, the parameters come from the stored point; drop --set"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input(name, traced, tmp_path):
    d, _ = traced
    extra, message = BAD[name]
    args = ["trace", "--param", "lam", "--stop", "4", "-o", str(tmp_path / "x.h5"), *extra]
    if "--problem" not in extra:
        args[2] = "T0"
    p = run_cli(args, d)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    lines = stderr_lines(p.stderr)
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("elastobif: error: ")
    assert message in lines[0]
    assert not (tmp_path / "x.h5").exists()
