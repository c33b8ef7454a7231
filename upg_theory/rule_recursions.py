r"""Exact moments of any ``tail`` or ``q`` trajectory rule, by one recursion over the horizon law.

A rule of kind ``tail`` (eqs. 7, 11, 12 and their variants) with discount :math:`\beta`,
baseline :math:`b` and a horizon :math:`L` independent of the path gives

.. math:: g = \sum_{u<L} \beta^u \psi_u \Big(\sum_{v=u}^{L-1} \beta^{v-u} r_v - b_u\Big),

and, writing :math:`R_t, G_t` for the same sums started at step :math:`t` and
:math:`C_t = 1[L > t+1]` (probability :math:`h_t = P(L>t+1)/P(L>t)`, the hazard's complement),

.. math:: R_t = r_t + C_t\beta R_{t+1}, \qquad G_t = \psi_t (R_t - b_t) + C_t\beta G_{t+1},
          \qquad g = G_0.

Taking conditional expectations given the pair :math:`x_t` (``docs/derivations.md``, Section 12)
gives, with :math:`K f = P\Pi f` and :math:`K_R f = (P\circ R)\Pi f`,

.. math::
    m_R &= r + h\beta K m_R', \qquad e_R = E[R^2|x] + 2h\beta K_R m_R' + h\beta^2 K e_R',\\
    n_G &= \Pi[\psi(m_R - b)] + h\beta P_\pi n_G', \\
    n_{GR} &= \Pi[\psi(e_R - b m_R)] + h\beta\,\Pi(P\circ R)\, n_G' + h\beta^2 P_\pi n_{GR}',\\
    e_G &= \|\psi\|^2 (e_R - 2 b m_R + b^2)
          + 2h\beta\big(\psi\cdot(P\circ R) n_G' - b\,\psi\cdot P n_G' + \beta\,\psi\cdot P n_{GR}'\big)
          + h\beta^2 K e_G',

where :math:`n_G(s) = \sum_a \pi(a|s) E[G|s,a]` is a d-vector per state (never per pair) and
primes are the next step's values. Then :math:`E[g] = \rho^\top n_G`,
:math:`E\|g\|^2 = \sum_x \mu_0(x) e_G(x)`.

* A finite-support law (``FixedHorizon``, ``DiscreteHorizon``) runs the recursion backwards from
  its largest horizon, with the time-varying :math:`h_t`.
* A geometric law (continuation :math:`p`) is stationary: :math:`h = p` and every line is a linear
  system, solved with one factorisation of :math:`I - cP_\pi` per scale :math:`c \in \{p\beta,
  p\beta^2\}` and the push-through identity :math:`(I - cK)^{-1} f = f + cP N_c \Pi f`. Its
  moments are finite iff :math:`p\beta^2 < 1` (the chain's spectral radius is 1); otherwise a
  ``ValueError`` names the condition.

A rule of kind ``q`` puts :math:`\mathrm{scale}\,(\widehat Q - b)` on the pair at
:math:`\tau = H_1 - 1`: with :math:`\nu(x) = P(x_\tau = x)` (a discounted or finite sum of
:math:`\mu_0 K^t` over the law of :math:`H_1`) and :math:`m_R, e_R` of the second phase,
:math:`E[g] = \mathrm{scale}\sum_x \nu(x)\psi_x(m_R - b)(x)` and
:math:`E\|g\|^2 = \mathrm{scale}^2\sum_x \nu(x)\|\psi_x\|^2(e_R - 2bm_R + b^2)(x)`.

Cost: a d-vector per state (:math:`S\,d` numbers, :math:`S^2 A` for a tabular policy) per
quantity; a finite law costs one :math:`P_\pi` product on them per step, a geometric law two
factorisations and :math:`2d` solves. Above :data:`MAX_STATE_VECTOR_ENTRIES` the engine refuses
with the size it would need.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from tabular_mdps import FiniteMDP, LogLinearPolicy, SoftmaxPolicy, resolvent
from tabular_mdps.evaluation import check_compatible, state_kernel
from tabular_mdps.model import SOLVE_ERROR_MAX, gamma_condition

from .sampling import (FixedHorizon, DiscreteHorizon, GeometricHorizon, TrajectoryRule,
                       TwoPhaseGeometricHorizon, TwoPhaseHorizon)

__all__ = ["rule_mean_and_second_moment", "MAX_STATE_VECTOR_ENTRIES", "DENSE_SOLVE_MAX_STATES",
           "InfiniteMomentError"]

#: Largest ``S * d`` (entries of one d-vector per state) the engine allocates: about six such
#: arrays live at once, 6 * 8 * 2^25 bytes = 1.5 GiB.
MAX_STATE_VECTOR_ENTRIES = 2 ** 25


#: Up to this many states the resolvents are factored densely (an S x S LU, 128 MiB at 4096, as in exact_moments): the
#: solves have d right-hand sides, where SuperLU's triangular solves are several times slower.
DENSE_SOLVE_MAX_STATES = 4096


class InfiniteMomentError(ValueError):
    """The rule's mean or second moment is infinite (the message names the condition)."""


