"""The stress suite: every case agrees within its bounds on the gallery (a fast subset in CI)."""

import json

import pytest

from linexport.cli import main
from linexport.models import flexible_pendulum, fourbar
from linexport.stress import format_stress, stress


@pytest.mark.parametrize("mech", [fourbar.build(N=1), flexible_pendulum.build(n_p=4)], ids=["fourbar", "pendulum"])
def test_gallery_passes_its_stress_suite(mech):
    res = stress(mech, samples=2, seed=1)
    cases = {r["case"] for r in res["rows"]}
    assert {"methods", "alpha", "redundant", "perturbed", "fuzz"} <= cases
    if mech.name == "fourbar":
        assert {"singular", "units", "bar"} <= cases
    assert res["failures"] == 0
    # the cases that ran are not vacuous: a difference and a finite bound each
    ran = [r for r in res["rows"] if r["verdict"] == "ok"]
    assert len(ran) >= 10 and all(r["bound"] < 1 for r in ran if r["case"] in ("methods", "redundant"))
    assert "beyond their bounds" in format_stress(res)


def test_singular_approach_is_covered_by_the_bounds():
    res = stress(fourbar.build(N=1), samples=0)
    rows = [r for r in res["rows"] if r["case"] == "singular"]
    assert len(rows) == 4 and all(r["verdict"] == "ok" for r in rows[:3])
    # at a tilt of 1e-8 the truth is far off, and the bound says so: it covers it, or (on kernels where the
    # rank of Phi_q is within the equilibrium's own error) it is infinite, and the row says 'unbounded'
    last = rows[-1]
    assert last["difference"] > 0.1 and (last["verdict"] == "ok" or (last["verdict"] == "unbounded"
                                                                      and last["bound"] == float("inf")))


def test_an_infinite_bound_is_unbounded_not_ok():
    from linexport.stress import _row

    assert _row("c", "d", 0.2, float("inf"), True, 0.0)["verdict"] == "unbounded"
    assert _row("c", "d", 0.2, 0.3, True, 0.0)["verdict"] == "ok"
    assert _row("c", "d", 0.4, 0.3, False, 0.0)["verdict"] == "FAIL"


def test_cli_stress_json(capsys):
    assert main(["stress", "fourbar", "--samples", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["failures"] == 0 and doc["model"] == "fourbar"


def test_gallery_guess_follows_the_rod_length():
    """with_parameters(l=...) keeps the graph and its build-time guess; the gallery's guess places the linkage
    at the current length, so an equilibrium at l = 0.4 m is found from it (from the stale guess it was not)."""
    from linexport import models
    import linexport as lx

    mech = fourbar.build(N=1).with_parameters(l=0.4, l0=0.4 * 2**0.5)
    q = models.guess("fourbar", mech, {})
    assert abs((q[0] - 0.0) ** 2 + q[1] ** 2 - 0.4**2) < 1e-15  # B0 on the circle of radius l about A0
    op = lx.static_equilibrium(mech, q)
    assert op.residual < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("mech", [fourbar.build(N=1), flexible_pendulum.build(n_p=4)], ids=["fourbar", "pendulum"])
def test_largest_sizes(mech):
    """The four-bar at N = 1000 (n = 2003) and the pendulum at n_p = 2000 (n = 12,012): MCS and RCS agree within
    their bounds (16 s and 5 s on this machine)."""
    res = stress(mech, samples=0, large=True)
    (row,) = [r for r in res["rows"] if r["case"] == "large"]
    assert row["verdict"] == "ok" and res["failures"] == 0
