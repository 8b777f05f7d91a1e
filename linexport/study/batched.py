"""A sweep's chunk solved as arrays: equilibria by a vectorised Newton, MCS linearizations stacked.

Where a sweep asks for MCS, the whole spectrum and no sensitivities on a model with constraints below
:data:`~linexport.matrices.DENSE_MAX` coordinates (:func:`batchable`), :func:`solve_chunk` solves a chunk's
points in blocks: the first two one by one (as a one-by-one sweep), then each block's equilibria together
(:func:`linexport.equilibrium.equilibria_arrays`) from the secant through the last two solved points, and
all linearizations together (:func:`linexport.linearize.batch.mcs_arrays`).  A block's solutions are checked
against the one-by-one predictor of each (:func:`.continuation.predict_stack`): from the first point
that the vectorised Newton did not settle, or that lies farther from its own predictor than a continued
point may (:func:`.continuation.jumped_stack`), the point is solved alone from that predictor and the block
begins again after it — so the branch followed is the one-by-one sweep's.  Blocks grow from
:data:`BLOCK_MIN` to :data:`BLOCK_MAX` points while they pass, and shrink where they do not.  A point the
arrays leave (a singular configuration, a structure that may change within its bound, an ill-conditioned
eigenvector matrix: :mod:`linexport.linearize.batch` says which) goes the single-point way, with its notes.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..equilibrium import equilibria_arrays, static_equilibrium
from ..errors import LinexportError, LinexportWarning
from ..linearize import get_method, linearize
from ..linearize.batch import error_directions, mcs_arrays
from ..linearize.bounds import BOUND_WARN
from ..matrices import use_dense
from ..model import Mechanism
from .continuation import extrapolate, jumped, jumped_stack, predict, predict_stack
from .records import Records, modes_of, objects

__all__ = ["BLOCK_MIN", "BLOCK_MAX", "batchable", "solve_chunk"]

#: A block of equilibria solved together starts at this many points…
BLOCK_MIN = 32
#: … and doubles while its points pass, up to this many.
BLOCK_MAX = 1024
#: The equilibrium settings of a sweep's points (:func:`linexport.static_equilibrium`'s defaults).
TOL, MAX_ITER, RANK_TOL = 1e-11, 100, 1e-8


def batchable(mech: Mechanism, s) -> bool:
    """Whether a chunk's points are solved as arrays: MCS, the whole spectrum, no sensitivities, a model
    with constraints that do not depend on time and at most DENSE_MAX coordinates, the default partition
    basis and solver."""
    opts = dict(s.options)
    return (s.method == "mcs" and s.eigs == "all" and not s.sensitivities and use_dense(mech.n) and mech.m > 0
            and opts.get("basis", "partition") == "partition" and "solver" not in opts
            and not ca.depends_on(mech.graph.phi, mech.graph.t))  # moving constraints: the single path says so


def _parameter_rows(mech: Mechanism, names, chunk: np.ndarray) -> tuple[np.ndarray, list]:
    """The parameter vectors of the chunk's points (B × p) and each point's error (a value out of range)."""
    P = np.repeat(np.asarray(mech.parameter_values, dtype=float)[None], len(chunk), axis=0)
    errors: list = [None] * len(chunk)
    index = {p.name: i for i, p in enumerate(mech.parameters)}
    for col, name in enumerate(names):
        par = mech.parameters[index[name]]
        for j, value in enumerate(chunk[:, col]):
            try:
                P[j, index[name]] = par.check(value)
            except LinexportError as exc:
                errors[j] = errors[j] or f"{type(exc).__name__}: {exc}"
    return P, errors


@dataclass
class _Chunk:
    """A chunk's points while its equilibria are solved: what each has so far."""

    mech: Mechanism
    chunk: np.ndarray  # the points' swept values (B × len(names))
    P: np.ndarray  # their parameter vectors
    errors: list  # None, or why the point failed
    start_guess: np.ndarray
    Q: np.ndarray = field(init=False)  # the equilibria (NaN until solved)
    source: dict = field(default_factory=dict)  # point -> OperatingPoint (alone) or (EquilibriumStack, row)
    history: list = field(default_factory=list)  # (swept values, q) of the solved points, in order
    how: list = field(init=False)  # continuation
    t_eq: np.ndarray = field(init=False)

    def __post_init__(self):
        B = len(self.chunk)
        self.Q = np.full((B, self.mech.n), np.nan)
        self.how, self.t_eq = ["continued"] * B, np.zeros(B)

    def alone(self, j: int) -> None:
        """Point j solved the single-point way from its one-by-one predictor (as :func:`.sweep._chunk`)."""
        guess, step = predict(self.history, self.chunk[j], self.start_guess)
        t0 = time.perf_counter()
        try:
            op = static_equilibrium(self.mech.with_parameter_values(self.P[j]), guess)
        except LinexportError as exc:
            self.errors[j] = f"{type(exc).__name__}: {exc}"
            return
        finally:
            self.t_eq[j] = time.perf_counter() - t0
        q = np.asarray(op.q)
        self.how[j] = "start" if not self.history else ("jumped" if jumped(q, guess, step) else "continued")
        self.history.append((self.chunk[j], q))
        self.Q[j], self.source[j] = q, op

    def label_failures(self) -> None:
        """A failed point's continuation as one by one: "start" before the chunk's first solved point."""
        solved = np.flatnonzero(~np.isnan(self.Q[:, 0])) if self.mech.n else np.zeros(0, int)
        first = int(solved[0]) if solved.size else len(self.chunk)
        for j, e in enumerate(self.errors):
            if e is not None:
                self.how[j] = "start" if j < first else "continued"

    def settled(self, j: int, st, r: int, share: float) -> None:
        """Point j settled by a block (row r of its EquilibriumStack st), ``share`` of the block's time."""
        self.Q[j], self.source[j], self.t_eq[j] = st.q[r], (st, r), share
        self.history.append((self.chunk[j], st.q[r]))


