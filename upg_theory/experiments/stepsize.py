r"""Step sizes tuned per estimator: a grid, separate tuning seeds, a deterministic choice.

One step size for every estimator favours the low-variance ones: at :math:`\theta^{(0)}` Q-PGT's
:math:`\mathbb{E}\|g-\nabla J\|^2` is about 100 times UGPOMDP's, and Corollary 3 of the paper sets
η through ν, which depends on the estimator. The rule ``"tuned"`` (the default) therefore tunes
each estimator on its own:

* **grid**: with SGD (eq. 10), :math:`\eta = c/\|\nabla^2 J(\theta^{(0)})\|_2` for each factor
  ``c`` of :data:`GRID` = (0.01, 0.03, 0.1, 0.3, 1) (steps about 3x apart; 0.1 is the former
  shared step); with Adam (``--optimizer adam``), Adam's learning rate itself for each ``c`` of
  :data:`~.protocol.ADAM_GRID` = (0.003, 0.01, 0.03, 0.1, 0.3);
* **extension at the edges**: when an estimator's best point is the largest (smallest) point
  tried, the next point of the 1-3-10 ladder above (below) it is tried with the same tuning runs
  (:func:`next_factor`), up to :data:`MAX_EXTENSIONS` points per estimator and instance; a choice
  still at an end of the points tried is reported as at the edge (``StepChoice.edge``, "upper"
  or "lower"), never silently kept (GPOMDP chose c = 1, the end of the grid, before);
* **tuning runs**: :data:`TUNING_RUNS` = 3 runs per (instance, estimator, c), with the protocol's
  K, m and optimiser, on the streams :func:`tuning_seeds` -- children of a root that extends the
  estimator's evaluation root by :data:`TUNING_TAG`, so their spawn keys are one element longer
  than every evaluation stream's and the two sets are disjoint (the evaluation runs are never
  seen by the tuning, and the tuning runs are never used as evidence); a grid point's runs use
  the same three streams whatever the point, so the points are compared on common random numbers;
* **score**: the mean per-iteration area of the normalised exact-J curve of the tuning runs (the
  statistic of the per-iteration claims); the best score wins, a tie goes to the smaller step.

Cost: ``len(grid) * TUNING_RUNS`` = 15 runs per (instance, estimator), i.e. 19 % of the 77
evaluation runs of the default protocol, plus 3 per extension. The choice depends only on the
MDP, the estimator, the protocol and ``--seed``, so a rerun makes the same choice. The rule
``"shared"`` keeps one step ``step_factor / ||∇²J(θ0)||`` (Adam: ``adam_lr``) for all estimators
(the former protocol); the rule ``"nu"`` (:func:`nu_steps`, no runs, SGD only) scales it by
:math:`\nu_{\min}/\nu_e`, Corollary 3's η ∝ 1/ν.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import curves, execution

__all__ = ["GRID", "TUNING_RUNS", "TUNING_TAG", "RULES", "MAX_EXTENSIONS", "tuning_seeds",
           "StepChoice", "tuning_tasks", "choose", "next_factor", "edge_of", "nu_steps",
           "tune_instances"]

#: Multiples c of 1/||∇²J(θ0)||₂ tried per estimator.
GRID = (0.01, 0.03, 0.1, 0.3, 1.0)
#: Tuning runs per grid point.
TUNING_RUNS = 3
#: Extra spawn-key element of the tuning root (a CRC-32 is < 2**32, run indices are small).
TUNING_TAG = 2**32 + 7
#: Step-size rules of :class:`~.protocol.Protocol`.
RULES = ("tuned", "shared", "nu")
#: Grid points added beyond an end of the grid, per (instance, estimator), before a choice at
#: the end is reported as at the edge.
MAX_EXTENSIONS = 3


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
        The chosen c; ``eta = factor / smoothness0`` (SGD) or ``eta = factor`` (Adam).
    eta : float
    scores : tuple of (float, float)
        ``(c, mean tuning area)`` for every point tried (the grid and its extensions).
    edge : str
        ``"upper"`` / ``"lower"``: the choice is the largest / smallest point tried even after
        the extensions (:data:`MAX_EXTENSIONS`); ``""`` otherwise.
    pilot_sd : float
        The SD (ddof 1) of the tuning runs' areas at the chosen step: the pilot variance of the
        power design (:func:`upg_theory.experiments.power.instance_power`); NaN when the rule
        tunes nothing or fewer than 2 runs were made.
    """

    factor: float
    eta: float
    scores: tuple
    edge: str = ""
    pilot_sd: float = float("nan")


