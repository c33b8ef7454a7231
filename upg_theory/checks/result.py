"""The common result type of every check: inputs, numbers, verdict (and optional table rows).

A check compares an exact quantity (linear solves), optionally a Monte Carlo estimate, and a
bound or claim of the paper.  Its verdict is a *measurement* word (:data:`VERDICTS`: holds,
violated, inconclusive, mc_disagrees, ...); :func:`claim_verdict` translates it into the graded
vocabulary of findings about the paper (:mod:`upg_theory.verdicts`), which the report and the
README print with its legend.  ``mc_disagrees`` ("Monte Carlo disagrees": the Monte Carlo interval
misses the exact value) is a finding about the toolkit, never about the paper; the word
"inconsistent" belongs to the paper's vocabulary alone (two statements of the paper disagree).
Results written by earlier versions, which called it "inconsistent", are read through
:data:`LEGACY_VERDICTS` (:func:`measurement_verdict`).  Its outcome is a :class:`CheckResult`, a frozen dataclass whose
:meth:`CheckResult.to_dict` is JSON-ready (numpy arrays and scalars converted, non-finite floats
as strings), so results can be written to reports without further processing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .. import verdicts as _claims
from ..jsonio import to_jsonable

__all__ = [
    "HOLDS",
    "VIOLATED",
    "INCONCLUSIVE",
    "MC_DISAGREES",
    "MC_DISAGREES_TEXT",
    "LEGACY_VERDICTS",
    "measurement_verdict",
    "COUNTEREXAMPLE",
    "NO_COUNTEREXAMPLE",
    "NOT_APPLICABLE",
    "VERDICTS",
    "PASSING_VERDICTS",
    "CLAIM_VERDICT",
    "claim_verdict",
    "CheckResult",
    "combine_verdicts",
    "interval_verdict",
    "describe_mdp",
]

#: The claim holds (exactly, or with the stated confidence for a Monte Carlo comparison).
HOLDS = "holds"
#: The claim is contradicted (exactly, or with the stated confidence).
VIOLATED = "violated"
#: A confidence interval straddles the bound: neither conclusion at the stated level.
INCONCLUSIVE = "inconclusive"
#: Monte Carlo disagrees with the exact value (the interval misses it): a toolkit error, not the paper's.
MC_DISAGREES = "mc_disagrees"
#: How :data:`MC_DISAGREES` is written out in prose (legends).
MC_DISAGREES_TEXT = "Monte Carlo disagrees"
#: A search found an instance on which a bound of the paper fails.
COUNTEREXAMPLE = "counterexample"
#: A search found no instance on which the bound fails.
NO_COUNTEREXAMPLE = "no_counterexample"
#: The claim does not apply (e.g. Corollary 2 for a biased estimator).
NOT_APPLICABLE = "not_applicable"

VERDICTS = (HOLDS, VIOLATED, INCONCLUSIVE, MC_DISAGREES, COUNTEREXAMPLE, NO_COUNTEREXAMPLE,
            NOT_APPLICABLE)
#: Verdicts under which the paper's claim survives the check.
PASSING_VERDICTS = (HOLDS, NO_COUNTEREXAMPLE, NOT_APPLICABLE)

#: Words of results written by earlier versions and their measurement verdict today.
LEGACY_VERDICTS = {"inconsistent": MC_DISAGREES}

#: Each measurement verdict as a verdict on the paper's claim (``mc_disagrees``: the toolkit's exact
#: and Monte Carlo answers disagree, a toolkit error, not a statement of the paper).
CLAIM_VERDICT = {
    HOLDS: _claims.HOLDS,
    NO_COUNTEREXAMPLE: _claims.HOLDS,
    VIOLATED: _claims.REFUTED,
    COUNTEREXAMPLE: _claims.REFUTED,
    INCONCLUSIVE: _claims.NOT_CHECKABLE,
    NOT_APPLICABLE: _claims.NOT_CHECKABLE,
    MC_DISAGREES: _claims.TOOLKIT_ERROR,
}


def measurement_verdict(word: str) -> str:
    """``word`` as a measurement verdict of today, reading earlier results' words (:data:`LEGACY_VERDICTS`)."""
    return LEGACY_VERDICTS.get(word, word)


