"""The multibody builder and the benchmark gallery built with it.

References: the hand-written gallery four-bar (a model written independently of the builder) and its
mpmath closed form; the independent minimal-coordinate closed forms of tests/closed_forms_mbs.py (cart-pole,
slider-crank, Bricard); the MBS benchmark library's published A01 and A02 trajectories (tests/data).
"""

import importlib.util
import math
import pathlib

import casadi as ca
import closed_forms_mbs as cf
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import linexport as lx
from linexport import multibody as mb
from linexport.models import andrews, bricard, cartpole, flyball, fourbar, pendulum, slider_crank

pytestmark = pytest.mark.uses_bounds  # reads the error bounds (tests/conftest.py)

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = pathlib.Path(__file__).resolve().parent / "data"  # reference data and its provenance: data/README.md
A01 = DATA / "A01_reference_P1.txt"
spec = importlib.util.spec_from_file_location("fourbar_builder", ROOT / "examples" / "fourbar_builder.py")
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)


def eig(mech, op, method):
    lin = lx.linearize(mech, op, method)
    s = lin.eigenvalues()
    order = np.lexsort((s.real, np.round(s.imag, 8)))
    return s[order], lin.eigenvalue_bounds[order], lin


@pytest.mark.parametrize("N", [1, 5, 20])
def test_builder_fourbar_equals_the_hand_written_one(N):
    built, hand = example.fourbar(N), fourbar.build(N=N)
    assert built.n == hand.n and built.m == hand.m
    op_b, op_h = lx.static_equilibrium(built), lx.static_equilibrium(hand)
    assert np.max(np.abs(op_b.q - op_h.q)) < 1e-12
    for method in lx.METHODS:
        (sb, bb, _), (sh, bh, _) = eig(built, op_b, method), eig(hand, op_h, method)
        tol = 1e-12 if method != "ucs" else bb + bh  # UCS: its conditioning (α M) turns M's last ulp into 2e-8
        assert np.all(np.abs(sb - sh) <= tol), method


def test_builder_fourbar_singular_case_behaves_as_the_hand_written_one():
    kw = dict(k=0.0, gx=9.81, gy=0.0)
    built, hand = example.fourbar(1, phi_guess=0.1).with_parameters(**kw), fourbar.build(N=1, phi_guess=0.1, **kw)
    op_b, op_h = lx.static_equilibrium(built), lx.static_equilibrium(hand)
    assert abs(op_b.q[-1]) < 1e-12 and abs(op_h.q[-1]) < 1e-12  # φ = 0: Φ_q loses rank
    for method in lx.METHODS:
        lb = lx.linearize(built, op_b, method, independent=("phi",)) if method == "mcs" else lx.linearize(built, op_b, method)
        lh = lx.linearize(hand, op_h, method, independent=("phi",)) if method == "mcs" else lx.linearize(hand, op_h, method)
        assert {n.kind for n in lb.notes} == {n.kind for n in lh.notes} and "singular-configuration" in {n.kind for n in lb.notes}
        assert lb.dof == lh.dof == 2
        sb, sh = lb.eigenvalues(), lh.eigenvalues()
        nearest = np.array([np.argmin(np.abs(sh - z)) for z in sb])
        assert np.all(np.abs(sb - sh[nearest]) <= lb.eigenvalue_bounds + lh.eigenvalue_bounds[nearest] + 1e-12)


