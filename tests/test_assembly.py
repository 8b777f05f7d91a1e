"""Models assembled from element functions (linexport.assembly) against the same models as one global graph.

The gallery's four-bar and flexible pendulum are built both ways (``derivatives="elements"``, the default,
and ``"graph"``: the hand-written global expressions, an independent derivation of the same equations).
The two compute the same sums in another order, so their terms agree to rounding: each entry is a sum of at
most a few hundred products of O(1) relative size, whose reordering moves it by a few hundred ulps of the
largest entry at most, hence the tolerance 1e-12 relative to each matrix's largest entry; their equilibria
agree within the equilibria's tolerance and their eigenvalues within the sum of both error bounds.
"""

import casadi as ca
import numpy as np
import pytest

import linexport as lx
from linexport import terms
from linexport.assembly import Assembly
from linexport.linearize import ucs as ucs_module
from linexport.matrices import to_dense
from linexport.models import flexible_pendulum, fourbar

REL = 1e-12  # reordered sums (module docstring)

CASES = [
    ("fourbar", lambda d: fourbar.build(N=1, derivatives=d, c=0.7)),
    ("fourbar_N4", lambda d: fourbar.build(N=4, derivatives=d, c=0.7)),
    ("pendulum_np2", lambda d: flexible_pendulum.build(n_p=2, derivatives=d, beta=1e-3, c_joint=5.0)),
    ("pendulum_np7", lambda d: flexible_pendulum.build(n_p=7, derivatives=d)),
    # n = 132 >= 64: the global graph's Jacobians split off their dense lines (terms.jacobian), whose column
    # colouring of the rest once coloured rows instead (f_q off by 3.5e7 where the pattern is not symmetric)
    ("pendulum_np20", lambda d: flexible_pendulum.build(n_p=20, derivatives=d)),
    # n = 912 > 800: a large assembled model (MX maps), whose terms are evaluated element by element in
    # numbers and scatter-added (assembly._NumericPlan), not by a compiled global function
    ("pendulum_np150", lambda d: flexible_pendulum.build(n_p=150, derivatives=d)),
]


def dense(x):
    return to_dense(x) if not isinstance(x, np.ndarray) else x


def assert_close(a, b, what):
    a, b = dense(a), dense(b)
    scale = max(float(np.max(np.abs(a))) if a.size else 0.0, 1e-300)
    assert np.max(np.abs(a - b)) <= REL * scale if a.size else True, what


@pytest.mark.parametrize("name, make", CASES, ids=[c[0] for c in CASES])
def test_assembled_terms_equal_the_global_graph_at_a_moving_state(name, make):
    """M, f and every first derivative, at a state off equilibrium with velocities (the quadratic-velocity
    forces and the dampers active), and the constraint rates."""
    a, b = make("graph"), make("elements")
    assert (a.derivatives, b.derivatives) == ("graph", "elements")
    assert (a.coordinates, a.outputs, a.inputs) == (b.coordinates, b.outputs, b.inputs)
    rng = np.random.default_rng(3)
    q = a.q_guess + 0.05 * rng.standard_normal(a.n)
    qd, lam, u = rng.standard_normal(a.n), rng.standard_normal(a.m), np.array([0.4])
    Ta, Tb = (terms.first_order_terms(m, q, qd, u, 0.0, lam) for m in (a, b))
    for field in Ta.__dataclass_fields__:
        assert_close(getattr(Ta, field), getattr(Tb, field), f"{name}: {field}")
    for x, y in zip(terms.constraint_rates(a, q, qd, 0.0), terms.constraint_rates(b, q, qd, 0.0)):
        assert_close(x, y, f"{name}: constraint rates")
    for x, y in zip(terms.output_terms(a, q, qd, u, 0.0, lam), terms.output_terms(b, q, qd, u, 0.0, lam)):
        assert_close(x, y, f"{name}: outputs")


@pytest.mark.parametrize("name, make", CASES, ids=[c[0] for c in CASES])
def test_the_assembled_directional_derivative_is_the_graph_one_and_the_finite_difference(name, make):
    """The terms' derivative along (dq, dp, dλ): element by element and scatter-added (elements), CasADi's
    forward mode of the global graph (graph), and central differences of the terms along dq and dλ, which
    agree with them to O(h²) + rounding/h: h = 1e-6 (relative to q), tolerance 1e-6 of the derivative's
    largest entry plus 1e3 eps of the terms' over h."""
    a, b = make("graph"), make("elements")
    rng = np.random.default_rng(5)
    q = a.q_guess + 0.05 * rng.standard_normal(a.n)
    zero, u = np.zeros(a.n), np.array([0.4])
    lam, dq, dlam = rng.standard_normal(a.m), rng.standard_normal(a.n), rng.standard_normal(a.m)
    dp = rng.standard_normal(a.parameter_values.size) * a.parameter_values
    Da, Db = (terms.first_order_terms_derivative(m, q, zero, u, 0.0, lam, dq, dp, dlam) for m in (a, b))
    for field in Da.__dataclass_fields__:
        assert_close(getattr(Da, field), getattr(Db, field), f"{name}: d{field}")
    h = 1e-6 * (1.0 + np.max(np.abs(q))) / np.max(np.abs(dq))
    plus, minus = (terms.first_order_terms(b, q + sgn * h * dq, zero, u, 0.0, lam + sgn * h * dlam) for sgn in (1, -1))
    D = terms.first_order_terms_derivative(b, q, zero, u, 0.0, lam, dq, 0 * dp, dlam)
    for field in D.__dataclass_fields__:
        fd = (dense(getattr(plus, field)) - dense(getattr(minus, field))) / (2 * h)
        x = dense(getattr(D, field))
        rounding = 1e3 * np.finfo(float).eps * np.max(np.abs(dense(getattr(plus, field))), initial=0.0) / h
        assert np.max(np.abs(x - fd), initial=0.0) <= 1e-6 * np.max(np.abs(fd), initial=0.0) + rounding, \
            f"{name}: d{field} against finite differences"


