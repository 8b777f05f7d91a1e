r"""Batched linearization: many static operating points of one mechanism graph at once.

:func:`linearize_batch` linearizes B operating points (a sweep's, or any set sharing one graph: the points'
parameter values may differ) and returns the same :class:`~linexport.Linearization` for each that
:func:`linexport.linearize` gives, with its error bounds.  Where it can, it computes them together:

* the terms of every point by one mapped CasADi call per :data:`~linexport.terms.BATCH_WIDTH` or
  :data:`~linexport.terms.BATCH_WIDTH_LARGE` points (:func:`~linexport.terms.first_order_terms_batch`),
  the bounds' derivatives likewise: where the single-point path uses reverse mode (fewer real parts than
  displacements, :func:`_reverse_mode`), each eigenvalue's numerator gradient with
  :meth:`.mcs.MCS.eigenvalue_gradient`'s weights (:func:`~linexport.terms.eigen_gradients_batch`) and the
  sizes of δΦ_q (:func:`~linexport.terms.phi_q_direction_norms_batch`), else every term's forward-mode
  change (:func:`~linexport.terms.first_order_directions_batch`);
* MCS's velocity transformation R, the congruences RᵀXR and the eigenproblems as stacked NumPy arrays: an
  undamped point with symmetric M and K by two stacked symmetric eigen-solutions (M = U diag(m) Uᵀ,
  S = U diag(m)^(-1/2) Uᵀ, then SKS = Y diag(μ) Yᵀ, x = S y, s = ±i√μ: the pencil K x = μ M x of
  :func:`~linexport.eigen.symmetric_eigenpairs`); a damped one by the stacked eigen-solution of
  E⁻¹A = [[0, I], [−M⁻¹K, −M⁻¹C]], its left eigenvectors the rows of V⁻¹E⁻¹ (``spectrum.solver``
  ``"eig"``: not the single call's QZ);
* the bounds as in :mod:`.bounds`: the solver's part from each pair's residual in the original pencil
  (so whichever algorithm found it, the bound checks it), the propagation of the point's possible error by
  the exact first-order change along each displacement, :data:`~.bounds.PROPAGATION_SAFETY` times.

Each point's structure — the constraint rank and MCS's independent coordinates — is decided as the
single-point path decides it: for the stack at once where certain (:func:`~.partition.partition_stack`),
else point by point (:func:`~.partition.partition`); the structure tests of the bounds likewise
(:func:`~.partition.rank_may_change_stack`, else :func:`~.partition.rank_may_change`).  A point goes the single-point way (:func:`linexport.linearize`) where its
configuration is singular or its coordinates were re-selected (that path's notes say so), where its
structure may change within its own error (the single-point path's :class:`~.method.StructureChange`:
the same tests), where its symmetric spectrum is wider than :data:`~linexport.eigen.EIGH_SPREAD_MAX`, or
where its eigenvectors are ill-conditioned (above :data:`VECTOR_CONDITION_MAX`).  Other methods, moving
points, ``eigs`` other than "all", a chosen ``solver`` and models beyond
:data:`~linexport.matrices.DENSE_MAX` coordinates go the single-point way throughout.  Each result's
``times`` has ``"batched"`` 1.0 where it was computed in the batch (its ``terms``, ``eigen`` and ``bounds``
are then its share of the batch's).  The results agree with single-point ones within their bounds, not
bitwise (another eigen-solver on the same terms: measured over 200 stiffnesses of the four-bar N = 1 and
5, the eigenvalues differ by at most 0.7 % of their combined bounds, and the bounds by 1.1 %).
:func:`mcs_arrays` is the core on arrays, which a sweep's chunk calls directly (:mod:`linexport.study.batched`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..eigen import BOUND_ULPS, EIGH_SPREAD_MAX, SYMMETRY_TOL, Spectrum, sort_order
from ..equilibrium import OperatingPoint
from ..errors import LinexportError, MethodError
from ..matrices import use_dense
from ..model import Mechanism
from ..terms import (eigen_gradients_batch, first_order_directions_batch, first_order_terms_batch,
                     phi_q_direction_norms_batch, phi_q_directions, reverse_mode_cheap)
from .bounds import PROPAGATION_SAFETY, accuracy_notes
from .method import MethodTerms, get_method
from .partition import partition, partition_stack, rank_may_change, rank_may_change_stack
from .result import Linearization

__all__ = ["linearize_batch", "mcs_arrays", "MCSStack", "error_directions", "VECTOR_CONDITION_MAX"]

#: A damped point whose right eigenvector matrix has a condition number above this (nearly defective
#: eigenvalues) goes the single-point way (QZ with LAPACK's own left eigenvectors).
VECTOR_CONDITION_MAX = 1e8


def linearize_batch(mechs, ops, method: str = "mcs", *, eigs: str | None = "all", bounds: bool = True,
                    vectors: bool = False, solver: str = "auto", **options) -> tuple[Linearization, ...]:
    """Linearize many static operating points of one mechanism graph at once (the module's description).

    Parameters
    ----------
    mechs : Mechanism or sequence of Mechanism
        One mechanism for all points, or one per point sharing its graph (``mech.with_parameters(...)``,
        as a sweep makes them).
    ops : sequence of OperatingPoint
        The points, each computed for its mechanism (:func:`linexport.static_equilibrium`).
    method, eigs, bounds, vectors, solver, **options
        As for :func:`linexport.linearize` (``eigs="all"`` and ``solver="auto"`` in the batch; other
        choices go the single-point way).

    Returns
    -------
    tuple of Linearization
        One per point, in order.
    """
    from . import linearize

    ops = list(ops)
    mechs = [mechs] * len(ops) if isinstance(mechs, Mechanism) else list(mechs)
    if len(mechs) != len(ops):
        raise MethodError(f"linearize_batch: expected one mechanism or one per point ({len(ops)}), "
                          f"received {len(mechs)}")
    for mech, op in zip(mechs, ops):
        if not isinstance(mech, Mechanism):
            raise MethodError(f"linearize_batch: expected linexport.Mechanism objects, received {type(mech).__name__}")
        if not isinstance(op, OperatingPoint):
            raise MethodError(f"linearize_batch: expected OperatingPoints, received {type(op).__name__}")
        if mech.graph is not mechs[0].graph:
            raise MethodError("linearize_batch: the mechanisms must share one graph (mech.with_parameters(...))")
    out: list[Linearization | None] = [None] * len(ops)
    meth = get_method(method)
    opts = meth.options(**options)
    if ops and meth.name == "mcs" and eigs == "all" and solver == "auto" and opts.basis == "partition" \
            and use_dense(mechs[0].n) and mechs[0].m:
        static = [i for i, op in enumerate(ops) if op.static]
        if static:
            for i, lin in _mcs(meth, opts, [mechs[i] for i in static], [ops[i] for i in static], bounds,
                               vectors).items():
                out[static[i]] = lin
    for i, lin in enumerate(out):  # the single-point way
        if lin is None:
            out[i] = linearize(mechs[i], ops[i], method, eigs=eigs, bounds=bounds, vectors=vectors, solver=solver,
                               **options)
    return tuple(out)


def _stack(ops, mechs):
    return (np.array([op.q for op in ops]), np.array([op.qd for op in ops]),
            np.array([np.asarray(op.u, dtype=float).reshape(-1) for op in ops]).reshape(len(ops), -1),
            np.array([m.parameter_values for m in mechs]).reshape(len(ops), -1),
            np.array([[op.t] for op in ops]), np.array([op.lam for op in ops]).reshape(len(ops), -1))


def error_directions(correction, uncertainty, n: int) -> tuple[bool, np.ndarray]:
    """A point's possible error as :func:`mcs_arrays` takes it: whether its first direction is the Newton
    correction, and the directions (the correction where nonzero, then the nonzero uncertainty rows)."""
    first = correction is not None and bool(np.any(correction))
    U = np.zeros((0, n)) if uncertainty is None else np.atleast_2d(uncertainty)
    U = U[np.any(U != 0, axis=1)]
    return first, (np.vstack([np.asarray(correction)[None], U]) if first else U)


def _stack_directions(directions: list, n: int) -> np.ndarray:
    """Points' directions (:func:`error_directions`) as one stack (B × J × n, zero rows beyond each's own)."""
    D = np.zeros((len(directions), max((d.shape[0] for d in directions), default=0), n))
    for i, d in enumerate(directions):
        D[i, :d.shape[0]] = d
    return D


def _directions(ops, n: int):
    """Each point's possible error (:func:`error_directions`): the flags (B,) and the stack (B × J × n)."""
    pairs = [error_directions(op.correction, op.uncertainty, n) for op in ops]
    return np.array([f for f, _ in pairs], bool), _stack_directions([d for _, d in pairs], n)


