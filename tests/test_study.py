"""Stability studies: sensitivities, sweeps with tracked modes, critical parameters, executors, CLI, plots.

References: the four-bar's closed-form critical stiffness k_c = g m (3N + 1)/(N l) (V''(π/2) = 0 of the
parallelogram linkage); Ziegler's pendulum's linear equations in its joint angles, derived by hand
(models/ziegler.py), solved with numpy and brentq; central differences of the sweeps themselves for the
sensitivities; two oscillators whose frequencies cross (uncoupled) or veer (weakly coupled).
"""

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

import linexport as lx
from linexport import multibody as mb
from linexport.models import bricard, flyball, fourbar, ziegler

pytest.importorskip("pandas")
UPRIGHT5 = fourbar.configuration(5, math.pi / 2)


def nearest(targets, values):
    return np.array([values[np.argmin(np.abs(values - z))] for z in targets])


@pytest.mark.parametrize("method, tolerance", [("mcs", 1e-6), ("rcs", 1e-6), ("ucs", 1e-3)])
def test_sweep_sensitivity_columns_match_central_differences_for_every_method(method, tolerance):
    """The sensitivities are the constrained system's: MCS and RCS sweeps match them to 1e-6 (measured 2e-8),
    UCS to its penalty error (measured 6e-5 at the automatic α)."""
    mech = fourbar.build(N=5, c=1.0)
    h = 1e-4 * 25.0
    res = lx.sweep(mech, lx.grid(k=[25.0 - h, 25.0, 25.0 + h]), method, sensitivities=True)
    t = res.table
    mid = t[t["point"] == 1]
    exact = (mid["dk_real"] + 1j * mid["dk_imag"]).to_numpy()
    lo, hi = (t[t["point"] == i]["eigenvalue"].to_numpy() for i in (0, 2))
    fd = (nearest(mid["eigenvalue"].to_numpy(), hi) - nearest(mid["eigenvalue"].to_numpy(), lo)) / (2 * h)
    assert np.max(np.abs(fd - exact)) <= tolerance * np.max(np.abs(exact))


def test_parquet_without_pyarrow_is_a_clear_error(tmp_path):
    res = lx.sweep(fourbar.build(), lx.grid(k=[25.0]), "mcs")
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        with pytest.raises(lx.ModelError, match="pip install pyarrow"):
            res.to_parquet(tmp_path / "t.parquet")
    else:
        res.to_parquet(tmp_path / "t.parquet")
        assert (tmp_path / "t.parquet").stat().st_size > 0


@pytest.mark.parametrize("mech, parameter, guess", [
    (fourbar.build(N=5, c=1.0), "k", None),
    (fourbar.build(N=5, c=1.0), "mass", None),
    (fourbar.build(N=5, c=1.0), "l", None),
    (bricard.build(), "g", None),
    (flyball.build(free=0), "omega", None),
])
def test_sensitivities_match_central_differences_of_a_sweep(mech, parameter, guess):
    op = lx.static_equilibrium(mech, guess)
    S = lx.sensitivity(mech, op, (parameter,))
    p0 = mech.parameter_dict[parameter]
    h = 1e-5 * abs(p0)
    res = lx.sweep(mech, lx.grid(**{parameter: [p0 - h, p0, p0 + h]}), "rcs", guess=op.q)
    t = res.table
    lo = np.array(t[t["point"] == 0]["eigenvalue"])
    hi = np.array(t[t["point"] == 2]["eigenvalue"])
    fd = (nearest(S.eigenvalues, hi) - nearest(S.eigenvalues, lo)) / (2 * h)
    exact = S.d_eigenvalues[:, 0]
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(fd - exact)) <= 1e-6 * scale


def test_sensitivity_predicts_the_next_point_to_second_order():
    mech = fourbar.build(N=5, c=1.0)
    op = lx.static_equilibrium(mech)
    S = lx.sensitivity(mech, op, ("k",))
    errors = []
    for dk in (0.1, 0.05):
        m2 = mech.with_parameters(k=25.0 + dk)
        s2 = lx.linearize(m2, lx.static_equilibrium(m2, op.q + S.d_q[:, 0] * dk), "rcs").eigenvalues()
        predicted = S.eigenvalues + S.d_eigenvalues[:, 0] * dk
        errors.append(np.max(np.abs(nearest(predicted, s2) - predicted)))
    assert errors[1] < 0.3 * errors[0]  # O(dk²): halving the step quarters the error


