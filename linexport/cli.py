"""The ``linexport`` command line.

Commands
--------
``linexport models [--json]``
    The gallery models, then the entry-point models, and their parameters.
``linexport linearize MODEL -p NAME=VALUE ... --method mcs|rcs|ucs|all [--json]``
    Static equilibrium and linearization; ``--json`` prints one object
    (documented in the README): ``model``, ``structure`` (the structural
    options), ``parameters`` (they and the parameter values), ``equilibrium``
    and ``results``, one entry per method (its ``states``: MCS's independent
    coordinates, printed as ``independent:``; ``stability`` and
    ``stability_text``: :func:`linexport.stability_verdict`).
``linexport reproduce [--json]``
    The paper's Tables 1-5 and the singular case beside ours.
``linexport bench [--large] [--plot DIR] [--json]``
    Run time against error, with the peers, and the scaling in n (see ``linexport.bench``).

MODEL (``linearize``, ``export``, ``stress``) is whatever
:func:`linexport.models.resolve` accepts: a gallery model, an entry-point
model, ``module:function`` or ``path/to/file.py:function``; :func:`_model`
is every command's one way to it.

Errors print one line on stderr and exit with status 1 (2 for usage errors,
3 for an unexpected internal error, which is a bug to report).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import sys
import warnings
from dataclasses import fields
from types import MappingProxyType

import numpy as np

from . import models as gallery
from .display import format_eigenvalue
from .equilibrium import static_equilibrium
from .errors import ExportError, LinexportError, LinexportWarning, MethodError, ModelClashWarning, ParameterError
from .linearize import get_method, linearize, methods
from .model import Mechanism
from .export.atomic import check_writable
from .progress import progress_bar, terminal
from .stability import stability_verdict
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
            if text.lower() == "auto":  # an option's automatic value (UCS alpha); the option validates it
                out[f.name] = "auto"
            elif f.name == "independent":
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


def _model(args) -> tuple[gallery.Model, Mechanism]:
    """The model named by MODEL and its mechanism built from the -p values: how every command gets them.

    A ModelClashWarning (an entry point named like a gallery model) is printed as a note on stderr; other
    warnings raised on loading a user's module go on as they would.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelClashWarning)
        model = gallery.resolve(args.model)
    for w in caught:
        if issubclass(w.category, ModelClashWarning):
            print(f"linexport: note: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    params = {k: _number(v, f"parameter {k}") for k, v in _pairs(args.param, "-p").items()}
    return model, _with_structure(model, model.build(**params), params)


def _with_structure(model: gallery.Model, mech: Mechanism, params: dict) -> Mechanism:
    """The mechanism with every structural option of the model in its ``structure`` (the given value, else the
    default), so that headers, JSON ``structure`` and ``parameters``, export metadata and stress reports show
    them; a function model's int keyword arguments are not recorded by the mechanism it returns."""
    used = {key: kind(params.get(key, default)) for key, (kind, default, _) in model.structure.items()}
    structure = {**used, **mech.structure}  # what the mechanism records itself stands
    return mech if structure == dict(mech.structure) else dataclasses.replace(mech, structure=MappingProxyType(structure))


def _model_and_guess(args):
    """(model, mechanism, equilibrium guess) from MODEL, -p and --guess."""
    model, mech = _model(args)
    guess = {k: _number(v, f"guess {k}") for k, v in _pairs(args.guess, "--guess").items()}
    return model, mech, model.guess(mech, guess)


def _linearize(args) -> dict:
    model, mech = _model(args)
    chosen = methods() if args.method == "all" else (args.method,)
    given = _pairs(args.option, "--option")
    known = {f.name for m in chosen for f in fields(get_method(m).Options)}
    unknown = sorted(set(given) - known)
    if unknown:
        raise MethodError(f"unknown option(s) {', '.join(unknown)} for method(s) {', '.join(chosen)}; "
                          f"expected some of {', '.join(sorted(known))}")
    guess = {k: _number(v, f"guess {k}") for k, v in _pairs(args.guess, "--guess").items()}
    bar = progress_bar(1 + len(chosen), "linearize", terminal() and not args.json)
    bar.set_postfix_str("equilibrium")
    op = static_equilibrium(mech, model.guess(mech, guess))
    bar.update()
    doc = {
        "model": mech.name,
        "structure": dict(mech.structure),
        "parameters": mech.parameter_dict,
        "equilibrium": {
            "coordinates": list(mech.coordinates), "q0": op.q.tolist(), "lambda0": op.lam.tolist(),
            "iterations": op.iterations,
            "residual": op.residual, "constraint_rank": op.constraint_rank, "seconds": op.seconds,
            "notes": [n.as_dict() for n in op.notes],
        },
        "results": [],
    }
    for meth in chosen:
        bar.set_postfix_str(meth)
        lin = linearize(mech, op, meth, eigs="all" if args.eigs is None else args.eigs, sigma=args.sigma, bounds=True,
                        **_method_options(meth, given))
        lop = lin.operating_point
        verdict = stability_verdict(lin.eigenvalues(), lin.eigenvalue_bounds)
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
            "eigenvalue_bounds": [float(b) for b in lin.eigenvalue_bounds],
            "stability": verdict.kind, "stability_text": verdict.text,
            "notes": [n.as_dict() for n in lin.notes], "times": times,
        })
        bar.update()
    bar.close()
    return doc


