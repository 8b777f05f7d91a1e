"""FMUs of linear plants and of the nonlinear mechanism: validated and simulated by FMPy (model exchange with
CVode unless a test says otherwise; tests/test_fmi.py runs the importer matrix)."""

import os
import tempfile

import control as ct
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

import linexport as lx
from linexport.matrices import to_dense
from linexport.cli import main
from linexport.export import export_fmu
from linexport.export.fmi import sanitize_identifier
from linexport.models import fourbar


@pytest.fixture(scope="module")
def plant():
    mech = fourbar.build(N=5, c=1.0)
    op = lx.static_equilibrium(mech)
    lin = lx.linearize(mech, op, "mcs")
    return lin, lin.to_statespace()


@pytest.fixture(scope="module")
def fmu(plant, tmp_path_factory):
    _, sys = plant
    before = set(os.listdir(tempfile.gettempdir()))
    path = export_fmu(sys, tmp_path_factory.mktemp("fmu") / "fourbar_lin.fmu")
    leftovers = {p for p in set(os.listdir(tempfile.gettempdir())) - before if p.startswith("linexport-fmu-")}
    return path, leftovers


def test_valid_and_clean(fmu):
    path, leftovers = fmu
    assert validate_fmu(str(path)) == []
    assert leftovers == set()  # the build directory is removed


def test_matches_forced_response(plant, fmu):
    """A unit torque step and an initial state: FMPy's integration equals control.forced_response to 1e-6."""
    _, sys = plant
    path, _ = fmu
    step = np.array([(0.0, 1.0), (10.0, 1.0)], dtype=[("time", float), ("tau", float)])
    res = simulate_fmu(str(path), stop_time=10.0, output_interval=0.01, relative_tolerance=1e-10, input=step,
                       start_values={"x_phi": 0.05}, output=["phi", "yBN"])
    ref = ct.forced_response(sys, T=res["time"], U=np.ones_like(res["time"]), X0=[0.05, 0.0])
    for i, name in enumerate(["phi", "yBN"]):
        j = sys.output_labels.index(name)
        assert np.max(np.abs(res[name] - ref.outputs[j])) < 1e-6 * max(1.0, np.max(np.abs(ref.outputs[j])))


def test_absolute_values(plant, tmp_path):
    lin, sys = plant
    path = export_fmu(sys, tmp_path / "abs.fmu", absolute=True)
    assert validate_fmu(str(path)) == []
    res = simulate_fmu(str(path), stop_time=0.1, output=["phi"])
    assert res["phi"][0] == pytest.approx(lin.operating_point.q[-1], abs=1e-12)


def test_names_and_errors(plant, tmp_path, monkeypatch):
    _, sys = plant
    assert sanitize_identifier("four bar/../x") == "four_bar_x"
    with pytest.raises(lx.ExportError, match="C identifier"):
        sanitize_identifier("../..")
    path = export_fmu(sys, tmp_path / "p.fmu", name="my plant")
    with pytest.raises(lx.ExportError, match="exists"):
        export_fmu(sys, path)
    with pytest.raises(lx.ExportError, match="continuous-time"):
        export_fmu(sys.sample(0.01), tmp_path / "d.fmu")
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(lx.ExportError, match="C compiler"):
        export_fmu(sys, tmp_path / "q.fmu")


def test_cli_fmu(tmp_path):
    out = tmp_path / "fourbar_lin.fmu"
    assert main(["export", "fourbar", "-p", "N=5", "--method", "mcs", "--format", "fmu", "-o", str(out)]) == 0
    assert validate_fmu(str(out)) == []


@pytest.fixture(scope="module")
def nonlinear(tmp_path_factory):
    from linexport.export import export_nonlinear_fmu

    mech = fourbar.build(N=1, c=0.5)
    op = lx.static_equilibrium(mech)
    d = tmp_path_factory.mktemp("nl")
    nl = export_nonlinear_fmu(mech, d / "fourbar.fmu", op=op)
    lin = lx.linearize(mech, op, "ucs")  # at the penalty equilibrium, like the nonlinear FMU's start
    lin_fmu = export_fmu(lin.to_statespace(["xBN", "yBN"]), d / "fourbar_lin.fmu")
    direction = to_dense(lx.linearize(mech, op, "mcs").R)[:, 0]
    return mech, lin, nl, lin_fmu, direction / np.linalg.norm(direction)


def test_nonlinear_fmu_is_valid_and_at_rest(nonlinear):
    mech, lin, nl, _, _ = nonlinear
    assert validate_fmu(str(nl)) == []
    res = simulate_fmu(str(nl), stop_time=1.0, relative_tolerance=1e-10, output=["phi", "xBN"])
    np.testing.assert_allclose(res["phi"], lin.operating_point.q[-1], atol=1e-9)  # the penalty equilibrium


