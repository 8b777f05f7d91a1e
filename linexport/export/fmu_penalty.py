r"""The penalty a nonlinear FMU integrates: α, its start state and the DefaultExperiment tolerance.

The FMU's penalty ODE (Eq. 12, :func:`linexport.linearize.ucs.penalty_ode`) carries two relative errors, the
penalty formulation's own, 1/R, and the rounding of its accelerations, eps · κ₂(M_p).  :func:`fmu_penalty`
chooses α so that the second stays within the first, and :func:`penalty_tolerance` turns the rounding into the
tolerance of the FMU's DefaultExperiment, the one its co-simulation stepper and an importer's integrator use.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ExportError
from ..matrices import symmetric_condition

__all__ = ["AUTO_ALPHA_STEP", "AUTO_ALPHA_STEPS", "DEFAULT_STOP_TIME", "DEFAULT_TOLERANCE", "FMUPenalty",
           "PenaltyTrial", "fmu_penalty", "penalty_tolerance", "rounding_tolerance"]


#: The DefaultExperiment's stop time [s], the same for every FMU.
DEFAULT_STOP_TIME = 10.0
#: The DefaultExperiment's tolerance of a linear FMU, and the tightest one :func:`penalty_tolerance` gives.  A
#: linear FMU's derivatives A x + B δu are sums of products, accurate to a few ulps of |A||x| + |B||δu|: four
#: orders of magnitude below this tolerance for plants of up to hundreds of states.
DEFAULT_TOLERANCE = 1e-12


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
    kappa = symmetric_condition(M_p, "the penalty mass matrix M_p")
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
    return rounding_tolerance(noise), kappa


def rounding_tolerance(noise: float) -> float:
    """A DefaultExperiment tolerance for accelerations of relative rounding ``noise``: max(noise,
    :data:`DEFAULT_TOLERANCE`) rounded up to one significant digit (6.8e-9 -> 7e-9)."""
    if not noise > DEFAULT_TOLERANCE:
        return DEFAULT_TOLERANCE
    exponent = int(np.floor(np.log10(noise)))
    return float(f"{np.ceil(noise / 10.0**exponent):.0f}e{exponent}")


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
        kappa = symmetric_condition(M_p, "the penalty mass matrix M_p")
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
