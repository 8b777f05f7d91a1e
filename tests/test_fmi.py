"""The FMUs in importers linexport did not write: FMI 2.0 and 3.0 x model exchange and co-simulation x the
linear four-bar, the nonlinear four-bar and the cart-pole (linear and nonlinear).

References are python-control's: ``forced_response`` of the StateSpace (model exchange, CVode), of its
``c2d(sys, h, 'euler')`` (FMPy's fixed-step Euler) and of ``c2d(sys, h, 'zoh')`` (co-simulation); for the
nonlinear FMUs, the same penalty ODE (Eq. 12) evaluated by CasADi in Python, not by the FMU's C code:
integrated by SUNDIALS' CVODES at rtol 1e-12, and its Euler map as a discrete python-control ``nlsys``.  The checkers: FMPy's ``validate_fmu`` and ``fmutool -check`` (fmu-manipulation-toolbox).
"""

import ctypes
import json
import pathlib
import shutil
import subprocess
import sys
import textwrap
import zipfile

import control as ct
import numpy as np
import pytest
from fmpy import extract, instantiate_fmu, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import linexport as lx
from linexport.export.fmu_penalty import fmu_penalty
from linexport.models import cartpole, fourbar

VERSIONS = (2, 3)
HANGING = {"T_x": 0.0, "T_y": -0.5}
STOP = 2.0


def _linear(mech, op):
    return lx.linearize(mech, op, "mcs", bounds=False).to_statespace()


CASES = {
    # name: (build, guess, linear?, input, input step, start-value kick {state: value})
    "fourbar_lin": (lambda: fourbar.build(N=5, c=1.0), None, True, "tau", 1.0, {"x_phi": 0.05}),
    "cartpole_lin": (lambda: cartpole.build(b=0.3), HANGING, True, "F", 0.5, {"T_x_dot": 0.2}),
    "fourbar_nl": (lambda: fourbar.build(N=1, c=0.5), None, False, "tau", 0.5, {}),
    "cartpole_nl": (lambda: cartpole.build(b=0.3), HANGING, False, "F", 2.0, {"T_x_dot": 0.3}),
}


class Case:
    """One exported model: its FMUs (per FMI version) and the python-control reference."""

    def __init__(self, name, directory):
        build, guess, linear, self.input, self.step, self.kick = CASES[name]
        self.name, self.linear = name, linear
        self.cache = {}
        self.mech = build()
        self.op = lx.static_equilibrium(self.mech, guess)
        self.fmus = {}
        if linear:
            self.sys = _linear(self.mech, self.op)
            for v in VERSIONS:
                self.fmus[v] = lx.export_fmu(self.sys, directory / f"{name}{v}.fmu", fmi_version=v)
        else:
            for v in VERSIONS:
                self.fmus[v] = lx.export_nonlinear_fmu(self.mech, directory / f"{name}{v}.fmu", op=self.op,
                                                       fmi_version=v)
            choice = fmu_penalty(self.mech, self.op)
            self.acc = lx.penalty_ode(self.mech, choice.options)
            self.x0 = np.concatenate([choice.operating_point.q, np.zeros(self.mech.n)])
            self.u0 = np.asarray(choice.operating_point.u, dtype=float)
        md = read_model_description(str(self.fmus[2]))
        self.states = [v.name for v in md.modelVariables if v.causality == "local" and
                       not v.name.startswith("der(")]

    def start_vector(self):
        x = np.zeros(len(self.states)) if self.linear else self.x0.copy()
        for key, value in self.kick.items():
            x[self.states.index(key)] += value
        return x

    def start_values(self):
        return dict(zip(self.states, self.start_vector()))

    def nlsys(self, dt=0):
        n, p = self.mech.n, self.mech.parameter_values

        def f(x, u):
            return np.concatenate([x[n:], np.asarray(self.acc(x[:n], x[n:], u, p, 0.0)).ravel()])

        if dt:
            return ct.nlsys(lambda t, x, u, params: x + dt * f(x, u), None, states=2 * n,
                            inputs=len(self.mech.inputs), dt=dt)
        return ct.nlsys(lambda t, x, u, params: f(x, u), None, states=2 * n, inputs=len(self.mech.inputs))

    def u_level(self):
        return (0.0 if self.linear else self.u0[0]) + self.step

    def reference(self, T, how, h=None):
        """The states along T by python-control: 'exact', 'euler' (step h) or 'zoh' (step h)."""
        key = (how, h, T.size, float(T[-1]))
        if key not in self.cache:
            self.cache[key] = self._reference(T, how, h)
        return self.cache[key]

    def _reference(self, T, how, h):
        U = np.full((1, T.size), self.u_level())
        X0 = self.start_vector()
        if self.linear:
            sys = self.sys if how == "exact" else ct.c2d(self.sys, h, how)
            return ct.forced_response(sys, T=T, U=U, X0=X0, return_x=True).states
        if how == "euler":
            return ct.input_output_response(self.nlsys(h), T=T, U=U, X0=X0).states
        return cvodes(self.acc, self.mech, X0, U[0, 0], T)

    def simulate(self, version, fmi_type, **kw):
        signal = np.array([(0.0, self.u_level()), (STOP, self.u_level())],
                          dtype=[("time", float), (self.input, float)])
        res = simulate_fmu(str(self.fmus[version]), fmi_type=fmi_type, stop_time=STOP, input=signal,
                           start_values=self.start_values(), output=self.states, **kw)
        return res["time"], np.array([res[s] for s in self.states])


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmi")
    return {name: Case(name, d) for name in CASES}


