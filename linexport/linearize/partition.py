r"""Choice of independent constraint rows and of independent coordinates.

The rows are chosen by QR factorisation with column pivoting of Φ_qᵀ (rank
revealing).  At a singular configuration (rank r < m) the m − r constraint
rows that are linear combinations of the others are dropped: the linearized
constraint Φ_q δq = 0 is the same with or without them.

The dependent coordinates are chosen by threshold pivoting in the model's
declared order: with each row of Φ_q scaled by its largest entry (so that the
units of the constraints do not matter), a coordinate is taken as dependent if
its column's residual against the span of those taken before it is at least
:data:`PIVOT_THRESHOLD` times the pivot that QR with column pivoting (the best
conditioned choice) has at that step.  The independent coordinates z are the
ones left: the last declared that the constraints allow (the builder's angle
coordinates, declared after the points, and the four-bar's φ).  The choice is
deterministic and changes with the parameters only where a preferred column
falls below that threshold — where keeping it would make the dependent block
Φ_{r,d} that MCS inverts ill conditioned.  If the declared order yields fewer
than r such columns, pivoted QR's choice is used.  Large sparse Jacobians
(beyond :data:`DENSE_ENTRIES`) are partitioned by SuperLU's partial pivoting
instead (:func:`~linexport.matrices.sparse_pivots`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MethodError, SingularConfigurationError
from ..matrices import (SparsePivotError, factorize, one_blas_thread, pivoted_qr, qr_diagonal, sparse_pivots, to_csc,
                        to_dense, use_dense)

__all__ = ["rank_may_change", "Partition", "independent_rows", "partition"]


@dataclass(frozen=True)
class Partition:
    """Retained constraint rows and the dependent / independent coordinate split."""

    rows: tuple[int, ...]
    dependent: tuple[int, ...]
    independent: tuple[int, ...]
    reselected: bool


#: A Φ_q whose involved columns hold at most this many entries is partitioned densely (pivoted QR).
DENSE_ENTRIES = 4_000_000
#: A coordinate is taken as dependent, in declared order, if its column's residual against those taken
#: before it is at least this fraction of the pivot that QR with column pivoting has at that step (the
#: threshold of threshold pivoting, as in sparse LU; on the gallery models the dependent block is then at
#: most 3.2 times worse conditioned than pivoted QR's).
PIVOT_THRESHOLD = 0.1


def _pivoted_rank(A: np.ndarray, rank_tol: float) -> tuple[int, np.ndarray]:
    if A.size == 0:
        return 0, np.arange(A.shape[1])
    with one_blas_thread(max(A.shape)):  # the matrix layer's thread policy: 40x slower with two on a busy machine
        d, piv = pivoted_qr(A)
    r = int(np.sum(d > rank_tol * d[0])) if d.size and d[0] > 0 else 0
    return r, piv


def _declared_order(A: np.ndarray, reference: np.ndarray, floor: float) -> list[int] | None:
    """The first columns of A, in order, whose residual against the span of those taken before is at least
    :data:`PIVOT_THRESHOLD` times ``reference[k]`` (k taken so far) and above ``floor``, until
    ``len(reference)`` are taken; None if fewer qualify.

    Unpivoted QR of the columns taken followed by the candidates gives each candidate's residual against
    those before it, |R_kk|: the leading candidates that pass are taken, and the QR is redone without the
    first that fails (one LAPACK call per refused coordinate, none in the common case).
    """
    r = reference.size
    taken: list[int] = []
    norms = np.linalg.norm(A, axis=0)  # a residual is at most the column's norm: the rest cannot pass
    candidates = [int(j) for j in np.flatnonzero((norms > floor) & (norms >= PIVOT_THRESHOLD * reference[-1]))]
    while len(taken) + len(candidates) >= r:
        order = taken + candidates
        residual = qr_diagonal(A[:, order])
        k = len(taken)
        while k < r and residual[k] > floor and residual[k] >= PIVOT_THRESHOLD * reference[k]:
            k += 1
        taken = order[:k]
        if k == r:
            return taken
        candidates = order[k + 1:]  # order[k] is refused: too close to the span of those taken
    return None


def _dependent_columns(A: np.ndarray, r: int, rank_tol: float) -> list[int] | None:
    """Local indices of r dependent columns of A (r × k): in declared order where the conditioning allows,
    else pivoted QR's (see the module's description); None if A has rank below r."""
    if r == 0:
        return []
    big = np.abs(A).max(axis=1, keepdims=True)
    A = A / np.where(big > 0, big, 1.0)  # each constraint in units of its largest derivative
    with one_blas_thread(max(A.shape)):
        d, piv = pivoted_qr(A)
        rank = int(np.sum(d > rank_tol * d[0])) if d[0] > 0 else 0
        if rank < r:
            return None
        chosen = _declared_order(A, d[:r], rank_tol * d[0])
    return chosen if chosen is not None else [int(i) for i in piv[:r]]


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


def rank_may_change(phi_q, changes, rank_tol: float, safety: float) -> bool:
    """Whether the rank decision on a dense Φ_q (:func:`independent_rows`: the pivots of Φ_qᵀ's QR with column
    pivoting against ``rank_tol`` times the largest) may change when Φ_q moves by ``changes`` (k × m × n
    first-order changes, combined in quadrature, ``safety`` times): the pivots move by about ‖δΦ_q‖₂ at most,
    which the Frobenius norms bound."""
    G = to_dense(phi_q)
    if not G.size:
        return False
    delta = safety * float(np.sqrt(np.sum(np.square(changes))))
    if delta == 0.0:
        return False
    with one_blas_thread(max(G.shape)):
        pivots = pivoted_qr(G.T)[0]
    if pivots[0] == 0:
        return True
    return bool(np.min(np.abs(pivots - rank_tol * pivots[0])) <= delta)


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
        :data:`DENSE_ENTRIES` entries of those by threshold pivoting in declared order (the module's
        description), larger ones by Gaussian
        elimination with partial pivoting in SuperLU (:func:`~linexport.matrices.sparse_pivots`), which
        needs Φ_q of full row rank.
    coordinates : tuple of str
        Coordinate names.
    independent : tuple of str or None
        The user's independent coordinates (the paper picks φ), or None for
        the automatic choice: the dependent ones in declared order where the
        conditioning allows (see the module's description), the independent
        ones the rest.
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
        chosen = _dependent_columns(cols.dense[list(rows)], r, rank_tol)
        if chosen is None:  # the rows' rank is the columns' rank: only rounding can part them
            _, piv = _pivoted_rank(cols.dense[list(rows)], rank_tol)
            chosen = piv[:r]
        auto_dep = tuple(sorted(cols.full(chosen)))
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
        chosen = _dependent_columns(cols.dense[np.ix_(list(rows), rest_local)], r, rank_tol)
        if chosen is not None:
            return split(cols.full([rest_local[i] for i in chosen]), reselected=True)
    return split(auto_dep, reselected=True)
