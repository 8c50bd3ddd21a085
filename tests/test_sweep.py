"""Sweeps (elastobif.sweep): the grid, one archive, the engines agree bit for bit,
resume, the summary read by xarray, bad input, failed members."""

import json
import math
import os
import sys

import numpy as np
import pytest

import elastobif as eb
from elastobif.sweep import grid_points

from _cli import info_and_heavy_imports, run_cli

#: a small sweep of the issue's kind (each member a trace in T0 at S0 = 10)
GRID = {"theta_e": list(np.linspace(0.2, 1.4, 4)), "dtheta": [0.0, 0.1]}
CLI = ["sweep", "--param", "T0", "--stop", "6", "--S0", "10", "--grid", "theta_e=0.2:1.4:4",
       "--grid", "dtheta=0,0.1"]


def same_diagram(a, b):
    """Every stored value of two diagrams is identical (bit for bit)."""
    assert len(a.branches) == len(b.branches)
    for x, y in zip(a.branches, b.branches):
        fx, fy = x.freeze(), y.freeze()
        for k in fx:
            np.testing.assert_array_equal(fx[k], fy[k], err_msg=k)
        assert (x.kinds, x.flags, x.end_reason, x.N, x.L, x.fixed) == (y.kinds, y.flags, y.end_reason, y.N, y.L,
                                                                       y.fixed)
    assert [(s.kind, s.branch, s.index, s.value, s.phi0, s.label) for s in a.special] == \
        [(s.kind, s.branch, s.index, s.value, s.phi0, s.label) for s in b.special]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "serial.h5"
    sw = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=1, archive=path)
    return path, sw


def test_members_are_the_grid_and_each_is_one_trace(serial):
    path, sw = serial
    loaded = eb.load(path)
    assert isinstance(loaded, eb.Sweep) and loaded.complete
    expect = [{"theta_e": float(t), "dtheta": float(d)} for t in np.linspace(0.2, 1.4, 4) for d in (0.0, 0.1)]
    assert [m.coords for m in loaded.members] == expect
    for m in loaded.members:
        assert m.error == ""
        direct = eb.trace(eb.Plate(S0=10, theta_e=m.coords["theta_e"], dtheta=m.coords["dtheta"]), "T0", 6)
        same_diagram(m.diagram, direct)


def test_process_pool_stores_the_same_values(serial, tmp_path):
    path, _ = serial
    sw = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=2, archive=tmp_path / "pool.h5")
    assert sw.stats["engine"] == "pool" and sw.stats["workers"] == 2
    a, b = eb.load(path), eb.load(tmp_path / "pool.h5")
    for ma, mb in zip(a.members, b.members):
        assert ma.coords == mb.coords
        same_diagram(ma.diagram, mb.diagram)


def test_rerun_computes_nothing_and_an_archive_of_another_sweep_is_refused(serial, tmp_path):
    path, _ = serial
    copy = tmp_path / "copy.h5"
    copy.write_bytes(path.read_bytes())
    sw = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=1, archive=copy)
    assert sw.stats["computed"] == 0 and sw.stats["skipped"] == 8 and sw.complete
    before = copy.read_bytes()
    with pytest.raises(ValueError, match="holds another sweep"):
        eb.sweep(eb.Plate(S0=10), "T0", 5, grid=GRID, workers=1, archive=copy)
    assert copy.read_bytes() == before


def test_summary_is_a_labelled_dataset_for_xarray(serial):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    path, _ = serial
    sw = eb.load(path)
    rows = []
    for m in sw.members:
        d = m.diagram
        for s in d.special:
            if s.kind != "AT":
                rows.append((m.index, m.coords["theta_e"], m.coords["dtheta"], s.kind, s.value, s.phi0))
    assert rows, "the grid crosses the bending onset: there are branch points"
    with xr.open_dataset(path, group="summary", engine="h5netcdf") as ds:
        np.testing.assert_array_equal(ds["theta_e"].values, np.linspace(0.2, 1.4, 4))
        np.testing.assert_array_equal(ds["dtheta"].values, [0.0, 0.1])
        assert ds["status"].dims == ("theta_e", "dtheta")
        assert (ds["status"].values == "done").all()
        got = list(zip(ds["member"].values.tolist(), ds["point_theta_e"].values.tolist(),
                       ds["point_dtheta"].values.tolist(), ds["kind"].values.tolist(), ds["value"].values.tolist(),
                       ds["phi0"].values.tolist()))
        assert got == rows
        # a branch point of the straight plate at dtheta = 0 is the exact onset (docs/model.md)
        from elastobif.plate.linear import onset_T0
        bp = ds.where((ds["kind"] == "BP") & (ds["point_dtheta"] == 0.0) & (ds["branch"] == 0), drop=True)
        assert bp.sizes["point"] > 0
        np.testing.assert_allclose(bp["value"].values, onset_T0(10.0, bp["point_theta_e"].values), rtol=0,
                                   atol=1e-8)
        # the straight plate gains one unstable eigenvalue at its first branch point
        assert (bp["dn_unstable"].values == 1).all()


