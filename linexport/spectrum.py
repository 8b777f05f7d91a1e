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

Two solvers, both applied to the equilibrated pencil (D₁AD₂, D₁ED₂) with
power-of-two row and column scalings, which leaves the eigenvalues unchanged
and keeps the low (bending, pendulum) eigenvalues accurate beside high
(axial) ones — without it a dense QZ of the flexible pendulum's RCS pencil
misses its fourth eigenvalue by 6e-6:

* ``k=None``: the whole spectrum by dense QZ (LAPACK ggev), pencils up to
  :data:`DENSE_EIG_MAX`;
* ``k`` modes (a mode is a conjugate pair or one real eigenvalue) nearest
  ``sigma`` (default 0: the k modes of smallest |s|): ARPACK (implicitly
  restarted Arnoldi, scipy.sparse.linalg.eigs) on the shift-invert operator
  (A − σE)⁻¹E with a sparse LU (SuperLU) of A − σE.  E is never inverted;
  the infinite eigenvalues of the RCS pencil map to 0 and cannot enter the k
  requested; for UCS enough extra eigenpairs are computed to set the 2r
  spurious ones apart.

Eigenvalues are returned sorted by modulus, then by imaginary part, so that
conjugate pairs are adjacent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from threadpoolctl import ThreadpoolController

from .errors import ConvergenceError, MethodError
from .matrices import _equilibration, to_dense

__all__ = ["DENSE_EIG_MAX", "Spectrum", "sort_eigenvalues", "spectrum"]

#: Largest pencil solved by dense QZ when the whole spectrum is asked for.
DENSE_EIG_MAX = 6000

# Handles to the loaded BLAS libraries.  Dense QZ runs with one BLAS thread:
# measured with ``linexport bench`` on this 2-core machine, a second thread never
# made it faster (ratios 0.96-1.04 for pencils of 14 to 1200) and, with the other
# core busy, made a pencil of 86 three times slower (32 ms against 10 ms).
_BLAS = ThreadpoolController()


@dataclass(frozen=True, eq=False)
class Spectrum:
    """Physical and spurious eigenvalues of a linearization.

    Attributes
    ----------
    physical : ndarray of complex
        Eigenvalues of the constrained mechanism, sorted by modulus: all of
        them, or the ``k`` modes nearest ``sigma``.
    spurious : ndarray of complex
        Finite eigenvalues introduced by the formulation that were computed
        (UCS: near the stabilisation poles; none for MCS and RCS).
    infinite : int
        Number of infinite spurious eigenvalues of the pencil (RCS: 3r); they
        are never returned as numbers.
    criterion : str
        How spurious eigenvalues were told apart: ``"none"`` (MCS),
        ``"chordal"`` (RCS, dense), ``"shift-invert"`` (RCS, sparse: the
        infinite ones are not computed) or ``"velocity-constraint"`` (UCS).
    separation : float
        Ratio of the criterion between the best spurious and the worst
        physical eigenvalue (larger is clearer; ``inf`` when nothing was told
        apart).
    measure : ndarray
        The criterion's value for each physical eigenvalue, same order.
    solver : str
        ``"qz"`` or ``"shift-invert"``.
    k, sigma
        Modes requested and shift (None, None for the whole spectrum).
    """

    physical: np.ndarray
    spurious: np.ndarray
    infinite: int
    criterion: str
    separation: float
    measure: np.ndarray
    solver: str
    k: int | None = None
    sigma: complex | None = None


def _finite(s: np.ndarray, method: str) -> np.ndarray:
    if not np.all(np.isfinite(s)):
        what = {"mcs": "M_r", "rcs": "the pencil", "ucs": "M_p"}[method]
        raise ConvergenceError(f"{method.upper()}: infinite or undefined eigenvalues among the physical ones; "
                               f"{what} is singular (a coordinate without inertia?) or the model is badly scaled")
    return s


def sort_eigenvalues(s: np.ndarray) -> np.ndarray:
    """Sort by modulus, then imaginary part (conjugate pairs adjacent)."""
    s = np.asarray(s, dtype=complex)
    return s[np.lexsort((s.imag, np.round(np.abs(s), 12)))]


def _scaled(A, E):
    """The equilibrated pencil and the column scaling (eigenvectors x = c * y)."""
    r, c = _equilibration(abs(A) + abs(E))
    if sp.issparse(A):
        Dr, Dc = sp.diags_array(r), sp.diags_array(c)
        return sp.csc_array(Dr @ A @ Dc), sp.csc_array(Dr @ E @ Dc), c
    return r[:, None] * A * c[None, :], r[:, None] * E * c[None, :], c