@pytest.mark.parametrize("name, make", CASES, ids=[c[0] for c in CASES])
def test_the_assembled_penalty_terms_equal_the_global_graph(name, make):
    """The penalty terms (H at λ = k ∘ Φ(q), Eq. 15 at rest) and their multipliers, both ways."""
    a, b = make("graph"), make("elements")
    rng = np.random.default_rng(4)
    q, zero, u = a.q_guess + 0.05 * rng.standard_normal(a.n), np.zeros(a.n), np.array([0.4])
    k = 10.0 ** rng.uniform(2, 6, a.m)
    (Ta, la), (Tb, lb) = (terms.penalty_first_order_terms(m, q, zero, u, 0.0, k) for m in (a, b))
    assert_close(la, lb, f"{name}: penalty multipliers")
    for field in Ta.__dataclass_fields__:
        assert_close(getattr(Ta, field), getattr(Tb, field), f"{name}: penalty {field}")


@pytest.mark.parametrize("name, make", CASES, ids=[c[0] for c in CASES])
def test_the_at_rest_variant_equals_the_general_terms_at_rest(name, make):
    """At q̇ = 0 the assembled model evaluates its at-rest variant (the velocity terms left out before
    compilation), compiled (dense) or element by element in numbers (sparse, MX-mapped models): the same
    values as the general element terms compiled into one function there."""
    mech = make("elements")
    q, zero, lam = mech.q_guess, np.zeros(mech.n), np.linspace(-1, 1, mech.m)
    general = terms.Evaluator(terms._build_first_order(mech.graph), ("f", "Phi"))(
        q, zero, [0.0], mech.parameter_values, 0.0, lam)
    for dense in (True, False):
        rest = terms.first_order_terms(mech, q, zero, [0.0], 0.0, lam, dense=dense)
        for field, g in zip(rest.__dataclass_fields__, general):
            assert_close(getattr(rest, field), g, f"{name}: {field} (dense {dense})")
    at_rest = mech.graph.at_rest()
    assert ("first_order",) in at_rest.functions
    assert terms._numeric_assembly(at_rest) == ("numeric plan" in at_rest.assembly._derivative)


@pytest.mark.uses_bounds
@pytest.mark.filterwarnings("ignore::linexport.AccuracyWarning")  # UCS's penalty error at n_p = 20: its bound says it
@pytest.mark.parametrize("method", ["mcs", "rcs", "ucs"])
@pytest.mark.parametrize("name, make", CASES[::2], ids=[c[0] for c in CASES[::2]])
def test_assembled_and_global_linearizations_agree_within_their_bounds(name, make, method):
    a, b = make("graph"), make("elements")
    oa, ob = lx.static_equilibrium(a), lx.static_equilibrium(b)
    scale = 1.0 + np.max(np.abs(oa.q))
    assert np.max(np.abs(oa.q - ob.q)) <= 1e-10 * scale
    la, lb = lx.linearize(a, oa, method), lx.linearize(b, ob, method)
    sa, sb = la.eigenvalues(), lb.eigenvalues()
    assert sa.size == sb.size
    for s, bound in zip(sb, lb.eigenvalue_bounds):
        j = int(np.argmin(np.abs(sa - s)))
        assert abs(sa[j] - s) <= bound + la.eigenvalue_bounds[j]


def _element(inputs, outputs, size=2):
    x = {"q": ca.SX.sym("q", size), "qd": ca.SX.sym("qd", size), "p": ca.SX.sym("p", 0)}
    exprs = {"M": ca.SX.eye(size), "f": -x["q"], "phi": ca.sumsqr(x["q"]) - 1, "Mv": x["qd"][0] * ca.SX.eye(size)}
    return ca.Function("e", [x[k] for k in inputs], [exprs[k] for k in outputs], list(inputs),
                       ["M" if k == "Mv" else k for k in outputs])