def cvodes(acc, mech, x0, u, T):
    """The penalty ODE integrated by SUNDIALS' CVODES through CasADi (BDF, exact Jacobian, rtol 1e-12) on
    the grid T: the same equations as the FMU, evaluated by CasADi's virtual machine, not the FMU's C code.
    (python-control's nlsys under SciPy's Radau at rtol 1e-12 agrees; it took 50 to 300 s a case.)"""
    import casadi as ca

    n = mech.n
    x = ca.MX.sym("x", 2 * n)
    f = ca.vertcat(x[n:], acc(x[:n], x[n:], u, mech.parameter_values, 0.0))
    F = ca.integrator("reference", "cvodes", {"x": x, "ode": f}, float(T[0]), list(T[1:]),
                      {"reltol": 1e-12, "abstol": 1e-14, "max_num_steps": 10**6})
    return np.column_stack([x0, np.array(F(x0=x0)["xf"])])


def relative(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", CASES)
def test_valid_in_fmpy_and_fmutool(cases, name, version):
    path = cases[name].fmus[version]
    assert validate_fmu(str(path)) == []
    out = subprocess.run([shutil.which("fmutool") or "fmutool", "-input", str(path), "-check"],
                         capture_output=True, text=True)
    text = out.stdout + out.stderr
    assert f"compliant with FMI-{version}.0" in text and f"No semantic error against the FMI-{version}" in text
    assert "ERROR" not in text


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", CASES)
def test_model_exchange_with_cvode(cases, name, version):
    """CVode at rtol 1e-11 against the exact response (linear) or CVODES at 1e-12 (nonlinear): 1e-8 relative.
    The nonlinear equations round their accelerations at eps cond(M_p) relative (7e-9 for the four-bar,
    the FMU's own tolerance), which both sides see alike."""
    c = cases[name]
    T, X = c.simulate(version, "ModelExchange", solver="CVode", relative_tolerance=1e-11, output_interval=0.01)
    assert relative(X, c.reference(T, "exact")) < 1e-8


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", CASES)
def test_model_exchange_with_fixed_step_euler(cases, name, version):
    """FMPy's forward Euler (h = 1e-3; no event indicators) is python-control's Euler map step for step."""
    c = cases[name]
    h = 1e-3
    T, X = c.simulate(version, "ModelExchange", solver="Euler", step_size=h, output_interval=h)
    assert relative(X, c.reference(T, "euler", h)) < 1e-8


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", CASES)
def test_co_simulation(cases, name, version):
    """FMPy as co-simulation master at 0.01 s: the linear plants step exactly as c2d(sys, h, 'zoh') (1e-12);
    the nonlinear ones integrate (Radau, step doubling at the DefaultExperiment tolerance) to 1e-8 of CVODES
    at 1e-12."""
    c = cases[name]
    h = 0.01
    T, X = c.simulate(version, "CoSimulation", output_interval=h)
    if c.linear:
        assert relative(X, c.reference(T, "zoh", h)) < 1e-12
    else:
        assert relative(X, c.reference(T, "exact")) < 1e-8


class Slave:
    """An FMU instance driven by hand through FMPy's low-level API (FMI 2.0 and 3.0 alike)."""

    def __init__(self, path, fmi_type="CoSimulation"):
        self.md = read_model_description(str(path))
        self.v3 = self.md.fmiVersion.startswith("3")
        self.unzipped = extract(str(path))
        self.fmu = instantiate_fmu(self.unzipped, self.md, fmi_type=fmi_type)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()

    def start(self):
        self.fmu.exitInitializationMode()

    def get(self, names):
        vrs = [self.vr[n] for n in names]
        return np.array(self.fmu.getFloat64(vrs) if self.v3 else self.fmu.getReal(vrs))

    def set(self, values: dict):
        vrs, vals = [self.vr[n] for n in values], list(values.values())
        self.fmu.setFloat64(vrs, vals) if self.v3 else self.fmu.setReal(vrs, vals)

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def state(self):
        return self.fmu.getFMUState() if self.v3 else self.fmu.getFMUstate()

    def restore(self, s):
        self.fmu.setFMUState(s) if self.v3 else self.fmu.setFMUstate(s)

    def serialize(self, s):
        return self.fmu.serializeFMUState(s) if self.v3 else self.fmu.serializeFMUstate(s)

    def deserialize(self, b):
        return self.fmu.deserializeFMUState(b) if self.v3 else self.fmu.deSerializeFMUstate(b)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipped, ignore_errors=True)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["fourbar_lin", "cartpole_lin"])
