"""Every derivative the linearizers use, checked against central finite differences.

The library uses CasADi's exact derivatives only; these tests difference the
underlying functions numerically (step h, error O(h^2)) and compare.
"""

import numpy as np
import pytest

import linexport as lx
from linexport import terms
from linexport.linearize.partition import partition
from linexport.matrices import to_dense
from mechanisms import swinging_bar, swinging_bar_state
from linexport.models import fourbar

H = 1e-6


def fd(fun, x, h=H):
    """Central-difference Jacobian of a vector function."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.array(cols).T.reshape(-1, x.size)


def close(a, b, rtol=1e-6, atol=1e-6):
    a = to_dense(a)
    np.testing.assert_allclose(a, np.asarray(b).reshape(a.shape), rtol=rtol, atol=atol)


def vec(x):
    return np.array(x, dtype=float).reshape(-1)


@pytest.fixture(params=["fourbar", "swinging_bar"])
def state(request):
    """A mechanism and a generic (non-equilibrium, moving) state."""
    rng = np.random.default_rng(1)
    if request.param == "fourbar":
        mech = fourbar.build(N=2, c=0.7)
        q = fourbar.configuration(2, 1.9) + 0.01 * rng.standard_normal(7)
        return mech, q, 0.3 * rng.standard_normal(7), np.array([0.4]), 0.0, rng.standard_normal(mech.m)
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    return mech, q, qd, np.array([0.4]), t, rng.standard_normal(mech.m)


def test_first_order_terms(state):
    mech, q, qd, u, t, lam = state
    g, p = mech.graph, mech.parameter_values
    T = terms.first_order_terms(mech, q, qd, u, t, lam)
    close(T.M, g.M_fun(q, p))
    close(T.f_q, fd(lambda x: vec(g.f_fun(x, qd, u, p, t)), q))
    close(T.f_qd, fd(lambda x: vec(g.f_fun(q, x, u, p, t)), qd))
    close(T.f_u, fd(lambda x: vec(g.f_fun(q, qd, x, p, t)), u))
    close(T.phi_q, fd(lambda x: vec(g.phi_fun(x, p, t)), q))
    # H(lambda) = d(Phi_q^T lambda)/dq, differencing the (checked) Jacobian
    close(T.H, fd(lambda x: terms.first_order_terms(mech, x, qd, u, t, lam).phi_q.T @ lam, q), rtol=1e-5)


@pytest.mark.parametrize("penalty", [False, True])
def test_first_order_directions(state, penalty):
    """The bounds' k directional derivatives in one forward-mode call equal central differences of the
    first-order terms (with penalty, λ = k ∘ Φ(q) moving with q) along each direction."""
    mech, q, qd, u, t, lam = state
    k = np.abs(lam) * 1e3 if penalty else lam
    D = np.random.default_rng(2).standard_normal((3, mech.n))
    got = terms.first_order_directions(mech, q, qd, u, t, k, D, penalty=penalty)

    def at(x):
        return terms.penalty_first_order_terms(mech, x, qd, u, t, k)[0] if penalty else \
            terms.first_order_terms(mech, x, qd, u, t, k)

    for j, d in enumerate(D):
        plus, minus = at(q + H * d), at(q - H * d)
        for field, key in (("M", "M"), ("f", "f"), ("f_q", "f_q"), ("f_qd", "f_qd"), ("phi", "Phi"),
                           ("phi_q", "Phi_q"), ("H", "H")):
            ref = (getattr(plus, field) - getattr(minus, field)) / (2 * H)
            close(got[key][j], to_dense(ref) if hasattr(ref, "toarray") else ref, rtol=1e-5,
                  atol=1e-6 * max(1.0, float(np.abs(to_dense(ref) if hasattr(ref, "toarray") else ref).max())))


def test_mass_acceleration_jacobian():
    mech = swinging_bar()
    q, _, _ = swinging_bar_state()
    qdd = np.array([0.3, -1.2, 2.0])
    p = mech.parameter_values
    close(terms.mass_acceleration_jacobian(mech, q, qdd),
          fd(lambda x: np.array(mech.graph.M_fun(x, p)) @ qdd, q))


def phi_rates_fd(mech, q, qd, qdd, t, h=1e-4):
    """Phi, Phi_dot, Phi_ddot along q(tau) = q + tau qd + tau^2/2 qdd, by differences in tau."""
    p = mech.parameter_values

    def phi(tau):
        return vec(mech.graph.phi_fun(q + tau * qd + 0.5 * tau**2 * qdd, p, t + tau))

    return phi(0), (phi(h) - phi(-h)) / (2 * h), (phi(h) - 2 * phi(0) + phi(-h)) / h**2


def test_constraint_rates():
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    phi, phi_dot, gamma = terms.constraint_rates(mech, q, qd, t)
    _, dot_fd, ddot_fd = phi_rates_fd(mech, q, qd, np.zeros(3), t)
    close(phi_dot, dot_fd, rtol=1e-6)
    close(-gamma, ddot_fd, rtol=1e-5, atol=1e-5)


def test_penalty_terms(state):
    """H3 of Eq. 12 against an independent evaluation, and K_p, C_p, M_p, F_p against differences of H3."""
    mech, q, qd, u, t, _ = state
    qdd = np.linspace(-1, 1, mech.n)
    xi, theta, omega = 1e3 * np.ones(mech.m), 20 * np.ones(mech.m), 100 * np.ones(mech.m)
    fun = terms.penalty_function(mech)
    p = mech.parameter_values

    def H3(q_, qd_, qdd_, u_):
        return vec(fun(q_, qd_, qdd_, u_, p, t, xi, theta, omega)[0])

    H3_0, K, C, M, F, _ = fun(q, qd, qdd, u, p, t, xi, theta, omega)
    phi, dphi, ddphi = phi_rates_fd(mech, q, qd, qdd, t)
    T = terms.first_order_terms(mech, q, qd, u, t, np.zeros(mech.m))
    independent = T.M @ qdd + T.phi_q.T @ (xi * (ddphi + theta * dphi + omega * phi)) - T.f
    close(vec(H3_0), independent, rtol=1e-5, atol=1e-3)
    close(K, fd(lambda x: H3(x, qd, qdd, u), q), rtol=1e-5, atol=1e-4)
    close(C, fd(lambda x: H3(q, x, qdd, u), qd), rtol=1e-5, atol=1e-4)
    close(M, fd(lambda x: H3(q, qd, x, u), qdd), rtol=1e-5, atol=1e-4)
    close(F, -fd(lambda x: H3(q, qd, qdd, x), u), rtol=1e-5, atol=1e-4)


def test_projected_terms_fourbar_closed_form():
    """H1 (Eq. 3) with z = phi equals the closed-form equation of motion of the one-loop linkage,
    and K_r, C_r, M_r (Eq. 5, full form at a moving point) equal its derivatives."""
    N, m, l, k, l0, c = 1, 1.0, 1.0, 25.0, np.sqrt(2), 0.7
    mech = fourbar.build(N=N, c=c)
    phi0, phid, phidd = 2.0, 0.8, -0.3
    q = fourbar.configuration(N, phi0)
    T = terms.first_order_terms(mech, q, np.zeros(mech.n), np.zeros(1), 0.0, np.zeros(mech.m))
    part = partition(to_dense(T.phi_q), mech.coordinates, ("phi",), "raise", 1e-8)
    fun = terms.projected_function(mech, part.rows, part.dependent, part.independent)
    I = m * l**2 * ((N + 1) / 3 + N)

    def closed(ph, phd, phdd):
        L = l * np.sqrt(2 + 2 * np.cos(ph))
        dL = -l * np.sin(ph) / np.sqrt(2 + 2 * np.cos(ph))
        dV = 9.81 * m * l * (3 * N + 1) / 2 * np.cos(ph) + N * k * (L - l0) * dL
        return I * phdd + dV + N * c * dL**2 * phd

    args = (np.array([phid]), np.array([phidd]), np.zeros(1), mech.parameter_values, 0.0)
    H1, K, C, M, F, R, qd, qdd, V = fun(q, *args)
    assert H1.item() == pytest.approx(closed(phi0, phid, phidd), rel=1e-12)
    h = 1e-6
    assert to_dense(K).item() == pytest.approx((closed(phi0 + h, phid, phidd) - closed(phi0 - h, phid, phidd)) / (2 * h),
                                     rel=1e-7)
    assert to_dense(C).item() == pytest.approx((closed(phi0, phid + h, phidd) - closed(phi0, phid - h, phidd)) / (2 * h),
                                     rel=1e-7)
    assert to_dense(M).item() == pytest.approx(I, rel=1e-12)


def test_projected_terms_rheonomic():
    """K_r = dH1/dz along the constraint manifold (time-dependent constraint, q-dependent M)."""
    mech = swinging_bar()
    q, qd, t = swinging_bar_state()
    op = lx.operating_point(mech, q, qd, u=[0.2], t=t)
    lin = lx.linearize(mech, op, "mcs", independent=("y", "th"), eigs=None)
    part = partition(
        to_dense(terms.first_order_terms(mech, q, qd, op.u, t, op.lam).phi_q), mech.coordinates,
        ("y", "th"), "raise", 1e-8)
    fun = terms.projected_function(mech, part.rows, part.dependent, part.independent)
    from mechanisms import A, RADIUS, W

    zd, zdd = qd[1:], op.qdd[1:]
    p = mech.parameter_values

    def H1_at(z):  # q on the manifold: x from the constraint (branch x > A sin(Wt))
        x = A * np.sin(W * t) + np.sqrt(RADIUS**2 - z[0] ** 2)
        return vec(fun(np.array([x, z[0], z[1]]), zd, zdd, op.u, p, t)[0])

    close(lin.K, fd(H1_at, q[1:]), rtol=1e-6, atol=1e-6)
    close(lin.C, fd(lambda v: vec(fun(q, v, zdd, op.u, p, t)[0]), zd), rtol=1e-6)
    close(lin.M, fd(lambda v: vec(fun(q, zd, v, op.u, p, t)[0]), zdd), rtol=1e-6)
    # the reconstructed velocity q' = R z' + s is the given one
    assert lin.residuals["velocity_reconstruction"] < 1e-12
    # H1 = 0: the forward-dynamics acceleration satisfies the projected equations
    assert lin.residuals["H1"] < 1e-10


@pytest.mark.parametrize("n_p", [12, 40])
def test_split_jacobian_equals_casadi_jacobian(n_p):
    """terms.jacobian (dense rows reverse, dense columns forward, rest coloured) is CasADi's Jacobian."""
    import casadi as ca

    from linexport.models import flexible_pendulum

    mech = flexible_pendulum.build(n_p=n_p)
    g = mech.graph
    rng = np.random.default_rng(3)
    args = [0.1 * rng.standard_normal(mech.n), rng.standard_normal(mech.n), [0.3], mech.parameter_values, 0.0]
    for expr, x in ((g.f, g.q), (g.f, g.qd)):
        ours = ca.Function("a", [g.q, g.qd, g.u, g.p, g.t], [terms.jacobian(expr, x)])(*args).full()
        ref = ca.Function("b", [g.q, g.qd, g.u, g.p, g.t], [ca.jacobian(expr, x)])(*args).full()
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_split_jacobian_random_pattern():
    """A synthetic pattern with dense rows and columns, checked against finite differences."""
    import casadi as ca

    n = 300
    x = ca.MX.sym("x", n)
    rng = np.random.default_rng(0)
    c = ca.DM(rng.standard_normal(n))
    band = ca.vertcat(x[1:] * x[:-1], x[0])
    f = band + ca.vertcat(ca.dot(c, ca.sin(x)), ca.MX.zeros(n - 1)) + c * x[5] ** 2
    fun = ca.Function("f", [x], [f])
    J = ca.Function("J", [x], [terms.jacobian(f, x)])
    x0 = rng.standard_normal(n)
    close(J(x0).full(), fd(lambda v: vec(fun(v)), x0), rtol=1e-6, atol=1e-6)
