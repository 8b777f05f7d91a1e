"""Error bounds on every eigenvalue, validated against truth.

Truth: the closed form of the four-bar (tests/closed_forms.py, mpmath at 40 digits) and the chain pencils of
test_eigen.  The bound must cover the true error in every case, and stay within a few orders of it.
"""

import numpy as np
import pytest

import linexport as lx
from closed_forms import fourbar as closed_form
from rounding import rounding_floor
from linexport.models import fourbar

pytestmark = pytest.mark.uses_bounds


def errors(lin, exact):
    return np.array([np.min(np.abs(exact - s)) for s in lin.eigenvalues()])


@pytest.mark.parametrize("N", [1, 5, 20])
@pytest.mark.parametrize("c", [0.0, 1.0])
@pytest.mark.parametrize("method", ["mcs", "rcs", "ucs"])
def test_bounds_cover_the_closed_form(N, c, method):
    mech = fourbar.build(N=N, c=c)
    op = lx.static_equilibrium(mech)
    lin = lx.linearize(mech, op, method)
    err, bound = errors(lin, closed_form(N, c=c)[1]), lin.eigenvalue_bounds
    assert bound.shape == lin.eigenvalues().shape
    assert np.all(err <= bound)
    # not vacuous: within 150x of the truth (the paper cases' measure), the truth taken as at least the
    # rounding floor (tests/rounding.py: one ulp of every pencil entry, propagated), which no kernel is
    # promised to beat; measured 26-102x for MCS and RCS, 12-18x for UCS
    assert np.all(bound <= 150 * np.maximum(err, rounding_floor(lin)))


def test_equilibrium_is_polished_to_double_precision():
    for N in (1, 5, 20):
        mech = fourbar.build(N=N)
        op = lx.static_equilibrium(mech)
        assert abs(op.q[mech.index("phi")] - closed_form(N)[0]) < 1e-14
        assert np.max(np.abs(op.correction)) < 1e-13


@pytest.mark.parametrize("t", [1e-5, 1e-7, 3e-8, 1e-8])
def test_bounds_grow_near_a_singular_configuration(t):
    """Gravity tilted by t from the singular case of Section 5.1: the equilibrium phi0 = t is ill-posed as
    t -> 0 (its residual allows an error ~ 1e-16 / t) and the spectrum is very sensitive to it.  Closed
    form: V(phi) = -g m l (3N + 1)/2 cos(phi - t), I = m l^2 ((N + 1)/3 + N), so s1 = +-i sqrt(11.772) for
    N = 1 at every t.  The bound covers the error at every t."""
    exact = np.sqrt(9.81 * 2 / (2 / 3 + 1))
    mech = fourbar.build(N=1, k=0.0, gx=9.81 * np.cos(t), gy=9.81 * np.sin(t), phi_guess=0.1)
    op = lx.static_equilibrium(mech)
    for method in ("mcs", "rcs"):
        lin = lx.linearize(mech, op, method)
        s, bound = lin.eigenvalues(), lin.eigenvalue_bounds
        err = np.min(np.abs(s[:, None] - np.array([1j, -1j])[None, :] * exact), axis=1)
        assert np.all(err <= bound)
    # the three methods decide the same degrees of freedom (UCS decided 2 at its penalty equilibrium at 1e-8)
    assert {lx.linearize(mech, op, m, bounds=False).dof for m in ("mcs", "rcs", "ucs")} == {1}


@pytest.mark.parametrize("N, t", [(2, 1e-3), (2, 5e-4), (2, 3e-5), (2, 3e-6), (3, 2e-5), (4, 1e-4)])
def test_bounds_near_a_singular_configuration_with_several_loops(N, t):
    """N loops can each fold near the singular configuration: the equilibrium has N nearly undetermined
    directions, and a bound propagating only the least determined one missed the error 5-300-fold (an
    independent review's cases).  Closed form as above: s1^2 = -g (3N + 1)/2 / ((N + 1)/3 + N)."""
    mech = fourbar.build(N=N, k=0.0, gx=9.81 * np.cos(t), gy=9.81 * np.sin(t), phi_guess=0.1)
    op = lx.static_equilibrium(mech)
    assert op.uncertainty.shape[0] >= N
    exact = np.sqrt(9.81 * (3 * N + 1) / 2 / ((N + 1) / 3 + N))
    for method in ("mcs", "rcs"):
        lin = lx.linearize(mech, op, method)
        s, bound = lin.eigenvalues(), lin.eigenvalue_bounds
        assert s.size == 2 and lin.notes == ()
        assert np.all(np.abs(np.abs(s) - exact) <= bound)


