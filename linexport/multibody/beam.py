r"""The planar flexible beam element of the floating frame of reference (FFR), as one element function.

A beam body has a reference frame (R, θ) — origin R at its first node, x-axis along the undeformed
beam, a tangent frame once the first node's elastic coordinates are held at zero — and n Euler–Bernoulli
elements of length l_e, with elastic coordinates per node k: q_f = (u_k, v_k, φ_k), axial and transverse
displacement and rotation in the frame (Shabana, *Dynamics of Multibody Systems*, 2nd ed., ch. 5–6; the
formulation of the paper's flexible pendulum, Gonzalez et al. 2017, Section 4.2).

Element e (number j along the beam) has the coordinates q_e = (R, θ, q_f of its two nodes), 9 in all, and
the material point at ξ ∈ [0, 1] is at

.. math:: \mathbf r(\xi) = \mathbf R + \mathbf A(\theta)\,\bar{\mathbf u}(\xi), \qquad
   \bar{\mathbf u}(\xi) = \begin{bmatrix}(j + \xi)\,l_e\\ 0\end{bmatrix}
   + \tilde{\mathbf S}(\xi)\,\mathbf D\,\mathbf q_{f,e},

with linear axial and cubic Hermite transverse shape functions S̃ (slopes scaled by D = diag(1, 1, l_e,
1, 1, l_e)).  Its velocity is ṙ = L(ξ) q̇_e with L = [I, A Ĩ ū, A S̃ D] (Ĩ the rotation by π/2), so that

* the consistent mass block is M_e = μ l_e ∫₀¹ Lᵀ L dξ: all of Shabana's inertia shape integrals with
  their dependence on q_f, each a constant integral of the shape functions (:func:`element_integrals`,
  exact by 5-point Gauss–Legendre: the integrands are of degree 6 at most) times powers of j, l_e and
  the amplitudes e = D q_f, since ∫ū dξ = ((j + ½) l_e, 0) + ∫S̃ e;
* gravity derives from V_e = −μ l_e ∫ gᵀ r dξ;
* the elastic forces are −K_e (q_f,e + β q̇_f,e), K_e = EA/l_e K_a + EI/l_e³ D K_b D (linear, in the
  frame: no geometric stiffening), β a stiffness-proportional damping;
* the quadratic-velocity forces Q_v = −Ṁ_e q̇_e + ½ ∂(q̇_eᵀ M_e q̇_e)/∂q_e are the element's own (M_e
  depends on q_e only), exact by CasADi AD.

The sum over the elements is the beam body's FFR model term by term, so a beam assembled from this
function reproduces a hand-written FFR body (``models/flexible_pendulum.py``, ``derivatives="graph"``)
to rounding.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["GAUSS_POINTS", "shape", "element_integrals", "stiffness_blocks", "ffr_element", "node_position"]

#: Gauss–Legendre points on [0, 1]: exact for the mass integrand (degree 6) and gravity (degree 3)
GAUSS_POINTS = 5
_XI, _W = np.polynomial.legendre.leggauss(GAUSS_POINTS)
_XI, _W = (_XI + 1) / 2, _W / 2


def shape(xi: float) -> np.ndarray:
    """S̃(ξ), 2×6, for e = [u1, v1, l_e φ1, u2, v2, l_e φ2] (the slopes pre-scaled by l_e)."""
    N1 = 1 - 3 * xi**2 + 2 * xi**3
    N2 = xi - 2 * xi**2 + xi**3
    N3 = 3 * xi**2 - 2 * xi**3
    N4 = -(xi**2) + xi**3
    return np.array([[1 - xi, 0, 0, xi, 0, 0], [0, N1, N2, 0, N3, N4]])


def _rotation(th):
    c, s = ca.cos(th), ca.sin(th)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def stiffness_blocks() -> tuple[np.ndarray, np.ndarray]:
    """The element's dimensionless stiffness blocks (K_a, K_b), 6 × 6 on e = D q_f: K_e = EA/l_e K_a +
    EI/l_e³ D K_b D (linear axial bar, cubic Hermite bending)."""
    ka = np.zeros((6, 6))
    ka[np.ix_([0, 3], [0, 3])] = [[1, -1], [-1, 1]]
    kb = np.zeros((6, 6))
    kb[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = [[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]]
    return ka, kb


def _stiffness(EA, EI, le):
    ka, kb = stiffness_blocks()
    d = ca.vertcat(1, 1, le, 1, 1, le)
    return EA / le * ca.DM(ka) + EI / le**3 * ca.mtimes(ca.mtimes(ca.diag(d), ca.DM(kb)), ca.diag(d))


def ffr_element(p, mu, EA, EI, le, gravity, beta=0.0, name: str = "ffr_beam") -> ca.Function:
    r"""The element function (q, qd, p, c) → (M, f) of one FFR beam element (the module docstring).

    Parameters
    ----------
    p : casadi.SX
        The model's parameter symbols (a column): ``mu``, ``EA``, ``EI``, ``le``, ``gravity`` and ``beta``
        are expressions of them (or numbers).
    mu, EA, EI : SX or float
        Mass per length ρA, axial stiffness EA and bending stiffness EI.
    le : SX or float
        Element length.
    gravity : sequence of 2
        Gravity vector g.
    beta : SX or float
        Stiffness-proportional damping of the elastic coordinates [s].

    The element's data ``c`` is its number j along the beam (0 at the frame's origin); its coordinates
    are (R_x, R_y, θ, u_j, v_j, φ_j, u_{j+1}, v_{j+1}, φ_{j+1}).
    """
    q, qd, c = ca.SX.sym("q", 9), ca.SX.sym("qd", 9), ca.SX.sym("c")
    R, th, qf = q[0:2], q[2], q[3:9]
    A = _rotation(th)
    It = ca.DM([[0, -1], [1, 0]])
    d = ca.vertcat(1, 1, le, 1, 1, le)
    e = d * qf  # the shape functions' amplitudes
    ints = element_integrals()
    m = mu * le
    # ∫ū dξ, ∫ūᵀū dξ and ∫ūᵀĨᵀS̃ dξ with ū = ((c + ξ) l_e, 0) + S̃ e: constant integrals times c, l_e, e
    u_mean = ca.vertcat((c + 0.5) * le, 0) + ca.mtimes(ca.DM(ints["S"]), e)
    uu = le**2 * (c**2 + c + 1.0 / 3) + 2 * le * ca.dot(c * ca.DM(ints["S"][0]) + ca.DM(ints["xS1"]), e) \
        + ca.dot(e, ca.mtimes(ca.DM(ints["SS"]), e))
    u_f = le * (c * ca.DM(ints["S"][1]) + ca.DM(ints["xS2"])) + ca.mtimes(ca.DM(ints["skew"]).T, e)
    M_Rth = m * ca.mtimes(ca.mtimes(A, It), u_mean)
    M_Rf = m * ca.mtimes(ca.mtimes(A, ca.DM(ints["S"])), ca.diag(d))
    M_thf = m * (d * u_f).T
    M_ff = m * ca.mtimes(ca.mtimes(ca.diag(d), ca.DM(ints["SS"])), ca.diag(d))
    M = ca.blockcat([[m * ca.SX.eye(2), M_Rth, M_Rf], [M_Rth.T, m * uu, M_thf], [M_Rf.T, M_thf.T, M_ff]])
    g = ca.vertcat(*gravity)
    V = -m * ca.dot(g, R + ca.mtimes(A, u_mean))
    Mqd = ca.mtimes(M, qd)
    quad = ca.jtimes(Mqd, q, qd) - ca.gradient(0.5 * ca.dot(qd, Mqd), q)  # Ṁq̇ − ∂T/∂q
    K = _stiffness(EA, EI, le)
    elastic = ca.vertcat(ca.SX.zeros(3), -ca.mtimes(K, qf + beta * qd[3:9]))
    f = -ca.gradient(V, q) + elastic - quad
    return ca.Function(name, [q, qd, p, c], [M, f], ["q", "qd", "p", "c"], ["M", "f"])


def element_integrals() -> dict[str, np.ndarray]:
    """The element's dimensionless shape integrals over ξ ∈ [0, 1] (exact: 5-point Gauss–Legendre):
    ``S`` = ∫S̃, ``xS1``, ``xS2`` = ∫ξ S̃₁, ∫ξ S̃₂, ``SS`` = ∫S̃ᵀS̃, ``skew`` = ∫(S̃₁ᵀS̃₂ − S̃₂ᵀS̃₁)
    (S̃₁, S̃₂ the rows of S̃)."""
    S = [shape(x) for x in _XI]
    return {"S": sum(w * Sx for w, Sx in zip(_W, S)),
            "xS1": sum(w * x * Sx[0] for w, x, Sx in zip(_W, _XI, S)),
            "xS2": sum(w * x * Sx[1] for w, x, Sx in zip(_W, _XI, S)),
            "SS": sum(w * Sx.T @ Sx for w, Sx in zip(_W, S)),
            "skew": sum(w * (np.outer(Sx[0], Sx[1]) - np.outer(Sx[1], Sx[0])) for w, Sx in zip(_W, S))}


def node_position(R, th, qf_node, x_node):
    """The deformed position of a node at x_node along the beam: R + A(θ)((x_node, 0) + (u, v))."""
    return R + ca.mtimes(_rotation(th), ca.vertcat(x_node + qf_node[0], qf_node[1]))
