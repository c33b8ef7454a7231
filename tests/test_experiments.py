"""The training experiments: the statistic (power and null), determinism, resume and the CLI."""

from __future__ import annotations

import filecmp
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tabular_mdps import SoftmaxPolicy, chain, evaluate, random_mdp
from upg_theory.experiments import (ESTIMATORS, EstimatorConfig, ExperimentMDP, Protocol,
                                    prepare_instance, run_experiments, train)
from upg_theory.experiments import claims, curves, paired, ranking, verdicts
from upg_theory.experiments.claims import Claim

#: Family-wise level of every claim (the protocol's default).
ALPHA = 0.05


def _tiny_mdp():
    return ExperimentMDP("tiny", random_mdp(4, 2, gamma=0.9, rng=np.random.default_rng(7)), "tiny")


def _tiny_protocol(**kw):
    labels = ("gpomdp_H", "ugpomdp", "alpha_ugpomdp_0.5")
    base = dict(iterations=6, batch_size=4, runs=10, gammas=(0.9,), grid=11,
                estimators=tuple(e for e in ESTIMATORS if e.label in labels))
    base.update(kw)
    return Protocol(**base)


def _train_many(inst, cfg, K, m, root, R=10):
    est = cfg.make(inst.gamma)
    J, inter = [], []
    for child in np.random.SeedSequence(root).spawn(R):
        tr = train(inst.mdp, inst.theta0, est, inst.eta, K, m, child)
        J.append(tr.J)
        inter.append(tr.interactions)
    return np.array(J), np.array(inter)


# ----------------------------------------------------------------------------- statistics
def test_holm_adjusted_pvalues_match_the_step_down_rule_by_hand():
    # sorted p: 0.005, 0.01, 0.03, 0.04 -> 4*0.005, 3*0.01, 2*0.03, max(1*0.04, 0.06)
    adj = paired.holm([0.01, 0.04, 0.03, 0.005])
    assert np.array_equal(adj, np.array([0.03, 0.06, 0.06, 0.02]))


def test_auc_interactions_is_the_integral_of_the_step_curve():
    rng = np.random.default_rng(3)
    Jn = rng.standard_normal((3, 6))
    inc = rng.integers(1, 9, size=(3, 5))
    inter = np.concatenate([np.zeros((3, 1), dtype=int), np.cumsum(inc, axis=1)], axis=1)
    B = int(inter[:, -1].min()) - 1
    # brute force: the value in force on each unit interval [t, t+1) of integer budgets
    brute = np.array([np.mean([Jn[i, np.searchsorted(inter[i], t, side="right") - 1]
                               for t in range(B)]) for i in range(3)])
    # the two are sums of the same few products: rounding level
    assert np.allclose(curves.auc_interactions(Jn, inter, B), brute, rtol=1e-12, atol=1e-12)


def test_auc_iterations_of_a_linear_ramp_is_one_half():
    # trapezoid rule is exact for a linear curve from 0 to 1
    assert curves.auc_iterations(np.linspace(0.0, 1.0, 11)) == pytest.approx(0.5, abs=1e-15)


def test_tost_declares_identical_samples_equivalent_and_shifted_ones_different():
    a = np.linspace(0.0, 1.0, 10)
    p_eq, p_out = paired.tost_p(a, a + 1e-3 * np.sin(np.arange(10)), margin=0.05)
    assert p_eq < 1e-6 and p_out == 1.0
    p_eq, p_out = paired.tost_p(a + 0.5 + 1e-3 * np.cos(np.arange(10)), a, margin=0.05)
    assert p_eq == 1.0 and p_out < 1e-6


def test_verdict_vocabulary_comes_from_one_place_and_keeps_not_significant_apart():
    assert len(set(verdicts.EXPERIMENT_VERDICTS)) == 4
    assert verdicts.NOT_SIGNIFICANT != verdicts.REFUTED
    assert verdicts.combine([verdicts.HOLDS, verdicts.NOT_SIGNIFICANT]) == verdicts.NOT_SIGNIFICANT
    assert verdicts.combine([verdicts.NOT_SIGNIFICANT, verdicts.REFUTED]) == verdicts.REFUTED


# ----------------------------------------------------------------------------- training
def test_training_records_exact_J_and_counts_every_sampled_transition():
    inst = prepare_instance("chain", chain(4, gamma=0.9, small_reward=0.005, large_reward=1.0), 0.9)
    cfg = EstimatorConfig("g3", "gpomdp", horizon=3)
    tr = train(inst.mdp, inst.theta0, cfg.make(0.9), inst.eta, K=5, m=7, seed=1)
    assert tr.J[0] == pytest.approx(evaluate(inst.mdp, SoftmaxPolicy(inst.theta0)).J, rel=0, abs=0)
    # a fixed horizon H = 3 visits exactly 3 state-action pairs per trajectory
    assert np.array_equal(tr.interactions, 3 * 7 * np.arange(6))


