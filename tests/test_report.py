"""REPORT.md read by a newcomer: sample sizes, every dash explained, captions, bounded tables.

The report is rendered from real case results of the quick suite (estimator, bounds, smoothness,
MSE and convergence cases, with smaller Monte Carlo sizes so that the fixture runs in seconds) and
from real figure files. Expected values are recomputed here from the case results themselves (the
winner of each budget from the full MSE rows, the smoothness ratio from the Hessian norm and L),
not taken from the report code.
"""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest

from upg_theory.jsonio import dumps
from upg_theory.verify import report, suite
from upg_theory.verify.cases import execute

N_ESTIMATOR = 2000  # small but real Monte Carlo sizes: the fixture stays at a few seconds
N_BOUNDS = 1000
DASH = "—"


def _params(case):
    p = dict(case.params)
    if case.kind == "estimator":
        p["n"] = N_ESTIMATOR
    elif case.kind == "bounds":
        p["n"] = N_BOUNDS
    elif case.kind == "convergence":
        p.update(K=5, R=2)
    return p


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    from figures.runner import run_figures

    out = tmp_path_factory.mktemp("report")
    mdps = suite.build_mdps(seed=0, quick=True)
    cases = [c for c in suite.build_cases(mdps, quick=True) if c.kind not in ("tightness", "proofs")]
    payloads = {n: suite.payload(m) for n, m in mdps.items()}
    seeds = np.random.SeedSequence(0).spawn(len(cases))
    results = {c.id: execute(c.kind, _params(c), payloads.get(c.mdp), s)[0] for c, s in zip(cases, seeds)}
    results = json.loads(dumps(results))  # exactly what results.json holds
    suite.save_mdps(mdps, out / "mdps")
    first = next(iter(mdps))
    files = run_figures(out / "figures", only=["fig7", "bias", "mse_budget"], formats="png", grid=8,
                        mdp_path=str(out / "mdps" / f"{first}.npz"))
    doc = {"meta": {"seed": 0, "quick": True, "versions": {"upg-theory": "test"},
                    "mdps": {n: suite.describe(m) for n, m in mdps.items()},
                    "cases": [c.id for c in cases], "figures": sorted(p.name for p in files)},
           "summary": report.summarise(results), "cases": results}
    doc = json.loads(dumps(doc))
    before = copy.deepcopy(doc)
    md = report.render_markdown(doc, out)
    return {"md": md, "doc": doc, "before": before, "first": first, "mdps": mdps, "out": out}


# ----------------------------------------------------------------------------- markdown parsing
def _section(md: str, title_start: str) -> str:
    """The text of the level-2 section whose title starts with ``title_start``."""
    parts = re.split(r"(?m)^## ", md)
    [sec] = [p for p in parts if p.startswith(title_start)]
    return sec


