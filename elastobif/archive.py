"""HDF5 archives of diagrams.

Layout (schema 1)::

    /                      attrs: format="elastobif-diagram", schema_version, package_version,
                                  command, created (ISO 8601, UTC), complete (bool)
    /branches/<NNN>/       attrs: param, basis, N, L, tol, end_reason, parent, coords, group,
                                  error_truncation, error_discretisation (estimates, max over the branch),
                                  the fixed parameters: T0, S0, theta_e, dtheta (coords "plate")
                                  or H_over_Hc, r, theta_e, dtheta (coords "thickness");
                                  a user problem's branch (coords ""): problem (its name),
                                  components (m,), domain (2,) = (a, b), free (names solved for),
                                  monitor (what phi0 holds, e.g. "u(0.5)") and every parameter
                                  as fixed_<name> (the continued one at the branch's first point)
        S                  (N+1,)      nodes on [0, L] (a user problem's: on [a, b])
        values             (n,)        continued parameter
        phi0               (n,)        Phi(0) (a user problem's: its monitor)
        profiles           (n, N+1)    Phi at the nodes (a user problem's: its whole state,
                                       shape (n, m (N+1) + len(free) + 1): every component
                                       at the nodes, the free parameters, the monitor)
        n_unstable         (n,)        eigenvalues with positive real part (-1: not computed)
        eigenvalues        (n, k)      leading eigenvalues, complex
        kinds              (n,)        "", "BP", "LP", "HB" or "AT"
        errors             (n,)        per-point error bound (compare with tol)
        error_phi0         (n,)        per point: bound on the error of Phi(0) at its parameter value
        error_param        (n,)        per point: bound on the error of the parameter at its Phi(0)
                                       (a branch point: of its located value); inf: undefined,
                                       nan: not computed (these three are absent from older archives)
        estimated          (n,)        per point: True where the bounds are its own refined solve's
        flags              (n,)        per point: "" or comma-separated "unresolved", "stability"
        notes              (m,)        what the continuation could not settle, in words
    /curves/<NNN>/         onset curves: attrs param, along, kind ("numeric" or "exact"), label,
                                  basis, N, L, tol, coords, end_reason, fixed_<name>;
                                  values (n,), along_values (n,), modes (n, N+1) (numeric), S
    /special/              kind, branch, index, value, phi0, label: one row per special point;
                                  omega (a Hopf point's frequency, 0 for the others; written
                                  only where the diagram has a Hopf point)

Writing is atomic: a file is written beside the target and renamed over it, so
a reader (or a run killed at any moment) only ever sees a whole archive. The
HDF5 user block (the first 512 bytes) holds two SHA-256 digests: of the bytes
after the user block (``sha256``), checked before HDF5 opens the file, and of
elastobif's own data in it, every attribute and dataset above as h5py reads
them (``content``); then the file's size and a seal of these lines. A file whose
bytes match is read. A file whose bytes do not match, whose data do, and which
bears the marks of an HDF5 edit (attributes or objects elastobif did not write,
or a new size) was *modified*, e.g. ``h5py.File(p, "a").attrs["note"] = "x"``:
it is read, with a warning and ``Diagram.meta["checksum"] = "modified"``. Any
other file is reported as damaged, never half-read; ``load(path, verify=False)``
reads it anyway. A run in progress is marked ``complete = False`` until it ends.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import logging
import os
import struct
import subprocess
import sys
import time

import h5py
import numpy as np
from h5py import h5a, h5d, h5p, h5s, h5t

from .diagram import Branch, Diagram, SpecialPoint
from .plate.model import COORDS

log = logging.getLogger(__name__)

FORMAT = "elastobif-diagram"
SCHEMA_VERSION = 1


class ArchiveError(ValueError):
    """An archive that cannot be read: missing, not HDF5, or not ours."""


def _version():
    from . import __version__
    return __version__


def _write(diag, f):
    """Write ``diag`` into the open file ``f``; return the content digest of what was written."""
    dig = _Digest()

    def attr(h, where, key, val):
        _new_attr(h, key, val)
        dig.add(where, key, val)

    def data(h, where, key, arr):
        _new_dataset(h, key, arr)
        dig.add(where, key, arr)

    attr(f, "", "format", FORMAT)
    attr(f, "", "schema_version", SCHEMA_VERSION)
    attr(f, "", "package_version", diag.meta.get("package_version", _version()))
    attr(f, "", "command", diag.meta.get("command", ""))
    attr(f, "", "created", diag.meta.get("created", _dt.datetime.now(_dt.timezone.utc).isoformat()))
    attr(f, "", "complete", bool(diag.complete))
    g = f.create_group("branches")
    for j, b in enumerate(diag.branches):
        h = g.create_group(f"{j:03d}")
        where = f"branches/{j:03d}"
        for key in ("param", "basis", "end_reason", "parent", "coords", "group"):
            attr(h, where, key, getattr(b, key))
        attr(h, where, "N", b.N)
        attr(h, where, "L", b.L)
        attr(h, where, "tol", b.tol)
        attr(h, where, "error_truncation", b.error_truncation)
        attr(h, where, "error_discretisation", b.error_discretisation)
        for key in (COORDS[b.coords] if not b.problem else ()):
            attr(h, where, key, b.fixed[key])
        if b.problem:
            _write_problem(b, h, where, attr)
        data(h, where, "S", np.asarray(b.S))
        if len(b.breaks):
            data(h, where, "breaks", np.asarray(b.breaks, dtype=float))
        for key, arr in b.freeze().items():
            data(h, where, key, arr)
        data(h, where, "kinds", np.array(b.kinds, dtype="S2"))
        data(h, where, "flags", np.array(b.flags, dtype=h5py.string_dtype()))
        data(h, where, "notes", np.array(list(b.notes), dtype=h5py.string_dtype()).reshape(len(b.notes)))
    c = f.create_group("curves")
    for j, cv in enumerate(diag.curves):
        h = c.create_group(f"{j:03d}")
        where = f"curves/{j:03d}"
        for key in ("param", "along", "basis", "end_reason", "coords", "kind", "label"):
            attr(h, where, key, getattr(cv, key))
        attr(h, where, "N", cv.N)
        attr(h, where, "L", cv.L)
        attr(h, where, "tol", cv.tol)
        for key, val in cv.fixed.items():
            attr(h, where, "fixed_" + key, val)
        data(h, where, "S", np.asarray(cv.S, dtype=float))
        data(h, where, "values", np.asarray(cv.values, dtype=float))
        data(h, where, "along_values", np.asarray(cv.along_values, dtype=float))
        n = len(cv.values)
        data(h, where, "modes", np.asarray(cv.modes, dtype=float).reshape(n, -1) if n and len(cv.modes)
             else np.zeros((0, 0)))
    s = f.create_group("special")
    sp = diag.special
    data(s, "special", "kind", np.array([p.kind for p in sp], dtype="S2"))
    data(s, "special", "branch", np.array([p.branch for p in sp], dtype=np.int64))
    data(s, "special", "index", np.array([p.index for p in sp], dtype=np.int64))
    data(s, "special", "value", np.array([p.value for p in sp], dtype=float))
    data(s, "special", "phi0", np.array([p.phi0 for p in sp], dtype=float))
    data(s, "special", "label", np.array([p.label for p in sp], dtype="S32"))
    if any(p.kind == "HB" for p in sp):
        # only then: an archive without Hopf points is byte for byte what it was
        data(s, "special", "omega", np.array([p.omega for p in sp], dtype=float))
    return dig.hexdigest()


#: h5py's variable-length UTF-8 string type, as it stores a ``str``
_STR = h5py.string_dtype()


def _h5_value(val):
    """``val`` as the array h5py stores for it (a ``str`` as variable-length UTF-8), or
    None for what :func:`_new_attr` leaves to h5py."""
    if isinstance(val, str):
        return np.array(val, dtype=_STR)
    a = np.asarray(val)
    if a.dtype.kind in "biufc" or (a.dtype.kind == "O" and h5py.check_string_dtype(a.dtype) is not None) \
            or a.dtype.kind == "S":
        return a
    return None


def _new_attr(h, key, val):
    """``h.attrs[key] = val`` on a new object, through h5py's low-level calls.

    The same HDF5 types, values and dataspace as h5py's ``attrs.create`` (logical
    type in the file, bit-for-bit type in memory), and the same bytes in the file
    (tests/test_archive.py), without its per-call checks: a sweep writes one image per
    member, and a three-branch member's took 16.0 ms that way against 9.7 ms this way.
    Anything unusual goes through h5py itself."""
    a = _h5_value(val)
    name = key.encode()
    if a is None or a.dtype.subdtype is not None or h5a.exists(h.id, name):
        h.attrs[key] = val
        return
    at = h5a.create(h.id, name, h5t.py_create(a.dtype, logical=True), h5s.create_simple(a.shape))
    try:
        at.write(a, mtype=h5t.py_create(a.dtype))
    finally:
        at.close()


def _new_dataset(h, key, arr):
    """``h.create_dataset(key, data=arr)`` through h5py's low-level calls (see
    :func:`_new_attr`): contiguous layout, no filters, no times, as h5py's defaults."""
    a = _h5_value(arr)
    if a is None or a.dtype.subdtype is not None:
        h.create_dataset(key, data=arr)
        return
    a = np.ascontiguousarray(a)
    dcpl = h5p.create(h5p.DATASET_CREATE)
    dcpl.set_obj_track_times(False)
    ds = h5d.create(h.id, key.encode(), h5t.py_create(a.dtype, logical=True), h5s.create_simple(a.shape),
                    dcpl=dcpl)
    try:
        if a.size:
            ds.write(h5s.ALL, h5s.ALL, a)
    finally:
        ds.close()


