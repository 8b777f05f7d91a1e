r"""The stiff flyball governor, MBS benchmark problem A05, built with :mod:`linexport.multibody` (spatial),
described in a frame turning with its steady rotation so that the rotation is a *relative* equilibrium.

Specification (IFToMM / Univ. A Coruña MBS benchmark A05; ``shared/mbs-benchmarks/README.md`` §A05,
sources BOS-doc, BOS-src, EXU): a vertical shaft (z up; 1 × 0.01 × 0.01 m, 0.3 kg) on a revolute joint to
the ground at the origin, axis z; a slider (cube 0.1 m, 3 kg) on a prismatic joint along the shaft,
turning with it, at height s = 0.5 m; two rods (1 × 0.01 × 0.01 m, 0.3 kg) hinged at the shaft top at
x = ±0.05 m, axes normal to the shaft–rod plane, 30° below horizontal, each with a 5 kg point mass at its
outer end; instead of coupler links two spring-dampers from slider points (±0.05, 0, 0) (relative to its
centre) to the rod midpoints, F = K (d − l0) + C ḋ, K = 8e5 N/m, C = 4e4 N s/m, l0 = 0.5 m (unloaded at
the start); gravity 9.81 along −z; the shaft turns freely at ω = 2π rad/s initially.

Here the model is written in a frame turning at the constant rate ``omega`` about z
(:meth:`~linexport.multibody.Spatial.rotating_frame`): the steady rotation at ``omega`` is a static
equilibrium of it, in which the balls have swung out until the centrifugal forces balance gravity and the
springs.  The shaft stays free to turn relative to that frame (``free=1``: its angle is cyclic, so the
linearization has a double zero eigenvalue, the free spin, and the Coriolis forces couple it to the
balls' motion) or is driven at exactly ``omega`` (``free=0``: welded to the turning ground).

Coordinates: natural coordinates of the shaft (its unit vectors ``w``, ``v`` and points), the slider's
slide ``s`` (from 0.5 m), the rods' end points and normals.  Outputs: ``height`` (of the slider) and
``radius`` (of ball 1 from the axis).
"""

from __future__ import annotations

import math

import numpy as np

from .. import Parameter
from ..multibody import Spatial

NAME = "flyball"
DESCRIPTION = "stiff flyball governor (MBS benchmark A05) in a frame turning with it: a relative equilibrium"
STRUCTURE = {"free": (int, 1, "1: the shaft turns freely; 0: driven at exactly omega")}
PARAMETERS = (
    Parameter("omega", 2 * math.pi, "rotation rate of the steady motion [rad/s]"),
    Parameter("K", 8e5, "spring stiffness [N/m]", lower=0.0),
    Parameter("C", 4e4, "spring damping [N s/m]", lower=0.0),
    Parameter("g", 9.81, "gravity along -z [m/s^2]"),
)


def _box(m: float, axis: np.ndarray, length: float, side: float) -> np.ndarray:
    """Inertia of a slender box about its centre, long axis ``axis`` (unit)."""
    a = np.asarray(axis, dtype=float)
    long, transverse = m * 2 * side**2 / 12, m * (length**2 + side**2) / 12
    return transverse * (np.eye(3) - np.outer(a, a)) + long * np.outer(a, a)


def model(free: int = 1) -> Spatial:
    """The builder of the flyball governor (unbuilt)."""
    b = Spatial(NAME)
    omega, K, C, g = b.parameters(PARAMETERS)
    c30, s30 = math.cos(math.pi / 6), math.sin(math.pi / 6)
    O, uz = b.ground("O", (0, 0, 0)), b.ground_vector("uz", (0, 0, 1))
    w, v = b.vector("w", (1, 0, 0)), b.vector("v", (0, 1, 0))
    T = b.point("T", (0, 0, 1))
    H = [b.point("H1", (0.05, 0, 1)), b.point("H2", (-0.05, 0, 1))]
    b.body("shaft", [O, uz, w, v, T, *H], mass=0.3, com=(0, 0, 0.5), inertia=_box(0.3, (0, 0, 1), 1.0, 0.01))
    if free:
        b.revolute("spin", O, uz, "ground", "shaft")
    else:
        b.fixed("spin", "ground", "shaft")
    Sc = b.point("S", (0, 0, 0.5))
    b.body("slider", [Sc, w, v, uz], mass=3.0, inertia=3.0 * 2 * 0.1**2 / 12 * np.eye(3))
    b.prismatic("s", "shaft", "slider", (0, 0, 1))
    for i, sign in enumerate((1, -1), start=1):
        h = np.array([0.05 * sign, 0.0, 1.0])
        axis = np.array([sign * c30, 0.0, -s30])
        E = b.point(f"E{i}", tuple(h + axis))
        n = b.vector(f"n{i}", (sign * s30, 0, c30))
        b.body(f"rod{i}", [H[i - 1], E, v, n], mass=0.3, com=tuple(h + axis / 2), inertia=_box(0.3, axis, 1.0, 0.01))
        b.revolute(f"hinge{i}", H[i - 1], v, "shaft", f"rod{i}")
        b.point_mass(f"ball{i}", E, mass=5.0)
        b.spring(f"spring{i}", b.marker("slider", (0.05 * sign, 0, 0.5)), b.marker(f"rod{i}", tuple(h + axis / 2)),
                 k=K, c=C, l0=0.5)
    b.gravity((0, 0, -g))
    b.rotating_frame(omega, (0, 0, 1))
    b.output("height", b.position(Sc)[2])
    E1 = b.position("E1")
    b.output("radius", (E1[0] ** 2 + E1[1] ** 2) ** 0.5)
    return b


def build(free: int = 1, **params: float):
    """Build the flyball governor (``free``: see ``STRUCTURE``) with parameter values ``params``."""
    return model(free).build(**params)
