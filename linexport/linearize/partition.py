r"""Choice of independent constraint rows and of independent coordinates.

The rows are chosen by QR factorisation with column pivoting of Φ_qᵀ (rank
revealing).  At a singular configuration (rank r < m) the m − r constraint
rows that are linear combinations of the others are dropped: the linearized
constraint Φ_q δq = 0 is the same with or without them.

The dependent coordinates are chosen by threshold pivoting in the model's
declared order: with each row of Φ_q scaled by its largest entry (so that the
units of the constraints do not matter), a coordinate is taken as dependent if
its column's residual against the span of those taken before it is at least
:data:`PIVOT_THRESHOLD` times the largest residual any column has against that
span (the best pivot available at that step, as threshold pivoting in sparse LU
compares with the largest entry of its column).  The rule reads no pivot order,
so ties between equally long columns — which a symmetric mechanism has exactly,
and which LAPACK's pivoted QR breaks by rounding — cannot change it, and a stack
of Jacobians can be decided at once (:func:`partition_stack`).  The independent coordinates z are the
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
from ..matrices import (SparsePivotError, factorize, one_blas_thread, pivoted_qr, qr_square, sigma_bounds,
                        rank_certificate_pays, sparse_full_row_rank,
                        sparse_pivots, to_csc,
                        to_dense, use_dense)

__all__ = ["rank_may_change", "rank_may_change_stack", "Partition", "StackPartition", "independent_rows", "partition",
           "partition_stack"]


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
#: before it is at least this fraction of the largest residual any column has against them (the threshold
#: of threshold pivoting, as in sparse LU; on the gallery models the dependent block is then at most 3.3
#: times worse conditioned than pivoted QR's: the flyball governor).
PIVOT_THRESHOLD = 0.1


def _pivoted_rank(A: np.ndarray, rank_tol: float) -> tuple[int, np.ndarray]:
    if A.size == 0:
        return 0, np.arange(A.shape[1])
    with one_blas_thread(max(A.shape)):  # the matrix layer's thread policy: 40x slower with two on a busy machine
        d, piv = pivoted_qr(A)
    r = int(np.sum(d > rank_tol * d[0])) if d.size and d[0] > 0 else 0
    return r, piv


def _references(Q: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The largest residual of any column of A (p × c) against the span of Q's first k columns, for
    k = 0 … p − 1 (Q complete orthogonal, p × p): the tails of the columns of QᵀA, no cancellation."""
    C = np.swapaxes(Q, -1, -2) @ A
    tails = np.sqrt(np.cumsum((C ** 2)[..., ::-1, :], axis=-2)[..., ::-1, :])
    return tails.max(axis=-1)


def _declared_order(A: np.ndarray, floor: float) -> list[int] | None:
    """The first columns of A (r × k, rank r), in order, whose residual against the span of those taken
    before is at least :data:`PIVOT_THRESHOLD` times the largest residual of any column against that span
    and above ``floor``, until r are taken; None if fewer qualify.

    Unpivoted QR of the columns taken followed by the candidates gives each candidate's residual against
    those before it, |R_kk|, and its complete Q every column's (:func:`_references`): the leading
    candidates that pass are taken, and the QR is redone without the first that fails (one LAPACK call per
    refused coordinate, none in the common case).
    """
    r = A.shape[0]
    taken: list[int] = []
    candidates = [int(j) for j in np.flatnonzero(np.linalg.norm(A, axis=0) > floor)]  # a residual is at
    while len(taken) + len(candidates) >= r:                                          # most the norm
        order = taken + candidates
        Q, residual = qr_square(A[:, order])
        reference = _references(Q, A)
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
        chosen = _declared_order(A, rank_tol * d[0])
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
        if cols.involved.size >= cols.m and rank_certificate_pays(cols.sparse) and \
                sparse_full_row_rank(cols.sparse, rank_tol):
            return tuple(range(cols.m))  # certified by the singular values, no coordinate partitioning needed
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
    position = {c: i for i, c in enumerate(coordinates)}
    for name in independent:
        if name not in position:
            raise MethodError(f"independent coordinate {name!r} is not a coordinate; expected some of "
                              f"{', '.join(coordinates)}")
        user.append(position[name])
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


#: The stacked decisions (:func:`partition_stack`) leave a point to :func:`partition` where a threshold
#: test is within this relative distance of its threshold (the stacked QR and LAPACK's round differently).
DECISION_MARGIN = 1e-8


def _near(x, threshold, floor) -> np.ndarray:
    """Whether x is within :data:`DECISION_MARGIN` (relative) or ``floor`` (absolute) of ``threshold``."""
    return np.abs(x - threshold) <= DECISION_MARGIN * np.maximum(np.abs(x), np.abs(threshold)) + floor


@dataclass(frozen=True)
class StackPartition:
    """The decisions of :func:`partition_stack`: ``decided`` (B,) where the decision is certain, and there
    ``dependent`` (B × m, ascending) the dependent coordinates (every constraint row retained, nothing
    re-selected; rows of −1 elsewhere, for :func:`partition` to decide); bounds on each Φ_q's extreme
    singular values (``sigma_min`` below, ``sigma_max`` above)."""

    decided: np.ndarray
    dependent: np.ndarray
    sigma_min: np.ndarray
    sigma_max: np.ndarray


