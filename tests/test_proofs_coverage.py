"""The audit covers the whole paper: the new findings, recomputed independently, and the coverage table.

Each finding added for issue 23 item 2 is recomputed here by another route -- the float64 library
(:mod:`tabular_mdps`, :mod:`upg_theory.exact_moments`) on the same finite MDPs, plain numpy
trajectories, or a direct float evaluation of the printed formulas -- and a deliberately broken
version of its printed statement (a declared printed value replaced through a mutation plan) must
not be graded ``holds``.  The coverage table is checked against the paper's text, parsed here
independently of :mod:`proofs_check.coverage`.
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from proofs_check import from_json, to_json
from proofs_check.audit import all_checks
from proofs_check.coverage import COVERAGE, coverage_markdown, coverage_rows, unmatched_patterns
from proofs_check.notation import F, G2, eps, gamma, m, nu
from proofs_check.primitives import Domain, prove_equal
from proofs_check.rational_mdp import GAMMAS, N_INSTANCES, PI_MIN, premise_instances
from proofs_check.registry import run_check
from proofs_check.sites import Plan, use_plan

from paper_text import paper_text


NEW = ("lemma4.eq2", "lemma4.eq3", "lemma4.eq4", "lemma4.eq5", "lemma4.proof.future_actions",
       "lemma4.proof.visitation", "sec2_2.eq22_eq23", "sec2_2.pgt_equals_gpomdp", "sec2_2.truncation_bias",
       "sec3_2.alpha_to_1_recovers_gpomdp", "prop1.proof.descent", "prop1.eq25", "prop1.eq26", "prop1.eq27_eq28",
       "prop1.eq15", "prop1.eq16", "corollary1.eq17", "corollary2.eq20",
       "lemma3.smoothness", "lemma5.eq54", "lemma5.eq55", "theorem6.batch_variance")


@pytest.fixture(scope="module")
def checks():
    found, failures = all_checks()
    assert not failures
    return {c.id: c for c in found}


@pytest.fixture(scope="module")
def found(checks):
    return {fid: run_check(checks[fid]) for fid in NEW}


def _broken(check, label_part, value):
    """Run ``check`` with the declared printed value whose label contains ``label_part`` replaced by ``value``."""
    record = Plan()
    with use_plan(record):
        run_check(check)
    index = next(s.index for s in record.sites if label_part in s.primitive)
    with use_plan(Plan(target=index, slot="value", value=value)) as plan:
        out = run_check(check)
    assert plan.applied
    return out


# ------------------------------------------------------------------------------------------
# the instances
# ------------------------------------------------------------------------------------------
def _float_mdp(inst):
    from tabular_mdps import FiniteMDP, SoftmaxPolicy

    P = np.array([[[float(v) for v in row] for row in s] for s in inst.P])
    r = np.array([[float(v) for v in row] for row in inst.r])
    mdp = FiniteMDP(P, r, np.array([float(v) for v in inst.rho]), float(inst.gamma))
    pol = SoftmaxPolicy(np.log(np.array([[float(v) for v in row] for row in inst.pi])))
    return mdp, pol


def test_premise_instances_span_the_premise_with_its_endpoints():
    inst = premise_instances()
    assert len(inst) == N_INSTANCES + 1
    gammas = {i.gamma for i in inst}
    assert 0 in gammas and max(gammas) == Fraction(999, 1000) and set(GAMMAS) <= gammas
    assert {i.S for i in inst} == {1, 2, 3} and {i.A for i in inst} == {2, 3}
    r_maxes = {i.r_max for i in inst}
    assert min(r_maxes) < 1 < max(r_maxes)
    for i in inst:                                   # both ends of [-r_max, r_max] are rewards
        values = {v for row in i.r for v in row}
        assert {i.r_max, -i.r_max} <= values
    assert any(min(v for row in i.pi for v in row) == PI_MIN for i in inst)      # nearly deterministic
    assert any(all(v == Fraction(1, i.A) for row in i.pi for v in row) for i in inst)  # uniform
    assert any(max(i.rho) == 1 for i in inst) and any(max(i.rho) < 1 for i in inst)


def test_new_findings_state_how_many_instances_they_rest_on(found):
    for fid in ("lemma4.eq2", "lemma4.eq5", "lemma3.smoothness"):
        assert found[fid].instances == N_INSTANCES + 1 and f"on {N_INSTANCES + 1} instances" in found[fid].headline
    assert found["lemma5.eq54"].instances == (N_INSTANCES + 1) * 9            # t = 0..8
    assert found["sec2_2.eq22_eq23"].instances == 8                          # H = 1..8


# ------------------------------------------------------------------------------------------
# Lemma 4 (eqs. 2-5)
# ------------------------------------------------------------------------------------------
# float64 on MDPs of at most 9 pairs: the linear solves lose a few ulp times a condition number
# below ~1e4 (gamma <= 0.999), so 1e-9 relative to ||grad J|| + 1 is far above rounding and far
# below any algebra error (which is O(1) on these instances)
_TOL = 1e-9


def _float_forms(mdp, pol, T):
    """(2)-(5) in float64: (5) from the library's d_rho and Q, (3) and (4) as series truncated at T."""
    from tabular_mdps import evaluate

    ev = evaluate(mdp, pol)
    S, A = mdp.n_states, mdp.n_actions
    psi = pol.scores.reshape(S * A, -1)
    Q = ev.Q.ravel()
    d = np.asarray(ev.state_visitation)
    eq5 = (d[:, None] * pol.probs).ravel() @ (Q[:, None] * psi) / (1 - mdp.gamma)
    K = np.einsum("sat,tb->satb", np.asarray(mdp.P), pol.probs).reshape(S * A, S * A)
    mu = (np.asarray(mdp.rho)[:, None] * pol.probs).ravel()
    r = np.asarray(mdp.r).ravel()
    u = mu[:, None] * psi
    eq3 = np.zeros(psi.shape[1])
    eq4 = np.zeros(psi.shape[1])
    for t in range(T):
        eq3 += mdp.gamma**t * (r @ u)
        eq4 += mdp.gamma**t * (mu @ (Q[:, None] * psi))
        mu = mu @ K
        u = K.T @ u + mu[:, None] * psi
    return eq3, eq4, eq5, K @ psi


