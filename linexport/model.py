r"""Mechanism description: a constrained multibody system as a CasADi graph.

A :class:`Mechanism` holds the symbolic ingredients of the equations of motion
of the paper (Gonzalez et al. 2017, Eq. 1),

.. math::

    \mathbf M(\mathbf q, \mathbf p)\,\ddot{\mathbf q}
        = \mathbf f(\mathbf q, \dot{\mathbf q}, \mathbf u, \mathbf p, t)
          - \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\lambda, \qquad
    \boldsymbol\Phi(\mathbf q, \mathbf p, t) = \mathbf 0,

with named generalized coordinates ``q`` (n), inputs ``u``, symbolic
parameters ``p`` and ``m`` holonomic constraints.  The parameters are CasADi
symbols, so one graph (and every CasADi ``Function`` derived from it) serves
all parameter values: :meth:`Mechanism.with_parameters` returns a new
mechanism that shares the graph and its compiled functions.

The graph is immutable once built.  Derived functions (Jacobians, Hessians of
``lambda^T Phi`` and so on) are created on first use by
:mod:`linexport.terms` and cached on the graph, never globally.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import re
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from .errors import ModelError, ParameterError

__all__ = ["Parameter", "Mechanism", "mechanism"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+\])?$")


@dataclass(frozen=True)
class Parameter:
    """A symbolic model parameter with its default value and admissible range.

    Parameters
    ----------
    name : str
        Identifier (letters, digits, underscore).
    default : float
        Value used when the caller does not give one.
    description : str
        One line for ``linexport models``; include the unit.
    lower, upper : float
        Admissible closed interval ``[lower, upper]``.
    positive : bool
        If true the value must be strictly greater than ``lower``.
    """

    name: str
    default: float
    description: str = ""
    lower: float = -math.inf
    upper: float = math.inf
    positive: bool = False

    def check(self, value: Any) -> float:
        """Return ``value`` as a float, or raise :class:`ParameterError`."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter {self.name!r}: expected a real number, received {value!r}"
            ) from None
        if not math.isfinite(v):
            raise ParameterError(f"parameter {self.name!r}: expected a finite number, received {v}")
        if v < self.lower or v > self.upper or (self.positive and v <= self.lower):
            lo = "(" if self.positive else "["
            raise ParameterError(
                f"parameter {self.name!r}: expected a value in {lo}{self.lower}, {self.upper}], "
                f"received {v}"
            )
        return v


class _Graph:
    """The symbolic graph shared by every parameterisation of a mechanism.

    Holds the CasADi symbols and expressions and a cache of derived
    ``casadi.Function`` objects (filled by :mod:`linexport.terms`).
    Not part of the public API.
    """

    def __init__(self, q, qd, u, p, t, M, f, phi, outputs, lam):
        self.q, self.qd, self.u, self.p, self.t, self.lam = q, qd, u, p, t, lam
        self.M, self.f, self.phi = M, f, phi
        self.outputs = outputs
        self.sym = ca.SX if isinstance(q, ca.SX) else ca.MX
        self.functions: dict[tuple, ca.Function] = {}
        # base functions, the only entry points into the user's expressions
        self.M_fun = ca.Function("M", [q, p], [M], ["q", "p"], ["M"])
        self.f_fun = ca.Function("f", [q, qd, u, p, t], [f], ["q", "qd", "u", "p", "t"], ["f"])
        self.phi_fun = ca.Function("Phi", [q, p, t], [phi], ["q", "p", "t"], ["Phi"])
        h = ca.vertcat(*outputs.values()) if outputs else self.sym(0, 1)
        self.h = h
        self.h_fun = ca.Function("h", [q, qd, u, p, t, lam], [h], ["q", "qd", "u", "p", "t", "lam"], ["y"])
        self.lambda_outputs = frozenset(k for k, e in outputs.items() if lam.numel() and ca.depends_on(e, lam))
        #: the element groups of an assembled model (:mod:`linexport.assembly`), whose derivatives are
        #: assembled from the elements' own; None for a hand-written graph
        self.assembly = None
        self._rest = None

    def at_rest(self) -> "_Graph":
        """The variant of an assembled graph whose derived functions hold at q̇ = 0 only (the elements'
        velocity terms left out, :meth:`linexport.assembly._Assembled.at_rest`), with its own cache of
        derived functions; the graph itself if it is not assembled."""
        if self.assembly is None:
            return self
        if self._rest is None:
            rest = copy.copy(self)
            rest.functions, rest.assembly = {}, self.assembly.at_rest()
            rest._rest = rest
            self._rest = rest
        return self._rest


