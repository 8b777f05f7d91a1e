r"""A planar lattice boom of flexible members pinned at its nodes, built with :mod:`linexport.multibody`.

A cantilevered lattice girder of ``bays`` × ``rows`` square cells of side ``a``: nodes (i, j) at
(i a, j a), i = 0 … bays, j = 0 … rows; horizontal members (i, j)–(i+1, j), verticals (i, j)–(i, j+1)
(i ≥ 1) and diagonals (i, j)–(i+1, j+1); every node of station 0 is pinned to the ground, so every cell
closes a loop.  Each member is a flexible beam (:meth:`Planar.beam`: floating frame of reference,
``elements`` Euler–Bernoulli elements, a solid circular steel section of radius ``r``) pinned to the other
members at its end nodes — a truss whose members also bend, the model of lattice crane booms and towers
whose member modes mix with the global ones.  With ``rows`` = 1 it is a Pratt boom of two chords.

Coordinates: per member 3 (its frame) + 3 (elements + 1) (its nodes), members = bays (3 rows + 1);
constraints: 3 per member (its tangent frame) and 2 per pin (the members meeting at a node, less one, or
each of them at station 0).  At bays = 50, rows = 10, elements = 20: 1550 members, n = 102,300 — a 50 m ×
10 m girder sagging 0.5 % of its span under its own weight.  Input ``F``: a vertical force at the tip's top
node; outputs ``tip_y``, that node's vertical position, and ``tip_v``, the elastic deflection of the
last top member's tip in its frame.
"""

from __future__ import annotations

import math

import numpy as np

from .. import Parameter
from ..errors import ParameterError
from ..multibody import Planar

NAME = "truss_boom"
DESCRIPTION = "planar lattice boom of flexible beams pinned at its nodes (many closed loops)"
STRUCTURE = {"bays": (int, 4, "cells along the boom, 1..1000"),
             "rows": (int, 1, "cells across the boom, 1..100 (members: bays (3 rows + 1))"),
             "elements": (int, 2, "beam elements per member, 1..200 (n = members (3 elements + 6))")}
PARAMETERS = (
    Parameter("a", 1.0, "cell side [m]", lower=0.0, positive=True),
    Parameter("r", 0.05, "radius of the members' solid circular section [m]", lower=0.0, positive=True),
    Parameter("E", 210e9, "Young's modulus [N/m^2]", lower=0.0, positive=True),
    Parameter("rho", 7850.0, "density [kg/m^3]", lower=0.0, positive=True),
    Parameter("g", 9.81, "gravity along -y [m/s^2]"),
)


def model(bays: int = 4, rows: int = 1, elements: int = 2) -> Planar:
    """The boom's builder (unbuilt, for users who extend it)."""
    for key, value, top in (("bays", bays, 1000), ("rows", rows, 100), ("elements", elements, 200)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= top:
            raise ParameterError(f"truss boom: {key} must be an integer in 1..{top}, received {value!r}")
    bays, rows, elements = int(bays), int(rows), int(elements)
    b = Planar(NAME)
    a, r, E, rho, g = b.parameters(PARAMETERS)
    area = math.pi * r**2
    props = dict(elements=elements, mass_per_length=rho * area, EA=E * area, EI=E * math.pi * r**4 / 4)
    ends: dict[tuple[int, int], list] = {}  # truss node -> the member ends that meet there

    def member(name, i0, j0, i1, j1):
        beam = b.beam(name, (i0 * a, j0 * a), (i1 * a, j1 * a), **props)
        ends.setdefault((i0, j0), []).append(beam.node(0))
        ends.setdefault((i1, j1), []).append(beam.tip)

    for i in range(bays):
        for j in range(rows + 1):
            member(f"h{i}_{j}", i, j, i + 1, j)
        for j in range(rows):
            member(f"d{i}_{j}", i, j, i + 1, j + 1)
            member(f"v{i + 1}_{j}", i + 1, j, i + 1, j + 1)
    for j in range(rows + 1):
        b.ground(f"G{j}", (0, j * a))
    for (i, j), at in ends.items():
        first = f"G{j}" if i == 0 else at[0]  # station 0: every member end to its ground point
        for k, end in enumerate(at if i == 0 else at[1:]):
            b.pin(f"pin{i}_{j}_{k}", first, end)
    b.gravity((0, -g))
    tip = ends[(bays, rows)][0]  # the tip of the last top member
    b.force(b.node_position(tip), (0, b.input("F")))
    b.output("tip_y", b.node_position(tip)[1])
    b.output("tip_v", b.coordinate(f"h{bays - 1}_{rows}_v{elements}"))
    return b


def build(bays: int = 4, rows: int = 1, elements: int = 2, **params: float):
    """Build the boom of ``bays`` × ``rows`` cells with ``elements`` beam elements per member."""
    return model(bays, rows, elements).build(**params)