def test_lemma4_forms_equal_the_gradient_in_float64_on_the_same_instances(found):
    from tabular_mdps import policy_gradient

    for fid in ("lemma4.eq2", "lemma4.eq3", "lemma4.eq4", "lemma4.eq5", "lemma4.proof.future_actions"):
        assert found[fid].status == "holds", (fid, found[fid].detail)
    for inst in premise_instances():
        if inst.gamma > Fraction(9, 10):
            continue                       # the truncated series below would need thousands of terms
        mdp, pol = _float_mdp(inst)
        G = policy_gradient(mdp, pol)
        eq3, eq4, eq5, k_psi = _float_forms(mdp, pol, T=400)      # 0.9^400 ~ 5e-19: below rounding
        scale = 1 + np.abs(G).max()
        for form in (eq3, eq4, eq5):
            assert np.abs(form - G).max() < _TOL * scale, inst.name
        assert np.abs(k_psi).max() < 1e-14          # E[grad log pi(a_(t+1)|s_(t+1)) | s_t, a_t] = 0 (rounding)


def test_a_wrong_factor_in_eq5_is_not_graded_holds(checks):
    out = _broken(checks["lemma4.eq5"], "factor 1/(1 - gamma) of (5)", 2 / (1 - gamma))
    assert out.status == "refuted", out.detail
    out = _broken(checks["lemma4.eq3"], "reward discount", gamma**2)
    assert out.status == "refuted", out.detail


