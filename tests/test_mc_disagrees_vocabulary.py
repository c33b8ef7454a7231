"""One word per meaning: a Monte Carlo interval missing the exact value is ``mc_disagrees``.

"inconsistent" is the paper's word alone (two statements of the paper disagree, Section
upg_theory.verdicts); the measurement verdict of a check whose Monte Carlo interval misses the
exact value is ``mc_disagrees`` ("Monte Carlo disagrees"), a toolkit error. Results written by
earlier versions, which used "inconsistent" for it, still load with today's word.
"""

from __future__ import annotations

import numpy as np
import pytest

from upg_theory import verdicts
from upg_theory.checks import result
from upg_theory.checks.result import (MC_DISAGREES, CheckResult, claim_verdict, combine_verdicts,
                                      measurement_verdict)
from upg_theory.verify import report


def test_the_monte_carlo_verdict_has_its_own_word_and_maps_to_toolkit_error():
    assert MC_DISAGREES == "mc_disagrees" and MC_DISAGREES in result.VERDICTS
    assert verdicts.INCONSISTENT not in result.VERDICTS      # the paper's word is not a measurement word
    assert claim_verdict(MC_DISAGREES) == verdicts.TOOLKIT_ERROR
    assert combine_verdicts(["holds", MC_DISAGREES, "inconclusive"]) == MC_DISAGREES
    assert combine_verdicts(["counterexample", MC_DISAGREES]) == "counterexample"


def test_results_of_earlier_versions_load_with_todays_word():
    old = CheckResult("second_moment_bound", {}, {"n": 1}, "inconsistent")   # as stored before
    assert old.verdict == MC_DISAGREES and old.to_dict()["verdict"] == MC_DISAGREES
    assert measurement_verdict("inconsistent") == MC_DISAGREES and measurement_verdict("holds") == "holds"
    assert claim_verdict("inconsistent") == verdicts.TOOLKIT_ERROR
    assert combine_verdicts(["holds", "inconsistent"]) == MC_DISAGREES
    assert report._section_word("inconsistent") == MC_DISAGREES    # section tables of an old results.json
    with pytest.raises(ValueError, match="verdict"):
        CheckResult("x", {}, {}, "no such word")


def test_the_report_legend_explains_mc_disagrees_and_gives_inconsistent_one_meaning():
    (_, summary_words), (_, section_words) = report.VERDICT_LEGEND
    summary_words, section_words = dict(summary_words), dict(section_words)
    assert summary_words[verdicts.INCONSISTENT] == verdicts.LEGEND[verdicts.INCONSISTENT]
    assert "inconsistent" not in section_words
    assert section_words[MC_DISAGREES].startswith("Monte Carlo disagrees")
    lines = report._legend_section()
    assert sum(line.startswith("- `inconsistent`") for line in lines) == 1
    assert sum(line.startswith("- `mc_disagrees`: Monte Carlo disagrees") for line in lines) == 1


def test_a_second_moment_check_whose_interval_misses_the_exact_value_says_mc_disagrees(monkeypatch):
    """Power check of the word: a sampler whose E||g||^2 is twice the exact one is caught as mc_disagrees."""
    import dataclasses

    from tabular_mdps import SoftmaxPolicy
    from upg_theory import checks
    from upg_theory.checks import bound_check
    from upg_theory.checks.instances import single_state_mdp

    mdp, pol = single_state_mdp(2, 0.5), SoftmaxPolicy(np.array([[0.3, -0.2]]))
    # the check's interval is at its default level (the z-test at 1 - level): seeded, one test
    honest = checks.second_moment_check(mdp, pol, "ugpomdp", n_mc=20000, rng=0)
    assert honest.verdict == "holds", honest.detail
    real = bound_check.make_estimator

    class Biased:
        def __init__(self, est):
            self.est = est

        def monte_carlo(self, *a, **k):
            mc = self.est.monte_carlo(*a, **k)
            return dataclasses.replace(mc, second_moment=2 * mc.second_moment)

    monkeypatch.setattr(bound_check, "make_estimator", lambda *a: Biased(real(*a)))
    biased = checks.second_moment_check(mdp, pol, "ugpomdp", n_mc=20000, rng=0)
    assert biased.verdict == MC_DISAGREES and claim_verdict(biased.verdict) == verdicts.TOOLKIT_ERROR
    assert "misses the exact value" in biased.detail