@dataclass(frozen=True)
class MCSStack:
    """The points :func:`mcs_arrays` linearized, as stacks: ``index`` (K,) their positions in the batch; the
    independent coordinates (K × k); R (K × n × k); the terms M, C, K (K × k × k), F; the terms' Φ_q;
    the eigenvalues ``s`` (K × 2k, sorted as :func:`~linexport.eigen.sort_order`), their vectors V, W
    (K × 2k × 2k, columns in that order) and bounds (K × 2k, None without), each point's solver ("eigh" or
    "eig"), ‖Φ_q R‖ (``projection``), and each point's share of the times."""

    index: np.ndarray
    independent: np.ndarray
    R: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F: np.ndarray
    Phi_q: np.ndarray
    s: np.ndarray
    V: np.ndarray
    W: np.ndarray
    bounds: np.ndarray | None
    solver: np.ndarray
    projection: np.ndarray
    times: Mapping[str, float]


def _mcs(meth, opts, mechs, ops, bounds, vectors) -> dict[int, Linearization]:
    """The batched MCS points, by index; the others are left out (they go the single-point way)."""
    mech = mechs[0]
    for op, mk in zip(ops, mechs):
        op.check(mk)
    first, D = _directions(ops, mech.n)
    st = mcs_arrays(opts, mech, _stack(ops, mechs), first, D, bounds)
    results = {}
    options_used = MappingProxyType(opts.as_dict())
    times = MappingProxyType(dict(st.times))
    n, m = mech.n, mech.m
    for j, i in enumerate(st.index):
        op, mk = ops[i], mechs[i]
        si = st.s[j]
        spec = Spectrum(si, np.zeros(0, complex), 0, "none", np.inf, np.zeros(si.size), str(st.solver[j]), None,
                        None, st.V[j] if vectors else None, st.W[j] if vectors else None)
        notes = list(op.notes)
        e = None if st.bounds is None else st.bounds[j]
        if e is not None:
            notes.extend(accuracy_notes(e, si))
        names = tuple(mech.coordinates[c] for c in st.independent[j])
        terms = MethodTerms(M=st.M[j], C=st.C[j], K=st.K[j], F=st.F[j], R=st.R[j], Phi_q=st.Phi_q[j],
                            constraint_rows=tuple(range(m)), constraint_rank=m, states=names, operating_point=op,
                            residuals=MappingProxyType({"projection": float(st.projection[j])}))
        residuals = {f"operating_point_{key}": v for key, v in op.residuals.items()}
        residuals["projection"] = float(st.projection[j])
        results[int(i)] = Linearization(
            method=meth.name, model=mk.name, parameters=MappingProxyType(mk.parameter_dict),
            coordinates=mk.coordinates, options=options_used, terms=terms, n=n, m=m, dof=n - m,
            spectrum=spec, residuals=MappingProxyType(residuals), times=times, notes=tuple(dict.fromkeys(notes)),
            inputs=mk.inputs, outputs=mk.outputs, lambda_outputs=tuple(sorted(mk.graph.lambda_outputs)),
            method_object=meth, eigenvalue_bounds=e, mechanism=mk)
    return results


