r"""MCS: minimal coordinates by velocity projection (paper Section 3.1).

With q̇ = R ż (Eq. 2), the projected equations H1 = RᵀMR z̈ − Rᵀ(f − MṘż) = 0
(Eq. 3) are linearized into M_r δz̈ + C_r δż + K_r δz = F_r δu (Eq. 6).

At a static operating point (ż = z̈ = 0) Eq. 5 reduces to

.. math::
    \mathbf K_r = -\frac{\partial\mathbf R^{\mathrm T}}{\partial\mathbf z}\mathbf f
                  - \mathbf R^{\mathrm T}\mathbf f_{\mathbf q}\mathbf R
                = \mathbf R^{\mathrm T}\bigl(\mathbf H(\boldsymbol\lambda)
                  - \mathbf f_{\mathbf q}\bigr)\mathbf R,\qquad
    \mathbf C_r = -\mathbf R^{\mathrm T}\mathbf f_{\dot{\mathbf q}}\mathbf R,\qquad
    \mathbf M_r = \mathbf R^{\mathrm T}\mathbf M\mathbf R,\qquad
    \mathbf F_r = \mathbf R^{\mathrm T}\mathbf f_{\mathbf u}.

The second form of K_r is exact, not an approximation: differentiating
Φ_q R ≡ 0 along the manifold gives (∂R/∂z_k)ᵀ Φ_qᵀ λ = −Rᵀ(∂Φ_qᵀ/∂q R e_k) λ, and
f = Φ_qᵀλ at equilibrium, so the exact ∂R/∂z enters through the exact second
derivatives of Φ (CasADi), for any smooth R.  (Eq. 16 as printed writes
C_r = −Rᵀ ∂f/∂z, which is K_r's term; the damping term is −Rᵀ (∂f/∂q̇) R.)
At a singular configuration the multipliers are the minimum-norm ones of
the operating point, which is what reproduces Section 5.1.

At a moving operating point the full Eq. 5 is evaluated by differentiating
H1(q, ż, z̈), with R from coordinate partitioning, see
:func:`linexport.terms.projected_function`.
"""

from __future__ import annotations

import dataclasses

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..eigen import DENSE_EIG_MAX
from ..errors import FallbackWarning, MethodError, note
from ..matrices import congruence, one_blas_thread, partition_basis, solve, to_dense, to_matrix, use_dense
from ..terms import eigen_gradients, first_order_directions, first_order_terms, phi_q_directions, projected_function
from .method import Method, MethodOptions, MethodTerms, StructureChange, TermDerivative, register_method
from .partition import independent_rows, partition, rank_may_change

__all__ = ["MCS", "MCSOptions"]


@dataclass(frozen=True)
class MCSOptions(MethodOptions):
    """Options of the MCS (velocity projection) method.

    Parameters
    ----------
    independent : tuple of str or None
        Independent coordinates z for coordinate partitioning: the states of
        the MCS model (the paper uses ``("phi",)`` for the four-bar).  None
        chooses them (:mod:`linexport.linearize.partition`): the dependent
        coordinates are taken in the model's declared order as far as Φ_q
        allows without ill-conditioning, so the independent ones are the
        last declared; the choice is deterministic and changes with the
        parameters only near configurations where keeping it would be ill
        conditioned (a sweep's ``notes`` say where it changed).  It is
        ``Linearization.states``; ``linexport linearize`` prints it as
        ``independent:``.  Joint angles as states: declare an angle
        coordinate per joint with the builder
        (:meth:`linexport.multibody.Planar.angle_coordinate`, e.g.
        ``b.angle_coordinate("th1", "A", "B")`` for the crank from ground
        point A to point B) and name them here,
        ``independent=("th1", "th2")`` (``-O independent=th1,th2``); a
        choice that is not valid at the operating point is re-selected or
        refused, as ``on_singular`` says.
    basis : {"partition", "nullspace"}
        R by coordinate partitioning (sparse, exact ∂R/∂z at any operating
        point) or an orthonormal basis of the null space of Φ_q (dense; static
        operating points only).
    on_singular : {"reselect", "raise"}
        At a singular configuration, or when the given independent
        coordinates are not valid, choose them anew (the degrees of freedom
        grow; a :class:`~linexport.FallbackWarning` and a note say so) or raise
        SingularConfigurationError.
    rank_tol : float
        Relative tolerance of the rank decisions on Φ_q.
    """

    independent: tuple[str, ...] | None = None
    basis: str = "partition"
    on_singular: str = "reselect"

    def __post_init__(self):
        super().__post_init__()
        if self.basis not in ("partition", "nullspace"):
            raise MethodError(f"MCS basis: expected 'partition' or 'nullspace', received {self.basis!r}")
        if self.on_singular not in ("reselect", "raise"):
            raise MethodError(f"MCS on_singular: expected 'reselect' or 'raise', received {self.on_singular!r}")
        if self.independent is not None:
            ind = self.independent
            if isinstance(ind, str):
                ind = tuple(s for s in ind.split(",") if s)
            elif isinstance(ind, (list, tuple)) and all(isinstance(s, str) for s in ind):
                ind = tuple(ind)
            else:
                raise MethodError(f"MCS independent: expected coordinate names, received {self.independent!r}")
            object.__setattr__(self, "independent", ind)  # normalising its own field while being built


