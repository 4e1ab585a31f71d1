"""Authentication and access control on the real bus: zenohd locked by ``brooks router-config``
and a ``brooks up --connect`` stack with the per-run credentials (tests/conftest.py).

- a client without credentials, or with a wrong password, cannot connect at all;
- a behaviour (logged in as itself) cannot speak for another: a ghost's token and desires
  under another behaviour's name reach no one;
- a client logged in as a behaviour cannot command the robot or forge its sonar: hostile
  Commands (v=0.7, 40 Hz) and fake Sonar while the arbiter runs reach no one (the operator's
  tape sees none, the simulator's ``ignored`` counter does not move). The same attack against
  an ``--insecure`` stack lands (the tape sees it, the counter moves), so the check can fail;
- a viewer cannot kill a service or pause the simulator (no reply, avoid keeps running); the
  operator can kill it with ``brooks kill``;
- the lock-step stack locked (embedded router) runs the same trace as ``--insecure``: r0's
  Truth (x, y, theta) for ticks 0-150, seed 3, exactly; a viewer cannot declare a ghost
  behaviour's liveliness token (the open stack's arbiter lists it, the locked one's never).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
from conftest import CREDENTIALS, wait_for

from brooks import bus
from brooks.launch.ready import sim_control
from brooks.messages import (
    ArbiterStatus,
    Channel,
    Command,
    Desire,
    Reply,
    SimControl,
    Sonar,
    SupervisorReply,
    SupervisorRequest,
)
from brooks.messages.sensors import Truth
from brooks.procs import free_port
from tests.integration.zenohd_proc import Zenohd

TRACE_TICKS = 150
"""Lock-step ticks whose ground truth must match, locked and open."""
ATTACK_S = 3.0
"""s of hostile commands and sonar (40 Hz)."""
FAKE_RANGE = 0.123
"""m: every range of a forged Sonar, which the simulator never publishes for all 16 at once."""
GHOST = "r9"
"""A robot the stack does not run: the simulator counts a command for it as ``ignored``."""


class Stack:
    """``brooks up ARGS`` in a subprocess (logs in ``tmp``) and the test's tape on its router:
    r0's Commands (source, tick), Sonar ranges, and Truth by tick (of the first epoch seen)."""

    def __init__(self, tmp: Path, port: int, ns: str, args: list[str], tape: str | None):
        self.tmp, self.port, self.ns = tmp, port, ns
        tmp.mkdir(parents=True, exist_ok=True)
        self.log_path = tmp / "up.log"
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "brooks", "up", "--namespace", ns, "--no-viewer"]
                + ["--log-dir", str(tmp / "logs"), *args],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
        self.bus = bus.client_bus(port, ns, tape, "operator" if tape else "")
        self.bus.connect_timeout = 60.0  # a refused login fails the test, never hangs it
        self.keys = self.bus.keys
        self.lock = threading.Lock()
        self.cmds: list[tuple[str, int]] = []  # (source, tick)
        self.fake_sonar = 0
        self.sonar = 0
        self.truth: dict[int, tuple[float, float, float]] = {}
        self.rows: dict[str, int] = {}  # behaviour name -> first tick its status row was seen
        self.tick = self.epoch = 0
        self.first_epoch: int | None = None
        self.session = bus.open_session(self.bus)
        handlers = (
            (self.keys.cmd("r0"), Command, self._on_cmd),
            (self.keys.sonar("r0"), Sonar, self._on_sonar),
            (self.keys.truth("r0"), Truth, self._on_truth),
            (self.keys.arbiter_status("r0"), ArbiterStatus, self._on_status),
        )
        self.subs = [
            self.session.declare_subscriber(key, bus.Inbox(cls, on_message=fn))
            for key, cls, fn in handlers
        ]

    def _on_cmd(self, _key, msg: Command) -> None:
        with self.lock:
            self.cmds.append((msg.source, msg.tick))

    def _on_sonar(self, _key, msg: Sonar) -> None:
        with self.lock:
            self.sonar += 1
            self.fake_sonar += all(r == FAKE_RANGE for r in msg.ranges)

    def _on_truth(self, _key, msg: Truth) -> None:
        with self.lock:
            if self.first_epoch is None:
                self.first_epoch = msg.epoch
            self.tick, self.epoch = max(self.tick, msg.tick), msg.epoch
            if msg.epoch == self.first_epoch and msg.tick <= TRACE_TICKS:
                self.truth[msg.tick] = (msg.x, msg.y, msg.theta)

    def _on_status(self, _key, msg: ArbiterStatus) -> None:
        with self.lock:
            for row in msg.behaviours:
                self.rows.setdefault(row.name, msg.tick)

    def sources(self) -> dict[str, int]:
        """How many Commands the tape saw, per source."""
        with self.lock:
            out: dict[str, int] = {}
            for source, _ in self.cmds:
                out[source] = out.get(source, 0) + 1
            return out

    def counters(self) -> dict[str, int]:
        """The simulator's status counters (``brooks`` sim control ``status``, as operator)."""
        reply = None
        for _ in range(10):
            reply = sim_control(self.session, self.keys, "status", timeout=3.0)
            if reply is not None:
                break
        assert reply is not None and reply.ok, f"no sim status\n{self.log()}"
        pairs = (item.partition("=") for item in reply.message.split())
        return {k: int(v) for k, _, v in pairs if v.isdigit()}

    def wait_running(self, commands: int = 5, timeout: float = 90.0) -> None:
        """Until the tape has seen ``commands`` of the arbiter's Commands."""
        wait_for(
            lambda: self.sources().get("arbiter", 0) >= commands or self.proc.poll() is not None,
            timeout,
            what="the arbiter's commands",
        )
        assert self.proc.poll() is None, f"brooks up exited {self.proc.returncode}\n{self.log()}"

    def ctl(self, *args: str, credentials: str = str(CREDENTIALS)) -> subprocess.CompletedProcess:
        """``brooks ARGS`` against this stack's router (operator, ``credentials``)."""
        return subprocess.run(
            [sys.executable, "-m", "brooks", *args, "--namespace", self.ns]
            + ["--connect", f"tcp/127.0.0.1:{self.port}", "--credentials", credentials],
            capture_output=True,
            text=True,
            timeout=60,
        )

    def running(self, name: str) -> bool:
        """Does ``brooks ps`` list ``name`` as running?"""
        out = self.ctl("ps")
        assert out.returncode == 0, out.stderr
        rows = {r.split()[0]: r.split() for r in out.stdout.strip().splitlines()[1:]}
        return name in rows and "running" in rows[name]

    def log(self) -> str:
        """The end of brooks up's log."""
        return self.log_path.read_text(errors="replace")[-4000:]

    def close(self) -> None:
        """Stop the tape and the stack (SIGINT, then SIGKILL)."""
        for s in self.subs:
            s.undeclare()
        self.session.close()
        if self.proc.poll() is None:
            self.proc.send_signal(2)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


