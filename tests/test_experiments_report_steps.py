"""The report's step-size table marks a choice left at an end of the points tried, and only that."""

from __future__ import annotations

from upg_theory.experiments import report


def _meta(optimizer="sgd", at_edge=""):
    steps = {"ugpomdp": {"factor": 1.0, "eta": 0.25, "at_edge": ""},       # 1 = old grid end, extended past
             "gpomdp_H": {"factor": 10.0, "eta": 2.5, "at_edge": at_edge}}
    return {"protocol": {"estimators": ["ugpomdp", "gpomdp_H"], "optimizer": optimizer,
                         "step_grid": [0.03, 0.1, 0.3, 1.0]},
            "instances": {"riverswim@g0.99": {"step_rule": "tuned", "steps": steps}}}


def test_a_choice_at_the_old_grid_end_that_was_extended_past_is_not_marked():
    row = report.step_table(_meta()).splitlines()[-1]
    assert "| 1 (0.25) |" in row and "| 10 (2.5) |" in row and "*" not in row


def test_a_choice_still_at_an_end_after_the_extensions_is_marked():
    row = report.step_table(_meta(at_edge="upper")).splitlines()[-1]
    assert "| 10* (2.5) |" in row and "| 1 (0.25) |" in row


def test_adam_states_its_learning_rate_rule_without_the_hessian_factor():
    p = {"step_rule": "tuned", "optimizer": "adam", "adam_grid": [0.003, 0.01, 0.03, 0.1, 0.3],
         "tuning_runs": 15, "step_grid": [0.1, 1.0]}
    text = report._step_text(p)
    assert "Adam" in text and "0.003, 0.01, 0.03, 0.1, 0.3" in text and "‖∇²J" not in text
    assert report.step_table(_meta(optimizer="adam")).startswith("Chosen Adam learning rate")