def _tables(text: str):
    """Every markdown table in ``text``: (header, rows as lists of cells, lines after the table)."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        if lines[i].startswith("| ") and i + 1 < len(lines) and lines[i + 1].startswith("|---"):
            header = _cells(lines[i])
            j = i + 2
            rows = []
            while j < len(lines) and lines[j].startswith("| "):
                rows.append(_cells(lines[j]))
                j += 1
            k = j
            while k < len(lines) and not lines[k].startswith(("| ", "#", "**")):
                k += 1
            out.append((header, rows, lines[j:k]))
            i = j
        else:
            i += 1
    return out


def _cells(line: str) -> list[str]:
    body = line.strip()[1:-1]
    return [c.strip() for c in re.split(r"(?<!\\)\|", body)]


# ----------------------------------------------------------------------------- tests
def test_report_states_the_monte_carlo_trajectories_of_every_case(rendered):
    md, doc = rendered["md"], rendered["doc"]
    [(header, rows, _)] = _tables(_section(md, "Exact vs Monte Carlo"))
    col = header.index("MC trajectories")
    est = {cid: r for cid, r in doc["cases"].items() if cid.startswith("estimator.")}
    assert len(rows) == len(est)
    for row, r in zip(rows, est.values()):
        assert int(row[col].replace(" ", "")) == r["mc"]["n"] == N_ESTIMATOR
    sizes = _section(md, "Monte Carlo sample sizes")
    assert f"{N_ESTIMATOR:,}".replace(",", " ") + " trajectories per (MDP, estimator)" in sizes
    assert f"{N_BOUNDS:,}".replace(",", " ") + " trajectories per (MDP, estimator, α)" in sizes
    assert "2 runs × 5 iterations × 4 trajectories" in sizes  # the convergence case as run


def test_every_dash_in_the_report_is_explained_under_its_table(rendered):
    md = rendered["md"]
    tables = _tables(md)
    assert any(DASH in cell for _, rows, _ in tables for row in rows for cell in row)  # the test bites
    for header, rows, after in tables:
        for j, h in enumerate(header):
            if any(row[j] == DASH for row in rows):
                notes = [line for line in after if line.startswith(f"- A “{DASH}” in *{h}*: ")]
                assert len(notes) == 1 and len(notes[0]) > len(h) + 20, (h, after)
            assert all(DASH not in row[j] or row[j] == DASH for row in rows)  # never inside a value
    # outside tables a dash appears only in those notes (no dash used as punctuation)
    for line in md.splitlines():
        if DASH in line and not line.startswith("| "):
            assert line.startswith(f"- A “{DASH}” in *"), line


def test_mse_section_is_one_row_per_budget_while_results_json_keeps_every_row(rendered):
    md, doc = rendered["md"], rendered["doc"]
    sec = _section(md, "Mean squared error")
    mse_cases = {cid: r for cid, r in doc["cases"].items() if cid.startswith("mse_budget.")}
    tables = _tables(sec)
    assert len(tables) == len(mse_cases)
    for (header, rows, _), (cid, r) in zip(tables, mse_cases.items()):
        budgets = r["inputs"]["budgets"]
        assert len(rows) == len(budgets) <= report.MAX_TABLE_ROWS
        # the full table: every configuration at every budget, kept in results.json
        n_configs = len(r["inputs"]["horizons"]) + 3 + 2 * len(r["inputs"]["alphas"])  # GPOMDP(H), 3 + 2 alpha grids
        assert len(r["rows"]) >= n_configs * len(budgets) > 10 * len(rows)
        assert f"{len(r['rows'])} rows in `results.json`" in sec
    assert rendered["doc"] == rendered["before"]  # rendering leaves results.json's content intact
    assert "cases.\"mse_budget.<MDP>\".rows" in sec


def test_mse_summary_says_per_mdp_which_estimator_wins_at_which_budget(rendered):
    doc = rendered["doc"]
    [row] = [r for r in doc["summary"] if r["id"] == "mse_budget"]
    for cid, r in doc["cases"].items():
        if not cid.startswith("mse_budget."):
            continue
        mdp = cid.split(".", 1)[1]
        winners = {}
        for b in r["inputs"]["budgets"]:  # recomputed from the full rows
            best = min((x for x in r["rows"] if x["budget"] == b), key=lambda x: x["mse"])
            winners.setdefault(best["label"], []).append(b)
        part = next(p for p in row["numbers"].split(" | ") if p.startswith(f"{mdp}: "))
        for label, bs in winners.items():
            assert f"{label} at B = {bs[0]:.0e}" in part, (label, part)


def test_smoothness_table_shows_the_ratio_and_distinct_policies(rendered):
    md, doc = rendered["md"], rendered["doc"]
    [(header, rows, _)] = _tables(_section(md, "Smoothness"))
    ratio_col = header.index("ratio ‖∇²J‖₂/L")
    src = [x for cid, r in doc["cases"].items() if cid.startswith("smoothness.") for x in r["rows"]]
    assert len(rows) == len(src)
    for row, x in zip(rows, src):
        # 4 significant digits are printed: 1e-3 relative
        assert float(row[ratio_col]) == pytest.approx(x["hessian_norm"] / x["L"], rel=1e-3)
    per_mdp = {}
    for row in rows:
        per_mdp.setdefault(row[0], []).append(row[header.index("policy")])
    for policies in per_mdp.values():
        assert len(set(policies)) == len(policies)
        assert sum("uniform" in p for p in policies) <= 1


def test_figure_captions_name_the_mdp_the_policy_and_gamma(rendered):
    md, first, mdps = rendered["md"], rendered["first"], rendered["mdps"]
    figs = _section(md, "Figures")
    captions = dict(re.findall(r"!\[(\w+)\]\(figures/\w+\.png\)\n\n\*(.+)\*", figs))
    assert set(captions) == {"fig7", "bias", "mse_budget"}
    for name in ("bias", "mse_budget"):
        assert f"MDP `{first}`" in captions[name]
        assert f"γ = {mdps[first].mdp.gamma:g}" in captions[name]
        assert "policy: fixed N(0, 1) logits, seed 7" in captions[name]
    assert "No MDP and no policy" in captions["fig7"] and "α = 0 for every γ shown" in captions["fig7"]
    assert "γ from 0.9 to 0.999" in captions["fig7"]


def test_legend_explains_every_verdict_word_the_report_uses(rendered):
    md, doc = rendered["md"], rendered["doc"]
    legend = "\n".join(report._legend_section(doc))
    assert legend.strip() in md
    words = {r["verdict"] for r in doc["summary"]}
    for header, rows, _ in _tables(md):
        for j, h in enumerate(header):
            if h in ("verdict", "status"):
                words |= {row[j].strip("*") for row in rows}
    assert words
    for w in words:
        assert f"- `{w}`: " in legend, w


def test_tables_read_from_what_was_checked_to_the_verdict(rendered):
    per_mdp = [h for h, _, _ in _tables(rendered["md"]) if "MDP" in h and "verdict" in h]
    assert len(per_mdp) >= 3  # exact vs Monte Carlo, bounds, smoothness
    for header in per_mdp:
        assert header[0] == "MDP" and header[-1] == "verdict", header
    for header, _, _ in _tables(rendered["md"]):
        if "estimator" in header and "α" in header:
            assert header.index("α") == header.index("estimator") + 1, header


def test_long_audit_table_lists_only_the_findings_that_do_not_pass(tmp_path):
    findings = [{"id": f"a.ok{k}", "source": "s", "statement": "", "method": "m", "status": "holds",
                 "detail": "d"} for k in range(100)]
    findings += [{"id": f"a.bad{k}", "source": "s", "statement": "", "method": "m", "status": "refuted",
                  "detail": "fails at x = 1"} for k in range(3)]
    doc = {"meta": {"seed": 0, "quick": True, "versions": {}, "mdps": {}, "cases": ["proofs"], "figures": []},
           "cases": {"proofs": {"findings": findings}}}
    doc["summary"] = report.summarise(doc["cases"])
    sec = _section(report.render_markdown(doc, tmp_path), "Symbolic audit")
    [(header, rows, _)] = _tables(sec)
    assert [r[header.index("id")] for r in rows] == ["a.bad0", "a.bad1", "a.bad2"]
    assert "103 claims: 100 holds, 0 holds_loosely, 0 misprint, 0 inconsistent, 3 refuted, 0 not_checkable" in sec
    assert "findings.json" in sec


def test_long_tables_show_the_worst_row_per_group_and_every_failing_row(rendered, monkeypatch):
    doc, out = rendered["doc"], rendered["out"]
    monkeypatch.setattr(report, "MAX_TABLE_ROWS", 5)
    md = report.render_markdown(doc, out)
    sec = _section(md, "Exact vs Monte Carlo")
    [(header, rows, _)] = _tables(sec)
    est = [r for cid, r in doc["cases"].items() if cid.startswith("estimator.")]
    assert f"{len(est)} rows; shown (" in sec and "results.json" in sec
    failing = [r for r in est if r["test"]["verdict"] != "consistent"]
    labels = {r["label"] for r in est}
    assert len(rows) <= len(labels) + len(failing) < len(est)
    shown = {(row[header.index("MDP")], row[header.index("estimator")]) for row in rows}
    for label in labels:  # the largest |z| of each estimator, recomputed from the cases
        worst = max((r for r in est if r["label"] == label), key=lambda r: float(r["test"]["max_abs_z"]))
        assert (worst["mdp"], label) in shown
    for r in failing:
        assert (r["mdp"], r["label"]) in shown
    # the bounds table too: one row per (estimator, alpha) at most, plus any violation
    [(bh, brows, _)] = _tables(_section(md, "Second moments"))
    configs = {(x["estimator"], x["alpha"]) for cid, r in doc["cases"].items() if cid.startswith("bounds.")
               for x in r["rows"]}
    assert len(brows) == len(configs)  # every configuration holds on the quick suite


def test_summary_states_the_trajectories_behind_each_monte_carlo_comparison(rendered):
    doc = rendered["doc"]
    rows = [r for r in doc["summary"] if r["id"].startswith("unbiased.")]
    assert rows
    for r in rows:
        assert f"{N_ESTIMATOR:,}".replace(",", " ") + " trajectories each" in r["numbers"]


def test_verify_reports_the_stochastic_reward_finding_from_its_case():
    """The exact check of eq. (29) with rewards on transitions is a case of the suite and a row
    of the summary whose verdict follows the case's own (here a failing case gives 'refuted')."""
    from upg_theory.verify import report, suite

    cases = suite.build_cases(suite.build_mdps(seed=0, quick=True), quick=True)
    assert [c.kind for c in cases].count("stochastic_rewards") == 1
    for verdict, word in (("holds", report.CONFIRMED), ("violated", report.REFUTED)):
        rows = report._stochastic_reward_rows(
            {"stochastic_rewards": {"kind": "stochastic_rewards", "verdict": verdict, "detail": "d"}})
        assert [r["verdict"] for r in rows] == [word]


def test_the_mse_budget_row_quotes_the_paper_and_says_whose_reading_it_is():
    """The paper states no fixed-budget MSE comparison: the row must say it is the toolkit's
    reading, and every phrase it quotes must be the paper's, word for word."""
    from paper_text import paper_text

    text = re.sub(r"\s+", " ", paper_text()).replace("α -", "α-")
    source = report.MSE_BUDGET_SOURCE
    assert source.startswith("the toolkit's exact reading of")
    quotes = re.findall(r'"([^"]+)"', source)
    assert len(quotes) == 2
    for q in quotes:
        assert q in text, q
