r"""UCS: the penalty formulation (paper Section 3.3).

The multipliers are replaced by λ = Ξ(Φ̈ + ΘΦ̇ + ΩΦ) (Eq. 11), with m×m
diagonal Ξ = αI, Θ = 2ξωI, Ω = ω²I (Section 5; Eq. 11's text says n×n, but
they multiply m-vectors), giving n ODEs (Eq. 12) and their linearization
M_p δq̈ + C_p δq̇ + K_p δq = F_p δu (Eq. 14).  At a static point (Eq. 18):

.. math::
    \mathbf K_p = \mathbf H(\boldsymbol\Xi\boldsymbol\Omega\boldsymbol\Phi)
        + \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\Xi\boldsymbol\Omega\boldsymbol\Phi_{\mathbf q}
        - \mathbf f_{\mathbf q},\quad
    \mathbf C_p = \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\Xi\boldsymbol\Theta\boldsymbol\Phi_{\mathbf q}
        - \mathbf f_{\dot{\mathbf q}},\quad
    \mathbf M_p = \mathbf M + \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\Xi\boldsymbol\Phi_{\mathbf q},

evaluated at the penalty formulation's own equilibrium (Φ ≠ 0 there).  At a
moving point the general Eq. 15 is obtained by differentiating H3 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..equilibrium import OperatingPoint, penalty_equilibrium
from ..errors import MethodError
from ..model import Mechanism
from ..matrices import scale_rows, use_dense
from ..terms import first_order_terms, penalty_function

__all__ = ["UCSOptions", "linearize_ucs"]


@dataclass(frozen=True)
class UCSOptions:
    """Options of the UCS (penalty) method.

    Parameters
    ----------
    alpha : float
        Penalty factor, Ξ = αI.
    xi : float
        Damping ratio of the constraint stabilisation, Θ = 2ξωI.
    omega : float
        Natural frequency of the constraint stabilisation [rad/s], Ω = ω²I.
    penalty_equilibrium : bool
        At a static operating point, first move to the penalty formulation's
        own equilibrium (as the paper does).  If false, linearize at the
        constrained equilibrium, where Eq. 12 is not in equilibrium.
    rank_tol : float
        Relative tolerance of the rank of Φ_q (the number of physical
        eigenvalues is 2(n − rank)).
    """

    alpha: float = 1e6
    xi: float = 1.0
    omega: float = 10.0
    penalty_equilibrium: bool = True
    rank_tol: float = 1e-8

    def __post_init__(self):
        for name in ("alpha", "omega"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise MethodError(f"UCS {name}: expected a finite positive number, received {v!r}")
        if not (isinstance(self.xi, (int, float)) and np.isfinite(self.xi) and self.xi >= 0):
            raise MethodError(f"UCS xi: expected a finite number >= 0, received {self.xi!r}")

    def diagonals(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Diagonals of Ξ, Θ and Ω."""
        one = np.ones(m)
        return self.alpha * one, 2 * self.xi * self.omega * one, self.omega**2 * one


def linearize_ucs(mech: Mechanism, op: OperatingPoint, opts: UCSOptions):
    """Return (M_p, C_p, K_p, F_p, operating point used, Φ_q there, residuals)."""
    Xi, Theta, Omega = opts.diagonals(mech.m)
    if op.static and opts.penalty_equilibrium and op.kind != "penalty":
        op = penalty_equilibrium(mech, op, Xi, Omega, rank_tol=opts.rank_tol)
    if op.static:
        lam = Xi * Omega * first_order_terms(mech, op.q, op.qd, op.u, op.t, np.zeros(mech.m)).phi
        T = first_order_terms(mech, op.q, op.qd, op.u, op.t, lam)
        G = T.phi_q
        K = T.H + G.T @ scale_rows(Xi * Omega, G) - T.f_q
        C = G.T @ scale_rows(Xi * Theta, G) - T.f_qd
        M = T.M + G.T @ scale_rows(Xi, G)
        F = T.f_u
        residuals = {"penalty_force": float(np.linalg.norm(T.f - G.T @ lam, np.inf))}
    else:
        out = penalty_function(mech)(op.q, op.qd, op.qdd, op.u, mech.parameter_values, op.t, Xi, Theta, Omega,
                                     dense=use_dense(mech.n))
        H3, K, C, M, F, _ = out
        G = first_order_terms(mech, op.q, op.qd, op.u, op.t, np.zeros(mech.m)).phi_q
        residuals = {"H3": float(np.linalg.norm(H3, np.inf))}
    return M, C, K, F, op, G, residuals
