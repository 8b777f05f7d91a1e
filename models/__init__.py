"""The linexport model gallery.

Each model is a module with ``NAME``, ``DESCRIPTION``, ``STRUCTURE`` (integer
options that shape the graph, with their defaults), ``PARAMETERS`` (symbolic
parameters, :class:`linexport.Parameter`) and a factory ``build(**values)``
returning a :class:`linexport.Mechanism`.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from ..errors import ModelError, ParameterError

__all__ = ["available", "get", "build", "guess"]

_MODULES = ("fourbar", "flexible_pendulum")


def available() -> tuple[str, ...]:
    """Names of the gallery models."""
    return _MODULES


def get(name: str) -> ModuleType:
    """The module of a gallery model, or :class:`ModelError` listing the known ones."""
    if name not in _MODULES:
        raise ModelError(f"unknown model {name!r}; expected one of {', '.join(_MODULES)}")
    return importlib.import_module(f"{__name__}.{name}")


def build(name: str, **values):
    """Build a gallery model from structural options and parameter values.

    Values for structural options (e.g. the four-bar's ``N``) must be
    integers; all others are checked against the model's parameters.
    """
    module = get(name)
    known = set(module.STRUCTURE) | {p.name for p in module.PARAMETERS}
    for key in values:
        if key not in known:
            raise ParameterError(
                f"model {name!r} has no parameter {key!r}; expected one of {', '.join(sorted(known))}"
            )
    kwargs = {}
    for key, value in values.items():
        if key in module.STRUCTURE:
            kind = module.STRUCTURE[key][0]
            try:
                as_float = float(value)
            except (TypeError, ValueError):
                as_float = float("nan")
            if not as_float.is_integer():
                raise ParameterError(f"model {name!r}: {key} must be an integer, received {value!r}")
            kwargs[key] = kind(as_float)
        else:
            kwargs[key] = value
    return module.build(**kwargs)


def guess(name: str, mech, values: dict):
    """An equilibrium guess from coordinate overrides, through the model's own ``guess`` if it has one.

    (The four-bar's, for instance, places the whole linkage at a given ``phi``
    instead of moving the angle coordinate alone.)
    """
    module = get(name)
    if hasattr(module, "guess"):
        return module.guess(mech, values)
    return mech.guess(values)
