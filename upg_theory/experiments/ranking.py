r"""Three rankings of the estimators per instance: the bound, the exact moments, training.

* **bound**: :math:`\nu\,\mathbb{E}[H]` -- eq. (29) as printed (:func:`upg_theory.bounds.nu`)
  times the expected horizon of Lemmas 1-2 (:func:`upg_theory.bounds.expected_horizon`), the
  quantity the sample complexity of Corollary 3 is proportional to; the common factor
  :math:`G^2 r_{\max}^2` is dropped. Defined for the unbiased estimators only (GPOMDP has no ν).
* **moments**: :math:`\mathbb{E}\|g - \nabla J\|^2\,\mathbb{E}[\ell]` of one trajectory at the
  initial policy, exactly (``estimator.moments``): the mean squared error of the averaged gradient
  at a fixed budget of transitions, up to the budget -- what governs SGD at a fixed budget.
  It includes the squared bias of GPOMDP.
* **training**: the mean per-interaction area (:func:`~.curves.auc_interactions`) at the budget
  of the cheapest estimator's runs, so that all are compared at the same number of transitions.

Lower criterion = better for the first two, higher area = better for training. Agreement is
Kendall's τ between the predicted and the observed orders (τ = 1: the same order), with the
discordant pairs listed. The finding "the bound's ranking predicts training" is decided by one
exact test over the instances (:func:`pooled_kendall`: the total of discordant pairs under
independent uniformly random orders), whose smallest p-value is :math:`2/(n!)^k` for k instances
of n estimators; Holm over per-instance Kendall tests (smallest p :math:`2/n!` each) would need
τ = 1 on every instance it rejects, and these per-instance verdicts are kept as description.
"""

from __future__ import annotations

import numpy as np

from ..checks.result import CheckResult
from . import curves, paired
from .claims import budget as _budget
from .claims import checkable
from .verdicts import HOLDS, NOT_CHECKABLE, NOT_SIGNIFICANT, REFUTED, combine

__all__ = ["QUOTE", "NOTE", "bound_criterion", "moment_criterion", "training_scores", "kendall",
           "three_way",
           "ranking_finding", "pooled_kendall"]


#: The sentence the ranking finding formalises (verbatim, Section 5).
QUOTE = ("This suggests that our theoretical results for the variance and the sample complexity "
         "analysis well support our empirical results.")
#: Why it has one reading only.
NOTE = ("Per transition only: ν E[H] is the bound on the transitions needed (Corollary 3); per "
        "iteration, at a fixed batch, the bound would be ν alone, which the sentence does not "
        "speak of.")


def bound_criterion(cfg, gamma: float) -> float | None:
    r""":math:`\nu\,\mathbb{E}[H]` with :math:`G^2 = r_{\max} = 1` (None for a biased estimator)."""
    from .. import bounds

    if cfg.name not in ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg"):
        return None
    nu = bounds.nu(cfg.name, gamma, alpha=cfg.alpha)
    eh = bounds.expected_horizon(cfg.name, gamma, alpha=cfg.alpha, convention="lemma")
    return float(nu * eh)


def moment_criterion(cfg, inst) -> dict:
    r"""Exact :math:`\mathbb{E}\|g-\nabla J\|^2`, :math:`\mathbb{E}[\ell]` and their product at θ0."""
    from tabular_mdps import PolicyEvaluation, SoftmaxPolicy

    pol = SoftmaxPolicy(inst.theta0)
    m = cfg.make(inst.gamma).moments(inst.mdp, pol)
    G = PolicyEvaluation(inst.mdp, pol).gradient
    mean = np.asarray(m.mean)
    mse = max(float(m.second_moment - 2.0 * mean @ G + G @ G), 0.0)
    return {"mse": mse, "expected_length": float(m.expected_length),
            "criterion": mse * float(m.expected_length)}


def training_scores(inst, runs: dict, labels) -> tuple[dict, float]:
    """Mean per-interaction area of every label at the common budget (the smallest run total)."""
    budget = _budget(runs, labels)
    out = {}
    for lab in labels:
        Jn = curves.normalise(runs[lab][0], inst.J0, inst.J_star)
        out[lab] = float(np.mean(curves.auc_interactions(Jn, runs[lab][1], budget)))
    return out, budget


