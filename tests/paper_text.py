"""The paper's text for the tests that check quotations and coverage against it.

The paper is not part of the repository. It is read from ``paper/`` inside the checkout or from
``../shared/paper/`` beside it (where DESIGN.md keeps it); a test that needs it is skipped, with
the places it looked in, when neither holds it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

PAPER_NAME = "unbiased-policy-gradient-random-horizon.txt"
_ROOT = Path(__file__).resolve().parents[1]
#: Where the paper's text is looked for, in order.
PAPER_PLACES = (_ROOT / "paper" / PAPER_NAME, _ROOT.parent / "shared" / "paper" / PAPER_NAME)


def paper_text() -> str:
    """The paper's text as stored (skips the calling test when it is not available)."""
    for place in PAPER_PLACES:
        if place.is_file():
            return place.read_text(encoding="utf-8")
    pytest.skip(f"the paper's text is not at {', '.join(map(str, PAPER_PLACES))}")