def test_zero_order_hold_for_any_step_size(cases, name, version):
    """Steps of 0.01, 0.05, 0.013, 0.2, 1e-4 s with the input changed before each: every step is
    c2d(sys, h, 'zoh') of that h (1e-12 relative)."""
    c = cases[name]
    s = Slave(c.fmus[version])
    s.set(c.start_values())
    s.start()
    x, t = c.start_vector(), 0.0
    for k, h in enumerate([0.01, 0.05, 0.013, 0.2, 1e-4, 0.05]):
        u = np.sin(1.0 + k)
        s.set({c.input: u})
        s.step(t, h)
        d = ct.c2d(c.sys, h, "zoh")
        x = d.A @ x + d.B[:, 0] * u
        t += h
        assert relative(s.get(c.states), x) < 1e-12
    s.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_state_rollback_and_serialization(cases, version):
    """Get an FMU state, step, restore, step again: the same bits; serialized and restored likewise."""
    c = cases["fourbar_nl"]
    s = Slave(c.fmus[version])
    s.set({c.input: c.u_level()})
    s.start()
    s.step(0.0, 0.1)
    saved = s.state()
    blob = s.serialize(saved)
    s.step(0.1, 0.1)
    first = s.get(c.states)
    s.restore(saved)
    s.step(0.1, 0.1)
    assert np.array_equal(s.get(c.states), first)
    s.restore(s.deserialize(blob))
    s.step(0.1, 0.1)
    assert np.array_equal(s.get(c.states), first)
    s.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_value_references_are_checked(cases, version):
    """An unknown value reference is an error, not a read out of bounds; FMI 3.0 answers time (0)."""
    from fmpy.fmi1 import FMICallException

    c = cases["fourbar_lin"]
    s = Slave(c.fmus[version])
    s.start()
    with pytest.raises(FMICallException):
        s.fmu.getFloat64([4294967295]) if s.v3 else s.fmu.getReal([4294967295])
    if s.v3:
        s.step(0.0, 0.25)
        assert s.fmu.getFloat64([0]) == [0.25]
    else:
        with pytest.raises(FMICallException):
            s.fmu.getReal([0])  # FMI 2.0 has no time variable
    s.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_directional_derivatives(cases, version):
    """Linear: d der(x)/dx and d y/du are A and D exactly (the generated Jacobian of A x + B u); nonlinear,
    at a moving state: central differences of the FMU's own derivatives, to their truncation and rounding."""
    lin = cases["fourbar_lin"]
    s = Slave(lin.fmus[version], "ModelExchange")
    s.start()
    der = [s.vr[f"der({n})"] for n in lin.states]
    for j, name in enumerate(lin.states):
        col = s.fmu.getDirectionalDerivative(der, [s.vr[name]], [1.0])
        np.testing.assert_array_equal(col, lin.sys.A[:, j])
    outs = [s.vr[n] for n in lin.sys.output_labels]
    np.testing.assert_array_equal(s.fmu.getDirectionalDerivative(outs, [s.vr["tau"]], [1.0]), lin.sys.D[:, 0])
    s.close()
    nl = cases["fourbar_nl"]
    s = Slave(nl.fmus[version], "ModelExchange")
    x = nl.start_vector()
    x[nl.mech.n:] = 0.3  # moving
    s.set(dict(zip(nl.states, x)))
    s.start()
    der = [s.vr[f"der({n})"] for n in nl.states]
    seed = np.linspace(-1.0, 1.0, len(x))
    exact = np.array(s.fmu.getDirectionalDerivative(der, [s.vr[n] for n in nl.states], list(seed)))
    set_states = s.fmu.setContinuousStates
    get_der = s.fmu.getContinuousStateDerivatives if s.v3 else s.fmu.getDerivatives
    e = 1e-6
    set_states((ctypes.c_double * len(x))(*(x + e * seed)), len(x))
    plus = np.empty(len(x))
    get_der(plus.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(x))
    set_states((ctypes.c_double * len(x))(*(x - e * seed)), len(x))
    minus = np.empty(len(x))
    get_der(minus.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(x))
    fd = (plus - minus) / (2 * e)
    # truncation e^2 |f'''| and rounding eps cond(M_p) |f| / e: both below 1e-4 of |J seed| here
    assert relative(fd, exact) < 1e-4
    s.close()


