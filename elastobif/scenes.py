"""Scenes: one TOML file per figure of the paper -> an archive and a PNG.

A scene says what to compute and how to draw it, and no more: fixed parameters,
the parameter(s) varied and their range, the starts and restarts, and the plot.
Resolution (``N``, ``L``) is left to the automatic choice unless a scene sets it.

Four kinds:

``diagram``
    ``[[trace]]`` tables run :func:`elastobif.trace` in order; a trace starts
    from ``plate = {...}`` (``T0, S0, theta_e, dtheta`` or ``H_over_Hc, r,
    theta_e, dtheta``) or from ``from = "ID:LABEL"``, a point of an earlier trace
    of the same scene. Drawn: ``Phi(0)`` against the parameter, one panel per
    ``panel`` value, stable solid, unstable dashed.
``onset``
    ``[[curve]]`` tables: exact onset curves from the Airy formula (every root)
    and, where ``numeric = true``, the branch point continued in the second
    parameter (:func:`elastobif.onset.trace_onset`), drawn as markers on the
    exact lines; the large-``S0`` asymptote where ``asymptote = true``.
``threshold``
    The threshold thickness ``H/Hc`` against ``theta_e`` at fixed ``r``: every
    root of the onset equation, the three threshold laws of docs/model.md, and
    numeric branch points continued in ``theta_e``.
``shapes``
    Plate shapes ``x(z)`` (docs/model.md) of the neutral modes at the branch points of
    a trace and of points along its bent branches.
``fold``
    ``[[fold]]`` tables: a fold of the branch traced from ``plate`` in
    ``search_param``, continued in ``along`` with ``param`` solved for
    (:func:`elastobif.onset.fold_curve`); with hysteresis, the boundary of the
    hysteresis region. Each is drawn against the straight plate's exact onset
    (:func:`elastobif.onset.exact_onset`, ``dtheta = 0``): a curve over the same
    range of ``along``, or for ``along = "dtheta"`` the pitchfork at
    ``dtheta = 0``, the fold's limit. One panel per ``panel`` value.

Angles may be numbers (radians) or strings such as ``"pi/4"``, ``"-2pi/3"``, ``"45deg"``.

Every scene may set ``name`` (default: the file's own name), ``title``,
``figure`` and a ``[plot]`` table. The outputs ``NAME.h5`` and ``NAME.png`` are
written beside the scene file, so ``name`` is a plain file name: no path
separator, no ``..``, not absolute. :func:`load_scene` checks every key and the
type and shape of its value (``xlim = [lo, hi]``...) before anything is
computed, and each problem is one :class:`SceneError` line naming the file and
the field (``branches/h4.toml: plot.xlim: expected a list of two numbers...``);
a file that is not UTF-8 or not TOML is reported with its line.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from .core.threads import single_threaded
from .diagram import Diagram
from .plate.model import ALL_PARAMS, PARAMS, Plate

log = logging.getLogger(__name__)

KINDS = ("diagram", "onset", "threshold", "shapes", "fold", "phasemap")
TRACE_KEYS = {"id", "plate", "from", "param", "stop", "at", "switch", "depth", "tol", "basis", "N", "L",
              "eigen", "ds_max", "max_steps", "phi0_max", "panel", "style", "plot"}


class SceneError(ValueError):
    """A scene file that cannot be run: the message names the file and the key."""


def value(v, where):
    """A number, or an angle written ``"pi/4"``, ``"2pi/3"``, ``"2*pi/3"``, ``"45deg"``."""
    if isinstance(v, bool):
        raise SceneError(f"{where}: expected a number, got {v!r}")
    if isinstance(v, (int, float)):
        x = float(v)
    elif isinstance(v, str):
        t = v.strip().lower().replace(" ", "")
        m = re.fullmatch(r"([-+]?)([0-9.]*)\*?pi(?:/([0-9.]+))?", t)
        d = re.fullmatch(r"([-+0-9.eE]+)deg", t)
        try:
            if m:
                sign = -1.0 if m.group(1) == "-" else 1.0
                x = sign * (float(m.group(2)) if m.group(2) else 1.0) * math.pi / (
                    float(m.group(3)) if m.group(3) else 1.0)
            elif d:
                x = float(d.group(1)) * math.pi / 180
            else:
                x = float(t)
        except (ValueError, ZeroDivisionError):
            raise SceneError(f"{where}: not a number or angle: {v!r}") from None
    else:
        raise SceneError(f"{where}: expected a number, got {v!r}")
    if not math.isfinite(x):
        raise SceneError(f"{where}: not finite: {v!r}")
    return x


def _plate(spec, where):
    if not isinstance(spec, dict):
        raise SceneError(f"{where}: expected a table such as {{ T0 = 0, S0 = 10, theta_e = \"pi/4\" }}, "
                         f"got {spec!r}")
    q = {k: value(v, f"{where}.{k}") for k, v in spec.items()}
    if "H_over_Hc" in q or "r" in q:
        allowed, required = {"H_over_Hc", "r", "theta_e", "dtheta"}, ("H_over_Hc", "r", "theta_e")
    else:
        allowed, required = set(PARAMS), ()
    unknown = set(q) - allowed
    if unknown:
        raise SceneError(f"{where}: unknown keys {sorted(unknown)} (known: {', '.join(sorted(allowed))})")
    missing = [k for k in required if k not in q]
    if missing:
        raise SceneError(f"{where}: missing {', '.join(missing)} (a plate by thickness needs H_over_Hc, r, theta_e)")
    try:
        if required:
            return Plate.from_ratio(q["H_over_Hc"], q["r"], q["theta_e"], q.get("dtheta", 0.0))
        return Plate(**q)
    except ValueError as exc:
        raise SceneError(f"{where}: {exc}") from None


# ---------------------------------------------------------------------------
# checking a scene file: every field's type and shape, before anything is computed

def _where(path, *keys):
    return f"{path}: " + ".".join(str(k) for k in keys)


def _str(v, where, choices=None):
    if not isinstance(v, str):
        raise SceneError(f"{where}: expected a string, got {v!r}")
    if choices is not None and v not in choices:
        raise SceneError(f"{where}: must be one of {', '.join(choices)}, got {v!r}")
    return v


def _bool(v, where):
    if not isinstance(v, bool):
        raise SceneError(f"{where}: expected true or false, got {v!r}")
    return v


def _int(v, where, minimum):
    if isinstance(v, bool) or not isinstance(v, int):
        raise SceneError(f"{where}: expected an integer, got {v!r}")
    if v < minimum:
        raise SceneError(f"{where}: must be at least {minimum}, got {v!r}")
    return v


def _positive(v, where):
    x = value(v, where)
    if not x > 0:
        raise SceneError(f"{where}: must be positive, got {v!r}")
    return x


def _pair(v, where, increasing=True):
    """A list of two numbers (``[lo, hi]``)."""
    if not isinstance(v, list) or len(v) != 2:
        raise SceneError(f"{where}: expected a list of two numbers such as [0, 1], got {v!r}")
    lo, hi = (value(x, f"{where}[{i}]") for i, x in enumerate(v))
    if increasing and not lo < hi:
        raise SceneError(f"{where}: expected [lo, hi] with lo < hi, got {v!r}")
    return lo, hi


def _numbers(v, where):
    if not isinstance(v, list):
        raise SceneError(f"{where}: expected a list of numbers, got {v!r}")
    return [value(x, f"{where}[{i}]") for i, x in enumerate(v)]


def _strings(v, where):
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise SceneError(f"{where}: expected a list of strings, got {v!r}")
    return v


def _table(v, where):
    if not isinstance(v, dict):
        raise SceneError(f"{where}: expected a table, got {v!r}")
    return v


def _tables(v, where, what):
    if not isinstance(v, list) or not v or not all(isinstance(t, dict) for t in v):
        raise SceneError(f"{where}: expected one or more [[{what}]] tables, got {v!r}")
    return v


def _check(tbl, where, checks, required=()):
    """Check every key of ``tbl`` with ``checks[key](value, where.key)``; return
    the checked values (numbers as floats: ``"pi"`` becomes 3.14159...)."""
    unknown = set(tbl) - set(checks)
    if unknown:
        raise SceneError(f"{where}: unknown keys {sorted(unknown)} (known: {', '.join(sorted(checks))})")
    missing = [k for k in required if k not in tbl]
    if missing:
        raise SceneError(f"{where}: missing {', '.join(missing)}")
    return {k: checks[k](v, f"{where}.{k}") for k, v in tbl.items()}


def _scene_name(v, where):
    """A name for the outputs ``NAME.h5``, ``NAME.png``, written beside the scene
    file: a plain file name, never a path (a scene writes into its own folder only)."""
    _str(v, where)
    seps = {"/", "\\", os.sep} | ({os.altsep} if os.altsep else set())
    if (not v.strip() or v in (".", "..") or ".." in v or any(c in v for c in seps) or os.path.isabs(v)
            or "\0" in v or v != v.strip()):
        raise SceneError(f"{where}: must be a plain file name (no path separators, '..' or absolute "
                         f"path: outputs go beside the scene file), got {v!r}")
    return v


#: options of a trace, with their checks (passed on to :func:`elastobif.trace`)
_TRACE_OPTIONS = {
    "switch": _bool, "eigen": _bool,
    "depth": lambda v, w: _int(v, w, 0), "N": lambda v, w: _int(v, w, 8),
    "max_steps": lambda v, w: _int(v, w, 1),
    "tol": _positive, "L": _positive, "ds_max": _positive, "phi0_max": _positive,
    "basis": lambda v, w: _str(v, w, ("chebyshev", "legendre")),
    "at": _numbers,
}
_FLOAT_OPTIONS = ("tol", "L", "ds_max", "phi0_max")

_PLOT = {
    "xlim": _pair, "ylim": _pair,
    "xlabel": _str, "panel_titles": _strings,
    "asymptote": _bool, "buckling_point": _bool,
    "mode_amplitude": _positive, "z_max": _positive,
    "bent_points": lambda v, w: v if v == "auto" else _strings(v, w),
    "x": lambda v, w: _str(v, w, ALL_PARAMS), "y": lambda v, w: _str(v, w, ALL_PARAMS), "at": value,
}
_PLOT_KEYS = {"diagram": ("xlim", "ylim", "xlabel", "panel_titles"),
              "onset": ("xlim", "ylim", "asymptote", "buckling_point"),
              "threshold": ("xlim", "ylim"),
              "shapes": ("mode_amplitude", "z_max", "bent_points"),
              "fold": ("panel_titles",),
              "phasemap": ("x", "y", "at")}


def _trace_id(v, where):
    _str(v, where)
    if not v or ":" in v or "/" in v:
        raise SceneError(f"{where}: must be a non-empty name without ':' or '/', got {v!r}")
    return v


def _check_traces(path, raw):
    traces = raw.get("trace")
    if traces is None:
        raise SceneError(f"{path}: a {raw['kind']} scene needs [[trace]] tables")
    _tables(traces, _where(path, "trace"), "trace")
    ids = []
    for i, t in enumerate(traces):
        where = f"{path}: trace {i}"
        unknown = set(t) - TRACE_KEYS
        if unknown:
            raise SceneError(f"{where}: unknown keys {sorted(unknown)}")
        if t.get("param") not in ALL_PARAMS:
            raise SceneError(f"{where}: param must be one of {ALL_PARAMS}, got {t.get('param')!r}")
        if ("plate" in t) == ("from" in t):
            raise SceneError(f"{where}: give exactly one of plate or from")
        if "stop" not in t:
            raise SceneError(f"{where}: missing stop")
        tid = _trace_id(t["id"], f"{where}.id") if "id" in t else f"t{i}"
        if tid in ids:
            raise SceneError(f"{where}.id: {tid!r} is already the id of an earlier trace")
        if "plate" in t:
            _plate(t["plate"], f"{where}.plate")
        else:
            src, colon, label = _str(t["from"], f"{where}.from").partition(":")
            if not colon or not label:
                raise SceneError(f"{where}.from: expected \"ID:LABEL\" (a point of an earlier trace), "
                                 f"got {t['from']!r}")
            if src not in ids:
                raise SceneError(f"{where}.from: no earlier trace {src!r} (earlier: {', '.join(ids) or 'none'})")
        ids.append(tid)
        value(t["stop"], f"{where}.stop")
        for k in set(t) & set(_TRACE_OPTIONS):
            _TRACE_OPTIONS[k](t[k], f"{where}.{k}")
        if "panel" in t and (isinstance(t["panel"], bool) or not isinstance(t["panel"], (str, int))):
            raise SceneError(f"{where}.panel: expected a string or an integer, got {t['panel']!r}")
        if "style" in t:
            _str(t["style"], f"{where}.style", ("thin", "thick"))
        if "plot" in t:
            _bool(t["plot"], f"{where}.plot")
    if "defaults" in raw:
        _check(_table(raw["defaults"], _where(path, "defaults")), _where(path, "defaults"), _TRACE_OPTIONS)
    titles = raw.get("plot", {}).get("panel_titles")
    if titles is not None:
        panels = {str(t.get("panel", "")) for t in traces if t.get("plot", True)}
        if len(titles) != len(panels):
            raise SceneError(f"{path}: plot.panel_titles: {len(titles)} titles for {len(panels)} panels")


def _check_curves(path, raw):
    if "curve" not in raw:
        raise SceneError(f"{path}: an onset scene needs [[curve]] tables")
    for i, cv in enumerate(_tables(raw["curve"], _where(path, "curve"), "curve")):
        where = f"{path}: curve {i}"
        checks = {
            "label": _str, "plate": _plate, "range": _pair, "T0_max": _positive, "numeric": _bool,
            "samples": lambda v, w: _int(v, w, 2), "tol": _positive,
            "modes": _modes,
            "param": lambda v, w: _str(v, w, ALL_PARAMS), "along": lambda v, w: _str(v, w, ALL_PARAMS),
            "search_param": lambda v, w: _str(v, w, ALL_PARAMS), "search_stop": value,
            "stop": lambda v, w: _pair(v, w, increasing=False) if isinstance(v, list) else value(v, w),
        }
        _check(cv, where, checks, required=("plate", "range"))
        if "theta_e" not in cv["plate"]:
            # the curve is the onset at one contact angle, and the figure labels it by it
            raise SceneError(f"{where}.plate: missing theta_e")
        if cv.get("numeric", False):
            missing = [k for k in ("stop", "search_stop") if k not in cv]
            if missing:
                raise SceneError(f"{where}: missing {', '.join(missing)} (needed with numeric = true)")


def _check_threshold(path, raw):
    if "r" not in raw:
        raise SceneError(f"{path}: a threshold scene needs r")
    _positive(raw["r"], _where(path, "r"))
    if "theta_range" not in raw:
        raise SceneError(f"{path}: a threshold scene needs theta_range = [lo, hi]")
    lo, hi = _pair(raw["theta_range"], _where(path, "theta_range"))
    if not 0 < lo < hi < math.pi:
        raise SceneError(f"{path}: theta_range: must lie inside (0, pi), got {raw['theta_range']!r}")
    if "samples" in raw:
        _int(raw["samples"], _where(path, "samples"), 2)
    if "modes" in raw:
        _int(raw["modes"], _where(path, "modes"), 1)
    if "numeric" in raw:
        for j, spec in enumerate(_tables(raw["numeric"], _where(path, "numeric"), "numeric")):
            checks = {"theta_e": value, "H_over_Hc": _positive, "search_stop": _positive,
                      "stop": lambda v, w: _pair(v, w, increasing=False), "mode": lambda v, w: _int(v, w, 1),
                      "tol": _positive}
            _check(spec, f"{path}: numeric {j}", checks, required=("theta_e", "H_over_Hc", "search_stop", "stop"))


def _check_folds(path, raw):
    if "fold" not in raw:
        raise SceneError(f"{path}: a fold scene needs [[fold]] tables")
    panels = []
    for i, fd in enumerate(_tables(raw["fold"], _where(path, "fold"), "fold")):
        where = f"{path}: fold {i}"
        checks = {
            "label": _str, "plate": _plate, "tol": _positive, "at": _numbers,
            "param": lambda v, w: _str(v, w, ALL_PARAMS), "along": lambda v, w: _str(v, w, ALL_PARAMS),
            "search_param": lambda v, w: _str(v, w, ALL_PARAMS), "search_stop": value,
            "fold": lambda v, w: _int(v, w, 1),
            "stop": lambda v, w: _pair(v, w, increasing=False) if isinstance(v, list) else value(v, w),
            "panel": lambda v, w: v if (isinstance(v, (str, int)) and not isinstance(v, bool)) else
            _str(v, w),
        }
        _check(fd, where, checks, required=("plate", "param", "along", "stop", "search_stop"))
        if fd["param"] == fd["along"]:
            raise SceneError(f"{where}: param and along must differ, both are {fd['param']!r}")
        p = str(fd.get("panel", i))
        if p not in panels:
            panels.append(p)
    titles = raw.get("plot", {}).get("panel_titles")
    if titles is not None and len(titles) != len(panels):
        raise SceneError(f"{path}: plot.panel_titles: {len(titles)} titles for {len(panels)} panels")


def _modes(v, where):
    if not isinstance(v, list) or not v:
        raise SceneError(f"{where}: expected a list of mode numbers such as [1, 2], got {v!r}")
    return [_int(m, f"{where}[{j}]", 1) for j, m in enumerate(v)]


#: top-level keys of each kind of scene
_TOP = {"diagram": ("trace", "defaults"), "shapes": ("trace", "defaults"), "onset": ("curve",),
        "threshold": ("r", "theta_range", "samples", "modes", "numeric"), "fold": ("fold",),
        "phasemap": ("sweep",)}


def _read_toml(path):
    """The parsed file; SceneError with the line for bytes that are not UTF-8 or
    text that is not TOML."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise SceneError(f"{path}: line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                         "save the scene file as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # tomllib (3.11) puts the place in the message only: "(at line 4, column 9)"
        # or "(at end of document)"
        msg = str(exc)
        m = re.search(r"at line (\d+)", msg)
        line = int(m.group(1)) if m else max(text.count("\n") + (not text.endswith("\n")), 1)
        raise SceneError(f"{path}: line {line}: not valid TOML: {msg}") from None


