"""Batched equilibria and linearizations (lx.static_equilibria, lx.linearize_batch; issue 20 item 3).

References: the four-bar's closed form (tests/closed_forms.py, mpmath) at every stiffness of a sweep; the
single-point path, which the batch must agree with within the two results' own bounds (not bitwise:
another eigen-solver on the same terms, undamped Newton steps)."""


import numpy as np
import pytest

import linexport as lx
from closed_forms import fourbar as closed_form
from linexport.models import fourbar

pytestmark = pytest.mark.uses_bounds

STIFFNESS = np.linspace(25.0, 60.0, 37)  # the paper's k = 25 and stiffer: more than one batch of 32 points


def branch(mech, ks):
    """The leaning branch's equilibria one by one, each continued from the last."""
    mechs, ops, guess = [], [], None
    for k in ks:
        m = mech.with_parameters(k=float(k))
        op = lx.static_equilibrium(m, guess)
        guess = op.q
        mechs.append(m)
        ops.append(op)
    return mechs, ops


@pytest.mark.parametrize("N, c", [(1, 0.0), (1, 1.0), (5, 1.0)], ids=["N1", "N1-damped", "N5-damped"])
def test_batch_matches_the_closed_form_and_the_single_point_path(N, c):
    mechs, ops = branch(fourbar.build(N=N, c=c), STIFFNESS)
    batch = lx.linearize_batch(mechs, ops)
    assert all(lin.times["batched"] == 1.0 for lin in batch)  # every point of this smooth branch in the batch
    assert {lin.spectrum.solver for lin in batch} == {"eigh" if c == 0 else "eig"}
    for k, b, m, op in zip(STIFFNESS, batch, mechs, ops):
        exact = closed_form(N, k=float(k), c=c)[1]
        err = np.array([np.min(np.abs(exact - s)) for s in b.eigenvalues()])
        assert b.eigenvalues().size == 2 and np.all(err <= b.eigenvalue_bounds)
        single = lx.linearize(m, op)
        assert b.states == single.states
        gap = np.abs(b.eigenvalues() - single.eigenvalues())
        assert np.all(gap <= b.eigenvalue_bounds + single.eigenvalue_bounds)
        # the same propagation of the same point's error and the same rounding part (BOUND_ULPS = 16 ulps of
        # |w|ᵀ|A||v|, free of the eigenvectors' scaling): the bounds differ by the two solvers' residuals |wᴴr|,
        # a few ulps of that same scale for a backward-stable solver on these 2 × 2 pencils, so within 50 %
        np.testing.assert_allclose(b.eigenvalue_bounds, single.eigenvalue_bounds, rtol=0.5)
        np.testing.assert_allclose(b.K, single.K, rtol=1e-12, atol=1e-12 * np.abs(single.K).max())


@pytest.mark.parametrize("N", [1, 5])
def test_the_batch_propagation_by_reverse_mode_equals_the_forward_mode_one(N, monkeypatch):
    """The bound's propagated part by the eigenvalues' reverse-mode gradients (MCS.eigenvalue_gradient's
    weights, stacked) and by every term's forward-mode change: the same first-order change, two exact
    derivatives, so equal to rounding (1e-9 of the bound)."""
    from linexport.linearize import batch as batch_module

    mechs, ops = branch(fourbar.build(N=N, c=1.0), STIFFNESS[:8])
    J = batch_module._directions(ops, mechs[0].n)[1].shape[1]  # displacements per point
    assert batch_module._reverse_mode(mechs[0], 2, J)  # the default here: 4 real parts, more displacements
    reverse = lx.linearize_batch(mechs, ops)
    monkeypatch.setattr(batch_module, "_reverse_mode", lambda mech, eigenvalues, directions: False)
    forward = lx.linearize_batch(mechs, ops)
    for a, b in zip(reverse, forward):
        assert a.times["batched"] == b.times["batched"] == 1.0
        np.testing.assert_allclose(a.eigenvalue_bounds, b.eigenvalue_bounds, rtol=1e-9)


