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
from ..atomic import file_path
from ._build import write_fmu
from ._description import FMI_VERSIONS, FMU_KINDS
from ._model import linear_model, nonlinear_model, sanitize_identifier, state_names

__all__ = ["FMI_VERSIONS", "FMU_KINDS", "FORMULATIONS", "export_fmu", "export_nonlinear_fmu", "read_annotation",
           "sanitize_identifier", "state_names"]


def _check_options(fmi_version, kind) -> tuple[int, str]:
    if fmi_version not in FMI_VERSIONS and str(fmi_version) not in ("2", "3", "2.0", "3.0"):
        raise ExportError(f"FMU export: fmi_version: expected 2 or 3, received {fmi_version!r}")
    if kind not in FMU_KINDS:
        raise ExportError(f"FMU export: kind: expected one of {', '.join(FMU_KINDS)}, received {kind!r}")
    return int(float(fmi_version)), kind


def _check_target(path, overwrite) -> pathlib.Path:
    from ._build import compiler

    path = file_path(path, "FMU export").absolute()
    if path.suffix.lower() != ".fmu":
        raise ExportError(f"FMU export: expected a .fmu file name, received {path.name!r}")
    if path.exists() and not overwrite:
        raise ExportError(f"FMU export: {path} exists; pass overwrite=True (--overwrite) to replace it")
    if not path.parent.is_dir():
        raise ExportError(f"FMU export: directory {path.parent} does not exist")
    compiler()
    return path


def export_fmu(system, path, *, fmi_version: int = 2, kind: str = "both", overwrite: bool = False,
               absolute: bool = False, name: str | None = None, outputs=None, reduction: str = "auto") -> pathlib.Path:
    """Write a continuous-time linear plant as an FMU.

    Parameters
    ----------
    system : control.StateSpace or Linearization
        Continuous time, e.g. ``lin.to_statespace()``, or the :class:`~linexport.Linearization` itself, realised
        as :meth:`~linexport.Linearization.to_statespace` would (and, unlike a StateSpace of python-control
        0.10, also without inputs and with one output: an autonomous plant, e.g. for a Kalman filter or an
        observer test).  Its names (sanitised to identifiers) become the FMU's variable names; a state named
        like an input or output is prefixed ``x_``.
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
    outputs, reduction
        For a Linearization: as :meth:`~linexport.Linearization.to_statespace`.

    Returns
    -------
    Path
        The FMU.  The states start at 0 (the operating point); an importer sets other initial states as start
        values (they are ``initial="exact"``).
    """
    fmi_version, kind = _check_options(fmi_version, kind)
    path = _check_target(path, overwrite)
    model = linear_model(system, absolute=absolute, name=name, outputs=outputs, reduction=reduction)
    return write_fmu(model, path, fmi_version, kind)


#: The most coordinates a nonlinear FMU is generated for.  CasADi generates the co-simulation step and the
#: directional derivatives of one monolithic graph, whose C grows faster than n²: for the flexible pendulum
#: 7.2 MB at n = 72 (n_p = 10; exported in 24-32 s), 58 MB at n = 312 (n_p = 50; 14 min of CasADi's code
#: generation, then gcc -O2 unfinished after 10 min).  Models assembled from element functions, code-generated
#: once per element type, are the way past it.
MAX_NONLINEAR_COORDINATES = 150
#: The equations a nonlinear FMU integrates (:func:`export_nonlinear_fmu`).
FORMULATIONS = ("auto", "penalty", "baumgarte")


