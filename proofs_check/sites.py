"""Mutation sites: where a check hands a printed statement to a decision primitive.

Every primitive of :mod:`proofs_check.primitives` is wrapped by :func:`mutable`, and a check that
decides a claim without a primitive (a number read off the paper, e.g. "alpha = 0.75 at
gamma = 0.95") passes that number through :func:`declare`.  Outside a mutation run both are the
identity.  Inside one (:mod:`proofs_check.mutants`) the outermost primitive calls and declarations
of the running check are numbered; the run either records them or replaces the printed argument of
one of them by a mutant, and keeps what each site returned (:attr:`Plan.results`: the verdict of a
primitive, the value of a declaration), from which :mod:`proofs_check.mutants` tells an equivalent
mutant from a surviving one.  Nested primitive calls (a primitive calling another) are not sites.
"""

from __future__ import annotations

import contextvars
import functools
import inspect
from dataclasses import dataclass, field

__all__ = ["Site", "Plan", "RELATION", "mutable", "declare", "active_plan", "use_plan"]

#: Pseudo-slot of a site whose mutant replaces the printed relation ("=" by "<=", "<=" by ">=").
RELATION = "relation"


@dataclass(frozen=True)
class Site:
    """One recorded site: its index in the check, the primitive, and its mutable arguments."""

    index: int
    primitive: str
    slots: tuple  # ((name, value), ...), the printed argument first


@dataclass
class Plan:
    """State of one mutation run of one check.

    Attributes
    ----------
    target : int or None
        Index of the site to mutate (None: record only).
    slot : str
        Argument of that site to replace.
    value : object
        The replacement (the mutant).
    """

    target: int | None = None
    slot: str = ""
    value: object = None
    sites: list = field(default_factory=list)
    #: site index -> what the site returned (a primitive's Verdict, a declared value), outermost calls only
    results: dict = field(default_factory=dict)
    counter: int = 0
    depth: int = 0
    applied: bool = False


_PLAN: contextvars.ContextVar = contextvars.ContextVar("proofs_check_mutation_plan", default=None)


def active_plan():
    """The plan of the running mutation run, or None."""
    return _PLAN.get()


class use_plan:
    """Context manager installing ``plan`` for the checks run inside it."""

    def __init__(self, plan: Plan):
        self.plan = plan
        self._token = None

    def __enter__(self):
        self._token = _PLAN.set(self.plan)
        return self.plan

    def __exit__(self, *exc):
        _PLAN.reset(self._token)
        return False


def _next_site(plan: Plan, primitive: str, slots) -> Site:
    site = Site(plan.counter, primitive, tuple(slots))
    plan.counter += 1
    plan.sites.append(site)
    return site


def mutable(*slot_names: str):
    """Decorator making a primitive a mutation site; ``slot_names`` are its printed arguments, in order."""
    def deco(fn):
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            plan = _PLAN.get()
            if plan is None or plan.depth > 0:
                if plan is None:
                    return fn(*args, **kwargs)
                plan.depth += 1
                try:
                    return fn(*args, **kwargs)
                finally:
                    plan.depth -= 1
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            site = _next_site(plan, fn.__name__, [(n, bound.arguments[n]) for n in slot_names])
            call = fn
            if plan.target == site.index:
                plan.applied = True
                if plan.slot == RELATION:  # the printed relation itself is replaced
                    call = plan.value
                else:
                    bound.arguments[plan.slot] = plan.value
            plan.depth += 1
            try:
                result = call(*bound.args, **bound.kwargs)
            finally:
                plan.depth -= 1
            plan.results[site.index] = result
            return result
        wrapper.mutation_slots = slot_names
        return wrapper
    return deco


def declare(value, label: str = "printed value"):
    """Return ``value`` (a number, sympy expression or relation the paper prints), or its mutant.

    Checks that decide a printed claim by direct evaluation route the printed numbers through
    this function so that :func:`proofs_check.mutants.run_mutants` can perturb them.
    """
    plan = _PLAN.get()
    if plan is None or plan.depth > 0:
        return value
    site = _next_site(plan, f"declare({label})", [("value", value)])
    if plan.target == site.index:
        plan.applied = True
        value = plan.value
    plan.results[site.index] = value
    return value
