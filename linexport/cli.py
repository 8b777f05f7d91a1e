"""The ``linexport`` command line.

Commands
--------
``linexport models``
    The gallery models and their parameters.
``linexport linearize MODEL -p NAME=VALUE ... --method mcs|rcs|ucs|all [--json]``
    Static equilibrium and linearization; ``--json`` prints one object
    (documented in the README): ``model``, ``parameters``, ``equilibrium``
    and ``results``, one entry per method.
``linexport reproduce [--json]``
    The paper's Tables 1 and 2 and the singular case beside ours.
``linexport bench [--json]``
    Timings of the three methods (see ``linexport.bench``).

Errors print one line on stderr and exit with status 1 (2 for usage errors,
3 for an unexpected internal error, which is a bug to report).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from dataclasses import fields

import numpy as np

from . import models as gallery
from .equilibrium import static_equilibrium
from .errors import LinexportError, LinexportWarning, MethodError, ParameterError
from .linearize import get_method, linearize, methods
from .version import __version__

__all__ = ["main"]


def _pairs(items: list[str], what: str) -> dict[str, str]:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ParameterError(f"{what}: expected NAME=VALUE, received {item!r}")
        out[key.strip()] = value.strip()
    return out


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"{what}: expected a number, received {text!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{what}: expected a finite number, received {text!r}")
    return v


def _complex_pairs(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in values if np.isfinite(v)]


def _method_options(method: str, given: dict[str, str]) -> dict:
    out = {}
    for f in fields(get_method(method).Options):
        if f.name in given:
            text = given[f.name]
            if f.name == "independent":
                out[f.name] = tuple(s for s in text.split(",") if s)
            elif f.type in ("bool", bool):
                if text.lower() not in ("1", "0", "true", "false", "yes", "no"):
                    raise ParameterError(f"option {f.name}: expected true or false, received {text!r}")
                out[f.name] = text.lower() in ("1", "true", "yes")
            elif f.type in ("str", str):
                out[f.name] = text
            else:
                out[f.name] = _number(text, f"option {f.name}")
    return out


def _linearize(args) -> dict:
    params = {k: _number(v, f"parameter {k}") for k, v in _pairs(args.param, "-p").items()}
    mech = gallery.build(args.model, **params)
    chosen = methods() if args.method == "all" else (args.method,)
    given = _pairs(args.option, "--option")
    known = {f.name for m in chosen for f in fields(get_method(m).Options)}
    unknown = sorted(set(given) - known)
    if unknown:
        raise MethodError(f"unknown option(s) {', '.join(unknown)} for method(s) {', '.join(chosen)}; "
                          f"expected some of {', '.join(sorted(known))}")
    guess = {k: _number(v, f"guess {k}") for k, v in _pairs(args.guess, "--guess").items()}
    op = static_equilibrium(mech, gallery.guess(args.model, mech, guess) if guess else None)
    doc = {
        "model": mech.name,
        "parameters": mech.parameter_dict,
        "equilibrium": {
            "q0": op.q.tolist(), "lambda0": op.lam.tolist(), "iterations": op.iterations,
            "residual": op.residual, "constraint_rank": op.constraint_rank, "seconds": op.seconds,
        },
        "results": [],
    }
    for meth in chosen:
        lin = linearize(mech, op, meth, eigs="all" if args.eigs is None else args.eigs, sigma=args.sigma,
                        **_method_options(meth, given))
        lop = lin.operating_point
        times = {"equilibrium": op.seconds, **dict(lin.times)}
        spur = lin.spectrum.spurious
        doc["results"].append({
            "method": meth, "n": lin.n, "m": lin.m, "dof": lin.dof, "constraint_rank": lin.constraint_rank,
            "coordinates": list(lin.coordinates), "states": list(lin.states),
            "q0": lop.q.tolist(), "lambda0": lop.lam.tolist(), "residual": lop.residual,
            "eigenvalues": _complex_pairs(lin.eigenvalues()),
            "spurious": _complex_pairs(spur), "spurious_infinite": lin.spectrum.infinite,
            "solver": lin.spectrum.solver,
            "separation": lin.spectrum.separation if np.isfinite(lin.spectrum.separation) else None,
            "options": dict(lin.options),
            "notes": [n.as_dict() for n in lin.notes], "times": times,
        })
    return doc


def _export(args) -> tuple[str, list]:
    import pathlib

    from .export import export, metadata

    params = {k: _number(v, f"parameter {k}") for k, v in _pairs(args.param, "-p").items()}
    mech = gallery.build(args.model, **params)
    guess = {k: _number(v, f"guess {k}") for k, v in _pairs(args.guess, "--guess").items()}
    op = static_equilibrium(mech, gallery.guess(args.model, mech, guess) if guess else None)
    given = _pairs(args.option, "--option")
    path = pathlib.Path(args.output)
    if args.nonlinear:
        if args.format not in (None, "fmu") or path.suffix.lower() != ".fmu":
            raise ParameterError("--nonlinear writes an FMU: give -o NAME.fmu")
        from .export import export_nonlinear_fmu

        return str(export_nonlinear_fmu(mech, path, op=op, overwrite=args.overwrite,
                                        **_method_options("ucs", {k: v for k, v in given.items()
                                                                  if k in ("alpha", "xi", "omega")}))), []
    lin = linearize(mech, op, args.method, eigs=None, **_method_options(args.method, given))
    unknown = sorted(set(given) - {f.name for f in fields(get_method(args.method).Options)})
    if unknown:
        raise MethodError(f"unknown option(s) {', '.join(unknown)} for method {args.method}")
    outputs = [s for s in args.outputs.split(",") if s] if args.outputs else None
    if args.format and path.suffix.lower() != f".{args.format}":
        raise ParameterError(f"--format {args.format} does not match the file name {path.name!r}")
    if args.descriptor:
        if args.dt is not None or args.modes is not None:
            raise MethodError("--dt and --modes apply to state-space models, not to --descriptor")
        system = lin.to_descriptor(outputs)
    else:
        system = lin.to_statespace(outputs, dt=args.dt, modes=args.modes, sigma=args.sigma)
    notes = list(metadata(system).get("notes", []))
    if path.suffix.lower() == ".fmu":
        from .export import export_fmu

        return str(export_fmu(system, path, overwrite=args.overwrite, absolute=args.absolute)), notes
    if args.absolute:
        raise MethodError("--absolute applies to FMU export only")
    return str(export(system, path, overwrite=args.overwrite)), notes


def _print_linearize(doc: dict) -> None:
    eq = doc["equilibrium"]
    print(f"{doc['model']}  " + " ".join(f"{k}={v:g}" for k, v in doc["parameters"].items()))
    print(f"equilibrium: {eq['iterations']} Newton iterations, residual {eq['residual']:.2e}, "
          f"constraint rank {eq['constraint_rank']}")
    for r in doc["results"]:
        vals = ", ".join(f"{a:+.6g}{b:+.6g}i" for a, b in r["eigenvalues"])
        ms = ", ".join(f"{k} {1e3 * v:.3f} ms" for k, v in r["times"].items())
        print(f"{r['method'].upper()}: n={r['n']} m={r['m']} dof={r['dof']}  eigenvalues: {vals}")
        print(f"     spurious: {len(r['spurious'])} finite, {r['spurious_infinite']} infinite; {ms}")
        for note in r["notes"]:
            print(f"     note: {note['message']}")


def _models(args) -> None:
    for name in gallery.available():
        mod = gallery.get(name)
        print(f"{name}: {mod.DESCRIPTION}")
        for key, (kind, default, text) in mod.STRUCTURE.items():
            print(f"    {key:<8} {kind.__name__:<6} default {default:<10g} {text}")
        for p in mod.PARAMETERS:
            print(f"    {p.name:<8} {'float':<6} default {p.default:<10g} {p.description}")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="linexport", description="Exact linearization of constrained mechanisms.")
    ap.add_argument("--version", action="version", version=f"linexport {__version__}")
    ap.add_argument("--traceback", action="store_true", help="show Python tracebacks on errors")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("models", help="list the gallery models and their parameters")
    lp = sub.add_parser("linearize", help="static equilibrium and linearization of a gallery model")
    lp.add_argument("model")
    lp.add_argument("-p", "--param", action="append", metavar="NAME=VALUE", help="model parameter (repeatable)")
    lp.add_argument("--method", default="all", choices=(*methods(), "all"))
    lp.add_argument("-O", "--option", action="append", metavar="NAME=VALUE",
                    help="method option, e.g. alpha=1e7, independent=phi (repeatable)")
    lp.add_argument("--guess", action="append", metavar="COORD=VALUE", help="initial guess for a coordinate")
    lp.add_argument("--eigs", type=int, metavar="K", help="only the K modes nearest --sigma (sparse shift-invert)")
    lp.add_argument("--sigma", type=complex, default=0.0,
                    help="shift for --eigs, e.g. 20j near 20 rad/s (default 0: smallest |s|)")
    lp.add_argument("--json", action="store_true", help="print one JSON object")
    rp = sub.add_parser("reproduce", help="the paper's Tables 1, 2 and the singular case beside ours")
    rp.add_argument("--json", action="store_true")
    rp.add_argument("--repeats", type=int, default=21, help="timing repeats (median)")
    ep = sub.add_parser("export", help="linearize a gallery model and write its state space to .mat/.npz")
    ep.add_argument("model")
    ep.add_argument("-p", "--param", action="append", metavar="NAME=VALUE", help="model parameter (repeatable)")
    ep.add_argument("--method", default="mcs", choices=methods())
    ep.add_argument("-O", "--option", action="append", metavar="NAME=VALUE", help="method option (repeatable)")
    ep.add_argument("--guess", action="append", metavar="COORD=VALUE", help="initial guess for a coordinate")
    ep.add_argument("--format", choices=("mat", "npz", "fmu"), help="file format (default: from the file name)")
    ep.add_argument("--nonlinear", action="store_true",
                    help="FMU: the nonlinear mechanism (penalty ODE of Eq. 12) instead of its linearization")
    ep.add_argument("--absolute", action="store_true",
                    help="FMU: absolute inputs and outputs (u0 + du, y0 + dy) instead of deviations")
    ep.add_argument("-o", "--output", required=True, help="file to write")
    ep.add_argument("--outputs", help="comma-separated output names (default: the model's)")
    ep.add_argument("--descriptor", action="store_true", help="RCS: export E, A, B, C, D instead of the reduction")
    ep.add_argument("--dt", type=float, help="zero-order-hold discretisation with this sample time [s]")
    ep.add_argument("--modes", type=int, help="a modal reduced-order model of this many modes")
    ep.add_argument("--sigma", type=complex, default=0.0, help="with --modes: keep the modes nearest this shift")
    ep.add_argument("--overwrite", action="store_true", help="replace an existing file")
    bp = sub.add_parser("bench", help="time the three methods")
    bp.add_argument("--json", action="store_true")
    bp.add_argument("--repeats", type=int, default=21)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():
        # numerical trouble is reported by linexport's own errors, in one line; linexport's warnings
        # travel as notes in the output (printed by 'linearize', in the metadata of exports)
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", LinexportWarning)
        return _run(args)


def _run(args) -> int:
    try:
        if args.command == "models":
            _models(args)
        elif args.command == "linearize":
            doc = _linearize(args)
            print(json.dumps(doc, indent=1)) if args.json else _print_linearize(doc)
        elif args.command == "export":
            written, notes = _export(args)
            for item in notes:
                print(f"linexport: note: {item['message']}", file=sys.stderr)
            print(written)
        elif args.command == "reproduce":
            from .reproduce import format_report, reproduce

            res = reproduce(repeats=max(1, args.repeats))
            print(json.dumps(res, indent=1)) if args.json else print(format_report(res))
        elif args.command == "bench":
            from .bench import bench, format_bench

            res = bench(repeats=max(1, args.repeats))
            print(json.dumps(res, indent=1)) if args.json else print(format_bench(res))
    except LinexportError as exc:
        if args.traceback:
            raise
        print(f"linexport: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # an unexpected failure: still one line, and say it is a bug
        if args.traceback:
            raise
        print(f"linexport: internal error ({type(exc).__name__}): {exc} (rerun with --traceback and report it)",
              file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
