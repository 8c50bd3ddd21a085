"""Command line: ``elastobif trace | sweep | info | plot | scene | units``.

Each subcommand turns its flags into one library call; only this module prints.
Exit codes (README, "Exit codes"): 0 done, 1 failed, 2 bad input (one line
``elastobif: error: ...`` on stderr), 3 finished with problems (``trace``,
``scene``: the problem lines and the verdict, last on stdout), 130 interrupted.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import re
import shlex
import sys
import time

#: exit codes (README, "Exit codes")
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_PROBLEMS = 3
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def angle(text):
    """A number in radians, or with a ``deg`` suffix in degrees."""
    t = str(text).strip().lower()
    m = re.fullmatch(r"(.+?)\s*(deg|°)", t)
    return number(m.group(1)) * math.pi / 180 if m else number(t)


def number(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def integer(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def build_parser():
    from .plot import Y_CHOICES
    p = _Parser(prog="elastobif", description="Continuation and bifurcations of the elastocapillary plate.")
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)

    t = sub.add_parser("trace", help="trace a bifurcation diagram into an HDF5 archive")
    t.add_argument("--problem", default=None, metavar="FILE.py:NAME",
                   help="your own problem: NAME is an elastobif.BVP in the Python file FILE.py, or a function "
                        "with no required arguments that returns one (default: the plate)")
    t.add_argument("--param", required=True,
                   help="continued parameter: T0, S0, theta_e, dtheta, H_over_Hc or r (with --problem: one of "
                        "its parameters)")
    t.add_argument("--stop", required=True,
                   help="end value of the parameter (an angle, e.g. 100deg, for theta_e and dtheta)")
    t.add_argument("--T0", type=number, default=None, help="bending strength (default 0)")
    t.add_argument("--S0", type=number, default=None, help="buckling strength (default 0)")
    t.add_argument("--H-over-Hc", type=number, default=None,
                   help="thickness H/Hc (with --r, instead of --T0 and --S0)")
    t.add_argument("--r", type=number, default=None, help="r = l_EG/l_gamma (with --H-over-Hc)")
    t.add_argument("--theta-e", type=angle, default=None, help="contact angle, radians or e.g. 45deg (default pi/4)")
    t.add_argument("--dtheta", type=angle, default=None, help="hysteresis, radians or deg (default 0)")
    t.add_argument("--at", default=None, help="comma-separated values to store exactly (angles for theta_e, dtheta)")
    t.add_argument("--no-switch", action="store_true", help="do not follow branches from branch points")
    t.add_argument("--depth", type=integer, default=1, help="levels of branch switching (default 1)")
    t.add_argument("--basis", default="chebyshev", choices=["chebyshev", "legendre"])
    t.add_argument("--N", type=integer, default=None, help="polynomial degree (default: automatic)")
    t.add_argument("--L", type=number, default=None, help="domain length (default: automatic)")
    t.add_argument("--tol", type=number, default=1e-10)
    t.add_argument("--ds-max", type=number, default=None)
    t.add_argument("--max-steps", type=integer, default=2000)
    t.add_argument("--phi0-max", type=number, default=None, help="largest |Phi(0)| of a branch (default 1.5)")
    t.add_argument("--dphi0-max", type=number, default=None, help="largest change of Phi(0) in one step (default 0.1)")
    t.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="with --problem: a parameter's start value (repeat for several)")
    t.add_argument("--monitor-max", type=number, default=None,
                   help="with --problem: a branch ends where |monitor| reaches this (default none)")
    t.add_argument("--bounds", default=None, metavar="LO,HI",
                   help="with --problem: the window of --param every branch stays in (default: from the start "
                        "to --stop, and as far again behind the start)")
    t.add_argument("--no-eigen", action="store_true",
                   help="skip the stability computation: no n_unstable on the points; steps are still split "
                        "until no two branch points share one (by the eigenvalues nearest zero, a fraction "
                        "of a full eigenvalue solve on large systems)")
    t.add_argument("--no-estimates", action="store_true",
                   help="skip the error bounds: by default, when a branch ends, a sample of its points is "
                        "solved again on a refined discretisation, every point gets a bound and the branch is "
                        "refined where one is above tol; without, a point's error is its tail estimate, which "
                        "can be below the true error (the plate; faster by a fifth on the paper's figures)")
    t.add_argument("--estimates", action="store_true",
                   help="the error bounds (the default; kept for commands written when they were not)")
    t.add_argument("--from", dest="from_", default=None, metavar="FILE:LABEL", help="restart from a stored point")
    t.add_argument("-o", "--output", default=None,
                   help="archive to write (.h5; required for the plate, optional with --problem)")
    t.add_argument("--plot", default=None, help="also draw the diagram to this image (.png, .pdf, .svg...)")
    t.add_argument("--quiet", action="store_true",
                   help="no progress line and no summary (warnings, problems and the verdict stay)")

    i = sub.add_parser("info", help="table of the branches and special points of an archive")
    i.add_argument("file")
    fmt = i.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true",
                     help="branches (every point, without profiles), special points and problems as JSON")
    fmt.add_argument("--csv", action="store_true", help="one CSV row per stored point")

    g = sub.add_parser("plot", help="draw Phi(0) (or --y) against the parameter, one or several archives")
    g.add_argument("files", nargs="+", metavar="file", help="archives (.h5), overlaid in one figure")
    g.add_argument("-o", "--output", required=True,
                   help="image to write; its extension gives the format (.png, .pdf, .svg...)")
    g.add_argument("--y", default="phi0", choices=list(Y_CHOICES),
                   help="what is drawn against the parameter: phi0 (Phi(0), default; a user problem's "
                        "monitor), max_phi (largest |Phi| of the profile), x_end (horizontal displacement x(L)), "
                        "n_unstable")
    g.add_argument("--shapes", default="", metavar="LABEL,...",
                   help="also draw the plate shapes x(z) of these points (BP1, b1:-1...; FILE:LABEL with "
                        "several archives); of a user problem's archive, every component against s")

    w = sub.add_parser("sweep", help="one trace at every point of a grid of the other parameters, into one archive")
    w.add_argument("--param", required=True, help="continued parameter: T0, S0, theta_e, dtheta, H_over_Hc or r")
    w.add_argument("--stop", required=True, help="end value of the parameter (an angle, e.g. 100deg, for the angles)")
    w.add_argument("--grid", action="append", default=[], metavar="NAME=START:STOP:COUNT|A,B,C",
                   help="a grid coordinate (theta_e, dtheta, T0, S0, H_over_Hc, r): START:STOP:COUNT is an "
                        "inclusive linear grid, A,B,C a list (angles in radians or with deg); repeat for more")
    w.add_argument("-o", "--output", required=True, help="the sweep's archive (.h5); rerun to finish a killed sweep")
    w.add_argument("--workers", type=integer, default=None,
                   help="local processes (default: every core; 1: serially in one process)")
    w.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the members on this Dask scheduler (start one with dask scheduler, dask worker)")
    w.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    w.add_argument("--unfold", action="store_true",
                   help="at dtheta != 0, also trace the branches disconnected from the primary one (from the "
                        "bent branches of the symmetric plate, continued in dtheta)")
    w.add_argument("--T0", type=number, default=None, help="bending strength (default 0)")
    w.add_argument("--S0", type=number, default=None, help="buckling strength (default 0)")
    w.add_argument("--H-over-Hc", type=number, default=None, help="thickness H/Hc (with --r)")
    w.add_argument("--r", type=number, default=None, help="r = l_EG/l_gamma (with --H-over-Hc)")
    w.add_argument("--theta-e", type=angle, default=None, help="contact angle (default pi/4)")
    w.add_argument("--dtheta", type=angle, default=None, help="hysteresis (default 0)")
    w.add_argument("--at", default=None, help="comma-separated values to store exactly")
    w.add_argument("--no-switch", action="store_true", help="do not follow branches from branch points")
    w.add_argument("--depth", type=integer, default=None, help="levels of branch switching (default 1)")
    w.add_argument("--basis", default=None, choices=["chebyshev", "legendre"])
    w.add_argument("--N", type=integer, default=None, help="polynomial degree (default: automatic)")
    w.add_argument("--L", type=number, default=None, help="domain length (default: automatic)")
    w.add_argument("--tol", type=number, default=None, help="Newton tolerance (default 1e-10)")
    w.add_argument("--ds-max", type=number, default=None)
    w.add_argument("--max-steps", type=integer, default=None)
    w.add_argument("--phi0-max", type=number, default=None, help="largest |Phi(0)| of a branch (default 1.5)")
    w.add_argument("--dphi0-max", type=number, default=None, help="largest change of Phi(0) in one step")
    w.add_argument("--no-eigen", action="store_true", help="skip the stability computation")
    w.add_argument("--no-estimates", action="store_true",
                   help="skip the error bounds of the members' points (see trace --no-estimates)")
    w.add_argument("--estimates", action="store_true",
                   help="the error bounds (the default; kept for commands written when they were not)")
    w.add_argument("--along", default=None,
                   help="make every member an onset curve: the straight plate's branch point in --param, "
                        "continued along this parameter to --stop (needs --search-stop)")
    w.add_argument("--search-stop", type=number, default=None,
                   help="with --along: where the search for the branch point in --param ends")

    s = sub.add_parser("scene", help="compute a scene file (branches/NAME.toml) into NAME.h5 and NAME.png")
    s.add_argument("files", nargs="+")
    s.add_argument("--quiet", action="store_true", help="no summary (warnings, problems and the verdict stay)")

    u = sub.add_parser("units", help="dimensionless numbers and lengths of a physical plate")
    u.add_argument("--H", required=True, help="thickness, e.g. 0.8mm")
    u.add_argument("--E", required=True, help="Young's modulus, e.g. 66kPa")
    u.add_argument("--rho", required=True, help="density, e.g. 1020 (kg/m3)")
    u.add_argument("--gamma", required=True, help="surface tension, e.g. 0.05 (N/m)")
    u.add_argument("--g", default="9.81", help="gravity (default 9.81 m/s2)")
    return p


class _Progress:
    """A progress line on stderr: redrawn in place on a terminal, otherwise a
    plain line every few seconds (logs stay readable)."""

    def __init__(self, quiet):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.every = 0.1 if self.tty else 5.0
        self.t0 = time.perf_counter()
        self.last = self.t0
        self.shown = False

    def __call__(self, info):
        _raise_if_interrupted()
        if self.quiet:
            return
        now = time.perf_counter()
        if now - self.last > self.every:
            self.last = now
            self.show(f"  branch {info['branch']:>3}  point {info['points']:>5}  "
                      f"{info['param']} = {info['value']:<14.8g} {now - self.t0:6.1f} s")

    def show(self, text):
        """Write ``text`` over the last line on a terminal, as a new line otherwise."""
        sys.stderr.write(("\r" + text + "  ") if self.tty else (text + "\n"))
        sys.stderr.flush()
        self.shown = True

    def done(self, clear="\r" + " " * 72 + "\r"):
        """End the progress line (on a terminal: ``clear`` it)."""
        if not self.quiet and self.shown and self.tty:
            sys.stderr.write(clear)
            sys.stderr.flush()


def split_from(text):
    """``FILE:LABEL`` -> (FILE, LABEL); the label may hold a colon (``b1:-1``), so the
    file is the shortest prefix that exists, else everything before the label."""
    parts = text.split(":")
    for i in range(1, len(parts)):
        path = ":".join(parts[:i])
        if os.path.isfile(path):
            label = ":".join(parts[i:])
            if not label:
                break
            return path, label
    m = re.fullmatch(r"(.+?):((?:b-?\d+:-?\d+)|[^:]+)", text)
    if not m:
        raise UsageError(f"--from must be FILE:LABEL, got {text!r}")
    return m.group(1), m.group(2)


ANGLES = ("theta_e", "dtheta")


def stored_point(text):
    """``(path, label, StartPoint)`` of ``--from FILE:LABEL``."""
    import elastobif as eb
    path, label = split_from(text)
    diag = eb.load(path)
    try:
        return path, label, diag.point(label)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None


def param_value(text, param, option):
    """The value of ``option`` for the continued ``param``: an angle (radians or ``deg``)
    for ``theta_e`` and ``dtheta``, a plain number for the others."""
    t = str(text).strip()
    try:
        if param in ANGLES:
            return angle(t)
        if re.search(r"(deg|°)\s*$", t, re.IGNORECASE):
            raise UsageError(f"{option} {text!r}: 'deg' is for the angles ({', '.join(ANGLES)}), "
                             f"not for --param {param}")
        return number(t)
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _start_plate(a):
    import elastobif as eb
    theta_e = a.theta_e if a.theta_e is not None else math.pi / 4
    dtheta = a.dtheta or 0.0
    ratio = {k: v for k, v in (("--H-over-Hc", a.H_over_Hc), ("--r", a.r)) if v is not None}
    if ratio:
        plate_opts = [k for k, v in (("--T0", a.T0), ("--S0", a.S0)) if v is not None]
        if plate_opts:
            raise UsageError(f"{' and '.join(ratio)} cannot be mixed with {' and '.join(plate_opts)}: "
                             "give the plate either as --T0, --S0 or as --H-over-Hc, --r")
        if len(ratio) == 1:
            missing = "--r" if "--H-over-Hc" in ratio else "--H-over-Hc"
            raise UsageError(f"{next(iter(ratio))} needs {missing} too")
        return eb.Plate.from_ratio(a.H_over_Hc, a.r, theta_e, dtheta)
    return eb.Plate(T0=a.T0 or 0.0, S0=a.S0 or 0.0, theta_e=theta_e, dtheta=dtheta)


#: options of ``trace`` that are the plate's (refused with --problem), by argparse dest
PLATE_ONLY = (("--T0", "T0"), ("--S0", "S0"), ("--theta-e", "theta_e"), ("--dtheta", "dtheta"),
              ("--H-over-Hc", "H_over_Hc"), ("--r", "r"), ("--L", "L"), ("--far", "far"),
              ("--phi0-max", "phi0_max"), ("--dphi0-max", "dphi0_max"), ("--estimates", "estimates"),
              ("--no-estimates", "no_estimates"))
#: options of ``trace`` that only a user problem takes
PROBLEM_ONLY = (("--set", "set"), ("--monitor-max", "monitor_max"), ("--bounds", "bounds"))


def _subcommand(name):
    """The parser of the subcommand ``name``."""
    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[name]
    raise KeyError(name)


def load_problem(spec):
    """``FILE.py:NAME`` -> the :class:`elastobif.BVP` named ``NAME`` in the Python file
    ``FILE.py`` (a BVP, or a function with no required arguments returning one).
    Every failure, the file's own exceptions included, is a one-line ``UsageError``."""
    import importlib.util
    import inspect
    from .core.problem import BVP
    path, sep, name = str(spec).rpartition(":")
    if not sep or not path or not name:
        raise UsageError(f"--problem must be FILE.py:NAME, got {spec!r}")
    if not os.path.isfile(path):
        raise UsageError(f"--problem: no file {path!r}")
    modname = "elastobif_problem_" + re.sub(r"\W", "_", os.path.splitext(os.path.basename(path))[0])
    try:
        spec_ = importlib.util.spec_from_file_location(modname, os.path.abspath(path))
        if spec_ is None or spec_.loader is None:
            raise UsageError(f"--problem: {path!r} is not a Python file")
        module = importlib.util.module_from_spec(spec_)
        # registered, as an import does (dataclasses and pickling look the module up)
        sys.modules[modname] = module
        # the file may import its neighbours, as it does when run as a script
        sys.path.insert(0, os.path.dirname(os.path.abspath(path)))
        try:
            spec_.loader.exec_module(module)
        finally:
            sys.path.pop(0)
    except UsageError:
        raise
    except (Exception, SystemExit) as exc:
        raise UsageError(f"--problem: importing {path!r} raised {type(exc).__name__}: {_one_line(exc)}") from None
    if not hasattr(module, name):
        found = [k for k, v in vars(module).items() if isinstance(v, BVP) or (
            inspect.isfunction(v) and v.__module__ == modname)]
        raise UsageError(f"--problem: {path!r} has no {name!r} (it defines: {', '.join(found) or 'nothing usable'})")
    obj = getattr(module, name)
    if isinstance(obj, BVP):
        return obj
    if not callable(obj):
        raise UsageError(f"--problem: {name!r} in {path!r} is of type {type(obj).__name__}, not an elastobif.BVP "
                         "or a function returning one")
    try:
        required = [q.name for q in inspect.signature(obj).parameters.values()
                    if q.default is q.empty and q.kind in (q.POSITIONAL_ONLY, q.POSITIONAL_OR_KEYWORD, q.KEYWORD_ONLY)]
    except (TypeError, ValueError):
        required = []
    if required:
        raise UsageError(f"--problem: {name}() in {path!r} has required arguments ({', '.join(required)}); "
                         "give a BVP or a function with no required arguments")
    try:
        prob = obj()
    except (Exception, SystemExit) as exc:
        raise UsageError(f"--problem: {name}() in {path!r} raised {type(exc).__name__}: {_one_line(exc)}") from None
    if not isinstance(prob, BVP):
        raise UsageError(f"--problem: {name}() in {path!r} returned an object of type {type(prob).__name__}, "
                         "not an elastobif.BVP")
    return prob


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return text[0] if text else "(no message)"


