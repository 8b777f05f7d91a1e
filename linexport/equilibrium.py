r"""Operating points: static equilibria (constrained and penalty) and given states.

The constrained static equilibrium solves the static form of Eq. 7,

.. math::

    \mathbf r(\mathbf q, \boldsymbol\lambda) =
    \begin{bmatrix} \mathbf f(\mathbf q, \mathbf 0, \mathbf u) -
        \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\lambda \\
        \boldsymbol\Phi(\mathbf q) \end{bmatrix} = \mathbf 0,

by Newton's method on (q, λ) with an Armijo line search on ‖r‖.  The Newton
steps are minimum-norm least-squares steps, so a rank-deficient Φ_q at the
solution (a singular configuration, Section 5.1) does not stop the iteration;
once q has converged the multipliers are recomputed as the minimum-norm
solution of Φ_qᵀλ = f, which is the choice that reproduces the paper's
singular-case spectrum.

The penalty formulation (Eq. 12) has its own static equilibrium,
f(q) = Φ_qᵀ Ξ Ω Φ(q), with a small constraint violation; see
:func:`penalty_equilibrium`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import Callable, Mapping, NamedTuple, Sequence

import casadi as ca
import numpy as np
import scipy.linalg as sla

import scipy.sparse as sp

from .errors import AccuracyWarning, ConvergenceError, OperatingPointError, SingularConfigurationError, note
from .matrices import (DENSE_MAX, Factorization, SparsePivotError, block, equilibrate, factorize, gram, one_blas_thread,
                       rank_certificate_pays, sparse_full_row_rank,
                       pivoted_qr, sigma_bounds, solve_or_lstsq, sparse_pivots, to_csc, to_dense, use_dense)
from .terms import (constraint_rates, first_order_terms, first_order_terms_batch,
                    penalty_first_order_terms)
from .model import Mechanism

__all__ = ["OperatingPoint", "static_equilibrium", "static_equilibria", "penalty_equilibrium", "operating_point"]


def _frozen(x) -> np.ndarray:
    a = np.array(x, dtype=float).reshape(-1)
    a.flags.writeable = False
    return a


def _frozen_rows(x, n: int) -> np.ndarray:
    a = np.array(x, dtype=float).reshape(-1, n)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class OperatingPoint:
    """A state of a mechanism about which it can be linearized.

    Attributes
    ----------
    q, qd, qdd : ndarray
        Coordinates, velocities and accelerations (n each).
    u : ndarray
        Inputs.
    t : float
        Time.
    lam : ndarray
        Lagrange multipliers (m); minimum-norm where Φ_q is rank deficient.
        For a penalty equilibrium, λ = Ξ Ω Φ (Eq. 11 at rest).
    kind : str
        ``"constrained"`` (static equilibrium of Eq. 7), ``"penalty"`` (static
        equilibrium of Eq. 12) or ``"state"`` (a given, possibly moving state).
    static : bool
        True if q̇ = q̈ = 0, so that Eqs. 16–18 apply.
    constraint_rank : int
        Numerical rank of Φ_q at q (relative tolerance ``rank_tol``).
    residuals : Mapping[str, float]
        ``force``: ‖f − M q̈ − Φ_qᵀλ‖∞; ``constraint``: ‖Φ‖∞;
        ``velocity``: ‖Φ̇‖∞.
    iterations : int
        Newton iterations used (0 for a given state).
    seconds : float
        Wall time of the computation.
    coordinates : tuple of str
        Names of q, in order.
    parameter_values : ndarray
        Parameter values of the mechanism the point was computed for.
    options : Mapping
        Tolerances and settings used.
    correction : ndarray or None
        An estimate of the remaining error of q: the Newton correction −J⁻¹r at the solution (None for a
        given state, which is exact by definition).  The eigenvalue bounds propagate it.
    uncertainty : ndarray (k, n) or None
        How far q can be off along the Newton matrix's least determined directions: row j is the singular
        vector of σ_j times (residual + rounding) / σ_j, in the equilibrated units, for every σ_j within
        :data:`UNCERTAIN_SPREAD` of the smallest (at most :data:`UNCERTAIN_DIRECTIONS`): large near a
        singular configuration, where the equilibrium is ill-posed, and one row per loop that can fold
        there.  Each row is propagated by the eigenvalue bounds, their effects added in quadrature (the
        residual's components along the directions are bounded jointly).
    notes : tuple of Note
        What the computation could not do as usual (``"ill-conditioned"``: the Newton matrix's condition
        estimate is beyond 1/eps, so q may be less accurate than its residual shows); linearizations about
        this point carry them.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    t: float
    lam: np.ndarray
    kind: str
    static: bool
    constraint_rank: int
    residuals: Mapping[str, float]
    iterations: int
    seconds: float
    coordinates: tuple[str, ...]
    parameter_values: np.ndarray
    options: Mapping[str, object] = field(default_factory=dict)
    correction: np.ndarray | None = None
    uncertainty: np.ndarray | None = None
    notes: tuple = ()

    @property
    def residual(self) -> float:
        """The largest of the residuals."""
        return max(self.residuals.values()) if self.residuals else 0.0

    def check(self, mech: Mechanism) -> None:
        """Raise :class:`OperatingPointError` unless this point belongs to ``mech``."""
        if self.coordinates != mech.coordinates:
            raise OperatingPointError(
                f"operating point has coordinates {self.coordinates[:4]}..., "
                f"expected those of model {mech.name!r}"
            )
        if not np.array_equal(self.parameter_values, mech.parameter_values):
            raise OperatingPointError(
                "operating point was computed for other parameter values than the mechanism's; "
                "recompute it with lx.static_equilibrium(mech)"
            )


def constraint_rank(phi_q, rank_tol: float) -> int:
    """Numerical rank of Φ_q: singular values above ``rank_tol`` times the largest (up to
    :data:`~linexport.matrices.DENSE_MAX` rows; a larger Φ_q is certified of full row rank by sparse
    pivoting, :func:`~linexport.matrices.sparse_pivots`, or a SingularConfigurationError says it is not)."""
    if phi_q.shape[0] == 0:
        return 0
    if isinstance(phi_q, np.ndarray):  # the small-model path (the policy of linexport.matrices)
        if not np.all(np.isfinite(phi_q)):
            raise ConvergenceError("the constraint Jacobian holds non-finite entries (NaN or inf) here: its rank "
                                   "is undefined; check the operating point and the parameter values")
        with one_blas_thread(max(phi_q.shape)):
            s = sla.lapack.dgesdd(phi_q[:, np.any(phi_q != 0, axis=0)], compute_uv=0)[1]
        return int(np.sum(s > rank_tol * s[0])) if s.size and s[0] > 0 else 0
    G = to_csc(phi_q)
    if not use_dense(G.shape[0]):
        cols = np.flatnonzero(np.diff(G.indptr))
        try:
            if cols.size < G.shape[0]:
                raise SparsePivotError(f"only {cols.size} coordinates are involved")
            if rank_certificate_pays(G[:, cols]) and sparse_full_row_rank(G, rank_tol):  # singular values
                return G.shape[0]
            sparse_pivots(G[:, cols], rank_tol)
        except SparsePivotError as exc:
            raise SingularConfigurationError(
                f"the sparse {G.shape[0]}x{G.shape[1]} constraint Jacobian is rank deficient or nearly so ({exc}); "
                f"its rank needs a dense SVD, beyond {DENSE_MAX} rows") from None
        return G.shape[0]
    with one_blas_thread():
        s = sla.svdvals(to_dense(G[:, np.flatnonzero(np.diff(G.indptr))]))  # the columns it involves
    return int(np.sum(s > rank_tol * s[0])) if s.size and s[0] > 0 else 0


#: A static equilibrium whose forces the minimum-norm multipliers leave unbalanced by more than this times the
#: force scale is no equilibrium (the four-bar flat past its leaning branch's fold: 1.4 of 10; a legitimate
#: near-singular one, tilted 1e-9 from the singular configuration: 2e-9).
UNBALANCED_MAX = 1e-6


#: Rows of Φ_q dependent to this relative size at the initial guess are redundant (dropped from Newton's
#: system): exact redundancy (Bricard's loop at a consistent guess: 1e-16), not a near-singular configuration
#: (a tilt of 1e-9 from the four-bar's singular one: 1e-9), whose rank the bounds must judge instead.
REDUNDANT_TOL = 1e-12


def independent_constraints(phi_q, rank_tol: float) -> np.ndarray:
    """Indices (ascending) of a maximal set of independent rows of Φ_q, by QR with column pivoting of Φ_qᵀ
    (all rows above :data:`~linexport.matrices.DENSE_MAX`, or where Φ_q has full row rank).

    Constraints redundant everywhere (Bricard's loop, shared equations) make the Newton matrix of the
    equilibrium singular in λ; Newton runs on these rows and the multipliers of all rows are then the
    minimum-norm ones.
    """
    m = phi_q.shape[0]
    if m == 0 or not use_dense(m):
        return np.arange(m)
    G = to_dense(phi_q)
    with one_blas_thread(max(G.shape)):
        d, piv = pivoted_qr(G.T)
    rank = int(np.sum(d > rank_tol * d[0])) if d.size and d[0] > 0 else 0
    return np.arange(m) if rank == m else np.sort(piv[:rank])


def min_norm_multipliers(phi_q, rhs: np.ndarray, rank_tol: float) -> np.ndarray:
    """λ of minimum norm among the least-squares solutions of Φ_qᵀλ = rhs.

    Up to :data:`~linexport.matrices.DENSE_MAX` rows by LAPACK's gelsd; larger ones from the augmented
    system [[γI, Φ_qᵀ], [Φ_q, 0]] [r; λ] = [rhs; 0] (SuperLU; γ = max|Φ_q| for its scaling), whose
    solution has Φ_q r = 0, so that Φ_qᵀλ is the projection of rhs on the range of Φ_qᵀ.
    """
    m, n = phi_q.shape
    if m == 0:
        return np.zeros(0)
    if use_dense(m):
        G = to_dense(phi_q)
        cols = np.flatnonzero(np.any(G != 0, axis=0))
        with one_blas_thread(max(m, cols.size)):
            lam, *_ = sla.lstsq(G[:, cols].T, np.asarray(rhs, dtype=float)[cols], cond=rank_tol,
                                lapack_driver="gelsd", check_finite=False)
        return lam  # rows of rhs outside the involved columns stay residual whatever λ
    G = to_csc(phi_q)
    gamma = float(abs(G).max()) or 1.0
    K = sp.block_array([[gamma * sp.identity(n, format="csc"), G.T], [G, None]], format="csc")
    return factorize(K, rank_tol)(np.concatenate([np.asarray(rhs, dtype=float), np.zeros(m)]))[n:]


def _finite(A) -> bool:
    """Whether every (stored) entry of a dense or sparse A is finite."""
    return bool(np.all(np.isfinite(A.data if sp.issparse(A) else A)))


def _inputs(mech: Mechanism, u) -> np.ndarray:
    if u is None:
        return np.zeros(mech.n_inputs)
    if isinstance(u, Mapping):
        out = np.zeros(mech.n_inputs)
        for key, value in u.items():
            if key not in mech.inputs:
                raise OperatingPointError(
                    f"model {mech.name!r} has no input {key!r}; expected one of {', '.join(mech.inputs) or '(none)'}"
                )
            try:
                out[mech.inputs.index(key)] = float(value)
            except (TypeError, ValueError):
                raise OperatingPointError(f"input {key!r}: expected a real number, received {value!r}") from None
        if not np.all(np.isfinite(out)):
            raise OperatingPointError(f"u: expected finite values, received {out.tolist()}")
        return out
    try:
        out = np.asarray(u, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise OperatingPointError(f"u: expected {mech.n_inputs} real numbers, received {u!r}") from None
    if out.shape != (mech.n_inputs,) or not np.all(np.isfinite(out)):
        raise OperatingPointError(f"u: expected {mech.n_inputs} finite values, received {np.asarray(u).tolist()}")
    return out


#: Residual components below this many ulps of |J|·|x| are rounding noise (the floor of the stopping test).
FLOOR_ULPS = 8.0
#: The rounding a computed equilibrium's residual carries beyond the |r| it shows, in ulps of |J| |x|
#: (:func:`least_determined`); smaller than the stopping floor, which keeps a margin for Newton.  With 8
#: the error bounds were 27-337 times the true errors on the paper's four-bar cases, with 2 they are 26-141.
UNCERTAINTY_ULPS = 2.0


def rounding_floor(J, x: np.ndarray, ulps: float = FLOOR_ULPS) -> np.ndarray:
    """Componentwise rounding floor of a residual r(x) with Jacobian J: ``ulps`` · eps · (|J| |x|).

    A residual cannot be evaluated more accurately than the change a rounding
    of x (eps·|x| per component) makes in it; for the penalty equilibrium this
    is α ω² times the rounding of Φ, which grows with α.
    """
    return ulps * np.finfo(float).eps * (abs(J) @ np.abs(x))


class _NewtonFailure(Exception):
    """Internal: Newton's method stopped; ``kind`` is "line-search", "stagnation" or "iterations"."""

    def __init__(self, kind: str, message: str, x: np.ndarray):
        super().__init__(message)
        self.kind, self.x = kind, x


class _Converged(NamedTuple):
    """Internal: where Newton's method stopped, after how many iterations, and its last factorization (whose
    ordering the polishing step reuses), None where it stopped before factoring."""

    x: np.ndarray
    iterations: int
    factorization: Factorization | None


def _newton(
    residual: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    scale: np.ndarray,
    tol: float,
    max_iter: int,
    rank_tol: float,
    what: str,
    nq: int,
) -> _Converged:
    """Damped Newton's method, affine covariant; minimum-norm steps where J is singular.

    Converged when every |r_i| ≤ tol · scale_i, ``scale`` being the size of the
    terms of each equation in its own units (:func:`equation_scales`), so that
    the test does not depend on the units.  The damping does not depend on
    them either: a step t·Δx is accepted when the simplified Newton
    correction J(x)⁻¹ r(x + t Δx) is smaller than (1 − t/4) of Δx (Deuflhard's
    natural monotonicity test, which no scaling of the equations changes),
    measured in the unknowns' own units (the column scaling of the
    equilibrated J), or when it meets the stopping test.  Where no step makes progress — the damping fails, or a
    full step no longer changes the coordinates (the first ``nq`` components
    below 1e3·eps of their size) — the point is accepted if every
    |r_i| ≤ tol · scale_i + floor_i, floor being the rounding floor
    (:func:`rounding_floor`): the equations cannot give more digits (a penalty
    equilibrium at α = 1e12).  A stagnating step is also accepted within √tol
    (slow convergence at a singular point).  Otherwise :class:`_NewtonFailure`
    says how and where it stopped.
    """
    x = np.array(x0, dtype=float)
    res, J = residual(x)
    eps = np.finfo(float).eps

    def excess(res, J, x, factor):  # > 1: not converged at this tolerance
        return float(np.max(np.abs(res) / (factor * scale + rounding_floor(J, x)))) if res.size else 0.0

    solve = None
    for it in range(max_iter + 1):
        if not np.all(np.isfinite(res)):
            raise ConvergenceError(f"{what}: the residual became non-finite at iteration {it}")
        if np.all(np.abs(res) <= tol * scale):
            return _Converged(x, it, solve)
        if it == max_iter:
            break
        solve = factorize(J, rank_tol * 1e-3, like=solve)  # one pattern: its ordering reused
        step = solve(-res)
        if np.all(np.abs(step[:nq]) <= 1e3 * eps * (1.0 + np.abs(x[:nq]))):
            x_new = x + step
            res_new, J_new = residual(x_new)
            if excess(res_new, J_new, x_new, math.sqrt(tol)) <= 1.0:
                return _Converged(x_new, it + 1, solve)  # at the floor, or converging slowly at a singular point
            raise _NewtonFailure("stagnation", f"{what}: stagnated at iteration {it}: the Newton step no longer "
                                 f"changes q, residual {np.linalg.norm(res_new, np.inf):.3e} is "
                                 f"{excess(res_new, J_new, x_new, tol):.3g} times the tolerance", x)
        units = solve.column_scale
        size0 = np.linalg.norm(step / units)
        at_floor = excess(res, J, x, tol) <= 1.0
        t_step = 1.0
        for _ in range(1 if at_floor else 40):  # at the rounding floor only a full step is worth a try
            x_try = x + t_step * step
            res_try, J_try = residual(x_try)
            if not np.all(np.isfinite(res_try)):
                t_step *= 0.5
                continue
            # a trial point that meets the stopping test is a solution whatever the monotonicity test says (on
            # an ill-conditioned J its simplified correction is rounding noise: a 20 x 4 truss of beams had
            # |r| = 0.27 tol and was refused, then stalled 90 times above tol)
            if np.all(np.abs(res_try) <= tol * scale) or \
                    np.linalg.norm(solve(-res_try) / units) <= (1 - t_step / 4) * size0:
                break
            t_step *= 0.5
        else:
            if excess(res, J, x, tol) <= 1.0:
                return _Converged(x, it, solve)  # at the rounding floor: no step can lower the residual further
            raise _NewtonFailure("line-search", f"{what}: damping failed at iteration {it}: no step along the "
                                 f"Newton direction reduces the residual {np.linalg.norm(res, np.inf):.3e}, which is "
                                 f"{excess(res, J, x, tol):.3g} times the tolerance (its rounding floor included)", x)
        x, res, J = x_try, res_try, J_try
    raise _NewtonFailure("iterations", f"{what}: no convergence in {max_iter} iterations, residual "
                         f"{np.linalg.norm(res, np.inf):.3e} ({excess(res, J, x, tol):.3g} times the tolerance)", x)


#: Smallest per-equation scale, relative to the largest of its kind (see :func:`equation_scales`).
SCALE_FLOOR = 1e-3


#: Singular directions of the Newton matrix within this factor of the smallest singular value enter the
#: operating point's uncertainty (the four-bar with N loops near its singular configuration has N nearly
#: undetermined directions, one fold per loop; with one of them the bounds missed the error 300-fold).
UNCERTAIN_SPREAD = 1000.0
#: ... at most this many.
UNCERTAIN_DIRECTIONS = 16


def least_determined(J, res: np.ndarray, x: np.ndarray, nq: int) -> np.ndarray | None:
    """The displacements of the first ``nq`` unknowns along J's least determined singular directions that a
    residual of |r| + rounding allows: in the equilibrated J, row j is (‖D_r(|r| + ρ)‖ / σ_j) D_c v_j, with ρ
    the :func:`rounding_floor` of :data:`UNCERTAINTY_ULPS`, for the σ_j within :data:`UNCERTAIN_SPREAD` of
    σ_min (at most :data:`UNCERTAIN_DIRECTIONS`, smallest first).

    A well-conditioned equilibrium gets displacements of the order of eps; near a singular configuration
    they grow as 1/σ_j.  Systems above :data:`~linexport.matrices.DENSE_MAX` rows (an SVD is too costly)
    return None.
    """
    if not use_dense(J.shape[0]) or J.shape[0] == 0:
        return None
    r, c = equilibrate(J)
    Js = r[:, None] * to_dense(J) * c[None, :]
    with one_blas_thread():
        _, sv, Vt = np.linalg.svd(Js)
    width = np.linalg.norm(r * (np.abs(res) + rounding_floor(J, x, UNCERTAINTY_ULPS)))
    if not sv[-1] > 0:
        return None  # exactly singular: the minimum-norm solution is the one meant (Section 5.1)
    near = np.flatnonzero(sv <= UNCERTAIN_SPREAD * sv[-1])[::-1][:UNCERTAIN_DIRECTIONS]
    return (width / sv[near])[:, None] * (c[None, :] * Vt[near])[:, :nq]


def equation_scales(T, q: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-equation scales of the static residuals f − Φ_qᵀλ and Φ: the size of the terms that cancel.

    Force row i: |f_i| + (|Φ_q|ᵀ|λ|)_i; constraint row i: |Φ_i| + (|Φ_q| |q|)_i, the size of its
    linear terms.  Each is in the units of its own equation (a torque beside a force, a squared
    length beside an angle), so tolerances relative to them do not depend on the units of the
    coordinates (a length scale from ‖q‖∞ mixed angles with millimetres).  Rows whose terms vanish
    take the largest scale of their kind, and no row's scale falls below :data:`SCALE_FLOOR` times
    that largest one (such rows hold rounding noise, and weighting them up stalls the line search).
    """
    def filled(v):
        big = float(v.max()) if v.size and v.max() > 0 else 1.0
        return np.maximum(np.where(v > 0, v, big), SCALE_FLOOR * big)

    fscale = filled(np.abs(T.f) + abs(T.phi_q).T @ np.abs(lam))
    cscale = filled(np.abs(T.phi) + abs(T.phi_q) @ np.abs(q)) if T.phi.size else np.zeros(0)
    return fscale, cscale


def _check_settings(tol, max_iter, rank_tol) -> None:
    if not (isinstance(tol, Real) and math.isfinite(tol) and 0 < tol < 1):
        raise OperatingPointError(f"tol: expected a number in (0, 1), received {tol!r}")
    if not (isinstance(rank_tol, Real) and math.isfinite(rank_tol) and 0 < rank_tol < 1):
        raise OperatingPointError(f"rank_tol: expected a number in (0, 1), received {rank_tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, Integral) or max_iter < 1:
        raise OperatingPointError(f"max_iter: expected a positive integer, received {max_iter!r}")


def _check_mechanism(mech) -> None:
    if not isinstance(mech, Mechanism):
        raise OperatingPointError(f"expected a linexport.Mechanism, received {type(mech).__name__}")


def _time(t) -> float:
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise OperatingPointError(f"t: expected a real number, received {t!r}") from None
    if not math.isfinite(t):
        raise OperatingPointError(f"t: expected a finite number, received {t}")
    return t


def _conditioning_notes(F, what: str) -> tuple:
    """A note (and an AccuracyWarning) if the final Newton matrix's factorization ``F`` is ill-conditioned."""
    if not F.ill_conditioned:
        return ()
    return (note("ill-conditioned", f"{what}: the Newton matrix's condition estimate exceeds 1/eps (its LU is "
                 "backward stable, so the residual is met, but q may have fewer correct digits than the residual "
                 "suggests; a finer mesh than double precision supports?)", AccuracyWarning, stacklevel=4),)


def _at_rest(mech, kind, q, u, t, lam, T, iterations, start, tol, max_iter, rank_tol,
             extra: Mapping[str, float] | None = None, correction=None, uncertainty=None,
             notes: tuple = (), rank: int | None = None, seconds: float | None = None) -> OperatingPoint:
    """The OperatingPoint of a static solution, with its residuals (T: the terms at q); ``extra`` options
    (the penalty parameters of a penalty equilibrium) are recorded beside the tolerances; ``rank`` and
    ``seconds`` where the caller knows them (a batch)."""
    zero = _frozen(np.zeros(mech.n))
    residuals = {
        "force": float(np.linalg.norm(T.f - T.phi_q.T @ lam, np.inf)),
        "constraint": float(np.linalg.norm(T.phi, np.inf)) if mech.m else 0.0,
        "velocity": 0.0,
    }
    return OperatingPoint(
        q=_frozen(q), qd=zero, qdd=zero, u=_frozen(u), t=float(t), lam=_frozen(lam), kind=kind, static=True,
        constraint_rank=constraint_rank(T.phi_q, rank_tol) if rank is None else rank, residuals=residuals,
        iterations=iterations, seconds=time.perf_counter() - start if seconds is None else seconds,
        coordinates=mech.coordinates, parameter_values=mech.parameter_values,
        options={"tol": tol, "max_iter": max_iter, "rank_tol": rank_tol, **dict(extra or {})},
        correction=None if correction is None else _frozen(correction),
        uncertainty=None if uncertainty is None else _frozen_rows(uncertainty, len(q)), notes=tuple(notes),
    )


def static_equilibrium(
    mech: Mechanism,
    q_guess: Sequence[float] | Mapping[str, float] | None = None,
    *,
    u=None,
    t: float = 0.0,
    tol: float = 1e-11,
    max_iter: int = 100,
    rank_tol: float = 1e-8,
) -> OperatingPoint:
    r"""Static equilibrium of the constrained mechanism (static form of Eq. 7).

    Parameters
    ----------
    mech : Mechanism
        The mechanism, with its parameter values.
    q_guess : array or mapping, optional
        Initial guess: the model's default, a full vector, or overrides by
        coordinate name.  It need not satisfy the constraints.
    u : array or mapping, optional
        Constant inputs (default zero).
    t : float
        Time at which a time-dependent model is evaluated.
    tol : float
        Convergence when ‖f − Φ_qᵀλ‖∞ ≤ tol·‖f(q_guess)‖∞ and every
        |Φ_i| ≤ tol·‖q_guess‖∞·‖∇Φ_i(q_guess)‖∞ (a distance; zero scales
        replaced by 1), so the test does not depend on the units.
    max_iter : int
        Newton iterations allowed.
    rank_tol : float
        Relative singular-value threshold for the rank of Φ_q and for the
        minimum-norm multipliers.

    Returns
    -------
    OperatingPoint
        With ``kind="constrained"``, the constraint rank, residuals and the
        number of iterations.

    Raises
    ------
    ConvergenceError
        If Newton's method does not converge; the message names the residual.
    """
    start = time.perf_counter()
    _check_mechanism(mech)
    _check_settings(tol, max_iter, rank_tol)
    t = _time(t)
    n, m = mech.n, mech.m
    uu = _inputs(mech, u)
    zero = np.zeros(n)

    small = use_dense(n)  # the matrix layer's policy: dense arrays throughout, no scipy.sparse object

    def terms(q, lam):
        return first_order_terms(mech, q, zero, uu, t, lam, dense=small)

    q0 = mech.guess(q_guess)
    T0 = terms(q0, np.zeros(m))
    if not all(_finite(a) for a in (T0.f, T0.f_q, T0.phi, T0.phi_q)):
        raise ConvergenceError(f"static equilibrium of {mech.name!r}: the model evaluates to non-finite values "
                               "at the initial guess")
    rows = independent_constraints(T0.phi_q, REDUNDANT_TOL)  # redundant constraints left out of Newton's system

    def residual(x):
        q, lam = x[:n], np.zeros(m)
        lam[rows] = x[n:]
        T = terms(q, lam)
        G = T.phi_q[rows] if rows.size < m else T.phi_q
        res = np.concatenate([T.f - G.T @ x[n:], T.phi[rows]])
        J = block([[T.f_q - T.H, -G.T], [G, None]])
        return res, J

    lam0 = min_norm_multipliers(T0.phi_q, T0.f, rank_tol)
    fscale, cscale_all = equation_scales(T0, q0, lam0)
    lam0, cscale = lam0[rows] if rows.size < m else lam0, cscale_all[rows]
    qscale = np.linalg.norm(q0, np.inf) or 1.0
    what = f"static equilibrium of {mech.name!r}"
    try:
        x, iterations, last = _newton(residual, np.concatenate([q0, lam0]), np.concatenate([fscale, cscale]),
                                tol, max_iter, rank_tol, what, n)
    except _NewtonFailure as exc:
        hint = {"line-search": "; the equations may have no solution near the initial guess (try another guess)",
                "stagnation": "; the Newton matrix is singular there (a singular configuration, or coordinates that "
                              "nothing holds, such as a free body's?): try another guess",
                "iterations": ""}[exc.kind]
        raise ConvergenceError(str(exc) + hint) from None
    # one polishing Newton step (kept if it lowers the residual), then the next correction as q's error
    res, J = residual(x)
    F = factorize(J, rank_tol * 1e-3, like=last)
    polished = x + F(-res)
    res_p, J_p = residual(polished)
    if np.all(np.isfinite(res_p)) and np.max(np.abs(res_p) / np.concatenate([fscale, cscale])) <= \
            np.max(np.abs(res) / np.concatenate([fscale, cscale])):
        x, res, J = polished, res_p, J_p
        F = factorize(J, rank_tol * 1e-3, like=F)  # else the one above serves (a factorization is 10 s at n = 60,000)
    q = x[:n]
    T = terms(q, np.zeros(m))
    _check_left_out(T, q, np.setdiff1d(np.arange(m), rows), cscale_all, tol, what)
    lam = min_norm_multipliers(T.phi_q, T.f, rank_tol)
    unbalanced = float(np.linalg.norm(T.f - T.phi_q.T @ lam, np.inf))
    if unbalanced > UNBALANCED_MAX * float(np.max(fscale)):
        raise ConvergenceError(
            f"{what}: Newton converged to q where Φ_q has rank {constraint_rank(T.phi_q, rank_tol)} of {m} and the "
            f"constraint forces cannot carry the load (force residual {unbalanced:.3e} with the multipliers of "
            f"minimum norm; Newton's own grew to {np.max(np.abs(x[n:]), initial=0.0):.3g}): a singular configuration "
            "with no equilibrium, e.g. past the end of a branch (a fold)")
    correction = F(-res)[:n]
    uncertainty = least_determined(J, res, x, n)
    if m:
        _, phi_t, gamma = constraint_rates(mech, q, zero, t)  # at rest Φ̇ = Φ_t, and Φ_q q̈ = γ = −Φ̇_t
        if max(np.linalg.norm(phi_t, np.inf), np.linalg.norm(gamma, np.inf)) > math.sqrt(tol) * qscale:
            raise OperatingPointError(
                f"static equilibrium of {mech.name!r}: the constraints move at t = {t:g} "
                f"(|dPhi/dt| = {np.linalg.norm(phi_t, np.inf):.3e}), so the mechanism cannot be at rest; "
                "linearize about a moving state from lx.operating_point instead")
    return _at_rest(mech, "constrained", q, uu, t, lam, T, iterations, start, tol, max_iter, rank_tol,
                    correction=correction, uncertainty=uncertainty, notes=_conditioning_notes(F, what))


def _check_left_out(T, q: np.ndarray, left_out: np.ndarray, cscale: np.ndarray, tol: float, what: str) -> None:
    """ConvergenceError unless the constraints left out of Newton's system (dependent on the others at the
    guess) hold where the others do: |Φ_i| within tol · scale_i plus its rounding floor.  Dependent
    Jacobian rows do not make consistent equations: Φ = (x² + y² − 1, x² + y² − 4) has one row's
    Jacobian twice and no solution, and was returned with |Φ₂| = 3 as an equilibrium."""
    if not left_out.size:
        return
    floor = rounding_floor(T.phi_q[left_out], q)
    excess = np.abs(T.phi[left_out]) / (tol * cscale[left_out] + floor)
    if np.any(excess > 1.0):
        worst = int(left_out[np.argmax(excess)])
        raise ConvergenceError(
            f"{what}: constraint rows {left_out[excess > 1.0].tolist()} depend on the others at the initial guess "
            f"(their Jacobian rows are combinations of theirs) and were left out of Newton's system, but they do not "
            f"hold where the others do: |Phi[{worst}]| = {abs(T.phi[worst]):.3g}, {float(np.max(excess)):.3g} times "
            "the tolerance. The constraints contradict each other (no configuration satisfies them all), or the guess "
            "is a singular configuration of consistent ones (try another guess)")


def penalty_equilibrium(
    mech: Mechanism,
    op: OperatingPoint,
    *,
    alpha: float | np.ndarray,
    omega: float | np.ndarray,
    tol: float = 1e-11,
    max_iter: int = 50,
    rank_tol: float = 1e-8,
) -> OperatingPoint:
    r"""Static equilibrium of the penalty formulation, Eq. 12 at rest.

    Solves f(q) − Φ_qᵀ Ξ Ω Φ(q) = 0 by Newton from the constrained
    equilibrium ``op``; its Jacobian is −K_p of Eq. 18.  The constraints are
    then violated by O(‖λ‖/(αω²)).

    Parameters
    ----------
    alpha : float or ndarray (m,)
        Penalty factor(s): Ξ = diag(α) (Eq. 11; the paper's Ξ = αI).
    omega : float or ndarray (m,)
        Natural frequency (frequencies) of the constraint stabilisation [rad/s]:
        Ω = diag(ω²).
    tol, max_iter, rank_tol : see :func:`static_equilibrium`; the force residual is
        judged against tol·‖f‖∞ plus its rounding floor (:func:`rounding_floor`),
        which grows with αω².

    If Newton's method from ``op`` fails, the equilibrium is continued from
    stiffer penalties (:data:`CONTINUATION`); a failure names the cause (a
    penalty too soft, or too stiff for double precision).
    """
    start = time.perf_counter()
    _check_mechanism(mech)
    _check_settings(tol, max_iter, rank_tol)
    if not isinstance(op, OperatingPoint):
        raise OperatingPointError(f"expected an OperatingPoint, received {type(op).__name__}")
    op.check(mech)
    n = mech.n
    zero = np.zeros(n)
    try:
        Xi = np.broadcast_to(np.asarray(alpha, dtype=float), (mech.m,))
        Omega = np.broadcast_to(np.asarray(omega, dtype=float), (mech.m,)) ** 2
    except (TypeError, ValueError):
        raise OperatingPointError(f"alpha and omega: expected numbers or {mech.m} values (one per constraint)") \
            from None
    if not (np.all(np.isfinite(Xi)) and np.all(Xi > 0) and np.all(np.isfinite(Omega)) and np.all(Omega > 0)):
        raise OperatingPointError("alpha and omega: expected finite positive values")
    k = Xi * Omega

    what = f"penalty equilibrium of {mech.name!r}"
    fscale, _ = equation_scales(first_order_terms(mech, np.array(op.q), zero, op.u, op.t, op.lam,
                                                  dense=use_dense(n)), np.array(op.q), np.array(op.lam))

    small = use_dense(n)  # the matrix layer's policy: dense arrays throughout

    def solve(kk, q0):
        def residual(q):
            T, lam = penalty_first_order_terms(mech, q, zero, op.u, op.t, kk, dense=small)
            return T.f - T.phi_q.T @ lam, T.f_q - T.H - gram(T.phi_q, kk)

        return _newton(residual, q0, fscale, tol, max_iter, rank_tol, what, n)

    try:
        q, iterations, last = solve(k, np.array(op.q))
    except _NewtonFailure as first:
        # continuation: from a stiffer penalty (closer to the constrained equilibrium) down to the one asked for
        q, iterations, last = np.array(op.q), 0, None
        try:
            for factor in CONTINUATION:
                qq, it, last = solve(k * factor, q)
                q, iterations = qq, iterations + it
        except _NewtonFailure:
            raise ConvergenceError(_penalty_failure(mech, op, k, str(first), fscale)) from None
    T, lam = penalty_first_order_terms(mech, q, zero, op.u, op.t, k, dense=small)
    # the penalty equilibrium must be the constrained one perturbed, not another branch far away
    moved = _relative_displacement(mech, op, q)
    if moved > MAX_DISPLACEMENT:
        raise ConvergenceError(_penalty_failure(
            mech, op, k, f"{what}: the equilibrium found lies {moved:.3g} (relative to the mechanism's size) away from "
            "the constrained one: another branch, not the constrained equilibrium perturbed", fscale))
    J = T.f_q - T.H - gram(T.phi_q, k)
    res = T.f - T.phi_q.T @ lam
    F = factorize(J, rank_tol * 1e-3, like=last)
    return _at_rest(mech, "penalty", q, op.u, op.t, lam, T, iterations, start, tol, max_iter, rank_tol,
                    {"alpha": Xi.tolist(), "omega": np.sqrt(Omega).tolist()}, F(-res),
                    notes=_conditioning_notes(F, what))


#: Largest displacement of a penalty equilibrium from the constrained one, relative to the mechanism's
#: size (:func:`_relative_displacement`); more means the penalty is so soft that it found another branch.
MAX_DISPLACEMENT = 0.1


def _relative_displacement(mech, op, q) -> float:
    """max_j |q_j − q0_j| / (|q0_j| + L), L a length of the mechanism: the largest (|Φ_q| |q0|)_i / ‖∇Φ_i‖₁."""
    T = first_order_terms(mech, np.array(op.q), np.zeros(mech.n), op.u, op.t, op.lam, dense=use_dense(mech.n))
    A = abs(T.phi_q)
    grad = np.asarray(A.sum(axis=1)).ravel()
    lengths = (A @ np.abs(op.q))[grad > 0] / grad[grad > 0]
    L = float(lengths.max()) if lengths.size and lengths.max() > 0 else 1.0
    return float(np.max(np.abs(q - op.q) / (np.abs(op.q) + L)))


#: Penalty continuation: when Newton from the constrained equilibrium fails, solve at αω² times these
#: factors in turn (a stiffer penalty stays nearer the constrained equilibrium).
CONTINUATION = (1e6, 1e4, 1e2, 1.0)


def _penalty_failure(mech, op, k, failure, fscale) -> str:
    """A message naming the real cause of a failed penalty equilibrium: a penalty too soft or too stiff."""
    T = first_order_terms(mech, np.array(op.q), np.zeros(mech.n), op.u, op.t, op.lam)
    physical = float(abs(T.f_q - T.H).max()) or float(fscale.max())
    penalty = float(abs(gram(T.phi_q, k)).max())
    ratio = penalty / physical
    if ratio > 1e10:
        cause = (f"the penalty stiffness (Φ_qᵀ α ω² Φ_q up to {penalty:.2e}) exceeds the mechanism's own "
                 f"(up to {physical:.2e}) by {ratio:.1e}, so double precision cannot resolve the equilibrium: "
                 "lower alpha or omega (alpha has the units of the constraints)")
    else:
        cause = (f"the penalty stiffness (up to {penalty:.2e}) is only {ratio:.2g} times the mechanism's own, "
                 "so the constraints are violated far from the constrained equilibrium and no nearby penalty "
                 "equilibrium was found, also by continuation from stiffer penalties: raise alpha or omega")
    return f"{failure}; {cause}"


def operating_point(
    mech: Mechanism,
    q: Sequence[float],
    qd: Sequence[float] | None = None,
    *,
    u=None,
    t: float = 0.0,
    tol: float = 1e-8,
    rank_tol: float = 1e-8,
) -> OperatingPoint:
    r"""A given (possibly moving) state, completed with q̈ and λ by forward dynamics.

    Solves the augmented system

    .. math::
        \begin{bmatrix}\mathbf M & \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\\
        \boldsymbol\Phi_{\mathbf q} & \mathbf 0\end{bmatrix}
        \begin{bmatrix}\ddot{\mathbf q}\\ \boldsymbol\lambda\end{bmatrix} =
        \begin{bmatrix}\mathbf f\\ \boldsymbol\gamma\end{bmatrix}

    (minimum-norm if singular), so that the general linearization formulas of
    Eqs. 5, 10 and 15 are evaluated at a dynamically consistent point.

    Raises
    ------
    OperatingPointError
        If q or q̇ violate the position or velocity constraints by more than
        ``tol`` (relative to 1 + ‖q‖∞, resp. 1 + ‖q̇‖∞).
    """
    start = time.perf_counter()
    _check_mechanism(mech)
    _check_settings(tol, 1, rank_tol)
    t = _time(t)
    n, m = mech.n, mech.m
    try:
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.zeros(n) if qd is None else np.asarray(qd, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise OperatingPointError(f"q, qd: expected {n} real numbers each") from None
    for arr, what in ((q, "q"), (qd, "qd")):
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise OperatingPointError(f"{what}: expected {n} finite values, received {arr.size}")
    uu = _inputs(mech, u)
    phi, phi_dot, gamma = constraint_rates(mech, q, qd, t)
    if m and np.linalg.norm(phi, np.inf) > tol * (1 + np.linalg.norm(q, np.inf)):
        raise OperatingPointError(
            f"q violates the constraints: ‖Φ‖∞ = {np.linalg.norm(phi, np.inf):.3e}, expected ≤ {tol:g}"
        )
    if m and np.linalg.norm(phi_dot, np.inf) > tol * (1 + np.linalg.norm(qd, np.inf)):
        raise OperatingPointError(
            f"qd violates the velocity constraints: ‖Φ̇‖∞ = {np.linalg.norm(phi_dot, np.inf):.3e}, "
            f"expected ≤ {tol:g}"
        )
    T = first_order_terms(mech, q, qd, uu, t, np.zeros(m))
    Aug = block([[T.M, T.phi_q.T], [T.phi_q, None]])
    sol = solve_or_lstsq(Aug, np.concatenate([T.f, gamma]), rank_tol)
    qdd, lam = sol[:n], sol[n:]
    residuals = {
        "force": float(np.linalg.norm(T.f - T.M @ qdd - T.phi_q.T @ lam, np.inf)),
        "constraint": float(np.linalg.norm(phi, np.inf)) if m else 0.0,
        "velocity": float(np.linalg.norm(phi_dot, np.inf)) if m else 0.0,
    }
    static = not np.any(qd) and np.linalg.norm(qdd, np.inf) <= tol * (1 + np.linalg.norm(T.f, np.inf))
    return OperatingPoint(
        q=_frozen(q), qd=_frozen(qd), qdd=_frozen(np.zeros(n) if static else qdd), u=_frozen(uu), t=float(t),
        lam=_frozen(lam), kind="state", static=bool(static), constraint_rank=constraint_rank(T.phi_q, rank_tol),
        residuals=residuals, iterations=0, seconds=time.perf_counter() - start,
        coordinates=mech.coordinates, parameter_values=mech.parameter_values,
        options={"tol": tol, "rank_tol": rank_tol},
    )


#: Full Newton steps a batched equilibrium takes (:func:`static_equilibria`); a point not converged by then
#: goes the single-point way (:func:`static_equilibrium`, damped).
BATCH_NEWTON_STEPS = 12


def static_equilibria(mechs, guesses=None, *, u=None, t: float = 0.0, tol: float = 1e-11, max_iter: int = 100,
                      rank_tol: float = 1e-8) -> tuple[OperatingPoint, ...]:
    r"""Static equilibria of many points of one mechanism graph at once (a sweep's), by a vectorised Newton.

    Every point's KKT system [f − Φ_qᵀλ; Φ] = 0 is solved together: its terms by one mapped CasADi call per
    :data:`~linexport.terms.BATCH_WIDTH` points, the Newton steps by stacked dense solves, full steps
    (at most :data:`BATCH_NEWTON_STEPS`, and ``max_iter``) from each point's guess, with :func:`static_equilibrium`'s
    stopping test, polishing step, minimum-norm multipliers, force balance check, correction and least
    determined displacements (the Ruiz equilibration and SVD stacked).  A point goes the single-point way
    — damped Newton, its own checks and error messages — where its Newton does not converge in those steps,
    a constraint may be redundant at its guess, its Newton matrix is singular or has a condition number beyond
    1/eps, its constraint rank may fall below m at the solution (a singular configuration, whose minimum-norm
    multipliers need the rank decision; both certified by :func:`~linexport.matrices.sigma_bounds`), or the
    model depends on time; also models beyond :data:`~linexport.matrices.DENSE_MAX`
    coordinates.  The points agree with :func:`static_equilibrium`'s within its tolerance (not bitwise:
    undamped steps from the same guess).

    Parameters
    ----------
    mechs : Mechanism or sequence of Mechanism
        One mechanism, or one per point sharing its graph (``mech.with_parameters(...)``).
    guesses : array (B, n) or sequence, optional
        One guess per point (None entries, or None for all: the model's guess).
    u, t, tol, max_iter, rank_tol
        As for :func:`static_equilibrium` (the same for every point; ``max_iter`` for the single-point way).

    Returns
    -------
    tuple of OperatingPoint
        One per point; a point whose equilibrium fails raises that point's ConvergenceError.
    """
    mechs = list(mechs) if not isinstance(mechs, Mechanism) else None if guesses is None else \
        [mechs] * len(guesses)
    if mechs is None:
        raise OperatingPointError("static_equilibria: pass one guess per point with a single mechanism, or one "
                                  "mechanism per point")
    for mk in mechs:
        _check_mechanism(mk)
        if mk.graph is not mechs[0].graph:
            raise OperatingPointError("static_equilibria: the mechanisms must share one graph (mech.with_parameters)")
    _check_settings(tol, max_iter, rank_tol)
    t = _time(t)
    B = len(mechs)
    guesses = [None] * B if guesses is None else list(guesses)
    if len(guesses) != B:
        raise OperatingPointError(f"static_equilibria: expected {B} guesses, received {len(guesses)}")
    out: list[OperatingPoint | None] = [None] * B
    mech = mechs[0] if B else None
    if B and use_dense(mech.n) and mech.m and not ca.depends_on(mech.graph.phi, mech.graph.t):
        done = _equilibria_batch(mechs, [mk.guess(g) for mk, g in zip(mechs, guesses)], _inputs(mech, u), t, tol,
                                 max_iter, rank_tol)
        for i, op in done.items():
            out[i] = op
    for i, op in enumerate(out):
        if op is None:
            out[i] = static_equilibrium(mechs[i], guesses[i], u=u, t=t, tol=tol, max_iter=max_iter,
                                        rank_tol=rank_tol)
    return tuple(out)


@dataclass(frozen=True)
class EquilibriumStack:
    """The points a vectorised Newton settled (:func:`equilibria_arrays`), as stacks: ``index`` (K,) their
    positions in the batch, ``q`` (K, n), ``lam`` (K, m), ``iterations`` (K,), ``correction`` (K, n), and
    ``uncertainty`` (K, U, n; all-zero rows where a point has fewer directions, or where a direction lies
    in λ alone), the ``force`` and ``constraint``
    residuals (K,), each point's share of the time (``seconds``), and the settings they were solved with."""

    index: np.ndarray
    q: np.ndarray
    lam: np.ndarray
    iterations: np.ndarray
    correction: np.ndarray
    uncertainty: np.ndarray
    force: np.ndarray
    constraint: np.ndarray
    u: np.ndarray
    t: float
    seconds: float
    options: Mapping[str, float]

    def point(self, mech: Mechanism, j: int) -> OperatingPoint:
        """The OperatingPoint of the j-th settled point (``mech``: its mechanism)."""
        n = mech.n
        zero = _frozen(np.zeros(n))
        U = self.uncertainty[j]
        return OperatingPoint(
            q=_frozen(self.q[j]), qd=zero, qdd=zero, u=_frozen(self.u), t=self.t, lam=_frozen(self.lam[j]),
            kind="constrained", static=True, constraint_rank=mech.m,
            residuals={"force": float(self.force[j]), "constraint": float(self.constraint[j]), "velocity": 0.0},
            iterations=int(self.iterations[j]), seconds=self.seconds, coordinates=mech.coordinates,
            parameter_values=mech.parameter_values, options=dict(self.options), correction=_frozen(self.correction[j]),
            uncertainty=_frozen_rows(U[np.any(U != 0, axis=1)], n))


#: Where the equilibrated Newton matrices are this well conditioned (σ_max / σ_min, from the eigenvalues of
#: JᵀJ), their singular triplets come from that symmetric eigenproblem (60 % of an SVD's time; the
#: squared condition number, 1e8, leaves σ_min 8 correct digits), else from the SVD.
GRAM_CONDITION_MAX = 1e4


def _right_singular(Js: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The singular values (descending) and right singular vectors (rows) of each matrix of a stack."""
    lam, V = np.linalg.eigh(Js.transpose(0, 2, 1) @ Js)
    sv, Vt = np.sqrt(np.maximum(lam[:, ::-1], 0.0)), V[:, :, ::-1].transpose(0, 2, 1)
    hard = np.flatnonzero(~(lam[:, 0] > lam[:, -1] / GRAM_CONDITION_MAX ** 2))
    if hard.size:
        _, sv[hard], Vt[hard] = np.linalg.svd(Js[hard])
    return sv, Vt


def _equilibria_batch(mechs, Q0, uu, t, tol, max_iter, rank_tol) -> dict:
    """The points the vectorised Newton settles (by index); the others are left out."""
    P = np.array([mk.parameter_values for mk in mechs]).reshape(len(mechs), -1)
    stack = equilibria_arrays(mechs[0], P, Q0, uu, t, tol, max_iter, rank_tol)
    return {int(i): stack.point(mechs[i], j) for j, i in enumerate(stack.index)}


def equilibria_arrays(mech: Mechanism, P, Q0, uu, t: float, tol: float, max_iter: int,
                      rank_tol: float) -> EquilibriumStack:
    """:func:`static_equilibria`'s vectorised Newton on arrays: the points (parameter values P, B × p, guesses
    Q0, B × n) it settles; the others are left out of the stack (for the single-point way)."""
    start = time.perf_counter()
    n, m = mech.n, mech.m
    Q0 = np.array(Q0, dtype=float).reshape(-1, n)
    B = Q0.shape[0]
    P = np.asarray(P, dtype=float).reshape(B, -1)
    options = {"tol": tol, "max_iter": max_iter, "rank_tol": rank_tol}
    none = EquilibriumStack(np.zeros(0, int), np.zeros((0, n)), np.zeros((0, m)), np.zeros(0, int),
                            np.zeros((0, n)), np.zeros((0, 0, n)), np.zeros(0), np.zeros(0), uu, float(t), 0.0,
                            options)
    Z, U, Tt = np.zeros((B, n)), np.broadcast_to(uu, (B, uu.size)), np.full((B, 1), t)

    def terms(Q, L):
        return first_order_terms_batch(mech, Q, Z, U, P, Tt, L)

    T0 = terms(Q0, np.zeros((B, m)))
    alive = np.all(np.isfinite(T0["f"]), axis=1) & np.all(np.isfinite(T0["Phi"]), axis=1) \
        & np.all(np.isfinite(T0["f_q"]), axis=(1, 2)) & np.all(np.isfinite(T0["Phi_q"]), axis=(1, 2))
    G0 = np.where(alive[:, None, None], T0["Phi_q"], 0.0)
    lo, hi = sigma_bounds(G0)
    alive &= lo > REDUNDANT_TOL * hi  # every constraint certainly independent (no redundant rows)
    if not np.any(alive):
        return none

    def min_norm(G, f):  # λ of Gᵀλ ≈ f by QR (G of full row rank: gelsd's minimum-norm solution)
        Qm, Rm = np.linalg.qr(G.transpose(0, 2, 1))
        return np.linalg.solve(Rm, np.einsum("bnm,bn->bm", Qm, f)[..., None])[..., 0]

    idx = np.flatnonzero(alive)
    L0 = np.zeros((B, m))
    L0[idx] = min_norm(G0[idx], T0["f"][idx])
    fscale = np.abs(T0["f"]) + np.einsum("bmn,bm->bn", np.abs(T0["Phi_q"]), np.abs(L0))
    cscale = np.abs(T0["Phi"]) + np.einsum("bmn,bn->bm", np.abs(T0["Phi_q"]), np.abs(Q0))

    def filled(v):
        top = v.max(axis=1, keepdims=True)
        big = np.where(top > 0, top, 1.0)
        return np.maximum(np.where(v > 0, v, big), SCALE_FLOOR * big)

    scale = np.concatenate([filled(fscale), filled(cscale)], axis=1)
    X = np.concatenate([Q0, L0], axis=1)

    def residual(X):  # and the terms it came from
        T = terms(X[:, :n], X[:, n:])
        G = T["Phi_q"]
        res = np.concatenate([T["f"] - np.einsum("bmn,bm->bn", G, X[:, n:]), T["Phi"]], axis=1)
        J = np.zeros((B, n + m, n + m))
        J[:, :n, :n] = T["f_q"] - T["H"]
        J[:, :n, n:] = -G.transpose(0, 2, 1)
        J[:, n:, :n] = G
        return res, J, T

    res, J, T = residual(X)
    iterations = np.zeros(B, int)
    converged = alive & np.all(np.abs(res) <= tol * scale, axis=1)
    for _ in range(min(BATCH_NEWTON_STEPS, max_iter)):
        active = alive & ~converged
        if not np.any(active):
            break
        a = np.flatnonzero(active)
        try:
            step = np.linalg.solve(J[a], -res[a][..., None])[..., 0]
        except np.linalg.LinAlgError:  # a singular Newton matrix among them: they go the single-point way
            alive[a] = False
            break
        X[a] += step
        iterations[a] += 1
        res, J, T = residual(X)
        ok = np.all(np.isfinite(res), axis=1)
        alive &= ok | ~active
        converged = alive & np.all(np.abs(res) <= tol * scale, axis=1)
    good = np.flatnonzero(converged)
    if not good.size:
        return none
    # one polishing Newton step, kept where it lowers the scaled residual (as the single-point way)
    try:
        polished = X[good] + np.linalg.solve(J[good], -res[good][..., None])[..., 0]
    except np.linalg.LinAlgError:
        return none
    Xp = X.copy()
    Xp[good] = polished
    res_p, J_p, T_p = residual(Xp)
    better = np.all(np.isfinite(res_p), axis=1) & (np.max(np.abs(res_p) / scale, axis=1)
                                                    <= np.max(np.abs(res) / scale, axis=1))
    use = np.zeros(B, bool)
    use[good] = better[good]
    X[use], res[use], J[use] = Xp[use], res_p[use], J_p[use]
    Q = X[:, :n]
    T = {key: np.where(use.reshape(-1, *([1] * (T[key].ndim - 1))), T_p[key], T[key]) for key in ("f", "Phi", "Phi_q")}
    lam = np.zeros((B, m))
    lam[good] = min_norm(T["Phi_q"][good], T["f"][good])
    unbalanced = np.max(np.abs(T["f"] - np.einsum("bmn,bm->bn", T["Phi_q"], lam)), axis=1)
    good = good[unbalanced[good] <= UNBALANCED_MAX * np.max(scale[good, :n], axis=1)]
    # the correction and the least determined displacements, from the equilibrated Newton matrix
    r, c = equilibrate(J[good])  # each matrix's, the stack at once
    Js = r[:, :, None] * J[good] * c[:, None, :]
    sv, Vt = _right_singular(Js)
    regular = (sv[:, -1] > 0) & (sv[:, -1] > np.finfo(float).eps * sv[:, 0])  # cond ≤ 1/eps, as LU is kept
    correction = np.linalg.solve(np.where(regular[:, None, None], J[good], np.eye(n + m)),
                                 -res[good][..., None])[..., 0][:, :n]
    floor = UNCERTAINTY_ULPS * np.finfo(float).eps * np.einsum("bij,bj->bi", np.abs(J[good]), np.abs(X[good]))
    width = np.linalg.norm(r * (np.abs(res[good]) + floor), axis=1)
    lo, hi = sigma_bounds(T["Phi_q"][good])
    full = lo > (1 + 1e-6) * rank_tol * hi  # constraint_rank's decision (σ_min > rank_tol σ_max), certain
    # a singular Newton matrix, or a possibly singular configuration (its multipliers are the minimum-norm
    # ones of gelsd's rank decision): the single-point way's to make
    kept = regular & full
    seconds = (time.perf_counter() - start) / max(int(np.sum(kept)), 1)  # each point's share
    keep = np.flatnonzero(kept)
    idx = good[keep]
    near = sv[keep] <= UNCERTAIN_SPREAD * sv[keep, -1:]  # the least determined directions, smallest first
    count = min(int(np.max(np.sum(near, axis=1), initial=0)), UNCERTAIN_DIRECTIONS)
    uncertainty = np.zeros((keep.size, count, n))
    for j in range(count):  # along the j-th smallest singular value's direction, where within the spread
        col = sv.shape[1] - 1 - j
        vec = (width[keep] / sv[keep, col])[:, None] * c[keep] * Vt[keep, col]
        uncertainty[:, j] = np.where(near[:, col][:, None], vec[:, :n], 0.0)
    return EquilibriumStack(idx, Q[idx], lam[idx], iterations[idx], correction[keep], uncertainty,
                            unbalanced[idx], np.max(np.abs(T["Phi"][idx]), axis=1, initial=0.0), uu, float(t),
                            seconds, options)