@pytest.mark.parametrize("add, message", [
    (lambda a: a.body("not a function", [0, 1]), "expected a casadi.Function"),
    (lambda a: a.body(ca.Function("e", [ca.SX.sym("x", 2)], [ca.SX.sym("x", 2) * 0], ["x"], ["f"]), [0, 1]),
     "not element inputs"),
    (lambda a: a.body(_element(["q"], ["phi"]), [0, 1]), "expected outputs named among"),
    (lambda a: a.body(_element(["q"], ["M", "f"]), [0, 2]), "outside 0..1"),
    (lambda a: a.body(_element(["q"], ["M", "f"]), [[0, 0]]), "names one coordinate twice"),
    (lambda a: a.body(_element(["q"], ["M", "f"]), [[0, 1]], data=np.zeros((2, 1))), "one row per index set"),
    (lambda a: a.body(_element(["q"], ["M", "f"], size=3), [0, 1]), "has shape"),
    (lambda a: a.body(_element(["q", "qd"], ["Mv", "f"]), [0, 1]), "M must not depend on qd"),
    (lambda a: a.body(_element(["q"], ["M", "f"]), ["x", "z"]), "no coordinate 'z'"),
])
def test_assembly_refuses_malformed_elements(add, message):
    asm = Assembly("toy", ["x", "y"], [1.0, 0.0])
    with pytest.raises(lx.ModelError, match=message):
        add(asm)


def test_assembly_refuses_an_output_twice():
    q = ca.SX.sym("q", 2)
    asm = Assembly("toy", ["x", "y"], [1.0, 0.0])
    y = ca.Function("y", [q], [q[0]], ["q"], ["y"])
    asm.output("x", y, [0, 1])
    with pytest.raises(lx.ModelError, match="output 'x' exists already"):
        asm.output("x", y, [0, 1])


@pytest.mark.uses_bounds
def test_a_hand_assembled_pendulum_is_the_closed_form():
    """A point mass on a massless rod of length 1 (two coordinates and one length constraint): its element
    model hangs at (0, −1) with ω² = g, the closed form."""
    g = 9.81
    q, p = ca.SX.sym("q", 2), ca.SX.sym("p", 1)
    asm = Assembly("pendulum", ["x", "y"], [0.1, -0.9], parameters=[lx.Parameter("g", g)])
    asm.body(ca.Function("mass", [q, p], [ca.SX.eye(2), ca.vertcat(0, -p[0])], ["q", "p"], ["M", "f"]), ["x", "y"])
    asm.constraint(ca.Function("rod", [q], [ca.sumsqr(q) - 1], ["q"], ["phi"]), [0, 1])
    asm.output("x", ca.Function("x", [q], [q[0]], ["q"], ["y"]), [0, 1])
    mech = asm.build()
    op = lx.static_equilibrium(mech, [0.1, -0.9])
    np.testing.assert_allclose(op.q, [0.0, -1.0], atol=1e-12)
    for method in ("mcs", "rcs"):
        lin = lx.linearize(mech, op, method)
        s = lin.eigenvalues()
        assert np.all(np.abs(np.abs(s) - np.sqrt(g)) <= lin.eigenvalue_bounds)


@pytest.mark.uses_bounds
@pytest.mark.filterwarnings("ignore::linexport.AccuracyWarning")  # a soft penalty on purpose
@pytest.mark.parametrize("make, alpha", [(lambda: fourbar.build(N=5), 30.0),
                                         (lambda: flexible_pendulum.build(n_p=4), 1e3)])
def test_the_sparse_penalty_derivative_equals_the_dense_one(make, alpha, monkeypatch):
    """UCS's penalty error from ds/dα: the sparse route (one LU of K_p, one forward-mode derivative) and the
    dense one (lstsq, forward-mode stacks) are the same first-order formula; at a soft penalty (large
    ds/dα) they agree to 1e-9, and a forward difference in α converges to them (its O(h) error: 1e-3 at
    h = 1e-4 relative)."""
    mech = make()
    op = lx.static_equilibrium(mech)
    seen = {}
    dense = ucs_module.UCS._alpha_derivative

    def both(self, m, t, opts, spectrum):
        seen["dense"] = dense(self, m, t, opts, spectrum)
        seen["sparse"] = self._alpha_derivative_sparse(m, t, opts, spectrum)
        seen["s"] = spectrum.physical
        return seen["dense"]

    monkeypatch.setattr(ucs_module.UCS, "_alpha_derivative", both)
    lx.linearize(mech, op, "ucs", alpha=alpha)
    np.testing.assert_allclose(seen["sparse"], seen["dense"], rtol=1e-9)
    h = 1e-4
    s2 = lx.linearize(mech, op, "ucs", alpha=alpha * (1 + h), bounds=False).eigenvalues()
    fd = np.array([s2[np.argmin(np.abs(s2 - s))] - s for s in seen["s"]]) / (alpha * h)
    big = np.abs(seen["dense"]) > 1e-3 * np.max(np.abs(seen["dense"]))
    np.testing.assert_allclose(fd[big], seen["dense"][big], rtol=1e-3)
