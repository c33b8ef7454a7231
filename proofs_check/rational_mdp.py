r"""Small finite MDPs in exact rational arithmetic: the exact objects of Sections 2 and 4.2.

A :class:`RationalMDP` holds :math:`\mathcal P(s'|s,a)`, :math:`r(s,a)`, :math:`\rho`, :math:`\gamma`
and a policy :math:`\pi(a|s)` as exact rationals (:class:`fractions.Fraction`, or gmpy2's ``mpq`` when
installed); a tabular softmax policy with logits
:math:`\theta_{s,a} = \log\pi(a|s)` has the rational score
:math:`\nabla\log\pi(a|s) = e_{s,a} - \sum_b \pi(b|s) e_{s,b}` and the rational log-Hessian
:math:`-(\mathrm{diag}\,\pi_s - \pi_s\pi_s^\top)` on the block of state :math:`s`.  Every quantity
is then a rational number obtained by exact Gaussian elimination: the pair kernel
:math:`K = P\Pi`, :math:`Q = (I-\gamma K)^{-1} r`, the discounted pair occupancy
:math:`\nu = \mu_0^\top (I-\gamma K)^{-1}` (:math:`\mu_0(s,a) = \rho(s)\pi(a|s)`), the state
visitation :math:`d_\rho = (1-\gamma)\rho^\top(I-\gamma P_\pi)^{-1}`, :math:`J = \rho^\top V`, and
the gradient and Hessian of :math:`J(\theta)` by implicit differentiation of the Bellman solve
:math:`V = (I-\gamma P_\pi)^{-1} r_\pi` (no score function, no Q, no visitation involved):

.. math:: dV = N(dr_\pi + \gamma\, dP_\pi V), \qquad
   d^2V = N(d^2r_\pi + \gamma\, d^2P_\pi V + \gamma\, dP_\pi^{(i)} dV^{(j)} + \gamma\, dP_\pi^{(j)} dV^{(i)}),

with :math:`N = (I-\gamma P_\pi)^{-1}`, :math:`\partial\pi(a|s)/\partial\theta_{s,b} = \pi_a(\delta_{ab}-\pi_b)`.

:func:`premise_instances` spans the premise of the paper's statements on finite MDPs, endpoints
included: :math:`\gamma = 0` and :math:`\gamma` up to :math:`1 - 10^{-3}`, rewards at
:math:`\pm r_{\max}` with :math:`r_{\max}` on both sides of 1, uniform and nearly deterministic
policies (:math:`\pi = 10^{-3}`), deterministic and absorbing transitions, point-mass and spread
:math:`\rho`, one to three states, two and three actions.  Pure Python (no numpy, no scipy, no sympy).
"""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass
try:  # gmpy2's rationals (installed with sympy's fast path) are several times faster than Fraction
    from gmpy2 import mpq as Fr
except ImportError:  # pragma: no cover - the same exact arithmetic, slower
    from fractions import Fraction as Fr

__all__ = ["Fr", "RationalMDP", "solve", "premise_instances", "N_INSTANCES", "pair_kernel", "state_kernel",
           "q_values", "occupancy", "visitation", "scores", "gradient", "hessian", "pair_law",
           "log_hessian_block", "mat_vec", "vec_mat"]


@dataclass(frozen=True)
class RationalMDP:
    """A finite MDP with a policy, every entry a Fraction.

    Attributes
    ----------
    name : str
    P : tuple
        ``P[s][a][s2]``, rows summing to 1.
    r : tuple
        ``r[s][a]``.
    rho : tuple
        Initial law, summing to 1.
    gamma : Fraction
        In [0, 1).
    pi : tuple
        ``pi[s][a]``, positive rows summing to 1 (a softmax policy with logits log pi).
    """

    name: str
    P: tuple
    r: tuple
    rho: tuple
    gamma: Fr
    pi: tuple

    @property
    def S(self) -> int:
        return len(self.rho)

    @property
    def A(self) -> int:
        return len(self.r[0])

    @property
    def d(self) -> int:
        """Number of policy parameters (tabular logits), S*A."""
        return self.S * self.A

    @property
    def r_max(self) -> Fr:
        return max(abs(v) for row in self.r for v in row)

    def pairs(self):
        """State-action pairs ``(s, a)`` in the order ``x = s*A + a``."""
        return [(s, a) for s in range(self.S) for a in range(self.A)]


