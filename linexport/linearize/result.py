r"""The one result type of the three linearizers.

A :class:`Linearization` carries the second-order matrices of the method,

.. math:: \mathbf M\,\delta\ddot{\mathbf x} + \mathbf C\,\delta\dot{\mathbf x}
          + \mathbf K\,\delta\mathbf x = \mathbf F\,\delta\mathbf u,

with x = z (MCS, Eq. 6, M = M_r …), x = q (RCS, Eqs. 8–10, M = M_q …, plus
the constraint rows G = Φ_q and the multipliers δλ) or x = q (UCS, Eq. 14,
M = M_p …), together with the operating point, the method's options,
residuals, timings and, if requested, the spectrum.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..equilibrium import OperatingPoint
from ..errors import ConvergenceError, MethodError
from ..matrices import block
from ..spectrum import Spectrum

__all__ = ["Linearization", "first_order_pencil"]


@dataclass(frozen=True, eq=False)
class Linearization:
    """A linearized mechanism (any method).

    Attributes
    ----------
    method : {"mcs", "rcs", "ucs"}
    model : str
        Name of the mechanism.
    parameters : Mapping[str, float]
        Structural options and parameter values used.
    coordinates : tuple of str
        Names of the n generalized coordinates q.
    states : tuple of str
        Names of the second-order variables x: the independent coordinates
        (MCS), or q (RCS, UCS).
    operating_point : OperatingPoint
        The point linearized about (for UCS at a static point: the penalty
        equilibrium).
    options : Mapping
        The method's options as used.
    M, C, K, F : scipy.sparse.csc_array
        Second-order matrices: (M_r, C_r, K_r, F_r), (M_q, C_q, K_q, ∂f/∂u)
        or (M_p, C_p, K_p, F_p).
    G : scipy.sparse.csc_array or None
        RCS: the retained (linearly independent) rows of Φ_q, r × n; UCS: Φ_q
        at the penalty equilibrium (used to tell spurious modes apart).
    R : scipy.sparse.csc_array or None
        MCS: the velocity transformation q̇ = R ż at the operating point.
    n, m : int
        Coordinates and constraint equations of the mechanism.
    constraint_rank : int
        Rank r of Φ_q at the operating point.
    dof : int
        Degrees of freedom n − r; more than n − m at a singular configuration.
    spectrum : Spectrum or None
        Physical and spurious eigenvalues (None if not requested).
    residuals : Mapping[str, float]
        Residuals of the operating point and of the method (e.g. ‖Φ_q R‖).
    times : Mapping[str, float]
        Seconds per stage: ``terms`` (derivative evaluation and assembly),
        ``eigen`` (eigen-solution and classification), and for UCS at a static
        point ``equilibrium`` (the penalty equilibrium).
    notes : tuple of str
        Things the user should know (e.g. independent velocities re-selected).
    inputs, outputs : tuple of str
        Names of the inputs u and of the outputs y = h(q, q̇, u).
    y0 : ndarray
        Outputs at the operating point.
    Cq, Cqd, Du, Clam : ndarray
        Exact output Jacobians ∂h/∂q, ∂h/∂q̇ (ny × n), ∂h/∂u and ∂h/∂λ.
    lambda_outputs : tuple of str
        Outputs that depend on the multipliers (reaction forces): RCS only.
    constraint_rows : tuple of int
        RCS: the constraint rows kept in the pencil (their multipliers are δλ).
    """

    method: str
    model: str
    parameters: Mapping[str, float]
    coordinates: tuple[str, ...]
    states: tuple[str, ...]
    operating_point: OperatingPoint
    options: Mapping[str, object]
    M: sp.csc_array
    C: sp.csc_array
    K: sp.csc_array
    F: sp.csc_array
    G: sp.csc_array | None
    R: sp.csc_array | None
    n: int
    m: int
    constraint_rank: int
    dof: int
    spectrum: Spectrum | None
    residuals: Mapping[str, float]
    times: Mapping[str, float]
    notes: tuple[str, ...] = field(default=())
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    y0: np.ndarray | None = None
    Cq: np.ndarray | None = None
    Cqd: np.ndarray | None = None
    Du: np.ndarray | None = None
    Clam: np.ndarray | None = None
    lambda_outputs: tuple[str, ...] = ()
    constraint_rows: tuple[int, ...] = ()

    def _output_names(self, outputs):
        if outputs is None:  # every output this method can give (reaction forces need RCS)
            return [i for i, name in enumerate(self.outputs)
                    if self.method == "rcs" or name not in self.lambda_outputs]
        idx = []
        for name in ([outputs] if isinstance(outputs, str) else outputs):
            if name not in self.outputs:
                raise MethodError(f"unknown output {name!r}; expected some of {', '.join(self.outputs) or '(none)'}")
            idx.append(self.outputs.index(name))
        return idx

    def state_names(self) -> tuple[str, ...]:
        """Names of the first-order states: x and ẋ (plus the multipliers for RCS)."""
        names = (*self.states, *(f"{s}_dot" for s in self.states))
        if self.method == "rcs":
            names += tuple(f"lambda{i}" for i in range(self.G.shape[0]))
        return names

    def to_descriptor(self, outputs=None):
        """The RCS descriptor system (Eq. 9) with outputs, as a :class:`~linexport.DescriptorSystem`."""
        from ..systems import descriptor

        if self.method != "rcs":
            raise MethodError(f"to_descriptor: the {self.method.upper()} linearization is an ODE; use to_statespace()")
        idx = self._output_names(outputs)
        E, A, B = self.pencil()
        if E.shape[0] > 6000:
            raise MethodError(f"to_descriptor: a dense descriptor of {E.shape[0]} states is too large; use "
                              "pencil() for the sparse matrices or to_statespace(modes=k) for a modal model")
        C = self._state_output_matrix(idx)
        return descriptor(E.toarray(), A.toarray(), B.toarray(), C, self.Du[idx], states=self.state_names(),
                          inputs=self.inputs, outputs=[self.outputs[i] for i in idx], n_finite=2 * self.dof,
                          metadata=self._metadata(idx))

    def _metadata(self, idx=None) -> dict:
        op = self.operating_point
        idx = list(range(len(self.outputs))) if idx is None else list(idx)
        return {"model": self.model, "method": self.method, "parameters": dict(self.parameters),
                "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.options.items()},
                "coordinates": list(self.coordinates), "q0": op.q, "qd0": op.qd, "u0": op.u, "lambda0": op.lam,
                "y0": self.y0[idx]}

    def _state_output_matrix(self, idx) -> np.ndarray:
        wants = [self.outputs[i] for i in idx if self.outputs[i] in self.lambda_outputs]
        if wants and self.method != "rcs":
            raise MethodError(f"output(s) {', '.join(wants)} depend on the Lagrange multipliers; only the RCS "
                              f"method has them as states, not {self.method.upper()}")
        Cq, Cqd = self.Cq[idx], self.Cqd[idx]
        if self.method == "mcs":
            R = self.R.toarray()
            return np.hstack([Cq @ R, Cqd @ R])
        if self.method == "rcs":
            return np.hstack([Cq, Cqd, self.Clam[idx][:, list(self.constraint_rows)]])
        return np.hstack([Cq, Cqd])

    def modal_statespace(self, modes: int, outputs=None, *, sigma: complex = 0.0, dt: float | None = None,
                         static_correction: bool = True):
        """A reduced-order StateSpace from the ``modes`` modes nearest ``sigma`` (sparse eigen-solver).

        Each mode contributes two real states (a conjugate pair) or one (a
        real eigenvalue), named ``mode{i}_re``, ``mode{i}_im`` / ``mode{i}``;
        see :mod:`linexport.systems.modal`.  Spurious eigenvalues (RCS
        infinite, UCS penalty) are never kept.
        """
        import control as ct

        from ..systems.descriptor import finish_statespace
        from ..systems.modal import modal_realization

        idx = self._output_names(outputs)
        if not isinstance(modes, (int, np.integer)) or isinstance(modes, bool) or modes > 2 * self.dof:
            raise MethodError(f"modes: {modes!r} requested, the linearization has at most {2 * self.dof} modes "
                              f"({self.dof} degrees of freedom)")
        E, A, B = self.pencil()
        Ar, Br, Cr, Dr, s = modal_realization(
            E, A, B, self._state_output_matrix(idx), self.Du[idx], modes, sigma=sigma,
            n=self.n if self.method == "ucs" else None, phi_q=self.G if self.method == "ucs" else None,
            static_correction=static_correction)
        names = []
        for i, v in enumerate(s):  # one value per block, in block order
            names += [f"mode{i}"] if abs(v.imag) <= 1e-9 * max(abs(v), 1.0) else [f"mode{i}_re", f"mode{i}_im"]
        sys = ct.ss(Ar, Br, Cr, Dr, states=names, inputs=list(self.inputs), outputs=[self.outputs[j] for j in idx])
        return finish_statespace(sys, dt, {**self._metadata(idx), "modes": int(modes)})

    def _nullspace_statespace(self, outputs, dt, why: str):
        import control as ct
        import scipy.linalg as sla

        from ..systems.descriptor import finish_statespace

        idx = self._output_names(outputs)
        Nb = sla.null_space(self.G.toarray())
        k = Nb.shape[1]
        M, C, K = (Nb.T @ x.toarray() @ Nb for x in (self.M, self.C, self.K))
        F = Nb.T @ self.F.toarray()
        # mass-normalised coordinates η = Lᵀξ (M = L Lᵀ): A holds L⁻¹KL⁻ᵀ, not the ill-conditioned M⁻¹K
        try:
            L = np.linalg.cholesky(0.5 * (M + M.T))
        except np.linalg.LinAlgError:
            raise MethodError("to_statespace: the reduced mass matrix is not positive definite") from None
        Li = sla.solve_triangular(L, np.eye(k), lower=True)
        A = np.block([[np.zeros((k, k)), np.eye(k)], [-Li @ K @ Li.T, -Li @ C @ Li.T]])
        B = np.vstack([np.zeros((k, F.shape[1])), Li @ F])
        Cx = np.hstack([self.Cq[idx] @ Nb @ Li.T, self.Cqd[idx] @ Nb @ Li.T])
        sys = ct.ss(A, B, Cx, self.Du[idx], states=[f"x{i}" for i in range(2 * k)], inputs=list(self.inputs),
                    outputs=[self.outputs[i] for i in idx])
        return finish_statespace(sys, dt, {**self._metadata(idx), "reduction": f"null-space (ordered QZ: {why})"})

    def to_statespace(self, outputs=None, dt: float | None = None, modes: int | None = None,
                      sigma: complex = 0.0):
        r"""A python-control ``StateSpace`` with named states, inputs and outputs.

        MCS: x = [δz; δż] (2(n − r) states), UCS: x = [δq; δq̇] (2n),
        RCS: the exact finite part of the descriptor by ordered QZ
        (:meth:`DescriptorSystem.to_statespace`).  Outputs are deviations
        δy = y − y0 (``y0`` is kept in the attribute).  With ``dt`` the
        zero-order-hold discretisation; with ``modes`` the modal reduced-order
        model of :meth:`modal_statespace`.  The operating point, method,
        options and model travel in the attribute ``linexport_metadata`` (and
        into :func:`linexport.export`).
        """
        import control as ct

        from ..systems.descriptor import finish_statespace

        if modes is not None:
            return self.modal_statespace(modes, outputs, sigma=sigma, dt=dt)
        if self.method == "rcs":
            try:
                return self.to_descriptor(outputs).to_statespace(dt)
            except ConvergenceError as exc:
                if any(self.outputs[i] in self.lambda_outputs for i in self._output_names(outputs)):
                    raise
                # the reordering of an ill-conditioned pencil failed; the finite part of Eq. 9 is then
                # obtained exactly by restricting it to δq = N ξ, N a basis of null(G) (Section 3.1's R)
                return self._nullspace_statespace(outputs, dt, str(exc))
        idx = self._output_names(outputs)
        k = self.M.shape[0]
        if 2 * k > 6000:
            raise MethodError(f"to_statespace: {2 * k} states are too many for a dense StateSpace; "
                              "reduce the model first")
        M, C, K, F = (x.toarray() for x in (self.M, self.C, self.K, self.F))
        try:
            MK, MC, MF = np.linalg.solve(M, K), np.linalg.solve(M, C), np.linalg.solve(M, F)
        except np.linalg.LinAlgError:
            raise MethodError(f"to_statespace: the {self.method.upper()} mass matrix is singular") from None
        A = np.block([[np.zeros((k, k)), np.eye(k)], [-MK, -MC]])
        B = np.vstack([np.zeros((k, F.shape[1])), MF])
        sys = ct.ss(A, B, self._state_output_matrix(idx), self.Du[idx], states=list(self.state_names()),
                    inputs=list(self.inputs), outputs=[self.outputs[i] for i in idx])
        return finish_statespace(sys, dt, self._metadata(idx))
    def eigenvalues(self) -> np.ndarray:
        """The physical eigenvalues (sorted by modulus); spurious ones are in ``spectrum.spurious``."""
        if self.spectrum is None:
            raise MethodError("this linearization was made with eigs=None; call linearize(..., eigs='all')")
        return self.spectrum.physical

    def pencil(self) -> tuple[sp.csc_array, sp.csc_array, sp.csc_array]:
        r"""First-order form (E, A, B) with E ẋ = A x + B u, as sparse matrices.

        RCS: the descriptor of Eq. 9 with y = [δq; δq̇; δλ] (rows of
        redundant constraints removed).  MCS and UCS:
        E = diag(I, M), A = [[0, I], [−K, −C]], B = [0; F].
        """
        return first_order_pencil(self.M, self.C, self.K, self.F, self.G if self.method == "rcs" else None, False)


def first_order_pencil(M, C, K, F, G, dense: bool):
    """(E, A, B) of Eq. 9 (if G, the retained Φ_q rows, is given) or of a second-order ODE."""
    k = M.shape[0]
    I = np.eye(k) if dense else sp.identity(k, format="csc")
    Z = np.zeros((k, k)) if dense else sp.csc_array((k, k))
    if G is not None:
        E = block([[I, None, None], [None, M, None], [None, None, Z[: G.shape[0], : G.shape[0]]]], dense)
        A = block([[Z, I, None], [-K, -C, -G.T], [-G, None, Z[: G.shape[0], : G.shape[0]]]], dense)
        B = block([[Z[:, : F.shape[1]]], [F], [Z[: G.shape[0], : F.shape[1]]]], dense)
    else:
        E = block([[I, None], [None, M]], dense)
        A = block([[Z, I], [-K, -C]], dense)
        B = block([[Z[:, : F.shape[1]]], [F]], dense)
    return E, A, B