@dataclass(frozen=True, eq=False)
class Mechanism:
    """A constrained mechanism with bound parameter values.

    Create one with :func:`mechanism` (or a gallery factory such as
    ``linexport.models.fourbar.build``); do not call the constructor directly.

    Attributes
    ----------
    name : str
        Model name (a valid identifier).
    coordinates : tuple of str
        Names of the n generalized coordinates, in order.
    inputs : tuple of str
        Names of the inputs u.
    parameters : tuple of Parameter
        Symbolic parameters, in the order of the symbol vector ``p``.
    parameter_values : numpy.ndarray
        Current values of the parameters (read-only).
    q_guess : numpy.ndarray
        Default initial guess for the static equilibrium (read-only).
    structure : Mapping
        Structural options that shaped the graph (e.g. the four-bar's N).
    """

    name: str
    coordinates: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[Parameter, ...]
    parameter_values: np.ndarray
    q_guess: np.ndarray
    structure: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    graph: _Graph = field(default=None, repr=False)

    @property
    def n(self) -> int:
        """Number of generalized coordinates."""
        return len(self.coordinates)

    @property
    def m(self) -> int:
        """Number of constraint equations."""
        return int(self.graph.phi.numel())

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return len(self.inputs)

    @property
    def outputs(self) -> tuple[str, ...]:
        """Names of the declared outputs y = h(q, q̇, u, p, t), in order."""
        return tuple(self.graph.outputs)

    @property
    def parameter_dict(self) -> dict[str, float]:
        """Structural options and parameter values by name (a fresh dict)."""
        d = dict(self.structure)
        d.update({p.name: float(v) for p, v in zip(self.parameters, self.parameter_values)})
        return d

    @property
    def symbols(self):
        """The graph's symbols (q, qd, u, p, t, lam), for writing further outputs (:meth:`with_outputs`)."""
        from types import SimpleNamespace

        g = self.graph
        return SimpleNamespace(q=g.q, qd=g.qd, u=g.u, p=g.p, t=g.t, lam=g.lam)

    def with_outputs(self, outputs: Mapping[str, Any], *, replace: bool = False) -> "Mechanism":
        """A copy with further outputs (or only these, with ``replace``), as expressions of :attr:`symbols`.

        Outputs that use ``symbols.lam`` are reaction forces, linearized by the
        RCS method only.  The new mechanism has its own graph (its derivative
        functions are compiled again on first use).
        """
        g = self.graph
        merged = {} if replace else dict(g.outputs)
        for key, expr in outputs.items():
            if key in merged:
                raise ModelError(f"output {key!r} exists already; pass replace=True to redefine the outputs")
            _check_names([key], 1, "outputs")
            expr = _expression(expr, g.sym, f"output {key!r}")
            if expr.numel() != 1:
                raise ModelError(f"output {key!r}: expected a scalar expression, received shape {expr.shape}")
            merged[key] = expr
        try:
            graph = _Graph(g.q, g.qd, g.u, g.p, g.t, g.M, g.f, g.phi, MappingProxyType(merged), g.lam)
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[-1]
            raise ModelError(f"model {self.name!r}: outputs use undeclared symbols ({first})") from None
        graph.assembly = g.assembly
        return dataclasses.replace(self, graph=graph)

    @functools.cached_property
    def _coordinate_index(self) -> dict[str, int]:
        return {c: i for i, c in enumerate(self.coordinates)}

    @property
    def derivatives(self) -> str:
        """How the derivative terms are made: ``"elements"`` (assembled from element functions by
        scatter-add, :mod:`linexport.assembly`) or ``"graph"`` (CasADi AD of the global graph)."""
        return "graph" if self.graph.assembly is None else "elements"

    def index(self, coordinate: str) -> int:
        """Position of a coordinate, or :class:`ModelError` naming the valid ones."""
        try:
            return self._coordinate_index[coordinate]
        except (KeyError, TypeError):
            raise ModelError(
                f"model {self.name!r} has no coordinate {coordinate!r}; "
                f"expected one of {', '.join(self.coordinates)}"
            ) from None

    def with_parameters(self, **values: float) -> "Mechanism":
        """Return a copy with some parameter values changed; the graph is shared."""
        known = {p.name: i for i, p in enumerate(self.parameters)}
        new = np.array(self.parameter_values, dtype=float)
        for key, value in values.items():
            if key not in known:
                raise ParameterError(
                    f"model {self.name!r} has no parameter {key!r}; expected one of "
                    f"{', '.join(known) or '(none)'}"
                )
            new[known[key]] = self.parameters[known[key]].check(value)
        new.flags.writeable = False
        return dataclasses.replace(self, parameter_values=new)

    def with_parameter_values(self, values: Sequence[float]) -> "Mechanism":
        """Return a copy with every parameter's value, in declared order (a row of a batch); the graph is
        shared."""
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.size != len(self.parameters):
            raise ParameterError(f"model {self.name!r}: expected {len(self.parameters)} parameter values, "
                                 f"received {values.size}")
        return self.with_parameters(**{p.name: float(v) for p, v in zip(self.parameters, values)})

    def guess(self, q: Sequence[float] | Mapping[str, float] | None = None) -> np.ndarray:
        """An initial guess as an array: the default, a full vector, or overrides by name."""
        if q is None:
            return np.array(self.q_guess, dtype=float)
        if isinstance(q, Mapping):
            out = np.array(self.q_guess, dtype=float)
            for key, value in q.items():
                i = self.index(key)  # an unknown name is a ModelError (a ValueError) naming the known ones
                try:
                    out[i] = float(value)
                except (TypeError, ValueError):
                    raise ModelError(f"initial guess for {key!r}: expected a real number, received {value!r}") from None
            if not np.all(np.isfinite(out)):
                raise ModelError(f"initial guess for {self.name!r}: expected finite values")
            return _representable(out, self.name)
        try:
            out = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ModelError(f"initial guess for {self.name!r}: expected {self.n} numbers") from None
        if out.shape != (self.n,):
            raise ModelError(
                f"initial guess for {self.name!r}: expected {self.n} values, received {out.size}"
            )
        if not np.all(np.isfinite(out)):
            raise ModelError(f"initial guess for {self.name!r}: expected finite values, received {out.tolist()}")
        return _representable(out, self.name)


