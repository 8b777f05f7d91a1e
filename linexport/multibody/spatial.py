r"""Spatial mechanisms in natural coordinates: points, unit vectors, rigid bodies, joints, forces, sensors.

A spatial body is described by points and unit vectors spanning three
directions (e.g. two points and two vectors); joints are shared elements or
a few scalar equations, in the natural-coordinate forms of García de Jalón &
Bayo (1994, ch. 3):

==============  =======================================  ===========
joint           how                                      equations
==============  =======================================  ===========
spherical       a shared point                           —
revolute        a shared point and a shared unit vector  —
universal       a shared point, u_a · v_b = const        1
cylindrical     shared axis vector u, r_Q − r_P = (z+z₀)u  3 (+ z)
prismatic       b expressed in a's basis plus z·axis     3 per element (+ z)
fixed           b expressed in a's basis                 3 per element
==============  =======================================  ===========

A frame turning at a constant rate (:meth:`Spatial.rotating_frame`) turns a
steady rotation — the flyball governor's — into a static equilibrium of the
model, a *relative* equilibrium that linexport linearizes like any other.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from ..errors import ModelError
from .bodies import Body, Element
from .builder import Builder, Real

__all__ = ["Spatial", "spatial"]


class Spatial(Builder):
    """A spatial mechanism under construction.

    Parameters
    ----------
    name : str
        The mechanism's name (an identifier).
    derivatives : {"elements", "graph"}
        Element assembly (default) or one global graph (:class:`~linexport.multibody.builder.Builder`).
    """

    def __init__(self, name: str, *, derivatives: str = "elements"):
        super().__init__(name, 3, derivatives=derivatives)

    def vector(self, name: str, at: Sequence[Real], *, guess: Sequence[float] | None = None) -> Element:
        """A moving unit vector, ``at`` in the reference configuration (coordinates ``name_x, _y, _z``)."""
        self._unit(name, at)
        return self._element(name, "vector", at, guess, False)

    def ground_vector(self, name: str, at: Sequence[Real]) -> Element:
        """A unit vector fixed to the ground."""
        self._unit(name, at)
        return self._element(name, "vector", at, None, True)

    def _unit(self, name: str, at) -> None:
        norm = self._scalar_value(ca.norm_2(self._vector3(at, f"vector {name!r}")))
        if abs(norm - 1.0) > 1e-9:
            raise ModelError(f"vector {name!r}: expected a unit vector, received one of length {norm:.6g}")

    def _check_shared(self, name: str, bodies, elements) -> None:
        for body in bodies:
            for el in elements:
                if body is None:
                    if not el.ground:
                        raise ModelError(f"joint {name!r}: {el.kind} {el.name!r} is not fixed to the ground")
                elif el.name not in body.elements:
                    raise ModelError(f"joint {name!r}: {el.kind} {el.name!r} is not an element of body "
                                     f"{body.name!r} (its elements: {', '.join(body.elements)})")

    def spherical(self, name: str, point, a, b) -> None:
        """Name the spherical joint of bodies ``a`` and ``b`` at a point they share."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        P = self._get(point, f"joint {name!r}")
        self._check_shared(name, (A, B), (P,))
        self._joints[name] = {"kind": "spherical", "bodies": (A, B), "point": P.name}

    def revolute(self, name: str, point, axis, a, b) -> None:
        """Name the revolute joint of bodies ``a`` and ``b``: a shared point and a shared unit vector (the axis)."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        P, U = self._get(point, f"joint {name!r}"), self._get(axis, f"joint {name!r}")
        if U.kind != "vector":
            raise ModelError(f"joint {name!r}: the axis must be a unit vector, received point {U.name!r}")
        self._check_shared(name, (A, B), (P, U))
        self._joints[name] = {"kind": "revolute", "bodies": (A, B), "point": P.name, "axis": U.name}

    def universal(self, name: str, point, u, v, a, b) -> None:
        """A universal joint: a shared point, and a vector ``u`` of ``a`` kept at its reference angle
        (normally 90°) to a vector ``v`` of ``b``: u·v = (u·v)₀."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        P, U, V = (self._get(e, f"joint {name!r}") for e in (point, u, v))
        self._check_shared(name, (A, B), (P,))
        self._check_shared(name, (A,), (U,))
        self._check_shared(name, (B,), (V,))
        dot0 = ca.dot(self._ref[U.name], self._ref[V.name])
        if abs(self._scalar_value(dot0)) > 1 - 1e-6:
            raise ModelError(f"joint {name!r}: the universal joint's vectors {U.name!r} and {V.name!r} are parallel "
                             "in the reference configuration; they must be at an angle (normally 90°)")
        self._joints[name] = {"kind": "universal", "bodies": (A, B)}
        self._owned(name, lambda qs: [ca.dot(self._value(U.name, qs), self._value(V.name, qs)) - dot0], 1)

    def cylindrical(self, name: str, p, q, axis, a, b, *, guess: float = 0.0) -> None:
        """A cylindrical joint: ``a`` and ``b`` share the unit vector ``axis``; point ``q`` of ``b`` stays on
        the axis line through point ``p`` of ``a``, at the slide coordinate ``name`` (0 at the reference)."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        P, Q, U = (self._get(e, f"joint {name!r}") for e in (p, q, axis))
        self._check_shared(name, (A, B), (U,))
        self._check_shared(name, (A,), (P,))
        self._check_shared(name, (B,), (Q,))
        z0 = ca.dot(self._ref[Q.name] - self._ref[P.name], self._ref[U.name])
        idx = self._scalar(name, 0.0, guess)
        self._joints[name] = {"kind": "cylindrical", "bodies": (A, B), "coordinate": idx}
        self._owned(name, lambda qs: [self._value(Q.name, qs) - self._value(P.name, qs)
                                      - (z0 + qs[idx]) * self._value(U.name, qs)], 3)

    def body_torque(self, body, value: Sequence[Real]) -> None:
        r"""A torque vector τ (global axes; numbers, parameters, inputs or expressions) on a body.

        Its virtual work τ·δθ with the rotation δθ = ½ Σ_k e*_k × δe_k of the body's basis (e*_k the
        reciprocal basis, the columns of X⁻ᵀ; exact for every rigid motion, as Σ e*_k × (δθ × e_k) = 2δθ)
        gives the generalized forces ½ τ × e*_k on the basis directions e_k.
        """
        b = self._body(body, "body_torque")
        if b is None or len(b.basis) < 3:
            raise ModelError(f"body_torque: {'the ground' if b is None else f'body {b.name!r}'} has no full basis "
                             "(a point mass or slender rod) to carry a torque")
        tau = self._vector3(value, "torque")
        qs, _ = self._symbols()
        es = self._basis_now(b, qs)
        dual = ca.inv(ca.horzcat(*es)).T
        self._forces += [(e, 0.5 * ca.cross(tau, dual[:, k]), tau) for k, e in enumerate(es)]

    def rotating_frame(self, rate: Real, axis: Sequence[Real] = (0.0, 0.0, 1.0)) -> None:
        r"""Describe the mechanism in a frame turning at the constant ``rate`` Ω about ``axis`` through the
        origin: adds the Coriolis and centrifugal forces −M(2Wq̇ + W²q), W = Ω[axis]× on every point and
        vector.  The ground (and gravity, which must be parallel to the axis) turns with the frame."""
        a = self._vector3(axis, "rotation axis")
        self._rotation = (ca.SX(rate), a / ca.norm_2(a))

    def _perpendicular(self, body: Body | None, u0, u, qs, ref: bool) -> ca.SX:
        """The body's direction (ground: a global axis) farthest from parallel to the axis at the reference
        (u0), now (or at the reference, ``ref``), projected normal to the axis u."""
        axes = [ca.SX(ca.DM.eye(3)[:, k]) for k in range(3)]
        es0 = axes if body is None else self._basis_ref(body)
        es = es0 if (ref or body is None) else self._basis_now(body, qs)
        un = self._numeric(u0).reshape(-1)

        def off_axis(e0):
            ev = self._numeric(e0).reshape(-1)
            return float(ev @ ev - (ev @ un) ** 2) / max(float(ev @ ev), 1e-300)

        e = es[max(range(len(es0)), key=lambda k: off_axis(es0[k]))]
        return e - ca.dot(e, u) * u

    def angle(self, about: str) -> ca.SX:
        """The rotation angle of a revolute joint (b relative to a, right-handed about its axis, its value
        in the reference configuration at the reference), or a scalar coordinate."""
        qs, _ = self._symbols()
        if about in self._scalars:
            return qs[self._scalars[about]]
        if about not in self._joints or self._joints[about]["kind"] != "revolute":
            raise ModelError(f"angle: {about!r} is not a revolute joint or scalar coordinate")
        j = self._joints[about]
        A, B = j["bodies"]
        u0, u = self._ref[j["axis"]], self._value(j["axis"], qs)
        wa0, wb0 = (self._perpendicular(X, u0, u0, qs, True) for X in (A, B))
        ref = ca.atan2(ca.dot(u0, ca.cross(wa0, wb0)), ca.dot(wa0, wb0))
        wa, wb = (self._perpendicular(X, u0, u, qs, False) for X in (A, B))
        turned = ca.cos(ref) * wa + ca.sin(ref) * ca.cross(u, wa)
        return ref + ca.atan2(ca.dot(u, ca.cross(turned, wb)), ca.dot(turned, wb))


def spatial(name: str, *, derivatives: str = "elements") -> Spatial:
    """A new :class:`Spatial` builder (the lower-case factory); ``derivatives`` as there."""
    return Spatial(name, derivatives=derivatives)
