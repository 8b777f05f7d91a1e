"""The N-loop four-bar against the paper (Gonzalez et al. 2017, Tables 1-2, Section 5.1).

Reference values are transcribed from the paper; each test cites its table.
An independent closed form (energy of the parallelogram linkage, derived in
``tests/closed_forms.py``, not from linexport) confirms the geometry and shows
that Table 1's phi0 at N = 15 is a misprint.
"""

import numpy as np
import pytest

import linexport as lx
from closed_forms import fourbar as closed_form
from linexport.models import fourbar

METHODS = ("mcs", "rcs", "ucs")
MCS_PHI = {"independent": ("phi",)}  # the paper's independent coordinate

# Table 1: N -> (n, phi0, Im s1)
TABLE1 = {1: (5, 2.2343, 2.1477), 5: (13, 1.8922, 1.5455), 10: (23, 1.8454, 1.4352),
          15: (33, 1.8230, 1.3955), 20: (43, 1.8217, 1.3750)}
# Table 2 (c = 1 N s/m): N -> s1
TABLE2 = {1: -0.2424 + 2.1340j, 5: -0.2350 + 1.5276j, 10: -0.2325 + 1.4162j,
          15: -0.2316 + 1.3761j, 20: -0.2312 + 1.3554j}
# Section 5.1: the two double eigenvalues of the singular configuration
SINGULAR = (3.4310, 4.4294)
UCS_ERROR = 3e-6  # Section 5.1: "the error ... introduced by the penalty formulation remained below 3e-6 rad/s"


def rounds_to(value, printed, decimals=4):
    return abs(round(value, decimals) - printed) <= 0.5 * 10**-decimals + 1e-12


def upper(lin):
    s = lin.eigenvalues()
    return s[np.argmax(s.imag)]


@pytest.fixture(scope="module", params=sorted(TABLE1))
def case(request):
    N = request.param
    mech = fourbar.build(N=N)
    return N, mech, lx.static_equilibrium(mech)


def test_closed_form_confirms_geometry():
    """The inferred geometry reproduces Table 1 in closed form (except the N = 15 phi0 misprint)."""
    for N, (_, phi0, s1) in TABLE1.items():
        ours_phi, roots = closed_form(N)
        assert rounds_to(max(roots.imag), s1)
        assert rounds_to(ours_phi, phi0) == (N != 15)


@pytest.mark.parametrize("method", METHODS)
def test_table1(case, method):
    """Table 1: n, phi0 and s1 to the printed 4 decimals (UCS: within 3e-6 of the exact s1)."""
    N, mech, op = case
    n, phi0, s1 = TABLE1[N]
    assert mech.n == n and mech.m == 2 * N + 2
    phi = op.q[mech.index("phi")]
    assert abs(phi - closed_form(N)[0]) < 1e-10
    assert rounds_to(phi, phi0) == (N != 15)  # N = 15: the misprint (closed form and linexport: 1.8296)
    lin = lx.linearize(mech, op, method, **(MCS_PHI if method == "mcs" else {}))
    assert lin.dof == 1 and lin.eigenvalues().size == 2
    s = upper(lin)
    exact = max(closed_form(N)[1].imag)
    if method == "ucs":
        assert abs(s - 1j * exact) < UCS_ERROR
    else:
        assert rounds_to(s.imag, s1) and abs(s.real) < 1e-9


def test_table1_n15_phi0_is_inconsistent():
    """At the printed phi0 = 1.8230 (N = 15) the linkage is not at rest: it accelerates."""
    mech = fourbar.build(N=15)
    at_print = lx.operating_point(mech, fourbar.configuration(15, 1.8230))
    op = lx.static_equilibrium(mech)
    at_ours = lx.operating_point(mech, op.q)
    i = mech.index("phi")
    assert abs(at_print.qdd[i]) > 1e-2
    assert abs(at_ours.qdd[i]) < 1e-9


