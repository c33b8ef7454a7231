r"""Cost model of ``upg-theory verify``'s cases: CPU seconds and memory before anything runs.

Each case kind has a small formula in the MDP's size -- ``S``, ``A``, ``nnz(P)``, ``gamma`` -- and
the case's parameters; its coefficients were measured, not simulated (see *Calibration*). Before
any case runs, :func:`plan` estimates every case against a :class:`Budget`; a case whose estimate
exceeds it is **shrunk** (fewer Monte Carlo samples, policies, PG iterations or runs, a shorter
horizon grid), the change recorded in its parameters (``params["shrunk"]``, copied into its result
and listed in ``REPORT.md``), or **refused** up front (a note on stderr naming the case and its
estimate): it does not run, and the report lists it with its estimate. The exact-data figures
drawn on the first MDP (:func:`figure_seconds`) are planned the same way. Cases within budget are
left exactly as the suite built them, so the built-in suite (its largest case is estimated at
about 1 CPU s with ``--quick`` and 10 CPU s without, against budgets of 30 and 180) runs
unchanged and writes the same ``results.json``.

Units of work
-------------
* ``E``, one exact evaluation with gradient (:class:`tabular_mdps.PolicyEvaluation`: a
  factorisation of :math:`I - \gamma P_\pi` and two solves): dense kernels ``C_LU S^3 + C_EV S A``;
  kernels the cases hold sparse (:func:`runs_sparse`) ``C_KRYLOV nnz / sqrt(1 - gamma)``, the
  ``sqrt`` standing for the Krylov iterations (one data point: gamma = 0.95).
* ``T``, one sampled transition of a trajectory (with its share of the weight tables): ``C_STEP``.
* ``G(H)``, the GPOMDP moments to horizon ``H`` (one pass, :func:`upg_theory.exact_moments.
  gpomdp_moments_by_horizon`): ``C_GP H (S A)^{K_GP}`` (dense) and ``C_GP_SPARSE H nnz A`` (sparse).

Per kind: ``estimator`` 2 x its exact moments + ``E`` + ``n E[l] T``; ``bounds`` the moments of
its 3 + 2 x len(alphas) configurations + their Monte Carlo; ``smoothness`` (1 + n_policies)
policies of ``d`` (dense Hessian, d <= 256) or 11 (Lanczos) evaluations; ``mse_budget`` ``G`` to
the grid's top horizon + the 13 unbiased configurations' moments; ``convergence`` 5 x 2 x R x
(K + 1) iterates of ``E`` + a batch of ``m E[l]`` transitions.

Calibration
-----------
Measured on the 2-core development machine (one BLAS thread, ``time.process_time``, load average
1-3 from other work), on ``random_mdp(S, 4, gamma=0.95, branching=3, rng=0)`` with Gaussian
logits, S = 100, 1000 (dense) and 4000 (CSR), and the case seconds of ``verify --quick --mdp``
(``timings.json``) at S = 100 and 1000:

* ``C_LU``: 27 ms per evaluation at S = 1000 (dense ``getrf`` and two ``getrs``) -> 2.3e-11 S^3;
  ``C_KRYLOV``: 15 ms at S = 4000, nnz = 48,000 -> 7e-8 nnz / sqrt(1 - gamma).
* ``C_STEP``: a PG batch of 4 UGPOMDP trajectories (about 20 transitions each) at S = 1000 took
  6 ms including the per-policy tables -> 7.5e-5 s per transition. Monte Carlo runs of 20,000
  trajectories amortise the tables: 8e-7 s per transition at S A = 400 and 3e-6 at 4000 (the
  estimator cases of ``verify --quick`` minus their exact part) -> ``C_MC0 + C_MC1 S A``.
* Exact moments: at S = 1000 (dense) UGPOMDP 0.25 s (9 E), alpha-UGPOMDP 0.32-0.35 s, Q-PGT
  0.065 s, alpha-QPGT 0.08-0.095 s, RPG 0.09 s (:data:`MOMENT_EVALS`); on CSR at S = 4000
  UGPOMDP 11.2 s (``C_SPARSE_MOMENTS S nnz``), GPOMDP at H = 20 13.2 s (``C_GP_SPARSE``); the
  score-visit law of an estimator case costs about as much again.
* ``G(H)``: GPOMDP moments to H = 160 took 0.14 s at S A = 400 and 27 s at S A = 4000 (dense):
  ``K_GP`` = log(27 / 0.14) / log(10) = 2.29.
* Fixed costs (no MDP): the proof audit 7 s, tightness 2 s, experiments 1.2 s, stochastic rewards
  1 s (the cases of ``verify --quick``).
* Checked against whole runs of ``verify --quick --mdp`` at S A = 4000 (load average 7-9): the
  estimator cases were estimated at 1.4-8.1 s (measured 1.7-6.4 s on a lighter load), mse_budget
  at 30 s (34 s), convergence at 42 s (28 s at K = 50, R = 2 in the issue; 50 s wall loaded);
  the figures ``bias`` and ``tightness``, estimated at 115 and 246 s, took over 7 CPU min together
  in the previous version.

The estimates are meant to be right within a factor of about two (the host's speed alone varies
by 1.6x within a minute); the budgets leave that margin.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .case import Case

__all__ = ["Budget", "Estimate", "MDPSize", "Planned", "runs_sparse", "estimate", "plan_case",
           "plan", "shrink_notes", "figure_seconds", "QUICK_BUDGET", "FULL_BUDGET"]

# ---------------------------------------------------------------- coefficients (see Calibration)
C_LU = 2.3e-11            #: s per S^3 of one dense evaluation with gradient
C_EV = 2.0e-7             #: s per (S A) of the evaluation's other work (scores, Q, gradient)
C_KRYLOV = 7.0e-8         #: s per nnz / sqrt(1 - gamma) of one sparse (Krylov) evaluation
C_STEP = 7.5e-5           #: s per transition of a PG batch (tables of the iterate included)
C_MC0 = 5.6e-7            #: s per transition of a long Monte Carlo run, plus C_MC1 per S A
C_MC1 = 6.1e-10
C_GP = 0.14 / 160 / 400 ** 2.29   #: s per horizon step per (S A)^K_GP, dense GPOMDP moments
K_GP = 2.29
C_GP_SPARSE = 13.2 / 20 / (48_000 * 4)    #: s per horizon step per nnz A, CSR
C_SPARSE_MOMENTS = 11.2 / (4000 * 48_000)  #: s per S nnz of UGPOMDP's exact moments, CSR
#: Lanczos on Hessian-vector products (d > 256): evaluations E per policy (20-60 products)
HESSIAN_EVALS = 11.0
#: CPU seconds of the cases that do not depend on the MDP (verify --quick)
FIXED_SECONDS = {"proofs": 7.0, "tightness": 2.0, "experiments": 1.2, "stochastic_rewards": 1.0}
#: fixed seconds per case on the MDP (imports, the case's setup)
CASE_OVERHEAD = 0.05

#: Cases hold a CSR copy of kernels with more states than this (and density below
#: :data:`SPARSE_DENSITY`): dense LU and dense sampling tables grow like S^3 and S^2 A there.
SPARSE_ABOVE_STATES = 2000
SPARSE_DENSITY = 0.05

#: Smallest forms a case may be shrunk to.
MIN_MC_SAMPLES = 2000
MIN_PG_ITERATIONS = 10
MIN_PG_RUNS = 2
MIN_HORIZON_FACTOR = 1.0


@dataclass(frozen=True)
class Budget:
    """What one case may cost: CPU ``seconds`` and resident ``bytes`` (its copies of the MDP
    included)."""

    seconds: float
    bytes: int


#: ``verify --quick``: 30 CPU s and 2 GiB per case; the full suite: 180 CPU s and 4 GiB.
QUICK_BUDGET = Budget(30.0, 2 << 30)
FULL_BUDGET = Budget(180.0, 4 << 30)


@dataclass(frozen=True)
class MDPSize:
    """The sizes the formulas read: states, actions, nonzeros of ``P``, discount."""

    S: int
    A: int
    nnz: int
    gamma: float

    @classmethod
    def of(cls, mdp) -> "MDPSize":
        """The sizes of a :class:`~tabular_mdps.FiniteMDP` (dense or sparse)."""
        import numpy as np

        P = mdp.P_matrix
        nnz = int(P.nnz) if hasattr(P, "nnz") else int(np.count_nonzero(P))
        return cls(int(mdp.n_states), int(mdp.n_actions), nnz, float(mdp.gamma))

    @property
    def sparse(self) -> bool:
        """Whether the cases hold this kernel as CSR (:func:`runs_sparse`)."""
        return runs_sparse(self.S, self.A, self.nnz)


def runs_sparse(S: int, A: int, nnz: int) -> bool:
    """Whether verify's cases work on a CSR copy of a kernel with these sizes.

    Parameters
    ----------
    S, A, nnz : int
        States, actions and nonzeros of ``P``.

    Returns
    -------
    bool
        True above :data:`SPARSE_ABOVE_STATES` states at a density of at most
        :data:`SPARSE_DENSITY`; the built-in suite's MDPs (at most a few hundred states) stay dense.
    """
    return S > SPARSE_ABOVE_STATES and nnz <= SPARSE_DENSITY * S * A * S


@dataclass(frozen=True)
class Estimate:
    """Estimated CPU ``seconds`` and peak ``bytes`` of one case."""

    seconds: float
    bytes: int

    def text(self) -> str:
        """E.g. ``"about 34 CPU s, 130 MB"``."""
        s = self.seconds
        t = f"{s:.2g} CPU s" if s < 60 else f"{s / 60:.2g} CPU min"
        return f"about {t}, {self.bytes / 1e6:.0f} MB"


def _evaluation(z: MDPSize) -> float:
    """CPU seconds of one exact evaluation with gradient (unit ``E``)."""
    if z.sparse:
        return C_KRYLOV * z.nnz / math.sqrt(1.0 - z.gamma)
    return C_LU * z.S ** 3 + C_EV * z.S * z.A


def _gpomdp_pass(z: MDPSize, H: int) -> float:
    """CPU seconds of the GPOMDP moments to horizon ``H`` (unit ``G(H)``)."""
    if z.sparse:
        return C_GP_SPARSE * H * z.nnz * z.A
    return C_GP * H * (z.S * z.A) ** K_GP


def _default_horizon(gamma: float) -> int:
    return int(max(1, round(1.0 / (1.0 - gamma))))


def _working_bytes(z: MDPSize) -> int:
    """Peak bytes of a case: the payload's dense kernel and the model rebuilt from it (two dense
    S A S copies, as every case receives the MDP), then its solves and sampling tables (dense
    LU, alias tables, a few (SA)^2 blocks of the moments on dense kernels; O(nnz) and O(S A)
    vectors on sparse ones). At S A = 16000 (S = 4000) this gives 1.1 GB; the whole
    ``verify --quick --mdp`` run peaked at 3.3 GB resident (main process and case together)."""
    d = z.S * z.A
    copies = 2 * 8 * z.S * d
    if z.sparse:
        return int(copies + 200 * z.nnz + 4000 * d)
    return int(copies + 8 * (3 * z.S * z.S * z.A + 4 * z.S * z.S + 2 * d * d))


#: exact moments of one configuration, in evaluations ``E`` (measured at S = 1000: UGPOMDP
#: 0.25 s, alpha-UGPOMDP 0.32-0.35 s, Q-PGT 0.065 s, alpha-QPGT 0.08-0.095 s, RPG 0.09 s)
MOMENT_EVALS = {"ugpomdp": 9.0, "alpha_ugpomdp": 13.0, "qpgt": 2.5, "alpha_qpgt": 3.5, "rpg": 3.5}
_FIXED_HORIZON = ("reinforce", "gpomdp", "pgt")
_ALPHAS_MSE = 5          # mse_budget's DEFAULT_ALPHAS
_UNBIASED_MSE = ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg")
_CONVERGENCE_CONFIGS = ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg")


def _length(name: str, gamma: float, alpha=None) -> float:
    """Expected transitions per trajectory: the fixed horizon, else Lemmas 1-2's E[H]."""
    if name in _FIXED_HORIZON:
        return float(_default_horizon(gamma))
    from .. import bounds

    return float(bounds.expected_horizon(name, gamma, alpha=alpha))


