"""Dense-or-sparse matrix operations used by the linearizers.

Small problems are computed with dense NumPy arrays, large ones with
``scipy.sparse`` (CSC), by one documented rule: dense when the number of
coordinates is at most :data:`DENSE_MAX`.  The per-call overhead of
scipy.sparse (tens of microseconds per operation) dominates below that size,
while above it dense storage wastes memory and time (see ``linexport bench``).
Results handed to users are always ``scipy.sparse.csc_array``
(:func:`to_csc`), whatever was used inside.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["DENSE_MAX", "use_dense", "to_csc", "to_dense", "scale_rows", "block", "solve_or_lstsq"]

#: Largest number of coordinates n computed with dense arrays.
DENSE_MAX = 400


def use_dense(n: int) -> bool:
    """Whether a mechanism with ``n`` coordinates is computed densely."""
    return n <= DENSE_MAX


def to_csc(A) -> sp.csc_array:
    """``A`` as a ``scipy.sparse.csc_array`` (structural zeros of a dense A dropped)."""
    if isinstance(A, sp.csc_array):
        return A
    if sp.issparse(A):
        return sp.csc_array(A)
    A = np.atleast_2d(np.asarray(A, dtype=float))
    cols, rows = np.nonzero(A.T)  # column-major order, as CSC stores it
    indptr = np.searchsorted(cols, np.arange(A.shape[1] + 1))
    return sp.csc_array((A.T[cols, rows], rows, indptr), shape=A.shape)


def to_dense(A) -> np.ndarray:
    """``A`` as a dense ``numpy.ndarray``."""
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def scale_rows(k: np.ndarray, A):
    """diag(k) @ A, for dense or sparse A."""
    if sp.issparse(A):
        return sp.csc_array(sp.diags_array(k) @ A)
    return k[:, None] * A


def block(rows: list[list], dense: bool):
    """Assemble a block matrix; ``None`` blocks are zero (shapes taken from the row/column)."""
    if dense:
        shapes_r = [next(b.shape[0] for b in row if b is not None) for row in rows]
        shapes_c = [next(row[j].shape[1] for row in rows if row[j] is not None) for j in range(len(rows[0]))]
        return np.block([[to_dense(b) if b is not None else np.zeros((r, c)) for b, c in zip(row, shapes_c)]
                         for row, r in zip(rows, shapes_r)])
    return sp.block_array(rows, format="csc")


def solve_or_lstsq(J, rhs: np.ndarray, rcond_min: float = 1e-12) -> np.ndarray:
    """Solve J x = rhs by LU; if J is (numerically) singular, the minimum-norm least-squares x.

    Dense J: LU with LAPACK's reciprocal condition estimate; below
    ``rcond_min`` the SVD-based minimum-norm solution is returned instead.
    Sparse J: sparse LU (SuperLU); a singular factor falls back to LSMR.
    """
    if sp.issparse(J):
        try:
            x = spla.splu(sp.csc_array(J)).solve(rhs)
            if np.all(np.isfinite(x)):
                return x
        except RuntimeError:
            pass
        return spla.lsmr(J, rhs, atol=1e-14, btol=1e-14, maxiter=10 * J.shape[0])[0]
    lu, piv, info = sla.lapack.dgetrf(J)
    if info == 0:
        anorm = np.linalg.norm(J, 1)
        rcond, _ = sla.lapack.dgecon(lu, anorm, norm="1")
        if rcond > rcond_min:
            return sla.lu_solve((lu, piv), rhs, check_finite=False)
    x, *_ = sla.lstsq(J, rhs, cond=rcond_min, lapack_driver="gelsd", check_finite=False)
    return x
