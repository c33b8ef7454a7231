"""One critical value per case everywhere: the summary quotes a case's z with that case's critical value.

Each (MDP, estimator) case of ``verify`` z-tests Monte Carlo against the exact moments with its own
Bonferroni critical value, which depends on the MDP's size. The summary row of an estimator quotes
the case closest to rejection (largest |z| / critical) with its own critical value and MDP, the
pair its row of the section table shows, never a critical value of another case.
"""

from __future__ import annotations

import re

from upg_theory.verify import report


def _case(mdp, z, crit):
    return {"estimator": "ugpomdp", "label": "ugpomdp", "mdp": mdp, "unbiased": True,
            "exact": {"bias_rel": 1e-16, "mean": [0.0, 0.0]}, "mc": {"n": 1000},
            "test": {"verdict": "consistent", "max_abs_z": z, "critical_z": crit, "rejected": []}}


def test_the_summary_quotes_the_z_and_critical_value_of_one_and_the_same_case():
    # the largest |z| (2.9) is on the MDP with the larger critical value; the smallest critical value
    # (4.56) belongs to another MDP: quoting the two together would mix two cases
    rs = [_case("small", 2.0, 4.56), _case("large", 2.9, 4.91), _case("mid", 1.0, 4.70)]
    row = report._unbiased_row("ugpomdp", rs)
    quoted = re.search(r"max \|z\| = ([\d.]+) \(critical ([\d.]+), MDP (\w+)\)", row["numbers"])
    assert quoted, row["numbers"]
    z, crit, mdp = float(quoted[1]), float(quoted[2]), quoted[3]
    case = next(r for r in rs if r["mdp"] == mdp)
    assert (z, crit) == (case["test"]["max_abs_z"], case["test"]["critical_z"]) == (2.9, 4.91)
    assert "4.56" not in row["numbers"]


def test_the_case_closest_to_rejection_is_chosen_by_z_over_its_critical_value():
    rs = [_case("a", 3.0, 6.0), _case("b", 2.8, 4.0)]          # 0.5 against 0.7: b is closer
    assert "max |z| = 2.80 (critical 4.00, MDP b)" in report._unbiased_row("ugpomdp", rs)["numbers"]
    nan = float("nan")
    assert "no z-test" in report._unbiased_row("ugpomdp", [_case("a", nan, 4.0)])["numbers"]
