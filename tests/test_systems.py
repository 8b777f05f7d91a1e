"""StateSpace and descriptor systems from every method; cross-method frequency responses."""

import control as ct
import numpy as np
import pytest

import linexport as lx
from linexport.matrices import to_dense
from linexport.models import flexible_pendulum, fourbar


def freq(sys, w):
    return np.array([sys(1j * x) for x in w])


@pytest.fixture(scope="module")
def fb():
    mech = fourbar.build(N=5, c=1.0)
    op = lx.static_equilibrium(mech)
    return mech, op, {m: lx.linearize(mech, op, m, **({"independent": ("phi",)} if m == "mcs" else {}))
                      for m in lx.METHODS}


def test_named_statespace(fb):
    mech, op, lins = fb
    sys = lins["mcs"].to_statespace()
    assert isinstance(sys, ct.StateSpace) and sys.nstates == 2
    assert sys.state_labels == ["phi", "phi_dot"] and sys.input_labels == ["tau"]
    assert sys.output_labels == ["phi", "xBN", "yBN"]
    assert lins["ucs"].to_statespace().nstates == 2 * mech.n
    assert lins["rcs"].to_statespace().nstates == 2 * (mech.n - mech.m)
    s = np.linalg.eigvals(sys.A)
    np.testing.assert_allclose(s[np.argsort(s.imag)], lins["mcs"].eigenvalues()[np.argsort(lins["mcs"].eigenvalues().imag)],
                               rtol=1e-12)


def test_frequency_responses_agree(fb):
    """MCS, the RCS descriptor and its QZ reduction agree to 1e-8 relative; UCS within its penalty error."""
    _, _, lins = fb
    w = np.logspace(-1, 2, 40)  # spans the mode at 1.53 rad/s
    outs = ["phi", "xBN", "yBN"]
    ref = freq(lins["mcs"].to_statespace(outs), w)
    d = lins["rcs"].to_descriptor(outs)
    for other in (d.frequency_response(w), freq(d.to_statespace(), w)):
        assert np.max(np.abs(other - ref) / np.abs(ref)) < 1e-8
    assert np.max(np.abs(freq(lins["ucs"].to_statespace(outs), w) - ref) / np.abs(ref)) < 1e-4


def test_four_bar_modal_rom(fb):
    """One mode is the whole four-bar: the modal ROM equals the full model (MCS and RCS)."""
    _, _, lins = fb
    w = np.logspace(-1, 2, 30)
    ref = freq(lins["mcs"].to_statespace(["phi"]), w)
    for method in ("mcs", "rcs"):
        rom = lins[method].to_statespace(["phi"], modes=1)
        assert rom.nstates == 2
        assert np.max(np.abs(freq(rom, w) - ref) / np.abs(ref)) < 1e-8


def test_pendulum_ucs_frequency_response():
    """UCS (alpha = 1e7) agrees with MCS within its penalty error on the flexible pendulum."""
    mech = flexible_pendulum.build(n_p=4)
    op = lx.static_equilibrium(mech)
    outs = ["th1", "tip_deflection"]
    w = np.logspace(-1, 0.9, 25)  # up to 8 rad/s, below the third mode
    ref = freq(lx.linearize(mech, op, "mcs").to_statespace(outs), w)
    ucs = freq(lx.linearize(mech, op, "ucs", alpha=1e7).to_statespace(outs), w)
    assert np.max(np.abs(ucs - ref)) < 1e-3 * np.max(np.abs(ref))


def test_output_selection_and_errors(fb):
    _, _, lins = fb
    assert lins["mcs"].to_statespace(outputs=["yBN"]).output_labels == ["yBN"]
    with pytest.raises(lx.MethodError, match="unknown output 'zz'"):
        lins["mcs"].to_statespace(outputs=["zz"])
    with pytest.raises(lx.MethodError, match="reduction: expected 'auto' or one of direct"):
        lins["mcs"].to_statespace(reduction="qz")


def test_output_jacobian_finite_differences():
    """The exact output Jacobian against differences of h (x position of B_N moves with phi)."""
    mech = fourbar.build(N=2)
    q = fourbar.configuration(2, 1.9)
    lam = np.linspace(-1.0, 1.0, mech.m)
    y, yq, yqd, yu, ylam = lx.terms.output_terms(mech, q, np.zeros(mech.n), np.zeros(1), 0.0, lam)
    yq, ylam = to_dense(yq), to_dense(ylam)
    h = 1e-6
    for j in range(mech.n):
        e = np.zeros(mech.n)
        e[j] = h
        fd = (lx.terms.output_terms(mech, q + e, np.zeros(mech.n), np.zeros(1), 0.0, lam)[0]
              - lx.terms.output_terms(mech, q - e, np.zeros(mech.n), np.zeros(1), 0.0, lam)[0]) / (2 * h)
        np.testing.assert_allclose(yq[:, j], fd, atol=1e-8)
    assert ylam[mech.outputs.index("F_rod0"), 0] == pytest.approx(-2.0)  # F_rod0 = -2 l lambda_0


