r"""Numbers shown to the digits their error bounds support.

A result is printed with no digit below its own error bound: the last digit shown has a unit
10⁻ᵈ ≥ bound, so that every printed digit is one that any machine computing the same result within its
bound agrees on to one unit of that last place.  Where the bound allows more, at most ``significant``
significant digits of the part are printed.  A part that rounds to zero at that precision is shown as
``+0`` to the decimals of |s|: it is zero within the bound (the undamped UCS mode's real part of 2e-8
with a bound of 2e-5), and never ``-0``.

>>> format_eigenvalue(-0.2349832 + 1.5275544j, 1e-13)
'-0.234983+1.52755i'
>>> format_eigenvalue(2.26418e-08 - 1.5455218j, 2e-05)
'+0.0000-1.5455i'
>>> format_eigenvalue(-1e-7 - 22.40541j, float("inf"))
'+0.0-22.4i'
>>> format_value(31.392000000004, 3e-9, significant=12)
'31.39200000'
"""

from __future__ import annotations

import math

__all__ = ["decimals", "format_eigenvalue", "format_value"]

#: Significant digits shown where an eigenvalue's bound is not finite (it has no certain digit: the result's
#: notes say why) -- enough to recognise the value, marked by the bound printed beside it.
UNBOUNDED_SIGNIFICANT = 3


def decimals(value: float, bound: float | None, significant: int = 6) -> int:
    """Decimals to print ``value`` with: at most ``significant`` significant digits, and no digit whose unit
    is below ``bound`` (None: no bound known; infinite or NaN: :data:`UNBOUNDED_SIGNIFICANT` digits).

    May be negative (a bound of 3e3: the value is printed to thousands)."""
    if bound is not None and not math.isfinite(bound):
        bound, significant = None, min(significant, UNBOUNDED_SIGNIFICANT)
    d = math.inf
    if value != 0 and math.isfinite(value):
        d = significant - 1 - math.floor(math.log10(abs(value)))
    if bound is not None and bound > 0:
        d = min(d, math.floor(-math.log10(bound)))
    return 0 if d == math.inf else int(d)


def _part(x: float, d: int, d_zero: int) -> str:
    """``x`` to ``d`` decimals, or, where it rounds to zero, ``+0`` to ``d_zero`` decimals (never ``-0``)."""
    rounded = round(x, d)
    if rounded == 0:
        return f"{0.0:+.{max(d_zero, 0)}f}"
    return f"{rounded:+.{max(d, 0)}f}"


def format_value(value: float, bound: float | None = None, significant: int = 6) -> str:
    """``value`` with the digits its ``bound`` supports (module text); no sign for a positive value."""
    d = decimals(float(value), bound, significant)
    text = _part(float(value), d, d if value != 0 else decimals(1.0, bound, significant))
    return text[1:] if text.startswith("+") else text


def format_eigenvalue(s: complex, bound: float | None = None, significant: int = 6) -> str:
    """``s`` as ``±re±imi``, each part with the digits the eigenvalue's ``bound`` supports (module text)."""
    s = complex(s)
    if bound is not None and not math.isfinite(bound) and s != 0:  # no certain digit: 3 of |s|, both parts
        bound = 10.0 ** (math.floor(math.log10(abs(s))) - min(significant, UNBOUNDED_SIGNIFICANT) + 1)
    d_zero = decimals(abs(s), bound, significant)  # a part zero within the bound: the precision of |s|
    return (_part(s.real, decimals(s.real, bound, significant), d_zero)
            + _part(s.imag, decimals(s.imag, bound, significant), d_zero) + "i")
