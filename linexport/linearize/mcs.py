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

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..equilibrium import OperatingPoint
from ..errors import MethodError
from ..model import Mechanism
from .partition import check_rank_tol, independent_rows, partition
from ..matrices import to_dense, use_dense
from ..terms import first_order_terms, projected_function

__all__ = ["MCSOptions", "linearize_mcs"]


@dataclass(frozen=True)
class MCSOptions:
    """Options of the MCS (velocity projection) method.

    Parameters
    ----------
    independent : tuple of str or None
        Independent coordinates z for coordinate partitioning (the paper uses
        ``("phi",)`` for the four-bar); None picks them by pivoted QR of Φ_q.
    basis : {"partition", "nullspace"}
        R by coordinate partitioning (sparse, exact ∂R/∂z at any operating
        point) or an orthonormal basis of the null space of Φ_q (dense; static
        operating points only).
    on_singular : {"reselect", "raise"}
        At a singular configuration, or when the given independent
        coordinates are not valid, choose them anew (the degrees of freedom
        grow, and a note says so) or raise SingularConfigurationError.
    rank_tol : float
        Relative tolerance of the rank decisions on Φ_q.
    """

    independent: tuple[str, ...] | None = None
    basis: str = "partition"
    on_singular: str = "reselect"
    rank_tol: float = 1e-8

    def __post_init__(self):
        check_rank_tol(self.rank_tol)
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
            object.__setattr__(self, "independent", ind)


def linearize_mcs(mech: Mechanism, op: OperatingPoint, opts: MCSOptions):
    """Return (M_r, C_r, K_r, F_r, R, state names, rank, notes, residuals).

    Matrices are dense for small mechanisms and sparse for large ones
    (:func:`linexport.matrices.use_dense`).
    """
    dense = use_dense(mech.n)
    T = first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam)
    G = to_dense(T.phi_q)
    n, m = mech.n, mech.m
    notes = []
    if opts.basis == "nullspace":
        if not op.static:
            raise MethodError("MCS basis='nullspace' defines quasi-velocities and is offered at static operating "
                              "points only; use basis='partition' at a moving operating point")
        rows = independent_rows(G, opts.rank_tol)
        R = sla.null_space(G[list(rows)]) if rows else np.eye(n)
        names = tuple(f"z{i}" for i in range(R.shape[1]))
    else:
        part = partition(G, mech.coordinates, opts.independent, opts.on_singular, opts.rank_tol)
        rows = part.rows
        names = tuple(mech.coordinates[i] for i in part.independent)
        if part.reselected:
            notes.append(f"independent velocities re-selected at this configuration: {', '.join(names)} "
                         f"(constraint rank {len(rows)} of {m}, {n - len(rows)} degrees of freedom)")
    r = len(rows)
    if n - r < 1:
        raise MethodError(f"model {mech.name!r} has no degrees of freedom here (n = {n}, constraint rank {r})")
    if r < m:
        notes.append(f"singular configuration: Φ_q has rank {r} < m = {m}; "
                     f"degrees of freedom {n - r} instead of {n - m}")
    if opts.basis == "partition" and not op.static:
        fun = projected_function(mech, part.rows, part.dependent, part.independent)
        idx = list(part.independent)
        H1, K, C, M, F, R, qd, _ = fun(op.q, op.qd[idx], op.qdd[idx], op.u, mech.parameter_values, op.t,
                                       dense=dense)
        residuals = {"H1": float(np.linalg.norm(H1, np.inf)),
                     "velocity_reconstruction": float(np.linalg.norm(qd - op.qd, np.inf))}
    else:
        if opts.basis == "partition":
            dep, ind = list(part.dependent), list(part.independent)
            Gr = G[list(rows)]
            Rd = -sla.solve(Gr[:, dep], Gr[:, ind]) if dep else np.zeros((0, len(ind)))
            if dense:
                R = np.zeros((n, len(ind)))
                R[ind, :] = np.eye(len(ind))
                R[dep, :] = Rd
            else:  # identity rows for z, the (dense, r × (n−r)) solved block for d
                P = sp.csc_array((np.ones(n), (np.array(ind + dep), np.arange(n))), shape=(n, n))
                R = sp.csc_array(P @ sp.vstack([sp.identity(len(ind), format="csc"), sp.csc_array(Rd)]))
        RT = R.T
        K = RT @ (T.H - T.f_q) @ R
        C = -(RT @ T.f_qd @ R)
        M = RT @ T.M @ R
        F = RT @ T.f_u
        residuals = {}
    residuals["projection"] = float(np.abs(to_dense(G[list(rows)] @ R)).max()) if r else 0.0
    return M, C, K, F, R, names, r, tuple(notes), residuals
