r"""The contract every linearization method implements, and the registry :func:`linexport.linearize` reads.

A method (the paper's MCS, RCS and UCS, or a user's own) is one
:class:`Method` object.  Given a mechanism and an operating point it returns
its **terms** — a :class:`MethodTerms`, the second-order form

.. math:: \mathbf M\,\delta\ddot{\mathbf x} + \mathbf C\,\delta\dot{\mathbf x}
          + \mathbf K\,\delta\mathbf x = \mathbf F\,\delta\mathbf u,
          \qquad \delta\mathbf q = \mathbf R\,\delta\mathbf x,

plus the constraint rows, rank, residuals and notes — and it says how the
rest of the pipeline treats them: its first-order **pencil** (E, A, B), the
names of its first-order **states**, the **output map** from those states
(output Jacobians ∂h/∂q, ∂h/∂q̇, ∂h/∂λ given), the **classifier** of its
spurious eigenvalues (:class:`linexport.eigen.Classifier`) and its
**realizations** as a state-space model.  The defaults below are those of a
second-order ODE in x (MCS, UCS); RCS overrides them for its descriptor form.

Adding a method means writing one such class and calling
:func:`register_method`; nothing else changes (see the README, "Architecture").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from numbers import Real
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..eigen import DENSE_EIG_MAX, Classifier, second_order_left
from ..equilibrium import OperatingPoint
from ..errors import MethodError, Note
from ..matrices import first_order_pencil, to_dense
from ..model import Mechanism
from ..systems.statespace import Realization

__all__ = ["Method", "MethodOptions", "MethodTerms", "Realization", "StructureChange", "TermDerivative", "get_method",
           "methods", "register_method", "unregister_method"]


@dataclass(frozen=True)
class MethodOptions:
    """Options every method has; a method's own options subclass this frozen dataclass.

    Parameters
    ----------
    rank_tol : float
        Relative tolerance of the rank decisions on Φ_q (also used for the
        equilibrium when :func:`linexport.linearize` computes it).
    """

    rank_tol: float = 1e-8

    def __post_init__(self):
        if isinstance(self.rank_tol, bool) or not isinstance(self.rank_tol, Real) or not (0 < self.rank_tol < 1):
            raise MethodError(f"rank_tol: expected a number in (0, 1), received {self.rank_tol!r}")

    def as_dict(self) -> dict:
        """The options by name (tuples as lists, for JSON)."""
        return {f.name: (list(v) if isinstance(v, tuple) else v) for f in fields(self)
                for v in (getattr(self, f.name),)}


def check_number(owner: str, name: str, value, lo: float, hi: float, open_lo: bool = True) -> float:
    """``value`` as a float in (lo, hi] (or [lo, hi]), else :class:`MethodError` naming ``owner name``."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value) \
            or value > hi or value < lo or (open_lo and value == lo):
        raise MethodError(f"{owner} {name}: expected a number in {'(' if open_lo else '['}{lo:g}, {hi:g}], "
                          f"received {value!r}")
    return float(value)


