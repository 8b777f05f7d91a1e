"""The matrix layer: one type for every matrix linexport hands around, one dense/sparse policy inside.

One policy decides the type of every matrix linexport hands around — derivative terms, second-order
matrices, pencils: a model of at most :data:`DENSE_MAX` coordinates (:func:`use_dense`) gets dense
``numpy.ndarray`` throughout (a scipy.sparse operation costs 15–100 µs, a dense one of that size 1–5 µs;
the four-bar's bounded linearization built 25 ``csc_array`` per call), a larger one
``scipy.sparse.csc_array`` with CasADi's sparsity pattern.  Every function here accepts either
(:func:`to_dense`, :func:`to_csc` convert at no cost where the type is right), so callers do not test
types.  A linear solve or a rank decision on a matrix of at most :data:`DENSE_MAX` rows calls LAPACK,
larger ones SuperLU; dense work of more than :data:`THREAD_MIN` rows runs with one BLAS thread
(:func:`one_blas_thread`, measured).  Eigen-solutions make the same choices in :mod:`linexport.eigen`.
"""

from __future__ import annotations

import contextlib
import warnings

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import min_weight_full_bipartite_matching
from threadpoolctl import ThreadpoolController

from .errors import ConvergenceError, FallbackWarning

__all__ = ["DENSE_MAX", "FILL_RETRY", "MatchedLU", "matched_rows", "sparse_lu", "sparse_full_row_rank", "rank_certificate_pays", "THREAD_MIN", "use_dense", "to_matrix", "symmetric_condition", "to_csc", "to_dense", "scale_rows", "congruence", "gram", "partition_basis",
           "first_order_pencil", "block", "pivoted_qr", "qr_square", "sigma_bounds", "equilibrate", "one_blas_thread", "solve", "solve_or_lstsq",
           "Factorization", "factorize", "sparse_pivots", "SparsePivotError"]

#: Largest matrix dimension solved with dense LAPACK rather than SuperLU.
DENSE_MAX = 800

# Handles to the loaded BLAS libraries.  Dense work runs with one BLAS thread: measured with
# ``linexport bench`` on this 2-core machine, a second thread never made dense QZ faster (ratios 0.96-1.04
# for pencils of 14 to 1200) and, with the other core busy, made a pencil of 86 three times slower; the
# MCS products R^T K R of the n_p = 50 pendulum took 29 ms with two threads and 14 ms with one.
_BLAS = ThreadpoolController()


#: Dense work on at most this many rows runs without :func:`one_blas_thread`'s context, whose entry and exit
#: (threadpoolctl) cost 16 µs: measured on this machine, a generalized eigen-solution with vectors of 8 to 32
#: rows took as long with two threads as with one (the differences were the context's own cost).
THREAD_MIN = 48


def one_blas_thread(size: int | None = None):
    """A context in which BLAS and LAPACK use one thread (threadpoolctl); none for work of ``size`` at most
    :data:`THREAD_MIN` rows."""
    if size is not None and size <= THREAD_MIN:
        return contextlib.nullcontext()
    return _BLAS.limit(limits=1, user_api="blas")


def use_dense(size: int) -> bool:
    """Whether a linear algebra problem of dimension ``size`` is computed densely (the one policy)."""
    return size <= DENSE_MAX


def to_csc(A) -> sp.csc_array:
    """``A`` as a ``scipy.sparse.csc_array`` (structural zeros of a dense A dropped)."""
    if isinstance(A, sp.csc_array):
        return A
    if sp.issparse(A):
        return sp.csc_array(A)
    A = np.atleast_2d(np.asarray(A, dtype=float))
    cols, rows = np.nonzero(A.T)  # column-major order, as CSC stores it (2.5x faster than csc_array(A))
    indptr = np.searchsorted(cols, np.arange(A.shape[1] + 1)).astype(np.int32)
    return sp.csc_array((A.T[cols, rows], rows.astype(np.int32), indptr), shape=A.shape)