def _export(args) -> tuple[str, list]:
    import pathlib

    from .export import export, metadata

    model, mech = _model(args)
    guess = {k: _number(v, f"guess {k}") for k, v in _pairs(args.guess, "--guess").items()}
    op = static_equilibrium(mech, model.guess(mech, guess))
    given = _pairs(args.option, "--option")
    path = pathlib.Path(args.output)
    if args.nonlinear:
        if args.format not in (None, "fmu") or path.suffix.lower() != ".fmu":
            raise ParameterError("--nonlinear writes an FMU: give -o NAME.fmu")
        if args.method not in (None, "ucs"):
            raise MethodError(f"--nonlinear exports the penalty ODE of Eq. 12 (the UCS equations) or the index-1 "
                              f"ODE (--formulation); --method {args.method} cannot be honoured (omit it, or give "
                              "--method ucs)")
        unknown = sorted(set(given) - {"alpha", "xi", "omega"})
        if unknown:
            raise MethodError(f"--nonlinear takes the options alpha, xi, omega; received {', '.join(unknown)}")
        from .export import export_nonlinear_fmu

        from .export import read_notes

        options = _method_options("ucs", given)
        path = export_nonlinear_fmu(mech, path, op=op, formulation=args.formulation, overwrite=args.overwrite,
                                    fmi_version=args.fmi_version, kind=args.fmu_kind, stop_time=model.stop_time,
                                    **options)
        return str(path), read_notes(path)
    if args.formulation != "auto":
        raise MethodError("--formulation applies to --nonlinear only")
    method = args.method or "mcs"
    lin = linearize(mech, op, method, eigs=None, **_method_options(method, given))
    unknown = sorted(set(given) - {f.name for f in fields(get_method(method).Options)})
    if unknown:
        raise MethodError(f"unknown option(s) {', '.join(unknown)} for method {method}")
    outputs = [s for s in args.outputs.split(",") if s] if args.outputs else None
    if args.format and path.suffix.lower() != f".{args.format}":
        raise ParameterError(f"--format {args.format} does not match the file name {path.name!r}")
    fmu = path.suffix.lower() == ".fmu"
    if not fmu:
        if args.absolute:
            raise MethodError("--absolute applies to FMU export only")
        if args.fmi_version != 2 or args.fmu_kind != "both":
            raise MethodError("--fmi-version and --fmu-kind apply to FMU export only")
    if args.descriptor:
        if args.dt is not None or args.modes is not None:
            raise MethodError("--dt and --modes apply to state-space models, not to --descriptor")
        system = lin.to_descriptor(outputs)
    elif args.modes is None and args.dt is None:  # the linearization itself: also a plant without inputs
        from .export import export_fmu, read_notes

        if fmu:
            path = export_fmu(lin, path, overwrite=args.overwrite, absolute=args.absolute,
                              fmi_version=args.fmi_version, kind=args.fmu_kind, outputs=outputs,
                              reduction=args.reduction)
        else:
            path = export(lin, path, overwrite=args.overwrite, outputs=outputs, reduction=args.reduction)
        return str(path), read_notes(path)  # the notes the file carries: the realization is made once
    else:
        system = lin.to_statespace(outputs, dt=args.dt, modes=args.modes, sigma=args.sigma, reduction=args.reduction)
    notes = list(metadata(system).get("notes", []))
    if fmu:
        from .export import export_fmu

        return str(export_fmu(system, path, overwrite=args.overwrite, absolute=args.absolute,
                              fmi_version=args.fmi_version, kind=args.fmu_kind)), notes
    return str(export(system, path, overwrite=args.overwrite)), notes


