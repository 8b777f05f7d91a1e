"""Bad input gets linexport's own clear error, leaves nothing behind, and never a raw traceback.

The start of the catalogue of issue 10: each case names what was wrong and what was expected."""

import os
import signal
import subprocess
import sys

import casadi as ca
import control as ct
import numpy as np
import pytest

import linexport as lx
from linexport.cli import main
from linexport.models import fourbar


@pytest.fixture(scope="module")
def plant():
    mech = fourbar.build(N=2)
    op = lx.static_equilibrium(mech)
    return mech, op, lx.linearize(mech, op, "rcs")


def moving(phi):
    q, qd, t = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("t")
    return lx.mechanism("moving", q=q, qd=qd, t=t, M=ca.SX.eye(3), f=[0, -9.81, -q[2]], phi=phi(q, t),
                        coordinates=["x", "y", "z"], q_guess=[0.0, 0.0, 0.1])


@pytest.mark.parametrize("phi", [lambda q, t: [q[0] - 0.1 * t, q[1]],
                                 lambda q, t: [q[0] ** 2 + q[1] ** 2 - (1 + 0.1 * t), q[0]]])
def test_moving_constraints_have_no_static_equilibrium(phi):
    """Phi_t was never checked (constraint_rates was unpacked in the wrong order): x = 0.1 t passed as static."""
    mech = moving(phi)
    with pytest.raises(lx.OperatingPointError, match="the constraints move"):
        lx.static_equilibrium(mech, [0.0, -1.0, 0.0])


API_CASES = [
    ("absurd guess", lambda m, op, lin: lx.static_equilibrium(m, fourbar.configuration(2, 1e300)),
     lx.ModelError, "leaves no digits"),
    ("dt overflow", lambda m, op, lin: lin.to_statespace(dt=1e300), lx.MethodError, "overflows"),
    ("dt negative", lambda m, op, lin: lin.to_statespace(dt=-1.0), lx.MethodError, "positive sample time"),
    ("sigma nan", lambda m, op, lin: lin.to_statespace(modes=1, sigma=float("nan")), lx.MethodError, "finite"),
    ("sigma text", lambda m, op, lin: lx.linearize(m, op, "mcs", eigs=1, sigma="abc"), lx.MethodError, "number"),
    ("sigma None", lambda m, op, lin: lx.linearize(m, op, "mcs", eigs=1, sigma=None), lx.MethodError, "number"),
    ("outputs int", lambda m, op, lin: lin.to_statespace(outputs=5), lx.MethodError, "list of output names"),
    ("outputs empty", lambda m, op, lin: lin.to_statespace(outputs=[]), lx.MethodError, "non-empty"),
    ("unknown output", lambda m, op, lin: lin.to_statespace(outputs=["zz"]), lx.MethodError, "unknown output"),
    ("bad reduction", lambda m, op, lin: lin.to_statespace(reduction="svd"), lx.MethodError, "reduction"),
    ("modes zero", lambda m, op, lin: lin.to_statespace(modes=0), lx.MethodError, "positive number of modes"),
    ("too many modes", lambda m, op, lin: lin.to_statespace(modes=3), lx.MethodError, "the model has 1"),
    ("eigs bool", lambda m, op, lin: lx.linearize(m, op, "mcs", eigs=True), lx.MethodError, "eigs"),
    ("formulas", lambda m, op, lin: lx.linearize(m, op, "mcs", formulas="exact"), lx.MethodError, "formulas"),
    ("not a mechanism", lambda m, op, lin: lx.linearize("fourbar"), lx.MethodError, "Mechanism"),
    ("not a point", lambda m, op, lin: lx.linearize(m, "op"), lx.MethodError, "OperatingPoint"),
    ("foreign point", lambda m, op, lin: lx.linearize(fourbar.build(N=3), op), lx.OperatingPointError,
     "coordinates"),
    ("penalty ode of text", lambda m, op, lin: lx.penalty_ode("x"), lx.MethodError, "Mechanism"),
    ("bad classifier", lambda m, op, lin: lx.eigenpairs(*lin.pencil()[1::-1], "infinite"), lx.MethodError,
     "Classifier"),
    ("descriptor n_finite", lambda m, op, lin: lx.descriptor(np.eye(2), np.eye(2), np.ones((2, 1)),
                                                             np.ones((1, 2)), n_finite=5), lx.MethodError,
     "n_finite"),
    ("descriptor nan", lambda m, op, lin: lx.descriptor(np.eye(1), [[np.nan]], [[1.0]], [[1.0]]), lx.MethodError,
     "finite"),
    ("load None", lambda m, op, lin: lx.load(None), lx.ExportError, "file name"),
    ("guess of no coordinate", lambda m, op, lin: m.guess({"nonsense": 1.0}), lx.ModelError,
     "has no coordinate 'nonsense'; expected one of xB0, yB0"),
    ("guess of no number", lambda m, op, lin: m.guess({"phi": "x"}), lx.ModelError,
     "initial guess for 'phi': expected a real number, received 'x'"),
]