@dataclass(frozen=True, eq=False)
class MethodTerms:
    """What a method hands the linearizer.

    Attributes
    ----------
    M, C, K, F : numpy.ndarray or scipy.sparse.csc_array
        The second-order matrices in the method's variables x: dense arrays for a model of at most
        :data:`~linexport.matrices.DENSE_MAX` coordinates, ``csc_array`` beyond (the policy of
        :mod:`linexport.matrices`; so are R, Phi_q and V).
    R : numpy.ndarray or scipy.sparse.csc_array
        δq = R δx (n × len(x)): the velocity transformation of MCS, the identity
        where x = q.
    Phi_q : numpy.ndarray or scipy.sparse.csc_array
        The linearly independent rows of the constraint Jacobian at the
        operating point (all rows for a penalty method, whose classifier uses
        them), r × n.
    constraint_rows : tuple of int
        Which rows of Φ these are.
    constraint_rank : int
        Rank r of Φ_q; the degrees of freedom are n − r.
    states : tuple of str
        Names of x.
    operating_point : OperatingPoint
        The point actually linearized about (UCS: its penalty equilibrium).
    residuals : Mapping[str, float]
        Residuals of the method (e.g. ‖Φ_q R‖).
    notes : tuple of Note
    times : Mapping[str, float]
        Extra stages timed by the method (e.g. ``penalty_equilibrium``).
    V : numpy.ndarray, scipy.sparse.csc_array or None
        δq̇ = V δx + R δẋ: ∂q̇/∂x at fixed ẋ (MCS at a moving point, where q̇ = R(q) ż + s(q, t));
        None where it vanishes (at rest, or where x = q).
    options : MethodOptions or None
        The options as used, where the method resolved some (UCS ``alpha="auto"``); None: as given.
    magnitudes : callable or None
        Returns (|M|, |C|, |K|) of the terms each entry of M, C, K was summed from (for the rounding part
        of the error bounds, where sums cancel; called only when bounds are asked for); None: the
        entries' own magnitudes.
    first_order : FirstOrderTerms or None
        The first-order terms the static formulas were evaluated from (UCS: at its penalty multipliers),
        which :meth:`Method.term_derivatives` reuses; None where the method did not use them.
    """

    M: np.ndarray | sp.csc_array
    C: np.ndarray | sp.csc_array
    K: np.ndarray | sp.csc_array
    F: np.ndarray | sp.csc_array
    R: np.ndarray | sp.csc_array
    Phi_q: np.ndarray | sp.csc_array
    constraint_rows: tuple[int, ...]
    constraint_rank: int
    states: tuple[str, ...]
    operating_point: OperatingPoint
    residuals: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    notes: tuple[Note, ...] = ()
    times: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    V: np.ndarray | sp.csc_array | None = None
    options: MethodOptions | None = None
    magnitudes: Callable[[], tuple] | None = None
    first_order: object | None = None


