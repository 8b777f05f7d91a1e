r"""Error bounds on the physical eigenvalues of a linearization (``Linearization.eigenvalue_bounds``).

Three parts, added:

* the **eigen-solver's** own error, from both eigenvectors (:func:`linexport.eigen.error_bounds`);
* the **operating point's** possible error — its Newton correction and ± each of its least determined
  displacements (:class:`~linexport.OperatingPoint`'s ``correction`` and ``uncertainty``) — propagated to
  first order with the eigenvectors,

  .. math:: \delta s = \frac{\mathbf w^{\mathrm H}(\delta\mathbf A - s\,\delta\mathbf E)\mathbf v}
                            {\mathbf w^{\mathrm H}\mathbf E\mathbf v},

  δA, δE the change of the method's pencil when q moves by it: at a static point with the static
  formulas, exactly — the gradient in q of each eigenvalue's numerator by reverse mode
  (:meth:`Method.eigenvalue_gradient`, one sweep per eigenvalue whatever the number of displacements:
  where the eigenvalues' real parts are fewer than the displacements, on an SX graph), or the directional
  derivatives of the method's terms along every displacement
  (:meth:`Method.term_derivatives`, forward mode) — with no re-linearization; elsewhere, and for methods
  without those hooks, the change of a re-evaluation at the displaced point.  The displacements'
  effects add in quadrature (the residual's components along them are bounded jointly), and the result is
  taken :data:`PROPAGATION_SAFETY` times, for the nonlinearity near singular configurations.  Where the
  structure — the constraint rank, or MCS's partition — might change within that error to first order
  (:func:`~linexport.linearize.partition.rank_may_change`), the re-evaluations decide, and a change of
  structure at a displaced point makes the bound infinite;
* the method's **truncation** error (:meth:`Method.truncation_error`; UCS: its penalty error).

A part whose own evaluation fails is infinite, with a note: the bound never ends a call that has its
answer.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from ..eigen import error_bounds
from ..errors import AccuracyWarning, FallbackWarning, LinexportError, note
from ..matrices import use_dense
from ..terms import reverse_mode_cheap
from .method import StructureChange

__all__ = ["BOUND_WARN", "DIRECTIONAL_STEP", "PROPAGATION_SAFETY", "accuracy_notes", "eigenvalue_bounds"]

#: Above this relative error bound an eigenvalue is flagged (a note and an AccuracyWarning).
BOUND_WARN = 1e-4

#: The bounds take this multiple of the eigenvalues' first-order change under the operating point's possible
#: error (near the four-bar's singular configuration the change is far from linear in the error: at a tilt of
#: 1e-8 the true error was 0.21, twice the change, 0.09, of a first-order shift).
PROPAGATION_SAFETY = 4.0
#: Where the change is re-evaluated (no derivative hook) at a penalty equilibrium, whose correction lies below
#: an ulp of q, it is a difference quotient over this step relative to ‖q‖ (large beside rounding, small
#: enough to stay first order).
DIRECTIONAL_STEP = 1e-7


def eigenvalue_bounds(meth, mech, terms, opts, spec, A, E, general) -> tuple[np.ndarray, tuple]:
    """The three parts of the bounds, added, and the notes on them (the module's description)."""
    V, W = spec.right, spec.left
    if terms.magnitudes is not None:  # rounding of the sums the entries were formed from
        absM, absC, absK = terms.magnitudes()
        absE, absA, _ = meth.pencil(dataclasses.replace(terms, M=absM, C=absC, K=absK, F=abs(terms.F),
                                                        Phi_q=abs(terms.Phi_q)))
        solver = error_bounds(A, E, spec.physical, V, W, abs(absA), abs(absE))
    else:
        solver = error_bounds(A, E, spec.physical, V, W)
    propagated = PROPAGATION_SAFETY * _propagated(meth, mech, terms, opts, spec, A, E, general)
    notes = ()
    try:
        truncation = meth.truncation_error(mech, terms, opts, spec)
    except LinexportError as exc:
        truncation = np.full(spec.physical.size, np.inf)
        notes = (note("bound-failed", f"the {meth.name.upper()} truncation error could not be estimated ({exc}); "
                      "the error bounds are infinite"),)
    return solver + propagated + (0.0 if truncation is None else truncation), notes


def _displacements(op) -> tuple[np.ndarray | None, np.ndarray]:
    """The operating point's correction (or None) and its least determined displacements (k × n)."""
    corr = op.correction if op.correction is not None and np.any(op.correction) else None
    unc = np.zeros((0, np.size(op.q)))
    if op.uncertainty is not None:
        rows = [d for d in np.atleast_2d(op.uncertainty) if np.any(d)]
        if rows:
            unc = np.array(rows)
    return corr, unc


def _propagated(meth, mech, terms, opts, spec, A, E, general) -> np.ndarray:
    """The first-order change of the physical eigenvalues under the operating point's possible error."""
    op = terms.operating_point
    corr, unc = _displacements(op)
    k = spec.physical.size
    if corr is None and not unc.shape[0]:
        return np.zeros(k)
    directions = np.vstack([corr[None, :], unc]) if corr is not None else unc
    Wc = np.conj(spec.left)
    denom = np.abs(np.sum(Wc * (E @ spec.right), axis=0))
    changes = None
    if not general and op.static and use_dense(mech.n):
        try:
            changes = _derivative_changes(meth, mech, terms, opts, spec, directions, Wc, denom)
        except StructureChange:  # near a structural edge: whether it is crossed, the re-evaluations tell
            changes = None
    if changes is None:  # re-evaluations, not symmetric in the sign: each least determined one both ways

        def change(d):
            return _reevaluated_change(meth, mech, terms, opts, spec, A, E, general, d, Wc, denom)

        changes = np.array([change(d) for d in directions])
        first = 1 if corr is not None else 0
        for j, d in enumerate(unc):
            changes[first + j] = np.maximum(changes[first + j], change(-d))
    first = changes[0] if corr is not None else np.zeros(k)
    along = changes[1:] if corr is not None else changes
    return np.maximum(first, np.sqrt(np.sum(along**2, axis=0))) if along.shape[0] else first


def _derivative_changes(meth, mech, terms, opts, spec, directions, Wc, denom):
    """|δs| along each displacement from the method's exact term derivatives, or None without the hook
    (StructureChange, from the hook, where the structure may change within the displacements)."""
    # reverse mode where it is the cheaper: fewer real parts than displacements, on an SX graph or an assembled model
    # (building the gradient function of a hand-written MX graph took minutes for the flexible pendulum's 16 eigenvalues)
    grad = None
    if 2 * spec.physical.size < directions.shape[0] and reverse_mode_cheap(mech):
        grad = meth.eigenvalue_gradient(mech, terms, opts, directions, spec.right, Wc, spec.physical)
    if grad is not None:  # every displacement from one reverse-mode gradient per eigenvalue
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(directions @ grad.T) / denom[None, :]
    derivs = meth.term_derivatives(mech, terms, opts, directions)
    if derivs is None:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(meth.pencil_change(terms, derivs, spec.right, Wc, spec.physical)) / denom[None, :]


def _reevaluated_change(meth, mech, terms, opts, spec, A, E, general, shift, Wc, denom) -> np.ndarray:
    """The change of the physical eigenvalues when q moves by ``shift``, by re-evaluating the terms there.

    At a penalty equilibrium the correction lies along Φ_q and below an ulp of q (so q + shift would
    round back to q) while α ω² turns it into a change of the penalty forces, the geometric stiffness
    they give and so the eigenvalues; there it is taken as a difference quotient, over a step scaled up to
    :data:`DIRECTIONAL_STEP` of ‖q‖ and back down (first order either way).
    """
    op = terms.operating_point
    size = float(np.linalg.norm(shift, np.inf))
    scale = 1.0
    reference = DIRECTIONAL_STEP * max(float(np.linalg.norm(op.q, np.inf)), 1.0)
    if op.kind == "penalty" and 0 < size < reference:
        scale = reference / size
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", FallbackWarning)  # a re-selection is a change of structure
            other = meth.terms(mech, dataclasses.replace(op, q=op.q + scale * shift), meth.pinned(opts, terms),
                               general)
    except (LinexportError, FallbackWarning):
        other = None
    if other is None or other.constraint_rank != terms.constraint_rank or other.states != terms.states:
        return np.full(spec.physical.size, np.inf)  # the structure changes within the point's own error
    E2, A2, _ = meth.pencil(other)
    dA, dE = A2 - A, E2 - E
    V, s = spec.right, spec.physical
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(np.sum(Wc * (dA @ V - (dE @ V) * s[None, :]), axis=0)) / denom / scale


def accuracy_notes(bounds: np.ndarray, eigenvalues: np.ndarray) -> tuple:
    """The "accuracy" note (and its AccuracyWarning) where an eigenvalue's bound exceeds :data:`BOUND_WARN` of
    its size: it may have few correct digits."""
    worst = float(np.max(bounds / np.maximum(np.abs(eigenvalues), 1e-300))) if bounds.size else 0.0
    if not worst > BOUND_WARN:
        return ()
    return (note("accuracy", f"an eigenvalue's error bound is {worst:.1e} of its size (more than {BOUND_WARN:g}): "
                 "it may have few correct digits", AccuracyWarning, stacklevel=4),)
