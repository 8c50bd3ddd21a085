"""Scenes and helpers shared by the test modules (docs/model.md, "The paper's figures")."""

import math

import elastobif as eb

#: fig:bifurcationbending: S0 = 10, theta_e = pi/4, T0 from 0 to 6
DEFAULT_PLATE = dict(T0=0.0, S0=10.0, theta_e=math.pi / 4, dtheta=0.0)
DEFAULT_STOP = 6.0
DEFAULT_AT = (3.5, 4.0)

#: fig:bifurcationbuckling: T0 = 0.25, theta_e = 2 pi/3, S0 from 0
BUCKLING_PLATE = dict(T0=0.25, S0=0.0, theta_e=2 * math.pi / 3, dtheta=0.0)


def default_scene(**kw):
    """The bending scene with branch switching, 'at' points and stability."""
    opts = dict(at=DEFAULT_AT, switch=True, tol=1e-10)
    opts.update(kw)
    return eb.trace(eb.Plate(**DEFAULT_PLATE), param="T0", stop=DEFAULT_STOP, **opts)


def buckling_scene(stop=2.0, **kw):
    """The buckling scene up to ``stop`` (2.0: past BP1 only), switching and stability."""
    opts = dict(switch=True, tol=1e-10)
    opts.update(kw)
    return eb.trace(eb.Plate(**BUCKLING_PLATE), param="S0", stop=stop, **opts)


def bp_of_branch(diag, branch):
    """Special points of kind BP stored on ``branch``, in index order."""
    return sorted((s for s in diag.special if s.kind == "BP" and s.branch == branch), key=lambda s: s.index)


def children(diag, label):
    """Indices of the branches that leave the special point ``label``."""
    return [i for i, b in enumerate(diag.branches) if b.parent == label]
