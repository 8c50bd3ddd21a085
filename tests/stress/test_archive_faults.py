"""Archives under faults: a CLI trace killed with SIGKILL at seeded random
moments, truncated and overwritten files, restarts from incomplete archives,
and reproducibility of the same command.

The long job is the buckling scene to S0 = 8 with ds_max = 0.02 (hundreds of
points with switching and stability). Each kill lands 0.5 to 3 s after the
archive first appears; the file left behind must load, say it is incomplete,
and hold only true solutions.
"""


import numpy as np
import pytest
from numpy.testing import assert_array_equal

import elastobif as eb

from _cli import killed_run, run_cli, stderr_lines
from _stress import assert_finite, assert_points_solve

LONG_JOB = ["trace", "--param", "S0", "--stop", "8", "--T0", "0.25", "--theta-e", "2.0943951023931953",
            "--ds-max", "0.02", "--tol", "1e-8"]
DELAYS = np.random.default_rng(31337).uniform(0.5, 3.0, 3)
#: (delay, branches to wait for): three kills while the straight branch is traced,
#: and one while the bent branches are (their points re-solve non-trivially)
KILLS = [(float(d), 1) for d in DELAYS] + [(float(DELAYS[0]), 2)]


def _killed_run(tmp_path, delay, n_branches=1):
    return killed_run(LONG_JOB, tmp_path / "killed.h5", delay, n_branches)


@pytest.fixture(scope="module", params=KILLS,
                ids=[f"kill@{d:.2f}s" + ("" if n == 1 else f"-after-{n}-branches") for d, n in KILLS])
def killed(request, tmp_path_factory):
    delay, n = request.param
    d = tmp_path_factory.mktemp("kill")
    return _killed_run(d, delay, n)


def test_killed_archive_loads_incomplete(killed):
    diag = eb.load(killed)
    assert diag.complete is False
    assert diag.branches, "no branch in the archive"
    b0 = diag.branches[0]
    assert b0.param == "S0" and b0.values[0] == 0.0 and len(b0) >= 1
    assert b0.fixed["T0"] == 0.25
    assert all(b.tol == 1e-8 for b in diag.branches)
    for s in diag.special:
        assert s.branch < len(diag.branches) and s.index < len(diag.branches[s.branch])
        assert diag.branches[s.branch].kinds[s.index] == s.kind


def test_killed_archive_marks_the_interrupted_branch(killed):
    """Only the branch being computed when the run was killed has no end reason; it
    is shown as interrupted, and the problems say the run did not finish. (A branch
    that had been re-discretised used to keep its "resolution: ..." reason while it
    went on, so a killed run showed it as an ordinary end.)"""
    diag = eb.load(killed)
    reasons = [b.end_reason for b in diag.branches]
    assert all(reasons[:-1]), reasons
    for r in reasons:
        assert not r.startswith("resolution") or "no finer discretisation" in r, reasons
    problems = diag.problems()
    assert any("did not finish" in p for p in problems)
    if not reasons[-1]:
        assert any("interrupted" in p for p in problems)
        row = [ln for ln in diag.table().splitlines() if ln.split()[:1] == [str(len(reasons) - 1)]]
        assert row and row[0].rstrip().endswith("interrupted")


def test_killed_archive_holds_solutions(killed, request):
    diag = eb.load(killed)
    assert_finite(diag)
    n = assert_points_solve(diag)
    assert n >= 1
    if "after" in request.node.callspec.id:
        assert len(diag.branches) >= 2 and any(np.any(np.asarray(b.phi0) != 0) for b in diag.branches)


def test_damaged_copies_of_the_killed_archive(killed, tmp_path):
    data = killed.read_bytes()
    rng = np.random.default_rng(len(data))
    half = tmp_path / "half.h5"
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(eb.ArchiveError):
        eb.load(half)
    one_short = tmp_path / "short.h5"
    one_short.write_bytes(data[:-1])
    with pytest.raises(eb.ArchiveError):
        eb.load(one_short)
    for trial in range(4):
        bad = bytearray(data)
        start = int(rng.integers(512, len(bad) - 40))
        bad[start:start + 32] = bytes((b ^ 0xFF) for b in bad[start:start + 32])
        q = tmp_path / f"bad{trial}.h5"
        q.write_bytes(bytes(bad))
        with pytest.raises(eb.ArchiveError):
            eb.load(q)
    # a damaged header (the checksum itself)
    head = bytearray(data)
    head[40] ^= 0x01
    q = tmp_path / "head.h5"
    q.write_bytes(bytes(head))
    with pytest.raises(eb.ArchiveError):
        eb.load(q)
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    with pytest.raises(eb.ArchiveError):
        eb.load(empty)


def test_cli_refuses_a_damaged_archive(killed, tmp_path):
    data = killed.read_bytes()
    bad = tmp_path / "bad.h5"
    bad.write_bytes(data[: len(data) - 100])
    p = run_cli(["trace", "--from", f"{bad}:b0:-1", "--param", "S0", "--stop", "9", "-o", "x.h5", "--quiet"],
                tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    assert len(stderr_lines(p.stderr)) == 1, p.stderr
    assert not (tmp_path / "x.h5").exists() or eb.load(tmp_path / "x.h5").complete is False


def _restart_args(diag, path, out):
    b0 = diag.branches[0]
    v = b0.values[-1]
    stop = v + 0.3 if v < 7.5 else v - 0.3
    return ["trace", "--from", f"{path}:b0:-1", "--param", "S0", "--stop", repr(float(stop)), "--no-switch",
            "--tol", "1e-8", "-o", out, "--quiet"], stop


def test_restart_from_incomplete_archive(killed, tmp_path):
    diag = eb.load(killed)
    args, stop = _restart_args(diag, killed, "restart.h5")
    p = run_cli(args, tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    r = eb.load(tmp_path / "restart.h5")
    assert r.complete is True
    b = r.branches[0]
    src = diag.point("b0:-1")
    assert b.fixed == {**src.plate.as_dict()}
    assert b.values[0] == diag.branches[0].values[-1]
    assert b.values[-1] == stop
    np.testing.assert_allclose(b.phi0[0], src.profile[0], rtol=0, atol=1e-8)
    assert_finite(r, eigen=True)
    assert_points_solve(r)


def test_same_command_twice_gives_identical_arrays(killed, tmp_path):
    diag = eb.load(killed)
    outs = []
    for k in range(2):
        args, _ = _restart_args(diag, killed, f"run{k}.h5")
        p = run_cli(args, tmp_path)
        assert p.returncode == 0, p.stderr
        outs.append(eb.load(tmp_path / f"run{k}.h5"))
    a, b = outs
    assert len(a.branches) == len(b.branches)
    for x, y in zip(a.branches, b.branches):
        fx, fy = x.freeze(), y.freeze()
        for key in fx:
            assert_array_equal(fx[key], fy[key], err_msg=key)
        assert_array_equal(x.S, y.S)
        assert x.kinds == y.kinds and x.end_reason == y.end_reason and (x.N, x.L) == (y.N, y.L)
    assert a.special == b.special