def test_visitation_identity_of_the_proof_of_eq5(found, checks):
    from tabular_mdps import evaluate

    assert found["lemma4.proof.visitation"].status == "holds"
    inst = premise_instances()[2]
    mdp, pol = _float_mdp(inst)
    S, A = mdp.n_states, mdp.n_actions
    K = np.einsum("sat,tb->satb", np.asarray(mdp.P), pol.probs).reshape(S * A, S * A)
    mu0 = (np.asarray(mdp.rho)[:, None] * pol.probs).ravel()
    nu_ = np.linalg.solve((np.eye(S * A) - mdp.gamma * K).T, mu0)
    d = np.asarray(evaluate(mdp, pol).state_visitation)
    # two 9 x 9 float64 solves at gamma = 9/10 (condition number < 1e2): rounding stays below 1e-13
    assert np.abs(nu_ - (d[:, None] * pol.probs).ravel() / (1 - mdp.gamma)).max() < 1e-12
    assert _broken(checks["lemma4.proof.visitation"], "factor", 1 / (1 - gamma) ** 2).status == "refuted"


# ------------------------------------------------------------------------------------------
# (22) = (23), (7) = (8), the truncation bias of (6)-(8)
# ------------------------------------------------------------------------------------------
def test_eq22_eq23_and_pgt_gpomdp_agree_on_random_numpy_trajectories(found):
    assert found["sec2_2.eq22_eq23"].status == "holds" and found["sec2_2.pgt_equals_gpomdp"].status == "holds"
    rng = np.random.default_rng(7)
    for _ in range(200):
        H = int(rng.integers(1, 40))
        r, psi, g = rng.uniform(-1, 1, H), rng.normal(size=(H, 3)), rng.uniform(0, 1)
        for w in (1.0, g):                                                 # (22)-(23): w = 1; (7)-(8): w = gamma
            disc = w ** np.arange(H)
            gpomdp = (disc * r) @ np.cumsum(psi, axis=0)
            pgt = np.cumsum((disc * r)[::-1])[::-1] @ psi
            assert np.abs(gpomdp - pgt).max() < 1e-10 * (1 + np.abs(gpomdp).max())   # 40 terms of O(1)


def test_an_off_by_one_inner_sum_of_eq23_and_eq8_is_not_graded_holds(checks):
    for fid in ("sec2_2.eq22_eq23", "sec2_2.pgt_equals_gpomdp"):
        assert _broken(checks[fid], "lower index", 1).status == "refuted"


def test_an_off_by_one_eq23_is_refuted_by_the_same_route():
    rs, ps = sp.symbols("r0:4", real=True), sp.symbols("p0:4", real=True)
    H = 4
    lhs = sum(rs[t] * sum(ps[:t + 1]) for t in range(H))
    broken = sum(sum(rs[t + 1:H]) * ps[t] for t in range(H))              # inner sum from t' = t + 1
    dom = Domain("real", box={s: (-1, 1) for s in rs + ps})
    assert prove_equal(sp.expand(lhs), sp.expand(broken), dom).holds is False


def test_truncated_gpomdp_and_reinforce_are_biased_on_the_instances_the_finding_counts(found):
    from tabular_mdps import policy_gradient
    from upg_theory.exact_moments import gpomdp_moments, reinforce_moments

    f = found["sec2_2.truncation_bias"]
    assert f.status == "holds"
    n_biased, n = map(int, re.search(r"biased on (\d+) of (\d+) instances", f.method).groups())
    count = total = 0
    for inst in premise_instances():
        H = max(1, round(1 / (1 - float(inst.gamma))))
        if H > 10:
            continue
        total += 1
        mdp, pol = _float_mdp(inst)
        G = policy_gradient(mdp, pol)
        g7, g6 = gpomdp_moments(mdp, pol, horizon=H).mean, reinforce_moments(mdp, pol, horizon=H).mean
        # the terms t' > t of (6) vanish; both recursions round at ~1e-15 per step over H <= 10 steps
        assert np.abs(g6 - g7).max() < 1e-12 * (1 + np.abs(G).max())
        count += bool(np.abs(g7 - G).max() > 1e-9 * (1 + np.abs(G).max()))  # far above rounding (see _TOL)
    assert (count, total) == (n_biased, n) and 0 < count < total          # gamma = 0: H = 1 is exact


