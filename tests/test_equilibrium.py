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