def _write_problem(b, h, where, attr):
    """The attributes of a user problem's branch: its name, components, domain, free
    parameters, monitor, and every parameter by name as ``fixed_<name>``."""
    attr(h, where, "problem", b.problem)
    attr(h, where, "components", np.array(list(b.components), dtype=h5py.string_dtype()))
    attr(h, where, "domain", np.asarray(b.domain, dtype=float).reshape(2))
    attr(h, where, "free", np.array(list(b.free), dtype=h5py.string_dtype()))
    attr(h, where, "monitor", b.monitor)
    for key, val in b.fixed.items():
        attr(h, where, "fixed_" + key, float(val))


USERBLOCK = 512
_MAGIC = b"elastobif archive\nsha256 "
_CONTENT = b"content "
_SIZE = b"size "
_SEAL = b"seal "

ROOT_ATTRS = ("format", "schema_version", "package_version", "command", "created", "complete")
BRANCH_ATTRS = ("param", "basis", "end_reason", "parent", "coords", "group", "N", "L", "tol",
                "error_truncation", "error_discretisation")
#: a user problem's branch also has these, and ``fixed_<name>`` (a plate's has neither)
PROBLEM_ATTRS = ("problem", "components", "domain", "free", "monitor")
BRANCH_DATA = ("S", "values", "phi0", "profiles", "n_unstable", "eigenvalues", "errors", "kinds", "flags",
               "notes", "error_phi0", "error_param", "estimated", "breaks")
