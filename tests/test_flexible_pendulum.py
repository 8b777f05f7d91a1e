"""The flexible double pendulum against the paper (Gonzalez et al. 2017, Section 5.2, Tables 3 and 5)
and against closed forms of the floating-frame model."""

import math

import numpy as np
import pytest

import linexport as lx
from linexport.models import flexible_pendulum

TABLE3 = (1.3357, 3.5244, 9.4175, 22.4054)  # Table 3: first four eigenvalues, n_p = 50 (imaginary parts)
TABLE5_UCS = (1.4e-4, 3.6e-5)  # Table 5, n_p = 50, UCS with alpha = 1e7, xi = 1, omega = 10: max |dRe|, max |dIm|
RHO, E, R, L, G = 1500.0, 1e8, 0.15, 4.0, 9.81


def rounds_to(value, printed, decimals=4):
    return abs(round(value, decimals) - printed) <= 0.5 * 10**-decimals + 1e-12


@pytest.fixture(scope="module")
def p50():
    mech = flexible_pendulum.build(n_p=50)
    return mech, lx.static_equilibrium(mech)


def upper(s):
    s = s[s.imag > 0]
    return s[np.argsort(s.imag)]


def test_sizes_and_mass():
    for n_p in (1, 7, 50):
        mech = flexible_pendulum.build(n_p=n_p)
        assert (mech.n, mech.m) == (6 * n_p + 12, 10)
    mech = flexible_pendulum.build(n_p=7)
    T = lx.terms.first_order_terms(mech, mech.q_guess, np.zeros(mech.n), np.zeros(1), 0.0, np.zeros(10))
    M = lx.matrices.to_dense(T.M)
    m = RHO * math.pi * R**2 * L  # 424.1 kg: the paper does not give it
    assert M[0, 0] == pytest.approx(m) and M[1, 1] == pytest.approx(m)
    assert M[2, 2] == pytest.approx(m * L**2 / 3)  # rod about its end, undeformed
    np.testing.assert_allclose(M, M.T, atol=1e-9 * np.abs(M).max())
    # positive semi-definite: the rigid motions of each frame and of its elastic coordinates coincide
    # until the reference conditions (q_f = 0 at the first node) are imposed
    assert np.all(np.linalg.eigvalsh(M) > -1e-12 * np.abs(M).max())


def test_equilibrium_axial_stretch(p50):
    """Both rods along -y; the tips stretch by the closed form of a hanging bar with a load:
    link 1 carries its own weight and link 2's, delta1 = 1.5 m g L / EA; link 2: delta2 = 0.5 m g L / EA."""
    mech, op = p50
    m, EA = RHO * math.pi * R**2 * L, E * math.pi * R**2
    assert op.q[mech.index("th1")] == pytest.approx(-math.pi / 2, abs=1e-12)
    assert op.q[mech.index("th2")] == pytest.approx(-math.pi / 2, abs=1e-12)
    assert op.q[mech.index("qfx1_50")] == pytest.approx(1.5 * m * G * L / EA, rel=1e-10)
    assert op.q[mech.index("qfx2_50")] == pytest.approx(0.5 * m * G * L / EA, rel=1e-10)
    assert op.q[mech.index("y2")] == pytest.approx(-(L + 1.5 * m * G * L / EA), rel=1e-12)
    assert abs(op.q[mech.index("qfy1_25")]) < 1e-12  # no transverse load


def test_quadratic_velocity_forces():
    """A rigid, undeformed link spinning about O: the centrifugal force on the frame is m theta'^2 L/2 outwards."""
    mech = flexible_pendulum.build(n_p=4)
    q = np.array(mech.q_guess)
    th, w = -1.0, 1.7
    q[2] = th
    qd = np.zeros(mech.n)
    qd[2] = w
    f0 = lx.terms.first_order_terms(mech, q, np.zeros(mech.n), np.zeros(1), 0.0, np.zeros(10)).f
    f1 = lx.terms.first_order_terms(mech, q, qd, np.zeros(1), 0.0, np.zeros(10)).f
    m = RHO * math.pi * R**2 * L
    np.testing.assert_allclose((f1 - f0)[:2], m * w**2 * L / 2 * np.array([math.cos(th), math.sin(th)]), rtol=1e-10)
    assert (f1 - f0)[2] == pytest.approx(0.0, abs=1e-6)  # no torque from a steady spin


@pytest.mark.parametrize("eigs", ["all", 4])
def test_table3_mcs(p50, eigs):
    """Table 3: the first four eigenvalues with MCS, to the printed decimals (dense and sparse paths)."""
    mech, op = p50
    s = upper(lx.linearize(mech, op, "mcs", eigs=eigs).eigenvalues())[:4]
    assert all(rounds_to(v.imag, ref) for v, ref in zip(s, TABLE3))
    assert np.all(np.abs(s.real) < 1e-9)


