"""The audit record: one :class:`Finding` per checked claim of the paper.

A finding names the claim (``id``, ``source``, ``statement``), says how it was decided
(``method``) and what was decided (``status``), with the particulars in ``detail`` -- for a step
that fails as printed, the corrected expression and whether the final result still stands.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

__all__ = ["STATUSES", "VERIFIED", "REFUTED", "VERIFIED_AFTER_CORRECTION", "NOT_CHECKABLE",
           "Finding"]

VERIFIED = "verified"
REFUTED = "refuted"
VERIFIED_AFTER_CORRECTION = "verified_after_correction"
NOT_CHECKABLE = "not_checkable"

#: The allowed values of :attr:`Finding.status`, in report order.
STATUSES = (VERIFIED, REFUTED, VERIFIED_AFTER_CORRECTION, NOT_CHECKABLE)

_ID_PATTERN = re.compile(r"^[a-z0-9_]+(\.[a-z0-9_]+)*$")


@dataclass(frozen=True)
class Finding:
    """The outcome of checking one claim or one displayed step of the paper.

    Attributes
    ----------
    id : str
        Stable dotted identifier, e.g. ``"theorem8.part3.eq39.line9"`` (lower case, digits, ``_``).
    source : str
        Where the claim is printed, numbered as in the paper, e.g. ``"eq. (39), Appendix G.1"``.
    statement : str
        The claim as a sympy-printable string (``Eq(...)``, ``Le(...)``, ...).
    method : str
        What decided the status, e.g. ``"cancel(together(lhs - rhs)) == 0"`` or
        ``"mpmath dense grid (50 digits, 1600 points)"``.
    status : str
        One of :data:`STATUSES`.
    detail : str
        Particulars: counterexample, corrected expression, whether the final result stands.

    Raises
    ------
    ValueError
        If ``status`` is not in :data:`STATUSES`, ``id`` is not a dotted lower-case name or a
        text field is not a string.
    """

    id: str
    source: str
    statement: str
    method: str
    status: str
    detail: str = ""

    def __post_init__(self):
        for name in ("id", "source", "statement", "method", "status", "detail"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"Finding.{name} must be a str; got {type(getattr(self, name)).__name__}")
        if self.status not in STATUSES:
            raise ValueError(f"Finding.status must be one of {', '.join(STATUSES)}; got {self.status!r}")
        if not _ID_PATTERN.match(self.id):
            raise ValueError(f"Finding.id must be dotted lower-case words; got {self.id!r}")

    def to_dict(self) -> dict:
        """Return the finding as a plain ``dict`` of its six fields."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "Finding":
        """Build a finding from :meth:`to_dict` output.

        Raises
        ------
        ValueError
            If a field is missing or invalid.
        """
        try:
            return cls(**{name: data[name] for name in
                          ("id", "source", "statement", "method", "status", "detail")})
        except KeyError as exc:
            raise ValueError(f"finding record lacks the field {exc.args[0]!r}") from None
