"""Fault matrix: SIGKILL and SIGSTOP (then SIGCONT) of every service of a real-time stack.

One `brooks up` (real time, the arena, the default avoid, follow and wander, the dashboard on a
free port) runs as a real process for the whole module; the test's own Zenoh session records r0's
truth, commands, arbiter status and mapper pose. The faults run one at a time, in file order, and
each test waits until the stack is healthy again before the next starts. Every outcome is judged
by tick numbers (Truth.tick, Command.tick), never by how long something took on the wall clock;
the waits are only generous timeouts. The bounds, from the PeopleBot model and the protocol:

- a stop command or a stale command ramps the robot down at trans_decel 0.6 m/s^2 from at most
  max_vel 0.75 m/s (12.5 ticks) and rot_decel 1.74 rad/s^2 from at most 1.74 rad/s (10 ticks):
  ``RAMP_TICKS`` = 13, plus one tick because Truth.v is the mean over the tick just stepped;
- the simulator's watchdog stops a robot whose newest command is 0.5 s old: ``WATCHDOG_TICKS`` 5;
- ``SLACK_TICKS`` 3: ticks that may already be answered when a signal lands (the test sees a
  tick's truth a moment after the behaviours see its sonar).

docs/reliability.md lists every row with its promise.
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

import pytest
from conftest import wait_for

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
MAP_SLACK = 200
"""Map points a mapper restart may lose: its last unsaved batches (5 ticks x 16 sonars each)."""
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
        self.bus = bus.client_bus(self.port, self.ns)
        self.keys = self.bus.keys
        self.session = bus.open_session(self.bus)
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
        self.collided: set[tuple[int, int]] = set()  # (epoch, tick) of every collision seen
        self.deferred: list[str] = []  # failed side checks, asserted at the end of a test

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
            [sys.executable, "-m", "brooks", "ps", *self.bus.to_args()],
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
        wait_for(lambda: self.tick() >= k, timeout, what=f"tick {k}\n{self.logs()}")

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


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    s = FaultStack(tmp_path_factory.mktemp("faults"))
    try:
        healthy(s, timeout=120)
        yield s
    finally:
        s.close()


# --- judging ---------------------------------------------------------------------------------
def healthy(s: FaultStack, timeout: float = 60.0, moving: bool = True) -> int:
    """Wait until every service runs, the last 10 statuses have every behaviour answering and
    none missing, and (``moving``) the robot moves; return the newest tick."""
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
        truth = s.tape.get("truth", since)[-20:]
        return truth and (not moving or any(abs(t.v) > 0.005 for t in truth))

    wait_for(ok, timeout, interval=0.2, what=f"a healthy, moving stack\n{s.logs()}")
    return s.tick()


def is_stop(c: Command) -> bool:
    return c.v == 0.0 and not c.rot_vel and not c.heading


def assert_no_collision(s: FaultStack, since: float) -> None:
    truth = s.tape.get("truth", since)
    hits = [t.tick for t in truth if t.collided]
    s.collided |= {(t.epoch, t.tick) for t in truth if t.collided}
    assert not hits, f"collision ticks {hits[:10]}"


def assert_ramp_down(truth: list[Truth], k0: int, v0: float, w0: float, k_rest: int) -> None:
    """From tick ``k0`` on the robot slows at least as fast as the model's deceleration from
    (v0, w0), and is at rest from ``k_rest``."""
    m = PEOPLEBOT
    for t in truth:
        if t.tick < k0:
            continue
        n = max(0, t.tick - k0 - 1)
        v_cap = max(0.0, abs(v0) - m.trans_decel * DT * n) + 1e-3
        w_cap = max(0.0, abs(w0) - m.rot_decel * DT * n) + 1e-3
        assert abs(t.v) <= v_cap and abs(t.w) <= w_cap, (
            f"tick {t.tick}: v {t.v:.3f} w {t.w:.3f} above the ramp from tick {k0} "
            f"(caps {v_cap:.3f}, {w_cap:.3f})"
        )
        if t.tick >= k_rest:
            assert abs(t.v) < STILL and abs(t.w) < STILL, f"tick {t.tick}: still moving: {t}"


def speeds_at(truth: list[Truth], k: int) -> tuple[float, float]:
    """The largest |v|, |w| over the 3 ticks up to ``k`` (the speed a ramp starts from)."""
    near = [t for t in truth if k - 2 <= t.tick <= k] or truth[:1]
    return max(abs(t.v) for t in near), max(abs(t.w) for t in near)


def assert_every_tick_commanded(s: FaultStack, since: float, lo: int, hi: int) -> None:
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

    wait_for(done, 30, interval=0.2, what=f"{name} restarted\n{s.logs(('up', name))}")
    assert s.table()[name].pid != old_pid


# --- the faults --------------------------------------------------------------------------------
@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
def test_required_avoid_lost_stops_the_robot(stack, sig):
    """avoid is required: from the tick it misses, every command is a stop and lists it missing;
    the robot is at rest REQUIRED_STOP_TICKS later; it drives again once avoid answers."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()["avoid"]
    k_sig, _ = s.signal("avoid", sig)
    if sig == signal.SIGSTOP:
        pause(s, "avoid", k_sig, cli=True)
    else:
        restarted(s, "avoid", row.restarts, row.pid)

    def back():
        return next(
            (
                st.tick
                for st in s.tape.get("status", since, k_sig + SLACK_TICKS)
                if not st.missing and any(b.name == "avoid" and b.answered for b in st.behaviours)
            ),
            None,
        )

    k_back = wait_for(back, 30, what=f"avoid answering again\n{s.logs(('avoid', 'arbiter'))}")
    s.wait_tick(k_back + 20)
    status = s.tape.get("status", since, k_sig - SLACK_TICKS, k_back - 1)
    k_miss = k_back
    for st in reversed(status):  # the run of ticks missing avoid that ends at k_back
        if "avoid" not in st.missing:
            break
        k_miss = st.tick
    assert k_miss <= k_sig + SLACK_TICKS, (
        f"avoid lost at tick {k_sig}, but the arbiter listed it missing only from {k_miss} "
        f"(status ticks {[(st.tick, st.missing) for st in status[:8]]})"
    )
    cmds = s.tape.get("cmd", since, k_miss, k_back - 1)
    moving = [(c.tick, c.v, c.rot_vel, c.heading) for c in cmds if not is_stop(c)]
    assert not moving, f"commands that move while avoid is missing: {moving[:5]}"
    assert_every_tick_commanded(s, since, k_sig - SLACK_TICKS, k_back + 20)
    truth = s.tape.get("truth", since, k_miss - 2, k_back)
    v0, w0 = speeds_at(truth, k_miss)
    assert_ramp_down(truth, k_miss, v0, w0, k_miss + REQUIRED_STOP_TICKS)
    if sig == signal.SIGSTOP:
        assert k_back - k_miss > REQUIRED_STOP_TICKS, "the stop was too short to judge"
    wait_for(
        lambda: any(not is_stop(c) for c in s.tape.get("cmd", since, k_back)),
        30,
        what="commands moving again",
    )
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
@pytest.mark.parametrize("name", ["follow", "wander"])
def test_optional_behaviour_lost_robot_drives_on(stack, name, sig):
    """follow or wander stopped or killed: every tick is still commanded, it is never listed
    missing, no collision; SIGSTOP: `stalled`, the same process answers after SIGCONT;
    SIGKILL: the supervisor restarts it (restarts + 1) and it answers again."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()[name]
    k_sig, _ = s.signal(name, sig)
    if sig == signal.SIGSTOP:
        pause(s, name, k_sig)
    else:
        restarted(s, name, row.restarts, row.pid)

    def back():
        return next(
            (
                st.tick
                for st in s.tape.get("status", since, k_sig + SLACK_TICKS + 1)
                if any(b.name == name and b.answered for b in st.behaviours)
            ),
            None,
        )

    k_back = wait_for(back, 30, what=f"{name} answering again\n{s.logs((name, 'arbiter'))}")
    s.wait_tick(k_back + 20)
    status = s.tape.get("status", since, k_sig + SLACK_TICKS, k_back - 1)
    assert status, f"no tick went without {name}: the fault did not take"
    assert not [st.tick for st in s.tape.get("status", since) if name in st.missing]
    forced = [st.tick for st in s.tape.get("status", since, k_sig, k_back + 20) if st.missing]
    assert len(forced) <= 5, f"ticks forced to a stop while {name} was away: {forced[:20]}"
    assert_every_tick_commanded(s, since, k_sig, k_back + 20)
    if sig == signal.SIGSTOP:
        assert s.table()[name].pid == row.pid and s.table()[name].restarts == row.restarts
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
def test_arbiter_lost_watchdog_stops_the_robot(stack, sig):
    """No commands: the simulator's watchdog stops the robot WATCHDOG_STOP_TICKS after the
    newest command; after SIGCONT or the restart commands flow on every tick again."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()["arbiter"]
    k_sig, at = s.signal("arbiter", sig)
    if sig == signal.SIGSTOP:
        k_cont, resumed = pause(s, "arbiter", k_sig)
    else:
        restarted(s, "arbiter", row.restarts, row.pid)
        resumed = time.monotonic()
        k_cont = s.tick()
    with s.tape.lock:  # the newest command that reached the simulator before the signal
        c = max(m.tick for t_at, m in s.tape.items["cmd"] if since <= t_at < at + 0.2)
    wait_for(
        lambda: s.tape.get("cmd", resumed, k_cont),
        30,
        what=f"commands after the arbiter came back\n{s.logs(('arbiter',))}",
    )
    k_back = s.tape.get("cmd", resumed, k_cont)[0].tick
    s.wait_tick(k_back + 20)
    assert k_cont - c > WATCHDOG_STOP_TICKS, f"outage ticks {c}-{k_cont}: too short to judge"
    truth = s.tape.get("truth", since, c, k_cont)
    v0, w0 = speeds_at(truth, c + WATCHDOG_TICKS)
    assert_ramp_down(truth, c + WATCHDOG_TICKS, v0, w0, c + WATCHDOG_STOP_TICKS)
    assert_every_tick_commanded(s, since, k_back, k_back + 20)
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
@pytest.mark.parametrize("name", ["mapper", "viewer"])
def test_passive_service_lost_robot_drives_on(stack, name, sig):
    """The mapper or the dashboard stopped or killed: control never notices (every tick
    commanded, nothing missing); it recovers (SIGCONT: the same pid; SIGKILL: restarted) and
    serves again: the mapper's poses flow and its snapshot holds the map it had (C: durable map,
    at most MAP_SLACK points lost); the dashboard answers HTTP."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()[name]
    before = s.map_points() if name == "mapper" else None
    k_sig, at = s.signal(name, sig)
    if sig == signal.SIGSTOP:
        pause(s, name, k_sig)
    else:
        restarted(s, name, row.restarts, row.pid)
    if name == "mapper":
        wait_for(lambda: s.tape.get("pose", time.monotonic() - 1.0), 30, what="poses again")
        after = wait_for(s.map_points, 30, what="a map snapshot")
        grown = 16 * (s.tick() - k_sig + 10)
        assert before - MAP_SLACK <= after <= before + grown, (
            f"map points {before} before, {after} after ({s.logs(('mapper',))})"
        )
    else:
        wait_for(s.viewer_answers, 30, what=f"the dashboard answering\n{s.logs(('viewer',))}")
    k_end = s.tick()
    s.wait_tick(k_end + 10)
    assert_every_tick_commanded(s, since, k_sig, k_end + 10)
    forced = [st.tick for st in s.tape.get("status", since, k_sig) if st.missing]
    assert len(forced) <= 5, f"ticks forced to a stop while {name} was away: {forced[:20]}"
    if sig == signal.SIGSTOP:
        assert s.table()[name].pid == row.pid
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(120)
def test_sim_sigstop_time_stands_still_then_control_resumes(stack):
    """A stopped simulator is a stopped world: after SIGCONT its next tick follows the last one
    (no burst to catch up, same epoch, the robot where it was) and is commanded within
    SLACK_TICKS ticks, every tick after it too."""
    s = stack
    healthy(s)
    since = time.monotonic()
    k_sig, _ = s.signal("sim", signal.SIGSTOP)
    before = s.tape.newest("truth")
    seen = wait_until(lambda: getattr(s.table().get("sim"), "state", "") == "stalled", STOP_S)
    if not seen:
        s.deferred.append(f"the supervisor's table did not show sim stalled: {s.table()['sim']}")
    time.sleep(max(0.0, since + STOP_S - time.monotonic()))
    stopped = s.tape.get("truth", since + 0.3)
    assert not stopped, f"ticks while the simulator was stopped: {[t.tick for t in stopped]}"
    _, resumed = s.signal("sim", signal.SIGCONT)
    wait_for(lambda: s.tape.get("truth", resumed), 30, what=f"ticks again\n{s.logs(('sim',))}")
    first = s.tape.get("truth", resumed)[0]
    assert first.epoch == before.epoch, "SIGSTOP is not a new run"
    assert before.tick < first.tick <= before.tick + 2, f"tick {before.tick} -> {first.tick}"
    assert abs(first.t - first.tick * DT) < 1e-6
    moved = math.hypot(first.x - before.x, first.y - before.y)
    assert moved <= PEOPLEBOT.max_vel * DT * (first.tick - before.tick) + 1e-6
    wait_for(lambda: s.tape.get("cmd", resumed, first.tick), 30, what="commands again")
    c = s.tape.get("cmd", resumed, first.tick)[0]
    assert c.tick <= first.tick + SLACK_TICKS, f"first command after SIGCONT at tick {c.tick}"
    s.wait_tick(c.tick + 20)
    assert_every_tick_commanded(s, resumed, c.tick, c.tick + 20)
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(120)
def test_sim_sigkill_restarts_in_a_new_epoch(stack):
    """The supervisor restarts a killed simulator; the new process is a new run (a new epoch,
    from tick 0), and its ticks are commanded, with its epoch, within RESTART_TICKS of its
    first tick and on every tick after."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()["sim"]
    old = s.tape.newest("truth").epoch
    s.signal("sim", signal.SIGKILL)
    restarted(s, "sim", row.restarts, row.pid)
    wait_for(
        lambda: [t for t in s.tape.get("truth", since) if t.epoch != old],
        30,
        what=f"ticks of a new epoch\n{s.logs(('sim',))}",
    )
    new = [t for t in s.tape.get("truth", since) if t.epoch != old]
    epoch, k0 = new[0].epoch, new[0].tick
    assert k0 <= 1, f"the restarted simulator's first tick seen is {k0}"

    def commanded():
        return [c for c in s.tape.get("cmd", since, k0) if c.epoch == epoch]

    wait_for(commanded, 30, what=f"commands of epoch {epoch}\n{s.logs(('arbiter', 'avoid'))}")
    c1 = commanded()[0].tick
    assert c1 <= k0 + RESTART_TICKS, f"first tick {k0}, first command of the epoch at {c1}"
    s.wait_tick(c1 + 30)
    ticks = {c.tick for c in commanded() if c.tick <= c1 + 30}
    assert ticks == set(range(c1, c1 + 31)), f"uncommanded: {set(range(c1, c1 + 31)) - ticks}"
    assert_no_collision(s, since)