def pivoted_qr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(|diag R|, the column permutation) of QR with column pivoting of a dense A: LAPACK's geqp3 called
    directly (3 µs for the four-bar's Φ_q; scipy.linalg.qr adds 50 µs of checks and copies)."""
    A = np.asarray(A, dtype=float)
    if not np.all(np.isfinite(A)):  # LAPACK would decide a rank from NaN, silently
        raise ConvergenceError("a rank decision met non-finite entries (the constraint Jacobian at this point "
                               "holds NaN or inf): check the operating point and the parameter values")
    qr, jpvt, _, _, info = sla.lapack.dgeqp3(A)
    if info < 0:  # an argument error: not a property of the matrix
        raise ValueError(f"LAPACK dgeqp3: argument {-info} was illegal")
    k = min(qr.shape)
    return np.abs(np.diag(qr[:k, :k])), jpvt - 1


def qr_square(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Q, |diag R|) of the unpivoted QR of a dense A (p × c, c ≥ p): Q the complete p × p orthogonal factor
    of its first p columns, |R_kk| each column's residual against the span of those before it; LAPACK's
    geqrf and orgqr called directly."""
    A = np.asarray(A, dtype=float)
    p = A.shape[0]
    qr, tau, _, info = sla.lapack.dgeqrf(A[:, :p])
    if info < 0:
        raise ValueError(f"LAPACK dgeqrf: argument {-info} was illegal")
    q, _, info = sla.lapack.dorgqr(qr, tau)
    if info < 0:
        raise ValueError(f"LAPACK dorgqr: argument {-info} was illegal")
    return q, np.abs(np.diag(qr))


def sigma_bounds(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds [lo, hi] on the extreme singular values σ_min, σ_max of each matrix of a stack G (B × m × n,
    m ≤ n), from the eigenvalues of the Gram matrices G Gᵀ (a third of an SVD's time).  Their rounding:
    forming G Gᵀ errs by at most n eps ‖G‖_F² in norm (each entry by n eps of |G||G|ᵀ's), and the symmetric
    eigen-solution, backward stable, by a modest multiple of m eps ‖G Gᵀ‖ ≤ m eps ‖G‖_F²; each eigenvalue
    is within 2 (n + m) eps ‖G‖_F² of the exact one."""
    lam = np.linalg.eigvalsh(G @ G.transpose(0, 2, 1))
    err = 2 * (G.shape[1] + G.shape[2]) * np.finfo(float).eps * np.sum(G * G, axis=(1, 2))
    return np.sqrt(np.maximum(lam[:, 0] - err, 0.0)), np.sqrt(np.maximum(lam[:, -1], 0.0) + err)


def to_matrix(A, dense: bool):
    """``A`` in the policy's type: a dense array where ``dense`` (:func:`use_dense` of the model), else CSC."""
    return to_dense(A) if dense else to_csc(A)


def to_dense(A) -> np.ndarray:
    """``A`` as a dense ``numpy.ndarray`` (CSC scattered directly: scipy's toarray goes through CSR)."""
    if isinstance(A, sp.csc_array):
        if not A.has_canonical_format:
            A = sp.csc_array(A)
            A.sum_duplicates()
        D = np.zeros(A.shape)
        D[A.indices, np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))] = A.data
        return D
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def symmetric_condition(A, what: str = "the matrix") -> float:
    """κ₂(A) of a symmetric A (definite or not): singular values up to :data:`DENSE_MAX` rows, else the
    largest and the smallest eigenvalue magnitudes (ARPACK; shift-invert at 0 for the smallest).  ``inf``
    for a singular A; :class:`~linexport.ConvergenceError` naming ``what`` if ARPACK fails."""
    n = A.shape[0]
    try:
        if use_dense(n):
            sv = np.linalg.svd(to_dense(A), compute_uv=False)
            largest, smallest = sv[0], sv[-1]
        else:
            B, v0 = to_csc(A), np.ones(n)
            largest = abs(spla.eigsh(B, k=1, which="LM", v0=v0, return_eigenvectors=False)[0])
            smallest = abs(spla.eigsh(B, k=1, sigma=0.0, which="LM", v0=v0, return_eigenvectors=False)[0])
    except (np.linalg.LinAlgError, RuntimeError) as exc:  # ARPACK's errors and a singular shift-invert
        raise ConvergenceError(f"the condition of {what} could not be computed ({exc})") from None
    return float(largest / smallest) if smallest > 0 else np.inf


def scale_rows(k: np.ndarray, A) -> sp.csc_array:
    """diag(k) @ A (CSC rows scaled in place of a product)."""
    A = to_csc(A)
    return sp.csc_array((A.data * np.asarray(k, dtype=float)[A.indices], A.indices, A.indptr), shape=A.shape)


def congruence(R, A, S=None):
    """Rᵀ A S (S = R by default; dense products below :data:`DENSE_MAX` rows, where they are faster), of A's
    type (the policy's: dense for a small model)."""
    if use_dense(A.shape[0]):
        Rd = to_dense(R)
        with one_blas_thread(A.shape[0]):
            out = Rd.T @ to_dense(A) @ (Rd if S is None else to_dense(S))
        return out if isinstance(A, np.ndarray) else to_csc(out)
    R = to_csc(R)
    return sp.csc_array(R.T @ to_csc(A) @ (R if S is None else to_csc(S)))


def gram(G, w):
    """Gᵀ diag(w) G (dense products below :data:`DENSE_MAX` columns), of G's type (the policy's)."""
    if use_dense(G.shape[1]):
        Gd = to_dense(G)
        with one_blas_thread(G.shape[1]):
            out = Gd.T @ (np.asarray(w, dtype=float)[:, None] * Gd)
        return out if isinstance(G, np.ndarray) else to_csc(out)
    return sp.csc_array(to_csc(G).T @ scale_rows(w, G))