# ------------------------------------------------------------------------------------------
# alpha -> 1
# ------------------------------------------------------------------------------------------
def test_alpha_ugpomdp_moments_tend_to_untruncated_gpomdp_as_alpha_tends_to_1(found, checks):
    from upg_theory.exact_moments import alpha_ugpomdp_moments, gpomdp_moments

    assert found["sec3_2.alpha_to_1_recovers_gpomdp"].status == "holds"
    mdp, pol = _float_mdp(premise_instances()[1])                         # gamma = 1/2
    ref = gpomdp_moments(mdp, pol, horizon=200)                          # 0.5^200: the truncation is below rounding
    gaps = [abs(alpha_ugpomdp_moments(mdp, pol, alpha=1 - d).second_moment - ref.second_moment)
            for d in (1e-1, 1e-2, 1e-3, 1e-4)]
    # the gap is O(1 - alpha) (the weights move by O(1 - alpha)); at 1 - alpha = 1e-4 it is far below 1e-3
    assert all(b < a for a, b in zip(gaps, gaps[1:])) and gaps[-1] < 1e-3 * ref.second_moment
    alpha = sp.Symbol("alpha", positive=True)
    broken = _broken(checks["sec3_2.alpha_to_1_recovers_gpomdp"], "reward discount", gamma ** (2 * alpha))
    assert broken.status != "holds"


# ------------------------------------------------------------------------------------------
# Proposition 1, Corollaries 1 and 2
# ------------------------------------------------------------------------------------------
def _rhs15(d0, L, A, B, C, eta, K):
    return 2 * d0 * (1 + L * eta**2 * A) ** K / (eta * K * (2 - L * B * eta)) + L * C * eta / (2 - L * B * eta)


def test_proposition1_follows_from_recursion_25_on_random_sequences(found):
    for fid in ("prop1.proof.descent", "prop1.eq25", "prop1.eq26", "prop1.eq27_eq28", "prop1.eq15", "prop1.eq16"):
        assert found[fid].status == "holds", (fid, found[fid].detail)
    rng = np.random.default_rng(3)
    for _ in range(300):
        L, A, B, C = rng.uniform(0.1, 2), rng.choice([0.0, rng.uniform(0, 1)]), rng.uniform(0, 2), rng.uniform(0, 1)
        eta = rng.uniform(0.01, 0.99) * 2 / (L * B)
        K, d0 = int(rng.integers(1, 30)), rng.uniform(0.1, 3)
        # the worst case of (25): equality, delta_(k+1) = (1 + L eta^2 A) delta_k + LC eta^2/2 - eta (1 - LB eta/2) g_k
        c = eta * (1 - L * B * eta / 2)
        d, gs = d0, []
        for _ in range(K):
            g = rng.uniform(0, ((1 + L * eta**2 * A) * d + L * C * eta**2 / 2) / c)   # keeps delta >= 0
            gs.append(g)
            d = (1 + L * eta**2 * A) * d + L * C * eta**2 / 2 - c * g
        bound = _rhs15(d0, L, A, B, C, eta, K)
        assert min(gs) <= bound * (1 + 1e-12)                                # (15); rounding of ~30 steps
        if A == 0:
            rhs16 = 2 * d0 / (eta * K * (2 - L * B * eta)) + L * C * eta / (2 - L * B * eta)
            assert np.mean(gs) <= rhs16 * (1 + 1e-12)


def test_a_broken_eq15_is_not_graded_holds(checks):
    from proofs_check.iteration_complexity import rhs15

    out = _broken(checks["prop1.eq15"], "right-hand side of (15)", rhs15() / 2)
    assert out.status == "refuted", out.detail


