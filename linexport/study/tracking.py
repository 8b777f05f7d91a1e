r"""Mode tracking between neighbouring sweep points: the modal assurance criterion with an eigenvalue tie-break.

Between two points the modes are matched by solving an assignment problem (Hungarian algorithm,
:func:`scipy.optimize.linear_sum_assignment`) on the cost

.. math:: c_{ij} = 1 - \mathrm{MAC}(\boldsymbol\phi_i, \boldsymbol\psi_j)
          + \varepsilon\,\frac{|s_i - t_j|}{\max(|s_i|, |t_j|, \text{scale})}, \qquad
          \mathrm{MAC}(\boldsymbol\phi, \boldsymbol\psi) =
          \frac{|\boldsymbol\phi^{\mathrm H}\boldsymbol\psi|^2}
               {(\boldsymbol\phi^{\mathrm H}\boldsymbol\phi)(\boldsymbol\psi^{\mathrm H}\boldsymbol\psi)},

on the mode shapes in the physical coordinates q, so that a mode keeps its identity where two
frequencies cross (the shapes differ, the eigenvalues coincide) and through a veering (the shapes
exchange smoothly).  The members of a complex-conjugate pair have nearly the same shape (MAC 1 when
the modes are real up to a factor, as without damping), so the eigenvalue term — weight
:data:`EIGENVALUE_WEIGHT` — decides between them.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["mac", "match", "match_stack"]

#: Weight of the relative eigenvalue distance beside 1 − MAC in the matching cost (a tie-break).
EIGENVALUE_WEIGHT = 0.1


def mac(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """The MAC matrix of the columns of ``phi`` (n × k) against those of ``psi`` (n × l)."""
    num = np.abs(np.conj(phi).T @ psi) ** 2
    den = np.outer(np.sum(np.abs(phi) ** 2, axis=0), np.sum(np.abs(psi) ** 2, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, 0.0)


def _costs(s_prev, modes_prev, s, modes) -> np.ndarray:
    """The matching costs of stacks of point pairs (P × k eigenvalues, P × n × k shapes): P × k × k."""
    scale = np.maximum(np.maximum(np.max(np.abs(s_prev), axis=1, initial=0.0),
                                  np.max(np.abs(s), axis=1, initial=0.0)), 1e-300)[:, None, None]
    dist = np.abs(s_prev[:, :, None] - s[:, None, :]) / np.maximum(
        np.maximum(np.abs(s_prev)[:, :, None], np.abs(s)[:, None, :]), 1e-3 * scale)
    num = np.abs(np.conj(modes_prev).transpose(0, 2, 1) @ modes) ** 2
    den = np.sum(np.abs(modes_prev) ** 2, axis=1)[:, :, None] * np.sum(np.abs(modes) ** 2, axis=1)[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        macs = np.where(den > 0, num / den, 0.0)
    return 1.0 - macs + EIGENVALUE_WEIGHT * dist


def match(s_prev: np.ndarray, modes_prev: np.ndarray, s: np.ndarray, modes: np.ndarray) -> np.ndarray:
    """The permutation ``perm`` such that mode ``perm[i]`` of the new point continues mode ``i`` of the previous.

    Both points must have the same number of modes.
    """
    return match_stack(s_prev[None], modes_prev[None], s[None], modes[None])[0]


def match_stack(s_prev: np.ndarray, modes_prev: np.ndarray, s: np.ndarray, modes: np.ndarray) -> np.ndarray:
    """:func:`match` for P pairs of points at once (P × k eigenvalues, P × n × k shapes): P × k permutations.

    Where each mode's cheapest continuation is strictly cheapest and no two modes share it, that
    assignment is the unique optimum (every other pays more in some row, nothing less in any); the other
    pairs are solved by :func:`scipy.optimize.linear_sum_assignment`.
    """
    cost = _costs(s_prev, modes_prev, s, modes)
    P, k = cost.shape[:2]
    perm = np.argmin(cost, axis=2)
    if k > 1:
        part = np.partition(cost, 1, axis=2)
        strict = np.all(part[:, :, 1] > part[:, :, 0], axis=1)
        distinct = np.all(np.sort(perm, axis=1) == np.arange(k), axis=1)
        hard = np.flatnonzero(~(strict & distinct))
    else:
        hard = np.zeros(0, int)
    for p in hard:
        rows, cols = linear_sum_assignment(cost[p])
        perm[p, rows] = cols
    return perm
