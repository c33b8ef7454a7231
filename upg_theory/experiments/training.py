r"""One training run: policy gradient, eq. (10), with the exact :math:`J` of every iterate.

.. math::
    \theta^{(k+1)} = \theta^{(k)} + \eta\,\frac1m\sum_{i=1}^m g(\tau_i \mid \theta^{(k)}),
    \qquad J^{(k)} = \rho^\top V^{\pi_{\theta^{(k)}}} \ \text{(a linear solve)},

or Adam on the same batch means (``optimizer="adam"``, :mod:`.optimizers`).

Two loops give bitwise the same curves (``tests/test_experiments_training_loop.py``):

* ``"straightforward"``: the public ``estimator.sample`` of :mod:`upg_theory.estimators` and
  :class:`tabular_mdps.PolicyEvaluation` on every iterate (any estimator object);
* ``"fast"`` (the default, for a :class:`~upg_theory.estimators.TrajectoryEstimator`): one
  :class:`~upg_theory.sampling.TrajectorySampler` per run whose policy table is rewritten in
  place per iterate (:meth:`~upg_theory.sampling.TrajectorySampler.update_policy`), the same
  LAPACK factorisation for J with the MDP's parts looked up once (:func:`exact_J`); with the
  numba backend each iterate is one compiled call (:func:`upg_theory._engine_numba.pg_step`:
  the softmax, J, the table's rewrite and the batch of one random-number block, drawn and
  averaged by the sampler's own kernels in its order; numpy's softmax where the host's numpy
  ``exp`` is not the C library's, :func:`_compiled_softmax_agrees`), the
  run's batch generators made at once (:class:`_BatchGenerators`: numpy's ``SeedSequence`` hash
  compiled, one ``PCG64`` reused; the same streams), and Python's cyclic collector paused in the
  loop. ``benchmarks/bench_training.py`` times both.
"""

from __future__ import annotations

import contextlib
import gc
from dataclasses import dataclass

import numpy as np

__all__ = ["Instance", "prepare_instance", "step_size", "RunTrace", "train", "kept_iterations",
           "exact_J", "softmax_probs", "LOOPS"]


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


#: Loops of :func:`train`: ``"fast"`` (one sampler per run, updated in place) and
#: ``"straightforward"`` (``estimator.sample`` and ``PolicyEvaluation`` per iterate); their
#: curves are bitwise equal (``tests/test_experiments_training_loop.py``).
LOOPS = ("fast", "straightforward")


def exact_J(mdp, pi: np.ndarray) -> float:
    r""":math:`J = \rho^\top V^\pi`, :math:`(I-\gamma P_\pi)V = r_\pi` (one LU factorisation).

    The operations of ``tabular_mdps.PolicyEvaluation(mdp, policy).J`` -- the same kernel
    :math:`P_\pi`, the same LAPACK ``getrf``/``getrs`` on the same matrix -- without its checks
    and look-ups (the policy is the run's own softmax policy): the value is bitwise the same.
    """
    return _ExactJ(mdp)(pi)


class _ExactJ:
    """:func:`exact_J` on one MDP, with what does not depend on the policy looked up once."""

    def __init__(self, mdp):
        self.mdp = mdp
        self.dense = not mdp.is_sparse
        self.gamma, self.r, self.rho = mdp.gamma, mdp.r, mdp.rho
        if self.dense:
            self.P = mdp.P
            self.I = np.eye(mdp.n_states)
            self.getrf, self.getrs = _lapack()

    def __call__(self, pi: np.ndarray) -> float:
        r_pi = np.add.reduce(pi * self.r, 1)     # np.sum(..., axis=1): the same reduction
        if self.dense:   # state_kernel and Resolvent of tabular_mdps for a dense float64 kernel
            lu, piv, info = self.getrf(self.I - self.gamma * np.einsum("sa,sat->st", pi, self.P),
                                       overwrite_a=True)
            if info != 0:
                raise np.linalg.LinAlgError(f"I - gamma P_pi: LAPACK getrf info {info}")
            V = self.getrs(lu, piv, r_pi, trans=0)[0]
            if V.dtype == np.float64 and self.rho.dtype == np.float64:
                return float(self.rho @ V)
        else:
            from tabular_mdps.evaluation import state_kernel
            from tabular_mdps.linalg import resolvent

            V = resolvent(state_kernel(self.mdp, pi), self.gamma).solve(r_pi)
        J = self.rho @ V
        return float(J.real if np.isrealobj(J) else J)


