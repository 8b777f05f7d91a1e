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
        (["linearize", "fourbar", "-p", "N=0"], "N must be an integer in 1..20000"),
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


def test_installed_command_exit_status():
    proc = subprocess.run([sys.executable, "-m", "linexport.cli", "linearize", "fourbar", "-p", "N=-1"],
                          capture_output=True, text=True)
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
    assert "unstable equilibrium (eigenvalue +4.42945+0i has a positive real part)" in out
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
    assert code == 1 and "--nonlinear exports the penalty ODE of Eq. 12, the UCS equations" in err
    code, _, err = run(capsys, "export", "fourbar", "--nonlinear", "-O", "independent=phi",
                       "-o", str(tmp_path / "a.fmu"))
    assert code == 1 and "penalty options alpha, xi, omega" in err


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
