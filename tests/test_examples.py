"""The examples run headless (MPLBACKEND=Agg) and produce their plots."""

import importlib.util
import pathlib

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_stability_fourbar(tmp_path):
    res = load("stability_fourbar").main(["--out", str(tmp_path), "--N", "2"])
    assert (tmp_path / "stability_fourbar.png").stat().st_size > 10_000
    # closed form k_c = g m (3N+1) / (N l), independent of linexport
    assert res["k_critical"] == pytest.approx(9.81 * 7 / 2, rel=1e-7)
    phi0 = np.array([row[1] for row in res["leaning"]])
    s1 = np.array([row[2] for row in res["leaning"]])
    # stiffer: more upright, and slower as the branch approaches the pitchfork at k_c
    assert np.all(np.diff(phi0) < 0) and np.all(np.diff(s1.imag) < 0)
    assert np.all(s1.real < 0)


def test_lqr_fourbar(tmp_path):
    """The upright equilibrium is unstable (closed form s = sqrt((2 g m l - k l^2 / 2) / I) for N = 1, with
    I = m l^2 (2/3 + 1)); open loop the nonlinear linkage falls, with LQR it returns."""
    res = load("lqr_fourbar").main(["--out", str(tmp_path)])
    assert (tmp_path / "lqr_fourbar.png").stat().st_size > 10_000
    s = res["eigenvalues"]
    assert np.max(s.real) == pytest.approx(np.sqrt((9.81 * 2 - 25 / 2) / (5 / 3)), rel=1e-10)
    up = np.pi / 2
    open_phi, closed_phi = res["open"].y[0], res["closed"].y[0]
    assert np.max(np.abs(open_phi - up)) > 0.5  # falls towards the leaning equilibrium
    assert abs(closed_phi[-1] - up) < 1e-3 and np.max(np.abs(closed_phi - up)) <= 0.1 + 1e-9


def test_kalman_flexible_pendulum(tmp_path):
    """The estimation error of the tip deflection shrinks to near the filter's steady-state prediction."""
    res = load("kalman_flexible_pendulum").main(["--out", str(tmp_path)])
    assert (tmp_path / "kalman_flexible_pendulum.png").stat().st_size > 10_000
    assert res["rom_states"] < res["full_states"] / 4
    assert res["late"] < 0.1 * res["early"]  # shrinks
    assert res["late"] < 0.15 * res["rms"]  # small against the deflection itself
    assert res["late"] < 2.0 * res["predicted"]  # near what the Riccati solution predicts


def test_fmu_importers(tmp_path):
    """The README's importer table: every FMPy way of running every FMU, within 1e-8 of python-control (the
    co-simulation of a linear plant, which steps exactly, within 1e-12)."""
    rows = load("fmu_importers").main(["--out", str(tmp_path)])
    assert len(rows) == 6
    for (label, version), errors in rows.items():
        assert max(errors.values()) < 1e-8, (label, version, errors)
        if "linear" in label and "nonlinear" not in label or "cart-pole" in label:
            assert errors["zoh"] < 1e-12
