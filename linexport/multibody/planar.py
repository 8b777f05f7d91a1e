r"""Planar mechanisms in natural coordinates: points, rigid bodies on them, joints, forces, sensors.

Example — the paper's one-loop four-bar (Section 4.1)::

    from linexport import multibody as mb
    b = mb.Planar("fourbar1")
    l = b.parameter("l", 1.0, "rod length [m]", positive=True)
    A0, A1 = b.ground("A0", (0, 0)), b.ground("A1", (l, 0))
    B0, B1 = b.point("B0", (0, l)), b.point("B1", (l, l))
    for name, (p, q) in {"crank0": (A0, B0), "crank1": (A1, B1), "coupler": (B0, B1)}.items():
        b.rod(name, p, q, mass=1.0)
    b.gravity((0, -9.81))
    mech = b.build()

A shared point is a revolute joint; :meth:`Planar.revolute` names it (for
torques, springs and angle sensors).  Coordinates are the points' ``P_x``,
``P_y`` and the scalar coordinates that joints and :meth:`Planar.angle_coordinate`
add.
"""

from __future__ import annotations

import casadi as ca

from ..errors import ModelError
from .bodies import Body, perp
from .builder import Builder

__all__ = ["Planar", "planar"]


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


class Planar(Builder):
    """A planar mechanism under construction (x–y plane; angles counter-clockwise).

    Parameters
    ----------
    name : str
        The mechanism's name (an identifier).
    """

    def __init__(self, name: str):
        super().__init__(name, 2)

    def revolute(self, name: str, point, a, b) -> None:
        """Name the revolute joint of bodies ``a`` (or ``"ground"``) and ``b`` at a point they share."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        P = self._get(point, f"joint {name!r}")
        for body in (A, B):
            if body is None:
                if not P.ground:
                    raise ModelError(f"joint {name!r}: point {P.name!r} is not a ground point")
            elif P.name not in body.elements:
                raise ModelError(f"joint {name!r}: point {P.name!r} is not a point of body {body.name!r} "
                                 f"(its points: {', '.join(body.elements)})")
        self._joints[name] = {"kind": "revolute", "bodies": (A, B), "point": P.name}

    def angle_coordinate(self, name: str, a, b, *, guess: float | None = None) -> None:
        """A coordinate ``name`` for the angle of the line from point ``a`` to point ``b`` (from the x axis),
        with the constraint (b − a) × (cos θ, sin θ) = 0, regular at every angle (as the paper's φ).

        This is how joint angles become states: the natural coordinates are the points' positions, and an
        angle is a coordinate only once declared here.  MCS's automatic choice keeps the coordinates
        declared last independent where it can, so an angle declared after its points is usually chosen;
        to make sure, name the angles in the method's options,
        ``lx.linearize(mech, op, "mcs", independent=("th1", "th2"))`` (CLI: ``-O independent=th1,th2``,
        see :class:`linexport.MCSOptions`).  ``guess`` starts the equilibrium search (default: the
        reference angle).
        """
        self._new_name(name, "coordinate")
        A, B = self._get(a, f"angle {name!r}"), self._get(b, f"angle {name!r}")
        d_ref = self._ref[B.name] - self._ref[A.name]
        idx = self._scalar(name, ca.atan2(d_ref[1], d_ref[0]), guess)

        def rows(qs):
            d = self._value(B.name, qs) - self._value(A.name, qs)
            th = qs[idx]
            return [d[0] * ca.sin(th) - d[1] * ca.cos(th)]

        self._owned(name, rows, 1)
        self._joints[name] = {"kind": "angle", "points": (A.name, B.name), "coordinate": idx}

    def _direction(self, body: Body | None, qs, ref: bool = False):
        if body is None:
            return ca.SX(ca.DM([1.0, 0.0]))
        es = self._basis_ref(body) if ref else self._basis_now(body, qs)
        if not es:
            raise ModelError(f"angle of body {body.name!r}: a point mass has no orientation")
        return es[0]

    def angle(self, about: str) -> ca.SX:
        """The angle of a joint (b relative to a, counter-clockwise, its reference value at the reference
        configuration), of a body (from the ground), or a scalar coordinate, as an expression of q."""
        qs, _ = self._symbols()
        if about in self._scalars:
            return qs[self._scalars[about]]
        if about in self._joints and self._joints[about]["kind"] in ("revolute", "fixed"):
            A, B = self._joints[about]["bodies"]
        elif about in self._bodies:
            A, B = None, self._bodies[about]
        else:
            raise ModelError(f"angle: {about!r} is not a revolute joint, body or scalar coordinate")
        ea0, eb0 = self._direction(A, qs, True), self._direction(B, qs, True)
        ref = ca.atan2(_cross(ea0, eb0), ca.dot(ea0, eb0))  # the ground's direction is (1, 0)
        ea, eb = self._direction(A, qs), self._direction(B, qs)
        turned = ca.cos(ref) * ea + ca.sin(ref) * perp(ea)  # a's direction turned by the reference angle
        return ref + ca.atan2(_cross(turned, eb), ca.dot(turned, eb))


def planar(name: str) -> Planar:
    """A new :class:`Planar` builder (the lower-case factory)."""
    return Planar(name)
