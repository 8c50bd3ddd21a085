"""Sweeps (issue 13): one 64-member sweep run serially, on a local pool of 2
processes and on a local Dask cluster of 2 workers, in one run; the stored values
compared bit for bit; the overhead per member; a 1000-member archive's
``elastobif info`` and xarray open of its summary.

The 64 members are the phase map's kind (benchmarks/../branches/phasemap.toml):
at r = 250, a trace in theta_e from 0.1 to 3 at 32 thicknesses H/Hc in [0.8, 2.6]
and dtheta = 0, 0.1 (tol 1e-6). Each engine starts cold (new processes) and its
wall time includes its start (pool: the forkserver and its imports; Dask: the
client connecting to an already started cluster). The order is serial, pool, Dask,
Dask, pool, serial, and each engine's figure the mean of its two runs: the load of
this shared machine drifts. The scheduler and workers run in the benchmark's own
session: Linux shares the CPU between sessions (autogroup), and workers in
sessions of their own would get a larger share than the serial run and the pool. The overhead per member of an
engine is ``(W * wall - sum of the members' own trace times) / members``: the time a
worker spent not tracing (start, writing the member's HDF5 image, transfer, the
driver's commits it waited for). Two parts of it are measured on their own: the
round trip of a no-op task through the cluster (per task and worker) and the
writing of a member's image.

Results: build/bench/sweep.json (``$ELASTOBIF_BENCH_DIR``), with the machine's load.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_info, results_dir  # noqa: E402

import elastobif as eb  # noqa: E402

START = {"r": 250, "theta_e": 0.1}
GRID = {"H_over_Hc": list(np.linspace(0.8, 2.6, 32)), "dtheta": [0.0, 0.1]}
OPTS = dict(tol=1e-6, phi0_max=1.45)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _values(path):
    sw = eb.load(path)
    out = []
    for m in sw.members:
        for b in m.diagram.branches:
            out.append((m.coords, {k: v.tobytes() for k, v in b.freeze().items()}, tuple(b.kinds)))
    return out


def _run(label, tmp, **kw):
    path = Path(tmp) / f"{label}.h5"
    t0 = time.perf_counter()
    sw = eb.sweep(START, "theta_e", 3.0, grid=GRID, archive=path, **kw, **OPTS)
    wall = time.perf_counter() - t0
    own = sum(m.seconds for m in sw.members)
    return path, {"wall": wall, "members": len(sw.members), "sum_member_seconds": own,
                  "cpu_seconds_per_member": sw.stats["cpu_seconds_per_member"],
                  "workers": sw.stats["workers"], "engine": sw.stats["engine"],
                  "commits": sw.stats["commits"], "commit_seconds": sw.stats["commit_seconds"],
                  "load_before": os.getloadavg()[0]}


def _cluster(n):
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(eb.__file__).parents[1]),
                                                         os.environ.get("PYTHONPATH", "")]))
    logdir = tempfile.mkdtemp()
    procs = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, cwd=logdir,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    for k in range(n):
        procs.append(subprocess.Popen([str(dask), "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1",
                                       "--nworkers", "1", "--no-dashboard", "--local-directory", logdir],
                                      env=env, cwd=logdir,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return f"tcp://127.0.0.1:{port}", procs, logdir


def _stop(procs):
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=20)


def _image_seconds(path):
    """Mean time to write one member's diagram as the HDF5 image a worker returns."""
    import io

    import h5py

    from elastobif.archive import _write
    sw = eb.load(path)
    diags = [m.diagram for m in sw.members[::8]]
    t0 = time.perf_counter()
    for d in diags:
        with h5py.File(io.BytesIO(), "w") as f:
            _write(d, f)
    return (time.perf_counter() - t0) / len(diags)


