"""Markdown of the experiments: protocol, findings with effect sizes, the three-way ranking table."""

from __future__ import annotations

import math

from .claims import LEARNING_FLOOR
from .verdicts import NOT_SIGNIFICANT, SUMMARY_WORDS, display

__all__ = ["SHORT", "findings_table", "quotation", "ranking_table", "path_findings_table", "step_table",
           "design_table", "render_markdown",
           "summary_rows"]

#: Short estimator names of the ranking table.
SHORT = {"gpomdp_H": "G(H)", "gpomdp_2H": "G(2H)", "ugpomdp": "U", "alpha_ugpomdp_0.25": "U.25",
         "alpha_ugpomdp_0.5": "U.5", "alpha_ugpomdp_0.75": "U.75", "qpgt": "Q", "rpg": "RPG"}


def _f(x, spec=".3f") -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    return "–" if math.isnan(x) else format(x, spec)


def findings_table(findings) -> str:
    """One line per claim and reading: verdict overall and per instance."""
    lines = ["| claim | reading | source | overall | per instance |", "|---|---|---|---|---|"]
    for f in findings:
        d = f.to_dict() if hasattr(f, "to_dict") else f
        inst = d["numbers"].get("instances", {})
        per = ", ".join(f"{k}: {display(v)}" for k, v in inst.items()) or "–"
        lines.append(f"| {d['inputs']['statement']} | {d['inputs'].get('reading', '–')} "
                     f"| {d['inputs']['source']} | **{display(d['verdict'])}** | {per} |")
    return "\n".join(lines)


def quotation(d: dict) -> list[str]:
    """The paper's sentences a finding formalises (a Markdown quote) and what is not tested."""
    inp = d["inputs"]
    lines = [f"> {q}" for q in inp.get("quote", [])]
    lines += [""] if lines else []
    lines.append(f"Formalised as: {inp['statement']}; read {inp.get('reading', '–')}.")
    if "margin" in inp:
        lines += ["", f"Margin: {inp['margin']:g} of normalised area (A may trail B by less); a "
                      f"comparison whose reference B has a mean normalised area below "
                      f"{inp['learning_floor']:g} is not checkable (B learned too little for "
                      "'competitive' to mean anything)."]
    if inp.get("note"):
        lines += ["", f"Scope (what the formalisation leaves out, and why): {inp['note']}"]
    return lines


def _p_cells(r) -> str:
    """``p for | p against`` (Holm-adjusted), the one that decided in bold."""
    cells = {"for": _f(r["p_holm"], ".3g"), "against": _f(r["p_holm_against"], ".3g")}
    cells[r["decided_by"]] = f"**{cells[r['decided_by']]}**"
    return f"{cells['for']} | {cells['against']}"


def _comparison_table(d, underpowered=frozenset()) -> str:
    """One claim's comparisons; a *no significant difference* of a margin test on an instance of
    ``underpowered`` (the *Power by instance* table's **no**) says so."""
    per_transition = d["inputs"].get("reading") == "per transition"
    margin = d["inputs"].get("kind") in ("noninferiority", "equivalence")
    head = ("| instance | A vs B | mean A | mean B | mean diff [95 % CI] | rank-biserial | "
            "detectable shift | " + ("budget B | " if per_transition else "")
            + "p for (Holm) | p against (Holm) | verdict |")
    lines = [head, "|" + "---|" * head.count(" | ") + "---|"]
    for r in d["rows"]:
        ab = f"{SHORT.get(r['a'], r['a'])} vs {SHORT.get(r['b'], r['b'])}"
        if not r.get("checkable", True):
            why = f" ({r['reason']})" if r.get("reason") else ""
            dashes = " – |" * (4 if per_transition else 3)
            lines.append(f"| {r['instance']} | {ab} | – | {_f(r.get('mean_b', 'nan'))} | – | – |"
                         f"{dashes} {display(r['verdict'])}{why} |")
            continue
        B = f"{r['budget']:.0f} | " if per_transition else ""
        weak = (" (underpowered at this spread)" if margin and r["instance"] in underpowered
                and r["verdict"] == NOT_SIGNIFICANT else "")
        lines.append(f"| {r['instance']} | {ab} | {_f(r['mean_a'])} | {_f(r['mean_b'])} "
                     f"| {_f(r['mean_diff'])} [{_f(r['ci95_low'])}, {_f(r['ci95_high'])}] "
                     f"| {_f(r['rank_biserial'], '.2f')} | {_f(r.get('detectable_shift'), '.3f')} "
                     f"| {B}{_p_cells(r)} | {display(r['verdict'])}{weak} |")
    return "\n".join(lines)


