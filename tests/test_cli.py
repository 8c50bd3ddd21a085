"""The command line, run as a user runs it: ``python -m elastobif ...`` in a subprocess."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import elastobif as eb
from elastobif.cli import main

from _cli import info_and_heavy_imports, run_cli, stderr_lines

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
THETA_PI_4 = "0.7853981633974483"
GOOD = ["trace", "--param", "T0", "--stop", "6", "--S0", "10", "--theta-e", THETA_PI_4, "--at", "3.5,4"]


def assert_no_complete_archive(path):
    if path.exists():
        assert eb.load(path).complete is False


def _bad_cases():
    base = ["trace", "--param", "T0", "--stop", "6", "--S0", "10"]
    return {
        "theta_e=4": base + ["--theta-e", "4"],
        "S0=nan": ["trace", "--param", "T0", "--stop", "6", "--S0", "nan"],
        "stop=inf": ["trace", "--param", "T0", "--stop", "inf", "--S0", "10"],
        "param=foo": ["trace", "--param", "foo", "--stop", "6", "--S0", "10"],
        "stop=start": ["trace", "--param", "T0", "--T0", "1", "--stop", "1", "--S0", "10"],
        "N=4": base + ["--N", "4"],
        "from-missing": ["trace", "--param", "T0", "--stop", "6", "--from", "{tmp}/missing.h5:BP1"],
        "from-corrupt": ["trace", "--param", "T0", "--stop", "6", "--from", "{tmp}/corrupt.h5:BP1"],
    }


BAD = _bad_cases()


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input(name, tmp_path):
    (tmp_path / "corrupt.h5").write_bytes(np.random.default_rng(1).bytes(3000))
    out = tmp_path / "out.h5"
    args = [a.replace("{tmp}", str(tmp_path)) for a in BAD[name]] + ["-o", out]
    p = run_cli(args, tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    lines = stderr_lines(p.stderr)
    assert len(lines) == 1, p.stderr
    assert "error" in lines[0]
    assert_no_complete_archive(out)


def test_unwritable_output(tmp_path):
    target = "/nonexistent_dir/x.h5"
    p = run_cli(GOOD + ["-o", target], tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    lines = stderr_lines(p.stderr)
    assert len(lines) == 1, p.stderr
    assert "error" in lines[0]
    assert not os.path.exists(target)


@pytest.mark.parametrize("args", [
    ["trace", "--param", "T0", "--stop", "6", "--theta-e", "4", "-o", "{out}", "--quiet"],
    ["trace", "--param", "T0", "--stop", "6", "--N", "4", "-o", "{out}", "--quiet"],
    ["info", "{tmp}/missing.h5"],
])
def test_bad_input_in_process(args, tmp_path, capsys):
    out = tmp_path / "out.h5"
    argv = [a.replace("{out}", str(out)).replace("{tmp}", str(tmp_path)) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = stderr_lines(err)
    assert len(lines) == 1 and "error" in lines[0], err
    assert_no_complete_archive(out)


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    p = run_cli(GOOD + ["-o", "out.h5"], d)
    return d, p


def test_good_trace(good_run):
    d, p = good_run
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    diag = eb.load(d / "out.h5")
    assert diag.complete is True
    assert len(diag.branches) == 3
    bp = next(s for s in diag.special if s.label == "BP1")
    np.testing.assert_allclose(bp.value, 2.891616200409, rtol=0, atol=1e-10)
    assert diag.branches[0].fixed == {"T0": 0.0, "S0": 10.0, "theta_e": math.pi / 4, "dtheta": 0.0}
    assert sorted(s.value for s in diag.special if s.kind == "AT" and s.branch == 0) == [3.5, 4.0]


def test_info(good_run):
    d, _ = good_run
    p = run_cli(["info", "out.h5"], d)
    assert p.returncode == 0, p.stderr
    assert "BP1" in p.stdout
    assert "complete" in p.stdout


def test_plot(good_run):
    d, _ = good_run
    p = run_cli(["plot", "out.h5", "-o", "out.png"], d)
    assert p.returncode == 0, p.stderr
    png = (d / "out.png").read_bytes()
    assert png[:8] == PNG_MAGIC
    assert len(png) > 1000


def test_restart_from_branch_and_index(good_run):
    """``--from FILE:b1:-1``: the last point of branch 1 (T0 = 6, bent), continued in S0."""
    d, _ = good_run
    src = eb.load(d / "out.h5")
    start = src.point("b1:-1")
    p = run_cli(["trace", "--from", "out.h5:b1:-1", "--param", "S0", "--stop", "12", "-o", "restart.h5",
             "--quiet"], d)
    assert p.returncode == 0, p.stderr
    diag = eb.load(d / "restart.h5")
    assert diag.complete is True
    b0 = diag.branches[0]
    assert b0.param == "S0"
    assert b0.fixed == {**start.plate.as_dict()}
    assert b0.fixed["T0"] == 6.0
    assert b0.values[0] == 10.0 and b0.values[-1] == 12.0
    np.testing.assert_allclose(b0.phi0[0], start.profile[0], rtol=0, atol=1e-10)


def test_restart_from_special_label(good_run):
    d, _ = good_run
    p = run_cli(["trace", "--from", "out.h5:AT4", "--param", "dtheta", "--stop", "0.1", "-o", "r2.h5",
             "--quiet", "--no-switch", "--no-eigen"], d)
    assert p.returncode == 0, p.stderr
    diag = eb.load(d / "r2.h5")
    b0 = diag.branches[0]
    assert b0.fixed["T0"] == 4.0 and b0.values[0] == 0.0 and b0.values[-1] == 0.1


# ---------------------------------------------------------------------------
# problems: early ends and flagged points, in the verdict line and the exit code

TINY = ["trace", "--param", "T0", "--stop", "3.5", "--S0", "10", "--theta-e", "45deg", "--no-switch",
        "--ds-max", "0.5"]


def _hand_diagram(path, end_reason="ds_min: no step above ds_min converges", flags=("", "unresolved")):
    """A one-branch diagram built by hand (two straight-plate points), saved to ``path``."""
    from elastobif.core.basis import cached_basis
    from elastobif.diagram import Branch, Diagram, SpecialPoint
    basis = cached_basis("chebyshev", 12, 4.75)
    b = Branch(param="T0", basis="chebyshev", N=12, L=4.75, tol=1e-10,
               fixed={"T0": 0.0, "S0": 10.0, "theta_e": math.pi / 4, "dtheta": 0.0}, S=basis.S.copy())
    for v, f in zip((0.0, 0.5), flags):
        b.append(v, np.zeros(13), 0, np.full(3, -1.0 + 0j), "AT" if v else "", 1e-12 if not f else 1e-6, f)
    b.end_reason = end_reason
    diag = Diagram(branches=[b], special=[SpecialPoint("AT", 0, 1, 0.5, 0.0, "AT1")])
    diag.save(path)
    return diag


def _last_line(text):
    return [ln for ln in text.splitlines() if ln.strip()][-1]


@pytest.mark.parametrize("quiet", [False, True])
def test_trace_ended_early_says_so(tmp_path, quiet):
    """A branch stopped by --max-steps: exit 3, the problem on stdout and a WARNING verdict last."""
    p = run_cli(TINY + ["--max-steps", "2", "-o", "early.h5"] + (["--quiet"] if quiet else []), tmp_path)
    assert p.returncode == 3, (p.returncode, p.stdout, p.stderr)
    diag = eb.load(tmp_path / "early.h5")
    assert diag.branches[0].end_reason == "max_steps"
    last = _last_line(p.stdout)
    assert last.startswith("WARNING: 1 problem: branch 0 ended early"), p.stdout
    assert "max_steps" in last
    lines = [ln for ln in p.stdout.splitlines() if ln.strip()]
    assert lines[-2].strip() == "problem: " + diag.problems()[0]


@pytest.mark.parametrize("quiet", [False, True])
def test_trace_clean_says_ok(tmp_path, quiet):
    p = run_cli(TINY + ["-o", "ok.h5"] + (["--quiet"] if quiet else []), tmp_path)
    assert p.returncode == 0, (p.returncode, p.stdout, p.stderr)
    assert eb.load(tmp_path / "ok.h5").problems() == []
    assert _last_line(p.stdout) == "ok: every branch reached its end, every point resolved to tol"
    if quiet:
        assert len(p.stdout.strip().splitlines()) == 1


def test_trace_flagged_points_exit_3(tmp_path):
    """N fixed too small: the bent branches' points are flagged "unresolved" -> exit 3."""
    args = ["trace", "--param", "T0", "--stop", "3.5", "--S0", "10", "--theta-e", "45deg", "--ds-max", "0.5",
            "--N", "12", "--no-eigen", "--quiet", "-o", "flag.h5"]
    p = run_cli(args, tmp_path)
    assert p.returncode == 3, (p.returncode, p.stdout, p.stderr)
    diag = eb.load(tmp_path / "flag.h5")
    flagged = [j for j, b in enumerate(diag.branches) if b.flagged]
    assert flagged
    last = _last_line(p.stdout)
    assert last.startswith(f"WARNING: {len(diag.problems())} problem")
    assert f"branch {flagged[0]}: " in last and "flagged (unresolved)" in last