# --------------------------------------------------------------------------------- the chain
class _Chain:
    """The MDP under the policy: ``P`` (S*A, S), ``P o R``, ``P_pi``, rewards and scores."""

    def __init__(self, mdp: FiniteMDP, policy: LogLinearPolicy):
        check_compatible(mdp, policy)
        if np.iscomplexobj(policy.probs):
            raise ValueError("policy has complex parameters; exact moments need real parameters")
        self.S, self.A = mdp.n_states, mdp.n_actions
        self.pi = np.asarray(policy.probs, dtype=np.float64)
        self.rho = np.asarray(mdp.rho, dtype=np.float64)
        self.r = np.asarray(mdp.r, dtype=np.float64)
        self.r2 = np.asarray(mdp.r2, dtype=np.float64)
        self.P = mdp.P_matrix.tocsr() if mdp.is_sparse else np.asarray(mdp.P_matrix)
        self.P_R = _cross(mdp, self.P, self.r)
        self.P_R2 = _cross(mdp, self.P, self.r, power=2)
        self.P_pi = state_kernel(mdp, self.pi)
        self.P_R_pi = _policy_rows(self.pi, self.P_R, mdp.is_sparse)
        self.P_R2_pi = _policy_rows(self.pi, self.P_R2, mdp.is_sparse)
        self.scores = _TabularScores(self) if isinstance(policy, SoftmaxPolicy) else \
            _DenseScores(self, policy)
        self._res = {}

    def K(self, f: np.ndarray) -> np.ndarray:
        """``(K f)(x) = sum_s' P(s'|x) sum_a' pi(a'|s') f(s', a')`` for f (S, A)."""
        return np.asarray(self.P @ np.einsum("sa,sa->s", self.pi, f)).reshape(self.S, self.A)

    def K_R(self, f: np.ndarray, power: int = 1) -> np.ndarray:
        """``(K_R f)(x) = sum_s' P(s'|x) R(x, s')^power (Pi f)(s')`` (``r^power K f`` for rewards
        on pairs)."""
        M = self.P_R if power == 1 else self.P_R2
        return np.asarray(M @ np.einsum("sa,sa->s", self.pi, f)).reshape(self.S, self.A)

    def resolvent(self, c: float):
        """``I - c P_pi``, factored once per scale ``c``."""
        if c not in self._res:
            if gamma_condition(c) * np.finfo(np.float64).eps > SOLVE_ERROR_MAX:
                raise ValueError(f"the recursion's scale {c!r} is too close to 1 for float64 "
                                 f"(condition number up to {gamma_condition(c):.3g})")
            K = self.P_pi
            if sp.issparse(K) and self.S <= DENSE_SOLVE_MAX_STATES:
                K = K.toarray()   # d right-hand sides: dense LU beats SuperLU's solves here
            self._res[c] = resolvent(K, c)
        return self._res[c]


def _cross(mdp: FiniteMDP, P, r: np.ndarray, power: int = 1):
    """``P o R^power`` (S*A, S): ``P(s'|x) R(x, s')^power``, or ``diag(r^power) P`` on pairs."""
    if mdp.has_transition_rewards:
        if mdp.is_sparse:
            return sp.csr_matrix((P.data * np.asarray(mdp.R.data) ** power, P.indices, P.indptr),
                                 shape=P.shape)
        return P * np.asarray(mdp.R).reshape(P.shape) ** power
    if mdp.is_sparse:
        return sp.csr_matrix(sp.diags(r.ravel() ** power) @ P)
    return P * (r.reshape(-1, 1) ** power)


