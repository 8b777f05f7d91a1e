r"""The eigen engine: every generalized eigenproblem of linexport is solved here.

A linearization hands its first-order pencil :math:`(\mathbf A, \mathbf E)`,
:math:`\mathbf E\dot{\mathbf x} = \mathbf A\mathbf x`, and a
:class:`Classifier` saying how its spurious eigenvalues are told apart to
:func:`eigenpairs`; the spectrum of a :class:`~linexport.Linearization`, the
reduction of a descriptor system and the modal reduced-order models all use
it.  No inverse of E is ever formed (E is singular for RCS, Eq. 9).

Steps, in order:

1. **Equilibration** (:func:`equilibrate_pencil`): power-of-two row and column
   scalings D₁(A, E)D₂ (Ruiz), which leave the eigenvalues unchanged and
   keep the low (bending, pendulum) eigenvalues accurate beside the high
   (axial) ones — without it a dense QZ of the flexible pendulum's RCS pencil
   misses its fourth eigenvalue by 6e-6.
2. **Solver** (``solver="auto"``):

   * ``"qz"``: LAPACK's QZ (ggev) of the whole pencil, with right and/or
     left eigenvectors when needed; for the whole spectrum (``k=None``) and for
     pencils too small for ARPACK;
   * ``"shift-invert"``: ARPACK (implicitly restarted Arnoldi,
     scipy.sparse.linalg.eigs) on (A − σE)⁻¹E with a SuperLU factorisation of
     A − σE, for k modes nearest σ; infinite eigenvalues map to 0 and cannot
     enter; left eigenvectors from the transposed pencil.  Also for the whole
     physical spectrum (``k=None``) when the classifier knows it is small: a
     pencil of at least :data:`SHIFT_INVERT_MIN` with at most 1/:data:`SHIFT_INVERT_RATIO`
     of its size physical (the four-bar has 2 physical eigenvalues at every N,
     its RCS pencil 6N + 8); where A is singular there (σ = 0 an eigenvalue), QZ,
     with a :class:`~linexport.FallbackWarning`.

   * ``"eigh"`` / ``"eigsh"`` (:func:`symmetric_eigenpairs`): an undamped
     second-order pencil with symmetric M and K (MCS at a static point of a
     conservative model) is K x = μ M x, s = ±i√μ — LAPACK's symmetric-definite
     solver (dense), or ARPACK's symmetric Lanczos in shift-invert mode
     (sparse, k modes), on a problem half the size, each pair from one x.
3. **Classification** (:class:`Classifier`):

   * ``"none"`` (MCS, Eq. 6): every eigenvalue is physical (and must be finite);
   * ``"infinite"`` (RCS, Eqs. 8–9, and descriptor systems): the finite
     eigenvalues are the ``n_physical`` pairs (α, β) of largest chordal
     value |β|/hypot(α, β) — or, if the count is unknown, those above
     :data:`CHORDAL_INFINITE`;
   * ``"velocity-constraint"`` (UCS, Eq. 14, Section 3.3): an eigenvector
     [δq; δq̇] of a physical eigenvalue nearly satisfies Φ_q δq̇ = 0, so the
     measure ‖Φ_q δq‖ / (‖Φ_q‖₁ ‖δq‖) is computed for each; of the whole
     spectrum the ``n_physical`` least violating are kept, of a partial one
     those below the largest jump (≥ :data:`VIOLATION_GAP`) of the sorted
     measures, or below :data:`VIOLATION_TOL` without such a jump.

   ``separation`` reports how clearly the two sets were told apart: the ratio
   of the criterion between the best spurious and the worst physical
   eigenvalue (``inf`` when nothing was set apart).
4. **Selection and sorting**: ``k`` modes (a conjugate pair or one real
   eigenvalue each, real when |Im s| ≤ :data:`REAL_TOL`·max(|s|, 1)) nearest
   σ (:func:`nearest_modes`); values sorted by modulus, then imaginary part
   (:func:`sort_order`), so conjugates are adjacent.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ConvergenceError, FallbackWarning, MethodError, note
from .matrices import DENSE_MAX, equilibrate, one_blas_thread, sparse_lu, to_csc, to_dense

__all__ = [
    "CHORDAL_INFINITE",
    "PAIR_TOL",
    "DENSE_EIG_MAX",
    "DENSE_PAIRS_MAX",
    "REAL_TOL",
    "SHIFT_INVERT_MIN",
    "SHIFT_INVERT_RATIO",
    "VIOLATION_GAP",
    "VIOLATION_TOL",
    "Classifier",
    "Spectrum",
    "eigenpairs",
    "qz",
    "symmetric_eigenpairs",
    "is_symmetric_undamped",
    "second_order_left",
    "equilibrate_pencil",
    "finite_mask",
    "nearest_modes",
    "sort_order",
]

#: Largest pencil whose whole spectrum is computed by dense QZ.
DENSE_EIG_MAX = 6000
#: Largest pencil for which a modal ROM takes its k modes with both eigenvectors from one dense QZ.
DENSE_PAIRS_MAX = 2000
#: Without a known count, a QZ pair with chordal value |β|/hypot(α, β) at or below this is infinite
#: (|s| ≳ 1e10 after equilibration: QZ leaves β = O(eps) for a true infinite eigenvalue).
CHORDAL_INFINITE = 1e-10
#: Relative distance within which two eigenvalues are taken as conjugates of each other.
PAIR_TOL = 1e-6
#: A jump of the sorted velocity-constraint measures by this factor separates physical from spurious.
VIOLATION_GAP = 100.0
#: Without such a jump, a measure below this value is physical.
VIOLATION_TOL = 1e-3
#: |Im s| ≤ REAL_TOL · max(|s|, 1): a real eigenvalue (a mode of its own).
REAL_TOL = 1e-9
#: Smallest pencil whose whole physical spectrum may be computed by shift-invert (QZ of a pencil of 300 takes
#: about 30 ms here, the sparse factorisation and Arnoldi a few).
SHIFT_INVERT_MIN = 300
#: ... when at most this fraction (1/ratio) of the pencil's eigenvalues are physical.
SHIFT_INVERT_RATIO = 8
#: Rounding of the pencil's entries assumed by the error bounds, in ulps of its norm (:func:`error_bounds`).
BOUND_ULPS = 16.0

_SOLVERS = ("auto", "qz", "shift-invert")


@dataclass(frozen=True)
class Classifier:
    """How the spurious eigenvalues of a pencil are told apart (see the module text).

    Create with :meth:`none`, :meth:`infinite` or :meth:`velocity_constraint`.

    Attributes
    ----------
    kind : {"none", "infinite", "velocity-constraint"}
    n_physical : int or None
        Number of physical (finite) eigenvalues, 2·dof, when known.
    n_infinite : int
        Number of infinite eigenvalues reported (RCS: 3r); never computed as numbers.
    phi_q : scipy.sparse.csc_array or None
        Constraint Jacobian for the velocity-constraint test.
    n : int or None
        Rows of δq at the top of the state vector (velocity-constraint test).
    """

    kind: str
    n_physical: int | None = None
    n_infinite: int = 0
    phi_q: sp.csc_array | None = None
    n: int | None = None

    @classmethod
    def none(cls, n_physical: int | None = None) -> "Classifier":
        """Every eigenvalue is physical (an ODE with a regular mass matrix)."""
        return cls("none", n_physical)

    @classmethod
    def infinite(cls, n_physical: int | None, n_infinite: int = 0) -> "Classifier":
        """The physical eigenvalues are the finite ones (a descriptor pencil)."""
        return cls("infinite", n_physical, int(n_infinite))

    @classmethod
    def velocity_constraint(cls, n_physical: int, phi_q, n: int) -> "Classifier":
        """Physical eigenvectors satisfy Φ_q δq ≈ 0 (penalty formulations, Section 3.3)."""
        return cls("velocity-constraint", n_physical, 0, phi_q if isinstance(phi_q, np.ndarray) else to_csc(phi_q),
                   int(n))

    @property
    def criterion(self) -> str:
        """Name of the criterion as reported in results."""
        return {"none": "none", "infinite": "chordal", "velocity-constraint": "velocity-constraint"}[self.kind]


@dataclass(frozen=True, eq=False)
class Spectrum:
    """Physical and spurious eigenvalues of a pencil, with eigenvectors if asked for.

    Attributes
    ----------
    physical : ndarray of complex
        Physical eigenvalues, sorted by modulus then imaginary part: all of
        them, or the ``k`` modes nearest ``sigma``.
    spurious : ndarray of complex
        Finite spurious eigenvalues that were computed (UCS: near the
        stabilisation poles; none for MCS and RCS).
    infinite : int
        Number of infinite spurious eigenvalues of the pencil (RCS: 3r); never
        returned as numbers.
    criterion : str
        ``"none"``, ``"chordal"``, ``"velocity-constraint"``, or
        ``"shift-invert"`` (finite eigenvalues of a descriptor pencil by
        shift-invert: the infinite ones are not computed).
    separation : float
        Ratio of the criterion between the best spurious and the worst
        physical eigenvalue (larger is clearer; ``inf`` when nothing was set apart).
    measure : ndarray
        The criterion's value for each physical eigenvalue, same order.
    solver : {"qz", "shift-invert", "eigh", "eigsh", "eig"}
        The solver used ("eig": the standard eigen-solution of E⁻¹A, in :func:`linexport.linearize_batch`).
    k, sigma
        Modes requested and shift (None, None for the whole spectrum).
    right, left : ndarray or None
        Right (A v = s E v) and left (wᴴA = s wᴴE) eigenvectors of the
        physical eigenvalues, columns in the same order, in the pencil's own
        (unscaled) coordinates; None unless asked for.
    notes : tuple of Note
        How the solution was reached where it was not the first way: a QZ that LAPACK did not converge and
        an exactly equivalent pencil solved instead (:func:`qz`), a shift-invert that fell back to QZ.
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
    right: np.ndarray | None = None
    left: np.ndarray | None = None
    notes: tuple = ()