def export_nonlinear_fmu(mech, path, *, op=None, formulation: str = "auto", fmi_version: int = 2,
                         kind: str = "both", overwrite: bool = False, name: str | None = None,
                         stop_time: float | None = None, **penalty) -> pathlib.Path:
    r"""The nonlinear mechanism as an FMU: the penalty (UCS) ODE of Eq. 12, or the index-1 Baumgarte ODE.

    States q and q̇ (named after the coordinates, velocities ``<q>_dot``; a state named like an output is
    prefixed ``x_``, the rule of both FMUs), the model's inputs (starting at the operating point's), its
    outputs (reaction forces excepted), and its parameters as tunable FMU parameters at their current
    values.  The states start at rest at the formulation's static equilibrium.  Both formulations are ODEs in
    the coordinates themselves (MCS needs a coordinate partition that may change along a motion, RCS is an
    index-3 DAE).

    Parameters
    ----------
    mech : Mechanism
        SX or MX graph (the generated code solves for q̈ by sparse Householder QR).
    path : str or Path
        The ``.fmu`` file (written atomically; ``overwrite`` to replace one).
    op : OperatingPoint, optional
        The constrained (or, for the penalty, a penalty) equilibrium to start from; default:
        :func:`linexport.static_equilibrium`.
    formulation : {"auto", "penalty", "baumgarte"}
        ``"penalty"``: the penalty ODE of Eq. 12 (:func:`linexport.export.fmu_penalty` chooses α), the very
        equations the UCS linearization linearizes, valid with redundant constraints and at singular
        configurations.  ``"baumgarte"``: the index-1 ODE of :mod:`linexport.export.fmu_baumgarte`, exact on
        the constraint manifold, at rest at the constrained equilibrium, for Φ_q of full row rank.
        ``"auto"`` (the default): the penalty where its rule finds an α the ODE can carry, else the index-1
        ODE — a fallback, so with a :class:`~linexport.FallbackWarning` and a ``"formulation-fallback"`` note
        in the annotation (Andrews' mechanism; the flexible pendulum at n_p = 50).
    fmi_version, kind
        As :func:`export_fmu`; co-simulation integrates with CasADi's generated Radau IIA step under
        step-doubling error control at the DefaultExperiment tolerance.
    name : str, optional
        The model identifier exactly; default ``<model>_nonlinear_<digest>``.
    stop_time : float, optional
        The DefaultExperiment's stop time [s]; default 10 s (:data:`~linexport.export.fmu_penalty.DEFAULT_STOP_TIME`);
        the CLI takes a gallery model's own (``STOP_TIME``: Andrews' mechanism, driven ever faster by its
        torque, 0.03 s, its benchmark's span).
    penalty : alpha, xi, omega
        Penalty parameters (:class:`linexport.UCSOptions`).  ``alpha="auto"`` (the default) is the
        linearization's automatic α where the ODE can carry it, else the largest α below it, in steps of √10,
        whose rounding eps · cond(M_p) stays within its penalty error (:func:`linexport.export.fmu_penalty`,
        where the rule and its maths are); an explicit α is taken as given (and ``"auto"`` then never falls
        back).  ``xi`` and ``omega`` are the stabilisation of either formulation; the index-1 ODE takes no α.

    Returns
    -------
    Path
        The FMU.  What it integrates, the tolerance and why are in its model description: the
        ``description`` says it in words, the ``org.linexport`` annotation (JSON, :func:`read_annotation`)
        holds ``"formulation"``, ``"tolerance"``, ``"notes"`` and the formulation's record (``"penalty"``
        and ``"alpha_choice"``, or ``"baumgarte"``).

    Raises
    ------
    ExportError
        More than :data:`MAX_NONLINEAR_COORDINATES` coordinates (the flexible pendulum at its default
        n_p = 50); a time-dependent model; names that clash after sanitising; an unknown ``formulation``; the
        penalty's refusals (:func:`linexport.export.fmu_penalty`) where it was asked for; a singular or
        too ill-conditioned KKT matrix where the index-1 ODE was (with ``"auto"``: where neither works);
        no C compiler.
    ConvergenceError
        ``formulation="penalty"``: no penalty equilibrium near the constrained one at an α the rule needs
        (Andrews' mechanism).

    Notes
    -----
    The DefaultExperiment is 10 s at the tolerance of the accelerations' rounding, eps · cond of the matrix
    solved for them (M_p, or the equilibrated KKT matrix) at the start, never below 1e-12, recorded with
    the condition number in the description and the annotation.
    """
    import casadi as ca

    from ...equilibrium import OperatingPoint, static_equilibrium
    from ...errors import ConvergenceError, FallbackWarning, LinexportError, note
    from ...model import Mechanism

    if not isinstance(mech, Mechanism):
        raise ExportError(f"nonlinear FMU export: expected a linexport.Mechanism, received {type(mech).__name__}")
    if op is not None and not isinstance(op, OperatingPoint):
        raise ExportError(f"nonlinear FMU export: op: expected an OperatingPoint, received {type(op).__name__}")
    if formulation not in FORMULATIONS:
        raise ExportError(f"nonlinear FMU export: formulation: expected one of {', '.join(FORMULATIONS)}, "
                          f"received {formulation!r}")
    unknown = sorted(set(penalty) - {"alpha", "xi", "omega"})
    if unknown:
        raise ExportError(f"nonlinear FMU export: unknown option(s) {', '.join(unknown)}; expected alpha, xi, omega")
    if formulation == "baumgarte" and penalty.get("alpha", "auto") != "auto":
        raise ExportError("nonlinear FMU export: formulation='baumgarte' has no penalty; alpha is not used")
    fmi_version, kind = _check_options(fmi_version, kind)
    stop_time = _check_stop_time(stop_time)
    path = _check_target(path, overwrite)
    if mech.n > MAX_NONLINEAR_COORDINATES:
        raise ExportError(f"nonlinear FMU export: {mech.name!r} has {mech.n} coordinates, more than the "
                          f"{MAX_NONLINEAR_COORDINATES} a nonlinear FMU is generated for (its C code, of one "
                          "monolithic graph, grows faster than n²: 58 MB at n = 312); export its linearization "
                          "(an FMU of any size), or a smaller model")
    g = mech.graph
    if ca.depends_on(ca.vertcat(g.f, g.phi, g.h), g.t):
        raise ExportError(f"nonlinear FMU export: {mech.name!r} depends on time explicitly, which is not supported")
    if op is None:
        op = static_equilibrium(mech)
    notes = []
    if formulation == "baumgarte":
        record = _baumgarte(mech, op, penalty, "formulation='baumgarte'")
    else:
        try:
            record = _penalty(mech, op, penalty)
        except (ExportError, ConvergenceError) as exc:
            if formulation == "penalty" or penalty.get("alpha", "auto") != "auto" or op.kind == "penalty":
                raise
            try:
                record = _baumgarte(mech, op, penalty, "formulation='auto': the penalty could not be used")
            except ExportError as exc2:
                raise ExportError(f"nonlinear FMU export: neither formulation can be exported: the penalty: "
                                  f"{exc}; the index-1 ODE: {exc2}") from None
            notes.append(note("formulation-fallback",
                              f"nonlinear FMU of {mech.name!r}: the index-1 Baumgarte ODE, not the penalty ODE of "
                              f"Eq. 12, which could not be used ({exc})", FallbackWarning))
    acc, op_start, tolerance, description, annotation = record
    annotation = {"model": mech.name, "parameters": mech.parameter_dict, **annotation,
                  "q0": np.asarray(op_start.q).tolist(), "tolerance": tolerance,
                  "notes": [n.as_dict() for n in notes]}
    try:
        model = nonlinear_model(mech, acc, op_start, tolerance, name=name, description=description,
                                annotation=annotation, stop_time=stop_time)
    except LinexportError as exc:
        raise ExportError(f"nonlinear FMU export: {exc}") from None
    return write_fmu(model, path, fmi_version, kind)


