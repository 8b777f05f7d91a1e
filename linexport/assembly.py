r"""Mechanisms assembled from element functions: sparsity and derivatives by construction.

A mechanism made of repeated parts — beam elements, rods, joints — is described here as element
contributions instead of one global graph.  Each element type is a small CasADi ``Function`` of its own
coordinates, applied to index sets of the global coordinates (one row per instance, CasADi ``map`` over
the instances):

* a **body** element gives a mass block :math:`\mathbf M_e(\mathbf q_e)` and forces
  :math:`\mathbf f_e(\mathbf q_e, \dot{\mathbf q}_e, \mathbf u, t)`, added into Eq. 1a of the paper as
  :math:`\mathbf M = \sum_e \mathbf P_e^{\mathrm T}\mathbf M_e\mathbf P_e`,
  :math:`\mathbf f = \sum_e \mathbf P_e^{\mathrm T}\mathbf f_e` (:math:`\mathbf P_e` the Boolean map of
  the element's coordinates);
* a **constraint** element gives rows :math:`\boldsymbol\Phi_e(\mathbf q_e, t)` of Eq. 1b, stacked in the
  order they were added.

The derivatives every method needs (Eqs. 16–18: f_q, f_q̇, f_u, Φ_q and
:math:`\mathbf H(\boldsymbol\lambda) = \sum_e \mathbf P_e^{\mathrm T}\,
\partial(\boldsymbol\Phi_{e,\mathbf q}^{\mathrm T}\boldsymbol\lambda_e)/\partial\mathbf q_e\,\mathbf P_e`)
are the elements' own dense Jacobians (CasADi AD of a function of a dozen inputs), scattered and added
into global sparse matrices whose pattern is the union of the elements' index sets — known when the model
is built, never derived from a global graph (whose Jacobian sparsity costs n²/64 sweeps: 3.3 s of the
flexible pendulum's 10 s at n_p = 5000).  The scatter-add is a constant sparse 0/1 matrix applied to the
stacked element values inside the CasADi function, so forward and reverse derivatives of the assembled
terms (the eigenvalue bounds' second derivatives) follow through it exactly.

:class:`Assembly` is the mutable builder; :meth:`Assembly.build` returns an ordinary
:class:`~linexport.Mechanism` (its graph made of the mapped element calls, for the paths that still read
the global expressions: the nonlinear FMUs, moving operating points), whose ``derivatives`` says
``"elements"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .errors import ModelError
from .matrices import DENSE_MAX
from .model import Mechanism, Parameter, mechanism
from .terms import Evaluator

__all__ = ["Assembly", "assembly"]

_BODY_IN = ("q", "qd", "u", "p", "t", "c")
#: An assembled model is an SX graph with its elements inlined while it has at most
#: :data:`~linexport.matrices.DENSE_MAX` coordinates (the small-model path) and its elements' instructions, summed
#: over the instances, stay within :data:`SX_INSTRUCTIONS_MAX`; otherwise an MX graph of one mapped call per
#: element type (whose generated C is one loop per type: the pendulum's nonlinear FMU at n_p = 2 was 6.7 MB of
#: C, minutes of compilation, with its four beam elements inlined).
SX_MAX = DENSE_MAX
SX_INSTRUCTIONS_MAX = 5000
_CONSTRAINT_IN = ("q", "p", "t", "c")
_OUTPUT_IN = ("q", "qd", "u", "p", "t", "c", "lam")


@dataclass(frozen=True)
class _Group:
    """One element type applied to ``count`` index sets (rows of ``at``), with per-instance data rows."""

    kind: str  # "body", "constraint" or "output"
    name: str
    function: ca.Function  # SX, inputs as _BODY_IN / _CONSTRAINT_IN / _OUTPUT_IN, outputs M, f / phi / y
    at: np.ndarray  # (count, ne) coordinate indices
    data: np.ndarray  # (count, nc)
    lam_at: np.ndarray | None = None  # outputs: (1, nl) multiplier indices

    @property
    def count(self) -> int:
        return int(self.at.shape[0])


def _standard(fun: ca.Function, names: tuple[str, ...], outs: tuple[str, ...], sizes: dict, what: str):
    """The element function with exactly the inputs ``names`` (sizes given) and outputs ``outs``, as SX."""
    if not isinstance(fun, ca.Function):
        raise ModelError(f"{what}: expected a casadi.Function, received {type(fun).__name__}")
    unknown = set(fun.name_in()) - set(names)
    if unknown:
        raise ModelError(f"{what}: inputs {sorted(unknown)} are not element inputs; expected names among "
                         f"{', '.join(names)}")
    if not set(fun.name_out()) & set(outs):
        raise ModelError(f"{what}: expected outputs named among {', '.join(outs)}, received "
                         f"{', '.join(fun.name_out())}")
    extra = set(fun.name_out()) - set(outs)
    if extra:
        raise ModelError(f"{what}: outputs {sorted(extra)} are not element outputs; expected names among "
                         f"{', '.join(outs)}")
    if not fun.is_a("SXFunction"):
        try:
            fun = fun.expand()
        except RuntimeError as exc:
            raise ModelError(f"{what}: the element function cannot be expanded to SX ({exc})") from None
    syms = {k: ca.SX.sym(k, sizes[k]) for k in names}
    for k in fun.name_in():
        if fun.size_in(k) != (sizes[k], 1) and not (sizes[k] == 0 and fun.numel_in(k) == 0):
            raise ModelError(f"{what}: input {k!r} has shape {fun.size_in(k)}, expected ({sizes[k]}, 1)")
    res = fun.call({k: syms[k] for k in fun.name_in()})
    return syms, res


def _index_rows(at, coordinates: Sequence[str], what: str) -> np.ndarray:
    n = len(coordinates)
    arr = np.asarray(at)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise ModelError(f"{what}: expected index sets as a (count, size) array of coordinate indices or names")
    if np.issubdtype(arr.dtype, np.integer):  # the fast path: integer index sets
        if arr.size and (arr.min() < 0 or arr.max() >= n):
            raise ModelError(f"{what}: coordinate index outside 0..{n - 1}")
        out = arr.astype(np.int64)
    else:
        out = _named_rows(arr.astype(object), coordinates, what)
    srt = np.sort(out, axis=1)
    if np.any(srt[:, 1:] == srt[:, :-1]):
        raise ModelError(f"{what}: an index set names one coordinate twice")
    return out


def _named_rows(arr: np.ndarray, coordinates: Sequence[str], what: str) -> np.ndarray:
    index = {c: i for i, c in enumerate(coordinates)}
    out = np.empty(arr.shape, dtype=np.int64)
    for pos, v in np.ndenumerate(arr):
        if isinstance(v, str):
            if v not in index:
                raise ModelError(f"{what}: no coordinate {v!r}")
            out[pos] = index[v]
        else:
            try:
                k = int(v)
            except (TypeError, ValueError):
                raise ModelError(f"{what}: expected coordinate indices or names, received {v!r}") from None
            if k != v or not 0 <= k < len(coordinates):
                raise ModelError(f"{what}: coordinate index {v!r} outside 0..{len(coordinates) - 1}")
            out[pos] = k
    return out


class _Scatter:
    """Global sparse matrices assembled from stacked element entries: pattern and 0/1 scatter matrix.

    ``add(rows, cols, source)`` registers entries (global row, column) with the symbolic column vector
    ``source`` of their values; :meth:`build` returns the global MX matrix whose non-zeros are
    S · vertcat(sources), S the (nnz × entries) matrix adding duplicates — the pattern the union of the
    elements' entries, in CSC order."""

    def __init__(self, shape: tuple[int, int], sym):
        self.shape, self.sym = shape, sym
        self.rows, self.cols, self.sources = [], [], []

    def add(self, rows: np.ndarray, cols: np.ndarray, source) -> None:
        if rows.size:
            self.rows.append(rows.ravel())
            self.cols.append(cols.ravel())
            self.sources.append(source)

    def build(self):
        nr, nc = self.shape
        if not self.rows:
            return self.sym(nr, nc)
        S, u_rows, colind = _scatter(np.concatenate(self.rows), np.concatenate(self.cols), self.shape)
        S = sp.csc_array(S)
        S_dm = ca.DM(ca.Sparsity(S.shape[0], S.shape[1], S.indptr.tolist(), S.indices.tolist()), S.data.tolist())
        values = ca.mtimes(S_dm, ca.vertcat(*self.sources))
        return self.sym(ca.Sparsity(nr, nc, colind.tolist(), u_rows.tolist()), values)


