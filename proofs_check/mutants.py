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

:func:`run_mutants` re-runs each check once per mutant and :func:`classify` sorts each mutant:

* *killed*: the verdict (the headline, the verdict of one of the finding's readings, which the
  readings tally counts, or a reported factor) differs from the unmutated one and is decided, or
  the check withholds a verdict (``not_checkable``, without raising) although the mutated
  statement itself is decided: its evidence no longer supports the verdict, and it says so;
* *invalid*: the mutated check raises, or the mutated statement does not evaluate (a divergent
  series, a pole on the domain);
* *equivalent*: the audit decides the mutated statement by its own route (the site's primitive, as
  recorded in :attr:`proofs_check.sites.Plan.results`) and it has the printed statement's truth
  value by a proof -- a symbolic proof or a counterexample; a "=" mutated to "<=" or ">=" is
  implied by the "=" the audit decides true; for a declared value, either the mutated value
  reaches the check's primitives and every one of them decides by proof as unmutated, or the
  check re-decided at the mutated value reaches the same verdict (on changed evidence, or on the
  same when the mutation cancels) while another mutant of the same value kills the check (the
  verdict is shown to depend on it).  Reported apart, with that route;
* *survived*: the rest, each with its reason (a site whose verdict changed while the finding did
  not, a mutated statement confirmed only numerically on a grid, a value the check ignores, a
  time-out).  No list of mutants is written by hand: every class is computed.

The score is killed / (total - equivalent - invalid) (:func:`mutation_score`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import sympy as sp

from .memo import memo_key
from .registry import Check, run_check
from .sites import RELATION, Plan, use_plan
from .verdicts import NOT_CHECKABLE

__all__ = ["Mutant", "CheckScore", "mutants_of", "mutate_check", "score_check", "run_mutants", "score_line",
           "mutants_summary", "mutants_to_json", "format_mutants", "MAX_MUTANTS_PER_CHECK", "MUTANT_TIME_LIMIT",
           "MUTANTS_SCHEMA", "classify", "is_proof", "mutation_score", "KILLED", "EQUIVALENT", "INVALID", "SURVIVED",
           "NUMERIC_ROUTES", "EXTEND_FACTOR"]

#: Mutants tried per check (spread round-robin over its sites); enough to reach every site of
#: the checks with the most sites (Theorem 8, Part III: six) at least once.
MAX_MUTANTS_PER_CHECK = 8
#: Seconds a mutated check may take; an undecided mutant is not a kill.
MUTANT_TIME_LIMIT = 20.0
#: A check no mutant of the budget kills is given up to this many times the budget, stopping at the
#: first kill (every mutant tried is counted and classified).
EXTEND_FACTOR = 3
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
    killers: tuple  # descriptions of the killing mutants (with what each changed)
    survivors: tuple  # dicts: site, mutation, reason
    seconds: float
    equivalent: tuple = ()  # dicts: site, mutation, route (the proof that the mutated statement is as printed)
    invalid: tuple = ()  # dicts: site, mutation, reason (the mutant does not evaluate)

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self) | {k: list(getattr(self, k)) for k in ("killers", "survivors", "equivalent", "invalid")}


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
    # a perturbation that sympy evaluates back to the printed expression (oo + 1 = oo) is no mutant
    return [(op, d, v) for op, items in out.items() for d, v in [i for i in items if i[1] != expr][:_PER_OPERATOR]]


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
        if not (value.lhs.is_Symbol and value.rhs.is_Symbol):  # a comparison of two names: only its relation is printed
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
    """The unmutated finding and the plan that recorded its sites and what each returned."""
    plan = Plan()
    with use_plan(plan):
        finding = run_check(check)
    return finding, plan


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


def _reach(new, old) -> int:
    """How many free symbols of ``old`` the ratio ``new/old`` depends on (-1 if not computed).

    A mutant that rescales a formula by a factor of some of its variables only (e.g. a function of
    gamma in a formula of alpha and gamma) cancels in every comparison at fixed values of those
    variables; mutants reaching more variables are tried first.
    """
    try:
        if not isinstance(old, sp.Expr) or not old.free_symbols or sp.count_ops(old) > 60:
            return -1
        return len(sp.cancel(sp.together(new / old)).free_symbols & old.free_symbols)
    except (TypeError, ValueError, ZeroDivisionError, sp.PolynomialError):
        return -1