def _moments_seconds(z: MDPSize, name: str) -> float:
    """Exact moments of one configuration: a GPOMDP pass (fixed horizons), else in units of
    ``E`` (dense) or of UGPOMDP's sparse moments (CSR, scaled by the dense ratios)."""
    if name in _FIXED_HORIZON:
        return _gpomdp_pass(z, _default_horizon(z.gamma))
    if z.sparse:
        return C_SPARSE_MOMENTS * z.S * z.nnz * MOMENT_EVALS[name] / MOMENT_EVALS["ugpomdp"]
    return MOMENT_EVALS[name] * _evaluation(z)


def _mc_step(z: MDPSize) -> float:
    return C_MC0 + C_MC1 * z.S * z.A


def _estimator_seconds(p: dict, z: MDPSize) -> float:
    """Exact moments (and the score-visit law, as costly), the exact gradient, the Monte Carlo."""
    name = p["estimator"]
    exact = 2.0 * _moments_seconds(z, name) + _evaluation(z)
    return exact + int(p["n"]) * _length(name, z.gamma, p["params"].get("alpha")) * _mc_step(z)


def _bounds_seconds(p: dict, z: MDPSize) -> float:
    """Exact moments of every geometric configuration, Monte Carlo of ``n`` on each."""
    alphas = len(p["alphas"])
    names = ["ugpomdp", "qpgt", "rpg"] + ["alpha_ugpomdp", "alpha_qpgt"] * alphas
    exact = sum(_moments_seconds(z, n) for n in names)
    return exact + len(names) * int(p["n"]) * _length("ugpomdp", z.gamma) * _mc_step(z)