def _check_stop_time(stop_time) -> float:
    from ..fmu_penalty import DEFAULT_STOP_TIME

    if stop_time is None:
        return DEFAULT_STOP_TIME
    if isinstance(stop_time, bool) or not isinstance(stop_time, (int, float, np.floating)) \
            or not np.isfinite(stop_time) or stop_time <= 0:
        raise ExportError(f"nonlinear FMU export: stop_time: expected a positive number of seconds, "
                          f"received {stop_time!r}")
    return float(stop_time)


def _penalty(mech, op, penalty):
    """(acc, start, tolerance, description, annotation) of the penalty ODE."""
    from ...errors import LinexportError
    from ...linearize import penalty_ode
    from ..fmu_penalty import fmu_penalty

    choice = fmu_penalty(mech, op, **penalty)
    opts, tolerance, kappa = choice.options, choice.tolerance, choice.cond_M_p
    try:
        acc = penalty_ode(mech, opts)
    except LinexportError as exc:
        raise ExportError(f"nonlinear FMU export: {exc}") from None
    description = (f"linexport: nonlinear {mech.name} as the penalty ODE of Eq. 12 "
                   f"(alpha={opts.alpha:g}, xi={opts.xi:g}, omega={opts.omega:g}; tolerance {tolerance:g} = "
                   f"eps cond(M_p), cond(M_p) = {kappa:.2e}; {choice.reason})")
    annotation = {"formulation": "penalty", "penalty": {"alpha": opts.alpha, "xi": opts.xi, "omega": opts.omega},
                  "cond_M_p": kappa, "alpha_choice": choice.annotation()}
    return (lambda q, qd, u, p: acc(q, qd, u, p, 0.0)), choice.operating_point, tolerance, description, annotation


def _baumgarte(mech, op, penalty, reason):
    """(acc, start, tolerance, description, annotation) of the index-1 Baumgarte ODE."""
    from ..fmu_baumgarte import fmu_baumgarte

    choice = fmu_baumgarte(mech, op, xi=penalty.get("xi", 1.0), omega=penalty.get("omega", 10.0), reason=reason)
    description = (f"linexport: nonlinear {mech.name} as the index-1 ODE with Baumgarte stabilisation "
                   f"(xi={choice.xi:g}, omega={choice.omega:g}; tolerance {choice.tolerance:g} = eps cond(DKD), "
                   f"cond(DKD) = {choice.cond_K:.2e}; {choice.reason})")
    annotation = {"formulation": "baumgarte", "baumgarte": choice.annotation()}
    return choice.acceleration(mech), op, choice.tolerance, description, annotation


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
