"""The small version of the experiments that ``upg-theory verify`` runs as one of its cases.

One small random MDP at γ = 0.95, GPOMDP / UGPOMDP / 0.5-UGPOMDP (the claims of Fig. 3),
:data:`~.protocol.TINY_RUNS` runs (the power design of its two families) after the step-size
tuning of :mod:`.stepsize` (36 short tuning runs), nothing written: the case returns the findings as JSON, and :func:`summary_rows` turns
them into rows of the verify report.
"""

from __future__ import annotations

from dataclasses import replace

from . import claims as claims_mod
from . import execution, protocol as protocol_mod, stepsize, suite
from .report import summary_rows as _rows
from .runner import build_instances, check_design, collect

__all__ = ["verify_case", "summary_rows", "stage_protocol"]


def stage_protocol(quick: bool = False):
    """:data:`~.protocol.TINY` (fewer iterations with ``quick``)."""
    return replace(protocol_mod.TINY, iterations=12) if quick else protocol_mod.TINY


def verify_case(params: dict, payload, seed) -> dict:
    """Case function of ``verify`` (``params = {"quick": bool}``): the Fig. 3 findings as JSON."""
    proto = stage_protocol(bool(params.get("quick")))
    labels = set(proto.labels())
    mdps = suite.tiny_mdps()
    proto, _ = check_design(mdps, proto)
    instances = build_instances(mdps, proto)
    instances, _, _ = stepsize.tune_instances(instances, proto, seed)
    tasks = execution.plan(instances, proto, seed, None)
    results, _ = execution.execute(tasks, jobs=1, quiet=True)
    data = collect(tasks, results, proto)
    chosen = [c for c in claims_mod.CLAIMS
              if all(a in labels and b in labels for a, b in c.pairs(proto.gammas[0]))]
    found = claims_mod.evaluate_claims(instances, data, alpha_fw=proto.alpha_fw,
                                       margin=proto.margin, runs=proto.runs, claims=chosen)
    return {"protocol": proto.to_dict(), "findings": [f.to_dict() for f in found]}


def summary_rows(results: dict) -> list[dict]:
    """Rows for :func:`upg_theory.verify.report.summarise` from the ``experiments`` case."""
    case = results.get("experiments")
    return _rows(case["findings"]) if case else []