def error_bounds(A, E, s: np.ndarray, V: np.ndarray, W: np.ndarray, absA=None, absE=None) -> np.ndarray:
    r"""First-order error bounds of computed eigenpairs of the pencil (A, E), componentwise.

    For an eigenvalue s with right and left vectors v, w the first-order change under perturbations
    δA, δE is wᴴ(δA − s δE)v / wᴴEv (Stewart & Sun, *Matrix Perturbation Theory*, VI.2).  With the
    computed pair's residual r = A v − s E v (the solver's backward error) and a componentwise rounding
    of the pencil's entries, |δA| ≤ u|A|, |δE| ≤ u|E| (u = :data:`BOUND_ULPS` · eps, the terms that
    formed them),

    .. math:: |\delta s| \le \frac{|w^{\mathrm H} r| + u\,|w|^{\mathrm T}(|A| + |s|\,|E|)\,|v|}
              {|w^{\mathrm H} E v|} .

    Componentwise, it does not charge a penalty stiffness of 1e8 to a mode that never sees it (a
    normwise bound overstated UCS's rounding error 1e4-fold).  ``absA``, ``absE`` (default |A|, |E|) are
    the magnitudes of the terms each entry was formed from, where they exceed the entries (cancellation:
    MCS's Rᵀ K R).
    """
    u = BOUND_ULPS * np.finfo(float).eps
    s = np.asarray(s, dtype=complex)
    if s.size == 0:
        return np.zeros(0)
    AV, EV = A @ V, E @ V
    Wc = np.conj(W)
    denom = np.abs(np.sum(Wc * EV, axis=0))
    residual = np.abs(np.sum(Wc * (AV - EV * s[None, :]), axis=0))
    absV = np.abs(V)
    absA = abs(A) if absA is None else absA
    absE = abs(E) if absE is None else absE
    rounding = u * np.sum(np.abs(W) * (absA @ absV + (absE @ absV) * np.abs(s)[None, :]), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denom > 0, (residual + rounding) / denom, np.inf)


def sort_order(s: np.ndarray) -> np.ndarray:
    """Indices sorting ``s`` by modulus (to 12 digits), then |imaginary part|, then imaginary part, so that
    conjugate pairs are adjacent (negative imaginary part first) even beside a real eigenvalue of equal modulus."""
    s = np.asarray(s, dtype=complex)
    return np.lexsort((s.imag, np.round(np.abs(s.imag), 12), np.round(np.abs(s), 12)))


def _is_real(s) -> np.ndarray:
    s = np.asarray(s, dtype=complex)
    return np.abs(s.imag) <= REAL_TOL * np.maximum(np.abs(s), 1.0)


