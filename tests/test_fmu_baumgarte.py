"""The nonlinear FMU's index-1 ODE with Baumgarte stabilisation (linexport.export.fmu_baumgarte).

References: the IVP Test Set's state of Andrews' mechanism at t = 0.03 s (PSIDE, tol 1e-14; the model's
docstring), the closed-form decay of the constraint violation Φ(t) = Φ0 (1 + ωt) e^{−ωt} (critically damped,
ξ = 1, from rest), an independent KKT solve with γ from central differences, and the MCS linearization.
"""

import warnings

import casadi as ca
import control as ct
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

import linexport as lx
from linexport.matrices import to_dense
from linexport.export import read_annotation
from linexport.export.fmu_baumgarte import fmu_baumgarte, kkt_matrix
from linexport.models import andrews, fourbar, resolve

#: The Test Set's angles at t = 0.03 s (tests/test_multibody.py, the same reference).
ANDREWS_T003 = (15.81077119629904, -15.75637105984298, 0.04082224013073101, -0.5347301163226948,
                0.5244099658805304, 0.5347301163226948, 1.048080741042263)


def state_names(md, mech) -> list[str]:
    """The FMU's position states, in the order of the coordinates (a state named like an output has x_)."""
    local = [v.name for v in md.modelVariables if v.causality == "local"]
    return [f"x_{c}" if f"x_{c}" in local else c for c in mech.coordinates]


def integration_bound(md, y: float, n_states: int) -> float:
    """What CVode's (and the Radau step's) error control admits over the DefaultExperiment: at least one
    step per output interval (500 of them, FMPy's default), each with a local error within tol (|y| + 1) in
    the RMS norm over the n_states states (one state may carry sqrt(n_states) of it), summed without growth."""
    tol = float(md.defaultExperiment.tolerance)
    return 500 * np.sqrt(n_states) * tol * (abs(y) + 1)


@pytest.fixture(scope="module")
def andrews_fmu(tmp_path_factory):
    mech = andrews.build()
    op = lx.static_equilibrium(mech)
    path = tmp_path_factory.mktemp("andrews") / "andrews.fmu"
    with pytest.warns(lx.FallbackWarning, match="index-1 Baumgarte ODE"):
        lx.export_nonlinear_fmu(mech, path, op=op, stop_time=resolve("andrews").stop_time)
    return mech, op, path, read_model_description(str(path))


def test_auto_falls_back_to_the_index1_ode_and_says_so(andrews_fmu):
    """Andrews' mechanism has no penalty equilibrium near its constrained one: "auto" exports the index-1
    ODE, records the fallback as a note and starts at the constrained equilibrium itself."""
    mech, op, path, md = andrews_fmu
    record = read_annotation(path)
    assert record["formulation"] == "baumgarte" and "penalty" not in record
    assert [n["kind"] for n in record["notes"]] == ["formulation-fallback"]
    assert "penalty equilibrium" in record["notes"][0]["message"]
    assert np.array_equal(record["q0"], op.q)
    assert "Baumgarte" in md.description and float(md.defaultExperiment.stopTime) == 0.03
    # the KKT matrix of this millimetre mechanism is well conditioned once equilibrated: the floor tolerance
    assert record["baumgarte"]["cond_K"] < 1e3 and float(md.defaultExperiment.tolerance) == 1e-12


@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
def test_andrews_fmu_reaches_the_test_sets_reference_state(andrews_fmu, interface):
    """From the Test Set's consistent start (at rest), 0.03 s of the driven motion (2.5 turns of the crank)
    end at the published state.  Measured: 2.9e-10 m (CVode), 8.9e-12 m (the Radau step)."""
    mech, _, path, md = andrews_fmu
    names = state_names(md, mech)
    res = simulate_fmu(str(path), fmi_type=interface, start_values=dict(zip(names, map(float, mech.q_guess))),
                       output=names)
    assert res["time"][-1] == pytest.approx(0.03)
    bound = integration_bound(md, 0.05, 2 * mech.n)  # the links are 7-40 mm: |q| <= 0.05 m; 2.2e-9 m
    for point, ref in andrews.points(ANDREWS_T003).items():
        i = mech.index(f"{point}_x")
        got = np.array([res[names[i]][-1], res[names[i + 1]][-1]])
        assert np.max(np.abs(got - ref)) <= bound, point