def partition_basis(n: int, independent, dependent, Rd) -> sp.csc_array:
    """The n × k matrix with the identity on the rows ``independent`` and ``Rd`` (len(dependent) × k) on
    the rows ``dependent``: R of coordinate partitioning, assembled directly in CSC."""
    ind, dep = np.asarray(independent, dtype=int), np.asarray(dependent, dtype=int)
    Rd = to_dense(Rd).reshape(dep.size, ind.size)
    k = ind.size
    jj, ii = np.nonzero(Rd.T)  # the structural zeros of Rd (most of it, for a large mechanism) are left out
    rows = np.concatenate([ind, dep[ii]])
    cols = np.concatenate([np.arange(k), jj])
    vals = np.concatenate([np.ones(k), Rd.T[jj, ii]])
    return sp.csc_array(sp.coo_array((vals, (rows, cols)), shape=(n, k)))


def first_order_pencil(M, C, K, F, G=None) -> tuple:
    r"""(E, A, B) of M ẍ + C ẋ + K x = F u in the states [x; ẋ] — or, with constraint rows G, of the
    descriptor of Eq. 9 in [x; ẋ; λ]: E = diag(I, M, 0), A = [[0, I, 0], [−K, −C, −Gᵀ], [−G, 0, 0]];
    dense arrays up to :data:`DENSE_MAX` rows (the policy's), ``csc_array`` beyond."""
    k, nu = M.shape[0], F.shape[1]
    r = 0 if G is None else G.shape[0]
    size = 2 * k + r
    if use_dense(size):
        E, A, B = np.zeros((size, size)), np.zeros((size, size)), np.zeros((size, nu))
        E[:k, :k] = A[:k, k:2 * k] = np.eye(k)
        E[k:2 * k, k:2 * k] = to_dense(M)
        A[k:2 * k, :k], A[k:2 * k, k:2 * k] = -to_dense(K), -to_dense(C)
        B[k:2 * k] = to_dense(F)
        if r:
            Gd = to_dense(G)
            A[k:2 * k, 2 * k:], A[2 * k:, :k] = -Gd.T, -Gd
        return E, A, B
    I = sp.identity(k, format="csc")
    if r:
        Zr = sp.csc_array((r, r))
        E = block([[I, None, None], [None, M, None], [None, None, Zr]])
        A = block([[sp.csc_array((k, k)), I, None], [-K, -C, -G.T], [-G, None, Zr]])
        B = block([[sp.csc_array((k, nu))], [F], [sp.csc_array((r, nu))]])
        return E, A, B
    E = block([[I, None], [None, M]])
    A = block([[sp.csc_array((k, k)), I], [-K, -C]])
    B = block([[sp.csc_array((k, nu))], [F]])
    return E, A, B


def block(rows: list[list]):
    """Assemble a block matrix; ``None`` blocks are zero (shapes taken from their row and column).  Dense
    blocks (the policy's small-model type) give a dense array up to :data:`DENSE_MAX` rows, else CSC."""
    heights = [next(b.shape[0] for b in row if b is not None) for row in rows]
    widths = [next(row[j].shape[1] for row in rows if row[j] is not None) for j in range(len(rows[0]))]
    if use_dense(sum(heights)):  # np.block: ten times faster than sparse assembly here
        out = np.block([[to_dense(b) if b is not None else np.zeros((h, w)) for b, w in zip(row, widths)]
                        for row, h in zip(rows, heights)])
        dense = all(b is None or isinstance(b, np.ndarray) for row in rows for b in row)
        return out if dense else to_csc(out)
    return sp.block_array(rows, format="csc")