class MCS(Method):
    """Minimal coordinates by velocity projection: M_r δz̈ + C_r δż + K_r δz = F_r δu (Eq. 6)."""

    name = "mcs"
    title = "minimal coordinates, velocity projection (Section 3.1)"
    Options = MCSOptions

    def pinned(self, opts, terms):
        """The same independent coordinates: a re-selection at a shifted point would compare pencils in
        different coordinates (the flyball's bound had been 2e4 for a mode known to 4e-11)."""
        return dataclasses.replace(opts, independent=tuple(terms.states))

    def term_derivatives(self, mech, terms, opts, directions):
        r"""Exact derivatives of the static M_r, C_r, K_r along each displacement dq, the partition kept.

        R = P[I; −Φ_d⁻¹Φ_z] moves with q: δR_d = −Φ_d⁻¹ (δΦ_r R) (differentiating Φ_r R = 0 with δR_z = 0),
        and K_r = Rᵀ(H − f_q)R gives δK_r = δRᵀ(H − f_q)R + Rᵀ(δH − δf_q)R + Rᵀ(H − f_q)δR, alike for C_r and
        M_r (λ fixed, as the point's own error leaves it).  The partition may change where Φ_d moves by half
        itself (:func:`_partition_move`, :data:`~linexport.linearize.bounds.PROPAGATION_SAFETY` times) or the
        rank decision may: :class:`StructureChange`.  Null-space bases: None (re-evaluated).
        """
        from .bounds import PROPAGATION_SAFETY

        if opts.basis != "partition":
            return None
        op = terms.operating_point
        T = terms.first_order or first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=True)
        dT = first_order_directions(mech, op.q, op.qd, op.u, op.t, op.lam, directions)
        if rank_may_change(T.phi_q, dT["Phi_q"], opts.rank_tol, PROPAGATION_SAFETY):
            raise StructureChange
        rows = list(terms.constraint_rows)
        ind = set(mech.index(c) for c in terms.states)
        dep = [i for i in range(mech.n) if i not in ind]
        R = to_dense(terms.R)
        Hq, Cq, M = to_dense(T.H) - to_dense(T.f_q), to_dense(T.f_qd), to_dense(T.M)
        dR = np.zeros((directions.shape[0], *R.shape))
        if dep:
            dGr = dT["Phi_q"][:, rows]
            inv = np.linalg.inv(to_dense(T.phi_q)[rows][:, dep])  # r x r, once; an estimate's accuracy suffices
            dR[:, dep] = -inv @ (dGr @ R)
            if PROPAGATION_SAFETY * _partition_move(inv, dT["Phi_q"]) >= 0.5:
                raise StructureChange
        return TermDerivative(M=M, C=-Cq, K=Hq, R=R, dR=dR, dM=dT["M"], dC=-dT["f_qd"], dK=dT["H"] - dT["f_q"])

    def eigenvalue_gradient(self, mech, terms, opts, directions, V, Wc, s):
        r"""Reverse-mode gradients of each eigenvalue's numerator, the partition kept (as
        :meth:`term_derivatives`): with a = R w̄₂, b₁ = R v₁, b₂ = R v₂, c = s b₂ and X = H − f_q, −f_q̇, M,

        .. math:: N = -\bigl(a^{\mathrm T}\delta K b_1 + a^{\mathrm T}\delta C b_2 + a^{\mathrm T}\delta M c\bigr)
                     + \xi_1^{\mathrm T}\delta\Phi_r a + \xi_2^{\mathrm T}\delta\Phi_r b_1
                     + \xi_3^{\mathrm T}\delta\Phi_r b_2 + \xi_4^{\mathrm T}\delta\Phi_r c,

        the δR terms of δ(RᵀXR) through δR_d = −Φ_d⁻¹ δΦ_r R: ξ₁ = Φ_d⁻ᵀ(K b₁ + C b₂ + M c)_d,
        ξ₂ = Φ_d⁻ᵀ(Kᵀa)_d, ξ₃ = Φ_d⁻ᵀ(Cᵀa)_d, ξ₄ = Φ_d⁻ᵀ(Mᵀa)_d.  The structure tests are
        :meth:`term_derivatives`' on δΦ_q alone (:func:`~linexport.terms.phi_q_directions`)."""
        from .bounds import PROPAGATION_SAFETY

        if opts.basis != "partition":
            return None
        op = terms.operating_point
        T = terms.first_order or first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=True)
        dG = phi_q_directions(mech, op.q, op.t, directions)
        if rank_may_change(T.phi_q, dG, opts.rank_tol, PROPAGATION_SAFETY):
            raise StructureChange
        rows = list(terms.constraint_rows)
        ind = set(mech.index(c) for c in terms.states)
        dep = [i for i in range(mech.n) if i not in ind]
        R = to_dense(terms.R)
        k = R.shape[1]
        a, b1, b2 = R @ Wc[k:2 * k], R @ V[:k], R @ V[k:2 * k]
        c = b2 * s[None, :]
        Kf, Cf, Mf = to_dense(T.H) - to_dense(T.f_q), -to_dense(T.f_qd), to_dense(T.M)
        pairs = {"K": [(-a, b1)], "C": [(-a, b2)], "M": [(-a, c)]}
        if dep:
            Gd = to_dense(T.phi_q)[rows][:, dep]
            inv = np.linalg.inv(Gd)  # r x r, once; an estimate's accuracy suffices
            if PROPAGATION_SAFETY * _partition_move(inv, dG) >= 0.5:
                raise StructureChange
            m = mech.m

            def xi(y):  # Φ_d⁻ᵀ y_d, on the retained rows of Φ
                out = np.zeros((m, y.shape[1]), complex)
                out[rows] = inv.T @ y[dep]
                return out

            y = Kf @ b1 + Cf @ b2 + Mf @ c
            pairs["Phi_q"] = [(xi(y), a), (xi(Kf.T @ a), b1), (xi(Cf.T @ a), b2), (xi(Mf.T @ a), c)]
        return eigen_gradients(mech, op.q, op.qd, op.u, op.t, op.lam, pairs)

    def terms(self, mech, op, opts, general):
        n, m = mech.n, mech.m
        small = use_dense(n)  # the matrix layer's policy: dense arrays throughout, no scipy.sparse object
        T = first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=small)
        G = T.phi_q
        notes = []
        if opts.basis == "nullspace":
            if general:
                raise MethodError("MCS basis='nullspace' defines quasi-velocities and is offered at static "
                                  "operating points only; use basis='partition' at a moving operating point")
            if n > DENSE_EIG_MAX:
                raise MethodError(f"MCS basis='nullspace' forms a dense {n}x{n} basis; for {n} coordinates use "
                                  "basis='partition' (sparse)")
            rows = independent_rows(G, opts.rank_tol)
            with one_blas_thread(n):
                R = sla.null_space(to_dense(G)[list(rows)]) if rows else np.eye(n)
            names = tuple(f"z{i}" for i in range(R.shape[1]))
        else:
            part = partition(G, mech.coordinates, opts.independent, opts.on_singular, opts.rank_tol)
            rows = part.rows
            names = tuple(mech.coordinates[i] for i in part.independent)
            if part.reselected:
                notes.append(note("reselected-coordinates",
                                  f"independent velocities re-selected at this configuration: {', '.join(names)} "
                                  f"(constraint rank {len(rows)} of {m}, {n - len(rows)} degrees of freedom)",
                                  FallbackWarning, stacklevel=4))
        r = len(rows)
        if n - r < 1:
            raise MethodError(f"model {mech.name!r} has no degrees of freedom here (n = {n}, constraint rank {r})")
        if r < m:
            notes.append(note("singular-configuration", f"singular configuration: Φ_q has rank {r} < m = {m}; "
                                                        f"degrees of freedom {n - r} instead of {n - m}"))
        if opts.basis == "partition" and general:
            fun = projected_function(mech, part.rows, part.dependent, part.independent)
            idx = list(part.independent)
            H1, K, C, M, F, R, qd, _, V = fun(op.q, op.qd[idx], op.qdd[idx], op.u, mech.parameter_values, op.t)
            magnitudes = None
            residuals = {"H1": float(np.linalg.norm(H1, np.inf)),
                         "velocity_reconstruction": float(np.linalg.norm(qd - op.qd, np.inf))}
        else:
            if opts.basis == "partition" and small:
                dep, ind = list(part.dependent), list(part.independent)
                Gr = to_dense(G)[list(rows)]
                R = np.zeros((n, len(ind)))
                R[ind, np.arange(len(ind))] = 1.0
                if dep:
                    with one_blas_thread(n):
                        R[dep] = -np.linalg.solve(Gr[:, dep], Gr[:, ind])
                Hd, fqd, fqdd, Md = to_dense(T.H), to_dense(T.f_q), to_dense(T.f_qd), to_dense(T.M)
                K, C, M = R.T @ (Hd - fqd) @ R, -(R.T @ fqdd @ R), R.T @ Md @ R
                F = R.T @ to_dense(T.f_u)

                def magnitudes(R=R):
                    absR = np.abs(R)
                    return (absR.T @ np.abs(Md) @ absR, absR.T @ np.abs(fqdd) @ absR,
                            absR.T @ (np.abs(Hd) + np.abs(fqd)) @ absR)
            else:
                if opts.basis == "partition":
                    dep, ind = list(part.dependent), list(part.independent)
                    Gr = G[list(rows)]
                    Rd = -solve(Gr[:, dep], Gr[:, ind]) if dep else np.zeros((0, len(ind)))
                    R = partition_basis(n, ind, dep, Rd)
                K = congruence(R, T.H - T.f_q)
                C = -congruence(R, T.f_qd)
                M = congruence(R, T.M)
                F = congruence(R, sp.identity(n, format="csc"), T.f_u)
            V = None  # at rest the velocities do not follow the configuration
            if not (opts.basis == "partition" and small):
                def magnitudes(R=R, T=T):
                    absR = abs(R)
                    return (congruence(absR, abs(T.M)), congruence(absR, abs(T.f_qd)),
                            congruence(absR, abs(T.H) + abs(T.f_q)))
            residuals = {}
        Phi_r = T.phi_q[list(rows)] if r < m else T.phi_q
        residuals["projection"] = float(np.abs(to_dense(Phi_r @ R)).max()) if r else 0.0
        M, C, K, F, R, Phi_r = (to_matrix(x, small) for x in (M, C, K, F, R, Phi_r))
        return MethodTerms(M=M, C=C, K=K, F=F, R=R, Phi_q=Phi_r, constraint_rows=tuple(rows),
                           constraint_rank=r, states=names, operating_point=op,
                           residuals=MappingProxyType(residuals), notes=tuple(notes),
                           V=None if V is None else to_matrix(V, small), magnitudes=magnitudes,
                           first_order=None if general else T)


def _partition_move(inv, dG) -> float:
    """How far the dependent block Φ_d moves relative to itself under the displacements (in quadrature):
    the upper bound ‖Φ_d⁻¹‖_F ‖δΦ_q‖_F of ‖Φ_d⁻¹δΦ_d‖_F, not the k r³ product (0.35 ms at N = 20), so a change
    of partition is assumed at least as often; the same test whichever derivative serves the bounds."""
    return float(np.linalg.norm(inv) * np.sqrt(np.sum(np.square(dG))))


register_method(MCS())
