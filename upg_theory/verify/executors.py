"""Executors for independent verification cases, all behind ``concurrent.futures.Executor``.

``jobs == 1`` runs in-process (:class:`SerialExecutor`), ``jobs > 1`` uses a process pool, and a
Dask distributed scheduler address gives the Dask client's executor (``dask[distributed]`` is an
optional extra). Cases are pure functions of their specification, so the results do not depend
on which executor ran them.

Pool workers run with one BLAS thread (:func:`pin_blas_threads`) and watch their parent: when the
parent dies (SIGKILL included) they exit within :data:`PARENT_POLL_SECONDS`, so killing
``verify --jobs N`` leaves no process behind.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import sys
import threading
import time

from ..errors import UserInputError
from ..gc_tuning import relax_full_collections

__all__ = ["SerialExecutor", "make_executor", "pin_blas_threads", "terminate", "PARENT_POLL_SECONDS",
           "SCHEDULER_TIMEOUT_SECONDS"]

#: How often a pool worker checks that the process that started it is still alive.
PARENT_POLL_SECONDS = 0.2

#: How long ``--scheduler`` waits for a Dask scheduler to answer (connection and handshake).
SCHEDULER_TIMEOUT_SECONDS = 10.0

#: Extra seconds the scheduler probe's thread is given beyond its own timeout before giving up.
PROBE_MARGIN_SECONDS = 5.0


def pin_blas_threads():
    """Limit BLAS and OpenMP to one thread (``threadpoolctl``); usable as a context manager.

    Multi-threaded BLAS splits reductions (matrix products, norms) between threads, so the last
    bits of a result depend on the number of threads, hence on the machine's core count and on
    ``OPENBLAS_NUM_THREADS``. With one thread everywhere, a case gives the same bits in the main
    process, in a pool worker and on a Dask worker, whatever the environment says.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_SECONDS)
        if os.getppid() != parent_pid:  # re-parented: the process that started us is gone
            os._exit(1)


def _die_with_parent() -> None:
    """On Linux, ask the kernel to SIGKILL this process when its parent dies (PR_SET_PDEATHSIG).

    Immediate even while a long C call holds the GIL (which would delay the watcher thread); the
    watcher thread remains the portable fallback.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)   # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _init_worker(parent_pid: int) -> None:
    """Pool initializer: exit when the parent dies, one BLAS thread and fewer full collections (as in the parent).

    Ctrl-C reaches the whole process group; the parent handles it (and stops the workers), so the
    workers ignore SIGINT instead of each printing a traceback.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    if os.getppid() != parent_pid:   # the parent died before we got here
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="upg-parent-watch").start()
    pin_blas_threads()
    relax_full_collections()  # as in the parent (upg_theory.gc_tuning)


class _ProcessPool(cf.ProcessPoolExecutor):
    """A spawn-context process pool whose workers watch the parent and can be terminated."""

    def __init__(self, max_workers: int):
        super().__init__(max_workers=max_workers, mp_context=mp.get_context("spawn"),
                         initializer=_init_worker, initargs=(os.getpid(),))

    def terminate(self) -> None:
        """Cancel pending calls and kill the workers now (running cases are abandoned)."""
        procs = list((getattr(self, "_processes", None) or {}).values())
        self.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)


def terminate(executor: cf.Executor) -> None:
    """Stop ``executor`` at once: kill pool workers, cancel what has not started."""
    if isinstance(executor, _ProcessPool):
        executor.terminate()
    else:
        executor.shutdown(wait=False, cancel_futures=True)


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


async def _handshake(address: str, timeout: float) -> None:
    """Open a ``distributed`` comm to ``address`` (its handshake included) and close it."""
    import asyncio

    from distributed.comm import connect

    comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
    await comm.close()


def _probe_scheduler(address: str, timeout: float) -> None:
    """Check, within ``timeout`` seconds, that a Dask scheduler answers at ``address``.

    ``distributed.Client(address, timeout=...)`` waits without limit for the handshake of a
    listener that accepts the connection and never answers (``distributed.comm.connect`` reads
    the peer's handshake without a timeout), and a peer that answers with something else (an HTTP
    server) can make it allocate exabytes. The probe runs that handshake in its own thread and
    event loop, bounded by ``asyncio.wait_for`` and by a join with a margin, before the client is
    made.

    Raises
    ------
    UserInputError
        Naming the address: nothing answered in time, or what answered is not a Dask scheduler.
    """
    import asyncio

    outcome: dict = {}

    def run() -> None:
        try:
            asyncio.run(_handshake(address, timeout))
            outcome["ok"] = True
        except BaseException as exc:  # noqa: BLE001 -- reported below, in the calling thread
            outcome["error"] = exc

    probe = threading.Thread(target=run, daemon=True, name="upg-scheduler-probe")
    probe.start()
    probe.join(timeout + PROBE_MARGIN_SECONDS)
    if outcome.get("ok"):
        return
    exc = outcome.get("error")
    if exc is None or isinstance(exc, (asyncio.TimeoutError, TimeoutError)):
        raise UserInputError(f"--scheduler {address!r}: no Dask scheduler answered within "
                             f"{timeout:g} s (is another service listening there?)")
    if isinstance(exc, OSError):
        raise UserInputError(f"cannot reach Dask scheduler {address!r} ({exc})")
    text = str(exc).splitlines()[0] if str(exc) else ""
    why = ("its reply is not in Dask's protocol: decoding it asked for an absurd amount of memory"
           if isinstance(exc, MemoryError) else f"{type(exc).__name__}: {text[:200]}")
    raise UserInputError(f"--scheduler {address!r} did not answer as a Dask scheduler ({why})")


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
        ``jobs < 1``, a scheduler address given without the ``dask`` extra installed, or one
        where no Dask scheduler answers within :data:`SCHEDULER_TIMEOUT_SECONDS`.
    """
    if jobs < 1:
        raise UserInputError(f"--jobs is {jobs}, expected at least 1")
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise UserInputError("--scheduler needs the optional extra: pip install 'upg-theory[dask]'") from None
        _probe_scheduler(scheduler, SCHEDULER_TIMEOUT_SECONDS)
        try:
            client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_SECONDS:g}s")
        except OSError as exc:
            raise UserInputError(f"cannot reach Dask scheduler {scheduler!r} ({exc})") from None
        return _ClientExecutor(client)
    if jobs == 1:
        return SerialExecutor()
    # spawned (not forked) workers with one BLAS thread each, so that --jobs N uses N cores
    return _ProcessPool(jobs)
