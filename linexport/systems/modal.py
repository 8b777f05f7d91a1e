r"""Modal reduced-order models from a few eigenpairs (the generalized-eigenanalysis ROMs of the paper's ref. [6]).

For the pencil E ẋ = A x + B u, y = C x + D u (any method; for RCS the
descriptor of Eq. 9), the k modes nearest σ are computed by the sparse
shift-invert solver, with right eigenvectors v (A v = s E v) and left
eigenvectors w (wᴴA = s wᴴE, from the transposed pencil).  With
x ≈ Σ v ξ, the modal equations are decoupled,

.. math:: \dot\xi = s\,\xi + \frac{w^{\mathrm H}B}{w^{\mathrm H}E v}\,u,

and each conjugate pair is written in real form (a, b) with ξ = a + ib:
[ȧ; ḃ] = [[σ, −ω], [ω, σ]][a; b] + [Re β; Im β] u, y ≈ 2 C (Re v · a − Im v · b).
Infinite (RCS) eigenvalues are never among the k; for UCS the spurious modes
are left out by the velocity-constraint test.  With ``static_correction``
the feedthrough gains the static contribution of the truncated modes
(G(0) of the full model minus that of the modal part: the residual
flexibility), so that the ROM is exact at ω = 0.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError, MethodError
from ..matrices import _equilibration
from ..spectrum import _first_modes, _physical_count, _shift_invert, _velocity_violation, _with_conjugates

__all__ = ["modal_realization"]


def _left_vectors(As, Es, s, nev, sigma):
    """Left eigenvectors of (As, Es) for the eigenvalues s (from the transposed pencil)."""
    sl, W = _shift_invert(As.T.tocsc(), Es.T.tocsc(), nev, np.conj(sigma) if np.iscomplexobj(sigma) else sigma)
    out = np.empty((As.shape[0], s.size), dtype=complex)
    for j, v in enumerate(s):
        i = int(np.argmin(np.abs(sl - np.conj(v))))  # Aᵀ w = conj(s)... for real pencils the set is conjugate-closed
        if abs(sl[i] - np.conj(v)) > 1e-6 * max(abs(v), 1.0):
            i = int(np.argmin(np.abs(sl - v)))
            if abs(sl[i] - v) > 1e-6 * max(abs(v), 1.0):
                raise ConvergenceError(f"modal reduction: no left eigenvector found for s = {v:.6g}")
            out[:, j] = np.conj(W[:, i])
        else:
            out[:, j] = W[:, i]
    return out


def modal_realization(E, A, B, C, D, k: int, *, sigma: complex = 0.0, n: int | None = None, phi_q=None,
                      static_correction: bool = True):
    """Real modal state-space matrices (Ar, Br, Cr, Dr) and the kept eigenvalues, one per block in block order.

    Parameters
    ----------
    E, A, B, C, D : matrices of the pencil and its inputs/outputs (sparse or dense).
    k : int
        Number of modes (a conjugate pair or a real eigenvalue each).
    sigma : complex
        Shift: the modes nearest it are kept.
    n, phi_q : optional
        For UCS: the number of coordinates and Φ_q, to leave the spurious modes out.
    static_correction : bool
        Add the truncated modes' static contribution to the feedthrough.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise MethodError(f"modes: expected a positive number of modes, received {k!r}")
    A, E = sp.csc_array(A), sp.csc_array(E)
    B, C, D = (np.asarray(x.toarray() if sp.issparse(x) else x, dtype=float) for x in (B, C, D))
    r, c = _equilibration(abs(A) + abs(E))  # Ruiz: (D_r A D_c, D_r E D_c) has the same eigenvalues
    As = sp.csc_array(sp.diags_array(r) @ A @ sp.diags_array(c))
    Es = sp.csc_array(sp.diags_array(r) @ E @ sp.diags_array(c))
    N = As.shape[0]
    if N <= 2000:  # small: dense QZ with left and right vectors
        import scipy.linalg as sla

        (alpha, beta), Wd, Vd = sla.eig(As.toarray(), Es.toarray(), left=True, right=True,
                                        homogeneous_eigvals=True)
        finite = np.abs(beta) > 1e-10 * np.hypot(np.abs(alpha), np.abs(beta))
        s, V, W = alpha[finite] / beta[finite], Vd[:, finite], Wd[:, finite]
        keep = np.arange(s.size)
        if phi_q is not None:
            measure = _velocity_violation(phi_q, (c[:, None] * V)[:n])
            keep = np.sort(np.argsort(measure, kind="stable")[:_physical_count(measure, 1e-3)])
        idx = _first_modes(s[keep], k, sigma)
        if idx is None:
            raise MethodError(f"modes: {k} modes requested, the model has fewer")
        sel = keep[idx]
        s, V, W = s[sel], V[:, sel], W[:, sel]
    else:
        nev = 2 * k + (2 * phi_q.shape[0] + 4 if phi_q is not None else 2)
        while True:
            if nev >= N - 2:
                raise MethodError(f"modes: {k} modes requested from a model of {N} states; "
                                  "use the full model (to_statespace() without modes)")
            s, V = _shift_invert(As, Es, nev, sigma)
            if np.iscomplexobj(sigma) and np.imag(sigma) != 0:
                s, V = _with_conjugates(s, V)
            if phi_q is not None:
                measure = _velocity_violation(phi_q, (c[:, None] * V)[:n])
                order = np.argsort(measure, kind="stable")
                keep = np.sort(order[:_physical_count(measure, 1e-3)])
            else:
                keep = np.arange(s.size)
            idx = _first_modes(s[keep], k, sigma)
            if idx is not None:
                sel = keep[idx]
                break
            nev = min(2 * nev, N - 3)
        s, V = s[sel], V[:, sel]
        W = _left_vectors(As, Es, s, nev, sigma)
    # right vectors of the unscaled pencil: x = D_c y; left vectors: w = D_r z
    Vx = c[:, None] * V
    Wx = r[:, None] * W
    blocks_A, cols_B, cols_C, done = [], [], [], set()
    values = []
    for j, v in enumerate(s):
        if j in done:
            continue
        w, x = Wx[:, j], Vx[:, j]
        values.append(v)
        beta = (np.conj(w) @ B) / (np.conj(w) @ (E @ x))
        if abs(v.imag) <= 1e-9 * max(abs(v), 1.0):
            # a real eigenvalue's vectors may carry an arbitrary complex phase: rotate them real
            k0 = int(np.argmax(np.abs(x)))
            x = x * (abs(x[k0]) / x[k0])
            beta = (np.conj(w) @ B) / (np.conj(w) @ (E @ x))
            blocks_A.append(np.array([[v.real]]))
            cols_B.append(beta.real[None, :])
            cols_C.append((C @ x).real[:, None] * 1.0)
            done.add(j)
        else:
            partner = [i for i in range(s.size) if i not in done and i != j and abs(s[i] - np.conj(v)) < 1e-6 * abs(v)]
            done.update([j, *partner[:1]])
            blocks_A.append(np.array([[v.real, -v.imag], [v.imag, v.real]]))
            cols_B.append(np.vstack([beta.real, beta.imag]))
            cols_C.append(np.column_stack([2 * (C @ x).real, -2 * (C @ x).imag]))
    from scipy.linalg import block_diag

    Ar = block_diag(*blocks_A)
    Br = np.vstack(cols_B)
    Cr = np.hstack(cols_C)
    Dr = D.copy()
    if static_correction:
        try:
            full0 = -C @ spla.splu(A).solve(B) + D
        except RuntimeError:
            raise MethodError("modes: the model is singular at s = 0; pass static_correction=False") from None
        rom0 = -Cr @ np.linalg.solve(Ar, Br) + D
        Dr = Dr + (full0 - rom0)
    return Ar, Br, Cr, Dr, np.array(values)
