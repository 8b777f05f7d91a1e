"""Sweep throughput (``linexport bench --sweeps``): points per second serially, in 2 processes and on Dask.

The sweeps of the issues that asked for them: the four-bar (N = 1, damped, MCS, every eigenvalue, error
bounds) over 10,000 stiffness values on its leaning branch; the four-bar N = 5 likewise without error bounds
and over 3,000 with them; and the
flexible pendulum (n_p = 50, MCS, 8 modes, with bounds) over 200 values of Young's modulus.  Each runs with every executor; the table gives the wall time,
points per second, the time inside equilibrium + linearization per point, and the rest per point (the
sweep's own overhead: continuation, tracking, the table, and for the parallel executors start-up and
transfer).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from ..stability import KINDS
from ..version import __version__
from .grid import grid
from .sweep import sweep

__all__ = ["measure", "format_throughput", "measure_map", "format_map"]

CASES = {
    "fourbar1_bounds": dict(model="fourbar", build={"N": 1}, params={"c": 1.0}, axis=("k", 15.0, 60.0), eigs="all",
                            bounds=True),
    "fourbar": dict(model="fourbar", build={"N": 5}, params={"c": 1.0}, axis=("k", 15.0, 60.0), eigs="all",
                    bounds=False),
    "fourbar_bounds": dict(model="fourbar", build={"N": 5}, params={"c": 1.0}, axis=("k", 15.0, 60.0),
                           eigs="all", bounds=True),
    "flexible_pendulum": dict(model="flexible_pendulum", build={"n_p": 50}, params={}, axis=("E", 5e7, 2e8),
                              eigs=8, bounds=True),
}


#: Each case first sweeps this many points serially, untimed in the rates (``warmup_s``): the compiled
#: functions' first use in the process; the parallel executors' workers pay theirs inside their time.
WARMUP_POINTS = 50


def measure(points: dict | None = None, executors=("serial", "processes", "dask"), workers: int = 2,
            progress: bool = False) -> dict:
    """Run the sweeps and return their timings (a JSON-ready dict).  ``points``: case -> number of points
    (default: 10,000 four-bar N = 1 with bounds, 10,000 and 3,000 N = 5 without and with them, 200 pendulum)."""
    from .. import models

    points = points or {"fourbar1_bounds": 10_000, "fourbar": 10_000, "fourbar_bounds": 3000, "flexible_pendulum": 200}
    rows = []
    for case, count in points.items():
        spec = CASES[case]
        mech = models.build(spec["model"], **spec["build"]).with_parameters(**spec["params"])
        name, lo, hi = spec["axis"]
        g = grid(**{name: np.linspace(lo, hi, count)})
        # the compiled functions' first use (CasADi maps, the reverse-mode gradient) in this process, apart
        warm = time.perf_counter()
        sweep(mech, grid(**{name: np.linspace(lo, hi, WARMUP_POINTS)}), "mcs", eigs=spec["eigs"],
              bounds=spec["bounds"])
        warm = time.perf_counter() - warm
        reference = None
        for executor in executors:
            t0 = time.perf_counter()
            res = sweep(mech, g, "mcs", eigs=spec["eigs"], executor=executor, workers=workers,
                        model=(spec["model"], spec["build"]), bounds=spec["bounds"], progress=progress)
            wall = time.perf_counter() - t0
            t = res.table
            inside = t.groupby("point")[["seconds_equilibrium", "seconds_linearize"]].first().sum().sum()
            same = None
            if reference is None:
                reference = t["eigenvalue"].to_numpy()
            else:
                same = bool(np.array_equal(reference, t["eigenvalue"].to_numpy()))
            rows.append({"case": case, "bounds": spec["bounds"], "points": count, "executor": executor,
                         "workers": 1 if executor == "serial" else workers, "warmup_s": warm,
                         "seconds": wall, "points_per_second": count / wall,
                         "inside_ms_per_point": 1e3 * inside / count,
                         "overhead_ms_per_point": 1e3 * (wall - inside / (1 if executor == "serial" else workers)) / count,
                         "failed": int(t["point"][t["error"].notna()].nunique()), "identical_to_serial": same})
    return {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
            "linexport": __version__, "date": time.strftime("%Y-%m-%d"), "rows": rows}


def format_throughput(res: dict) -> str:
    """The measurements as a markdown table."""
    lines = [f"sweep throughput ({res['machine']}, linexport {res['linexport']}, {res['date']}; each case after a "
             f"{WARMUP_POINTS}-point warm-up sweep, whose seconds are the last column)", "",
             "| sweep | bounds | points | executor | wall s | points/s | in equilibrium + linearize, ms/point | "
             "other, ms/point | failed | same as serial | warm-up s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        same = "—" if r["identical_to_serial"] is None else ("bitwise" if r["identical_to_serial"] else "NO")
        lines.append(f"| {r['case']} | {'yes' if r['bounds'] else 'no'} | {r['points']} | {r['executor']} ({r['workers']}) | {r['seconds']:.1f} | "
                     f"{r['points_per_second']:.0f} | {r['inside_ms_per_point']:.2f} | {r['overhead_ms_per_point']:.2f} | "
                     f"{r['failed']} | {same} | {r.get('warmup_s', float('nan')):.2f} |")
    return "\n".join(lines)


#: The stability map of ``linexport bench --map``: the four-bar N = 1 over stiffness × damping.
MAP_AXES = (("k", 15.0, 60.0), ("c", 0.0, 2.0))


def measure_map(per_axis: int = 1000, workers: int = 2, plot: str | None = None, progress: bool = False) -> dict:
    """The (k, c) stability map of the four-bar N = 1 (MCS, every eigenvalue, error bounds, continuation and
    mode tracking): ``per_axis``² points on a Dask ``LocalCluster`` of ``workers`` single-threaded workers,
    timed from the call to the table; with ``plot`` a directory, its map (:func:`.plots.plot_stability_map`)
    written there as ``stability_map_fourbar.png``."""
    from .. import models

    mech = models.build("fourbar", N=1)
    (kx, k0, k1), (cx, c0, c1) = MAP_AXES
    g = grid(**{kx: np.linspace(k0, k1, per_axis), cx: np.linspace(c0, c1, per_axis)})
    t0 = time.perf_counter()
    res = sweep(mech, g, "mcs", eigs="all", bounds=True, executor="dask", workers=workers,
                model=("fourbar", {"N": 1}), progress=progress)
    wall = time.perf_counter() - t0
    t = res.table
    worst = t["stability"].map({k: i for i, k in enumerate(KINDS)}).groupby(t["point"]).max().dropna()
    kinds = worst.astype(int).map(dict(enumerate(KINDS)))  # each point's verdict: its worst mode's kind
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
           "linexport": __version__, "date": time.strftime("%Y-%m-%d"), "points": len(g), "workers": workers,
           "seconds": wall, "points_per_second": len(g) / wall, "chunks": res.chunks,
           "failed": int(t["point"][t["error"].notna()].nunique()),
           "verdicts": {k: int(v) for k, v in kinds.value_counts().items()}}
    if plot is not None:
        from .plots import plot_stability_map

        fig = plot_stability_map(res, kx, cx)
        fig.axes[0].set_title(f"four-bar N = 1: {len(g):,} points, MCS with error bounds, {wall:.0f} s on Dask "
                              f"({workers} workers)", fontsize=9)
        path = os.path.join(plot, "stability_map_fourbar.png")
        fig.savefig(path, dpi=110, bbox_inches="tight")
        out["plot"] = path
    return out


def format_map(res: dict) -> str:
    """The stability map's measurement as one line of text."""
    verdicts = ", ".join(f"{v:,} {k}" for k, v in res["verdicts"].items())
    return (f"stability map ({res['machine']}, linexport {res['linexport']}, {res['date']}): {res['points']:,} "
            f"points on Dask ({res['workers']} workers) in {res['seconds']:.1f} s = {res['points_per_second']:,.0f} "
            f"points/s; {res['failed']} failed; verdicts: {verdicts}")