def _settings(items, prob):
    """``--set NAME=VALUE`` -> {name: value}, names checked against the problem's."""
    out = {}
    for item in items:
        name, sep, value = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--set must be NAME=VALUE, got {item!r}")
        if name not in prob.params:
            raise UsageError(f"--set: {name!r} is not a parameter of the problem {prob.name!r} "
                             f"({', '.join(prob.params)})")
        try:
            out[name] = number(value.strip())
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"--set {name}: {exc}") from None
    return out


def _numbers(text, option):
    parts = str(text).split(",")
    if any(not v.strip() for v in parts):
        raise UsageError(f"{option}: empty value in {text!r} (give comma-separated numbers)")
    try:
        return [number(v.strip()) for v in parts]
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _trace_problem(a, argv):
    """``trace --problem FILE.py:NAME``: :func:`elastobif.continuation` of a user problem."""
    import elastobif as eb
    from .archive import check_writable
    # given: not the option's default (an option another version may lack counts as absent)
    defaults = _subcommand("trace").parse_known_args(["--param", "x", "--stop", "0"])[0]
    given = [opt for opt, dest in PLATE_ONLY if getattr(a, dest, None) != getattr(defaults, dest, None)]
    if given:
        raise UsageError(f"{', '.join(given)} {'is an option' if len(given) == 1 else 'are options'} of the plate, "
                         "not of --problem (set the problem's parameters with --set NAME=VALUE)")
    prob = load_problem(a.problem)
    if a.param not in prob.params:
        raise UsageError(f"--param: {a.param!r} is not a parameter of the problem {prob.name!r} "
                         f"({', '.join(prob.params)})")
    if a.param in prob.free:
        raise UsageError(f"--param: {a.param!r} is a free parameter of {prob.name!r} (solved for): "
                         "it cannot be continued")
    try:
        stop = number(str(a.stop).strip())
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"--stop: {exc}") from None
    at = _numbers(a.at, "--at") if a.at is not None else []
    bounds = None
    if a.bounds is not None:
        bounds = _numbers(a.bounds, "--bounds")
        if len(bounds) != 2:
            raise UsageError(f"--bounds must be LO,HI (two numbers), got {a.bounds!r}")
    params = _settings(a.set, prob)
    if a.output is not None:
        check_writable(a.output)
    if a.plot:
        from .plot import image_format
        image_format(a.plot)
        check_writable(a.plot)
    if a.from_:
        if params:
            raise UsageError("with --from, the parameters come from the stored point; drop --set")
        path, label, start = stored_point(a.from_)
        if start.plate is not None:
            raise UsageError(f"--from: {label} in {path} is a point of the plate, not of the problem {prob.name!r}")
        if start.problem_name != prob.name:
            raise UsageError(f"--from: {label} in {path} is a point of the problem {start.problem_name!r}, "
                             f"not of {prob.name!r}")
    else:
        start = prob
    if a.N is not None and a.N < 8:
        raise UsageError(f"--N must be at least 8, got {a.N}")
    prog = _Progress(a.quiet)
    t0 = time.perf_counter()
    try:
        diag = eb.continuation(start, a.param, stop, params=params or None, at=at, switch=not a.no_switch,
                               depth=a.depth, tol=a.tol, basis=a.basis, N=a.N, eigen=False if a.no_eigen else None,
                               ds_max=a.ds_max, max_steps=a.max_steps, monitor_max=a.monitor_max, bounds=bounds,
                               archive=a.output, progress=prog, problem=prob,
                               command="elastobif " + " ".join(shlex.quote(v) for v in argv))
    finally:
        prog.done()
    return finish_trace(a, diag, time.perf_counter() - t0, f"{prob.name}: ",
                        f"N = {diag.branches[0].N}", a.output or "no archive (no -o)")