@dataclass
class Scene:
    """A parsed scene file."""

    path: str
    name: str
    kind: str
    title: str
    figure: str
    raw: dict
    plot: dict = field(default_factory=dict)

    @property
    def archive(self):
        return os.path.join(os.path.dirname(self.path), self.name + ".h5")

    @property
    def png(self):
        return os.path.join(os.path.dirname(self.path), self.name + ".png")


def load_scene(path):
    """Read and check a scene file: every key and the type and shape of its value.

    Raises
    ------
    SceneError
        One line naming the file and the field.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise SceneError(f"scene file {path!r} is a directory")
    if not os.path.isfile(path):
        raise SceneError(f"scene file {path!r} does not exist")
    raw = _read_toml(path)
    kind = raw.get("kind")
    if kind not in KINDS:
        raise SceneError(f"{path}: kind must be one of {KINDS}, got {kind!r}")
    unknown = set(raw) - {"name", "kind", "title", "figure", "plot"} - set(_TOP[kind])
    if unknown:
        raise SceneError(f"{path}: unknown keys {sorted(unknown)} for a {kind} scene")
    if "name" in raw:
        name = _scene_name(raw["name"], _where(path, "name"))
    else:
        name = os.path.splitext(os.path.basename(path))[0]
    for key in ("title", "figure"):
        if key in raw:
            _str(raw[key], _where(path, key))
    plot = _table(raw.get("plot", {}), _where(path, "plot"))
    # the figure gets the checked values (xlim = [0, "pi"] as two floats), not the raw ones
    plot = _check(plot, _where(path, "plot"), {k: _PLOT[k] for k in _PLOT_KEYS[kind]})
    if kind in ("diagram", "shapes"):
        _check_traces(path, raw)
    elif kind == "onset":
        _check_curves(path, raw)
    elif kind == "fold":
        _check_folds(path, raw)
    elif kind == "phasemap":
        _sweep_args(path, raw)
    else:
        _check_threshold(path, raw)
    return Scene(path, name, kind, raw.get("title", name), raw.get("figure", ""), raw, plot)


# ---------------------------------------------------------------------------
# running

@contextmanager
def _named(where):
    """A ValueError raised by the library for a scene's values, as a SceneError
    that names the file and the table it came from."""
    try:
        yield
    except SceneError:
        raise
    except ValueError as exc:
        raise SceneError(f"{where}: {exc}") from None


def _run_traces(sc, progress=None, archive=None):
    from .trace import trace
    diag = Diagram(meta={"command": f"elastobif scene {sc.path}"}, complete=False)
    by_id = {}
    defaults = sc.raw.get("defaults", {})
    for i, t in enumerate(sc.raw["trace"]):
        tid = t.get("id", f"t{i}")
        where = f"{sc.path}: trace {tid}"
        opts = {**defaults, **t}
        if "plate" in t:
            start = _plate(t["plate"], where + ".plate")
        else:
            src, _, label = t["from"].partition(":")
            if src not in by_id:
                raise SceneError(f"{where}: from {t['from']!r}: no earlier trace {src!r}")
            try:
                start = by_id[src].point(label)
            except KeyError as exc:
                raise SceneError(f"{where}: {exc.args[0]}") from None
        kw = {k: value(opts[k], f"{where}.{k}") if k in _FLOAT_OPTIONS else opts[k]
              for k in _TRACE_OPTIONS if k in opts and k != "at"}
        at = [value(v, where + ".at") for v in opts.get("at", [])]
        t0 = time.perf_counter()
        with _named(where):
            d = trace(start, t["param"], value(t["stop"], where + ".stop"), at=at, progress=progress, **kw)
        log.info("%s: trace %s in %.2f s", sc.name, tid, time.perf_counter() - t0)
        by_id[tid] = d
        if t.get("plot", True):
            diag.extend(d, group=tid)
        if archive is not None:
            diag.save(archive)
    return diag, by_id


def _exact_curve(param, along, plate, grid, label, coords="plate"):
    from .onset import OnsetCurve
    c = OnsetCurve(param, along, "exact", 0, 0.0, 0.0, plate.coords(coords), np.zeros(0), coords=coords,
                   kind="exact", label=label)
    c.values, c.along_values = list(grid[1]), list(grid[0])
    c.end_reason = "formula"
    return c


def _onset_scene(sc):
    from .onset import trace_onset
    from .plate.linear import onset_T0
    diag = Diagram(meta={"command": f"elastobif scene {sc.path}"}, complete=False)
    for i, cv in enumerate(sc.raw["curve"]):
        where = f"{sc.path}: curve {i}"
        plate = _plate(cv["plate"], where + ".plate")
        lo, hi = (value(v, where + ".range") for v in cv["range"])
        label = cv.get("label", "")
        # exact: T0c as a function of S0 (the only form the figures need); poles split it
        S = np.linspace(lo, hi, int(cv.get("samples", 801)))
        T = onset_T0(S, plate.theta_e)
        T_max = value(cv["T0_max"], where + ".T0_max") if "T0_max" in cv else math.inf
        ok = (T >= 0) & (T <= T_max) & np.isfinite(T)
        # pieces between poles (sign change of Ai) and outside the range
        breaks = np.flatnonzero(np.diff(ok.astype(int)) != 0) + 1
        for seg in np.split(np.arange(S.size), breaks):
            if ok[seg[0]] and seg.size > 1:
                diag.curves.append(_exact_curve("T0", "S0", plate, (S[seg], T[seg]), label))
        if cv.get("numeric", False):
            modes = cv.get("modes", [1])
            for m in modes:
                with _named(where):
                    curve = trace_onset(plate, cv.get("param", "T0"), cv.get("along", "S0"),
                                        [value(v, where + ".stop") for v in cv["stop"]]
                                        if isinstance(cv["stop"], list) else value(cv["stop"], where + ".stop"),
                                        search_param=cv.get("search_param"),
                                        search_stop=value(cv["search_stop"], where + ".search_stop"),
                                        mode=int(m), param_range=(0.0, T_max),
                                        tol=value(cv.get("tol", 1e-10), where + ".tol"))
                curve.label = f"{label} mode {m}" if len(modes) > 1 else label
                diag.curves.append(curve)
    return diag


def threshold_roots(theta, r, x_lo=0.1, x_hi=4.0, n=4000, n_max=None):
    """Roots ``H/Hc`` in ``[x_lo, x_hi]`` of the onset equation at ``theta_e``, fixed ``r``:
    all of them, or the ``n_max`` largest (the threshold and the next modes)."""
    from scipy import optimize
    from .plate.linear import onset_function

    def f(x):
        return onset_function(x ** (-7 / 3), x ** (-5 / 3) * r ** (1 / 7), theta)
    xs = np.geomspace(x_lo, x_hi, n)[::-1]
    fx = f(xs)
    roots = []
    for a, b, fa, fb in zip(xs[:-1], xs[1:], fx[:-1], fx[1:]):
        if fa * fb < 0:
            roots.append(optimize.brentq(f, b, a, xtol=1e-14, rtol=1e-15))
            if n_max is not None and len(roots) >= n_max:
                break
    return sorted(roots)


def threshold_laws(theta, r, n=1):
    """The three limiting threshold laws of docs/model.md: small angle, near pi, buckling mode n."""
    from .plate.linear import AIRY_PRIME_ZEROS
    a1 = abs(AIRY_PRIME_ZEROS[0])
    an = abs(AIRY_PRIME_ZEROS[n - 1])
    small = r ** (-1 / 21) * theta ** (2 / 3)
    near_pi = (2 / a1) ** (3 / 5) * r ** (3 / 35) * np.ones_like(theta)
    with np.errstate(invalid="ignore"):
        buck = r ** (3 / 35) * (-2 * np.cos(theta)) ** (3 / 5) * an ** (-3 / 5)
    return small, near_pi, buck


def _threshold_scene(sc):
    from .onset import OnsetCurve, trace_onset
    raw = sc.raw
    r = value(raw["r"], f"{sc.path}: r")
    th_lo, th_hi = (value(v, f"{sc.path}: theta_range") for v in raw["theta_range"])
    n_modes = int(raw.get("modes", 4))
    diag = Diagram(meta={"command": f"elastobif scene {sc.path}"}, complete=False)
    thetas = np.linspace(th_lo, th_hi, int(raw.get("samples", 600)))
    table = [sorted(threshold_roots(t, r, n_max=n_modes), reverse=True) for t in thetas]
    plate0 = Plate.from_ratio(1.0, r, thetas[0])
    for m in range(n_modes):
        th = np.array([t for t, roots in zip(thetas, table) if len(roots) > m])
        xs = np.array([roots[m] for roots in table if len(roots) > m])
        if th.size:
            # split where consecutive samples are not neighbours (a mode that comes and goes)
            gaps = np.flatnonzero(np.diff(th) > 1.5 * (thetas[1] - thetas[0])) + 1
            for seg in np.split(np.arange(th.size), gaps):
                c = OnsetCurve("H_over_Hc", "theta_e", "exact", 0, 0.0, 0.0, plate0.coords("thickness"),
                               np.zeros(0), coords="thickness", kind="exact", label=f"mode {m + 1}")
                c.values, c.along_values, c.end_reason = list(xs[seg]), list(th[seg]), "formula"
                diag.curves.append(c)
    for j, spec in enumerate(raw.get("numeric", [])):
        where = f"{sc.path}: numeric {j}"
        theta0 = value(spec["theta_e"], where + ".theta_e")
        with _named(where):
            plate = Plate.from_ratio(value(spec["H_over_Hc"], where + ".H_over_Hc"), r, theta0)
        stop = [value(v, where + ".stop") for v in spec["stop"]]
        with _named(where):
            curve = trace_onset(plate, "H_over_Hc", "theta_e", stop,
                                search_stop=value(spec["search_stop"], where + ".search_stop"),
                                mode=int(spec.get("mode", 1)), param_range=(0.05, 10.0),
                                tol=value(spec.get("tol", 1e-10), where + ".tol"))
        curve.label = f"numeric, mode {spec.get('mode', 1)}"
        diag.curves.append(curve)
    return diag


def _fold_scene(sc):
    """Each ``[[fold]]`` table gives two curves, in order: the fold curve (kind
    ``"LP"``) and the exact onset it is drawn against (kind ``"exact"``)."""
    from .onset import OnsetCurve, exact_onset, fold_curve
    diag = Diagram(meta={"command": f"elastobif scene {sc.path}"}, complete=False)
    for i, fd in enumerate(sc.raw["fold"]):
        where = f"{sc.path}: fold {i}"
        plate = _plate(fd["plate"], where + ".plate")
        stop = ([value(v, where + ".stop") for v in fd["stop"]] if isinstance(fd["stop"], list)
                else value(fd["stop"], where + ".stop"))
        param, along = fd["param"], fd["along"]
        t0 = time.perf_counter()
        with _named(where):
            curve = fold_curve(plate, param, along, stop, search_param=fd.get("search_param"),
                               search_stop=value(fd["search_stop"], where + ".search_stop"),
                               fold=int(fd.get("fold", 1)), at=[value(v, where + ".at") for v in fd.get("at", [])],
                               tol=value(fd.get("tol", 1e-10), where + ".tol"))
        log.info("%s: fold curve %d (%d points) in %.2f s, ended: %s", sc.name, i, len(curve),
                 time.perf_counter() - t0, curve.end_reason)
        label = fd.get("label", "")
        curve.label = label
        diag.curves.append(curve)
        start = Plate.from_coords(curve.fixed, curve.coords)
        av, pv = np.asarray(curve.along_values), np.asarray(curve.values)
        if along == "dtheta":
            # the fold's limit: the pitchfork of the straight plate at dtheta = 0
            grid = np.array([0.0])
            near = pv[int(np.argmin(np.abs(av)))]
        else:
            grid = np.linspace(av.min(), av.max(), 400)
            near = pv[int(np.argmin(av))]
        exact = exact_onset(start, param, along, grid, near)
        c = OnsetCurve(param, along, "exact", 0, 0.0, 0.0, start.coords(curve.coords), np.zeros(0),
                       coords=curve.coords, kind="exact", label=f"{label} (onset, exact)")
        ok = np.isfinite(exact)
        c.values, c.along_values, c.end_reason = list(exact[ok]), list(grid[ok]), "formula"
        diag.curves.append(c)
    return diag


def _grid_values(v, where):
    """A scene's grid axis: a list of numbers, or ``"start:stop:count"`` (inclusive)."""
    if isinstance(v, str) and v.count(":") == 2:
        a, b, c = v.split(":")
        try:
            count = int(c)
        except ValueError:
            raise SceneError(f"{where}: count must be an integer, got {c!r}") from None
        return list(np.linspace(value(a, where), value(b, where), count))
    return _numbers(v, where)


