"""The audit's cheap decision routes decide exactly what the expensive ones decide.

* identities: the numerator of ``together(lhs - rhs)`` in a polynomial ring is 0 exactly when
  ``cancel(together(lhs - rhs))`` is 0 (random rational identities and perturbations of them);
* positivity: the sign of a product of polynomials decided factor by factor equals the sign of the
  expanded product, and a mixed-sign factor is left to the expansion; the polynomial built directly
  in a ring is ``Poly(expand(.))``, and what is not a polynomial is left to sympy;
* series: term-by-term sympy summation equals summing the whole series, and a divergent term sends
  the sum back to the whole series;
* one decision route: the audit and its mutation runs decide an identity in the same order, the
  cheap counterexample search first (a false identity never reaches a canonical form);
* memoisation: a repeated primitive call returns the stored verdict, keys tell ``0.5`` from
  ``1/2``, a mutation run shares the audit's verdicts, and a mutated site is still decided afresh.
"""

from __future__ import annotations

import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from proofs_check import memo
from proofs_check.notation import GAMMA, XP, gamma, k, p, x
from proofs_check.primitives import (_STRATEGIES, _coefficient_sign, _expanded_sign, _ring_numerator_is_zero, _ring_polynomial,
                                     prove_equal, prove_inequality, strip_convergence_conditions, sympy_sum)
from proofs_check.registry import Check, outcome
from proofs_check.sites import Plan, use_plan

_a, _b = sp.symbols("a b", positive=True)
_small = st.integers(min_value=-3, max_value=3)


def _rational(coeffs):
    """A rational function in x, p whose denominator is positive on (0, 1)^2."""
    c0, c1, c2, c3 = coeffs
    return (c0 + c1 * x + c2 * x * p) / ((1 - x) ** 2 * (1 - x * p)) + c3 * x**2 / (1 - p)


# ------------------------------------------------------------------------------------------
# identities
# ------------------------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(st.tuples(_small, _small, _small, _small), st.integers(min_value=0, max_value=2))
def test_numerator_of_together_is_zero_exactly_when_cancel_is_zero(coeffs, shift):
    f = _rational(coeffs)
    # the same function in another form: expanded over the common denominator, plus a perturbation
    other = sp.together(sp.expand(f)) + sp.Rational(shift, 7) * x / (1 + p)
    diff = f - other
    numerator_route = dict(_STRATEGIES)["numerator(together(.))"](diff) == 0
    cancel_route = sp.cancel(sp.together(diff)) == 0
    assert numerator_route == cancel_route == (shift == 0)
    assert _ring_numerator_is_zero(diff) <= cancel_route  # the direct ring route never proves a false identity


def test_a_relation_between_generators_is_left_to_together():
    # gamma**(K+1) and gamma*gamma**K are different generators of the direct ring route
    K = sp.Symbol("K", integer=True, nonnegative=True)
    diff = gamma ** (K + 1) / (1 - gamma) - gamma * gamma**K / (1 - gamma)
    assert not _ring_numerator_is_zero(diff)
    assert dict(_STRATEGIES)["numerator(together(.))"](diff) == 0


def test_identity_with_symbolic_powers_is_still_decided():
    # gamma**(2*alpha) = (gamma**alpha)**2 must be recognised as one generator squared
    al = sp.Symbol("alpha", positive=True)
    lhs = (1 - gamma ** (2 * al)) / (1 - gamma**al)
    v = prove_equal(lhs, 1 + gamma**al, GAMMA.__class__("0 < gamma, alpha < 1",
                                                         box={gamma: (0, 1), al: (0, 1)}))
    assert v.holds is True and "together" in v.method


def test_a_false_identity_is_refuted_not_proved():
    v = prove_equal(1 / (1 - x) ** 2, 1 / (1 - x) + x / (1 - x) ** 2 + x**3, XP)
    assert v.holds is False and "counterexample" in v.method


# ------------------------------------------------------------------------------------------
# positivity
# ------------------------------------------------------------------------------------------
_poly_terms = st.lists(st.tuples(st.integers(1, 5), st.integers(0, 3), st.integers(0, 3)), min_size=1, max_size=4)


def _poly(terms, sign):
    return sum(sign * c * _a**i * _b**j for c, i, j in terms)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_poly_terms, st.sampled_from([1, -1]), st.integers(1, 3)), min_size=1, max_size=3),
       st.booleans())
def test_sign_of_a_product_factor_by_factor_equals_the_sign_of_its_expansion(factors, mixed):
    parts = [_poly(terms, sign) ** e for terms, sign, e in factors]
    if mixed:  # a factor with coefficients of both signs whose product may still be one-signed
        parts.append(_a - _b + 1)
    product = sp.Mul(*parts)
    assert _coefficient_sign(product, [_a, _b]) == _expanded_sign(product, [_a, _b])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_poly_terms, st.sampled_from([1, -1]), st.integers(1, 3)), min_size=1, max_size=3),
       st.integers(-4, 4).filter(bool))