_LAPACK: list = []


def _lapack():
    """LAPACK ``getrf``, ``getrs`` for float64 (looked up once)."""
    if not _LAPACK:
        from scipy.linalg import get_lapack_funcs

        _LAPACK.extend(get_lapack_funcs(("getrf", "getrs"), (np.zeros((1, 1)),)))
    return _LAPACK


_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645    # PCG64's 128-bit LCG multiplier
_MASK128 = (1 << 128) - 1


def _pcg64_state(words) -> dict:
    """``PCG64(ss).state`` from ``words = ss.generate_state(4, np.uint64)`` (Python ints):
    numpy's ``pcg64_set_seed`` -- initstate ``w0 w1``, initseq ``w2 w3`` (high word first),
    two LCG steps."""
    w0, w1, w2, w3 = words
    inc = ((((w2 << 64) | w3) << 1) | 1) & _MASK128
    state = (inc + ((w0 << 64) | w1)) & _MASK128          # (0 * M + inc) + initstate
    state = (state * _PCG_MULT + inc) & _MASK128
    return {"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
            "has_uint32": 0, "uinteger": 0}


class _BatchGenerators:
    r"""The generators ``np.random.default_rng(root_seed_sequence(rng).spawn(1)[0])`` of ``K``
    successive batches, computed at once: batch ``k`` uses the grandchild ``(n_0 + k, 0)`` of
    ``rng``'s seed sequence (``n_0`` its children spawned so far), whose seed words are hashed
    by one compiled call (:func:`upg_theory._engine_numba.grandchild_states`, numpy's
    ``SeedSequence`` algorithm) and loaded into one reused ``PCG64``: bitwise the same streams,
    about 2 us instead of 25 per batch. The seed sequence's spawn counter advances by ``K`` as
    the ``K`` calls would (one ``spawn(K)``) when the caller can see it (``visible``).

    ``None`` from :meth:`make` when ``rng`` has no ``SeedSequence`` (the per-batch path then).
    """

    def __init__(self, states: np.ndarray):
        self.states, self.k = states.tolist(), 0     # Python ints
        self.bits = np.random.PCG64(0)
        self.gen = np.random.Generator(self.bits)

    @classmethod
    def make(cls, rng, K: int, visible: bool):
        """The generators of ``K`` batches drawn from ``rng`` (or None, see the class)."""
        from numpy.random import bit_generator

        from .. import _engine_numba

        ss = getattr(rng.bit_generator, "seed_seq", None)
        coerce = getattr(bit_generator, "_coerce_to_uint32_array", None)
        if not isinstance(ss, np.random.SeedSequence) or coerce is None \
                or ss.n_children_spawned + K >= 2**32:
            return None
        run = coerce(ss.entropy)          # numpy's assembled entropy: padded run entropy, key
        run = np.concatenate([run, np.zeros(max(ss.pool_size - run.size, 0), np.uint32)])
        base = np.concatenate([run, coerce(ss.spawn_key)]).astype(np.uint64)
        states = _engine_numba.grandchild_states(base, ss.n_children_spawned, K, ss.pool_size)
        if visible:
            ss.spawn(K)
        return cls(states)

    def next(self) -> np.random.Generator:
        """The generator of the next batch."""
        self.bits.state = _pcg64_state(self.states[self.k])
        self.k += 1
        return self.gen


class _StraightforwardBatches:
    """``estimator.sample`` per iterate (any estimator object with ``.sample``)."""

    def __init__(self, mdp, estimator, m: int):
        self.mdp, self.estimator, self.m = mdp, estimator, m

    def __call__(self, pol, rng) -> tuple[np.ndarray, int]:
        s = self.estimator.sample(self.mdp, pol, self.m, rng=rng)
        return np.mean(s.grads, axis=0), int(np.sum(s.lengths))


