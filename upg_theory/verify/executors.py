"""Executors for independent verification cases, all behind ``concurrent.futures.Executor``.

``jobs == 1`` runs in-process (:class:`SerialExecutor`), ``jobs > 1`` uses a process pool, and a
Dask distributed scheduler address gives the Dask client's executor (``dask[distributed]`` is an
optional extra). Cases are pure functions of their specification, so the results do not depend
on which executor ran them.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os

from ..errors import UserInputError

__all__ = ["SerialExecutor", "make_executor"]


class SerialExecutor(cf.Executor):
    """An Executor that runs each submitted call immediately in the calling process."""

    def submit(self, fn, /, *args, **kwargs):
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # the future carries it, like a pool would
            if isinstance(exc, KeyboardInterrupt):
                raise
            fut.set_exception(exc)
        return fut


class _ClientExecutor(cf.Executor):
    """The Dask client's ``concurrent.futures`` executor, closing the client on shutdown."""

    def __init__(self, client):
        self._client = client
        self._executor = client.get_executor(pure=False)

    def submit(self, fn, /, *args, **kwargs):
        return self._executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait=True, *, cancel_futures=False):
        try:
            self._executor.shutdown(wait=wait)
        finally:
            self._client.close()


def make_executor(jobs: int = 1, scheduler: str | None = None) -> cf.Executor:
    """An Executor for ``jobs`` workers, or one backed by a Dask scheduler at ``scheduler``.

    Raises
    ------
    UserInputError
        ``jobs < 1``, or a scheduler address given without the ``dask`` extra installed.
    """
    if jobs < 1:
        raise UserInputError(f"--jobs is {jobs}, expected at least 1")
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise UserInputError("--scheduler needs the optional extra: pip install 'upg-theory[dask]'") from None
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise UserInputError(f"cannot reach Dask scheduler {scheduler!r} ({exc})") from None
        return _ClientExecutor(client)
    if jobs == 1:
        return SerialExecutor()
    # spawned (not forked) workers with single-threaded BLAS, so that --jobs N uses N cores
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))