def _cor1_rhs(third, A, B, C, d0, e, kappa, L=1.0):
    K = kappa * 12 * L * d0 / e**2 * max(B, 12 * A * d0 / e**2, 2 * C / e**2)
    eta = 1 / max(math.sqrt(L * A * K), L * B, 1 / third(L, C, e))
    return _rhs15(d0, L, A, B, C, eta, K)


def test_corollary1_printed_step_misses_eps2_and_the_corrected_step_reaches_it(found):
    f = found["corollary1.eq17"]
    assert f.status == "misprint" and "eps^2/(2LC)" in f.detail
    printed = lambda L, C, e: e / (2 * L * C)          # noqa: E731
    fixed = lambda L, C, e: e**2 / (2 * L * C)         # noqa: E731
    # A = B = 0, C = 1/4, delta = 1, eps = 0.02: RHS = 1/(eta K) + eps/4 = 0.005 > eps^2 = 4e-4
    assert _cor1_rhs(printed, 0.0, 0.0, 0.25, 1.0, 0.02, 1.0) > 0.02**2 * 10
    rng = np.random.default_rng(11)
    for _ in range(3000):                              # the whole premise, zeros and K at the bound included
        A, B = (0.0 if rng.random() < 0.2 else rng.uniform(0, 3) for _ in range(2))
        C, d0, L = rng.uniform(0.01, 3), rng.uniform(0.1, 5), rng.uniform(0.1, 5)
        e, kappa = 10 ** rng.uniform(-4, 0.3), (1.0 if rng.random() < 0.3 else rng.uniform(1, 5))
        assert _cor1_rhs(fixed, A, B, C, d0, e, kappa, L) <= e**2 * (1 + 1e-9)   # float64 of ~10 operations


def test_a_larger_printed_step_in_corollary1_is_not_graded_holds(checks):
    from proofs_check.iteration_complexity import c4

    out = _broken(checks["corollary1.eq17"], "third entry", 10 * eps / c4)
    assert out.status != "holds"


def test_corollary2_is_eq16_with_theorem6_constants_in_float64(found, checks):
    from proofs_check.iteration_complexity import rhs20

    assert found["corollary2.eq20"].status == "holds"
    rng = np.random.default_rng(5)
    for _ in range(100):
        L, nu_, d0, eta, K, mm = (rng.uniform(0.1, 3) for _ in range(6))
        mm, B, C = 1 + 10 * mm, None, None
        B, C = 1 - 1 / mm, nu_ / mm
        eq16 = 2 * d0 / (eta * K * (2 - L * B * eta)) + L * C * eta / (2 - L * B * eta)
        eq20 = 2 * d0 / (eta * K * (2 - L * eta * (1 - 1 / mm))) + L * nu_ * eta / (mm * (2 - L * eta * (1 - 1 / mm)))
        assert abs(eq16 - eq20) <= 1e-12 * abs(eq20)          # the same ~10 operations in another order
    out = _broken(checks["corollary2.eq20"], "right-hand side of (20)", rhs20().subs(m, m**2))
    assert out.status == "refuted"


# ------------------------------------------------------------------------------------------
# Lemmas 3 and 5
# ------------------------------------------------------------------------------------------
def test_lemma3_ratio_recomputed_with_the_float_library(found):
    from tabular_mdps import els_constants, policy_hessian

    f = found["lemma3.smoothness"]
    assert f.status == "holds"
    worst = 0.0
    for inst in premise_instances():
        mdp, pol = _float_mdp(inst)
        H = policy_hessian(mdp, pol)
        G2_, F_ = els_constants(pol)
        L = float(np.max(np.abs(mdp.r))) * (G2_ + F_) / (1 - mdp.gamma) ** 2
        worst = max(worst, np.abs(np.linalg.eigvalsh((H + H.T) / 2)).max() / L)
    printed = float(re.search(r"largest ratio ([0-9.]+)", f.detail).group(1))
    assert worst < 1 and abs(worst - printed) < 1e-9     # complex-step Hessian, eigvalsh: ~1e-13 relative
    assert abs(worst - (1 - 2 * float(PI_MIN))) < 1e-9   # the tight instance: |1 - 2 pi|


