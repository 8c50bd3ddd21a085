"""Archives of user problems (elastobif.continuation): round trip, tampering, restart.

Oracles: the archive must give back exactly what was saved, and Bratu's problem
u'' + lam exp(u) = 0, u(0) = u(1) = 0 is solved exactly by
``u(s) = 2 ln(cosh(t/4) / cosh(t (s - 1/2) / 2))`` with ``lam = t**2 / (2 cosh(t/4)**2)``,
so ``u(1/2) = 2 ln cosh(t/4)``; its fold is where ``(t/4) tanh(t/4) = 1``.
"""

import dataclasses
import importlib.util
import math
import pathlib

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.optimize import brentq

import elastobif as eb
from elastobif.diagram import Branch

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"

#: the exact fold of Bratu's problem: (t/4) tanh(t/4) = 1
T_FOLD = 4 * brentq(lambda x: x * math.tanh(x) - 1, 0.5, 2.0, xtol=1e-15)


def bratu_lam(t):
    return t ** 2 / (2 * math.cosh(t / 4) ** 2)


def bratu_t(u_half):
    """``t`` of the exact solution whose ``u(1/2)`` is ``u_half``."""
    return 4 * math.acosh(math.exp(u_half / 2))


def bratu_u(s, t):
    return 2 * np.log(math.cosh(t / 4) / np.cosh(t * (np.asarray(s) - 0.5) / 2))


def _example(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def bratu_mod():
    return _example("bratu")


@pytest.fixture(scope="module")
def bratu_diagram(bratu_mod):
    return bratu_mod.main(quiet=True)


@pytest.fixture(scope="module")
def auto_diagram():
    return _example("auto_bvp").main(quiet=True)


def assert_same_branches(a, b):
    assert a.complete == b.complete
    assert len(a.branches) == len(b.branches)
    for p, q in zip(a.branches, b.branches):
        for f in dataclasses.fields(Branch):
            x, y = getattr(p, f.name), getattr(q, f.name)
            if isinstance(x, (str, int, float, dict, tuple)):
                assert x == y, f.name
                assert type(x) is type(y), f.name
            else:
                assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f.name)
    assert a.special == b.special