def test_nonlinear_fmu_matches_linear_fmu_quadratically(nonlinear):
    """A velocity kick eps along the mechanism's free direction: nonlinear minus linear response is O(eps^2)."""
    mech, lin, nl, lin_fmu, v = nonlinear
    names = [f"{c}_dot" for c in mech.coordinates]
    lin_names = [f"x_{c}_dot" if f"{c}_dot" in ("xBN", "yBN") else f"{c}_dot" for c in mech.coordinates]
    y0 = lin.y0[[mech.outputs.index("xBN"), mech.outputs.index("yBN")]]
    errors = []
    for eps in (0.02, 0.01):
        kick = dict(zip(names, eps * v))
        a = simulate_fmu(str(nl), stop_time=3.0, output_interval=0.01, relative_tolerance=1e-10,
                         start_values=kick, output=["xBN", "yBN"])
        b = simulate_fmu(str(lin_fmu), stop_time=3.0, output_interval=0.01, relative_tolerance=1e-10,
                         start_values=dict(zip(lin_names, eps * v)), output=["xBN", "yBN"])
        errors.append(max(np.max(np.abs(a[k] - y0[i] - b[k])) for i, k in enumerate(["xBN", "yBN"])))
    assert 3.0 < errors[0] / errors[1] < 5.0  # quadratic: halving eps quarters the difference


def test_nonlinear_fmu_matches_solve_ivp(nonlinear):
    """The FMU integrates the same penalty ODE as an independent scipy integration, to tolerance."""
    from scipy.integrate import solve_ivp

    mech, lin, nl, _, v = nonlinear
    acc = lx.penalty_ode(mech)
    q0 = np.array(lin.operating_point.q)
    qd0 = 0.05 * v

    def rhs(t, x):
        qdd = np.array(acc(x[: mech.n], x[mech.n:], [0.0], mech.parameter_values, 0.0)).ravel()
        return np.concatenate([x[mech.n:], qdd])

    # the accelerations carry relative rounding of up to eps cond(M_p) = 7e-9 (the FMU's DefaultExperiment
    # tolerance, see penalty_tolerance); 1e-8 is the integration tolerance both sides meet
    ref = solve_ivp(rhs, (0.0, 1.0), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-8, atol=1e-10,
                    dense_output=True)
    res = simulate_fmu(str(nl), stop_time=1.0, output_interval=0.01, relative_tolerance=1e-8,
                       start_values=dict(zip([f"{c}_dot" for c in mech.coordinates], qd0)), output=["phi"])
    phi_ref = ref.sol(res["time"])[mech.n - 1]
    assert np.max(np.abs(res["phi"] - phi_ref)) < 1e-5


def test_cli_nonlinear_fmu(tmp_path):
    out = tmp_path / "fourbar.fmu"
    assert main(["export", "fourbar", "-p", "N=2", "--format", "fmu", "--nonlinear", "-o", str(out)]) == 0
    assert validate_fmu(str(out)) == []


def read_model_description(path):
    from fmpy import read_model_description as read

    return read(str(path))


def test_default_experiment_and_naming_rule(fmu, nonlinear):
    """Both FMUs declare a DefaultExperiment and follow one naming rule: a state named like an output gets x_."""
    lin_md, nl_md = read_model_description(fmu[0]), read_model_description(nonlinear[2])
    for md in (lin_md, nl_md):
        assert md.defaultExperiment.stopTime == "10.0"
    assert lin_md.defaultExperiment.tolerance == "1e-12"
    # the nonlinear one: eps cond(M_p) rounded up to one digit (M_p of the UCS linearization, at the same point)
    noise = np.finfo(float).eps * np.linalg.cond(to_dense(nonlinear[1].terms.M))
    assert noise <= float(nl_md.defaultExperiment.tolerance) <= 2 * noise
    lin_names = {v.name for v in lin_md.modelVariables}
    nl_names = {v.name for v in nl_md.modelVariables}
    assert {"x_phi", "phi_dot", "phi"} <= lin_names and {"x_phi", "phi_dot", "phi", "xB0"} <= nl_names
    assert not any(name.startswith("y_") for name in lin_names | nl_names)


def test_nonlinear_fmu_stays_at_rest_at_its_default_experiment(nonlinear):
    """Simulated as declared (FMPy takes the DefaultExperiment's stop time and tolerance), it stays at rest
    within what the tolerance admits (tests/test_fmu_gallery.py's rest_bound)."""
    from test_fmu_gallery import rest_bound

    mech, lin, nl, _, _ = nonlinear
    md = read_model_description(nl)
    res = simulate_fmu(str(nl), output=["phi", "xBN", "yBN"])
    assert res["time"][-1] == pytest.approx(10.0)
    for key in ("phi", "xBN", "yBN"):
        assert np.ptp(res[key]) <= rest_bound(md, res[key][0], 2 * mech.n)


