"""Associative prefix scan over a time axis, vectorised in chunks (numpy).

The Kalman filter and the RTS smoother are prefix "sums" of an associative operator on small
matrices (Sarkka & Garcia-Fernandez, IEEE TAC 2021, "Temporal parallelization of Bayesian
smoothers").  A step-by-step loop costs ~15 numpy calls per sample, each dominated by call
overhead on 8 x 8 matrices; here the N elements are cut into ~sqrt(N) chunks of ~sqrt(N): one
loop along the chunks (all chunks at once), one along the chunk totals, and one vectorised
fix-up, so ~2 sqrt(N) operator calls on stacks of matrices do the work of N.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def prefix_scan(elems: tuple, op: Callable, identity: Callable) -> tuple:
    """Inclusive scan r_k = e_0 (op) e_1 (op) ... e_k of a tuple of arrays with time axis 0.

    op(a, b): a earlier, b later, tuples of arrays with equal leading shape; identity(shape)
    returns the neutral element with that leading shape (pads the last chunk).
    """
    N = len(elems[0])
    c = max(1, math.isqrt(N))
    m = -(-N // c)
    pad = m * c - N
    if pad:
        ident = identity((pad,))
        elems = tuple(_cat(e, i) for e, i in zip(elems, ident, strict=True))
    chunks = tuple(e.reshape(m, c, *e.shape[1:]) for e in elems)
    acc = [tuple(e[:, 0] for e in chunks)]
    for i in range(1, c):  # along every chunk at once
        acc.append(op(acc[-1], tuple(e[:, i] for e in chunks)))
    acc = tuple(_stack([a[k] for a in acc], 1) for k in range(len(elems)))  # (m, c, ...)
    totals = [tuple(a[0, -1] for a in acc)]
    for j in range(1, m - 1):  # along the chunk totals
        totals.append(op(totals[-1], tuple(a[j, -1] for a in acc)))
    if m > 1:
        before = tuple(_stack([t[k] for t in totals], 0) for k in range(len(elems)))  # (m-1,)
        before = tuple(b[:, None].repeat(c, 1) for b in before)
        rest = op(before, tuple(a[1:] for a in acc))
        acc = tuple(_cat(a[:1], r) for a, r in zip(acc, rest, strict=True))
    return tuple(a.reshape(m * c, *a.shape[2:])[:N] for a in acc)


def _cat(a, b):
    return np.concatenate([a, b], 0)


def _stack(items, axis):
    return np.stack(items, axis)