def test_batch_vectors_and_results_are_complete_linearizations():
    mechs, ops = branch(fourbar.build(N=2, c=0.5), STIFFNESS[:5])
    lin = lx.linearize_batch(mechs, ops, vectors=True)[2]
    E, A, _ = lin.pencil()
    V, W, s = lin.spectrum.right, lin.spectrum.left, lin.eigenvalues()
    scale = np.abs(A).max() + np.abs(s).max() * np.abs(E).max()
    assert np.max(np.abs(A @ V - E @ V * s)) <= 1e3 * np.finfo(float).eps * scale * np.abs(V).max()
    assert np.max(np.abs(W.conj().T @ A - s[:, None] * (W.conj().T @ E))) <= \
        1e3 * np.finfo(float).eps * scale * np.abs(W).max()
    ss = lin.to_statespace()  # outputs evaluated when read, from the point's own mechanism
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ss.A)), np.sort_complex(s), rtol=1e-9)
    assert lin.parameters["k"] == pytest.approx(STIFFNESS[2])


def test_other_methods_and_requests_go_the_single_point_way():
    mechs, ops = branch(fourbar.build(N=1), STIFFNESS[:3])
    for method in ("rcs", "ucs"):
        batch = lx.linearize_batch(mechs, ops, method)
        for b, m, op in zip(batch, mechs, ops):
            assert "batched" not in b.times
            np.testing.assert_array_equal(b.eigenvalues(), lx.linearize(m, op, method).eigenvalues())
    assert all("batched" not in b.times for b in lx.linearize_batch(mechs, ops, solver="qz"))
    assert all(b.spectrum is None for b in lx.linearize_batch(mechs, ops, eigs=None))


def test_a_point_near_the_singular_configuration_goes_the_single_point_way():
    """Gravity tilted by t from the singular case of Section 5.1 (as tests/test_bounds.py): at t = 1e-8 the
    structure may change within the equilibrium's own error, which the single-point path's re-evaluations
    judge; at t = 1e-2 the point stays in the batch.  Closed form: s = ±i sqrt(11.772) at every t."""
    base = fourbar.build(N=1, k=0.0, phi_guess=0.1)
    mechs = [base.with_parameters(gx=9.81 * np.cos(t), gy=9.81 * np.sin(t)) for t in (1e-2, 1e-8)]
    ops = [lx.static_equilibrium(m) for m in mechs]
    batch = lx.linearize_batch(mechs, ops)
    assert batch[0].times.get("batched") == 1.0 and "batched" not in batch[1].times
    np.testing.assert_array_equal(batch[1].eigenvalue_bounds, lx.linearize(mechs[1], ops[1]).eigenvalue_bounds)
    exact = np.sqrt(9.81 * 2 / (2 / 3 + 1))
    for lin in batch:
        err = np.min(np.abs(lin.eigenvalues()[:, None] - np.array([1j, -1j])[None, :] * exact), axis=1)
        assert np.all(err <= lin.eigenvalue_bounds)


def test_batched_equilibria_agree_with_the_single_point_ones_within_their_error():
    mech = fourbar.build(N=5, c=1.0)
    mechs, single = branch(mech, STIFFNESS)
    guesses = [op.q + 1e-4 * np.sin(np.arange(mech.n)) for op in single]  # a predictor's error
    batch = lx.static_equilibria(mechs, guesses)
    for a, b in zip(single, batch):
        # each point's possible error: its correction and its least determined displacements
        err = sum(np.abs(np.asarray(x.correction)) + np.abs(np.asarray(x.uncertainty)).sum(axis=0) for x in (a, b))
        assert np.all(np.abs(np.asarray(a.q) - np.asarray(b.q)) <= 10 * err + 8 * np.finfo(float).eps * np.abs(a.q))
        assert b.kind == "constrained" and b.constraint_rank == mech.m and b.iterations >= 1
        np.testing.assert_allclose(b.lam, a.lam, rtol=1e-8, atol=1e-8 * np.abs(a.lam).max())


def test_batched_equilibria_fall_back_and_fail_like_the_single_point_path():
    mech = fourbar.build(N=1)
    far = mech.guess()  # the model's own guess: far from the solution, the damped single-point Newton's job
    (op,) = lx.static_equilibria([mech], [far])
    np.testing.assert_allclose(op.q, lx.static_equilibrium(mech).q, atol=1e-9)
    with pytest.raises(lx.OperatingPointError, match="expected 2 guesses"):
        lx.static_equilibria([mech, mech], [far])
    with pytest.raises(lx.OperatingPointError, match="share one graph"):
        lx.static_equilibria([mech, fourbar.build(N=1)], [far, far])
    with pytest.raises(lx.MethodError, match="share one graph"):
        lx.linearize_batch([mech, fourbar.build(N=1)], [op, op])
    with pytest.raises(lx.MethodError, match="one mechanism or one per point"):
        lx.linearize_batch([mech, mech], [op])
    # a point that fails: its own error, as the single-point path raises it
    with pytest.raises(lx.ModelError, match="leaves no digits"):
        lx.static_equilibria([mech, mech], [far, np.full(mech.n, 1e200)])
    with pytest.raises(lx.ConvergenceError, match="no convergence in 1 iterations"):
        lx.static_equilibria([mech], [far], max_iter=1)


