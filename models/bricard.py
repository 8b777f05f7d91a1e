r"""Bricard's mechanism, MBS benchmark problem A04, built with :mod:`linexport.multibody` (spatial).

Specification (IFToMM / Univ. A Coruña MBS benchmark A04; ``shared/mbs-benchmarks/README.md`` §A04,
sources BOS-doc, BOS-src, CH-A04, EXU): five rods, each 1 m long, 1 kg, square section 0.1 × 0.1 m
(inertia 1.6667e-3 kg m² about the long axis, 8.4167e-2 about the transverse ones), along the edges of a
unit cube, joined by six revolute joints and closed to the ground at both ends:

=====  ============  ====  ===============
joint  point (m)     axis  connects
=====  ============  ====  ===============
1      (0, 0, 0)     y     ground – rod 1
2      (1, 0, 0)     z     rod 1 – rod 2
3      (1, −1, 0)    x     rod 2 – rod 3
4      (1, −1, 1)    y     rod 3 – rod 4
5      (0, −1, 1)    z     rod 4 – rod 5
6      (0, 0, 1)     x     rod 5 – ground
=====  ============  ====  ===============

Gravity 9.81 along −y.  Grübler's count gives 0 degrees of freedom; the special axes give 1: one closure
equation is redundant *everywhere*, which the rank-revealing MCS, RCS and UCS must find by themselves.

Natural coordinates: the moving joint points ``P2…P5`` and axes ``u2…u5`` (24 coordinates); each rod is a
body on its two joint points and two joint axes (a revolute joint = a shared point and a shared unit
vector), 24 constraints of rank 23.  The reference configuration is the benchmark's initial one (the cube);
the default equilibrium guess is near the stable equilibrium, where the loop hangs as a planar hexagon in
x = 0 (independent closed form in ``tests/closed_forms_mbs.py``: eigenvalues ±1.24130 i).
Outputs: ``P3_x, P3_y, P3_z`` (the benchmark's output point) and the angle ``theta1`` of joint 1.
"""

from __future__ import annotations

import math

import numpy as np

from .. import Parameter
from ..multibody import Spatial

NAME = "bricard"
DESCRIPTION = "Bricard's overconstrained 6R loop (MBS benchmark A04): 1 DOF, Grübler count 0"
STRUCTURE: dict = {}
PARAMETERS = (
    Parameter("m", 1.0, "rod mass [kg]", lower=0.0, positive=True),
    Parameter("g", 9.81, "gravity along -y [m/s^2]"),
)

_POINTS = [(0, 0, 0), (1, 0, 0), (1, -1, 0), (1, -1, 1), (0, -1, 1), (0, 0, 1)]
_AXES = [(0, 1, 0), (0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 0)]


def _rotation(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def configuration(phi: float) -> tuple[list, list]:
    """Joint points and axes with joints 1, 3, 5 turned by ``phi`` and 2, 4, 6 by ψ, the small root of the
    loop's closure (1 + sin φ)(1 + sin ψ) = 1 (consistent: Φ = 0), for φ in (−π/6, 7π/6)."""
    psi = math.asin(1.0 / (1.0 + math.sin(phi)) - 1.0)
    R, t = np.eye(3), np.zeros(3)
    points, axes = [np.array(_POINTS[0], dtype=float)], [np.array(_AXES[0], dtype=float)]
    for i in range(5):  # the chain from the ground at joint 1: link i turned by joints 1..i+1
        angle = phi if i % 2 == 0 else psi
        Ri = _rotation(_AXES[i], angle)
        t = R @ (np.array(_POINTS[i]) - Ri @ np.array(_POINTS[i])) + t
        R = R @ Ri
        points.append(R @ np.array(_POINTS[i + 1], dtype=float) + t)
        axes.append(R @ np.array(_AXES[i + 1], dtype=float))
    return points, axes


#: The default guess: φ = 1.4 rad, near the stable equilibrium (φ = π/2, ψ = −π/6: a hexagon in x = 0).
PHI_GUESS = 1.4


def _inertia(axis: int, m):
    long, transverse = m * (0.1**2 + 0.1**2) / 12, m * (1.0**2 + 0.1**2) / 12
    return [[long if i == j == axis else (transverse if i == j else 0.0) for j in range(3)] for i in range(3)]


def model() -> Spatial:
    """The builder of Bricard's mechanism (unbuilt)."""
    b = Spatial(NAME)
    m, g = b.parameters(PARAMETERS)
    gp, gu = configuration(PHI_GUESS)
    P, u = [], []
    for i, (pt, ax) in enumerate(zip(_POINTS, _AXES), start=1):
        ground = i in (1, 6)
        P.append(b.ground(f"P{i}", pt) if ground else b.point(f"P{i}", pt, guess=gp[i - 1]))
        u.append(b.ground_vector(f"u{i}", ax) if ground else b.vector(f"u{i}", ax, guess=gu[i - 1]))
    for i in range(5):
        d = np.subtract(_POINTS[i + 1], _POINTS[i])
        b.body(f"rod{i + 1}", [P[i], P[i + 1], u[i], u[i + 1]], mass=m,
               com=tuple((np.add(_POINTS[i], _POINTS[i + 1]) / 2).tolist()), inertia=_inertia(int(np.argmax(np.abs(d))), m))
    b.revolute("joint1", P[0], u[0], "ground", "rod1")
    for i in range(1, 5):
        b.revolute(f"joint{i + 1}", P[i], u[i], f"rod{i}", f"rod{i + 1}")
    b.revolute("joint6", P[5], u[5], "ground", "rod5")
    b.gravity((0, -g, 0))
    for k, axis in enumerate("xyz"):
        b.output(f"P3_{axis}", b.position(P[2])[k])
    b.output("theta1", b.angle("joint1"))
    return b


def build(**params: float):
    """Build Bricard's mechanism with parameter values ``params`` (see ``PARAMETERS``)."""
    return model().build(**params)
