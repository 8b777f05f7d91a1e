r"""Batched linearization: many static operating points of one mechanism graph at once.

:func:`linearize_batch` linearizes B operating points (a sweep's, or any set sharing one graph: the points'
parameter values may differ) and returns the same :class:`~linexport.Linearization` for each that
:func:`linexport.linearize` gives, with its error bounds.  Where it can, it computes them together:

* the terms of every point by one mapped CasADi call per :data:`~linexport.terms.BATCH_WIDTH` points
  (:func:`~linexport.terms.first_order_terms_batch`), the bounds' directional derivatives likewise
  (:func:`~linexport.terms.first_order_directions_batch`);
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
single-point path decides it (:func:`~.partition.partition`, 0.1 ms a point), and the points that share
one are computed together.  A point goes the single-point way (:func:`linexport.linearize`) where its
configuration is singular or its coordinates were re-selected (that path's notes say so), where its
structure may change within its own error (the single-point path's :class:`~.method.StructureChange`:
the same tests), where its symmetric spectrum is wider than :data:`~linexport.eigen.EIGH_SPREAD_MAX`, or
where its eigenvectors are ill-conditioned (above :data:`VECTOR_CONDITION_MAX`).  Other methods, moving
points, ``eigs`` other than "all", a chosen ``solver`` and models beyond
:data:`~linexport.matrices.DENSE_MAX` coordinates go the single-point way throughout.  Each result's
``times`` has ``"batched"`` 1.0 where it was computed in the batch (its ``terms``, ``eigen`` and ``bounds``
are then its share of the batch's).  The results agree with single-point ones within their bounds, not
bitwise (another eigen-solver on the same terms: measured on the four-bar, the eigenvalues differ by at
most 2 % of their combined bounds, and the bounds by 0.6 %).
"""

from __future__ import annotations

import time
import warnings
from types import MappingProxyType

import numpy as np

from ..eigen import BOUND_ULPS, EIGH_SPREAD_MAX, SYMMETRY_TOL, Spectrum, sort_order
from ..equilibrium import OperatingPoint
from ..errors import AccuracyWarning, LinexportError, MethodError, note
from ..matrices import use_dense
from ..model import Mechanism
from ..terms import first_order_directions_batch, first_order_terms_batch
from .bounds import PROPAGATION_SAFETY
from .method import MethodTerms, get_method
from .partition import partition, rank_may_change
from .result import Linearization

__all__ = ["linearize_batch", "VECTOR_CONDITION_MAX"]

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


def _mcs(meth, opts, mechs, ops, bounds, vectors) -> dict[int, Linearization]:
    """The batched MCS points, by index; the others are left out (they go the single-point way)."""
    t0 = time.perf_counter()
    mech = mechs[0]
    for op, mk in zip(ops, mechs):
        op.check(mk)
    args = _stack(ops, mechs)
    T = first_order_terms_batch(mech, *args)
    groups: dict[tuple, list[int]] = {}
    for i, G in enumerate(T["Phi_q"]):  # each point's structure, chosen as the single-point path chooses it
        try:
            part = partition(G, mech.coordinates, opts.independent, opts.on_singular, opts.rank_tol)
        except LinexportError:  # the single-point path raises its own error for it
            continue
        if len(part.rows) == mech.m and not part.reselected and part.independent:
            # (a singular configuration or a re-selection: the single-point path says so in its notes)
            groups.setdefault((part.dependent, part.independent), []).append(i)
    t_partition = (time.perf_counter() - t0) / len(ops)
    out = {}
    for (dep, ind), idx in groups.items():
        sub = np.array(idx)
        found = _mcs_group(meth, opts, [mechs[i] for i in idx], [ops[i] for i in idx],
                           {key: x[sub] for key, x in T.items()}, tuple(a[sub] for a in args), list(dep), list(ind),
                           bounds, vectors, t_partition)
        out.update({idx[j]: lin for j, lin in found.items()})
    return out


