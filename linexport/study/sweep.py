r"""Parameter sweeps: continued equilibria, linearizations and tracked modes over a grid, run serially, in
local processes or on a Dask cluster, collected in a tidy table.

The grid is visited in continuation order (:mod:`.grid`) and cut into chunks of consecutive points.  The
equilibria at the chunks' first points are found first, in order, each continued from the previous one (a
coarse pass along the branch); each chunk then continues from its first, with a secant predictor
(:mod:`.continuation`): point by point, or in blocks solved as arrays where the model allows
(:mod:`.batched`).  The work of a chunk is the same whatever runs it, on one BLAS thread, so the results
are the same — bitwise for MCS and RCS — serially, in processes or on Dask; a chunk's results travel as
columns (:mod:`.records`).  Mode identities are assigned after all points are in (:mod:`.tracking`).  A
point that fails keeps its row, with the error.
"""

from __future__ import annotations

import functools
import io
import math
import threading
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..equilibrium import static_equilibrium
from ..matrices import one_blas_thread, to_dense
from ..export.atomic import write_atomically
from ..errors import LinexportError, LinexportWarning, MethodError, ModelError, Note
from ..model import Mechanism
from ..progress import progress_bar, terminal
from ..stability import KINDS, stability_kinds
from .batched import batchable, solve_chunk
from .continuation import jumped, predict
from .grid import Grid
from .records import Records, modes_of
from .sensitivity import sensitivity
from .tracking import match_stack

__all__ = ["EXECUTORS", "Sweep", "sweep"]

EXECUTORS = ("serial", "processes", "dask")
#: Points per chunk (the unit of work sent to a process or Dask worker) unless the caller says otherwise…
CHUNK = 64
#: … and where the chunk is solved as arrays (:mod:`.batched`: its blocks grow to this size).
CHUNK_BATCHED = 1024


@dataclass(frozen=True)
class Sweep:
    """The result of :func:`sweep`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per point × mode: the point's position in the grid (``point``, in visiting order) and its
        parameters, the equilibrium coordinates asked for, ``mode`` (a tracked identity, stable through
        crossings), ``eigenvalue`` (complex), ``real``, ``imag``, ``frequency_hz`` (|s|/2π), ``damping_ratio``
        (−Re s/|s|), ``continuation`` (``"start"``, ``"continued"``, or ``"jumped"`` where the equilibrium
        landed farther from its secant predictor than twice the step it predicted: another branch, or a
        fold; judged along lines of the grid, a chunk's first point along the chunk starts), ``bound`` (the eigenvalue's
        error bound), ``notes`` (the kinds of the linearization's notes, e.g. ``"accuracy"``: its warnings
        are not repeated on stderr point by point), ``stability`` (the mode's kind in
        :func:`linexport.stability_verdict` of its point: ``"stable"``, ``"marginally stable"`` or
        ``"unstable"``, its real part judged against its bound), ``method``, the seconds spent on the
        equilibrium and the linearization, and ``error`` (None, or why the point failed: its row has no mode).
    grid : Grid
        The grid swept.
    executor : str
        What ran it; ``chunks`` how many chunks; ``seconds`` the wall time.
    notes : tuple of Note
        What holds for the sweep as a whole: ``"independent-coordinates"`` where MCS chose other
        independent coordinates at some points than at others (its states differ between those points).
    """

    table: Any
    grid: Grid
    executor: str
    chunks: int
    seconds: float
    notes: tuple = field(default=())

    @property
    def failures(self):
        """The rows of the points that failed."""
        return self.table[self.table["error"].notna()]

    def _records(self):
        return self.table.drop(columns=["eigenvalue"])  # as its real and imaginary columns

    def to_csv(self, path) -> None:
        """Write the table as CSV, atomically (the complex eigenvalue as its ``real`` and ``imag`` columns)."""
        write_atomically(path, self._records().to_csv(index=False).encode(), "Sweep.to_csv")

    def to_json(self, path=None) -> str | None:
        """The table as JSON records: written atomically to ``path``, or returned."""
        text = self._records().to_json(orient="records")
        if path is None:
            return text
        write_atomically(path, text.encode(), "Sweep.to_json")
        return None

    def to_parquet(self, path) -> None:
        """Write the table as Parquet, atomically (needs pyarrow or fastparquet)."""
        buf = io.BytesIO()
        try:
            self._records().to_parquet(buf, index=False)
        except ImportError as exc:
            raise ModelError(f"to_parquet: {exc} (pip install pyarrow); to_csv and to_json need nothing more") from None
        write_atomically(path, buf.getvalue(), "Sweep.to_parquet")


