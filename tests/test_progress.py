"""verify's progress on stderr: lines with elapsed time and an estimate off a terminal, a bar on one.

Under CI, ``nohup`` or a pipe, ``verify`` used to print ``cases: 93 to run`` and then nothing until
the stage ended; on a pseudo-terminal of zero width nothing at all; on a terminal the bar's clock
stopped while a long case ran. These tests drive the progress display through a real pipe and a
real pseudo-terminal.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time

import pytest

from upg_theory.verify import runner

LINE = re.compile(r"^upg-theory: cases: (\d+)/(\d+) done, (.+) elapsed, about (.+) left$")


class _Clock:
    """A clock the test advances by hand."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _drain(fd: int) -> str:
    os.set_blocking(fd, False)
    chunks = []
    while True:
        try:
            data = os.read(fd, 1 << 16)
        except (BlockingIOError, OSError):
            break
        if not data:
            break
        chunks.append(data)
    return b"".join(chunks).decode("utf-8", "replace")


def _stderr_on(monkeypatch, fd: int):
    stream = os.fdopen(fd, "w", buffering=1, closefd=False)
    monkeypatch.setattr(sys, "stderr", stream)
    return stream


def _run_stage(total: int, seconds_per_step: float, clock: _Clock) -> None:
    bar = runner._Progress(total, "cases", quiet=False, clock=clock)
    for _ in range(total):
        clock.now += seconds_per_step
        bar.update(1)
    bar.close(ok=True)


def test_a_pipe_gets_a_line_per_few_cases_with_elapsed_time_and_an_estimate(monkeypatch):
    r, w = os.pipe()
    try:
        stream = _stderr_on(monkeypatch, w)
        _run_stage(40, 2.0, _Clock())           # 40 cases of 2 s each
        stream.flush()
        lines = _drain(r).splitlines()
    finally:
        os.close(r)
        os.close(w)
    assert lines[0] == "upg-theory: cases: 40 to run"
    progress = [LINE.match(x) for x in lines[1:-1]]
    assert all(progress), lines
    done = [int(m.group(1)) for m in progress]
    assert done == [4, 8, 12, 16, 20, 24, 28, 32, 36]     # a line per tenth of the cases
    half = progress[done.index(20)]
    assert half.group(3) == "40 s" and half.group(4) == "40 s"   # 20 cases in 40 s, 20 to go
    assert lines[-1] == "upg-theory: cases: done in 1 min 20 s"


def test_slow_steps_get_a_line_each_even_in_a_short_stage(monkeypatch):
    r, w = os.pipe()
    try:
        stream = _stderr_on(monkeypatch, w)
        _run_stage(3, 30.0, _Clock())           # 3 cases of 30 s: past LINE_SECONDS each
        stream.flush()
        lines = _drain(r).splitlines()
    finally:
        os.close(r)
        os.close(w)
    assert [LINE.match(x).group(1) for x in lines[1:-1]] == ["1", "2"], lines
    assert "about 1 min 00 s left" in lines[1]


def test_quiet_prints_nothing_into_a_pipe(monkeypatch):
    r, w = os.pipe()
    try:
        stream = _stderr_on(monkeypatch, w)
        bar = runner._Progress(40, "cases", quiet=True, clock=_Clock())
        for _ in range(40):
            bar.update(1)
        bar.close(ok=True)
        stream.flush()
        assert _drain(r) == ""
    finally:
        os.close(r)
        os.close(w)


def _pty(columns: int):
    pty = pytest.importorskip("pty", reason="pseudo-terminals are POSIX-only")
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    return master, slave


def test_a_zero_width_pseudo_terminal_gets_the_progress_lines(monkeypatch):
    master, slave = _pty(columns=0)
    try:
        stream = _stderr_on(monkeypatch, slave)
        assert sys.stderr.isatty()
        _run_stage(20, 1.0, _Clock())
        stream.flush()
        text = _drain(master)
    finally:
        os.close(master)
        os.close(slave)
    lines = [x.strip() for x in text.replace("\r", "\n").splitlines() if x.strip()]
    assert lines[0] == "upg-theory: cases: 20 to run", lines
    assert sum(1 for x in lines if LINE.match(x)) == 9, lines
    assert lines[-1] == "upg-theory: cases: done in 20 s"


