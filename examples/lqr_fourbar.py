"""LQR on the four-bar's unstable upright equilibrium, checked on the nonlinear mechanism.

With the springs at their natural length the upright configuration phi = pi/2
is an equilibrium; for N = 1 and k = 25 N/m (below the critical 39.24 N/m) it
is unstable.  The script

1. finds that equilibrium and linearizes it (MCS, phi independent): one
   positive real eigenvalue;
2. designs an LQR state feedback tau = -K [phi - pi/2, phi'] with python-control;
3. simulates the *nonlinear* linkage from a perturbed state, open and closed
   loop.  The nonlinear dynamics come from linexport's forward dynamics
   (``lx.operating_point`` solves M q'' + Phi_q^T lambda = f, Phi_q q'' = gamma
   at each state); the parallelogram geometry gives q(phi).

Saves a plot of phi(t) for both loops.  Run: python examples/lqr_fourbar.py [--out DIR]
"""

import argparse
import math
import pathlib

import control as ct
import numpy as np
from scipy.integrate import solve_ivp

import linexport as lx
from linexport.models import fourbar

N = 1


def design():
    mech = fourbar.build(N=N)
    op = lx.static_equilibrium(mech, fourbar.configuration(N, math.pi / 2 + 0.05))
    lin = lx.linearize(mech, op, "mcs", independent=("phi",))
    sys = lin.to_statespace(outputs=["phi"])
    K, _, closed = ct.lqr(sys, np.diag([10.0, 1.0]), np.array([[0.1]]))
    return mech, op, lin, sys, K, closed


def simulate(mech, K, phi0, t_end=5.0, closed=True):
    """Nonlinear simulation in (phi, phi'), q from the parallelogram geometry."""
    i = mech.index("phi")
    up = math.pi / 2

    def rhs(t, x):
        phi, w = x
        q = fourbar.configuration(N, phi)
        dq = np.array([-math.sin(phi), math.cos(phi)] * (N + 1) + [1.0]) * w  # d q(phi)/dt, l = 1
        tau = -(K @ np.array([phi - up, w]))[0] if closed else 0.0
        acc = lx.operating_point(mech, q, dq, u=[tau], tol=1e-6).qdd[i]
        return [w, acc]

    return solve_ivp(rhs, (0.0, t_end), [phi0, 0.0], max_step=0.01, rtol=1e-8, atol=1e-10)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".")
    args = ap.parse_args(argv)
    mech, op, lin, sys, K, closed = design()
    print("upright equilibrium phi0 =", op.q[mech.index("phi")])
    print("open-loop eigenvalues:", lin.eigenvalues())
    print("LQR gain K =", K, " closed-loop eigenvalues:", closed)
    phi0 = math.pi / 2 + 0.1
    open_loop = simulate(mech, K, phi0, closed=False)
    closed_loop = simulate(mech, K, phi0, closed=True)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(open_loop.t, open_loop.y[0], label="open loop (falls)")
    ax.plot(closed_loop.t, closed_loop.y[0], label="LQR (returns)")
    ax.axhline(math.pi / 2, color="k", lw=0.5, ls="--")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("phi [rad]")
    ax.set_title("one-loop four-bar at its upright equilibrium, nonlinear simulation")
    ax.legend()
    fig.tight_layout()
    out = pathlib.Path(args.out) / "lqr_fourbar.png"
    fig.savefig(out, dpi=120)
    print(f"saved {out}")
    return {"eigenvalues": lin.eigenvalues(), "K": K, "open": open_loop, "closed": closed_loop}


if __name__ == "__main__":
    main()