def _pandas():
    try:
        import pandas
    except ImportError:
        raise ModelError("sweep: the table needs pandas (pip install linexport[study])") from None
    return pandas


@dataclass(frozen=True)
class _Settings:
    method: str
    eigs: Any
    options: tuple
    coordinates: tuple[str, ...]
    bounds: bool
    sensitivities: tuple[str, ...]


def _point(mech: Mechanism, values: Mapping[str, float], guess, s: _Settings) -> dict:
    from ..linearize import linearize

    out: dict = {"values": dict(values), "error": None, "q": None}
    try:
        m = mech.with_parameters(**values)
        with warnings.catch_warnings():  # a point's warnings travel in its rows' notes, not on stderr
            warnings.simplefilter("ignore", LinexportWarning)
            t0 = time.perf_counter()
            op = static_equilibrium(m, guess)
            t1 = time.perf_counter()
            lin = linearize(m, op, s.method, eigs=s.eigs, vectors=True, bounds=s.bounds, **dict(s.options))
            t2 = time.perf_counter()
    except LinexportError as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
        return out
    s_phys, bounds, shapes = modes_of(lin)
    if s.sensitivities:  # ds/dp of each eigenvalue: the constrained pencil's, matched to the nearest
        try:
            S = sensitivity(m, op, s.sensitivities)
        except LinexportError as exc:
            out["error"] = f"{type(exc).__name__}: {exc}"
            return out
        _, near = linear_sum_assignment(np.abs(s_phys[:, None] - S.eigenvalues[None, :]))  # one to one
        out["d"] = {name: S.d_eigenvalues[near, j] for j, name in enumerate(S.parameters)}
        out["sensitivity_notes"] = [n.kind for n in S.notes]
    out.update(q=np.asarray(op.q), eigenvalues=s_phys, bounds=bounds, states=tuple(lin.states),
               shapes=shapes, t_eq=t1 - t0, t_lin=t2 - t1, notes=",".join(sorted({n.kind for n in lin.notes} | set(out.get("sensitivity_notes", ())))) or None,
               coords={c: float(op.q[m.index(c)]) for c in s.coordinates})
    return out


def _chunk(mech: Mechanism, chunk: np.ndarray, names, start_guess, s: _Settings) -> Records:
    """A chunk of consecutive points, each continued from the last (secant predictor), on one BLAS thread;
    solved as arrays where the model allows (:func:`.batched.solve_chunk`)."""
    if batchable(mech, s):
        with one_blas_thread():
            return solve_chunk(mech, chunk, names, start_guess, s)
    results, history = [], []
    with one_blas_thread():
        for row in chunk:
            values = dict(zip(names, row))
            guess, step_size = predict(history, row, start_guess)
            how = "continued" if history else "start"
            res = _point(mech, values, guess, s)
            if res["q"] is not None:
                if jumped(res["q"], guess, step_size):
                    how = "jumped"
                history.append((row, res["q"]))
            res["continuation"] = how
            results.append(res)
    return Records.from_points(results, mech.n, s.coordinates, s.sensitivities)


# worker side: each process builds a model once and reuses its compiled functions; the lock keeps one
# thread at a time on its evaluation buffers (Dask workers may run tasks in several threads)
@functools.lru_cache(maxsize=4)
def _built(model: str, structure: tuple) -> tuple[Mechanism, threading.Lock]:
    from .. import models

    return models.resolve(model).build(**dict(structure)), threading.Lock()


