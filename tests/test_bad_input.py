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
]


@pytest.mark.parametrize("what, call, error, match", API_CASES, ids=[c[0] for c in API_CASES])
def test_api_bad_input(plant, what, call, error, match):
    with pytest.raises(error, match=match):
        call(*plant)


def test_statespace_without_inputs_is_a_clear_error():
    q, qd = ca.SX.sym("q", 1), ca.SX.sym("qd", 1)
    mech = lx.mechanism("spring", q=q, qd=qd, M=ca.SX.eye(1), f=-q, phi=None, coordinates=["a"], q_guess=[0.1],
                        outputs={"a": q[0]})
    with pytest.raises(lx.MethodError, match="at least one input and one output"):
        lx.linearize(mech).to_statespace()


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