@pytest.mark.parametrize("what, call, error, match", API_CASES, ids=[c[0] for c in API_CASES])
def test_api_bad_input(plant, what, call, error, match):
    with pytest.raises(error, match=match):
        call(*plant)


def test_statespace_without_inputs():
    """An input-free model is an autonomous plant (ẋ = A x, y = C x: a unit spring-mass, A = [[0, 1], [-1, 0]])
    where python-control can hold it, two outputs or more; with one output a clear error names the ways
    out, and the FMU of the Linearization itself is written."""
    q, qd = ca.SX.sym("q", 1), ca.SX.sym("qd", 1)
    mech = lx.mechanism("spring", q=q, qd=qd, M=ca.SX.eye(1), f=-q, phi=None, coordinates=["a"], q_guess=[0.1],
                        outputs={"a": q[0], "v": qd[0]})
    sys_ = lx.linearize(mech).to_statespace()
    assert sys_.B.shape == (2, 0) and sys_.D.shape == (2, 0)
    assert np.allclose(np.sort_complex(sys_.poles()), [-1j, 1j], atol=1e-14)
    one = mech.with_outputs({"a": q[0]}, replace=True)
    with pytest.raises(lx.MethodError, match="two or more outputs.*export the Linearization itself"):
        lx.linearize(one).to_statespace()


@pytest.mark.parametrize("content, name", [(b"", "empty.mat"), (b"PK\x03\x04garbage", "broken.npz"),
                                           (b"not a file at all", "text.npz")])
def test_damaged_files(tmp_path, content, name):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(lx.ExportError, match="not a readable"):
        lx.load(path)