def _remote_chunk(model: str, structure: tuple, base: tuple, chunk, names, start_guess, s: _Settings):
    mech, lock = _built(model, structure)
    with lock:
        return _chunk(mech.with_parameters(**dict(base)), chunk, names, start_guess, s)


def _recipe(mech: Mechanism, model) -> tuple[str, tuple]:
    """How a worker rebuilds ``mech``: a model name (gallery, entry point, module:function) and the values it
    is built with (default: the mechanism's structural options), checked against ``mech``."""
    from .. import models

    name, values = (model, None) if model is None or isinstance(model, str) else model
    name = name or mech.name
    values = dict(mech.structure) if values is None else dict(values)
    try:
        rebuilt = models.resolve(name).build(**values)
    except LinexportError as exc:
        raise ModelError(f"sweep: processes and Dask workers rebuild the model by name, and {name!r} does not "
                         f"build ({exc}); pass model='module:function' (or a gallery name)") from None
    same = rebuilt.coordinates == mech.coordinates and [p.name for p in rebuilt.parameters] == \
        [p.name for p in mech.parameters]
    if same:  # and the same equations: M, f and Φ at a state near the guess, with this mechanism's parameters
        from ..terms import first_order_terms

        other = rebuilt.with_parameters(**{p.name: float(v) for p, v in zip(mech.parameters, mech.parameter_values)})
        k = np.arange(1, mech.n + 1)  # a state off the guess (a force that vanishes there would hide)
        q, qd, u = mech.q_guess + 1e-2 * np.sin(k), 1e-2 * np.cos(k), np.zeros(mech.n_inputs)
        a = first_order_terms(mech, q, qd, u, 0.0, np.zeros(mech.m))
        b = first_order_terms(other, q, qd, u, 0.0, np.zeros(mech.m))
        for x, y in ((to_dense(a.M), to_dense(b.M)), (a.f, b.f), (a.phi, b.phi)):
            if x.shape != y.shape or not np.allclose(x, y, rtol=1e-12, atol=1e-12 * (np.max(np.abs(x), initial=0) + 1e-300)):
                same = False
    if not same:
        raise ModelError(f"sweep: model {name!r} rebuilt is not this mechanism (other coordinates, parameters or "
                         "equations); pass model= naming the factory that built it, with its values")
    return name, tuple(sorted(values.items()))


