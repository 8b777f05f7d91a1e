"""Exception types of linexport.

Every error linexport raises on purpose is one of these, so that callers can
catch ``lx.LinexportError`` and command-line users get a one-line message
instead of a traceback from CasADi or LAPACK.  Each subclasses the built-in
exception that describes it best (``ValueError`` for bad input,
``RuntimeError`` for a computation that could not be completed).
"""

__all__ = [
    "LinexportError",
    "ModelError",
    "ParameterError",
    "MethodError",
    "OperatingPointError",
    "ConvergenceError",
    "SingularConfigurationError",
    "ExportError",
]


class LinexportError(Exception):
    """Base class of all linexport errors."""


class ModelError(LinexportError, ValueError):
    """A mechanism description is malformed (shapes, symbols, names, unknown model)."""


class ParameterError(LinexportError, ValueError):
    """A parameter is unknown, non-finite or outside its admissible range."""


class MethodError(LinexportError, ValueError):
    """An unknown linearization method, or options it cannot honour."""


class OperatingPointError(LinexportError, ValueError):
    """An operating point has the wrong size, is non-finite or violates the constraints."""


class ConvergenceError(LinexportError, RuntimeError):
    """An iterative solve (equilibrium, Newton) did not reach its tolerance."""


class SingularConfigurationError(LinexportError, RuntimeError):
    """The constraint Jacobian loses rank where the chosen method cannot proceed."""


class ExportError(LinexportError, RuntimeError):
    """A file could not be written or read as a linexport export."""
