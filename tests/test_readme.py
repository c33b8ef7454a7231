"""The README's Python examples run as printed and say what the README says they say."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_the_two_setup_commands_and_ci_runs_the_test_one():
    text = README.read_text()
    assert "pip install -e . && upg-theory verify" in text
    assert 'pip install -e ".[test]" && python -m pytest' in text
    ci = (README.parent / ".ci" / "run").read_text()
    assert 'python -m pip install --quiet -e ".[test]"' in ci and "python -m pytest" in ci


def test_readme_quick_start_runs_and_shows_an_unbiased_estimator(capsys):
    ns: dict = {}
    exec(compile(_python_blocks()[0], "README quick-start", "exec"), ns)
    # exact mean vs exact gradient: two solves of condition ~1/(1-gamma) = 10, so rounding level
    assert abs(ns["m"].mean - ns["G"]).max() < 1e-12
    assert 0 < ns["m"].second_moment <= ns["nu"]


def test_readme_custom_estimator_is_rejected_as_biased(capsys):
    from upg_theory import estimators

    ns: dict = {}
    try:
        exec(compile(_python_blocks()[1], "README custom estimator", "exec"), ns)
        out = capsys.readouterr().out
        assert out.startswith("reject at FWER 0.001")
    finally:
        estimators._REGISTRY.pop("double_discount", None)
        estimators._PARAMS.pop("double_discount", None)