class _FastBatches:
    """The batches of a :class:`~upg_theory.estimators.TrajectoryEstimator` from one sampler per
    run: the rule and the per-MDP tables are made once, each iterate only rewrites the policy's
    action table in place (:meth:`~upg_theory.sampling.TrajectorySampler.update_policy`). The
    blocks, estimates and means are those of ``estimator.sample`` (same calls, same order)."""

    def __init__(self, mdp, estimator, m: int, pol):
        from tabular_mdps import SoftmaxPolicy

        from ..sampling import TrajectorySampler

        self.rule = estimator.rule(mdp)
        self.m = m
        self.sampler = TrajectorySampler(mdp, pol, method=estimator.method, n=m,
                                         backend=estimator.backend)
        self.first = pol
        # one dense block of a real tabular softmax policy: the mean estimate by one compiled
        # kernel (the numpy operations in their order, :func:`_engine_numba.softmax_batch_mean`)
        self.compiled = (self.sampler.backend == "numba" and isinstance(pol, SoftmaxPolicy)
                         and type(pol).score_sum is SoftmaxPolicy.score_sum)
        # the whole batch in one compiled call (one block, dense W, no baseline: every
        # estimator of the protocol), :func:`_engine_numba.pg_batch_mean`
        from ..estimators import BLOCK_SIZE
        from ..sampling import DENSE_W_MAX_PAIRS

        self.fused = (self.compiled and m <= BLOCK_SIZE and self.rule.baseline is None
                      and self.sampler.n_pairs <= DENSE_W_MAX_PAIRS
                      and self.sampler.n_uniforms == 2)
        self._scratch: dict = {}
        self.generators = None      # the batches' generators at once (:class:`_BatchGenerators`)
        if self.fused:
            from .. import _engine_numba
            from ..sampling import _step_factors, root_seed_sequence

            self._kernels = (_engine_numba, _step_factors, root_seed_sequence)
            rule, smp = self.rule, self.sampler   # what a batch reads of the rule and sampler
            self._consts = ({"tail": 0, "total": 1, "q": 2}[rule.kind], float(rule.discount),
                            float(rule.scale), smp.n_uniforms, bool(smp.transition_rewards))

    def plan_generators(self, rng, K: int, seed) -> None:
        """Make the generators of the run's ``K`` fused batches at once (:class:`_BatchGenerators`);
        a caller's ``seed`` (SeedSequence, BitGenerator, Generator) sees its spawn counter advance
        by ``K``, as the per-batch spawns would advance it."""
        visible = isinstance(seed, (np.random.SeedSequence, np.random.BitGenerator,
                                    np.random.Generator))
        self.generators = _BatchGenerators.make(rng, K, visible)

    def _buf(self, name: str, size: int, dtype) -> np.ndarray:
        have = self._scratch.get(name)
        if have is None or have.shape[0] < size:
            have = self._scratch[name] = np.empty(max(size, 1), dtype=dtype)
        return have[:size]

    def fused_batch(self, pi: np.ndarray, rng, rewrite: bool) -> tuple[np.ndarray, int]:
        """:meth:`__call__` of the fused path from the policy's probabilities ``pi`` (S, A) (the
        run owns the sampler; ``rewrite``: the policy changed since the last batch): the action
        table is rewritten by the batch's compiled call itself (``update_policy``'s kernel on
        ``update_policy``'s input, without its checks: ``pi`` is a softmax of finite logits)."""
        A = pi.shape[1]
        q = pi * (A / pi.sum(axis=1, keepdims=True)) if rewrite else pi
        if rewrite:
            self._table_rewritten()
        return self._fused(pi, rng, q, rewrite)

    def _table_rewritten(self) -> None:
        """Drop what the sampler's action table cached of its former contents (a compiled call
        rewrote it in place, as ``update_policy`` does)."""
        act = self.sampler._action
        act._tab = None
        for stale in ("threshold", "alias_values"):
            act.__dict__.pop(stale, None)

    def _block(self, rng):
        """The next block's layout and uniforms as ``TrajectorySampler.run`` draws them: its
        generator, horizons, ``(order, alive, tau)`` (:func:`_engine_numba.block_layout`), the
        uniforms ``U`` after the horizons, the step factors and ``T`` transitions."""
        E, _step_factors, root_seed_sequence = self._kernels
        m = self.m
        gen = (self.generators.next() if self.generators is not None
               else np.random.default_rng(root_seed_sequence(rng).spawn(1)[0]))
        law = self.rule.horizons
        H = law.draw(gen, m)
        L = np.ascontiguousarray(law.lengths(H), dtype=np.int64)
        tau = np.ascontiguousarray(law.starts(H), dtype=np.int64)
        status, order, alive, T = E.block_layout(L, tau)
        if status:
            raise ValueError("horizon law produced a trajectory with no state-action pair"
                             if status == 1 else
                             "horizon law produced a reward start outside its trajectory")
        kind, beta, scale, nu, trans = self._consts
        U = self._buf("U", (m + (T if trans else T - m)) * nu, np.float64)
        gen.random(out=U)
        L_max = alive.shape[0] - 1
        f = (_step_factors(beta, scale, L_max) if kind == 0 else _step_factors(beta, 1.0, L_max)
             if kind == 1 else self._buf("f", 0, np.float64))
        return order, alive, tau, U, f, int(T)

    def _scratch_args(self, T: int) -> tuple:
        """``X``, ``Rw`` (T + m) and ``W`` (m, S A) scratch of a block of ``T`` transitions."""
        m, SA = self.m, self.sampler.n_pairs
        return (self._buf("X", T + m, np.int64), self._buf("Rw", T + m, np.float64),
                self._buf("W", m * SA, np.float64).reshape(m, SA))

    def _fused(self, pi, rng, q=None, rewrite: bool = False) -> tuple[np.ndarray, int]:
        """``TrajectorySampler.run`` for one block (the same seeds, horizons, uniforms and
        kernels) with the accumulator, ``W`` and the batch mean in one compiled call."""
        E = self._kernels[0]
        order, alive, tau, U, f, T = self._block(rng)
        kind, beta, scale, nu, _ = self._consts
        S, A = pi.shape
        out = np.empty(S * A)
        E.pg_batch_mean(order, alive, tau, U, nu, kind, f, beta, scale, self.sampler._initial_args,
                        self.sampler._kernel_args, E.as_kernel_array(pi.reshape(S * A), np.float64),
                        A, *self._scratch_args(T), out,
                        E.as_kernel_array(pi if q is None else q, np.float64), bool(rewrite))
        return out, T

    def prepare_steps(self, mdp, exact) -> bool:
        """Make :meth:`step` available (True) when its compiled softmax gives bitwise numpy's on
        this host (:func:`_compiled_softmax_agrees`); its compiled J is used when it gives bitwise
        ``exact``'s value at the run's first policy (a dense real kernel), else ``exact``."""
        S, A = self.sampler.n_states, self.sampler.n_actions
        if A > 128 or not _compiled_softmax_agrees():   # the kernel's row sum: one block of 128
            return False
        E = self._kernels[0]
        self._pi, self._q, self._exact = np.empty((S, A)), np.empty((S, A)), exact
        real = (not mdp.is_sparse and all(np.asarray(x).dtype == np.float64
                                          for x in (mdp.P, mdp.r, mdp.rho)))
        if real:
            self._J_args = (E.as_kernel_array(mdp.P, np.float64), float(mdp.gamma),
                            E.as_kernel_array(mdp.r, np.float64),
                            E.as_kernel_array(mdp.rho, np.float64), np.empty((S, S)), np.empty(S))
            pi0 = self.first.probs
            real = E.exact_value(np.ascontiguousarray(pi0), *self._J_args) == exact(pi0)
        if not real:
            self._J_args = (np.zeros((1, 1, 1)), 0.0, np.zeros((1, 1)), np.zeros(1),
                            np.zeros((1, 1)), np.zeros(1))
        self._value = bool(real)
        return True

    def step(self, theta: np.ndarray, rng, rewrite: bool) -> tuple[float, np.ndarray, int]:
        """``(J, mean estimate (S A,), transitions)`` of the iterate ``theta`` in one compiled
        call (:func:`_engine_numba.pg_step`): bitwise :meth:`fused_batch` on
        ``softmax_probs(theta)`` and :func:`exact_J` of it (:meth:`prepare_steps` first)."""
        E = self._kernels[0]
        order, alive, tau, U, f, T = self._block(rng)
        kind, beta, scale, nu, _ = self._consts
        out = np.empty(self.sampler.n_pairs)
        ok, J = E.pg_step(E.as_kernel_array(theta, np.float64), self._pi, self._q, bool(rewrite),
                          self._value, *self._J_args, order, alive, tau, U, nu, kind, f, beta,
                          scale, self.sampler._initial_args, self.sampler._kernel_args,
                          self.sampler.n_actions, *self._scratch_args(T), out)
        if not ok:
            raise ValueError("theta contains NaN or inf")
        if rewrite:                       # the sampler's table now holds this policy
            self._table_rewritten()
        return (float(J) if self._value else self._exact(self._pi)), out, T

    @staticmethod
    def _compiled_mean(W: np.ndarray, pi: np.ndarray) -> np.ndarray:
        from .._engine_numba import as_kernel_array, softmax_batch_mean

        nb, S, A = W.shape
        out = np.empty(S * A)
        softmax_batch_mean(as_kernel_array(W.reshape(nb, S * A), np.float64),
                           as_kernel_array(pi.reshape(S * A), np.float64), A, out)
        return out

    def __call__(self, pol, rng) -> tuple[np.ndarray, int]:
        if pol is not self.first:
            self.sampler.update_policy(pol)
        if self.fused:
            return self._fused(pol.probs, rng)
        from ..estimators import BLOCK_SIZE, grads_from_weights

        one = self.m <= BLOCK_SIZE
        grads, total = [], 0
        # reuse: the sampler's buffers are kept across iterates, so each block is read at once
        for blk in self.sampler.run(self.rule, self.m, rng, block_size=BLOCK_SIZE, reuse=True):
            total += int(np.sum(blk.lengths))
            if one and self.compiled and isinstance(blk.W, np.ndarray):
                return self._compiled_mean(blk.W, pol.probs), total
            g = grads_from_weights(pol, blk.W)
            grads.append(g.toarray() if hasattr(g, "toarray") else np.array(g))
        g = grads[0] if len(grads) == 1 else np.concatenate(grads)
        return np.mean(g, axis=0), total


