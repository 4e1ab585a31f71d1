"""The harness of tests/integration/test_fault_matrix.py: a real-time `brooks up` with a tape
of what r0's topics carried, and the judgements the fault tests share.

Every outcome is judged by tick numbers (Truth.tick, Command.tick), never by how long something
took on the wall clock; waits are only generous timeouts. The bounds, from the PeopleBot model
and the protocol:

- a stop command or a stale command ramps the robot down at trans_decel 0.6 m/s^2 from at most
  max_vel 0.75 m/s (12.5 ticks) and rot_decel 1.74 rad/s^2 from at most 1.74 rad/s (10 ticks):
  13 ticks, plus one because Truth.v is the mean over the tick just stepped: ``RAMP_TICKS`` 14;
- the simulator's watchdog stops a robot whose newest command is 0.5 s old: ``WATCHDOG_TICKS`` 5;
- ``SLACK_TICKS`` 3: ticks that may already be answered when a signal lands (the test sees a
  tick's truth a moment after the behaviours see its sonar), and a command that reaches the
  simulator just after its step counts one step later.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
import uuid
from pathlib import Path

from conftest import operator_bus

from brooks import bus
from brooks.messages import (
    ArbiterStatus,
    Command,
    MapSnapshot,
    Pose,
    SupervisorReply,
    SupervisorRequest,
    Truth,
)
from brooks.procs import free_port, proc_state
from brooks.robots import PEOPLEBOT

DT = 0.1  # s, the control period
STOP_S = 3.0  # s a SIGSTOPped service stays stopped: past the 2 s lease, so its session drops
STOP_TICKS = round(STOP_S / DT)
WATCHDOG_TICKS = 5
RAMP_TICKS = (
    math.ceil(
        max(
            PEOPLEBOT.max_vel / PEOPLEBOT.trans_decel,
            PEOPLEBOT.max_rot_vel / PEOPLEBOT.rot_decel,
        )
        / DT
    )
    + 1
)
SLACK_TICKS = 3
REQUIRED_STOP_TICKS = 1 + RAMP_TICKS + 2
"""From the first stop command (tick k) to Truth v = w = 0: applied at the step from k, the ramp,
and 2 ticks of margin: 17."""
WATCHDOG_STOP_TICKS = WATCHDOG_TICKS + REQUIRED_STOP_TICKS
"""From the newest command (tick c) to Truth v = w = 0 with no command after it: 22."""
RESTART_TICKS = 5
"""A restarted simulator's first tick to the first command of its new epoch (the protocol says
one tick; 5 leaves room for the services' subscriptions to see the new process's first sonar)."""
RESUME_TICKS = 5
"""A simulator SIGSTOPped for 3 s: its last tick seen before to its first seen after SIGCONT.
The tick in flight when the stop landed, and any sent before its lapsed session is back, are
lost on the bus (1 in every run measured); a simulator that ran on would skip 30."""
MAP_SLACK = 200
"""Map points a mapper restart may lose: its last unsaved batches (a batch is 5 ticks of at most
16 echoes each)."""
STILL = 1e-6  # m/s, rad/s: Truth v and w below this are a robot at rest
SERVICES = ("sim", "mapper", "avoid", "follow", "wander", "arbiter", "viewer")
BEHAVIOURS = ("avoid", "follow", "wander")


class Tape:
    """Every r0 Truth, Command, ArbiterStatus and Pose the test session received, with the
    monotonic time it arrived, so a window can be cut by arrival and by tick."""

    KINDS = {"truth": Truth, "cmd": Command, "status": ArbiterStatus, "pose": Pose}

    def __init__(self):
        self.lock = threading.Lock()
        self.items: dict[str, list] = {k: [] for k in self.KINDS}

    def sink(self, kind: str) -> bus.Inbox:
        def on(_key, msg):
            with self.lock:
                self.items[kind].append((time.monotonic(), msg))

        return bus.Inbox(self.KINDS[kind], name=f"tape.{kind}", on_message=on)

    def get(self, kind: str, since: float = 0.0, lo: int = 0, hi: float = math.inf) -> list:
        """Messages of ``kind`` that arrived after ``since`` with lo <= tick <= hi, tick order."""
        with self.lock:
            out = [m for at, m in self.items[kind] if at >= since and lo <= m.tick <= hi]
        return sorted(out, key=lambda m: m.tick)

    def newest(self, kind: str, since: float = 0.0):
        with self.lock:
            got = [m for at, m in self.items[kind] if at >= since]
        return got[-1] if got else None


class FaultStack:
    """`brooks up` in real time on a free port and a private namespace, plus the test's tape."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.port, self.viewer_port = free_port(), free_port()
        self.ns = f"fm{uuid.uuid4().hex[:8]}"
        self.log_dir = tmp / "logs"
        self.log = open(tmp / "up.log", "wb")
        argv = ["up", "--port", str(self.port), "--namespace", self.ns, "--seed", "1"]
        argv += ["--viewer-port", str(self.viewer_port), "--log-dir", str(self.log_dir)]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "brooks", *argv],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        self.bus_cfg = operator_bus(self.port, self.ns)
        self.keys = self.bus_cfg.keys
        self.session = bus.open_session(self.bus_cfg)
        self.tape = Tape()
        keys = self.keys
        self.subs = [
            self.session.declare_subscriber(key, self.tape.sink(kind))
            for kind, key in (
                ("truth", keys.truth("r0")),
                ("cmd", keys.cmd("r0")),
                ("status", keys.arbiter_status("r0")),
                ("pose", keys.map_pose("r0")),
            )
        ]
        self.deferred: list[str] = []  # failed side checks, asserted at the end of a test
        self.broken = False  # set when the stack did not come back healthy after a fault

    # --- looking -------------------------------------------------------------------------------
    def table(self) -> dict:
        try:
            replies = bus.request(
                self.session,
                self.keys.supervisor(),
                SupervisorRequest(op="list"),
                SupervisorReply,
                timeout=3,
            )
        except Exception:  # the router is away (supervisor faults)
            return {}
        return {s.name: s for s in replies[0].services} if replies else {}

    def ps(self) -> str:
        out = subprocess.run(
            [sys.executable, "-m", "brooks", "ps", *self.bus_cfg.to_args()],
            capture_output=True,
            text=True,
            timeout=60,
        )
        return out.stdout + out.stderr

    def tick(self) -> int:
        """The newest simulator tick the test has seen (-1: none yet)."""
        last = self.tape.newest("truth")
        return last.tick if last else -1

    def wait_tick(self, k: int, timeout: float = 60.0) -> None:
        if not wait_until(lambda: self.tick() >= k, timeout):
            raise AssertionError(
                f"no tick {k} within {timeout:.0f} s (at {self.tick()})\n{self.logs()}"
            )

    def map_points(self) -> int | None:
        replies = bus.request(
            self.session, self.keys.map_snapshot("r0"), None, MapSnapshot, timeout=5
        )
        return len(replies[0].xy) // 2 if replies else None

    def viewer_answers(self) -> bool:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.viewer_port}/", timeout=2) as r:
                return r.status == 200
        except OSError:
            return False

    def logs(self, names=("up", *SERVICES), tail: int = 1500) -> str:
        out = []
        for name in names:
            path = self.tmp / "up.log" if name == "up" else self.log_dir / f"{name}.log"
            try:
                out.append(f"--- {name} ---\n{path.read_text(errors='replace')[-tail:]}")
            except OSError:
                pass
        return "\n".join(out)

    # --- acting --------------------------------------------------------------------------------
    def signal(self, name: str, sig: int) -> tuple[int, float]:
        """Send ``sig`` to service ``name`` (or to `brooks up` itself: "supervisor"); returns
        the newest tick seen and the monotonic time just before the signal."""
        pid = self.proc.pid if name == "supervisor" else self.table()[name].pid
        assert pid > 0, f"{name} has no pid"
        k, at = self.tick(), time.monotonic()
        os.kill(pid, sig)
        return k, at

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
        self.session.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.log.close()