#: In text output, parts below this fraction of the largest are shown as 0 (rounding noise; --json has them).
DISPLAY_NOISE = 1e-12


def _clean(v: float, scale: float) -> float:
    return 0.0 if abs(v) <= DISPLAY_NOISE * scale else v


def _coordinates(names, values, limit: int = 12) -> str:
    scale = max((abs(v) for v in values), default=1.0)
    shown = ", ".join(f"{k}={_clean(v, scale):.6g}" for k, v in list(zip(names, values))[:limit])
    return shown + (f", ... ({len(names) - limit} more; --json for all)" if len(names) > limit else "")


def _names(names, limit: int = 12) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more; --json for all)" if len(names) > limit else "")


def _print_linearize(doc: dict) -> None:
    eq = doc["equilibrium"]
    print(f"{doc['model']}  " + " ".join(f"{k}={v:g}" for k, v in doc["parameters"].items()))
    print(f"equilibrium: {eq['iterations']} Newton iterations, residual {eq['residual']:.2e}, "
          f"constraint rank {eq['constraint_rank']}")
    print(f"     q0: {_coordinates(eq['coordinates'], eq['q0'])}")
    for r in doc["results"]:
        bounds = r["eigenvalue_bounds"] or [None] * len(r["eigenvalues"])
        # no digit below an eigenvalue's own error bound (linexport.display); --json has every digit
        vals = ", ".join(format_eigenvalue(complex(a, b), bound) for (a, b), bound in zip(r["eigenvalues"], bounds))
        ms = ", ".join(f"{k} {1e3 * v:.3f} ms" for k, v in r["times"].items())
        print(f"{r['method'].upper()}: n={r['n']} m={r['m']} dof={r['dof']}  eigenvalues: {vals}")
        if r["states"] != r["coordinates"]:  # MCS: the independent coordinates it chose (or its quasi-velocities)
            label = "independent" if set(r["states"]) <= set(r["coordinates"]) else "states"
            print(f"     {label}: {_names(r['states'])}")
        print(f"     error bound {max(r['eigenvalue_bounds'], default=0.0):.1e}; {r['stability_text']}")
        print(f"     spurious: {len(r['spurious'])} finite, {r['spurious_infinite']} infinite; {ms}")
        for note in r["notes"]:
            print(f"     note: {note['message']}")


#: The last lines of 'linexport models': the models it cannot list, and how to use them.
OWN_MODELS = ("your own models: MODEL may also be module:function or path/to/file.py:function, a function\n"
              "returning a linexport.Mechanism; packages add models with entry points in the group "
              f"{gallery.ENTRY_POINT_GROUP}")