def test_reaction_force_output_rcs_only():
    """The reaction force is an RCS output; its static gain equals differences of the nonlinear equilibria."""
    mech = fourbar.build(N=1, c=0.5)
    op = lx.static_equilibrium(mech)
    sys = lx.linearize(mech, op, "rcs").to_statespace(outputs=["F_rod0"])
    eps = 1e-4
    F = [-2.0 * lx.static_equilibrium(mech, op.q, u=[u]).lam[0] for u in (eps, -eps)]
    assert sys.dcgain() == pytest.approx((F[0] - F[1]) / (2 * eps), rel=1e-6)
    # an instantaneous torque changes the reaction at once: the feedthrough is d lambda / d u at fixed state
    Fd = [-2.0 * lx.operating_point(mech, op.q, u=[u]).lam[0] for u in (eps, -eps)]
    assert sys.D[0, 0] == pytest.approx((Fd[0] - Fd[1]) / (2 * eps), rel=1e-6)
    with pytest.raises(lx.MethodError, match="only a method with multiplier states"):
        lx.linearize(mech, op, "mcs").to_statespace(outputs=["F_rod0"])
    assert "F_rod0" not in lx.linearize(mech, op, "ucs").to_statespace().output_labels


def test_lqr_from_mcs(fb):
    _, _, lins = fb
    K, S, E = ct.lqr(lins["mcs"].to_statespace(), np.eye(2), np.eye(1))
    assert np.all(np.real(E) < 0)


def test_pendulum_descriptor_reduction():
    """Flexible pendulum, n_p = 4: the QZ-reduced RCS model matches MCS in frequency response."""
    mech = flexible_pendulum.build(n_p=4)
    op = lx.static_equilibrium(mech)
    sm = lx.linearize(mech, op, "mcs").to_statespace(outputs=["th1", "tip_deflection"])
    lin = lx.linearize(mech, op, "rcs")
    sr = lin.to_statespace(outputs=["th1", "tip_deflection"])
    d = lin.to_descriptor(outputs=["th1", "tip_deflection"])
    w = np.logspace(-1, 2, 25)
    ref = freq(sm, w)
    assert np.max(np.abs(freq(sr, w) - ref)) <= 1e-8 * np.max(np.abs(ref))
    assert np.max(np.abs(d.frequency_response(w) - ref)) <= 1e-8 * np.max(np.abs(ref))


@pytest.mark.parametrize("method", ["mcs", "rcs", "ucs"])
def test_modal_rom_matches_below_its_highest_mode(method):
    """6 modes of the flexible pendulum (up to 50.7 rad/s) reproduce the full model below 30 rad/s."""
    mech = flexible_pendulum.build(n_p=20)
    op = lx.static_equilibrium(mech)
    outs = ["th1", "tip_deflection"]
    full = lx.linearize(mech, op, "mcs").to_statespace(outputs=outs)
    lin = lx.linearize(mech, op, method, eigs=None, **({"alpha": 1e7} if method == "ucs" else {}))
    rom = lin.to_statespace(outputs=outs, modes=6)
    assert rom.nstates == 12
    w = np.logspace(-1, np.log10(30.0), 40)
    G, Gr = freq(full, w), freq(rom, w)
    err = np.max(np.abs(Gr - G) / np.abs(G).max(axis=0, keepdims=True))
    assert err < (1e-3 if method != "ucs" else 1e-2)
    # exact at zero frequency (residual flexibility)
    g0 = full.dcgain()
    np.testing.assert_allclose(rom.dcgain(), g0, rtol=1e-6 if method != "ucs" else 1e-3, atol=1e-6 * np.abs(g0).max())


def test_descriptor_modal_rom_and_errors():
    mech = flexible_pendulum.build(n_p=6)
    op = lx.static_equilibrium(mech)
    lin = lx.linearize(mech, op, "rcs", eigs=None)
    rom = lin.to_descriptor(outputs=["th1"]).to_statespace(modes=2)
    s = np.sort(np.abs(np.linalg.eigvals(rom.A)))
    np.testing.assert_allclose(s[[0, 2]], np.abs(lx.linearize(mech, op, "mcs", eigs=2).eigenvalues())[[0, 2]],
                               rtol=1e-8)
    with pytest.raises(lx.MethodError, match="modes requested, the model has"):
        lin.to_statespace(modes=10_000)