def cmd_trace(a, argv):
    import elastobif as eb
    from .archive import check_writable
    if a.problem is not None:
        return _trace_problem(a, argv)
    given = [opt for opt, dest in PROBLEM_ONLY if getattr(a, dest) not in (None, [])]
    if given:
        raise UsageError(f"{', '.join(given)} {'is an option' if len(given) == 1 else 'are options'} of "
                         "--problem FILE.py:NAME, not of the plate")
    if a.output is None:
        raise UsageError("the following arguments are required: -o/--output")
    if a.no_estimates and a.estimates:
        raise UsageError("--estimates and --no-estimates contradict each other")
    stop = param_value(a.stop, a.param, "--stop")
    at = []
    if a.at is not None:
        parts = str(a.at).split(",")
        if any(not v.strip() for v in parts):
            raise UsageError(f"--at: empty value in {a.at!r} (give comma-separated numbers, e.g. 3.5,4)")
        at = [param_value(v, a.param, "--at") for v in parts]
    check_writable(a.output)
    if a.plot:
        from .plot import image_format
        image_format(a.plot)
        check_writable(a.plot)
    if a.from_:
        path, label, start = stored_point(a.from_)
        if start.plate is None:
            raise UsageError(f"--from: {label} in {path} is a point of the problem {start.problem_name!r}: "
                             "give --problem FILE.py:NAME too")
        changes = {k: v for k, v in (("T0", a.T0), ("S0", a.S0), ("theta_e", a.theta_e), ("dtheta", a.dtheta),
                                     ("H_over_Hc", a.H_over_Hc), ("r", a.r)) if v is not None}
        if changes:
            raise UsageError("with --from, the parameters come from the stored point; drop "
                             + ", ".join("--" + k.replace("_", "-") for k in changes))
    else:
        start = _start_plate(a)
    if a.N is not None and a.N < 8:
        raise UsageError(f"--N must be at least 8, got {a.N}")
    prog = _Progress(a.quiet)
    t0 = time.perf_counter()
    try:
        diag = eb.trace(start, a.param, stop, at=at, switch=not a.no_switch, depth=a.depth, tol=a.tol,
                        basis=a.basis, N=a.N, L=a.L, eigen=not a.no_eigen, ds_max=a.ds_max,
                        max_steps=a.max_steps, phi0_max=1.5 if a.phi0_max is None else a.phi0_max,
                        dphi0_max=0.1 if a.dphi0_max is None else a.dphi0_max,
                        estimates=not a.no_estimates, archive=a.output, progress=prog,
                        command="elastobif " + " ".join(shlex.quote(v) for v in argv))
    finally:
        prog.done()
    b0 = diag.branches[0]
    return finish_trace(a, diag, time.perf_counter() - t0, "", f"N = {b0.N}, L = {b0.L:g}", a.output)