@pytest.fixture(scope="module")
def fourbar_fmu(tmp_path_factory):
    mech = fourbar.build(N=1)
    op = lx.static_equilibrium(mech)
    path = lx.export_nonlinear_fmu(mech, tmp_path_factory.mktemp("fourbar") / "fourbar.fmu", op=op,
                                   formulation="baumgarte")
    return mech, op, path, read_model_description(str(path))


def test_acceleration_is_the_kkt_solution():
    """q̈ of the FMU's ODE at a moving, slightly inconsistent state equals an independent solve of
    [[M, Φ_qᵀ], [Φ_q, 0]] [q̈; λ] = [f; −γ], γ = Φ̇_q q̇ + 2ξωΦ̇ + ω²Φ, with Φ̇_q q̇ by central differences of
    Φ_q along q̇ (error O(ε²) + eps/ε: 1e-9 relative at ε = 1e-5)."""
    mech = fourbar.build(N=1)
    op = lx.static_equilibrium(mech)
    choice = fmu_baumgarte(mech, op, xi=0.7, omega=20.0)
    acc = choice.acceleration(mech)
    g, p = mech.graph, mech.parameter_values
    rng = np.random.default_rng(3)
    q, qd, u = op.q + 1e-3 * rng.standard_normal(mech.n), rng.standard_normal(mech.n), np.array([0.3])
    M = np.array(ca.Function("M", [g.q, g.p], [g.M])(q, p))
    f = np.array(ca.Function("f", [g.q, g.qd, g.u, g.p, g.t], [g.f])(q, qd, u, p, 0.0)).ravel()
    phi = ca.Function("phi", [g.q, g.p, g.t], [g.phi])
    G = ca.Function("G", [g.q, g.p, g.t], [ca.jacobian(g.phi, g.q)])
    eps = 1e-5
    Gd = (np.array(G(q + eps * qd, p, 0.0)) - np.array(G(q - eps * qd, p, 0.0))) / (2 * eps)
    G0, Phi = np.array(G(q, p, 0.0)), np.array(phi(q, p, 0.0)).ravel()
    gamma = Gd @ qd + 2 * 0.7 * 20.0 * (G0 @ qd) + 20.0**2 * Phi
    m = mech.m
    K = np.block([[M, G0.T], [G0, np.zeros((m, m))]])
    ref = np.linalg.solve(K, np.concatenate([f, -gamma]))[: mech.n]
    got = np.array(acc(q, qd, u, p)).ravel()
    assert np.max(np.abs(got - ref)) <= 1e-8 * np.max(np.abs(ref))


def test_condition_is_that_of_the_equilibrated_kkt_matrix():
    """cond_K is κ₂(D K D) for the recorded D (powers of two), K rebuilt from CasADi here; the tolerance is
    eps κ₂ rounded up, never below 1e-12."""
    mech = resolve("flexible_pendulum").build(n_p=2)
    op = lx.static_equilibrium(mech)
    choice = fmu_baumgarte(mech, op)
    g = mech.graph
    M = np.array(ca.Function("M", [g.q, g.p], [g.M])(op.q, mech.parameter_values))
    G = np.array(ca.Function("G", [g.q, g.p, g.t], [ca.jacobian(g.phi, g.q)])(op.q, mech.parameter_values, 0.0))
    K = np.block([[M, G.T], [G, np.zeros((mech.m, mech.m))]])
    d = choice.scaling
    assert np.all(np.log2(d) == np.round(np.log2(d)))
    kappa = np.linalg.cond(d[:, None] * K * d[None, :])
    assert choice.cond_K == pytest.approx(kappa, rel=1e-6)
    assert choice.cond_K < np.linalg.cond(K)  # measured 3.4e5 -> 1.6e4
    assert np.finfo(float).eps * kappa <= choice.tolerance <= max(2 * np.finfo(float).eps * kappa, 1e-12)
    assert np.allclose(to_dense(kkt_matrix(mech, op.q)), K, rtol=0, atol=1e-14 * np.abs(K).max())