def test_cli_sweep_info_and_progress(tmp_path):
    r = run_cli([*CLI, "--workers", "1", "-o", "s.h5"], tmp_path)
    assert r.returncode in (0, 3), r.stderr
    assert "8 members computed serially" in r.stdout
    assert "members/s" in r.stdout and "s per member" in r.stdout
    assert "8/8 done, 0 running, 0 failed" in r.stderr
    r2 = run_cli([*CLI, "--workers", "1", "-o", "s.h5"], tmp_path)
    assert "nothing to compute: all 8 members" in r2.stdout
    q = run_cli([*CLI, "--workers", "1", "-o", "q.h5", "--quiet"], tmp_path)
    assert q.stderr == ""
    info = run_cli(["info", "s.h5"], tmp_path)
    assert info.returncode == 0
    assert "sweep: 8 of 8 members (complete), 0 failed" in info.stdout
    assert "grid theta_e: 4 values" in info.stdout
    js = json.loads(run_cli(["info", "s.h5", "--json"], tmp_path).stdout)
    assert [m["coords"] for m in js["members"]] == grid_points(eb.load(tmp_path / "s.h5").job)


@pytest.mark.parametrize("extra, message", [
    (["--grid", "theta_e=0.2:1.4:0"], "the grid is empty"),
    (["--grid", "theta_e="], "the grid is empty"),
    (["--grid", "colour=1,2"], "unknown grid coordinate 'colour'"),
    (["--grid", "theta_e=0.2:3.5:4"], "outside the parameters' range"),
    (["--grid", "T0=1,2"], "is the continued parameter"),
    (["--grid", "theta_e=0.5", "--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler"),
])
def test_bad_input_is_one_line_exit_2_and_no_archive(tmp_path, extra, message):
    port = _free_port()
    extra = [e.format(port=port) for e in extra]
    r = run_cli(["sweep", "--param", "T0", "--stop", "6", "--S0", "10", *extra, "-o", "bad.h5"], tmp_path)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("elastobif: error: ") and message in lines[0], lines
    assert not (tmp_path / "bad.h5").exists()


def test_no_grid_at_all(tmp_path):
    r = run_cli(["sweep", "--param", "T0", "--stop", "6", "-o", "bad.h5"], tmp_path)
    assert r.returncode == 2 and "the grid is empty" in r.stderr
    assert not (tmp_path / "bad.h5").exists()


def test_a_failed_member_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    tr = sys.modules["elastobif.trace"]     # (elastobif.trace is also the function)
    real = tr.trace

    def flaky(plate, *a, **k):
        if plate.theta_e == GRID["theta_e"][1] and plate.dtheta == 0.1:
            raise RuntimeError("no convergence\nat all")
        return real(plate, *a, **k)
    monkeypatch.setattr(tr, "trace", flaky)
    sw = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=1, archive=tmp_path / "f.h5")
    bad = [m for m in sw.members if m.error]
    assert [m.index for m in bad] == [3] and bad[0].error == "RuntimeError: no convergence at all"
    loaded = eb.load(tmp_path / "f.h5")
    assert loaded.complete and len(loaded.members) == 8
    assert loaded.members[3].diagram is None and loaded.members[3].error == bad[0].error
    assert any("member 3" in p and "failed" in p for p in loaded.problems())
    assert all(m.diagram is not None for m in loaded.members if m.index != 3)


