"""The real Zenoh router, zenohd, as a test's process: built by scripts/install-zenohd.sh
(``make test`` runs it), configured by ``brooks router-config``'s ``router_config``.

``zenohd_binary()`` fails under ``CI=true`` when there is no binary (CI must build it), and
skips with the command that builds it elsewhere.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from brooks.launch.router import find_zenohd, router_config


def zenohd_binary() -> str:
    """The zenohd path; pytest.fail under CI, pytest.skip elsewhere, when it is missing."""
    path = find_zenohd()
    if path and os.access(path, os.X_OK):
        return path
    why = "no zenohd binary: run `bash scripts/install-zenohd.sh` (make test does)"
    if os.environ.get("CI") == "true":
        pytest.fail(why)
    pytest.skip(why)


def wait_port(host: str, port: int, timeout: float = 20.0, netns: str | None = None) -> None:
    """Block until something accepts TCP connections on host:port (AssertionError after
    ``timeout`` s). ``netns``: probe from inside that network namespace."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if netns:
            probe = ["ip", "netns", "exec", netns, "bash", "-c", f"echo > /dev/tcp/{host}/{port}"]
            ok = subprocess.run(probe, capture_output=True).returncode == 0
        else:
            try:
                socket.create_connection((host, port), timeout=0.5).close()
                ok = True
            except OSError:
                ok = False
        if ok:
            return
        time.sleep(0.1)
    raise AssertionError(f"nothing listens on {host}:{port} after {timeout:.0f} s")


class Zenohd:
    """One zenohd process for one stack: ``listen`` endpoints, ``namespace``'s ACL when given
    ``credentials``; its log in ``tmp/zenohd.log``; ``netns``: run inside that namespace;
    ``tls``: router_config's ``transport/link/tls`` entries (for ``tls/`` endpoints)."""

    def __init__(
        self,
        tmp: Path,
        port: int,
        namespace: str,
        credentials: str | None = None,
        host: str = "127.0.0.1",
        netns: str | None = None,
        listen: list[str] | None = None,
        tls: dict[str, str] | None = None,
    ):
        self.tmp, self.port, self.host, self.netns = Path(tmp), port, host, netns
        self.listen = listen or [f"tcp/{host}:{port}"]
        self.config = self.tmp / "zenohd.json5"
        conf = router_config(self.listen, namespace, credentials, tls)
        self.config.write_text(json.dumps(conf, indent=2))
        self.log_path = self.tmp / "zenohd.log"
        self.proc: subprocess.Popen | None = None
        self.start()

    @property
    def endpoint(self) -> str:
        """The TCP endpoint clients connect to."""
        return f"tcp/{self.host}:{self.port}"

    def start(self) -> None:
        """Start zenohd (again) and wait until it accepts connections."""
        argv = [zenohd_binary(), "-c", str(self.config)]
        if self.netns:
            argv = ["ip", "netns", "exec", self.netns, *argv]
        log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        wait_port(self.host, self.port, netns=self.netns)

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """Signal zenohd and wait for it to exit."""
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)

    def log(self, tail: int = 3000) -> str:
        """The end of zenohd's log."""
        try:
            return self.log_path.read_text(errors="replace")[-tail:]
        except OSError:
            return ""

    def close(self) -> None:
        """Stop zenohd (SIGTERM, then SIGKILL)."""
        self.kill(signal.SIGTERM)
