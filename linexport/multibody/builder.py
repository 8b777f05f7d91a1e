r"""The multibody builder: a mutable description that produces an immutable :class:`linexport.Mechanism`.

:class:`Planar` and :class:`Spatial` (modules :mod:`.planar`, :mod:`.spatial`)
share this base, which keeps the coordinates, parameters, inputs, bodies,
constraints, forces and outputs, and assembles them in :meth:`Builder.build`
into the ``M``, ``f``, ``Φ`` of Eq. 1 of the paper (natural coordinates, see
:mod:`.bodies`).  Every name the user gives becomes the name of a coordinate
(``B0_x``), input, output or parameter of the mechanism, so state-space
signals, ``.mat`` fields and FMU variables read as the user wrote them.

Sign convention (that of :func:`linexport.mechanism`): M q̈ + Φ_qᵀλ = f.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ModelError
from ..model import Mechanism, Parameter, mechanism
from .bodies import Body, Element, basis_choice, check_inertia, perp, second_moment

__all__ = ["Builder"]

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
Real = Any  # a float or a CasADi expression of the builder's parameters and inputs


class Builder:
    """Base of :class:`~linexport.multibody.Planar` and :class:`~linexport.multibody.Spatial`.

    Parameters
    ----------
    name : str
        The mechanism's name (an identifier: it becomes file and C names on export).
    dim : int
        2 (planar) or 3 (spatial).
    derivatives : {"elements", "graph"}
        How :meth:`build` makes the mechanism: ``"elements"`` (default) as element groups of
        :mod:`linexport.assembly` (:mod:`.elements`: sparsity and derivatives by construction, linear cost in
        the size; a rotating frame falls back to the graph), ``"graph"`` as one global SX graph.
    """

    _AXES = "xyz"

    def __init__(self, name: str, dim: int, *, derivatives: str = "elements"):
        if not isinstance(name, str) or not _IDENT.match(name):
            raise ModelError(f"mechanism name: expected an identifier (letters, digits, _), received {name!r}")
        if derivatives not in ("elements", "graph"):
            raise ModelError(f"mechanism {name!r}: derivatives must be 'elements' or 'graph', received {derivatives!r}")
        self.name, self.dim, self.derivatives = name, dim, derivatives
        self._names: set[str] = set()
        self._elements: dict[str, Element] = {}
        self._ref: dict[str, ca.SX] = {}  # reference position / direction (may depend on parameters)
        self._offset: dict[str, int] = {}  # first coordinate of a moving element or scalar coordinate
        self._coord_names: list[str] = []
        self._coord_ref: list[Any] = []  # ("element", name, k) or a reference value (number or expression)
        self._coord_guess: dict[int, float] = {}  # guesses that differ from the reference
        self._scalars: dict[str, int] = {}  # scalar coordinates (angles, slides) by name
        self._params: list[tuple[Parameter, ca.SX]] = []
        self._inputs: list[tuple[str, ca.SX]] = []
        self._bodies: dict[str, Body] = {}
        self._joints: dict[str, dict] = {}
        self._constraints: list[tuple[str, Callable]] = []  # (owner, q -> SX rows), in declaration order
        # (position expression, force vector, what may hold a body: the force or torque given, None for a
        # spring's, whose ends are in its joint record)
        self._forces: list[tuple[ca.SX, ca.SX, ca.SX | None]] = []
        self._torques: list[tuple[ca.SX, ca.SX]] = []  # (angle expression, torque about it)
        self._outputs: dict[str, Any] = {}
        self._gravity: ca.SX | None = None
        self._reactions: dict[str, ca.SX] = {}  # per-joint multiplier placeholders
        self._normed: set[str] = set()  # unit vectors whose norm a body's constraints hold (per build)
        self._qs: list[ca.SX] = []  # one symbol per coordinate, made as coordinates are declared
        self._qds: list[ca.SX] = []
        self._rotation: tuple[ca.SX, ca.SX] | None = None  # (rate, unit axis) of a rotating frame
        self._beams: dict[str, Any] = {}  # flexible beam bodies (planar, :meth:`Planar.beam`)
        self.t = ca.SX.sym("t")
        """The time symbol, for driving constraints and time-dependent forces."""

    # ---------------------------------------------------------------- names, parameters, inputs
    def _new_name(self, name: str, what: str) -> str:
        if not isinstance(name, str) or not _IDENT.match(name):
            raise ModelError(f"{what} name: expected an identifier (letters, digits, _), received {name!r}")
        if name in self._names:
            raise ModelError(f"{what} {name!r}: the name is taken already (names of points, bodies, joints, "
                             "parameters, inputs and coordinates must be unique)")
        self._names.add(name)
        return name

    def parameter(self, name: str, default: float, description: str = "", *, lower: float = -math.inf,
                  upper: float = math.inf, positive: bool = False) -> ca.SX:
        """A symbolic parameter (one build serves every value, :meth:`Mechanism.with_parameters`).

        Returns the CasADi symbol, to be used in positions, masses, forces.
        """
        return self.parameters([Parameter(name, default, description, lower=lower, upper=upper,
                                          positive=positive)])[0]

    def parameters(self, specs) -> tuple[ca.SX, ...]:
        """Symbols for a sequence of :class:`linexport.Parameter` specs (a model's ``PARAMETERS``), with
        their defaults, descriptions and bounds as given."""
        out = []
        for spec in specs:
            if not isinstance(spec, Parameter):
                raise ModelError(f"parameters: expected linexport.Parameter specs, received {type(spec).__name__}")
            self._new_name(spec.name, "parameter")
            spec.check(spec.default)
            sym = ca.SX.sym(spec.name)
            self._params.append((spec, sym))
            out.append(sym)
        return tuple(out)

    def input(self, name: str) -> ca.SX:
        """A named input u (a force, torque or drive), returned as its CasADi symbol."""
        self._new_name(name, "input")
        sym = ca.SX.sym(name)
        self._inputs.append((name, sym))
        return sym

    # ---------------------------------------------------------------- elements
    def _vector3(self, value, what: str) -> ca.SX:
        try:
            v = ca.SX(ca.vertcat(*[ca.SX(x) if not isinstance(x, ca.SX) else x for x in value]))
        except (TypeError, NotImplementedError, RuntimeError):
            raise ModelError(f"{what}: expected {self.dim} numbers or parameter expressions, received {value!r}") \
                from None
        if v.numel() != self.dim:
            raise ModelError(f"{what}: expected {self.dim} components, received {v.numel()}")
        return v

    def _element(self, name: str, kind: str, at, guess, ground: bool) -> Element:
        self._new_name(name, kind)
        ref = self._vector3(at, f"{kind} {name!r}")
        el = Element(name, kind, ground)
        self._elements[name] = el
        self._ref[name] = ref
        if not ground:
            self._offset[name] = len(self._coord_names)
            g = None if guess is None else self._numbers(guess, f"{kind} {name!r} guess", self.dim)
            for k in range(self.dim):
                if g is not None:
                    self._coord_guess[len(self._coord_names)] = float(g[k])
                self._coord_names.append(f"{name}_{self._AXES[k]}")
                self._coord_ref.append(("element", name, k))
        return el

    def _numbers(self, value, what: str, size: int) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ModelError(f"{what}: expected {size} real numbers, received {value!r}") from None
        if arr.shape != (size,) or not np.all(np.isfinite(arr)):
            raise ModelError(f"{what}: expected {size} finite numbers, received {value!r}")
        return arr

    def ground(self, name: str, at: Sequence[Real]) -> Element:
        """A point fixed to the ground at ``at`` (numbers or parameter expressions)."""
        return self._element(name, "point", at, None, True)

    def point(self, name: str, at: Sequence[Real], *, guess: Sequence[float] | None = None) -> Element:
        """A moving point, at ``at`` in the reference configuration (which defines the bodies' shapes).

        Its coordinates are ``name_x``, ``name_y`` (, ``name_z``); ``guess`` (default: ``at`` at the default
        parameters) starts the equilibrium search.
        """
        return self._element(name, "point", at, guess, False)

    def _scalar(self, name: str, reference, guess: float | None = None) -> int:
        """A scalar coordinate (angle or slide) with its reference value and an optional guess."""
        idx = len(self._coord_names)
        self._coord_names.append(name)
        self._coord_ref.append(ca.SX(reference))
        if guess is not None:
            self._coord_guess[idx] = float(guess)
        self._scalars[name] = idx
        return idx

    def _get(self, el, what: str) -> Element:
        key = el.name if isinstance(el, Element) else el
        if key not in self._elements:
            raise ModelError(f"{what}: unknown point or vector {key!r}; known: {', '.join(self._elements) or '(none)'}")
        return self._elements[key]

    def _body(self, body, what: str) -> Body | None:
        """The body of that name; None for ``"ground"``."""
        key = body.name if isinstance(body, Body) else body
        if key == "ground":
            return None
        if key not in self._bodies:
            raise ModelError(f"{what}: unknown body {key!r}; known: ground, {', '.join(self._bodies) or '(none)'}")
        return self._bodies[key]

    # ---------------------------------------------------------------- bodies
    def _numeric(self, expr) -> np.ndarray:
        """An expression of the parameters at their defaults."""
        syms = [s for _, s in self._params]
        fun = ca.Function("v", syms, [ca.SX(expr)]) if syms else ca.Function("v", [], [ca.SX(expr)])
        return np.array(fun.call([spec.default for spec, _ in self._params])[0], dtype=float)

    def _scalar_value(self, expr) -> float:
        return float(self._numeric(expr).reshape(-1)[0])

    def body(self, name: str, points: Sequence, *, mass: Real, com: Sequence[Real] | None = None,
             inertia: Real = 0.0) -> Body:
        """A rigid body on basic elements, with its mass, centre of mass and inertia.

        Parameters
        ----------
        name : str
            Body name.
        points : sequence of elements or names
            Its basic points (and, in space, unit vectors); the first is its origin.  Elements shared with
            another body are joints (a shared point: revolute in the plane, spherical in space).
        mass : float or expression
            Mass [kg], positive.
        com : sequence, optional
            Centre of mass in the reference configuration, global axes (default: the first point).
        inertia : float, 3×3 or expression
            Inertia about the centre of mass in global axes at the reference configuration: a scalar
            (about the normal) in the plane, a 3×3 tensor in space.
        """
        self._new_name(name, "body")
        if not points:
            raise ModelError(f"body {name!r}: expected at least one point, received none")
        els = [self._get(p, f"body {name!r}") for p in points]
        if els[0].kind != "point":
            raise ModelError(f"body {name!r}: its first element must be a point (the origin), received vector "
                             f"{els[0].name!r}")
        if len({e.name for e in els}) != len(els):
            raise ModelError(f"body {name!r}: an element is listed twice in {[e.name for e in els]}")
        com = self._ref[els[0].name] if com is None else self._vector3(com, f"body {name!r} com")
        if self.dim == 2:
            inertia = ca.SX(inertia)
            if inertia.numel() != 1:
                raise ModelError(f"body {name!r}: planar inertia is a scalar, received shape {inertia.shape}")
        else:
            inertia = ca.SX(inertia) if not isinstance(inertia, (list, tuple, np.ndarray)) else \
                ca.SX(ca.vertcat(*[ca.horzcat(*row) for row in inertia]))
            if inertia.numel() == 1:
                inertia = inertia * ca.SX.eye(3)
            if inertia.shape != (3, 3):
                raise ModelError(f"body {name!r}: inertia must be a 3×3 tensor, received shape {inertia.shape}")
        b = Body(name, tuple(e.name for e in els), ca.SX(mass), com, inertia)
        self._finish_body(b)
        return b

    def _finish_body(self, b: Body) -> None:
        check_inertia(b, self._scalar_value(b.mass), self._numeric(b.inertia), self.dim)
        origin = self._numeric(self._ref[b.elements[0]]).reshape(-1)
        cands = []
        for e in b.elements[1:]:
            v = self._numeric(self._ref[e]).reshape(-1)
            cands.append((e, v - origin if self._elements[e].kind == "point" else v))
        b.basis = basis_choice(b.name, origin, cands, self.dim)
        if not b.basis and float(np.max(np.abs(self._numeric(b.inertia)))) > 0:
            raise ModelError(f"body {b.name!r}: a body on one point is a point mass; it cannot have inertia "
                             f"(add a second point)")
        if self.dim == 3 and 0 < len(b.basis) < 3 and not b.slender:
            raise ModelError(f"body {b.name!r}: a spatial body with an inertia tensor needs 3 independent directions "
                             "(points and unit vectors); on two points only, use rod()")
        self._bodies[b.name] = b
        self._constraints.append((f"body {b.name}", lambda q, b=b: self._rigid(b, q)))

    def rod(self, name: str, a, b, *, mass: Real) -> Body:
        """A uniform slender rod between two points (inertia m L²/12 about its centre, none about its axis)."""
        A, B = self._get(a, f"rod {name!r}"), self._get(b, f"rod {name!r}")
        if A.kind != "point" or B.kind != "point":
            raise ModelError(f"rod {name!r}: expected two points, received {A.kind} {A.name!r} and {B.kind} {B.name!r}")
        self._new_name(name, "body")
        ra, rb = self._ref[A.name], self._ref[B.name]
        L2 = ca.sumsqr(rb - ra)
        if self._scalar_value(L2) <= 0:
            raise ModelError(f"rod {name!r}: its points {A.name!r} and {B.name!r} coincide")
        mass = ca.SX(mass)
        if self.dim == 2:
            inertia = mass * L2 / 12
        else:  # about the centre: m L²/12 (1 − a aᵀ)
            axis = (rb - ra) / ca.sqrt(L2)
            inertia = mass * L2 / 12 * (ca.SX.eye(3) - ca.mtimes(axis, axis.T))
        body = Body(name, (A.name, B.name), mass, (ra + rb) / 2, inertia, slender=True)
        self._finish_body(body)
        return body

    def point_mass(self, name: str, point, *, mass: Real) -> Body:
        """A point mass at a point (a body on one point)."""
        return self.body(name, [point], mass=mass)

    # ---------------------------------------------------------------- kinematics of the current state
    def position(self, el) -> ca.SX:
        """The position (or direction) of a point or vector, as an expression of q."""
        e = self._get(el, "position")
        return self._value(e.name, self._symbols()[0])

    def _symbols(self):
        """The coordinate and velocity symbols, one per coordinate declared so far (created on demand)."""
        while len(self._qs) < len(self._coord_names):
            i = len(self._qs)
            self._qs.append(ca.SX.sym(self._coord_names[i]))
            self._qds.append(ca.SX.sym(f"{self._coord_names[i]}_dot"))
        return self._qs, self._qds

    def _value(self, name: str, qs) -> ca.SX:
        if self._elements[name].ground:
            return self._ref[name]
        o = self._offset[name]
        return ca.vertcat(*qs[o : o + self.dim])

    def _velocity_of(self, expr) -> ca.SX:
        qs, qds = self._symbols()
        return ca.jtimes(expr, ca.vertcat(*qs), ca.vertcat(*qds)) if qs else ca.SX.zeros(expr.shape)

    def velocity(self, el) -> ca.SX:
        """The velocity of a point (or rate of a vector) as an expression of q and q̇."""
        return self._velocity_of(self.position(el))

    def distance(self, a, b) -> ca.SX:
        """The distance between two points."""
        return ca.norm_2(self.position(b) - self.position(a))

    def marker(self, body, local: Sequence[Real]) -> ca.SX:
        """A material point of a body given by its position in the *reference* configuration (global axes),
        as an expression of q: r₀ + X c (no new coordinates)."""
        b = self._body(body, "marker")
        at = self._vector3(local, "marker position")
        if b is None:
            return at
        qs, _ = self._symbols()
        return self._material(b, self._local(b, at), qs)

    def _basis_now(self, b: Body, qs) -> list:
        o = self._value(b.elements[0], qs)
        es = [self._value(e, qs) - (o if self._elements[e].kind == "point" else 0) for e in b.basis]
        if self.dim == 2 and es:
            es.append(perp(es[0]))
        return es

    def _basis_ref(self, b: Body) -> list:
        o = self._ref[b.elements[0]]
        es = [self._ref[e] - (o if self._elements[e].kind == "point" else 0) for e in b.basis]
        if self.dim == 2 and es:
            es.append(perp(es[0]))
        return es

    def _local(self, b: Body, x_ref, vector: bool = False) -> ca.SX:
        """Local coordinates c of a reference point (or direction) in body b's basis."""
        es = self._basis_ref(b)
        d = x_ref if vector else x_ref - self._ref[b.elements[0]]
        if not es:
            return ca.SX(0, 1)
        X = ca.horzcat(*es)
        if X.shape[1] == self.dim:
            return ca.solve(X, d)
        # a slender rod in space: the projection on its axis
        return ca.dot(d, es[0]) / ca.sumsqr(es[0])

    def _material(self, b: Body, c, qs, vector: bool = False) -> ca.SX:
        es = self._basis_now(b, qs)
        out = ca.SX.zeros(self.dim) if vector else self._value(b.elements[0], qs)
        for k, e in enumerate(es):
            out = out + c[k] * e
        return out

    # ---------------------------------------------------------------- constraints of bodies
    def _rigid(self, b: Body, qs) -> list:
        if b.welded is not None:
            return []  # its elements are expressed in another body's basis by that joint
        rows = []
        es, es0 = self._basis_now(b, qs), self._basis_ref(b)
        nbasis = len(b.basis)
        q = ca.vertcat(*qs)
        for k in range(nbasis):
            for l_ in range(k, nbasis):
                row = ca.dot(es[k], es[l_]) - ca.dot(es0[k], es0[l_])
                if not ca.depends_on(row, q):  # two ground elements give a constant row: left out
                    continue
                if k == l_ and self._elements[b.basis[k]].kind == "vector":
                    if b.basis[k] in self._normed:  # a shared unit vector (a revolute axis) is normed once
                        continue
                    self._normed.add(b.basis[k])
                rows.append(row)
        for e in b.elements[1:]:
            if e in b.basis:
                continue
            vec = self._elements[e].kind == "vector"
            c = self._local(b, self._ref[e], vector=vec)
            rows.append(self._value(e, qs) - self._material(b, c, qs, vector=vec))
        return rows

    def link(self, name: str, a, b, *, length: Real | None = None) -> None:
        """A massless rigid link: the distance of two points held at ``length`` (default: the reference
        distance) by |b − a|² − ℓ² = 0.  Its force on b is −2λ(b − a), so its tension (positive when it
        pulls the points together) is 2ℓλ = −2ℓ·``reaction(name)``."""
        self._new_name(name, "joint")
        A, B = self._get(a, f"link {name!r}"), self._get(b, f"link {name!r}")
        L2 = ca.sumsqr(self._ref[B.name] - self._ref[A.name]) if length is None else ca.SX(length) ** 2
        self._joints[name] = {"kind": "link", "points": (A.name, B.name)}
        self._owned(name, lambda qs: [ca.sumsqr(self._value(B.name, qs) - self._value(A.name, qs)) - L2], 1)

    def constraint(self, name: str, expr) -> None:
        """A further holonomic constraint expr(q, p, t) = 0, written with :meth:`position`, :meth:`distance`,
        the angle methods, the parameters and :attr:`t`."""
        self._new_name(name, "constraint")
        e = ca.SX(expr)
        self._constraints.append((f"constraint {name}", lambda q, e=e: [e]))

    # ---------------------------------------------------------------- forces
    def gravity(self, g: Sequence[Real]) -> None:
        """Uniform gravity g (a vector, e.g. (0, -9.81)) on every body's mass (once per mechanism)."""
        if self._gravity is not None:
            raise ModelError(f"mechanism {self.name!r}: gravity is set already (call gravity() once)")
        self._gravity = self._vector3(g, "gravity")

    def force(self, at, value: Sequence[Real]) -> None:
        """A force (global axes; numbers, parameters, inputs or expressions of q, q̇, t) at a point, or at a
        material point given as an expression from :meth:`marker`."""
        F = self._vector3(value, "force")
        r = self.position(at) if not isinstance(at, ca.SX) else at
        self._forces.append((r, F, F))

    def spring(self, name: str, a, b, *, k: Real = 0.0, l0: Real | None = None, c: Real = 0.0,
               law: Callable | None = None) -> None:
        """A spring-damper between two points (or markers): force k (ℓ − ℓ0) + c ℓ̇ along the line, pulling
        them together when stretched; ``law(length, rate)`` replaces it by a nonlinear tension.

        ``l0`` defaults to the length in the reference configuration.  The tension becomes the output
        ``{name}_tension`` if the caller adds it with :meth:`output` (``b.tension(name)``).
        """
        self._new_name(name, "spring")
        ra = a if isinstance(a, ca.SX) else self.position(a)
        rb = b if isinstance(b, ca.SX) else self.position(b)
        d = rb - ra
        L = ca.norm_2(d)
        if l0 is None:
            qs, _ = self._symbols()
            ref = ca.substitute(L, ca.vertcat(*qs), ca.vertcat(*self._reference_q()))
            l0 = ref
        rate = self._velocity_of(L)
        tension = law(L, rate) if law is not None else ca.SX(k) * (L - l0) + ca.SX(c) * rate
        self._joints[name] = {"kind": "spring", "tension": tension, "length": L, "ends": (ra, rb)}
        self._forces += [(rb, -tension * d / L, None), (ra, tension * d / L, None)]

    def tension(self, spring: str) -> ca.SX:
        """The tension of a spring-damper (positive when it pulls its points together)."""
        if spring not in self._joints or self._joints[spring]["kind"] != "spring":
            raise ModelError(f"tension: unknown spring {spring!r}")
        return self._joints[spring]["tension"]

    def _reference_q(self) -> list:
        """Each coordinate's reference value (elements: their reference positions; scalars: their guess or 0)."""
        return [self._ref[r[1]][r[2]] if isinstance(r, tuple) else r for r in self._coord_ref]

    # ---------------------------------------------------------------- outputs
    def output(self, name: str, expr) -> None:
        """A scalar output y = h(q, q̇, u, p, t, λ), e.g. ``b.position("B")[0]`` or ``b.reaction("slide")[0]``."""
        if not isinstance(name, str) or not _IDENT.match(name):
            raise ModelError(f"output name: expected an identifier, received {name!r}")
        if name in self._outputs:
            raise ModelError(f"output {name!r} exists already")
        e = ca.SX(expr)
        if e.numel() != 1:
            raise ModelError(f"output {name!r}: expected a scalar expression, received shape {e.shape}")
        self._outputs[name] = e

    def reaction(self, joint: str) -> ca.SX:
        """The constraint force a joint's equations exert on its second body (global axes, in the joint's
        point rows: −λ), as an expression of the multipliers (so only RCS linearizes it)."""
        if joint not in self._reactions:
            kinds = {k: v["kind"] for k, v in self._joints.items()}
            if joint in kinds and kinds[joint] in ("revolute", "spherical"):
                raise ModelError(f"reaction: joint {joint!r} is a shared point, whose reaction is internal to the "
                                 "natural coordinates (no multiplier); model it with two coincident points and "
                                 "b.coincide(...) to measure it")
            raise ModelError(f"reaction: joint {joint!r} has no constraint equations of its own; joints with "
                             f"reactions: {', '.join(self._reactions) or '(none)'}")
        return -self._reactions[joint]

    def _owned(self, joint: str, rows_fn: Callable, size: int) -> None:
        """Register a joint's constraint rows, with a multiplier placeholder for :meth:`reaction`."""
        if joint in self._reactions:
            raise ModelError(f"joint {joint!r} has constraint equations already")
        self._reactions[joint] = ca.SX.sym(f"lam_{joint}", size)
        self._constraints.append((f"joint {joint}", rows_fn))

    # ---------------------------------------------------------------- joints shared by both builders
    def _frame(self, b: Body | None, qs) -> tuple:
        """Origin and basis of a body now (ground: 0 and the global axes)."""
        if b is None:
            return ca.SX.zeros(self.dim), [ca.SX(ca.DM.eye(self.dim)[:, k]) for k in range(self.dim)]
        return self._value(b.elements[0], qs), self._basis_now(b, qs)

    def _frame_ref(self, b: Body | None) -> tuple:
        if b is None:
            return ca.SX.zeros(self.dim), [ca.SX(ca.DM.eye(self.dim)[:, k]) for k in range(self.dim)]
        return self._ref[b.elements[0]], self._basis_ref(b)

    def _pair(self, joint: str, a, b) -> tuple[Body | None, Body]:
        A, B = self._body(a, f"joint {joint!r}"), self._body(b, f"joint {joint!r}")
        if B is None:
            raise ModelError(f"joint {joint!r}: its second body must move (the ground may only be the first)")
        if A is not None and A.name == B.name:
            raise ModelError(f"joint {joint!r}: joins body {B.name!r} to itself")
        return A, B

    def _full_basis(self, joint: str, body: Body | None) -> None:
        if body is not None and len(self._basis_ref(body)) < self.dim:
            raise ModelError(f"joint {joint!r}: body {body.name!r} has no full basis (a point mass or a slender "
                             "rod) to carry the joint's frame; add points or unit vectors to it")

    def _weld(self, joint: str, a: Body | None, b: Body, slide: tuple[int, ca.SX] | None = None) -> None:
        """Express every element of b (that a lacks) in a's basis, plus a slide along a direction fixed in a:
        a fixed joint, or with ``slide`` = (coordinate index, reference direction) a prismatic one."""
        if b.welded is not None:
            raise ModelError(f"joint {joint!r}: body {b.name!r} is already fixed by joint {b.welded!r}")
        self._full_basis(joint, a)
        b.welded = joint
        own = [e for e in b.elements if not self._elements[e].ground and (a is None or e not in a.elements)]
        size = sum(self.dim for _ in own)
        o0, es0 = self._frame_ref(a)
        X0 = ca.horzcat(*es0)
        local = {e: ca.solve(X0, self._ref[e] - (o0 if self._elements[e].kind == "point" else 0)) for e in own}
        delta = None if slide is None else ca.solve(X0, slide[1])

        def rows(qs):
            o, es = self._frame(a, qs)
            X = ca.horzcat(*es)
            out = []
            for e in own:
                point = self._elements[e].kind == "point"
                target = ca.mtimes(X, local[e]) + (o if point else 0)
                if point and slide is not None:
                    target = target + qs[slide[0]] * ca.mtimes(X, delta)
                out.append(self._value(e, qs) - target)
            return out

        self._owned(joint, rows, size)

    def prismatic(self, name: str, a, b, axis: Sequence[Real], *, guess: float = 0.0) -> None:
        """Body ``b`` slides along ``axis`` (a direction fixed in body ``a`` or the ground, given in the
        reference configuration) without turning; adds the slide coordinate ``name`` (0 at the reference)."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        d = self._vector3(axis, f"joint {name!r} axis")
        idx = self._scalar(name, 0.0, guess)
        self._joints[name] = {"kind": "prismatic", "bodies": (A, B), "coordinate": idx}
        self._weld(name, A, B, slide=(idx, d / ca.norm_2(d)))

    def fixed(self, name: str, a, b) -> None:
        """Weld body ``b`` to body ``a`` (or the ground) as they are in the reference configuration."""
        self._new_name(name, "joint")
        A, B = self._pair(name, a, b)
        self._joints[name] = {"kind": "fixed", "bodies": (A, B)}
        self._weld(name, A, B)

    def free(self, name: str, body) -> None:
        """A free joint: ``body`` floats, joined to nothing (no equations; all its rigid-body motions stay
        free).  It declares a body in flight or in space that :meth:`build` would otherwise refuse as
        connected to nothing; its static equilibrium needs forces that balance at the guess (a thrust
        input equal to its weight), and its free motions give zero eigenvalues."""
        self._new_name(name, "joint")
        B = self._body(body, f"joint {name!r}")
        if B is None:
            raise ModelError(f"joint {name!r}: expected a body to float, received the ground")
        self._joints[name] = {"kind": "free", "bodies": (None, B)}

    def coincide(self, name: str, a, b) -> None:
        """Two distinct points held together (a revolute/spherical joint cut open): its equations'
        multipliers give the joint's reaction force (:meth:`reaction`)."""
        self._new_name(name, "joint")
        A, B = self._get(a, f"joint {name!r}"), self._get(b, f"joint {name!r}")
        self._joints[name] = {"kind": "coincide", "points": (A.name, B.name)}
        self._owned(name, lambda qs: [self._value(B.name, qs) - self._value(A.name, qs)], self.dim)

    def drive(self, coordinate: str, value, *, name: str | None = None) -> None:
        """A driving (rheonomic) constraint: the scalar coordinate (an angle or slide) equals ``value``, an
        expression of :attr:`t`, the parameters and inputs.  Its multiplier is the driving force or torque:
        ``reaction(name)``, ``name`` defaulting to ``"<coordinate>_drive"``."""
        if coordinate not in self._scalars:
            raise ModelError(f"drive: unknown scalar coordinate {coordinate!r}; known: "
                             f"{', '.join(self._scalars) or '(none)'}")
        name = self._new_name(name or f"{coordinate}_drive", "drive")
        v = ca.SX(value)
        idx = self._scalars[coordinate]
        self._joints[name] = {"kind": "drive", "coordinate": idx}
        self._owned(name, lambda qs: [qs[idx] - v], 1)

    def torque(self, about: str, value) -> None:
        """A torque about a joint's (or, in the plane, a body's) angle: on the joint's second body, and the
        opposite one on the first; a number, parameter, input or expression of q, q̇, t."""
        try:
            angle = self.angle(about)
        except ModelError:
            if about in self._joints and self._joints[about]["kind"] == "pin":
                raise  # its own reason (a pin to a rigid body's point has no angle)
            joints = [k for k, v in self._joints.items() if v["kind"] == "revolute"]
            raise ModelError(f"torque: {about!r} is not a revolute joint{' or body' if self.dim == 2 else ''}; "
                             f"revolute joints: {', '.join(joints) or '(none)'}") from None
        self._torques.append((angle, ca.SX(value)))

    def coordinate(self, name: str) -> ca.SX:
        """A scalar coordinate (a slide, an angle coordinate) as an expression, e.g. for an output."""
        if name not in self._scalars:
            raise ModelError(f"coordinate: unknown scalar coordinate {name!r}; known: "
                             f"{', '.join(self._scalars) or '(none)'}")
        return self._symbols()[0][self._scalars[name]]

    def torsion_spring(self, name: str, joint: str, *, k: Real = 0.0, c: Real = 0.0, theta0: Real | None = None) -> None:
        """A rotational spring-damper at a joint: torque −k (θ − θ0) − c θ̇ (θ0: the reference angle)."""
        self._new_name(name, "spring")
        theta = self.angle(joint)
        if theta0 is None:
            qs, _ = self._symbols()
            theta0 = ca.substitute(theta, ca.vertcat(*qs), ca.vertcat(*self._reference_q()))
        torque = -ca.SX(k) * (theta - theta0) - ca.SX(c) * self._velocity_of(theta)
        self._joints[name] = {"kind": "spring", "tension": -torque, "length": theta}
        self._torques.append((theta, torque))

    def angle(self, about: str) -> ca.SX:  # overridden by Planar and Spatial
        raise NotImplementedError

    # ---------------------------------------------------------------- assembly
    def build(self, **values: float) -> Mechanism:
        """The :class:`linexport.Mechanism` of the description so far, with parameter values ``values``.

        Raises
        ------
        ModelError
            If the description is incomplete or inconsistent: no moving coordinates, no degrees of freedom,
            constraints violated in the reference configuration (naming the body or joint), a body that
            nothing ties to the ground (naming it; :meth:`free` declares one that floats on purpose).
        """
        qs, qds = self._symbols()
        n = len(qs)
        if n == 0:
            raise ModelError(f"mechanism {self.name!r}: it has no moving points or coordinates")
        owned = {e for b in self._bodies.values() for e in b.elements}
        loose = [k for k, el in self._elements.items() if not el.ground and k not in owned]
        if loose:
            raise ModelError(f"mechanism {self.name!r}: {', '.join(loose)} belong(s) to no body, so their "
                             "coordinates have no inertia; put them on a body (point_mass for a lumped mass) "
                             "or remove them")
        taken = set(self._coord_names) | {k for k, _ in self._inputs}
        clash = [k for k in self._outputs if k in taken and not self._is_same_coordinate(k)]
        if clash:
            raise ModelError(f"mechanism {self.name!r}: output(s) {', '.join(clash)} are named like an input or "
                             "coordinate; state, input and output names must be distinct (exported systems and "
                             "FMUs need it)")
        q, qd = ca.vertcat(*qs), ca.vertcat(*qds)
        psyms = [s for _, s in self._params]
        p = ca.vertcat(*psyms) if psyms else ca.SX(0, 1)
        u = ca.vertcat(*[s for _, s in self._inputs]) if self._inputs else ca.SX(0, 1)
        rows, owners, placeholders = [], [], []
        self._normed.clear()
        for b in self._bodies.values():  # vectors a weld fixes need no norm row of their own
            if b.welded is not None:
                parent = self._joints[b.welded]["bodies"][0]
                self._normed.update(e for e in b.elements if self._elements[e].kind == "vector"
                                    and (parent is None or e not in parent.elements))
        blocks = []  # (owner, rows) per constraint entry, for the element assembly
        start = 0  # the first row of the next block
        for owner, fn in self._constraints:
            block = [ca.SX(r) for r in fn(qs)]
            blocks.append((owner, block))
            rows.extend(block)
            size = sum(int(r.numel()) for r in block)
            owners += [owner] * size
            if owner.startswith("joint "):
                placeholders.append((owner[6:], start, size))
            start += size
        phi = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        self._check_held(q, rows, owners)
        m = int(phi.numel())
        qref = self._numeric(ca.vertcat(*self._reference_q())).reshape(-1)
        guess = self._guess_vector(qref)
        self._check_reference(phi, q, p, qref, owners)
        params = tuple(spec for spec, _ in self._params)
        beams = self._beam_elements(p)
        if self.derivatives == "elements" and self._rotation is None:
            from .elements import assemble

            mech = assemble(self, qs=qs, qds=qds, u=u, p=p, blocks=blocks, placeholders=placeholders,
                            outputs=dict(self._outputs), guess=guess, params=params, beams=beams)
            return mech.with_parameters(**values)
        lam = ca.SX.sym("lam", m)
        M = self._mass_matrix(qs, n)
        f = self._force_vector(q, qd, qs, n)
        for fun, at_rows, data in beams:  # inlined: P_eᵀ M_e P_e and P_eᵀ f_e
            for at, c in zip(at_rows, data):
                Me, fe = fun(q[at], qd[at], p, c)
                M[at, at] += Me
                f[at] += fe
        if self._rotation is not None:
            f -= self._fictitious(M, q, qd)
        outputs = dict(self._outputs)
        if placeholders:
            olds, news = [], []
            for joint, start, size in placeholders:
                olds.append(self._reactions[joint])
                news.append(lam[start : start + size])
            for k, e in outputs.items():
                outputs[k] = ca.substitute([e], olds, news)[0]
        mech = mechanism(self.name, q=q, qd=qd, M=M, f=f, phi=phi if m else None, u=u if self._inputs else None,
                         inputs=[k for k, _ in self._inputs], p=p if psyms else None, parameters=params, t=self.t,
                         coordinates=self._coord_names, q_guess=guess, outputs=outputs, lam=lam,
                         structure={})
        return mech.with_parameters(**values)

    def _check_held(self, q, rows, owners) -> None:
        """Refuse bodies that nothing ties to the ground, directly or through other bodies (the standard
        connectivity check of multibody codes): they have no static equilibrium, and Newton's matrix would
        only be found singular there.

        Ties: elements shared by bodies, a body's ground elements, joints (their bodies, points and slide
        coordinates), links, springs and coinciding points between their ends; to the ground: a driving
        constraint, a constraint of :meth:`constraint`, a spring with a fixed end, a force or torque that
        depends on the coordinates (a field that may hold what it acts on) and a free joint (:meth:`free`,
        the declaration that a body floats).  Gravity, inputs and constant forces hold nothing.
        """
        ground = ("ground",)  # no name of the user's is a tuple
        parent: dict = {}

        def find(x):
            parent.setdefault(x, x)
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        def tie(*nodes):
            roots = [find(x) for x in nodes]
            for r in roots[1:]:
                parent[r] = roots[0]

        def element(e):
            return ground if self._elements[e].ground else e

        def body(b):
            return ground if b is None else element(b.elements[0])

        beam_of = {rec["first"] + k: name for name, rec in self._beams.items()
                   for k in range(3 * rec["elements"] + 6)}

        def coordinate(i):
            if i in beam_of:  # a beam's coordinates move with it
                return beam_of[i]
            ref = self._coord_ref[i]
            return ref[1] if isinstance(ref, tuple) else self._coord_names[i]

        def moved(expr):  # the nodes whose coordinates an expression depends on
            return [coordinate(i) for i, d in enumerate(ca.which_depends(ca.vec(ca.SX(expr)), q, 1, False)) if d]

        for b in self._bodies.values():
            tie(*(element(e) for e in b.elements))
        for j in self._joints.values():
            if "bodies" in j:
                tie(body(j["bodies"][0]), body(j["bodies"][1]))
            kind = j["kind"]
            if kind == "pin":  # its ends: ground points, moving points, beams
                tie(*(ground if o in self._elements and self._elements[o].ground else o for o in j["owners"]))
            if kind in ("coincide", "link"):
                tie(*(element(e) for e in j["points"]))
            elif kind == "angle":  # the angle follows its points, and holds nothing
                tie(self._coord_names[j["coordinate"]], *[e for e in j["points"] if not self._elements[e].ground][:1])
            elif kind == "drive":
                tie(ground, self._coord_names[j["coordinate"]])
            elif kind == "spring" and "ends" in j:
                ends = [moved(r) for r in j["ends"]]
                tie(*ends[0], *ends[1], *([ground] if not (ends[0] and ends[1]) else []))
            if "coordinate" in j and "bodies" in j:  # a slide moves with the joint's second body
                tie(self._coord_names[j["coordinate"]], body(j["bodies"][1]))
        for row, owner in zip(rows, owners):
            if owner.startswith("constraint "):
                tie(ground, *moved(row))
        for r, _, hold in self._forces:
            if hold is not None and ca.depends_on(ca.vec(hold), q):
                tie(ground, *moved(r), *moved(hold))
        for angle, torque in self._torques:
            if ca.depends_on(ca.vec(torque), q):
                tie(ground, *moved(angle))
        groups: dict = {}
        for name, b in self._bodies.items():
            if find(body(b)) != find(ground):
                groups.setdefault(find(body(b)), []).append(name)
        for name in self._beams:
            if find(name) != find(ground):
                groups.setdefault(find(name), []).append(name)
        if groups:
            one = len(groups) == 1 and len(next(iter(groups.values()))) == 1
            what = "; ".join(f"body {g[0]!r}" if len(g) == 1 else
                             f"bodies {', '.join(map(repr, g))} (joined only to each other)" for g in groups.values())
            it = "it" if one else "them"
            raise ModelError(f"mechanism {self.name!r}: {what} {'is' if one else 'are'} connected to nothing that "
                             f"holds {it}: no joint, shared point, link, constraint, spring or position-dependent "
                             f"force ties {it} to the ground, directly or through other bodies, so there is no static "
                             f"equilibrium; join {it} to the ground or to a body that is, or declare a body that "
                             "floats on purpose with free(NAME, BODY)")

    def _fictitious(self, M, q, qd) -> ca.SX:
        """M (2 W q̇ + W² q): Coriolis and centrifugal forces of a frame turning at rate Ω about an axis
        through the origin (W = Ω× on every point and vector; natural coordinates' M commutes with it)."""
        rate, axis = self._rotation
        if self._gravity is not None:
            cross = ca.cross(self._gravity, axis)
            if float(np.max(np.abs(self._numeric(cross)))) > 1e-12 * float(np.max(np.abs(self._numeric(self._gravity))) + 1e-300):
                raise ModelError(f"mechanism {self.name!r}: in a rotating frame gravity must be parallel to the "
                                 "rotation axis (else it turns in that frame)")
        n = q.numel()
        W = ca.SX(n, n)
        skew = rate * ca.skew(axis)
        for name, el in self._elements.items():
            if el.ground:
                continue
            o = self._offset[name]
            W[o : o + 3, o : o + 3] = skew
        return ca.mtimes(M, 2 * ca.mtimes(W, qd) + ca.mtimes(W, ca.mtimes(W, q)))

    def _is_same_coordinate(self, output: str) -> bool:
        """An output that *is* the coordinate of its name (the cart-pole's ``x``) is no clash."""
        if output not in self._coord_names:
            return False
        return ca.is_equal(self._outputs[output], self._symbols()[0][self._coord_names.index(output)])

    def _guess_vector(self, qref: np.ndarray) -> np.ndarray:
        out = qref.copy()
        for i, g in self._coord_guess.items():
            out[i] = g
        return out

    def _check_reference(self, phi, q, p, qref, owners) -> None:
        if not phi.numel():
            return
        pv = [spec.default for spec, _ in self._params]
        val = np.array(ca.Function("check", [q, p, self.t], [phi])(qref, pv, 0.0), dtype=float).reshape(-1)
        scale = 1.0 + np.max(np.abs(qref))
        bad = np.flatnonzero(np.abs(val) > 1e-9 * scale ** 2)
        if bad.size:
            i = int(bad[np.argmax(np.abs(val[bad]))])
            raise ModelError(f"mechanism {self.name!r}: the reference configuration violates {owners[i]} "
                             f"(residual {val[i]:.3e}); the positions given with at=... must be consistent")
        if phi.numel() < q.numel():  # fewer equations than coordinates: some freedom is certain
            return
        jac = np.array(ca.Function("check_q", [q, p, self.t], [ca.jacobian(phi, q)])(qref, pv, 0.0), dtype=float)
        rank = np.linalg.matrix_rank(jac, tol=1e-9 * max(np.max(np.abs(jac)), 1.0) * max(jac.shape))
        if rank >= q.numel():
            raise ModelError(f"mechanism {self.name!r}: it has no degrees of freedom ({q.numel()} coordinates, "
                             f"constraint rank {rank} at the reference configuration)")

    def _mass_blocks(self, qs):
        """Each body's mass matrix on its own coordinates: (coordinate indices, dense SX block), constant in
        natural coordinates (García de Jalón & Bayo): M_b = m J₀ᵀJ₀ + Σ m c̄_k (J₀ᵀJ_k + J_kᵀJ₀) + Σ Π_kl J_kᵀJ_l."""
        for b in self._bodies.values():
            ids = [self._offset[e] + k for e in b.elements if not self._elements[e].ground for k in range(self.dim)]
            if not ids:
                continue
            xl = ca.vertcat(*[qs[i] for i in ids])
            o = self._value(b.elements[0], qs)
            es = self._basis_now(b, qs)
            J0 = ca.jacobian(o, xl)
            Js = [ca.jacobian(e, xl) for e in es]
            cbar = self._local(b, b.com)
            d = b.com - self._ref[b.elements[0]]
            m = b.mass
            Mb = m * ca.mtimes(J0.T, J0)
            if Js:
                es0 = self._basis_ref(b)
                if b.slender and self.dim == 3:
                    Pi = ca.reshape(m / 3, 1, 1)  # a uniform rod: ∫c² dm = m/3
                else:
                    X0 = ca.horzcat(*es0)
                    Xi = ca.inv(X0)
                    Pi = ca.mtimes([Xi, second_moment(b.inertia, self.dim) + m * ca.mtimes(d, d.T), Xi.T])
                for k, Jk in enumerate(Js):
                    Mb += m * cbar[k] * (ca.mtimes(J0.T, Jk) + ca.mtimes(Jk.T, J0))
                    for l_, Jl in enumerate(Js):
                        Mb += Pi[k, l_] * ca.mtimes(Jk.T, Jl)
            yield ids, Mb

    def _mass_matrix(self, qs, n: int) -> ca.SX:
        entries: dict[tuple[int, int], ca.SX] = {}
        for ids, Mb in self._mass_blocks(qs):
            for a, ia in enumerate(ids):
                for c, ic in enumerate(ids):
                    v = Mb[a, c]
                    if v.is_zero():
                        continue
                    entries[(ia, ic)] = entries[(ia, ic)] + v if (ia, ic) in entries else v
        keys = sorted(entries, key=lambda rc: (rc[1], rc[0]))
        if not keys:
            return ca.SX(n, n)
        return ca.SX(ca.Sparsity.triplet(n, n, [r for r, _ in keys], [c for _, c in keys]),
                     ca.vertcat(*(entries[k] for k in keys)))

    def _generalized_forces(self, qs) -> list[tuple[ca.SX, ca.SX]]:
        """(r, F) pairs whose generalized forces J(r)ᵀF make f: each rigid body's weight at its centre of mass,
        the applied forces and spring forces at their points, the torques about their angles."""
        out = []
        if self._gravity is not None:
            for b in self._bodies.values():
                out.append((self._material(b, self._local(b, b.com), qs), b.mass * self._gravity))
        out += [(r, F) for r, F, _ in self._forces]
        out += list(self._torques)
        return out

    def _force_vector(self, q, qd, qs, n: int) -> ca.SX:
        f = ca.SX.zeros(n, 1)
        for r, F in self._generalized_forces(qs):
            f += ca.mtimes(ca.jacobian(r, q).T, F)
        return ca.densify(f)

    def _beam_elements(self, p) -> list:
        """(element function, index rows, data rows) of each flexible beam (none in this base class)."""
        return []
