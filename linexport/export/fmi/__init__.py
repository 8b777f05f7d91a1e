r"""FMUs of linear plants and nonlinear mechanisms, FMI 2.0 and 3.0, model exchange and co-simulation.

The equations are CasADi functions compiled by CasADi's C code generator (:mod:`._model`); the FMI entry
points are linexport's own C layer (``c/lx_fmi2.c``, ``c/lx_fmi3.c`` over ``c/lx_core.h``), ISO C99, every
internal symbol static or prefixed by the model identifier, which carries a digest of the FMU's content.

Co-simulation:

* a **linear plant** steps by the zero-order hold: over a communication step h with the inputs held,
  x(t + h) = Φ x(t) + Γ u + γ, [Φ Γ γ] the top rows of exp([[A, B, c], [0, 0, 0]] h) (c the affine term of
  absolute inputs), computed by scaling and squaring with Padé approximants (Higham 2005, the algorithm of
  SciPy's ``expm``, which python-control's ``c2d(sys, h, 'zoh')`` calls), for whatever h the importer asks,
  cached while h does not change: exact for inputs held over the step;
* a **nonlinear mechanism** (the penalty ODE of Eq. 12) steps with CasADi's code-generated Radau IIA
  collocation (three points, order 5, L-stable), its local error estimated by step doubling and held to the
  DefaultExperiment tolerance in the weighted RMS norm (rtol = atol = tolerance).

The defaults: ``fmi_version=2`` (what most installed importers read) and ``kind="both"`` (one binary with
both interfaces; an importer picks the one it uses).
"""

from __future__ import annotations

import pathlib

import numpy as np

from ...errors import ExportError
from ._build import write_fmu
from ._description import FMI_VERSIONS, FMU_KINDS
from ._model import linear_model, nonlinear_model, sanitize_identifier, state_names

__all__ = ["FMI_VERSIONS", "FMU_KINDS", "export_fmu", "export_nonlinear_fmu", "read_annotation",
           "sanitize_identifier", "state_names"]


def _check_options(fmi_version, kind) -> tuple[int, str]:
    if fmi_version not in FMI_VERSIONS and str(fmi_version) not in ("2", "3", "2.0", "3.0"):
        raise ExportError(f"FMU export: fmi_version: expected 2 or 3, received {fmi_version!r}")
    if kind not in FMU_KINDS:
        raise ExportError(f"FMU export: kind: expected one of {', '.join(FMU_KINDS)}, received {kind!r}")
    return int(float(fmi_version)), kind


def _check_target(path, overwrite) -> pathlib.Path:
    from ._build import compiler

    path = pathlib.Path(path).absolute()
    if path.suffix.lower() != ".fmu":
        raise ExportError(f"FMU export: expected a .fmu file name, received {path.name!r}")
    if path.exists() and not overwrite:
        raise ExportError(f"FMU export: {path} exists; pass overwrite=True (--overwrite) to replace it")
    if not path.parent.is_dir():
        raise ExportError(f"FMU export: directory {path.parent} does not exist")
    compiler()
    return path


def export_fmu(system, path, *, fmi_version: int = 2, kind: str = "both", overwrite: bool = False,
               absolute: bool = False, name: str | None = None) -> pathlib.Path:
    """Write a continuous-time StateSpace as an FMU.

    Parameters
    ----------
    system : control.StateSpace
        Continuous time, e.g. ``lin.to_statespace()``; its names (sanitised to identifiers) become the FMU's
        variable names; a state named like an input or output is prefixed ``x_``.
    path : str or Path
        The ``.fmu`` file (written atomically; ``overwrite`` to replace one).
    fmi_version : {2, 3}
        FMI 2.0 or 3.0.
    kind : {"both", "me", "cs"}
        Model exchange, co-simulation (zero-order hold, exact for held inputs) or both.
    absolute : bool
        Expose absolute values u = u0 + δu and y = y0 + δy (from the plant's operating point) instead of
        deviations.
    name : str, optional
        The model identifier exactly (sanitised to a C identifier); default: ``<model>_<method>_<digest>``,
        unique per content.

    Returns
    -------
    Path
        The FMU.  The states start at 0 (the operating point); an importer sets other initial states as start
        values (they are ``initial="exact"``).
    """
    fmi_version, kind = _check_options(fmi_version, kind)
    path = _check_target(path, overwrite)
    return write_fmu(linear_model(system, absolute=absolute, name=name), path, fmi_version, kind)