def test_power_gpomdp_with_horizon_2_is_found_worse_than_ugpomdp():
    """The statistic's power check: truncation at H = 2 (gamma = 0.95) is a large bias."""
    mdp = chain(5, gamma=0.95, small_reward=0.005, large_reward=1.0)
    inst = prepare_instance("chain5", mdp, 0.95)
    short = EstimatorConfig("gpomdp_2", "gpomdp", horizon=2)
    ug = next(e for e in ESTIMATORS if e.label == "ugpomdp")
    data = {inst.key: {"gpomdp_2": _train_many(inst, short, 20, 8, root=11),
                       "ugpomdp": _train_many(inst, ug, 20, 8, root=11)}}
    claim = Claim("power", "UGPOMDP outperforms GPOMDP(H=2)", "test", "superiority", "iterations",
                  lambda g: [("ugpomdp", "gpomdp_2")])
    res = claims.evaluate_claim(claim, [inst], data, alpha_fw=ALPHA)
    assert res.verdict == verdicts.HOLDS, res.rows
    assert res.rows[0]["p_holm"] <= ALPHA and res.rows[0]["mean_diff"] > 0


def test_null_an_estimator_against_itself_is_not_declared_better_beyond_the_level():
    """Null check: UGPOMDP vs UGPOMDP on independent seeds, 20 repetitions of the 10-vs-10 test.

    The Mann-Whitney test is exact under this null (two independent samples of one law), so each
    repetition rejects with probability <= ALPHA; P(Binom(20, 0.05) >= 5) = 0.0026, so more than
    4 rejections would mean the test is anti-conservative.
    """
    inst = prepare_instance("tiny", _tiny_mdp().mdp, 0.9)
    ug = next(e for e in ESTIMATORS if e.label == "ugpomdp")
    claim = Claim("null", "UGPOMDP outperforms UGPOMDP", "test", "superiority", "iterations",
                  lambda g: [("a", "b")])
    rejections = 0
    for rep in range(20):
        data = {inst.key: {"a": _train_many(inst, ug, 3, 2, root=1000 + 2 * rep),
                           "b": _train_many(inst, ug, 3, 2, root=1001 + 2 * rep)}}
        res = claims.evaluate_claim(claim, [inst], data, alpha_fw=ALPHA)
        rejections += res.verdict != verdicts.NOT_SIGNIFICANT
    assert rejections <= 4


def test_not_significant_is_reported_as_such_not_as_refuted():
    inst = prepare_instance("tiny", _tiny_mdp().mdp, 0.9)
    ug = next(e for e in ESTIMATORS if e.label == "ugpomdp")
    same = _train_many(inst, ug, 4, 4, root=5)
    claim = Claim("same", "x", "test", "superiority", "iterations", lambda g: [("a", "b")])
    res = claims.evaluate_claim(claim, [inst], {inst.key: {"a": same, "b": same}}, alpha_fw=ALPHA)
    assert res.verdict == verdicts.NOT_SIGNIFICANT
    assert res.rows[0]["p_holm"] == 1.0


def test_three_way_ranking_orders_by_the_bound_are_those_of_nu_times_expected_horizon():
    from upg_theory import bounds

    cfgs = {e.label: e for e in ESTIMATORS}
    g = 0.99
    # eq. (29) as printed and Lemma 1: UGPOMDP 3/(1-g)^3 * 1/(1-g); Q-PGT 2/(1-g)^4 * 1/(1-g)
    assert ranking.bound_criterion(cfgs["ugpomdp"], g) == pytest.approx(3 / (1 - g) ** 4, rel=1e-12)
    assert ranking.bound_criterion(cfgs["qpgt"], g) == pytest.approx(2 / (1 - g) ** 5, rel=1e-12)
    assert ranking.bound_criterion(cfgs["gpomdp_H"], g) is None
    assert bounds.nu("ugpomdp", g) == pytest.approx(3 / (1 - g) ** 3, rel=1e-12)