def test_ucs_flags_a_singular_configuration_as_mcs_and_rcs_do():
    """At a tilt of 1e-9 the rank of Phi_q is not decided by the equilibrium's own error: MCS and RCS said so
    (a note, infinite bounds); UCS reported a second mode, 1.0 off, with bounds of 8e-7 and no note."""
    mech = fourbar.build(N=1, k=0.0, gx=9.81 * np.cos(1e-9), gy=9.81 * np.sin(1e-9), phi_guess=0.1)
    op = lx.static_equilibrium(mech)
    for method in ("mcs", "rcs", "ucs"):
        with pytest.warns(lx.AccuracyWarning):
            lin = lx.linearize(mech, op, method)
        assert "singular-configuration" in {n.kind for n in lin.notes}
        assert np.all(np.isinf(lin.eigenvalue_bounds))


def test_bounds_in_json_and_skippable(capsys):
    import json

    from linexport.cli import main

    assert main(["linearize", "fourbar", "-p", "N=5", "--json"]) == 0
    for res in json.loads(capsys.readouterr().out)["results"]:
        assert len(res["eigenvalue_bounds"]) == len(res["eigenvalues"]) and all(b > 0 for b in res["eigenvalue_bounds"])
    mech = fourbar.build(N=2)
    assert lx.linearize(mech, None, "mcs", bounds=False).eigenvalue_bounds is None


def test_ucs_stability_verdict_within_the_penalty_error(capsys):
    """UCS of an undamped model has real parts of the size of its penalty error: not 'unstable'."""
    from linexport.cli import main

    assert main(["linearize", "fourbar", "-p", "N=5", "--method", "ucs", "-O", "alpha=1e8"]) == 0
    out = capsys.readouterr().out
    assert "marginally stable" in out and "unstable" not in out


@pytest.mark.parametrize("N", [20, 200])
def test_rcs_sparse_path_one_mode(N):
    """eigs=1 on the four-bar's descriptor pencil: ARPACK was asked for 4 eigenpairs of a pencil with only 2
    finite ones and failed (N = 20) or hung (N = 500); now it asks for the finite ones only."""
    mech = fourbar.build(N=N)
    lin = lx.linearize(mech, lx.static_equilibrium(mech), "rcs", eigs=1)
    assert lin.spectrum.solver == "shift-invert"
    err = errors(lin, closed_form(N)[1])
    assert np.all(err <= lin.eigenvalue_bounds) and np.all(lin.eigenvalue_bounds < 1e-10)


@pytest.mark.parametrize("units", ["m", "mm"])
@pytest.mark.parametrize("N", [1, 5])
def test_alpha_auto_is_near_the_best_alpha(units, N):
    """alpha='auto' (the default) against a sweep of alpha over ten decades: within 10x of the best error, in
    metres and in millimetres (the former default 1e6 was 3e-3 off in millimetres)."""
    l = 1.0 if units == "m" else 1000.0
    params = dict(l=l, l0=np.sqrt(2.0) * l, k=25.0 / l, gy=-9.81 * l)
    mech = fourbar.build(N=N, **params)
    op = lx.static_equilibrium(mech)
    exact = closed_form(N, l=l, l0=np.sqrt(2.0) * l, k=25.0 / l, g=9.81 * l)[1]

    def error(**opts):
        try:
            lin = lx.linearize(mech, op, "ucs", bounds=False, **opts)
        except lx.ConvergenceError:  # a penalty too soft for an equilibrium near the constrained one
            return np.inf
        return np.max(errors(lin, exact)) / np.max(np.abs(exact))

    auto = error()
    best = min(error(alpha=a) for a in 10.0 ** np.arange(0, 16) if a * (2 * l) ** 2 / (2 / 3) < 1e12)
    # as below: the best of many rounding-level errors is one kernel's luck, so the floor of the default counts
    floor = np.max(rounding_floor(lx.linearize(mech, op, "ucs", bounds=False))) / np.max(np.abs(exact))
    assert auto <= 10 * max(best, floor) and auto < 1e-6