def finish_trace(a, diag, dt, prefix, resolution, output):
    """A trace's figure (``--plot``), its summary (unless ``--quiet``) and the verdict;
    the exit code."""
    if a.plot:
        from .plot import save_diagram_png
        save_diagram_png(diag, a.plot)
    if not a.quiet:
        n = sum(len(b) for b in diag.branches)
        print(f"{prefix}{len(diag.branches)} branches, {n} points, {len(diag.special)} special points "
              f"in {dt:.2f} s ({diag.branches[0].basis}, {resolution}) -> {output}")
        for s in diag.special:
            if s.kind != "AT":
                b = diag.branches[s.branch]
                print(f"  {s.label:>5}  {s.kind}  {b.param} = {s.value:.12g}  {b.monitor} = {s.phi0:.6g}")
        if a.plot:
            print(f"figure -> {a.plot}")
    return report_problems(diag.problems())


def verdict(problems):
    """The last line of ``trace`` and ``scene``: all is well, or how many problems and which."""
    if not problems:
        return "ok: every branch reached its end, every point resolved to tol"
    shown = problems if len(problems) <= 3 else problems[:3] + [f"and {len(problems) - 3} more (listed above)"]
    return f"WARNING: {len(problems)} problem{'s' if len(problems) > 1 else ''}: " + "; ".join(shown)