def _candidates(sites, results=None):
    """Mutants of every site, interleaved so that a short budget still covers every site and operator.

    Within a site the mutants are grouped by (argument, operator), the printed argument and the
    relation mutants first, and taken round-robin over the groups; the sites are then taken
    round-robin too.  ``results`` (what each site returned unmutated) puts the relation mutants of
    an "=" the audit decides true last: they are implied by it and cannot change the verdict.
    """
    per_site = []
    for site in sites:
        groups: dict = {(RELATION, m.description): [m] for m in _relation_mutants(site)}
        for slot, value in site.slots:
            try:
                found = mutants_of(value, slot)
            except (TypeError, ValueError, sp.SympifyError):
                found = []
            if site.primitive.startswith("declare("):  # a printed formula: its strongest mutants first
                found = sorted(found, key=lambda item: -_reach(item[2], value))
            for op, d, v in found:
                groups.setdefault((slot, op), []).append(Mutant(site.index, site.primitive, slot, op, d, v))
        printed = site.slots[0][0]
        # a proven "=" read as "<=" or ">=" is implied by it (equivalent): its relation mutants go last
        weak = site.primitive == "prove_equal" and getattr((results or {}).get(site.index), "holds", None) is True
        order = sorted(groups, key=lambda key: 0 if key[0] == printed and key[1] in ("coefficient", "value")
                       else (4 if weak else 1) if key[0] == RELATION else 2 if key[0] == printed else 3)
        per_site.append(_round_robin([groups[key] for key in order]))
    return _round_robin(per_site)


def _changed(original, mutated) -> str:
    """What a mutant changed to a decided verdict: ``"<headline>"``, ``"reading i: <verdict>"``, a factor, or ``""``."""
    if mutated.status != original.status and mutated.status != NOT_CHECKABLE:
        return mutated.status
    if len(mutated.readings) == len(original.readings):
        for i, (a, b) in enumerate(zip(original.readings, mutated.readings)):
            if b.status != a.status and b.status != NOT_CHECKABLE:
                return f"{mutated.status} (reading {i}: {a.status} -> {b.status})"
            if b.status == a.status and b.factor != a.factor:
                return f"{mutated.status} (reading {i}: factor {a.factor or '-'} -> {b.factor or '-'})"
    if mutated.status == original.status and mutated.factor != original.factor:
        return f"{mutated.status} (factor {original.factor or '-'} -> {mutated.factor or '-'})"
    return ""


# ----------------------------------------------------------------------------------------
# classifying the mutants that change nothing
# ----------------------------------------------------------------------------------------
KILLED, EQUIVALENT, INVALID, SURVIVED = "killed", "equivalent", "invalid", "survived"
#: Methods of :mod:`proofs_check.primitives` that confirm a statement numerically (no proof).
NUMERIC_ROUTES = ("mpmath agreement", "mpmath dense grid", "no counterexample on a grid")


def is_proof(verdict) -> bool:
    """Whether a decided :class:`~proofs_check.primitives.Verdict` is a proof of its answer.

    ``False`` verdicts are counterexamples or symbolic disproofs; a ``True`` verdict is a proof
    unless it rests on grid points (``instances > 1``, or a numeric route of :data:`NUMERIC_ROUTES`);
    one grid point means a statement without variables, which a 50-digit evaluation decides.
    """
    if verdict.holds is False:
        return True
    if verdict.holds is True and verdict.instances == 1:
        # a grid of one point: the statement has no free variable, and its 50-digit evaluation
        # (relative margin 1e-30) decides a comparison of two constants
        return True
    return verdict.holds is True and not verdict.instances and not any(r in verdict.method for r in NUMERIC_ROUTES)


