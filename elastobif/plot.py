"""Figures of diagrams (matplotlib, no display needed)."""

from __future__ import annotations

import math

import numpy as np

LABELS = {"T0": r"$T_0$", "S0": r"$S_0$", "theta_e": r"$\theta_e$", "dtheta": r"$\Delta\theta$"}


def _runs(mask):
    """Index ranges [i, j] of consecutive points that share the value of ``mask``."""
    out, i = [], 0
    for j in range(1, len(mask) + 1):
        if j == len(mask) or mask[j] != mask[i]:
            out.append((i, j - 1, mask[i]))
            i = j
    return out


def plot_diagram(diag, ax=None, title=None):
    """``Phi(0)`` against the continued parameter: stable solid, unstable dashed,
    special points marked and labelled. Returns the axes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.2), dpi=120)
    param = diag.branches[0].param if diag.branches else "T0"
    for b in diag.branches:
        v, ph, nu = np.asarray(b.values), np.asarray(b.phi0), np.asarray(b.n_unstable)
        if len(v) == 0:
            continue
        stable = nu == 0
        if b.parent and len(stable) > 1:
            # a branch that leaves a branch point: the point itself is neutral
            stable[0] = stable[1]
        for i, j, st in _runs(stable):
            # connect a run to the next point so that the curve has no gaps
            jj = min(j + 1, len(v) - 1)
            ax.plot(v[i:jj + 1], ph[i:jj + 1], "-" if st else "--", color="k" if st else "C3", lw=1.4)
    markers = {"BP": ("o", "C0"), "LP": ("s", "C2"), "AT": ("^", "0.5")}
    for s in diag.special:
        if s.kind == "AT":
            continue
        m, c = markers[s.kind]
        ax.plot(s.value, s.phi0, m, color=c, ms=6, mfc="none" if s.kind == "LP" else c)
        ax.annotate(s.label, (s.value, s.phi0), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel(LABELS.get(param, param))
    ax.set_ylabel(r"$\Phi(0)$")
    if title is None and diag.branches:
        f = dict(diag.branches[0].fixed)
        f.pop(param)
        title = ", ".join(f"{LABELS.get(k, k)} = {v:.4g}" for k, v in f.items())
    ax.set_title(title, fontsize=10)
    ax.plot([], [], "-", color="k", label="stable")
    ax.plot([], [], "--", color="C3", label="unstable")
    ax.legend(fontsize=8, loc="best")
    return ax


def save_diagram_png(diag, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=120)
    plot_diagram(diag, ax)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ---------------------------------------------------------------------------
# scene figures

def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _trace_specs(sc):
    return {t.get("id", f"t{i}"): t for i, t in enumerate(sc.raw.get("trace", []))}


def _diagram_panels(sc, diag, fig_axes=None):
    plt = _pyplot()
    specs = _trace_specs(sc)
    panels = []
    for t in specs.values():
        p = str(t.get("panel", ""))
        if t.get("plot", True) and p not in panels:
            panels.append(p)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), dpi=120, squeeze=False)
    axes = axes[0]
    widths = {"thin": 0.8, "thick": 2.0}
    for b in diag.branches:
        spec = specs.get(b.group, {})
        ax = axes[panels.index(str(spec.get("panel", "")))]
        v, ph, nu = np.asarray(b.values), np.asarray(b.phi0), np.asarray(b.n_unstable)
        if not len(v):
            continue
        stable = nu == 0
        if b.parent and len(stable) > 1:
            stable[0] = stable[1]
        lw = widths.get(spec.get("style", ""), 1.4)
        color = "0.45" if spec.get("style") == "thin" else "k"
        for i, j, st in _runs(stable):
            jj = min(j + 1, len(v) - 1)
            ax.plot(v[i:jj + 1], ph[i:jj + 1], "-" if st else "--", color=color if st else "C3", lw=lw)
    for s in diag.special:
        b = diag.branches[s.branch]
        spec = specs.get(b.group, {})
        ax = axes[panels.index(str(spec.get("panel", "")))]
        if s.kind == "BP":
            ax.plot(s.value, s.phi0, "o", color="C0", ms=5)
        elif s.kind == "LP":
            ax.plot(s.value, s.phi0, "s", color="C2", ms=5, mfc="none")
    p = sc.plot
    for k, ax in enumerate(axes):
        param = diag.branches[0].param if diag.branches else "T0"
        ax.set_xlabel(p.get("xlabel", LABELS.get(param, param)))
        ax.set_ylabel(r"$\Phi(0)$")
        if "xlim" in p:
            ax.set_xlim(p["xlim"])
        if "ylim" in p:
            ax.set_ylim(p["ylim"])
        titles = p.get("panel_titles")
        if titles:
            ax.set_title(titles[k], fontsize=10)
        ax.plot([], [], "-", color="k", label="stable")
        ax.plot([], [], "--", color="C3", label="unstable")
        ax.plot([], [], "o", color="C0", ms=5, label="branch point")
        if any(s.kind == "LP" for s in diag.special):
            ax.plot([], [], "s", color="C2", mfc="none", ms=5, label="fold")
        ax.legend(fontsize=7, loc="best")
    return fig, axes


def _onset_axes(sc, diag):
    from .plate.linear import AIRY_PRIME_ZEROS, bending_factor
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.4), dpi=120)
    labels = []
    for cv in diag.curves:
        if cv.label not in labels:
            labels.append(cv.label)
    colors = {lab: f"C{i}" for i, lab in enumerate(labels)}
    seen = set()
    for cv in diag.curves:
        base = cv.label.split(" mode")[0]
        col = colors.get(base, colors[cv.label])
        if cv.kind == "exact":
            ax.plot(cv.along_values, cv.values, "-", color=col, lw=1.4,
                    label=None if base in seen else base)
            seen.add(base)
        else:
            k = max(1, len(cv.values) // 25)
            ax.plot(cv.along_values[::k], cv.values[::k], "o", color=col, ms=3.5, mfc="none")
    ax.plot([], [], "o", color="0.3", ms=3.5, mfc="none", label="branch point, continued")
    p = sc.plot
    S = np.linspace(0.5, 10, 100)
    for cv in sc.raw.get("curve", []):
        th = _angle(cv["plate"]["theta_e"])
        if p.get("asymptote") and math.cos(th) > 1e-9:
            ax.plot(S, np.sqrt(2 * S * math.cos(th)) / bending_factor(th), ":", color="0.5", lw=1)
        if p.get("buckling_point") and math.cos(th) < 0:
            ax.plot(AIRY_PRIME_ZEROS[0] / (2 * math.cos(th)), 0.0, "o", color="k", ms=6, zorder=5)
    if p.get("asymptote"):
        ax.plot([], [], ":", color="0.5", label=r"$T_0 \sim S_0^{1/2}$")
    ax.set_xlabel(LABELS["S0"])
    ax.set_ylabel(LABELS["T0"])
    if "xlim" in p:
        ax.set_xlim(p["xlim"])
    if "ylim" in p:
        ax.set_ylim(p["ylim"])
    ax.legend(fontsize=7, loc="best")
    return fig, [ax]


def _angle(v):
    from .scenes import value
    return value(v, "theta_e")


def _threshold_axes(sc, diag):
    from .scenes import threshold_laws, value
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.4), dpi=120)
    r = value(sc.raw["r"], "r")
    for cv in diag.curves:
        if cv.kind == "exact":
            m = int(cv.label.split()[-1]) if cv.label.startswith("mode") else 1
            ax.plot(cv.along_values, cv.values, "-", color="k" if m == 1 else "0.5", lw=1.5 if m == 1 else 0.9)
        else:
            k = max(1, len(cv.values) // 30)
            ax.plot(cv.along_values[::k], cv.values[::k], "o", color="C0", ms=3.5, mfc="none")
    th = np.linspace(0.02, math.pi - 0.02, 400)
    small, near_pi, _ = threshold_laws(th, r)
    ax.plot(th[th < 1.2], small[th < 1.2], ":", color="C3", lw=1, label=r"$\theta_e \to 0$")
    ax.plot(th[th > 2.4], near_pi[th > 2.4], ":", color="C2", lw=1, label=r"$\theta_e \to \pi$")
    for n in range(1, 4):
        _, _, buck = threshold_laws(th, r, n)
        sel = th > math.pi / 2 + 0.05
        ax.plot(th[sel], buck[sel], "--", color="C1", lw=0.8, label="buckling modes, $T_0 \\ll 1$" if n == 1 else None)
    ax.plot([], [], "-", color="k", label="threshold (exact)")
    ax.plot([], [], "o", color="C0", ms=3.5, mfc="none", label="branch point, continued")
    ax.set_xlabel(LABELS["theta_e"])
    ax.set_ylabel(r"$H/\mathcal{H}$")
    p = sc.plot
    ax.set_xlim(p.get("xlim", [0, math.pi]))
    if "ylim" in p:
        ax.set_ylim(p["ylim"])
    ax.legend(fontsize=7, loc="best")
    return fig, [ax]


def shape(basis, phi, n=400):
    """Physical shape ``x(S) = int sin Phi``, ``z(S) = int cos Phi`` on a fine grid."""
    from scipy.integrate import cumulative_trapezoid
    S = np.linspace(0, basis.L, n)
    ph = basis.interpolate(phi, S)
    return cumulative_trapezoid(np.sin(ph), S, initial=0.0), cumulative_trapezoid(np.cos(ph), S, initial=0.0)


def _shapes_axes(sc, diag):
    from .core.basis import cached_basis
    from .core.continuation import Continuation, ContinuationOptions, ContPoint
    from .core.switching import null_vector
    from .plate.problem import discretisation
    plt = _pyplot()
    first = diag.branches[0].group if diag.branches else ""
    bps = [s for s in diag.special if s.kind == "BP" and not diag.branches[s.branch].parent
           and diag.branches[s.branch].group == first]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), dpi=120)
    amp = float(sc.plot.get("mode_amplitude", 0.4))
    ax = axes[0]
    for j, s in enumerate(bps):
        b = diag.branches[s.branch]
        disc = discretisation(b.basis, b.N, b.L, "robin", b.tol, b.coords)
        p = np.array([b.fixed[k] for k in disc.system.param_names])
        p[disc.system.param_names.index(b.param)] = s.value
        cont = Continuation(disc.system, p, disc.system.param_names.index(b.param), ContinuationOptions(eigen=False))
        y = np.zeros(b.N + 2)
        y[-1] = s.value
        v, _ = null_vector(cont, ContPoint(y, y, 1.0, 0.0))
        v = amp * v / np.max(np.abs(v)) * np.sign(v[0] if v[0] != 0 else 1.0)
        x, z = shape(disc.basis, v)
        off = 1.2 * j
        ax.plot(x + off, z, "-", lw=1.3, label=f"{s.label}: {LABELS.get(b.param, b.param)} = {s.value:.4f}")
    ax.set_xlabel(r"$x/\ell_\chi$ (offset per mode)")
    ax.set_ylabel(r"$z/\ell_\chi$")
    ax.set_title("neutral modes at the branch points", fontsize=10)
    ax.set_ylim(0, sc.plot.get("z_max", 10))
    ax.legend(fontsize=7)
    ax = axes[1]
    picks = sc.plot.get("bent_points", "auto")
    if picks == "auto":
        # the requested points on the bent branches, one side of each pitchfork
        picks = [s.label for s in diag.special
                 if s.kind == "AT" and diag.branches[s.branch].parent and s.phi0 > 0]
    for lab in picks:
        try:
            pt = diag.point(lab)
        except KeyError:
            continue
        basis = cached_basis(pt.basis, pt.N, pt.L)
        x, z = shape(basis, pt.profile)
        ax.plot(x, z, "-", lw=1.3, label=f"{lab}: S0 = {pt.plate.S0:.3f}, $\\Phi(0)$ = {pt.profile[0]:.3f}")
    ax.set_xlabel(r"$x/\ell_\chi$")
    ax.set_ylabel(r"$z/\ell_\chi$")
    ax.set_title("along the bent branches", fontsize=10)
    ax.set_ylim(0, sc.plot.get("z_max", 10))
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    return fig, axes


def scene_figure(sc, diag, path=None):
    """Draw a scene's figure from its diagram to ``path``; without a path, return the figure."""
    plt = _pyplot()
    fig, _ = {"diagram": _diagram_panels, "onset": _onset_axes, "threshold": _threshold_axes,
              "shapes": _shapes_axes}[sc.kind](sc, diag)
    fig.suptitle(f"{sc.title}" + (f"  ({sc.figure})" if sc.figure else ""), fontsize=10)
    fig.tight_layout()
    if path is None:
        return fig
    fig.savefig(path)
    plt.close(fig)
    return None