def equilibrate_pencil(A, E, dense: bool = False):
    """The equilibrated pencil (D₁AD₂, D₁ED₂) and the scalings (r, c) = (diag D₁, diag D₂).

    Sparse (CSC) matrices, or dense arrays with ``dense``.  Right eigenvectors
    of the original pencil are ``c * y``, left ones ``r * z`` for those (y, z)
    of the scaled one.
    """
    if dense:
        A, E = to_dense(A).astype(float), to_dense(E).astype(float)
        r, c = equilibrate(np.abs(A) + np.abs(E))
        return r[:, None] * A * c[None, :], r[:, None] * E * c[None, :], r, c
    A, E = to_csc(A), to_csc(E)
    r, c = equilibrate(abs(A) + abs(E))
    Dr, Dc = sp.diags_array(r), sp.diags_array(c)
    return sp.csc_array(Dr @ A @ Dc), sp.csc_array(Dr @ E @ Dc), r, c


def chordal(alpha, beta) -> np.ndarray:
    """|β| / hypot(α, β): 1 for s = 0, 0 for an infinite eigenvalue."""
    return np.abs(beta) / np.maximum(np.hypot(np.abs(alpha), np.abs(beta)), np.finfo(float).tiny)


def finite_mask(alpha, beta, n_finite: int | None = None) -> np.ndarray:
    """Which QZ pairs (α, β) are finite: the ``n_finite`` of largest chordal value, or (count unknown)
    those whose chordal value exceeds :data:`CHORDAL_INFINITE`."""
    chord = chordal(alpha, beta)
    if n_finite is not None:
        mask = np.zeros(chord.size, bool)
        mask[np.argsort(-chord, kind="stable")[:n_finite]] = True
        return mask
    return chord > CHORDAL_INFINITE


def nearest_modes(s: np.ndarray, k: int, sigma: complex = 0.0) -> np.ndarray | None:
    """Indices of the ``k`` modes (conjugate pair or real eigenvalue) nearest ``sigma``, or None if fewer.

    A pair's distance is that of its nearer member, and both members are taken together (the
    partner is the nearest unused eigenvalue to the conjugate, within 1e-6 relative).
    """
    s = np.asarray(s, dtype=complex)
    dist = np.minimum(np.abs(s - sigma), np.abs(np.conj(s) - sigma))
    order = np.lexsort((s.imag, np.round(dist, 12)))
    real = _is_real(s)
    used = np.zeros(s.size, bool)
    picked, modes = [], 0
    for j in order:
        if modes == k:
            break
        if used[j]:
            continue
        used[j] = True
        picked.append(j)
        if not real[j]:
            gap = np.where(used | real, np.inf, np.abs(s - np.conj(s[j])))
            p = int(np.argmin(gap)) if gap.size else -1
            if p < 0 or gap[p] > PAIR_TOL * max(abs(s[j]), 1.0):
                return None  # the conjugate was not computed
            used[p] = True
            picked.append(p)
        modes += 1
    return np.array(picked, dtype=int) if modes == k else None