CURVE_ATTRS = ("param", "along", "basis", "end_reason", "coords", "kind", "label", "N", "L", "tol")
CURVE_DATA = ("S", "values", "along_values", "modes")
SPECIAL_DATA = ("kind", "branch", "index", "value", "phi0", "label", "omega")


class _Digest:
    """SHA-256 over a set of named values (attributes and datasets), in any order.

    Each value is hashed as h5py stores it: numbers with their dtype and
    shape, strings as UTF-8 whether h5py hands them back as ``str`` or
    ``bytes``. The writer feeds what it writes; the reader feeds what it reads
    back; both see the same set."""

    def __init__(self):
        self.items = []

    def add(self, where, key, v):
        a = np.asarray(v)
        h = hashlib.sha256(f"{where}/{key}\0{a.shape}\0".encode())
        if a.dtype.kind in "OUS":
            for x in a.ravel():
                b = x.encode() if isinstance(x, str) else bytes(x)
                h.update(len(b).to_bytes(8, "little") + b)
        else:
            h.update(a.dtype.str.encode() + b"\0" + np.ascontiguousarray(a).tobytes())
        self.items.append(h.digest())

    def hexdigest(self):
        return hashlib.sha256(b"".join(sorted(self.items))).hexdigest()


def _content_digest(f, names=None):
    """The content digest of an open archive: the attributes and datasets of the
    layout above, by name, and nothing else (an attribute a user adds is not
    ours, and does not change it). ``names``, a set, receives what was covered:
    ``(object, attribute)`` and ``(group, dataset)`` pairs and group paths."""
    dig = _Digest()
    names = set() if names is None else names

    def add(where, key, v):
        dig.add(where, key, v)
        names.add((where, key))

    for k in ROOT_ATTRS:
        if k in f.attrs:
            add("", k, f.attrs[k])
    for group, attrs, data in (("branches", BRANCH_ATTRS, BRANCH_DATA), ("curves", CURVE_ATTRS, CURVE_DATA)):
        if group not in f:
            continue
        names.add(group)
        for name in sorted(f[group]):
            g = f[group][name]
            where = f"{group}/{name}"
            names.add(where)
            fixed = tuple(sorted(k for k in g.attrs if k.startswith("fixed_")))
            if group == "branches":
                # a plate archive's digest is what it always was: it has none of these
                extra = COORDS.get(_s(g.attrs.get("coords", "plate")), ()) + PROBLEM_ATTRS + fixed
            else:
                extra = fixed
            for k in attrs + tuple(extra):
                if k in g.attrs:
                    add(where, k, g.attrs[k])
            for k in data:
                if k in g:
                    add(where, k, g[k][()])
    if "special" in f:
        names.add("special")
        for k in SPECIAL_DATA:
            if k in f["special"]:
                add("special", k, f["special"][k][()])
    return dig.hexdigest()


