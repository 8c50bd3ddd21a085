"""Figures of diagrams (matplotlib, no display needed)."""

from __future__ import annotations

import math

import numpy as np

LABELS = {"T0": r"$T_0$", "S0": r"$S_0$", "theta_e": r"$\theta_e$", "dtheta": r"$\Delta\theta$",
          "H_over_Hc": r"$H/H_c$", "r": r"$r$"}

#: parameters that are angles: shown in degrees in titles
ANGLES = ("theta_e", "dtheta")

#: what ``plot_diagram`` can draw against the parameter (``elastobif plot --y``)
Y_CHOICES = {
    "phi0": r"$\Phi(0)$",
    "max_phi": r"$\max_S\,|\Phi|$",
    "x_end": r"$x(L)/\ell_\chi$",
    "n_unstable": "unstable eigenvalues",
}

#: what a user problem's diagram can draw (``phi0`` is its monitor)
USER_Y = ("phi0", "n_unstable")


def y_label(diag, y="phi0"):
    """The y label of ``y``: a user problem's monitor (``Branch.monitor``) for ``phi0``."""
    b = diag.branches[0] if diag.branches else None
    if y == "phi0" and b is not None and b.problem:
        return b.monitor
    return Y_CHOICES[y]


#: styles of the markers of special points
MARKERS = {"BP": ("o", "C0"), "LP": ("s", "C2"), "HB": ("D", "C1"), "AT": ("^", "0.5")}


def _runs(mask):
    """Index ranges [i, j] of consecutive points that share the value of ``mask``."""
    out, i = [], 0
    for j in range(1, len(mask) + 1):
        if j == len(mask) or mask[j] != mask[i]:
            out.append((i, j - 1, mask[i]))
            i = j
    return out


def branch_y(b, y="phi0"):
    """The quantity ``y`` (a key of :data:`Y_CHOICES`) at every point of branch ``b``.

    ``phi0`` is ``Phi(0)``; ``max_phi`` the largest ``|Phi|`` of the profile (its
    interpolant on a fine grid and the nodes); ``x_end`` the horizontal
    displacement ``x(L) = int_0^L sin Phi dS`` (the basis' quadrature weights);
    ``n_unstable`` the count of unstable eigenvalues (NaN where not computed).
    A user problem's branch (``b.problem``) has ``phi0`` (its monitor, ``b.monitor``)
    and ``n_unstable``; ``max_phi`` and ``x_end`` are the plate's.
    """
    if y not in Y_CHOICES:
        raise ValueError(f"y must be one of {', '.join(Y_CHOICES)}, got {y!r}")
    if b.problem and y not in USER_Y:
        raise ValueError(f"y {y!r} is the plate's; a branch of the problem {b.problem!r} draws "
                         f"{' or '.join(USER_Y)} (phi0: its monitor, {b.monitor})")
    if y == "phi0":
        return np.asarray(b.phi0, dtype=float)
    if y == "n_unstable":
        nu = np.asarray(b.n_unstable, dtype=float)
        return np.where(nu < 0, np.nan, nu)
    from .core.elements import basis_for
    P = np.asarray(b.profiles, dtype=float).reshape(len(b), b.N + 1)
    basis = basis_for(b.basis, b.N, b.L, b.breaks)
    if y == "x_end":
        return np.sin(P) @ basis.w
    grid = np.linspace(0.0, b.L, 401)
    fine = np.array([np.abs(basis.interpolate(row, grid)).max() for row in P])
    return np.maximum(np.abs(P).max(axis=1, initial=0.0), fine) if len(P) else np.zeros(0)


def fixed_title(b):
    """The fixed parameters of branch ``b``, angles in degrees."""
    parts = []
    for k, v in b.fixed.items():
        if k == b.param:
            continue
        parts.append(f"{LABELS.get(k, k)} = {math.degrees(v):.4g}°" if k in ANGLES else f"{LABELS.get(k, k)} = {v:.4g}")
    return ", ".join(parts)


