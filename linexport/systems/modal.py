r"""Modal reduced-order models from a few eigenpairs (the generalized-eigenanalysis ROMs of the paper's ref. [6]).

For the pencil E ẋ = A x + B u, y = C x + D u (any method; for RCS the
descriptor of Eq. 9), the k physical modes nearest σ are computed by the
eigen engine (:func:`linexport.eigen.eigenpairs`: dense QZ with both sides for
small pencils, sparse shift-invert otherwise), with right eigenvectors v
(A v = s E v) and left eigenvectors w (wᴴA = s wᴴE).  With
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
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..eigen import DENSE_PAIRS_MAX, PAIR_TOL, REAL_TOL, Classifier, eigenpairs
from ..errors import MethodError
from ..matrices import to_csc, to_dense
from .statespace import Realization

__all__ = ["modal_realization"]


def modal_realization(E, A, B, C, D, k: int, classifier: Classifier | None = None, *, sigma: complex = 0.0,
                      static_correction: bool = True, solver: str = "auto") -> Realization:
    """The real modal realization of the ``k`` physical modes nearest ``sigma``.

    Parameters
    ----------
    E, A, B, C, D : matrices of the pencil and its inputs/outputs (sparse or dense).
    k : int
        Number of modes (a conjugate pair or a real eigenvalue each).
    classifier : Classifier, optional
        How spurious eigenvalues are told apart (default: the finite ones are physical).
    sigma : complex
        Shift: the modes nearest it are kept.
    static_correction : bool
        Add the truncated modes' static contribution to the feedthrough.
    solver : {"auto", "qz", "shift-invert"}
        As in :func:`linexport.eigen.eigenpairs`, except that "auto" is QZ up to
        :data:`linexport.eigen.DENSE_PAIRS_MAX` states.

    Returns
    -------
    Realization
        States ``mode{i}`` (a real eigenvalue) or ``mode{i}_re``, ``mode{i}_im`` (a pair), in block order.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise MethodError(f"modes: expected a positive number of modes, received {k!r}")
    A, E = to_csc(A), to_csc(E)
    B, C, D = (np.asarray(to_dense(x), dtype=float) for x in (B, C, D))
    cls = classifier if classifier is not None else Classifier.infinite(None)
    if solver == "auto" and A.shape[0] <= DENSE_PAIRS_MAX:
        solver = "qz"  # a small model: one QZ gives both sides at once
    spec = eigenpairs(A, E, cls, int(k), sigma, right=True, left=True, solver=solver)
    s, Vx, Wx = spec.physical, spec.right, spec.left
    blocks_A, rows_B, cols_C, names, done = [], [], [], [], set()
    for j, v in enumerate(s):
        if j in done:
            continue
        w, x = Wx[:, j], Vx[:, j]
        i = len(blocks_A)
        if abs(v.imag) <= REAL_TOL * max(abs(v), 1.0):
            # a real eigenvalue's vectors may carry an arbitrary complex phase: rotate them real
            k0 = int(np.argmax(np.abs(x)))
            x = x * (abs(x[k0]) / x[k0])
            beta = (np.conj(w) @ B) / (np.conj(w) @ (E @ x))
            blocks_A.append(np.array([[v.real]]))
            rows_B.append(beta.real[None, :])
            cols_C.append((C @ x).real[:, None])
            names.append(f"mode{i}")
            done.add(j)
        else:
            beta = (np.conj(w) @ B) / (np.conj(w) @ (E @ x))
            partner = [p for p in range(s.size) if p not in done and p != j and abs(s[p] - np.conj(v)) < PAIR_TOL * abs(v)]
            done.update([j, *partner[:1]])
            blocks_A.append(np.array([[v.real, -v.imag], [v.imag, v.real]]))
            rows_B.append(np.vstack([beta.real, beta.imag]))
            cols_C.append(np.column_stack([2 * (C @ x).real, -2 * (C @ x).imag]))
            names += [f"mode{i}_re", f"mode{i}_im"]
    Ar = sla.block_diag(*blocks_A)
    Br = np.vstack(rows_B)
    Cr = np.hstack(cols_C)
    Dr = D.copy()
    if static_correction:
        try:
            full0 = -C @ spla.splu(sp.csc_array(A)).solve(B) + D
        except RuntimeError:
            raise MethodError("modes: the model is singular at s = 0; pass static_correction=False") from None
        rom0 = -Cr @ np.linalg.solve(Ar, Br) + D
        Dr = Dr + (full0 - rom0)
    return Realization(Ar, Br, Cr, Dr, tuple(names), "modal")