def test_table5_pattern(p50):
    """Table 5, n_p = 50: RCS equals MCS (the paper: 5.6e-8 real / 8.2e-9 imaginary), UCS (alpha = 1e7)
    is off by about 1.4e-4 (real) and 3.6e-5 (imaginary).

    The imaginary bound 2e-8 is the conditioning floor of the problem, not of the solver: perturbing the
    entries of K_r and M_r by one rounding error (relative 2.2e-16) moves s3 by up to 1.5e-8 (README)."""
    mech, op = p50
    ref = upper(lx.linearize(mech, op, "mcs", eigs=4).eigenvalues())
    rcs = upper(lx.linearize(mech, op, "rcs", eigs=4).eigenvalues())
    ucs = upper(lx.linearize(mech, op, "ucs", eigs=4, alpha=1e7, xi=1.0, omega=10.0).eigenvalues())
    assert np.max(np.abs(rcs.real - ref.real)) < 1e-9 and np.max(np.abs(rcs.imag - ref.imag)) < 2e-8
    d_re, d_im = np.max(np.abs(ucs.real - ref.real)), np.max(np.abs(ucs.imag - ref.imag))
    assert d_re == pytest.approx(TABLE5_UCS[0], rel=0.1) and d_im == pytest.approx(TABLE5_UCS[1], rel=0.1)


@pytest.mark.uses_bounds
def test_partial_equals_full_spectrum(p50):
    """eigs=k (sparse shift-invert) gives the k lowest modes of the full QZ spectrum within their error bounds;
    spurious ones excluded."""
    mech, op = p50
    for method in ("mcs", "rcs", "ucs"):
        full = lx.linearize(mech, op, method)
        part = lx.linearize(mech, op, method, eigs=3)
        assert part.spectrum.physical.size == 6
        # MCS's pencil is undamped and symmetric: Lanczos on K x = mu M x, the others shift-invert Arnoldi
        assert part.spectrum.solver == ("eigsh" if method == "mcs" else "shift-invert")
        assert full.spectrum.solver == "qz"  # MCS: eigh's spread of 1e14 would cost the low modes digits
        gap = np.abs(part.eigenvalues() - full.eigenvalues()[:6])
        assert np.all(gap <= part.eigenvalue_bounds + full.eigenvalue_bounds[:6])
        if method != "ucs":  # the exact methods also agree to 1e-8 (UCS at alpha="auto" has rounding ~1e-7)
            np.testing.assert_allclose(part.eigenvalues(), full.eigenvalues()[:6], rtol=1e-8)
    rcs = lx.linearize(mech, op, "rcs", eigs=3).spectrum
    assert rcs.infinite == 30 and rcs.spurious.size == 0


def test_shift_selects_modes_near_sigma(p50):
    mech, op = p50
    s = lx.linearize(mech, op, "mcs", eigs=1, sigma=22j).eigenvalues()
    assert s.size == 2 and np.all(np.array([rounds_to(abs(v.imag), TABLE3[3]) for v in s]))


def test_sparse_path_agrees():
    """Above DENSE_MAX rows the Newton systems are solved by SuperLU; n_p = 140 converges to Table 3 as well."""
    mech = flexible_pendulum.build(n_p=140)
    assert not lx.matrices.use_dense(mech.n + mech.m)
    op = lx.static_equilibrium(mech)
    for method in ("mcs", "rcs"):
        lin = lx.linearize(mech, op, method, eigs=4)
        assert lin.K.format == "csc"
        s = upper(lin.eigenvalues())
        assert all(rounds_to(v.imag, ref) for v, ref in zip(s, TABLE3))


def test_bad_eigs(p50):
    mech, op = p50
    with pytest.raises(lx.MethodError, match="positive number of modes"):
        lx.linearize(mech, op, "mcs", eigs=0)
    # n_p = 1: n - m = 18 - 10 = 8 degrees of freedom, each an oscillating mode
    with pytest.raises(lx.MethodError, match="50 modes requested, the model has 8 "):
        lx.linearize(flexible_pendulum.build(n_p=1), None, "mcs", eigs=50)


@pytest.mark.slow
def test_two_thousand_elements():
    """n_p = 2000 (n = 12,012): built, solved and linearized with the three methods, 8 modes each."""
    mech = flexible_pendulum.build(n_p=2000)
    op = lx.static_equilibrium(mech)
    for method in ("mcs", "rcs", "ucs"):
        s = upper(lx.linearize(mech, op, method, eigs=8, **({"alpha": 1e7} if method == "ucs" else {})).eigenvalues())
        assert s.size == 8
        # double precision limits the finest mesh (README): s1 and s2 still round to Table 3
        assert rounds_to(s[0].imag, TABLE3[0]) and rounds_to(s[1].imag, TABLE3[1])


@pytest.mark.slow
def test_ill_conditioned_equilibrium_says_so():
    """At n_p = 5000 the Newton matrix's condition estimate is beyond 1/eps (6e15): the equilibrium carries
    an 'ill-conditioned' note and an AccuracyWarning, and the linearizations about it carry the note."""
    mech = flexible_pendulum.build(n_p=5000)
    with pytest.warns(lx.AccuracyWarning, match="condition estimate exceeds 1/eps"):
        op = lx.static_equilibrium(mech)
    assert [n.kind for n in op.notes] == ["ill-conditioned"]
    lin = lx.linearize(mech, op, "mcs", eigs=2, bounds=False)
    assert "ill-conditioned" in {n.kind for n in lin.notes}
