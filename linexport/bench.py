"""Benchmarks: run time against error, linexport's methods and the peers in one run, and scaling in n.

``linexport bench`` measures, on this machine and in one run (the machine is shared and noisy: compare
medians and ratios measured together) the time against error, where one default call's time goes
(:func:`profile_call`) and the scaling:

1. **Time against error** on the four-bar at the paper's sizes: every method × eigen path × relevant
   option (MCS's symmetric solver and QZ, RCS's QZ and shift-invert, UCS over α), and the peers of
   :mod:`linexport.peers` where installed (python-control's finite differences over step sizes and two
   penalties, SymPy's Lagrangian linearizer, Exudyn's eigen-analysis).  Time: the median of ``repeats``
   calls of ``linearize`` without error bounds (terms + eigen-solution, equilibrium excluded, as the
   paper's Table 1), with default BLAS threads and with one (threadpoolctl).  Error: the largest
   distance of a reported physical eigenvalue to the closed form (mpmath,
   :mod:`linexport.models.fourbar_closed_form`), relative to |s|; for linexport also its error bound.
2. **Scaling**, each size in a fresh process (for its peak memory): the four-bar up to N = 1000
   (10,000 with ``large``), whole physical spectrum, and the flexible pendulum's 8 lowest modes up to
   n_p = 2000 (5000 with ``large``), with error bounds; build, equilibrium and each method, and the
   log–log slopes of time against n.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from .display import format_value
from .equilibrium import static_equilibrium
from .errors import LinexportError
from .linearize import METHODS, linearize
from .peers import FD_STEPS, SYMPY_MAX, available_peers, control_fd
from .progress import progress_bar

__all__ = ["bench", "format_bench", "plot_bench", "write_csv", "machine", "profile_call", "scaling_case", "CASES",
           "FOURBAR_SIZES", "PROFILE_GROUPS"]

#: The paper's Table 1 sizes, with its MATLAB times (ms) of MCS, RCS, UCS (i7-4790K).
FOURBAR_SIZES = {1: (0.115, 0.108, 0.185), 5: (0.188, 0.356, 0.548), 10: (0.313, 0.954, 1.684),
                 20: (0.752, 4.517, 6.152)}
#: linexport's cases: name -> (method, linearize options).
CASES = {
    "MCS": ("mcs", {}),
    "MCS qz": ("mcs", {"solver": "qz"}),
    "RCS": ("rcs", {}),
    "RCS shift-invert": ("rcs", {"solver": "shift-invert"}),
    "UCS": ("ucs", {}),
    "UCS a=1e4": ("ucs", {"alpha": 1e4}),
    "UCS a=1e8": ("ucs", {"alpha": 1e8}),
}
SCALING_FOURBAR = (10, 100, 1000)
SCALING_FOURBAR_LARGE = (10000, 100000)
SCALING_PENDULUM = (50, 500, 2000)
SCALING_PENDULUM_LARGE = (5000, 10000)
#: The truss boom's sizes, bays x rows x elements per member (n = 840 … 102,300), its 10 lowest modes.
SCALING_TRUSS = ("10x2x2", "20x4x4")
SCALING_TRUSS_LARGE = ("50x10x5", "50x10x20")
#: MCS is skipped on the truss boom where n · dof exceeds this (its projection R is dense for a lattice of loops: 32,550 × 22,800
#: for the truss boom at 50 x 10 x 5, its error bounds' |R|ᵀ|K||R| past 600 s); the four-bar's R is 1 column.
MCS_DENSE_MAX = 5e8
#: The slopes of the large sizes are fitted from this many coordinates up (the issue's n ≈ 10³).
SLOPE_FROM_N = 800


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


def _median_time(fun, repeats: int) -> float:
    fun()  # the first call builds and caches the compiled functions
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fun()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _paired_medians(first, second, repeats: int) -> tuple[float, float]:
    """Medians of two calls timed alternately (the machine's load falls on both alike: their ratio holds)."""
    first(), second()
    a, b = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        first()
        t1 = time.perf_counter()
        second()
        a.append(t1 - t0)
        b.append(time.perf_counter() - t1)
    return statistics.median(a), statistics.median(b)


def _error(s: np.ndarray, exact: np.ndarray) -> float:
    """Largest distance of an exact eigenvalue to the nearest reported one, relative to |s| (a reported
    spectrum missing an eigenvalue, or with a spurious one nearer, is charged its distance)."""
    s = np.asarray(s, dtype=complex)
    if s.size == 0:
        return float("inf")
    return float(max(np.min(np.abs(s - e)) / abs(e) for e in exact))


def _linexport_rows(N: int, repeats: int) -> list[dict]:
    from .models import fourbar
    from .models.fourbar_closed_form import fourbar as closed_form

    mech = fourbar.build(N=N)
    op = static_equilibrium(mech)
    exact = closed_form(N)[1]
    rows = []
    for name, (meth, opts) in CASES.items():
        point = linearize(mech, op, meth, eigs=None, **{k: v for k, v in opts.items() if k != "solver"})
        point = point.operating_point  # UCS: its penalty equilibrium, computed once (excluded, as the paper)

        def run(point=point, meth=meth, opts=opts):
            return linearize(mech, point, meth, bounds=False, **opts)

        def bounded(point=point, meth=meth, opts=opts):
            return linearize(mech, point, meth, **opts)

        try:
            bare, with_bounds = _paired_medians(run, bounded, repeats)
            ms, ms_bounded = 1e3 * bare, 1e3 * with_bounds
            with threadpool_limits(1):
                ms1 = 1e3 * _median_time(run, repeats)
            lin = linearize(mech, point, meth, bounds=True, **opts)
        except LinexportError as exc:
            rows.append({"N": N, "case": name, "kind": "linexport", "error_message": str(exc)})
            continue
        bound = float(np.max(lin.eigenvalue_bounds / np.abs(lin.eigenvalues())))
        rows.append({"N": N, "case": name, "kind": "linexport", "solver": lin.spectrum.solver, "ms": ms,
                     "ms_1thread": ms1, "ms_bounded": ms_bounded, "error": _error(lin.eigenvalues(), exact), "bound": bound,
                     "paper_ms": FOURBAR_SIZES[N][METHODS.index(meth)] if name in ("MCS", "RCS", "UCS") else None})
    rows.append(_batched_row(N, max(1, min(repeats, 5))))
    return rows


#: The batched row of ``linexport bench``: this many stiffnesses from the paper's k = 25 up to 60.
BATCH_POINTS = 1000


def _batched_row(N: int, repeats: int) -> dict:
    """MCS by :func:`linexport.linearize_batch` over :data:`BATCH_POINTS` stiffnesses (equilibria excluded, as
    in the paper's Table 1): the time per point without and with error bounds (median of ``repeats``
    alternating runs), the error and bound at the paper's k = 25 (the first point)."""
    from .linearize import linearize_batch
    from .models import fourbar
    from .models.fourbar_closed_form import fourbar as closed_form

    base = fourbar.build(N=N)
    mechs = [base.with_parameters(k=float(k)) for k in np.linspace(25.0, 60.0, BATCH_POINTS)]
    ops, guess = [], None
    for m in mechs:  # the branch, continued
        ops.append(static_equilibrium(m, guess))
        guess = ops[-1].q
    bare, bounded = _paired_medians(lambda: linearize_batch(mechs, ops, bounds=False),
                                    lambda: linearize_batch(mechs, ops), repeats)
    lins = linearize_batch(mechs, ops)
    first = lins[0]
    return {"N": N, "case": f"MCS batched (per point of {BATCH_POINTS:,})", "kind": "linexport",
            "solver": first.spectrum.solver, "ms": 1e3 * bare / BATCH_POINTS, "ms_1thread": None,
            "ms_bounded": 1e3 * bounded / BATCH_POINTS,
            "error": _error(first.eigenvalues(), closed_form(N)[1]),
            "bound": float(np.max(first.eigenvalue_bounds / np.abs(first.eigenvalues()))),
            "batched": sum(lin.times.get("batched", 0.0) for lin in lins), "paper_ms": FOURBAR_SIZES[N][0]}


def _peer_rows(N: int, repeats: int, peers: tuple[str, ...]) -> list[dict]:
    from .models import fourbar
    from .models.fourbar_closed_form import fourbar as closed_form

    mech = fourbar.build(N=N)
    exact = closed_form(N)[1]
    rows = []

    def add(name, result):
        rows.append({"N": N, "case": name, "kind": "peer", "ms": 1e3 * result.seconds, "ms_1thread": None,
                     "error": _error(result.eigenvalues, exact), "bound": None, "detail": result.detail})

    if "control" in peers:
        for alpha in (1e4, "auto"):
            for eps in FD_STEPS:
                add(f"control FD eps={eps:g} a={alpha if alpha == 'auto' else f'{alpha:g}'}",
                    control_fd(mech, eps, repeats=repeats, alpha=alpha))
    if "sympy" in peers and N <= SYMPY_MAX:
        from .peers import sympy_fourbar

        add("SymPy Lagrange", sympy_fourbar(N))
    if "exudyn" in peers:
        from .peers import exudyn_fourbar

        add("Exudyn eigen", exudyn_fourbar(N, repeats=repeats))
    return rows


#: Where one call's time goes (:func:`profile_call`, in every ``linexport bench`` run): cProfile's own time
#: per function, grouped by where the function lives, the first match.
PROFILE_GROUPS = (
    ("scipy.sparse", ("scipy/sparse",)),
    ("scipy's Python (scipy.linalg)", ("scipy/",)),
    ("threadpoolctl", ("threadpoolctl",)),
    ("numpy's Python and ufuncs", ("numpy/", "numpy.")),
    ("CasADi (the compiled terms)", ("casadi",)),
    ("linexport's own Python", ("linexport/",)),
)


def profile_call(N: int, method: str, bounds: bool, calls: int = 300) -> dict:
    """Shares of one ``linearize`` call of the four-bar (the equilibrium excluded), from cProfile's own time
    of ``calls`` calls grouped by :data:`PROFILE_GROUPS` ("LAPACK, C built-ins, other": the rest), scaled to the
    unprofiled median of as many calls timed beside them (ms)."""
    import cProfile
    import pstats

    from .models import fourbar

    mech = fourbar.build(N=N)
    op = static_equilibrium(mech)
    point = linearize(mech, op, method, eigs=None).operating_point

    def run():
        return linearize(mech, point, method, bounds=bounds)

    median = _median_time(run, calls)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(calls):
        run()
    prof.disable()
    shares = {name: 0.0 for name, _ in PROFILE_GROUPS}
    shares["LAPACK, C built-ins, other"] = 0.0
    for (path, _, function), (_, _, own, _, _) in pstats.Stats(prof).stats.items():
        where = f"{path} {function}"  # a built-in's path is "~": its name says whose it is
        group = next((name for name, keys in PROFILE_GROUPS if any(k in where for k in keys)),
                     "LAPACK, C built-ins, other")
        shares[group] += own
    total = sum(shares.values()) or 1.0
    return {"N": N, "method": method, "bounds": bounds, "ms": 1e3 * median,
            "shares_ms": {k: 1e3 * median * v / total for k, v in shares.items()}}


def scaling_case(model: str, size: int) -> dict:
    """One size, meant to run in a fresh process (its peak memory is reported): build, equilibrium, and
    each method with error bounds (four-bar: whole physical spectrum; pendulum: 8 lowest modes; truss boom,
    ``size`` "bays x rows x elements": 10 lowest modes, MCS and UCS skipped where they do not apply)."""
    from .models import flexible_pendulum, fourbar, truss_boom

    t0 = time.perf_counter()
    if model == "truss_boom":  # size: "bays x rows x elements"
        mech = truss_boom.build(*(int(x) for x in str(size).split("x")))
    else:
        mech = fourbar.build(N=int(size)) if model == "fourbar" else flexible_pendulum.build(n_p=int(size))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    op = static_equilibrium(mech)  # includes compiling the derivative functions on first use
    out = {"model": model, "size": size, "n": mech.n, "build_s": build, "equilibrium_s": time.perf_counter() - t0,
           "methods": {}}
    eigs = {"fourbar": "all", "flexible_pendulum": 8, "truss_boom": 10}[model]
    for meth in METHODS:
        if model == "truss_boom" and meth == "ucs":  # UCS's 2m penalty eigenvalues at -omega lie nearer the
            # shift (0) than the boom's lowest mode (12 rad/s): shift-invert must pass all 2m of them first
            out["methods"][meth] = {"error_message": f"skipped: its {2 * mech.m} penalty eigenvalues near -omega "
                                    "precede the modes at the shift", "seconds": None}
            continue
        if model == "truss_boom" and meth == "mcs" and mech.n * (mech.n - mech.m) > MCS_DENSE_MAX:
            out["methods"][meth] = {"error_message": f"skipped: its velocity projection R ({mech.n} x "
                                    f"{mech.n - mech.m}) is dense for this model", "seconds": None}
            continue
        t0 = time.perf_counter()
        try:
            lin = linearize(mech, op, meth, eigs=eigs, bounds=True)
        except LinexportError as exc:
            out["methods"][meth] = {"error_message": str(exc), "seconds": time.perf_counter() - t0}
            continue
        s = lin.eigenvalues()
        out["methods"][meth] = {"seconds": time.perf_counter() - t0, "solver": lin.spectrum.solver,
                                "s1": float(abs(s[np.argmin(np.abs(s))])),
                                "bound_s1": float(lin.eigenvalue_bounds[np.argmin(np.abs(s))]),
                                # per mode: the accuracy floor of fine meshes (upper half-plane, ascending)
                                "modes": [[float(abs(x)), float(b)] for x, b in zip(s, lin.eigenvalue_bounds)
                                          if x.imag >= 0],
                                "times": dict(lin.times)}
    out["peak_rss_mb"] = _peak_rss_mb()
    return out


def _peak_rss_mb() -> float:
    """This process's peak resident memory: Linux's VmHWM (getrusage's ru_maxrss survives the exec of a
    fresh process and reports its parent's peak where that was larger), else ru_maxrss."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _slope(ns, ts) -> float | None:
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


def bench(repeats: int = 21, large: bool = False, peers: bool = True, show_progress: bool = False,
          fourbar_sizes=tuple(FOURBAR_SIZES), scaling=None, case_timeout: float = 900.0,
          profile_calls: int = 300) -> dict:
    """Time against error on the four-bar (linexport and the peers), and the scaling in n.

    ``peers``: all installed peers (True), none (False) or those named.  ``fourbar_sizes``: the N of the
    time-against-error part (the paper's by default); ``scaling``: the
    (model, size) pairs of the scaling part (default: the module's lists, with ``large`` the largest too),
    each in a fresh process given ``case_timeout`` seconds (a case that fails or times out is reported in
    ``scaling_failed``, the others stand).
    ``show_progress`` draws a progress bar on stderr (the command line does on a terminal).
    ``profile_calls``: the calls of :func:`profile_call` per method (the default, bounded call at the
    smallest N; 0: no profile).
    """
    found = (available_peers() if peers else ()) if isinstance(peers, bool) else \
        tuple(p for p in available_peers() if p in peers)
    if scaling is None:
        sizes = [("fourbar", N) for N in SCALING_FOURBAR + (SCALING_FOURBAR_LARGE if large else ())]
        sizes += [("flexible_pendulum", n) for n in SCALING_PENDULUM + (SCALING_PENDULUM_LARGE if large else ())]
        sizes += [("truss_boom", n) for n in SCALING_TRUSS + (SCALING_TRUSS_LARGE if large else ())]
    else:
        sizes = list(scaling)
    bar = progress_bar(2 * len(fourbar_sizes) + len(sizes) + 1, "bench", show_progress)
    rows = []
    for N in fourbar_sizes:
        bar.set_postfix_str(f"four-bar N = {N}, linexport")
        rows += _linexport_rows(N, repeats)
        bar.update()
        bar.set_postfix_str(f"four-bar N = {N}, peers")
        rows += _peer_rows(N, max(1, min(repeats, 5)), found)
        bar.update()
    bar.set_postfix_str("profile")
    profile = [profile_call(min(fourbar_sizes), meth, True, profile_calls) for meth in METHODS] \
        if profile_calls else []
    bar.update()
    scaling, failed = [], []
    for model, size in sizes:
        bar.set_postfix_str(f"{model} {size}")
        try:
            # a neutral working directory: `python -m` puts it first on sys.path, and a source checkout there
            # would shadow the installed package (whose gallery the checkout's linexport/ does not hold)
            proc = subprocess.run([sys.executable, "-m", "linexport.bench", model, str(size)], capture_output=True,
                                  text=True, timeout=case_timeout, cwd=tempfile.gettempdir())
        except subprocess.TimeoutExpired:
            failed.append({"model": model, "size": size, "reason": f"no answer in {case_timeout:g} s"})
        else:
            if proc.returncode == 0:
                scaling.append(json.loads(proc.stdout))
            else:  # a case that fails is reported, the others stand
                last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
                why = f"killed by signal {-proc.returncode} (out of memory?)" if proc.returncode < 0 else last
                failed.append({"model": model, "size": size, "reason": why})
        bar.update()
    bar.close()
    slopes, slopes_large = {}, {}
    for model in ("fourbar", "flexible_pendulum", "truss_boom"):
        for out, low in ((slopes, 0), (slopes_large, SLOPE_FROM_N)):
            cases = [c for c in scaling if c["model"] == model and c["n"] >= low]
            ns = [c["n"] for c in cases]
            out[model] = {"build": _slope(ns, [c["build_s"] for c in cases]),
                          "equilibrium": _slope(ns, [c["equilibrium_s"] for c in cases]),
                          **{m: _slope(ns, [c["methods"][m].get("seconds", np.nan) if "solver" in c["methods"][m]
                                            else np.nan for c in cases]) for m in METHODS}}
    return {"machine": machine(), "repeats": repeats, "peers": list(found), "accuracy": rows, "profile": profile,
            "scaling": scaling, "scaling_failed": failed, "slopes": slopes, "slopes_large": slopes_large}


def _fmt(x, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def format_bench(res: dict) -> str:
    """Text tables of :func:`bench`'s result."""
    m = res["machine"]
    out = [f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, {'; '.join(m['blas'])}, {m['date']}",
           f"peers found: {', '.join(res['peers']) or 'none'}", "",
           f"four-bar: time (median of {res['repeats']}, ms; without bounds at default BLAS threads / one thread, "
           "and the default call, with bounds, timed alternately with the first) against the error of the "
           "physical eigenvalues (relative, vs the closed form) and linexport's error bound",
           f"{'N':>3}  {'case':<30} {'solver':<13} {'ms':>8} {'1 thread':>8} {'bounded':>8} {'paper':>7} "
           f"{'error':>8} {'bound':>8}"]
    for r in res["accuracy"]:
        if "error_message" in r:
            out.append(f"{r['N']:>3}  {r['case']:<30} failed: {r['error_message']}")
            continue
        out.append(f"{r['N']:>3}  {r['case']:<30} {r.get('solver', r['kind']):<13} {r['ms']:8.3f} "
                   f"{_fmt(r['ms_1thread'], '8.3f'):>8} {_fmt(r.get('ms_bounded'), '8.3f'):>8} "
                   f"{_fmt(r.get('paper_ms'), '7.3f'):>7} {r['error']:8.1e} {_fmt(r['bound'], '8.1e'):>8}")
    if res.get("profile"):
        prof = res["profile"]
        out += ["", f"where one default (bounded) call's time goes, four-bar N = {prof[0]['N']} (cProfile's own time "
                    "by module, scaled to the unprofiled median), ms:",
                f"{'':<30}" + "".join(f"{p['method'].upper() + ' ' + format(p['ms'], '.3f'):>14}" for p in prof)]
        for group in prof[0]["shares_ms"]:
            out.append(f"{group:<30}" + "".join(f"{p['shares_ms'][group]:14.3f}" for p in prof))
    out += ["", "scaling (each size in a fresh process; with error bounds; four-bar: whole physical spectrum, "
                "pendulum: 8 lowest modes, truss boom: 10), seconds:",
            f"{'model':<18} {'size':>8} {'n':>6} {'build':>7} {'equil.':>7} {'MCS':>7} {'RCS':>7} {'UCS':>7} "
            f"{'peak MB':>8}  s1 ± bound (MCS / RCS / UCS)"]
    for c in res["scaling"]:
        ms = c["methods"]
        cells = " ".join(f"{ms[k]['seconds']:7.3f}" if "solver" in ms[k] else
                         f"{'skipped' if str(ms[k].get('error_message', '')).startswith('skipped') else 'fail':>7}"
                         for k in METHODS)
        # s1 with the digits its bound supports, no more
        s1 = " / ".join(f"{format_value(ms[k]['s1'], ms[k]['bound_s1'], 10)}±{ms[k]['bound_s1']:.0e}"
                        if "solver" in ms[k] else "—" for k in METHODS)
        out.append(f"{c['model']:<18} {c['size']:>8} {c['n']:>6} {c['build_s']:7.3f} {c['equilibrium_s']:7.3f} "
                   f"{cells} {c['peak_rss_mb']:8.0f}  {s1}")
    for f in res.get("scaling_failed", []):
        out.append(f"{f['model']:<18} {f['size']:>6}  failed: {f['reason']}")
    for model, sl in res["slopes"].items():
        out.append(f"log-log slopes of time against n, {model}: "
                   + ", ".join(f"{k} {_fmt(v, '.2f')}" for k, v in sl.items()))
    for model, sl in res.get("slopes_large", {}).items():
        out.append(f"log-log slopes from n = {SLOPE_FROM_N}, {model}: "
                   + ", ".join(f"{k} {_fmt(v, '.2f')}" for k, v in sl.items()))
    return "\n".join(out)


def write_csv(res: dict, path) -> None:
    """The time-against-error rows of :func:`bench` as CSV (one row per N × case), written atomically."""
    import csv
    import io

    from .export.atomic import atomic_target

    fields = ["N", "case", "kind", "solver", "ms", "ms_1thread", "ms_bounded", "paper_ms", "error", "bound", "detail",
              "error_message"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    writer.writeheader()
    for row in res["accuracy"]:
        writer.writerow(row)
    with atomic_target(path) as fh:
        fh.write(buf.getvalue().encode())


def plot_bench(res: dict, directory) -> list[str]:
    """Two figures in ``directory``: ``bench_pareto.png`` (time against error per N, linexport's cases and
    the peers) and ``bench_scaling.png`` (log–log time against n with the fitted slopes).  Needs matplotlib."""
    import pathlib

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = pathlib.Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    rows = [r for r in res["accuracy"] if "error_message" not in r]
    sizes = sorted({r["N"] for r in rows})
    fig, axes = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 4), sharey=True, squeeze=False)
    floor = 1e-17
    for ax, N in zip(axes[0], sizes):
        for r in (r for r in rows if r["N"] == N):
            peer = r["kind"] == "peer"
            ax.scatter(r["ms"], max(r["error"], floor), marker="x" if peer else "o", s=36)
            ax.annotate(r["case"], (r["ms"], max(r["error"], floor)), fontsize=6, xytext=(3, 2),
                        textcoords="offset points")
        ax.set_xscale("log"), ax.set_yscale("log")
        ax.set_title(f"four-bar N = {N}"), ax.set_xlabel("time [ms]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("relative eigenvalue error (o linexport, x peers)")
    fig.suptitle(f"time against error, {res['machine']['date']}, {res['machine']['cpu']}", fontsize=8)
    fig.tight_layout()
    pareto = directory / "bench_pareto.png"
    fig.savefig(pareto, dpi=120)
    plt.close(fig)

    models = [mo for mo in ("fourbar", "flexible_pendulum", "truss_boom")
              if any(c["model"] == mo for c in res["scaling"])]
    fig, axes = plt.subplots(1, len(models), figsize=(5 * len(models), 4), squeeze=False)
    for ax, model in zip(axes[0], models):
        cases = [c for c in res["scaling"] if c["model"] == model]
        ns = [c["n"] for c in cases]
        series = {"build": [c["build_s"] for c in cases], "equilibrium": [c["equilibrium_s"] for c in cases]}
        for k in METHODS:
            series[k.upper()] = [c["methods"][k]["seconds"] if "solver" in c["methods"][k] else np.nan for c in cases]
        for name, ts in series.items():
            slope = res.get("slopes_large", res["slopes"])[model].get(name.lower())
            ax.loglog(ns, ts, "o-", label=f"{name} (slope from n = {SLOPE_FROM_N}: {_fmt(slope, '.2f')})")
        ax.set_title(model), ax.set_xlabel("n (coordinates)"), ax.set_ylabel("time [s]")
        ax.grid(True, which="both", alpha=0.3), ax.legend(fontsize=7)
    fig.tight_layout()
    scaling = directory / "bench_scaling.png"
    fig.savefig(scaling, dpi=120)
    plt.close(fig)
    return [str(pareto), str(scaling)]


if __name__ == "__main__":  # one scaling case, JSON on stdout (used by bench)
    print(json.dumps(scaling_case(sys.argv[1], sys.argv[2] if sys.argv[1] == "truss_boom" else int(sys.argv[2]))))
