r"""The one result type of every linearization method.

A :class:`Linearization` carries the method's terms (:class:`MethodTerms`:
the second-order matrices

.. math:: \mathbf M\,\delta\ddot{\mathbf x} + \mathbf C\,\delta\dot{\mathbf x}
          + \mathbf K\,\delta\mathbf x = \mathbf F\,\delta\mathbf u,

with x = z for MCS (Eq. 6), x = q for RCS (Eqs. 8–10, plus the multipliers
δλ) and UCS (Eq. 14)), the exact output Jacobians, the operating point, the
method's options, residuals, timings, notes and, if requested, the spectrum.
It is built once, complete, by :func:`linexport.linearize`; everything
method-specific is asked of the method object (:mod:`.method`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np

from ..eigen import DENSE_EIG_MAX, Spectrum
from ..equilibrium import OperatingPoint
from ..errors import MethodError, Note
from ..matrices import to_dense, use_dense
from ..model import Mechanism
from ..terms import output_terms
from .method import Method, MethodTerms

__all__ = ["Linearization"]


@dataclass(frozen=True, eq=False)
class Linearization:
    """A linearized mechanism (any method).

    Attributes
    ----------
    method : str
        The registered name of the method (``"mcs"``, ``"rcs"``, ``"ucs"``, or a user's).
    model : str
        Name of the mechanism.
    parameters : Mapping[str, float]
        Structural options and parameter values used.
    coordinates : tuple of str
        Names of the n generalized coordinates q.
    options : Mapping
        The method's options as used.
    terms : MethodTerms
        What the method computed (matrices, R, Φ_q rows, rank, operating point).
    n, m : int
        Coordinates and constraint equations of the mechanism.
    dof : int
        Degrees of freedom n − r; more than n − m at a singular configuration.
    spectrum : Spectrum or None
        Physical and spurious eigenvalues (None if not requested).
    residuals : Mapping[str, float]
        Residuals of the operating point (``operating_point_*``) and of the method.
    times : Mapping[str, float]
        Seconds per stage: ``terms`` (derivative evaluation and assembly),
        ``eigen`` (eigen-solution and classification) and the method's own
        (UCS at a static point: ``penalty_equilibrium``).
    notes : tuple of Note
        Things the user should know (``kind`` and ``message``).
    inputs, outputs : tuple of str
        Names of the inputs u and of the outputs y = h(q, q̇, u, λ).
    y0 : ndarray
        Outputs at the operating point (evaluated when first read, as the Jacobians below).
    Cq, Cqd, Du, Clam : numpy.ndarray or scipy.sparse.csc_array
        Exact output Jacobians ∂h/∂q, ∂h/∂q̇ (ny × n), ∂h/∂u and ∂h/∂λ (dense for a model of at most
        :data:`~linexport.matrices.DENSE_MAX` coordinates, the policy of :mod:`linexport.matrices`).
    lambda_outputs : tuple of str
        Outputs that depend on the multipliers (reaction forces): only methods
        with multiplier states (RCS) give them.
    method_object : Method
        The method that made this result (asked for its pencil, states, output map and realizations, so
        a result keeps working whatever is registered later).
    eigenvalue_bounds : ndarray or None
        An absolute error bound for each entry of ``eigenvalues()``, same order (see
        :func:`linexport.linearize`, ``bounds``); None without a spectrum or with ``bounds=False``.
    mechanism : Mechanism
        The mechanism linearized (its outputs are evaluated from it when first read).
    """

    method: str
    model: str
    parameters: Mapping[str, float]
    coordinates: tuple[str, ...]
    options: Mapping[str, object]
    terms: MethodTerms
    n: int
    m: int
    dof: int
    spectrum: Spectrum | None
    residuals: Mapping[str, float]
    times: Mapping[str, float]
    notes: tuple[Note, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    lambda_outputs: tuple[str, ...]
    method_object: Method
    eigenvalue_bounds: np.ndarray | None = None
    mechanism: Mechanism | None = field(default=None, repr=False)

    # -- the outputs, evaluated when first read ----------------------------------------------------
    @cached_property
    def _output_terms(self) -> tuple:
        if self.mechanism is None:
            raise MethodError("this Linearization was made without its mechanism, so its outputs cannot be "
                              "evaluated; make it with lx.linearize or lx.linearize_batch")
        op = self.operating_point
        return output_terms(self.mechanism, op.q, op.qd, op.u, op.t, op.lam, dense=use_dense(self.n))

    @property
    def y0(self) -> np.ndarray:
        """Outputs y = h(q, q̇, u, λ) at the operating point."""
        return self._output_terms[0]

    @property
    def Cq(self):
        """∂h/∂q (ny × n), exact."""
        return self._output_terms[1]

    @property
    def Cqd(self):
        """∂h/∂q̇ (ny × n), exact."""
        return self._output_terms[2]

    @property
    def Du(self):
        """∂h/∂u (ny × inputs), exact: the feedthrough."""
        return self._output_terms[3]

    @property
    def Clam(self):
        """∂h/∂λ (ny × m), exact: reaction-force outputs."""
        return self._output_terms[4]

    # -- the method's terms, by name ------------------------------------------------------------
    @property
    def M(self):
        """Mass matrix of the second-order form (M_r, M_q or M_p)."""
        return self.terms.M

    @property
    def C(self):
        """Damping matrix (C_r, C_q or C_p)."""
        return self.terms.C

    @property
    def K(self):
        """Stiffness matrix (K_r, K_q or K_p)."""
        return self.terms.K

    @property
    def F(self):
        """Input matrix (F_r, ∂f/∂u or F_p)."""
        return self.terms.F

    @property
    def R(self):
        """δq = R δx: MCS's velocity transformation q̇ = R ż, the identity for RCS and UCS."""
        return self.terms.R

    @property
    def Phi_q(self):
        """The linearly independent rows of Φ_q at the operating point (all rows for UCS)."""
        return self.terms.Phi_q

    @property
    def constraint_rows(self) -> tuple[int, ...]:
        """Which rows of Φ the rows of :attr:`Phi_q` are."""
        return self.terms.constraint_rows

    @property
    def constraint_rank(self) -> int:
        """Rank r of Φ_q at the operating point."""
        return self.terms.constraint_rank

    @property
    def states(self) -> tuple[str, ...]:
        """Names of the second-order variables x (MCS: the independent coordinates)."""
        return self.terms.states

    @property
    def operating_point(self) -> OperatingPoint:
        """The point linearized about (UCS at a static point: the penalty equilibrium)."""
        return self.terms.operating_point

    # -- first-order forms ---------------------------------------------------------------------
    def eigenvalues(self) -> np.ndarray:
        """The physical eigenvalues (sorted by modulus); spurious ones are in ``spectrum.spurious``."""
        if self.spectrum is None:
            raise MethodError("this linearization was made with eigs=None; call linearize(..., eigs='all')")
        return self.spectrum.physical

    def pencil(self) -> tuple:
        """First-order form (E, A, B) with E ẋ = A x + B u (the method's, see its docs): dense arrays up to
        :data:`~linexport.matrices.DENSE_MAX` rows, ``csc_array`` beyond.

        MCS and UCS: E = diag(I, M), A = [[0, I], [−K, −C]], B = [0; F]; RCS:
        the descriptor of Eq. 9 with x = [δq; δq̇; δλ] (redundant rows removed).
        """
        return self.method_object.pencil(self.terms)

    def state_names(self) -> tuple[str, ...]:
        """Names of the first-order states of :meth:`pencil`."""
        return self.method_object.state_names(self.terms)

    def output_indices(self, outputs=None) -> list[int]:
        """Indices of the named outputs (default: every output this method can give)."""
        if outputs is None:
            if self.method_object.multipliers:
                return list(range(len(self.outputs)))
            return [i for i, name in enumerate(self.outputs) if name not in self.lambda_outputs]
        if isinstance(outputs, str):
            outputs = [outputs]
        if not isinstance(outputs, (list, tuple)) or not outputs:
            raise MethodError(f"outputs: expected a non-empty list of output names (some of "
                              f"{', '.join(self.outputs) or '(none)'}), received {outputs!r}")
        idx = []
        for name in outputs:
            if name not in self.outputs:
                raise MethodError(f"unknown output {name!r}; expected some of {', '.join(self.outputs) or '(none)'}")
            idx.append(self.outputs.index(name))
        wants = [self.outputs[i] for i in idx if self.outputs[i] in self.lambda_outputs]
        if wants and not self.method_object.multipliers:
            raise MethodError(f"output(s) {', '.join(wants)} depend on the Lagrange multipliers; only a method "
                              f"with multiplier states (RCS) has them, not {self.method.upper()}")
        return idx

    def output_map(self, idx: list[int]) -> np.ndarray:
        """The output matrix C of the first-order states for the outputs ``idx`` (δy = C δx + D δu)."""
        full = self.method_object.output_map(self.terms, self.Cq, self.Cqd, self.Clam)
        return np.asarray(full)[list(idx)]

    def metadata(self, idx=None) -> dict:
        """Model, method, options, parameters and operating point, as carried into exports."""
        op = self.operating_point
        idx = list(range(len(self.outputs))) if idx is None else list(idx)
        return {"model": self.model, "method": self.method, "parameters": dict(self.parameters),
                "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.options.items()},
                "coordinates": list(self.coordinates), "q0": op.q, "qd0": op.qd, "u0": op.u, "lambda0": op.lam,
                "y0": self.y0[idx], "notes": [n.as_dict() for n in self.notes]}

    def to_descriptor(self, outputs=None):
        """The first-order pencil with outputs as a :class:`~linexport.DescriptorSystem` (E may be singular)."""
        from ..systems import descriptor

        idx = self.output_indices(outputs)
        E, A, B = self.pencil()
        if E.shape[0] > DENSE_EIG_MAX:
            raise MethodError(f"to_descriptor: a dense descriptor of {E.shape[0]} states is too large; use "
                              "pencil() for the sparse matrices or to_statespace(modes=k) for a modal model")
        cls = self.method_object.classifier(self.terms, self.dof)
        return descriptor(to_dense(E), to_dense(A), to_dense(B), self.output_map(idx), to_dense(self.Du)[idx],
                          states=self.state_names(), inputs=self.inputs, outputs=[self.outputs[i] for i in idx],
                          n_finite=cls.n_physical if cls.kind == "infinite" else None, metadata=self.metadata(idx))

    def to_statespace(self, outputs=None, dt: float | None = None, modes: int | None = None,
                      sigma: complex = 0.0, reduction: str = "auto"):
        r"""A python-control ``StateSpace`` with named states, inputs and outputs.

        Parameters
        ----------
        outputs : list of str, optional
            Output names (default: every output the method can give).
        dt : float, optional
            Zero-order-hold discretisation with this sample time.
        modes : int, optional
            A modal reduced-order model of the ``modes`` modes nearest ``sigma``
            (:meth:`modal_statespace`).
        sigma : complex
            Shift for ``modes``.
        reduction : str
            How the full model is realised: ``"auto"`` (the method's default,
            with its documented fallback), or one of the method's
            ``reductions``: MCS, UCS ``"direct"`` (x = [δx; δẋ], E⁻¹A formed);
            RCS ``"qz"`` (exact finite part by ordered QZ,
            :meth:`DescriptorSystem.to_statespace`) or ``"nullspace"`` (exact,
            mass-normalised coordinates on null(Φ_q)).  ``"auto"`` for RCS tries
            QZ and, if LAPACK cannot reorder, uses the null space with a
            :class:`~linexport.FallbackWarning` and a note.

        Outputs are deviations δy = y − y0.  The operating point, method,
        options, the reduction used and the notes travel in the attribute
        ``linexport_metadata`` (and into :func:`linexport.export`).
        """
        from ..systems.statespace import finish_statespace, named_statespace

        if modes is not None:
            if reduction != "auto":
                raise MethodError("reduction applies to the full model; a modal model (modes=k) has its own")
            return self.modal_statespace(modes, outputs, sigma=sigma, dt=dt)
        idx = self.output_indices(outputs)
        real = self.realization(outputs, reduction)
        sys = named_statespace(real.A, real.B, real.C, real.D, real.states, self.inputs,
                               [self.outputs[i] for i in idx])
        return finish_statespace(sys, dt, self.realization_metadata(real, outputs))

    def realization(self, outputs=None, reduction: str = "auto"):
        """The realization :meth:`to_statespace` wraps, ẋ = A x + B δu, δy = C x + D δu (dense, states
        named; a :class:`~linexport.Realization`), also where python-control cannot hold the plant (no
        inputs and one output); ``outputs`` and ``reduction`` as there."""
        meth = self.method_object
        if reduction != "auto" and reduction not in meth.reductions:
            raise MethodError(f"reduction: expected 'auto' or one of {', '.join(meth.reductions)} for "
                              f"{self.method.upper()}, received {reduction!r}")
        return meth.realize(self, self.output_indices(outputs), reduction)

    def realization_metadata(self, real, outputs=None) -> dict:
        """:meth:`metadata` of the outputs, with a realization's reduction and notes (what exports carry)."""
        meta = self.metadata(self.output_indices(outputs))
        meta.update(reduction=real.reduction, notes=meta["notes"] + [n.as_dict() for n in real.notes])
        return meta

    def modal_statespace(self, modes: int, outputs=None, *, sigma: complex = 0.0, dt: float | None = None,
                         static_correction: bool = True, solver: str = "auto"):
        """A reduced-order StateSpace from the ``modes`` modes nearest ``sigma``.

        Each mode contributes two real states (a conjugate pair) or one (a
        real eigenvalue), named ``mode{i}_re``, ``mode{i}_im`` / ``mode{i}``;
        see :mod:`linexport.systems.modal`.  Spurious eigenvalues (RCS
        infinite, UCS penalty) are never kept.  ``solver`` as in
        :func:`linexport.eigen.eigenpairs`.
        """
        from ..systems.modal import modal_realization
        from ..systems.statespace import finish_statespace, named_statespace

        idx = self.output_indices(outputs)
        if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or modes < 1:
            raise MethodError(f"modes: expected a positive number of modes, received {modes!r}")
        E, A, B = self.pencil()
        cls = self.method_object.classifier(self.terms, self.dof)
        real = modal_realization(E, A, B, self.output_map(idx), to_dense(self.Du)[idx], int(modes), cls,
                                 sigma=sigma, static_correction=static_correction, solver=solver)
        sys = named_statespace(real.A, real.B, real.C, real.D, real.states, self.inputs,
                               [self.outputs[j] for j in idx])
        return finish_statespace(sys, dt, {**self.metadata(idx), "modes": int(modes), "reduction": "modal"})
