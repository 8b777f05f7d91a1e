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

from dataclasses import dataclass

import casadi as ca

from ..errors import ModelError
from .beam import ffr_element, node_position
from .bodies import Body, perp
from .builder import Builder

__all__ = ["Beam", "BeamNode", "Planar", "planar"]


@dataclass(frozen=True)
class BeamNode:
    """Node ``k`` of a flexible beam (0 at its frame's origin): an end of :meth:`Planar.pin`, a point for
    :meth:`Planar.node_position` (springs, forces, outputs)."""

    beam: str
    k: int


@dataclass(frozen=True)
class Beam:
    """A planar flexible beam body (:meth:`Planar.beam`): its name and number of elements; the coordinates
    are ``{name}_x``, ``{name}_y``, ``{name}_th`` (its frame) and ``{name}_u{k}``, ``{name}_v{k}``,
    ``{name}_phi{k}`` (node k's elastic displacements and rotation in the frame)."""

    name: str
    elements: int

    def node(self, k: int) -> BeamNode:
        """Node k, 0 ≤ k ≤ elements (negative k counts from the tip, as in Python)."""
        if isinstance(k, bool) or not isinstance(k, int):
            raise ModelError(f"beam {self.name!r}: expected an integer node number, received {k!r}")
        kk = k + self.elements + 1 if k < 0 else k
        if not 0 <= kk <= self.elements:
            raise ModelError(f"beam {self.name!r}: node {k} outside 0..{self.elements}")
        return BeamNode(self.name, kk)

    @property
    def tip(self) -> BeamNode:
        return BeamNode(self.name, self.elements)


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


