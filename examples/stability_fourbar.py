"""A scripted stability study: when do the springs hold the four-bar upright?

With the springs at their natural length the upright configuration phi = pi/2
is an equilibrium for every stiffness k; it is stable only above a critical
stiffness.  This script

1. follows the upright equilibrium over k and records its eigenvalues (MCS,
   checked against RCS),
2. finds the critical stiffness by bisection on the sign of the largest real
   part, and compares it with the closed form k_c = g m (3N + 1) / (N l)
   (V''(pi/2) = 0 for the parallelogram linkage),
3. follows the leaning equilibrium (the paper's Table 2 configuration at
   k = 25 N/m) by continuation down to k = 13 N/m.  Below about
   g m (3N+1) / (2 sqrt(2) N) (11.1 N/m for N = 5) it does not exist: the
   springs cannot stop the linkage from folding flat, and
   ``static_equilibrium`` says so with a ConvergenceError.

The same CasADi graph serves every k (``with_parameters``).  Saves a plot.

Run:  python examples/stability_fourbar.py [--out DIR] [--N 5]
"""

import argparse
import math
import pathlib

import numpy as np

import linexport as lx
from linexport.models import fourbar


def spectrum(mech, op):
    s = lx.linearize(mech, op, "mcs", independent=("phi",)).eigenvalues()
    assert np.allclose(s, lx.linearize(mech, op, "rcs").eigenvalues(), rtol=1e-9, atol=1e-9)
    return s


def upright(base, k, N):
    mech = base.with_parameters(k=k)
    op = lx.static_equilibrium(mech, fourbar.configuration(N, math.pi / 2))
    return mech, op


def critical_stiffness(base, N, lo, hi, tol=1e-8):
    """Bisection on max Re(s) of the upright equilibrium."""
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if np.max(spectrum(*upright(base, mid, N)).real) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def study(N=5, c=1.0, k_values=np.linspace(10.0, 60.0, 26)):
    base = fourbar.build(N=N, c=c)
    up = [(k, spectrum(*upright(base, k, N))) for k in k_values]
    k_c = critical_stiffness(base, N, k_values[0], k_values[-1])
    lean, guess = [], None
    for k in np.linspace(25.0, 13.0, 7):  # continuation from the paper's k downwards
        mech = base.with_parameters(k=k)
        op = lx.static_equilibrium(mech, guess)
        guess = op.q
        s = spectrum(mech, op)
        lean.append((k, op.q[mech.index("phi")], s[np.argmax(s.imag)]))
    return {"N": N, "upright": up, "k_critical": k_c,
            "k_critical_closed_form": 9.81 * 1.0 * (3 * N + 1) / (N * 1.0), "leaning": lean[::-1]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="directory for the plot")
    ap.add_argument("--N", type=int, default=5)
    args = ap.parse_args(argv)
    res = study(N=args.N)
    print(f"critical stiffness: {res['k_critical']:.6f} N/m (closed form {res['k_critical_closed_form']:.6f})")
    print("leaning equilibrium:  k   phi0     s1")
    for k, phi0, s1 in res["leaning"]:
        print(f"                 {k:6.2f} {phi0:7.4f} {s1.real:+.4f}{s1.imag:+.4f}i")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.array([row[0] for row in res["upright"]])
    re = np.array([np.max(row[1].real) for row in res["upright"]])
    im = np.array([np.max(row[1].imag) for row in res["upright"]])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    ax1.plot(k, re, "o-", label="max Re s")
    ax1.plot(k, im, "s-", label="max Im s")
    ax1.axvline(res["k_critical"], color="k", ls="--", label=f"k_c = {res['k_critical']:.2f} N/m")
    ax1.axhline(0, color="grey", lw=0.5)
    ax1.set_xlabel("spring stiffness k [N/m]")
    ax1.set_ylabel("eigenvalue [1/s]")
    ax1.set_title(f"{args.N}-loop four-bar, upright equilibrium (c = 1 N s/m)")
    ax1.legend()
    lk = [row[0] for row in res["leaning"]]
    ax2.plot(lk, [row[1] for row in res["leaning"]], "o-")
    ax2.set_xlabel("spring stiffness k [N/m]")
    ax2.set_ylabel("phi0 [rad]")
    ax2.set_title("leaning equilibrium (stable branch)")
    fig.tight_layout()
    out = pathlib.Path(args.out) / "stability_fourbar.png"
    fig.savefig(out, dpi=120)
    print(f"saved {out}")
    return res


if __name__ == "__main__":
    main()