def _mcs_group(meth, opts, mechs, ops, T, args, dep, ind, bounds, vectors, t_partition):
    """The points of one partition (dependent ``dep``, independent ``ind``), by index within the group."""
    t0 = time.perf_counter()
    mech = mechs[0]
    n, m = mech.n, mech.m
    rows = list(range(m))
    r, k = m, len(ind)
    G = T["Phi_q"]
    ok = np.ones(len(ops), bool)
    Gd, Gz = G[:, :, dep], G[:, :, ind]
    R = np.zeros((len(ops), n, k))
    R[:, ind, np.arange(k)] = 1.0
    R[:, dep] = -np.linalg.solve(Gd, Gz)  # regular: the partition's choice
    Rt = R.transpose(0, 2, 1)
    Kq, Cq, Mq = T["H"] - T["f_q"], T["f_qd"], T["M"]
    K, C, M, F = Rt @ Kq @ R, -(Rt @ Cq @ R), Rt @ Mq @ R, Rt @ T["f_u"]
    t_terms = time.perf_counter() - t0 + len(ops) * t_partition
    # the eigen-solutions: undamped symmetric points by eigh, damped ones by eig of E⁻¹A
    t1 = time.perf_counter()
    undamped = ~np.any(C != 0, axis=(1, 2))

    def symmetric(X):
        big = np.abs(X).max(axis=(1, 2))
        return np.abs(X - X.transpose(0, 2, 1)).max(axis=(1, 2)) <= SYMMETRY_TOL * big

    sym = undamped & symmetric(M) & symmetric(K)
    s = np.zeros((len(ops), 2 * k), complex)
    V = np.zeros((len(ops), 2 * k, 2 * k), complex)
    W = np.zeros_like(V)
    solver = np.array(["eigh" if x else "eig" for x in sym])  # "eig": LAPACK's geev of E⁻¹A, stacked
    ok &= _eigh(K, M, sym & ok, s, V, W) | (~sym)
    ok &= _eig(K, C, M, ~sym & ok, s, V, W) | sym
    t_eigen = time.perf_counter() - t1
    t2 = time.perf_counter()
    errs = None
    if bounds:
        absR = np.abs(R)
        absRt = absR.transpose(0, 2, 1)
        mags = (absRt @ np.abs(Mq) @ absR, absRt @ np.abs(Cq) @ absR,
                absRt @ (np.abs(T["H"]) + np.abs(T["f_q"])) @ absR)
        errs = _solver_bounds(K, C, M, mags, s, V, W)
        prop, structure = _propagated(mech, args, ops, opts, T, G, Gd, R, rows, dep, s, V, W, M, ok)
        ok &= structure
        errs = errs + PROPAGATION_SAFETY * prop
    t_bounds = time.perf_counter() - t2
    keep = np.flatnonzero(ok)
    share = 1.0 / max(keep.size, 1)
    results = {}
    names = tuple(mech.coordinates[i] for i in ind)
    options_used = MappingProxyType(opts.as_dict())
    projection = np.abs(G @ R).max(axis=(1, 2))
    dof = n - r
    for i in keep:
        op, mk = ops[i], mechs[i]
        order = sort_order(s[i])
        si = s[i][order]
        spec = Spectrum(si, np.zeros(0, complex), 0, "none", np.inf, np.zeros(si.size), str(solver[i]), None, None,
                        V[i][:, order] if vectors else None, W[i][:, order] if vectors else None)
        notes = list(op.notes)
        e = None
        if errs is not None:
            e = errs[i][order]
            worst = float(np.max(e / np.maximum(np.abs(si), 1e-300))) if e.size else 0.0
            if worst > 1e-4:  # as linearize's BOUND_WARN
                notes.append(note("accuracy", f"an eigenvalue's error bound is {worst:.1e} of its size (more than "
                                  "0.0001): it may have few correct digits", AccuracyWarning))
        terms = MethodTerms(M=M[i], C=C[i], K=K[i], F=F[i], R=R[i], Phi_q=G[i], constraint_rows=tuple(rows),
                            constraint_rank=r, states=names, operating_point=op,
                            residuals=MappingProxyType({"projection": float(projection[i])}))
        times = {"terms": share * t_terms, "eigen": share * t_eigen, "batched": 1.0}
        if bounds:
            times["bounds"] = share * t_bounds
        residuals = {f"operating_point_{key}": v for key, v in op.residuals.items()}
        residuals["projection"] = float(projection[i])
        results[i] = Linearization(
            method=meth.name, model=mk.name, parameters=MappingProxyType(mk.parameter_dict),
            coordinates=mk.coordinates, options=options_used, terms=terms, n=n, m=m, dof=dof,
            spectrum=spec, residuals=MappingProxyType(residuals),
            times=MappingProxyType(times), notes=tuple(dict.fromkeys(notes)), inputs=mk.inputs,
            outputs=mk.outputs, lambda_outputs=tuple(sorted(mk.graph.lambda_outputs)), method_object=meth,
            eigenvalue_bounds=e, mechanism=mk)
    return results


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


