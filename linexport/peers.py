"""The peers ``linexport bench`` measures in the same run, where they are installed.

Each peer linearizes the gallery's four-bar its own way and returns a :class:`PeerResult`: the time of
its linearization and eigen-analysis and the physical eigenvalues it reports, so that the benchmark
compares them with the closed form exactly as it compares linexport's methods.

* ``python-control``: :func:`control.linearize` — finite differences of the vector field — on the penalty
  ODE (the UCS formulation: an ODE is what a general-purpose tool linearizes), at several step sizes.
  Its eigenvalues include the penalty's spurious ones; each exact eigenvalue is matched to the nearest
  (the most favourable reading for the peer).
* ``sympy``: SymPy mechanics' ``LagrangesMethod`` with the holonomic constraints, linearized by its
  ``Linearizer`` about the closed-form equilibrium (symbolic; N ≤ :data:`SYMPY_MAX`).
* ``exudyn``: Exudyn's ``ComputeODE2Eigenvalues`` on its own model of the linkage (rigid bodies and
  revolute joints) at its static solution.

``pip install linexport[peers]`` installs SymPy and Exudyn; python-control is a dependency.
"""

from __future__ import annotations

import importlib.util
import statistics
import time
from dataclasses import dataclass

import numpy as np

from .equilibrium import penalty_equilibrium, static_equilibrium
from .errors import ConvergenceError
from .linearize import UCSOptions, penalty_ode

__all__ = ["PeerResult", "available_peers", "control_fd", "SYMPY_MAX", "FD_STEPS"]

#: Largest N for the SymPy peer (build and linearization take about 8 s at N = 5 here, and grow fast).
SYMPY_MAX = 5
#: Finite-difference steps of the python-control peer.
FD_STEPS = (1e-4, 1e-6, 1e-8)


@dataclass(frozen=True)
class PeerResult:
    """One peer's linearization of one case: ``seconds`` (median), physical ``eigenvalues``, ``detail``."""

    peer: str
    seconds: float
    eigenvalues: np.ndarray
    detail: str


def available_peers() -> tuple[str, ...]:
    """The peers importable here (python-control always)."""
    return ("control",) + tuple(p for p in ("sympy", "exudyn") if importlib.util.find_spec(p) is not None)


def control_fd(mech, eps: float, repeats: int = 5, alpha: float | str = "auto") -> PeerResult:
    """python-control's ``linearize`` (finite differences, step ``eps``) of the penalty ODE of ``mech`` at
    its penalty equilibrium, then ``numpy.linalg.eigvals``; timed together (the equilibrium excluded)."""
    import control

    constrained = static_equilibrium(mech)
    opts = UCSOptions(alpha=alpha).resolved(mech, constrained) if alpha == "auto" else UCSOptions(alpha=alpha)
    op = penalty_equilibrium(mech, constrained, alpha=opts.alpha, omega=opts.omega)
    qdd = penalty_ode(mech, opts)
    n, p = mech.n, mech.parameter_values

    def update(t, x, u, params):
        return np.concatenate([x[n:], np.asarray(qdd(x[:n], x[n:], u, p, t)).ravel()])

    sys = control.nlsys(update, None, states=2 * n, inputs=mech.n_inputs, outputs=2 * n, name="penalty_ode")
    x0, u0 = np.concatenate([op.q, np.zeros(n)]), np.zeros(mech.n_inputs)
    samples, s = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        A = control.linearize(sys, x0, u0, eps=eps).A
        s = np.linalg.eigvals(A)
        samples.append(time.perf_counter() - t0)
    return PeerResult("control", statistics.median(samples), s,
                      f"control.linearize(eps={eps:g}) of the penalty ODE (alpha={opts.alpha:.3g}), eigvals")


