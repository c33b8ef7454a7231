r"""One training run: policy gradient, eq. (10), with the exact :math:`J` of every iterate.

.. math::
    \theta^{(k+1)} = \theta^{(k)} + \eta\,\frac1m\sum_{i=1}^m g(\tau_i \mid \theta^{(k)}),
    \qquad J^{(k)} = \rho^\top V^{\pi_{\theta^{(k)}}} \ \text{(a linear solve)}.

The estimates come from the public ``estimator.sample`` of :mod:`upg_theory.estimators` and the
exact values from :class:`tabular_mdps.PolicyEvaluation` (one factorisation per iterate), so
faster samplers and evaluations are used without change here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Instance", "prepare_instance", "step_size", "RunTrace", "train", "kept_iterations"]


@dataclass(frozen=True)
class Instance:
    r"""An MDP at one γ with everything the runs and the statistics need.

    Attributes
    ----------
    key : str
        ``"<mdp name>@g<gamma>"``.
    mdp : FiniteMDP
    theta0 : ndarray (S, A)
        Initial logits (zero: the uniform policy).
    eta : float
        The base step :math:`c/\|\nabla^2 J(\theta^{(0)})\|_2` (:func:`step_size`): the step of
        every estimator under the ``"shared"`` rule.
    J0, J_star : float
        :math:`J(\theta^{(0)})` and :math:`J^*` (policy iteration).
    smoothness0 : float
        :math:`\|\nabla^2 J(\theta^{(0)})\|_2`.
    etas : tuple of (label, float)
        Per-estimator steps (:mod:`.stepsize`); an estimator not listed uses ``eta``.
    step_rule : str
        The rule that set ``etas``: ``"tuned"`` or ``"shared"``.
    """

    key: str
    name: str
    gamma: float
    mdp: object
    theta0: np.ndarray
    eta: float
    J0: float
    J_star: float
    smoothness0: float
    description: str = ""
    etas: tuple = ()
    step_rule: str = "shared"

    def eta_for(self, label: str) -> float:
        """The step of estimator ``label`` on this instance."""
        return float(dict(self.etas).get(label, self.eta))

    @property
    def gap(self) -> float:
        """:math:`J^* - J(\\theta^{(0)})`, the normaliser of the statistics."""
        return float(self.J_star - self.J0)


def step_size(mdp, theta0, factor: float = 0.1) -> tuple[float, float]:
    r"""``(eta, L0)`` with :math:`L_0 = \|\nabla^2 J(\theta^{(0)})\|_2` (exact Hessian) and
    :math:`\eta = c/L_0`, ``c = factor`` (see :mod:`upg_theory.experiments.protocol` for why).

    A zero Hessian (a flat objective) gives ``eta = factor``.
    """
    from tabular_mdps import SoftmaxPolicy, policy_hessian

    L0 = float(np.linalg.norm(policy_hessian(mdp, SoftmaxPolicy(theta0)), 2))
    return (factor / L0 if L0 > 0 else factor), L0


def prepare_instance(name: str, mdp, gamma: float, description: str = "",
                     step_factor: float = 0.1) -> Instance:
    """The instance of ``mdp`` at discount ``gamma``: uniform start, J0, J*, step size."""
    from tabular_mdps import PolicyEvaluation, SoftmaxPolicy, optimal_value

    m = mdp.with_gamma(float(gamma))
    theta0 = np.zeros((m.n_states, m.n_actions))
    J0 = float(PolicyEvaluation(m, SoftmaxPolicy(theta0)).J)
    J_star = float(optimal_value(m, method="pi").J_star)
    eta, L0 = step_size(m, theta0, step_factor)
    return Instance(key=f"{name}@g{gamma:g}", name=name, gamma=float(gamma), mdp=m, theta0=theta0,
                    eta=eta, J0=J0, J_star=J_star, smoothness0=L0, description=description)


@dataclass(frozen=True)
class RunTrace:
    """One run: exact ``J`` (K+1,) of the iterates and cumulative ``interactions`` (K+1,).

    ``interactions[k]`` is the number of transitions sampled before iterate ``k`` was reached
    (``interactions[0] = 0``): iterate ``k`` is the policy in force from ``interactions[k]`` on.
    ``thetas`` (n, S, A) are the iterates ``theta_iterations`` (n,) kept by ``train(...,
    theta_every=k)``: every k-th and the last (empty when ``theta_every = 0``).
    """

    J: np.ndarray
    interactions: np.ndarray
    theta_iterations: np.ndarray = None
    thetas: np.ndarray = None


def kept_iterations(K: int, every: int) -> np.ndarray:
    """Iterates whose θ a run keeps: ``0, every, 2 every, ...`` and ``K`` (none if ``every < 1``)."""
    if every < 1:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.append(np.arange(0, K + 1, every), K)).astype(np.int64)


def train(mdp, theta0, estimator, eta: float, K: int, m: int, seed, *,
          theta_every: int = 0) -> RunTrace:
    """Run PG (eq. 10) for ``K`` updates with batches of ``m`` trajectories.

    Parameters
    ----------
    mdp : FiniteMDP
    theta0 : ndarray (S, A)
    estimator : object with ``.sample(mdp, policy, n, rng)``
    eta : float
    K, m : int
    seed : SeedSequence, int or Generator
        The run's stream (``np.random.default_rng(seed)``).
    theta_every : int, optional
        Keep θ of every ``theta_every``-th iterate and the last (0: none).

    Returns
    -------
    RunTrace
    """
    from tabular_mdps import PolicyEvaluation, SoftmaxPolicy

    rng = np.random.default_rng(seed)
    theta = np.array(theta0, dtype=np.float64)
    J = np.empty(K + 1)
    inter = np.zeros(K + 1, dtype=np.int64)
    keep = kept_iterations(K, int(theta_every))
    thetas = np.empty((len(keep),) + theta.shape)
    for k in range(K + 1):
        pol = SoftmaxPolicy(theta)
        J[k] = float(PolicyEvaluation(mdp, pol).J)
        if k in keep:
            thetas[int(np.searchsorted(keep, k))] = theta
        if k == K:
            break
        s = estimator.sample(mdp, pol, m, rng=rng)
        inter[k + 1] = inter[k] + int(np.sum(s.lengths))
        theta = theta + eta * np.mean(s.grads, axis=0).reshape(theta.shape)
    return RunTrace(J=J, interactions=inter, theta_iterations=keep, thetas=thetas)