def _scatter(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
    """For entries at (rows, cols) of a matrix of ``shape``, duplicates allowed: the 0/1 matrix S (CSR, nnz ×
    entries) adding them into the union pattern, and that pattern's row indices and column pointers (CSC)."""
    keys = cols.astype(np.int64) * shape[0] + rows
    unique, inverse = np.unique(keys, return_inverse=True)
    S = sp.csr_array((np.ones(keys.size), (inverse, np.arange(keys.size))), shape=(unique.size, keys.size))
    u_cols, u_rows = np.divmod(unique, shape[0])
    return S, u_rows.astype(np.int32), np.searchsorted(u_cols, np.arange(shape[1] + 1)).astype(np.int32)


def _nonzeros(X, count: int, pattern: ca.Sparsity):
    """The mapped output X (count blocks side by side, each with ``pattern``) as the column of its
    non-zeros, instance after instance (CasADi's column-major order of the blocks)."""
    if X.sparsity() != ca.repmat(pattern, 1, count):
        raise ModelError("internal: a mapped element output lost its pattern")
    return ca.vec(X.nz[:]) if X.nnz() else type(X)(0, 1)


class _Step:
    """One element group in a :class:`_NumericPlan`: its mapped terms (buffers), their mapped forward
    derivative (made on first use), the global terms its outputs feed and its first multiplier row."""

    def __init__(self, group: _Group, D: ca.Function, names: tuple[str, ...], row: int):
        self.group, self.D, self.names, self.row = group, D, names, row
        self.mapped = Evaluator(D.map(group.count, "serial"))
        self._forward = None

    def forward(self) -> Evaluator:
        if self._forward is None:
            self._forward = Evaluator(self.D.forward(1).map(self.group.count, "serial"))
        return self._forward

    def arguments(self, q, qd, u, p, t, lam, data: bool = True) -> list[np.ndarray]:
        """The mapped function's inputs as its buffers take them (instance-major, shared ones repeated); the
        element data, or (``data`` False: seeds) zeros in its place."""
        g = self.group
        C = g.data.T.ravel(order="F") if data else np.zeros(g.data.size)
        if g.kind == "body":
            args = [q[g.at], qd[g.at], u, p, t, C]
        else:
            args = [q[g.at], p, t, C, lam[self.row:self.row + g.count * g.function.numel_out(0)]]
        return [_tiled(a, self.mapped.nnz_in[i]) for i, a in enumerate(args)]


class _NumericPlan:
    """Numbers for an assembly's first-order terms without a global graph: per element group a
    :class:`_Step`, per term the 0/1 matrix adding the groups' entries (instance-major, pattern order) into
    its global pattern (CSC: rows, column pointers)."""

    SHAPES = ("M", "f", "f_q", "f_qd", "f_u", "phi", "phi_q", "H")

    def __init__(self, assembled: "_Assembled"):
        n, m, nu = assembled.n, assembled.m, assembled.nu
        self.shapes = dict(zip(self.SHAPES, ((n, n), (n, 1), (n, n), (n, n), (n, nu), (m, 1), (m, n), (n, n))))
        entries = {k: ([], []) for k in self.SHAPES}
        rows = dict((id(g), r) for g, r in assembled.constraint_rows())
        steps = []
        for g in assembled.groups:
            if g.kind == "output":
                continue
            D = assembled._derivatives(g)
            if g.kind == "body":
                names, cols, r0, own = ("M", "f", "f_q", "f_qd", "f_u"), (g.at, None, g.at, g.at, None), 0, g.at
            else:
                r0, r = rows[id(g)], g.function.numel_out(0)
                names, cols = ("phi", "phi_q", "H"), (None, g.at, g.at)
                own = r0 + np.arange(g.count * r, dtype=np.int64).reshape(g.count, r)
            step = _Step(g, D, names, r0)
            for j, (name, at_cols) in enumerate(zip(names, cols)):
                pattern = D.sparsity_out(j)
                if step.mapped.fun.sparsity_out(j) != ca.repmat(pattern, 1, g.count):
                    raise ModelError("internal: a mapped element output lost its pattern")
                rr, cc = _element_entries(pattern, own if name in ("phi", "phi_q") else g.at, at_cols, 0)
                entries[name][0].append(rr.ravel())
                entries[name][1].append(cc.ravel())
            steps.append(step)
        self.groups = tuple(steps)
        self.scatter = {}
        for name, shape in self.shapes.items():
            rr, cc = (np.concatenate(x) if x else np.zeros(0, np.int64) for x in entries[name])
            self.scatter[name] = _scatter(rr, cc, shape)

    def assemble(self, results: list[list[np.ndarray]]) -> tuple:
        """The eight global terms from each step's output buffers (in its ``names`` order): csc_array, and
        1-D arrays for f and Φ.  Fresh arrays, never views of the buffers."""
        values = {k: [] for k in self.SHAPES}
        for step, res in zip(self.groups, results):
            for name, r in zip(step.names, res):
                values[name].append(r)
        out = []
        for name in self.SHAPES:
            S, indices, indptr = self.scatter[name]
            v = S @ np.concatenate(values[name]) if values[name] else np.zeros(0)
            X = sp.csc_array((v, indices.copy(), indptr.copy()), shape=self.shapes[name])
            out.append(X.toarray().ravel() if name in ("f", "phi") else X)
        return tuple(out)


def _tiled(a: np.ndarray, size: int) -> np.ndarray:
    """An input of a mapped function as its buffer wants it: ``a`` (already instance-major) where it has
    every instance's values, repeated for each instance where it is shared (u, p, t)."""
    a = np.ravel(a)
    return a if a.size == size else np.tile(a, size // max(a.size, 1))


def _element_entries(pattern: ca.Sparsity, at_rows: np.ndarray, at_cols: np.ndarray | None, col_offset=None):
    """Global (rows, cols) of every instance's structural entries (instance-major), for a block with
    ``pattern`` whose rows map through ``at_rows`` (count × pattern rows) and columns through ``at_cols``
    (count × pattern cols) or, for a column block over the inputs, fixed columns ``col_offset + j``."""
    r, c = pattern.get_triplet()
    r, c = np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64)
    rows = at_rows[:, r]
    cols = at_cols[:, c] if at_cols is not None else np.broadcast_to(col_offset + c, rows.shape)
    return rows, cols


class _Assembled:
    """The element groups of a built assembly and the global expressions made from them (the graph's
    ``assembly``: :mod:`linexport.terms` reads :meth:`first_order` and :meth:`constraint_jacobian`)."""

    def __init__(self, groups: tuple[_Group, ...], n: int, m: int, nu: int, rest: bool = False):
        self.groups, self.n, self.m, self.nu = groups, n, m, nu
        #: the variant at q̇ = 0: the body elements' terms with q̇ = 0 substituted before they are compiled
        #: (what vanishes at rest — quadratic-velocity forces, their derivatives — is then never evaluated)
        self.rest = rest
        self._derivative: dict[tuple, ca.Function] = {}

    def at_rest(self) -> "_Assembled":
        """The same elements, their derivative terms valid at q̇ = 0 only."""
        return _Assembled(self.groups, self.n, self.m, self.nu, rest=True)

    def constraint_rows(self):
        """(group, first global row) of every constraint group, in order."""
        row = 0
        for g in self.groups:
            if g.kind == "constraint":
                yield g, row
                row += g.count * g.function.numel_out(0)

    @staticmethod
    def _inputs(g: _Group, q, qd=None):
        ne = g.at.shape[1]
        flat = g.at.ravel().tolist()
        Q = ca.reshape(q[flat], ne, g.count)
        QD = ca.reshape(qd[flat], ne, g.count) if qd is not None else None
        C = ca.DM(g.data.T) if g.data.size else ca.DM(0, g.count)
        return Q, QD, C

    def _derivatives(self, g: _Group) -> ca.Function:
        """The element's own terms and dense Jacobians, one SX function per group (cached)."""
        cache_key = (id(g), "first_order")
        if cache_key in self._derivative:
            return self._derivative[cache_key]
        F = g.function
        if g.kind == "body":
            q, qd, u, p, t, c = (ca.SX.sym(k, F.size1_in(k)) for k in _BODY_IN)
            M, f = F(q, qd, u, p, t, c)
            outs = [M, f, ca.jacobian(f, q), ca.jacobian(f, qd), ca.jacobian(f, u)]
            if self.rest:  # q̇ = 0 substituted: SX folds the vanishing terms away before compilation
                outs = ca.substitute(outs, [qd], [ca.SX.zeros(qd.shape)])
            fun = ca.Function(f"{g.name}_terms", [q, qd, u, p, t, c], outs, list(_BODY_IN),
                              ["M", "f", "f_q", "f_qd", "f_u"])
        else:
            q, p, t, c = (ca.SX.sym(k, F.size1_in(k)) for k in _CONSTRAINT_IN)
            lam = ca.SX.sym("lam", F.numel_out(0))
            phi = F(q, p, t, c)
            phi_q = ca.jacobian(phi, q)
            outs = [phi, phi_q, ca.jacobian(ca.mtimes(phi_q.T, lam), q)]
            fun = ca.Function(f"{g.name}_terms", [q, p, t, c, lam], outs, [*_CONSTRAINT_IN, "lam"],
                              ["phi", "phi_q", "H"])
        self._derivative[cache_key] = fun
        return fun

    def _lam(self, g: _Group, row: int, lam):
        r = g.function.numel_out(0)
        return ca.reshape(lam[row:row + r * g.count], r, g.count)

    def base(self, q, qd, u, p, t):
        """The global M, f, Φ of Eq. 1 from the mapped element functions."""
        n, sym = self.n, type(q)
        M, f = _Scatter((n, n), sym), _Scatter((n, 1), sym)
        phis = []
        for g in self.groups:
            if g.kind == "output":
                continue
            Q, QD, C = self._inputs(g, q, qd)
            mapped = g.function.map(g.count, "serial")
            if g.kind == "body":
                # M through a function of (q, p, c) alone: an MX call depends on all its inputs
                qs, ps, cs = (ca.SX.sym(k, g.function.size1_in(k)) for k in ("q", "p", "c"))
                Ms = g.function(qs, ca.SX(g.function.size1_in("qd"), 1), ca.SX(self.nu, 1), ps, 0, cs)[0]
                Me = ca.Function(f"{g.name}_M", [qs, ps, cs], [Ms]).map(g.count, "serial")(Q, p, C)
                fe = mapped(Q, QD, u, p, t, C)[1]
                pattern = g.function.sparsity_out(0)
                M.add(*_element_entries(pattern, g.at, g.at), _nonzeros(Me, g.count, pattern))
                pattern = g.function.sparsity_out(1)
                f.add(*_element_entries(pattern, g.at, None, 0), _nonzeros(fe, g.count, pattern))
            else:
                phis.append(ca.vec(mapped(Q, p, t, C)))
        return M.build(), f.build(), ca.vertcat(*phis) if phis else sym(0, 1)

    def first_order(self, q, qd, u, p, t, lam, *, bodies: bool = True):
        """M, f, f_q, f_q̇, f_u, Φ, Φ_q, H(λ) (those of :func:`linexport.terms.first_order_terms`), assembled;
        without ``bodies`` the body elements are left out (their terms empty: for Φ_q alone)."""
        n, m, nu, sym = self.n, self.m, self.nu, type(q)
        mats = {k: _Scatter(s, sym) for k, s in (("M", (n, n)), ("f", (n, 1)), ("f_q", (n, n)), ("f_qd", (n, n)),
                                             ("f_u", (n, nu)), ("phi_q", (m, n)), ("H", (n, n)))}
        phis = []
        rows = dict((id(g), r) for g, r in self.constraint_rows())
        for g in self.groups:
            if g.kind == "output" or (g.kind == "body" and not bodies):
                continue
            Q, QD, C = self._inputs(g, q, qd)
            D = self._derivatives(g)
            mapped = D.map(g.count, "serial")
            if g.kind == "body":
                outs = mapped(Q, QD, u, p, t, C)
                for name, X, cols in (("M", outs[0], g.at), ("f", outs[1], None), ("f_q", outs[2], g.at),
                                      ("f_qd", outs[3], g.at), ("f_u", outs[4], None)):
                    pattern = D.sparsity_out(name)
                    mats[name].add(*_element_entries(pattern, g.at, cols, 0), _nonzeros(X, g.count, pattern))
            else:
                r0 = rows[id(g)]
                r = g.function.numel_out(0)
                phi_e, phi_q_e, H_e = mapped(Q, p, t, C, self._lam(g, r0, lam))
                phis.append(ca.vec(phi_e))
                own = r0 + np.arange(g.count * r, dtype=np.int64).reshape(g.count, r)
                pattern = D.sparsity_out("phi_q")
                rr, cc = _element_entries(pattern, own, g.at)
                mats["phi_q"].add(rr, cc, _nonzeros(phi_q_e, g.count, pattern))
                pattern = D.sparsity_out("H")
                rr, cc = _element_entries(pattern, g.at, g.at)
                mats["H"].add(rr, cc, _nonzeros(H_e, g.count, pattern))
        f = mats["f"].build()
        phi = ca.vertcat(*phis) if phis else sym(0, 1)
        return (mats["M"].build(), ca.densify(f), mats["f_q"].build(), mats["f_qd"].build(), mats["f_u"].build(),
                phi, mats["phi_q"].build(), mats["H"].build())

    def first_order_values(self, values: Sequence[np.ndarray], k: np.ndarray | None = None) -> tuple:
        """:meth:`first_order`'s eight terms at numeric ``values`` (q, q̇, u, p, t, λ), as numbers: each element
        group's terms (its own SX function, mapped, evaluated into buffers) scatter-added into the global
        patterns by a constant 0/1 matrix — the large models' path, where the global MX function of
        :meth:`first_order` cost 1.2 s to build and 33 ms per call for the pendulum at n_p = 10,000
        (this: 0.41 s for the plan and its first call, once, and 31 ms per call, 20 of them the elements' own
        evaluation).  With ``k`` (penalty gains) λ = k ∘ Φ(q) is taken instead of the
        values' λ (the penalty terms, Eq. 15 at rest), and returned after the terms.  Returns (M, f, f_q,
        f_q̇, f_u, Φ, Φ_q, H) as ``csc_array`` and 1-D arrays."""
        q, qd, u, p, t, lam = (np.ravel(np.asarray(v, dtype=float)) for v in values)
        plan = self._plan()
        if k is not None:  # Φ first (constraint groups only, their H unused), then λ = kΦ
            parts = []
            for step in plan.groups:
                if step.group.kind == "constraint":
                    step.mapped.evaluate(*step.arguments(q, qd, u, p, t, np.zeros(self.m)))
                    parts.append(step.mapped.nonzeros[0])
            lam = np.asarray(k, dtype=float) * (np.concatenate(parts) if parts else np.zeros(0))
        for step in plan.groups:
            step.mapped.evaluate(*step.arguments(q, qd, u, p, t, lam))
        out = plan.assemble([step.mapped.nonzeros for step in plan.groups])
        return (*out, lam) if k is not None else out

    def first_order_derivative(self, values: Sequence[np.ndarray], seeds: Sequence[np.ndarray]) -> tuple:
        """The directional derivative of :meth:`first_order`'s eight terms at numeric ``values`` (q, q̇, u, p,
        t, λ) along ``seeds`` (the same six), as numbers: each element group's forward derivative (CasADi's
        ``forward(1)`` of its own SX function, mapped, evaluated into buffers) scatter-added as in
        :meth:`first_order_values` — never a derivative of the global graph (on the pendulum at
        n_p = 10,000, CasADi's forward of the assembled graph took 0.62 s to build)."""
        q, qd, u, p, t, lam = (np.ravel(np.asarray(v, dtype=float)) for v in values)
        dq, dqd, du, dp, dt, dlam = (np.ravel(np.asarray(v, dtype=float)) for v in seeds)
        plan = self._plan()
        results = []
        for step in plan.groups:
            flat = step.arguments(q, qd, u, p, t, lam)
            step.mapped.evaluate(*flat)
            forward = step.forward()
            k = len(flat)  # the forward function's nominal outputs: CasADi leaves the unused ones empty
            nominal = [res if forward.nnz_in[k + j] else res[:0] for j, res in enumerate(step.mapped.nonzeros)]
            seeds_flat = step.arguments(dq, dqd, du, dp, dt, dlam, data=False)
            forward.evaluate(*flat, *nominal, *seeds_flat)
            results.append(forward.nonzeros)
        return plan.assemble(results)

    def _plan(self) -> "_NumericPlan":
        """The numeric evaluation plan (:class:`_NumericPlan`), made once per assembly."""
        plan = self._derivative.get("numeric plan")
        if plan is None:
            plan = self._derivative["numeric plan"] = _NumericPlan(self)
        return plan

    def constraint_rates(self, q, qd, p, t):
        """Φ, Φ̇ = Φ_q q̇ + Φ_t and γ = −(Φ̇_q q̇ + Φ̇_t), each constraint element's own, stacked."""
        parts = ([], [], [])
        for g, _ in self.constraint_rows():
            key = (id(g), "rates")
            if key not in self._derivative:
                F = g.function
                qs, ps, ts, cs, qds = (ca.SX.sym(k, F.size1_in(k)) for k in (*_CONSTRAINT_IN, "q"))
                phi = F(qs, ps, ts, cs)
                phi_dot = ca.jtimes(phi, qs, qds) + ca.jacobian(phi, ts)
                gamma = -(ca.jtimes(phi_dot, qs, qds) + ca.jacobian(phi_dot, ts))
                self._derivative[key] = ca.Function(f"{g.name}_rates", [qs, qds, ps, ts, cs], [phi, phi_dot, gamma])
            Q, QD, C = self._inputs(g, q, qd)
            for part, X in zip(parts, self._derivative[key].map(g.count, "serial")(Q, QD, p, t, C)):
                part.append(ca.vec(X))
        return tuple(ca.vertcat(*x) if x else type(q)(0, 1) for x in parts)

    def constraint_jacobian(self, q, p, t):
        """Φ_q, assembled from the constraint elements alone (for :func:`linexport.terms.phi_q_directions` and
        the penalty and index-1 ODEs: no body element is evaluated for it)."""
        sym = type(q)
        return self.first_order(q, sym(self.n, 1), sym(self.nu, 1), p, t, sym(self.m, 1), bodies=False)[6]


class Assembly:
    """A mutable description of a mechanism as element contributions; :meth:`build` makes the
    :class:`~linexport.Mechanism`.

    Parameters
    ----------
    name : str
        The mechanism's name (an identifier).
    coordinates : sequence of str
        Names of the n coordinates.
    q_guess : sequence of float
        Default initial guess for the static equilibrium.
    inputs : sequence of str, optional
        Names of the inputs u (every element function receives all of them).
    parameters : sequence of Parameter, optional
        Symbolic parameters (every element function receives all of them, as ``p``).
    structure : mapping, optional
        Structural options that shaped the model (reported).

    Element functions are ``casadi.Function`` objects with named inputs among ``q`` (the element's
    coordinates, in the order of its index set), ``qd``, ``u``, ``p``, ``t`` and ``c`` (the instance's data
    row: constants that differ between instances, such as an element's position along a beam), and named
    outputs: ``M`` and/or ``f`` for :meth:`body`, ``phi`` for :meth:`constraint`, ``y`` for :meth:`output`.
    They must be expandable to SX (CasADi's scalar graph).
    """

    def __init__(self, name: str, coordinates: Sequence[str], q_guess: Sequence[float], *,
                 inputs: Sequence[str] = (), parameters: Sequence[Parameter] = (),
                 structure: Mapping[str, Any] | None = None):
        self.name = name
        self.coordinates = tuple(coordinates)
        self.q_guess = q_guess
        self.inputs = tuple(inputs)
        self.parameters = tuple(parameters)
        self.structure = dict(structure or {})
        self._groups: list[_Group] = []

    def _sizes(self, ne: int, nc: int) -> dict:
        return {"q": ne, "qd": ne, "u": len(self.inputs), "p": len(self.parameters), "t": 1, "c": nc}

    def _group(self, kind, function, at, data, name, names, outs, lam_at=None):
        if name is None:
            name = function.name() if isinstance(function, ca.Function) else kind
        what = f"{kind} element {name!r}"
        at = _index_rows(at, self.coordinates, what)
        count, ne = at.shape
        data = np.zeros((count, 0)) if data is None else np.asarray(data, dtype=float)
        if data.ndim == 1:
            data = data[:, None] if count > 1 or data.size != 1 else data[None, :]
        if data.shape[0] != count or not np.all(np.isfinite(data)):
            raise ModelError(f"{what}: expected finite data with one row per index set ({count}), received "
                             f"shape {data.shape}")
        sizes = self._sizes(ne, data.shape[1])
        if lam_at is not None:
            sizes["lam"] = len(lam_at)
        else:
            sizes["lam"] = 0
        syms, res = _standard(function, names, outs, sizes, what)
        if kind == "body":
            M = res.get("M", ca.SX(ne, ne))
            f = res.get("f", ca.SX(ne, 1))
            if M.shape != (ne, ne) or f.shape != (ne, 1):
                raise ModelError(f"{what}: expected M ({ne}, {ne}) and f ({ne}, 1), received {M.shape} and "
                                 f"{f.shape}")
            for other in ("qd", "u"):
                if syms[other].numel() and ca.depends_on(M, syms[other]):
                    raise ModelError(f"{what}: M must not depend on {other}")
            std = ca.Function(name, [syms[k] for k in _BODY_IN], [M, f], list(_BODY_IN), ["M", "f"])
        elif kind == "constraint":
            phi = ca.vec(res["phi"])
            std = ca.Function(name, [syms[k] for k in _CONSTRAINT_IN], [phi], list(_CONSTRAINT_IN), ["phi"])
        else:
            y = res["y"]
            if y.numel() != 1:
                raise ModelError(f"{what}: expected a scalar output y, received shape {y.shape}")
            std = ca.Function(name, [syms[k] for k in _OUTPUT_IN], [y], list(_OUTPUT_IN), ["y"])
        lam_idx = None if lam_at is None else np.asarray(lam_at, dtype=np.int64).reshape(1, -1)
        self._groups.append(_Group(kind, name, std, at, data, lam_idx))

    def body(self, function: ca.Function, at, *, data=None, name: str | None = None) -> None:
        """Add a body (or force) element: mass block ``M`` and/or forces ``f`` on the coordinates ``at``.

        ``at`` is one index set (a sequence of coordinate indices or names) or ``count`` of them (a
        count × size array: the function is mapped over the rows); ``data`` the instances' constants
        (count × nc), the function's input ``c``."""
        self._group("body", function, at, data, name, _BODY_IN, ("M", "f"))

    def constraint(self, function: ca.Function, at, *, data=None, name: str | None = None) -> None:
        """Add constraint rows ``phi`` (a column) on the coordinates ``at``, per instance, in order."""
        self._group("constraint", function, at, data, name, _CONSTRAINT_IN, ("phi",))

    def output(self, name: str, function: ca.Function, at, *, data=None, lam_at: Sequence[int] | None = None
               ) -> None:
        """Add a scalar output ``y`` of the coordinates ``at`` (one index set), and of the multipliers
        ``lam_at`` (constraint rows) if the function takes ``lam`` (a reaction: linearized by RCS only)."""
        if any(g.kind == "output" and g.name == name for g in self._groups):
            raise ModelError(f"output {name!r} exists already; expected a new output name")
        self._group("output", function, at, data, name, _OUTPUT_IN, ("y",), lam_at)

    def build(self, **values: float) -> Mechanism:
        """The :class:`~linexport.Mechanism` (``derivatives == "elements"``), with these parameter values."""
        n, nu, npar = len(self.coordinates), len(self.inputs), len(self.parameters)
        # small models: an SX graph, the element calls inlined (the MX calls' overhead cost 18 % of a bounded
        # MCS linearization of the four-bar at N = 1); large ones: MX, one mapped call per element type
        inlined = sum(g.count * g.function.n_instructions() for g in self._groups)
        sym = ca.SX if n <= SX_MAX and inlined <= SX_INSTRUCTIONS_MAX else ca.MX
        q, qd = sym.sym("q", n), sym.sym("qd", n)
        u, p, t = sym.sym("u", nu), sym.sym("p", npar), sym.sym("t")
        groups = tuple(self._groups)
        m = sum(g.count * g.function.numel_out(0) for g in groups if g.kind == "constraint")
        for g in groups:
            if g.kind == "output" and g.lam_at is not None and (g.lam_at.min() < 0 or g.lam_at.max() >= m):
                raise ModelError(f"output {g.name!r}: multiplier index outside 0..{m - 1}")
        assembled = _Assembled(groups, n, m, nu)
        M, f, phi = assembled.base(q, qd, u, p, t)
        lam = sym.sym("lam", m)
        outputs = {}
        for g in groups:
            if g.kind == "output":
                Q, QD, C = assembled._inputs(g, q, qd)
                L = lam[g.lam_at.ravel().tolist()] if g.lam_at is not None else sym(0, 1)
                outputs[g.name] = g.function(Q, QD, u, p, t, C, L)
        mech = mechanism(self.name, q=q, qd=qd, M=M, f=ca.densify(f), phi=phi, u=u, inputs=self.inputs, p=p,
                         parameters=self.parameters, t=t, coordinates=self.coordinates, q_guess=self.q_guess,
                         outputs=outputs, lam=lam, structure=self.structure)
        mech.graph.assembly = assembled
        return mech.with_parameters(**values) if values else mech


def assembly(name: str, coordinates: Sequence[str], q_guess: Sequence[float], **options) -> Assembly:
    """A new :class:`Assembly` (the factory beside the class)."""
    return Assembly(name, coordinates, q_guess, **options)
