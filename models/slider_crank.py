r"""A slider-crank actuator, built with :mod:`linexport.multibody`.

Crank OA (uniform rod, length ``r``, mass ``m1``) turns about the ground pivot O at the origin; the
connecting rod AB (uniform, length ``l``, mass ``m2``) drives a slider (point mass ``m3``) at B along the
x axis (prismatic joint to the ground, B to the right of O).  A linear spring pulls the slider towards
``x0`` (force −k (x_B − x0), with a viscous damper −c ẋ_B); gravity ``g`` along −y on crank and rod;
input ``tau``, a torque on the crank about O.  One degree of freedom; the equilibrium near the crank angle
``theta`` ≈ 1.36 rad is stable (closed form in ``tests/closed_forms_mbs.py``, from the energies in the
crank angle).

Coordinates: ``A_x, A_y``, ``B_x, B_y``, the slide ``s`` (slider displacement from the reference, crank
at 1 rad).  Outputs: ``x_B`` (slider position), ``theta`` (crank angle from the x axis).
"""

from __future__ import annotations

import math

import casadi as ca

from .. import Parameter
from ..multibody import Planar

NAME = "slider_crank"
DESCRIPTION = "slider-crank actuator: crank, connecting rod, sprung slider, crank torque input"
STRUCTURE: dict = {}
PARAMETERS = (
    Parameter("r", 0.2, "crank length [m]", lower=0.0, positive=True),
    Parameter("l", 0.5, "connecting rod length [m]", lower=0.0, positive=True),
    Parameter("m1", 1.0, "crank mass, uniform rod [kg]", lower=0.0, positive=True),
    Parameter("m2", 1.5, "connecting rod mass, uniform rod [kg]", lower=0.0, positive=True),
    Parameter("m3", 2.0, "slider mass [kg]", lower=0.0, positive=True),
    Parameter("k", 1000.0, "slider spring stiffness [N/m]", lower=0.0),
    Parameter("x0", 0.5, "spring's unloaded slider position [m]"),
    Parameter("c", 0.0, "slider damping [N s/m]", lower=0.0),
    Parameter("g", 9.81, "gravity along -y [m/s^2]"),
)

#: Crank angle of the reference configuration [rad] (any angle with r sin θ < l would do).
THETA_REF = 1.0


def model() -> Planar:
    """The builder of the slider-crank (unbuilt)."""
    bld = Planar(NAME)
    r, l, m1, m2, m3, k, x0, c, g = bld.parameters(PARAMETERS)
    tau = bld.input("tau")
    ca_, sa = math.cos(THETA_REF), math.sin(THETA_REF)
    O = bld.ground("O", (0, 0))
    A = bld.point("A", (r * ca_, r * sa))
    B = bld.point("B", (r * ca_ + ca.sqrt(l**2 - (r * sa) ** 2), 0))
    bld.rod("crank", O, A, mass=m1)
    bld.rod("rod", A, B, mass=m2)
    bld.point_mass("slider", B, mass=m3)
    bld.prismatic("s", "ground", "slider", (1, 0))
    bld.revolute("pivot", O, "ground", "crank")
    bld.torque("pivot", tau)
    xB = bld.position(B)[0]
    bld.force(B, (-k * (xB - x0) - c * bld.velocity(B)[0], 0))
    bld.gravity((0, -g))
    bld.output("x_B", xB)
    bld.output("theta", bld.angle("crank"))
    return bld


def build(**params: float):
    """Build the slider-crank with parameter values ``params`` (see ``PARAMETERS``)."""
    return model().build(**params)
