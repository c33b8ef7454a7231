"""Classic finite MDPs: a RiverSwim chain, a gridworld, and Gymnasium toy-text environments.

All return a validated :class:`~tabular_mdps.model.FiniteMDP` (Section 2.1 of the paper:
``P(s'|s,a)``, ``r(s,a)``, ``rho``, ``gamma``). The Gymnasium environments come either from an
installed Gymnasium (:func:`from_gymnasium`, in :mod:`tabular_mdps.gymnasium_import`) or from the
tables shipped with the package (:func:`gym_table`, in :mod:`tabular_mdps.gym_tables`); both keep
the rewards on transitions ``R(s, a, s')`` and send terminated transitions to a sink state.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import scipy.sparse as sp

from .gym_tables import gym_table
from .gymnasium_import import from_gymnasium
from .model import FiniteMDP

__all__ = ["chain", "gridworld", "grid_cells", "from_gymnasium", "gym_table", "GRID_ACTIONS"]

#: Gridworld actions, in index order, as (row, column) displacements: up, right, down, left.
GRID_ACTIONS = ((-1, 0), (0, 1), (1, 0), (0, -1))


def chain(n_states: int = 6, gamma: float = 0.95, small_reward: float = 5.0,
          large_reward: float = 10_000.0, p_right: float = 0.3, p_left: float = 0.1,
          rho=None, sparse: bool | None = None) -> FiniteMDP:
    """The RiverSwim chain of Strehl & Littman (2008), for any number of states.

    Source: A. L. Strehl and M. L. Littman, "An analysis of model-based Interval Estimation for
    Markov Decision Processes", *Journal of Computer and System Sciences* 74(8):1309-1331, 2008
    (the six-state RiverSwim of their experiments; defaults reproduce it).

    States ``0, ..., n-1`` form a river; action 0 ("left", with the current) moves deterministically
    to ``max(s-1, 0)``; action 1 ("right", against the current) succeeds with probability
    ``p_right`` (to ``s+1``), drifts back with ``p_left`` (to ``s-1``) and otherwise stays; at the
    left bank the drift-back mass stays (``0: stay 1 - p_right, right p_right``), at the right bank
    the success mass stays (``n-1: stay p_right, left 1 - p_right``), as in the original
    (0.7/0.3 and 0.3/0.7 there).

    Rewards are on the self-loop edges of the two banks, as in the original: ``small_reward`` for
    "left" at state 0 (deterministic, so ``r(0, left) = small_reward``) and ``large_reward`` for
    the self-loop of "right" at ``n-1``, whose expected reward is ``r(n-1, right) = p_right *
    large_reward`` (``r(s, a)`` is always the expected reward). The original uses 5 and 10000; the
    normalised variant of Osband, Russo & Van Roy (2013, "(More) efficient reinforcement learning via
    posterior sampling", NeurIPS) uses 0.005 and 1.

    Parameters
    ----------
    n_states : int, >= 2
    gamma : float in [0, 1)
    small_reward, large_reward : float
    p_right, p_left : float
        Transition probabilities of "right" in interior states; ``p_right + p_left <= 1``.
    rho : array_like, optional
        Default: uniform on states 1 and 2 (Strehl & Littman's start; state 1 alone if n = 2).
    sparse : bool, optional
        CSR kernel (default: for more than 2000 states).

    Returns
    -------
    FiniteMDP
        ``S = n_states``, ``A = 2``.
    """
    n = int(n_states)
    if n < 2:
        raise ValueError(f"n_states is {n_states}, expected >= 2")
    if not (0.0 <= p_right <= 1.0 and 0.0 <= p_left <= 1.0 and p_right + p_left <= 1.0):
        raise ValueError(f"p_right = {p_right}, p_left = {p_left}: expected probabilities with "
                         "p_right + p_left <= 1")
    rows, cols, vals = [], [], []

    def add(s, a, t, p):
        if p > 0:
            rows.append(2 * s + a)
            cols.append(t)
            vals.append(p)

    for s in range(n):
        add(s, 0, max(s - 1, 0), 1.0)
        if s == 0:
            add(s, 1, 0, 1.0 - p_right)
            add(s, 1, 1, p_right)
        elif s == n - 1:
            add(s, 1, s, p_right)
            add(s, 1, s - 1, 1.0 - p_right)
        else:
            add(s, 1, s + 1, p_right)
            add(s, 1, s - 1, p_left)
            add(s, 1, s, 1.0 - p_right - p_left)
    P = sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, n))
    P.sum_duplicates()
    r = np.zeros((n, 2))
    r[0, 0] = small_reward
    r[n - 1, 1] = p_right * large_reward
    if rho is None:
        rho = np.zeros(n)
        rho[1:3] = 1.0
        rho /= rho.sum()
    use_sparse = n > 2000 if sparse is None else sparse
    P_out = P if use_sparse else P.toarray().reshape(n, 2, n)
    return FiniteMDP(P_out, r, rho, gamma)


def _grid_shape(size) -> tuple[int, int]:
    if np.ndim(size) == 0:
        rows = cols = int(size)
    else:
        rows, cols = (int(x) for x in size)
    if rows < 1 or cols < 1:
        raise ValueError(f"size is {size!r}, expected positive (rows, cols)")
    return rows, cols


def _cells(cells, name: str, shape: tuple[int, int]) -> list[tuple[int, int]]:
    out = []
    for c in cells:
        i, j = (int(x) for x in c)
        if not (0 <= i < shape[0] and 0 <= j < shape[1]):
            raise ValueError(f"{name} contains {tuple(c)!r}, outside the {shape[0]}x{shape[1]} grid")
        out.append((i, j))
    return out


def grid_cells(size, walls: Iterable = ()) -> list[tuple[int, int]]:
    """The (row, col) cell of every state of :func:`gridworld`: free cells in row-major order."""
    shape = _grid_shape(size)
    wall_set = set(_cells(walls, "walls", shape))
    return [(i, j) for i in range(shape[0]) for j in range(shape[1]) if (i, j) not in wall_set]


def gridworld(size=5, slip: float = 0.0, goal_reward: float = 1.0, step_reward: float = 0.0,
              gamma: float = 0.95, goals: Iterable | None = None, walls: Iterable | None = None,
              wall_density: float = 0.0, start=None, rng=None,
              sparse: bool | None = None) -> FiniteMDP:
    """A gridworld with absorbing goal cells, optional walls and slippery moves.

    Actions (:data:`GRID_ACTIONS`): 0 up, 1 right, 2 down, 3 left. With probability ``1 - slip`` the
    intended move is made, with probability ``slip`` a uniformly random one of the four (so the
    intended move has total probability ``1 - 3 slip / 4``). A move into the border or a wall
    leaves the agent in place. Goal cells are absorbing with zero reward. In every other cell each
    step earns ``step_reward`` plus ``goal_reward`` times the probability of entering a goal:
    ``r(s, a) = step_reward + goal_reward * P(goal | s, a)`` (expected reward on entering).

    With ``size=4, goals=[(0, 0), (3, 3)], step_reward=-1, goal_reward=0`` this is the gridworld of
    Sutton & Barto, *Reinforcement Learning: An Introduction* (2nd ed., 2018), Example 4.1.

    Parameters
    ----------
    size : int or (rows, cols)
    slip : float in [0, 1]
    goal_reward, step_reward : float
    gamma : float in [0, 1)
    goals : iterable of (row, col), optional
        Default: the bottom-right cell.
    walls : iterable of (row, col), optional
        Blocked cells (not states).
    wall_density : float in [0, 1)
        If ``walls`` is None, each cell other than the start and goals becomes a wall independently
        with this probability (drawn from ``rng``). Connectivity is not enforced.
    start : (row, col), "uniform" or None
        ``rho``: a point mass on this cell (default the top-left cell), or uniform on non-goal cells.
    rng : None, int or numpy Generator
        Only used for random walls.
    sparse : bool, optional
        CSR kernel of shape (S*A, S), built without the dense (S, A, S) array (default: for more
        than 2000 states; a 160 x 160 grid would need 21 GB dense).

    Returns
    -------
    FiniteMDP
        ``A = 4``; states are the free cells in row-major order (:func:`grid_cells`).
    """
    shape = _grid_shape(size)
    R, C = shape
    if not 0.0 <= slip <= 1.0:
        raise ValueError(f"slip is {slip}, expected 0 <= slip <= 1")
    if not 0.0 <= wall_density < 1.0:
        raise ValueError(f"wall_density is {wall_density}, expected 0 <= wall_density < 1")
    goal_list = [(R - 1, C - 1)] if goals is None else _cells(goals, "goals", shape)
    if not goal_list:
        raise ValueError("goals is empty, expected at least one goal cell")
    uniform_start = isinstance(start, str)
    if uniform_start and start != "uniform":
        raise ValueError(f"start is {start!r}, expected a (row, col) cell, 'uniform' or None")
    start_cell = None if uniform_start else ((0, 0) if start is None
                                             else _cells([start], "start", shape)[0])
    if walls is None:
        wall_list = []
        if wall_density > 0:
            gen = np.random.default_rng(rng)
            keep = set(goal_list) | ({start_cell} if start_cell is not None else set())
            mask = gen.random(shape) < wall_density
            wall_list = [(i, j) for i in range(R) for j in range(C) if mask[i, j]
                         and (i, j) not in keep]
    else:
        wall_list = _cells(walls, "walls", shape)
    wall_set = set(wall_list)
    for name, cells in (("goals", goal_list), ("start", [start_cell] if start_cell else [])):
        if wall_set & set(cells):
            raise ValueError(f"{name} cell {sorted(wall_set & set(cells))[0]} is a wall")
    cells = grid_cells(shape, wall_list)
    index = {c: k for k, c in enumerate(cells)}
    S = len(cells)
    goal_idx = np.array(sorted(index[c] for c in set(goal_list)))
    is_goal = np.zeros(S, dtype=bool)
    is_goal[goal_idx] = True

    def move(cell, d):
        nxt = (cell[0] + d[0], cell[1] + d[1])
        return index[nxt] if nxt in index else index[cell]

    dest = np.array([[move(c, d) for d in GRID_ACTIONS] for c in cells])   # (S, 4)
    build = _grid_kernel_sparse if ((S > 2000) if sparse is None else sparse) else _grid_kernel_dense
    P, to_goal = build(dest, is_goal, slip)
    r = step_reward + goal_reward * to_goal
    r[is_goal] = 0.0
    if start_cell is None:
        rho = (~is_goal).astype(float)
        if rho.sum() == 0:
            raise ValueError("every cell is a goal: no start state for start='uniform'")
    else:
        rho = np.zeros(S)
        rho[index[start_cell]] = 1.0
    return FiniteMDP(P, r, rho / rho.sum(), gamma)


def _grid_kernel_dense(dest: np.ndarray, is_goal: np.ndarray, slip: float):
    """The gridworld kernel as a dense (S, A, S) array and ``P(goal | s, a)`` (S, A): intended
    move ``1 - slip`` plus ``slip / A`` for each of the A moves, summed where moves coincide;
    goals absorbing."""
    S, A = dest.shape
    P = np.zeros((S, A, S))
    for a in range(A):
        for b in range(A):
            p = (1.0 - slip) * (a == b) + slip / A
            if p > 0:
                np.add.at(P, (np.arange(S), a, dest[:, b]), p)
    goal_idx = np.flatnonzero(is_goal)
    P[is_goal] = 0.0
    P[goal_idx, :, goal_idx] = 1.0
    return P, P[:, :, is_goal].sum(axis=2)


def _grid_kernel_sparse(dest: np.ndarray, is_goal: np.ndarray, slip: float):
    """The gridworld kernel as CSR (S*A, S) and ``P(goal | s, a)`` (S, A), from the moves ``dest``.

    The same entries as the dense construction of :func:`gridworld`: intended move ``1 - slip``
    plus ``slip / A`` for each of the A moves, summed where moves coincide; goals absorbing.
    """
    S, A = dest.shape
    live = np.flatnonzero(~is_goal)
    rows, cols, vals = [], [], []
    for a in range(A):
        for b in range(A):
            p = (1.0 - slip) * (a == b) + slip / A
            if p > 0:
                rows.append(live * A + a)
                cols.append(dest[live, b])
                vals.append(np.full(live.size, p))
    goals = np.flatnonzero(is_goal)
    rows.append((goals[:, None] * A + np.arange(A)).ravel())
    cols.append(np.repeat(goals, A))
    vals.append(np.ones(goals.size * A))
    P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(S * A, S))
    P.sum_duplicates()
    to_goal = np.asarray(P[:, goals].sum(axis=1)).reshape(S, A)
    return P, to_goal