def solve(M, B):
    """Solve ``M X = B`` exactly (Gaussian elimination with pivot search); ``B`` is n x k.

    Raises
    ------
    ZeroDivisionError
        If ``M`` is singular.
    """
    n, k = len(M), len(B[0])
    aug = [list(M[i]) + list(B[i]) for i in range(n)]
    for c in range(n):
        piv = next((i for i in range(c, n) if aug[i][c] != 0), None)
        if piv is None:
            raise ZeroDivisionError("singular matrix")
        aug[c], aug[piv] = aug[piv], aug[c]
        inv = 1 / aug[c][c]
        row_c = [v * inv for v in aug[c]]
        aug[c] = row_c
        for i in range(n):
            f = aug[i][c]
            if i != c and f != 0:
                aug[i] = [u - f * w for u, w in zip(aug[i], row_c)]
    return [row[n:n + k] for row in aug]


def mat_vec(M, v):
    """``M v``."""
    return [sum(m * x for m, x in zip(row, v)) for row in M]


def vec_mat(v, M):
    """``v^T M``."""
    return [sum(v[i] * M[i][j] for i in range(len(v))) for j in range(len(M[0]))]


def _identity_minus(c, M):
    n = len(M)
    return [[(1 if i == j else 0) - c * M[i][j] for j in range(n)] for i in range(n)]


def _transpose(M):
    return [list(col) for col in zip(*M)]


def pair_kernel(mdp: RationalMDP):
    """``K[x][y] = P(s'|s,a) pi(a'|s')`` on pairs ``x = (s, a)``, ``y = (s', a')``."""
    A = mdp.A
    return [[mdp.P[s][a][s2] * mdp.pi[s2][a2] for s2 in range(mdp.S) for a2 in range(A)]
            for s, a in mdp.pairs()]


def state_kernel(mdp: RationalMDP, pi=None):
    """``P_pi[s][s'] = sum_a pi(a|s) P(s'|s,a)``."""
    pi = mdp.pi if pi is None else pi
    return [[sum(pi[s][a] * mdp.P[s][a][s2] for a in range(mdp.A)) for s2 in range(mdp.S)]
            for s in range(mdp.S)]


def q_values(mdp: RationalMDP, disc=None):
    """``Q = (I - disc K)^-1 r`` on pairs (``disc = gamma`` by default)."""
    disc = mdp.gamma if disc is None else disc
    r = [[mdp.r[s][a]] for s, a in mdp.pairs()]
    return [row[0] for row in solve(_identity_minus(disc, pair_kernel(mdp)), r)]


def pair_law(mdp: RationalMDP):
    """``mu_0(s, a) = rho(s) pi(a|s)``."""
    return [mdp.rho[s] * mdp.pi[s][a] for s, a in mdp.pairs()]


def occupancy(mdp: RationalMDP, disc=None):
    """``nu = mu_0^T (I - disc K)^-1`` = sum_t disc^t Pr(s_t = s, a_t = a)."""
    disc = mdp.gamma if disc is None else disc
    Mt = _transpose(_identity_minus(disc, pair_kernel(mdp)))
    return [row[0] for row in solve(Mt, [[v] for v in pair_law(mdp)])]


def visitation(mdp: RationalMDP):
    """``d_rho = (1 - gamma) rho^T (I - gamma P_pi)^-1`` (state level, Section 2.1)."""
    Mt = _transpose(_identity_minus(mdp.gamma, state_kernel(mdp)))
    return [(1 - mdp.gamma) * row[0] for row in solve(Mt, [[v] for v in mdp.rho])]


def scores(mdp: RationalMDP):
    """``psi[x]``: grad log pi(a|s) of the tabular softmax, a list of d Fractions per pair."""
    A = mdp.A
    out = []
    for s, a in mdp.pairs():
        v = [Fr(0)] * mdp.d
        for b in range(A):
            v[s * A + b] = (1 if b == a else 0) - mdp.pi[s][b]
        out.append(v)
    return out