def attack(config: bus.BusConfig, stack: Stack, seconds: float = ATTACK_S) -> int:
    """From a session of ``config``: 40 Hz Commands straight ahead at 0.7 m/s for r0 (this
    tick, this epoch), one for the ghost robot each time, and a forged Sonar. Returns the
    number of rounds sent."""
    keys = config.keys
    rounds = 0
    with bus.open_session(config) as session:
        cmd, ghost = bus.publisher(session, keys.cmd("r0")), bus.publisher(session, keys.cmd(GHOST))
        sonar = bus.publisher(session, keys.sonar("r0"))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            tick, epoch = stack.tick, stack.epoch
            evil = Command(robot="r0", tick=tick, t=tick * 0.1, v=0.7, source="evil", epoch=epoch)
            bus.put(cmd, evil)
            bus.put(ghost, Command(robot=GHOST, tick=tick, t=tick * 0.1, v=0.7, source="evil"))
            ranges = [FAKE_RANGE] * 16
            bus.put(sonar, Sonar(robot="r0", tick=tick, t=tick * 0.1, ranges=ranges, max_range=5.0))
            rounds += 1
            time.sleep(0.025)
        time.sleep(0.5)  # the last ones have arrived wherever they could
    return rounds


def refused(config: bus.BusConfig) -> str:
    """Try to open a session (2 s); the error text, or fail the test if it opened."""
    config.connect_timeout = 2.0
    try:
        session = bus.open_session(config)
    except Exception as exc:  # zenoh.ZError
        return str(exc)
    session.close()
    raise AssertionError("the router let the session in")


