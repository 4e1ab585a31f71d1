"""The real router dies and comes back: zenohd (locked) on one host, ``brooks up --connect``
with every service in real time. zenohd is SIGKILLed mid-run and started again on the same
port 5 s later. While it is gone no command reaches the simulator, whose watchdog stops the
robot (judged by the simulator's own log, which keeps ticking with no router); afterwards
every session finds the router again by itself: the robot is commanded again and drives on,
and no service was restarted (same pids, RESTARTS 0).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
from conftest import CREDENTIALS, wait_for
from test_fault_matrix import watchdog_log

from brooks import bus
from brooks.messages import Command, MapSnapshot, Truth
from brooks.procs import free_port
from tests.integration.zenohd_proc import Zenohd, zenohd_binary

DT = 0.1
"""s, the control period."""
GONE_S = 5.0
"""s between zenohd's SIGKILL and its new start."""
WATCHDOG_TICKS = 5
"""The simulator's command watchdog: 0.5 s of no command stops a robot."""
SLACK_TICKS = 3
"""Ticks of scheduling slack between the test's view of a tick and the simulator's."""
STILL = 1e-6
"""m/s, rad/s: Truth v and w below this are a robot at rest."""
SERVICES = ("sim", "mapper", "avoid", "follow", "wander", "arbiter", "viewer")


def held_and_released(s: ConnectedStack, after: int) -> tuple[list[int], list[int]] | None:
    """The ticks after ``after`` at which the simulator's log says its watchdog stopped r0 and
    commands moved it again (``watchdog_log``), once it says both (None before)."""
    held, released = watchdog_log(s.log("sim"), after)
    return (held, released) if held and released else None