def _batches(mdp, estimator, m: int, pol, loop: str):
    from ..estimators import TrajectoryEstimator

    if loop not in LOOPS:
        raise ValueError(f"loop is {loop!r}, expected one of {LOOPS}")
    if loop == "fast" and type(estimator).sample is TrajectoryEstimator.sample \
            and isinstance(estimator, TrajectoryEstimator):
        return _FastBatches(mdp, estimator, m, pol)
    return _StraightforwardBatches(mdp, estimator, m)


def train(mdp, theta0, estimator, eta: float, K: int, m: int, seed, *,
          theta_every: int = 0, optimizer: str = "sgd", loop: str = "fast") -> RunTrace:
    """Run PG (eq. 10, or Adam) for ``K`` updates with batches of ``m`` trajectories.

    Parameters
    ----------
    mdp : FiniteMDP
    theta0 : ndarray (S, A)
    estimator : object with ``.sample(mdp, policy, n, rng)``
    eta : float
        The step (``"sgd"``) or learning rate (``"adam"``).
    K, m : int
    seed : SeedSequence, int or Generator
        The run's stream (``np.random.default_rng(seed)``).
    theta_every : int, optional
        Keep θ of every ``theta_every``-th iterate and the last (0: none).
    optimizer : {"sgd", "adam"}
        :mod:`.optimizers`.
    loop : {"fast", "straightforward"}
        ``"fast"`` keeps one sampler per run for a
        :class:`~upg_theory.estimators.TrajectoryEstimator` (other estimators use
        ``.sample``); results are bitwise those of ``"straightforward"``.

    Returns
    -------
    RunTrace
    """
    from tabular_mdps import PolicyEvaluation, SoftmaxPolicy

    from .optimizers import make_optimizer

    rng = np.random.default_rng(seed)
    theta = np.array(theta0, dtype=np.float64)
    opt = make_optimizer(optimizer, eta)
    J = np.empty(K + 1)
    inter = np.zeros(K + 1, dtype=np.int64)
    keep = kept_iterations(K, int(theta_every))
    slot = {int(k): i for i, k in enumerate(keep)}
    thetas = np.empty((len(keep),) + theta.shape)
    pol = SoftmaxPolicy(theta)
    batches = _batches(mdp, estimator, m, pol, loop)
    fast = isinstance(batches, _FastBatches)
    fused = fast and batches.fused      # the policy as its probabilities only (see fused_batch)
    exact = _ExactJ(mdp) if fast else None
    if fused:
        batches.plan_generators(rng, K, seed)
    stepped = fused and batches.prepare_steps(mdp, exact)
    pi = pol.probs
    with _collector_paused(fast):
        for k in range(K + 1):
            if k in slot:
                thetas[slot[k]] = theta
            if stepped and k < K:       # J, the batch and the table rewrite in one call
                J[k], g, n_trans = batches.step(theta, rng, k > 0)
            else:
                if k:
                    if fused:
                        pi = softmax_probs(theta)
                    else:
                        pol = SoftmaxPolicy(theta)
                        pi = pol.probs
                J[k] = exact(pi) if fast else float(PolicyEvaluation(mdp, pol).J)
                if k == K:
                    break
                g, n_trans = (batches.fused_batch(pi, rng, k > 0) if fused
                              else batches(pol, rng))
            inter[k + 1] = inter[k] + n_trans
            theta = opt.step(theta, g.reshape(theta.shape))
    return RunTrace(J=J, interactions=inter, theta_iterations=keep, thetas=thetas)


