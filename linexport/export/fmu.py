r"""FMI 3.0 model-exchange FMUs, built with CasADi's own FMU export: linear plants and nonlinear mechanisms.

:func:`export_fmu` turns a python-control StateSpace (from
``Linearization.to_statespace()``) into an FMU: a ``casadi.DaeBuilder`` with one
continuous state per state of the plant, ẋ = A x + B δu, y = C x + D δu, is
exported (``export_fmu``), compiled with the FMI 3 headers that ship with FMPy
(``compile_fmu``, the system C compiler) and packed (``pack_fmu``).
:func:`export_nonlinear_fmu` does the same with the penalty ODE of Eq. 12
(:func:`linexport.linearize.ucs.penalty_ode`), its states starting at the penalty equilibrium.

CasADi 3.8's exporter is experimental; its model description needs three
repairs before it validates (FMPy) and accepts initial states, and gets a
DefaultExperiment, all made on the generated ``modelDescription.xml`` before packing:

1. it declares ``variableNamingConvention="structured"`` but names helper
   variables ``__assign__der(x)__``, which that convention forbids: the
   convention is set to ``"flat"``;
2. states are ``initial="calculated"`` without start values, so an importer
   cannot set the initial state: they become ``initial="exact"`` with the start
   values the generated code itself uses (0, the operating point, for a linear
   plant; the penalty equilibrium for a mechanism);
3. linexport's metadata (operating point, method, model) is added as the
   ``description`` and as an ``Annotations`` element;
4. a ``DefaultExperiment``: :data:`DEFAULT_STOP_TIME`, and the tolerance
   :data:`DEFAULT_TOLERANCE` for a linear plant, :func:`penalty_tolerance` for a
   mechanism (the rounding level of its accelerations; see there), at the
   penalty factor :func:`fmu_penalty` chooses for ``alpha="auto"``.

FMPy's CVode, like most importers, takes the DefaultExperiment's tolerance as
its relative tolerance and the tolerance times each state's nominal value as
the absolute one.  CasADi's generated ``fmi3GetNominalsOfContinuousStates``
returns 1 for every state (a ``nominal`` attribute in the model description
would not reach the binary), so the absolute tolerance is the tolerance in the
model's own units (m, rad, m/s).

Limits of the exporter, as found: FMI 3.0 model exchange only (no FMU 2, no
co-simulation), no event handling, binaries for the building platform only;
the generated code writes to the current directory, so the build runs in a
temporary directory that is removed afterwards.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import pathlib
import re
import shutil
import xml.sax.saxutils as saxutils

import numpy as np

from ..errors import ExportError
from .atomic import atomic_target, build_directory

__all__ = ["FMUPenalty", "PenaltyTrial", "export_fmu", "export_nonlinear_fmu", "fmu_penalty", "penalty_tolerance",
           "sanitize_identifier"]

_IDENT = re.compile(r"[^A-Za-z0-9_]")


def sanitize_identifier(name: str, what: str = "model name") -> str:
    """A C identifier from ``name`` (invalid characters become '_'), or ExportError if nothing usable is left."""
    if not isinstance(name, str):
        raise ExportError(f"{what}: expected a string, received {type(name).__name__}")
    ident = _IDENT.sub("_", name.strip())
    ident = re.sub(r"_+", "_", ident).strip("_")
    if not ident or not ident[0].isalpha():
        raise ExportError(f"{what} {name!r} cannot be made a C identifier (it must start with a letter)")
    return ident[:64]


@contextlib.contextmanager
def _in_directory(path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def _fmi3_headers() -> str:
    import fmpy

    root = pathlib.Path(fmpy.__file__).parent / "c-code"
    if not (root / "fmi3Functions.h").is_file():
        raise ExportError("the FMI 3 headers (fmi3Functions.h) were not found in the FMPy installation")
    return str(root)


#: The DefaultExperiment's stop time [s], the same for every FMU.
DEFAULT_STOP_TIME = 10.0
#: The DefaultExperiment's tolerance of a linear FMU, and the tightest one :func:`penalty_tolerance` gives.  A
#: linear FMU's derivatives A x + B δu are sums of products, accurate to a few ulps of |A||x| + |B||δu|: four
#: orders of magnitude below this tolerance for plants of up to hundreds of states.
DEFAULT_TOLERANCE = 1e-12


def _condition(M_p) -> float:
    """κ₂(M_p): singular values up to DENSE_MAX rows, else the extreme eigenvalues of the symmetric M_p."""
    import scipy.sparse.linalg as spla

    from ..matrices import to_csc, to_dense, use_dense

    n = M_p.shape[0]
    try:
        if use_dense(n):
            sv = np.linalg.svd(to_dense(M_p), compute_uv=False)
            largest, smallest = sv[0], sv[-1]
        else:
            A, v0 = to_csc(M_p), np.ones(n)
            largest = abs(spla.eigsh(A, k=1, which="LM", v0=v0, return_eigenvectors=False)[0])
            smallest = abs(spla.eigsh(A, k=1, sigma=0.0, which="LM", v0=v0, return_eigenvectors=False)[0])
    except (np.linalg.LinAlgError, RuntimeError) as exc:  # ARPACK's errors and a singular shift-invert
        raise ExportError(f"nonlinear FMU export: the condition of the penalty mass matrix M_p could not be "
                          f"computed ({exc})") from None
    return float(largest / smallest) if smallest > 0 else np.inf


def penalty_tolerance(M_p, penalty_error: float) -> tuple[float, float]:
    r"""The DefaultExperiment tolerance of a nonlinear FMU with penalty mass matrix ``M_p``, and κ₂(M_p).

    Parameters
    ----------
    M_p : array or sparse matrix
        M + Φ_qᵀΞΦ_q at the FMU's start state (symmetric positive definite).
    penalty_error : float
        The penalty formulation's own relative error, 1/R with R = α max|Φ_q|² / max|M| the penalty mass
        ratio (``inf`` without constraints).  Measured on the four-bar (UCS's eigenvalue errors): 1.1e-7 to
        2.8e-7 at R = 1e7 (the linearization's ``alpha="auto"``), 1.9e-5 to 6.6e-5 at α = 1e4 (R = 6e4).

    Returns
    -------
    tolerance : float
        max(eps · κ₂(M_p), :data:`DEFAULT_TOLERANCE`), rounded up to one significant digit.
    kappa : float
        κ₂(M_p), the 2-norm condition number.

    Raises
    ------
    ExportError
        If M_p is singular (the penalty ODE has no unique acceleration), or if eps · κ₂(M_p) exceeds
        ``penalty_error``.

    Notes
    -----
    The FMU computes q̈ = −M_p⁻¹ H3 with a backward-stable solve (Householder QR,
    :func:`linexport.penalty_ode`), so the relative rounding error of its accelerations is of order
    eps · κ₂(M_p) (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., Ch. 7 and 19), and
    M_p is ill-conditioned by design: the linearization's ``alpha="auto"`` makes the penalty mass
    :data:`~linexport.linearize.ucs.ALPHA_RATIO` = 1e7 times the mechanism's.  Measured at moving states,
    the rounding was 0.4–0.7 times eps · κ₂ on the four-bar, the slider-crank and the cart-pole.

    CVode's error test asks the local error of each velocity, of order h |δq̈| for rounding δq̈ in q̈, to
    stay within tol (|v| + 1) (FMPy's absolute tolerance is tol times the nominal value, 1 in CasADi's
    FMUs).  With tol below the relative rounding eps κ₂ only steps h shorter than (tol / eps κ₂) times the
    motion's time scale |v| / |q̈| pass, and the 500 steps FMPy allows per output interval run out
    (``mxstep steps taken before reaching tout``): at 1e-12, the former tolerance of every FMU, the
    cart-pole (κ₂ = 4.3e8) stopped at t = 1.08 s under a force step of 0.1 N.  At tol ≥ eps κ₂ rounding
    never asks for steps shorter than the motion's own time scale, whatever the importer's step limits.
    This costs none of the accuracy the FMU has: the penalty formulation differs from the constrained
    mechanism by ``penalty_error``, 1e-7 at R = 1e7, and eps κ₂ is 2e-9 to 1e-7 there on the rigid gallery
    models.  Where eps κ₂ exceeds ``penalty_error`` the FMU's accelerations are rounded more than the model
    is approximate, and the penalty is refused: the flexible pendulum (n_p = 2) at α = 1.4e9 (R = 1e7,
    κ₂ = 3.2e11, eps κ₂ = 7e-5) drifted 4e-4 m at rest at tolerance 1e-6 in 24 000 steps and 2e-7 m at
    1e-9, where at α = 1e7 (eps κ₂ = 5e-7, penalty error 1.4e-5) it stays at rest to 3e-11 m at every
    tolerance from 2e-7 to 1e-12.  Lowering α lowers κ₂ in proportion and raises the penalty error as
    1/α; :func:`fmu_penalty` makes that choice for ``alpha="auto"``.

    κ₂ is that of the start state; evaluated densely (singular values) up to
    :data:`~linexport.matrices.DENSE_MAX` rows, else from the extreme eigenvalues of the symmetric M_p
    (ARPACK, shift-invert at 0 for the smallest).
    """
    kappa = _condition(M_p)
    noise = np.finfo(float).eps * kappa
    if not noise < 1.0:
        raise ExportError(f"nonlinear FMU export: the penalty mass matrix M_p = M + Φ_qᵀΞΦ_q is singular "
                          f"(condition {kappa:.1e}): the penalty ODE has no unique acceleration; every coordinate "
                          "without mass must be fixed by the constraints")
    if noise > penalty_error:
        raise ExportError(f"nonlinear FMU export: the accelerations carry a relative rounding error of up to "
                          f"eps·cond(M_p) = {noise:.1e}, more than the penalty formulation's own error "
                          f"({penalty_error:.1e}): no integration tolerance is both meaningful and attainable; "
                          "lower alpha (the rounding falls in proportion, the penalty error rises as 1/alpha)")
    exponent = int(np.floor(np.log10(noise)))
    rounded = float(f"{np.ceil(noise / 10.0**exponent):.0f}e{exponent}")  # one digit, up: 6.8e-9 -> 7e-9
    return max(rounded, DEFAULT_TOLERANCE), kappa


#: ``alpha="auto"`` of a nonlinear FMU steps α down from the linearization's automatic value by this factor
#: (√10: the chosen penalty's error plus rounding is within 1.74 of the best when κ₂(M_p) ∝ α, see fmu_penalty).
AUTO_ALPHA_STEP = float(np.sqrt(10.0))
#: ... and at most this many times: four decades, down to a penalty mass ratio R = 1e3 (penalty error 1e-3)
#: from the linearization's R = ALPHA_RATIO = 1e7.
AUTO_ALPHA_STEPS = 8


@dataclasses.dataclass(frozen=True)
class PenaltyTrial:
    """One penalty factor tried by :func:`fmu_penalty`: α, its penalty error 1/R and rounding eps κ₂(M_p)."""

    alpha: float
    penalty_error: float
    rounding: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class FMUPenalty:
    """The penalty a nonlinear FMU integrates, as chosen by :func:`fmu_penalty`.

    Attributes
    ----------
    options : UCSOptions
        The penalty options (α resolved to a number).
    operating_point : OperatingPoint
        The penalty equilibrium at ``options``: the FMU's start state.
    tolerance : float
        The DefaultExperiment's tolerance (:func:`penalty_tolerance`).
    cond_M_p : float
        κ₂(M_p) at the start state.
    penalty_error : float
        1/R, R = α max|Φ_q|² / max|M| (``inf`` without constraints).
    rounding : float
        eps · κ₂(M_p), the relative rounding of the FMU's accelerations.
    rule : str
        ``"given"`` (an explicit α, or the α a penalty-equilibrium ``op`` was computed for), ``"auto"`` (the
        linearization's automatic α, which the ODE carries) or ``"auto-lowered"``.
    alpha_linearization : float
        The α of the linearization (:meth:`linexport.UCSOptions.resolved`) at the same point.
    reason : str
        Why α is what it is, in words (recorded in the FMU's description).
    trials : tuple of PenaltyTrial
        The factors tried, from ``alpha_linearization`` down to the chosen one.
    """

    options: object
    operating_point: object
    tolerance: float
    cond_M_p: float
    penalty_error: float
    rounding: float
    rule: str
    alpha_linearization: float
    reason: str
    trials: tuple

    @property
    def alpha(self) -> float:
        """The chosen penalty factor α."""
        return float(self.options.alpha)

    def annotation(self) -> dict:
        """The record in the FMU's ``org.linexport`` annotation (key ``"alpha_choice"``)."""
        return {"rule": self.rule, "alpha": self.alpha, "alpha_linearization": self.alpha_linearization,
                "penalty_error": self.penalty_error, "rounding": self.rounding, "tolerance": self.tolerance,
                "cond_M_p": self.cond_M_p, "reason": self.reason, "trials": [t.as_dict() for t in self.trials]}


def _penalty_state(mech, op, opts):
    """The penalty equilibrium at ``opts`` (``op`` itself if it is one), M_p there and the penalty error 1/R."""
    from ..equilibrium import penalty_equilibrium
    from ..terms import first_order_terms, penalty_function

    op_p = op if op.kind == "penalty" else penalty_equilibrium(mech, op, alpha=opts.alpha, omega=opts.omega)
    zeros = np.zeros(mech.n)
    M_p = penalty_function(mech)(op_p.q, zeros, zeros, op_p.u, mech.parameter_values, 0.0,
                                 *opts.matrices(mech.m))[3]
    T = first_order_terms(mech, op_p.q, zeros, op_p.u, 0.0, np.zeros(mech.m))
    ratio = opts.alpha * float(abs(T.phi_q).max()) ** 2 / float(abs(T.M).max()) if mech.m else 0.0
    return op_p, M_p, (1.0 / ratio if ratio > 0 else np.inf)


def fmu_penalty(mech, op=None, **penalty) -> FMUPenalty:
    r"""The penalty factor α, start state and tolerance of :func:`export_nonlinear_fmu`.

    Parameters
    ----------
    mech : Mechanism
    op : OperatingPoint, optional
        The constrained equilibrium (or a penalty equilibrium, whose α is then taken); default:
        :func:`linexport.static_equilibrium`.
    penalty : alpha, xi, omega
        Penalty parameters (:class:`linexport.UCSOptions`); ``alpha="auto"`` (the default) chooses α by the
        rule below, any other α is taken as given.

    Returns
    -------
    FMUPenalty
        The chosen options, start state, tolerance, the rounding and penalty error behind them, and the
        factors tried.

    Raises
    ------
    ExportError
        A given α whose rounding exceeds its penalty error (:func:`penalty_tolerance`), or, with
        ``alpha="auto"``, no α in the :data:`AUTO_ALPHA_STEPS` steps whose rounding is within its penalty
        error; a singular M_p.
    ConvergenceError
        No penalty equilibrium near the constrained one at an α the rule needs (Andrews' mechanism at its
        automatic α, 4.7e5, and below).

    Notes
    -----
    The FMU's penalty ODE departs from the constrained mechanism by two relative errors: the penalty error
    e_p(α) = 1/R, R = α max|Φ_q|² / max|M|, falling as 1/α, and the rounding of its accelerations
    e_r(α) = eps κ₂(M_p), M_p = M + αΦ_qᵀΦ_q (:func:`penalty_tolerance`), which grows with α, in proportion
    once the penalty mass dominates (κ₂(M_p) → α λ_max(Φ_qᵀΦ_q) / λ_min(ZᵀMZ), Z an orthonormal basis of
    the null space of Φ_q: the largest eigenvalue grows with α, the smallest tends to M's smallest on the
    motions the constraints allow).  The FMU is only as good as the larger of the two, and
    its tolerance, e_r, is meaningful only where e_r ≤ e_p.  The linearization's automatic α,
    α₀ = :data:`~linexport.linearize.ucs.ALPHA_RATIO` · max|M| / max|Φ_q|² (R = 1e7), is chosen for its
    eigenvalues, which it reads off a matrix pencil and not off an integration.  The FMU takes

    .. math::
        \alpha = \alpha_0 \, 10^{-j/2}, \qquad
        j = \min\{\, j \ge 0 : e_r(\alpha_0 10^{-j/2}) \le e_p(\alpha_0 10^{-j/2}) \,\},
        \quad j \le \text{AUTO\_ALPHA\_STEPS},

    each at its own penalty equilibrium, computed from the constrained one
    (:func:`linexport.penalty_equilibrium`, which must find one nearby: a penalty softer than one without
    a nearby equilibrium is not tried).  So α = α₀ wherever α₀ can be carried (every rigid gallery model:
    the FMU then integrates the very equations the UCS linearization linearizes), and otherwise α is
    lowered just far enough.

    That is the minimum of e_p + e_r over α ≤ α₀ to within a stated factor.  Where α₀ is kept (j = 0),
    e_p + e_r ≥ e_p(α) ≥ e_p(α₀) for every α ≤ α₀, so α₀ is within 1 + e_r(α₀)/e_p(α₀) ≤ 2 of the minimum
    (1.02 to 1.95 on the rigid gallery models).  Where α is lowered (j ≥ 1), e_r(α_c) = e_p(α_c) at some
    α_c with α_c/√10 < α ≤ α_c (e_r increasing with α, e_p = c/α decreasing), and e_p + e_r ≥ e_p(α_c)
    for every α (one of the two terms is at least its value at the crossing), while at the chosen α
    e_p + e_r ≤ 2 e_p(α) = 2 e_p(α_c) α_c/α < 2√10 e_p(α_c): within 2√10 = 6.3 of the minimum for any
    increasing e_r.  When e_r ∝ α (measured on the flexible pendulum: 7.09e-5, 7.09e-6, 7.09e-7 at
    α₀, α₀/10, α₀/100), e_p + e_r = e_p(α_c) (t + 1/t) with t = α_c/α ∈ [1, √10), against the minimum
    2 e_p(α_c) at α_c: within (√10 + 1/√10)/2 = 1.74.  α is never raised above α₀ (where a dominant e_p
    would fall further): wherever the ODE carries α₀, the FMU and the UCS linearization share one penalty.

    Measured (R, e_p, e_r at the choice): the rigid gallery models keep α₀ (R = 1e7, e_r 2e-9 to 9.5e-8);
    the flexible pendulum, n_p = 2: α₀ = 1.41e9 (e_r = 7.1e-5), chosen 4.47e7 = α₀/10^1.5 (R = 3.2e5,
    e_p = 3.2e-6, e_r = 2.2e-6; the sum 5.4e-6 against 8.1e-6 one step up); n_p = 10: chosen
    1.41e6 = α₀/1000 (R = 1e4, e_p = 1e-4, e_r = 3e-5).
    """
    from ..equilibrium import OperatingPoint, static_equilibrium
    from ..errors import ConvergenceError
    from ..linearize import get_method
    from ..model import Mechanism

    if not isinstance(mech, Mechanism):
        raise ExportError(f"nonlinear FMU export: expected a linexport.Mechanism, received {type(mech).__name__}")
    if op is not None and not isinstance(op, OperatingPoint):
        raise ExportError(f"nonlinear FMU export: op: expected an OperatingPoint, received {type(op).__name__}")
    opts = get_method("ucs").options(**penalty)
    auto = opts.alpha == "auto"
    if op is None:
        op = static_equilibrium(mech)
    opts = opts.resolved(mech, op)
    alpha0 = float(opts.alpha)
    if not auto or op.kind == "penalty":
        op_p, M_p, error = _penalty_state(mech, op, opts)
        try:
            tolerance, kappa = penalty_tolerance(M_p, error)
        except ExportError as exc:
            if auto:  # a penalty equilibrium fixes alpha: the rule needs the constrained equilibrium
                raise ExportError(f"{exc}; op is a penalty equilibrium, which fixes alpha={alpha0:g}: pass the "
                                  "constrained equilibrium for alpha='auto' to choose a lower alpha") from None
            raise
        noise = np.finfo(float).eps * kappa
        reason = ("the alpha of the penalty equilibrium given as op" if auto else "alpha given") + \
            f"; eps cond(M_p) = {noise:.2g} <= penalty error {error:.2g}"
        return FMUPenalty(opts, op_p, tolerance, kappa, error, noise, "given", alpha0, reason,
                          (PenaltyTrial(alpha0, error, noise),))
    trials = []
    for j in range(AUTO_ALPHA_STEPS + 1):
        trial = dataclasses.replace(opts, alpha=alpha0 / AUTO_ALPHA_STEP**j)
        try:
            op_p, M_p, error = _penalty_state(mech, op, trial)
        except ConvergenceError as exc:
            if not trials:
                raise ConvergenceError(f"nonlinear FMU export at alpha='auto' (the linearization's "
                                       f"{alpha0:.3g}): {exc}") from None
            raise ConvergenceError(
                f"nonlinear FMU export, alpha='auto': {_trail(trials)}, each more than its penalty error, and at "
                f"alpha={trial.alpha:.3g} {exc}") from None
        kappa = _condition(M_p)
        noise = np.finfo(float).eps * kappa
        trials.append(PenaltyTrial(float(trial.alpha), error, noise))
        if noise <= error:
            break
    else:
        try:
            penalty_tolerance(M_p, error)  # raises: singular, or the rounding exceeds the penalty error
        except ExportError as exc:
            raise ExportError(f"{exc}; alpha='auto' lowered alpha {AUTO_ALPHA_STEPS} times by sqrt(10) from "
                              f"{alpha0:.3g} ({_trail(trials)}) and found none the ODE can carry") from None
    tolerance, kappa = penalty_tolerance(M_p, error)
    if j == 0:
        return FMUPenalty(trial, op_p, tolerance, kappa, error, noise, "auto", alpha0,
                          f"alpha='auto': the linearization's alpha; eps cond(M_p) = {noise:.2g} <= penalty error "
                          f"{error:.2g}", tuple(trials))
    first, last = trials[0], trials[-2]
    reason = (f"alpha='auto' lowered from the linearization's {alpha0:.3g} by sqrt(10)^{j}: there eps cond(M_p) = "
              f"{first.rounding:.2g} exceeds the penalty error {first.penalty_error:.2g}"
              + (f", and still {last.rounding:.2g} > {last.penalty_error:.2g} at {last.alpha:.3g}" if j > 1 else "")
              + f"; at {trial.alpha:.3g} eps cond(M_p) = {noise:.2g} <= penalty error {error:.2g}")
    return FMUPenalty(trial, op_p, tolerance, kappa, error, noise, "auto-lowered", alpha0, reason, tuple(trials))


def _trail(trials) -> str:
    return "; ".join(f"eps cond(M_p) = {t.rounding:.2g} at alpha={t.alpha:.3g} (penalty error {t.penalty_error:.2g})"
                     for t in trials)


def state_names(states, inputs, outputs) -> list[str]:
    """The one naming rule of both FMUs: inputs and outputs keep their names; a state named like one of them
    is prefixed ``x_`` (MCS's state ``phi`` and the nonlinear FMU's coordinate ``phi`` are also outputs)."""
    taken = set(inputs) | set(outputs)
    return [f"x_{s}" if s in taken else s for s in states]


def _repair(xml: str, states: list[str], x0: np.ndarray, description: str, annotation: str,
            tolerance: float) -> str:
    xml = xml.replace('variableNamingConvention="structured"', 'variableNamingConvention="flat"')
    experiment = (f'    <DefaultExperiment startTime="0.0" stopTime="{DEFAULT_STOP_TIME!r}" '
                  f'tolerance="{tolerance!r}"/>\n    <ModelVariables>')
    xml = xml.replace("    <ModelVariables>", experiment, 1)
    for name, value in zip(states, x0):
        pattern = re.compile(r'<Float64 initial="calculated" name="%s" valueReference="(\d+)"/>' % re.escape(name))
        xml, count = pattern.subn(r'<Float64 initial="exact" start="%r" name="%s" valueReference="\1"/>'
                                  % (float(value), name), xml)
        if count != 1:
            raise ExportError(f"FMU export: state {name!r} not found in CasADi's model description")
    xml = xml.replace('modelName=', f'description={saxutils.quoteattr(description)} modelName=', 1)
    ann = ('    <Annotations>\n        <Annotation type="org.linexport">'
           f"{saxutils.escape(annotation)}</Annotation>\n    </Annotations>\n")
    return xml.replace("</fmiModelDescription>", ann + "</fmiModelDescription>")


def export_fmu(system, path, *, overwrite: bool = False, absolute: bool = False,
               name: str | None = None) -> pathlib.Path:
    """Write a continuous-time StateSpace as an FMI 3.0 model-exchange FMU.

    Parameters
    ----------
    system : control.StateSpace
        Continuous time, e.g. ``lin.to_statespace()``; its names (sanitised to
        identifiers) become the FMU's variable names; a state named like an
        input or output is prefixed ``x_``.
    path : str or Path
        The ``.fmu`` file (written atomically; ``overwrite`` to replace one).
    absolute : bool
        Expose absolute values u = u0 + δu and y = y0 + δy (from the plant's
        operating point) instead of deviations.
    name : str, optional
        Model identifier (sanitised to a C identifier); default: the model name.

    The states start at 0 (the operating point; the generated code's own
    default, so the declared start value must be 0); an importer sets other
    initial states as start values (e.g. FMPy's ``start_values``).
    """
    import casadi as ca
    import control as ct

    from .files import metadata

    if not isinstance(system, ct.StateSpace):
        raise ExportError(f"FMU export: expected a control.StateSpace, received {type(system).__name__}")
    if system.dt not in (0, None):
        raise ExportError("FMU export: a continuous-time StateSpace is expected (an FMU integrates it itself)")
    path = _check_target(path, overwrite)
    meta = metadata(system)
    ident = sanitize_identifier(name or meta.get("model") or path.stem)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    unames = [sanitize_identifier(s, "input name") for s in system.input_labels]
    ynames = [sanitize_identifier(s, "output name") for s in system.output_labels]
    snames = state_names([sanitize_identifier(s, "state name") for s in system.state_labels], unames, ynames)
    labels = [*snames, *unames, *ynames]
    if len(set(labels)) != len(labels):
        raise ExportError("FMU export: state, input and output names must be distinct after sanitising")
    u0 = np.asarray(meta.get("u0", np.zeros(nu)), dtype=float).ravel() if absolute else np.zeros(nu)
    y0 = np.asarray(meta.get("y0", np.zeros(ny)), dtype=float).ravel() if absolute else np.zeros(ny)
    if absolute and (u0.size != nu or y0.size != ny):
        raise ExportError("FMU export: absolute=True needs the plant's operating point (u0, y0) in its metadata")
    x_start = np.zeros(nx)
    description = (f"linexport {meta.get('method', '').upper()} linearization of {meta.get('model', '?')} "
                   f"({'absolute' if absolute else 'deviation'} inputs and outputs)")
    annotation = json.dumps({k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
                             for k, v in meta.items()}, default=str)
    def equations(dae):
        x = [dae.add(s, "local", "continuous", {}) for s in snames]
        u = [dae.add(s, "input", "continuous", {}) for s in unames]
        y = [dae.add(s, "output", "continuous", {}) for s in ynames]
        du = [ui - u0i for ui, u0i in zip(u, u0)]

        def row(M, i, vec):
            return sum((float(M[i, j]) * vec[j] for j in np.flatnonzero(M[i])), ca.MX(0))

        for i in range(nx):
            dae.eq(dae.der(x[i]), row(A, i, x) + row(B, i, du))
        for i in range(ny):
            dae.eq(y[i], row(C, i, x) + row(D, i, du) + float(y0[i]))

    return _build(ident, equations, snames, x_start, description, annotation, DEFAULT_TOLERANCE, path)


def _check_target(path, overwrite) -> pathlib.Path:
    path = pathlib.Path(path).absolute()  # the build runs in its own directory: a relative name would land there
    if path.suffix.lower() != ".fmu":
        raise ExportError(f"FMU export: expected a .fmu file name, received {path.name!r}")
    if path.exists() and not overwrite:
        raise ExportError(f"FMU export: {path} exists; pass overwrite=True (--overwrite) to replace it")
    if not path.parent.is_dir():
        raise ExportError(f"FMU export: directory {path.parent} does not exist")
    if (shutil.which("gcc") or shutil.which("cc")) is None:
        raise ExportError("FMU export needs a C compiler (gcc or cc) on the PATH; none was found")
    return path


def _build(ident, equations, snames, x_start, description, annotation, tolerance, path) -> pathlib.Path:
    """Export, compile, repair and pack in a temporary directory; then move the FMU into place atomically."""
    import casadi as ca

    try:
        with build_directory("fmu") as build, _in_directory(build):
            dae = ca.DaeBuilder(ident)
            equations(dae)
            for name, value in zip(snames, x_start):
                dae.set_start(name, float(value))  # the generated code's own default initial state
            files = dae.export_fmu({"no_warning": True})
            files = dae.compile_fmu(files, {"include_dirs": [_fmi3_headers()]})
            md = pathlib.Path("modelDescription.xml")
            md.write_text(_repair(md.read_text(), snames, x_start, description, annotation, tolerance))
            tmp_fmu = os.path.join(build, f"{ident}.fmu")
            dae.pack_fmu(files, {"path": tmp_fmu})
            with open(tmp_fmu, "rb") as packed, atomic_target(path) as fh:
                shutil.copyfileobj(packed, fh)
    except RuntimeError as exc:
        raise ExportError(f"FMU export: CasADi failed ({str(exc).strip().splitlines()[-1]})") from None
    except OSError as exc:
        raise ExportError(f"FMU export: cannot write {path}: {exc.strerror or exc}") from None
    return path


def export_nonlinear_fmu(mech, path, *, op=None, overwrite: bool = False, name: str | None = None,
                         **penalty) -> pathlib.Path:
    r"""The nonlinear mechanism as an FMI 3.0 model-exchange FMU: the penalty (UCS) ODE of Eq. 12.

    States q and q̇ (named after the coordinates, velocities ``<q>_dot``; a
    state named like an output is prefixed ``x_``, the rule of both FMUs),
    the model's inputs, its outputs (reaction forces excepted), and its
    parameters as tunable FMU parameters at their current values.  The states
    start at the penalty formulation's static equilibrium (computed from
    ``op`` or from the model's default guess), where the ODE is at rest.
    These are the UCS equations, the one formulation that is an ODE in the
    coordinates themselves (MCS needs a coordinate partition that may change
    along a motion, RCS is an index-3 DAE).

    Parameters
    ----------
    mech : Mechanism
        SX or MX graph (the generated code solves M_p q̈ = −H3 by Householder QR).
    path : str or Path
        The ``.fmu`` file (written atomically; ``overwrite`` to replace one).
    op : OperatingPoint, optional
        The constrained (or penalty) equilibrium to start from; default: :func:`linexport.static_equilibrium`.
    name : str, optional
        Model identifier (sanitised to a C identifier); default: the model name.
    penalty : alpha, xi, omega
        Penalty parameters (:class:`linexport.UCSOptions`).  ``alpha="auto"`` (the default) is the
        linearization's automatic α where the ODE can carry it, else the largest α below it, in steps of
        √10, whose rounding eps · cond(M_p) stays within its penalty error (:func:`fmu_penalty`, where the
        rule and its maths are); an explicit α is taken as given.

    Returns
    -------
    Path
        The FMU written.  The α it integrates, the tolerance, and why (the rule applied, the linearization's
        α, the rounding and penalty error of each α tried) are in its model description: the
        ``description`` says it in words, the ``org.linexport`` annotation (JSON) holds them under
        ``"penalty"`` and ``"alpha_choice"`` (:meth:`FMUPenalty.annotation`).  :func:`fmu_penalty` returns
        the same choice without building.

    Raises
    ------
    ExportError
        A time-dependent model; names that clash after sanitising; a penalty mass matrix that is singular,
        or, at an explicit α, so ill-conditioned that its rounding exceeds the penalty error
        (:func:`penalty_tolerance`; lower alpha, or leave it "auto"); at ``alpha="auto"``, no α within
        four decades of the linearization's that the ODE can carry; no C compiler.
    ConvergenceError
        No penalty equilibrium near the constrained one at an α the rule needs (Andrews' mechanism, at its
        automatic α 4.7e5 and up to alpha = 1e8).

    Notes
    -----
    The DefaultExperiment is 10 s at the tolerance of :func:`penalty_tolerance`, eps · cond(M_p) at the
    start (7e-9 for the four-bar, N = 1; 2e-9 to 1e-7 on the rigid gallery models, which keep the
    linearization's α; 3e-6 on the flexible pendulum, n_p = 2, at α = 4.47e7 chosen by "auto"), recorded
    with cond(M_p) in the description and the annotation.  At rest the FMU stays within what that
    tolerance admits: CVode keeps each step's local error within tol (|y| + 1) in the root mean square over
    the 2n states, and at rest takes FMPy's largest step, T/50, so a drift up to 50 √(2n) tol (|y| + 1) is
    integration error (measured on the four-bar, N = 5, tolerance 9e-9: 1.6e-9 to 5e-8 rad under four
    OpenBLAS kernels, against 6.6e-6; the flexible pendulum, n_p = 2, tolerance 3e-6: 9e-6 rad and 5e-5 m
    against 2.7e-3 and 1e-3).

    A tolerance the accelerations can carry is not a motion CVode can follow in FMPy's step limit: the
    flexible pendulum with n_p = 10 exports (α = 1.41e6, tolerance 3e-5) and stays at rest, but under a
    100 N m torque step, with its undamped structural mode at 7.2e3 rad/s, CVode ran out of steps
    (``mxstep``) at t = 4e-3 s at the DefaultExperiment, and within 3e-5 s at tolerances 1e-6 and 1e-8; at
    α = 1.41e5 (tolerance 3e-6) it took 31 s of computing for the first 0.2 s.  That model is left to
    integrators with a larger step budget.
    """
    import casadi as ca

    from ..equilibrium import OperatingPoint, static_equilibrium
    from ..errors import LinexportError
    from ..linearize import penalty_ode
    from ..model import Mechanism

    if not isinstance(mech, Mechanism):
        raise ExportError(f"nonlinear FMU export: expected a linexport.Mechanism, received {type(mech).__name__}")
    if op is not None and not isinstance(op, OperatingPoint):
        raise ExportError(f"nonlinear FMU export: op: expected an OperatingPoint, received {type(op).__name__}")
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
    ident = sanitize_identifier(name or mech.name)
    qn = [sanitize_identifier(c, "coordinate name") for c in mech.coordinates]
    unames = [sanitize_identifier(s, "input name") for s in mech.inputs]
    pnames = [sanitize_identifier(prm.name, "parameter name") for prm in mech.parameters]
    outs = [k for k in mech.outputs if k not in mech.graph.lambda_outputs]
    ynames = [sanitize_identifier(k, "output name") for k in outs]
    snames = state_names(qn + [f"{c}_dot" for c in qn], unames, ynames)
    if len(set([*snames, *unames, *pnames, *ynames])) != len(snames) + len(unames) + len(pnames) + len(ynames):
        raise ExportError("nonlinear FMU export: variable names must be distinct after sanitising")
    h = ca.Function("h", [mech.graph.q, mech.graph.qd, mech.graph.u, mech.graph.p, mech.graph.t],
                    [ca.vertcat(*[mech.graph.outputs[k] for k in outs]) if outs else g.sym(0, 1)])
    x_start = np.concatenate([op_p.q, np.zeros(mech.n)])

    def equations(dae):
        x = [dae.add(s, "local", "continuous", {}) for s in snames]
        u = [dae.add(s, "input", "continuous", {}) for s in unames]
        prm = []
        for pn, value in zip(pnames, mech.parameter_values):
            prm.append(dae.add(pn, "parameter", "tunable", {}))
            dae.set_start(pn, float(value))
        y = [dae.add(s, "output", "continuous", {}) for s in ynames]
        Q, QD = ca.vertcat(*x[:mech.n]), ca.vertcat(*x[mech.n:])
        U = ca.vertcat(*u) if u else ca.MX(0, 1)
        P = ca.vertcat(*prm) if prm else ca.MX(0, 1)
        qdd = acc(Q, QD, U, P, 0.0)  # autonomous (checked above)
        for i in range(mech.n):
            dae.eq(dae.der(x[i]), x[mech.n + i])
            dae.eq(dae.der(x[mech.n + i]), qdd[i])
        if outs:
            Y = h(Q, QD, U, P, 0.0)
            for i, yi in enumerate(y):
                dae.eq(yi, Y[i])

    description = (f"linexport: nonlinear {mech.name} as the penalty ODE of Eq. 12 "
                   f"(alpha={opts.alpha:g}, xi={opts.xi:g}, omega={opts.omega:g}; tolerance {tolerance:g} = "
                   f"eps cond(M_p), cond(M_p) = {kappa:.2e}; {choice.reason})")
    annotation = json.dumps({"model": mech.name, "parameters": mech.parameter_dict, "penalty": {
        "alpha": opts.alpha, "xi": opts.xi, "omega": opts.omega}, "q0": op_p.q.tolist(),
        "tolerance": tolerance, "cond_M_p": kappa, "alpha_choice": choice.annotation()})
    return _build(ident, equations, snames, x_start, description, annotation, tolerance, path)