def mcs_arrays(opts, mech: Mechanism, args, first: np.ndarray, D: np.ndarray, bounds: bool) -> MCSStack:
    """MCS linearizations of B static points on arrays (:func:`linearize_batch`'s core, which a sweep calls
    directly): ``args`` the stacked (q, q̇, u, p, t, λ) of :func:`~linexport.terms.first_order_terms_batch`,
    ``first`` and ``D`` each point's possible error (:func:`error_directions`, stacked: B × J × n, each
    point's rows first).  The points left out of the stack go the single-point way (the module's
    description says which)."""
    t0 = time.perf_counter()
    n, m = mech.n, mech.m
    B = args[0].shape[0]
    k = n - m
    T = first_order_terms_batch(mech, *args)
    G = T["Phi_q"]
    user = None
    if opts.independent is not None:
        user = tuple(mech.coordinates.index(c) for c in opts.independent if c in mech.coordinates)
    if user is not None and len(user) != len(opts.independent):  # an unknown name: the single-point way
        dep, decided = np.full((B, m), -1), np.zeros(B, bool)     # says so
        undecided = np.zeros(0, int)
        sigma = (np.zeros(B), np.full(B, np.inf))
    else:
        parts = partition_stack(G, user, opts.rank_tol)
        dep, decided = parts.dependent.copy(), parts.decided.copy()
        undecided = np.flatnonzero(~decided)
        sigma = (parts.sigma_min, parts.sigma_max)
    for i in undecided:  # each point's structure as the single path chooses it, where the stack is unsure
        try:
            part = partition(G[i], mech.coordinates, opts.independent, opts.on_singular, opts.rank_tol)
        except LinexportError:  # the single-point path raises its own error for it
            continue
        if len(part.rows) == m and not part.reselected and part.independent:
            # (a singular configuration or a re-selection: the single-point path says so in its notes)
            dep[i], decided[i] = part.dependent, True
    ok = decided & (k > 0)
    idx = np.flatnonzero(ok)
    if not idx.size:
        z = np.zeros((0, k, k))
        return MCSStack(idx, np.zeros((0, k), int), np.zeros((0, n, k)), z, z, z, np.zeros((0, k, 0)),
                        np.zeros((0, m, n)), np.zeros((0, 2 * k), complex), np.zeros((0, 2 * k, 2 * k), complex),
                        np.zeros((0, 2 * k, 2 * k), complex), None, np.zeros(0, str), np.zeros(0), {})
    T = {key: x[idx] for key, x in T.items()}
    args = tuple(a[idx] for a in args)
    sigma = (sigma[0][idx], sigma[1][idx])
    first, D, dep = first[idx], D[idx], dep[idx]
    Bk = idx.size
    rows = np.arange(Bk)[:, None]
    mask = np.ones((Bk, n), bool)
    mask[rows, dep] = False
    ind = np.nonzero(mask)[1].reshape(Bk, k)
    G = T["Phi_q"]
    Gd = np.take_along_axis(G, dep[:, None, :], axis=2)
    Gz = np.take_along_axis(G, ind[:, None, :], axis=2)
    R = np.zeros((Bk, n, k))
    R[rows, ind, np.arange(k)[None, :]] = 1.0
    R[rows, dep] = -np.linalg.solve(Gd, Gz)  # regular: the partition's choice
    Rt = R.transpose(0, 2, 1)
    Kq, Cq, Mq = T["H"] - T["f_q"], T["f_qd"], T["M"]
    K, C, M, F = Rt @ Kq @ R, -(Rt @ Cq @ R), Rt @ Mq @ R, Rt @ T["f_u"]
    t_terms = time.perf_counter() - t0
    # the eigen-solutions: undamped symmetric points by eigh, damped ones by eig of E⁻¹A
    t1 = time.perf_counter()
    keep = np.ones(Bk, bool)
    undamped = ~np.any(C != 0, axis=(1, 2))

    def symmetric(X):
        big = np.abs(X).max(axis=(1, 2))
        return np.abs(X - X.transpose(0, 2, 1)).max(axis=(1, 2)) <= SYMMETRY_TOL * big

    sym = undamped & symmetric(M) & symmetric(K)
    s = np.zeros((Bk, 2 * k), complex)
    V = np.zeros((Bk, 2 * k, 2 * k), complex)
    W = np.zeros_like(V)
    solver = np.where(sym, "eigh", "eig")  # "eig": LAPACK's geev of E⁻¹A, stacked
    keep &= _eigh(K, M, sym, s, V, W) | (~sym)
    keep &= _eig(K, C, M, ~sym, s, V, W) | sym
    t_eigen = time.perf_counter() - t1
    t2 = time.perf_counter()
    errs = None
    if bounds:
        absR = np.abs(R)
        absRt = absR.transpose(0, 2, 1)
        mags = (absRt @ np.abs(Mq) @ absR, absRt @ np.abs(Cq) @ absR,
                absRt @ (np.abs(T["H"]) + np.abs(T["f_q"])) @ absR)
        errs = _solver_bounds(K, C, M, mags, s, V, W)
        prop, structure = _propagated(mech, args, first, D, opts, T, G, sigma, Gd, R, dep, s, V, W, M)
        keep &= structure
        errs = errs + PROPAGATION_SAFETY * prop
    t_bounds = time.perf_counter() - t2
    order = sort_order(s)
    s = np.take_along_axis(s, order, axis=1)
    V = np.take_along_axis(V, order[:, None, :], axis=2)
    W = np.take_along_axis(W, order[:, None, :], axis=2)
    if errs is not None:
        errs = np.take_along_axis(errs, order, axis=1)[keep]
    share = 1.0 / max(int(np.sum(keep)), 1)
    times = {"terms": share * t_terms, "eigen": share * t_eigen, "batched": 1.0}
    if bounds:
        times["bounds"] = share * t_bounds
    projection = np.abs(G @ R).max(axis=(1, 2))
    return MCSStack(idx[keep], ind[keep], R[keep], M[keep], C[keep], K[keep], F[keep], G[keep], s[keep], V[keep],
                    W[keep], errs, solver[keep], projection[keep], times)


