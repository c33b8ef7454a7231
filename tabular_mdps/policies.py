"""Softmax policies on a finite MDP and their score functions (Section 2.2, Assumption 5).

Two parametrisations share one interface:

* :class:`LogLinearPolicy` — ``pi(a|s) ∝ exp(theta · phi(s, a))`` with features ``phi`` (S, A, d);
* :class:`SoftmaxPolicy` — the tabular case ``theta`` (S, A), i.e. one-hot features, with the
  score algebra done by index arithmetic instead of dense (S, A, S*A) arrays.

For both, with ``phi_bar(s) = sum_b pi(b|s) phi(s, b)``,

.. math:: \\nabla_\\theta \\log\\pi(a|s) = \\phi(s,a) - \\bar\\phi(s), \\qquad
          \\nabla^2_\\theta \\log\\pi(a|s) = -\\mathrm{Cov}_{b\\sim\\pi(\\cdot|s)}[\\phi(s,b)],

so the Hessian of the log-policy does not depend on ``a``. Parameters are flat vectors (d,);
tabular ``theta`` is flattened in C order (index ``s*A + a``). Complex parameters are accepted so
that derivatives can be taken by complex-step differentiation.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SoftmaxPolicy", "LogLinearPolicy", "els_constants", "uniform_policy"]


def _softmax(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax over the last axis; shift by the real max (exact, also for complex input)."""
    shift = np.max(logits.real, axis=-1, keepdims=True)
    z = np.exp(logits - shift)
    return z / z.sum(axis=-1, keepdims=True)


def _complement(p: np.ndarray) -> np.ndarray:
    """``1 - p[..., a] = sum_{b != a} p[..., b]`` as a sum of the other entries (no cancellation).

    ``1 - p_a`` computed by subtraction loses all relative accuracy when ``p_a -> 1`` (a
    near-deterministic policy); exclusive prefix + suffix sums of the non-negative entries keep it.
    Analytic in ``p`` (sums only), so it is safe under complex-step differentiation.
    """
    zero = np.zeros_like(p[..., :1])
    prefix = np.concatenate([zero, np.cumsum(p[..., :-1], axis=-1)], axis=-1)
    suffix = np.concatenate([np.cumsum(p[..., :0:-1], axis=-1)[..., ::-1], zero], axis=-1)
    return prefix + suffix


def _softmax_covariances(p: np.ndarray) -> np.ndarray:
    """``diag(p) - p p^T`` per row of ``p`` (S, A) -> (S, A, A), diagonal as ``p_a (1 - p_a)`` stably."""
    cov = -np.einsum("sa,sb->sab", p, p)
    idx = np.arange(p.shape[-1])
    cov[:, idx, idx] = p * _complement(p)
    return cov


