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


def _equilibration(J, iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Row and column scale factors (powers of two) by Ruiz's iteration.

    Each sweep divides every row and column by the square root of its
    largest entry; a few sweeps bring all of them near 1.  Unlike a single
    row-then-column pass this keeps the structure of symmetric saddle-point
    (KKT) matrices: for the flexible pendulum's Newton matrix it lowers the
    condition number from 5e13 to 3e7, where one pass raised it to 3e20.
    Rows and columns whose largest entry is below eps times the matrix's
    largest are rounding noise and are left alone.
    """
    A = abs(sp.csc_array(J)) if sp.issparse(J) else np.abs(np.asarray(J, dtype=float))
    r, c = np.ones(A.shape[0]), np.ones(A.shape[1])
    if A.size == 0 or A.shape[0] == 0 or A.shape[1] == 0:
        return r, c
    big = float(A.max())
    if not big > 0:
        return r, c
    floor = np.finfo(float).eps * big

    def maxima(B, axis):
        v = B.max(axis=axis)
        return np.asarray(v.toarray() if sp.issparse(v) else v, dtype=float).ravel()

    for _ in range(iterations):
        rm, cm = maxima(A, 1), maxima(A, 0)
        dr = np.exp2(-np.round(0.5 * np.log2(np.where(rm > floor, rm, 1.0))))
        dc = np.exp2(-np.round(0.5 * np.log2(np.where(cm > floor, cm, 1.0))))
        if np.all(dr == 1.0) and np.all(dc == 1.0):
            break
        A = sp.csc_array(sp.diags_array(dr) @ A @ sp.diags_array(dc)) if sp.issparse(A) \
            else dr[:, None] * A * dc[None, :]
        r, c = r * dr, c * dc
        floor = np.finfo(float).eps * float(A.max())
    return r, c


def solve_or_lstsq(J, rhs: np.ndarray, rcond_min: float = 1e-12) -> np.ndarray:
    """Solve J x = rhs by LU; if J is (numerically) singular, a minimum-norm least-squares x.

    J is first equilibrated (rows, then columns, by powers of two), so that
    badly scaled but regular systems — stiffness 1e8 beside unit constraint
    rows — are not mistaken for singular ones.  Dense J: LU with LAPACK's
    reciprocal condition estimate of the scaled matrix; below ``rcond_min``
    the SVD-based minimum-norm solution (of the scaled system) is returned.
    Sparse J: sparse LU (SuperLU); a singular factor falls back to LSMR.
    """
    r, c = _equilibration(J)
    Js = scale_rows(r, J)
    Js = Js @ sp.diags_array(c) if sp.issparse(Js) else Js * c[None, :]
    b = r * rhs
    if sp.issparse(Js):
        try:
            y = spla.splu(sp.csc_array(Js)).solve(b)
            if np.all(np.isfinite(y)):
                return c * y
        except RuntimeError:
            pass
        return c * spla.lsmr(Js, b, atol=1e-14, btol=1e-14, maxiter=10 * Js.shape[0])[0]
    lu, piv, info = sla.lapack.dgetrf(Js)
    if info == 0:
        rcond, _ = sla.lapack.dgecon(lu, np.linalg.norm(Js, 1), norm="1")
        if rcond > np.finfo(float).eps:  # ill-conditioned (stiff) but regular: LU is backward stable
            return c * sla.lu_solve((lu, piv), b, check_finite=False)
    y, *_ = sla.lstsq(Js, b, cond=rcond_min, lapack_driver="gelsd", check_finite=False)
    return c * y
