"""Export to .mat/.npz and load back: exact round trips, names, metadata, atomic writes, bad input."""

import os

import numpy as np
import pytest
import scipy.io

import linexport as lx
from linexport.cli import main
from linexport.models import fourbar


@pytest.fixture(scope="module")
def lins():
    mech = fourbar.build(N=5, c=1.0)
    op = lx.static_equilibrium(mech)
    return {m: lx.linearize(mech, op, m) for m in lx.METHODS}


@pytest.mark.parametrize("suffix", [".mat", ".npz"])
@pytest.mark.parametrize("kind", ["mcs", "rcs", "rcs-descriptor", "mcs-discrete"])
def test_round_trip_is_exact(tmp_path, lins, suffix, kind):
    method = kind.split("-")[0]
    if kind.endswith("descriptor"):
        system = lins[method].to_descriptor()
    else:
        system = lins[method].to_statespace(dt=0.01 if kind.endswith("discrete") else None)
    back = lx.load(lx.export(system, tmp_path / f"plant{suffix}"))
    if isinstance(system, lx.DescriptorSystem):
        for k in "EABCD":
            assert np.array_equal(getattr(system, k), getattr(back, k))  # bitwise
        assert back.states == system.states and back.outputs == system.outputs
        meta = back.metadata
    else:
        for k in "ABCD":
            assert np.array_equal(getattr(system, k), getattr(back, k))
        assert back.state_labels == system.state_labels and back.output_labels == system.output_labels
        assert back.input_labels == ["tau"]
        assert back.dt == system.dt
        meta = back.linexport_metadata
    assert meta["model"] == "fourbar" and meta["method"] == method
    assert meta["parameters"]["N"] == 5 and meta["parameters"]["c"] == 1.0
    assert np.array_equal(meta["q0"], lins[method].operating_point.q)
    assert meta["linexport_version"] == lx.__version__


def test_mat_is_matlab_shaped(tmp_path, lins):
    path = lx.export(lins["rcs"].to_descriptor(), tmp_path / "d.mat")
    info = dict((name, (shape, cls)) for name, shape, cls in scipy.io.whosmat(path))
    assert info["E"][1] == "double" and info["states"][1] == "cell" and info["outputs"][1] == "cell"
    assert {"A", "B", "C", "D", "E", "q0", "qd0", "u0", "lambda0", "dt", "model", "method"} <= set(info)


def test_existing_file_is_kept_and_writes_are_atomic(tmp_path, lins, monkeypatch):
    target = tmp_path / "plant.npz"
    sys = lins["mcs"].to_statespace()
    lx.export(sys, target)
    before = target.read_bytes()
    with pytest.raises(lx.ExportError, match="exists"):
        lx.export(sys, target)

    def broken(src, dst):  # the rename fails: no partial file, the old file untouched
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(lx.ExportError, match="cannot write"):
        lx.export(lins["ucs"].to_statespace(), target, overwrite=True)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plant.npz"]


def test_bad_files(tmp_path, lins):
    junk = tmp_path / "junk.npz"
    np.savez(junk, A=np.eye(2))
    with pytest.raises(lx.ExportError, match="not a linexport export"):
        lx.load(junk)
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(lx.ExportError, match="not a readable"):
        lx.load(tmp_path / "x.npz")
    with pytest.raises(lx.ExportError, match="no such file"):
        lx.load(tmp_path / "missing.mat")
    with pytest.raises(lx.ExportError, match=".mat, .npz or .fmu"):
        lx.export(lins["mcs"].to_statespace(), tmp_path / "plant.txt")
    with pytest.raises(lx.ExportError, match="does not exist"):
        lx.export(lins["mcs"].to_statespace(), tmp_path / "nodir" / "plant.mat")
    with pytest.raises(lx.ExportError, match="expected a control.StateSpace"):
        lx.export("plant", tmp_path / "plant.mat")
    with pytest.raises(lx.MethodError, match="positive sample time"):
        lins["mcs"].to_statespace(dt=0.0)


def test_discretisation_is_zero_order_hold(lins):
    import scipy.linalg as sla

    c = lins["mcs"].to_statespace()
    d = lins["mcs"].to_statespace(dt=0.05)
    np.testing.assert_allclose(d.A, sla.expm(0.05 * c.A), rtol=1e-12)


