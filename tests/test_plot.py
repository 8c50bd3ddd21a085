"""Figures of diagrams: what is drawn, read from the matplotlib objects (not pixels)."""

import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import elastobif as eb  # noqa: E402
from elastobif.core.basis import cached_basis  # noqa: E402
from elastobif.diagram import Branch, Diagram, SpecialPoint  # noqa: E402
from elastobif.plot import plot_diagram  # noqa: E402

from _cli import run_cli  # noqa: E402


def _branch(values, phi0, end_reason="stop", flags=None, param="T0", fixed=None, coords="plate"):
    """A branch by hand: profiles are Phi(0) times a decaying exponential on a small basis."""
    basis = cached_basis("chebyshev", 12, 4.75)
    fixed = fixed or {"T0": 0.0, "S0": 10.0, "theta_e": math.pi / 4, "dtheta": 0.0}
    b = Branch(param=param, basis="chebyshev", N=12, L=4.75, tol=1e-10, fixed=dict(fixed), S=basis.S.copy(),
               coords=coords)
    flags = flags or [""] * len(values)
    for v, p, f in zip(values, phi0, flags):
        b.append(v, p * np.exp(-basis.S), 0, np.full(3, -1.0 + 0j), "", 1e-6 if f else 1e-12, f)
    b.end_reason = end_reason
    return b


def _figure_axes():
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=120)
    return fig, ax


def _legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def test_close_labels_do_not_overlap():
    """Four BP/LP points within 1e-3 of each other: their labels' text boxes must not overlap."""
    v = [1.0, 1.0005, 1.001, 1.0015, 1.002, 2.0]
    ph = [0.0, 0.0004, 0.0008, 0.0012, 0.0016, 0.5]
    b = _branch(v, ph)
    special = [SpecialPoint(k, 0, i, v[i], ph[i], f"{k}{n}")
               for n, (k, i) in enumerate([("BP", 1), ("LP", 2), ("BP", 3), ("LP", 4)], start=1)]
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[b], special=special), ax)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    texts = [t for t in ax.texts if t.get_text().strip()]
    assert sorted(t.get_text() for t in texts) == ["BP1", "BP3", "LP2", "LP4"]
    boxes = [t.get_window_extent(r) for t in texts]
    for i in range(len(boxes)):
        for j in range(i):
            assert not boxes[i].overlaps(boxes[j]), (texts[i].get_text(), texts[j].get_text())
    plt.close(fig)


@pytest.mark.parametrize("corner", ["top", "right"])
def test_close_labels_stay_inside_the_axes(corner):
    """Close points at the top (or the right edge) of the data: the stacked labels stay
    inside the axes (not over the title or off the figure) and do not overlap."""
    if corner == "top":
        v = [0.0, 1.0, 1.0005, 1.001, 1.0015, 2.0]
        ph = [0.0, 0.5, 0.5004, 0.5008, 0.5012, 0.0]
    else:
        v = [0.0, 1.0, 1.9990, 1.9995, 2.0]
        ph = [0.0, 0.1, 0.2, 0.2004, 0.2008]
    idx = range(len(v) - 4, len(v)) if corner == "right" else range(1, 5)
    special = [SpecialPoint("LP", 0, i, v[i], ph[i], f"LP{n}") for n, i in enumerate(idx, start=1)]
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[_branch(v, ph)], special=special), ax)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    frame = ax.get_window_extent(r)
    boxes = [t.get_window_extent(r) for t in ax.texts if t.get_text().strip()]
    assert len(boxes) == 4
    for i, bb in enumerate(boxes):
        assert frame.x0 <= bb.x0 and bb.x1 <= frame.x1 and frame.y0 <= bb.y0 and bb.y1 <= frame.y1, (i, bb, frame)
        for j in range(i):
            assert not bb.overlaps(boxes[j])
    plt.close(fig)


def test_same_place_labels_drawn_once():
    """Two special points at the same place (a branch point met from two branches): one label."""
    b0 = _branch([0.0, 1.0, 2.0], [0.0, 0.0, 0.0])
    b1 = _branch([1.0, 2.0], [0.0, 0.3])
    special = [SpecialPoint("BP", 0, 1, 1.0, 0.0, "BP1"), SpecialPoint("BP", 1, 0, 1.0, 0.0, "BP2")]
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[b0, b1], special=special), ax)
    texts = [t.get_text() for t in ax.texts if t.get_text().strip()]
    assert len(texts) == 1 and "BP1" in texts[0] and "BP2" in texts[0]
    plt.close(fig)


def _markers_at(ax, marker):
    return [ln for ln in ax.get_lines() if ln.get_marker() == marker and len(ln.get_xdata())]


