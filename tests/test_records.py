"""A sweep's columnar records and its mode identities (study/records.py, sweep._mode_ids; issue 20).

Reference: the sequential definition of the identities — a solved point continues the last solved one
with as many modes (both with shapes) through the matching ``perm`` (mode perm[i] of the new point is
mode i of the previous), other points take new identities — computed point by point here."""

import numpy as np

from linexport.study.records import Records, objects
from linexport.study.sweep import _mode_ids
from linexport.study.tracking import match


def sequential_ids(rec):
    ids, next_id, last = np.zeros(len(rec.eigenvalues), int), 0, None
    off, counts, shaped = rec.offsets, rec.counts, rec.has_shapes
    for i in range(len(rec)):
        c = counts[i]
        if c == 0:
            continue
        a = off[i]
        if last is not None and counts[last] == c and shaped[last] and shaped[i]:
            b = off[last]
            perm = match(rec.eigenvalues[b:b + c], rec.shapes[b:b + c].T, rec.eigenvalues[a:a + c],
                         rec.shapes[a:a + c].T)
            ids[a + perm] = ids[b:b + c]
        else:
            ids[a:a + c] = np.arange(next_id, next_id + c)
            next_id += c
        last = i
    return ids


def random_records(seed, B=300, n=4):
    """Points with 2 or 3 modes whose shapes are random permutations of a fixed basis plus noise (so the
    matching is a real permutation), some failed, some without shapes."""
    rng = np.random.default_rng(seed)
    counts = np.where(rng.random(B) < 0.1, 0, np.where(rng.random(B) < 0.15, 3, 2))
    basis = rng.standard_normal((3, n)) + 1j * rng.standard_normal((3, n))
    eig, shapes = [], []
    for c in counts:
        p = rng.permutation(c)
        eig.append(np.array([-0.1 + 1j, -0.2 + 2j, -0.3 + 3j])[:c][p] + 1e-3 * rng.standard_normal(c))
        s = basis[:c][p] + 0.01 * rng.standard_normal((c, n))
        if rng.random() < 0.05:
            s = np.full((c, n), np.nan + 0j)
        shapes.append(s)
    E = int(counts.sum())
    return Records(values=np.zeros((B, 1)), error=objects("failed" if c == 0 else None for c in counts),
                   continuation=objects(["continued"] * B), t_eq=np.zeros(B), t_lin=np.zeros(B),
                   notes=objects([None] * B), states=objects(("z",) if c else None for c in counts),
                   coords=np.zeros((B, 0)), counts=counts, eigenvalues=np.concatenate(eig)[:E],
                   bounds=np.zeros(E), shapes=np.concatenate(shapes)[:E])


def test_the_scan_gives_the_sequential_identities():
    for seed in range(5):
        rec = random_records(seed)
        np.testing.assert_array_equal(_mode_ids(rec), sequential_ids(rec))


def test_records_concatenate_in_order_and_keep_tuples_as_elements():
    a, b = random_records(1, B=7), random_records(2, B=5)
    both = Records.concat([a, b])
    assert len(both) == 12 and both.states.shape == (12,)
    np.testing.assert_array_equal(both.counts, np.r_[a.counts, b.counts])
    np.testing.assert_array_equal(both.eigenvalues, np.r_[a.eigenvalues, b.eigenvalues])
    assert both.with_continuation(0, "jumped").continuation[0] == "jumped" and both.continuation[0] == "continued"