def report_problems(problems):
    """Print the problem lines and the verdict (also with --quiet); return the exit code."""
    for line in problems:
        print(f"  problem: {line}")
    print(verdict(problems))
    sys.stdout.flush()
    return EXIT_PROBLEMS if problems else EXIT_OK


def grid_axis(text):
    """``NAME=START:STOP:COUNT`` (inclusive linear grid) or ``NAME=A,B,C`` -> (NAME, values)."""
    import numpy as np
    name, eq, spec = str(text).partition("=")
    name = name.strip().replace("-", "_")
    if not eq or not name:
        raise UsageError(f"--grid must be NAME=START:STOP:COUNT or NAME=A,B,C, got {text!r}")
    conv = angle if name in ANGLES else number
    spec = spec.strip()
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise UsageError(f"--grid {name}: START:STOP:COUNT has three parts, got {spec!r}")
            count = integer(parts[2])
            if count < 1:
                raise UsageError(f"--grid {name}: the grid is empty (COUNT = {count})")
            return name, list(np.linspace(conv(parts[0]), conv(parts[1]), count))
        items = [v.strip() for v in spec.split(",")]
        if not spec or any(not v for v in items):
            raise UsageError(f"--grid {name}: the grid is empty or has an empty value ({spec!r})")
        return name, [conv(v) for v in items]
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"--grid {name}: {exc}") from None


