r"""Critical parameters: where the rightmost eigenvalue's real part crosses zero.

:func:`critical` solves g(p) = max Re s(p) = 0 on a bracket [a, b] with g(a) g(b) < 0 by Newton's method
with the exact derivative g'(p) = Re ds/dp of the rightmost eigenvalue (:func:`.sensitivity`, through the
equilibrium), safeguarded: a step that leaves the current bracket is replaced by bisection, and the bracket
shrinks around the sign change at every step.  The equilibrium is continued from one iterate to the next.
Both a divergence (a real eigenvalue through 0: the four-bar's critical stiffness) and a flutter (a complex
pair through the imaginary axis) are crossings of g; an undamped pair that sits on the axis is not one
(give the model a little damping).  Each end of the bracket is judged by :func:`linexport.stability_verdict`
(rounding alone): one end stable and the other unstable, or no crossing is bracketed.  Frequencies are in
rad/s, as everywhere in linexport.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        If both ends of the bracket have the same verdict (max Re s of the same sign), or an end is
        marginally stable (its sign is rounding).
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
        k = int(np.argmax(S.eigenvalues.real))
        scale = max(scale, float(np.max(np.abs(S.eigenvalues), initial=0.0)))
        return S.eigenvalues[k], S.d_eigenvalues[k, 0], op, S.eigenvalues

    sa, _, _, spectrum_a = evaluate(a)
    sb, dsb, opb, spectrum_b = evaluate(b)
    ga, gb = sa.real, sb.real
    verdicts = {}
    for end, spectrum in ((a, spectrum_a), (b, spectrum_b)):
        verdict = stability_verdict(spectrum)
        if verdict.kind == "marginally stable":
            z = verdict.eigenvalue
            raise MethodError(f"critical: at {parameter} = {end:g} the equilibrium is marginally stable: the rightmost "
                              f"eigenvalue {z.real:.3g}{z.imag:+.3g}i is on the imaginary axis within rounding (a free "
                              "coordinate's zero, or an undamped mode), and its sign decides nothing; add damping, or "
                              "bracket a point where it is clearly off the axis")
        verdicts[end] = verdict.kind
    if verdicts[a] == verdicts[b]:
        raise MethodError(f"critical: max Re s is {ga:.6g} at {parameter} = {a:g} and {gb:.6g} at {b:g}, of the "
                          f"same sign (both {verdicts[a]}): no crossing bracketed")
    lo, hi, glo = a, b, ga
    p, s, ds, op = b, sb, dsb, opb
    for it in range(1, max_iter + 1):
        slope = ds.real
        step = -s.real / slope if slope != 0 and np.isfinite(slope) else math.inf
        new = p + step
        if not (min(lo, hi) < new < max(lo, hi)):
            new = 0.5 * (lo + hi)  # Newton left the bracket: bisect
        s, ds, op, _ = evaluate(new)
        if np.sign(s.real) == np.sign(glo):
            lo, glo = new, s.real
        else:
            hi = new
        done = abs(new - p) <= tol * max(1.0, abs(new)) or s.real == 0.0
        last_step, p = abs(new - p), new
        if done:
            if abs(s.real) > CROSSING_TOL * scale:
                raise ConvergenceError(
                    f"critical: max Re s jumps from one sign to the other between {parameter} = {min(lo, hi):.15g} "
                    f"and {max(lo, hi):.15g} without passing 0 (Re s = {s.real:.3g} there): a discontinuity, e.g. "
                    "the equilibrium jumping to another branch, not a crossing")
            kind = "flutter" if abs(s.imag) > 1e3 * np.finfo(float).eps * max(abs(s), 1.0) else "divergence"
            rounding = BOUND_ULPS * np.finfo(float).eps * scale
            slope = abs(ds.real)
            uncertainty = last_step + ((abs(s.real) + rounding) / slope if slope > 0 else math.inf)
            return CriticalPoint(parameter, p, complex(s), abs(s.imag), complex(ds), (min(lo, hi), max(lo, hi)),
                                 it, kind, np.asarray(op.q), verdicts[min(a, b)], verdicts[max(a, b)],
                                 float(uncertainty))
    raise ConvergenceError(f"critical: {parameter} not converged in {max_iter} steps (bracket {lo:.15g}..{hi:.15g})")
