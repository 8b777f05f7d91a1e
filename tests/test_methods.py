"""Cross-checks between the methods and between the options of a method."""

import numpy as np
import pytest

import linexport as lx
from linexport.matrices import to_dense
from closed_forms import fourbar as closed_form
from mechanisms import swinging_bar, swinging_bar_state
from linexport.models import fourbar


def rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(a))


@pytest.fixture(scope="module", params=[(1, 0.0), (4, 1.0)])
def fb(request):
    N, c = request.param
    mech = fourbar.build(N=N, c=c)
    return mech, lx.static_equilibrium(mech)


@pytest.mark.parametrize("options", [{}, {"independent": ("phi",)}, {"basis": "nullspace"}])
def test_mcs_options_agree_with_rcs(fb, options):
    mech, op = fb
    ref = lx.linearize(mech, op, "rcs").eigenvalues()
    lin = lx.linearize(mech, op, "mcs", **options)
    assert lin.residuals["projection"] < 1e-12
    assert rel(ref, lin.eigenvalues()) < 1e-10


def test_static_formula_equals_general_formula(fb):
    """At rest, Eq. 16 (K_r = R^T (H - f_q) R) and the full Eq. 5 (AD of H1) give the same matrices."""
    mech, op = fb
    static = lx.linearize(mech, op, "mcs", independent=("phi",))
    general = lx.linearize(mech, op, "mcs", independent=("phi",), formulas="general")
    assert "projected" in {key[0] for key in mech.graph.functions}  # the general function was built
    for a, b in ((static.K, general.K), (static.C, general.C), (static.M, general.M), (static.F, general.F)):
        np.testing.assert_allclose(to_dense(a), to_dense(b), rtol=1e-9, atol=1e-9)


def test_rcs_general_formula_at_rest_equals_eq17(fb):
    mech, op = fb
    a = lx.linearize(mech, op, "rcs", eigs=None)
    b = lx.linearize(mech, op, "rcs", eigs=None, formulas="general")
    np.testing.assert_allclose(to_dense(a.K), to_dense(b.K), atol=1e-8)


def test_ucs_general_formula_at_rest_equals_eq18(fb):
    mech, op = fb
    a = lx.linearize(mech, op, "ucs", eigs=None)
    b = lx.linearize(mech, a.operating_point, "ucs", eigs=None, formulas="general")  # same point, Eq. 15
    for x, y in ((a.K, b.K), (a.C, b.C), (a.M, b.M)):
        np.testing.assert_allclose(to_dense(x), to_dense(y), rtol=1e-9, atol=1e-6 * abs(x).max())


def test_ucs_error_falls_as_one_over_alpha(fb):
    """The penalty error depends on alpha (Section 5.1); here it is O(1/alpha), below 3e-6 at 1e6."""
    mech, op = fb
    exact = lx.linearize(mech, op, "mcs").eigenvalues()
    err = [np.max(np.abs(lx.linearize(mech, op, "ucs", alpha=a).eigenvalues() - exact)) for a in (1e4, 1e5, 1e6)]
    assert 8 < err[0] / err[1] < 12 and 8 < err[1] / err[2] < 12
    assert err[2] < 3e-6


def test_spurious_counts(fb):
    mech, op = fb
    rcs = lx.linearize(mech, op, "rcs")
    ucs = lx.linearize(mech, op, "ucs")
    assert rcs.spectrum.infinite == 3 * mech.m and rcs.spectrum.spurious.size == 0
    # the rejected pairs are infinite to working precision: a gap of many orders in |beta|/hypot(alpha, beta)
    assert ucs.spectrum.spurious.size == 2 * mech.m
    assert rcs.spectrum.separation > 1e3 and ucs.spectrum.separation > 1e3
    # UCS spurious eigenvalues are those of the constraint stabilisation, s^2 + 2 xi omega s + omega^2 = 0
    np.testing.assert_allclose(ucs.spectrum.spurious, -10.0, atol=0.5)


@pytest.mark.parametrize("method", ["mcs", "rcs", "ucs"])
def test_moving_operating_point_accepted(method):
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    op = lx.operating_point(mech, q, qd, u=[0.2], t=t)
    lin = lx.linearize(mech, op, method, **({"independent": ("y", "th")} if method == "mcs" else {}))
    assert lin.dof == 2 and lin.eigenvalues().size == 4
    assert np.all(np.isfinite(lin.eigenvalues()))