def test_ended_early_marked():
    b0 = _branch([0.0, 1.0, 2.0], [0.0, 0.0, 0.0])
    b1 = _branch([1.0, 1.5, 1.7], [0.0, 0.2, 0.25], end_reason="ds_min: no step above ds_min converges")
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[b0, b1]), ax)
    xs = _markers_at(ax, "x")
    assert len(xs) == 1
    np.testing.assert_array_equal(xs[0].get_xdata(), [1.7])
    np.testing.assert_array_equal(xs[0].get_ydata(), [0.25])
    assert "ended early" in _legend_texts(ax)
    plt.close(fig)


def test_clean_diagram_has_no_early_or_flag_marks():
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[_branch([0.0, 1.0, 2.0], [0.0, 0.1, 0.2])]), ax)
    assert not _markers_at(ax, "x")
    assert _legend_texts(ax) == ["stable", "unstable"]
    plt.close(fig)


def test_flagged_points_hollow_grey():
    b = _branch([0.0, 1.0, 2.0, 3.0], [0.0, 0.1, 0.2, 0.3], flags=["", "unresolved", "", "unresolved"])
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[b]), ax)
    hollow = [ln for ln in _markers_at(ax, "o") if ln.get_markerfacecolor() == "none"
              and matplotlib.colors.to_hex(ln.get_color()) == matplotlib.colors.to_hex("0.5")]
    assert len(hollow) == 1
    np.testing.assert_array_equal(hollow[0].get_xdata(), [1.0, 3.0])
    np.testing.assert_array_equal(hollow[0].get_ydata(), [0.1, 0.3])
    assert "unresolved" in _legend_texts(ax)
    plt.close(fig)


def test_thickness_axis_label_and_degrees_in_title():
    fixed = {"H_over_Hc": 1.54, "r": 250.0, "theta_e": math.radians(100), "dtheta": math.radians(5)}
    b = _branch([1.54, 1.6], [0.0, 0.0], param="H_over_Hc", fixed=fixed, coords="thickness")
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[b]), ax)
    assert ax.get_xlabel() == r"$H/H_c$"
    title = ax.get_title()
    assert r"$\theta_e$ = 100°" in title and r"$\Delta\theta$ = 5°" in title
    assert "$r$ = 250" in title
    assert "1.745" not in title
    plt.close(fig)


def test_y_choices():
    """max_phi is the largest |Phi| of the profile, x_end = int sin Phi (against a fine trapezoid)."""
    from elastobif.plot import branch_y, shape
    b = _branch([0.0, 1.0, 2.0], [0.0, -0.3, 0.6])
    basis = cached_basis(b.basis, b.N, b.L)
    x_ref = [shape(basis, p, n=20001)[0][-1] for p in b.profiles]
    np.testing.assert_allclose(branch_y(b, "x_end"), x_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(branch_y(b, "max_phi"), [0.0, 0.3, 0.6], rtol=0, atol=1e-14)
    fig, ax = _figure_axes()
    plot_diagram(Diagram(branches=[b]), ax, y="x_end")
    line = next(ln for ln in ax.get_lines() if len(ln.get_xdata()) == 3)
    np.testing.assert_allclose(line.get_ydata(), x_ref, rtol=0, atol=1e-8)
    assert ax.get_ylabel() == r"$x(L)/\ell_\chi$"
    plt.close(fig)


# ---------------------------------------------------------------------------
# elastobif plot

def _tiny(S0):
    return ["trace", "--param", "T0", "--stop", "3.5", "--S0", str(S0), "--theta-e", "45deg", "--ds-max", "0.5",
            "--quiet"]


TINY = _tiny(10)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """Two small archives (S0 = 10 and 12), each with a bent branch."""
    d = tmp_path_factory.mktemp("plot")
    for name, S0 in (("a", 10), ("b", 12)):
        p = run_cli(_tiny(S0) + ["-o", f"{name}.h5"], d)
        assert p.returncode == 0, p.stdout + p.stderr
    return d


def _captured_figure(monkeypatch, argv, capsys):
    import elastobif.plot as plot
    from elastobif.cli import main
    seen = {}
    real = plot.save_figure

    def keep(fig, path):
        seen["fig"] = fig
        seen["lines"] = [(ln.get_label(), ln.get_color(), ln.get_marker(), len(ln.get_xdata()))
                         for ax in fig.axes for ln in ax.get_lines()]
        seen["legends"] = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes
                           if ax.get_legend()]
        seen["xlabels"] = [ax.get_xlabel() for ax in fig.axes]
        seen["ylabels"] = [ax.get_ylabel() for ax in fig.axes]
        return real(fig, path)
    monkeypatch.setattr(plot, "save_figure", keep)
    code = main(argv)
    return code, seen, capsys.readouterr()


