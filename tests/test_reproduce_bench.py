"""The main job (`linexport reproduce`) and the benchmark report what the paper printed and what was measured.

Reference values are the paper's (transcribed in linexport.reproduce from Tables 1-5 and Section 5.1) and the
closed form of tests/closed_forms.py; the timings are only checked to be measured (positive), never bounded.
"""

import json

import numpy as np
import pytest

from closed_forms import fourbar as closed_form
from linexport.bench import bench, format_bench
from linexport.cli import main
from linexport.reproduce import PAPER_TABLE1, format_report, reproduce


@pytest.fixture(scope="module")
def report():
    return reproduce(repeats=1)


def test_tables_1_and_2(report):
    for row in report["table1"]:
        N = row["N"]
        assert row["n"] == row["paper_n"] == PAPER_TABLE1[N][0]
        assert abs(row["phi0"] - closed_form(N)[0]) < 1e-10
        assert row["phi0_agrees"] == (N != 15) and ("flag" in row) == (N == 15)  # the N = 15 misprint
        assert row["s1_agrees"] and row["mcs_rcs_relative"] < 1e-12 and row["ucs_error"] < 3e-6  # Section 5.1
        assert all(t > 0 for t in row["ms"].values())
    assert all(row["agrees"] and row["ucs_error"] < 3e-6 for row in report["table2"])


def test_singular_case(report):
    sg = report["singular"]
    assert abs(sg["phi0"]) < 1e-9 and sg["constraint_rank"] == sg["m"] - 1
    for meth, r in sg["methods"].items():
        assert r["agrees"] and r["dof"] == 2, meth
    assert "reselected-coordinates" in [n["kind"] for n in sg["methods"]["mcs"]["notes"]]


def test_tables_3_to_5(report):
    assert report["table3"]["agrees"]
    for row in report["table4_5"]:
        rcs_re, rcs_im = row["error"]["rcs"]
        ucs_re, ucs_im = row["error"]["ucs"]
        assert rcs_re < 1e-6 and rcs_im < 1e-6  # RCS = MCS but for the conditioning floor (README)
        pe = row["paper_error"]  # Table 5: the penalty error at alpha = 1e7, as printed to two digits
        assert ucs_re == pytest.approx(pe["ucs_re"], rel=0.1) and ucs_im == pytest.approx(pe["ucs_im"], rel=0.1)


def test_report_text(report):
    text = format_report(report)
    assert "Table 1" in text and "Tables 4 and 5" in text and "1.8296!" in text
    # a row that disagrees with the paper ends in "  !" (Tables 2, 3 and the singular case): none does
    assert not any(line.endswith("  !") for line in text.splitlines())


def test_bench_small(tmp_path):
    res = bench(repeats=1, fourbar_sizes=(1,), scaling=(("fourbar", 10), ("flexible_pendulum", 10)),
                peers=("control",), profile_calls=20)
    rows = {r["case"]: r for r in res["accuracy"]}
    # linexport's exact methods to rounding, UCS to its penalty error, each within its own bound
    for name in ("MCS", "MCS qz", "RCS", "RCS shift-invert"):
        assert rows[name]["error"] < 1e-14 and rows[name]["error"] <= rows[name]["bound"]
    assert 1e-9 < rows["UCS"]["error"] <= rows["UCS"]["bound"] < 1e-5
    assert rows["MCS"]["solver"] == "eigh" and rows["RCS shift-invert"]["solver"] == "shift-invert"
    # the finite-difference peer is measured in the same run, and is far less accurate
    fd = [r for r in res["accuracy"] if r["case"].startswith("control FD")]
    assert len(fd) == 6 and min(r["error"] for r in fd) > 1e3 * rows["MCS"]["error"]
    assert all(r["ms"] > 0 for r in res["accuracy"])
    pend = [c for c in res["scaling"] if c["model"] == "flexible_pendulum"][0]
    assert pend["n"] == 72 and pend["peak_rss_mb"] > 0
    modes = pend["methods"]["rcs"]["modes"]  # the accuracy floor per mode: 8 modes, each with its bound
    assert len(modes) == 8 and all(b > 0 for _, b in modes)
    s1 = [m["s1"] for m in pend["methods"].values()]
    np.testing.assert_allclose(s1, 1.3357, atol=5e-5)  # Table 3's s1 (n_p = 10 is coarser than 50)
    # the profile: each method's default call, its time shared out among the groups
    assert [p["method"] for p in res["profile"]] == ["mcs", "rcs", "ucs"]
    for p in res["profile"]:
        assert sum(p["shares_ms"].values()) == pytest.approx(p["ms"], rel=1e-9)
    text = format_bench(res)
    assert "machine:" in text and "control FD" in text and "scaling" in text and "where one default" in text
    pytest.importorskip("matplotlib")
    from linexport.bench import plot_bench

    from linexport.bench import write_csv

    write_csv(res, tmp_path / "bench.csv")
    lines = (tmp_path / "bench.csv").read_text().splitlines()
    assert lines[0].startswith("N,case,kind") and len(lines) == 1 + len(res["accuracy"])
    plot_bench(res, tmp_path)
    assert all((tmp_path / f).stat().st_size > 1000 for f in ("bench_pareto.png", "bench_scaling.png"))


def test_cli_reproduce_json(capsys, monkeypatch):
    import linexport.reproduce as rp

    monkeypatch.setattr(rp, "PAPER_TABLE4", {10: rp.PAPER_TABLE4[10]})  # one pendulum size keeps it short
    assert main(["reproduce", "--json", "--repeats", "1"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"table1", "table2", "singular", "table3", "table4_5"} <= set(doc)