@dataclass(frozen=True, eq=False)
class TermDerivative:
    """The directional derivatives of a method's terms along J displacements of q, as dense stacks.

    Without ``R``: dM, dC, dK (J × len(x) × len(x)) in the method's variables x, and dΦ_q of its retained
    constraint rows (J × r × n; None where the pencil has none).  With ``R`` (n × len(x), the basis of
    δq = R δx): the terms are congruences RᵀXR of full-coordinate matrices, and M, C, K are the nominal
    X (n × n) with ``dX`` their derivatives (J × n × n) and ``dR`` the basis's (J × n × len(x)), so that the
    change of wᴴ(RᵀXR)v is formed from vectors (O(J n² k) for k eigenvalues) without the J congruences."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Phi_q: np.ndarray | None = None
    R: np.ndarray | None = None
    dR: np.ndarray | None = None
    dM: np.ndarray | None = None
    dC: np.ndarray | None = None
    dK: np.ndarray | None = None


def _congruence_change(R, dR, X, dX, w, v) -> np.ndarray:
    """wᵀ δ(RᵀXR) v for each displacement (rows) and eigenvector pair (columns of w and v, w conjugated
    already): (δR w)ᵀ X R v + (R w)ᵀ δX R v + (R w)ᵀ X δR v."""
    Rw, Rv = R @ w, R @ v
    return (np.sum((dR @ w) * (X @ Rv)[None], axis=1) + np.sum(Rw[None] * (dX @ Rv), axis=1)
            + np.sum((X.T @ Rw)[None] * (dR @ v), axis=1))


class StructureChange(Exception):
    """Raised by :meth:`Method.term_derivatives` where the linearization's structure (the constraint rank,
    MCS's partition) may change within the displacements to first order: the eigenvalue bounds then
    re-evaluate the terms at the displaced points, where a change of structure makes them infinite."""


class Method:
    """Base class of a linearization method: the contract, with the defaults of a second-order ODE.

    Subclasses set :attr:`name`, :attr:`title`, :attr:`Options` and implement
    :meth:`terms`; they override the other hooks where their first-order form
    is not E = diag(I, M), A = [[0, I], [−K, −C]].
    """

    #: Registry key, lower case (``lx.linearize(mech, op, name)``).
    name: str = ""
    #: One line for listings.
    title: str = ""
    #: The options dataclass (a :class:`MethodOptions` subclass).
    Options: type = MethodOptions
    #: Whether the first-order states include the multipliers δλ (then reaction-force outputs are available).
    multipliers: bool = False
    #: Names accepted by ``to_statespace(reduction=...)`` besides ``"auto"``; the first is the default.
    reductions: tuple[str, ...] = ("direct",)

    def options(self, **given) -> MethodOptions:
        """Validated options; unknown names are a :class:`MethodError` listing the known ones."""
        names = {f.name for f in fields(self.Options)}
        unknown = sorted(set(given) - names)
        if unknown:
            raise MethodError(f"unknown option(s) {', '.join(unknown)} for method {self.name!r}; "
                              f"expected some of {', '.join(sorted(names))}")
        return self.Options(**given)

    def terms(self, mech: Mechanism, op: OperatingPoint, opts: MethodOptions, general: bool) -> MethodTerms:
        """The method's terms at ``op``; ``general`` selects the general formulas (Eqs. 5, 10, 15)."""
        raise NotImplementedError

    def pencil(self, terms: MethodTerms) -> tuple[sp.csc_array, sp.csc_array, sp.csc_array]:
        """(E, A, B) with E ẋ = A x + B u: E = diag(I, M), A = [[0, I], [−K, −C]], B = [0; F]."""
        return first_order_pencil(terms.M, terms.C, terms.K, terms.F)

    def left_of(self, terms: MethodTerms):
        """(s, V) ↦ left eigenvectors of :meth:`pencil` from its right ones, None where its structure does not
        give them (:func:`~linexport.eigen.second_order_left`: symmetric M, C, K)."""
        return second_order_left(terms.M, terms.C, terms.K)

    def state_names(self, terms: MethodTerms) -> tuple[str, ...]:
        """Names of the first-order states: x and ẋ (``<x>_dot``)."""
        return (*terms.states, *(f"{s}_dot" for s in terms.states))

    def output_map(self, terms: MethodTerms, Cq, Cqd, Clam) -> np.ndarray:
        """δy = C δstates (without the feedthrough): [∂h/∂q R + ∂h/∂q̇ V, ∂h/∂q̇ R]."""
        R = terms.R
        Cx = to_dense(Cq @ R) + (0.0 if terms.V is None else to_dense(Cqd @ terms.V))
        return np.hstack([Cx, to_dense(Cqd @ R)])

    def classifier(self, terms: MethodTerms, dof: int) -> Classifier:
        """How spurious eigenvalues are told apart: none for an ODE in independent coordinates."""
        return Classifier.none(2 * dof)

    def pinned(self, opts: MethodOptions, terms: MethodTerms) -> MethodOptions:
        """Options that keep this linearization's structural choices at a nearby point (used by the error
        bounds' re-evaluations, which compare pencils in the same coordinates); by default ``opts``."""
        return opts

    def term_derivatives(self, mech: Mechanism, terms: MethodTerms, opts: MethodOptions, directions):
        """The exact directional derivatives of the terms along each row dq of ``directions`` (k × n), at a
        static operating point with the static formulas, as one :class:`TermDerivative`; None where the
        method does not provide them (the bounds then re-evaluate :meth:`terms` at displaced points).
        Raises :class:`StructureChange` where the structure may change within the displacements."""
        return None

    def eigenvalue_gradient(self, mech: Mechanism, terms: MethodTerms, opts: MethodOptions, directions,
                            V: np.ndarray, Wc: np.ndarray, s: np.ndarray) -> np.ndarray | None:
        """The gradient in q of each eigentriple's first-order numerator wᴴ(δA − s δE)v (E × n complex: its
        product with a displacement dq is that numerator along dq), at a static operating point with the
        static formulas, by reverse mode (:func:`linexport.terms.eigen_gradients`: its cost does not grow
        with the number of displacements); None where the method does not provide it (the bounds then use
        :meth:`term_derivatives`).  Raises :class:`StructureChange` where the structure may change within
        the rows of ``directions``."""
        return None

    def pencil_change(self, terms: MethodTerms, d: TermDerivative, V: np.ndarray, Wc: np.ndarray,
                      s: np.ndarray) -> np.ndarray:
        """wᴴ(δA − s δE)v (k × eigenvalues) for each displacement of ``d`` and eigentriple (columns of V, of
        Wc = conj(W), and s), δA and δE the change of :meth:`pencil`: for E = diag(I, M),
        A = [[0, I], [−K, −C]], −w₂ᴴ(δK v₁ + δC v₂ + s δM v₂)."""
        k = V.shape[0] // 2
        v1, v2, w2 = V[:k], V[k:2 * k], Wc[k:2 * k]
        if d.R is not None:
            return -(_congruence_change(d.R, d.dR, d.K, d.dK, w2, v1) + _congruence_change(d.R, d.dR, d.C, d.dC, w2, v2)
                     + s[None, :] * _congruence_change(d.R, d.dR, d.M, d.dM, w2, v2))
        return -np.sum(w2[None] * (d.K @ v1 + d.C @ v2 + (d.M @ v2) * s[None, None, :]), axis=1)

    def truncation_error(self, mech: Mechanism, terms: MethodTerms, opts: MethodOptions, spectrum):
        """An estimate of the method's own error in each physical eigenvalue (None: the method is exact)."""
        return None

    def realize(self, lin, idx: list[int], reduction: str) -> Realization:
        """A state-space realization of the outputs ``idx`` (``reduction``: "auto" or one of :attr:`reductions`).

        The default forms ẋ = E⁻¹A x (E = diag(I, M)), which for stiff models
        costs digits (README, "Known limit").
        """
        k = lin.M.shape[0]
        if 2 * k > DENSE_EIG_MAX:
            raise MethodError(f"to_statespace: {2 * k} states are too many for a dense StateSpace; "
                              "use to_statespace(modes=k) for a modal model")
        M, C, K, F = (to_dense(x) for x in (lin.M, lin.C, lin.K, lin.F))
        try:
            lu = sla.lu_factor(M, check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            raise MethodError(f"to_statespace: the {self.name.upper()} mass matrix is not finite") from None
        if np.any(np.diag(lu[0]) == 0):
            raise MethodError(f"to_statespace: the {self.name.upper()} mass matrix is singular")
        MK, MC, MF = (sla.lu_solve(lu, x, check_finite=False) for x in (K, C, F))
        A = np.block([[np.zeros((k, k)), np.eye(k)], [-MK, -MC]])
        B = np.vstack([np.zeros((k, F.shape[1])), MF])
        return Realization(A, B, lin.output_map(idx), to_dense(lin.Du)[idx], lin.state_names(), "direct")


_REGISTRY: dict[str, Method] = {}


def register_method(method: Method, *, replace: bool = False) -> Method:
    """Make ``method`` available to :func:`linexport.linearize`, the results and the command line.

    Parameters
    ----------
    method : Method
        An instance of a :class:`Method` subclass with a lower-case identifier as ``name``.
    replace : bool
        Replace a method registered under the same name.
    """
    if not isinstance(method, Method):
        raise MethodError(f"register_method: expected a linexport Method instance, received {type(method).__name__}")
    name = method.name
    if not isinstance(name, str) or not name.isidentifier() or name != name.lower():
        raise MethodError(f"register_method: a method needs a lower-case identifier as name, received {name!r}")
    if not (isinstance(method.Options, type) and issubclass(method.Options, MethodOptions)):
        raise MethodError(f"register_method: {name}.Options must subclass linexport.MethodOptions")
    if name in _REGISTRY and not replace:
        raise MethodError(f"register_method: a method {name!r} is registered already; pass replace=True")
    _REGISTRY[name] = method
    return method


def unregister_method(name: str) -> None:
    """Remove a method from the registry (the paper's three cannot be removed)."""
    if name in ("mcs", "rcs", "ucs"):
        raise MethodError(f"unregister_method: {name!r} is one of the paper's methods and stays registered")
    if name not in _REGISTRY:
        raise MethodError(f"unregister_method: no method {name!r} is registered")
    del _REGISTRY[name]


def get_method(name) -> Method:
    """The registered method ``name`` (case-insensitive), or :class:`MethodError` listing the known ones."""
    if isinstance(name, Method):
        return name
    key = name.lower() if isinstance(name, str) else None
    if key not in _REGISTRY:
        raise MethodError(f"unknown method {name!r}; expected one of {', '.join(_REGISTRY)}")
    return _REGISTRY[key]


def methods() -> tuple[str, ...]:
    """Names of the registered methods, in registration order (the paper's three first)."""
    return tuple(_REGISTRY)
