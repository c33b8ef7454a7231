r"""Exact moments of every estimator along the training paths (θ kept in the run files).

At a policy :math:`\theta`, ``estimator.moments(mdp, policy)`` gives the exact mean, second moment
and expected transitions :math:`\mathbb{E}[\ell]` of one trajectory's estimate, so

.. math::
    \mathrm{Var}\cdot\mathbb{E}[\ell] = (\mathbb{E}\|g\|^2 - \|\mathbb{E}g\|^2)\,\mathbb{E}[\ell],
    \qquad
    \mathrm{MSE}\cdot\mathbb{E}[\ell] = \mathbb{E}\|g - \nabla J\|^2\,\mathbb{E}[\ell]

are exact at any iterate (equal for the unbiased estimators; the MSE adds GPOMDP's squared bias).
The *path policies* of an instance are the kept iterates :math:`\theta^{(k)}`, k a multiple of
:data:`PATH_EVERY` (and the last), of the first :data:`PATH_RUNS` runs of *every* estimator; at
each, every estimator's criteria are computed, so the estimators are compared at the same
policies -- the policies training actually visits, not only :math:`\theta^{(0)}`. Cost: at
K = 75, 5 iterates after θ0 x 2 runs x 8 sources = 80 policies per instance (and θ0),
8 exact moments each (about 0.3 s per policy on the largest suite MDP, CliffWalking).

The ranking along the path orders the estimators by the geometric mean of
:math:`\mathrm{MSE}\cdot\mathbb{E}[\ell]` over the path policies after θ0. Two statements are
checked pairwise by :math:`\mathrm{Var}\cdot\mathbb{E}[\ell]` at θ0 and at every path policy
(:data:`PAIRS`): Remark 10 ("Q-PGT has lower sample complexity than RPG, independent of γ") and
Section 5's "0.5-UGPOMDP outperforms UGPOMDP" (which it says validates § 4.2). These are exact
values, not samples: a statement *holds everywhere* (at every policy), *fails everywhere*, or
*depends on θ*, per instance.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PATH_RUNS", "PATH_EVERY", "PAIRS", "exact_criteria", "collect_thetas", "path_table",
           "pair_verdict", "pair_findings"]

#: Runs of each estimator whose iterates are path policies.
PATH_RUNS = 2
#: Path policies at iterates k = 0, 15, 30, ... and the last (among the kept ones).
PATH_EVERY = 15
#: ``(name, statement, source, a, b)``: "a has lower Var·E[ℓ] than b".
PAIRS = (
    ("remark10.qpgt_below_rpg", "Q-PGT has lower sample complexity than RPG, independent of γ",
     "Remark 10", "qpgt", "rpg"),
    ("sec5.alpha05_below_ugpomdp", "0.5-UGPOMDP outperforms UGPOMDP (validating § 4.2, Fig. 2)",
     "Section 5, Fig. 3", "alpha_ugpomdp_0.5", "ugpomdp"),
)
HOLDS_EVERYWHERE, FAILS_EVERYWHERE, DEPENDS = "holds everywhere", "fails everywhere", "depends on θ"


def exact_criteria(cfg, mdp, gamma: float, theta) -> dict:
    r"""Exact Var, MSE, :math:`\mathbb{E}[\ell]` and the products of estimator ``cfg`` at ``theta``."""
    from tabular_mdps import PolicyEvaluation, SoftmaxPolicy

    pol = SoftmaxPolicy(np.asarray(theta, dtype=np.float64))
    m = cfg.make(gamma).moments(mdp, pol)
    G = PolicyEvaluation(mdp, pol).gradient
    mean, sm, L = np.asarray(m.mean), float(m.second_moment), float(m.expected_length)
    var = max(sm - float(mean @ mean), 0.0)
    mse = max(sm - 2.0 * float(mean @ G) + float(G @ G), 0.0)
    return {"var": var, "mse": mse, "expected_length": L, "var_x_length": var * L,
            "mse_x_length": mse * L}


def collect_thetas(tasks, results) -> dict:
    """``{instance: {label: (theta_iterations (n,), thetas (R, n, S, A))}}`` of the runs."""
    out: dict = {}
    for t in tasks:
        out.setdefault(t.instance, {}).setdefault(t.label, {})[t.run] = results[
            (t.instance, t.label, t.run)]
    return {k: {lab: (rs[0][2], np.stack([rs[i][3] for i in sorted(rs)])) for lab, rs in v.items()}
            for k, v in out.items()}


def _path_policies(thetas: dict, labels) -> list[tuple]:
    """``(source label, run, k, theta)`` of the path policies after θ0."""
    out = []
    for src in labels:
        its, th = thetas[src]
        for j, k in enumerate(its):
            if k == 0 or not (k % PATH_EVERY == 0 or k == its[-1]):
                continue
            out += [(src, r, int(k), th[r, j]) for r in range(min(PATH_RUNS, th.shape[0]))]
    return out


def pair_verdict(ratios) -> str:
    """:data:`HOLDS_EVERYWHERE` if every ratio a/b < 1, :data:`FAILS_EVERYWHERE` if none is."""
    below = np.asarray(ratios) < 1.0
    return HOLDS_EVERYWHERE if below.all() else FAILS_EVERYWHERE if not below.any() else DEPENDS


def path_table(inst, thetas: dict, protocol) -> dict:
    """The exact criteria at θ0 and at the path policies of one instance (see module docstring)."""
    labels = [lab for lab in protocol.labels() if lab in thetas]
    cfgs = {lab: protocol.config(lab) for lab in labels}
    at0 = {lab: exact_criteria(cfgs[lab], inst.mdp, inst.gamma, inst.theta0) for lab in labels}
    pols = _path_policies(thetas, labels)
    crit = [{lab: exact_criteria(cfgs[lab], inst.mdp, inst.gamma, th) for lab in labels}
            for _, _, _, th in pols]
    geo = {lab: float(np.exp(np.mean([np.log(max(c[lab]["mse_x_length"], 1e-300)) for c in crit])))
           for lab in labels} if crit else {}
    pairs = {}
    for name, _, _, a, b in PAIRS:
        if a in labels and b in labels:
            r0 = at0[a]["var_x_length"] / at0[b]["var_x_length"]
            # a policy deterministic to float64 (saturated softmax: every score is 0) gives
            # every estimator variance 0: no ratio, the comparison is void there (counted)
            rs = [c[a]["var_x_length"] / c[b]["var_x_length"] for c in crit
                  if c[b]["var_x_length"] > 0]
            pairs[name] = {"ratio_theta0": r0, "ratios_path": rs, "n_path": len(rs),
                           "n_path_zero_variance": len(crit) - len(rs),
                           "share_below_1": float(np.mean(np.array(rs) < 1.0)) if rs else None,
                           "min": float(min(rs, default=r0)), "max": float(max(rs, default=r0)),
                           "verdict_theta0": pair_verdict([r0]),
                           "verdict": pair_verdict([r0] + rs)}
    return {"instance": inst.key, "mdp": inst.name, "gamma": inst.gamma, "theta0": at0,
            "path_policies": [{"source": s, "run": r, "k": k, "criteria": c}
                              for (s, r, k, _), c in zip(pols, crit)],
            "geomean_mse_x_length": geo,
            "order_path": sorted(geo, key=lambda k: (geo[k], k)), "pairs": pairs}


def pair_findings(paths: list[dict]) -> list[dict]:
    """Per statement of :data:`PAIRS`: the verdict on every instance and overall."""
    out = []
    for name, statement, source, a, b in PAIRS:
        per = {p["instance"]: p["pairs"][name] for p in paths if name in p["pairs"]}
        verdicts = {k: v["verdict"] for k, v in per.items()}
        counts = {w: sum(v == w for v in verdicts.values())
                  for w in (HOLDS_EVERYWHERE, FAILS_EVERYWHERE, DEPENDS)}
        overall = ("not checkable" if not verdicts else
                   f"{w} on every instance" if (w := next((w for w, n in counts.items()
                                                           if n == len(verdicts)), None))
                   else "; ".join(f"{w} on {n} of {len(verdicts)}" for w, n in counts.items() if n))
        out.append({"name": name, "statement": statement, "source": source, "a": a, "b": b,
                    "criterion": "exact Var·E[ℓ] at θ0 and at every path policy",
                    "overall": overall, "counts": counts, "instances": verdicts,
                    "ratio_theta0": {k: v["ratio_theta0"] for k, v in per.items()},
                    "ratio_range": {k: [v["min"], v["max"]] for k, v in per.items()},
                    "share_below_1": {k: v["share_below_1"] for k, v in per.items()}})
    return out