def declutter(ax, texts):
    """Move annotations whose text boxes would overlap an earlier one: stacked above
    their point, or below it where the stack would leave the axes (offsets in points).
    Uses the figure's renderer, so call it once the layout is set."""
    if not texts:
        return
    fig = ax.figure
    # a full draw applies the pending autoscaling and the layout: the boxes are final
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)

    def inside(bb):
        return frame.x0 <= bb.x0 and bb.x1 <= frame.x1 and frame.y0 <= bb.y0 and bb.y1 <= frame.y1

    placed = []
    for t in texts:
        dx, dy0 = t.xyann
        step = t.get_window_extent(renderer).height * 72.0 / fig.dpi + 1.0
        # right of the point, above it first, then below, nearest first; then left of it
        dys = sorted([dy0 + k * step for k in range(60)] + [-dy0 - (k + 1) * step for k in range(60)], key=abs)
        tries = [("left", dx, dy) for dy in dys] + [("right", -dx, dy) for dy in dys]
        fallback = None
        for ha, x, dy in tries:
            t.set_horizontalalignment(ha)
            t.xyann = (x, dy)
            bb = t.get_window_extent(renderer)
            if any(bb.overlaps(o) for o in placed):
                continue
            if inside(bb):
                break
            fallback = fallback or (ha, x, dy)
        else:
            ha, x, dy = fallback or ("left", dx, dy0)
            t.set_horizontalalignment(ha)
            t.xyann = (x, dy)
        placed.append(t.get_window_extent(renderer))


#: the gid of the labels of special points (what :func:`declutter` moves)
LABEL_GID = "elastobif-label"


def _labels(ax):
    return [t for t in ax.texts if t.get_gid() == LABEL_GID]


def _label_groups(diag, y):
    """Special points (not AT) grouped by where they are drawn: one label per place."""
    places, ys = {}, {}
    for s in diag.special:
        if s.kind == "AT":
            continue
        if y == "phi0":
            yy = s.phi0
        else:
            if s.branch not in ys:
                ys[s.branch] = branch_y(diag.branches[s.branch], y)
            yy = float(ys[s.branch][s.index])
        key = (s.kind, float(np.float32(s.value)), float(np.float32(yy)))
        places.setdefault(key, []).append((s, yy))
    return places


