"""Killing ``verify --jobs 2`` leaves no process behind (SIGTERM and SIGKILL of the parent).

The command runs in a subprocess (its own session, so that a failing test can still clean up what
it started); the test records every descendant of the parent while the cases run, kills the
parent only, and then waits for each recorded descendant to disappear. Linux only (/proc).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")

#: Generous bounds for a loaded 2-core machine: workers start within ~5 s when idle; a dead parent
#: is noticed by the workers within a fraction of a second (PARENT_POLL_SECONDS = 0.2).
START_TIMEOUT = 120.0
EXIT_TIMEOUT = 30.0


def _stat(pid: int):
    """``(ppid, state, start time)`` of ``pid``, or None when it no longer exists."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), fields[0], int(fields[19])


def _descendants(root: int) -> set[tuple[int, int]]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None:
                children.setdefault(st[0], []).append(int(entry))
    found, todo = set(), [root]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in found:
                found.add(c)
                todo.append(c)
    # (pid, start time): a pid reused by an unrelated process later is not mistaken for ours
    return {(p, st[2]) for p in found if (st := _stat(p)) is not None}


def _cmdline(proc: tuple[int, int]) -> str:
    pid = proc[0]
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _alive(proc: tuple[int, int]) -> bool:
    st = _stat(proc[0])
    # a zombie has exited (it only awaits reaping); another start time is another process
    return st is not None and st[1] not in ("Z", "X") and st[2] == proc[1]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_killing_verify_jobs_2_leaves_no_worker_processes(tmp_path, sig):
    out = tmp_path / "report"
    proc = subprocess.Popen([sys.executable, "-m", "upg_theory.cli", "verify", "--quick", "--quiet",
                             "--jobs", "2", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    seen: set[int] = set()
    try:
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            seen |= _descendants(proc.pid)
            workers = [p for p in seen if "spawn_main" in _cmdline(p) and _alive(p)]
            if len(workers) >= 2 and list((out / "cases").glob("*.json")):
                break   # both workers started and at least one case finished: mid-run
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.2)
        else:
            pytest.fail("verify --jobs 2 never had two worker processes running")
        seen |= _descendants(proc.pid)
        os.kill(proc.pid, sig)
        code = proc.wait(timeout=EXIT_TIMEOUT)
        deadline = time.monotonic() + EXIT_TIMEOUT
        while time.monotonic() < deadline and any(_alive(p) for p in seen):
            time.sleep(0.2)
        survivors = {p: _cmdline(p) for p in seen if _alive(p)}
        assert not survivors, f"processes left after {sig.name}: {survivors}"
        assert code == (143 if sig == signal.SIGTERM else -signal.SIGKILL)  # 128 + SIGTERM
        assert not (out / "results.json").exists()
        for f in (out / "cases").glob("*.json"):   # no half-written case file under its name
            json.loads(f.read_text())
        if sig == signal.SIGTERM:   # SIGKILL may strike mid-write: the next run removes its .tmp
            assert not list(out.rglob("*.tmp"))
    finally:
        if proc.poll() is None:
            proc.kill()
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # only the session this test started
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        proc.stderr.close()