def kendall(x: dict, y: dict) -> dict:
    """Kendall's τ (tau-b) between two score maps (higher = better in both) on their common keys."""
    from scipy import stats

    keys = sorted(set(x) & set(y))
    if len(keys) < 3:
        return {"tau": float("nan"), "p": 1.0, "n": len(keys), "discordant": []}
    a = np.array([x[k] for k in keys])
    b = np.array([y[k] for k in keys])
    res = stats.kendalltau(a, b)
    disc = [[keys[i], keys[j]] for i in range(len(keys)) for j in range(i + 1, len(keys))
            if (a[i] - a[j]) * (b[i] - b[j]) < 0]
    tied = sum(1 for i in range(len(keys)) for j in range(i + 1, len(keys))
               if (a[i] - a[j]) * (b[i] - b[j]) == 0)
    tau = float(res.statistic)
    p = float(res.pvalue) if np.isfinite(res.pvalue) else 1.0
    return {"tau": tau if np.isfinite(tau) else float("nan"), "p": p, "n": len(keys),
            "discordant": disc, "tied": tied}


def _mahonian(n: int) -> np.ndarray:
    """P(inversions = k) of a uniformly random permutation of n items, k = 0..n(n-1)/2."""
    counts = np.ones(1)
    for k in range(1, n + 1):
        counts = np.convolve(counts, np.ones(k))
    return counts / counts.sum()