def _sweep_args(path, raw):
    """``(start, param, stop, grid, options)`` of a phasemap scene's ``[sweep]`` table, checked."""
    where = _where(path, "sweep")
    tbl = _table(raw.get("sweep"), where)
    checks = {"param": lambda v, w: _str(v, w, ALL_PARAMS), "stop": value, "plate": _table, "grid": _table,
              "workers": lambda v, w: _int(v, w, 1), "unfold": _bool, **_TRACE_OPTIONS}
    _check(tbl, where, checks, required=("param", "stop", "plate", "grid"))
    start = {k: value(v, f"{where}.plate.{k}") for k, v in tbl["plate"].items()}
    grid = {k: _grid_values(v, f"{where}.grid.{k}") for k, v in tbl["grid"].items()}
    opts = {k: (value(tbl[k], f"{where}.{k}") if k in _FLOAT_OPTIONS else tbl[k])
            for k in _TRACE_OPTIONS if k in tbl}
    if tbl.get("unfold"):
        opts["unfold"] = True
    with _named(where):
        _sweep_job(start, tbl["param"], value(tbl["stop"], f"{where}.stop"), grid, opts)
    return start, tbl["param"], value(tbl["stop"], f"{where}.stop"), grid, opts, tbl.get("workers")


def _sweep_job(start, param, stop, grid, opts):
    """The sweep's job (checked) from a scene's options (``unfold`` among them)."""
    from .sweep import make_job
    trace_opts = {k: v for k, v in opts.items() if k != "unfold"}
    return make_job(start, param, stop, grid, trace_opts, unfold=bool(opts.get("unfold", False)))


