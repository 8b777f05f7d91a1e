"""State-space realizations and the python-control ``StateSpace`` objects made from them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MethodError, Note

__all__ = ["Realization", "finish_statespace", "named_statespace"]


@dataclass(frozen=True)
class Realization:
    """A state-space realization ẋ = A x + B u, y = C x + D u with its state names.

    Attributes
    ----------
    A, B, C, D : ndarray
    states : tuple of str
    reduction : str
        How it was obtained (e.g. ``"direct"``, ``"qz"``, ``"nullspace"``, ``"modal"``).
    notes : tuple of Note
        E.g. a fallback from the reduction that was asked for.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    reduction: str
    notes: tuple[Note, ...] = ()


def named_statespace(A, B, C, D, states, inputs, outputs):
    """A python-control StateSpace with names; a model without inputs or outputs gets a clear error."""
    import control as ct

    if len(inputs) == 0 or len(outputs) == 0:
        raise MethodError(f"a StateSpace needs at least one input and one output; this model has "
                          f"{len(inputs)} input(s) and {len(outputs)} output(s) (add them to the mechanism, "
                          "e.g. Mechanism.with_outputs)")
    return ct.ss(A, B, C, D, states=list(states), inputs=list(inputs), outputs=list(outputs))


def finish_statespace(sys, dt, meta):
    """Discretise (zero-order hold) if ``dt`` is given and attach linexport's metadata."""
    if dt is not None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) or dt <= 0:
            raise MethodError(f"dt: expected a positive sample time, received {dt!r}")
        sys = sys.sample(float(dt), method="zoh", copy_names=True)
        if not all(np.all(np.isfinite(M)) for M in (sys.A, sys.B, sys.C, sys.D)):
            raise MethodError(f"dt = {dt:g} s: the zero-order-hold discretisation overflows (exp(A dt) is not "
                              "finite); choose a sample time of the order of the model's time constants")
    sys.linexport_metadata = {**dict(meta), "dt": 0.0 if dt is None else float(dt)}
    return sys
