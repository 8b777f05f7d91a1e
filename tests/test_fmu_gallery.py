"""Every gallery model's nonlinear FMU, simulated as declared: FMPy's CVode with the FMU's own DefaultExperiment.

Issue 18: at the former tolerance of every FMU, 1e-12, CVode stopped within the first second of any motion
(``mxstep steps taken before reaching tout``).  Here each model is excited for its DefaultExperiment (10 s;
Andrews' mechanism its benchmark's 0.03 s, the model's STOP_TIME): a step of its input, or, without an
input, a velocity of 0.1 along its free direction (MCS's first column of R); the run must reach the stop
time with finite outputs, with model exchange (CVode) and co-simulation (the FMU's Radau step).  Where the model has an input and a stable
equilibrium, the response to a small step is compared with the UCS linearization (python-control, an
independent integration): their difference must fall as the step squared.
"""

import warnings

import control as ct
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

import linexport as lx
from linexport.matrices import to_dense
from linexport.export.fmu_penalty import AUTO_ALPHA_STEP, DEFAULT_STOP_TIME, penalty_tolerance
from linexport.models import resolve

#: Gallery models whose nonlinear FMU is exported: their structure (the flexible pendulum small), penalty
#: options (all at alpha="auto": the rigid models keep the linearization's alpha, the flexible pendulum's is
#: lowered from 1.4e9 to 4.5e7, see test_auto_alpha_is_lowered_just_far_enough) and excitation: the input
#: step [N, N m] or the initial speed [m/s] (the flexible pendulum's links weigh 424 kg each).
#: Andrews' mechanism has no penalty equilibrium near its constrained one: "auto" exports its index-1 ODE.
EXPORTED = {
    "fourbar": ({"N": 1}, {}, 0.1), "pendulum": ({}, {}, 0.1), "slider_crank": ({}, {}, 0.1),
    "cartpole": ({}, {}, 0.1), "ziegler": ({}, {}, 0.1), "bricard": ({}, {}, 0.1), "flyball": ({}, {}, 0.1),
    "flexible_pendulum": ({"n_p": 2}, {}, 100.0), "andrews": ({}, {}, 0.1),
}
SLOW = {"bricard", "flyball", "flexible_pendulum"}  # exports of 4-9 s, and the flexible pendulum's 6-7 s run


def build(name, structure):
    return resolve(name).build(**structure)


def rest_bound(md, y0: float, n_states: int) -> float:
    """The drift at rest that the DefaultExperiment admits for an output of start value y0.

    CVode keeps each step's local error within tol (|y| + 1) in the root mean square over the 2n states
    (FMPy's absolute tolerance is tol times the nominal value, 1 here), so one state may carry sqrt(2n)
    times that; at rest it takes steps of FMPy's largest, T/50 (53 steps measured on the rigid models), so
    50 steps' worth of local errors is what integration alone explains.
    """
    tol = float(md.defaultExperiment.tolerance)
    return 50 * np.sqrt(n_states) * tol * (abs(y0) + 1)


def annotation(path) -> dict:
    """The FMU's org.linexport annotation (JSON)."""
    from linexport.export import read_annotation

    return read_annotation(path)


def rounding_and_penalty_error(mech, op, alpha):
    """eps cond(M_p) and 1/R at alpha, from the UCS linearization (its own penalty equilibrium, its M_p and
    Φ_q), not from the exporter: M = M_p − α Φ_qᵀΦ_q, R = α max|Φ_q|² / max|M|."""
    with warnings.catch_warnings():  # a penalty mass far above M is noted; that is what is measured here
        warnings.simplefilter("ignore", lx.AccuracyWarning)
        terms = lx.linearize(mech, op, "ucs", eigs=None, alpha=alpha).terms
    M_p, G = to_dense(terms.M), to_dense(terms.Phi_q)
    M = M_p - alpha * G.T @ G
    return np.finfo(float).eps * np.linalg.cond(M_p), np.abs(M).max() / (alpha * np.abs(G).max() ** 2)


def stop_time(name) -> float:
    return resolve(name).stop_time or DEFAULT_STOP_TIME


