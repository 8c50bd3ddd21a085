"""Sweeps (issue 13): 64-member sweeps run serially, on a local pool of 2 processes
and on a local Dask cluster of 2 workers, in one run; the stored values compared bit
for bit; the overhead per member; a 1000-member archive's ``elastobif info`` and
xarray open of its summary.

Two sweeps of 64 members:

* ``issue``: the issue's check command on a finer grid, ``elastobif sweep --param T0
  --stop 6 --S0 10 --grid theta_e=0.2:1.4:32 --grid dtheta=0,0.1`` (default tol 1e-10);
* ``phasemap``: the phase map's kind (branches/phasemap.toml): at r = 250, a trace in
  theta_e from 0.1 to 3 at 32 thicknesses H/Hc in [0.8, 2.6] and dtheta = 0, 0.1
  (tol 1e-6, cheap members: the overheads weigh most here).

Every run starts cold, as a user's command would: each serial and pool run is a new
Python process (elastobif imported before the clock starts; the pool's workers are forked
from it as a sweep forks them), and before each Dask run the
cluster's workers are restarted (``Client.restart``) and import elastobif. So no run
inherits another's caches (compiled discretisations, resolutions): members share
them within a process, and each worker of a pool or cluster fills its own. The order
is serial, pool, Dask, Dask, pool, serial, and each engine's figure the mean of its
two runs: the load of this shared machine drifts. The cluster runs only during the two
Dask runs (idle, it takes about a fifth of a core, which a pool would pay). The scheduler
and workers run in the benchmark's own session: Linux shares the CPU between sessions (autogroup), and
workers in sessions of their own would get a larger share than the serial run and the
pool. The overhead per member of an engine is ``(W * wall - sum of the members' own
trace times) / members``: the time a worker spent not tracing (start, writing the
member's HDF5 image, transfer, the driver's commits it waited for). Two parts of it are
measured on their own: the round trip of a no-op task through the cluster (per task and
worker) and the writing of a member's image. As a yardstick of what the machine allows,
the speedup of a trivially parallel CPU job (pure Python and small LAPACK solves, 2
processes against 1) is measured at the start and the end.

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
import elastobif.trace  # noqa: E402,F401  (the package imports lazily: all of it before the clock)

SWEEPS = {
    "issue": dict(start={"S0": 10.0}, param="T0", stop=6.0,
                  grid={"theta_e": list(np.linspace(0.2, 1.4, 32)), "dtheta": [0.0, 0.1]}, opts={}),
    "phasemap": dict(start={"r": 250, "theta_e": 0.1}, param="theta_e", stop=3.0,
                     grid={"H_over_Hc": list(np.linspace(0.8, 2.6, 32)), "dtheta": [0.0, 0.1]},
                     opts=dict(tol=1e-6, phi0_max=1.45)),
}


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


def _run_here(sweep_name, path, engine, address=None):
    """One timed sweep in this process (the child of :func:`_run`)."""
    spec = SWEEPS[sweep_name]
    kw = {"workers": 1} if engine == "serial" else {"workers": 2} if engine == "pool" else {}
    client = None
    if engine == "dask":
        from distributed import Client
        client = Client(address, timeout=30, set_as_default=False)
        client.restart()
        client.wait_for_workers(2, timeout=120)
        # the workers import elastobif before the clock starts, as the pool's forkserver does
        client.run(lambda: [__import__(m) for m in ("elastobif.sweep", "elastobif.trace")] and None)
        kw = {"client": client}
    t0 = time.perf_counter()
    sw = eb.sweep(spec["start"], spec["param"], spec["stop"], grid=spec["grid"], archive=path, **kw,
                  **spec["opts"])
    wall = time.perf_counter() - t0
    if client is not None:
        client.close()
    own = sum(m.seconds for m in sw.members)
    return {"wall": wall, "members": len(sw.members), "sum_member_seconds": own,
            "cpu_seconds_per_member": sw.stats["cpu_seconds_per_member"],
            "workers": sw.stats["workers"], "engine": sw.stats["engine"],
            "commits": sw.stats["commits"], "commit_seconds": sw.stats["commit_seconds"],
            "failed": len(sw.failed), "problems": len(sw.problems())}


def _run(sweep_name, label, tmp, engine, address=None):
    """One timed sweep in a new process: ``(archive path, figures)``."""
    path = Path(tmp) / f"{sweep_name}-{label}.h5"
    load = os.getloadavg()[0]
    r = subprocess.run([sys.executable, __file__, "--one", sweep_name, str(path), engine] +
                       ([address] if address else []), capture_output=True, text=True,
                       env=dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1"))
    if r.returncode != 0:
        raise RuntimeError(f"{engine} run failed: {r.stderr[-2000:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["load_before"] = load
    return path, out


def _spin(_):
    """A trivially parallel CPU job: pure Python and small LAPACK solves (one BLAS thread)."""
    from threadpoolctl import threadpool_limits
    t = time.perf_counter()
    with threadpool_limits(1, user_api="blas"):
        return _spin_body(t)


def _spin_body(t):
    s = 0
    for i in range(1_500_000):
        s += i * i
    a = np.random.default_rng(0).random((100, 100)) + 100 * np.eye(100)
    for _ in range(300):
        np.linalg.solve(a, a)
    return time.perf_counter() - t


def ideal_speedup(reps=3):
    """Wall of 4 tasks in 1 process over their wall in a pool of 2 (median of ``reps``)."""
    import multiprocessing
    out = []
    with multiprocessing.get_context("forkserver").Pool(2) as pool:
        pool.map(_spin, [0, 0])
        for _ in range(reps):
            t0 = time.perf_counter()
            [_spin(0) for _ in range(4)]
            serial = time.perf_counter() - t0
            t0 = time.perf_counter()
            pool.map(_spin, range(4), chunksize=1)
            out.append(serial / (time.perf_counter() - t0))
    return float(np.median(out))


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


def pool_start(kind):
    """Seconds to start a 2-process pool and run one task on each, in a new process that
    has imported elastobif: ``fork`` (what a sweep uses where it can) or a
    ``forkserver`` with elastobif preloaded (the fallback)."""
    code = ("import time, multiprocessing, elastobif.sweep, elastobif.trace\n"
            "from concurrent.futures import ProcessPoolExecutor\n"
            "if __name__ == '__main__':\n"
            "    t0 = time.perf_counter()\n"
            f"    ctx = multiprocessing.get_context({kind!r})\n"
            "    if ctx.get_start_method() == 'forkserver':\n"
            "        ctx.set_forkserver_preload(['elastobif.sweep', 'elastobif.trace'])\n"
            "    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:\n"
            "        list(ex.map(abs, [1, 2]))\n"
            "    print(time.perf_counter() - t0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(r.stdout.strip().splitlines()[-1])


def engines(tmp, sweep_name, res):
    """The three engines in the order serial, pool, Dask, Dask, pool, serial (the load of
    a shared machine drifts: each engine's figure is the mean of its two runs). The Dask
    cluster runs only for the Dask runs: idle, with a client seen, its scheduler and two
    workers take about a fifth of a core (heartbeats; measured 1.9 s of CPU in 10 s),
    which a pool on both cores would pay and a serial run, on one, would not. The no-op
    round trip is measured on the first cluster (``res["dask_noop_task_ms"]``)."""
    runs = {"serial": [], "pool": [], "dask": []}
    paths = {}
    cluster = None
    try:
        for k, name in enumerate(["serial", "pool", "dask", "dask", "pool", "serial"]):
            if name == "dask" and cluster is None:
                cluster = _cluster(2)
                if "dask_noop_task_ms" not in res:
                    res["dask_noop_task_ms"] = 1e3 * noop_round_trip(cluster[0])
            elif name != "dask" and cluster is not None:
                _stop(cluster[1])
                shutil.rmtree(cluster[2], ignore_errors=True)
                cluster = None
            paths[name], r = _run(sweep_name, f"{name}{k}", tmp, name, cluster[0] if name == "dask" else None)
            runs[name].append(r)
    finally:
        if cluster is not None:
            _stop(cluster[1])
            shutil.rmtree(cluster[2], ignore_errors=True)
    ref = _values(paths["serial"])
    out = {"member_image_ms": 1e3 * _image_seconds(paths["serial"])}
    for name, rs in runs.items():
        r = {key: float(np.mean([x[key] for x in rs])) for key in ("wall", "sum_member_seconds",
                                                                   "cpu_seconds_per_member", "load_before")}
        r.update(members=rs[0]["members"], workers=rs[0]["workers"], engine=name, walls=[x["wall"] for x in rs],
                 loads=[x["load_before"] for x in rs], commits=rs[0]["commits"],
                 commit_seconds=rs[0]["commit_seconds"], failed=rs[0]["failed"], problems=rs[0]["problems"])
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


def noop_round_trip(address):
    """Seconds per task and worker of a no-op task through the cluster."""
    from distributed import Client, as_completed
    client = Client(address, timeout=30, set_as_default=False)
    try:
        client.wait_for_workers(2, timeout=120)
        t0 = time.perf_counter()
        futs = [client.submit(abs, -i, pure=False) for i in range(256)]
        with client.as_current():
            for _ in as_completed(futs, with_results=True):
                pass
        return 2 * (time.perf_counter() - t0) / 256
    finally:
        client.close()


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
        res = {"machine": machine_info(), "load_start": os.getloadavg(), "ideal_speedup_start": ideal_speedup()}
        res["sweeps"] = {name: engines(tmp, name, res) for name in SWEEPS}
        res.update(ideal_speedup_end=ideal_speedup(), pool_start_s={k: pool_start(k) for k in ("fork", "forkserver")},
                   archive_1000=archive_1000(tmp),
                   load_end=os.getloadavg())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"a trivially parallel job runs x{res['ideal_speedup_start']:.2f} faster on 2 processes at the start, "
          f"x{res['ideal_speedup_end']:.2f} at the end (what this machine allows)")
    for name, e in res["sweeps"].items():
        print(f"sweep {name!r}:")
        for k, r in e.items():
            if not isinstance(r, dict):
                continue
            print(f"  {k:>6}: {r['members']} members in {r['wall']:.2f} s (runs {r['walls'][0]:.2f}, "
                  f"{r['walls'][1]:.2f} at load {r['loads'][0]:.1f}, {r['loads'][1]:.1f}; "
                  f"x{r['speedup_vs_serial']:.2f} vs serial), {r['seconds_per_member']:.3f} s per member "
                  f"({r['cpu_seconds_per_member']:.3f} s CPU), overhead {r['overhead_per_member_ms']:.1f} ms/member"
                  + (f", identical to serial: {r['identical_to_serial']}" if "identical_to_serial" in r else "")
                  + (f", {r['failed']} failed" if r["failed"] else "")
                  + (f", {r['problems']} problems" if r["problems"] else ""))
        print(f"  writing a member's HDF5 image: {e['member_image_ms']:.1f} ms")
    print(f"Dask round trip of a no-op task: {res['dask_noop_task_ms']:.1f} ms per task and worker")
    a = res["archive_1000"]
    print(f"1000-member archive ({a['size_MB']:.0f} MB): info {a['info_new_process_s']:.2f} s (new process), "
          f"load {a['load_in_process_s']:.3f} s, xarray open+load {a['xarray_open_load_s']:.3f} s "
          f"({a['xarray_new_process_with_import_s']:.2f} s in a new process with the import), "
          f"commit of 50 members {a['commit_50_members_s']['mean']:.2f} s mean")
    print(f"a 2-process pool starts in {res['pool_start_s']['fork']:.3f} s forked (what a sweep uses), "
          f"{res['pool_start_s']['forkserver']:.2f} s from a forkserver with elastobif preloaded")
    print(f"load average: {res['load_start'][0]:.2f} at the start, {res['load_end'][0]:.2f} at the end")
    out = results_dir() / "sweep.json"
    out.write_text(json.dumps(res, indent=1, default=str))
    print(f"-> {out}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--one":
        print(json.dumps(_run_here(*sys.argv[2:])))
    else:
        main()
