"""Static equilibrium (constrained and penalty) and given operating points."""

import casadi as ca
import numpy as np
import pytest

import linexport as lx
from mechanisms import swinging_bar, swinging_bar_state
from linexport.models import fourbar


def test_reports_residual_rank_iterations():
    mech = fourbar.build(N=5)
    op = lx.static_equilibrium(mech)
    assert op.kind == "constrained" and op.static
    assert op.residual < 1e-10 and 0 < op.iterations < 20
    assert op.constraint_rank == mech.m
    assert not op.q.flags.writeable  # frozen result


def test_guess_selects_the_upright_unstable_equilibrium():
    """From phi = 1 rad Newton finds phi = pi/2 (springs at natural length), which is unstable.

    Closed form: V'' = -g m l (3N+1)/2 + N k (dL/dphi)^2 with (dL/dphi)^2 = l^2/2, I = m l^2 (2/3 + 1),
    so s = sqrt((19.62 - 12.5) / (5/3)) for N = 1.
    """
    mech = fourbar.build(N=1)
    op = lx.static_equilibrium(mech, {"phi": 1.0, "xB0": 0.5, "yB0": 0.8, "xB1": 1.5, "yB1": 0.8})
    assert op.residual < 1e-10
    assert op.q[mech.index("phi")] == pytest.approx(np.pi / 2, abs=1e-10)
    s = lx.linearize(mech, op, "rcs").eigenvalues()
    assert np.max(s.real) == pytest.approx(np.sqrt((9.81 * 2 - 25 / 2) / (5 / 3)), rel=1e-10)


def test_unsatisfiable_constraints_raise():
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    mech = lx.mechanism("impossible", q=q, qd=qd, M=ca.SX.eye(2), f=ca.vertcat(0, -1),
                        phi=ca.vertcat(q[0] ** 2 + 1.0), coordinates=["a", "b"], q_guess=[0.5, 0.0])
    with pytest.raises(lx.ConvergenceError, match="residual"):
        lx.static_equilibrium(mech)


def test_non_convergence_names_residual():
    mech = fourbar.build(N=3)
    with pytest.raises(lx.ConvergenceError, match=r"no convergence in 1 iterations, residual \d"):
        lx.static_equilibrium(mech, fourbar.configuration(3, 1.0), max_iter=1)


def test_penalty_equilibrium_violation_scales_with_alpha():
    """Eq. 12 at rest: Phi = lambda / (alpha omega^2) to first order, so the violation falls as 1/alpha."""
    mech = fourbar.build(N=2)
    op = lx.static_equilibrium(mech)
    viol = []
    for alpha in (1e5, 1e6):
        k = alpha * 100.0 * np.ones(mech.m)
        pen = lx.penalty_equilibrium(mech, op, alpha=alpha * np.ones(mech.m), omega=10.0)
        T = lx.terms.first_order_terms(mech, pen.q, np.zeros(mech.n), pen.u, 0.0, np.zeros(mech.m))
        # rounding floor of f - Phi_q^T (alpha omega^2 Phi): eps * alpha omega^2 * |Phi_q| |q| ~ 1e-7
        assert pen.kind == "penalty" and pen.residuals["force"] < 1e-6
        np.testing.assert_allclose(T.phi, op.lam / k, rtol=1e-3, atol=1e-14)
        viol.append(np.abs(T.phi).max())
    assert viol[0] / viol[1] == pytest.approx(10.0, rel=1e-3)


def test_operating_point_moving_state_is_consistent():
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    op = lx.operating_point(mech, q, qd, u=[0.1], t=t)
    assert not op.static and op.kind == "state"
    assert op.residuals["force"] < 1e-10
    _, _, gamma = lx.terms.constraint_rates(mech, q, qd, t)
    T = lx.terms.first_order_terms(mech, q, qd, op.u, t, op.lam)
    np.testing.assert_allclose(T.phi_q @ op.qdd, gamma, atol=1e-10)


def test_operating_point_rejects_inconsistent_state():
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    with pytest.raises(lx.OperatingPointError, match="violates the constraints"):
        lx.operating_point(mech, q + 0.1, qd, t=t)
    with pytest.raises(lx.OperatingPointError, match="velocity constraints"):
        lx.operating_point(mech, q, qd + 0.1, t=t)
    with pytest.raises(lx.OperatingPointError, match="expected 3"):
        lx.operating_point(mech, q[:2])


def test_operating_point_must_match_parameters():
    mech = fourbar.build(N=1)
    op = lx.static_equilibrium(mech)
    with pytest.raises(lx.OperatingPointError, match="other parameter values"):
        lx.linearize(mech.with_parameters(k=30.0), op, "rcs")


# The penalty equilibrium over the grid: alpha 1e2..1e12, xi 0.1..10, omega 1..1e3 (xi does not enter
# the static equations, Eq. 12 at rest, but it is part of the options a user sets).  Each point converges, or
# fails with the documented message naming the cause.
ALPHAS, OMEGAS, XIS = (1e2, 1e4, 1e6, 1e7, 1e8, 1e10, 1e12), (1.0, 10.0, 1e3), (0.1, 1.0, 10.0)
CAUSES = ("raise alpha or omega", "lower alpha or omega")