class Planar(Builder):
    """A planar mechanism under construction (x–y plane; angles counter-clockwise).

    Parameters
    ----------
    name : str
        The mechanism's name (an identifier).
    derivatives : {"elements", "graph"}
        Element assembly (default) or one global graph (:class:`~linexport.multibody.builder.Builder`).
    """

    def __init__(self, name: str, *, derivatives: str = "elements"):
        super().__init__(name, 2, derivatives=derivatives)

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

    # ---------------------------------------------------------------- flexible beams
    def beam(self, name: str, start, end, *, elements: int, mass_per_length, EA, EI, damping=0.0) -> Beam:
        r"""A flexible beam from ``start`` to ``end`` (its undeformed reference axis), of ``elements``
        Euler–Bernoulli elements in a floating frame of reference (:mod:`.beam`, the paper's flexible
        pendulum formulation, Section 4.2).

        Its frame (x, y, θ) sits at ``start`` along the beam, and q_f = 0 at node 0 (three constraint rows,
        the body's own) makes it a tangent frame.  Join it with :meth:`pin` at its nodes; gravity acts on its
        consistent mass.  ``mass_per_length`` (ρA), ``EA``, ``EI`` and ``damping`` (β, a stiffness-
        proportional damping of the elastic coordinates [s]) are numbers or parameter expressions.
        """
        self._new_name(name, "body")
        if isinstance(elements, bool) or not isinstance(elements, int) or elements < 1:
            raise ModelError(f"beam {name!r}: elements must be a positive integer, received {elements!r}")
        a, b = self._vector3(start, f"beam {name!r} start"), self._vector3(end, f"beam {name!r} end")
        d = b - a
        length = ca.norm_2(d)
        if self._scalar_value(length) <= 0:
            raise ModelError(f"beam {name!r}: its start and end coincide")
        props = {}
        for key, value in (("mass_per_length", mass_per_length), ("EA", EA), ("EI", EI), ("damping", damping)):
            props[key] = ca.SX(value)
            v = self._scalar_value(props[key])
            if v < 0 or (key != "damping" and v <= 0):
                raise ModelError(f"beam {name!r}: {key} must be {'non-negative' if key == 'damping' else 'positive'}, "
                                 f"received {v}")
        first = len(self._coord_names)
        for suffix, ref in (("x", a[0]), ("y", a[1]), ("th", ca.atan2(d[1], d[0]))):
            self._new_name(f"{name}_{suffix}", "coordinate")
            self._scalar(f"{name}_{suffix}", ref)
        for k in range(elements + 1):
            for suffix in ("u", "v", "phi"):
                self._new_name(f"{name}_{suffix}{k}", "coordinate")
                self._scalar(f"{name}_{suffix}{k}", 0.0)
        self._beams[name] = {"first": first, "elements": elements, "length": length, **props}
        self._constraints.append((f"body {name}", lambda qs, o=first: [qs[o + 3], qs[o + 4], qs[o + 5]]))
        return Beam(name, elements)

    def _beam_of(self, node) -> dict:
        if not isinstance(node, BeamNode) or node.beam not in self._beams:
            raise ModelError(f"expected a node of a beam of this mechanism, received {node!r}")
        return self._beams[node.beam]

    def node_position(self, node: BeamNode) -> ca.SX:
        """The deformed position of a beam node, R + A(θ)((k l_e + u_k), v_k), as an expression of q."""
        rec = self._beam_of(node)
        qs, _ = self._symbols()
        o, n_e = rec["first"], rec["elements"]
        nk = o + 3 + 3 * node.k
        return node_position(ca.vertcat(qs[o], qs[o + 1]), qs[o + 2], ca.vertcat(qs[nk], qs[nk + 1]),
                             rec["length"] * node.k / n_e)

    def _end(self, x, what: str):
        """Position and angle (None for a point of a rigid body) of a pin's end: a point or a beam node."""
        qs, _ = self._symbols()
        if isinstance(x, BeamNode):
            rec = self._beam_of(x)
            o = rec["first"]
            return self.node_position(x), qs[o + 2] + qs[o + 5 + 3 * x.k], x.beam
        P = self._get(x, what)
        if P.kind != "point":
            raise ModelError(f"{what}: expected a point or a beam node, received vector {P.name!r}")
        return self._value(P.name, qs), (ca.SX(0.0) if P.ground else None), P.name

    def pin(self, name: str, a, b) -> None:
        """A revolute joint holding two ends together — points (ground or moving) or beam nodes
        (``beam.node(k)``): b − a = 0, two rows whose multipliers give the reaction (:meth:`reaction`).
        Between beam nodes and the ground its angle (b's node rotation θ + φ_k relative to a's) serves
        :meth:`torque` and :meth:`torsion_spring`."""
        self._new_name(name, "joint")
        ra, angle_a, own_a = self._end(a, f"pin {name!r}")
        rb, angle_b, own_b = self._end(b, f"pin {name!r}")
        angle = angle_b - angle_a if angle_a is not None and angle_b is not None else None
        self._joints[name] = {"kind": "pin", "owners": (own_a, own_b), "angle": angle}
        ends = (a, b)

        def rows(qs, ends=ends):
            pa, pb = self._end(ends[0], f"pin {name!r}")[0], self._end(ends[1], f"pin {name!r}")[0]
            return [pb - pa]

        self._owned(name, rows, 2)

    def _beam_elements(self, p) -> list:
        """(element function, index rows, data rows) of each beam: its n elements, element j on the frame
        and its nodes j, j + 1 (:func:`.beam.ffr_element`)."""
        out, made = [], {}
        g = (0.0, 0.0) if self._gravity is None else (self._gravity[0], self._gravity[1])
        for rec in self._beams.values():
            n_e, o = rec["elements"], rec["first"]
            props = (rec["mass_per_length"], rec["EA"], rec["EI"], rec["length"] / n_e, rec["damping"])
            key = tuple(str(x) for x in props)  # beams alike share one element function (a truss's members)
            if key not in made:
                made[key] = ffr_element(p, *props[:4], g, props[4])
            fun = made[key]
            rows = [[o, o + 1, o + 2, *range(o + 3 + 3 * j, o + 9 + 3 * j)] for j in range(n_e)]
            out.append((fun, rows, [float(j) for j in range(n_e)]))
        return out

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
        if about in self._joints and self._joints[about]["kind"] == "pin":
            if self._joints[about]["angle"] is None:
                raise ModelError(f"angle: pin {about!r} joins a point of a rigid body; its angle is defined between "
                                 "beam nodes and the ground")
            return self._joints[about]["angle"]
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


def planar(name: str, *, derivatives: str = "elements") -> Planar:
    """A new :class:`Planar` builder (the lower-case factory); ``derivatives`` as there."""
    return Planar(name, derivatives=derivatives)
