"""The stability verdict of an equilibrium from its eigenvalues and their error bounds: one rule, one wording.

``linexport linearize`` (text and ``--json``), the ``stability`` column of :func:`linexport.sweep` and
:func:`linexport.critical` all judge with :func:`stability_verdict`, and say one of :data:`KINDS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .display import format_eigenvalue
from .errors import MethodError

__all__ = ["KINDS", "UNSTABLE_TOL", "Verdict", "stability_kinds", "stability_verdict"]

#: The verdicts, from the mildest to the most severe (an equilibrium is as unstable as its worst eigenvalue).
KINDS = ("stable", "marginally stable", "unstable")

#: A real part counts as nonzero only beyond this fraction of the spectrum's scale, max(max |s|, 1), even
#: where its error bound is smaller: the rounding of the eigen-solution itself.
UNSTABLE_TOL = 1e-8


@dataclass(frozen=True)
class Verdict:
    """The result of :func:`stability_verdict`.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`: ``"stable"`` (every real part negative beyond its margin), ``"unstable"``
        (some real part positive beyond its margin), else ``"marginally stable"`` (a real part within its
        margin of zero: an undamped mode, a free coordinate's zero, or a sign the error bound leaves open).
    text : str
        ``kind`` with the reason in parentheses, as the command line prints it.
    eigenvalue : complex
        The eigenvalue that decides: the rightmost one of the verdict's kind.
    kinds : tuple of str
        Each eigenvalue's own kind, in the order given.
    """

    kind: str
    text: str
    eigenvalue: complex
    kinds: tuple[str, ...]


def stability_kinds(s: np.ndarray, b: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """Each eigenvalue's own kind as an index into :data:`KINDS`, for stacks of spectra (… × k eigenvalues
    and absolute bounds, NaN for rounding alone): :func:`stability_verdict`'s rule, row by row.  ``scale``:
    each eigenvalue's spectrum's max |s| where the spectra are concatenated (default: the last axis's)."""
    s = np.asarray(s, dtype=complex)
    b = np.asarray(b, dtype=float)
    if scale is None:
        scale = np.max(np.abs(s), axis=-1, keepdims=True, initial=0.0)
    scale = np.maximum(scale, 1.0)
    margin = np.maximum(np.where(np.isnan(b), 0.0, b), UNSTABLE_TOL * scale)
    return np.where(s.real > margin, 2, np.where(s.real >= -margin, 1, 0))


def stability_verdict(eigenvalues, bounds=None) -> Verdict:
    """Judge an equilibrium by its eigenvalues and their absolute error bounds.

    A real part counts as positive (negative) only beyond its margin, the larger of its error bound and
    :data:`UNSTABLE_TOL` times max(max |s|, 1).  With a partial spectrum (``eigs=k``) the verdict concerns
    those modes only.

    Parameters
    ----------
    eigenvalues : array_like of complex
        The physical eigenvalues (e.g. :meth:`Linearization.eigenvalues`).
    bounds : array_like of float, optional
        An absolute error bound per eigenvalue (:attr:`Linearization.eigenvalue_bounds`); None, or NaN
        entries, for rounding alone.  An infinite bound leaves its sign open: marginally stable at best.

    Returns
    -------
    Verdict

    Raises
    ------
    MethodError
        If there are no eigenvalues, or the bounds do not match them.
    """
    s = np.asarray(eigenvalues, dtype=complex).reshape(-1)
    if s.size == 0:
        raise MethodError("stability_verdict: expected at least one eigenvalue, received none")
    b = np.zeros(s.size) if bounds is None else np.asarray(bounds, dtype=float).reshape(-1)
    if b.shape != s.shape:
        raise MethodError(f"stability_verdict: expected one bound per eigenvalue ({s.size}), received {b.size}")
    kinds = tuple(KINDS[i] for i in stability_kinds(s, b))
    kind = max(kinds, key=KINDS.index)
    pick = max((i for i, k in enumerate(kinds) if k == kind), key=lambda i: s[i].real)
    z = complex(s[pick])
    # with the digits its bound supports (six significant ones where no bound is given)
    shown = (format_eigenvalue(z, float(b[pick])) if bounds is not None and np.isfinite(b[pick]) and b[pick] > 0
             else f"{z.real:+.6g}{z.imag:+.6g}i")
    if kind == "unstable":
        reason = f"eigenvalue {shown} has a positive real part"
    elif kind == "marginally stable" and np.isinf(b[pick]):  # its margin is its bound
        reason = f"eigenvalue {format_eigenvalue(z, np.inf)} has an infinite error bound: the sign of its real part is open"
    elif kind == "marginally stable":
        reason = "eigenvalues on the imaginary axis, within their error bounds: undamped"
    else:
        reason = "every eigenvalue in the left half-plane"
    return Verdict(kind, f"{kind} ({reason})", z, kinds)
