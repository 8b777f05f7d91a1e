"""Continuation along a sweep: the secant predictor of the next equilibrium and the test that it jumped.

A sweep solves its points in order, each from the prediction of the last two solved ones
(:func:`predict`); a solution that lands farther from that prediction than the predictor's own error
allows has probably jumped to another branch or passed a fold (:func:`jumped`).  :func:`predict_stack`
makes the same predictions for a run of consecutive points whose equilibria are known (a batch checks its
points after solving them together), :func:`extrapolate` the guesses for points further ahead.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["JUMP_FACTOR", "predict", "predict_stack", "jumped", "jumped_stack", "extrapolate"]

#: A continued equilibrium that lands farther than this many times the last step from its secant predictor
#: (whose error is second order in the step) has probably jumped to another branch, or passed a fold: the
#: row's ``continuation`` says "jumped".
JUMP_FACTOR = 2.0
#: The secant predictor is used up to this many last steps ahead (farther, the last q).
MAX_RATIO = 2.0


def predict(history: list, row: np.ndarray, default) -> tuple[np.ndarray, float]:
    """The next equilibrium guess from the last ones (parameter row, q): the secant predictor where the
    last two steps are collinear (with the step it predicts, which judges jumps), else the last q."""
    if not history:
        return default, math.inf
    if len(history) < 2:
        return history[-1][1], math.inf
    (p0, q0), (p1, q1) = history[-2], history[-1]  # :func:`predict_stack`'s rule, for the one point
    guess, size = predict_stack(np.array([p0, p1, row]), np.array([q0, q1, q1]))
    return guess[0], float(size[0])


def predict_stack(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`predict` for points 2 … L − 1 of a run of consecutive solved points (parameter rows P, L × p,
    equilibria Q, L × n), each from the two before it: the guesses (L − 2 × n) and step sizes (L − 2)."""
    p0, p1, row = P[:-2], P[1:-1], P[2:]
    q0, q1 = Q[:-2], Q[1:-1]
    step, last = row - p1, p1 - p0
    ll = np.sum(last * last, axis=1)
    sl = np.sum(step * last, axis=1)
    ratio = np.where(ll > 0, sl / np.where(ll > 0, ll, 1.0), 0.0)
    collinear = np.abs(sl) >= (1 - 1e-9) * np.linalg.norm(step, axis=1) * np.sqrt(ll)
    use = np.any(p1 != p0, axis=1) & collinear & (ratio > 0) & (ratio <= MAX_RATIO)
    guess = np.where(use[:, None], q1 + ratio[:, None] * (q1 - q0), q1)
    size = np.where(use, ratio * np.max(np.abs(q1 - q0), axis=1, initial=0.0), np.inf)
    return guess, size


def jumped(q: np.ndarray, guess: np.ndarray, step_size: float) -> bool:
    """Whether q lies farther from its predictor ``guess`` than :data:`JUMP_FACTOR` predicted steps."""
    return bool(jumped_stack(np.asarray(q)[None], np.asarray(guess)[None], np.array([step_size]))[0])


def jumped_stack(Q: np.ndarray, guess: np.ndarray, size: np.ndarray) -> np.ndarray:
    """:func:`jumped` for a stack of points (rows)."""
    moved = np.max(np.abs(Q - guess), axis=1, initial=0.0)
    return moved > JUMP_FACTOR * size + 1e-6 * np.maximum(np.max(np.abs(guess), axis=1, initial=0.0), 1.0)


def extrapolate(history: list, rows: np.ndarray) -> np.ndarray:
    """Guesses for points ``rows`` (B × p) further along the line of the last two solved ones (the secant,
    any distance ahead), or the last q where a row is off that line or behind it."""
    (p1, q1), (p0, q0) = history[-1], history[-2]
    step, last = rows - p1, p1 - p0
    ll = float(last @ last)
    if not ll > 0:
        return np.repeat(q1[None], len(rows), axis=0)
    sl = step @ last
    ratio = sl / ll
    collinear = np.abs(sl) >= (1 - 1e-9) * np.linalg.norm(step, axis=1) * math.sqrt(ll)
    use = collinear & (ratio > 0)
    return np.where(use[:, None], q1 + ratio[:, None] * (q1 - q0), q1)