def _word(holds) -> str:
    return {True: "holds", False: "fails", None: "undecided"}[holds]


def _content(f) -> tuple:
    return (f.statement, f.method, f.status, f.detail, f.factor, f.readings)


def _classify_site(mutant: Mutant, before, after) -> tuple:
    """``(kind, text)`` of a surviving mutant of a primitive site from the site's verdicts before and after."""
    if after.holds is None:
        return INVALID, f"the mutated statement cannot be decided ({after.method}{': ' + after.detail if after.detail else ''})"
    if not hasattr(before, "holds") or before.holds is None:
        return SURVIVED, "the printed statement at this site is undecided, so no mutant of it can change the verdict"
    if mutant.slot == RELATION and before.holds is True and after.holds is True:
        return EQUIVALENT, (f"implied by the printed '=', which the audit decides true ({before.method}); "
                            f"the mutated relation: {after.method}")
    if after.holds != before.holds:
        return SURVIVED, (f"the site's verdict changed ({_word(before.holds)} -> {_word(after.holds)}: {after.method}) "
                          "but the finding did not: the check does not act on this statement")
    if is_proof(after):
        what = "true" if after.holds else "false, as the printed statement is"
        return EQUIVALENT, f"the mutated statement is {what}, by the audit's own route: {after.method}"
    return SURVIVED, (f"the mutated statement is only confirmed numerically ({after.method}); a grid confirmation "
                      "is not a proof, so the mutant is not equivalent: the grid does not tell it from the printed one")


#: Provisional text of a declared value's mutant whose finding is unchanged (see :func:`score_check`).
_UNCHANGED = "the finding is the same with the mutated value"


def _classify_declared(original, mutated) -> tuple:
    """``(kind, text)`` of a surviving mutant of a declared (printed) value (provisional: see :func:`score_check`)."""
    if original.status == NOT_CHECKABLE:
        return SURVIVED, "the check decides nothing (not_checkable), so no mutant of it can be killed"
    if _content(mutated) == _content(original):
        return EQUIVALENT, (f"{_UNCHANGED}, evidence included: the mutation cancels in everything the check "
                            "computes from this value")
    return EQUIVALENT, (f"re-decided at the mutated value by the check's own evaluation ({mutated.method}): "
                        f"the same verdict, {mutated.status}, on changed evidence")


def _same_argument(a, b) -> bool:
    try:
        return memo_key(a) == memo_key(b)
    except TypeError:
        try:
            return bool(a == b)
        except Exception:  # noqa: BLE001 -- an incomparable argument counts as changed
            return False


def _decided_by_primitives(mutant: Mutant, original_sites, original_results: dict, plan: Plan) -> str:
    """The proof route when a declared value's mutant reaches the check's primitives and they decide alike.

    Returns the route text if (a) some primitive site of the mutated run received other arguments
    than in the unmutated run (the mutated value reaches the decision), and (b) every primitive site
    of the mutated run decides by proof (:func:`is_proof`) with the truth value it had unmutated;
    else ``""``.
    """
    before = {st.index: st for st in original_sites or ()}
    reached, methods = [], []
    for st in plan.sites:
        if st.primitive.startswith("declare(") or st.index == mutant.site:
            continue
        old, after = before.get(st.index), plan.results.get(st.index)
        if old is None or old.primitive != st.primitive or not hasattr(after, "holds"):
            return ""
        prior = original_results.get(st.index)
        if not hasattr(prior, "holds") or after.holds != prior.holds or not is_proof(after):
            return ""
        if not all(_same_argument(a[1], b[1]) for a, b in zip(old.slots, st.slots)):
            reached.append(st.index)
            methods.append(after.method)
    if not reached:
        return ""
    return (f"the mutated value reaches the check's primitives (sites {', '.join(map(str, reached))}), which decide "
            f"the mutated claim by proof as they decide the printed one: {methods[0]}")


