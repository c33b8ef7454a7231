"""Running the training runs: tasks, per-run files, resume, a process pool, progress on stderr.

Each task is one (instance, estimator, run) and depends only on its inputs and its seed
(:func:`run_seeds`), so results are identical for every ``--jobs`` and every
order of completion. Finished runs are written one by one (:mod:`.store`); reruns reuse them
and sweep the temporary file of a run killed mid-write. ``--jobs N`` runs on verify's process
pool (:mod:`upg_theory.verify.executors`: workers die with the parent, SIGKILL included; SIGTERM
and Ctrl-C kill them at once) with N capped at the usable cores and the number of runs.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import store

__all__ = ["RunTask", "plan", "execute", "run_task", "root_seed", "run_seeds", "one_blas_thread",
           "usable_cores", "effective_jobs", "Terminated"]


@dataclass(frozen=True)
class RunTask:
    """One training run to do (picklable: the MDP travels with it)."""

    instance: str
    label: str
    run: int
    mdp: object
    theta0: np.ndarray
    estimator_name: str
    estimator_params: dict
    eta: float
    K: int
    m: int
    seed_entropy: int
    seed_key: tuple
    spec_hash: str
    path: str | None
    theta_every: int = 0
    optimizer: str = "sgd"


def root_seed(seed) -> np.random.SeedSequence:
    """A fresh root: ``SeedSequence(seed)`` for an int, a copy for a SeedSequence."""
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key)
    return np.random.SeedSequence(seed)


def run_seeds(seed, label: str, runs: int) -> list[np.random.SeedSequence]:
    """The ``runs`` streams of estimator ``label``: children of ``SeedSequence(seed)`` extended by
    the CRC-32 of the label, so every estimator has streams of its own (the runs of two estimators
    are independent samples, as the unpaired tests of :mod:`.twosample` require) and adding or
    reordering estimators changes no other estimator's runs."""
    root = root_seed(seed)
    own = np.random.SeedSequence(root.entropy,
                                 spawn_key=tuple(root.spawn_key) + (label_key(label),))
    return own.spawn(int(runs))


def label_key(label: str) -> int:
    """The spawn-key element of estimator ``label``: the CRC-32 of its name."""
    return zlib.crc32(label.encode())


def plan(instances, protocol, seed, folder: Path | None, *, runs: int | None = None,
         seeds=run_seeds, tag: str = "") -> list[RunTask]:
    """Every run of the experiment, in a fixed order (``folder`` None: nothing is stored).

    Each estimator trains with its own step :meth:`~.training.Instance.eta_for` (Adam's learning
    rate with ``protocol.optimizer = "adam"``, part of the run key). ``runs``,
    ``seeds`` and ``tag`` (appended to the label in the file name) serve the tuning runs of
    :mod:`.stepsize`; the defaults are the evaluation runs.
    """
    from ..verify import case as verify_case

    # the code that computes a run is part of its key, as for verify's cases: a rerun after an
    # edit of any source file or a version change recomputes every run
    code = {"version": verify_case.package_version(), "code": verify_case.code_fingerprint()}
    tasks = []
    for inst in instances:
        digest = store.mdp_digest(inst.mdp)
        for cfg in protocol.estimators:
            params = cfg.params(inst.gamma)
            eta = inst.eta_for(cfg.label)
            name = cfg.label + (f"__{tag}" if tag else "")   # tuning: one label per grid point
            for i, child in enumerate(seeds(seed, cfg.label, protocol.runs if runs is None else runs)):
                spec = {"mdp": digest, "gamma": inst.gamma, "estimator": cfg.name, "params": params,
                        "theta0": inst.theta0.tolist(), "eta": repr(eta),
                        "K": protocol.iterations, "m": protocol.batch_size,
                        "theta_every": protocol.theta_every, "optimizer": protocol.optimizer,
                        "seed": [child.entropy, list(child.spawn_key)], **code}
                tasks.append(RunTask(inst.key, name, i, inst.mdp, inst.theta0, cfg.name, params,
                                     eta, protocol.iterations, protocol.batch_size,
                                     child.entropy, tuple(child.spawn_key), store.spec_hash(spec),
                                     None if folder is None
                                     else str(store.run_path(folder, inst.key, name, i)),
                                     protocol.theta_every, protocol.optimizer))
    return tasks


