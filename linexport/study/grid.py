"""Sweep grids: Cartesian products of parameter values, or explicit point lists, in a continuation order."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Grid", "grid", "parse_axis", "points"]


@dataclass(frozen=True)
class Grid:
    """Parameter points to sweep, in the order they are visited.

    Attributes
    ----------
    names : tuple of str
        The swept parameters.
    values : ndarray, (P, d)
        One row per point, in visiting order: for a Cartesian product a boustrophedon ("snake") order,
        so that consecutive points are neighbours and each equilibrium is continued from the last.
    index : tuple of tuple
        Each point's multi-index in the product (or its position in an explicit list).
    shape : tuple of int
        The product's shape ((P,) for an explicit list).
    """

    names: tuple[str, ...]
    values: np.ndarray
    index: tuple[tuple[int, ...], ...]
    shape: tuple[int, ...]

    def __len__(self) -> int:
        return self.values.shape[0]

    def point(self, i: int) -> dict[str, float]:
        """Point ``i`` (visiting order) as a mapping."""
        return {k: float(v) for k, v in zip(self.names, self.values[i])}


def _axis(name: str, values) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"grid: {name!r} expected real numbers, received {values!r}") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ParameterError(f"grid: {name!r} expected at least one finite value, received {values!r}")
    return arr


def grid(**axes: Sequence[float]) -> Grid:
    """The Cartesian product of one or more parameter axes, e.g. ``grid(k=np.linspace(0, 50, 101), c=[0, 1])``.

    The first axis varies fastest; the visiting order snakes (the first axis runs forwards, then backwards on
    the next value of the second, …), so every step changes one parameter by one grid step.
    """
    if not axes:
        raise ParameterError("grid: expected at least one parameter axis, e.g. grid(k=[10, 20, 30])")
    names = tuple(axes)
    arrays = [_axis(k, v) for k, v in axes.items()]
    shape = tuple(a.size for a in arrays)
    order: list[tuple[int, ...]] = []
    for outer in itertools.product(*[range(s) for s in shape[:0:-1]]):  # slowest axes first
        outer = outer[::-1]
        flips = sum(outer)  # snake: reverse the fastest axis on every other line
        inner = range(shape[0]) if flips % 2 == 0 else range(shape[0] - 1, -1, -1)
        order += [(i, *outer) for i in inner]
    values = np.array([[arrays[d][idx[d]] for d in range(len(names))] for idx in order])
    return Grid(names, values, tuple(order), shape)


def points(rows: Sequence[Mapping[str, float]]) -> Grid:
    """An explicit list of points (mappings with the same parameter names), visited in the order given."""
    rows = list(rows)
    if not rows:
        raise ParameterError("points: expected at least one point")
    names = tuple(rows[0])
    for i, r in enumerate(rows):
        if tuple(r) != names:
            raise ParameterError(f"points: point {i} has parameters {tuple(r)}, expected {names}")
    values = np.array([[float(r[k]) for k in names] for r in rows])
    if not np.all(np.isfinite(values)):
        raise ParameterError("points: expected finite values")
    return Grid(names, values, tuple((i,) for i in range(len(rows))), (len(rows),))


def parse_axis(text: str) -> tuple[str, np.ndarray]:
    """``NAME=START:STOP:COUNT`` (inclusive, linear) or ``NAME=V1,V2,...`` → (name, values): the CLI's --sweep."""
    name, sep, spec = text.partition("=")
    if not sep or not name:
        raise ParameterError(f"--sweep: expected NAME=START:STOP:COUNT or NAME=V1,V2,..., received {text!r}")
    try:
        if ":" in spec:
            start, stop, count = spec.split(":")
            n = int(count)
            if n < 1:
                raise ValueError
            return name, np.linspace(float(start), float(stop), n)
        return name, np.array([float(v) for v in spec.split(",")])
    except ValueError:
        raise ParameterError(f"--sweep: expected NAME=START:STOP:COUNT (COUNT a positive integer) or "
                             f"NAME=V1,V2,..., received {text!r}") from None
