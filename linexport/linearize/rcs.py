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
"""

from __future__ import annotations

from dataclasses import dataclass

from ..equilibrium import OperatingPoint
from ..model import Mechanism
from .partition import check_rank_tol, independent_rows
from ..matrices import to_dense
from ..terms import first_order_terms, mass_acceleration_jacobian

__all__ = ["RCSOptions", "linearize_rcs"]


@dataclass(frozen=True)
class RCSOptions:
    """Options of the RCS (descriptor) method.

    Parameters
    ----------
    rank_tol : float
        Relative tolerance for the rank of Φ_q (redundant rows removed).
    """

    rank_tol: float = 1e-8

    def __post_init__(self):
        check_rank_tol(self.rank_tol)


def linearize_rcs(mech: Mechanism, op: OperatingPoint, opts: RCSOptions):
    """Return (M_q, C_q, K_q, F, G, rank, notes, residuals, retained constraint rows)."""
    T = first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam)
    K = T.H - T.f_q
    if not op.static:
        K = K + mass_acceleration_jacobian(mech, op.q, op.qdd)
    rows = independent_rows(to_dense(T.phi_q), opts.rank_tol)
    notes = ()
    if len(rows) < mech.m:
        notes = (f"singular configuration: Φ_q has rank {len(rows)} < m = {mech.m}; "
                 f"{mech.m - len(rows)} redundant constraint rows removed from the pencil",)
    G = T.phi_q[list(rows)]
    return T.M, -T.f_qd, K, T.f_u, G, len(rows), notes, {}, tuple(rows)
