"""The matrix layer: the policy's type out (dense for small models, csc_array beyond), the dense and sparse
branches agree, singular solves are visible."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import linexport as lx
from linexport.matrices import to_dense
from linexport import matrices as mx

rng = np.random.default_rng(7)


def random_csc(n, k=None, density=0.05):
    return sp.random_array((n, k or n), density=density, format="csc", rng=rng)


@pytest.mark.parametrize("n", [5, mx.DENSE_MAX + 50])
def test_products_and_assembly_agree_with_dense_formulas(n):
    A, R, G = random_csc(n), random_csc(n, 3, 0.5), random_csc(4, n, 0.3)
    w = rng.random(4)
    np.testing.assert_allclose(to_dense(mx.congruence(R, A)), to_dense(R).T @ to_dense(A) @ to_dense(R), atol=1e-12)
    np.testing.assert_allclose(to_dense(mx.gram(G, w)), to_dense(G).T @ np.diag(w) @ to_dense(G), atol=1e-12)
    np.testing.assert_allclose(to_dense(mx.scale_rows(w, G)), np.diag(w) @ to_dense(G))
    M, C, K, F = A, 2 * A, 3 * A, random_csc(n, 2, 0.5)
    E, Ap, B = mx.first_order_pencil(M, C, K, F, G)
    for out in (E, Ap, B):  # the policy: dense up to DENSE_MAX rows, CSC beyond
        assert isinstance(out, np.ndarray if mx.use_dense(2 * n + 4) else sp.csc_array)
    Ad = to_dense(Ap)
    np.testing.assert_allclose(Ad[n:2 * n, :n], -to_dense(K))
    np.testing.assert_allclose(Ad[2 * n:, :n], -to_dense(G))
    np.testing.assert_allclose(to_dense(E)[n:2 * n, n:2 * n], to_dense(M))
    np.testing.assert_allclose(to_dense(B)[n:2 * n], to_dense(F))
    assert not to_dense(E)[2 * n:].any()


def test_type_conversions():
    D = np.array([[0.0, 2.0], [3.0, 0.0], [0.0, 5.0]])
    S = mx.to_csc(D)
    assert isinstance(S, sp.csc_array) and S.nnz == 3
    np.testing.assert_array_equal(mx.to_dense(S), D)
    dup = sp.csc_array((np.array([1.0, 2.0]), np.array([0, 0]), np.array([0, 2])), shape=(1, 1))
    assert mx.to_dense(dup)[0, 0] == 3.0  # duplicate entries are summed
    R = mx.partition_basis(4, [1, 3], [0, 2], np.array([[1.0, 2.0], [3.0, 4.0]]))
    np.testing.assert_array_equal(to_dense(R), [[1, 2], [1, 0], [3, 4], [0, 1]])
    # the zeros of the solved block are not stored: R of a 12,012-coordinate pendulum had 11x the entries
    assert mx.partition_basis(4, [1, 3], [0, 2], np.array([[1.0, 0.0], [0.0, 0.0]])).nnz == 3


def test_equilibration_is_exact_and_balances():
    A = np.diag([1e8, 1.0, 1e-6]) + 1e-3
    r, c = mx.equilibrate(A)
    assert np.all(np.log2(r) == np.round(np.log2(r))) and np.all(np.log2(c) == np.round(np.log2(c)))
    S = r[:, None] * A * c[None, :]
    assert np.linalg.cond(S) < 1e-6 * np.linalg.cond(A)


@pytest.mark.parametrize("n", [6, mx.DENSE_MAX + 10])
def test_regular_solves(n):
    A = random_csc(n) + 10 * sp.identity(n, format="csc")
    b = rng.random(n)
    x = mx.solve_or_lstsq(A, b)
    np.testing.assert_allclose(A @ x, b, atol=1e-12)
    X = mx.solve(A, np.eye(n)[:, :2])
    np.testing.assert_allclose(A @ X, np.eye(n)[:, :2], atol=1e-12)


def test_dense_singular_solve_is_minimum_norm():
    A = np.array([[1.0, 1.0], [1.0, 1.0]])
    x = mx.solve_or_lstsq(A, np.array([2.0, 2.0]))
    np.testing.assert_allclose(x, [1.0, 1.0])  # the minimum-norm solution of x1 + x2 = 2
    with pytest.raises(lx.ConvergenceError, match="singular system"):
        mx.solve(A, np.ones(2))


def test_sparse_singular_solve_falls_back_to_lsmr_visibly():
    n = mx.DENSE_MAX + 10
    d = np.ones(n)
    d[-1] = 0.0
    A = sp.diags_array(d, format="csc")
    b = np.ones(n)
    b[-1] = 0.0
    with pytest.warns(lx.FallbackWarning, match="LSMR"):
        x = mx.solve_or_lstsq(A, b)
    np.testing.assert_allclose(x, b, atol=1e-10)
    with pytest.raises(lx.ConvergenceError, match="singular system"):
        mx.solve(A, b)


def test_lsmr_exit_status_is_checked(monkeypatch):
    n = mx.DENSE_MAX + 10
    A = sp.diags_array(np.r_[np.ones(n - 1), 0.0], format="csc")

    def stalled(*args, **kwargs):
        return np.zeros(n), 7, 10, 1.0, 1.0, 1.0, 1.0, 1.0  # 7: iteration limit reached

    monkeypatch.setattr(spla, "lsmr", stalled)
    with pytest.raises(lx.ConvergenceError, match="LSMR stopped with code 7"):
        mx.solve_or_lstsq(A, np.ones(n))


def test_rounding_noise_is_not_scaled_into_a_direction():
    """The penalty Newton matrix of a Cartesian pendulum at its constrained equilibrium: the tangential direction
    has only rounding noise (5.6e-11 beside 1e8); equilibrating it up made that noise look regular and gave a
    step of 7e10.  The minimum-norm step moves along the rod only."""
    J = np.array([[-3.15523029e-29, 5.61714366e-11], [5.61714366e-11, -1.0e8]])
    r, c = mx.equilibrate(J)
    assert r[0] == 1.0 and c[0] == 1.0
    step = mx.solve_or_lstsq(J, np.array([0.0, 19.62]))
    np.testing.assert_allclose(step, [0.0, -19.62e-8], atol=1e-15)


def test_nearly_singular_sparse_system_is_treated_as_singular():
    """A KKT matrix whose two constraint rows agree to 1e-15: SuperLU factors it and gave lambda ~ 6e14; the
    1-norm condition estimate sends it to the minimum-norm solution (0.5, 0.5), with a FallbackWarning."""
    n = mx.DENSE_MAX + 100
    G = np.zeros((2, n - 2))
    G[0, 0], G[1, 0] = 1.0, 1.0 + 1e-15
    K = sp.block_array([[sp.identity(n - 2, format="csc"), sp.csc_array(G).T], [sp.csc_array(G), None]],
                       format="csc")
    b = np.zeros(n)
    b[0] = 1.0
    with pytest.warns(lx.FallbackWarning, match="minimum-norm"):
        x = mx.solve_or_lstsq(K, b)
    np.testing.assert_allclose(x[-2:], [0.5, 0.5], atol=1e-6)


def test_ill_conditioned_but_regular_sparse_lu_is_kept_and_flagged():
    """A sparse matrix beyond 1/eps in condition (2x2 blocks [[1, 1], [1, 1 + 5e-16]], 1000 rows: above the
    dense limit) but regular: its LU is backward stable, so it is kept (LSMR had failed on such a system at
    n_p = 5000) and flagged, for the equilibrium to say so."""
    import scipy.sparse as sp

    from linexport.matrices import factorize

    block = np.array([[1.0, 1.0], [1.0, 1.0 + 5e-16]])
    J = sp.block_diag([block] * 500, format="csc")
    F = factorize(J)
    assert not F.singular and F.ill_conditioned
    x = F(J @ np.ones(J.shape[0]))
    assert np.max(np.abs(J @ x - J @ np.ones(J.shape[0]))) < 1e-13  # backward stable
    well = factorize(sp.identity(1000, format="csc") * 2.0)
    assert not well.ill_conditioned


def test_a_rank_decision_on_non_finite_entries_is_an_error():
    """LAPACK's pivoted QR (called directly, without scipy's check) would decide a rank from NaN silently."""
    with pytest.raises(lx.ConvergenceError, match="non-finite"):
        mx.pivoted_qr(np.array([[np.nan, 1.0], [0.0, 1.0]]))
    d, piv = mx.pivoted_qr(np.array([[0.0, 2.0], [0.0, 1.0]]))
    np.testing.assert_allclose(d, [np.sqrt(5.0), 0.0], atol=1e-15)  # |R_11| = the largest column's norm
    assert piv[0] == 1


def test_equilibrate_a_stack_as_each_matrix():
    """The batch's Ruiz scalings of a stack are each matrix's own (the same sweeps, powers of two)."""
    J = rng.standard_normal((3, 5, 5)) * np.logspace(-6, 6, 5)[None, :, None]
    J[2] = 0.0  # a zero matrix: all noise, left unscaled
    r, c = mx.equilibrate(J)
    for k in range(3):
        rk, ck = mx.equilibrate(J[k])
        np.testing.assert_array_equal(r[k], rk)
        np.testing.assert_array_equal(c[k], ck)
    assert np.all(r[2] == 1.0) and np.all(c[2] == 1.0)