def test_pendulum_A01_linearization_and_published_trajectory():
    mech = pendulum.build()
    op = lx.static_equilibrium(mech)
    assert np.allclose(op.q, [0.0, -1.0], atol=1e-14)
    omega = math.sqrt(9.81)  # ±i sqrt(g/L)
    for method in lx.METHODS:
        s, bound, lin = eig(mech, op, method)
        err = np.abs(s - np.array([-1j, 1j]) * omega)
        assert np.all(err <= bound) and (method == "ucs" or np.all(err < 1e-12))
    assert lx.linearize(mech, op, "rcs").y0[mech.outputs.index("tension")] == pytest.approx(9.81, rel=1e-12)
    # the nonlinear model against the benchmark library's reference (6 digits), released horizontal at rest:
    # an index-1 formulation with Baumgarte stabilisation of the builder's M, f and Φ
    ref = np.loadtxt(A01)
    ref = ref[ref[:, 0] <= 5.0]
    sol = solve_ivp(index1(mech, 20.0), (0, 5.0), [-1.0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=ref[:, 0])
    assert np.max(np.abs(sol.y[:2].T - ref[:, 1:])) < 1e-5  # the file's 6 significant digits


def index1(mech, baumgarte: float):
    """q̈(q, q̇) of the builder's M, f, Φ in index-1 form with Baumgarte stabilisation (an independent route
    to the nonlinear dynamics: not linexport's linearizers)."""
    g = mech.graph
    J = ca.jacobian(g.phi, g.q)
    gamma = -ca.jtimes(ca.mtimes(J, g.qd), g.q, g.qd) - 2 * baumgarte * ca.mtimes(J, g.qd) - baumgarte**2 * g.phi
    K = ca.blockcat([[g.M, J.T], [J, ca.SX(mech.m, mech.m)]])
    fun = ca.Function("qdd", [g.q, g.qd, g.u, g.p], [ca.solve(K, ca.vertcat(g.f, gamma))[: mech.n]])
    p, n, u = mech.parameter_values, mech.n, np.zeros(mech.n_inputs)  # inputs held at zero
    return lambda t, x: np.concatenate([x[n:], np.array(fun(x[:n], x[n:], u, p)).ravel()])


def index1_with_jacobian(mech, baumgarte: float):
    """:func:`index1` and its exact Jacobian (CasADi AD of the KKT solve, as an MX graph)."""
    g = mech.graph
    J = ca.jacobian(g.phi, g.q)
    gamma = -ca.jtimes(ca.mtimes(J, g.qd), g.q, g.qd) - 2 * baumgarte * ca.mtimes(J, g.qd) - baumgarte**2 * g.phi
    kkt = ca.Function("kkt", [g.q, g.qd, g.p], [ca.blockcat([[g.M, J.T], [J, ca.SX(mech.m, mech.m)]]),
                                                 ca.vertcat(g.f, gamma)])
    n = mech.n
    x, p = ca.MX.sym("x", 2 * n), ca.MX.sym("p", g.p.numel())
    K, r = kkt(x[:n], x[n:], p)
    xdot = ca.vertcat(x[n:], ca.solve(K, r)[:n])
    fun = ca.Function("ode", [x, p], [xdot, ca.jacobian(xdot, x)])
    pv = mech.parameter_values
    return (lambda t, y: np.array(fun(y, pv)[0]).ravel()), (lambda t, y: np.array(fun(y, pv)[1]))


@pytest.mark.slow
def test_andrews_A03_reaches_the_test_sets_reference_state():
    """The IVP Test Set's reference at t = 0.03 s (PSIDE, tol 1e-14): the joint points from its angles."""
    mech = andrews.build()
    sol = solve_ivp(index1(mech, 1e4), (0, 0.03), np.concatenate([mech.q_guess, np.zeros(mech.n)]),
                    method="DOP853", rtol=1e-12, atol=1e-14)
    q = sol.y[: mech.n, -1]
    ref = andrews.points((15.81077119629904, -15.75637105984298, 0.04082224013073101, -0.5347301163226948,
                          0.5244099658805304, 0.5347301163226948, 1.048080741042263))
    for name, point in ref.items():  # measured: within 8e-12 m (the links are 7-40 mm)
        i = mech.index(f"{name}_x")
        assert np.max(np.abs(q[i : i + 2] - point)) < 1e-9, name


def test_andrews_A03_equilibrium_without_the_drive():
    """Without the torque the Test Set's start is a static equilibrium: the compressed spring's load passes
    through the linkage's dead point (the crank gets no torque from it), an unstable one."""
    mech = andrews.build(mom=0.0)
    op = lx.static_equilibrium(mech)
    assert np.max(np.abs(op.q - mech.q_guess)) < 1e-12
    (s_m, b_m, _), (s_r, b_r, _) = eig(mech, op, "mcs"), eig(mech, op, "rcs")
    assert s_m.size == 2 and np.all(np.abs(s_m.imag) < 1e-9) and s_m.real.max() > 400  # a real pair: unstable
    assert np.all(np.abs(s_m - s_r) <= b_m + b_r)
    # the automatic penalty beats the unstable equilibrium's negative stiffness along the constraints (the
    # mass rule alone was softer than it, and the penalty equilibrium left the branch: issue 22)
    lin = lx.linearize(mech, op, "ucs")
    s_u = np.sort(lin.eigenvalues().real)
    assert np.all(np.abs(s_u - np.sort(s_m.real)) <= np.sort(lin.eigenvalue_bounds) + b_m)


@pytest.mark.parametrize("upright", [True, False])
def test_cartpole_matches_its_closed_form(upright):
    mech = cartpole.build(b=0.3)
    op = lx.static_equilibrium(mech, None if upright else {"T_x": 0.0, "T_y": -0.5})
    ref = cf.cartpole(b=0.3, upright=upright, s=0.7 + 2.0j)
    exact = np.array([complex(z) for z in ref["eigenvalues"]])
    for method in lx.METHODS:
        s, bound, lin = eig(mech, op, method)
        err = np.array([np.min(np.abs(exact - z)) for z in s])
        assert np.all(err <= bound)
        big = np.abs(s) > 1e-3  # the free cart's zero pair has √eps sensitivity, covered by its bound above
        if method != "ucs":
            assert np.all(err[big] < 1e-10)
    plant = lx.linearize(mech, op, "mcs").to_statespace()
    G = plant(0.7 + 2.0j)
    for name in ("x", "tip_x", "theta"):
        assert G[mech.outputs.index(name), 0] == pytest.approx(complex(ref["G"][name]), rel=1e-10)


def test_slider_crank_matches_its_closed_form():
    mech = slider_crank.build(c=2.0)
    op = lx.static_equilibrium(mech)
    ref = cf.slider_crank(c=2.0, s=1.0 + 3.0j)
    lin = lx.linearize(mech, op, "mcs")
    assert lin.y0[mech.outputs.index("theta")] == pytest.approx(float(ref["theta"]), abs=1e-12)
    assert lin.y0[mech.outputs.index("x_B")] == pytest.approx(float(ref["x_B"]), abs=1e-12)
    exact = np.array([complex(z) for z in ref["eigenvalues"]])
    for method in lx.METHODS:
        s, bound, _ = eig(mech, op, method)
        err = np.array([np.min(np.abs(exact - z)) for z in s])
        assert np.all(err <= bound) and (method == "ucs" or np.all(err < 1e-10))
    G = lin.to_statespace()(1.0 + 3.0j)
    for name in ("x_B", "theta"):
        assert G[mech.outputs.index(name), 0] == pytest.approx(complex(ref["G"][name]), rel=1e-10)


def test_bricard_has_one_degree_of_freedom_by_every_method():
    mech = bricard.build()
    assert mech.n == mech.m == 24  # Grübler: no mobility
    op = lx.static_equilibrium(mech)
    assert op.constraint_rank == 23  # one closure equation redundant everywhere
    ref = cf.bricard()
    P3 = [op.q[mech.index(f"P3_{a}")] for a in "xyz"]
    assert np.allclose(P3, [float(x) for x in ref["P3"]], atol=1e-12)
    exact = np.array([complex(z) for z in ref["eigenvalues"]])
    for method in lx.METHODS:
        s, bound, lin = eig(mech, op, method)
        assert lin.dof == 1 and s.size == 2
        err = np.array([np.min(np.abs(exact - z)) for z in s])
        assert np.all(err <= bound) and (method == "ucs" or np.all(err < 1e-10))


@pytest.mark.parametrize("free", [0, 1])
def test_flyball_relative_equilibrium_agrees_across_methods(free):
    mech = flyball.build(free=free)
    op = lx.static_equilibrium(mech)
    # the balls swing out and lift the slider: the rotation is balanced by the springs and gravity
    height = lx.linearize(mech, op, "rcs").y0[mech.outputs.index("height")]
    assert 0.5 < height < 1.0
    spectra = {m: eig(mech, op, m) for m in lx.METHODS}
    dof = 4 if free else 3
    for method, (s, bound, lin) in spectra.items():
        assert lin.dof == dof and s.size == 2 * dof
    s_r, b_r, _ = spectra["rcs"]
    for method in ("mcs", "ucs"):
        s, b, _ = spectra[method]
        assert np.all(np.array([np.min(np.abs(s_r - z)) for z in s]) <= b + b_r)
    if free:  # the free spin: a double zero eigenvalue (its bound says it is only known to √eps)
        assert np.sum(np.abs(s_r) < 1e-3) == 2


def test_rotating_frame_forces_match_finite_differences():
    mech = flyball.build(free=1)
    g = mech.graph
    f = ca.Function("f", [g.q, g.qd, g.p], [g.f])
    fq = ca.Function("fq", [g.q, g.qd, g.p], [ca.jacobian(g.f, g.q), ca.jacobian(g.f, g.qd)])
    rng = np.random.default_rng(1)
    q, qd, p = mech.q_guess + 0.01 * rng.normal(size=mech.n), rng.normal(size=mech.n), mech.parameter_values
    A, B = (np.array(x) for x in fq(q, qd, p))
    h = 1e-6
    for k in rng.choice(mech.n, 6, replace=False):
        e = np.zeros(mech.n)
        e[k] = h
        dq = (np.array(f(q + e, qd, p)) - np.array(f(q - e, qd, p))).ravel() / (2 * h)
        dqd = (np.array(f(q, qd + e, p)) - np.array(f(q, qd - e, p))).ravel() / (2 * h)
        assert np.allclose(A[:, k], dq, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        assert np.allclose(B[:, k], dqd, rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_rotating_frame_centrifugal_force_on_a_point_mass():
    # a free point mass at radius r in a frame turning at Ω about z: f = m Ω² r outwards (no gravity)
    b = mb.Spatial("spinner")
    P = b.point("P", (0.5, 0, 0))
    b.point_mass("mass", P, mass=2.0)
    b.free("flight", "mass")
    b.rotating_frame(3.0)
    mech = b.build()
    fun = ca.Function("f", [mech.graph.q, mech.graph.qd], [mech.graph.f])
    assert np.allclose(np.array(fun([0.5, 0, 0], [0, 0, 0])).ravel(), [2.0 * 9.0 * 0.5, 0, 0])
    assert np.allclose(np.array(fun([0, 0, 0], [1.0, 0, 0])).ravel(), [0, -2 * 2.0 * 3.0 * 1.0, 0])  # Coriolis −2mΩ×v


def test_names_follow_the_users_names():
    mech = cartpole.build()
    assert mech.coordinates == ("C_x", "C_y", "T_x", "T_y", "x")
    assert mech.inputs == ("F",) and mech.outputs == ("x", "theta", "tip_x")
    assert [p.name for p in mech.parameters] == ["m_cart", "m_pole", "L", "g", "b"]


def _pendulum_builder():
    b = mb.Planar("p")
    O, P = b.ground("O", (0, 0)), b.point("P", (1, 0))
    return b, O, P


@pytest.mark.parametrize("make, match", [
    (lambda b, O, P: b.body("empty", [], mass=1.0), "body 'empty': expected at least one point"),
    (lambda b, O, P: b.rod("rod", O, P, mass=0.0), "body 'rod': mass must be positive, received 0"),
    (lambda b, O, P: b.body("bar", [O, P], mass=1.0, inertia=-1.0), "body 'bar': moment of inertia must be ≥ 0"),
    (lambda b, O, P: b.body("bar", [O, "Q"], mass=1.0), "body 'bar': unknown point or vector 'Q'"),
    (lambda b, O, P: b.revolute("hinge", "Q", "ground", "bar"), "unknown body 'bar'"),
    (lambda b, O, P: (b.point_mass("bob", P, mass=1.0), b.revolute("hinge", O, "ground", "bob")),
     "joint 'hinge': point 'O' is not a point of body 'bob'"),
    (lambda b, O, P: b.point("O", (0, 1)), "point 'O': the name is taken already"),
    (lambda b, O, P: b.point("Q", (0, 1, 2)), "point 'Q': expected 2 components, received 3"),
])
def test_bad_models_get_errors_naming_the_body_or_joint(make, match):
    b, O, P = _pendulum_builder()
    with pytest.raises(lx.ModelError, match=match):
        make(b, O, P)


def test_a_mechanism_without_mobility_or_with_an_inconsistent_reference_is_refused():
    b, O, P = _pendulum_builder()
    b.point_mass("bob", P, mass=1.0)
    b.link("link", O, P)
    b.constraint("stop", b.position(P)[1])  # y = 0 as well: no motion left
    with pytest.raises(lx.ModelError, match="no degrees of freedom"):
        b.build()
    b, O, P = _pendulum_builder()
    b.point_mass("bob", P, mass=1.0)
    b.link("link", O, P, length=2.0)  # P is 1 m from O in the reference configuration
    with pytest.raises(lx.ModelError, match="reference configuration violates joint link"):
        b.build()
    s = mb.Spatial("s")
    with pytest.raises(lx.ModelError, match="expected a unit vector"):
        s.vector("u", (1, 1, 0))
    s.point("A", (0, 0, 0))
    s.point("B", (1, 0, 0))
    with pytest.raises(lx.ModelError, match="needs 3 independent directions"):
        s.body("plate", ["A", "B"], mass=1.0, inertia=np.eye(3))
    with pytest.raises(lx.ModelError, match="not that of a mass distribution"):
        s.vector("u", (0, 1, 0))
        s.vector("w", (0, 0, 1))
        s.body("box", ["A", "B", "u", "w"], mass=1.0, inertia=np.diag([1.0, 1.0, 3.0]))


def test_the_mistakes_a_newcomer_made_are_named():
    b, O, P = _pendulum_builder()
    b.point("Q", (2, 0))  # in no body: a coordinate without inertia (RCS had returned wrong eigenvalues)
    b.point_mass("bob", P, mass=1.0)
    b.link("link", O, P)
    with pytest.raises(lx.ModelError, match="Q belong.s. to no body"):
        b.build()
    b, O, P = _pendulum_builder()
    b.point_mass("bob", P, mass=1.0)
    b.link("link", O, P)
    F = b.input("F")
    b.force(P, (F, 0))
    b.output("F", b.position(P)[0])
    with pytest.raises(lx.ModelError, match="output.s. F are named like an input"):
        b.build()
    with pytest.raises(lx.ModelError, match="gravity is set already"):
        b.gravity((0, -9.81))
        b.gravity((0, -9.81))
    with pytest.raises(lx.ModelError, match="torque: 'motr' is not a revolute joint or body; revolute joints: .none."):
        b.torque("motr", 1.0)
    s = mb.Spatial("u")
    O3, ex = s.ground("O", (0, 0, 0)), s.ground_vector("ex", (1, 0, 0))
    A, u1, w1 = s.point("A", (0, 0, -1)), s.vector("u1", (1, 0, 0)), s.vector("w1", (0, 1, 0))
    s.body("link", [O3, A, u1, w1], mass=1.0, com=(0, 0, -0.5), inertia=np.diag([0.1, 0.1, 0.0]))
    with pytest.raises(lx.ModelError, match="vectors 'ex' and 'u1' are parallel"):
        s.universal("top", O3, ex, u1, "ground", "link")


def test_one_build_serves_every_parameter_value():
    mech = pendulum.build()
    op = lx.static_equilibrium(mech.with_parameters(L=2.0, g=4.0))
    s = lx.linearize(mech.with_parameters(L=2.0, g=4.0), op, "rcs").eigenvalues()
    assert np.allclose(np.abs(s), math.sqrt(4.0 / 2.0), rtol=1e-12)


@pytest.mark.parametrize("tau, expected", [((0, 0, 0.6), {"u_y": 2.0, "v_x": -2.0}), ((0.3, 0, 0), {"v_z": 3.0, "w_y": -3.0})])
def test_body_torque_gives_euler_angular_acceleration(tau, expected):
    # a free box at rest, principal inertias 0.1, 0.2, 0.3: angular acceleration τ_i / I_i, ë_k = α × e_k
    b = mb.Spatial("spin")
    O, u, v, w = b.point("O", (0, 0, 0)), b.vector("u", (1, 0, 0)), b.vector("v", (0, 1, 0)), b.vector("w", (0, 0, 1))
    b.body("box", [O, u, v, w], mass=2.0, inertia=np.diag([0.1, 0.2, 0.3]))
    b.free("flight", "box")
    b.body_torque("box", tau)
    mech = b.build()
    qdd = dict(zip(mech.coordinates, lx.operating_point(mech, mech.q_guess).qdd))
    for name, value in qdd.items():
        assert value == pytest.approx(expected.get(name, 0.0), abs=1e-12), name


def test_torsion_spring_and_nonlinear_spring_laws():
    # a uniform rod hanging from a hinge with a torsion spring k: s² = −(k + m g L/2) / (m L²/3)
    b = mb.Planar("torsion")
    O, P = b.ground("O", (0, 0)), b.point("P", (0, -1.0))
    b.rod("rod", O, P, mass=2.0)
    b.revolute("hinge", O, "ground", "rod")
    b.torsion_spring("spring", "hinge", k=5.0, c=0.0)
    b.gravity((0, -9.81))
    mech = b.build()
    s = lx.linearize(mech, lx.static_equilibrium(mech), "mcs").eigenvalues()
    assert np.allclose(np.abs(s), math.sqrt((5.0 + 2.0 * 9.81 / 2) / (2.0 / 3)), rtol=1e-12)
    # a point mass on a hardening spring T = k1 (ℓ − ℓ0) + k3 (ℓ − ℓ0)³ under gravity: stiffness k1 + 3 k3 δ²
    b = mb.Planar("hardening")
    A, P = b.ground("A", (0, 0)), b.point("P", (0, -1.0))
    b.point_mass("bob", P, mass=1.0)
    b.prismatic("slide", "ground", "bob", (0, 1))
    b.spring("spring", A, P, law=lambda length, rate: 10.0 * (length - 1.0) + 1000.0 * (length - 1.0) ** 3)
    b.gravity((0, -9.81))
    mech = b.build()
    op = lx.static_equilibrium(mech)
    delta = -op.q[mech.index("slide")]  # 10 δ + 1000 δ³ = 9.81
    assert 10 * delta + 1000 * delta**3 == pytest.approx(9.81, rel=1e-12)
    s = lx.linearize(mech, op, "rcs").eigenvalues()
    assert np.allclose(np.abs(s), math.sqrt(10 + 3000 * delta**2), rtol=1e-10)


def test_cylindrical_joint_leaves_a_slide_and_a_turn():
    # a box on a vertical shaft: it turns and slides along z; a spring on the slide, gravity: one oscillator
    # s² = −k/m, and the free turn (a double zero)
    b = mb.Spatial("cyl")
    O, uz = b.ground("O", (0, 0, 0)), b.ground_vector("uz", (0, 0, 1))
    Q, ux, uy = b.point("Q", (0, 0, 0.5)), b.vector("ux", (1, 0, 0)), b.vector("uy", (0, 1, 0))
    b.body("collar", [Q, ux, uy, uz], mass=3.0, inertia=np.diag([0.1, 0.1, 0.2]))
    b.cylindrical("sleeve", O, Q, uz, "ground", "collar")
    b.spring("spring", O, Q, k=300.0)
    b.gravity((0, 0, -9.81))
    mech = b.build()
    op = lx.static_equilibrium(mech)
    assert op.q[mech.index("sleeve")] == pytest.approx(-3.0 * 9.81 / 300.0, rel=1e-12)
    s = lx.linearize(mech, op, "mcs").eigenvalues()
    assert s.size == 4 and np.sum(np.abs(s) < 1e-6) == 2
    assert np.allclose(np.sort(np.abs(s))[2:], math.sqrt(300.0 / 3.0), rtol=1e-12)


def test_flyball_A05_simulated_in_the_inertial_frame_matches_the_specification():
    """The free governor released at ω = 2π (omega = 0: no rotating frame), against the A05 specification's
    values from an rtol 1e-9 simulation that matches the BOS "OpenSim vs reference" plot: s(0.5) = 0.743249,
    s(1) = 0.501421 m."""
    mech = flyball.build(free=1, omega=0.0)
    n = mech.n
    q0, qd0 = np.array(mech.q_guess), np.zeros(n)
    for k, name in enumerate(mech.coordinates):  # every point and vector turning at 2π about z
        if name.endswith("_x"):
            qd0[k], qd0[k + 1] = -2 * np.pi * q0[k + 1], 2 * np.pi * q0[k]
    rhs, jac = index1_with_jacobian(mech, 50.0)  # the stiff springs need an implicit method
    sol = solve_ivp(rhs, (0, 1.0), np.concatenate([q0, qd0]), method="Radau", rtol=1e-9, atol=1e-11, jac=jac,
                    t_eval=[0.5, 1.0])
    height = sol.y[mech.index("S_z")]
    assert height == pytest.approx([0.743249, 0.501421], abs=2e-6)


def test_pendulum_A01_nonlinear_fmu_follows_the_published_trajectory(tmp_path):
    fmpy = pytest.importorskip("fmpy")
    mech = pendulum.build()
    path = lx.export_nonlinear_fmu(mech, tmp_path / "a01.fmu")
    res = fmpy.simulate_fmu(str(path), stop_time=5.0, start_values={"P1_x": -1.0, "P1_y": 0.0}, output=["x", "y"],
                            output_interval=0.5, relative_tolerance=1e-10)
    ref = np.loadtxt(A01)
    ref = ref[ref[:, 0] <= 5.0]
    sim = np.column_stack([np.interp(ref[:, 0], res["time"], res[k]) for k in ("x", "y")])
    assert np.max(np.abs(sim - ref[:, 1:])) < 2e-6  # measured 6.5e-7: the penalty ODE and the file's 6 digits


@pytest.mark.slow
def test_fourbar_A02_follows_the_published_N40_trajectory_to_the_first_singular_passage():
    """MBS benchmark A02 (N = 40, no springs, released upright with ẋ(B0) = 1 m/s) against the library's
    ADAMS reference of B0 (A02_reference_B0_N40.txt, 6 digits), up to t = 0.65 s: the linkage is singular at
    the horizontal (t ≈ 0.72 s), where the index-1 form used here breaks down (the DOF count jumps)."""
    mech = fourbar.build(N=40, k=0.0, phi_guess=math.pi / 2)
    q0 = np.array(mech.q_guess)
    qd0 = np.zeros(mech.n)
    qd0[0 : 2 * 41 : 2] = 1.0  # every B_i moves at +1 m/s along x: each crank turns at −1 rad/s
    qd0[mech.index("phi")] = -1.0
    ref = np.loadtxt(DATA / "A02_reference_B0_N40.txt")
    ref = ref[ref[:, 0] <= 0.65]
    sol = solve_ivp(index1(mech, 20.0), (0, 0.65), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-10,
                    atol=1e-12, t_eval=ref[:, 0])
    B0 = sol.y[[mech.index("xB0"), mech.index("yB0")]].T
    assert np.max(np.abs(B0 - ref[:, 1:])) < 1e-5  # measured 4.8e-7 (the file's 6 digits)


def test_a_driven_cart_leaves_the_pole_as_a_compound_pendulum():
    # the cart-pole with its cart position driven (x = 0): the pole alone, s² = −(m g L/2)/(m L²/3) = −3g/(2L);
    # the drive's multiplier is the force holding the cart (zero at rest)
    b = cartpole.model()
    b.drive("x", 0.0 * b.t)
    mech = b.build()
    op = lx.static_equilibrium(mech, {"T_x": 0.0, "T_y": -0.5})
    for method in lx.METHODS:
        s, bound, lin = eig(mech, op, method)
        assert lin.dof == 1
        err = np.abs(np.abs(s) - math.sqrt(3 * 9.81 / (2 * 0.5)))
        assert np.all(err <= bound) and (method == "ucs" or np.all(err < 1e-12))


def test_spherical_pendulum_has_a_double_pair():
    b = mb.Spatial("spherical")
    O, P = b.ground("O", (0, 0, 0)), b.point("P", (0, 0, -0.8), guess=(0.1, 0.05, -0.7))
    b.point_mass("bob", P, mass=2.0)
    b.link("rod", O, P)
    b.gravity((0, 0, -9.81))
    mech = b.build()
    op = lx.static_equilibrium(mech)
    assert np.allclose(op.q, [0, 0, -0.8], atol=1e-14)
    for method in lx.METHODS:
        s, bound, lin = eig(mech, op, method)
        assert lin.dof == 2 and s.size == 4
        err = np.abs(np.abs(s) - math.sqrt(9.81 / 0.8))
        assert np.all(err <= bound) and (method == "ucs" or np.all(err < 1e-12))


def _four_bar_with(extra):
    """The builder's one-loop four-bar, with ``extra(b)`` added before the build."""
    b = mb.Planar("loose")
    A0, A1 = b.ground("A0", (0, 0)), b.ground("A1", (1, 0))
    B0, B1 = b.point("B0", (0, 1)), b.point("B1", (1, 1))
    for name, (p, q) in {"crank0": (A0, B0), "crank1": (A1, B1), "coupler": (B0, B1)}.items():
        b.rod(name, p, q, mass=1.0)
    b.gravity((0, -9.81))
    extra(b)
    return b.build()


def _rod(b, name="extra", at=2.0):
    b.rod(name, b.point(f"{name}_a", (at, 0)), b.point(f"{name}_b", (at + 1, 0)), mass=1.0)


@pytest.mark.parametrize("extra, match", [
    (_rod, "body 'extra' is connected to nothing that holds it"),
    (lambda b: (_rod(b, "a", 2.0), b.rod("b", "a_b", b.point("c", (4, 0)), mass=1.0)),
     "bodies 'a', 'b' (joined only to each other) are connected to nothing"),
    (lambda b: (_rod(b, "a", 2.0), _rod(b, "b", 5.0), b.spring("s", "a_a", "b_b", k=10.0)),
     "bodies 'a', 'b' (joined only to each other)"),  # a spring between them holds neither
    (lambda b: (_rod(b), b.angle_coordinate("th", "B0", "extra_a")), "body 'extra'"),  # an angle holds nothing
    (lambda b: (_rod(b), b.force("extra_a", (b.input("F"), 0.0))), "body 'extra'"),  # nor an input force
])
def test_a_body_connected_to_nothing_is_named_at_build_time(extra, match):
    """It used to surface as 'the Newton matrix is singular there (a singular configuration?)'."""
    with pytest.raises(lx.ModelError, match=match.replace("(", r"\(").replace(")", r"\)")):
        _four_bar_with(extra)


@pytest.mark.parametrize("extra", [
    lambda b: (_rod(b), b.spring("s", "A1", "extra_a", k=50.0), b.spring("t", "A1", "extra_b", k=50.0)),
    lambda b: (_rod(b), b.link("l", "B1", "extra_a"), b.spring("s", "B1", "extra_b", k=50.0)),
    lambda b: (_rod(b), b.constraint("on_line", b.position("extra_a")[1]),  # both ends on the x axis
               b.constraint("on_line2", b.position("extra_b")[1])),
    lambda b: (_rod(b), b.force("extra_a", (-10.0 * (b.position("extra_a")[0] - 2.0), 0.0))),  # a force field
    lambda b: (_rod(b), b.free("flight", "extra")),  # declared floating
])
def test_what_holds_a_body(extra):
    mech = _four_bar_with(extra)
    assert "extra_a_x" in mech.coordinates


def test_a_free_body_is_declared():
    """A point mass in flight, its thrust u = m g: a hover equilibrium, double integrators."""
    b = mb.Planar("drone")
    P = b.point("P", (0, 0))
    b.point_mass("m", P, mass=2.0)
    b.force(P, (0.0, b.input("T")))
    b.gravity((0, -9.81))
    with pytest.raises(lx.ModelError, match="body 'm' is connected to nothing.*free\\(NAME, BODY\\)"):
        b.build()
    b.free("flight", "m")
    mech = b.build()
    op = lx.static_equilibrium(mech, u={"T": 2 * 9.81})
    assert np.all(lx.linearize(mech, op, "rcs", bounds=False).eigenvalues() == 0)
    with pytest.raises(lx.ModelError, match="expected a body to float, received the ground"):
        b.free("ground_flight", "ground")