def _phasemap_scene(sc, progress=None):
    """A sweep into the scene's archive (resumed when it holds the same sweep, else
    computed anew) and its phase map."""
    from .archive import is_sweep_archive
    from .sweep import job_key, load_sweep, sweep
    start, param, stop, grid, opts, workers = _sweep_args(sc.path, sc.raw)
    if os.path.exists(sc.archive):
        if not is_sweep_archive(sc.archive) or \
                job_key(load_sweep(sc.archive).job) != job_key(_sweep_job(start, param, stop, grid, opts)):
            os.remove(sc.archive)
    return sweep(start, param, stop, grid=grid, workers=workers, archive=sc.archive, progress=progress,
               command=f"elastobif scene {sc.path}", **opts)


@single_threaded
def run_scene(path, progress=None):
    """Compute a scene into ``<name>.h5`` beside it and draw ``<name>.png``. Returns the Diagram."""
    from .archive import check_writable
    from .plot import scene_figure
    sc = load_scene(path)
    # before computing: a scene that cannot write its outputs fails now, not after minutes
    check_writable(sc.archive)
    check_writable(sc.png)
    t0 = time.perf_counter()
    if sc.kind == "phasemap":
        from .plot import phasemap_figure, save_figure
        sw = _phasemap_scene(sc, progress)
        p = sc.plot
        save_figure(phasemap_figure(sw, x=p.get("x"), y=p.get("y"), at=p.get("at"),
                                    title=f"{sc.title}" + (f"  ({sc.figure})" if sc.figure else "")), sc.png)
        log.info("scene %s: %.1f s", sc.name, time.perf_counter() - t0)
        return sw
    if sc.kind in ("diagram", "shapes"):
        diag, _ = _run_traces(sc, progress)
    elif sc.kind == "onset":
        diag = _onset_scene(sc)
    elif sc.kind == "fold":
        diag = _fold_scene(sc)
    else:
        diag = _threshold_scene(sc)
    diag.complete = True
    diag.meta["scene"] = sc.name
    diag.save(sc.archive)
    scene_figure(sc, diag, sc.png)
    log.info("scene %s: %.1f s", sc.name, time.perf_counter() - t0)
    return diag
