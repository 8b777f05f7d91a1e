"""The eigen engine on pencils with closed-form spectra: every solver, classifier and selection branch.

References: a chain of n unit masses joined by unit springs, fixed to walls at both ends, has the
frequencies 2 sin(j pi / (2 (n + 1))), j = 1..n; pinning its first mass by a constraint x_1 = 0 leaves a
chain of n - 1 masses between walls, 2 sin(j pi / (2 n)).  The penalty form of that constraint
(Section 3.3) has two spurious eigenvalues at the roots of s^2 + 2 xi omega s + omega^2.
"""

import numpy as np
import pytest
import scipy.sparse as sp

import linexport as lx
from linexport import eigen
from linexport.matrices import first_order_pencil, to_dense

N = 30


def chain(n=N, damping=0.0):
    K = sp.diags_array([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], offsets=[-1, 0, 1], format="csc")
    M = sp.identity(n, format="csc")
    return M, damping * K, K, sp.csc_array(np.eye(n)[:, :1])


def free_frequencies(n):
    return 2 * np.sin(np.arange(1, n + 1) * np.pi / (2 * (n + 1)))


def pinned_frequencies(n):
    return 2 * np.sin(np.arange(1, n) * np.pi / (2 * n))


def upper(s):
    return np.sort(s.imag[s.imag > 0])


G1 = sp.csc_array(np.eye(N)[:1])  # the constraint x_1 = 0


@pytest.mark.parametrize("solver", ["qz", "shift-invert"])
def test_ode_pencil(solver):
    M, C, K, F = chain()
    E, A, _ = first_order_pencil(M, C, K, F)
    k = None if solver == "qz" else 4
    spec = lx.eigenpairs(A, E, lx.Classifier.none(2 * N), k, solver=solver)
    ref = free_frequencies(N)[: (N if k is None else k)]
    np.testing.assert_allclose(upper(spec.physical), ref, rtol=1e-12)
    assert spec.solver == solver and spec.criterion == "none" and spec.spurious.size == 0
    assert np.all(np.abs(spec.physical.real) < 1e-12)


@pytest.mark.parametrize("n_physical", [2 * (N - 1), None])
def test_descriptor_pencil_known_and_unknown_count(n_physical):
    """The finite eigenvalues of the constrained (RCS-type) pencil, by count or by the chordal gap."""
    M, C, K, F = chain()
    E, A, _ = first_order_pencil(M, C, K, F, G1)
    spec = lx.eigenpairs(A, E, lx.Classifier.infinite(n_physical, 3))
    np.testing.assert_allclose(upper(spec.physical), pinned_frequencies(N), rtol=1e-11)
    assert spec.criterion == "chordal" and spec.infinite == 3 and spec.separation > 1e8


def test_descriptor_pencil_shift_invert_excludes_infinite():
    M, C, K, F = chain()
    E, A, _ = first_order_pencil(M, C, K, F, G1)
    spec = lx.eigenpairs(A, E, lx.Classifier.infinite(2 * (N - 1), 3), 5)
    assert spec.solver == "shift-invert" and spec.criterion == "shift-invert"
    np.testing.assert_allclose(upper(spec.physical), pinned_frequencies(N)[:5], rtol=1e-11)


@pytest.mark.parametrize("k", [None, 3])
def test_penalty_pencil_velocity_constraint(k):
    alpha, xi, omega = 1e8, 1.0, 10.0
    M, C, K, F = chain()
    GtG = G1.T @ G1
    E, A, _ = first_order_pencil(M + alpha * GtG, C + 2 * alpha * xi * omega * GtG, K + alpha * omega**2 * GtG, F)
    spec = lx.eigenpairs(A, E, lx.Classifier.velocity_constraint(2 * (N - 1), G1, N), k)
    ref = pinned_frequencies(N)[: (N - 1 if k is None else k)]
    np.testing.assert_allclose(upper(spec.physical), ref, rtol=1e-6)  # the penalty error, O(1/alpha)
    assert spec.criterion == "velocity-constraint" and spec.separation > 1e3
    if k is None:
        assert spec.spurious.size == 2
        np.testing.assert_allclose(spec.spurious, -omega, rtol=1e-2)  # double root of s^2 + 20 s + 100