def pooled_kendall(tables: list[dict]) -> dict | None:
    r"""One exact test of "the bound's order predicts training" over every instance.

    The statistic is the total number of discordant pairs :math:`S = \sum_i D_i` (equivalently
    the pair-weighted mean τ); under the null, each instance's training order is a uniformly
    random permutation independent of the others, so :math:`D_i` has the Mahonian distribution
    and :math:`S` their convolution. Two-sided p-value; smallest :math:`2/\prod_i n_i!` (12
    instances of 6 estimators: 1e-34), where Holm over per-instance Kendall tests needs τ = 1.
    None when an order has ties (the null distribution would differ) or nothing is checkable.
    """
    taus = [t["tau_bound_training"] for t in tables]
    if not taus or any(k.get("tied", 0) for k in taus):
        return None
    dist = np.ones(1)
    for k in taus:
        dist = np.convolve(dist, _mahonian(k["n"]))
    S = sum(len(k["discordant"]) for k in taus)
    pairs = sum(k["n"] * (k["n"] - 1) // 2 for k in taus)
    p = min(1.0, 2.0 * min(dist[:S + 1].sum(), dist[S:].sum()))
    return {"discordant": S, "pairs": pairs, "tau": 1.0 - 2.0 * S / pairs, "p": float(p),
            "instances": len(taus)}


def _pooled_verdict(pooled, alpha_fw: float) -> str:
    if pooled is None:
        return NOT_CHECKABLE
    if pooled["p"] > alpha_fw:
        return NOT_SIGNIFICANT
    return HOLDS if pooled["tau"] > 0 else REFUTED


def _order(scores: dict) -> list[str]:
    """Labels from best to worst (higher score first; ties by label)."""
    return sorted(scores, key=lambda k: (-scores[k], k))


def three_way(inst, runs: dict, protocol, path: dict | None = None) -> dict:
    """The three rankings on one instance and their pairwise Kendall τ.

    ``path`` (:func:`~.path_moments.path_table`) adds the order by the exact moments along the
    training paths (``order_path``) and its τ against training (``tau_path_training``).
    """
    labels = [lab for lab in protocol.labels() if lab in runs]
    cfgs = {lab: protocol.config(lab) for lab in labels}
    bound = {lab: bound_criterion(cfgs[lab], inst.gamma) for lab in labels}
    bound = {k: v for k, v in bound.items() if v is not None}
    moments = {lab: moment_criterion(cfgs[lab], inst) for lab in labels}
    train, budget = training_scores(inst, runs, labels)
    # "predicted goodness": minus the criterion, so that higher is better everywhere
    g_bound = {k: -v for k, v in bound.items()}
    g_mom = {k: -v["criterion"] for k, v in moments.items()}
    extra = {}
    if path and path.get("geomean_mse_x_length"):
        g_path = {k: -v for k, v in path["geomean_mse_x_length"].items() if k in train}
        extra = {"order_path": _order(g_path), "tau_path_training": kendall(g_path, train),
                 "tau_moments_path": kendall(g_mom, g_path)}
    return {**extra, "instance": inst.key, "mdp": inst.name, "gamma": inst.gamma, "budget": budget,
            "bound": bound, "moments": moments, "training": train,
            "order_bound": _order(g_bound), "order_moments": _order(g_mom),
            "order_training": _order(train),
            "tau_bound_training": kendall(g_bound, train),
            "tau_moments_training": kendall(g_mom, train),
            "tau_bound_moments": kendall(g_bound, g_mom),
            "checkable": checkable(inst)}


def ranking_finding(tables: list[dict], alpha_fw: float = 0.05) -> CheckResult:
    """Finding "the ranking by ν E[H] (§ 4.2, Fig. 2) predicts the ranking by training"."""
    live = [t for t in tables if t["checkable"] and t["tau_bound_training"]["n"] >= 3]
    adj = paired.holm([t["tau_bound_training"]["p"] for t in live])
    rows, verdicts = [], {}
    for t in tables:
        v = NOT_CHECKABLE
        p_holm = None
        if t in live:
            p_holm = float(adj[live.index(t)])
            tau = t["tau_bound_training"]["tau"]
            v = NOT_SIGNIFICANT if p_holm > alpha_fw else HOLDS if tau > 0 else REFUTED
        verdicts[t["instance"]] = v
        rows.append({"instance": t["instance"], "mdp": t["mdp"], "gamma": t["gamma"],
                     "tau_bound_training": t["tau_bound_training"]["tau"],
                     "p": t["tau_bound_training"]["p"], "p_holm": p_holm,
                     "tau_moments_training": t["tau_moments_training"]["tau"],
                     "tau_bound_moments": t["tau_bound_moments"]["tau"],
                     "order_bound": t["order_bound"], "order_moments": t["order_moments"],
                     "order_training": t["order_training"],
                     "discordant_bound_training": t["tau_bound_training"]["discordant"],
                     "verdict": v})
    pooled = pooled_kendall(live)
    # one exact test over the instances decides the claim; per-instance verdicts (Holm) describe
    overall = combine(verdicts.values()) if pooled is None else _pooled_verdict(pooled, alpha_fw)
    taus_m = [r["tau_moments_training"] for r in rows if np.isfinite(r["tau_moments_training"])]
    taus_b = [r["tau_bound_training"] for r in rows if np.isfinite(r["tau_bound_training"])]
    detail = ("Kendall τ between the order predicted by ν E[H] (unbiased estimators) and the order "
              f"by training: mean {np.mean(taus_b) if taus_b else float('nan'):.2f}; between the "
              "exact E||g - ∇J||² E[ℓ] order (all estimators) and training: mean "
              f"{np.mean(taus_m) if taus_m else float('nan'):.2f}."
              + ("" if pooled is None else
                 f" Pooled over {pooled['instances']} instance(s): {pooled['discordant']} of "
                 f"{pooled['pairs']} pairs discordant (τ = {pooled['tau']:.2f}), exact p = "
                 f"{pooled['p']:.3g}."))
    return CheckResult(
        name="sec4.2.bound_ranking_predicts_training",
        inputs={"statement": "The sample complexity analysis (ν E[H], § 4.2 and Fig. 2) predicts "
                             "which estimator trains best",
                "source": "Section 5 ('validates the sample complexity analysis in § 4.2 and Fig. 2')",
                "reading": "per transition",
                "quote": [QUOTE],
                "note": NOTE,
                "test": "exact two-sided test of the discordant pairs of the bound's and the "
                        "training order summed over the instances (Mahonian null, independent "
                        "instances); per instance: exact Kendall τ tests, Holm",
                "alpha_fw": alpha_fw},
        numbers={"instances": verdicts, "pooled": pooled,
                 "mean_tau_bound_training": float(np.mean(taus_b)) if taus_b else None,
                 "mean_tau_moments_training": float(np.mean(taus_m)) if taus_m else None},
        verdict=overall, detail=detail, rows=tuple(rows))