def _qz(A, E, vectors: bool):
    A, E = to_dense(A), to_dense(E)
    if A.shape[0] > DENSE_EIG_MAX:
        raise MethodError(f"the whole spectrum of a pencil of size {A.shape[0]} needs a dense QZ "
                          f"(limit {DENSE_EIG_MAX}); ask for the k lowest modes instead (eigs=k)")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(E))):
        raise ConvergenceError("the linearized matrices contain non-finite entries; check the operating point")
    try:
        with _BLAS.limit(limits=1, user_api="blas"):
            if vectors:
                (alpha, beta), V = sla.eig(A, E, right=True, homogeneous_eigvals=True, check_finite=False)
                return alpha, beta, V
            alpha, beta = sla.eig(A, E, right=False, homogeneous_eigvals=True, check_finite=False)
            return alpha, beta, None
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConvergenceError(f"the QZ eigen-solution failed ({exc})") from None


def _shift_invert(A, E, nev: int, sigma: complex):
    """nev eigenpairs of (A, E) nearest sigma by ARPACK on (A − σE)⁻¹E."""
    A, E = sp.csc_array(A), sp.csc_array(E)
    shifted = A - sigma * E if sigma != 0 else A
    try:
        lu = spla.splu(sp.csc_array(shifted))
    except RuntimeError as exc:
        raise ConvergenceError(f"A - sigma E is singular at sigma = {sigma} ({exc}); "
                               "choose another shift (sigma=...)") from None
    dtype = complex if np.iscomplexobj(shifted.data) else float
    N = A.shape[0]
    if nev >= N - 1:
        raise MethodError(f"{nev} eigenpairs requested from a pencil of size {N}: too many for ARPACK")
    op = spla.LinearOperator(A.shape, matvec=lambda x: lu.solve(np.asarray(E @ x, dtype=dtype)), dtype=dtype)
    v0 = np.ones(N, dtype=dtype) / np.sqrt(N)  # a fixed start: the same eigenpairs on every run
    try:
        nu, V = spla.eigs(op, k=nev, which="LM", tol=0, v0=v0, ncv=min(N, max(2 * nev + 1, 30)))
    except spla.ArpackNoConvergence as exc:
        raise ConvergenceError(f"ARPACK did not converge for {nev} eigenpairs near {sigma} ({exc})") from None
    return sigma + 1.0 / nu, V


def _first_modes(s: np.ndarray, k: int, sigma: complex = 0.0, tol: float = 1e-9) -> np.ndarray | None:
    """Indices of the k modes (conjugate pair or real eigenvalue) nearest sigma, or None if incomplete.

    A pair's distance is that of its nearer member, so both members are taken together.
    """
    dist = np.minimum(np.abs(s - sigma), np.abs(np.conj(s) - sigma))
    order = np.lexsort((s.imag, np.round(dist, 12)))
    picked, modes, i = [], 0, 0
    while modes < k and i < order.size:
        j = order[i]
        if abs(s[j].imag) <= tol * max(abs(s[j]), 1.0):
            picked.append(j)
            i += 1
        else:
            if i + 1 >= order.size:
                return None
            picked += [j, order[i + 1]]
            i += 2
        modes += 1
    return np.array(picked) if modes == k else None


def _with_conjugates(s: np.ndarray, V: np.ndarray, tol: float = 1e-9):
    """Complete conjugate pairs (the pencil is real): add conj(s) where it is missing."""
    extra = [j for j in range(s.size) if abs(s[j].imag) > tol * max(abs(s[j]), 1.0)
             and np.min(np.abs(s - np.conj(s[j]))) > 1e3 * tol * max(abs(s[j]), 1.0)]
    if not extra:
        return s, V
    return np.concatenate([s, np.conj(s[extra])]), np.concatenate([V, np.conj(V[:, extra])], axis=1)


def _velocity_violation(phi_q, dq: np.ndarray) -> np.ndarray:
    """‖Φ_q δq‖ / (‖Φ_q‖ ‖δq‖) per eigenvector column (the velocity-level measure of Section 3.3)."""
    G = phi_q
    scale = spla.norm(G, 1) if sp.issparse(G) else np.linalg.norm(G, 1)
    num = np.linalg.norm(G @ dq, axis=0)
    return num / (max(scale, np.finfo(float).tiny) * np.maximum(np.linalg.norm(dq, axis=0), np.finfo(float).tiny))


def _physical_count(measure: np.ndarray, violation_tol: float, gap: float = 100.0) -> int:
    """How many of these eigenpairs are physical: those below the largest jump (≥ ``gap``×) of the sorted
    violations; without such a jump, those below ``violation_tol``."""
    v = np.sort(np.maximum(measure, np.finfo(float).tiny))
    if v.size > 1:
        ratios = v[1:] / v[:-1]
        j = int(np.argmax(ratios))
        if ratios[j] >= gap:
            return j + 1
    return int(np.sum(v < violation_tol))


def _split(values, measure, n_keep):
    order = np.argsort(measure, kind="stable")
    keep, drop = order[:n_keep], order[n_keep:]
    worst = measure[keep].max() if keep.size else 0.0
    best = measure[drop].min() if drop.size else np.inf
    return keep, drop, (float(best / worst) if worst > 0 else np.inf)


