"""elastobif: continuation and bifurcation analysis of boundary-value problems, with the
elastocapillary plate as its flagship model."""

__version__ = "0.1.0"

from .plate.model import Plate  # noqa: E402
from .diagram import Branch, Diagram, SpecialPoint, StartPoint  # noqa: E402
from .trace import trace  # noqa: E402
from .archive import load, ArchiveError  # noqa: E402
from .core.problem import BVP, Solution  # noqa: E402
from .sweep import sweep, Sweep, Member  # noqa: E402
from .user import continuation, crossings, fold_curve, FoldCurve  # noqa: E402

__all__ = ["Plate", "trace", "BVP", "Solution", "continuation", "crossings", "fold_curve", "FoldCurve", "load", "Diagram", "Branch", "SpecialPoint", "StartPoint", "ArchiveError", "sweep", "Sweep", "Member",
           "__version__"]