def test_a_halved_smoothness_constant_is_refuted(checks):
    from proofs_check.sample_complexity import smoothness_L

    out = _broken(checks["lemma3.smoothness"], "L of Lemma 3", smoothness_L() / 2)
    assert out.status == "refuted", out.detail


def test_lemma5_expectations_recomputed_with_numpy(found, checks):
    assert found["lemma5.eq54"].status == "holds" and found["lemma5.eq55"].status == "holds"
    worst54 = worst55 = 0.0
    for inst in premise_instances():
        mdp, pol = _float_mdp(inst)
        S, A = mdp.n_states, mdp.n_actions
        psi = pol.scores
        g2 = np.einsum("sa,sad,sad->s", pol.probs, psi, psi)
        f = np.array([np.linalg.eigvalsh(np.diag(pol.probs[s]) - np.outer(pol.probs[s], pol.probs[s])).max()
                      for s in range(S)])
        Ppi = np.einsum("sa,sat->st", pol.probs, np.asarray(mdp.P))
        law = np.asarray(mdp.rho)
        for _ in range(9):
            worst54, worst55 = max(worst54, law @ g2 / g2.max()), max(worst55, law @ f / f.max())
            law = law @ Ppi
    # convex combinations of <= 3 float64 numbers over 8 steps: rounding below 1e-14; the bound is attained at t = 0
    assert worst54 <= 1 + 1e-12 and worst55 <= 1 + 1e-12 and worst54 > 1 - 1e-12
    assert _broken(checks["lemma5.eq54"], "bound G^2", G2 / 2).status == "refuted"
    assert _broken(checks["lemma5.eq55"], "bound F", F / 2).status == "refuted"


# ------------------------------------------------------------------------------------------
# the batch variance display after Theorem 6
# ------------------------------------------------------------------------------------------
def test_batch_variance_display_misprints_the_variance_of_the_norm(found, checks):
    f = found["theorem6.batch_variance"]
    assert f.status == "misprint" and "trace of the covariance" in f.detail
    # a two-valued random vector: Var(||X||^2) differs from E||X||^2 - ||EX||^2 = E||X - EX||^2
    x = np.array([[1.0, 0.0], [0.0, 3.0]])
    p = np.array([0.25, 0.75])
    sq = (x**2).sum(axis=1)
    mean = p @ x
    var_norm = p @ sq**2 - (p @ sq) ** 2
    total = p @ ((x - mean) ** 2).sum(axis=1)
    assert abs(total - (p @ sq - mean @ mean)) < 1e-12 and abs(var_norm - total) > 1   # O(10) numbers: rounding 1e-15
    broken = _broken(checks["theorem6.batch_variance"], "nu/m of the display", nu / (2 * m))
    assert broken.status not in ("holds", "misprint")


# ------------------------------------------------------------------------------------------
# the coverage table
# ------------------------------------------------------------------------------------------
def _paper_items():
    """Numbered statements and displayed equations of the paper, parsed from its text."""
    text = paper_text()
    heads = re.findall(r"(?m)(?:^|\*\*)(Lemma|Theorem|Proposition|Corollary|Remark) (\d+)(?:\*\*)?[ .]", text)
    numbered = {f"{kind} {n}" for kind, n in heads}
    tags = re.findall(r"(?m)\\tag\{(\d+)\}|(?:^|\$\$|\\quad|\$)\s*\((\d+)\)\s*(?:\\end\{\w+\})?\s*(?:\$\$)?\s*$",
                      text)
    eqs = {int(n) for group in tags for n in group if n}
    return numbered, eqs