def _foreign(f, names):
    """Attributes and objects of an open archive that elastobif did not write."""
    out = [k for k in f.attrs if ("", k) not in names]

    def visit(name, obj):
        out.extend(f"{name}.{k}" for k in obj.attrs if (name, k) not in names)
        parent, _, key = name.rpartition("/")
        if isinstance(obj, h5py.Dataset):
            if (parent, key) not in names:
                out.append(name)
        elif name not in names:
            out.append(name)
    f.visititems(visit)
    return out


def _seal(path, content):
    """Write into the user block: the SHA-256 of everything after it, the content
    digest, the file's size, and a seal of these lines (a damaged header is
    told from a modified file)."""
    size = os.path.getsize(path)
    with open(path, "r+b") as fh:
        fh.seek(USERBLOCK)
        digest = hashlib.sha256(fh.read()).hexdigest().encode()
        head = _MAGIC + digest + b"\n" + _CONTENT + content.encode() + b"\n" + _SIZE + str(size).encode() + b"\n"
        head += _SEAL + hashlib.sha256(head).hexdigest()[:16].encode() + b"\n"
        fh.seek(0)
        fh.write(head + b"\0" * (USERBLOCK - len(head)))


def _read_header(path):
    """``(bytes_match, content, size)`` from the user block; ``content`` and
    ``size`` are None for an archive sealed before they were recorded.
    ArchiveError when there is no elastobif header, or a damaged one."""
    with open(path, "rb") as fh:
        head = fh.read(USERBLOCK)
        if not head.startswith(_MAGIC):
            raise ArchiveError(f"{path!r} is not an elastobif archive (no elastobif header)")
        lines = head.rstrip(b"\0").split(b"\n")
        digest = lines[1][len(b"sha256 "):].decode("ascii", "replace") if len(lines) > 1 else ""
        match = hashlib.sha256(fh.read()).hexdigest() == digest
    if len(lines) < 3 or not lines[2].startswith(_CONTENT):
        return match, None, None
    body = b"\n".join(lines[:4]) + b"\n"
    if (len(lines) < 5 or not lines[3].startswith(_SIZE) or not lines[3][len(_SIZE):].isdigit()
            or lines[4] != _SEAL + hashlib.sha256(body).hexdigest()[:16].encode()):
        raise ArchiveError(f"archive {path!r} is damaged (its elastobif header is corrupt)")
    return match, lines[2][len(_CONTENT):].decode("ascii"), int(lines[3][len(_SIZE):])


