"""Figures of diagrams (matplotlib, no display needed)."""

from __future__ import annotations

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
