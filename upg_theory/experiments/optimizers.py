r"""The update rules of a training run: plain policy gradient (eq. 10) and Adam (App. H).

* ``"sgd"``: :math:`\theta^{(k+1)} = \theta^{(k)} + \eta\,\widehat G^{(k)}` -- eq. (10), the
  setting of the paper's theorems;
* ``"adam"``: Adam (Kingma & Ba 2015), the optimiser of the paper's experiments (App. H.1, lr
  :math:`10^{-3}` on an MLP policy), as an ascent on :math:`J`:

  .. math::
      m_k = \beta_1 m_{k-1} + (1-\beta_1)\widehat G^{(k)},\quad
      v_k = \beta_2 v_{k-1} + (1-\beta_2)\big(\widehat G^{(k)}\big)^2,\\
      \theta^{(k+1)} = \theta^{(k)} + \eta\,\frac{m_k/(1-\beta_1^{k+1})}
      {\sqrt{v_k/(1-\beta_2^{k+1})} + \epsilon},

  with :math:`m_{-1} = v_{-1} = 0` and the usual :data:`ADAM_BETAS` = (0.9, 0.999),
  :data:`ADAM_EPS` = 1e-8 (element-wise operations: the same rounding on every machine).

Each rule is a small object with ``step(theta, g) -> theta`` that keeps its own state for one
run; :func:`make_optimizer` builds a fresh one per run.
"""

from __future__ import annotations

import numpy as np

__all__ = ["OPTIMIZERS", "ADAM_BETAS", "ADAM_EPS", "SGD", "Adam", "make_optimizer",
           "check_optimizer"]

#: Update rules of :func:`make_optimizer`.
OPTIMIZERS = ("sgd", "adam")
#: Adam's decay rates of the first and second moment estimates (Kingma & Ba's defaults).
ADAM_BETAS = (0.9, 0.999)
#: Adam's denominator offset.
ADAM_EPS = 1e-8


def check_optimizer(name: str) -> str:
    """``name`` if it is one of :data:`OPTIMIZERS`, else a ValueError naming them."""
    if name not in OPTIMIZERS:
        raise ValueError(f"optimizer is {name!r}, expected one of {', '.join(OPTIMIZERS)}")
    return name


class SGD:
    r"""Eq. (10): :math:`\theta \leftarrow \theta + \eta\,\widehat G` (a new array)."""

    def __init__(self, eta: float):
        self.eta = float(eta)

    def step(self, theta: np.ndarray, g: np.ndarray) -> np.ndarray:
        return theta + self.eta * g


class Adam:
    r"""Adam as an ascent on :math:`J` (module doc); one object per run (it keeps :math:`m, v, k`)."""

    def __init__(self, eta: float, betas=ADAM_BETAS, eps: float = ADAM_EPS):
        self.eta = float(eta)
        self.b1, self.b2 = (float(b) for b in betas)
        self.eps = float(eps)
        self.k = 0
        self.m = self.v = None

    def step(self, theta: np.ndarray, g: np.ndarray) -> np.ndarray:
        if self.m is None:
            self.m = np.zeros_like(theta)
            self.v = np.zeros_like(theta)
        self.k += 1
        self.m = self.b1 * self.m + (1.0 - self.b1) * g
        self.v = self.b2 * self.v + (1.0 - self.b2) * (g * g)
        m_hat = self.m / (1.0 - self.b1 ** self.k)
        v_hat = self.v / (1.0 - self.b2 ** self.k)
        return theta + self.eta * m_hat / (np.sqrt(v_hat) + self.eps)


def make_optimizer(name: str, eta: float):
    """A fresh update rule ``name`` (:data:`OPTIMIZERS`) with step / learning rate ``eta``."""
    return {"sgd": SGD, "adam": Adam}[check_optimizer(name)](eta)