@pytest.mark.timeout(120)
def test_supervisor_sigstop_router_frozen_watchdog_stops_the_robot(stack):
    """SIGSTOP of `brooks up` freezes its embedded router: no message moves, so no command
    reaches the simulator, whose watchdog stops the robot. After SIGCONT the ticks the test sees
    before the first new command are at rest, the robot moved no further than the watchdog and
    the ramp allow, every tick is commanded again, and no service died."""
    s = stack
    healthy(s)
    since, table = time.monotonic(), s.table()
    before = s.tape.newest("truth")
    with s.tape.lock:
        v0 = max([abs(before.v)] + [abs(m.v) for _, m in s.tape.items["cmd"][-5:]])
    s.signal("supervisor", signal.SIGSTOP)
    time.sleep(STOP_S)
    _, resumed = s.signal("supervisor", signal.SIGCONT)
    wait_for(lambda: s.tape.get("cmd", resumed), 30, what=f"commands again\n{s.logs()}")
    c = s.tape.get("cmd", resumed)[0].tick
    s.wait_tick(c + 20)
    truth = s.tape.get("truth", resumed)
    first = truth[0]
    assert first.tick - before.tick > WATCHDOG_STOP_TICKS, (
        f"the simulator ran only ticks {before.tick}-{first.tick} while the router was frozen"
    )
    idle = [t for t in truth if t.tick <= c]
    assert idle, f"no tick seen after SIGCONT before the first command (tick {c})"
    moving = [(t.tick, t.v, t.w) for t in idle if abs(t.v) > STILL or abs(t.w) > STILL]
    assert not moving, f"the robot still moved after the router froze: {moving[:5]}"
    reach = v0 * (WATCHDOG_TICKS + SLACK_TICKS + 1) * DT + v0**2 / (2 * PEOPLEBOT.trans_decel)
    moved = math.hypot(first.x - before.x, first.y - before.y)
    assert moved <= reach + 0.01, f"moved {moved:.3f} m, the watchdog allows {reach:.3f} m"
    assert_every_tick_commanded(s, resumed, c, c + 20)
    after = s.table()
    assert {n: r.restarts for n, r in after.items()} == {n: r.restarts for n, r in table.items()}, (
        "a service died while the router was frozen"
    )
    assert_no_collision(s, since)
    healthy(s)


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


@pytest.mark.timeout(60)
def test_supervisor_sigkill_takes_every_child_with_it(stack):
    """SIGKILL of `brooks up`: every child gets SIGTERM from the kernel (PR_SET_PDEATHSIG) and
    exits; no orphan is left to drive (no process names the stack's namespace)."""
    s = stack
    healthy(s)
    pids = [r.pid for r in s.table().values() if r.pid]
    assert len(pids) == len(SERVICES) and process_of(s.ns)
    s.signal("supervisor", signal.SIGKILL)
    assert s.proc.wait(10) == -signal.SIGKILL
    wait_for(
        lambda: not process_of(s.ns), 15, what=f"no process left of {s.ns}: {process_of(s.ns)}"
    )
    assert not [p for p in pids if proc_state(p) not in ("", "Z")]


def test_no_collision_tick_throughout(stack):
    """Across every fault above, and between them, the robot never touched anything."""
    truth = stack.tape.get("truth")
    assert len(truth) > 1000, f"only {len(truth)} ticks recorded"
    hits = sorted({(t.epoch, t.tick) for t in truth if t.collided})
    assert not hits, f"collision ticks (epoch, tick): {hits[:20]}"
