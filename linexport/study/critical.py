r"""Critical parameters: where the rightmost eigenvalue's real part crosses zero.

:func:`critical` solves g(p) = max Re s(p) = 0 on a bracket [a, b] with g(a) g(b) < 0 by Newton's method
with the exact derivative g'(p) = Re ds/dp of the rightmost eigenvalue (:func:`.sensitivity`, through the
equilibrium), safeguarded: a step that leaves the current bracket is replaced by bisection, and the bracket
shrinks around the sign change at every step.  The equilibrium is continued from one iterate to the next.
Both a divergence (a real eigenvalue through 0: the four-bar's critical stiffness) and a flutter (a complex
pair through the imaginary axis) are crossings of g.  An undamped system's eigenvalues sit on the imaginary
axis until it loses stability, so Re s does not change sign smoothly there: where an end of the bracket is
marginally stable, the crossing is that of μ = s² instead — a divergence where max Re μ passes 0 (an
imaginary pair ±iω meets at 0 and parts along the real axis; μ = −ω² moves smoothly), a flutter where two
imaginary pairs coalesce and part as a complex quadruple (−min Re (μ_i − μ_j)² passes 0, linearly in the
parameter, where μ has a square-root branch point) — with the exact derivatives dμ = 2 s ds.  Each end of
the bracket is judged by :func:`linexport.stability_verdict` (rounding alone): one end stable (or
marginally, undamped) and the other unstable, or no crossing is bracketed.  Frequencies are in rad/s, as
everywhere in linexport.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..eigen import BOUND_ULPS
from ..equilibrium import static_equilibrium
from ..errors import ConvergenceError, LinexportError, MethodError
from ..model import Mechanism
from ..stability import stability_verdict
from .sensitivity import sensitivity

__all__ = ["CriticalPoint", "critical"]

#: At convergence |Re s| must be below this times the spectrum's scale, else the sign change was a jump.
CROSSING_TOL = 1e-6


@dataclass(frozen=True)
class CriticalPoint:
    """The result of :func:`critical`.

    Attributes
    ----------
    parameter : str
        The parameter solved for; ``value`` its critical value.
    eigenvalue : complex
        The rightmost eigenvalue there (real part ≈ 0); ``frequency`` its |Im| [rad/s] (0: a divergence).
    d_eigenvalue : complex
        Its exact derivative ds/dp there.
    bracket : tuple of float
        The final bracket of the sign change; ``iterations`` the steps taken.
    uncertainty : float
        An estimate of the error of ``value``: the last Newton step, plus what is left of Re s there and
        :data:`~linexport.eigen.BOUND_ULPS` ulps of the spectrum's largest |s| (the eigenvalue's rounding),
        both divided by the slope |Re ds/dp|; ``value`` is printed to it (:func:`linexport.format_value`).
    kind : str
        ``"divergence"`` (a real eigenvalue crosses) or ``"flutter"`` (a complex pair crosses).
    q : ndarray
        The equilibrium at the critical value.
    below, above : str
        The stability verdict (:func:`linexport.stability_verdict`: ``"stable"`` or ``"unstable"``) on the
        side of smaller and of larger parameter values.
    """

    parameter: str
    value: float
    eigenvalue: complex
    frequency: float
    d_eigenvalue: complex
    bracket: tuple[float, float]
    iterations: int
    kind: str
    q: np.ndarray
    below: str
    above: str
    uncertainty: float = math.inf


def critical(mech: Mechanism, parameter: str, bracket: tuple[float, float], *, guess=None, tol: float = 1e-13,
             max_iter: int = 60) -> CriticalPoint:
    """The value of ``parameter`` in ``bracket`` where the rightmost eigenvalue crosses the imaginary axis.

    Parameters
    ----------
    mech : Mechanism
        The mechanism (its other parameter values hold).
    parameter : str
        The parameter to solve for.
    bracket : (a, b)
        An interval over which max Re s changes sign.
    guess : array or mapping, optional
        Equilibrium guess for every iterate (without one: the model's at ``a``, then each equilibrium is
        continued from the previous iterate's).  Near a divergence the equilibrium is ill-determined along
        the mode that loses its stiffness, and a continued one drifts along it by the Newton tolerance
        amplified by 1/stiffness (2e-7 rad at 1e-9 from the four-bar's k_c), which the eigenvalue follows; a
        guess on the branch (the four-bar's upright configuration) avoids that.
    tol : float
        Stop when the step is below ``tol`` · max(1, |p|).
    max_iter : int
        Iterations allowed.

    Raises
    ------
    MethodError
        If both ends of the bracket have the same verdict (max Re s of the same sign), or, undamped, neither
        a divergence nor a flutter is bracketed.
    ConvergenceError
        If it does not converge within ``max_iter`` steps, or an equilibrium is not found.
    """
    names = [p.name for p in mech.parameters]
    if parameter not in names:
        raise MethodError(f"critical: unknown parameter {parameter!r}; expected one of {', '.join(names)}")
    try:
        a, b = (float(x) for x in bracket)
    except (TypeError, ValueError):
        raise MethodError(f"critical: expected a bracket (a, b) of two numbers, received {bracket!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a == b:
        raise MethodError(f"critical: expected a bracket of two different finite values, received {bracket!r}")
    q_last, scale = mech.guess(guess), 0.0  # the last equilibrium, the spectrum's largest |s| so far
    fixed = guess is not None

    def evaluate(p):
        nonlocal q_last, scale
        m = mech.with_parameters(**{parameter: p})
        try:
            op = static_equilibrium(m, q_last)
        except LinexportError as exc:
            raise type(exc)(f"critical: at {parameter} = {p:.15g}: {exc}") from None
        if not fixed:
            q_last = np.asarray(op.q)
        S = sensitivity(m, op, (parameter,))
        scale = max(scale, float(np.max(np.abs(S.eigenvalues), initial=0.0)))
        return S, op

    Sa, _ = evaluate(a)
    Sb, opb = evaluate(b)
    verdicts = {a: stability_verdict(Sa.eigenvalues).kind, b: stability_verdict(Sb.eigenvalues).kind}
    if "marginally stable" in verdicts.values():
        # undamped: the eigenvalues sit on the imaginary axis until a divergence (s² through 0) or a flutter
        # (two imaginary pairs coalesce), so their real parts change sign at neither smoothly
        def decided(ind):  # a sign change of the indicator beyond its rounding at both ends
            ga, gb = ind.evaluate(Sa, scale)[0], ind.evaluate(Sb, scale)[0]
            floor = BOUND_ULPS * np.finfo(float).eps * ind.unit(scale)
            return min(abs(ga), abs(gb)) > floor and np.sign(ga) != np.sign(gb)

        chosen = [ind for ind in (_DIVERGENCE, _FLUTTER) if decided(ind)]
        if not chosen or verdicts[a] == verdicts[b]:
            raise MethodError(
                f"critical: at {parameter} = {a:g} the equilibrium is {verdicts[a]}, at {b:g} {verdicts[b]}: no "
                "divergence (an eigenvalue's square through 0) or flutter (two imaginary pairs coalescing) of an "
                "undamped system is bracketed, or its sign is rounding (an eigenvalue on the imaginary axis within "
                "rounding at an end: a free coordinate's zero); bracket a clear change, or add damping")
        indicator = chosen[0]
    else:
        indicator = _RIGHTMOST
        ga, gb = (indicator.evaluate(S, scale)[0] for S in (Sa, Sb))
        if verdicts[a] == verdicts[b]:
            raise MethodError(f"critical: max Re s is {ga:.6g} at {parameter} = {a:g} and {gb:.6g} at {b:g}, of "
                              f"the same sign (both {verdicts[a]}): no crossing bracketed")
    glo = indicator.evaluate(Sa, scale)[0]
    lo, hi = a, b
    p, op = b, opb
    g, dg, z, dz = indicator.evaluate(Sb, scale)
    for it in range(1, max_iter + 1):
        step = -g / dg if dg != 0 and np.isfinite(dg) else math.inf
        new = p + step
        if not (min(lo, hi) < new < max(lo, hi)):
            new = 0.5 * (lo + hi)  # Newton left the bracket: bisect
        S, op = evaluate(new)
        g_prev = g
        g, dg, z, dz = indicator.evaluate(S, scale)
        if np.sign(g) == np.sign(glo):
            lo, glo = new, g
        else:
            hi = new
        done = abs(new - p) <= tol * max(1.0, abs(new)) or g == 0.0
        last_step, p = abs(new - p), new
        if done:
            unit = indicator.unit(scale)
            if abs(g) > CROSSING_TOL * unit:
                raise ConvergenceError(
                    f"critical: the crossing indicator jumps from one sign to the other between {parameter} = "
                    f"{min(lo, hi):.15g} and {max(lo, hi):.15g} without passing 0 ({g:.3g} there): a "
                    "discontinuity, e.g. the equilibrium jumping to another branch, not a crossing")
            if indicator.kind is None:
                kind = "flutter" if abs(z.imag) > 1e3 * np.finfo(float).eps * max(abs(z), 1.0) else "divergence"
            else:
                kind = indicator.kind
            rounding = BOUND_ULPS * np.finfo(float).eps * unit
            slope = abs(dg)
            step_term = 0.0 if g == 0.0 else last_step  # an exact zero ended it, not a small step
            if slope > 0 and np.isfinite(slope):
                uncertainty = step_term + (abs(g) + rounding) / slope
            else:  # no derivative at the crossing (a coalescence, a zero pair: Jordan blocks): the slope of the
                # secant through the last two iterates, else the sign change's bracket
                secant = abs(g - g_prev) / last_step if last_step > 0 else 0.0
                uncertainty = (step_term + (abs(g) + rounding) / secant if secant > 0 and np.isfinite(secant)
                               else abs(hi - lo))
            # and the value's own rounding: every iterate's equilibrium and spectrum are computed at a parameter
            # known to an ulp, with errors of a few ulps of their own (measured: 1 to 3 ulps of k_c on the
            # four-bar, N = 1 to 20, damped and undamped)
            uncertainty += BOUND_ULPS * np.finfo(float).eps * abs(p)
            return CriticalPoint(parameter, p, complex(z), abs(z.imag), complex(dz), (min(lo, hi), max(lo, hi)),
                                 it, kind, np.asarray(op.q), verdicts[min(a, b)], verdicts[max(a, b)],
                                 float(uncertainty))
    raise ConvergenceError(f"critical: {parameter} not converged in {max_iter} steps (bracket {lo:.15g}..{hi:.15g})")



@dataclass(frozen=True)
class _Indicator:
    """A function g(p) whose sign change is the crossing sought: ``evaluate(S, scale)`` gives (g, dg/dp, the
    eigenvalue it concerns, its ds/dp) from a :class:`~.sensitivity.Sensitivity`; g's unit is the
    spectrum's scale to the power ``power``; ``kind`` is the crossing's, None where the eigenvalue decides."""

    evaluate: Callable
    power: int
    kind: str | None = None

    def unit(self, scale: float) -> float:
        return scale ** self.power


def _rightmost(S, scale: float):
    """(Re s, Re ds/dp, s, ds/dp) of the rightmost eigenvalue: its real part crosses 0 at a damped crossing."""
    k = int(np.argmax(S.eigenvalues.real))
    return S.eigenvalues[k].real, S.d_eigenvalues[k, 0].real, S.eigenvalues[k], S.d_eigenvalues[k, 0]


def _squares(S, scale: float):
    """μ = s² and dμ/dp = 2 s ds/dp, one per ± pair of an undamped spectrum (Im s > 0, or s real and ≥ 0),
    with those s and ds/dp."""
    s, ds = S.eigenvalues, S.d_eigenvalues[:, 0]
    tiny = 1e3 * np.finfo(float).eps * max(scale, 1.0)
    keep = (s.imag > tiny) | ((np.abs(s.imag) <= tiny) & (s.real >= 0))
    s, ds = s[keep], ds[keep]
    return s * s, 2 * s * ds, s, ds


def _divergence(S, scale: float):
    """(max Re μ, its Re dμ/dp, s, ds/dp) over μ = s²: an undamped mode's μ = −ω² < 0 passes 0 at a divergence
    (its ±s meet at 0 and part along the real axis), smoothly where s itself does not."""
    mu, dmu, s, ds = _squares(S, scale)
    if not mu.size:
        return -math.inf, 0.0, 0j, 0j
    k = int(np.argmax(mu.real))
    return mu[k].real, dmu[k].real, s[k], ds[k]


def _flutter(S, scale: float):
    """(−min Re (μ_i − μ_j)², its derivative, s_i, ds_i/dp) over pairs of μ = s²: two real μ (imaginary pairs)
    approach, meet and part as complex conjugates at an undamped flutter, where (μ_i − μ_j)² passes 0
    linearly in the parameter (while μ itself has a square-root branch point)."""
    mu, dmu, s, ds = _squares(S, scale)
    if mu.size < 2:
        return -math.inf, 0.0, s[0] if s.size else 0j, ds[0] if ds.size else 0j
    i, j = np.triu_indices(mu.size, 1)
    gap = (mu[i] - mu[j]) ** 2
    k = int(np.argmin(gap.real))
    dgap = 2 * (mu[i[k]] - mu[j[k]]) * (dmu[i[k]] - dmu[j[k]])
    return -gap[k].real, -dgap.real, s[i[k]], ds[i[k]]


_RIGHTMOST = _Indicator(_rightmost, 1)
_DIVERGENCE = _Indicator(_divergence, 2, "divergence")
_FLUTTER = _Indicator(_flutter, 4, "flutter")
