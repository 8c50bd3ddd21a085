"""Fuzzing the public entry points with hypothesis (derandomized: the same
examples on every run).

``eb.Plate`` and ``eb.trace`` get parameters and options that include
non-numbers, NaN, infinities, negative or fractional N, empty windows and huge
values. Every call must either return a diagram whose stored points are all
finite and re-solve below tol (beyond the rounding level of each residual row,
which for T0 = 1e6 exceeds 1e-10 by itself), or raise ValueError or RuntimeError with a
one-line message. The command line gets the same treatment as strings: exit 0,
or exit 2 with one line on stderr and no traceback.
"""

import math
import time

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import elastobif as eb

from _cli import run_cli, stderr_lines
from _stress import assert_finite, assert_points_solve, one_line

SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])

WEIRD = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-308, -0.0, True, None, "1.0", 1j, [1.0]]


def _num(good):
    """Mostly sensible values, sometimes weird ones."""
    return st.one_of(st.sampled_from(good), st.sampled_from(good), st.sampled_from(good),
                     st.sampled_from(WEIRD), st.floats(allow_nan=True, allow_infinity=True, width=64))


PLATE_ANY = st.fixed_dictionaries({
    "T0": _num([0.0, 0.25, 1.0, 3.0, 6.0, -1.0, 1e6]),
    "S0": _num([0.0, 1.0, 10.0, 100.0, -2.0, 1e5]),
    "theta_e": _num([0.02, 0.7853981633974483, 1.5707963267948966, 2.0943951023931953, 3.12, 0.0,
                     math.pi, 4.0, -0.5]),
    "dtheta": _num([0.0, 0.0, 0.1, -0.1, 0.2, 3.0, -7.0]),
})
PLATE_VALID = st.fixed_dictionaries({
    "T0": st.sampled_from([0.0, 0.25, 1.0, 3.0, 6.0, 1e6]),
    "S0": st.sampled_from([0.0, 1.0, 10.0, 100.0, 1e5]),
    "theta_e": st.sampled_from([0.02, 0.7853981633974483, 1.5707963267948966, 2.0943951023931953, 3.12]),
    "dtheta": st.sampled_from([0.0, 0.0, 0.02, -0.02, 0.039]),   # |dtheta|/2 < 0.02: always valid
})
PLATE = st.one_of(PLATE_VALID, PLATE_ANY)

OPTIONS_VALID = st.fixed_dictionaries({
    "param": st.sampled_from(["T0", "S0", "theta_e", "dtheta", "H_over_Hc", "r"]),
    "stop": st.sampled_from([0.0, 0.05, 0.5, 1.0, 2.0, 6.0, 1e9, 1e300]),
    "N": st.sampled_from([None, None, 8, 16, 24]),
    "L": st.sampled_from([None, None, 0.5, 4.0, 1e6]),
    "tol": st.sampled_from([1e-10, 1e-8, 1e-6, 1e-14]),
    "ds_max": st.sampled_from([None, None, 1e-3, 0.05, 1.0, 1e300]),
    "ds_min": st.sampled_from([1e-9, 1e-6]),
    "max_steps": st.sampled_from([1, 3, 10, 25]),
    "phi0_max": st.sampled_from([1.5, 0.05, 1.2]),
    "at": st.sampled_from([(), (0.5,), (1.0, 2.0)]),
    "basis": st.sampled_from(["chebyshev", "legendre"]),
    "depth": st.sampled_from([0, 1]),
    "switch": st.booleans(),
    "eigen": st.sampled_from([False, False, True]),
})

