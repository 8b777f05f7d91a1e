"""Exception and warning types of linexport, and the structured notes results carry.

Every error linexport raises on purpose is one of the exceptions below, so
that callers can catch ``lx.LinexportError`` and command-line users get a
one-line message instead of a traceback from CasADi or LAPACK.  Each
subclasses the built-in exception that describes it best (``ValueError`` for
bad input, ``RuntimeError`` for a computation that could not be completed).

Soft problems — a fallback to another algorithm, digits lost, a choice the
user made that had to be changed — never pass silently: the result records a
:class:`Note` (a ``kind`` and a ``message``, also in the JSON output) and,
when the problem is one the user should act on, a :class:`LinexportWarning`
subclass is issued with ``warnings.warn(..., stacklevel=2)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

__all__ = [
    "LinexportError",
    "ModelError",
    "ParameterError",
    "MethodError",
    "OperatingPointError",
    "ConvergenceError",
    "SingularConfigurationError",
    "ExportError",
    "LinexportWarning",
    "FallbackWarning",
    "AccuracyWarning",
    "ModelClashWarning",
    "Note",
    "note",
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
    """An iterative solve (equilibrium, Newton, eigen-solver) did not reach its tolerance."""


class SingularConfigurationError(LinexportError, RuntimeError):
    """The constraint Jacobian loses rank where the chosen method cannot proceed."""


class ExportError(LinexportError, RuntimeError):
    """A file could not be written or read as a linexport export."""


class LinexportWarning(UserWarning):
    """Base class of linexport's warnings; each comes with a :class:`Note` in the result."""


class FallbackWarning(LinexportWarning):
    """Another algorithm than the one asked for (or expected) was used; the result says which."""


class AccuracyWarning(LinexportWarning):
    """The result is likely to have lost digits (ill-conditioning, penalty scaling, poor separation)."""


class ModelClashWarning(LinexportWarning):
    """An entry-point model is not used: its name is the gallery's (or an earlier entry point's).

    It concerns no result, so it has no :class:`Note`; ``linexport models``
    lists the unused entry point with this reason.
    """


@dataclass(frozen=True)
class Note:
    """A structured remark attached to a result.

    Attributes
    ----------
    kind : str
        A stable, machine-readable tag, e.g. ``"singular-configuration"``,
        ``"reselected-coordinates"``, ``"reduction-fallback"``,
        ``"penalty-mass"``, ``"separation"``, ``"moving-point"``, ``"accuracy"``,
        ``"ill-conditioned"``.
    message : str
        What happened and, where it applies, what to change.
    """

    kind: str
    message: str

    def as_dict(self) -> dict:
        """``{"kind": ..., "message": ...}``, as written to JSON."""
        return {"kind": self.kind, "message": self.message}

    def __str__(self) -> str:
        return self.message


def note(kind: str, message: str, warning: type[LinexportWarning] | None = None, stacklevel: int = 3) -> Note:
    """A :class:`Note`; with ``warning``, also issue that warning (``stacklevel`` counted from the caller)."""
    if warning is not None:
        warnings.warn(message, warning, stacklevel=stacklevel)
    return Note(kind, message)