def count_modes(s: np.ndarray) -> int:
    """Number of modes among eigenvalues ``s``: real ones count one each, conjugate pairs one per pair."""
    real = _is_real(s)
    return int(real.sum() + (~real).sum() // 2)


def _velocity_violation(phi_q, dq: np.ndarray) -> np.ndarray:
    """‖Φ_q δq‖ / (‖Φ_q‖₁ ‖δq‖) per eigenvector column (the velocity-level measure of Section 3.3)."""
    scale = float(np.abs(phi_q).sum(axis=0).max()) if isinstance(phi_q, np.ndarray) else spla.norm(phi_q, 1)
    num = np.linalg.norm(phi_q @ dq, axis=0)
    tiny = np.finfo(float).tiny
    return num / (max(scale, tiny) * np.maximum(np.linalg.norm(dq, axis=0), tiny))


def _clearly_physical(measure: np.ndarray, count: int) -> int:
    """``count`` if the ``count`` least violating of a partial set of eigenpairs are clearly physical (below
    :data:`VIOLATION_TOL`, and the next :data:`VIOLATION_GAP` times more violating), else how many are below
    :data:`VIOLATION_TOL` short of that (0 when the gap is missing): a set of spurious pairs alone must not
    pass for the physical ones."""
    v = np.sort(measure)
    below = int(np.sum(v < VIOLATION_TOL))
    if below < count:
        return below
    if v.size > count and v[count] < VIOLATION_GAP * max(v[count - 1], np.finfo(float).tiny):
        return 0
    return count


def _violation_count(measure: np.ndarray) -> int:
    """How many eigenpairs of a partial spectrum are physical (see the module text)."""
    v = np.sort(np.maximum(measure, np.finfo(float).tiny))
    if v.size > 1:
        ratios = v[1:] / v[:-1]
        j = int(np.argmax(ratios))
        if ratios[j] >= VIOLATION_GAP:
            return j + 1
    return int(np.sum(v < VIOLATION_TOL))


def _complex_vectors(alphai: np.ndarray, X: np.ndarray) -> np.ndarray:
    """LAPACK's real eigenvector storage as complex columns of unit 2-norm: a complex pair (α_i > 0 first)
    keeps re and im in consecutive columns j, j + 1."""
    V = X.astype(complex)
    pair = np.flatnonzero(alphai > 0)
    V[:, pair] = X[:, pair] + 1j * X[:, pair + 1]
    V[:, pair + 1] = np.conj(V[:, pair])
    norms = np.linalg.norm(V, axis=0)
    return V / np.where(norms > 0, norms, 1.0)[None, :]


def _ggev(A, E, right: bool, left: bool):
    """LAPACK's ggev (QZ with eigenvectors), called directly (for the four-bar's pencil of 4, 4 µs where
    scipy.linalg.eig takes 80): (α, β, V, W) with unit columns; a failure is a LinAlgError or a ValueError."""
    with one_blas_thread(A.shape[0]):  # the matrix layer's thread policy (measured, see linexport.matrices)
        alphar, alphai, beta, vl, vr, _, info = sla.lapack.dggev(np.asarray(A, float), np.asarray(E, float),
                                                                 compute_vl=int(left), compute_vr=int(right))
    if info < 0:
        raise ValueError(f"LAPACK dggev: argument {-info} was illegal")
    if info > 0:
        raise np.linalg.LinAlgError(f"the generalized eigen-solution did not converge (LAPACK dggev info={info})")
    alpha = alphar + 1j * alphai
    return (alpha, beta.astype(complex), _complex_vectors(alphai, vr) if right else None,
            _complex_vectors(alphai, vl) if left else None)


def qz(A, E, right: bool = False, left: bool = False):
    r"""The generalized eigenvalues (α, β) of the dense pencil (A, E), and eigenvectors if asked: LAPACK's QZ
    (ggev), retried on exactly equivalent pencils where it does not converge.

    ggev can stop without convergence (``info > 0``: the QZ iteration exhausted its sweeps; seen on the
    penalty pencil of a stiff UCS model under one OpenBLAS kernel and not under another).  The same
    eigenproblem has other exact forms, with other rounding paths and the same zero structure (an RCS
    pencil's infinite eigenvalues stay exactly infinite), tried in turn:

    1. the transposed pencil (Aᵀ, Eᵀ): the same eigenvalues; its right eigenvectors are the conjugated
       left ones of (A, E) and vice versa (Aᵀȳ = s Eᵀȳ ⟺ yᴴA = s yᴴE);
    2. the reversed pencil (E, A): the pairs (β, α), the same eigenvectors (E v = (1/s) A v);
    3. the reversed pencil transposed.

    Each retry adds a :class:`~linexport.Note` (kind ``"qz-retry"``) and a
    :class:`~linexport.FallbackWarning`.  The eigenvectors are returned for (A, E) itself, so error bounds
    computed from them (:func:`error_bounds`, from their residual in the original pencil) account for
    whatever rounding the retry had.

    Returns
    -------
    alpha, beta : ndarray
        s = α/β.
    V, W : ndarray or None
        Right and left eigenvectors (columns), None unless asked for.
    notes : tuple of Note

    Raises
    ------
    ConvergenceError
        If every form fails; the message names each failure.
    """
    A, E = np.asarray(A, float), np.asarray(E, float)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(E))):
        raise ConvergenceError("the linearized matrices contain non-finite entries; check the operating point")

    def transposed(A, E):
        alpha, beta, Vt, Wt = _ggev(A.T, E.T, right=left, left=right)
        return alpha, beta, (np.conj(Wt) if right else None), (np.conj(Vt) if left else None)

    def reversed_(solve):
        beta, alpha, V, W = solve(E, A)
        return alpha, beta, V, W

    forms = (("the pencil", lambda: _ggev(A, E, right, left)),
             ("the transposed pencil", lambda: transposed(A, E)),
             ("the reversed pencil (E, A)", lambda: reversed_(lambda X, Y: _ggev(X, Y, right, left))),
             ("the reversed pencil transposed", lambda: reversed_(transposed)))
    failures = []
    for what, solve in forms:
        try:
            alpha, beta, V, W = solve()
        except (np.linalg.LinAlgError, ValueError) as exc:
            failures.append(f"{what}: {exc}")
            continue
        notes = ()
        if failures:
            notes = (note("qz-retry", f"LAPACK's QZ did not converge ({'; '.join(failures)}); {what} was solved "
                          "instead (exactly equivalent; the error bounds check its eigenvectors in the original "
                          "pencil)", FallbackWarning, stacklevel=4),)
        return alpha, beta, V, W, notes
    raise ConvergenceError(f"the QZ eigen-solution failed on every equivalent form ({'; '.join(failures)})")


def _qz(A, E, right: bool, left: bool, k: int | None = None):
    if A.shape[0] > DENSE_EIG_MAX:
        if k is not None:
            raise MethodError(f"{k} modes need more eigenpairs than ARPACK can give for a pencil of size "
                              f"{A.shape[0]}, which is too large for a dense QZ (limit {DENSE_EIG_MAX}); "
                              "request fewer modes")
        raise MethodError(f"a dense QZ of a pencil of size {A.shape[0]} exceeds the limit {DENSE_EIG_MAX}; "
                          "ask for the k lowest modes instead (eigs=k)")
    return qz(A, E, right=right, left=left)


def _factor(A, E, sigma: complex):
    shifted = sp.csc_array(A - sigma * E) if sigma != 0 else sp.csc_array(A)
    try:
        return sparse_lu(shifted), shifted
    except RuntimeError as exc:
        raise ConvergenceError(f"A - sigma E is singular at sigma = {sigma} ({exc}); "
                               "choose another shift (sigma=...)") from None


def _arnoldi(A, E, nev: int, sigma: complex, partial: bool = False, factor=None, adjoint: bool = False):
    """nev eigenpairs of (A, E) nearest sigma by ARPACK on (A − σE)⁻¹E; non-finite ones dropped.

    Returns (s, V, complete, factor).  With ``partial``, an ARPACK that does not converge for all nev (a
    request reaching into a cluster: UCS's 2m penalty eigenvalues at −ω, nearly defective at ξ = 1) gives the
    pairs that did converge (``complete`` False: the caller checks that the physical ones are among them);
    otherwise, and where none converged, a ConvergenceError.

    ``factor`` is the (SuperLU, shifted matrix) pair of A − σE from an earlier call (not factored again);
    with ``adjoint`` the operator is (A − σE)⁻ᴴEᴴ, solved with that same LU (its transposed solve), whose
    eigenvectors are the pencil's left eigenvectors w (wᴴA = s wᴴE) with eigenvalues 1/(s̄ − σ̄); the
    returned s are the pencil's eigenvalues in both cases."""
    lu, shifted = _factor(A, E, sigma) if factor is None else factor
    dtype = complex if np.iscomplexobj(shifted.data) else float
    N = A.shape[0]
    if adjoint:
        EH = sp.csc_array(E.conj().T)
        trans = "H" if dtype is complex else "T"
        op = spla.LinearOperator(A.shape, matvec=lambda x: lu.solve(np.asarray(EH @ x, dtype=dtype), trans=trans),
                                 dtype=dtype)
    else:
        op = spla.LinearOperator(A.shape, matvec=lambda x: lu.solve(np.asarray(E @ x, dtype=dtype)), dtype=dtype)
    v0 = np.ones(N, dtype=dtype) / np.sqrt(N)  # a fixed start: the same eigenpairs on every run
    ncv = min(N, max(2 * nev + 1, 30))
    complete = True
    while True:
        try:
            nu, V = spla.eigs(op, k=nev, which="LM", tol=0, v0=v0, ncv=ncv)
            break
        except (spla.ArpackNoConvergence, spla.ArpackError) as exc:
            if ncv >= min(N, 4 * nev + 60):  # "no shifts could be applied": a wider subspace, once or twice
                converged = getattr(exc, "eigenvalues", None)
                if partial and converged is not None and np.size(converged):
                    nu, V, complete = np.asarray(converged), np.asarray(exc.eigenvectors), False
                    break
                raise ConvergenceError(f"ARPACK did not converge for {nev} eigenpairs near {sigma} ({exc})") from None
            ncv = min(N, 2 * ncv)
    if adjoint:
        nu = np.conj(nu)  # ν̄ = 1/(s − σ)
    keep = np.abs(nu) > 1e3 * np.finfo(float).eps * np.max(np.abs(nu))  # ν = 0: infinite eigenvalues
    s, V = sigma + 1.0 / nu[keep], V[:, keep]
    if np.iscomplexobj(sigma) and np.imag(sigma) != 0:  # a real pencil: complete the conjugates
        pair = ~_is_real(s)
        missing = [j for j in np.flatnonzero(pair)
                   if np.min(np.abs(s - np.conj(s[j]))) > PAIR_TOL * max(abs(s[j]), 1.0)]
        if missing:
            s = np.concatenate([s, np.conj(s[missing])])
            V = np.concatenate([V, np.conj(V[:, missing])], axis=1)
    return s, V, complete, (lu, shifted)


