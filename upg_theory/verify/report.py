"""Turn the case results of ``verify`` into claim verdicts, ``REPORT.md`` and a terminal table.

:func:`summarise` produces one row per claim of the paper: the claim, where the paper makes it,
the verdict and the numbers behind it. Verdicts: ``confirmed`` (the claim holds on every instance
checked), ``refuted`` (an instance or a printed step contradicts it; see the numbers),
``partly`` (holds with a caveat the numbers state), ``n/a`` (the instances run cannot test it,
e.g. every gradient is zero), and ``INCONSISTENT`` — the toolkit's own exact
and Monte Carlo answers disagree beyond the stated error rate, which makes ``verify`` exit 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["summarise", "inconsistent", "render_markdown", "render_terminal", "proof_findings"]

CONFIRMED, REFUTED, PARTLY, INCONSISTENT = "confirmed", "refuted", "partly", "INCONSISTENT"
#: The claim cannot be tested on the instances run (e.g. every gradient is zero).
NOT_APPLICABLE = "n/a"

#: Relative error below which an exact mean counts as equal to grad J. The exact moments come from
#: linear solves with condition number ~ 1/(1-gamma) <= 100 on the suite; 1e-8 leaves 6 orders of
#: magnitude over rounding and is 7 orders below any truncation bias in the suite.
UNBIASED_RTOL = 1e-8


def _num(x) -> float:
    """A JSON number back to float (non-finite values are stored as strings)."""
    return float(x)


def _by_kind(results: dict, kind: str) -> dict:
    return {k: v for k, v in results.items() if k.split(".", 1)[0] == kind}


def _row(cid, claim, source, verdict, numbers, consistency=True):
    return {"id": cid, "claim": claim, "source": source, "verdict": verdict, "numbers": numbers,
            "consistent": bool(consistency)}


def _estimator_rows(results: dict) -> list[dict]:
    est = _by_kind(results, "estimator")
    groups: dict[str, list] = {}
    for r in est.values():
        groups.setdefault(r["label"], []).append(r)
    rows = []
    sources = {"ugpomdp": "Lemma 1, eq. (11), Alg. 2", "alpha_ugpomdp": "Lemma 2, eq. (12), Alg. 6",
               "qpgt": "eq. (9), Alg. 4", "alpha_qpgt": "Lemma 2, eq. (13), Alg. 7",
               "rpg": "Lemma 2 (alpha = 1/2), Alg. 7", "gpomdp": "eq. (7)", "reinforce": "eq. (6)",
               "pgt": "eq. (8)"}
    for label, rs in groups.items():
        name = rs[0]["estimator"]
        worst_rel = max(r["exact"]["bias_rel"] for r in rs)
        rejected = [r for r in rs if r["test"]["verdict"] == "reject"]
        shaky = [r for r in rs if r["test"]["verdict"] == "inconclusive"]
        zs = [_num(r["test"]["max_abs_z"]) for r in rs]
        max_z = max((z for z in zs if z == z), default=float("nan"))  # z == z drops nan
        crit = min(_num(r["test"]["critical_z"]) for r in rs)
        consistent = not rejected
        mc_txt = (f"MC vs exact (mean, E||g||^2, length): max |z| = {max_z:.2f} "
                  f"(critical {crit:.2f}) on {len(rs)} MDPs")
        if rs[0]["unbiased"]:
            verdict = CONFIRMED if worst_rel < UNBIASED_RTOL else REFUTED
            claim = f"{label} is unbiased: E[g] = grad J"
            nums = f"max ||E g - grad J|| / ||grad J|| = {worst_rel:.1e}; {mc_txt}"
        else:
            # "biased in general": one instance with a visible bias confirms it; instances without
            # one (e.g. grad J = 0, or gamma = 0 where H = 1 is exact) cannot refute it
            verdict = CONFIRMED if worst_rel > UNBIASED_RTOL else NOT_APPLICABLE
            claim = f"{label} (fixed H = round(1/(1-gamma))) is biased by truncation"
            nums = (f"||E g - grad J|| / ||grad J|| from {min(r['exact']['bias_rel'] for r in rs):.2e} "
                    f"to {worst_rel:.2e}; {mc_txt}")
        if shaky:
            rare = sum(1 for r in shaky if r["test"].get("untestable"))
            nums += (f"; Monte Carlo inconclusive on {len(shaky)} MDP(s) ("
                     + (f"{rare} with rare events never sampled, " if rare else "")
                     + "heavy tails: the z-test is not trustworthy at this n)")
        if not consistent:
            verdict = INCONSISTENT
            nums += f"; REJECTED on {', '.join(sorted(set(str(r['test']['rejected']) for r in rejected)))}"
        rows.append(_row(f"unbiased.{label}", claim, sources.get(name, ""), verdict, nums, consistent))
        # expected horizon as stated by the lemmas vs the exact number of pairs visited
        gaps = [abs(r["exact"]["expected_length"] - r["stated_expected_horizon"]) for r in rs]
        if name in ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg"):
            worst = max(gaps)
            ratio = max(r["exact"]["expected_length"] / r["stated_expected_horizon"] for r in rs)
            v = CONFIRMED if worst < 1e-9 else PARTLY
            txt = (f"exact E[length] / stated E[H]: up to {ratio:.3f}" if v == PARTLY
                   else f"exact E[length] = stated E[H] to {worst:.1e}")
            if name in ("qpgt", "alpha_qpgt", "rpg"):
                txt += " (Alg. 4/7 visit H1 + H2 - 1 state-action pairs; the lemma counts H2 only)"
            rows.append(_row(f"horizon.{label}", f"{label}: expected trajectory length as stated",
                             "Lemma 1" if name == "ugpomdp" else "Lemmas 1-2", v, txt))
    # PGT == GPOMDP
    g = {r["mdp"]: r for r in est.values() if r["label"] == "gpomdp"}
    p = {r["mdp"]: r for r in est.values() if r["label"] == "pgt"}
    if g and p:
        diffs = [abs(g[m]["exact"]["second_moment"] - p[m]["exact"]["second_moment"])
                 / max(g[m]["exact"]["second_moment"], 1e-300) for m in g if m in p]
        dm = [float(np.max(np.abs(np.asarray(g[m]["exact"]["mean"]) - np.asarray(p[m]["exact"]["mean"]))))
              for m in g if m in p]
        v = CONFIRMED if max(diffs) < 1e-10 and max(dm) < 1e-10 else REFUTED
        rows.append(_row("pgt_equals_gpomdp", "PGT (8) equals GPOMDP (7)", "Section 2.2", v,
                         f"max relative difference of exact E||g||^2 {max(diffs):.1e}, of means {max(dm):.1e}"))
    return rows


def _bound_rows(results: dict) -> list[dict]:
    b = _by_kind(results, "bounds")
    if not b:
        return []
    per: dict[str, dict] = {}
    not_cover = 0
    n_int = 0
    for r in b.values():
        nums = r["numbers"]
        not_cover += nums.get("n_mc_not_covering") or 0
        n_int += nums.get("n_mc_intervals") or 0
        for row in r["rows"]:
            key = row["estimator"] if row["estimator"] not in ("alpha_ugpomdp", "alpha_qpgt") \
                else f"{row['estimator']}"
            cur = per.setdefault(key, {"ratio": -np.inf, "violations": 0, "n": 0})
            cur["n"] += 1
            if row["ratio"] > cur["ratio"]:
                cur.update(ratio=row["ratio"], alpha=row["alpha"], instance=row["instance"], gamma=row["gamma"])
            if row["verdict"] == "violated":
                cur["violations"] += 1
    t = _by_kind(results, "tightness")
    tight = {}
    for r in t.values():
        for row in r.get("rows", []):
            k = row.get("estimator")
            if k is not None and row.get("max_ratio") is not None:
                if k not in tight or row["max_ratio"] > tight[k]["max_ratio"]:
                    tight[k] = row
    rows = []
    for key, cur in per.items():
        ts = tight.get(key)
        worst_search = ts["max_ratio"] if ts else None
        violated = (cur["violations"] > 0
                    or (ts is not None and ts.get("verdict") == "counterexample"))
        nums = (f"max E||g||^2/nu on the suite = {cur['ratio']:.3g} ({cur['n']} configurations)")
        if ts:
            nums += (f"; tightness search: max ratio {worst_search:.6g} on {ts.get('best_instance')}"
                     + (f" (alpha = {ts['alpha']:g})" if ts.get("alpha") is not None else ""))
        rows.append(_row(f"theorem8.nu.{key}", f"E||g||^2 <= nu for {key}", "Theorem 6/8, eq. (29)",
                         REFUTED if violated else CONFIRMED, nums))
    consistent = not_cover == 0
    rows.append(_row("theorem8.mc_intervals", "Monte Carlo E||g||^2 intervals cover the exact value",
                     "(toolkit consistency)", CONFIRMED if consistent else INCONSISTENT,
                     f"{n_int - not_cover} of {n_int} Bonferroni intervals cover", consistent))
    return rows


def _smoothness_rows(results):
    s = _by_kind(results, "smoothness")
    if not s:
        return []
    worst = max(r["numbers"].get("worst_ratio", 0.0) for r in s.values())
    n = sum(r["numbers"].get("n_checked", len(r.get("rows", []))) for r in s.values())
    return [_row("lemma3.smoothness", "||hess J|| <= L = r_max (G^2 + F)/(1-gamma)^2", "Lemma 3",
                 CONFIRMED if worst <= 1.0 else REFUTED, f"worst ||hess J||_2 / L = {worst:.3g} over {n} policies")]


def _convergence_rows(results):
    c = _by_kind(results, "convergence")
    rows = []
    for r in c.values():
        v = r["verdict"]
        per = []
        for row in r.get("rows", []):
            est = row.get("estimator", "?")
            a = row.get("alpha")
            lab = est if a is None else f"{est}({a})"
            est_val = row.get("estimate", row.get("mean"))
            bound = row.get("bound", row.get("rhs"))
            if est_val is not None and bound is not None:
                per.append(f"{lab}: {float(est_val):.3g} <= {float(bound):.3g}")
        verdict = {"holds": CONFIRMED, "violated": REFUTED, "not_applicable": NOT_APPLICABLE}.get(v, PARTLY)
        rows.append(_row("corollary2.eq20", "PG with an unbiased estimator: E||grad J(theta_U)||^2 <= rhs of (20)",
                         "Proposition 1, Corollary 2", verdict, "; ".join(per) or r.get("detail", "")))
    return rows


def _mse_rows(results):
    m = _by_kind(results, "mse_budget")
    if not m:
        return []
    parts, verdicts = [], []
    for r in m.values():
        verdicts.append(r["verdict"])
        parts.append(f"{r['mdp']}: {_mse_brief(r)}")
    v = CONFIRMED if all(x == "holds" for x in verdicts) else PARTLY
    return [_row("mse_budget", "Unbiased estimators beat truncated GPOMDP at a fixed budget of transitions "
                 "(exact MSE = bias^2 + Var E[len]/B)", "Sections 1, 5 (motivation; Fig. 9)", v,
                 " | ".join(parts))]


def _mse_brief(r) -> str:
    rows = r.get("rows") or []
    budgets = sorted({row["budget"] for row in rows if "budget" in row})
    if not budgets:
        return r.get("detail", "")
    out = []
    for B in budgets:
        at = [row for row in rows if row.get("budget") == B]
        best = min(at, key=lambda row: row["mse"])
        gp = [row for row in at if str(row.get("estimator", "")).startswith("gpomdp")]
        bestg = min(gp, key=lambda row: row["mse"]) if gp else None
        txt = f"B={B:.0e}: best {best.get('label', best.get('estimator'))}"
        if bestg is not None:
            txt += f" (best GPOMDP {bestg.get('label', bestg.get('estimator'))})"
        out.append(txt)
    return "; ".join(out)


def proof_findings(results: dict) -> list[dict]:
    """The findings of the proofs case (empty if it did not run)."""
    return results.get("proofs", {}).get("findings", [])


def _proof_rows(results):
    f = proof_findings(results)
    if not f:
        return []
    counts: dict[str, int] = {}
    for x in f:
        counts[x["status"]] = counts.get(x["status"], 0) + 1
    bad = [x for x in f if x["status"] in ("refuted", "verified_after_correction")]
    rows = [_row("proofs.audit", "Every displayed step of the derivations holds as printed",
                 "Lemmas 1-2, 7; Theorem 8; Cor. 3; Remarks 9-10; Sec. 4.2/5",
                 CONFIRMED if not bad else PARTLY,
                 ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))]
    for x in bad:
        rows.append(_row(f"proofs.{x['id']}", _first_sentence(x["source"]), f"proofs_check {x['id']}",
                         REFUTED if x["status"] == "refuted" else "corrected", _first_sentence(x["detail"], 300)))
    return rows


def _first_sentence(text: str, limit: int = 160) -> str:
    t = " ".join(str(text).split())
    return t if len(t) <= limit else t[: limit - 1] + "…"


def summarise(results: dict, mdps=None) -> list[dict]:
    """One row per claim of the paper: ``id, claim, source, verdict, numbers, consistent``."""
    from ..experiments.stage import summary_rows as _experiment_rows

    return (_estimator_rows(results) + _bound_rows(results) + _smoothness_rows(results)
            + _convergence_rows(results) + _mse_rows(results) + _proof_rows(results)
            + _experiment_rows(results))


def inconsistent(summary: list[dict]) -> bool:
    """Whether the toolkit's own exact and Monte Carlo answers disagree anywhere (exit code 1)."""
    return any(not r["consistent"] for r in summary)


