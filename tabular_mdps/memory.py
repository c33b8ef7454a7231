"""How much memory a computation may take: a stated fraction of what the machine has free now.

Readers of files and importers of environments estimate the memory they are about to allocate and
refuse, with one line naming the estimate, inputs that would not fit, instead of swapping, being
killed by the kernel or failing with a ``MemoryError`` half-way.

The memory available is the smallest of

* ``MemAvailable`` of ``/proc/meminfo`` (Linux: free memory plus the caches the kernel can drop),
* the room left under this process's cgroup limit (v2 ``memory.max - memory.current``, or v1
  ``memory.limit_in_bytes - memory.usage_in_bytes``), when there is a limit,

and, where ``/proc/meminfo`` is missing, ``os.sysconf("SC_AVPHYS_PAGES") * SC_PAGE_SIZE``. When none
of these can be read, :data:`FALLBACK_AVAILABLE_BYTES` is assumed.
"""

from __future__ import annotations

import os

__all__ = ["MEMORY_FRACTION", "FALLBACK_AVAILABLE_BYTES", "available_memory", "memory_budget",
           "MemoryBudgetError", "check_memory"]

#: Fraction of the available memory one load or import may take: the other half is left for the
#: computations that follow on the loaded MDP (solves, samplers) and for other processes.
MEMORY_FRACTION = 0.5

#: Memory assumed available when the system reports nothing (a small machine's worth).
FALLBACK_AVAILABLE_BYTES = 4 << 30

_CGROUP_PAIRS = (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                 ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                  "/sys/fs/cgroup/memory/memory.usage_in_bytes"))


class MemoryBudgetError(ValueError):
    """An input would need more memory than :func:`memory_budget` allows."""


def _read_int(path: str) -> int | None:
    try:
        with open(path, "rb") as fh:
            text = fh.read(64).decode("ascii", "replace").strip()
    except OSError:
        return None
    try:
        return int(text)
    except ValueError:          # "max" (no cgroup v2 limit) or anything unexpected
        return None


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", "rb") as fh:
            lines = fh.read(1 << 16).decode("ascii", "replace").splitlines()
    except OSError:
        return None
    for line in lines:
        if line.startswith("MemAvailable:"):
            parts = line.split()
            try:
                return int(parts[1]) * 1024          # reported in kB
            except (IndexError, ValueError):
                return None
    return None


def _sysconf_available() -> int | None:
    try:
        pages, size = os.sysconf("SC_AVPHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None
    return pages * size if pages > 0 and size > 0 else None


def _cgroup_room() -> int | None:
    for limit_path, usage_path in _CGROUP_PAIRS:
        limit, usage = _read_int(limit_path), _read_int(usage_path)
        if limit is not None and usage is not None and limit < (1 << 60):  # v1 "no limit" is ~2^63
            return max(limit - usage, 0)
    return None


def available_memory() -> int:
    """Bytes of memory this process can allocate now without swapping (see the module notes).

    Returns
    -------
    int
        The smallest of the system's available memory and the room under a cgroup limit, or
        :data:`FALLBACK_AVAILABLE_BYTES` when the system reports neither.
    """
    system = _meminfo_available()
    if system is None:
        system = _sysconf_available()
    found = [x for x in (system, _cgroup_room()) if x is not None]
    return min(found) if found else FALLBACK_AVAILABLE_BYTES


def memory_budget() -> int:
    """Bytes one load or import may allocate: :data:`MEMORY_FRACTION` of :func:`available_memory`."""
    return int(MEMORY_FRACTION * available_memory())


def check_memory(need: float, what: str) -> None:
    """Refuse ``what`` when its estimated peak memory ``need`` (bytes) exceeds :func:`memory_budget`.

    Raises
    ------
    MemoryBudgetError
        One line: ``"<what> needs about X GB, more than the Y GB allowed (half of the Z GB
        available)"``.
    """
    available = available_memory()
    budget = MEMORY_FRACTION * available
    if need > budget:
        raise MemoryBudgetError(
            f"{what} needs about {need / 1e9:.3g} GB of memory, more than the {budget / 1e9:.3g} GB "
            f"allowed ({MEMORY_FRACTION:g} of the {available / 1e9:.3g} GB available now)")
