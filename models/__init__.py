"""The linexport model gallery, and the models users bring.

Every command and :func:`build` find a model through :func:`resolve`, which
accepts, in this order:

``NAME``
    a gallery model (:func:`available`), then a model registered by an entry
    point of the group ``linexport.models`` (:data:`ENTRY_POINT_GROUP`): the
    entry point's name is the model's, its value a ``module:function`` or a
    module, as below.
``module:function``, ``path/to/file.py:function``
    a callable returning a :class:`linexport.Mechanism`.  Its keyword
    parameters with an ``int`` default are the model's structural options;
    values for its other keyword parameters are passed to it; every other
    name is a parameter of the mechanism it returns, set through
    :meth:`linexport.Mechanism.with_parameters` (so those names are checked
    only once the function has been called with the structural options).
    ``function`` may be dotted (``module:Class.build``).
``module``, ``path/to/file.py``, ``module:NAME``
    a module or object with the gallery protocol (below).  A bare name is
    never imported (it would shadow typos of gallery names): a top-level
    module is named by its file, or by ``module:build``, a function.

A file is imported once per process under a name of its own (like an
import: a later edit needs a new process); its directory is not added to
``sys.path``.

The gallery protocol: ``STRUCTURE`` (integer options that shape the graph,
``{name: (int, default, description)}``), ``PARAMETERS`` (symbolic
parameters, :class:`linexport.Parameter`), a factory ``build(**values)``
returning a :class:`linexport.Mechanism`, and optionally ``DESCRIPTION``
(default: the first line of the docstring) and ``guess(mech, values)``, an
equilibrium guess from coordinate overrides.  The gallery modules also have
``NAME``.

An entry point that cannot be loaded does not hide the others:
:func:`catalog` lists it as :class:`Unavailable` with its error.  An entry
point named like a gallery model (or like an earlier entry point) is not used;
a :class:`linexport.ModelClashWarning` says so.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import math
import os
import sys
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType, ModuleType
from typing import Any

import numpy as np

from ..errors import LinexportError, ModelClashWarning, ModelError, ParameterError
from ..model import Mechanism, Parameter

__all__ = ["ENTRY_POINT_GROUP", "Model", "Unavailable", "available", "build", "catalog", "get", "guess", "resolve"]

#: The entry-point group of installed models: ``[project.entry-points."linexport.models"]`` in pyproject.toml.
ENTRY_POINT_GROUP = "linexport.models"

_MODULES = ("fourbar", "flexible_pendulum", "pendulum", "andrews", "bricard", "flyball", "slider_crank", "cartpole", "ziegler",
            "truss_boom")

_PROTOCOL = "build, STRUCTURE, PARAMETERS; optionally DESCRIPTION, guess, STOP_TIME"


@dataclass(frozen=True)
class Model:
    """A model found by :func:`resolve`: its options, its parameters and how to build it.

    Attributes
    ----------
    name : str
        The name it was resolved by: a gallery or entry-point name, or the
        target as written (``"pkg.mod:build"``).
    description : str
        One line: the module's ``DESCRIPTION`` or the first line of a docstring.
    structure : Mapping of str to (type, default, str)
        Structural options (integers that shape the graph): type, default, meaning.
    parameters : tuple of Parameter or None
        The symbolic parameters, or None where they are known only from the
        built mechanism (a function).
    keywords : tuple of str
        The other keyword arguments of :attr:`factory` that :meth:`build`
        passes on (a module's parameters; a function's keyword parameters
        without an ``int`` default).
    factory : callable
        The model's own ``build`` (a module's) or the function itself.
    guesser : callable or None
        The module's ``guess(mech, values)``, if it has one.
    source : str
        ``"gallery"``, ``"entry point DIST"`` or ``"module:function"``.
    origin : str
        Where the model is defined, as a target: ``"linexport.models.fourbar"``,
        an entry point's value, or the target as written.
    stop_time : float or None
        The span [s] of a simulation of the model that means something, where the model says (a module's
        ``STOP_TIME``; a nonlinear FMU's DefaultExperiment takes it, 10 s otherwise).
    """

    name: str
    description: str
    structure: Mapping[str, tuple]
    parameters: tuple[Parameter, ...] | None
    keywords: tuple[str, ...]
    factory: Callable[..., Any]
    guesser: Callable[[Mechanism, dict], np.ndarray] | None
    source: str
    origin: str
    stop_time: float | None = None

    def build(self, **values: Any) -> Mechanism:
        """Build the mechanism from structural options and parameter values.

        Parameters
        ----------
        **values
            Structural options (integral values), keyword arguments of
            :attr:`factory` and, for a function, parameters of the mechanism
            it returns.

        Returns
        -------
        Mechanism

        Raises
        ------
        ParameterError
            A name the model does not know (the message lists the known ones),
            or a structural option that is not an integer.
        ModelError
            The factory failed with an error that is not linexport's (a user
            model's bug, named with its model), or returned something other
            than a :class:`linexport.Mechanism`.
        """
        passed = set(self.structure) | set(self.keywords)
        if self.parameters is not None:
            self._check_names(values, passed | {p.name for p in self.parameters})
        kwargs = {key: self._integer(key, value) if key in self.structure else value
                  for key, value in values.items() if key in passed}
        mech = self._call(kwargs)
        later = {key: value for key, value in values.items() if key not in passed}
        if later:
            self._check_names(later, passed | {p.name for p in mech.parameters})
            mech = mech.with_parameters(**later)
        return mech

    def guess(self, mech: Mechanism, values: Mapping[str, float] | None = None) -> np.ndarray:
        """An equilibrium guess from coordinate overrides, through the model's own ``guess`` if it has one.

        (The four-bar's, for instance, places the whole linkage at a given
        ``phi`` instead of moving the angle coordinate alone.)

        Parameters
        ----------
        mech : Mechanism
            The mechanism :meth:`build` returned.
        values : mapping of str to float, optional
            Coordinate overrides by name.

        Returns
        -------
        numpy.ndarray
            The guess q.
        """
        values = dict(values or {})
        return mech.guess(values) if self.guesser is None else self.guesser(mech, values)

    def _check_names(self, values: Mapping[str, Any], known: set[str]) -> None:
        for key in values:
            if key not in known:
                raise ParameterError(f"model {self.name!r} has no parameter {key!r}; expected one of "
                                     f"{', '.join(sorted(known)) or '(none)'}")

    def _integer(self, key: str, value: Any) -> int:
        try:
            as_float = float(value)
        except (TypeError, ValueError):
            as_float = float("nan")
        if not as_float.is_integer():
            raise ParameterError(f"model {self.name!r}: {key} must be an integer, received {value!r}")
        return self.structure[key][0](as_float)

    def _call(self, kwargs: dict) -> Mechanism:
        try:
            mech = self.factory(**kwargs)
        except LinexportError:
            raise
        except Exception as exc:
            if self.source == "gallery":  # a bug of linexport's: the command line reports it as one
                raise
            raise ModelError(f"{self._label()} failed with {type(exc).__name__}: {exc}") from exc
        if not isinstance(mech, Mechanism):
            raise ModelError(f"{self._label()} returned {type(mech).__name__}; expected a linexport.Mechanism "
                             "(made by lx.mechanism)")
        return mech

    def _label(self) -> str:
        return f"model {self.name!r}" + ("" if self.origin == self.name else f" ({self.origin})")


@dataclass(frozen=True)
class Unavailable:
    """An entry-point model :func:`catalog` found but cannot offer.

    Attributes
    ----------
    name : str
        The entry point's name.
    source : str
        ``"entry point DIST"``.
    reason : str
        Why: its error on loading, or the model whose name it shares.
    """

    name: str
    source: str
    reason: str


def available() -> tuple[str, ...]:
    """Names of the gallery models (entry-point models too: :func:`catalog`)."""
    return _MODULES


def get(name: str) -> ModuleType:
    """The module of a gallery model, or :class:`ModelError` listing the known ones."""
    if name not in _MODULES:
        raise ModelError(f"unknown model {name!r}; expected one of {', '.join(_MODULES)}")
    return importlib.import_module(f"{__name__}.{name}")


def resolve(name: str) -> Model:
    """The model of a name: gallery, entry point, ``module:function``, file or module (see the module text).

    Parameters
    ----------
    name : str
        ``"fourbar"``, an entry point's name, ``"pkg.mod:build"``,
        ``"path/to/file.py:build"``, ``"pkg.mod"`` or ``"path/to/file.py"``.

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        An unknown name, a module that cannot be imported, a missing
        attribute, or an object that is neither a callable nor a module with
        the gallery protocol.
    """
    if ":" in name:  # a target: entry points are not searched
        return _target(name)
    found = _entry_points()
    points = found.get(name, [])
    _shadowed(name, points)
    if name in _MODULES:
        return _gallery(name)
    if points:
        return _from_entry_point(points[0])
    if name.endswith(".py") or "." in name:
        return _target(name)
    installed = ", ".join(sorted(set(found) - set(_MODULES))) or "none installed"
    raise ModelError(f"unknown model {name!r}; expected a gallery model ({', '.join(_MODULES)}), an entry-point "
                     f"model ({installed}), or module:function (also path/to/file.py:function)")


def catalog() -> tuple[Model | Unavailable, ...]:
    """Every model to list: the gallery's, then the entry points' by name (one that cannot be used as Unavailable).

    Loading every entry point imports its module.  An entry point named like
    a gallery model or an earlier entry point also issues a
    :class:`linexport.ModelClashWarning`.

    Returns
    -------
    tuple of Model or Unavailable
    """
    out: list[Model | Unavailable] = [_gallery(name) for name in _MODULES]
    for name, points in sorted(_entry_points().items()):
        out += _shadowed(name, points)
        if name not in _MODULES:
            try:
                out.append(_from_entry_point(points[0]))
            except ModelError as exc:
                out.append(Unavailable(name, _source(points[0]), str(exc)))
    return tuple(out)


def build(name: str, **values: Any) -> Mechanism:
    """Build a model by name: ``resolve(name).build(**values)`` (see :meth:`Model.build`)."""
    return resolve(name).build(**values)


def guess(name: str, mech: Mechanism, values: Mapping[str, float]) -> np.ndarray:
    """An equilibrium guess for a model by name: ``resolve(name).guess(mech, values)`` (see :meth:`Model.guess`)."""
    return resolve(name).guess(mech, values)


def _gallery(name: str) -> Model:
    return _protocol(name, get(name), "gallery", f"{__name__}.{name}")


def _entry_points() -> dict[str, list[importlib.metadata.EntryPoint]]:
    """The group's entry points by name, in the order found (a distribution seen twice on sys.path, once)."""
    out: dict[str, list[importlib.metadata.EntryPoint]] = {}
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        same = out.setdefault(point.name, [])
        if not any(p.value == point.value and _source(p) == _source(point) for p in same):
            same.append(point)
    return out


def _source(point: importlib.metadata.EntryPoint) -> str:
    return f"entry point {point.dist.name if point.dist is not None else '(unknown distribution)'}"


def _shadowed(name: str, points: list) -> list[Unavailable]:
    """The entry points of ``name`` that are not used, each with a ModelClashWarning."""
    if name in _MODULES:
        winner, unused = f"the gallery model {name!r}", points
    elif points:
        winner, unused = f"the {_source(points[0])} ({points[0].value})", points[1:]
    else:
        return []
    out = []
    for point in unused:
        reason = f"the {_source(point)} ({point.value}) is not used: its name is taken by {winner}"
        warnings.warn(f"model {name!r}: {reason}", ModelClashWarning, stacklevel=3)
        out.append(Unavailable(name, _source(point), reason))
    return out


def _from_entry_point(point: importlib.metadata.EntryPoint) -> Model:
    try:
        obj = point.load()
    except Exception as exc:  # the distribution's code, whatever it raises: the model cannot be loaded
        raise ModelError(f"model {point.name!r} ({_source(point)}): cannot load {point.value} "
                         f"({type(exc).__name__}: {exc})") from exc
    return _model(point.name, obj, _source(point), point.value)


def _target(text: str) -> Model:
    """``module[:attr]`` or ``file.py[:attr]`` (the last colon separates the attribute: Windows drives work)."""
    where, attr = text.rsplit(":", 1) if ":" in text else (text, None)
    if attr is not None and not attr:
        raise ModelError(f"model {text!r}: expected module:function, received nothing after the colon")
    module = _load_file(text, where) if where.endswith(".py") else _import(text, where)
    obj = module
    for part in attr.split(".") if attr else ():
        try:
            obj = getattr(obj, part)
        except AttributeError:
            defined = sorted(key for key, value in vars(module).items() if inspect.isfunction(value)
                             and value.__module__ == module.__name__ and not key.startswith("_"))
            raise ModelError(f"model {text!r}: {where} has no attribute {attr!r}; expected a function returning a "
                             f"linexport.Mechanism (its functions: {', '.join(defined) or 'none'})") from None
    return _model(text, obj, "module:function", text)


def _import(text: str, module: str) -> ModuleType:
    try:
        return importlib.import_module(module)
    except Exception as exc:  # the user's code, whatever it raises
        raise ModelError(f"model {text!r}: cannot import module {module!r} ({type(exc).__name__}: {exc})") from exc


def _load_file(text: str, path: str) -> ModuleType:
    full = os.path.abspath(path)
    if not os.path.isfile(full):
        raise ModelError(f"model {text!r}: no file {full}; expected path/to/file.py:function")
    key = f"linexport_file_{hashlib.sha1(full.encode()).hexdigest()[:12]}"
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, full)
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module  # before running it, as an import does (dataclasses, pickling look it up)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # the user's code, whatever it raises
        del sys.modules[key]
        raise ModelError(f"model {text!r}: cannot run {full} ({type(exc).__name__}: {exc})") from exc
    return module


