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
from ..errors import MethodError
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
        RCS: the retained (linearly independent) rows of Φ_q, r × n.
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