def solve_chunk(mech: Mechanism, chunk: np.ndarray, names, start_guess, s) -> Records:
    """The chunk's points (rows of parameter values ``chunk``) as :class:`~.records.Records` (the module's
    description), continued from ``start_guess``."""
    P, errors = _parameter_rows(mech, names, chunk)
    c = _Chunk(mech, chunk, P, errors, start_guess)
    uu = np.zeros(mech.n_inputs)
    valid = [j for j in range(len(chunk)) if errors[j] is None]
    with warnings.catch_warnings():  # a point's warnings travel in its rows' notes, not on stderr
        warnings.simplefilter("ignore", LinexportWarning)
        width, i = BLOCK_MIN, 0
        while i < len(valid):
            if len(c.history) < 2:  # one by one until the secant has two points
                c.alone(valid[i])
                i += 1
                continue
            block = np.array(valid[i:i + width])
            t0 = time.perf_counter()
            st = equilibria_arrays(mech, P[block], extrapolate(c.history, chunk[block]), uu, 0.0, TOL, MAX_ITER,
                                   RANK_TOL)
            settled = np.zeros(block.size, bool)
            settled[st.index] = True
            Qb = np.full((block.size, mech.n), np.nan)
            Qb[st.index] = st.q
            # the one-by-one predictor of each point from the two before it (the history's, then the block's)
            Ps = np.concatenate([np.array([c.history[-2][0], c.history[-1][0]]), chunk[block]])
            Qs = np.concatenate([np.array([c.history[-2][1], c.history[-1][1]]), Qb])
            guess, size = predict_stack(Ps, Qs)
            # a point whose one-by-one predictor is not the secant (a turn of the grid's snake, a step off
            # the line) was guessed from farther back than that predictor: alone, as one by one
            bad = ~settled | ~np.isfinite(size)
            check = ~bad
            bad[check] = jumped_stack(Qb[check], guess[check], size[check])
            # predictions past the first bad point used its (unknown) solution: the block stops there
            stop = int(np.argmax(bad)) if np.any(bad) else block.size
            share = (time.perf_counter() - t0) / block.size
            pos = np.full(block.size, -1)
            pos[st.index] = np.arange(st.index.size)
            for t in range(stop):
                c.settled(int(block[t]), st, int(pos[t]), share)
            i += stop
            if stop < block.size:  # that point alone, from its own predictor; the next block after it
                c.alone(int(block[stop]))
                i += 1
                width = max(BLOCK_MIN, width // 2)
            else:
                width = min(BLOCK_MAX, 2 * width)
        c.label_failures()
        return _linearized(c, s)


def _errors(source: dict, good: list, n: int, m: int):
    """The multipliers (G × m) and possible errors (:func:`~linexport.linearize.batch.error_directions`:
    flags G, stack G × J × n) of the points ``good``; a block's from its stacks at once."""
    LAM, first = np.zeros((len(good), m)), np.zeros(len(good), bool)
    blocks: dict[int, list] = {}  # id of an EquilibriumStack -> [stack, rows here, rows there]
    alone: dict[int, np.ndarray] = {}
    for row, j in enumerate(good):
        src = source[j]
        if isinstance(src, tuple):
            entry = blocks.setdefault(id(src[0]), [src[0], [], []])
            entry[1].append(row)
            entry[2].append(src[1])
        else:
            LAM[row] = src.lam
            first[row], alone[row] = error_directions(src.correction, src.uncertainty, n)
    J = max([st.uncertainty.shape[1] + 1 for st, _, _ in blocks.values()] + [d.shape[0] for d in alone.values()])
    D = np.zeros((len(good), J, n))
    for st, rows, r in blocks.values():
        LAM[rows] = st.lam[r]
        corr, U = st.correction[r], st.uncertainty[r]
        first[rows] = np.any(corr != 0, axis=1)
        both = np.concatenate([corr[:, None], U], axis=1)
        # each point's nonzero rows first, in order (the correction where nonzero; a direction can be zero in
        # q where its singular vector lies in λ alone), as error_directions keeps them
        nonzero = np.any(both != 0, axis=2)
        order = np.argsort(~nonzero, axis=1, kind="stable")
        D[rows, :both.shape[1]] = np.take_along_axis(both, order[:, :, None], axis=1)
    for row, d in alone.items():
        D[row, :d.shape[0]] = d
    used = int(np.max(np.sum(np.any(D != 0, axis=2), axis=1), initial=0))
    return LAM, first, D[:, :used]


def _linearized(c: _Chunk, s) -> Records:
    """The chunk's records, its solved points linearized together where :func:`mcs_arrays` takes them."""
    mech, chunk, P, Q, source, how, t_eq, errors = c.mech, c.chunk, c.P, c.Q, c.source, c.how, c.t_eq, c.errors
    B, n, m = len(chunk), mech.n, mech.m
    meth = get_method(s.method)
    opts = meth.options(**dict(s.options))
    eigs, bnds, shapes, states, notes = [None] * B, [None] * B, [None] * B, [None] * B, [None] * B
    t_lin = np.full(B, np.nan)
    good = [j for j in range(B) if errors[j] is None]
    done: set = set()
    if good:
        g = np.array(good)
        LAM, first, D = _errors(source, good, n, m)
        args = (Q[g], np.zeros((g.size, n)), np.zeros((g.size, mech.n_inputs)), P[g], np.zeros((g.size, 1)), LAM)
        t0 = time.perf_counter()
        st = mcs_arrays(opts, mech, args, first, D, s.bounds)
        share = (time.perf_counter() - t0) / max(st.index.size, 1)
        k = st.R.shape[2]
        modes = (st.R @ st.V[:, :k]).transpose(0, 2, 1)  # each eigenvalue's mode shape in q, as rows
        bounds = np.full(st.s.shape, np.nan) if st.bounds is None else st.bounds
        worst = np.max(bounds / np.maximum(np.abs(st.s), 1e-300), axis=1, initial=0.0)
        keys, which = np.unique(st.independent, axis=0, return_inverse=True)
        names_of = [tuple(mech.coordinates[c] for c in key) for key in keys]
        for r, j in enumerate(g[st.index]):
            eigs[j], bnds[j], shapes[j] = st.s[r], bounds[r], modes[r]
            states[j], t_lin[j] = names_of[which.reshape(-1)[r]], share
            notes[j] = "accuracy" if worst[r] > BOUND_WARN else None  # (NaN bounds: never)
        done = set(g[st.index].tolist())
    for j in good:  # the rest the single-point way, with its notes
        if j in done:
            continue
        mk = mech.with_parameter_values(P[j])
        src = source[j]
        op = src[0].point(mk, src[1]) if isinstance(src, tuple) else src
        t0 = time.perf_counter()
        try:
            lin = linearize(mk, op, s.method, eigs=s.eigs, vectors=True, bounds=s.bounds, **dict(s.options))
        except LinexportError as exc:
            errors[j] = f"{type(exc).__name__}: {exc}"
            continue
        eigs[j], bnds[j], modes = modes_of(lin)
        shapes[j] = modes.T if modes is not None else np.full((eigs[j].size, n), np.nan)
        states[j], t_lin[j] = tuple(lin.states), time.perf_counter() - t0
        notes[j] = ",".join(sorted({x.kind for x in lin.notes})) or None
    ok = np.array([e is None for e in errors], bool)
    cols = [mech.index(c) for c in s.coordinates]
    counts = np.array([eigs[j].size if ok[j] else 0 for j in range(B)], int)
    solved = np.flatnonzero(ok)

    def cat(parts, empty):
        return np.concatenate([parts[j] for j in solved]) if solved.size else empty

    return Records(values=np.asarray(chunk, float).reshape(B, -1), error=objects(errors), continuation=objects(how),
                   t_eq=np.where(ok, t_eq, np.nan), t_lin=np.where(ok, t_lin, np.nan),
                   notes=objects(notes[j] if ok[j] else None for j in range(B)),
                   states=objects(states[j] if ok[j] else None for j in range(B)),
                   coords=np.where(ok[:, None], Q[:, cols], np.nan), counts=counts,
                   eigenvalues=cat(eigs, np.zeros(0, complex)), bounds=cat(bnds, np.zeros(0)),
                   shapes=cat(shapes, np.zeros((0, n), complex)))