def spectrum(method: str, A, E, n: int, dof: int, rank: int, phi_q=None, k: int | None = None,
             sigma: complex = 0.0, violation_tol: float = 1e-3) -> Spectrum:
    """Eigenvalues of a linearization's first-order pencil, spurious ones set apart.

    Parameters
    ----------
    method : {"mcs", "rcs", "ucs"}
    A, E : dense or sparse
        The pencil E ẋ = A x (see ``Linearization.pencil``).
    n, dof, rank : int
        Coordinates, degrees of freedom n − r and constraint rank r.
    phi_q : matrix, optional
        Constraint Jacobian at the operating point (UCS classification).
    k : int, optional
        Number of modes nearest ``sigma``; None for the whole spectrum.
    sigma : complex
        Shift of the shift-invert solver.
    violation_tol : float
        UCS with ``k``: the computed eigenpairs are split at the largest
        (≥ 100×) jump of their velocity-constraint violations (physical ones
        are O(1/α), spurious ones orders larger); without such a jump an
        eigenpair is physical if its violation is below ``violation_tol``.
        For the whole spectrum the 2(n − r) least violating are kept instead.
    """
    As, Es, c = _scaled(A, E)
    infinite = 3 * rank if method == "rcs" else 0
    if k is None:
        alpha, beta, V = _qz(As, Es, vectors=(method == "ucs"))
        if method == "rcs":  # the 2(n − r) largest chordal |β|/hypot(α, β) are finite
            chord = np.abs(beta) / np.maximum(np.hypot(np.abs(alpha), np.abs(beta)), np.finfo(float).tiny)
            keep, drop, sep = _split(alpha, -chord, 2 * dof)
            sep = float(chord[keep].min() / chord[drop].max()) if drop.size and chord[drop].max() > 0 else np.inf
            with np.errstate(divide="ignore", invalid="ignore"):
                s = _finite(alpha[keep] / beta[keep], method)
            order = np.lexsort((s.imag, np.round(np.abs(s), 12)))
            return Spectrum(s[order], np.zeros(0, complex), infinite, "chordal", sep, chord[keep][order], "qz")
        with np.errstate(divide="ignore", invalid="ignore"):
            s = alpha / beta
        if method == "mcs":
            _finite(s, method)
    else:
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise MethodError(f"eigs: expected a positive number of modes, received {k!r}")
        if k > dof:
            raise MethodError(f"eigs: {k} modes requested, the linearization has {dof} degrees of freedom")
        extra = 2 * rank + 4 if method == "ucs" else 2
        nev = 2 * k + extra
        while True:
            if nev >= As.shape[0] - 2:  # ARPACK needs nev < N - 1: the whole spectrum is cheaper
                full = spectrum(method, A, E, n, dof, rank, phi_q, None, violation_tol=violation_tol)
                idx = _first_modes(full.physical, k, sigma)
                return Spectrum(full.physical[idx], full.spurious, infinite, full.criterion, full.separation,
                                full.measure[idx], "qz", k, sigma)
            s, V = _shift_invert(As, Es, nev, sigma)
            if np.iscomplexobj(sigma) and sigma.imag != 0:
                s, V = _with_conjugates(s, V)
            if method == "ucs":  # a subset: split at the largest gap of the violations (or at violation_tol)
                measure = _velocity_violation(phi_q, (c[:, None] * V)[:n])
                keep, drop, sep = _split(s, measure, _physical_count(measure, violation_tol))
                idx = _first_modes(s[keep], k, sigma)
                if idx is not None:
                    phys = keep[idx]
                    order = np.lexsort((s[phys].imag, np.round(np.abs(s[phys]), 12)))
                    return Spectrum(s[phys][order], sort_eigenvalues(s[drop]), 0, "velocity-constraint", sep,
                                    measure[phys][order], "shift-invert", k, sigma)
            else:
                idx = _first_modes(s, k, sigma)
                if idx is not None:
                    order = np.lexsort((s[idx].imag, np.round(np.abs(s[idx]), 12)))
                    crit = "none" if method == "mcs" else "shift-invert"
                    return Spectrum(s[idx][order], np.zeros(0, complex), infinite, crit, np.inf,
                                    np.zeros(idx.size), "shift-invert", k, sigma)
            nev = min(2 * nev, As.shape[0] - 2)
    if method == "mcs":
        return Spectrum(sort_eigenvalues(s), np.zeros(0, complex), 0, "none", np.inf, np.zeros(s.size), "qz")
    measure = _velocity_violation(phi_q, (c[:, None] * V)[:n])
    keep, drop, sep = _split(s, measure, 2 * dof)
    _finite(s[keep], method)
    order = np.lexsort((s[keep].imag, np.round(np.abs(s[keep]), 12)))
    return Spectrum(s[keep][order], sort_eigenvalues(s[drop]), 0, "velocity-constraint", sep,
                    measure[keep][order], "qz")
