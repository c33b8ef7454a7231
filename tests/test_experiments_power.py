"""Power by design: every claim family of the experiments can be decided at the shipped runs.

The simulations call the shipped decision rule (:func:`upg_theory.experiments.claims.decide`)
on families of the shipped sizes with the shipped runs R (:data:`protocol.RUNS`). Per-run areas
are drawn from normal distributions with the design's SD (:data:`power.ASSUMED_SD`); a true
effect is a shift of :data:`power.EFFECT`.

Monte Carlo rules (seeded, so each test is deterministic):

* power: N_POWER = 100 families; the test asks for at least 90 decided ones. Were the power
  only 0.8, that would happen with probability P(Binom(100, 0.8) >= 90) = 0.0057; the Monte
  Carlo standard error of the estimate is sqrt(p(1-p)/100) <= 0.03 near p = 0.9;
* null: N_NULL = 200 families; at most 21 may reject anywhere. At the family-wise level 0.05,
  P(Binom(200, 0.05) > 21) = 0.00048; the standard error of the estimated FWER is 0.015.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from upg_theory.errors import UserInputError
from upg_theory.experiments import claims, execution, power, protocol, twosample, verdicts
from upg_theory.experiments.claims import CLAIMS

ALPHA = power.ALPHA_FW
SD = power.ASSUMED_SD
N_POWER, MIN_DECIDED = 100, 90
N_NULL, MAX_FALSE = 200, 21
#: The families of the default suite (12 instances) by claim.
SHIPPED_M = {c.id: 12 * len(c.pairs(0.99)) for c in CLAIMS}


def _families(kind, m, shift, n_families, runs, seed, sd=SD):
    """``n_families`` lists of m comparisons (a ~ N(shift, sd), b ~ N(0, sd), ``runs`` each)."""
    rng = np.random.default_rng(seed)
    return [[(rng.normal(shift, sd, runs), rng.normal(0.0, sd, runs)) for _ in range(m)]
            for _ in range(n_families)]


def _verdicts(kind, family):
    return [r["verdict"] for r in claims.decide(kind, family, alpha_fw=ALPHA, margin=power.EFFECT)]


def _decided(kind, m, shift, runs, seed, n=N_POWER, sd=SD):
    """How many of ``n`` families have every comparison declared (the claim holds everywhere)."""
    return sum(all(v == verdicts.HOLDS for v in _verdicts(kind, f))
               for f in _families(kind, m, shift, n, runs, seed, sd))


def _false_families(kind, m, shift, seed, wrong):
    """How many of N_NULL null families declare a verdict in ``wrong`` anywhere."""
    return sum(any(v in wrong for v in _verdicts(kind, f))
               for f in _families(kind, m, shift, N_NULL, protocol.RUNS, seed))


# ----------------------------------------------------------------------------- the test itself
def test_mann_whitney_p_is_scipy_exact_without_ties_and_asymptotic_with_ties():
    from scipy import stats

    rng = np.random.default_rng(0)
    for n1, n2 in ((2, 2), (5, 9), (10, 10), (30, 25)):
        a, b = rng.normal(size=n1), rng.normal(0.7, 1.0, size=n2)
        exact = stats.mannwhitneyu(a, b, method="exact").pvalue
        # same exact distribution, other summation order: rounding only
        assert twosample.mannwhitney_p(a, b) == pytest.approx(exact, rel=1e-12, abs=1e-300)
    a, b = np.repeat([0.0, 1.0, 2.0], 4), np.repeat([1.0, 2.0, 3.0], 4)
    assert twosample.mannwhitney_p(a, b) == pytest.approx(
        stats.mannwhitneyu(a, b, method="asymptotic").pvalue, rel=1e-12)
    assert twosample.mannwhitney_p(np.ones(5), np.ones(5)) == 1.0


@pytest.mark.parametrize("R", [3, 10, 77])
def test_the_smallest_mann_whitney_p_is_two_over_the_binomial_coefficient(R):
    separated = twosample.mannwhitney_p(np.arange(R) + R + 0.5, np.arange(R, dtype=float))
    # complete separation is the one most extreme arrangement of each sign: 2 / C(2R, R)
    assert separated == pytest.approx(2.0 / math.comb(2 * R, R), rel=1e-12)
    assert power.min_pvalue("superiority", R) == pytest.approx(separated, rel=1e-12)


# ----------------------------------------------------------------------------- decidable at all
@pytest.mark.parametrize("claim_id", sorted(SHIPPED_M))
def test_every_shipped_family_can_reach_alpha_at_the_shipped_runs(claim_id):
    c = next(c for c in CLAIMS if c.id == claim_id)
    m = SHIPPED_M[claim_id]
    assert m * power.min_pvalue(c.kind, protocol.RUNS) <= ALPHA
    runs, notes = power.check_design([power.Family(claim_id, c.kind, m)], protocol.RUNS, adjust=False)
    assert runs == protocol.RUNS and notes == []


def test_ten_paired_runs_could_never_decide_the_fig4_family_of_36():
    """The former design: exact signed-rank, smallest p 2/2^10, Holm over 36 comparisons."""
    assert 36 * 2.0 / 2 ** 10 > ALPHA   # 0.0703: 'no significant difference' whatever the data
    assert 36 * power.min_pvalue("superiority", 10) <= ALPHA   # Mann-Whitney at 10 vs 10 can


def test_the_ranking_family_of_the_default_suite_can_reach_alpha():
    # one pooled exact test of 6 unbiased estimators' orders on 12 instances: 2/(6!)^12
    assert power.min_pvalue("ranking", protocol.RUNS, 6, 12) <= ALPHA
    fams = power.claim_families(CLAIMS, [0.99, 0.95] * 6, [e.label for e in protocol.ESTIMATORS],
                                ["u", "u.25", "u.5", "u.75", "q", "rpg"])
    assert {f.claim: f.m for f in fams} == {**SHIPPED_M, "sec4.2.bound_ranking_predicts_training": 1}


def _table(order_bound, order_train):
    """A three-way table whose bound and training orders are the given label orders."""
    from upg_theory.experiments import ranking

    g_bound = {k: -i for i, k in enumerate(order_bound)}
    train = {k: -i for i, k in enumerate(order_train)}
    return {"tau_bound_training": ranking.kendall(g_bound, train)}


def test_pooled_ranking_test_is_the_exact_distribution_of_the_discordant_pairs():
    from itertools import permutations

    from upg_theory.experiments import ranking

    labels = ("a", "b", "c")
    perms = list(permutations(labels))
    observed = [_table(labels, ("a", "c", "b")), _table(labels, ("b", "a", "c"))]   # 1 + 1 = 2
    S = ranking.pooled_kendall(observed)["discordant"]
    # brute force over all 6 x 6 pairs of training orders: P(total discordant <= 2), doubled
    totals = [len(_table(labels, p)["tau_bound_training"]["discordant"])
              + len(_table(labels, q)["tau_bound_training"]["discordant"]) for p in perms for q in perms]
    lower, upper = np.mean([t <= S for t in totals]), np.mean([t >= S for t in totals])
    assert ranking.pooled_kendall(observed)["p"] == pytest.approx(min(1.0, 2 * min(lower, upper)),
                                                                 rel=1e-12)


def test_ranking_claim_is_decided_when_every_instance_agrees_and_not_on_random_orders():
    from upg_theory.experiments import ranking

    labels = tuple("abcdef")
    same = [_table(labels, labels) for _ in range(4)]
    assert ranking.pooled_kendall(same)["p"] == pytest.approx(2.0 / math.factorial(6) ** 4)
    # null: training orders uniformly random; the pooled test may reject in at most 21 of 200
    rng = np.random.default_rng(8)
    false = sum(ranking.pooled_kendall([_table(labels, tuple(rng.permutation(labels)))
                                        for _ in range(12)])["p"] <= ALPHA for _ in range(N_NULL))
    assert false <= MAX_FALSE
    # power: orders that agree up to one adjacent swap on each of 12 instances are decided,
    # though no instance has tau = 1 (Holm over per-instance Kendall tests could not)
    swapped = [_table(labels, ("b", "a", "c", "d", "e", "f")) for _ in range(12)]
    assert ranking.pooled_kendall(swapped)["p"] <= ALPHA


# ----------------------------------------------------------------------------- power
def _assert_decided(claim_id, m, seed):
    assert SHIPPED_M[claim_id] == m
    decided = _decided("superiority", m, power.EFFECT, protocol.RUNS, seed)
    assert decided >= MIN_DECIDED, f"{decided}/{N_POWER} families of {m} decided"


def test_fig9_family_of_12_can_be_decided_at_the_shipped_runs():
    _assert_decided("fig9.ugpomdp_outperforms_gpomdp_per_interaction", 12, seed=1)


def test_fig3_family_of_24_can_be_decided_at_the_shipped_runs():
    _assert_decided("fig3.unbiased_outperform_gpomdp", 24, seed=2)


def test_fig5_family_of_24_can_be_decided_at_the_shipped_runs():
    _assert_decided("fig5.ugpomdp_outperforms_rpg_qpgt", 24, seed=6)


def test_fig4_family_of_36_can_be_decided_at_the_shipped_runs():
    _assert_decided("fig4.alpha075_ranking", 36, seed=3)


def test_fig4_family_of_36_is_not_decided_at_the_former_ten_runs():
    """The power check of the power tests: at the former 10 runs the same family is hardly ever
    decided (so the simulation can tell an underpowered design)."""
    assert _decided("superiority", 36, power.EFFECT, 10, seed=4, n=30) <= 3


@pytest.mark.parametrize("kind, claim_id", [
    ("equivalence", "fig11.gpomdp_2h_competitive"),
    ("noninferiority", "fig12.ugpomdp_not_worse_than_gpomdp_2h_per_interaction"),
])
def test_fig11_fig12_families_of_12_are_decided_when_the_estimators_are_equal(kind, claim_id):
    # equal means: the effect is the whole margin, EFFECT
    m = SHIPPED_M[claim_id]
    assert m == 12
    decided = _decided(kind, m, 0.0, protocol.RUNS, seed=5)
    assert decided >= MIN_DECIDED, f"{decided}/{N_POWER}"


# ----------------------------------------------------------------------------- null
@pytest.mark.parametrize("m, seed", [(12, 11), (24, 12), (36, 13)])
def test_null_family_of_equal_estimators_rejects_at_most_at_the_fwer(m, seed):
    false = _false_families("superiority", m, 0.0, seed, (verdicts.HOLDS, verdicts.REFUTED))
    assert false <= MAX_FALSE, f"{false}/{N_NULL} null families of {m} rejected"


def test_null_check_power_without_holm_the_same_simulation_fails():
    """What the null test would catch: raw p <= alpha over 12 comparisons rejects ~46 %."""
    rejected = sum(any(r["p_for"] <= ALPHA for r in claims.decide("superiority", f))
                   for f in _families("superiority", 12, 0.0, N_NULL, protocol.RUNS, 11))
    assert rejected > MAX_FALSE


@pytest.mark.parametrize("kind, shift, wrong", [
    # at the margin both "equivalent" (holds) and "different" (refuted) are false
    ("equivalence", power.EFFECT, (verdicts.HOLDS,)),
    ("equivalence", power.EFFECT, (verdicts.REFUTED,)),
    # at -margin both "not worse" (holds) and "worse" (refuted) are false
    ("noninferiority", -power.EFFECT, (verdicts.HOLDS,)),
    ("noninferiority", -power.EFFECT, (verdicts.REFUTED,)),
])
def test_null_tost_and_noninferiority_families_of_12_err_at_most_at_the_fwer(kind, shift, wrong):
    false = _false_families(kind, 12, shift, 21, wrong)
    assert false <= MAX_FALSE, f"{false}/{N_NULL}"


# ----------------------------------------------------------------------------- the design
def test_shipped_runs_are_the_power_design_of_the_shipped_families():
    assert protocol.RUNS == power.design_runs(power.SHIPPED_FAMILIES)
    assert protocol.DEFAULT.runs == protocol.RUNS
    # the largest family needs the most: Fig. 4's 36 comparisons
    assert protocol.RUNS == power.runs_for_power("superiority", 36)
    assert power.runs_for_power("superiority", 12) < protocol.RUNS


def test_runs_for_power_grows_with_the_spread_and_shrinks_with_the_effect():
    base = power.runs_for_power("superiority", 36)
    assert power.runs_for_power("superiority", 36, sd=2 * SD) > 3 * base   # ~ sd^2
    assert power.runs_for_power("superiority", 36, effect=2 * power.EFFECT) < base / 3
    # detectable_shift inverts runs_for_power (normal quantiles): at R the shift is <= EFFECT
    assert power.detectable_shift("superiority", 36, base, SD) <= power.EFFECT


def test_a_family_that_cannot_reach_alpha_raises_the_runs_or_is_refused_in_one_line():
    fam = [power.Family("fig4.alpha075_ranking", "superiority", 36)]
    runs, notes = power.check_design(fam, 3)
    assert runs == power.runs_to_decide(36) and 36 * power.min_pvalue("superiority", runs) <= ALPHA
    assert len(notes) == 1 and "fig4.alpha075_ranking" in notes[0]
    with pytest.raises(UserInputError) as e:
        power.check_design(fam, 3, adjust=False)
    msg = str(e.value)
    p_min = power.min_pvalue("superiority", 3)
    assert "\n" not in msg and "fig4.alpha075_ranking" in msg and "m = 36" in msg
    assert f"{p_min:.3g}" in msg and "α = 0.05" in msg


def test_a_ranking_family_that_cannot_reach_alpha_is_refused_before_any_folder_is_made(tmp_path):
    from tabular_mdps import random_mdp
    from upg_theory.experiments import ExperimentMDP, Protocol, run_experiments

    # 3 unbiased estimators on one instance: the orders' exact test has p_min = 2/3! = 0.33
    labels = ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5")
    proto = Protocol(iterations=2, batch_size=2, runs=5, gammas=(0.9,), grid=5,
                     estimators=tuple(e for e in protocol.ESTIMATORS if e.label in labels))
    mdps = [ExperimentMDP("m", random_mdp(3, 2, gamma=0.9, rng=0), "tiny")]
    out = tmp_path / "out"
    with pytest.raises(UserInputError, match="sec4.2.bound_ranking_predicts_training") as e:
        run_experiments(out, protocol=proto, mdps=mdps, quiet=True, figures=False)
    assert "m = 1" in str(e.value) and "0.333" in str(e.value) and "\n" not in str(e.value)
    assert not out.exists()


def test_runs_of_two_estimators_come_from_independent_streams():
    a = execution.run_seeds(0, "ugpomdp", 3)
    b = execution.run_seeds(0, "gpomdp_H", 3)
    keys = {tuple(s.spawn_key) for s in a} | {tuple(s.spawn_key) for s in b}
    assert len(keys) == 6
    assert [s.spawn_key for s in execution.run_seeds(0, "ugpomdp", 3)] == [s.spawn_key for s in a]
    draws = [np.random.default_rng(s).random() for s in a + b]
    assert len(set(draws)) == 6


# ----------------------------------------------------------------------------- nothing learned
def _flat_instance_data(area_b, R=12, K=4, seed=0):
    """An instance and runs whose normalised curves are constant: area = the constant."""
    from upg_theory.experiments.training import Instance

    inst = Instance(key="flat@g0.9", name="flat", gamma=0.9, mdp=None, theta0=np.zeros((1, 1)),
                    eta=0.1, J0=0.0, J_star=1.0, smoothness0=1.0)
    rng = np.random.default_rng(seed)
    inter = np.tile(np.arange(K + 1) * 10, (R, 1))

    def runs(level):
        return (np.repeat(level + 0.01 * rng.standard_normal((R, 1)), K + 1, axis=1), inter)

    return inst, {inst.key: {"gpomdp_2H": runs(area_b), "ugpomdp": runs(area_b)}}


@pytest.mark.parametrize("claim_id", ["fig11.gpomdp_2h_competitive",
                                      "fig12.ugpomdp_not_worse_than_gpomdp_2h_per_interaction"])
def test_competitive_and_not_worse_cannot_be_supported_when_the_reference_learned_nothing(claim_id):
    c = next(c for c in CLAIMS if c.id == claim_id)
    inst, data = _flat_instance_data(area_b=0.02)   # both estimators learned 2 % of the gap
    res = claims.evaluate_claim(c, [inst], data)
    assert res.verdict == verdicts.NOT_CHECKABLE
    assert "learned too little" in res.rows[0]["reason"]
    # power check: the same comparison above the floor is decided (equal estimators: holds)
    inst, data = _flat_instance_data(area_b=0.5)
    assert claims.evaluate_claim(c, [inst], data).verdict == verdicts.HOLDS
    assert claims.LEARNING_FLOOR == 2 * power.EFFECT


# ----------------------------------------------------------------------------- the stated effect
@pytest.mark.parametrize("sd", (0.01, 0.3))
def test_fig4_family_of_36_decides_a_one_sd_shift_at_any_spread(sd):
    # the design's effect is one per-run SD: the rank test sees only ranks, so RiverSwim's
    # spread (0.3) and a quiet instance's (0.01) are decided alike at the shipped runs
    assert power.STANDARDISED_EFFECT == 1.0
    decided = _decided("superiority", 36, power.STANDARDISED_EFFECT * sd, protocol.RUNS,
                       seed=21, sd=sd)
    assert decided >= MIN_DECIDED, f"{decided}/{N_POWER}"


def test_at_riverswims_spread_a_shift_of_the_margin_is_hardly_ever_decided():
    # the power check of the test above: in area units, 0.05 at SD 0.3 is a sixth of an SD
    assert _decided("superiority", 36, power.EFFECT, protocol.RUNS, seed=22, n=30, sd=0.3) <= 3


@pytest.mark.parametrize("kind, sd", [("noninferiority", 0.12), ("noninferiority", 0.08),
                                      ("equivalence", 0.06)])
def test_margin_power_is_the_simulated_power_of_the_shipped_rule(kind, sd):
    # equal estimators, families of 12 through claims.decide: the share of comparisons declared
    # lies between margin_power (each at level alpha/m, Bonferroni: a lower bound) and what
    # Holm's later, larger levels add (measured: +0.09 at SD 0.08, +0.12 at 0.12); with
    # 100 x 12 comparisons, correlated within a family, the share's standard error is about 0.02
    m, n = 12, N_POWER
    fams = _families(kind, m, 0.0, n, protocol.RUNS, seed=23, sd=sd)
    share = np.mean([v == verdicts.HOLDS for f in fams for v in _verdicts(kind, f)])
    p = power.margin_power(kind, m, protocol.RUNS, sd)
    assert p - 0.05 <= share <= p + 0.15, (share, p)


def test_margin_tests_are_flagged_underpowered_at_riverswims_spread_and_not_at_the_design_sd():
    fams = [power.Family("a", "superiority", 36), power.Family("b", "noninferiority", 12),
            power.Family("c", "equivalence", 12)]
    quiet = power.instance_power(power.ASSUMED_SD, fams, protocol.RUNS)
    loud = power.instance_power(0.3, fams, protocol.RUNS)
    assert quiet["margin_powered"] and not loud["margin_powered"]
    # the shift the largest family decides is one SD at the shipped runs (77 are the design
    # of m = 36 at d = 1; the normal quantiles of detectable_shift, not the integer R, give
    # the last 1 %)
    assert quiet["superiority_shift"] == pytest.approx(power.ASSUMED_SD, rel=0.01)
    assert loud["superiority_shift"] == pytest.approx(0.3, rel=0.01)
    # at the design's SD an absolute 0.05 is one SD: the shipped runs; at 0.3, 36 times as many
    # (R = ceil(2 q^2 / e): 77 rounds up 76.2, so 36 times that lies between 36 * 76 and 36 * 77)
    assert quiet["runs_for_margin_shift"] == protocol.RUNS
    assert 36 * (protocol.RUNS - 1) <= loud["runs_for_margin_shift"] <= 36 * protocol.RUNS
    assert power.pooled_sd([0.3, float("nan"), 0.4]) == pytest.approx(np.sqrt(0.125), rel=1e-15)