def _check_superblock(path):
    """Raise ArchiveError unless the HDF5 superblock after the user block is
    whole and its end-of-file address is the file's size (a truncated or
    extended file fails here, before HDF5 reads anything)."""
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        fh.seek(USERBLOCK)
        sb = fh.read(96)
    if len(sb) < 48 or sb[:8] != b"\x89HDF\r\n\x1a\n":
        raise ArchiveError(f"archive {path!r} is damaged (no HDF5 superblock after the elastobif header)")
    version = sb[8]
    if version in (0, 1):
        n_off = sb[13]
        at = 24 + (4 if version == 1 else 0)
    elif version in (2, 3):
        n_off = sb[9]
        at = 12
    else:
        raise ArchiveError(f"archive {path!r} is damaged (HDF5 superblock version {version})")
    if n_off not in (4, 8) or len(sb) < at + 4 * n_off:
        raise ArchiveError(f"archive {path!r} is damaged (HDF5 superblock: size of offsets {n_off})")
    fmt = "<Q" if n_off == 8 else "<I"
    # v0/v1: base, free-space, EOF, driver; v2/v3: base, extension, EOF, root
    base = struct.unpack_from(fmt, sb, at)[0]
    eof = struct.unpack_from(fmt, sb, at + 2 * n_off)[0]
    if base != USERBLOCK or eof not in (size, size - base):
        raise ArchiveError(f"archive {path!r} is damaged (truncated or extended: {size} bytes, "
                           f"its HDF5 superblock says {eof} from {base})")


#: read every attribute and dataset of the file in a separate process
_PROBE = """import sys, h5py
def visit(name, obj):
    dict(obj.attrs)
    if isinstance(obj, h5py.Dataset):
        obj[()]
with h5py.File(sys.argv[1], "r") as f:
    dict(f.attrs)
    f.visititems(visit)
"""


def _probe(path):
    """Raise ArchiveError unless HDF5 reads the whole file in a child process."""
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE, path], capture_output=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ArchiveError(f"archive {path!r} could not be checked ({type(exc).__name__})") from None
    if r.returncode != 0:
        raise ArchiveError(f"archive {path!r} is damaged (checksum mismatch, and HDF5 cannot read it)")


def _verify(path):
    """Check ``path`` before HDF5 opens it in this process. Return None when its
    bytes match their checksum, else ``(content, size)`` from the header, for
    :func:`_judge` to decide after reading.

    Why this way: the checksum of the bytes cannot tell a file that h5py
    modified (one attribute added) from a damaged one, and a damaged HDF5 file
    can crash the HDF5 library instead of raising. So when the bytes do not
    match, the file is opened here only after (1) its superblock is whole and
    its end-of-file address equals the file's size (truncation, the common
    damage, is caught without HDF5), and (2) a child process has read every
    object of it with h5py: a crash kills the child, not the caller. That
    costs one interpreter start (a few tenths of a second), paid only on a
    mismatch. After reading, :func:`_judge` compares elastobif's data with
    their digest, and looks for the traces an HDF5 edit leaves.
    """
    match, content, size = _read_header(path)
    if match:
        return None
    if content is None:
        raise ArchiveError(f"archive {path!r} is damaged or modified (checksum mismatch, and it was written "
                           "without a content checksum; load(path, verify=False) reads it anyway)")
    _check_superblock(path)
    _probe(path)
    return content, size