def export_nonlinear_fmu(mech, path, *, op=None, fmi_version: int = 2, kind: str = "both",
                         overwrite: bool = False, name: str | None = None, **penalty) -> pathlib.Path:
    r"""The nonlinear mechanism as an FMU: the penalty (UCS) ODE of Eq. 12.

    States q and q̇ (named after the coordinates, velocities ``<q>_dot``; a state named like an output is
    prefixed ``x_``, the rule of both FMUs), the model's inputs (starting at the operating point's), its
    outputs (reaction forces excepted), and its parameters as tunable FMU parameters at their current
    values.  The states start at the penalty formulation's static equilibrium (computed from ``op`` or from
    the model's default guess), where the ODE is at rest.  These are the UCS equations, the one formulation
    that is an ODE in the coordinates themselves (MCS needs a coordinate partition that may change along a
    motion, RCS is an index-3 DAE).

    Parameters
    ----------
    mech : Mechanism
        SX or MX graph (the generated code solves M_p q̈ = −H3 by Householder QR).
    path : str or Path
        The ``.fmu`` file (written atomically; ``overwrite`` to replace one).
    op : OperatingPoint, optional
        The constrained (or penalty) equilibrium to start from; default: :func:`linexport.static_equilibrium`.
    fmi_version, kind
        As :func:`export_fmu`; co-simulation integrates with CasADi's generated Radau IIA step under
        step-doubling error control at the DefaultExperiment tolerance.
    name : str, optional
        The model identifier exactly; default ``<model>_nonlinear_<digest>``.
    penalty : alpha, xi, omega
        Penalty parameters (:class:`linexport.UCSOptions`).  ``alpha="auto"`` (the default) is the
        linearization's automatic α where the ODE can carry it, else the largest α below it, in steps of √10,
        whose rounding eps · cond(M_p) stays within its penalty error (:func:`linexport.export.fmu_penalty`,
        where the rule and its maths are); an explicit α is taken as given.

    Returns
    -------
    Path
        The FMU.  The α it integrates, the tolerance and why are in its model description: the
        ``description`` says it in words, the ``org.linexport`` annotation (JSON, :func:`read_annotation`)
        holds them under ``"penalty"`` and ``"alpha_choice"``.

    Raises
    ------
    ExportError
        A time-dependent model; names that clash after sanitising; a penalty mass matrix that is singular, or,
        at an explicit α, so ill-conditioned that its rounding exceeds the penalty error
        (:func:`linexport.export.penalty_tolerance`); at ``alpha="auto"``, no α within four decades of the
        linearization's that the ODE can carry; no C compiler.
    ConvergenceError
        No penalty equilibrium near the constrained one at an α the rule needs (Andrews' mechanism).

    Notes
    -----
    The DefaultExperiment is 10 s at the tolerance of :func:`linexport.export.penalty_tolerance`,
    eps · cond(M_p) at the start, recorded with cond(M_p) in the description and the annotation.
    """
    import casadi as ca

    from ...equilibrium import OperatingPoint, static_equilibrium
    from ...errors import LinexportError
    from ...linearize import penalty_ode
    from ...model import Mechanism
    from ..fmu_penalty import fmu_penalty

    if not isinstance(mech, Mechanism):
        raise ExportError(f"nonlinear FMU export: expected a linexport.Mechanism, received {type(mech).__name__}")
    if op is not None and not isinstance(op, OperatingPoint):
        raise ExportError(f"nonlinear FMU export: op: expected an OperatingPoint, received {type(op).__name__}")
    fmi_version, kind = _check_options(fmi_version, kind)
    path = _check_target(path, overwrite)
    g = mech.graph
    if ca.depends_on(ca.vertcat(g.f, g.phi, g.h), g.t):
        raise ExportError(f"nonlinear FMU export: {mech.name!r} depends on time explicitly, which is not supported")
    if op is None:
        op = static_equilibrium(mech)
    choice = fmu_penalty(mech, op, **penalty)
    opts, op_p, tolerance, kappa = choice.options, choice.operating_point, choice.tolerance, choice.cond_M_p
    try:
        acc = penalty_ode(mech, opts)
    except LinexportError as exc:
        raise ExportError(f"nonlinear FMU export: {exc}") from None
    description = (f"linexport: nonlinear {mech.name} as the penalty ODE of Eq. 12 "
                   f"(alpha={opts.alpha:g}, xi={opts.xi:g}, omega={opts.omega:g}; tolerance {tolerance:g} = "
                   f"eps cond(M_p), cond(M_p) = {kappa:.2e}; {choice.reason})")
    annotation = {"model": mech.name, "parameters": mech.parameter_dict,
                  "penalty": {"alpha": opts.alpha, "xi": opts.xi, "omega": opts.omega},
                  "q0": np.asarray(op_p.q).tolist(), "tolerance": tolerance, "cond_M_p": kappa,
                  "alpha_choice": choice.annotation()}
    model = nonlinear_model(mech, lambda q, qd, u, p: acc(q, qd, u, p, 0.0), op_p, tolerance, name=name,
                            description=description, annotation=annotation)
    return write_fmu(model, path, fmi_version, kind)


def read_annotation(path) -> dict:
    """linexport's record in an FMU it wrote (the ``org.linexport`` annotation, FMI 2.0 or 3.0)."""
    import json
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        with zipfile.ZipFile(path) as fmu:
            root = ET.fromstring(fmu.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError) as exc:
        raise ExportError(f"{path}: not a readable FMU ({exc})") from None
    node = root.find("Annotations/Annotation[@type='org.linexport']")
    if node is None:
        node = root.find("VendorAnnotations/Tool[@name='org.linexport']/linexport")
    if node is None or not node.text:
        raise ExportError(f"{path}: no org.linexport annotation (not an FMU linexport wrote)")
    return json.loads(node.text)