def classify(original, original_results: dict, mutant: Mutant, mutated, plan: Plan, original_sites=()) -> tuple:
    """``(kind, text)`` of one mutant: killed, equivalent, invalid or survived, with why.

    Parameters
    ----------
    original, mutated : Finding
        The unmutated and the mutated run of the check.
    original_results : dict
        Site index -> what each site returned in the unmutated run (:attr:`Plan.results`).
    mutant : Mutant
    plan : Plan
        The plan of the mutated run (its :attr:`~Plan.results` hold the mutated site's verdict).

    Notes
    -----
    * killed: :func:`_changed` (the headline, a reading's verdict or a factor changed to a decided value),
      or a decided verdict withheld (``not_checkable``) while the mutated statement is decided;
    * invalid: the mutated check raises, or the mutated statement cannot be decided (it does not
      evaluate: a divergent series, a pole on the domain, ...);
    * equivalent: the audit decides the mutated statement by its own route and it has the printed
      statement's truth value, by a proof (a symbolic proof, a counterexample; "=" mutated to "<="
      or ">=" is implied by the "=" the audit decides true), or, for a declared value, the check
      re-decides at the mutated value and reaches the same verdict on changed evidence;
    * survived: everything else, with the reason (a site whose verdict changed while the finding did
      not, a mutated statement confirmed only on a grid, a value the check ignores, a time-out).
    """
    change = _changed(original, mutated)
    if change:
        return KILLED, change
    if mutated.method == "exception while checking":
        if "CheckTimeout" in mutated.detail:
            return SURVIVED, f"undecided: the mutated check exceeded its time limit ({mutated.detail})"
        return INVALID, f"the mutated check raises ({mutated.detail})"
    if not plan.applied or mutant.site not in plan.results:
        return INVALID, "the mutated site is not reached"
    after, before = plan.results[mutant.site], original_results.get(mutant.site)
    if mutant.primitive.startswith("declare("):
        route = _decided_by_primitives(mutant, original_sites, original_results, plan)
        if route and original.status != NOT_CHECKABLE:
            return EQUIVALENT, route
        return _classify_declared(original, mutated)
    withheld = _withheld(original, mutated)
    if withheld and getattr(after, "holds", None) is not None:
        # the mutated statement is decided, and the check refuses the verdict it rested on: it noticed
        return KILLED, f"{withheld} withheld: the check's evidence no longer supports its verdict"
    return _classify_site(mutant, before, after)


def _withheld(original, mutated) -> str:
    """Which decided verdict of ``original`` became ``not_checkable`` in ``mutated`` (``""`` if none)."""
    if mutated.status == NOT_CHECKABLE and original.status != NOT_CHECKABLE:
        return f"headline {original.status}"
    if len(mutated.readings) == len(original.readings):
        for i, (a, b) in enumerate(zip(original.readings, mutated.readings)):
            if b.status == NOT_CHECKABLE and a.status != NOT_CHECKABLE:
                return f"reading {i} ({a.status})"
    return ""


# ----------------------------------------------------------------------------------------
# scoring
# ----------------------------------------------------------------------------------------
def mutate_check(check: Check, mutant: Mutant, time_limit: float = MUTANT_TIME_LIMIT, plan: Plan | None = None):
    """Run ``check`` with ``mutant`` applied; return its finding (``plan``: the plan to use, e.g. to read its results)."""
    plan = plan or Plan(target=mutant.site, slot=mutant.slot, value=mutant.value)
    with use_plan(plan):
        return run_check(check, time_limit)


def _entry(mutant: Mutant, key: str, text: str) -> dict:
    return {"site": f"site {mutant.site} ({mutant.primitive}, {mutant.slot})",
            "mutation": f"{mutant.operator}: {mutant.description}", key: text}


def _declared_without_kill(mutant: Mutant, kind: str, text: str, live: set) -> bool:
    """A declared value's mutant called equivalent on its evidence alone although no mutant of that value kills."""
    return (kind == EQUIVALENT and mutant.primitive.startswith("declare(") and mutant.site not in live
            and not text.startswith("the mutated value reaches the check's primitives"))