def test_the_sweep_throughput_measures_the_batched_sweeps():
    """`linexport bench --sweeps` on a small count: the four-bar sweep with bounds runs batched (its
    linearizations' times say so) and every point succeeds."""
    from linexport.study.throughput import format_throughput, measure

    res = measure(points={"fourbar1_bounds": 40}, executors=("serial",))
    (row,) = res["rows"]
    assert row["failed"] == 0 and row["points"] == 40 and row["points_per_second"] > 0
    assert "fourbar1_bounds" in format_throughput(res)


def test_a_batched_sweep_keeps_a_point_whose_parameter_is_invalid_or_whose_equilibrium_fails():
    """A point with a parameter out of range keeps its row with the error, in a sweep the batch solves."""
    mech = fourbar.build(N=1)
    res = lx.sweep(mech, lx.grid(l=[1.0, 1.01, -1.0, 1.02, 1.03]), "mcs")
    assert res.failures["point"].tolist() == [2]
    assert res.failures["error"].iloc[0].startswith("ParameterError")
    ok = res.table[res.table["error"].isna()]
    assert sorted(ok["point"].unique()) == [0, 1, 3, 4]


def test_the_upright_four_bar_map_follows_its_closed_form():
    """The stability map of `linexport bench --map` (the README's figure), on a coarse grid: the four-bar
    N = 1 upright (the model's default guess), independently in φ: mass 5 m l²/3, stiffness k l²/2 − 2 m g l,
    damping c l²/2 (m = l = 1), so s = (−c/2 ± √(c²/4 − 5/3 (k/2 − 2g))) / (5/3); every eigenvalue within
    its bound of that, and the verdict unstable exactly below k = 4 g."""
    g = 9.81
    res = lx.sweep(fourbar.build(N=1), lx.grid(k=np.linspace(15.0, 60.0, 46), c=[0.0, 0.5, 2.0]), "mcs")
    t = res.table
    assert t["error"].isna().all() and (t["continuation"] != "jumped").all()
    for (k, c), rows in t.groupby(["k", "c"]):
        M, K, C = 5.0 / 3.0, k / 2 - 2 * g, c / 2
        root = np.sqrt(complex(C * C / 4 - M * K))
        exact = np.array([(-C / 2 + root) / M, (-C / 2 - root) / M])
        s = rows["eigenvalue"].to_numpy()
        err = np.min(np.abs(s[:, None] - exact[None, :]), axis=1)
        assert np.all(err <= rows["bound"].to_numpy())
        assert (rows["stability"] == "unstable").any() == (k < 4 * g)


def test_a_mechanism_takes_a_row_of_parameter_values():
    mech = fourbar.build(N=1)
    row = np.array(mech.parameter_values, dtype=float)
    k = [p.name for p in mech.parameters].index("k")
    row[k] = 40.0
    assert mech.with_parameter_values(row).parameter_dict["k"] == 40.0
    with pytest.raises(lx.ParameterError, match=f"expected {row.size} parameter values, received 1"):
        mech.with_parameter_values([1.0])
    with pytest.raises(lx.ParameterError, match="'k'"):  # each value checked as with_parameters checks it
        mech.with_parameter_values(np.where(np.arange(row.size) == k, -1.0, row))


def _pendulum_with_tilted_gravity():
    """A point mass on a unit circle, gravity b·9.81 along the angle a from straight down."""
    import casadi as ca
    from linexport.model import Parameter, mechanism

    q, qd, p = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("p", 2)
    a, b = p[0], p[1]
    return mechanism("tilted", q=q, qd=qd, M=b * ca.SX.eye(2), f=b * 9.81 * ca.vertcat(ca.sin(a), -ca.cos(a)),
                     phi=ca.vertcat(q[0] ** 2 + q[1] ** 2 - 1.0), coordinates=("x", "y"), q_guess=[0.0, -1.0], p=p,
                     parameters=[Parameter("a", 0.0), Parameter("b", 1.0, positive=True, lower=0.0)])


