"""How fast this host runs right now: a fixed pure-Python loop, timed in CPU seconds.

On a shared virtual machine the same work takes up to twice as long from one minute to the next
(this loop: 0.55-0.88 CPU s within half a minute). The benchmarks print the reference before and
after their runs, beside their absolute CPU seconds, so a number measured in a slow period can be
told from a regression: compare ratios taken in one run, and read absolute seconds against the
reference.
"""

from __future__ import annotations

import time

__all__ = ["reference_loop_seconds", "describe", "QUIET_HOST_SECONDS"]

#: The loop's CPU seconds on the 2-core development machine when quiet (fastest of many runs).
QUIET_HOST_SECONDS = 0.55


def reference_loop_seconds(n: int = 10_000_000) -> float:
    """CPU seconds of ``n`` iterations of an integer multiply-modulo-add loop (no allocation)."""
    t0 = time.process_time()
    s = 0
    for i in range(n):
        s += i * i % 7
    return time.process_time() - t0


def describe(seconds: float) -> str:
    """One line: the reference loop's time and the host's slowdown against a quiet host."""
    return (f"host reference loop: {seconds:.2f} CPU s ({seconds / QUIET_HOST_SECONDS:.2f}x the "
            f"{QUIET_HOST_SECONDS:g} s of a quiet host; absolute seconds below scale with it)")


if __name__ == "__main__":
    print(describe(reference_loop_seconds()))