_P_LEGEND = ("*p for* tests the claim, *p against* its opposite (for superiority each is the "
             "one-sided Mann-Whitney p doubled; for non-inferiority the Welch t-test of "
             "difference > −margin and of difference < −margin), each Holm-adjusted over the "
             "family; the one in bold decided the verdict (for *no significant difference*: the "
             "smaller, which did not reach the level).")


def ranking_table(tables) -> str:
    """The three-way comparison: orders (best first) and Kendall τ per instance, the exact
    moments at θ0 and (when computed) along the training paths."""
    lines = ["| MDP | γ | by bound ν·E[H] | by exact E‖g−∇J‖²·E[ℓ] at θ0 | along the path "
             "| by training | τ(bound, train) | τ(θ0 moments, train) | τ(path moments, train) "
             "| τ(bound, θ0 moments) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for t in tables:
        o = {k: " > ".join(SHORT.get(x, x) for x in t.get(k, ["–"]))
             for k in ("order_bound", "order_moments", "order_path", "order_training")}
        tp = t.get("tau_path_training", {}).get("tau", float("nan"))
        lines.append(f"| {t['mdp']} | {t['gamma']:g} | {o['order_bound']} | {o['order_moments']} "
                     f"| {o['order_path']} | {o['order_training']} "
                     f"| {_f(t['tau_bound_training']['tau'], '.2f')} "
                     f"| {_f(t['tau_moments_training']['tau'], '.2f')} | {_f(tp, '.2f')} "
                     f"| {_f(t['tau_bound_moments']['tau'], '.2f')} |")
    return "\n".join(lines)


def path_findings_table(path_findings) -> str:
    """The exact-moment findings (:func:`~.path_moments.pair_findings`), one row per instance."""
    lines = ["| statement | source | instance | Var·E[ℓ] ratio at θ0 | ratio range on the path "
             "| share of path policies below 1 | verdict |", "|---|---|---|---|---|---|---|"]
    for f in path_findings:
        for k, v in f["instances"].items():
            lo, hi = f["ratio_range"][k]
            lines.append(f"| {f['statement']} | {f['source']} | {k} | {_f(f['ratio_theta0'][k])} "
                         f"| {_f(lo)}–{_f(hi)} | {_f(f['share_below_1'][k], '.2f')} | {v} |")
    overall = "; ".join(f"{f['source']}: **{f['overall']}**" for f in path_findings)
    return "\n".join(lines) + f"\n\nOverall: {overall}."


def _step_text(p: dict) -> str:
    """The step-size rule in one sentence (``p``: the protocol's dict)."""
    if p.get("step_rule", "shared") == "shared":
        return (f"One step size per instance shared by all estimators: η = "
                f"{p['step_factor']:g}/‖∇²J(θ0)‖₂.")
    if p["step_rule"] == "nu":
        return (f"Each estimator has a step of its own (rule *nu*, Corollary 3's η ∝ 1/ν): "
                f"η = {p['step_factor']:g}·ν_min/ν_e/‖∇²J(θ0)‖₂ with ν of eq. (29), "
                f"{p['step_factor']:g}/‖∇²J(θ0)‖₂ for GPOMDP (no ν); see *Step sizes*.")
    if p.get("optimizer", "sgd") == "adam":
        grid = ", ".join(f"{c:g}" for c in p["adam_grid"])
        return ("Each estimator is trained with Adam (`upg_theory.experiments.optimizers`), its "
                f"learning rate of its own: the best of ({grid}) by the mean per-iteration area of "
                f"{p['tuning_runs']} tuning runs per grid point, on seeds disjoint from the "
                "evaluation runs (ties: the smaller rate; a best rate at an end of the grid extends "
                "it); the chosen rate of every estimator is in *Step sizes*.")
    grid = ", ".join(f"{c:g}" for c in p["step_grid"])
    return (f"Each estimator has a step of its own (rule *tuned*, `upg_theory.experiments.stepsize`): "
            f"η = c/‖∇²J(θ0)‖₂ with c the best of ({grid}) by the mean per-iteration area of "
            f"{p['tuning_runs']} tuning runs per grid point, on seeds disjoint from the evaluation "
            "runs (ties: the smaller step); the chosen c of every estimator is in *Step sizes*.")


def step_table(meta: dict) -> str:
    """The chosen factor c (η = c/‖∇²J(θ0)‖₂) of every estimator and instance."""
    insts = meta["instances"]
    labels = list(meta["protocol"]["estimators"])
    lines = ["| instance | rule | " + " | ".join(SHORT.get(x, x) for x in labels) + " |",
             "|---|---|" + "---|" * len(labels)]
    for key, d in insts.items():
        steps = d.get("steps", {})
        cells = [_step_cell(steps[lab]) if lab in steps else "–" for lab in labels]
        lines.append(f"| {key} | {d.get('step_rule', 'shared')} | " + " | ".join(cells) + " |")
    if meta["protocol"].get("optimizer", "sgd") == "adam":
        head = "Chosen Adam learning rate of every estimator"
    else:
        head = "Chosen c and, in brackets, η = c/‖∇²J(θ0)‖₂"
    return (f"{head}; * marks a choice still at an end of the points tried after the grid was "
            "extended (a better step may lie outside them).\n\n" + "\n".join(lines))


def _step_cell(step: dict) -> str:
    """``c* (η)``: the chosen factor, * when the tuning left it at an end (``at_edge``)."""
    mark = "*" if step.get("at_edge") else ""
    if step.get("eta") is None or step["eta"] == step["factor"]:
        return f"{step['factor']:.3g}{mark}"
    return f"{step['factor']:.3g}{mark} ({step['eta']:.3g})"


def _disagreements(tables) -> list[str]:
    out = []
    for t in tables:
        disc = t["tau_moments_training"]["discordant"]
        if disc:
            pairs = ", ".join(f"{SHORT.get(a, a)}/{SHORT.get(b, b)}" for a, b in disc)
            out.append(f"- {t['instance']}: exact-moment order and training disagree on {pairs}")
    return out


def _design_text(meta: dict, p: dict) -> str:
    """The power design sentence (see :mod:`upg_theory.experiments.power`)."""
    d = meta.get("design")
    if not d:
        return ""
    text = (f"The {p['runs']} runs are chosen so that every claim family is decided (each of its m "
            f"comparisons declared) with probability ≥ {d['power']:g} when each has a true shift of "
            f"{d.get('standardised_effect', 1.0):g} per-run SD of the normalised area; the rank "
            "test's power depends only on that ratio, so this holds on every instance, and the "
            "*Power by instance* table below says what it is in area units, from the tuning runs' "
            "spread, before any evaluation run. The column *detectable shift* gives the shift each "
            "family could decide at the spread of its evaluation runs.")
    for note in d.get("notes", []):
        text += f" {note}."
    return text


def design_table(meta: dict) -> str:
    """The *Power by instance* table: the design read at each instance's pilot SD
    (:func:`upg_theory.experiments.power.instance_power`); "" when nothing was tuned."""
    rows = (meta.get("design") or {}).get("by_instance") or {}
    if not rows:
        return ""
    kinds = sorted({k for r in rows.values() for k in r["margin"]})
    head = ("| instance | pilot SD | shift decided (superiority) | runs to decide 0.05 | "
            + "".join(f"power of one {k} test (family of {next(iter(rows.values()))['margin'][k]['m']}) | "
                      for k in kinds) + "margin tests powered |")
    out = [head, "|" + "---|" * (5 + len(kinds))]
    for key, r in rows.items():
        cells = "".join(f"{r['margin'][k]['power']:.2f} | " for k in kinds)
        out.append(f"| {key} | {r['pilot_sd']:.3f} | {r['superiority_shift']:.3f} | "
                   f"{r.get('runs_for_margin_shift', '–')} | {cells}"
                   f"{'yes' if r['margin_powered'] else '**no**'} |")
    return "\n".join(out)


_DESIGN_LEGEND = (
    "Pilot SD: the SD of the normalised area of the tuning runs at each estimator's chosen step "
    "(seeds disjoint from the evaluation seeds), pooled over the estimators. Shift decided: the "
    "shift in normalised area that the largest superiority family decides with probability 0.8 "
    "at that SD (about one SD); runs to decide 0.05: the runs per estimator that family would "
    "need for a shift of 0.05 of area at that SD. The margin tests ('competitive', 'not worse') have a fixed margin "
    "in area units: their power at equal estimators depends on the SD, and where a family's "
    "union bound 1 − m(1 − power) is below 0.8 (*no*), a *no significant difference* of those "
    "tests on that instance is a lack of power, not evidence (marked *underpowered at this "
    "spread* in the comparison tables).")


def render_markdown(meta: dict, instances, findings, tables, figures, path_findings=None) -> str:
    """``EXPERIMENTS.md`` (``path_findings``: :func:`~.path_moments.pair_findings`)."""
    p = meta["protocol"]
    lines = [
        "# Training experiments with exact J", "",
        f"Command: `{meta['command']}` (seed {meta['seed']}). PG, eq. (10), on tabular softmax "
        f"policies from uniform logits; K = {p['iterations']} iterations, batches of m = "
        f"{p['batch_size']} trajectories, {p['runs']} runs per estimator (independent streams per "
        f"estimator). {_step_text(p)} J of every iterate is exact (linear solves).", "",
        "Every claim quotes the paper's sentence and is tested in one reading: per iteration "
        "(area under the normalised exact-J curve (J − J0)/(J* − J0) over the iterations) or per "
        "sampled transition (the same area over the first B transitions, B the smallest total "
        "any run of the compared estimators reaches, stated per comparison); a sentence about "
        "sample complexity or sample efficiency is tested in both, each with its own verdict. "
        "Two-sample tests of the independent runs (exact Mann-Whitney; Welch t for "
        "non-inferiority), Holm's correction over each claim's whole family for each direction at "
        f"family-wise level {p['alpha_fw']}; 'competitive' and 'not worse' are non-inferiority "
        f"at the margin {p['margin']} of normalised area; a non-inferiority "
        f"comparison whose reference estimator's mean normalised area is below {LEARNING_FLOOR:g} "
        "(twice the margin: it learned too little) is not checkable. " + _design_text(meta, p) + " Verdicts: *holds* (significant in the claimed "
        "direction), *refuted* (significant in the opposite direction), *no significant "
        "difference* (neither, at that level — not a refutation), *not checkable*.", "",
        "## Instances", "", "| instance | description | J0 | J* | η | ‖∇²J(θ0)‖ |", "|---|---|---|---|---|---|"]
    for i in instances:
        lines.append(f"| {i.key} | {i.description} | {i.J0:.4g} | {i.J_star:.4g} | {i.eta:.3g} "
                     f"| {i.smoothness0:.3g} |")
    lines += ["", "## Step sizes", "", step_table(meta), ""]
    dt = design_table(meta)
    if dt:
        lines += ["## Power by instance", "", _DESIGN_LEGEND, "", dt, ""]
    weak = frozenset(k for k, r in ((meta.get("design") or {}).get("by_instance") or {}).items()
                     if not r["margin_powered"])
    lines += ["## Findings", "", findings_table(findings), ""]
    for f in findings:
        d = f.to_dict()
        lines += [f"### {d['name']}: {display(d['verdict'])}", "", *quotation(d), "",
                  d["detail"], "", f"Statistic: {d['inputs'].get('statistic', '–')}.", "",
                  f"Test: {d['inputs'].get('test', '')}.", ""]
        if d["name"].startswith("sec4.2"):
            continue
        lines += [_P_LEGEND, "", _comparison_table(d, weak), ""]
    lines += ["## Three-way comparison: bound vs exact moments vs training", "",
              "Orders best first. Bound: ν of eq. (29) as printed × E[H] of Lemmas 1-2 (unbiased "
              "estimators only). Moments: exact E‖g − ∇J‖²·E[ℓ] of one trajectory at θ0 (includes "
              "GPOMDP's squared bias). Training: mean per-interaction area at the budget of the "
              "cheapest estimator. τ is Kendall's tau-b on the estimators both orders contain.", "",
              ranking_table(tables), ""]
    dis = _disagreements(tables)
    if dis:
        lines += ["Where the exact moments and training disagree:", ""] + dis + [""]
    if path_findings:
        lines += ["## Exact moments along the path", "",
                  "Path policies: the kept iterates θ(k), k = 0, 15, 30, ... and the last, of the "
                  "first 2 runs of every estimator (`path_moments.json`); at each, every "
                  "estimator's exact Var·E[ℓ] and E‖g − ∇J‖²·E[ℓ]. 'Along the path' in the table "
                  "above orders by the geometric mean of E‖g − ∇J‖²·E[ℓ] over the path policies "
                  "after θ0. Below, the ratio a/b of exact Var·E[ℓ] (a better where < 1): "
                  "exact values, so a statement holds everywhere, fails everywhere or depends on θ.",
                  "", path_findings_table(path_findings), ""]
    if figures:
        lines += ["## Figures", ""] + [f"- [{f}](figures/{f})" for f in figures] + [""]
    return "\n".join(lines)


def summary_rows(findings) -> list[dict]:
    """Rows in the shape of :func:`upg_theory.verify.report.summarise` (one per finding)."""
    out = []
    for f in findings:
        d = f.to_dict() if hasattr(f, "to_dict") else f
        inst = d["numbers"].get("instances", {})
        reading = d["inputs"].get("reading")
        out.append({"id": f"experiments.{d['name']}",
                    "claim": d["inputs"]["statement"] + (f" ({reading})" if reading else ""),
                    "source": d["inputs"]["source"],
                    "verdict": SUMMARY_WORDS.get(d["verdict"], d["verdict"]),
                    "numbers": "; ".join(f"{k}: {display(v)}" for k, v in inst.items()) or d["detail"],
                    "consistent": True})
    return out
