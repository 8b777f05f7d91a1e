"""Every gallery model works with its defaults: the three methods, each with error bounds, at the model's own
unit scale (Andrews' squeezer in millimetres), and they agree within the sum of their bounds (issue 22,
item 3: Andrews failed UCS by default, its automatic penalty too soft for its unstable equilibrium)."""

import numpy as np
import pytest

import linexport as lx
from linexport.models import andrews, bricard, cartpole, flexible_pendulum, flyball, fourbar, pendulum, slider_crank, \
    truss_boom, ziegler

MODELS = {
    "fourbar": fourbar.build, "flexible_pendulum": lambda: flexible_pendulum.build(n_p=4), "pendulum": pendulum.build,
    "slider_crank": slider_crank.build, "andrews": andrews.build, "bricard": bricard.build, "ziegler": ziegler.build,
    "cartpole": cartpole.build, "flyball": flyball.build, "truss_boom": lambda: truss_boom.build(2, 1, 1),
}


@pytest.fixture(scope="module")
def references():
    out = {}
    for name, build in MODELS.items():
        mech = build()
        op = lx.static_equilibrium(mech)
        out[name] = (mech, op, lx.linearize(mech, op, "rcs"))
    return out


@pytest.mark.uses_bounds
@pytest.mark.filterwarnings("ignore::linexport.AccuracyWarning")  # the bounds say how many digits
@pytest.mark.filterwarnings("ignore::linexport.FallbackWarning")  # re-selected coordinates, said in notes
@pytest.mark.parametrize("method", ["mcs", "ucs"])
@pytest.mark.parametrize("name", list(MODELS))
def test_every_gallery_model_linearizes_by_default(references, name, method):
    mech, op, ref = references[name]
    lin = lx.linearize(mech, op, method)
    s, r = lin.eigenvalues(), ref.eigenvalues()
    assert s.size == r.size
    for x, bound in zip(s, lin.eigenvalue_bounds):
        j = int(np.argmin(np.abs(r - x)))
        assert abs(r[j] - x) <= bound + ref.eigenvalue_bounds[j], f"{name} {method}: {x} against RCS's {r[j]}"