def test_a_batched_sweep_follows_the_one_by_one_branch_round_the_snake_turns():
    """At a turn of the grid's snake the one-by-one predictor is the last q, not the secant; a block had
    guessed such points from before the block and followed the inverted branch, unflagged (review).  The
    mass hangs along the gravity: x = sin a, y = −cos a at every point, both ways."""
    mech = _pendulum_with_tilted_gravity()
    g = lx.grid(a=np.linspace(0.0, 2.43, 20), b=[1.0, 2.0])
    for options in ({}, {"basis": "nullspace"}):  # batched, and one by one
        t = lx.sweep(mech, g, coordinates=("x", "y"), chunk=1024, **options).table.drop_duplicates("point")
        np.testing.assert_allclose(t["x"], np.sin(t["a"]), atol=1e-9)
        np.testing.assert_allclose(t["y"], -np.cos(t["a"]), atol=1e-9)
        assert (t["real"] <= 1e-9).all()  # the stable branch: no positive real part


def test_a_sweep_with_moving_constraints_fails_its_points_as_the_single_path_does():
    import casadi as ca
    from linexport.model import Parameter, mechanism

    q, qd, p, t = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("p", 1), ca.SX.sym("t")
    k = p[0]
    mech = mechanism("rheo", q=q, qd=qd, M=ca.SX.eye(2), f=ca.vertcat(-q[0], -k * q[1] + 0.5 * q[0]),
                     phi=ca.vertcat(q[0] - 1.0 - (k - 2.0) ** 2 * t), t=t, coordinates=("x", "y"),
                     q_guess=[1.0, 0.2], p=p, parameters=[Parameter("k", 2.0)])
    table = lx.sweep(mech, lx.grid(k=np.linspace(2.1, 3.0, 40))).table
    assert table["error"].str.contains("the constraints move").all()  # no eigenvalues at a moving point
    assert table["imag"].isna().all() and table["eigenvalue"].isna().all()  # failed rows: NaN, not 0


def test_a_batched_bound_keeps_a_direction_that_lies_in_the_multipliers_alone():
    """A pinned coordinate x (Φ = x − 1) whose Newton matrix has a least determined direction in λ only:
    its q-part is exactly zero, between nonzero ones; the batch had dropped the last direction."""
    import casadi as ca
    from linexport.model import Parameter, mechanism

    q, qd, p = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("p", 1)
    x, y, z, k = q[0], q[1], q[2], p[0]
    mech = mechanism("pin", q=q, qd=qd, M=ca.SX.eye(3), f=ca.vertcat(0, x - k * y - 0.5 * y ** 2, -3.0 * z - 0.7 * z ** 2),
                     phi=ca.vertcat(x - 1.0), coordinates=("x", "y", "z"), q_guess=[1.0, 0.3, 0.01], p=p,
                     parameters=[Parameter("k", 2.0)])
    mechs = [mech.with_parameters(k=v) for v in (2.0, 2.1, 2.2, 2.3)]
    ops = lx.static_equilibria(mechs, [[1.0, 0.3, 0.01]] * 4)
    for b, m, op in zip(lx.linearize_batch(mechs, ops), mechs, ops):
        assert b.times["batched"] == 1.0
        # the same directions propagated: the bounds differ by the solvers' residuals only
        np.testing.assert_allclose(b.eigenvalue_bounds, lx.linearize(m, op).eigenvalue_bounds, rtol=0.5)
    # and in a sweep's chunk, whose directions come from the equilibria's stacks
    from linexport.equilibrium import equilibria_arrays
    from linexport.study.batched import _errors

    P = np.array([[2.0], [2.1], [2.2], [2.3]])
    st = equilibria_arrays(mech, P, np.tile([1.0, 0.3, 0.01], (4, 1)), np.zeros(0), 0.0, 1e-11, 100, 1e-8)
    _, first, D = _errors({j: (st, j) for j in range(4)}, list(range(4)), 3, 1)
    for j in range(4):
        single = np.asarray(st.point(mechs[j], j).uncertainty)
        rows = D[j][np.any(D[j] != 0, axis=1)]
        np.testing.assert_array_equal(rows[int(first[j]):], single)  # every direction, in order
