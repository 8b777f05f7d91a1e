r"""Andrews' squeezing mechanism, MBS benchmark problem A03, built with :mod:`linexport.multibody`.

Specification (``shared/mbs-benchmarks/README.md`` §A03; the IVP Test Set's ``andrews.f``, rev. 1.2, 2006,
tag TS — the data every implementation uses; also BOS-doc, COMSOL, CH-A03): seven rigid planar bodies and
ten revolute joints, fixed to the ground at O, A, B; no gravity; a constant torque ``mom`` = 0.033 N m
drives the crank OF; a spring (c0 = 4530 N/m, l0 = 0.07785 m) joins the ground point C to the point D of
the triangle BDE.  Starting at rest from the consistent configuration of the Test Set, the crank turns ever
faster; the Test Set's reference state at t = 0.03 s (PSIDE, rtol = atol = 1e-14) is the published check.

Natural coordinates: the moving points F, E, D, G, H (10 coordinates, 9 constraints): bodies OF, FE, BDE,
EG, GA, HE, AH on their joint points (a shared point is a revolute joint), their masses, centres of mass
and inertias from the Test Set (the centres of the three bodies that turn about ground pivots enter only
through their distance to the pivot, as there is no gravity).  With ``mom`` = 0 the spring holds the
mechanism in a static equilibrium, which is linearized like any other.  Outputs: ``F_x, F_y`` (the crank
end, the BOS check), ``beta`` (the crank angle, wrapped to (−π, π]).
"""

from __future__ import annotations

import math

import numpy as np

from .. import Parameter
from ..multibody import Planar

NAME = "andrews"
DESCRIPTION = "Andrews' squeezing mechanism (MBS benchmark A03): seven bodies, closed loops, spring"
STRUCTURE: dict = {}
#: The benchmark's span [s]: under its constant torque the crank turns ever faster (it gains 2π·mom = 0.21 J a
#: turn), so a longer simulation only asks an integrator for ever smaller steps.
STOP_TIME = 0.03
PARAMETERS = (
    Parameter("mom", 0.033, "drive torque on the crank [N m]"),
    Parameter("c0", 4530.0, "spring stiffness [N/m]", lower=0.0),
    Parameter("l0", 0.07785, "spring natural length [m]", lower=0.0),
)

# the Test Set's data (andrews.f): masses, inertias, lengths [kg, kg m^2, m]
m1, m2, m3, m4, m5, m6, m7 = 0.04325, 0.00365, 0.02373, 0.00706, 0.07050, 0.00706, 0.05498
i1, i2, i3, i4, i5, i6, i7 = 2.194e-6, 4.410e-7, 5.255e-6, 5.667e-7, 1.169e-5, 5.667e-7, 1.912e-5
xa, ya, xb, yb, xc, yc = -0.06934, -0.00227, -0.03635, 0.03273, 0.014, 0.072
d, da, e, ea, rr, ra = 28e-3, 115e-4, 2e-2, 1421e-5, 7e-3, 92e-5
ss, sa, sb, sc, sd = 35e-3, 1874e-5, 1043e-5, 18e-3, 2e-2
ta, tb, u, ua, ub, zf, zt, fa = 2308e-5, 916e-5, 4e-2, 1228e-5, 449e-5, 2e-2, 4e-2, 1421e-5
#: The Test Set's consistent initial angles β, Θ, γ, Φ, δ, Ω, ε [rad].
ANGLES0 = (-0.0617138900142764496358948458001, 0.0, 0.455279819163070380255912382449,
           0.222668390165885884674473185609, 0.487364979543842550225598953530,
           -0.222668390165885884674473185609, 1.23054744454982119249735015568)


def points(angles) -> dict[str, np.ndarray]:
    """The joint points and D in the Test Set's angles (its loop-closure equations)."""
    be, th, ga, ph, de, om, ep = angles
    F = rr * np.array([math.cos(be), math.sin(be)])
    E = F - d * np.array([math.cos(be + th), math.sin(be + th)])
    D = np.array([sd * math.cos(ga) + sc * math.sin(ga) + xb, sd * math.sin(ga) - sc * math.cos(ga) + yb])
    G = np.array([xa, ya]) + zt * np.array([math.cos(de), math.sin(de)])
    H = np.array([xa, ya]) + u * np.array([math.sin(ep), -math.cos(ep)])
    return {"F": F, "E": E, "D": D, "G": G, "H": H}


def model() -> Planar:
    """The builder of Andrews' mechanism (unbuilt)."""
    b = Planar(NAME)
    mom, c0, l0 = b.parameters(PARAMETERS)
    P = points(ANGLES0)
    O, A, B, C = b.ground("O", (0, 0)), b.ground("A", (xa, ya)), b.ground("B", (xb, yb)), b.ground("C", (xc, yc))
    F, E, D, G, H = (b.point(k, tuple(P[k])) for k in "FEDGH")

    def along(p, q, dist):  # a centre of mass on the line p -> q at ``dist`` from p (reference configuration)
        a, c = np.asarray(p, float), np.asarray(q, float)
        return tuple(a + dist * (c - a) / np.linalg.norm(c - a))

    def about(pivot, q, dist):  # a centre at ``dist`` from a ground pivot (its direction is immaterial)
        return along(pivot, q, dist)

    b.body("crank", [O, F], mass=m1, com=along((0, 0), P["F"], ra), inertia=i1)
    b.body("FE", [F, E], mass=m2, com=along(P["F"], P["E"], da), inertia=i2)
    b.body("BDE", [B, E, D], mass=m3, com=about((xb, yb), P["E"], math.hypot(sa, sb)), inertia=i3)
    b.body("EG", [E, G], mass=m4, com=along(P["E"], P["G"], ea), inertia=i4)
    b.body("GA", [A, G], mass=m5, com=about((xa, ya), P["G"], math.hypot(ta, tb)), inertia=i5)
    b.body("HE", [E, H], mass=m6, com=along(P["E"], P["H"], fa), inertia=i6)
    b.body("AH", [A, H], mass=m7, com=about((xa, ya), P["H"], math.hypot(ua, ub)), inertia=i7)
    b.revolute("O_pivot", O, "ground", "crank")
    b.torque("O_pivot", mom)
    b.spring("spring", C, D, k=c0, l0=l0)
    b.output("F_x", b.position(F)[0])
    b.output("F_y", b.position(F)[1])
    b.output("beta", b.angle("crank"))
    return b


def build(**params: float):
    """Build Andrews' mechanism with parameter values ``params`` (see ``PARAMETERS``)."""
    return model().build(**params)