@pytest.mark.parametrize("units", ["m", "mm"])
def test_default_xi_omega_are_near_the_best(units):
    """The default stabilisation (xi = 1, omega = 10 rad/s) against a grid of xi in [0.1, 10] and omega in
    [1, 1e3]: within 10x of the best error (measured 1.3-5.2x on the four-bar and the pendulum)."""
    import itertools

    l = 1.0 if units == "m" else 1000.0
    mech = fourbar.build(N=5, c=1.0, l=l, l0=np.sqrt(2.0) * l, k=25.0 / l, gy=-9.81 * l)
    op = lx.static_equilibrium(mech)
    exact = closed_form(5, c=1.0, l=l, l0=np.sqrt(2.0) * l, k=25.0 / l, g=9.81 * l)[1]

    def error(**opts):
        try:
            lin = lx.linearize(mech, op, "ucs", bounds=False, **opts)
        except lx.ConvergenceError:
            return np.inf
        return np.max(errors(lin, exact)) / np.max(np.abs(exact))

    best = min(error(xi=x, omega=w) for x, w in itertools.product((0.1, 0.5, 1.0, 2.0, 10.0),
                                                                  (1.0, 3.0, 10.0, 30.0, 100.0, 1000.0)))
    # the best of 30 rounding-level errors is one kernel's luck (1.1e-8 on one, 1.5e-7 at the default on
    # another): the default is judged against the larger of it and its own rounding floor (tests/rounding.py)
    default = lx.linearize(mech, op, "ucs", bounds=False)
    floor = np.max(rounding_floor(default)) / np.max(np.abs(exact))
    assert error() <= 10 * max(best, floor)


def test_ucs_bound_covers_the_stabilisation_error_away_from_equilibrium():
    """The four-bar at rest 0.2 rad from its equilibrium (not an equilibrium of the penalty ODE): UCS's frozen
    spectrum tends to the constrained one only as omega grows (0.021 off at omega = 10, whatever alpha: the
    issue's case 3), so its bound must include that; MCS and RCS match the closed form at rest."""
    mech = fourbar.build(N=1)
    phi = lx.static_equilibrium(mech).q[-1] + 0.2
    op = lx.operating_point(mech, fourbar.configuration(1, phi), np.zeros(5))
    exact = closed_form(1, at=phi)[1]
    for method in ("mcs", "rcs"):
        lin = lx.linearize(mech, op, method)
        assert np.all(errors(lin, exact) <= lin.eigenvalue_bounds) and np.all(lin.eigenvalue_bounds < 1e-12)
    for omega in (10.0, 100.0, 1000.0):
        with pytest.warns(lx.AccuracyWarning):
            lin = lx.linearize(mech, op, "ucs", omega=omega)
        err = errors(lin, exact)
        # not vacuous: within 300x of the error or of its rounding floor, whichever is larger (at omega = 1000
        # the floor, 7e-4, exceeds one kernel's error, 6e-5 or 1.6e-5): measured 3-25x
        assert np.all(err <= lin.eigenvalue_bounds)
        assert np.all(lin.eigenvalue_bounds < 300 * np.maximum(err, rounding_floor(lin)))
        assert "accuracy" in {n.kind for n in lin.notes}


@pytest.mark.parametrize("N, c", [(1, 0.0), (5, 1.0), (20, 0.0)])
@pytest.mark.parametrize("method", ["mcs", "rcs", "ucs"])
def test_reverse_mode_gradients_equal_the_forward_mode_changes(method, N, c):
    """The bounds' propagation by reverse mode (Method.eigenvalue_gradient: one sweep per eigenvalue) and by
    forward mode along each displacement (term_derivatives + pencil_change) are two exact derivatives of the
    same numerator wᴴ(δA − s δE)v: equal to rounding (a few ulps of the largest, 1e-12 leaves a margin)."""
    from linexport.linearize import bounds, get_method

    mech = fourbar.build(N=N, c=c)
    lin = lx.linearize(mech, lx.static_equilibrium(mech), method, vectors=True)
    meth, terms, spec = get_method(method), lin.terms, lin.spectrum
    opts = terms.options or meth.options()
    corr, unc = bounds._displacements(terms.operating_point)
    D = np.vstack([corr[None, :], unc]) if corr is not None else unc
    rng = np.random.default_rng(3)
    D = np.vstack([D, rng.standard_normal((3, mech.n)) * 1e-9])  # and arbitrary ones
    Wc = np.conj(spec.left)
    reverse = D @ meth.eigenvalue_gradient(mech, terms, opts, D, spec.right, Wc, spec.physical).T
    forward = meth.pencil_change(terms, meth.term_derivatives(mech, terms, opts, D), spec.right, Wc, spec.physical)
    assert np.max(np.abs(reverse - forward)) <= 1e-12 * np.max(np.abs(forward))
