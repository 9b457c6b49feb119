"""Pause Python's cyclic garbage collector around the hot loops.

The simulator and the estimators allocate millions of short-lived tuples, arrays and autograd
nodes, all freed by reference counting.  They still count towards the cyclic collector's
thresholds, whose full passes walk every object of the imported stack (torch, Hydra, Lightning):
measured on a 50 s VT estimate, 0.40-0.44 s with the collector paused against 0.40-0.88 s with
it running.  Paused for the call, restored afterwards (cycles made meanwhile are collected then
as usual).
"""

from __future__ import annotations

import functools
import gc
from contextlib import contextmanager


@contextmanager
def gc_paused():
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def without_gc(fn):
    """Run `fn` with the cyclic collector paused."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with gc_paused():
            return fn(*args, **kwargs)

    return wrapper