# --- the stacks: a lock-step pair (open, locked) starts first, then the locked one on zenohd ---
@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """Two ``brooks up --mode lockstep --seed 3`` on embedded routers: ``--insecure`` and
    locked (the per-run credentials). Started, not waited for."""
    stacks = []
    try:
        for name, extra in (
            ("open", ["--insecure"]),
            ("shut", ["--credentials", str(CREDENTIALS)]),
        ):
            tmp = tmp_path_factory.mktemp(f"lockstep-{name}")
            port, ns = free_port(), f"t{uuid.uuid4().hex[:8]}"
            args = ["--port", str(port), "--mode", "lockstep", "--seed", "3", "--no-mapper"]
            tape = None if name == "open" else str(CREDENTIALS)
            stacks.append(Stack(tmp, port, ns, [*args, *extra], tape))
        yield stacks
    finally:
        for s in stacks:
            s.close()


@pytest.fixture(scope="module")
def locked(pair, tmp_path_factory):
    """zenohd locked for its namespace and a real-time ``brooks up --connect`` stack on it."""
    tmp = tmp_path_factory.mktemp("locked")
    port, ns = free_port(), f"t{uuid.uuid4().hex[:8]}"
    router = Zenohd(tmp, port, ns, str(CREDENTIALS))
    endpoint = f"tcp/127.0.0.1:{port}"
    args = ["--connect", endpoint, "--credentials", str(CREDENTIALS), "--seed", "1"]
    stack = None
    try:
        stack = Stack(tmp, port, ns, args, str(CREDENTIALS))
        yield stack
    finally:
        if stack is not None:
            stack.close()
        router.close()


def test_lockstep_trace_is_the_same_locked_and_open_and_no_ghost_token(pair, locked):
    for s in pair:
        wait_for(lambda s=s: len(s.truth) > TRACE_TICKS or s.proc.poll() is not None, 120)
        assert s.proc.poll() is None, s.log()
    open_, shut = pair
    ticks = list(range(TRACE_TICKS + 1))
    assert [t for t in ticks if t not in open_.truth or t not in shut.truth] == []
    assert [open_.truth[t] for t in ticks] == [shut.truth[t] for t in ticks]
    moved = open_.truth[TRACE_TICKS][:2] != open_.truth[0][:2]
    assert moved, "the robot did not move: the trace proves nothing"
    # a viewer's stray behaviour token (a ghost the lock-step arbiter would wait for, 1 s a
    # tick) is refused by the locked router; on the open one the arbiter lists the ghost
    configs = (
        bus.client_bus(open_.port, open_.ns),
        bus.client_bus(shut.port, shut.ns, str(CREDENTIALS), "viewer"),
    )
    sessions = [bus.open_session(c) for c in configs]
    try:
        tokens = [  # noqa: F841 (held until the sessions close)
            sess.liveliness().declare_token(s.keys.alive_behaviour("r0", "ghost"))
            for sess, s in zip(sessions, pair, strict=True)
        ]
        tick = shut.tick
        wait_for(lambda: "ghost" in open_.rows, 30, what="the open arbiter to list the ghost")
        wait_for(lambda: shut.tick >= tick + 30, 30, what="30 locked ticks beside the ghost")
        assert "ghost" not in shut.rows, shut.rows
    finally:
        for sess in sessions:
            sess.close()
    for s in pair:
        reply = sim_control(s.session, s.keys, "pause")  # spare the CPU for the other tests
        assert reply is not None and reply.ok, reply


def test_no_credentials_or_a_wrong_password_cannot_connect(locked, tmp_path):
    locked.wait_running()
    assert "Unable to connect" in refused(bus.client_bus(locked.port, locked.ns))
    wrong = tmp_path / "wrong"
    wrong.mkdir(mode=0o700)
    user, password = bus.auth.secret(CREDENTIALS, "operator")
    (wrong / "operator.secret").write_text(f"{user}:{password}x\n")
    os.chmod(wrong / "operator.secret", 0o600)
    assert "Unable to connect" in refused(
        bus.client_bus(locked.port, locked.ns, str(wrong), "operator")
    )
    out = locked.ctl("kill", "avoid", credentials=str(wrong))  # nor brooks kill with it
    assert out.returncode == 1, out.stdout + out.stderr
    assert locked.running("avoid")