def test_info_marks_early_and_flagged(tmp_path):
    _hand_diagram(tmp_path / "hand.h5")
    p = run_cli(["info", "hand.h5"], tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    header = next(ln for ln in lines if ln.split()[:1] == ["branch"])
    row = next(ln for ln in lines if ln.split()[:2] == ["0", "T0"])
    cols = dict(zip(header.split(), row.split()))
    assert cols["early"] == "EARLY"
    assert cols["flagged"] == "1"
    assert row.rstrip().endswith("ds_min: no step above ds_min converges")
    at = next(ln for ln in lines if ln.split()[:1] == ["AT1"])
    assert at.split()[-1] == "unresolved"
    assert _last_line(p.stdout).startswith("WARNING: 2 problems: branch 0 ended early")


def test_info_clean_branch_not_marked(tmp_path):
    _hand_diagram(tmp_path / "clean.h5", end_reason="stop", flags=("", ""))
    p = run_cli(["info", "clean.h5"], tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    header = next(ln for ln in lines if ln.split()[:1] == ["branch"])
    row = next(ln for ln in lines if ln.split()[:2] == ["0", "T0"])
    cols = dict(zip(header.split(), row.split()))
    assert cols["early"] == "-" and cols["flagged"] == "-"
    assert _last_line(p.stdout).startswith("ok:")


def test_exit_code_failed(tmp_path, monkeypatch, capsys):
    """RuntimeError from the library -> 1 ("failed")."""
    import elastobif

    def boom(*a, **k):
        raise RuntimeError("no solution at the start")
    monkeypatch.setattr(elastobif, "trace", boom)
    assert main(TINY + ["-o", str(tmp_path / "x.h5")]) == 1
    assert "failed: no solution at the start" in capsys.readouterr().err


SCENE = ('kind = "diagram"\n[[trace]]\nid = "a"\nplate = {{ T0 = 0.0, S0 = 10.0, theta_e = "45deg" }}\n'
         'param = "T0"\nstop = 3.5\nswitch = false\nds_max = 0.5\nmax_steps = {max_steps}\n')


@pytest.mark.parametrize("max_steps, code", [(2, 3), (2000, 0)])
def test_scene_verdict(tmp_path, max_steps, code):
    (tmp_path / "tiny.toml").write_text(SCENE.format(max_steps=max_steps))
    p = run_cli(["scene", "tiny.toml", "--quiet"], tmp_path)
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    problems = eb.load(tmp_path / "tiny.h5").problems()
    assert bool(problems) == (code == 3)
    last = _last_line(p.stdout)
    if code:
        assert last.startswith("WARNING: 1 problem: branch 0 ended early") and "max_steps" in last
    else:
        assert last.startswith("ok:")


# ---------------------------------------------------------------------------
# command-line options: thickness coordinates, angles for --stop/--at, --quiet, negative values

def test_trace_from_thickness_and_angle_stop(tmp_path):
    """--H-over-Hc/--r give the plate of Plate.from_ratio; --stop and --at take angles for theta_e."""
    p = run_cli(["trace", "--param", "theta_e", "--stop", "100deg", "--at", "60deg", "--H-over-Hc", "1.54",
                 "--r", "250", "--theta-e", "45deg", "--no-switch", "--ds-max", "0.2", "--no-eigen",
                 "--quiet", "-o", "h.h5"], tmp_path)
    assert p.returncode == 0, (p.stdout, p.stderr)
    b = eb.load(tmp_path / "h.h5").branches[0]
    ref = eb.Plate.from_ratio(1.54, 250, math.radians(45))
    np.testing.assert_allclose([b.fixed["T0"], b.fixed["S0"]], [ref.T0, ref.S0], rtol=1e-15, atol=0)
    np.testing.assert_allclose(b.values[-1], math.radians(100), rtol=1e-15, atol=0)
    at = [v for v, k in zip(b.values, b.kinds) if k == "AT"]
    np.testing.assert_allclose(at, [math.radians(60)], rtol=1e-15, atol=0)


@pytest.mark.parametrize("extra, words", [
    (["--param", "T0", "--stop", "3.5", "--S0", "10", "--H-over-Hc", "1", "--r", "250"],
     ["--H-over-Hc and --r", "cannot be mixed", "--S0"]),
    (["--param", "T0", "--stop", "3.5", "--T0", "1", "--r", "250"], ["cannot be mixed", "--T0"]),
    (["--param", "T0", "--stop", "3.5", "--r", "250"], ["--r needs --H-over-Hc"]),
    (["--param", "T0", "--stop", "3.5deg", "--S0", "10"], ["--stop", "'deg' is for the angles", "T0"]),
    (["--param", "S0", "--stop", "3", "--at", "1,2deg"], ["--at", "'deg' is for the angles", "S0"]),
    (["--param", "theta_e", "--stop", "100dog"], ["--stop", "not a number"]),
    (["--param", "T0", "--stop", "-1", "--S0", "10"], ["outside the range of T0", "T0 must be >= 0"]),
    (["--param", "T0", "--stop", "3", "--S0", "-1"], ["S0 must be >= 0"]),
])
def test_trace_option_errors(tmp_path, capsys, extra, words):
    assert main(["trace", *extra, "-o", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err
    lines = stderr_lines(err)
    assert len(lines) == 1 and lines[0].startswith("elastobif: error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("args, words", [
    (["units", "--H", "-0.8mm", "--E", "66kPa", "--rho", "1020", "--gamma", "0.05"], ["H must be positive"]),
    (["units", "--H", "0.8mm", "--E", "66kPa", "--rho", "1020", "--gamma", "-0.05"], ["gamma must be positive"]),
    (["trace", "--param", "T0", "--stop", "3", "--ds-max", "-0.5", "-o", "{tmp}/x.h5"], ["ds_max"]),
    (["trace", "--param", "T0", "--stop", "3", "--S0", "--theta-e", "1", "-o", "{tmp}/x.h5"],
     ["--S0", "expected one argument"]),
])
def test_negative_values_reach_their_parser(tmp_path, capsys, args, words):
    """``--H -0.8mm``: the error says what is wrong with the value, not argparse's
    'expected one argument' (which stays for an option followed by another option)."""
    assert main([a.replace("{tmp}", str(tmp_path)) for a in args]) == 2
    lines = stderr_lines(capsys.readouterr().err)
    assert len(lines) == 1 and lines[0].startswith("elastobif: error: "), lines
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_quiet_keeps_warnings(tmp_path):
    """--quiet hides the progress and the summary, not the library's warnings."""
    args = ["trace", "--param", "T0", "--stop", "3.5", "--S0", "10", "--theta-e", "45deg", "--ds-max", "0.5",
            "--N", "12", "--no-eigen", "--quiet", "-o", "q.h5"]
    p = run_cli(args, tmp_path)
    assert p.returncode == 3, (p.returncode, p.stdout, p.stderr)
    lines = stderr_lines(p.stderr)
    assert lines and all(ln.startswith("elastobif: warning: ") for ln in lines), p.stderr
    assert any("N too small" in ln and "fixed by the user" in ln for ln in lines)
    # no summary on stdout, only problems and the verdict
    out = [ln for ln in p.stdout.splitlines() if ln.strip()]
    assert all(ln.strip().startswith("problem: ") for ln in out[:-1]) and out[-1].startswith("WARNING")


# ---------------------------------------------------------------------------
# info --json / --csv

def _check_json_against(doc, diag):
    assert doc["complete"] == diag.complete
    assert doc["problems"] == diag.problems()
    assert len(doc["branches"]) == len(diag.branches)
    for jb, b in zip(doc["branches"], diag.branches):
        assert jb["param"] == b.param and jb["end_reason"] == b.end_reason and jb["parent"] == b.parent
        assert jb["ended_early"] == b.ended_early and jb["N"] == b.N and jb["basis"] == b.basis
        assert jb["values"] == list(b.values) and jb["phi0"] == list(b.phi0)
        assert jb["n_unstable"] == list(b.n_unstable) and jb["kinds"] == list(b.kinds)
        assert jb["errors"] == list(b.errors) and jb["flags"] == list(b.flags)
        assert jb["fixed"] == b.fixed
    assert [(s["label"], s["kind"], s["branch"], s["index"], s["value"], s["phi0"]) for s in doc["special"]] == \
        [(s.label, s.kind, s.branch, s.index, s.value, s.phi0) for s in diag.special]
    for js in doc["special"]:
        assert js["flags"] == diag.branches[js["branch"]].flags[js["index"]]


def test_info_json_hand_made(tmp_path):
    import json
    _hand_diagram(tmp_path / "hand.h5")
    p = run_cli(["info", "hand.h5", "--json"], tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    diag = eb.load(tmp_path / "hand.h5")
    _check_json_against(doc, diag)
    assert doc["branches"][0]["ended_early"] is True and doc["branches"][0]["flags"] == ["", "unresolved"]
    assert doc["special"][0]["flags"] == "unresolved"


def test_info_json_of_a_trace(good_run):
    import json
    d, _ = good_run
    p = run_cli(["info", "out.h5", "--json"], d)
    assert p.returncode == 0, p.stderr
    _check_json_against(json.loads(p.stdout), eb.load(d / "out.h5"))


def test_info_csv(good_run):
    import csv
    import io
    d, _ = good_run
    p = run_cli(["info", "out.h5", "--csv"], d)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(io.StringIO(p.stdout)))
    diag = eb.load(d / "out.h5")
    assert len(rows) == sum(len(b) for b in diag.branches)
    labels = {(s.branch, s.index): s.label for s in diag.special}
    for r in rows:
        j, i = int(r["branch"]), int(r["index"])
        b = diag.branches[j]
        assert float(r["value"]) == b.values[i] and float(r["phi0"]) == b.phi0[i]
        assert int(r["n_unstable"]) == b.n_unstable[i] and r["kind"] == b.kinds[i]
        assert r["label"] == labels.get((j, i), "") and r["flags"] == b.flags[i]
        assert float(r["error"]) == b.errors[i] and r["end_reason"] == b.end_reason
        assert r["ended_early"] == str(b.ended_early)


def test_info_json_and_csv_exclusive(tmp_path, capsys):
    _hand_diagram(tmp_path / "hand.h5")
    assert main(["info", str(tmp_path / "hand.h5"), "--json", "--csv"]) == 2
    lines = stderr_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "not allowed with" in lines[0]


def test_interrupted_exit_130(tmp_path):
    """Ctrl-C (SIGINT) during a trace: exit 130, 'interrupted' on stderr, an archive marked incomplete."""
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "int.h5"
    cmd = [sys.executable, "-m", "elastobif", "trace", "--param", "S0", "--stop", "9", "--T0", "0.25",
           "--theta-e", "120deg", "--quiet", "-o", str(out)]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert proc.poll() is None, "the trace ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (proc.returncode, stderr)
    assert stderr_lines(stderr)[-1] == "elastobif: interrupted"
    assert "Traceback" not in stderr
    assert eb.load(out).complete is False


def test_interrupt_swallowed_by_python_is_raised_again(monkeypatch, tmp_path, capsys):
    """A KeyboardInterrupt that Python swallows (raised inside a weakref callback during
    garbage collection: "Exception ignored in ...", and the trace goes on) is raised
    again at the next point: exit 130 and an incomplete archive, not a finished run."""
    from elastobif import cli
    import elastobif.core.driver as D
    calls = []
    orig = D._Driver.store

    def store(self, bi, pt, label_it=True):
        calls.append(1)
        if len(calls) == 5:
            cli._INTERRUPTED[0] = True         # what the SIGINT handler leaves behind
        return orig(self, bi, pt, label_it)
    monkeypatch.setattr(D._Driver, "store", store)
    out = tmp_path / "int.h5"
    code = cli.main(["trace", "--param", "T0", "--stop", "6", "--S0", "10", "--theta-e", "45deg",
                     "--quiet", "-o", str(out)])
    assert code == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "elastobif: interrupted"
    assert eb.load(out).complete is False


def test_info_of_a_trace_imports_neither_casadi_nor_scipy(good_run):
    d, _ = good_run
    p, rc, heavy = info_and_heavy_imports("out.h5", d)
    assert p.returncode == 0, p.stderr
    assert "BP1" in p.stdout
    assert (rc, heavy) == (0, [])


def test_the_package_names_trace_and_sweep_stay_functions_after_their_modules_import():
    """``eb.trace`` and ``eb.sweep`` share their names with their modules, and the
    package imports lazily: importing the module must not replace the function."""
    code = ("import elastobif as eb, elastobif.trace, elastobif.sweep, inspect, pickle\n"
            "from elastobif.trace import trace\nfrom elastobif.sweep import run_member\n"
            "print(inspect.isfunction(eb.trace), inspect.isfunction(eb.sweep), eb.trace is trace,"
            " pickle.loads(pickle.dumps(eb)) is eb, 'Plate' in dir(eb))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["True"] * 5


def test_estimates_by_default_bound_every_point(tmp_path):
    """By default every point of the default scene gets a bound, and on the bent
    branches the bound at T0 = 4 is not below the error of Phi(0) against the shooting
    value 0.3306812420249 (DOP853 at rtol 1e-13, benchmarks/anchor_auto.py). With
    ``--no-estimates`` no bound is computed (NaN); ``--estimates`` (the default) is
    still taken, and both together are refused."""
    p = run_cli(GOOD + ["--quiet", "-o", "est.h5"], tmp_path)
    assert p.returncode == 0, (p.returncode, p.stdout, p.stderr)
    d = eb.load(tmp_path / "est.h5")
    for b in d.branches:
        assert any(b.estimated) and np.all(np.isfinite(b.error_phi0)) and np.all(np.isfinite(b.error_param))
    bent = [b for b in d.branches if b.parent]
    assert len(bent) == 2
    for b in bent:
        i = b.values.index(4.0)
        assert abs(abs(b.phi0[i]) - 0.3306812420249) <= b.error_phi0[i] + 1e-13
    q = run_cli(GOOD + ["--no-estimates", "--quiet", "-o", "plain.h5"], tmp_path)
    assert q.returncode == 0
    assert all(np.all(np.isnan(b.error_phi0)) for b in eb.load(tmp_path / "plain.h5").branches)
    r = run_cli(GOOD + ["--estimates", "--quiet", "-o", "again.h5"], tmp_path)
    assert r.returncode == 0
    assert [b.error_phi0 for b in eb.load(tmp_path / "again.h5").branches] == [b.error_phi0 for b in d.branches]
    z = run_cli(GOOD + ["--estimates", "--no-estimates", "--quiet", "-o", "both.h5"], tmp_path)
    assert z.returncode == 2 and z.stderr.strip().splitlines() == [
        "elastobif: error: --estimates and --no-estimates contradict each other"], z.stderr
    assert not (tmp_path / "both.h5").exists()
