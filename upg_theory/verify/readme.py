"""Regenerate the findings table of README.md from a ``results.json`` of ``upg-theory verify``.

Usage::

    python -m upg_theory.verify.readme upg-report/results.json README.md

The table is written between the markers ``<!-- findings:start -->`` and ``<!-- findings:end -->``
(atomically), so the README's numbers always come from a run anyone can repeat.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..jsonio import write_text_atomic
from ..verdicts import LEGACY, legend_markdown

__all__ = ["findings_table", "update_readme", "START", "END"]

START, END = "<!-- findings:start -->", "<!-- findings:end -->"


def _cell(text: str, limit: int) -> str:
    t = " ".join(str(text).split()).replace("|", "\\|")
    return t if len(t) <= limit else t[: limit - 1] + "…"


def findings_table(doc: dict, limit: int = 220) -> str:
    """The legend of the verdicts, then a Markdown table of the summary rows of a ``results.json``."""
    meta = doc["meta"]
    lines = [f"From `upg-theory verify --seed {meta['seed']}{' --quick' if meta['quick'] else ''}` "
             f"(upg-theory {meta['versions'].get('upg-theory')}); the full tables are in the report.", "",
             legend_markdown(toolkit=True), "",
             "| claim | source | verdict | numbers |", "|---|---|---|---|"]
    for r in doc["summary"]:
        verdict = LEGACY.get(r["verdict"], r["verdict"])  # results.json of earlier versions
        lines.append(f"| {_cell(r['claim'], 120)} | {_cell(r['source'], 60)} | **{verdict}** | "
                     f"{_cell(r['numbers'], limit)} |")
    return "\n".join(lines)


def update_readme(results_path, readme_path) -> None:
    """Replace the text between the findings markers of ``readme_path``."""
    doc = json.loads(Path(results_path).read_text())
    text = Path(readme_path).read_text()
    if START not in text or END not in text:
        raise ValueError(f"{readme_path}: markers {START} / {END} not found")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    write_text_atomic(readme_path, f"{head}{START}\n{findings_table(doc)}\n{END}{tail}")


if __name__ == "__main__":  # pragma: no cover - a two-line command
    if len(sys.argv) != 3:
        sys.exit("usage: python -m upg_theory.verify.readme RESULTS_JSON README_MD")
    update_readme(sys.argv[1], sys.argv[2])