def _left_by_inverse_iteration(As, Es, s):
    """Left eigenvectors of (As, Es) for the eigenvalues s: two steps of inverse iteration on
    (A − s̃E)ᴴ, s̃ = s (1 + 1e-10) (wᴴA = s wᴴE ⟺ (A − sE)ᴴ w = 0); a real pencil's conjugate
    eigenvalue takes the conjugate vector.  One sparse LU per eigenvalue (13 s each for the pendulum's UCS
    pencil at n_p = 5000): only for the eigenvalues :func:`_left_from_factor` could not match."""
    N = As.shape[0]
    out = np.empty((N, s.size), dtype=complex)
    rng = np.random.default_rng(0)
    for j, v in enumerate(s):
        partner = next((i for i in range(j) if abs(s[i] - np.conj(v)) <= PAIR_TOL * max(abs(v), 1.0)), None)
        if partner is not None and v.imag != 0:
            out[:, j] = np.conj(out[:, partner])
            continue
        shift = v * (1 + 1e-10) + 1e-12 * (1 + 1j)
        H = sp.csc_array((As - shift * Es).conj().T)
        try:
            lu = sparse_lu(H)
        except RuntimeError as exc:
            raise ConvergenceError(f"no left eigenvector for s = {v:.6g} ({exc})") from None
        w = rng.standard_normal(N) + 0j
        for _ in range(2):
            w = lu.solve(w)
            w /= np.linalg.norm(w)
        out[:, j] = w
    return out


def _left_from_factor(As, Es, s, nev, sigma, factor):
    """Left eigenvectors of (As, Es) for the eigenvalues s, from the right solution's own factorization.

    ARPACK on (A − σE)⁻ᴴEᴴ with the LU of A − σE made for the right eigenvectors (its transposed solve, no
    second factorization) finds the same eigenvalues again, each with its left eigenvector; each s takes the
    nearest, which must be unambiguous (nearer than half the distance to the next: an ill-conditioned
    eigenvalue of a fine mesh may differ in its fourth digit between the two solutions, and the bounds check
    the vector in the pencil).  Eigenvalues without an unambiguous partner (all of them if ARPACK fails)
    take inverse iteration (:func:`_left_by_inverse_iteration`), exact too but one LU each.
    """
    out = np.empty((As.shape[0], s.size), dtype=complex)
    try:
        sl, W, _, _ = _arnoldi(As, Es, nev, sigma, factor=factor, adjoint=True)
    except ConvergenceError:
        sl = W = None
    missing = []
    for j, v in enumerate(s):
        if sl is None or sl.size == 0:
            missing.append(j)
            continue
        dist = np.abs(sl - v)
        order = np.argsort(dist)
        i = int(order[0])
        if order.size > 1 and dist[i] > 0.5 * dist[order[1]]:
            missing.append(j)
        else:
            out[:, j] = W[:, i]
    if missing:
        out[:, missing] = _left_by_inverse_iteration(As, Es, s[missing])
    return out


#: A left eigenvector from :func:`second_order_left` is kept where its backward error in the equilibrated
#: pencil is within this factor of its right vector's (or of eps).  Its residual is the right one's through
#: M and C (:func:`second_order_left`); measured on the pendulum's 8 lowest modes at n_p = 2000: RCS 6 to 30
#: times the right one's, UCS 2 to 80 times (kept); at n_p = 10,000 UCS 1e6 to 1e9 times, where its penalty
#: damping in C amplifies the right residual (the adjoint solution serves).  An error of w enters the error
#: bounds only beside the right residual (second order): the test guards the structure, not digits.
LEFT_RESIDUAL_FACTOR = 1e3


def _left_vectors(As, Es, spec: Spectrum, r, c, nev, sigma, factor, left_of) -> np.ndarray:
    """Left eigenvectors of the equilibrated pencil (As, Es) for the spectrum's physical eigenvalues: from
    ``left_of`` (original coordinates: w = r ∘ z for z of the equilibrated pencil) where each passes its
    residual test, else from the adjoint solve (:func:`_left_from_factor`)."""
    s = spec.physical
    W = np.empty((As.shape[0], s.size), dtype=complex)
    todo = np.arange(s.size)
    Z = left_of(s, spec.right) if left_of is not None and s.size else None
    if Z is not None:
        Z, V = Z / r[:, None], spec.right / c[:, None]
        AH, EH = sp.csc_array(As.conj().T), sp.csc_array(Es.conj().T)
        left = np.abs(AH @ Z - (EH @ Z) * np.conj(s)[None, :]).max(axis=0) / (
            (spla.norm(As, 1) + np.abs(s) * spla.norm(Es, 1)) * np.abs(Z).max(axis=0))
        right = np.abs(As @ V - (Es @ V) * s[None, :]).max(axis=0) / (
            (spla.norm(As, np.inf) + np.abs(s) * spla.norm(Es, np.inf)) * np.abs(V).max(axis=0))
        ok = left <= LEFT_RESIDUAL_FACTOR * np.maximum(right, np.finfo(float).eps)
        W[:, ok] = Z[:, ok]
        todo = np.flatnonzero(~ok)
    if todo.size:
        W[:, todo] = _left_from_factor(As, Es, s[todo], nev, sigma, factor)
    return W


