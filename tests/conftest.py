"""Hypothesis profiles: ``ci`` (default; bounded, no deadline) and ``thorough`` (local, long).

Select with ``HYPOTHESIS_PROFILE=thorough pytest``.
"""

import os

import pytest

import numpy  # noqa: F401  (loads numpy's BLAS so that the limit below reaches it)
import scipy.linalg  # noqa: F401  (and scipy's)
from hypothesis import HealthCheck, settings
from threadpoolctl import threadpool_limits

# One BLAS thread in the test process: the suite runs many tiny solves, which multi-threaded BLAS
# slows down (the exact-moment and check tests: 31.7 -> 17.8 CPU-s on 2 cores). Results that must
# not depend on the thread count are tested in subprocesses with their own settings
# (tests/test_verify.py), and the verify pin is tested with this limit lifted.
_ONE_BLAS_THREAD = threadpool_limits(limits=1)

# No deadline: solve times vary with machine load, and a deadline would make the suite flaky.
settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=500, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture()
def unreachable_dask(monkeypatch):
    """``dask.distributed`` with every connection refused: the probe and the client both fail as
    they do against an address where no scheduler answers (skips without the ``dask`` extra)."""
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")

    def refuse(address, timeout=None, **kwargs):
        raise OSError(f"Timed out trying to connect to {address}")

    async def refuse_comm(address, timeout=None, **kwargs):
        refuse(address)

    monkeypatch.setattr(distributed, "Client", refuse)
    monkeypatch.setattr(distributed.comm, "connect", refuse_comm)   # the probe before the client
    return distributed
