"""The machine a benchmark ran on, recorded with its results."""

from __future__ import annotations

import datetime as dt
import os
import platform
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: the tracked copy of the results, quoted by the README; written only by
#: ``make bench-publish``, never by a benchmark run
PUBLISHED = ROOT / "benchmarks" / "results"


def results_dir():
    """Where a benchmark writes its results: ``build/bench/`` (untracked), or
    ``$ELASTOBIF_BENCH_DIR``. A run must not rewrite tracked files; publishing
    a run into benchmarks/results/ is a separate, deliberate step
    (``make bench-publish``)."""
    d = Path(os.environ.get("ELASTOBIF_BENCH_DIR") or ROOT / "build" / "bench")
    d.mkdir(parents=True, exist_ok=True)
    return d


def machine_info():
    import casadi
    import matplotlib
    import scipy

    import elastobif as eb
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "elastobif"],
                               cwd=ROOT, capture_output=True, text=True, timeout=10).stdout.split("\n")
        dirty = [line.strip() for line in dirty if line.strip()]
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    return {
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
        "matplotlib": matplotlib.__version__,
        "elastobif": eb.__version__,
        "git_commit": commit,
        "elastobif_files_modified_vs_commit": dirty,
        "loadavg_at_start": list(os.getloadavg()),
        "note": "timings are wall-clock on a shared machine: compare loadavg_at_start/at_end",
    }


def without_bounds(eb):
    """``eb.trace`` without the error bounds at each branch's end, whatever the default:
    what these benchmarks time is the continuation, like for like with AUTO-07p and the
    other tools, which bound no error. ``eb`` is the package (an
    older version of it, in ``versions.py``, may not have the option)."""
    import functools
    import inspect
    if "estimates" in inspect.signature(eb.trace).parameters:
        return functools.partial(eb.trace, estimates=False)
    return eb.trace
