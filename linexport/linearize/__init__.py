"""Linearization of a constrained mechanism about an operating point.

:func:`linearize` is the single entry point.  It looks the method up in the
registry (:mod:`.method`: the paper's ``"mcs"`` (velocity projection,
Section 3.1), ``"rcs"`` (Lagrange multipliers, descriptor form, Section 3.2)
and ``"ucs"`` (penalty, Section 3.3), and any registered with
:func:`register_method`), asks it for its terms, solves the eigenproblem its
pencil and classifier describe (:mod:`linexport.eigen`), and returns one
:class:`Linearization`.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from types import MappingProxyType

import numpy as np

from ..eigen import EIGH_SPREAD_MAX, eigenpairs, is_symmetric_undamped, symmetric_eigenpairs
from ..equilibrium import OperatingPoint, static_equilibrium
from ..errors import AccuracyWarning, LinexportWarning, MethodError, note
from ..model import Mechanism
from .bounds import BOUND_WARN, accuracy_notes, eigenvalue_bounds
from .mcs import MCS, MCSOptions
from .method import Method, MethodOptions, MethodTerms, get_method, methods, register_method, unregister_method
from .rcs import RCS, RCSOptions
from .result import Linearization
from .batch import linearize_batch
from .ucs import UCS, PenaltyMatrices, UCSOptions, penalty_ode

__all__ = ["METHODS", "Linearization", "linearize_batch", "MCS", "MCSOptions", "Method", "MethodOptions", "MethodTerms", "RCS",
           "RCSOptions", "UCS", "UCSOptions", "PenaltyMatrices", "get_method", "linearize",
           "methods", "penalty_ode", "register_method", "unregister_method", "SEPARATION_MIN", "BOUND_WARN"]

#: The paper's three methods (the registry may hold more: :func:`methods`).
METHODS = ("mcs", "rcs", "ucs")
#: Below this separation ratio spurious and physical eigenvalues are not clearly told apart (a note and warning).
SEPARATION_MIN = 10.0
_FORMULAS = ("auto", "general")
_SOLVERS = ("auto", "qz", "shift-invert", "eigh")


def linearize(
    mech: Mechanism,
    op: OperatingPoint | None = None,
    method: str = "mcs",
    *,
    eigs: str | int | None = "all",
    sigma: complex = 0.0,
    formulas: str = "auto",
    bounds: bool = True,
    solver: str = "auto",
    vectors: bool = False,
    **options,
) -> Linearization:
    """Linearize ``mech`` about ``op`` with a registered method (the paper's three by default).

    Parameters
    ----------
    mech : Mechanism
        The mechanism, with its parameter values.
    op : OperatingPoint, optional
        From :func:`static_equilibrium` (default: computed now) or
        :func:`operating_point` for a moving state.
    method : str
        ``"mcs"``, ``"rcs"``, ``"ucs"`` or a name given to :func:`register_method`.
    eigs : "all", int or None
        ``"all"``: every physical eigenvalue; an integer k: the k modes
        (conjugate pairs or real eigenvalues) nearest ``sigma``; None: no
        eigen-solution.  Spurious eigenvalues are always set apart
        (:mod:`linexport.eigen`).
    sigma : complex
        Shift for ``eigs=k`` (default 0: the modes of smallest |s|).
    formulas : {"auto", "general"}
        ``"auto"``: at a static operating point the static formulas
        (Eqs. 16–18), which skip every term that vanishes at rest; elsewhere the
        general ones (Eqs. 5, 10, 15).  ``"general"``: the general formulas
        everywhere (they must agree at rest; a check, and slower).
    solver : {"auto", "qz", "shift-invert", "eigh"}
        The eigen-solver (the result's ``spectrum.solver`` says which ran).  ``"auto"``: for an undamped
        second-order pencil with symmetric M and K (MCS, static, conservative) the symmetric solver on
        K x = μ M x (``"eigh"`` dense for the whole spectrum where its spread of μ is small enough to keep
        the low modes' digits, :data:`~linexport.eigen.EIGH_SPREAD_MAX`; ``"eigsh"`` sparse for k modes); otherwise
        dense QZ for the whole spectrum of small pencils, shift-invert for k modes and for the whole
        physical spectrum where it is small beside the pencil (RCS and UCS of the four-bar: 2 of
        6N + 8), see :mod:`linexport.eigen`.  ``"eigh"`` where it does not apply is an error.
    bounds : bool
        Compute an error bound for every physical eigenvalue (``eigenvalue_bounds``): the eigen-solver's
        own error from both eigenvectors (:func:`linexport.eigen.error_bounds`), the propagation of the
        operating point's possible error (its Newton correction and its least determined directions) and
        the method's truncation error (UCS: the penalty error, by comparison with 2α, and away from the
        penalty ODE's equilibrium with 2ω), :mod:`linexport.linearize.bounds`.  The eigen-solution then
        also gives both eigenvectors; at a static point the propagation takes the exact directional
        derivatives of the terms along every displacement in one forward-mode call (elsewhere one
        re-evaluation per displacement; UCS adds one or two linearizations); ``bounds=False`` skips it
        (timings of the paper's tables).
    vectors : bool
        Keep the physical eigenvalues' right and left eigenvectors in ``spectrum.right``/``spectrum.left``
        (pencil coordinates; mode shapes in q are ``R @ right[:R.shape[1]]``), e.g. for mode tracking.
    **options
        Method options: see :class:`MCSOptions`, :class:`RCSOptions`,
        :class:`UCSOptions` (e.g. ``independent=("phi",)``, ``alpha=1e7``).

    Returns
    -------
    Linearization
    """
    if not isinstance(mech, Mechanism):
        raise MethodError(f"expected a linexport.Mechanism, received {type(mech).__name__}")
    if op is not None and not isinstance(op, OperatingPoint):
        raise MethodError(f"expected an OperatingPoint (from lx.static_equilibrium), received {type(op).__name__}")
    meth = get_method(method)
    if not (eigs in ("all", None) or (isinstance(eigs, (int, np.integer)) and not isinstance(eigs, bool))):
        raise MethodError(f"eigs: expected 'all', a number of modes or None, received {eigs!r}")
    if formulas not in _FORMULAS:
        raise MethodError(f"formulas: expected 'auto' or 'general', received {formulas!r}")
    if solver not in _SOLVERS:
        raise MethodError(f"solver: expected one of {', '.join(_SOLVERS)}, received {solver!r}")
    opts = meth.options(**options)
    if op is None:
        op = static_equilibrium(mech, rank_tol=opts.rank_tol)
    op.check(mech)
    t0 = time.perf_counter()
    terms = meth.terms(mech, op, opts, general=formulas == "general" or not op.static)
    opts = terms.options or opts  # as used (UCS alpha="auto" resolved)
    times = dict(terms.times)
    times["terms"] = time.perf_counter() - t0 - sum(terms.times.values())
    dof = mech.n - terms.constraint_rank
    if dof < 1:
        raise MethodError(f"model {mech.name!r} has no degrees of freedom here (n = {mech.n}, "
                          f"constraint rank {terms.constraint_rank})")
    lop = terms.operating_point
    notes = list(dict.fromkeys((*op.notes, *lop.notes, *terms.notes)))  # the point's own first, once each
    if not lop.static:
        notes.append(note("moving-point", "moving operating point: a frozen-time linearization; its eigenvalues "
                          "depend on the method and the coordinates and are not the stability of the motion"))
    spec = None
    if eigs is not None:
        t1 = time.perf_counter()
        E, A, _ = meth.pencil(terms)
        cls = meth.classifier(terms, dof)
        k = None if eigs == "all" else int(eigs)
        spec = None
        if solver in ("auto", "eigh") and cls.kind == "none" and type(meth).pencil is Method.pencil \
                and is_symmetric_undamped(terms.M, terms.C, terms.K):
            spec = symmetric_eigenpairs(terms.K, terms.M, k, sigma, right=bounds or vectors, left=bounds or vectors,
                                        spread_max=None if solver == "eigh" else EIGH_SPREAD_MAX)
        if spec is None and solver == "eigh":
            raise MethodError("solver='eigh' needs an undamped second-order pencil with symmetric M and K "
                              f"(MCS at a static point of a conservative model); this {meth.name.upper()} pencil "
                              "is not one, or its M is not positive definite: use solver='auto'")
        if spec is None:
            # with bounds, one solution gives the eigenvalues and both eigenvectors (the bounds need them)
            spec = eigenpairs(A, E, cls, k, sigma, right=bounds or vectors, left=bounds or vectors, solver=solver,
                              left_of=meth.left_of(terms) if bounds or vectors else None)
        times["eigen"] = time.perf_counter() - t1
        notes.extend(spec.notes)
        if spec.separation < SEPARATION_MIN:
            notes.append(note("separation", f"spurious and physical eigenvalues are not clearly separated "
                              f"(criterion ratio {spec.separation:.3g}); for UCS the penalty parameters may not "
                              "suit this model's scaling", AccuracyWarning))
    errs = None
    if spec is not None and bounds:
        t2 = time.perf_counter()
        with warnings.catch_warnings():  # its re-evaluations repeat what the result's notes already say
            warnings.simplefilter("ignore", LinexportWarning)
            errs, bound_notes = eigenvalue_bounds(meth, mech, terms, opts, spec, A, E,
                                                  formulas == "general" or not lop.static)
        for n in bound_notes:  # issued here, outside the filter that quietens the re-evaluations
            notes.append(note(n.kind, n.message, AccuracyWarning))
        if not vectors:
            spec = dataclasses.replace(spec, right=None, left=None)
        times["bounds"] = time.perf_counter() - t2
        notes.extend(accuracy_notes(errs, spec.physical))
    residuals = {**{f"operating_point_{k}": v for k, v in lop.residuals.items()}, **terms.residuals}
    return Linearization(
        method=meth.name, model=mech.name, parameters=MappingProxyType(mech.parameter_dict),
        coordinates=mech.coordinates, options=MappingProxyType(opts.as_dict()), terms=terms, n=mech.n, m=mech.m,
        dof=dof, spectrum=spec, residuals=MappingProxyType(residuals), times=MappingProxyType(times),
        notes=tuple(notes), inputs=mech.inputs, outputs=mech.outputs,
        lambda_outputs=tuple(sorted(mech.graph.lambda_outputs)), method_object=meth,
        eigenvalue_bounds=errs, mechanism=mech,
    )