def test_thickness_grid_and_python_api_checks():
    with pytest.raises(ValueError, match="grid theta_e is empty"):
        eb.sweep(eb.Plate(S0=10), "T0", 6, grid={"theta_e": []})
    with pytest.raises(ValueError, match="the grid is empty"):
        eb.sweep(eb.Plate(S0=10), "T0", 6, grid={})
    with pytest.raises(ValueError, match="cannot be mixed"):
        eb.sweep({"T0": 1.0, "r": 250}, "theta_e", 1.0, grid={"H_over_Hc": [1.0, 2.0]})
    with pytest.raises(ValueError, match="needs r"):
        eb.sweep({}, "theta_e", 1.0, grid={"H_over_Hc": [1.0, 2.0]})
    with pytest.raises(ValueError, match="workers or client"):
        eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=2, client=object())
    sw = eb.sweep({"r": 250, "theta_e": 0.1}, "theta_e", 0.6, grid={"H_over_Hc": [1.7, 2.2]}, workers=1,
                  tol=1e-6, switch=False)
    assert [m.coords for m in sw.members] == [{"H_over_Hc": 1.7}, {"H_over_Hc": 2.2}]
    b = sw.members[1].diagram.branches[0]
    # a trace in theta_e runs in the plate's coordinates: the member is that plate
    plate = eb.Plate.from_ratio(2.2, 250, 0.1)
    assert (b.fixed["T0"], b.fixed["S0"], b.values[0]) == (plate.T0, plate.S0, 0.1)


def _free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def thickness_sweep(tmp_path_factory):
    path = tmp_path_factory.mktemp("phase") / "pm.h5"
    return eb.sweep({"r": 250, "theta_e": 0.1}, "theta_e", 3.0, grid={"H_over_Hc": [1.2, 1.71, 2.2],
                                                                       "dtheta": [0.0]},
                    workers=1, tol=1e-6, phi0_max=1.45, archive=path), path


def test_phases_change_at_the_exact_onset(thickness_sweep):
    from scipy import optimize
    from elastobif.plate.linear import onset_function
    from elastobif.plot import phases
    sw, _ = thickness_sweep
    for m in sw.members:
        x = m.coords["H_over_Hc"]

        T0, S0 = x ** (-7 / 3), x ** (-5 / 3) * 250 ** (1 / 7)     # docs/model.md

        def f(th):
            return onset_function(T0, S0, th)
        grid = np.linspace(0.1, 3.0, 600)
        k = int(np.flatnonzero(np.sign(f(grid[1:])) != np.sign(f(grid[:-1])))[0])
        onset = optimize.brentq(f, grid[k], grid[k + 1], xtol=1e-14)
        ph = phases(m.diagram, [0.1, onset - 1e-3, onset + 1e-3])
        # straight (alone) from the start of the window to the onset, never after it
        assert ph[0] == 1 and ph[1] in (1, 3) and ph[2] in (0, 2), (x, onset, ph)


