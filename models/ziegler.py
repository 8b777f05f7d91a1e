r"""Ziegler's double pendulum under a follower load, built with :mod:`linexport.multibody`: flutter.

Two rigid links of length ``l`` (massless; a point mass 2m at the knee, m at the tip), joined to the ground
and to each other by revolute joints with rotational springs ``k`` and dampers ``c``; a compressive load
``P`` at the tip always along the second link (a follower force: non-conservative, circulatory).  The
straight vertical configuration is an equilibrium for every P.  Without damping it loses stability by
flutter at P = (7/2 − √2) k/l ≈ 2.086 k/l; with small equal joint dampings at a markedly lower load
(≈ 1.46 k/l: Ziegler's destabilizing effect of damping, H. Ziegler, Ing.-Arch. 20 (1952) 49–56).
The linearized equations in the joint angles, M θ̈ + C θ̇ + (K_s + K_f) θ = 0 with
M = m l² [[3, 1], [1, 1]], K_s = k [[2, −1], [−1, 1]], C = c [[2, −1], [−1, 1]] and K_f = P l [[−1, 1], [0, 0]],
are the independent reference of the tests.

Coordinates: the knee ``J_x, J_y`` and the tip ``T_x, T_y``.  Outputs: ``tip_x``.
"""

from __future__ import annotations

from .. import Parameter
from ..multibody import Planar

NAME = "ziegler"
DESCRIPTION = "Ziegler's double pendulum with a follower load: flutter, and damping that destabilizes"
STRUCTURE: dict = {}
PARAMETERS = (
    Parameter("P", 1.0, "follower load at the tip [N]"),
    Parameter("k", 1.0, "joint stiffness [N m/rad]", lower=0.0),
    Parameter("c", 0.05, "joint damping [N m s/rad]", lower=0.0),
    Parameter("m", 1.0, "tip mass (2m at the knee) [kg]", lower=0.0, positive=True),
    Parameter("l", 1.0, "link length [m]", lower=0.0, positive=True),
)


def model() -> Planar:
    """The builder of Ziegler's pendulum (unbuilt)."""
    b = Planar(NAME)
    P, k, c, m, l = b.parameters(PARAMETERS)
    O, J, T = b.ground("O", (0, 0)), b.point("J", (0, l)), b.point("T", (0, 2 * l))
    b.body("link1", [O, J], mass=2 * m, com=(0, l))  # massless link, 2m lumped at the knee
    b.body("link2", [J, T], mass=m, com=(0, 2 * l))
    b.revolute("base", O, "ground", "link1")
    b.revolute("knee", J, "link1", "link2")
    b.torsion_spring("spring1", "base", k=k, c=c)
    b.torsion_spring("spring2", "knee", k=k, c=c)
    d = b.position(T) - b.position(J)
    b.force(T, (-P * d[0] / l, -P * d[1] / l))  # along the second link, towards the knee
    b.output("tip_x", b.position(T)[0])
    return b


def build(**params: float):
    """Build Ziegler's pendulum with parameter values ``params`` (see ``PARAMETERS``)."""
    return model().build(**params)