def test_critical_stiffness_of_the_fourbar_matches_the_closed_form():
    cp = lx.critical(fourbar.build(N=5, c=1.0), "k", (20.0, 40.0), guess=UPRIGHT5)
    assert cp.kind == "divergence"
    assert cp.value == pytest.approx(9.81 * (3 * 5 + 1) / 5, abs=1e-10)  # 31.392 N/m
    assert abs(cp.value - 9.81 * (3 * 5 + 1) / 5) <= cp.uncertainty < 1e-10  # its own estimate covers the truth
    assert cp.d_eigenvalue.real < 0  # stiffer is more stable


@pytest.mark.parametrize("N", [1, 3, 8])
def test_undamped_divergence_of_the_fourbar_matches_the_closed_form(N):
    """Without damping the upright linkage's eigenvalues sit on the imaginary axis until the stiffness drops
    below k_c = g (3N + 1) / N, where s² passes 0 (issue 22: refused before, "add damping"); its own
    uncertainty covers the closed form."""
    kc = 9.81 * (3 * N + 1) / N
    cp = lx.critical(fourbar.build(N=N, c=0.0), "k", (0.6 * kc, 1.5 * kc), guess=fourbar.configuration(N, math.pi / 2))
    assert cp.kind == "divergence"
    assert abs(cp.value - kc) <= cp.uncertainty < 1e-9
    assert (cp.below, cp.above) == ("unstable", "marginally stable")


def test_undamped_flutter_of_zieglers_pendulum_is_the_closed_form():
    """Ziegler's undamped follower-force pendulum flutters where its two imaginary pairs coalesce, at
    P = (7/2 − √2) k/l (Ziegler 1952; k = l = 1 here): the crossing of (μ₁ − μ₂)², μ = s²."""
    cp = lx.critical(ziegler.build(c=0.0), "P", (0.5, 3.0))
    assert cp.kind == "flutter" and cp.frequency > 0.1
    assert abs(cp.value - (3.5 - math.sqrt(2))) <= cp.uncertainty < 1e-9
    assert (cp.below, cp.above) == ("marginally stable", "unstable")
    with pytest.raises(lx.MethodError, match="no divergence"):
        lx.critical(ziegler.build(c=0.0), "P", (0.5, 1.5))


def _ziegler_reference(P, c=0.05, k=1.0):
    M = np.array([[3.0, 1.0], [1.0, 1.0]])
    Ks, C = k * np.array([[2.0, -1.0], [-1.0, 1.0]]), c * np.array([[2.0, -1.0], [-1.0, 1.0]])
    Kf = P * np.array([[-1.0, 1.0], [0.0, 0.0]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, Ks + Kf), -np.linalg.solve(M, C)]])
    return np.linalg.eigvals(A)


def test_flutter_of_zieglers_pendulum_matches_the_hand_derived_equations():
    mech = ziegler.build()
    s = lx.linearize(mech, lx.static_equilibrium(mech), "rcs").eigenvalues()
    assert np.allclose(np.sort_complex(s), np.sort_complex(_ziegler_reference(1.0)), atol=1e-12)
    cp = lx.critical(mech, "P", (0.5, 3.0))
    reference = brentq(lambda P: np.max(_ziegler_reference(P).real), 0.5, 3.0, xtol=1e-15)
    assert cp.kind == "flutter" and cp.frequency > 0.1
    assert cp.value == pytest.approx(reference, abs=1e-10)
    # the destabilizing effect of damping: far below the undamped flutter load (7/2 - √2) k/l
    assert cp.value < 0.75 * (3.5 - math.sqrt(2))


def test_critical_needs_a_sign_change():
    with pytest.raises(lx.MethodError, match="same sign"):
        lx.critical(ziegler.build(), "P", (0.1, 0.5))


