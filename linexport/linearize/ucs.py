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

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from ..equilibrium import OperatingPoint, penalty_equilibrium
from ..errors import MethodError
from ..model import Mechanism
from ..matrices import scale_rows, use_dense
from ..terms import first_order_terms, penalty_first_order_terms, penalty_function
from .partition import check_rank_tol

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
        check_rank_tol(self.rank_tol)
        # beyond these bounds the penalty terms leave double precision's useful range
        for name, lo, hi, open_lo in (("alpha", 0.0, 1e15, True), ("omega", 0.0, 1e8, True), ("xi", 0.0, 1e6, False)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v) \
                    or v > hi or v < lo or (open_lo and v == lo):
                raise MethodError(f"UCS {name}: expected a number in {'(' if open_lo else '['}{lo:g}, {hi:g}], "
                                  f"received {v!r}")
            object.__setattr__(self, name, float(v))
        if not isinstance(self.penalty_equilibrium, bool):
            raise MethodError(f"UCS penalty_equilibrium: expected True or False, received {self.penalty_equilibrium!r}")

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
        T, lam = penalty_first_order_terms(mech, op.q, op.qd, op.u, op.t, Xi * Omega)
        G = T.phi_q
        penalty_mass = G.T @ scale_rows(Xi, G)
        K = T.H + G.T @ scale_rows(Xi * Omega, G) - T.f_q
        C = G.T @ scale_rows(Xi * Theta, G) - T.f_qd
        M = T.M + penalty_mass
        F = T.f_u
        residuals = {"penalty_force": float(np.linalg.norm(T.f - G.T @ lam, np.inf)),
                     "penalty_mass_ratio": float(abs(penalty_mass).max() / max(abs(T.M).max(), 1e-300))}
    else:
        out = penalty_function(mech)(op.q, op.qd, op.qdd, op.u, mech.parameter_values, op.t, Xi, Theta, Omega,
                                     dense=use_dense(mech.n))
        H3, K, C, M, F, _ = out
        G = first_order_terms(mech, op.q, op.qd, op.u, op.t, np.zeros(mech.m)).phi_q
        residuals = {"H3": float(np.linalg.norm(H3, np.inf))}
    return M, C, K, F, op, G, residuals
