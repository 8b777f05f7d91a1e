"""FMI 3.0 FMUs of linear plants: built by CasADi, validated and simulated by FMPy."""

import os
import tempfile

import control as ct
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

import linexport as lx
from linexport.cli import main
from linexport.export import export_fmu
from linexport.export.fmu import sanitize_identifier
from models import fourbar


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
