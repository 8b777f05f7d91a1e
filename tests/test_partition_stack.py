"""Stacked coordinate partitions (linearize/partition.py, partition_stack; issue 20 item 3).

Reference: the single-point :func:`partition` (LAPACK's QR with column pivoting and unpivoted QR), which the
stack must reproduce wherever it decides; the rule itself (threshold pivoting against the best residual at
each step) from its definition, on matrices whose residuals are known in closed form."""

import numpy as np
import pytest

from linexport.linearize.partition import (PIVOT_THRESHOLD, partition, partition_stack,
                                           rank_may_change, rank_may_change_stack)
from linexport.matrices import sigma_bounds


def single(G):
    n = G.shape[1]
    return partition(G, tuple(f"x{i}" for i in range(n)), None, "reselect", 1e-8)


@pytest.mark.parametrize("m, n", [(2, 3), (4, 7), (10, 15)])
def test_the_stack_decides_as_the_single_point_path(m, n):
    """Random Jacobians, half with a weak first column (refusals), some with exactly tied unit columns (a
    symmetric mechanism's: pivoted QR breaks the tie by rounding, the rule must not depend on it)."""
    rng = np.random.default_rng(m * n)
    G = rng.standard_normal((600, m, n))
    G[:300, :, 0] *= rng.uniform(0.0, 0.3, (300, 1))
    G[:100, :, 1:3] = 0.0
    G[:100, 0, 1] = G[:100, 1, 2] = 1.0
    st = partition_stack(G, None, 1e-8)
    assert np.mean(st.decided) > 0.6  # the stack does the work; the rest goes the single-point way
    for i in np.flatnonzero(st.decided):
        p = single(G[i])
        assert len(p.rows) == m and not p.reselected
        assert tuple(p.dependent) == tuple(st.dependent[i])
    assert np.all(st.dependent[~st.decided] == -1)


def test_a_refused_column_and_a_near_threshold_one_are_left_to_the_single_path():
    """Φ_q = [[a, 0, 1], [0, 1, 0]] (a < 1): column 0's residual is a, the best column's 1, so column 0 is
    dependent for a ≥ PIVOT_THRESHOLD (then column 1, residual 1 against e₀), else refused (columns 1, 2).
    At the threshold exactly, or below it, the stack leaves the decision to partition."""
    def G(a):
        return np.array([[a, 0.0, 1.0], [0.0, 1.0, 0.0]])

    st = partition_stack(np.stack([G(0.5), G(PIVOT_THRESHOLD), G(0.05)]), None, 1e-8)
    assert st.decided.tolist() == [True, False, False]
    assert tuple(st.dependent[0]) == (0, 1)
    assert tuple(single(G(0.5)).dependent) == (0, 1)
    assert tuple(single(G(0.05)).dependent) == (1, 2)
    assert tuple(single(G(PIVOT_THRESHOLD * (1 + 1e-6))).dependent) == (0, 1)


def test_the_user_independent_coordinates_and_a_singular_configuration():
    G = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 3.0]])
    st = partition_stack(np.stack([G, np.array([[1.0, 0.0, 2.0], [2.0, 0.0, 4.0]])]), (2,), 1e-8)
    assert st.decided.tolist() == [True, False]  # the second has rank 1: partition's to decide
    assert tuple(st.dependent[0]) == (0, 1)


def test_sigma_bounds_enclose_the_singular_values():
    rng = np.random.default_rng(3)
    G = rng.standard_normal((200, 3, 6)) * np.logspace(-6, 0, 3)[None, :, None]
    lo, hi = sigma_bounds(G)
    sv = np.linalg.svd(G, compute_uv=False)
    assert np.all(lo <= sv[:, -1] * (1 + 1e-12)) and np.all(hi >= sv[:, 0] * (1 - 1e-12))


def test_the_rank_test_is_certain_where_the_singular_values_tell_and_asks_otherwise():
    rng = np.random.default_rng(4)
    G = rng.standard_normal((100, 2, 4))
    dG = rng.standard_normal((100, 3, 2, 4))
    lo, hi = sigma_bounds(G)
    for scale in (1e-3, 1.0):
        delta = scale * np.sqrt(np.sum(dG ** 2, axis=(1, 2, 3)))
        may = rank_may_change_stack(lo, hi, delta, 1e-8)
        certain = ~np.isnan(may)
        if scale < 1:
            assert np.all(certain)  # small changes: far from the rank threshold, certain for every point
        for i in np.flatnonzero(certain):
            assert bool(may[i]) == rank_may_change(G[i], scale * dG[i], 1e-8, 1.0)
