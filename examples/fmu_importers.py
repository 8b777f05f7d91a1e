"""The FMUs in FMPy's three ways of running them, FMI 2.0 and 3.0, against python-control.

For the linear four-bar (N = 5, MCS), the nonlinear four-bar (N = 1) and the cart-pole (hanging, linear
plant) under an input step: FMPy's CVode (model exchange), its fixed-step Euler (model exchange, h = 1e-3)
and FMPy as co-simulation master (0.01 s steps), each against python-control's simulation of the same
system (``forced_response`` of the plant, of ``c2d(sys, h, 'euler')`` and of ``c2d(sys, h, 'zoh')``; for
the nonlinear FMU the same penalty ODE under SUNDIALS' CVODES (CasADi) at rtol 1e-12, and its Euler map as
an ``nlsys``).
Prints the table the README shows: the largest state error relative to the largest state.

    python examples/fmu_importers.py --out DIR
"""

from __future__ import annotations

import argparse
import pathlib
import tempfile

import casadi as ca
import control as ct
import numpy as np
from fmpy import read_model_description, simulate_fmu

import linexport as lx
from linexport.export import fmu_penalty
from linexport.models import cartpole, fourbar

STOP = 2.0


def nonlinear_reference(mech, op, T, u, h=None):
    """python-control's simulation of the penalty ODE the nonlinear FMU integrates (h: its Euler map)."""
    choice = fmu_penalty(mech, op)
    acc, n, p = lx.penalty_ode(mech, choice.options), mech.n, mech.parameter_values
    x0 = np.concatenate([choice.operating_point.q, np.zeros(n)])

    def f(x, uu):
        return np.concatenate([x[n:], np.asarray(acc(x[:n], x[n:], uu, p, 0.0)).ravel()])

    U = np.full((1, T.size), u)
    if h:
        sys = ct.nlsys(lambda t, x, uu, prm: x + h * f(x, uu), None, states=2 * n, inputs=1, dt=h)
        return ct.input_output_response(sys, T=T, U=U, X0=x0).states
    x = ca.MX.sym("x", 2 * n)
    F = ca.integrator("reference", "cvodes", {"x": x, "ode": ca.vertcat(x[n:], acc(x[:n], x[n:], u, p, 0.0))},
                      float(T[0]), list(T[1:]), {"reltol": 1e-12, "abstol": 1e-14, "max_num_steps": 10**6})
    return np.column_stack([x0, np.array(F(x0=x0)["xf"])])


def run(path, name, u, fmi_type, **kw):
    md = read_model_description(str(path))
    states = [v.name for v in md.modelVariables if v.causality == "local" and not v.name.startswith("der(")]
    signal = np.array([(0.0, u), (STOP, u)], dtype=[("time", float), (name, float)])
    res = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=STOP, input=signal, output=states, **kw)
    return res["time"], np.array([res[s] for s in states])


def relative(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=tempfile.mkdtemp(), help="directory for the FMUs")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    rows = {}
    models = {
        "linear four-bar (N = 5, MCS)": (fourbar.build(N=5, c=1.0), None, "tau", 1.0, True),
        "cart-pole (hanging, MCS)": (cartpole.build(b=0.3), {"T_x": 0.0, "T_y": -0.5}, "F", 0.5, True),
        "nonlinear four-bar (N = 1)": (fourbar.build(N=1, c=0.5), None, "tau", 0.5, False),
    }
    for label, (mech, guess, inp, step, linear) in models.items():
        op = lx.static_equilibrium(mech, guess)
        sys = lx.linearize(mech, op, "mcs", bounds=False).to_statespace() if linear else None
        for version in (2, 3):
            path = out / f"{label.split()[0]}_{label.split()[1]}_{version}.fmu".replace("(", "").replace(",", "")
            if linear:
                lx.export_fmu(sys, path, fmi_version=version, overwrite=True)
            else:
                lx.export_nonlinear_fmu(mech, path, op=op, fmi_version=version, overwrite=True)
            u = step + (0.0 if linear else float(op.u[0]))
            errors = {}
            for how, fmi_type, kw in (("exact", "ModelExchange", {"solver": "CVode", "relative_tolerance": 1e-11,
                                                                  "output_interval": 0.01}),
                                      ("euler", "ModelExchange", {"solver": "Euler", "step_size": 1e-3,
                                                                  "output_interval": 1e-3}),
                                      ("zoh", "CoSimulation", {"output_interval": 0.01})):
                T, X = run(path, inp, u, fmi_type, **kw)
                h = float(T[1] - T[0])
                if linear:
                    ref_sys = sys if how == "exact" else ct.c2d(sys, h, how)
                    ref = ct.forced_response(ref_sys, T=T, U=np.full(T.size, u), X0=np.zeros(sys.nstates),
                                             return_x=True).states
                else:
                    ref = nonlinear_reference(mech, op, T, u, h if how == "euler" else None)
                errors[how] = relative(X, ref)
            rows[(label, version)] = errors
    print("| model | FMI | CVode (ME) | Euler, h = 1e-3 (ME) | co-simulation, 0.01 s |")
    print("|---|---|---|---|---|")
    for (label, version), e in rows.items():
        print(f"| {label} | {version}.0 | {e['exact']:.0e} | {e['euler']:.0e} | {e['zoh']:.0e} |")
    return rows


if __name__ == "__main__":
    main()
