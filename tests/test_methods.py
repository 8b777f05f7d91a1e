"""Cross-checks between the methods and between the options of a method."""

import numpy as np
import pytest

import linexport as lx
from mechanisms import swinging_bar, swinging_bar_state
from models import fourbar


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
    moving = lx.operating_point(mech, op.q)  # the same state, taken through the general path
    object.__setattr__(moving, "static", False)
    general = lx.linearize(mech, moving, "mcs", independent=("phi",))
    for a, b in ((static.K, general.K), (static.C, general.C), (static.M, general.M), (static.F, general.F)):
        np.testing.assert_allclose(a.toarray(), b.toarray(), rtol=1e-9, atol=1e-9)


def test_rcs_general_formula_at_rest_equals_eq17(fb):
    mech, op = fb
    moving = lx.operating_point(mech, op.q)
    object.__setattr__(moving, "static", False)
    a = lx.linearize(mech, op, "rcs", eigs=None)
    b = lx.linearize(mech, moving, "rcs", eigs=None)
    np.testing.assert_allclose(a.K.toarray(), b.K.toarray(), atol=1e-8)


def test_ucs_general_formula_at_rest_equals_eq18(fb):
    mech, op = fb
    a = lx.linearize(mech, op, "ucs", eigs=None)
    pen = a.operating_point
    object.__setattr__(pen, "static", False)  # same point through Eq. 15
    try:
        b = lx.linearize(mech, pen, "ucs", eigs=None)
    finally:
        object.__setattr__(pen, "static", True)
    for x, y in ((a.K, b.K), (a.C, b.C), (a.M, b.M)):
        np.testing.assert_allclose(x.toarray(), y.toarray(), rtol=1e-9, atol=1e-6 * abs(x).max())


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
    assert lin.options["alpha"] == 1e6 and lin.options["xi"] == 1.0 and lin.options["omega"] == 10.0
    assert lin.operating_point.kind == "penalty"
    assert set(lin.times) >= {"terms", "eigen", "equilibrium"}
    assert lin.parameters["N"] == mech.structure["N"]


def test_parameter_change_reuses_the_graph():
    """One graph serves every parameter value: with_parameters shares the compiled functions."""
    base = fourbar.build(N=1)
    lx.linearize(base, lx.static_equilibrium(base), "rcs")
    singular = base.with_parameters(k=0.0, gx=9.81, gy=0.0)
    assert singular.graph is base.graph
    built = set(base.graph.functions)
    op = lx.static_equilibrium(singular, fourbar.configuration(1, 0.2))
    s = lx.linearize(singular, op, "rcs").eigenvalues()
    assert set(base.graph.functions) == built  # nothing rebuilt
    assert sorted(np.round(s.imag[s.imag > 0], 4)) == [3.4310, 4.4294]  # Section 5.1


def test_static_point_skips_the_general_terms():
    """At rest only the Eq. 16-18 terms are built and evaluated (no Eq. 5/15 functions)."""
    mech = fourbar.build(N=3)
    op = lx.static_equilibrium(mech)
    for method in ("mcs", "rcs", "ucs"):
        lx.linearize(mech, op, method)
    kinds = {key[0] for key in mech.graph.functions}
    assert kinds == {"first_order"}
