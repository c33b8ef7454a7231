r"""Step sizes tuned per estimator: a small grid, separate tuning seeds, a deterministic choice.

One step size for every estimator favours the low-variance ones: at :math:`\theta^{(0)}` Q-PGT's
:math:`\mathbb{E}\|g-\nabla J\|^2` is about 100 times UGPOMDP's, and Corollary 3 of the paper sets
η through ν, which depends on the estimator. The rule ``"tuned"`` (the default) therefore tunes
each estimator on its own:

* **grid**: :math:`\eta = c/\|\nabla^2 J(\theta^{(0)})\|_2` for each factor ``c`` of
  :data:`GRID` = (0.01, 0.03, 0.1, 0.3, 1) (steps about 3x apart; 0.1 is the former shared
  step; with 0.01-0.3 only, most estimators chose 0.3 on the ``--quick`` suite, so 1 was added);
* **tuning runs**: :data:`TUNING_RUNS` = 3 runs per (instance, estimator, c), with the protocol's
  K and m, on the streams :func:`tuning_seeds` -- children of a root that extends the estimator's
  evaluation root by :data:`TUNING_TAG`, so their spawn keys are one element longer than every
  evaluation stream's and the two sets are disjoint (the evaluation runs are never seen by the
  tuning, and the tuning runs are never used as evidence);
* **score**: the mean per-iteration area of the normalised exact-J curve of the tuning runs (the
  statistic of the per-iteration claims); the best score wins, a tie goes to the smaller step.

Cost: ``len(GRID) * TUNING_RUNS`` = 15 runs per (instance, estimator), i.e. 19 % of the 77
evaluation runs of the default protocol. The choice depends only on the MDP, the estimator, the
protocol and ``--seed``, so a rerun makes the same choice. The rule ``"shared"`` keeps one step
``step_factor / ||∇²J(θ0)||`` for all estimators (the former protocol); the rule ``"nu"``
(:func:`nu_steps`, no runs) scales it by :math:`\nu_{\min}/\nu_e`, Corollary 3's η ∝ 1/ν.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import curves, execution

__all__ = ["GRID", "TUNING_RUNS", "TUNING_TAG", "RULES", "tuning_seeds", "StepChoice",
           "tuning_tasks", "choose", "nu_steps", "tune_instances"]

#: Multiples c of 1/||∇²J(θ0)||₂ tried per estimator.
GRID = (0.01, 0.03, 0.1, 0.3, 1.0)
#: Tuning runs per grid point.
TUNING_RUNS = 3
#: Extra spawn-key element of the tuning root (a CRC-32 is < 2**32, run indices are small).
TUNING_TAG = 2**32 + 7
#: Step-size rules of :class:`~.protocol.Protocol`.
RULES = ("tuned", "shared", "nu")


def tuning_seeds(seed, label: str, runs: int) -> list[np.random.SeedSequence]:
    """The ``runs`` tuning streams of estimator ``label``.

    Children of the estimator's evaluation root (:func:`~.execution.run_seeds`) extended by
    :data:`TUNING_TAG`: their spawn keys have one element more than any evaluation stream's, so
    no tuning stream is an evaluation stream whatever the number of runs.
    """
    root = execution.root_seed(seed)
    key = tuple(root.spawn_key) + (execution.label_key(label), TUNING_TAG)
    return np.random.SeedSequence(root.entropy, spawn_key=key).spawn(int(runs))


@dataclass(frozen=True)
class StepChoice:
    """The step chosen for one (instance, estimator).

    Attributes
    ----------
    factor : float
        The chosen c; ``eta = factor / smoothness0``.
    eta : float
    scores : tuple of (float, float)
        ``(c, mean tuning area)`` for every grid point.
    """

    factor: float
    eta: float
    scores: tuple


def _eta(inst, c: float) -> float:
    return c / inst.smoothness0 if inst.smoothness0 > 0 else c


def tuning_tasks(instances, protocol, seed, folder) -> list:
    """Every tuning run as ``(c, label, task)``: grid point, estimator, :class:`~.execution.RunTask`.

    Stored under ``folder`` (``runs/tuning``) like the evaluation runs, so a rerun reuses them.
    """
    tasks = []
    for c in protocol.step_grid:
        tuned = [replace(i, etas=tuple((e.label, _eta(i, c)) for e in protocol.estimators))
                 for i in instances]
        plan = execution.plan(tuned, protocol, seed, folder, runs=protocol.tuning_runs,
                              seeds=tuning_seeds, tag=f"c{c:g}")
        # plan's order: instance, estimator, run; recover each task's estimator label
        labels = [e.label for _ in instances for e in protocol.estimators
                  for _ in range(protocol.tuning_runs)]
        tasks += [(c, lab, t) for lab, t in zip(labels, plan)]
    return tasks


def choose(inst, scores: dict) -> StepChoice:
    """The grid point with the best mean tuning area (ties: the smaller step)."""
    items = sorted(scores.items())
    best = max(items, key=lambda kv: (kv[1], -kv[0]))[0]
    return StepChoice(factor=float(best), eta=_eta(inst, best),
                      scores=tuple((float(c), float(s)) for c, s in items))


def nu_steps(inst, protocol) -> dict:
    r"""Rule ``"nu"``: :math:`\eta_e = \eta_0\,\nu_{\min}/\nu_e`, as Corollary 3's
    :math:`\eta \propto 1/\nu` (ν of eq. 29 at the instance's γ, :func:`upg_theory.bounds.nu`).

    :math:`\eta_0` = ``step_factor / ||∇²J(θ0)||`` goes to the estimator of smallest ν; an estimator
    without ν (GPOMDP, biased) gets :math:`\eta_0`. No runs; ``StepChoice.factor`` is
    :math:`c\,\nu_{\min}/\nu_e`.
    """
    from .. import bounds

    nus = {e.label: (bounds.nu(e.name, inst.gamma, alpha=e.alpha)
                     if e.name in ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg") else None)
           for e in protocol.estimators}
    low = min((v for v in nus.values() if v is not None), default=None)
    out = {}
    for lab, v in nus.items():
        c = protocol.step_factor * (1.0 if v is None else low / v)
        out[lab] = StepChoice(float(c), _eta(inst, c), ())
    return out


def tune_instances(instances, protocol, seed, folder=None, jobs: int = 1, quiet: bool = True):
    """``(instances with per-estimator steps, choices, counts)`` under ``protocol.step_rule``.

    ``choices[instance][label]`` is a :class:`StepChoice` (``"shared"``: the single factor
    ``protocol.step_factor`` with no scores). ``counts`` are those of the tuning runs.
    """
    if protocol.step_rule not in RULES:
        raise ValueError(f"step_rule is {protocol.step_rule!r}, expected one of {RULES}")
    if protocol.step_rule == "shared":
        ch = {i.key: {e.label: StepChoice(protocol.step_factor, i.eta, ()) for e in protocol.estimators}
              for i in instances}
        return list(instances), ch, {"computed": 0, "reused": 0}
    if protocol.step_rule == "nu":
        ch = {i.key: nu_steps(i, protocol) for i in instances}
        return ([replace(i, etas=tuple((lab, c.eta) for lab, c in ch[i.key].items()), step_rule="nu")
                 for i in instances], ch, {"computed": 0, "reused": 0})
    pairs = tuning_tasks(instances, protocol, seed, folder)
    results, counts = execution.execute([t for _, _, t in pairs], jobs=jobs, quiet=quiet)
    by_inst = {i.key: i for i in instances}
    areas: dict = {}
    for c, lab, t in pairs:
        inst = by_inst[t.instance]
        J = results[(t.instance, t.label, t.run)][0]
        a = float(curves.auc_iterations(curves.normalise(J, inst.J0, inst.J_star)))
        areas.setdefault(t.instance, {}).setdefault(lab, {}).setdefault(c, []).append(a)
    choices = {k: {lab: choose(by_inst[k], {c: float(np.mean(v)) for c, v in per.items()})
                   for lab, per in labs.items()} for k, labs in areas.items()}
    out = [replace(i, etas=tuple((lab, ch.eta) for lab, ch in choices[i.key].items()),
                   step_rule="tuned") for i in instances]
    return out, choices, counts
