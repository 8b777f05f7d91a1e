"""State-space realizations and the python-control ``StateSpace`` objects made from them."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import MethodError, Note

__all__ = ["Realization", "finish_statespace", "named_statespace", "plant_name"]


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
    """A python-control StateSpace with named signals; a model without outputs gets a clear error.

    A model without inputs gives an autonomous plant (B and D with no columns: for observers, Kalman filters
    and stability), except with exactly one output, which python-control 0.10 cannot hold (it reads a
    (1, 0) matrix as MATLAB's empty ``[]``, shape (0, 0)).  The system itself is named after its model and
    method by :func:`finish_statespace`.
    """
    import control as ct

    if len(outputs) == 0:
        raise MethodError("a StateSpace needs at least one output; this model has none (add them to the "
                          "mechanism, e.g. Mechanism.with_outputs)")
    if len(inputs) == 0 and len(outputs) == 1:
        raise MethodError(f"a StateSpace without inputs needs two or more outputs (python-control 0.10 reads a "
                          f"1 x 0 matrix as empty); this model has 0 inputs and 1 output ({outputs[0]!r}): add an "
                          "output (Mechanism.with_outputs), or export the Linearization itself "
                          "(linexport.export_fmu(lin, ...))")
    nx = np.asarray(A).shape[0]
    B = np.asarray(B, dtype=float).reshape(nx, len(inputs))
    D = np.asarray(D, dtype=float).reshape(len(outputs), len(inputs))
    return ct.ss(A, B, C, D, states=list(states), inputs=list(inputs), outputs=list(outputs))


def plant_name(model: str, method: str) -> str:
    """The name of a plant linexport makes: ``model_method`` (e.g. ``fourbar_mcs``) as an identifier.

    python-control prefixes the signals of interconnected systems with it (``fourbar_mcs_B_x``
    instead of ``sys[2]_B_x``); characters other than letters, digits and ``_`` become ``_``.
    """
    name = re.sub(r"\W", "_", "_".join(part for part in (model, method) if part), flags=re.ASCII)
    return f"_{name}" if name[:1].isdigit() else name


def finish_statespace(sys, dt, meta):
    """Name the system after ``meta``'s model and method (:func:`plant_name`; python-control's default name
    where ``meta`` has no model), discretise (zero-order hold) if ``dt`` is given and attach linexport's
    metadata."""
    name = plant_name(meta["model"], meta.get("method", "")) if meta.get("model") else sys.name
    if dt is not None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) or dt <= 0:
            raise MethodError(f"dt: expected a positive sample time, received {dt!r}")
        sys = sys.sample(float(dt), method="zoh", copy_names=True, name=name)
        if not all(np.all(np.isfinite(M)) for M in (sys.A, sys.B, sys.C, sys.D)):
            raise MethodError(f"dt = {dt:g} s: the zero-order-hold discretisation overflows (exp(A dt) is not "
                              "finite); choose a sample time of the order of the model's time constants")
    else:
        sys.name = name
    sys.linexport_metadata = {**dict(meta), "dt": 0.0 if dt is None else float(dt)}
    return sys
