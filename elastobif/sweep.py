"""Parameter sweeps: one continuation job repeated over a grid of the other parameters.

A *member* of a sweep is exactly one :func:`elastobif.trace` call (or, with
``onset=...``, one :func:`elastobif.onset.trace_onset` curve), at one point of the
grid (``{"theta_e": 0.2, "dtheta": 0.1}``). The same function, :func:`run_member`,
computes a member whichever way the sweep runs: serially in this process, in a
local pool of processes (``concurrent.futures``; forked from this process where it
runs no other thread, else from a ``forkserver`` with elastobif preloaded; one BLAS
thread per worker, as every entry point), or on a Dask cluster (``dask.distributed.Client.submit``). The
stored values are therefore the same bit for bit.

Archive layout (``format = "elastobif-sweep"``, schema 1)::

    user block (512 bytes)  starts with SWEEP_MAGIC (elastobif.archive)
    /                       attrs: format, schema_version, package_version, command, created,
                                   job (JSON: what identifies the sweep), grid_names, n_members,
                                   complete (every member present)
    /grid/<name>            (n_name,) the values of each grid coordinate, in grid order
    /traces/<NNNN>/         one member, written whole or not at all: attrs index, status
                            ("done" or "failed"), error (one line), seconds, coord_<name>;
                            a done member holds its diagram in the diagram schema
                            (elastobif.archive: branches/, curves/, special/ and the root
                            attributes) and ``content``, the digest of that diagram
    /summary/               netCDF4 (dimension scales): one dimension per grid coordinate
                            (member variables status, error, problems, n_branches, n_special,
                            seconds: the archive's index of its members) and
                            ``point`` (special points over the grid: point_<name>, member,
                            kind, label, branch, value, phi0, n_unstable_before,
                            n_unstable_after, dn_unstable)

Only the driver writes the archive. Finished members are committed in batches,
at most every ``commit_interval`` seconds (default 0.5, stretched so that
committing takes at most a tenth of the time): the archive is copied to a
temporary file beside it, the new members and the summary are written with
h5py, the file is flushed and fsynced and ``os.replace``\\ d over the archive.
A reader, or a run killed at any moment, only ever sees a whole archive; a rerun
of the same sweep reads it and computes the members that are missing.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import io
import itertools
import json
import logging
import math
import multiprocessing
import os
import shutil
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

import h5py
import numpy as np

from .archive import (SWEEP_MAGIC, USERBLOCK, ArchiveError, _content_digest, _read_diagram, _s, _write, open_hdf5,
                      check_writable)
from .plate.model import ALL_PARAMS, COORDS, Plate, coords_of

log = logging.getLogger(__name__)

FORMAT = "elastobif-sweep"
SCHEMA_VERSION = 1
#: the group of the members' diagrams. Its name sorts after ``summary``: a netCDF
#: reader names each dimension scale by reference (``H5Iget_name``), which walks the
#: file's groups in name order; behind 1000 members (60 000 objects) that walk took
#: 0.4 s per variable, in front of them 0.2 ms
MEMBERS = "traces"

#: options of :func:`elastobif.trace` a sweep passes on to every member
TRACE_OPTIONS = ("at", "switch", "depth", "tol", "basis", "N", "L", "far", "eigen", "ds", "ds_min", "ds_max",
                 "max_steps", "phi0_max", "dphi0_max", "estimates")

#: defaults of the fixed parameters a sweep does not set (as :class:`Plate`'s)
_DEFAULTS = {"T0": 0.0, "S0": 0.0, "theta_e": math.pi / 4, "dtheta": 0.0}


@dataclasses.dataclass
class Member:
    """One point of a sweep's grid and what it gave.

    Attributes
    ----------
    index : int
        Position in the grid (C order over :attr:`Sweep.grid`).
    coords : dict
        The grid coordinates of the member, e.g. ``{"theta_e": 0.2, "dtheta": 0.1}``.
    error : str
        ``""``, or the one-line reason the member failed (then ``diagram`` is None).
    seconds : float
        Time its trace took where it ran.
    """

    index: int
    coords: dict
    error: str = ""
    seconds: float = float("nan")
    _diagram: object = None
    _path: str = ""
    #: the member's diagram as an HDF5 image (what a worker returns), until it is read
    _blob: bytes = None
    #: what its diagram's :meth:`Diagram.problems` says (branches that ended early, flagged points)
    problems: list = dataclasses.field(default_factory=list)
    #: from the archive's summary: branches and special points of its diagram (-1: not known)
    meta_branches: int = -1
    meta_special: int = -1

    @property
    def status(self):
        return "failed" if self.error else "done"

    @property
    def diagram(self):
        """The member's :class:`Diagram` (read from the archive when first asked), or None if it failed."""
        if self.error:
            return None
        if self._diagram is None and self._blob is not None:
            self._diagram = _diagram_of(self._blob, f"member {self.index}")
        elif self._diagram is None and self._path:
            self._diagram = read_member(self._path, self.index)
        return self._diagram