def test_polynomial_built_in_the_ring_is_the_expanded_polynomial(factors, scale):
    # a product of powers over a rational constant (the constant denominator is divided out)
    expr = sp.Mul(*[_poly(terms, sign) ** e for terms, sign, e in factors]) / sp.Integer(scale) + _a * _b
    ring_poly = _ring_polynomial(expr, [_a, _b])
    expected = sp.Poly(sp.expand(expr), _a, _b).as_dict()
    assert {m: sp.Rational(c) for m, c in ring_poly.items()} == expected


def test_what_is_not_a_rational_polynomial_is_left_to_sympy():
    for expr in (sp.sqrt(_a) + _b, sp.Float(0.5) * _a, _a / (1 + _b), _a * gamma):
        assert _ring_polynomial(expr, [_a, _b]) is None, expr
    # each of them still gets the sign sympy's expansion gives (or None)
    assert _expanded_sign(_a / 2 + _b, [_a, _b]) == 1 and _expanded_sign(-_a - 3 * _b**2, [_a, _b]) == -1
    assert _expanded_sign((_a - _b) * (_a + _b) - _a**2 + _b**2, [_a, _b]) == 0


def test_positivity_still_decides_after_cancelling_a_mixed_sign_factor():
    # (x^2 - p^2)(1 + x) / ((x - p)(x + p)(2 - x)) > 0: only the cancelled form has one-signed coefficients
    greater = (x**2 - p**2) * (1 + x) / ((x - p) * (x + p) * (2 - x))
    v = prove_inequality(0, greater, XP, strict=True)
    assert v.holds is True and v.method.startswith("positivity")


# ------------------------------------------------------------------------------------------
# series
# ------------------------------------------------------------------------------------------
def test_term_by_term_sum_equals_the_whole_series():
    for summand, hi in (((k + 1) ** 2 * (k + 2) * gamma**k, sp.oo), ((k + 1) * gamma**k, sp.Symbol("K", integer=True,
                                                                                                   nonnegative=True))):
        termwise = sympy_sum(summand, k, 0, hi, GAMMA)
        whole = strip_convergence_conditions(sp.summation(sp.expand(summand), (k, 0, hi)), GAMMA)
        assert sp.cancel(sp.together(termwise - whole)) == 0


def test_a_divergent_term_falls_back_to_the_whole_series():
    # the term k diverges alone: the sum is the whole series' (infinite), never a finite closed form
    value = sympy_sum(gamma**k + k, k, 0, sp.oo, GAMMA)
    assert value == strip_convergence_conditions(sp.summation(gamma**k + k, (k, 0, sp.oo)), GAMMA)
    assert value.has(sp.oo)
    # a telescoping series whose terms converge alone is summed term by term to its value
    assert sp.cancel(sympy_sum(gamma**k - gamma ** (k + 1), k, 0, sp.oo, GAMMA)) == 1


# ------------------------------------------------------------------------------------------
# memoisation
# ------------------------------------------------------------------------------------------
def test_a_repeated_decision_is_answered_from_the_memo():
    memo.clear_memo()
    first = prove_equal(x**2 - p**2, (x - p) * (x + p), XP)
    second = prove_equal(x**2 - p**2, (x - p) * (x + p), XP)
    info = memo.memo_info()
    assert first == second and first.holds is True
    assert info["hits"] == 1 and info["misses"] == 1


def test_memo_keys_tell_types_apart_and_a_mutation_run_shares_the_audits_verdicts():
    assert memo.memo_key(0.5) != memo.memo_key(sp.Rational(1, 2))
    assert memo.memo_key(1) != memo.memo_key(sp.Integer(1))
    assert memo.memo_key(GAMMA) == memo.memo_key(GAMMA.__class__(**GAMMA.__dict__))
    memo.clear_memo()
    prove_equal(x + p, p + x, XP)
    with use_plan(Plan()):
        prove_equal(x + p, p + x, XP)
    assert memo.memo_info()["misses"] == 1  # one route, so one stored verdict serves both


def _false_identity():
    """A false identity whose canonical forms are costly: a large non-zero rational difference."""
    big = sum((c + 1) * x**c * p ** (7 - c) for c in range(8)) / ((1 - x) ** 5 * (1 - x * p) ** 4)
    return big, big + x**3 / (1 - p) ** 2


def test_the_audit_refutes_a_false_identity_by_the_cheap_search_before_any_canonical_form(monkeypatch):
    import proofs_check.primitives as primitives

    def no_canonical_form(*_args, **_kwargs):
        raise AssertionError("a canonical form was tried before the cheap counterexample search")

    monkeypatch.setattr(primitives, "canonical_zero", no_canonical_form)
    lhs, rhs = _false_identity()
    memo.clear_memo()
    plain = prove_equal(lhs, rhs, XP)
    memo.clear_memo()
    with use_plan(Plan()):
        mutated = prove_equal(lhs, rhs, XP)
    assert plain.holds is False and plain == mutated  # the same route, the same verdict and point


def test_a_mutated_site_is_decided_afresh_and_can_still_fail():
    check = Check("demo.memo", "nowhere", lambda: outcome("g^2 = g g", prove_equal(gamma**2, gamma * gamma, GAMMA)))
    from proofs_check.mutants import score_check

    memo.clear_memo()
    score = score_check(check)
    assert score.killed >= 1 and score.status == "holds"
    again = score_check(check)  # every decision now comes from the memo: the same kills
    assert again.killers == score.killers