def test_files_get_a_normal_files_permissions(plant, tmp_path):
    _, sys = plant
    old = os.umask(0o022)
    try:
        for name in ("p.mat", "p.npz", "p.fmu"):
            lx.export(sys, tmp_path / name)
            assert (tmp_path / name).stat().st_mode & 0o777 == 0o644
        os.umask(0o077)
        lx.export(sys, tmp_path / "private.npz")
        assert (tmp_path / "private.npz").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


def test_fmu_penalty_rule(monkeypatch):
    """alpha="auto" of a nonlinear FMU: the linearization's alpha where the ODE carries it, else lowered by
    steps of sqrt(10) until eps cond(M_p) is within the penalty error; an explicit alpha is taken as given."""
    import json
    import sys

    from linexport.export.fmu_penalty import AUTO_ALPHA_STEP, fmu_penalty
    from linexport.models import flexible_pendulum

    rigid = fourbar.build(N=1)
    kept = fmu_penalty(rigid)
    assert kept.rule == "auto" and kept.alpha == kept.alpha_linearization and len(kept.trials) == 1
    assert kept.rounding <= kept.penalty_error == pytest.approx(1e-7, rel=1e-6)  # R = ALPHA_RATIO
    mech = flexible_pendulum.build(n_p=2)
    op = lx.static_equilibrium(mech)
    lowered = fmu_penalty(mech, op)
    assert lowered.rule == "auto-lowered" and len(lowered.trials) == 4  # measured: 1.4e9 -> 4.5e7
    assert lowered.alpha == pytest.approx(lowered.alpha_linearization / AUTO_ALPHA_STEP**3, rel=1e-12)
    assert all(t.rounding > t.penalty_error for t in lowered.trials[:-1])
    assert lowered.trials[-1].rounding == lowered.rounding <= lowered.penalty_error
    assert lowered.rounding <= lowered.tolerance <= 2 * lowered.rounding
    assert lowered.operating_point.options["alpha"] == [lowered.alpha] * mech.m  # its own penalty equilibrium
    assert json.loads(json.dumps(lowered.annotation()))["alpha"] == lowered.alpha
    given = fmu_penalty(mech, op, alpha=1e7)
    assert given.rule == "given" and given.alpha == 1e7 and given.rounding <= given.penalty_error
    with pytest.raises(lx.ExportError, match="more than the penalty formulation's own error"):
        fmu_penalty(mech, op, alpha=lowered.alpha_linearization)  # an explicit alpha is not lowered
    stiff = lx.penalty_equilibrium(mech, op, alpha=lowered.alpha_linearization, omega=10.0)
    with pytest.raises(lx.ExportError, match="pass the constrained equilibrium"):
        fmu_penalty(mech, stiff)  # a penalty equilibrium fixes alpha, also for "auto"
    assert fmu_penalty(mech, lowered.operating_point).alpha == lowered.alpha
    monkeypatch.setattr(sys.modules["linexport.export.fmu_penalty"], "AUTO_ALPHA_STEPS", 2)
    with pytest.raises(lx.ExportError, match="lowered alpha 2 times by sqrt\\(10\\).*found none"):
        fmu_penalty(mech, op)


def test_mx_model_nonlinear_fmu(tmp_path):
    """The flexible pendulum (an MX graph) as a nonlinear FMU: valid, and at rest at its penalty equilibrium."""
    from linexport.models import flexible_pendulum

    from test_fmu_gallery import rest_bound

    mech = flexible_pendulum.build(n_p=2)
    path = lx.export_nonlinear_fmu(mech, tmp_path / "pendulum.fmu", alpha=1e7)
    assert validate_fmu(str(path)) == []
    res = simulate_fmu(str(path), output=["th1", "tip_deflection"])  # its DefaultExperiment: 10 s, tol 6e-7
    for key in ("th1", "tip_deflection"):
        assert np.ptp(res[key]) <= rest_bound(read_model_description(path), res[key][0], 2 * mech.n)


def test_relative_target_lands_where_asked(plant, tmp_path, monkeypatch):
    """The build runs in a temporary directory; a relative file name must still mean the caller's directory
    (it was written into the build directory and deleted with it)."""
    _, sys = plant
    monkeypatch.chdir(tmp_path)
    assert main(["export", "fourbar", "-p", "N=1", "-o", "relative.fmu"]) == 0
    assert (tmp_path / "relative.fmu").is_file() and validate_fmu(str(tmp_path / "relative.fmu")) == []