def log_hessian_block(mdp: RationalMDP, s: int):
    """The A x A block of grad^2 log pi(a|s) at state s, ``-(diag pi_s - pi_s pi_s^T)`` (any a)."""
    p = mdp.pi[s]
    return [[-((p[i] if i == j else 0) - p[i] * p[j]) for j in range(mdp.A)] for i in range(mdp.A)]


def _dpi(mdp: RationalMDP, i: int):
    """d pi / d theta_i as an S x A table (theta_i = theta_(s_i, b_i))."""
    A = mdp.A
    si, bi = divmod(i, A)
    p = mdp.pi[si]
    return [[(p[a] * ((1 if a == bi else 0) - p[bi]) if s == si else Fr(0)) for a in range(A)]
            for s in range(mdp.S)]


def _d2pi(mdp: RationalMDP, i: int, j: int):
    """d^2 pi / d theta_i d theta_j (zero unless both logits belong to one state)."""
    A = mdp.A
    (si, b), (sj, c) = divmod(i, A), divmod(j, A)
    zero = [[Fr(0)] * A for _ in range(mdp.S)]
    if si != sj:
        return zero
    p = mdp.pi[si]
    for a in range(A):
        da_b, da_c, db_c = (1 if a == b else 0), (1 if a == c else 0), (1 if b == c else 0)
        zero[si][a] = p[a] * ((da_b - p[b]) * (da_c - p[c]) - p[b] * (db_c - p[c]))
    return zero


def _r_pi(mdp, pi):
    return [sum(pi[s][a] * mdp.r[s][a] for a in range(mdp.A)) for s in range(mdp.S)]


@functools.lru_cache(maxsize=None)
def _bellman(mdp: RationalMDP):
    """``(N-solver inputs)``: I - gamma P_pi, V, and the first derivatives dV^(i)."""
    g = mdp.gamma
    M = _identity_minus(g, state_kernel(mdp))
    V = [row[0] for row in solve(M, [[v] for v in _r_pi(mdp, mdp.pi)])]
    dP = [state_kernel(mdp, _dpi(mdp, i)) for i in range(mdp.d)]
    rhs = [[_r_pi(mdp, _dpi(mdp, i))[s] + g * mat_vec(dP[i], V)[s] for i in range(mdp.d)]
           for s in range(mdp.S)]
    dV = solve(M, rhs)  # dV[s][i]
    return M, V, dP, dV


def gradient(mdp: RationalMDP):
    """grad J(theta) = rho^T dV by implicit differentiation of the Bellman solve (module doc)."""
    _, _, _, dV = _bellman(mdp)
    return [sum(mdp.rho[s] * dV[s][i] for s in range(mdp.S)) for i in range(mdp.d)]


def hessian(mdp: RationalMDP):
    """The Hessian of J(theta) = rho^T V (d x d), by second-order implicit differentiation."""
    g = mdp.gamma
    M, V, dP, dV = _bellman(mdp)
    d = mdp.d
    cols, index = [], []
    for i in range(d):
        for j in range(i, d):
            d2 = _d2pi(mdp, i, j)
            d2P = state_kernel(mdp, d2)
            dVi, dVj = [dV[s][i] for s in range(mdp.S)], [dV[s][j] for s in range(mdp.S)]
            cols.append([_r_pi(mdp, d2)[s] + g * (mat_vec(d2P, V)[s] + mat_vec(dP[i], dVj)[s]
                                                   + mat_vec(dP[j], dVi)[s]) for s in range(mdp.S)])
            index.append((i, j))
    sol = solve(M, _transpose(cols))
    H = [[Fr(0)] * d for _ in range(d)]
    for k, (i, j) in enumerate(index):
        H[i][j] = H[j][i] = sum(mdp.rho[s] * sol[s][k] for s in range(mdp.S))
    return H