def one_blas_thread():
    """A context with one BLAS thread (``threadpoolctl``, if installed): the same rounding of the
    linear algebra in every process, whatever the machine's thread settings."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(1)


def run_task(task: RunTask):
    """Train one run; returns ``(J, interactions, theta_iterations, thetas)`` (see
    :class:`~.training.RunTrace`). Module level so process pools can pickle it."""
    from .. import estimators
    from .training import train

    est = estimators.make(task.estimator_name, **task.estimator_params)
    # a fresh SeedSequence per run: samplers may spawn from the run's stream, and a shared object
    # would carry its spawn counter from one run to the next (results would depend on the order)
    seed = np.random.SeedSequence(task.seed_entropy, spawn_key=task.seed_key)
    with one_blas_thread():
        tr = train(task.mdp, task.theta0, est, task.eta, task.K, task.m, seed,
                   theta_every=task.theta_every, optimizer=task.optimizer)
    return tr.J, tr.interactions, tr.theta_iterations, tr.thetas


class _Progress:
    """``experiments: done/total`` on stderr (overwritten on a terminal, every 10 % otherwise)."""

    def __init__(self, total: int, quiet: bool):
        self.total, self.done, self.quiet = total, 0, quiet or total == 0
        self.tty = sys.stderr.isatty()
        self._last = -1

    def step(self, task: RunTask | None = None) -> None:
        self.done += 1
        if self.quiet:
            return
        pct = 100 * self.done // self.total
        if self.tty:
            what = f" {task.instance} {task.label} r{task.run}" if task else ""
            print(f"\rexperiments: {self.done}/{self.total} runs{what}\033[K", end="",
                  file=sys.stderr, flush=True)
        elif pct // 10 != self._last // 10 or self.done == self.total:
            print(f"experiments: {self.done}/{self.total} runs ({pct}%)", file=sys.stderr, flush=True)
        self._last = pct

    def close(self) -> None:
        if not self.quiet and self.tty:
            print(file=sys.stderr, flush=True)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity; ``os.cpu_count()`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def effective_jobs(jobs: int, n_tasks: int, scheduler: str | None = None) -> int:
    """Worker processes for ``n_tasks`` runs: ``jobs`` capped at the usable cores and the tasks
    (``--jobs 1000`` starts as many workers as there are cores, not a thousand). With a Dask
    ``scheduler`` the cluster's workers run the tasks, so only the tasks cap ``jobs``."""
    cap = int(n_tasks) if scheduler else min(usable_cores(), int(n_tasks))
    return max(1, min(int(jobs), cap))


class Terminated(KeyboardInterrupt):
    """SIGTERM during the runs, handled like Ctrl-C (workers stopped, finished runs kept)."""


def _raise_terminated(signum, frame):
    raise Terminated


def _run_pool(todo, jobs: int, finish, scheduler: str | None = None) -> None:
    """The runs on verify's process pool (:func:`upg_theory.verify.executors.make_executor`):
    workers die with the parent, even by SIGKILL; an interrupt, SIGTERM or an error kills them
    at once (:func:`~upg_theory.verify.executors.terminate`)."""
    from ..verify.executors import make_executor, terminate

    try:
        old = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: leave signals alone
        old = None
    executor = make_executor(jobs, scheduler)
    try:
        futures = {executor.submit(run_task, t): t for t in todo}
        for fut in cf.as_completed(futures):
            finish(futures[fut], fut.result())
    except BaseException:
        terminate(executor)
        raise
    else:
        executor.shutdown(wait=True)
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def execute(tasks: list[RunTask], jobs: int = 1, quiet: bool = False,
            stop_after: int | None = None, scheduler: str | None = None) -> tuple[dict, dict]:
    """Run (or reuse) every task; returns ``(results, counts)``.

    ``scheduler``: the address of a Dask distributed scheduler (the ``dask`` extra) whose workers
    run the tasks (:func:`upg_theory.verify.executors.make_executor`); the results do not depend
    on where the runs execute.

    ``results[(instance, label, run)] = (J, interactions, theta_iterations, thetas)``; ``counts = {"computed", "reused"}``.
    ``stop_after`` (testing aid) raises ``KeyboardInterrupt`` after that many computed runs.
    """
    results, todo = {}, []
    for t in tasks:
        got = None if t.path is None else store.load_run(Path(t.path), t.spec_hash)
        if got is None:
            todo.append(t)
        else:
            results[(t.instance, t.label, t.run)] = got
    counts = {"computed": 0, "reused": len(results)}
    jobs = effective_jobs(jobs, len(todo), scheduler)
    if todo and todo[0].path is not None:
        folder = Path(todo[0].path).parent
        folder.mkdir(parents=True, exist_ok=True)
        for tmp in folder.glob(".*.npz.*.tmp"):   # left by a run killed mid-write (SIGKILL)
            tmp.unlink(missing_ok=True)
    bar = _Progress(len(todo), quiet)

    def finish(t, value):
        if t.path is not None:
            store.save_run(Path(t.path), t.spec_hash, *value)
        results[(t.instance, t.label, t.run)] = value
        counts["computed"] += 1
        bar.step(t)
        if stop_after is not None and counts["computed"] >= stop_after:
            raise KeyboardInterrupt

    try:
        if jobs <= 1 and not scheduler:
            for t in todo:
                finish(t, run_task(t))
        else:
            _run_pool(todo, jobs, finish, scheduler)
    finally:
        bar.close()
    return results, counts
