"""Self-checks of tests/closed_forms_mbs.py, each against a second route that does not use the formula
it checks:

* mass matrices are rebuilt from Cartesian point-mass quadratures of each body, whose first and second
  moments match the uniform rod or box exactly, with velocities from ``mpmath.diff`` of the point
  positions;
* stiffnesses are rebuilt as ``mpmath.diff`` of a potential computed from the positions;
* eigenvalues are recomputed with numpy (``eig`` of the first-order state matrix, or ``roots``);
* transfer functions are recomputed by a numpy linear solve;
* Bricard's loop closure is checked to 1e-25. Its one-DOF relation is solved afresh with
  ``scipy.optimize.least_squares`` on the raw 6R loop equations, without using the relation.
"""

import math

import mpmath
import numpy as np
import pytest
from closed_forms_mbs import (
    BRICARD_AXES,
    BRICARD_POINTS,
    bricard,
    bricard_chain,
    bricard_kinematics,
    bricard_relation,
    cartpole,
    cartpole_energies,
    slider_crank,
    slider_crank_energies,
)
from scipy.optimize import least_squares

DPS = 40
with mpmath.workdps(DPS):
    TIGHT = mpmath.mpf(10) ** -25
    G0 = mpmath.mpf("9.81")


def _jacobian(pos, q):
    """d pos / d q (list of coordinate functions -> matrix), by mpmath.diff, one column per coordinate."""
    cols = []
    for j in range(len(q)):
        def comp(t, j=j):
            qq = list(q)
            qq[j] = t
            return pos(qq)
        cols.append([mpmath.diff(lambda t, i=i: comp(t)[i], q[j]) for i in range(len(pos(q)))])
    return cols


def _mass_matrix(points, q):
    """sum_p m_p J_p^T J_p for points = [(m_p, position function of q)]."""
    n = len(q)
    M = mpmath.matrix(n, n)
    for m, pos in points:
        J = _jacobian(pos, q)
        for a in range(n):
            for b in range(n):
                M[a, b] += m * sum(x * y for x, y in zip(J[a], J[b]))
    return M


def _rod_points(m, end, direction, L):
    """Two-point Gauss quadrature of a uniform rod: masses m/2 at L/2 +- L/(2 sqrt 3) from ``end``. It has
    the same mass, centre and inertia m L^2/12 as the rod."""
    off = [L / 2 - L / (2 * mpmath.sqrt(3)), L / 2 + L / (2 * mpmath.sqrt(3))]
    return [(m / 2, lambda q, o=o: [e + o * d for e, d in zip(end(q), direction(q))]) for o in off]


# ------------------------------------------------------------------------------------------- cart-pole

@pytest.mark.parametrize("upright", [True, False])
def test_cartpole_matrices_from_points(upright):
    with mpmath.workdps(DPS):
        mc, mp_, L, g = mpmath.mpf(1), mpmath.mpf("0.2"), mpmath.mpf("0.5"), G0
        sig = 1 if upright else -1
        cart = (mc, lambda q: [q[0], mpmath.mpf(0)])
        pole = _rod_points(mp_, lambda q: [q[0], mpmath.mpf(0)],
                           lambda q: [-sig * mpmath.sin(q[1]), sig * mpmath.cos(q[1])], L)
        q0 = [mpmath.mpf(0), mpmath.mpf(0)]
        M = _mass_matrix([cart] + pole, q0)

        def V(q):
            return sum(m * g * pos(q)[1] for m, pos in pole)

        K = mpmath.matrix(2, 2)
        for a in range(2):
            for b in range(2):
                order = [0, 0]
                order[a] += 1
                order[b] += 1
                K[a, b] = mpmath.diff(lambda x, th: V([x, th]), (0, 0), tuple(order))
        ref = cartpole(upright=upright, dps=DPS)
        assert mpmath.mnorm(M - ref["M"], 1) < TIGHT
        assert mpmath.mnorm(K - ref["K"], 1) < TIGHT
        # equilibrium: the potential's gradient vanishes at theta = 0
        assert abs(mpmath.diff(lambda th: V([0, th]), 0)) < TIGHT
        # the written-out energies agree with the point quadrature away from the equilibrium too
        q1 = [mpmath.mpf("0.1"), mpmath.mpf("0.7")]
        M1 = _mass_matrix([cart] + pole, q1)
        for a in range(2):
            for b in range(2):
                order = [0, 0]
                order[a] += 1
                order[b] += 1
                Tab = mpmath.diff(lambda u, v: cartpole_energies(q1, (u, v), upright=upright)[0], (0, 0), tuple(order))
                assert abs(Tab - M1[a, b]) < TIGHT
        assert abs(cartpole_energies(q1, (0, 0), upright=upright)[1] - V(q1)) < TIGHT