@pytest.mark.parametrize("which", ["bratu", "auto_bvp"])
def test_round_trip(which, bratu_diagram, auto_diagram, tmp_path):
    diag = bratu_diagram if which == "bratu" else auto_diagram
    path = tmp_path / f"{which}.h5"
    diag.save(path)
    back = eb.load(path)
    assert "checksum" not in back.meta
    assert_same_branches(diag, back)
    assert back.problem is None
    for p, q in zip(diag.branches, back.branches):
        assert q.problem == diag.problem.name
        assert q.components == diag.problem.components
        s = np.linspace(q.domain[0], q.domain[1], 37)
        for j in (0, len(q) // 2, len(q) - 1):
            assert_array_equal(q.solution(j)(s), p.solution(j)(s))
            assert q.params_at(j) == p.params_at(j)


def test_auto_bvp_fields_read_back(auto_diagram, tmp_path):
    """The free parameter and the monitor survive: ``p2`` is the monitor of every point."""
    path = tmp_path / "bvp.h5"
    auto_diagram.save(path)
    back = eb.load(path)
    b = back.branches[6]
    assert b.free == ("p2",) and b.monitor == "p2" and b.domain == (0.0, 1.0)
    assert set(b.fixed) == {"p1", "p2"}
    for j in (0, len(b) - 1):
        assert b.params_at(j)["p2"] == b.phi0[j]


def test_loaded_bratu_is_bratu(bratu_diagram, tmp_path):
    """The stored states, read back and evaluated, are the exact solutions."""
    path = tmp_path / "bratu.h5"
    bratu_diagram.save(path)
    b = eb.load(path).branches[0]
    s = np.linspace(0.0, 1.0, 51)
    for j in range(1, len(b), 7):
        t = bratu_t(b.phi0[j])
        assert_allclose(b.values[j], bratu_lam(t), rtol=0, atol=1e-9)
        assert_allclose(b.solution(j)(s)[0], bratu_u(s, t), rtol=0, atol=1e-9)


def test_restart_from_loaded_fold(bratu_mod, bratu_diagram, tmp_path):
    path = tmp_path / "bratu.h5"
    bratu_diagram.save(path)
    back = eb.load(path)
    start = back.point("LP1")
    assert start.problem is None and start.problem_name == "bratu"
    with pytest.raises(ValueError, match="problem="):
        eb.continuation(start, "lam", 2.0)
    diag = eb.continuation(start, "lam", 1.0, problem=bratu_mod.bratu(), at=[2.0], monitor_max=6.0)
    assert not diag.problems()
    # both halves of the fold: one through the stable lower solution, one the upper
    at = sorted((s for s in diag.special if s.kind == "AT"), key=lambda s: s.phi0)
    assert [s.value for s in at] == [2.0, 2.0]
    t_lo = brentq(lambda t: bratu_lam(t) - 2.0, 1e-3, T_FOLD, xtol=1e-15)
    t_hi = brentq(lambda t: bratu_lam(t) - 2.0, T_FOLD, 40.0, xtol=1e-15)
    assert_allclose([s.phi0 for s in at], [2 * math.log(math.cosh(t / 4)) for t in (t_lo, t_hi)],
                    rtol=0, atol=1e-9)
    assert [diag.branches[s.branch].n_unstable[s.index] for s in at] == [0, 1]
    for b in diag.branches:
        for j in range(len(b)):
            assert_allclose(b.values[j], bratu_lam(bratu_t(b.phi0[j])), rtol=0, atol=1e-9)


def test_fold_of_archive_is_exact(bratu_diagram, tmp_path):
    path = tmp_path / "bratu.h5"
    bratu_diagram.save(path)
    fold = next(s for s in eb.load(path).special if s.kind == "LP")
    assert_allclose(fold.value, bratu_lam(T_FOLD), rtol=0, atol=1e-10)
    assert_allclose(fold.phi0, 2 * math.log(math.cosh(T_FOLD / 4)), rtol=0, atol=1e-8)


EDITS = {
    "problem": lambda a: a.__setitem__("problem", "other"),
    "components": lambda a: a.__setitem__("components", np.array(["v"], dtype=object)),
    "domain": lambda a: a.__setitem__("domain", np.array([0.0, 2.0])),
    "free": lambda a: a.__setitem__("free", np.array(["lam"], dtype=object)),
    "monitor": lambda a: a.__setitem__("monitor", "u(0.25)"),
    "fixed_lam": lambda a: a.__setitem__("fixed_lam", 0.5),
    "fixed_lam deleted": lambda a: a.__delitem__("fixed_lam"),
    "fixed_mu added": lambda a: a.__setitem__("fixed_mu", 1.0),
}


@pytest.mark.parametrize("what", list(EDITS))
def test_edited_problem_attributes_are_refused(what, bratu_diagram, tmp_path):
    import h5py
    path = tmp_path / "edited.h5"
    bratu_diagram.save(path)
    with h5py.File(path, "a") as f:
        EDITS[what](f["branches/000"].attrs)
    if what == "free":
        # a free parameter more makes the stored states one entry short: not readable at all
        with pytest.raises(eb.ArchiveError, match=r"states of \d+ entries, its layout \d+"):
            eb.load(path, verify=False)
        return
    with pytest.raises(eb.ArchiveError, match="data were edited"):
        eb.load(path)
    assert eb.load(path, verify=False).meta["checksum"] == "data changed"


def test_problem_attribute_added_to_a_plate_branch_is_refused(tmp_path):
    import h5py
    path = tmp_path / "plate.h5"
    eb.trace(eb.Plate(S0=10.0), "T0", 1.0, switch=False, eigen=False).save(path)
    assert eb.load(path).branches[0].problem == ""
    with h5py.File(path, "a") as f:
        f["branches/000"].attrs["problem"] = "bratu"
    # a user branch without components, domain...: damaged (it is not half-read as one)
    with pytest.raises(eb.ArchiveError, match="damaged"):
        eb.load(path)


def test_note_added_to_user_archive_is_read_as_modified(bratu_diagram, tmp_path):
    """An attribute elastobif did not write leaves its data intact: read, flagged."""
    import h5py
    path = tmp_path / "noted.h5"
    bratu_diagram.save(path)
    with h5py.File(path, "a") as f:
        f["branches/000"].attrs["note"] = "looked at"
    back = eb.load(path)
    assert back.meta["checksum"] == "modified"
    assert_same_branches(bratu_diagram, back)


def test_state_size_mismatch_is_refused(bratu_diagram, tmp_path):
    """A branch whose components say one thing and whose states another is not half-read."""
    import h5py
    path = tmp_path / "bad.h5"
    bratu_diagram.save(path)
    with h5py.File(path, "a") as f:
        f["branches/000"].attrs["components"] = np.array(["u", "v"], dtype=object)
    with pytest.raises(eb.ArchiveError, match="entries"):
        eb.load(path, verify=False)