_SOFTMAX_AGREES: list = []


def _compiled_softmax_agrees() -> bool:
    """Whether the compiled softmax (:func:`upg_theory._engine_numba.softmax_rows`: the C
    library's ``exp``) gives bitwise :func:`softmax_probs` (numpy's ``exp``, which may be a SIMD
    routine of its own on some CPUs) on a probe of 24 000 logits, rows of 2 to 9 actions (once
    per process). Where it does not, :func:`train` keeps the numpy softmax."""
    if not _SOFTMAX_AGREES:
        from .._engine_numba import softmax_rows

        rng = np.random.default_rng(20261218)
        ok = True
        for A in range(2, 10):
            theta = rng.normal(scale=4.0, size=(3000 // A, A)) * rng.random((3000 // A, 1)) ** 2
            pi = np.empty_like(theta)
            ok = ok and softmax_rows(theta, pi) and bool(np.array_equal(pi, softmax_probs(theta)))
        _SOFTMAX_AGREES.append(ok)
    return _SOFTMAX_AGREES[0]


def softmax_probs(theta: np.ndarray) -> np.ndarray:
    """``SoftmaxPolicy(theta).probs`` -- the same operations, bitwise -- without building the
    policy object; the same ValueError for non-finite logits."""
    if not np.isfinite(theta).all():
        raise ValueError("theta contains NaN or inf")
    z = np.exp(theta - theta.max(axis=-1, keepdims=True))    # np.max's reduction, one call less
    return z / z.sum(axis=-1, keepdims=True)


@contextlib.contextmanager
def _collector_paused(pause: bool):
    """Python's cyclic garbage collector off for the loop (``pause``), back as it was after.

    The loop allocates a few dozen short-lived objects per iterate, freed by reference counting;
    they trigger a collection every few iterates, and each one traverses the tens of thousands of
    long-lived objects numpy, scipy and numba keep: measured on 50 x 5 at gamma = 0.99, about
    0.1 ms of a 0.5 ms iterate (a horizon draw of the loop: 122 us with the collector, 14 without).
    Results do not depend on it; cycles made meanwhile are collected later.
    """
    was = gc.isenabled()
    if pause and was:
        gc.disable()
    try:
        yield
    finally:
        if pause and was:
            gc.enable()