def _bound(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _model_doc(entry) -> dict:
    """A catalog entry (Model or Unavailable) as written by 'linexport models --json'."""
    if isinstance(entry, gallery.Unavailable):
        return {"name": entry.name, "source": entry.source, "reason": entry.reason}
    return {
        "name": entry.name, "description": entry.description, "source": entry.source, "origin": entry.origin,
        "structure": [{"name": key, "type": kind.__name__, "default": default, "description": text}
                      for key, (kind, default, text) in entry.structure.items()],
        "keywords": list(entry.keywords),
        "parameters": None if entry.parameters is None else [
            {"name": p.name, "default": p.default, "description": p.description, "lower": _bound(p.lower),
             "upper": _bound(p.upper), "positive": p.positive} for p in entry.parameters],
    }


def _models(args) -> None:
    entries = gallery.catalog()
    if args.json:
        docs = [_model_doc(e) for e in entries]
        print(json.dumps({"models": [d for d in docs if "reason" not in d],
                          "unavailable": [d for d in docs if "reason" in d]}, indent=1))
        return
    for entry in entries:
        if isinstance(entry, gallery.Unavailable):
            print(f"{entry.name}: unavailable: {entry.reason}")
            continue
        where = "" if entry.source == "gallery" else f" ({entry.source}: {entry.origin})"
        print(f"{entry.name}: {entry.description or '(no description)'}{where}")
        for key, (kind, default, text) in entry.structure.items():
            print(f"    {key:<8} {kind.__name__:<6} default {default:<10g} {text}")
        if entry.parameters is None:
            passed = f"keyword arguments {', '.join(entry.keywords)}; " if entry.keywords else ""
            print(f"    {passed}parameters: those of the mechanism it returns")
        for p in entry.parameters or ():
            print(f"    {p.name:<8} {'float':<6} default {p.default:<10g} {p.description}")
    print(OWN_MODELS)


class _Help(argparse.RawDescriptionHelpFormatter):
    """Each option's default in its help (where it has one), and the examples of the epilog kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        if not (action.default is None or action.default is False or action.default is argparse.SUPPRESS) \
                and "%(default)" not in text and action.option_strings:
            text += " (default: %(default)s)"
        return text


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def _parser() -> argparse.ArgumentParser:
    models_ = gallery.available()
    ap = argparse.ArgumentParser(
        prog="linexport", formatter_class=_Help,
        description="Exact linearization of constrained mechanisms (MCS, RCS, UCS; Gonzalez et al. 2017).",
        epilog=_examples("linexport models", "linexport linearize fourbar -p N=5 --method all",
                         "linexport reproduce"))
    ap.add_argument("--version", action="version", version=f"linexport {__version__}")
    ap.add_argument("--traceback", action="store_true", help="show Python tracebacks on errors")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    mp = sub.add_parser("models", formatter_class=_Help, help="list the models and their parameters",
                        description="The gallery models, then the models installed packages register with entry "
                                    "points (group linexport.models; one that cannot be loaded is listed with "
                                    "its error), with their structural options and parameters (name, default, "
                                    "meaning and unit). Every command also takes MODEL as module:function or "
                                    "path/to/file.py:function, a function returning a linexport.Mechanism.",
                        epilog=_examples("linexport models", "linexport models --json"))
    mp.add_argument("--json", action="store_true", help="print one JSON object instead of the list")
    model_help = (f"gallery model ({', '.join(models_)}), entry-point model (see 'linexport models'), or "
                  "module:function (also path/to/file.py:function) returning a linexport.Mechanism")

    def model_options(sp, method_default, method_choices, method_help):
        sp.add_argument("model", metavar="MODEL", help=model_help)
        sp.add_argument("-p", "--param", action="append", metavar="NAME=VALUE",
                        help="model parameter or structural option, repeatable (see 'linexport models'); for "
                             "module:function, a keyword argument of the function or a parameter of its mechanism")
        sp.add_argument("--method", default=method_default, choices=method_choices, help=method_help)
        sp.add_argument("-O", "--option", action="append", metavar="NAME=VALUE",
                        help="method option, repeatable: the fields of lx.MCSOptions (independent, basis, "
                             "on_singular, rank_tol), lx.RCSOptions (rank_tol), lx.UCSOptions (alpha, xi, omega, "
                             "penalty_equilibrium, rank_tol)")
        sp.add_argument("--guess", action="append", metavar="COORD=VALUE",
                        help="equilibrium guess for a coordinate, repeatable (four-bar: phi places the whole "
                             "linkage at that angle)")

    lp = sub.add_parser(
        "linearize", formatter_class=_Help, help="static equilibrium and linearization of a model",
        description="Find the static equilibrium of a model and linearize it; print the equilibrium, "
                    "its stability and the physical eigenvalues of each method.",
        epilog=_examples("linexport linearize fourbar -p N=5 -p c=1 --method all",
                         "linexport linearize fourbar -p N=1 -p k=0 -p gx=9.81 -p gy=0 --guess phi=0.1 "
                         "--method mcs -O independent=phi",
                         "linexport linearize flexible_pendulum -p n_p=50 --eigs 4 --json"))
    model_options(lp, "all", (*methods(), "all"), "linearization method, or all of them")
    lp.add_argument("--eigs", type=int, metavar="K",
                    help="only the K modes nearest --sigma (sparse shift-invert); default: every physical "
                         "eigenvalue")
    lp.add_argument("--sigma", type=complex, default=0.0,
                    help="shift for --eigs, e.g. 20j for the modes near 20 rad/s")
    lp.add_argument("--json", action="store_true", help="print one JSON object (documented in the README)")

    rp = sub.add_parser(
        "reproduce", formatter_class=_Help,
        help="the paper's Tables 1-5 and the singular case, beside linexport's results",
        description="Recompute the paper's Tables 1 and 2 (four-bar), the singular case of Section 5.1 and "
                    "Tables 3-5 (flexible pendulum), and print them beside the printed values.",
        epilog=_examples("linexport reproduce", "linexport reproduce --json > paper.json",
                         "linexport reproduce --repeats 5"))
    rp.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    rp.add_argument("--repeats", type=int, default=21, help="timing repeats per method (the median is shown)")

    ep = sub.add_parser(
        "export", formatter_class=_Help,
        help="linearize a model and write it as .mat, .npz or an FMU (FMI 2.0 or 3.0)",
        description="Linearize a model and write the plant (state space, descriptor, modal ROM or "
                    "discretised) to .mat or .npz, or as an FMU (FMI 2.0 or 3.0, model exchange and "
                    "co-simulation); --nonlinear writes the nonlinear mechanism (the penalty ODE of Eq. 12) as "
                    "an FMU.",
        epilog=_examples("linexport export fourbar -p N=5 --method rcs -o plant.mat",
                         "linexport export fourbar -p N=5 --method mcs --fmi-version 3 --fmu-kind cs -o fourbar_cs.fmu",
                         "linexport export fourbar -p N=5 --nonlinear -O alpha=1e6 -o fourbar.fmu"))
    model_options(ep, None, methods(), "linearization method (default mcs; with --nonlinear only ucs, the "
                                       "equations the nonlinear FMU integrates)")
    ep.add_argument("-o", "--output", required=True, metavar="FILE", help="file to write (.mat, .npz or .fmu)")
    ep.add_argument("--format", choices=("mat", "npz", "fmu"), help="file format (default: from the file name)")
    ep.add_argument("--nonlinear", action="store_true",
                    help="FMU of the nonlinear mechanism (penalty ODE of Eq. 12) instead of its linearization")
    ep.add_argument("--formulation", choices=("auto", "penalty", "baumgarte"), default="auto",
                    help="--nonlinear: the penalty ODE of Eq. 12, the index-1 ODE with Baumgarte stabilisation, or "
                         "auto (the penalty where an alpha can be carried, else the index-1 ODE, with a warning)")
    ep.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                    help="FMU: FMI 2.0 (read by most importers) or 3.0")
    ep.add_argument("--fmu-kind", choices=("me", "cs", "both"), default="both",
                    help="FMU: model exchange (the importer integrates), co-simulation (the FMU steps: zero-order "
                         "hold for a linear plant, Radau IIA for --nonlinear) or both in one FMU")
    ep.add_argument("--absolute", action="store_true",
                    help="FMU: absolute inputs and outputs (u0 + du, y0 + dy) instead of deviations")
    ep.add_argument("--outputs", metavar="NAMES", help="comma-separated output names (default: the model's)")
    ep.add_argument("--descriptor", action="store_true", help="RCS: export E, A, B, C, D instead of the reduction")
    reductions = {r: m for m in methods() for r in get_method(m).reductions}
    ep.add_argument("--reduction", default="auto", choices=("auto", *reductions),
                    help="how the full model is realised: " + ", ".join(
                        f"{r} ({', '.join(m.upper() for m in methods() if r in get_method(m).reductions)})"
                        for r in reductions))
    ep.add_argument("--dt", type=float, help="zero-order-hold discretisation with this sample time [s]")
    ep.add_argument("--modes", type=int, help="a modal reduced-order model of this many modes")
    ep.add_argument("--sigma", type=complex, default=0.0, help="with --modes: keep the modes nearest this shift")
    ep.add_argument("--overwrite", action="store_true", help="replace an existing file")

    sp = sub.add_parser(
        "stress", formatter_class=_Help, help="the numerical-stability suite on a model",
        description="Linearize the model in ways whose answers agree (the three methods, alpha over six "
                    "decades, every constraint stated twice, the operating point moved by its own error, "
                    "random parameter values, and for the four-bar the approach to its singular "
                    "configuration) and check that they agree within their error bounds; exit status 1 if "
                    "any case disagrees beyond them.",
        epilog=_examples("linexport stress fourbar -p N=5", "linexport stress flexible_pendulum -p n_p=4 --json",
                         "linexport stress fourbar --samples 20 --seed 3"))
    sp.add_argument("model", metavar="MODEL", help=model_help)
    sp.add_argument("-p", "--param", action="append", metavar="NAME=VALUE", help="model parameter, repeatable")
    sp.add_argument("--samples", type=int, default=5, help="random parameter sets")
    sp.add_argument("--seed", type=int, default=0, help="seed of the random parameter sets")
    sp.add_argument("--large", action="store_true",
                    help="also the largest gallery sizes that fit this machine (four-bar N = 1000, pendulum "
                         "n_p = 2000; about 20 s each)")
    sp.add_argument("--json", action="store_true", help="print one JSON object instead of the table")

    from .study.commands import add_commands

    add_commands(sub, _Help, _examples, model_help, methods())

    bp = sub.add_parser(
        "bench", formatter_class=_Help, help="run time against error, with the peers, and the scaling in n",
        description="Time linearize (terms + eigen-solution) for the four-bar at the paper's sizes, every "
                    "method and eigen path, with default and one BLAS thread, against the error of its "
                    "eigenvalues (closed form, mpmath); the installed peers (python-control's finite "
                    "differences, SymPy, Exudyn) in the same run; and build, equilibrium and each method "
                    "against n (four-bar to N = 1000, pendulum to n_p = 2000; --large: N = 10,000, "
                    "n_p = 5000) in fresh processes, with log-log slopes.",
        epilog=_examples("linexport bench", "linexport bench --repeats 5 --plot figures",
                         "linexport bench --large --json > bench.json"))
    bp.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    bp.add_argument("--repeats", type=int, default=21, help="timing repeats (the median is shown)")
    bp.add_argument("--large", action="store_true", help="also four-bar N = 10,000 and pendulum n_p = 5000")
    bp.add_argument("--no-peers", action="store_true", help="skip the peers")
    bp.add_argument("--plot", metavar="DIR", help="write bench_pareto.png and bench_scaling.png to DIR (matplotlib)")
    bp.add_argument("--csv", metavar="FILE", help="also write the time-against-error rows to FILE (CSV)")
    bp.add_argument("--sweeps", action="store_true",
                    help="only the sweep throughput: 10,000-point four-bar sweeps (N = 1 with error bounds, N = 5 "
                         "without; 3,000 points of N = 5 with them) and a 200-point pendulum sweep, serially, in "
                         "2 processes and on a local Dask cluster (several minutes)")
    bp.add_argument("--map", action="store_true",
                    help="only the stability map: 1,000 x 1,000 (k, c) points of the four-bar N = 1 with error "
                         "bounds on a local Dask cluster of 2 workers (about 2 minutes; --plot DIR writes it)")
    return ap


#: A token that begins like a negative number (-0.5:0.5, -20j, -.5, -1e3): no option of linexport's does.
_NEGATIVE = re.compile(r"^-\.?\d")


def _negative_values(argv: list[str]) -> list[str]:
    """``--option -0.5:0.5`` as ``--option=-0.5:0.5``: argparse takes a token that begins with '-' for an
    option unless it is a plain negative number, so ``--bracket -0.5:0.5`` or ``--sigma -20j`` would fail with
    'expected one argument'.  Tokens after ``--`` are left alone."""
    out: list[str] = []
    for i, token in enumerate(argv):
        if token == "--":
            return out + argv[i:]
        if out and out[-1].startswith("--") and "=" not in out[-1] and out[-1] != "--" and _NEGATIVE.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(_negative_values(sys.argv[1:] if argv is None else list(argv)))
    try:
        return _main(args)
    except BrokenPipeError:  # the reader (e.g. head) closed the pipe: not an error of ours
        sys.stdout = open(os.devnull, "w")
        return 0


def _main(args) -> int:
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

            res = reproduce(repeats=max(1, args.repeats), show_progress=terminal() and not args.json)
            print(json.dumps(res, indent=1)) if args.json else print(format_report(res))
        elif args.command == "stress":
            from .stress import format_stress, stress

            res = stress(_model(args)[1], samples=max(0, args.samples), seed=args.seed,
                         show_progress=terminal() and not args.json, large=args.large)
            print(json.dumps(res, indent=1)) if args.json else print(format_stress(res))
            if res["failures"]:
                return 1
        elif args.command in ("sweep", "critical"):
            from .study.commands import run_critical, run_sweep

            if args.command == "sweep":
                return run_sweep(args, _model_and_guess, lambda a: _method_options(a.method, _pairs(a.option, "--option")))
            return run_critical(args, _model_and_guess)
        elif args.command == "bench":
            from .bench import bench, format_bench

            if args.map:
                from .study.throughput import format_map, measure_map

                if args.plot:
                    check_writable("--plot", args.plot, True)
                res = measure_map(plot=args.plot, progress=terminal() and not args.json)
                print(json.dumps(res, indent=1)) if args.json else print(format_map(res))
                return 0
            if args.sweeps:
                from .study.throughput import format_throughput, measure

                res = measure(progress=terminal() and not args.json)
                print(json.dumps(res, indent=1)) if args.json else print(format_throughput(res))
                return 0
            for option, target, folder in (("--plot", args.plot, True), ("--csv", args.csv, False)):
                check_writable(option, target, folder)  # before minutes of measuring, not after
            res = bench(repeats=max(1, args.repeats), large=args.large, peers=not args.no_peers,
                        show_progress=terminal() and not args.json)
            try:
                if args.plot:
                    from .bench import plot_bench

                    res["plots"] = plot_bench(res, args.plot)
                if args.csv:
                    from .bench import write_csv

                    write_csv(res, args.csv)
            except OSError as exc:
                raise ExportError(f"bench: cannot write {exc.filename or 'the output'}: {exc.strerror}; "
                                  "expected a writable directory (--plot) or file path (--csv)") from None
            print(json.dumps(res, indent=1)) if args.json else print(format_bench(res))
    except BrokenPipeError:
        raise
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
