"""Inputs that used to block the command forever: each is refused with one line, in bounded time.

Every test runs the command in a child process with a timeout, so that a regression fails the
test instead of blocking the test run.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import pytest

from tabular_mdps import random_mdp, save_mdp

#: Seconds a child process may take; an import of the toolkit takes 1-3 s on the test host.
CHILD_TIMEOUT = 120


def _child(argv, *, prelude: str = "", cwd=None):
    """Run ``upg-theory argv`` in a child process (after ``prelude``); ``(code, stderr, seconds)``."""
    code = (f"import sys\n{prelude}\nfrom upg_theory.cli import main\n"
            f"sys.exit(main({[str(a) for a in argv]!r}))\n")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=CHILD_TIMEOUT, cwd=cwd)
    return proc.returncode, proc.stderr, time.perf_counter() - t0


def _one_line(code, err, *needles):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.fixture()
def fifo_dir(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("named pipes (os.mkfifo) are POSIX-only")
    return tmp_path


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_a_fifo_as_mdp_is_refused_without_blocking(fifo_dir, suffix):
    fifo = fifo_dir / f"pipe{suffix}"
    os.mkfifo(fifo)                   # no writer ever opens it: open() alone would wait forever
    code, err, _ = _child(["exact", "--mdp", fifo])
    _one_line(code, err, f"pipe{suffix}", "FIFO", "not a regular file")


def test_a_fifo_as_theta_is_refused_without_blocking(fifo_dir):
    mdp = fifo_dir / "m.npz"
    save_mdp(random_mdp(3, 2, rng=0), mdp)
    fifo = fifo_dir / "theta.npy"
    os.mkfifo(fifo)
    code, err, _ = _child(["exact", "--mdp", mdp, "--theta", fifo])
    _one_line(code, err, "theta.npy", "FIFO")


def test_a_fifo_as_verify_mdp_is_refused_and_nothing_is_written(fifo_dir):
    fifo = fifo_dir / "pipe.npz"
    os.mkfifo(fifo)
    out = fifo_dir / "report"
    code, err, _ = _child(["verify", "--quick", "--quiet", "--mdp", fifo, "--out", out])
    _one_line(code, err, "pipe.npz", "FIFO")
    assert not out.exists()


class _Listener:
    """A TCP server on localhost that is not Dask: silent, or answering with an HTTP error."""

    def __init__(self, mode: str):
        self.mode = mode
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.conns = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)               # kept open: the peer waits for a handshake
            if self.mode == "http":
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 8)

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("mode", ["silent", "http"])
def test_a_scheduler_that_is_not_dask_is_refused_within_its_timeout(tmp_path, mode):
    pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")
    listener = _Listener(mode)
    out = tmp_path / "report"
    try:
        # the timeout is lowered to 2 s in the child so that the test stays short
        code, err, seconds = _child(
            ["verify", "--quick", "--quiet", "--scheduler", listener.address, "--out", out],
            prelude="import upg_theory.verify.executors as ex; ex.SCHEDULER_TIMEOUT_SECONDS = 2.0")
    finally:
        listener.close()
    _one_line(code, err, listener.address, "Dask scheduler")
    assert "not enough memory" not in err      # an HTTP reply once decoded as an exabyte frame
    assert not out.exists()
    # 2 s of timeout, plus the child's imports and the probe's 5 s margin at most
    assert seconds < 60, seconds