def _state_matrix(M, C, K):
    M, C, K = (np.array(X.tolist(), dtype=float) for X in (M, C, K))
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])


@pytest.mark.parametrize("upright", [True, False])
@pytest.mark.parametrize("b", [0.0, 0.7])
def test_cartpole_eigenvalues_and_transfer_functions(upright, b):
    ref = cartpole(b=b, upright=upright, dps=DPS)
    eig = np.array([complex(z) for z in ref["eigenvalues"]])
    num = np.linalg.eigvals(_state_matrix(ref["M"], ref["C"], ref["K"]))
    assert np.allclose(np.sort_complex(eig), np.sort_complex(num), atol=1e-6)
    assert [(z.imag, z.real) for z in ref["eigenvalues"]] == sorted((z.imag, z.real) for z in ref["eigenvalues"])
    # the characteristic polynomial vanishes at the mpmath roots (tight)
    with mpmath.workdps(DPS):
        for z in ref["eigenvalues"]:
            A = ref["M"] * z**2 + ref["C"] * z + ref["K"]
            assert abs(mpmath.det(A)) < TIGHT
    L = 0.5
    sig = 1 if upright else -1
    for s in (1j, 0.3 + 2j, -1.5 + 0.2j, 4.0):
        G = cartpole(b=b, upright=upright, s=s, dps=DPS)["G"]
        M, C, K = (np.array(X.tolist(), dtype=float) for X in (ref["M"], ref["C"], ref["K"]))
        resp = np.linalg.solve(M * s**2 + C * s + K, np.array([1.0, 0.0]))
        # tip x = x - sig L sin(theta): its derivative row at theta = 0 by central difference
        tip = lambda x, th: x - sig * L * math.sin(th)
        row_tip = np.array([(tip(1e-6, 0) - tip(-1e-6, 0)) / 2e-6, (tip(0, 1e-6) - tip(0, -1e-6)) / 2e-6])
        assert complex(G["x"]) == pytest.approx(resp[0], rel=1e-10, abs=1e-14)
        assert complex(G["theta"]) == pytest.approx(resp[1], rel=1e-10, abs=1e-14)
        assert complex(G["tip_x"]) == pytest.approx(row_tip @ resp, rel=1e-8, abs=1e-12)


def test_cartpole_default_numbers():
    up = cartpole(dps=DPS)["eigenvalues"]
    down = cartpole(upright=False, dps=DPS)["eigenvalues"]
    with mpmath.workdps(DPS):
        w = mpmath.sqrt(mpmath.mpf("0.5886") / mpmath.mpf("0.0175"))  # (M+m) m g L/2 / ((M+m) m L^2/3 - (mL/2)^2)
        assert abs(up[3] - w) < TIGHT and abs(up[0] + w) < TIGHT and up[1] == 0 and up[2] == 0
        assert abs(down[3] - 1j * w) < TIGHT and abs(down[0] + 1j * w) < TIGHT


# ---------------------------------------------------------------------------------------- slider-crank

def _slider_crank_points(r, l, m1, m2, m3):
    A = lambda q: [r * mpmath.cos(q[0]), r * mpmath.sin(q[0])]
    B = lambda q: [r * mpmath.cos(q[0]) + mpmath.sqrt(l**2 - r**2 * mpmath.sin(q[0])**2), mpmath.mpf(0)]
    crank = _rod_points(m1, lambda q: [0, 0], lambda q: [mpmath.cos(q[0]), mpmath.sin(q[0])], r)
    rod = _rod_points(m2, A, lambda q: [(b - a) / l for a, b in zip(A(q), B(q))], l)
    return A, B, crank, rod, (m3, B)