class _SweepProgress(_Progress):
    """The sweep's progress bar on stderr: done, running, failed and the time left;
    redrawn in place on a terminal, otherwise a line per commit (at most one a second)."""

    def __init__(self, quiet):
        super().__init__(quiet)
        self.last = 0.0
        self.final = False

    def __call__(self, info):
        _raise_if_interrupted()
        if self.quiet:
            return
        now = time.perf_counter()
        final = info["done"] == info["total"]
        if not final and now - self.last < (0.1 if self.tty else 1.0):
            return
        if final and self.shown and self.final:
            return
        self.last, self.final = now, final
        n, tot = info["done"], info["total"]
        width = 24
        fill = int(width * n / tot) if tot else width
        eta = info["eta"]
        left = "--" if eta is None else (f"{eta:.0f} s" if eta < 100 else f"{eta / 60:.1f} min")
        self.show(f"  [{'#' * fill}{'.' * (width - fill)}] {n}/{tot} done, {info['running']} running, "
                  f"{info['failed']} failed, {info['elapsed']:.1f} s, about {left} left")

    def done(self):
        super().done(clear="\n")


def _sweep_start(a):
    q = {}
    for key in ("T0", "S0", "H_over_Hc", "r", "theta_e", "dtheta"):
        v = getattr(a, key)
        if v is not None:
            q[key] = v
    return q


def cmd_sweep(a, argv):
    import elastobif as eb
    from .archive import check_writable
    if not a.grid:
        raise UsageError("the grid is empty: give at least one --grid NAME=START:STOP:COUNT or NAME=A,B,C")
    grid = {}
    for text in a.grid:
        name, values = grid_axis(text)
        if name in grid:
            raise UsageError(f"--grid {name} is given twice")
        grid[name] = values
    stop = param_value(a.stop, a.param, "--stop")
    opts = {}
    if a.at is not None:
        parts = str(a.at).split(",")
        if any(not v.strip() for v in parts):
            raise UsageError(f"--at: empty value in {a.at!r}")
        opts["at"] = [param_value(v, a.param, "--at") for v in parts]
    for key in ("depth", "basis", "N", "L", "tol", "ds_max", "max_steps", "phi0_max", "dphi0_max"):
        if getattr(a, key) is not None:
            opts[key] = getattr(a, key)
    if a.no_switch:
        opts["switch"] = False
    if a.no_eigen:
        opts["eigen"] = False
    if a.no_estimates and a.estimates:
        raise UsageError("--estimates and --no-estimates contradict each other")
    if a.no_estimates:
        opts["estimates"] = False
    if a.workers is not None and a.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {a.workers}")
    if a.workers is not None and a.scheduler:
        raise UsageError("give --workers or --scheduler, not both (a Dask cluster has its own workers)")
    onset = None
    if a.along is not None or a.search_stop is not None:
        if a.along is None or a.search_stop is None:
            raise UsageError("--along and --search-stop go together (an onset curve per member)")
        stop = param_value(a.stop, a.along, "--stop")
        bad = [k for k in opts if k not in ("tol", "basis", "N", "L", "ds_max", "max_steps")]
        if bad:
            flag = {"eigen": "no-eigen", "estimates": "no-estimates", "switch": "no-switch"}.get(bad[0], bad[0])
            raise UsageError(f"--{flag.replace('_', '-')} is an option of a trace, not of an onset curve")
        onset = {"along": a.along, "search_stop": a.search_stop, **opts}
        opts = {}
    check_writable(a.output)
    # every grid point is checked before anything is written
    from .sweep import make_job
    make_job(_sweep_start(a), a.param, stop, grid, opts, onset, a.unfold)
    client = None
    if a.scheduler:
        client = _dask_client(a.scheduler)
    prog = _SweepProgress(a.quiet)
    try:
        sw = eb.sweep(_sweep_start(a), a.param, stop, grid=grid, workers=a.workers, client=client,
                      archive=a.output, progress=prog, onset=onset, unfold=a.unfold,
                      command="elastobif " + " ".join(shlex.quote(v) for v in argv), **opts)
    finally:
        prog.done()
        if client is not None:
            client.close()
    st = sw.stats
    if not a.quiet:
        where = f"on {st['workers']} {'Dask workers' if st['engine'] == 'dask' else 'processes'}" \
            if st["engine"] != "serial" else "serially"
        skipped = f" ({st['skipped']} already in the archive)" if st["skipped"] else ""
        if st["computed"]:
            print(f"{st['computed']} members computed{skipped} {where} in {st['wall']:.2f} s: "
                  f"{st['members_per_second']:.3g} members/s, {st['seconds_per_member']:.3g} s per member "
                  f"-> {a.output}")
        else:
            print(f"nothing to compute: all {st['skipped']} members are in {a.output}")
    return report_problems(sw.problems())


