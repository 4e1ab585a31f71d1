"""Child processes: start ``python -m brooks <cmd>`` with a log file, stop it for sure.

Used by the supervisor, ``brooks run`` and the test harness, so all three tear down the same way.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path


def _die_with_parent() -> None:
    """In the child: get SIGKILL when the parent dies, so a killed supervisor leaves no orphans.

    SIGKILL, not SIGTERM: a child whose supervisor (and embedded router) died must stop driving
    at once, and a clean exit could wait on a session whose router is gone (seen once: a child
    still alive 15 s after its supervisor's SIGKILL). Nothing a child holds needs a clean exit:
    the map store is flushed per batch and liveliness tokens go with the socket."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def proc_state(pid: int) -> str:
    """The one-letter state of process ``pid`` from ``/proc/PID/stat`` ("R", "S", "T", ...);
    "" when it cannot be read (no such process, not Linux)."""
    try:
        with open(f"/proc/{int(pid)}/stat", "rb") as f:
            stat = f.read(4096)
    except OSError:
        return ""
    # "PID (COMM) STATE ...": COMM may hold spaces and parentheses, so split at the last ")"
    _, sep, rest = stat.rpartition(b")")
    fields = rest.split()
    return fields[0].decode("ascii", "replace") if sep and fields else ""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Child:
    """One ``brooks`` subcommand running as its own process, stdout+stderr to ``log_path``."""

    def __init__(self, name: str, args: list[str], log_path: str | Path, env: dict | None = None):
        self.name = name
        self.args = list(args)
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")
        self.started = time.monotonic()
        full_env = dict(os.environ, PYTHONUNBUFFERED="1", **(env or {}))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "brooks", *self.args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=full_env,
            start_new_session=True,  # Ctrl-C in a terminal reaches the supervisor only
            preexec_fn=_die_with_parent,
        )

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self.proc.pid

    def alive(self) -> bool:
        """True until the child has exited."""
        return self.proc.poll() is None

    def stopped(self) -> bool:
        """True while the process is stopped by a signal (SIGSTOP, SIGTSTP; or traced)."""
        return self.alive() and proc_state(self.pid) in ("T", "t")

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout`` s; returns the exit code."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGTERM)
                self.proc.send_signal(signal.SIGCONT)  # a stopped child acts on it at once
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
            except ProcessLookupError:
                pass
        self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL at once (tests use it to simulate a crash)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    def log_text(self) -> str:
        """All the child wrote so far (stdout and stderr), or "" if its log is unreadable."""
        if not self._log.closed:
            self._log.flush()
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""