def test_nullspace_refused_at_moving_point():
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    op = lx.operating_point(mech, q, qd, t=t)
    with pytest.raises(lx.MethodError, match="static operating points only"):
        lx.linearize(mech, op, "mcs", basis="nullspace")


def test_result_is_frozen_and_complete(fb):
    mech, op = fb
    lin = lx.linearize(mech, op, "ucs")
    with pytest.raises(AttributeError):
        lin.method = "mcs"
    # alpha="auto": 1e7 max|M| / max|Phi_q|^2 at the operating point (M: the couplers' 2m/3, Phi_q: 2 l)
    T = lx.terms.first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam)
    assert lin.options["alpha"] == pytest.approx(1e7 * abs(T.M).max() / abs(T.phi_q).max() ** 2, rel=1e-12)
    assert lin.options["xi"] == 1.0 and lin.options["omega"] == 10.0
    assert lin.operating_point.kind == "penalty"
    assert set(lin.times) >= {"terms", "eigen", "penalty_equilibrium"}
    assert lin.parameters["N"] == mech.structure["N"]


def test_parameter_change_reuses_the_graph():
    """One graph serves every parameter value: with_parameters shares the compiled functions."""
    base = fourbar.build(N=1)
    lx.linearize(base, lx.static_equilibrium(base), "rcs")
    tilted = base.with_parameters(k=0.0, gx=9.81, gy=1e-3)  # near Section 5.1's case: the same paths
    lx.linearize(tilted, lx.static_equilibrium(tilted, fourbar.configuration(1, 0.2)), "rcs")
    singular = base.with_parameters(k=0.0, gx=9.81, gy=0.0)
    assert singular.graph is base.graph
    built = set(base.graph.functions)
    op = lx.static_equilibrium(singular, fourbar.configuration(1, 0.2))
    s = lx.linearize(singular, op, "rcs").eigenvalues()
    assert set(base.graph.functions) == built  # nothing rebuilt for other parameter values
    assert sorted(np.round(s.imag[s.imag > 0], 4)) == [3.4310, 4.4294]  # Section 5.1


def test_static_point_skips_the_general_terms():
    """At rest only the Eq. 16-18 terms are built and evaluated (no Eq. 5/15 functions)."""
    mech = fourbar.build(N=3)
    op = lx.static_equilibrium(mech)
    for method in ("mcs", "rcs", "ucs"):
        lx.linearize(mech, op, method)
    kinds = {key[0] for graph in (mech.graph, mech.graph.at_rest()) for key in graph.functions}
    assert "first_order" in kinds and not kinds & {"penalty", "projected", "mass_acceleration"}
    # the assembled four-bar's static terms: the at-rest variant (its elements' velocity terms left out)
    assert mech.derivatives == "elements" and ("first_order",) in mech.graph.at_rest().functions


@pytest.mark.parametrize("scale", [{"mass": 1e-4, "k": 25e-4}, {"mass": 1e4, "k": 25e4},
                                   {"l": 1e-3, "l0": 1.4142135623730951e-3, "k": 25e3},
                                   {"l": 1e3, "l0": 1414.2135623730951, "k": 25e-3}])
def test_bad_scaling(scale):
    """Units must not matter: scaling mass and k together leaves phi0 and s1 unchanged; scaling lengths
    by l with k ~ 1/l leaves phi0 and scales s1 by 1/sqrt(l) (dimensional analysis, Table 1 N = 5)."""
    mech = fourbar.build(N=5, **scale)
    op = lx.static_equilibrium(mech)
    phi0, roots = closed_form(5)  # unit scales
    assert op.q[mech.index("phi")] == pytest.approx(phi0, abs=1e-9)
    for method in ("mcs", "rcs"):
        s = lx.linearize(mech, op, method).eigenvalues()
        assert np.max(s.imag) * np.sqrt(scale.get("l", 1.0)) == pytest.approx(np.max(roots.imag), rel=1e-9)


def test_time_dependent_constraints_have_no_static_equilibrium():
    mech = swinging_bar()
    with pytest.raises(lx.OperatingPointError, match="constraints move"):
        lx.static_equilibrium(mech, t=0.4)


def test_moving_point_is_flagged():
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    lin = lx.linearize(mech, lx.operating_point(mech, q, qd, t=t), "rcs")
    assert "moving-point" in [n.kind for n in lin.notes]


