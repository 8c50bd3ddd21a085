"""The BLAS thread limit of the entry points (elastobif/core/threads.py): in force
inside a trace, a continuation and a scene's traces, and the caller's setting back
afterwards, exception or not. No timings here: benchmarks/threads.py measures them."""

import math

import casadi as ca
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import elastobif as eb
from elastobif.core.threads import ENV, blas_limit, blas_threads


def blas_threads_now():
    """The thread counts of the BLAS libraries loaded in this process."""
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


@pytest.fixture
def two_threads(monkeypatch):
    """The caller's setting: 2 BLAS threads (not 1, so that a limit of 1 shows)."""
    monkeypatch.delenv(ENV, raising=False)
    with threadpool_limits(2, user_api="blas"):
        if blas_threads_now() != [2]:
            pytest.skip(f"BLAS cannot be set to 2 threads here: {blas_threads_now()}")
        yield


def short_trace(progress):
    return eb.trace(eb.Plate(S0=10, theta_e=math.pi / 4), "T0", 6, switch=False, eigen=True, progress=progress)


def test_one_thread_inside_a_trace_and_the_callers_setting_after(two_threads):
    seen = []
    short_trace(lambda info: seen.append(blas_threads_now()))
    assert seen and all(s == [1] for s in seen)
    assert blas_threads_now() == [2]


def test_the_callers_setting_is_restored_after_an_exception(two_threads):
    seen = []

    def stop(info):
        seen.append(blas_threads_now())
        raise KeyboardInterrupt   # what Ctrl-C in a long trace raises

    with pytest.raises(KeyboardInterrupt):
        short_trace(stop)
    assert seen == [[1]]
    assert blas_threads_now() == [2]
    # and the nesting count is back at zero: the next trace limits again
    seen.clear()
    short_trace(lambda info: seen.append(blas_threads_now()))
    assert seen and all(s == [1] for s in seen)


def test_one_thread_inside_a_user_continuation(two_threads):
    prob = eb.BVP(lambda s, y, p: [y[1], -p["lam"] * ca.exp(y[0])], lambda ya, yb, p: [ya[0], yb[0]],
                  (0.0, 1.0), {"lam": 0.0}, mass=[[0, 0], [1, 0]])
    seen = []
    eb.continuation(prob, "lam", 4.0, monitor_max=2.0, progress=lambda info: seen.append(blas_threads_now()))
    assert seen and all(s == [1] for s in seen)
    assert blas_threads_now() == [2]


@pytest.mark.parametrize("value", ["0", "off"])
def test_the_environment_variable_opts_out(two_threads, monkeypatch, value):
    monkeypatch.setenv(ENV, value)
    seen = []
    short_trace(lambda info: seen.append(blas_threads_now()))
    assert seen and all(s == [2] for s in seen)
    assert blas_threads_now() == [2]


def test_the_environment_variable_sets_another_limit(monkeypatch):
    monkeypatch.setenv(ENV, "3")
    with threadpool_limits(1, user_api="blas"):
        seen = []
        short_trace(lambda info: seen.append(blas_threads_now()))
        assert seen and all(s == [3] for s in seen)
        assert blas_threads_now() == [1]


@pytest.mark.parametrize("value", ["-1", "two", "1.5"])
def test_a_bad_environment_variable_is_refused(monkeypatch, value):
    monkeypatch.setenv(ENV, value)
    with pytest.raises(ValueError, match=ENV):
        blas_limit()
    with pytest.raises(ValueError, match=ENV):
        short_trace(None)


def test_nested_entries_keep_the_outer_limit_and_restore_once(two_threads):
    with blas_threads(1):
        assert blas_threads_now() == [1]
        with blas_threads(3):          # an inner entry point does not enter again
            assert blas_threads_now() == [1]
        assert blas_threads_now() == [1]
    assert blas_threads_now() == [2]
    with blas_threads(None):           # left alone: an inner entry point leaves them too
        with blas_threads():
            assert blas_threads_now() == [2]
    assert blas_threads_now() == [2]


class _Seen(Exception):
    pass


def test_onset_and_fold_curves_and_scenes_enter_the_limit(two_threads, monkeypatch, tmp_path):
    """The entry points that call ``trace`` from inside (onset and fold curves) or
    run several (scenes) hold the limit themselves: a stand-in for what they call
    records the threads and stops them."""
    import shutil
    import sys
    from pathlib import Path

    import elastobif.scenes as scenes
    trace_mod = sys.modules["elastobif.trace"]     # eb.trace is the function
    from elastobif.onset import fold_curve, trace_onset
    seen = []

    def stand_in(*args, **kwargs):
        seen.append(blas_threads_now())
        raise _Seen

    monkeypatch.setattr(trace_mod, "trace", stand_in)
    monkeypatch.setattr(scenes, "_run_traces", stand_in)
    plate = eb.Plate(S0=10, theta_e=math.pi / 4)
    scene = tmp_path / "bifurcationbuckling.toml"
    shutil.copy(Path(__file__).resolve().parents[1] / "branches" / "bifurcationbuckling.toml", scene)
    for call in (lambda: trace_onset(plate, "T0", "S0", 12.0, search_stop=6.0),
                 lambda: fold_curve(eb.Plate(S0=10, theta_e=math.pi / 4, dtheta=0.01), "T0", "S0", 12.0,
                                    search_stop=6.0),
                 lambda: scenes.run_scene(scene)):
        with pytest.raises(_Seen):
            call()
        assert seen[-1] == [1]
        assert blas_threads_now() == [2]
    assert len(seen) == 3



def _fresh_python(code):
    """Run ``code`` in a new interpreter with OpenBLAS's default at 2 threads (so that
    a limit of 1 shows, whatever the cores), elastobif's limit unset; its stdout."""
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != ENV}
    env["OPENBLAS_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()


_NOW = """
from threadpoolctl import threadpool_info
def now():
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
"""


def test_a_library_loaded_inside_the_limit_is_limited_at_the_next_entry():
    """elastobif imports SciPy lazily: a scene enters the limit before scipy.linalg (and
    its OpenBLAS) is loaded. The traces inside it must not run that library on the
    default threads; and it is restored with the outer limit."""
    lines = _fresh_python(_NOW + """
import numpy
from elastobif.core.threads import blas_threads
with blas_threads():
    import scipy.linalg
    print("loaded", now())
    with blas_threads():
        print("nested", now())
    print("after nested", now())
print("outside", now())
""")
    assert lines[0] in ("loaded [1, 2]", "loaded [2]"), lines    # the new library at its default
    assert lines[1:] == ["nested [1]", "after nested [1]", "outside [2]"], lines


def test_a_sweeps_pool_workers_run_at_the_limit_when_the_sweep_is_inside_it():
    """A scene runs its sweep inside the limit, and the pool's workers are forked from
    there. A member's trace must run at one thread: a stand-in for it (an entry
    point, as trace is) reports what it sees as the member's error."""
    lines = _fresh_python(_NOW + """
import importlib
import elastobif as eb
from elastobif.core.threads import blas_threads, single_threaded
with blas_threads():
    trace_mod = importlib.import_module("elastobif.trace")
    def stand_in(*args, **kwargs):
        raise ValueError(f"threads {now()}")
    trace_mod.trace = single_threaded(stand_in)
    sw = eb.sweep(eb.Plate(S0=10, theta_e=0.5), "T0", 6.0, grid={"theta_e": [0.4, 0.6, 0.8, 1.0]}, workers=2)
    for m in sw.members:
        print(m.error)
""")
    assert len(lines) == 4 and all(e.endswith("threads [1]") for e in lines), lines