def _policy_rows(pi: np.ndarray, M, sparse: bool):
    """``Pi M`` (S, S) for M (S*A, S): ``[s, s'] = sum_a pi(a|s) M[(s,a), s']``."""
    S, A = pi.shape
    if sparse:
        rows = np.repeat(np.arange(S), A)
        Pi = sp.csr_matrix((pi.ravel(), (rows, np.arange(S * A))), shape=(S, S * A))
        return (Pi @ M).tocsr()
    return np.einsum("sa,sat->st", pi, M.reshape(S, A, S))


# ------------------------------------------------------------------------------ score algebra
class _TabularScores:
    """``psi_{s,a} = e_{s,a} - pi(.|s)`` in block s: a state's d-vector is an (S, A) table."""

    def __init__(self, chain: _Chain):
        self.c = chain
        pi = chain.pi
        self.d = chain.S * chain.A
        self.sq_norms = 1.0 - 2.0 * pi + np.sum(pi * pi, axis=1, keepdims=True)

    def weighted_sum(self, f: np.ndarray) -> np.ndarray:
        """``Pi[psi f]`` (S, d): row s is ``sum_a pi(a|s) f(s,a) psi_{s,a}``, in block s only."""
        S, A, pi = self.c.S, self.c.A, self.c.pi
        w = pi * f
        out = np.zeros((S, S, A))
        out[np.arange(S), np.arange(S), :] = w - w.sum(axis=1, keepdims=True) * pi
        return out.reshape(S, self.d)

    def contract(self, M, X: np.ndarray) -> np.ndarray:
        """``psi_x . (M X)(x)`` (S, A) for M (S*A, S) and X (S, d), from the own-state block."""
        S, A, pi = self.c.S, self.c.A, self.c.pi
        X3 = X.reshape(S, S, A)
        if sp.issparse(M):
            M = sp.csr_matrix(M)
            rows = np.repeat(np.arange(S * A), np.diff(M.indptr))
            vals = M.data[:, None] * X3[M.indices, rows // A, :]
            Y = np.zeros((S * A, A))
            np.add.at(Y, rows, vals)
            Y = Y.reshape(S, A, A)
        else:
            Y = np.einsum("sat,tsb->sab", M.reshape(S, A, S), X3, optimize=True)
        diag = np.einsum("saa->sa", Y)
        return diag - np.einsum("sab,sb->sa", Y, pi)

    def mean(self, n: np.ndarray, w: np.ndarray) -> np.ndarray:
        return w @ n


class _DenseScores:
    """A log-linear policy's explicit scores (S, A, d)."""

    def __init__(self, chain: _Chain, policy: LogLinearPolicy):
        self.c = chain
        self.psi3 = np.asarray(policy.scores, dtype=np.float64)
        self.d = self.psi3.shape[2]
        self.psi = self.psi3.reshape(chain.S * chain.A, self.d)
        self.sq_norms = np.einsum("sad,sad->sa", self.psi3, self.psi3)

    def weighted_sum(self, f: np.ndarray) -> np.ndarray:
        return np.einsum("sa,sad->sd", self.c.pi * f, self.psi3)

    def contract(self, M, X: np.ndarray) -> np.ndarray:
        MX = np.asarray(M @ X)
        return np.einsum("xd,xd->x", MX, self.psi).reshape(self.c.S, self.c.A)

    def mean(self, n: np.ndarray, w: np.ndarray) -> np.ndarray:
        return w @ n


# ----------------------------------------------------------------------- one step of the law
class _Backward:
    """One step of a finite law: ``X = src + coef K X'`` with ``X'`` the next step's value."""

    stationary = False

    def __init__(self, chain: _Chain, nxt: dict):
        self.c, self.nxt = chain, nxt

    def pair(self, coef: float, src: np.ndarray, name: str) -> np.ndarray:
        nxt = self.nxt.get(name)
        return src if nxt is None or coef == 0.0 else src + coef * self.c.K(nxt)

    def state(self, coef: float, src: np.ndarray, name: str) -> np.ndarray:
        nxt = self.nxt.get(name)
        return src if nxt is None or coef == 0.0 else src + coef * np.asarray(self.c.P_pi @ nxt)


class _Stationary:
    """A geometric law: ``X = src + coef K X`` solved exactly (``X'`` is ``X`` itself)."""

    stationary = True

    def __init__(self, chain: _Chain, cur: dict):
        self.c, self.nxt = chain, cur

    def pair(self, coef: float, src: np.ndarray, name: str) -> np.ndarray:
        if coef == 0.0:
            return src
        y = self.c.resolvent(coef).solve(np.einsum("sa,sa->s", self.c.pi, src))
        return src + coef * np.asarray(self.c.P @ y).reshape(src.shape)

    def state(self, coef: float, src: np.ndarray, name: str) -> np.ndarray:
        return src if coef == 0.0 else self.c.resolvent(coef).solve(src)


def _tail_step(chain: _Chain, op, h: float, beta: float, b: np.ndarray, need_g: bool) -> dict:
    """All quantities of one step (module doc), in dependency order.

    ``op.nxt`` holds the next step's values (finite law), or this step's own values as they are
    computed (geometric law: each lower quantity is then its own "next"). ``need_g=False`` stops
    after the return moments (all the ``q`` kind needs).
    """
    sc, cur, nxt = chain.scores, {}, op.nxt

    def put(name: str, value: np.ndarray) -> np.ndarray:
        cur[name] = value
        if op.stationary:
            nxt[name] = value
        return value

    hb, hb2 = h * beta, h * beta * beta
    mR = put("mR", op.pair(hb, chain.r, "mR"))
    src = chain.r2 if nxt.get("mR") is None else chain.r2 + 2.0 * hb * chain.K_R(nxt["mR"])
    eR = put("eR", op.pair(hb2, src, "eR"))
    if not need_g:
        return cur
    put("nG", op.state(hb, sc.weighted_sum(mR - b), "nG"))
    nG_n = nxt.get("nG") if h > 0 else None
    src = sc.weighted_sum(eR - b * mR)
    if nG_n is not None:
        src = src + hb * np.asarray(chain.P_R_pi @ nG_n)
    put("nGR", op.state(hb2, src, "nGR"))
    src = sc.sq_norms * (eR - 2.0 * b * mR + b * b)
    if nG_n is not None:
        k1 = sc.contract(chain.P, nG_n)
        k1r = sc.contract(chain.P_R, nG_n)
        k2 = sc.contract(chain.P, nxt["nGR"])
        src = src + 2.0 * hb * (k1r - b * k1 + beta * k2)
    put("eG", op.pair(hb2, src, "eG"))
    return cur


def _total_vectors(chain: _Chain, op, put, h: float, beta: float, b, mR_n, eR_n) -> None:
    """The d-vectors of kind ``total``: E[Psi], E[R Psi], E[R^2 Psi], E[B], E[R B] per state."""
    sc, nxt, one = chain.scores, op.nxt, np.ones((chain.S, chain.A))
    hb, hb2 = h * beta, h * beta * beta

    class _Next:   # read when used: a geometric law's lower quantities are put as they come
        def __getitem__(self, k):
            return nxt.get(k) if h > 0 else None

    n = _Next()
    KmR = chain.K(mR_n) if mR_n is not None else 0.0
    KeR = chain.K(eR_n) if eR_n is not None else 0.0
    KRmR = chain.K_R(mR_n) if mR_n is not None else 0.0
    put("nPsi", op.state(h, sc.weighted_sum(one), "nPsi"))
    src = sc.weighted_sum(chain.r + hb * KmR)
    if n["nPsi"] is not None:
        src = src + h * np.asarray(chain.P_R_pi @ n["nPsi"])
    put("nRPsi", op.state(hb, src, "nRPsi"))
    src = sc.weighted_sum(chain.r2 + 2.0 * hb * KRmR + hb2 * KeR)
    if n["nPsi"] is not None:
        src = src + h * np.asarray(chain.P_R2_pi @ n["nPsi"]) \
            + 2.0 * hb * np.asarray(chain.P_R_pi @ n["nRPsi"])
    put("nR2Psi", op.state(hb2, src, "nR2Psi"))
    put("nB", op.state(hb, sc.weighted_sum(b), "nB"))
    src = sc.weighted_sum(b * (chain.r + hb * KmR))
    if n["nB"] is not None:
        src = src + hb * np.asarray(chain.P_R_pi @ n["nB"])
    put("nRB", op.state(hb2, src, "nRB"))


def _total_scalars(chain: _Chain, op, put, h: float, beta: float, b, mR_n, eR_n) -> None:
    """The scalars of kind ``total``: E||Psi||^2, E[R||Psi||^2], E[R^2||Psi||^2], E[Psi.B],
    E[R Psi.B], E||B||^2 per pair (``docs/derivations.md``, Section 12)."""
    sc, nxt, q = chain.scores, op.nxt, chain.scores.sq_norms
    hb, hb2 = h * beta, h * beta * beta
    live = h > 0 and nxt.get("nPsi") is not None
    z = np.zeros((chain.S, chain.A))

    def c(M, name):      # psi_x . (M n')(x)
        return sc.contract(M, nxt[name]) if live else z

    def k(name, power=0):  # (K_R^power e')(x)
        if not live:
            return z
        return chain.K(nxt[name]) if power == 0 else chain.K_R(nxt[name], power)

    KmR, KeR = (chain.K(mR_n), chain.K(eR_n)) if live else (z, z)
    KRmR = chain.K_R(mR_n) if live else z
    P, PR, PR2 = chain.P, chain.P_R, chain.P_R2
    put("ePsi2", op.pair(h, q + 2.0 * h * c(P, "nPsi"), "ePsi2"))
    src = chain.r * q + h * (2.0 * c(PR, "nPsi") + k("ePsi2", 1) + beta * q * KmR
                             + 2.0 * beta * c(P, "nRPsi"))
    put("eRPsi2", op.pair(hb, src, "eRPsi2"))
    src = chain.r2 * q + h * (2.0 * c(PR2, "nPsi") + k("ePsi2", 2) + 2.0 * beta * q * KRmR
                              + 4.0 * beta * c(PR, "nRPsi") + 2.0 * beta * k("eRPsi2", 1)
                              + beta * beta * q * KeR + 2.0 * beta * beta * c(P, "nR2Psi"))
    put("eR2Psi2", op.pair(hb2, src, "eR2Psi2"))
    put("ePsiB", op.pair(hb, b * q + h * (beta * c(P, "nB") + b * c(P, "nPsi")), "ePsiB"))
    src = chain.r * b * q + h * (beta * c(PR, "nB") + b * c(PR, "nPsi") + beta * k("ePsiB", 1)
                                 + beta * b * q * KmR + beta * beta * c(P, "nRB")
                                 + beta * b * c(P, "nRPsi"))
    put("eRPsiB", op.pair(hb2, src, "eRPsiB"))
    put("eB2", op.pair(hb2, b * b * q + 2.0 * hb * b * c(P, "nB"), "eB2"))


def _total_step(chain: _Chain, op, h: float, beta: float, b: np.ndarray, need_g: bool) -> dict:
    r"""One step of kind ``total``: :math:`g = R\,\Psi - B` with :math:`\Psi = \sum_t\psi_t`,
    :math:`B = \sum_t eta^t b_t\psi_t` (eq. 6 with a baseline), from the joint recursions of
    :math:`R^a\Psi` and :math:`R^a\|\Psi\|^2` (a = 0, 1, 2) and the baseline's cross terms."""
    cur, nxt = {}, op.nxt

    def put(name: str, value: np.ndarray) -> np.ndarray:
        cur[name] = value
        if op.stationary:
            nxt[name] = value
        return value

    mR_n, eR_n = (nxt.get("mR"), nxt.get("eR")) if not op.stationary else (None, None)
    ret = _tail_step(chain, op, h, beta, b, need_g=False)   # puts mR, eR (into nxt if stationary)
    cur.update(ret)
    if op.stationary:
        mR_n, eR_n = ret["mR"], ret["eR"]
    _total_vectors(chain, op, put, h, beta, b, mR_n, eR_n)
    _total_scalars(chain, op, put, h, beta, b, mR_n, eR_n)
    return cur


# ------------------------------------------------------------------------------- horizon laws
def _survival(law) -> np.ndarray:
    if isinstance(law, (FixedHorizon, DiscreteHorizon)):
        return np.asarray(law.survival(), dtype=np.float64)
    raise NotImplementedError(f"exact moments need a geometric or finite-support horizon law, "
                              f"got {law!r}")


def _check_finite(p: float, beta: float, what: str) -> None:
    if p * beta >= 1.0:
        raise InfiniteMomentError(
            f"{what}: the mean is infinite (continuation p = {p!r}, discount beta = {beta!r}, "
            f"p*beta = {p * beta:.6g} >= 1, the spectral radius of a stochastic chain being 1)")
    if p * beta * beta >= 1.0:
        raise InfiniteMomentError(
            f"{what}: the second moment is infinite (continuation p = {p!r}, discount "
            f"beta = {beta!r}, p*beta^2 = {p * beta * beta:.6g} >= 1, the spectral radius of a "
            "stochastic chain being 1)")


def _one_phase(chain: _Chain, law, beta: float, b: np.ndarray, need_g: bool,
               step=None) -> dict:
    """The step-0 quantities of a one-phase law (stationary for geometric, else backwards)."""
    step = _tail_step if step is None else step
    if isinstance(law, GeometricHorizon):
        p = 1.0 - law.q
        _check_finite(p, beta, repr(law))
        return step(chain, _Stationary(chain, {}), p, beta, b, need_g)
    surv = _survival(law)
    vals: dict = {}
    for t in range(surv.shape[0] - 1, -1, -1):
        h = float(surv[t + 1] / surv[t]) if t + 1 < surv.shape[0] and surv[t] > 0 else 0.0
        vals = step(chain, _Backward(chain, vals), h, beta, b, need_g)
    return vals


def _start_distribution(chain: _Chain, law) -> np.ndarray:
    """``nu(x) = P(x_{H-1} = x)`` (S, A) for the one-phase law of ``H``."""
    if isinstance(law, GeometricHorizon):
        p = 1.0 - law.q
        d = chain.resolvent(p).solve(chain.rho, transpose=True) * law.q if p > 0 else chain.rho
        return d[:, None] * chain.pi
    surv = _survival(law)
    pmf = surv - np.append(surv[1:], 0.0)
    d, acc = chain.rho.copy(), np.zeros(chain.S)
    P_T = chain.P_pi.T
    for t, w in enumerate(pmf):
        acc += w * d
        if t + 1 < pmf.shape[0]:
            d = np.asarray(P_T @ d)
    return acc[:, None] * chain.pi


# ----------------------------------------------------------------------------------- public
def _check_size(chain: _Chain) -> None:
    need = chain.S * chain.scores.d
    if need > MAX_STATE_VECTOR_ENTRIES:
        raise ValueError(
            f"exact moments of this rule need d-vectors per state, S*d = {need} entries "
            f"(about {6 * 8 * need / 2 ** 30:.3g} GiB), above MAX_STATE_VECTOR_ENTRIES = "
            f"{MAX_STATE_VECTOR_ENTRIES}; use Monte Carlo (estimator.monte_carlo) at this size")


def rule_mean_and_second_moment(mdp: FiniteMDP, policy: LogLinearPolicy,
                                rule: TrajectoryRule) -> tuple[np.ndarray, float]:
    """Exact ``E[g]`` and ``E||g||^2`` of a rule of any kind (module doc).

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy
    rule : TrajectoryRule
        Kind ``tail`` or ``total`` with a geometric, fixed or discrete horizon law, or kind ``q``
        with a two-phase law of such laws; any discount, scale and baseline.

    Returns
    -------
    mean : ndarray (d,)
    second_moment : float

    Raises
    ------
    InfiniteMomentError
        When the moments are infinite (geometric law with ``p beta^2 >= 1``).
    NotImplementedError
        For a horizon law that is neither geometric nor of finite support.
    """
    chain = _Chain(mdp, policy)
    _check_size(chain)
    beta, scale = float(rule.discount), float(rule.scale)
    b = rule.baseline_table(mdp, policy)
    b = np.zeros((chain.S, chain.A)) if b is None else b
    if rule.kind == "tail":
        v = _one_phase(chain, rule.horizons, beta, b, need_g=True)
        w = chain.rho[:, None] * chain.pi
        mean = scale * chain.scores.mean(v["nG"], chain.rho)
        second = scale * scale * float(np.sum(w * v["eG"]))
    elif rule.kind == "q":
        law = rule.horizons
        if not isinstance(law, (TwoPhaseHorizon, TwoPhaseGeometricHorizon)):
            raise NotImplementedError(f"exact moments of kind 'q' need a two-phase law, got {law!r}")
        v = _one_phase(chain, law.second, beta, b, need_g=False)
        nu = _start_distribution(chain, law.first)
        mean = scale * np.asarray(policy.score_sum(nu * (v["mR"] - b)), dtype=np.float64)
        e = v["eR"] - 2.0 * b * v["mR"] + b * b
        second = scale * scale * float(np.sum(nu * chain.scores.sq_norms * e))
    else:
        v = _one_phase(chain, rule.horizons, beta, b, need_g=True, step=_total_step)
        w = chain.rho[:, None] * chain.pi
        mean = scale * chain.scores.mean(v["nRPsi"] - v["nB"], chain.rho)
        second = scale * scale * float(np.sum(w * (v["eR2Psi2"] - 2.0 * v["eRPsiB"] + v["eB2"])))
    return np.asarray(mean, dtype=np.float64).ravel(), second