def test_cli_export(tmp_path, capsys):
    out = tmp_path / "plant.mat"
    assert main(["export", "fourbar", "-p", "N=5", "--method", "rcs", "--format", "mat", "-o", str(out)]) == 0
    sys = lx.load(out)
    assert sys.nstates == 2 and sys.output_labels == ["phi", "xBN", "yBN", "F_rod0"]  # RCS: the reaction too
    assert main(["export", "fourbar", "--method", "rcs", "--descriptor", "-o", str(tmp_path / "d.npz")]) == 0
    assert isinstance(lx.load(tmp_path / "d.npz"), lx.DescriptorSystem)
    assert main(["export", "fourbar", "-o", str(out)]) == 1
    assert "exists" in capsys.readouterr().err


def test_damaged_exports(tmp_path, lins):
    good = lx.export(lins["rcs"].to_descriptor(), tmp_path / "d.mat")
    raw = {k: v for k, v in scipy.io.loadmat(good).items() if not k.startswith("__")}
    for change, name in ((lambda d: d.pop("E"), "noE"), (lambda d: d.update(kind="garbage"), "kind"),
                         (lambda d: d.update(dt=-1.0), "dt"), (lambda d: d.update(A=np.eye(3)), "shape")):
        bad = dict(raw)
        change(bad)
        scipy.io.savemat(tmp_path / f"{name}.mat", bad)
        with pytest.raises(lx.ExportError, match="damaged"):
            lx.load(tmp_path / f"{name}.mat")
    assert lx.load(good).n_finite == 2  # the count of finite eigenvalues travels with the descriptor


def test_cli_export_errors(tmp_path, capsys):
    assert main(["export", "fourbar", "-o", str(tmp_path / "a.npz"), "--format", "mat"]) == 1
    assert "does not match" in capsys.readouterr().err
    assert main(["linearize", "fourbar", "--eigs", "0"]) == 1
    assert "positive number of modes" in capsys.readouterr().err


@pytest.mark.uses_bounds
@pytest.mark.parametrize("suffix", [".mat", ".npz"])
def test_plants_without_inputs(tmp_path, suffix):
    """A Linearization is exported as to_statespace would realise it, also without inputs: Andrews' mechanism
    (three outputs) reads back as the StateSpace python-control makes of the same matrices; Ziegler's column
    (one output), which python-control 0.10 cannot hold, is written by the CLI and its loading says why it
    cannot be a StateSpace, naming where the matrices are."""
    from linexport.models import resolve

    mech = resolve("andrews").build()
    lin = lx.linearize(mech, lx.static_equilibrium(mech), "mcs")
    back = lx.load(lx.export(lin, tmp_path / f"andrews{suffix}"))
    ref = lin.to_statespace()
    assert back.B.shape == (2, 0) and np.array_equal(back.A, ref.A) and np.array_equal(back.C, ref.C)
    assert back.output_labels == ref.output_labels
    out = tmp_path / f"ziegler{suffix}"
    assert main(["export", "ziegler", "-o", str(out)]) == 0
    with pytest.raises(lx.ExportError, match="without inputs and with one output.*numpy.load / scipy.io.loadmat"):
        lx.load(out)
    raw = np.load(out) if suffix == ".npz" else scipy.io.loadmat(out)
    A = np.asarray(raw["A"])
    ziegler = resolve("ziegler").build()
    zlin = lx.linearize(ziegler, lx.static_equilibrium(ziegler), "mcs")
    s = zlin.eigenvalues()
    lam, V = np.linalg.eig(A)
    # the linearization's own bound plus what forming and solving A may cost (Bauer-Fike: cond(V) eps |A|)
    tol = zlin.eigenvalue_bounds.max() + 10 * np.linalg.cond(V) * np.finfo(float).eps * np.linalg.norm(A, 2)
    assert np.max(np.abs(np.sort_complex(lam) - np.sort_complex(s))) <= tol


@pytest.mark.parametrize("suffix", [".mat", ".npz", ".fmu"])
def test_read_notes_returns_what_the_file_carries(tmp_path, suffix):
    """The notes of a linearization at the singular configuration of Section 5.1 travel into every format and
    come back by read_notes without building the system (what the CLI prints after writing a file)."""
    from linexport.export import metadata, read_notes

    mech = fourbar.build(N=1, k=0.0, gx=9.81, gy=0.0)
    lin = lx.linearize(mech, lx.static_equilibrium(mech, fourbar.configuration(1, 0.2)), "rcs", bounds=False)
    assert "singular-configuration" in {n.kind for n in lin.notes}
    path = lx.export(lin, tmp_path / f"plant{suffix}")
    assert read_notes(path) == metadata(lin.to_statespace())["notes"]