@pytest.mark.parametrize("solver", ["qz", "shift-invert"])
def test_left_and_right_vectors(solver):
    M, C, K, F = chain(damping=0.01)
    E, A, _ = first_order_pencil(M, C, K, F, G1)
    spec = lx.eigenpairs(A, E, lx.Classifier.infinite(2 * (N - 1)), 3, right=True, left=True, solver=solver)
    Ad, Ed = to_dense(A), to_dense(E)
    for j, s in enumerate(spec.physical):
        v, w = spec.right[:, j], spec.left[:, j]
        assert np.linalg.norm(Ad @ v - s * (Ed @ v)) < 1e-10 * np.linalg.norm(v)
        assert np.linalg.norm(w.conj() @ Ad - s * (w.conj() @ Ed)) < 1e-10 * np.linalg.norm(w)


def test_complex_shift_completes_conjugates():
    M, C, K, F = chain()
    E, A, _ = first_order_pencil(M, C, K, F)
    target = free_frequencies(N)[10]
    spec = lx.eigenpairs(A, E, lx.Classifier.none(), 1, sigma=1j * target, solver="shift-invert")
    np.testing.assert_allclose(np.sort(spec.physical.imag), [-target, target], rtol=1e-12)


def test_real_eigenvalues_count_as_modes():
    """An overdamped oscillator has two real eigenvalues: two modes, each one eigenvalue."""
    E, A, _ = first_order_pencil(sp.csc_array([[1.0]]), sp.csc_array([[5.0]]), sp.csc_array([[4.0]]),
                                 sp.csc_array([[1.0]]))
    spec = lx.eigenpairs(A, E, lx.Classifier.none(), 2)
    np.testing.assert_allclose(spec.physical, [-1.0, -4.0], rtol=1e-12)  # s^2 + 5 s + 4 = (s + 1)(s + 4)
    assert eigen.count_modes(spec.physical) == 2
    one = lx.eigenpairs(A, E, lx.Classifier.none(), 1, sigma=-3.9)
    np.testing.assert_allclose(one.physical, [-4.0], rtol=1e-12)


def test_explicit_shift_invert_on_a_tiny_pencil_falls_back_visibly():
    M, C, K, F = chain(n=3)
    E, A, _ = first_order_pencil(M, C, K, F)
    with pytest.warns(lx.FallbackWarning, match="dense QZ was used"):
        spec = lx.eigenpairs(A, E, lx.Classifier.none(), 2, solver="shift-invert")
    assert spec.solver == "qz"
    np.testing.assert_allclose(upper(spec.physical), free_frequencies(3)[:2], rtol=1e-12)


def test_nearest_modes_and_sort_order():
    s = np.array([3j, -3j, -1.0, 1j, -1j, -5.0])
    assert sorted(eigen.nearest_modes(s, 2).tolist()) == [2, 3, 4]  # the pair ±1j and the real -1
    assert eigen.nearest_modes(s, 5) is None  # only four modes
    assert s[eigen.sort_order(s)].tolist() == [-1.0, -1j, 1j, -3j, 3j, -5.0]


def test_finite_mask():
    alpha = np.array([1.0, 2.0, 1.0, 3.0, 1e7])
    beta = np.array([1.0, 1.0, 1e-14, 0.0, 1.0])
    assert eigen.finite_mask(alpha, beta).tolist() == [True, True, False, False, True]
    assert eigen.finite_mask(alpha, beta, 3).tolist() == [True, True, False, False, True]