def test_kendall_tau_of_identical_orders_is_one_and_of_reversed_is_minus_one():
    x = {"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0}
    assert ranking.kendall(x, x)["tau"] == pytest.approx(1.0)
    r = ranking.kendall(x, {k: -v for k, v in x.items()})
    assert r["tau"] == pytest.approx(-1.0) and len(r["discordant"]) == 6


# ----------------------------------------------------------------------------- determinism
@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("exp")
    proto = _tiny_protocol()
    outs = {}
    for name, jobs in (("a", 1), ("b", 1), ("c", 2)):
        run_experiments(base / name, seed=3, jobs=jobs, protocol=proto, mdps=[_tiny_mdp()],
                        quiet=True, figures=False)
        outs[name] = base / name
    return base, proto, outs


def _data_files(folder: Path) -> list[Path]:
    return sorted(p.relative_to(folder) for p in folder.rglob("*")
                  if p.is_file() and p.suffix in (".npz", ".csv", ".json", ".md"))


def _assert_same_files(x: Path, y: Path):
    fx, fy = _data_files(x), _data_files(y)
    assert fx == fy and fx
    diff = [str(f) for f in fx if not filecmp.cmp(x / f, y / f, shallow=False)]
    assert not diff, diff


def test_same_seed_gives_byte_identical_data_files(tiny_runs):
    _, _, outs = tiny_runs
    _assert_same_files(outs["a"], outs["b"])


def test_results_do_not_depend_on_the_number_of_jobs(tiny_runs):
    _, _, outs = tiny_runs
    _assert_same_files(outs["a"], outs["c"])


def test_another_seed_gives_other_curves(tiny_runs, tmp_path):
    _, proto, outs = tiny_runs
    run_experiments(tmp_path, seed=4, protocol=proto, mdps=[_tiny_mdp()], quiet=True, figures=False)
    f = Path("data") / "statistics.csv"
    assert (tmp_path / f).read_text() != (outs["a"] / f).read_text()


def test_interrupted_run_resumes_and_gives_the_uninterrupted_result(tiny_runs, tmp_path):
    _, proto, outs = tiny_runs
    with pytest.raises(KeyboardInterrupt):
        run_experiments(tmp_path, seed=3, protocol=proto, mdps=[_tiny_mdp()], quiet=True,
                        figures=False, stop_after=7)
    assert len(list((tmp_path / "runs").glob("*.npz"))) == 7
    s = run_experiments(tmp_path, seed=3, protocol=proto, mdps=[_tiny_mdp()], quiet=True,
                        figures=False)
    assert s["counts"] == {"reused": 7, "computed": 3 * 10 - 7}
    _assert_same_files(outs["a"], tmp_path)


def test_a_changed_protocol_does_not_reuse_stale_run_files(tiny_runs, tmp_path):
    _, proto, _ = tiny_runs
    run_experiments(tmp_path, seed=3, protocol=proto, mdps=[_tiny_mdp()], quiet=True, figures=False)
    longer = _tiny_protocol(iterations=proto.iterations + 1)
    s = run_experiments(tmp_path, seed=3, protocol=longer, mdps=[_tiny_mdp()], quiet=True,
                        figures=False)
    assert s["counts"]["reused"] == 0


def test_the_power_design_is_read_at_each_instances_pilot_sd_from_its_tuning_runs(tiny_runs):
    # recomputed from instances.json's own parts: the chosen steps' pilot SDs, pooled
    base, proto, outs = tiny_runs
    meta = json.loads((outs["a"] / "instances.json").read_text())
    by = meta["design"]["by_instance"]
    assert set(by) == set(meta["instances"])
    for key, row in by.items():
        steps = meta["instances"][key]["steps"]
        assert steps and all(s["pilot_sd"] >= 0 for s in steps.values())
        sd = np.sqrt(np.mean([s["pilot_sd"] ** 2 for s in steps.values()]))
        assert row["pilot_sd"] == pytest.approx(sd, rel=1e-12)   # the same sums, reordered
    md = (outs["a"] / "EXPERIMENTS.md").read_text()
    assert "## Power by instance" in md and "| instance | pilot SD |" in md


def test_findings_cover_every_claim_with_a_verdict_per_instance(tiny_runs):
    import json

    _, _, outs = tiny_runs
    found = json.loads((outs["a"] / "findings.json").read_text())
    names = {f["name"] for f in found}
    assert {"fig3.unbiased_outperform_gpomdp", "fig3.alpha05_outperforms_ugpomdp",
            "sec4.2.bound_ranking_predicts_training"} <= names
    for f in found:
        assert f["verdict"] in verdicts.EXPERIMENT_VERDICTS
    fig3 = next(f for f in found if f["name"] == "fig3.unbiased_outperform_gpomdp")
    assert set(fig3["numbers"]["instances"]) == {"tiny@g0.9"}
    # claims whose estimators were not run cannot be checked
    fig5 = next(f for f in found if f["name"] == "fig5.ugpomdp_outperforms_rpg_qpgt")
    assert fig5["verdict"] == verdicts.NOT_CHECKABLE


def test_learning_curve_figure_draws_every_requested_estimator(tmp_path):
    from figures.learning_curves import learning_curves_figure
    from figures.output import write_figure

    x = np.arange(4.0)
    c = {"mean": x, "low": x - 1, "high": x + 1}
    fig = learning_curves_figure([{"title": "t", "x": x, "curves": {"ugpomdp": c, "rpg": c}}],
                                 ["ugpomdp", "rpg", "qpgt"], {"ugpomdp": "UGPOMDP"})
    assert [ln.get_label() for ln in fig.axes[0].get_lines()] == ["UGPOMDP", "rpg"]
    (png,) = write_figure(fig, tmp_path, "learning_test", formats=("png",))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------- CLI
@pytest.mark.parametrize("argv, needle", [
    (["--jobs", "0"], "--jobs"),
    (["--seed", "-1"], "--seed"),
    (["--mdp", "no-such-file.npz"], "no-such-file.npz"),
])
def test_cli_experiments_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, argv, needle):
    from upg_theory.cli import main

    out = tmp_path / "out"
    code = main(["experiments", "--out", str(out), *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err
    assert not out.exists()


def test_cli_experiments_output_path_that_is_a_file_is_bad_input(tmp_path, capsys):
    from upg_theory.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    code = main(["experiments", "--quick", "--out", str(f)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and str(f) in err


def _md_table(text: str, header: str) -> str:
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(header))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end])


@pytest.mark.slow
def test_cli_experiments_quick_writes_everything_and_the_readme_shows_its_tables(tmp_path, capsys):
    from upg_theory.cli import main

    assert main(["experiments", "--quick", "--quiet", "--jobs", "2", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "EXPERIMENTS.md").exists() and (tmp_path / "findings.json").exists()
    from upg_theory.experiments.outputs import FIGURE_GROUPS

    # every figure group at each of the two γ of --quick
    assert len(list((tmp_path / "figures").glob("learning_*.png"))) == 2 * len(FIGURE_GROUPS)
    assert (tmp_path / "data" / "curves_riverswim_g0.99_interactions.csv").exists()
    md = (tmp_path / "EXPERIMENTS.md").read_text()
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for header in ("| MDP | γ |", "| claim | reading | source |", "| instance | pilot SD |"):
        assert _md_table(md, header) in readme


@given(st.lists(st.integers(0, 5), min_size=1, max_size=40), st.sampled_from([1.0, 0.5, 1e-3]))
def test_average_ranks_are_scipy_rankdata_including_ties(values, scale):
    from scipy import stats

    x = np.asarray(values, dtype=float) * scale   # few distinct values: many ties
    assert np.array_equal(paired.average_ranks(x), stats.rankdata(x))


def test_average_ranks_power_check_a_tie_ranked_in_order_differs():
    # two equal values must share rank 1.5; ranking them 1 and 2 is what the check must catch
    assert paired.average_ranks([3.0, 3.0, 7.0]).tolist() == [1.5, 1.5, 3.0]


def test_report_and_instances_file_state_the_step_of_every_estimator_and_its_rule(tiny_runs):
    import json

    _, proto, outs = tiny_runs
    meta = json.loads((outs["a"] / "instances.json").read_text())
    inst = meta["instances"]["tiny@g0.9"]
    assert inst["step_rule"] == "tuned" and set(inst["steps"]) == set(proto.labels())
    for s in inst["steps"].values():
        # the grid, and the ladder points added beyond an end that was chosen (stepsize doc)
        tried = [c for c, _ in s["tuning_scores"]]
        assert set(proto.step_grid) <= set(tried) and s["factor"] in tried
        assert s["at_edge"] in ("", "upper", "lower")
    md = (outs["a"] / "EXPERIMENTS.md").read_text()
    assert "## Step sizes" in md and "rule *tuned*" in md


def test_a_margin_tests_no_difference_on_an_underpowered_instance_says_so():
    from upg_theory.experiments import report

    row = {"instance": "x@g0.99", "a": "ugpomdp", "b": "gpomdp_2H", "checkable": True,
           "mean_a": 0.4, "mean_b": 0.41, "mean_diff": -0.01, "ci95_low": -0.1, "ci95_high": 0.08,
           "rank_biserial": 0.0, "detectable_shift": 0.2, "p_holm": 0.3, "p_holm_against": 1.0,
           "decided_by": "for",
           "verdict": verdicts.NOT_SIGNIFICANT}

    def table(kind, flagged, verdict=verdicts.NOT_SIGNIFICANT):
        d = {"inputs": {"kind": kind, "reading": "per iteration"}, "rows": [dict(row, verdict=verdict)]}
        return report._comparison_table(d, frozenset(flagged))

    assert "underpowered" in table("noninferiority", {"x@g0.99"})
    assert "underpowered" in table("equivalence", {"x@g0.99"})
    assert "underpowered" not in table("noninferiority", set())
    assert "underpowered" not in table("superiority", {"x@g0.99"})     # rank test: any spread
    assert "underpowered" not in table("noninferiority", {"x@g0.99"}, verdicts.HOLDS)