def score_check(check: Check, *, max_mutants: int = MAX_MUTANTS_PER_CHECK, stop_at_first_kill: bool = False,
                time_limit: float = MUTANT_TIME_LIMIT) -> CheckScore:
    """Mutation score of one check: each mutant killed, equivalent, invalid or survived (:func:`classify`).

    ``max_mutants`` mutants are tried; if none of them kills, further ones (up to
    :data:`EXTEND_FACTOR` times as many) until the first kill.

    A declared value's mutant is equivalent only if the verdict is shown to depend on that value:
    another mutant of the same value kills the check (otherwise it survives: the check may ignore it).
    """
    start = time.perf_counter()
    original, plan0 = _record(check)
    done = []
    candidates = _candidates(plan0.sites, plan0.results)
    for rank, mutant in enumerate(candidates[:EXTEND_FACTOR * max_mutants]):
        if rank >= max_mutants and any(kind == KILLED for _, kind, _ in done):
            break  # beyond the budget only while no mutant has killed the check yet
        plan = Plan(target=mutant.site, slot=mutant.slot, value=mutant.value)
        f = mutate_check(check, mutant, time_limit, plan)
        done.append((mutant, *classify(original, plan0.results, mutant, f, plan, plan0.sites)))
        if stop_at_first_kill and done[-1][1] == KILLED:
            break
    live = {m.site for m, kind, _ in done if kind == KILLED}
    out = {KILLED: [], EQUIVALENT: [], INVALID: [], SURVIVED: []}
    for mutant, kind, text in done:
        if _declared_without_kill(mutant, kind, text, live):
            kind, text = SURVIVED, ((f"{_UNCHANGED}: the check does not use it" if text.startswith(_UNCHANGED) else
                                     "the check re-decided at the mutated value gives the same verdict")
                                    + ", and no mutant of this value kills the check: it is not shown that the "
                                      "verdict depends on it")
        elif kind == EQUIVALENT and text.startswith(_UNCHANGED):
            text += " (another mutant of it kills the check, so the check does use it)"
        e = _entry(mutant, "route" if kind == EQUIVALENT else "change" if kind == KILLED else "reason", text)
        out[kind].append(f"{e['site']}: {e['mutation']} => {text}" if kind == KILLED else e)
    return CheckScore(check.id, original.status, len(plan0.sites), len(done), len(out[KILLED]), tuple(out[KILLED]),
                      tuple(out[SURVIVED]), time.perf_counter() - start, tuple(out[EQUIVALENT]), tuple(out[INVALID]))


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


def _counts(scores) -> tuple:
    killed = sum(s.killed for s in scores)
    total = sum(s.tried for s in scores)
    equivalent = sum(len(s.equivalent) for s in scores)
    invalid = sum(len(s.invalid) for s in scores)
    return killed, total, equivalent, invalid


def mutation_score(scores) -> float:
    """killed / (total - equivalent - invalid): the share of the mutants that can be killed which are (nan if none)."""
    killed, total, equivalent, invalid = _counts(list(scores))
    rest = total - equivalent - invalid
    return killed / rest if rest else float("nan")


def score_line(scores) -> str:
    """``"mutation score: K/(T - E - I) = s (K of T killed, E equivalent, I invalid); C/N checks ..."``."""
    scores = list(scores)
    killed, total, equivalent, invalid = _counts(scores)
    decided = [s for s in scores if s.status != NOT_CHECKABLE]
    n_killed = sum(1 for s in decided if s.killed)
    return (f"mutation score: {killed}/{total - equivalent - invalid} = {mutation_score(scores):.3f} of the mutants that "
            f"can be killed ({killed} of {total} mutants killed, {equivalent} equivalent, {invalid} invalid, "
            f"{total - killed - equivalent - invalid} survived); {n_killed}/{len(decided)} decided paper-claim "
            f"checks killed by at least one mutant ({len(scores) - len(decided)} not_checkable, nothing to kill)")


#: Identifier of the JSON layout written by :func:`mutants_to_json`.
MUTANTS_SCHEMA = "upg-theory/proofs-mutants/2"


def _listed(scores, field_name):
    return [{"check": s.id} | e for s in scores for e in getattr(s, field_name)]