def _classify(s, chord, V, cls: Classifier, c, partial: bool):
    """(physical indices, finite spurious indices, separation, measure per eigenvalue) of computed eigenvalues.

    ``chord`` is None for a shift-invert solution (infinite eigenvalues were not computed).
    """
    if cls.kind == "velocity-constraint":
        measure = _velocity_violation(cls.phi_q, (c[:, None] * V)[: cls.n])
        count = _violation_count(measure) if partial or cls.n_physical is None else cls.n_physical
        order = np.argsort(measure, kind="stable")
        keep, drop = order[:count], order[count:]
        worst = measure[keep].max() if keep.size else 0.0
        sep = float(measure[drop].min() / worst) if drop.size and worst > 0 else np.inf
        return keep, drop, sep, measure
    if cls.kind == "infinite" and chord is not None:
        count = cls.n_physical if cls.n_physical is not None else int(np.sum(chord > CHORDAL_INFINITE))
        order = np.argsort(-chord, kind="stable")
        keep, drop = order[:count], order[count:]
        sep = float(chord[keep].min() / chord[drop].max()) if drop.size and chord[drop].max() > 0 else np.inf
        return keep, np.zeros(0, int), sep, chord
    return np.arange(s.size), np.zeros(0, int), np.inf, np.zeros(s.size)


#: A QZ pair (α, β) with both |α|/max|A| and |β|/max|E| below this is 0/0: the pencil is singular.  Measured:
#: a coordinate without inertia, stiffness or constraint gives exactly 0; regular pencils 0.0099 (flyball,
#: RCS) to 0.51; an over-stiff penalty (UCS, penalty mass 1e12 M, flagged by its own note) 2.6e-14.
SINGULAR_PENCIL_TOL = 10 * np.finfo(float).eps


def _check_regular(alpha, beta, A, E) -> None:
    """ConvergenceError if the (equilibrated) pencil is singular: det(sE − A) ≡ 0, so that QZ's eigenvalues
    are arbitrary (a coordinate with no inertia, stiffness or constraint: RCS returned wrong finite values
    with small bounds)."""
    na, ne = float(np.max(np.abs(A))) or 1.0, float(np.max(np.abs(E))) or 1.0
    undetermined = np.maximum(np.abs(alpha) / na, np.abs(beta) / ne) <= SINGULAR_PENCIL_TOL
    if np.any(undetermined):
        raise ConvergenceError(f"the pencil is singular: {int(np.sum(undetermined))} of its eigenvalues are 0/0 "
                               "(det(sE − A) vanishes for every s), so none is determined; a coordinate without "
                               "inertia, stiffness or constraint?")


def _spectrum(s, keep, drop, sep, measure, cls, solver, k, sigma, V, W, r, c, right, left):
    """The Spectrum of the physical eigenvalues ``s[keep]`` (k modes nearest sigma if k), sorted."""
    phys = keep
    if not np.all(np.isfinite(s[phys])):
        raise ConvergenceError("infinite or undefined eigenvalues among the physical ones: the mass matrix is "
                               "singular (a coordinate without inertia?) or the model is badly scaled")
    if k is not None:
        idx = nearest_modes(s[phys], k, sigma)
        if idx is None:
            raise MethodError(f"{k} modes requested, the model has {count_modes(s[phys])} (a mode is a conjugate "
                              "pair or one real eigenvalue)")
        phys = phys[idx]
    phys = phys[sort_order(s[phys])]
    spurious = s[drop][sort_order(s[drop])]
    criterion = "shift-invert" if cls.kind == "infinite" and solver == "shift-invert" else cls.criterion
    return Spectrum(s[phys], spurious, cls.n_infinite, criterion, sep, measure[phys], solver, k,
                    None if k is None else sigma,
                    c[:, None] * V[:, phys] if right else None, r[:, None] * W[:, phys] if left else None)


def _checked_request(k, sigma) -> complex:
    """``sigma`` as a complex number, after checking it and the number of modes ``k``."""
    try:
        sigma = complex(sigma)
    except (TypeError, ValueError):
        raise MethodError(f"sigma: expected a number, received {sigma!r}") from None
    if not np.isfinite(sigma):
        raise MethodError(f"sigma: expected a finite number, received {sigma!r}")
    if k is not None and (isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1):
        raise MethodError(f"eigs: expected a positive number of modes, received {k!r}")
    return sigma