def pool_start():
    """Seconds to start a 2-process forkserver pool with elastobif preloaded and run one task."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    t0 = time.perf_counter()
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["elastobif.sweep", "elastobif.trace"])
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        list(ex.map(abs, [1, 2]))
    return time.perf_counter() - t0


def engines(tmp):
    """The three engines in the order serial, pool, Dask, Dask, pool, serial (the load of
    a shared machine drifts: each engine's figure is the mean of its two runs)."""
    from distributed import Client
    runs = {"serial": [], "pool": [], "dask": []}
    paths = {}
    address, procs, logdir = _cluster(2)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                client = Client(address, timeout=5, set_as_default=False)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        client.wait_for_workers(2, timeout=120)
        # the workers import elastobif on their first task: warm them, as a cluster in use would be
        client.run(lambda: __import__("elastobif.sweep"))
        from distributed import as_completed
        t0 = time.perf_counter()
        futs = [client.submit(abs, -i, pure=False) for i in range(256)]
        with client.as_current():
            for _ in as_completed(futs, with_results=True):
                pass
        noop = 2 * (time.perf_counter() - t0) / 256
        kw = {"serial": {"workers": 1}, "pool": {"workers": 2}, "dask": {"client": client}}
        for k, name in enumerate(["serial", "pool", "dask", "dask", "pool", "serial"]):
            paths[name], r = _run(f"{name}{k}", tmp, **kw[name])
            runs[name].append(r)
        client.close()
    finally:
        _stop(procs)
        shutil.rmtree(logdir, ignore_errors=True)
    ref = _values(paths["serial"])
    out = {"dask_noop_task_ms": 1e3 * noop, "member_image_ms": 1e3 * _image_seconds(paths["serial"])}
    for name, rs in runs.items():
        r = {key: float(np.mean([x[key] for x in rs])) for key in ("wall", "sum_member_seconds",
                                                                   "cpu_seconds_per_member", "load_before")}
        r.update(members=rs[0]["members"], workers=rs[0]["workers"], engine=name, walls=[x["wall"] for x in rs],
                 loads=[x["load_before"] for x in rs], commits=rs[0]["commits"],
                 commit_seconds=rs[0]["commit_seconds"])
        if name != "serial":
            r["identical_to_serial"] = _values(paths[name]) == ref
        out[name] = r
    for k, r in out.items():
        if not isinstance(r, dict):
            continue
        W = r["workers"] or 1
        r["overhead_per_member_ms"] = 1e3 * (W * r["wall"] - r["sum_member_seconds"]) / r["members"]
        r["speedup_vs_serial"] = out["serial"]["wall"] / r["wall"]
        r["seconds_per_member"] = r["sum_member_seconds"] / r["members"]
    return out


def archive_1000(tmp):
    """A 1000-member archive (one diagram, 3 special points, stored 1000 times) written
    through the sweep's own commits in batches of 50; then ``elastobif info`` (a new
    process) and ``xarray.open_dataset(..., group="summary")`` of it."""
    import io

    import h5py

    from elastobif.archive import _write
    from elastobif.sweep import Result, _Writer, make_job, special_rows
    d = eb.trace(eb.Plate(S0=10, theta_e=1.0), "T0", 6)
    bio = io.BytesIO()
    with h5py.File(bio, "w") as f:
        content = _write(d, f)
    blob = bio.getvalue()
    job = make_job(eb.Plate(S0=10), "T0", 6, {"theta_e": list(np.linspace(0.2, 1.4, 500)), "dtheta": [0.0, 0.1]}, {})
    path = Path(tmp) / "big.h5"
    w = _Writer(str(path), job, "benchmark", 1000, 0.5)
    costs = []
    for start in range(0, 1000, 50):
        for i in range(start, start + 50):
            w.add(Result(i, blob, content, "", 0.05, d.problems(), special_rows(d), len(d.branches)))
        t0 = time.perf_counter()
        w.commit()
        costs.append(time.perf_counter() - t0)
    size = path.stat().st_size
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "elastobif", "info", str(path)], capture_output=True, text=True)
    info_cold = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    t0 = time.perf_counter()
    sw = eb.load(path)
    load = time.perf_counter() - t0
    assert len(sw.members) == 1000
    import xarray as xr
    t0 = time.perf_counter()
    with xr.open_dataset(path, group="summary", engine="h5netcdf") as ds:
        ds.load()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    with xr.open_dataset(path, group="summary", engine="h5netcdf") as ds:
        ds.load()
        dims = dict(ds.sizes)
    xr_open = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", "import xarray as xr, sys; xr.open_dataset(sys.argv[1], "
                        "group='summary', engine='h5netcdf').load()", str(path)], capture_output=True, text=True)
    xr_cold = time.perf_counter() - t0
    return {"size_MB": size / 1e6, "commit_50_members_s": {"first": costs[0], "last": costs[-1],
                                                           "mean": float(np.mean(costs))},
            "info_new_process_s": info_cold, "load_in_process_s": load,
            "xarray_open_load_s": xr_open, "xarray_first_open_in_process_s": first,
            "xarray_new_process_with_import_s": xr_cold, "summary_sizes": dims}


def main():
    tmp = tempfile.mkdtemp()
    try:
        res = {"machine": machine_info(), "load_start": os.getloadavg(), "engines": engines(tmp),
               "pool_start_s": pool_start(),
               "archive_1000": archive_1000(tmp), "load_end": os.getloadavg()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    e = res["engines"]
    for k, r in e.items():
        if not isinstance(r, dict):
            continue
        print(f"{k:>6}: {r['members']} members in {r['wall']:.2f} s (runs {r['walls'][0]:.2f}, {r['walls'][1]:.2f} "
              f"at load {r['loads'][0]:.1f}, {r['loads'][1]:.1f}; x{r['speedup_vs_serial']:.2f} vs serial), "
              f"{r['seconds_per_member']:.3f} s per member ({r['cpu_seconds_per_member']:.3f} s CPU), "
              f"overhead {r['overhead_per_member_ms']:.1f} ms/member"
              + (f", identical to serial: {r['identical_to_serial']}" if "identical_to_serial" in r else ""))
    print(f"Dask round trip of a no-op task: {e['dask_noop_task_ms']:.1f} ms per task and worker; writing a "
          f"member's HDF5 image: {e['member_image_ms']:.1f} ms")
    a = res["archive_1000"]
    print(f"1000-member archive ({a['size_MB']:.0f} MB): info {a['info_new_process_s']:.2f} s (new process), "
          f"load {a['load_in_process_s']:.3f} s, xarray open+load {a['xarray_open_load_s']:.3f} s "
          f"({a['xarray_new_process_with_import_s']:.2f} s in a new process with the import), "
          f"commit of 50 members {a['commit_50_members_s']['mean']:.2f} s mean")
    print(f"a 2-process pool starts (forkserver, elastobif preloaded) in {res['pool_start_s']:.2f} s")
    print(f"load average: {res['load_start'][0]:.2f} at the start, {res['load_end'][0]:.2f} at the end")
    out = results_dir() / "sweep.json"
    out.write_text(json.dumps(res, indent=1, default=str))
    print(f"-> {out}")


if __name__ == "__main__":
    main()
