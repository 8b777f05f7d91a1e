"""Benchmarks: run time against error for the three methods, side by side in one run.

``linexport bench`` times ``linearize`` (derivative terms + eigen-solution,
equilibrium excluded, as in the paper's Table 1) for the four-bar at the
paper's N, with OpenBLAS at its default thread count and limited to one
thread (threadpoolctl), and reports each method's eigenvalue error against
MCS.  Medians of ``repeats`` runs after one warm-up call; the machine is
shared and noisy, so compare ratios measured in the same run.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from .equilibrium import static_equilibrium
from .linearize import METHODS, linearize
from .errors import ConvergenceError
from .progress import progress_bar
from .reproduce import FOURBAR_OPTIONS, PAPER_TABLE1, PENDULUM_OPTIONS, time_linearize

__all__ = ["bench", "format_bench", "machine", "pendulum_case"]

PENDULUM_SIZES = (10, 25, 50, 75, 100, 500, 2000)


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


def pendulum_case(n_p: int, repeats: int = 3, modes: int = 8) -> dict:
    """One flexible-pendulum size, meant to run in a fresh process (its peak memory is reported)."""
    from .models import flexible_pendulum

    t0 = time.perf_counter()
    mech = flexible_pendulum.build(n_p=n_p)
    build = time.perf_counter() - t0
    op = static_equilibrium(mech)  # includes compiling the derivative functions on first use
    out = {"n_p": n_p, "n": mech.n, "build_s": build, "equilibrium_s": op.seconds, "methods": {}}
    for meth in METHODS:
        opts = PENDULUM_OPTIONS[meth]
        samples, lin = [], None
        for _ in range(repeats):
            t1 = time.perf_counter()
            lin = linearize(mech, op, meth, eigs=modes, bounds=False, **opts)
            samples.append(time.perf_counter() - t1)
        s = lin.eigenvalues()
        out["methods"][meth] = {"first_s": samples[0], "median_s": statistics.median(samples),
                                "times": dict(lin.times), "s1": abs(s[np.argmin(np.abs(s))].imag)}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def _blas_threads_dense(n_p: int = 25, repeats: int = 5) -> dict:
    """Dense QZ of the whole pendulum spectrum with default BLAS threads and with one thread."""
    from .models import flexible_pendulum

    mech = flexible_pendulum.build(n_p=n_p)
    op = static_equilibrium(mech)

    def run():
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            linearize(mech, op, "rcs", bounds=False)
            samples.append(time.perf_counter() - t0)
        return statistics.median(samples)

    default = run()
    with threadpool_limits(1):
        one = run()
    return {"n_p": n_p, "pencil": 2 * mech.n + mech.m, "default_s": default, "one_thread_s": one}


def bench(repeats: int = 21, pendulum_sizes=PENDULUM_SIZES, show_progress: bool = False) -> dict:
    """Time and error of every method on the four-bar of Table 1, and the flexible pendulum's scaling.

    ``show_progress`` draws a progress bar on stderr (the command line does on a terminal).
    """
    from .models import fourbar

    bar = progress_bar(len(PAPER_TABLE1) + len(pendulum_sizes) + 1, "bench", show_progress)
    rows = []
    for N in PAPER_TABLE1:
        bar.set_postfix_str(f"four-bar N = {N}")
        mech = fourbar.build(N=N)
        op = static_equilibrium(mech)
        ref = linearize(mech, op, "mcs", bounds=False, **FOURBAR_OPTIONS["mcs"]).eigenvalues()
        row = {"N": N, "n": mech.n, "ms": {}, "ms_1thread": {}, "error": {}}
        for meth in METHODS:
            opts = FOURBAR_OPTIONS[meth]
            row["ms"][meth] = 1e3 * time_linearize(mech, op, meth, repeats, **opts)
            with threadpool_limits(1):
                row["ms_1thread"][meth] = 1e3 * time_linearize(mech, op, meth, repeats, **opts)
            s = linearize(mech, op, meth, bounds=False, **opts).eigenvalues()
            row["error"][meth] = float(np.max(np.abs(s - ref)))
        t0 = time.perf_counter()
        fourbar.build(N=N)
        row["build_ms"] = 1e3 * (time.perf_counter() - t0)
        row["equilibrium_ms"] = 1e3 * op.seconds
        row["paper_ms"] = dict(zip(METHODS, PAPER_TABLE1[N][3]))
        rows.append(row)
        bar.update()
    pend = []
    for n_p in pendulum_sizes:  # each size in a fresh process, for its peak memory
        bar.set_postfix_str(f"pendulum n_p = {n_p}")
        proc = subprocess.run([sys.executable, "-m", "linexport.bench", str(n_p)], capture_output=True, text=True,
                              timeout=1800)
        if proc.returncode != 0:
            raise ConvergenceError(f"pendulum benchmark n_p={n_p} failed: {proc.stderr.strip().splitlines()[-1:]}")
        pend.append(json.loads(proc.stdout))
        bar.update()
    bar.set_postfix_str("BLAS threads")
    threads = _blas_threads_dense(repeats=max(1, min(5, repeats)))
    bar.close()
    return {"machine": machine(), "repeats": repeats, "fourbar": rows, "pendulum": pend, "blas_threads": threads}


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
    out += ["", "flexible pendulum, 8 lowest modes (eigs=8, sparse shift-invert), each size in a fresh process:",
            f"{'n_p':>5} {'n':>6} {'build s':>8} {'equil. s':>9} {'MCS s':>7} {'RCS s':>7} {'UCS s':>7} "
            f"{'peak MB':>8}  s1 (MCS / RCS / UCS)"]
    for r in res["pendulum"]:
        m = r["methods"]
        out.append(f"{r['n_p']:>5} {r['n']:>6} {r['build_s']:8.3f} {r['equilibrium_s']:9.3f} "
                   + " ".join(f"{m[k]['median_s']:7.3f}" for k in METHODS)
                   + f" {r['peak_rss_mb']:8.0f}  " + " / ".join(f"{m[k]['s1']:.7f}" for k in METHODS))
    b = res["blas_threads"]
    out.append(f"dense QZ of the whole RCS spectrum, n_p = {b['n_p']} (pencil {b['pencil']}): "
               f"{b['default_s']:.3f} s default threads, {b['one_thread_s']:.3f} s one thread")
    return "\n".join(out)


if __name__ == "__main__":  # one pendulum case, JSON on stdout (used by bench)
    print(json.dumps(pendulum_case(int(sys.argv[1]))))