@pytest.mark.parametrize("c", [0.0, 3.0])
def test_slider_crank_against_points(c):
    with mpmath.workdps(DPS):
        r, l, m1, m2, m3, k, x0, g = (mpmath.mpf(v) for v in ("0.2", "0.5", "1", "1.5", "2", "1000", "0.5", "9.81"))
        A, B, crank, rod, slider = _slider_crank_points(r, l, m1, m2, m3)

        def V(th):
            q = [th]
            grav = sum(m * g * pos(q)[1] for m, pos in crank + rod)
            return grav + k * (B(q)[0] - x0) ** 2 / 2

        ref = slider_crank(c=c, dps=DPS)
        th = ref["theta"]
        # loop closure |AB| = l and y_B = 0, x_B > 0
        assert abs(mpmath.sqrt(sum((a - b) ** 2 for a, b in zip(A([th]), B([th])))) - l) < TIGHT
        assert B([th])[0] > 0 and abs(B([th])[0] - ref["x_B"]) < TIGHT
        assert abs(mpmath.diff(V, th)) < TIGHT                       # equilibrium residual
        assert abs(mpmath.diff(V, th, 2) - ref["stiffness"]) < TIGHT  # V''
        M = _mass_matrix(crank + rod + [slider], [th])
        assert abs(M[0, 0] - ref["m_eff"]) < TIGHT
        t1 = mpmath.mpf("-2.1")                                      # the written-out energies elsewhere
        T1, V1 = slider_crank_energies(t1, 1)
        assert abs(2 * T1 - _mass_matrix(crank + rod + [slider], [t1])[0, 0]) < TIGHT
        assert abs(V1 - V(t1)) < TIGHT
        assert abs(mpmath.diff(lambda t: B([t])[0], th) - ref["dxB"]) < TIGHT
        assert abs(ref["damping"] - c * ref["dxB"] ** 2) < TIGHT
        # every reported root is an equilibrium, and the chosen one is the nearest to the guess
        for t in ref["equilibria"]:
            assert abs(mpmath.diff(V, t)) < mpmath.mpf(10) ** -20
        assert all(abs(th - 1) <= abs(t - 1) for t in ref["equilibria"])
    m, cc, kk = float(ref["m_eff"]), float(ref["damping"]), float(ref["stiffness"])
    assert np.allclose(np.sort_complex(np.roots([m, cc, kk])),
                       np.sort_complex(np.array([complex(z) for z in ref["eigenvalues"]])), rtol=1e-12)
    for s in (2j, 1 + 5j):
        G = slider_crank(c=c, s=s, dps=DPS)["G"]
        gth = 1 / (m * s**2 + cc * s + kk)
        assert complex(G["theta"]) == pytest.approx(gth, rel=1e-12)
        assert complex(G["x_B"]) == pytest.approx(float(ref["dxB"]) * gth, rel=1e-12)


def test_slider_crank_default_numbers():
    ref = slider_crank(dps=DPS)
    assert ref["stable"] and len(ref["equilibria"]) == 4
    assert float(ref["theta"]) == pytest.approx(1.3580596627239, abs=1e-12)
    assert float(ref["eigenvalues"][1].imag) == pytest.approx(16.040020197533, abs=1e-10)


# -------------------------------------------------------------------------------------------- Bricard

def _loop_residual(angles):
    R6, p6 = bricard_chain(angles)[5][:2]
    return max([abs(R6[i][j] - (i == j)) for i in range(3) for j in range(3)] + [abs(x) for x in p6])


