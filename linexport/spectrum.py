r"""Eigenanalysis of linearized mechanisms and the separation of spurious eigenvalues.

Every method hands a first-order pencil :math:`(\mathbf A, \mathbf E)`,
:math:`\mathbf E\dot{\mathbf x} = \mathbf A\mathbf x`, to the generalized (QZ)
eigen-solver; no inverse of E is ever formed (E is singular for RCS, Eq. 9).

* MCS (Eq. 6): every eigenvalue is physical.
* RCS (Eqs. 8–9): the pencil of size 2n+m (2n+r after removing redundant
  constraint rows) has 2(n−r) finite eigenvalues and 3r infinite ones.  QZ
  returns pairs (α, β) with s = α/β; the 2(n−r) pairs of largest chordal
  ``|β|/hypot(α, β)`` are the physical eigenvalues, the others are reported
  as ``inf``, and the gap between the last kept and the first rejected
  chordal value is reported as ``separation``.
* UCS (Eq. 14): 2n finite eigenvalues, of which 2m (2r) are spurious.  As in
  Section 3.3, an eigenvector v = [δq; δq̇] of a physical eigenvalue nearly
  satisfies the velocity constraint Φ_q δq̇ = 0; the measure
  ‖Φ_q δq‖ / (‖Φ_q‖₂ ‖δq‖) (equal to the velocity-level one, since
  δq̇ = s δq) is computed for every eigenvalue and the 2(n−r) smallest are kept.

Eigenvalues are returned sorted by modulus, then by imaginary part, so that
conjugate pairs are adjacent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .errors import ConvergenceError

__all__ = ["Spectrum", "sort_eigenvalues", "pencil_eigenvalues", "classify_descriptor", "classify_penalty"]


@dataclass(frozen=True, eq=False)
class Spectrum:
    """Physical and spurious eigenvalues of a linearization.

    Attributes
    ----------
    physical : ndarray of complex
        The eigenvalues of the constrained mechanism (sorted).
    spurious : ndarray of complex
        Eigenvalues introduced by the formulation (``inf`` for the infinite
        eigenvalues of the RCS pencil).
    criterion : str
        How they were told apart: ``"none"`` (MCS), ``"chordal"`` (RCS) or
        ``"velocity-constraint"`` (UCS).
    separation : float
        Ratio between the worst physical and the best spurious value of the
        criterion (larger is a clearer separation; ``inf`` for MCS).
    measure : ndarray
        The criterion's value for each physical eigenvalue, same order.
    """

    physical: np.ndarray
    spurious: np.ndarray
    criterion: str
    separation: float
    measure: np.ndarray


def sort_eigenvalues(s: np.ndarray) -> np.ndarray:
    """Sort by modulus, then imaginary part; tiny imaginary noise of real roots is kept."""
    s = np.asarray(s, dtype=complex)
    order = np.lexsort((s.imag, np.round(np.abs(s), 12)))
    return s[order]


def _dense(x):
    return x.toarray() if sp.issparse(x) else np.asarray(x, dtype=float)


def pencil_eigenvalues(A, E, vectors: bool = False):
    """Generalized eigenvalues of (A, E) by QZ, as homogeneous pairs (α, β).

    Returns ``(alpha, beta)`` or ``(alpha, beta, V)`` with right eigenvectors.
    """
    A, E = _dense(A), _dense(E)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(E))):
        raise ConvergenceError("the linearized matrices contain non-finite entries; check the operating point")
    try:
        if vectors:
            (alpha, beta), V = sla.eig(A, E, right=True, homogeneous_eigvals=True, check_finite=False)
            return alpha, beta, V
        alpha, beta = sla.eig(A, E, right=False, homogeneous_eigvals=True, check_finite=False)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConvergenceError(f"the QZ eigen-solution failed ({exc})") from None
    return alpha, beta


def classify_descriptor(alpha: np.ndarray, beta: np.ndarray, n_finite: int) -> Spectrum:
    """Keep the ``n_finite`` eigenvalues of largest chordal |β|/hypot(α, β)."""
    chord = np.abs(beta) / np.maximum(np.hypot(np.abs(alpha), np.abs(beta)), np.finfo(float).tiny)
    order = np.argsort(-chord, kind="stable")
    keep, drop = order[:n_finite], order[n_finite:]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(np.abs(beta) > 0, alpha / np.where(beta == 0, 1, beta), np.inf)
    physical = s[keep]
    first_rejected = chord[drop].max() if drop.size else 0.0
    last_kept = chord[keep].min() if keep.size else 1.0
    separation = float(last_kept / first_rejected) if first_rejected > 0 else np.inf
    order_sorted = np.lexsort((physical.imag, np.round(np.abs(physical), 12)))
    # by construction these are the 3r infinite eigenvalues of the pencil; the finite
    # values QZ may print for some of them are rounding artefacts, the chordal gap shows it
    spurious = np.full(drop.size, np.inf, dtype=complex)
    return Spectrum(physical[order_sorted], spurious, "chordal", separation, chord[keep][order_sorted])


def classify_penalty(values: np.ndarray, dq: np.ndarray, phi_q, n_physical: int) -> Spectrum:
    """Keep the ``n_physical`` eigenvalues whose eigenvectors best satisfy Φ_q δq̇ = 0."""
    G = _dense(phi_q)
    scale = np.linalg.norm(G, 2) if G.size else 1.0
    viol = np.linalg.norm(G @ dq, axis=0) / (scale * np.maximum(np.linalg.norm(dq, axis=0), np.finfo(float).tiny))
    order = np.argsort(viol, kind="stable")
    keep, drop = order[:n_physical], order[n_physical:]
    worst_kept = viol[keep].max() if keep.size else 0.0
    best_drop = viol[drop].min() if drop.size else np.inf
    separation = float(best_drop / worst_kept) if worst_kept > 0 else np.inf
    phys = values[keep]
    order_sorted = np.lexsort((phys.imag, np.round(np.abs(phys), 12)))
    return Spectrum(phys[order_sorted], sort_eigenvalues(values[drop]), "velocity-constraint",
                    separation, viol[keep][order_sorted])
