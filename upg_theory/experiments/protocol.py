r"""The training protocol: estimators, batch size, iterations, runs, step size (Section 5, App. H).

What transfers from Appendix H and what does not
------------------------------------------------
* **Estimators** (Section 5, App. H.2/H.3): GPOMDP truncated at the effective horizon
  :math:`H = 1/(1-\gamma)` (Table 1) and at :math:`2/(1-\gamma)` (Table 2), UGPOMDP, α-UGPOMDP
  for α ∈ {0.25, 0.5, 0.75} (Fig. 4), Q-PGT and RPG (Fig. 5 / 10).
* **Discount factors**: the paper's γ = 0.99 (CartPole, LunarLander, Acrobot) and γ = 0.95
  (Pendulum); every MDP is run at both.
* **Runs**: not the paper's 10 (App. H.1: "the same 10 randomly sampled seeds"), which cannot
  decide a Holm family of 24 or 36 comparisons; :data:`RUNS` = 77 is the power design of
  :mod:`upg_theory.experiments.power` (every family of the default suite -- 12, 24 and 36
  comparisons -- decided at family-wise level 0.05 with probability >= 0.8 for a shift of one
  per-run SD of the normalised area, at any spread; what that is in area units, and the power
  of the margin tests, is read from the tuning runs per instance before any evaluation run),
  checked again before any training. Run ``i`` of
  estimator ``e`` uses the stream :func:`~.execution.run_seeds` ``(seed, e, R)[i]``: independent
  streams per estimator, so that the unpaired tests are exact.
* **Evaluation**: the paper estimates the discounted return every 25 episodes with 128 test
  episodes; here :math:`J(\theta^{(k)})` is computed exactly at *every* iterate (no evaluation noise).
* **Optimiser**: the paper uses Adam (lr 1e-3) on an MLP policy, outside its own theory (Section
  A); by default (``optimizer = "sgd"``) here it is plain PG, eq. (10),
  :math:`\theta^{(k+1)} = \theta^{(k)} + \eta\,\widehat G`, on a tabular softmax policy started
  at uniform logits :math:`\theta^{(0)} = 0` -- the setting of the theorems. ``optimizer =
  "adam"`` (``--optimizer adam``) trains with Adam (:mod:`~.optimizers`) instead, its learning
  rate tuned per estimator exactly as the SGD step (:data:`ADAM_GRID` of absolute learning
  rates: Adam's step is about the learning rate per coordinate whatever the gradient's scale, so
  no 1/||∇²J|| factor; the paper's 1e-3 is the grid's lower end extended, see
  :mod:`~.stepsize`).
* **Step size** (does not transfer: lr 1e-3 of Adam has no meaning for plain PG on a tabular
  policy): the scale is :math:`\eta_0 = c/\|\nabla^2 J(\theta^{(0)})\|_2` with
  :data:`STEP_FACTOR` c = 0.1: a tenth of the classical step 1/L of exact gradient ascent, with L
  the exact local smoothness constant at the start. Lemma 3's L is a global bound, orders of
  magnitude larger, so the admissible steps of Corollary 2, :math:`\eta < 2/(L(1-1/m))`, would
  not move the policy in any affordable number of iterations; c = 1 shared by all drove the noisy
  estimators into near-deterministic suboptimal policies within a few iterations (softmax
  saturation), so the tuning keeps it only where an estimator's tuning runs gain from it; and
  the paper itself uses "a very small step-size" (Section A). A step *shared* by all estimators
  is not neutral: at :math:`\theta^{(0)}` Q-PGT's
  :math:`\mathbb{E}\|g-\nabla J\|^2` is about 100 times UGPOMDP's, and Corollary 3 sets η
  through ν, which depends on the estimator. So by default (``step_rule = "tuned"``) each
  estimator gets its own step, :math:`c_e/\|\nabla^2 J(\theta^{(0)})\|_2` with :math:`c_e` the
  best of the grid (0.01, 0.03, 0.1, 0.3, 1) by the mean per-iteration area of 3 tuning runs
  per grid point on seeds disjoint from the evaluation seeds (:mod:`~.stepsize`: 15 tuning runs per
  instance and estimator, deterministic, reported); a choice at an end of the grid extends it
  along the 1-3-10 ladder (up to 3 points, 3 runs each) or is reported as at the edge. ``step_rule = "shared"`` restores the one
  step :math:`\eta_0` for all.
* **Batch size and iterations**: the paper's 64 trajectories per iteration (App. H, Table 1,
  every environment) -- :data:`BATCH_SIZE` = 64 -- and the lower end of its 501-10001
  iterations (501 for CartPole) -- :data:`ITERATIONS` = 500 updates, 501 iterates. The GPOMDP
  horizons are Table 1's :math:`H = 1/(1-\gamma)` (100 at γ = 0.99, 20 at γ = 0.95) and twice
  that (Fig. 11). Run files keep θ of every :data:`THETA_EVERY` = 25th iterate. ``--quick``
  stays small: :data:`QUICK_BATCH_SIZE` = 16 trajectories, 20 iterations, two MDPs and the runs
  its smaller families need (:data:`QUICK_RUNS`); the ``verify`` stage (:data:`TINY`) likewise.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import power, stepsize

__all__ = ["EstimatorConfig", "ESTIMATORS", "Protocol", "DEFAULT", "QUICK", "TINY", "GAMMAS",
           "BATCH_SIZE", "ITERATIONS", "RUNS", "QUICK_RUNS", "TINY_RUNS", "STEP_FACTOR", "THETA_EVERY",
           "QUICK_BATCH_SIZE", "QUICK_ITERATIONS", "QUICK_THETA_EVERY", "ADAM_GRID", "ADAM_LR",
           "effective_horizon"]

#: The paper's discount factors (App. H.1, Table 1).
GAMMAS = (0.99, 0.95)
#: Trajectories per update (App. H, Table 1: train_batch_size 64).
BATCH_SIZE = 64
#: PG updates (App. H, Table 1: n_iterations 501-10001; 500 updates give 501 iterates).
ITERATIONS = 500
#: ``--quick`` and the ``verify`` stage: small batches and few iterations.
QUICK_BATCH_SIZE = 16
QUICK_ITERATIONS = 20
#: The power design of the default suite's families (12, 24, 36 comparisons): 77.
RUNS = power.design_runs(power.SHIPPED_FAMILIES)
#: ``--quick``: RiverSwim and one random MDP at two γ, 4 instances (families of 4, 8 and 12): 58.
QUICK_RUNS = power.design_runs((("superiority", 12), ("superiority", 8), ("superiority", 4),
                                ("equivalence", 4), ("noninferiority", 4)))
#: The ``verify`` stage: the two Fig. 3 claims on one instance (families of 2 and 1): 29.
TINY_RUNS = power.design_runs((("superiority", 2), ("superiority", 1)))
STEP_FACTOR = 0.1
#: Run files keep θ of every 25th iterate and the last (21 of the 501 iterates at K = 500).
THETA_EVERY = 25
#: ``--quick`` and the ``verify`` stage keep every 5th (5 of 21 at K = 20).
QUICK_THETA_EVERY = 5
#: Adam's learning rates tried per estimator (absolute: Adam moves each logit by about the
#: learning rate per update); extended beyond its ends like the SGD grid (:mod:`~.stepsize`).
ADAM_GRID = (0.003, 0.01, 0.03, 0.1, 0.3)
#: Adam's learning rate of every estimator under ``step_rule = "shared"``.
ADAM_LR = 0.01


def effective_horizon(gamma: float, factor: int = 1) -> int:
    r"""``round(factor / (1 - gamma))`` (at least 1): the truncation horizon of GPOMDP (App. H)."""
    return max(1, int(round(factor / (1.0 - float(gamma)))))


@dataclass(frozen=True)
class EstimatorConfig:
    """One estimator of the comparison.

    Attributes
    ----------
    label : str
        File-name safe label, e.g. ``"alpha_ugpomdp_0.5"``.
    name : str
        Registry name of :func:`upg_theory.estimators.make`.
    alpha : float or None
    horizon_factor : int or None
        For GPOMDP: the horizon is ``round(horizon_factor / (1 - gamma))``.
    horizon : int or None
        For GPOMDP: a fixed horizon whatever γ (overrides ``horizon_factor``).
    display : str
        Legend text.
    """

    label: str
    name: str
    alpha: float | None = None
    horizon_factor: int | None = None
    display: str = ""
    horizon: int | None = None

    def params(self, gamma: float) -> dict:
        """The keyword arguments of :func:`upg_theory.estimators.make` at this γ."""
        if self.horizon is not None:
            return {"horizon": int(self.horizon)}
        if self.horizon_factor is not None:
            return {"horizon": effective_horizon(gamma, self.horizon_factor)}
        return {} if self.alpha is None else {"alpha": self.alpha}

    def make(self, gamma: float):
        """The estimator object at this γ."""
        from .. import estimators

        return estimators.make(self.name, **self.params(gamma))


#: Every estimator of Section 5 and Appendix H, in legend order.
ESTIMATORS = (
    EstimatorConfig("gpomdp_H", "gpomdp", horizon_factor=1, display="GPOMDP, H = 1/(1-γ)"),
    EstimatorConfig("gpomdp_2H", "gpomdp", horizon_factor=2, display="GPOMDP, H = 2/(1-γ)"),
    EstimatorConfig("ugpomdp", "ugpomdp", display="UGPOMDP"),
    EstimatorConfig("alpha_ugpomdp_0.25", "alpha_ugpomdp", alpha=0.25, display="0.25-UGPOMDP"),
    EstimatorConfig("alpha_ugpomdp_0.5", "alpha_ugpomdp", alpha=0.5, display="0.5-UGPOMDP"),
    EstimatorConfig("alpha_ugpomdp_0.75", "alpha_ugpomdp", alpha=0.75, display="0.75-UGPOMDP"),
    EstimatorConfig("qpgt", "qpgt", display="Q-PGT"),
    EstimatorConfig("rpg", "rpg", display="RPG"),
)


@dataclass(frozen=True)
class Protocol:
    """Sizes of one experiment.

    Attributes
    ----------
    iterations : int
        K, the number of PG updates (iterates 0..K are evaluated exactly).
    batch_size : int
        m, trajectories per update.
    runs : int
        Independent runs per estimator (see :mod:`~.power`; checked before any training).
    gammas : tuple of float
    estimators : tuple of EstimatorConfig
    alpha_fw : float
        Family-wise error rate of each claim (Holm over the claim's comparisons).
    margin : float
        Equivalence / non-inferiority margin in units of the normalised statistic.
    grid : int
        Points of the interaction axis of the curves.
    step_factor : float
        The base step η0 = step_factor / ||∇²J(θ0)||₂ (every estimator's under ``"shared"``).
    step_rule : str
        ``"tuned"`` (each estimator's step from ``step_grid`` by its own tuning runs,
        :mod:`~.stepsize`), ``"shared"`` (η0 for all) or ``"nu"`` (η0 ν_min/ν_e, Corollary 3's
        η ∝ 1/ν; η0 for GPOMDP).
    step_grid : tuple of float
        Factors c of the tuned steps c / ||∇²J(θ0)||₂.
    tuning_runs : int
        Tuning runs per (instance, estimator, c), on streams disjoint from the evaluation runs.
    theta_every : int
        Run files keep θ of every ``theta_every``-th iterate and the last (0: none).
    optimizer : str
        ``"sgd"`` (eq. 10) or ``"adam"`` (:mod:`~.optimizers`).
    adam_grid : tuple of float
        Adam's learning rates tried per estimator (``optimizer = "adam"``, rule ``"tuned"``).
    adam_lr : float
        Adam's learning rate of every estimator under the rule ``"shared"``.
    """

    iterations: int = ITERATIONS
    batch_size: int = BATCH_SIZE
    runs: int = RUNS
    gammas: tuple = GAMMAS
    estimators: tuple = ESTIMATORS
    alpha_fw: float = 0.05
    margin: float = 0.05
    grid: int = 201
    step_factor: float = STEP_FACTOR
    step_rule: str = "tuned"
    step_grid: tuple = stepsize.GRID
    tuning_runs: int = stepsize.TUNING_RUNS
    theta_every: int = THETA_EVERY
    optimizer: str = "sgd"
    adam_grid: tuple = ADAM_GRID
    adam_lr: float = ADAM_LR

    def tuning_grid(self) -> tuple:
        """The grid the rule ``"tuned"`` starts from: factors c of 1/||∇²J(θ0)|| (SGD) or Adam's
        absolute learning rates."""
        return tuple(self.adam_grid if self.optimizer == "adam" else self.step_grid)

    def step_of(self, smoothness0: float, c: float) -> float:
        """The step of grid point ``c``: ``c / ||∇²J(θ0)||₂`` (SGD; ``c`` for a flat objective)
        or ``c`` itself (Adam's learning rate)."""
        if self.optimizer == "adam" or not smoothness0 > 0:
            return float(c)
        return float(c) / smoothness0

    def labels(self) -> tuple[str, ...]:
        return tuple(e.label for e in self.estimators)

    def config(self, label: str) -> EstimatorConfig:
        for e in self.estimators:
            if e.label == label:
                return e
        raise KeyError(label)

    def to_dict(self) -> dict:
        return {"iterations": self.iterations, "batch_size": self.batch_size, "runs": self.runs,
                "gammas": list(self.gammas), "estimators": list(self.labels()),
                "alpha_fw": self.alpha_fw, "margin": self.margin, "grid": self.grid,
                "step_factor": self.step_factor, "step_rule": self.step_rule,
                "step_grid": list(self.step_grid), "tuning_runs": self.tuning_runs,
                "theta_every": self.theta_every, "optimizer": self.optimizer,
                "adam_grid": list(self.adam_grid), "adam_lr": self.adam_lr}


DEFAULT = Protocol()
#: ``--quick``: the same estimators and γ; fewer iterations, a smaller suite and its runs.
QUICK = Protocol(iterations=QUICK_ITERATIONS, batch_size=QUICK_BATCH_SIZE, runs=QUICK_RUNS,
                 theta_every=QUICK_THETA_EVERY)
#: The stage of ``upg-theory verify``: the claims of Fig. 3 only, few iterations.
TINY = Protocol(iterations=25, batch_size=QUICK_BATCH_SIZE, gammas=(0.95,), runs=TINY_RUNS,
                theta_every=QUICK_THETA_EVERY,
                estimators=tuple(e for e in ESTIMATORS
                                 if e.label in ("gpomdp_H", "ugpomdp", "alpha_ugpomdp_0.5")))
