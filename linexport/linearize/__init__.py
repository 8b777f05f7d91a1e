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

import time
from types import MappingProxyType

import numpy as np

from ..eigen import eigenpairs
from ..equilibrium import OperatingPoint, static_equilibrium
from ..errors import AccuracyWarning, MethodError, note
from ..model import Mechanism
from ..terms import output_terms
from .mcs import MCS, MCSOptions
from .method import Method, MethodOptions, MethodTerms, get_method, methods, register_method, unregister_method
from .rcs import RCS, RCSOptions
from .result import Linearization
from .ucs import UCS, PenaltyMatrices, UCSOptions, penalty_ode

__all__ = ["METHODS", "Linearization", "MCS", "MCSOptions", "Method", "MethodOptions", "MethodTerms", "RCS",
           "RCSOptions", "UCS", "UCSOptions", "PenaltyMatrices", "get_method", "linearize",
           "methods", "penalty_ode", "register_method", "unregister_method", "SEPARATION_MIN"]

#: The paper's three methods (the registry may hold more: :func:`methods`).
METHODS = ("mcs", "rcs", "ucs")
#: Below this separation ratio spurious and physical eigenvalues are not clearly told apart (a note and warning).
SEPARATION_MIN = 10.0
_FORMULAS = ("auto", "general")


def linearize(
    mech: Mechanism,
    op: OperatingPoint | None = None,
    method: str = "mcs",
    *,
    eigs: str | int | None = "all",
    sigma: complex = 0.0,
    formulas: str = "auto",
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
    opts = meth.options(**options)
    if op is None:
        op = static_equilibrium(mech, rank_tol=opts.rank_tol)
    op.check(mech)
    t0 = time.perf_counter()
    terms = meth.terms(mech, op, opts, general=formulas == "general" or not op.static)
    times = dict(terms.times)
    times["terms"] = time.perf_counter() - t0 - sum(terms.times.values())
    dof = mech.n - terms.constraint_rank
    if dof < 1:
        raise MethodError(f"model {mech.name!r} has no degrees of freedom here (n = {mech.n}, "
                          f"constraint rank {terms.constraint_rank})")
    notes = list(terms.notes)
    lop = terms.operating_point
    if not lop.static:
        notes.append(note("moving-point", "moving operating point: a frozen-time linearization; its eigenvalues "
                          "depend on the method and the coordinates and are not the stability of the motion"))
    spec = None
    if eigs is not None:
        t1 = time.perf_counter()
        E, A, _ = meth.pencil(terms)
        spec = eigenpairs(A, E, meth.classifier(terms, dof), None if eigs == "all" else int(eigs), sigma)
        times["eigen"] = time.perf_counter() - t1
        if spec.separation < SEPARATION_MIN:
            notes.append(note("separation", f"spurious and physical eigenvalues are not clearly separated "
                              f"(criterion ratio {spec.separation:.3g}); for UCS the penalty parameters may not "
                              "suit this model's scaling", AccuracyWarning))
    y0, Cq, Cqd, Du, Clam = output_terms(mech, lop.q, lop.qd, lop.u, lop.t, lop.lam)
    residuals = {**{f"operating_point_{k}": v for k, v in lop.residuals.items()}, **terms.residuals}
    return Linearization(
        method=meth.name, model=mech.name, parameters=MappingProxyType(mech.parameter_dict),
        coordinates=mech.coordinates, options=MappingProxyType(opts.as_dict()), terms=terms, n=mech.n, m=mech.m,
        dof=dof, spectrum=spec, residuals=MappingProxyType(residuals), times=MappingProxyType(times),
        notes=tuple(notes), inputs=mech.inputs, outputs=mech.outputs, y0=y0, Cq=Cq, Cqd=Cqd, Du=Du, Clam=Clam,
        lambda_outputs=tuple(sorted(mech.graph.lambda_outputs)), method_object=meth,
    )
