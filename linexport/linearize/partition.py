r"""Choice of independent constraint rows and of independent coordinates.

Both use QR factorisation with column pivoting (rank revealing), so that the
dependent block Φ_{r,d} that the MCS method inverts is as well conditioned as
the Jacobian allows.  At a singular configuration (rank r < m) the m − r
constraint rows that are linear combinations of the others are dropped: the
linearized constraint Φ_q δq = 0 is the same with or without them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import MethodError, SingularConfigurationError
from ..matrices import SparsePivotError, factorize, one_blas_thread, sparse_pivots, to_csc, to_dense, use_dense

__all__ = ["Partition", "independent_rows", "partition"]


@dataclass(frozen=True)
class Partition:
    """Retained constraint rows and the dependent / independent coordinate split."""

    rows: tuple[int, ...]
    dependent: tuple[int, ...]
    independent: tuple[int, ...]
    reselected: bool


#: A Φ_q whose involved columns hold at most this many entries is partitioned densely (pivoted QR).
DENSE_ENTRIES = 4_000_000


def _pivoted_rank(A: np.ndarray, rank_tol: float) -> tuple[int, np.ndarray]:
    if A.size == 0:
        return 0, np.arange(A.shape[1])
    with one_blas_thread():  # the matrix layer's thread policy: 40x slower with two on a busy machine
        _, R, piv = sla.qr(A, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > rank_tol * d[0])) if d.size and d[0] > 0 else 0
    return r, piv


class _Columns:
    """Φ_q restricted to the coordinates it involves (a coordinate no constraint touches is independent
    whatever the choice): dense when small, else sparse (SuperLU)."""

    def __init__(self, phi_q):
        self.m, self.n = phi_q.shape
        if isinstance(phi_q, np.ndarray) or (use_dense(self.n) and use_dense(self.m)):  # small: no slicing
            self.involved = np.arange(self.n)
            self.dense = to_dense(phi_q)
            self.sparse = to_csc(phi_q) if not isinstance(phi_q, np.ndarray) else None
            return
        G = to_csc(phi_q)
        self.involved = np.flatnonzero(np.diff(G.indptr))
        self.sparse = G[:, self.involved] if self.involved.size < self.n else G
        self.dense = None
        if use_dense(self.m) and self.m * self.involved.size <= DENSE_ENTRIES:
            self.dense = to_dense(self.sparse)

    def full(self, local) -> list[int]:
        return [int(self.involved[i]) for i in local]


def _sparse_rows_and_dependents(cols: _Columns, rank_tol: float) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """All rows (full rank) and the dependent coordinates by sparse pivoting; rank deficiency is an error
    (the rank-revealing QR needs a dense Φ_q)."""
    if cols.involved.size < cols.m:
        raise SingularConfigurationError(f"the {cols.m} constraints involve only {cols.involved.size} coordinates")
    try:
        dep = sparse_pivots(cols.sparse, rank_tol)
    except SparsePivotError as exc:
        raise SingularConfigurationError(
            f"the sparse {cols.m}x{cols.n} constraint Jacobian is rank deficient or nearly so ({exc}); its "
            f"rank-revealing QR needs it dense, which is beyond {DENSE_ENTRIES} entries") from None
    return tuple(range(cols.m)), tuple(sorted(cols.full(dep)))


def independent_rows(phi_q, rank_tol: float) -> tuple[int, ...]:
    """Indices (ascending) of a maximal set of linearly independent rows of Φ_q."""
    cols = _Columns(phi_q)
    if cols.dense is None:
        return _sparse_rows_and_dependents(cols, rank_tol)[0]
    r, piv = _pivoted_rank(cols.dense.T, rank_tol)
    return tuple(sorted(int(i) for i in piv[:r]))


def _regular(cols: _Columns, rows, dep_full, rank_tol) -> bool:
    """Whether Φ_q[rows, dep] (square) is regular."""
    if cols.dense is not None:
        local = [int(np.searchsorted(cols.involved, j)) for j in dep_full]
        return _pivoted_rank(cols.dense[np.ix_(list(rows), local)], rank_tol)[0] == len(rows)
    local = [int(np.searchsorted(cols.involved, j)) for j in dep_full]
    return not factorize(to_csc(cols.sparse)[list(rows)][:, local]).singular


def partition(
    phi_q,
    coordinates: tuple[str, ...],
    independent: tuple[str, ...] | None,
    on_singular: str,
    rank_tol: float,
) -> Partition:
    """Split the coordinates into dependent ones (Φ_{r,d} invertible) and independent ones z.

    Parameters
    ----------
    phi_q : sparse or dense (m, n)
        Constraint Jacobian at the operating point.  Only the columns it involves are searched; up to
        :data:`DENSE_ENTRIES` entries of those by pivoted QR (rank revealing), larger ones by Gaussian
        elimination with partial pivoting in SuperLU (:func:`~linexport.matrices.sparse_pivots`), which
        needs Φ_q of full row rank.
    coordinates : tuple of str
        Coordinate names.
    independent : tuple of str or None
        The user's independent coordinates (the paper picks φ), or None for
        the automatic choice (the columns left over by the pivoting).
    on_singular : {"reselect", "raise"}
        What to do when the user's choice is not valid here (the dependent
        block is singular, or the number of degrees of freedom has grown at a
        singular configuration): choose again, keeping as many of the user's
        coordinates independent as possible, or raise.
    rank_tol : float
        Relative tolerance of the rank decisions.
    """
    cols = _Columns(phi_q)
    m, n = cols.m, cols.n
    if cols.dense is None:
        rows, auto_dep = _sparse_rows_and_dependents(cols, rank_tol)
    else:
        r, piv = _pivoted_rank(cols.dense.T, rank_tol)
        rows = tuple(sorted(int(i) for i in piv[:r]))
        _, piv = _pivoted_rank(cols.dense[list(rows)], rank_tol)
        auto_dep = tuple(sorted(cols.full(piv[:r])))
    r = len(rows)

    def split(dep, reselected: bool = False) -> Partition:
        dep = tuple(sorted(dep))
        chosen = set(dep)
        return Partition(rows, dep, tuple(i for i in range(n) if i not in chosen), reselected)

    if independent is None:
        return split(auto_dep)
    user = []
    for name in independent:
        if name not in coordinates:
            raise MethodError(f"independent coordinate {name!r} is not a coordinate; expected some of "
                              f"{', '.join(coordinates)}")
        user.append(coordinates.index(name))
    if len(set(user)) != len(user):
        raise MethodError(f"independent coordinates must be distinct, received {independent}")
    taken, involved = set(user), set(cols.involved.tolist())
    rest = [i for i in range(n) if i not in taken]
    if len(user) == n - r:
        if r == 0 or (set(rest) <= involved and _regular(cols, rows, rest, rank_tol)):
            return split(rest)
        problem = f"the dependent block is singular with {', '.join(independent)} independent"
    elif len(user) == n - m or r < m:
        problem = (f"the constraint Jacobian has rank {r} < {m} (a singular configuration): "
                   f"{n - r} independent velocities are needed, {len(user)} were given")
    else:
        raise MethodError(f"expected {n - r} independent coordinates, received {len(user)}: {independent}")
    if on_singular == "raise":
        raise SingularConfigurationError(problem + "; pass on_singular='reselect' to choose them anew")
    # keep the user's coordinates independent where possible: pick dependents among the others first
    if cols.dense is not None:
        rest_local = [int(np.searchsorted(cols.involved, j)) for j in rest if j in involved]
        rr, piv = _pivoted_rank(cols.dense[np.ix_(list(rows), rest_local)], rank_tol)
        if rr == r:
            return split(cols.full([rest_local[int(i)] for i in piv[:r]]), reselected=True)
    return split(auto_dep, reselected=True)