OPTIONS_ANY = st.fixed_dictionaries({
    "param": st.sampled_from(["T0", "S0", "theta_e", "dtheta", "H_over_Hc", "r", "t0", "", None, 3]),
    "stop": _num([0.0, 0.5, 1.0, 2.0, 6.0, 0.3, -1.0, 1e9, 1e300]),
    "N": st.sampled_from([None, None, None, -4, 0, 7, 8, 9, 16, 24.0, 24.5, 1001, 10**9, "32", math.nan]),
    "L": st.sampled_from([None, None, None, -1.0, 0.0, 1e-3, 0.5, 4.0, 1e6, math.inf, math.nan, "4"]),
    "tol": st.sampled_from([1e-10, 1e-8, 1e-6, 1e-3, 0.0, -1e-8, 1e-15, 1e-2, 0.5, math.nan, "1e-8"]),
    "ds_max": st.sampled_from([None, None, 1e-3, 0.05, 1.0, 1e300, 0.0, -0.1, math.inf, math.nan]),
    "ds_min": st.sampled_from([1e-9, 1e-9, 1e-6, 0.0, -1.0, math.nan]),
    "max_steps": st.sampled_from([1, 3, 10, 25, 0, -5, 2.5, "10"]),
    "phi0_max": st.sampled_from([1.5, 1.5, 0.05, 1.2, 1.5707963267948966, 2.0, -1.0, math.nan]),
    "at": st.sampled_from([(), (), (0.5,), (1.0, 2.0), (math.nan,), (1e300,), ("x",)]),
    "basis": st.sampled_from(["chebyshev", "legendre", "fourier"]),
    "depth": st.sampled_from([0, 1, 1, -1, 1.5]),
    "switch": st.booleans(),
    "eigen": st.sampled_from([False, False, True]),
})


def _valid_number(v):
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _start_value(plate, param):
    try:
        return float(getattr(plate, param))
    except (AttributeError, TypeError, ValueError):
        return None


@settings(max_examples=40, **SETTINGS)
@given(data=st.data())
def test_trace_returns_solutions_or_raises_cleanly(data):
    # three in four examples from the physical range (one_of's choice is skewed), the rest anything
    weird_plate = data.draw(st.integers(0, 3), label="weird plate") == 3
    plate = data.draw(PLATE_ANY if weird_plate else PLATE_VALID, label="plate")
    try:
        start = eb.Plate(**plate)
    except ValueError as exc:
        event("Plate refused")
        assert one_line(exc), repr(exc)
        return
    weird_opts = data.draw(st.integers(0, 2), label="weird options") == 2
    opts = dict(data.draw(OPTIONS_ANY if weird_opts else OPTIONS_VALID, label="options"))
    # mostly a stop that lies at a sensible distance from the start value
    v0 = _start_value(start, opts["param"]) if isinstance(opts["param"], str) else None
    if v0 is not None and data.draw(st.booleans(), label="relative stop"):
        delta = data.draw(st.sampled_from([0.05, 0.5, 1.0, 3.0, -0.05, -0.5, 1e6]), label="delta")
        opts["stop"] = v0 + delta
    event("trace called")
    t = time.perf_counter()
    try:
        diag = eb.trace(start, **opts)
    except (ValueError, RuntimeError) as exc:
        event(f"trace raised {type(exc).__name__}: {str(exc)[:30]}")
        assert one_line(exc), f"message on several lines: {exc!r}"
        assert str(exc).strip(), "empty message"
        return
    elapsed = time.perf_counter() - t
    event("trace returned")
    assert elapsed < 120, f"one trace took {elapsed:.0f} s"
    assert diag.branches and len(diag.branches[0]) >= 1
    assert_finite(diag, eigen=bool(opts["eigen"]))
    assert_points_solve(diag, floor=True)
    for s in diag.special:
        assert diag.branches[s.branch].kinds[s.index] == s.kind
    b0 = diag.branches[0]
    assert b0.values[0] == getattr(start, opts["param"])