def plot_diagram(diag, ax=None, title=None, y="phi0", color=None, name=None, legend=True):
    """``y`` (default ``Phi(0)``, see :data:`Y_CHOICES`) against the continued parameter:
    stable solid, unstable dashed, special points marked and labelled (labels that would
    overlap are stacked), the last point of a branch that ended early marked ``x``,
    flagged points (``Branch.flags``) hollow grey. ``color`` draws the whole diagram
    in one colour (overlays); ``name`` is its legend entry. Returns the axes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.2), dpi=120)
    param = diag.branches[0].param if diag.branches else "T0"
    c_stable, c_unstable = (color, color) if color is not None else ("k", "C3")
    for b in diag.branches:
        v, yv, nu = np.asarray(b.values), branch_y(b, y), np.asarray(b.n_unstable)
        if len(v) == 0:
            continue
        stable = nu == 0
        if b.parent and len(stable) > 1:
            # a branch that leaves a branch point: the point itself is neutral
            stable[0] = stable[1]
        for i, j, st in _runs(stable):
            # connect a run to the next point so that the curve has no gaps
            jj = min(j + 1, len(v) - 1)
            ax.plot(v[i:jj + 1], yv[i:jj + 1], "-" if st else "--", color=c_stable if st else c_unstable, lw=1.4)
        _mark_problems(ax, b, v, yv, c_stable)
    for (kind, _, _), group in _label_groups(diag, y).items():
        s, yy = group[0]
        m, c = MARKERS[kind]
        ax.plot(s.value, yy, m, color=c, ms=6, mfc="none" if kind == "LP" else c)
        text = ", ".join(dict.fromkeys((f"{name}:" if name and color is not None else "") + g.label
                                       for g, _ in group))
        ax.annotate(text, (s.value, yy), textcoords="offset points", xytext=(4, 4), fontsize=8, gid=LABEL_GID)
    ax.set_xlabel(LABELS.get(param, param))
    ax.set_ylabel(y_label(diag, y))
    if title is None and diag.branches:
        title = fixed_title(diag.branches[0])
    ax.set_title(title, fontsize=10)
    if color is None:
        ax.plot([], [], "-", color="k", label="stable")
        ax.plot([], [], "--", color="C3", label="unstable")
    else:
        ax.plot([], [], "-", color=color, label=f"{name or ''} stable".strip())
        ax.plot([], [], "--", color=color, label=f"{name or ''} unstable".strip())
    _problem_legend(ax)
    if legend:
        ax.legend(fontsize=8, loc="best")
    declutter(ax, _labels(ax))
    return ax


#: gids of the problem markers (read back by :func:`_problem_legend`)
EARLY_GID, FLAGGED_GID = "elastobif-ended-early", "elastobif-flagged"


def _mark_problems(ax, b, v, yv, color):
    """The last point of a branch that ended early (``x``), flagged points (hollow grey)."""
    bad = b.flagged
    if bad:
        kinds = ",".join(sorted({k for i in bad for k in b.flags[i].split(",") if k}))
        ax.plot(v[bad], yv[bad], "o", ls="none", color="0.5", mfc="none", ms=5, zorder=3,
                gid=f"{FLAGGED_GID}:{kinds}")
    if b.ended_early and len(v):
        ax.plot(v[-1:], yv[-1:], "x", ls="none", color=color, ms=8, mew=1.6, zorder=4, gid=EARLY_GID)


def _problem_legend(ax):
    """Legend entries for the problem markers drawn on ``ax``: "ended early" and the flags."""
    gids = [ln.get_gid() or "" for ln in ax.get_lines()]
    kinds = sorted({k for g in gids if g.startswith(FLAGGED_GID + ":") for k in g.split(":", 1)[1].split(",") if k})
    labels = [ln.get_label() for ln in ax.get_lines()]
    if EARLY_GID in gids and "ended early" not in labels:
        ax.plot([], [], "x", ls="none", color="k", ms=8, mew=1.6, label="ended early")
    if kinds and ", ".join(kinds) not in labels:
        ax.plot([], [], "o", ls="none", color="0.5", mfc="none", ms=5, label=", ".join(kinds))


def _branch_of(diag, label):
    """Index of the branch that holds the point ``label`` (a special label or ``b<j>:<i>``)."""
    return _locate(diag, label)[0]


def _locate(diag, label):
    """``(branch, index)`` of the point ``label`` (a special label or ``b<j>:<i>``)."""
    sp = next((s for s in diag.special if s.label == label), None)
    if sp is not None:
        return sp.branch, sp.index
    j, i = (int(v) for v in str(label).strip()[1:].split(":", 1))
    return j, range(len(diag.branches[j]))[i]


#: the gid of a user problem's solution lines (``SOLUTION_GID:<label>``)
SOLUTION_GID = "elastobif-solution"


def plot_solutions(ax, diag, labels, name=None, n=400):
    """Every component of a user problem's solution against ``s``, at the stored points
    ``labels`` of ``diag`` (``BP1``, ``b1:-1``...): one colour per point, one line
    style per component. Returns the lines drawn."""
    lines = []
    styles = ("-", "--", ":", "-.")
    for lab in labels:
        j, idx = _locate(diag, lab)
        b = diag.branches[j]
        s = np.linspace(b.domain[0], b.domain[1], n)
        y = b.solution(idx)(s)
        who = f"{name}:{lab}" if name else lab
        pv = b.values[idx]
        names = b.components or tuple(f"y{c}" for c in range(len(y)))
        # one colour per point, also over several calls on one axes
        drawn = {ln.get_gid() for ln in ax.get_lines() if (ln.get_gid() or "").startswith(SOLUTION_GID)}
        color = f"C{len(drawn) % 10}"
        for c, comp in enumerate(names):
            lines += ax.plot(s, y[c], styles[c % len(styles)], color=color, lw=1.3, gid=f"{SOLUTION_GID}:{who}",
                             label=f"{who}: {comp} ({LABELS.get(b.param, b.param)} = {pv:.4g})")
    ax.set_xlabel("s")
    ax.set_ylabel(", ".join(diag.branches[0].components) if diag.branches else "y")
    return lines


def plot_shapes(ax, diag, labels, name=None):
    """Plate shapes ``x(z)`` (docs/model.md) of the stored points ``labels`` of ``diag``
    (``diag.point`` labels: ``BP1``, ``b1:-1``...); a user problem's solutions against
    ``s`` (:func:`plot_solutions`). Returns the lines drawn."""
    from .core.elements import basis_for
    if diag.branches and diag.branches[0].problem:
        return plot_solutions(ax, diag, labels, name)
    lines = []
    for lab in labels:
        pt = diag.point(lab)
        basis = basis_for(pt.basis, pt.N, pt.L, pt.breaks)
        x, z = shape(basis, pt.profile)
        b = diag.branches[_branch_of(diag, lab)]
        pv = getattr(pt.plate, b.param)
        who = f"{name}:{lab}" if name else lab
        lines += ax.plot(x, z, "-", lw=1.3,
                         label=f"{who}: {LABELS.get(b.param, b.param)} = {pv:.4g}, $\\Phi(0)$ = {pt.profile[0]:.3f}")
    ax.set_xlabel(r"$x/\ell_\chi$")
    ax.set_ylabel(r"$z/\ell_\chi$")
    ax.set_aspect("equal", adjustable="datalim")
    return lines


def diagram_figure(diags, names=None, y="phi0", shapes=()):
    """The figure of ``elastobif plot``: one or several diagrams overlaid (one colour
    each when there are several), and, when ``shapes`` lists ``(diagram index, label)``
    pairs, a second panel with those plate shapes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(names) if names is not None else [f"{i}" for i in range(len(diags))]
    params = {d.branches[0].param for d in diags if d.branches}
    if len(params) > 1:
        raise ValueError("the archives continue different parameters: " + ", ".join(
            f"{n}: {d.branches[0].param}" for d, n in zip(diags, names) if d.branches))
    ncols = 2 if shapes else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6 * ncols, 4.4), dpi=120, squeeze=False)
    ax = axes[0][0]
    many = len(diags) > 1
    for k, (d, n) in enumerate(zip(diags, names)):
        plot_diagram(d, ax, y=y, color=f"C{k}" if many else None, name=n if many else None, legend=False,
                     title="" if many else None)
    if many:
        titles = {fixed_title(d.branches[0]) for d in diags if d.branches}
        ax.set_title(titles.pop() if len(titles) == 1 else "", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    if shapes:
        sax = axes[0][1]
        for k, lab in shapes:
            plot_shapes(sax, diags[k], [lab], name=names[k] if many else None)
        user = any(diags[k].branches[0].problem for k, _ in shapes)
        sax.set_title("solutions" if user else "plate shapes", fontsize=10)
        sax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    declutter(ax, _labels(ax))
    return fig


def image_format(path):
    """The image format of ``path`` from its extension; ``ValueError`` for a missing or
    unknown one (matplotlib would otherwise append ``.png`` to the name)."""
    import os
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    known = FigureCanvasAgg(Figure()).get_supported_filetypes()
    ext = os.path.splitext(str(path))[1].lower().lstrip(".")
    if ext not in known:
        what = f"unknown image format {'.' + ext!r}" if ext else "no file extension"
        raise ValueError(f"{path}: {what}; use one of {', '.join('.' + e for e in sorted(known))}")
    return ext


def save_figure(fig, path):
    """Write ``fig`` to exactly ``path``, in the format of its extension. Returns the path."""
    plt = _pyplot()
    fmt = image_format(path)
    fig.savefig(path, format=fmt)
    plt.close(fig)
    return str(path)


def save_diagram_png(diag, path, y="phi0"):
    """Draw ``diag`` to ``path`` (the format from its extension, PNG or others). Returns the path."""
    image_format(path)
    return save_figure(diagram_figure([diag], y=y), path)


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
        _mark_problems(ax, b, v, ph, color)
    for s in diag.special:
        b = diag.branches[s.branch]
        spec = specs.get(b.group, {})
        ax = axes[panels.index(str(spec.get("panel", "")))]
        if s.kind == "BP":
            ax.plot(s.value, s.phi0, "o", color="C0", ms=5)
        elif s.kind == "LP":
            ax.plot(s.value, s.phi0, "s", color="C2", ms=5, mfc="none")
        elif s.kind == "HB":
            ax.plot(s.value, s.phi0, "D", color="C1", ms=5)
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
        if any(s.kind == "HB" for s in diag.special):
            ax.plot([], [], "D", color="C1", ms=5, label="Hopf point")
        _problem_legend(ax)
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


def _fold_axes(sc, diag):
    """Fold curves (the scene's ``[[fold]]`` tables, two curves each: fold, exact
    onset; see :func:`elastobif.scenes._fold_scene`), one panel per ``panel``."""
    plt = _pyplot()
    folds = sc.raw["fold"]
    keys = [str(fd.get("panel", i)) for i, fd in enumerate(folds)]
    panels = list(dict.fromkeys(keys))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), dpi=120, squeeze=False)
    axes = axes[0]
    for i, fd in enumerate(folds):
        if 2 * i + 1 >= len(diag.curves):
            break
        ax = axes[panels.index(keys[i])]
        fc, ex = diag.curves[2 * i], diag.curves[2 * i + 1]
        col = f"C{i}"
        ax.plot(fc.along_values, fc.values, "-", color=col, lw=1.8,
                label=f"fold{': ' + fc.label if fc.label else ''}")
        if len(ex.values) == 1:
            ax.plot(ex.along_values, ex.values, "*", color="k", ms=10, zorder=5,
                    label=r"pitchfork at $\Delta\theta = 0$ (exact)")
        else:
            ax.plot(ex.along_values, ex.values, "-", color="k", lw=0.9,
                    label=r"pitchfork onset, $\Delta\theta = 0$ (exact)")
        ax.set_xlabel(LABELS.get(fc.along, fc.along))
        ax.set_ylabel(LABELS.get(fc.param, fc.param))
    titles = sc.plot.get("panel_titles")
    for k, ax in enumerate(axes):
        if titles:
            ax.set_title(titles[k], fontsize=10)
        ax.legend(fontsize=7, loc="best")
    return fig, axes