def sweep(mech: Mechanism, grid: Grid, method: str = "mcs", *, eigs="all", guess=None, coordinates=(),
          executor: str = "serial", workers: int | None = None, scheduler: str | None = None,
          chunk: int | None = None, model=None, bounds: bool = True, sensitivities: bool = False,
          progress: bool | None = None, **options) -> Sweep:
    """Sweep a mechanism's parameters over a grid: continued equilibria, linearizations, tracked modes.

    Parameters
    ----------
    mech : Mechanism
        The mechanism; its current parameter values hold for the parameters not swept.
    grid : Grid
        From :func:`linexport.grid` or :func:`linexport.points`.
    method, eigs, **options
        As for :func:`linexport.linearize` (``eigs``: "all" or k modes).
    bounds : bool
        Every eigenvalue's error bound (the ``bound`` column, and ``stability`` judged against it).  On the
        four-bar N = 5 a point takes 1.4 ms in equilibrium and linearization with them, 0.9 without
        (batched, README "Stability studies"); ``bounds=False`` leaves the column NaN and judges stability
        by the sign against rounding alone.
    sensitivities : bool
        Add each eigenvalue's exact derivative with respect to each swept parameter (:func:`.sensitivity`:
        the constrained system's, which UCS's approach as α grows), as columns ``d<name>_real`` and
        ``d<name>_imag``: first-order predictions between the points, s(p + Δ) ≈ s(p) + Δ ds/dp.
    guess : array or mapping, optional
        Equilibrium guess at the first point (default: the model's).
    coordinates : sequence of str
        Equilibrium coordinates to put in the table.
    executor : {"serial", "processes", "dask"}
        Where the chunks run: this process, ``workers`` local processes, or a Dask cluster — ``scheduler``
        (an address), else a ``LocalCluster`` of ``workers`` single-threaded workers.
    chunk : int, optional
        Points per chunk (the same whatever the executor, so that the results are too); default
        :data:`CHUNK`, or :data:`CHUNK_BATCHED` where the chunks are solved as arrays (:mod:`.batched`).
    model : str or (str, mapping), optional
        For processes and Dask: the model's name or ``module:function`` target the workers rebuild it from,
        optionally with the values to build it with (default: the mechanism's name and structural options,
        which works for gallery models).
    progress : bool, optional
        A progress bar (default: when standard error is a terminal).

    Returns
    -------
    Sweep
    """
    pd = _pandas()
    if executor not in EXECUTORS:
        raise MethodError(f"sweep: executor must be one of {', '.join(EXECUTORS)}, received {executor!r}")
    if not isinstance(grid, Grid):
        raise MethodError(f"sweep: expected a Grid (lx.grid(...) or lx.points(...)), received {type(grid).__name__}")
    known = {p.name for p in mech.parameters}
    for name in grid.names:
        if name not in known:
            raise MethodError(f"sweep: {mech.name!r} has no parameter {name!r}; expected one of {', '.join(sorted(known))}")
    for c in coordinates:
        mech.index(c)
    if not (eigs == "all" or (isinstance(eigs, (int, np.integer)) and not isinstance(eigs, bool) and eigs >= 1)):
        raise MethodError(f"sweep: eigs must be 'all' or a positive number of modes, received {eigs!r}")
    if chunk is not None and (not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1):
        raise MethodError(f"sweep: chunk must be a positive integer, received {chunk!r}")
    settings = _Settings(method, eigs, tuple(sorted(options.items())), tuple(coordinates), bool(bounds),
                         tuple(grid.names) if sensitivities else ())
    if chunk is None:
        chunk = CHUNK_BATCHED if batchable(mech, settings) else CHUNK
    start = time.perf_counter()
    starts = list(range(0, len(grid), chunk))
    # the coarse pass: each chunk's first equilibrium, continued along the chunk starts
    default, seeds, history, start_jumped = mech.guess(guess), [], [], []
    with one_blas_thread():
        for i in starts:
            trial, step_size = predict(history, grid.values[i], default)
            leapt = False
            try:
                op = static_equilibrium(mech.with_parameters(**grid.point(i)), trial)
                leapt = bool(history) and jumped(np.asarray(op.q), trial, step_size)
                history.append((grid.values[i], np.asarray(op.q)))
            except LinexportError:
                pass  # that chunk starts from the last good one; its first point reports its own error
            seeds.append(history[-1][1] if history else default)
            start_jumped.append(leapt)
    pieces = [(grid.values[i:i + chunk], seed) for i, seed in zip(starts, seeds)]
    bar = progress_bar(len(grid), f"sweep {mech.name}", terminal() if progress is None else bool(progress))
    results: list = [None] * len(pieces)
    if executor == "serial":
        for j, (rows, seed) in enumerate(pieces):
            results[j] = _chunk(mech, rows, grid.names, seed, settings)
            bar.update(len(rows))
    else:
        model_name, structure = _recipe(mech, model)
        base = tuple((p.name, float(v)) for p, v in zip(mech.parameters, mech.parameter_values))
        args = [(model_name, structure, base, rows, grid.names, seed, settings) for rows, seed in pieces]
        if executor == "processes":
            results = _run_processes(args, workers, bar)
        else:
            results = _run_dask(args, workers, scheduler, bar)
    bar.close()
    results = [piece.with_continuation(0, "jumped") if leapt and len(piece) and piece.continuation[0] == "start"
               else piece for piece, leapt in zip(results, start_jumped)]  # a chunk's start judged by the coarse pass
    records = Records.concat(results)
    table = _table(pd, records, grid, method, settings.coordinates)
    return Sweep(table=table, grid=grid, executor=executor, chunks=len(pieces), seconds=time.perf_counter() - start,
                 notes=_state_notes(records, method))


