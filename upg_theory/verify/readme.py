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
    """One table cell of at most ``limit`` characters, shortened at a word boundary."""
    t = " ".join(str(text).split())
    if len(t) > limit:
        cut = t.rfind(" ", 0, limit)
        t = t[: cut if cut > 0 else limit - 1].rstrip(" ,;:") + " …"
    return t.replace("|", "\\|")


#: Words of the summary table that are not verdicts on a claim, with their meaning.
TABLE_WORDS = {
    "tally": "not a verdict: the row of the symbolic audit counts its claims by headline (and "
             "the readings of the claims read several ways by verdict)",
    "no significant difference": "a training claim whose test did not reject at its family's "
                                 "error rate; the shift the design could detect is given",
}


def _legend(summary) -> str:
    """The verdicts' legend plus a line for each non-verdict word the table uses."""
    used = {LEGACY.get(r["verdict"], r["verdict"]) for r in summary}
    extra = [f"- **{w}** — {m}" for w, m in TABLE_WORDS.items() if w in used]
    return "\n".join([legend_markdown(toolkit=True)] + extra)


def findings_table(doc: dict, limit: int = 220) -> str:
    """The legend of the verdicts, then a Markdown table of the summary rows of a ``results.json``."""
    meta = doc["meta"]
    lines = [f"From `upg-theory verify --seed {meta['seed']}{' --quick' if meta['quick'] else ''}` "
             f"(upg-theory {meta['versions'].get('upg-theory')}); the full tables are in the report.", "",
             _legend(doc["summary"]), "",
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
