r"""The N-loop four-bar linkage of Gonzalez et al. (2017), Section 4.1.

Geometry (the paper's Figure 1 is not in the text; this is inferred from the
description and confirmed by Table 1, see ``tests/test_fourbar.py``): the
ground points :math:`A_i = (i\,l, 0)`, i = 0..N, are fixed; the points
:math:`B_0..B_N` move.  Rods of length ``l`` and mass ``m`` join every
:math:`A_i` to :math:`B_i` (N+1 "cranks") and every :math:`B_{i-1}` to
:math:`B_i` (N "couplers"), so each loop is a parallelogram and the linkage
has one degree of freedom.  In loop i a spring (stiffness ``k``, natural
length ``l0`` = √2 m) and, optionally, a damper ``c`` join :math:`B_i` to
:math:`A_{i-1}`, along the loop's diagonal.

Coordinates (n = 2N + 3): ``xB0, yB0, ..., xBN, yBN`` and ``phi``, the angle
from the global x-axis to the rod :math:`A_N B_N`.

Constraints (m = 2N + 2), in the natural-coordinate form of García de Jalón &
Bayo (the paper's ref. [22]): constant squared rod lengths

.. math:: |B_i - A_i|^2 - l^2 = 0, \qquad |B_i - B_{i-1}|^2 - l^2 = 0,

and the angle equation

.. math:: (x_{B_N} - N l)\sin\varphi - y_{B_N}\cos\varphi = 0,

the cross product of the rod direction with :math:`(\cos\varphi, \sin\varphi)`.
Its derivative with respect to φ is :math:`-l` on the solution branch, so it
stays regular at every angle, φ = 0 included (``x - l cos φ`` would be
singular there, ``y - l sin φ`` at φ = π/2).

Inertia: a uniform rod in natural coordinates has the exact mass matrix
:math:`\tfrac m6\begin{bmatrix}2I & I\\ I & 2I\end{bmatrix}` on its end
points (a crank keeps only the :math:`\tfrac m3 I` block of its moving end);
gravity acts as :math:`\tfrac m2 \mathbf g` on each end point.  The angle φ is a
kinematic coordinate without inertia (its row of M is zero).

Input ``tau``: a torque on the crank :math:`A_0B_0`, applied as the force
:math:`\tau/l^2\,(-(y_{B_0}), x_{B_0})` on :math:`B_0` (exact for a rigid rod).
Outputs: ``phi``, the position ``xBN, yBN`` of :math:`B_N`, and ``F_rod0``,
the constraint force of the first crank on :math:`B_0` along the rod
(:math:`-2l\lambda_0`; a reaction force, so only RCS linearizes it).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .. import Parameter, mechanism
from ..assembly import Assembly
from ..errors import ParameterError

NAME = "fourbar"
DESCRIPTION = "N-loop four-bar linkage with diagonal springs (paper Section 4.1)"
STRUCTURE = {"N": (int, 1, "number of loops, 1..200000 (n = 2N+3, m = 2N+2)")}

#: The largest N: element assembly (the default) is linear in N; the global graph (``derivatives="graph"``)
#: is limited to :data:`N_MAX_GRAPH`, beyond which its CasADi Jacobian sparsity (n²/64 sweeps) dominates.
N_MAX = 200_000
N_MAX_GRAPH = 20_000
PARAMETERS = (
    Parameter("l", 1.0, "rod length [m]", lower=0.0, positive=True),
    Parameter("mass", 1.0, "rod mass, uniformly distributed [kg]", lower=0.0, positive=True),
    Parameter("k", 25.0, "spring stiffness [N/m]", lower=0.0),
    Parameter("l0", math.sqrt(2.0), "spring natural length [m]", lower=0.0),
    Parameter("c", 0.0, "damping along the springs [N s/m]", lower=0.0),
    Parameter("gx", 0.0, "gravity, x component [m/s^2]"),
    Parameter("gy", -9.81, "gravity, y component [m/s^2]"),
)


def configuration(N: int, phi: float, l: float = 1.0) -> np.ndarray:
    """The coordinates q of the linkage with every crank at angle ``phi`` (satisfies Φ = 0)."""
    q = []
    for i in range(int(N) + 1):
        q += [i * l + l * math.cos(phi), l * math.sin(phi)]
    return np.array(q + [phi])


def guess(mech, values: dict) -> np.ndarray:
    """A consistent guess at the mechanism's current rod length: ``phi`` (default: the build's guess angle)
    places every crank at that angle; other names override coordinates."""
    values = dict(values)
    phi = float(values.pop("phi")) if "phi" in values else float(mech.q_guess[-1])
    q = configuration(mech.structure["N"], phi, float(mech.parameter_dict["l"]))
    for key, value in values.items():
        q[mech.index(key)] = float(value)
    return q


def build(N: int = 1, phi_guess: float = 2.0, *, derivatives: str = "elements", **params: float):
    """Build the N-loop four-bar.

    Parameters
    ----------
    N : int
        Number of loops, 1 <= N <= :data:`N_MAX`.
    phi_guess : float
        Crank angle of the default equilibrium guess [rad]; the guess places
        every crank at this angle, which satisfies the constraints.
    derivatives : {"elements", "graph"}
        ``"elements"``: assembled from its rods, springs and joints (:mod:`linexport.assembly`: linear cost
        in N); ``"graph"``: one global CasADi graph (N <= :data:`N_MAX_GRAPH`), the same equations.
    **params : float
        Values for the symbolic parameters (see ``PARAMETERS``).

    Returns
    -------
    linexport.Mechanism
    """
    if derivatives not in ("elements", "graph"):
        raise ParameterError(f"four-bar: derivatives must be 'elements' or 'graph', received {derivatives!r}")
    limit = N_MAX if derivatives == "elements" else N_MAX_GRAPH
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1 or N > limit:
        raise ParameterError(f"four-bar: N must be an integer in 1..{limit}, received {N!r}")
    N = int(N)
    lval = PARAMETERS[0].check(params.get("l", PARAMETERS[0].default))
    try:
        guess = configuration(N, float(phi_guess), lval)
    except (TypeError, ValueError):
        raise ParameterError(f"four-bar: phi_guess must be a real number, received {phi_guess!r}") from None
    if derivatives == "elements":
        return _elements(N, guess).build(**params)
    return _graph(N, guess).with_parameters(**params)


def _elements(N: int, guess: np.ndarray) -> Assembly:
    """The four-bar as element contributions: cranks, couplers, springs, the input torque, the rod and angle
    equations, each one small function mapped over its instances (crank and spring i carry i as data)."""
    n = 2 * N + 3
    coords = [f"{a}B{i}" for i in range(N + 1) for a in ("x", "y")] + ["phi"]
    asm = Assembly(NAME, coords, guess, inputs=["tau"], parameters=PARAMETERS, structure={"N": N})
    p = ca.SX.sym("p", len(PARAMETERS))
    l, m, k, l0, c, gx, gy = (p[i] for i in range(len(PARAMETERS)))
    g = ca.vertcat(gx, gy)
    q2, q3, q4 = ca.SX.sym("q", 2), ca.SX.sym("q", 3), ca.SX.sym("q", 4)
    qd2, u, i, lam = ca.SX.sym("qd", 2), ca.SX.sym("u"), ca.SX.sym("c"), ca.SX.sym("lam")
    I2 = ca.SX.eye(2)
    A = ca.vertcat(i * l, 0)  # the ground point A_i
    d = q2 - A  # spring i + 1: from A_i to B_{i+1}
    L = ca.norm_2(d)
    B = np.arange(2 * (N + 1)).reshape(N + 1, 2)  # the coordinates of B_0 .. B_N
    couplers = np.hstack([B[:-1], B[1:]])
    tip = [[2 * N, 2 * N + 1, n - 1]]
    # inertia and gravity (the module docstring): a crank's moving end, a coupler's two ends
    asm.body(ca.Function("crank", [q2, p], [m / 3 * I2, m / 2 * g], ["q", "p"], ["M", "f"]), B)
    asm.body(ca.Function("coupler", [q4, p], [m / 6 * ca.blockcat([[2 * I2, I2], [I2, 2 * I2]]),
                                             ca.vertcat(m / 2 * g, m / 2 * g)], ["q", "p"], ["M", "f"]), couplers)
    asm.body(ca.Function("spring", [q2, qd2, p, i], [-(k * (L - l0) + c * ca.dot(d, qd2) / L) * d / L],
                         ["q", "qd", "p", "c"], ["f"]), B[1:], data=np.arange(N))
    asm.body(ca.Function("torque", [q2, u, p], [u / l**2 * ca.vertcat(-q2[1], q2[0])], ["q", "u", "p"], ["f"]),
             B[:1])
    asm.constraint(ca.Function("crank_rod", [q2, p, i], [ca.sumsqr(q2 - A) - l**2], ["q", "p", "c"], ["phi"]),
                   B, data=np.arange(N + 1))
    asm.constraint(ca.Function("coupler_rod", [q4, p], [ca.sumsqr(q4[2:] - q4[:2]) - l**2], ["q", "p"], ["phi"]),
                   couplers)
    asm.constraint(ca.Function("angle", [q3, p, i], [(q3[0] - i * l) * ca.sin(q3[2]) - q3[1] * ca.cos(q3[2])],
                               ["q", "p", "c"], ["phi"]), tip, data=[[N]])
    asm.output("phi", ca.Function("phi", [q3], [q3[2]], ["q"], ["y"]), tip)
    asm.output("xBN", ca.Function("xBN", [q2], [q2[0]], ["q"], ["y"]), B[N])
    asm.output("yBN", ca.Function("yBN", [q2], [q2[1]], ["q"], ["y"]), B[N])
    # the constraint force of rod A0-B0 on B0 along the rod, -2 l lambda_0 (positive outwards)
    asm.output("F_rod0", ca.Function("F_rod0", [p, lam], [-2 * l * lam], ["p", "lam"], ["y"]), B[0], lam_at=[0])
    return asm


def _graph(N: int, guess: np.ndarray):
    """The four-bar as one global SX graph (the same equations as :func:`_elements`)."""
    n = 2 * N + 3
    q = ca.SX.sym("q", n)
    qd = ca.SX.sym("qd", n)
    u = ca.SX.sym("tau")
    p = ca.SX.sym("p", len(PARAMETERS))
    l, m, k, l0, c, gx, gy = (p[i] for i in range(len(PARAMETERS)))
    g = ca.vertcat(gx, gy)

    B = [q[2 * i : 2 * i + 2] for i in range(N + 1)]
    Bd = [qd[2 * i : 2 * i + 2] for i in range(N + 1)]
    A = [ca.vertcat(i * l, 0) for i in range(N + 1)]
    phi = q[n - 1]

    f = ca.SX.zeros(n, 1)
    entries: dict[tuple[int, int], ca.SX] = {}  # M assembled sparse: a dense SX of n^2 zeros costs O(n^2)

    def block(i, j, value):
        for a in range(2):
            key = (2 * i + a, 2 * j + a)
            entries[key] = entries[key] + value if key in entries else value

    m3, m6, weight = m / 3, m / 6, m / 2 * g  # one node each, shared by every body
    for i in range(N + 1):  # cranks A_i B_i
        block(i, i, m3)
        f[2 * i : 2 * i + 2] += weight
    for i in range(1, N + 1):  # couplers B_{i-1} B_i
        block(i - 1, i - 1, m3)
        block(i, i, m3)
        block(i - 1, i, m6)
        block(i, i - 1, m6)
        f[2 * (i - 1) : 2 * i] += weight
        f[2 * i : 2 * i + 2] += weight
    for i in range(1, N + 1):  # spring-damper B_i -- A_{i-1}
        d = B[i] - A[i - 1]
        L = ca.norm_2(d)
        Ldot = ca.dot(d, Bd[i]) / L
        f[2 * i : 2 * i + 2] += -(k * (L - l0) + c * Ldot) * d / L
    keys = sorted(entries, key=lambda rc: (rc[1], rc[0]))
    M = ca.SX(ca.Sparsity.triplet(n, n, [r for r, _ in keys], [c for _, c in keys]), ca.vertcat(*(entries[k] for k in keys)))
    # crank torque on A_0 B_0
    f[0:2] += u / l**2 * ca.vertcat(-B[0][1], B[0][0] - A[0][0])

    rods = [ca.sumsqr(B[i] - A[i]) - l**2 for i in range(N + 1)]
    rods += [ca.sumsqr(B[i] - B[i - 1]) - l**2 for i in range(1, N + 1)]
    angle = (B[N][0] - A[N][0]) * ca.sin(phi) - (B[N][1] - A[N][1]) * ca.cos(phi)
    Phi = ca.vertcat(*rods, angle)

    coords = [f"{a}B{i}" for i in range(N + 1) for a in ("x", "y")] + ["phi"]

    lam = ca.SX.sym("lam", Phi.numel())
    mech = mechanism(
        NAME,
        q=q,
        qd=qd,
        M=M,
        f=f,
        phi=Phi,
        u=u,
        inputs=["tau"],
        p=p,
        parameters=PARAMETERS,
        coordinates=coords,
        q_guess=guess,
        outputs={"phi": phi, "xBN": B[N][0], "yBN": B[N][1],
                 # the constraint force of rod A0-B0 on B0 along the rod, -2 l lambda_0 (positive outwards)
                 "F_rod0": -2 * l * lam[0]},
        lam=lam,
        structure={"N": N},
    )
    return mech
