r"""The index-1 ODE with Baumgarte stabilisation that a nonlinear FMU integrates where a penalty cannot.

The penalty ODE (Eq. 12, :mod:`linexport.export.fmu_penalty`) needs a penalty equilibrium near the
constrained one and a penalty mass matrix whose rounding stays within the penalty's own error; Andrews'
mechanism has no such equilibrium, and the flexible pendulum at its default size no such α.  The index-1
form needs neither: with x = (q, q̇),

.. math::
    \begin{bmatrix}\mathbf M & \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\\
    \boldsymbol\Phi_{\mathbf q} & \mathbf 0\end{bmatrix}
    \begin{bmatrix}\ddot{\mathbf q}\\ \boldsymbol\lambda\end{bmatrix}
    = \begin{bmatrix}\mathbf f\\ -\dot{\boldsymbol\Phi}_{\mathbf q}\dot{\mathbf q} - \dot{\boldsymbol\Phi}_t
    - 2\xi\omega\dot{\boldsymbol\Phi} - \omega^2\boldsymbol\Phi\end{bmatrix},

so the constraints obey Φ̈ + 2ξωΦ̇ + ω²Φ = 0 (Baumgarte, *Comput. Methods Appl. Mech. Eng.* 1, 1972): a drift
off the constraint manifold decays with the time constant 1/(ξω), and on it the motion is the constrained
mechanism's exactly, with the constrained equilibrium as its rest point (no penalty error).  The price: the
saddle-point (KKT) matrix must be regular, i.e. Φ_q of full row rank — redundant constraints (Bricard's
mechanism) and singular configurations need the penalty.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

from ..errors import ExportError
from ..matrices import equilibrate, symmetric_condition
from .fmu_penalty import rounding_tolerance

__all__ = ["MAX_ROUNDING", "FMUBaumgarte", "fmu_baumgarte"]

#: The largest relative rounding of the accelerations (eps · κ₂ of the equilibrated KKT matrix) an index-1 FMU
#: is written with: the coarsest penalty error the penalty's own rule accepts (R = 1e3).
MAX_ROUNDING = 1e-3


@dataclasses.dataclass(frozen=True)
class FMUBaumgarte:
    """The index-1 Baumgarte ODE a nonlinear FMU integrates, as set up by :func:`fmu_baumgarte`.

    Attributes
    ----------
    xi, omega : float
        The stabilisation: Φ̈ + 2ξωΦ̇ + ω²Φ = 0.
    operating_point : OperatingPoint
        The constrained equilibrium: the FMU's start state, where the ODE is at rest.
    scaling : ndarray
        The symmetric equilibration D (powers of two, n + m) of the KKT matrix K: the FMU solves
        (D K D) y = D r, [q̈; λ] = D y.
    cond_K : float
        κ₂(D K D) at the start state.
    rounding : float
        eps · κ₂(D K D), the relative rounding of the FMU's accelerations.
    tolerance : float
        The DefaultExperiment's tolerance (:func:`~linexport.export.fmu_penalty.rounding_tolerance`).
    reason : str
        Why this formulation, in words (recorded in the FMU's description).
    """

    xi: float
    omega: float
    operating_point: object
    scaling: np.ndarray
    cond_K: float
    rounding: float
    tolerance: float
    reason: str

    def annotation(self) -> dict:
        """The record in the FMU's ``org.linexport`` annotation (key ``"baumgarte"``)."""
        return {"xi": self.xi, "omega": self.omega, "cond_K": self.cond_K, "rounding": self.rounding,
                "tolerance": self.tolerance, "reason": self.reason}

    def acceleration(self, mech):
        """The CasADi MX Function ``qdd(q, qd, u, p)`` of the ODE (autonomous models only).

        The KKT solve is a CasADi linear-solver node (sparse Householder QR, backward stable and
        code-generable) of the equilibrated matrix, whose scaling is fixed at the start state.
        """
        import casadi as ca

        from ..terms import index1_ode_function

        g, n, m = mech.graph, mech.n, mech.m
        names = ("q", "qd", "u", "p")
        args = [ca.MX.sym(name, x.sparsity()) for name, x in zip(names, (g.q, g.qd, g.u, g.p))]
        q, qd, u, p = args
        theta, omega2 = 2 * self.xi * self.omega * np.ones(m), self.omega**2 * np.ones(m)
        f, M, G, gamma = index1_ode_function(mech)(q, qd, u, p, 0.0, theta, omega2)
        K = ca.blockcat([[M, G.T], [G, ca.MX(m, m)]])
        D = ca.DM(sp.diags_array(self.scaling).tocsc())
        y = ca.solve(ca.mtimes(ca.mtimes(D, K), D), ca.mtimes(D, ca.vertcat(f, -gamma)), "qr")
        return ca.Function("qdd", args, [ca.mtimes(D, y)[:n]], list(names), ["qdd"])


def kkt_matrix(mech, q, xi: float = 1.0, omega: float = 10.0):
    """The KKT matrix [[M, Φ_qᵀ], [Φ_q, 0]] at rest at ``q`` (sparse), from the index-1 terms."""
    from ..terms import index1_ode_function

    n, m = mech.n, mech.m
    out = index1_ode_function(mech)(q, np.zeros(n), np.zeros(len(mech.inputs)), mech.parameter_values, 0.0,
                                    2 * xi * omega * np.ones(m), omega**2 * np.ones(m))
    M, G = (sp.csc_array(dm.sparse()) for dm in out[1:3])
    return sp.block_array([[M, G.T], [G, None]], format="csc")


def fmu_baumgarte(mech, op, *, xi: float = 1.0, omega: float = 10.0, reason: str = "formulation='baumgarte'"
                  ) -> FMUBaumgarte:
    r"""The index-1 Baumgarte ODE of :func:`~linexport.export_nonlinear_fmu` at the constrained equilibrium ``op``.

    Parameters
    ----------
    mech : Mechanism
    op : OperatingPoint
        A constrained equilibrium (``op.kind`` not ``"penalty"``): the start state.
    xi, omega : float
        The stabilisation's damping ratio and natural frequency [rad/s] (those of the penalty's, Eq. 12:
        :class:`linexport.UCSOptions`' defaults 1 and 10).
    reason : str
        The choice's reason in words, for the record.

    Raises
    ------
    ExportError
        A penalty equilibrium as ``op``; non-positive ``xi`` or ``omega``; a singular KKT matrix (Φ_q not of
        full row rank: redundant constraints or a singular configuration; the penalty formulation handles
        both); eps · κ₂ above :data:`MAX_ROUNDING`.

    Notes
    -----
    The FMU's accelerations come from a backward-stable solve of D K D (Householder QR), so their relative
    rounding is of order eps · κ₂(D K D) (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed.,
    Ch. 19), and the DefaultExperiment's tolerance is that, rounded up to one digit, never below 1e-12 — the
    argument of :func:`~linexport.export.penalty_tolerance`.  D is Ruiz's symmetric equilibration (powers of
    two, exact) at the start state: measured κ₂ before and after, 7.1e2 → 17 on Andrews' mechanism, 7.4e9 →
    1.2e8 on the flexible pendulum at n_p = 50.
    """
    if op.kind == "penalty":
        raise ExportError("nonlinear FMU export, formulation='baumgarte': op is a penalty equilibrium; the index-1 "
                          "ODE rests at the constrained equilibrium (linexport.static_equilibrium)")
    for label, value in (("xi", xi), ("omega", omega)):
        if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
            raise ExportError(f"nonlinear FMU export, formulation='baumgarte': {label}: expected a positive "
                              f"number, received {value!r}")
    K = kkt_matrix(mech, op.q, xi, omega)
    d, _ = equilibrate(K)  # symmetric K: equal row and column factors
    D = sp.diags_array(d)
    kappa = symmetric_condition(sp.csc_array(D @ K @ D), "the KKT matrix")
    noise = np.finfo(float).eps * kappa
    if not noise < 1.0:
        raise ExportError(f"nonlinear FMU export, formulation='baumgarte': the KKT matrix [[M, Φ_qᵀ], [Φ_q, 0]] "
                          f"of {mech.name!r} is singular at the start state (condition {kappa:.1e}): Φ_q has "
                          "dependent rows (redundant constraints or a singular configuration); the penalty "
                          "formulation (formulation='penalty') handles both")
    if noise > MAX_ROUNDING:
        raise ExportError(f"nonlinear FMU export, formulation='baumgarte': the accelerations carry a relative "
                          f"rounding error of up to eps·cond(DKD) = {noise:.1e}, more than {MAX_ROUNDING:g}")
    tolerance = rounding_tolerance(noise)
    return FMUBaumgarte(float(xi), float(omega), op, d, kappa, noise, tolerance,
                        f"{reason}; eps cond(DKD) = {noise:.2g}")