#: Largest |coordinate| of a guess: beyond it eps·|q| exceeds 1e-4 and the equilibrium has no digits left.
GUESS_MAX = 1e12


def _representable(q: np.ndarray, name: str) -> np.ndarray:
    big = float(np.max(np.abs(q))) if q.size else 0.0
    if big > GUESS_MAX:
        raise ModelError(f"initial guess for {name!r}: a coordinate of {big:.3g} leaves no digits (double precision "
                         f"resolves it to {big * np.finfo(float).eps:.1e}); expected |q| <= {GUESS_MAX:g}")
    return q


def _column_symbol(x, what: str, sym) -> Any:
    if x is None:
        return sym(0, 1)
    if not isinstance(x, sym):
        raise ModelError(f"{what}: expected a casadi.{sym.__name__} symbol, received {type(x).__name__}")
    if x.size2() != 1 or not x.is_valid_input():
        raise ModelError(f"{what}: expected a column vector of purely symbolic entries")
    return x


def _expression(x, sym, what: str):
    try:
        if isinstance(x, (list, tuple)):  # a list of scalar expressions or numbers: a column
            return ca.vertcat(*[sym(e) for e in x]) if len(x) else sym(0, 1)
        return sym(x)
    except (NotImplementedError, TypeError, ValueError, RuntimeError):
        raise ModelError(f"{what}: expected a casadi.{sym.__name__} expression (or numbers), "
                         f"received {type(x).__name__}") from None