def _two_oscillators(coupling: float):
    """Two sliders on springs, k1 = 100 fixed and k2 swept (kinematically independent), optionally joined by a
    weak spring: their frequencies cross (uncoupled) or veer (coupled)."""
    b = mb.Planar("pair")
    k2 = b.parameter("k2", 50.0, "second spring [N/m]", lower=0.0)
    A, B = b.point("A", (0.0, 0.0)), b.point("B", (0.0, 1.0))
    b.point_mass("m1", A, mass=1.0)
    b.point_mass("m2", B, mass=1.0)
    b.prismatic("x1", "ground", "m1", (1, 0))
    b.prismatic("x2", "ground", "m2", (1, 0))
    b.force(A, (-100.0 * b.coordinate("x1") - coupling * (b.coordinate("x1") - b.coordinate("x2")), 0))
    b.force(B, (-k2 * b.coordinate("x2") - coupling * (b.coordinate("x2") - b.coordinate("x1")), 0))
    return b.build()


def _upper(table, mode):
    rows = table[table["mode"] == mode].sort_values("k2")
    return rows


def test_tracking_keeps_modes_through_a_crossing():
    res = lx.sweep(_two_oscillators(0.0), lx.grid(k2=np.linspace(50.0, 150.0, 21)), "mcs")
    t = res.table
    assert t["mode"].nunique() == 4  # two conjugate pairs, each member tracked
    for mode in t["mode"].unique():
        f = _upper(t, mode)["frequency_hz"].to_numpy()
        d = np.diff(f)
        # each tracked mode is one slider: constant frequency (sqrt(100)) or rising (sqrt(k2)) throughout
        assert np.all(np.abs(d) < 1e-12) or np.all(d > 0)
    # sorted by frequency instead, the lower one would switch from the k2-slider to the k1-slider at k2 = 100


def test_tracking_follows_a_veering():
    res = lx.sweep(_two_oscillators(2.0), lx.grid(k2=np.linspace(50.0, 150.0, 41)), "mcs")
    t = res.table
    for mode in t["mode"].unique():
        f = _upper(t, mode)["frequency_hz"].to_numpy()
        assert np.max(np.abs(np.diff(f))) < 0.05  # continuous: no jump to the other branch
    # the branches never meet (the coupling repels them): the two frequencies stay apart
    by_point = t[t["imag"] > 0].groupby("point")["frequency_hz"]
    assert (by_point.max() - by_point.min()).min() > 0.02  # about coupling / ω / 2π = 0.03 Hz


def test_a_sweep_says_where_the_branch_ends_and_keeps_failed_points():
    mech = fourbar.build(N=5)
    res = lx.sweep(mech, lx.grid(k=np.linspace(25.0, 5.0, 11)), "mcs", coordinates=("phi",))
    t = res.table
    # the leaning branch ends near g m (3N+1)/(2√2 N) = 11.1 N/m; Newton then finds the upright one
    jumped = t[t["continuation"] == "jumped"]
    assert set(jumped["k"]) == {11.0}
    assert np.allclose(t[t["k"] <= 11.0]["phi"], math.pi / 2)
    # a point that fails keeps its row, with the error, and the sweep goes on
    from linexport.models import pendulum

    bad = lx.sweep(pendulum.build(), lx.grid(L=[1.0, -1.0, 2.0]), "rcs")
    assert bad.failures["point"].tolist() == [1]
    assert bad.failures["error"].iloc[0].startswith("ParameterError: parameter 'L'")
    ok = bad.table[bad.table["error"].isna()]
    assert np.allclose(np.abs(ok[ok["point"] == 2]["eigenvalue"]), math.sqrt(9.81 / 2.0), rtol=1e-12)


def test_executors_give_bitwise_identical_tables():
    mech = fourbar.build(N=3, c=0.5)
    g = lx.grid(k=np.linspace(20.0, 30.0, 6), c=[0.5, 1.0])
    tables = {}
    for executor in ("serial", "processes", "dask"):
        if executor == "dask":
            pytest.importorskip("distributed")
        res = lx.sweep(mech, g, "rcs", executor=executor, workers=2, chunk=4)
        tables[executor] = res.table.drop(columns=["seconds_equilibrium", "seconds_linearize"])
        assert res.chunks == 3
    for executor in ("processes", "dask"):
        a, b = tables["serial"], tables[executor]
        assert a.columns.equals(b.columns)
        assert np.array_equal(a["eigenvalue"].to_numpy(), b["eigenvalue"].to_numpy())
        assert np.array_equal(a["mode"].to_numpy(), b["mode"].to_numpy())