def test_massless_independent_coordinate_is_an_error():
    """phi has no inertia: M_r is singular if phi is the only independent coordinate of a massless linkage."""
    import casadi as ca

    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    mech = lx.mechanism("massless", q=q, qd=qd, M=ca.diag(ca.vertcat(1.0, 0.0)), f=-q, phi=ca.SX(0, 1),
                        coordinates=["a", "b"], q_guess=[0.1, 0.1])
    op = lx.static_equilibrium(mech)
    with pytest.raises(lx.ConvergenceError, match="mass matrix is singular"):
        lx.linearize(mech, op, "mcs")


def test_over_stiff_penalty_is_flagged():
    mech = fourbar.build(N=2, l=1e3, l0=1414.2135623730951, k=25e-3)
    op = lx.static_equilibrium(mech)
    with pytest.warns(lx.AccuracyWarning, match="penalty mass"):
        lin = lx.linearize(mech, op, "ucs", alpha=1e6)
    assert "penalty-mass" in [n.kind for n in lin.notes]


def test_mcs_velocity_output_at_a_moving_point():
    """The output map of MCS at a moving point: dq'/dz at fixed z' enters (yd = y' of the swinging bar, whose
    y follows x on the moving circle), checked against central differences of the closed-form velocity."""
    import math

    from mechanisms import A, RADIUS, W

    mech = swinging_bar()
    mech = mech.with_outputs({"yd": mech.symbols.qd[1]})
    q, qd, t = swinging_bar_state()
    lin = lx.linearize(mech, lx.operating_point(mech, q, qd, t=t), "mcs", independent=("x", "th"))

    def yd(x, xd):  # the velocity constraint of (x - A sin Wt)^2 + y^2 = R^2 solved for y', y < 0
        xc = A * math.sin(W * t)
        y = -math.sqrt(RADIUS**2 - (x - xc) ** 2)
        return -(x - xc) * (xd - A * W * math.cos(W * t)) / y

    h = 1e-6
    C = lin.output_map([mech.outputs.index("yd")])[0]  # states x, th, x_dot, th_dot
    assert C[0] == pytest.approx((yd(q[0] + h, qd[0]) - yd(q[0] - h, qd[0])) / (2 * h), rel=1e-7)
    assert C[2] == pytest.approx((yd(q[0], qd[0] + h) - yd(q[0], qd[0] - h)) / (2 * h), rel=1e-7)
    assert C[1] == 0.0 and C[3] == 0.0


def test_ucs_general_formulas_at_rest_use_the_penalty_equilibrium():
    """formulas='general' changes the formulas, not the point: UCS still moves to its penalty equilibrium."""
    mech = fourbar.build(N=5)
    op = lx.static_equilibrium(mech)
    a = lx.linearize(mech, op, "ucs").eigenvalues()
    b = lx.linearize(mech, op, "ucs", formulas="general").eigenvalues()
    np.testing.assert_allclose(b, a, rtol=1e-7)  # the penalty terms magnify rounding by alpha omega^2 = 1e8


def test_penalty_point_of_other_parameters_is_refused():
    mech = fourbar.build(N=2)
    op = lx.static_equilibrium(mech)
    pen = lx.penalty_equilibrium(mech, op, alpha=1e4, omega=10.0)
    with pytest.raises(lx.MethodError, match="penalty equilibrium of other penalty parameters"):
        lx.linearize(mech, pen, "ucs", alpha=1e6)
    assert lx.linearize(mech, pen, "ucs", alpha=1e4).operating_point is pen


def test_ucs_away_from_equilibrium_keeps_the_geometric_stiffness():
    """At rest 0.2 rad from equilibrium (accelerating), UCS linearizes its own ODE at its own acceleration: the
    penalty forces then carry the multipliers (they vanished with the constrained acceleration, and UCS gave
    3.35 rad/s against 2.725).  The frozen-time frequencies of the formulations still differ by O(q''), here
    0.7 %, and do not depend on alpha."""
    mech = fourbar.build(N=1)
    phi0 = lx.static_equilibrium(mech).q[-1]
    st = lx.operating_point(mech, fourbar.configuration(1, phi0 + 0.2))
    ref = np.abs(lx.linearize(mech, st, "rcs").eigenvalues())
    s = [np.abs(lx.linearize(mech, st, "ucs", alpha=a).eigenvalues()) for a in (1e6, 1e8)]
    np.testing.assert_allclose(s[0], ref, rtol=1e-2)
    np.testing.assert_allclose(s[1], s[0], rtol=1e-5)
