"""Reproduction of the paper's tables, side by side with linexport's results.

The reference values below are transcribed from Gonzalez, Masarati, Cuadrado
& Naya (2017), Tables 1–5 and Section 5.1.  :func:`reproduce` recomputes
each entry and flags every printed value that our result does not round to;
the one known inconsistent entry (Table 1, φ0 at N = 15) is explained by the
residual acceleration of the linkage at the printed angle.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from .equilibrium import operating_point, static_equilibrium
from .linearize import METHODS, linearize
from .progress import progress_bar

__all__ = ["PAPER_TABLE1", "PAPER_TABLE2", "PAPER_SINGULAR", "PAPER_TABLE3", "PAPER_TABLE4", "PAPER_TABLE5",
           "reproduce", "format_report", "time_linearize"]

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
#: Table 3: first four eigenvalues of the flexible double pendulum, n_p = 50 (imaginary parts).
PAPER_TABLE3 = (1.3357, 3.5244, 9.4175, 22.4054)
#: Table 4: elapsed times (s) of the flexible pendulum, n_p -> (MCS, RCS, UCS).
PAPER_TABLE4 = {10: (0.015, 0.020, 0.019), 25: (0.185, 0.176, 0.170), 50: (1.338, 1.229, 1.219),
                75: (6.411, 5.800, 5.388), 100: (17.940, 16.072, 14.228)}
#: Table 5: max |Re| and |Im| differences to MCS of the first four eigenvalues, n_p -> (RCS re, UCS re, RCS im, UCS im).
PAPER_TABLE5 = {10: (7.6e-11, 1.4e-4, 6.7e-11, 3.6e-5), 25: (4.0e-9, 1.4e-4, 3.9e-9, 3.6e-5),
                50: (5.6e-8, 1.4e-4, 8.2e-9, 3.6e-5), 75: (9.6e-8, 1.4e-4, 9.9e-7, 3.7e-5),
                100: (1.5e-7, 1.4e-4, 2.5e-6, 3.8e-5)}
#: Section 5.2: penalty parameters of the pendulum runs.
PENDULUM_UCS = {"alpha": 1e7, "xi": 1.0, "omega": 10.0}

#: The methods without a penalty error (UCS is within 1e-6 of them, not to the printed digits).
EXACT_METHODS = ("mcs", "rcs")
#: The paper's options per method for the four-bar: MCS with phi as the independent coordinate.
FOURBAR_OPTIONS = {"mcs": {"independent": ("phi",)}, "rcs": {}, "ucs": {"alpha": 1e6}}
#: And for the flexible pendulum (Section 5.2).
PENDULUM_OPTIONS = {"mcs": {}, "rcs": {}, "ucs": PENDULUM_UCS}


def _agrees(ours: float, printed: float, decimals: int = 4) -> bool:
    return abs(round(ours, decimals) - printed) <= 0.5 * 10.0**-decimals + 1e-12


def time_linearize(mech, op, method: str, repeats: int, eigs="all", **options) -> float:
    """Median wall time [s] of ``linearize`` (terms + eigen-solution), equilibrium excluded.

    The point each method linearizes about is computed once beforehand (for
    UCS its penalty equilibrium), as the paper's times exclude the
    equilibrium computation; error bounds are not computed (the paper has none).
    """
    op = linearize(mech, op, method, eigs=None, **options).operating_point
    samples = []
    for _ in range(repeats + 1):  # the first call builds and caches the CasADi functions
        t0 = time.perf_counter()
        linearize(mech, op, method, eigs=eigs, bounds=False, **options)  # the paper timed no error bounds
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples[1:])


def _first(lin) -> complex:
    s = lin.eigenvalues()
    return s[np.argmax(s.imag)] if np.any(s.imag > 0) else s[0]


def reproduce(repeats: int = 21, show_progress: bool = False) -> dict:
    """Recompute Tables 1–5 and the singular case; returns a JSON-ready dict.

    ``show_progress`` draws a progress bar on stderr (the command line does on a terminal).
    """
    from .models import fourbar

    bar = progress_bar(len(PAPER_TABLE1) + len(PAPER_TABLE2) + 1 + len(PAPER_TABLE4), "reproduce", show_progress)
    table1, table2 = [], []
    for N, (n, phi0, s1, paper_ms) in PAPER_TABLE1.items():
        bar.set_postfix_str(f"Table 1, N = {N}")
        mech = fourbar.build(N=N)
        op = static_equilibrium(mech)
        lins = {meth: linearize(mech, op, meth, bounds=False, **FOURBAR_OPTIONS[meth]) for meth in METHODS}
        s = {meth: _first(lin) for meth, lin in lins.items()}
        ours_phi = float(op.q[mech.index("phi")])
        row = {
            "N": N, "n": mech.n, "paper_n": n,
            "phi0": ours_phi, "paper_phi0": phi0, "phi0_agrees": _agrees(ours_phi, phi0),
            "s1": {meth: [v.real, v.imag] for meth, v in s.items()}, "paper_s1": s1,
            "s1_agrees": all(_agrees(s[meth].imag, s1) for meth in EXACT_METHODS),
            "ucs_error": abs(s["ucs"] - s["mcs"]),
            "mcs_rcs_relative": abs(s["rcs"] - s["mcs"]) / abs(s["mcs"]),
            "ms": {meth: 1e3 * time_linearize(mech, op, meth, repeats, **FOURBAR_OPTIONS[meth])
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
        bar.update()
    for N, (re, im) in PAPER_TABLE2.items():
        bar.set_postfix_str(f"Table 2, N = {N}")
        mech = fourbar.build(N=N, c=1.0)
        op = static_equilibrium(mech)
        s = {meth: _first(linearize(mech, op, meth, bounds=False, **FOURBAR_OPTIONS[meth])) for meth in METHODS}
        table2.append({
            "N": N, "s1": {meth: [v.real, v.imag] for meth, v in s.items()}, "paper_s1": [re, im],
            "agrees": all(_agrees(v.real, re) and _agrees(v.imag, im) for v in s.values()),
            "ucs_error": abs(s["ucs"] - s["mcs"]),
        })
        bar.update()
    bar.set_postfix_str("singular case")
    mech = fourbar.build(N=1, k=0.0, gx=9.81, gy=0.0, phi_guess=0.0)
    op = static_equilibrium(mech)
    singular = {"phi0": float(op.q[mech.index("phi")]), "constraint_rank": op.constraint_rank, "m": mech.m,
                "paper": list(PAPER_SINGULAR), "methods": {}}
    for meth in METHODS:
        lin = linearize(mech, op, meth, bounds=False, **FOURBAR_OPTIONS[meth])
        pos = sorted(v.imag for v in lin.eigenvalues() if v.imag > 0)
        singular["methods"][meth] = {
            "dof": lin.dof, "states": list(lin.states), "imag": pos, "notes": [n.as_dict() for n in lin.notes],
            "agrees": len(pos) == 2 and all(_agrees(a, b) for a, b in zip(pos, PAPER_SINGULAR)),
        }
    bar.update()
    try:
        return {"table1": table1, "table2": table2, "singular": singular, **pendulum(max(3, repeats // 4), bar)}
    finally:
        bar.close()


def _upper(s, count=4):
    s = s[s.imag > 0]
    return s[np.argsort(s.imag)][:count]


def pendulum(repeats: int = 5, bar=None) -> dict:
    """Tables 3, 4 and 5: the flexible double pendulum, four lowest modes (``eigs=4``)."""
    from .models import flexible_pendulum

    rows = []
    table3 = None
    for n_p in PAPER_TABLE4:
        if bar is not None:
            bar.set_postfix_str(f"Tables 3-5, n_p = {n_p}")
        mech = flexible_pendulum.build(n_p=n_p)
        op = static_equilibrium(mech)
        opts = PENDULUM_OPTIONS
        s = {meth: _upper(linearize(mech, op, meth, eigs=4, bounds=False, **opts[meth]).eigenvalues()) for meth in METHODS}
        if n_p == 50:
            table3 = {"s": [v.imag for v in s["mcs"]], "paper": list(PAPER_TABLE3),
                      "agrees": all(_agrees(v.imag, ref) for v, ref in zip(s["mcs"], PAPER_TABLE3))}
        err = {meth: [float(np.max(np.abs(s[meth].real - s["mcs"].real))),
                      float(np.max(np.abs(s[meth].imag - s["mcs"].imag)))] for meth in ("rcs", "ucs")}
        rows.append({"n_p": n_p, "n": mech.n,
                     "s": {meth: [[v.real, v.imag] for v in vals] for meth, vals in s.items()},
                     "seconds": {meth: time_linearize(mech, op, meth, repeats, eigs=4, **opts[meth]) for meth in METHODS},
                     "paper_seconds": dict(zip(METHODS, PAPER_TABLE4[n_p])),
                     "error": err, "paper_error": dict(zip(("rcs_re", "ucs_re", "rcs_im", "ucs_im"), PAPER_TABLE5[n_p]))})
        if bar is not None:
            bar.update()
    return {"table3": table3, "table4_5": rows}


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
                   f"{r['ucs_error']:>9.0e}   {t}")
    out.append("   (times: ours, paper's in parentheses; '!' marks a printed value ours does not round to; |UCS-MCS|:"
               " one digit, as the penalty equilibrium's rounding floor moves the second)")
    for r in res["table1"]:
        if "flag" in r:
            out.append(f"   ! Table 1, N = {r['N']}: {r['flag']}")
    out += ["", "Table 2 - damped four-bar (c = 1 N s/m): s1",
            f"{'N':>3} {'paper':>18} {'MCS':>18} {'RCS':>18} {'UCS':>18} {'|UCS-MCS|':>9}"]
    for r in res["table2"]:
        cells = [f"{a:+.4f}{b:+.4f}i" for a, b in [r["paper_s1"]] + [r["s1"][k] for k in METHODS]]
        out.append(f"{r['N']:>3} " + " ".join(f"{c:>18}" for c in cells) + f" {r['ucs_error']:>9.0e}"
                   + ("" if r["agrees"] else "  !"))
    sg = res["singular"]
    out += ["", f"Singular case (Section 5.1: k = 0, gravity +x, N = 1): phi0 = {round(sg['phi0'], 12) + 0.0:.4f}, "
                f"rank Phi_q = {sg['constraint_rank']} of {sg['m']}",
            f"   paper: +-{sg['paper'][0]:.4f}i, +-{sg['paper'][1]:.4f}i"]
    for meth, r in sg["methods"].items():
        vals = ", ".join(f"+-{v:.4f}i" for v in r["imag"])
        out.append(f"   {meth.upper()}: {vals}  (dof {r['dof']}, states {', '.join(r['states'])})"
                   + ("" if r["agrees"] else "  !"))
        for note in r["notes"]:
            out.append(f"        note: {note['message']}")
    t3 = res["table3"]
    out += ["", "Table 3 - flexible double pendulum, n_p = 50: first four eigenvalues (MCS)",
            "   paper: " + "  ".join(f"+-{v:.4f}i" for v in t3["paper"]),
            "   ours:  " + "  ".join(f"+-{v:.4f}i" for v in t3["s"]) + ("" if t3["agrees"] else "  !"),
            "", "Tables 4 and 5 - flexible pendulum: time (s) for the four lowest modes, ours (paper's), and max",
            "   differences to MCS of the first four eigenvalues, ours (paper's); UCS alpha = 1e7, xi = 1, omega = 10",
            f"{'n_p':>4} {'n':>4} {'MCS s':>15} {'RCS s':>15} {'UCS s':>15}   {'RCS dRe':>17} {'RCS dIm':>17} "
            f"{'UCS dRe':>17} {'UCS dIm':>17}"]
    for r in res["table4_5"]:
        t = " ".join(f"{r['seconds'][k]:6.3f}({r['paper_seconds'][k]:6.3f})" for k in METHODS)
        pe = r["paper_error"]
        e = (f"{r['error']['rcs'][0]:7.1e}({pe['rcs_re']:7.1e}) {r['error']['rcs'][1]:7.1e}({pe['rcs_im']:7.1e}) "
             f"{r['error']['ucs'][0]:7.1e}({pe['ucs_re']:7.1e}) {r['error']['ucs'][1]:7.1e}({pe['ucs_im']:7.1e})")
        out.append(f"{r['n_p']:>4} {r['n']:>4} {t}   {e}")
    return "\n".join(out)
