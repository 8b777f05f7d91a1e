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

__all__ = ["Partition", "independent_rows", "partition"]


@dataclass(frozen=True)
class Partition:
    """Retained constraint rows and the dependent / independent coordinate split."""

    rows: tuple[int, ...]
    dependent: tuple[int, ...]
    independent: tuple[int, ...]
    reselected: bool


def _pivoted_rank(A: np.ndarray, rank_tol: float) -> tuple[int, np.ndarray]:
    if A.size == 0:
        return 0, np.arange(A.shape[1])
    _, R, piv = sla.qr(A, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > rank_tol * d[0])) if d.size and d[0] > 0 else 0
    return r, piv


def independent_rows(phi_q: np.ndarray, rank_tol: float) -> tuple[int, ...]:
    """Indices (ascending) of a maximal set of linearly independent rows of Φ_q."""
    r, piv = _pivoted_rank(phi_q.T, rank_tol)
    return tuple(sorted(int(i) for i in piv[:r]))


def partition(
    phi_q: np.ndarray,
    coordinates: tuple[str, ...],
    independent: tuple[str, ...] | None,
    on_singular: str,
    rank_tol: float,
) -> Partition:
    """Split the coordinates into dependent ones (Φ_{r,d} invertible) and independent ones z.

    Parameters
    ----------
    phi_q : ndarray (m, n)
        Constraint Jacobian at the operating point.
    coordinates : tuple of str
        Coordinate names.
    independent : tuple of str or None
        The user's independent coordinates (the paper picks φ), or None for
        the automatic choice (the columns left over by pivoted QR).
    on_singular : {"reselect", "raise"}
        What to do when the user's choice is not valid here (the dependent
        block is singular, or the number of degrees of freedom has grown at a
        singular configuration): choose again, keeping as many of the user's
        coordinates independent as possible, or raise.
    rank_tol : float
        Relative tolerance of the rank decisions.
    """
    m, n = phi_q.shape
    rows = independent_rows(phi_q, rank_tol)
    G = phi_q[list(rows)]
    r = len(rows)
    if independent is None:
        _, piv = _pivoted_rank(G, rank_tol)
        dep = tuple(sorted(int(i) for i in piv[:r]))
        return Partition(rows, dep, tuple(i for i in range(n) if i not in dep), False)
    user = []
    for name in independent:
        if name not in coordinates:
            raise MethodError(f"independent coordinate {name!r} is not a coordinate; expected some of "
                              f"{', '.join(coordinates)}")
        user.append(coordinates.index(name))
    if len(set(user)) != len(user):
        raise MethodError(f"independent coordinates must be distinct, received {independent}")
    rest = [i for i in range(n) if i not in user]
    if len(user) == n - r:
        dep = tuple(rest)
        if r == 0 or _pivoted_rank(G[:, rest], rank_tol)[0] == r:
            return Partition(rows, dep, tuple(sorted(user)), False)
        problem = f"the dependent block is singular with {', '.join(independent)} independent"
    elif len(user) == n - m or r < m:
        problem = (f"the constraint Jacobian has rank {r} < {m} (a singular configuration): "
                   f"{n - r} independent velocities are needed, {len(user)} were given")
    else:
        raise MethodError(f"expected {n - r} independent coordinates, received {len(user)}: {independent}")
    if on_singular == "raise":
        raise SingularConfigurationError(problem + "; pass on_singular='reselect' to choose them anew")
    # keep the user's coordinates independent where possible: pick dependents among the others first
    rr, piv = _pivoted_rank(G[:, rest], rank_tol)
    if rr == r:
        dep = tuple(sorted(rest[int(i)] for i in piv[:r]))
    else:
        _, piv = _pivoted_rank(G, rank_tol)
        dep = tuple(sorted(int(i) for i in piv[:r]))
    return Partition(rows, dep, tuple(i for i in range(n) if i not in dep), True)