def claim_verdict(verdict: str) -> str:
    """The graded verdict on the paper's claim (:data:`CLAIM_VERDICT`) of a measurement verdict.

    Raises
    ------
    ValueError
        If ``verdict`` is not in :data:`VERDICTS`.
    """
    verdict = measurement_verdict(verdict)  # results.json of earlier versions
    if verdict not in CLAIM_VERDICT:
        raise ValueError(f"verdict must be one of {', '.join(VERDICTS)}; got {verdict!r}")
    return CLAIM_VERDICT[verdict]


# severity order used by combine_verdicts (worst first)
_SEVERITY = (COUNTEREXAMPLE, VIOLATED, MC_DISAGREES, INCONCLUSIVE, HOLDS, NO_COUNTEREXAMPLE,
             NOT_APPLICABLE)


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check.

    Attributes
    ----------
    name : str
        What was checked, e.g. ``"second_moment_bound"``.
    inputs : dict
        The instance and parameters (JSON-ready description; no large arrays).
    numbers : dict
        Every number the verdict is based on (exact value, bound, ratio, interval, ...).
    verdict : str
        One of :data:`VERDICTS`.
    detail : str
        One or two sentences explaining the verdict.
    rows : tuple of dict
        Per-instance table rows (suites and tables); empty for a single check.
    """

    name: str
    inputs: dict
    numbers: dict
    verdict: str
    detail: str = ""
    rows: tuple = field(default_factory=tuple)

    def __post_init__(self):
        object.__setattr__(self, "verdict", measurement_verdict(self.verdict))  # earlier versions' words
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {', '.join(VERDICTS)}; got {self.verdict!r}")
        if not isinstance(self.rows, tuple):
            object.__setattr__(self, "rows", tuple(self.rows))

    @property
    def passed(self) -> bool:
        """Whether the paper's claim survives this check (verdict in :data:`PASSING_VERDICTS`)."""
        return self.verdict in PASSING_VERDICTS

    def to_dict(self) -> dict:
        """JSON-ready dictionary of all fields (see :func:`upg_theory.jsonio.to_jsonable`)."""
        return to_jsonable({"name": self.name, "inputs": self.inputs, "numbers": self.numbers,
                            "verdict": self.verdict, "detail": self.detail,
                            "rows": list(self.rows)})


def combine_verdicts(verdicts) -> str:
    """The worst of several verdicts (counterexample > violated > mc_disagrees > inconclusive > holds).

    Parameters
    ----------
    verdicts : iterable of str

    Returns
    -------
    str
        :data:`NOT_APPLICABLE` for an empty input.
    """
    return _claims.first_in_order((measurement_verdict(v) for v in verdicts), _SEVERITY, NOT_APPLICABLE)


def interval_verdict(low: float, high: float, bound: float) -> str:
    r"""Verdict of the claim ``value <= bound`` from a confidence interval ``[low, high]`` of value.

    :data:`HOLDS` if ``high <= bound``, :data:`VIOLATED` if ``low > bound``,
    :data:`INCONCLUSIVE` otherwise.
    """
    if high <= bound:
        return HOLDS
    if low > bound:
        return VIOLATED
    return INCONCLUSIVE


def describe_mdp(mdp) -> dict:
    """JSON-ready summary of a :class:`tabular_mdps.FiniteMDP` (sizes, gamma, r_max)."""
    return {"n_states": int(mdp.n_states), "n_actions": int(mdp.n_actions),
            "gamma": float(mdp.gamma), "r_max": float(mdp.r_max),
            "sparse": bool(mdp.is_sparse)}