def test_dask_with_an_existing_scheduler_address():
    distributed = pytest.importorskip("distributed")
    mech = fourbar.build(N=2)
    g = lx.grid(k=[20.0, 25.0, 30.0])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        res = lx.sweep(mech, g, "mcs", executor="dask", scheduler=cluster.scheduler_address, chunk=2)
    serial = lx.sweep(mech, g, "mcs", chunk=2)
    assert np.array_equal(res.table["eigenvalue"].to_numpy(), serial.table["eigenvalue"].to_numpy())


def test_workers_refuse_a_mechanism_they_cannot_rebuild():
    with pytest.raises(lx.ModelError, match="rebuild the model by name"):
        lx.sweep(_two_oscillators(0.0), lx.grid(k2=[50.0, 60.0]), executor="processes")


def test_grids_and_their_errors():
    g = lx.grid(k=[1, 2, 3], c=[0, 1])
    assert len(g) == 6 and g.shape == (3, 2)
    assert [tuple(v) for v in g.values] == [(1, 0), (2, 0), (3, 0), (3, 1), (2, 1), (1, 1)]  # snake order
    assert len(lx.points([{"k": 1.0}, {"k": 5.0}])) == 2
    with pytest.raises(lx.ParameterError, match="at least one"):
        lx.grid()
    with pytest.raises(lx.ParameterError, match="expected real numbers"):
        lx.grid(k=["a"])
    with pytest.raises(lx.MethodError, match="has no parameter 'kk'"):
        lx.sweep(fourbar.build(), lx.grid(kk=[1.0]))
    with pytest.raises(lx.MethodError, match="executor must be one of"):
        lx.sweep(fourbar.build(), lx.grid(k=[25.0]), executor="threads")