def save(diag, path):
    """Write ``diag`` to ``path`` atomically (temporary file, checksum, then rename)."""
    path = os.fspath(path)
    tmp = f"{path}.part{os.getpid()}"
    try:
        with h5py.File(tmp, "w", userblock_size=USERBLOCK) as f:
            content = _write(diag, f)
        _seal(tmp, content)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


#: the first bytes of a sweep archive (its HDF5 user block; elastobif.sweep)
SWEEP_MAGIC = b"elastobif sweep archive\n"


def is_sweep_archive(path):
    """True when ``path`` starts with a sweep archive's user block (:mod:`elastobif.sweep`)."""
    try:
        with open(path, "rb") as fh:
            return fh.read(len(SWEEP_MAGIC)) == SWEEP_MAGIC
    except OSError:
        return False


def check_writable(path):
    """Raise ``ArchiveError`` unless an archive can be written at ``path``."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path)) or "."
    if os.path.isdir(path):
        raise ArchiveError(f"output path {path!r} is a directory")
    if not os.path.isdir(d):
        raise ArchiveError(f"cannot write {path!r}: directory {d!r} does not exist")
    if not os.access(d, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise ArchiveError(f"cannot write {path!r}: permission denied")


def _s(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def load(path, verify=True):
    """Read a diagram; raise :class:`ArchiveError` with a one-line reason if it cannot be.

    Parameters
    ----------
    path : str or path-like
    verify : bool
        Check the file before HDF5 opens it (see :func:`_verify`): a file whose
        checksum matches is read; one that was modified after it was written
        but whose data are intact is read with a warning and
        ``meta["checksum"] = "modified"``; any other is refused. With
        ``verify=False`` the file is opened without those checks (HDF5 may
        fail, or crash on a damaged file) and ``meta["checksum"]`` says what
        was found: absent (intact), ``"modified"``, ``"data changed"``,
        ``"bytes changed"`` (not by HDF5; the data are intact) or
        ``"unverified"`` (no elastobif checksum).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ArchiveError(f"archive {path!r} does not exist")
    if os.path.isdir(path):
        raise ArchiveError(f"archive {path!r} is a directory")
    if is_sweep_archive(path):
        from .sweep import load_sweep
        return load_sweep(path)
    try:
        if verify:
            expected = _verify(path)
        else:
            try:
                match, content, size = _read_header(path)
                expected = None if match else (content, size)
            except ArchiveError:
                expected = (None, None)
    except OSError as exc:
        raise ArchiveError(f"cannot read archive {path!r}: {exc.strerror}") from None
    f = open_hdf5(path)
    try:
        with f:
            diag = _read_diagram(f, path)
            if expected is not None:
                _judge(diag, path, f, *expected, verify)
            return diag
    except ArchiveError:
        raise
    except (KeyError, OSError, ValueError, TypeError) as exc:
        raise ArchiveError(f"archive {path!r} is damaged ({type(exc).__name__}: {exc})") from None


def open_hdf5(path):
    """``h5py.File(path, "r")``, or one clear :class:`ArchiveError` when HDF5 cannot read it."""
    try:
        return h5py.File(path, "r")
    except OSError:
        raise ArchiveError(f"archive {path!r} is not a readable HDF5 file (truncated or corrupt?)") from None


