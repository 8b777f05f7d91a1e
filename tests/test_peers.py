"""The benchmark's peers are run right, so that the comparison is fair: SymPy's symbolic linearization of
the four-bar matches the closed form to rounding; python-control's finite differences of the penalty ODE
are accurate only to their step (issue 11: 5e-6 at best)."""

import numpy as np
import pytest

from linexport.models import fourbar
from linexport.models.fourbar_closed_form import fourbar as closed_form
from linexport.peers import available_peers, control_fd


def error(s, exact):
    return max(np.min(np.abs(np.asarray(s) - e)) / abs(e) for e in exact)


def test_control_fd_is_limited_by_its_step():
    mech = fourbar.build(N=1)
    exact = closed_form(1)[1]
    errs = {eps: error(control_fd(mech, eps, repeats=1, alpha=1e4).eigenvalues, exact) for eps in (1e-4, 1e-8)}
    assert 1e-7 < errs[1e-8] < errs[1e-4] < 1e-2  # never near double precision


@pytest.mark.skipif("sympy" not in available_peers(), reason="SymPy not installed")
def test_sympy_peer_matches_the_closed_form():
    from linexport.peers import sympy_fourbar

    r = sympy_fourbar(1)
    assert r.eigenvalues.size == 2 and error(r.eigenvalues, closed_form(1)[1]) < 1e-12
