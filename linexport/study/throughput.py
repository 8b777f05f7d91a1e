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

from ..version import __version__
from .grid import grid
from .sweep import sweep

__all__ = ["measure", "format_throughput"]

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
            rows.append({"case": case, "bounds": spec["bounds"], "points": count, "executor": executor, "workers": 1 if executor == "serial" else workers,
                         "seconds": wall, "points_per_second": count / wall,
                         "inside_ms_per_point": 1e3 * inside / count,
                         "overhead_ms_per_point": 1e3 * (wall - inside / (1 if executor == "serial" else workers)) / count,
                         "failed": int(t["point"][t["error"].notna()].nunique()), "identical_to_serial": same})
    return {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
            "linexport": __version__, "date": time.strftime("%Y-%m-%d"), "rows": rows}


def format_throughput(res: dict) -> str:
    """The measurements as a markdown table."""
    lines = [f"sweep throughput ({res['machine']}, linexport {res['linexport']}, {res['date']})", "",
             "| sweep | bounds | points | executor | wall s | points/s | in equilibrium + linearize, ms/point | "
             "other, ms/point | failed | same as serial |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        same = "—" if r["identical_to_serial"] is None else ("bitwise" if r["identical_to_serial"] else "NO")
        lines.append(f"| {r['case']} | {'yes' if r['bounds'] else 'no'} | {r['points']} | {r['executor']} ({r['workers']}) | {r['seconds']:.1f} | "
                     f"{r['points_per_second']:.0f} | {r['inside_ms_per_point']:.2f} | {r['overhead_ms_per_point']:.2f} | "
                     f"{r['failed']} | {same} |")
    return "\n".join(lines)