def sympy_fourbar(N: int) -> PeerResult:
    """SymPy mechanics on the four-bar in the paper's natural coordinates (the gallery's defaults):
    ``LagrangesMethod(L, q, hol_coneqs=Φ)``, then its ``linearize(q_ind=[φ], q_dep=B, A_and_B=True)`` about
    the closed-form equilibrium (multipliers from the static equations), and ``numpy.linalg.eigvals``.
    Timed build and linearization together, as a user of SymPy runs them (numbers as SymPy Floats)."""
    import sympy as sy
    from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

    from .models.fourbar import PARAMETERS
    from .models.fourbar_closed_form import fourbar as closed_form

    values = {p.name: p.default for p in PARAMETERS}
    t0 = time.perf_counter()
    k, g, m, l, l0 = (sy.Float(values[name], 17) for name in ("k", "gy", "mass", "l", "l0"))
    g = -g
    t = dynamicsymbols._t
    xs, ys = dynamicsymbols(f"x0:{N + 1}"), dynamicsymbols(f"y0:{N + 1}")
    phi = dynamicsymbols("phi")
    q = [c for i in range(N + 1) for c in (xs[i], ys[i])] + [phi]
    B = [sy.Matrix([xs[i], ys[i]]) for i in range(N + 1)]
    A = [sy.Matrix([i * l, 0]) for i in range(N + 1)]
    Bd = [b.diff(t) for b in B]
    T = sum(m / 6 * Bd[i].dot(Bd[i]) for i in range(N + 1))  # cranks, A_i fixed
    T += sum(m / 6 * (Bd[i - 1].dot(Bd[i - 1]) + Bd[i - 1].dot(Bd[i]) + Bd[i].dot(Bd[i])) for i in range(1, N + 1))
    V = sum(g * m * B[i][1] / 2 for i in range(N + 1)) + sum(g * m * (B[i - 1][1] + B[i][1]) / 2
                                                             for i in range(1, N + 1))
    V += sum(k * (sy.sqrt((B[i] - A[i - 1]).dot(B[i] - A[i - 1])) - l0) ** 2 / 2 for i in range(1, N + 1))
    cons = [(B[i] - A[i]).dot(B[i] - A[i]) - l**2 for i in range(N + 1)]
    cons += [(B[i] - B[i - 1]).dot(B[i] - B[i - 1]) - l**2 for i in range(1, N + 1)]
    cons += [(xs[N] - N * l) * sy.sin(phi) - ys[N] * sy.cos(phi)]
    LM = LagrangesMethod(T - V, q, hol_coneqs=cons)
    LM.form_lagranges_equations()
    phi0 = sy.Float(closed_form(N)[0], 17)
    op_q = {phi: phi0, **{xs[i]: i * l + l * sy.cos(phi0) for i in range(N + 1)},
            **{ys[i]: l * sy.sin(phi0) for i in range(N + 1)}}
    qd = [c.diff(t) for c in q]
    op_qd, op_qdd = {v: 0 for v in qd}, {v.diff(t): 0 for v in qd}
    lam = list(LM.lam_vec)
    static = LM.eom.subs(op_qdd).subs(op_qd).subs(op_q)  # d/dt ∂L/∂q' − ∂L/∂q + Φ_qᵀλ at rest
    J = np.array(static.jacobian(lam).evalf(), dtype=float)
    r0 = np.array(static.subs({v: 0 for v in lam}).evalf(), dtype=float).ravel()
    lam0, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    op_lam = {v: sy.Float(float(x), 17) for v, x in zip(lam, lam0)}
    Amat, _, _ = LM.linearize(q_ind=[phi], qd_ind=[phi.diff(t)], q_dep=q[:-1], qd_dep=qd[:-1],
                              op_point=[op_q, op_qd, op_qdd, op_lam], A_and_B=True)
    s = np.linalg.eigvals(np.array(Amat.evalf(), dtype=float)).astype(complex)
    return PeerResult("sympy", time.perf_counter() - t0, s,
                      f"sympy {sy.__version__} LagrangesMethod(hol_coneqs) + linearize(A_and_B=True), build included")


def _exudyn_model(N: int, k: float, c: float, g: float, m: float, l: float, l0: float, phi: float = 2.0):
    """Exudyn's model of the linkage: 2D rigid rods (cranks and couplers), revolute joints, spring-dampers."""
    import exudyn as exu
    import exudyn.utilities  # noqa: F401  (registers mbs.Create... and ComputeODE2Eigenvalues)
    from exudyn.itemInterface import MarkerBodyPosition, ObjectGround, ObjectJointRevolute2D
    from exudyn.rigidBodyUtilities import InertiaRodX, RotationMatrixZ

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ObjectGround())
    cp, sp_ = np.cos(phi), np.sin(phi)
    bodies = [(i * l + 0.5 * l * cp, 0.5 * l * sp_, phi) for i in range(N + 1)]  # cranks
    bodies += [((i - 1) * l + l * cp + 0.5 * l, l * sp_, 0.0) for i in range(1, N + 1)]  # couplers
    rods = [mbs.CreateRigidBody(inertia=InertiaRodX(mass=m, length=l), referencePosition=[x, y, 0.0],
                                referenceRotationMatrix=RotationMatrixZ(th), gravity=[0.0, -g, 0.0],
                                create2D=True, graphicsDataList=[]) for x, y, th in bodies]
    cranks, couplers = rods[:N + 1], rods[N + 1:]

    def marker(body, position):
        return mbs.AddMarker(MarkerBodyPosition(bodyNumber=body, localPosition=position))

    h = 0.5 * l
    for i in range(N + 1):
        mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[marker(ground, [i * l, 0.0, 0.0]),
                                                           marker(cranks[i], [-h, 0.0, 0.0])]))
    for i in range(1, N + 1):
        mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[marker(cranks[i - 1], [h, 0.0, 0.0]),
                                                           marker(couplers[i - 1], [-h, 0.0, 0.0])]))
        mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[marker(couplers[i - 1], [h, 0.0, 0.0]),
                                                           marker(cranks[i], [h, 0.0, 0.0])]))
        mbs.CreateSpringDamper(itemNumbers=[cranks[i], ground], localPosition0=[h, 0.0, 0.0],
                               localPosition1=[(i - 1) * l, 0.0, 0.0], referenceLength=l0, stiffness=k,
                               damping=c, show=False)
    mbs.Assemble()
    return SC, mbs