@dataclasses.dataclass
class Sweep:
    """A parameter sweep: its job, its grid and its members.

    Attributes
    ----------
    job : dict
        What the sweep computes (``kind``, ``param``, ``stop``, ``coords``, ``base``, ``options``).
    grid : dict
        Grid coordinate -> tuple of values, in grid order.
    members : list of Member
        The members present, ordered by index (all of them when :attr:`complete`).
    complete : bool
    path : str
        The archive ("" without one).
    stats : dict
        Of the run that produced it (``eb.sweep``): ``wall``, ``computed``, ``skipped``,
        ``workers``, ``engine``, ``members_per_second``, ``seconds_per_member``.
    """

    job: dict
    grid: dict
    members: list
    complete: bool = True
    path: str = ""
    meta: dict = dataclasses.field(default_factory=dict)
    stats: dict = dataclasses.field(default_factory=dict)

    @property
    def param(self):
        return self.job["param"]

    @property
    def n_members(self):
        return int(np.prod([len(v) for v in self.grid.values()]))

    @property
    def failed(self):
        return [m for m in self.members if m.error]

    def member(self, **coords):
        """The member at the given grid coordinates (exact values)."""
        for m in self.members:
            if all(m.coords.get(k) == float(v) for k, v in coords.items()):
                return m
        raise KeyError(f"no member at {coords}")

    def problems(self):
        """One line per thing a user must know: members missing, members that failed."""
        out = []
        missing = self.n_members - len(self.members)
        if missing:
            out.append(f"the sweep did not finish: {missing} of {self.n_members} members missing")
        for m in self.members:
            if m.error:
                out.append(f"member {m.index} ({_fmt(m.coords)}) failed: {m.error}")
            out.extend(f"member {m.index} ({_fmt(m.coords)}): {p}" for p in m.problems)
        return out

    def table(self):
        """Text of ``elastobif info`` for a sweep: the job, the grid, the members'
        state and the special points per kind (from the summary group alone)."""
        state = "complete" if self.complete else "INCOMPLETE"
        j = self.job
        lines = [f"sweep: {len(self.members)} of {self.n_members} members ({state}), "
                 f"{len(self.failed)} failed; " + (
                     f"each a trace in {j['param']} to {j['stop']:g}" if j["kind"] == "trace" else
                     f"each the onset in {j['param']} along {j['onset']['along']} to {j['stop']}")]
        fixed = ", ".join(f"{k} = {v:g}" for k, v in j["base"].items() if k not in self.grid and k != j["param"])
        if fixed:
            lines.append(f"fixed: {fixed}")
        for k, v in self.grid.items():
            v = np.asarray(v)
            lines.append(f"grid {k}: {len(v)} values, {v.min():.6g} .. {v.max():.6g}")
        pts = self.meta.get("points")
        if pts is not None:
            kinds, counts = np.unique(np.asarray(pts["kind"], dtype=str), return_counts=True)
            lines.append("special points: " + (", ".join(f"{c} {k}" for k, c in zip(kinds, counts)) or "none"))
        sec = np.array([m.seconds for m in self.members if math.isfinite(m.seconds)])
        if len(sec):
            lines.append(f"time per member: {sec.mean():.3g} s mean, {sec.max():.3g} s max, {sec.sum():.1f} s in all")
        return "\n".join(lines)


def _fmt(coords):
    return ", ".join(f"{k}={v:.6g}" for k, v in coords.items())


# -- the job and its grid ------------------------------------------------------