def _centred_values(pi: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``delta(s, a) = q(s, a) - sum_b pi(b|s) q(s, b)``, without cancellation as ``pi -> one-hot``.

    With a reference action ``a*(s) = argmax_b pi(b|s)``,
    ``delta(s, a) = (q(s,a) - q(s,a*)) - sum_b pi(b|s) (q(s,b) - q(s,a*))``: the mean is a sum of
    terms weighted by the small probabilities, so ``delta(s, a*)`` keeps its relative accuracy.
    (The direct form ``q - E q`` subtracts two nearly equal numbers.) Analytic in ``pi`` and ``q``.
    """
    ref = np.argmax(pi.real, axis=-1)
    q_ref = np.take_along_axis(q, ref[..., None], axis=-1)
    dq = q - q_ref
    return dq - np.sum(pi * dq, axis=-1, keepdims=True)


class LogLinearPolicy:
    """Log-linear softmax policy ``pi(a|s) ∝ exp(theta · phi(s, a))``.

    Parameters
    ----------
    features : array_like, shape (S, A, d)
        Feature vectors ``phi(s, a)``.
    theta : array_like, shape (d,)
        Parameters (float or complex).
    """

    def __init__(self, features, theta):
        phi = np.asarray(features, dtype=np.float64)
        if phi.ndim != 3:
            raise ValueError(f"features must have shape (S, A, d), got {phi.shape}")
        th = np.asarray(theta)
        th = th.astype(np.complex128 if np.iscomplexobj(th) else np.float64)
        if th.shape != (phi.shape[2],):
            raise ValueError(f"theta must have shape ({phi.shape[2]},), got {th.shape}")
        if not np.all(np.isfinite(th)):
            raise ValueError("theta contains NaN or inf")
        self.features = phi
        self.theta = th
        self.n_states, self.n_actions, self.n_params = phi.shape
        self.probs = _softmax(np.einsum("sad,d->sa", phi, th))

    def with_params(self, theta) -> "LogLinearPolicy":
        """The same parametrisation at another flat parameter vector."""
        return LogLinearPolicy(self.features, theta)

    @property
    def params(self) -> np.ndarray:
        """Flat parameter vector (d,)."""
        return self.theta

    @property
    def mean_features(self) -> np.ndarray:
        """``phi_bar(s) = E_{a~pi(.|s)} phi(s, a)``, shape (S, d)."""
        return np.einsum("sa,sad->sd", self.probs, self.features)

    @property
    def scores(self) -> np.ndarray:
        """``grad_theta log pi(a|s)`` for every (s, a), shape (S, A, d)."""
        return self.features - self.mean_features[:, None, :]

    def score_sum(self, w) -> np.ndarray:
        """``sum_{s,a} w[..., s, a] grad log pi(a|s)``, shape (..., d).

        The contraction every estimator needs: a trajectory's gradient estimate is a weighted sum
        of scores, with weights accumulated per (s, a).
        """
        w = np.asarray(w)
        return np.einsum("...sa,sad->...d", w, self.scores)

    def expected_score(self, c, q) -> np.ndarray:
        """``sum_s c(s) E_{a~pi(.|s)}[q(s,a) grad log pi(a|s)]``, shape (d,) — the form of eq. (5).

        Equal to ``score_sum(c[:, None] * pi * q)``, but evaluated as
        ``sum_{s,a} c(s) pi(a|s) delta(s,a) phi(s,a)`` with the centred values ``delta`` of
        :func:`_centred_values` (``E_pi[delta] = 0`` removes the ``phi_bar`` term), which keeps full
        relative accuracy for near-deterministic policies, where the gradient and Hessian are tiny.
        """
        w = np.asarray(c)[:, None] * self.probs * _centred_values(self.probs, np.asarray(q))
        return np.einsum("sa,sad->d", w, self.features)

    def log_hessians(self) -> np.ndarray:
        """``grad^2 log pi(a|s) = -Cov_{pi(.|s)}[phi(s, .)]`` for every s, shape (S, d, d)."""
        centred = self.scores
        return -np.einsum("sa,sad,sae->sde", self.probs, centred, centred)

    def expected_score_sq(self) -> np.ndarray:
        """``E_{a~pi(.|s)} ||grad log pi(a|s)||^2`` for every s, shape (S,)."""
        sc = self.scores
        return np.einsum("sa,sad,sad->s", self.probs, sc, np.conj(sc)).real

    def expected_log_hessian_norm(self) -> np.ndarray:
        """``E_{a~pi(.|s)} ||grad^2 log pi(a|s)||_2`` (spectral norm) for every s, shape (S,)."""
        return np.array([np.linalg.norm(h, 2) for h in self.log_hessians().real])

    def __repr__(self) -> str:
        return f"{type(self).__name__}(S={self.n_states}, A={self.n_actions}, d={self.n_params})"


class SoftmaxPolicy(LogLinearPolicy):
    """Tabular softmax policy ``pi(a|s) = exp(theta[s,a]) / sum_b exp(theta[s,b])``.

    Parameters
    ----------
    theta : array_like, shape (S, A)
        Logits; flattened in C order to the parameter vector (d = S*A,).

    Notes
    -----
    The score is ``grad log pi(a|s) = e_{s,a} - sum_b pi(b|s) e_{s,b}``: non-zero only in the block
    of state s. :meth:`score_sum` uses that block structure (cost O(S*A) per weight table) and the
    dense :attr:`scores` array (S, A, S*A) is built only on request.
    """

    def __init__(self, theta):
        th = np.asarray(theta)
        th = th.astype(np.complex128 if np.iscomplexobj(th) else np.float64)
        if th.ndim != 2:
            raise ValueError(f"theta must have shape (S, A), got {th.shape}")
        if not np.all(np.isfinite(th)):
            raise ValueError("theta contains NaN or inf")
        self.logits = th
        self.n_states, self.n_actions = th.shape
        self.n_params = th.size
        self.theta = th.reshape(-1)
        self.probs = _softmax(th)

    def with_params(self, theta) -> "SoftmaxPolicy":
        return SoftmaxPolicy(np.asarray(theta).reshape(self.n_states, self.n_actions))

    @property
    def features(self) -> np.ndarray:
        """One-hot features (S, A, S*A) (materialised on request)."""
        S, A = self.n_states, self.n_actions
        return np.eye(S * A).reshape(S, A, S * A)

    @property
    def scores(self) -> np.ndarray:
        S, A = self.n_states, self.n_actions
        out = np.zeros((S, A, S, A), dtype=self.probs.dtype)
        idx = np.arange(S)
        out[idx, :, idx, :] = -self.probs[:, None, :]
        # diagonal entries 1 - pi(a|s), as the sum of the other probabilities (stable as pi -> 1)
        out[idx[:, None], np.arange(A)[None, :], idx[:, None], np.arange(A)[None, :]] = \
            _complement(self.probs)
        return out.reshape(S, A, S * A)

    def score_sum(self, w) -> np.ndarray:
        w = np.asarray(w)
        # sum_a w[s,a] (e_{s,a} - pi(.|s)) = w[s,:] - (sum_a w[s,a]) pi(s,:)
        out = w - w.sum(axis=-1, keepdims=True) * self.probs
        return out.reshape(*w.shape[:-2], self.n_params)

    def expected_score(self, c, q) -> np.ndarray:
        # one-hot features: component (s, a) is c(s) pi(a|s) delta(s, a)
        w = np.asarray(c)[:, None] * self.probs * _centred_values(self.probs, np.asarray(q))
        return w.reshape(self.n_params)

    def log_hessians(self) -> np.ndarray:
        S, A = self.n_states, self.n_actions
        out = np.zeros((S, S * A, S * A), dtype=self.probs.dtype)
        cov = _softmax_covariances(self.probs)
        for s in range(S):
            out[s, s * A:(s + 1) * A, s * A:(s + 1) * A] = -cov[s]
        return out

    def expected_score_sq(self) -> np.ndarray:
        # sum_a pi_a ||e_a - pi||^2 = 1 - ||pi||^2 = sum_a pi_a (1 - pi_a), the last form without
        # cancellation for near-deterministic policies
        p = self.probs.real
        return np.sum(p * _complement(p), axis=-1)

    def expected_log_hessian_norm(self) -> np.ndarray:
        # the Hessian is -(diag(pi_s) - pi_s pi_s^T) in the s block: its spectral norm is the
        # largest eigenvalue of that covariance matrix (built with a cancellation-free diagonal)
        return np.linalg.eigvalsh(_softmax_covariances(self.probs.real))[:, -1]


def uniform_policy(n_states: int, n_actions: int) -> SoftmaxPolicy:
    """The tabular softmax policy with zero logits (uniform actions)."""
    return SoftmaxPolicy(np.zeros((n_states, n_actions)))


def els_constants(policy: LogLinearPolicy) -> tuple[float, float]:
    """Constants ``(G^2, F)`` of Assumption 5 (eq. 18) at this policy, exactly.

    .. math:: G^2 = \\max_s E_{a\\sim\\pi(\\cdot|s)} \\|\\nabla\\log\\pi(a|s)\\|^2, \\qquad
              F = \\max_s E_{a\\sim\\pi(\\cdot|s)} \\|\\nabla^2\\log\\pi(a|s)\\|_2.

    Returns
    -------
    (G2, F) : tuple of float
        The smallest constants for which (18) holds at this parameter (spectral norm for F).
    """
    return float(np.max(policy.expected_score_sq())), float(np.max(policy.expected_log_hessian_norm()))
