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
    root of the onset equation, the three threshold laws of MODEL.md, and
    numeric branch points continued in ``theta_e``.
``shapes``
    Plate shapes ``x(z)`` (MODEL.md) of the neutral modes at the branch points of
    a trace and of points along its bent branches.

Angles may be numbers (radians) or strings such as ``"pi/4"``, ``"2pi/3"``, ``"45deg"``.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
import tomllib
from dataclasses import dataclass, field

import numpy as np

from .diagram import Diagram
from .plate.model import ALL_PARAMS, Plate

log = logging.getLogger(__name__)

KINDS = ("diagram", "onset", "threshold", "shapes")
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
        m = re.fullmatch(r"([0-9.]*)\*?pi(?:/([0-9.]+))?", t)
        d = re.fullmatch(r"([-+0-9.eE]+)deg", t)
        try:
            if m:
                x = (float(m.group(1)) if m.group(1) else 1.0) * math.pi / (float(m.group(2)) if m.group(2) else 1.0)
            elif d:
                x = float(d.group(1)) * math.pi / 180
            else:
                x = float(t)
        except ValueError:
            raise SceneError(f"{where}: not a number or angle: {v!r}") from None
    else:
        raise SceneError(f"{where}: expected a number, got {v!r}")
    if not math.isfinite(x):
        raise SceneError(f"{where}: not finite: {v!r}")
    return x


def _plate(spec, where):
    if not isinstance(spec, dict):
        raise SceneError(f"{where}: plate must be a table")
    q = {k: value(v, f"{where}.{k}") for k, v in spec.items()}
    try:
        if "H_over_Hc" in q or "r" in q:
            unknown = set(q) - {"H_over_Hc", "r", "theta_e", "dtheta"}
            if unknown:
                raise SceneError(f"{where}: unknown keys {sorted(unknown)} beside H_over_Hc, r")
            return Plate.from_ratio(q["H_over_Hc"], q["r"], q["theta_e"], q.get("dtheta", 0.0))
        unknown = set(q) - {"T0", "S0", "theta_e", "dtheta"}
        if unknown:
            raise SceneError(f"{where}: unknown keys {sorted(unknown)}")
        return Plate(**q)
    except (KeyError, TypeError) as exc:
        raise SceneError(f"{where}: incomplete plate ({exc})") from None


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
    """Read and check a scene file."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SceneError(f"scene file {path!r} does not exist")
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML ({exc})") from None
    name = raw.get("name") or os.path.splitext(os.path.basename(path))[0]
    kind = raw.get("kind")
    if kind not in KINDS:
        raise SceneError(f"{path}: kind must be one of {KINDS}, got {kind!r}")
    sc = Scene(path, name, kind, raw.get("title", name), raw.get("figure", ""), raw, raw.get("plot", {}))
    if kind in ("diagram", "shapes"):
        traces = raw.get("trace")
        if not traces:
            raise SceneError(f"{path}: a {kind} scene needs [[trace]] tables")
        for i, t in enumerate(traces):
            unknown = set(t) - TRACE_KEYS
            if unknown:
                raise SceneError(f"{path}: trace {i}: unknown keys {sorted(unknown)}")
            if t.get("param") not in ALL_PARAMS:
                raise SceneError(f"{path}: trace {i}: param must be one of {ALL_PARAMS}, got {t.get('param')!r}")
            if ("plate" in t) == ("from" in t):
                raise SceneError(f"{path}: trace {i}: give exactly one of plate or from")
    if kind == "onset" and not raw.get("curve"):
        raise SceneError(f"{path}: an onset scene needs [[curve]] tables")
    return sc


# ---------------------------------------------------------------------------
# running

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
        kw = {k: opts[k] for k in ("switch", "depth", "tol", "basis", "N", "L", "eigen", "ds_max",
                                   "max_steps", "phi0_max") if k in opts}
        at = [value(v, where + ".at") for v in opts.get("at", [])]
        t0 = time.perf_counter()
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
                curve = trace_onset(plate, cv.get("param", "T0"), cv.get("along", "S0"),
                                    [value(v, where + ".stop") for v in cv["stop"]] if isinstance(cv["stop"], list)
                                    else value(cv["stop"], where + ".stop"),
                                    search_param=cv.get("search_param"), search_stop=value(cv["search_stop"], where),
                                    mode=int(m), param_range=(0.0, T_max), tol=cv.get("tol", 1e-10))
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
    """The three limiting threshold laws of MODEL.md: small angle, near pi, buckling mode n."""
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
        plate = Plate.from_ratio(value(spec["H_over_Hc"], where + ".H_over_Hc"), r, theta0)
        stop = [value(v, where + ".stop") for v in spec["stop"]]
        curve = trace_onset(plate, "H_over_Hc", "theta_e", stop, search_stop=value(spec["search_stop"], where),
                            mode=int(spec.get("mode", 1)), param_range=(0.05, 10.0), tol=spec.get("tol", 1e-10))
        curve.label = f"numeric, mode {spec.get('mode', 1)}"
        diag.curves.append(curve)
    return diag


def run_scene(path, progress=None):
    """Compute a scene into ``<name>.h5`` beside it and draw ``<name>.png``. Returns the Diagram."""
    from .plot import scene_figure
    sc = load_scene(path)
    t0 = time.perf_counter()
    if sc.kind in ("diagram", "shapes"):
        diag, _ = _run_traces(sc, progress)
    elif sc.kind == "onset":
        diag = _onset_scene(sc)
    else:
        diag = _threshold_scene(sc)
    diag.complete = True
    diag.meta["scene"] = sc.name
    diag.save(sc.archive)
    scene_figure(sc, diag, sc.png)
    log.info("scene %s: %.1f s", sc.name, time.perf_counter() - t0)
    return diag
