"""HDF5 archives of diagrams.

Layout (schema 1)::

    /                      attrs: format="elastobif-diagram", schema_version, package_version,
                                  command, created (ISO 8601, UTC), complete (bool)
    /branches/<NNN>/       attrs: param, basis, N, L, tol, end_reason, parent, coords, group,
                                  error_truncation, error_discretisation (estimates, max over the branch),
                                  the fixed parameters: T0, S0, theta_e, dtheta (coords "plate")
                                  or H_over_Hc, r, theta_e, dtheta (coords "thickness")
        S                  (N+1,)      nodes on [0, L]
        values             (n,)        continued parameter
        phi0               (n,)        Phi(0)
        profiles           (n, N+1)    Phi at the nodes
        n_unstable         (n,)        eigenvalues with positive real part (-1: not computed)
        eigenvalues        (n, k)      leading eigenvalues, complex
        kinds              (n,)        "", "BP", "LP" or "AT"
        errors             (n,)        per-point error estimate (compare with tol)
        flags              (n,)        per point: "" or comma-separated "unresolved", "stability"
    /curves/<NNN>/         onset curves: attrs param, along, kind ("numeric" or "exact"), label,
                                  basis, N, L, tol, coords, end_reason, fixed_<name>;
                                  values (n,), along_values (n,), modes (n, N+1) (numeric), S
    /special/              kind, branch, index, value, phi0, label: one row per special point

Writing is atomic: a file is written beside the target and renamed over it, so
a reader (or a run killed at any moment) only ever sees a whole archive. The
HDF5 user block (the first 512 bytes) holds a SHA-256 of the rest of the file,
checked before HDF5 opens it: a damaged file is reported, never half-read. A run
in progress is marked ``complete = False`` until it ends.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import time

import h5py
import numpy as np

from .diagram import Branch, Diagram, SpecialPoint
from .plate.model import COORDS

FORMAT = "elastobif-diagram"
SCHEMA_VERSION = 1


class ArchiveError(ValueError):
    """An archive that cannot be read: missing, not HDF5, or not ours."""


def _version():
    from . import __version__
    return __version__


def _write(diag, f):
    f.attrs["format"] = FORMAT
    f.attrs["schema_version"] = SCHEMA_VERSION
    f.attrs["package_version"] = diag.meta.get("package_version", _version())
    f.attrs["command"] = diag.meta.get("command", "")
    f.attrs["created"] = diag.meta.get("created", _dt.datetime.now(_dt.timezone.utc).isoformat())
    f.attrs["complete"] = bool(diag.complete)
    g = f.create_group("branches")
    for j, b in enumerate(diag.branches):
        h = g.create_group(f"{j:03d}")
        for key in ("param", "basis", "end_reason", "parent", "coords", "group"):
            h.attrs[key] = getattr(b, key)
        h.attrs["N"] = b.N
        h.attrs["L"] = b.L
        h.attrs["tol"] = b.tol
        h.attrs["error_truncation"] = b.error_truncation
        h.attrs["error_discretisation"] = b.error_discretisation
        for key in COORDS[b.coords]:
            h.attrs[key] = b.fixed[key]
        h.create_dataset("S", data=b.S)
        for key, arr in b.freeze().items():
            h.create_dataset(key, data=arr)
        h.create_dataset("kinds", data=np.array(b.kinds, dtype="S2"))
        h.create_dataset("flags", data=np.array(b.flags, dtype=h5py.string_dtype()))
    c = f.create_group("curves")
    for j, cv in enumerate(diag.curves):
        h = c.create_group(f"{j:03d}")
        for key in ("param", "along", "basis", "end_reason", "coords", "kind", "label"):
            h.attrs[key] = getattr(cv, key)
        h.attrs["N"], h.attrs["L"], h.attrs["tol"] = cv.N, cv.L, cv.tol
        for key, val in cv.fixed.items():
            h.attrs["fixed_" + key] = val
        h.create_dataset("S", data=np.asarray(cv.S, dtype=float))
        h.create_dataset("values", data=np.asarray(cv.values, dtype=float))
        h.create_dataset("along_values", data=np.asarray(cv.along_values, dtype=float))
        n = len(cv.values)
        h.create_dataset("modes", data=np.asarray(cv.modes, dtype=float).reshape(n, -1) if n and len(cv.modes)
                         else np.zeros((0, 0)))
    s = f.create_group("special")
    sp = diag.special
    s.create_dataset("kind", data=np.array([p.kind for p in sp], dtype="S2"))
    s.create_dataset("branch", data=np.array([p.branch for p in sp], dtype=np.int64))
    s.create_dataset("index", data=np.array([p.index for p in sp], dtype=np.int64))
    s.create_dataset("value", data=np.array([p.value for p in sp], dtype=float))
    s.create_dataset("phi0", data=np.array([p.phi0 for p in sp], dtype=float))
    s.create_dataset("label", data=np.array([p.label for p in sp], dtype="S32"))


USERBLOCK = 512
_MAGIC = b"elastobif archive\nsha256 "


def _seal(path):
    """Write the SHA-256 of everything after the user block into the user block."""
    with open(path, "r+b") as fh:
        fh.seek(USERBLOCK)
        digest = hashlib.sha256(fh.read()).hexdigest().encode()
        head = _MAGIC + digest + b"\n"
        fh.seek(0)
        fh.write(head + b"\0" * (USERBLOCK - len(head)))


def _verify(path):
    """Raise ArchiveError unless the file's checksum matches (before HDF5 reads a byte:
    a damaged HDF5 file can crash the HDF5 library instead of raising)."""
    with open(path, "rb") as fh:
        head = fh.read(USERBLOCK)
        if not head.startswith(_MAGIC):
            raise ArchiveError(f"{path!r} is not an elastobif archive (no elastobif header)")
        digest = head[len(_MAGIC):len(_MAGIC) + 64].decode("ascii", "replace")
        if hashlib.sha256(fh.read()).hexdigest() != digest:
            raise ArchiveError(f"archive {path!r} is damaged (checksum mismatch: truncated or corrupt)")


def save(diag, path):
    """Write ``diag`` to ``path`` atomically (temporary file, checksum, then rename)."""
    path = os.fspath(path)
    tmp = f"{path}.part{os.getpid()}"
    try:
        with h5py.File(tmp, "w", userblock_size=USERBLOCK) as f:
            _write(diag, f)
        _seal(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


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


def load(path):
    """Read a diagram; raise :class:`ArchiveError` with a one-line reason if it cannot be."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ArchiveError(f"archive {path!r} does not exist")
    if os.path.isdir(path):
        raise ArchiveError(f"archive {path!r} is a directory")
    try:
        _verify(path)
    except OSError as exc:
        raise ArchiveError(f"cannot read archive {path!r}: {exc.strerror}") from None
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise ArchiveError(f"archive {path!r} is not a readable HDF5 file (truncated or corrupt?)") from None
    try:
        with f:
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
                if coords not in COORDS:
                    raise ArchiveError(f"{path!r}: branch {name} has unknown coords {coords!r}")
                b = Branch(param=_s(a["param"]), basis=_s(a["basis"]), N=int(a["N"]), L=float(a["L"]),
                           tol=float(a["tol"]), fixed={k: float(a[k]) for k in COORDS[coords]},
                           coords=coords, group=_s(a.get("group", "")),
                           S=h["S"][()], end_reason=_s(a["end_reason"]), parent=_s(a["parent"]),
                           error_truncation=float(a.get("error_truncation", 0.0)),
                           error_discretisation=float(a.get("error_discretisation", 0.0)))
                b.values = list(h["values"][()])
                b.phi0 = list(h["phi0"][()])
                b.profiles = list(h["profiles"][()])
                b.n_unstable = list(int(v) for v in h["n_unstable"][()])
                b.eigenvalues = list(h["eigenvalues"][()])
                b.kinds = [_s(k) for k in h["kinds"][()]]
                n = len(b.values)
                b.errors = list(h["errors"][()]) if "errors" in h else [float("nan")] * n
                b.flags = [_s(k) for k in h["flags"][()]] if "flags" in h else [""] * n
                if not (len(b.values) == len(b.phi0) == len(b.profiles) == len(b.n_unstable) == len(b.kinds)
                        == len(b.errors) == len(b.flags)):
                    raise ArchiveError(f"{path!r}: branch {name} has datasets of different lengths")
                diag.branches.append(b)
            if "curves" in f:
                from .onset import OnsetCurve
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
            for kind, br, idx, val, ph, lab in zip(*cols):
                diag.special.append(SpecialPoint(_s(kind), int(br), int(idx), float(val), float(ph), _s(lab)))
            return diag
    except ArchiveError:
        raise
    except (KeyError, OSError, ValueError, TypeError) as exc:
        raise ArchiveError(f"archive {path!r} is damaged ({type(exc).__name__}: {exc})") from None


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
