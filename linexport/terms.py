r"""Exact derivative terms of the equations of motion, as cached CasADi functions.

This module holds the derivatives every linearization method builds on
(the methods' own contract is :mod:`linexport.linearize.method`): each function below is built once per mechanism graph
(shared by every parameter value), evaluates all the terms a method needs in
a single call, and returns its matrices as ``scipy.sparse.csc_array`` whose
pattern comes from CasADi's sparsity (always that one type, see
:mod:`linexport.matrices`) and its vectors as 1-D arrays.  All derivatives are CasADi's algorithmic
differentiation; no finite differences are used anywhere in linexport.

Notation follows the paper (Gonzalez et al. 2017): :math:`\mathbf f_{\mathbf q}
= \partial\mathbf f/\partial\mathbf q`, and

.. math:: \mathbf H(\boldsymbol\lambda) =
   \frac{\partial(\boldsymbol\Phi_{\mathbf q}^{\mathrm T}\boldsymbol\lambda)}{\partial\mathbf q}
   = \sum_i \lambda_i \nabla^2\Phi_i ,

the term :math:`\partial\boldsymbol\Phi_{\mathbf q}^{\mathrm T}/\partial\mathbf q\,\boldsymbol\lambda`
of Eqs. 10, 15, 17 and 18.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .model import Mechanism

__all__ = [
    "Evaluator",
    "FirstOrderTerms",
    "jacobian",
    "first_order_terms",
    "first_order_terms_derivative",
    "first_order_directions",
    "first_order_terms_batch",
    "eigen_gradients",
    "phi_q_directions",
    "first_order_directions_batch",
    "BATCH_WIDTH",
    "BATCH_WIDTH_LARGE",
    "eigen_gradients_batch",
    "phi_q_direction_norms_batch",
    "mass_acceleration_jacobian",
    "output_terms",
    "penalty_first_order_terms",
    "constraint_rates",
    "penalty_function",
    "penalty_ode_function",
    "index1_ode_function",
    "projected_function",
    "reverse_mode_cheap",
]


class Evaluator:
    """A ``casadi.Function`` evaluated into preallocated NumPy buffers.

    Uses CasADi's zero-copy ``Function.buffer`` interface (about 10× less
    call overhead than ``Function.__call__`` with ``DM`` conversion).  Column
    outputs named in ``vectors`` come back as 1-D arrays, matrix outputs as
    ``csc_array`` with CasADi's sparsity pattern.  Results are fresh arrays,
    never views of the buffers.  Not thread-safe (one buffer per function).
    """

    def __init__(self, fun: ca.Function, vectors: tuple[str, ...] = ()):
        self.fun = fun
        self._vectors = vectors
        self._buffer, self._eval = fun.buffer()
        #: the inputs' numbers of non-zeros (what :meth:`evaluate` takes for each)
        self.nnz_in = [fun.nnz_in(i) for i in range(fun.n_in())]
        self._args = [np.zeros(k) for k in self.nnz_in]
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        self._res = [np.zeros(fun.nnz_out(j)) for j in range(fun.n_out())]
        for j, r in enumerate(self._res):
            self._buffer.set_res(j, memoryview(r))
        self._pattern_cache = None
        self._flat = None

    @property
    def _patterns(self) -> list:
        """(shape, rows, column pointers, is_vector) per output, made on first use (a caller that only reads
        :attr:`nonzeros` never pays for converting CasADi's patterns: 0.1 s for the pendulum at n_p = 10,000)."""
        if self._pattern_cache is None:
            self._pattern_cache = []
            for j in range(self.fun.n_out()):
                spj = self.fun.sparsity_out(j)
                colind, row = spj.get_ccs()
                self._pattern_cache.append((spj.shape, np.array(row, dtype=np.int32), np.array(colind, dtype=np.int32),
                                            self.fun.name_out(j) in self._vectors))
        return self._pattern_cache

    def dense(self, *args) -> list[np.ndarray]:
        """The outputs as dense 2-D arrays (no scipy.sparse object: for small models' hot paths)."""
        for buf, a in zip(self._args, args):
            buf[:] = np.ravel(a)
        self._eval()
        if self._flat is None:  # each nonzero's place in the row-major dense array, once
            self._flat = [np.asarray(rw, dtype=np.int64) * sh[1] + np.repeat(np.arange(sh[1]), np.diff(ci))
                          for sh, rw, ci, _ in self._patterns]
        out = []
        for r, (shape, _, _, _), flat in zip(self._res, self._patterns, self._flat):
            d = np.zeros(shape[0] * shape[1])
            d[flat] = r
            out.append(d.reshape(shape))
        return out

    @property
    def nonzeros(self) -> list[np.ndarray]:
        """The output buffers: each output's non-zeros in its sparsity's order, overwritten by every call."""
        return self._res

    def evaluate(self, *args) -> None:
        """Evaluate into the buffers only (:attr:`nonzeros`, for a caller that reads them)."""
        for buf, a in zip(self._args, args):
            buf[:] = np.ravel(a)
        self._eval()

    def dense_terms(self, *args) -> list:
        """As :meth:`__call__`, with the matrix outputs dense (:meth:`dense`, vectors 1-D)."""
        out = self.dense(*args)
        return [o.reshape(-1) if is_vector else o for o, (_, _, _, is_vector) in zip(out, self._patterns)]

    def __call__(self, *args) -> list:
        for buf, a in zip(self._args, args):
            buf[:] = np.ravel(a)
        self._eval()
        out = []
        for r, (shape, row, colind, is_vector) in zip(self._res, self._patterns):
            if is_vector:
                v = np.zeros(shape[0])
                v[row] = r
                out.append(v)
            else:
                out.append(sp.csc_array((r.copy(), row, colind), shape=shape))
        return out


def _cached_on(graph, key: tuple, build, vectors: tuple[str, ...] = ()) -> Evaluator:
    functions = graph.functions
    if key not in functions:
        functions[key] = Evaluator(build(graph), vectors)
    return functions[key]


def _cached(mech: Mechanism, key: tuple, build, vectors: tuple[str, ...] = (), qd=None) -> Evaluator:
    """The Evaluator of ``build`` on the mechanism's graph — on its at-rest variant where ``qd`` is given and
    zero (:func:`_graph`)."""
    return _cached_on(_graph(mech, qd), key, build, vectors)


def _graph(mech: Mechanism, qd=None):
    """The graph whose derived functions serve at velocity ``qd``: for an assembled model at rest (q̇ = 0
    exactly), the variant whose element terms leave out what vanishes there — the quadratic-velocity forces
    and their derivatives, 92 % of the flexible beam element's operations (:meth:`_Graph.at_rest`); else the
    graph itself."""
    if qd is None or mech.graph.assembly is None or np.any(np.asarray(qd) != 0):
        return mech.graph
    return mech.graph.at_rest()


def _pattern(sp_: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    colind, row = sp_.get_ccs()
    col = np.repeat(np.arange(sp_.size2()), np.diff(colind))
    return np.array(row, dtype=np.int64), col


def jacobian(expr, x, dense_factor: float = 8.0):
    r"""Exact Jacobian ∂expr/∂x by CasADi AD, with dense rows and columns split off.

    CasADi compresses a sparse Jacobian by colouring either its columns
    (forward mode) or its rows (reverse mode).  Multibody models in floating
    frames have both dense rows (a reference coordinate's equation depends on
    every elastic coordinate) and dense columns, so either colouring needs
    about n directions.  This routine computes the dense rows in reverse mode,
    the dense columns in forward mode (:func:`casadi.jtimes`), and the
    remaining sparse part by forward mode with a column colouring of its own
    pattern — a few dozen directions instead of n — and reassembles the exact
    sparse Jacobian.  A row or column is dense if it has more than
    ``dense_factor`` times the median count of non-zeros (and at least 32).
    """
    sp_ = ca.jacobian_sparsity(expr, x)
    nr, nc = sp_.shape
    row, col = _pattern(sp_)
    if isinstance(expr, ca.SX) or row.size == 0 or min(nr, nc) < 64:
        return ca.jacobian(expr, x)
    row_nnz = np.bincount(row, minlength=nr)
    col_nnz = np.bincount(col, minlength=nc)
    limit_r = max(32.0, dense_factor * np.median(row_nnz[row_nnz > 0]))
    limit_c = max(32.0, dense_factor * np.median(col_nnz[col_nnz > 0]))
    dense_rows = np.flatnonzero(row_nnz > limit_r)
    dense_cols = np.flatnonzero(col_nnz > limit_c)
    if dense_rows.size == 0 and dense_cols.size == 0:
        return ca.jacobian(expr, x)
    is_dr = np.zeros(nr, bool)
    is_dr[dense_rows] = True
    is_dc = np.zeros(nc, bool)
    is_dc[dense_cols] = True
    parts = []
    if dense_rows.size:  # reverse mode on the dense rows
        Jr = ca.jacobian(expr[dense_rows.tolist()], x)
        P = ca.DM(ca.Sparsity.triplet(nr, dense_rows.size, dense_rows.tolist(), list(range(dense_rows.size))),
                  1.0)
        parts.append(ca.mtimes(P, Jr))
    if dense_cols.size:  # forward mode on the dense columns, without the dense rows
        keep = ~is_dr[row] & is_dc[col]
        seeds = ca.DM(ca.Sparsity.triplet(nc, dense_cols.size, dense_cols.tolist(), list(range(dense_cols.size))),
                      1.0)
        Jc = ca.densify(ca.jtimes(expr, x, seeds))
        k = {c: i for i, c in enumerate(dense_cols)}
        lin = [int(r + nr * k[c]) for r, c in zip(row[keep], col[keep])]
        parts.append(ca.MX(ca.Sparsity.triplet(nr, nc, row[keep].tolist(), col[keep].tolist()), Jc.nz[lin]))
    keep = ~is_dr[row] & ~is_dc[col]
    if np.any(keep):  # forward mode with a column colouring of the remaining pattern
        rest = ca.Sparsity.triplet(nr, nc, row[keep].tolist(), col[keep].tolist())
        coloring = rest.uni_coloring(rest.T)  # nc x colours, one 1 per column of rest (colours its columns)
        c_row, c_col = _pattern(coloring)
        color = np.empty(nc, dtype=np.int64)
        color[c_row] = c_col
        own = ~is_dc[c_row]  # the dense columns were done above: leave them out of the seeds
        seeds = ca.DM(ca.Sparsity.triplet(nc, coloring.size2(), c_row[own].tolist(), c_col[own].tolist()), 1.0)
        Jk = ca.densify(ca.jtimes(expr, x, seeds))
        r_rest, k_rest = _pattern(rest)
        lin = (r_rest + nr * color[k_rest]).tolist()
        parts.append(ca.MX(rest, Jk.nz[lin]))
    return sum(parts[1:], parts[0])


def reverse_mode_cheap(mech: Mechanism) -> bool:
    """Whether a reverse-mode sweep costs about a forward one: on SX graphs and element-assembled models
    (whose reverse mode runs through the small SX element functions); on a hand-written MX graph, AD through
    its function calls takes dense seeds and costs far more."""
    return isinstance(mech.graph.q, ca.SX) or mech.graph.assembly is not None


def _symbols(graph):
    """The graph's own symbols (q, q̇, u, p, t) and a fresh multiplier symbol.

    Derived functions differentiate the user's expressions directly rather
    than calls of the base functions: for MX graphs, AD through a function
    call evaluates the callee's derivative functions with dense seeds, which
    is 60× slower for the flexible pendulum at n_p = 2000.
    """
    return graph.q, graph.qd, graph.u, graph.p, graph.t, graph.sym.sym("lam", graph.phi.numel())


@dataclass(frozen=True)
class FirstOrderTerms:
    """The terms shared by every method at a given state (Eqs. 16–18).

    Matrices are ``scipy.sparse.csc_array`` with CasADi's sparsity pattern, or dense arrays where
    evaluated with ``dense`` (the small-model path, :func:`linexport.matrices.use_dense`).

    Attributes
    ----------
    M : sparse (n, n)
        Mass matrix.
    f : ndarray (n,)
        Applied and velocity-dependent forces.
    f_q, f_qd, f_u : sparse
        Their Jacobians with respect to q, q̇ and u.
    phi : ndarray (m,)
        Constraint values.
    phi_q : sparse (m, n)
        Constraint Jacobian.
    H : sparse (n, n)
        ∂(Φ_qᵀλ)/∂q at the λ that was passed.
    """

    M: sp.csc_array
    f: np.ndarray
    f_q: sp.csc_array
    f_qd: sp.csc_array
    f_u: sp.csc_array
    phi: np.ndarray
    phi_q: sp.csc_array
    H: sp.csc_array


def _first_order_expressions(graph) -> tuple:
    """The symbols (q, q̇, u, p, t, λ) and the expressions M, f, f_q, f_q̇, f_u, Φ, Φ_q, H(λ) of
    :func:`first_order_terms` (also differentiated again by :func:`eigen_gradients`)."""
    q, qd, u, p, t, lam = _symbols(graph)
    if graph.assembly is not None:  # assembled from the elements' own derivatives (linexport.assembly)
        return (q, qd, u, p, t, lam), graph.assembly.first_order(q, qd, u, p, t, lam)
    M, f, phi = graph.M, graph.f, graph.phi
    phi_q = jacobian(phi, q)
    H = jacobian(ca.mtimes(phi_q.T, lam), q)
    return (q, qd, u, p, t, lam), (M, f, jacobian(f, q), jacobian(f, qd), jacobian(f, u), phi, phi_q, H)


def _build_first_order(graph) -> ca.Function:
    args, outs = _first_order_expressions(graph)
    return ca.Function(
        "first_order_terms",
        list(args),
        list(outs),
        ["q", "qd", "u", "p", "t", "lam"],
        ["M", "f", "f_q", "f_qd", "f_u", "Phi", "Phi_q", "H"],
    )


def first_order_terms(mech: Mechanism, q, qd, u, t, lam, *, dense: bool = False) -> FirstOrderTerms:
    """Evaluate M, f and the first derivatives of f and Φ, plus H(λ), in one call.

    These are all the terms the three methods need at a static operating
    point (Eqs. 16–18 of the paper), and all the RCS method needs at any
    operating point except ∂(M q̈)/∂q (see :func:`mass_acceleration_jacobian`).
    With ``dense`` the matrices are dense arrays (the small-model path of
    :mod:`linexport.matrices`: no scipy.sparse object, 10x less overhead).
    """
    graph = _graph(mech, qd)
    if _numeric_assembly(graph) and not dense:  # a large assembled model: element by element, in numbers
        return FirstOrderTerms(*graph.assembly.first_order_values((q, qd, u, mech.parameter_values, t, lam)))
    fun = _cached(mech, ("first_order",), _build_first_order, ("f", "Phi"), qd)
    args = (q, qd, u, mech.parameter_values, t, lam)
    return FirstOrderTerms(*(fun.dense_terms(*args) if dense else fun(*args)))


def _numeric_assembly(graph) -> bool:
    """Whether the first-order and penalty terms of this graph are evaluated element by element in numbers
    (:meth:`linexport.assembly._Assembled.first_order_values`): an assembled model above the size whose
    elements are inlined into one SX graph (large models, MX maps); small ones keep the compiled SX
    function, whose call costs microseconds."""
    return graph.assembly is not None and graph.sym is ca.MX


def _dm_to(x, vector: bool):
    if vector:
        return np.array(ca.densify(x), dtype=float).reshape(-1)
    colind, row = x.sparsity().get_ccs()
    return sp.csc_array((np.array(x.nonzeros(), dtype=float), np.array(row), np.array(colind)), shape=x.shape)


def first_order_terms_derivative(mech: Mechanism, q, qd, u, t, lam, dq, dp, dlam) -> FirstOrderTerms:
    """The directional derivative of :func:`first_order_terms` along (dq, dp, dλ), by forward-mode AD.

    Exact (CasADi's forward derivative of the same compiled function; for an assembled model each element's,
    scatter-added: :meth:`linexport.assembly._Assembled.first_order_derivative`): used for the eigenvalue
    sensitivities through the equilibrium (:mod:`linexport.study.sensitivity`), where dq and dλ come from
    the implicit function theorem and dp is a unit parameter direction.
    """
    graph = _graph(mech, qd)
    p = mech.parameter_values
    if graph.assembly is not None:  # by element, scatter-added: no derivative of the global graph
        zero = np.zeros
        return FirstOrderTerms(*graph.assembly.first_order_derivative(
            (q, qd, u, p, t, lam), (dq, zero(np.size(qd)), zero(np.size(u)), dp, zero(1), dlam)))
    ev = _cached(mech, ("first_order",), _build_first_order, ("f", "Phi"), qd)
    key = ("first_order", "forward")
    functions = graph.functions
    if key not in functions:
        functions[key] = ev.fun.forward(1)
    fwd = functions[key]
    args = [q, qd, u, p, t, lam]
    nominal = ev.fun.call(args)
    zero = [np.zeros(np.size(a)) for a in args]
    seeds = [dq, zero[1], zero[2], dp, zero[4], dlam]
    out = fwd.call([*args, *nominal, *seeds])
    names = ev.fun.name_out()
    return FirstOrderTerms(*[_dm_to(o, name in ("f", "Phi")) for o, name in zip(out, names)])


def _build_penalty_first_order(graph) -> ca.Function:
    q, qd, u, p, t, _ = _symbols(graph)
    k = graph.sym.sym("k", graph.phi.numel())
    # a thin wrapper around the compiled first-order function (no derivative is built again)
    terms = _cached_on(graph, ("first_order",), _build_first_order, ("f", "Phi")).fun
    lam = k * graph.phi  # λ = Ξ Ω Φ, Eq. 11 at rest
    outs = terms(q, qd, u, p, t, lam)
    return ca.Function("penalty_first_order_terms", [q, qd, u, p, t, k], [*outs, lam],
                       ["q", "qd", "u", "p", "t", "k"], [*terms.name_out(), "lam"])


#: :func:`first_order_directions` evaluates this many forward directions per call (one compiled forward
#: function per graph, whatever the number of directions; a static point's bounds need 1-33; building it
#: costs in proportion, 0.6 s for 16 on the flexible pendulum's MX graph at n_p = 50).
DIRECTIONS_PER_CALL = 8


def _first_order_forward(mech: Mechanism, penalty: bool = False, qd=None) -> tuple[Evaluator, Evaluator]:
    """The (penalty) first-order function and its forward derivative along :data:`DIRECTIONS_PER_CALL`
    directions, one per graph (the directions go in fixed-width chunks); ``reads`` on the latter: which
    nominal outputs it reads (CasADi declares the others empty)."""
    key = ("penalty_first_order",) if penalty else ("first_order",)
    build = _build_penalty_first_order if penalty else _build_first_order
    ev = _cached(mech, key, build, ("f", "Phi", "lam") if penalty else ("f", "Phi"), qd)
    fkey = (*key, "forward", DIRECTIONS_PER_CALL)
    functions = _graph(mech, qd).functions
    if fkey not in functions:
        fwd = Evaluator(ev.fun.forward(DIRECTIONS_PER_CALL))
        n_in = ev.fun.n_in()
        fwd.reads = [fwd.fun.sparsity_in(n_in + i).nnz() > 0 for i in range(ev.fun.n_out())]
        functions[fkey] = fwd
    return ev, functions[fkey]


def first_order_directions(mech: Mechanism, q, qd, u, t, lam, directions, *, penalty: bool = False) -> dict:
    """Directional derivatives of :func:`first_order_terms` along each row dq of ``directions`` (k × n), in
    one call of CasADi's forward mode with k directions (exact; q̇, u, p, t and λ fixed), as dense stacks:
    ``{"M": (k, n, n), "f": (k, n), "f_q": …, "Phi": (k, m), "Phi_q": (k, m, n), "H": (k, n, n)}``.

    With ``penalty``, of :func:`penalty_first_order_terms` instead (``lam`` is then its ``k`` = ΞΩ, and H
    follows the penalty multipliers k ∘ Φ(q) as q moves).  Used by the eigenvalue bounds' propagation of
    the operating point's possible error (:mod:`linexport.linearize.bounds`); dense, so for the models
    below :data:`~linexport.matrices.DENSE_MAX` rows.  With more directions than coordinates, those along
    the n unit vectors are combined (the derivative is linear in the direction; the four-bar's 10 in one
    call of 5).
    """
    D = np.atleast_2d(np.asarray(directions, dtype=float))
    n = D.shape[1]
    if D.shape[0] > n:  # more directions than coordinates: the n unit ones, combined (the map is linear)
        unit = first_order_directions(mech, q, qd, u, t, lam, np.eye(n), penalty=penalty)
        return {name: (D @ x.reshape(n, -1)).reshape(D.shape[0], *x.shape[1:]) for name, x in unit.items()}
    ev, fwd = _first_order_forward(mech, penalty, qd)
    k = D.shape[0]
    args = [q, qd, u, mech.parameter_values, t, lam]
    if any(fwd.reads):
        ev.evaluate(*args)
    nominal = [r if reads else np.zeros(0) for r, reads in zip(ev.nonzeros, fwd.reads)]
    seeds = [np.zeros(np.size(a) * DIRECTIONS_PER_CALL) for a in args]
    names = ev.fun.name_out()[:8]
    parts = {name: [] for name in names}
    for start in range(0, k, DIRECTIONS_PER_CALL):
        chunk = D[start:start + DIRECTIONS_PER_CALL]
        width_k = chunk.shape[0]
        seed = np.zeros((DIRECTIONS_PER_CALL, n))
        seed[:width_k] = chunk
        seeds[0] = seed  # (n, B) column-major: the rows of the chunk, one after the other
        out = fwd.dense(*args, *nominal, *seeds)
        for o, name in zip(out[:8], names):
            rows, width = o.shape[0], o.shape[1] // DIRECTIONS_PER_CALL
            parts[name].append(o.reshape(rows, DIRECTIONS_PER_CALL, width).transpose(1, 0, 2)[:width_k])
    stacks = {}
    for name in names:
        dense = parts[name][0] if len(parts[name]) == 1 else (np.concatenate(parts[name]) if parts[name]
                                                               else np.zeros((0, 0, 0)))
        stacks[name] = dense[:, :, 0] if name in ("f", "Phi") else dense
    return stacks


def penalty_first_order_terms(mech: Mechanism, q, qd, u, t, k, *, dense: bool = False
                              ) -> tuple[FirstOrderTerms, np.ndarray]:
    """The first-order terms with H evaluated at the penalty multipliers λ = k ∘ Φ(q), in one call.

    ``k`` is the diagonal of Ξ Ω.  Used by the penalty equilibrium (Eq. 12 at
    rest) and the static UCS linearization (Eq. 18), which would otherwise
    need one call for Φ and a second for H(λ).  ``dense`` as for :func:`first_order_terms`.
    """
    graph = _graph(mech, qd)
    if _numeric_assembly(graph) and not dense:
        *out, lam = graph.assembly.first_order_values((q, qd, u, mech.parameter_values, t, np.zeros(mech.m)),
                                                      k=np.broadcast_to(np.asarray(k, dtype=float), (mech.m,)))
        return FirstOrderTerms(*out), lam
    fun = _cached(mech, ("penalty_first_order",), _build_penalty_first_order, ("f", "Phi", "lam"), qd)
    args = (q, qd, u, mech.parameter_values, t, k)
    *out, lam = fun.dense_terms(*args) if dense else fun(*args)
    return FirstOrderTerms(*out), lam


def _build_outputs(graph) -> ca.Function:
    q, qd, u, p, t, _ = _symbols(graph)
    lam = graph.lam if graph.lam.numel() else graph.sym.sym("lam", graph.phi.numel())
    h = graph.h
    return ca.Function("output_terms", [q, qd, u, p, t, lam],
                       [h, jacobian(h, q), jacobian(h, qd), jacobian(h, u), jacobian(h, lam)],
                       ["q", "qd", "u", "p", "t", "lam"], ["y", "y_q", "y_qd", "y_u", "y_lam"])


def output_terms(mech: Mechanism, q, qd, u, t, lam, *, dense: bool = False) -> tuple:
    """y = h(q, q̇, u, λ) and its exact Jacobians (∂h/∂q, ∂h/∂q̇, ∂h/∂u, ∂h/∂λ), sparse (dense with ``dense``)."""
    fun = _cached(mech, ("outputs",), _build_outputs, ("y",))
    args = (q, qd, u, mech.parameter_values, t, lam)
    return tuple(fun.dense_terms(*args) if dense else fun(*args))


def _build_mass_acceleration(graph) -> ca.Function:
    q, qd, u, p, t, lam = _symbols(graph)
    qdd = graph.sym.sym("qdd", q.numel())
    Mqdd = ca.mtimes(graph.M, qdd)
    return ca.Function("dMqdd_dq", [q, qdd, p], [jacobian(Mqdd, q)], ["q", "qdd", "p"], ["dMqdd_dq"])


def mass_acceleration_jacobian(mech: Mechanism, q, qdd) -> sp.csc_array:
    """∂(M(q) q̈)/∂q at fixed q̈ — the term of Eqs. 5, 10 and 15 that vanishes when q̈ = 0."""
    fun = _cached(mech, ("mass_acceleration",), _build_mass_acceleration)
    return fun(q, qdd, mech.parameter_values)[0]


def _time_derivative(expr, q, qd, t, qdd=None, vel=None):
    """Total time derivative of ``expr(q, t[, vel])`` along q̇ (and v̇ = q̈ if ``vel`` is given)."""
    out = ca.jtimes(expr, q, qd) + ca.jacobian(expr, t) if expr.numel() else expr
    if vel is not None and expr.numel():
        out = out + ca.jtimes(expr, vel, qdd)
    return out


def _build_constraint_rates(graph) -> ca.Function:
    q, qd, u, p, t, _ = _symbols(graph)
    if graph.assembly is not None:  # each constraint element's own rates (linexport.assembly)
        phi, phi_dot, gamma = graph.assembly.constraint_rates(q, qd, p, t)
    else:
        phi = graph.phi
        phi_dot = _time_derivative(phi, q, qd, t)
        gamma = -_time_derivative(phi_dot, q, qd, t)  # Φ_q q̈ = γ makes Φ̈ = 0
    return ca.Function("constraint_rates", [q, qd, p, t], [phi, phi_dot, gamma],
                       ["q", "qd", "p", "t"], ["Phi", "Phi_dot", "gamma"])


def constraint_rates(mech: Mechanism, q, qd, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Φ, Φ̇ = Φ_q q̇ + Φ_t and γ = −(Φ̇_q q̇ + Φ̇_t), the right side of Φ_q q̈ = γ."""
    fun = _cached(mech, ("constraint_rates",), _build_constraint_rates, ("Phi", "Phi_dot", "gamma"))
    return tuple(fun(q, qd, mech.parameter_values, t))


def _build_penalty(graph) -> ca.Function:
    r"""H3 of Eq. 12 and its exact Jacobians (Eqs. 13–15).

    Ξ, Θ, Ω are diagonal (m×m), given by their diagonals ``Xi, Theta, Omega``
    (Ξ = αI, Θ = 2ξωI, Ω = ω²I in the paper).
    """
    q, qd, u, p, t, _ = _symbols(graph)
    m = graph.phi.numel()
    S = graph.sym
    qdd = S.sym("qdd", q.numel())
    Xi, Theta, Omega = S.sym("Xi", m), S.sym("Theta", m), S.sym("Omega", m)
    M, f, phi = graph.M, graph.f, graph.phi
    phi_q = jacobian(phi, q)
    phi_dot = _time_derivative(phi, q, qd, t)  # Φ_q q̇ + Φ_t
    phi_ddot = _time_derivative(phi_dot, q, qd, t, qdd=qdd, vel=qd)  # Φ_q q̈ + Φ̇_q q̇ + Φ̇_t
    lam = Xi * (phi_ddot + Theta * phi_dot + Omega * phi)  # Eq. 11
    H3 = ca.mtimes(M, qdd) + ca.mtimes(phi_q.T, lam) - f  # Eq. 12
    outs = [H3, jacobian(H3, q), jacobian(H3, qd), jacobian(H3, qdd), -jacobian(H3, u), lam]
    return ca.Function(
        "penalty_terms",
        [q, qd, qdd, u, p, t, Xi, Theta, Omega],
        outs,
        ["q", "qd", "qdd", "u", "p", "t", "Xi", "Theta", "Omega"],
        ["H3", "K_p", "C_p", "M_p", "F_p", "lam"],
    )


def penalty_function(mech: Mechanism) -> Evaluator:
    """The cached function of the general penalty linearization (Eq. 15), evaluated numerically.

    Inputs (q, q̇, q̈, u, p, t, Ξ, Θ, Ω) with Ξ, Θ, Ω given by their
    diagonals; outputs H3 and K_p, C_p, M_p, F_p and λ (Eq. 11).
    """
    return _cached(mech, ("penalty",), _build_penalty, ("H3", "lam"))


def _build_penalty_ode(graph) -> ca.Function:
    """H3 of Eq. 12 at q̈ = 0 and M_p = ∂H3/∂q̈ = M + Φ_qᵀΞΦ_q: all the penalty ODE needs (no Jacobian in q or
    q̇, so that the derivatives an integrator or a directional derivative takes of it stay first order).

    ``jac_penalty`` 0: a caller's Jacobian of it (the Newton matrix of the FMU's code-generated Radau step)
    is its one Jacobian function, with shared subexpressions, not one directional sweep per colour (for the
    flexible pendulum, n_p = 2, 2 MB of generated C instead of 16 MB)."""
    q, qd, u, p, t, _ = _symbols(graph)
    m = graph.phi.numel()
    S = graph.sym
    qdd = S.sym("qdd", q.numel())
    Xi, Theta, Omega = S.sym("Xi", m), S.sym("Theta", m), S.sym("Omega", m)
    if graph.assembly is not None:  # the same equations from the elements' own Φ_q and rates: Φ̈(q̈ = 0) = −γ
        phi, phi_dot, gamma = graph.assembly.constraint_rates(q, qd, p, t)
        phi_q = graph.assembly.constraint_jacobian(q, p, t)
        lam0 = Xi * (-gamma + Theta * phi_dot + Omega * phi)
        H3_0 = ca.mtimes(phi_q.T, lam0) - graph.f
        M_p = graph.M + ca.mtimes(phi_q.T, ca.mtimes(ca.diag(Xi), phi_q))
    else:
        phi_q = jacobian(graph.phi, q)
        phi_dot = _time_derivative(graph.phi, q, qd, t)
        phi_ddot = _time_derivative(phi_dot, q, qd, t, qdd=qdd, vel=qd)
        lam = Xi * (phi_ddot + Theta * phi_dot + Omega * graph.phi)
        H3 = ca.mtimes(graph.M, qdd) + ca.mtimes(phi_q.T, lam) - graph.f
        H3_0, M_p = ca.substitute(H3, qdd, S.zeros(q.numel())), jacobian(H3, qdd)
    return ca.Function("penalty_ode_terms", [q, qd, u, p, t, Xi, Theta, Omega], [H3_0, M_p],
                       ["q", "qd", "u", "p", "t", "Xi", "Theta", "Omega"], ["H3_0", "M_p"], {"jac_penalty": 0})


def penalty_ode_function(mech: Mechanism) -> ca.Function:
    """The symbolic CasADi Function (q, q̇, u, p, t, Ξ, Θ, Ω) -> (H3(q̈ = 0), M_p) of the penalty ODE (Eq. 12)."""
    return _cached(mech, ("penalty_ode",), _build_penalty_ode, ("H3_0",)).fun


def _build_index1_ode(graph) -> ca.Function:
    r"""The index-1 form with Baumgarte stabilisation: f, Φ_q and the constraint acceleration term γ.

    With q̈ and λ from

    .. math::
        \begin{bmatrix}\mathbf M & \boldsymbol\Phi_{\mathbf q}^{\mathrm T}\\
        \boldsymbol\Phi_{\mathbf q} & \mathbf 0\end{bmatrix}
        \begin{bmatrix}\ddot{\mathbf q}\\ \boldsymbol\lambda\end{bmatrix}
        = \begin{bmatrix}\mathbf f\\ -\boldsymbol\gamma\end{bmatrix},\qquad
        \boldsymbol\gamma = \ddot{\boldsymbol\Phi}(\ddot{\mathbf q} = \mathbf 0)
        + \boldsymbol\Theta\dot{\boldsymbol\Phi} + \boldsymbol\Omega\boldsymbol\Phi,

    the constraints obey Φ̈ + ΘΦ̇ + ΩΦ = 0 (Baumgarte 1972; Θ = 2ξω, Ω = ω², the stabilisation terms of the
    penalty formulation, Eq. 12, without its penalty).  ``jac_penalty`` 0, as for the penalty ODE."""
    q, qd, u, p, t, _ = _symbols(graph)
    m = graph.phi.numel()
    S = graph.sym
    Theta, Omega = S.sym("Theta", m), S.sym("Omega", m)
    if graph.assembly is not None:  # the elements' own Φ_q and rates (their γ is −Φ̈(q̈ = 0))
        phi, phi_dot, rates_gamma = graph.assembly.constraint_rates(q, qd, p, t)
        phi_q = graph.assembly.constraint_jacobian(q, p, t)
        gamma = -rates_gamma + Theta * phi_dot + Omega * phi
    else:
        phi_q = jacobian(graph.phi, q)
        phi_dot = _time_derivative(graph.phi, q, qd, t)
        gamma = _time_derivative(phi_dot, q, qd, t) + Theta * phi_dot + Omega * graph.phi  # Φ̈ = Φ_q q̈ + this
    return ca.Function("index1_ode_terms", [q, qd, u, p, t, Theta, Omega], [graph.f, graph.M, phi_q, gamma],
                       ["q", "qd", "u", "p", "t", "Theta", "Omega"], ["f", "M", "Phi_q", "gamma"],
                       {"jac_penalty": 0})


def index1_ode_function(mech: Mechanism) -> ca.Function:
    """The symbolic CasADi Function (q, q̇, u, p, t, Θ, Ω) -> (f, M, Φ_q, γ) of the index-1 Baumgarte ODE."""
    return _cached(mech, ("index1_ode",), _build_index1_ode, ("f", "gamma")).fun


def _build_projected(rows: tuple[int, ...], dependent: tuple[int, ...], independent: tuple[int, ...]):
    r"""H1 of Eq. 3 with R by coordinate partitioning, and its exact Jacobians (Eq. 5).

    With the retained constraint rows Φ_r, dependent coordinates d and
    independent z = q_z,

    .. math::
        \mathbf R(\mathbf q) = \mathbf P\begin{bmatrix}\mathbf I\\
        -\boldsymbol\Phi_{r,d}^{-1}\boldsymbol\Phi_{r,z}\end{bmatrix},\quad
        \dot{\mathbf q} = \mathbf R\dot{\mathbf z} + \mathbf s,\quad
        \mathbf s = -\mathbf P_d\boldsymbol\Phi_{r,d}^{-1}\boldsymbol\Phi_{r,t},\quad
        \ddot{\mathbf q} = \mathbf R\ddot{\mathbf z} + \frac{d}{dt}(\mathbf R)\dot{\mathbf z}
        + \dot{\mathbf s},

    and H1 = Rᵀ(M q̈ − f) is a function of (q, ż, z̈).  Because q(z) lies on
    the constraint manifold with ∂q/∂z = R, K_r = (∂H1/∂q) R exactly: this is
    Eq. 5 with every ∂R/∂z, ∂(Ṙż)/∂z term produced by the chain rule.
    """

    def build(graph):
        S = graph.sym
        q, u, p, t = S.sym("q", graph.q.numel()), S.sym("u", graph.u.numel()), S.sym("p", graph.p.numel()), S.sym("t")
        n, k = q.numel(), len(independent)
        zd, zdd = S.sym("zd", k), S.sym("zdd", k)
        phi = graph.phi_fun(q, p, t)[list(rows)]
        phi_q = ca.jacobian(phi, q)
        phi_d = phi_q[:, list(dependent)]
        phi_z = phi_q[:, list(independent)]
        phi_t = ca.jacobian(phi, t)
        Rd = -ca.solve(phi_d, phi_z)
        sd = -ca.solve(phi_d, phi_t)
        R = S.zeros(n, k)
        s = S.zeros(n, 1)
        R[list(independent), :] = S.eye(k)
        R[list(dependent), :] = Rd
        s[list(dependent), :] = sd
        qd = ca.mtimes(R, zd) + s
        qdd = ca.mtimes(R, zdd) + _time_derivative(ca.mtimes(R, zd), q, qd, t) + _time_derivative(s, q, qd, t)
        M = graph.M_fun(q, p)
        f = graph.f_fun(q, qd, u, p, t)
        H1 = ca.mtimes(R.T, ca.mtimes(M, qdd) - f)
        K_r = ca.mtimes(jacobian(H1, q), R)
        V = ca.mtimes(jacobian(qd, q), R)  # ∂q̇/∂z at fixed ż: how the velocities follow the configuration
        outs = [H1, K_r, jacobian(H1, zd), jacobian(H1, zdd), -jacobian(H1, u), R, qd, qdd, V]
        return ca.Function(
            "projected_terms",
            [q, zd, zdd, u, p, t],
            outs,
            ["q", "zd", "zdd", "u", "p", "t"],
            ["H1", "K_r", "C_r", "M_r", "F_r", "R", "qd", "qdd", "V"],
        )

    return build


def projected_function(
    mech: Mechanism, rows: tuple[int, ...], dependent: tuple[int, ...], independent: tuple[int, ...]
) -> Evaluator:
    """The cached function of the general MCS linearization for one partition (Eq. 5)."""
    key = ("projected", tuple(rows), tuple(dependent), tuple(independent))
    return _cached(mech, key, _build_projected(tuple(rows), tuple(dependent), tuple(independent)),
                   ("H1", "qd", "qdd"))


#: The batched evaluations (:func:`first_order_terms_batch`, :func:`first_order_directions_batch`) take this
#: many points per call of one mapped CasADi function per graph (fewer are padded with the last point)…
BATCH_WIDTH = 32
#: … and this many where at least that many remain (a sweep's blocks: a call's overhead over more points).
BATCH_WIDTH_LARGE = 256


def _mapped(mech: Mechanism, key: tuple, base: ca.Function, width: int = BATCH_WIDTH) -> Evaluator:
    """``base.map(width)`` as a cached Evaluator (its inputs and outputs side by side, point after point)."""
    mkey = (*key, "map", width)
    functions = mech.graph.functions
    if mkey not in functions:
        functions[mkey] = Evaluator(base.map(width))
    return functions[mkey]


def _chunks(count: int):
    """(start, stop, width) of the calls for ``count`` points: :data:`BATCH_WIDTH_LARGE` at a time while that
    many remain, then :data:`BATCH_WIDTH`."""
    out, a = [], 0
    while a < count:
        width = BATCH_WIDTH_LARGE if count - a >= BATCH_WIDTH_LARGE else BATCH_WIDTH
        out.append((a, min(a + width, count), width))
        a += width
    return out


def _padded(X: np.ndarray, a: int, b: int, width: int) -> np.ndarray:
    """Rows a:b of X, padded to ``width`` rows with the last one."""
    part = X[a:b]
    if part.shape[0] < width:
        part = np.concatenate([part, np.repeat(part[-1:], width - part.shape[0], axis=0)])
    return part


def first_order_terms_batch(mech: Mechanism, Q, QD, U, P, T, LAM) -> dict:
    """:func:`first_order_terms` at B points at once (row i of each argument: point i; P the parameter values,
    T the times), by one mapped CasADi function per :data:`BATCH_WIDTH` points, as dense stacks:
    ``{"M": (B, n, n), "f": (B, n), "f_q", "f_qd", "f_u", "Phi": (B, m), "Phi_q": (B, m, n), "H"}``."""
    ev = _cached(mech, ("first_order",), _build_first_order, ("f", "Phi"))
    args = [np.atleast_2d(np.asarray(a, dtype=float)) for a in (Q, QD, U, P, T, LAM)]
    B = args[0].shape[0]
    names = ev.fun.name_out()
    parts = {name: [] for name in names}
    for a, b, w in _chunks(B):
        out = _mapped(mech, ("first_order",), ev.fun, w).dense(*(_padded(x.reshape(B, -1), a, b, w) for x in args))
        for o, name in zip(out, names):
            width = o.shape[1] // w
            parts[name].append(o.reshape(o.shape[0], w, width).transpose(1, 0, 2)[:b - a])
    stacks = {name: np.concatenate(p) for name, p in parts.items()}
    for name in ("f", "Phi"):
        stacks[name] = stacks[name][:, :, 0]
    return stacks


def first_order_directions_batch(mech: Mechanism, Q, QD, U, P, T, LAM, D) -> dict:
    """:func:`first_order_directions` at B points at once along each point's J directions (D: B × J × n), by
    one mapped forward-mode function: ``{"M": (B, J, n, n), "f_q", …, "Phi_q": (B, J, m, n), "H"}``."""
    ev, fwd = _first_order_forward(mech)
    args = [np.atleast_2d(np.asarray(a, dtype=float)) for a in (Q, QD, U, P, T, LAM)]
    B, J, n = D.shape
    names = ev.fun.name_out()
    parts = {name: [] for name in names}
    for a, b, w in _chunks(B):
        mapped = _mapped(mech, ("first_order", "forward", DIRECTIONS_PER_CALL), fwd.fun, w)
        nom = _mapped(mech, ("first_order",), ev.fun, w)
        xs = [_padded(x.reshape(B, -1), a, b, w) for x in args]
        if any(fwd.reads):
            nom.evaluate(*xs)
        nominal = [r if reads else np.zeros(0) for r, reads in zip(nom.nonzeros, fwd.reads)]
        Dp = _padded(D, a, b, w)
        for start in range(0, J, DIRECTIONS_PER_CALL):
            chunk = Dp[:, start:start + DIRECTIONS_PER_CALL]
            width_k = chunk.shape[1]
            seed = np.zeros((w, DIRECTIONS_PER_CALL, n))
            seed[:, :width_k] = chunk
            seeds = [seed] + [np.zeros((w, DIRECTIONS_PER_CALL, x.shape[1])) for x in xs[1:]]
            out = mapped.dense(*xs, *nominal, *seeds)
            for o, name in zip(out, names):
                width = o.shape[1] // (w * DIRECTIONS_PER_CALL)
                stack = o.reshape(o.shape[0], w, DIRECTIONS_PER_CALL, width).transpose(1, 2, 0, 3)
                parts[name].append((a, start, stack[:b - a, :width_k]))
    stacks = {}
    for name in names:
        rows, width = parts[name][0][2].shape[2:]
        full = np.zeros((B, J, rows, width))
        for a, start, stack in parts[name]:
            full[a:a + stack.shape[0], start:start + stack.shape[1]] = stack
        stacks[name] = full[:, :, :, 0] if name in ("f", "Phi") else full
    return stacks


def _eigen_gradient_terms(graph, penalty: bool):
    """The symbolic K, C, M, Φ_q of :func:`eigen_gradients` (and the symbols they are built from)."""
    (q, qd, u, p, t, lam), (M, _, f_q, f_qd, _, _, phi_q, H) = _first_order_expressions(graph)
    g = [graph.sym.sym(name, graph.phi.numel()) for name in ("gK", "gC", "gM")]
    K, C = H - f_q, -f_qd
    if penalty:  # UCS's static terms (Eq. 18): H at λ = k ∘ Φ(q), which follows q, and the Gram terms

        def gram(w):
            return ca.mtimes(phi_q.T, ca.mtimes(ca.diag(w), phi_q))

        K = ca.substitute(K, lam, lam * graph.phi) + gram(g[0])
        C, M = C + gram(g[1]), M + gram(g[2])
    return (q, qd, u, p, t, lam, *g), (K, C, M, phi_q)


def _build_eigen_gradient(penalty: bool, P: int):
    r"""∇_q of ⟨K, Z_K⟩ + ⟨C, Z_C⟩ + ⟨M, Z_M⟩ + ⟨Φ_q, Z_Φ⟩ for P sets of weights Z (each with its matrix's
    sparsity: only the structural entries count), by reverse mode, one sweep per set."""

    def build(graph):
        args, mats = _eigen_gradient_terms(graph, penalty)
        q = args[0]
        Zs, parts = [], []
        for name, X in zip(("ZK", "ZC", "ZM", "ZG"), mats):
            X = ca.sparsify(X) if isinstance(X, ca.SX) else X
            Z = graph.sym.sym(name, ca.repmat(X.sparsity(), 1, P))
            Zs.append(Z)
            parts.append([ca.dot(Z[:, c * X.shape[1]:(c + 1) * X.shape[1]], X) for c in range(P)])
        total = ca.vertcat(*[sum(p[c] for p in parts) for c in range(P)])
        return ca.Function("eigen_gradient", [*args, *Zs], [jacobian(total, q)],
                           ["q", "qd", "u", "p", "t", "lam", "gK", "gC", "gM", "ZK", "ZC", "ZM", "ZG"], ["grad"])

    return build


def eigen_gradients(mech: Mechanism, q, qd, u, t, lam, pairs: dict, weights=None, *, penalty: bool = False):
    r"""The gradients in q of complex bilinear forms of the first-order terms, one per eigenvalue, exactly
    (CasADi's reverse mode: one sweep per real part, whatever the number of directions they are applied to).

    ``pairs``: for each of ``"K"`` (H(λ) − f_q), ``"C"`` (−f_q̇), ``"M"`` and ``"Phi_q"``, a list of (u, v) with
    u, v complex arrays (rows × E, n × E): eigenvalue e's form is Σ u[:, e]ᵀ X(q) v[:, e] over its pairs,
    that is ⟨X, Σ u vᵀ⟩, of which only X's structural entries count.  With ``penalty``, ``lam`` is UCS's
    penalty k, H follows λ = k ∘ Φ(q), and ``weights`` (g_K, g_C, g_M) add the Gram terms Φ_qᵀ diag(g) Φ_q
    (Eq. 18).  Returns (E × n) complex: row e dotted with a displacement dq is the form's first-order
    change along it."""
    E = next(uu.shape[1] for plist in pairs.values() for uu, _ in plist)
    fun = _gradient_function(mech, penalty, 2 * E, qd)
    mats = _gradient_weights(fun, {name: [(np.asarray(uu)[None], np.asarray(vv)[None]) for uu, vv in plist]
                                   for name, plist in pairs.items()}, E)
    g = np.zeros((3, mech.m)) if weights is None else np.asarray(weights, dtype=float).reshape(3, mech.m)
    (grad,) = fun.dense(q, qd, u, mech.parameter_values, t, lam, *g, *(w[0] for w in mats))
    return grad[0::2] + 1j * grad[1::2]


def _gradient_function(mech: Mechanism, penalty: bool, P: int, qd=None) -> Evaluator:
    """The cached Evaluator of :func:`_build_eigen_gradient` with each weight's structural entries
    (``patterns``: rows, columns of the first of its P blocks, column-major)."""
    key = ("eigen_gradient", penalty, P)
    functions = _graph(mech, qd).functions
    if key not in functions:
        fun = Evaluator(_build_eigen_gradient(penalty, P)(_graph(mech, qd)))
        fun.patterns = []
        for j in range(4):
            spj = fun.fun.sparsity_in(9 + j)
            width = spj.size2() // P
            rows, cols = _pattern(spj)
            first = cols < width
            fun.patterns.append((rows[first], cols[first]))
        functions[key] = fun
    return functions[key]


def _gradient_weights(fun: Evaluator, pairs: dict, E: int) -> list[np.ndarray]:
    """The weight inputs (B × P·nnz each) of :func:`_gradient_function` for stacked ``pairs`` (u: B × rows × E,
    v: B × n × E): Σ u vᵀ at the structural entries, the P blocks eigenvalue e's real part, then imaginary."""
    B = next(uu.shape[0] for plist in pairs.values() for uu, _ in plist)
    mats = []
    for name, (rows, cols) in zip(("K", "C", "M", "Phi_q"), fun.patterns):
        Z = np.zeros((B, rows.size, E), complex)
        for uu, vv in pairs.get(name, ()):
            Z += np.asarray(uu, complex)[:, rows] * np.asarray(vv, complex)[:, cols]
        mats.append(np.stack([Z.real, Z.imag], axis=3).reshape(B, rows.size, 2 * E).transpose(0, 2, 1).reshape(B, -1))
    return mats


def eigen_gradients_batch(mech: Mechanism, Q, QD, U, P, T, LAM, pairs: dict) -> np.ndarray:
    """:func:`eigen_gradients` (without the penalty) at B points at once, by one mapped reverse-mode function
    per :func:`_chunks` call: ``pairs`` as there with a leading point axis (u: B × rows × E, v: B × n × E);
    returns B × E × n complex."""
    E = next(uu.shape[2] for plist in pairs.values() for uu, _ in plist)
    fun = _gradient_function(mech, False, 2 * E)
    args = [np.atleast_2d(np.asarray(a, dtype=float)) for a in (Q, QD, U, P, T, LAM)]
    B, n = args[0].shape[0], mech.n
    args.append(np.zeros((B, 3 * mech.m)))
    mats = _gradient_weights(fun, pairs, E)
    out = np.zeros((B, 2 * E, n))
    for a, b, w in _chunks(B):
        mapped = _mapped(mech, ("eigen_gradient", False, 2 * E), fun.fun, w)
        xs = [_padded(x.reshape(B, -1), a, b, w) for x in args[:6]]
        g = _padded(args[6], a, b, w).reshape(w, 3, mech.m).transpose(1, 0, 2)
        (grad,) = mapped.dense(*xs, *(g[i] for i in range(3)), *(_padded(x, a, b, w) for x in mats))
        out[a:b] = grad.reshape(2 * E, w, n).transpose(1, 0, 2)[:b - a]
    return out[:, 0::2] + 1j * out[:, 1::2]


def _build_phi_q_forward(graph) -> ca.Function:
    q, _, _, p, t, _ = _symbols(graph)
    phi_q = jacobian(graph.phi, q) if graph.assembly is None else graph.assembly.constraint_jacobian(q, p, t)
    dq = graph.sym.sym("dq", q.numel(), DIRECTIONS_PER_CALL)
    return ca.Function("phi_q_forward", [q, p, t, dq],
                       [ca.horzcat(*[ca.jtimes(phi_q, q, dq[:, j]) for j in range(DIRECTIONS_PER_CALL)])],
                       ["q", "p", "t", "dq"], ["dPhi_q"])


def phi_q_directions(mech: Mechanism, q, t, directions) -> np.ndarray:
    """The directional derivatives of Φ_q along each row of ``directions`` (k × n), exactly (forward mode),
    as a dense (k × m × n) stack: what the structure tests of the error bounds need, without the other terms."""
    fun = _cached(mech, ("phi_q_forward",), _build_phi_q_forward)
    D = np.atleast_2d(np.asarray(directions, dtype=float))
    k, n, m = D.shape[0], mech.n, mech.m
    out = np.zeros((k, m, n))
    for start in range(0, k, DIRECTIONS_PER_CALL):
        chunk = D[start:start + DIRECTIONS_PER_CALL]
        seed = np.zeros((DIRECTIONS_PER_CALL, n))
        seed[:chunk.shape[0]] = chunk
        (res,) = fun.dense(q, mech.parameter_values, t, seed)
        out[start:start + chunk.shape[0]] = res.reshape(m, DIRECTIONS_PER_CALL, n).transpose(1, 0, 2)[:chunk.shape[0]]
    return out


def _phi_q_direction_blocks(mech: Mechanism, Q, P, T, D):
    """:func:`phi_q_directions` at B points (Q: B × n, P parameter values, T times, D: B × J × n) by one
    mapped forward-mode function per :func:`_chunks` call, block by block: (a, b, start, block) with block
    (b − a) × J' × m × n, the directions start … start + J' of points a … b − 1."""
    fun = _cached(mech, ("phi_q_forward",), _build_phi_q_forward)
    args = [np.atleast_2d(np.asarray(a, dtype=float)) for a in (Q, P, T)]
    B, J, n = D.shape
    m = mech.m
    for a, b, w in _chunks(B):
        mapped = _mapped(mech, ("phi_q_forward",), fun.fun, w)
        xs = [_padded(x.reshape(B, -1), a, b, w) for x in args]
        Dp = _padded(D, a, b, w)
        for start in range(0, J, DIRECTIONS_PER_CALL):
            chunk = Dp[:, start:start + DIRECTIONS_PER_CALL]
            seed = np.zeros((w, DIRECTIONS_PER_CALL, n))
            seed[:, :chunk.shape[1]] = chunk
            (res,) = mapped.dense(*xs, seed)
            yield a, b, start, res.reshape(m, w, DIRECTIONS_PER_CALL, n).transpose(1, 2, 0, 3)[:b - a, :chunk.shape[1]]


def phi_q_direction_norms_batch(mech: Mechanism, Q, P, T, D) -> np.ndarray:
    """The squared Frobenius norms (B × J) of :func:`phi_q_directions`' changes at B points at once, without
    keeping the changes: what the structure tests of the batched bounds read."""
    B, J, _ = D.shape
    out = np.zeros((B, J))
    for a, b, start, block in _phi_q_direction_blocks(mech, Q, P, T, D):
        out[a:b, start:start + block.shape[1]] = np.sum(block * block, axis=(2, 3))
    return out