def _exudyn_static(mbs, relax_time: float = 30.0, relax_damping: float = 4.0) -> bool:
    """Exudyn's static solution on the leaning branch.  Its SolveStatic from φ = 2.0 converges to the
    unstable upright equilibrium φ = π/2, so a damped dynamic relaxation (the springs' damping raised
    for it) comes first; the static state is then copied to the initial state, where
    ComputeODE2Eigenvalues works."""
    import exudyn as exu

    springs = [o for o in range(mbs.systemData.NumberOfObjects())
               if mbs.GetObject(o)["objectType"] == "ConnectorSpringDamper"]
    damping = [mbs.GetObjectParameter(o, "damping") for o in springs]
    for o in springs:
        mbs.SetObjectParameter(o, "damping", relax_damping)
    sd = exu.SimulationSettings()
    sd.timeIntegration.endTime, sd.timeIntegration.numberOfSteps = relax_time, 6000
    sd.timeIntegration.verboseMode, sd.solution.file.write = 0, False
    mbs.SolveDynamic(sd)
    for o, d in zip(springs, damping):
        mbs.SetObjectParameter(o, "damping", d)
    current = exu.ConfigurationType.Current
    mbs.systemData.SetSystemState(mbs.systemData.GetSystemState(current), exu.ConfigurationType.Initial)
    qd = mbs.systemData.GetODE2Coordinates_t(exu.ConfigurationType.Initial)
    mbs.systemData.SetODE2Coordinates_t(0 * qd, exu.ConfigurationType.Initial)
    ss = exu.SimulationSettings()
    ss.staticSolver.newton.relativeTolerance = ss.staticSolver.newton.absoluteTolerance = 1e-13
    ss.staticSolver.newton.maxIterations, ss.staticSolver.verboseMode, ss.solution.file.write = 100, 0, False
    ok = mbs.SolveStatic(ss)
    mbs.systemData.SetSystemState(mbs.systemData.GetSystemState(current), exu.ConfigurationType.Initial)
    return bool(ok)


def exudyn_fourbar(N: int, repeats: int = 5) -> PeerResult:
    """Exudyn's ``ComputeODE2Eigenvalues`` (with the constraints: it projects M, K, D on the null space of
    the constraint Jacobian) on its own model of the four-bar at its static solution; the two eigenvalues
    of smallest modulus.  Timed: the eigen-analysis alone (median), the model built and solved before."""
    import exudyn as exu

    from .models.fourbar import PARAMETERS

    v = {p.name: p.default for p in PARAMETERS}
    SC, mbs = _exudyn_model(N, v["k"], v["c"], -v["gy"], v["mass"], v["l"], v["l0"])
    if not _exudyn_static(mbs):
        raise ConvergenceError("Exudyn's static solution (SolveStatic after a damped relaxation) failed")
    samples, ev = [], None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        ev, _ = mbs.ComputeODE2Eigenvalues(computeComplexEigenvalues=True, useAbsoluteValues=False,
                                           ignoreAlgebraicEquations=False, useSparseSolver=False)
        samples.append(time.perf_counter() - t0)
    ev = np.asarray(ev, dtype=complex)
    return PeerResult("exudyn", statistics.median(samples), ev[np.argsort(np.abs(ev))][:2],
                      f"exudyn {exu.__version__} ComputeODE2Eigenvalues(computeComplexEigenvalues=True, "
                      "ignoreAlgebraicEquations=False): constraint null-space projection")