def test_every_numbered_item_of_the_paper_is_in_the_coverage_table():
    numbered, eqs = _paper_items()
    assert eqs == set(range(1, 61))                  # the parser finds the paper's sixty displays
    assert {"Lemma 1", "Lemma 7", "Theorem 6", "Theorem 8", "Proposition 1", "Corollary 3", "Remark 10"} <= numbered
    table = {row.item for row in COVERAGE}
    assert numbered - table == set()
    assert {f"eq. ({n})" for n in eqs} - table == set()


def test_every_finding_named_in_the_table_exists(checks):
    assert unmatched_patterns(list(checks)) == []
    named = [n for row in COVERAGE for n in row.findings if not n.endswith(".*")]
    assert set(named) <= set(checks)


def test_every_paper_finding_appears_in_the_table(checks):
    covered = {i for row in coverage_rows(list(checks)) for i in row["findings"]}
    paper = {fid for fid, c in checks.items() if c.scope == "paper"}
    assert paper - covered == set()
    assert set(NEW) <= covered


def test_rows_without_findings_say_why_they_are_not_claims(checks):
    for row in coverage_rows(list(checks)):
        assert bool(row["findings"]) != bool(row["reason"]), row["item"]


def test_findings_json_carries_the_coverage_table_and_loads_with_or_without_it(found):
    findings = list(found.values())
    doc = json.loads(to_json(findings))
    rows = {r["item"]: r for r in doc["coverage"]}
    assert rows["Corollary 1"]["findings"] == ["corollary1.eq17"] and rows["eq. (1)"]["reason"]
    assert from_json(json.dumps(doc)) == findings
    del doc["coverage"]
    assert from_json(json.dumps(doc)) == findings


def test_verify_findings_json_is_an_object_with_the_coverage_table(found):
    from upg_theory.verify.runner import _findings_document

    records = [f.to_dict() for f in found.values()]
    doc = json.loads(json.dumps(_findings_document(records)))
    assert doc["findings"] == records and {r["item"] for r in doc["coverage"]} == {row.item for row in COVERAGE}
    assert from_json(json.dumps(doc)) == list(found.values())          # and the bare list of earlier files
    assert from_json(json.dumps(records)) == list(found.values())


def test_coverage_markdown_has_one_row_per_item(checks):
    md = coverage_markdown(list(checks))
    lines = [ln for ln in md.splitlines() if ln.startswith("| ") and not ln.startswith(("| item", "| ---"))]
    assert len(lines) == len(COVERAGE)
    assert "| eq. (17) | `corollary1.eq17` |  |" in md


def test_the_new_verdicts_are_the_same_without_gmpy2(found):
    """gmpy2 (the ``fast`` extra) only speeds up the exact rationals: without it, Fraction gives the same verdicts."""
    import subprocess
    import sys

    child = ("import sys; sys.modules['gmpy2'] = None\n"
             "from proofs_check.audit import all_checks\nfrom proofs_check.registry import run_check\n"
             f"ids = {list(NEW)!r}\n"
             "checks = {c.id: c for c in all_checks()[0]}\n"
             "print('|'.join(run_check(checks[i]).headline for i in ids))")
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, check=True).stdout
    assert out.strip().split("|") == [found[i].headline for i in NEW]


def test_the_readme_shows_the_coverage_table_as_generated(checks):
    """The README's coverage table is the generated one, row for row (regenerate it when it fails)."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert coverage_markdown(list(checks)) in readme


def test_the_markdown_report_ends_with_the_coverage_table(checks):
    from proofs_check.report import to_markdown

    found = [run_check(checks[fid]) for fid in NEW]
    md = to_markdown(found)
    assert md.rstrip("\n").endswith(coverage_markdown([f.id for f in found]).rstrip("\n"))
    assert "| eq. (17) | `corollary1.eq17` |  |" in md