def test_behaviour_cannot_command_or_forge_sonar(locked):
    locked.wait_running()
    before, seen_before = locked.counters(), locked.sources()
    sonar_before = locked.sonar
    rounds = attack(bus.client_bus(locked.port, locked.ns, str(CREDENTIALS), "behaviour"), locked)
    after, seen = locked.counters(), locked.sources()
    assert rounds >= 40
    assert "evil" not in seen, seen
    assert locked.fake_sonar == 0
    assert seen.get("arbiter", 0) - seen_before.get("arbiter", 0) >= 15  # the tape was live
    assert locked.sonar - sonar_before >= 15
    assert after["ignored"] == before["ignored"], (before, after)
    assert after["tick"] > before["tick"] and after["rejected"] == before["rejected"]


def test_a_behaviour_cannot_speak_for_another(locked):
    """Logged in as follow: a ghost behaviour's token and its desire at priority 100 (the
    arbiter would obey it: 0.7 m/s), and desires forged under avoid's name, reach no one."""
    locked.wait_running()
    forged: list[str] = []
    sub = locked.session.declare_subscriber(
        locked.keys.desires("r0"),
        bus.Inbox(Desire, on_message=lambda k, d: forged.append(k) if d.priority == 100 else None),
    )
    config = bus.client_bus(locked.port, locked.ns, str(CREDENTIALS), "behaviour.follow")
    try:
        with bus.open_session(config) as session:
            token = session.liveliness().declare_token(locked.keys.alive_behaviour("r0", "ghost"))
            pubs = [bus.publisher(session, locked.keys.desire("r0", n)) for n in ("ghost", "avoid")]
            start = locked.tick
            while locked.tick < start + 20:
                for pub, name in zip(pubs, ("ghost", "avoid"), strict=True):
                    tick, epoch = locked.tick, locked.epoch
                    evil = Desire(
                        robot="r0", name=name, tick=tick, t=tick * 0.1, priority=100,
                        state="evil", vel=Channel(0.7), epoch=epoch,
                    )  # fmt: skip
                    bus.put(pub, evil)
                time.sleep(0.025)
            token.undeclare()
    finally:
        sub.undeclare()
    assert "ghost" not in locked.rows, locked.rows
    assert forged == [], forged[:5]


def test_the_same_attack_lands_on_an_insecure_stack(pair):
    open_ = pair[0]  # paused by the trace test: the simulator still files (and counts) commands
    before = open_.counters()
    rounds = attack(bus.client_bus(open_.port, open_.ns), open_, seconds=1.5)
    after, seen = open_.counters(), open_.sources()
    assert rounds >= 20
    assert seen.get("evil", 0) >= rounds // 2, seen
    assert open_.fake_sonar >= rounds // 2
    assert after["ignored"] - before["ignored"] >= rounds // 2, (before, after)


def test_viewer_cannot_kill_or_pause_the_operator_can_kill(locked):
    locked.wait_running()
    viewer_only = locked.tmp / "viewer-only"
    viewer_only.mkdir(mode=0o700, exist_ok=True)
    shutil.copy2(CREDENTIALS / "viewer.secret", viewer_only / "viewer.secret")
    viewer = bus.client_bus(locked.port, locked.ns, str(viewer_only), "viewer")
    with bus.open_session(viewer) as session:  # the viewer may log in and read ...
        kill = SupervisorRequest(op="kill", name="avoid")
        assert bus.request(session, locked.keys.supervisor(), kill, SupervisorReply, 2.0) == []
        pause = SimControl(op="pause")
        assert bus.request(session, locked.keys.sim_control(), pause, Reply, 2.0) == []
    out = locked.ctl("kill", "avoid", credentials=str(viewer_only))  # brooks kill is operator
    assert out.returncode == 1 and "operator.secret" in out.stderr, out.stdout + out.stderr
    tick = locked.tick
    wait_for(lambda: locked.tick >= tick + 10, 10, what="ticks after the viewer's requests")
    assert locked.running("avoid")
    out = locked.ctl("kill", "avoid")
    assert out.returncode == 0, out.stdout + out.stderr
    wait_for(lambda: not locked.running("avoid"), 20, interval=0.5, what="avoid killed")