def eigenpairs(A, E, classifier: Classifier, k: int | None = None, sigma: complex = 0.0, *,
               right: bool = False, left: bool = False, solver: str = "auto", left_of=None) -> Spectrum:
    """Physical eigenvalues (and eigenvectors if asked) of the pencil (A, E), spurious ones set apart.

    Parameters
    ----------
    A, E : matrices (dense or sparse)
        The pencil E ẋ = A x.
    classifier : Classifier
        How spurious eigenvalues are told apart.
    k : int, optional
        Number of modes nearest ``sigma``; None for the whole spectrum.
    sigma : complex
        Shift (default 0: the modes of smallest |s|).
    right, left : bool
        Return right and/or left eigenvectors of the physical eigenvalues (with both,
        :func:`error_bounds` gives their error bounds).
    solver : {"auto", "qz", "shift-invert"}
        See the module text for the automatic choice.
    left_of : callable, optional
        (s, V) ↦ W: left eigenvectors of (A, E) from right ones where the pencil's structure gives them,
        None where it does not (:func:`second_order_left`).  Used by shift-invert; each w is kept where its backward error
        ‖(A − sE)ᴴw‖ / ((‖A‖ + |s|‖E‖)‖w‖) of the equilibrated pencil is within :data:`LEFT_RESIDUAL_FACTOR`
        times its right vector's, the others come from the adjoint solve with the same LU (:func:`_left_from_factor`).

    Returns
    -------
    Spectrum

    Raises
    ------
    MethodError
        For a bad ``k``, ``sigma`` or ``solver``, or more modes than the pencil has.
    ConvergenceError
        If the eigen-solver fails, or a physical eigenvalue is infinite (a
        singular mass matrix where the method expects a regular one).
    """
    if not isinstance(classifier, Classifier):
        raise MethodError(f"classifier: expected a linexport.Classifier, received {type(classifier).__name__}")
    if solver not in _SOLVERS:
        raise MethodError(f"solver: expected one of {', '.join(_SOLVERS)}, received {solver!r}")
    sigma = _checked_request(k, sigma)
    N = A.shape[0]
    cls = classifier
    extra = 2 * cls.phi_q.shape[0] + 4 if cls.kind == "velocity-constraint" else 2
    # a descriptor pencil has only n_physical finite eigenvalues: asking ARPACK for more makes it hunt in the
    # nilpotent cluster at nu = 0 (the infinite ones), where it does not converge (the four-bar, N = 20)
    finite_cap = cls.n_physical if cls.kind == "infinite" and cls.n_physical is not None else None
    whole = k is None and cls.kind != "none" and cls.n_physical is not None  # all physical, their count known
    if k is None:
        nev = None if not whole else (cls.n_physical if finite_cap is not None else
                                      cls.n_physical + min(extra, cls.n_physical + 8))
    else:
        nev = 2 * k + extra
    if nev is not None and finite_cap is not None:
        nev = min(nev, finite_cap)
    requested = solver
    if solver == "auto":
        if k is None:
            solver = "shift-invert" if (whole and N >= SHIFT_INVERT_MIN and nev * SHIFT_INVERT_RATIO <= N) else "qz"
        else:
            solver = "qz" if nev >= N - 2 else "shift-invert"
    if solver == "shift-invert" and k is None and not whole:
        raise MethodError("solver='shift-invert' computes k modes, or the whole physical spectrum where its size "
                          "is known (RCS, UCS): pass eigs=k")
    As, Es, r, c = equilibrate_pencil(A, E, dense=solver == "qz")
    if solver == "qz":
        alpha, beta, V, W, notes = _qz(As, Es, right=right or cls.kind == "velocity-constraint", left=left, k=k)
        _check_regular(alpha, beta, As, Es)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = alpha / beta
        keep, drop, sep, measure = _classify(s, chordal(alpha, beta), V, cls, c, partial=False)
        spec = _spectrum(s, keep, drop, sep, measure, cls, "qz", k, sigma, V, W, r, c, right, left)
        return dataclasses.replace(spec, notes=notes) if notes else spec
    # shift-invert: grow the number of eigenpairs until k physical modes (or all physical ones) are among them
    while nev < N - 2:
        try:
            s, V, complete, factor = _arnoldi(As, Es, nev, sigma, partial=whole)
            if not complete:  # only the pairs ARPACK converged: enough if every physical one is clearly among them
                keep, _, _, measure = _classify(s, None, V, cls, c, partial=True)
                found = keep.size if cls.kind != "velocity-constraint" else _clearly_physical(measure, cls.n_physical)
                if found < cls.n_physical:
                    raise ConvergenceError(f"ARPACK converged {s.size} of {nev} eigenpairs near {sigma}, "
                                           f"{found} of the {cls.n_physical} physical ones clearly among them")
        except ConvergenceError as exc:
            if requested == "auto" and k is None and N <= DENSE_EIG_MAX:
                why = note("solver-fallback", f"the physical spectrum by shift-invert failed ({exc}); dense QZ "
                           "was used", FallbackWarning, stacklevel=3)
                return _with_note(eigenpairs(A, E, classifier, k, sigma, right=right, left=left, solver="qz"), why)
            raise
        keep, drop, sep, measure = _classify(s, None, V, cls, c, partial=True)
        if whole and keep.size > cls.n_physical and cls.kind == "velocity-constraint":
            ranked = keep[np.argsort(measure[keep], kind="stable")]  # the least violating are physical
            keep, drop = ranked[:cls.n_physical], np.concatenate([drop, ranked[cls.n_physical:]])
        if (keep.size == cls.n_physical) if whole else (nearest_modes(s[keep], k, sigma) is not None):
            spec = _spectrum(s, keep, drop, sep, measure, cls, "shift-invert", k, sigma, V, None, r, c, True,
                             False)
            if not complete:  # not a loss (the converged pairs are as accurate, the bounds check them): said
                spec = _with_note(spec, note("arpack-partial", f"ARPACK converged {s.size} of the {nev} eigenpairs "
                                             "asked for (the rest in a cluster of spurious eigenvalues); every "
                                             "physical one was among them"))
            if not left:
                return spec if right else dataclasses.replace(spec, right=None)
            W = _left_vectors(As, Es, spec, r, c, nev, sigma, factor, left_of)
            return dataclasses.replace(spec, left=r[:, None] * W, right=spec.right if right else None)
        if finite_cap is not None and nev >= finite_cap:
            if whole:
                raise ConvergenceError(f"shift-invert found {keep.size} of the {cls.n_physical} finite eigenvalues "
                                       "of the pencil; use solver='qz'")
            raise MethodError(f"{k} modes requested, the model has {count_modes(s[keep])} (a mode is a conjugate "
                              "pair or one real eigenvalue)")
        nev = 2 * nev if finite_cap is None else min(2 * nev, finite_cap)
    # ARPACK needs nev < N - 2: the whole spectrum is cheaper
    spec = eigenpairs(A, E, classifier, k, sigma, right=right, left=left, solver="qz")
    if requested == "shift-invert":
        return _with_note(spec, note("solver-fallback", f"solver='shift-invert': {'all physical' if k is None else k} "
                                     f"modes need more eigenpairs than ARPACK can give for a pencil of size {N}; dense "
                                     "QZ was used (the result's solver says 'qz')", FallbackWarning, stacklevel=3))
    return spec


def _with_note(spec: Spectrum, why) -> Spectrum:
    return dataclasses.replace(spec, notes=(why, *spec.notes))


#: K, M count as symmetric when |K − Kᵀ| ≤ SYMMETRY_TOL · max|K| entrywise (likewise M).
SYMMETRY_TOL = 1e-13


def _symmetric(X) -> bool:
    """|X − Xᵀ| ≤ :data:`SYMMETRY_TOL` · max|X| entrywise."""
    X = to_dense(X) if X.shape[0] <= DENSE_MAX else to_csc(X)  # dense: a sparse transpose and difference cost 100 µs
    big = abs(X).max() if X.size else 0.0
    return not X.size or abs(X - X.T).max() <= SYMMETRY_TOL * big