def _check_names(names: Sequence[str], size: int, what: str) -> tuple[str, ...]:
    if isinstance(names, str) or not isinstance(names, (list, tuple)):
        raise ModelError(f"{what}: expected a list of {size} names, received {names!r}")
    names = tuple(str(s) for s in names)
    if len(names) != size:
        raise ModelError(f"{what}: expected {size} names, received {len(names)}")
    for s in names:
        if not _NAME.match(s):
            raise ModelError(f"{what}: name {s!r} is not an identifier (letters, digits, _)")
    if len(set(names)) != len(names):
        raise ModelError(f"{what}: names must be unique, received {names}")
    return names


def mechanism(
    name: str,
    *,
    q,
    qd,
    M,
    f,
    phi,
    coordinates: Sequence[str],
    q_guess: Sequence[float],
    u=None,
    inputs: Sequence[str] = (),
    p=None,
    parameters: Sequence[Parameter] = (),
    t=None,
    outputs: Mapping[str, Any] | None = None,
    lam=None,
    structure: Mapping[str, Any] | None = None,
) -> Mechanism:
    """Build a :class:`Mechanism` from CasADi symbols and expressions.

    Parameters
    ----------
    name : str
        Model name; an identifier, since it becomes file and C names on export.
    q, qd : casadi.SX or casadi.MX
        Column symbols of the coordinates and velocities (n each).
    M : casadi expression
        n×n mass matrix M(q, p) (Eq. 1a).
    f : casadi expression or list of them
        n-vector of applied and velocity-dependent forces f(q, q̇, u, p, t).
    phi : casadi expression, list of them, or None
        m-vector of holonomic constraints Φ(q, p, t) = 0 (Eq. 1b); None (or
        an empty list) for an unconstrained mechanism.

    The equations of motion are those of Eq. 1 with this sign convention:
    M q̈ + Φ_qᵀ λ = f, Φ = 0 — applied forces (gravity, springs, inputs) and
    the quadratic-velocity forces go into f with the sign that makes them
    accelerate q; λ are the multipliers of the constraints as written.
    coordinates : sequence of str
        Names of the coordinates.
    q_guess : sequence of float
        Default initial guess for the static equilibrium.
    u, inputs : symbol and names, optional
        Inputs entering ``f``.
    p, parameters : symbol and sequence of Parameter, optional
        Symbolic parameters, with defaults and bounds.
    t : symbol, optional
        Time symbol (scalar) if ``f`` or ``phi`` depend on time.
    outputs : mapping of str to expression, optional
        Scalar output expressions y = h(q, q̇, u, p, t, λ).
    lam : symbol, optional
        Column symbol of the m Lagrange multipliers, if outputs use them
        (reaction forces; only the RCS method linearizes those).
    structure : mapping, optional
        Structural options that shaped the graph (reported, not symbolic).

    Raises
    ------
    ModelError
        On wrong shapes, non-symbolic inputs, a mass matrix or constraint that
        depends on velocities or inputs, or malformed names.
    """
    if not isinstance(name, str) or not _NAME.match(name) or "[" in name:
        raise ModelError(f"model name: expected an identifier, received {name!r}")
    sym = ca.SX if isinstance(q, ca.SX) else ca.MX
    q = _column_symbol(q, "q", sym)
    n = q.numel()
    qd = _column_symbol(qd, "qd", sym)
    u = _column_symbol(u, "u", sym)
    p = _column_symbol(p, "p", sym)
    t = sym.sym("t") if t is None else _column_symbol(t, "t", sym)
    if qd.numel() != n:
        raise ModelError(f"qd: expected {n} entries (one per coordinate), received {qd.numel()}")
    if t.numel() != 1:
        raise ModelError(f"t: expected a scalar symbol, received {t.numel()} entries")
    phi = sym(0, 1) if phi is None else phi  # an unconstrained mechanism
    M, f, phi = (_expression(x, sym, what) for x, what in ((M, "M"), (f, "f"), (phi, "phi")))
    if M.shape != (n, n):
        raise ModelError(f"M: expected shape ({n}, {n}), received {M.shape}")
    if f.shape != (n, 1):
        raise ModelError(f"f: expected a column of {n} entries, received shape {f.shape}")
    if phi.size2() != 1 and phi.numel() > 0:
        raise ModelError(f"phi: expected a column vector, received shape {phi.shape}")
    phi = ca.reshape(phi, phi.numel(), 1)
    for expr, what in ((M, "M"), (phi, "phi")):
        for other, oname in ((qd, "qd"), (u, "u")):
            if other.numel() and ca.depends_on(expr, other):
                raise ModelError(f"{what} must not depend on {oname}")
    if ca.depends_on(M, t):
        raise ModelError("M must not depend on t")
    lam = sym.sym("lam", phi.numel()) if lam is None else _column_symbol(lam, "lam", sym)
    if lam.numel() != phi.numel():
        raise ModelError(f"lam: expected {phi.numel()} entries (one per constraint), received {lam.numel()}")
    for expr, what in ((M, "M"), (f, "f"), (phi, "phi")):
        if lam.numel() and ca.depends_on(expr, lam):
            raise ModelError(f"{what} must not depend on lam (the multipliers may enter outputs only)")
    coordinates = _check_names(coordinates, n, "coordinates")
    inputs = _check_names(inputs, u.numel(), "inputs")
    parameters = tuple(parameters)
    if not all(isinstance(prm, Parameter) for prm in parameters):
        raise ModelError("parameters: expected linexport.Parameter specs")
    if len(parameters) != p.numel():
        raise ModelError(f"parameters: expected {p.numel()} Parameter specs, received {len(parameters)}")
    _check_names([prm.name for prm in parameters], p.numel(), "parameters")
    values = np.array([prm.check(prm.default) for prm in parameters], dtype=float)
    values.flags.writeable = False
    try:
        guess = np.array(q_guess, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelError(f"q_guess: expected {n} real numbers, received {q_guess!r}") from None
    if guess.shape != (n,) or not np.all(np.isfinite(guess)):
        raise ModelError(f"q_guess: expected {n} finite values, received {np.asarray(q_guess).tolist()}")
    guess.flags.writeable = False
    outs = {}
    for key, expr in (outputs or {}).items():
        _check_names([key], 1, "outputs")
        expr = _expression(expr, sym, f"output {key!r}")
        if expr.numel() != 1:
            raise ModelError(f"output {key!r}: expected a scalar expression, received shape {expr.shape}")
        outs[key] = expr
    try:
        graph = _Graph(q, qd, u, p, t, M, f, phi, MappingProxyType(outs), lam)
    except RuntimeError as exc:  # free symbols not among the declared inputs
        first = str(exc).strip().splitlines()[-1]
        raise ModelError(f"model {name!r}: expressions use undeclared symbols ({first})") from None
    return Mechanism(
        name=name,
        coordinates=coordinates,
        inputs=inputs,
        parameters=parameters,
        parameter_values=values,
        q_guess=guess,
        structure=MappingProxyType(dict(structure or {})),
        graph=graph,
    )