def _axis(name, values):
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"grid {name}: expected numbers, got {values!r}") from None
    if arr.size == 0:
        raise ValueError(f"grid {name} is empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"grid {name}: values must be finite, got {list(arr)}")
    if len(np.unique(arr)) != arr.size:
        raise ValueError(f"grid {name}: a value is given twice ({list(arr)})")
    return tuple(float(v) for v in arr)


#: keys of an onset member's ``onset`` table (:func:`elastobif.onset.trace_onset`)
ONSET_OPTIONS = ("along", "search_stop", "search_param", "mode", "param_range", "tol", "basis", "N", "L",
                 "ds_max", "max_steps")


def make_job(start, param, stop, grid, options, onset=None, unfold=False):
    """The job of a sweep, checked: every grid point makes a valid plate and a valid
    trace window. Raises ValueError with one line naming the problem."""
    if not isinstance(unfold, bool):
        raise ValueError(f"unfold must be True or False, got {unfold!r}")
    if unfold and (onset is not None or param == "dtheta"):
        raise ValueError("unfold traces the disconnected branches of a trace in a parameter other than dtheta"
                         + (", not of an onset curve" if onset is not None else ""))
    if param not in ALL_PARAMS:
        raise ValueError(f"param must be one of {', '.join(ALL_PARAMS)}, got {param!r}")
    if not isinstance(grid, dict) or not grid:
        raise ValueError("the grid is empty: give at least one coordinate, e.g. grid={'theta_e': [0.2, 0.4]}")
    axes = {}
    for name, values in grid.items():
        if name not in ALL_PARAMS:
            raise ValueError(f"unknown grid coordinate {name!r} (known: {', '.join(ALL_PARAMS)})")
        if name == param:
            raise ValueError(f"grid coordinate {name!r} is the continued parameter")
        axes[name] = _axis(name, values)
    unknown = [k for k in options if k not in TRACE_OPTIONS]
    if unknown:
        raise ValueError(f"unknown trace option {unknown[0]!r} (known: {', '.join(TRACE_OPTIONS)})")
    if isinstance(start, Plate):
        base = dict(start.as_dict())
    elif isinstance(start, dict):
        base = {k: float(v) for k, v in start.items()}
        bad = [k for k in base if k not in ALL_PARAMS]
        if bad:
            raise ValueError(f"unknown parameter {bad[0]!r} (known: {', '.join(ALL_PARAMS)})")
    elif start is None:
        base = {}
    else:
        raise ValueError(f"start must be a Plate or a dict of parameters, got {type(start).__name__}")
    names = set(axes) | {param} | set(base)
    thick = any(coords_of(n) == "thickness" for n in names)
    coords = "thickness" if thick else "plate"
    if thick:
        mixed = sorted(n for n in names if n in ("T0", "S0"))
        if mixed and isinstance(start, Plate):
            # a Plate holds T0 and S0: in thickness coordinates it stands for its H/Hc and r
            base = {k: v for k, v in base.items() if k not in ("T0", "S0")}
            if start.T0 > 0:
                base.update(H_over_Hc=start.H_over_Hc, r=start.r)
        elif mixed:
            raise ValueError(f"{', '.join(mixed)} cannot be mixed with H_over_Hc, r in one sweep: "
                             "give the plate either by T0, S0 or by H_over_Hc, r")
    need = COORDS[coords]
    base = {k: base.get(k, _DEFAULTS.get(k)) for k in need}
    missing = [k for k in need if base[k] is None and k not in axes]
    if missing:
        raise ValueError(f"the sweep needs {' and '.join(missing)} (a value or a grid)")
    if onset is not None:
        if options:
            raise ValueError(f"an onset sweep takes its options in onset=..., not {', '.join(options)}")
        unknown = [k for k in onset if k not in ONSET_OPTIONS]
        if unknown:
            raise ValueError(f"unknown onset option {unknown[0]!r} (known: {', '.join(ONSET_OPTIONS)})")
        missing = [k for k in ("along", "search_stop") if k not in onset]
        if missing:
            raise ValueError(f"an onset sweep needs {' and '.join(missing)} in onset=...")
        from .onset import _curve_coords
        _curve_coords(param, onset["along"], onset.get("search_param") or param)
        if onset["along"] in axes:
            raise ValueError(f"grid coordinate {onset['along']!r} is the onset curve's along")
        onset = {k: (list(v) if isinstance(v, (tuple, list)) else v) for k, v in onset.items()}
        stop = list(stop) if isinstance(stop, (tuple, list)) else stop
    job = {"kind": "onset" if onset is not None else "trace", "param": param,
           "stop": [float(v) for v in stop] if isinstance(stop, list) else float(stop), "coords": coords,
           "base": {k: (None if v is None else float(v)) for k, v in base.items()},
           "options": {k: (list(v) if k == "at" else v) for k, v in options.items()},
           "grid": [[k, list(v)] for k, v in axes.items()]}
    if onset is not None:
        job["onset"] = onset
    if unfold:
        job["unfold"] = True
    for point in grid_points(job):
        _member_plate(job, point)
    return job


def grid_points(job):
    """The grid coordinates of every member, in index order (C order over the grid)."""
    names = [k for k, _ in job["grid"]]
    return [dict(zip(names, vals)) for vals in itertools.product(*(v for _, v in job["grid"]))]


def _member_plate(job, point):
    """The plate of the member at ``point``; ValueError naming the grid point."""
    q = dict(job["base"])
    q.update(point)
    try:
        plate = Plate.from_coords(q, job["coords"])
    except ValueError as exc:
        raise ValueError(f"grid point {_fmt(point)} is outside the parameters' range: {exc}") from None
    if job["kind"] == "onset":
        if plate.dtheta != 0:
            raise ValueError(f"grid point {_fmt(point)}: an onset curve is a branch point of the straight plate, "
                             "which needs dtheta = 0")
        along = job["onset"]["along"]
        for v in (job["stop"] if isinstance(job["stop"], list) else [job["stop"]]):
            try:
                plate.with_param(along, v)
            except ValueError as exc:
                raise ValueError(f"grid point {_fmt(point)}: stop = {v:g} is outside the range of {along}: "
                                 f"{exc}") from None
        return plate
    param, stop = job["param"], job["stop"]
    if getattr(plate, param) == stop:
        raise ValueError(f"grid point {_fmt(point)}: stop ({stop:g}) equals the start value of {param}")
    try:
        plate.with_param(param, stop)
    except ValueError as exc:
        raise ValueError(f"grid point {_fmt(point)}: stop = {stop:g} is outside the range of {param}: {exc}") \
            from None
    return plate


def job_key(job):
    """What identifies a sweep in its archive (a rerun must match it to resume)."""
    return json.dumps(job, sort_keys=True)


# -- one member ----------------------------------------------------------------

def run_member(job, index):
    """Compute member ``index`` of ``job``; a :class:`Result`.

    The one function every engine runs (serial, process pool, Dask). The diagram
    comes back as an HDF5 image in the archive's schema, with its content digest:
    the driver copies it into the archive object by object (``H5Ocopy``, a couple
    of milliseconds) instead of writing it dataset by dataset (about five times
    longer, and the driver is the one process all members pass through). A
    failure of the member's trace is its one-line reason, never an exception."""
    from .trace import trace
    point = grid_points(job)[index]
    extra = []
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        plate = _member_plate(job, point)
        if job["kind"] == "onset":
            from .diagram import Diagram
            from .onset import trace_onset
            o = dict(job["onset"])
            along = o.pop("along")
            if "param_range" in o:
                o["param_range"] = tuple(o["param_range"])
            curve = trace_onset(plate, job["param"], along, job["stop"], **o)
            diag = Diagram(curves=[curve], meta={"command": "onset member"})
        else:
            opts = dict(job["options"])
            if "at" in opts:
                opts["at"] = tuple(opts["at"])
            diag = trace(plate, job["param"], job["stop"], **opts)
            if job.get("unfold") and plate.dtheta != 0:
                from .unfold import trace_disconnected
                more = trace_disconnected(plate, job["param"], job["stop"], known=diag, **opts)
                diag.extend(more, group="unfold")
                extra = [f"unfold: {n}" for n in more.meta["notes"]]
    except Exception as exc:  # a member that fails is recorded, the sweep goes on
        text = " ".join(str(exc).split()) or type(exc).__name__
        return Result(index, None, "", f"{type(exc).__name__}: {text}", time.perf_counter() - t0, [], [], -1,
                      time.process_time() - c0)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    bio = io.BytesIO()
    with h5py.File(bio, "w") as f:
        content = _write(diag, f)
    return Result(index, bio.getvalue(), content, "", seconds, diag.problems() + extra, special_rows(diag),
                  len(diag.branches), cpu)


def run_members(job, indices):
    """:func:`run_member` for each of ``indices``: one Dask task for a few members."""
    return [run_member(job, i) for i in indices]


#: a Dask task carries a few members where there are many per worker: a task's round
#: trip (scheduling, serialisation: 4 to 15 ms measured on a local cluster) is paid
#: once for the chunk. The chunks shrink as the sweep goes on ("guided" scheduling):
#: each is a 1/(CHUNK_TASKS * workers) share of the members left, at most CHUNK_MAX,
#: so the last ones hold one member and no worker idles at the end waiting for a
#: long chunk of the other's (with 64 members on 2 workers, chunks of 5 cost up to a
#: chunk's time of one worker: 3 ms per member)
CHUNK_MAX, CHUNK_TASKS = 8, 3


def _chunks(todo, workers):
    """``todo`` in consecutive chunks, largest first: each ``ceil(left / (CHUNK_TASKS *
    workers))`` members, between 1 and ``CHUNK_MAX``; so the last ``workers``
    chunks hold one member each, and there are at least ``CHUNK_TASKS * workers``
    chunks where there are as many members."""
    todo = list(todo)
    out, i = [], 0
    share = CHUNK_TASKS * max(workers, 1)
    while i < len(todo):
        k = max(1, min(CHUNK_MAX, -(-(len(todo) - i) // share)))
        out.append(todo[i:i + k])
        i += k
    return out


@dataclasses.dataclass
class Result:
    """What a member's computation returns to the driver."""

    index: int
    blob: bytes
    content: str
    error: str
    seconds: float
    problems: list
    rows: list
    n_branches: int
    #: CPU time of the trace in its process (``seconds`` is its wall time)
    cpu: float = float("nan")


def _diagram_of(blob, where):
    with h5py.File(io.BytesIO(blob), "r") as f:
        return _read_diagram(f, where)


def _quiet_worker():
    """A pool worker's logging: nowhere (a member's warnings are in its diagram's notes and
    problems, which the driver reports; Python's last-resort handler would print them bare)."""
    lg = logging.getLogger("elastobif")
    lg.addHandler(logging.NullHandler())
    lg.propagate = False


# -- the archive -----------------------------------------------------------------

def _header(f, job, command, n, complete):
    from . import __version__
    f.attrs["format"] = FORMAT
    f.attrs["schema_version"] = SCHEMA_VERSION
    f.attrs["package_version"] = __version__
    f.attrs["command"] = command
    if "created" not in f.attrs:
        f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
    f.attrs["job"] = job_key(job)
    f.attrs["grid_names"] = np.array([k for k, _ in job["grid"]], dtype=h5py.string_dtype())
    f.attrs["n_members"] = n
    f.attrs["complete"] = bool(complete)
    if "grid" not in f:
        g = f.create_group("grid")
        for k, v in job["grid"]:
            g.create_dataset(k, data=np.asarray(v, dtype=float))


def _write_member(f, job, res):
    name = f"{MEMBERS}/{res.index:04d}"
    if res.blob is not None:
        with h5py.File(io.BytesIO(res.blob), "r") as src:
            src.copy(src["/"], f[MEMBERS], name=f"{res.index:04d}")
        g = f[name]
        g.attrs["content"] = res.content
    else:
        g = f.create_group(name)
    g.attrs["index"] = res.index
    for k, v in grid_points(job)[res.index].items():
        g.attrs["coord_" + k] = v
    g.attrs["error"] = res.error
    g.attrs["seconds"] = float(res.seconds)
    g.attrs["problems"] = np.array(res.problems, dtype=h5py.string_dtype())
    # last: a member whose status is set was written whole
    g.attrs["status"] = "failed" if res.error else "done"


def special_rows(diag):
    """The special points of a member's diagram (all kinds but ``AT``), as rows
    ``(kind, label, branch, value, phi0, n_unstable_before, n_unstable_after)``:
    ``n_unstable`` at the points before and after it on its branch."""
    rows = []
    for s in diag.special:
        if s.kind == "AT":
            continue
        nu = diag.branches[s.branch].n_unstable
        i = s.index
        before = int(nu[i - 1]) if i > 0 else int(nu[i])
        after = int(nu[i + 1]) if i + 1 < len(nu) else int(nu[i])
        rows.append((s.kind, s.label, int(s.branch), float(s.value), float(s.phi0), before, after))
    return rows


def _write_summary(f, job, members, rows):
    """The ``summary`` group, written anew: netCDF4 dimension scales, so that
    ``xarray.open_dataset(path, group="summary", engine="h5netcdf")`` reads it.
    ``members``: index -> (status, n_branches, n_special, seconds, error, problems)."""
    if "summary" in f:
        del f["summary"]
    s = f.create_group("summary")
    s.attrs["title"] = "elastobif sweep: special points over the grid"
    s.attrs["param"] = job["param"]
    names = [k for k, _ in job["grid"]]
    shape = tuple(len(v) for _, v in job["grid"])
    scales = {}
    for k, v in job["grid"]:
        d = s.create_dataset(k, data=np.asarray(v, dtype=float))
        d.make_scale(k)
        scales[k] = d
    n = len(rows)
    pt = s.create_dataset("point", data=np.arange(n, dtype=np.int64))
    pt.make_scale("point")
    scales["point"] = pt
    status = np.full(shape, "missing", dtype=object)
    error = np.full(shape, "", dtype=object)
    problems = np.full(shape, "", dtype=object)
    n_branches = np.full(shape, -1, dtype=np.int64)
    n_special = np.full(shape, -1, dtype=np.int64)
    seconds = np.full(shape, np.nan)
    for index, (st, nb, ns, sec, err, probs) in members.items():
        at = np.unravel_index(index, shape)
        status[at], n_branches[at], n_special[at], seconds[at] = st, nb, ns, sec
        error[at], problems[at] = err, "\n".join(probs)

    def var(name, data, dims, **attrs):
        d = s.create_dataset(name, data=data)
        for i, dim in enumerate(dims):
            d.dims[i].attach_scale(scales[dim])
        for k, v in attrs.items():
            d.attrs[k] = v
    text = h5py.string_dtype()
    var("status", status.astype(text), names, long_name="done, failed or missing")
    var("error", error.astype(text), names, long_name="why the member failed")
    var("problems", problems.astype(text), names, long_name="its diagram's problems, one a line")
    var("n_branches", n_branches, names, long_name="branches of the member's diagram (-1: missing or failed)")
    var("n_special", n_special, names, long_name="special points (not AT) of the member's diagram")
    var("seconds", seconds, names, units="s", long_name="time of the member's trace")
    cols = list(zip(*rows)) if rows else [[] for _ in range(8 + len(names))]
    for j, k in enumerate(names):
        var("point_" + k, np.asarray(cols[1 + j], dtype=float), ["point"], long_name=f"{k} of the member")
    c = 1 + len(names)
    var("member", np.asarray(cols[0], dtype=np.int64), ["point"], long_name="member index")
    var("kind", np.array(cols[c], dtype=object).astype(text), ["point"],
        long_name="BP (branch point), LP (fold) or another special kind")
    var("label", np.array(cols[c + 1], dtype=object).astype(text), ["point"])
    var("branch", np.asarray(cols[c + 2], dtype=np.int64), ["point"])
    var("value", np.asarray(cols[c + 3], dtype=float), ["point"], long_name=f"{job['param']} at the point")
    var("phi0", np.asarray(cols[c + 4], dtype=float), ["point"], long_name="Phi(0) at the point")
    before = np.asarray(cols[c + 5], dtype=np.int64)
    after = np.asarray(cols[c + 6], dtype=np.int64)
    var("n_unstable_before", before, ["point"])
    var("n_unstable_after", after, ["point"])
    var("dn_unstable", after - before, ["point"], long_name="change of n_unstable across the point")


class _Writer:
    """The driver's archive: commits finished members in batches, atomically."""

    def __init__(self, path, job, command, n, interval):
        self.path, self.job, self.command, self.n = path, job, command, n
        self.interval = interval
        self.pending = []
        self.members = {}       # index -> (status, n_branches, n_special, seconds, error, problems)
        self.rows = []
        self.last = time.perf_counter()
        self.commit_seconds = 0.0
        self.commits = 0

    def adopt(self, sweep):
        """Members already in the archive (a resumed sweep)."""
        self.members.update(sweep.meta["index"])
        self.rows = list(sweep.meta["rows"])

    def add(self, res):
        self.pending.append(res)

    def due(self):
        # committing costs a copy of the archive: keep it to about a tenth of the time
        wait_for = max(self.interval, 10.0 * self.last_cost)
        return bool(self.pending) and time.perf_counter() - self.last >= wait_for

    last_cost = 0.0

    def commit(self, final=False):
        # a final commit with nothing pending rewrites nothing that a commit of this
        # run has not written already (the tail commits the last member as it ends)
        if not self.pending and (not final or self.commits):
            return
        t0 = time.perf_counter()
        tmp = f"{self.path}.part{os.getpid()}"
        try:
            if os.path.exists(self.path):
                shutil.copyfile(self.path, tmp)
                f = h5py.File(tmp, "a")
            else:
                f = h5py.File(tmp, "w", userblock_size=USERBLOCK)
            with f:
                if MEMBERS not in f:
                    f.create_group(MEMBERS)
                for res in self.pending:
                    if f"{res.index:04d}" in f[MEMBERS]:
                        continue
                    _write_member(f, self.job, res)
                    self.members[res.index] = ("failed" if res.error else "done", res.n_branches, len(res.rows),
                                               res.seconds, res.error, list(res.problems))
                    point = grid_points(self.job)[res.index]
                    self.rows.extend((res.index, *point.values(), *r) for r in res.rows)
                self.rows.sort(key=lambda r: r[0])
                _write_summary(f, self.job, self.members, self.rows)
                _header(f, self.job, self.command, self.n, len(self.members) == self.n)
                f.flush()
            with open(tmp, "r+b") as fh:
                fh.write(SWEEP_MAGIC)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
            _fsync_dir(self.path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        self.pending = []
        self.last = time.perf_counter()
        self.last_cost = self.last - t0
        self.commit_seconds += self.last_cost
        self.commits += 1


def _fsync_dir(path):
    try:
        fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def load_sweep(path):
    """Read a sweep archive: the job, the grid, every member's coordinates and state
    (from the summary group; their diagrams are read when asked for,
    :attr:`Member.diagram`). Raises :class:`ArchiveError` with a one-line reason
    if it cannot be read."""
    path = os.fspath(path)
    f = open_hdf5(path)
    try:
        with f:
            if _s(f.attrs.get("format", "")) != FORMAT:
                raise ArchiveError(f"{path!r} is not an elastobif sweep archive")
            ver = int(f.attrs.get("schema_version", -1))
            if ver != SCHEMA_VERSION:
                raise ArchiveError(f"{path!r} has sweep schema version {ver}; this elastobif reads {SCHEMA_VERSION}")
            job = json.loads(_s(f.attrs["job"]))
            grid = {k: tuple(float(x) for x in v) for k, v in job["grid"]}
            names = list(grid)
            points = grid_points(job)
            s = f["summary"]
            col = {k: s[k][()] for k in ("status", "error", "problems", "n_branches", "n_special", "seconds")}
            flat = {k: v.reshape(-1) for k, v in col.items()}
            members, index = [], {}
            for i in np.flatnonzero(flat["status"] != b"missing"):
                i = int(i)
                st, err = _s(flat["status"][i]), _s(flat["error"][i])
                probs = [p for p in _s(flat["problems"][i]).split("\n") if p]
                sec = float(flat["seconds"][i])
                m = Member(i, points[i], err, sec, _path=path, problems=probs,
                           meta_branches=int(flat["n_branches"][i]), meta_special=int(flat["n_special"][i]))
                members.append(m)
                index[i] = (st, m.meta_branches, m.meta_special, sec, err, probs)
            pts = {k: s[k][()] for k in s if s[k].ndim == 1 and k not in grid}
            pts = {k: ([_s(x) for x in v] if v.dtype.kind in "OS" else v) for k, v in pts.items()}
            cols = [pts["member"]] + [pts["point_" + k] for k in names] + [
                pts[k] for k in ("kind", "label", "branch", "value", "phi0", "n_unstable_before", "n_unstable_after")]
            rows = [(int(r[0]), *(float(v) for v in r[1:1 + len(names)]), r[1 + len(names)], r[2 + len(names)],
                     int(r[3 + len(names)]), float(r[4 + len(names)]), float(r[5 + len(names)]),
                     int(r[6 + len(names)]), int(r[7 + len(names)])) for r in zip(*cols)]
            meta = {k: _s(f.attrs[k]) for k in ("package_version", "command", "created") if k in f.attrs}
            meta.update(points=pts, index=index, rows=rows)
            return Sweep(job, grid, members, complete=bool(f.attrs.get("complete", False)), path=path, meta=meta)
    except ArchiveError:
        raise
    except (KeyError, OSError, ValueError, TypeError) as exc:
        raise ArchiveError(f"sweep archive {path!r} is damaged ({type(exc).__name__}: {exc})") from None


def read_member(path, index):
    """The :class:`Diagram` of member ``index`` of the sweep archive ``path``, its digest checked."""
    with h5py.File(path, "r") as f:
        g = f[MEMBERS][f"{index:04d}"]
        diag = _read_diagram(g, f"{path}:member {index}")
        if _content_digest(g) != _s(g.attrs["content"]):
            raise ArchiveError(f"archive {path!r}: member {index} is damaged or was edited (checksum mismatch)")
        return diag


# -- the driver -----------------------------------------------------------------

def _pool_context():
    """The processes of a local pool: forked from this one where that is safe (Linux,
    no other thread in this process: the workers start in milliseconds, elastobif
    imported and its caches warm), else from a ``forkserver`` with elastobif preloaded
    (its start imports elastobif once more, about half a second)."""
    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["elastobif.sweep", "elastobif.trace"])
    return ctx


def _import_member_code(job):
    """Import what :func:`run_member` of ``job`` runs (elastobif imports it lazily)."""
    import importlib
    for mod in ("trace", "onset" if job["kind"] == "onset" else None, "unfold" if job.get("unfold") else None):
        if mod:
            importlib.import_module(f".{mod}", __package__)


def _engine(workers, client, todo):
    if client is not None:
        return "dask", None
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer or None, got {workers!r}")
    workers = int(min(workers, max(len(todo), 1)))
    return ("serial", 1) if workers == 1 else ("pool", workers)


def sweep(start, param, stop, *, grid, workers=None, client=None, archive=None, progress=None, command="",
          commit_interval=0.5, onset=None, unfold=False, **options):
    """Trace ``param`` to ``stop`` at every point of ``grid``: one :func:`elastobif.trace` per member.

    Parameters
    ----------
    start : Plate or dict or None
        The fixed parameters (a grid coordinate overrides its value); a dict may give
        ``T0, S0, theta_e, dtheta`` or ``H_over_Hc, r, theta_e, dtheta``. Unset ones
        default as in :class:`Plate` (``H_over_Hc`` and ``r`` must be given).
    param : str
        The continued parameter.
    stop : float
    grid : dict
        Coordinate -> sequence of values (``theta_e, dtheta, T0, S0`` or ``H_over_Hc, r``,
        not ``param``); the members are every combination, in C order.
    workers : int, optional
        Local processes (default: every core; ``1``: serially in this process).
    client : dask.distributed.Client, optional
        Run the members on this Dask cluster instead (``workers`` must then be None).
    archive : path, optional
        One HDF5 archive of the whole sweep, kept whole on disk while it runs; if it
        holds this sweep already (a run that was killed), only the missing members
        are computed. An archive of another sweep, or no sweep archive, is refused.
    progress : callable(dict), optional
        Called as members finish (and are committed): ``done``, ``failed``,
        ``running``, ``total``, ``elapsed``, ``eta`` (seconds, None before the first).
    commit_interval : float
        Least time between two commits of finished members to the archive.
    onset : dict, optional
        Make every member an onset curve instead of a trace: the straight plate's
        branch point in ``param`` continued along ``onset["along"]`` to ``stop`` (a
        value or a pair), found by a search up to ``onset["search_stop"]``
        (:func:`elastobif.onset.trace_onset`, whose keywords the dict may hold). The
        member's diagram holds the curve in ``curves``.
    unfold : bool
        At members with ``dtheta != 0``, also trace the branches that the primary
        branch does not reach (:func:`elastobif.unfold.trace_disconnected`: from the
        bent branches of the symmetric plate, continued in ``dtheta``); they join the
        member's diagram in the group ``unfold``.
    **options
        Passed to every trace (``tol``, ``at``, ``switch``, ``N``, ...; see :func:`elastobif.trace`).

    Returns
    -------
    Sweep
        With ``stats``: ``wall``, ``computed``, ``skipped``, ``engine``, ``workers``,
        ``members_per_second``, ``seconds_per_member`` (mean wall time of a member's
        trace where it ran), ``cpu_seconds_per_member`` (its CPU time), ``commits``,
        ``commit_seconds``.
    """
    job = make_job(start, param, stop, grid, options, onset, unfold)
    if client is not None and workers is not None:
        raise ValueError("give workers or client, not both (a Dask cluster has its own workers)")
    points = grid_points(job)
    n = len(points)
    done_before = {}
    old = None
    if archive is not None:
        archive = os.fspath(archive)
        check_writable(archive)
        if os.path.exists(archive):
            from .archive import is_sweep_archive
            if not is_sweep_archive(archive):
                raise ValueError(f"{archive!r} exists and is not a sweep archive: remove it or choose another")
            old = load_sweep(archive)
            if job_key(old.job) != job_key(job):
                raise ValueError(f"{archive!r} holds another sweep (its job differs): remove it or choose another")
            done_before = {m.index: m for m in old.members}
    if archive is not None:
        # the temporary file of a commit that a killed run left behind
        import glob
        for stale in glob.glob(glob.escape(archive) + ".part*"):
            try:
                os.remove(stale)
            except OSError:
                pass
    todo = [i for i in range(n) if i not in done_before]
    engine, nw = _engine(workers, client, todo)
    if todo and engine != "dask":
        # the members' code (CasADi, SciPy: 0.7 s of import) is loaded here, before a
        # pool forks, so that its workers inherit it instead of each importing it
        _import_member_code(job)
    writer = None
    if archive is not None:
        writer = _Writer(archive, job, command, n, commit_interval)
        if old is not None:
            writer.adopt(old)
    results = {}
    t0 = time.perf_counter()
    state = {"done": len(done_before), "failed": sum(1 for m in done_before.values() if m.error),
             "computed": 0, "seconds": 0.0, "cpu": 0.0}

    def report(running):
        if progress is None:
            return
        el = time.perf_counter() - t0
        left = n - state["done"]
        eta = el / state["computed"] * left if state["computed"] else None
        progress({"done": state["done"], "failed": state["failed"], "running": min(running, n - state["done"]),
                  "total": n,
                  "elapsed": el, "eta": eta})

    def commit(final=False):
        if writer is not None:
            writer.commit(final)
        for res in pending_report:
            state["done"] += 1
            state["failed"] += bool(res.error)
        pending_report.clear()

    pending_report = []

    def finished(res, running, tail=False):
        results[res.index] = Member(res.index, points[res.index], res.error, res.seconds,
                                    _blob=res.blob if archive is None else None,
                                    _path=archive or "", problems=list(res.problems),
                                    meta_branches=res.n_branches, meta_special=len(res.rows))
        state["computed"] += 1
        state["seconds"] += res.seconds
        state["cpu"] += res.cpu
        if res.error:
            log.warning("member %d (%s) failed: %s", res.index, _fmt(points[res.index]), res.error)
        if writer is not None:
            writer.add(res)
        pending_report.append(res)
        # in the tail (no member waits for a worker) a commit costs no worker time:
        # what is pending is written while the last members run, not after them
        if writer is None or writer.due() or tail:
            commit()
            report(running)

    log.info("sweep: %d members (%d to compute) on %s%s", n, len(todo), engine,
             f" ({nw} workers)" if nw else "")
    report(0)
    try:
        if engine == "serial":
            for i in todo:
                finished(run_member(job, i), running=1)
        elif engine == "pool":
            ctx = _pool_context()
            with ProcessPoolExecutor(max_workers=nw, mp_context=ctx, initializer=_quiet_worker) as ex:
                futs = {ex.submit(run_member, job, i) for i in todo}
                try:
                    while futs:
                        ready, futs = wait(futs, timeout=commit_interval, return_when=FIRST_COMPLETED)
                        ready = list(ready)
                        for k, fu in enumerate(ready):
                            finished(fu.result(), running=min(nw, len(futs)),
                                     tail=len(futs) < nw and k == len(ready) - 1)
                        if not ready and writer is not None and writer.due():
                            commit()
                            report(min(nw, len(futs)))
                except BrokenProcessPool as exc:
                    raise RuntimeError("the worker processes died (out of memory, killed, or a script without "
                                       "the `if __name__ == \"__main__\":` guard, which every worker runs "
                                       f"again on start: see the README); workers=1 runs serially: {exc}") from None
                except BaseException:
                    for fu in futs:
                        fu.cancel()
                    raise
        else:
            from distributed import as_completed
            nw = len(client.scheduler_info().get("workers", {})) or None
            chunks = _chunks(todo, nw or 1)
            futs = [client.submit(run_members, job, c, pure=False, key=f"elastobif-members-{c[0]}-{os.getpid()}-"
                                  f"{time.time_ns()}") for c in chunks]
            try:
                with client.as_current():
                    # results come with their completion (no round trip per member)
                    left = len(futs)
                    for _, batch in as_completed(futs, with_results=True):
                        left -= 1
                        for k, res in enumerate(batch):
                            finished(res, running=min(nw or 1, n - state["done"] - len(pending_report)),
                                     tail=left < (nw or 1) and k == len(batch) - 1)
            except BaseException:
                client.cancel(futs)
                raise
    finally:
        # what finished is kept, also when the run is interrupted
        if pending_report or writer is not None:
            commit(final=True)
        report(0)
    wall = time.perf_counter() - t0
    members = sorted(list(done_before.values()) + list(results.values()), key=lambda m: m.index)
    out = Sweep(job, {k: tuple(v) for k, v in job["grid"]}, members, complete=len(members) == n,
                path=archive or "", meta={"command": command})
    comp = state["computed"]
    out.stats = {"wall": wall, "computed": comp, "skipped": len(done_before), "engine": engine, "workers": nw,
                 "members_per_second": comp / wall if wall > 0 and comp else float("nan"),
                 "seconds_per_member": state["seconds"] / comp if comp else float("nan"),
                 "cpu_seconds_per_member": state["cpu"] / comp if comp else float("nan"),
                 "commits": writer.commits if writer else 0,
                 "commit_seconds": writer.commit_seconds if writer else 0.0}
    log.info("sweep: %d members in %.2f s (%s)", comp, wall, engine)
    return out