#: At most this many runs of points with the same states are named in the note that they change.
STATE_RUNS_SHOWN = 4


def _state_notes(records: Records, method: str) -> tuple[Note, ...]:
    """A note if the linearizations' states differ between points (MCS chose its independent coordinates
    anew), naming the runs of consecutive points (in visiting order) that share them."""
    runs = []  # [states, first point, last point]
    for i, states in enumerate(records.states):
        if states is None:
            continue
        if runs and runs[-1][0] == states:
            runs[-1][2] = i
        else:
            runs.append([states, i, i])
    if len({states for states, _, _ in runs}) < 2:
        return ()
    shown = "; ".join(f"{', '.join(states)} at point{f's {a}-{b}' if b > a else f' {a}'}"
                      for states, a, b in runs[:STATE_RUNS_SHOWN])
    more = f"; ... ({len(runs) - STATE_RUNS_SHOWN} more changes)" if len(runs) > STATE_RUNS_SHOWN else ""
    return (Note("independent-coordinates",
                 f"{method.upper()} chose other independent coordinates at some points: {shown}{more}; the modes "
                 "are tracked by their shapes in q, unaffected, but the states (and state-space models) of those "
                 "points differ; pass independent=... to keep one choice"),)


def _run_processes(args, workers, bar):
    import concurrent.futures as cf
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")  # no fork of a process holding BLAS and CasADi state
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(_remote_chunk, *a) for a in args]
        for f, a in zip(futures, args):
            f.add_done_callback(lambda _f, n=len(a[3]): bar.update(n))
        return [f.result() for f in futures]


def _run_dask(args, workers, scheduler, bar):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise MethodError("sweep: executor='dask' needs dask.distributed (pip install linexport[dask])") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        if client.dashboard_link and not bar.disable:
            bar.write(f"Dask dashboard: {client.dashboard_link}")
        futures = [client.submit(_remote_chunk, *a, pure=False) for a in args]
        out = []
        for f, a in zip(futures, args):
            out.append(f.result())
            bar.update(len(a[3]))
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _mode_ids(rec: Records) -> np.ndarray:
    """Each eigenvalue's mode identity (E,), continued from the last solved point with as many modes (both
    with shapes: :func:`.tracking.match_stack` on all such pairs at once), new ones elsewhere.

    Along a chain of tracked points the placement of the chain's first identities is the composition of the
    matchings, σ_i = perm_i ∘ σ_(i−1), computed for all points at once by a segmented prefix scan (log₂ of
    the chain length steps of composing every point's permutation with the one 2^s points back)."""
    solved = np.flatnonzero(rec.counts > 0)
    off, counts, shaped = rec.offsets, rec.counts, rec.has_shapes
    ids = np.zeros(len(rec.eigenvalues), int)
    if not solved.size:
        return ids
    prev, cur = solved[:-1], solved[1:]
    tracked = np.concatenate([[False], (counts[prev] == counts[cur]) & shaped[prev] & shaped[cur]])
    # chains: a solved point not tracked from its predecessor starts one (new identities)
    starts = np.flatnonzero(~tracked)
    chain = np.cumsum(~tracked) - 1  # each solved point's chain
    first_id = np.concatenate([[0], np.cumsum(counts[solved[starts]])[:-1]])
    for K in np.unique(counts[solved]):
        sel = np.flatnonzero(counts[solved] == K)  # the solved points with K modes (chains never mix K)
        pts = solved[sel]
        sigma = np.tile(np.arange(K), (sel.size, 1))  # placement of the chain's first identities
        t = tracked[sel]
        if np.any(t):
            a = solved[sel[t] - 1]  # the predecessors (solved, with K modes)
            ia, ib = off[a][:, None] + np.arange(K), off[pts[t]][:, None] + np.arange(K)
            sigma[t] = match_stack(rec.eigenvalues[ia], rec.shapes[ia].transpose(0, 2, 1), rec.eigenvalues[ib],
                                   rec.shapes[ib].transpose(0, 2, 1))
            # segmented scan: σ_i ← σ_i ∘ σ_(i−step) while i − step is in i's chain (positions within sel)
            c = chain[sel]
            step = 1
            while step < sel.size:
                back = np.arange(sel.size) - step
                use = (back >= 0) & (c == c[np.maximum(back, 0)])
                if not np.any(use):
                    break
                sigma[use] = np.take_along_axis(sigma[use], sigma[back[use]], axis=1)
                step *= 2
        # ids of point i: its chain's first identities placed by σ_i
        base = first_id[chain[sel]][:, None] + np.arange(K)
        rows = off[pts][:, None] + sigma
        ids[rows.reshape(-1)] = base.reshape(-1)
    return ids


