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


# --- modified against damaged (issue 9, case 12) ------------------------------

def _header_content(path):
    from elastobif.archive import USERBLOCK
    head = open(path, "rb").read(USERBLOCK).split(b"\n")
    line = next(x for x in head if x.startswith(b"content "))
    return line[len(b"content "):].decode()


def _small_diagram():
    import math
    return eb.trace(eb.Plate(T0=0.0, S0=10.0, theta_e=math.pi / 4), "T0", 4.0, switch=False, eigen=False)


def test_attribute_added_with_h5py_is_read_as_modified(default_diagram, tmp_path, caplog):
    import h5py
    path = tmp_path / "noted.h5"
    default_diagram.save(path)
    with h5py.File(path, "a") as f:
        f.attrs["note"] = "x"
        f["branches/000"].attrs["note"] = "y"
    with caplog.at_level("WARNING", logger="elastobif.archive"):
        back = eb.load(path)
    assert_same_diagram(default_diagram, back)
    assert back.meta["checksum"] == "modified"
    assert any("modified" in r.getMessage() for r in caplog.records)
    first = back.table().splitlines()[0]
    assert first.endswith("(complete; checksum: modified)")


def test_attribute_added_with_h5py_cli_info(tmp_path):
    import h5py
    from _cli import run_cli
    path = tmp_path / "noted.h5"
    _small_diagram().save(path)
    with h5py.File(path, "a") as f:
        f.attrs["note"] = "x"
    r = run_cli(["info", path], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].endswith("(complete; checksum: modified)")
    assert "modified" in r.stderr and "Traceback" not in r.stderr


def test_intact_archive_has_no_checksum_flag(tmp_path):
    path = tmp_path / "ok.h5"
    d = _small_diagram()
    d.save(path)
    for verify in (True, False):
        back = eb.load(path, verify=verify)
        assert "checksum" not in back.meta
        assert "checksum" not in back.table().splitlines()[0]


def test_edited_data_is_refused_unless_verify_false(tmp_path):
    import h5py
    path = tmp_path / "edited.h5"
    d = _small_diagram()
    d.save(path)
    with h5py.File(path, "a") as f:
        f["branches/000/phi0"][0] = 0.5
    with pytest.raises(eb.ArchiveError, match="data were edited"):
        eb.load(path)
    back = eb.load(path, verify=False)
    assert back.branches[0].phi0[0] == 0.5
    assert back.meta["checksum"] == "data changed"


@pytest.mark.parametrize("what", ["end_reason", "new branch"])
def test_changed_or_added_objects_of_ours_are_refused(tmp_path, what):
    import h5py
    path = tmp_path / "changed.h5"
    _small_diagram().save(path)
    with h5py.File(path, "a") as f:
        if what == "end_reason":
            f["branches/000"].attrs["end_reason"] = "edited by hand"
        else:
            f.copy("branches/000", "branches/001")
    with pytest.raises(eb.ArchiveError, match="data were edited"):
        eb.load(path)


def test_content_digest_is_that_of_the_file_read_back(default_diagram, tmp_path):
    """The digest the writer computes from what it writes equals the one the
    reader computes from the file (curves and thickness coordinates included)."""
    import h5py
    from elastobif.archive import _content_digest
    from elastobif.onset import OnsetCurve
    thick = eb.trace(eb.Plate.from_ratio(1.71, 250, 0.1), "theta_e", 0.3, switch=False, eigen=False)
    curve = OnsetCurve("T0", "S0", "chebyshev", 4, 5.0, 1e-10, {"T0": 1.0, "S0": 2.0, "theta_e": 0.5,
                       "dtheta": 0.0}, np.linspace(0, 5, 5), values=[1.0, 2.0], along_values=[0.0, 1.0],
                       modes=[np.ones(5), np.zeros(5)], end_reason="stop", label="θ = π/4")
    with_curve = eb.Diagram(curves=[curve], complete=False, meta={"command": "ünïcode"})
    for j, d in enumerate((default_diagram, thick, with_curve, eb.Diagram())):
        path = tmp_path / f"d{j}.h5"
        d.save(path)
        with h5py.File(path, "r") as f:
            assert _content_digest(f) == _header_content(path)