def shape(basis, phi, n=400):
    """Physical shape ``x(S) = int sin Phi``, ``z(S) = int cos Phi`` on a fine grid."""
    from scipy.integrate import cumulative_trapezoid
    S = np.linspace(0, basis.L, n)
    ph = basis.interpolate(phi, S)
    return cumulative_trapezoid(np.sin(ph), S, initial=0.0), cumulative_trapezoid(np.cos(ph), S, initial=0.0)


def _shapes_axes(sc, diag):
    from .core.elements import basis_for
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
        basis = basis_for(pt.basis, pt.N, pt.L, pt.breaks)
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
              "shapes": _shapes_axes, "fold": _fold_axes}[sc.kind](sc, diag)
    fig.suptitle(f"{sc.title}" + (f"  ({sc.figure})" if sc.figure else ""), fontsize=10)
    fig.tight_layout()
    if path is None:
        return fig
    fig.savefig(path)
    plt.close(fig)
    return None


# ---------------------------------------------------------------------------
# phase maps of sweeps

#: what is stable at a point of a phase map (:func:`phases`), and its colour
PHASES = ("none", "straight only", "bent only", "both")
PHASE_COLORS = ("0.82", "#4C72B0", "#DD8452", "#8172B3")


def phases(diag, values):
    """What is stable in ``diag`` at each of ``values`` of its continued parameter:
    an index into :data:`PHASES` (0 none, 1 straight only, 2 bent only, 3 both).

    A state exists at ``v`` on every segment between two stored points of a branch
    whose parameter values bracket ``v``; it is stable when both points have
    ``n_unstable == 0`` (a branch point or fold, where one eigenvalue is zero, counts
    as its neighbour on the segment). The *straight* state is the first branch (the one the trace
    started on: the straight plate, or at ``dtheta != 0`` the nearly straight one)
    up to its first fold; every other stable state is *bent*. "None" is where no
    traced state is stable: the bent branches have reached ``phi0_max`` (the plate
    lies on the bath) or are unstable.
    """
    v = np.asarray(values, dtype=float)
    straight = np.zeros(v.shape, bool)
    bent = np.zeros(v.shape, bool)
    for j, b in enumerate(diag.branches):
        x = np.asarray(b.values, dtype=float)
        nu = np.asarray(b.n_unstable)
        if len(x) < 2:
            continue
        first_fold = next((i for i, k in enumerate(b.kinds) if k == "LP"), len(x))
        special = np.array([k in ("BP", "LP") for k in b.kinds] + [False])
        for i in range(len(x) - 1):
            # at a branch point or fold an eigenvalue is zero and its count either way:
            # the segment takes the stability of its other end
            ok = [(nu[k] == 0) or (special[k] and nu[other] == 0) for k, other in ((i, i + 1), (i + 1, i))]
            if not all(ok) or (special[i] and special[i + 1]):
                continue
            lo, hi = min(x[i], x[i + 1]), max(x[i], x[i + 1])
            inside = (v >= lo) & (v <= hi)
            if j == 0 and not b.parent and i < first_fold:
                straight |= inside
            else:
                bent |= inside
    return straight.astype(int) + 2 * bent.astype(int)