@settings(max_examples=30, **SETTINGS)
@given(plate=PLATE)
def test_plate_accepts_exactly_the_physical_range(plate):
    valid = all(_valid_number(v) for v in plate.values())
    if valid:
        T0, S0, th, dth = (float(plate[k]) for k in ("T0", "S0", "theta_e", "dtheta"))
        valid = T0 >= 0 and S0 >= 0 and 0 < th < math.pi and 0 < th - dth / 2 < math.pi \
            and 0 < th + dth / 2 < math.pi
    try:
        p = eb.Plate(**plate)
    except ValueError as exc:
        assert not valid, f"refused {plate}: {exc}"
        assert one_line(exc)
        return
    except Exception as exc:  # noqa: BLE001 - anything else is the bug being looked for
        pytest.fail(f"Plate({plate}) raised {type(exc).__name__}: {exc}")
    assert valid, f"accepted {plate} -> {p}"
    assert all(isinstance(getattr(p, k), float) for k in ("T0", "S0", "theta_e", "dtheta"))


# --- the command line --------------------------------------------------------------

#: flag -> (valid values, invalid values); "" leaves the flag out
CLI_FLAGS = {
    "--param": (["T0", "S0", "theta_e", "dtheta"], ["foo", "H_over_Hc", "t0"]),
    "--stop": (["0.5", "1", "2", "6"], ["nan", "inf", "-3", "1e400", "abc", "", "0x10"]),
    "--T0": (["", "0.25", "3"], ["-1", "nan", "1e308"]),
    "--S0": (["", "1", "10"], ["-5", "inf", "ten"]),
    "--theta-e": (["", "45deg", "2.0943951023931953"], ["0", "180deg", "4", "pi", "nandeg"]),
    "--dtheta": (["", "0", "0.05", "-1deg"], ["-0.1e3", "3", "x"]),
    "--N": (["", "", "16", "24"], ["4", "0", "-3", "1.5", "2000", "x"]),
    "--L": (["", "", "4", "6"], ["0", "-2", "nan"]),
    "--tol": (["", "1e-8", "1e-6"], ["0", "-1", "1", "1e-20"]),
    "--ds-max": (["", "0.05", "1"], ["0", "-1", "inf"]),
    "--phi0-max": (["", "1.2"], ["2", "0", "1.5708"]),
    "--at": (["", "0.5", "1,2"], ["a,b", "nan", ",,"]),
    "--basis": (["", "legendre"], ["fourier"]),
    "--depth": (["", "0", "2"], ["-1", "one"]),
    "--max-steps": (["5", "20"], ["0", "-2", "2.5"]),
}
SWITCHES = [[], ["--no-switch"], ["--no-eigen"], ["--no-switch", "--no-eigen"]]


@st.composite
def cli_args(draw):
    """Either every flag from its valid values, or each flag from all of them. (No
    ``label=`` here: a composite's ``draw`` takes none since hypothesis 6.177.)"""
    weird = draw(st.integers(0, 1)) == 1
    args = []
    for flag, (good, bad) in CLI_FLAGS.items():
        v = draw(st.sampled_from(good + bad if weird else good))
        if v != "" or flag == "--stop":
            args += [flag, v]
    return args + draw(st.sampled_from(SWITCHES))


@settings(max_examples=10, **SETTINGS)
@given(argv=cli_args())
def test_cli_exits_cleanly(argv, tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    args = ["trace", *argv, "-o", "out.h5", "--quiet"]
    p = run_cli(args, d, timeout=300)
    event(f"exit {p.returncode}")
    assert "Traceback" not in p.stderr, p.stderr
    # 3: finished, with problems (early ends, flagged points) named on stdout
    assert p.returncode in (0, 2, 3), f"exit {p.returncode} for {args}: {p.stderr}"
    if p.returncode == 2:
        lines = stderr_lines(p.stderr)
        assert len(lines) == 1, f"{args}: {p.stderr!r}"
        assert lines[0].startswith("elastobif: error: "), lines[0]
        if (d / "out.h5").exists():
            assert eb.load(d / "out.h5").complete is False
    else:
        diag = eb.load(d / "out.h5")
        assert diag.complete is True
        verdict = p.stdout.strip().splitlines()[-1]
        assert (p.returncode == 3) == bool(diag.problems()), (p.returncode, diag.problems())
        assert verdict.startswith("WARNING: " if p.returncode == 3 else "ok: "), verdict
        assert_finite(diag)
        assert_points_solve(diag, floor=True)