def penalty_case(mech, op, alpha, xi, omega):
    try:
        lin = lx.linearize(mech, op, "ucs", eigs=None, alpha=alpha, xi=xi, omega=omega)
    except lx.ConvergenceError as exc:
        assert any(cause in str(exc) for cause in CAUSES), str(exc)
        return None
    pen = lin.operating_point
    T = lx.terms.first_order_terms(mech, pen.q, np.zeros(mech.n), pen.u, 0.0, np.zeros(mech.m))
    # at the penalty equilibrium f = Phi_q^T (alpha omega^2 Phi), to its tolerance plus the rounding floor
    res = T.f - T.phi_q.T @ (alpha * omega**2 * T.phi)
    J = T.f_q - T.H - alpha * omega**2 * (T.phi_q.T @ T.phi_q)
    floor = lx.equilibrium.rounding_floor(J, pen.q)
    assert np.all(np.abs(res) <= 1e-11 * np.abs(T.f).max() + 4 * floor + 1e-14)
    return pen


@pytest.fixture(scope="module")
def gallery_points():
    from linexport.models import flexible_pendulum

    out = {}
    for key, mech in (("fourbar", fourbar.build(N=1)), ("fourbar N=5", fourbar.build(N=5)),
                      ("fourbar N=20 c=1", fourbar.build(N=20, c=1.0)), ("pendulum", flexible_pendulum.build(n_p=10))):
        out[key] = (mech, lx.static_equilibrium(mech))
    return out


@pytest.mark.parametrize("alpha, xi, omega", [(1e2, 0.1, 1.0), (1e7, 1.0, 10.0), (1e7, 1.0, 20.0), (1e12, 10.0, 1e3),
                                              (1e12, 0.1, 1.0), (1e2, 10.0, 1e3)])
def test_penalty_equilibrium_grid_corners(gallery_points, alpha, xi, omega):
    for key, (mech, op) in gallery_points.items():
        penalty_case(mech, op, alpha, xi, omega)


def test_readme_quick_start_penalty_converges(gallery_points):
    """The README's Quick start (N = 5, alpha = 1e7) used to fail in the line search at the rounding floor."""
    mech, op = gallery_points["fourbar N=5"]
    pen = penalty_case(mech, op, 1e7, 1.0, 10.0)
    assert pen is not None and pen.kind == "penalty"


def test_soft_penalty_names_the_cause(gallery_points):
    """alpha omega^2 = 100 on the N = 5 four-bar: the leaning branch of penalty equilibria ends in a fold near
    alpha omega^2 = 140 (found by fine continuation), so no nearby equilibrium exists and the error says so."""
    mech, op = gallery_points["fourbar N=5"]
    with pytest.raises(lx.ConvergenceError, match="raise alpha or omega"):
        lx.penalty_equilibrium(mech, op, alpha=100.0, omega=1.0)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", ALPHAS)
def test_penalty_equilibrium_full_grid(gallery_points, alpha):
    from linexport.models import flexible_pendulum

    points = dict(gallery_points)
    for N in (10, 15):
        m = fourbar.build(N=N)
        points[f"fourbar N={N}"] = (m, lx.static_equilibrium(m))
    m = flexible_pendulum.build(n_p=50)
    points["pendulum n_p=50"] = (m, lx.static_equilibrium(m))
    for key, (mech, op) in points.items():
        for xi in XIS:
            for omega in OMEGAS:
                pen = penalty_case(mech, op, alpha, xi, omega)
                # measured: only penalties softer than alpha omega^2 = 1e6 fail (with the documented cause)
                assert pen is not None or alpha * omega**2 < 1e6, (key, alpha, xi, omega)


def test_singular_guess_gets_a_hint():
    """A pendulum guessed at its pivot: Phi_q = 0 there, the Newton step is zero, and the error says why."""
    import casadi as ca

    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    mech = lx.mechanism("pendulum", q=q, qd=qd, M=ca.SX.eye(2), f=[0, -9.81], phi=[q[0] ** 2 + q[1] ** 2 - 1],
                        coordinates=["x", "y"], q_guess=[0.0, 0.0])
    with pytest.raises(lx.ConvergenceError, match="Newton matrix is singular there.*try another guess"):
        lx.static_equilibrium(mech)
    assert lx.static_equilibrium(mech, [0.1, -0.5]).q[1] == pytest.approx(-1.0, abs=1e-12)


def test_constraints_as_lists_and_none():
    import casadi as ca

    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    free = lx.mechanism("free", q=q, qd=qd, M=ca.SX.eye(2), f=[-q[0], -4 * q[1]], phi=None, coordinates=["a", "b"],
                        q_guess=[0.1, 0.1])
    assert free.m == 0
    s = lx.linearize(free, None, "mcs").eigenvalues()
    np.testing.assert_allclose(np.sort(s.imag), [-2, -1, 1, 2], atol=1e-14)  # s^2 = -1 and s^2 = -4
