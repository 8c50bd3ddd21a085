"""Command line: ``elastobif trace | info | plot | scene | units``.

Each subcommand turns its flags into one library call. Errors in the input are
one line on stderr and exit code 2; only this module prints.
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

EXIT_USAGE = 2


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


def number_list(text):
    return [number(v) for v in str(text).split(",") if v.strip()]


def build_parser():
    p = _Parser(prog="elastobif", description="Continuation and bifurcations of the elastocapillary plate.")
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)

    t = sub.add_parser("trace", help="trace a bifurcation diagram into an HDF5 archive")
    t.add_argument("--param", required=True, help="continued parameter: T0, S0, theta_e or dtheta")
    t.add_argument("--stop", required=True, type=number, help="end value of the parameter")
    t.add_argument("--T0", type=number, default=None, help="bending strength (default 0)")
    t.add_argument("--S0", type=number, default=None, help="buckling strength (default 0)")
    t.add_argument("--theta-e", type=angle, default=None, help="contact angle, radians or e.g. 45deg (default pi/4)")
    t.add_argument("--dtheta", type=angle, default=None, help="hysteresis, radians or deg (default 0)")
    t.add_argument("--at", type=number_list, default=[], help="comma-separated values to store exactly")
    t.add_argument("--no-switch", action="store_true", help="do not follow branches from branch points")
    t.add_argument("--depth", type=integer, default=1, help="levels of branch switching (default 1)")
    t.add_argument("--basis", default="chebyshev", choices=["chebyshev", "legendre"])
    t.add_argument("--N", type=integer, default=None, help="polynomial degree (default: automatic)")
    t.add_argument("--L", type=number, default=None, help="domain length (default: automatic)")
    t.add_argument("--tol", type=number, default=1e-10)
    t.add_argument("--ds-max", type=number, default=None)
    t.add_argument("--max-steps", type=integer, default=2000)
    t.add_argument("--phi0-max", type=number, default=1.5)
    t.add_argument("--no-eigen", action="store_true", help="skip the stability computation")
    t.add_argument("--from", dest="from_", default=None, metavar="FILE:LABEL", help="restart from a stored point")
    t.add_argument("-o", "--output", required=True, help="archive to write (.h5)")
    t.add_argument("--plot", default=None, help="also draw the diagram to this PNG")
    t.add_argument("--quiet", action="store_true", help="no progress on stderr")

    i = sub.add_parser("info", help="table of the branches and special points of an archive")
    i.add_argument("file")

    g = sub.add_parser("plot", help="draw Phi(0) against the parameter")
    g.add_argument("file")
    g.add_argument("-o", "--output", required=True)

    s = sub.add_parser("scene", help="compute a scene file (branches/NAME.toml) into NAME.h5 and NAME.png")
    s.add_argument("files", nargs="+")
    s.add_argument("--quiet", action="store_true")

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
        if self.quiet:
            return
        now = time.perf_counter()
        if now - self.last > self.every:
            self.last = now
            text = (f"  branch {info['branch']:>3}  point {info['points']:>5}  "
                    f"{info['param']} = {info['value']:<14.8g} {now - self.t0:6.1f} s")
            sys.stderr.write(("\r" + text + " ") if self.tty else (text + "\n"))
            sys.stderr.flush()
            self.shown = True

    def done(self):
        if not self.quiet and self.shown and self.tty:
            sys.stderr.write("\r" + " " * 72 + "\r")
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


def cmd_trace(a, argv):
    import elastobif as eb
    from .archive import check_writable
    check_writable(a.output)
    if a.plot:
        check_writable(a.plot)
    if a.from_:
        path, label = split_from(a.from_)
        diag0 = eb.load(path)
        try:
            start = diag0.point(label)
        except KeyError as exc:
            raise UsageError(str(exc.args[0])) from None
        changes = {k: v for k, v in (("T0", a.T0), ("S0", a.S0), ("theta_e", a.theta_e), ("dtheta", a.dtheta))
                   if v is not None}
        if changes:
            raise UsageError("with --from, the parameters come from the stored point; drop "
                             + ", ".join("--" + k.replace("_", "-") for k in changes))
    else:
        start = eb.Plate(T0=a.T0 or 0.0, S0=a.S0 or 0.0,
                         theta_e=a.theta_e if a.theta_e is not None else math.pi / 4,
                         dtheta=a.dtheta or 0.0)
    if a.N is not None and a.N < 8:
        raise UsageError(f"--N must be at least 8, got {a.N}")
    prog = _Progress(a.quiet)
    t0 = time.perf_counter()
    try:
        diag = eb.trace(start, a.param, a.stop, at=a.at, switch=not a.no_switch, depth=a.depth, tol=a.tol,
                        basis=a.basis, N=a.N, L=a.L, eigen=not a.no_eigen, ds_max=a.ds_max,
                        max_steps=a.max_steps, phi0_max=a.phi0_max, archive=a.output, progress=prog,
                        command="elastobif " + " ".join(shlex.quote(v) for v in argv))
    finally:
        prog.done()
    dt = time.perf_counter() - t0
    if a.plot:
        from .plot import save_diagram_png
        save_diagram_png(diag, a.plot)
    if not a.quiet:
        n = sum(len(b) for b in diag.branches)
        b0 = diag.branches[0]
        print(f"{len(diag.branches)} branches, {n} points, {len(diag.special)} special points "
              f"in {dt:.2f} s ({b0.basis}, N = {b0.N}, L = {b0.L:g}) -> {a.output}")
        for s in diag.special:
            if s.kind != "AT":
                print(f"  {s.label:>5}  {s.kind}  {diag.branches[s.branch].param} = {s.value:.12g}  phi0 = {s.phi0:.6g}")
    return 0


def cmd_info(a):
    import elastobif as eb
    print(eb.load(a.file).table())
    return 0


def cmd_plot(a):
    import elastobif as eb
    from .archive import check_writable
    from .plot import save_diagram_png
    diag = eb.load(a.file)
    check_writable(a.output)
    if not diag.branches:
        raise UsageError(f"{a.file} holds no branches")
    save_diagram_png(diag, a.output)
    return 0


def cmd_scene(a):
    from .scenes import run_scene
    for path in a.files:
        t0 = time.perf_counter()
        diag = run_scene(path)
        if not a.quiet:
            n = sum(len(b) for b in diag.branches)
            print(f"{path}: {len(diag.branches)} branches, {n} points, {len(diag.curves)} curves, "
                  f"{len(diag.special)} special points in {time.perf_counter() - t0:.1f} s")
    return 0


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


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.WARNING, format="elastobif: %(message)s")
    try:
        a = build_parser().parse_args(argv)
        if a.version:
            from . import __version__
            print(__version__)
            return 0
        if a.command is None:
            raise UsageError("a command is required: trace, info or plot (see --help)")
        if a.command == "trace":
            if getattr(a, "quiet", False):
                logging.getLogger().setLevel(logging.ERROR)
            return cmd_trace(a, argv)
        if a.command == "info":
            return cmd_info(a)
        if a.command == "scene":
            if a.quiet:
                logging.getLogger().setLevel(logging.ERROR)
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
        return 1
    except KeyboardInterrupt:
        print("elastobif: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (elastobif info FILE | head): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
