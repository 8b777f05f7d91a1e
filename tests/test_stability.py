"""One stability verdict (linexport.stability_verdict) and one wording: the CLI, the sweep and critical."""

import json
import math

import numpy as np
import pytest

import linexport as lx
from linexport.cli import main
from linexport.models import fourbar, ziegler
from linexport.stability import KINDS, UNSTABLE_TOL


@pytest.mark.parametrize("eigenvalues, bounds, kind, text", [
    ([-1 + 2j, -1 - 2j], None, "stable", "stable (every eigenvalue in the left half-plane)"),
    ([1j, -1j, -1.0], None, "marginally stable",
     "marginally stable (eigenvalues on the imaginary axis, within their error bounds: undamped)"),
    ([0.5, -0.5], None, "unstable", "unstable (eigenvalue +0.5+0i has a positive real part)"),
    ([1e-3 + 1j, 1e-3 - 1j], [1e-2, 1e-2], "marginally stable", None),  # within its bound
    ([1e-3 + 1j, 1e-3 - 1j], [1e-4, 1e-4], "unstable", None),  # beyond it
    ([0.5 * UNSTABLE_TOL + 1j], [np.nan], "marginally stable", None),  # no bound: rounding alone
    ([2 * UNSTABLE_TOL + 1j], [0.0], "unstable", None),
])
def test_verdicts(eigenvalues, bounds, kind, text):
    verdict = lx.stability_verdict(eigenvalues, bounds)
    assert verdict.kind == kind and verdict.kind in KINDS and verdict.text.startswith(kind + " (")
    if text is not None:
        assert verdict.text == text


def test_each_eigenvalue_has_its_kind_and_the_worst_decides():
    verdict = lx.stability_verdict([-1.0, 1j, -1j, 0.25, -2 + 1j])
    assert verdict.kinds == ("stable", "marginally stable", "marginally stable", "unstable", "stable")
    assert verdict.kind == "unstable" and verdict.eigenvalue == 0.25
    verdict = lx.stability_verdict([1e-3 + 1j], [math.inf])
    assert verdict.kind == "marginally stable" and "infinite error bound" in verdict.text


@pytest.mark.parametrize("eigenvalues, bounds, match", [([], None, "at least one eigenvalue"),
                                                        ([1j, -1j], [0.0], "one bound per eigenvalue")])
def test_bad_input(eigenvalues, bounds, match):
    with pytest.raises(lx.MethodError, match=match):
        lx.stability_verdict(eigenvalues, bounds)


@pytest.mark.parametrize("params, kind", [({"N": 2, "c": 1.0}, "stable"), ({"N": 2}, "marginally stable"),
                                          ({"N": 1, "k": 0.0, "gx": 9.81, "gy": 0.0}, "unstable")])
@pytest.mark.uses_bounds
def test_the_command_line_says_what_the_library_says(capsys, params, kind):
    mech = fourbar.build(**params)
    lin = lx.linearize(mech, lx.static_equilibrium(mech), "mcs")
    verdict = lx.stability_verdict(lin.eigenvalues(), lin.eigenvalue_bounds)
    argv = [x for k, v in params.items() for x in ("-p", f"{k}={v}")]
    assert main(["linearize", "fourbar", *argv, "--method", "mcs", "--json"]) == 0
    (res,) = json.loads(capsys.readouterr().out)["results"]
    assert verdict.kind == kind and res["stability"] == kind and res["stability_text"] == verdict.text
    assert main(["linearize", "fourbar", *argv, "--method", "mcs"]) == 0
    assert f"; {verdict.text}\n" in capsys.readouterr().out


def test_sweep_and_critical_use_the_same_words():
    res = lx.sweep(ziegler.build(), lx.grid(P=[0.5, 3.0]), "mcs")
    by_point = res.table.groupby("point")["stability"].agg(lambda k: max(k, key=KINDS.index))
    assert list(by_point) == ["stable", "unstable"]
    cp = lx.critical(ziegler.build(), "P", (0.5, 3.0))
    assert (cp.below, cp.above) == ("stable", "unstable")
    cp = lx.critical(ziegler.build(), "P", (3.0, 0.5))  # the bracket's ends in either order
    assert (cp.below, cp.above) == ("stable", "unstable")