def test_sources_rebuild_bitwise_with_fmpy_compile(cases, tmp_path):
    """Remove the binaries, rebuild with `fmpy compile` (CMake, FMPy's own build): the same numbers, bit for
    bit, in co-simulation and model exchange, FMI 2.0 and 3.0."""
    if shutil.which("cmake") is None:
        pytest.skip("fmpy compile needs CMake")
    for version in VERSIONS:
        c = cases["fourbar_nl"]
        stripped = tmp_path / f"rebuilt{version}.fmu"
        with zipfile.ZipFile(c.fmus[version]) as zin, zipfile.ZipFile(stripped, "w") as zout:
            for item in zin.infolist():
                if not item.filename.startswith("binaries/"):
                    zout.writestr(item, zin.read(item))
        subprocess.run([sys.executable, "-m", "fmpy", "compile", str(stripped)], check=True, capture_output=True)
        for fmi_type in ("CoSimulation", "ModelExchange"):
            signal = np.array([(0.0, c.u_level()), (1.0, c.u_level())], dtype=[("time", float), ("tau", float)])
            a = simulate_fmu(str(c.fmus[version]), fmi_type=fmi_type, stop_time=1.0, input=signal,
                             output=c.states)
            b = simulate_fmu(str(stripped), fmi_type=fmi_type, stop_time=1.0, input=signal, output=c.states)
            for name in c.states:
                assert np.array_equal(a[name], b[name]), (version, fmi_type, name)


def test_c99_pedantic(cases, tmp_path):
    """Every source of every FMU compiles under -std=c99 -pedantic-errors -Wall -Werror."""
    from linexport.export.fmi._build import compiler, fmi_headers

    for c in cases.values():
        for version, path in c.fmus.items():
            d = tmp_path / f"{c.name}{version}"
            with zipfile.ZipFile(path) as z:
                z.extractall(d)
            for src in (d / "sources").glob("*.c"):
                out = subprocess.run([*compiler().split(), "-std=c99", "-pedantic-errors", "-Wall", "-Werror", "-c",
                                      "-I", str(d / "sources"), "-I", str(fmi_headers()), str(src), "-o",
                                      str(tmp_path / "x.o")], capture_output=True, text=True)
                assert out.returncode == 0, out.stderr


def test_two_fmus_in_one_process_with_global_scope(cases, tmp_path):
    """Two four-bar plants (same model, other damping) and the nonlinear four-bar, their binaries loaded
    RTLD_GLOBAL into one process before FMPy loads them: each simulates as it does alone."""
    damped = fourbar.build(N=5, c=3.0)
    other = lx.export_fmu(_linear(damped, lx.static_equilibrium(damped)), tmp_path / "other.fmu")
    paths = [cases["fourbar_lin"].fmus[2], other, cases["fourbar_nl"].fmus[2], cases["fourbar_lin"].fmus[3]]
    idents = [read_model_description(str(p)).coSimulation.modelIdentifier for p in paths]
    assert len(set(idents[:3])) == 3
    script = textwrap.dedent("""
        import ctypes, json, sys, zipfile, tempfile, pathlib
        import numpy as np
        from fmpy import simulate_fmu
        paths = json.loads(sys.argv[1])
        keep = []
        for p in paths:  # global scope: every exported symbol of each binary is visible to the next
            d = pathlib.Path(tempfile.mkdtemp())
            with zipfile.ZipFile(p) as z:
                z.extractall(d)
            for so in d.glob("binaries/*/*.so"):
                keep.append(ctypes.CDLL(str(so), mode=ctypes.RTLD_GLOBAL))
        out = {}
        for p in paths:
            r = simulate_fmu(p, fmi_type="ModelExchange", stop_time=1.0, start_values={}, output=["phi"])
            out[p] = r["phi"].tolist()
        print(json.dumps(out))
    """)

    def run(selection):
        proc = subprocess.run([sys.executable, "-c", script, json.dumps([str(p) for p in selection])],
                              capture_output=True, text=True, check=True)
        return json.loads(proc.stdout.strip().splitlines()[-1])

    together = run(paths)
    for p in paths:
        alone = run([p])
        assert together[str(p)] == alone[str(p)]


