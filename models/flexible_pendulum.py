r"""The flexible double pendulum of Gonzalez et al. (2017), Sections 4.2 and 5.2.

Two equal flexible links (length ``L``, density ``rho``, Young's modulus
``E``, circular section of radius ``r``) hang from the ground point O and are
joined by a revolute joint at P1.  Each link is modelled with the floating
frame of reference (FFR) formulation of Shabana (*Dynamics of Multibody
Systems*, 2nd ed., ch. 5–6): a body frame (x, y, θ) attached at the link's
first articulation, and ``n_p`` planar beam elements with nodal elastic
coordinates (q_fx, q_fy, q_fθ) per node — linear axial and cubic Hermite
(Euler–Bernoulli) bending shape functions.

Coordinates (n = 6 n_p + 12), per link i = 1, 2: ``x{i}, y{i}, th{i}`` and
``qfx{i}_{k}, qfy{i}_{k}, qfth{i}_{k}`` for the nodes k = 0..n_p.

Input ``tau``: a torque at O on link 1.  Optional dissipation (both 0 by
default, as in the paper): ``beta``, stiffness-proportional damping β K q̇_f of
the elastic coordinates, and ``c_joint``, viscous damping of both joints.  Outputs: ``th1`` (the joint angle at
O), ``x_tip``, ``y_tip`` (position of link 2's tip) and ``tip_deflection``
(its transverse elastic deflection in link 2's frame).

Constraints (m = 10): link 1's frame origin at O (2), link 2's frame origin
at the deformed tip of link 1 (2), and q_f = 0 at the first node of each
link (3 + 3), which makes the frames tangent frames.

Modelling choices (they reproduce Table 3 to every printed digit, see
``tests/test_flexible_pendulum.py``):

* **Consistent mass** from the same shape functions, with all the inertia
  shape integrals of the FFR mass matrix and their dependence on the elastic
  coordinates (Shabana's S̄, S̃, m_θθ(q_f), m_θf(q_f), m_Rθ(q_f)), exactly
  integrated (Gauss–Legendre, 5 points per element); no rotary inertia of the
  section.
* **Linear elastic stiffness** in the body frame (EA axial, EI bending), no
  geometric stiffening.
* **Quadratic-velocity forces** Q_v = −Ṁq̇ + ½ ∂(q̇ᵀMq̇)/∂q, by CasADi AD of
  the kinetic energy's mass matrix; they vanish at rest but not at a moving
  operating point.
* Link mass ρπr²L (the paper does not give it): 424.1 kg for the defaults.

The integrals scale with the parameters as μ l_e^k D (…) D, μ = ρπr², l_e =
L/n_p, D = diag(1, 1, l_e) per node, so every parameter stays a CasADi
symbol while the (sparse, numeric) integrals are assembled once per n_p: the
graph has a fixed number of matrix operations whatever n_p, and its build
time grows linearly with n_p (the assembly of the numeric integrals).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .. import Parameter, mechanism
from ..assembly import Assembly
from ..errors import ParameterError
from ..multibody.beam import element_integrals, ffr_element, node_position, stiffness_blocks

NAME = "flexible_pendulum"
DESCRIPTION = "flexible double pendulum, floating frame of reference beam elements (paper Section 4.2)"
STRUCTURE = {"n_p": (int, 50, "beam elements per link, 1..100000 (n = 6 n_p + 12, m = 10)")}
PARAMETERS = (
    Parameter("L", 4.0, "link length [m]", lower=0.0, positive=True),
    Parameter("rho", 1500.0, "density [kg/m^3]", lower=0.0, positive=True),
    Parameter("E", 1e8, "Young's modulus [N/m^2]", lower=0.0, positive=True),
    Parameter("r", 0.15, "radius of the circular section [m]", lower=0.0, positive=True),
    Parameter("gx", 0.0, "gravity, x component [m/s^2]"),
    Parameter("gy", -9.81, "gravity, y component [m/s^2]"),
    Parameter("beta", 0.0, "stiffness-proportional (Rayleigh) damping of the elastic coordinates [s]", lower=0.0),
    Parameter("c_joint", 0.0, "viscous damping of the joints at O and P1 [N m s/rad]", lower=0.0),
)

def link_integrals(n_p: int) -> dict[str, sp.csc_array | np.ndarray]:
    """Dimensionless inertia shape integrals and stiffness of one link, assembled over n_p elements.

    With μ = ρA, l_e = L/n_p and D = diag(1, 1, l_e, …) over the nodes, the
    link's integrals are (P_e the element's Boolean map, ξ ∈ [0, 1]):

    * ``Sbar``:  ∫ρ S dV = μ l_e · Sbar · D, with Sbar = Σ_e ∫ S̃ dξ P_eᵀ  (2 × nf)
    * ``Mff``:   ∫ρ SᵀS dV = μ l_e · D Mff D
    * ``Skew``:  ∫ρ (S₁ᵀS₂ − S₂ᵀS₁) dV = μ l_e · D Skew D
    * ``X``, ``Y``: ∫ρ ū₀ₓ S₁ dV and ∫ρ ū₀ₓ S₂ dV = μ l_e² · X D, μ l_e² · Y D
      (ū₀ₓ = (j + ξ) l_e on element j)
    * ``Ka``, ``Kb``: stiffness, K = EA/l_e · Ka + EI/l_e³ · D Kb D.
    """
    nf = 3 * (n_p + 1)
    ints = element_integrals()  # one element's shape integrals (the quadrature the beam element uses)
    S_int, SS, skew = ints["S"], ints["SS"], ints["skew"]
    xS1 = [ints["xS1"], S_int[0]]  # ∫ξ S̃₁, ∫S̃₁
    xS2 = [ints["xS2"], S_int[1]]
    ka, kb = stiffness_blocks()

    trip = {k: ([], [], []) for k in ("Mff", "Skew", "Ka", "Kb")}
    Sbar = np.zeros((2, nf))
    X = np.zeros(nf)
    Y = np.zeros(nf)
    for j in range(n_p):
        idx = np.arange(3 * j, 3 * j + 6)
        Sbar[:, idx] += S_int
        X[idx] += j * xS1[1] + xS1[0]
        Y[idx] += j * xS2[1] + xS2[0]
        I, J = np.meshgrid(idx, idx, indexing="ij")
        for key, block in (("Mff", SS), ("Skew", skew), ("Ka", ka), ("Kb", kb)):
            trip[key][0].append(I.ravel())
            trip[key][1].append(J.ravel())
            trip[key][2].append(block.ravel())
    out = {key: sp.csc_array((np.concatenate(v), (np.concatenate(r), np.concatenate(c))), shape=(nf, nf))
           for key, (r, c, v) in trip.items()}
    out.update(Sbar=Sbar, X=X, Y=Y)
    return out


def _dm(A) -> ca.DM:
    A = sp.csc_array(A)
    A.eliminate_zeros()
    return ca.DM(ca.Sparsity(A.shape[0], A.shape[1], A.indptr.tolist(), A.indices.tolist()), A.data.tolist())


def _scaled(A, n_p: int, side: str) -> tuple[ca.DM, ...]:
    """Constant parts of D A D ("both") or A D ("right") as powers of l_e: (C0, C1[, C2])."""
    rot = np.zeros(3 * (n_p + 1), dtype=bool)
    rot[2::3] = True
    A = sp.csc_array(A) if sp.issparse(A) else sp.csc_array(np.atleast_2d(A))
    Pr = sp.diags_array(rot.astype(float))
    Pt = sp.diags_array((~rot).astype(float))
    if side == "right":
        return _dm(A @ Pt), _dm(A @ Pr)
    return _dm(Pt @ A @ Pt), _dm(Pt @ A @ Pr + Pr @ A @ Pt), _dm(Pr @ A @ Pr)


def _link(q, qd, p_vals, n_p, ints):
    """Mass matrix, M q̇, gravity potential, elastic forces and tip position of one FFR link, q = [R; θ; q_f].

    Every parameter-dependent matrix is a sum of constant sparse matrices
    times scalar powers of l_e, so that evaluation and AD cost O(n_p).  M q̇
    is also formed block by block (no block matrix), because reverse-mode AD
    through a large assembled block matrix costs far more than through its
    blocks.
    """
    L, rho, E, r, gx, gy, beta = p_vals[:7]
    nf = 3 * (n_p + 1)
    mu = rho * ca.pi * r**2
    le = L / n_p
    EA = E * ca.pi * r**2
    EI = E * ca.pi * r**4 / 4
    R, th, qf = q[0:2], q[2], q[3:]
    c, s = ca.cos(th), ca.sin(th)
    A = ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))
    It = ca.DM([[0, -1], [1, 0]])
    d = ca.repmat(ca.vertcat(1, 1, le), n_p + 1, 1)  # D = diag(d)
    Dqf = d * qf
    Sb0, Sb1 = _scaled(ints["Sbar"], n_p, "right")
    Y0, Y1 = _scaled(ints["Y"], n_p, "right")
    K0, K1, K2 = _scaled(ints["Skew"], n_p, "both")
    F0, F1, F2 = _scaled(ints["Mff"], n_p, "both")
    B0, B1, B2 = _scaled(ints["Kb"], n_p, "both")
    m = mu * L
    S0 = ca.vertcat(mu * L**2 / 2, 0)  # ∫ρ ū₀ dV
    S_bar = mu * le * (Sb0 + le * Sb1)  # ∫ρ S dV (2 × nf)
    Sq = ca.mtimes(S_bar, qf)
    m_ff = mu * le * (F0 + le * F1 + le**2 * F2)
    m_Rth = ca.mtimes(ca.mtimes(A, It), S0 + Sq)
    m_Rf = ca.mtimes(A, S_bar)
    m_thth = mu * L**3 / 3 + 2 * mu * le**2 * ca.mtimes(ca.DM(ints["X"]).T, Dqf) + ca.dot(qf, ca.mtimes(m_ff, qf))
    m_thf = mu * le**2 * (Y0 + le * Y1) + mu * le * ca.mtimes(qf.T, K0 + le * K1 + le**2 * K2)
    M = ca.blockcat([[m * ca.MX.eye(2), m_Rth, m_Rf],
                     [m_Rth.T, m_thth, m_thf],
                     [m_Rf.T, m_thf.T, m_ff]])
    Rd, thd, qfd = qd[0:2], qd[2], qd[3:]
    Mqd = ca.vertcat(m * Rd + m_Rth * thd + ca.mtimes(m_Rf, qfd),
                     ca.dot(m_Rth, Rd) + m_thth * thd + ca.mtimes(m_thf, qfd),
                     ca.mtimes(m_Rf.T, Rd) + m_thf.T * thd + ca.mtimes(m_ff, qfd))
    g = ca.vertcat(gx, gy)
    V_g = -ca.dot(g, m * R + ca.mtimes(A, S0 + Sq))
    K = EA / le * _dm(ints["Ka"]) + EI / le**3 * (B0 + le * B1 + le**2 * B2)
    f_el = ca.vertcat(ca.MX.zeros(3), -ca.mtimes(K, qf + beta * qfd))
    return M, Mqd, V_g, f_el, ca.mtimes(A, ca.vertcat(L, 0) + qf[nf - 3 : nf - 1])


#: The largest n_p: element assembly (the default) is linear in n_p; the hand-written global graph
#: (``derivatives="graph"``) is limited to :data:`N_P_MAX_GRAPH`.
N_P_MAX = 100_000
N_P_MAX_GRAPH = 20_000


def build(n_p: int = 50, *, derivatives: str = "elements", **params: float):
    """Build the flexible double pendulum with ``n_p`` elements per link.

    ``derivatives``: ``"elements"`` assembles it from FFR beam elements
    (:func:`linexport.multibody.beam.ffr_element`, :mod:`linexport.assembly`: linear cost in n_p),
    ``"graph"`` builds the hand-written global graph above (n_p <= :data:`N_P_MAX_GRAPH`) — the same model
    term by term, an independent derivation of it.

    Returns
    -------
    linexport.Mechanism
        The default guess is the undeformed configuration hanging along −y.
    """
    if derivatives not in ("elements", "graph"):
        raise ParameterError(f"flexible pendulum: derivatives must be 'elements' or 'graph', received "
                             f"{derivatives!r}")
    limit = N_P_MAX if derivatives == "elements" else N_P_MAX_GRAPH
    if isinstance(n_p, bool) or not isinstance(n_p, (int, np.integer)) or n_p < 1 or n_p > limit:
        raise ParameterError(f"flexible pendulum: n_p must be an integer in 1..{limit}, received {n_p!r}")
    n_p = int(n_p)
    nl = 3 * n_p + 6  # coordinates per link
    coords = []
    for i in (1, 2):
        coords += [f"x{i}", f"y{i}", f"th{i}"]
        for k in range(n_p + 1):
            coords += [f"qfx{i}_{k}", f"qfy{i}_{k}", f"qfth{i}_{k}"]
    L = PARAMETERS[0].check(params.get("L", PARAMETERS[0].default))
    guess = np.zeros(2 * nl)
    guess[2] = guess[nl + 2] = -math.pi / 2
    guess[nl + 1] = -L
    if derivatives == "elements":
        return _elements(n_p, coords, guess).build(**params)
    return _graph(n_p, coords, guess).with_parameters(**params)


def _elements(n_p: int, coords, guess) -> Assembly:
    """The pendulum as element contributions: 2 n_p FFR beam elements, the joints' equations, the input
    torque and joint damping, the outputs."""
    nl = 3 * n_p + 6
    asm = Assembly(NAME, coords, guess, inputs=["tau"], parameters=PARAMETERS, structure={"n_p": n_p})
    p = ca.SX.sym("p", len(PARAMETERS))
    L, rho, E, r, gx, gy, beta, c_joint = (p[i] for i in range(len(PARAMETERS)))
    area = ca.pi * r**2
    beam = ffr_element(p, rho * area, E * area, E * ca.pi * r**4 / 4, L / n_p, (gx, gy), beta)
    j = np.arange(n_p)
    for o in (0, nl):  # the elements of each link: its frame and the two nodes' elastic coordinates
        nodes = o + 3 + 3 * j[:, None] + np.arange(6)[None, :]
        asm.body(beam, np.hstack([np.broadcast_to(o + np.arange(3), (n_p, 3)), nodes]), data=j)
    # the input torque at O on link 1 and the viscous damping of both joints (link 2 turns relative to the
    # tangent of link 1's tip): on (th1, qfth1_np, th2)
    w, qd3, u = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("u")
    rel = qd3[2] - qd3[0] - qd3[1]
    joints = ca.vertcat(u - c_joint * qd3[0] + c_joint * rel, c_joint * rel, -c_joint * rel)
    asm.body(ca.Function("joint_torques", [w, qd3, u, p], [joints], ["q", "qd", "u", "p"], ["f"]),
             [2, nl - 1, nl + 2])
    # constraints (m = 10): link 1's origin at O, link 2's at link 1's deformed tip, q_f = 0 at each first node
    q2, q7, q3 = ca.SX.sym("q", 2), ca.SX.sym("q", 7), ca.SX.sym("q", 3)
    asm.constraint(ca.Function("pin_O", [q2], [q2], ["q"], ["phi"]), [0, 1])
    tip1 = node_position(q7[0:2], q7[2], q7[3:5], L)
    asm.constraint(ca.Function("pin_P1", [q7, p], [q7[5:7] - tip1], ["q", "p"], ["phi"]),
                   [0, 1, 2, nl - 3, nl - 2, nl, nl + 1])
    asm.constraint(ca.Function("clamp", [q3], [q3], ["q"], ["phi"]), [[3, 4, 5], [nl + 3, nl + 4, nl + 5]])
    # outputs: the joint angle at O, link 2's tip position, its transverse elastic deflection (in its frame)
    q5 = ca.SX.sym("q", 5)
    tip2 = node_position(q5[0:2], q5[2], q5[3:5], L)
    at2 = [nl, nl + 1, nl + 2, 2 * nl - 3, 2 * nl - 2]
    asm.output("th1", ca.Function("th1", [q3], [q3[0]], ["q"], ["y"]), [2, 0, 1])
    asm.output("x_tip", ca.Function("x_tip", [q5, p], [tip2[0]], ["q", "p"], ["y"]), at2)
    asm.output("y_tip", ca.Function("y_tip", [q5, p], [tip2[1]], ["q", "p"], ["y"]), at2)
    asm.output("tip_deflection", ca.Function("tip_deflection", [q2], [q2[0]], ["q"], ["y"]), [2 * nl - 2, 0])
    return asm


def _graph(n_p: int, coords, guess):
    """The hand-written global graph (the module docstring): every parameter-dependent matrix a sum of
    constant sparse integrals times powers of l_e."""
    nl = 3 * n_p + 6  # coordinates per link
    n = 2 * nl
    q, qd = ca.MX.sym("q", n), ca.MX.sym("qd", n)
    u = ca.MX.sym("tau")
    p = ca.MX.sym("p", len(PARAMETERS))
    pv = [p[i] for i in range(len(PARAMETERS))]
    ints = link_integrals(n_p)
    q1, q2 = q[:nl], q[nl:]
    M1, Mqd1, V1, f1, tip1 = _link(q1, qd[:nl], pv, n_p, ints)
    M2, Mqd2, V2, f2, tip2 = _link(q2, qd[nl:], pv, n_p, ints)
    M = ca.diagcat(M1, M2)
    Mqd = ca.vertcat(Mqd1, Mqd2)
    kinetic = 0.5 * ca.dot(qd, Mqd)
    quad = ca.jtimes(Mqd, q, qd) - ca.gradient(kinetic, q)  # Ṁq̇ − ∂T/∂q
    c_joint = pv[7]
    torque = ca.MX.zeros(n)
    torque[2] = u - c_joint * qd[2]  # the input torque at O on link 1, and the joint's damping
    w_rel = qd[nl + 2] - qd[2] - qd[nl - 1]  # link 2 relative to the tangent of link 1's tip
    torque[nl + 2] = -c_joint * w_rel
    torque[2] += c_joint * w_rel
    torque[nl - 1] = c_joint * w_rel
    f = -ca.gradient(V1 + V2, q) + ca.vertcat(f1, f2) - quad + torque
    Phi = ca.vertcat(q1[0:2], q2[0:2] - (q1[0:2] + tip1), q1[3:6], q2[3:6])
    outputs = {"th1": q1[2], "x_tip": q2[0] + tip2[0], "y_tip": q2[1] + tip2[1],
               "tip_deflection": q2[nl - 2]}  # transverse elastic deflection of link 2's tip, in its frame
    return mechanism(NAME, q=q, qd=qd, M=M, f=f, phi=Phi, u=u, inputs=["tau"], p=p, parameters=PARAMETERS,
                     coordinates=coords, q_guess=guess, outputs=outputs, structure={"n_p": n_p})