def _eigh(K, M, use, s, V, W) -> np.ndarray:
    """The undamped symmetric points ``use`` in place (s, V = [x; s x], W = [s̄ M x; x]); which succeeded."""
    good = np.zeros(use.shape, bool)
    idx = np.flatnonzero(use)
    if not idx.size:
        return good
    Ms = 0.5 * (M[idx] + M[idx].transpose(0, 2, 1))
    Ks = 0.5 * (K[idx] + K[idx].transpose(0, 2, 1))
    mv, U = np.linalg.eigh(Ms)
    pd = np.all(mv > 0, axis=1)
    S = (U / np.sqrt(np.where(mv > 0, mv, 1.0))[:, None, :]) @ U.transpose(0, 2, 1)  # M^(-1/2)
    mu, Y = np.linalg.eigh(S @ Ks @ S)
    X = S @ Y  # Xᵀ M X = I, as LAPACK's sygv normalises
    mag = np.abs(mu)
    spread = mag.max(axis=1) <= EIGH_SPREAD_MAX * np.maximum(mag.min(axis=1), np.finfo(float).tiny)
    root = np.sqrt(mag)
    sj = np.concatenate([np.where(mu >= 0, 1j * root, root), np.where(mu >= 0, -1j * root, -root)], axis=1)
    Xs = np.concatenate([X, X], axis=2)
    s[idx] = sj
    V[idx] = np.concatenate([Xs, Xs * sj[:, None, :]], axis=1)
    W[idx] = np.concatenate([(Ms @ Xs) * np.conj(sj)[:, None, :], Xs.astype(complex)], axis=1)
    good[idx] = pd & spread & np.all(np.isfinite(sj), axis=1)
    return good