# --- judging ---------------------------------------------------------------------------------
def healthy(s: FaultStack, timeout: float = 60.0, turning: bool = False) -> int:
    """Wait until every service runs, the last 10 statuses have every behaviour answering and
    none missing, and the robot moved (``turning``: turned at over 0.2 rad/s) in each of the
    last 3 ticks, so a fault lands on a moving robot; return the newest tick."""
    assert not s.broken, "the stack did not recover from an earlier fault (see that test)"
    assert s.proc.poll() is None, f"brooks up exited with {s.proc.returncode}\n{s.logs()}"
    since = time.monotonic()
    s.deferred.clear()

    def ok():
        table = s.table()
        if set(SERVICES) - set(table) or any(i.state != "running" for i in table.values()):
            return False
        status = s.tape.get("status", since)[-10:]
        if len(status) < 10:
            return False
        for st in status:
            answered = {b.name for b in st.behaviours if b.answered}
            if st.missing or set(BEHAVIOURS) - answered:
                return False
        truth = s.tape.get("truth", since)[-3:]
        if turning:
            return len(truth) == 3 and all(abs(t.w) > 0.2 for t in truth)
        return len(truth) == 3 and all(is_moving(t) for t in truth)

    if turning:  # wander turns after each 0.5-1.5 m leg at 0.05 m/s: up to 30 s apart
        timeout = max(timeout, 90.0)
    if not wait_until(ok, timeout):
        s.broken = True  # the later faults fail at once instead of waiting here each
        table = {n: (r.state, r.restarts) for n, r in s.table().items()}
        last = s.tape.newest("status")
        raise AssertionError(
            f"no healthy, moving stack within {timeout:.0f} s: table {table}, last status "
            f"{last}, last truth {s.tape.newest('truth')}\n{s.logs()}"
        )
    return s.tick()