@pytest.fixture(scope="module")
def pendulum50():
    mech = flexible_pendulum.build(n_p=50)
    op = lx.static_equilibrium(mech)
    return mech, lx.linearize(mech, op, "rcs", eigs=None), lx.linearize(mech, op, "mcs", eigs=4)


@pytest.mark.parametrize("reduction", ["qz", "nullspace"])
def test_rcs_reductions_on_the_papers_pendulum(pendulum50, reduction):
    """n_p = 50 (the paper's case): each exact reduction of the RCS descriptor has the MCS eigenvalues
    (Table 3's four lowest modes) and the descriptor's own frequency response."""
    mech, lin, mcs = pendulum50
    sys = lin.to_statespace(outputs=["th1"], reduction=reduction)
    assert sys.linexport_metadata["reduction"] == reduction and sys.nstates == 2 * (mech.n - mech.m)
    s = np.linalg.eigvals(sys.A)
    low = np.sort(s.imag[s.imag > 0])[:4]
    np.testing.assert_allclose(low, np.sort(mcs.eigenvalues().imag[mcs.eigenvalues().imag > 0]), rtol=1e-7)
    w = np.logspace(-1, 1, 15)
    ref = lin.to_descriptor(["th1"]).frequency_response(w)[:, 0, 0]
    assert np.max(np.abs(freq(sys, w) - ref)) <= 1e-6 * np.max(np.abs(ref))


def test_rcs_reduction_falls_back_visibly(pendulum50, monkeypatch):
    """When LAPACK cannot reorder the QZ form, 'auto' uses the null space and says so; 'qz' raises."""
    import scipy.linalg

    mech, lin, _ = pendulum50

    def failing(*args, **kwargs):
        raise ValueError("Reordering of (A, B) failed")

    monkeypatch.setattr(scipy.linalg, "ordqz", failing)
    with pytest.warns(lx.FallbackWarning, match="null-space realization was used"):
        sys = lin.to_statespace(outputs=["th1"])
    meta = sys.linexport_metadata
    assert meta["reduction"] == "nullspace" and [n["kind"] for n in meta["notes"]] == ["reduction-fallback"]
    with pytest.raises(lx.ConvergenceError, match="ordered QZ reordering failed"):
        lin.to_statespace(outputs=["th1"], reduction="qz")
    with pytest.raises(lx.MethodError, match="reduction: expected 'auto' or one of qz, nullspace"):
        lin.to_statespace(reduction="direct")


def test_modal_rom_near_a_complex_shift():
    mech = flexible_pendulum.build(n_p=10)
    op = lx.static_equilibrium(mech)
    lin = lx.linearize(mech, op, "mcs", eigs=None)
    rom = lin.to_statespace(outputs=["tip_deflection"], modes=1, sigma=9.4j)
    assert rom.nstates == 2 and rom.state_labels == ["mode0_re", "mode0_im"]
    np.testing.assert_allclose(np.abs(np.linalg.eigvals(rom.A)), 9.4175, rtol=1e-4)


def test_eigs_near_the_number_of_modes():
    mech = flexible_pendulum.build(n_p=1)
    op = lx.static_equilibrium(mech)
    full = lx.linearize(mech, op, "mcs").eigenvalues()
    part = lx.linearize(mech, op, "mcs", eigs=6).eigenvalues()
    np.testing.assert_allclose(part, full[:12], rtol=1e-8)


def test_partial_spectra_are_deterministic():
    mech = flexible_pendulum.build(n_p=30)
    op = lx.static_equilibrium(mech)
    a = lx.linearize(mech, op, "rcs", eigs=4).eigenvalues()
    b = lx.linearize(mech, op, "rcs", eigs=4).eigenvalues()
    assert np.array_equal(a, b)


def test_user_outputs_including_a_reaction():
    """with_outputs adds outputs; the vertical reaction at O carries the pendulum's whole weight, 2 rho pi r^2 L g."""
    mech = flexible_pendulum.build(n_p=6)
    S = mech.symbols
    mech = mech.with_outputs({"th2": S.q[mech.index("th2")], "Ry_O": -S.lam[1]})
    op = lx.static_equilibrium(mech)
    lin = lx.linearize(mech, op, "rcs")
    weight = 2 * 1500.0 * np.pi * 0.15**2 * 4.0 * 9.81
    assert lin.y0[mech.outputs.index("Ry_O")] == pytest.approx(weight, rel=1e-10)
    assert lin.y0[mech.outputs.index("th2")] == pytest.approx(-np.pi / 2, abs=1e-12)
    assert lin.to_statespace(outputs=["Ry_O"]).output_labels == ["Ry_O"]
    with pytest.raises(lx.ModelError, match="exists already"):
        mech.with_outputs({"th2": S.q[0]})
