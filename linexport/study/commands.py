"""The ``sweep`` and ``critical`` commands of the command line (parsers and runners; see :mod:`linexport.cli`)."""

from __future__ import annotations

import io
import json
import sys

import numpy as np

from ..display import format_eigenvalue, format_value
from ..eigen import BOUND_ULPS
from ..errors import ParameterError
from ..export.atomic import check_writable, write_atomically
from ..progress import terminal
from ..stability import KINDS
from .critical import critical
from .grid import grid, parse_axis
from .sweep import EXECUTORS, sweep

__all__ = ["add_commands", "run_critical", "run_sweep"]


def _model_arguments(p, model_help: str, long: bool = True) -> None:
    p.add_argument("model", metavar="MODEL", help=model_help)
    p.add_argument(*(("-p", "--param") if long else ("-p",)), dest="param", action="append", metavar="NAME=VALUE",
                   help="model parameter or structural option, repeatable (see 'linexport models')")
    p.add_argument("--guess", action="append", metavar="COORD=VALUE",
                   help="equilibrium guess for a coordinate, repeatable (four-bar: phi places the whole linkage)")


def add_commands(sub, formatter, examples, model_help: str, methods: tuple) -> None:
    """Add the ``sweep`` and ``critical`` sub-commands to the CLI's sub-parsers."""
    sp = sub.add_parser(
        "sweep", formatter_class=formatter, help="a parameter sweep with continued equilibria and tracked modes",
        description="Sweep one or more parameters over a grid (the Cartesian product of the --sweep axes), each "
                    "equilibrium continued from its neighbour, linearize every point and track the modes by their "
                    "shapes (MAC); print a summary, or write the table (one row per point and mode) as CSV/JSON.",
        epilog=examples("linexport sweep fourbar -p N=5 -p c=1 --sweep k=20:40:21 --guess phi=1.5707963267948966",
                        "linexport sweep fourbar -p N=5 --sweep k=20:40:101 --sweep c=0,0.5,1 --csv k_c.csv",
                        "linexport sweep flexible_pendulum -p n_p=50 --sweep E=5e7:2e8:200 --eigs 8 "
                        "--executor processes --workers 2 --json > sweep.json"))
    _model_arguments(sp, model_help)
    sp.add_argument("--method", default="mcs", choices=methods, help="linearization method")
    sp.add_argument("-O", "--option", action="append", metavar="NAME=VALUE", help="method option, repeatable")
    sp.add_argument("--sweep", action="append", required=True, metavar="NAME=START:STOP:COUNT|NAME=V1,V2,...",
                    help="a swept parameter, repeatable (the grid is their Cartesian product)")
    sp.add_argument("--eigs", type=int, metavar="K", help="the K modes of smallest |s| (default: all physical)")
    sp.add_argument("--coordinates", metavar="NAMES", help="comma-separated equilibrium coordinates for the table")
    sp.add_argument("--executor", default="serial", choices=EXECUTORS, help="where the chunks of points run")
    sp.add_argument("--workers", type=int, help="processes / local Dask workers (default: the cores)")
    sp.add_argument("--scheduler", metavar="ADDR", help="the address of a running Dask scheduler")
    sp.add_argument("--chunk", type=int, default=64, help="points per chunk of work")
    sp.add_argument("--csv", metavar="FILE", help="write the table as CSV")
    sp.add_argument("--plot", metavar="FILE", help="write the tracked modes against the first swept parameter (PNG)")
    sp.add_argument("--json", action="store_true", help="print the table as JSON records instead of the summary")

    cp = sub.add_parser(
        "critical", formatter_class=formatter, help="the parameter value where a mode crosses the imaginary axis",
        description="Find where the rightmost eigenvalue's real part crosses zero in a bracket (safeguarded Newton "
                    "with the exact eigenvalue sensitivity through the equilibrium): a divergence or a flutter.",
        epilog=examples("linexport critical fourbar -p N=5 -p c=1 --param k --bracket 20:40 "
                        "--guess phi=1.5707963267948966", "linexport critical ziegler --param P --bracket 0.5:3"))
    _model_arguments(cp, model_help, long=False)  # --param is the parameter solved for here
    cp.add_argument("--param", dest="critical", required=True, metavar="NAME", help="the parameter to solve for")
    cp.add_argument("--bracket", required=True, metavar="A:B",
                    help="an interval where the crossing lies (A may be negative: --bracket -1:2)")
    cp.add_argument("--json", action="store_true", help="print one JSON object")


