r"""Check 2: how tight are the bounds of eq. (29)?  Search for the largest :math:`\mathbb{E}\|g\|^2/\nu`.

The ratio :math:`\rho = \mathbb{E}\|g(\tau|\theta)\|^2 / \nu(\gamma, \alpha, G^2, r_{\max})` (with
:math:`G^2` of Assumption 5 at the policy and :math:`r_{\max}=\max|r|`) is maximised over
instances (MDP, rewards, policy) for a fixed estimator, by

1. structured families -- one state, self-loops, deterministic transitions; constant rewards
   :math:`r \equiv r_{\max}`; uniform, skewed and near-deterministic policies; a gamma grid;
2. exact maximisation over the rewards: every estimator here is linear in the reward table, so
   :math:`\mathbb{E}\|g\|^2 = r^\top M r` with a positive semi-definite :math:`M`
   (:func:`reward_quadratic_form`, by polarisation of exact second moments), and since
   :math:`\rho` is invariant under :math:`r \mapsto cr` the supremum over :math:`\|r\|_\infty \le 1`
   is attained at a vertex :math:`r\in\{-1,1\}^{SA}` (:func:`best_reward_vertex`);
3. numerical optimisation with :func:`scipy.optimize.minimize` (L-BFGS-B or Nelder-Mead) over
   rewards in :math:`[-1,1]`, policy logits and transition logits, from random starts, within a
   wall-clock budget, each optimum polished by step 2.

Analysis of the supremum (:func:`ratio_analysis`; :math:`x=\gamma^\alpha`, :math:`p=\gamma^{1-\alpha}`):

* Every step of the proof of Theorem 8 is a valid inequality, and the last series of each proof
  sums *exactly* to :math:`f_1(\gamma^\alpha)` resp. :math:`f_2(\gamma^\alpha)/(1-\gamma)^2`
  (the eq. (29) values of the ``alpha_*`` estimators, continuous at :math:`\alpha=0`).  Hence
  :math:`\rho \le 1` for ``alpha_ugpomdp`` / ``alpha_qpgt``, :math:`\rho \le (1+2\gamma)/3` for
  the printed UGPOMDP bound :math:`3/(1-\gamma)^3` and :math:`\rho\le(1+\gamma)/2` for the
  printed Q-PGT and RPG bounds.
* Q-PGT family: with a constant reward :math:`\hat Q = r_{\max}\sum_{t<H_2}x^t` exactly and with
  :math:`\mathbb{E}_{a}\|\nabla\log\pi\|^2 = G^2` in every state (one state, or the same uniform
  policy everywhere) every inequality of (35)-(44) is an equality: :math:`\rho = 1` is attained
  for every :math:`\gamma, \alpha` (the bound is exact), and :math:`\rho = (1+\gamma)/2` for the
  printed Q-PGT / RPG bounds (supremum 1 as :math:`\gamma\to1`).
* UGPOMDP family: with one state and a constant reward,
  :math:`g = r\sum_{t'<H}\psi_{t'}\sum_{t=t'}^{H-1}x^t` and by memorylessness of :math:`H`,
  :math:`\mathbb{E}\|g\|^2 = G^2 r^2 f_2(x)/(1-\gamma^{1+\alpha})`, so

  .. math:: \rho = \frac{(1+\gamma)(1-\gamma)}{(1-\gamma)(1+2\gamma) + \gamma^2(1-\gamma^\alpha)}

  which is 1 at :math:`\gamma = 0`, :math:`(1+\gamma)/(1+2\gamma)` at :math:`\alpha=0` and tends to
  :math:`2/(3+\alpha)` as :math:`\gamma\to1`; against the printed :math:`3/(1-\gamma)^3` it is
  :math:`(1+\gamma)/3`.  The Cauchy-Schwarz step :math:`\|\sum_t r_tv_t\|^2\le\sum_t r_t^2\sum_t\|v_t\|^2`
  is an equality only when all :math:`v_t` are parallel, which the martingale growth
  :math:`\mathbb{E}\|v_t\|^2=(t+1)G^2` used in the next step rules out; the loss tends to 2/3 for long
  horizons.  In the searches (exact maximisation over rewards, optimisation over policies and
  kernels with S <= 3) no instance exceeded this constant-reward value, which suggests that it
  is the supremum, i.e. that the sharp bound for UGPOMDP is
  :math:`G^2r_{\max}^2 f_2(\gamma^\alpha)/(1-\gamma^{1+\alpha})` (:math:`(1+\gamma)G^2r_{\max}^2/(1-\gamma)^3`
  at :math:`\alpha=0`) -- a numerical observation, not a proof.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
from scipy import optimize

from tabular_mdps import FiniteMDP, SoftmaxPolicy, els_constants, save_mdp, save_theta

from .. import bounds
from ._exact import moments_function, second_moment_dense, softmax_scores
from .bound_check import DEFAULT_RTOL, bound_value
from .instances import deterministic_mdp, self_loop_mdp, single_state_mdp
from .result import COUNTEREXAMPLE, NO_COUNTEREXAMPLE, CheckResult

__all__ = [
    "DEFAULT_GAMMAS",
    "ratio",
    "reward_quadratic_form",
    "best_reward_vertex",
    "structured_instances",
    "ratio_analysis",
    "constant_reward_ratio",
    "proof_chain_ratio_bound",
    "tightness_search",
    "tightness_suite",
    "save_instance",
]

#: Default gamma grid of the search.
DEFAULT_GAMMAS = (0.0, 0.1, 0.5, 0.9, 0.99)
#: Largest S*A for which all 2^(S*A - 1) reward sign vectors are enumerated.
MAX_ENUMERATED = 16
#: Relative difference below which two ratios count as equal when choosing the best instance.
TIE_RTOL = 1e-9
#: Bound on every logit of the numerical search (probabilities down to ~e^-24).
LOGIT_BOUND = 12.0


# ----------------------------------------------------------------------------------------
# the objective
# ----------------------------------------------------------------------------------------
def ratio(mdp, policy, estimator: str, alpha=None, form: str = "printed", moments=None,
          bound_scale: float = 1.0) -> float:
    r""":math:`\mathbb{E}\|g\|^2/\nu` with :math:`G^2` at ``policy`` and :math:`r_{\max}` of ``mdp``.

    ``bound_scale`` multiplies :math:`\nu` (values below 1: a deliberately wrong bound).

    Returns 0 when :math:`\nu = 0` and the second moment vanishes (deterministic policy or zero
    rewards: then :math:`g = 0` almost surely).
    """
    moments = moments_function(estimator, alpha) if moments is None else moments
    G2, _ = els_constants(policy)
    nu = bound_value(estimator, mdp.gamma, alpha, G2, mdp.r_max, form) * bound_scale
    E = float(moments(mdp, policy).second_moment)
    if nu > 0:
        return E / nu
    return 0.0 if E <= 0 else float("inf")


def reward_quadratic_form(mdp, policy, estimator: str, alpha=None, moments=None) -> np.ndarray:
    r"""The matrix :math:`M` (SA x SA) with :math:`\mathbb{E}\|g\|^2 = r^\top M r` for every reward table r.

    Every estimator here is linear in the rewards, so its second moment is a quadratic form of
    the flattened reward table (index ``s*A + a``).  It is recovered by polarisation:
    :math:`M_{ii} = E(e_i)`, :math:`M_{ij} = (E(e_i+e_j) - E(e_i) - E(e_j))/2`, i.e.
    :math:`n(n+1)/2` exact second-moment computations.

    Parameters
    ----------
    mdp : FiniteMDP
        Its rewards are ignored.
    policy : SoftmaxPolicy
    estimator : str
    alpha : float, optional

    Returns
    -------
    ndarray, shape (S*A, S*A)
        Symmetric positive semi-definite (up to rounding).
    """
    moments = moments_function(estimator, alpha) if moments is None else moments
    S, A = mdp.n_states, mdp.n_actions
    n = S * A

    def E(rvec):
        return float(moments(mdp.with_rewards(rvec.reshape(S, A)), policy).second_moment)

    return _polarise(E, n)


def _polarise(E, n: int) -> np.ndarray:
    """The symmetric matrix ``M`` of a quadratic form ``E(r) = r^T M r`` on R^n, by polarisation:
    ``M_ii = E(e_i)``, ``M_ij = (E(e_i + e_j) - E(e_i) - E(e_j)) / 2``."""
    eye = np.eye(n)
    diag = np.array([E(eye[i]) for i in range(n)])
    M = np.diag(diag)
    for i, j in itertools.combinations(range(n), 2):
        M[i, j] = M[j, i] = 0.5 * (E(eye[i] + eye[j]) - diag[i] - diag[j])
    return M


def best_reward_vertex(M: np.ndarray, rng=None, n_starts: int = 64) -> tuple[np.ndarray, float]:
    r"""Maximise :math:`r^\top M r` over :math:`r\in\{-1, 1\}^n` (the maximum over the box :math:`[-1,1]^n`).

    A convex quadratic attains its maximum over a box at a vertex; :math:`r` and :math:`-r` give
    the same value.  All :math:`2^{n-1}` vertices are enumerated for ``n <= MAX_ENUMERATED``;
    above that, coordinate-flip ascent from ``n_starts`` random vertices (a lower bound).

    Returns
    -------
    (r, value) : (ndarray (n,), float)
    """
    M = np.asarray(M, dtype=np.float64)
    n = M.shape[0]
    if n == 0:
        return np.zeros(0), 0.0
    if n <= MAX_ENUMERATED:
        best_r, best_v = None, -np.inf
        block = 4096
        total = 2 ** (n - 1)
        for start in range(0, total, block):
            codes = np.arange(start, min(start + block, total))
            bits = (codes[:, None] >> np.arange(n - 1)[None, :]) & 1
            R = np.concatenate([np.ones((codes.size, 1)), 1.0 - 2.0 * bits], axis=1)
            vals = np.einsum("ki,ij,kj->k", R, M, R)
            k = int(np.argmax(vals))
            if vals[k] > best_v:
                best_v, best_r = float(vals[k]), R[k].copy()
        return best_r, best_v
    rng = np.random.default_rng(rng)
    best_r, best_v = None, -np.inf
    for _ in range(int(n_starts)):
        r = rng.choice([-1.0, 1.0], size=n)
        improved = True
        while improved:
            improved = False
            Mr = M @ r
            # flipping r_i changes the value by -4 r_i (Mr)_i + 4 M_ii
            gain = -4.0 * r * Mr + 4.0 * np.diag(M)
            i = int(np.argmax(gain))
            if gain[i] > 1e-12 * max(abs(r @ Mr), 1.0):
                r[i] = -r[i]
                improved = True
        v = float(r @ M @ r)
        if v > best_v:
            best_v, best_r = v, r.copy()
    return best_r, best_v


# ----------------------------------------------------------------------------------------
# closed forms of the analysis
# ----------------------------------------------------------------------------------------
def _pow(g, a):
    return 0.0 if g == 0.0 else float(np.exp(a * np.log(g)))


def constant_reward_ratio(estimator: str, gamma: float, alpha=None, form: str = "printed") -> float:
    r"""Exact :math:`\rho` of one state with a constant reward (any policy: :math:`G^2` cancels).

    ``alpha_qpgt`` (any alpha), ``qpgt``, ``rpg``:
    :math:`\mathbb{E}\|g\|^2 = G^2r^2 f_2(x)/(1-\gamma)^2` (every inequality of (35)-(44) is an
    equality).  ``ugpomdp`` / ``alpha_ugpomdp``: :math:`\mathbb{E}\|g\|^2 = G^2 r^2
    f_2(x)/(1-\gamma^{1+\alpha})`, from :math:`g = r\sum_{t'<H}\psi_{t'}\,x^{t'}\sum_{u<H-t'}x^u`,
    orthogonality of the scores and :math:`P(H>t') = p^{t'}` with :math:`H - t'\mid H>t' \sim H`.

    Parameters
    ----------
    estimator : str
    gamma : float
    alpha : float, optional
    form : {"printed", "unrelaxed"}

    Returns
    -------
    float
    """
    a = 0.5 if estimator == "rpg" else (float(alpha) if estimator.startswith("alpha_") else 0.0)
    g = float(gamma)
    x = _pow(g, a) if a > 0 else 1.0
    f2 = float(bounds.f2(x, g))
    if estimator in ("qpgt", "alpha_qpgt", "rpg"):
        E = f2 / (1.0 - g) ** 2
    else:
        E = f2 / (1.0 - g * x)  # 1 - gamma^(1 + alpha)
    return E / bound_value(estimator, g, alpha if estimator.startswith("alpha_") else None, 1.0, 1.0, form)


def proof_chain_ratio_bound(estimator: str, gamma: float, alpha=None, form: str = "printed") -> float:
    r"""Upper bound on :math:`\rho` implied by the (valid) proof chain of Theorem 8.

    The chain ends in :math:`f_1(\gamma^\alpha)` resp. :math:`f_2(\gamma^\alpha)/(1-\gamma)^2`
    evaluated exactly (``form="unrelaxed"`` of :func:`upg_theory.bounds.nu`), so the bound on
    :math:`\rho` is ``nu(unrelaxed) / nu(form)``: 1 for the ``alpha_*`` estimators,
    :math:`(1+2\gamma)/3` for the printed UGPOMDP bound and :math:`(1+\gamma)/2` for the printed
    Q-PGT and RPG bounds.
    """
    a = alpha if estimator.startswith("alpha_") else None
    return (bound_value(estimator, gamma, a, 1.0, 1.0, "unrelaxed")
            / bound_value(estimator, gamma, a, 1.0, 1.0, form))


def ratio_analysis(estimator: str, alpha=None, gammas=DEFAULT_GAMMAS, form: str = "printed") -> dict:
    """Analytic lower bound (one state, constant reward) and proof-chain upper bound of the supremum of rho.

    Returns
    -------
    dict
        ``per_gamma``: list of ``{gamma, constant_reward_lower_bound, proof_chain_upper_bound}``;
        ``limit_gamma_to_0`` and ``limit_gamma_to_1`` of both; a sentence ``summary``.
    """
    rows = [{"gamma": float(g), "constant_reward_lower_bound": constant_reward_ratio(estimator, g, alpha, form),
             "proof_chain_upper_bound": proof_chain_ratio_bound(estimator, g, alpha, form)}
            for g in gammas]
    lim0 = {"lower": constant_reward_ratio(estimator, 0.0, alpha, form),
            "upper": proof_chain_ratio_bound(estimator, 0.0, alpha, form)}
    # gamma -> 1 in closed form (see the module notes): the printed and unrelaxed forms of nu agree
    # to first order there, the constant-reward ratio tends to 2/(3+alpha) for the UGPOMDP family
    # and to 1 for the Q-PGT family, and the proof-chain bound tends to 1
    a = 0.5 if estimator == "rpg" else (float(alpha) if estimator.startswith("alpha_") else 0.0)
    lim1 = {"lower": 1.0 if estimator in ("qpgt", "alpha_qpgt", "rpg") else 2.0 / (3.0 + a), "upper": 1.0}
    if estimator in ("qpgt", "alpha_qpgt", "rpg"):
        summary = ("attained: one state (or equal action entropy everywhere) with a constant reward makes "
                   "every inequality of the proof an equality; sup rho = nu(unrelaxed)/nu")
    else:
        summary = ("sup rho lies between the constant-reward value and the proof-chain bound; both tend to "
                   "the same value as gamma -> 0, the Cauchy-Schwarz step loses up to a factor 2/(3+alpha) "
                   "as gamma -> 1")
    return {"estimator": estimator, "alpha": alpha, "form": form, "per_gamma": rows,
            "limit_gamma_to_0": lim0, "limit_gamma_to_1": lim1, "summary": summary}


# ----------------------------------------------------------------------------------------
# instances
# ----------------------------------------------------------------------------------------
def structured_instances(gammas=DEFAULT_GAMMAS, rng=None) -> list[tuple[str, FiniteMDP, np.ndarray]]:
    """Structured candidates ``(name, mdp, theta)``: one state / self-loops / deterministic
    transitions, constant rewards, uniform, skewed and near-deterministic policies, for each gamma."""
    rng = np.random.default_rng(rng)
    out = []
    for g in gammas:
        g = float(g)
        for A in (2, 3, 4):
            out.append((f"single_state_A{A}_uniform_g{g:g}", single_state_mdp(A, g), np.zeros((1, A))))
        out.append((f"single_state_A2_skewed1_g{g:g}", single_state_mdp(2, g), np.array([[1.0, 0.0]])))
        out.append((f"single_state_A3_neardet5_g{g:g}", single_state_mdp(3, g), np.array([[5.0, 0.0, 0.0]])))
        out.append((f"single_state_A2_neardet10_g{g:g}", single_state_mdp(2, g), np.array([[10.0, 0.0]])))
        out.append((f"self_loop_S3A2_uniform_g{g:g}", self_loop_mdp(3, 2, g), np.zeros((3, 2))))
        out.append((f"self_loop_S2A2_mixed_g{g:g}", self_loop_mdp(2, 2, g), np.array([[0.0, 0.0], [2.0, 0.0]])))
        out.append((f"deterministic_S3A2_uniform_g{g:g}", deterministic_mdp(3, 2, g, rng=rng), np.zeros((3, 2))))
        out.append((f"deterministic_S3A2_neardet8_g{g:g}", deterministic_mdp(3, 2, g, rng=rng),
                    8.0 * rng.standard_normal((3, 2))))
    return out


def _instance_record(name, mdp, theta, value, source):
    return {"name": name, "source": source, "ratio": float(value), "gamma": float(mdp.gamma),
            "P": np.asarray(mdp.to_dense().P), "r": np.asarray(mdp.r), "rho": np.asarray(mdp.rho),
            "theta": np.asarray(theta, dtype=np.float64)}


def _vertex_polish(mdp, theta, estimator, alpha, form, est, rng, bound_scale=1.0):
    """Best reward vertex for fixed (P, rho, theta): returns (mdp with those rewards, ratio)."""
    pol = SoftmaxPolicy(theta)
    G2, _ = els_constants(pol)
    nu1 = bound_value(estimator, mdp.gamma, alpha, G2, 1.0, form) * bound_scale
    if nu1 <= 0:
        return mdp, 0.0
    M = _dense_quadratic_form(mdp, theta, estimator, alpha)
    r, val = best_reward_vertex(M, rng=rng)
    return mdp.with_rewards(r.reshape(mdp.n_states, mdp.n_actions)), val / nu1


def _dense_quadratic_form(mdp, theta, estimator, alpha) -> np.ndarray:
    """:func:`reward_quadratic_form` by polarisation of the closed form
    :func:`~upg_theory.checks._exact.second_moment_dense` (no MDP built per reward vector)."""
    S, A = mdp.n_states, mdp.n_actions
    n = S * A
    P, rho, g = np.asarray(mdp.to_dense().P), np.asarray(mdp.rho), mdp.gamma

    def E(rvec):
        return float(np.real(second_moment_dense(P, rvec.reshape(S, A), rho, theta, g, estimator, alpha)))

    return _polarise(E, n)


def _dense_ratio(x, S, A, gamma, estimator, alpha, nu1):
    r"""The search objective :math:`\rho(x)` in closed form, complex-step safe.

    ``nu`` of eq. (29) is :math:`\nu_1 G^2 r_{\max}^2` (``nu1`` at :math:`G^2 = r_{\max} = 1`);
    :math:`G^2 = \max_s E_a\|\psi\|^2` and :math:`r_{\max} = \max|r|` are taken at the real
    parts' maximisers, so their complex-step derivatives are the one-sided derivatives there.
    ``x`` may be a batch (m, n_x) of points (e.g. the complex-step directions of one gradient);
    each row gets the value it would get alone, up to the rounding of stacked products.
    """
    x = np.asarray(x)
    r, theta, P, rho = _unpack(x, S, A)
    rv = r.reshape(*x.shape[:-1], S * A)
    k = np.argmax(np.abs(rv.real), axis=-1)[..., None]
    r_max = np.take_along_axis(rv, k, axis=-1)[..., 0]
    r_max = r_max * np.sign(r_max.real)
    pi, Psi = softmax_scores(theta)
    es = np.sum(pi * np.diagonal(Psi, axis1=-2, axis2=-1).reshape(pi.shape), axis=-1)
    G2 = np.take_along_axis(es, np.argmax(es.real, axis=-1)[..., None], axis=-1)[..., 0]
    zero = r_max.real == 0.0
    if np.all(zero):
        return 0.0 * x[..., 0]
    E = second_moment_dense(P, r, rho, theta, gamma, estimator, alpha)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = E / (nu1 * G2 * r_max * r_max)
    return np.where(zero, 0.0 * x[..., 0], out)


def _complex_step_gradient(x, S, A, gamma, estimator, alpha, nu1, h):
    """``grad rho(x)`` by complex steps ``Im rho(x + i h e_j) / h``, all directions in one batch
    (one direction at a time if the batch fails: a direction that fails has derivative 0)."""
    xc = np.tile(x.astype(np.complex128), (x.size, 1))
    xc[np.arange(x.size), np.arange(x.size)] += 1j * h
    try:
        return np.imag(_dense_ratio(xc, S, A, gamma, estimator, alpha, nu1)) / h
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        pass
    grad = np.zeros(x.size)
    for j in range(x.size):
        try:
            grad[j] = np.imag(_dense_ratio(xc[j], S, A, gamma, estimator, alpha, nu1)) / h
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            grad[j] = 0.0
    return grad


class _OutOfTime(Exception):
    pass


def _softmax(z):
    z = z - np.max(z.real, axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def _unpack(x, S, A):
    """``(r, theta, P, rho)`` of a point ``x`` (or of a batch of points, leading axes kept)."""
    n = S * A
    lead = x.shape[:-1]
    r = x[..., :n].reshape(*lead, S, A)  # within [-1, 1]: the optimisers keep x inside its bounds
    theta = x[..., n:2 * n].reshape(*lead, S, A)
    P = _softmax(x[..., 2 * n:2 * n + n * S].reshape(*lead, S, A, S))
    rho = _softmax(x[..., 2 * n + n * S:])
    return r, theta, P, rho


def _numerical_search(estimator, alpha, form, est, gamma, S, A, deadline, rng, method, maxiter,
                      bound_scale=1.0):
    """One random-start local optimisation of rho; returns (value, mdp, theta) of the best point seen."""
    n = S * A
    x0 = np.concatenate([
        rng.choice([rng.uniform(-1, 1, n), np.ones(n)]),
        rng.choice([0.1, 1.0, 3.0]) * rng.standard_normal(n),
        3.0 * rng.standard_normal(n * S),
        rng.standard_normal(S),
    ])
    lo = np.concatenate([-np.ones(n), -LOGIT_BOUND * np.ones(n + n * S + S)])
    hi = -lo
    best = {"value": -np.inf, "x": x0}

    def build(x):
        r, theta, P, rho = _unpack(x, S, A)
        return FiniteMDP(P, r, rho, gamma), theta

    nu1 = bound_value(estimator, gamma, alpha, 1.0, 1.0, form) * bound_scale
    h = 1e-30  # complex step: exact derivatives to rounding (no subtractive cancellation)

    def value(x):
        if time.perf_counter() > deadline:
            raise _OutOfTime
        try:
            v = float(np.real(_dense_ratio(x, S, A, gamma, estimator, alpha, nu1)))
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return 0.0
        if not np.isfinite(v):
            return 0.0
        if v > best["value"]:
            best["value"], best["x"] = v, np.array(x)
        return v

    def objective(x):
        return -value(x)

    def objective_and_gradient(x):
        v = value(x)
        grad = np.zeros_like(x)
        if v != 0.0:
            grad = _complex_step_gradient(x, S, A, gamma, estimator, alpha, nu1, h)
        return -v, -grad

    try:
        if method == "Nelder-Mead":
            optimize.minimize(objective, x0, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                              options={"maxiter": maxiter, "xatol": 1e-6, "fatol": 1e-10})
        else:
            optimize.minimize(objective_and_gradient, x0, jac=True, method="L-BFGS-B",
                              bounds=list(zip(lo, hi)), options={"maxiter": maxiter})
    except _OutOfTime:
        pass
    mdp, theta = build(best["x"])
    return best["value"], mdp, theta


# ----------------------------------------------------------------------------------------
# the search
# ----------------------------------------------------------------------------------------
def save_instance(record: dict, folder, stem: str) -> Path:
    """Write an instance to ``folder/stem.npz`` (the MDP) and ``folder/stem.theta.npy`` (the logits).

    Uses :func:`tabular_mdps.save_mdp` / :func:`tabular_mdps.save_theta` (atomic; readable with
    :func:`tabular_mdps.load_mdp` / :func:`tabular_mdps.load_theta` and the ``--mdp`` / ``--theta``
    options of the command line); both hold plain float arrays only (``allow_pickle=False``
    suffices).

    Returns
    -------
    Path
        The ``.npz`` file of the MDP.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}.npz"
    save_mdp(FiniteMDP(record["P"], record["r"], record["rho"], record["gamma"]), path)
    save_theta(record["theta"], folder / f"{stem}.theta.npy")
    return path