def _smoothness_seconds(p: dict, z: MDPSize) -> float:
    """The suite's policy and ``n_policies`` more: dense Hessian (d evaluations) or Lanczos."""
    d = z.S * z.A
    per_policy = (d if d <= 256 else HESSIAN_EVALS) * _evaluation(z)
    return (1 + int(p["n_policies"])) * per_policy


def _mse_top(gamma: float, factor: float) -> int:
    return max(2, int(math.ceil(factor / (1.0 - gamma))), _default_horizon(gamma))


def _mse_seconds(p: dict, z: MDPSize) -> float:
    """One GPOMDP pass to the grid's top horizon and the 13 unbiased configurations."""
    top = _mse_top(z.gamma, float(p.get("horizon_factor", 8.0)))
    alphas = len(p["alphas"]) if "alphas" in p else _ALPHAS_MSE
    unbiased = sum(_moments_seconds(z, n) * (alphas if n.startswith("alpha_") else 1)
                   for n in _UNBIASED_MSE)
    return _gpomdp_pass(z, top) + unbiased + _evaluation(z)


def _convergence_seconds(p: dict, z: MDPSize) -> float:
    """Per configuration R runs of K + 1 iterates, twice (the unbiased estimator and GPOMDP on
    the same budget), each an evaluation and a batch (theta0's evaluation is shared)."""
    K, R, m = int(p["K"]), int(p["R"]), int(p["m"])
    E = _evaluation(z)
    total = 10.0 * E                       # policy iteration for J* (a few evaluations)
    for name in _CONVERGENCE_CONFIGS[:int(p.get("n_configs", len(_CONVERGENCE_CONFIGS)))]:
        ell = _length(name, z.gamma, 0.5 if name.startswith("alpha_") else None)
        batch = m * ell * C_STEP
        total += 2 * R * (K + 1) * (E + batch)
    return total