def test_random_overwrites_are_refused(tmp_path):
    """Bytes overwritten anywhere after the header of a file nobody edited with HDF5
    are refused, including bytes in space HDF5 does not use (the file's data are
    then intact, but nothing explains the change); verify=False reads only those,
    with the data as written."""
    d = _small_diagram()
    p = tmp_path / "ok.h5"
    d.save(p)
    data = p.read_bytes()
    rng = np.random.default_rng(11)
    reasons = set()
    for trial in range(30):
        bad = bytearray(data)
        n = int(rng.integers(1, 40))
        start = int(rng.integers(512, len(bad) - n))
        bad[start:start + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        if bytes(bad) == data:
            continue
        q = tmp_path / f"bad{trial}.h5"
        q.write_bytes(bytes(bad))
        with pytest.raises(eb.ArchiveError, match="is damaged") as exc:
            eb.load(q)
        reasons.add(str(exc.value).split("(", 1)[1][:20])
        if "bytes HDF5 does not use" in str(exc.value):
            back = eb.load(q, verify=False)
            assert back.meta["checksum"] == "bytes changed"
            assert_same_diagram(d, back)
    # every overwrite is refused (above); the trials reach at least the three ways of
    # telling: data digest, HDF5 cannot read it, unused bytes (a string dataset that
    # no longer decodes is a fourth)
    assert len(reasons) >= 3, reasons


def test_damaged_header_is_refused(tmp_path):
    p = tmp_path / "ok.h5"
    _small_diagram().save(p)
    data = p.read_bytes()
    for at in (40, 100, 170, 190):     # in the bytes digest, the content digest, the size, the seal
        bad = bytearray(data)
        bad[at] ^= 0x01
        q = tmp_path / f"head{at}.h5"
        q.write_bytes(bytes(bad))
        with pytest.raises(eb.ArchiveError, match="damaged"):
            eb.load(q)


def test_truncated_file_is_refused_before_hdf5_opens_it(tmp_path):
    from elastobif.archive import _check_superblock
    good = tmp_path / "good.h5"
    _small_diagram().save(good)
    _check_superblock(str(good))
    data = good.read_bytes()
    for cut in (len(data) - 1, len(data) // 2, 600):
        bad = tmp_path / f"cut{cut}.h5"
        bad.write_bytes(data[:cut])
        with pytest.raises(eb.ArchiveError, match="truncated"):
            eb.load(bad)
    longer = tmp_path / "longer.h5"
    longer.write_bytes(data + b"\0" * 100)
    with pytest.raises(eb.ArchiveError, match="extended"):
        eb.load(longer)


def test_incomplete_diagram_shows_the_interrupted_branch(default_diagram, tmp_path):
    b0, b1 = (dataclasses.replace(b, end_reason=b.end_reason) for b in default_diagram.branches[:2])
    b1.end_reason = ""
    d = eb.Diagram(branches=[b0, b1], complete=False)
    for diag in (d, None):
        if diag is None:
            d.save(tmp_path / "part.h5")
            diag = eb.load(tmp_path / "part.h5")
        lines = diag.table().splitlines()
        assert lines[2].endswith(b0.end_reason) and "interrupted" not in lines[2]
        assert lines[3].endswith("  interrupted")
    done = eb.Diagram(branches=[b0, b1], complete=True)
    assert "interrupted" not in done.table()


def test_archive_without_content_checksum(tmp_path):
    """An archive sealed the way elastobif did before content digests (SHA-256 of the
    bytes only) is read while intact; once modified it is refused, with the way out."""
    import hashlib
    import h5py
    from elastobif.archive import USERBLOCK, _MAGIC
    path = tmp_path / "old.h5"
    d = _small_diagram()
    d.save(path)
    raw = bytearray(path.read_bytes())
    head = _MAGIC + hashlib.sha256(raw[USERBLOCK:]).hexdigest().encode() + b"\n"
    raw[:USERBLOCK] = head + b"\0" * (USERBLOCK - len(head))
    path.write_bytes(bytes(raw))
    assert "checksum" not in eb.load(path).meta
    with h5py.File(path, "a") as f:
        f.attrs["note"] = "x"
    with pytest.raises(eb.ArchiveError, match=r"without a content checksum; load\(path, verify=False\)"):
        eb.load(path)
    back = eb.load(path, verify=False)
    assert back.meta["checksum"] == "unverified"
    assert_same_diagram(d, back)


def _write_image(diag):
    import io

    import h5py

    from elastobif.archive import _write
    b = io.BytesIO()
    with h5py.File(b, "w") as f:
        digest = _write(diag, f)
    return b.getvalue(), digest


def test_the_writers_low_level_calls_write_what_h5py_would(monkeypatch):
    # archive._write creates its attributes and datasets with h5py's low-level calls
    # (without h5py's per-call checks a three-branch member's image took 9.7 ms, not 16.0);
    # the file must be byte for byte what h5py's attrs[...] = and create_dataset write:
    # a plate with hysteresis (flags, notes, bounds), a user problem (string-array
    # attributes, a Hopf point's omega) and an onset curve
    import pathlib
    import sys

    from elastobif import archive
    from elastobif.diagram import Diagram
    from elastobif.onset import trace_onset
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "examples"))
    from brusselator import brusselator

    plate = eb.trace(eb.Plate(S0=10.0, theta_e=0.6, dtheta=0.1), "T0", 6.0)
    user = eb.continuation(brusselator(), "B", stop=2.5, switch=False)
    assert any(s.kind == "HB" for s in user.special)
    curve = Diagram(curves=[trace_onset(eb.Plate(S0=10.0, theta_e=np.pi / 4), "T0", "S0", 8.0, search_stop=6.0)])
    for d in (plate, user, curve):
        d.meta["created"] = "2026-12-21T00:00:00+00:00"
    fast = [_write_image(d) for d in (plate, user, curve)]
    monkeypatch.setattr(archive, "_new_attr", lambda h, key, val: h.attrs.__setitem__(key, val))
    monkeypatch.setattr(archive, "_new_dataset", lambda h, key, arr: h.create_dataset(key, data=arr))
    slow = [_write_image(d) for d in (plate, user, curve)]
    for (a, da), (b, db) in zip(fast, slow):
        assert da == db
        assert a == b
