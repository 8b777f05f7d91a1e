r"""Parameter sweeps: continued equilibria, linearizations and tracked modes over a grid, run serially, in
local processes or on a Dask cluster, collected in a tidy table.

The grid is visited in continuation order (:mod:`.grid`) and cut into chunks of consecutive points.  The
equilibria at the chunks' first points are found first, in order, each continued from the previous one (a
coarse pass along the branch); each chunk then continues point by point from its first, with a secant
predictor.  The work of a chunk is the same whatever runs it, on one BLAS thread, so the results are the
same — bitwise for MCS and RCS — serially, in processes or on Dask.  Mode identities are assigned after all
points are in (:mod:`.tracking`).  A point that fails keeps its row, with the error.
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
from ..stability import stability_verdict
from .grid import Grid
from .sensitivity import sensitivity
from .tracking import match

__all__ = ["EXECUTORS", "Sweep", "sweep"]

EXECUTORS = ("serial", "processes", "dask")
#: Points per chunk (the unit of work sent to a process or Dask worker) unless the caller says otherwise.
CHUNK = 64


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
    spec = lin.spectrum
    R = to_dense(lin.R)
    shapes = R @ spec.right[: R.shape[1]] if spec.right is not None else None
    s_phys = np.asarray(lin.eigenvalues())
    if s.sensitivities:  # ds/dp of each eigenvalue: the constrained pencil's, matched to the nearest
        try:
            S = sensitivity(m, op, s.sensitivities)
        except LinexportError as exc:
            out["error"] = f"{type(exc).__name__}: {exc}"
            return out
        _, near = linear_sum_assignment(np.abs(s_phys[:, None] - S.eigenvalues[None, :]))  # one to one
        out["d"] = {name: S.d_eigenvalues[near, j] for j, name in enumerate(S.parameters)}
        out["sensitivity_notes"] = [n.kind for n in S.notes]
    bounds = np.full(s_phys.size, np.nan) if lin.eigenvalue_bounds is None else np.asarray(lin.eigenvalue_bounds)
    out.update(q=np.asarray(op.q), eigenvalues=s_phys, bounds=bounds, states=tuple(lin.states),
               shapes=shapes, t_eq=t1 - t0, t_lin=t2 - t1, notes=",".join(sorted({n.kind for n in lin.notes} | set(out.get("sensitivity_notes", ())))) or None,
               coords={c: float(op.q[m.index(c)]) for c in s.coordinates})
    return out


#: A continued equilibrium that lands farther than this many times the last step from its secant predictor
#: (whose error is second order in the step) has probably jumped to another branch, or passed a fold: the
#: row's ``continuation`` says "jumped".
JUMP_FACTOR = 2.0


def _predict(history: list, row: np.ndarray, default) -> tuple[np.ndarray, float]:
    """The next equilibrium guess from the last ones (parameter row, q): the secant predictor where the
    last two steps are collinear (with the step it predicts, which judges jumps), else the last q."""
    if not history:
        return default, math.inf
    guess, step_size = history[-1][1], math.inf
    if len(history) >= 2 and np.any(history[-1][0] != history[-2][0]):
        (p1, q1), (p0, q0) = history[-1], history[-2]
        step, last = row - p1, p1 - p0
        ratio = float(step @ last / (last @ last)) if last @ last > 0 else 0.0
        collinear = abs(float(step @ last)) >= (1 - 1e-9) * np.linalg.norm(step) * np.linalg.norm(last)
        if collinear and 0 < ratio <= 2:
            guess = q1 + ratio * (q1 - q0)
            step_size = ratio * float(np.linalg.norm(q1 - q0, np.inf))
    return guess, step_size


def _jumped(q: np.ndarray, guess: np.ndarray, step_size: float) -> bool:
    moved = float(np.linalg.norm(q - guess, np.inf))
    return moved > JUMP_FACTOR * step_size + 1e-6 * max(float(np.linalg.norm(guess, np.inf)), 1.0)


def _batchable(mech: Mechanism, s: _Settings) -> bool:
    """Whether a chunk's points are solved together (:func:`_batched_chunk`): MCS, the whole spectrum, no
    sensitivities, a model that :func:`linexport.linearize_batch` and :func:`linexport.static_equilibria`
    vectorise (at most DENSE_MAX coordinates, with constraints)."""
    from ..matrices import use_dense

    opts = dict(s.options)
    return (s.method == "mcs" and s.eigs == "all" and not s.sensitivities and use_dense(mech.n) and mech.m > 0
            and opts.get("basis", "partition") == "partition" and "solver" not in opts)


def _chunk(mech: Mechanism, chunk: np.ndarray, names, start_guess, s: _Settings) -> list[dict]:
    """A chunk of consecutive points, each continued from the last (secant predictor), on one BLAS thread;
    solved together where the model allows (:func:`_batched_chunk`)."""
    if _batchable(mech, s):
        with one_blas_thread():
            return _batched_chunk(mech, chunk, names, start_guess, s)
    results, history = [], []
    with one_blas_thread():
        for row in chunk:
            values = dict(zip(names, row))
            guess, step_size = _predict(history, row, start_guess)
            how = "continued" if history else "start"
            res = _point(mech, values, guess, s)
            if res["q"] is not None:
                if _jumped(res["q"], guess, step_size):
                    how = "jumped"
                history.append((row, res["q"]))
            res["continuation"] = how
            results.append(res)
    return results


def _batched_chunk(mech: Mechanism, chunk: np.ndarray, names, start_guess, s: _Settings) -> list[dict]:
    """A chunk solved in blocks of :data:`~linexport.terms.BATCH_WIDTH` points: the first two points one by
    one (as :func:`_chunk`), then each block's equilibria together from the secant predictor of the last
    two solved points (:func:`linexport.static_equilibria`; where the rows are not collinear, from the
    last point), and all linearizations together (:func:`linexport.linearize_batch`).  A point the batch
    leaves goes the single-point way inside those calls; a point whose equilibrium fails is solved again
    alone from its predictor, and reports its own error."""
    from ..equilibrium import static_equilibria
    from ..linearize import linearize_batch
    from ..terms import BATCH_WIDTH

    B = len(chunk)
    ops, how, t_eq = [None] * B, ["continued"] * B, [0.0] * B
    errors: list = [None] * B
    mechs: list = [None] * B
    for j, row in enumerate(chunk):
        try:
            mechs[j] = mech.with_parameters(**dict(zip(names, row)))
        except LinexportError as exc:  # a parameter value out of range: that point's row says so
            errors[j] = f"{type(exc).__name__}: {exc}"
    valid = [j for j in range(B) if mechs[j] is not None]
    history: list = []
    with warnings.catch_warnings():  # a point's warnings travel in its rows' notes, not on stderr
        warnings.simplefilter("ignore", LinexportWarning)
        i = 0  # position in ``valid``
        while i < len(valid):
            width = 1 if len(history) < 2 else BATCH_WIDTH
            block = valid[i:i + width]
            guesses = [(_predict(history, chunk[j], start_guess) if len(history) < 2
                        else _extrapolate(history, chunk[j]))[0] for j in block]
            t0 = time.perf_counter()
            alone = False
            try:
                solved = list(static_equilibria([mechs[j] for j in block], guesses))
            except LinexportError:  # one of them failed: each is solved alone below, from its own predictor
                solved, alone = [None] * len(block), True
            share = (time.perf_counter() - t0) / len(block)
            i += len(block)
            for pos, (j, op) in enumerate(zip(block, solved)):
                t_eq[j] = share
                guess, step = _predict(history, chunk[j], start_guess)  # the one-by-one predictor
                if op is None or (len(block) > 1 and _jumped(np.asarray(op.q), guess, step)):
                    # the block's far predictor may have found another solution, or none: this point from its
                    # own predictor, as one by one, and the rest of the block anew from it
                    t0 = time.perf_counter()
                    try:
                        op = static_equilibrium(mechs[j], guess)
                    except LinexportError as exc:
                        op, errors[j] = None, f"{type(exc).__name__}: {exc}"
                    t_eq[j] += time.perf_counter() - t0
                    # the rest of the block anew from this point (a failed block: each one by one)
                    restart = not alone and pos + 1 < len(block)
                else:
                    restart = False
                if op is not None:
                    ops[j] = op
                    how[j] = "start" if not history else ("jumped" if _jumped(np.asarray(op.q), guess, step)
                                                          else "continued")
                    history.append((chunk[j], np.asarray(op.q)))
                if restart:
                    i = valid.index(j) + 1
                    break
        good = [j for j in range(B) if ops[j] is not None]
        t0 = time.perf_counter()
        try:
            lins = dict(zip(good, linearize_batch([mechs[j] for j in good], [ops[j] for j in good], s.method,
                                                  eigs=s.eigs, vectors=True, bounds=s.bounds, **dict(s.options))))
        except LinexportError:  # one of them failed: each alone (and reports its error)
            lins = {}
            for j in good:
                try:
                    lins[j] = linearize_batch([mechs[j]], [ops[j]], s.method, eigs=s.eigs, vectors=True,
                                              bounds=s.bounds, **dict(s.options))[0]
                except LinexportError as exc:
                    errors[j] = f"{type(exc).__name__}: {exc}"
        t_lin = (time.perf_counter() - t0) / max(len(good), 1)
    results = []
    for j in range(B):
        out: dict = {"values": dict(zip(names, chunk[j])), "error": errors[j], "q": None, "continuation": how[j]}
        lin = lins.get(j)
        if lin is not None and errors[j] is None:
            op = ops[j]
            spec = lin.spectrum
            R = to_dense(lin.R)
            s_phys = np.asarray(spec.physical)
            bounds = np.full(s_phys.size, np.nan) if lin.eigenvalue_bounds is None else np.asarray(lin.eigenvalue_bounds)
            out.update(q=np.asarray(op.q), eigenvalues=s_phys, bounds=bounds, states=tuple(lin.states),
                       shapes=R @ spec.right[: R.shape[1]] if spec.right is not None else None, t_eq=t_eq[j],
                       t_lin=t_lin, notes=",".join(sorted({n.kind for n in lin.notes})) or None,
                       coords={c: float(op.q[mechs[j].index(c)]) for c in s.coordinates})
        results.append(out)
    return results


def _extrapolate(history: list, row: np.ndarray) -> tuple[np.ndarray, float]:
    """A guess for a point further along the line of the last two solved ones (the secant, any distance
    ahead, with the step it predicts), or the last q where ``row`` is off that line."""
    (p1, q1), (p0, q0) = history[-1], history[-2]
    step, last = row - p1, p1 - p0
    if not last @ last > 0:
        return q1, math.inf
    ratio = float(step @ last / (last @ last))
    collinear = abs(float(step @ last)) >= (1 - 1e-9) * np.linalg.norm(step) * np.linalg.norm(last)
    if not (collinear and ratio > 0):
        return q1, math.inf
    return q1 + ratio * (q1 - q0), ratio * float(np.linalg.norm(q1 - q0, np.inf))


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
          chunk: int = CHUNK, model=None, bounds: bool = True, sensitivities: bool = False,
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
    chunk : int
        Points per chunk (the same whatever the executor, so that the results are too).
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
    if not isinstance(chunk, int) or chunk < 1:
        raise MethodError(f"sweep: chunk must be a positive integer, received {chunk!r}")
    settings = _Settings(method, eigs, tuple(sorted(options.items())), tuple(coordinates), bool(bounds),
                         tuple(grid.names) if sensitivities else ())
    start = time.perf_counter()
    starts = list(range(0, len(grid), chunk))
    # the coarse pass: each chunk's first equilibrium, continued along the chunk starts
    default, seeds, history, start_jumped = mech.guess(guess), [], [], []
    with one_blas_thread():
        for i in starts:
            trial, step_size = _predict(history, grid.values[i], default)
            jumped = False
            try:
                op = static_equilibrium(mech.with_parameters(**grid.point(i)), trial)
                jumped = bool(history) and _jumped(np.asarray(op.q), trial, step_size)
                history.append((grid.values[i], np.asarray(op.q)))
            except LinexportError:
                pass  # that chunk starts from the last good one; its first point reports its own error
            seeds.append(history[-1][1] if history else default)
            start_jumped.append(jumped)
    pieces = [(grid.values[i:i + chunk], seed) for i, seed in zip(starts, seeds)]
    bar = progress_bar(len(grid), f"sweep {mech.name}", terminal() if progress is None else bool(progress))
    results: list[list[dict]] = [None] * len(pieces)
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
    for piece, jumped in zip(results, start_jumped):  # a chunk's start judged by the coarse pass
        if jumped and piece and piece[0]["continuation"] == "start":
            piece[0]["continuation"] = "jumped"
    flat = [r for piece in results for r in piece]
    table = _table(pd, flat, grid, method)
    return Sweep(table=table, grid=grid, executor=executor, chunks=len(pieces), seconds=time.perf_counter() - start,
                 notes=_state_notes(flat, method))


#: At most this many runs of points with the same states are named in the note that they change.
STATE_RUNS_SHOWN = 4


def _state_notes(flat: list[dict], method: str) -> tuple[Note, ...]:
    """A note if the linearizations' states differ between points (MCS chose its independent coordinates
    anew), naming the runs of consecutive points (in visiting order) that share them."""
    runs = []  # [states, first point, last point]
    for i, res in enumerate(flat):
        if res["error"] is not None:
            continue
        if runs and runs[-1][0] == res["states"]:
            runs[-1][2] = i
        else:
            runs.append([res["states"], i, i])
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


def _table(pd, flat: list[dict], grid: Grid, method: str):
    """Rows point × mode with tracked identities (see :func:`.tracking.match`)."""
    rows = []
    columns = ["point", *grid.names, "continuation", "mode", "eigenvalue", "real", "imag", "frequency_hz",
               "damping_ratio", "bound", "stability", "method", "notes", "seconds_equilibrium", "seconds_linearize",
               "error"]
    prev = None  # (eigenvalues, shapes, ids) of the last point with modes
    next_id = 0
    for i, res in enumerate(flat):
        base = {"point": i, **res["values"], "continuation": res.get("continuation")}
        if res["error"] is not None:
            rows.append({**base, "mode": None, "error": res["error"]})
            continue
        s, b, shapes = res["eigenvalues"], res["bounds"], res["shapes"]
        if prev is not None and prev[0].size == s.size and shapes is not None and prev[1] is not None:
            perm = match(prev[0], prev[1], s, shapes)
            ids = np.empty(s.size, dtype=int)
            ids[perm] = prev[2]
        else:
            ids = np.arange(next_id, next_id + s.size)
            next_id += s.size
        prev = (s, shapes, ids)
        kinds = stability_verdict(s, b).kinds if s.size else ()
        for k in np.argsort(ids):
            z = complex(s[k])
            mod = abs(z)
            rows.append({**base, **res["coords"], "mode": int(ids[k]), "eigenvalue": z, "real": z.real, "imag": z.imag,
                         "frequency_hz": mod / (2 * math.pi), "damping_ratio": -z.real / mod if mod > 0 else math.nan,
                         "bound": float(b[k]), "stability": kinds[k], "method": method, "notes": res["notes"],
                         "seconds_equilibrium": res["t_eq"], "seconds_linearize": res["t_lin"], "error": None,
                         **{f"d{name}_{part}": float(getattr(d[k], part)) for name, d in res.get("d", {}).items()
                            for part in ("real", "imag")}})
    table = pd.DataFrame(rows)
    for c in columns:  # every column, even when every point failed
        if c not in table:
            table[c] = None
    return table
