"""The README's Python examples run as printed and say what the README says they say."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_the_two_setup_commands_and_ci_runs_the_test_one():
    import subprocess

    text = README.read_text()
    lines = [ln for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S)
             for ln in block.splitlines()]
    verify = [ln for ln in lines if 'pip install -e ".[fast]" && upg-theory verify' in ln]
    tests = [ln for ln in lines if 'pip install -e ".[test]" && python -m pytest' in ln]
    assert len(verify) == 1 and len(tests) == 1
    venvs = [re.match(r"python3 -m venv (\S+) ", ln).group(1) for ln in verify + tests]
    assert venvs[0] != venvs[1]          # the two commands do not share an environment
    ci = README.parent / ".ci" / "run"
    assert "export " not in ci.read_text()   # no variable the README does not give
    # .ci/run extracts exactly the README's test line and runs it
    extract = subprocess.run(["bash", "-c", "sed -n '/^```bash$/,/^```$/p' README.md | grep -F "
                              "'pip install -e \".[test]\"' | head -n 1"],
                             cwd=README.parent, capture_output=True, text=True, check=True)
    assert extract.stdout.strip() == tests[0]
    assert "sed -n '/^```bash$/,/^```$/p' README.md" in ci.read_text()


def test_readme_quick_start_runs_and_shows_an_unbiased_estimator(capsys):
    ns: dict = {}
    exec(compile(_python_blocks()[0], "README quick-start", "exec"), ns)
    # exact mean vs exact gradient: two solves of condition ~1/(1-gamma) = 10, so rounding level
    assert abs(ns["m"].mean - ns["G"]).max() < 1e-12
    assert 0 < ns["m"].second_moment <= ns["nu"]


_FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", flags=re.S | re.M)


def _examples_with_output() -> list[tuple[str, str]]:
    """Every ``python`` block directly followed by a ``text`` block: (code, printed output)."""
    text = README.read_text()
    blocks = [(m.group(1), m.group(2), m.start(), m.end()) for m in _FENCE.finditer(text)]
    return [(b1, b2) for (l1, b1, _, e1), (l2, b2, s2, _) in zip(blocks, blocks[1:])
            if l1 == "python" and l2 == "text" and not text[e1:s2].strip()]


def test_readme_has_the_three_worked_examples_of_testing_your_own_estimator():
    examples = _examples_with_output()
    assert len(examples) >= 3
    code = "".join(c for c, _ in examples)
    for needle in ("baseline=", "DiscreteHorizon", "enumerate_moments", "assert_unbiased"):
        assert needle in code


@pytest.mark.parametrize("index", range(len(_examples_with_output())))
def test_readme_example_prints_what_the_readme_shows(index, capsys):
    """The README's output blocks come from running its code (seeded, machine-independent)."""
    code, shown = _examples_with_output()[index]
    exec(compile(code, f"README example {index + 1}", "exec"), {})
    assert capsys.readouterr().out == shown


def test_findings_table_cells_are_shortened_at_word_boundaries():
    from upg_theory.verify.readme import _cell

    text = "alpha beta gamma delta epsilon | zeta"
    short = _cell(text, 20)
    assert short == "alpha beta gamma …"          # never "delt…"
    assert len(short) <= 20
    assert _cell(text, 100) == text.replace("|", "\\|")


def test_the_findings_legend_explains_every_verdict_word_its_table_uses():
    from upg_theory.verify.readme import END, START, TABLE_WORDS, findings_table

    block = README.read_text().split(START, 1)[1].split(END, 1)[0]
    used = set(re.findall(r"^\|[^\n]*\| \*\*([^*]+)\*\* \|", block, flags=re.M))
    legend = set(re.findall(r"^- \*\*([^*]+)\*\* —", block, flags=re.M))
    assert used and used <= legend, used - legend
    # the generator adds a non-verdict word's line exactly when a row uses it (power check)
    doc = {"meta": {"seed": 0, "quick": False, "versions": {}},
           "summary": [{"claim": "c", "source": "s", "verdict": "no significant difference",
                        "numbers": "n"}]}
    assert f"- **no significant difference** — {TABLE_WORDS['no significant difference']}" \
        in findings_table(doc)
    assert "- **tally**" not in findings_table(doc)