def _model(name: str, obj: Any, source: str, origin: str) -> Model:
    """A module or object with the gallery protocol, or a function."""
    if isinstance(obj, ModuleType) or callable(getattr(obj, "build", None)):
        return _protocol(name, obj, source, origin)
    if callable(obj):
        return _function(name, obj, source, origin)
    raise ModelError(f"model {name!r}: {origin} is of type {type(obj).__name__}; expected a function returning a "
                     f"linexport.Mechanism, or a module with the gallery protocol ({_PROTOCOL})")


def _protocol(name: str, obj: Any, source: str, origin: str) -> Model:
    missing = [key for key in ("build", "STRUCTURE", "PARAMETERS") if not hasattr(obj, key)]
    if missing:
        raise ModelError(f"model {name!r}: {origin} has no {', '.join(missing)}; expected module:function naming "
                         f"a function that returns a linexport.Mechanism, or a module with the gallery protocol "
                         f"({_PROTOCOL})")
    structure, parameters = obj.STRUCTURE, tuple(obj.PARAMETERS)
    if not isinstance(structure, Mapping) or not all(isinstance(v, tuple) and len(v) == 3 for v in structure.values()):
        raise ModelError(f"model {name!r}: {origin}.STRUCTURE: expected a mapping of option names to (type, default, "
                         f"description), received {structure!r}")
    if not all(isinstance(p, Parameter) for p in parameters):
        raise ModelError(f"model {name!r}: {origin}.PARAMETERS: expected linexport.Parameter objects, received "
                         f"{', '.join(sorted({type(p).__name__ for p in parameters}))}")
    helper = getattr(obj, "guess", None)
    if not callable(obj.build) or not (helper is None or callable(helper)):
        raise ModelError(f"model {name!r}: {origin}: build (and guess, if given) must be callable")
    stop = getattr(obj, "STOP_TIME", None)
    if stop is not None and (isinstance(stop, bool) or not isinstance(stop, (int, float)) or not stop > 0
                             or not math.isfinite(stop)):
        raise ModelError(f"model {name!r}: {origin}.STOP_TIME: expected a positive number of seconds, "
                         f"received {stop!r}")
    return Model(name, getattr(obj, "DESCRIPTION", None) or _first_line(obj.__doc__), MappingProxyType(dict(structure)),
                 parameters, tuple(p.name for p in parameters), obj.build, helper, source, origin,
                 None if stop is None else float(stop))


def _function(name: str, fn: Callable, source: str, origin: str) -> Model:
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):  # a callable without an introspectable signature: no keyword arguments
        named = []
    else:
        named = [p for p in signature.parameters.values()
                 if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)]
    structure = {p.name: (int, p.default, "structural option (an integer keyword argument)")
                 for p in named if type(p.default) is int}
    keywords = tuple(p.name for p in named if p.name not in structure)
    return Model(name, _first_line(fn.__doc__), MappingProxyType(structure), None, keywords, fn, None, source,
                 origin)


def _first_line(doc: str | None) -> str:
    return next((line.strip() for line in (doc or "").splitlines() if line.strip()), "")
