"""Turn the case results of ``verify`` into claim verdicts, ``REPORT.md`` and a terminal table.

:func:`summarise` produces one row per claim of the paper: the claim, where the paper makes it,
the verdict and the numbers behind it, in the graded vocabulary of :mod:`upg_theory.verdicts`
(``holds`` on every instance checked, ``holds_loosely`` with the caveat the numbers state,
``misprint``, ``inconsistent``, ``refuted``, ``not_checkable`` when the instances run cannot test
it, e.g. every gradient is zero), plus ``toolkit_error``: the toolkit's own exact and Monte Carlo
answers disagree beyond the stated error rate, which makes ``verify`` exit 1.

:func:`render_markdown` writes, in this order: the summary, the legend of every verdict word
(:func:`_legend_section`, from :data:`VERDICT_LEGEND`), the Monte Carlo sample sizes, the MDPs,
one section per check, the symbolic audit and the figures with captions naming the MDP, policy
and gamma they were drawn from. Every table explains each "—" it shows right below it; a table
longer than :data:`MAX_TABLE_ROWS` is summarised and the full table stays in ``results.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .. import verdicts as _v
from ..checks.result import MC_DISAGREES, MC_DISAGREES_TEXT, claim_verdict, measurement_verdict

__all__ = ["summarise", "mc_disagrees", "inconsistent", "render_markdown", "render_terminal", "proof_findings",
           "VERDICT_LEGEND", "MAX_TABLE_ROWS"]

# claim verdicts in the graded vocabulary of upg_theory.verdicts (its legend heads the legend section)
CONFIRMED, REFUTED, PARTLY, TOOLKIT_ERROR = _v.HOLDS, _v.REFUTED, _v.HOLDS_LOOSELY, _v.TOOLKIT_ERROR
#: The claim cannot be tested on the instances run (e.g. every gradient is zero).
NOT_APPLICABLE = _v.NOT_CHECKABLE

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


_ESTIMATOR_SOURCES = {"ugpomdp": "Lemma 1, eq. (11), Alg. 2", "alpha_ugpomdp": "Lemma 2, eq. (12), Alg. 6",
                      "qpgt": "eq. (9), Alg. 4", "alpha_qpgt": "Lemma 2, eq. (13), Alg. 7",
                      "rpg": "Lemma 2 (alpha = 1/2), Alg. 7", "gpomdp": "eq. (7)", "reinforce": "eq. (6)",
                      "pgt": "eq. (8)"}


def _estimator_rows(results: dict) -> list[dict]:
    est = _by_kind(results, "estimator")
    groups: dict[str, list] = {}
    for r in est.values():
        groups.setdefault(r["label"], []).append(r)
    rows = []
    for label, rs in groups.items():
        rows.append(_unbiased_row(label, rs))
        if rs[0]["estimator"] in ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg"):
            rows.append(_horizon_row(label, rs))
    pgt = _pgt_row(est)
    return rows + ([pgt] if pgt else [])


def _unbiased_row(label: str, rs: list) -> dict:
    """Unbiasedness (or truncation bias) of one estimator: exact mean vs grad J, and MC vs exact."""
    name = rs[0]["estimator"]
    worst_rel = max(r["exact"]["bias_rel"] for r in rs)
    rejected = [r for r in rs if r["test"]["verdict"] == "reject"]
    shaky = [r for r in rs if r["test"]["verdict"] == "inconclusive"]
    consistent = not rejected
    mc_txt = (f"MC vs exact (mean, E||g||^2, length): {_closest_z_text(rs)} on {len(rs)} MDPs, "
              f"{_counts(sorted({int(r['mc']['n']) for r in rs}))} trajectories each")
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
    n_rare = sum(len(r["test"].get("rare_coordinates", ())) for r in rs)
    n_coord = sum(len(r["exact"]["mean"]) for r in rs)
    if n_rare:
        nums += (f"; {n_rare} of {n_coord} mean coordinates not z-tested: fewer than "
                 f"{_num(rs[0]['test']['min_expected_contributions']):g} draws of their rare "
                 "score values (far states, rare actions) are expected in the sample (exact law)")
    if not consistent:
        verdict = TOOLKIT_ERROR
        nums += f"; REJECTED on {', '.join(sorted(set(str(r['test']['rejected']) for r in rejected)))}"
    return _row(f"unbiased.{label}", claim, _ESTIMATOR_SOURCES.get(name, ""), verdict, nums, consistent)


def _closest_z_text(rs: list) -> str:
    """``"max |z| = Z (critical C, MDP M)"``: the case closest to rejection, with its own critical value.

    Each case (MDP, estimator) has one critical value (Bonferroni over its own tests, so it depends on
    the MDP's size); the summary quotes the z and the critical value of the same case, the one with the
    largest |z| / critical, exactly as that case's row of the section table shows them.
    """
    cases = [(_num(r["test"]["max_abs_z"]), _num(r["test"]["critical_z"]), r.get("mdp", "?")) for r in rs]
    cases = [c for c in cases if c[0] == c[0]]  # z == z drops nan (no coordinate tested)
    if not cases:
        return "no z-test (no coordinate could be tested)"
    z, crit, mdp = max(cases, key=lambda c: c[0] / c[1])
    return f"max |z| = {z:.2f} (critical {crit:.2f}, MDP {mdp})"


def _horizon_row(label: str, rs: list) -> dict:
    """The expected horizon as the lemmas state it against the exact number of pairs visited."""
    name = rs[0]["estimator"]
    worst = max(abs(r["exact"]["expected_length"] - r["stated_expected_horizon"]) for r in rs)
    ratio = max(r["exact"]["expected_length"] / r["stated_expected_horizon"] for r in rs)
    # the lemma's E[H] against the length the algorithm samples: lemma vs algorithm
    v = CONFIRMED if worst < 1e-9 else _v.INCONSISTENT
    txt = (f"exact E[length] / stated E[H]: up to {ratio:.3f}" if v != CONFIRMED
           else f"exact E[length] = stated E[H] to {worst:.1e}")
    if name in ("qpgt", "alpha_qpgt", "rpg"):
        txt += " (Alg. 4/7 visit H1 + H2 - 1 state-action pairs; the lemma counts H2 only)"
    return _row(f"horizon.{label}", f"{label}: expected trajectory length as stated",
                "Lemma 1" if name == "ugpomdp" else "Lemmas 1-2", v, txt)


def _pgt_row(est: dict) -> dict | None:
    """PGT (8) equals GPOMDP (7): exact second moments and means on the same MDPs."""
    g = {r["mdp"]: r for r in est.values() if r["label"] == "gpomdp"}
    p = {r["mdp"]: r for r in est.values() if r["label"] == "pgt"}
    if not (g and p):
        return None
    diffs = [abs(g[m]["exact"]["second_moment"] - p[m]["exact"]["second_moment"])
             / max(g[m]["exact"]["second_moment"], 1e-300) for m in g if m in p]
    dm = [float(np.max(np.abs(np.asarray(g[m]["exact"]["mean"]) - np.asarray(p[m]["exact"]["mean"]))))
          for m in g if m in p]
    v = CONFIRMED if max(diffs) < 1e-10 and max(dm) < 1e-10 else REFUTED
    return _row("pgt_equals_gpomdp", "PGT (8) equals GPOMDP (7)", "Section 2.2", v,
                f"max relative difference of exact E||g||^2 {max(diffs):.1e}, of means {max(dm):.1e}")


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
                     "(toolkit consistency)", CONFIRMED if consistent else TOOLKIT_ERROR,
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


def _stochastic_reward_rows(results):
    s = _by_kind(results, "stochastic_rewards")
    return [_row("theorem8.nu.stochastic_rewards",
                 "E||g||^2 <= nu of (29) also for bounded stochastic rewards R(s, a, s'), "
                 "r_max = max |R|", "Theorem 8 (the paper's stated limitation: deterministic r)",
                 CONFIRMED if r["verdict"] == "holds" else REFUTED, _first_sentence(r["detail"], 400))
            for r in s.values()]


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
        verdict = claim_verdict(v)
        rows.append(_row("corollary2.eq20", "PG with an unbiased estimator: E||grad J(theta_U)||^2 <= rhs of (20)",
                         "Proposition 1, Corollary 2", verdict, "; ".join(per) or r.get("detail", "")))
    return rows


def _mse_rows(results):
    m = _by_kind(results, "mse_budget")
    if not m:
        return []
    from ..checks.mse_budget import winner_summary

    parts, verdicts = [], []
    for r in m.values():
        verdicts.append(r["verdict"])
        parts.append(f"{r['mdp']}: {winner_summary(r.get('numbers') or {})}")
    v = max((claim_verdict(x) for x in verdicts), key=_v.VERDICTS.index)  # violated: GPOMDP(H) wins a budget
    return [_row("mse_budget", "Unbiased estimators beat truncated GPOMDP at a fixed budget of transitions "
                 "(exact MSE = bias^2 + Var E[len]/B)", MSE_BUDGET_SOURCE, v, " | ".join(parts))]


#: Where the paper makes the claim the ``mse_budget`` row reads, and whose reading it is: the
#: paper states no fixed-budget MSE comparison, so the row is the toolkit's exact reading of it.
MSE_BUDGET_SOURCE = ("the toolkit's exact reading of the Abstract: \"both UGPOMDP and α-UGPOMDP "
                     "outperform its known vanilla PG counterpart, GPOMDP\"; the bias of "
                     "truncation \"limits actual performance\"")


def proof_findings(results: dict) -> list[dict]:
    """The findings of the proofs case (empty if it did not run)."""
    return results.get("proofs", {}).get("findings", [])


def _mixed_readings(finding: dict) -> bool:
    """Whether some reading of a finding has another verdict than its headline."""
    return any(r.get("status") != finding["status"] for r in finding.get("readings") or [])


#: The word of the proofs aggregate row: a count of the audited claims, not a verdict on them.
PROOFS_TALLY = "tally"


def _proofs_tally_text(paper: list) -> str:
    """``"N claims: ... (by headline); R readings of the K claims read several ways: ..."``."""
    status = [_v.LEGACY.get(x["status"], x["status"]) for x in paper]
    text = _v.tally_text(status) + " (by headline)"
    several = [x for x in paper if x.get("readings")]
    if several:
        counts = _v.tally(_v.LEGACY.get(r["status"], r["status"]) for x in several for r in x["readings"])
        text += (f"; {sum(counts.values())} readings of the {len(several)} claims read several ways: "
                 + ", ".join(f"{n} {k}" for k, n in counts.items() if n))
    return text


def _proof_rows(results):
    f = proof_findings(results)
    if not f:
        return []
    paper = [x for x in f if x.get("scope", "paper") == "paper"]
    status = [_v.LEGACY.get(x["status"], x["status"]) for x in paper]
    bad = [(x, s) for x, s in zip(paper, status) if s != _v.HOLDS or _mixed_readings(x)]
    rows = [_row("proofs.audit", "The paper's derivations and statements, audited symbolically: the count of the "
                 "claims by headline, not a verdict (each claim that does not simply hold, in some reading, has "
                 "its own row)", "Lemmas 1-2, 7; Theorem 8; Cor. 3; Remarks 9-10; Sec. 4.2/5",
                 PROOFS_TALLY, _proofs_tally_text(paper))]
    for x, s in bad:
        rows.append(_row(f"proofs.{x['id']}", _first_sentence(x["source"]), f"proofs_check {x['id']}",
                         s, _first_sentence(_readings_text(x) or x["detail"], 300)))
    return rows


def _readings_text(finding: dict) -> str:
    """``"reading: verdict | reading (printed): verdict"`` of a finding with several readings ("" if none).

    A reading that is the paper's own printed statement is marked "(printed)"; a failing one heads the finding.
    """
    return " | ".join(f"{r['label']}{' (printed)' if r.get('explicit') else ''}: "
                      f"{_v.LEGACY.get(r['status'], r['status'])}"
                      + (f" (factor {r['factor']})" if r.get("factor") else "")
                      for r in finding.get("readings") or [])


def _first_sentence(text: str, limit: int = 160) -> str:
    t = " ".join(str(text).split())
    return t if len(t) <= limit else t[: limit - 1] + "…"


def summarise(results: dict, mdps=None) -> list[dict]:
    """One row per claim of the paper: ``id, claim, source, verdict, numbers, consistent``."""
    from ..experiments.stage import summary_rows as _experiment_rows

    return (_estimator_rows(results) + _bound_rows(results) + _smoothness_rows(results)
            + _stochastic_reward_rows(results) + _convergence_rows(results) + _mse_rows(results)
            + _proof_rows(results) + _experiment_rows(results))


def mc_disagrees(summary: list[dict]) -> bool:
    """Whether the toolkit's own exact and Monte Carlo answers disagree anywhere (exit code 1)."""
    return any(not r["consistent"] for r in summary)


#: Former name of :func:`mc_disagrees` (kept for callers; "inconsistent" now means only two
#: statements of the paper disagreeing).
inconsistent = mc_disagrees


def _md_escape(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


# ----------------------------------------------------------------------------- tables
#: Rows above which a table of the report is summarised (the full table stays in results.json).
MAX_TABLE_ROWS = 40
#: What stands in a cell that has no value; every table that shows it says why below the table.
DASH = "—"


@dataclass(frozen=True)
class _Dash:
    """A cell without a value, with the reason shown under the table."""

    reason: str


@dataclass(frozen=True)
class _Col:
    """One column of a report table: header, cell function and why a cell can be empty."""

    header: str
    cell: Callable[[dict], object]
    dash: str = "not recorded for this row"


def _cell(col: _Col, row: dict):
    """(text, reason or None): the formatted cell and, for a dash, why it has no value."""
    try:
        v = col.cell(row)
    except (KeyError, TypeError, ValueError):
        v = None
    if isinstance(v, _Dash):
        return DASH, v.reason
    if v is None or (isinstance(v, str) and not v.strip()):
        return DASH, col.dash
    return _md_escape(v).replace(DASH, "-"), None  # in a table, a dash only ever means "no value"


def _table(rows, cols) -> list[str]:
    """A markdown table, followed by one line per column explaining each "—" it shows."""
    out = ["| " + " | ".join(c.header for c in cols) + " |", "|" + "---|" * len(cols)]
    reasons: dict[str, list[str]] = {}
    for row in rows:
        cells = []
        for c in cols:
            text, why = _cell(c, row)
            cells.append(text)
            if why is not None and why not in reasons.setdefault(c.header, []):
                reasons[c.header].append(why)
        out.append("| " + " | ".join(cells) + " |")
    notes = [f"A “{DASH}” in *{h}*: {'; '.join(w)}." for h, w in reasons.items() if w]
    if notes:
        out += [""] + [f"- {n}" for n in notes]
    return out + [""]


def _g(fmt: str, key: str):
    """Cell function: ``row[key]`` formatted with ``fmt`` (None stays None)."""
    def cell(row):
        v = row.get(key)
        if v is None:
            return None
        try:
            return format(float(v), fmt)
        except (TypeError, ValueError):
            return str(v)
    return cell


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def _case_name(cid: str) -> str:
    return cid.split(".", 1)[1] if "." in cid else cid


def _bounded(rows: list, group: Callable[[dict], object], score: Callable[[dict], float],
             passes: Callable[[dict], bool], what: str, per: str, where: str):
    """``(rows shown, note lines)``: all rows, or for a long table a summary of them.

    A table longer than :data:`MAX_TABLE_ROWS` shows, per group, the row with the largest
    ``score`` and, in addition, every row that does not pass; the note says so and where the full
    table is.
    """
    if len(rows) <= MAX_TABLE_ROWS:
        return rows, []
    best: dict = {}
    for k, x in enumerate(rows):
        g = group(x)
        sc = score(x)
        sc = -np.inf if sc is None or sc != sc else sc
        if g not in best or sc > best[g][0]:
            best[g] = (sc, k)
    keep = sorted({k for _, k in best.values()} | {k for k, x in enumerate(rows) if not passes(x)})
    note = [f"{len(rows)} rows; shown ({len(keep)}): for each {per} the row with the largest {what}, "
            f"and every row that does not pass. Every row is in `results.json` under {where}.", ""]
    return [rows[k] for k in keep], note


# ----------------------------------------------------------------------------- header sections
#: Verdict words of the report and what each means (the legend of REPORT.md).
VERDICT_LEGEND = (
    ("Summary and symbolic audit (one verdict per claim of the paper)",
     tuple(_v.LEGEND.items()) + tuple(_v.TOOLKIT_LEGEND.items())
     + (("no significant difference", "a training comparison (upg-theory experiments) finds no "
                                      "significant difference at its family-wise level: not a "
                                      "refutation"),
        (PROOFS_TALLY, "not a verdict: the row counts the symbolically audited claims by headline "
                       "(and the readings of the claims read several ways by verdict); each claim that "
                       "does not simply hold has its own row"))),
    ("Sections (one verdict per check)", (
        ("holds", "the inequality or claim holds (exactly, or at the stated confidence)"),
        ("violated", "the inequality or claim fails (exactly, or at the stated confidence)"),
        ("inconclusive", "the confidence interval straddles the bound, or the Monte Carlo test is "
                         "not trustworthy at this sample size (heavy tails, rare events never drawn)"),
        (MC_DISAGREES, f"{MC_DISAGREES_TEXT}: the Monte Carlo interval misses the exact value, a finding "
                       "about the toolkit (toolkit_error in the summary), not about the paper"),
        ("counterexample", "the search found an instance on which a bound of the paper fails"),
        ("no_counterexample", "the search found no instance on which the bound fails"),
        ("not_applicable", "the claim does not apply to this configuration"),
        ("consistent", "Monte Carlo agrees with the exact mean, E||g||^2 and length (z-tests)"),
        ("reject", "a z-test of Monte Carlo against the exact value rejects"),
    )),
)


def _section_word(word):
    """A section table's verdict word, results of earlier versions read in today's words ("inconsistent" -> mc_disagrees)."""
    return measurement_verdict(word) if isinstance(word, str) else word


def _legend_section(doc: dict | None = None) -> list[str]:
    """The legend of every verdict word used in the report (markdown lines)."""
    lines = ["## How to read the verdicts", ""]
    for title, words in VERDICT_LEGEND:
        lines += [f"**{title}**", ""]
        lines += [f"- `{w}`: {meaning}." for w, meaning in words]
        lines.append("")
    return lines


def _mc_sizes(cases: dict) -> dict:
    """Monte Carlo trajectories per case, by kind (sorted distinct values)."""
    est = sorted({int(r["mc"]["n"]) for r in _by_kind(cases, "estimator").values() if r.get("mc")})
    bnd = sorted({int(r["inputs"]["n_mc"]) for r in _by_kind(cases, "bounds").values()
                  if (r.get("inputs") or {}).get("n_mc") is not None})
    conv = sorted({(int(r["inputs"]["R"]), int(r["inputs"]["K"]), int(r["inputs"]["m"]))
                   for r in _by_kind(cases, "convergence").values()
                   if all(k in (r.get("inputs") or {}) for k in ("R", "K", "m"))})
    return {"estimator": est, "bounds": bnd, "convergence": conv}


def _counts(values) -> str:
    return " or ".join(f"{v:,}".replace(",", " ") for v in values)


def _sample_size_section(doc: dict) -> list[str]:
    """How many Monte Carlo trajectories each kind of case draws; which parts are exact."""
    sizes = _mc_sizes(doc["cases"])
    lines = ["## Monte Carlo sample sizes", ""]
    if sizes["estimator"]:
        lines.append(f"- Exact vs Monte Carlo: {_counts(sizes['estimator'])} trajectories per "
                     "(MDP, estimator) case.")
    if sizes["bounds"]:
        lines.append(f"- Second moments against ν: {_counts(sizes['bounds'])} trajectories per "
                     "(MDP, estimator, α) configuration that is sampled (see the table for those that are not).")
    for R, K, m in sizes["convergence"]:
        lines.append(f"- Convergence of PG: {R} runs × {K} iterations × {m} trajectories per iteration "
                     f"= {R * K * m:,} trajectories per estimator (GPOMDP gets the same number of "
                     "transitions)".replace(",", " ") + ".")
    lines.append("- Tightness search, smoothness, MSE at a budget: exact (linear solves), no sampling. "
                 "Symbolic audit: sympy, no sampling.")
    return lines + [""]


# ----------------------------------------------------------------------------- check sections
def _estimator_section(cases: dict) -> list[str]:
    est = _by_kind(cases, "estimator")
    if not est:
        return []
    rows, note = _bounded(list(est.values()), lambda r: r["label"], lambda r: _num(r["test"]["max_abs_z"]),
                          lambda r: r["test"]["verdict"] == "consistent", "max |z|", "estimator",
                          '`cases."estimator.<MDP>.<estimator>"`')
    cols = [
        _Col("MDP", lambda r: r["mdp"]),
        _Col("estimator", lambda r: r["label"]),
        _Col("MC trajectories", lambda r: f"{int(r['mc']['n']):,}".replace(",", " ")),
        _Col("‖E g − ∇J‖/‖∇J‖ (exact)", lambda r: f"{r['exact']['bias_rel']:.2e}"),
        _Col("exact E‖g‖²", lambda r: f"{r['exact']['second_moment']:.5g}"),
        _Col("MC E‖g‖² ± s.e.", lambda r: f"{r['mc']['second_moment']:.5g} ± {r['mc']['second_moment_se']:.2g}"),
        _Col("exact E[len]", lambda r: f"{r['exact']['expected_length']:.4g}"),
        _Col("MC mean len", lambda r: f"{r['mc']['mean_length']:.4g}"),
        _Col("max \\|z\\| (critical)", lambda r: _z_text(r["test"]),
             dash="no z-statistic is defined (every tested quantity is deterministic)"),
        _Col("verdict", lambda r: r["test"]["verdict"]),
    ]
    return (["## Exact vs Monte Carlo, per estimator and MDP", ""] + note + _table(rows, cols)
            + ["Each comparison is a Bonferroni family of z-tests (mean, E‖g‖², length) at the "
               "per-case level shown in `results.json`; all cases together have family-wise error "
               "rate 1e-3.", ""])


def _z_text(test: dict):
    z = _num(test["max_abs_z"])
    if z != z:  # nan
        return None
    return f"{z:.2f} ({_num(test['critical_z']):.2f})"


def _mc_missing_reason(row: dict, inputs: dict) -> _Dash:
    from ..checks.bound_check import RARE_COUNT

    n = inputs.get("n_mc") or 0
    max_len = inputs.get("mc_max_length")
    if not n:
        return _Dash("no Monte Carlo run was requested")
    if max_len is not None and row.get("expected_length", 0) > max_len:
        return _Dash(f"not sampled: the expected trajectory length exceeds {max_len:g} (cost control)")
    p = row.get("min_action_probability")
    if p is not None and n * p < RARE_COUNT:
        return _Dash(f"not sampled: the rarest action would be drawn fewer than {RARE_COUNT:g} "
                     f"times in {n} trajectories")
    return _Dash("not sampled")


def _bounds_section(cases: dict) -> list[str]:
    b = _by_kind(cases, "bounds")
    if not b:
        return []
    rows = [dict(row, _inputs=r.get("inputs") or {}) for r in b.values() for row in r["rows"]]
    rows, note = _bounded(rows, lambda x: (x["estimator"], x.get("alpha")), lambda x: x.get("ratio"),
                          lambda x: x.get("verdict") == "holds", "ratio E‖g‖²/ν", "estimator and α",
                          '`cases."bounds.<MDP>".rows`')

    def mc(row):
        if row.get("mc_second_moment") is None or "ci_low" not in row:
            return _mc_missing_reason(row, row["_inputs"])
        return f"{row['mc_second_moment']:.5g} [{row['ci_low']:.5g}, {row['ci_high']:.5g}]"

    cols = [
        _Col("MDP", lambda r: r["instance"]),
        _Col("estimator", lambda r: r["estimator"]),
        _Col("α", _g("g", "alpha"), dash="the estimator has no α parameter"),
        _Col("MC trajectories", lambda r: None if r.get("mc_n") is None else str(int(r["mc_n"])),
             dash="not sampled (see the MC column)"),
        _Col("exact E‖g‖²", _g(".5g", "exact_second_moment")),
        _Col("MC E‖g‖² [interval]", mc),
        _Col("ν (eq. 29)", _g(".5g", "nu")),
        _Col("exact E‖g‖²/ν", _g(".3g", "ratio")),
        _Col("verdict", lambda r: _section_word(r["verdict"])),
    ]
    return ["## Second moments against the bound ν of eq. (29)", ""] + note + _table(rows, cols)


def _tightness_section(cases: dict) -> list[str]:
    t = _by_kind(cases, "tightness")
    if not t:
        return []
    lines = ["## Tightness search (largest E‖g‖²/ν found)", ""]
    for r in t.values():
        lines += [f"Verdict `{r['verdict']}`. The search maximises the exact E‖g‖²/ν over MDPs and "
                  "policies; a ratio above 1 would refute eq. (29).", ""]
        cols = [
            _Col("estimator", lambda x: x.get("estimator")),
            _Col("α", _g("g", "alpha"), dash="the estimator has no α parameter"),
            _Col("largest E‖g‖²/ν", _g(".6g", "max_ratio")),
            _Col("at γ", _g("g", "best_gamma")),
            _Col("on instance", lambda x: x.get("best_instance")),
            _Col("counterexample file", lambda x: x.get("saved_to"),
                 dash="none written (a file is saved only for a counterexample)"),
            _Col("verdict", lambda x: _section_word(x.get("verdict"))),
        ]
        lines += _table(r.get("rows") or [], cols)
    return lines


def _policy_text(row: dict) -> str:
    s = row.get("logit_scale")
    if row.get("policy") == 0 and s is None:
        return "0: the suite's policy"
    if s is None:
        return str(row.get("policy"))
    if s == 0:
        return f"{row.get('policy')}: uniform"
    return f"{row.get('policy')}: N(0, 1) logits × {s:g}"


def _smoothness_section(cases: dict) -> list[str]:
    sec = _by_kind(cases, "smoothness")
    if not sec:
        return []
    rows = [row for r in sec.values() for row in (r.get("rows") or [])]
    lines = ["## Smoothness (Lemma 3)", "",
             "Lemma 3: ‖∇²J(θ)‖₂ ≤ L = r_max (G² + F)/(1 − γ)², with G², F of Assumption 5 at the "
             "policy checked; the ratio ‖∇²J‖₂/L must not exceed 1.", ""]
    shown, note = _bounded(rows, lambda x: x["instance"], lambda x: x.get("ratio"),
                           lambda x: x.get("verdict") == "holds", "ratio", "MDP",
                           '`cases."smoothness.<MDP>".rows`')
    lines += note
    cols = [
        _Col("MDP", lambda x: x["instance"]),
        _Col("policy", _policy_text),
        _Col("γ", _g("g", "gamma")),
        _Col("G²", _g(".4g", "G2")),
        _Col("F", _g(".4g", "F")),
        _Col("L", _g(".4g", "L")),
        _Col("‖∇²J‖₂", _g(".4g", "hessian_norm")),
        _Col("ratio ‖∇²J‖₂/L", _g(".4g", "ratio")),
        _Col("verdict", lambda x: _section_word(x["verdict"])),
    ]
    return lines + _table(shown, cols)


def _convergence_section(cases: dict) -> list[str]:
    sec = _by_kind(cases, "convergence")
    if not sec:
        return []
    lines = ["## Convergence of PG (Corollary 2, eq. 20)", ""]
    for cid, r in sec.items():
        inp = r.get("inputs") or {}
        R, K, m = inp.get("R"), inp.get("K"), inp.get("m")
        lines += [f"MDP `{_case_name(cid)}`, verdict `{r['verdict']}`: {R} runs of K = {K} PG "
                  f"iterations with m = {m} trajectories each; E‖∇J(θ_U)‖² (θ_U drawn uniformly "
                  "from the iterates, gradient exact) against the right-hand side of (20).", ""]
        cols = [
            _Col("estimator", lambda x: x.get("estimator")),
            _Col("α", _g("g", "alpha"), dash="the estimator has no α parameter"),
            _Col("step η", _g(".4g", "eta"), dash="not run (the corollary does not apply)"),
            _Col("E‖∇J(θ_U)‖² [99% interval]",
                 lambda x: (None if x.get("estimate") is None else
                            f"{x['estimate']:.4g} [{x['ci_low']:.4g}, {x['ci_high']:.4g}]"),
                 dash="not run (the corollary does not apply)"),
            _Col("rhs of (20)", _g(".4g", "rhs"), dash="not run (the corollary does not apply)"),
            _Col("ratio", _g(".3g", "ratio_to_rhs"), dash="not run (the corollary does not apply)"),
            _Col("GPOMDP, same transitions", _g(".4g", "gpomdp_estimate"),
                 dash="no GPOMDP comparison was run"),
            _Col("verdict", lambda x: _section_word(x.get("verdict"))),
        ]
        lines += _table(r.get("rows") or [], cols)
    return lines


def _mse_section(cases: dict) -> list[str]:
    sec = _by_kind(cases, "mse_budget")
    if not sec:
        return []
    from ..checks.mse_budget import winner_summary

    lines = ["## Mean squared error at a fixed budget of transitions", "",
             "Exact MSE of the gradient averaged over a budget of B transitions, ‖b‖² + Var·E[len]/B, "
             "for GPOMDP over a grid of horizons H and for the unbiased estimators over a grid of α. "
             "One row per budget; the full table (every horizon and α at every budget) is in "
             "`results.json` under `cases.\"mse_budget.<MDP>\".rows`.", ""]
    for cid, r in sec.items():
        nums = r.get("numbers") or {}
        per = nums.get("per_budget") or []
        href = (r.get("inputs") or {}).get("reference_horizon")
        lines += [f"**MDP `{_case_name(cid)}`**, verdict `{r['verdict']}` (claim: the best of UGPOMDP / "
                  f"α-UGPOMDP has MSE ≤ GPOMDP at H = {href}, the paper's 1/(1−γ)). "
                  f"{_md_escape(_capital(winner_summary(nums)))}. "
                  f"{len(r.get('rows') or [])} rows in `results.json`.", ""]
        cols = [
            _Col("budget B", _g(".0e", "budget")),
            _Col("least MSE: configuration", lambda e: e.get("best_overall")),
            _Col("its MSE", _g(".4g", "best_overall_mse")),
            _Col("best GPOMDP H", lambda e: e.get("gpomdp_best_horizon")),
            _Col("its MSE", _g(".4g", "gpomdp_best_mse")),
            _Col(f"GPOMDP H = {href}", _g(".4g", "gpomdp_reference_mse")),
            _Col("best UGPOMDP / α-UGPOMDP", _g(".4g", "best_ugpomdp_family_mse"),
                 dash="no UGPOMDP-family estimator was compared"),
            _Col("best α of α-UGPOMDP", _g("g", "alpha_ugpomdp_best_alpha"), dash="α-UGPOMDP was not compared"),
            _Col("Q-PGT", _g(".4g", "qpgt_mse"), dash="Q-PGT was not compared"),
            _Col("best α-QPGT", _g(".4g", "alpha_qpgt_mse"), dash="α-QPGT was not compared"),
            _Col("RPG", _g(".4g", "rpg_mse"), dash="RPG was not compared"),
        ]
        lines += _table(per, cols)
    return lines


#: Statuses of the symbolic audit that count as passing (their findings are counted, not listed).
_PROOF_PASSING_STATUSES = (_v.HOLDS,)


def _proofs_section(cases: dict) -> list[str]:
    f = proof_findings(cases)
    if not f:
        return []
    f = [dict(x, status=_v.LEGACY.get(x["status"], x["status"])) for x in f]
    paper = [x for x in f if x.get("scope", "paper") == "paper"]
    toolkit = [x for x in f if x.get("scope", "paper") != "paper"]
    listed = [x for x in f if x["status"] not in _PROOF_PASSING_STATUSES or _mixed_readings(x)]
    lines = ["## Symbolic audit of the derivations (proofs_check)", "",
             f"{_proofs_tally_text(paper)}"
             + (f"; toolkit consistency (upg_theory.bounds against the audit, not claims of the paper): "
                f"{_v.tally(x['status'] for x in toolkit)[_v.HOLDS]}/{len(toolkit)} hold" if toolkit else "")
             + f". The {len(listed)} that do not simply hold (in some reading) are listed; every "
             "finding, with its method, readings and detail, is in `findings.json`.", ""]
    cols = [
        _Col("id", lambda x: x["id"]),
        _Col("source", lambda x: x["source"]),
        _Col("status", lambda x: x["status"]),
        _Col("method", lambda x: x["method"]),
        _Col("detail", lambda x: _first_sentence(x["detail"], 300)),
    ]
    return lines + _table(listed, cols)


# ----------------------------------------------------------------------------- figures
#: Display order of the figures (others follow alphabetically).
_FIGURE_ORDER = ("fig1", "fig2", "fig6", "fig7", "tightness", "bias", "mc_convergence", "mse_budget")
_HEATMAP_CAPTIONS = {
    "fig1": "Fig. 1 of the paper: the bound ν of α-UGPOMDP, f1(γ^α) of eqs. (29)-(30)",
    "fig2": "Fig. 2 of the paper: ν·E[H] of α-UGPOMDP (sample complexity factor of eq. 50), "
            "with the α that minimises it",
    "fig6": "Fig. 6 of the paper: the bound ν of α-QPGT, f2(γ^α)/(1−γ)² of eqs. (29), (31)",
    "fig7": "Fig. 7 of the paper: ν·E[H] of α-QPGT (sample complexity factor of eq. 50), "
            "with the α that minimises it",
}
_EXACT_CAPTIONS = {
    "tightness": "exact E‖g‖²/ν of α-UGPOMDP and α-QPGT over (α, γ) (Theorem 8)",
    "bias": "exact truncation bias of GPOMDP(H) against H beside γ^H; UGPOMDP's bias is zero (Lemma 1)",
    "mc_convergence": "running-mean error of sampled estimators against n, with the exact root-mean-square error",
    "mse_budget": "exact MSE of the averaged gradient per budget of transitions, GPOMDP(H) and the unbiased estimators",
}


def _figure_files(doc: dict, out: Path) -> list[str]:
    names = doc["meta"].get("figures")
    if names is None:
        folder = out / "figures"
        names = [p.name for p in folder.glob("*.png")] if folder.exists() else []
    pngs = [n for n in names if n.endswith(".png")]
    order = {n: i for i, n in enumerate(_FIGURE_ORDER)}
    return sorted(pngs, key=lambda n: (order.get(n[:-4].split("_")[0] if n.startswith("fig") else n[:-4],
                                                 len(order)), n))


def _figure_data(out: Path, stem: str) -> dict:
    """The arrays of a figure's data file that captions use (empty if it cannot be read)."""
    keys = ("mdp_source", "policy_source", "alphas", "gammas", "argmin_alpha")
    try:
        with np.load(out / "figures" / f"{stem}.npz", allow_pickle=False) as z:
            return {k: z[k] for k in keys if k in z.files}
    except (OSError, ValueError):
        return {}


def _heatmap_caption(base: str, data: dict) -> str:
    text = _HEATMAP_CAPTIONS[base]
    am = data.get("argmin_alpha")
    if am is not None and am.size:
        text += (" (α = 0 for every γ shown)" if np.all(am == 0)
                 else f" (from α = {am.min():.3g} to {am.max():.3g})")
    axes = ""
    if "alphas" in data and "gammas" in data and data["alphas"].size and data["gammas"].size:
        axes = (f" over α from {data['alphas'].min():g} to {data['alphas'].max():.3g} and γ from "
                f"{data['gammas'].min():g} to {data['gammas'].max():g}")
    return (f"{text}. No MDP and no policy: the bound itself, with G = r_max = 1,{axes}; the dashed "
            "rows mark γ = 0.95 and γ = 0.99.")


def _figure_caption(stem: str, meta: dict, out: Path) -> str:
    """Caption of a figure of the report: what it shows, on which MDP, with which policy and γ."""
    base = stem.split("_")[0] if stem.startswith("fig") else stem
    data = _figure_data(out, stem)
    if base in _HEATMAP_CAPTIONS:
        return _heatmap_caption(base, data)
    what = _EXACT_CAPTIONS.get(stem, stem)
    mdp_name = Path(str(data["mdp_source"])).stem if "mdp_source" in data else None
    info = (meta.get("mdps") or {}).get(mdp_name or "", {})
    if mdp_name and info:
        mdp_txt = f"MDP `{mdp_name}` of the suite (S = {info['n_states']}, A = {info['n_actions']})"
        gamma_txt = f"γ = {info['gamma']:g}"
    elif mdp_name:
        mdp_txt, gamma_txt = f"MDP `{mdp_name}`", "γ of that MDP"
    else:
        mdp_txt, gamma_txt = "the built-in random MDP of `figures.exact_figures.default_mdp`", "γ = 0.9"
    if stem == "tightness":
        gamma_txt = "γ replaced by each value of the grid from 0.9 to 0.99 (kernel, rewards and ρ kept)"
    policy_txt = (str(data["policy_source"]) if "policy_source" in data
                  else "fixed N(0, 1) logits, seed 7 (figures.exact_figures.default_policy)")
    return f"{_capital(what)}. {mdp_txt}; policy: {policy_txt}, not the suite's policy; {gamma_txt}."


def _figures_section(doc: dict, out: Path) -> list[str]:
    files = _figure_files(doc, out)
    if not files:
        return []
    lines = ["## Figures", ""]
    for name in files:
        stem = name[:-4]
        lines += [f"### {stem}", "", f"![{stem}](figures/{name})", "",
                  f"*{_md_escape(_figure_caption(stem, doc['meta'], out))}*", ""]
    return lines


# ----------------------------------------------------------------------------- the report
def _header(doc: dict) -> list[str]:
    meta = doc["meta"]
    return ["# upg-theory verification report", "",
            f"Seed {meta['seed']}{' (quick suite)' if meta['quick'] else ''}; "
            f"upg-theory {meta['versions'].get('upg-theory')}, numpy {meta['versions'].get('numpy')}, "
            f"python {meta['versions'].get('python')}.", ""]


def _summary_section(summary: list[dict]) -> list[str]:
    cols = [_Col("claim", lambda r: r["claim"]), _Col("source in the paper", lambda r: r["source"]),
            _Col("verdict", lambda r: f"**{r['verdict']}**"), _Col("numbers", lambda r: r["numbers"],
                                                                    dash="no numbers")]
    return ["## Summary: one line per claim of the paper", ""] + _table(summary, cols)


def _mdps_section(meta: dict) -> list[str]:
    rows = [dict(d, name=n) for n, d in meta["mdps"].items()]
    cols = [_Col("name", lambda d: d["name"]), _Col("description", lambda d: d["description"]),
            _Col("S", lambda d: d["n_states"]), _Col("A", lambda d: d["n_actions"]),
            _Col("γ", lambda d: d["gamma"]), _Col("r_max", _g(".3g", "r_max"))]
    return (["## MDPs of the suite", ""] + _table(rows, cols)
            + ["Each MDP is saved in `mdps/NAME.npz` with its policy logits in `mdps/NAME.theta.npy`.", ""])


def render_markdown(doc: dict, out: Path) -> str:
    """``REPORT.md``: the summary, how to read it, then one section per check, then the figures."""
    cases = doc["cases"]
    lines = (_header(doc) + _summary_section(doc["summary"]) + _legend_section(doc)
             + _sample_size_section(doc) + _mdps_section(doc["meta"])
             + _estimator_section(cases) + _bounds_section(cases) + _tightness_section(cases)
             + _smoothness_section(cases) + _convergence_section(cases) + _mse_section(cases)
             + _proofs_section(cases) + _figures_section(doc, Path(out)))
    return "\n".join(lines) + "\n"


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