def tightness_search(estimator: str, alpha=None, *, gammas=DEFAULT_GAMMAS, budget_seconds: float = 10.0,
                     sizes=((1, 2), (1, 3), (2, 2), (3, 2)), form: str = "printed", method: str = "L-BFGS-B",
                     maxiter: int = 200, rng=None, out_dir=None, rtol: float = DEFAULT_RTOL,
                     bound_scale: float = 1.0, max_searches: int | None = None) -> CheckResult:
    r"""Maximise :math:`\mathbb{E}\|g\|^2/\nu` for one estimator over structured and optimised instances.

    Parameters
    ----------
    estimator : str
        One of the geometric-horizon estimators of eq. (29).
    alpha : float, optional
        For the ``alpha_*`` estimators.
    gammas : sequence of float
        Discount factors of the structured families and of the numerical search.
    budget_seconds : float
        Wall-clock budget.  The constant-reward structured candidates are always evaluated (a
        few dozen exact solves); the best-reward-vertex polish of the structured candidates runs
        within the first half of the budget and the numerical search in the rest (a search or
        polish started before the deadline is finished).  0 evaluates the structured candidates
        only.
    sizes : sequence of (S, A)
        MDP sizes of the numerical search (cycled through together with ``gammas``).
    form : {"printed", "unrelaxed"}
        Form of :math:`\nu`.
    method : {"L-BFGS-B", "Nelder-Mead"}
    maxiter : int
        Iteration limit of each local optimisation.
    rng : None, int or Generator
    out_dir : path, optional
        If given and a counterexample (ratio > 1) is found, the instance is saved there as
        ``counterexample_<estimator>[_alpha<alpha>].npz`` and ``.theta.npy`` (:func:`save_instance`).
    rtol : float
        Rounding tolerance of ``ratio <= 1``.
    bound_scale : float
        Multiplies :math:`\nu` (values below 1: a deliberately wrong bound, for power checks).
    max_searches : int, optional
        Stop the numerical phase after this many local optimisations even if time remains.

    Returns
    -------
    CheckResult
        ``numbers``: ``max_ratio``, ``best_instance`` (name, source, gamma), ``max_ratio_per_gamma``,
        ``analysis`` (:func:`ratio_analysis`), ``n_evaluated``, ``saved_to``; ``rows``: the best
        value of every structured candidate and every numerical search.
    """
    if method not in ("L-BFGS-B", "Nelder-Mead"):
        raise ValueError(f"method must be 'L-BFGS-B' or 'Nelder-Mead'; got {method!r}")
    return _tightness_search(estimator, alpha, gammas, budget_seconds, sizes, form, method,
                             maxiter, rng, out_dir, rtol, bound_scale, max_searches)


