"""Renderers of the findings: JSON (machine-readable), Markdown (a table), plain text (a terminal)."""

from __future__ import annotations

import json
import textwrap

from .findings import STATUSES, Finding

__all__ = ["SCHEMA", "summary", "to_json", "from_json", "to_markdown", "format_table"]

#: Identifier of the JSON layout written by :func:`to_json`.
SCHEMA = "upg-theory/proofs-findings/1"


def summary(findings) -> dict:
    """Counts of findings by status, with every status of :data:`STATUSES` present (in that order)."""
    counts = {s: 0 for s in STATUSES}
    for f in findings:
        counts[f.status] += 1
    return counts


def to_json(findings) -> str:
    """JSON document ``{"schema", "summary", "findings": [ {id, source, statement, method, status, detail} ]}``."""
    findings = list(findings)
    doc = {"schema": SCHEMA, "summary": summary(findings), "findings": [f.to_dict() for f in findings]}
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


def _summary_line(findings) -> str:
    counts = summary(findings)
    return f"{len(findings)} findings: " + ", ".join(f"{n} {s}" for s, n in counts.items())


def _md_cell(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\r", "").replace("\n", "<br>")


def to_markdown(findings) -> str:
    """A Markdown table, one row per finding, preceded by a one-line summary."""
    findings = list(findings)
    lines = [f"**{_summary_line(findings)}**", "",
             "| id | source | status | statement | method | detail |",
             "| --- | --- | --- | --- | --- | --- |"]
    for f in findings:
        cells = [f"`{f.id}`", _md_cell(f.source), f"**{f.status}**" if f.status != "verified" else f.status,
                 f"`{_md_cell(f.statement)}`" if f.statement else "", _md_cell(f.method), _md_cell(f.detail)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def format_table(findings, width: int = 120) -> str:
    """Plain-text table for a terminal.

    One line per finding (status, id, source); under every finding that is not ``verified`` (and
    under tabulated results) its detail, wrapped; a summary line at the end.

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
    if not findings:
        return _summary_line(findings) + "\n"
    w_status = max(len("status"), *(len(f.status) for f in findings))
    w_id = max(len("id"), *(len(f.id) for f in findings))
    w_src = max(16, width - w_status - w_id - 4)
    rule = "-" * width
    out = [f"{'status':<{w_status}}  {'id':<{w_id}}  source", rule]
    for f in findings:
        src = f.source if len(f.source) <= w_src else f.source[: w_src - 3] + "..."
        out.append(f"{f.status:<{w_status}}  {f.id:<{w_id}}  {src}")
        if f.detail and (f.status != "verified" or "\n" in f.detail):  # failures, and tables
            for para in f.detail.splitlines():
                out.extend(textwrap.wrap(para, width=width - 4, initial_indent="    ", subsequent_indent="    "))
    out.append(rule)
    out.append(_summary_line(findings))
    return "\n".join(out) + "\n"
