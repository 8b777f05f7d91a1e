"""A sweep's per-point results as columns: what a chunk returns, and what the table is built from.

A chunk's points travel (between processes, from Dask workers) and are assembled as :class:`Records`: a
few arrays per chunk rather than a dictionary of small arrays per point, so that a million-point sweep
moves megabytes, not millions of objects.  The eigen-data are ragged — each solved point has ``counts[i]``
eigenvalues, 0 where it failed — and stored back to back (``eigenvalues``, ``bounds``, ``shapes`` rows, the
sensitivities ``d``), point after point.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

__all__ = ["Records", "objects", "modes_of"]


def modes_of(lin) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A linearization's physical eigenvalues, their error bounds (NaN where it has none) and their mode
    shapes in q (n × count: R times the eigenvectors' displacement part; None without vectors)."""
    from ..matrices import to_dense

    spec = lin.spectrum
    s = np.asarray(spec.physical)
    bounds = np.full(s.size, np.nan) if lin.eigenvalue_bounds is None else np.asarray(lin.eigenvalue_bounds)
    if spec.right is None:
        return s, bounds, None
    R = to_dense(lin.R)
    return s, bounds, R @ spec.right[: R.shape[1]]


def objects(items) -> np.ndarray:
    """A 1-D object array of ``items`` (tuples stay elements: np.array would make a 2-D array of them)."""
    items = list(items)
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out


@dataclass(frozen=True)
class Records:
    """Consecutive sweep points' results (B points, E = counts.sum() eigenvalues).

    Attributes
    ----------
    values : ndarray (B, p)
        The swept parameters' values.
    error : ndarray of object (B,)
        None, or why the point failed.
    continuation : ndarray of object (B,)
        ``"start"``, ``"continued"`` or ``"jumped"``.
    t_eq, t_lin : ndarray (B,)
        Seconds in the equilibrium and the linearization (NaN where failed).
    notes : ndarray of object (B,)
        The kinds of the point's notes, comma-separated, or None.
    states : ndarray of object (B,)
        The linearization's states (a tuple of names), None where failed.
    coords : ndarray (B, c)
        The equilibrium coordinates asked for (NaN where failed).
    counts : ndarray of int (B,)
        Eigenvalues per point.
    eigenvalues, bounds : ndarray (E,)
        Each point's eigenvalues (complex) and their error bounds (NaN without), back to back.
    shapes : ndarray (E, n) complex
        Each eigenvalue's mode shape in q (NaN rows where the point has none).
    d : mapping of str to ndarray (E,) complex
        Each eigenvalue's derivative with respect to a swept parameter (with ``sensitivities``).
    """

    values: np.ndarray
    error: np.ndarray
    continuation: np.ndarray
    t_eq: np.ndarray
    t_lin: np.ndarray
    notes: np.ndarray
    states: np.ndarray
    coords: np.ndarray
    counts: np.ndarray
    eigenvalues: np.ndarray
    bounds: np.ndarray
    shapes: np.ndarray
    d: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.counts)

    @property
    def offsets(self) -> np.ndarray:
        """Where each point's eigenvalues start (B,)."""
        return np.concatenate([[0], np.cumsum(self.counts)[:-1]]).astype(int)

    @property
    def solved(self) -> np.ndarray:
        """Whether each point succeeded (B,)."""
        return np.array([e is None for e in self.error], bool)

    @property
    def has_shapes(self) -> np.ndarray:
        """Whether each point's modes have shapes (B,)."""
        missing = np.isnan(self.shapes[:, 0]) if self.shapes.shape[1] else np.ones(len(self.eigenvalues), bool)
        out = self.counts > 0
        if np.any(out):  # no missing row among the point's own
            out[out] = np.add.reduceat(missing.astype(int), self.offsets[out]) == 0
        return out

    def with_continuation(self, i: int, how: str) -> "Records":
        """The same records with point i's continuation replaced."""
        cont = self.continuation.copy()
        cont[i] = how
        return replace(self, continuation=cont)

    @classmethod
    def from_points(cls, points: list[dict], n: int, coordinates: tuple[str, ...],
                    dnames: tuple[str, ...] = ()) -> "Records":
        """From one record per point (a dict: ``values``, ``error``, ``continuation``, and where solved
        ``eigenvalues``, ``bounds``, ``shapes`` (n × count or None), ``states``, ``t_eq``, ``t_lin``, ``notes``,
        ``coords``, optionally ``d``)."""
        ok = [p["error"] is None for p in points]
        counts = np.array([np.asarray(p["eigenvalues"]).size if o else 0 for p, o in zip(points, ok)], int)

        def cat(parts, shape, dtype):
            return np.concatenate(parts) if parts else np.zeros(shape, dtype)

        eig = cat([np.asarray(p["eigenvalues"], complex) for p, o in zip(points, ok) if o], (0,), complex)
        bnd = cat([np.asarray(p["bounds"], float) for p, o in zip(points, ok) if o], (0,), float)
        shapes = cat([np.asarray(p["shapes"], complex).T if p["shapes"] is not None
                      else np.full((c, n), np.nan + 0j) for p, o, c in zip(points, ok, counts) if o], (0, n), complex)
        d = {name: cat([np.asarray(p["d"][name], complex) if "d" in p else np.full(c, np.nan + 0j)
                        for p, o, c in zip(points, ok, counts) if o], (0,), complex) for name in dnames}
        names = list(points[0]["values"]) if points else []
        return cls(
            values=np.array([[p["values"][k] for k in names] for p in points], float).reshape(len(points), len(names)),
            error=objects(p["error"] for p in points),
            continuation=objects(p.get("continuation") for p in points),
            t_eq=np.array([p["t_eq"] if o else np.nan for p, o in zip(points, ok)], float),
            t_lin=np.array([p["t_lin"] if o else np.nan for p, o in zip(points, ok)], float),
            notes=objects(p.get("notes") if o else None for p, o in zip(points, ok)),
            states=objects(tuple(p["states"]) if o else None for p, o in zip(points, ok)),
            coords=np.array([[p["coords"][c] if o else np.nan for c in coordinates] for p, o in zip(points, ok)],
                            float).reshape(len(points), len(coordinates)),
            counts=counts, eigenvalues=eig, bounds=bnd, shapes=shapes, d=d)

    @classmethod
    def concat(cls, parts: list["Records"]) -> "Records":
        """The records of consecutive runs, in order."""
        def cat(name):
            return np.concatenate([getattr(p, name) for p in parts])

        names = set().union(*(p.d for p in parts)) if parts else set()
        return cls(values=cat("values"), error=cat("error"), continuation=cat("continuation"), t_eq=cat("t_eq"),
                   t_lin=cat("t_lin"), notes=cat("notes"), states=objects(s for p in parts for s in p.states),
                   coords=cat("coords"), counts=cat("counts"),
                   eigenvalues=cat("eigenvalues"), bounds=cat("bounds"), shapes=cat("shapes"),
                   d={name: np.concatenate([p.d.get(name, np.full(len(p.eigenvalues), np.nan + 0j)) for p in parts])
                      for name in sorted(names)})
