"""Renderers of the findings: JSON (machine-readable), Markdown (a table), plain text (a terminal).

Every human-readable rendering prints the legend of the verdicts once, the findings on the
paper's claims with their tally -- claims counted by headline, and separately the readings of the
claims read several ways, counted by verdict -- and then, separately and outside that tally, the
toolkit-consistency checks (the float64 implementation against the audited expressions).
"""

from __future__ import annotations

import json
import textwrap

from .coverage import coverage_markdown, coverage_rows
from .findings import Finding
from .verdicts import HOLDS, legend_markdown, legend_text, tally

__all__ = ["SCHEMA", "summary", "readings_summary", "toolkit_summary", "paper_findings", "toolkit_findings", "tally_line",
           "to_json", "from_json", "to_markdown", "format_table"]

#: Identifier of the JSON layout written by :func:`to_json`.
SCHEMA = "upg-theory/proofs-findings/2"


def paper_findings(findings) -> list:
    """The findings on claims of the paper (``scope == "paper"``)."""
    return [f for f in findings if f.scope == "paper"]


def toolkit_findings(findings) -> list:
    """The toolkit-consistency findings (``scope == "toolkit"``), not claims of the paper."""
    return [f for f in findings if f.scope == "toolkit"]


def summary(findings) -> dict:
    """Tally of the paper's claims by verdict (every verdict present, kindest first)."""
    return tally(f.status for f in paper_findings(findings))


def readings_summary(findings) -> dict:
    """Tally by verdict of the readings of the paper's claims that carry several readings.

    A claim read several ways counts once in :func:`summary` (by its headline) and once per reading
    here, so a failing reading stays visible even when a kinder one heads the claim.
    """
    return tally(r.status for f in paper_findings(findings) for r in f.readings)


def toolkit_summary(findings) -> dict:
    """Tally of the toolkit-consistency checks by verdict."""
    return tally(f.status for f in toolkit_findings(findings))


def tally_line(findings, what: str = "claims of the paper") -> str:
    """``"N claims of the paper by headline: a holds, ...; R readings of the K claims read several ways: ..."``.

    The first part counts findings by headline (:func:`summary`); the second, present when some
    finding has readings, counts those readings by verdict (:func:`readings_summary`).
    """
    findings = list(findings)
    counts = tally(f.status for f in findings)
    line = f"{sum(counts.values())} {what} by headline: " + ", ".join(f"{n} {s}" for s, n in counts.items())
    several = [f for f in findings if f.readings]
    if several:
        rc = tally(r.status for f in several for r in f.readings)
        line += (f"; {sum(rc.values())} readings of the {len(several)} claims read several ways: "
                 + ", ".join(f"{n} {s}" for s, n in rc.items() if n))
    return line


def to_json(findings) -> str:
    """JSON ``{"schema", "summary", "readings_summary", "toolkit_summary", "findings": [...], "coverage": [...]}``.

    ``summary`` counts the paper's claims by headline, ``readings_summary`` the readings of the
    claims read several ways by verdict; each finding is :meth:`Finding.to_dict`; ``coverage`` is
    the table of :mod:`proofs_check.coverage` (every numbered item of the paper with the ids of
    these findings that audit it, or why it is not a claim).  :func:`from_json` reads files with
    or without it.
    """
    findings = list(findings)
    doc = {"schema": SCHEMA, "summary": summary(findings), "readings_summary": readings_summary(findings),
           "toolkit_summary": toolkit_summary(findings),
           "findings": [f.to_dict() for f in findings], "coverage": coverage_rows(f.id for f in findings)}
    return json.dumps(doc, indent=2, ensure_ascii=False)


def from_json(text: str) -> list:
    """Inverse of :func:`to_json` (also accepts a bare list of finding records).

    Raises
    ------
    ValueError
        If the text is not JSON of that shape or a record is invalid.
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"findings JSON is malformed: {exc}") from None
    records = doc.get("findings") if isinstance(doc, dict) else doc
    if not isinstance(records, list):
        raise ValueError("findings JSON must be a list or an object with a 'findings' list")
    return [Finding.from_dict(r) for r in records]


def _md_cell(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\r", "").replace("\n", "<br>")


def _md_rows(findings) -> list:
    lines = ["| id | source | verdict | statement | method | detail |", "| --- | --- | --- | --- | --- | --- |"]
    for f in findings:
        cells = [f"`{f.id}`", _md_cell(f.source), f.headline if f.status == HOLDS else f"**{f.headline}**",
                 f"`{_md_cell(f.statement)}`" if f.statement else "", _md_cell(f.method), _md_cell(f.detail)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def to_markdown(findings) -> str:
    """The legend, the tally, a table of the paper's claims, the toolkit-consistency table, and the
    coverage table (every numbered item of the paper and the findings that decide it)."""
    findings = list(findings)
    paper, toolkit = paper_findings(findings), toolkit_findings(findings)
    lines = [legend_markdown(), "", f"**{tally_line(paper)}**", ""] + _md_rows(paper)
    if toolkit:
        lines += ["", "**Toolkit consistency** (the float64 implementation against the audited expressions; "
                      f"not claims of the paper, not in the tally): {tally_line(toolkit, 'checks')}", ""]
        lines += _md_rows(toolkit)
    lines += ["", "**Coverage of the paper** (each item, the findings that decide it, or why it is "
                  "not a claim):", "", coverage_markdown(f.id for f in findings).rstrip("\n")]
    return "\n".join(lines) + "\n"


def _table_lines(findings, width: int) -> list:
    w_status = max(len("verdict"), *(len(f.headline) for f in findings))
    w_id = max(len("id"), *(len(f.id) for f in findings))
    w_src = max(16, width - w_status - w_id - 4)
    out = [f"{'verdict':<{w_status}}  {'id':<{w_id}}  source", "-" * width]
    for f in findings:
        src = f.source if len(f.source) <= w_src else f.source[: w_src - 3] + "..."
        out.append(f"{f.headline:<{w_status}}  {f.id:<{w_id}}  {src}")
        mixed = any(r.status != f.status for r in f.readings)
        if f.detail and (f.status != HOLDS or mixed or "\n" in f.detail):  # failures, readings, tables
            for para in f.detail.splitlines():
                out.extend(textwrap.wrap(para, width=width - 4, initial_indent="    ", subsequent_indent="    "))
    return out


def format_table(findings, width: int = 120) -> str:
    """Plain-text report for a terminal.

    The legend once; one line per claim of the paper (verdict, id, source) with the detail of
    every claim that does not simply hold; the tally by verdict; then the toolkit-consistency
    checks in their own section with their own count.

    Parameters
    ----------
    findings : iterable of Finding
    width : int
        Line width (at least 60).

    Raises
    ------
    ValueError
        If ``width`` is not an integer >= 60.
    """
    if not isinstance(width, int) or width < 60:
        raise ValueError(f"width must be an integer >= 60; got {width!r}")
    findings = list(findings)
    paper, toolkit = paper_findings(findings), toolkit_findings(findings)
    out = [legend_text(), ""]
    if paper:
        out += _table_lines(paper, width) + ["-" * width]
    out.append(tally_line(paper))
    if toolkit:
        out += ["", "Toolkit consistency (upg_theory.bounds against the audited expressions; not claims of "
                    "the paper, not in the tally above)"]
        out += _table_lines(toolkit, width) + ["-" * width, tally_line(toolkit, "toolkit checks")]
    return "\n".join(out) + "\n"