def excitation(mech, op, size):
    if mech.inputs:
        signal = np.array([(0.0, size), (DEFAULT_STOP_TIME, size)],
                          dtype=[("time", float), (mech.inputs[0], float)])
        return {"input": signal}
    with warnings.catch_warnings():  # the flyball's eigenvalue bounds warn; R is what is used here
        warnings.simplefilter("ignore", lx.AccuracyWarning)
        R = to_dense(lx.linearize(mech, op, "mcs").R)[:, 0]
    v = size * R / np.linalg.norm(R)
    return {"start_values": {f"{c}_dot": float(vi) for c, vi in zip(mech.coordinates, v) if vi != 0}}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Built lazily, once per model."""
    d, cache = tmp_path_factory.mktemp("gallery"), {}

    def get(name):
        if name not in cache:
            structure, penalty, _ = EXPORTED[name]
            mech = build(name, structure)
            op = lx.static_equilibrium(mech)
            with warnings.catch_warnings():  # Andrews' fallback to the index-1 ODE: test_andrews_* checks it
                warnings.simplefilter("ignore", lx.FallbackWarning)
                path = lx.export_nonlinear_fmu(mech, d / f"{name}.fmu", op=op, stop_time=stop_time(name), **penalty)
            cache[name] = mech, op, path, read_model_description(str(path))
        return cache[name]

    return get


def params(names):
    return [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in names]


@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
@pytest.mark.parametrize("name", params(EXPORTED))
def test_finishes_its_default_experiment_under_excitation(fmus, name, interface):
    mech, op, path, md = fmus(name)
    res = simulate_fmu(str(path), fmi_type=interface, **excitation(mech, op, EXPORTED[name][2]))  # as declared
    assert float(md.defaultExperiment.stopTime) == stop_time(name)
    assert res["time"][-1] == pytest.approx(stop_time(name))
    outputs = [k for k in res.dtype.names if k != "time"]
    assert outputs and all(np.isfinite(res[k]).all() for k in outputs)
    assert max(np.ptp(res[k]) / rest_bound(md, res[k][0], 2 * mech.n) for k in outputs) > 10  # it moved


@pytest.mark.parametrize("name", params(n for n in EXPORTED if n != "cartpole"))  # the cart-pole is upright
def test_stays_at_rest_at_its_default_experiment(fmus, name):
    mech, _, path, md = fmus(name)
    res = simulate_fmu(str(path))
    for key in (k for k in res.dtype.names if k != "time"):
        assert np.ptp(res[key]) <= rest_bound(md, res[key][0], 2 * mech.n), key


def test_tolerance_is_the_rounding_of_the_accelerations(fmus):
    """The declared tolerance is eps cond(M_p) rounded up to one digit, M_p from the UCS linearization (the
    same penalty equilibrium, computed independently of the exporter's own evaluation)."""
    for name in ("fourbar", "pendulum", "cartpole"):
        mech, op, _, md = fmus(name)
        with warnings.catch_warnings():  # the cart-pole's zero eigenvalues have no relative error bound
            warnings.simplefilter("ignore", lx.AccuracyWarning)
            M_p = to_dense(lx.linearize(mech, op, "ucs").terms.M)
        noise = np.finfo(float).eps * np.linalg.cond(M_p)
        assert noise <= float(md.defaultExperiment.tolerance) <= 2 * noise  # one digit, rounded up


@pytest.mark.slow
def test_auto_alpha_is_lowered_just_far_enough(fmus):
    """The flexible pendulum (n_p = 2) at alpha="auto": the FMU records an alpha below the linearization's,
    by a whole number of steps of sqrt(10), at which the rounding of its accelerations is within the penalty
    error, while one step up it is not (each measured here on the UCS linearization at that alpha)."""
    mech, op, path, md = fmus("flexible_pendulum")
    record = annotation(path)
    alpha, choice = record["penalty"]["alpha"], record["alpha_choice"]
    alpha0 = lx.UCSOptions().resolved(mech, op).alpha  # the linearization's alpha="auto"
    assert choice["rule"] == "auto-lowered" and choice["alpha"] == alpha
    assert choice["alpha_linearization"] == pytest.approx(alpha0, rel=1e-12)
    steps = np.log(alpha0 / alpha) / np.log(AUTO_ALPHA_STEP)
    assert steps == pytest.approx(round(steps), abs=1e-9) and round(steps) >= 1  # measured: 3 (1.4e9 -> 4.5e7)
    rounding, error = rounding_and_penalty_error(mech, op, alpha)
    assert rounding <= error  # the rule: measured 2.2e-6 <= 3.2e-6
    above = rounding_and_penalty_error(mech, op, alpha * AUTO_ALPHA_STEP)
    assert above[0] > above[1]  # one step up it could not be carried: 7.1e-6 > 1e-6
    tolerance = float(md.defaultExperiment.tolerance)
    assert rounding <= tolerance <= 2 * rounding and choice["tolerance"] == tolerance  # 3e-6
    assert "lowered" in md.description and f"alpha={alpha:g}" in md.description


def test_rigid_models_keep_the_linearizations_alpha(fmus):
    for name in ("fourbar", "pendulum", "cartpole"):
        mech, op, path, md = fmus(name)
        record = annotation(path)
        assert record["alpha_choice"]["rule"] == "auto"
        assert record["penalty"]["alpha"] == pytest.approx(lx.UCSOptions().resolved(mech, op).alpha, rel=1e-12)


@pytest.mark.parametrize("name, size", [("fourbar", 0.1), ("slider_crank", 0.4)])  # responses 0.025, 0.004 rad
def test_small_step_matches_the_linearization_quadratically(fmus, name, size):
    """Nonlinear minus linear response to a step of size eps is O(eps²): halving eps quarters it.  The
    integration error at the DefaultExperiment (rest_bound's argument: tol (|y| + 1) per step) is kept below
    10 % of the smaller difference, which keeps a true ratio of 4 within (4 · 0.9/1.1, 4 · 1.1/0.9) ⊂ (3, 5)."""
    mech, op, path, md = fmus(name)
    lin = lx.linearize(mech, op, "ucs")  # at the penalty equilibrium, where the FMU starts
    out = mech.outputs[0]
    sys = lin.to_statespace([out])
    y0 = float(lin.y0[0])
    diffs = []
    for eps in (size, size / 2):
        res = simulate_fmu(str(path), output=[out], **excitation(mech, op, eps))
        ref = ct.forced_response(sys, T=res["time"], U=np.full(res["time"].size, eps))
        diffs.append(np.max(np.abs(res[out] - y0 - np.ravel(ref.outputs))))
    assert diffs[1] > 10 * rest_bound(md, y0, 2 * mech.n)
    assert 3.0 < diffs[0] / diffs[1] < 5.0


@pytest.mark.slow
def test_refused_penalties(tmp_path):
    """No penalty FMU where no tolerance can work: linexport's own errors, each saying why (an explicit α
    never falls back to the index-1 ODE).

    The flexible pendulum at an explicit alpha of 1.4e9 (the linearization's "auto"): eps cond(M_p) = 7e-5
    exceeds its penalty error 1e-7 (at tolerances of 1e-6 to 1e-9 it drifted 2e-7 to 4e-4 m at rest, in up
    to 24 000 steps); an explicit alpha is not lowered.  Andrews' mechanism at 1e10, where it has a penalty
    equilibrium: eps cond(M_p) = 7.5e-5 against a penalty error of 5e-12 (up to alpha = 1e8 it has none near
    the constrained one, test_fmu_baumgarte.test_refusals)."""
    flexible = build("flexible_pendulum", {"n_p": 2})
    alpha0 = lx.UCSOptions().resolved(flexible, lx.static_equilibrium(flexible)).alpha
    with pytest.raises(lx.ExportError, match="more than the penalty formulation's own error"):
        lx.export_nonlinear_fmu(flexible, tmp_path / "flexible.fmu", alpha=alpha0)
    andrews = build("andrews", {})
    with pytest.raises(lx.ExportError, match="more than the penalty formulation's own error"):
        lx.export_nonlinear_fmu(andrews, tmp_path / "andrews.fmu", alpha=1e10)
    assert not list(tmp_path.iterdir())


def test_penalty_tolerance_rule():
    """The rule on matrices of known condition: eps kappa rounded up, the floor, and the two refusals."""
    eps = np.finfo(float).eps
    tol, kappa = penalty_tolerance(np.diag([1.0, 3e7]), penalty_error=1e-7)
    assert kappa == pytest.approx(3e7) and tol == 7e-9 and tol >= eps * kappa  # 6.66e-9 rounded up
    assert penalty_tolerance(np.eye(3), penalty_error=np.inf) == (1e-12, 1.0)  # the floor: a linear FMU's
    with pytest.raises(lx.ExportError, match="own error"):
        penalty_tolerance(np.diag([1.0, 1e10]), penalty_error=1e-7)
    with pytest.raises(lx.ExportError, match="singular"):
        penalty_tolerance(np.diag([1.0, 0.0]), penalty_error=1e-7)


def test_penalty_tolerance_sparse_route(monkeypatch):
    """Beyond DENSE_MAX rows the condition comes from ARPACK's extreme eigenvalues: the same κ."""
    import scipy.sparse as sp

    M = sp.diags(np.linspace(1.0, 3e7, 40)).tocsc()
    dense = penalty_tolerance(M, penalty_error=1e-7)
    monkeypatch.setattr("linexport.matrices.use_dense", lambda size: False)
    tol, kappa = penalty_tolerance(M, penalty_error=1e-7)
    assert tol == dense[0] and kappa == pytest.approx(dense[1], rel=1e-8)


@pytest.mark.slow
def test_damped_flexible_pendulum_follows_a_torque_step(tmp_path):
    """The flexible pendulum at n_p = 10 with Rayleigh damping beta = 1e-3 s finishes its DefaultExperiment
    under a 100 N m step, and its final tip deflection is the constrained linearization's (MCS).

    Undamped (beta = 0) its structural modes up to 7.2e3 rad/s make CVode run out of steps at t = 4e-3 s;
    measured at beta = 1e-4, 3e-4 and 5e-4 it still stops within 1e-3 s.  beta = 1e-3 overdamps the
    7.2e3 rad/s mode (zeta = beta w / 2 = 3.6) and gives the bending modes at 9.4 and 22.4 rad/s zeta = 0.013;
    the two swing modes (1.3, 3.5 rad/s) keep zeta <= 1.5e-4, so after 10 s the response still oscillates
    and the static deflection (dcgain: 5e-12 m; link 2 hangs free from its hinge) is no reference: the
    linearization's step response at the same times is.  Measured: alpha = 1.41e6 (penalty error 1e-4),
    tolerance 3e-5, the whole test 5 min on 2026-12-20 (with the co-simulation step in the FMU's generated C;
    export 24-32 s and simulation 41-93 s before it); tip deflection up to 8e-3 m, final
    -2.40e-3 m against -2.63e-3 m.

    The bound, 30 tol = 9e-4 m: the penalty error (1e-4 relative, 1.4e-5 m between the UCS linearization
    at this alpha and MCS over the run) is negligible; the integration error is not.  CVode admits a local
    error of tol (|y| + 1) = tol per step (|y| << 1 m, nominal 1), and the bending modes carry it for
    1/(zeta w) = 3-8 s: measured by the change from tolerance 1e-4 to 3e-5, 4e-4 m = 13 tol at 10 s and
    21 tol at most over the run; plus the nonlinearity of the step (it scales as tau^2 on y_tip).  The total
    measured at 10 s is 2.3e-4 m; the bound is 1/2.9 of the 2.6e-3 m of the response, which an FMU that did
    not deflect would miss."""
    mech = resolve("flexible_pendulum").build(n_p=10, beta=1e-3)
    op = lx.static_equilibrium(mech)
    path = lx.export_nonlinear_fmu(mech, tmp_path / "flexible_pendulum_10.fmu", op=op)
    tol = float(read_model_description(str(path)).defaultExperiment.tolerance)
    assert tol <= annotation(path)["alpha_choice"]["penalty_error"]  # measured 3e-5 <= 1e-4 at alpha = 1.41e6
    tau, out = EXPORTED["flexible_pendulum"][2], "tip_deflection"
    # CVode (model exchange), as measured above; FMPy would pick the FMU's own Radau co-simulation, which
    # took 23 min here for these 10 s (step doubling on 144 stiff states)
    res = simulate_fmu(str(path), fmi_type="ModelExchange", output=[out], **excitation(mech, op, tau))
    assert res["time"][-1] == pytest.approx(DEFAULT_STOP_TIME) and np.isfinite(res[out]).all()
    lin = lx.linearize(mech, op, "mcs", eigs=None)
    ref = np.ravel(ct.forced_response(lin.to_statespace([out]), T=res["time"],
                                      U=np.full(res["time"].size, tau)).outputs)
    y = res[out] - float(lin.y0[lin.outputs.index(out)])  # deviation from the constrained equilibrium
    assert abs(ref[-1]) > 2 * 30 * tol  # the response at 10 s, 2.6e-3 m: 2.9 times the bound
    assert abs(y[-1] - ref[-1]) <= 30 * tol  # measured 2.3e-4 m