def test_descriptor_without_a_count_keeps_large_finite_eigenvalues():
    """diag(1, 1, 0) s = diag(-1, -1e7, 1): eigenvalues -1, -1e7 and one infinite (a first-gap rule lost -1e7)."""
    d = lx.descriptor(np.diag([1.0, 1.0, 0.0]), np.diag([-1.0, -1e7, 1.0]), np.ones((3, 1)), np.ones((1, 3)))
    np.testing.assert_allclose(np.sort(d.finite_eigenvalues().real), [-1e7, -1.0], rtol=1e-12)
    assert d.to_statespace().nstates == 2


def test_bad_requests_are_clear_errors():
    M, C, K, F = chain(n=4)
    E, A, _ = first_order_pencil(M, C, K, F)
    cls = lx.Classifier.none()
    with pytest.raises(lx.MethodError, match="solver: expected one of"):
        lx.eigenpairs(A, E, cls, solver="lapack")
    with pytest.raises(lx.MethodError, match="sigma: expected a finite number"):
        lx.eigenpairs(A, E, cls, 1, sigma=float("nan"))
    with pytest.raises(lx.MethodError, match="sigma: expected a number"):
        lx.eigenpairs(A, E, cls, 1, sigma="abc")
    with pytest.raises(lx.MethodError, match="positive number of modes"):
        lx.eigenpairs(A, E, cls, 0)
    with pytest.raises(lx.MethodError, match="pass eigs=k"):
        lx.eigenpairs(A, E, cls, solver="shift-invert")
    with pytest.raises(lx.MethodError, match="5 modes requested, the model has 4"):
        lx.eigenpairs(A, E, cls, 5)
    singular = sp.csc_array(np.diag([1.0, 1.0, 1.0, 0.0]))
    E2, A2, _ = first_order_pencil(singular, C, K, F)
    with pytest.raises(lx.ConvergenceError, match="mass matrix is singular"):
        lx.eigenpairs(A2, E2, cls)
    with pytest.raises(lx.ConvergenceError, match="non-finite"):
        lx.eigenpairs(sp.csc_array(A).multiply(np.inf).tocsc(), E, cls)


def test_symmetric_path_refuses_non_finite_matrices():
    """LAPACK's eigh is called without its own finiteness check: non-finite K or M must not come back as
    NaN eigenvalues but go to the general path, which raises a clear error."""
    from linexport.eigen import symmetric_eigenpairs

    K = np.array([[2.0, np.nan], [np.nan, 1.0]])
    assert symmetric_eigenpairs(K, np.eye(2)) is None
    assert symmetric_eigenpairs(np.eye(2), np.array([[np.inf, 0.0], [0.0, 1.0]])) is None


def test_a_singular_pencil_is_refused_not_solved():
    """A coordinate with no inertia, stiffness or constraint makes det(sE − A) ≡ 0: every method refuses (RCS
    had returned 0, 0, −8.7, 20.2i with bounds of 1e-13 for the slider-crank's ±16.04i)."""
    import casadi as ca

    from linexport.models import slider_crank

    m0 = slider_crank.build()
    g = m0.graph
    z, zd = ca.SX.sym("z", 2), ca.SX.sym("zd", 2)
    mech = lx.mechanism("stray", q=ca.vertcat(g.q, z), qd=ca.vertcat(g.qd, zd), M=ca.diagcat(g.M, ca.SX(2, 2)),
                        f=ca.vertcat(g.f, ca.SX.zeros(2)), phi=g.phi, u=g.u, inputs=m0.inputs, p=g.p,
                        parameters=m0.parameters, t=g.t, coordinates=[*m0.coordinates, "Z_x", "Z_y"],
                        q_guess=[*m0.q_guess, 0.3, 0.3])
    op = lx.static_equilibrium(mech)
    for method in lx.METHODS:
        with pytest.raises(lx.ConvergenceError, match="singular|without inertia"):
            lx.linearize(mech, op, method)
