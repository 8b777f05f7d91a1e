"""The sparse paths of large models: LU orderings, left eigenvectors from the right solution's factorization,
rank certificates from the Gram matrix's extreme eigenvalues.  References are closed forms (a diagonal
pencil, matrices of known singular values) and backward-error bounds of a few hundred ulps."""

import numpy as np
import pytest
import scipy.sparse as sp

from linexport import eigen, matrices

EPS = np.finfo(float).eps


def laplacian(n: int) -> sp.csc_array:
    return sp.csc_array(sp.diags_array([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], offsets=[-1, 0, 1]))


@pytest.mark.parametrize("retry", [False, True])
def test_sparse_lu_solves_to_a_few_ulps_on_either_ordering(retry, monkeypatch):
    """COLAMD with partial pivoting, and (FILL_RETRY forced to 0) SuperLU's symmetric mode: both backward
    stable here, backward error below 100 ulps of |A||x|."""
    if retry:
        monkeypatch.setattr(matrices, "FILL_RETRY", 0.0)
    n = 3000
    rng = np.random.default_rng(0)
    A = sp.csc_array(laplacian(n) + sp.random_array((n, n), density=2e-3, random_state=rng) * 1e-2)
    lu = matrices.sparse_lu(A)
    b = rng.standard_normal(n)
    x = lu.solve(b)
    backward = np.max(np.abs(A @ x - b) / (abs(A) @ np.abs(x) + np.abs(b)))
    assert backward <= 100 * EPS


def test_left_eigenvectors_come_from_the_same_factorization(monkeypatch):
    """A diagonal pencil with a known spectrum behind a random similarity: the shift-invert solution's left
    eigenvectors (ARPACK on (A − σE)⁻ᴴEᴴ with the right solution's own LU, no second factorization) satisfy
    wᴴ(A − sE) = 0 to rounding."""
    n = 1200
    rng = np.random.default_rng(1)
    d = np.concatenate([np.arange(1.0, 11.0), 50 + rng.random(n - 10) * 100])
    S = sp.csc_array(sp.eye_array(n) + sp.random_array((n, n), density=3.0 / n, random_state=rng) * 0.1)
    A = sp.csc_array(S @ sp.diags_array(d))
    E = S
    calls = {"lu": 0}
    real = matrices.sparse_lu

    def counted(M):
        calls["lu"] += 1
        return real(M)

    monkeypatch.setattr(eigen, "sparse_lu", counted)
    spec = eigen.eigenpairs(A, E, eigen.Classifier.none(), 5, 0.0, right=True, left=True,
                            solver="shift-invert")
    assert calls["lu"] == 1
    np.testing.assert_allclose(np.sort(spec.physical.real), np.arange(1.0, 6.0), rtol=1e-10)
    for s, w in zip(spec.physical, spec.left.T):
        r = np.conj(w) @ (A - s * E)
        assert np.linalg.norm(r) <= 1e-9 * np.linalg.norm(w) * (sp.linalg.norm(A) + abs(s) * sp.linalg.norm(E))


def test_the_gram_rank_certificate():
    """σ(G) known: G = diag(σ) Q (Q orthonormal rows); full rank iff σ_min > rank_tol σ_max, undecided
    (None) within the Gram matrix's rounding of the threshold."""
    m, n = 400, 900
    rng = np.random.default_rng(2)
    Q = np.linalg.qr(rng.standard_normal((n, m)))[0].T  # m orthonormal rows
    G = sp.csr_array(np.geomspace(1.0, 1e-3, m)[:, None] * Q)
    assert matrices.sparse_full_row_rank(G, 1e-6) is True
    assert matrices.sparse_full_row_rank(G, 0.1) is False  # σ_min = 1e-3 < 0.1 σ_max, decisively
    # σ_min = 1e-12: its square is below the Gram matrix's rounding (2(m + n) eps ‖G‖_F² = 8e-12), so the
    # criterion cannot tell; the callers then decide by sparse pivoting
    deficient = sp.csr_array(np.geomspace(1.0, 1e-12, m)[:, None] * Q)
    assert matrices.sparse_full_row_rank(deficient, 1e-6) is None


def normwise_backward_error(A, x, b) -> float:
    return float(np.max(np.abs(A @ x - b)) / (abs(A).sum(axis=1).max() * np.max(np.abs(x)) + np.max(np.abs(b))))


def arrow_saddle(n: int, m: int, rng) -> sp.csc_array:
    """[[K, b, Gᵀ], [bᵀ, d, 0], [G, 0, 0]]: a banded stiffness, one dense border line (a floating frame's
    coupling to every elastic coordinate) and m constraint rows with a zero diagonal block."""
    K = laplacian(n) * 1e4 + sp.diags_array(rng.random(n))
    b = sp.csc_array(rng.standard_normal((n, 1)))
    G = sp.csc_array(sp.random_array((m, n), density=3.0 / n, random_state=rng) + sp.eye_array(m, n))
    return sp.csc_array(sp.block_array([[K, b, G.T], [b.T, sp.csc_array([[float(n)]]), None], [G, None, None]]))


