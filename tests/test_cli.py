"""The command-line contract: ``linexport linearize ... --json`` and one-line errors."""

import json
import subprocess
import sys

import pytest

from linexport.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_linearize_json_contract(capsys):
    code, out, err = run(capsys, "linearize", "fourbar", "-p", "N=5", "-p", "c=1", "--method", "all", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["model"] == "fourbar" and doc["parameters"]["N"] == 5 and doc["parameters"]["c"] == 1.0
    assert [r["method"] for r in doc["results"]] == ["mcs", "rcs", "ucs"]
    for r in doc["results"]:
        assert (r["n"], r["m"], r["dof"]) == (13, 12, 1)
        assert r["coordinates"][-1] == "phi" and len(r["q0"]) == 13
        assert r["residual"] < 1e-6
        (re1, im1), (re2, im2) = r["eigenvalues"]
        assert round(re2, 4) == -0.2350 and round(abs(im2), 4) == 1.5276  # Table 2, N = 5
        assert all(len(pair) == 2 for pair in r["spurious"])
        assert set(r["times"]) >= {"equilibrium", "terms", "eigen"}
    rcs = doc["results"][1]
    assert rcs["spurious_infinite"] == 3 * 12 and rcs["spurious"] == []
    assert len(doc["results"][2]["spurious"]) == 2 * 12


def test_method_option(capsys):
    code, out, _ = run(capsys, "linearize", "fourbar", "--method", "ucs", "-O", "alpha=1e7", "--json")
    assert code == 0 and json.loads(out)["results"][0]["options"]["alpha"] == 1e7


@pytest.mark.parametrize(
    "argv, match",
    [
        (["linearize", "nomodel"], "unknown model"),
        (["linearize", "fourbar", "-p", "N=0"], "N must be an integer in 1..200000"),
        (["linearize", "fourbar", "-p", "mass=-2"], "parameter 'mass'"),
        (["linearize", "fourbar", "-p", "k=inf"], "finite"),
        (["linearize", "fourbar", "-p", "k"], "NAME=VALUE"),
        (["linearize", "fourbar", "-O", "alpha=1e6", "--method", "rcs"], "unknown option"),
    ],
)
def test_errors_are_one_line(capsys, argv, match):
    code, out, err = run(capsys, *argv)
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and match in err and "Traceback" not in err


def test_installed_command_exit_status(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "linexport.cli", "linearize", "fourbar", "-p", "N=-1"],
                          capture_output=True, text=True, cwd=tmp_path)  # not the checkout: the installed package
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("linexport: error:")


def test_models_lists_parameters(capsys):
    code, out, _ = run(capsys, "models")
    assert code == 0 and "fourbar" in out and "gy" in out and "N " in out


@pytest.mark.parametrize("command", ["models", "linearize", "export", "reproduce", "bench"])
def test_every_command_explains_itself(capsys, command):
    """--help lists the choices and defaults and ends with real examples of the command."""
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    examples = text.split("examples:\n", 1)[1].strip().splitlines()
    assert 1 <= len(examples) <= 3 and all(line.strip().startswith(f"linexport {command}") for line in examples)
    text = " ".join(text.split())  # argparse wraps lines
    if command in ("linearize", "export"):
        assert "{mcs,rcs,ucs" in text and "fourbar, flexible_pendulum" in text and "(default:" in text
    if command in ("reproduce", "bench"):
        assert "(default: 21)" in text


def test_text_output_shows_equilibrium_and_stability(capsys):
    """Section 5.1's parameters without a guess: Newton lands on the hanging-up branch phi = pi, where the
    linkage is unstable (a real eigenvalue pair +-s), and the output says so."""
    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=1", "-p", "k=0", "-p", "gx=9.81", "-p", "gy=0",
                       "--method", "rcs")
    assert code == 0
    assert "q0: xB0=-1, yB0=0, xB1=0, yB1=0, phi=3.14159" in out
    assert "unstable (eigenvalue +4.42945+0.00000i has a positive real part)" in out
    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=5", "-p", "c=1", "--method", "mcs")
    assert "stable (every eigenvalue in the left half-plane)" in out


def test_json_carries_stability_and_structured_notes(capsys):
    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=1", "-p", "k=0", "-p", "gx=9.81", "-p", "gy=0",
                       "--guess", "phi=0.1", "--method", "mcs", "-O", "independent=phi", "--json")
    (res,) = json.loads(out)["results"]
    assert res["stability"] == "marginally stable"
    assert [n["kind"] for n in res["notes"]] == ["reselected-coordinates", "singular-configuration"]


def test_nonlinear_fmu_refuses_another_method(capsys, tmp_path):
    code, _, err = run(capsys, "export", "fourbar", "--nonlinear", "--method", "rcs", "-o", str(tmp_path / "a.fmu"))
    assert code == 1 and "--nonlinear exports the penalty ODE of Eq. 12 (the UCS equations)" in err
    code, _, err = run(capsys, "export", "fourbar", "--nonlinear", "-O", "independent=phi",
                       "-o", str(tmp_path / "a.fmu"))
    assert code == 1 and "takes the options alpha, xi, omega" in err
    code, _, err = run(capsys, "export", "fourbar", "--formulation", "baumgarte", "-o", str(tmp_path / "a.fmu"))
    assert code == 1 and "--formulation applies to --nonlinear only" in err