def test_bricard_closure_and_stated_relation():
    with mpmath.workdps(DPS):
        for branch in ("small", "large"):
            for phi in mpmath.linspace(-mpmath.pi / 6 + mpmath.mpf("1e-3"), 7 * mpmath.pi / 6 - mpmath.mpf("1e-3"), 15):
                kin = bricard_kinematics(phi, branch)
                assert kin["closure"] < TIGHT
                assert _loop_residual(kin["angles"]) < TIGHT
                # rods keep their unit length; the joint points are where the table says at the ground
                P = kin["points"]
                for i in range(5):
                    assert abs(mpmath.sqrt(sum((a - b) ** 2 for a, b in zip(P[i], P[i + 1]))) - 1) < TIGHT
                assert max(abs(a - b) for a, b in zip(P[5], BRICARD_POINTS[5])) < TIGHT
                # the stated relation u w^2 + (u + 1)^2 w + u = 0
                u, w = mpmath.tan(phi / 2), mpmath.tan(kin["psi"] / 2)
                assert abs(u * w**2 + (u + 1) ** 2 * w + u) < TIGHT * (1 + abs(w)) ** 2
                # the stated small-root formula on the small branch
                if branch == "small":
                    ws = -2 * u / ((u + 1) ** 2 + mpmath.sqrt((u**2 + 1) * (u**2 + 4 * u + 1)))
                    assert abs(ws - w) < TIGHT
                # dpsi/dphi against mpmath.diff of the relation
                assert abs(mpmath.diff(lambda t, b=branch: bricard_relation(t, b)[0], phi) - kin["dpsi"]) < TIGHT * 1e3
        # off the relation the loop does not close (the relation is not vacuous)
        assert _loop_residual([0.3, -0.2, 0.3, -0.2, 0.3, -0.2]) > 1e-3


def _chain_np(angles):
    """The same 6R chain, written with numpy 4x4 homogeneous matrices (an independent implementation)."""
    T = np.eye(4)
    for a, P, t in zip(BRICARD_AXES, BRICARD_POINTS, angles):
        a, P = np.array(a, float), np.array(P, float)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        R = np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K
        E = np.eye(4)
        E[:3, :3], E[:3, 3] = R, P - R @ P
        T = T @ E
    return T