def test_the_terminal_bar_is_redrawn_while_a_long_case_runs(monkeypatch):
    master, slave = _pty(columns=80)
    reader_out = []

    def read_all():
        while True:
            try:
                data = os.read(master, 1 << 16)
            except OSError:
                return
            if not data:
                return
            reader_out.append(data)

    reader = threading.Thread(target=read_all, daemon=True)
    reader.start()
    try:
        _stderr_on(monkeypatch, slave)
        monkeypatch.setattr(runner._Progress, "REFRESH_SECONDS", 0.05)
        bar = runner._Progress(10, "cases", quiet=False)
        bar.update(1)
        time.sleep(1.0)                          # one long case: 20 refresh periods
        bar.close(ok=True)
        time.sleep(0.1)
    finally:
        os.close(slave)
        reader.join(timeout=5)
        os.close(master)
    text = b"".join(reader_out).decode("utf-8", "replace")
    redraws = text.count("1/10")
    # tqdm draws on creation and on each update only; the refresh thread redraws every 0.05 s.
    # At least 5 of the ~20 periods, so that a loaded machine does not fail the test.
    assert redraws >= 5, text


def test_verify_through_a_pipe_prints_progress_lines(tmp_path):
    """The whole command, its stderr a pipe: progress lines appear while the cases run."""
    env = dict(os.environ, UPG_THEORY_INTERRUPT_AFTER="12")   # stop after 12 cases (as Ctrl-C)
    proc = subprocess.run([sys.executable, "-m", "upg_theory.cli", "verify", "--quick",
                           "--out", str(tmp_path / "rep")], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, timeout=300)
    assert proc.returncode == 130, proc.stderr
    lines = proc.stderr.splitlines()
    assert re.match(r"^upg-theory: cases: \d+ to run$", lines[0]), lines
    progress = [LINE.match(x) for x in lines if LINE.match(x)]
    assert len(progress) >= 3, lines
    assert [int(m.group(1)) for m in progress] == sorted(int(m.group(1)) for m in progress)


def test_the_estimate_left_weighs_steps_by_the_cost_model_not_by_their_count(monkeypatch):
    """The reported stall: nine quick cases then one long one showed 90 % and '1 s left'."""
    read_fd, write_fd = os.pipe()
    try:
        stream = _stderr_on(monkeypatch, write_fd)
        clock = _Clock()
        work = [1.0] * 9 + [91.0]                   # estimated CPU s: the last case is 91 % of it
        bar = runner._Progress(10, "cases", quiet=False, clock=clock, work=work)
        for w in work[:9]:
            clock.now += w
            bar.update(1, work=w)
        assert bar.fraction() == pytest.approx(0.09, abs=1e-12)
        # 9 s for 9 % of the work: 91 s left (a count would say 1 s); exact arithmetic, so 1e-9
        assert bar.seconds_left() == pytest.approx(91.0, rel=1e-9)
        stream.flush()
        text = _drain(read_fd)
    finally:
        os.close(read_fd)
        os.close(write_fd)
    last = [x for x in text.splitlines() if LINE.match(x)][-1]
    assert LINE.match(last).group(4) == "1 min 31 s", text


def test_a_single_running_step_is_credited_with_its_time_up_to_a_share_of_its_estimate():
    clock = _Clock()
    bar = runner._Progress(2, "cases", quiet=True, clock=clock, work=[10.0, 10.0])
    bar.start("a", 10.0)
    clock.now += 5.0
    assert bar.fraction() == pytest.approx(0.25, abs=1e-12)      # 5 of 20 estimated seconds
    clock.now += 100.0                                           # overran its estimate
    assert bar.fraction() == pytest.approx(0.45, abs=1e-12)      # capped at 0.9 of its 10 s
    bar.start("b", 10.0)                                         # two at once (a pool): no credit
    assert bar.fraction() == 0.0
    bar.update(1, work=10.0, key="a")
    bar.update(1, work=10.0, key="b")
    assert bar.fraction() == 1.0
