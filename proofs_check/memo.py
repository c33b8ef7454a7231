"""Memoisation of the decision primitives: the same question is decided once per process.

Every primitive of :mod:`proofs_check.primitives` is a pure function of its arguments (sympy
expressions, a :class:`~proofs_check.primitives.Domain`, options): the same call always returns
the same :class:`~proofs_check.primitives.Verdict`.  The audit asks some questions more than once
(the monotonicity of :math:`f_1` backs several claims), and a mutation run
(:mod:`proofs_check.mutants`) re-runs a check once per mutant, where every site but the mutated
one asks exactly what the unmutated run asked.  :func:`memoised` answers a repeated call from a
table instead of deciding it again.

The memo sits *below* :func:`proofs_check.sites.mutable`: sites are still numbered and mutated on
every call; only the decision of identical (possibly mutated) arguments is shared.  The audit
and its mutation runs decide by the same route in the same order, so a verdict stored by one is
the verdict of the other; a call with an argument that cannot be keyed (unhashable) is decided
afresh.  Exceptions (and time-outs) are never stored.
"""

from __future__ import annotations

import functools
import inspect
from collections import OrderedDict

__all__ = ["memoised", "memo_key", "clear_memo", "memo_info", "MEMO_SIZE"]

#: Verdicts kept per primitive (least recently used dropped first): the audit makes ~300 calls,
#: a mutation run of every check a few thousand distinct ones.
MEMO_SIZE = 8192

_TABLES: dict = {}
_STATS = {"hits": 0, "misses": 0}


def memo_key(value):
    """A hashable key equal for equal arguments, distinguishing types (``0.5`` from ``1/2``).

    Raises
    ------
    TypeError
        If ``value`` (or a part of it) cannot be keyed.
    """
    key_of = getattr(value, "memo_key", None)
    if callable(key_of):
        return (type(value).__name__, key_of())
    if isinstance(value, (tuple, list)):
        return (type(value).__name__, tuple(memo_key(v) for v in value))
    if isinstance(value, dict):
        return ("dict", tuple((memo_key(k), memo_key(v)) for k, v in value.items()))
    if isinstance(value, (set, frozenset)):
        return ("set", frozenset(memo_key(v) for v in value))
    hash(value)  # raises TypeError for an unhashable value
    return (type(value), value)


def memoised(fn):
    """Decorator: answer repeated calls of the pure primitive ``fn`` from a table."""
    table: OrderedDict = OrderedDict()
    _TABLES[fn.__qualname__] = table
    sig = inspect.signature(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            # keyed on the bound arguments, defaults applied: a call spelling a default (as a
            # mutation site does) is the same question as one leaving it out
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            key = memo_key(tuple(bound.arguments.items()))
            hash(key)
        except TypeError:
            return fn(*args, **kwargs)
        if key in table:
            _STATS["hits"] += 1
            table.move_to_end(key)
            return table[key]
        _STATS["misses"] += 1
        value = fn(*args, **kwargs)
        table[key] = value
        if len(table) > MEMO_SIZE:
            table.popitem(last=False)
        return value
    return wrapper


def clear_memo() -> None:
    """Forget every stored verdict (e.g. to time the audit from a cold start)."""
    for table in _TABLES.values():
        table.clear()
    _STATS.update(hits=0, misses=0)


def memo_info() -> dict:
    """``{"hits", "misses", "stored"}`` since the last :func:`clear_memo`."""
    return dict(_STATS, stored=sum(len(t) for t in _TABLES.values()))