def test_bricard_relation_from_raw_loop_equations():
    """Given theta_1 = phi, solve the loop g_6 = I for theta_2..theta_6 without using the relation."""
    guess = np.zeros(5)
    for phi in np.linspace(0.05, 3.0, 12):                       # continuation from the assembly point
        res = least_squares(lambda x, phi=phi: (_chain_np(np.r_[phi, x]) - np.eye(4))[:3].ravel(), guess,
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        guess = res.x
        assert np.abs(res.fun).max() < 1e-12
        psi = float(bricard_relation(phi, "small")[0])
        assert np.allclose(res.x, [psi, phi, psi, phi, psi], atol=1e-9)


def _box_points(k):
    """8-point quadrature of rod k (1 kg, 1 x 0.1 x 0.1 box): masses 1/8 at the centre +- h/sqrt(3) along each
    edge direction; it reproduces the box's mass, centre and full inertia tensor."""
    P0, P1 = np.array(BRICARD_POINTS[k], float), np.array(BRICARD_POINTS[k + 1], float)
    e = P1 - P0
    others = [v for v in np.eye(3) if abs(v @ e) < 0.5]
    pts = []
    h = [mpmath.mpf(1) / 2, mpmath.mpf(1) / 20, mpmath.mpf(1) / 20]
    dirs = [e] + others
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                off = [sum(sgn * hh / mpmath.sqrt(3) * d[i] for sgn, hh, d in zip((sx, sy, sz), h, dirs))
                       for i in range(3)]
                pts.append([(mpmath.mpf(int(a)) + mpmath.mpf(int(b))) / 2 + o for a, b, o in zip(P0, P1, off)])
    return pts


def test_bricard_energies_from_points():
    with mpmath.workdps(DPS):
        boxes = [_box_points(k) for k in range(5)]

        def world(phi, k, x):
            psi = bricard_relation(phi)[0]
            R, p = bricard_chain([phi, psi, phi, psi, phi])[k][:2]
            return [sum(R[i][j] * x[j] for j in range(3)) + p[i] for i in range(3)]

        def V(phi):
            return sum(G0 * world(phi, k, x)[1] / 8 for k in range(5) for x in boxes[k])

        for phi in (mpmath.mpf("0.3"), mpmath.pi / 2, mpmath.mpf("2.2")):
            kin = bricard_kinematics(phi)
            meff = sum(sum(mpmath.diff(lambda t, k=k, x=x, i=i: world(t, k, x)[i], phi) ** 2 for i in range(3)) / 8
                       for k in range(5) for x in boxes[k])
            assert abs(meff - kin["m_eff"]) < TIGHT
            assert abs(V(phi) - kin["V"]) < TIGHT
            assert abs(mpmath.diff(V, phi) - kin["dV"]) < TIGHT


def test_bricard_equilibria_and_oscillation():
    ref = bricard(s=0.5 + 1j, dps=DPS)
    with mpmath.workdps(DPS):
        eqs = ref["equilibria"]
        assert len(eqs) == 2 and sorted(e["stable"] for e in eqs) == [False, True]
        r3 = mpmath.sqrt(3)
        assert abs(ref["phi"] - mpmath.pi / 2) < TIGHT and abs(ref["psi"] + mpmath.pi / 6) < TIGHT
        assert ref["branch"] == "small"
        assert abs(ref["V"] + 2 * r3 * G0) < TIGHT
        assert abs(ref["V2"] - r3 * G0 / 6) < TIGHT
        assert abs(ref["m_eff"] - mpmath.mpf(4411) / 2400) < TIGHT
        # V'' against a central difference of the exact dV (independent of mpmath.diff's own step)
        h = mpmath.mpf(10) ** -12
        fd = (bricard_kinematics(ref["phi"] + h)["dV"] - bricard_kinematics(ref["phi"] - h)["dV"]) / (2 * h)
        assert abs(fd - ref["V2"]) < mpmath.mpf(10) ** -20
        expected = [ref["P3"], [0, -r3 / 2, -mpmath.mpf(1) / 2]]
        assert max(abs(a - b) for a, b in zip(*expected)) < TIGHT
        pts = [[0, 0, 0], [0, 0, -1], [0, -r3 / 2, -0.5], [0, -r3, 0], [0, -r3 / 2, 0.5], [0, 0, 1]]
        assert max(abs(a - b) for P, Q in zip(ref["points"], pts) for a, b in zip(P, Q)) < TIGHT
        un = next(e for e in eqs if not e["stable"])
        assert abs(un["phi"] - mpmath.pi / 2) < TIGHT and abs(un["psi"] - 7 * mpmath.pi / 6) < TIGHT
        assert abs(un["V"] - 2 * r3 * G0) < TIGHT
    # numpy check of the 1-DOF linear system and its transfer function
    m, k = float(ref["m_eff"]), float(ref["V2"])
    assert np.allclose(np.sort_complex(np.roots([m, 0, k])),
                       np.sort_complex(np.array([complex(z) for z in ref["eigenvalues"]])), rtol=1e-13)
    assert float(ref["period"]) == pytest.approx(2 * math.pi / math.sqrt(400 * math.sqrt(3) * 9.81 / 4411), rel=1e-13)
    s = 0.5 + 1j
    assert complex(ref["G"]["phi"]) == pytest.approx(1 / (m * s**2 + k), rel=1e-13)
    assert complex(ref["G"]["P3x"]) == pytest.approx(-0.5 / (m * s**2 + k), rel=1e-13)


def test_bricard_V_along_cycle_dense():
    """A dense float sweep of V over the whole cycle (both branches) has its minimum and maximum at the two
    reported equilibria and no other interior critical point."""
    phis = np.linspace(-math.pi / 6 + 1e-9, 7 * math.pi / 6 - 1e-9, 241)
    with mpmath.workdps(15):
        Vs = {b: np.array([float(bricard_kinematics(p, b)["V"]) for p in phis]) for b in ("small", "large")}
    cycle = np.r_[Vs["small"], Vs["large"][::-1]]
    d = np.sign(np.diff(cycle))
    assert np.count_nonzero(d[1:] != d[:-1]) == 2          # one minimum and one maximum on the closed cycle
    assert cycle.min() == pytest.approx(-2 * math.sqrt(3) * 9.81, abs=1e-3)
    assert phis[np.argmin(Vs["small"])] == pytest.approx(math.pi / 2, abs=0.02)