def test_constraint_violation_decays_critically(fourbar_fmu):
    """Started off the constraint manifold at rest, the index-1 ODE makes Φ̈ + 2ξωΦ̇ + ω²Φ = 0 hold
    identically, so with ξ = 1 each constraint follows Φ0 (1 + ωt) e^{−ωt} (ω = 10 s⁻¹) whatever the
    mechanism does; measured within 8.2e-12 over the run (CVode; |Φ0| = 1e-4)."""
    mech, op, path, md = fourbar_fmu
    names = state_names(md, mech)
    q0 = op.q.copy()
    q0[mech.n - 1] += 1e-4  # one coordinate moved: an inconsistent start
    g = mech.graph
    phi = ca.Function("phi", [g.q, g.p, g.t], [g.phi])
    phi0 = np.array(phi(q0, mech.parameter_values, 0.0)).ravel()
    res = simulate_fmu(str(path), fmi_type="ModelExchange", start_values=dict(zip(names, map(float, q0))),
                       output=names, stop_time=1.0)
    t = res["time"]
    Q = np.array([res[k] for k in names]).T
    got = np.array([np.array(phi(q, mech.parameter_values, 0.0)).ravel() for q in Q])
    ref = phi0[None, :] * ((1 + 10.0 * t) * np.exp(-10.0 * t))[:, None]
    assert np.abs(phi0).max() > 1e-5
    assert np.max(np.abs(got - ref)) <= integration_bound(md, 1.0, 2 * mech.n)  # 3.2e-9


def test_rests_at_the_constrained_equilibrium_and_follows_the_mcs_linearization(fourbar_fmu):
    """The index-1 ODE has no penalty error: at rest it stays at the constrained equilibrium, and the response
    to a small step differs from MCS's linear one as the step squared (halving it quarters the difference,
    the argument of test_fmu_gallery's quadratic test; measured 4.7e-3 and 1.2e-3, ratio 3.87)."""
    mech, op, path, md = fourbar_fmu
    names = state_names(md, mech)
    res = simulate_fmu(str(path), output=names)
    for i, k in enumerate(names):
        assert np.max(np.abs(res[k] - op.q[i])) <= integration_bound(md, op.q[i], 2 * mech.n), k
    lin = lx.linearize(mech, op, "mcs")
    out = mech.outputs[0]
    sys = lin.to_statespace([out])
    y0 = float(lin.y0[0])
    diffs = []
    for size in (0.1, 0.05):
        u = np.array([(0.0, size), (10.0, size)], dtype=[("time", float), (mech.inputs[0], float)])
        r = simulate_fmu(str(path), fmi_type="ModelExchange", input=u, output=[out])
        ref = ct.forced_response(sys, T=r["time"], U=np.full(r["time"].size, size))
        diffs.append(np.max(np.abs(r[out] - y0 - np.ravel(ref.outputs))))
    assert diffs[1] > 100 * integration_bound(md, y0, 2 * mech.n)
    assert 3.0 < diffs[0] / diffs[1] < 5.0


def test_refusals(tmp_path):
    """Linexport's own errors, before anything is written: redundant constraints (Bricard's mechanism,
    rank 23 of 24) make the KKT matrix singular (the penalty is named as the way); the index-1 ODE takes
    no alpha; an unknown formulation; too many coordinates for a generated nonlinear FMU."""
    bricard = resolve("bricard").build()
    with pytest.raises(lx.ExportError, match="singular.*formulation='penalty'"):
        lx.export_nonlinear_fmu(bricard, tmp_path / "b.fmu", formulation="baumgarte")
    mech = fourbar.build(N=1)
    with pytest.raises(lx.ExportError, match="alpha is not used"):
        lx.export_nonlinear_fmu(mech, tmp_path / "f.fmu", formulation="baumgarte", alpha=1e6)
    with pytest.raises(lx.ExportError, match="expected one of auto, penalty, baumgarte"):
        lx.export_nonlinear_fmu(mech, tmp_path / "f.fmu", formulation="index1")
    with pytest.raises(lx.ExportError, match="expected a positive number of seconds"):
        lx.export_nonlinear_fmu(mech, tmp_path / "f.fmu", stop_time=-1.0)
    with pytest.raises(lx.ExportError, match="312 coordinates"):
        lx.export_nonlinear_fmu(resolve("flexible_pendulum").build(), tmp_path / "flex.fmu")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an explicit penalty never falls back
        with pytest.raises(lx.ConvergenceError, match="penalty equilibrium"):
            lx.export_nonlinear_fmu(andrews.build(), tmp_path / "a.fmu", formulation="penalty")
    assert not list(tmp_path.iterdir())
