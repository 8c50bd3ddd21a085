"""elastobif: continuation and bifurcation analysis of boundary-value problems, with the
elastocapillary plate as its flagship model."""

import importlib
import sys
import types

__version__ = "0.1.0"

#: the public names and the modules they come from, imported on first use (PEP 562):
#: ``elastobif info`` reads an archive with h5py and NumPy alone, without the 0.6 s
#: that CasADi and SciPy take to import
_PUBLIC = {
    "Plate": "plate.model",
    "Branch": "diagram", "Diagram": "diagram", "SpecialPoint": "diagram", "StartPoint": "diagram",
    "trace": "trace",
    "load": "archive", "ArchiveError": "archive",
    "BVP": "core.problem", "Solution": "core.problem",
    "sweep": "sweep", "Sweep": "sweep", "Member": "sweep",
    "continuation": "user", "crossings": "user", "fold_curve": "user", "FoldCurve": "user",
}

__all__ = [*_PUBLIC, "__version__"]


def __getattr__(name):
    where = _PUBLIC.get(name)
    if where is None:
        raise AttributeError(f"module 'elastobif' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """``elastobif.trace`` and ``elastobif.sweep`` are functions that share their names
    with the modules that define them. An import of such a module sets the package's
    attribute to the module; here it is not set, so the name stays the function's
    (the module is in ``sys.modules``, where ``from elastobif.trace import ...`` finds it)."""

    def __setattr__(self, name, value):
        if isinstance(value, types.ModuleType) and _PUBLIC.get(name) == name:
            return
        super().__setattr__(name, value)

    def __reduce__(self):
        # pickled by name, as a plain module is (cloudpickle's rule is for its type only)
        return importlib.import_module, (self.__name__,)


sys.modules[__name__].__class__ = _Package
