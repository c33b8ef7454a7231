"""The audit record: one :class:`Finding` per printed claim of the paper.

A finding names the claim (``id``, ``source``, ``statement``), says how it was decided
(``method``) and what was decided (``status``, one word of :data:`~proofs_check.verdicts.VERDICTS`),
with the particulars in ``detail`` -- for a step that fails as printed, the corrected expression
and whether the final result still stands.  A claim with several natural readings (e.g. two
horizons) carries one :class:`Reading` each; its ``status`` (the headline) follows
:func:`headline_status`: a reading that is the paper's own explicit statement (``explicit``, a
sentence or display the paper prints) and fails sets the headline; otherwise the kindest reading
does.  Kinder readings stay visible beside a failing explicit one.
``scope`` separates claims of the paper (``"paper"``, counted in its tally) from checks of the
toolkit against itself (``"toolkit"``).
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

from .verdicts import (HOLDS, HOLDS_LOOSELY, INCONSISTENT, MISPRINT, NOT_CHECKABLE, REFUTED, VERDICTS,
                       kindest)

__all__ = ["headline_status", "STATUSES", "HOLDS", "HOLDS_LOOSELY", "MISPRINT", "INCONSISTENT", "REFUTED", "NOT_CHECKABLE",
           "SCOPES", "LEGACY_STATUS", "Reading", "Finding"]

#: The allowed values of :attr:`Finding.status`, kindest first (report order).
STATUSES = VERDICTS
#: ``scope`` values: a claim of the paper, or the toolkit checked against the audit.
SCOPES = ("paper", "toolkit")
#: Status words of earlier ``findings.json`` files and their meaning today.
LEGACY_STATUS = {"verified": HOLDS, "verified_after_correction": MISPRINT}  # (a subset of verdicts.LEGACY)

_ID_PATTERN = re.compile(r"^[a-z0-9_]+(\.[a-z0-9_]+)*$")
_FIELDS = ("id", "source", "statement", "method", "status", "detail", "readings", "factor", "instances",
           "scope")


def headline_status(readings) -> str:
    """The headline verdict of a finding with several readings.

    A decided non-``holds`` verdict of a reading marked ``explicit`` (the paper's own printed
    sentence or display) sets the headline -- the least kind of them when several explicit
    readings fail.  Otherwise the headline is the kindest reading's (:func:`kindest`).

    Parameters
    ----------
    readings : iterable of Reading

    Returns
    -------
    str
        One of :data:`STATUSES`.

    Raises
    ------
    ValueError
        If ``readings`` is empty.
    """
    readings = tuple(readings)
    failing = [r.status for r in readings if r.explicit and r.status not in (HOLDS, NOT_CHECKABLE)]
    if failing:
        return max(failing, key=VERDICTS.index)
    return kindest(r.status for r in readings)


def _check_status(owner: str, status) -> None:
    if status not in STATUSES:
        raise ValueError(f"{owner}.status must be one of {', '.join(STATUSES)}; got {status!r}")


@dataclass(frozen=True)
class Reading:
    """One natural reading of a printed claim and its verdict.

    Attributes
    ----------
    label : str
        The reading, e.g. ``"E[H] as stated in the proof, 2/(1-gamma)"``.
    status : str
        One of :data:`STATUSES`.
    detail : str
        The numbers that decide it.
    factor : str
        For ``holds_loosely``: the factor / slack by which the printed value is relaxed.
    explicit : bool
        True when the reading is the paper's own explicit statement (a sentence or display it
        prints, quoted in the label); False for a reading the audit adds (a kinder or a stricter
        interpretation).  A failing explicit reading sets the finding's headline.
    """

    label: str
    status: str
    detail: str = ""
    factor: str = ""
    explicit: bool = False

    def __post_init__(self):
        for name in ("label", "status", "detail", "factor"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"Reading.{name} must be a str")
        if not isinstance(self.explicit, bool):
            raise ValueError("Reading.explicit must be a bool")
        _check_status("Reading", self.status)

    @classmethod
    def from_dict(cls, data) -> "Reading":
        """Build a reading from :func:`dataclasses.asdict` output.

        Raises
        ------
        ValueError
            If a field is missing or invalid.
        """
        if not isinstance(data, dict):
            raise ValueError(f"a reading must be an object; got {type(data).__name__}")
        try:
            return cls(data["label"], LEGACY_STATUS.get(data["status"], data["status"]),
                       data.get("detail", ""), data.get("factor", ""), data.get("explicit", False))
        except KeyError as exc:
            raise ValueError(f"reading record lacks the field {exc.args[0]!r}") from None


@dataclass(frozen=True)
class Finding:
    """The outcome of checking one printed claim or displayed step of the paper.

    Attributes
    ----------
    id : str
        Stable dotted identifier, e.g. ``"theorem8.part3.eq39.line9"`` (lower case, digits, ``_``).
    source : str
        Where the claim is printed, numbered as in the paper, e.g. ``"eq. (39), Appendix G.1"``.
    statement : str
        The claim as a sympy-printable string (``Eq(...)``, ``Le(...)``, ...).
    method : str
        What decided the status.
    status : str
        One of :data:`STATUSES`; with readings, their :func:`headline_status`.
    detail : str
        Particulars: counterexample, corrected expression, whether the final result stands.
    readings : tuple of Reading
        The natural readings of the claim, each with its verdict (empty: one reading).
    factor : str
        For ``holds_loosely``: the factor (printed / exact) of the relaxation, a sympy-readable
        expression in ``gamma`` (or a number).
    instances : int
        Number of instances the verdict rests on when it was decided on instances (a grid, a
        symbolic instance of fixed size) rather than proved; 0 for a proof.
    scope : str
        ``"paper"`` (a claim of the paper) or ``"toolkit"`` (the toolkit against the audit).

    Raises
    ------
    ValueError
        If a field is invalid, or the status is not the readings' :func:`headline_status`.
    """

    id: str
    source: str
    statement: str
    method: str
    status: str
    detail: str = ""
    readings: tuple = ()
    factor: str = ""
    instances: int = 0
    scope: str = "paper"

    def __post_init__(self):
        for name in ("id", "source", "statement", "method", "status", "detail", "factor", "scope"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"Finding.{name} must be a str; got {type(getattr(self, name)).__name__}")
        _check_status("Finding", self.status)
        if not _ID_PATTERN.match(self.id):
            raise ValueError(f"Finding.id must be dotted lower-case words; got {self.id!r}")
        if self.scope not in SCOPES:
            raise ValueError(f"Finding.scope must be one of {', '.join(SCOPES)}; got {self.scope!r}")
        if not isinstance(self.instances, int) or isinstance(self.instances, bool) or self.instances < 0:
            raise ValueError(f"Finding.instances must be a non-negative int; got {self.instances!r}")
        readings = tuple(self.readings)
        if not all(isinstance(r, Reading) for r in readings):
            raise ValueError("Finding.readings must be Reading records")
        object.__setattr__(self, "readings", readings)
        if readings and self.status != headline_status(readings):
            raise ValueError(f"Finding {self.id}: status {self.status!r} is not the headline of its readings "
                             f"({headline_status(readings)!r})")

    @property
    def headline(self) -> str:
        """The status with its qualifier: ``"holds (on 8 instances)"``, ``"holds_loosely (x2/(1+gamma))"``."""
        if self.status == HOLDS and self.instances:
            return f"{HOLDS} (on {self.instances} instance{'s' if self.instances != 1 else ''})"
        if self.status == HOLDS_LOOSELY and self.factor:
            return f"{HOLDS_LOOSELY} (factor {self.factor})"
        return self.status

    def to_dict(self) -> dict:
        """Return the finding as a plain ``dict`` (readings as a list of dicts)."""
        d = asdict(self)
        d["readings"] = [asdict(r) for r in self.readings]
        return d

    @classmethod
    def from_dict(cls, data: dict) -> "Finding":
        """Build a finding from :meth:`to_dict` output (older records without readings too).

        Raises
        ------
        ValueError
            If a field is missing or invalid.
        """
        if not isinstance(data, dict):
            raise ValueError(f"a finding must be an object; got {type(data).__name__}")
        try:
            core = {name: data[name] for name in ("id", "source", "statement", "method", "status")}
        except KeyError as exc:
            raise ValueError(f"finding record lacks the field {exc.args[0]!r}") from None
        core["status"] = LEGACY_STATUS.get(core["status"], core["status"])
        readings = data.get("readings", [])
        if not isinstance(readings, list):
            raise ValueError("finding field 'readings' must be a list")
        return cls(**core, detail=data.get("detail", ""), readings=tuple(Reading.from_dict(r) for r in readings),
                   factor=data.get("factor", ""), instances=data.get("instances", 0),
                   scope=data.get("scope", "paper"))