_SECONDS = {"estimator": _estimator_seconds, "bounds": _bounds_seconds,
            "smoothness": _smoothness_seconds, "mse_budget": _mse_seconds,
            "convergence": _convergence_seconds}


def estimate(case: Case, size: MDPSize | None) -> Estimate:
    """Estimated CPU seconds and peak bytes of ``case`` on an MDP of ``size``.

    Parameters
    ----------
    case : Case
    size : MDPSize or None
        None for the cases that run on no MDP (their fixed cost).

    Returns
    -------
    Estimate
    """
    if case.kind not in _SECONDS or size is None:
        return Estimate(FIXED_SECONDS.get(case.kind, 1.0), 200 << 20)
    seconds = CASE_OVERHEAD + _SECONDS[case.kind](case.params, size)
    return Estimate(float(seconds), _working_bytes(size))


# ---------------------------------------------------------------- shrinking and the plan
def _smaller_counts(key: str, p: dict, low: int):
    """``p`` with ``key`` reduced step by step (about 10 % a step) down to ``low``."""
    n = int(p[key])
    while n > low:
        n = max(low, int(n * 0.9))
        yield {key: n}


def _smaller_policies(p: dict):
    for k in range(int(p["n_policies"]) - 1, -1, -1):
        yield {"n_policies": k}


