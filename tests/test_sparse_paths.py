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