def test_phasemap_figure_and_cli_plot(thickness_sweep, tmp_path):
    from elastobif.plot import PHASE_COLORS, phasemap_figure
    sw, path = thickness_sweep
    fig = phasemap_figure(eb.load(path))
    ax = fig.axes[0]
    mesh = ax.collections[0]
    Z = np.ma.getdata(mesh.get_array()).reshape(3, -1)
    assert set(np.unique(Z)) <= {0, 1, 2, 3}
    # every thickness starts straight at theta_e = 0.1
    assert (Z[:, 0] == 1).all()
    assert [t.get_text() for t in ax.get_legend().get_texts()][:4] == ["none", "straight only", "bent only", "both"]
    assert len(PHASE_COLORS) == 4
    r = run_cli(["plot", str(path), "-o", "pm.png"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "pm.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_onset_curve_members_are_the_exact_onset(tmp_path):
    from elastobif.plate.linear import onset_T0
    sw = eb.sweep({"S0": 10.0}, "T0", 0.0, grid={"theta_e": [math.pi / 4, math.pi / 3]}, workers=1,
                  archive=tmp_path / "o.h5", onset={"along": "S0", "search_stop": 10.0})
    loaded = eb.load(tmp_path / "o.h5")
    assert loaded.complete and "each the onset in T0 along S0" in loaded.table()
    for m in loaded.members:
        (cv,) = m.diagram.curves
        assert (cv.param, cv.along) == ("T0", "S0") and len(cv) > 5
        # the continued branch point is the Airy formula's onset (docs/model.md)
        np.testing.assert_allclose(cv.values, onset_T0(np.asarray(cv.along_values), m.coords["theta_e"]),
                                   rtol=0, atol=1e-8)
    with pytest.raises(ValueError, match="needs dtheta = 0"):
        eb.sweep({"S0": 10.0}, "T0", 0.0, grid={"dtheta": [0.1]}, onset={"along": "S0", "search_stop": 10.0})


def test_phasemap_scene(tmp_path):
    from elastobif.scenes import SceneError, load_scene, run_scene
    here = os.path.join(os.path.dirname(__file__), "..", "branches", "phasemap.toml")
    sc = load_scene(here)
    assert sc.kind == "phasemap" and sc.plot == {"x": "theta_e", "y": "H_over_Hc"}
    p = tmp_path / "pm.toml"
    p.write_text('kind = "phasemap"\n[sweep]\nparam = "theta_e"\nstop = 1.6\nplate = { r = 250, theta_e = 0.1 }\n'
                 'grid = { H_over_Hc = "1.7:2.2:2", dtheta = [0.0] }\ntol = 1e-6\nworkers = 1\n')
    sw = run_scene(str(p))
    assert sw.complete and [m.coords["H_over_Hc"] for m in sw.members] == [1.7, 2.2]
    assert (tmp_path / "pm.png").exists() and isinstance(eb.load(tmp_path / "pm.h5"), eb.Sweep)
    p.write_text(p.read_text().replace("workers = 1", "colour = 1"))
    with pytest.raises(SceneError, match="unknown keys"):
        load_scene(str(p))
    p.write_text(p.read_text().replace("colour = 1\n", "").replace('"1.7:2.2:2"', '"1.7:2.2:0"'))
    with pytest.raises(SceneError, match="grid H_over_Hc is empty"):
        load_scene(str(p))


def test_a_member_edited_after_the_run_is_refused(serial, tmp_path):
    import h5py
    path, _ = serial
    copy = tmp_path / "edited.h5"
    copy.write_bytes(path.read_bytes())
    with h5py.File(copy, "a") as f:
        ds = f["traces/0002/branches/000/phi0"]
        ds[0] = ds[0] + 1e-3
    sw = eb.load(copy)
    assert sw.members[1].diagram is not None
    with pytest.raises(eb.ArchiveError, match="member 2 is damaged or was edited"):
        sw.members[2].diagram


@pytest.mark.parametrize("n, workers", [(1, 2), (7, 2), (64, 2), (1000, 4), (30, 1)])
def test_dask_chunks_cover_every_member_once(n, workers):
    from elastobif.sweep import CHUNK_MAX, CHUNK_TASKS, _chunks
    todo = list(range(3, 3 + n))
    ch = _chunks(todo, workers)
    assert [i for c in ch for i in c] == todo
    assert all(1 <= len(c) <= CHUNK_MAX for c in ch)
    assert len(ch) >= min(n, CHUNK_TASKS * workers)
    # largest first, and the tail one member per chunk: no worker waits at the end
    # for a long chunk of another's
    sizes = [len(c) for c in ch]
    assert sizes == sorted(sizes, reverse=True)
    assert sizes[-min(workers, n):] == [1] * min(workers, n)


def test_pool_commits_the_tail_as_members_finish(tmp_path, monkeypatch):
    """Once no member waits for a worker, each finished member is committed as it ends
    (the idle worker costs nothing), so the end of the sweep writes one member, not
    the batch since the last commit; the final commit, with nothing left, is skipped."""
    import multiprocessing
    import time

    sweep_mod = sys.modules["elastobif.sweep"]
    tr = sys.modules["elastobif.trace"]
    real = tr.trace

    def slow_last(plate, *a, **k):
        if plate.theta_e == GRID["theta_e"][-1] and plate.dtheta == 0.1:
            time.sleep(1.5)
        return real(plate, *a, **k)
    monkeypatch.setattr(tr, "trace", slow_last)
    # forked workers inherit the patched trace
    monkeypatch.setattr(sweep_mod, "_pool_context", lambda: multiprocessing.get_context("fork"))
    done = []
    sw = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=2, archive=tmp_path / "t.h5",
                  commit_interval=1e9, progress=lambda s: done.append(s["done"]))
    # no commit is ever due by time: the seven fast members were committed while the
    # slow one ran, and the slow one on its own
    assert 7 in done and done[-1] == 8
    assert sw.stats["commits"] >= 2
    assert eb.load(tmp_path / "t.h5").complete


def test_info_of_a_sweep_imports_neither_casadi_nor_scipy(tmp_path):
    """``elastobif info`` reads a sweep archive with h5py and NumPy alone (the 1000-member
    archive's target is under a second, and CasADi and SciPy are most of the import)."""
    r = run_cli([*CLI, "--workers", "1", "-o", "s.h5", "--quiet"], tmp_path)
    assert r.returncode in (0, 3), r.stderr
    p, rc, heavy = info_and_heavy_imports("s.h5", tmp_path)
    assert p.returncode == 0, p.stderr
    assert "sweep: 8 of 8 members (complete)" in p.stdout
    assert (rc, heavy) == (0, [])
