"""Progress of a stage of ``verify`` on stderr, weighted by the cost model's estimates.

A stage's steps (cases, figures) differ in cost by three orders of magnitude: the symbolic audit
alone is about half of ``verify --quick``. Counting steps made the bar race to 95 % and then
stall. :class:`Progress` therefore counts **work**: each step carries the cost model's estimate
of its CPU seconds (:mod:`upg_theory.verify.cost`), the fraction shown is the estimated work
finished, and the time left is the elapsed time scaled by the work left. While a single step runs
(in-process execution), it is credited with the time it has run, up to :data:`RUNNING_CREDIT` of
its estimate, so the bar keeps moving through a long case and never claims it finished.
"""

from __future__ import annotations

import sys
import threading
import time

__all__ = ["Progress", "RUNNING_CREDIT"]

#: The largest share of a running step's estimate credited before it finishes.
RUNNING_CREDIT = 0.9


class Progress:
    """Progress of one stage on stderr; nothing when ``quiet``.

    On a terminal (of non-zero width) a tqdm bar over the estimated work, redrawn every
    :attr:`REFRESH_SECONDS` so that its elapsed time, credit for a running step and estimate keep
    moving while a long step runs. Anywhere else (a pipe, a file, CI, ``nohup``, a
    pseudo-terminal of zero width, where a bar would print nothing or garbage) plain lines: the
    stage and its size, then ``k/total done, <elapsed> elapsed, about <estimate> left`` at every
    tenth of the steps (stages of 10 steps or more) and whenever :attr:`LINE_SECONDS` have passed
    since the last line, then the total time.

    Parameters
    ----------
    total : int
        Number of steps.
    desc : str
        The stage's name (``"cases"``, ``"figures"``).
    quiet : bool
        Print nothing.
    clock : callable
        Seconds (tests drive it by hand).
    work : sequence of float, optional
        Estimated seconds of each step, in any order (only their sum is used); without it every
        step weighs one.
    """

    #: Seconds between two progress lines at least (line mode), when a step finishes.
    LINE_SECONDS = 10.0
    #: Line mode: one line per this fraction of the steps, for stages of
    #: :attr:`MIN_STEPS_FOR_LINES` steps or more.
    LINE_FRACTION = 0.1
    MIN_STEPS_FOR_LINES = 10
    #: Seconds between two redraws of the terminal bar.
    REFRESH_SECONDS = 1.0

    def __init__(self, total: int, desc: str, quiet: bool, clock=time.perf_counter, work=None):
        self.desc, self.total, self.quiet, self.bar = desc, total, quiet, None
        self.clock, self.done, self.done_work = clock, 0, 0.0
        self.total_work = float(sum(work)) if work is not None else float(total)
        self.t0 = self.last_line = clock()
        self.every = (max(1, int(total * self.LINE_FRACTION)) if total >= self.MIN_STEPS_FOR_LINES
                      else None)
        self._running: dict = {}
        self._lock = threading.Lock()               # the redraw thread reads what update() writes
        self._stop = None
        if quiet or total == 0:
            return
        if _terminal_width() > 0:
            self._start_bar()
        else:
            self._line(f"{total} to run")

    # ---- the work done so far -------------------------------------------------------------
    def fraction(self) -> float:
        """Estimated share of the stage's work finished, with credit for a single running step."""
        if self.total_work <= 0.0:
            return self.done / self.total if self.total else 1.0
        with self._lock:
            running, done_work = list(self._running.values()), self.done_work
        credit = 0.0
        if len(running) == 1:
            (started, weight), = running
            credit = min(self.clock() - started, RUNNING_CREDIT * weight)
        return min(1.0, (done_work + credit) / self.total_work)

    def seconds_left(self) -> float:
        """Elapsed time scaled by the estimated work left (``inf`` before any work is credited)."""
        f = self.fraction()
        elapsed = self.clock() - self.t0
        return elapsed * (1.0 - f) / f if f > 0 else float("inf")

    def start(self, key, work: float = 1.0) -> None:
        """Step ``key``, estimated at ``work`` seconds, has started."""
        with self._lock:
            self._running[key] = (self.clock(), float(work))

    def update(self, n: int = 1, work: float | None = None, key=None) -> None:
        """``n`` more steps finished, of estimated ``work`` seconds (default: ``n``)."""
        with self._lock:
            self._running.pop(key, None)
            self.done += n
            self.done_work += float(n if work is None else work)
        if self.bar is not None:
            self._draw()
            return
        if self.quiet or not self.total or self.done >= self.total:
            return                                   # close() prints the total time
        now = self.clock()
        crossed = self.every is not None and self.done // self.every != (self.done - n) // self.every
        if crossed or now - self.last_line >= self.LINE_SECONDS:
            self._line(f"{self.done}/{self.total} done, {_duration(now - self.t0)} elapsed, "
                       f"about {_duration(self.seconds_left())} left")
            self.last_line = now

    def note(self, text: str) -> None:
        """A line about the stage (e.g. a long case starting, with its estimate), in either mode."""
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.write(f"upg-theory: {self.desc}: {text}", file=sys.stderr)
        else:
            self._line(text)

    def close(self, ok: bool = True) -> None:
        """End the stage: remove the bar, or print the total time (line mode, when ``ok``)."""
        if self._stop is not None:
            self._stop.set()
        if self.bar is not None:
            self.bar.close()
        elif ok and not self.quiet and self.total:
            self._line(f"done in {_duration(self.clock() - self.t0)}")

    # ---- display ----------------------------------------------------------------------------
    def _start_bar(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=1000, desc=self.desc, leave=False, file=sys.stderr,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}|")
        self._stop = threading.Event()
        self._draw()

        def refresh() -> None:
            while not self._stop.wait(self.REFRESH_SECONDS):
                self._draw()

        threading.Thread(target=refresh, daemon=True, name="upg-progress").start()

    def _draw(self) -> None:
        """Redraw the bar: estimated work done, steps done, elapsed and estimated time left."""
        left = self.seconds_left()
        left_text = _duration(left) if left != float("inf") else "?"
        text = (f"{self.done}/{self.total} [{_duration(self.clock() - self.t0)} elapsed, "
                f"about {left_text} left]")
        self.bar.n = int(round(1000 * self.fraction()))
        self.bar.bar_format = "{desc}: {percentage:3.0f}%|{bar}| " + text
        self.bar.refresh()

    def _line(self, text: str) -> None:
        print(f"upg-theory: {self.desc}: {text}", file=sys.stderr, flush=True)


def _terminal_width() -> int:
    """Columns of stderr when it is a terminal, else 0 (also for a zero-width terminal)."""
    import os

    try:
        if not sys.stderr.isatty():
            return 0
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except (AttributeError, ValueError, OSError):
        return 0


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds == float("inf"):
        return "?"
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, rest = divmod(int(round(seconds)), 60)
    return f"{minutes} min {rest:02d} s"