def is_moving(t: Truth) -> bool:
    return abs(t.v) > 0.005 or abs(t.w) > 0.005


def is_stop(c: Command) -> bool:
    return c.v == 0.0 and not c.rot_vel and not c.heading


def assert_no_collision(s: FaultStack, since: float) -> None:
    truth = s.tape.get("truth", since)
    hits = [t.tick for t in truth if t.collided]
    assert not hits, f"collision ticks {hits[:10]}"


def assert_ramp_down(truth: list[Truth], k0: int, v0: float, w0: float, k_rest: int) -> int:
    """From tick ``k0`` on the robot slows at least as fast as the model's deceleration from
    (v0, w0), and is at rest from ``k_rest``; returns the first tick from which it stayed at
    rest (-1: never, within ``truth``)."""
    m = PEOPLEBOT
    rest = -1
    for t in truth:
        if t.tick < k0:
            continue
        n = max(0, t.tick - k0 - 2)  # the command may land one step late
        v_cap = max(0.0, abs(v0) - m.trans_decel * DT * n) + 1e-3
        w_cap = max(0.0, abs(w0) - m.rot_decel * DT * n) + 1e-3
        assert abs(t.v) <= v_cap and abs(t.w) <= w_cap, (
            f"tick {t.tick}: v {t.v:.3f} w {t.w:.3f} above the ramp from tick {k0} "
            f"(caps {v_cap:.3f}, {w_cap:.3f})"
        )
        if t.tick >= k_rest:
            assert abs(t.v) < STILL and abs(t.w) < STILL, f"tick {t.tick}: still moving: {t}"
        still = abs(t.v) < STILL and abs(t.w) < STILL
        rest = (t.tick if rest < 0 else rest) if still else -1
    return rest


def speeds_at(truth: list[Truth], k: int) -> tuple[float, float]:
    """The largest |v|, |w| over ticks k - 2 .. k + 2: the speed a ramp from ``k`` starts from
    (the robot may still speed up for the 2 ticks the envelope leaves it)."""
    near = [t for t in truth if k - 2 <= t.tick <= k + 2] or truth[:1]
    return max(abs(t.v) for t in near), max(abs(t.w) for t in near)


def assert_every_tick_commanded(s: FaultStack, since: float, lo: int, hi: int) -> None:
    """Every tick lo..hi has a command that arrived after ``since`` (waits for tick hi + 2,
    so the last command is in)."""
    s.wait_tick(hi + 2)
    ticks = {c.tick for c in s.tape.get("cmd", since, lo, hi)}
    lacking = sorted(set(range(lo, hi + 1)) - ticks)
    assert not lacking, f"ticks {lo}-{hi} without a command: {lacking[:20]} ({len(lacking)})"


def pause(s: FaultStack, name: str, at_tick: int, cli: bool = False) -> tuple[int, float]:
    """While ``name`` is SIGSTOPped: the supervisor must show it `stalled` (D: the /proc
    state; ``cli``: in `brooks ps` too), noted in ``s.deferred`` so the rest of the test still
    runs; wait STOP_TICKS sim ticks, then SIGCONT. Returns (tick, time) at SIGCONT."""
    seen = wait_until(lambda: getattr(s.table().get(name), "state", "") == "stalled", STOP_S - 1)
    if not seen:
        s.deferred.append(f"the supervisor's table did not show {name} stalled: {s.table()[name]}")
    elif cli:
        rows = [r.split() for r in s.ps().splitlines()]
        if [name, "stalled"] not in [r[:1] + r[4:5] for r in rows]:
            s.deferred.append(f"`brooks ps` did not show {name} stalled: {rows}")
    s.wait_tick(at_tick + STOP_TICKS)
    return s.signal(name, signal.SIGCONT)


def wait_until(predicate, timeout: float) -> bool:
    """Like wait_for, but False on timeout instead of failing."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def check_deferred(s: FaultStack) -> None:
    notes, s.deferred = s.deferred, []
    assert not notes, "; ".join(notes)


def restarted(s: FaultStack, name: str, restarts: int, old_pid: int) -> None:
    """The supervisor restarted ``name``: restarts + 1, a new pid, running."""

    def done():
        row = s.table().get(name)
        return row and row.restarts == restarts + 1 and row.state == "running" and row.pid

    if not wait_until(done, 30):
        raise AssertionError(f"{name} not restarted: {s.table().get(name)}\n{s.logs(('up', name))}")
    assert s.table()[name].pid != old_pid


def process_of(ns: str) -> list[int]:
    """Pids of processes whose command line names namespace ``ns``."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                cmdline = Path(f"/proc/{entry}/cmdline").read_bytes()
            except OSError:
                continue
            if ns.encode() in cmdline.split(b"\0") and proc_state(int(entry)) not in ("Z", ""):
                out.append(int(entry))
    return out