def test_pickle_bearing_npz_is_refused(tmp_path):
    path = tmp_path / "evil.npz"
    np.savez(path, A=np.array([object()], dtype=object), linexport_format="linexport-export/1")
    with pytest.raises(lx.ExportError):
        lx.load(path)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_matrices_are_not_exported(tmp_path, bad):
    sys = ct.ss([[bad]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(lx.ExportError, match="real and finite"):
        lx.export(sys, tmp_path / "p.npz")
    assert list(tmp_path.iterdir()) == []


def test_non_finite_files_are_not_loaded(tmp_path, plant):
    path = lx.export(plant[2].to_statespace(["phi"]), tmp_path / "p.npz")
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files}
    fields["A"] = fields["A"] * np.nan
    np.savez(tmp_path / "q.npz", **fields)
    with pytest.raises(lx.ExportError, match="not real and finite"):
        lx.load(tmp_path / "q.npz")


@pytest.mark.parametrize("argv, match", [
    (["linearize", "fourbar", "--guess", "phi=1e300"], "leaves no digits"),
    (["export", "fourbar", "--dt", "1e300", "-o", "{tmp}/a.npz"], "overflows"),
    (["export", "fourbar", "--method", "rcs", "--outputs", ",", "-o", "{tmp}/a.npz"], "non-empty"),
    (["export", "fourbar", "--modes", "6", "-o", "{tmp}/a.npz"], "the model has 1"),
    (["export", "fourbar", "-o", "{tmp}/a.txt"], "expected a .mat, .npz or .fmu"),
    (["export", "fourbar", "-o", "{tmp}/missing/a.npz"], "does not exist"),
    (["export", "fourbar", "--reduction", "qz", "-o", "{tmp}/a.npz"], "reduction"),
    (["linearize", "fourbar", "-p", "N=1e300"], "N must be an integer"),
    (["linearize", "fourbar", "-O", "alpha=nan", "--method", "ucs"], "finite"),
    (["linearize", "fourbar", "--sigma", "1", "--eigs", "0"], "positive number of modes"),
    # a model without a guess function of its own (the four-bar has one): the unknown name, not its value
    (["linearize", "pendulum", "--guess", "nonsense=1"], "model 'pendulum' has no coordinate 'nonsense'; "
                                                         "expected one of P1_x, P1_y"),
    (["critical", "ziegler", "--param", "P", "--bracket", "-0.5:x"], "--bracket: expected A:B"),
])
def test_cli_bad_input(capsys, tmp_path, argv, match):
    code = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert code == 1 and match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no temporary file left


def test_killed_export_leaves_no_orphan_after_the_next(tmp_path):
    """A writer killed outright cannot remove its temporary file; the next write to that directory does."""
    script = (f"import os, time, pathlib; p = pathlib.Path({str(tmp_path)!r}); "
              "f = p / f'.a.npz.linexport-{os.getpid()}-x.tmp'; f.write_bytes(b'partial'); "
              "print('ready', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert [p.name for p in tmp_path.iterdir()] == [f".a.npz.linexport-{proc.pid}-x.tmp"]
    mech = fourbar.build(N=1)
    lx.export(lx.linearize(mech, None, "mcs").to_statespace(), tmp_path / "a.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]


def _mechanism(**changes):
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    base = dict(q=q, qd=qd, M=ca.SX.eye(2), f=[0, -9.81], phi=[q[0] ** 2 + q[1] ** 2 - 1], coordinates=["x", "y"],
                q_guess=[0.1, -0.9])
    base.update({k: (v(q) if callable(v) else v) for k, v in changes.items()})
    return lx.mechanism("probe", **base)


MORE_CASES = [
    ("parameter inf", lambda m, op, lin: m.with_parameters(k=float("inf")), lx.ParameterError, "finite"),
    ("parameter text", lambda m, op, lin: m.with_parameters(k="stiff"), lx.ParameterError, "real number"),
    ("unknown parameter", lambda m, op, lin: m.with_parameters(spring=1.0), lx.ParameterError, "no parameter"),
    ("alpha text", lambda m, op, lin: lx.linearize(m, op, "ucs", alpha="big"), lx.MethodError, "alpha"),
    ("alpha negative", lambda m, op, lin: lx.linearize(m, op, "ucs", alpha=-1.0), lx.MethodError, "alpha"),
    ("rank_tol", lambda m, op, lin: lx.linearize(m, op, "rcs", rank_tol=2.0), lx.MethodError, "rank_tol"),
    ("independent int", lambda m, op, lin: lx.linearize(m, op, "mcs", independent=5), lx.MethodError,
     "coordinate names"),
    ("basis", lambda m, op, lin: lx.linearize(m, op, "mcs", basis="svd"), lx.MethodError, "basis"),
    ("on_singular", lambda m, op, lin: lx.linearize(m, op, "mcs", on_singular="maybe"), lx.MethodError,
     "on_singular"),
    ("huge N", lambda m, op, lin: fourbar.build(N=10**6), lx.ParameterError, "N must be an integer"),
    ("zero elements", lambda m, op, lin: __import__("linexport.models.flexible_pendulum",
                                                       fromlist=["build"]).build(n_p=0), lx.ParameterError, "n_p"),
    ("singular mass", lambda m, op, lin: lx.linearize(_mechanism(M=ca.SX.zeros(2, 2))), lx.ConvergenceError,
     "mass matrix is singular"),
    ("unsatisfiable constraint", lambda m, op, lin: lx.static_equilibrium(
        _mechanism(phi=lambda q: [q[0] ** 2 + 1])), lx.ConvergenceError, "static equilibrium"),
    # two circles with one Jacobian row: the second was left out of Newton's system as dependent and never
    # checked, and q = (0, -1) came back with |Phi_2| = 3 as an equilibrium (issue 22)
    ("contradicting constraints", lambda m, op, lin: lx.static_equilibrium(
        _mechanism(phi=lambda q: [q[0] ** 2 + q[1] ** 2 - 1, q[0] ** 2 + q[1] ** 2 - 4])), lx.ConvergenceError,
     "contradict each other"),
    ("export to None", lambda m, op, lin: lx.export(lin.to_statespace(), None), lx.ExportError,
     "expected a file name"),
    ("export to a number", lambda m, op, lin: lx.export(lin.to_statespace(), 123), lx.ExportError,
     "received int"),
    ("FMU to None", lambda m, op, lin: lx.export_fmu(lin.to_statespace(["phi"]), None), lx.ExportError,
     "expected a file name"),
    ("penalty alpha", lambda m, op, lin: lx.penalty_equilibrium(m, op, alpha=-1.0, omega=10.0),
     lx.OperatingPointError, "positive"),
    ("operating point size", lambda m, op, lin: lx.operating_point(m, [0.0, 1.0]), lx.OperatingPointError,
     "expected 7 finite values"),
    ("operating point off the constraints", lambda m, op, lin: lx.operating_point(m, op.q + 0.1),
     lx.OperatingPointError, "violates the constraints"),
    ("hostile FMU name", lambda m, op, lin: lx.export_fmu(lin.to_statespace(["phi"]), "x.fmu", name="$$$"),
     lx.ExportError, "C identifier"),
    ("FMU of a descriptor", lambda m, op, lin: lx.export_fmu(lin.to_descriptor(), "x.fmu"), lx.ExportError,
     "StateSpace"),
    ("export something else", lambda m, op, lin: lx.export("plant", "x.npz"), lx.ExportError, "StateSpace"),
]


@pytest.mark.parametrize("what, call, error, match", MORE_CASES, ids=[c[0] for c in MORE_CASES])
def test_more_api_bad_input(plant, tmp_path, monkeypatch, what, call, error, match):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error, match=match):
        call(*plant)
    assert list(tmp_path.iterdir()) == []  # nothing partial on disk


def test_foreign_and_directory_targets(tmp_path, plant):
    sys = plant[2].to_statespace(["phi"])
    np.savez(tmp_path / "foreign.npz", A=np.eye(2))
    with pytest.raises(lx.ExportError, match="not a linexport export"):
        lx.load(tmp_path / "foreign.npz")
    (tmp_path / "taken.npz").mkdir()
    with pytest.raises(lx.ExportError):
        lx.export(sys, tmp_path / "taken.npz", overwrite=True)
    lx.export(sys, tmp_path / "once.npz")
    with pytest.raises(lx.ExportError, match="exists"):
        lx.export(sys, tmp_path / "once.npz")
    with pytest.raises(lx.ExportError, match="no such file"):
        lx.load(tmp_path / "taken.npz")  # a directory
    (tmp_path / "plant.txt").write_text("A = 1")
    with pytest.raises(lx.ExportError, match="expected a .mat or .npz"):
        lx.load(tmp_path / "plant.txt")