def _table(pd, rec: Records, grid: Grid, method: str, coordinates: tuple[str, ...]):
    """Rows point × mode with tracked identities (see :func:`.tracking.match`), built column by column: a
    solved point's modes in the order of their identities, a failed point one row without a mode."""
    names = ["point", *grid.names, "continuation", "mode", "eigenvalue", "real", "imag", "frequency_hz",
             "damping_ratio", "bound", "stability", "method", "notes", "seconds_equilibrium", "seconds_linearize",
             "error"]
    B = len(rec)
    if not B:
        return pd.DataFrame({c: [] for c in names})
    ids = _mode_ids(rec)
    counts = rec.counts
    rows = np.maximum(counts, 1)  # a failed point: one row
    point = np.repeat(np.arange(B), rows)
    failed = counts[point] == 0
    take = np.full(point.size, -1)  # each row's eigenvalue: its point's in the order of their identities
    take[~failed] = np.lexsort((ids, np.repeat(np.arange(B), counts)))

    def rows_of(x, missing):  # x at each row's eigenvalue (-1: the sentinel appended)
        return np.append(x, missing)[take]

    missing = complex(np.nan, np.nan)  # a failed point's row: NaN real and imaginary parts
    S, Bd, mode = rows_of(rec.eigenvalues, missing), rows_of(rec.bounds, np.nan), rows_of(ids, -1)
    mod = np.abs(S)
    starts = np.concatenate([[0], np.cumsum(rows)[:-1]])
    scale = np.repeat(np.maximum.reduceat(np.where(failed, 0.0, mod), starts), rows)  # each point's max |s|
    kinds = stability_kinds(S, Bd, scale=scale)
    table = {"point": point}
    for j, name in enumerate(grid.names):
        table[name] = rec.values[point, j]
    table["continuation"] = rec.continuation[point]
    for j, c in enumerate(coordinates):
        table[c] = rec.coords[point, j]
    with np.errstate(invalid="ignore", divide="ignore"):
        table.update({
            "mode": np.where(failed, np.nan, mode) if np.any(failed) else mode,
            "eigenvalue": S, "real": S.real, "imag": S.imag,
            "frequency_hz": mod / (2 * math.pi), "damping_ratio": np.where(mod > 0, -S.real / mod, np.nan),
            "bound": Bd, "stability": np.where(failed, None, np.array(KINDS, dtype=object)[kinds]),
            "method": np.where(failed, None, method), "notes": rec.notes[point],
            "seconds_equilibrium": rec.t_eq[point], "seconds_linearize": rec.t_lin[point],
            "error": rec.error[point]})
    for name, d in rec.d.items():
        dv = rows_of(d, missing)
        table[f"d{name}_real"], table[f"d{name}_imag"] = dv.real, dv.imag
    return pd.DataFrame(table)
