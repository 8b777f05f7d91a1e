r"""The simple planar pendulum of the MBS benchmark library, problem A01, built with :mod:`linexport.multibody`.

Specification (IFToMM / Univ. A Coruña MBS benchmark A01; ``shared/mbs-benchmarks/README.md`` §A01, sources
LIM-A01, BOS-doc, EXU): a point mass m = 1 kg on a massless rigid link of length L = 1 m, revolute joint at
the origin, motion in the x–y plane, gravity 9.81 N/kg along −y; initial state: link horizontal at rest
with P1 = (−1, 0) (the sign fixed by the library's reference data file).  Reference solution: the time
history of P1 over 2000 s every 0.5 s (``A01_reference_P1.txt``, 6 significant digits).

Coordinates: ``P1_x, P1_y``; one constraint |P1|² − L² = 0 (the link, whose reaction gives the tension).
Equilibrium: hanging, P1 = (0, −L); eigenvalues ±i√(g/L).  Outputs ``x``, ``y`` (of P1) and ``tension``
(2Lλ: a reaction force, linearized by RCS only).
"""

from __future__ import annotations

from .. import Parameter
from ..multibody import Planar

NAME = "pendulum"
DESCRIPTION = "simple pendulum (MBS benchmark A01): point mass on a massless link"
STRUCTURE: dict = {}
PARAMETERS = (
    Parameter("m", 1.0, "point mass [kg]", lower=0.0, positive=True),
    Parameter("L", 1.0, "link length [m]", lower=0.0, positive=True),
    Parameter("g", 9.81, "gravity along -y [m/s^2]"),
)


def model() -> Planar:
    """The builder of the A01 pendulum (unbuilt, for users who extend it)."""
    b = Planar(NAME)
    m, L, g = b.parameters(PARAMETERS)
    O = b.ground("O", (0, 0))
    P1 = b.point("P1", (-L, 0), guess=(0.1, -1.0))  # the benchmark's initial state; the guess: near hanging
    b.point_mass("bob", P1, mass=m)
    b.link("link", O, P1)
    b.gravity((0, -g))
    b.output("x", b.position(P1)[0])
    b.output("y", b.position(P1)[1])
    b.output("tension", -2 * L * b.reaction("link"))
    return b


def build(**params: float):
    """Build the A01 pendulum with parameter values ``params`` (see ``PARAMETERS``)."""
    return model().build(**params)
