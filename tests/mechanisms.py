"""Small mechanisms used by the tests (not part of the gallery).

``swinging_bar``: a rigid bar whose end P = (x, y) slides on a circle whose
centre oscillates in time, with the bar angle th: q = (x, y, th), a
q-dependent mass matrix, quadratic-velocity forces, damping, a torque input
and a rheonomic constraint, so that every term of Eqs. 5, 10 and 15 is
non-zero at a moving operating point.
"""

import math

import casadi as ca
import numpy as np

import linexport as lx

A, W, RADIUS = 0.3, 1.7, 1.2  # constraint: (x - A sin(W t))^2 + y^2 - RADIUS^2 = 0


def swinging_bar():
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    u, t = ca.SX.sym("u"), ca.SX.sym("t")
    p = ca.SX.sym("p", 4)
    m, d, Ic, c = p[0], p[1], p[2], p[3]
    x, y, th = q[0], q[1], q[2]
    M = ca.SX(3, 3)
    M[0, 0] = M[1, 1] = m
    M[0, 2] = M[2, 0] = -m * d * ca.sin(th)
    M[1, 2] = M[2, 1] = m * d * ca.cos(th)
    M[2, 2] = Ic + m * d**2
    kinetic = 0.5 * ca.mtimes([qd.T, M, qd])
    quad = ca.jtimes(ca.mtimes(M, qd), q, qd) - ca.gradient(kinetic, q)
    gravity = ca.vertcat(0, -9.81 * m, -9.81 * m * d * ca.cos(th))
    f = gravity - quad + ca.vertcat(-2.0 * x, 0, -c * qd[2] + u)
    phi = (x - A * ca.sin(W * t)) ** 2 + y**2 - RADIUS**2
    params = [lx.Parameter("m", 2.0), lx.Parameter("d", 0.4), lx.Parameter("Ic", 0.3), lx.Parameter("c", 0.5)]
    return lx.mechanism("swinging_bar", q=q, qd=qd, M=M, f=f, phi=phi, u=u, inputs=["tau"], p=p,
                        parameters=params, t=t, coordinates=["x", "y", "th"], q_guess=[RADIUS, 0.0, -1.0])


def swinging_bar_state(t=0.4, beta=-1.1, beta_dot=0.7, th=-0.8, th_dot=1.3):
    """A state that satisfies the position and velocity constraints at time t."""
    x = A * math.sin(W * t) + RADIUS * math.cos(beta)
    y = RADIUS * math.sin(beta)
    xd = A * W * math.cos(W * t) - RADIUS * math.sin(beta) * beta_dot
    yd = RADIUS * math.cos(beta) * beta_dot
    return np.array([x, y, th]), np.array([xd, yd, th_dot]), t