def _md_escape(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def render_markdown(doc: dict, out: Path) -> str:
    """``REPORT.md``: summary table first, then sections per check, with the figures embedded."""
    summary = doc["summary"]
    meta = doc["meta"]
    lines = ["# upg-theory verification report", "",
             f"Seed {meta['seed']}{' (quick suite)' if meta['quick'] else ''}; "
             f"upg-theory {meta['versions'].get('upg-theory')}, numpy {meta['versions'].get('numpy')}, "
             f"python {meta['versions'].get('python')}.", "",
             "## Summary: one line per claim of the paper", "",
             "| claim | source | verdict | numbers |", "|---|---|---|---|"]
    for r in summary:
        lines.append(f"| {_md_escape(r['claim'])} | {_md_escape(r['source'])} | **{r['verdict']}** | "
                     f"{_md_escape(r['numbers'])} |")
    lines += ["", "## MDPs of the suite", "", "| name | description | S | A | gamma | r_max |",
              "|---|---|---|---|---|---|"]
    for n, d in meta["mdps"].items():
        lines.append(f"| {n} | {_md_escape(d['description'])} | {d['n_states']} | {d['n_actions']} | "
                     f"{d['gamma']} | {d['r_max']:.3g} |")
    lines += ["", "Each MDP is saved in `mdps/NAME.npz` with its policy logits in `mdps/NAME.theta.npy`.", ""]
    # estimator table
    est = _by_kind(doc["cases"], "estimator")
    if est:
        lines += ["## Exact vs Monte Carlo, per estimator and MDP", "",
                  "| case | ‖E g − ∇J‖/‖∇J‖ | exact E‖g‖² | MC E‖g‖² ± s.e. | exact E[len] | MC mean len | max abs z | verdict |",
                  "|---|---|---|---|---|---|---|---|"]
        for cid, r in est.items():
            e, mc, t = r["exact"], r["mc"], r["test"]
            lines.append(f"| {cid.split('.', 1)[1]} | {e['bias_rel']:.2e} | {e['second_moment']:.5g} | "
                         f"{mc['second_moment']:.5g} ± {mc['second_moment_se']:.2g} | "
                         f"{e['expected_length']:.4g} | {mc['mean_length']:.4g} | {_num(t['max_abs_z']):.2f} | "
                         f"{t['verdict']} |")
        lines += ["", "Each comparison is a Bonferroni family of z-tests at the per-case level shown in "
                  "`results.json`; all cases together have family-wise error rate 1e-3.", ""]
    b = _by_kind(doc["cases"], "bounds")
    if b:
        lines += ["## Second moments against the bound ν of eq. (29)", "",
                  "| MDP | estimator | α | exact E‖g‖² | MC E‖g‖² [interval] | ν | ratio | verdict |",
                  "|---|---|---|---|---|---|---|---|"]
        for cid, r in b.items():
            for row in r["rows"]:
                a = "" if row["alpha"] is None else f"{row['alpha']:g}"
                mc = (f"{row['mc_second_moment']:.5g} [{row['ci_low']:.5g}, {row['ci_high']:.5g}]"
                      if row.get("mc_second_moment") is not None and "ci_low" in row else "—")
                lines.append(f"| {cid.split('.', 1)[1]} | {row['estimator']} | {a} | "
                             f"{row['exact_second_moment']:.5g} | {mc} | {row['nu']:.5g} | "
                             f"{row['ratio']:.3g} | {row['verdict']} |")
        lines.append("")
    for kind, title in (("tightness", "Tightness search (largest E‖g‖²/ν found)"),
                        ("smoothness", "Smoothness (Lemma 3)"),
                        ("convergence", "Convergence of PG (Corollary 2, eq. 20)"),
                        ("mse_budget", "Mean squared error at a fixed budget of transitions")):
        sec = _by_kind(doc["cases"], kind)
        if not sec:
            continue
        lines += [f"## {title}", ""]
        for cid, r in sec.items():
            lines += [f"**{cid}** — verdict `{r['verdict']}`. {_md_escape(r.get('detail', ''))}", ""]
            rows = r.get("rows") or []
            if rows:
                keys = [k for k in rows[0] if not isinstance(rows[0][k], (list, dict))][:9]
                lines += ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
                for row in rows[:40]:
                    lines.append("| " + " | ".join(_fmt_cell(row.get(k)) for k in keys) + " |")
                if len(rows) > 40:
                    lines.append(f"\n({len(rows) - 40} more rows in results.json)")
                lines.append("")
    f = proof_findings(doc["cases"])
    if f:
        lines += ["## Symbolic audit of the derivations (proofs_check)", "",
                  "| id | source | status | method | detail |", "|---|---|---|---|---|"]
        for x in f:
            lines.append(f"| {x['id']} | {_md_escape(x['source'])} | {x['status']} | "
                         f"{_md_escape(x['method'])} | {_md_escape(x['detail'])[:300]} |")
        lines.append("")
    figs = sorted((out / "figures").glob("*.png")) if (out / "figures").exists() else []
    if figs:
        lines += ["## Figures", ""]
        for p in figs:
            lines += [f"### {p.stem}", "", f"![{p.stem}](figures/{p.name})", ""]
    return "\n".join(lines) + "\n"


def _fmt_cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return _md_escape("" if v is None else v)


def render_terminal(summary: list[dict]) -> str:
    """A plain-text summary table for stdout."""
    w = max((len(r["claim"]) for r in summary), default=10)
    w = min(w, 72)
    out = [f"{'claim':<{w}}  verdict"]
    out.append("-" * (w + 14))
    for r in summary:
        c = r["claim"] if len(r["claim"]) <= w else r["claim"][: w - 1] + "…"
        out.append(f"{c:<{w}}  {r['verdict']}")
    return "\n".join(out)
