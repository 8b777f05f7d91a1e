"""The builder's description as element groups of :mod:`linexport.assembly`.

Each contribution the builder collects becomes an element over the coordinates it involves: a body's mass
block (:meth:`Builder._mass_blocks`), each applied force, gravity load or torque as the generalized force
J(r)ᵀF of its point (or angle) r, each joint's or body's constraint equations, each beam element
(:func:`.beam.ffr_element`), each output.  Elements that perform the same operations on their own
coordinates — the rods of a truss, the elements of a beam, the pins of its nodes — are found by comparing
their compiled functions (CasADi's serialization, with fixed names) and share one function, mapped over
their index sets; their derivatives are then assembled by scatter-add, never derived from a global graph.

The constraint rows keep the builder's order where identical elements follow one another (a loop adding
pins); otherwise the rows of one element type stand together, and the joints' multiplier placeholders
(:meth:`Builder.reaction`) follow their rows to their new place.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..assembly import Assembly

__all__ = ["assemble"]


def _which(exprs, index: dict[str, int], syms) -> list[int]:
    """Sorted indices of the symbols ``syms`` that a list of SX expressions depends on: the candidates by
    name from CasADi's ``symvar`` (linear in the expressions' size; ``which_depends`` on all n symbols costs
    O(n) per call, minutes for a 10⁵-coordinate truss), confirmed by ``which_depends`` on them alone."""
    col = ca.vertcat(*[ca.vec(ca.SX(e)) for e in exprs]) if exprs else ca.SX(0, 1)
    if col.numel() == 0:
        return []
    cand = sorted({index[v.name()] for v in ca.symvar(col) if v.name() in index})
    if not cand:
        return []
    flags = ca.which_depends(col, ca.vertcat(*[syms[i] for i in cand]), 1, False)
    return [i for i, d in zip(cand, flags) if d]


class _Groups:
    """Elements collected by kind and compiled function: one group per distinct function, in order of first
    appearance, with the index rows (and data rows) of its instances."""

    def __init__(self):
        self._groups: dict[tuple, dict] = {}

    def add(self, kind: str, fun: ca.Function, at, data=None, name: str | None = None, key=None) -> int:
        """Add an instance; returns its position within its group."""
        key = (kind, fun.serialize()) if key is None else (kind, key)
        g = self._groups.setdefault(key, {"kind": kind, "fun": fun, "at": [], "data": [], "name": name})
        g["at"].append(list(at))
        g["data"].append([] if data is None else list(data))
        return len(g["at"]) - 1

    def __iter__(self):
        return iter(self._groups.values())

    def items(self, kind: str):
        """(key, group) of one kind, in order."""
        return [(key[1], g) for key, g in self._groups.items() if key[0] == kind]


def _local(qs, qds, deps):
    """Local symbols for the coordinates ``deps`` and the substitution lists to them."""
    qe, qde = ca.SX.sym("q", len(deps)), ca.SX.sym("qd", len(deps))
    old = [qs[i] for i in deps] + [qds[i] for i in deps]
    new = [qe[k] for k in range(len(deps))] + [qde[k] for k in range(len(deps))]
    return qe, qde, old, new


def assemble(b, *, qs, qds, u, p, blocks, placeholders, outputs, guess, params, beams):
    """The builder ``b``'s mechanism by element assembly.

    ``blocks``: the constraint blocks [(owner, [SX rows])] in the builder's order; ``placeholders``:
    (joint, first row, size) of the joints with reactions; ``outputs``: name → SX (placeholders replaced by
    the builder's multiplier symbols ``lam_b`` below); ``beams``: (element function, index rows, data rows)
    of each beam; ``params``: the Parameter specs.
    """
    t = b.t
    groups = _Groups()
    qi = {v.name(): i for i, v in enumerate(qs)}  # the builder's symbols are named after their coordinates
    qdi = {v.name(): i for i, v in enumerate(qds)}
    inputs = [k for k, _ in b._inputs]

    # mass blocks (constant in natural coordinates: functions of the parameters)
    for ids, Mb in b._mass_blocks(qs):
        qe = ca.SX.sym("q", len(ids))
        fun = ca.Function("mass", [qe, p], [ca.SX(Mb)], ["q", "p"], ["M"])
        groups.add("body", fun, ids)
    # generalized forces J(r)ᵀF of points and angles (gravity, forces, springs, torques)
    for r, F in b._generalized_forces(qs):
        deps = sorted(set(_which([r, F], qi, qs)) | set(_which([F], qdi, qds)))
        if not deps:
            continue  # a force at a fixed point, or a torque about a fixed angle, does no work
        qe, qde, old, new = _local(qs, qds, deps)
        re, Fe = ca.substitute([ca.SX(r), ca.SX(F)], old, new)
        fe = ca.mtimes(ca.jacobian(re, qe).T, Fe)
        fun = ca.Function("force", [qe, qde, u, p, t], [fe], ["q", "qd", "u", "p", "t"], ["f"])
        groups.add("body", fun, deps)
    keys: dict[int, tuple] = {}
    for fun, rows, data in beams:  # beams alike share their function object: serialized once
        key = keys.setdefault(id(fun), ("beam", fun.serialize()))
        for at, c in zip(rows, data):
            groups.add("body", fun, at, [c], key=key)
    # constraints, remembering where each builder row goes
    where: list[tuple[str, int, int]] = []  # per builder row: (function key, instance, row in the element)
    size: dict[str, int] = {}
    for owner, rows in blocks:
        if not rows:
            continue
        deps = _which(rows, qi, qs) or [0]  # a constraint on the parameters and time only still needs an index set
        qe, _, old, new = _local(qs, qds, deps)
        local = ca.substitute([ca.vertcat(*[ca.vec(r) for r in rows])], old[:len(deps)], new[:len(deps)])[0]
        fun = ca.Function("constraint", [qe, p, t], [local], ["q", "p", "t"], ["phi"])
        key = fun.serialize()
        instance = groups.add("constraint", fun, deps, key=key)
        size[key] = int(local.numel())
        where += [(key, instance, k) for k in range(size[key])]
    start, row = {}, 0
    for key, g in groups.items("constraint"):
        start[key] = row
        row += len(g["at"]) * size[key]
    new_row = [start[key] + instance * size[key] + k for key, instance, k in where]
    asm = Assembly(b.name, b._coord_names, guess, inputs=inputs, parameters=params, structure={})
    for g in groups:
        at = np.asarray(g["at"], dtype=np.int64)
        data = np.asarray(g["data"], dtype=float) if g["data"] and g["data"][0] else None
        if g["kind"] == "body":
            asm.body(g["fun"], at, data=data, name=g["fun"].name())
        else:
            asm.constraint(g["fun"], at, data=data, name=g["fun"].name())
    # outputs: each over its own coordinates and the multipliers it reads (a reaction)
    m = len(new_row)
    lam_b = ca.SX.sym("lam", m)  # the builder's rows
    lam_names = {lam_b[i].name(): i for i in range(m)}
    olds, news = [], []
    for joint, first, rows_of_joint in placeholders:
        olds.append(b._reactions[joint])
        news.append(lam_b[first:first + rows_of_joint])
    for name, e in outputs.items():
        e = ca.substitute([ca.SX(e)], olds, news)[0] if olds else ca.SX(e)
        deps = sorted(set(_which([e], qi, qs)) | set(_which([e], qdi, qds))) or [0]
        lrows = _which([e], lam_names, [lam_b[i] for i in range(m)])
        qe, qde, old, new = _local(qs, qds, deps)
        le = ca.SX.sym("lam", len(lrows))
        old += [lam_b[i] for i in lrows]
        new += [le[k] for k in range(len(lrows))]
        y = ca.substitute([e], old, new)[0]
        fun = ca.Function(name, [qe, qde, u, p, t, le], [y], ["q", "qd", "u", "p", "t", "lam"], ["y"])
        asm.output(name, fun, deps, lam_at=[new_row[i] for i in lrows] if lrows else None)
    return asm.build()