def equilibrate(J, iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Row and column scale factors (powers of two) by Ruiz's iteration.

    Each sweep divides every row and column by the square root of its
    largest entry; a few sweeps bring all of them near 1.  Unlike a single
    row-then-column pass this keeps the structure of symmetric saddle-point
    (KKT) matrices: for the flexible pendulum's Newton matrix it lowers the
    condition number from 5e13 to 3e7, where one pass raised it to 3e20.
    Rows and columns whose largest entry is below eps times the matrix's
    largest are rounding noise and are left alone.  Powers of two make the
    scaling exact: ``diag(r) J diag(c)`` has the same eigenvalues and
    solutions (rescaled) without a rounding error.  A dense stack (B × N × M,
    a batch's Newton matrices) gives each matrix's scalings, B × N and B × M,
    by the same sweeps.
    """
    def halving(largest, noise):  # 2^(−round(½ log₂ largest)), 1 for the noise and for empty lines
        return np.where(noise, 1.0, np.exp2(-np.round(0.5 * np.log2(np.where(largest > 0, largest, 1.0)))))

    if sp.issparse(J) and not use_dense(J.shape[0]):
        A = sp.csc_array(J)
        nr, nc = A.shape
        r, c = np.ones(nr), np.ones(nc)
        if A.nnz == 0:
            return r, c
        # on the non-zeros' moduli directly (no sparse matrix per sweep: 30 ms instead of 52 for the
        # pendulum's Newton matrix at n_p = 10,000); the products by powers of two are exact, so the maxima,
        # and the scalings, are those of the rescaled matrices
        data, rows = np.abs(A.data), A.indices
        cols = np.repeat(np.arange(nc), np.diff(A.indptr))
        # the non-zeros in row order: CSR's conversion of their own positions (a C loop; argsort is slower)
        by_row = sp.csc_array((np.arange(A.nnz, dtype=float), rows, A.indptr), shape=A.shape).tocsr().data.astype(np.intp)
        col_count, row_count = np.diff(A.indptr), np.bincount(rows, minlength=nr)
        col_start = A.indptr[:-1][col_count > 0]
        row_start = np.concatenate([[0], np.cumsum(row_count)[:-1]])[row_count > 0]

        def maxima(d):  # (row maxima, column maxima), 0 for empty lines
            mr, mc = np.zeros(nr), np.zeros(nc)
            mr[row_count > 0] = np.maximum.reduceat(d[by_row], row_start)
            mc[col_count > 0] = np.maximum.reduceat(d, col_start)
            return mr, mc

        largest_r, largest_c = maxima(data)
        floor = np.finfo(float).eps * float(largest_c.max())
        # rows and columns that are rounding noise of the original matrix stay unscaled in every sweep
        # (rescaled, noise of 1e-11 beside 1e8 would become O(1) and hide a singular direction)
        noise_r, noise_c = largest_r <= floor, largest_c <= floor
        for _ in range(iterations):
            dr, dc = halving(largest_r, noise_r), halving(largest_c, noise_c)
            if np.all(dr == 1.0) and np.all(dc == 1.0):
                break
            r, c = r * dr, c * dc
            largest_r, largest_c = maxima(data * r[rows] * c[cols])
        return r, c
    A = np.abs(np.asarray(to_dense(J), dtype=float))
    r, c = np.ones(A.shape[:-1]), np.ones(A.shape[:-2] + A.shape[-1:])
    if A.shape[-1] == 0 or A.shape[-2] == 0:
        return r, c
    floor = np.finfo(float).eps * A.max(axis=(-2, -1))[..., None]  # per matrix: a zero matrix is all noise
    noise_r, noise_c = A.max(axis=-1) <= floor, A.max(axis=-2) <= floor
    for _ in range(iterations):
        dr, dc = halving(A.max(axis=-1), noise_r), halving(A.max(axis=-2), noise_c)
        if np.all(dr == 1.0) and np.all(dc == 1.0):
            break
        A = dr[..., :, None] * A * dc[..., None, :]
        r, c = r * dr, c * dc
    return r, c


#: A COLAMD LU with more than this many times A's non-zeros in L + U is made again from a matched row order
#: (:func:`sparse_lu`).
FILL_RETRY = 20.0

#: :class:`MatchedLU` takes a diagonal pivot unless it is below this fraction of its column's largest
#: candidate (SuperLU's ``diag_pivot_thresh``; the matching has put large entries on the diagonal).
DIAG_PIVOT_THRESH = 0.1

#: A row or column with more than DENSE_LINE_FACTOR √n non-zeros (and at least :data:`DENSE_LINE_MIN`) is
#: dense — AMD's criterion (Amestoy, Davis & Duff 2004) — and makes A an arrow matrix, factored from a
#: matched row order first.  Measured: the pendulum's frame lines at n_p = 10,000 hold 30,000 entries
#: (10 √n = 3500), the truss boom's busiest at 50 × 10 × 20 cells a few hundred (10 √n = 3350), where COLAMD
#: fills 0.8 M entries in 0.04 s and the matched LU, tried there with a lower threshold, 8.5 M in 3 s.
DENSE_LINE_FACTOR = 10.0
DENSE_LINE_MIN = 64

#: :func:`sparse_lu` keeps a :class:`MatchedLU` whose backward error on a random probe (both ways) is at most
#: this many ulps of ‖A‖∞‖x‖∞ + ‖b‖∞.
PROBE_ULPS_LU = 1e3


class MatchedLU:
    r"""LU of a permuted A, QΠAQᵀ = LU: Π the rows of a maximum-product matching, which puts large entries on
    the diagonal (:func:`matched_rows`), Q a minimum-degree order of the symmetrized pattern with its dense
    lines last (:func:`symmetric_order`), then SuperLU in symmetric mode — the diagonal pivot unless below
    :data:`DIAG_PIVOT_THRESH` of its column.

    This is SuperLU_DIST's static-pivoting recipe, for the matrices where COLAMD's partial pivoting fills:
    saddle points and first-order pencils have zero diagonals, floating frames dense rows, and row exchanges
    towards those rows fill the factors.  Measured on the flexible pendulum at n_p = 10,000: the RCS pencil
    (120,034 rows, 440,076 non-zeros, no non-zero diagonal entry) filled 194.6 M entries in 5.7–9.2 s under
    COLAMD with any pivot threshold, 0.58 M matched (backward error 6e-17); SuperLU's own minimum degree on
    the whole pattern took 0.53 s of that, the order with the two dense lines set aside 0.07 s.  The
    interface is SuperLU's (``solve(b, trans)``, ``L``, ``U``, ``shape``); ``order`` = (Π, Q) serves a
    later matrix of the same pattern (:func:`sparse_lu`'s ``like``).
    """

    def __init__(self, A, rows: np.ndarray, order: np.ndarray | None = None):
        B = sp.csc_array(A[rows])
        if order is None:
            order = symmetric_order(B)
        self._rows, self._order, self.order = rows, order, (rows, order)
        self._lu = spla.splu(sp.csc_array(B[order][:, order]), permc_spec="NATURAL",
                             diag_pivot_thresh=DIAG_PIVOT_THRESH, options=dict(SymmetricMode=True))
        self.L, self.U, self.shape = self._lu.L, self._lu.U, A.shape

    def solve(self, b, trans: str = "N"):
        """A⁻¹b (``trans`` "T": A⁻ᵀb, "H": A⁻ᴴb): C = QΠAQᵀ factored, A⁻¹b = Qᵀ C⁻¹ QΠb, A⁻ᵀb = ΠᵀQᵀ C⁻ᵀ Qb."""
        b = np.asarray(b)
        Q, rows = self._order, self._rows
        if trans == "N":
            y = self._lu.solve(b[rows][Q])
            x = np.empty_like(y)
            x[Q] = y
            return x
        z = self._lu.solve(b[Q], trans=trans)
        y = np.empty_like(z)
        y[Q] = z
        x = np.empty_like(y)
        x[rows] = y
        return x


def matched_rows(A: sp.csc_array) -> np.ndarray | None:
    """The row order Π (ΠA = A[rows]) maximizing the product of the diagonal's moduli relative to their rows'
    largest entries (weights log max_j |a_ij| − log |a_ij| + 1, minimized: MC64's product matching, Duff &
    Koster 2001, by :func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching`), or None where A has no
    structurally non-zero diagonal under any row order (it is structurally singular)."""
    W = sp.csr_array(A, copy=True)
    W.eliminate_zeros()
    counts = np.diff(W.indptr)
    if not np.all(counts):  # an empty row
        return None
    mag = np.abs(W.data)
    W.data = np.log(np.repeat(np.maximum.reduceat(mag, W.indptr[:-1]), counts)) - np.log(mag) + 1.0
    try:
        row, col = min_weight_full_bipartite_matching(W)
    except ValueError:  # no full matching
        return None
    rows = np.empty(A.shape[0], dtype=np.intp)
    rows[col] = row
    return rows


def _dense(counts: np.ndarray) -> np.ndarray:
    """Which lines, by their non-zero counts, are dense (:data:`DENSE_LINE_FACTOR`, :data:`DENSE_LINE_MIN`)."""
    return counts > max(DENSE_LINE_MIN, DENSE_LINE_FACTOR * np.sqrt(counts.size))


def symmetric_order(B: sp.csc_array) -> np.ndarray:
    """A fill-reducing symmetric order of B: multiple minimum degree on the pattern of Bᵀ + B without its dense
    lines, which follow last (minimum degree spends most of its time updating their degrees, and eliminates
    them last anyway).  SuperLU computes the order (``MMD_AT_PLUS_A``; scipy has no ordering alone), from
    the LU of a diagonally dominant matrix of that pattern."""
    P = sp.csr_array(abs(B) + abs(B.T))
    dense = _dense(np.diff(P.indptr))
    inner = np.flatnonzero(~dense)
    S = sp.csr_array(P[inner][:, inner])
    S.data[:] = 1.0
    S = sp.csc_array(S + sp.diags_array(np.diff(S.indptr) + 1.0))  # strictly diagonally dominant
    perm = spla.splu(S, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True)).perm_c
    return np.concatenate([inner[np.argsort(perm)], np.flatnonzero(dense)])


def _dense_lines(A: sp.csc_array) -> bool:
    """Whether A has a dense row or column: the arrow of a floating frame."""
    return bool(np.any(_dense(np.diff(A.indptr))) or np.any(_dense(np.bincount(A.indices, minlength=A.shape[0]))))


def _backward_stable(A, lu) -> bool:
    """Whether lu solves A x = b and Aᵀ x = b backward stably on a random probe (fixed seed)."""
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    scale = float(abs(A).sum(axis=1).max())
    for trans, op in (("N", A), ("T", A.T)):
        x = lu.solve(b, trans=trans)
        if not np.all(np.isfinite(x)):
            return False
        err = np.max(np.abs(op @ x - b)) / (scale * np.max(np.abs(x)) + np.max(np.abs(b)))
        if err > PROBE_ULPS_LU * np.finfo(float).eps:
            return False
    return True


def _matched_lu(A, order=None) -> MatchedLU | None:
    """A :class:`MatchedLU` of A where A has a full matching, its LU exists and is backward stable on a probe
    (with ``order``, an earlier one's (rows, column order), that matching and order)."""
    rows = matched_rows(A) if order is None else order[0]
    if rows is None:
        return None
    try:
        lu = MatchedLU(A, rows, None if order is None else order[1])
    except RuntimeError:  # an exactly zero pivot under the static order: COLAMD with partial pivoting decides
        return None
    return lu if _backward_stable(A, lu) else None


def sparse_lu(A, *, like=None) -> spla.SuperLU | MatchedLU:
    """A sparse LU of a square A: SuperLU's, with COLAMD and partial pivoting, or a :class:`MatchedLU`.

    An arrow matrix (a dense row or column, :func:`_dense_lines`: the floating frames of flexible bodies) is
    factored matched first, any other by COLAMD first; a COLAMD LU that fills more than :data:`FILL_RETRY`
    times A's non-zeros is replaced by a matched one where that fills less.  A matched LU is kept only where
    its backward error on a random probe is within :data:`PROBE_ULPS_LU` ulps (threshold pivoting can grow;
    the callers' rcond and residual tests watch the rest); otherwise COLAMD's stands.  ``like``, an
    earlier LU of a matrix with A's pattern (a Newton iteration's), lends a MatchedLU's row matching and column
    order, tried first (the ordering is most of the time: on the pendulum's Newton matrix at n_p = 10,000,
    0.53 s with it, 0.03 s without).  Both are exact
    factorizations up to rounding, so the choice changes no result beyond rounding.  Measured on the
    flexible pendulum: at n_p = 5000 COLAMD takes 0.01–0.03 s and 0.3 M entries on the RCS pencil, the
    matched LU 0.15 s and 0.29 M; at n_p = 10,000 COLAMD 194.6 M entries, the matched LU 0.58 M.  Raises
    RuntimeError (SuperLU's) where A is exactly singular.
    """
    A = sp.csc_array(A)
    order = getattr(like, "order", None)
    if order is not None and like.shape == A.shape:
        lu = _matched_lu(A, order)
        if lu is not None:
            return lu
    if _dense_lines(A):
        lu = _matched_lu(A)
        if lu is not None:
            return lu
    lu = spla.splu(A)
    fill = lu.L.nnz + lu.U.nnz
    if fill <= FILL_RETRY * max(A.nnz, 1):
        return lu
    del lu  # not two large factors in memory at once (194 M entries, 3 GB, for the pendulum at n_p = 10,000)
    matched = _matched_lu(A)
    if matched is not None and matched.L.nnz + matched.U.nnz < fill:
        return matched
    return spla.splu(A)


def solve(A, B) -> np.ndarray:
    """X = A⁻¹ B for a regular square A (dense LAPACK up to :data:`DENSE_MAX` rows, SuperLU above).

    Raises :class:`~linexport.ConvergenceError` if A is singular.
    """
    B = to_dense(B)
    try:
        if use_dense(A.shape[0]):
            with one_blas_thread(A.shape[0]):
                return sla.solve(to_dense(A), B, check_finite=False)
        X = sparse_lu(A).solve(np.asarray(B, dtype=float))
    except (np.linalg.LinAlgError, RuntimeError, ValueError) as exc:
        raise ConvergenceError(f"a singular system of size {A.shape[0]} ({exc})") from None
    if not np.all(np.isfinite(X)):
        raise ConvergenceError(f"a singular system of size {A.shape[0]}")
    return X


#: A sparse LU whose condition estimate is beyond 1/eps is still used where its backward error on a probe
#: is below this many ulps (:class:`Factorization`).
PROBE_ULPS = 1e3

#: LSMR stopping codes that mean a solution (1: Ax = b to atol/btol; 2: least squares to atol).
_LSMR_SOLVED = (1, 2)


class Factorization:
    """A reusable solver for J x = b: LU where J is regular, the minimum-norm least-squares x where not.

    Made by :func:`factorize`; ``column_scale`` is the equilibration's column scaling c (x = c ∘ y
    for the balanced unknowns y), which also gives the unknowns' natural units.
    """

    def __init__(self, J, rcond_min: float, like: "Factorization | None" = None):
        self.shape = J.shape
        self.row_scale, self.column_scale = equilibrate(J)
        r, c = self.row_scale, self.column_scale
        self._lu = self._svd = self._lsmr = None
        #: LU kept though its condition estimate is beyond 1/eps (backward stable on a probe): sparse only
        self.ill_conditioned = False
        if not use_dense(J.shape[0]):
            Js = sp.csc_array(sp.diags_array(r) @ to_csc(J) @ sp.diags_array(c))
            try:
                earlier = like._lu[1] if like is not None and like._lu and like._lu[0] == "sparse" else None
                lu = sparse_lu(Js, like=earlier)
                # LAPACK's rcond test, for SuperLU: Hager-Higham's 1-norm estimate of the inverse (its random
                # start vectors drawn from a fixed seed, so that the decision is the same on every run)
                inverse = spla.LinearOperator(Js.shape, matvec=lu.solve, rmatvec=lambda x: lu.solve(x, trans="T"),
                                              dtype=float)
                state = np.random.get_state()
                try:
                    np.random.seed(0)
                    rcond = 1.0 / (spla.norm(Js, 1) * spla.onenormest(inverse))
                finally:
                    np.random.set_state(state)
                if np.isfinite(rcond) and rcond > np.finfo(float).eps:
                    self._lu = ("sparse", lu)
                elif np.isfinite(rcond) and rcond > 0:
                    # stiff to about 1/eps (a fine beam mesh: axial beside bending stiffness, the pendulum's
                    # equilibrium at n_p = 5000 has rcond 1.6e-16): LU is kept where it is backward stable on
                    # a probe, so its steps are exact for a matrix within rounding of J (Newton's test judges
                    # them by their residual); the caller can read ``ill_conditioned``
                    b = Js @ np.ones(Js.shape[0])
                    x = lu.solve(b)
                    backward = np.max(np.abs(Js @ x - b)) / (spla.norm(Js, np.inf) * np.max(np.abs(x)) + np.max(np.abs(b)))
                    if np.isfinite(backward) and backward <= PROBE_ULPS * np.finfo(float).eps:
                        self._lu = ("sparse", lu)
                        self.ill_conditioned = True
            except RuntimeError:
                pass
            if self._lu is None:
                self._lsmr = Js
            return
        Jd = r[:, None] * to_dense(J) * c[None, :]
        with one_blas_thread(Jd.shape[0]):
            lu, piv, info = sla.lapack.dgetrf(Jd)
            if info == 0:
                rcond, _ = sla.lapack.dgecon(lu, np.linalg.norm(Jd, 1), norm="1")
                if rcond > np.finfo(float).eps:  # ill-conditioned (stiff) but regular: LU is backward stable
                    self._lu = ("dense", (lu, piv))
                    return
            U, sv, Vt = sla.svd(Jd, full_matrices=False, check_finite=False)
        keep = sv > rcond_min * (sv[0] if sv.size else 0.0)
        self._svd = (U[:, keep], sv[keep], Vt[keep])

    @property
    def singular(self) -> bool:
        """Whether J was numerically singular (the solutions are minimum-norm least-squares ones)."""
        return self._lu is None

    def __call__(self, rhs: np.ndarray) -> np.ndarray:
        r, c = self.row_scale, self.column_scale
        b = r * np.asarray(rhs, dtype=float)
        if self._lu is not None:
            kind, lu = self._lu
            if kind == "sparse":
                return c * lu.solve(b)
            with one_blas_thread(self.shape[0]):
                return c * sla.lu_solve(lu, b, check_finite=False)
        if self._svd is not None:
            U, sv, Vt = self._svd
            return c * (Vt.T @ ((U.T @ b) / sv))
        y, istop, itn, normr = spla.lsmr(self._lsmr, b, atol=1e-14, btol=1e-14, maxiter=10 * self.shape[0])[:4]
        if istop not in _LSMR_SOLVED:
            raise ConvergenceError(f"a singular sparse system of size {self.shape[0]} could not be solved: LSMR "
                                   f"stopped with code {istop} after {itn} iterations, residual {normr:.3e}")
        warnings.warn(f"a sparse system of size {self.shape[0]} is singular; its minimum-norm least-squares "
                      f"solution was taken by LSMR ({itn} iterations, residual {normr:.3e})",
                      FallbackWarning, stacklevel=3)
        return c * y


def factorize(J, rcond_min: float = 1e-12, like: Factorization | None = None) -> Factorization:
    """A :class:`Factorization` of J (equilibrated first, so that badly scaled but regular systems —
    stiffness 1e8 beside unit constraint rows — are not mistaken for singular ones).

    Up to :data:`DENSE_MAX` rows: LU with LAPACK's reciprocal condition estimate of the scaled matrix;
    below machine precision the SVD-based minimum-norm solution (``rcond_min`` relative cut-off) — the
    intended step at a singular configuration.  Larger J: sparse LU (SuperLU); a singular factor falls
    back to LSMR with a :class:`~linexport.FallbackWarning`, and LSMR's exit status is checked
    (:class:`~linexport.ConvergenceError` if it did not reach a least-squares solution).  ``like``, the
    factorization of an earlier J with this pattern (a Newton iteration's), lends its sparse ordering
    (:func:`sparse_lu`).
    """
    return Factorization(J, rcond_min, like)


class SparsePivotError(RuntimeError):
    """Internal to the matrix layer's callers: Gaussian elimination met a pivot below the rank tolerance."""


#: The sparse pivoting appends this many dense random columns at most (n × (n − m) entries).
SPARSE_PIVOT_FILL = 50_000_000


def sparse_pivots(G, rank_tol: float) -> np.ndarray:
    r"""Dependent columns of a sparse G (m × n, m < n, full row rank): those Gaussian elimination with
    partial pivoting on Gᵀ picks as pivot rows — coordinate partitioning as Wehage & Haug do it, here
    with SuperLU.

    SuperLU factors a square matrix, so Gᵀ (equilibrated) is completed by n − m random dense columns;
    with SuperLU's natural (left-looking) column order, the pivots of the first m columns — the choice of
    the dependent coordinates — do not depend on the completion.  Raises :class:`SparsePivotError` if a
    pivot falls below ``rank_tol`` times the largest (G is rank deficient, or nearly), and
    :class:`~linexport.ConvergenceError` if the completion would exceed :data:`SPARSE_PIVOT_FILL` entries.
    """
    G = to_csc(G)
    m, n = G.shape
    if (n - m) * n > SPARSE_PIVOT_FILL:
        raise ConvergenceError(f"coordinate partitioning of a sparse {m}x{n} constraint Jacobian would need a "
                               f"{n}x{n - m} dense completion; pass the independent coordinates explicitly")
    r, c = equilibrate(G)
    Gs = sp.csc_array(sp.diags_array(r) @ G @ sp.diags_array(c))
    Z = np.random.default_rng(0).standard_normal((n, n - m))  # fixed seed: the same choice on every call
    S = sp.hstack([Gs.T, sp.csc_array(Z)], format="csc")
    try:
        lu = spla.splu(S, permc_spec="NATURAL", diag_pivot_thresh=1.0, options=dict(SymmetricMode=False))
    except RuntimeError as exc:  # an exactly zero pivot
        raise SparsePivotError(str(exc)) from None
    if not np.array_equal(lu.perm_c, np.arange(n)):  # the argument above needs the natural order
        raise SparsePivotError("SuperLU reordered the columns")
    pivots = np.abs(lu.U.diagonal()[:m])
    if not np.all(np.isfinite(pivots)) or pivots.min() <= rank_tol * pivots.max():
        raise SparsePivotError(f"pivot {pivots.min():.3e} of {pivots.max():.3e}")
    return np.sort(np.flatnonzero(lu.perm_r < m))  # Pr A: row k of A moves to position perm_r[k]


#: ARPACK's iterations for each extreme eigenvalue of :func:`sparse_full_row_rank` (then None: undecided).
GRAM_ITERATIONS = 300
#: :func:`sparse_full_row_rank` pays where the dense completion of :func:`sparse_pivots`, n (n − m) entries,
#: is larger than this: for the four-bar (n − m = 1) pivoting is the cheaper (its Gram eigenvalues, clustered
#: along the chain, took ARPACK minutes at N = 100,000).
GRAM_CERTIFICATE_MIN = 5_000_000


def rank_certificate_pays(G) -> bool:
    """Whether :func:`sparse_full_row_rank` is worth trying on G before :func:`sparse_pivots`."""
    m, n = G.shape
    return (n - m) * n > GRAM_CERTIFICATE_MIN


def sparse_full_row_rank(G, rank_tol: float) -> bool | None:
    """Whether a sparse G (m × n, m ≤ n) has full row rank by the singular-value criterion σ_min >
    ``rank_tol`` · σ_max, from the extreme eigenvalues of the Gram matrix GGᵀ (ARPACK: the largest directly,
    the smallest in shift-invert mode, one sparse LU of GGᵀ) — O(nnz) where :func:`sparse_pivots` completes
    Gᵀ by n − m dense columns (8.4 s for a 9750 × 18600 truss of beams).

    The Gram eigenvalues carry an error of about 2(m + n)·eps·‖G‖_F² (as :func:`sigma_bounds`): where
    σ_min² is within it of the decision, or ARPACK fails, None (the caller decides by sparse pivoting)."""
    G = sp.csr_array(G)
    m = G.shape[0]
    if m == 0:
        return True
    gram = sp.csc_array(G @ G.T)
    try:
        top = float(spla.eigsh(gram, k=1, which="LA", return_eigenvectors=False, tol=1e-6,
                               maxiter=GRAM_ITERATIONS)[0]) * (1 + 1e-5)
        low = float(spla.eigsh(gram, k=1, sigma=0.0, which="LM", return_eigenvectors=False,
                               maxiter=GRAM_ITERATIONS)[0])
    except (RuntimeError, spla.ArpackError, spla.ArpackNoConvergence):
        return None
    rounding = 2 * (m + G.shape[1]) * np.finfo(float).eps * float(np.sum(G.data ** 2))
    threshold = rank_tol ** 2 * top
    if low - rounding > threshold:
        return True
    if low + rounding < threshold:
        return False
    return None


def solve_or_lstsq(J, rhs: np.ndarray, rcond_min: float = 1e-12) -> np.ndarray:
    """Solve J x = rhs once (:func:`factorize`): LU, or the minimum-norm least-squares x if J is singular."""
    return factorize(J, rcond_min)(rhs)