def test_cli_sweep_and_critical(tmp_path, capsys):
    from linexport.cli import main

    csv, png = tmp_path / "sweep.csv", tmp_path / "modes.png"
    assert main(["sweep", "fourbar", "-p", "N=5", "-p", "c=1", "--sweep", "k=20:40:11", "--guess",
                 f"phi={math.pi / 2}", "--csv", str(csv), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "11 points" in out and "unstable at 6 of 11 points" in out
    assert csv.stat().st_size > 1000 and png.stat().st_size > 10_000
    assert main(["critical", "fourbar", "-p", "N=5", "-p", "c=1", "--param", "k", "--bracket", "20:40", "--guess",
                 f"phi={math.pi / 2}", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["value"] == pytest.approx(31.392, abs=1e-10) and doc["kind"] == "divergence"
    assert main(["critical", "fourbar", "--param", "k", "--bracket", "20"]) == 1
    assert "expected A:B" in capsys.readouterr().err


def test_plots_of_a_two_parameter_sweep(tmp_path):
    pytest.importorskip("matplotlib")
    res = lx.sweep(ziegler.build(), lx.grid(P=np.linspace(0.0, 2.5, 11), c=[0.02, 0.05, 0.1]), "mcs")
    for name, fig in (("modes", lx.study.plot_modes(res, "P")), ("locus", lx.study.plot_root_locus(res, "P")),
                      ("map", lx.study.plot_stability_map(res, "P", "c"))):
        fig.savefig(tmp_path / f"{name}.png", dpi=60)
        assert (tmp_path / f"{name}.png").stat().st_size > 5000


def test_a_repeated_eigenvalue_gets_the_derivatives_of_its_split():
    """A point mass on two equal springs along (1, 1) and (1, −1): a double ±10i.  Stiffening one spring
    moves one mode (ds/dka = 0.05i: s² = −ka/m) and leaves the other; averaging them (0.025i) was wrong."""
    b = mb.Planar("iso")
    ka, kb = b.parameter("ka", 100.0), b.parameter("kb", 100.0)
    P = b.point("P", (0, 0))
    b.point_mass("m", P, mass=1.0)
    x = b.position(P)
    r = 1 / math.sqrt(2)
    da, db = r * (x[0] + x[1]), r * (x[0] - x[1])
    b.force(P, (-r * (ka * da + kb * db), -r * (ka * da - kb * db)))
    mech = b.build()
    S = lx.sensitivity(mech, lx.static_equilibrium(mech), ("ka", "kb"))
    for j in range(2):
        upper = np.sort(S.d_eigenvalues[S.eigenvalues.imag > 0, j].imag)
        assert np.allclose(upper, [0.0, 0.05], atol=1e-12)


def test_sensitivity_refuses_an_equilibrium_of_other_parameters():
    mech = fourbar.build(N=2)
    op = lx.static_equilibrium(mech)
    with pytest.raises(lx.OperatingPointError, match="other parameter values"):
        lx.sensitivity(mech.with_parameters(k=30.0), op, "k")


def test_critical_refuses_what_rounding_decides_and_jumps():
    from linexport.models import cartpole, slider_crank

    # the free cart's zero sits on the axis at both ends: no sign to trust (an undamped divergence or flutter
    # is found: test_undamped_divergence_of_the_fourbar_matches_the_closed_form)
    with pytest.raises(lx.MethodError, match="on the imaginary axis within rounding"):
        lx.critical(cartpole.build(b=0.3), "b", (0.5, 3.0), guess={"T_x": 0.0, "T_y": -0.5})
    # a branch jump is a sign change without a crossing
    with pytest.raises(lx.ConvergenceError, match="discontinuity"):
        lx.critical(slider_crank.build(c=5.0), "x0", (0.4, 0.9))
    with pytest.raises(lx.MethodError, match="two numbers"):
        lx.critical(ziegler.build(), "P", (1, 2, 3))


def test_a_jump_at_a_chunks_first_point_is_flagged_too():
    # chunks of 3: k = 10 starts a chunk, where Newton lands on the upright branch after the leaning one ended
    res = lx.sweep(fourbar.build(N=5), lx.grid(k=np.linspace(25.0, 5.0, 21)), "mcs", coordinates=("phi",), chunk=3)
    rows = res.table.drop_duplicates("point").set_index("k")
    assert rows.loc[10.0, "continuation"] == "jumped" and abs(rows.loc[10.0, "phi"] - math.pi / 2) < 1e-9
    assert rows.loc[13.0, "continuation"] == "start"  # a chunk start on the branch


def test_an_infinite_bound_leaves_the_sign_open():
    # the four-bar tilted 1e-9 from its singular configuration: the rank of Φ_q is not decided by the
    # equilibrium's own error, so the bounds are infinite (tests/test_bounds.py): marginally stable at best,
    # in the words of every other verdict
    t = 1e-9
    mech = fourbar.build(N=1, k=0.0, gx=9.81 * math.cos(t), gy=9.81 * math.sin(t))
    res = lx.sweep(mech, lx.grid(l=[1.0]), "rcs", guess=fourbar.configuration(1, 0.1))
    rows = res.table
    assert np.all(np.isinf(rows["bound"].astype(float))) and set(rows["stability"]) == {"marginally stable"}
    verdict = lx.stability_verdict(rows["eigenvalue"], rows["bound"].astype(float))
    assert verdict.kind == "marginally stable" and "infinite error bound" in verdict.text


def test_the_end_of_a_branch_is_an_error_not_a_flat_equilibrium():
    # below k ≈ 11.1 N/m the leaning four-bar (N = 5) has no equilibrium; Newton used to stop flat (φ = π)
    # with a force residual of 14 N and multipliers of 5e8, reported as an equilibrium
    res = lx.sweep(fourbar.build(N=5, c=1.0), lx.grid(k=np.linspace(25.0, 11.0, 15)), "mcs")
    assert res.failures["point"].tolist() == [14]  # k = 11
    assert "cannot carry the load" in res.failures["error"].iloc[0]


def test_workers_refuse_a_factory_with_other_equations(tmp_path):
    # the same names, another force: the rebuilt model is not this mechanism
    src = tmp_path / "carts.py"
    src.write_text("from linexport.models import cartpole\n\n"
                   "def build():\n    b = cartpole.model()\n"
                   "    b.force('C', (-5.0 * b.coordinate('x'), 0))  # a hard-coded spring, no parameter\n"
                   "    return b.build()\n")
    from linexport.models import cartpole

    with pytest.raises(lx.ModelError, match="other coordinates, parameters or equations"):
        lx.sweep(cartpole.build(), lx.grid(b=[0.1, 0.2]), executor="processes", model=f"{src}:build")


def test_a_defective_eigenvalue_has_no_derivative_and_says_so():
    # a 2x2 Jordan block: right and left eigenvectors are orthogonal (wᴴEv = 0), s ~ √Δp is not differentiable
    from scipy.linalg import eig

    from linexport.study.sensitivity import _clusters, _derivatives

    A, E = np.array([[0.0, 1.0], [0.0, 0.0]]), np.eye(2)
    s, W, V = eig(A, E, left=True, right=True)
    d = _derivatives(s, V, W, E, np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros((2, 2)), _clusters(s))
    assert np.all(np.isnan(d))


def test_sweep_files_are_written_atomically_or_refused_clearly(tmp_path, capsys):
    from linexport.cli import main

    res = lx.sweep(fourbar.build(), lx.grid(k=[25.0]), "mcs")
    res.to_csv(tmp_path / "t.csv")
    assert (tmp_path / "t.csv").read_text().startswith("point,k,") and not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(lx.ExportError, match="cannot write"):
        res.to_csv(tmp_path / "missing" / "t.csv")
    # the command line checks its output paths before sweeping
    assert main(["sweep", "fourbar", "--sweep", "k=20,30", "--csv", str(tmp_path / "missing" / "t.csv")]) == 1
    assert "does not exist" in capsys.readouterr().err


PUSHED = '''
from linexport import multibody as mb


def build():
    """A pendulum (a point mass on a link) pushed sideways by a force F."""
    b = mb.Planar("pushed")
    F = b.parameter("F", 0.0, "horizontal push [N]")
    O, P = b.ground("O", (0, 0)), b.point("P", (0, -1))
    b.point_mass("bob", P, mass=1.0)
    b.link("rod", O, P)
    b.force(P, (F, 0.0))
    b.force(P, (b.input("u"), 0.0))
    b.output("x", b.position(P)[0])
    b.gravity((0, -9.81))
    return b.build()
'''


def test_a_sweep_notes_where_mcs_chose_other_coordinates(tmp_path, capsys):
    """Hanging (F small) P_x barely moves the link's length and MCS keeps it independent; pushed out 27 degrees
    (F = 5) P_x is the first declared coordinate that can be dependent: the states change, and a note says so."""
    from linexport.cli import main

    path = tmp_path / "pushed.py"
    path.write_text(PUSHED)
    namespace = {}
    exec(compile(PUSHED, str(path), "exec"), namespace)
    mech = namespace["build"]()
    res = lx.sweep(mech, lx.grid(F=[0.0, 0.5, 5.0]), "mcs")
    (note,) = res.notes
    assert note.kind == "independent-coordinates"
    assert "MCS chose other independent coordinates at some points: P_x at points 0-1; P_y at point 2;" in note.message
    assert lx.sweep(mech, lx.grid(F=[0.0, 0.5, 5.0]), "mcs", independent=("P_x",)).notes == ()
    assert lx.sweep(mech, lx.grid(F=[0.0, 0.5, 5.0]), "rcs").notes == ()  # its states are q everywhere
    assert main(["sweep", f"{path}:build", "--sweep", "F=0,0.5,5"]) == 0
    assert "  note: MCS chose other independent coordinates at some points" in capsys.readouterr().out
    assert main(["sweep", f"{path}:build", "--sweep", "F=0,0.5,5", "--json"]) == 0
    out = capsys.readouterr()
    assert len(json.loads(out.out)) == 6 and out.err.startswith("linexport: note: MCS chose other")
