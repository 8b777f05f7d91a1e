"""A scripted stability study: when do the springs hold the four-bar upright?

With the springs at their natural length the upright configuration phi = pi/2
is an equilibrium for every stiffness k; it is stable only above a critical
stiffness.  On linexport's study API this script

1. sweeps k over the upright equilibrium (``lx.sweep``: continued equilibria,
   modes tracked by their shapes) and checks MCS against RCS,
2. finds the critical stiffness with ``lx.critical`` (Newton with the exact
   eigenvalue sensitivity through the equilibrium) and compares it with the
   closed form k_c = g m (3N + 1) / (N l) (V''(pi/2) = 0 for the
   parallelogram linkage),
3. follows the leaning equilibrium (the paper's Table 2 configuration at
   k = 25 N/m) by a sweep from k = 25 down to 13 N/m.  Below about
   g m (3N+1) / (2 sqrt(2) N) (11.1 N/m for N = 5) it does not exist: the
   springs cannot stop the linkage from folding flat (a sweep further down
   marks the point where Newton jumps to the upright branch).

The same CasADi graph serves every k.  Saves a plot (the tracked modes on the
upright branch and the root locus of both).

Run:  python examples/stability_fourbar.py [--out DIR] [--N 5]
"""

import argparse
import math
import pathlib

import numpy as np

import linexport as lx
from linexport.models import fourbar


def study(N=5, c=1.0, k_values=np.linspace(10.0, 60.0, 26)):
    base = fourbar.build(N=N, c=c)
    upright_q = fourbar.configuration(N, math.pi / 2)
    up = lx.sweep(base, lx.grid(k=k_values), "mcs", guess=upright_q, independent=("phi",))
    check = lx.sweep(base, lx.grid(k=k_values), "rcs", guess=upright_q)
    for (_, a), (_, b) in zip(up.table.groupby("point"), check.table.groupby("point")):
        s_mcs, s_rcs = a["eigenvalue"].to_numpy(), b["eigenvalue"].to_numpy()
        assert all(np.min(np.abs(s_rcs - z)) <= 1e-9 * max(1.0, abs(z)) for z in s_mcs)
    crit = lx.critical(base, "k", (k_values[0], k_values[-1]), guess=upright_q)
    lean = lx.sweep(base, lx.grid(k=np.linspace(25.0, 13.0, 7)), "mcs", coordinates=("phi",))
    rows = []
    for _, point in lean.table[lean.table["imag"] > 0].groupby("point"):
        rows.append((float(point["k"].iloc[0]), float(point["phi"].iloc[0]), complex(point["eigenvalue"].iloc[0])))
    return {"N": N, "upright": up, "leaning_sweep": lean, "critical": crit, "k_critical": crit.value,
            "k_critical_closed_form": 9.81 * 1.0 * (3 * N + 1) / (N * 1.0), "leaning": sorted(rows)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="directory for the plot")
    ap.add_argument("--N", type=int, default=5)
    args = ap.parse_args(argv)
    res = study(N=args.N)
    print(f"critical stiffness: {res['k_critical']:.10f} N/m (closed form {res['k_critical_closed_form']:.10f}; "
          f"{res['critical'].kind}, {res['critical'].iterations} Newton steps)")
    print("leaning equilibrium:  k   phi0     s1")
    for k, phi0, s1 in res["leaning"]:
        print(f"                 {k:6.2f} {phi0:7.4f} {s1.real:+.4f}{s1.imag:+.4f}i")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    table = res["upright"].table
    for mode in sorted(table["mode"].unique()):
        rows = table[table["mode"] == mode].sort_values("k")
        ax1.plot(rows["k"], rows["real"], "-", lw=1.5, label=f"Re s, mode {mode}")
        ax1.plot(rows["k"], rows["imag"], ":", lw=1.5, label=f"Im s, mode {mode}")
    ax1.axvline(res["k_critical"], color="k", ls="--", label=f"k_c = {res['k_critical']:.3f} N/m (lx.critical)")
    ax1.axhline(0, color="grey", lw=0.5)
    ax1.set_xlabel("spring stiffness k [N/m]")
    ax1.set_ylabel("eigenvalue [1/s]")
    ax1.set_title(f"{args.N}-loop four-bar, upright equilibrium (c = 1 N s/m)")
    ax1.legend(fontsize=7)
    lx.study.plot_root_locus(res["upright"], "k", ax=ax2)
    ax2.set_title("root locus of the upright branch, coloured by k")
    fig.tight_layout()
    out = pathlib.Path(args.out) / "stability_fourbar.png"
    fig.savefig(out, dpi=120)
    print(f"saved {out}")
    return res


if __name__ == "__main__":
    main()
