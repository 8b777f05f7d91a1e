"""The automatic eigen-path choice (issue 11): which solver runs for which case, and that every path gives
the same eigenvalues within their error bounds.  The choice is reported in ``lin.spectrum.solver``."""

import numpy as np
import pytest

import linexport as lx
from closed_forms import fourbar as closed_form
from linexport.models import flexible_pendulum, fourbar

pytestmark = pytest.mark.uses_bounds  # reads the error bounds (tests/conftest.py)

CASES = {
    # (model, eigs): {method: the automatic choice}
    ("fourbar5", "all"): {"mcs": "eigh", "rcs": "qz", "ucs": "qz"},
    ("fourbar5-damped", "all"): {"mcs": "qz", "rcs": "qz", "ucs": "qz"},
    ("fourbar60", "all"): {"mcs": "eigh", "rcs": "shift-invert", "ucs": "qz"},
    ("pendulum10", 3): {"mcs": "eigsh", "rcs": "shift-invert", "ucs": "shift-invert"},
    ("pendulum10", "all"): {"mcs": "qz", "rcs": "qz", "ucs": "qz"},  # MCS: eigh's spread too wide
}


def build(name):
    return {"fourbar5": lambda: fourbar.build(N=5), "fourbar5-damped": lambda: fourbar.build(N=5, c=1.0),
            "fourbar60": lambda: fourbar.build(N=60), "pendulum10": lambda: flexible_pendulum.build(n_p=10)}[name]()


@pytest.fixture(scope="module")
def models():
    out = {}
    for name in {c[0] for c in CASES}:
        mech = build(name)
        out[name] = (mech, lx.static_equilibrium(mech))
    return out


@pytest.mark.parametrize("case", list(CASES), ids=[f"{c[0]}-{c[1]}" for c in CASES])
@pytest.mark.parametrize("method", ["mcs", "rcs", "ucs"])
def test_automatic_choice_and_agreement_across_paths(models, case, method):
    name, eigs = case
    mech, op = models[name]
    auto = lx.linearize(mech, op, method, eigs=eigs)
    assert auto.spectrum.solver == CASES[case][method]
    forced = ["qz", "shift-invert"] + (["eigh"] if method == "mcs" and "damped" not in name else [])
    for solver in forced:
        if solver == "shift-invert" and eigs == "all" and method == "mcs":
            continue  # MCS's whole spectrum has no known small size: shift-invert computes k modes
        other = lx.linearize(mech, op, method, eigs=eigs, solver=solver)
        s, t = auto.eigenvalues(), other.eigenvalues()
        assert s.size == t.size
        near = np.argmin(np.abs(s[:, None] - t[None, :]), axis=1)  # order may differ between near-equal moduli
        gap = np.abs(s - t[near])
        assert np.all(gap <= auto.eigenvalue_bounds + other.eigenvalue_bounds[near]), (solver, gap)


@pytest.mark.parametrize("N", [1, 5, 60])
def test_symmetric_path_matches_the_closed_form(N):
    mech = fourbar.build(N=N)
    lin = lx.linearize(mech, lx.static_equilibrium(mech), "mcs")
    assert lin.spectrum.solver == "eigh"
    err = np.array([np.min(np.abs(closed_form(N)[1] - s)) for s in lin.eigenvalues()])
    assert np.all(err <= lin.eigenvalue_bounds) and np.all(lin.eigenvalue_bounds < 1e-11)


def test_eigh_refused_where_it_does_not_apply():
    mech = fourbar.build(N=2, c=1.0)  # damped: C != 0
    with pytest.raises(lx.MethodError, match="undamped second-order pencil"):
        lx.linearize(mech, None, "mcs", solver="eigh")
    with pytest.raises(lx.MethodError, match="solver: expected one of"):
        lx.linearize(mech, None, "mcs", solver="lapack")


def test_shift_invert_for_the_whole_physical_spectrum_of_a_large_descriptor():
    """The four-bar's RCS pencil at N = 200 has 1208 rows and 2 finite eigenvalues: found by shift-invert
    (dense QZ took 4.3 s), equal to the closed form within the bound."""
    mech = fourbar.build(N=200)
    lin = lx.linearize(mech, lx.static_equilibrium(mech), "rcs")
    assert lin.spectrum.solver == "shift-invert" and lin.spectrum.k is None
    err = np.array([np.min(np.abs(closed_form(200)[1] - s)) for s in lin.eigenvalues()])
    assert lin.eigenvalues().size == 2 and np.all(err <= lin.eigenvalue_bounds)
