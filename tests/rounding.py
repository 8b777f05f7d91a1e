"""The rounding floor of an eigenvalue: the error that no machine is promised to beat.

A backward-stable eigen-solver returns the exact eigenvalues of a pencil whose entries moved by a few units in
the last place; which few, and whether the error then lands near zero or near its bound, depends on the BLAS
kernel (summation order, FMA).  So a check that a bound is *not too pessimistic* cannot compare it with one
run's error when that error is at the rounding level: it compares with

    floor(s) = eps · |w|ᵀ(|A| + |s| |E|)|v| / |wᴴ E v|,

the first-order change of s when every entry of the pencil (A, E) moves by one ulp of itself (componentwise
condition number times eps; Higham, *Accuracy and Stability of Numerical Algorithms*, §7.2, for the pencil
form Stewart & Sun VI.2).  It is a property of the pencil, the same on every kernel to O(eps) relative, and
computed here from SciPy's dense QZ (LAPACK ggev), independently of the code under test.
"""

import numpy as np
import scipy.linalg as sla

from linexport.matrices import to_dense


def rounding_floor(lin) -> np.ndarray:
    """``floor(s)`` (module text) for each of ``lin.eigenvalues()``, from the pencil ``lin.pencil()``."""
    E, A, _ = lin.pencil()
    A, E = np.asarray(to_dense(A), float), np.asarray(to_dense(E), float)
    (alpha, beta), W, V = sla.eig(A, E, left=True, right=True, homogeneous_eigvals=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(np.abs(beta) > 0, alpha / beta, np.inf)
    out = []
    for s in lin.eigenvalues():
        j = int(np.argmin(np.abs(lam - s)))
        v, w = V[:, j], W[:, j]
        size = np.abs(w) @ (np.abs(A) + abs(s) * np.abs(E)) @ np.abs(v)
        out.append(np.finfo(float).eps * size / abs(np.conj(w) @ E @ v))
    return np.array(out)