def _eta(inst, c: float, protocol=None) -> float:
    if protocol is not None:
        return protocol.step_of(inst.smoothness0, c)
    return c / inst.smoothness0 if inst.smoothness0 > 0 else c


def next_factor(c: float, up: bool) -> float:
    """The neighbour of ``c`` on the ladder 1, 3, 10, 30, ... x 10^k (above if ``up``): the
    spacing of the grid, ``next_factor(1, True) = 3``, ``next_factor(0.01, False) = 0.003``."""
    k = math.floor(math.log10(c) + 1e-9)
    mant = c / 10.0**k
    three = mant > 2.0          # the ladder's points are 1 and 3 times a power of ten
    if up:
        m, k = (1, k + 1) if three else (3, k)
    else:
        m, k = (1, k) if three else (3, k - 1)
    return float(f"{m}e{k}")


def edge_of(scores: dict, best: float) -> str:
    """``"upper"`` / ``"lower"`` if ``best`` is the largest / smallest point of ``scores``."""
    if len(scores) < 2:
        return ""
    return "upper" if best == max(scores) else "lower" if best == min(scores) else ""


def tuning_tasks(instances, protocol, seed, folder, grid=None) -> list:
    """Every tuning run as ``(c, label, task)``: grid point, estimator, :class:`~.execution.RunTask`.

    ``grid`` (default :meth:`~.protocol.Protocol.tuning_grid`) lists the points. Stored under
    ``folder`` (``runs/tuning``) like the evaluation runs, so a rerun reuses them.
    """
    tasks = []
    for c in (protocol.tuning_grid() if grid is None else grid):
        tuned = [replace(i, etas=tuple((e.label, _eta(i, c, protocol)) for e in protocol.estimators))
                 for i in instances]
        plan = execution.plan(tuned, protocol, seed, folder, runs=protocol.tuning_runs,
                              seeds=tuning_seeds, tag=f"c{c:g}")
        # plan's order: instance, estimator, run; recover each task's estimator label
        labels = [e.label for _ in instances for e in protocol.estimators
                  for _ in range(protocol.tuning_runs)]
        tasks += [(c, lab, t) for lab, t in zip(labels, plan)]
    return tasks


def choose(inst, scores: dict, protocol=None, edge: bool = False) -> StepChoice:
    """The grid point with the best mean tuning area (ties: the smaller step); ``edge``: record
    whether it is an end of the points tried (:func:`edge_of`)."""
    items = sorted(scores.items())
    best = max(items, key=lambda kv: (kv[1], -kv[0]))[0]
    return StepChoice(factor=float(best), eta=_eta(inst, best, protocol),
                      scores=tuple((float(c), float(s)) for c, s in items),
                      edge=edge_of(scores, best) if edge else "")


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


def _shared(instances, protocol):
    if protocol.optimizer == "adam":
        ch = {i.key: {e.label: StepChoice(protocol.adam_lr, protocol.adam_lr, ())
                      for e in protocol.estimators} for i in instances}
        return ([replace(i, etas=tuple((e.label, protocol.adam_lr) for e in protocol.estimators))
                 for i in instances], ch)
    ch = {i.key: {e.label: StepChoice(protocol.step_factor, i.eta, ()) for e in protocol.estimators}
          for i in instances}
    return list(instances), ch