class Tape:
    """r0's truth and commands as the test's operator session received them (arrival time)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items: dict[str, list] = {"truth": [], "cmd": []}

    def sink(self, kind: str, cls) -> bus.Inbox:
        """The subscriber handler that records ``kind``."""

        def on(_key, msg):
            with self.lock:
                self.items[kind].append((time.monotonic(), msg))

        return bus.Inbox(cls, name=f"tape.{kind}", on_message=on)

    def since(self, kind: str, at: float) -> list:
        """Messages of ``kind`` that arrived after monotonic ``at``."""
        with self.lock:
            return [m for t, m in self.items[kind] if t >= at]

    def newest(self, kind: str):
        """The last message of ``kind`` (None before the first)."""
        with self.lock:
            return self.items[kind][-1][1] if self.items[kind] else None


class ConnectedStack:
    """zenohd on a free loopback port, ``brooks up --connect`` to it, the operator's tape."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.port, self.viewer_port = free_port(), free_port()
        self.ns = f"rr{uuid.uuid4().hex[:8]}"
        self.creds = str(CREDENTIALS)
        self.log_dir, self.up_log = tmp / "logs", tmp / "up.log"
        self.zenohd = self.proc = self.session = None
        self.subs: list = []
        try:
            self._start()
        except BaseException:
            self.close()  # what did start is stopped: nothing outlives a failed start
            raise

    def _start(self) -> None:
        """zenohd, ``brooks up --connect``, the operator session and its tape."""
        tmp = self.tmp
        (tmp / "zenohd").mkdir()
        self.zenohd = Zenohd(tmp / "zenohd", self.port, self.ns, self.creds)
        self.endpoint = self.zenohd.endpoint
        argv = [sys.executable, "-m", "brooks", "up", "--connect", self.endpoint]
        argv += ["--namespace", self.ns, "--credentials", self.creds, "--seed", "1"]
        argv += ["--viewer-port", str(self.viewer_port), "--log-dir", str(self.log_dir)]
        with open(self.up_log, "wb") as out:
            self.proc = subprocess.Popen(
                argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
            )
        self.bus = bus.BusConfig(
            connect=[self.endpoint], namespace=self.ns, credentials=self.creds, role="operator"
        )
        self.session = bus.open_session(self.bus)
        self.tape = Tape()
        keys = self.bus.keys
        self.subs = [
            self.session.declare_subscriber(keys.truth("r0"), self.tape.sink("truth", Truth)),
            self.session.declare_subscriber(keys.cmd("r0"), self.tape.sink("cmd", Command)),
        ]

    def table(self) -> dict[str, dict[str, str]]:
        """``brooks ps`` as name -> column title -> value."""
        argv = [sys.executable, "-m", "brooks", "ps", "--connect", self.endpoint]
        argv += ["--credentials", self.creds, "--namespace", self.ns]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr + out.stdout
        lines = out.stdout.strip().splitlines()
        titles = lines[0].split()
        rows = [dict(zip(titles, line.split(), strict=True)) for line in lines[1:]]
        return {r["NAME"]: r for r in rows}

    def log(self, name: str, tail: int = 20000) -> str:
        """The end of a service's log (``up``: the supervisor's output, ``zenohd``)."""
        if name == "zenohd":
            return self.zenohd.log(tail)
        path = self.up_log if name == "up" else self.log_dir / f"{name}.log"
        try:
            return path.read_text(errors="replace")[-tail:]
        except OSError:
            return ""

    def logs(self) -> str:
        """Every log's end, for a failure message."""
        names = ("up", "zenohd", *SERVICES)
        return "\n".join(f"--- {n} ---\n{self.log(n, 2500)}" for n in names)

    def close(self) -> None:
        """SIGINT ``brooks up`` (it stops its children), then stop zenohd."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        for s in self.subs:
            s.undeclare()
        if self.session is not None:
            self.session.close()
        if self.zenohd is not None:
            self.zenohd.close()


def all_running(s: ConnectedStack) -> dict[str, dict[str, str]] | None:
    """The table once every service runs (None before)."""
    table = s.table()
    ok = set(table) == set(SERVICES) and all(r["STATE"] == "running" for r in table.values())
    return table if ok else None


def tokens_back(s: ConnectedStack, want: set[str]) -> set[str] | None:
    """Every ``<ns>/alive/*`` name live now, once it includes ``want`` (None before)."""
    names = bus.alive_names(s.session, s.bus.keys.alive_all(), timeout=1.0)
    return names if want <= names else None


@pytest.mark.timeout(240)
def test_zenohd_killed_and_restarted_every_session_reconnects(tmp_path):
    """SIGKILL zenohd, start it 5 s later: the watchdog stopped r0 within its 0.5 s, commands
    came back only after the router did, and the same processes carry on."""
    zenohd_binary()
    s = ConnectedStack(tmp_path)
    try:
        wait_for(lambda: len(s.tape.since("cmd", 0)) > 30, 60, 0.1, f"commands\n{s.logs()}")
        before = wait_for(lambda: all_running(s), 30, 0.5, f"every service running\n{s.logs()}")
        last = s.tape.newest("truth").tick
        s.zenohd.kill()
        killed = time.monotonic()
        time.sleep(GONE_S)
        s.zenohd.start()
        back = time.monotonic()
        print(f"zenohd killed after truth tick {last}, started again {back - killed:.1f} s later")
        cmds = wait_for(
            lambda: s.tape.since("cmd", back), 60, 0.1, f"commands after the restart\n{s.logs()}"
        )
        first = cmds[0].tick
        print(f"first command after the restart: tick {first}, {time.monotonic() - back:.1f} s")
        held, released = wait_for(
            lambda: held_and_released(s, last),
            30,
            0.2,
            f"the simulator logging the watchdog's hold and release\n{s.logs()}",
        )
        assert held[0] <= last + WATCHDOG_TICKS + SLACK_TICKS, (
            f"the watchdog did not stop r0 within {WATCHDOG_TICKS} ticks of tick {last}: "
            f"held at {held}\n{s.log('sim')}"
        )
        assert released[0] >= last + GONE_S / DT - SLACK_TICKS, (
            f"r0 under command again at tick {released[0]}, while the router was gone "
            f"(ticks {last}-{last + round(GONE_S / DT)})\n{s.log('sim')}"
        )
        print(f"watchdog held r0 from tick {held[0]}, under command again from {released[0]}")
        s_tick = first + 20  # the robot drives on: commands keep coming, more than a burst
        wait_for(lambda: s.tape.newest("cmd").tick >= s_tick, 30, 0.1, f"tick {s_tick} commanded")
        moving = [t for t in s.tape.since("truth", back) if abs(t.v) > STILL or abs(t.w) > STILL]
        assert moving, "the robot stood still through every tick after the restart"
        tokens = {"sim", "viewer", "arbiter.r0", "mapper.r0", "avoid.r0", "follow.r0", "wander.r0"}
        alive = wait_for(lambda: tokens_back(s, tokens), 30, 0.5, f"every token back\n{s.logs()}")
        assert any(n.startswith("supervisor.") for n in alive), alive
        snap = wait_for(
            lambda: bus.request(s.session, s.bus.keys.map_snapshot("r0"), None, MapSnapshot),
            30,
            0.5,
            f"the mapper answering a snapshot request\n{s.logs()}",
        )
        assert snap[0].tick > last, f"map at tick {snap[0].tick}, router gone at {last}"
        after = wait_for(lambda: all_running(s), 30, 0.5, f"every service running\n{s.logs()}")
        pids = {n: (r["PID"], r["RESTARTS"]) for n, r in after.items()}
        assert pids == {n: (r["PID"], "0") for n, r in before.items()}, (before, after)
    except BaseException:
        print(s.logs())
        raise
    finally:
        s.close()