class _Incumbent:
    """Every evaluated candidate (``rows``) and the best one so far (``best``, an instance record)."""

    def __init__(self):
        self.rows, self.best = [], None

    def consider(self, name, mdp, theta, value, source) -> None:
        self.rows.append({"name": name, "source": source, "gamma": float(mdp.gamma),
                          "n_states": mdp.n_states, "n_actions": mdp.n_actions, "ratio": float(value)})
        # a later candidate replaces the incumbent only if larger beyond rounding, so that ties
        # (e.g. the many instances on which a bound is attained exactly) keep the first, simplest one
        if self.best is None or value > self.best["ratio"] * (1.0 + TIE_RTOL):
            self.best = _instance_record(name, mdp, theta, value, source)


def _tightness_search(estimator, alpha, gammas, budget_seconds, sizes, form, method, maxiter, rng,
                      out_dir, rtol, bound_scale, max_searches) -> CheckResult:
    if not (np.isfinite(budget_seconds) and budget_seconds >= 0):
        raise ValueError(f"budget_seconds must be a non-negative number; got {budget_seconds!r}")
    if not (np.isfinite(bound_scale) and bound_scale > 0):
        raise ValueError(f"bound_scale must be a positive number; got {bound_scale!r}")
    rng = np.random.default_rng(rng)
    est = moments_function(estimator, alpha)
    inc = _Incumbent()
    start = time.perf_counter()
    deadline = start + float(budget_seconds)
    # 1: structured families with a constant reward (cheap; always run in full)
    structured = structured_instances(gammas, rng=rng)
    for name, mdp, theta in structured:
        inc.consider(name + "_const", mdp, theta,
                     ratio(mdp, SoftmaxPolicy(theta), estimator, alpha, form, moments=est, bound_scale=bound_scale),
                     "structured")
    # 2: best reward vertex of each structured instance, smallest S*A first, within half the budget
    half = start + 0.5 * float(budget_seconds)
    for name, mdp, theta in sorted(structured, key=lambda t: t[1].n_states * t[1].n_actions):
        if time.perf_counter() >= half:
            break
        mdp_v, val = _vertex_polish(mdp, theta, estimator, alpha, form, est, rng, bound_scale)
        inc.consider(name + "_vertex", mdp_v, theta, val, "structured+vertex")
    # 3: numerical optimisation with the rest of the budget
    k = 0
    while (budget_seconds > 0 and time.perf_counter() < deadline and len(gammas) and len(sizes)
           and (max_searches is None or k < max_searches)):
        # gammas cycle fastest, so that a short budget still covers the whole gamma grid
        g = float(gammas[k % len(gammas)])
        S, A = sizes[(k // len(gammas)) % len(sizes)]
        value, mdp, theta = _numerical_search(estimator, alpha, form, est, g, S, A, deadline, rng,
                                              method, maxiter, bound_scale)
        k += 1
        if not np.isfinite(value):
            continue
        inc.consider(f"search{k}_S{S}A{A}_g{g:g}", mdp, theta, value, method)
        if time.perf_counter() < deadline:
            mdp_v, val = _vertex_polish(mdp, theta, estimator, alpha, form, est, rng, bound_scale)
            inc.consider(f"search{k}_S{S}A{A}_g{g:g}_vertex", mdp_v, theta, val, method + "+vertex")
    inputs = {"estimator": estimator, "alpha": None if alpha is None else float(alpha), "form": form,
              "gammas": [float(g) for g in gammas], "budget_seconds": float(budget_seconds),
              "sizes": [list(s) for s in sizes], "method": method, "rtol": float(rtol),
              "bound_scale": float(bound_scale)}
    return _search_result(inc, inputs, k, out_dir, alpha, gammas)


def _search_result(inc: _Incumbent, inputs: dict, n_searches: int, out_dir, alpha, gammas) -> CheckResult:
    """The :class:`CheckResult` of a tightness search from its candidates (saves a counterexample)."""
    estimator, rows, best = inputs["estimator"], inc.rows, inc.best
    per_gamma = {}
    for r in rows:
        key = f"{r['gamma']:g}"
        per_gamma[key] = max(per_gamma.get(key, -np.inf), r["ratio"])
    analysis = ratio_analysis(estimator, alpha, gammas, inputs["form"])
    max_ratio = best["ratio"]
    verdict = COUNTEREXAMPLE if max_ratio > 1.0 + inputs["rtol"] else NO_COUNTEREXAMPLE
    saved = None
    if verdict == COUNTEREXAMPLE and out_dir is not None:
        stem = f"counterexample_{estimator}" + ("" if alpha is None else f"_alpha{float(alpha):g}")
        saved = str(save_instance(best, out_dir, stem))
    return CheckResult(
        name="tightness_search", inputs=inputs,
        numbers={"max_ratio": max_ratio,
                 "best_instance": {"name": best["name"], "source": best["source"], "gamma": best["gamma"],
                                   "n_states": int(best["P"].shape[0]), "n_actions": int(best["P"].shape[1]),
                                   "P": best["P"], "r": best["r"], "rho": best["rho"], "theta": best["theta"]},
                 "max_ratio_per_gamma": per_gamma, "analysis": analysis, "n_evaluated": len(rows),
                 "n_numerical_searches": n_searches, "saved_to": saved},
        verdict=verdict,
        detail=(f"{estimator}" + ("" if alpha is None else f" (alpha={float(alpha):g})")
                + f": largest E||g||^2/nu = {max_ratio:.6g} on {best['name']} (gamma={best['gamma']:g})"
                + ("; COUNTEREXAMPLE to eq. (29)" if verdict == COUNTEREXAMPLE else "")),
        rows=tuple(rows))


def tightness_suite(configs=None, *, budget_seconds: float = 30.0, gammas=DEFAULT_GAMMAS,
                    form: str = "printed", rng=None, out_dir=None, **kwargs) -> CheckResult:
    """:func:`tightness_search` for several ``(estimator, alpha)`` configurations, budget split evenly.

    Parameters
    ----------
    configs : list of (str, float or None), optional
        Default: ugpomdp, qpgt, rpg, alpha_ugpomdp and alpha_qpgt at alpha in {0.25, 0.5, 0.75}.
    budget_seconds : float
        Total numerical-search budget.
    gammas, form, rng, out_dir, **kwargs
        Passed to :func:`tightness_search`.

    Returns
    -------
    CheckResult
        ``rows``: one summary per configuration; ``numbers``: ``max_ratio_per_config``.
    """
    if configs is None:
        configs = [("ugpomdp", None), ("qpgt", None), ("rpg", None)] + [
            (name, a) for name in ("alpha_ugpomdp", "alpha_qpgt") for a in (0.25, 0.5, 0.75)]
    rng = np.random.default_rng(rng)
    streams = rng.spawn(len(configs))
    results = [tightness_search(name, a, gammas=gammas, budget_seconds=budget_seconds / max(len(configs), 1),
                                form=form, rng=s, out_dir=out_dir, **kwargs)
               for (name, a), s in zip(configs, streams)]
    rows = tuple({"estimator": res.inputs["estimator"], "alpha": res.inputs["alpha"],
                  "max_ratio": res.numbers["max_ratio"], "best_instance": res.numbers["best_instance"]["name"],
                  "best_gamma": res.numbers["best_instance"]["gamma"],
                  "max_ratio_per_gamma": res.numbers["max_ratio_per_gamma"],
                  "analysis_limit_gamma_to_1": res.numbers["analysis"]["limit_gamma_to_1"],
                  "verdict": res.verdict, "saved_to": res.numbers["saved_to"]} for res in results)
    verdict = COUNTEREXAMPLE if any(r.verdict == COUNTEREXAMPLE for r in results) else NO_COUNTEREXAMPLE
    return CheckResult(
        name="tightness_suite",
        inputs={"configs": [[n, a] for n, a in configs], "budget_seconds": float(budget_seconds),
                "gammas": [float(g) for g in gammas], "form": form},
        numbers={"max_ratio_per_config": {f"{n}" + ("" if a is None else f"@{a:g}"): r.numbers["max_ratio"]
                                          for (n, a), r in zip(configs, results)}},
        verdict=verdict,
        detail="; ".join(r.detail for r in results),
        rows=rows)
