r"""RCS: redundant coordinates and Lagrange multipliers (paper Section 3.2).

Eq. 7 linearized directly gives the descriptor system E_q δẏ = A_q δy + B_q δu
(Eqs. 8–9) with y = [q; q̇; λ] and

.. math::
    \mathbf M_q = \mathbf M,\qquad
    \mathbf C_q = -\mathbf f_{\dot{\mathbf q}},\qquad
    \mathbf K_q = \frac{\partial(\mathbf M\ddot{\mathbf q})}{\partial\mathbf q}
        + \mathbf H(\boldsymbol\lambda) - \mathbf f_{\mathbf q}\quad\text{(Eq. 10)};

at a static point the first term vanishes (Eq. 17) and is not evaluated.
At a singular configuration the m − r redundant rows of Φ_q are removed from
the pencil (the linearized constraint is unchanged), which keeps the pencil
regular with 2(n − r) finite and 3r infinite eigenvalues.

As a state-space model the descriptor is reduced exactly to its finite part,
by ordered QZ (:meth:`linexport.DescriptorSystem.to_statespace`) or by the
null-space realization below; ``reduction="auto"`` tries QZ first and falls
back, with a :class:`~linexport.FallbackWarning`, when LAPACK cannot reorder.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..eigen import DENSE_EIG_MAX, Classifier, second_order_left
from ..errors import ConvergenceError, FallbackWarning, MethodError, note
from ..matrices import first_order_pencil, to_dense, to_matrix, use_dense
from ..terms import (eigen_gradients, first_order_directions, first_order_terms, mass_acceleration_jacobian,
                     phi_q_directions)
from ..systems.statespace import Realization
from .method import Method, MethodOptions, MethodTerms, StructureChange, TermDerivative, register_method
from .partition import independent_rows, rank_may_change

__all__ = ["RCS", "RCSOptions"]


@dataclass(frozen=True)
class RCSOptions(MethodOptions):
    """Options of the RCS (descriptor) method.

    Parameters
    ----------
    rank_tol : float
        Relative tolerance for the rank of Φ_q (redundant rows removed).
    """


class RCS(Method):
    """Redundant coordinates with Lagrange multipliers: the descriptor of Eq. 9."""

    name = "rcs"
    title = "redundant coordinates and multipliers, descriptor + QZ (Section 3.2)"
    Options = RCSOptions
    multipliers = True
    reductions = ("qz", "nullspace")

    def terms(self, mech, op, opts, general):
        small = use_dense(mech.n)  # the matrix layer's policy: dense arrays throughout, no scipy.sparse object
        T = first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=small)
        K = T.H - T.f_q
        dMqdd = to_matrix(mass_acceleration_jacobian(mech, op.q, op.qdd), small) if general else None
        if general:
            K = K + dMqdd
        rows = independent_rows(T.phi_q, opts.rank_tol)
        notes = ()
        if len(rows) < mech.m:
            notes = (note("singular-configuration",
                          f"singular configuration: Φ_q has rank {len(rows)} < m = {mech.m}; "
                          f"{mech.m - len(rows)} redundant constraint rows removed from the pencil"),)
        return MethodTerms(M=T.M, C=to_matrix(-T.f_qd, small), K=to_matrix(K, small), F=T.f_u,
                           R=np.eye(mech.n) if small else sp.identity(mech.n, format="csc"),
                           Phi_q=to_matrix(T.phi_q[list(rows)], small),
                           constraint_rows=tuple(rows), constraint_rank=len(rows), states=mech.coordinates,
                           operating_point=op, notes=notes,
                           magnitudes=lambda: (abs(T.M), abs(T.f_qd),
                                               abs(T.H) + abs(T.f_q) + (0 if dMqdd is None else abs(dMqdd))),
                           first_order=None if general else T)

    def term_derivatives(self, mech, terms, opts, directions):
        """Exact derivatives of M, C = −f_q̇, K = H − f_q and the retained rows of Φ_q along each
        displacement dq (λ fixed); :class:`StructureChange` where the rank decision may change."""
        from .bounds import PROPAGATION_SAFETY

        op = terms.operating_point
        T = terms.first_order or first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=True)
        dT = first_order_directions(mech, op.q, op.qd, op.u, op.t, op.lam, directions)
        if rank_may_change(T.phi_q, dT["Phi_q"], opts.rank_tol, PROPAGATION_SAFETY):
            raise StructureChange
        return TermDerivative(M=dT["M"], C=-dT["f_qd"], K=dT["H"] - dT["f_q"],
                              Phi_q=dT["Phi_q"][:, list(terms.constraint_rows)])

    def eigenvalue_gradient(self, mech, terms, opts, directions, V, Wc, s):
        """Reverse-mode gradients of each numerator of :meth:`pencil_change`: −w̄₂ᵀ(δK v₁ + δC v₂ + s δM v₂)
        − v₃ᵀ δΦ_r w̄₂ − w̄₃ᵀ δΦ_r v₁ (:func:`~linexport.terms.eigen_gradients`); the rank test on δΦ_q."""
        from .bounds import PROPAGATION_SAFETY

        op = terms.operating_point
        T = terms.first_order or first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=True)
        if rank_may_change(T.phi_q, phi_q_directions(mech, op.q, op.t, directions), opts.rank_tol,
                           PROPAGATION_SAFETY):
            raise StructureChange
        n, rows = mech.n, list(terms.constraint_rows)
        v1, v2, v3 = V[:n], V[n:2 * n], V[2 * n:]
        w2, w3 = Wc[n:2 * n], Wc[2 * n:]

        def embedded(x):  # the retained rows' values among all m
            out = np.zeros((mech.m, x.shape[1]), complex)
            out[rows] = x
            return out

        pairs = {"K": [(-w2, v1)], "C": [(-w2, v2)], "M": [(-w2, v2 * s[None, :])],
                 "Phi_q": [(-embedded(v3), w2), (-embedded(w3), v1)]}
        return eigen_gradients(mech, op.q, op.qd, op.u, op.t, op.lam, pairs)

    def pencil_change(self, terms, d, V, Wc, s):
        """For the descriptor of Eq. 9: −w₂ᴴ(δK v₁ + δC v₂ + δΦ_qᵀ v₃ + s δM v₂) − w₃ᴴ δΦ_q v₁."""
        k = d.M.shape[1]
        v1, v2, v3 = V[:k], V[k:2 * k], V[2 * k:]
        w2, w3 = Wc[k:2 * k], Wc[2 * k:]
        dGt = d.Phi_q.transpose(0, 2, 1)
        return (-np.sum(w2[None] * (d.K @ v1 + d.C @ v2 + dGt @ v3 + (d.M @ v2) * s[None, None, :]), axis=1)
                - np.sum(w3[None] * (d.Phi_q @ v1), axis=1))

    def pencil(self, terms):
        """The descriptor of Eq. 9: E = diag(I, M, 0), A = [[0, I, 0], [−K, −C, −Φ_qᵀ], [−Φ_q, 0, 0]]."""
        return first_order_pencil(terms.M, terms.C, terms.K, terms.F, terms.Phi_q)

    def left_of(self, terms):
        return second_order_left(terms.M, terms.C, terms.K, constrained=True)

    def state_names(self, terms):
        return (*super().state_names(terms), *(f"lambda{i}" for i in terms.constraint_rows))

    def output_map(self, terms, Cq, Cqd, Clam):
        return np.hstack([to_dense(Cq), to_dense(Cqd), to_dense(Clam)[:, list(terms.constraint_rows)]])

    def classifier(self, terms, dof):
        return Classifier.infinite(2 * dof, 3 * terms.constraint_rank)

    def realize(self, lin, idx, reduction):
        if reduction == "nullspace":
            return _nullspace(lin, idx)
        try:
            real = lin.to_descriptor([lin.outputs[i] for i in idx]).realization()
        except ConvergenceError as exc:
            if reduction == "qz":
                raise ConvergenceError(f"{exc}; reduction='nullspace' is the other exact realization (without "
                                       "reaction-force outputs), and reduction='auto' falls back to it") from None
            if any(lin.outputs[i] in lin.lambda_outputs for i in idx):
                raise ConvergenceError(f"{exc}; the null-space realization has no multipliers, so the "
                                       "reaction-force outputs cannot be reduced") from None
            msg = (f"to_statespace: the ordered QZ reduction failed ({exc}); the exact null-space realization "
                   "was used instead (reduction='nullspace'; pass reduction='qz' to make this an error)")
            fallback = note("reduction-fallback", msg, FallbackWarning, stacklevel=4)
            return dataclasses.replace(_nullspace(lin, idx), notes=(fallback,))
        return real


def _nullspace(lin, idx) -> Realization:
    """The finite part of Eq. 9 restricted to δq = N ξ, N an orthonormal basis of null(Φ_q) (Section 3.1's R).

    In mass-normalised coordinates η = Lᵀξ (N ᵀMN = L Lᵀ) the state matrix holds L⁻¹(NᵀKN)L⁻ᵀ rather
    than the ill-conditioned M⁻¹K.
    """
    if any(lin.outputs[i] in lin.lambda_outputs for i in idx):
        raise MethodError("reduction='nullspace' has no multiplier states: reaction-force outputs need "
                          "reduction='qz'")
    if 2 * lin.n > DENSE_EIG_MAX:
        raise MethodError(f"reduction='nullspace': a dense realization of {2 * lin.n} states is too large; use "
                          "to_statespace(modes=k) for a modal model")
    Nb = sla.null_space(to_dense(lin.Phi_q)) if lin.Phi_q.shape[0] else np.eye(lin.n)
    k = Nb.shape[1]
    M, C, K = (Nb.T @ to_dense(x) @ Nb for x in (lin.M, lin.C, lin.K))
    F = Nb.T @ to_dense(lin.F)
    try:
        L = np.linalg.cholesky(0.5 * (M + M.T))
    except np.linalg.LinAlgError:
        raise MethodError("to_statespace: the reduced mass matrix is not positive definite") from None
    Li = sla.solve_triangular(L, np.eye(k), lower=True)
    A = np.block([[np.zeros((k, k)), np.eye(k)], [-Li @ K @ Li.T, -Li @ C @ Li.T]])
    B = np.vstack([np.zeros((k, F.shape[1])), Li @ F])
    Cx = np.hstack([to_dense(lin.Cq)[idx] @ Nb @ Li.T, to_dense(lin.Cqd)[idx] @ Nb @ Li.T])
    return Realization(A, B, Cx, to_dense(lin.Du)[idx], tuple(f"x{i}" for i in range(2 * k)), "nullspace")


register_method(RCS())
