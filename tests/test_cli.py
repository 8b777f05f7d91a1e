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
        (["linearize", "fourbar", "-p", "N=0"], "N must be an integer in 1..2000"),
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
