"""Bad input gets a clear linexport error naming what was wrong and what was expected."""

import casadi as ca
import pytest

import linexport as lx
from linexport import models
from linexport.models import fourbar


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"N": 0}, "N must be an integer in 1..20000"),
        ({"N": 2.5}, "N must be an integer"),
        ({"mass": -1.0}, r"parameter 'mass': expected a value in \(0.0, inf\]"),
        ({"l": 0.0}, "parameter 'l'"),
        ({"k": float("nan")}, "expected a finite number"),
        ({"c": "abc"}, "expected a real number"),
        ({"spring": 1.0}, "has no parameter 'spring'"),
    ],
)
def test_bad_model_parameters(kwargs, match):
    with pytest.raises(lx.ParameterError, match=match):
        models.build("fourbar", **kwargs)


def test_unknown_model():
    with pytest.raises(lx.ModelError, match="unknown model 'robot'; expected one of fourbar"):
        models.get("robot")


def test_unknown_method_and_option():
    mech = fourbar.build(N=1)
    op = lx.static_equilibrium(mech)
    with pytest.raises(lx.MethodError, match="unknown method 'lqr'"):
        lx.linearize(mech, op, "lqr")
    with pytest.raises(lx.MethodError, match="unknown option"):
        lx.linearize(mech, op, "rcs", alpha=1e6)
    with pytest.raises(lx.MethodError, match=r"alpha: expected a number in \(0"):
        lx.linearize(mech, op, "ucs", alpha=0.0)
    with pytest.raises(lx.MethodError, match="is not a coordinate"):
        lx.linearize(mech, op, "mcs", independent=("theta",))
    with pytest.raises(lx.MethodError, match="expected 1 independent coordinates, received 2"):
        lx.linearize(mech, op, "mcs", independent=("phi", "xB0"))


def test_errors_subclass_builtin_types():
    assert issubclass(lx.ParameterError, ValueError) and issubclass(lx.ConvergenceError, RuntimeError)
    assert issubclass(lx.SingularConfigurationError, lx.LinexportError)


def _syms(n=2):
    return ca.SX.sym("q", n), ca.SX.sym("qd", n)


def test_mechanism_validation():
    q, qd = _syms()
    base = dict(q=q, qd=qd, M=ca.SX.eye(2), f=ca.vertcat(0, -1), phi=q[0] - 1, coordinates=["a", "b"],
                q_guess=[1, 0])
    lx.mechanism("ok", **base)
    with pytest.raises(lx.ModelError, match="M must not depend on qd"):
        lx.mechanism("bad", **{**base, "M": ca.diag(qd)})
    with pytest.raises(lx.ModelError, match=r"M: expected shape \(2, 2\)"):
        lx.mechanism("bad", **{**base, "M": ca.SX.eye(3)})
    with pytest.raises(lx.ModelError, match="expected 2 names"):
        lx.mechanism("bad", **{**base, "coordinates": ["a"]})
    with pytest.raises(lx.ModelError, match="not an identifier"):
        lx.mechanism("bad", **{**base, "coordinates": ["a", "b c"]})
    with pytest.raises(lx.ModelError, match="model name"):
        lx.mechanism("../evil", **base)
    with pytest.raises(lx.ModelError, match="undeclared symbols"):
        lx.mechanism("bad", **{**base, "f": ca.vertcat(ca.SX.sym("z"), 0)})
    with pytest.raises(lx.ModelError, match="q_guess"):
        lx.mechanism("bad", **{**base, "q_guess": [float("nan"), 0]})
