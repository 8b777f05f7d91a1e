r"""Linearization of a constrained mechanism about an operating point.

:func:`linearize` is the single entry point for the three approaches of the
paper: ``"mcs"`` (velocity projection, Section 3.1), ``"rcs"`` (Lagrange
multipliers, descriptor form, Section 3.2) and ``"ucs"`` (penalty, Section
3.3).  All return a :class:`Linearization`.
"""

from __future__ import annotations

import time
from dataclasses import fields
from types import MappingProxyType

import numpy as np

from ..equilibrium import OperatingPoint, static_equilibrium
from ..errors import MethodError
from ..model import Mechanism
from ..spectrum import spectrum
from ..terms import output_terms
from .mcs import MCSOptions, linearize_mcs
from .rcs import RCSOptions, linearize_rcs
from ..matrices import to_csc, use_dense
from .result import Linearization, first_order_pencil
from .ucs import UCSOptions, linearize_ucs

__all__ = ["METHODS", "Linearization", "MCSOptions", "RCSOptions", "UCSOptions", "linearize", "options_class"]

METHODS = ("mcs", "rcs", "ucs")
_OPTIONS = {"mcs": MCSOptions, "rcs": RCSOptions, "ucs": UCSOptions}


def options_class(method: str) -> type:
    """The options dataclass of a method (:class:`MCSOptions`, :class:`RCSOptions`, :class:`UCSOptions`)."""
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise MethodError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return _OPTIONS[method.lower()]


def _options(method: str, given: dict):
    cls = _OPTIONS[method]
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(given) - names)
    if unknown:
        raise MethodError(f"unknown option(s) {', '.join(unknown)} for method {method!r}; "
                          f"expected some of {', '.join(sorted(names))}")
    return cls(**given)


def linearize(
    mech: Mechanism,
    op: OperatingPoint | None = None,
    method: str = "mcs",
    *,
    eigs: str | int | None = "all",
    sigma: complex = 0.0,
    **options,
) -> Linearization:
    """Linearize ``mech`` about ``op`` with one of the paper's three methods.

    Parameters
    ----------
    mech : Mechanism
        The mechanism, with its parameter values.
    op : OperatingPoint, optional
        From :func:`static_equilibrium` (default: computed now) or
        :func:`operating_point` for a moving state.
    method : {"mcs", "rcs", "ucs"}
        Linearization method.
    eigs : "all", int or None
        ``"all"``: the whole finite spectrum (dense QZ); an integer k: the k
        modes (conjugate pairs or real eigenvalues) nearest ``sigma``, by a
        sparse shift-invert Arnoldi solver; None: no eigen-solution.  Spurious
        eigenvalues are always set apart (see :mod:`linexport.spectrum`).
    sigma : complex
        Shift for ``eigs=k`` (default 0: the modes of smallest |s|).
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
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise MethodError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    method = method.lower()
    if not (eigs in ("all", None) or (isinstance(eigs, (int, np.integer)) and not isinstance(eigs, bool))):
        raise MethodError(f"eigs: expected 'all', a number of modes or None, received {eigs!r}")
    opts = _options(method, options)
    if op is None:
        op = static_equilibrium(mech, rank_tol=opts.rank_tol)
    op.check(mech)
    times = {}
    t0 = time.perf_counter()
    R = G = phi_q = None
    notes = ()
    rows_used = ()
    if method == "mcs":
        M, C, K, F, R, states, rank, notes, residuals = linearize_mcs(mech, op, opts)
    elif method == "rcs":
        M, C, K, F, G, rank, notes, residuals, rows_used = linearize_rcs(mech, op, opts)
        states = mech.coordinates
    else:
        op_used = op
        M, C, K, F, op, phi_q, residuals = linearize_ucs(mech, op, opts)
        G = phi_q
        if op is not op_used:
            times["equilibrium"] = op.seconds
        rank = op.constraint_rank
        states = mech.coordinates
    times["terms"] = time.perf_counter() - t0 - times.get("equilibrium", 0.0)
    dof = mech.n - rank
    if dof < 1:
        raise MethodError(f"model {mech.name!r} has no degrees of freedom here (n = {mech.n}, constraint rank {rank})")
    if not op.static:
        notes = (*notes, "moving operating point: a frozen-time linearization; its eigenvalues depend on the "
                         "method and the coordinates and are not the stability of the motion")
    residuals = {**{f"operating_point_{k}": v for k, v in op.residuals.items()}, **residuals}
    y0, Cq, Cqd, Du, Clam = output_terms(mech, op.q, op.qd, op.u, op.t, op.lam)
    lin = Linearization(
        method=method, model=mech.name, parameters=MappingProxyType(mech.parameter_dict),
        coordinates=mech.coordinates, states=tuple(states), operating_point=op,
        options=MappingProxyType({f.name: getattr(opts, f.name) for f in fields(opts)}),
        M=to_csc(M), C=to_csc(C), K=to_csc(K), F=to_csc(F), G=None if G is None else to_csc(G),
        R=None if R is None else to_csc(R), n=mech.n, m=mech.m, constraint_rank=rank, dof=dof,
        spectrum=None, residuals=MappingProxyType(residuals), times=MappingProxyType(times), notes=tuple(notes),
        inputs=mech.inputs, outputs=mech.outputs, y0=y0, Cq=Cq, Cqd=Cqd, Du=Du,
        Clam=Clam, lambda_outputs=tuple(sorted(mech.graph.lambda_outputs)), constraint_rows=rows_used,
    )
    if eigs is None:
        return lin
    t1 = time.perf_counter()
    dense = use_dense(mech.n) and eigs == "all"
    E, A, _ = first_order_pencil(M, C, K, F, G if method == "rcs" else None, dense)
    spec = spectrum(method, A, E, mech.n, dof, rank, phi_q, None if eigs == "all" else int(eigs), sigma)
    times["eigen"] = time.perf_counter() - t1
    object.__setattr__(lin, "spectrum", spec)
    ratio = lin.residuals.get("penalty_mass_ratio", 0.0)
    if ratio > 1e12:
        object.__setattr__(lin, "notes", (*lin.notes, f"the penalty mass Φ_qᵀΞΦ_q exceeds M by {ratio:.1e}: double "
                                          "precision leaves few correct digits in the UCS eigenvalues; lower alpha "
                                          "(it has the units of the constraints)"))
    if spec.separation < 10:
        object.__setattr__(lin, "notes", (*lin.notes, f"spurious and physical eigenvalues are not clearly "
                                          f"separated (criterion ratio {spec.separation:.3g}); for UCS the penalty "
                                          "parameters may not suit this model's scaling"))
    return lin
