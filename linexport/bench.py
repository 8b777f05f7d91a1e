"""Benchmarks: run time against error for the three methods, side by side in one run.

``linexport bench`` times ``linearize`` (derivative terms + eigen-solution,
equilibrium excluded, as in the paper's Table 1) for the four-bar at the
paper's N, with OpenBLAS at its default thread count and limited to one
thread (threadpoolctl), and reports each method's eigenvalue error against
MCS.  Medians of ``repeats`` runs after one warm-up call; the machine is
shared and noisy, so compare ratios measured in the same run.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from .equilibrium import static_equilibrium
from .linearize import METHODS, linearize
from .reproduce import PAPER_TABLE1, time_linearize

__all__ = ["bench", "format_bench", "machine"]

_MCS = {"independent": ("phi",)}


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    blas = [f"{i.get('internal_api')} {i.get('version')} ({i.get('num_threads')} threads)" for i in threadpool_info()]
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "blas": blas,
            "date": time.strftime("%Y-%m-%d")}


def bench(repeats: int = 21) -> dict:
    """Time and error of every method on the four-bar of Table 1."""
    from models import fourbar

    rows = []
    for N in PAPER_TABLE1:
        mech = fourbar.build(N=N)
        op = static_equilibrium(mech)
        ref = linearize(mech, op, "mcs", **_MCS).eigenvalues()
        row = {"N": N, "n": mech.n, "ms": {}, "ms_1thread": {}, "error": {}}
        for meth in METHODS:
            opts = _MCS if meth == "mcs" else {}
            row["ms"][meth] = 1e3 * time_linearize(mech, op, meth, repeats, **opts)
            with threadpool_limits(1):
                row["ms_1thread"][meth] = 1e3 * time_linearize(mech, op, meth, repeats, **opts)
            s = linearize(mech, op, meth, **opts).eigenvalues()
            row["error"][meth] = float(np.max(np.abs(s - ref)))
        t0 = time.perf_counter()
        fourbar.build(N=N)
        row["build_ms"] = 1e3 * (time.perf_counter() - t0)
        row["equilibrium_ms"] = 1e3 * op.seconds
        row["paper_ms"] = dict(zip(METHODS, PAPER_TABLE1[N][3]))
        rows.append(row)
    return {"machine": machine(), "repeats": repeats, "fourbar": rows}


def format_bench(res: dict) -> str:
    """Text tables of :func:`bench`'s result."""
    m = res["machine"]
    out = [f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, {'; '.join(m['blas'])}, {m['date']}",
           f"four-bar, linearize + eigenvalues (median of {res['repeats']}, ms): "
           "default BLAS threads / 1 thread / paper (MATLAB, i7-4790K)",
           f"{'N':>3} {'n':>3}  " + "  ".join(f"{k.upper():^22}" for k in METHODS)
           + f"  {'|RCS-MCS|':>9} {'|UCS-MCS|':>9} {'build':>7} {'equil.':>7}"]
    for r in res["fourbar"]:
        cells = "  ".join(f"{r['ms'][k]:6.3f} /{r['ms_1thread'][k]:6.3f} /{r['paper_ms'][k]:6.3f}" for k in METHODS)
        out.append(f"{r['N']:>3} {r['n']:>3}  {cells}  {r['error']['rcs']:9.1e} {r['error']['ucs']:9.1e} "
                   f"{r['build_ms']:7.1f} {r['equilibrium_ms']:7.2f}")
    return "\n".join(out)
