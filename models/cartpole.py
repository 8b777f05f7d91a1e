r"""The cart-pole: a pendulum on a cart, built with :mod:`linexport.multibody`.

A cart (point mass ``m_cart``) slides along the x axis (a prismatic joint to the ground, viscous friction
``b``); a uniform rod (length ``L``, mass ``m_pole``, inertia m L²/12 about its centre) is hinged at the
cart's point C; gravity ``g`` along −y; input ``F``, a horizontal force on the cart.  The reference
configuration — and the default equilibrium guess — is the pole upright (unstable: eigenvalues 0, 0,
±√(g (M+m) m L/2 / ((M+m) m L²/3 − (m L/2)²)), the textbook inverted pendulum); guess ``T_y=-0.5`` for the
hanging one.  Closed forms: ``tests/closed_forms_mbs.py`` (an independent derivation in the cart position
and the pole angle).

Coordinates: the cart point ``C_x, C_y``, the slide ``x`` (cart displacement), the pole tip ``T_x, T_y``.
Outputs: ``x`` (cart), ``theta`` (pole angle from the upward vertical, counter-clockwise), ``tip_x``.
"""

from __future__ import annotations

import math

from .. import Parameter
from ..multibody import Planar

NAME = "cartpole"
DESCRIPTION = "cart-pole: uniform pole hinged on a cart on a rail, force input (upright by default)"
STRUCTURE: dict = {}
PARAMETERS = (
    Parameter("m_cart", 1.0, "cart mass [kg]", lower=0.0, positive=True),
    Parameter("m_pole", 0.2, "pole mass, uniform rod [kg]", lower=0.0, positive=True),
    Parameter("L", 0.5, "pole length [m]", lower=0.0, positive=True),
    Parameter("g", 9.81, "gravity along -y [m/s^2]"),
    Parameter("b", 0.0, "cart viscous friction [N s/m]", lower=0.0),
)


def model() -> Planar:
    """The builder of the cart-pole (unbuilt)."""
    bld = Planar(NAME)
    m_cart, m_pole, L, g, b = bld.parameters(PARAMETERS)
    F = bld.input("F")
    C = bld.point("C", (0, 0))
    T = bld.point("T", (0, L))
    bld.point_mass("cart", C, mass=m_cart)
    bld.prismatic("x", "ground", "cart", (1, 0))
    bld.rod("pole", C, T, mass=m_pole)
    bld.revolute("hinge", C, "cart", "pole")
    bld.gravity((0, -g))
    bld.force(C, (F - b * bld.velocity(C)[0], 0))
    bld.output("x", bld.coordinate("x"))  # the slide coordinate
    bld.output("theta", bld.angle("pole") - math.pi / 2)
    bld.output("tip_x", bld.position(T)[0])
    return bld


def build(**params: float):
    """Build the cart-pole with parameter values ``params`` (see ``PARAMETERS``)."""
    return model().build(**params)