def _eig(K, C, M, use, s, V, W) -> np.ndarray:
    """The damped points ``use`` in place, from eig(E⁻¹A); W from the rows of V⁻¹E⁻¹; which succeeded."""
    good = np.zeros(use.shape, bool)
    idx = np.flatnonzero(use)
    if not idx.size:
        return good
    k = K.shape[1]
    try:
        MK = np.linalg.solve(M[idx], K[idx])
        MC = np.linalg.solve(M[idx], C[idx])
    except np.linalg.LinAlgError:
        return good
    A = np.zeros((idx.size, 2 * k, 2 * k))
    A[:, :k, k:] = np.eye(k)
    A[:, k:, :k], A[:, k:, k:] = -MK, -MC
    sj, Vj = np.linalg.eig(A)
    cond = np.linalg.cond(Vj)
    fine = np.isfinite(cond) & (cond <= VECTOR_CONDITION_MAX) & np.all(np.isfinite(sj), axis=1)
    Vi = np.linalg.inv(np.where(fine[:, None, None], Vj, np.eye(2 * k)))  # rows: left vectors of E⁻¹A
    Einv = np.zeros_like(A)
    Einv[:, :k, :k] = np.eye(k)
    Einv[:, k:, k:] = np.linalg.inv(M[idx])
    Wh = Vi @ Einv  # wᴴ = uᴴ E⁻¹
    Wj = np.conj(Wh).transpose(0, 2, 1)
    Wj = Wj / np.maximum(np.linalg.norm(Wj, axis=1, keepdims=True), np.finfo(float).tiny)
    s[idx], V[idx], W[idx] = sj, Vj, Wj
    good[idx] = fine
    return good


