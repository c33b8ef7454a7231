"""Fewer full garbage collections for the command-line runs.

CPython's cyclic collector runs a *full* collection (generation 2) after every 10 collections of
generation 1, and each one visits every live container object. Once numpy, scipy, sympy, numba
and matplotlib are loaded, a run holds ~3e5 of them, nearly all alive until the end, so a full
collection costs 0.1-0.3 s and finds almost nothing: in ``upg-theory verify --quick`` its six full
collections took 1.2 CPU s (8 % of the run) and freed ~10,000 objects, in ``upg-theory proofs``
two took 0.2 s (``benchmarks/bench_gc.py`` measures both in one run).

:func:`relax_full_collections` raises the generation-2 threshold, so a full collection comes after
every :data:`FULL_COLLECTION_THRESHOLD` collections of generation 1 instead. Young cycles are still
collected as before (generations 0 and 1 keep their thresholds); what waits longer is only garbage
that survived two collections, a few MB in these runs. Results do not depend on it: the collector
frees memory and never changes a computed number.
"""

from __future__ import annotations

import gc

__all__ = ["FULL_COLLECTION_THRESHOLD", "relax_full_collections"]

#: Collections of generation 1 between two full collections (CPython's default is 10).
FULL_COLLECTION_THRESHOLD = 100


def relax_full_collections() -> tuple[int, int, int]:
    """Set the generation-2 threshold to :data:`FULL_COLLECTION_THRESHOLD`; returns the old thresholds.

    Generations 0 and 1 keep their current thresholds. Call ``gc.set_threshold(*old)`` to undo.
    """
    old = gc.get_threshold()
    gc.set_threshold(old[0], old[1], max(old[2], FULL_COLLECTION_THRESHOLD))
    return old