def _complex(z: complex) -> str:
    return f"{z.real:.6g}{z.imag:+.6g}i"


def run_sweep(args, build, options) -> int:
    """Run ``linexport sweep``; ``build(args)`` returns (model, mechanism, guess) as for every command and
    ``options(args)`` the method options of -O."""
    for option, target in (("--csv", args.csv), ("--plot", args.plot)):
        check_writable(option, target, False)  # before the sweep, not after
    model, mech, guess = build(args)
    pairs = [parse_axis(a) for a in args.sweep]
    axes = dict(pairs)
    if len(axes) != len(pairs):
        raise ParameterError("--sweep: each parameter may be swept once (the grid is the product of the axes)")
    coords = tuple(c for c in (args.coordinates or "").split(",") if c)
    values = {k: v for k, v in (p.split("=", 1) for p in (args.param or []))}
    res = sweep(mech, grid(**axes), args.method, eigs="all" if args.eigs is None else args.eigs, guess=guess,
                coordinates=coords, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                chunk=args.chunk, model=(args.model, {k: v for k, v in values.items() if k in model.structure}),
                progress=terminal() and not args.json, **options(args))
    if args.csv:
        res.to_csv(args.csv)
    if args.plot:
        from .plots import plot_modes

        buf = io.BytesIO()
        plot_modes(res, res.grid.names[0]).savefig(buf, format="png", dpi=120)
        write_atomically(args.plot, buf.getvalue(), "--plot")
    if args.json:
        print(res.to_json())
        for item in res.notes:
            print(f"linexport: note: {item.message}", file=sys.stderr)
        return 0
    t = res.table
    ok = t[t["error"].isna()]
    worst = ok.groupby("point")["real"].max()
    print(f"sweep {mech.name}: {len(res.grid)} points ({' x '.join(f'{n} {s}' for n, s in zip(res.grid.names, res.grid.shape))}), "
          f"{t['point'][t['error'].notna()].nunique()} failed, {res.chunks} chunks, {args.executor}, {res.seconds:.2f} s")
    # a point is as unstable as its worst mode (linexport.stability_verdict)
    verdicts = ok.groupby("point")["stability"].agg(lambda kinds: max(kinds, key=KINDS.index))
    counts = ", ".join(f"{kind} at {int((verdicts == kind).sum())}" for kind in KINDS)
    print(f"  modes tracked: {ok['mode'].nunique()}; {counts} of {worst.size} points; "
          f"max Re s from {worst.min():.6g} to {worst.max():.6g}")
    for name in res.grid.names:
        print(f"  {name}: {t[name].min():g} .. {t[name].max():g}")
    if args.csv:
        print(f"  table: {args.csv}")
    for item in res.notes:
        print(f"  note: {item.message}")
    return 0


def run_critical(args, build) -> int:
    """Run ``linexport critical``."""
    _, mech, guess = build(args)
    lo, sep, hi = args.bracket.partition(":")
    try:
        bracket = (float(lo), float(hi))
    except ValueError:
        raise ParameterError(f"--bracket: expected A:B (two numbers), received {args.bracket!r}") from None
    if not sep:
        raise ParameterError(f"--bracket: expected A:B (two numbers), received {args.bracket!r}")
    cp = critical(mech, args.critical, bracket, guess=guess)
    doc = {"model": mech.name, "parameter": cp.parameter, "value": cp.value, "kind": cp.kind,
           "eigenvalue": [cp.eigenvalue.real, cp.eigenvalue.imag], "frequency": cp.frequency,
           "d_eigenvalue": [cp.d_eigenvalue.real, cp.d_eigenvalue.imag], "iterations": cp.iterations,
           "bracket": list(cp.bracket), "below": cp.below, "above": cp.above, "uncertainty": cp.uncertainty}
    if args.json:
        print(json.dumps(doc, indent=1))
        return 0
    at = f" at {cp.frequency:.6g} rad/s" if cp.kind == "flutter" else ""
    print(f"{mech.name}: critical {cp.parameter} = {format_value(cp.value, cp.uncertainty, significant=15)} "
          f"(± {cp.uncertainty:.0e}; {cp.kind}{at}; {cp.below} below, {cp.above} above); "
          f"eigenvalue {format_eigenvalue(cp.eigenvalue, BOUND_ULPS * np.finfo(float).eps * max(abs(cp.eigenvalue), 1))}, "
          f"d s/d {cp.parameter} = {_complex(cp.d_eigenvalue)}")
    return 0