def _propagated(mech, args, ops, opts, T, G, Gd, R, rows, dep, s, V, W, M, ok):
    """The first-order change of each point's eigenvalues under its possible error (:mod:`.bounds`), and
    which points kept their structure within it (the others go the single-point way)."""
    B, n, k = R.shape
    first = np.array([op.correction is not None and bool(np.any(op.correction)) for op in ops])
    dirs = []
    for op, f in zip(ops, first):
        U = np.zeros((0, n)) if op.uncertainty is None else np.atleast_2d(op.uncertainty)
        U = U[np.any(U != 0, axis=1)]
        dirs.append(np.vstack([np.asarray(op.correction)[None], U]) if f else U)
    count = np.array([d.shape[0] for d in dirs])
    J = int(count.max(initial=0))
    structure = np.ones(B, bool)
    if J == 0:
        return np.zeros(s.shape), structure
    D = np.zeros((B, J, n))
    for i, d in enumerate(dirs):
        D[i, :d.shape[0]] = d
    if J > n:  # more directions than coordinates: along the n unit vectors, combined (the map is linear)
        unit = first_order_directions_batch(mech, *args, np.broadcast_to(np.eye(n), (B, n, n)))
        dT = {name: (D @ x.reshape(B, n, -1)).reshape(B, J, *x.shape[2:]) for name, x in unit.items()}
    else:
        dT = first_order_directions_batch(mech, *args, D)
    dG = dT["Phi_q"]  # (B, J, m, n)
    for i in range(B):  # the rank decision, as the single-point path judges it (MCS.term_derivatives)
        structure[i] = not rank_may_change(G[i], dG[i, :count[i]], opts.rank_tol, PROPAGATION_SAFETY)
    inv = np.linalg.inv(Gd)
    dGr = dG[:, :, rows]
    dR = np.zeros((B, J, n, k))
    dR[:, :, dep] = -(inv[:, None] @ (dGr @ R[:, None]))
    # the partition's test as the single-point path makes it: ‖Φ_d⁻¹‖_F ‖δΦ_q‖_F bounds ‖Φ_d⁻¹δΦ_d‖_F
    move = np.linalg.norm(inv, axis=(1, 2)) * np.sqrt(np.sum(np.square(dG), axis=(1, 2, 3)))
    structure &= PROPAGATION_SAFETY * move < 0.5
    X = {"M": T["M"], "C": -T["f_qd"], "K": T["H"] - T["f_q"]}
    dX = {"M": dT["M"], "C": -dT["f_qd"], "K": dT["H"] - dT["f_q"]}
    v1, v2 = V[:, :k], V[:, k:]
    w2 = np.conj(W[:, k:])

    def change(name, v):  # wᵀ δ(RᵀXR) v per direction: (δR w)ᵀ X R v + (R w)ᵀ δX R v + (R w)ᵀ X δR v
        Xn, dXn = X[name], dX[name]
        Rw, Rv = R @ w2, R @ v
        return (np.sum((dR @ w2[:, None]) * (Xn @ Rv)[:, None], axis=2)
                + np.sum(Rw[:, None] * (dXn @ Rv[:, None]), axis=2)
                + np.sum((Xn.transpose(0, 2, 1) @ Rw)[:, None] * (dR @ v[:, None]), axis=2))

    ds = -(change("K", v1) + change("C", v2) + s[:, None, :] * change("M", v2))  # (B, J, 2k)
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