def partition_stack(phi_q: np.ndarray, independent: tuple[int, ...] | None, rank_tol: float) -> StackPartition:
    """:func:`partition` of a stack of dense Φ_q (B × m × n, m ≥ 1) at once, where its decision is certain.

    A point's decision is the single-point one wherever it is returned: the full-rank decisions are
    certified by the singular values (pivoted QR's first pivot is at most σ_max, every other at least
    σ_min — the distance of its column from the span of those before — so σ_min > rank_tol σ_max decides
    as :func:`partition` does whatever its pivots); the dependent columns by the module's threshold
    pivoting on the stack (stacked QR of the first m candidates, :func:`_references` of its Q).  A point
    is left to :func:`partition` where a test is within :data:`DECISION_MARGIN` of its threshold, a
    candidate is refused (the single path redoes its QR), or the rank may be deficient.
    ``independent``: the user's independent coordinates (indices), whose complement is taken where Φ_d is
    certainly regular.
    """
    G = np.asarray(phi_q, dtype=float)
    B, m, n = G.shape
    dependent = np.full((B, m), -1)
    if m > n:
        return StackPartition(np.zeros(B, bool), dependent, np.zeros(B), np.full(B, np.inf))
    finite = np.all(np.isfinite(G), axis=(1, 2))
    G = np.where(finite[:, None, None], G, 0.0)
    lo, hi = sigma_bounds(G)
    margin = 1 + DECISION_MARGIN
    decided = finite & (lo > margin * rank_tol * hi)
    if independent is not None:
        taken = set(independent)
        dep = [i for i in range(n) if i not in taken]
        if len(dep) == m and len(taken) == n - m:
            lo_d, hi_d = sigma_bounds(G[:, :, dep])
            decided &= lo_d > margin * rank_tol * hi_d
            dependent[decided] = dep
        else:
            decided[:] = False
        return StackPartition(decided, dependent, lo, hi)
    big = np.abs(G).max(axis=2, keepdims=True)
    A = G / np.where(big > 0, big, 1.0)
    lo_a, hi_a = sigma_bounds(A)
    decided &= lo_a > margin * rank_tol * hi_a
    norms = np.sqrt(np.sum(A * A, axis=1))  # (B, n)
    d0 = norms.max(axis=1, keepdims=True)  # pivoted QR's first pivot: the longest column
    # the rounding of either QR, absolute: Householder QR's backward error is below m n eps ‖A‖_F, which moves
    # a residual |R_kk| (a singular value of a trailing block) by no more
    tiny = 4 * m * n * np.finfo(float).eps * np.sqrt(np.sum(A * A, axis=(1, 2)))[:, None]
    floor = rank_tol * d0
    candidates = norms > floor
    decided &= ~np.any(_near(norms, floor, tiny), axis=1) & (np.sum(candidates, axis=1) >= m)
    idx = np.flatnonzero(decided)
    if idx.size:
        first = np.argsort(~candidates[idx], axis=1, kind="stable")[:, :m]  # the first m, in declared order
        keys, group = np.unique(first, axis=0, return_inverse=True)
        for g, cols in enumerate(keys):
            members = idx[group.reshape(-1) == g]
            Am = A[members]
            Q, Rm = np.linalg.qr(Am[:, :, cols])
            res = np.abs(np.diagonal(Rm, axis1=1, axis2=2))
            ref = PIVOT_THRESHOLD * _references(Q, Am)
            fl, tn = floor[members], tiny[members]
            ok = np.all((res > fl) & (res >= ref), axis=1) & ~np.any(_near(res, ref, tn) | _near(res, fl, tn), axis=1)
            decided[members[~ok]] = False
            dependent[members[ok]] = cols  # declared order is ascending
    return StackPartition(decided, dependent, lo, hi)


def rank_may_change_stack(lo: np.ndarray, hi: np.ndarray, delta: np.ndarray, rank_tol: float) -> np.ndarray:
    """:func:`rank_may_change` of a stack of full-rank Φ_q from bounds on their extreme singular values
    (:func:`~linexport.matrices.sigma_bounds`: ``lo`` ≤ σ_min, ``hi`` ≥ σ_max) and ``delta`` (B: ``safety``
    times the Frobenius norm of the changes): 0.0 where certainly no
    pivot of Φ_qᵀ's pivoted QR comes within delta of ``rank_tol`` times the first (the pivots lie in
    [σ_min, σ_max]), NaN where only the pivots can tell (the caller asks :func:`rank_may_change`)."""
    gap = lo - rank_tol * hi  # the nearest any pivot can be to the threshold
    out = np.full(lo.shape[0], np.nan)
    out[delta == 0] = 0.0
    out[(delta > 0) & (delta < (1 - DECISION_MARGIN) * gap)] = 0.0
    return out