def is_symmetric_undamped(M, C, K) -> bool:
    """Whether M ẍ + C ẋ + K x is undamped (C = 0) with symmetric M and K, so that
    :func:`symmetric_eigenpairs` applies."""
    if (np.any(C) if isinstance(C, np.ndarray) else to_csc(C).count_nonzero()):
        return False
    return _symmetric(M) and _symmetric(K)


def second_order_left(M, C, K, constrained: bool = False):
    r"""Left eigenvectors of a first-order pencil of M ẍ + C ẋ + K x (:func:`~linexport.matrices.first_order_pencil`:
    E = diag(I, M[, 0]), A = [[0, I, 0], [−K, −C, −Gᵀ], [−G, 0, 0]]) from its right ones, where M, C and K
    are symmetric (:data:`SYMMETRY_TOL`).

    For a right eigenvector v = [q; p; λ] (p = s q) the vector w = conj([C q + M p; q; λ]) solves
    (A − sE)ᴴ w = 0: its rows read (s̄²M + s̄C + K) q̄ + Gᵀλ̄ = 0 and G q̄ = 0, the conjugate of the right
    eigen-equation (M, C, K real symmetric).  Written with p rather than s q, w's residual is the right
    one's, [r₂ − C r₁; M r₁; r₃] conjugated (r = (A − sE)v by blocks), not amplified by |s|.  No second eigen-solution: the pendulum's RCS at n_p = 10,000
    spent 1.2 s of its 2.9 s on the adjoint ARPACK run this replaces.  Returns a function (s, V) ↦ W of the
    eigenvalues and their right vectors (columns), None where M, C or K is not symmetric (tested when first
    called, so that a solver that does not need it costs nothing); :func:`eigenpairs` checks each w by its
    residual.
    """
    n = M.shape[0]
    symmetric = []

    def left(s, V):
        if not symmetric:
            symmetric.append(_symmetric(M) and _symmetric(C) and _symmetric(K))
        if not symmetric[0]:
            return None
        q, p = V[:n], V[n:2 * n]
        rows = [C @ q + M @ p, q]
        if constrained:
            rows.append(V[2 * n:])
        return np.conj(np.vstack(rows))

    return left


#: ``eigh`` (dense) is taken automatically only where max|μ| / min|μ| is at most this: its error in μ is
#: about eps·max|μ| (normwise), so with a wide spread the low modes lose digits that equilibrated QZ keeps
#: (the pendulum at n_p = 50, spread 1e14: s1 off by 2.6e-8 with eigh, 1e-11 with QZ).
EIGH_SPREAD_MAX = 1e6


def symmetric_eigenpairs(K, M, k: int | None = None, sigma: complex = 0.0, *, right: bool = False,
                         left: bool = False, spread_max: float | None = EIGH_SPREAD_MAX) -> Spectrum | None:
    r"""Eigenvalues of the undamped pencil M ẍ + K x = 0 from K x = μ M x: s = ±i√μ (±√(−μ) for μ < 0).

    The whole spectrum by LAPACK's symmetric-definite ``eigh`` (up to
    :data:`DENSE_EIG_MAX` coordinates), k modes by ARPACK's Lanczos in shift-invert mode (``eigsh``, shift
    μ = −σ² for σ on the imaginary axis).  The first-order vectors of E ẋ = A x (E = diag(I, M),
    A = [[0, I], [−K, 0]]) are v = [x; s x] and w = [s̄ M x; x].  Returns None where it does not apply
    (M not positive definite, a shift off the imaginary axis, ARPACK not converging): the caller then
    uses :func:`eigenpairs`; likewise a dense solution whose spread max|μ|/min|μ| exceeds ``spread_max``
    (None: no limit, when ``eigh`` was asked for).
    """
    n = M.shape[0]
    sigma = _checked_request(k, sigma)
    if sigma.real != 0.0:
        return None
    shift = sigma.imag ** 2  # μ at the shift: s = ±iω ↔ μ = ω²
    dense = k is None or (2 * n <= DENSE_EIG_MAX and n <= 2 * (k + 4))
    if dense and n > DENSE_EIG_MAX:
        return None
    Ks, Ms = (to_dense(K), to_dense(M)) if dense else (to_csc(K), to_csc(M))
    if not all(np.all(np.isfinite(X if dense else X.data)) for X in (Ks, Ms)):
        return None  # the general path says so (LAPACK is called without its own check)
    Ks, Ms = (Ks + Ks.T) / 2, (Ms + Ms.T) / 2
    try:
        if dense:
            with one_blas_thread(n):  # LAPACK's sygv directly (scipy.linalg.eigh adds 20-50 µs of checks)
                mu, X, info = sla.lapack.dsygv(Ks, Ms, itype=1, jobz="V", uplo="L")
            if info != 0:  # no convergence, or M not positive definite: the general path decides
                return None
            solver = "eigh"
            magnitude = np.abs(mu)
            if spread_max is not None and magnitude.max() > spread_max * max(magnitude.min(), np.finfo(float).tiny):
                return None
        else:
            nk = min(n - 1, k + 4)
            mu, X = spla.eigsh(sp.csc_array(Ks), k=nk, M=sp.csc_array(Ms), sigma=shift, which="LM",
                               v0=np.ones(n) / np.sqrt(n), tol=0)
            solver = "eigsh"
    except (np.linalg.LinAlgError, spla.ArpackNoConvergence, RuntimeError, ValueError):
        return None
    root = np.sqrt(np.abs(mu))
    s = np.concatenate([np.where(mu >= 0, 1j * root, root), np.where(mu >= 0, -1j * root, -root)])
    Xs = np.concatenate([X, X], axis=1)
    if k is not None:
        idx = nearest_modes(s, k, sigma)
        if idx is None:
            return None
    else:
        idx = np.arange(s.size)
    idx = idx[sort_order(s[idx])]
    s, Xs = s[idx], Xs[:, idx]
    V = np.vstack([Xs, Xs * s[None, :]]) if right else None
    W = np.vstack([(Ms @ Xs) * np.conj(s)[None, :], Xs.astype(complex)]) if left else None
    return Spectrum(s, np.zeros(0, complex), 0, "none", np.inf, np.zeros(s.size), solver, k,
                    None if k is None else sigma, V, W)