def test_plot_overlay_y_and_shapes(two_runs, monkeypatch, capsys):
    d = two_runs
    out = d / "ov.png"
    code, seen, cap = _captured_figure(
        monkeypatch, ["plot", str(d / "a.h5"), str(d / "b.h5"), "-o", str(out), "--y", "max_phi",
                      "--shapes", f"BP1,{d / 'b.h5'}:b1:-1"], capsys)
    assert code == 0, cap.err
    assert cap.out.strip() == str(out) and out.read_bytes()[:4] == b"\x89PNG"
    assert len(seen["fig"].axes) == 2
    legend = seen["legends"][0]
    assert {"a stable", "b stable"} <= set(legend)
    assert seen["ylabels"][0] == r"$\max_S\,|\Phi|$"
    # the shapes panel: one curve per requested point, x(z) of the stored profiles
    shapes = seen["legends"][1]
    assert len(shapes) == 2 and shapes[0].startswith("a:BP1") and shapes[1].startswith("b:b1:-1")
    assert seen["xlabels"][1] == r"$x/\ell_\chi$"
    a, b = eb.load(d / "a.h5"), eb.load(d / "b.h5")
    ax = seen["fig"].axes[1]
    x_last = ax.get_lines()[1].get_xdata()[-1]
    from elastobif.plot import branch_y
    np.testing.assert_allclose(x_last, branch_y(b.branches[1], "x_end")[-1], rtol=0, atol=1e-4)
    assert a.branches[0].param == b.branches[0].param


@pytest.mark.parametrize("name, magic", [("x.pdf", b"%PDF"), ("x.svg", b"<?xml"), ("x.png", b"\x89PNG")])
def test_plot_writes_exactly_the_given_path(two_runs, tmp_path, name, magic):
    p = run_cli(["plot", two_runs / "a.h5", "-o", tmp_path / name], tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == str(tmp_path / name)
    assert (tmp_path / name).read_bytes()[:len(magic)] == magic
    assert sorted(os.listdir(tmp_path)) == [name]


@pytest.mark.parametrize("target", ["x", "x.h5", "x.pngg"])
def test_plot_refuses_unknown_extension(two_runs, tmp_path, target):
    p = run_cli(["plot", two_runs / "a.h5", "-o", tmp_path / target], tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("elastobif: error: ") and ".png" in lines[0]
    assert os.listdir(tmp_path) == []


def test_trace_plot_refuses_unknown_extension_before_computing(tmp_path):
    p = run_cli(TINY + ["-o", "t.h5", "--plot", "t"], tmp_path)
    assert p.returncode == 2, p.stderr
    assert "no file extension" in p.stderr
    assert os.listdir(tmp_path) == []


def test_plot_errors(two_runs, tmp_path, capsys):
    from elastobif.cli import main
    a = str(two_runs / "a.h5")
    assert main(["plot", a, "-o", str(tmp_path / "x.png"), "--shapes", "LP9"]) == 2
    assert "--shapes: no point 'LP9'" in capsys.readouterr().err
    assert main(["plot", a, "-o", str(tmp_path / "x.png"), "--y", "nope"]) == 2
    assert "invalid choice" in capsys.readouterr().err


def test_scene_panels_mark_early_ends(tmp_path):
    """The diagram panels of a scene mark branches that ended early too."""
    from elastobif.plot import scene_figure
    from elastobif.scenes import load_scene, run_scene
    path = tmp_path / "tiny.toml"
    path.write_text('kind = "diagram"\n[[trace]]\nid = "a"\nplate = { T0 = 0.0, S0 = 10.0, theta_e = "45deg" }\n'
                    'param = "T0"\nstop = 3.5\nswitch = false\nds_max = 0.5\nmax_steps = 2\n')
    diag = run_scene(path)
    b = diag.branches[0]
    assert b.ended_early
    fig = scene_figure(load_scene(path), diag)
    ax = fig.axes[0]
    xs = _markers_at(ax, "x")
    assert len(xs) == 1
    np.testing.assert_array_equal(xs[0].get_xdata(), [b.values[-1]])
    assert "ended early" in _legend_texts(ax)
    plt.close(fig)


def test_shape_label_names_the_parameter_of_its_branch():
    """A shape's legend gives the continued parameter of the point's own branch."""
    from elastobif.plot import plot_shapes
    b0 = _branch([0.0, 1.0], [0.0, 0.0])
    b1 = _branch([10.0, 11.0], [0.1, 0.2], param="S0",
                 fixed={"T0": 3.0, "S0": 10.0, "theta_e": math.pi / 4, "dtheta": 0.0})
    fig, ax = _figure_axes()
    (line,) = plot_shapes(ax, Diagram(branches=[b0, b1]), ["b1:1"])
    assert line.get_label().startswith(r"b1:1: $S_0$ = 11,")
    plt.close(fig)