def _read_diagram(f, path):
    """The :class:`Diagram` in the open file or group ``f`` (the layout above); ``path``
    names it in errors."""
    if _s(f.attrs.get("format", "")) != FORMAT:
        raise ArchiveError(f"{path!r} is not an elastobif archive")
    ver = int(f.attrs.get("schema_version", -1))
    if ver != SCHEMA_VERSION:
        raise ArchiveError(f"{path!r} has schema version {ver}; this elastobif reads {SCHEMA_VERSION}")
    meta = {k: _s(f.attrs[k]) for k in ("package_version", "command", "created") if k in f.attrs}
    diag = Diagram(meta=meta, complete=bool(f.attrs.get("complete", False)))
    for name in sorted(f["branches"]):
        h = f["branches"][name]
        a = h.attrs
        coords = _s(a.get("coords", "plate"))
        problem = _s(a.get("problem", ""))
        if problem:
            fixed = {k[6:]: float(a[k]) for k in a if k.startswith("fixed_")}
            user = dict(problem=problem, components=tuple(_s(v) for v in a["components"]),
                        domain=tuple(float(v) for v in a["domain"]),
                        free=tuple(_s(v) for v in a["free"]), monitor=_s(a["monitor"]))
            if len(user["domain"]) != 2:
                raise ArchiveError(f"{path!r}: branch {name} has a domain of {len(user['domain'])} values")
        elif coords not in COORDS:
            raise ArchiveError(f"{path!r}: branch {name} has unknown coords {coords!r}")
        else:
            fixed, user = {k: float(a[k]) for k in COORDS[coords]}, {}
        b = Branch(param=_s(a["param"]), basis=_s(a["basis"]), N=int(a["N"]), L=float(a["L"]),
                   tol=float(a["tol"]), fixed=fixed,
                   coords=coords, group=_s(a.get("group", "")),
                   S=h["S"][()], end_reason=_s(a["end_reason"]), parent=_s(a["parent"]),
                   error_truncation=float(a.get("error_truncation", 0.0)),
                   error_discretisation=float(a.get("error_discretisation", 0.0)), **user)
        if "breaks" in h:
            b.breaks = tuple(float(v) for v in h["breaks"][()])
            if len(b.breaks) < 2 or b.N % (len(b.breaks) - 1):
                raise ArchiveError(f"{path!r}: branch {name} has {len(b.breaks)} element ends for N = {b.N}")
        b.values = list(h["values"][()])
        b.phi0 = list(h["phi0"][()])
        b.profiles = list(h["profiles"][()])
        if len(b.profiles) and len(b.profiles[0]) != b.state_size:
            raise ArchiveError(f"{path!r}: branch {name} has states of {len(b.profiles[0])} entries, "
                               f"its layout {b.state_size}")
        b.n_unstable = list(int(v) for v in h["n_unstable"][()])
        b.eigenvalues = list(h["eigenvalues"][()])
        b.kinds = [_s(k) for k in h["kinds"][()]]
        n = len(b.values)
        b.errors = list(h["errors"][()]) if "errors" in h else [float("nan")] * n
        b.flags = [_s(k) for k in h["flags"][()]] if "flags" in h else [""] * n
        b.notes = [_s(k) for k in h["notes"][()]] if "notes" in h else []
        b.error_phi0 = list(h["error_phi0"][()]) if "error_phi0" in h else [float("nan")] * n
        b.error_param = list(h["error_param"][()]) if "error_param" in h else [float("nan")] * n
        b.estimated = [bool(v) for v in h["estimated"][()]] if "estimated" in h else [False] * n
        if not (len(b.values) == len(b.phi0) == len(b.profiles) == len(b.n_unstable) == len(b.kinds)
                == len(b.errors) == len(b.flags) == len(b.error_phi0) == len(b.error_param)
                == len(b.estimated)):
            raise ArchiveError(f"{path!r}: branch {name} has datasets of different lengths")
        diag.branches.append(b)
    if "curves" in f:
        from .diagram import OnsetCurve
        for name in sorted(f["curves"]):
            h = f["curves"][name]
            a = h.attrs
            cv = OnsetCurve(param=_s(a["param"]), along=_s(a["along"]), basis=_s(a["basis"]),
                            N=int(a["N"]), L=float(a["L"]), tol=float(a["tol"]),
                            fixed={k[6:]: float(a[k]) for k in a if k.startswith("fixed_")},
                            S=h["S"][()], end_reason=_s(a["end_reason"]), coords=_s(a["coords"]),
                            kind=_s(a["kind"]), label=_s(a["label"]))
            cv.values = list(h["values"][()])
            cv.along_values = list(h["along_values"][()])
            cv.modes = list(h["modes"][()])
            diag.curves.append(cv)
    s = f["special"]
    cols = [s[k][()] for k in ("kind", "branch", "index", "value", "phi0", "label")]
    omegas = s["omega"][()] if "omega" in s else np.zeros(len(cols[0]))
    for kind, br, idx, val, ph, lab, om in zip(*cols, omegas):
        diag.special.append(SpecialPoint(_s(kind), int(br), int(idx), float(val), float(ph), _s(lab),
                                         float(om)))
    return diag