def test_cli_writes_every_version_and_kind(tmp_path):
    from linexport.cli import main

    for version in ("2", "3"):
        for kind in ("me", "cs", "both"):
            out = tmp_path / f"p{version}{kind}.fmu"
            assert main(["export", "fourbar", "-p", "N=1", "--method", "mcs", "--fmi-version", version,
                         "--fmu-kind", kind, "-o", str(out)]) == 0
            md = read_model_description(str(out))
            assert md.fmiVersion.startswith(version)
            assert (md.modelExchange is not None) == (kind in ("me", "both"))
            assert (md.coSimulation is not None) == (kind in ("cs", "both"))
    with pytest.raises(SystemExit):
        main(["export", "fourbar", "--fmi-version", "4", "-o", str(tmp_path / "x.fmu")])
    assert main(["export", "fourbar", "--fmi-version", "3", "-o", str(tmp_path / "x.mat")]) == 1


def test_identifiers_are_unique_per_content(cases, tmp_path):
    """The same model at other parameters gets another identifier; the same content the same one."""
    c = cases["fourbar_lin"]
    again = lx.export_fmu(c.sys, tmp_path / "again.fmu")
    ident = [read_model_description(str(p)).coSimulation.modelIdentifier for p in (c.fmus[2], again)]
    assert ident[0] == ident[1] and ident[0].startswith("fourbar_mcs_")
    nl = read_model_description(str(cases["fourbar_nl"].fmus[2])).coSimulation.modelIdentifier
    assert nl.startswith("fourbar_nonlinear_") and nl != ident[0]


def test_bad_options(cases, tmp_path):
    c = cases["fourbar_lin"]
    with pytest.raises(lx.ExportError, match="fmi_version: expected 2 or 3"):
        lx.export_fmu(c.sys, tmp_path / "x.fmu", fmi_version=1)
    with pytest.raises(lx.ExportError, match="kind: expected one of me, cs, both"):
        lx.export_fmu(c.sys, tmp_path / "x.fmu", kind="hybrid")
    assert not (tmp_path / "x.fmu").exists()
    assert pathlib.Path(c.fmus[2]).is_file()


def _gallery():
    import linexport.models as gallery

    return list(gallery.available())


@pytest.mark.parametrize("name", _gallery())
def test_every_gallery_model_exports_both_versions_and_kinds(name, tmp_path):
    """`linexport export MODEL -o X.fmu` at the gallery defaults: a linear FMU for FMI 2.0 and 3.0 with both
    interfaces, valid, whose co-simulation steps as c2d(sys, 0.1, 'zoh') from a unit state, to 1e-12 or, for
    an ill-scaled A, to 100 eps |A h|_1: the exponential's relative condition number is at least |A h| (Van
    Loan 1977), so two stable algorithms (SciPy's and the FMU's) may differ by that much (the flexible
    pendulum, |A h|_1 = 4e12).  The FMU is written from the Linearization (as the CLI does: models without
    inputs too); the reference is python-control's StateSpace of the same linearization, given a second
    output where the model has one and no input (python-control 0.10 cannot hold a 1 x 0 D: Ziegler's)."""
    import linexport.models as gallery

    mech = gallery.build(name)
    op = lx.static_equilibrium(mech)
    lin = lx.linearize(mech, op, "mcs", bounds=False)
    if not mech.inputs and len(mech.outputs) == 1:
        extra = mech.with_outputs({"q0_reference": mech.symbols.q[0]})
        sys_ = lx.linearize(extra, op, "mcs", bounds=False).to_statespace()
    else:
        sys_ = lin.to_statespace()
    x0 = np.ones(sys_.nstates)
    d = ct.c2d(sys_, 0.1, "zoh")
    from linexport.cli import main

    for version in VERSIONS:
        path = tmp_path / f"{name}{version}.fmu"
        if version == 2:  # the CLI, which exports the Linearization it makes
            assert main(["export", name, "-o", str(path), "--fmi-version", "2"]) == 0
        else:
            lx.export_fmu(lin, path, fmi_version=version)
        assert validate_fmu(str(path)) == []
        s = Slave(path)
        states = [v.name for v in s.md.modelVariables if v.causality == "local" and not v.name.startswith("der(")]
        assert len(states) == sys_.nstates
        s.set(dict(zip(states, x0)))
        s.start()
        s.step(0.0, 0.1)
        tol = max(1e-12, 100 * np.finfo(float).eps * 0.1 * np.linalg.norm(sys_.A, 1))
        assert relative(s.get(states), d.A @ x0) < tol
        s.close()
