r"""Exact eigenvalue sensitivities dλ/dp through the equilibrium.

At a static equilibrium the equations r(q, λ, p) = [f − Φ_qᵀλ; Φ] = 0 define q(p) and λ(p); the implicit
function theorem gives

.. math:: \begin{bmatrix}\mathbf f_{\mathbf q} - \mathbf H & -\boldsymbol\Phi_{\mathbf q}^{\mathrm T}\\
          \boldsymbol\Phi_{\mathbf q} & \mathbf 0\end{bmatrix}
          \begin{bmatrix}d\mathbf q/dp\\ d\boldsymbol\lambda/dp\end{bmatrix} = -\frac{\partial\mathbf r}{\partial p},

and the physical eigenvalues s of the constrained linearization, those of the descriptor pencil of
Eq. 9 (A v = s E v, E = diag(I, M, 0), A = [[0, I, 0], [−K, −C, −Φ_qᵀ], [−Φ_q, 0, 0]]) — the same for MCS
and RCS at a static point, and UCS's limit as α → ∞ — change by

.. math:: \frac{ds}{dp} = \frac{\mathbf w^{\mathrm H}(d\mathbf A - s\,d\mathbf E)\mathbf v}
                              {\mathbf w^{\mathrm H}\mathbf E\mathbf v},

with right and left eigenvectors v, w, and dA, dE the total derivatives of the pencil, exact by
forward-mode AD of the first-order terms (:func:`linexport.terms.first_order_terms_derivative`) along
(dq/dp, dp, dλ/dp).  Nothing is differenced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..eigen import qz
from ..equilibrium import OperatingPoint, independent_constraints
from ..errors import AccuracyWarning, MethodError, Note, note
from ..matrices import DENSE_MAX, first_order_pencil, to_dense
from ..model import Mechanism
from ..terms import first_order_terms, first_order_terms_derivative

__all__ = ["Sensitivity", "sensitivity"]


@dataclass(frozen=True)
class Sensitivity:
    """Eigenvalues of the constrained linearization at a static equilibrium and their parameter derivatives.

    Attributes
    ----------
    parameters : tuple of str
        The parameters differentiated, in column order.
    eigenvalues : ndarray of complex, (k,)
        The physical eigenvalues (sorted by modulus, then imaginary part).
    d_eigenvalues : ndarray of complex, (k, P)
        ds/dp for each eigenvalue and parameter.  A repeated (semi-simple) eigenvalue's members get the
        derivatives of how the cluster splits, per parameter (the pairing with members is arbitrary); a
        defective one (a Jordan block, e.g. a free coordinate's double zero) is not differentiable: NaN.
    d_q : ndarray, (n, P)
        dq/dp of the equilibrium.
    modes : ndarray of complex, (n, k)
        The right eigenvectors' coordinate parts (mode shapes in q), unit 2-norm.
    notes : tuple of Note
        ``"defective"`` when some derivatives are NaN (with an AccuracyWarning).
    """

    parameters: tuple[str, ...]
    eigenvalues: np.ndarray
    d_eigenvalues: np.ndarray
    d_q: np.ndarray
    modes: np.ndarray
    notes: tuple[Note, ...] = ()


def _pencil(M, K, C, G) -> tuple[np.ndarray, np.ndarray]:
    """Dense (E, A) of the descriptor of Eq. 9 (:func:`linexport.matrices.first_order_pencil`)."""
    E, A, _ = first_order_pencil(M, C, K, np.zeros((M.shape[0], 0)), G)
    return to_dense(E), to_dense(A)


#: A cluster whose |wᴴEv| is below this times |w| |Ev| is defective (a Jordan block): no derivative.
DEFECTIVE_TOL = 1e-8
#: Eigenvalues within this relative distance of each other are one cluster (a repeated eigenvalue).
CLUSTER_TOL = 1e-8


def _clusters(s: np.ndarray) -> list[np.ndarray]:
    """Groups of (nearly) equal eigenvalues, as index arrays."""
    scale = max(float(np.max(np.abs(s), initial=0.0)), 1e-300)
    groups: list[list[int]] = []
    for i, z in enumerate(s):
        for g in groups:
            if abs(s[g[0]] - z) <= CLUSTER_TOL * scale:
                g.append(i)
                break
        else:
            groups.append([i])
    return [np.array(g) for g in groups]


def _derivatives(s, V, W, E, dA, dE, clusters) -> np.ndarray:
    """ds along one parameter: wᴴ(dA − s dE)v / wᴴEv for a simple eigenvalue; for a repeated semi-simple
    one the eigenvalues of (W_cᴴ E V_c)⁻¹ W_cᴴ (dA − s dE) V_c (how the cluster splits; the pairing with its
    members is arbitrary); NaN for a defective one (W_cᴴ E V_c singular: not differentiable, s ~ √p)."""
    out = np.empty(s.size, dtype=complex)
    for g in clusters:
        Vc, Wc = V[:, g], W[:, g]
        EV = E @ Vc
        G = np.conj(Wc).T @ EV
        D = np.conj(Wc).T @ (dA @ Vc - (dE @ Vc) * s[g][None, :])
        # defective where wᴴEv vanishes beside |w| |Ev| (an eigenvalue condition number beyond 1e8)
        if np.linalg.svd(G, compute_uv=False)[-1] <= DEFECTIVE_TOL * np.linalg.norm(Wc) * np.linalg.norm(EV):
            out[g] = np.nan
            continue
        if g.size == 1:
            out[g] = D[0, 0] / G[0, 0]
            continue
        out[g] = np.sort_complex(np.linalg.eigvals(np.linalg.solve(G, D)))
    return out


def sensitivity(mech: Mechanism, op: OperatingPoint, parameters=None, *, rank_tol: float = 1e-8) -> Sensitivity:
    """dλ/dp of every physical eigenvalue and dq/dp of the equilibrium, for the named parameters.

    Parameters
    ----------
    mech : Mechanism
        The mechanism at the parameter values of ``op``.
    op : OperatingPoint
        A static equilibrium from :func:`linexport.static_equilibrium` (a constrained one, not a penalty
        equilibrium: its sensitivities are those of the constrained system, which UCS approaches as α grows).
    parameters : sequence of str, optional
        Parameter names (default: all of them).
    rank_tol : float
        Relative threshold for redundant constraint rows (left out, as RCS does).

    Raises
    ------
    MethodError
        For a moving operating point, unknown parameters, or a pencil above the dense size limit.
    """
    if not isinstance(op, OperatingPoint) or not op.static or op.kind == "penalty":
        raise MethodError("sensitivity: expected a static constrained equilibrium (lx.static_equilibrium), "
                          f"received {'a penalty equilibrium' if getattr(op, 'kind', '') == 'penalty' else 'a moving state'}")
    op.check(mech)
    names = [p.name for p in mech.parameters]
    parameters = tuple(names if parameters is None else ([parameters] if isinstance(parameters, str) else parameters))
    for p in parameters:
        if p not in names:
            raise MethodError(f"sensitivity: unknown parameter {p!r}; expected one of {', '.join(names)}")
    n, m = mech.n, mech.m
    q, zero, u, t = np.asarray(op.q), np.zeros(mech.n), np.asarray(op.u), op.t
    T = first_order_terms(mech, q, zero, u, t, np.asarray(op.lam))
    rows = independent_constraints(T.phi_q, rank_tol) if m else np.arange(0)
    G = to_dense(T.phi_q[rows]) if m else np.zeros((0, n))
    r = G.shape[0]
    if 2 * n + r > DENSE_MAX:
        raise MethodError(f"sensitivity: the pencil has {2 * n + r} rows, above the dense limit {DENSE_MAX}")
    lam_r = np.linalg.lstsq(G.T, T.f, rcond=None)[0] if r else np.zeros(0)
    lam = np.zeros(m)
    lam[rows] = lam_r
    T = first_order_terms(mech, q, zero, u, t, lam)
    K, C, M = to_dense(T.H - T.f_q), to_dense(-T.f_qd), to_dense(T.M)
    J = np.block([[to_dense(T.f_q - T.H), -G.T], [G, np.zeros((r, r))]])
    E, A = _pencil(M, K, C, G)
    alpha, beta, V, W, qz_notes = qz(A, E, right=True, left=True)  # retried on equivalent pencils if need be
    dof = n - r
    order = np.argsort(-np.abs(beta) / (np.abs(alpha) + np.abs(beta)))[: 2 * dof]  # the finite ones
    s = alpha[order] / beta[order]
    V, W = V[:, order], W[:, order]
    keep = np.lexsort((np.round(s.imag, 12), np.abs(s)))
    s, V, W = s[keep], V[:, keep], W[:, keep]
    clusters = _clusters(s)
    P = len(parameters)
    ds = np.zeros((s.size, P), dtype=complex)
    dq_all = np.zeros((n, P))
    for j, name in enumerate(parameters):
        e = np.zeros(len(names))
        e[names.index(name)] = 1.0
        D0 = first_order_terms_derivative(mech, q, zero, u, t, lam, zero, e, np.zeros(m))
        dr = np.concatenate([D0.f - to_dense(D0.phi_q[rows]).T @ lam_r if r else D0.f, D0.phi[rows]])
        sol = np.linalg.lstsq(J, -dr, rcond=None)[0]
        dq, dlam = sol[:n], np.zeros(m)
        dlam[rows] = sol[n:]
        D = first_order_terms_derivative(mech, q, zero, u, t, lam, dq, e, dlam)
        dE, dA = _pencil(to_dense(D.M), to_dense(D.H - D.f_q), to_dense(-D.f_qd), to_dense(D.phi_q[rows]))
        dE[:n, :n] = 0.0
        dA[:n, n:2 * n] = 0.0
        ds[:, j] = _derivatives(s, V, W, E, dA, dE, clusters)
        dq_all[:, j] = dq
    modes = V[:n]
    modes = modes / np.maximum(np.linalg.norm(modes, axis=0), 1e-300)
    notes = qz_notes
    if np.any(np.isnan(ds)):
        notes += (note("defective", f"sensitivity: {int(np.sum(np.isnan(ds).any(axis=1)))} eigenvalue(s) belong to a "
                      "Jordan block (a defective eigenvalue, e.g. a free coordinate's double zero): not "
                      "differentiable (s moves as √Δp), their derivatives are NaN", AccuracyWarning),)
    return Sensitivity(parameters, s, ds, dq_all, modes, notes)