def mutants_summary(scores) -> dict:
    """Totals and lists: mutants killed / total / equivalent / invalid, the score, the survivors with their reason.

    Keys: ``mutants_killed``, ``mutants_total``, ``mutants_equivalent``, ``mutants_invalid``,
    ``mutants_survived``, ``score`` (killed / (total - equivalent - invalid)), ``survivors``,
    ``equivalent`` (each with its proof route), ``invalid``, ``checks_killed``, ``checks_total``,
    ``unkilled`` (decided checks no mutant kills, with no mutant or a surviving one: not shown to
    fail), ``all_equivalent`` (decided checks every mutant of which is equivalent or invalid: no
    mutant tried can change the verdict, each by a proof) and ``undecided`` (not_checkable checks).
    """
    scores = list(scores)
    killed, total, equivalent, invalid = _counts(scores)
    score = mutation_score(scores)
    return {"mutants_killed": killed, "mutants_total": total, "mutants_equivalent": equivalent,
            "mutants_invalid": invalid, "mutants_survived": total - killed - equivalent - invalid,
            "score": None if score != score else round(score, 6),
            "survivors": _listed(scores, "survivors"), "equivalent": _listed(scores, "equivalent"),
            "invalid": _listed(scores, "invalid"),
            "checks_killed": sum(1 for s in scores if s.killed), "checks_total": len(scores),
            "unkilled": [s.id for s in scores if _unkilled(s)],
            "all_equivalent": [s.id for s in scores if _all_equivalent(s)],
            "undecided": [s.id for s in scores if s.status == NOT_CHECKABLE]}


def _unkilled(s) -> bool:
    """A decided check that no mutant kills and that has no mutant, or a real survivor: it is not shown to fail."""
    return not s.killed and s.status != NOT_CHECKABLE and (not s.tried or bool(s.survivors))


def _all_equivalent(s) -> bool:
    """A decided check none of whose mutants can change its verdict: each one is equivalent (proved) or invalid."""
    return not s.killed and s.status != NOT_CHECKABLE and bool(s.tried) and not s.survivors


def mutants_to_json(scores) -> str:
    """JSON: ``schema``, the keys of :func:`mutants_summary` at the top level, ``summary`` (its counts, where
    schema 1 had them) and ``checks`` (one per check)."""
    import json

    scores = list(scores)
    summary = mutants_summary(scores)
    counts = {k: v for k, v in summary.items() if not isinstance(v, list) or k in ("unkilled", "undecided")}
    # "summary": the counts where schema 1 had them, for readers of that layout
    return json.dumps({"schema": MUTANTS_SCHEMA, **summary, "summary": counts,
                       "checks": [s.to_dict() for s in scores]}, indent=2, ensure_ascii=False)


def format_mutants(scores) -> str:
    """Plain-text report: the mutation score and the checks no mutant kills (with what was tried)."""
    scores = list(scores)
    out = [score_line(scores)]
    survivors = _listed(scores, "survivors")
    if survivors:
        out.append(f"surviving mutants ({len(survivors)}), each with its reason:")
        out.extend(f"  {e['check']} {e['site']}: {e['mutation']}\n      {e['reason']}" for e in survivors)
    unkilled = [s for s in scores if _unkilled(s)]
    for s in scores:
        if _all_equivalent(s):
            out.append(f"no mutant can change the verdict of {s.id} ({s.status}): each of its {s.tried} mutants is "
                       "equivalent (proved as the printed statement) or invalid")
    if unkilled:
        out.append("checks no mutant kills (they cannot be shown to fail):")
        for s in unkilled:
            out.append(f"  {s.id} ({s.status}; {s.sites} sites, {s.tried} mutants)")
            out.extend(f"      survived: {e['site']}: {e['mutation']} ({e['reason']})" for e in s.survivors[:4])
    else:
        out.append("every decided paper-claim check is killed by at least one mutant"
                   + (" or has only equivalent and invalid mutants" if any(_all_equivalent(s) for s in scores) else ""))
    return "\n".join(out) + "\n"