@pytest.mark.parametrize("modes, message", [(2, "2 modes requested, the model has 1 "),
                                            (6, "6 modes requested, the model has 1 ")])
def test_modes_counts_are_exact(capsys, tmp_path, modes, message):
    """The 1-DOF four-bar (undamped) has one mode, a conjugate pair."""
    code, _, err = run(capsys, "export", "fourbar", "--modes", str(modes), "-o", str(tmp_path / "a.npz"))
    assert code == 1 and message in err
    assert run(capsys, "export", "fourbar", "--modes", "1", "-o", str(tmp_path / "b.npz"))[0] == 0


def test_piped_output_has_no_progress_bar(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "linexport.cli", "linearize", "flexible_pendulum", "-p", "n_p=10",
                           "--eigs", "2"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == "" and "MCS:" in proc.stdout


def test_export_prints_the_notes(capsys, tmp_path):
    code, out, err = run(capsys, "export", "fourbar", "-p", "k=0", "-p", "gx=9.81", "-p", "gy=0", "--guess",
                         "phi=0.1", "-O", "independent=phi", "-o", str(tmp_path / "s.npz"))
    assert code == 0 and out.strip().endswith("s.npz")
    assert "linexport: note: independent velocities re-selected" in err
    meta = __import__("linexport").load(tmp_path / "s.npz").linexport_metadata
    assert [n["kind"] for n in meta["notes"]] == ["reselected-coordinates", "singular-configuration"]


def test_bench_refuses_unwritable_outputs_before_measuring(capsys, tmp_path):
    """--csv and --plot are checked first: a bad path must not cost minutes of measuring, then a traceback."""
    (tmp_path / "file").write_text("x")
    for args in (["--csv", str(tmp_path / "missing" / "b.csv")], ["--plot", str(tmp_path / "file")]):
        assert main(["bench", *args]) == 1
        assert "linexport: error:" in capsys.readouterr().err


def test_mcs_shows_its_independent_coordinates(capsys):
    """The coordinates MCS chose are its states: printed as 'independent:' (not for RCS, whose states are q)."""
    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=2", "--method", "all")
    assert code == 0
    mcs, rcs = out.split("MCS:", 1)[1].split("RCS:", 1)
    assert "\n     independent: phi\n" in mcs and "independent:" not in rcs
    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=2", "--method", "mcs", "--json")
    assert json.loads(out)["results"][0]["states"] == ["phi"]


FIVEBAR = '''
from linexport import multibody as mb


def build(angles: int = 0):
    """A five-bar: two cranks from the ground, two coupler rods, a spring from their joint C up to G."""
    b = mb.Planar("fivebar")
    k = b.parameter("k", 20.0, "spring stiffness [N/m]", positive=True)
    A, E, G = b.ground("A", (0, 0)), b.ground("E", (2, 0)), b.ground("G", (1, 3))
    B, C, D = b.point("B", (0, 1)), b.point("C", (1, 1.5)), b.point("D", (2, 1))
    for name, (p, q) in {"r1": (A, B), "r2": (B, C), "r3": (C, D), "r4": (D, E)}.items():
        b.rod(name, p, q, mass=1.0)
    if angles:
        b.angle_coordinate("th1", A, B)
        b.angle_coordinate("th2", E, D)
    b.spring("s", C, G, k=k, l0=1.0)
    b.force(C, (b.input("F"), 0.0))
    b.output("height", b.position(C)[1])
    b.gravity((0, -9.81))
    return b.build()
'''


@pytest.fixture
def fivebar(tmp_path):
    path = tmp_path / "fivebar.py"
    path.write_text(FIVEBAR)
    return f"{path}:build"


def test_structural_options_of_a_function_model_are_reported(capsys, tmp_path, fivebar):
    """A function's int keyword argument (-p angles=1) is in the header, the JSON and the export's metadata."""
    code, out, _ = run(capsys, "linearize", fivebar, "-p", "angles=1", "--method", "mcs")
    assert code == 0 and out.splitlines()[0] == "fivebar  angles=1 k=20"
    assert "     independent: th1, th2\n" in out  # the joint angles, declared last, are MCS's choice
    code, out, _ = run(capsys, "linearize", fivebar, "--method", "mcs", "--json")
    doc = json.loads(out)
    assert doc["structure"] == {"angles": 0} and doc["parameters"] == {"angles": 0, "k": 20.0}
    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=3", "--method", "rcs", "--json")
    assert json.loads(out)["structure"] == {"N": 3}  # a gallery model's, as before
    code, out, _ = run(capsys, "export", fivebar, "-p", "angles=1", "-o", str(tmp_path / "p.npz"))
    assert code == 0
    meta = __import__("linexport").load(tmp_path / "p.npz").linexport_metadata
    assert meta["parameters"]["angles"] == 1


def test_mcs_keeps_its_choice_across_parameter_values(capsys, fivebar):
    """Threshold pivoting in declared order: the five-bar's choice does not follow the spring's stiffness (it
    went B_x, D_x / C_y, D_x with plain pivoted QR)."""
    chosen = set()
    for k in ("1", "5", "10"):
        code, out, _ = run(capsys, "linearize", fivebar, "-p", f"k={k}", "--method", "mcs", "--json")
        assert code == 0
        chosen.add(tuple(json.loads(out)["results"][0]["states"]))
    assert chosen == {("C_y", "D_y")}


def test_negative_values_are_values(capsys):
    """--bracket -0.5:3 is not an option (argparse said 'expected one argument'); --bracket=-0.5:3 still works."""
    from linexport.cli import _negative_values

    assert _negative_values(["critical", "m", "--bracket", "-0.5:3", "-p", "k=-1"]) == \
        ["critical", "m", "--bracket=-0.5:3", "-p", "k=-1"]
    assert _negative_values(["x", "--sigma", "-20j", "--", "--a", "-1"]) == ["x", "--sigma=-20j", "--", "--a", "-1"]
    values = []
    for bracket in (["--bracket", "-0.5:3"], ["--bracket=-0.5:3"]):
        code, out, err = run(capsys, "critical", "ziegler", "--param", "P", *bracket, "--json")
        assert code == 0 and err == ""
        values.append(json.loads(out)["value"])
    assert values[0] == values[1] == pytest.approx(1.4655357142857, abs=1e-10)
    code, out, _ = run(capsys, "linearize", "fourbar", "--method", "rcs", "--eigs", "1", "--sigma", "-1.5j")
    assert code == 0 and "RCS:" in out


def test_critical_speaks_rad_per_s_and_the_verdicts(capsys):
    """One unit: the library's rad/s (the CLI said Hz), and the same stability words as everywhere."""
    import linexport as lx
    from linexport.models import ziegler

    code, out, _ = run(capsys, "critical", "ziegler", "--param", "P", "--bracket", "0.5:3")
    cp = lx.critical(ziegler.build(), "P", (0.5, 3.0))
    assert code == 0 and "Hz" not in out
    assert f"flutter at {cp.frequency:.6g} rad/s; stable below, unstable above)" in out
    # the value to the digits its uncertainty allows (linexport.display), the uncertainty beside it
    assert f"critical P = {lx.format_value(cp.value, cp.uncertainty, significant=15)} (± {cp.uncertainty:.0e};" in out
    assert 0 < cp.uncertainty < 1e-9 and abs(cp.value - (3.5 - 2**0.5)) > 0.5  # the damped load, far from undamped
    assert (cp.below, cp.above) == ("stable", "unstable")
    code, out, _ = run(capsys, "critical", "ziegler", "--param", "P", "--bracket", "0.5:3", "--json")
    doc = json.loads(out)
    assert doc["frequency"] == pytest.approx(cp.frequency) and (doc["below"], doc["above"]) == ("stable", "unstable")


def test_one_stability_wording(capsys):
    """linearize (text and JSON) and sweep say stable / marginally stable / unstable, nothing else."""
    from linexport.stability import KINDS

    code, out, _ = run(capsys, "linearize", "fourbar", "-p", "N=1", "-p", "k=0", "-p", "gx=9.81", "-p", "gy=0",
                       "--method", "mcs", "--json")
    (res,) = json.loads(out)["results"]
    assert res["stability"] == "unstable" and res["stability_text"].startswith("unstable (eigenvalue +4.42945")
    code, out, _ = run(capsys, "sweep", "fourbar", "-p", "N=2", "--sweep", "c=0,1", "--json")
    kinds = {row["stability"] for row in json.loads(out)}
    assert kinds == {"marginally stable", "stable"} and kinds <= set(KINDS)
    code, out, _ = run(capsys, "sweep", "fourbar", "-p", "N=2", "--sweep", "c=0,1")
    assert "stable at 1, marginally stable at 1, unstable at 0 of 2 points" in out


def test_nonlinear_fmu_of_andrews_says_its_formulation(capsys, tmp_path):
    """`export andrews --nonlinear`: the index-1 ODE (no penalty equilibrium), said as a note, and the
    model's own stop time; --formulation penalty is refused with linexport's error."""
    from fmpy import read_model_description

    out = tmp_path / "andrews.fmu"
    code, stdout, err = run(capsys, "export", "andrews", "--nonlinear", "-o", str(out))
    assert code == 0 and stdout.strip() == str(out)
    assert "linexport: note: nonlinear FMU of 'andrews': the index-1 Baumgarte ODE" in err
    assert float(read_model_description(str(out)).defaultExperiment.stopTime) == 0.03
    code, _, err = run(capsys, "export", "andrews", "--nonlinear", "--formulation", "penalty",
                       "-o", str(tmp_path / "p.fmu"))
    assert code == 1 and "penalty equilibrium" in err and not (tmp_path / "p.fmu").exists()
