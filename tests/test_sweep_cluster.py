"""Sweeps on a real Dask cluster (a scheduler and two workers on loopback), and a
sweep driver SIGKILLed at random moments: every archive loads, nothing reported
done is lost, the rerun finishes, and the result equals a clean run."""

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import elastobif as eb

from test_sweep import GRID, same_diagram


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=15)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (one thread each) on 127.0.0.1."""
    distributed = pytest.importorskip("distributed")
    dask_cmd = Path(sys.executable).with_name("dask")
    if not dask_cmd.exists():
        pytest.skip("no dask command beside this Python")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = tmp_path_factory.mktemp("dask")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(eb.__file__).parents[1])]
                                                       + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
                                                          if p]))
    procs = []
    try:
        procs.append(subprocess.Popen([str(dask_cmd), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], env=env, cwd=log, start_new_session=True,
                                      stdout=open(log / "scheduler.log", "w"), stderr=subprocess.STDOUT))
        for k in range(2):
            procs.append(subprocess.Popen([str(dask_cmd), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard", "--name", f"w{k}", "--local-directory", str(log)],
                                          env=env, cwd=log, start_new_session=True,
                                          stdout=open(log / f"worker{k}.log", "w"), stderr=subprocess.STDOUT))
        client = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                client = distributed.Client(address, timeout=5, set_as_default=False)
                break
            except OSError:
                time.sleep(0.5)
        assert client is not None, "the scheduler did not come up"
        client.wait_for_workers(2, timeout=120)
        yield client
        client.close()
    finally:
        _stop(procs)


def test_dask_cluster_stores_the_same_values_as_a_serial_run(cluster, tmp_path):
    serial = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, workers=1, archive=tmp_path / "serial.h5")
    sw = eb.sweep(eb.Plate(S0=10), "T0", 6, grid=GRID, client=cluster, archive=tmp_path / "dask.h5")
    assert sw.stats["engine"] == "dask" and sw.stats["workers"] == 2 and sw.complete
    ran_on = cluster.run(os.getpid)
    assert len(ran_on) == 2 and os.getpid() not in ran_on.values()
    a, b = eb.load(tmp_path / "serial.h5"), eb.load(tmp_path / "dask.h5")
    assert len(a.members) == len(b.members) == 8
    for ma, mb, ms in zip(a.members, b.members, serial.members):
        assert ma.coords == mb.coords == ms.coords
        same_diagram(ma.diagram, mb.diagram)


def test_cli_through_the_scheduler(cluster, tmp_path):
    address = cluster.scheduler.address
    r = subprocess.run([sys.executable, "-m", "elastobif", "sweep", "--param", "T0", "--stop", "6", "--S0", "10",
                        "--grid", "theta_e=0.2:1.4:4", "--grid", "dtheta=0,0.1", "--scheduler", address,
                        "-o", "d.h5"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 3), r.stderr
    assert "8 members computed on 2 Dask workers" in r.stdout


#: the kill test's sweep: 96 members of 0.05 to 0.3 s each, on two local processes
KILL_ARGS = ["sweep", "--param", "T0", "--stop", "6", "--S0", "10", "--grid", "theta_e=0.2:1.4:48",
             "--grid", "dtheta=0,0.1", "--workers", "2"]
DONE = re.compile(r"(\d+)/(\d+) done")


def _members_on_disk(path):
    return len(eb.load(path).members) if path.exists() else 0


def test_sigkill_at_random_moments(tmp_path):
    """Seven SIGKILLs at seeded random moments: one during the start (before anything
    is committed), six a random fraction of a second after the archive holds a
    random number of members (ascending targets: the kills do not depend on how fast
    the machine is). After each: the archive loads, every member in it is whole, and
    it holds at least as many members as the progress bar had reported done."""
    rng = np.random.default_rng(20261215)
    out = tmp_path / "k.h5"
    targets = [None] + sorted(int(t) for t in rng.choice(np.arange(4, 72), size=6, replace=False))
    figures = []
    for target in targets:
        proc = subprocess.Popen([sys.executable, "-m", "elastobif", *KILL_ARGS, "-o", str(out)], cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        deadline = time.monotonic() + 300
        if target is None:
            delay = float(rng.uniform(0.0, 0.5))
        else:
            while proc.poll() is None and time.monotonic() < deadline and _members_on_disk(out) < target:
                time.sleep(0.05)
            delay = float(rng.uniform(0.0, 0.3))
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            # the driver, its forkserver and the workers: the whole process group
            os.killpg(proc.pid, signal.SIGKILL)
        err = proc.communicate(timeout=60)[1]
        assert proc.returncode == -signal.SIGKILL, f"the run ended before its kill (target {target})"
        reported = max((int(m.group(1)) for m in DONE.finditer(err)), default=0)
        if out.exists():
            sw = eb.load(out)
            assert len(sw.members) >= reported, (target, len(sw.members), reported)
            assert sw.complete == (len(sw.members) == 96)
            for m in sw.members:
                assert m.diagram is not None and m.diagram.complete
        else:
            assert reported == 0
        figures.append((target, round(delay, 2), reported, _members_on_disk(out)))
    print("kills (target, delay s, reported done, in the archive):", figures)
    assert any(r > 0 for _, _, r, _ in figures), "no kill came after a member was reported done"
    # the rerun computes the rest, and only the rest
    before = _members_on_disk(out)
    r = subprocess.run([sys.executable, "-m", "elastobif", *KILL_ARGS, "-o", str(out)], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 3), r.stderr
    assert f"{96 - before} members computed ({before} already in the archive)" in r.stdout
    sw = eb.load(out)
    assert sw.complete and len(sw.members) == 96
    assert not [p for p in os.listdir(tmp_path) if ".part" in p], "a temporary file was left beside the archive"
    clean = eb.sweep(eb.Plate(S0=10), "T0", 6, grid={"theta_e": list(np.linspace(0.2, 1.4, 48)),
                                                      "dtheta": [0.0, 0.1]}, workers=1)
    for a, b in zip(sw.members, clean.members):
        assert a.coords == b.coords
        same_diagram(a.diagram, b.diagram)
