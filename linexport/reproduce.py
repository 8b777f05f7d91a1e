"""Reproduction of the paper's tables, side by side with linexport's results.

The reference values below are transcribed from Gonzalez, Masarati, Cuadrado
& Naya (2017), Tables 1 and 2 and Section 5.1.  :func:`reproduce` recomputes
each entry and flags every printed value that our result does not round to;
the one known inconsistent entry (Table 1, φ0 at N = 15) is explained by the
residual acceleration of the linkage at the printed angle.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from .equilibrium import operating_point, penalty_equilibrium, static_equilibrium
from .linearize import METHODS, UCSOptions, linearize

__all__ = ["PAPER_TABLE1", "PAPER_TABLE2", "PAPER_SINGULAR", "reproduce", "format_report", "time_linearize"]

#: Table 1: N -> (n, φ0 [rad], Im s1 [rad/s], elapsed ms (MCS, RCS, UCS)).
PAPER_TABLE1 = {
    1: (5, 2.2343, 2.1477, (0.115, 0.108, 0.185)),
    5: (13, 1.8922, 1.5455, (0.188, 0.356, 0.548)),
    10: (23, 1.8454, 1.4352, (0.313, 0.954, 1.684)),
    15: (33, 1.8230, 1.3955, (0.556, 1.872, 3.612)),
    20: (43, 1.8217, 1.3750, (0.752, 4.517, 6.152)),
}
#: Table 2 (c = 1 N s/m): N -> (Re s1, Im s1).
PAPER_TABLE2 = {
    1: (-0.2424, 2.1340),
    5: (-0.2350, 1.5276),
    10: (-0.2325, 1.4162),
    15: (-0.2316, 1.3761),
    20: (-0.2312, 1.3554),
}
#: Section 5.1, singular case (k = 0, gravity along +x, N = 1): Im of the two double eigenvalues.
PAPER_SINGULAR = (3.4310, 4.4294)

_MCS = {"independent": ("phi",)}  # the paper's choice of independent coordinate


def _agrees(ours: float, printed: float, decimals: int = 4) -> bool:
    return abs(round(ours, decimals) - printed) <= 0.5 * 10.0**-decimals + 1e-12


def time_linearize(mech, op, method: str, repeats: int, **options) -> float:
    """Median wall time [s] of ``linearize`` (terms + eigen-solution), equilibrium excluded.

    For UCS the penalty equilibrium is computed once beforehand, as the
    paper's times exclude the equilibrium computation.
    """
    if method == "ucs":
        opts = UCSOptions(**options)
        xi, _, omega = opts.diagonals(mech.m)
        op = penalty_equilibrium(mech, op, xi, omega)
    samples = []
    for _ in range(repeats + 1):  # the first call builds and caches the CasADi functions
        t0 = time.perf_counter()
        linearize(mech, op, method, **options)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples[1:])


def _first(lin) -> complex:
    s = lin.eigenvalues()
    return s[np.argmax(s.imag)] if np.any(s.imag > 0) else s[0]


def reproduce(repeats: int = 21) -> dict:
    """Recompute Tables 1 and 2 and the singular case; returns a JSON-ready dict."""
    from models import fourbar

    table1, table2 = [], []
    for N, (n, phi0, s1, paper_ms) in PAPER_TABLE1.items():
        mech = fourbar.build(N=N)
        op = static_equilibrium(mech)
        lins = {meth: linearize(mech, op, meth, **(_MCS if meth == "mcs" else {})) for meth in METHODS}
        s = {meth: _first(lin) for meth, lin in lins.items()}
        ours_phi = float(op.q[mech.index("phi")])
        row = {
            "N": N, "n": mech.n, "paper_n": n,
            "phi0": ours_phi, "paper_phi0": phi0, "phi0_agrees": _agrees(ours_phi, phi0),
            "s1": {meth: [v.real, v.imag] for meth, v in s.items()}, "paper_s1": s1,
            "s1_agrees": all(_agrees(v.imag, s1) for meth, v in s.items() if meth != "ucs"),
            "ucs_error": abs(s["ucs"] - s["mcs"]),
            "mcs_rcs_relative": abs(s["rcs"] - s["mcs"]) / abs(s["mcs"]),
            "ms": {meth: 1e3 * time_linearize(mech, op, meth, repeats, **(_MCS if meth == "mcs" else {}))
                   for meth in METHODS},
            "paper_ms": dict(zip(METHODS, paper_ms)),
        }
        if not row["phi0_agrees"]:
            # at the printed angle the linkage is not in equilibrium: it accelerates
            q = fourbar.configuration(N, phi0)
            acc = operating_point(mech, q).qdd[mech.index("phi")]
            row["flag"] = (
                f"printed phi0 = {phi0:.4f} is inconsistent: at that angle the linkage is not in equilibrium "
                f"(phi'' = {acc:+.4f} rad/s^2 from rest); the equilibrium is phi0 = {ours_phi:.4f}, at which "
                f"s1 = {s['mcs'].imag:.4f}i agrees with the printed s1 = {s1:.4f}i of the same row"
            )
        table1.append(row)
    for N, (re, im) in PAPER_TABLE2.items():
        mech = fourbar.build(N=N, c=1.0)
        op = static_equilibrium(mech)
        s = {meth: _first(linearize(mech, op, meth, **(_MCS if meth == "mcs" else {}))) for meth in METHODS}
        table2.append({
            "N": N, "s1": {meth: [v.real, v.imag] for meth, v in s.items()}, "paper_s1": [re, im],
            "agrees": all(_agrees(v.real, re) and _agrees(v.imag, im) for v in s.values()),
            "ucs_error": abs(s["ucs"] - s["mcs"]),
        })
    mech = fourbar.build(N=1, k=0.0, gx=9.81, gy=0.0, phi_guess=0.0)
    op = static_equilibrium(mech)
    singular = {"phi0": float(op.q[mech.index("phi")]), "constraint_rank": op.constraint_rank, "m": mech.m,
                "paper": list(PAPER_SINGULAR), "methods": {}}
    for meth in METHODS:
        lin = linearize(mech, op, meth, **(_MCS if meth == "mcs" else {}))
        pos = sorted(v.imag for v in lin.eigenvalues() if v.imag > 0)
        singular["methods"][meth] = {
            "dof": lin.dof, "states": list(lin.states), "imag": pos, "notes": list(lin.notes),
            "agrees": len(pos) == 2 and all(_agrees(a, b) for a, b in zip(pos, PAPER_SINGULAR)),
        }
    return {"table1": table1, "table2": table2, "singular": singular}


def format_report(res: dict) -> str:
    """Human-readable tables of :func:`reproduce`'s result."""
    out = ["Table 1 - N-loop four-bar: phi0, s1 (MCS/RCS/UCS) and elapsed time per method (ms)",
           f"{'N':>3} {'n':>3} {'phi0 paper':>10} {'ours':>7}  {'s1 paper':>9} {'MCS':>8} {'RCS':>8} "
           f"{'|UCS-MCS|':>9}   {'MCS ms':>13} {'RCS ms':>13} {'UCS ms':>13}"]
    for r in res["table1"]:
        mark = " " if r["phi0_agrees"] else "!"
        t = "  ".join(f"{r['ms'][k]:5.3f}({r['paper_ms'][k]:5.3f})" for k in METHODS)
        out.append(f"{r['N']:>3} {r['n']:>3} {r['paper_phi0']:>10.4f} {r['phi0']:>7.4f}{mark} "
                   f"{r['paper_s1']:>8.4f}i {r['s1']['mcs'][1]:>7.4f}i {r['s1']['rcs'][1]:>7.4f}i "
                   f"{r['ucs_error']:>9.1e}   {t}")
    out.append("   (times: ours, paper's in parentheses; '!' marks a printed value ours does not round to)")
    for r in res["table1"]:
        if "flag" in r:
            out.append(f"   ! Table 1, N = {r['N']}: {r['flag']}")
    out += ["", "Table 2 - damped four-bar (c = 1 N s/m): s1",
            f"{'N':>3} {'paper':>18} {'MCS':>18} {'RCS':>18} {'UCS':>18} {'|UCS-MCS|':>9}"]
    for r in res["table2"]:
        cells = [f"{a:+.4f}{b:+.4f}i" for a, b in [r["paper_s1"]] + [r["s1"][k] for k in METHODS]]
        out.append(f"{r['N']:>3} " + " ".join(f"{c:>18}" for c in cells) + f" {r['ucs_error']:>9.1e}"
                   + ("" if r["agrees"] else "  !"))
    sg = res["singular"]
    out += ["", f"Singular case (Section 5.1: k = 0, gravity +x, N = 1): phi0 = {sg['phi0']:.4f}, "
                f"rank Phi_q = {sg['constraint_rank']} of {sg['m']}",
            f"   paper: +-{sg['paper'][0]:.4f}i, +-{sg['paper'][1]:.4f}i"]
    for meth, r in sg["methods"].items():
        vals = ", ".join(f"+-{v:.4f}i" for v in r["imag"])
        out.append(f"   {meth.upper()}: {vals}  (dof {r['dof']}, states {', '.join(r['states'])})"
                   + ("" if r["agrees"] else "  !"))
        for note in r["notes"]:
            out.append(f"        note: {note}")
    return "\n".join(out)
