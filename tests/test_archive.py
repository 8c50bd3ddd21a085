"""HDF5 archives: round trip, a run killed mid-way, damaged files, restarts."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import elastobif as eb
from elastobif.diagram import Branch

from _cli import killed_run
from _scenes import default_scene


def assert_same_diagram(a, b):
    assert a.complete == b.complete
    assert len(a.branches) == len(b.branches)
    for p, q in zip(a.branches, b.branches):
        for f in dataclasses.fields(Branch):
            x, y = getattr(p, f.name), getattr(q, f.name)
            if isinstance(x, (str, int, float, dict)):
                assert x == y, f.name
            else:
                assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f.name)
    assert a.special == b.special


def test_round_trip(default_diagram, tmp_path):
    path = tmp_path / "out.h5"
    default_diagram.save(path)
    back = eb.load(path)
    assert back.complete is True
    assert_same_diagram(default_diagram, back)
    assert [s.label for s in back.special] == [s.label for s in default_diagram.special]


def test_round_trip_without_eigenvalues(tmp_path):
    diag = default_scene(eigen=False)
    path = tmp_path / "noeig.h5"
    diag.save(str(path))
    back = eb.load(str(path))
    assert_same_diagram(diag, back)
    assert all(np.all(np.asarray(b.n_unstable) == -1) for b in back.branches)


def test_archive_kwarg_writes_the_complete_diagram(tmp_path):
    path = tmp_path / "live.h5"
    diag = default_scene(eigen=False, archive=path)
    back = eb.load(path)
    assert back.complete is True
    assert_same_diagram(diag, back)


def test_incomplete_flag_round_trips(default_diagram, tmp_path):
    d = eb.Diagram(branches=default_diagram.branches[:1], special=default_diagram.special[:1],
                   meta=dict(default_diagram.meta), complete=False)
    path = tmp_path / "part.h5"
    d.save(path)
    back = eb.load(path)
    assert back.complete is False
    assert_same_diagram(d, back)


def test_restart_from_loaded_point_equals_in_memory(default_diagram, tmp_path):
    path = tmp_path / "out.h5"
    default_diagram.save(path)
    back = eb.load(path)
    label = next(s.label for s in default_diagram.special
                 if s.kind == "AT" and s.value == 4.0 and s.phi0 > 0)
    sp = back.point(label)
    assert sp.plate.T0 == 4.0
    assert_array_equal(sp.profile, default_diagram.point(label).profile)
    r1 = eb.trace(sp, param="dtheta", stop=0.1, eigen=False)
    r2 = eb.trace(default_diagram.point(label), param="dtheta", stop=0.1, eigen=False)
    b1, b2 = r1.branches[0], r2.branches[0]
    assert b1.fixed == {**sp.plate.as_dict(), "dtheta": 0.0}
    assert b1.values[0] == 0.0 and b1.values[-1] == 0.1
    assert_allclose(b1.profiles[0], sp.profile, rtol=0, atol=1e-10)
    assert_array_equal(np.asarray(b1.profiles), np.asarray(b2.profiles))


def test_killed_run_leaves_a_readable_incomplete_archive(tmp_path):
    args = ["trace", "--param", "S0", "--stop", "8", "--T0", "0.25", "--theta-e", "2.0943951023931953",
            "--ds-max", "0.02"]
    out = killed_run(args, tmp_path / "out.h5", delay=2.0, timeout=60)
    diag = eb.load(out)
    assert diag.complete is False
    assert any(len(b) > 0 for b in diag.branches)
    b0 = diag.branches[0]
    assert b0.param == "S0" and b0.values[0] == 0.0


def test_truncated_file(default_diagram, tmp_path):
    good = tmp_path / "good.h5"
    default_diagram.save(good)
    data = good.read_bytes()
    bad = tmp_path / "half.h5"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(eb.ArchiveError):
        eb.load(bad)


def test_random_bytes_file(tmp_path):
    bad = tmp_path / "random.h5"
    bad.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(eb.ArchiveError):
        eb.load(bad)


def test_missing_file(tmp_path):
    with pytest.raises(eb.ArchiveError):
        eb.load(tmp_path / "missing.h5")


def test_archive_error_is_a_value_error():
    assert issubclass(eb.ArchiveError, ValueError)


def test_overwritten_bytes_give_archive_error(tmp_path, default_scene_for_corruption=None):
    """A valid archive with bytes overwritten in the middle is reported, not half-read
    (HDF5 itself may crash on damaged metadata: the checksum is checked first)."""
    import math
    import numpy as np
    import elastobif as eb
    d = eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4), "T0", 4.0, switch=False, eigen=False)
    p = tmp_path / "ok.h5"
    d.save(p)
    data = bytearray(p.read_bytes())
    rng = np.random.default_rng(7)
    for trial in range(5):
        bad = bytearray(data)
        start = int(rng.integers(512, len(bad) - 60))
        bad[start:start + 50] = rng.integers(0, 256, 50, dtype=np.uint8).tobytes()
        q = tmp_path / f"bad{trial}.h5"
        q.write_bytes(bytes(bad))
        with pytest.raises(eb.ArchiveError):
            eb.load(q)
