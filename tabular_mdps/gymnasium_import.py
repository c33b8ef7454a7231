"""The finite MDP a Gymnasium toy-text environment really is (FrozenLake, CliffWalking, Taxi, ...).

Reads the model table ``env.unwrapped.P[s][a] = [(prob, next_state, reward, terminated), ...]``
that those environments expose and that their own ``step`` samples from. No Gymnasium import is
needed: any object with that table works (gymnasium is an optional extra, ``upg-theory[gym]``).

Conventions (kept exactly, so that the MDP's values are the environment's episode returns):

* **Termination lives on the transition.** A transition with ``terminated=True`` leads to an
  absorbing, zero-reward **sink** state appended after the environment's states; the state it
  names is *not* made terminal (Taxi enters states 0, 85, 410 and 475 both by a drop-off, which
  ends the episode, and by ordinary moves, which do not). The sink is the last state of the MDP,
  index ``n_states - 1``. Only if one state-action pair ends the episode with two different
  rewards (FrozenLake8x8: a hole and the goal are both one slip away) is one more sink appended
  per further reward value, so that the reward stays a function of the transition.
* **Rewards live on the transition.** ``R(s, a, s')`` is kept (``FiniteMDP.R``); ``r(s, a)`` is
  its expectation. Means (V, Q, J, the policy gradient) only see ``r``; second moments of the
  estimators see the joint law of reward and next state.
* **Time limits.** ``gym.make`` wraps most toy-text environments in a ``TimeLimit`` (FrozenLake
  100 steps, Taxi 200). ``time_limit="ignore"`` (the default) gives the stationary
  infinite-horizon discounted MDP that the paper studies, with a :class:`TimeLimitIgnoredWarning`
  naming T; ``time_limit="augment"`` gives the exact time-augmented MDP on the states ``(s, t)``,
  ``t < T`` (a transition out of ``t = T - 1`` is truncated and leads to the sink with its reward),
  whose J is the discounted return that ``env.step`` delivers under truncation.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .memory import check_memory
from .model import FiniteMDP

__all__ = ["from_gymnasium", "import_gymnasium", "GymnasiumImport", "TimeLimitIgnoredWarning",
           "TIME_LIMIT_MODES", "detect_time_limit", "read_transition_table"]

#: Accepted values of the ``time_limit`` argument; the first is the default.
TIME_LIMIT_MODES = ("ignore", "augment")

#: Above this many states the imported kernel is stored sparse (CSR) unless ``sparse`` says otherwise.
SPARSE_ABOVE = 2000

#: Peak bytes that assembling the imported MDP allocates per entry of the transition table and
#: step (``T`` copies of the table when augmented). Measured with ``tracemalloc``: 174 for
#: FrozenLake-v1 (T = 200, 2000, 20000) and 189-193 for Taxi-v4 (T = 20, 200), independent of T.
ASSEMBLY_BYTES_PER_ENTRY = 200

#: Peak memory of a dense imported MDP in units of one (n, A, n) float64 array (the dense P and R
#: and their validated copies; measured 5.13-5.15 for FrozenLake-v1 with T = 50 and 100).
DENSE_PEAK_ARRAYS = 6


class TimeLimitIgnoredWarning(UserWarning):
    """The environment truncates episodes at T steps, and the imported MDP does not."""


@dataclass(frozen=True)
class GymnasiumImport:
    """An imported environment: the MDP and where the environment's states are in it.

    Attributes
    ----------
    mdp : FiniteMDP
    n_env_states : int
        States of the environment (``len(env.unwrapped.P)``).
    sinks : tuple of int
        The absorbing zero-reward sink state(s), always the last state(s) of ``mdp``.
    horizon : int or None
        The time limit T detected on ``env`` (None: no limit found).
    mode : str
        ``"ignore"`` or ``"augment"``.
    """

    mdp: FiniteMDP
    n_env_states: int
    sinks: tuple
    horizon: int | None
    mode: str

    @property
    def sink(self) -> int:
        """Index of the (first) sink state."""
        return self.sinks[0]

    def state_index(self, s: int, t: int = 0) -> int:
        """Index in ``mdp`` of environment state ``s`` (at step ``t`` in the augmented MDP)."""
        s, t = int(s), int(t)
        if not 0 <= s < self.n_env_states:
            raise ValueError(f"s is {s}, expected 0 <= s < {self.n_env_states}")
        steps = self.horizon if self.mode == "augment" else 1
        if not 0 <= t < steps:
            raise ValueError(f"t is {t}, expected 0 <= t < {steps}")
        return t * self.n_env_states + s

    def lift(self, values) -> np.ndarray:
        """Per-env-state rows (e.g. softmax logits, shape (S_env, A)) on every state of ``mdp``.

        A stationary policy of the environment acts alike at every step ``t``; the sink rows are 0
        (any policy is the same there).
        """
        values = np.asarray(values)
        if values.shape[0] != self.n_env_states:
            raise ValueError(f"values has {values.shape[0]} rows, expected {self.n_env_states}")
        steps = self.horizon if self.mode == "augment" else 1
        sink_rows = np.zeros((len(self.sinks),) + values.shape[1:], dtype=values.dtype)
        return np.concatenate([np.tile(values, (steps,) + (1,) * (values.ndim - 1)), sink_rows])


@dataclass(frozen=True)
class _Table:
    """The entries of ``env.unwrapped.P`` as flat arrays (one row per listed outcome)."""

    n_states: int
    n_actions: int
    s: np.ndarray
    a: np.ndarray
    nxt: np.ndarray
    prob: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray


def _entry(s, a, entry, S):
    try:
        prob, nxt, reward, done = entry[:4]
        prob, reward, nxt_i = float(prob), float(reward), int(nxt)
    except (TypeError, ValueError):
        raise ValueError(f"env.unwrapped.P[{s}][{a}] entry {entry!r} is not "
                         "(prob, next_state, reward, terminated)") from None
    if not 0 <= nxt_i < S:
        raise ValueError(f"env.unwrapped.P[{s}][{a}] has next_state {nxt_i}, "
                         f"expected 0 <= next_state < {S}")
    if not (np.isfinite(prob) and np.isfinite(reward)):
        raise ValueError(f"env.unwrapped.P[{s}][{a}] entry {entry!r} is not finite")
    return prob, nxt_i, reward, bool(done)


def read_transition_table(env) -> _Table:
    """The model table of ``env`` (``env.unwrapped.P``, or ``env.P``) as flat arrays.

    Raises
    ------
    ValueError
        One line: no table (not a toy-text environment), an empty table, a ragged action set, an
        entry that is not ``(prob, next_state, reward, terminated)``, a next state out of range,
        or an environment whose ``step`` does not follow its table (Taxi's ``fickle_passenger``).
    """
    base = getattr(env, "unwrapped", env)
    table = getattr(base, "P", None)
    if table is None:
        raise ValueError("env has no transition table env.unwrapped.P (not a toy-text environment?)")
    if getattr(base, "fickle_passenger", False):
        raise ValueError("env has fickle_passenger=True: its step changes the destination outside "
                         "the table env.unwrapped.P, so no finite MDP of that table is exact")
    S = len(table)
    if S == 0:
        raise ValueError("env.unwrapped.P is empty")
    A = len(table[0])
    rows = []
    for s in range(S):
        if len(table[s]) != A:
            raise ValueError(f"env.unwrapped.P[{s}] has {len(table[s])} actions, expected {A}")
        for a in range(A):
            for entry in table[s][a]:
                rows.append((s, a) + _entry(s, a, entry, S))
    cols = list(zip(*rows)) if rows else [()] * 6
    return _Table(S, A, np.array(cols[0], np.int64), np.array(cols[1], np.int64),
                  np.array(cols[3], np.int64), np.array(cols[2], np.float64),
                  np.array(cols[4], np.float64), np.array(cols[5], bool))


def detect_time_limit(env) -> int | None:
    """The number of steps after which ``env.step`` truncates, or None.

    A ``TimeLimit`` wrapper anywhere in the wrapper chain (``env.env.env...``) decides; without
    one, ``env.spec.max_episode_steps`` (the registered limit).
    """
    w = env
    for _ in range(100):                          # wrapper chains are short; guard against cycles
        T = getattr(w, "_max_episode_steps", None)
        if T is not None:
            return int(T)
        if not hasattr(w, "env") or w.env is w:
            break
        w = w.env
    spec = getattr(env, "spec", None)
    T = getattr(spec, "max_episode_steps", None)
    return None if T is None else int(T)


def _sink_slots(keys: np.ndarray, reward: np.ndarray) -> np.ndarray:
    """For entries into the sink: 0 for the smallest reward of their row key, 1 for the next..."""
    if keys.size == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort((reward, keys))
    k, r = keys[order], reward[order]
    new_row = np.r_[True, k[1:] != k[:-1]]
    new_val = new_row | np.r_[True, r[1:] != r[:-1]]
    rank = np.cumsum(new_val) - 1
    start = np.maximum.accumulate(np.where(new_row, rank, 0))
    out = np.empty(keys.size, np.int64)
    out[order] = rank - start
    return out


def _assemble(tab: _Table, steps: int, augment: bool) -> tuple[sp.csr_matrix, sp.csr_matrix, int]:
    """CSR kernel and aligned CSR rewards on ``steps * S + n_sinks`` states; returns n_sinks.

    Without ``augment`` (``steps == 1``) a transition leads to its next state or, terminated, to a
    sink; with it, ``(s, t)`` leads to ``(s', t + 1)``, or to a sink when terminated or truncated
    (``t == steps - 1``).
    """
    S, A, E = tab.n_states, tab.n_actions, tab.s.size
    t = np.repeat(np.arange(steps, dtype=np.int64), E)
    s, a, nxt = (np.tile(x, steps) for x in (tab.s, tab.a, tab.nxt))
    prob, rew, term = (np.tile(x, steps) for x in (tab.prob, tab.reward, tab.terminated))
    row = (t * S + s) * A + a
    to_sink = (term | (t == steps - 1)) if augment else term
    slot = np.zeros(row.size, np.int64)
    slot[to_sink] = _sink_slots(row[to_sink], rew[to_sink])
    n_sinks = int(slot.max()) + 1 if slot.size else 1
    first_sink = steps * S
    col = np.where(to_sink, first_sink + slot, ((t + 1) * S if augment else 0) + nxt)
    keep = prob > 0
    row, col, prob, rew = row[keep], col[keep], prob[keep], rew[keep]
    n = first_sink + n_sinks
    sink_rows = (np.arange(first_sink, n, dtype=np.int64)[:, None] * A + np.arange(A)).ravel()
    row = np.r_[row, sink_rows]
    col = np.r_[col, np.repeat(np.arange(first_sink, n, dtype=np.int64), A)]
    prob, rew = np.r_[prob, np.ones(sink_rows.size)], np.r_[rew, np.zeros(sink_rows.size)]
    return (*_merge(row, col, prob, rew, n * A, n, S, A), n_sinks)


def _merge(row, col, prob, rew, n_rows, n_cols, S, A):
    """Sum the probabilities of entries with equal (row, col, reward); one reward per (row, col)."""
    order = np.lexsort((rew, col, row))
    row, col, prob, rew = row[order], col[order], prob[order], rew[order]
    same = np.r_[False, (row[1:] == row[:-1]) & (col[1:] == col[:-1])]
    clash = same & np.r_[False, rew[1:] != rew[:-1]]
    if np.any(clash):
        k = int(np.argmax(clash))
        st, act = divmod(int(row[k]), A)
        raise ValueError(f"env.unwrapped.P[{st % S}][{act}] reaches next state {int(col[k]) % S} "
                         f"with rewards {rew[k - 1]:g} and {rew[k]:g}: a reward that is not a "
                         "function of (s, a, s') has no exact finite MDP here")
    group = np.cumsum(~same) - 1
    p = np.bincount(group, weights=prob)
    first = np.flatnonzero(~same)
    indptr = np.r_[0, np.cumsum(np.bincount(row[first], minlength=n_rows))]
    P = sp.csr_matrix((p, col[first], indptr), shape=(n_rows, n_cols))
    R = sp.csr_matrix((rew[first], col[first].copy(), indptr.copy()), shape=(n_rows, n_cols))
    return P, R


def _initial_distribution(env, rho, S: int) -> np.ndarray:
    if rho is None:
        rho = getattr(getattr(env, "unwrapped", env), "initial_state_distrib", None)
    if rho is None:
        return np.full(S, 1.0 / S)
    rho = np.asarray(rho, dtype=np.float64)
    if rho.shape != (S,):
        raise ValueError(f"rho has shape {rho.shape}, expected ({S},): one entry per state of "
                         "the environment")
    return rho


def _check_import_size(tab: _Table, steps: int, sparse: bool | None, T: int | None) -> bool:
    """Refuse, before any array is built, an import that would not fit in memory; returns ``dense``.

    The estimate is :data:`ASSEMBLY_BYTES_PER_ENTRY` per table entry and step, plus
    :data:`DENSE_PEAK_ARRAYS` (n, A, n) float64 arrays when the result is dense
    (:func:`tabular_mdps.memory.check_memory` compares it with the memory available now).

    Raises
    ------
    tabular_mdps.memory.MemoryBudgetError
        A ``ValueError`` naming T, the number of states and the memory needed.
    """
    n = steps * tab.n_states + 1                      # at least one sink
    dense = not (n > SPARSE_ABOVE if sparse is None else sparse)
    entries = steps * tab.s.size
    need = float(ASSEMBLY_BYTES_PER_ENTRY) * entries
    if dense:
        need += DENSE_PEAK_ARRAYS * 8.0 * n * n * tab.n_actions
    what = (f"time_limit='augment' with T = {T}" if T is not None else "the import") + \
        f" ({n} states, {entries} transitions, {'dense' if dense else 'sparse'})"
    check_memory(need, what)
    return dense


def import_gymnasium(env, gamma: float = 0.99, rho=None, time_limit: str = "ignore",
                     sparse: bool | None = None) -> GymnasiumImport:
    """Import a toy-text environment; like :func:`from_gymnasium`, also returning the state map.

    Returns
    -------
    GymnasiumImport
        The MDP, the sink index (``.sink``, the last state), the detected time limit and
        ``state_index(s, t)``.
    """
    if time_limit not in TIME_LIMIT_MODES:
        raise ValueError(f"time_limit is {time_limit!r}, expected one of "
                         f"{', '.join(repr(m) for m in TIME_LIMIT_MODES)}")
    tab = read_transition_table(env)
    T = detect_time_limit(env)
    if time_limit == "augment" and T is None:
        raise ValueError("time_limit='augment' needs a time limit, and env has none (no TimeLimit "
                         "wrapper, no spec.max_episode_steps)")
    if T is not None and T < 1:
        raise ValueError(f"env truncates after {T} steps, expected at least 1")
    if time_limit == "ignore" and T is not None:
        warnings.warn(f"env truncates episodes at T = {T} steps (TimeLimit); time_limit='ignore' "
                      "gives the infinite-horizon discounted MDP, whose J differs from the "
                      "truncated return: use time_limit='augment' for the latter",
                      TimeLimitIgnoredWarning, stacklevel=3)
    steps = T if time_limit == "augment" else 1
    dense = _check_import_size(tab, steps, sparse, T if time_limit == "augment" else None)
    P, R, n_sinks = _assemble(tab, steps, time_limit == "augment")
    n = P.shape[1]
    rho_env = _initial_distribution(env, rho, tab.n_states)
    rho_full = np.zeros(n)
    rho_full[:tab.n_states] = rho_env
    mdp = FiniteMDP(P, R, rho_full, gamma)
    if dense:
        mdp = mdp.to_dense()
    return GymnasiumImport(mdp, tab.n_states, tuple(range(n - n_sinks, n)),
                           T, time_limit)


def from_gymnasium(env, gamma: float = 0.99, rho=None, time_limit: str = "ignore",
                   sparse: bool | None = None) -> FiniteMDP:
    """The finite MDP of a Gymnasium toy-text environment, with rewards on transitions.

    Parameters
    ----------
    env : Gymnasium environment, or any object with ``unwrapped.P`` (or ``P``)
        ``P[s][a]`` lists ``(prob, next_state, reward, terminated)``; duplicates are merged.
    gamma : float in [0, 1)
    rho : array_like, shape (n_env_states,), optional
        Initial distribution over the environment's states. Default:
        ``env.unwrapped.initial_state_distrib`` (FrozenLake: the start cell; CliffWalking: the
        start cell (3, 0); Taxi: uniform on the 300 states whose passenger waits at a location
        other than the destination), else uniform over the environment's states.
    time_limit : {"ignore", "augment"}
        What to do with a time limit T (a ``TimeLimit`` wrapper, or ``env.spec.max_episode_steps``):

        * ``"ignore"`` (default): the stationary infinite-horizon discounted MDP of the paper
          (Section 2.1), on ``S + 1`` states. Default because the paper's objective, its
          estimators (random horizons ``H - 1 ~ Geom(1 - gamma)``) and bounds concern that MDP,
          and it stays small; a :class:`TimeLimitIgnoredWarning` names T, since its J is not
          the truncated return ``env.step`` yields.
        * ``"augment"``: the exact time-augmented MDP on the states ``(s, t)``, ``t < T``
          (index ``t * S + s``) plus the sink, sparse for large ``T * S``; its J (same gamma)
          equals the expected discounted return of episodes of the wrapped env.
    sparse : bool, optional
        CSR kernel; default for more than 2000 states.

    Returns
    -------
    FiniteMDP
        Rewards on transitions (``mdp.R``); the absorbing zero-reward sink that terminated
        (and, when augmented, truncated) transitions enter is the last state, ``mdp.n_states - 1``.
        :func:`import_gymnasium` returns the same MDP with the state map.

    Raises
    ------
    ValueError
        One line naming the problem: no transition table, a malformed entry, a next state out of
        range, an unknown ``time_limit``, ``"augment"`` without a time limit, a wrong ``rho``, or
        an MDP too large for the memory available (``time_limit="augment"`` with T = 10**6 on
        Taxi: T copies of its table), refused before any array is built.
    """
    return import_gymnasium(env, gamma, rho, time_limit, sparse).mdp
