"""BLAS threads: elastobif's dense problems are small, and run on one thread.

The matrices elastobif factors and diagonalises have mostly a few hundred rows
(the plate at N = 114 has 115 unknowns; N is at most 1000). At that size OpenBLAS's threads cost
more than they bring: on a 2-core machine the eigenvalue solve at N = 114 ran
4 to 15 times slower with the default two threads than with one (issue 11),
and worse when another process holds a core. Every entry point therefore runs
inside :func:`blas_threads`, which sets the BLAS libraries loaded in the process
(numpy's and scipy's OpenBLAS, through ``threadpoolctl``) to one thread, and
puts the user's setting back on the way out, exception or not.

The limit is entered once per call of an entry point (``trace``,
``continuation``, a scene, an onset or fold curve), not around each LU. Even
so, ``threadpoolctl.threadpool_limits`` inspects every loaded library each
time it is entered: 0.7 to 2.6 ms on the 2-core test machine
(benchmarks/threads.py), 3 to 10% of the default 25 ms trace. The
``ThreadpoolController`` that does the inspecting is therefore kept, and built
again only when a module has been imported since (a new BLAS comes with a new
extension module); entering its limit costs 10 to 90 us.

Opt out, or choose another count, with the environment variable
``ELASTOBIF_BLAS_THREADS``: ``0`` (or ``off``) leaves the BLAS threads as they
are; a positive integer ``k`` limits them to ``k``. Unset, the limit is one.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
import threading

log = logging.getLogger(__name__)

#: the environment variable that sets the limit (``0``/``off``: leave the threads alone)
ENV = "ELASTOBIF_BLAS_THREADS"

# nesting: an entry point called from another (a scene's traces, an onset
# curve's search trace) keeps the outer limit and does not enter again, except for
# the BLAS libraries loaded since (elastobif imports SciPy lazily: a scene entered
# the limit before scipy.linalg was imported, and every trace in it ran SciPy's
# OpenBLAS on 2 threads). The state belongs to the process that set it: a process
# forked inside a limit (a sweep's pool worker, from a scene or the command line)
# enters its own (there the phase map's members ran 5 times slower, two workers on
# two cores each starting two threads)
_local = threading.local()
_controller = None          # (len(sys.modules) when built, ThreadpoolController)
_controller_lock = threading.Lock()


def _depth():
    if getattr(_local, "pid", None) != os.getpid():
        _local.pid, _local.depth, _local.limiters = os.getpid(), 0, []
    return _local.depth


def _cover_new_libraries():
    """Inside a limit: extend it to the BLAS libraries loaded since it was entered
    (restored with it, at the outermost exit)."""
    if _local.limit is not None and _local.modules != len(sys.modules):
        _local.modules = len(sys.modules)
        _local.limiters.append(_blas_controller().limit(limits=int(_local.limit), user_api="blas"))


def _blas_controller():
    """The kept ``ThreadpoolController``, rebuilt if modules were imported since."""
    global _controller
    with _controller_lock:
        n = len(sys.modules)
        if _controller is None or _controller[0] != n:
            from threadpoolctl import ThreadpoolController
            _controller = (len(sys.modules), ThreadpoolController())
        return _controller[1]


def blas_limit():
    """The BLAS thread limit in force for elastobif's entry points.

    Returns
    -------
    int or None
        ``None`` when ``ELASTOBIF_BLAS_THREADS`` is ``0`` or ``off`` (threads
        left as they are), else the limit (default 1).

    Raises
    ------
    ValueError
        If ``ELASTOBIF_BLAS_THREADS`` is neither an integer >= 0 nor ``off``.
    """
    raw = os.environ.get(ENV, "").strip().lower()
    if raw == "":
        return 1
    if raw in ("off", "none", "default"):
        return None
    try:
        k = int(raw)
    except ValueError:
        k = -1
    if k < 0:
        raise ValueError(f"{ENV} must be a non-negative integer or 'off', got {os.environ[ENV]!r}")
    return k or None


@contextlib.contextmanager
def blas_threads(limit="env"):
    """Run the enclosed block with at most ``limit`` BLAS threads, then restore them.

    Parameters
    ----------
    limit : int, None or "env"
        ``"env"`` (default): :func:`blas_limit`. ``None``: leave the threads alone.

    Notes
    -----
    Nested uses enter ``threadpoolctl.threadpool_limits`` once, at the outermost
    level, and again only where a module was imported since (a BLAS library loaded
    after the outer entry is limited at the next nested one, and restored with the
    outer). In a process forked inside a limit, the first use enters its own.
    """
    if limit == "env":
        limit = blas_limit()
    if _depth() > 0:
        _local.depth += 1
        try:
            _cover_new_libraries()
            yield
        finally:
            _local.depth -= 1
        return
    _local.depth, _local.limit, _local.limiters = 1, limit, []
    try:
        if limit is not None:
            _local.modules = len(sys.modules)
            _local.limiters.append(_blas_controller().limit(limits=int(limit), user_api="blas"))
        yield
    finally:
        for lim in reversed(_local.limiters):
            lim.restore_original_limits()
        _local.depth, _local.limiters = 0, []


def single_threaded(func):
    """Decorate an entry point so that it runs inside :func:`blas_threads`."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with blas_threads():
            return func(*args, **kwargs)
    return wrapper