def _areas(pairs, results, by_inst, areas: dict) -> None:
    """Add each tuning run's normalised per-iteration area to ``areas[instance][label][c]``."""
    for c, lab, t in pairs:
        inst = by_inst[t.instance]
        J = results[(t.instance, t.label, t.run)][0]
        a = float(curves.auc_iterations(curves.normalise(J, inst.J0, inst.J_star)))
        areas.setdefault(t.instance, {}).setdefault(lab, {}).setdefault(c, []).append(a)


def _with_pilot(choice: StepChoice, per: dict) -> StepChoice:
    """``choice`` with the SD of its tuning areas at the chosen step (``per[c]``: the areas)."""
    runs = per[choice.factor]
    sd = float(np.std(runs, ddof=1)) if len(runs) >= 2 else float("nan")
    return replace(choice, pilot_sd=sd)


def _extension_tasks(areas, instances, protocol, seed, folder, added) -> list:
    """The tuning runs of the next ladder point beyond the end an estimator chose (module doc)."""
    pairs = []
    for inst in instances:
        for cfg in protocol.estimators:
            per = areas[inst.key][cfg.label]
            best = choose(inst, {c: float(np.mean(v)) for c, v in per.items()}).factor
            side = edge_of(per, best)
            if not side or added.get((inst.key, cfg.label), 0) >= MAX_EXTENSIONS:
                continue
            c = next_factor(max(per) if side == "upper" else min(per), side == "upper")
            added[(inst.key, cfg.label)] = added.get((inst.key, cfg.label), 0) + 1
            pairs += tuning_tasks([inst], replace(protocol, estimators=(cfg,)), seed, folder,
                                  grid=(c,))
    return pairs


def tune_instances(instances, protocol, seed, folder=None, jobs: int = 1, quiet: bool = True,
                   scheduler: str | None = None):
    """``(instances with per-estimator steps, choices, counts)`` under ``protocol.step_rule``.

    ``choices[instance][label]`` is a :class:`StepChoice` (``"shared"``: the single factor
    ``protocol.step_factor`` -- Adam: ``adam_lr`` -- with no scores). ``counts`` are those of the
    tuning runs, extensions included.
    """
    if protocol.step_rule not in RULES:
        raise ValueError(f"step_rule is {protocol.step_rule!r}, expected one of {RULES}")
    if protocol.step_rule == "shared":
        out, ch = _shared(instances, protocol)
        return out, ch, {"computed": 0, "reused": 0}
    if protocol.step_rule == "nu":
        if protocol.optimizer == "adam":
            raise ValueError("step_rule 'nu' scales the SGD step of Corollary 3; with Adam use "
                             "'tuned' or 'shared'")
        ch = {i.key: nu_steps(i, protocol) for i in instances}
        return ([replace(i, etas=tuple((lab, c.eta) for lab, c in ch[i.key].items()), step_rule="nu")
                 for i in instances], ch, {"computed": 0, "reused": 0})
    by_inst = {i.key: i for i in instances}
    areas: dict = {}
    counts = {"computed": 0, "reused": 0}
    added: dict = {}
    pairs = tuning_tasks(instances, protocol, seed, folder)
    while pairs:
        results, got = execution.execute([t for _, _, t in pairs], jobs=jobs, quiet=quiet,
                                         scheduler=scheduler)
        counts = {k: counts[k] + got[k] for k in counts}
        _areas(pairs, results, by_inst, areas)
        pairs = _extension_tasks(areas, instances, protocol, seed, folder, added)
    choices = {k: {lab: _with_pilot(choose(by_inst[k], {c: float(np.mean(v)) for c, v in
                                               per.items()}, protocol, edge=True), per)
                   for lab, per in labs.items()} for k, labs in areas.items()}
    out = [replace(i, etas=tuple((lab, ch.eta) for lab, ch in choices[i.key].items()),
                   step_rule="tuned") for i in instances]
    return out, choices, counts
