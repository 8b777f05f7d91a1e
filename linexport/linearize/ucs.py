r"""UCS: the penalty formulation (paper Section 3.3).

The multipliers are replaced by λ = Ξ(Φ̈ + ΘΦ̇ + ΩΦ) (Eq. 11), with m×m
diagonal Ξ = αI (the penalty factor α), Θ = 2ξωI and Ω = ω²I (ξ the damping
ratio and ω the natural frequency of the constraint stabilisation, Section 5;
Eq. 11's text says n×n, but they multiply m-vectors), giving n ODEs (Eq. 12)
and their linearization M_p δq̈ + C_p δq̇ + K_p δq = F_p δu (Eq. 14).  At a
static point (Eq. 18):

.. math::
    \mathbf K_p = \mathbf H(\boldsymbol\Xi\boldsymbol\Omega\boldsymbol\Phi)
        + \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\Xi\boldsymbol\Omega\boldsymbol\Phi_{\mathbf q}
        - \mathbf f_{\mathbf q},\quad
    \mathbf C_p = \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\Xi\boldsymbol\Theta\boldsymbol\Phi_{\mathbf q}
        - \mathbf f_{\dot{\mathbf q}},\quad
    \mathbf M_p = \mathbf M + \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\Xi\boldsymbol\Phi_{\mathbf q},

evaluated at the penalty formulation's own equilibrium (Φ ≠ 0 there).  At a
moving point the general Eq. 15 is obtained by differentiating H3 exactly.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..eigen import Classifier
from ..equilibrium import penalty_equilibrium, static_equilibrium
from ..errors import AccuracyWarning, MethodError, note
from ..matrices import factorize, gram, solve, to_csc, to_dense, to_matrix, use_dense
from ..model import Mechanism
from ..terms import (eigen_gradients, first_order_directions, first_order_terms, first_order_terms_derivative,
                     penalty_first_order_terms,
                     penalty_function, penalty_ode_function, phi_q_directions)
from .method import Method, MethodOptions, MethodTerms, StructureChange, TermDerivative, check_number, register_method
from .partition import independent_rows, rank_may_change

__all__ = ["PenaltyMatrices", "UCS", "UCSOptions", "penalty_ode"]

#: Above this ratio of the penalty mass Φ_qᵀΞΦ_q to M, double precision leaves few digits (a note and warning).
PENALTY_MASS_RATIO_MAX = 1e12
#: alpha="auto" makes the penalty mass this many times the mechanism's (measured best, see UCSOptions.resolved).
ALPHA_RATIO = 1e7
#: alpha="auto" makes the penalty stiffness along a constraint normal at least this many times the
#: mechanism's negative stiffness there (an unstable equilibrium; see UCSOptions.resolved).
NEGATIVE_STIFFNESS_RATIO = 1e4
#: Largest penalty factor accepted: beyond it the penalty terms leave double precision's useful range.
ALPHA_MAX = 1e15
#: The penalty error bound is this multiple of |s(α) − s(2α)| (2 in the 1/α regime; measured: the pendulum at
#: alpha = 1e-3 of "auto" needed more than 2).
RICHARDSON_SAFETY = 4.0
#: Largest stabilisation frequency ω accepted [rad/s].
OMEGA_MAX = 1e8


class PenaltyMatrices(NamedTuple):
    """Diagonals of Ξ = αI, Θ = 2ξωI and Ω = ω²I (Eq. 11), each of length m."""

    Xi: np.ndarray
    Theta: np.ndarray
    Omega: np.ndarray


@dataclass(frozen=True)
class UCSOptions(MethodOptions):
    """Options of the UCS (penalty) method.

    Parameters
    ----------
    alpha : float or "auto"
        Penalty factor α, Ξ = αI (in the units of the constraints: mass per
        squared constraint unit).  ``"auto"`` (the default): α = :data:`ALPHA_RATIO`
        · max|M| / max|Φ_q|², from the model at the operating point, which
        balances the penalty's truncation error (falling as 1/α) against rounding
        (growing with α) whatever the units (see :meth:`resolved`).
    xi : float
        Damping ratio ξ of the constraint stabilisation, Θ = 2ξωI.
    omega : float
        Natural frequency ω of the constraint stabilisation [rad/s], Ω = ω²I.
    penalty_equilibrium : bool
        At a static operating point, first move to the penalty formulation's
        own equilibrium (as the paper does).  If false, linearize at the
        constrained equilibrium, where Eq. 12 is not in equilibrium.
    rank_tol : float
        Relative tolerance of the rank of Φ_q (the number of physical
        eigenvalues is 2(n − rank)).
    """

    alpha: float | str = "auto"
    xi: float = 1.0
    omega: float = 10.0
    penalty_equilibrium: bool = True

    def __post_init__(self):
        super().__post_init__()
        # beyond these bounds the penalty terms leave double precision's useful range
        for name, lo, hi, open_lo in (("alpha", 0.0, ALPHA_MAX, True), ("omega", 0.0, OMEGA_MAX, True), ("xi", 0.0, 1e6, False)):
            if name == "alpha" and self.alpha == "auto":
                continue
            object.__setattr__(self, name, check_number("UCS", name, getattr(self, name), lo, hi, open_lo))
        if not isinstance(self.penalty_equilibrium, bool):
            raise MethodError(f"UCS penalty_equilibrium: expected True or False, received {self.penalty_equilibrium!r}")

    def resolved(self, mech: Mechanism, op) -> "UCSOptions":
        """These options with ``alpha="auto"`` replaced by its value for ``mech`` at ``op``.

        α = ALPHA_RATIO · max|M| / max|Φ_q|²: the penalty mass Φ_qᵀΞΦ_q is then ALPHA_RATIO times the
        mechanism's.  Measured (the best decade of a sweep): 1e7 on the four-bar (N = 1, 5) in metres and in
        millimetres and on the flexible pendulum alike.  Where the equilibrium is unstable along a constraint
        normal (κ_i = ∇Φ_i K ∇Φ_iᵀ < 0, K = H − f_q), α is raised until the penalty stiffness there,
        α ω² |∇Φ_i|⁴, is :data:`NEGATIVE_STIFFNESS_RATIO` times −κ_i: softer, the penalty equilibrium leaves
        the constrained one's branch.  Measured: Andrews' squeezer (millimetres) has κ/(α ω² |∇Φ|⁴) = 1/0.87
        at the mass rule's α = 4.7e5 and fails at α = 5.5e7 (ratio 100), converges at 5.5e8 (1000) and
        5.5e9 (10,000: s = ±477.94 against RCS's ±477.91, bound 0.055); every other gallery model has
        its negative ratios above 5e8 or none, so the rule leaves it alone.
        """
        if self.alpha != "auto":
            return self
        recorded = op.options.get("alpha") if op.kind == "penalty" else None
        if recorded and len(set(recorded)) == 1:  # a penalty equilibrium: the alpha it was computed for
            return dataclasses.replace(self, alpha=float(recorded[0]))
        T = first_order_terms(mech, op.q, op.qd, op.u, op.t, op.lam, dense=use_dense(mech.n))
        g = float(abs(T.phi_q).max()) if mech.m else 0.0
        alpha = ALPHA_RATIO * float(abs(T.M).max()) / g**2 if g > 0 else 1.0
        if mech.m:  # the mechanism's stiffness along each constraint normal: negative ones the penalty must beat
            if use_dense(mech.n):  # the matrix layer's policy: a sparse product costs 15-100 µs, a dense one 1-5
                G = to_dense(T.phi_q)
                kappa = np.sum((G @ to_dense(T.H - T.f_q)) * G, axis=1)  # ∇Φ_i K ∇Φ_iᵀ
                normal = np.sum(G * G, axis=1) ** 2  # |∇Φ_i|⁴
            else:
                G = to_csc(T.phi_q)
                kappa = np.asarray((G @ to_csc(T.H - T.f_q)).multiply(G).sum(axis=1)).ravel()
                normal = np.asarray(G.multiply(G).sum(axis=1)).ravel() ** 2
            soft = (kappa < 0) & (normal > 0)
            if np.any(soft):
                need = NEGATIVE_STIFFNESS_RATIO * float(np.max(-kappa[soft] / normal[soft])) / self.omega ** 2
                alpha = max(alpha, need)
        return dataclasses.replace(self, alpha=float(min(max(alpha, 1e-300), ALPHA_MAX)))

    def matrices(self, m: int) -> PenaltyMatrices:
        """The diagonals of Ξ, Θ and Ω for m constraints."""
        if self.alpha == "auto":
            raise MethodError("UCS alpha='auto' must be resolved for a mechanism first (UCSOptions.resolved)")
        one = np.ones(m)
        return PenaltyMatrices(self.alpha * one, 2 * self.xi * self.omega * one, self.omega**2 * one)


class UCS(Method):
    """The penalty formulation: n ODEs M_p δq̈ + C_p δq̇ + K_p δq = F_p δu (Eq. 14), 2m spurious eigenvalues."""

    name = "ucs"
    title = "unconstrained coordinates, penalty (Section 3.3)"
    Options = UCSOptions

    def terms(self, mech, op, opts, general):
        opts = opts.resolved(mech, op)
        pm = opts.matrices(mech.m)
        times = {}
        if op.kind == "penalty" and (op.options.get("alpha") != list(pm.Xi)
                                     or op.options.get("omega") != list(np.sqrt(pm.Omega))):
            raise MethodError("this operating point is the penalty equilibrium of other penalty parameters "
                              f"(alpha={op.options.get('alpha')}, omega={op.options.get('omega')}); pass the "
                              "constrained equilibrium, or the same alpha and omega")
        # the rank (the degrees of freedom) is decided where MCS and RCS decide it: at the constrained point,
        # not at the penalty equilibrium 1/alpha away, where a nearly singular Phi_q may have crossed rank_tol
        rank_point = op
        if op.static and opts.penalty_equilibrium and op.kind != "penalty":
            op = penalty_equilibrium(mech, op, alpha=opts.alpha, omega=opts.omega, rank_tol=opts.rank_tol)
            times["penalty_equilibrium"] = op.seconds
        notes = []
        if not op.static:
            # the penalty ODE's own acceleration at this state: H3 = M_p q'' + H3(q'' = 0) = 0.  With the
            # constrained q'' (Φ'' = 0) the penalty forces would vanish at Φ = 0 and with them the geometric
            # stiffness λ ∇²Φ that the real constraint forces carry
            fun = penalty_function(mech)
            H3_0, _, _, M_p, _, _ = fun(op.q, op.qd, np.zeros(mech.n), op.u, mech.parameter_values, op.t, *pm)
            op = dataclasses.replace(op, qdd=_frozen(solve(M_p, -H3_0)))
        small = use_dense(mech.n)  # the matrix layer's policy: dense arrays throughout, no scipy.sparse object
        if not general and op.static:
            T, lam = penalty_first_order_terms(mech, op.q, op.qd, op.u, op.t, pm.Xi * pm.Omega, dense=small)
            G = T.phi_q
            penalty_mass = gram(G, pm.Xi)
            K = T.H + gram(G, pm.Xi * pm.Omega) - T.f_q
            C = gram(G, pm.Xi * pm.Theta) - T.f_qd
            M = T.M + penalty_mass
            F = T.f_u
            def magnitudes(T=T, G=G, pm=pm):
                absG = abs(G)
                return (abs(T.M) + gram(absG, pm.Xi), gram(absG, pm.Xi * pm.Theta) + abs(T.f_qd),
                        abs(T.H) + gram(absG, pm.Xi * pm.Omega) + abs(T.f_q))
            ratio = float(abs(penalty_mass).max() / max(abs(T.M).max(), 1e-300)) if mech.m else 0.0
            residuals = {"penalty_force": float(np.linalg.norm(T.f - G.T @ lam, np.inf)),
                         "penalty_mass_ratio": ratio}
            if ratio > PENALTY_MASS_RATIO_MAX:
                notes.append(note("penalty-mass", f"the penalty mass Φ_qᵀΞΦ_q exceeds M by {ratio:.1e}: double "
                                  "precision leaves few correct digits in the UCS eigenvalues; lower alpha (it has "
                                  "the units of the constraints)", AccuracyWarning, stacklevel=4))
        else:  # Eq. 15 at the penalty formulation's own state (q'' = 0 at its equilibrium)
            H3, K, C, M, F, _ = penalty_function(mech)(op.q, op.qd, op.qdd, op.u, mech.parameter_values, op.t, *pm)
            G = first_order_terms(mech, op.q, op.qd, op.u, op.t, np.zeros(mech.m), dense=small).phi_q
            residuals = {"H3": float(np.linalg.norm(H3, np.inf))}
            magnitudes = None
        G_rank = G if rank_point is op else first_order_terms(mech, rank_point.q, rank_point.qd, rank_point.u,
                                                                rank_point.t, rank_point.lam, dense=small).phi_q
        rank = len(independent_rows(G_rank, opts.rank_tol))
        if rank < mech.m:
            notes.append(note("singular-configuration", f"singular configuration: Φ_q has rank {rank} < m = "
                              f"{mech.m}; degrees of freedom {mech.n - rank} instead of {mech.n - mech.m}"))
        M, C, K, F, G = (to_matrix(x, small) for x in (M, C, K, F, G))
        return MethodTerms(M=M, C=C, K=K, F=F, R=np.eye(mech.n) if small else sp.identity(mech.n, format="csc"),
                           Phi_q=G,
                           constraint_rows=tuple(range(mech.m)), constraint_rank=rank,
                           states=mech.coordinates, operating_point=op, residuals=MappingProxyType(residuals),
                           notes=tuple(notes), times=MappingProxyType(times), options=opts, magnitudes=magnitudes,
                           first_order=T if not general and op.static else None)

    def term_derivatives(self, mech, terms, opts, directions):
        r"""Exact derivatives of the static penalty terms (Eq. 18) along each displacement dq, the penalty
        multipliers λ = ΞΩΦ(q) following q: with G = Φ_q,
        δK = δH + δGᵀΞΩG + GᵀΞΩδG − δf_q, δC = δGᵀΞΘG + GᵀΞΘδG − δf_q̇, δM = δM + δGᵀΞG + GᵀΞδG.
        No difference quotient: the correction of a penalty equilibrium, below an ulp of q, is differentiated
        along, not added to q.  :class:`StructureChange` where the rank decision may change."""
        from .bounds import PROPAGATION_SAFETY

        op = terms.operating_point
        pm = opts.matrices(mech.m)
        k = pm.Xi * pm.Omega
        T = terms.first_order or penalty_first_order_terms(mech, op.q, op.qd, op.u, op.t, k, dense=True)[0]
        dT = first_order_directions(mech, op.q, op.qd, op.u, op.t, k, directions, penalty=True)
        if rank_may_change(T.phi_q, dT["Phi_q"], opts.rank_tol, PROPAGATION_SAFETY):
            raise StructureChange
        G, dG = to_dense(T.phi_q), dT["Phi_q"]
        dGt = dG.transpose(0, 2, 1)

        def gram_change(w):
            return dGt @ (w[:, None] * G) + (G.T * w[None, :]) @ dG

        return TermDerivative(M=dT["M"] + gram_change(pm.Xi), C=gram_change(pm.Xi * pm.Theta) - dT["f_qd"],
                              K=dT["H"] + gram_change(k) - dT["f_q"])

    def eigenvalue_gradient(self, mech, terms, opts, directions, V, Wc, s):
        """Reverse-mode gradients of each numerator −w̄₂ᵀ(δK_p v₁ + δC_p v₂ + s δM_p v₂) of the static penalty
        terms (Eq. 18), the multipliers λ = ΞΩΦ(q) following q (:func:`~linexport.terms.eigen_gradients`
        with ``penalty``); the rank test on δΦ_q."""
        from .bounds import PROPAGATION_SAFETY

        op = terms.operating_point
        pm = opts.matrices(mech.m)
        k = pm.Xi * pm.Omega
        T = terms.first_order or penalty_first_order_terms(mech, op.q, op.qd, op.u, op.t, k, dense=True)[0]
        if rank_may_change(T.phi_q, phi_q_directions(mech, op.q, op.t, directions), opts.rank_tol,
                           PROPAGATION_SAFETY):
            raise StructureChange
        n = mech.n
        v1, v2, w2 = V[:n], V[n:2 * n], Wc[n:2 * n]
        pairs = {"K": [(-w2, v1)], "C": [(-w2, v2)], "M": [(-w2, v2 * s[None, :])]}
        return eigen_gradients(mech, op.q, op.qd, op.u, op.t, k, pairs, (k, pm.Xi * pm.Theta, pm.Xi), penalty=True)

    def classifier(self, terms, dof):
        return Classifier.velocity_constraint(2 * dof, terms.Phi_q, terms.M.shape[0])

    def truncation_error(self, mech, terms, opts, spectrum):
        """The penalty error, O(1/α) (Section 5.1), and away from the penalty formulation's equilibrium the
        stabilisation's error, each estimated by Richardson from a second linearization.

        With s(α) = s∞ + c/α + …, s(α) − s(2α) = c/(2α), so the error of s(α) is 2 |s(α) − s(2α)|, taken
        :data:`RICHARDSON_SAFETY` times, as a soft penalty is not yet in the 1/α regime.  At a point that
        is not an equilibrium of Eq. 12 (a moving state, or the constrained point itself) the penalty forces
        do not vanish, and the frozen spectrum also depends on the stabilisation: it tends to the
        constrained one as ω grows (measured on the four-bar turned 0.2 rad from equilibrium: as 1/ω² at
        rest, as 1/ω at φ̇ = 0.5 rad/s; 0.021 and 0.15 off at ω = 10), so |s(ω) − s(2ω)| is added likewise.
        """
        op = terms.operating_point
        # the derivative at a regular configuration; at a singular one whether the rank is settled is decided
        # at the constrained equilibrium, by the comparison below
        if op.kind == "penalty" and op.static and spectrum.right is not None and terms.constraint_rank == mech.m:
            derivative = None
            try:
                if use_dense(mech.n):
                    derivative = self._alpha_derivative(mech, terms, opts, spectrum)
                elif spectrum.left is not None:  # forward mode along one direction: any graph serves
                    derivative = self._alpha_derivative_sparse(mech, terms, opts, spectrum)
            except StructureChange:  # near a singular configuration: the comparison below decides
                pass
            if derivative is not None:
                return RICHARDSON_SAFETY / 2 * opts.alpha * np.abs(derivative)
        # the comparison penalty: 2α, or α/2 at the top of alpha's range (s(α/2) − s(α) = c/α: twice the gap)
        factor = 2.0 if 2 * opts.alpha <= ALPHA_MAX else 0.5
        twice = dataclasses.replace(opts, alpha=factor * opts.alpha)
        weight = RICHARDSON_SAFETY if factor == 2.0 else RICHARDSON_SAFETY / 2
        if op.kind == "penalty":  # from the constrained equilibrium next to it, as the first one was
            constrained = static_equilibrium(mech, op.q, u=op.u, t=op.t, rank_tol=opts.rank_tol)
            if not _rank_settled(mech, constrained, terms.constraint_rank, opts.rank_tol):
                return np.full(spectrum.physical.size, np.inf)  # as MCS's and RCS's bounds say there
            error = self._gap(mech, penalty_equilibrium(mech, constrained, alpha=twice.alpha, omega=twice.omega,
                                                        rank_tol=opts.rank_tol), twice, spectrum, weight)
            return error
        error = self._gap(mech, op, twice, spectrum, weight)
        factor = 2.0 if 2 * opts.omega <= OMEGA_MAX else 0.5
        stiffer = dataclasses.replace(opts, omega=factor * opts.omega)
        return error + self._gap(mech, op, stiffer, spectrum, RICHARDSON_SAFETY if factor == 2.0 else RICHARDSON_SAFETY / 2)

    def _alpha_derivative(self, mech, terms, opts, spectrum) -> np.ndarray:
        r"""ds/dα of the physical eigenvalues at a static penalty equilibrium, exactly to first order.

        s(α) = s∞ + c/α + … makes the penalty error c/α = α |ds/dα|, what Richardson's comparison with a
        linearization at 2α estimates as 2 |s(α) − s(2α)|, here without it.  The pencil moves with α
        directly — Ξ = α I in M_p = M + GᵀΞG, C_p and K_p, and the multipliers λ = ΞΩΦ in H, so
        δK = GᵀΩG + H(ΩΦ) per unit α — and through the penalty equilibrium, which the residual
        f − Gᵀ ΞΩΦ = 0 moves by dq/dα = −K_p⁻¹ GᵀΩΦ (K_p the static stiffness there; where it is
        singular, :class:`StructureChange`, and the linearization at 2α decides); the second part is
        :meth:`term_derivatives` along dq/dα.
        """
        op = terms.operating_point
        pm = opts.matrices(mech.m)
        T = terms.first_order or penalty_first_order_terms(mech, op.q, op.qd, op.u, op.t, pm.Xi * pm.Omega,
                                                           dense=True)[0]
        G, H, K = to_dense(T.phi_q), to_dense(T.H), to_dense(terms.K)
        unit = pm.Xi / opts.alpha  # dΞ/dα
        rhs = -G.T @ (unit * pm.Omega * T.phi)
        dq, _, rank, _ = np.linalg.lstsq(K, rhs, rcond=None)
        if rank < K.shape[0]:  # the equilibrium does not move uniquely with alpha: the comparison decides
            raise StructureChange
        moved = self.term_derivatives(mech, terms, opts, dq[None, :])

        def gram_of(w):
            return G.T @ (w[:, None] * G)

        direct = TermDerivative(M=gram_of(unit)[None], C=gram_of(unit * pm.Theta)[None],
                                K=(gram_of(unit * pm.Omega) + H / opts.alpha)[None])
        total = TermDerivative(M=moved.M + direct.M, C=moved.C + direct.C, K=moved.K + direct.K)
        V, W, s = spectrum.right, spectrum.left, spectrum.physical
        Wc = np.conj(W)
        E = self.pencil(terms)[0]
        denom = np.sum(Wc * (E @ V), axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.pencil_change(terms, total, V, Wc, s)[0] / denom

    def _alpha_derivative_sparse(self, mech, terms, opts, spectrum) -> np.ndarray:
        """:meth:`_alpha_derivative` for sparse models: dq/dα by one sparse LU of K_p, the terms' change along
        it by one sparse forward-mode derivative of the first-order terms
        (:func:`~linexport.terms.first_order_terms_derivative`, the multipliers following q as in
        :meth:`term_derivatives`), the direct change from the Gram terms in sparse products.  For a
        model above :data:`~linexport.matrices.DENSE_MAX` rows the Richardson comparison it replaces costs a
        second linearization with two further equilibria (4.7 of the pendulum's 6.2 s at n_p = 5000)."""
        from .bounds import PROPAGATION_SAFETY

        op = terms.operating_point
        pm = opts.matrices(mech.m)
        k = pm.Xi * pm.Omega
        T = terms.first_order or penalty_first_order_terms(mech, op.q, op.qd, op.u, op.t, k)[0]
        G = sp.csc_array(T.phi_q)
        unit = pm.Xi / opts.alpha  # dΞ/dα
        F = factorize(terms.K)
        if F.singular:  # the equilibrium does not move uniquely with alpha: the comparison decides
            raise StructureChange
        dq = F(-(G.T @ (unit * pm.Omega * T.phi)))
        V, W, s = spectrum.right, spectrum.left, spectrum.physical
        Wc = np.conj(W)
        n = mech.n
        v1, v2, w2 = V[:n], V[n:2 * n], Wc[n:2 * n]
        # the terms' change along dq, λ = ΞΩΦ(q) following q (term_derivatives' formulas, sparse)
        d = first_order_terms_derivative(mech, op.q, op.qd, op.u, op.t, k * T.phi, dq,
                                         np.zeros(mech.parameter_values.size), k * (G @ dq))
        dG = sp.csc_array(d.phi_q)
        # the rank where the constrained limit lies (α dq/dα away, PROPAGATION_SAFETY times), as _rank_settled
        # checks it for the comparison: a singular configuration within reach leaves the decision to that
        limit = op.q + PROPAGATION_SAFETY * opts.alpha * dq
        if len(independent_rows(first_order_terms(mech, limit, op.qd, op.u, op.t, k * T.phi).phi_q,
                                opts.rank_tol)) != terms.constraint_rank:
            raise StructureChange
        Gv1, Gv2, Gw2, dGv1, dGv2, dGw2 = G @ v1, G @ v2, G @ w2, dG @ v1, dG @ v2, dG @ w2

        def gram(w, a, b, da, db):  # bᵀ δ(GᵀwG) a = (δG b)ᵀ w (G a) + (G b)ᵀ w (δG a), per column
            return np.sum(db * (w[:, None] * a) + b * (w[:, None] * da), axis=0)

        moved = -(np.sum(w2 * (d.H @ v1 - d.f_q @ v1 - d.f_qd @ v2 + (d.M @ v2) * s[None, :]), axis=0)
                  + gram(k, Gv1, Gw2, dGv1, dGw2) + gram(pm.Xi * pm.Theta, Gv2, Gw2, dGv2, dGw2)
                  + s * gram(pm.Xi, Gv2, Gw2, dGv2, dGw2))
        H = sp.csc_array(T.H) / opts.alpha
        direct = -(np.sum(Gw2 * ((unit * pm.Omega)[:, None] * Gv1 + (unit * pm.Theta)[:, None] * Gv2
                                 + unit[:, None] * Gv2 * s[None, :]), axis=0) + np.sum(w2 * (H @ v1), axis=0))
        E = self.pencil(terms)[0]
        denom = np.sum(Wc * (E @ V), axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (moved + direct) / denom

    def _gap(self, mech, op, opts, spectrum, weight) -> np.ndarray:
        """``weight`` · the distance of each physical eigenvalue to the nearest of a linearization with ``opts``."""
        from . import linearize

        other = linearize(mech, op, self, eigs="all" if spectrum.k is None else spectrum.k,
                          sigma=spectrum.sigma or 0.0, bounds=False, **opts.as_dict())
        s2 = other.eigenvalues()
        return np.array([weight * np.min(np.abs(s2 - s)) for s in spectrum.physical])


def _rank_settled(mech, op, rank: int, rank_tol: float) -> bool:
    """Whether Φ_q keeps ``rank`` wherever the constrained equilibrium's own error may put q (its least
    determined displacements, both ways): near a singular configuration the degrees of freedom are not
    decided by the data."""
    for d in () if op.uncertainty is None else op.uncertainty:
        for q in (op.q + d, op.q - d):
            G = first_order_terms(mech, q, op.qd, op.u, op.t, op.lam).phi_q
            if len(independent_rows(G, rank_tol)) != rank:
                return False
    return True


def _frozen(x) -> np.ndarray:
    a = np.array(x, dtype=float)
    a.flags.writeable = False
    return a


def penalty_ode(mech: Mechanism, options: UCSOptions | None = None) -> ca.Function:
    r"""The penalty ODE of Eq. 12 solved for q̈, as a CasADi Function ``qdd(q, qd, u, p, t)``.

    H3 is linear in q̈: H3 = M_p q̈ + H3(q̈ = 0), so q̈ = −M_p⁻¹ H3(q, q̇, 0, u, t)
    with M_p = M + Φ_qᵀΞΦ_q.  Built from the same exact expressions as the UCS
    linearizer, so that its Jacobians are exactly UCS's matrices.  Used by the
    nonlinear FMU exporter.  The solve is a CasADi linear-solver node
    (Householder QR, backward stable: q̈'s relative rounding error is of order
    eps·cond(M_p)), for SX graphs too; code generation supports it.  The
    Function is an MX Function (call it with numbers or MX).
    """
    if not isinstance(mech, Mechanism):
        raise MethodError(f"penalty_ode: expected a linexport.Mechanism, received {type(mech).__name__}")
    opts = options if options is not None else UCSOptions(alpha=1e6)
    if not isinstance(opts, UCSOptions):
        raise MethodError(f"penalty_ode: expected UCSOptions, received {type(opts).__name__}")
    if opts.alpha == "auto":
        raise MethodError("penalty_ode: resolve alpha='auto' first (UCSOptions.resolved(mech, op))")
    g = mech.graph
    pm = opts.matrices(mech.m)
    names = ("q", "qd", "u", "p", "t")
    args = [ca.MX.sym(name, x.sparsity()) for name, x in zip(names, (g.q, g.qd, g.u, g.p, g.t))]
    q, qd, u, p, t = args
    H3_0, M_p = penalty_ode_function(mech)(q, qd, u, p, t, *pm)
    # SX's own solve is a symbolic QR without pivoting: on the four-bar's M_p (condition 3e7) its q'' was
    # 1.7e-6 off where a backward-stable solve is 1e-11 off, and CVode could not pass its error test at 1e-12
    return ca.Function("qdd", args, [-ca.solve(M_p, H3_0, "qr")], list(names), ["qdd"])


register_method(UCS())
