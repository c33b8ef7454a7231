r"""Mutation testing of the audit: every check of a paper claim must be able to fail.

A check's printed statement is what it hands to a decision primitive (the printed side of an
identity, the bound of an inequality, the closed form and bounds of a series, the value of a limit,
the scale of an order; :mod:`proofs_check.sites`) or routes through :func:`~proofs_check.sites.declare`
(a number read off the paper).  :func:`mutants_of` perturbs such a statement the way a misprint
would:

* ``coefficient``: a numeric constant :math:`c \to c+1` (:math:`c-1` when negative);
* ``exponent``: a numeric exponent :math:`e \to e+1`;
* ``drop factor``: one factor of a product removed;
* ``swap sign``: one term of a sum negated;
* ``off by one``: a finite summation bound :math:`K \to K+1`;
* ``relation``: "=" read as "<=" or ">=", "<=" as ">=" (the printed relation), and :math:`<`,
  :math:`>` exchanged in a printed comparison;
* for a printed number :math:`v`: :math:`1-v` and :math:`v/2` for :math:`0<v<1`, else :math:`v\pm1`.

:func:`run_mutants` re-runs each check once per mutant.  A mutant is *killed* when the verdict
(the headline, or the verdict of one of the finding's readings, which the readings tally counts)
differs from the unmutated one and is a decided verdict (a mutant that makes the check raise or
time out is not counted as killed: it shows no ability to fail).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import sympy as sp

from .registry import Check, run_check
from .sites import RELATION, Plan, use_plan
from .verdicts import NOT_CHECKABLE

__all__ = ["Mutant", "CheckScore", "mutants_of", "mutate_check", "score_check", "run_mutants", "score_line",
           "mutants_summary", "mutants_to_json", "format_mutants", "MAX_MUTANTS_PER_CHECK", "MUTANT_TIME_LIMIT",
           "MUTANTS_SCHEMA"]

#: Mutants tried per check (spread round-robin over its sites); enough to reach every site of
#: the checks with the most sites (Theorem 8, Part III: six) at least once.
MAX_MUTANTS_PER_CHECK = 8
#: Seconds a mutated check may take; an undecided mutant is not a kill.
MUTANT_TIME_LIMIT = 20.0
_PER_OPERATOR = 3


@dataclass(frozen=True)
class Mutant:
    """One perturbation of one site of a check."""

    site: int
    primitive: str
    slot: str
    operator: str
    description: str
    value: object


@dataclass(frozen=True)
class CheckScore:
    """Mutation result of one check."""

    id: str
    status: str
    sites: int
    tried: int
    killed: int
    killers: tuple  # descriptions of the killing mutants
    survivors: tuple
    seconds: float

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self) | {"killers": list(self.killers), "survivors": list(self.survivors)}


# ----------------------------------------------------------------------------------------
# mutation operators
# ----------------------------------------------------------------------------------------
def _walk(expr, path=()):
    yield path, expr
    if isinstance(expr, sp.Basic) and not expr.is_Atom:
        for i, a in enumerate(expr.args):
            yield from _walk(a, path + (i,))


def _replace(expr, path, new):
    if not path:
        return new
    args = list(expr.args)
    args[path[0]] = _replace(args[path[0]], path[1:], new)
    return expr.func(*args)


def _is_exponent(expr, path):
    """Whether the node at ``path`` is the exponent of a Pow (mutated by ``exponent``)."""
    if not path:
        return False
    node = expr
    for i in path[:-1]:
        node = node.args[i]
    return node.is_Pow and path[-1] == 1


def _expr_mutants(expr):
    out = {"coefficient": [], "exponent": [], "drop factor": [], "swap sign": []}
    for path, node in _walk(expr):
        if node.is_Number and node.is_finite and not _is_exponent(expr, path):
            for new in ((node + 1, node - 1) if node > 1 else (node + 1,) if node >= 0 else (node - 1, node + 1)):
                out["coefficient"].append((f"{node} -> {new}", _replace(expr, path, new)))
        elif node.is_Pow and node.exp.is_Number:
            for e in (node.exp + 1, node.exp - 1):
                out["exponent"].append((f"exponent of {sp.sstr(node)} -> {e}", _replace(expr, path, node.base ** e)))
        elif node.is_Mul:
            parts = [a for a in node.args if not a.is_Number]
            if len(node.args) >= 2 and parts:
                for j, a in enumerate(node.args):
                    if not a.is_Number:
                        rest = node.args[:j] + node.args[j + 1:]
                        out["drop factor"].append((f"drop {sp.sstr(a)} from {sp.sstr(node)}",
                                                   _replace(expr, path, sp.Mul(*rest))))
                        break
        elif node.is_Add:
            for j, a in enumerate(node.args[:_PER_OPERATOR]):
                terms = list(node.args)
                terms[j] = -a
                out["swap sign"].append((f"negate {sp.sstr(a)} in {sp.sstr(node)}",
                                         _replace(expr, path, sp.Add(*terms))))
    if not any(out.values()) and isinstance(expr, sp.Symbol):
        out["coefficient"].append((f"{expr} -> 2*{expr}", 2 * expr))
    return [(op, d, v) for op, items in out.items() for d, v in items[:_PER_OPERATOR]]


def _number_mutants(value):
    """``1 - v`` and ``v/2`` for a printed number in (0, 1) (``v/2`` alone at 1/2), else ``v + 1`` (and ``v - 1``)."""
    v = sp.nsimplify(value) if isinstance(value, float) else sp.sympify(value)
    if 0 < v < 1:
        news = [v / 2] if v == sp.Rational(1, 2) else [1 - v, v / 2]
        return [("value", f"{v} -> {n}", n) for n in news]
    return [("value", f"{v} -> {n}", n) for n in ((v + 1, v - 1) if v >= 1 else (v + 1,))]


_FLIP = {sp.StrictLessThan: sp.StrictGreaterThan, sp.StrictGreaterThan: sp.StrictLessThan,
         sp.LessThan: sp.GreaterThan, sp.GreaterThan: sp.LessThan}


def mutants_of(value, slot: str = "value"):
    """The mutants of one printed argument: a list of ``(operator, description, new value)``.

    Parameters
    ----------
    value : sympy expression, relational, number, str or tuple
        A string is a printed number (``"0.95"``); a tuple is mutated element-wise.
    slot : str
        ``"upper"`` / ``"lower"`` (summation bounds) get the off-by-one mutant only.
    """
    if slot in ("upper", "lower"):
        if value in (sp.oo, -sp.oo):
            return []
        return [("off by one", f"{slot} bound {value} -> {value} + 1", sp.sympify(value) + 1)]
    if isinstance(value, tuple):
        out = []
        for i, v in enumerate(value):
            for op, d, new in mutants_of(v)[:1]:
                out.append((op, f"item {i}: {d}", value[:i] + (new,) + value[i + 1:]))
        return out
    if isinstance(value, str):
        if not value.replace(".", "", 1).isdigit():
            return []
        return [(op, d, str(sp.Float(new, 30)) if not new.is_Integer else str(new))
                for op, d, new in _number_mutants(sp.Rational(value))]
    if isinstance(value, sp.Rel):
        out = []
        if type(value) in _FLIP:
            out.append(("relation", f"{type(value).__name__} -> {_FLIP[type(value)].__name__}",
                        _FLIP[type(value)](value.lhs, value.rhs)))
        out += [(op, f"right side: {d}", value.func(value.lhs, new)) for op, d, new in _expr_mutants(value.rhs)]
        return out
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _number_mutants(value)
    try:
        import mpmath as mp
        if isinstance(value, mp.mpf):
            return _number_mutants(value)
    except ImportError:  # pragma: no cover - mpmath is a sympy dependency
        pass
    expr = sp.sympify(value)
    if expr.is_Number:
        new = expr + 1 if expr >= 0 else expr - 1
        return [("coefficient", f"{expr} -> {new}", new)]
    return _expr_mutants(expr)


# ----------------------------------------------------------------------------------------
# running
# ----------------------------------------------------------------------------------------
def _record(check: Check):
    plan = Plan()
    with use_plan(plan):
        finding = run_check(check)
    return finding, plan.sites


def _relation_mutants(site):
    """"=" read as "<=" or ">=" (prove_equal); "<=" read as ">=" (prove_inequality)."""
    from . import primitives as pr

    def as_le(lhs, rhs, domain, **kw):
        return pr.prove_inequality.__wrapped__(lhs, rhs, domain)

    def as_ge(lhs, rhs, domain, **kw):
        return pr.prove_inequality.__wrapped__(rhs, lhs, domain)

    def reversed_(lesser, greater, domain, strict=False, **kw):
        return pr.prove_inequality.__wrapped__(greater, lesser, domain, strict=strict)

    if site.primitive == "prove_equal":
        return [Mutant(site.index, site.primitive, RELATION, "relation", "'=' printed for '<='", as_le),
                Mutant(site.index, site.primitive, RELATION, "relation", "'=' printed for '>='", as_ge)]
    if site.primitive == "prove_inequality":
        return [Mutant(site.index, site.primitive, RELATION, "relation", "'<=' printed for '>='", reversed_)]
    return []


def _round_robin(groups):
    out, rank = [], 0
    while any(rank < len(g) for g in groups):
        out += [g[rank] for g in groups if rank < len(g)]
        rank += 1
    return out


def _candidates(sites):
    """Mutants of every site, interleaved so that a short budget still covers every site and operator.

    Within a site the mutants are grouped by (argument, operator), the printed argument and the
    relation mutants first, and taken round-robin over the groups; the sites are then taken
    round-robin too.
    """
    per_site = []
    for site in sites:
        groups: dict = {(RELATION, m.description): [m] for m in _relation_mutants(site)}
        for slot, value in site.slots:
            try:
                found = mutants_of(value, slot)
            except (TypeError, ValueError, sp.SympifyError):
                found = []
            for op, d, v in found:
                groups.setdefault((slot, op), []).append(Mutant(site.index, site.primitive, slot, op, d, v))
        printed = site.slots[0][0]
        order = sorted(groups, key=lambda key: 0 if key[0] == printed and key[1] in ("coefficient", "value")
                       else 1 if key[0] == RELATION else 2 if key[0] == printed else 3)
        per_site.append(_round_robin([groups[key] for key in order]))
    return _round_robin(per_site)


def _changed(original, mutated) -> str:
    """What a mutant changed to a decided verdict: ``"<headline>"``, ``"reading i: <verdict>"`` or ``""``."""
    if mutated.status != original.status and mutated.status != NOT_CHECKABLE:
        return mutated.status
    if len(mutated.readings) == len(original.readings):
        for i, (a, b) in enumerate(zip(original.readings, mutated.readings)):
            if b.status != a.status and b.status != NOT_CHECKABLE:
                return f"{mutated.status} (reading {i}: {a.status} -> {b.status})"
    return ""


def mutate_check(check: Check, mutant: Mutant, time_limit: float = MUTANT_TIME_LIMIT):
    """Run ``check`` with ``mutant`` applied; return its finding."""
    plan = Plan(target=mutant.site, slot=mutant.slot, value=mutant.value)
    with use_plan(plan):
        return run_check(check, time_limit)


def score_check(check: Check, *, max_mutants: int = MAX_MUTANTS_PER_CHECK, stop_at_first_kill: bool = False,
                time_limit: float = MUTANT_TIME_LIMIT) -> CheckScore:
    """Mutation score of one check (see :func:`run_mutants`)."""
    start = time.perf_counter()
    original, sites = _record(check)
    killers, survivors = [], []
    for mutant in _candidates(sites)[:max_mutants]:
        f = mutate_check(check, mutant, time_limit)
        label = f"site {mutant.site} ({mutant.primitive}, {mutant.slot}): {mutant.operator}: {mutant.description}"
        change = _changed(original, f)
        if change:
            killers.append(f"{label} => {change}")
            if stop_at_first_kill:
                break
        else:
            survivors.append(label)
    return CheckScore(check.id, original.status, len(sites), len(killers) + len(survivors), len(killers),
                      tuple(killers), tuple(survivors), time.perf_counter() - start)


def run_mutants(prefix: str | None = None, *, max_mutants: int = MAX_MUTANTS_PER_CHECK,
                stop_at_first_kill: bool = False, time_limit: float = MUTANT_TIME_LIMIT) -> list:
    """Mutation score of every check of a paper claim.

    Parameters
    ----------
    prefix : str, optional
        Only checks whose id starts with this.
    max_mutants : int
        Mutants tried per check (round-robin over its sites).
    stop_at_first_kill : bool
        Stop a check's mutants at the first kill (enough to show that it can fail).
    time_limit : float
        Seconds per mutated run.

    Returns
    -------
    list of CheckScore
        One per paper-claim check (toolkit-consistency checks are not claims and are skipped).
        A check whose verdict is ``not_checkable`` decides nothing; it is scored like the others
        but :func:`mutants_summary` lists it apart (``undecided``), not among the unkilled.
    """
    from .audit import all_checks

    checks, _ = all_checks()
    checks = [c for c in checks if c.scope == "paper" and (not prefix or c.id.startswith(prefix))]
    return [score_check(c, max_mutants=max_mutants, stop_at_first_kill=stop_at_first_kill, time_limit=time_limit)
            for c in checks]


def score_line(scores) -> str:
    """``"mutation score: K/T mutants killed; C/N checks killed by >= 1 mutant"``."""
    scores = list(scores)
    killed = sum(s.killed for s in scores)
    tried = sum(s.tried for s in scores)
    decided = [s for s in scores if s.status != NOT_CHECKABLE]
    n_killed = sum(1 for s in decided if s.killed)
    return (f"mutation score: {killed}/{tried} mutants killed; {n_killed}/{len(decided)} decided paper-claim "
            f"checks killed by at least one mutant ({len(scores) - len(decided)} not_checkable, nothing to kill)")


#: Identifier of the JSON layout written by :func:`mutants_to_json`.
MUTANTS_SCHEMA = "upg-theory/proofs-mutants/1"


def mutants_summary(scores) -> dict:
    """Totals: mutants killed / tried, checks killed / scored, and the ids no mutant kills."""
    scores = list(scores)
    return {"mutants_killed": sum(s.killed for s in scores), "mutants_total": sum(s.tried for s in scores),
            "checks_killed": sum(1 for s in scores if s.killed), "checks_total": len(scores),
            "unkilled": [s.id for s in scores if not s.killed and s.status != NOT_CHECKABLE],
            "undecided": [s.id for s in scores if s.status == NOT_CHECKABLE]}


def mutants_to_json(scores) -> str:
    """JSON ``{"schema", "summary", "checks": [CheckScore.to_dict(), ...]}``."""
    import json

    scores = list(scores)
    return json.dumps({"schema": MUTANTS_SCHEMA, "summary": mutants_summary(scores),
                       "checks": [s.to_dict() for s in scores]}, indent=2, ensure_ascii=False)


def format_mutants(scores) -> str:
    """Plain-text report: the mutation score and the checks no mutant kills (with what was tried)."""
    scores = list(scores)
    out = [score_line(scores)]
    unkilled = [s for s in scores if not s.killed and s.status != NOT_CHECKABLE]
    if unkilled:
        out.append("checks no mutant kills (they cannot be shown to fail):")
        for s in unkilled:
            out.append(f"  {s.id} ({s.status}; {s.sites} sites, {s.tried} mutants)")
            out.extend(f"      survived: {d}" for d in s.survivors[:4])
    else:
        out.append("every decided paper-claim check is killed by at least one mutant")
    return "\n".join(out) + "\n"