def test_an_arrow_saddle_point_is_factored_matched_without_fill():
    """A zero-diagonal saddle point with a dense line: the matched, minimum-degree LU (dense lines last)
    keeps the fill within FILL_RETRY times the non-zeros and solves both ways with a normwise backward error
    within PROBE_ULPS_LU ulps (what sparse_lu demands of it on its probe: threshold pivoting is backward
    stable up to its growth factor, not componentwise)."""
    rng = np.random.default_rng(4)
    A = arrow_saddle(5000, 20, rng)
    lu = matrices.sparse_lu(A)
    assert isinstance(lu, matrices.MatchedLU)
    assert lu.L.nnz + lu.U.nnz <= matrices.FILL_RETRY * A.nnz
    b = rng.standard_normal(A.shape[0])
    for trans, op in (("N", A), ("T", A.T)):
        assert normwise_backward_error(op, lu.solve(b, trans=trans), b) <= matrices.PROBE_ULPS_LU * EPS


def test_a_matched_order_serves_a_matrix_of_the_same_pattern():
    """``like``: the second matrix (other values, same pattern: a Newton iteration's) takes the first one's
    matching and order, and is solved as accurately."""
    rng = np.random.default_rng(6)
    A1 = arrow_saddle(3000, 10, rng)
    A2 = A1.copy()
    A2.data = A2.data * (1 + 0.1 * rng.random(A2.nnz))
    first = matrices.sparse_lu(A1)
    second = matrices.sparse_lu(A2, like=first)
    assert second.order[1] is first.order[1]
    b = rng.standard_normal(A2.shape[0])
    assert normwise_backward_error(A2, second.solve(b), b) <= matrices.PROBE_ULPS_LU * EPS


def second_order(n: int, m: int, symmetric: bool, rng):
    """(M, C, K, G) of a chain of masses and springs (K banded), light damping, m constraints; with
    ``symmetric`` False a follower-force-like asymmetric term in K."""
    M = sp.csc_array(sp.diags_array(1 + rng.random(n)))
    K = laplacian(n) * 50.0
    if not symmetric:
        K = sp.csc_array(K + sp.diags_array(5.0 * np.ones(n - 1), offsets=1))
    C = sp.csc_array(0.01 * K if symmetric else 0.01 * laplacian(n))
    G = sp.csc_array(sp.eye_array(m, n))
    return M, C, K, G


@pytest.mark.parametrize("symmetric", [True, False])
def test_left_eigenvectors_of_a_symmetric_second_order_pencil_come_from_the_right_ones(symmetric, monkeypatch):
    """w = conj([C q + M p; q; λ]) for v = [q; p; λ] where M, C, K are symmetric: no adjoint solution;
    where K is not, the adjoint solution with the same LU.  Either way wᴴ(A − sE) = 0 to rounding."""
    rng = np.random.default_rng(7)
    M, C, K, G = second_order(1000, 3, symmetric, rng)
    E, A, _ = matrices.first_order_pencil(M, C, K, sp.csc_array((1000, 1)), G)
    calls = {"adjoint": 0}
    real = eigen._left_from_factor

    def counted(*args, **kwargs):
        calls["adjoint"] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(eigen, "_left_from_factor", counted)
    spec = eigen.eigenpairs(A, E, eigen.Classifier.infinite(2 * 997, 9), 3, 0.0, right=True, left=True,
                            solver="shift-invert", left_of=eigen.second_order_left(M, C, K, constrained=True))
    assert calls["adjoint"] == (0 if symmetric else 1)
    scale = sp.linalg.norm(A, 1) + np.abs(spec.physical) * sp.linalg.norm(E, 1)
    for s, w, sc in zip(spec.physical, spec.left.T, scale):
        assert np.linalg.norm(np.conj(w) @ (A - s * E), np.inf) <= 1e-10 * sc * np.linalg.norm(w, np.inf)


def test_the_split_jacobian_is_casadis_on_an_unsymmetric_pattern():
    """terms.jacobian (dense rows in reverse mode, dense columns forward, the rest by a column colouring)
    equals CasADi's plain Jacobian where the sparse rest is not structurally symmetric (a colouring of its
    rows instead of its columns once summed entries of one row)."""
    import casadi as ca

    from linexport import terms

    n = 200
    x = ca.MX.sym("x", n)
    chain = ca.vertcat(*[x[i] ** 2 * x[i + 1] + 3 * x[i] for i in range(n - 1)], x[n - 1])  # upper bidiagonal
    dense_row = ca.sum1(ca.sin(x))
    expr = ca.vertcat(chain[: n - 1] + x[0] * ca.cos(x[n - 1]), dense_row)  # a dense column 0 and a dense row
    J, J0 = terms.jacobian(expr, x), ca.jacobian(expr, x)
    f = ca.Function("f", [x], [J, J0])
    a, b = (np.array(ca.densify(v)) for v in f(np.random.default_rng(8).standard_normal(n)))
    assert np.max(np.abs(a - b)) <= 1e-14 * np.max(np.abs(b))