def _dask_client(address):
    """A ``dask.distributed.Client`` on ``address``; a UsageError if it cannot be reached."""
    try:
        from distributed import Client
    except ImportError:
        raise UsageError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    try:
        return Client(address, timeout=5, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise UsageError(f"cannot reach the Dask scheduler at {address}: {text}") from None


def cmd_info(a):
    import elastobif as eb
    diag = eb.load(a.file)
    if isinstance(diag, eb.Sweep):
        return _info_sweep(a, diag)
    if a.json:
        import json
        print(json.dumps(diag.summary(), indent=1, allow_nan=False))
        return EXIT_OK
    if a.csv:
        import csv
        w = csv.writer(sys.stdout, lineterminator="\n")
        w.writerow(diag.POINT_COLUMNS)
        w.writerows(diag.point_rows())  # floats as repr: they read back exactly
        return EXIT_OK
    return _show_table(diag)


def _show_table(obj):
    """Print the table of a diagram or sweep, then its problems. ``info`` read the
    archive as asked: its problems are shown, not an exit status."""
    print(obj.table())
    problems = obj.problems()
    if problems:
        print()
    report_problems(problems)
    return EXIT_OK


def _info_sweep(a, sw):
    """``elastobif info`` of a sweep archive: the job, grid, members and special points
    (``--json``: the same as data; ``--csv``: one row per member)."""
    if a.json:
        import json
        pts = sw.meta.get("points", {})
        out = {"complete": sw.complete, "job": sw.job, "n_members": sw.n_members,
               "members": [{"index": m.index, "coords": m.coords, "status": m.status, "error": m.error,
                            "seconds": m.seconds} for m in sw.members],
               "special": {k: [v if not hasattr(v, "item") else v.item() for v in col] for k, col in pts.items()},
               "problems": sw.problems()}
        print(json.dumps(out, indent=1, default=float))
        return EXIT_OK
    if a.csv:
        import csv
        w = csv.writer(sys.stdout, lineterminator="\n")
        names = list(sw.grid)
        w.writerow(["member", *names, "status", "seconds", "error"])
        for m in sw.members:
            w.writerow([m.index, *(m.coords[k] for k in names), m.status, m.seconds, m.error])
        return EXIT_OK
    return _show_table(sw)


def _shape_picks(text, files, diags):
    """``--shapes`` -> [(archive index, label)]: ``LABEL`` is looked up in the archives in
    order, ``FILE:LABEL`` in that archive only."""
    picks = []
    for item in (v.strip() for v in text.split(",")):
        if not item:
            continue
        where = [k for k, f in enumerate(files) if item.startswith(f + ":")]
        if where:
            k = where[0]
            label = item[len(files[k]) + 1:]
            cands = [k]
        else:
            label, cands = item, range(len(files))
        for k in cands:
            try:
                diags[k].point(label)
            except KeyError:
                continue
            picks.append((k, label))
            break
        else:
            raise UsageError(f"--shapes: no point {label!r} in {', '.join(files[k] for k in cands)}")
    return picks


def cmd_plot(a):
    import elastobif as eb
    from .archive import check_writable
    from .plot import diagram_figure, image_format, save_figure
    image_format(a.output)
    diags = [eb.load(f) for f in a.files]
    check_writable(a.output)
    if any(isinstance(d, eb.Sweep) for d in diags):
        from .plot import phasemap_figure
        if len(diags) > 1:
            raise UsageError("a sweep archive is drawn alone (its phase map): give one file")
        if a.shapes or a.y != "phi0":
            raise UsageError("--shapes and --y are for diagrams; a sweep archive is drawn as its phase map")
        print(save_figure(phasemap_figure(diags[0]), a.output))
        return EXIT_OK
    for f, d in zip(a.files, diags):
        if not d.branches:
            raise UsageError(f"{f} holds no branches")
    shapes = _shape_picks(a.shapes, a.files, diags)
    names = [os.path.splitext(os.path.basename(f))[0] for f in a.files]
    print(save_figure(diagram_figure(diags, names, y=a.y, shapes=shapes), a.output))
    return EXIT_OK


def cmd_scene(a):
    from .scenes import run_scene
    problems = []
    for path in a.files:
        t0 = time.perf_counter()
        diag = run_scene(path)
        if hasattr(diag, "members"):
            # a phasemap scene: a sweep
            if not a.quiet:
                print(f"{path}: {len(diag.members)} members, {len(diag.failed)} failed, "
                      f"in {time.perf_counter() - t0:.1f} s")
            prefix = f"{path}: " if len(a.files) > 1 else ""
            problems.extend(prefix + line for line in diag.problems())
            continue
        if not a.quiet:
            n = sum(len(b) for b in diag.branches)
            print(f"{path}: {len(diag.branches)} branches, {n} points, {len(diag.curves)} curves, "
                  f"{len(diag.special)} special points in {time.perf_counter() - t0:.1f} s")
        prefix = f"{path}: " if len(a.files) > 1 else ""
        problems.extend(prefix + line for line in diag.problems())
    return report_problems(problems)


def cmd_units(a):
    from .plate.units import lengths, quantity
    H = quantity(a.H, "H")
    ls = lengths(H, quantity(a.E, "E"), quantity(a.rho, "rho"), quantity(a.gamma, "gamma"), quantity(a.g, "g"))
    print(f"T0      = {ls.T0:.6g}")
    print(f"S0      = {ls.S0:.6g}")
    print(f"l_chi   = {ls.l_chi * 1e3:.6g} mm")
    print(f"l_EC    = {ls.l_EC * 1e3:.6g} mm")
    print(f"l_gamma = {ls.l_gamma * 1e3:.6g} mm")
    print(f"l_EG    = {ls.l_EG:.6g} m")
    print(f"Hc      = {ls.Hc * 1e3:.6g} mm")
    print(f"r       = {ls.r:.6g}")
    print(f"H/Hc    = {H / ls.Hc:.6g}")
    return 0


class _StderrHandler(logging.StreamHandler):
    """Log records on the current ``sys.stderr`` (looked up at each record, so that a
    replaced stderr, as under pytest's capsys, receives them)."""

    def emit(self, record):
        self.setStream(sys.stderr)
        super().emit(record)


class _Formatter(logging.Formatter):
    def format(self, record):
        msg = record.getMessage()
        return f"elastobif: {record.levelname.lower()}: {msg}" if record.levelno >= logging.WARNING \
            else f"elastobif: {msg}"


def _logging_on():
    """Library warnings (and worse) on stderr, whatever --quiet says: --quiet hides the
    progress line and the summary, never a warning. Returns what to undo."""
    logger = logging.getLogger("elastobif")
    handler = _StderrHandler()
    handler.setFormatter(_Formatter())
    handler.setLevel(logging.WARNING)
    saved = (logger.level, logger.propagate)
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    logger.propagate = False
    return logger, handler, saved


def _logging_off(state):
    logger, handler, (level, propagate) = state
    logger.removeHandler(handler)
    logger.setLevel(level)
    logger.propagate = propagate


def value_options(parser):
    """Option strings, of the parser and its subcommands, that take a value."""
    out = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sp in action.choices.values():
                out |= value_options(sp)
        elif action.option_strings and action.nargs != 0:
            out.update(action.option_strings)
    return out


def join_negative_values(argv, parser):
    """``["--H", "-0.8mm"]`` -> ``["--H=-0.8mm"]`` (``-o -x`` -> ``-o-x``): argparse takes a
    value that starts with ``-`` for an option and refuses it ("expected one argument");
    joined, it reaches the value's own parser, whose error says what is wrong with it.
    A following word that is itself an option (or an abbreviation of one) is left alone."""
    takes = value_options(parser)
    known = {o for o in _all_options(parser)}
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if tok in takes and nxt is not None and nxt.startswith("-") and nxt != "-" \
                and not _is_option(nxt, known):
            out.append(f"{tok}={nxt}" if tok.startswith("--") else f"{tok}{nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _all_options(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sp in action.choices.values():
                yield from _all_options(sp)
        else:
            yield from action.option_strings


def _is_option(word, known):
    name = word.split("=", 1)[0]
    if name in known:
        return True
    # argparse accepts unique prefixes of long options
    return name.startswith("--") and len(name) > 2 and any(o.startswith(name) for o in known)


#: set by the CLI's SIGINT handler: a KeyboardInterrupt raised where Python swallows it
#: (a weakref callback during garbage collection prints "Exception ignored" and goes
#: on) is raised again at the next progress call, between two points
_INTERRUPTED = [False]


def _on_sigint(signum, frame):
    _INTERRUPTED[0] = True
    raise KeyboardInterrupt


def _raise_if_interrupted():
    if _INTERRUPTED[0]:
        raise KeyboardInterrupt


def main(argv=None):
    import signal
    import threading
    argv = list(sys.argv[1:] if argv is None else argv)
    state = _logging_on()
    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, _on_sigint)
    _INTERRUPTED[0] = False
    try:
        code = _main(argv)
        if _INTERRUPTED[0] and code != EXIT_INTERRUPTED:
            # interrupted, and the KeyboardInterrupt swallowed after the last progress call
            print("elastobif: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        return code
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
        _logging_off(state)


def _main(argv):
    try:
        parser = build_parser()
        a = parser.parse_args(join_negative_values(argv, parser))
        if a.version:
            from . import __version__
            print(__version__)
            return 0
        if a.command is None:
            raise UsageError("a command is required: trace, info or plot (see --help)")
        if a.command == "trace":
            return cmd_trace(a, argv)
        if a.command == "sweep":
            return cmd_sweep(a, argv)
        if a.command == "info":
            return cmd_info(a)
        if a.command == "scene":
            return cmd_scene(a)
        if a.command == "units":
            return cmd_units(a)
        return cmd_plot(a)
    except UsageError as exc:
        print(f"elastobif: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, KeyError) as exc:
        msg = exc.args[0] if exc.args else type(exc).__name__
        print(f"elastobif: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:
        print(f"elastobif: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("elastobif: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (elastobif info FILE | head): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
