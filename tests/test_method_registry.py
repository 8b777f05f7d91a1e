"""A fourth method, written in this one file and registered: linearize, the results, the systems and the CLI
use it with no other change.

``NullProjection`` projects the RCS terms on an orthonormal basis N of null(Phi_q) (a quasi-velocity
method, Section 3.1 with R = N): N^T M N x'' + N^T C N x' + N^T K_q N x = N^T f_u u.  Its eigenvalues must be
those of MCS, which computes R by coordinate partitioning instead.
"""

import json

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

import linexport as lx
from linexport.matrices import to_dense
from linexport.cli import main
from linexport.models import fourbar


class NullProjection(lx.Method):
    name = "nullproj"
    title = "RCS terms on an orthonormal null-space basis (test method)"
    Options = lx.MethodOptions

    def terms(self, mech, op, opts, general):
        if general:
            raise lx.MethodError("nullproj: static operating points only")
        T = lx.terms.first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam)
        N = sla.null_space(to_dense(T.phi_q), rcond=opts.rank_tol)
        K = N.T @ to_dense((T.H - T.f_q)) @ N
        C = -N.T @ to_dense(T.f_qd) @ N
        M = N.T @ to_dense(T.M) @ N
        F = N.T @ to_dense(T.f_u)
        r = mech.n - N.shape[1]
        return lx.MethodTerms(M=sp.csc_array(M), C=sp.csc_array(C), K=sp.csc_array(K), F=sp.csc_array(F),
                              R=sp.csc_array(N), Phi_q=T.phi_q, constraint_rows=tuple(range(mech.m)),
                              constraint_rank=r, states=tuple(f"eta{i}" for i in range(N.shape[1])),
                              operating_point=op)


@pytest.fixture
def registered():
    method = lx.register_method(NullProjection())
    yield method
    lx.unregister_method("nullproj")


def test_registered_method_runs_the_whole_pipeline(registered):
    mech = fourbar.build(N=3, c=0.5)
    op = lx.static_equilibrium(mech)
    assert "nullproj" in lx.methods()
    lin = lx.linearize(mech, op, "nullproj")
    ref = lx.linearize(mech, op, "mcs")
    assert lin.method == "nullproj" and lin.dof == 1 and lin.states == ("eta0",)
    np.testing.assert_allclose(lin.eigenvalues(), ref.eigenvalues(), rtol=1e-10)
    sys, sys_ref = lin.to_statespace(["yBN"]), ref.to_statespace(["yBN"])
    assert sys.linexport_metadata["reduction"] == "direct" and sys.state_labels == ["eta0", "eta0_dot"]
    for w in (0.1, 1.0, 10.0):
        g, g_ref = complex(sys(1j * w)), complex(sys_ref(1j * w))
        assert abs(g - g_ref) <= 1e-10 * abs(g_ref)
    rom = lin.to_statespace(["yBN"], modes=1)
    assert abs(float(rom.dcgain()) - float(sys_ref.dcgain())) <= 1e-10 * abs(float(sys_ref.dcgain()))


def test_registered_method_on_the_command_line(registered, capsys):
    assert main(["linearize", "fourbar", "-p", "N=2", "--method", "nullproj", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (res,) = doc["results"]
    assert res["method"] == "nullproj" and res["dof"] == 1


def test_registry_rejects_bad_methods():
    with pytest.raises(lx.MethodError, match="registered already"):
        lx.register_method(lx.get_method("mcs"))
    with pytest.raises(lx.MethodError, match="Method instance"):
        lx.register_method(NullProjection)
    bad = NullProjection()
    bad.name = "Bad Name"
    with pytest.raises(lx.MethodError, match="lower-case identifier"):
        lx.register_method(bad)
    with pytest.raises(lx.MethodError, match="stays registered"):
        lx.unregister_method("mcs")
    with pytest.raises(lx.MethodError, match="no method 'nullproj'"):
        lx.unregister_method("nullproj")
    with pytest.raises(lx.MethodError, match="unknown method 'nullproj'; expected one of mcs, rcs, ucs"):
        lx.get_method("nullproj")