def _coarser_grid(p: dict):
    """Shorter GPOMDP horizon grids (top ``ceil(f / (1 - gamma))``, f = 8 -> 1), then coarser
    alpha grids of the alpha-estimators (the defaults' 5 -> 3 -> 1)."""
    f = float(p.get("horizon_factor", 8.0))
    while f > MIN_HORIZON_FACTOR:
        f = max(MIN_HORIZON_FACTOR, f / 2.0)
        yield {"horizon_factor": f}
    for alphas in ([0.25, 0.5, 0.75], [0.5]):
        yield {"horizon_factor": f, "alphas": alphas}


def _shorter_runs(p: dict):
    K, R = int(p["K"]), int(p["R"])
    for k in range(K - 1, MIN_PG_ITERATIONS - 1, -1):
        yield {"K": k}
    for r in range(R - 1, MIN_PG_RUNS - 1, -1):
        yield {"K": min(K, MIN_PG_ITERATIONS), "R": r}


#: kind -> generator of ever smaller changes of the case's params (what "shrunk" means per kind)
_SHRINKERS = {"estimator": lambda p: _smaller_counts("n", p, MIN_MC_SAMPLES),
              "bounds": lambda p: _smaller_counts("n", p, MIN_MC_SAMPLES // 4),
              "smoothness": _smaller_policies, "mse_budget": _coarser_grid,
              "convergence": _shorter_runs}

#: what each shrinking gives up, for the report
_SHRINK_WORDS = {"n": "Monte Carlo samples", "n_policies": "extra random policies",
                 "horizon_factor": "GPOMDP horizon grid up to ceil(factor / (1 - gamma))",
                 "alphas": "alpha grid",
                 "K": "PG iterations", "R": "independent PG runs"}


@dataclass(frozen=True)
class Planned:
    """A case as it will run, with its estimate.

    ``shrunk`` is None or what was changed (also in ``case.params["shrunk"]``); ``refused``: no
    form of the case fits its budget, so it does not run (``estimate`` is then its smallest form's).
    """

    case: Case
    estimate: Estimate
    shrunk: dict | None = None
    refused: bool = False
    first: Estimate | None = None


def _fits(e: Estimate, budget: Budget) -> bool:
    return e.seconds <= budget.seconds and e.bytes <= budget.bytes


def _shrunk_note(case, change, first, after, budget) -> dict:
    before = {k: case.params.get(k, 8.0 if k == "horizon_factor" else None) for k in change}
    return {"budget_seconds": budget.seconds, "budget_bytes": budget.bytes,
            "estimate_seconds": first.seconds, "estimate_seconds_after": after.seconds,
            "changes": {k: [before[k], v] for k, v in change.items()}}


def plan_case(case: Case, size: MDPSize | None, budget: Budget) -> Planned:
    """``case`` as it will run within ``budget``: unchanged, shrunk, or refused.

    Parameters
    ----------
    case : Case
    size : MDPSize or None
    budget : Budget

    Returns
    -------
    Planned
        Unchanged (the same ``Case`` object) when its estimate fits; else the first of the
        kind's ever smaller forms that fits, with ``params["shrunk"]`` saying what changed; else
        refused (memory is never shrunk: it follows the MDP's size).
    """
    first = estimate(case, size)
    if _fits(first, budget):
        return Planned(case, first, first=first)
    shrink = _SHRINKERS.get(case.kind)
    smallest = first
    if shrink is not None and first.bytes <= budget.bytes:
        for change in shrink(case.params):
            trial = dataclasses.replace(case, params={**case.params, **change})
            smallest = estimate(trial, size)
            if _fits(smallest, budget):
                note = _shrunk_note(case, change, first, smallest, budget)
                shrunk = dataclasses.replace(trial, params={**trial.params, "shrunk": note})
                return Planned(shrunk, smallest, note, first=first)
    return Planned(case, smallest, refused=True, first=first)


def plan(cases, sizes: dict, budget: Budget) -> list[Planned]:
    """Every case of ``cases`` planned by :func:`plan_case`, before any of them runs.

    Parameters
    ----------
    cases : list of Case
    sizes : dict
        Suite MDP name -> :class:`MDPSize`.
    budget : Budget

    Returns
    -------
    list of Planned
        In the order of ``cases``.
    """
    return [plan_case(c, sizes.get(c.mdp) if c.mdp else None, budget) for c in cases]


def _value(v) -> str:
    if v is None:
        return "default"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    return f"{v:g}"


def shrink_notes(planned, budget: Budget) -> list[str]:
    """One sentence per shrunk or refused case, for ``REPORT.md`` and the terminal."""
    out = []
    for p in planned:
        if p.refused:
            out.append(f"{p.case.id}: refused, not run: estimated {p.first.text()}"
                       + ("" if p.estimate is p.first else f" ({p.estimate.text()} at its smallest)")
                       + f" > budget {budget.seconds:g} CPU s, {budget.bytes / 1e9:.3g} GB per case")
            continue
        if p.shrunk is None:
            continue
        what = ", ".join(f"{_SHRINK_WORDS.get(k, k)} {_value(a)} -> {_value(b)}"
                         for k, (a, b) in p.shrunk["changes"].items())
        out.append(f"{p.case.id}: estimated {p.shrunk['estimate_seconds']:.3g} CPU s > budget "
                   f"{p.shrunk['budget_seconds']:g} s; shrunk ({what}) to about "
                   f"{p.shrunk['estimate_seconds_after']:.3g} CPU s")
    return out


#: cells of the tightness figure's (alpha, gamma) grid (figures.exact_figures.tightness_data)
TIGHTNESS_FIGURE_CELLS = 25 * 25


def figure_seconds(name: str, size: MDPSize) -> float:
    """CPU seconds of a figure of ``verify`` drawn on the suite's first MDP.

    ``bias``: the GPOMDP moments to the first H with gamma^H <= 1e-15 (at most 2000) and
    UGPOMDP's; ``tightness``: the exact second moments of alpha-UGPOMDP and alpha-QPGT in each of
    the 625 cells of its (alpha, gamma) grid. The others do not read the MDP's kernel beyond a
    few solves: a fixed second.
    """
    if name == "bias":
        g = size.gamma
        H = min(2000, int(math.ceil(math.log(1e-15) / math.log(g)))) if g > 0 else 1
        return _gpomdp_pass(size, H) + _moments_seconds(size, "ugpomdp")
    if name == "tightness":
        per_cell = _moments_seconds(size, "alpha_ugpomdp") + _moments_seconds(size, "alpha_qpgt")
        return 1.0 + TIGHTNESS_FIGURE_CELLS * per_cell
    return 1.0