@pytest.mark.parametrize("N", sorted(TABLE2))
@pytest.mark.parametrize("method", METHODS)
def test_table2_damped(N, method):
    """Table 2 (c = 1 N s/m): s1 to the printed decimals for every method."""
    mech = fourbar.build(N=N, c=1.0)
    op = lx.static_equilibrium(mech)
    s = upper(lx.linearize(mech, op, method, **(MCS_PHI if method == "mcs" else {})))
    assert rounds_to(s.real, TABLE2[N].real) and rounds_to(s.imag, TABLE2[N].imag)
    exact = closed_form(N, c=1.0)[1]
    assert abs(s - exact[np.argmax(exact.imag)]) < (UCS_ERROR if method == "ucs" else 1e-8)


@pytest.mark.parametrize("c", [0.0, 1.0])
def test_mcs_rcs_agree(case, c):
    """MCS and RCS agree to 1e-10 relative on every case of Tables 1 and 2."""
    N, _, _ = case
    mech = fourbar.build(N=N, c=c)
    op = lx.static_equilibrium(mech)
    a = lx.linearize(mech, op, "mcs", **MCS_PHI).eigenvalues()
    b = lx.linearize(mech, op, "rcs").eigenvalues()
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(a))


@pytest.fixture(scope="module")
def singular():
    mech = fourbar.build(N=1, k=0.0, gx=9.81, gy=0.0, phi_guess=0.2)
    return mech, lx.static_equilibrium(mech)


def test_singular_equilibrium(singular):
    """Section 5.1: the equilibrium is phi = 0, where Phi_q loses rank; lambda is the minimum-norm one."""
    mech, op = singular
    assert abs(op.q[mech.index("phi")]) < 1e-9
    assert op.constraint_rank == mech.m - 1
    # by hand: B0 and B1 carry m g = 9.81 along x; 2 l1 - 2 l3 = 9.81, 2 l2 + 2 l3 = 9.81,
    # a one-parameter family whose minimum-norm member is l = (g/2, g/2, 0); the angle equation carries none
    assert np.allclose(op.lam, [9.81 / 2, 9.81 / 2, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("method", ["rcs", "ucs"])
def test_singular_rcs_ucs(singular, method):
    """Section 5.1: RCS and UCS give the double eigenvalues +-3.4310i and +-4.4294i."""
    mech, op = singular
    lin = lx.linearize(mech, op, method)
    s = lin.eigenvalues()
    assert s.size == 4 and lin.dof == 2
    assert np.all(np.abs(s.real) < 1e-6)  # undamped: purely imaginary
    pos = sorted(s.imag[s.imag > 0])
    assert len(pos) == 2 and all(rounds_to(a, b) for a, b in zip(pos, SINGULAR))


def test_singular_mcs_reselects(singular):
    """Section 5.1: MCS with phi alone fails at phi = 0; linexport re-selects two independent velocities."""
    mech, op = singular
    with pytest.warns(lx.FallbackWarning, match="re-selected"):
        lin = lx.linearize(mech, op, "mcs", **MCS_PHI)
    assert lin.dof == 2 and len(lin.states) == 2 and "phi" in lin.states
    assert [n.kind for n in lin.notes] == ["reselected-coordinates", "singular-configuration"]
    s = lin.eigenvalues()
    assert np.all(np.abs(s.real) < 1e-9)
    pos = sorted(s.imag[s.imag > 0])
    assert len(pos) == 2 and all(rounds_to(a, b) for a, b in zip(pos, SINGULAR))


def test_singular_mcs_can_raise(singular):
    mech, op = singular
    with pytest.raises(lx.SingularConfigurationError, match="rank 3 < 4"):
        lx.linearize(mech, op, "mcs", independent=("phi",), on_singular="raise")


def test_singular_spectrum_depends_on_multipliers(singular):
    """Non-minimum-norm multipliers give another spectrum: the choice matters and is the paper's."""
    import dataclasses

    mech, op = singular
    other = dataclasses.replace(op, lam=np.array(op.lam) + 2.0 * np.array([1.0, -1.0, 1.0, 0.0]))
    s = lx.linearize(mech, other, "rcs").eigenvalues()
    pos = sorted(s.imag[s.imag > 0])
    assert len(pos) == 2 and not all(rounds_to(a, b) for a, b in zip(pos, SINGULAR))