# ----------------------------------------------------------------------------------------
# instances spanning the premise
# ----------------------------------------------------------------------------------------
#: Discount factors of the instances: both ends of [0, 1) (0 and 1 - 1e-3) and interior values.
GAMMAS = (Fr(0), Fr(1, 2), Fr(9, 10), Fr(99, 100), Fr(999, 1000), Fr(3, 4), Fr(1, 10), Fr(19, 20))
#: Reward scales r_max, on both sides of 1.
R_MAX = (Fr(1), Fr(1, 4), Fr(4))
#: Smallest action probability of the nearly deterministic policies.
PI_MIN = Fr(1, 1000)


def _row(rng, n, kind):
    if kind == "det":
        row = [Fr(0)] * n
        row[rng.randrange(n)] = Fr(1)
        return row
    w = [Fr(rng.randint(1, 9)) for _ in range(n)]
    tot = sum(w)
    return [v / tot for v in w]


def _policy_row(rng, A, kind):
    if kind == "uniform":
        return [Fr(1, A)] * A
    if kind == "nearly_det":
        row = [PI_MIN] * A
        row[rng.randrange(A)] = 1 - (A - 1) * PI_MIN
        return row
    return _row(rng, A, "rand")


def _instance(k: int, rng: random.Random) -> RationalMDP:
    S, A = 1 + k % 3, 2 + (k // 3) % 2
    gamma = GAMMAS[k % len(GAMMAS)]
    r_max = R_MAX[k % len(R_MAX)]
    p_kind = ("det", "rand", "absorbing")[k % 3]
    P = []
    for s in range(S):
        rows = []
        for a in range(A):
            if p_kind == "absorbing" and s == S - 1:
                row = [Fr(0)] * S
                row[s] = Fr(1)
            else:
                row = _row(rng, S, "det" if p_kind == "det" else "rand")
            rows.append(tuple(row))
        P.append(tuple(rows))
    # rewards r_max * u with u in {-1, 1} on one pair each (the premise's ends) and u in [-1, 1]
    u = [[Fr(rng.randint(-4, 4), 4) for _ in range(A)] for _ in range(S)]
    u[0][0], u[-1][-1] = Fr(1), Fr(-1)
    r = tuple(tuple(r_max * v for v in row) for row in u)
    pol_kind = ("uniform", "rand", "nearly_det", "rand")[k % 4]
    pi = tuple(tuple(_policy_row(rng, A, pol_kind)) for _ in range(S))
    rho = [Fr(0)] * S
    if k % 2:
        rho[rng.randrange(S)] = Fr(1)
    else:
        rho = _row(rng, S, "rand")
    name = f"S={S},A={A},gamma={gamma},r_max={r_max},P={p_kind},pi={pol_kind},rho={'point' if k % 2 else 'spread'}"
    return RationalMDP(name, tuple(P), r, tuple(rho), gamma, pi)


#: Number of instances of :func:`premise_instances`.
N_INSTANCES = 24


@functools.lru_cache(maxsize=None)
def premise_instances(n: int = N_INSTANCES, seed: int = 2024) -> tuple:
    """``n`` deterministic instances spanning the premise (module doc), plus the 1-state tight case.

    Instance ``k`` cycles through 1-3 states, 2-3 actions, the discounts :data:`GAMMAS` (both
    ends included), the reward scales :data:`R_MAX`, deterministic / random / absorbing
    transitions, uniform / random / nearly deterministic policies and point-mass / spread
    :math:`\\rho`; rewards take both values :math:`\\pm r_{\\max}`.  The last instance is the
    one-state, two-action MDP at :math:`\\gamma = 0` with rewards :math:`(1, -1)` and
    :math:`\\pi = (10^{-3}, 1 - 10^{-3})`, where Lemma 3 is nearly tight.

    Returns
    -------
    tuple of RationalMDP
        ``n + 1`` instances.
    """
    rng = random.Random(seed)
    out = [_instance(k, rng) for k in range(n)]
    tight = RationalMDP("S=1,A=2,gamma=0,rewards (1,-1),pi=(1e-3, 1-1e-3) (Lemma 3 nearly tight)",
                        (((Fr(1),), (Fr(1),)),), ((Fr(1), Fr(-1)),), (Fr(1),), Fr(0),
                        ((PI_MIN, 1 - PI_MIN),))
    return tuple(out) + (tight,)