def _onset_field(job, x, y, X, Y, fixed):
    """The exact onset function of docs/model.md (``dtheta = 0``) on the ``(X, Y)`` mesh."""
    from .plate.linear import onset_function
    from .plate.model import COORDS, to_plate
    names = COORDS[job["coords"]]
    q = {k: np.full(X.shape, np.nan if v is None else float(v)) for k, v in job["base"].items()}
    for k, v in fixed.items():
        q[k] = np.full(X.shape, float(v))
    q[x], q[y] = X, Y
    with np.errstate(all="ignore"):
        T0, S0, th, _ = to_plate([q[k] for k in names], job["coords"])
        return onset_function(T0, S0, th)


def phasemap_figure(sw, x=None, y=None, at=None, n=240, title=None):
    """The phase map of a sweep: what is stable (:func:`phases`) over two coordinates,
    with the exact onset of the straight plate (docs/model.md, ``dtheta = 0``) drawn
    over it; one panel per value of the other grid coordinates.

    ``x`` defaults to the continued parameter (sampled at ``n`` values over the
    members' range) and ``y`` to the first grid coordinate; when both are grid
    coordinates, each member is classified at ``at``, a value of the continued
    parameter. Members that failed or are missing are left white."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch
    plt = _pyplot()
    job, grid = sw.job, sw.grid
    param = job["param"]
    names = list(grid)
    x = x or param
    y = y or next(k for k in names if k != x)
    if y == param or y not in names:
        raise ValueError(f"y must be a grid coordinate ({', '.join(names)}), got {y!r}")
    if x != param and x not in names:
        raise ValueError(f"x must be {param} or a grid coordinate ({', '.join(names)}), got {x!r}")
    if x != param and at is None:
        raise ValueError(f"with two grid coordinates the map needs at, a value of {param}")
    rest = [k for k in names if k not in (x, y)]
    panels = list(itertools_product(*(grid[k] for k in rest)))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.0 * len(panels) + 0.6, 4.4), dpi=120, squeeze=False)
    cmap = ListedColormap(PHASE_COLORS).with_extremes(bad="white")
    norm = BoundaryNorm(np.arange(-0.5, 4.5), cmap.N)
    ys = np.asarray(grid[y])
    by = {}
    for m in sw.members:
        by[tuple(m.coords[k] for k in names)] = m
    if x == param:
        vals = [v for m in sw.members if m.diagram is not None for b in m.diagram.branches for v in b.values]
        lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
        xs = np.linspace(lo, hi, n)
    else:
        xs = np.asarray(grid[x])
    for ax, fixed_vals in zip(axes[0], panels):
        fixed = dict(zip(rest, fixed_vals))
        Z = np.full((len(ys), len(xs)), np.nan)
        for r, yv in enumerate(ys):
            if x == param:
                key = tuple({**fixed, y: yv}[k] for k in names)
                m = by.get(key)
                if m is not None and m.diagram is not None:
                    Z[r] = phases(m.diagram, xs)
            else:
                for c, xv in enumerate(xs):
                    m = by.get(tuple({**fixed, y: yv, x: xv}[k] for k in names))
                    if m is not None and m.diagram is not None:
                        Z[r, c] = phases(m.diagram, [at])[0]
        ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(Z), cmap=cmap, norm=norm, shading="flat")
        X, Y = np.meshgrid(np.linspace(xs.min(), xs.max(), 400), np.linspace(ys.min(), ys.max(), 400))
        F = _onset_field(job, x, y, X, Y, {**fixed, **({param: at} if x != param else {})})
        straight_plate = fixed.get("dtheta", job["base"].get("dtheta") or 0.0) == 0.0
        if np.isfinite(F).any() and np.nanmin(F) < 0 < np.nanmax(F):
            ax.contour(X, Y, F, levels=[0.0], colors="k", linewidths=1.1, linestyles="-" if straight_plate else "--")
        ax.set_xlabel(LABELS.get(x, x))
        ax.set_ylabel(LABELS.get(y, y))
        ttl = ", ".join(f"{LABELS.get(k, k)} = {v:.4g}" for k, v in fixed.items())
        if x != param:
            ttl += (", " if ttl else "") + f"{LABELS.get(param, param)} = {at:.4g}"
        ax.set_title(ttl, fontsize=10)
    handles = [Patch(color=c, label=lab) for c, lab in zip(PHASE_COLORS, PHASES)]
    handles.append(plt.Line2D([], [], color="k", lw=1.1, label=r"onset, exact ($\Delta\theta = 0$)"))
    axes[0][-1].legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def itertools_product(*seqs):
    import itertools
    return itertools.product(*seqs) if seqs else [()]


def _edges(c):
    """Cell edges around the centres ``c`` (ascending)."""
    c = np.asarray(c, dtype=float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate(([c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]))