def _solver_bounds(K, C, M, mags, s, V, W) -> np.ndarray:
    """:func:`linexport.eigen.error_bounds` for the MCS pencils E = diag(I, M), A = [[0, I], [−K, −C]],
    stacked, with the rounding of the sums the entries were formed from (``mags``: |M|, |C|, |K| terms)."""
    k = K.shape[1]
    u = BOUND_ULPS * np.finfo(float).eps
    v1, v2 = V[:, :k], V[:, k:]
    w1, w2 = np.conj(W[:, :k]), np.conj(W[:, k:])
    EV2 = M @ v2
    denom = np.abs(np.sum(w1 * v1, axis=1) + np.sum(w2 * EV2, axis=1))
    AV1, AV2 = v2, -(K @ v1) - C @ v2
    residual = np.abs(np.sum(w1 * (AV1 - v1 * s[:, None, :]), axis=1)
                      + np.sum(w2 * (AV2 - EV2 * s[:, None, :]), axis=1))
    absM, absC, absK = mags
    a1, a2 = np.abs(v1), np.abs(v2)
    absW1, absW2 = np.abs(W[:, :k]), np.abs(W[:, k:])
    sabs = np.abs(s)[:, None, :]
    rounding = u * (np.sum(absW1 * (a2 + a1 * sabs), axis=1)
                    + np.sum(absW2 * (absK @ a1 + absC @ a2 + (absM @ a2) * sabs), axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denom > 0, (residual + rounding) / denom, np.inf)


def _reverse_mode(mech: Mechanism, eigenvalues: int, directions: int) -> bool:
    """Whether the bounds' changes come by reverse mode: as the single-point path decides
    (:func:`~.bounds._derivative_changes`), fewer real parts than displacements on an SX graph."""
    return 2 * eigenvalues < directions and reverse_mode_cheap(mech)


def _propagated(mech, args, first, D, opts, T, G, sigma, Gd, R, dep, s, V, W, M):
    """The first-order change of each point's eigenvalues under its possible error (:mod:`.bounds`), and
    which points kept their structure within it (the others go the single-point way).

    As the single-point path (:func:`~.bounds._derivative_changes`): where the eigenvalues' real parts are
    fewer than the displacements, on an SX graph, by reverse mode (the gradient of each eigenvalue's
    numerator, :meth:`.mcs.MCS.eigenvalue_gradient`'s weights, stacked), the structure tests on δΦ_q
    alone; else by the forward-mode changes of every term (along the unit vectors where the displacements
    outnumber the coordinates: the map is linear)."""
    B, n, k = R.shape
    count = np.sum(np.any(D != 0, axis=2), axis=1)
    J = D.shape[1]
    structure = np.ones(B, bool)
    if J == 0:
        return np.zeros(s.shape), structure
    reverse = _reverse_mode(mech, s.shape[1], J)
    if reverse:  # only the size of δΦ_q enters (the structure tests)
        norms = phi_q_direction_norms_batch(mech, args[0], args[3], args[4], D)
    elif J > n:
        unit = first_order_directions_batch(mech, *args, np.broadcast_to(np.eye(n), (B, n, n)))
        dT = {name: np.einsum("bjn,bnx->bjx", D, x.reshape(B, n, -1)).reshape(B, J, *x.shape[2:])
              for name, x in unit.items()}
        dG = dT["Phi_q"]
    else:
        dT = first_order_directions_batch(mech, *args, D)
        dG = dT["Phi_q"]  # (B, J, m, n)
    if not reverse:
        norms = np.sum(np.square(dG), axis=(2, 3))
    size = np.sqrt(np.sum(norms, axis=1))  # ‖δΦ_q‖_F over the directions, in quadrature
    # the rank decision, as the single-point path judges it (MCS.term_derivatives): certain from the
    # singular values where they tell, else by its own pivoted QR
    may = rank_may_change_stack(*sigma, PROPAGATION_SAFETY * size, opts.rank_tol)  # (G's singular value bounds)
    for i in np.flatnonzero(np.isnan(may)):
        dGi = dG[i, :count[i]] if not reverse else \
            phi_q_directions(mech.with_parameter_values(args[3][i]), args[0][i], float(args[4][i, 0]), D[i, :count[i]])
        may[i] = rank_may_change(G[i], dGi, opts.rank_tol, PROPAGATION_SAFETY)
    structure &= may == 0.0
    inv = np.linalg.inv(Gd)
    # the partition's test as the single-point path makes it: ‖Φ_d⁻¹‖_F ‖δΦ_q‖_F bounds ‖Φ_d⁻¹δΦ_d‖_F
    move = np.linalg.norm(inv, axis=(1, 2)) * size
    structure &= PROPAGATION_SAFETY * move < 0.5
    X = {"M": T["M"], "C": -T["f_qd"], "K": T["H"] - T["f_q"]}
    v1, v2 = V[:, :k], V[:, k:]
    w2 = np.conj(W[:, k:])
    rows = np.arange(B)[:, None]
    if reverse:  # N = −(aᵀδK b₁ + aᵀδC b₂ + aᵀδM c) + Σ ξᵀ δΦ_r (·): MCS.eigenvalue_gradient's pairs
        a, b1, b2 = R @ w2, R @ v1, R @ v2
        c = b2 * s[:, None, :]
        Kf, Cf, Mf = X["K"], X["C"], X["M"]
        invT = inv.transpose(0, 2, 1)
        Kt, Ct, Mt = Kf.transpose(0, 2, 1), Cf.transpose(0, 2, 1), Mf.transpose(0, 2, 1)
        Y = np.concatenate([Kf @ b1 + Cf @ b2 + Mf @ c, Kt @ a, Ct @ a, Mt @ a], axis=2)[rows, dep]
        Xi = invT @ Y.real + 1j * (invT @ Y.imag)  # Φ_d⁻ᵀ y_d for the four y at once (every row retained)
        E = a.shape[2]
        xi = [Xi[:, :, i * E:(i + 1) * E] for i in range(4)]
        pairs = {"K": [(-a, b1)], "C": [(-a, b2)], "M": [(-a, c)],
                 "Phi_q": [(xi[0], a), (xi[1], b1), (xi[2], b2), (xi[3], c)]}
        grad = eigen_gradients_batch(mech, *args, pairs)  # (B, 2k, n)
        ds = D @ grad.transpose(0, 2, 1)  # (B, J, 2k): each direction's change of each numerator
    else:
        dX = {"M": dT["M"], "C": -dT["f_qd"], "K": dT["H"] - dT["f_q"]}
        dR = np.zeros((B, J, n, k))
        dR[rows, :, dep] = -np.einsum("bmr,bjrk->bmjk", inv, np.einsum("bjrn,bnk->bjrk", dG, R))

        def reduced(name):  # δ(RᵀXR) per direction, real (B × J × k × k): δRᵀ X R + Rᵀ δX R + Rᵀ X δR
            Xn, dXn = X[name], dX[name]
            return (np.einsum("bjnk,bnl->bjkl", dR, Xn @ R)
                    + np.einsum("bnk,bjnl->bjkl", R, np.einsum("bjnm,bml->bjnl", dXn, R))
                    + np.einsum("bnk,bjnl->bjkl", Xn.transpose(0, 2, 1) @ R, dR))

        def form(dA, v):  # wᵀ δA v per direction and eigenvalue (B × J × 2k)
            return np.einsum("bka,bjka->bja", w2, np.einsum("bjkl,bla->bjka", dA, v))

        ds = -(form(reduced("K"), v1) + form(reduced("C"), v2) + s[:, None, :] * form(reduced("M"), v2))
    EV = np.concatenate([v1, M @ v2], axis=1)
    denom = np.abs(np.sum(np.conj(W) * EV, axis=1))[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        dsa = np.abs(ds) / denom
    j = np.arange(J)[None, :, None]
    valid = j < count[:, None, None]
    head = np.where(first[:, None], dsa[:, 0], 0.0)
    along = np.where(valid & (j >= first[:, None, None]), dsa, 0.0)
    out = np.maximum(head, np.sqrt(np.sum(along ** 2, axis=1)))
    return out, structure