def _judge(diag, path, f, content, size, verify):
    """A file whose bytes changed after it was written: read it as *modified* when
    elastobif's data are intact and the change bears the marks of an HDF5 edit
    (attributes or objects that elastobif did not write, or a new file size:
    HDF5 allocates new space for what it adds or rewrites). Bytes that changed
    with neither mark were not changed by HDF5 (a disk, a transfer, a stray
    write into space HDF5 does not use): refused as damaged, though the data
    read are intact. With ``verify=False`` nothing is refused; ``meta["checksum"]``
    says what was found."""
    if content is None:
        diag.meta["checksum"] = "unverified"
        log.warning("archive %r: no elastobif checksum to verify, read as it is", path)
        return
    names = set()
    if _content_digest(f, names) != content:
        if verify:
            raise ArchiveError(f"archive {path!r} is damaged or its data were edited (their checksum does not "
                               "match; load(path, verify=False) reads it anyway)")
        diag.meta["checksum"] = "data changed"
        log.warning("archive %r: its data changed after it was written (read without verification)", path)
        return
    added = _foreign(f, names)
    grown = os.path.getsize(path) != size
    if added or grown:
        diag.meta["checksum"] = "modified"
        what = f"added: {', '.join(added[:5])}{', ...' if len(added) > 5 else ''}" if added else \
            f"size {size} -> {os.path.getsize(path)} bytes"
        log.warning("archive %r was modified after it was written (%s); elastobif's data in it are intact "
                    "and were read", path, what)
        return
    if verify:
        raise ArchiveError(f"archive {path!r} is damaged (checksum mismatch in bytes HDF5 does not use; "
                           "load(path, verify=False) reads it anyway)")
    diag.meta["checksum"] = "bytes changed"
    log.warning("archive %r: bytes changed, not by HDF5; its data are intact (read without verification)", path)


class LiveArchive:
    """Keeps an archive on disk in step with a diagram that is being computed.

    Each :meth:`update` rewrites the whole archive atomically, at most once per
    ``interval`` seconds (and at the end, or when forced), marked
    incomplete until :meth:`close` with ``complete=True``. A kill leaves the last
    snapshot: whole, readable, and at most ``interval`` behind (or no file, in
    the first ``interval``). A rewrite costs milliseconds, so a run shorter than
    ``interval`` writes once, at the end.
    """

    def __init__(self, path, diag, interval=0.2):
        self.path = os.fspath(path)
        self.diag = diag
        self.interval = interval
        self._last = time.perf_counter()
        check_writable(self.path)

    def update(self, force=False):
        now = time.perf_counter()
        if force or now - self._last >= self.interval:
            complete, self.diag.complete = self.diag.complete, False
            try:
                save(self.diag, self.path)
            finally:
                self.diag.complete = complete
            self._last = time.perf_counter()

    def close(self, complete=True):
        self.diag.complete = complete
        save(self.diag, self.path)
